"""Malformed files end in one line naming the file, never a traceback (hardening, round 2)."""

import json

import pytest

from .helpers import one_line_error

GEOJSON = {
    "features a string": ({"type": "FeatureCollection", "features": "abc"}, "'features' must be a list"),
    "features a number": ({"type": "FeatureCollection", "features": 5}, "'features' must be a list"),
    "a feature a string": (
        {"type": "FeatureCollection", "features": ["x"]},
        "feature 0: a feature must be an object",
    ),
    "geometry a list": (
        {
            "type": "FeatureCollection",
            "features": [{"type": "Feature", "geometry": [1, 2], "properties": {}}],
        },
        "feature 0: 'geometry' must be an object, got list",
    ),
    "properties a list": (
        {
            "type": "Feature",
            "geometry": {"type": "LineString", "coordinates": [[80, 55], [81, 56]]},
            "properties": [1],
        },
        "'properties' must be an object, got list",
    ),
    "coordinates 1-D": ({"type": "LineString", "coordinates": [80, 55, 81, 56]}, "needs coordinates"),
    "one position": (
        {"type": "LineString", "coordinates": [[80, 55, 1]]},
        "needs at least 2 positions [lon, lat]",
    ),
    "latitude beyond the pole": ({"type": "LineString", "coordinates": [[80, 95], [81, 56]]}, "outside"),
}


@pytest.mark.parametrize("case", GEOJSON, ids=list(GEOJSON))
def test_malformed_geojson_routes(tmp_path, capsys, case):
    data, message = GEOJSON[case]
    path = tmp_path / "r.geojson"
    path.write_text(json.dumps(data))
    err = one_line_error(capsys, "traffic", "--scenario", "west_siberia", "--routes", str(path))
    assert str(path) in err and message in err


def test_geojson_nested_thousands_deep(tmp_path, capsys):
    path = tmp_path / "deep.geojson"
    path.write_text("[" * 100_000 + "]" * 100_000)
    assert "nested too deeply" in one_line_error(
        capsys, "traffic", "--scenario", "west_siberia", "--routes", str(path)
    )


def test_csv_cells_beyond_the_csv_modules_limit(tmp_path, capsys):
    plots = tmp_path / "p.csv"
    plots.write_text("time_s,radar,range_m,azimuth_deg\n1,A," + "9" * 200_000 + ",3\n")
    assert "line 2: not a CSV row a plot file can hold" in one_line_error(capsys, "estimate", str(plots))
    routes = tmp_path / "r.csv"
    routes.write_text("name,x_km,y_km\n" + "a" * 200_000 + ",1,2\n")
    assert "not a CSV row a route file can hold" in one_line_error(capsys, "traffic", "--routes", str(routes))


@pytest.mark.parametrize("sigma_m", ["1e300", "1e-300"])
def test_a_reference_sensor_of_implausible_accuracy(tmp_path, capsys, sigma_m):
    from importlib.resources import files

    text = (files("azacc.scenarios") / "novosibirsk.toml").read_text()
    path = tmp_path / "s.toml"
    path.write_text(text + f"\n[[reference]]\nsigma_position_m = {sigma_m}\nn = 10\n")
    err = one_line_error(capsys, "map", "--scenario", str(path), "--out", str(tmp_path / "m.png"))
    assert "reference #1: sigma_position" in err and "outside what a reference sensor has" in err
