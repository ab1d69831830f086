"""What a newcomer trips on (hardening, round 2, class 10): radars named alike by every result,
and one way to write a speed, a point and a bias value in every command."""

import json

import numpy as np
import pytest

import azacc
from azacc.cli import main
from azacc.cli.common import CLIError, speed_option

from .helpers import one_line_error

KT = 1.852 / 3600  # km/s per knot, written out here


def test_campaign_weakest_is_a_radar_name_as_in_the_traffic_forecast():
    scene = azacc.Scene(
        positions=[[0.0, 0.0], [150.0, 20.0], [40.0, 200.0]],
        sigma_range=[0.05, 0.12, 0.07],
        sigma_azimuth=np.radians([0.05, 0.15, 0.08]),
        n=[60, 60, 30],
        names=["A", "B", "C"],
    )
    campaign = azacc.optimise_zones(
        scene, (-50.0, 200.0, -50.0, 250.0), 2, biases="azimuth,range", starts=2, max_steps=3
    )
    assert campaign.names == ("A", "B", "C")
    for kind in ("azimuth", "range"):
        weakest = campaign.weakest(kind)
        assert isinstance(weakest, str)
        assert weakest == scene.names[int(np.argmax(campaign.sigmas()[kind]))]
    assert campaign.weakest() == campaign.weakest("azimuth")  # the criterion's kind
    forecast = azacc.time_to_target(
        azacc.traffic_information(
            scene,
            [azacc.io.routes.Route("W-E", np.array([[-50.0, 60.0], [200.0, 80.0]]), 4.0, 0.23, None)],
            0.2,
        )
    )
    assert isinstance(forecast.weakest["azimuth"], str) and forecast.weakest["azimuth"] in scene.names


@pytest.mark.parametrize(
    "text, unit, lo, hi, km_s",
    [
        ("0.23", "km/s", 0.01, 1.0, 0.23),
        ("450kt", "km/s", 0.01, 1.0, 450 * KT),
        ("450 kt", "km/s", 0.01, 1.0, 450 * KT),
        ("830km/h", "km/s", 0.01, 1.0, 830 / 3600),
        ("230m/s", "km/s", 0.01, 1.0, 0.23),
        ("250", "kt", 60.0, 1200.0, 250 * KT),
        ("0.125km/s", "kt", 60.0, 1200.0, 0.125),
        (0.23, "km/s", 0.01, 1.0, 0.23),  # a number, as argparse's default
    ],
)
def test_a_speed_may_carry_its_unit_in_every_command(text, unit, lo, hi, km_s):
    assert speed_option(text, "--speed", unit, lo, hi, "test") == pytest.approx(km_s, rel=1e-14)


@pytest.mark.parametrize(
    "text, unit, lo, hi, match",
    [
        (
            "450",
            "km/s",
            0.01,
            1.0,
            r"^--speed must lie in 0.01–1 km/s \(x\), got 450; for 450 kt, write --speed 450kt$",
        ),
        ("0.23", "kt", 60.0, 1200.0, r"got 0.23; for 0.23 km/s, write --speed 0.23km/s$"),
        ("5000", "kt", 60.0, 1200.0, r"^--speed must lie in 60–1200 kt \(x\), got 5000$"),  # no unit fits
        ("2km/s", "km/s", 0.01, 1.0, r"got 2km/s$"),  # a written unit is never second-guessed
        (
            "450furlongs",
            "km/s",
            0.01,
            1.0,
            r"unknown speed unit 'furlongs' in '450furlongs'; allowed: km/s, kt",
        ),
        ("fast", "km/s", 0.01, 1.0, r"must be a speed: a number in km/s, or with its unit"),
        ("nan", "km/s", 0.01, 1.0, r"must lie in 0.01–1 km/s \(x\), got nan"),
    ],
)
def test_a_speed_out_of_bounds_names_the_unit_that_fits(text, unit, lo, hi, match):
    with pytest.raises(CLIError, match=match):
        speed_option(text, "--speed", unit, lo, hi, "x")


FLIGHT = ["plan-flight", "--scenario", "west_siberia", "--flight-level", "300", "--json"]


def _plan(capsys, tmp_path, name, *args):
    assert main([*FLIGHT, "--out", str(tmp_path / name), *args]) == 0
    return json.loads(capsys.readouterr().out)


def test_plan_flight_takes_points_in_degrees_or_km_and_speeds_in_any_unit(tmp_path, capsys):
    plane = azacc.scenarios.builtin("west_siberia").plane
    zone_km = np.array([-60.0, -40.0])
    base_km = np.array([30.0, -20.0])
    zlat, zlon = (float(v[0]) for v in plane.to_geodetic(zone_km[None]))
    blat, blon = (float(v[0]) for v in plane.to_geodetic(base_km[None]))
    in_km = _plan(
        capsys, tmp_path, "a", "--speed", "250", "--zone=60,20", "--zone=-60,-40", "--base=30,-20km"
    )
    in_deg = _plan(
        capsys,
        tmp_path,
        "b",
        "--speed",
        f"{250 * KT!r}km/s",
        "--zone=60,20",
        f"--zone={zlat!r},{zlon!r}deg",
        f"--base={blat!r},{blon!r}",  # a bare base on a geodetic scenario: degrees, as before
    )
    np.testing.assert_allclose(in_deg["zones_km"], in_km["zones_km"], atol=1e-6)
    assert in_deg["speed_km_s"] == pytest.approx(in_km["speed_km_s"], rel=1e-14)
    assert in_deg["total_time_s"] == pytest.approx(in_km["total_time_s"], rel=1e-8)
    first = in_km["waypoints"][0]
    assert (first["x_km"], first["y_km"]) == pytest.approx(tuple(base_km), abs=1e-9)


@pytest.mark.parametrize(
    "args, message",
    [
        (
            ["--scenario", "novosibirsk", "--zone", "55.0,83.0deg"],
            "--zone: '55.0,83.0deg' is in degrees, but the scenario is not geodetic (it has no [plane])",
        ),
        (
            ["--scenario", "west_siberia", "--zone", "95,83deg"],
            "--zone: '95,83deg' is not a latitude in [-90, 90] and a longitude in [-180, 360] degrees",
        ),
        (
            ["--scenario", "west_siberia", "--zone", "1,2,3km"],
            "--zone: give two numbers separated by a comma",
        ),
        (
            ["--scenario", "west_siberia", "--zone", "0,0", "--base", "55.0,83.0,1"],
            "--base: give two numbers separated by a comma",
        ),
        (
            ["--scenario", "west_siberia", "--zone", "30,50deg"],
            "--zone 30,50deg lies 3,867 km from the nearest radar",  # echoed as typed, not in km
        ),
        (
            ["--scenario", "west_siberia", "--zone", "0,0", "--speed", "0.2"],
            "for 0.2 km/s, write --speed 0.2km/s",
        ),
    ],
)
def test_plan_flight_point_and_speed_errors_are_one_line(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    options = ["plan-flight", "--flight-level", "300", *args]
    if "--speed" not in args:
        options += ["--speed", "250"]
    assert message in one_line_error(capsys, *options)
    assert list(tmp_path.iterdir()) == []


def test_simulate_takes_speeds_and_bias_values_with_their_units(tmp_path, capsys):
    common = ["simulate", "--aircraft", "2", "--duration", "60", "--seed", "4"]
    written = tmp_path / "with_units.csv"
    bare = tmp_path / "bare.csv"
    assert main([*common, "--speed", "450kt", "--time-bias", "A=20ms", "--bias", "B=6arcmin",
                 "--range-bias", "C=0.03km", "--out", str(written)]) == 0  # fmt: skip
    assert main([*common, "--speed", repr(450 * KT), "--time-bias", "A=0.02", "--bias", "B=0.1",
                 "--range-bias", "C=30", "--out", str(bare)]) == 0  # fmt: skip
    capsys.readouterr()
    assert written.read_text() == bare.read_text()
    a = json.loads(written.with_suffix(".truth.json").read_text())["biases"]
    b = json.loads(bare.with_suffix(".truth.json").read_text())["biases"]
    for radar in a:
        for key in a[radar]:
            assert a[radar][key] == pytest.approx(b[radar][key], rel=1e-12, abs=1e-15)
    assert a["A"]["time_s"] == pytest.approx(0.02) and a["C"]["range_m"] == pytest.approx(30.0)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--time-bias", "A=20m"], "--time-bias 'A=20m': 'm' is not a unit of time biases: ms, s"),
        (
            ["--bias", "A=5ppm"],
            "--bias 'A=5ppm': 'ppm' is not a unit of azimuth biases: rad, mrad, deg, arcmin",
        ),
        (["--gain", "A=5parsecs"], "--gain 'A=5parsecs': 'parsecs' is not a unit of gain biases: ppm"),
        (["--range-bias", "A=lots"], "--range-bias 'A=lots': 'lots' is not a number (m, or with its unit"),
        (["--speed", "450"], "--speed must lie in 0.01–1 km/s (a helicopter to Mach 3), got 450; for 450 kt"),
    ],
)
def test_simulate_unit_errors_are_one_line(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    assert message in one_line_error(capsys, "simulate", *args)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "values, km_s",
    [
        (["0.2", "0"], (0.2, 0.0)),
        (["450kt", "0"], (450 * KT, 0.0)),
        (["0", "-0.23"], (0.0, -0.23)),
        (["830km/h", "230m/s"], (830 / 3600, 0.23)),
    ],
)
def test_velocity_components_take_a_speed_unit_like_every_speed(values, km_s):
    import argparse

    from azacc.cli.common import velocity_arg

    assert velocity_arg(argparse.Namespace(velocity=values)) == pytest.approx(km_s, rel=1e-14)
    assert velocity_arg(argparse.Namespace(velocity=None)) is None


@pytest.mark.parametrize(
    "values, message",
    [
        (["450", "0"], "--velocity: a speed of 450 km/s is beyond any aircraft's"),
        (["0.8", "0.8"], "--velocity: a speed of 1.131 km/s is beyond any aircraft's"),
        (["abc", "0"], "--velocity: VX must be a speed, a number in km/s or with its unit"),
        (["0", "3parsec/s"], "--velocity: VY must be a speed"),
        (["nan", "0"], "--velocity: VX must be finite"),
        (["0", "inf"], "--velocity: VY must be finite"),
    ],
)
def test_velocity_errors_are_one_line_before_any_work(tmp_path, capsys, monkeypatch, values, message):
    monkeypatch.chdir(tmp_path)
    err = one_line_error(capsys, "map", "--biases", "azimuth,time", "--velocity", *values, "--step", "50")
    assert message in err
    assert list(tmp_path.iterdir()) == []


def test_each_kind_enters_eq1_as_it_declares_in_eq1s_order():
    """biased/unbiased against eq. (1) written here: ρ = (1 + g) ρ0 + b, a = a0 + Δ; time leaves
    the plot as it is (it acts on the instant); unbiased undoes biased."""
    from azacc._engine.measurement import biased, unbiased

    rng0, az0 = np.array([50.0, 120.0, 300.0]), np.array([0.1, -2.0, 3.0])
    radar = np.array([0, 1, 1])
    biases = {
        "azimuth": np.array([1e-3, -2e-3]),
        "range": np.array([0.05, -0.02]),
        "gain": np.array([2e-4, -1e-4]),
        "time": np.array([0.5, -0.3]),
    }
    rng, az = biased(rng0, az0, radar, biases)
    np.testing.assert_allclose(rng, (1 + biases["gain"][radar]) * rng0 + biases["range"][radar], rtol=1e-15)
    np.testing.assert_allclose(az, az0 + biases["azimuth"][radar], rtol=1e-15)
    back = unbiased(rng, az, radar, biases)
    np.testing.assert_allclose(back[0], rng0, rtol=1e-14)
    np.testing.assert_allclose(back[1], az0, rtol=1e-14)
    only_time = biased(rng0, az0, radar, {"time": biases["time"]})
    np.testing.assert_array_equal(only_time[0], rng0)
    np.testing.assert_array_equal(only_time[1], az0)


def test_the_simulate_options_of_the_true_biases_come_from_the_kinds():
    from azacc._engine.biases import KINDS
    from azacc.cli.simulate import BIAS_OPTIONS

    assert [kind for kind, _, _ in BIAS_OPTIONS.values()] == list(KINDS)
    assert BIAS_OPTIONS["--bias"] == (
        "azimuth",
        "NAME=DEG",
        "azimuth bias, degrees (others are drawn from N(0, 0.1°))",
    )
    assert BIAS_OPTIONS["--gain"] == ("gain", "NAME=PPM", "range gain, parts per million (others 0)")
