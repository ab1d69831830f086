"""The results behind `azacc simulate`, `estimate` and `correct` speak for themselves: their text
summaries and JSON, asserted value by value (the commands only print them)."""

import json
import math

import jax.random as jr
import numpy as np
import pytest

import azacc
from azacc._engine.biases import KINDS
from azacc._engine.sensors import Scans
from azacc._estimation.corrections import Corrections
from azacc._estimation.estimate import BiasEstimate, ChunkReport, ReferenceFit
from azacc._estimation.plots import Plots
from azacc._estimation.simulate import (
    AZIMUTH_BIAS_SPREAD,
    RandomTraffic,
    check_nacp,
    draw_biases,
    simulate,
    simulate_traffic,
    simulation_scans,
)
from azacc.io.correct import CorrectedRecording


@pytest.fixture
def scene():
    return azacc.scenarios.novosibirsk()


def test_draw_biases_fixes_what_is_given_and_draws_the_other_azimuths(scene):
    key = jr.key(5)
    values = draw_biases(key, 4, {"azimuth": {1: 0.002}, "range": {3: 0.03}})
    drawn = AZIMUTH_BIAS_SPREAD * np.asarray(jr.normal(key, (4,)))
    assert set(values) == set(KINDS)
    np.testing.assert_array_equal(values["azimuth"][[0, 2, 3]], drawn[[0, 2, 3]])
    assert values["azimuth"][1] == 0.002
    np.testing.assert_array_equal(values["range"], [0, 0, 0, 0.03])
    assert not values["gain"].any() and not values["time"].any()
    assert AZIMUTH_BIAS_SPREAD == pytest.approx(math.radians(0.1), rel=1e-15)


def test_simulation_scans_defaults_overrides_and_phases(scene):
    default = simulation_scans(scene)
    np.testing.assert_array_equal(default.scan_period, 5.0)
    np.testing.assert_array_equal(default.p_detect, 0.9)
    np.testing.assert_allclose(default.phase, [0, 1.25, 2.5, 3.75])  # spread over one period
    base = Scans.make(scene, scan_period=[4.0, 6.0, 10.0, 12.0], phase=[0.5, 1, 2, 3], p_detect=0.8)
    kept = simulation_scans(scene, base, p_detect=0.95)
    np.testing.assert_array_equal(kept.scan_period, base.scan_period)
    np.testing.assert_array_equal(kept.phase, base.phase)
    np.testing.assert_array_equal(kept.p_detect, 0.95)
    respread = simulation_scans(scene, base, scan_period=8.0)
    np.testing.assert_allclose(respread.phase, [0, 2, 4, 6])
    np.testing.assert_array_equal(respread.p_detect, 0.8)
    with pytest.raises(ValueError, match="p_detect of radar 'A' must be a probability in"):
        simulation_scans(scene, p_detect=1.5)


def test_random_traffic_flies_straight_from_the_box_at_its_speed():
    traffic = RandomTraffic(7, (10.0, 20.0, -5.0, 5.0), 0.25, 300.0)
    tracks = traffic.tracks(jr.key(2))
    assert len(tracks) == 7
    for track in tracks:
        start, end = track.position(np.array([0.0, 300.0]))
        assert 10 <= start[0] <= 20 and -5 <= start[1] <= 5
        assert np.hypot(*(end - start)) == pytest.approx(0.25 * 300, rel=1e-12)
        assert (track.start, track.end) == (0.0, 300.0)
    with pytest.raises(ValueError, match=r"simulating about 7,000,000,000 plots .* fewer aircraft"):
        big = RandomTraffic(10**9, (0, 1, 0, 1), 0.2, 5.0)
        big.check_memory(7, Scans.make(azacc.scenarios.novosibirsk(), scan_period=5.0), "fewer aircraft")


def test_check_nacp_names_the_allowed_range():
    for nacp in (8, 11):
        check_nacp(nacp)
    with pytest.raises(ValueError, match="--adsb must be a NACp from 8 to 11, got 7"):
        check_nacp(7, "--adsb")


def test_traffic_simulation_is_simulate_with_its_keys_and_renders_its_truth(scene):
    key = jr.key(3)
    traffic = RandomTraffic(3, (0.0, 100.0, 100.0, 200.0), 0.23, 200.0, start=1000.0)
    sensors = simulation_scans(scene)
    given = {"azimuth": {0: math.radians(0.05)}, "range": {1: 0.03}}
    sim = simulate_traffic(key, scene, traffic, sensors, true_biases=given, outlier_probability=0.05)
    # The same plots as `simulate` with the keys it documents, stamped from `start`.
    k_bias, k_tracks, k_sim = jr.split(key, 3)
    values = draw_biases(k_bias, 4, given)
    plots, truth = simulate(k_sim, scene, traffic.tracks(k_tracks), values, sensors, outlier_probability=0.05)
    np.testing.assert_array_equal(sim.plots.time, plots.time + 1000.0)
    np.testing.assert_array_equal(sim.plots.range, plots.range)
    np.testing.assert_array_equal(sim.truth.outlier, truth.outlier)
    assert sim.reports is None

    doc = sim.truth_document(9, [2, 5])
    assert list(doc) == ["seed", "biases_deg", "biases", "scan_period_s", "outlier_rows", "adsb", "tracks"]
    assert doc["seed"] == 9 and doc["outlier_rows"] == [2, 5] and doc["adsb"] is None
    assert doc["biases_deg"]["A"] == pytest.approx(0.05, rel=1e-12)
    assert doc["biases"]["B"]["range_m"] == pytest.approx(30.0, rel=1e-12)
    assert doc["biases"]["C"] == {
        "azimuth_deg": pytest.approx(math.degrees(values["azimuth"][2])),
        "range_m": 0.0,
        "gain_ppm": 0.0,
        "time_s": 0.0,
    }
    assert doc["scan_period_s"] == dict.fromkeys("ABCD", 5.0)
    assert [t["aircraft"] for t in doc["tracks"]] == ["1", "2", "3"]
    assert doc["tracks"][0]["times_s"] == [1000.0, 1200.0]

    per_radar = np.bincount(plots.radar, minlength=4)
    counts = sim.counts()
    assert counts == {"plots": len(plots), "plots_per_radar": dict(zip("ABCD", map(int, per_radar)))}

    lines = sim.summary("novosibirsk", 9).splitlines()
    assert lines[0] == f"novosibirsk: {len(plots):,} plots of 3 aircraft over 200 s (seed 9)"
    assert lines[1].split() == [
        "radar",
        "plots",
        "scan,",
        "s",
        "true",
        "azimuth,",
        "deg",
        "true",
        "range,",
        "m",
    ]
    assert lines[2].split() == ["A", str(per_radar[0]), "5", f"{0.05:+.4f}", "+0.0000"]
    assert lines[3].split()[-1] == "+30.0000"
    assert lines[6] == f"  {int(truth.outlier.sum())} gross outliers"
    assert len(lines) == 7


def test_traffic_simulation_with_adsb_reports(scene):
    scenario = azacc.scenarios.builtin("west_siberia")
    traffic = RandomTraffic(2, (0.0, 100.0, 0.0, 100.0), 0.23, 100.0)
    sensors = simulation_scans(scenario.scene, scenario.sensors)
    sim = simulate_traffic(
        jr.key(0),
        scenario.scene,
        traffic,
        sensors,
        altitude=9.0,
        sites=scenario.sites,
        nacp=10,
        adsb_source=(1, 2),
    )
    reports = azacc.simulate_reports(
        jr.fold_in(jr.key(0), 21),
        traffic.tracks(jr.split(jr.key(0), 3)[1]),
        sigma=float(azacc._estimation.reports.sigma_from_nacp(10)),
        altitude=9.0,
        sites=scenario.sites,
    )
    np.testing.assert_array_equal(sim.reports.position, reports.position)
    assert sim.truth_document(0, [])["adsb"] == {"reports": len(reports), "nacp": 10, "sac_sic": [1, 2]}
    last = sim.summary("west_siberia", 0).splitlines()[-1]
    assert last == f"  {len(reports):,} ADS-B reports (CAT021, NACp 10, SAC/SIC 1/2)"
    with pytest.raises(ValueError, match="nacp must be a NACp from 8 to 11, got 12"):
        simulate_traffic(jr.key(0), scenario.scene, traffic, sensors, nacp=12)


def _estimate(**extra) -> BiasEstimate:
    """A hand-made estimate of two radars' azimuth and range biases (no fit needed)."""
    biases = np.array([math.radians(0.05), math.radians(-0.02), 0.012, -0.004])  # rad, rad, km, km
    std = np.array([math.radians(0.001), math.radians(0.002), 0.0005, 0.0011])
    fields = dict(
        names=("A", "B"),
        biases=biases,
        covariance=np.diag(std**2),
        std=std,
        legs=np.zeros((3, 4)),
        leg_t_ref=np.zeros(3),
        leg_aircraft=np.array([0, 0, 1]),
        plot_leg=np.array([0, 0, 1, -1, 2, 2, 1]),
        residuals=np.zeros((7, 2)),
        outliers=np.array([1, 5]),
        rms_range=np.array([1.02, 0.97]),
        rms_azimuth=np.array([0.99, 1.1]),
        chi2=24.68,
        dof=20,
        converged=True,
        steps=7,
        rounds=2,
        kinds=("azimuth", "range"),
        warnings=("σ's look too small",),
        skipped={"1 tracks too brief for a leg": np.array([3])},
        unestimated={"C": "no plots"},
    )
    return BiasEstimate(**{**fields, **extra})


def _plots(row=None, duplicates=None) -> Plots:
    return Plots(
        np.arange(7.0),
        np.array([0, 1, 0, 1, 0, 1, 1]),
        np.full(7, 50.0),
        np.zeros(7),
        np.array([0, 0, 1, 1, 2, 2, 1]),
        ("A", "B"),
        ("x", "y", "z"),
        row=row,
        duplicates=duplicates,
    )


def test_bias_estimate_summary_dict_is_in_the_file_units():
    d = _estimate().summary_dict()
    assert list(d) == ["biases", "kinds", "chi2_per_dof", "warnings", "skipped", "unestimated", "reference"]
    assert d["biases"]["A"] == {
        "azimuth_deg": pytest.approx(0.05),
        "azimuth_std_deg": pytest.approx(0.001),
        "range_m": pytest.approx(12.0),
        "range_std_m": pytest.approx(0.5),
    }
    assert d["biases"]["B"]["range_m"] == pytest.approx(-4.0)
    assert d["chi2_per_dof"] == pytest.approx(1.234)
    assert d["skipped"] == {"1 tracks too brief for a leg": 1} and d["unestimated"] == {"C": "no plots"}
    assert d["reference"] is None and d["kinds"] == ["azimuth", "range"]


def test_bias_estimate_text_table_fit_and_summary():
    est = _estimate()
    table = est.table([4, 2]).splitlines()
    assert table[0].split() == [
        "radar",
        "azimuth,",
        "deg",
        "±",
        "1σ",
        "range,",
        "m",
        "±",
        "1σ",
        "plots",
        "RMS",
        "range",
        "RMS",
        "azimuth",
    ]
    # Values to the σ's precision (`value_and_sigma`), signed.
    assert table[1].split() == ["A", "+0.0500", "0.0010", "+12.00", "0.50", "4", "1.02", "0.99"]
    assert table[2].split() == ["B", "-0.0200", "0.0020", "-4.0", "1.1", "2", "0.97", "1.10"]
    assert table[3:] == [
        "  C       not estimated: no plots",
        "  skipped: 1 tracks too brief for a leg: 1 plots",
    ]
    fit = est.fit_summary().splitlines()
    assert fit[0] == "  warning: σ's look too small"
    assert fit[1].startswith("  χ²/dof = 1.234 (RMS columns") and fit[1].endswith(
        "converged in 7 steps, 2 round(s)"
    )

    plots = _plots(row=np.arange(10, 17), duplicates=np.array([30, 31]))
    np.testing.assert_array_equal(est.outlier_rows(plots), [11, 15])
    np.testing.assert_array_equal(est.outlier_rows(_plots()), [1, 5])
    lines = est.summary("net", plots, "records at bytes").splitlines()
    # Used: the plots on a leg (6 of 7), of aircraft x, y, z; A fitted 3 of them and B 3.
    assert lines[0] == "net: biases from 6 plots of 3 aircraft (3 straight legs)"
    assert lines[2].split()[5] == "3" and lines[3].split()[5] == "3"
    assert "  outliers rejected: 2 (records at bytes 11, 15)" in lines
    assert "  exact duplicate plots dropped: 2 (records at bytes 30, 31)" in lines
    assert lines[-1] == fit[1]


def test_chunk_reports_and_the_archive_summary():
    informative = ChunkReport(
        "a.csv", 120, 100, np.arange(12), np.array([[0.6, 0.7], [0.5, 1.0]]), np.array([60, 40])
    )
    idle = ChunkReport(
        "b.csv", 30, 20, np.zeros(0, int), np.array([[1e-9, -1e-12], [0.0, 0.0]]), np.array([20, 0])
    )
    assert informative.as_dict(("A", "B"), ("azimuth", "range")) == {
        "file": "a.csv",
        "plots": 120,
        "used": 100,
        "outlier_rows": list(range(12)),
        "informative": True,
        "share": {"azimuth": {"A": 0.6, "B": 0.7}, "range": {"A": 0.5, "B": 1.0}},
    }
    assert idle.as_dict(("A", "B"), ("azimuth", "range"))["share"]["azimuth"]["B"] == 0.0  # rounding below 0
    assert (
        informative.summary()
        == "a.csv: 120 plots, 100 fitted, 12 outliers (rows 0, 1, 2, 3, 4, 5, 6, 7, 8, 9 …)"
    )
    assert idle.summary() == (
        "b.csv: 30 plots, 20 fitted, 0 outliers; adds no bias information (its legs absorb it: one radar "
        "alone saw each)"
    )
    lines = _estimate(chunks=(informative, idle)).archive_summary("net", 2).splitlines()
    assert (
        lines[0]
        == "net: biases from 100 plots in 1 of 2 files (3 straight legs); 20 plots of 1 file fit only their own legs"
    )
    assert lines[1].split()[0] == "radar" and lines[2].split()[5] == "60" and lines[3].split()[5] == "40"
    assert lines[6:8] == [f"  {informative.summary()}", f"  {idle.summary()}"]


def test_reference_fit_summary():
    ref = ReferenceFit(1200, 1100, 80, np.arange(20), np.array([1.04, 0.96]))
    assert ref.summary() == (
        "ADS-B reference: 1,100 of 1,200 reports fitted, 20 rejected, 80 outside every radar track; "
        "RMS normalised residual 1.04 east, 0.96 north (≈ 1 when the σ's from NACp are right)"
    )
    assert _estimate(reference=ref).fit_summary().splitlines()[0] == f"  {ref.summary()}"


def test_corrected_recording_accounts_for_every_radar():
    corrections = Corrections(("A", "B"), ((7, 1), None), {"azimuth": np.array([0.001, 0.0])})
    done = CorrectedRecording(
        corrections, {(7, 1): 1200, (9, 9): 30}, "pcap", {"fragmented": 2, "cut_short_at_byte": 4096}
    )
    assert done.radars() == [
        {"sac": 7, "sic": 1, "radar": "A", "records": 1200, "corrected": True},
        {"sac": 9, "sic": 9, "radar": None, "records": 30, "corrected": False},
    ]
    assert done.as_dict("in/x.pcap", "y.pcap") == {
        "recording": "in/x.pcap",
        "out": "y.pcap",
        "radars": done.radars(),
        "capture": {"fragmented": 2, "cut_short_at_byte": 4096},
    }
    assert done.summary("in/x.pcap", "y.pcap").splitlines() == [
        "x.pcap → y.pcap: pcap capture",
        "  7/1 (A): 1,200 plot records (each path's copy counted) corrected",
        "  9/9: 30 plot records (each path's copy counted) left as they were (not in the corrections file)",
        "  2 datagrams reassembled from IP fragments left as they were",
        "  the capture is cut short at byte 4,096: what follows is copied as it was",
        "  biases removed: azimuth",
    ]
    raw = CorrectedRecording(Corrections(("A",), ((7, 1),), {}), {(7, 1): 5})
    assert raw.summary("x.ast", "y.ast").splitlines() == [
        "x.ast → y.ast: ASTERIX datablocks",
        "  7/1 (A): 5 plot records corrected",
        "  biases removed: none (every bias is 0)",
    ]
    with pytest.raises(ValueError, match=r"^no radar gives its sac and sic"):
        Corrections(("A",), (None,), {}).sources()


def test_corrections_from_document_names_the_radar_and_key(tmp_path):
    doc = {
        "format": "azacc bias corrections",
        "version": 1,
        "radars": {
            "A": {
                "sac": 7,
                "sic": 1,
                "azimuth": {"bias": 0.05, "unit": "deg"},
                "range": {"bias": 12.0, "unit": "m"},
            },
            "B": {},
        },
    }
    read = Corrections.from_document(doc, "c.json")
    assert read.names == ("A", "B") and read.sac_sic == ((7, 1), None)
    np.testing.assert_allclose(read.biases["azimuth"], [math.radians(0.05), 0.0])
    np.testing.assert_allclose(read.biases["range"], [0.012, 0.0])
    assert set(read.biases) == {"azimuth", "range"}
    bad = {**doc, "radars": {"A": {"sac": 300, "azimuth": {"bias": "x"}}}}
    with pytest.raises(ValueError, match=r"c.json: radar 'A': \"sac\" and \"sic\" must both be integers"):
        Corrections.from_document(bad, "c.json")
    with pytest.raises(ValueError, match=r"radar 'A': \"azimuth\" bias 90 deg is beyond any radar's"):
        Corrections.from_document({**doc, "radars": {"A": {"azimuth": {"bias": 90, "unit": "deg"}}}})
    with pytest.raises(ValueError, match="corrections version 2; this azacc reads 1"):
        Corrections.from_document({**doc, "version": 2})
    with pytest.raises(ValueError, match="two radars share a SAC/SIC"):
        Corrections.from_document({**doc, "radars": {"A": {"sac": 1, "sic": 1}, "B": {"sac": 1, "sic": 1}}})


def test_simulate_adsb_on_the_command_line(tmp_path, capsys):
    """`azacc simulate --adsb`: the reports in the capture's truth, their line in the summary, and
    the option's checks (the NACp range, a format that carries CAT021)."""
    from azacc.cli import main

    out = tmp_path / "w.pcap"
    args = [
        "simulate",
        "--scenario",
        "west_siberia",
        "--out",
        str(out),
        "--aircraft",
        "2",
        "--duration",
        "100",
    ]
    assert main([*args, "--flight-level", "300", "--adsb", "9", "--adsb-source", "3/4", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    truth = json.loads(out.with_suffix(".truth.json").read_text())
    assert (
        printed["adsb"] == truth["adsb"] and truth["adsb"]["nacp"] == 9 and truth["adsb"]["sac_sic"] == [3, 4]
    )
    assert truth["adsb"]["reports"] > 100  # two aircraft, about a report a second each
    assert printed["plots_file"] == str(out) and printed["plots"] == sum(printed["plots_per_radar"].values())
    assert main([*args, "--flight-level", "300", "--adsb", "9"]) == 0
    text = capsys.readouterr().out.splitlines()
    assert text[-2].startswith("  ") and text[-2].endswith("ADS-B reports (CAT021, NACp 9, SAC/SIC 0/200)")
    assert text[-1] == f"  plots written to {out}, truth to {out.with_suffix('.truth.json')}"
    assert main([*args, "--adsb", "12"]) == 2
    assert "--adsb must be a NACp from 8 to 11, got 12" in capsys.readouterr().err
    assert (
        main(["simulate", "--scenario", "west_siberia", "--out", str(tmp_path / "w.csv"), "--adsb", "9"]) == 2
    )
    assert "give --format asterix or pcap" in capsys.readouterr().err
