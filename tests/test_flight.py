"""Information along flown paths, the calibration flight plan, route files and the plan-flight
command, against references written here: a plot-by-plot eq. (5) along the path, brute-force
tours, files parsed back with the json/csv modules and pyproj."""

import csv
import itertools
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pyproj
import pytest

import azacc
from azacc._biases import KINDS
from azacc._geodesy import TangentPlane
from azacc._routes import leg_information, path_covariance, path_information
from azacc.io.routes import read_routes, write_route_csv, write_route_geojson

KINDS4 = ("azimuth", "range", "gain", "time")


def _scene(coverage=True):
    kw = dict(max_range=[200.0, 150.0, 250.0], min_range=[1.0, 1.0, 1.0]) if coverage else {}
    return azacc.Scene(
        [[0.0, 0.0], [150.0, 20.0], [40.0, 180.0]],
        [0.05, 0.07, 0.1],
        np.radians([0.05, 0.08, 0.1]),
        [1.0, 1.0, 1.0],
        **kw,
    )


RATES = np.array([0.2, 1 / 6, 0.1])  # plots/s: 5, 6 and 10 s scans, P_d = 1


def dense_information(scene, start, end, speed, rates, kinds, dt, altitude=None, reference=None):
    """Eq. (5) written literally: one plot of every radar that sees the aircraft at each instant
    t_j = (j + 1/2) dt, weighted by its rate × dt, with the plot's own geometry; then the Schur
    complement eliminating (x0, v). Plain NumPy."""
    pos = np.asarray(scene.positions)
    sr, sa = np.asarray(scene.sigma_range), np.asarray(scene.sigma_azimuth)
    hi = np.asarray(scene.max_range, float).copy()
    if altitude is not None:
        two_kr = 2 * 4 / 3 * 6371.0
        hi = np.minimum(hi, np.sqrt(two_kr * np.asarray(scene.height)) + np.sqrt(two_kr * altitude))
    lo = np.asarray(scene.min_range)
    m, q = len(pos), len(kinds)
    start, end = np.asarray(start, float), np.asarray(end, float)
    length = np.hypot(*(end - start))
    duration = length / speed
    velocity = (end - start) / duration
    count = round(duration / dt)
    t = (np.arange(count) + 0.5) * (duration / count)
    weight = duration / count
    size = 4 + q * m
    f = np.zeros((size, size))
    for ti in t:
        x = start + velocity * ti
        h = np.hstack([np.eye(2), (ti - duration / 2) * np.eye(2)])
        for k in range(m):
            d = x - pos[k]
            r = np.hypot(*d)
            if not (lo[k] <= r <= hi[k]):
                continue
            e1 = d / r
            e2 = np.array([e1[1], -e1[0]])
            w = np.outer(e1, e1) / sr[k] ** 2 + np.outer(e2, e2) / (r * sa[k]) ** 2
            c = np.zeros((2, q * m))
            for j, kind in enumerate(kinds):
                c[:, j * m + k] = {"azimuth": r * e2, "range": e1, "gain": r * e1, "time": -velocity}[kind]
            jac = np.hstack([h, c])
            f += rates[k] * weight * jac.T @ w @ jac
        if reference is not None:
            jac = np.hstack([h, np.zeros((2, q * m))])
            f += reference.n * weight * jac.T @ jac / reference.sigma_position**2
    ftt, ftb, fbb = f[:4, :4], f[:4, 4:], f[4:, 4:]
    return fbb - ftb.T @ np.linalg.solve(ftt, ftb)


def _close(a, b, rtol):
    """Relative agreement measured against the matrix's own size (entries span units)."""
    a, b = np.asarray(a), np.asarray(b)
    d = np.sqrt(np.outer(np.abs(np.diag(b)), np.abs(np.diag(b)))) + 1e-300
    np.testing.assert_array_less(np.abs(a - b) / d, rtol)


def test_leg_information_matches_plot_by_plot_sum_without_edges():
    # A leg wholly inside every radar's cover: the dense sum is a midpoint rule of step dt, its
    # error c dt² + O(dt⁴). Richardson's (4 D(dt/2) − D(dt)) / 3 removes the dt² term, leaving
    # O(dt⁴) ≈ (1.5e-7)² relative: the quadrature must match it to 1e-10 (it gives ~1e-12).
    scene = _scene(coverage=False)
    start, end, speed = np.array([20.0, -30.0]), np.array([120.0, 150.0]), 0.22
    coarse = dense_information(scene, start, end, speed, RATES, KINDS4, 1.0)
    fine = dense_information(scene, start, end, speed, RATES, KINDS4, 0.5)
    got = leg_information(scene, start, end, speed, RATES, KINDS4)
    _close(got, fine, 1e-6)  # the plain sum: (dt/T)² level, measured 1.6e-7
    _close(got, (4 * fine - coarse) / 3, 1e-10)


def test_leg_information_matches_plot_by_plot_sum_with_coverage_edges():
    # The leg leaves radar 2's cover (150 km) and enters radar 3's; with the horizon at FL100 too.
    # The dense sum misplaces each of the ≤ 4 edges by at most dt/2 of a plot's worth: relative
    # error ≲ 4 × (dt/2) / duration of a radar's share (the smooth part's error is ~(dt/T)², far
    # below). duration = 369 km / 0.25 km/s = 1475 s.
    scene = _scene()
    start, end, speed = np.array([-60.0, -80.0]), np.array([180.0, 200.0]), 0.25
    dt = 0.05
    bound = 4 * (dt / 2) / (np.hypot(240.0, 280.0) / speed)
    for altitude in (None, 3.048):
        ref = dense_information(scene, start, end, speed, RATES, ("azimuth", "range"), dt, altitude)
        got = leg_information(scene, start, end, speed, RATES, ("azimuth", "range"), altitude=altitude)
        _close(got, ref, bound)


# --- route files ------------------------------------------------------------------------------

PLANE = TangentPlane(55.0, 83.0)


def test_route_csv_and_geojson_round_trip(tmp_path):
    waypoints = np.array([[0.0, 0.0], [120.5, -40.25], [300.0, 210.0]])
    legs, eta = ["zone 1", "transit"], [0.0, 512.0, 1900.5]
    write_route_csv(tmp_path / "r.csv", waypoints, PLANE, legs, eta)
    write_route_geojson(tmp_path / "r.geojson", waypoints, PLANE, legs, eta, {"name": "cal"})
    with (tmp_path / "r.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["waypoint", "x_km", "y_km", "lat_deg", "lon_deg", "leg", "eta_s"]
    assert [r["leg"] for r in rows] == ["zone 1", "transit", ""]
    np.testing.assert_allclose([float(r["eta_s"]) for r in rows], eta)
    xy = np.array([[float(r["x_km"]), float(r["y_km"])] for r in rows])
    np.testing.assert_allclose(xy, waypoints, atol=1e-6)
    # lon/lat through pyproj itself, independently of TangentPlane
    to_geo = pyproj.Transformer.from_crs(
        pyproj.CRS.from_proj4(
            "+proj=sterea +lat_0=55 +lon_0=83 +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=km +no_defs"
        ),
        "EPSG:4326",
        always_xy=True,
    )
    lon, lat = to_geo.transform(waypoints[:, 0], waypoints[:, 1])
    np.testing.assert_allclose([float(r["lat_deg"]) for r in rows], lat, atol=1e-8)
    np.testing.assert_allclose([float(r["lon_deg"]) for r in rows], lon, atol=1e-8)
    data = json.loads((tmp_path / "r.geojson").read_text())
    line = [f for f in data["features"] if f["geometry"]["type"] == "LineString"]
    points = [f for f in data["features"] if f["geometry"]["type"] == "Point"]
    assert len(line) == 1 and len(points) == 3 and line[0]["properties"]["name"] == "cal"
    np.testing.assert_allclose(line[0]["geometry"]["coordinates"], np.stack([lon, lat], -1), atol=1e-10)
    assert [p["properties"]["leg"] for p in points] == ["zone 1", "transit", ""]
    # back onto the plane: pyproj's inverse of the written lon/lat
    back = np.stack(
        to_geo.transform(*np.array(line[0]["geometry"]["coordinates"]).T, direction="INVERSE"), -1
    )
    np.testing.assert_allclose(back, waypoints, atol=1e-6)


def test_plane_scenario_refuses_geojson(tmp_path):
    with pytest.raises(ValueError, match="GeoJSON needs WGS-84"):
        write_route_geojson(tmp_path / "r.geojson", [[0, 0], [1, 1]], None)


def test_read_routes_csv_and_geojson(tmp_path):
    (tmp_path / "a.csv").write_text(
        "route,x_km,y_km,flights_per_hour,speed_kt,flight_level\n"
        "north,0,0,4,450,350\nnorth,0,100,,,\nnorth,50,200,,,\neast,0,0,2.5,400,300\neast,100,0,,,\n"
    )
    routes = read_routes(tmp_path / "a.csv")
    assert [r.name for r in routes] == ["north", "east"]
    np.testing.assert_array_equal(routes[0].waypoints, [[0, 0], [0, 100], [50, 200]])
    assert routes[0].flights_per_hour == 4.0
    assert routes[0].speed_km_s == pytest.approx(450 * 1.852 / 3600, rel=1e-15)
    assert routes[1].altitude_km == pytest.approx(300 * 100 * 0.3048 / 1000, rel=1e-15)
    lonlat = [[83.0, 55.0], [84.0, 55.5], [85.0, 55.2]]
    geo = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "geometry": {"type": "Point", "coordinates": [83, 55]}, "properties": {}},
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": lonlat},
                "properties": {"name": "T1", "flights_per_hour": 6, "speed_kt": 420, "flight_level": 310},
            },
        ],
    }
    (tmp_path / "b.geojson").write_text(json.dumps(geo))
    (route,) = read_routes(tmp_path / "b.geojson", PLANE)
    fwd = pyproj.Transformer.from_crs("EPSG:4326", PLANE.crs, always_xy=True)
    np.testing.assert_allclose(route.waypoints, np.stack(fwd.transform(*np.array(lonlat).T), -1), atol=1e-9)
    assert route.name == "T1" and route.flights_per_hour == 6.0
    with pytest.raises(ValueError, match="no tangent plane"):
        read_routes(tmp_path / "b.geojson")
    (tmp_path / "c.csv").write_text("x_km,y_km\n0,0\n10,0\n")
    with pytest.raises(ValueError, match="has no 'flights_per_hour'"):
        read_routes(tmp_path / "c.csv")
    (route,) = read_routes(tmp_path / "c.csv", flights_per_hour=1, speed_kt=300, flight_level=200)
    assert route.name == "c" and route.altitude_km == pytest.approx(6.096)
    (tmp_path / "d.csv").write_text("route,x_km,y_km,speed_kt\nr,0,0,300\nr,1,1,350\n")
    with pytest.raises(ValueError, match="several values of 'speed_kt'"):
        read_routes(tmp_path / "d.csv", flights_per_hour=1, flight_level=1)
