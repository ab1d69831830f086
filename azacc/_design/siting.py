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

from .._engine.covariance import Coverage, visibility
from .._engine.requests import Registration, Solver, select_solver
from .._engine.scene import Scene
from .._limits import check_count
from .._maps.culling import RegionTiles, region_tiles, tiled_criterion
from .._results import ShortRepr
from .constraints import (
    box_to_unconstrained,
    check_bounds,
    check_polygon,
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
)
from .optimise import ProgressFn, multistart_minimise, pad_starts, start_bucket

# Quadratic penalty weight, per km² of constraint violation, on the objective normalised to ~1.
_PENALTY = 1e3
# Tolerances of the exact feasibility check after optimisation, km.
_FEASIBILITY_TOL_KM = 1e-3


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
    points = np.asarray(points, dtype=np.float64)
    cover = Coverage(altitude, 0.0)
    pos = np.asarray(scene.positions, dtype=np.float64)
    count = np.zeros(points.shape[:-1], dtype=int)
    for k in range(scene.num_radars):
        r2 = jnp.asarray(np.sum((points - pos[k]) ** 2, axis=-1), scene.dtype)
        v = visibility(scene, k, r2, cover)
        count += 1 if v is None else (np.asarray(v) > 0).astype(int)
    return count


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
    - `altitude`, `transition`: coverage (see `J`). With coverage the optimiser works on smooth
      visibility edges of width `transition` (default `DEFAULT_TRANSITION_KM`) so that gradients
      exist; values are reported with sharp coverage. A smooth edge raises J inside it too, so an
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
    smooth_cover, report_cover = _covers(scene, altitude, transition)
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
    bucket = start_bucket(starts)
    x0 = jnp.asarray(pad_starts(_lattice_starts(b, starts, key), bucket), dtype)
    solved = _solve(
        _zone_fn,
        _zone_report,
        problem,
        box_to_unconstrained(x0, problem.bounds),
        starts,
        max_steps=max_steps,
        progress=progress,
        devices=devices,
        cheap=True,  # one point per start
    )
    floor = float(problem.floor)
    points, values = solved.where, solved.values
    finite = np.isfinite(values)
    best = int(np.argmin(np.where(finite, values, np.inf)))
    message = ""
    if not finite.any():
        m = scene.num_radars
        if k is None and not in_view and not _box_seen_by_all(scene, b, altitude):
            message = (
                f"no point of the box is seen by all {m} radars: a campaign needs several zones "
                "(azacc optimise zones)"
            )
        else:
            message = (
                "the criterion is infinite at every start's end point (on a radar, collinear with "
                "the radars, or not seen by the radars it needs): try more starts or another box"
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
        history=_unlog(solved.history, floor),
        radar=k,
        best_start=best,
        seconds=time.perf_counter() - started,
        in_view=bool(in_view),
        seen_by=int(visible_counts(scene, points[best], altitude)),
        radars=scene.num_radars,
        message=message,
    )


# Width of the smooth visibility edges on which the optimisers work when there is coverage, km.
DEFAULT_TRANSITION_KM = 2.0


def _covers(scene: Scene, altitude, transition) -> tuple[Coverage, Coverage]:
    """(coverage to optimise on, coverage to report with)."""
    if transition is None:
        transition = DEFAULT_TRANSITION_KM if (scene.coverage or altitude is not None) else 0.0
    if not (transition >= 0 and np.isfinite(transition)):
        raise ValueError(f"transition must be a width ≥ 0 km; got {transition}")
    return Coverage(altitude, float(transition)), Coverage(altitude, 0.0)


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
):
    """The aggregate that `optimise_sites` minimises (smooth=True) and reports (smooth=False):
    of J (radar None; over all radars, or over those in view with `in_view`) or of J_k of the
    radar index `radar` (an int or a traced integer array), of `kind` of `registration`."""
    values = criterion_values(scene, region, radar, cover, in_view, registration, kind)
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
    - `max_steps`: BFGS steps per start. `altitude`, `transition`, `progress`: as for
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
    if not (np.isfinite(min_separation) and min_separation >= 0):
        raise ValueError(f"min_separation must be a finite distance ≥ 0 km; got {min_separation}")
    polygon = None if allowed is None else check_polygon(allowed)
    smooth_cover, report_cover = _covers(scene, altitude, transition)
    dtype = scene.dtype
    problem = _SitesProblem(
        scene=scene,
        region=region.astype(dtype),
        weights=weights,
        bounds=jnp.asarray(b, dtype),
        polygon=None if polygon is None else jnp.asarray(polygon, dtype),
        floor=criterion_floor(scene, k, kind),
        radar=_traced_index(k),
        registration=registration,
        kind=kind,
        idx=idx,
        aggregate=aggregate,
        p=float(p),
        min_separation=float(min_separation),
        cover=report_cover,
        smooth_cover=smooth_cover,
        in_view=bool(in_view),
    )
    problem = _culled(problem, weights)
    x0 = _site_starts(scene, idx, b, polygon, float(min_separation), starts, key)
    count = len(x0)
    bucket = start_bucket(count)  # padded here: one shape, one compilation, per bucket
    u0 = box_to_unconstrained(jnp.asarray(pad_starts(x0, bucket), dtype), problem.bounds)
    solved = _solve(
        _sites_fn, _sites_report, problem, u0, count, max_steps=max_steps, progress=progress, devices=devices
    )
    sites, values = solved.where, solved.values  # sites (S, n_mov, 2) km
    floor = float(problem.floor)
    feasible = np.array([_feasible(scene, idx, s, min_separation, polygon) for s in sites])
    ranked = np.where(feasible & np.isfinite(values), values, np.inf)
    best = int(np.argmin(ranked))
    positions = np.asarray(scene.positions).copy()
    positions[list(idx)] = sites[best]
    best_scene = scene.replace(positions=positions)
    initial = float(
        sites_objective(
            scene,
            region,
            weights,
            aggregate=aggregate,
            radar=k,
            cover=report_cover,
            in_view=in_view,
            registration=registration,
            kind=kind,
        )
    )
    m = scene.num_radars
    seen = visible_counts(best_scene, np.asarray(region), altitude)
    used = np.ones(len(seen), bool) if weights is None else np.asarray(weights) > 0
    unseen = int(np.count_nonzero(used & (seen < m)))
    message = ""
    if not np.isfinite(values[best]):
        if k is None and not in_view and unseen:
            message = (
                f"{unseen} of the region's {int(used.sum())} points are not seen by all {m} radars at "
                "every start's sites, so the honest J is infinite there: shrink the region to where "
                "every radar sees, or take J over the radars in view (in_view=True, --criterion J_view)"
            )
        else:
            message = (
                "the aggregate is infinite at every start's sites (a radar on a region point, "
                "collinear geometry, or region points that the radars it needs do not see)"
            )
    return SitesResult(
        scene=best_scene,
        value=float(values[best]),
        initial_value=initial,
        success=bool(solved.success[best] and feasible[best] and np.isfinite(values[best])),
        movable=idx,
        sites=sites,
        values=values,
        successes=np.asarray(solved.success) & np.isfinite(values),
        reasons=solved.reasons,
        feasible=feasible,
        steps=np.asarray(solved.steps),
        history=_unlog(solved.history, floor),
        best_start=best,
        seconds=time.perf_counter() - started,
        in_view=bool(in_view),
        unseen_points=unseen,
        message=message,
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


@eqx.filter_jit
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


@eqx.filter_jit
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
    return (
        np.asarray(polygon_signed_distance(jnp.asarray(points), jnp.asarray(polygon))) <= _FEASIBILITY_TOL_KM
    )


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
    altitude=None,
    in_view: bool = False,
    registration: Registration | None = None,
    criterion=None,
) -> np.ndarray:
    """The aggregate over `region` with one radar moved to every node of the mesh of `x`, `y`.

    This is exhaustive search: what `optimise_sites` avoids, and what checks it.

    **Arguments:** as `optimise_sites` (`in_view`, `registration`, `criterion` included), with `x`
    (nx,) and `y` (ny,) km the candidate sites of the radar `movable`.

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
    dtype = scene.dtype
    problem = _SitesProblem(
        scene=scene,
        region=region.astype(dtype),
        weights=weights,
        bounds=jnp.asarray(bounds, dtype),
        polygon=None,
        floor=criterion_floor(scene, k, kind),
        radar=_traced_index(k),
        registration=registration,
        kind=kind,
        idx=(idx,),
        aggregate=aggregate,
        p=DEFAULT_P,
        min_separation=0.0,
        cover=Coverage(altitude, 0.0),
        in_view=bool(in_view),
    )
    problem = _culled(problem, weights)
    candidates = jnp.asarray(np.stack(np.meshgrid(x, y), -1).reshape(-1, 2), dtype)
    return np.asarray(_landscape(problem, candidates)).reshape(y.size, x.size)
