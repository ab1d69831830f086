"""Angle units used at the boundaries (files, the CLI, plots). The core works in radians."""

import math

ANGLE_UNITS: dict[str, float] = {
    "rad": 1.0,
    "mrad": 1e-3,
    "deg": math.pi / 180,
    "arcmin": math.pi / (180 * 60),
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
