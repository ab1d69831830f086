"""P_λλ against independent references: eq. (5) term by term, and Monte Carlo of eq. (4)."""

import numpy as np
import pytest
import scipy.stats

import azacc

from .helpers import balanced_schedule, eq5_bias_covariance, gls_matrices, random_points, random_scene


def _rel(a, b):
    return np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(np.asarray(b))


@pytest.mark.parametrize("m", [2, 3, 4, 5, 8, 12])
@pytest.mark.slow
def test_closed_form_equals_eq5_on_balanced_schedules(rng, m):
    scene = random_scene(rng, m)
    times, radar = balanced_schedule(rng, scene.n)
    points = random_points(rng, scene, 6)
    closed = np.asarray(azacc.bias_covariance(scene, points))
    for point, cov in zip(points, closed):
        assert _rel(cov, eq5_bias_covariance(scene, point, times, radar)) < 1e-9
    general = np.asarray(azacc.bias_covariance_schedule(scene, points, times, radar))
    assert max(_rel(g, c) for g, c in zip(general, closed)) < 1e-9


@pytest.mark.parametrize("m", [2, 3, 6])
@pytest.mark.slow
def test_schedule_path_equals_eq5_on_unbalanced_schedules(rng, m):
    scene = random_scene(rng, m)
    # Random instants: each radar's mean instant differs, (7) does not hold.
    counts = rng.integers(5, 40, m)
    times = np.concatenate([np.sort(rng.uniform(0, 300, c)) + 40 * k for k, c in enumerate(counts)])
    radar = np.repeat(np.arange(m), counts)
    points = random_points(rng, scene, 5)
    general = np.asarray(azacc.bias_covariance_schedule(scene, points, times, radar))
    floor = np.diag(np.asarray(azacc.background_k(scene.replace(n=counts))) ** 2)
    for point, cov in zip(points, general):
        reference = eq5_bias_covariance(scene, point, times, radar)
        assert _rel(cov, reference) < 1e-9
        # P_λλ - diag(σ_A²/n) = (F_λλ - F_λθ F_θθ⁻¹ F_θλ)⁻¹ - F_λλ⁻¹ is positive semi-definite.
        excess = np.linalg.eigvalsh(cov - floor)
        assert excess.min() > -1e-12 * np.abs(excess).max()


def test_unbalanced_schedule_costs_accuracy(rng):
    # The same counts, but radar 0 measures early and radar 1 late: the velocity is no longer
    # decoupled, and the biases are estimated less well than the balanced closed form says.
    scene = azacc.Scene(
        [[0.0, 0.0], [200.0, 0.0], [60.0, 180.0]], [0.05] * 3, np.radians([0.1] * 3), [20, 20, 20]
    )
    point = np.array([80.0, 60.0])
    times = np.concatenate([np.arange(20.0) * 5, 100 + np.arange(20.0) * 5, 50 + np.arange(20.0) * 5])
    radar = np.repeat(np.arange(3), 20)
    unbalanced = np.asarray(azacc.bias_covariance_schedule(scene, point, times, radar))
    balanced = np.asarray(azacc.bias_covariance(scene, point))
    assert np.all(np.diag(unbalanced) > np.diag(balanced) * (1 + 1e-6))
    assert _rel(unbalanced, eq5_bias_covariance(scene, point, times, radar)) < 1e-9


def test_monte_carlo_gls_reaches_the_covariance():
    """Simulate eq. (4), estimate by GLS, compare the sample covariance of λ̂ with P_λλ.

    With u = L⁻¹(λ̂ − λ), P_λλ = L Lᵀ and S = Σ u uᵀ / R over R trials (known mean), the
    likelihood-ratio statistic R (tr S − ln det S − M) is χ² with M(M+1)/2 degrees of freedom
    when P_λλ is right. We reject at p = 1e-3; the same statistic against P_λλ scaled by 1.05
    must be rejected, so the test has the power to see a 5 % error.
    """
    rng = np.random.default_rng(7)
    scene = azacc.Scene(
        [[0.0, 0.0], [150.0, 20.0], [40.0, 200.0]],
        [0.045, 0.12, 0.07],
        np.radians([0.05, 0.15, 0.08]),
        [24, 30, 18],
    )
    point = np.array([90.0, 110.0])
    times, radar = balanced_schedule(rng, scene.n)
    cs, ws = gls_matrices(scene, point, times, radar)
    info = np.einsum("nai,nab,nbj->ij", cs, ws, cs)
    m, trials = scene.num_radars, 20000
    y_true = np.concatenate([[90.0, 110.0, 0.2, -0.1], np.radians([0.1, -0.05, 0.2])])
    # D_k w_i with w_i ~ N(0, I): draw from N(0, (D Dᵀ)) = N(0, W⁻¹)
    chol = np.linalg.cholesky(np.linalg.inv(ws))  # (N, 2, 2)
    noise = np.einsum("nab,rnb->rna", chol, rng.standard_normal((trials, len(times), 2)))
    z = np.einsum("nai,i->na", cs, y_true)[None] + noise
    y_hat = np.linalg.solve(info, np.einsum("nai,nab,rnb->ir", cs, ws, z)).T
    err = y_hat[:, 4:] - y_true[4:]

    def lrt(cov):
        u = np.linalg.solve(np.linalg.cholesky(cov), err.T).T
        s = u.T @ u / trials
        return trials * (np.trace(s) - np.linalg.slogdet(s)[1] - m), trials * np.sum(u.mean(0) ** 2)

    p = np.asarray(azacc.bias_covariance(scene, point))
    dof = m * (m + 1) // 2
    stat, mean_stat = lrt(p)
    assert stat < scipy.stats.chi2.ppf(1 - 1e-3, dof)
    assert mean_stat < scipy.stats.chi2.ppf(1 - 1e-3, m)  # unbiased
    assert lrt(1.05 * p)[0] > scipy.stats.chi2.ppf(1 - 1e-3, dof)


def test_background_floor_and_trace(rng):
    scene = random_scene(rng, 5)
    points = random_points(rng, scene, 20)
    cov = np.asarray(azacc.bias_covariance(scene, points))
    floor = np.asarray(scene.sigma_azimuth) ** 2 / np.asarray(scene.n)
    excess = np.linalg.eigvalsh(cov - np.diag(floor))
    assert np.all(excess > -1e-12 * np.abs(excess).max(axis=-1, keepdims=True))
    j = np.asarray(azacc.J(scene, points))
    jk = np.asarray(azacc.J_k(scene, points))
    np.testing.assert_allclose(j**2, np.trace(cov, axis1=-2, axis2=-1), rtol=1e-12)
    np.testing.assert_allclose(jk**2, np.diagonal(cov, axis1=-2, axis2=-1), rtol=1e-12)
    assert np.all(j >= float(azacc.background(scene)))
    np.testing.assert_allclose(float(azacc.background(scene)), np.sqrt(floor.sum()), rtol=1e-15)


def test_scaling_laws(rng):
    # Eq. (8): the floor scales with σ_A², the geometric term with σ_r² (K ∝ 1/σ_r²), and
    # everything with 1/n. These hold exactly, whatever the geometry.
    scene = random_scene(rng, 4)
    points = random_points(rng, scene, 10)
    cov = np.asarray(azacc.bias_covariance(scene, points))
    floor = np.diag(np.asarray(scene.sigma_azimuth) ** 2 / np.asarray(scene.n))
    geometric = cov - floor
    wider_range = np.asarray(azacc.bias_covariance(scene.replace(sigma_range=3 * scene.sigma_range), points))
    np.testing.assert_allclose(wider_range, floor + 9 * geometric, rtol=1e-12, atol=1e-24)
    more = np.asarray(azacc.bias_covariance(scene.replace(n=4 * scene.n), points))
    np.testing.assert_allclose(more, cov / 4, rtol=1e-12, atol=1e-24)


def test_far_field_limit_lies_above_the_floor():
    # Far away the radars' directions close up (det K ~ 1/r²) while b_k ~ 1/r: the geometric term
    # tends to a constant set by the baseline, (σ_r / baseline)² / n in order of magnitude, and J
    # does not fall to the floor.
    scene = azacc.Scene([[0.0, 0.0], [100.0, 0.0], [0.0, 100.0]], [0.1] * 3, [1e-3] * 3, [10.0] * 3)
    direction = np.array([0.6, 0.8])
    j = np.asarray(azacc.J(scene, np.array([1e4, 1e5, 1e6])[:, None] * direction))
    floor = float(azacc.background(scene))
    assert np.all(j > 1.2 * floor)
    assert abs(j[2] / j[1] - 1) < abs(j[1] / j[0] - 1) < 1e-2


def test_the_singularity_threshold_is_16_eps():
    """K counts as singular when det K ≤ 16 ε (tr K)² (docs/model.md): a point almost on the line
    of two radars, at det K / (tr K)² = 50 ε, is finite and equals eq. (8) written here; at 5 ε it
    is +inf. (A threshold 10 × off moves the first point to +inf.)"""
    eps = np.finfo(np.float64).eps
    scene = azacc.Scene(
        positions=np.array([[0.0, 0.0], [100.0, 0.0]]),
        sigma_range=np.full(2, 0.05),
        sigma_azimuth=np.radians(np.full(2, 0.05)),
        n=np.full(2, 40.0),
    )

    def offset_for(ratio):  # K is diagonal there: det / tr² = k_yy k_xx / (k_xx + k_yy)²
        return 50.0 * np.sqrt(ratio * eps)  # k_yy / k_xx = (d / 50)² to first order

    for ratio, finite in ((50.0, True), (5.0, False)):
        point = np.array([50.0, offset_for(ratio)])
        j = float(azacc.J(scene, point))
        assert np.isfinite(j) == finite
        if finite:
            k = np.zeros((2, 2))
            rows = []
            for p in np.asarray(scene.positions):
                d = point - p
                r = np.hypot(*d)
                e1 = d / r
                k += 40.0 / 0.05**2 * np.outer(e1, e1)
                rows.append(np.array([e1[1], -e1[0]]) / r)
            b = np.array(rows)
            literal = np.diag(np.radians(0.05) ** 2 / np.full(2, 40.0)) + b @ np.linalg.inv(k) @ b.T
            np.testing.assert_allclose(j, np.sqrt(np.trace(literal)), rtol=1e-6)
