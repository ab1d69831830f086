"""The simulator: scan timing, measurement statistics and conventions, detection, outliers, tracks."""

import math

import jax
import numpy as np
import pytest
import scipy.stats

import azacc
from azacc._estimation.simulate import azimuth_of, detection_times

KEY = jax.random.key(3)


@pytest.fixture(scope="module")
def scene():
    return azacc.Scene(
        [[0.0, 0.0], [120.0, 10.0], [40.0, 150.0]],
        [0.05, 0.1, 0.07],
        np.radians([0.05, 0.12, 0.08]),
        [1, 1, 1],
        names=["A", "B", "C"],
    )


def test_azimuth_is_clockwise_from_north():
    d = np.array([[0, 1], [1, 0], [0, -1], [-1, 0], [1, 1]], float)
    np.testing.assert_allclose(np.degrees(azimuth_of(d)), [0, 90, 180, 270, 45], atol=1e-12)


def test_the_beam_sees_the_target_when_it_points_at_it():
    track = azacc.Track.straight([50.0, 80.0], [0.25, -0.1], 600.0)
    site, period, phase = np.array([10.0, -5.0]), 6.0, 1.3
    t = detection_times(track, site, period, phase, -np.inf, np.inf)
    assert t.size == pytest.approx(600 / period, abs=1)
    beam = ((t - phase) / period) % 1 * 2 * math.pi
    np.testing.assert_allclose(beam, azimuth_of(track.position(t) - site), atol=1e-9)
    assert np.all(np.diff(t) > 0) and t.min() >= 0 and t.max() <= 600


def test_measurements_follow_eq_1_with_positive_bias_clockwise(scene):
    biases = np.radians([0.1, -0.2, 0.05])
    tracks = [azacc.Track.straight([30.0 + 10 * i, 40.0], [0.1, 0.2], 3000.0) for i in range(4)]
    plots, truth = azacc.simulate(KEY, scene, tracks, biases, azacc.Sensors.make(scene, scan_period=4.0))
    d = truth.positions - np.asarray(scene.positions)[plots.radar]
    wr = (plots.range - np.hypot(d[:, 0], d[:, 1])) / np.asarray(scene.sigma_range)[plots.radar]
    da = (plots.azimuth - azimuth_of(d) + math.pi) % (2 * math.pi) - math.pi
    for k in range(3):
        rows = plots.radar == k
        n = rows.sum()
        wa = (da[rows] - biases[k]) / float(scene.sigma_azimuth[k])
        for w in (wr[rows], wa):
            # Sample mean ~ N(0, 1/n), sample variance ~ χ²(n)/n: 4.5σ bounds.
            assert abs(w.mean()) < 4.5 / math.sqrt(n)
            lo, hi = scipy.stats.chi2.ppf([1e-5, 1 - 1e-5], n) / n
            assert lo < np.mean(w**2) < hi
        # The bias shifts the mean azimuth by +Δ_k: radar reports larger (clockwise) azimuths.
        assert abs(da[rows].mean() - biases[k]) < 4.5 * float(scene.sigma_azimuth[k]) / math.sqrt(n)
    assert np.all((plots.azimuth >= 0) & (plots.azimuth < 2 * math.pi))
    assert np.all(np.diff(plots.time) >= 0)


def test_same_key_same_plots_other_key_other_plots(scene):
    track = azacc.Track.straight([30.0, 40.0], [0.1, 0.2], 300.0)
    a, _ = azacc.simulate(KEY, scene, track, 0.0)
    b, _ = azacc.simulate(KEY, scene, track, 0.0)
    c, _ = azacc.simulate(jax.random.key(4), scene, track, 0.0)
    np.testing.assert_array_equal(a.range, b.range)
    assert not np.array_equal(a.range, c.range)


def test_detection_probability_range_limit_and_outliers(scene):
    tracks = [azacc.Track.straight([-200.0, 300.0], [0.25, -0.25], 2400.0)]
    sensors = azacc.Sensors.make(scene, scan_period=2.0, p_detect=[0.7, 1.0, 1.0])
    limited = scene.replace(max_range=[np.inf, 150.0, np.inf])  # coverage is the scene's
    plots, truth = azacc.simulate(KEY, limited, tracks, 0.0, sensors, outlier_probability=0.05)
    full, _ = azacc.simulate(KEY, scene, tracks, 0.0, azacc.Sensors.make(scene, scan_period=2.0))
    n_a, seen_a = np.sum(full.radar == 0), np.sum(plots.radar == 0)
    assert abs(seen_a - 0.7 * n_a) < 4.5 * math.sqrt(n_a * 0.7 * 0.3)  # binomial
    d = truth.positions[plots.radar == 1] - np.asarray(scene.positions)[1]
    assert np.hypot(*d.T).max() <= 150.0 and (plots.radar == 1).sum() < (full.radar == 1).sum()
    n = len(plots)
    assert abs(truth.outlier.sum() - 0.05 * n) < 4.5 * math.sqrt(n * 0.05 * 0.95)
    d = truth.positions - np.asarray(scene.positions)[plots.radar]
    err = np.abs(plots.range - np.hypot(*d.T))
    # Gross errors are 1-2 × 2 km on top of the random error (σ_r ≤ 0.1 km: 6σ ≤ 0.6 km).
    assert err[truth.outlier].min() > 2.0 - 0.6 and np.median(err[~truth.outlier]) < 0.1


def test_tracks():
    legs = azacc.Track.from_legs([0.0, 0.0], [[0.2, 0.0], [0.0, 0.1]], [100.0, 50.0], t0=10.0)
    np.testing.assert_allclose(legs.position([10.0, 110.0, 160.0]), [[0, 0], [20, 0], [20, 5]])
    np.testing.assert_array_equal(legs.leg_of([10.0, 109.0, 111.0]), [0, 0, 1])
    way = azacc.Track.from_waypoints([[0, 0], [30, 40], [30, 0]], speed=0.25)
    np.testing.assert_allclose(way.times, [0, 200, 360])
    with pytest.raises(ValueError, match="increase strictly"):
        azacc.Track([0.0, 0.0], [[0, 0], [1, 1]])
    with pytest.raises(ValueError, match="one positive duration per velocity"):
        azacc.Track.from_legs([0, 0], [[1, 0]], [-1.0])


def test_bad_simulation_input(scene):
    track = azacc.Track.straight([30.0, 40.0], [0.1, 0.2], 300.0)
    with pytest.raises(ValueError, match="p_detect of radar 'B' must be a probability in"):
        azacc.Sensors.make(scene, p_detect=[1.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="scan_period of radar 'A'"):
        azacc.Sensors.make(scene, scan_period=0.0)
    with pytest.raises(ValueError, match="outlier_probability"):
        azacc.simulate(KEY, scene, track, 0.0, outlier_probability=1.5)


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_a_target_crossing_north_is_seen_once_a_scan(direction):
    # East-west flight north of the radar: the azimuth passes through 0°/360°.
    track = azacc.Track.straight([-30.0 * direction, 50.0], [0.25 * direction, 0.0], 240.0)
    t = detection_times(track, np.zeros(2), 5.0, 0.7, -np.inf, np.inf)
    gaps = np.diff(t)
    assert np.all(np.abs(gaps - 5.0) < 0.1)  # no duplicate (gap 0), no missed scan (gap 10)
    beam = ((t - 0.7) / 5.0) % 1 * 2 * math.pi
    diff = (beam - azimuth_of(track.position(t)) + math.pi) % (2 * math.pi) - math.pi
    np.testing.assert_allclose(diff, 0, atol=1e-9)
