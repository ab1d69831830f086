"""Plot CSV files: round trip, wrapping, and one clear error for each bad file."""

import jax
import numpy as np
import pytest

import azacc

NAMES = ("A", "B")
HEADER = "time_s,radar,range_m,azimuth_deg,aircraft\n"


def write(tmp_path, text):
    path = tmp_path / "plots.csv"
    path.write_text(text)
    return path


def test_round_trip(tmp_path):
    scene = azacc.Scene([[0.0, 0.0], [100.0, 0.0]], [0.05, 0.05], [1e-3, 1e-3], [1, 1], names=NAMES)
    plots, _ = azacc.simulate(
        jax.random.key(0), scene, azacc.Track.straight([20.0, 50.0], [0.2, 0.0], 100.0), 0.0
    )
    back = azacc.read_plots(plots.to_csv(tmp_path / "p.csv"), NAMES)
    np.testing.assert_allclose(back.time, plots.time, atol=5e-4)
    np.testing.assert_allclose(back.range, plots.range, atol=5e-6)  # written to 0.01 m
    np.testing.assert_allclose(back.azimuth, plots.azimuth, atol=1e-8)
    np.testing.assert_array_equal(back.radar, plots.radar)
    assert back.row[0] == 2


def test_azimuths_are_wrapped_and_aircraft_optional(tmp_path):
    path = write(tmp_path, "time_s,radar,range_m,azimuth_deg\n0,A,1000,-10\n1,B,2000,370\n2,B,2000,360\n")
    plots = azacc.read_plots(path, NAMES)
    np.testing.assert_allclose(np.degrees(plots.azimuth), [350, 10, 0], atol=1e-12)
    assert plots.aircraft_ids == ("1",) and np.all(plots.aircraft == 0)
    np.testing.assert_allclose(plots.range, [1.0, 2.0, 2.0])


@pytest.mark.parametrize(
    "text, match",
    [
        (HEADER + "0,A,1000,10,x\n1,Z,1000,10,x\n", r"row 3: unknown radar 'Z'; the scenario has A, B"),
        (
            "time_s,radar,azimuth_deg\n0,A,10\n",
            r"missing column 'range_m'; the header has time_s, radar, azimuth_deg",
        ),
        (HEADER + "0,A,abc,10,x\n", r"row 2: column 'range_m' is not a number: 'abc'"),
        (HEADER + "0,A,1000,nan,x\n1,B,1,1,x\n", r"row 2: column 'azimuth_deg' must be finite, got 'nan'"),
        (HEADER + "0,A,-5,10,x\n", r"row 2: range_m must be ≥ 0, got -5"),
        (HEADER, r"no plots after the header"),
        ("", r"empty file"),
        (HEADER.replace("aircraft", "speed") + "0,A,1,1,1\n", r"unknown column 'speed'"),
        (HEADER + "0,A,1000\n", r"row 2: 3 cells, the header has 5"),
    ],
)
def test_bad_files_name_the_row_or_column(tmp_path, text, match):
    with pytest.raises(azacc.PlotFileError, match=match):
        azacc.read_plots(write(tmp_path, text), NAMES)


def test_missing_file(tmp_path):
    with pytest.raises(azacc.PlotFileError, match="no such plot file"):
        azacc.read_plots(tmp_path / "none.csv", NAMES)
