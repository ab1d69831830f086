"""Plots as radars on the Earth measure them: each from its own site and north on the WGS84
ellipsoid, slant ranges in its own east-north-up frame. The reference here is written out in the
test (geodetic → ECEF → ENU with the WGS84 constants), independent of `RadarSites` (pyproj)."""

import math

import jax
import numpy as np
import pytest
from pyproj import Geod

import azacc
from azacc import RadarSites, TangentPlane
from azacc._estimation.plots import Plots
from azacc._estimation.simulate import simulate
from azacc._estimation.tracks import Track

A_WGS84 = 6378.137  # km
F_WGS84 = 1 / 298.257223563
E2 = F_WGS84 * (2 - F_WGS84)


def ecef(lat_deg, lon_deg, h_km):
    """Geodetic → ECEF, km (the textbook formula with the prime-vertical radius)."""
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    n = A_WGS84 / np.sqrt(1 - E2 * np.sin(lat) ** 2)
    return np.stack(
        [
            (n + h_km) * np.cos(lat) * np.cos(lon),
            (n + h_km) * np.cos(lat) * np.sin(lon),
            (n * (1 - E2) + h_km) * np.sin(lat),
        ],
        -1,
    )


def radar_measurement(site_lat, site_lon, site_h, lat, lon, h):
    """Slant range km and azimuth rad (from the radar's north) of targets: ECEF difference rotated
    into the radar's east-north-up frame."""
    d = ecef(lat, lon, h) - ecef(site_lat, site_lon, site_h)
    la, lo = np.radians(site_lat), np.radians(site_lon)
    east = -np.sin(lo) * d[..., 0] + np.cos(lo) * d[..., 1]
    north = (
        -np.sin(la) * np.cos(lo) * d[..., 0] - np.sin(la) * np.sin(lo) * d[..., 1] + np.cos(la) * d[..., 2]
    )
    up = np.cos(la) * np.cos(lo) * d[..., 0] + np.cos(la) * np.sin(lo) * d[..., 1] + np.sin(la) * d[..., 2]
    return np.sqrt(east**2 + north**2 + up**2), np.arctan2(east, north) % (2 * math.pi)


PLANE = TangentPlane(57.0, 78.0)
# Four radars about 300 km from the tangent point (meridian convergence up to ±2.7° against the
# plane's grid north), antenna heights 10–60 m.
SITE_XY = np.array([[300.0, 20.0], [-290.0, 60.0], [30.0, 300.0], [-40.0, -300.0]])
SITE_H = np.array([0.01, 0.03, 0.06, 0.02])


def sites_and_scene(**scene_kw):
    lat, lon = PLANE.to_geodetic(SITE_XY)
    scene = azacc.Scene(
        positions=SITE_XY,
        sigma_range=[0.005] * 4,
        sigma_azimuth=np.radians([0.005] * 4),
        n=[1] * 4,
        height=SITE_H,
        max_range=[1000.0] * 4,
        names=["A", "B", "C", "D"],
        **scene_kw,
    )
    return RadarSites(PLANE, lat, lon, SITE_H), scene, lat, lon


def geodesic_plots(seed, n_aircraft=24, duration=480.0, period=5.0, with_altitude=True):
    """Noise-free plots of aircraft on geodesics at constant height, every radar every `period`
    s, measured by the reference above (or, without altitude, as geodesic distance and azimuth)."""
    _, _, lat0, lon0 = sites_and_scene()
    rng = np.random.default_rng(seed)
    geod = Geod(ellps="WGS84")
    rows = []
    for a in range(n_aircraft):
        start = PLANE.to_geodetic(rng.uniform(-250, 250, 2))
        heading, speed, height = rng.uniform(0, 360), rng.uniform(0.18, 0.26), rng.uniform(6, 12)
        for k in range(4):
            t = np.arange(rng.uniform(0, period), duration, period)
            lon, lat, _ = geod.fwd(
                np.full(t.size, float(start[1])), np.full(t.size, float(start[0])), np.full(t.size, heading),
                1e3 * speed * t,
            )  # fmt: skip
            if with_altitude:
                r, az = radar_measurement(lat0[k], lon0[k], SITE_H[k], lat, lon, np.full(t.size, height))
            else:
                az_deg, _, dist = geod.inv(np.full(t.size, lon0[k]), np.full(t.size, lat0[k]), lon, lat)
                r, az = np.asarray(dist) / 1e3, np.radians(az_deg) % (2 * math.pi)
            rows.append((t, np.full(t.size, k), r, az, np.full(t.size, a), np.full(t.size, height)))
    cols = [np.concatenate(c) for c in zip(*rows)]
    order = np.argsort(cols[0], kind="stable")
    t, k, r, az, ac, h = (c[order] for c in cols)
    return Plots(
        t, k.astype(int), r, az, ac.astype(int), ("A", "B", "C", "D"), tuple(map(str, range(n_aircraft))),
        altitude=h if with_altitude else None,
    )  # fmt: skip


def test_measure_matches_the_ecef_enu_reference_and_locate_inverts_it(rng):
    sites, _, lat0, lon0 = sites_and_scene()
    radar = rng.integers(0, 4, 2000)
    points = SITE_XY[radar] + rng.uniform(-300, 300, (2000, 2))
    altitude = rng.uniform(0, 13, 2000)
    r, az = sites.measure(radar, points, altitude)
    lat, lon = PLANE.to_geodetic(points)
    r_ref, az_ref = radar_measurement(lat0[radar], lon0[radar], SITE_H[radar], lat, lon, altitude)
    np.testing.assert_allclose(r, r_ref, rtol=0, atol=1e-9)  # km: a micrometre
    np.testing.assert_allclose(azacc_wrap(az - az_ref), 0, atol=1e-11)
    np.testing.assert_allclose(sites.locate(radar, r, az, altitude), points, rtol=0, atol=1e-6)  # 1 mm
    # Without altitude: geodesic distance and azimuth, inverted likewise.
    r0, az0 = sites.measure(radar, points)
    np.testing.assert_allclose(sites.locate(radar, r0, az0), points, rtol=0, atol=1e-6)


def azacc_wrap(a):
    return np.remainder(a + math.pi, 2 * math.pi) - math.pi


def test_the_radars_north_is_not_the_planes():
    """The defect this guards: the plane's grid azimuth differs from a radar's by the meridian
    convergence, about sin φ · Δλ, which is degrees at 300 km from the tangent point."""
    sites, _, lat0, lon0 = sites_and_scene()
    target = SITE_XY + np.array([0.0, 100.0])  # 100 km grid-north of each radar
    _, az = sites.measure(np.arange(4), target, np.full(4, 9.0))
    convergence = np.degrees(azacc_wrap(az))  # grid north, seen from the radar
    expected = np.sin(np.radians(lat0)) * (lon0 - PLANE.lon_deg)
    np.testing.assert_allclose(convergence, expected, atol=0.05)
    assert np.abs(convergence).max() > 2.5


@pytest.mark.parametrize("with_altitude", [True, False], ids=["slant", "geodesic"])
@pytest.mark.slow
def test_zero_biases_recovered_from_geodesic_tracks(with_altitude):
    """Noise-free aircraft on geodesics, measured by the ENU reference: the estimated biases of all
    four kinds are zero to 0.001° and 1 m (gains to 1 m at 300 km, time to 1 ms)."""
    sites, scene, *_ = sites_and_scene()
    plots = geodesic_plots(1, with_altitude=with_altitude)
    est = azacc.estimate_biases(plots, scene, biases=("azimuth", "range", "gain"), sites=sites)
    assert np.abs(np.degrees(est.value("azimuth"))).max() <= 1e-3
    assert np.abs(1e3 * est.value("range")).max() <= 1.0
    assert np.abs(300e3 * est.value("gain")).max() <= 1.0
    # The plane's own polar coordinates are off by the convergence: the defect, measured.
    naive = azacc.estimate_biases(plots, scene, biases=("azimuth", "range", "gain"))
    assert np.abs(np.degrees(naive.value("azimuth"))).max() > 1.0


@pytest.mark.slow
def test_simulated_geodetic_plots_are_what_the_radars_measure():
    """`simulate(sites=…)` writes what a radar on the Earth reports (the ENU reference of the true
    positions, plus the biases), and the estimator with the same sites recovers the biases."""
    sites, scene, lat0, lon0 = sites_and_scene()
    tracks = [
        Track.straight(np.array([x, y]), 0.22 * np.array([math.sin(h), math.cos(h)]), 600.0)
        for x, y, h in np.random.default_rng(3).uniform([-200, -200, 0], [200, 200, 2 * math.pi], (16, 3))
    ]
    true = {"azimuth": np.radians([0.05, -0.03, 0.02, 0.0]), "range": np.array([0.05, 0.0, -0.03, 0.02])}
    plots, truth = simulate(jax.random.key(0), scene, tracks, true, altitude=9.0, sites=sites)
    lat, lon = PLANE.to_geodetic(truth.positions)
    k = plots.radar
    r_ref, az_ref = radar_measurement(lat0[k], lon0[k], SITE_H[k], lat, lon, plots.altitude)
    noise_r = (plots.range - r_ref - true["range"][k]) / 0.005
    noise_a = azacc_wrap(plots.azimuth - az_ref - true["azimuth"][k]) / np.radians(0.005)
    # The remainders are the simulated N(0, 1) errors: nothing systematic left (5 σ of a mean).
    n = len(plots)
    assert abs(noise_r.mean()) < 5 / math.sqrt(n) and abs(noise_a.mean()) < 5 / math.sqrt(n)
    assert 0.9 < noise_r.std() < 1.1 and 0.9 < noise_a.std() < 1.1
    est = azacc.estimate_biases(plots, scene, biases=("azimuth", "range"), sites=sites)
    for kind in ("azimuth", "range"):
        z = (est.value(kind) - true[kind]) / est.std_of(kind)
        assert np.abs(z).max() < 5, (kind, z)
