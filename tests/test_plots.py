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


def test_a_long_title_is_wrapped_inside_the_figure():
    import matplotlib.pyplot as plt

    from azacc.plotting import plot_map

    scene = azacc.scenarios.novosibirsk()
    grid = azacc.evaluate_grid(scene, np.linspace(-100, 300, 21), np.linspace(-100, 450, 21))
    title = (
        "J_view (over the radars in view), West Siberia (illustrative): balanced schedules, eq. (8), FL300"
    )
    fig = plot_map(grid, title=title)
    fig.canvas.draw()
    text = fig.axes[0].title
    box, frame = text.get_window_extent(), fig.bbox
    assert text.get_text().replace("\n", " ") == title and "\n" in text.get_text()
    assert frame.x0 <= box.x0 and box.x1 <= frame.x1 and box.y1 <= frame.y1
    short = plot_map(grid, title="J")
    assert short.axes[0].title.get_text() == "J"
    plt.close("all")
