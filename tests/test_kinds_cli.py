"""The registration model at the edges: scenario files ([[reference]], [study] biases) and the
command line (simulate every kind, estimate them, map one kind's criterion)."""

import json
from pathlib import Path

import numpy as np
import pytest

import azacc
from azacc._scenario import read_scenario
from azacc.cli import main

from .test_scenario import two_radars, write

NOVOSIBIRSK = azacc.scenarios.__path__[0] + "/novosibirsk.toml"


def _with_reference(tmp_path, extra="[[reference]]\nsigma_position_m = 30.0\nn = 60\n"):
    text = Path(NOVOSIBIRSK).read_text()
    return write(tmp_path, text + "\n" + extra, "ref.toml")


def test_reference_and_study_biases_from_the_file(tmp_path):
    scenario = read_scenario(_with_reference(tmp_path, "[[reference]]\nsigma_position_m = 30.0\nn = 60\n"))
    assert scenario.reference == azacc.Reference(0.03, 60.0) and scenario.biases == ("azimuth",)
    two = "[[reference]]\nsigma_position_m = 30.0\nn = 60\n[[reference]]\nsigma_position_m = 60.0\nn = 120\n"
    ref = read_scenario(_with_reference(tmp_path, two)).reference
    assert ref.weight() == pytest.approx(60 / 0.03**2 + 120 / 0.06**2)  # informations add
    text = two_radars() + '[study]\nbiases = ["azimuth", "range"]\n'
    assert read_scenario(write(tmp_path, text)).biases == ("azimuth", "range")
    rate = two_radars() + "[[reference]]\nsigma_position_m = 50.0\nrate_hz = 1.0\nwindow_s = 90.0\n"
    assert read_scenario(write(tmp_path, rate)).reference == azacc.Reference(0.05, 90.0)


@pytest.mark.parametrize(
    "extra, match",
    [
        ("[[reference]]\nn = 60\n", r"reference #1: missing key 'sigma_position_m'"),
        ("[[reference]]\nsigma_position_m = -1\nn = 6\n", r"key 'sigma_position_m' must be a number > 0"),
        ("[[reference]]\nsigma_position_m = 30\n", r"missing key 'n'"),
        ("[[reference]]\nsigma_position_m = 30\nn = 6\ncolour = 1\n", r"unknown key 'colour'"),
        ("[[reference]]\nsigma_position_m = 30\nrate_hz = 1\n", r"rate_hz needs window_s"),
        ('[study]\nbiases = ["azimuth", "tilt"]\n', r"key 'biases' must be a list of distinct bias kinds"),
        ('[study]\nbiases = ["range", "range"]\n', r"key 'biases' must be a list of distinct bias kinds"),
    ],
)
def test_bad_registration_keys_name_the_key(tmp_path, extra, match):
    with pytest.raises(azacc.ScenarioError, match=r"'reference' must be an array of tables"):
        read_scenario(write(tmp_path, "reference = 3\n" + two_radars()))
    path = write(tmp_path, two_radars() + extra)
    with pytest.raises(azacc.ScenarioError, match=match):
        read_scenario(path)


@pytest.mark.slow
def test_simulate_every_kind_then_estimate_them(tmp_path, capsys):
    plots = tmp_path / "plots.csv"
    args = ["simulate", "--out", str(plots), "--aircraft", "12", "--duration", "400", "--seed", "4"]
    args += ["--range-bias", "A=150", "--gain", "B=100", "--bias", "C=0.05", "--time-bias", "D=0.2"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "true range, m" in text and "true gain, ppm" in text and "true time, ms" in text
    truth = json.loads((tmp_path / "plots.truth.json").read_text())["biases"]
    assert truth["A"]["range_m"] == pytest.approx(150) and truth["B"]["gain_ppm"] == pytest.approx(100)
    assert truth["D"]["time_s"] == pytest.approx(0.2) and truth["C"]["azimuth_deg"] == pytest.approx(0.05)
    assert main(["estimate", str(plots), "--biases", "azimuth,range,gain", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["kinds"] == ["azimuth", "range", "gain"]
    for name, b in result["biases"].items():
        assert set(b) == {
            "azimuth_deg",
            "azimuth_std_deg",
            "range_m",
            "range_std_m",
            "gain_ppm",
            "gain_std_ppm",
        }
        # Radar D's 0.2 s time offset is left out of the model: a 46 m shift along track at most,
        # far below its plots' σ: still within 5σ.
        assert abs(b["azimuth_deg"] - truth[name]["azimuth_deg"]) < 5 * b["azimuth_std_deg"]
        assert abs(b["range_m"] - truth[name]["range_m"]) < 5 * b["range_std_m"]
        assert abs(b["gain_ppm"] - truth[name]["gain_ppm"]) < 5 * b["gain_std_ppm"]
    assert main(["estimate", str(plots), "--biases", "azimuth,range,gain"]) == 0
    table = capsys.readouterr().out
    assert "range, m" in table and "gain, ppm" in table


@pytest.mark.slow
def test_unidentifiable_estimate_is_one_line_exit_2(tmp_path, capsys):
    plots = tmp_path / "p.csv"
    assert main(["simulate", "--out", str(plots), "--aircraft", "3", "--duration", "200"]) == 0
    capsys.readouterr()
    assert main(["estimate", str(plots), "--biases", "azimuth,time"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "a common time offset" in err and "add a reference sensor" in err


@pytest.mark.slow
def test_map_of_a_range_criterion_with_a_reference(tmp_path, capsys):
    scenario = _with_reference(tmp_path)
    out = tmp_path / "range.png"
    grid = tmp_path / "range.npz"
    args = ["map", "--scenario", str(scenario), "--biases", "azimuth,range", "--criterion", "J:range"]
    assert main([*args, "--step", "5", "--out", str(out), "--save-grid", str(grid)]) == 0
    text = capsys.readouterr().out
    assert "J (range)" in text and " m at (" in text and "reference sensor: σ 30 m, 60 reports" in text
    saved = np.load(grid)
    assert str(saved["unit"]) == "m"
    scene = read_scenario(scenario).scene
    x, y = saved["x_km"], saved["y_km"]
    expect = azacc.J(
        scene,
        np.stack(np.meshgrid(x, y), -1),
        biases=("azimuth", "range"),
        kind="range",
        reference=azacc.Reference(0.03, 60),
    )
    np.testing.assert_allclose(saved["J"], 1e3 * np.asarray(expect), rtol=1e-10)
    # Without the reference, azimuth + range is a common translation at every point: a clear error.
    assert main([*args, "--no-reference", "--step", "20", "--out", str(out)]) == 2
    assert "common translation" in capsys.readouterr().err


@pytest.mark.slow
def test_time_criterion_needs_a_velocity(tmp_path, capsys):
    scenario = _with_reference(tmp_path)
    base = ["map", "--scenario", str(scenario), "--biases", "azimuth,time", "--step", "20"]
    assert main([*base, "--out", str(tmp_path / "t.png")]) == 2
    assert "velocity" in capsys.readouterr().err
    assert (
        main([*base, "--velocity", "0.2", "0", "--criterion", "J_k:time=A", "--out", str(tmp_path / "t.png")])
        == 0
    )
    assert "J_k (radar A, time)" in capsys.readouterr().out


def test_simulate_honours_the_scenarios_scans_and_coverage(tmp_path, capsys):
    scenario = azacc.scenarios.builtin("west_siberia")
    out = tmp_path / "ws.csv"
    args = ["simulate", "--scenario", "west_siberia", "--flight-level", "300", "--out", str(out)]
    assert main([*args, "--aircraft", "16", "--duration", "300"]) == 0
    capsys.readouterr()
    truth = json.loads((tmp_path / "ws.truth.json").read_text())
    np.testing.assert_array_equal(list(truth["scan_period_s"].values()), scenario.sensors.scan_period)
    plots = azacc.read_plots(out, scenario.scene.names)
    scene = scenario.scene
    ground = plots.ground_ranges(np.asarray(scene.height))
    altitude = 300 * 100 * 0.3048 / 1000
    limit = np.minimum(np.asarray(scene.max_range), np.asarray(azacc.horizon_range(scene, altitude)))
    # Measured (noisy) ranges: within the radar's coverage up to a few σ.
    assert np.all(ground <= limit[plots.radar] + 1.0)
    assert np.all(ground >= np.asarray(scene.min_range)[plots.radar] - 1.0)
    period = np.asarray(scenario.sensors.scan_period)
    for k in range(scene.num_radars):
        for a in np.unique(plots.aircraft):
            t = np.sort(plots.time[(plots.radar == k) & (plots.aircraft == a)])
            if t.size > 1:  # one aircraft's detections by one radar: a whole number of scans apart
                scans = np.diff(t) / period[k]
                assert np.all(np.abs(scans - np.round(scans)) < 0.05) and np.all(np.round(scans) >= 1)


# --- the design commands ask about every kind (the typed question at the edge) --------------------


@pytest.mark.slow
def test_optimise_zone_for_range_biases_with_a_reference(tmp_path, capsys):
    """`optimise zone --biases azimuth,range --criterion J:range` with the scenario's reference
    sensor: the CLI's value is the library's, in m and in km, and names its kind; without the
    reference the same question has no zone (one zone cannot separate range from the track)."""
    scenario = _with_reference(tmp_path)
    args = [
        "optimise",
        "zone",
        "--scenario",
        str(scenario),
        "--biases",
        "azimuth,range",
        "--criterion",
        "J:range",
    ]
    args += ["--starts", "4", "--max-steps", "60", "--json", "--out", str(tmp_path / "z.png")]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    s = read_scenario(scenario)
    assert (
        out["kind"] == "range" and out["biases"] == ["azimuth", "range"] and out["criterion"] == "J (range)"
    )
    assert out["value_m"] == pytest.approx(1000 * out["value_km"]) and out["floor_rad"] is None
    point = np.array(out["point_km"])
    value = azacc.J(
        s.scene,
        point[None],
        registration=azacc.Registration(("azimuth", "range"), reference=s.reference),
        kind="range",
    )[0]
    assert out["value_km"] == pytest.approx(float(value), rel=1e-9)
    assert (
        main([*args[:-5], "--no-reference", "--starts", "2", "--json", "--out", str(tmp_path / "y.png")]) == 1
    )
    assert json.loads(capsys.readouterr().out)["message"]


def test_sensitivities_of_the_gain_biases(capsys):
    """`sensitivities --biases gain` prints the gain criterion in ppm and its JSON keys in the
    library's unit (ratio), equal to the library's `sensitivities`."""
    region_box = (10.0, 200.0, 10.0, 300.0)
    args = ["sensitivities", "--biases", "gain", "--region", *map(str, region_box), "--region-step", "20"]
    assert main([*args, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    scene = azacc.scenarios.builtin("novosibirsk").scene
    xs, ys = np.arange(10.0, 200.0 + 1e-9, 20.0), np.arange(10.0, 300.0 + 1e-9, 20.0)
    region = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    result = azacc.sensitivities(scene, region, registration=azacc.Registration(("gain",)))
    assert out["kind"] == "gain" and out["value_ratio"] == pytest.approx(float(result.value), rel=1e-9)
    assert out["value_ppm"] == pytest.approx(1e6 * float(result.value), rel=1e-9)
    assert out["per_radar"]["A"]["double_n_ratio"] == pytest.approx(float(result.double_n[0]), rel=1e-9)
    assert main(args) == 0
    assert "mean J of the gain biases" in capsys.readouterr().out


def test_design_commands_refuse_a_kind_not_estimated_and_time_without_velocity(capsys):
    assert main(["optimise", "zone", "--criterion", "J:range"]) == 2
    assert "kind 'range' is not among --biases (azimuth)" in capsys.readouterr().err
    assert main(["sensitivities", "--biases", "azimuth,time", "--region", "10", "200", "10", "300"]) == 2
    assert "needs the aircraft's velocity" in capsys.readouterr().err
