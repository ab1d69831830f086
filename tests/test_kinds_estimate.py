"""Registration from plots: simulation and estimation of every bias kind, the reported σ against
the Cramér–Rao bound computed independently, Monte Carlo calibration, and the identifiability
report in words."""

import math

import jax
import numpy as np
import pytest
import scipy.stats

import azacc

from .helpers import literal_crlb


@pytest.fixture(scope="module")
def scene():
    return azacc.scenarios.novosibirsk()


TRUE = {
    "azimuth": np.radians([0.1, -0.05, 0.08, 0.02]),
    "range": np.array([0.15, -0.1, 0.05, 0.2]),  # km
    "gain": np.array([2e-4, -1e-4, 1.5e-4, 0.0]),
    "time": np.array([0.5, -0.3, 0.0, 0.2]),  # s
}


def _tracks():
    """Twelve straight aircraft criss-crossing the radars at ranges from ~50 to ~450 km."""
    rng = np.random.default_rng(3)
    tracks = []
    for i in range(12):
        start = rng.uniform([-50.0, -50.0], [300.0, 450.0])
        heading = 2 * math.pi * i / 12
        tracks.append(
            azacc.Track.straight(start, 0.22 * np.array([math.sin(heading), math.cos(heading)]), 400.0)
        )
    return tracks


def _plots(scene, kinds, key, reference=False):
    values = {k: TRUE[k] for k in kinds}
    sensors = azacc.Scans.make(scene, scan_period=[5, 5, 10, 10], phase=[0, 1, 2, 3])
    return azacc.simulate(key, scene, _tracks(), values, sensors)


@pytest.mark.parametrize("kinds", [("azimuth", "range", "gain"), ("range", "azimuth"), ("azimuth",)])
@pytest.mark.slow
def test_estimates_every_kind_within_the_statistics_with_sigma_the_crlb(scene, kinds):
    plots, truth = _plots(scene, kinds, jax.random.key(11))
    est = azacc.estimate_biases(plots, scene, biases=kinds)
    assert est.converged and est.outliers.size <= 2 and est.kinds == kinds
    crlb = literal_crlb(scene, plots, truth, kinds, TRUE)
    # The bound at the estimate and at the truth differ by O(σ / range) relative: well under 1 %.
    np.testing.assert_allclose(est.std, np.sqrt(np.diag(crlb)), rtol=1e-2)
    true = np.concatenate([TRUE[k] for k in kinds])
    # A joint test of all qM errors: χ² with qM degrees of freedom, P(false failure) = 1e-4.
    err = est.biases - true
    chi2 = err @ np.linalg.solve(est.covariance, err)
    assert chi2 < scipy.stats.chi2.ppf(1 - 1e-4, err.size)
    for k in kinds:
        np.testing.assert_array_equal(est.value(k), est.biases[kinds.index(k) * 4 : (kinds.index(k) + 1) * 4])


@pytest.mark.slow
def test_monte_carlo_errors_follow_the_reported_covariance(scene):
    kinds = ("azimuth", "range", "gain")
    trials = 24
    total, dof = 0.0, 0
    for i in range(trials):
        plots, _ = _plots(scene, kinds, jax.random.key(100 + i))
        est = azacc.estimate_biases(plots, scene, biases=kinds)
        err = est.biases - np.concatenate([TRUE[k] for k in kinds])
        total += err @ np.linalg.solve(est.covariance, err)
        dof += err.size
    # Σ eᵀ P⁻¹ e over the trials is χ² with trials · qM degrees of freedom when P is the errors'
    # covariance: two-sided, P(false failure) = 2e-4.
    assert scipy.stats.chi2.ppf(1e-4, dof) < total < scipy.stats.chi2.ppf(1 - 1e-4, dof)


def test_simulated_kinds_move_the_plots_as_the_conventions_say(scene):
    track = azacc.Track.straight([150.0, 250.0], [0.2, 0.0], 100.0)
    quiet = scene.replace(sigma_range=np.full(4, 1e-9), sigma_azimuth=np.full(4, 1e-12))
    base, truth = azacc.simulate(jax.random.key(0), quiet, track, 0.0)
    pos = np.asarray(scene.positions)[base.radar]
    ground = np.hypot(*(truth.positions - pos).T)
    for kind, value in (("range", 0.1), ("gain", 1e-4), ("azimuth", 1e-3)):
        plots, _ = azacc.simulate(jax.random.key(0), quiet, track, {kind: value})
        if kind == "range":  # reports ranges too long by b
            np.testing.assert_allclose(plots.range - ground, 0.1, atol=1e-6)
        elif kind == "gain":  # reports (1 + g) r
            np.testing.assert_allclose(plots.range / ground, 1 + 1e-4, rtol=1e-8)
        else:  # azimuths too large (clockwise)
            da = np.remainder(plots.azimuth - base.azimuth + math.pi, 2 * math.pi) - math.pi
            np.testing.assert_allclose(da, 1e-3, atol=1e-9)
    late, truth_late = azacc.simulate(jax.random.key(0), quiet, track, {"time": 0.5})
    # Stamped 0.5 s late: the plot stamped t shows the aircraft where it was at t − 0.5 s.
    np.testing.assert_allclose(late.time - base.time, 0.5, atol=1e-9)
    np.testing.assert_allclose(truth_late.positions, track.position(late.time - 0.5), atol=1e-9)
    assert set(truth_late.kinds) == {"azimuth", "range", "gain", "time"}
    np.testing.assert_array_equal(truth_late.kinds["time"], 0.5)


def test_unidentifiable_sets_are_one_clear_error(scene):
    plots, _ = _plots(scene, ("azimuth", "time"), jax.random.key(2))
    with pytest.raises(ValueError, match=r"a common time offset.*add a reference sensor"):
        azacc.estimate_biases(plots, scene, biases=("azimuth", "time"))
    with pytest.raises(ValueError, match="unknown bias kind 'tilt'"):
        azacc.estimate_biases(plots, scene, biases=("azimuth", "tilt"))


@pytest.mark.parametrize(
    "zones, kinds, kw, phrases",
    [
        ([[100, 200]], "azimuth,range", {}, ["common translation (2 directions)"]),
        ([[100, 200]], "range,gain", {}, ["radars 'A', 'B', 'C', 'D': range offset and range gain"]),
        ([[100, 200]], "azimuth,time", {"velocity": [0.2, 0.0]}, ["a common time offset", "add a reference"]),
        ([[100, 200], [250, 400], [0, 450]], "azimuth,range,gain", {}, []),
        ([[100, 200]], "azimuth,range", {"reference": azacc.Reference(0.03, 60)}, []),
        ([[100, 200]], "azimuth,time", {"velocity": [0.2, 0.0], "reference": azacc.Reference(0.03, 60)}, []),
    ],
)
@pytest.mark.slow
def test_identifiability_names_each_degeneracy_and_its_cure(scene, zones, kinds, kw, phrases):
    report = azacc.identifiability(scene, zones, kinds, **kw)
    assert report.identifiable == (not phrases)
    text = str(report)
    for phrase in phrases:
        assert phrase in text
    cov = np.asarray(azacc.pooled_covariance(scene, zones, kinds, **kw))
    assert not np.isnan(cov).any()
    assert np.all(np.isinf(cov)) == (not report.identifiable)
    if report.identifiable:
        assert report.null_space.shape[1] == 0
    else:
        assert report.null_space.shape[1] >= 1 and report.smallest < 1e-9


@pytest.mark.slow
def test_a_radar_that_sees_no_zone_is_named(scene):
    blind = scene.replace(max_range=[1000.0, 1000.0, 1000.0, 20.0])
    report = azacc.identifiability(blind, [[100, 200], [250, 400]], "azimuth")
    assert not report.identifiable and "radar 'D': no bias can be told apart" in str(report)
    cov = np.asarray(azacc.pooled_covariance(blind, [[100, 200], [250, 400]]))
    assert np.isposinf(cov[3, 3]) and np.all(cov[3, :3] == 0) and np.all(np.isfinite(cov[:3, :3]))
