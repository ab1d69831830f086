"""Estimation against a reference sensor (ADS-B reports, `Plots.reference`): the reports fitted
with the plots of the same aircraft, every kind identifiable (time offsets included), the
reported covariance against a Cramér–Rao bound written independently (`helpers.literal_crlb`),
Monte Carlo calibration, the association of reports with tracks against a brute-force loop,
gross reports rejected, chunks, and the geodetic case."""

import dataclasses
import math

import jax
import numpy as np
import pytest
import scipy.stats

import azacc
from azacc._estimation.estimate import associate

from .helpers import literal_crlb

KINDS = ("azimuth", "range", "gain", "time")
TRUE = {
    "azimuth": np.radians([0.1, -0.05, 0.08, 0.02]),
    "range": np.array([0.15, -0.1, 0.05, 0.2]),  # km
    "gain": np.array([2e-4, -1e-4, 1.5e-4, 0.0]),
    "time": np.array([0.5, -0.3, 0.4, 0.2]),  # s: a common part too, which only the reports fix
}
SIGMA_REPORT = 0.02  # km


@pytest.fixture(scope="module")
def scene():
    return azacc.scenarios.novosibirsk()


def _tracks(n=12, duration=400.0, seed=3):
    rng = np.random.default_rng(seed)
    tracks = []
    for i in range(n):
        start = rng.uniform([-50.0, -50.0], [300.0, 450.0])
        heading = 2 * math.pi * i / n
        v = 0.22 * np.array([math.sin(heading), math.cos(heading)])
        tracks.append(azacc.Track.straight(start, v, duration, t0=rng.uniform(0, 50)))
    return tracks


def _recording(scene, key, tracks, kinds=KINDS, period=2.0):
    k1, k2 = jax.random.split(key)
    sensors = azacc.Scans.make(scene, scan_period=[5, 5, 10, 10], phase=[0, 1, 2, 3])
    plots, truth = azacc.simulate(k1, scene, tracks, {k: TRUE[k] for k in kinds}, sensors)
    reports = azacc.simulate_reports(k2, tracks, sigma=SIGMA_REPORT, period=period)
    return dataclasses.replace(plots, reference=reports), truth


@pytest.fixture(scope="module")
def recording(scene):
    """One simulated recording with reports, and its estimate: shared, so that its programs are
    compiled once for the tests that fit the same shapes."""
    plots, truth = _recording(scene, jax.random.key(11), _tracks())
    return plots, truth, azacc.estimate_biases(plots, scene, biases=KINDS)


def test_reports_make_every_kind_identifiable_with_sigma_the_crlb(scene, recording):
    plots, truth, est = recording
    with pytest.raises(ValueError, match="a common time offset"):
        azacc.estimate_biases(dataclasses.replace(plots, reference=None), scene, biases=KINDS)
    assert est.converged and est.kinds == KINDS
    inside = _inside(plots)
    rep = plots.reference
    crlb = literal_crlb(
        scene, plots, truth, KINDS, TRUE, (rep.time[inside], rep.aircraft[inside]), SIGMA_REPORT
    )
    ref = est.reference
    # Every report within its aircraft's plots is fitted, bar the gate's share (P = 1e-4 each).
    assert ref.reports == len(plots.reference) and ref.unmatched == ref.reports - inside.size
    assert ref.used + ref.outliers.size == inside.size and ref.outliers.size <= 5
    # The bound at the estimate and at the truth differ by O(σ / range) relative: well under 1 %.
    np.testing.assert_allclose(est.std, np.sqrt(np.diag(crlb)), rtol=1e-2)
    err = est.biases - np.concatenate([TRUE[k] for k in KINDS])
    # All qM errors at once: χ² with qM degrees of freedom, P(false failure) = 1e-4.
    assert err @ np.linalg.solve(est.covariance, err) < scipy.stats.chi2.ppf(1 - 1e-4, err.size)
    # The reports' residuals are normalised by their own σ: RMS ≈ 1 within 5 standard errors.
    np.testing.assert_allclose(ref.rms, 1.0, atol=5 / math.sqrt(2 * ref.used))
    assert est.as_dict()["reference"]["used"] == ref.used


def test_reports_shrink_the_sigmas_of_what_the_radars_already_identify(scene):
    plots, _ = _recording(scene, jax.random.key(5), _tracks(), kinds=("azimuth", "range"))
    alone = azacc.estimate_biases(
        dataclasses.replace(plots, reference=None), scene, biases=("azimuth", "range")
    )
    joint = azacc.estimate_biases(plots, scene, biases=("azimuth", "range"))
    # More information can only shrink the bound: every σ, and the whole covariance (Loewner order).
    assert np.all(joint.std < alone.std)
    assert np.all(np.linalg.eigvalsh(alone.covariance - joint.covariance) > -1e-12 * np.max(alone.std) ** 2)


def _inside(plots):
    """The reports within the span of their aircraft's plots (computed here, independently)."""
    rep = plots.reference
    lo = np.full(len(plots.aircraft_ids), np.inf)
    hi = np.full(len(plots.aircraft_ids), -np.inf)
    np.minimum.at(lo, plots.aircraft, plots.time)
    np.maximum.at(hi, plots.aircraft, plots.time)
    return np.flatnonzero((rep.time >= lo[rep.aircraft]) & (rep.time <= hi[rep.aircraft]))


def test_gross_reports_are_rejected_and_counted_not_fitted(scene, recording):
    plots, _, clean = recording
    rep = plots.reference
    rng = np.random.default_rng(0)
    bad = rng.choice(_inside(plots), 40, replace=False)
    jumped = rep.position.copy()
    jumped[bad] += rng.choice([-1, 1], (40, 2)) * rng.uniform(2.0, 8.0, (40, 2))  # km: position jumps
    dirty = dataclasses.replace(plots, reference=dataclasses.replace(rep, position=jumped))
    est = azacc.estimate_biases(dirty, scene, biases=KINDS)
    # Every jump is rejected, besides what the gate rejects of good reports (≈ 1e-4 of them).
    assert set(bad) <= set(est.reference.outliers)
    assert est.reference.outliers.size <= 40 + clean.reference.outliers.size + 3
    assert est.reference.unmatched == clean.reference.unmatched
    assert np.max(np.abs(est.biases - clean.biases) / clean.std) < 0.1


def test_association_matches_a_brute_force_loop():
    """Reports of known and unknown aircraft, inside and outside their tracks' spans, with an
    identifier flown twice (two tracks) and legs cut by time."""
    rng = np.random.default_rng(1)
    ids = ("A", "B", "C")
    # Tracks: A twice (0–100 s and 1000–1100 s), B once (50–300 s), C no track.
    spans = [(0, 100.0, 0), (1000.0, 1100.0, 0), (50.0, 300.0, 1)]
    time, track = [], []
    for j, (lo, hi, _) in enumerate(spans):
        t = np.sort(rng.uniform(lo, hi, 30))
        t[0], t[-1] = lo, hi
        time.append(t)
        track.append(np.full(30, j))
    time, track = np.concatenate(time), np.concatenate(track)
    leg = np.zeros(time.size, int)
    n_legs = 0
    for j in range(3):  # legs of 40 s within each track, numbered in (track, time) order
        mine = track == j
        piece = np.floor((time[mine] - time[mine].min()) / 40).astype(int)
        leg[mine] = n_legs + np.unique(piece, return_inverse=True)[1]
        n_legs = leg.max() + 1
    plots = azacc.Plots(time, np.zeros(time.size, int), np.ones(time.size), np.zeros(time.size), track,
                        ("R",), ("0", "1", "2"))  # fmt: skip
    n = 400
    rep_t = rng.uniform(-50, 1200, n)
    rep_a = rng.integers(0, 4, n)  # index 3: an aircraft the radars never saw
    reports = azacc.Reports(rep_t, rep_a, ("B", "A", "C", "Z"), np.zeros((n, 2)), np.ones(n), "plane")
    got_leg, got_index = associate(reports, ids, np.array([s[2] for s in spans]), plots, leg)
    expected = {}
    for i in range(n):
        name = reports.aircraft_ids[rep_a[i]]
        for j, (lo, hi, a) in enumerate(spans):
            if name == ids[a] and lo <= rep_t[i] <= hi:
                starts = [time[leg == g].min() for g in np.unique(leg[track == j])]
                legs = np.unique(leg[track == j])
                expected[i] = legs[np.searchsorted(starts, rep_t[i], side="right") - 1]
    assert dict(zip(got_index.tolist(), got_leg.tolist())) == {k: int(v) for k, v in expected.items()}
    assert 20 < len(expected) < n  # both cases occur


def test_reports_spread_over_chunks_give_the_one_piece_estimate(scene, recording):
    plots, _, whole = recording
    # Two chunks by aircraft (a track never spans two), each with its own aircraft's reports.
    parts = []
    for half in (np.arange(12) < 6, np.arange(12) >= 6):
        mine = half[plots.aircraft]
        rep = plots.reference
        parts.append(dataclasses.replace(plots.select(mine), reference=rep.select(half[rep.aircraft])))
    split = azacc.estimate_biases(parts, scene, biases=KINDS, spill=False)
    np.testing.assert_allclose((split.biases - whole.biases) / whole.std, 0, atol=1e-9)
    np.testing.assert_allclose(split.std, whole.std, rtol=1e-9)
    assert split.reference.used == whole.reference.used
    assert split.reference.unmatched == whole.reference.unmatched


def test_wgs84_reports_need_the_sites_and_fit_geodetic_plots():
    scenario = azacc.scenarios.builtin("west_siberia")
    sites, scene = scenario.sites, scenario.scene
    offsets = np.array([0.3, 0.2, 0.4, 0.1, 0.25])  # s, a common part only the reports fix
    rng = np.random.default_rng(2)
    tracks = [
        azacc.Track.straight(rng.uniform([0.0, -100.0], [200.0, 300.0]), 0.22 * np.array([math.sin(h), math.cos(h)]), 400.0)
        for h in np.linspace(0, 2 * math.pi, 10, endpoint=False)
    ]  # fmt: skip
    plots, _ = azacc.simulate(jax.random.key(1), scene, tracks, {"time": offsets}, altitude=9.0, sites=sites)
    reports = azacc.simulate_reports(jax.random.key(2), tracks, sigma=SIGMA_REPORT, sites=sites)
    assert reports.frame == "wgs84" and np.all((50 < reports.position[:, 0]) & (reports.position[:, 0] < 60))
    given = dataclasses.replace(plots, reference=reports)
    with pytest.raises(ValueError, match="WGS-84 positions, and the scene is a plane"):
        azacc.estimate_biases(given, scene, biases=("azimuth", "time"))
    est = azacc.estimate_biases(given, scene, biases=("azimuth", "time"), sites=sites)
    err = est.biases - np.r_[np.zeros(5), offsets]
    assert err @ np.linalg.solve(est.covariance, err) < scipy.stats.chi2.ppf(1 - 1e-4, err.size)
    assert est.reference.used > 0.5 * len(reports)


@pytest.mark.slow
def test_monte_carlo_errors_with_reports_follow_the_reported_covariance(scene):
    """Σ eᵀ P⁻¹ e over 20 trials of all four kinds is χ² with 20 · 16 degrees of freedom when P
    is the errors' covariance: two-sided, P(false failure) = 2e-4. Power: a covariance 25 % too
    small (σ's 12 % too small) moves the mean of the sum by 80, 4.5 of its standard deviations."""
    tracks = _tracks()
    total, dof = 0.0, 0
    for i in range(20):
        plots, _ = _recording(scene, jax.random.key(200 + i), tracks)
        est = azacc.estimate_biases(plots, scene, biases=KINDS)
        err = est.biases - np.concatenate([TRUE[k] for k in KINDS])
        total += err @ np.linalg.solve(est.covariance, err)
        dof += err.size
    assert scipy.stats.chi2.ppf(1e-4, dof) < total < scipy.stats.chi2.ppf(1 - 1e-4, dof)
