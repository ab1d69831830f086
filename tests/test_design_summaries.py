"""The design results speak for themselves: `ZoneResult` and `SitesResult` own their text summary
and JSON (`summary`, `as_dict`), which `azacc optimise zone|sites` print; checked on results built
by hand, so that every number in the text is known."""

import dataclasses

import numpy as np
import pytest

import azacc
from azacc._design.siting import SitesResult, ZoneResult, value_entries, value_text
from azacc._engine.criteria import background_floor
from azacc._engine.geodesy import TangentPlane


def _zone(**changes) -> ZoneResult:
    zone = ZoneResult(
        point=np.array([10.0, 20.0]),
        value=0.001,
        success=True,
        steps=12,
        points=np.array([[10.0, 20.0], [30.0, 40.0]]),
        values=np.array([0.001, 0.002]),
        successes=np.array([True, False]),
        steps_per_start=np.array([12, 100]),
        history=np.zeros((3, 2)),
        radar=None,
        best_start=0,
        seconds=1.5,
        reasons=("converged", "max_steps reached"),
        seen_by=4,
        radars=4,
        names=("A", "B", "C", "D"),
        floor=0.0008,
        bounds=np.array([0.0, 100.0, 0.0, 100.0]),
    )
    return dataclasses.replace(zone, **changes)


def test_value_entries_and_text_in_library_and_display_units():
    assert value_entries("azimuth", np.radians(0.5), "deg") == {
        "value_rad": pytest.approx(np.radians(0.5)),
        "value_deg": pytest.approx(0.5),
    }
    assert value_entries("range", 0.05, key="initial_value") == {
        "initial_value_km": 0.05,
        "initial_value_m": pytest.approx(50.0),
    }
    assert value_text("azimuth", np.radians(0.123456), "arcmin") == "7.407 arcmin"
    assert value_text("range", 0.05) == "50 m"


def test_zone_summary_says_the_point_the_value_and_the_floor():
    # 0.001 rad is 0.05730 deg; 25 % above the floor 0.0008 rad = 0.04584 deg.
    assert _zone().summary("deg") == [
        "  best point: (10.0, 20.0) km, J = 0.0573 deg (25.00 % above the floor 0.04584 deg; 12 steps, converged)"
    ]
    text = _zone(radar=2, success=False, coverage=True, seen_by=3).summary("arcmin")[0]
    assert text.startswith(
        "  best point: (10.0, 20.0) km; seen by 3 of 4 radars, J_k (radar C) = 3.438 arcmin"
    )
    assert text.endswith("; 12 steps, NOT converged)")
    # J over the radars in view may lie below the floor of all radars: said with its sign.
    view = _zone(in_view=True, seen_by=2, value=0.0006).summary()[0]
    assert (
        "J_view = 0.03438 deg (-25.00 % against the floor of all radars 0.04584 deg: J_view counts only"
        in view
    )
    assert "the 2 radars that see it" in view
    # No floor bounds other kinds or a reference sensor: the summary names what is estimated.
    other = _zone(kind="range", biases=("azimuth", "range"), floor=None, reference=True, value=0.03)
    assert "J (range) = 30 m (biases azimuth, range; reference sensor; 12 steps" in other.summary()[0]


def test_zone_summary_without_a_zone_says_why_and_what_to_try():
    lines = _zone(message="no point of the box is seen by all 4 radars").summary()
    assert lines == [
        "  no zone: no point of the box is seen by all 4 radars",
        "  (--criterion J_view finds the best zone for the radars that see it, ignoring the others)",
    ]
    assert _zone(message="infinite", radar=1).summary() == ["  no zone: infinite"]


def test_zone_as_dict_has_every_start_and_lat_lon_on_a_plane():
    plane = TangentPlane(55.0, 83.0)
    out = _zone(plane=plane).as_dict("deg")
    assert out["point_km"] == [10.0, 20.0] and out["point_lat_lon"] == plane.latlon(10.0, 20.0)
    assert out["value_rad"] == 0.001 and out["value_deg"] == pytest.approx(np.degrees(0.001))
    assert out["floor_rad"] == 0.0008 and out["criterion"] == "J" and out["biases"] == ["azimuth"]
    assert out["converged"] is True and out["seen_by"] == out["radars"] == 4 and out["steps"] == 12
    second = out["starts"][1]
    assert second["point_km"] == [30.0, 40.0] and second["value_deg"] == pytest.approx(np.degrees(0.002))
    assert second["reason"] == "max_steps reached" and second["point_lat_lon"] == plane.latlon(30.0, 40.0)
    assert _zone().as_dict()["point_lat_lon"] is None


def _sites(**changes) -> SitesResult:
    scene = azacc.scenarios.novosibirsk()
    positions = np.asarray(scene.positions).copy()
    initial = positions[[3]].copy()
    positions[3] = initial[0] + [3.0, 4.0]  # moved 5 km
    result = SitesResult(
        scene=scene.replace(positions=positions),
        value=0.0009,
        initial_value=0.001,
        success=True,
        movable=(3,),
        sites=positions[None, [3]],
        values=np.array([0.0009, 0.0011, np.inf]),
        successes=np.array([True, True, False]),
        feasible=np.array([True, False, True]),
        steps=np.array([20, 30, 200]),
        history=np.zeros((3, 3)),
        best_start=0,
        seconds=2.25,
        reasons=("converged", "converged", "max_steps reached"),
        initial_sites=initial,
        aggregate="max",
    )
    return dataclasses.replace(result, **changes)


def test_sites_summary_tables_the_moves_and_the_change():
    result = _sites()
    a = result.initial_sites[0]
    b = a + [3.0, 4.0]
    assert result.summary("deg") == [
        f"  {'radar':<8}{'from (x, y) km':>20}{'to (x, y) km':>22}{'moved':>11}",
        f"  D       {f'({a[0]:.1f}, {a[1]:.1f})':>20}{f'({b[0]:.1f}, {b[1]:.1f})':>22}     5.0 km",
        "  worst-case J: 0.0573 deg -> 0.05157 deg (-10.00 %)",
        "  starts converged 2/3, feasible 2/3; reported start converged; 2.25 s",
    ]
    lines = _sites(initial_value=np.inf, message="infinite everywhere", success=False).summary()
    assert lines[2].startswith("  worst-case J: inf deg -> 0.05157 deg (infinite at the initial sites:")
    assert (
        "reported start did NOT converge" in lines[3]
        and lines[4] == "  no finite optimum: infinite everywhere"
    )
    plane = TangentPlane(55.0, 83.0)
    row = _sites(plane=plane).summary()[2]
    assert row == f"  {'':<8}{plane.latlon_text(*a):>20}{plane.latlon_text(*b):>22}"


def test_sites_as_dict_moves_values_and_feasibility():
    result = _sites(radar=1, aggregate="mean", kind="range", biases=("azimuth", "range"))
    out = result.as_dict("deg")
    a = result.initial_sites[0]
    assert out["criterion"] == "mean J_k (radar B, range)" == result.label and out["kind"] == "range"
    assert out["moved"] == {
        "D": {
            "from_km": a.tolist(),
            "to_km": (a + [3.0, 4.0]).tolist(),
            "from_lat_lon": None,
            "to_lat_lon": None,
        }
    }
    assert out["initial_value_km"] == 0.001 and out["initial_value_m"] == pytest.approx(1.0)
    assert out["value_km"] == 0.0009 and out["value_m"] == pytest.approx(0.9)
    assert out["feasible_starts"] == 2 and out["converged"] is True and out["message"] == ""
    assert out["reasons"] == ["converged", "converged", "max_steps reached"]


@pytest.mark.slow
def test_optimise_sites_and_zone_record_what_their_summaries_need():
    scene = azacc.scenarios.novosibirsk()
    region = np.stack(np.meshgrid(np.arange(50, 151.0, 50), np.arange(100, 201.0, 50)), -1).reshape(-1, 2)
    sites = azacc.optimise_sites(scene, "D", (-100, 300, -100, 500), region, starts=2, max_steps=5)
    np.testing.assert_array_equal(sites.initial_sites, np.asarray(scene.positions)[[3]])
    assert sites.label == "mean J" and sites.kind == "azimuth" and sites.aggregate == "mean"
    zone = azacc.optimise_zone(scene, (-100, 300, -100, 500), "C", starts=2, max_steps=5)
    assert zone.floor == pytest.approx(background_floor(scene, None, "C"), rel=1e-12)
    assert zone.label == "J_k (radar C)" and zone.names == ("A", "B", "C", "D") and not zone.coverage


@pytest.mark.parametrize("kind, u", [("azimuth", "rad"), ("gain", "ratio")])
def test_sensitivities_write_their_own_json_in_the_library_unit(kind, u):
    """A hand-built `Sensitivities`: every key names the kind's library unit, every value is the
    field's, and the best upgrade is the largest recomputed decrease."""
    from types import SimpleNamespace

    from azacc._design.sensitivity import Sensitivities

    # A gradient is a Scene of derivatives (jax.grad builds it unchecked: n's may be negative).
    gradient = SimpleNamespace(
        positions=np.array([[1.0, 2.0], [3.0, 4.0]]),
        sigma_range=np.array([0.5, 0.25]),
        sigma_azimuth=np.array([7.0, 8.0]),
        n=np.array([-1e-3, -2e-3]),
    )
    result = Sensitivities(
        names=("A", "B"),
        label="mean J",
        value=1.0,
        gradient=gradient,
        halve_sigma_azimuth=np.array([0.9, 0.6]),
        halve_sigma_range=np.array([0.95, 0.97]),
        double_n=np.array([0.8, 0.85]),
        kind=kind,
    )
    out = result.as_dict()
    azimuth_key = "d_value_d_sigma_azimuth" + ("" if u == "rad" else f"_{u}_per_rad")
    assert out["per_radar"]["B"] == {
        f"d_value_d_sigma_range_{u}_per_km": 0.25,
        azimuth_key: 8.0,
        f"d_value_d_n_{u}": -2e-3,
        f"d_value_d_position_{u}_per_km": [3.0, 4.0],
        f"halve_sigma_azimuth_{u}": 0.6,
        f"halve_sigma_range_{u}": 0.97,
        f"double_n_{u}": 0.85,
    }
    assert out["best_upgrade"]["radar"] == "B" and out["best_upgrade"]["change"] == "halving σ_azimuth"
    assert out["best_upgrade"]["decrease_percent"] == pytest.approx(40.0)
