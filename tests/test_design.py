"""Design: objectives, optimise_zone and optimise_sites against exhaustive search, sensitivities."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import azacc

from .helpers import assert_gradient_matches, central_difference

BOX = (-100.0, 300.0, -100.0, 500.0)


@pytest.fixture(scope="module")
def scene():
    return azacc.scenarios.novosibirsk()


@pytest.fixture(scope="module")
def five(scene):
    """The paper's radars and a fifth, E, to be sited."""
    return azacc.Scene(
        np.vstack([scene.positions, [[150.0, 250.0]]]),
        np.append(scene.sigma_range, 0.07),
        np.append(scene.sigma_azimuth, np.radians(0.08)),
        np.append(scene.n, 30.0),
        names=[*scene.names, "E"],
    )


def _region(x0, x1, y0, y1, n):
    return np.stack(np.meshgrid(np.linspace(x0, x1, n), np.linspace(y0, y1, n)), -1).reshape(-1, 2)


def test_region_objective_aggregates(scene):
    region = _region(50, 250, 100, 400, 12)
    weights = np.random.default_rng(1).uniform(0, 2, len(region))
    j = np.asarray(azacc.J(scene, region))
    assert float(azacc.region_objective(scene, region)) == pytest.approx(j.mean(), rel=1e-13)
    assert float(azacc.region_objective(scene, region, weights)) == pytest.approx(
        np.sum(weights * j) / weights.sum(), rel=1e-13
    )
    assert float(azacc.region_objective(scene, region, aggregate="max")) == j.max()
    smooth = float(azacc.region_objective(scene, region, weights, aggregate="max", smooth=True))
    w = weights / weights.sum()
    assert smooth == pytest.approx(np.sum(w * j**64) ** (1 / 64), rel=1e-12)
    assert j.max() * w[np.argmax(j)] ** (1 / 64) <= smooth <= j.max()
    jk = np.asarray(azacc.J_k(scene, region))[:, 2]
    assert float(azacc.region_objective(scene, region, radar="C")) == pytest.approx(jk.mean(), rel=1e-13)


def test_region_objective_gradient_matches_finite_differences(scene):
    region = _region(50, 250, 100, 400, 6)

    for aggregate, smooth in (("mean", False), ("max", True)):

        def f(positions):
            return azacc.region_objective(
                scene.replace(positions=positions), region, aggregate=aggregate, smooth=smooth
            )

        grad = jax.grad(f)(jnp.asarray(scene.positions))
        assert_gradient_matches(grad, f, np.asarray(scene.positions))


@pytest.mark.parametrize("radar", [None, "A", "C"])
@pytest.mark.slow
def test_optimise_zone_matches_brute_force(scene, radar):
    result = azacc.optimise_zone(scene, BOX, radar)
    x, y = np.arange(BOX[0], BOX[1] + 0.5, 1.0), np.arange(BOX[2], BOX[3] + 0.5, 1.0)
    grid = azacc.evaluate_grid(scene, x, y)
    brute = grid.best(radar)[2]
    # The continuous optimum can only beat the 1 km grid's best, and not by much.
    assert brute * (1 - 1e-4) <= result.value <= brute * (1 + 1e-9)
    assert BOX[0] <= result.point[0] <= BOX[1] and BOX[2] <= result.point[1] <= BOX[3]
    k = None if radar is None else scene.index(radar)
    recomputed = azacc.J(scene, result.point) if k is None else azacc.J_k(scene, result.point)[k]
    assert result.value == pytest.approx(float(recomputed), rel=1e-14)
    assert result.success and result.steps > 0 and result.history.shape[1] == 16


@pytest.mark.slow
def test_optimise_zone_finds_a_boundary_optimum(scene):
    # Radar A's own J_k is best far from A: in this box, on its north-east corner region.
    box = (0.0, 50.0, 0.0, 50.0)
    result = azacc.optimise_zone(scene, box, "A")
    grid = azacc.evaluate_grid(scene, np.linspace(0, 50, 201), np.linspace(0, 50, 201))
    assert result.value <= grid.best("A")[2] * (1 + 1e-9)
    assert np.isclose(result.point, [box[1], box[3]]).all()


def test_smooth_worst_case_with_an_infinite_point_has_finite_gradient(scene):
    region = np.vstack([_region(50, 250, 100, 400, 4), np.asarray(scene.positions)[:1]])  # a point on A

    def f(pos):
        return azacc.region_objective(scene.replace(positions=pos), region, aggregate="max", smooth=True)

    assert np.isposinf(float(f(scene.positions)))
    assert np.all(np.isfinite(jax.grad(f)(jnp.asarray(scene.positions))))


@pytest.mark.slow
def test_closed_polygon_is_accepted(five):
    region = _region(50, 250, 100, 400, 6)
    square = [[100.0, -50.0], [300.0, -50.0], [300.0, 450.0], [100.0, 450.0]]
    a = azacc.optimise_sites(five, "E", BOX, region, allowed=square, starts=4)
    b = azacc.optimise_sites(five, "E", BOX, region, allowed=square + square[:1], starts=4)
    np.testing.assert_allclose(a.sites, b.sites)


@pytest.mark.slow
def test_optimise_sites_one_new_radar_matches_brute_force(five):
    # The region and starts of `test_constraints_separation_and_polygon`'s free run: one compiled
    # program serves both.
    region = _region(50, 250, 100, 400, 8)
    result = azacc.optimise_sites(five, "E", BOX, region, starts=16)
    xs, ys = np.linspace(BOX[0], BOX[1], 161), np.linspace(BOX[2], BOX[3], 241)
    brute = azacc.site_landscape(five, "E", xs, ys, region).min()
    recomputed = float(azacc.region_objective(result.scene, region))
    assert recomputed == pytest.approx(result.value, rel=1e-13)
    assert recomputed <= brute * 1.005
    assert result.value <= result.initial_value
    np.testing.assert_array_equal(np.asarray(result.scene.positions)[:4], np.asarray(five.positions)[:4])
    assert result.success and result.sites.shape == (16, 1, 2) and result.history.shape[1] == 16


@pytest.mark.slow
def test_optimise_sites_worst_case_matches_brute_force(five):
    region = _region(50, 250, 100, 400, 8)
    result = azacc.optimise_sites(five, ["E"], BOX, region, aggregate="max", starts=16)
    xs, ys = np.linspace(BOX[0], BOX[1], 161), np.linspace(BOX[2], BOX[3], 241)
    brute = azacc.site_landscape(five, "E", xs, ys, region, aggregate="max").min()
    assert result.value == pytest.approx(
        float(azacc.region_objective(result.scene, region, aggregate="max")), rel=1e-13
    )
    assert result.value <= brute * 1.005


@pytest.mark.slow
def test_optimise_two_sites_matches_brute_force(scene):
    # Move C and D together: a 4-D search, brute force on a 21 × 21 grid per radar (194,481 pairs).
    region = _region(50, 250, 100, 400, 6)
    box = (0.0, 300.0, 0.0, 400.0)
    result = azacc.optimise_sites(scene, ["C", "D"], box, region, starts=24)
    xs, ys = np.linspace(box[0], box[1], 21), np.linspace(box[2], box[3], 21)
    cands = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)

    @jax.jit
    def objective(pair):
        positions = scene.positions.at[2].set(pair[0]).at[3].set(pair[1])
        return azacc.region_objective(scene.replace(positions=positions), region)

    pairs = np.stack(np.broadcast_arrays(cands[:, None], cands[None, :]), 2).reshape(-1, 2, 2)
    brute = float(jnp.min(jax.lax.map(objective, jnp.asarray(pairs), batch_size=4096)))
    assert result.value <= brute * 1.005


@pytest.mark.slow
def test_constraints_separation_and_polygon(five):
    region = _region(50, 250, 100, 400, 8)
    free = azacc.optimise_sites(five, "E", BOX, region, starts=16)  # as the test above
    # A polygon that excludes the free optimum (on the west edge) and a separation from D.
    polygon = np.array([[100.0, -50.0], [300.0, -50.0], [300.0, 450.0], [100.0, 450.0]])
    result = azacc.optimise_sites(five, "E", BOX, region, allowed=polygon, min_separation=30.0, starts=8)
    site = np.asarray(result.scene.positions)[4]
    assert 100 - 1e-3 <= site[0] <= 300 and -50 <= site[1] <= 450
    assert np.min(np.hypot(*(np.asarray(five.positions)[:4] - site).T)) >= 30 - 1e-3
    assert result.value >= free.value and result.feasible[result.best_start]
    # Brute force over the allowed candidates.
    xs, ys = np.linspace(100, 300, 81), np.linspace(-50, 450, 201)
    land = azacc.site_landscape(five, "E", xs, ys, region)
    cx, cy = np.meshgrid(xs, ys)
    d = np.min(
        np.hypot(
            cx[..., None] - np.asarray(five.positions)[:4, 0],
            cy[..., None] - np.asarray(five.positions)[:4, 1],
        ),
        -1,
    )
    assert result.value <= land[d >= 30].min() * 1.005


@pytest.mark.slow
def test_separation_keeps_moved_radars_apart(scene):
    region = _region(50, 250, 100, 400, 6)
    result = azacc.optimise_sites(
        scene, ["C", "D"], (-100.0, 0.0, 0.0, 500.0), region, min_separation=80.0, starts=8
    )
    c, d = np.asarray(result.scene.positions)[2:]
    assert np.hypot(*(c - d)) >= 80 - 1e-3


@pytest.mark.slow
def test_random_starts_need_an_explicit_key(five):
    region = _region(50, 250, 100, 400, 6)
    a = azacc.optimise_sites(five, "E", BOX, region, starts=4, key=jax.random.key(0))
    b = azacc.optimise_sites(five, "E", BOX, region, starts=4, key=jax.random.key(0))
    np.testing.assert_array_equal(a.sites, b.sites)
    c = azacc.optimise_sites(five, "E", BOX, region, starts=4)
    assert not np.array_equal(a.sites, c.sites)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(movable=[]), "nothing is movable"),
        (dict(movable="Z"), "unknown radar 'Z'"),
        (dict(bounds=(10, 0, 0, 10)), "xmin < xmax"),
        (dict(region=np.zeros((0, 2))), "non-empty array of points"),
        (dict(weights=np.zeros(36)), "not all zero"),
        (dict(aggregate="median"), "aggregate must be one of mean, max"),
        (dict(min_separation=-1.0), "min_separation"),
        (dict(allowed=[[0, 0], [1, 1]]), "at least three"),
        (dict(allowed=[[1000, 1000], [1001, 1000], [1000, 1001]]), "no start lies in both"),
    ],
)
@pytest.mark.slow
def test_optimise_sites_bad_input(five, kwargs, match):
    args = dict(movable="E", bounds=BOX, region=_region(50, 250, 100, 400, 6))
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        azacc.optimise_sites(five, **args)


def test_sensitivities_agree_with_finite_differences_and_recomputation(scene):
    region = _region(50, 250, 100, 400, 10)
    sens = azacc.sensitivities(scene, region)
    assert sens.value == pytest.approx(float(azacc.region_objective(scene, region)), rel=1e-14)

    def f(sigma_azimuth):
        return azacc.region_objective(scene.replace(sigma_azimuth=sigma_azimuth), region)

    fd = central_difference(f, np.asarray(scene.sigma_azimuth))
    np.testing.assert_allclose(sens.gradient.sigma_azimuth, fd, rtol=1e-6)
    halved = np.asarray(scene.sigma_azimuth).copy()
    halved[1] /= 2
    assert sens.halve_sigma_azimuth[1] == pytest.approx(float(f(halved)), rel=1e-14)
    table = sens.table("arcmin")
    assert table.splitlines()[0].startswith("mean J = ") and len(table.splitlines()) == 1 + 1 + 4 + 2
    what, name, pct = sens.best_upgrade()
    assert (
        what == "halving σ_azimuth"
        and name == "B"
        and pct == pytest.approx(100 * (1 - sens.halve_sigma_azimuth[1] / sens.value))
    )


@pytest.mark.slow
def test_multistart_reads_the_solvers_value_and_keeps_failure_reasons(scene):
    # The driver reads f at the accepted iterate from optimistix's BFGS state (`f_info.f`):
    # pinned here against the objective itself, so that an optimistix change is caught.
    import optimistix as optx

    from azacc._design.optimise import multistart_minimise

    def fn(y, args):
        return jnp.sum((y - args) ** 2) + jnp.sum(y**4)

    solver = optx.BFGS(rtol=1e-8, atol=1e-10)
    state = solver.init(
        lambda y, a: (fn(y, a), None),
        jnp.ones(2),
        jnp.zeros(2),
        {},
        jax.ShapeDtypeStruct((), jnp.float64),
        None,
        frozenset(),
    )
    y, state, _ = solver.step(
        lambda y, a: (fn(y, a), None), jnp.ones(2), jnp.zeros(2), {}, state, frozenset()
    )
    assert float(state.f_info.f) == pytest.approx(float(fn(y, jnp.zeros(2))), rel=1e-12)
    out = multistart_minimise(fn, jnp.array([[1.0, 2.0], [3.0, -1.0]]), jnp.array([0.5, 0.5]), max_steps=50)
    assert out.reasons == ("converged", "converged")
    np.testing.assert_allclose(out.value, [fn(v, jnp.array([0.5, 0.5])) for v in out.y], rtol=1e-12)
    short = multistart_minimise(fn, jnp.array([[30.0, 20.0]]), jnp.array([0.5, 0.5]), max_steps=2, segment=1)
    assert short.reasons == ("not converged within max_steps = 2",) and not bool(short.success[0])


def test_landscape_axes_keep_off_the_region_lattice(five):
    # The guide's siting map: 81 nodes over the box put a node on every region point of a 10 km
    # lattice, where the moved radar sits on a point of the region and the mean is +inf.
    region = np.stack(np.meshgrid(np.arange(50, 251, 10.0), np.arange(100, 401, 10.0)), -1).reshape(-1, 2)
    naive = np.linspace(BOX[0], BOX[1], 81), np.linspace(BOX[2], BOX[3], 81)
    assert (naive[0][60], naive[1][28]) == (200.0, 110.0)  # a point of the region
    assert np.isposinf(azacc.site_landscape(five, "E", naive[0][60:61], naive[1][28:29], region)).all()
    xs, ys = azacc.landscape_axes(BOX, region)
    assert xs.size >= 81 and ys.size >= 81
    assert (xs[0], xs[-1], ys[0], ys[-1]) == BOX
    for nodes, coords in ((xs, region[:, 0]), (ys, region[:, 1])):
        step = nodes[1] - nodes[0]
        assert np.abs(nodes[:, None] - coords[None, :]).min() >= 0.05 * step
    # Where the region's points lie, the landscape is finite at every node now.
    inside = (xs >= 40) & (xs <= 260), (ys >= 90) & (ys <= 410)
    assert np.isfinite(azacc.site_landscape(five, "E", xs[inside[0]][::4], ys[inside[1]][::4], region)).all()


def test_design_map_stars_the_best_allowed_point(five):
    from azacc.plotting import plot_design

    region = _region(50, 250, 100, 400, 6)
    xs, ys = np.linspace(-100, 300, 41), np.linspace(-100, 500, 61)
    values = azacc.site_landscape(five, "E", xs, ys, region)
    grid = azacc.GridMap(xs, ys, values, None, five.names, np.asarray(five.positions))
    triangle = np.array([[0.0, 0.0], [300.0, 0.0], [300.0, 500.0]])
    cx, cy = np.meshgrid(xs, ys)
    inside = (cy >= 0) & (cx <= 300) & (cy <= 500 * cx / 300)  # the triangle, written out
    iy, ix = np.unravel_index(np.argmin(np.where(inside, values, np.inf)), values.shape)
    free = grid.best()
    assert not inside[list(ys).index(free[1]), list(xs).index(free[0])]  # the free best is excluded

    def star(fig):
        (line,) = [h for h in fig.axes[0].get_lines() if h.get_marker() == "*"]
        return tuple(np.ravel(line.get_data())), line.get_label()

    assert star(plot_design(grid, polygon=triangle)) == ((xs[ix], ys[iy]), "best allowed point")
    assert star(plot_design(grid)) == ((free[0], free[1]), "best point")
    import matplotlib.pyplot as plt

    plt.close("all")
