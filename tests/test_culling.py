"""Culled region objectives: a region split into tiles that each keep only the radars that can
reach them must give the same criterion and the same gradients as every radar at every point,
and the `moving` reverse pass (only some radars' positions differentiated) the same gradients
as the full one."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import azacc
from azacc._engine.covariance import criteria_flat
from azacc._engine.coverage import Coverage
from azacc._maps.culling import bisect, region_tiles, tiled_criterion

from .helpers import conditioning, random_points, random_scene


def _network(rng, m=40, reach_km=140.0):
    side = np.sqrt(m) * 110.0
    scene = azacc.Scene(
        positions=rng.uniform(0, side, (m, 2)),
        sigma_range=rng.uniform(0.03, 0.15, m),
        sigma_azimuth=np.radians(rng.uniform(0.03, 0.2, m)),
        n=rng.integers(10, 61, m).astype(float),
        max_range=rng.uniform(0.8, 1.2, m) * reach_km,
        min_range=rng.uniform(1, 5, m),
    )
    region = rng.uniform(0.15 * side, 0.85 * side, (1500, 2))
    return scene, region


def test_bisect_partitions_into_equal_compact_groups(rng):
    points = rng.uniform(0, 100, (1001, 2))
    groups = bisect(points, 8)
    assert len(groups) == 8
    assert sorted(np.concatenate(groups).tolist()) == list(range(1001))
    sizes = [len(g) for g in groups]
    assert max(sizes) - min(sizes) <= 1
    # Compact: each group's box is about an eighth of the whole one's area, not a sliver of it.
    areas = [np.prod(np.ptp(points[g], 0)) for g in groups]
    assert max(areas) < 0.3 * np.prod(np.ptp(points, 0))


@pytest.mark.parametrize("transition", [0.0, 3.0])
@pytest.mark.parametrize("criterion", ["J_view", "J_k"])
@pytest.mark.slow
def test_tiles_give_the_criterion_of_every_radar(rng, transition, criterion):
    scene, region = _network(rng)
    cover = Coverage(None, transition)
    k = 5
    always = [0, 3] + ([k] if criterion == "J_k" else [])
    tiles = region_tiles(scene, region, None, cover, always, tile_points=128)
    m = scene.num_radars
    assert tiles.radars < m  # culling happened: the case this test is about
    assert tiles.points.shape[0] >= 8
    np.testing.assert_array_equal(
        np.asarray(tiles.index)[:, : len(always)], np.tile(always, (len(tiles.index), 1))
    )
    slot = always.index(k) if criterion == "J_k" else None
    values = np.asarray(tiled_criterion(scene, tiles, slot, cover, True))
    weights = np.asarray(tiles.weights)
    # Every region point once with weight 1, padding points with weight 0.
    assert weights.sum() == len(region) and set(np.unique(weights)) <= {0.0, 1.0}
    pts = np.asarray(tiles.points)[weights > 0]
    if criterion == "J_view":
        full = np.asarray(azacc.J(scene, pts, transition=transition, in_view=True))
    else:
        full = np.asarray(azacc.J_k(scene, pts, transition=transition))[:, k]
    got = values[weights > 0]
    finite = np.isfinite(full)
    assert finite.sum() >= (0.5 * len(full) if criterion == "J_view" else 10)  # (radar k sees a part)
    np.testing.assert_array_equal(np.isfinite(got), finite)
    # The same sums in another order: equal to the rounding of eq. (8), ε cond K relative.
    tol = 64 * np.finfo(float).eps * np.maximum(conditioning(scene, pts, cover), 1)[finite]
    assert np.all(np.abs(got[finite] - full[finite]) <= tol * full[finite])


@pytest.mark.parametrize("criterion", ["J_view", "J_k", "J_honest"])
@pytest.mark.slow
def test_sites_gradient_through_tiles_and_moving_sweep(rng, criterion):
    """The gradient optimise_sites takes (tiles, `moving`) against plain autodiff of the
    criterion with every radar at every point, and against central differences."""
    scene, region = _network(rng)
    cover = Coverage(None, 3.0)
    movable = [2, 7]
    d = np.hypot(*(np.asarray(scene.positions) - np.asarray(scene.positions)[2]).T)
    d[movable] = np.inf
    k = int(np.argmin(d))  # radar 2's neighbour: moving radar 2 changes its J_k
    if criterion == "J_honest":  # every radar must see the region for the honest J to be finite
        scene = scene.replace(max_range=np.full(scene.num_radars, 2000.0))
    if criterion == "J_k":  # where radar k sees (beyond, its smooth J_k grows as e^(r / width))
        region = region[np.hypot(*(region - np.asarray(scene.positions)[k]).T) < float(scene.max_range[k])]
    in_view = criterion != "J_honest"
    always = movable + ([k] if criterion == "J_k" else [])
    tiles = region_tiles(scene, region, None, cover, always, cull=in_view, tile_points=128)
    slot = always.index(k) if criterion == "J_k" else None
    w = jnp.asarray(tiles.weights)
    idx = jnp.asarray(movable)
    x, y = jnp.asarray(region[:, 0]), jnp.asarray(region[:, 1])

    def place(sites):
        return scene.replace(positions=scene.positions.at[idx].set(sites))

    def tiled(sites):
        v = tiled_criterion(place(sites), tiles, slot, cover, in_view, moving=len(movable))
        return jnp.sum(jnp.where(w > 0, jnp.where(jnp.isfinite(v), v, 0), 0) * w) / jnp.sum(w)

    def full(sites):
        trace, rows = criteria_flat(place(sites), x, y, cover, in_view, custom=False, radars_first=True)
        v = jnp.sqrt(trace if slot is None else rows[k])
        return jnp.mean(jnp.where(jnp.isfinite(v), v, 0))

    tiled, full = jax.jit(tiled), jax.jit(full)
    sites = scene.positions[idx] + jnp.asarray(rng.normal(0, 20, (2, 2)))
    np.testing.assert_allclose(float(tiled(sites)), float(full(sites)), rtol=1e-12)
    g_tiled = np.asarray(jax.grad(tiled)(sites))
    g_full = np.asarray(jax.grad(full)(sites))
    assert np.all(np.isfinite(g_tiled)) and np.any(g_tiled != 0)
    np.testing.assert_allclose(g_tiled, g_full, rtol=1e-9, atol=1e-9 * np.max(np.abs(g_full)))
    h = 1e-4  # km
    for i in range(2):
        for j in range(2):
            e = jnp.zeros((2, 2)).at[i, j].set(h)
            fd = (float(tiled(sites + e)) - float(tiled(sites - e))) / (2 * h)
            np.testing.assert_allclose(g_tiled[i, j], fd, rtol=2e-5, atol=1e-6 * np.max(np.abs(g_tiled)))


@pytest.mark.parametrize("m", [6, 40])  # the stacked reverse pass, and beyond the unrolled loop
@pytest.mark.parametrize("want", [(True, False), (False, True), (True, True)])
@pytest.mark.slow
def test_moving_reverse_pass_equals_the_full_one(rng, m, want):
    scene = random_scene(rng, m)
    pts = random_points(rng, scene, 300)
    x, y = jnp.asarray(pts[:, 0]), jnp.asarray(pts[:, 1])
    cover = Coverage(None, 0.0)
    moving = (1, m - 2)
    wt = jnp.asarray(rng.uniform(0.5, 1.5, len(pts)))
    wd = jnp.asarray(rng.uniform(0.5, 1.5, (m, len(pts))))

    def loss(positions, moving_arg):
        trace, rows = criteria_flat(
            scene.replace(positions=positions),
            x,
            y,
            cover,
            True,
            trace=want[0],
            diagonal=want[1],
            radars_first=True,
            moving=moving_arg,
        )
        total = 0.0
        if want[0]:
            total = total + jnp.sum(jnp.where(jnp.isfinite(trace), jnp.sqrt(trace), 0) * wt)
        if want[1]:
            total = total + jnp.sum(jnp.where(jnp.isfinite(rows), jnp.sqrt(rows), 0) * wd)
        return total

    positions = jnp.asarray(scene.positions)
    fast = np.asarray(jax.grad(loss)(positions, moving))
    every = np.asarray(jax.grad(loss)(positions, None))
    rest = np.setdiff1d(np.arange(m), moving)
    assert np.all(fast[rest] == 0)  # the other radars' positions are constants here
    assert np.all(every[list(moving)] != 0)
    np.testing.assert_allclose(
        fast[list(moving)], every[list(moving)], rtol=1e-11, atol=1e-13 * np.abs(every).max()
    )


def test_seen_box_is_where_two_radars_can_see():
    from azacc._maps.culling import seen_box

    # Radars at x = 0 (reach 100 km) and x = 300 (reach 250 km): two see only within the smaller
    # disc, x −100..100, y −100..100; beside a reference one suffices: both discs.
    scene = azacc.Scene(
        [[0.0, 0.0], [300.0, 0.0]], [0.05, 0.05], np.radians([0.05, 0.05]), [10, 10], max_range=[100.0, 250.0]
    )
    assert seen_box(scene) == (-100.0, 100.0, -100.0, 100.0)
    assert seen_box(scene, reference=True) == (-100.0, 550.0, -250.0, 250.0)
    # Without coverage: the extent padded by a quarter (at least 50 km), rounded out to 10 km.
    plain = azacc.Scene([[0.0, 0.0], [300.0, 10.0]], [0.05, 0.05], np.radians([0.05, 0.05]), [10, 10])
    assert seen_box(plain) == (-80.0, 380.0, -80.0, 90.0)
