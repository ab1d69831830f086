"""Opportunity traffic: the forecast against Monte Carlo estimation of simulated traffic, the
hourly information against a plot-by-plot sum written here, σ ∝ 1/√t, hours to target, targets,
routes from a plot file's tracks, and the command's JSON."""

import argparse
import csv
import itertools
import json
import math

import jax
import jax.numpy as jnp
import jax.random as jr
import numpy as np
import pytest
from scipy import stats

import azacc
from azacc._design.traffic import (
    hourly_information,
    parse_target,
    parse_targets,
    routes_from_plots,
    time_to_target,
    traffic_information,
)
from azacc.cli import traffic as traffic_cli
from azacc.cli.common import CLIError
from azacc.io.routes import Route

from .helpers import one_line_error

NAMES = ("A", "B", "C")
PERIODS = np.array([5.0, 10.0, 6.0])  # s; P_d = 1, so the rates are 1 / T
RATES = 1 / PERIODS


def _scene(**coverage):
    return azacc.Scene(
        [[0.0, 0.0], [180.0, 40.0], [60.0, 200.0]],
        [0.05, 0.07, 0.1],
        np.radians([0.05, 0.08, 0.12]),
        [1.0, 1.0, 1.0],
        NAMES,
        **coverage,
    )


ROUTES = [
    Route("SW-NE", np.array([[-60.0, -80.0], [220.0, 260.0]]), 2.0, 0.25, None),
    Route("W-E", np.array([[-80.0, 120.0], [260.0, 100.0]]), 2.0, 0.25, None),
    Route("dogleg", np.array([[100.0, -60.0], [120.0, 120.0], [-40.0, 230.0]]), 1.0, 0.22, None),
]


def dense_information(scene, waypoints, speed, rates, dt=1.0):
    """Azimuth and range biases of one flight, eq. (5) written literally in NumPy: a plot of every
    radar at each instant (j + 1/2) dt of each leg, weighted by rate × dt, with its own geometry
    (range e_1, azimuth e_2 / r rows of the Jacobian), each leg's (x0, v) eliminated."""
    pos = np.asarray(scene.positions)
    sr, sa = np.asarray(scene.sigma_range), np.asarray(scene.sigma_azimuth)
    m = len(pos)
    total = np.zeros((2 * m, 2 * m))
    for start, end in itertools.pairwise(waypoints):
        duration = np.hypot(*(end - start)) / speed
        count = round(duration / dt)
        t = (np.arange(count) + 0.5) * duration / count
        f = np.zeros((4 + 2 * m, 4 + 2 * m))
        for ti in t:
            x = start + (end - start) * ti / duration
            for k in range(m):
                d = x - pos[k]
                r = np.hypot(*d)
                e1, e2 = d / r, np.array([d[1], -d[0]]) / r
                rows = np.zeros((2, 4 + 2 * m))
                rows[0, :2], rows[0, 2:4] = e1 / sr[k], (ti - duration / 2) * e1 / sr[k]
                rows[1, :2], rows[1, 2:4] = e2 / (r * sa[k]), (ti - duration / 2) * e2 / (r * sa[k])
                rows[1, 4 + k] = 1 / sa[k]  # azimuth bias
                rows[0, 4 + m + k] = 1 / sr[k]  # range offset
                f += rates[k] * duration / count * rows.T @ rows
        total += f[4:, 4:] - f[4:, :4] @ np.linalg.solve(f[:4, :4], f[:4, 4:])
    return total


def test_hourly_information_is_the_flights_sum_of_a_plot_by_plot_reference():
    scene = _scene()
    info = traffic_information(scene, ROUTES, RATES, ("azimuth", "range"))
    reference = sum(
        r.flights_per_hour * dense_information(scene, r.waypoints, r.speed_km_s, RATES) for r in ROUTES
    )
    # Midpoint rule on a smooth integrand (no coverage edges), 1 s steps over legs of 15–30 min:
    # relative error O((dt / duration)²) < 1e-5.
    np.testing.assert_allclose(info.per_hour, reference, rtol=1e-5, atol=1e-5 * np.abs(reference).max())
    np.testing.assert_allclose(info.contributions.sum(0), info.per_hour, rtol=1e-12)


@pytest.mark.slow
def test_sigma_after_one_hour_is_differentiable_with_respect_to_the_sites():
    scene = _scene()
    np.testing.assert_allclose(
        hourly_information(scene, ROUTES, RATES),
        traffic_information(scene, ROUTES, RATES).per_hour,
        rtol=1e-12,
    )

    def sigma(positions, k):
        info = hourly_information(scene.replace(positions=positions), ROUTES, RATES)
        return jnp.sqrt(jnp.linalg.inv(info)[k, k])

    positions = np.asarray(scene.positions)
    h = 1e-2  # km: central differences err by O(h²) relative to a site 100 km away, ~1e-8
    for k in range(len(NAMES)):
        grad = np.asarray(jax.grad(sigma)(jnp.asarray(positions), k))
        assert np.all(np.isfinite(grad))
        fd = np.zeros_like(positions)
        for i in range(positions.shape[0]):
            for a in range(2):
                step = np.zeros_like(positions)
                step[i, a] = h
                fd[i, a] = (float(sigma(positions + step, k)) - float(sigma(positions - step, k))) / (2 * h)
        np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def _simulated_tracks(routes, hours):
    """Every flight of `hours` of traffic, each leg its own track (the model's tracks), started
    at staggered instants so that the flights see the scans at different phases."""
    tracks = []
    for route in routes:
        flights = round(route.flights_per_hour * hours)
        for i in range(flights):
            t0 = 3600.0 * i / route.flights_per_hour + 37.0 * len(tracks)
            for a, b in zip(route.waypoints[:-1], route.waypoints[1:]):
                leg = azacc.Track.from_waypoints(np.stack([a, b]), route.speed_km_s, t0)
                tracks.append(leg)
                t0 = leg.end
    return tracks


@pytest.mark.slow
def test_forecast_against_monte_carlo_estimation():
    scene = _scene()
    hours = 1.0
    forecast = time_to_target(traffic_information(scene, ROUTES, RATES))
    predicted = forecast.sigma_after(hours)[0] ** 2
    scans = azacc.Scans.make(scene, scan_period=PERIODS, phase=[0.0, 2.5, 1.5], p_detect=1.0)
    tracks = _simulated_tracks(ROUTES, hours)
    truth = np.radians([0.1, -0.2, 0.15])
    runs = 120
    errors, crb = [], []
    for seed in range(runs):
        plots, _ = azacc.simulate(jr.key(seed), scene, tracks, truth, scans)
        estimate = azacc.estimate_biases(plots, scene)
        errors.append(estimate.biases - truth)
        crb.append(estimate.std**2)
    errors = np.array(errors)
    # The estimator's own Cramér–Rao bound on the realised plots: the expected counts of the
    # forecast differ from the scans' by at most one plot per radar at each end of a leg of
    # ≥ 120 plots, and the plots fall at the scan instants rather than evenly: ≤ 2 %.
    np.testing.assert_allclose(np.mean(crb, 0), predicted, rtol=0.02)
    # The sample variance: (R − 1) s² / σ² ~ χ²(R − 1); each radar within the two-sided
    # 1 − 1e-3 / 3 range (Bonferroni over the radars).
    alpha = 1e-3 / len(NAMES)
    lo, hi = stats.chi2.ppf([alpha / 2, 1 - alpha / 2], runs - 1)
    ratio = (runs - 1) * errors.var(0, ddof=1) / predicted
    assert np.all((lo < ratio) & (ratio < hi)), (ratio, lo, hi)
    # And unbiased: the mean error within its standard error's normal quantile.
    z = stats.norm.ppf(1 - alpha / 2)
    assert np.all(np.abs(errors.mean(0)) < z * np.sqrt(predicted / runs))


@pytest.mark.slow
def test_the_forecast_is_the_estimators_bound_across_coverage_edges():
    # Radars that lose the aircraft part of the way: the forecast integrates each radar over its
    # own cover, the simulator plots only there. Each leg end and coverage crossing shifts a
    # radar's count by a fraction of a plot (the scan's phase); about twenty of them against
    # ≥ 600 plots per radar: ≤ 2 %.
    scene = _scene(max_range=[150.0, 200.0, 160.0], min_range=[1.0, 1.0, 1.0])
    predicted = time_to_target(traffic_information(scene, ROUTES, RATES)).sigma_1h[0]
    scans = azacc.Scans.make(scene, scan_period=PERIODS, phase=[0.0, 2.5, 1.5], p_detect=1.0)
    plots, _ = azacc.simulate(jr.key(0), scene, _simulated_tracks(ROUTES, 1.0), np.zeros(3), scans)
    assert np.bincount(plots.radar).min() >= 600
    # Fewer plots than without the edges: the edges matter here.
    assert np.all(predicted > time_to_target(traffic_information(_scene(), ROUTES, RATES)).sigma_1h[0] * 1.05)
    np.testing.assert_allclose(azacc.estimate_biases(plots, scene).std ** 2, predicted**2, rtol=0.02)


def test_sigma_falls_as_one_over_the_root_of_time_and_hours_to_target():
    scene = _scene()
    info = traffic_information(scene, ROUTES, RATES)
    target = math.radians(0.001)
    forecast = time_to_target(info, {"azimuth": target})
    sigma = forecast.sigma_1h[0]
    np.testing.assert_allclose(forecast.sigma_after(4.0)[0], sigma / 2, rtol=1e-12)
    np.testing.assert_allclose(forecast.sigma_after(0.25)[0], 2 * sigma, rtol=1e-12)
    hours = forecast.hours["azimuth"]
    np.testing.assert_allclose(hours, (sigma / target) ** 2, rtol=1e-12)
    for k in range(len(NAMES)):  # after the hours to target, σ is the target
        np.testing.assert_allclose(forecast.sigma_after(hours[k])[0, k], target, rtol=1e-12)
    assert forecast.weakest["azimuth"] == NAMES[int(np.argmax(hours))]
    # Twice the traffic is the information of two hours: σ / √2.
    doubled = [Route(r.name, r.waypoints, 2 * r.flights_per_hour, r.speed_km_s, None) for r in ROUTES]
    again = time_to_target(traffic_information(scene, doubled, RATES), {"azimuth": target})
    np.testing.assert_allclose(again.sigma_1h, forecast.sigma_after(2.0), rtol=1e-10)
    np.testing.assert_allclose(again.hours["azimuth"], hours / 2, rtol=1e-10)
    # σ(1 h) is the square root of the diagonal of the hour's information inverse.
    np.testing.assert_allclose(sigma, np.sqrt(np.diag(np.linalg.inv(info.per_hour))), rtol=1e-9)
    # The routes' shares of each bias's variance add to 1; a route flown 0 times has none.
    np.testing.assert_allclose(forecast.share.sum(0), 1.0, rtol=1e-9)
    quiet = [*ROUTES, Route("quiet", np.array([[0.0, 100.0], [100.0, 0.0]]), 0.0, 0.25, None)]
    shares = time_to_target(traffic_information(scene, quiet, RATES)).share
    np.testing.assert_array_equal(shares[-1], 0.0)
    np.testing.assert_allclose(shares[:-1], forecast.share, rtol=1e-9)


def test_a_radar_that_sees_no_route_never_gets_there_and_the_others_do():
    scene = azacc.Scene(
        [[0.0, 0.0], [180.0, 40.0], [60.0, 200.0], [900.0, 900.0]],
        [0.05, 0.07, 0.1, 0.07],
        np.radians([0.05, 0.08, 0.12, 0.08]),
        [1.0] * 4,
        (*NAMES, "FAR"),
        max_range=[400.0, 400.0, 400.0, 100.0],
    )
    rates = np.r_[RATES, 0.1]
    forecast = time_to_target(traffic_information(scene, ROUTES, rates), {"azimuth": math.radians(0.001)})
    assert np.isinf(forecast.sigma_1h[0, 3]) and np.isinf(forecast.hours["azimuth"][3])
    assert np.all(np.isfinite(forecast.sigma_1h[0, :3]))
    assert forecast.weakest["azimuth"] == "FAR"
    assert any("'FAR'" in reason for reason in forecast.reasons)
    row = next(r for r in forecast.as_dict()["radars"] if r["radar"] == "FAR")
    assert row["identifiable"] is False and math.isinf(row["hours_to_target"])
    # The others are those of the scene without FAR (it adds no information).
    alone = time_to_target(traffic_information(_scene(max_range=[400.0] * 3), ROUTES, RATES))
    np.testing.assert_allclose(forecast.sigma_1h[0, :3], alone.sigma_1h[0], rtol=1e-9)


def test_a_common_time_offset_is_never_estimable_and_the_azimuths_still_are():
    # Radar plots alone: the same time offset of every radar is the track's own timing.
    forecast = time_to_target(
        traffic_information(_scene(), ROUTES, RATES, ("azimuth", "time")), {"azimuth": 1e-5, "time": 1e-3}
    )
    assert np.all(np.isinf(forecast.sigma_1h[1])) and np.all(np.isinf(forecast.hours["time"]))
    assert any("common time offset" in reason for reason in forecast.reasons), forecast.reasons
    # The azimuth biases have no part in that null space: estimable, and as without "time" or
    # worse (estimating more kinds never helps).
    assert np.all(np.isfinite(forecast.sigma_1h[0]))
    alone = time_to_target(traffic_information(_scene(), ROUTES, RATES)).sigma_1h[0]
    assert np.all(forecast.sigma_1h[0] >= alone * (1 - 1e-9))
    # A reference sensor (ADS-B at 1 report/s, 30 m) fixes the timing: every σ finite.
    adsb = azacc.Reference(0.03, 1.0)
    fixed = time_to_target(traffic_information(_scene(), ROUTES, RATES, ("azimuth", "time"), adsb))
    assert np.all(np.isfinite(fixed.sigma_1h)) and not fixed.reasons


@pytest.mark.parametrize(
    ("text", "kind", "value"),
    [
        ("0.01deg", "azimuth", math.radians(0.01)),
        ("0.6arcmin", "azimuth", math.radians(0.01)),
        ("0.2mrad", "azimuth", 2e-4),
        ("20m", "range", 0.02),
        ("0.02km", "range", 0.02),
        ("5ppm", "gain", 5e-6),
        ("2ms", "time", 2e-3),
        (" 1.5e-3 s ", "time", 1.5e-3),
    ],
)
def test_targets_parse_with_their_units(text, kind, value):
    got_kind, got = parse_target(text)
    assert got_kind == kind
    assert got == pytest.approx(value, rel=1e-12)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("0.01", "has no unit"),
        ("0.01 degrees", "unknown unit 'degrees'"),
        ("-5m", "positive"),
        ("0ppm", "positive"),
        ("infdeg", "not a number with a unit"),
        ("deg", "not a number with a unit"),
        ("1e999m", "positive"),
    ],
)
def test_bad_targets_say_what_is_allowed(text, match):
    with pytest.raises(ValueError, match=match):
        parse_target(text)


def test_one_target_per_kind_and_only_for_kinds_estimated():
    assert parse_targets(["0.01deg", "20m"]) == {"azimuth": math.radians(0.01), "range": 0.02}
    assert parse_targets(None) == {}
    with pytest.raises(ValueError, match="already given"):
        parse_targets(["0.01deg", "1mrad"])
    info = traffic_information(_scene(), ROUTES, RATES)
    with pytest.raises(ValueError, match="range biases are not estimated"):
        time_to_target(info, {"range": 0.02})
    with pytest.raises(ValueError, match=r"flights_per_hour must be finite, ≥ 0 and at most 3600"):
        traffic_information(_scene(), [Route("x", ROUTES[0].waypoints, -1.0, 0.25, None)], RATES)
    with pytest.raises(ValueError, match=r"route 'x': speed must be finite and > 0"):
        traffic_information(_scene(), [Route("x", ROUTES[0].waypoints, 1.0, 0.0, None)], RATES)
    with pytest.raises(ValueError, match="at least one route"):
        traffic_information(_scene(), [], RATES)


def _recording(scene, seed=3):
    scans = azacc.Scans.make(scene, scan_period=PERIODS, p_detect=1.0)
    tracks = [
        azacc.Track.straight([-60.0, -80.0], [0.18, 0.2], 1500.0, t0=0.0),
        azacc.Track.straight([260.0, 100.0], [-0.25, 0.01], 1200.0, t0=600.0),
    ]
    return azacc.simulate(jr.key(seed), scene, tracks, np.zeros(3), scans)


def test_routes_from_the_tracks_of_a_plot_file():
    scene = _scene()
    plots, truth = _recording(scene)
    routes = routes_from_plots(plots, scene)
    assert [r.name for r in routes] == ["1", "2"]
    duration = plots.time.max() - plots.time.min()
    for a, route in enumerate(routes):
        rows = np.flatnonzero(plots.aircraft == a)
        first, last = rows[np.argmin(plots.time[rows])], rows[np.argmax(plots.time[rows])]
        # The end points of a straight line fitted to n plots: variance ≤ 4 σ_p² / n per axis
        # (σ_p the largest plot error); 5 standard deviations.
        sigma_p = np.max(
            np.hypot(
                np.asarray(scene.sigma_range)[plots.radar[rows]],
                plots.range[rows] * np.asarray(scene.sigma_azimuth)[plots.radar[rows]],
            )
        )
        tolerance = 5 * 2 * sigma_p / math.sqrt(rows.size)
        np.testing.assert_allclose(route.waypoints[0], truth.positions[first], atol=tolerance)
        np.testing.assert_allclose(route.waypoints[1], truth.positions[last], atol=tolerance)
        true_speed = np.hypot(*truth.tracks[a].points[1] - truth.tracks[a].points[0]) / (
            truth.tracks[a].end - truth.tracks[a].start
        )
        span = plots.time[rows].max() - plots.time[rows].min()
        assert route.speed_km_s == pytest.approx(
            true_speed, abs=5 * sigma_p * math.sqrt(12 / rows.size) / span
        )
        assert route.flights_per_hour == pytest.approx(3600 / duration, rel=1e-12)
        assert route.altitude_km is None
    # Legs of at most 600 s: the first aircraft (1500 s) flies three, named 1, 1/2, 1/3.
    legs = routes_from_plots(plots, scene, leg_duration=600.0)
    assert [r.name for r in legs][:3] == ["1", "1/2", "1/3"]
    # An aircraft with too few plots to fix a leg is left out; the others stay.
    first_three = np.flatnonzero(plots.aircraft == 1)[:3]
    short = plots.select((plots.aircraft == 0) | np.isin(np.arange(len(plots)), first_three))
    kept = routes_from_plots(short, scene)
    assert [r.name for r in kept] == ["1"]
    np.testing.assert_allclose(kept[0].waypoints, routes[0].waypoints, rtol=1e-12)
    with pytest.raises(ValueError, match="no aircraft has the 4 plots"):
        routes_from_plots(plots.select(np.isin(np.arange(len(plots)), first_three)), scene)
    with pytest.raises(ValueError, match="lasts no time"):
        routes_from_plots(plots.select(plots.time == plots.time[0]), scene)


def _parser():
    root = argparse.ArgumentParser(prog="azacc")
    traffic_cli.add_parser(root.add_subparsers(dest="command"))
    return root


def _route_csv(path):
    with path.open("w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["route", "x_km", "y_km", "flights_per_hour", "speed_kt", "flight_level"])
        for route in ROUTES:
            for x, y in route.waypoints:
                out.writerow([route.name, x, y, route.flights_per_hour, route.speed_km_s * 3600 / 1.852, 300])
    return path


def _scenario_file(path):
    lines = []
    for k, name in enumerate(NAMES):
        x, y = np.asarray(_scene().positions)[k]
        lines += [
            "[[radar]]",
            f'name = "{name}"',
            f"x_km = {x}",
            f"y_km = {y}",
            f"sigma_range_m = {1000 * float(_scene().sigma_range[k])}",
            f"sigma_azimuth_deg = {math.degrees(float(_scene().sigma_azimuth[k]))}",
            f"scan_period_s = {PERIODS[k]}",
            "window_s = 300.0",
            "sac = 1",
            f"sic = {k + 1}",
            "",
        ]
    path.write_text("\n".join(lines))
    return path


@pytest.mark.slow
def test_cli_json_is_the_library_forecast(tmp_path, capsys):
    scenario = _scenario_file(tmp_path / "s.toml")
    routes = _route_csv(tmp_path / "routes.csv")
    args = _parser().parse_args(
        ["traffic", "--scenario", str(scenario), "--routes", str(routes), "--target", "0.001deg", "--json"]
    )
    assert traffic_cli.run(args) == 0
    out = json.loads(capsys.readouterr().out)
    flown = azacc.io.routes.read_routes(routes)
    expected = time_to_target(
        traffic_information(_scene(), flown, RATES), {"azimuth": math.radians(0.001)}
    ).as_dict()
    assert out["kinds"] == ["azimuth"] and out["source"] == "routes"
    assert out["flights_per_hour"] == pytest.approx(5.0)
    for got, want in zip(out["radars"], expected["radars"]):
        assert got["radar"] == want["radar"]
        assert got["sigma_1h"] == pytest.approx(want["sigma_1h"], rel=1e-12)
        assert got["hours_to_target"] == pytest.approx(want["hours_to_target"], rel=1e-12)
        assert got["target"] == pytest.approx(0.001)
    assert out["weakest"] == expected["weakest"]
    # The table says the same numbers, and a figure is drawn.
    figure = tmp_path / "traffic.png"
    args = _parser().parse_args(
        [
            "traffic",
            "--scenario",
            str(scenario),
            "--routes",
            str(routes),
            "--target",
            "0.001deg",
            "--plot",
            str(figure),
        ]
    )
    assert traffic_cli.run(args) == 0
    table = capsys.readouterr().out
    weakest = expected["weakest"]["azimuth"]
    hours = next(r["hours_to_target"] for r in expected["radars"] if r["radar"] == weakest)
    assert f"weakest for azimuth: {weakest}, {hours:.3g} h to the target" in table
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # A common time offset: never from radar plots alone, and with ADS-B on board it is fixed.
    base = ["traffic", "--scenario", str(scenario), "--routes", str(routes), "--biases", "azimuth,time"]
    assert traffic_cli.run(_parser().parse_args([*base, "--target", "5ms"])) == 0
    table = capsys.readouterr().out
    assert "time: no radar's bias can be estimated" in table and "never: a common time offset" in table
    assert traffic_cli.run(_parser().parse_args([*base, "--reference", "30", "1", "--json"])) == 0
    fixed = json.loads(capsys.readouterr().out)
    assert fixed["reference"] == {"sigma_m": 30.0, "rate_hz": 1.0} and not fixed["reasons"]
    expected = time_to_target(
        traffic_information(_scene(), flown, RATES, ("azimuth", "time"), azacc.Reference(0.03, 1.0))
    ).as_dict()
    for got, want in zip(fixed["radars"], expected["radars"]):
        assert got["sigma_1h"] == pytest.approx(want["sigma_1h"], rel=1e-12)


def test_cli_routes_from_a_plot_file_and_its_errors(tmp_path, capsys):
    scenario = _scenario_file(tmp_path / "s.toml")
    plots, _ = _recording(_scene())
    plot_file = plots.to_csv(tmp_path / "plots.csv")
    args = _parser().parse_args(
        ["traffic", "--scenario", str(scenario), "--routes", str(plot_file), "--json"]
    )
    assert traffic_cli.run(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["source"] == "plots" and [r["name"] for r in out["routes"]] == ["1", "2"]
    assert all(r["hours_to_target"] is None and r["sigma_1h"] > 0 for r in out["radars"])
    # An ASTERIX recording of the same plots: the same two tracks (named by aircraft address).
    from azacc.io.asterix import write_recording

    recording = tmp_path / "plots.ast"
    write_recording(recording, plots, {(1, k + 1): name for k, name in enumerate(NAMES)})
    args = _parser().parse_args(
        ["traffic", "--scenario", str(scenario), "--routes", str(recording), "--json"]
    )
    assert traffic_cli.run(args) == 0
    from_asterix = json.loads(capsys.readouterr().out)
    assert from_asterix["source"] == "plots" and len(from_asterix["routes"]) == 2
    for a, b in zip(from_asterix["radars"], out["radars"]):
        # ASTERIX rounds ranges to 1/256 NM and times to 1/128 s: the fitted tracks barely move.
        assert a["sigma_1h"] == pytest.approx(b["sigma_1h"], rel=1e-3)
    for extra, match in (
        (["--target", "20"], "--target: target '20' has no unit"),
        (["--target", "20m"], "--target: a range target is given but range biases are not estimated"),
        (["--leg-duration", "-5"], "--leg-duration must be a positive"),
        (["--reference", "30", "0"], "--reference: σ .* must be finite and > 0"),
    ):
        args = _parser().parse_args(
            ["traffic", "--scenario", str(scenario), "--routes", str(plot_file), *extra]
        )
        with pytest.raises(CLIError, match=match):
            traffic_cli.run(args)


@pytest.mark.slow
def test_float32_scene_agrees_with_float64():
    # float32 (ε ≈ 1.2e-7): the track's elimination loses about three digits (the equilibrated
    # track block's condition number), so 1e-4 relative.
    s64 = _scene()
    s32 = azacc.Scene(
        *(np.asarray(v, np.float32) for v in (s64.positions, s64.sigma_range, s64.sigma_azimuth, s64.n)),
        NAMES,
    )
    for kinds in (("azimuth",), ("azimuth", "range", "gain")):
        a = time_to_target(traffic_information(s64, ROUTES, RATES, kinds))
        b = time_to_target(traffic_information(s32, ROUTES, RATES, kinds))
        assert not b.reasons
        np.testing.assert_allclose(b.sigma_1h, a.sigma_1h, rtol=1e-4)


def test_the_example_routes_reach_every_west_siberia_radar():
    from azacc._engine.routes import scan_rates
    from azacc.io.routes import read_routes

    scenario = azacc.scenarios.builtin("west_siberia")
    routes = read_routes("examples/west_siberia_routes.geojson", plane=scenario.plane)
    assert len(routes) == 5 and all(r.altitude_km > 5 for r in routes)
    rates = scan_rates(scenario.sensors, scenario.scene.num_radars)
    forecast = time_to_target(
        traffic_information(scenario.scene, routes, rates), {"azimuth": math.radians(0.001)}
    )
    assert np.all(np.isfinite(forecast.sigma_1h)) and not forecast.reasons
    assert np.all(forecast.hours["azimuth"] > 0.1)  # a target that takes hours, for the docs


@pytest.mark.parametrize(
    "column, value, match",
    [
        (
            "flights_per_hour",
            "1e308",
            r"'flights_per_hour' must lie in 0–3600 an hour: one aircraft a second",
        ),
        ("flights_per_hour", "3601", r"'flights_per_hour' must lie in 0–3600 an hour"),
        ("flights_per_hour", "-1", r"'flights_per_hour' must lie in 0–3600"),
        ("speed_kt", "1e-300", r"'speed_kt' must lie in 5–2000 kt: a slow helicopter to Mach 3; got 1e-300"),
        ("speed_kt", "inf", r"'speed_kt' must lie in 5–2000 kt"),
        ("flight_level", "1e308", r"'flight_level' must lie in 0–1000 hundreds of feet"),
    ],
)
def test_route_files_bound_their_traffic_where_read(tmp_path, capsys, column, value, match):
    # 1e308 flights an hour (or 1e-300 kt) used to end in NumPy's "Eigenvalues did not converge".
    path = _route_csv(tmp_path / "routes.csv")
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    rows[0][column] = rows[1][column] = value  # one route's two first waypoints: the first route
    keep = [r for r in rows if r["route"] == rows[0]["route"]]
    with path.open("w", newline="") as f:
        out = csv.DictWriter(f, fieldnames=list(rows[0]))
        out.writeheader()
        out.writerows(keep)
    with pytest.raises(ValueError, match=f"^{path}: route '{rows[0]['route']}': {match}"):
        azacc.io.routes.read_routes(path)
    scenario = _scenario_file(tmp_path / "s.toml")
    err = one_line_error(capsys, "traffic", "--scenario", str(scenario), "--routes", str(path))
    assert str(path) in err and column in err and "Eigenvalues" not in err


def test_route_files_at_the_bounds_are_read(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text(
        "route,x_km,y_km,flights_per_hour,speed_kt,flight_level\n"
        "slow,0,0,3600,5,1000\nslow,100,0,3600,5,1000\nfast,0,0,0,2000,0\nfast,0,100,0,2000,0\n"
    )
    slow, fast = azacc.io.routes.read_routes(path)
    assert (slow.flights_per_hour, fast.flights_per_hour) == (3600.0, 0.0)
    assert slow.speed_km_s == pytest.approx(5 * 1.852 / 3600) and fast.speed_km_s == pytest.approx(
        2000 * 1.852 / 3600
    )


def test_traffic_that_overflows_the_information_names_its_route():
    crawl = Route("crawl", ROUTES[0].waypoints, 1.0, 1e-300, None)
    with pytest.raises(
        ValueError, match=r"^route 'crawl': one hour of its traffic .* more information than float64"
    ):
        traffic_information(_scene(), [ROUTES[1], crawl], RATES)
    with pytest.raises(
        ValueError, match=r"^route 'x': flights_per_hour must be finite, ≥ 0 and at most 3600"
    ):
        traffic_information(_scene(), [Route("x", ROUTES[0].waypoints, 1e308, 0.25, None)], RATES)
