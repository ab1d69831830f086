"""The campaign, flight, traffic, sweep and monitoring results own their text and JSON: each method
checked on a result built by hand, against numbers worked out here (no optimisation, no fit)."""

import math

import numpy as np
import pytest

from azacc._design.campaign import ZonesResult
from azacc._design.flight import FlightPlan
from azacc._design.sweep import Sweep
from azacc._design.traffic import TrafficForecast, hours_text
from azacc._estimation.monitor import Change, Monitoring

DEG = math.pi / 180


class FlatPlane:
    """A stand-in geodetic plane: latitude = 50 + y / 100, longitude = 80 + x / 100 (degrees)."""

    def to_geodetic(self, points):
        points = np.asarray(points, float)
        return 50 + points[..., 1] / 100, 80 + points[..., 0] / 100


def zones_result(value=0.01 * DEG, radar=None, worst=False) -> ZonesResult:
    # Two kinds (azimuth rad, range km) of two radars A, B: σ = 0.01°, 0.02°, 5 m, 20 m.
    sigmas = np.array([0.01 * DEG, 0.02 * DEG, 0.005, 0.020])
    return ZonesResult(
        zones=np.array([[10.0, 20.0], [-30.0, 40.0]]),
        value=value,
        covariance=np.diag(sigmas**2),
        kinds=("azimuth", "range"),
        kind="azimuth",
        worst=worst,
        radar=radar,
        weights=np.array([1.0, 2.0]),
        seen=np.array([[True, True], [False, True]]),
        success=True,
        steps=42,
        zones_per_start=np.zeros((3, 2, 2)),
        values=np.array([value, np.inf, 2 * value]),
        successes=np.array([True, False, True]),
        steps_per_start=np.array([42, 7, 30]),
        history=np.ones((2, 3)),
        best_start=0,
        seconds=1.234,
        reasons=("converged", "max_steps", "converged"),
        names=("A", "B"),
    )


def test_zones_result_labels_its_criterion():
    assert zones_result().label() == "J (azimuth, all radars)"
    assert zones_result(worst=True).label() == "worst radar's σ azimuth"
    assert zones_result(radar=1).label() == "σ azimuth of B"


def test_zones_result_outcome_counts_the_starts():
    assert zones_result().outcome() == "3 starts, converged 2/3, identifiable 2/3, 1.23 s"


def test_zones_result_as_dict_in_library_and_display_units():
    d = zones_result(radar=1).as_dict(FlatPlane())
    assert d["criterion"] == {"kind": "azimuth", "worst": False, "radar": "B", "label": "σ azimuth of B"}
    assert d["zones_km"] == [[10.0, 20.0], [-30.0, 40.0]]
    np.testing.assert_allclose(d["zones_lat_lon_deg"], [[50.2, 80.1], [50.4, 79.7]], rtol=1e-12)
    assert d["seen_by"] == [["A", "B"], ["B"]] and d["weights"] == [1.0, 2.0]
    assert d["value_unit"] == "rad" and d["display_unit"] == "deg"
    assert d["value_display"] == pytest.approx(0.01, rel=1e-12)
    assert d["sigmas"]["B"]["range"]["value"] == pytest.approx(0.020, rel=1e-12)
    assert d["sigmas"]["B"]["range"]["display"] == pytest.approx(20.0, rel=1e-12)
    assert d["sigmas"]["A"]["azimuth"]["display_unit"] == "deg" and d["sigmas"]["A"]["range"]["unit"] == "km"
    assert d["weakest_radar"] == "B" and d["converged"] and d["steps"] == 42
    assert [s["reason"] for s in d["starts"]] == ["converged", "max_steps", "converged"]
    assert d["starts"][1]["value"] == math.inf
    assert zones_result().as_dict()["zones_lat_lon_deg"] is None


def test_zones_result_summary_lines():
    lines = zones_result().summary(FlatPlane())
    assert lines[0] == "  zone 1: (10.0, 20.0) km  50.2000°N 80.1000°E  weight 1, seen by A, B"
    assert lines[1] == "  zone 2: (-30.0, 40.0) km  50.4000°N 79.7000°E  weight 2, seen by B"
    assert lines[2] == "  J (azimuth, all radars) = 0.01 deg (converged, 42 steps)"
    assert lines[3] == f"  {'radar':<8}{'σ azimuth, deg':>18}{'σ range, m':>18}"
    assert lines[4] == f"  {'A':<8}{0.01:>18.4g}{5.0:>18.4g}"
    assert lines[5] == f"  {'B':<8}{0.02:>18.4g}{20.0:>18.4g}"
    assert lines[6] == "  weakest radar for azimuth: B (σ 0.02 deg)"
    infinite = zones_result(value=math.inf).summary()
    assert infinite[0].startswith("  zone 1: (10.0, 20.0) km  weight 1")
    assert infinite[2].startswith("  J (azimuth, all radars) = inf: no start found an identifiable campaign")


def flight_plan() -> FlightPlan:
    # Base (0, 0), one zone leg (10, 0) → (10, 10), back: three legs of 10, 10 and √200 km at 0.2 km/s.
    distances = np.array([10.0, 10.0, math.sqrt(200)])
    gains = np.zeros((3, 2, 2))
    gains[1, 0, 1] = 0.001 * DEG  # the zone leg buys B 0.001° of azimuth
    gains[1, 1, 0] = np.inf  # and is essential for A's range
    return FlightPlan(
        waypoints=np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 0.0]]),
        leg_names=("transit", "zone 1", "transit"),
        zone_of_leg=np.array([-1, 0, -1]),
        order=np.array([0]),
        headings=np.array([0.0]),
        distances=distances,
        durations=distances / 0.2,
        total_distance=float(distances.sum()),
        total_time=float(distances.sum() / 0.2),
        covariance=np.eye(4),
        sigma=np.array([[0.01 * DEG, 0.02 * DEG], [0.005, 0.010]]),
        gains=gains,
        kinds=("azimuth", "range"),
        names=("A", "B"),
        speed=0.2,
        altitude=9.0,
        leg_length=10.0,
        zones=np.array([[10.0, 5.0]]),
    )


def test_flight_plan_as_dict_in_display_units():
    d = flight_plan().as_dict("arcmin", FlatPlane())
    assert d["biases"] == ["azimuth", "range"] and d["units"] == {"azimuth": "arcmin", "range": "m"}
    assert d["speed_km_s"] == 0.2 and d["altitude_km"] == 9.0 and d["zones_km"] == [[10.0, 5.0]]
    assert d["order"] == [0] and d["headings_deg"] == [0.0]
    assert d["waypoints"][2] == pytest.approx({"x_km": 10.0, "y_km": 10.0, "lat_deg": 50.1, "lon_deg": 80.1})
    assert [leg["zone"] for leg in d["legs"]] == [None, 0, None]
    assert d["legs"][1]["duration_s"] == pytest.approx(50.0)
    assert d["legs"][1]["gains"]["azimuth"]["B"] == pytest.approx(0.06, rel=1e-12)  # 0.001° in arcmin
    assert d["legs"][1]["gains"]["range"]["A"] == math.inf
    assert d["sigma"]["range"] == pytest.approx({"A": 5.0, "B": 10.0})
    assert d["total_distance_km"] == pytest.approx(20 + math.sqrt(200))
    assert flight_plan().as_dict()["waypoints"][0]["lat_deg"] is None


def test_flight_plan_summary_names_what_each_leg_buys():
    lines = flight_plan().summary()
    assert lines[0] == f"   1. {'transit':9s} {10.0:7.1f} km {50 / 60:6.1f} min"
    assert lines[1] == (
        f"   2. {'zone 1':9s} {10.0:7.1f} km {50 / 60:6.1f} min; buys most: azimuth B −0.001 deg, range A essential"
    )
    assert lines[3] == "σ azimuth (deg): A 0.01, B 0.02"
    assert lines[4] == "σ range (m): A 5, B 10"
    assert len(lines) == 5


def forecast() -> TrafficForecast:
    # Radars A, B; azimuth with a target of 0.01° (A reaches it in 4 h, B never), time without one.
    sigma = np.array([[0.02 * DEG, np.inf], [0.002, 0.004]])
    share = np.zeros((2, 2, 2))
    share[:, 0, 0] = [0.25, 0.75]
    share[:, 1, :] = [[1.0, 0.5], [0.0, 0.5]]
    return TrafficForecast(
        kinds=("azimuth", "time"),
        names=("A", "B"),
        route_names=("north", "south"),
        sigma_1h=sigma,
        targets={"azimuth": 0.01 * DEG},
        hours={"azimuth": np.array([4.0, np.inf])},
        share=share,
        weakest={"azimuth": "B", "time": "B"},
        reasons=("B's azimuth bias: no route is seen by B",),
        information=None,
    )


def test_traffic_forecast_summary_table():
    lines = forecast().summary()
    header = f"  {'radar':<8}{'kind':<9}{'σ after 1 h':>16}{'target':>12}{'hours to target':>17}  main route"
    assert lines[0] == header
    assert lines[1] == f"  {'A':<8}{'azimuth':<9}{'0.02 deg':>16}{'0.01 deg':>12}{'4 h':>17}  south (75 %)"
    assert lines[2] == f"  {'B':<8}{'azimuth':<9}{'not estimable':>16}{'0.01 deg':>12}{'never':>17}  —"
    assert lines[3] == f"  {'A':<8}{'time':<9}{'2 ms':>16}{'—':>12}{'—':>17}  north (100 %)"
    assert lines[4] == f"  {'B':<8}{'time':<9}{'4 ms':>16}{'—':>12}{'—':>17}  north (50 %)"
    assert lines[5:] == [
        "  weakest for azimuth: B, never to the target",
        "  weakest for time: B",
        "  never: B's azimuth bias: no route is seen by B",
    ]


def test_hours_text_switches_units_at_90_s_90_min_and_72_h():
    assert [hours_text(h) for h in (89 / 3600, 91 / 3600, 1.49, 1.51, 71.0, 73.0)] == [
        "89 s",
        "1.52 min",
        "89.4 min",
        "1.51 h",
        "71 h",
        "3.04 days",
    ]


def monitoring(failures: int = 0) -> Monitoring:
    w = max(3, failures)
    return Monitoring(
        names=("A", "B"),
        kinds=("azimuth",),
        starts=3600.0 * np.arange(w),
        window=3600.0,
        values=np.zeros((w, 2)),
        std=np.ones((w, 2)),
        plots=np.ones(w, int),
        failures={i: "too few plots" for i in range(failures)},
        false_alarm=1e-3,
        threshold=3.0,
        changes=(Change("B", "azimuth", 2, 7200.0, 0.05 * DEG, 0.01 * DEG, 5.0),),
    )


def test_monitoring_summary_lists_changes_and_failures():
    lines = monitoring(failures=2).summary()
    assert lines == [
        "  B azimuth: moved +0.050 ± 0.010 deg (z = +5.0) into window 2 (from 7200 s)",
        "  window 0 (from 0 s): no estimate — too few plots",
        "  window 1 (from 3600 s): no estimate — too few plots",
    ]
    many = monitoring(failures=12).summary()
    assert len(many) == 1 + 10 + 1
    assert many[-1] == "  … and 2 more windows without an estimate (--json lists them)"
    steady = Monitoring(**{**monitoring().__dict__, "changes": ()})
    assert steady.summary() == ["  no bias moved"]


def sweep_result(objective) -> Sweep:
    # σ_range of radar B at 30, 50, 100 m; the objective in km (a range criterion).
    return Sweep(
        "sigma_range", "B", np.array([0.03, 0.05, 0.1]), np.asarray(objective), 0.004, "mean", "range", "J"
    )


def test_sweep_summary_and_as_dict_in_library_and_display_units():
    s = sweep_result([0.003, 0.004, 0.006])
    text = s.summary()
    # best 30 m: 3 m against the scene's 4 m, -25 %.
    assert "best 30 m" in text and "3 m" in text and "-25.00%" in text and "4 m" in text
    d = s.as_dict()
    assert d["best"] == {"value": 0.03, "objective_km": 0.003, "objective_m": 3.0}
    assert d["baseline"] == {"objective_km": 0.004, "objective_m": 4.0}
    assert [v["objective_m"] for v in d["values"]] == [3.0, 4.0, 6.0]


def test_sweep_says_why_when_every_value_is_infinite():
    s = sweep_result([np.inf, np.inf, np.inf])
    assert "infinite for every value" in s.summary()
    d = s.as_dict()
    assert d["best"] is None and d["values"][0]["objective_km"] is None
