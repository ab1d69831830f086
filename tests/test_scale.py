"""Scale: batched scenes and sweeps, radars-in-view tiles for big networks, streaming to Zarr, and
sharding over several (host) devices, checked against the plain dense, single-device results."""

import json
import os
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest
from scipy.special import expit

import azacc

from .helpers import random_points, random_scene


def _network(rng, m=48, extent=1500.0):
    """A national-style network: M radars over a large square, each seeing 120–300 km."""
    return azacc.Scene(
        positions=rng.uniform(0, extent, (m, 2)),
        sigma_range=rng.uniform(0.03, 0.15, m),
        sigma_azimuth=np.radians(rng.uniform(0.03, 0.2, m)),
        n=rng.integers(10, 61, m).astype(float),
        max_range=rng.uniform(120, 300, m),
        min_range=rng.uniform(0, 3, m),
        height=rng.uniform(0.01, 0.05, m),
    )


def _conditioning(scene, x, y, altitude, transition):
    """κ = (tr K)² / det K at every grid point, K the range information of the radars in view (NumPy)."""
    px, py = np.meshgrid(x, y)
    pos = np.asarray(scene.positions)
    w = np.asarray(scene.n) / np.asarray(scene.sigma_range) ** 2
    reach = np.asarray(scene.max_range)
    if altitude is not None:
        reach = np.minimum(
            reach, np.sqrt(2 * 4 / 3 * 6371 * np.asarray(scene.height)) + np.sqrt(2 * 4 / 3 * 6371 * altitude)
        )
    kxx, kxy, kyy = (np.zeros_like(px) for _ in range(3))
    nominal = np.zeros(px.shape + (scene.num_radars,), bool)
    for k in range(scene.num_radars):
        dx, dy = px - pos[k, 0], py - pos[k, 1]
        r = np.hypot(dx, dy)
        if transition:
            lo = np.asarray(scene.min_range)[k]
            v = expit((reach[k] - r) / transition) * (expit((r - lo) / transition) if lo > 0 else 1.0)
        else:
            v = ((r <= reach[k]) & (r >= np.asarray(scene.min_range)[k])).astype(float)
        nominal[..., k] = (r <= reach[k]) & (r >= np.asarray(scene.min_range)[k])
        a = v * w[k] / np.maximum(r * r, 1e-300)
        kxx, kxy, kyy = kxx + a * dx * dx, kxy + a * dx * dy, kyy + a * dy * dy
    with np.errstate(divide="ignore", invalid="ignore"):
        return (kxx + kyy) ** 2 / (kxx * kyy - kxy * kxy), nominal


def test_stacked_scenes_vmap_like_a_loop(rng):
    scenes = [random_scene(rng, 4) for _ in range(5)]
    points = random_points(rng, scenes[0], 30, min_distance_km=10)
    batched = jax.vmap(lambda s: azacc.J(s, points))(azacc.stack_scenes(scenes))
    for s, row in zip(scenes, np.asarray(batched)):
        np.testing.assert_allclose(row, azacc.J(s, points), rtol=1e-13)
    with pytest.raises(ValueError, match="scene 1 differs from scene 0"):
        azacc.stack_scenes([scenes[0], random_scene(rng, 3)])


@pytest.mark.parametrize(
    "field, values",
    [
        ("sigma_azimuth", np.radians([0.02, 0.05, 0.1, 0.2])),
        ("n", [5.0, 30.0, 120.0]),
        ("position", [[100.0, 100.0], [250.0, -50.0], [0.0, 300.0]]),
    ],
)
def test_sweep_equals_one_scene_at_a_time(rng, field, values):
    scene = random_scene(rng, 4)
    region = random_points(rng, scene, 40, min_distance_km=10)
    result = azacc.sweep(scene, region, field, "R2", values)
    attr = "positions" if field == "position" else field
    for v, got in zip(np.asarray(values), result.objective):
        column = np.array(getattr(scene, attr))
        column[1] = v
        expected = azacc.region_objective(scene.replace(**{attr: column}), region)
        np.testing.assert_allclose(got, expected, rtol=1e-12)
    np.testing.assert_allclose(result.baseline, azacc.region_objective(scene, region), rtol=1e-13)
    assert result.best[1] == result.objective.min()
    table = result.table()
    assert table.count("\n") == len(values) and f"{field} of R2" in table


def test_sweep_rejects_bad_requests(rng):
    scene = random_scene(rng, 3)
    region = random_points(rng, scene, 5)
    with pytest.raises(ValueError, match="unknown field 'gain'"):
        azacc.sweep(scene, region, "gain", 0, [1.0])
    with pytest.raises(ValueError, match=r"must have shape \(K, 2\)"):
        azacc.sweep(scene, region, "position", 0, [1.0, 2.0])
    with pytest.raises(ValueError, match="unknown radar 'Z'"):
        azacc.sweep(scene, region, "n", "Z", [1.0])


@pytest.mark.parametrize("altitude, transition", [(None, 0.0), (6.0, 0.0), (6.0, 3.0)])
@pytest.mark.slow
def test_radars_in_view_tiles_equal_the_dense_evaluation(rng, altitude, transition):
    scene = _network(rng, m=96, extent=3000.0)
    x = np.arange(-100, 3100.1, 10.0)
    y = np.arange(-100, 3100.1, 12.5)
    # J over the radars in view: the culled tiles' case (the honest J is +inf where a radar is out
    # of view, which tests/test_coverage.py checks).
    kw = dict(altitude=altitude, transition=transition, tile_points=16 * 16, in_view=True)
    culled = azacc.evaluate_grid(scene, x, y, cull=True, **kw)
    dense = azacc.evaluate_grid(scene, x, y, cull=False, **kw)
    plan = azacc._maps.grid._plan(
        scene, x, y, 16 * 16, azacc._engine.covariance.Coverage(altitude, transition), True, None
    )
    assert plan.views is not None and plan.views[0].shape[1] < scene.num_radars / 2  # really fewer radars
    np.testing.assert_array_equal(culled.visible, dense.visible)
    # The two programs sum the same terms (out-of-view radars add exact zeros) but compile to
    # differently fused code, so they differ by rounding: each is within (M_v + 1) ε κ of the
    # exact value (README, "Accuracy"), κ = (tr K)² / det K of the M_v radars in view.
    kappa, nominal = _conditioning(scene, x, y, altitude, transition)
    bound = 2 * (culled.visible + 1) * np.finfo(np.float64).eps * kappa
    # With smooth edges a radar's visibility never reaches 0: far outside its reach its e⁻⁴⁰ tail
    # still makes K invertible where fewer than two radars see, and the dense J there is finite
    # but astronomically large; the tiles drop such radars. Compare where two or more see.
    seen = dense.visible >= 2 if transition else np.ones(dense.J.shape, bool)
    seen_k = seen[..., None] & nominal if transition else np.ones(dense.J_k.shape, bool)
    for a, b, tol, mask in (
        (culled.J, dense.J, bound, seen),
        (culled.J_k, dense.J_k, bound[..., None], seen_k),
    ):
        np.testing.assert_array_equal(np.isinf(a)[mask], np.isinf(b)[mask])
        finite = np.isfinite(b) & mask
        assert np.all(np.abs(a[finite] / b[finite] - 1) <= np.broadcast_to(tol, b.shape)[finite])
    assert np.isfinite(dense.J).mean() > 0.2  # the check covers real values, not just infinities


def test_stream_grid_to_zarr_opens_in_xarray(tmp_path, rng):
    xr = pytest.importorskip("xarray")
    scene = _network(rng, m=12, extent=600.0)
    x, y = np.arange(0, 600.1, 7.0), np.arange(0, 600.1, 9.0)
    ref = azacc.evaluate_grid(scene, x, y, altitude=9.0, tile_points=2000, in_view=True)
    out = azacc.stream_grid(
        scene,
        x,
        y,
        tmp_path / "map.zarr",
        per_radar=True,
        unit="deg",
        altitude=9.0,
        tile_points=2000,
        in_view=True,
    )
    assert out.tiles_written >= 4  # 44 × 45-point tiles over 86 × 67 points
    ds = xr.open_zarr(out.path)
    np.testing.assert_allclose(ds["x"].values, x)
    np.testing.assert_allclose(ds["J"].values, np.degrees(ref.J), rtol=1e-13)
    np.testing.assert_allclose(ds["J_k"].values, np.degrees(ref.J_k), rtol=1e-13)
    np.testing.assert_array_equal(ds["visible"].values, ref.visible)
    assert list(ds["radar"].values) == list(scene.names) and ds["J"].attrs["units"] == "deg"
    bx, by, best = ref.best()
    assert out.best == pytest.approx((bx, by, np.degrees(best)), rel=1e-12)


def test_stream_grid_takes_the_honest_j_by_default(tmp_path, rng):
    zarr = pytest.importorskip("zarr")
    scene = _network(rng, m=12, extent=600.0)
    x, y = np.arange(0, 600.1, 15.0), np.arange(0, 600.1, 20.0)
    honest = azacc.evaluate_grid(scene, x, y, altitude=9.0, per_radar=False)
    out = azacc.stream_grid(scene, x, y, tmp_path / "honest.zarr", altitude=9.0, tile_points=500)
    got = zarr.open_group(str(out.path), mode="r")["J"][:]
    np.testing.assert_array_equal(np.isinf(got), np.isinf(honest.J))
    finite = np.isfinite(honest.J)
    np.testing.assert_allclose(got[finite], honest.J[finite], rtol=1e-13)
    assert np.isinf(honest.J).any()  # some radar misses part of the map: the honest J is +inf there
    assert out.best[2] == pytest.approx(honest.best()[2], rel=1e-12)
    # A map no point of which every radar sees: +inf everywhere, best at the first point, as GridMap.
    far = azacc.stream_grid(scene, x + 5000, y, tmp_path / "far.zarr", altitude=9.0, tile_points=500)
    assert far.best == (x[0] + 5000, y[0], np.inf)


def test_stream_grid_in_parts_fills_one_store(tmp_path, rng):
    zarr = pytest.importorskip("zarr")
    scene = random_scene(rng, 4)
    x, y = np.linspace(-300, 300, 61), np.linspace(-300, 300, 41)
    path = tmp_path / "parts.zarr"
    first = azacc.stream_grid(scene, x, y, path, tile_points=500, part=(0, 3))
    rest = [azacc.stream_grid(scene, x, y, path, tile_points=500, part=(i, 3), create=False) for i in (1, 2)]
    assert first.tiles_written + sum(r.tiles_written for r in rest) == 6  # 8 rows (500 // 61) a tile, 41 rows
    got = zarr.open_group(str(path), mode="r")["J"][:]
    np.testing.assert_allclose(got, azacc.evaluate_grid(scene, x, y, per_radar=False).J, rtol=1e-13)
    with pytest.raises(ValueError, match=r"part must be \(index, count\)"):
        azacc.stream_grid(scene, x, y, path, part=(3, 3))


_SHARDED = textwrap.dedent(
    """
    import json, jax, numpy as np
    jax.config.update("jax_enable_x64", True)
    import azacc
    from azacc._engine.coverage import Coverage
    from azacc._maps.grid import _plan, _tile_J
    devices = jax.devices()
    assert len(devices) == 4, devices
    one = devices[:1]
    rng = np.random.default_rng(5)
    scene = azacc.scenarios.novosibirsk()
    x, y = np.arange(-100, 301.0, 2.0), np.arange(-100, 501.0, 2.0)
    out = {}
    a = azacc.evaluate_grid(scene, x, y, tile_points=4096)
    b = azacc.evaluate_grid(scene, x, y, tile_points=4096, devices=one)
    out["grid_J"] = float(np.max(np.abs(a.J / b.J - 1)[np.isfinite(b.J)]))
    out["grid_J_k"] = float(np.max(np.abs(a.J_k / b.J_k - 1)[np.isfinite(b.J_k)]))
    plan = _plan(scene, x, y, 4096, Coverage(), False, None)
    import jax.numpy as jnp
    tile = _tile_J(scene, jnp.asarray(x), jnp.asarray(y), jnp.asarray(0), jnp.asarray(0), plan.width, plan.rows,
                   Coverage(), None, plan.sharding)
    out["tile_devices"] = len(tile.sharding.device_set)
    region = np.stack(np.meshgrid(np.linspace(50, 250, 10), np.linspace(0, 400, 10)), -1).reshape(-1, 2)
    five = azacc.Scene(np.vstack([scene.positions, [[100.0, 100.0]]]), np.append(scene.sigma_range, 0.07),
                       np.append(scene.sigma_azimuth, np.radians(0.08)), np.append(scene.n, 30.0),
                       names=scene.names + ("E",))
    s4 = azacc.optimise_sites(five, ["E"], (-100, 300, -100, 500), region, starts=8, max_steps=60)
    s1 = azacc.optimise_sites(five, ["E"], (-100, 300, -100, 500), region, starts=8, max_steps=60, devices=one)
    out["sites_value"] = abs(s4.value / s1.value - 1)
    out["sites_position"] = float(np.max(np.abs(np.asarray(s4.scene.positions) - np.asarray(s1.scene.positions))))
    w4 = azacc.sweep(scene, region, "sigma_azimuth", "C", np.radians([0.02, 0.04, 0.08, 0.16]))
    w1 = azacc.sweep(scene, region, "sigma_azimuth", "C", np.radians([0.02, 0.04, 0.08, 0.16]), devices=one)
    out["sweep"] = float(np.max(np.abs(w4.objective / w1.objective - 1)))
    print(json.dumps(out))
    """
)


@pytest.mark.slow
def test_sharded_over_four_host_devices_equals_one_device():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4", JAX_PLATFORMS="cpu")
    run = subprocess.run(
        [sys.executable, "-c", _SHARDED], capture_output=True, text=True, env=env, timeout=600
    )
    assert run.returncode == 0, run.stderr[-3000:]
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["tile_devices"] == 4  # the tile really ran on four devices
    # Sharding changes only the order of nothing: each point and each start is computed alone.
    assert out["grid_J"] <= 1e-14 and out["grid_J_k"] <= 1e-14
    assert out["sweep"] <= 1e-14
    assert out["sites_value"] <= 1e-12 and out["sites_position"] <= 1e-9
