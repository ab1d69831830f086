"""Information along flown paths, the calibration flight plan, route files and the plan-flight
command, against references written here: a plot-by-plot eq. (5) along the path, brute-force
tours, files parsed back with the json/csv modules and pyproj."""

import argparse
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
from azacc._design.flight import plan_flight, shortest_tour, tour_length
from azacc._engine.geodesy import TangentPlane
from azacc._engine.routes import leg_information, path_covariance, path_information, scan_rates
from azacc.cli.common import CLIError
from azacc.cli.flight import add_parser, run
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


@pytest.mark.slow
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


# --- more on the path information -------------------------------------------------------------


def test_short_leg_is_the_zone_model():
    # A leg of 0.2 km flown in 1000 s is a zone: geometry frozen, plots symmetric about the middle
    # (balance, eq. 7), n_k = rate × duration. Geometry varies by (0.1 km / ~100 km)² ≈ 1e-6.
    scene = _scene(coverage=False)
    centre, half = np.array([60.0, 70.0]), np.array([0.06, 0.08])
    speed, duration = 0.2e-3, 1000.0
    got = leg_information(scene, centre - half, centre + half, speed, RATES, ("azimuth", "range", "time"))
    zone = azacc.bias_information(
        scene.replace(n=RATES * duration), centre, ("azimuth", "range", "time"), velocity=2 * half / duration
    )
    _close(got, zone, 1e-5)


@pytest.mark.slow
def test_path_information_is_the_sum_of_its_legs_and_the_reference_adds_to_the_track():
    scene = _scene()
    w = np.array([[-40.0, -20.0], [80.0, 40.0], [80.0, 40.0], [30.0, 160.0]])  # a repeated waypoint
    total = path_information(scene, w, 0.2, RATES, ("azimuth", "gain"), altitude=6.0)
    legs = [
        leg_information(scene, w[i], w[i + 1], 0.2, RATES, ("azimuth", "gain"), altitude=6.0) for i in (0, 2)
    ]
    _close(total, legs[0] + legs[1], 1e-13)  # rounding (the off-diagonal entries are differences)
    # At the legs' altitude, so that their compiled program serves it (a leg of length 0 has no
    # information whatever the horizon).
    zero = leg_information(scene, w[1], w[2], 0.2, RATES, ("azimuth", "gain"), altitude=6.0)
    assert np.all(np.asarray(zero) == 0)
    ref = azacc.Reference(0.03, 1.0)  # 30 m, one report a second
    dense = dense_information(scene, w[0], w[1], 0.2, RATES, ("azimuth", "range"), 0.25, 6.0, ref)
    got = leg_information(scene, w[0], w[1], 0.2, RATES, ("azimuth", "range"), ref, altitude=6.0)
    _close(got, dense, 4 * (0.25 / 2) / (np.hypot(120.0, 60.0) / 0.2))
    # with the reference the range offsets become identifiable from one leg... at least no worse:
    plain = leg_information(scene, w[0], w[1], 0.2, RATES, ("azimuth", "range"), altitude=6.0)
    assert np.all(
        np.linalg.eigvalsh(np.asarray(got) - np.asarray(plain)) > -1e-6 * np.abs(np.asarray(got)).max()
    )


@pytest.mark.slow
def test_a_leg_no_radar_sees_has_no_information_and_no_nan():
    scene = _scene()
    far = jnp.array([[1000.0, 1000.0], [1100.0, 1000.0]])
    info = path_information(scene, far, 0.2, RATES)
    assert np.all(np.asarray(info) == 0)
    cov = path_covariance(scene, far, 0.2, RATES)
    assert np.all(np.isinf(np.diag(np.asarray(cov))))
    g = jax.jit(jax.grad(lambda w: jnp.sum(path_information(scene, w, 0.2, RATES))))(far)
    assert np.all(np.isfinite(np.asarray(g)))


@pytest.mark.slow
def test_gradient_with_respect_to_waypoints_matches_finite_differences():
    scene = _scene()  # edges crossed: the crossing points move with the waypoints
    w0 = jnp.array([[-60.0, -80.0], [100.0, 60.0], [170.0, 210.0]])

    def f(w):
        cov = path_covariance(scene, w, 0.22, RATES, ("azimuth", "range"), altitude=6.0)
        return jnp.sum(jnp.sqrt(jnp.diagonal(cov)) / jnp.array([1e-4] * 3 + [1e-2] * 3))

    g = np.asarray(jax.jit(jax.grad(f))(w0))
    f = jax.jit(f)
    h = 1e-3  # km; central differences, error O(h²) ≈ 1e-6 relative of the smooth parts
    fd = np.zeros_like(g)
    for i in range(3):
        for j in range(2):
            e = np.zeros((3, 2))
            e[i, j] = h
            fd[i, j] = (float(f(w0 + e)) - float(f(w0 - e))) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-7 * np.abs(fd).max())


def test_float32_leg_information_within_its_precision():
    # float32 (ε = 1.2e-7): the quadrature is exact to rounding, and the Schur complement's
    # cancellation (track information removed from the bias block) costs a few hundred ε here:
    # entries agree with float64 to 1e-4 relative to the matrix's size (measured 5e-6).
    s64 = _scene()
    s32 = azacc.Scene(
        np.asarray(s64.positions, np.float32),
        np.asarray(s64.sigma_range, np.float32),
        np.asarray(s64.sigma_azimuth, np.float32),
        np.ones(3, np.float32),
        max_range=np.asarray(s64.max_range, np.float32),
        min_range=np.asarray(s64.min_range, np.float32),
    )
    a = leg_information(s64, [-60.0, -80.0], [180.0, 200.0], 0.25, RATES)
    b = leg_information(
        s32, np.float32([-60, -80]), np.float32([180, 200]), np.float32(0.25), RATES.astype(np.float32)
    )
    assert b.dtype == jnp.float32
    _close(np.asarray(b, np.float64), a, 1e-4)


def test_leg_information_refuses_bad_input():
    scene = _scene()
    with pytest.raises(ValueError, match="speed must be finite and > 0"):
        leg_information(scene, [0, 0], [1, 1], 0.0, RATES)
    with pytest.raises(ValueError, match=r"rates must be a scalar or \(3,\)"):
        leg_information(scene, [0, 0], [1, 1], 0.2, [0.2, 0.2])
    with pytest.raises(ValueError, match="unknown bias kind"):
        leg_information(scene, [0, 0], [1, 1], 0.2, RATES, ("bearing",))
    with pytest.raises(ValueError, match="nodes must be a whole number ≥ 1"):
        leg_information(scene, [0, 0], [1, 1], 0.2, RATES, nodes=0)
    with pytest.raises(ValueError, match=r"waypoints must have shape \(W, 2\)"):
        path_information(scene, [[0, 0]], 0.2, RATES)


# --- tours and plans --------------------------------------------------------------------------


def brute_force_length(points, start, closed):
    best = np.inf
    for perm in itertools.permutations(range(len(points))):
        seq = [start] if start is not None else []
        seq += [points[i] for i in perm]
        if closed:
            seq.append(seq[0])
        best = min(best, sum(math.dist(a, b) for a, b in itertools.pairwise(seq)))
    return best


@pytest.mark.parametrize(
    "start, closed", [(None, False), (None, True), ((0.0, 0.0), True), ((0.0, 0.0), False)]
)
def test_shortest_tour_against_brute_force(rng, start, closed):
    for z in (1, 2, 5, 7):
        points = rng.uniform(-200, 200, (z, 2))
        order = shortest_tour(points, start, closed)
        assert sorted(order) == list(range(z))
        got = tour_length(points, order, start, closed)
        assert got == pytest.approx(brute_force_length([tuple(p) for p in points], start, closed), rel=1e-12)


def test_two_opt_finds_the_convex_tour():
    # Beyond 8 zones: on points in convex position a closed tour with no crossing is the hull's
    # order, and 2-opt leaves no crossing; so it must find the perimeter exactly.
    rng = np.random.default_rng(3)
    angles = np.sort(rng.uniform(0, 2 * np.pi, 12))
    points = np.stack([100 * np.cos(angles), 100 * np.sin(angles)], -1)
    shuffled = rng.permutation(12)
    order = shortest_tour(points[shuffled], None, closed=True)
    perimeter = float(np.sum(np.hypot(*(np.roll(points, -1, 0) - points).T)))
    assert tour_length(points[shuffled], order, None, True) == pytest.approx(perimeter, rel=1e-12)
    nn_and_two_opt = tour_length(points[shuffled], shortest_tour(points[shuffled]), None, False)
    assert nn_and_two_opt <= perimeter  # an open path is never longer than the closed tour


@pytest.mark.slow
def test_plan_flight_legs_times_and_gains():
    scene = _scene()
    zones = np.array([[60.0, 60.0], [100.0, -20.0], [20.0, 120.0]])
    base = np.array([0.0, -50.0])
    plan = plan_flight(
        scene, zones, 0.2, 9.0, base=base, rates=RATES, biases=("azimuth", "range"), leg_length=40.0
    )
    w = plan.waypoints
    assert len(w) == 2 * len(zones) + 2 and np.all(w[0] == base) and np.all(w[-1] == base)
    assert plan.leg_names.count("transit") == 4 and sorted(plan.order) == [0, 1, 2]
    for i, zone in enumerate(plan.zone_of_leg):
        if zone >= 0:  # each zone leg passes through its centre, leg_length long
            np.testing.assert_allclose((w[i] + w[i + 1]) / 2, zones[zone], atol=1e-9)
            assert math.dist(w[i], w[i + 1]) == pytest.approx(40.0, rel=1e-12)
    # the order is the shortest closed tour through the centres from the base
    assert tour_length(zones, plan.order, base, True) == pytest.approx(
        brute_force_length([tuple(z) for z in zones], tuple(base), True), rel=1e-12
    )
    np.testing.assert_allclose(plan.durations, plan.distances / 0.2, rtol=1e-14)
    assert plan.total_time == pytest.approx(plan.distances.sum() / 0.2, rel=1e-14)
    # the pooled covariance is the path's, transits included; gains are leave-one-out
    cov = path_covariance(scene, w, 0.2, RATES, ("azimuth", "range"), altitude=9.0)
    np.testing.assert_allclose(plan.covariance, cov, rtol=1e-12)
    np.testing.assert_allclose(plan.sigma.ravel(), np.sqrt(np.diag(cov)), rtol=1e-12)
    for leg in (0, 1):
        kept = [i for i in range(len(w) - 1) if i != leg]
        info = sum(
            leg_information(scene, w[i], w[i + 1], 0.2, RATES, ("azimuth", "range"), altitude=9.0)
            for i in kept
        )
        sigma = np.sqrt(np.diag(np.linalg.inv(np.asarray(info))))
        np.testing.assert_allclose(plan.gains[leg].ravel(), sigma - plan.sigma.ravel(), rtol=1e-6, atol=1e-12)
    assert np.all(plan.gains >= 0)


@pytest.mark.slow
def test_plan_flight_chooses_the_best_heading():
    # With one zone, the chosen heading's leg information has the largest scaled log det among
    # the candidates (brute force over the six headings here).
    scene = _scene(coverage=False)
    zone = np.array([[70.0, 50.0]])
    plan = plan_flight(scene, zone, 0.2, None, rates=RATES, biases=("azimuth", "range"), leg_length=80.0)
    values = []
    for h in range(6):
        a = np.radians(30 * h)
        u = 40 * np.array([np.sin(a), np.cos(a)])
        info = np.asarray(leg_information(scene, zone[0] - u, zone[0] + u, 0.2, RATES, ("azimuth", "range")))
        d = 1 / np.sqrt(np.diag(info))
        values.append(np.linalg.slogdet(info * d[:, None] * d[None, :])[1])
    assert plan.headings[0] % 180 == pytest.approx(30 * int(np.argmax(values)), abs=1e-9)


# --- the command ------------------------------------------------------------------------------


@pytest.mark.slow
def test_plan_flight_command_json_and_files(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="azacc")
    add_parser(parser.add_subparsers(dest="command"))
    prefix = tmp_path / "plan"
    args = parser.parse_args(
        [
            "plan-flight",
            "--scenario",
            "west_siberia",
            "--zone",
            "60,-60",
            "--zone",
            "150,60",
            "--zone=-20,200",
            "--speed",
            "250",
            "--flight-level",
            "200",
            "--base",
            "55.01,82.65",
            "--out",
            str(prefix),
            "--json",
            "--plot",
            str(tmp_path / "plan.png"),
            "--leg-length",
            "30",
        ]
    )
    assert run(args) == 0
    out = json.loads(capsys.readouterr().out)
    scenario = azacc.scenarios.builtin("west_siberia")
    speed = 250 * 1.852 / 3600
    zones = np.array([[60, -60], [150, 60], [-20, 200]], float)
    rates = np.asarray(scenario.sensors.p_detect) / np.asarray(scenario.sensors.scan_period)
    plan = plan_flight(
        scenario.scene,
        zones,
        speed,
        200 * 30.48 / 1000,
        base=scenario.plane.to_plane(55.01, 82.65),
        rates=rates,
        leg_length=30.0,
    )
    assert out["total_time_s"] == pytest.approx(plan.total_time, rel=1e-12)
    assert [leg["name"] for leg in out["legs"]] == list(plan.leg_names)
    assert np.all(np.isfinite(plan.sigma))  # every radar sees some leg
    for j, r in enumerate(scenario.scene.names):
        assert out["sigma"]["azimuth"][r] == pytest.approx(np.degrees(plan.sigma[0, j]), rel=1e-9)
    assert (
        (tmp_path / "plan.csv").exists()
        and (tmp_path / "plan.geojson").exists()
        and (tmp_path / "plan.png").exists()
    )
    with (tmp_path / "plan.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(plan.waypoints)
    assert float(rows[-1]["eta_s"]) == pytest.approx(plan.total_time, abs=5e-4)  # written to 1 ms
    data = json.loads((tmp_path / "plan.geojson").read_text())
    (line,) = [f for f in data["features"] if f["geometry"]["type"] == "LineString"]
    lat, lon = scenario.plane.to_geodetic(plan.waypoints)
    np.testing.assert_allclose(line["geometry"]["coordinates"], np.stack([lon, lat], -1), atol=1e-8)
    # the route file reads back as a route (with the traffic settings given as defaults)
    (route,) = read_routes(tmp_path / "plan.geojson", scenario.plane, flights_per_hour=1)
    np.testing.assert_allclose(route.waypoints, plan.waypoints, atol=1e-6)
    assert route.speed_km_s == pytest.approx(speed, rel=1e-12)


def test_plan_flight_command_errors(tmp_path):
    parser = argparse.ArgumentParser(prog="azacc")
    add_parser(parser.add_subparsers(dest="command"))
    base = ["plan-flight", "--speed", "250", "--flight-level", "200", "--out", str(tmp_path / "p")]
    with pytest.raises(CLIError, match="either --zones N"):
        run(parser.parse_args(base))
    with pytest.raises(CLIError, match="--zone: give two numbers"):
        run(parser.parse_args(base + ["--zone", "1;2"]))


def scan_instants(scene, start, end, speed, period, phase):
    """Radar k's beam crossings of the aircraft along the leg: t = φ_k + T_k (j + a_k(x(t)) / 2π),
    solved by fixed-point iteration (the azimuth turns slowly during one scan)."""
    pos = np.asarray(scene.positions)
    start, end = np.asarray(start, float), np.asarray(end, float)
    duration = np.hypot(*(end - start)) / speed
    velocity = (end - start) / duration
    out = []
    for k in range(len(pos)):
        times = []
        for j in range(-2, int(duration / period[k]) + 3):
            t = phase[k] + period[k] * j
            for _ in range(20):
                d = start + velocity * t - pos[k]
                t = phase[k] + period[k] * (j + (np.arctan2(d[0], d[1]) % (2 * np.pi)) / (2 * np.pi))
            if 0 <= t < duration:
                times.append(t)
        out.append(np.array(times))
    return out


def test_leg_information_against_the_scan_by_scan_sum_of_rotating_radars():
    # Eq. (5) over the plots a real rotating radar makes (one per scan, when its beam sweeps the
    # aircraft), each with probability P_d. The integral at rate P_d / T differs from that sum by
    # the partial scans at the two ends (≤ one plot each per radar) and by the beam's speed over
    # the aircraft changing the spacing (relative ≈ T |da/dt| / 2π ≲ 1e-3 here): relative
    # ≲ 2 T_max / duration + 1e-3 ≈ 0.012 for 10 s scans over 1840 s.
    scene = _scene(coverage=False)
    start, end, speed = np.array([20.0, -30.0]), np.array([120.0, 150.0]), 0.112
    period, phase, p_d = np.array([5.0, 6.0, 10.0]), np.array([0.0, 2.5, 7.0]), np.array([0.97, 0.9, 0.95])
    kinds = ("azimuth", "range")
    m, q = 3, 2
    pos, sr, sa = np.asarray(scene.positions), np.asarray(scene.sigma_range), np.asarray(scene.sigma_azimuth)
    duration = np.hypot(100.0, 180.0) / speed
    velocity = (end - start) / duration
    f = np.zeros((4 + q * m, 4 + q * m))
    for k, times in enumerate(scan_instants(scene, start, end, speed, period, phase)):
        for t in times:
            d = start + velocity * t - pos[k]
            r = np.hypot(*d)
            e1 = d / r
            e2 = np.array([e1[1], -e1[0]])
            w = np.outer(e1, e1) / sr[k] ** 2 + np.outer(e2, e2) / (r * sa[k]) ** 2
            jac = np.zeros((2, 4 + q * m))
            jac[:, :2], jac[:, 2:4] = np.eye(2), (t - duration / 2) * np.eye(2)
            jac[:, 4 + k], jac[:, 4 + m + k] = r * e2, e1
            f += p_d[k] * jac.T @ w @ jac
    dense = f[4:, 4:] - f[4:, :4] @ np.linalg.solve(f[:4, :4], f[:4, 4:])
    rates = scan_rates(azacc.Scans.make(scene, period, phase, p_d))
    np.testing.assert_allclose(rates, p_d / period, rtol=1e-15)
    got = leg_information(scene, start, end, speed, rates, kinds)
    _close(got, dense, 2 * period.max() / duration + 1e-3)


@pytest.mark.slow
def test_plan_flight_command_finds_zones_through_optimise_zones(tmp_path, capsys, monkeypatch):
    # The wiring of --zones N: optimise_zones is called with the scenario's scene, the bounds,
    # N, the kinds and the altitude, and its .zones are flown (a stub here: the optimiser has its
    # own tests).
    import azacc._design.campaign

    calls = {}

    class Found:
        zones = np.array([[40.0, 30.0], [120.0, 90.0]])

    def stub(scene, bounds, count, biases, **kw):
        calls.update(bounds=bounds, count=count, biases=biases, altitude=kw["altitude"])
        return Found()

    monkeypatch.setattr(azacc._design.campaign, "optimise_zones", stub)
    parser = argparse.ArgumentParser(prog="azacc")
    add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(
        ["plan-flight", "--zones", "2", "--speed", "200", "--flight-level", "100", "--json"]
        + ["--bounds", "0", "200", "0", "150", "--biases", "azimuth,range", "--out", str(tmp_path / "p")]
    )
    assert run(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert calls == {
        "bounds": (0.0, 200.0, 0.0, 150.0),
        "count": 2,
        "biases": ("azimuth", "range"),
        "altitude": 3.048,
    }
    assert out["zones_km"] == Found.zones.tolist() and out["zones_found"]
    assert (tmp_path / "p.csv").exists() and not (tmp_path / "p.geojson").exists()  # a plane scenario
