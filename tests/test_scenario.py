"""Scenario TOML files: the built-in one, a user file, and every kind of bad file."""

import math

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
        (
            'name = "x"\n' + RADAR.format(name="A", x=0.0),
            r"1 \[\[radar\]\] table\(s\); biases need at least two radars",
        ),
        ('name = "x"\n', r"no \[\[radar\]\] tables"),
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
