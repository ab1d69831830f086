"""Validation on a capture: a pcap of CAT048 plots, CAT021 ADS-B reports and CAT034 north markers
on two redundant paths, written here from simulated traffic over a geodetic network with known
biases of all four kinds, read back and estimated: the estimates within the Cramér–Rao bound, the
same estimate from the capture and from the raw datablocks, and time offsets identified with
ADS-B and said to be unidentifiable without it."""

import dataclasses
import math

import jax
import numpy as np
import pytest
import scipy.stats

import azacc
from azacc._estimation.reports import sigma_from_nacp
from azacc.io.asterix import encode_recording
from azacc.io.capture import write_capture

KINDS = ("azimuth", "range", "gain", "time")
TRUE = {
    "azimuth": np.radians([0.05, -0.08, 0.03, 0.1, -0.02]),
    "range": np.array([0.06, -0.04, 0.03, 0.0, 0.05]),  # km
    "gain": np.array([1e-4, -5e-5, 0.0, 8e-5, 2e-5]),
    "time": np.array([0.3, 0.1, 0.25, -0.1, 0.2]),  # s: a common part, which only ADS-B fixes
}
NACP = 9  # σ 12.3 m per axis: the σ the reader gives NACp 9, so that the bound is exact


@pytest.fixture(scope="module")
def scenario():
    return azacc.scenarios.builtin("west_siberia")


def _write(scenario, key, folder, capture=True):
    """A quarter of an hour of simulated traffic as raw datablocks and (`capture`) as a capture
    on two paths."""
    rng = np.random.default_rng(int(jax.random.randint(key, (), 0, 2**31 - 1)))
    tracks = [
        azacc.Track.straight(rng.uniform([-60.0, -150.0], [250.0, 350.0]),
                             0.23 * np.array([math.sin(h), math.cos(h)]), 900.0, t0=rng.uniform(0, 60))
        for h in rng.uniform(0, 2 * math.pi, 14)
    ]  # fmt: skip
    scene, sites = scenario.scene, scenario.sites
    k1, k2 = jax.random.split(key)
    plots, _ = azacc.simulate(k1, scene, tracks, TRUE, scenario.sensors, altitude=9.0, sites=sites)
    reports = azacc.simulate_reports(
        k2, tracks, sigma=float(sigma_from_nacp(NACP)), altitude=9.0, sites=sites
    )
    data, _, starts, times = encode_recording(plots, scenario, scenario.sensors, block_records=61,
                                              reports=reports, adsb_source=(0, 200))  # fmt: skip
    raw, path = folder / "feed.ast", folder / "feed.pcap"
    raw.write_bytes(data)
    if capture:
        write_capture(path, data, starts, times)  # two redundant multicast paths
    return raw, path


def _estimate(scenario, path, reference=True):
    plots = azacc.read_plots(path, scenario.scene.names, sensors=scenario)
    if not reference:
        plots = dataclasses.replace(plots, reference=None)
    return azacc.estimate_biases(plots, scenario.scene, biases=KINDS, sites=scenario.sites)


def _chi2(est, scenario):
    """The errors' χ² against the reported covariance, and its degrees of freedom (the biases of
    the radars estimated: a radar that saw no aircraft is reported, not fitted)."""
    seen = [scenario.scene.index(n) for n in est.names]
    err = est.biases - np.concatenate([TRUE[k][seen] for k in KINDS])
    return float(err @ np.linalg.solve(est.covariance, err)), err.size


def test_a_capture_with_adsb_identifies_every_kind_as_its_raw_file_does(scenario, tmp_path):
    raw, capture = _write(scenario, jax.random.key(7), tmp_path)
    recording = azacc.io.asterix.read_recording(capture, scenario.scene.names, scenario)
    # The second path's copies are dropped, CAT021 ones included; the reports are kept once.
    assert recording.capture.summary().count("repeated on a redundant path") == 1
    assert recording.cat021_records == len(recording.reports) > 0
    from_capture, from_raw = _estimate(scenario, capture), _estimate(scenario, raw)
    np.testing.assert_allclose((from_capture.biases - from_raw.biases) / from_raw.std, 0, atol=1e-9)
    np.testing.assert_allclose(from_capture.std, from_raw.std, rtol=1e-9)
    assert from_capture.reference.used == from_raw.reference.used > 0
    # All the errors at once: χ² with qM degrees of freedom, P(false failure) = 1e-4.
    chi2, dof = _chi2(from_capture, scenario)
    assert chi2 < scipy.stats.chi2.ppf(1 - 1e-4, dof)
    with pytest.raises(ValueError, match=r"a common time offset.*CAT021 reports in estimation"):
        _estimate(scenario, capture, reference=False)


@pytest.mark.slow
def test_estimates_from_captures_follow_the_cramer_rao_bound(scenario, tmp_path):
    """Σ eᵀ P⁻¹ e over 20 recordings is χ² with (about) 20 · 20 degrees of freedom when P, the
    bound the estimate reports, is the errors' covariance: two-sided, P(false failure) = 2e-4.
    Power: σ's 10 % too small move the sum's mean by 84, 3 of its standard deviations; the
    quantisation of ρ, θ and the times adds under 0.3 % to the variances (under 1.2 to the sum's
    mean). The raw datablocks are estimated: their capture gives the same estimate (above)."""
    total, dof = 0.0, 0
    for i in range(20):
        folder = tmp_path / str(i)
        folder.mkdir()
        raw, _ = _write(scenario, jax.random.key(100 + i), folder, capture=False)
        chi2, n = _chi2(_estimate(scenario, raw), scenario)
        total, dof = total + chi2, dof + n
    assert scipy.stats.chi2.ppf(1e-4, dof) < total < scipy.stats.chi2.ppf(1 - 1e-4, dof)
