"""Scenario TOML files: the built-in one, a user file, and every kind of bad file."""

import math
import re

import numpy as np
import pytest

import azacc
from azacc._scenario import read_scenario

RADAR = """
[[radar]]
name = "{name}"
x_km = {x}
y_km = 0.0
sigma_range_m = 50.0
sigma_azimuth_deg = 0.1
n = 20
"""


def write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def two_radars(**override):
    text = 'name = "Test"\n' + RADAR.format(name="A", x=0.0) + RADAR.format(name="B", x=100.0)
    for key, value in override.items():  # replace (or add) a key's line in radar B
        if f"{key} = " not in text:
            text += f"{key} = {value}\n"
            continue
        head, tail = text.rsplit(f"{key} = ", 1)
        tail = tail.split("\n", 1)[1]
        text = head + (f"{key} = {value}\n" if value is not None else "") + tail
    return text


def test_builtin_novosibirsk_matches_the_paper():
    scene = azacc.scenarios.novosibirsk()
    np.testing.assert_array_equal(scene.positions, [[0, 0], [1, -2], [225, 33], [25, 380]])
    assert scene.names == ("A", "B", "C", "D")
    assert "novosibirsk" in azacc.scenarios.names()
    with pytest.raises(ValueError, match="unknown built-in scenario 'x'"):
        azacc.scenarios.builtin("x")


def test_user_file_units(tmp_path):
    scene = azacc.load_scenario(write(tmp_path, two_radars()))
    np.testing.assert_allclose(scene.sigma_range, [0.05, 0.05])  # m → km
    np.testing.assert_allclose(scene.sigma_azimuth, [math.radians(0.1)] * 2)
    np.testing.assert_array_equal(scene.positions, [[0, 0], [100, 0]])
    assert read_scenario(write(tmp_path, two_radars())).name == "Test"


@pytest.mark.parametrize(
    "text, match",
    [
        (two_radars(sigma_range_m=None), r"radar #2 \('B'\): missing key 'sigma_range_m'"),
        (
            two_radars(n='"many"'),
            r"radar #2 \('B'\): key 'n' must be a number > 0 \(measurements in the window\), got 'many'",
        ),
        (two_radars(x_km="true"), r"key 'x_km' must be a number \(km east\), got True"),
        (
            two_radars(sigma_range_m=-5.0),
            r"radar #2 \('B'\): key 'sigma_range_m' must be a number > 0 \(metres\), got -5.0",
        ),
        (two_radars(sigma_azimuth_deg=0), r"key 'sigma_azimuth_deg' must be a number > 0 \(degrees\), got 0"),
        (two_radars(y_km="nan"), r"key 'y_km' must be a number \(km north\), got nan"),
        (two_radars(name='"A"'), r"radar #2 \('A'\): duplicate radar name 'A' \(also radar #1\)"),
        (two_radars(name='""'), r"radar #2: key 'name' must be a non-empty string"),
        (two_radars(colour='"red"'), r"radar #2 \('B'\): unknown key 'colour'; allowed: name, x_km"),
        ('name = "x"\n', r"no \[\[radar\]\] tables; a scenario needs at least one radar"),
        ("radar = 3\n", r"'radar' must be an array of tables"),
        ('nmae = "x"\n', r"unknown top-level key 'nmae'"),
        ("this is not toml", r"not valid TOML"),
    ],
)
def test_bad_files_name_the_file_radar_and_key(tmp_path, text, match):
    path = write(tmp_path, text)
    with pytest.raises(azacc.ScenarioError, match=match) as info:
        azacc.load_scenario(path)
    assert str(info.value).startswith(str(path))
    assert isinstance(info.value, ValueError)


def test_missing_file(tmp_path):
    with pytest.raises(azacc.ScenarioError, match="no such scenario file"):
        azacc.load_scenario(tmp_path / "nope.toml")


def assert_same_scenario(a, b):
    """Field by field: the scene's arrays to a micrometre and 1e-13, the tables exactly."""
    for field in ("positions", "sigma_range", "sigma_azimuth", "n", "max_range", "min_range", "height"):
        x, y = np.asarray(getattr(a.scene, field)), np.asarray(getattr(b.scene, field))
        np.testing.assert_allclose(x, y, rtol=1e-13, atol=1e-9, err_msg=field)
    assert a.scene.names == b.scene.names and a.scene.coverage == b.scene.coverage
    assert (a.name, a.description, a.map, a.study, a.sac_sic) == (
        b.name,
        b.description,
        b.map,
        b.study,
        b.sac_sic,
    )
    assert a.plane == b.plane and a.reference == b.reference
    np.testing.assert_allclose(a.heights_m, b.heights_m, rtol=1e-13)
    for field in ("scans", "sensors"):
        x, y = getattr(a, field), getattr(b, field)
        assert (x is None) == (y is None), field
        if x is not None:
            for u, v in zip(x, y):
                np.testing.assert_allclose(np.asarray(u, float), np.asarray(v, float), rtol=1e-13)


@pytest.mark.parametrize("name", ["novosibirsk", "west_siberia"])
def test_write_scenario_round_trips(tmp_path, name):
    import dataclasses

    from azacc._scenario import write_scenario

    scenario = azacc.scenarios.builtin(name)
    back = read_scenario(write_scenario(scenario, tmp_path / "s.toml"))
    assert_same_scenario(scenario, back)
    # Moved sites: a geodetic scenario gets them back as lat/lon on the same [plane].
    moved = dataclasses.replace(
        scenario, scene=scenario.scene.replace(positions=np.asarray(scenario.scene.positions) + [12.5, -30.0])
    )
    text = write_scenario(moved, tmp_path / "moved.toml").read_text()
    assert_same_scenario(moved, read_scenario(tmp_path / "moved.toml"))
    assert ("lat_deg = " in text and "x_km" not in text) == (scenario.plane is not None)
    if scenario.plane is not None:
        lat, lon = scenario.plane.to_geodetic(np.asarray(moved.scene.positions))
        assert (
            f"lat_deg = {float(f'{lat[0]:.15g}')!r}" in text
            and f"lon_deg = {float(f'{lon[0]:.15g}')!r}" in text
        )


def test_write_scenario_keeps_reference_coverage_and_tables(tmp_path):
    from azacc._scenario import write_scenario

    text = two_radars(max_range_km=300.0, min_range_km=2.0, height_m=20.0) + (
        "\n[[reference]]\nsigma_position_m = 30.0\nn = 60\n"
        '\n[study]\ncriterion = "J_view"\nmovable = ["B"]\nallowed_polygon = [[0, 0], [100, 0], [50, 80]]\n'
        "\n[map]\nregion = [-100, 300, -100, 500]\nstep_km = 2.5\n"
    )
    scenario = read_scenario(write(tmp_path, 'description = "a \\"quoted\\" name, ü"\n' + text))
    assert (
        scenario.reference is not None and scenario.scene.coverage and scenario.study["criterion"] == "J_view"
    )
    assert_same_scenario(scenario, read_scenario(write_scenario(scenario, tmp_path / "out.toml")))


@pytest.mark.parametrize(
    "key, value, slip",
    [
        (
            "sigma_range_m",
            0.07,
            r"'sigma_range_m' = 0.07 m is below .*was it written in km\? \(0.07 km = 70 m\)",
        ),
        ("sigma_range_m", 0.999, r"'sigma_range_m' = 0.999 m is below .*was it written in km\?"),
        (
            "sigma_azimuth_deg",
            0.0014,
            r"'sigma_azimuth_deg' = 0.0014° is below .*was it written in radians\? \(0.0014 rad = 0.0802°\)",
        ),
        ("sigma_range_m", 5000.0, r"'sigma_range_m' = 5000 m is beyond .*check the value and its unit"),
        ("sigma_azimuth_deg", 5.0, r"'sigma_azimuth_deg' = 5° is beyond .*check the value and its unit"),
    ],
)
def test_implausible_sigmas_warn_naming_the_file_radar_and_key(tmp_path, key, value, slip):
    path = write(tmp_path, two_radars(**{key: value}))
    with pytest.warns(azacc.PlausibilityWarning) as caught:
        scene = azacc.load_scenario(path)
    # one warning, from the file's reader (the Scene's own, in km and rad, would repeat it)
    assert len(caught) == 1, [str(w.message) for w in caught]
    message = str(caught[0].message)
    assert message.startswith(f"{path}: radar #2 ('B'): key ")
    assert re.search(slip, message), message
    # a warning, not a refusal: the value is read as written
    sigma = scene.sigma_range[1] * 1000 if key == "sigma_range_m" else np.degrees(scene.sigma_azimuth[1])
    assert float(sigma) == pytest.approx(value, rel=1e-12)


@pytest.mark.parametrize(
    "key, value",
    [
        ("sigma_range_m", 1.0),
        ("sigma_range_m", 2000.0),
        ("sigma_azimuth_deg", 0.01),
        ("sigma_azimuth_deg", 2.0),
    ],
)
def test_sigmas_at_the_plausible_bounds_are_silent(tmp_path, key, value):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        azacc.load_scenario(write(tmp_path, two_radars(**{key: value})))


def test_the_scene_still_warns_for_its_own_units_outside_files():
    with pytest.warns(azacc.PlausibilityWarning, match="were metres given as km"):
        azacc.Scene(
            positions=[[0, 0], [100, 0]], sigma_range=[0.05, 45.0], sigma_azimuth=[1e-3] * 2, n=[20] * 2
        )
