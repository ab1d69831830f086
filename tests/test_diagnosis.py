"""Why a map is infinite and which floor bounds a criterion: library answers that every command
reads (issue 20: the CLI repeated them)."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import azacc
from azacc._engine.criteria import background_floor
from azacc._maps.grid import explain_infinite

X, Y = np.linspace(-100, 300, 9), np.linspace(-100, 400, 11)


@pytest.fixture(scope="module")
def scene():
    return azacc.scenarios.novosibirsk()


def test_the_floor_is_eq6_where_the_closed_form_answers(scene):
    # eq. (6) written here: sqrt(Σ σ_A,k² / n_k) for J, σ_A,k / sqrt(n_k) for J_k.
    sa, n = np.asarray(scene.sigma_azimuth), np.asarray(scene.n)
    assert background_floor(scene) == pytest.approx(np.sqrt(np.sum(sa**2 / n)), rel=1e-14)
    assert background_floor(scene, radar="C") == pytest.approx(sa[2] / np.sqrt(n[2]), rel=1e-14)
    assert background_floor(scene, radar=2) == background_floor(scene, radar="C")
    assert background_floor(scene, azacc.Registration(("azimuth", "range"))) is None
    with_adsb = azacc.Registration(reference=azacc.Reference(0.03, 100.0))
    assert background_floor(scene, with_adsb) is None


def test_a_map_of_collinear_radars_says_so(scene):
    line = scene.replace(positions=np.array([[0.0, 0.0], [100.0, 0.0], [200.0, 0.0], [300.0, 0.0]]))
    grid = azacc.evaluate_grid(line, np.array([50.0, 150.0]), np.array([0.0]))
    assert not np.isfinite(grid.J).any()
    assert (
        grid.why_infinite()
        == "the radars stand on one line, and every point of the region is collinear with them"
    )
    assert explain_infinite(line, grid).startswith(
        "the criterion is infinite everywhere on this map: the radars stand"
    )
    finite = azacc.evaluate_grid(scene, X, Y)
    assert finite.why_infinite() is None and explain_infinite(scene, finite) is None


def test_a_map_no_point_of_which_all_radars_see_names_the_coverage(scene):
    near = scene.replace(max_range=np.full(4, 60.0))
    grid = azacc.evaluate_grid(near, X, Y, altitude=3.0)
    assert not np.isfinite(grid.J).any()
    assert explain_infinite(near, grid).startswith("no point of this map is seen by all 4 radars")
    assert "in_view=True" in grid.why_infinite()


def test_a_question_one_zone_cannot_answer_is_named_by_its_kinds(scene):
    registration = azacc.Registration(("azimuth", "range"))
    grid = azacc.evaluate_grid(scene, X, Y, registration=registration)
    assert not np.isfinite(grid.J).any()
    text = explain_infinite(scene, grid, registration=registration)
    assert text.startswith(
        "azimuth, range cannot be estimated from one zone anywhere on this map: a common translation"
    )


def test_a_zone_search_one_zone_cannot_answer_says_why_not_the_geometry(scene):
    """optimise_zone for azimuth + range without a reference sensor: every start is +inf, and the
    message names the common translation (as the map's does), not the geometry."""
    result = azacc.optimise_zone(
        scene,
        (0.0, 300.0, 0.0, 300.0),
        starts=2,
        max_steps=2,
        registration=azacc.Registration(("azimuth", "range")),
        criterion="J:range",
    )
    assert not np.isfinite(result.value)
    assert result.message.startswith(
        "azimuth, range cannot be estimated from one zone anywhere in the box: a common translation"
    )
    assert "collinear" not in result.message


def test_the_cli_makes_no_library_decision_on_solvers_or_identifiability():
    cli = Path(azacc.__file__).parent / "cli"
    for path in cli.glob("*.py"):
        text = path.read_text(encoding="utf-8")
        for name in ("select_solver", "Solver.", "identifiability(", "background_k("):
            assert name not in text, f"{path.name} uses {name}: a library decision"


def test_a_map_summarises_itself_in_its_unit(scene):
    grid = azacc.evaluate_grid(scene, X, Y)
    bx, by, best = grid.best()
    data = grid.as_dict(unit="arcmin")
    assert data["min"] == {
        "value": pytest.approx(np.degrees(best) * 60, rel=1e-13),
        "at_km": [bx, by],
        "at_lat_lon": None,
    }
    assert data["max"]["value"] == pytest.approx(
        np.degrees(np.nanmax(np.where(np.isfinite(grid.J), grid.J, np.nan))) * 60
    )
    assert (
        data["unit"] == "arcmin"
        and data["criterion"] == "J"
        and data["infinite_points"] == np.count_nonzero(~np.isfinite(grid.J)) == 1
    )  # radar A at (0, 0)
    lines = grid.summary(unit="arcmin")
    assert lines[0] == f"  min J: {np.degrees(best) * 60:.4g} arcmin at ({bx:g}, {by:g}) km"
    assert all(line.startswith("  ") for line in lines)
    # A range map speaks in metres, and names its kind.
    ranged = azacc.evaluate_grid(
        scene,
        X,
        Y,
        registration=azacc.Registration(("azimuth", "range"), reference=azacc.Reference(0.03, 100.0)),
        kind="range",
    )
    rb = ranged.best()
    assert ranged.as_dict()["unit"] == "m" and ranged.as_dict()["min"]["value"] == pytest.approx(
        1e3 * rb[2], rel=1e-13
    )
    assert ranged.summary()[0].startswith(f"  min J (range): {1e3 * rb[2]:.4g} m at")


def test_a_geodetic_map_places_its_extremes_on_the_earth():
    scenario = azacc.scenarios.builtin("west_siberia")
    grid = azacc.evaluate_grid(scenario.scene, np.linspace(-100, 200, 7), np.linspace(-100, 250, 8))
    grid = dataclasses.replace(grid, plane=scenario.plane)
    bx, by, _ = grid.best()
    lat, lon = scenario.plane.to_geodetic(np.array([bx, by]))
    np.testing.assert_allclose(grid.as_dict()["min"]["at_lat_lon"], [float(lat), float(lon)], rtol=1e-12)
    (line,) = [t for t in grid.summary() if t.startswith("  min J:")]
    assert line.endswith(f"km, {abs(float(lat)):.4f}° N {abs(float(lon)):.4f}° E")


def test_an_infinite_map_summarises_why(scene):
    line = scene.replace(positions=np.array([[0.0, 0.0], [100.0, 0.0], [200.0, 0.0], [300.0, 0.0]]))
    grid = azacc.evaluate_grid(line, np.array([50.0, 150.0]), np.array([0.0]))
    assert grid.summary() == ["  J is +inf everywhere: " + grid.why_infinite()]
    assert grid.as_dict()["min"] is None and grid.as_dict()["infinite_points"] == 2
