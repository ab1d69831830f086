"""Slant range over the curved Earth: the conversion, simulated slant plots, and estimation from them."""

import dataclasses
import math

import jax
import numpy as np
import pytest
import scipy.stats

import azacc
from azacc.cli import main

from .test_estimate import BIASES, _traffic

R = 6371.0


def test_slant_range_against_the_law_of_cosines():
    # Reference: the triangle Earth centre – antenna – target, written out directly.
    rng = np.random.default_rng(3)
    ground = rng.uniform(0.5, 450, 50)
    h_r, h = rng.uniform(0, 0.1, 50), rng.uniform(0, 12, 50)
    theta = ground / R
    a, b = R + h_r, R + h
    expected = np.sqrt(a * a + b * b - 2 * a * b * np.cos(theta))
    np.testing.assert_allclose(azacc.slant_range(ground, h_r, h), expected, rtol=1e-9)
    # Straight above the radar: the height difference; flat Earth limit: Pythagoras.
    np.testing.assert_allclose(azacc.slant_range(0.0, 0.03, 9.0), 8.97, rtol=1e-12)
    np.testing.assert_allclose(
        azacc.slant_range(30.0, 0.0, 10.0, earth_radius_km=1e13), math.hypot(30, 10), rtol=1e-9
    )


def test_ground_range_inverts_slant_range_to_micrometres():
    ground = np.linspace(0.0, 450.0, 91)
    for h_r, h in ((0.0, 0.0), (0.03, 9.144), (0.1, 12.0)):
        back = azacc.ground_range(azacc.slant_range(ground, h_r, h), h_r, h)
        np.testing.assert_allclose(back, ground, atol=1e-9)  # km: 1 µm
    assert float(azacc.ground_range(5.0, 0.0, 9.0)) == 0.0  # shorter than the height: directly above


@pytest.mark.slow
def test_slant_plots_estimate_biases_only_with_the_altitude():
    scene = azacc.scenarios.novosibirsk().replace(height=np.full(4, 0.03))
    altitude = 9.144  # FL300
    plots, truth = _traffic(scene, jax.random.key(5))
    slant, _ = azacc.simulate(
        jax.random.key(5),
        scene,
        truth.tracks,
        BIASES,
        azacc.Sensors.make(scene, scan_period=[5, 5, 10, 10], phase=[0, 1, 2, 3]),
        altitude=altitude,
    )
    assert slant.altitude is not None and np.all(slant.altitude == altitude)
    # Same noise draws, ranges differ by the slant geometry only (up to ~2.9 km close in); beyond
    # the radar horizon (about 415 km for a 30 m antenna and FL300) the radars see nothing.
    ground = np.hypot(*(truth.positions - np.asarray(scene.positions)[plots.radar]).T)
    seen = ground <= np.asarray(azacc.horizon_range(scene, altitude))[plots.radar]
    assert 0 < np.sum(~seen) and len(slant) == np.sum(seen)
    np.testing.assert_allclose(
        slant.range - plots.range[seen],
        azacc.slant_range(ground[seen], 0.03, altitude) - ground[seen],
        atol=1e-9,
    )
    est = azacc.estimate_biases(slant, scene, leg_duration=300.0)
    assert est.converged and est.outliers.size <= 2
    assert np.all(np.abs(est.biases - BIASES) < 4.5 * est.std)  # P(false failure) < 3e-5
    n = 2 * (len(slant) - est.outliers.size)
    assert est.chi2 < scipy.stats.chi2.ppf(1 - 1e-5, n)
    # Read as ground ranges, the same plots do not fit: the gate throws away many good plots.
    naive = azacc.estimate_biases(dataclasses.replace(slant, altitude=None), scene, leg_duration=300.0)
    assert naive.outliers.size > 20 * max(est.outliers.size, 1)


def test_plot_files_carry_the_altitude(tmp_path):
    scene = azacc.scenarios.novosibirsk()
    plots, _ = _traffic(scene, jax.random.key(1))
    plots = dataclasses.replace(plots, altitude=np.full(len(plots), 7.5))
    back = azacc.read_plots(plots.to_csv(tmp_path / "p.csv"), scene.names)
    np.testing.assert_allclose(back.altitude, 7.5)
    np.testing.assert_allclose(back.range, plots.range, atol=1e-5)
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,radar,range_m,azimuth_deg,altitude_m\n0,A,1000,10,-5\n")
    with pytest.raises(azacc.PlotFileError, match=r"row 2: altitude_m must be ≥ 0"):
        azacc.read_plots(bad, scene.names)


@pytest.mark.slow
def test_cli_simulates_and_estimates_slant_plots(tmp_path, capsys):
    out = tmp_path / "p.csv"
    assert main(["simulate", "--flight-level", "300", "--aircraft", "4", "--out", str(out)]) == 0
    assert out.read_text().splitlines()[0].endswith(",altitude_m")
    capsys.readouterr()
    assert main(["estimate", str(out), "--json"]) == 0
    assert "biases" in capsys.readouterr().out
    assert main(["estimate", str(out), "--flight-level", "300"]) == 2
    assert "has an altitude_m column" in capsys.readouterr().err
