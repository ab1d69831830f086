"""Differentiable design: the best observation zone, and the best radar sites.

Both optimisers minimise a smooth objective from many starts at once (`_optimise`), keep boxes by
reparametrisation and other constraints by penalties (`_constraints`), and report the best start
that satisfies every constraint exactly. The solver minimises the log of the objective divided by
the criterion's background floor (a fixed scale that no design changes): its tolerances are then
relative, and the honest J with smooth coverage edges, which grows like exp(distance / width)
outside a radar's coverage, stays a gently sloping objective there.

With coverage, J is by default the honest J over all radars: +inf (with smooth edges, very large)
where a radar does not see the point, since that radar's bias is not estimated there. J over the
radars in view (`in_view=True`) is a one-zone view that ignores the radars that do not see it;
no optimiser uses it unless asked. The radar of a J_k criterion is a traced index, and the starts
are padded to a bucket (`_optimise`), so that one compilation serves every radar and start count.
"""

import dataclasses
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._compilation import quick_jit
from .._engine.biases import KINDS, display_unit, to_display
from .._engine.coverage import Coverage, seen_at
from .._engine.criteria import BALANCED, background_floor
from .._engine.criterion import criterion_label
from .._engine.geodesy import TangentPlane
from .._engine.identifiability import one_zone_reason
from .._engine.requests import Registration, Schedule, Solver, select_solver
from .._engine.scene import Scene
from .._limits import check_count
from .._maps.culling import RegionTiles, region_tiles, tiled_criterion
from .._results import ShortRepr
from .constraints import (
    box_to_unconstrained,
    check_bounds,
    check_polygon,
    check_separation,
    halton,
    polygon_signed_distance,
    separation_violation,
    unconstrained_to_box,
)
from .objectives import (
    DEFAULT_P,
    aggregate_values,
    check_aggregate,
    check_region,
    criterion_floor,
    criterion_values,
    design_request,
    optimiser_coverage,
    sharp_question,
)
from .optimise import ProgressFn, multistart_minimise, pad_starts, start_bucket

# Quadratic penalty weight, per km² of constraint violation, on the objective normalised to ~1.
_PENALTY = 1e3
# Tolerances of the exact feasibility check after optimisation, km.
_FEASIBILITY_TOL_KM = 1e-3


def json_unit(kind: str) -> str:
    """The library unit of a criterion of `kind` as JSON keys spell it: rad (azimuth), km (range),
    ratio (gain) or s (time)."""
    return "rad" if kind == "azimuth" else {"1": "ratio"}.get(KINDS[kind].unit, KINDS[kind].unit)


def value_entries(kind: str, value: float, unit: str = "deg", key: str = "value") -> dict:
    """JSON entries of one criterion value.

    **Arguments:**

    - `kind`: the bias kind the criterion measures; `value`: in its library unit (rad, km, 1, s).
    - `unit`: the angle unit azimuth values are shown in (deg, arcmin, ...).
    - `key`: the entries' stem.

    **Returns:**

    `{KEY_<library unit>: value, KEY_<display unit>: value shown}`, e.g. `value_rad` and
    `value_deg` for azimuth, `value_km` and `value_m` for range.
    """
    return {
        f"{key}_{json_unit(kind)}": float(value),
        f"{key}_{display_unit(kind, unit)}": float(to_display(kind, value, unit)),
    }


def value_text(kind: str, value: float, unit: str = "deg") -> str:
    """A criterion value (library unit of `kind`) as text in its display unit: "0.1234 deg"."""
    return f"{float(to_display(kind, value, unit)):.4g} {display_unit(kind, unit)}"


def _latlon_text(plane: TangentPlane | None, x: float, y: float) -> str:
    return "" if plane is None else ", " + plane.latlon_text(x, y)


def _latlon(plane: TangentPlane | None, x: float, y: float) -> list[float] | None:
    return None if plane is None else plane.latlon(x, y)


@dataclasses.dataclass(frozen=True, repr=False)
class ZoneResult(ShortRepr):
    """Outcome of `optimise_zone`.

    - `point`: (2,) km, the best point found; `value`: the criterion there, rad.
    - `success`: whether the best start converged; `steps`: its step count.
    - `points`, `values`, `successes`, `steps_per_start`: the same for every start; `reasons`:
      why each start ended ("converged", or the failure's reason).
    - `history`: (steps + 1, starts) criterion after each step, rad (with coverage: on the smooth
      edges the optimiser works on).
    - `radar`: None for J, else the index of the radar whose J_k was minimised.
    - `best_start`: the index of the reported start.
    - `in_view`: whether J was taken over the radars in view (True) or over all radars (False).
    - `seen_by`: how many radars see the reported point (all of them without coverage);
      `radars`: how many the scene has.
    - `message`: "" when the point is a finite optimum; else why not, in words (for example, that
      no point of the box is seen by every radar).
    - `names`: the radars' names; `kind`: the kind the criterion measures; `biases`: the kinds
      estimated together; `reference`: whether a reference sensor reports beside the radars;
      `coverage`: whether the scene limits the radars' instrumented range (`Scene.coverage`).
    - `floor`: the background floor (eq. 6) of the criterion, rad, or None where none bounds it
      (other kinds, a reference sensor).
    - `bounds`: (xmin, xmax, ymin, ymax) km, the box searched.
    - `plane`: the `TangentPlane` of a geodetic scenario (latitude and longitude of the points in
      `summary` and `as_dict`), or None; `optimise_zone` leaves it None, the caller who knows the
      scenario sets it (`dataclasses.replace`).
    """

    point: np.ndarray
    value: float
    success: bool
    steps: int
    points: np.ndarray
    values: np.ndarray
    successes: np.ndarray
    steps_per_start: np.ndarray
    history: np.ndarray
    radar: int | None
    best_start: int
    seconds: float
    reasons: tuple[str, ...] = ()  # per start: "converged", or why it failed (optimistix's message)
    in_view: bool = False
    seen_by: int = 0
    radars: int = 0
    message: str = ""
    names: tuple[str, ...] = ()
    kind: str = "azimuth"
    biases: tuple[str, ...] = ("azimuth",)
    reference: bool = False
    coverage: bool = False
    floor: float | None = None
    bounds: np.ndarray | None = None
    plane: TangentPlane | None = None

    @property
    def label(self) -> str:
        """The criterion's name: "J", "J_view", "J_k (radar NAME)", the kind named unless azimuth."""
        return criterion_label(
            None if self.radar is None else self.names[self.radar], self.kind, self.in_view
        )

    def _floor_relation(self, unit: str) -> str:
        """How the value compares with the background floor, or what is estimated without one."""
        if self.floor is None:
            return f"biases {', '.join(self.biases)}" + ("; reference sensor" if self.reference else "")
        floor = value_text(self.kind, self.floor, unit)
        excess = 100 * (self.value / self.floor - 1)
        if self.in_view and self.seen_by < self.radars:
            return (
                f"{excess:+.2f} % against the floor of all radars {floor}: {self.label} counts only the "
                f"{self.seen_by} radars that see it"
            )
        return f"{excess:.2f} % above the floor {floor}"

    def summary(self, unit: str = "deg") -> list[str]:
        """The result in lines of text, each indented two spaces: the best point (km, and lat/lon
        on a geodetic plane), how many radars see it, the criterion there in its display unit
        (`unit` for azimuth) against the background floor, and whether it converged; or why there
        is no zone.

        **Arguments:**

        - `unit`: the angle unit azimuth values are shown in (deg, arcmin, ...).

        **Returns:**

        A list of lines.
        """
        if self.message:
            lines = [f"  no zone: {self.message}"]
            if self.radar is None and not self.in_view:
                lines.append(
                    "  (--criterion J_view finds the best zone for the radars that see it, ignoring the others)"
                )
            return lines
        x, y = (float(v) for v in self.point)
        seen = (
            f"; seen by {self.seen_by} of {self.radars} radars"
            if self.coverage or self.seen_by < self.radars
            else ""
        )
        return [
            f"  best point: ({x:.1f}, {y:.1f}) km{_latlon_text(self.plane, x, y)}{seen}, "
            f"{self.label} = {value_text(self.kind, self.value, unit)} ({self._floor_relation(unit)}; "
            f"{self.steps} steps, {'converged' if self.success else 'NOT converged'})"
        ]

    def as_dict(self, unit: str = "deg") -> dict:
        """The result as JSON-ready data: the best point (km, lat/lon on a geodetic plane), the
        criterion, its value in library units and in its display unit (`unit` for azimuth), the
        floor (rad), convergence, coverage, and every start's end point, value and reason.

        **Arguments:**

        - `unit`: the angle unit azimuth values are shown in (deg, arcmin, ...).

        **Returns:**

        A dict of JSON types.
        """
        x, y = (float(v) for v in self.point)
        starts = [
            {
                "point_km": [float(a), float(b)],
                "point_lat_lon": _latlon(self.plane, float(a), float(b)),
                **value_entries(self.kind, v, unit),
                "reason": r,
            }
            for (a, b), v, r in zip(np.asarray(self.points), np.asarray(self.values), self.reasons)
        ]
        return {
            "point_km": [x, y],
            "point_lat_lon": _latlon(self.plane, x, y),
            "criterion": self.label,
            "kind": self.kind,
            "biases": list(self.biases),
            "in_view": self.in_view,
            **value_entries(self.kind, self.value, unit),
            "floor_rad": self.floor,
            "converged": bool(self.success),
            "seen_by": self.seen_by,
            "radars": self.radars,
            "message": self.message,
            "steps": int(self.steps),
            "starts": starts,
        }


@dataclasses.dataclass(frozen=True, repr=False)
class SitesResult(ShortRepr):
    """Outcome of `optimise_sites`.

    - `scene`: the optimised Scene (movable radars moved); `value`: its aggregate, rad (the true
      maximum for aggregate="max").
    - `initial_value`: the aggregate of the input scene, rad.
    - `success`: the best start converged and satisfies every constraint.
    - `movable`: indices of the moved radars; `sites`: (starts, movable, 2) km, each start's result.
    - `values`, `successes`, `feasible`, `steps`, `reasons`: per start (values are true
      aggregates, rad; reasons: "converged", or why the start failed).
    - `history`: (steps + 1, starts) optimised objective (surrogate plus penalties), rad.
    - `best_start`: the index of the reported start.
    - `in_view`: as for `ZoneResult`; `unseen_points`: at the reported sites, how many region
      points some radar does not see (the honest J is +inf there); `message`: "" or why the
      result is not a finite optimum, in words.
    - `initial_sites`: (movable, 2) km, the movable radars' sites in the input scene.
    - `radar`: None for J, else the index of the radar whose J_k was aggregated; `aggregate`:
      "mean" or "max"; `kind`, `biases`: as for `ZoneResult`.
    - `plane`: as for `ZoneResult` (set by the caller who knows the scenario).
    """

    scene: Scene
    value: float
    initial_value: float
    success: bool
    movable: tuple[int, ...]
    sites: np.ndarray
    values: np.ndarray
    successes: np.ndarray
    feasible: np.ndarray
    steps: np.ndarray
    history: np.ndarray
    best_start: int
    seconds: float
    reasons: tuple[str, ...] = ()  # per start: "converged", or why it failed (optimistix's message)
    in_view: bool = False
    unseen_points: int = 0
    message: str = ""
    initial_sites: np.ndarray | None = None
    radar: int | None = None
    aggregate: str = "mean"
    kind: str = "azimuth"
    biases: tuple[str, ...] = ("azimuth",)
    plane: TangentPlane | None = None

    @property
    def label(self) -> str:
        """The objective's name: "mean J", "worst-case J_k (radar NAME)", ..."""
        radar = None if self.radar is None else self.scene.names[self.radar]
        aggregate = "mean" if self.aggregate == "mean" else "worst-case"
        return f"{aggregate} {criterion_label(radar, self.kind, self.in_view)}"

    def _moves(self):
        """(name, from (2,) km, to (2,) km) of every movable radar."""
        new = np.asarray(self.scene.positions)[list(self.movable)]
        return [(self.scene.names[k], a, b) for k, a, b in zip(self.movable, self.initial_sites, new)]

    def summary(self, unit: str = "deg") -> list[str]:
        """The result in lines of text, each indented two spaces: a table of the moved radars
        (from, to, distance; lat/lon on a geodetic plane), the objective before and after in its
        display unit (`unit` for azimuth), how many starts converged and were feasible; or why
        there is no finite optimum.

        **Arguments:**

        - `unit`: the angle unit azimuth values are shown in (deg, arcmin, ...).

        **Returns:**

        A list of lines.
        """
        lines = [f"  {'radar':<8}{'from (x, y) km':>20}{'to (x, y) km':>22}{'moved':>11}"]
        for name, a, b in self._moves():
            lines.append(
                f"  {name:<8}{f'({a[0]:.1f}, {a[1]:.1f})':>20}{f'({b[0]:.1f}, {b[1]:.1f})':>22}"
                f"{np.hypot(*(b - a)):>8.1f} km"
            )
            if self.plane is not None:
                lines.append(f"  {'':<8}{self.plane.latlon_text(*a):>20}{self.plane.latlon_text(*b):>22}")
        if np.isfinite(self.initial_value):
            change = f"({100 * (self.value / self.initial_value - 1):+.2f} %)"
        else:
            change = (
                "(infinite at the initial sites: a radar on a region point, degenerate geometry, or region "
                "points that some radar does not see)"
            )
        before, after = (value_text(self.kind, v, unit) for v in (self.initial_value, self.value))
        starts = len(self.values)
        lines += [
            f"  {self.label}: {before} -> {after} {change}",
            f"  starts converged {int(self.successes.sum())}/{starts}, feasible {int(self.feasible.sum())}/"
            f"{starts}; reported start {'converged' if self.success else 'did NOT converge'}; "
            f"{self.seconds:.2f} s",
        ]
        if self.message:
            lines.append(f"  no finite optimum: {self.message}")
        return lines

    def as_dict(self, unit: str = "deg") -> dict:
        """The result as JSON-ready data: the criterion, each moved radar's sites (km, lat/lon on
        a geodetic plane), the objective before and after in library units and in its display
        unit (`unit` for azimuth), convergence, feasibility, reasons and unseen points.

        **Arguments:**

        - `unit`: the angle unit azimuth values are shown in (deg, arcmin, ...).

        **Returns:**

        A dict of JSON types.
        """
        moved = {
            name: {
                "from_km": a.tolist(),
                "to_km": b.tolist(),
                "from_lat_lon": _latlon(self.plane, *a),
                "to_lat_lon": _latlon(self.plane, *b),
            }
            for name, a, b in self._moves()
        }
        return {
            "criterion": self.label,
            "kind": self.kind,
            "biases": list(self.biases),
            "in_view": self.in_view,
            "moved": moved,
            **value_entries(self.kind, self.initial_value, unit, "initial_value"),
            **value_entries(self.kind, self.value, unit),
            "converged": bool(self.success),
            "feasible_starts": int(self.feasible.sum()),
            "reasons": list(self.reasons),
            "unseen_points": self.unseen_points,
            "message": self.message,
        }


def _traced_index(k: int | None):
    """A radar index as an array, so that it is traced (one compilation for every radar)."""
    return None if k is None else jnp.asarray(k, jnp.int32)


def visible_counts(scene: Scene, points, altitude=None) -> np.ndarray:
    """How many radars see each point, with sharp coverage.

    **Arguments:**

    - `scene`: the radars; `points`: (..., 2) km.
    - `altitude`: the target's altitude, km, for the radar horizon; None for no horizon limit.

    **Returns:**

    Integer counts, shape `points.shape[:-1]`: M everywhere for a scene without coverage.
    """
    return seen_at(scene, points, Coverage(altitude)).sum(-1)


def _box_seen_by_all(scene: Scene, bounds, altitude) -> bool:
    """Whether some point of the box (a 257 × 257 lattice of it) is seen by every radar."""
    x, y = np.linspace(bounds[0], bounds[1], 257), np.linspace(bounds[2], bounds[3], 257)
    lattice = np.stack(np.meshgrid(x, y), -1)
    return bool(visible_counts(scene, lattice, altitude).max() == scene.num_radars)


def _lattice_starts(bounds, count: int, key) -> np.ndarray:
    """`count` starts in the box: Halton points (deterministic) or uniform draws from `key`."""
    if key is None:
        unit = halton(count, 2)
    else:
        unit = np.asarray(jax.random.uniform(key, (count, 2)))
    lo, hi = bounds[[0, 2]], bounds[[1, 3]]
    return lo + (hi - lo) * unit


def optimise_zone(
    scene: Scene,
    bounds,
    radar: int | str | None = None,
    *,
    starts: int = 16,
    key: jax.Array | None = None,
    max_steps: int = 100,
    coverage: Coverage | None = None,
    altitude=None,
    transition: float | None = None,
    in_view: bool = False,
    progress: ProgressFn | None = None,
    devices=None,
    registration: Registration | None = None,
    criterion=None,
) -> ZoneResult:
    """The point of a box where J (or one radar's J_k) is smallest: where to observe.

    **Arguments:**

    - `scene`: the radars.
    - `bounds`: (xmin, xmax, ymin, ymax), km.
    - `radar`: None to minimise J (all biases); a radar's index or name for its J_k (for
      example, where a calibration flight for that radar should fly).
    - `starts`: number of starts (Halton points of the box, or uniform draws from `key`).
    - `key`: a `jax.random` key for random starts; None for deterministic ones.
    - `max_steps`: BFGS steps per start.
    - `coverage` (or `altitude`): where the radars see (see `J`), with sharp edges: values are
      reported with them.
    - `transition`: the optimiser's own setting, not part of the question: with coverage it
      works on smooth visibility edges this wide, km (default `DEFAULT_TRANSITION_KM`, 2 km), so
      that gradients exist. A smooth edge raises J inside it too, so an
      optimum on a coverage edge (frequent for the honest J) is found a few widths inside it, at
      a sharp J no higher than the smooth J's minimum.
    - `in_view`: for J: False (default) minimises the honest J over all radars, +inf wherever a
      radar does not see the point; when no point of the box is seen by every radar the result
      says so (success False, `message`) instead of reporting a point on a coverage fringe.
      True minimises J over the radars in view, a one-zone view that ignores the others.
    - `progress`: called as `progress(steps, max_steps, best_normalised_value)`.
    - `devices`: split the starts over these devices (`jax.sharding`; default: `jax.local_devices()`).
    - `registration`: what is estimated together (a `Registration`: the kinds, the velocity for
      "time", a reference sensor); default azimuth biases alone.
    - `criterion`: a `Criterion` or its text (J, J:KIND, J_view, J_k[:KIND]=RADAR) instead of
      `radar` and `in_view`.

    **Returns:**

    A `ZoneResult` (values in the criterion's kind's library unit).
    """
    started = time.perf_counter()
    starts, max_steps = check_count(starts, "starts"), check_count(max_steps, "max_steps")
    b = check_bounds(bounds)
    registration, k, kind, in_view = design_request(scene, registration, criterion, radar, in_view)
    dtype = scene.dtype
    smooth_cover, report_cover = _covers(scene, coverage, altitude, transition)
    altitude = report_cover.altitude
    problem = _ZoneProblem(
        scene,
        jnp.asarray(b, dtype),
        criterion_floor(scene, k, kind),
        _traced_index(k),
        registration,
        smooth_cover,
        report_cover,
        bool(in_view),
        kind,
    )
    # Padded here (the driver freezes and drops the copies), so that every step below works on one
    # shape per bucket of start counts, and compiles once for all of them.
    # The starts in NumPy (eager jax.numpy here would compile a program per operation).
    bucket = start_bucket(starts)
    x0 = pad_starts(_lattice_starts(b, starts, key), bucket).astype(dtype)
    solved = _solve(
        _zone_fn,
        _zone_report,
        problem,
        box_to_unconstrained(x0, b.astype(dtype)),
        starts,
        max_steps=max_steps,
        progress=progress,
        devices=devices,
        cheap=True,  # one point per start
    )
    points, values = solved.where, solved.values
    finite = np.isfinite(values)
    best = int(np.argmin(np.where(finite, values, np.inf)))
    message = (
        ""
        if finite.any()
        else _zone_message(scene, b, altitude, registration, honest=k is None and not in_view)
    )
    return ZoneResult(
        point=points[best],
        value=float(values[best]),
        success=bool(solved.success[best]) and bool(finite[best]),
        steps=int(solved.steps[best]),
        points=points,
        values=values,
        successes=np.asarray(solved.success) & finite,
        reasons=solved.reasons,
        steps_per_start=np.asarray(solved.steps),
        history=_unlog(solved.history, float(problem.floor)),
        radar=k,
        best_start=best,
        seconds=time.perf_counter() - started,
        in_view=bool(in_view),
        seen_by=int(visible_counts(scene, points[best], altitude)),
        radars=scene.num_radars,
        message=message,
        names=tuple(scene.names),
        kind=kind,
        biases=tuple(registration.kinds),
        reference=registration.reference is not None,
        coverage=bool(scene.coverage),
        floor=background_floor(scene, registration, k),
        bounds=b,
    )


def _zone_message(scene: Scene, bounds, altitude, registration, honest: bool) -> str:
    """Why the criterion is infinite at every start's end point, in words: the coverage (where
    `honest`, the honest J over all radars), what one zone cannot tell apart, or the geometry."""
    if honest and not _box_seen_by_all(scene, bounds, altitude):
        return (
            f"no point of the box is seen by all {scene.num_radars} radars: a campaign needs several "
            "zones (azacc optimise zones)"
        )
    centre = [(bounds[0] + bounds[1]) / 2, (bounds[2] + bounds[3]) / 2]
    one_zone = one_zone_reason(scene, centre, registration, "in the box", Coverage(altitude))
    return one_zone or (
        "the criterion is infinite at every start's end point (on a radar, collinear with "
        "the radars, or not seen by the radars it needs): try more starts or another box"
    )


def _covers(scene: Scene, coverage, altitude, transition) -> tuple[Coverage, Coverage]:
    """(coverage to optimise on, coverage to report with): `optimiser_coverage`."""
    altitude, transition = optimiser_coverage(scene, coverage, altitude, transition)
    return Coverage(altitude, transition), Coverage(altitude, 0.0)


def _movable_indices(scene: Scene, movable) -> tuple[int, ...]:
    if isinstance(movable, (str, int, np.integer)):
        movable = [movable]
    indices = tuple(sorted({scene.index(r) for r in movable}))
    if not indices:
        raise ValueError("nothing is movable: name at least one radar in movable")
    return indices


def sites_objective(
    scene: Scene,
    region,
    weights=None,
    *,
    aggregate: str = "mean",
    radar=None,
    smooth: bool = False,
    p: float = DEFAULT_P,
    cover: Coverage | None = None,
    in_view: bool = False,
    registration: Registration | None = None,
    kind: str | None = None,
    schedule: Schedule = BALANCED,
):
    """The aggregate that `optimise_sites` minimises (smooth=True) and reports (smooth=False):
    of J (radar None; over all radars, or over those in view with `in_view`) or of J_k of the
    radar index `radar` (an int or a traced integer array), of `kind` of `registration`, on the
    checked `schedule` (`checked_schedule`; the optimisers' is balanced)."""
    values = criterion_values(scene, region, radar, cover, in_view, registration, kind, schedule)
    return aggregate_values(values, weights, aggregate, smooth=smooth, p=p)


def optimise_sites(
    scene: Scene,
    movable,
    bounds,
    region,
    weights=None,
    aggregate: str = "mean",
    *,
    radar: int | str | None = None,
    min_separation: float = 0.0,
    allowed=None,
    starts: int = 32,
    key: jax.Array | None = None,
    max_steps: int = 200,
    p: float = DEFAULT_P,
    coverage: Coverage | None = None,
    altitude=None,
    transition: float | None = None,
    in_view: bool = False,
    progress: ProgressFn | None = None,
    devices=None,
    registration: Registration | None = None,
    criterion=None,
) -> SitesResult:
    """Move some radars inside a box so that the aggregate of J over a region is smallest.

    To site a *new* radar, append it to the scene (any position) and name it in `movable`.

    **Arguments:**

    - `scene`: the radars.
    - `movable`: index or name of a radar, or a sequence of them: the radars that may move.
    - `bounds`: (xmin, xmax, ymin, ymax) km, the box every movable radar stays in.
    - `region`: points of the region of interest, (P, 2) km; `weights`: traffic weights (P,).
    - `aggregate`: "mean" or "max" (optimised through the smooth power mean of order `p`, see
      `region_objective`; the true maximum is reported).
    - `radar`: None to aggregate J; a radar's index or name to aggregate its J_k instead.
    - `min_separation`: least distance between a movable radar and any other radar, km.
    - `allowed`: vertices (V, 2) km of a polygon the movable radars must stay in (land, an
      airport's grounds), or None.
    - `starts`, `key`: number of starts; Halton points of the box (and the scene's own sites as
      the first start when they are feasible) or, with a `jax.random` key, uniform draws.
    - `max_steps`: BFGS steps per start. `coverage` (or `altitude`), `transition`, `progress`: as for
      `optimise_zone`.
    - `in_view`: for J: False (default) aggregates the honest J over all radars, +inf at a region
      point that some radar does not see (the result then says so: success False, `message`);
      True aggregates J over the radars in view of each point.
    - `devices`: split the starts over these devices (default: `jax.local_devices()`).
    - `registration`, `criterion`: what is estimated together and the criterion, as for
      `optimise_zone` (site a radar for range, gain or time registration, or with ADS-B).

    **Returns:**

    A `SitesResult` (values in the criterion's kind's library unit).
    """
    started = time.perf_counter()
    starts, max_steps = check_count(starts, "starts"), check_count(max_steps, "max_steps")
    idx = _movable_indices(scene, movable)
    b = check_bounds(bounds)
    region, weights = check_region(region, weights)
    check_aggregate(aggregate)
    registration, k, kind, in_view = design_request(scene, registration, criterion, radar, in_view)
    min_separation = check_separation(min_separation)
    polygon = None if allowed is None else check_polygon(allowed)
    smooth_cover, report_cover = _covers(scene, coverage, altitude, transition)
    altitude = report_cover.altitude
    options = dict(
        aggregate=aggregate, p=float(p), min_separation=float(min_separation), in_view=bool(in_view)
    )
    options.update(cover=report_cover, smooth_cover=smooth_cover)
    problem = _sites_problem(scene, idx, b, region, weights, (registration, k, kind), polygon, **options)
    x0 = _site_starts(scene, idx, b, polygon, float(min_separation), starts, key)
    count = len(x0)
    bucket = start_bucket(count)  # padded here: one shape, one compilation, per bucket
    u0 = box_to_unconstrained(pad_starts(x0, bucket).astype(scene.dtype), b.astype(scene.dtype))
    solved = _solve(
        _sites_fn, _sites_report, problem, u0, count, max_steps=max_steps, progress=progress, devices=devices
    )
    sites, values = solved.where, solved.values  # sites (S, n_mov, 2) km
    feasible = np.array([_feasible(scene, idx, s, min_separation, polygon) for s in sites])
    best = int(np.argmin(np.where(feasible & np.isfinite(values), values, np.inf)))
    positions = np.asarray(scene.positions).copy()
    positions[list(idx)] = sites[best]
    best_scene = scene.replace(positions=positions)
    unseen, used = _unseen_points(best_scene, region, weights, altitude)
    honest = k is None and not in_view
    message = "" if np.isfinite(values[best]) else _sites_message(unseen, used, scene.num_radars, honest)
    return SitesResult(
        scene=best_scene,
        value=float(values[best]),
        initial_value=_reported_aggregate(problem, scene, region, weights),
        success=bool(solved.success[best] and feasible[best] and np.isfinite(values[best])),
        movable=idx,
        sites=sites,
        values=values,
        successes=np.asarray(solved.success) & np.isfinite(values),
        reasons=solved.reasons,
        feasible=feasible,
        steps=np.asarray(solved.steps),
        history=_unlog(solved.history, float(problem.floor)),
        best_start=best,
        seconds=time.perf_counter() - started,
        in_view=bool(in_view),
        unseen_points=unseen,
        message=message,
        initial_sites=np.asarray(scene.positions)[list(idx)],
        radar=k,
        aggregate=aggregate,
        kind=kind,
        biases=tuple(registration.kinds),
    )


def _sites_problem(
    scene: Scene, idx, bounds, region, weights, question, polygon=None, **fields
) -> "_SitesProblem":
    """The culled (`_culled`) `_SitesProblem` of checked arguments (`optimise_sites`,
    `site_landscape`): `question` is (registration, radar index or None, kind), `fields` the
    problem's static fields (aggregate, p, min_separation, cover, smooth_cover, in_view)."""
    registration, k, kind = question
    dtype = scene.dtype
    problem = _SitesProblem(
        scene=scene,
        region=region.astype(dtype),
        weights=weights,
        bounds=jnp.asarray(bounds, dtype),
        polygon=None if polygon is None else jnp.asarray(polygon, dtype),
        floor=criterion_floor(scene, k, kind),
        radar=_traced_index(k),
        registration=registration,
        kind=kind,
        idx=idx,
        **fields,
    )
    return _culled(problem, weights)


def _reported_aggregate(problem: "_SitesProblem", scene: Scene, region, weights) -> float:
    """The aggregate that `optimise_sites` reports (sharp coverage, no surrogate) of `problem`'s
    question for `scene`, over the whole region (no tiles), rad; the criterion's radar is the
    problem's traced index, so one program serves every radar."""
    return float(_whole_region_aggregate(problem, scene, region, weights))


# One program (J and its aggregate), not J's and one per eager operation of the aggregate; it
# runs once per call.
@quick_jit
def _whole_region_aggregate(problem: "_SitesProblem", scene: Scene, region, weights):
    return sites_objective(
        scene,
        region,
        weights,
        aggregate=problem.aggregate,
        radar=problem.radar,
        cover=problem.cover,
        in_view=problem.in_view,
        registration=problem.registration,
        kind=problem.kind,
    )


def _unseen_points(scene: Scene, region, weights, altitude) -> tuple[int, int]:
    """(how many of the region's used points some radar of `scene` does not see, how many points
    are used: every point, or those of positive weight)."""
    seen = visible_counts(scene, np.asarray(region), altitude)
    used = np.ones(len(seen), bool) if weights is None else np.asarray(weights) > 0
    return int(np.count_nonzero(used & (seen < scene.num_radars))), int(used.sum())


def _sites_message(unseen: int, used: int, radars: int, honest: bool) -> str:
    """Why the aggregate is infinite at every start's sites, in words; `honest`: whether the
    criterion is the honest J over all radars."""
    if honest and unseen:
        return (
            f"{unseen} of the region's {used} points are not seen by all {radars} radars at "
            "every start's sites, so the honest J is infinite there: shrink the region to where "
            "every radar sees, or take J over the radars in view (in_view=True, --criterion J_view)"
        )
    return (
        "the aggregate is infinite at every start's sites (a radar on a region point, "
        "collinear geometry, or region points that the radars it needs do not see)"
    )


@dataclasses.dataclass(frozen=True)
class _Solved:
    y: np.ndarray  # per start, the unconstrained end point
    where: np.ndarray  # its point or sites, km
    values: np.ndarray  # the reported criterion there (sharp coverage), rad
    success: np.ndarray
    steps: np.ndarray
    reasons: tuple[str, ...]
    history: np.ndarray  # (steps + 1, starts), the optimised log objective


def _solve(fn, report, problem, u0, count: int, **options) -> _Solved:
    """`multistart_minimise` on `problem` from the padded starts `u0` (`count` of them real), and
    `report(u, problem)` -> (points or sites, values) on the padded end points: one shape for
    every start count of the bucket, so one compilation."""
    progress = options.pop("progress", None)
    if progress is not None:  # the solver's value is the log; progress reports objective / floor

        def progress_of_log(steps, total, best, progress=progress):
            with np.errstate(over="ignore"):
                progress(steps, total, float(np.exp(best)))

        options["progress"] = progress_of_log
    solved = multistart_minimise(fn, u0, problem, count=count, **options)
    padded = jnp.asarray(pad_starts(solved.y, len(u0)))
    where, values = (np.asarray(a)[:count] for a in report(padded, problem))
    return _Solved(solved.y, where, values, solved.success, solved.steps, solved.reasons, solved.history)


def _unlog(history, floor: float) -> np.ndarray:
    """The optimised log(objective / floor) (plus penalties) back in rad: a penalty that large
    overflows to +inf, which is what it is."""
    with np.errstate(over="ignore"):
        return floor * np.exp(np.asarray(history))


class _ZoneProblem(eqx.Module):
    scene: Scene
    bounds: jax.Array
    floor: jax.Array
    radar: jax.Array | None  # traced: one compilation for every radar
    registration: Registration
    cover: Coverage = eqx.field(static=True, default=Coverage())  # optimisation: smooth edges
    report_cover: Coverage = eqx.field(static=True, default=Coverage())  # reports: sharp coverage
    in_view: bool = eqx.field(static=True, default=False)
    kind: str = eqx.field(static=True, default="azimuth")

    def values(self, points, cover: Coverage):
        return criterion_values(
            self.scene, points, self.radar, cover, self.in_view, self.registration, self.kind
        )


def _zone_fn(u, problem: _ZoneProblem):
    point = unconstrained_to_box(u, problem.bounds)
    value = problem.values(point, problem.cover)
    return jnp.log(value / problem.floor)


@quick_jit  # runs once per call
def _zone_report(u, problem: _ZoneProblem):
    """(points km, the criterion there with sharp coverage, rad) of every start."""
    points = unconstrained_to_box(u, problem.bounds)
    values = problem.values(points, problem.report_cover)
    return points, values


class _SitesProblem(eqx.Module):
    scene: Scene
    region: jax.Array
    weights: jax.Array | None
    bounds: jax.Array
    polygon: jax.Array | None
    floor: jax.Array
    radar: jax.Array | None  # traced: one compilation for every radar
    registration: Registration
    idx: tuple[int, ...] = eqx.field(static=True)
    aggregate: str = eqx.field(static=True)
    p: float = eqx.field(static=True)
    min_separation: float = eqx.field(static=True)
    cover: Coverage = eqx.field(static=True, default=Coverage())  # reports: sharp coverage
    smooth_cover: Coverage = eqx.field(static=True, default=Coverage())  # optimisation
    in_view: bool = eqx.field(static=True, default=False)
    tiles: RegionTiles | None = None  # the region culled (see `_culled`), or None
    slot: int | None = eqx.field(static=True, default=None)  # J_k's radar in the tiles' views
    kind: str = eqx.field(static=True, default="azimuth")

    def place(self, u) -> Scene:
        return self.place_sites(unconstrained_to_box(u, self.bounds))

    def place_sites(self, sites) -> Scene:
        return self.scene.replace(positions=self.scene.positions.at[jnp.asarray(self.idx)].set(sites))

    def aggregate_of(self, scene: Scene, smooth: bool):
        """The smooth surrogate on smooth coverage (smooth=True) or the reported aggregate."""
        if self.tiles is not None:
            cover = self.smooth_cover if smooth else self.cover
            values = tiled_criterion(scene, self.tiles, self.slot, cover, self.in_view, moving=len(self.idx))
            weights = self.tiles.weights.astype(values.dtype)
            return aggregate_values(
                values.reshape(-1),
                weights.reshape(-1),
                self.aggregate,
                smooth=smooth and self.aggregate == "max",
                p=self.p,
            )
        return sites_objective(
            scene,
            self.region,
            self.weights,
            aggregate=self.aggregate,
            radar=self.radar,
            smooth=smooth and self.aggregate == "max",
            p=self.p,
            cover=self.smooth_cover if smooth else self.cover,
            in_view=self.in_view,
            registration=self.registration,
            kind=self.kind,
        )

    def penalties(self, positions):
        total = jnp.zeros((), positions.dtype)
        if self.min_separation > 0:
            total = total + separation_violation(positions, self.idx, self.min_separation)
        if self.polygon is not None:
            outside = jnp.maximum(polygon_signed_distance(positions[jnp.asarray(self.idx)], self.polygon), 0)
            total = total + jnp.sum(outside**2)
        return total


def _culled(problem: _SitesProblem, weights) -> _SitesProblem:
    """`problem` with its region in tiles (`region_tiles`): each tile with only the radars that
    can reach it where that is exact (J over the radars in view, or one radar's J_k; the honest
    J needs every radar), the movable radars and the criterion's radar first in every tile."""
    if select_solver(problem.registration) is not Solver.CLOSED_FORM:
        return problem  # the region's tiles hold the closed form's criterion
    k = None if problem.radar is None else int(problem.radar)
    always = list(problem.idx) + ([] if k is None or k in problem.idx else [k])
    wide = problem.smooth_cover if problem.smooth_cover.transition > 0 else problem.cover
    cull = k is not None or problem.in_view
    tiles = region_tiles(problem.scene, np.asarray(problem.region), weights, wide, always, cull=cull)
    slot = None if k is None else always.index(k)
    return dataclasses.replace(problem, tiles=tiles, slot=slot)


def _sites_fn(u, problem: _SitesProblem):
    moved = problem.place(u)
    objective = jnp.log(problem.aggregate_of(moved, smooth=True) / problem.floor)
    return objective + _PENALTY * problem.penalties(moved.positions)


@quick_jit  # runs once per call
def _sites_report(u, problem: _SitesProblem):
    """(sites km, the true aggregate there: no surrogate, no penalty, rad) of every start."""
    values = jax.vmap(lambda v: problem.aggregate_of(problem.place(v), smooth=False))(u)
    return unconstrained_to_box(u, problem.bounds), values


def _site_starts(scene: Scene, idx, bounds, polygon, min_separation: float, starts: int, key) -> np.ndarray:
    """(starts, len(idx), 2) starting sites in the box and polygon: the scene's own first when
    they satisfy every constraint, then quasi-random ones (the penalties handle separation)."""
    n_mov = len(idx)
    lo, hi = bounds[[0, 2]], bounds[[1, 3]]
    own = np.asarray(scene.positions)[list(idx)]
    candidates = []
    if np.all((own >= lo) & (own <= hi)) and _feasible(scene, idx, own, min_separation, polygon):
        candidates.append(own)
    draws = 8 * starts + 64
    if key is None:
        unit = halton(draws, 2 * n_mov).reshape(draws, n_mov, 2)
    else:
        unit = np.asarray(jax.random.uniform(key, (draws, n_mov, 2)))
    for s in lo + (hi - lo) * unit:
        if len(candidates) >= starts:
            break
        if polygon is None or _inside(s, polygon).all():
            candidates.append(s)
    if not candidates:
        raise ValueError("no start lies in both the bounds and the allowed polygon: do they overlap?")
    return np.stack(candidates)


def _inside(points, polygon) -> np.ndarray:
    """Whether each point (..., 2) km lies in the polygon, to the feasibility tolerance (NumPy)."""
    points, polygon = np.asarray(points, np.float64), np.asarray(polygon, np.float64)
    return polygon_signed_distance(points, polygon) <= _FEASIBILITY_TOL_KM


def _feasible(scene: Scene, idx, sites, min_separation, polygon) -> bool:
    positions = np.asarray(scene.positions).copy()
    positions[list(idx)] = sites
    if min_separation > 0:
        for i in idx:
            d = np.hypot(*(positions - positions[i]).T)
            d[i] = np.inf
            if d.min() < min_separation - _FEASIBILITY_TOL_KM:
                return False
    return polygon is None or bool(_inside(sites, polygon).all())


def landscape_axes(bounds, region, count: int = 81) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) km: `count` (or a few more) candidate sites per axis over `bounds`, none on a line of
    the region's points.

    A radar exactly on a point of the region has an infinite criterion there (its own azimuth is
    undefined), so a landscape whose nodes fall on the region's lattice is +inf at isolated nodes
    that no optimiser visits. Each axis takes the first count (from `count` up) whose nodes stay
    at least 5 % of a step away from every coordinate of the region.
    """
    bounds = check_bounds(bounds)
    region = np.asarray(region, dtype=np.float64).reshape(-1, 2)

    def axis(lo, hi, avoid):
        avoid = np.unique(avoid)
        for n in range(count, count + 64):
            nodes = np.linspace(lo, hi, n)
            gap = np.abs(nodes[:, None] - avoid[None, :]).min(initial=np.inf)
            if gap >= 0.05 * (hi - lo) / max(n - 1, 1):
                return nodes
        return np.linspace(lo, hi, count)  # a region dense enough to meet every count: no choice

    return axis(bounds[0], bounds[1], region[:, 0]), axis(bounds[2], bounds[3], region[:, 1])


@eqx.filter_jit
def _landscape(problem: _SitesProblem, candidates):
    def one(site):
        return problem.aggregate_of(problem.place_sites(site[None]), smooth=False)

    return jax.lax.map(one, candidates, batch_size=256)


def site_landscape(
    scene: Scene,
    movable: int | str,
    x,
    y,
    region,
    weights=None,
    aggregate: str = "mean",
    *,
    radar: int | str | None = None,
    coverage: Coverage | None = None,
    altitude=None,
    in_view: bool = False,
    registration: Registration | None = None,
    criterion=None,
) -> np.ndarray:
    """The aggregate over `region` with one radar moved to every node of the mesh of `x`, `y`.

    This is exhaustive search: what `optimise_sites` avoids, and what checks it.

    **Arguments:** as `optimise_sites` (`coverage` or `altitude`, `in_view`, `registration`,
    `criterion` included; a sharp coverage, as `optimise_sites` reports its values), with `x` (nx,) and `y` (ny,) km the candidate sites of
    the radar `movable`.

    **Returns:**

    (ny, nx) aggregate values, in the criterion's kind's library unit (the true maximum for
    aggregate="max").
    """
    (idx,) = _movable_indices(scene, movable)
    region, weights = check_region(region, weights)
    check_aggregate(aggregate)
    registration, k, kind, in_view = design_request(scene, registration, criterion, radar, in_view)
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    bounds = np.array([x.min(), x.max(), y.min(), y.max()])  # unused by place_sites
    options = dict(aggregate=aggregate, p=DEFAULT_P, min_separation=0.0, in_view=bool(in_view))
    options.update(cover=Coverage(sharp_question(coverage, altitude), 0.0))
    problem = _sites_problem(scene, (idx,), bounds, region, weights, (registration, k, kind), **options)
    candidates = jnp.asarray(np.stack(np.meshgrid(x, y), -1).reshape(-1, 2), scene.dtype)
    return np.asarray(_landscape(problem, candidates)).reshape(y.size, x.size)
