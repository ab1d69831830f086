"""Coverage: maximum and minimum range, the radar horizon; J over the radars that see a point."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import azacc
from azacc._engine.coverage import Coverage
from azacc._maps.grid import grid_plan

from .helpers import assert_gradient_matches, random_points, random_scene


def _covered(rng, m=5):
    base = random_scene(rng, m)
    return base.replace(
        max_range=rng.uniform(150, 500, m), min_range=rng.uniform(0, 20, m), height=rng.uniform(0.01, 0.05, m)
    )


def _sub_scene(scene, keep):
    return azacc.Scene(
        np.asarray(scene.positions)[keep],
        np.asarray(scene.sigma_range)[keep],
        np.asarray(scene.sigma_azimuth)[keep],
        np.asarray(scene.n)[keep],
    )


@pytest.mark.parametrize("altitude", [None, 3.0])
@pytest.mark.slow
def test_J_counts_exactly_the_radars_that_see(altitude):
    rng = np.random.default_rng(11)
    scene = _covered(rng)
    points = random_points(rng, scene, 60)
    j = np.asarray(azacc.J(scene, points, altitude=altitude, in_view=True))
    honest = np.asarray(azacc.J(scene, points, altitude=altitude))
    jk = np.asarray(azacc.J_k(scene, points, altitude=altitude))
    pos = np.asarray(scene.positions)
    limit = np.asarray(scene.max_range)
    if altitude is not None:
        limit = np.minimum(
            limit,
            np.sqrt(2 * 4 / 3 * 6371 * np.asarray(scene.height)) + math.sqrt(2 * 4 / 3 * 6371 * altitude),
        )
    checked = 0
    for p, jp, hp, jkp in zip(points, j, honest, jk):
        r = np.hypot(*(pos - p).T)
        keep = (r <= limit) & (r >= np.asarray(scene.min_range))
        assert np.all(np.isposinf(jkp[~keep]))
        # The honest J sums over all radars: +inf unless every one sees the point.
        assert np.isposinf(hp) == (not keep.all())
        if keep.all():
            np.testing.assert_allclose(hp, azacc.J(_sub_scene(scene, keep), p), rtol=1e-12)
        if keep.sum() < 2:
            assert np.isposinf(jp)
            continue
        sub = _sub_scene(scene, keep)  # the independent reference: a scene of the visible radars only
        np.testing.assert_allclose(jp, azacc.J(sub, p), rtol=1e-12)
        np.testing.assert_allclose(jkp[keep], azacc.J_k(sub, p), rtol=1e-12)
        checked += 1
    assert checked > 10


def test_horizon_formula():
    scene = azacc.Scene([[0.0, 0.0], [50.0, 0.0]], [0.1, 0.1], [1e-3, 1e-3], [10, 10], height=[0.02, 0.02])
    d = math.sqrt(2 * (4 / 3) * 6371 * 0.02) + math.sqrt(2 * (4 / 3) * 6371 * 3.0)
    np.testing.assert_allclose(azacc.horizon_range(scene, 3.0), [d, d], rtol=1e-14)
    inside, outside = np.array([25.0, d * 0.99]), np.array([25.0, d * 1.01])
    assert np.isfinite(azacc.J(scene, inside, altitude=3.0)) and np.isposinf(
        azacc.J(scene, outside, altitude=3.0)
    )
    assert np.isfinite(azacc.J(scene, outside))  # no altitude: no horizon


@pytest.mark.parametrize("in_view", [True, False])
@pytest.mark.slow
def test_smooth_visibility_is_differentiable_and_tends_to_sharp(in_view):
    rng = np.random.default_rng(3)
    scene = _covered(rng, 4)
    if not in_view:  # reach far enough that some points are seen by all four
        scene = scene.replace(max_range=np.asarray(scene.max_range) + 400)
    points = random_points(rng, scene, 30)
    sharp = np.asarray(azacc.J(scene, points, in_view=in_view))
    finite = np.isfinite(sharp)
    assert finite.sum() >= 5
    narrow = np.asarray(azacc.J(scene, points, transition=1e-4, in_view=in_view))
    np.testing.assert_allclose(narrow[finite], sharp[finite], rtol=1e-6)

    def f(max_range):
        j = azacc.J(scene.replace(max_range=max_range), points, transition=20.0, in_view=in_view)
        return jnp.sum(jnp.where(finite, j, 0))

    grad = jax.grad(f)(jnp.asarray(scene.max_range))
    assert np.all(np.isfinite(grad)) and np.any(grad != 0)
    assert_gradient_matches(grad, f, np.asarray(scene.max_range))


def test_a_traced_edge_width_is_the_same_visibility_and_one_program():
    from azacc._engine.coverage import visibility

    rng = np.random.default_rng(5)
    scene = _covered(rng, 3)
    r2 = jnp.asarray(rng.uniform(0, 4e5, 50))
    for width in (0.5, 8.0, 40.0):
        fixed = visibility(scene, 1, r2, Coverage(None, width))
        traced = jax.jit(lambda w: visibility(scene, 1, r2, Coverage(None, w)))(jnp.asarray(width))
        np.testing.assert_allclose(traced, fixed, rtol=1e-14, atol=0)
    assert Coverage(None, jnp.asarray(3.0)).smooth and not Coverage(None, 0.0).smooth
    for bad in (0.0, -1.0, np.nan):  # an array width is a smooth edge: > 0 and finite
        with pytest.raises(ValueError, match="edge width > 0"):
            Coverage(None, jnp.asarray(bad))
    with pytest.raises(ValueError, match="one finite edge width"):
        Coverage(None, jnp.ones(2))


def test_covariance_rows_of_unseen_radars():
    scene = azacc.Scene(
        [[0.0, 0.0], [100.0, 0.0], [50.0, 80.0]],
        [0.1] * 3,
        [1e-3] * 3,
        [10.0] * 3,
        max_range=[1000.0, 1000.0, 30.0],
    )
    cov = np.asarray(azacc.bias_covariance(scene, np.array([50.0, 10.0])))
    assert np.isposinf(cov[2, 2]) and np.all(cov[2, :2] == 0) and np.all(np.isfinite(cov[:2, :2]))
    ref = np.asarray(azacc.bias_covariance(_sub_scene(scene, [0, 1]), np.array([50.0, 10.0])))
    np.testing.assert_allclose(cov[:2, :2], ref, rtol=1e-12)


def test_grid_counts_visible_radars_and_scene_checks():
    scene = azacc.Scene(
        [[0.0, 0.0], [100.0, 0.0]], [0.1, 0.1], [1e-3, 1e-3], [10, 10], max_range=[80.0, 80.0]
    )
    grid = azacc.evaluate_grid(scene, np.linspace(-100, 200, 31), np.linspace(-50, 50, 11))
    d0 = np.hypot(*np.meshgrid(grid.x - 0, grid.y))
    d1 = np.hypot(*np.meshgrid(grid.x - 100, grid.y))
    np.testing.assert_array_equal(grid.visible, (d0 <= 80).astype(int) + (d1 <= 80))
    assert np.all(np.isposinf(grid.J[grid.visible < 2]))
    with pytest.raises(ValueError, match="max_range 5 km is not above min_range 10 km"):
        scene.replace(max_range=[80.0, 5.0], min_range=[0.0, 10.0])
    assert (
        azacc.evaluate_grid(scene.replace(max_range=[1e9, 1e9]), [1.0, 2.0], [1.0, 2.0]).visible is not None
    )
    assert azacc.evaluate_grid(azacc.scenarios.novosibirsk(), [1.0, 2.0], [1.0, 2.0]).visible is None


@pytest.mark.slow
def test_optimiser_on_the_geodetic_scenario_with_coverage():
    scenario = azacc.scenarios.builtin("west_siberia")
    scene = scenario.scene
    region = np.stack(np.meshgrid(np.linspace(0, 150, 12), np.linspace(0, 120, 12)), -1).reshape(-1, 2)
    box = (-100.0, 250.0, -100.0, 400.0)  # holds KLP's own site, the first start
    # J over the radars in view: the region is not seen by all five radars.
    result = azacc.optimise_sites(scene, "KLP", box, region, altitude=3.0, starts=12, in_view=True)
    assert np.isfinite(result.value) and result.value <= result.initial_value
    xs, ys = np.linspace(*box[:2], 71), np.linspace(*box[2:], 71)
    brute = azacc.site_landscape(scene, "KLP", xs, ys, region, altitude=3.0, in_view=True)
    assert result.value <= np.min(brute) * 1.005
    recomputed = float(azacc.region_objective(result.scene, region, altitude=3.0, in_view=True))
    assert recomputed == pytest.approx(result.value, rel=1e-12)


def test_scenario_coverage_keys(tmp_path):
    from .test_scenario import two_radars, write

    text = two_radars().replace("n = 20\n", "n = 20\nmax_range_km = 250.0\nmin_range_km = 2.0\n", 1)
    scene = azacc.load_scenario(write(tmp_path, text))
    assert scene.coverage and float(scene.max_range[0]) == 250 and np.isposinf(float(scene.max_range[1]))
    bad = two_radars().replace("n = 20\n", "n = 20\nmax_range_km = 5.0\nmin_range_km = 10.0\n", 1)
    with pytest.raises(azacc.ScenarioError, match="max_range_km 5 must be above min_range_km 10"):
        azacc.load_scenario(write(tmp_path, bad))


def test_cli_flight_level(tmp_path, capsys):
    from azacc.cli import main

    assert (
        main(
            [
                "map",
                "--scenario",
                "west_siberia",
                "--flight-level",
                "100",
                "--criterion",
                "J_view",  # at FL100 no point is seen by all radars: J over the radars in view
                "--step",
                "10",
                "--out",
                str(tmp_path / "fl.png"),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "seen by fewer than two radars (no estimate, hatched):" in out
    assert main(["map", "--flight-level", "-5", "--out", str(tmp_path / "x.png")]) == 2


def _logistic(z):
    return 1 / (1 + np.exp(-z))


def _honest_reference(scene, point, transition):
    """J² over all radars by eq. (8) in NumPy: P = diag(σ_A²/(v n)) + B K⁻¹ Bᵀ, K weighed by v."""
    pos = np.asarray(scene.positions)
    d = point - pos
    r = np.hypot(*d.T)
    lo, hi = np.asarray(scene.min_range), np.asarray(scene.max_range)
    if transition == 0:
        v = ((r >= lo) & (r <= hi)).astype(float)
    else:
        v = np.where(lo > 0, _logistic((r - lo) / transition), 1) * _logistic((hi - r) / transition)
    w = v * np.asarray(scene.n) / np.asarray(scene.sigma_range) ** 2
    e1 = d / r[:, None]
    k = np.einsum("k,ka,kb->ab", w, e1, e1)
    b = np.stack([e1[:, 1], -e1[:, 0]], -1) / r[:, None]
    with np.errstate(divide="ignore"):
        floor = np.asarray(scene.sigma_azimuth) ** 2 / (v * np.asarray(scene.n))
    if not np.all(np.isfinite(floor)):
        return np.inf  # a radar that does not see: its bias is not estimated (K may be singular too)
    return float(np.sum(floor + np.einsum("ka,ab,kb->k", b, np.linalg.inv(k), b)))


@pytest.mark.parametrize("transition", [0.0, 15.0])
def test_honest_J_sums_the_variances_of_all_radars(transition):
    rng = np.random.default_rng(5)
    scene = _covered(rng, 5)
    scene = scene.replace(max_range=np.asarray(scene.max_range) + 300)  # some points seen by all
    # Points all radars see (near the radars' centroid, beyond the blind zones) and points some
    # radar cannot see (spread over and beyond the network).
    centre = np.asarray(scene.positions).mean(0)
    near = centre + rng.uniform(-60, 60, (20, 2))
    points = np.concatenate([near, random_points(rng, scene, 20), centre + rng.uniform(-2000, 2000, (20, 2))])
    honest = np.asarray(azacc.J(scene, points, transition=transition))
    in_view = np.asarray(azacc.J(scene, points, transition=transition, in_view=True))
    jk = np.asarray(azacc.J_k(scene, points, transition=transition))
    ref = np.sqrt([_honest_reference(scene, p, transition) for p in points])
    finite = np.isfinite(ref)
    assert finite.sum() >= 5 and (~finite).sum() >= 5 if transition == 0 else finite.all()
    np.testing.assert_array_equal(np.isposinf(honest), ~finite)
    np.testing.assert_allclose(honest[finite], ref[finite], rtol=1e-10)
    np.testing.assert_allclose(honest**2, np.sum(jk**2, -1), rtol=1e-12)
    # Over all radars the honest J is never below J over the radars in view.
    assert np.all(honest[finite] >= in_view[finite] * (1 - 1e-12))


def test_honest_J_without_coverage_equals_J_in_view():
    rng = np.random.default_rng(6)
    scene = random_scene(rng, 4)
    points = random_points(rng, scene, 20)
    np.testing.assert_array_equal(azacc.J(scene, points), azacc.J(scene, points, in_view=True))


def test_honest_J_grows_to_inf_at_a_smooth_edge_without_nan():
    scene = azacc.Scene(
        [[0.0, 0.0], [100.0, 0.0], [50.0, 80.0]], [0.1] * 3, [1e-3] * 3, [10.0] * 3, max_range=[200.0] * 3
    )
    # Ever further outside radar 0's edge: v_0 → 0, J² ∝ 1/v_0, until v_0 underflows (+inf).
    xs = np.array([150.0, 250.0, 400.0, 2000.0, 4000.0, 1e5])
    points = np.stack([-xs, np.zeros_like(xs)], -1)
    j = np.asarray(azacc.J(scene, points, transition=10.0))
    assert np.all(np.diff(j[np.isfinite(j)]) > 0) and np.isposinf(j[-1]) and np.isfinite(j[0])

    def total(pos):
        values = azacc.J(scene.replace(positions=pos), points, transition=10.0)
        return jnp.sum(jnp.where(jnp.isfinite(values), values, 0))

    grad = np.asarray(jax.grad(total)(jnp.asarray(scene.positions)))
    assert np.all(np.isfinite(grad)) and np.any(grad != 0)
    point_grad = np.asarray(jax.grad(lambda p: azacc.J(scene, p, transition=10.0))(points[-1]))
    assert np.all(point_grad == 0)  # an infinite point contributes nothing


@pytest.mark.parametrize("transition", [0.0, 20.0])
@pytest.mark.slow
def test_honest_J_alike_on_the_general_path(transition):
    rng = np.random.default_rng(8)
    scene = _covered(rng, 4)
    points = random_points(rng, scene, 25)
    negligible = azacc.Reference(1e3, 1e-6)  # forces the general path, changes nothing
    for in_view in (True, False):
        closed = np.asarray(azacc.J(scene, points, transition=transition, in_view=in_view))
        general = np.asarray(
            azacc.J(scene, points, transition=transition, in_view=in_view, reference=negligible)
        )
        finite = np.isfinite(closed)
        assert finite.sum() >= 3 and (transition > 0 or (~finite).sum() >= 3)
        np.testing.assert_allclose(general[finite], closed[finite], rtol=1e-8)
        # Where the closed form is +inf (a radar, or all but one, out of view) the reference's 1e-12
        # of information is all that pins the track: in exact arithmetic the variance is finite but
        # at the rounding floor of the information (either +inf or beyond a radian, never a value).
        assert np.all(general[~finite] > 1.0)


@pytest.mark.parametrize("transition", [0.0, 20.0])
@pytest.mark.slow
def test_grid_records_in_view_and_culls_the_honest_J_exactly(transition):
    rng = np.random.default_rng(9)
    scene = _covered(rng, 12)
    scene = scene.replace(max_range=rng.uniform(120, 200, 12))  # short reach: tiles see few radars
    x, y = np.linspace(-400, 400, 41), np.linspace(-400, 400, 37)
    for in_view in (True, False):
        kw = dict(transition=transition, in_view=in_view, tile_points=64)
        culled = azacc.evaluate_grid(scene, x, y, cull=True, **kw)
        dense = azacc.evaluate_grid(scene, x, y, cull=False, **kw)
        assert culled.in_view is in_view and dense.in_view is in_view
        np.testing.assert_array_equal(np.isposinf(culled.J), np.isposinf(dense.J))
        finite = np.isfinite(dense.J)
        np.testing.assert_allclose(culled.J[finite], dense.J[finite], rtol=1e-9)
        points = np.stack(np.meshgrid(x, y), -1)
        direct = np.asarray(azacc.J(scene, points, transition=transition, in_view=in_view))
        np.testing.assert_allclose(dense.J, direct, rtol=1e-12)
    plan = grid_plan(scene, x, y, 64, Coverage(None, 0.0), None, True, None)
    assert plan.views is not None  # the sharp maps above were really culled


def test_a_map_names_the_coverage_not_the_geometry_where_a_radar_does_not_see():
    import matplotlib.pyplot as plt

    from azacc.plotting import plot_map

    west = azacc.scenarios.builtin("west_siberia")
    x, y = np.linspace(-250, 350, 41), np.linspace(-250, 450, 41)
    honest = azacc.evaluate_grid(west.scene, x, y, per_radar=False, altitude=9.144)
    m = west.scene.num_radars
    unseen = honest.unseen()
    # The honest J is +inf exactly where some radar does not see (beyond the hatched points):
    # there and only there, it is coverage; nowhere is it the geometry.
    expected = ~np.isfinite(honest.J) & (honest.visible < m) & ~honest.too_few()
    np.testing.assert_array_equal(unseen, expected)
    assert unseen.mean() > 0.3 and np.all(np.isfinite(honest.J) | honest.too_few() | unseen)
    in_view = azacc.evaluate_grid(west.scene, x, y, per_radar=False, altitude=9.144, in_view=True)
    assert not in_view.unseen().any()
    labels = [t.get_text() for t in plot_map(honest).axes[0].get_legend().get_texts()]
    assert "∞ (a radar does not see it)" in labels and "∞ (degenerate geometry)" not in labels
    plt.close("all")
    # Without coverage, infinite points are the geometry's: radars on one line see none of it.
    line = azacc.Scene(
        positions=[[0.0, 0.0], [100.0, 0.0]], sigma_range=[0.05, 0.05], sigma_azimuth=[1e-3, 1e-3], n=[10, 10]
    )
    grid = azacc.evaluate_grid(line, np.linspace(-50, 150, 41), np.linspace(-100, 100, 41), per_radar=False)
    assert grid.unseen() is None
    fig = plot_map(grid)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert np.mean(~np.isfinite(grid.J)) > 1e-3 and "∞ (degenerate geometry)" in labels
    plt.close("all")


def test_the_default_map_box_holds_every_point_two_radars_see(tmp_path):
    from azacc.cli.common import default_box

    path = tmp_path / "cov.toml"
    radars = [("A", 0.0, 0.0, 200.0), ("B", 150.0, 0.0, 400.0), ("C", 50.0, 120.0, 150.0)]
    path.write_text(
        'name = "cov"\n'
        + "".join(
            f'[[radar]]\nname = "{n}"\nx_km = {x}\ny_km = {y}\nsigma_range_m = 50.0\n'
            f"sigma_azimuth_deg = 0.05\nn = 60\nmax_range_km = {r}\n"
            for n, x, y, r in radars
        )
    )
    scenario = azacc.read_scenario(path)
    x0, x1, y0, y1 = default_box(scenario)
    # Brute force: the points of a wide grid that two radars reach, by distance written here.
    xs, ys = np.meshgrid(np.linspace(-700, 700, 281), np.linspace(-700, 700, 281))
    seen = sum(np.hypot(xs - x, ys - y) <= r for _, x, y, r in radars)
    inside = (xs >= x0) & (xs <= x1) & (ys >= y0) & (ys <= y1)
    assert np.all(inside[seen >= 2])
    twice = (xs[seen >= 2].min(), xs[seen >= 2].max(), ys[seen >= 2].min(), ys[seen >= 2].max())
    # No wider than the overlap's box, rounded out to 10 km (and the grid's 5 km step).
    assert twice[0] - 15 <= x0 and x1 <= twice[1] + 15 and twice[2] - 15 <= y0 and y1 <= twice[3] + 15
