"""Culling: which radars can reach which points.

A radar contributes nothing to the closed form at a point beyond its reach (exactly with sharp
edges; below float64 rounding, e⁻⁴⁰, with smooth ones), so maps and region objectives split their
points into compact tiles and give each tile only the radars that can reach some of it: the
cost then grows with the radars in view, not with the network. A tile's radars are a *view*,
(index (L,), active (L,)), padded to a common L with inactive copies that see nothing.

Valid for J over the radars in view and for one radar's J_k; not for the honest J, which sums
every radar's term (a radar out of reach makes it +inf).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._engine.covariance import criteria_flat
from .._engine.coverage import Coverage, reach
from .._engine.scene import Scene

# Below this many points per tile the per-tile overhead outweighs what culling saves.
MIN_TILE_POINTS = 64


def view_scene(scene: Scene, view) -> Scene:
    """The radars of `view` = (index (L,), active (L,)): padded with inactive copies that see
    nothing (min_range = inf). None: the whole scene. Differentiable in every field of `scene`."""
    if view is None:
        return scene
    idx, active = view
    pick = lambda a: a[idx]  # noqa: E731
    return Scene(
        pick(scene.positions),
        pick(scene.sigma_range),
        pick(scene.sigma_azimuth),
        pick(scene.n),
        names=tuple(f"_{i}" for i in range(idx.shape[0])),
        max_range=pick(scene.max_range),
        min_range=jnp.where(active, pick(scene.min_range), jnp.inf),
        height=pick(scene.height),
    )


def box_distances(positions: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Distance from each of the points `positions` (M, 2) to the box [lo, hi] (2,) km, 0 inside."""
    d = np.maximum(np.maximum(lo - positions, positions - hi), 0)
    return np.hypot(d[:, 0], d[:, 1])


def bisect(points: np.ndarray, count: int) -> list[np.ndarray]:
    """Indices of `points` (P, 2) in `count` (a power of two) compact groups of equal size (±1):
    each group halved along its longer side, recursively."""
    groups = [np.arange(len(points))]
    while len(groups) < count:
        halves = []
        for g in groups:
            span = np.ptp(points[g], axis=0)
            order = g[np.argsort(points[g, int(np.argmax(span))], kind="stable")]
            halves += [order[: len(order) // 2], order[len(order) // 2 :]]
        groups = halves
    return groups


class RegionTiles(eqx.Module):
    """A region's points in T tiles of P points each, with the radars each tile needs.

    `points` (T, P, 2) km and `weights` (T, P) (zero on the padding points, copies of a real
    one); `index`, `active` (T, L): the tile's view. The first `len(always)` entries of every view
    are the `always` radars, in order (the movable ones, the criterion's radar), so their slot
    in the view is their position in `always`. Arrays: a jitted function taking tiles compiles
    once per shape, not once per region.
    """

    points: jax.Array
    weights: jax.Array
    index: jax.Array
    active: jax.Array

    @property
    def radars(self) -> int:
        """L, the radars of every tile's view."""
        return self.index.shape[1]


def region_tiles(
    scene: Scene,
    region: np.ndarray,
    weights: np.ndarray | None,
    cover: Coverage,
    always=(),
    *,
    cull: bool = True,
    tile_points: int = 256,
) -> RegionTiles:
    """`region` (P, 2) km in tiles, each with the radars that can reach it (`cull`, where some
    radar has a finite reach and some tile is out of some radar's reach), else in one tile with
    every radar. Culling is exact for J over the radars in view and for one radar's J_k, not for
    the honest J (pass `cull=False`).

    `always`: radar indices every tile keeps, first and in this order, whatever their position
    (radars that move, the radar whose J_k is the criterion).
    """
    m = scene.num_radars
    always = [int(a) for a in always]
    others = np.array([j for j in range(m) if j not in always], int)
    views = None
    if cull and len(region) >= 2 * MIN_TILE_POINTS:
        far = reach(scene, cover)
        count = 1 << max(0, (len(region) // max(tile_points, MIN_TILE_POINTS)).bit_length() - 1)
        groups = bisect(region, count)
        pos = np.asarray(scene.positions, np.float64)
        views = []
        for g in groups:
            near = box_distances(pos[others], region[g].min(0), region[g].max(0)) <= far[others]
            views.append(always + others[near].tolist())
        if max(len(v) for v in views) >= m:
            views = None
    if views is None:
        groups, views = [np.arange(len(region))], [always + others.tolist()]
    count, width = len(groups), max(len(v) for v in views)
    size = max(len(g) for g in groups)
    w = np.ones(len(region)) if weights is None else np.asarray(weights, np.float64)
    pts = np.empty((count, size, 2))
    wts = np.zeros((count, size))
    index = np.zeros((count, width), np.int32)
    active = np.zeros((count, width), bool)
    for t, (g, v) in enumerate(zip(groups, views)):
        pts[t, : len(g)], pts[t, len(g) :] = region[g], region[g[0]]
        wts[t, : len(g)] = w[g]
        index[t, : len(v)], active[t, : len(v)] = v, True
        index[t, len(v) :] = v[0] if v else 0  # inactive copies
    return RegionTiles(jnp.asarray(pts), jnp.asarray(wts), jnp.asarray(index), jnp.asarray(active))


def tiled_criterion(
    scene: Scene, tiles: RegionTiles, slot, cover: Coverage, in_view: bool, moving: int | None = None
):
    """J (`slot` None; `in_view` as for `J`) or J_k of the radar in view slot `slot` (a position
    in `always`), (T, P) rad, one tile at a time under `vmap`. `moving`: the first `moving` slots
    (radars in `always`) are the only radars whose positions carry a gradient, which makes the
    reverse pass sweep only them (see `criteria_flat`); None: every field of `scene` does. The
    radar loop is rolled (`unroll=False`): under the optimisers' linearisation it compiles in
    half the time and runs faster (national siting, tiles of 27 radars: 8 s instead of 16 s
    for the first `optimise_sites` call, 3.3 s instead of 4.4 s for later ones)."""
    points = tiles.points.astype(scene.dtype)
    only = None if moving is None else tuple(range(moving))

    def one(pts, index, active):
        sub = view_scene(scene, (index, active))
        x, y = pts[:, 0], pts[:, 1]
        if slot is None:
            trace = criteria_flat(sub, x, y, cover, in_view, diagonal=False, moving=only, unroll=False)[0]
            return jnp.sqrt(trace)
        rows = criteria_flat(sub, x, y, cover, trace=False, radars_first=True, moving=only, unroll=False)[1]
        return jnp.sqrt(rows[slot])

    return jax.vmap(one)(points, tiles.index, tiles.active)


def seen_box(scene: Scene, reference: bool = False) -> tuple[float, float, float, float]:
    """(xmin, xmax, ymin, ymax) km where a map or a search is worth making: with coverage, the box
    of every point that two radars (one beside a reference sensor, `reference`) can see, so that
    the best point lies inside it, not on its edge; else the radars' extent padded by a quarter
    (at least 50 km). Rounded out to 10 km."""
    pos = np.asarray(scene.positions, float)
    lo, hi = pos.min(0), pos.max(0)
    pad = max(50.0, 0.25 * float(np.max(hi - lo)))
    lo, hi = lo - pad, hi + pad
    far = reach(scene, Coverage())
    if scene.coverage and np.isfinite(far).all():
        # A point two radars see lies in the smaller of their discs: in the discs of all radars
        # but the farthest-reaching one (beside a reference sensor, one radar suffices: all).
        keep = np.ones(len(pos), bool)
        if not reference and len(pos) > 1:
            keep[np.argmax(far)] = False
        lo = (pos[keep] - far[keep, None]).min(0)
        hi = (pos[keep] + far[keep, None]).max(0)
    lo, hi = np.floor(lo / 10) * 10, np.ceil(hi / 10) * 10
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])
