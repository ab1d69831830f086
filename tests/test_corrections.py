"""What registration hands on: the corrections file, and a result that renders itself."""

import json

import numpy as np
import pytest

import azacc
from azacc.cli import main


@pytest.mark.slow
def test_corrections_file_carries_every_bias_with_its_sigma_unit_and_sac_sic(tmp_path, capsys):
    plots, corrections = tmp_path / "p.csv", tmp_path / "c.json"
    scenario = "west_siberia"
    simulate = [
        "simulate",
        "--scenario",
        scenario,
        "--out",
        str(plots),
        "--aircraft",
        "6",
        "--duration",
        "300",
    ]
    assert main(simulate) == 0
    capsys.readouterr()
    args = ["estimate", str(plots), "--scenario", scenario, "--biases", "azimuth,range"]
    assert main([*args, "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert main([*args, "--corrections", str(corrections)]) == 0
    doc = json.loads(corrections.read_text())
    assert doc["format"] == "azacc bias corrections" and doc["kinds"] == ["azimuth", "range"]
    built = azacc.scenarios.builtin(scenario)
    assert set(doc["radars"]) | set(doc["unestimated"]) == set(built.scene.names)
    for name in doc["radars"]:
        k = built.scene.index(name)
        entry = doc["radars"][name]
        assert (entry["sac"], entry["sic"]) == built.sac_sic[k]
        assert entry["azimuth"]["unit"] == "deg" and entry["range"]["unit"] == "m"
        assert entry["azimuth"]["bias"] == pytest.approx(printed["biases"][name]["azimuth_deg"], rel=1e-12)
        assert entry["range"]["std"] == pytest.approx(printed["biases"][name]["range_std_m"], rel=1e-12)
        assert entry["plots"] > 0
    assert doc["chi2_per_dof"] == pytest.approx(printed["chi2_per_dof"])
    t0, t1 = doc["time_span_s"]
    assert 0 <= t0 < t1 <= 300


def test_corrections_must_be_json_and_are_checked_before_the_work(tmp_path, capsys):
    assert main(["estimate", str(tmp_path / "none.csv"), "--corrections", str(tmp_path / "c.txt")]) == 2
    assert "--corrections must name a .json file" in capsys.readouterr().err


def test_an_estimate_renders_itself_without_array_dumps():
    scene = azacc.scenarios.novosibirsk()
    import jax

    tracks = [azacc.Track.straight([50.0 + 30 * i, 100.0], [0.2, 0.1 * i], 300.0) for i in range(4)]
    plots, _ = azacc.simulate(jax.random.key(1), scene, tracks, np.radians([0.1, -0.05, 0.08, 0.02]))
    est = azacc.estimate_biases(plots, scene)
    d = est.as_dict()
    assert set(d["radars"]) == {"A", "B", "C", "D"}
    assert d["radars"]["A"]["azimuth"]["bias"] == pytest.approx(np.degrees(est.value("azimuth")[0]))
    assert sum(r["plots"] for r in d["radars"].values()) == len(plots) - d["outliers"]
    text = repr(est)
    assert text.startswith("BiasEstimate(A: azimuth") and "[" not in text and len(text) < 400
    json.dumps(d)  # JSON-ready as it is
