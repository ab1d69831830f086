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


def value_and_sigma(value: float, sigma: float) -> tuple[str, str]:
    """A value and its standard deviation as text, by one rule: σ to two significant digits and
    the value (signed) to the same decimal place, so that both show the same digits
    ("+0.1235", "0.0021"; "+1230", "560"). Where σ is not a positive finite number, or so small
    or large that the places would run past ten, the value keeps four significant digits and σ
    two, as the numbers themselves say ("+0.1235", "inf")."""
    if not (math.isfinite(value) and math.isfinite(sigma) and sigma > 0):
        return f"{value:+.4g}", f"{sigma:.2g}"
    places = 1 - math.floor(math.log10(float(f"{sigma:.2g}")))  # σ's second significant digit
    if not -10 <= places <= 10:
        return f"{value:+.4g}", f"{sigma:.2g}"
    if places >= 0:
        return f"{value:+.{places}f}", f"{sigma:.{places}f}"
    step = 10.0**-places
    return f"{round(value / step) * step:+.0f}", f"{round(sigma / step) * step:.0f}"
