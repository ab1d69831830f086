"""Opportunity traffic: how long routine traffic takes to make every radar's biases known.

Routine registration pools hours of the aircraft that happen to fly through the radars' cover.
Each flight along a route is a track of its own, eliminated from the estimation, so the bias
informations of separate flights add (docs/model.md, section 8, pooled zones). With `I_f` the
bias information of one flight along route `f` (`flight_information`: plots at the rates
P_d,k / T_k of every radar while it sees the aircraft, the track's start and velocity on every
straight leg eliminated) and `ν_f` its flights per hour, one hour of traffic carries

    I₁ = Σ_f ν_f I_f                                   (qM × qM, per hour)

and, information being linear in time, t hours carry t I₁: each bias's standard deviation after
t hours is σ(1 h) / √t, and a target σ* is reached after (σ(1 h) / σ*)² hours. σ(1 h)² is the
diagonal entry of the inverse of I₁, taken where that entry is estimable (the parameter has no
weight in the null space of the scaled information, so its variance is finite even if another
radar's bias is not identifiable); +inf ("never") elsewhere, with the reason in
`identifiability.explain`'s words.

A route's share of a bias's information is its part of that bias's variance in the pooled
estimate, `(P I_f P)_ii / P_ii` with P = I₁⁺ (the shares of all routes add to 1; with one bias
it is the route's fraction of the information). Targets are given with their unit at the edges:
"0.01deg", "20m", "5ppm", "2ms" (`parse_target`).
"""

import dataclasses
import math
import re
from collections.abc import Iterable, Mapping, Sequence

import jax.numpy as jnp
import numpy as np

from .._engine.biases import KINDS, display_unit, to_display
from .._engine.covariance import SINGULAR_RTOL
from .._engine.identifiability import explain, variance_shares
from .._engine.requests import Registration, flown_registration
from .._engine.routes import per_leg_information
from .._engine.scene import Scene
from .._engine.sensors import Reference
from .._results import ShortRepr
from .._units import ANGLE_UNITS
from ..io.routes import MAX_FLIGHTS_PER_HOUR

# Units a target may carry: unit -> (kind, factor to library units): the angle units of the
# edges for azimuth, each other kind's display unit (m, ppm, ms) and its library unit (km, s).
TARGET_UNITS: dict[str, tuple[str, float]] = {
    **{unit: ("azimuth", factor) for unit, factor in ANGLE_UNITS.items()},
    **{KINDS[k].display_unit: (k, 1 / KINDS[k].display_factor) for k in ("range", "gain", "time")},
    **{KINDS[k].unit: (k, 1.0) for k in ("range", "time")},
}
_TARGET = re.compile(r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*([A-Za-z]*)\s*$")

SECONDS_PER_HOUR = 3600.0


def parse_target(text: str) -> tuple[str, float]:
    """A target standard deviation written with its unit, e.g. "0.01deg", "20m", "5ppm", "2ms".

    **Arguments:**

    - `text`: a positive number followed by a unit: deg, arcmin, mrad, rad (azimuth bias), m, km
      (range offset), ppm (range gain), ms, s (time offset).

    **Returns:**

    `(kind, value)`: the bias kind the unit belongs to and the target in library units (rad, km,
    1, s). A `ValueError` saying what is wrong and what is allowed otherwise.
    """
    allowed = ", ".join(TARGET_UNITS)
    match = _TARGET.match(str(text))
    if match is None:
        raise ValueError(
            f"target {text!r} is not a number with a unit; write it like 0.01deg, 20m, 5ppm or 2ms "
            f"(units: {allowed})"
        )
    number, unit = match.groups()
    if not unit:
        raise ValueError(f"target {text!r} has no unit; add one of {allowed} (e.g. 0.01deg, 20m, 5ppm, 2ms)")
    if unit not in TARGET_UNITS:
        raise ValueError(f"target {text!r}: unknown unit {unit!r}; allowed: {allowed}")
    value = float(number)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"target {text!r} must be a positive standard deviation")
    kind, factor = TARGET_UNITS[unit]
    return kind, value * factor


def parse_targets(texts: Iterable[str] | None) -> dict[str, float]:
    """Targets {kind: σ* in library units} from texts such as ["0.01deg", "20m"], at most one
    per kind (`parse_target`); an empty dict for None."""
    targets: dict[str, float] = {}
    for text in texts or ():
        kind, value = parse_target(text)
        if kind in targets:
            raise ValueError(f"target {text!r}: a {kind} target is already given; give one target per kind")
        targets[kind] = value
    return targets


def check_targets(targets: Mapping[str, float] | None, kinds: Sequence[str]) -> dict[str, float]:
    """The targets {kind: σ* library units} as a dict, checked against the kinds estimated: a
    `ValueError` for an unknown kind, a kind not estimated, or a σ* that is not finite and > 0."""
    targets = dict(targets or {})
    for kind, value in targets.items():
        if kind not in KINDS:
            raise ValueError(f"target for unknown bias kind {kind!r}; allowed: {', '.join(KINDS)}")
        if kind not in kinds:
            raise ValueError(
                f"a {kind} target is given but {kind} biases are not estimated (biases: {', '.join(kinds)}); "
                f"add {kind} to the biases or drop the target"
            )
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"the {kind} target must be finite and > 0 ({KINDS[kind].unit}), got {value:g}")
    return targets


def _route_fields(route, index: int):
    """(name, waypoints (W, 2) km, flights/h, speed km/s, altitude km or None) of a route, checked."""
    name = str(getattr(route, "name", f"route {index + 1}"))
    waypoints = np.asarray(route.waypoints, np.float64)
    if waypoints.ndim != 2 or waypoints.shape[0] < 2 or waypoints.shape[1] != 2:
        raise ValueError(f"route {name!r}: waypoints must have shape (W ≥ 2, 2) km, got {waypoints.shape}")
    flights = float(route.flights_per_hour)
    if not (math.isfinite(flights) and 0 <= flights <= MAX_FLIGHTS_PER_HOUR):
        raise ValueError(
            f"route {name!r}: flights_per_hour must be finite, ≥ 0 and at most {MAX_FLIGHTS_PER_HOUR:g} "
            f"(one aircraft a second: no route carries more), got {flights:g}"
        )
    altitude = getattr(route, "altitude_km", None)
    return name, waypoints, flights, route.speed_km_s, None if altitude is None else float(altitude)


def flight_information(
    scene: Scene,
    waypoints,
    speed,
    rates,
    biases=("azimuth",),
    reference: Reference | None = None,
    *,
    altitude: float | None = None,
):
    """The bias information of one flight along a polyline, each straight leg its own track
    (`azacc._engine.routes.per_leg_information`: plots at `rates` while each radar sees the aircraft,
    integrated along the leg; the leg's start and velocity eliminated).

    **Arguments:** as `path_information`: `waypoints` (W ≥ 2, 2) km; `speed` km/s (one, or one
    per leg); `rates` (M,) plots/s; `biases`; `reference` (its `n` read as reports per second);
    `altitude` km (the radar horizon) or None.

    **Returns:**

    `(information, scale, seen)`, JAX arrays in the scene's dtype (differentiable with respect
    to the scene): the bias information (qM, qM), kind-major, in the inverse squares of the
    kinds' library units; the diagonal (qM,) of the information the biases would carry with the
    tracks known (for the identifiability test); and which radars (M,) see the flight at all.
    """
    waypoints = np.asarray(waypoints, np.float64)
    if waypoints.ndim != 2 or waypoints.shape[0] < 2 or waypoints.shape[1] != 2:
        raise ValueError(f"waypoints must have shape (W ≥ 2, 2) km, got {waypoints.shape}")
    speeds = np.asarray(speed, np.float64)
    if speeds.shape not in ((), (waypoints.shape[0] - 1,)):
        raise ValueError(f"speed must be one value or one per leg, km/s; got shape {speeds.shape}")
    speeds = np.broadcast_to(speeds, (waypoints.shape[0] - 1,))
    # One leg a call, the altitude as an array: one compilation serves every route, whatever its
    # number of waypoints or its flight level.
    altitude = None if altitude is None else jnp.asarray(altitude, scene.dtype)
    legs = [
        per_leg_information(scene, waypoints[i : i + 2], speeds[i], rates, biases, reference, altitude)
        for i in range(waypoints.shape[0] - 1)
    ]
    return (
        sum(leg.info[0] for leg in legs[1:]) + legs[0].info[0],
        sum(leg.scale[0] for leg in legs[1:]) + legs[0].scale[0],
        jnp.any(jnp.stack([leg.seen[0] for leg in legs]), 0),
    )


@dataclasses.dataclass(frozen=True, repr=False)
class TrafficInformation(ShortRepr):
    """The bias information of one hour of traffic, and what each route brings to it.

    - `kinds`, `names`: the bias kinds and radars; parameters kind-major (j·M + k).
    - `route_names`: one per route.
    - `per_hour`: (qM, qM) the bias information of one hour, inverse squares of library units.
    - `contributions`: (R, qM, qM) each route's part of `per_hour` (flights per hour × one flight).
    - `scale`: (qM,) the diagonal of the hour's information with the tracks known.
    - `seen`: (M,) whether any route's flights are seen by the radar.
    - `eps`: the machine epsilon of the dtype it was computed in (the scene's): rounding below
      it is noise to the identifiability test.
    """

    kinds: tuple[str, ...]
    names: tuple[str, ...]
    route_names: tuple[str, ...]
    per_hour: np.ndarray
    contributions: np.ndarray
    scale: np.ndarray
    seen: np.ndarray
    eps: float = float(np.finfo(np.float64).eps)


def traffic_information(
    scene: Scene,
    routes: Sequence,
    rates,
    biases=None,
    reference: Reference | None = None,
    *,
    registration: Registration | None = None,
) -> TrafficInformation:
    """The expected bias information of one hour of traffic along `routes`.

    I₁ = Σ_f ν_f I_f, ν_f the route's flights per hour and I_f the information of one flight
    along it (`flight_information`).

    **Arguments:**

    - `scene`: the radars (sites, σ's, coverage).
    - `routes`: route objects with `name`, `waypoints` (W, 2) km, `flights_per_hour`,
      `speed_km_s` and `altitude_km` (km, or None for ranges on the plane), such as
      `azacc.io.routes.Route` or those of `routes_from_plots`.
    - `rates`: plots per second of every radar while it sees an aircraft, (M,) or one value
      (`scan_rates(scans)`: P_d,k / T_k).
    - `biases`, `reference`: as `flight_information`; or a `registration` holding them (without
      a velocity: each flight's is its own).

    **Returns:**

    A `TrafficInformation`.
    """
    registration = flown_registration(registration, biases, reference)
    kinds, reference = registration.kinds, registration.reference
    routes = list(routes)
    if not routes:
        raise ValueError("routes: give at least one route")
    fields = [_route_fields(route, i) for i, route in enumerate(routes)]
    names = [f[0] for f in fields]
    qm = len(kinds) * scene.num_radars
    contributions = np.zeros((len(routes), qm, qm))
    scale = np.zeros(qm)
    seen = np.zeros(scene.num_radars, bool)
    for i, flights, info, s, sees in _flights(scene, fields, rates, kinds, reference):
        with np.errstate(over="ignore", invalid="ignore"):
            contributions[i] = flights * np.asarray(info, np.float64)
            scale += flights * np.asarray(s, np.float64)
        if not (np.isfinite(contributions[i]).all() and np.isfinite(scale).all()):
            raise ValueError(
                f"route {names[i]!r}: one hour of its traffic ({flights:g} flights at {fields[i][3]:g} km/s) "
                "carries more information than float64 holds: far outside any traffic; check its "
                "flights_per_hour and speed"
            )
        seen |= np.asarray(sees)
    return TrafficInformation(
        kinds,
        tuple(scene.names),
        tuple(names),
        contributions.sum(0),
        contributions,
        scale,
        seen,
        float(np.finfo(scene.dtype).eps),
    )


def hourly_information(
    scene: Scene,
    routes: Sequence,
    rates,
    biases=None,
    reference: Reference | None = None,
    *,
    registration: Registration | None = None,
):
    """I₁ = Σ_f ν_f I_f, the bias information of one hour of traffic, as a JAX array:
    differentiable with respect to the scene (e.g. `jax.grad` of a radar's σ(1 h) =
    √(I₁⁻¹)_kk with respect to its site).

    **Arguments:** as `traffic_information`.

    **Returns:**

    I₁ (qM, qM), the scene's dtype, kind-major, in the inverse squares of the kinds' library
    units per hour.
    """
    registration = flown_registration(registration, biases, reference)
    kinds, reference = registration.kinds, registration.reference
    fields = [_route_fields(route, i) for i, route in enumerate(routes)]
    if not fields:
        raise ValueError("routes: give at least one route")
    qm = len(kinds) * scene.num_radars
    total = jnp.zeros((qm, qm), scene.dtype)
    for _, flights, info, _, _ in _flights(scene, fields, rates, kinds, reference):
        total = total + jnp.asarray(flights, scene.dtype) * info
    return total


def _flights(scene: Scene, fields, rates, kinds, reference):
    """(route index, flights per hour, info, scale, seen) of one flight along each route that is
    flown (`flight_information`), a failure named by its route."""
    for i, (name, waypoints, flights, speed, altitude) in enumerate(fields):
        if flights == 0:
            continue
        try:
            info, scale, seen = flight_information(
                scene, waypoints, speed, rates, kinds, reference, altitude=altitude
            )
        except ValueError as e:
            raise ValueError(f"route {name!r}: {e}") from None
        yield i, flights, info, scale, seen


@dataclasses.dataclass(frozen=True, repr=False)
class TrafficForecast(ShortRepr):
    """How long the traffic takes to bring every radar's biases below their targets.

    - `kinds`, `names`, `route_names`: as `TrafficInformation`.
    - `sigma_1h`: (q, M) the standard deviation of each kind (row) of each radar (column) after
      one hour, library units (rad, km, 1, s); +inf where the traffic cannot estimate it.
    - `targets`: {kind: σ*} library units, the kinds given a target.
    - `hours`: {kind: (M,)} hours until σ ≤ σ* for the kinds with a target; +inf for "never".
    - `share`: (R, q, M) each route's share of each bias's information (sums to 1 over routes
      where the bias is estimable, 0 where no route contributes).
    - `weakest`: {kind: radar name} the radar that takes longest (largest hours, or without a
      target the largest σ).
    - `reasons`: why some biases can never be estimated from this traffic (empty otherwise).
    - `information`: the `TrafficInformation` it came from.
    """

    kinds: tuple[str, ...]
    names: tuple[str, ...]
    route_names: tuple[str, ...]
    sigma_1h: np.ndarray
    targets: dict
    hours: dict
    share: np.ndarray
    weakest: dict
    reasons: tuple[str, ...]
    information: TrafficInformation

    def sigma_after(self, hours) -> np.ndarray:
        """(q, M) standard deviations after `hours` > 0 of traffic: σ(1 h) / √hours."""
        hours = float(hours)
        if not (math.isfinite(hours) and hours > 0):
            raise ValueError(f"hours must be finite and > 0, got {hours:g}")
        return self.sigma_1h / math.sqrt(hours)

    def as_dict(self, angle_unit: str = "deg") -> dict:
        """The forecast as plain numbers in the display units (deg, m, ppm, ms): one row per radar
        and kind, the routes' shares, the weakest radars and the reasons."""
        rows = []
        for j, kind in enumerate(self.kinds):
            unit = display_unit(kind, angle_unit)
            for k, name in enumerate(self.names):
                row = {
                    "radar": name,
                    "kind": kind,
                    "unit": unit,
                    "sigma_1h": float(to_display(kind, self.sigma_1h[j, k], angle_unit)),
                    "hours_to_target": float(self.hours[kind][k]) if kind in self.hours else None,
                    "target": float(to_display(kind, self.targets[kind], angle_unit))
                    if kind in self.targets
                    else None,
                    "identifiable": bool(np.isfinite(self.sigma_1h[j, k])),
                }
                rows.append(row)
        return {
            "kinds": list(self.kinds),
            "radars": rows,
            "routes": [
                {
                    "name": route,
                    "share": {
                        kind: {name: float(self.share[r, j, k]) for k, name in enumerate(self.names)}
                        for j, kind in enumerate(self.kinds)
                    },
                }
                for r, route in enumerate(self.route_names)
            ],
            "weakest": dict(self.weakest),
            "reasons": list(self.reasons),
        }

    def row_text(self, j: int, k: int) -> str:
        """Kind `j` of radar `k` as a row of `summary`'s table: σ after one hour, the target and
        the time to it (display units; "—" without a target), and the route that gives most of
        its information."""
        kind, unit = self.kinds[j], display_unit(self.kinds[j])
        sigma = float(to_display(kind, self.sigma_1h[j, k]))
        sigma_text = f"{sigma:.4g} {unit}" if math.isfinite(sigma) else "not estimable"
        target = f"{float(to_display(kind, self.targets[kind])):.4g} {unit}" if kind in self.targets else "—"
        hours = hours_text(float(self.hours[kind][k])) if kind in self.targets else "—"
        share = self.share[:, j, k]
        main = (
            f"{self.route_names[int(share.argmax())]} ({100 * share.max():.0f} %)"
            if share.max() > 0 and math.isfinite(sigma)
            else "—"
        )
        return f"  {self.names[k]:<8}{kind:<9}{sigma_text:>16}{target:>12}{hours:>17}  {main}"

    def summary(self) -> list[str]:
        """The forecast in lines of text, each indented two spaces: a table of every radar's σ
        after one hour per kind, the target and the time to it, and the main route; then the
        weakest radar per kind, and why some biases can never be estimated."""
        lines = [
            f"  {'radar':<8}{'kind':<9}{'σ after 1 h':>16}{'target':>12}{'hours to target':>17}  main route"
        ]
        lines += [self.row_text(j, k) for j in range(len(self.kinds)) for k in range(len(self.names))]
        for kind, name in self.weakest.items():
            k = self.names.index(name)
            if not np.isfinite(self.sigma_1h[self.kinds.index(kind)]).any():
                lines.append(f"  {kind}: no radar's bias can be estimated from this traffic")
            elif kind in self.targets:
                lines.append(
                    f"  weakest for {kind}: {name}, {hours_text(float(self.hours[kind][k]))} to the target"
                )
            else:
                lines.append(f"  weakest for {kind}: {name}")
        lines += [f"  never: {reason}" for reason in self.reasons]
        return lines


def hours_text(hours: float) -> str:
    """A time to target, `hours`, in the unit a reader takes in: s, min, h or days (never
    "0.00588 h"); "never" where infinite."""
    if not math.isfinite(hours):
        return "never"
    seconds = hours * 3600
    if seconds < 90:
        return f"{seconds:.3g} s"
    if seconds < 5400:
        return f"{seconds / 60:.3g} min"
    return f"{hours:.3g} h" if hours < 72 else f"{hours / 24:.3g} days"


def _estimable_covariance(info, scale, seen_param, kinds, names, eps):
    """P = I⁺ restricted to the estimable parameters, and which those are, and the reasons why
    the others are not (`explain`). `eps`: the machine epsilon the information was computed with."""
    qm = info.shape[0]
    positive = (scale > 0) & seen_param
    d = 1 / np.sqrt(np.where(positive, scale, 1))
    s = info * np.outer(d, d)
    s[~positive, :] = 0
    s[:, ~positive] = 0
    eigval, eigvec = np.linalg.eigh((s + s.T) / 2)
    # As the library's test: 16 qM ε, and no finer than the rounding of the information's own
    # dtype (1e3 ε, `explain`'s floor).
    tol = max(SINGULAR_RTOL * qm * eps, 1e3 * eps)
    kept = eigval > tol
    null = eigvec[:, ~kept]
    estimable = positive & (np.linalg.norm(null, axis=1) < 1e-6)
    inverse = (eigvec[:, kept] / eigval[kept]) @ eigvec[:, kept].T
    cov = inverse * np.outer(d, d)
    reasons = ()
    if not estimable.all():
        reasons = tuple(explain(info, np.where(positive, scale, 0), kinds, names, rtol=tol)[0])
        if not reasons:
            reasons = ("the traffic's bias information is singular",)
    return cov, estimable, reasons


def time_to_target(
    information: TrafficInformation, targets: Mapping[str, float] | None = None
) -> TrafficForecast:
    """σ after one hour of traffic and the hours until each target is reached, per radar and kind.

    **Arguments:**

    - `information`: a `TrafficInformation` (`traffic_information`).
    - `targets`: {kind: σ*} in library units (rad, km, 1, s), e.g. `parse_targets(["0.01deg"])`;
      kinds without a target get σ(1 h) only.

    **Returns:**

    A `TrafficForecast`: hours (σ(1 h) / σ*)², +inf where the bias is not estimable from this
    traffic, with `reasons` saying why.
    """
    info = information
    kinds, names = info.kinds, info.names
    m, q = len(names), len(kinds)
    targets = check_targets(targets, kinds)
    seen_param = np.tile(np.asarray(info.seen, bool), q)
    cov, estimable, reasons = _estimable_covariance(
        np.asarray(info.per_hour, np.float64),
        np.asarray(info.scale, np.float64),
        seen_param,
        kinds,
        names,
        info.eps,
    )
    variance = np.where(estimable, np.maximum(np.diag(cov), 0), np.inf)
    sigma = np.sqrt(variance).reshape(q, m)
    hours = {kind: (sigma[kinds.index(kind)] / value) ** 2 for kind, value in targets.items()}
    # Each route's part of each estimable bias's variance (`variance_shares`), else of its information.
    diag_info = np.einsum("rii->ri", info.contributions)
    total = diag_info.sum(0)
    fallback = np.where(total > 0, diag_info / np.where(total > 0, total, 1), 0)
    positive_var = estimable & (np.diag(cov) > 0)
    share = np.where(positive_var, variance_shares(cov, info.contributions), fallback)
    share = share.reshape(-1, q, m)
    weakest = {}
    for j, kind in enumerate(kinds):
        key = hours[kind] if kind in hours else sigma[j]
        weakest[kind] = names[int(np.argmax(key))]
    return TrafficForecast(
        kinds, names, info.route_names, sigma, targets, hours, share, weakest, reasons, information
    )


def routes_from_plots(plots, scene: Scene, *, leg_duration: float | None = None, sites=None) -> list:
    """Routes from the tracks of a plots file: each aircraft's straight legs (`legs_of`), fitted
    robustly to its plotted marks, flown once in the recording.

    **Arguments:**

    - `plots`: `Plots` (`read_plots`: CSV or ASTERIX), with aircraft ids.
    - `scene`: the radars (sites and antenna heights, to place the marks).
    - `leg_duration`: cut each aircraft's track into straight legs of at most this many seconds
      (turning traffic); None: one leg per aircraft.
    - `sites`: the radars' `RadarSites` when the plots are what radars on the Earth measure (a
      geodetic scenario's recording): the marks are then placed exactly (`Plots.on_plane`).

    **Returns:**

    One `azacc.io.routes.Route` per leg, named by the aircraft (and "/2", "/3" … for its later
    legs), with flights per hour 3600 / the recording's duration (last plot − first, s), the
    leg's fitted speed and its mean altitude (None where the plots hold ground ranges).
    Aircraft with fewer than four plots (too few to fix a straight leg) and legs that do not
    move (under 0.1 km) are left out; a `ValueError` when no leg is left or the recording
    lasts no time.
    """
    from .._estimation.estimate import MIN_LEG_PLOTS, legs_of, robust_lines
    from ..io.routes import Route

    if len(plots) == 0:
        raise ValueError("the plots are empty: no tracks to read routes from")
    duration = float(np.max(plots.time) - np.min(plots.time))
    if not duration > 0:
        raise ValueError(
            "the recording lasts no time (every plot has one time stamp): flights per hour unknown"
        )
    enough = np.bincount(plots.aircraft, minlength=len(plots.aircraft_ids)) >= MIN_LEG_PLOTS
    if not enough.any():
        raise ValueError(
            f"no aircraft has the {MIN_LEG_PLOTS} plots a straight leg needs: no tracks to read routes from"
        )
    plots = plots.select(enough[plots.aircraft])
    if sites is not None:
        plots = plots.on_plane(sites, scene)
    leg = legs_of(plots, leg_duration)
    n_legs = int(leg.max()) + 1
    counts = np.bincount(leg, minlength=n_legs)
    t_ref = np.bincount(leg, plots.time, minlength=n_legs) / counts
    tau = plots.time - t_ref[leg]
    marks = plots.marks(np.asarray(scene.positions, np.float64), np.asarray(scene.height, np.float64))
    floor = 3 * np.hypot(
        np.asarray(scene.sigma_range, np.float64)[plots.radar],
        plots.range * np.asarray(scene.sigma_azimuth, np.float64)[plots.radar],
    )
    lines, _ = robust_lines(marks, tau, leg, n_legs, floor)
    routes = []
    order = np.argsort(leg, kind="stable")
    first = order[np.r_[True, np.diff(leg[order]) > 0]]
    number: dict[int, int] = {}
    for j in range(n_legs):
        rows = leg == j
        lo, hi = tau[rows].min(), tau[rows].max()
        ends = lines[j, :2] + lines[j, 2:] * np.array([[lo], [hi]])
        aircraft = int(plots.aircraft[first[j]])
        number[aircraft] = number.get(aircraft, 0) + 1
        if np.hypot(*(ends[1] - ends[0])) < 0.1:
            continue
        name = plots.aircraft_ids[aircraft] + ("" if number[aircraft] == 1 else f"/{number[aircraft]}")
        altitude = None if plots.altitude is None else float(np.mean(plots.altitude[rows]))
        routes.append(
            Route(name, ends, SECONDS_PER_HOUR / duration, float(np.hypot(*lines[j, 2:])), altitude)
        )
    if not routes:
        raise ValueError("no aircraft in the plots moves by 0.1 km or more: no route to fly")
    return routes
