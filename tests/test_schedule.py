"""Real scan schedules (eq. 5 for rotating radars): `bias_covariance_scans`, `--schedule exact`."""

import math

import numpy as np
import pytest

import azacc
from azacc.cli import main

from .helpers import random_points, random_scene
from .test_coverage import _covered, _sub_scene


def _instants(scene, point, period, window, phase):
    """The detection instants written out one by one (the independent reference): radar k's beam
    points north at φ_k + j T_k and reaches the target's azimuth a_k a fraction a_k / 2π later."""
    times, radar = [], []
    for k, (pk, tk, fk) in enumerate(zip(np.asarray(scene.positions), period, phase)):
        d = point - pk
        azimuth = math.atan2(d[0], d[1]) % (2 * math.pi)
        count = int(window // tk)
        times.append(fk + tk * (np.arange(count) + azimuth / (2 * math.pi)))
        radar.append(np.full(count, k))
    return np.concatenate(times), np.concatenate(radar)


def test_scans_equal_the_explicit_schedule(rng):
    for m in (2, 3, 5):
        scene = random_scene(rng, m)
        period = rng.uniform(4, 12, m)
        phase = rng.uniform(0, 10, m)
        window = 240.0
        for point in random_points(rng, scene, 4):
            times, radar = _instants(scene, point, period, window, phase)
            expected = azacc.bias_covariance_schedule(scene, point, times, radar)
            got = azacc.bias_covariance_scans(scene, point, period, window, phase=phase)
            np.testing.assert_allclose(got, expected, rtol=1e-9)


def test_detection_probability_scales_the_information(rng):
    scene = random_scene(rng, 4)
    points = random_points(rng, scene, 5)
    period = np.array([5.0, 10.0, 6.0, 12.0])
    full = azacc.bias_covariance_scans(scene, points, period, 300.0)
    half = azacc.bias_covariance_scans(scene, points, period, 300.0, p_detect=0.5)
    np.testing.assert_allclose(half, 2 * np.asarray(full), rtol=1e-12)


def test_scans_approach_the_closed_form_on_long_windows(rng):
    # Over a long window the azimuth-dependent offsets of the mean instants (≤ one period) are small
    # against the window, and the closed form (8) with n_k = ⌊window / T_k⌋ becomes exact: the
    # relative difference falls at least like (T / window)².
    scene = random_scene(rng, 4)
    points = random_points(rng, scene, 20)
    period = np.array([4.0, 5.0, 10.0, 12.0])
    gaps = []
    for window in (300.0, 3000.0):
        balanced = scene.replace(n=np.floor(window / period))
        exact = np.diagonal(
            azacc.bias_covariance_scans(scene, points, period, window, phase=[0.0, 1, 2, 3]), 0, -2, -1
        )
        closed = np.diagonal(azacc.bias_covariance(balanced, points), 0, -2, -1)
        gaps.append(np.max(np.abs(exact / closed - 1)))
    assert gaps[0] > 0  # the real schedule is not balanced
    assert gaps[1] < gaps[0] / 50


def test_scans_with_coverage_count_the_radars_that_see(rng):
    scene = _covered(rng, 5)
    period = rng.uniform(4, 12, 5)
    phase = rng.uniform(0, 5, 5)
    points = random_points(rng, scene, 40)
    cov = np.asarray(azacc.bias_covariance_scans(scene, points, period, 300.0, phase=phase, altitude=3.0))
    horizon = np.sqrt(2 * 4 / 3 * 6371 * np.asarray(scene.height)) + math.sqrt(2 * 4 / 3 * 6371 * 3.0)
    limit = np.minimum(np.asarray(scene.max_range), horizon)
    checked = 0
    for p, c in zip(points, cov):
        r = np.hypot(*(np.asarray(scene.positions) - p).T)
        keep = (r <= limit) & (r >= np.asarray(scene.min_range))
        if keep.sum() < 2:
            assert np.all(np.isposinf(c))
            continue
        assert np.all(np.isposinf(c[~keep])) and np.all(np.isposinf(c[:, ~keep]))
        sub = _sub_scene(scene, keep)  # the reference: only the visible radars exist
        expected = azacc.bias_covariance_scans(sub, p, period[keep], 300.0, phase=phase[keep])
        np.testing.assert_allclose(c[np.ix_(keep, keep)], expected, rtol=1e-10)
        checked += 1
    assert checked > 5


def test_grid_of_scans_matches_pointwise(rng):
    scene = random_scene(rng, 3)
    scans = azacc.Scans(np.array([5.0, 10.0, 6.0]), 300.0, np.array([0.0, 3.0, 1.0]))
    x, y = np.linspace(-200, 200, 23), np.linspace(-150, 250, 17)
    grid = azacc.evaluate_grid(scene, x, y, scans=scans, tile_points=100)  # several tiles
    px, py = np.meshgrid(x, y)
    cov = azacc.bias_covariance_scans(
        scene, np.stack([px, py], -1), scans.scan_period, 300.0, phase=scans.phase
    )
    var = np.diagonal(cov, 0, -2, -1)
    np.testing.assert_allclose(grid.J, np.sqrt(var.sum(-1)), rtol=1e-12)
    np.testing.assert_allclose(grid.J_k, np.sqrt(var), rtol=1e-12)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(scan_period=[5.0, -1.0], window=300.0), "scan periods and the window must be > 0"),
        (
            dict(scan_period=[5.0, 10.0], window=300.0, p_detect=[1.0, 0.0]),
            r"detection probabilities in \(0, 1\]",
        ),
        (dict(scan_period=[5.0, 400.0], window=300.0), "at least one scan of every radar"),
    ],
)
def test_scans_reject_bad_timing(kwargs, match):
    scene = azacc.Scene([[0.0, 0.0], [100.0, 0.0]], [0.1, 0.1], [1e-3, 1e-3], [10.0, 10.0])
    with pytest.raises(ValueError, match=match):
        azacc.bias_covariance_scans(scene, [50.0, 50.0], **kwargs)


def test_grid_of_scans_rejects_bad_timing(rng):
    scene = random_scene(rng, 3)
    with pytest.raises(ValueError, match="at least one scan of every radar"):
        azacc.evaluate_grid(scene, [0.0, 10.0], [0.0, 10.0], scans=azacc.Scans([5.0, 10.0, 500.0], 300.0))


def test_cli_exact_schedule_on_the_geodetic_scenario(tmp_path, capsys):
    out = tmp_path / "ws.png"
    assert (
        main(
            [
                "map",
                "--scenario",
                "west_siberia",
                "--schedule",
                "exact",
                "--flight-level",
                "300",
                "--step",
                "10",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "exact schedule against the balanced closed form (8): differs by at most" in text
    assert out.exists() and (tmp_path / "ws_difference.png").exists()
    worst = float(text.split("differs by at most ")[1].split(" %")[0])
    assert 0 < worst < 5  # staggered phases break (7) slightly, not grossly


def test_cli_exact_schedule_needs_scan_keys(tmp_path, capsys):
    assert main(["map", "--schedule", "exact", "--out", str(tmp_path / "m.png")]) == 2
    err = capsys.readouterr().err
    assert "needs scan_period_s and window_s for every radar" in err and "Traceback" not in err
