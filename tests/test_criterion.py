"""The criterion family: `Criterion.evaluate` against each criterion written literally, the smooth
worst case's bounds, and J, J_k and the studies on every schedule against eq. (5) written in the
test (`helpers.eq5_bias_covariance`)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import azacc
from azacc._engine.criterion import DEFAULT_P, Criterion, power_mean

from .helpers import eq5_bias_covariance, random_scene, scan_instants_at


def _variances(rng, shape=(7, 5)):
    """Per-radar variances with some radars out of view (+inf), one point seen by none."""
    v = rng.uniform(0.5, 2.0, shape)
    v[rng.uniform(size=shape) < 0.3] = np.inf
    v[0] = np.inf
    return v


def test_each_criterion_equals_its_literal_formula(rng):
    v = _variances(rng)
    w = rng.uniform(0.2, 1.0, v.shape)
    finite = np.isfinite(v)
    literal = {
        "J": np.sqrt(np.where(finite.all(-1), np.where(finite, v, 0).sum(-1), np.inf)),
        "J_view": np.sqrt(
            np.where(finite.any(-1), np.where(finite, w * np.where(finite, v, 0), 0).sum(-1), np.inf)
        ),
        "J_k": np.sqrt(v[:, 3]),
        "worst": np.sqrt(v.max(-1)),
    }
    for of, expected in literal.items():
        crit = Criterion(of, radar="B" if of == "J_k" else None)
        got = np.asarray(crit.evaluate(jnp.asarray(v), jnp.asarray(w), radar=3 if of == "J_k" else None))
        np.testing.assert_allclose(got, expected, rtol=1e-15, err_msg=of)


def test_J_k_takes_a_traced_radar_index(rng):
    v = jnp.asarray(rng.uniform(0.5, 2.0, (4, 6)))
    crit = Criterion("J_k", radar="any")
    f = jax.jit(lambda k: crit.evaluate(v, radar=k))
    for k in range(6):
        np.testing.assert_allclose(f(k), np.sqrt(v[:, k]), rtol=1e-15)
    with pytest.raises(ValueError, match="radar_index"):
        crit.evaluate(v)
    with pytest.raises(ValueError, match="out of range for 6 radars"):
        crit.evaluate(v, radar=7)
    with pytest.raises(ValueError, match="takes no radar index"):
        Criterion("J").evaluate(v, radar=1)
    np.testing.assert_allclose(Criterion("J_k", radar=2).evaluate(v), np.sqrt(v[:, 2]), rtol=1e-15)


def test_the_smooth_worst_case_lies_within_its_bound_and_keeps_finite_gradients(rng):
    sigmas = rng.uniform(0.1, 1.0, (50, 8))
    worst = sigmas.max(-1)
    smooth = np.asarray(Criterion("worst").evaluate(jnp.asarray(sigmas**2), smooth=True))
    # (Σ w̃ s^p)^(1/p) with uniform w̃ = 1/8 lies in [(1/8)^(1/p) max, max].
    assert np.all(smooth <= worst * (1 + 1e-12)) and np.all(smooth >= worst * (1 / 8) ** (1 / DEFAULT_P))
    values = jnp.asarray([1.0, 2.0, np.inf])
    assert float(power_mean(values)) == np.inf
    grad = jax.grad(lambda x: power_mean(x.at[2].set(np.inf)))(jnp.asarray([1.0, 2.0, 3.0]))
    assert np.all(np.isfinite(np.asarray(grad)))


def test_the_generic_path_agrees_with_J_and_J_k(rng):
    """`criterion_at` through the variances equals J's fused closed form, and the worst radar's
    is the largest J_k, for the closed form and the Woodbury solve."""
    from azacc._engine.criteria import criterion_at

    scene = random_scene(rng, 4)
    points = rng.uniform(-200, 200, (9, 2))
    for registration in (azacc.Registration(), azacc.Registration(("azimuth", "range", "gain"))):
        jk = np.asarray(azacc.J_k(scene, points, registration=registration))
        worst = criterion_at(scene, points, Criterion("worst"), registration, azacc.Coverage())
        np.testing.assert_allclose(worst, jk.max(-1), rtol=1e-13)
        one = criterion_at(scene, points, Criterion("J_k", radar=2), registration, azacc.Coverage(), radar=2)
        np.testing.assert_allclose(one, jk[:, 2], rtol=1e-13)
        np.testing.assert_allclose(
            azacc.J(scene, points, registration=registration), np.sqrt((jk**2).sum(-1)), rtol=1e-12
        )


def _scene():
    return azacc.Scene(
        [[0, 0], [100, 0], [50, 80], [-30, 60]],
        sigma_range=[0.05, 0.07, 0.04, 0.06],
        sigma_azimuth=np.radians([0.05, 0.08, 0.06, 0.04]),
        n=[20, 20, 20, 20],
    )


def test_J_and_J_k_on_explicit_instants_equal_eq5():
    scene = _scene()
    point = np.array([40.0, 30.0])
    times = np.linspace(0, 60, 40)
    radar = np.arange(40) % 4
    p = eq5_bias_covariance(scene, point, times, radar)
    schedule = azacc.Instants(times, radar)
    np.testing.assert_allclose(azacc.J(scene, point, schedule=schedule), np.sqrt(np.trace(p)), rtol=1e-10)
    np.testing.assert_allclose(azacc.J_k(scene, point, schedule=schedule), np.sqrt(np.diag(p)), rtol=1e-10)


def test_J_on_scans_equals_eq5_at_the_scans_instants():
    scene = _scene()
    points = np.array([[40.0, 30.0], [60.0, 20.0]])
    period, window, phase = np.array([4.0, 5.0, 6.0, 4.5]), 60.0, np.array([0.0, 1.0, 2.0, 0.5])
    schedule = azacc.Scans(period, window=window, phase=phase)
    j = np.asarray(azacc.J(scene, points, schedule=schedule))
    for point, value in zip(points, j):
        times, radar = scan_instants_at(scene, point, period, window, phase)
        np.testing.assert_allclose(
            value, np.sqrt(np.trace(eq5_bias_covariance(scene, point, times, radar))), rtol=1e-8
        )


# One kind in the fast tier (the maps' scans share the path: test_grid); the others in the slow.
@pytest.mark.parametrize(
    "kinds",
    [
        ("gain",),
        pytest.param(("range",), marks=pytest.mark.slow),
        pytest.param(("range", "gain"), marks=pytest.mark.slow),
    ],
)
def test_J_of_other_kinds_on_real_schedules_equals_the_bias_covariance(kinds):
    scene = _scene()
    points = np.array([[40.0, 30.0], [60.0, 20.0]])
    registration = azacc.Registration(kinds)
    for schedule, at in (
        (azacc.Scans(4.0, window=60.0), points),
        (azacc.Instants(np.linspace(0, 60, 40), np.arange(40) % 4), points[0]),
    ):
        p = np.asarray(azacc.bias_covariance(scene, at, schedule=schedule, registration=registration))
        d = np.diagonal(p, axis1=-2, axis2=-1)
        for q, kind in enumerate(kinds):
            block = d[..., 4 * q : 4 * q + 4]
            np.testing.assert_allclose(
                azacc.J(scene, at, schedule=schedule, registration=registration, kind=kind),
                np.sqrt(block.sum(-1)),
                rtol=1e-12,
            )
            np.testing.assert_allclose(
                azacc.J_k(scene, at, schedule=schedule, registration=registration, kind=kind),
                np.sqrt(block),
                rtol=1e-12,
            )


def test_studies_on_scans_equal_finite_differences_and_their_points():
    scene = _scene()
    region = np.array([[40.0, 30.0], [60.0, 20.0], [30.0, 50.0]])
    schedule = azacc.Scans(4.0, window=60.0)

    def objective(s):
        return float(np.mean(azacc.J(s, region, schedule=schedule)))

    assert float(azacc.region_objective(scene, region, schedule=schedule)) == pytest.approx(
        objective(scene), rel=1e-13
    )
    gradient = np.asarray(azacc.sensitivities(scene, region, schedule=schedule).gradient.positions)
    h, fd = 1e-4, np.zeros((4, 2))
    for k in range(4):
        for d in range(2):
            step = np.zeros((4, 2))
            step[k, d] = h
            pos = np.asarray(scene.positions)
            fd[k, d] = (
                objective(scene.replace(positions=pos + step))
                - objective(scene.replace(positions=pos - step))
            ) / (2 * h)
    np.testing.assert_allclose(gradient, fd, rtol=1e-5, atol=1e-7 * np.abs(fd).max())
    table = azacc.sensitivities(scene, region, schedule=schedule).table()
    assert "n does not enter" in table and "doubling n" not in table
    with pytest.raises(ValueError, match="n does not enter a real schedule"):
        azacc.sweep(scene, region, "n", 0, [10.0, 20.0], schedule=schedule)
    values = [0.03, 0.1]
    swept = azacc.sweep(scene, region, "sigma_range", 0, values, schedule=schedule).objective
    for value, got in zip(values, swept):
        sigma = np.asarray(scene.sigma_range).copy()
        sigma[0] = value
        assert got == pytest.approx(objective(scene.replace(sigma_range=sigma)), rel=1e-12)


def test_real_schedules_refuse_what_they_cannot_answer():
    scene = _scene().replace(max_range=np.full(4, 300.0))
    points = np.array([[40.0, 30.0]])
    for with_ranges in (scene, _scene()):  # the same refusal with or without range limits
        with pytest.raises(ValueError, match="sharp coverage"):
            azacc.J(with_ranges, points, schedule=azacc.Scans(4.0, window=60.0), transition=2.0)
    with pytest.raises(ValueError, match="takes no coverage"):
        azacc.J_k(scene, points[0], schedule=azacc.Instants([0.0, 1.0], [0, 1]), altitude=9.0)
    with pytest.raises(ValueError, match="reference sensor"):
        azacc.region_objective(
            scene,
            points,
            schedule=azacc.Scans(4.0, window=60.0),
            registration=azacc.Registration(reference=azacc.Reference(0.05, 100)),
        )
    with pytest.raises(ValueError, match="scan_period"):
        azacc.sweep(scene, points, "n", 0, [10.0], schedule=azacc.Scans([4.0, 4.0], window=60.0))


def test_a_design_question_takes_a_traced_radar_index(rng):
    """The optimisers trace the J_k radar's index (one program for every radar): the criterion
    built under the trace must not become a static argument."""
    from azacc._design.objectives import criterion_values

    scene = random_scene(rng, 4)
    points = rng.uniform(-200, 200, (5, 2))
    f = jax.jit(lambda k: criterion_values(scene, points, k, azacc.Coverage()))
    jk = np.asarray(azacc.J_k(scene, points))
    for k in range(4):
        np.testing.assert_allclose(f(k), jk[:, k], rtol=1e-13)
