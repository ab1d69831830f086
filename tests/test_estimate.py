"""Estimators: the segment GLS against eq. (5), the track estimator's calibration and robustness,
and Monte Carlo validation of J."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats

import azacc
from azacc._estimation.segment import gls_segment, small_region

from .helpers import gls_matrices


@pytest.fixture(scope="module")
def scene():
    return azacc.scenarios.novosibirsk()


BIASES = np.radians([0.1, -0.05, 0.08, 0.02])


@pytest.mark.slow
def test_segment_gls_recovers_y_exactly_from_noise_free_eq_4(scene):
    times = np.concatenate([np.arange(12.0) * 5, np.arange(6.0) * 10 + 1])
    radar = np.concatenate([np.zeros(6, int), np.ones(6, int), np.full(3, 2), np.full(3, 3)])
    tau = times - times.mean()
    centre = np.array([150.0, 250.0])
    y = np.concatenate([[150.0, 250.0, 0.2, 0.1], BIASES])
    cs, _ = gls_matrices(scene, centre, tau, radar)
    marks = np.einsum("nai,i->na", cs, y)
    y_hat, cov = gls_segment(
        scene, jnp.asarray(marks), jnp.asarray(tau), jnp.asarray(radar), jnp.asarray(centre)
    )
    np.testing.assert_allclose(y_hat, y, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(
        cov[4:, 4:], azacc.bias_covariance_schedule(scene, centre, times, radar), rtol=1e-10
    )


@pytest.mark.slow
def test_segment_estimate_on_simulated_plots(scene):
    track = azacc.Track.straight([140.0, 245.0], [0.2, 0.1], 60.0)
    plots, _ = azacc.simulate(
        jax.random.key(1), scene, track, BIASES, azacc.Sensors.make(scene, scan_period=[5, 5, 10, 10])
    )
    est = azacc.estimate_segment(plots, scene)
    cov = np.asarray(azacc.bias_covariance_schedule(scene, est.centre, plots.time, plots.radar))
    np.testing.assert_allclose(est.covariance, cov, rtol=1e-10)
    assert est.small_region and est.epsilon < 0.05 and est.delta < 0.05
    assert np.all(np.abs(est.biases - BIASES) < 4.5 * est.std)
    far = azacc.estimate_segment(plots, scene, epsilon_max=est.epsilon / 2)
    assert not far.small_region
    with pytest.raises(ValueError, match="cannot determine 4 track parameters"):
        azacc.estimate_segment(plots.select(np.arange(len(plots)) < 5), scene)
    with pytest.raises(ValueError, match="radar 'C' has no plots in this segment"):
        azacc.estimate_segment(plots.select(plots.radar != 2), scene)


def test_small_region_measures():
    scene = azacc.Scene([[0.0, 0.0], [0.0, 100.0]], [0.1, 0.1], [1e-3, 1e-3], [1, 1])
    eps, delta = small_region(scene, np.array([[100.0, 0.0], [110.0, 0.0]]), np.array([105.0, 0.0]))
    # Radar 1 at (0, 0): ranges 100 and 110 against 105. Radar 2 at (0, 100): directions change.
    r2 = np.hypot(105, 100)
    assert eps == pytest.approx(
        max(5 / 105, abs(np.hypot(110, 100) - r2) / r2, abs(np.hypot(100, 100) - r2) / r2)
    )
    e0 = np.array([105.0, -100.0]) / r2
    expected_delta = max(
        np.linalg.norm(np.array([110.0, -100.0]) / np.hypot(110, 100) - e0),
        np.linalg.norm(np.array([100.0, -100.0]) / np.hypot(100, 100) - e0),
    )
    assert delta == pytest.approx(expected_delta)


def _traffic(scene, key, outliers=0.0, p_detect=1.0):
    tracks = [
        azacc.Track.straight([50.0, 100.0], [0.2, 0.15], 600.0),
        azacc.Track.from_legs([200.0, 300.0], [[-0.2, 0.0], [0.0, -0.2]], [300.0, 300.0]),
        azacc.Track.straight([-50.0, 400.0], [0.25, -0.05], 600.0),
    ]
    sensors = azacc.Sensors.make(scene, scan_period=[5, 5, 10, 10], phase=[0, 1, 2, 3], p_detect=p_detect)
    return azacc.simulate(key, scene, tracks, BIASES, sensors, outlier_probability=outliers)


@pytest.mark.slow
def test_track_estimator_is_calibrated(scene):
    """z = (Δ̂ − Δ) / σ̂ over 30 simulations × 4 radars: Σ z² is χ²(120) if the covariance is right."""
    z = []
    for seed in range(30):
        plots, _ = _traffic(scene, jax.random.key(100 + seed))
        est = azacc.estimate_biases(plots, scene, leg_duration=300.0)
        assert est.converged and est.outliers.size <= 2
        z.append((est.biases - BIASES) / est.std)
    z = np.concatenate(z)
    lo, hi = scipy.stats.chi2.ppf([1e-4, 1 - 1e-4], z.size)
    assert lo < np.sum(z**2) < hi
    assert abs(z.mean()) < 4 / math.sqrt(z.size)  # unbiased


@pytest.mark.slow
def test_track_estimator_rejects_gross_outliers(scene):
    plots, truth = _traffic(scene, jax.random.key(7), outliers=0.02, p_detect=0.9)
    est = azacc.estimate_biases(plots, scene, leg_duration=300.0)
    assert truth.outlier.sum() >= 5
    flagged = np.zeros(len(plots), bool)
    flagged[est.outliers] = True
    assert np.all(flagged[truth.outlier])  # every gross error found
    # False alarms: good plots beyond the gate, Binomial(N, 1e-4); allow its 1 - 1e-4 quantile.
    assert np.sum(flagged & ~truth.outlier) <= scipy.stats.binom.ppf(1 - 1e-4, len(plots), 1e-4)
    assert np.all(np.abs(est.biases - BIASES) < 4.5 * est.std)
    # Residuals of the plots kept are standard normal: n·RMS² is χ², with at most all the fitted
    # parameters' degrees of freedom taken from one radar's residuals (a conservative lower bound).
    n_params = 4 * (est.plot_leg.max() + 1) + 4
    for k in range(4):
        n = np.sum((plots.radar == k) & ~flagged)
        lo = np.sqrt(scipy.stats.chi2.ppf(1e-5, n - n_params) / n)
        hi = np.sqrt(scipy.stats.chi2.ppf(1 - 1e-5, n) / n)
        assert lo < est.rms_range[k] < hi and lo < est.rms_azimuth[k] < hi
    assert abs(est.chi2 / est.dof - 1) < 4.5 * math.sqrt(2 / est.dof)


def test_legs_with_too_few_plots_are_merged(scene):
    from azacc._estimation.estimate import legs_of

    # Aircraft 0: pieces of 6, 1 and 1 plots; aircraft 1: pieces of 2 then 6 (a small first piece).
    time = np.array([0, 1, 2, 3, 4, 5, 10.5, 20.5, 0, 1, 10, 11, 12, 13, 14, 15.0])
    aircraft = np.repeat([0, 1], 8)
    plots = azacc.Plots(time, np.zeros(16, int), np.ones(16), np.zeros(16), aircraft, ("A",), ("1", "2"))
    leg = legs_of(plots, 10.0)
    assert np.all(np.bincount(leg) >= 4)
    np.testing.assert_array_equal(leg, [0] * 8 + [1] * 8)
    with pytest.raises(ValueError, match="aircraft '1' has 3 plots"):
        legs_of(plots.select(np.arange(16) < 3), None)


@pytest.mark.slow
def test_unidentifiable_biases_are_an_error(scene):
    # Each radar sees only its own aircraft: every bias is just a rotation of that radar's track.
    tracks = [azacc.Track.straight([50.0 + 40 * k, 100.0], [0.2, 0.1], 300.0) for k in range(4)]
    plots, _ = azacc.simulate(jax.random.key(0), scene, tracks, BIASES)
    own = plots.select(plots.radar == plots.aircraft)
    with pytest.raises(
        ValueError, match="radars 'A', 'B', 'C', 'D': no bias can be told apart from the tracks"
    ):
        azacc.estimate_biases(own, scene)
    # A radar without plots is reported, not fatal (tests/test_real_traffic.py).
    assert azacc.estimate_biases(plots.select(plots.radar < 3), scene).unestimated == {"D": "no plots"}


def test_gating_out_of_rounds_reports_the_fitted_set(scene):
    plots, truth = _traffic(scene, jax.random.key(7), outliers=0.02)
    est = azacc.estimate_biases(plots, scene, leg_duration=300.0, max_rounds=1)
    # One round: the plots reported rejected are those left out of the one fit — by the robust
    # start alone (the gate's verdict is never applied without a refit); all of them gross.
    assert est.rounds == 1 and 0 < est.outliers.size <= truth.outlier.sum()
    assert np.all(truth.outlier[est.outliers])
    used = len(plots) - est.outliers.size
    assert est.dof == 2 * used - 4 * (est.plot_leg.max() + 1) - 4


def test_track_estimator_input_errors(scene):
    plots, _ = _traffic(scene, jax.random.key(8))
    other = scene.replace(names=["P", "Q", "R", "S"])
    with pytest.raises(ValueError, match="the plots name radars"):
        azacc.estimate_biases(plots, other)
    with pytest.raises(ValueError, match="gate_probability"):
        azacc.estimate_biases(plots, scene, gate_probability=0.0)


@pytest.mark.parametrize("estimator", ["segment", "track"])
@pytest.mark.slow
def test_monte_carlo_rmse_reaches_J_where_the_region_is_small(scene, estimator):
    sensors = azacc.Sensors.make(scene, scan_period=[5, 5, 10, 10], phase=[0, 1, 2, 3])
    v = azacc.validate(
        scene, [[150.0, 250.0]], key=jax.random.key(0), trials=4000, estimator=estimator, sensors=sensors
    )
    assert v.small_region[0]
    # ratio_se is derived from Var|e|² = 2 tr P² (Gaussian errors): 4.5 standard errors.
    assert abs(v.ratio[0] - 1) < 4.5 * v.ratio_se[0]
    assert v.ratio_se[0] < 0.01  # and the test can see a 5 % departure
    assert v.failed[0] == 0


@pytest.mark.slow
def test_monte_carlo_shows_the_departure_near_a_radar(scene):
    sensors = azacc.Sensors.make(scene, scan_period=[5, 5, 10, 10], phase=[0, 1, 2, 3])
    v = azacc.validate(scene, [[220.0, 40.0]], key=jax.random.key(0), trials=2000, sensors=sensors)
    assert not v.small_region[0] and v.delta[0] > 0.5
    assert v.ratio[0] - 1 > 6 * v.ratio_se[0]  # the frozen-geometry estimator misses J near C
    with pytest.raises(ValueError, match="estimator must be"):
        azacc.validate(scene, [[0.0, 0.0]], key=jax.random.key(0), estimator="kalman")
