"""The bias model: the kinds of systematic error a radar can carry, in one place.

Each kind says, for radar k, how a unit of it moves a plot at the frozen geometry of a zone (its
column of eq. (5)), how it enters the nonlinear measurement equation (1), its unit in the
library, at the edges (files, printing) and its typical size (the solvers' scale).

| kind      | symbol, library unit | plot shift at the zone | positive means                       |
|-----------|----------------------|------------------------|--------------------------------------|
| "azimuth" | Δ_k, rad             | + r_k Δ_k e_2k         | azimuths reported too large (cw)     |
| "range"   | b_k, km              | + b_k e_1k             | ranges reported too long             |
| "gain"    | g_k, 1               | + g_k r_k e_1k         | range reported as (1 + g_k) r        |
| "time"    | τ_k, s               | − τ_k v                | plots stamped τ_k late               |

A bias vector holds q kinds for M radars **kind-major**: all radars' first kind, then all radars'
second kind, … (index `j * M + k` for kind j, radar k). Everything else in azacc (the
information, the simulator, the estimators, the CLI's printing) is written once against this
table.
"""

import dataclasses
import math
from collections.abc import Callable, Iterable, Mapping

import numpy as np


@dataclasses.dataclass(frozen=True)
class BiasKind:
    """One kind of systematic error, for every radar.

    - `name`: the kind's name ("azimuth", "range", "gain", "time").
    - `unit`: its unit in the library; `display_unit` and `display_factor`: its unit at the edges
      (value there = library value × factor); `solver_scale`: a typical size in library units
      (the estimators solve for value / scale, so that every unknown is O(1)).
    - `column`: `column(r, e1, e2, velocity)` → the plot shift per unit bias, (..., 2) km, at the
      frozen geometry (r (...,) km, e1 and e2 (..., 2), velocity (..., 2) km/s or None).
    - `meaning`: what a positive value means, in words.
    - `plausible`: the largest magnitude any real radar's bias of this kind has, library units,
      with room to spare (a value beyond it is a unit mistake or a typing error, refused).
    - `needs_velocity`: the column depends on the aircraft's velocity.
    - `file_unit` and `file_factor`: its unit in the JSON the commands write and in a bare number
      an option takes (deg, m, ppm, s), and the keys there (`file_key`: "time_s", "time_std_s").
    - `enters`: how eq. (1) puts a bias of this kind on a noise-free plot, (range km, azimuth rad,
      bias) -> (range, azimuth), and `leaves` its inverse; None for a kind that acts on the plot's
      instant instead (time: `measurement.true_instant`). `stage`: the order in which eq. (1)
      applies the kinds (the gain scales the true range before the offset is added).
    - `option` and `described`: the command-line option that sets a simulation's true value
      (`azacc simulate --range-bias A=30`) and what it is, in its file unit; `simulated_spread`
      (library units): a simulation draws the biases not given from N(0, this), 0 where they are 0.
    """

    name: str
    unit: str
    display_unit: str
    display_factor: float
    solver_scale: float
    column: Callable
    meaning: str
    plausible: float
    needs_velocity: bool = False
    file_unit: str = dataclasses.field(kw_only=True)
    file_factor: float = dataclasses.field(kw_only=True)
    enters: Callable | None = dataclasses.field(kw_only=True)
    leaves: Callable | None = dataclasses.field(kw_only=True)
    stage: int = dataclasses.field(kw_only=True)
    option: str = dataclasses.field(kw_only=True)
    described: str = dataclasses.field(kw_only=True)
    simulated_spread: float = dataclasses.field(default=0.0, kw_only=True)

    def to_display(self, value):
        """A library value (or array) in the display unit."""
        return value * self.display_factor

    def to_file(self, value):
        """A library value (or array) in the file unit."""
        return value * self.file_factor

    def file_key(self, std: bool = False) -> str:
        """The JSON key of a value of this kind, or of its 1σ: "range_m", "range_std_m"."""
        return f"{self.name}_std_{self.file_unit}" if std else f"{self.name}_{self.file_unit}"

    def heading(self, angle_unit: str = "deg") -> str:
        """A table's column heading: the kind and its display unit ("time, ms")."""
        return f"{self.name}, {angle_unit if self.unit == 'rad' else self.display_unit}"

    def from_display(self, value):
        """A value in the display unit, in library units."""
        return value / self.display_factor


def _azimuth_column(r, e1, e2, velocity):
    return r[..., None] * e2


def _range_column(r, e1, e2, velocity):
    return e1


def _gain_column(r, e1, e2, velocity):
    return r[..., None] * e1


def _time_column(r, e1, e2, velocity):
    return -(velocity + 0 * e1)  # broadcast to the points and radars, NumPy or JAX alike


KINDS: dict[str, BiasKind] = {
    "azimuth": BiasKind(
        "azimuth",
        "rad",
        "deg",
        180 / math.pi,
        1e-3,
        _azimuth_column,
        "reports azimuths too large (clockwise)",
        math.radians(10.0),
        file_unit="deg",
        file_factor=180 / math.pi,
        enters=lambda rng, azimuth, b: (rng, azimuth + b),
        leaves=lambda rng, azimuth, b: (rng, azimuth - b),
        stage=2,
        option="--bias",
        described="azimuth bias, degrees",
        simulated_spread=math.radians(0.1),
    ),
    "range": BiasKind(
        "range",
        "km",
        "m",
        1e3,
        1e-2,
        _range_column,
        "reports ranges too long",
        10.0,
        file_unit="m",
        file_factor=1e3,
        enters=lambda rng, azimuth, b: (rng + b, azimuth),
        leaves=lambda rng, azimuth, b: (rng - b, azimuth),
        stage=1,
        option="--range-bias",
        described="range offset, metres",
    ),
    "gain": BiasKind(
        "gain",
        "1",
        "ppm",
        1e6,
        1e-5,
        _gain_column,
        "reports range (1 + g) r",
        0.05,
        file_unit="ppm",
        file_factor=1e6,
        enters=lambda rng, azimuth, g: (rng * (1 + g), azimuth),
        leaves=lambda rng, azimuth, g: (rng / (1 + g), azimuth),
        stage=0,
        option="--gain",
        described="range gain, parts per million",
    ),
    "time": BiasKind(
        "time",
        "s",
        "ms",
        1e3,
        1e-2,
        _time_column,
        "stamps plots late: the plot stamped t shows the aircraft at t − τ",
        60.0,
        needs_velocity=True,
        file_unit="s",
        file_factor=1.0,
        enters=None,
        leaves=None,
        stage=3,
        option="--time-bias",
        described="time-stamp offset, seconds: the radar stamps its plots S late",
    ),
}


def bias_kinds(biases: str | Iterable[str]) -> tuple[str, ...]:
    """The kinds asked for, as a tuple of names, checked: known, none twice, at least one.

    Accepts a sequence of names or one comma-separated string ("azimuth,range").
    """
    if isinstance(biases, str):
        biases = [b.strip() for b in biases.split(",")]
    kinds = tuple(biases)
    if not kinds:
        raise ValueError(f"biases: name at least one kind; allowed: {', '.join(KINDS)}")
    for kind in kinds:
        if kind not in KINDS:
            raise ValueError(f"unknown bias kind {kind!r}; allowed: {', '.join(KINDS)}")
    repeated = [k for k in kinds if kinds.count(k) > 1]
    if repeated:
        raise ValueError(f"bias kind {repeated[0]!r} is named twice")
    return kinds


def kind_index(kinds: tuple[str, ...], kind: str | None) -> int:
    """The position of `kind` among `kinds` (None: the first), with a clear error if absent."""
    if kind is None:
        return 0
    if kind not in kinds:
        raise ValueError(f"criterion kind {kind!r} is not among the biases asked ({', '.join(kinds)})")
    return kinds.index(kind)


def parameter_names(kinds: tuple[str, ...], names: tuple[str, ...]) -> list[str]:
    """'kind:radar' for every entry of a kind-major bias vector."""
    return [f"{kind}:{name}" for kind in kinds for name in names]


def bias_values(values, num_radars: int, names: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """True or estimated biases as {kind: (M,) float64 array, library units} for all four kinds.

    `values`: an (M,) array (azimuth biases, rad, as before the kinds existed), or a mapping from
    kind to a scalar or (M,) values; kinds not given are 0.
    """
    if values is None:
        values = {}
    if not isinstance(values, Mapping):
        values = {"azimuth": values}
    out = {}
    for kind in KINDS:
        given = values.get(kind, 0.0)
        try:
            if isinstance(given, (str, bytes, bool)):
                raise TypeError
            v = np.asarray(given, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(
                f"{kind} biases must be numbers ({KINDS[kind].unit}): one value or {num_radars} (one per radar); got {given!r}"
            ) from None
        if v.shape not in ((), (1,), (num_radars,)):
            raise ValueError(
                f"{kind} biases must be one value or {num_radars} (one per radar, {KINDS[kind].unit}); got shape {v.shape}"
            )
        v = np.broadcast_to(v, (num_radars,)).copy()
        if not np.isfinite(v).all():
            raise ValueError(f"{kind} biases must be finite ({KINDS[kind].unit})")
        spec = KINDS[kind]
        if (np.abs(v) > spec.plausible).any():
            k = int(np.argmax(np.abs(v)))
            who = f"radar {names[k]!r}" if names is not None else f"radar {k}"
            raise ValueError(
                f"{kind} bias of {who}: {spec.to_display(v[k]):.6g} {spec.display_unit} is beyond any radar's "
                f"(at most ±{spec.to_display(spec.plausible):g} {spec.display_unit}): check the value and its unit"
            )
        out[kind] = v
    unknown = set(values) - set(KINDS)
    if unknown:
        raise ValueError(f"unknown bias kind {sorted(unknown)[0]!r}; allowed: {', '.join(KINDS)}")
    return out


def display_unit(kind: str, angle_unit: str = "deg") -> str:
    """The unit a criterion or estimate of `kind` is shown in: `angle_unit` for azimuth, else the
    kind's display unit (m, ppm, ms)."""
    return angle_unit if kind == "azimuth" else KINDS[kind].display_unit


def to_display(kind: str, value, angle_unit: str = "deg"):
    """A library value of `kind` in `display_unit(kind, angle_unit)`."""
    from .._units import from_rad

    return from_rad(value, angle_unit) if kind == "azimuth" else KINDS[kind].to_display(value)


def criterion_unit(kind: str, unit: str | None):
    """(unit, conversion from library units) for a criterion of `kind` written to a file: an
    angle unit for azimuth (default rad), else the kind's display unit (and no other)."""
    from .._units import from_rad

    if kind == "azimuth":
        unit = "rad" if unit is None else unit
        return unit, lambda v: from_rad(v, unit)
    k = KINDS[kind]
    if unit not in (None, k.display_unit):
        raise ValueError(f"a map of {kind} biases is written in {k.display_unit}, not {unit!r}")
    return k.display_unit, k.to_display


def from_display(kind: str, value, unit: str):
    """A value of `kind` given in `unit` (any angle unit for azimuth, else the kind's display
    unit) in library units; `ValueError` naming the allowed units for another."""
    from .._units import to_rad

    if kind == "azimuth":
        return to_rad(value, unit)
    if unit != KINDS[kind].display_unit:
        raise ValueError(f"a {kind} bias is given in {KINDS[kind].display_unit}, not {unit!r}")
    return KINDS[kind].from_display(value)


def needing_velocity(kinds) -> tuple[str, ...]:
    """The kinds of `kinds` whose column depends on the aircraft's velocity (`needs_velocity`)."""
    return tuple(k for k in kinds if KINDS[k].needs_velocity)


def simulated_default(kind: BiasKind) -> str:
    """What a simulation takes for the biases of `kind` not given, in words."""
    if not kind.simulated_spread:
        return "others 0"
    spread = f"{kind.to_file(kind.simulated_spread):g}" + (
        "°" if kind.file_unit == "deg" else f" {kind.file_unit}"
    )
    return f"others are drawn from N(0, {spread})"
