"""`azacc map`: the default map, a user scenario, and one clear line for every bad input."""

import re
import shutil
import subprocess
import sys

import matplotlib.image
import numpy as np
import pytest

import azacc
from azacc._scenario import read_scenario
from azacc.cli import main

from .test_scenario import two_radars


def _png_shape(path):
    return matplotlib.image.imread(path).shape


@pytest.mark.slow
def test_default_map_reproduces_the_paper_region(tmp_path):
    # The installed console script, in a fresh process, as a user runs it.
    exe = shutil.which("azacc") or pytest.fail("the azacc console script is not installed")
    run = subprocess.run([exe, "map"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    height, width, _ = _png_shape(tmp_path / "azacc_map.png")
    assert height > 500 and width > 500
    out = run.stdout
    assert "Novosibirsk: J over x -100..300 km, y -100..500 km, step 1 km (241,001 points" in out
    scene = azacc.scenarios.novosibirsk()
    x, y = np.arange(-100, 301.0), np.arange(-100, 501.0)
    grid = azacc.evaluate_grid(scene, x, y, per_radar=False)
    bx, by, best = grid.best()
    assert f"min J: {np.degrees(best):.4g} deg at ({bx:g}, {by:g}) km" in out
    assert f"max J: {np.degrees(grid.J[np.isfinite(grid.J)].max()):.4g} deg" in out
    assert f"background floor: {np.degrees(float(azacc.background(scene))):.4g} deg" in out
    assert "4 point(s) with J = inf" in out  # the grid passes exactly through the four radars


def test_user_scenario_j_k_units_and_saved_grid(tmp_path, capsys):
    path = tmp_path / "net.toml"
    path.write_text(
        two_radars() + '\n[[radar]]\nname = "C"\nx_km = 40.0\ny_km = 80.0\n'
        "sigma_range_m = 60.0\nsigma_azimuth_deg = 0.08\nn = 30\n"
    )
    out_png, out_grid = tmp_path / "m.png", tmp_path / "m.npz"
    code = main(
        [
            "map",
            "--scenario",
            str(path),
            "--criterion",
            "J_k=C",
            "--unit",
            "arcmin",
            "--region",
            "-50",
            "150",
            "-40",
            "120",
            "--step",
            "2.5",
            "--out",
            str(out_png),
            "--save-grid",
            str(out_grid),
        ]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "Test: J_k (radar C) over x -50..150 km, y -40..120 km, step 2.5 km (5,265 points" in out
    assert _png_shape(out_png)[0] > 300
    with np.load(out_grid) as f:
        assert f["J"].shape == (65, 81) and f["J_k"].shape == (65, 81, 3) and str(f["unit"]) == "arcmin"
        assert f["x_km"][0] == -50 and f["x_km"][-1] == 150 and f["y_km"][-1] == 120
        reported = float(re.search(r"min J_k \(radar C\): ([0-9.e+-]+) arcmin", out).group(1))
        assert reported == pytest.approx(f["J_k"][..., 2].min(), rel=1e-3)


def test_scenarios_lists_the_builtin(capsys):
    assert main(["scenarios"]) == 0
    assert capsys.readouterr().out.startswith("novosibirsk: 4 radars (A, B, C, D)")


BAD_FILES = {
    "missing key": (two_radars(sigma_range_m=None), "radar #2 ('B'): missing key 'sigma_range_m'"),
    "wrong type": (two_radars(n='"ten"'), "radar #2 ('B'): key 'n' must be a number > 0"),
    "non-positive sigma": (
        two_radars(sigma_azimuth_deg=-0.1),
        "key 'sigma_azimuth_deg' must be a number > 0",
    ),
    "duplicate name": (two_radars(name='"A"'), "duplicate radar name 'A'"),
    "not toml": ("[[radar]\n", "not valid TOML"),
}


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_scenario_file_one_line_exit_2(tmp_path, capsys, case):
    text, message = BAD_FILES[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["map", "--scenario", str(path), "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"azacc map: error: {path}") and message in err
    assert not (tmp_path / "x.png").exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--scenario", "/nonexistent/s.toml"], "no such scenario file"),
        (["--criterion", "J_k=Z"], "unknown radar 'Z'; the scenario has A, B, C, D"),
        (["--criterion", "K"], "--criterion must be J[:KIND], J_view[:KIND] or J_k[:KIND]=NAME"),
        (["--criterion", "J_view=A"], "--criterion must be J[:KIND], J_view[:KIND] or J_k[:KIND]=NAME"),
        (["--criterion", "J:range"], "kind 'range' is not among --biases"),
        (["--biases", "azimuth,speed"], "unknown bias kind 'speed'"),
        (["--region", "10", "0", "0", "10"], "xmin must be below xmax"),
        (["--step", "0"], "--step must be a positive number"),
        (["--step", "1000"], "leaves fewer than two grid lines"),
        (["--out", "map.jpg"], "--out must name a .png, .svg or .pdf file"),
        (["--save-grid", "g.csv"], "--save-grid must end in .npz or .nc"),
    ],
)
def test_bad_options_one_line_exit_2(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.chdir(tmp_path)
    assert main(["map", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


def test_degenerate_map_is_a_clear_error(tmp_path, capsys):
    # Two co-sited radars: seen from any point their range directions coincide, K is singular
    # everywhere and the two biases cannot be told apart.
    path = tmp_path / "cosited.toml"
    path.write_text(two_radars(x_km=0.0))
    code = main(["map", "--scenario", str(path), "--out", str(tmp_path / "l.png")])
    assert code == 2
    assert "infinite everywhere" in capsys.readouterr().err


def test_scenarios_listing_agrees_with_the_scenarios_built():
    for name, radars, description in azacc.scenarios.listing():
        built = azacc.scenarios.builtin(name)
        assert radars == built.scene.names and description == built.description


@pytest.mark.parametrize("args", [["--help"], ["--version"], ["scenarios"], ["map", "--help"]])
def test_commands_that_compute_nothing_never_import_jax(args):
    code = (
        "import sys\nfrom azacc.cli import main\ntry:\n    main(" + repr(args) + ")\n"
        "except SystemExit:\n    pass\nprint(sorted(m for m in sys.modules if m.split('.')[0] in ('jax', 'jaxlib')))"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip().splitlines()[-1] == "[]"


def test_a_reader_that_leaves_early_ends_the_command_quietly():
    """`azacc scenarios | head -0`: the pipe closes before the output is written. The command ends
    with the status of a process stopped by SIGPIPE (128 + 13) and writes no error or traceback."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "azacc.cli", "scenarios"], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    proc.stdout.close()  # before the interpreter has started: every write meets a closed pipe
    with proc.stderr:
        stderr = proc.stderr.read().decode()
    assert proc.wait() == 141, stderr
    assert stderr == ""


def test_module_entry_point_help():
    run = subprocess.run([sys.executable, "-m", "azacc.cli", "map", "--help"], capture_output=True, text=True)
    assert run.returncode == 0 and "--criterion" in run.stdout and "--save-grid" in run.stdout


FIVE = (
    two_radars() + '\n[[radar]]\nname = "C"\nx_km = 40.0\ny_km = 120.0\nsigma_range_m = 60.0\n'
    'sigma_azimuth_deg = 0.08\nn = 30\n\n[[radar]]\nname = "E"\nx_km = 61.0\ny_km = 41.0\n'
    "sigma_range_m = 70.0\nsigma_azimuth_deg = 0.08\nn = 30\n\n[study]\nbounds = [-50.0, 150.0, -50.0, 150.0]\n"
    'region = [20.0, 80.0, 30.0, 90.0]\nregion_step_km = 10.0\nmovable = ["E"]\nstarts = 8\n'
)


@pytest.mark.slow
def test_optimise_zone_writes_map_convergence_and_summary(tmp_path, capsys):
    out = tmp_path / "zone.png"
    assert (
        main(
            [
                "optimise",
                "zone",
                "--criterion",
                "J_k=C",
                "--bounds",
                "-100",
                "300",
                "-100",
                "500",
                "--starts",
                "9",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert _png_shape(out)[0] > 300 and _png_shape(tmp_path / "zone_convergence.png")[0] > 200
    best = azacc.optimise_zone(azacc.scenarios.novosibirsk(), (-100, 300, -100, 500), "C", starts=9)
    assert (
        f"best point: ({best.point[0]:.1f}, {best.point[1]:.1f}) km, J_k (radar C) = {np.degrees(best.value):.4g} deg"
        in text
    )
    assert "(9 starts, converged 9/9" in text


@pytest.mark.slow
def test_optimise_sites_from_the_study_table(tmp_path, capsys):
    path = tmp_path / "five.toml"
    path.write_text(FIVE)
    out = tmp_path / "sites.png"
    assert main(["optimise", "sites", "--scenario", str(path), "--out", str(out), "--unit", "arcmin"]) == 0
    text = capsys.readouterr().out
    assert "Test: sites for mean J over x 20..80 km, y 30..90 km (49 points); 8 starts" in text
    scenario = read_scenario(path)
    region = np.stack(np.meshgrid(np.arange(20, 81.0, 10), np.arange(30, 91.0, 10)), -1).reshape(-1, 2)
    result = azacc.optimise_sites(scenario.scene, "E", (-50, 150, -50, 150), region, starts=8)
    site = np.asarray(result.scene.positions)[3]
    assert f"({site[0]:.1f}, {site[1]:.1f})" in text
    assert re.search(r"mean J: [0-9.]+ arcmin -> [0-9.]+ arcmin \(-[0-9.]+ %\)", text)
    assert _png_shape(out)[0] > 300 and (tmp_path / "sites_convergence.png").exists()


def test_sensitivities_command(capsys):
    assert main(["sensitivities", "--region", "50", "250", "100", "400", "--region-step", "20"]) == 0
    text = capsys.readouterr().out
    assert "Novosibirsk: region x 50..250 km, y 100..400 km (176 points)" in text
    assert "Best single upgrade: halving σ_azimuth of radar B" in text


@pytest.mark.parametrize(
    "args, message",
    [
        (["optimise", "sites"], "nothing is movable"),
        (["optimise", "sites", "--movable", "Z"], "--movable: unknown radar 'Z'"),
        (
            ["optimise", "sites", "--movable", "D", "--region", "5", "5", "0", "10"],
            "--region must have xmin < xmax",
        ),
        (
            ["optimise", "sites", "--movable", "D", "--bounds", "300", "0", "0", "10"],
            "--bounds must have xmin < xmax",
        ),
        (["optimise", "zone", "--bounds", "0", "10", "10", "0"], "--bounds must have xmin < xmax"),
        (["optimise", "zone", "--criterion", "J_k=Q"], "unknown radar 'Q'"),
        (["optimise", "zone", "--criterion", "J_vue"], "--criterion must be J[:KIND], J_view[:KIND] or J_k"),
        (["optimise", "zone", "--flight-level", "-1"], "--flight-level must be ≥ 0"),
        (
            ["optimise", "sites", "--movable", "D", "--save-scenario", "s.txt"],
            "--save-scenario must name a .toml",
        ),
        (["optimise", "zone", "--starts", "0"], "--starts must be a whole number ≥ 1"),
        (["optimise", "sites", "--movable", "D", "--region-step", "-1"], "--region-step must be a positive"),
        (
            ["optimise", "sites", "--movable", "D", "--allowed-polygon", "0", "0", "1"],
            "--allowed-polygon takes its vertices as x y pairs",
        ),
        (
            ["optimise", "sites", "--movable", "D", "--allowed-polygon", "0", "0", "1", "1"],
            "--allowed-polygon: an allowed polygon needs at least three distinct",
        ),
        (
            ["optimise", "sites", "--movable", "D", "--min-separation", "-5"],
            "--min-separation: min_separation must be",
        ),
        (["optimise"], "say what to optimise"),
    ],
)
def test_bad_design_options_one_line_exit_2(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "Traceback" not in err


def test_bad_study_table_names_the_key(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(FIVE.replace("starts = 8", "starts = 0"))
    assert main(["optimise", "sites", "--scenario", str(path)]) == 2
    assert "[study]: key 'starts' must be an integer ≥ 1, got 0" in capsys.readouterr().err
    path.write_text(FIVE.replace('movable = ["E"]', 'movable = ["X"]'))
    assert main(["optimise", "sites", "--scenario", str(path)]) == 2
    assert "[study]: unknown radar 'X'" in capsys.readouterr().err


@pytest.mark.slow
def test_simulate_then_estimate_recovers_the_biases(tmp_path, capsys):
    import json

    plots = tmp_path / "plots.csv"
    assert (
        main(
            [
                "simulate",
                "--out",
                str(plots),
                "--seed",
                "3",
                "--aircraft",
                "4",
                "--duration",
                "300",
                "--bias",
                "A=0.1",
                "--bias",
                "C=-0.05",
                "--outliers",
                "0.01",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert re.search(r"Novosibirsk: [0-9,]+ plots of 4 aircraft over 300 s \(seed 3\)", text)
    truth = json.loads((tmp_path / "plots.truth.json").read_text())
    assert truth["biases_deg"]["A"] == pytest.approx(0.1) and truth["biases_deg"]["C"] == pytest.approx(-0.05)
    assert main(["estimate", str(plots), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result) == {
        "biases",
        "kinds",
        "chi2_per_dof",
        "outlier_rows",
        "duplicate_rows",
        "warnings",
        "skipped",
        "unestimated",
        "reference",
    } and set(result["biases"]) == {
        "A",
        "B",
        "C",
        "D",
    }
    assert result["kinds"] == ["azimuth"] and 0.8 < result["chi2_per_dof"] < 1.25
    assert result["reference"] is None  # a CSV file holds no ADS-B reports
    for name, b in result["biases"].items():
        assert set(b) == {"azimuth_deg", "azimuth_std_deg"}
        assert abs(b["azimuth_deg"] - truth["biases_deg"][name]) < 4.5 * b["azimuth_std_deg"]
    assert main(["estimate", str(plots)]) == 0
    table = capsys.readouterr().out
    assert "outliers rejected:" in table and "azimuth, deg" in table
    rejected = re.search(r"outliers rejected: (\d+)", table).group(1)
    assert int(rejected) >= len(truth["outlier_rows"])


BAD_PLOTS = {
    "unknown radar": (
        "time_s,radar,range_m,azimuth_deg\n0,A,1000,10\n1,Q,1000,10\n",
        "row 3: unknown radar 'Q'",
    ),
    "missing column": ("time_s,radar,range_m\n0,A,1000\n", "missing column 'azimuth_deg'"),
    "non-numeric": (
        "time_s,radar,range_m,azimuth_deg\nnoon,A,1000,10\n",
        "row 2: column 'time_s' is not a number: 'noon'",
    ),
    "NaN": ("time_s,radar,range_m,azimuth_deg\n0,A,NaN,10\n", "row 2: column 'range_m' must be finite"),
    "negative range": ("time_s,radar,range_m,azimuth_deg\n0,A,-1,10\n", "row 2: range_m must be ≥ 0"),
    "radar without plots": (
        "time_s,radar,range_m,azimuth_deg\n0,A,1000,10\n0,B,1000,10\n0,C,1000,10\n",
        "D: no plots",  # the estimator's report: A, B, C have too few plots, D none
    ),
}


@pytest.mark.parametrize("case", list(BAD_PLOTS))
def test_bad_plot_file_one_line_exit_2(tmp_path, capsys, case):
    text, message = BAD_PLOTS[case]
    path = tmp_path / "bad.csv"
    path.write_text(text)
    assert main(["estimate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"azacc estimate: error: {path}") and message in err


@pytest.mark.parametrize(
    "args, message",
    [
        (["simulate", "--aircraft", "0"], "--aircraft must be a whole number ≥ 1"),
        (["simulate", "--p-detect", "1.5"], "p_detect of radar 'A' must be a probability in (0, 1]"),
        (["simulate", "--bias", "Z=1"], "expected NAME=VALUE (deg) with NAME one of A, B, C, D"),
        (["simulate", "--bias", "A=big"], "'big' is not a number (deg, or with its unit"),
        (["simulate", "--out", "p.txt"], "--out must name a .csv file"),
        (["estimate", "nofile.csv"], "no such plot file"),
        (["estimate", "p.csv", "--gate", "2"], "--gate must lie in (0, 1)"),
        (["simulate", "--bias", "A=nan"], "the value must be a finite number (deg)"),
        (["estimate", "."], "is a directory, not a plot file"),
    ],
)
def test_bad_simulate_and_estimate_options(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
