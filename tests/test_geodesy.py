"""WGS84 sites and the stereographic tangent plane (pyproj), and scenario files that use them."""

import math

import numpy as np
import pytest
from pyproj import Geod

import azacc
from azacc._engine.geodesy import TangentPlane
from azacc._scenario import read_scenario

from .test_scenario import write


def test_round_trips_to_millimetres():
    plane = TangentPlane(55.01, 82.65)
    rng = np.random.default_rng(5)
    lat = 55.01 + rng.uniform(-4, 4, 500)
    lon = 82.65 + rng.uniform(-7, 7, 500)
    xy = plane.to_plane(lat, lon)
    back_lat, back_lon = plane.to_geodetic(xy)
    # 1 mm is 9e-9° of latitude and, at 55° N, 1.6e-8° of longitude.
    assert np.max(np.abs(back_lat - lat)) < 9e-9 and np.max(np.abs(back_lon - lon)) < 1.6e-8
    points = rng.uniform(-500, 500, (500, 2))
    np.testing.assert_allclose(plane.to_plane(*plane.to_geodetic(points)), points, atol=1e-6)  # km: 1 mm
    np.testing.assert_allclose(plane.to_plane(55.01, 82.65), [0, 0], atol=1e-9)


def test_plane_distances_match_the_ellipsoid_near_the_tangent_point():
    # Stereographic scale grows as 1 + (d / 2R)²: distances agree to that order.
    plane = TangentPlane(55.0, 83.0)
    geod = Geod(ellps="WGS84")
    for lat2, lon2 in [(55.5, 83.6), (56.0, 82.0), (54.0, 85.0)]:
        d = geod.inv(83.0, 55.0, lon2, lat2)[2] / 1000
        xy = plane.to_plane(lat2, lon2)
        assert abs(np.hypot(*xy) / d - 1) < 2 * (d / (2 * 6371.0)) ** 2
    # North is +y: a point due north has x = 0.
    assert abs(plane.to_plane(56.0, 83.0)[0]) < 1e-9 and plane.to_plane(56.0, 83.0)[1] > 0


def test_centroid_tangent_point():
    plane = TangentPlane.centred_on([10.0, 10.0], [179.0, -179.0])  # across the antimeridian
    assert plane.lat_deg == pytest.approx(10.0, abs=0.01) and abs(abs(plane.lon_deg) - 180) < 1e-9


def test_geodetic_scenario_and_counts_from_scans():
    scenario = azacc.scenarios.builtin("west_siberia")
    scene = scenario.scene
    plane = scenario.plane
    assert (plane.lat_deg, plane.lon_deg) == (55.01, 82.65)
    np.testing.assert_allclose(scene.positions[0], [0, 0], atol=1e-9)
    np.testing.assert_allclose(scene.positions[2], plane.to_plane(55.27, 86.11), atol=1e-12)
    assert float(scene.n[0]) == pytest.approx(300 / 5 * 0.97) and float(scene.n[3]) == pytest.approx(
        300 / 6 * 0.9
    )
    assert scenario.heights_m.tolist() == [30, 25, 25, 25, 20]
    # KEM is about 165 km east of NSK: the plane distance equals the geodesic to the scale error.
    d = Geod(ellps="WGS84").inv(82.65, 55.01, 86.11, 55.27)[2] / 1000
    assert np.hypot(*scene.positions[2]) == pytest.approx(d, rel=1e-3)
    assert "west_siberia" in azacc.scenarios.names()


GEO = """
[[radar]]
name = "A"
lat_deg = 55.0
lon_deg = 83.0
sigma_range_m = 50.0
sigma_azimuth_deg = 0.1
n = 20

[[radar]]
name = "B"
{b}
sigma_range_m = 50.0
sigma_azimuth_deg = 0.1
{count}
"""


def _geo(b="lat_deg = 56.0\nlon_deg = 84.0", count="n = 20", head=""):
    return head + GEO.format(b=b, count=count)


def test_default_plane_is_the_centroid(tmp_path):
    scenario = read_scenario(write(tmp_path, _geo()))
    assert scenario.plane.lat_deg == pytest.approx(55.5, abs=0.01)
    np.testing.assert_allclose(scenario.scene.positions[0], -scenario.scene.positions[1], rtol=0.02)


@pytest.mark.parametrize(
    "text, match",
    [
        (
            _geo(b="lat_deg = 95.0\nlon_deg = 84.0"),
            r"radar #2 \('B'\): key 'lat_deg' must be a number in \[-90, 90\]",
        ),
        (
            _geo(b="lat_deg = 56.0\nlon_deg = 84.0\nx_km = 3.0\ny_km = 1.0"),
            "give either x_km and y_km, or lat_deg and lon_deg, not both",
        ),
        (_geo(b="lat_deg = 56.0"), "key 'lat_deg' needs 'lon_deg' too"),
        (_geo(b="lat_deg = 56.0\nlon_deg = 84.0\nheight_m = -3.0"), r"key 'height_m' must be a number ≥ 0"),
        (
            _geo(count="scan_period_s = 5.0\nwindow_s = 300.0\np_detect = 1.5"),
            r"key 'p_detect' must be a number in \(0, 1\]",
        ),
        (
            _geo(count="n = 3\nscan_period_s = 5.0\nwindow_s = 300.0"),
            "give either n, or scan_period_s and window_s",
        ),
        (_geo(count="scan_period_s = 5.0"), "missing key 'n'"),
        (_geo(b="x_km = 10.0\ny_km = 0.0"), r"need a \[plane\] table"),
        (_geo(b=""), "missing position"),
        (_geo(head="[plane]\nlat_deg = 55.0\n"), r"\[plane\] needs both lat_deg and lon_deg"),
        (_geo(head="[plane]\nlat_deg = -91.0\nlon_deg = 0.0\n"), r"\[plane\]: key 'lat_deg' must be"),
    ],
)
def test_bad_geodetic_files(tmp_path, text, match):
    with pytest.raises(azacc.ScenarioError, match=match):
        read_scenario(write(tmp_path, text))


def test_mixed_sites_with_a_plane(tmp_path):
    scenario = read_scenario(
        write(tmp_path, _geo(b="x_km = 10.0\ny_km = 5.0", head="[plane]\nlat_deg = 55.0\nlon_deg = 83.0\n"))
    )
    np.testing.assert_allclose(scenario.scene.positions, [[0, 0], [10, 5]], atol=1e-9)


def test_cli_maps_the_geodetic_scenario(tmp_path):
    from azacc.cli import main

    path = tmp_path / "g.toml"
    path.write_text(_geo(count="scan_period_s = 5.0\nwindow_s = 300.0\np_detect = 0.9"))
    assert main(["map", "--scenario", str(path), "--out", str(tmp_path / "g.png"), "--step", "5"]) == 0
    assert math.isfinite(float(azacc.J(read_scenario(path).scene, np.array([10.0, 10.0]))))


@pytest.mark.parametrize(
    "text, match",
    [
        (_geo(b="lat_deg = 95.0\nlon_deg = 84.0"), "key 'lat_deg' must be a number in"),
        (_geo(b="lat_deg = 56.0\nlon_deg = 84.0\nx_km = 3.0\ny_km = 1.0"), "not both"),
        (_geo(b="lat_deg = 56.0\nlon_deg = 84.0\nmax_range_km = 10.0\nmin_range_km = 20.0"), "max_range_km"),
        (_geo(b="lat_deg = 56.0\nlon_deg = 84.0\nheight_m = -3.0"), "key 'height_m' must be a number ≥ 0"),
        (
            _geo(count="scan_period_s = 5.0\nwindow_s = 300.0\np_detect = 0.0"),
            "key 'p_detect' must be a number in",
        ),
    ],
)
def test_cli_bad_geodetic_files_exit_2_with_one_line(tmp_path, capsys, text, match):
    from azacc.cli import main

    path = write(tmp_path, text)
    assert main(["map", "--scenario", str(path), "--out", str(tmp_path / "m.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and str(path) in err and "\n" not in err and "Traceback" not in err


def test_graticule_draws_parallels_and_meridians_through_the_sites():
    import matplotlib.pyplot as plt

    from azacc.plotting import plot_map

    scenario = azacc.scenarios.builtin("west_siberia")
    x, y = np.linspace(-250, 350, 61), np.linspace(-250, 450, 71)
    grid = azacc.evaluate_grid(scenario.scene, x, y, per_radar=False)
    fig = plot_map(grid, plane=scenario.plane)
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.texts]
    assert "55°N" in labels and "84°E" in labels
    # The 55°N parallel passes within the projection's accuracy of a point at 55°N.
    lat55 = [line for line in ax.lines if len(line.get_xdata()) == 200]
    point = np.asarray(scenario.plane.to_plane(55.0, 84.0)).reshape(2)
    gaps = []
    for line in lat55:
        xs, ys = line.get_xdata(), line.get_ydata()
        spacing = np.max(np.hypot(np.diff(xs), np.diff(ys)))
        gaps.append(np.min(np.hypot(xs - point[0], ys - point[1])) / spacing)
    assert min(gaps) <= 0.5 + 1e-9  # within half a vertex spacing: the point lies on the drawn parallel
    plt.close(fig)
