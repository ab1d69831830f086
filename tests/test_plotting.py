"""The campaign figures drawn from small hand-made inputs: what each draws (circles, legend,
labels, title) checked on the matplotlib artists, without a command-line run."""

from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest

import azacc
from azacc import plotting
from azacc._engine.coverage import horizon_range


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def scene(**coverage):
    return azacc.Scene(
        [[0.0, 0.0], [150.0, 0.0], [60.0, 120.0]],
        [0.1, 0.1, 0.1],
        [1e-3, 1e-3, 1e-3],
        [100.0, 100.0, 100.0],
        names=("A", "B", "C"),
        height=[0.05, 0.05, 0.05],
        **coverage,
    )


def circles(ax):
    """(centre x, centre y, radius) of each 181-point circle drawn on `ax`."""
    found = []
    for line in ax.lines:
        x, y = line.get_xdata(), line.get_ydata()
        if len(x) == 181:
            cx, cy = (x.max() + x.min()) / 2, (y.max() + y.min()) / 2
            found.append((cx, cy, (x.max() - x.min()) / 2))
    return found


def legend(ax):
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_zones_draw_each_finite_coverage_circle_at_the_horizon_where_it_is_nearer():
    s = scene(max_range=[400.0, np.inf, 90.0])
    fig = plotting.plot_zones(s, [[50.0, 40.0], [90.0, 60.0]], altitude=3.0, bounds=(-50, 200, -50, 200))
    ax = fig.axes[0]
    limit = np.minimum([400.0, np.inf, 90.0], np.asarray(horizon_range(s, 3.0)))
    got = circles(ax)
    assert len(got) == 3  # the horizon bounds radar B's unlimited range
    for (cx, cy, r), (px, py), want in zip(got, np.asarray(s.positions), limit):
        assert (cx, cy) == pytest.approx((px, py), abs=1e-6)
        assert r == pytest.approx(want, rel=1e-3)
    assert legend(ax) == ["coverage", "radar", "zone", "allowed box"]
    assert [t.get_text() for t in ax.texts][:3] == ["A", "B", "C"]
    assert ax.get_title() == "2 observation zones"


def test_zones_without_coverage_draw_no_circle():
    ax = plotting.plot_zones(scene(), [[50.0, 40.0]]).axes[0]
    assert circles(ax) == []
    assert legend(ax) == ["radar", "zone"]


def test_a_flight_draws_both_edges_of_the_annulus_and_its_legs_in_order():
    s = scene(max_range=[250.0, 250.0, 250.0], min_range=[10.0, 0.0, 10.0])
    plan = SimpleNamespace(
        altitude=None,
        waypoints=np.array([[0.0, 50.0], [50.0, 50.0], [100.0, 60.0], [0.0, 50.0]]),
        leg_names=("transit", "zone 1", "transit"),
        total_distance=211.5,
        total_time=3000.0,
    )
    ax = plotting.plot_flight(s, plan).axes[0]
    radii = sorted(round(r, 6) for _, _, r in circles(ax))
    assert radii == [10.0, 10.0, 250.0, 250.0, 250.0]  # no blind circle where min_range is 0
    assert legend(ax) == ["coverage edge", "radar", "transit", "zone leg"]
    assert ax.get_title() == "Calibration flight: 212 km, 50 min"
    assert [t.get_text() for t in ax.texts if t.get_text().isdigit()] == ["0", "1", "2", "3"]


def test_traffic_marks_the_radar_shown_and_titles_its_sigma_and_hours():
    s = scene(max_range=[500.0, 500.0, 500.0])
    routes = [
        SimpleNamespace(
            waypoints=np.array([[-100.0, 0.0], [300.0, 0.0]]), flights_per_hour=4.0, altitude_km=10.0
        ),
        SimpleNamespace(
            waypoints=np.array([[0.0, -100.0], [0.0, 300.0]]), flights_per_hour=1.0, altitude_km=8.0
        ),
    ]
    forecast = SimpleNamespace(
        kinds=("azimuth",),
        names=("A", "B", "C"),
        route_names=("r1", "r2"),
        weakest={"azimuth": "C"},
        share=np.array([[[0.2, 0.5, 0.9]], [[0.8, 0.5, 0.1]]]),
        sigma_1h=np.array([[1e-4, 2e-4, np.radians(0.0123)]]),
        hours={"azimuth": np.array([1.0, 2.0, np.inf])},
    )
    fig = plotting.plot_traffic(s, routes, forecast)
    ax = fig.axes[0]
    assert (
        ax.get_title().replace("\n", " ") == "Radar C, azimuth: σ after 1 h 0.0123 deg, target never reached"
    )
    assert fig.axes[1].get_ylabel() == "share of radar C's azimuth information, %"
    drawn = circles(ax)
    chosen = [line for line in ax.lines if len(line.get_xdata()) == 181 and line.get_color() == "C3"]
    assert len(drawn) == 3 and len(chosen) == 1
    # The circles are the horizon at the lowest route's level (8 km, 398 km away), nearer than 500 km.
    assert drawn[0][2] == pytest.approx(float(horizon_range(s, 8.0)[0]), rel=1e-3)
    np.testing.assert_allclose(ax.collections[0].get_array(), [90.0, 10.0])


def test_a_map_scale_is_one_tick_when_flat_and_refuses_a_vmax_below_its_minimum():
    grid = azacc.evaluate_grid(scene(), np.linspace(20, 130, 12), np.linspace(20, 100, 9))
    fig = plotting.plot_map(grid)
    assert len(fig.axes[1].get_yticks()) > 1
    with pytest.raises(ValueError, match="vmax must be a number above the map's minimum"):
        plotting.plot_map(grid, vmax=1e-9)
    clipped = plotting.plot_map(grid, vmax=float(np.nanmax(np.degrees(grid.J))) / 2)
    assert "(scale clipped at" in clipped.axes[1].get_ylabel()
