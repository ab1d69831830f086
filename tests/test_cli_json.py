"""Machine-readable output: every design command's --json, checked against the library."""

import json

import numpy as np
import pytest

import azacc
from azacc.cli import main

from .test_cli import FIVE
from .test_scenario import write


def test_optimise_zone_json_matches_the_library(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["optimise", "zone", "--json", "--starts", "4", "--criterion", "J_k=C"]) == 0
    out = json.loads(capsys.readouterr().out)
    scene = azacc.scenarios.novosibirsk()
    value = float(azacc.J_k(scene, np.asarray(out["point_km"]))[2])
    assert out["value_rad"] == pytest.approx(value, rel=1e-12)  # the reported value is honest
    assert out["value_deg"] == pytest.approx(np.degrees(value), rel=1e-12)
    assert len(out["starts"]) == 4 and all(s["reason"] for s in out["starts"])
    assert all((tmp_path / f).exists() for f in out["figures"])


def test_optimise_sites_and_sensitivities_json(tmp_path, capsys):
    path = write(tmp_path, FIVE, "five.toml")
    out_png = tmp_path / "sites.png"
    assert main(["optimise", "sites", "--scenario", str(path), "--json", "--out", str(out_png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["moved"]) == {"E"} and out["value_rad"] <= out["initial_value_rad"]
    assert main(["sensitivities", "--scenario", str(path), "--json"]) == 0
    sens = json.loads(capsys.readouterr().out)
    assert set(sens["per_radar"]) == {"A", "B", "C", "E"}
    best = sens["best_upgrade"]
    assert best["radar"] in sens["per_radar"] and best["decrease_percent"] > 0


def test_map_json_summary_and_the_best_point_seen_by_few(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["map", "--json", "--step", "5"]) == 0
    out = json.loads(capsys.readouterr().out)
    scene = azacc.scenarios.novosibirsk()
    x, y = np.arange(-100, 301.0, 5), np.arange(-100, 501.0, 5)
    grid = azacc.evaluate_grid(scene, x, y, per_radar=False)
    bx, by, best = grid.best()
    assert out["min"]["at_km"] == [bx, by] and out["min"]["value"] == pytest.approx(
        np.degrees(best), rel=1e-12
    )
    assert out["floor"] == pytest.approx(np.degrees(float(azacc.background(scene))), rel=1e-12)
    assert out["points"] == x.size * y.size and out["best_seen_by"] is None
    args = ["map", "--scenario", "west_siberia", "--flight-level", "300", "--step", "10"]
    assert main(args) == 0
    assert "the best point is seen by 2 of the 5 radars" in capsys.readouterr().out
    assert main([*args, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["best_seen_by"] == 2


def test_simulate_json_is_the_truth_file(tmp_path, capsys):
    out = tmp_path / "p.csv"
    assert main(["simulate", "--out", str(out), "--aircraft", "3", "--duration", "200", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    written = json.loads((tmp_path / "p.truth.json").read_text())
    assert {k: printed[k] for k in written} == written
    assert (
        printed["plots"]
        == sum(printed["plots_per_radar"].values())
        == len(azacc.read_plots(out, ["A", "B", "C", "D"]))
    )
