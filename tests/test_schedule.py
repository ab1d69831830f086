"""Real scan schedules (eq. 5 for rotating radars): `bias_covariance_scans`, `--schedule exact`."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import azacc
from azacc._engine import schedule as _schedule
from azacc._engine.coverage import Coverage
from azacc.cli import main

from .helpers import (
    assert_gradient_matches,
    eq5_bias_covariance,
    random_points,
    random_scene,
    rounded_scenes,
    scan_instants_at,
)
from .test_coverage import _covered, _sub_scene


def _in_view(scene, point, limit):
    """Which radars see the point: within [min_range, limit] km."""
    r = np.hypot(*(np.asarray(scene.positions) - point).T)
    return (r <= limit) & (r >= np.asarray(scene.min_range))


@pytest.mark.slow
def test_scans_equal_the_explicit_schedule(rng):
    for m in (2, 3, 5):
        scene = random_scene(rng, m)
        period = rng.uniform(4, 12, m)
        phase = rng.uniform(0, 10, m)
        window = 240.0
        for point in random_points(rng, scene, 4):
            times, radar = scan_instants_at(scene, point, period, window, phase)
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


@pytest.mark.slow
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
        keep = _in_view(scene, p, limit)
        if keep.sum() < 2:
            assert np.all(np.isposinf(c))
            continue
        assert np.all(np.isposinf(c[~keep])) and np.all(np.isposinf(c[:, ~keep]))
        sub = _sub_scene(scene, keep)  # the reference: only the visible radars exist
        expected = azacc.bias_covariance_scans(sub, p, period[keep], 300.0, phase=phase[keep])
        np.testing.assert_allclose(c[np.ix_(keep, keep)], expected, rtol=1e-10)
        checked += 1
    assert checked > 5


@pytest.mark.slow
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
        (dict(scan_period=[5.0, -1.0], window=300.0), "scan_period of radar 'R2' must be a finite number"),
        (dict(scan_period=[5.0, np.nan], window=300.0), "scan_period of radar 'R2'"),
        (
            dict(scan_period=[5.0, 10.0], window=300.0, p_detect=[1.0, 0.0]),
            r"p_detect of radar 'R2' must be a probability in \(0, 1\]",
        ),
        (dict(scan_period=5.0, window=np.inf), "window must be a finite number of seconds"),
        (
            dict(scan_period=5.0, window=300.0, phase=[0.0, np.nan]),
            "phase of radar 'R2' must be a finite number",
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


# ------------------------------------------- the maps' kernel for azimuth biases (scans_variances)


def _map_variances(scene, points, period, window, phase, p_detect, cover=None):
    """What `evaluate_grid(scans=...)` computes at flat points: every radar's azimuth variance."""
    return np.asarray(
        _schedule.scans_variances(
            scene,
            jnp.asarray(points, scene.dtype),
            jnp.asarray(period, scene.dtype),
            jnp.asarray(window, scene.dtype),
            jnp.asarray(phase, scene.dtype),
            jnp.asarray(p_detect, scene.dtype),
            cover,
        )
    )


@pytest.mark.slow
def test_scan_map_kernel_matches_eq5_literal_with_coverage_and_detection(rng):
    """Sharp coverage and P_d < 1: the radars that see have the variances of eq. (5) summed
    instant by instant over those radars alone, P_d weighing each plot (as σ's scaled by
    1/√P_d); the others are +inf; fewer than two in view, all +inf."""
    m = 6
    scene = _covered(rng, m)
    period, phase = rng.uniform(4, 12, m), rng.uniform(0, 4, m)
    p_detect, window = rng.uniform(0.5, 1.0, m), 240.0
    points = random_points(rng, scene, 40)
    got = _map_variances(scene, points, period, window, phase, p_detect, Coverage(None, 0.0))
    limit = np.asarray(scene.max_range)
    checked = 0
    for p, v in zip(points, got):
        keep = _in_view(scene, p, limit)
        if keep.sum() < 2:
            assert np.all(np.isposinf(v))
            continue
        assert np.all(np.isposinf(v[~keep]))
        weight = 1 / np.sqrt(p_detect[keep])
        sub = _sub_scene(scene, keep)
        sub = sub.replace(sigma_range=sub.sigma_range * weight, sigma_azimuth=sub.sigma_azimuth * weight)
        times, radar = scan_instants_at(sub, p, period[keep], window, phase[keep])
        want = np.diagonal(np.asarray(eq5_bias_covariance(sub, p, times - window / 2, radar)))
        np.testing.assert_allclose(v[keep], want, rtol=1e-9)
        checked += 1
    assert checked > 5


@pytest.mark.slow
def test_scan_map_kernel_over_many_radars_and_degenerate_points(rng):
    """40 radars (the rolled loop) against the general path (`bias_covariance_scans`, a Woodbury
    solve of the full covariance), radars' own sites included (their minimum range hides them
    there); on a radar that sees it, beyond every radar's range, and at a point so far that every
    radar sees it along one line: +inf, never NaN."""
    m = 40
    scene = _covered(rng, m).replace(positions=rng.uniform(-600, 600, (m, 2)))
    period, phase, p_detect = rng.uniform(4, 12, m), rng.uniform(0, 4, m), rng.uniform(0.6, 1.0, m)
    points = np.concatenate([rng.uniform(-600, 600, (30, 2)), np.asarray(scene.positions)[3:4]])
    got = _map_variances(scene, points, period, 300.0, phase, p_detect, Coverage(None, 0.0))
    cov = azacc.bias_covariance_scans(
        scene, points, period, 300.0, phase=phase, p_detect=p_detect, altitude=None
    )
    want = np.diagonal(np.asarray(cov), 0, -2, -1)
    assert np.array_equal(np.isposinf(got), np.isposinf(want))
    finite = np.isfinite(want)
    assert finite.sum() > 60
    np.testing.assert_allclose(got[finite], want[finite], rtol=1e-9)
    open_scene = random_scene(rng, 5)
    odd = np.array([[1e200, 3.0], [-1e5, 2e5], [np.finfo(np.float64).max, 0.0], open_scene.positions[2]])
    far = _map_variances(open_scene, odd, period[:5], 300.0, phase[:5], p_detect[:5])
    assert np.all(np.isposinf(far[[0, 2, 3]])) and not np.isnan(far).any()
    assert np.all(
        np.isposinf(_map_variances(scene, odd[1:2], period, 300.0, phase, p_detect, Coverage(None, 0.0)))
    )


@pytest.mark.slow
def test_scan_map_kernel_gradients(rng):
    """Against central differences in the radars' positions and the point; finite on a radar."""
    m = 4
    scene = random_scene(rng, m)
    period, phase = rng.uniform(4, 12, m), rng.uniform(0, 4, m)

    def j(x):
        s = scene.replace(positions=jnp.asarray(x[:8]).reshape(m, 2))
        v = _schedule.scans_variances(
            s,
            jnp.asarray(x[8:]),
            jnp.asarray(period),
            jnp.asarray(300.0),
            jnp.asarray(phase),
            jnp.full(m, 0.9),
        )
        return jnp.sqrt(jnp.sum(jnp.where(jnp.isfinite(v), v, 0)))

    x = np.concatenate([np.asarray(scene.positions).ravel(), [35.0, -20.0]])
    assert_gradient_matches(jax.grad(j)(jnp.asarray(x)), j, x, rtol=1e-6)
    on = np.concatenate([np.asarray(scene.positions).ravel(), np.asarray(scene.positions[1])])
    assert float(j(on)) == 0  # every variance +inf
    assert np.all(np.isfinite(np.asarray(jax.grad(j)(jnp.asarray(on)))))


@pytest.mark.slow
def test_scan_map_kernel_float32(rng):
    """float32 against float64 on the same rounded inputs: forming the sums costs a few ε32 each
    and the solve magnifies it by at most κ(S̃), S̃ the scaled bias information (its inverse is
    the covariance scaled by F_ββ), so each variance agrees to c κ(S̃) ε32, c = 64 as in
    test_woodbury."""
    m = 5
    scene32, scene64 = rounded_scenes(random_scene(rng, m))
    period = rng.uniform(4, 12, m).astype(np.float32).astype(np.float64)
    phase = rng.uniform(0, 4, m).astype(np.float32).astype(np.float64)
    points = random_points(rng, scene64, 30, min_distance_km=20.0).astype(np.float32).astype(np.float64)
    v32 = _map_variances(scene32, points, period, 300.0, phase, np.ones(m))
    v64 = _map_variances(scene64, points, period, 300.0, phase, np.ones(m))
    assert v32.dtype == np.float32 and np.isfinite(v64).all()
    cov = np.asarray(azacc.bias_covariance_scans(scene64, points, period, 300.0, phase=phase))
    f_bb = np.floor(300.0 / period) / np.asarray(scene64.sigma_azimuth) ** 2
    eps32 = np.finfo(np.float32).eps
    for a, b, c in zip(v32, v64, cov):
        kappa = np.linalg.cond(c * np.sqrt(f_bb)[:, None] * np.sqrt(f_bb)[None, :])
        assert np.max(np.abs(a / b - 1)) < 64 * kappa * eps32
