"""Information along flown paths, the calibration flight plan, route files and the plan-flight
command, against references written here: a plot-by-plot eq. (5) along the path, brute-force
tours, files parsed back with the json/csv modules and pyproj."""

import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import azacc
from azacc._biases import KINDS
from azacc._routes import leg_information, path_covariance, path_information

KINDS4 = ("azimuth", "range", "gain", "time")


def _scene(coverage=True):
    kw = dict(max_range=[200.0, 150.0, 250.0], min_range=[1.0, 1.0, 1.0]) if coverage else {}
    return azacc.Scene(
        [[0.0, 0.0], [150.0, 20.0], [40.0, 180.0]],
        [0.05, 0.07, 0.1],
        np.radians([0.05, 0.08, 0.1]),
        [1.0, 1.0, 1.0],
        **kw,
    )


RATES = np.array([0.2, 1 / 6, 0.1])  # plots/s: 5, 6 and 10 s scans, P_d = 1


def dense_information(scene, start, end, speed, rates, kinds, dt, altitude=None, reference=None):
    """Eq. (5) written literally: one plot of every radar that sees the aircraft at each instant
    t_j = (j + 1/2) dt, weighted by its rate × dt, with the plot's own geometry; then the Schur
    complement eliminating (x0, v). Plain NumPy."""
    pos = np.asarray(scene.positions)
    sr, sa = np.asarray(scene.sigma_range), np.asarray(scene.sigma_azimuth)
    hi = np.asarray(scene.max_range, float).copy()
    if altitude is not None:
        two_kr = 2 * 4 / 3 * 6371.0
        hi = np.minimum(hi, np.sqrt(two_kr * np.asarray(scene.height)) + np.sqrt(two_kr * altitude))
    lo = np.asarray(scene.min_range)
    m, q = len(pos), len(kinds)
    start, end = np.asarray(start, float), np.asarray(end, float)
    length = np.hypot(*(end - start))
    duration = length / speed
    velocity = (end - start) / duration
    count = round(duration / dt)
    t = (np.arange(count) + 0.5) * (duration / count)
    weight = duration / count
    size = 4 + q * m
    f = np.zeros((size, size))
    for ti in t:
        x = start + velocity * ti
        h = np.hstack([np.eye(2), (ti - duration / 2) * np.eye(2)])
        for k in range(m):
            d = x - pos[k]
            r = np.hypot(*d)
            if not (lo[k] <= r <= hi[k]):
                continue
            e1 = d / r
            e2 = np.array([e1[1], -e1[0]])
            w = np.outer(e1, e1) / sr[k] ** 2 + np.outer(e2, e2) / (r * sa[k]) ** 2
            c = np.zeros((2, q * m))
            for j, kind in enumerate(kinds):
                c[:, j * m + k] = {"azimuth": r * e2, "range": e1, "gain": r * e1, "time": -velocity}[kind]
            jac = np.hstack([h, c])
            f += rates[k] * weight * jac.T @ w @ jac
        if reference is not None:
            jac = np.hstack([h, np.zeros((2, q * m))])
            f += reference.n * weight * jac.T @ jac / reference.sigma_position**2
    ftt, ftb, fbb = f[:4, :4], f[:4, 4:], f[4:, 4:]
    return fbb - ftb.T @ np.linalg.solve(ftt, ftb)


def _close(a, b, rtol):
    """Relative agreement measured against the matrix's own size (entries span units)."""
    a, b = np.asarray(a), np.asarray(b)
    d = np.sqrt(np.outer(np.abs(np.diag(b)), np.abs(np.diag(b)))) + 1e-300
    np.testing.assert_array_less(np.abs(a - b) / d, rtol)


def test_leg_information_matches_plot_by_plot_sum_without_edges():
    # A leg wholly inside every radar's cover: the dense sum is a midpoint rule of step dt, its
    # error c dt² + O(dt⁴). Richardson's (4 D(dt/2) − D(dt)) / 3 removes the dt² term, leaving
    # O(dt⁴) ≈ (1.5e-7)² relative: the quadrature must match it to 1e-10 (it gives ~1e-12).
    scene = _scene(coverage=False)
    start, end, speed = np.array([20.0, -30.0]), np.array([120.0, 150.0]), 0.22
    coarse = dense_information(scene, start, end, speed, RATES, KINDS4, 1.0)
    fine = dense_information(scene, start, end, speed, RATES, KINDS4, 0.5)
    got = leg_information(scene, start, end, speed, RATES, KINDS4)
    _close(got, fine, 1e-6)  # the plain sum: (dt/T)² level, measured 1.6e-7
    _close(got, (4 * fine - coarse) / 3, 1e-10)


def test_leg_information_matches_plot_by_plot_sum_with_coverage_edges():
    # The leg leaves radar 2's cover (150 km) and enters radar 3's; with the horizon at FL100 too.
    # The dense sum misplaces each of the ≤ 4 edges by at most dt/2 of a plot's worth: relative
    # error ≲ 4 × (dt/2) / duration of a radar's share (the smooth part's error is ~(dt/T)², far
    # below). duration = 369 km / 0.25 km/s = 1475 s.
    scene = _scene()
    start, end, speed = np.array([-60.0, -80.0]), np.array([180.0, 200.0]), 0.25
    dt = 0.05
    bound = 4 * (dt / 2) / (np.hypot(240.0, 280.0) / speed)
    for altitude in (None, 3.048):
        ref = dense_information(scene, start, end, speed, RATES, ("azimuth", "range"), dt, altitude)
        got = leg_information(scene, start, end, speed, RATES, ("azimuth", "range"), altitude=altitude)
        _close(got, ref, bound)
