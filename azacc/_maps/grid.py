"""J and J_k over the mesh of two coordinate axes, evaluated tile by tile in bounded memory."""

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._engine.biases import criterion_unit, display_unit, to_display
from .._engine.covariance import criteria_flat, radar_loop, trace_flat
from .._engine.coverage import Coverage, coverage_of, reach, visibility
from .._engine.criterion import Criterion, criterion_label
from .._engine.geodesy import TangentPlane
from .._engine.identifiability import one_zone_reason
from .._engine.information import kind_variances
from .._engine.requests import (
    Instants,
    Registration,
    Schedule,
    Solver,
    registration_of,
    schedule_name,
    schedule_of,
    select_solver,
)
from .._engine.scene import Scene
from .._engine.schedule import checked_schedule, scans_variances
from .._engine.sensors import Scans
from .._memory import check_memory
from .._results import ShortRepr
from .._sharding import batch_sharding, constrain, shard_count
from .._units import from_rad
from .culling import box_distances, view_scene

DEFAULT_TILE_POINTS = 1 << 20


@dataclasses.dataclass(frozen=True, repr=False)
class GridMap(ShortRepr):
    """J (and optionally J_k) on a grid; arrays are NumPy, indexed [iy, ix].

    **Fields:**

    - `x`: (nx,) km, `y`: (ny,) km, the grid axes.
    - `J`: (ny, nx) rad.
    - `J_k`: (ny, nx, M) rad, or None when not computed.
    - `names`: the radars' names; `positions`: (M, 2) km.
    - `visible`: (ny, nx) number of radars that see each point, or None without coverage.
    - `biases`: the kinds estimated together; `kind`: the kind J and J_k measure, in its library
      unit (rad, km, 1, s).
    - `reference`: whether a reference sensor (ADS-B) reports beside the radars: one radar that
      sees a point then suffices (`needs`, `too_few`).
    - `in_view`: with coverage, whether J sums over the radars that see each point only (True)
      or over all radars, +inf where any does not see (False, the honest J; see `J`).

    What the map describes, for the files it is saved to (each None when unknown):

    - `scenario`: the scenario's name; `altitude`: the target altitude of the coverage, km;
      `schedule`: "balanced" (the closed form (8)) or "exact" (eq. (5), the real scan instants);
      `plane`: the `TangentPlane` of a geodetic scenario (latitude and longitude of the points).
    """

    x: np.ndarray
    y: np.ndarray
    J: np.ndarray
    J_k: np.ndarray | None
    names: tuple[str, ...]
    positions: np.ndarray
    visible: np.ndarray | None = None
    biases: tuple[str, ...] = ("azimuth",)
    kind: str = "azimuth"
    scenario: str | None = None
    altitude: float | None = None
    schedule: str | None = None
    plane: TangentPlane | None = None
    in_view: bool = False
    reference: bool = False

    @property
    def needs(self) -> int:
        """How many radars must see a point for its biases to be estimated: two, or one beside
        a reference sensor (which fixes the track)."""
        return 1 if self.reference else 2

    def too_few(self) -> np.ndarray | None:
        """Where fewer than `needs` radars see the point (no estimate), or None without coverage."""
        return None if self.visible is None else self.visible < self.needs

    def unseen(self, radar: int | str | None = None) -> np.ndarray | None:
        """Where the criterion (J, or J_k of `radar`) is +inf because a radar it counts does not
        see the point, beyond `too_few`: the coverage, not the geometry. None without coverage;
        nowhere for J over the radars in view, which counts only those that see."""
        if self.visible is None:
            return None
        infinite = ~np.isfinite(self.criterion(radar))
        if radar is None and self.in_view:
            return np.zeros_like(infinite)
        return infinite & (self.visible < len(self.names)) & ~self.too_few()

    def label(self, radar: int | str | None = None) -> str:
        """The criterion's name: "J", "J_view", "J_k (radar NAME)", the kind named unless azimuth."""
        name = self.names[radar] if isinstance(radar, (int, np.integer)) else radar
        return criterion_label(name, self.kind, self.in_view)

    def _extremes(self, radar):
        values = self.criterion(radar)
        finite = np.isfinite(values)
        lo = np.unravel_index(np.argmin(np.where(finite, values, np.inf)), values.shape)
        hi = np.unravel_index(np.argmax(np.where(finite, values, -np.inf)), values.shape)
        return values, finite, lo, hi

    def _point(self, iy, ix, value, unit: str) -> dict:
        x, y = float(self.x[ix]), float(self.y[iy])
        return {
            "value": float(to_display(self.kind, value, unit)),
            "at_km": [x, y],
            "at_lat_lon": None if self.plane is None else self.plane.latlon(x, y),
        }

    def as_dict(self, radar: int | str | None = None, unit: str = "deg") -> dict:
        """The map's numbers as JSON-ready data, the criterion in its display unit (`unit` for
        azimuth maps; m, ppm or ms otherwise): the smallest and largest finite values and where
        (km, and lat/lon on a geodetic plane), how many radars see the best point, how many points
        are infinite."""
        values, finite, lo, hi = self._extremes(radar)
        return {
            "criterion": self.label(radar),
            "kind": self.kind,
            "biases": list(self.biases),
            "unit": display_unit(self.kind, unit),
            "in_view": self.in_view,
            "min": self._point(*lo, values[lo], unit) if finite.any() else None,
            "max": self._point(*hi, values[hi], unit) if finite.any() else None,
            "best_seen_by": None if self.visible is None or not finite.any() else int(self.visible[lo]),
            "radars": len(self.names),
            "infinite_points": int(np.count_nonzero(~finite)),
        }

    def floor_line(self, floor: float, radar: int | str | None = None, unit: str = "deg") -> str:
        """The background floor (eq. 6) of the radars' azimuth biases, `floor` rad, against the
        map's best value, in the angle `unit`: one line, indented as `summary`'s."""
        shown = f"{float(from_rad(floor, unit)):.4g} {unit}"
        if self.visible is None or not self.in_view:
            best = self.best(radar)[2]
            return f"  background floor: {shown} (min is {100 * (best / floor - 1):.2f} % above it)"
        return (
            f"  background floor of all radars: {shown} ({self.label(radar)} counts only the radars "
            "that see a point, so it may lie below)"
        )

    def summary(self, radar: int | str | None = None, unit: str = "deg") -> list[str]:
        """The map in lines of text, each indented two spaces: what the criterion counts, its
        smallest and largest values and where, the share of the map within 1 % of the best, and
        where and why it is infinite (the coverage, too few radars, the geometry)."""
        values, finite, lo, hi = self._extremes(radar)
        label, m, shown = self.label(radar), len(self.names), display_unit(self.kind, unit)
        if not finite.any():
            return [f"  {label} is +inf everywhere: {self.why_infinite(radar)}"]
        lines = []
        if self.in_view:
            lines.append(
                f"  criterion {label}: J over the radars in view of each point (a one-zone view; the others' "
                "biases are not estimated there)"
            )
        elif radar is None and self.visible is not None:
            lines.append(
                f"  criterion {label}: every radar's bias (+inf where a radar does not see the point)"
            )
        for what, (iy, ix) in (("min", lo), ("max", hi)):
            point = self._point(iy, ix, values[iy, ix], unit)
            x, y = point["at_km"]
            where = "" if self.plane is None else ", " + self.plane.latlon_text(x, y)
            lines.append(f"  {what} {label}: {point['value']:.4g} {shown} at ({x:g}, {y:g}) km{where}")
        zone = finite & (values <= 1.01 * values[lo])
        lines.append(f"  best zone: {label} within 1 % of its min over {100 * zone.mean():.1f} % of the map")
        explained = finite.copy()
        if self.visible is not None:
            seen_best = int(self.visible[lo])
            if seen_best < m:
                lines.append(
                    f"  note: best point seen by {seen_best} of {m} radars — {label} there counts only them; "
                    "the others' biases are not estimated from it"
                )
            few = self.too_few()
            what = "seen by no radar" if self.needs == 1 else "seen by fewer than two radars"
            lines.append(f"  {what} (no estimate, hatched): {100 * few.mean():.1f} % of the map")
            explained |= few
        unseen = None
        if self.visible is not None and radar is None and not self.in_view and m > self.needs:
            unseen = self.visible < m  # said on its own line (with `needs` radars, it is too_few)
            explained |= unseen
        if not explained.all():
            lines.append(
                f"  {np.count_nonzero(~explained)} point(s) with {label} = inf (on a radar, collinear geometry, "
                "or the radar does not see them), drawn grey"
            )
        if unseen is not None and unseen.any():
            lines.append(
                f"  not seen by all {m} radars ({label} = inf there, drawn grey): {100 * unseen.mean():.1f} % of "
                "the map; J_view (in_view=True, --criterion J_view) maps J over the radars in view"
            )
        return lines

    def _seen_by_none_of_all(self, radar) -> str | None:
        """The honest J's own cause, a full sentence: no point is seen by every radar it counts."""
        m = len(self.names)
        if self.visible is None or radar is not None or self.in_view or not np.all(self.visible < m):
            return None
        return (
            f"no point of this map is seen by all {m} radars, so J (every radar's bias) is +inf "
            "everywhere: map J over the radars in view (in_view=True; azacc map --criterion J_view, "
            "a one-zone view), or plan a campaign of several zones (optimise_zones; azacc optimise "
            "zones --count N)"
        )

    def why_infinite(self, radar: int | str | None = None) -> str | None:
        """Why the criterion (J, or J_k of `radar`) is +inf at every point of the map, in the
        user's terms: the coverage first, then the geometry of the radars and the points. None
        where some point is finite."""
        if np.isfinite(self.criterion(radar)).any():
            return None
        m = len(self.names)
        if m < self.needs:
            return (
                f"one radar alone ({self.names[0]}) cannot tell its biases from the tracks: add a reference "
                "sensor (ADS-B: a [[reference]] table in the scenario, reference= in the model)"
            )
        unseen = self._seen_by_none_of_all(radar)
        if unseen is not None:
            return unseen
        if self.visible is not None:
            if radar is None and np.all(self.visible < self.needs):
                return (
                    f"no point of it is seen by {'a radar' if self.needs == 1 else 'two radars'} — the radars' "
                    "coverage (max_range_km, min_range_km, or the radar horizon at the flight level) does not "
                    "overlap over this region"
                )
            if radar is not None:
                return f"radar {radar!r} sees none of it, or no other radar sees what it sees (its coverage)"
        pos = np.asarray(self.positions, np.float64)
        span = float(np.max(np.ptp(pos, axis=0)))
        far = float(max(np.abs(self.x).max(), np.abs(self.y).max()))
        if far > 1e150 or span > 1e150:
            return f"its points or the radars lie {max(far, span):.3g} km from the origin, beyond the range of float64 sums"
        if span > 40_000:
            return (
                f"the radars lie {span:.3g} km apart on the tangent plane, more than the Earth's circumference — "
                "the plane's tangent point is far from the sites (give a [plane] table near them)"
            )
        centred = pos - pos.mean(0)
        if np.linalg.matrix_rank(centred, tol=1e-9 * max(span, 1.0)) < 2:
            return "the radars stand on one line, and every point of the region is collinear with them"
        return "the radars and the region are degenerate (every point is on a radar or collinear with the radars)"

    def criterion(self, radar: int | str | None = None) -> np.ndarray:
        """J (radar=None; over the radars in view if `in_view`, else over all radars) or J_k of one
        radar (index or name), shape (ny, nx), rad."""
        if radar is None:
            return self.J
        if self.J_k is None:
            raise ValueError("this map holds J only; evaluate it with per_radar=True for J_k")
        if isinstance(radar, str):
            if radar not in self.names:
                raise ValueError(f"unknown radar {radar!r}; the map has {', '.join(map(repr, self.names))}")
            return self.J_k[..., self.names.index(radar)]
        return self.J_k[..., int(radar)]

    def best(self, radar: int | str | None = None, allowed=None) -> tuple[float, float, float]:
        """(x km, y km, value rad) of the grid point where the criterion (`criterion(radar)`, with
        this map's `in_view`) is smallest; with `allowed` ((ny, nx) booleans, a design's
        constraints), the smallest among the allowed points (value +inf where none is finite)."""
        values = self.criterion(radar)
        if allowed is not None:
            allowed = np.asarray(allowed, dtype=bool)
            if allowed.shape != values.shape:
                raise ValueError(f"allowed has shape {allowed.shape}; the map's is {values.shape} (ny, nx)")
            values = np.where(allowed, values, np.inf)
        iy, ix = np.unravel_index(np.argmin(values), values.shape)
        return float(self.x[ix]), float(self.y[iy]), float(values[iy, ix])

    def to_xarray(self, unit: str | None = None):
        """The map as an `xarray.Dataset` with NetCDF-CF metadata (`azacc.io.xarray`; needs
        xarray): dimensions (y, x, radar), J, J_k and visible in `unit` (default rad for azimuth
        maps, the kind's display unit m, ppm or ms otherwise), x and y in km, for geodetic
        scenarios 2-D lat and lon and the tangent plane as the grid mapping `crs`."""
        from ..io.xarray import to_dataset

        return to_dataset(self, unit)

    def save(self, path: str | Path, unit: str | None = None, engine: str | None = None) -> Path:
        """Write the map to `.npz` (NumPy) or `.nc` (NetCDF-CF, `to_xarray().to_netcdf`; needs xarray).

        Criteria are stored in `unit`: an angle unit for azimuth maps (default rad), the kind's
        display unit otherwise (m, ppm, ms); coordinates in km. `.nc` files are NetCDF-4 when
        h5netcdf (or netCDF4) is installed, else NetCDF-3 through scipy; `engine` ("h5netcdf",
        "netcdf4", "scipy") picks one. Returns the path written.
        """
        path = Path(path)
        if path.suffix == ".nc":
            from ..io.xarray import write_netcdf

            return write_netcdf(self, path, unit, engine)
        if path.suffix != ".npz":
            raise ValueError(f"{path}: unknown grid format {path.suffix!r}; use .npz or .nc")
        unit, convert = criterion_unit(self.kind, unit)
        data = {"x_km": self.x, "y_km": self.y, "J": convert(self.J)}
        if self.J_k is not None:
            data["J_k"] = convert(self.J_k)
        np.savez_compressed(
            path,
            **data,
            radar_names=np.array(self.names),
            radar_positions_km=self.positions,
            unit=np.array(unit),
        )
        return path


def _tile_points(xpad, ypad, c0, r0, width: int, rows: int, sharding):
    xs = jax.lax.dynamic_slice_in_dim(xpad, c0, width)
    ys = jax.lax.dynamic_slice_in_dim(ypad, r0, rows)
    px = jnp.broadcast_to(xs[None, :], (rows, width)).reshape(-1)
    py = jnp.broadcast_to(ys[:, None], (rows, width)).reshape(-1)
    return constrain(px, sharding), constrain(py, sharding)


# One jitted function per output: XLA:CPU runs a single-output fusion several times faster than
# one with two outputs, so J and J_k are separate calls, each of one sweep's sums (criteria_flat);
# measured in one run, one call for both (trace and diagonal of criteria_flat) took 1.7× as long
# as the two calls.
# c0, r0 and the view are arrays (traced), width, rows Python ints and the sharding static: one
# compile for all tiles.
@eqx.filter_jit
def _tile_J(scene: Scene, xpad, ypad, c0, r0, width: int, rows: int, cover, view, sharding, in_view=False):
    points = _tile_points(xpad, ypad, c0, r0, width, rows, sharding)
    return jnp.sqrt(trace_flat(view_scene(scene, view), *points, cover, in_view)).reshape(rows, width)


@eqx.filter_jit
def _tile_J_k(scene: Scene, xpad, ypad, c0, r0, width: int, rows: int, cover, view, sharding):
    sub = view_scene(scene, view)
    points = _tile_points(xpad, ypad, c0, r0, width, rows, sharding)
    variances = criteria_flat(sub, *points, cover, trace=False)[1]
    return jnp.sqrt(variances).reshape(rows, width, sub.num_radars)


@eqx.filter_jit
def _tile_general(
    scene: Scene,
    xpad,
    ypad,
    c0,
    r0,
    width: int,
    rows: int,
    registration,
    j: int,
    cover,
    sharding,
    in_view=False,
):
    """J and J_k of the kind index `j` of a `Registration` (several kinds or a reference sensor)."""
    px, py = _tile_points(xpad, ypad, c0, r0, width, rows, sharding)
    velocity = registration.velocity_in(scene.dtype)
    var, weights = kind_variances(
        scene, px, py, registration.kinds, j, velocity, registration.reference, cover
    )
    j_map = Criterion.over_radars(in_view).evaluate(var, weights).reshape(rows, width)
    return j_map, jnp.sqrt(var).reshape(rows, width, scene.num_radars)


@eqx.filter_jit
def _tile_scans(
    scene: Scene,
    xpad,
    ypad,
    c0,
    r0,
    width: int,
    rows: int,
    scans,
    registration,
    j: int,
    cover,
    sharding,
    in_view=False,
):
    px, py = _tile_points(xpad, ypad, c0, r0, width, rows, sharding)
    m = scene.num_radars
    var = scans_variances(scene, jnp.stack([px, py], -1), *scans, cover, registration)  # O(M) per point
    var = var[:, j * m : (j + 1) * m]  # the criterion's kind; sharp edges: every weight 1
    j_map = Criterion.over_radars(in_view).evaluate(var).reshape(rows, width)
    return j_map, jnp.sqrt(var).reshape(rows, width, scene.num_radars)


@eqx.filter_jit
def _tile_visible(scene: Scene, xpad, ypad, c0, r0, width: int, rows: int, cover, view, sharding):
    px, py = _tile_points(xpad, ypad, c0, r0, width, rows, sharding)
    sub = view_scene(scene, view)

    def body(k, count):
        r2 = (px - sub.positions[k, 0]) ** 2 + (py - sub.positions[k, 1]) ** 2
        # "Sees" means inside the nominal edges: v ≥ 1/2 (with a smooth edge v never reaches 0).
        return count + (visibility(sub, k, r2, cover) >= 0.5).astype(jnp.int32)

    return radar_loop(sub, body, jnp.zeros(px.shape, jnp.int32)).reshape(rows, width)


@dataclasses.dataclass(frozen=True)
class _Plan:
    """How a grid is cut: tiles of `rows` × `width` points, the radars each tile needs (`views`,
    (T, B) indices and activity, or None for all), and the device sharding of a tile."""

    tiles: list
    width: int
    rows: int
    views: tuple | None
    sharding: object


def _plan(scene: Scene, x, y, tile_points: int, cover: Coverage, cull: bool, devices) -> _Plan:
    n_dev = shard_count(batch_sharding(devices))
    far = reach(scene, cover)
    if cull:
        side = max(1, math.isqrt(tile_points))  # square tiles: small boxes see few radars
        finite = far[np.isfinite(far)]
        spacing = max(np.ptp(x) / max(x.size - 1, 1), np.ptp(y) / max(y.size - 1, 1))
        if finite.size and spacing > 0:
            # About half a typical reach across: a tile then sees the radars around it, not a region's.
            side = min(side, max(64, int(np.median(finite) / 2 / spacing)))
        width, rows = min(x.size, side), min(y.size, max(1, tile_points // min(x.size, side)))
    else:
        width = min(x.size, tile_points)
        rows = min(y.size, max(1, tile_points // width))
    if n_dev > 1 and (rows * width) % n_dev:
        rows = -(-rows // n_dev) * n_dev  # the padded rows are discarded
    sharding = batch_sharding(devices) if n_dev > 1 and (rows * width) % n_dev == 0 else None
    tiles = [(r0, c0) for r0 in range(0, y.size, rows) for c0 in range(0, x.size, width)]
    views = None
    m = scene.num_radars
    if cull and np.isfinite(far).any():
        pos = np.asarray(scene.positions, np.float64)
        seen = []
        for r0, c0 in tiles:
            x0, x1 = x[c0], x[min(c0 + width, x.size) - 1]
            y0, y1 = y[r0], y[min(r0 + rows, y.size) - 1]
            seen.append(np.flatnonzero(box_distances(pos, np.array([x0, y0]), np.array([x1, y1])) <= far))
        most = max(2, max(len(s) for s in seen))
        size = 1 << (most - 1).bit_length()  # a power of two: few shapes, one compile per map
        if size < m:
            index = np.zeros((len(tiles), size), np.int32)
            active = np.zeros((len(tiles), size), bool)
            for t, s in enumerate(seen):
                index[t, : len(s)], active[t, : len(s)] = s, True
            views = (index, active)
    return _Plan(tiles, width, rows, views, sharding)


def grid_plan(
    scene: Scene,
    x,
    y,
    tile_points: int,
    cover: Coverage,
    scans,
    cull: bool,
    devices,
    in_view: bool = False,
    registration: Registration | None = None,
) -> _Plan:
    """The plan of a map: radars-in-view tiles only with coverage and the closed form.

    Not for the honest J (`in_view=False`) with smooth edges: there a radar out of reach still
    adds its huge σ_A,k²/(v_k n_k) to J², which a tile without it would miss. (With sharp edges a
    tile without some radar is +inf throughout, and `evaluate_tiles` says so without computing.)
    The other solvers hold q × q blocks per point and radar: their tiles hold `tile_points / q²`
    points (q the kinds estimated), at least 1024.
    """
    registration = Registration() if registration is None else registration
    solver = select_solver(registration, scans)
    with_coverage = scene.coverage or cover.altitude is not None
    smooth_honest = not in_view and cover.transition != 0
    cull = cull and with_coverage and solver is Solver.CLOSED_FORM and not smooth_honest
    if solver is not Solver.CLOSED_FORM:
        tile_points = max(1024, tile_points // len(registration.kinds) ** 2)
    return _plan(scene, x, y, tile_points, cover, cull, devices)


def evaluate_tiles(
    scene: Scene,
    x,
    y,
    plan: _Plan,
    *,
    per_radar: bool,
    cover: Coverage,
    scans,
    part: tuple[int, int] | None = None,
    registration: Registration | None = None,
    kind: int = 0,
    in_view: bool = False,
):
    """Yield (r0, c0, J, J_k or None, visible or None) for each tile of `plan`, NumPy, cut to the
    grid.

    The next tile is dispatched before the current one is copied back, so that the device never
    waits for the host. `part = (i, count)` takes every count-th tile from the i-th (one process
    of several). `registration` (default azimuth alone) and `kind` (the index of the criterion's
    kind in it) choose the solver (`select_solver`); `in_view`: which J, as for `J`."""
    registration = Registration() if registration is None else registration
    solver = select_solver(registration, scans)
    dtype = scene.dtype
    m = scene.num_radars
    with_coverage = scene.coverage or cover.altitude is not None
    width, rows = plan.width, plan.rows
    nxt, nyt = -(-x.size // width), -(-y.size // rows)
    # Pad the axes to whole tiles (edge values, discarded) so that every tile has one shape: one compile.
    xpad = jnp.asarray(np.pad(x, (0, nxt * width - x.size), mode="edge"), dtype)
    ypad = jnp.asarray(np.pad(y, (0, nyt * rows - y.size), mode="edge"), dtype)
    order = list(range(len(plan.tiles)))
    if part is not None:
        order = order[part[0] :: part[1]]
    if not order:
        return

    def launch(t):
        r0, c0 = plan.tiles[t]
        base = (scene, xpad, ypad, jnp.asarray(c0), jnp.asarray(r0), width, rows)
        if solver is Solver.CLOSED_FORM:
            return _launch_closed_form(base, plan, t, cover, per_radar, with_coverage, in_view)
        if solver is Solver.WOODBURY:
            j, jk = _tile_general(*base, registration, kind, cover, plan.sharding, in_view)
        else:
            j, jk = _tile_scans(*base, scans, registration, kind, cover, plan.sharding, in_view)
        vis = _tile_visible(*base, cover, None, plan.sharding) if with_coverage else None
        return j, jk if per_radar else None, vis

    pending = launch(order[0])
    for i, t in enumerate(order):
        result = pending
        if i + 1 < len(order):
            pending = launch(order[i + 1])
        r0, c0 = plan.tiles[t]
        nr, nc = min(rows, y.size - r0), min(width, x.size - c0)
        j, jk, vis = (None if r is None else np.asarray(r)[:nr, :nc] for r in result)
        if jk is not None and plan.views is not None:
            jk = _all_radars(jk, plan.views[0][t], plan.views[1][t], m)
        yield r0, c0, j, jk, vis


def _launch_closed_form(
    base, plan: _Plan, t: int, cover, per_radar: bool, with_coverage: bool, in_view: bool
):
    """Dispatch the closed form's programs on tile `t` of `plan`: (J, J_k or None, visible or
    None), J_k over the tile's view where the plan culls."""
    rows, width = plan.rows, plan.width
    view = None if plan.views is None else (jnp.asarray(plan.views[0][t]), jnp.asarray(plan.views[1][t]))
    args = base + (cover, view, plan.sharding)
    if view is not None and not in_view:
        # The honest J, sharp edges: every culled tile lacks a radar that sees none of it.
        j = np.full((rows, width), np.inf, base[0].dtype)
    else:
        j = _tile_J(*args, in_view)
    return (
        j,
        _tile_J_k(*args) if per_radar else None,
        _tile_visible(*args) if with_coverage else None,
    )


def _all_radars(part_k: np.ndarray, index: np.ndarray, active: np.ndarray, m: int) -> np.ndarray:
    """J_k of a culled tile's view (rows, cols, L) back to all `m` radars: those out of view of the
    whole tile see none of it (+inf)."""
    jk = np.full(part_k.shape[:2] + (m,), np.inf, part_k.dtype)
    jk[..., index[active]] = part_k[..., active]
    return jk


def check_axes(x, y, tile_points):
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    if x.ndim != 1 or y.ndim != 1 or x.size == 0 or y.size == 0:
        raise ValueError(f"x and y must be non-empty 1-D axes (km), got shapes {x.shape} and {y.shape}")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError("x and y must be finite (km)")
    if tile_points < 1:
        raise ValueError(f"tile_points must be ≥ 1, got {tile_points}")
    return x, y


def map_registration(registration, biases, velocity, reference, schedule: Schedule) -> Registration:
    """The `Registration` of a map, checked: one velocity for the whole map; a schedule every point
    shares (balanced, or the radars' scans), and what it can answer (`select_solver`)."""
    registration = registration_of(registration, biases, velocity, reference)
    if registration.velocity is not None and jnp.shape(registration.velocity) != (2,):
        raise ValueError(
            f"a map takes one velocity (vx, vy) km/s, got shape {jnp.shape(registration.velocity)}"
        )
    if isinstance(schedule, Instants):
        raise ValueError(
            "a map's schedule is balanced or the radars' scans (Scans, with a window): explicit "
            "instants belong to one zone: bias_covariance(schedule=Instants(times, radar))"
        )
    select_solver(registration, schedule)
    return registration


def prepare_scans(scene: Scene, schedule: Schedule, cover: Coverage) -> Scans | None:
    """The scans of a map's schedule as checked arrays of the scene's dtype, or None (balanced)."""
    if not isinstance(schedule, Scans):
        return None
    return checked_schedule(scene, Registration(), cover, schedule)


def explain_infinite(
    scene: Scene,
    grid: GridMap,
    radar: int | str | None = None,
    *,
    registration: Registration | None = None,
    altitude=None,
) -> str | None:
    """Why `grid` (of `scene`, for `registration`) is +inf at every point, as one sentence, or
    None where some point is finite: the coverage; then, for a question beyond the closed form's, what the plots
    of one zone cannot tell apart (`identifiability` at the map's centre); then the geometry
    (`GridMap.why_infinite`)."""
    if np.isfinite(grid.criterion(radar)).any():
        return None
    unseen = grid._seen_by_none_of_all(radar)
    if unseen is not None and len(grid.names) >= grid.needs:  # the coverage, whatever the kinds
        return unseen
    centre = [float(grid.x[0] + grid.x[-1]) / 2, float(grid.y[0] + grid.y[-1]) / 2]
    one_zone = one_zone_reason(
        scene, centre, registration_of(registration), "on this map", Coverage(altitude)
    )
    return one_zone or "the criterion is infinite everywhere on this map: " + grid.why_infinite(radar)


def evaluate_grid(
    scene: Scene,
    x,
    y,
    *,
    per_radar: bool = True,
    tile_points: int = DEFAULT_TILE_POINTS,
    coverage: Coverage | None = None,
    schedule: Schedule | None = None,
    altitude=None,
    transition: float | None = None,
    scans: Scans | None = None,
    cull: bool = True,
    devices=None,
    progress: Callable[[int, int], None] | None = None,
    biases=None,
    kind: str | None = None,
    velocity=None,
    reference=None,
    in_view: bool = False,
    registration: Registration | None = None,
) -> GridMap:
    """J and J_k on the mesh of the axes `x` and `y`: balanced schedules (eq. 8) or the radars' scans (eq. 5).

    The mesh is evaluated in tiles of about `tile_points` points, so device memory stays bounded
    however large the grid; tiles are computed on the device while the previous one is copied
    back. The result lives in host memory (8 bytes a point for J, 8 M more for J_k): for grids
    beyond memory, `stream_grid` writes the tiles to a Zarr store instead.

    **Arguments:**

    - `scene`: the radars; `x`, `y`: 1-D axes, km.
    - `per_radar`: also compute J_k (default True); False is faster and M+1 times smaller.
    - `tile_points`: points per tile (default 2**20).
    - `coverage` (or `altitude` km, `transition` km): where the radars see, as for `J`.
    - `schedule`: `Balanced()` (default, eq. 7), or the real schedule of rotating radars, a
      `Scans` with its window (`scans=` is the same): eq. (5) instead of the balanced closed
      form (8); a 4 × 4 solve per point, O(M), 3.5–5× the closed form's time
      (benchmarks/general_paths.py); sharp coverage edges; any kinds, no reference sensor.
    - `cull`: with coverage, each (square) tile considers only the radars that can see some of
      it (within `reach`), so the cost grows with the radars in view, not with M; exact (radars
      out of reach contribute nothing). False: every radar at every point.
    - `devices`: split each tile's points over these devices with `jax.sharding` (default: all
      of `jax.local_devices()`; one device: no sharding).
    - `progress`: called as `progress(points_done, points_total)` after each tile.
    - `registration` (a `Registration`; or `biases`, `velocity` (one (2,) km/s for the whole
      map), `reference`), `kind`: map J and J_k of one `kind` when several kinds are estimated
      together, or with a reference sensor (as `J`). That path (Woodbury, O(M q²) per point)
      holds `tile_points / q²` points per tile, without culling.
    - `in_view`: with coverage, J over the radars that see each point (True) or the honest J over
      all radars, +inf where any does not see (False, default); as for `J`, recorded on the map.
      The honest J with smooth edges is evaluated without culling.

    **Returns:**

    A `GridMap` with J of shape (ny, nx) and J_k of shape (ny, nx, M), in the kind's library
    unit (rad for azimuth), recording the `altitude` and the `schedule` ("balanced", or "exact"
    with `scans`); `dataclasses.replace` adds the scenario's name and plane for its files.
    """
    x, y = check_axes(x, y, tile_points)
    dtype = scene.dtype
    m = scene.num_radars
    cover = coverage_of(coverage, altitude, transition)
    schedule = schedule_of(schedule, scans)
    with_coverage = scene.coverage or cover.altitude is not None
    registration = map_registration(registration, biases, velocity, reference, schedule)
    kinds = registration.kinds
    j = registration.index(kind)
    scans = prepare_scans(scene, schedule, cover)
    per_point = np.dtype(dtype).itemsize * (1 + (m if per_radar else 0)) + (4 if with_coverage else 0)
    check_memory(
        per_point * x.size * y.size,
        f"a map of {x.size:,} × {y.size:,} points" + (f" with J_k of {m} radars" if per_radar else ""),
        "use a coarser step or a smaller region, per_radar=False, or stream_grid (tiles to a Zarr store)",
    )
    out_j = np.empty((y.size, x.size), dtype)
    out_k = np.empty((y.size, x.size, m), dtype) if per_radar else None
    out_v = np.empty((y.size, x.size), np.int32) if with_coverage else None
    total, done = x.size * y.size, 0
    plan = grid_plan(scene, x, y, tile_points, cover, scans, cull, devices, in_view, registration)
    for r0, c0, jt, jk, vis in evaluate_tiles(
        scene,
        x,
        y,
        plan,
        per_radar=per_radar,
        cover=cover,
        scans=scans,
        registration=registration,
        kind=j,
        in_view=in_view,
    ):
        nr, nc = jt.shape
        out_j[r0 : r0 + nr, c0 : c0 + nc] = jt
        if per_radar:
            out_k[r0 : r0 + nr, c0 : c0 + nc] = jk
        if with_coverage:
            out_v[r0 : r0 + nr, c0 : c0 + nc] = vis
        done += nr * nc
        if progress is not None:
            progress(done, total)
    return GridMap(
        x,
        y,
        out_j,
        out_k,
        scene.names,
        np.asarray(scene.positions),
        out_v,
        kinds,
        kinds[j],
        altitude=None if cover.altitude is None else float(cover.altitude),
        schedule=schedule_name(schedule),
        in_view=bool(in_view),
        reference=registration.reference is not None,
    )
