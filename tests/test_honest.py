"""Honest network criteria in the design optimisers: J over all radars by default (a radar that
does not see a point has an unestimated bias, so J is +inf there), J over the radars in view only
when asked; and one compilation per problem shape (radar index and start count traced or padded)."""

import collections

import jax
import jax.monitoring
import jax.numpy as jnp
import numpy as np
import pytest

import azacc
from azacc._design.optimise import multistart_minimise, start_bucket
from azacc._design.siting import visible_counts

FL300_KM = 300 * 100 * 0.3048 / 1000  # 9.144 km
WEST_BOX = (-250.0, 350.0, -250.0, 450.0)  # west_siberia's [map] region
EAST_BOX = (150.0, 350.0, -250.0, 450.0)  # seen by at most 4 of its 5 radars at FL300


@pytest.fixture(scope="module")
def west():
    return azacc.scenarios.builtin("west_siberia").scene


def _lattice(box, step):
    x, y = np.arange(box[0], box[1] + 1e-9, step), np.arange(box[2], box[3] + 1e-9, step)
    return x, y, np.stack(np.meshgrid(x, y), -1)


def _seen_by_brute_force(scene, points, altitude):
    """How many radars see each point: ranges against min_range and min(max_range, horizon),
    written here from the radar horizon formula (k = 4/3, R = 6371 km)."""
    pos = np.asarray(scene.positions)
    two_kr = 2 * 4 / 3 * 6371.0
    horizon = np.sqrt(two_kr * np.asarray(scene.height)) + np.sqrt(two_kr * altitude)
    limit = np.minimum(np.asarray(scene.max_range), horizon)
    r = np.linalg.norm(points[..., None, :] - pos, axis=-1)
    return np.sum((r >= np.asarray(scene.min_range)) & (r <= limit), axis=-1)


def test_visible_counts_match_the_horizon_written_out(west):
    _, _, points = _lattice(WEST_BOX, 25.0)
    np.testing.assert_array_equal(
        visible_counts(west, points, FL300_KM), _seen_by_brute_force(west, points, FL300_KM)
    )
    assert _seen_by_brute_force(west, _lattice(EAST_BOX, 2.0)[2], FL300_KM).max() == 4


def test_region_objective_is_honest_by_default(west):
    region = _lattice((0.0, 200.0, 0.0, 200.0), 20.0)[2].reshape(-1, 2)
    jk = np.asarray(azacc.J_k(west, region, altitude=FL300_KM))
    honest = np.sqrt(np.sum(jk**2, axis=-1))  # every radar's variance, +inf where one is unseen
    seen = _seen_by_brute_force(west, region, FL300_KM)
    assert np.all(np.isinf(honest[seen < 5])) and np.all(np.isfinite(honest[seen == 5]))
    inside = region[seen == 5]
    mean = float(azacc.region_objective(west, inside, altitude=FL300_KM))
    assert mean == pytest.approx(np.mean(honest[seen == 5]), rel=1e-12)
    assert np.isposinf(float(azacc.region_objective(west, region, altitude=FL300_KM)))
    view = float(azacc.region_objective(west, region, altitude=FL300_KM, in_view=True))
    j_view = np.asarray(azacc.J(west, region, altitude=FL300_KM, in_view=True))
    assert np.isfinite(view) and view == pytest.approx(np.mean(j_view), rel=1e-12)


@pytest.mark.slow
def test_honest_optimise_zone_on_west_siberia_is_no_fringe_point(west):
    result = azacc.optimise_zone(west, WEST_BOX, altitude=FL300_KM)
    assert result.success and result.message == "" and not result.in_view
    assert result.seen_by == result.radars == 5
    assert _seen_by_brute_force(west, result.point, FL300_KM) == 5
    # Against exhaustive search on a 2 km lattice. The optimiser minimises J on smooth edges
    # (2 km), which is ≥ the sharp J wherever every radar sees; so the sharp J at its optimum is
    # no higher than the smooth J's least lattice value. The optimum lies on NSK's coverage edge,
    # which the lattice's best point also lies within a cell of.
    x, y, lattice = _lattice(WEST_BOX, 2.0)
    smooth = np.asarray(azacc.J(west, lattice, altitude=FL300_KM, transition=2.0))
    assert result.value <= np.nanmin(smooth) * (1 + 1e-9)
    grid = azacc.evaluate_grid(west, x, y, altitude=FL300_KM)
    bx, by, brute = grid.best()
    assert brute <= result.value < np.nanmin(smooth)
    assert np.hypot(bx, by) == pytest.approx(150.0, abs=2.0) and np.hypot(*result.point) < 150.0
    assert result.value == pytest.approx(float(azacc.J(west, result.point, altitude=FL300_KM)), rel=1e-13)
    # J over the radars in view prefers a fringe seen by fewer radars, and is lower there: what
    # the honest default must not report.
    fringe = azacc.optimise_zone(west, WEST_BOX, altitude=FL300_KM, in_view=True)
    assert fringe.in_view and fringe.seen_by < 5 and fringe.value < result.value


@pytest.mark.slow
def test_honest_optimise_zone_says_when_no_point_is_seen_by_every_radar(west):
    result = azacc.optimise_zone(west, EAST_BOX, altitude=FL300_KM, starts=4)
    assert not result.success and np.isposinf(result.value) and np.all(np.isinf(result.values))
    assert result.message == (
        "no point of the box is seen by all 5 radars: a campaign needs several zones (azacc optimise zones)"
    )
    view = azacc.optimise_zone(west, EAST_BOX, altitude=FL300_KM, starts=4, in_view=True)
    assert np.isfinite(view.value) and view.message == "" and view.seen_by < 5


def test_smooth_honest_objective_is_finite_with_finite_gradient_off_coverage(west):
    # 50 km north of NSK's 150 km limit (and 14 km past TOM's): with 2 km edges 1/v ≈ e^25, large
    # but finite; the log the optimisers minimise has a slope of about 1/(2 × 2 km) per km there.
    point = jnp.array([0.0, 200.0])

    def log_j(p):
        return jnp.log(azacc.J(west, p, altitude=FL300_KM, transition=2.0))

    value, grad = jax.value_and_grad(log_j)(point)
    assert np.isfinite(float(value)) and float(value) > np.log(float(azacc.background(west))) + 10
    assert np.all(np.isfinite(np.asarray(grad)))
    h = 1e-3
    fd = (log_j(point + jnp.array([0, h])) - log_j(point - jnp.array([0, h]))) / (2 * h)
    assert float(grad[1]) == pytest.approx(float(fd), rel=1e-6)
    assert 0.2 < float(grad[1]) < 0.3  # ≈ 1/(2w): J² ∝ 1/v, v ≈ exp(−distance/w)


@pytest.mark.slow
def test_honest_optimise_sites_says_when_region_points_are_unseen(west):
    region = _lattice((0.0, 300.0, 0.0, 300.0), 50.0)[2].reshape(-1, 2)
    bounds = (100.0, 200.0, 100.0, 200.0)
    result = azacc.optimise_sites(west, "TOM", bounds, region, altitude=FL300_KM, starts=2, max_steps=20)
    assert not result.success and np.isposinf(result.value)
    seen = _seen_by_brute_force(result.scene, region, FL300_KM)
    assert result.unseen_points == int(np.count_nonzero(seen < 5)) > 0
    assert "not seen by all 5 radars" in result.message and "in_view=True" in result.message
    view = azacc.optimise_sites(
        west, "TOM", bounds, region, altitude=FL300_KM, starts=2, max_steps=20, in_view=True
    )
    assert np.isfinite(view.value) and view.message == ""


@pytest.mark.slow
def test_honest_sensitivities_refuse_unseen_region_points(west):
    region = _lattice((0.0, 300.0, 0.0, 300.0), 50.0)[2].reshape(-1, 2)
    with pytest.raises(ValueError, match=r"not seen by all 5 radars.*in_view=True"):
        azacc.sensitivities(west, region, altitude=FL300_KM)
    view = azacc.sensitivities(west, region, altitude=FL300_KM, in_view=True)
    assert np.isfinite(view.value) and view.label == "mean J_view"


def test_start_bucket():
    assert [start_bucket(n) for n in (1, 2, 3, 4, 5, 16, 17)] == [1, 2, 4, 4, 8, 16, 32]
    with pytest.raises(ValueError, match="≥ 1"):
        start_bucket(0)


def test_padded_starts_are_frozen_and_dropped():
    def fn(y, args):
        return jnp.sum((y - args) ** 2)

    three = multistart_minimise(fn, jnp.array([[1.0, 2.0], [3.0, -1.0], [0.0, 5.0]]), jnp.zeros(2))
    assert three.y.shape == (3, 2) and three.history.shape[1] == 3 and len(three.reasons) == 3
    np.testing.assert_allclose(three.y, 0.0, atol=1e-6)
    # Padded by hand to four with a junk start that must stay where it is: it is never stepped.
    padded = multistart_minimise(fn, jnp.array([[1.0, 2.0], [3.0, -1.0], [9.0, 9.0]]), jnp.zeros(2), count=2)
    assert padded.y.shape == (2, 2) and padded.history.shape[1] == 2
    np.testing.assert_allclose(padded.y, three.y[:2], rtol=0, atol=1e-12)


def test_history_starts_at_the_objective_of_the_starts():
    # The first row is f(y0), read from the solver's first step (which evaluates the start and
    # keeps it) rather than from a program of the objective alone; the first step leaves y0 as is.
    def fn(y, args):
        return jnp.sum((y - args) ** 2) + jnp.sum(y**4)

    y0 = jnp.array([[1.0, 2.0], [3.0, -1.0], [0.0, 5.0]])
    args = jnp.array([0.5, -0.5])
    out = multistart_minimise(fn, y0, args, max_steps=30)
    np.testing.assert_allclose(out.history[0], [fn(y, args) for y in y0], rtol=1e-14)
    assert out.history.shape == (31, 3) and np.all(np.isfinite(out.history))
    one = multistart_minimise(fn, y0, args, max_steps=1, segment=1)
    np.testing.assert_allclose(one.y, y0, rtol=0, atol=0)
    np.testing.assert_allclose(one.history, out.history[:2], rtol=1e-14)


class _Lowerings:
    """Counts lowerings to XLA (a new compilation each, persistent cache or not) by function."""

    def __init__(self):
        self.counts = collections.Counter()
        jax.monitoring.register_event_duration_secs_listener(self)

    def __call__(self, event, duration, **kwargs):
        if event == "/jax/core/compile/jaxpr_to_mlir_module_duration":
            self.counts[kwargs.get("fun_name")] += 1

    def since(self, before):
        return {k: v for k, v in (self.counts - before).items() if v}


@pytest.mark.slow
def test_a_campaign_on_a_coverage_network_compiles_each_program_once():
    # Both stages (smooth edges, then edges REFINE times sharper) run one compiled program of each
    # kind: the edge width is traced, not a constant of the program.
    west = azacc.scenarios.builtin("west_siberia")
    lowerings = _Lowerings()
    result = azacc.optimise_zones(
        west.scene, west.map["region"], 1, altitude=FL300_KM, starts=2, max_steps=10
    )
    assert len(result.history) > 11  # both stages ran (at most max_steps + 1 rows each)
    counts = lowerings.since(collections.Counter())
    names = {name.removeprefix("jit(").removesuffix(")"): n for name, n in counts.items()}
    heavy = {name: n for name, n in names.items() if name in ("_segment", "_init", "_exact", "_surrogates")}
    assert heavy == {"_segment": 1, "_init": 1, "_exact": 1, "_surrogates": 1}, counts


@pytest.mark.slow
def test_one_compilation_per_problem_shape():
    scene = azacc.scenarios.novosibirsk()
    box = (-100.0, 300.0, -100.0, 500.0)
    region = _lattice((50.0, 250.0, 100.0, 400.0), 50.0)[2].reshape(-1, 2)
    lowerings = _Lowerings()
    azacc.optimise_zone(scene, box, "A", starts=5, max_steps=10)  # compiles the J_k problem
    before = lowerings.counts.copy()
    azacc.optimise_zone(scene, box, "C", starts=7, max_steps=10)  # another radar, another count
    azacc.optimise_zone(scene, box, "B", starts=6, max_steps=10)
    assert lowerings.since(before) == {}
    azacc.optimise_sites(scene, "D", box, region, radar="A", starts=3, max_steps=10)
    before = lowerings.counts.copy()
    azacc.optimise_sites(scene, "D", box, region, radar="C", starts=4, max_steps=10)
    assert lowerings.since(before) == {}
    # A new problem shape (J rather than J_k) compiles once, then no more.
    azacc.optimise_zone(scene, box, starts=5, max_steps=10)
    before = lowerings.counts.copy()
    azacc.optimise_zone(scene, box, starts=8, max_steps=10)
    assert lowerings.since(before) == {}
