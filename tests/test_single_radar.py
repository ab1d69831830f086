"""One radar against ADS-B: the most common registration there is. A scene of one radar is a
scene; its biases are estimated from its plots and the reference reports of the same aircraft,
with the covariance the Cramér–Rao bound written independently (`helpers.literal_crlb`); without
a reference, every path says what is missing in one line."""

import dataclasses
import math

import jax
import numpy as np
import pytest
import scipy.stats

import azacc

from .helpers import literal_crlb, one_line_error

KINDS = ("azimuth", "range", "gain", "time")
TRUE = {
    "azimuth": np.radians([0.1]),
    "range": np.array([0.15]),  # km
    "gain": np.array([2e-4]),
    "time": np.array([0.5]),  # s: only a reference tells it from the track's timing
}
SIGMA_REPORT = 0.02  # km


@pytest.fixture(scope="module")
def one():
    return azacc.Scene([[0.0, 0.0]], [0.05], [np.radians(0.05)], [60.0], names=["A"])


@pytest.fixture(scope="module")
def recording(one):
    rng = np.random.default_rng(5)
    tracks = []
    for i in range(10):
        start = rng.uniform([-150.0, -150.0], [150.0, 150.0])
        heading = 2 * math.pi * i / 10
        v = 0.22 * np.array([math.sin(heading), math.cos(heading)])
        tracks.append(azacc.Track.straight(start, v, 400.0, t0=rng.uniform(0, 50)))
    k1, k2 = jax.random.split(jax.random.key(21))
    plots, truth = azacc.simulate(k1, one, tracks, TRUE, azacc.Scans.make(one, scan_period=[5.0]))
    reports = azacc.simulate_reports(k2, tracks, sigma=SIGMA_REPORT, period=2.0)
    return dataclasses.replace(plots, reference=reports), truth


def test_one_radar_against_adsb_estimates_every_kind_at_the_crlb(one, recording):
    plots, truth = recording
    est = azacc.estimate_biases(plots, one, biases=KINDS)
    assert est.converged and est.names == ("A",) and est.kinds == KINDS
    rep = plots.reference
    first = np.array([plots.time[plots.aircraft == a].min() for a in range(len(truth.tracks))])
    last = np.array([plots.time[plots.aircraft == a].max() for a in range(len(truth.tracks))])
    inside = np.flatnonzero((rep.time >= first[rep.aircraft]) & (rep.time <= last[rep.aircraft]))
    crlb = literal_crlb(
        one, plots, truth, KINDS, TRUE, (rep.time[inside], rep.aircraft[inside]), SIGMA_REPORT
    )
    np.testing.assert_allclose(est.std, np.sqrt(np.diag(crlb)), rtol=1e-2)
    err = est.biases - np.concatenate([TRUE[k] for k in KINDS])
    # The four errors at once: χ² with 4 degrees of freedom, P(false failure) = 1e-4.
    assert err @ np.linalg.solve(est.covariance, err) < scipy.stats.chi2.ppf(1 - 1e-4, err.size)


def test_one_radar_without_a_reference_says_what_it_needs(one, recording):
    plots, _ = recording
    with pytest.raises(ValueError, match=r"^radar 'A' alone cannot tell its biases from its tracks"):
        azacc.estimate_biases(dataclasses.replace(plots, reference=None), one)
    grid = azacc.evaluate_grid(one, np.linspace(-100, 100, 5), np.linspace(-100, 100, 5))
    assert not np.isfinite(grid.J).any()
    assert grid.why_infinite().startswith("one radar alone (A) cannot tell its biases from the tracks")
    # Beside a reference sensor, the model answers: finite wherever the radar sees.
    with_adsb = azacc.evaluate_grid(
        one, np.linspace(-100, 100, 4), np.linspace(-100, 100, 4), reference=azacc.Reference(0.03, 100.0)
    )
    assert np.isfinite(with_adsb.J).all() and with_adsb.needs == 1


def test_a_one_radar_scenario_is_read_and_its_map_says_what_it_needs(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "one.toml"
    path.write_text(
        'name = "one"\n[[radar]]\nname = "A"\nx_km = 0.0\ny_km = 0.0\nsigma_range_m = 50.0\n'
        "sigma_azimuth_deg = 0.05\nn = 60\n"
    )
    assert azacc.load_scenario(path).num_radars == 1
    err = one_line_error(capsys, "map", "--scenario", str(path), "--step", "20")
    assert "one radar alone (A) cannot tell its biases from the tracks: add a reference sensor" in err
    assert list(tmp_path.iterdir()) == [path]
    with pytest.raises(ValueError, match="at least one radar"):
        azacc.Scene(np.zeros((0, 2)), [], [], [])
