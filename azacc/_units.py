"""Angle and speed units used at the boundaries (files, the CLI, plots). The core works in
radians and km/s."""

import math

ANGLE_UNITS: dict[str, float] = {
    "rad": 1.0,
    "mrad": 1e-3,
    "deg": math.pi / 180,
    "arcmin": math.pi / (180 * 60),
}

# km/s per unit: the CLI's speeds may be written with any of these (450kt, 0.23km/s).
SPEED_UNITS: dict[str, float] = {
    "km/s": 1.0,
    "kt": 1.852 / 3600,  # 1 knot = 1 NM (1.852 km) an hour
    "km/h": 1 / 3600,
    "m/s": 1e-3,
}


def _factor(unit: str) -> float:
    try:
        return ANGLE_UNITS[unit]
    except KeyError:
        raise ValueError(f"unknown angle unit {unit!r}; allowed: {', '.join(ANGLE_UNITS)}") from None


def to_rad(value, unit: str):
    """`value` expressed in `unit` ("deg", "arcmin", "mrad" or "rad"), converted to radians."""
    return value * _factor(unit)


def from_rad(value, unit: str):
    """`value` in radians, expressed in `unit` ("deg", "arcmin", "mrad" or "rad")."""
    return value / _factor(unit)
