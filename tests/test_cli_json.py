"""Machine-readable output: every design command's --json, checked against the library."""

import json

import numpy as np
import pytest

import azacc
from azacc.cli import main

from .test_cli import FIVE
from .test_scenario import write


@pytest.mark.slow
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


@pytest.mark.slow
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
    assert out["in_view"] is False and out["min"]["at_lat_lon"] is None


WEST = ["--scenario", "west_siberia", "--flight-level", "300"]


def _west():
    scenario = azacc.scenarios.builtin("west_siberia")
    return scenario, scenario.scene, 300 * 100 * 0.3048 / 1000


def test_map_honest_by_default_and_j_view_says_who_sees_the_best_point(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    scenario, scene, altitude = _west()
    x, y = np.arange(-250, 351.0, 10), np.arange(-250, 451.0, 10)
    args = ["map", *WEST, "--step", "10"]
    for extra, in_view, seen in (([], False, 5), (["--criterion", "J_view"], True, 2)):
        assert main([*args, *extra]) == 0
        text = capsys.readouterr().out
        assert main([*args, *extra, "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        grid = azacc.evaluate_grid(scene, x, y, altitude=altitude, in_view=in_view)
        bx, by, best = grid.best()
        assert out["in_view"] is in_view and out["min"]["at_km"] == [bx, by]
        assert out["min"]["value"] == pytest.approx(np.degrees(best), rel=1e-12)
        assert out["best_seen_by"] == seen and out["criterion"] == ("J_view" if in_view else "J")
        lat, lon = scenario.plane.to_geodetic(np.array([bx, by]))
        np.testing.assert_allclose(out["min"]["at_lat_lon"], [lat, lon], rtol=1e-12)
        assert f"{float(lat):.4f}° N {float(lon):.4f}° E" in text
        # The summary says when the best point is seen by fewer radars than the scene has.
        assert ("best point seen by 2 of 5 radars" in text) is in_view
        # The honest J beats no floor: its min lies above the all-radar floor, J_view's below it.
        assert (out["min"]["value"] >= out["floor"]) is not in_view


def test_map_honest_infinite_everywhere_suggests_j_view_or_a_campaign(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["map", *WEST, "--step", "10", "--region", "150", "350", "-250", "450"]) == 2
    err = capsys.readouterr().err
    assert "no point of this map is seen by all 5 radars" in err
    assert "--criterion J_view" in err and "azacc optimise zones --count N" in err


@pytest.mark.slow
def test_optimise_zone_honest_on_a_coverage_network(tmp_path, capsys, monkeypatch):
    from azacc._design.siting import visible_counts

    monkeypatch.chdir(tmp_path)
    scenario, scene, altitude = _west()
    assert main(["optimise", "zone", *WEST, "--starts", "4", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    point = np.asarray(out["point_km"])
    assert out["seen_by"] == out["radars"] == 5 == int(visible_counts(scene, point, altitude))
    assert out["value_rad"] == pytest.approx(float(azacc.J(scene, point, altitude=altitude)), rel=1e-12)
    assert out["value_rad"] >= out["floor_rad"] and out["message"] == ""
    np.testing.assert_allclose(out["point_lat_lon"], scenario.plane.to_geodetic(point), rtol=1e-12)
    assert main(["optimise", "zone", *WEST, "--starts", "4", "--json", "--criterion", "J_view"]) == 0
    view = json.loads(capsys.readouterr().out)
    assert view["in_view"] and view["seen_by"] < 5 and view["value_rad"] < view["floor_rad"]
    box = ["--bounds", "150", "350", "-250", "450"]
    assert main(["optimise", "zone", *WEST, *box, "--starts", "2"]) == 1
    text = capsys.readouterr().out
    assert "no point of the box is seen by all 5 radars: a campaign needs several zones" in text
    assert "--criterion J_view" in text


@pytest.mark.slow
def test_optimise_sites_save_scenario_round_trip(tmp_path, capsys):
    scenario, scene, altitude = _west()
    saved = tmp_path / "moved.toml"
    region = ["--region", "30", "100", "30", "100", "--region-step", "35"]
    args = ["optimise", "sites", *WEST, "--movable", "TOM", *region, "--starts", "4"]
    assert main([*args, "--json", "--out", str(tmp_path / "s.png"), "--save-scenario", str(saved)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scenario_file"] == str(saved) and out["message"] == "" and np.isfinite(out["value_rad"])
    back = azacc.read_scenario(saved)
    k = scene.index("TOM")
    to = np.asarray(out["moved"]["TOM"]["to_km"])
    np.testing.assert_allclose(np.asarray(back.scene.positions)[k], to, atol=1e-9)
    others = [i for i in range(scene.num_radars) if i != k]
    np.testing.assert_allclose(
        np.asarray(back.scene.positions)[others], np.asarray(scene.positions)[others], atol=1e-9
    )
    np.testing.assert_allclose(out["moved"]["TOM"]["to_lat_lon"], scenario.plane.to_geodetic(to), rtol=1e-12)
    assert back.plane == scenario.plane and back.scans is not None
    # The value it reports is the honest mean J of the saved scenario over the region.
    grid = np.stack(np.meshgrid([30.0, 65.0, 100.0], [30.0, 65.0, 100.0]), -1).reshape(-1, 2)
    value = float(azacc.region_objective(back.scene, grid, altitude=altitude))
    assert out["value_rad"] == pytest.approx(value, rel=1e-9)
    assert main([*args, "--out", str(tmp_path / "t.png"), "--save-scenario", str(tmp_path / "x.txt")]) == 2
    assert "--save-scenario must name a .toml file" in capsys.readouterr().err


@pytest.mark.slow
def test_sensitivities_criterion_and_flight_level(capsys):
    scenario, scene, altitude = _west()
    region = ["--region", "0", "300", "0", "300", "--region-step", "50"]
    assert main(["sensitivities", *WEST, *region]) == 2
    assert "not seen by all 5 radars" in capsys.readouterr().err
    assert main(["sensitivities", *WEST, *region, "--criterion", "J_view", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    points = np.stack(np.meshgrid(np.arange(0, 301.0, 50), np.arange(0, 301.0, 50)), -1).reshape(-1, 2)
    expected = azacc.sensitivities(scene, points, altitude=altitude, in_view=True)
    assert out["in_view"] and out["value_rad"] == pytest.approx(expected.value, rel=1e-12)
    np.testing.assert_allclose(out["region_centre_lat_lon"], scenario.plane.to_geodetic([150.0, 150.0]))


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
