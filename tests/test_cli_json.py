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
