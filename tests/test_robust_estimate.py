"""The track estimator against a dense reference solver, and its robustness to gross plots."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest

import azacc
from azacc._estimation.estimate import V_SCALE, TrackProblem, bias_scales, legs_of, track_residuals

from .test_estimate import BIASES, _traffic


@pytest.fixture(scope="module")
def scene():
    return azacc.scenarios.novosibirsk()


@pytest.fixture(scope="module")
def traffic(scene):
    plots, truth = _traffic(scene, jax.random.key(3))
    return plots, truth, azacc.estimate_biases(plots, scene, leg_duration=300.0)


def _dense_reference(plots, scene, kinds, leg_duration):
    """optimistix's Levenberg–Marquardt on the whole problem, and the covariance from the dense
    Jacobian: the textbook solver the block-structured one must agree with (small files only)."""
    m = scene.num_radars
    leg = legs_of(plots, leg_duration)
    n_legs = leg.max() + 1
    t_ref = np.array([plots.time[leg == j].mean() for j in range(n_legs)])
    tau = plots.time - t_ref[leg]
    marks = plots.marks(scene.positions)
    legs0 = []
    for j in range(n_legs):
        a = np.column_stack([np.ones(np.sum(leg == j)), tau[leg == j]])
        c = np.linalg.lstsq(a, marks[leg == j], rcond=None)[0]
        legs0.append([c[0, 0], c[0, 1], c[1, 0] * V_SCALE, c[1, 1] * V_SCALE])
    scales = jnp.asarray(bias_scales(kinds, m))
    p = TrackProblem(
        scene,
        jnp.asarray(tau),
        jnp.asarray(leg),
        jnp.asarray(plots.radar),
        jnp.asarray(plots.range),
        jnp.asarray(plots.azimuth),
        jnp.ones(len(plots)),
        scales,
        kinds,
    )
    y0 = (jnp.asarray(legs0), jnp.zeros(len(kinds) * m))
    solver = optx.LevenbergMarquardt(rtol=1e-12, atol=1e-14)
    sol = optx.least_squares(track_residuals, solver, y0, p, max_steps=200)
    jac = jax.jacfwd(lambda y: track_residuals(y, p))(sol.value)
    flat = np.concatenate([np.asarray(jac[0]).reshape(len(plots) * 2, -1), np.asarray(jac[1])], -1)
    cov = np.linalg.inv(flat.T @ flat)[-len(kinds) * m :, -len(kinds) * m :] * np.outer(scales, scales)
    return np.asarray(sol.value[1]) * np.asarray(scales), cov


@pytest.mark.parametrize("kinds", [("azimuth",), ("azimuth", "range", "gain")])
@pytest.mark.slow
def test_block_solver_agrees_with_the_dense_textbook_solver(scene, kinds):
    plots, _ = _traffic(scene, jax.random.key(5))
    est = azacc.estimate_biases(plots, scene, biases=kinds, leg_duration=300.0, gate_probability=1e-12)
    assert est.outliers.size == 0
    biases, cov = _dense_reference(plots, scene, kinds, 300.0)
    # Both solvers stop within a tiny fraction of σ of the optimum; the covariances are the same
    # Gauss–Newton information, one assembled by blocks, the other densely.
    assert np.all(np.abs(est.biases - biases) < 1e-4 * est.std)
    scaled = (est.covariance - cov) / np.outer(est.std, est.std)
    assert np.abs(scaled).max() < 1e-6


@pytest.mark.parametrize(
    "change",
    [
        ("range", 2000.0),
        ("range", 1e4),
        ("range", 1e50),
        ("range", 1e300),
        ("azimuth", math.radians(90.0)),
        ("azimuth", math.radians(179.0)),
        ("time", 1e6),
    ],
)
@pytest.mark.parametrize("row", [0, 400])
@pytest.mark.slow
def test_one_gross_plot_anywhere_is_rejected_alone(scene, traffic, change, row):
    plots, _, clean = traffic
    field, value = change
    arrays = {"range": plots.range.copy(), "azimuth": plots.azimuth.copy(), "time": plots.time.copy()}
    if field == "azimuth":
        arrays[field][row] = (arrays[field][row] + value) % (2 * math.pi)
    elif field == "time":
        arrays[field][row] += value
    else:
        arrays[field][row] = value
    est = azacc.estimate_biases(dataclasses.replace(plots, **arrays), scene, leg_duration=300.0)
    if field == "time":  # a stamp far from its track's starts a track of its own, too brief: skipped
        assert [int(i) for index in est.skipped.values() for i in index] == [row]
        assert est.outliers.size <= clean.outliers.size
    else:
        assert row in est.outliers and est.outliers.size <= clean.outliers.size + 1
    # One plot of a thousand moves nothing: the estimate stays within a tenth of its σ.
    assert np.all(np.abs(est.biases - clean.biases) < 0.1 * clean.std)
    assert np.all(np.isfinite(est.covariance))


def test_many_gross_plots_in_one_track_do_not_take_the_track(scene, traffic):
    plots = traffic[0]
    rng = plots.range.copy()
    first = np.flatnonzero(plots.aircraft == 0)
    bad = first[::5]  # a fifth of one aircraft's plots, spread along its track
    rng[bad] += np.random.default_rng(0).uniform(5.0, 50.0, bad.size)
    est = azacc.estimate_biases(dataclasses.replace(plots, range=rng), scene, leg_duration=300.0)
    assert set(bad) <= set(est.outliers) and est.outliers.size <= bad.size + 3
    assert np.all(np.abs(est.biases - BIASES) < 4.5 * est.std)
