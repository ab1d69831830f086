"""Nothing the user did not name as the output is ever deleted or overwritten (hardening, round 2)."""

import numpy as np
import pytest

import azacc


def small_scene():
    return azacc.Scene(
        positions=[[0.0, 0.0], [100.0, 10.0], [30.0, 120.0]],
        sigma_range=[0.05] * 3,
        sigma_azimuth=np.radians([0.05] * 3),
        n=[30] * 3,
    )


AXES = (np.arange(0.0, 101.0, 25.0), np.arange(0.0, 101.0, 25.0))


def test_stream_grid_refuses_a_directory_that_is_not_a_map_store(tmp_path):
    pytest.importorskip("zarr")
    mine = tmp_path / "mydata"
    (mine / "sub").mkdir(parents=True)
    (mine / "notes.txt").write_text("my notes")
    (mine / "sub" / "thesis.tex").write_text("\\chapter{}")
    with pytest.raises(ValueError, match="not an azacc map store; refusing to replace it"):
        azacc.stream_grid(small_scene(), *AXES, mine)
    assert (mine / "notes.txt").read_text() == "my notes"
    assert (mine / "sub" / "thesis.tex").read_text() == "\\chapter{}"
    a_file = tmp_path / "grid.zarr"
    a_file.write_text("not a store")
    with pytest.raises(ValueError, match="existing file"):
        azacc.stream_grid(small_scene(), *AXES, a_file)
    assert a_file.read_text() == "not a store"


def test_stream_grid_replaces_its_own_store_and_fills_an_empty_directory(tmp_path):
    pytest.importorskip("zarr")
    store = tmp_path / "map.zarr"
    store.mkdir()  # empty: fine
    first = azacc.stream_grid(small_scene(), *AXES, store)
    again = azacc.stream_grid(small_scene(), *AXES, store)  # an earlier store: replaced
    assert again.best == pytest.approx(first.best)


# --- the command line: outputs checked before the work, written all or nothing ---------------

from azacc.cli import main
from azacc.cli.common import CLIError, Outputs, command_outputs, staged

from .helpers import one_line_error
from .test_scenario import two_radars

FLIGHT = ["--speed", "250", "--flight-level", "200"]


def test_an_input_is_never_an_output(tmp_path, capsys):
    scenario = tmp_path / "my.toml"
    scenario.write_text("# the documented assumptions\n" + two_radars() + '\n[study]\nmovable = ["B"]\n')
    before = scenario.read_bytes()
    err = one_line_error(
        capsys, "optimise", "sites", "--scenario", str(scenario), "--save-scenario", str(scenario),
        "--out", str(tmp_path / "s.png"),
    )  # fmt: skip
    assert "--save-scenario" in err and "is this command's input (--scenario)" in err
    assert scenario.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["my.toml"]


@pytest.mark.parametrize(
    "args, option",
    [
        (["map", "--out", "{d}/m.png", "--save-grid", "{d}/nodir/g.npz"], "--save-grid"),
        (["map", "--out", "{d}/nodir/m.png"], "--out"),
        (
            ["plan-flight", *FLIGHT, "--zone", "50,50", "--out", "{d}/f", "--plot", "{d}/nodir/p.png"],
            "--plot",
        ),
        (["simulate", "--out", "{d}/nodir/p.csv"], "--out"),
        (
            [
                "optimise",
                "sites",
                "--movable",
                "B",
                "--out",
                "{d}/z.png",
                "--save-scenario",
                "{d}/nodir/s.toml",
            ],
            "--save-scenario",
        ),
    ],
    ids=["map --save-grid", "map --out", "plan-flight --plot", "simulate --out", "optimise --save-scenario"],
)
def test_every_output_is_checked_before_the_work(tmp_path, capsys, args, option):
    err = one_line_error(capsys, *[a.format(d=tmp_path) for a in args])
    assert f"{option}: the directory {tmp_path / 'nodir'} does not exist" in err
    assert list(tmp_path.iterdir()) == []  # nothing written, not even the outputs that could be


def test_a_derived_output_that_is_a_directory_is_refused_first(tmp_path, capsys):
    (tmp_path / "p.truth.json").mkdir()
    err = one_line_error(capsys, "simulate", "--out", str(tmp_path / "p.csv"))
    assert "--out (its truth file)" in err and "is a directory" in err
    assert [p.name for p in tmp_path.iterdir()] == ["p.truth.json"]


def test_outputs_are_all_or_nothing(tmp_path):
    old = tmp_path / "a.txt"
    old.write_text("the user's earlier result")
    with pytest.raises(RuntimeError), command_outputs() as outputs:
        outputs.claim(old, "--a")
        outputs.claim(tmp_path / "b.txt", "--b")
        staged(old).write_text("new a")
        staged(tmp_path / "b.txt").write_text("new b")
        raise RuntimeError("the command fails after writing")
    assert old.read_text() == "the user's earlier result"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]  # no b, no staging directory
    with command_outputs() as outputs:
        outputs.claim(old, "--a")
        staged(old).write_text("new a")
    assert old.read_text() == "new a" and sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_two_options_naming_one_file_are_refused(tmp_path):
    outputs = Outputs()
    outputs.claim(tmp_path / "x.png", "--out")
    with pytest.raises(CLIError, match="--plot and --out both name"):
        outputs.claim(tmp_path / "x.png", "--plot")


@pytest.mark.slow
def test_plan_flight_out_with_an_extension_is_not_doubled(tmp_path, capsys):
    assert main(["plan-flight", *FLIGHT, "--zone", "60,60", "--out", str(tmp_path / "flight.csv")]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flight.csv"]


def test_a_list_valued_option_keeps_the_commands_message(tmp_path, capsys):
    routes = tmp_path / "r.csv"
    routes.write_text("leg,x_km,y_km\n")
    err = one_line_error(capsys, "traffic", "--routes", str(routes), "--target", "0.01deg", "--target", "X")
    assert err.startswith("azacc traffic: error:") and "TypeError" not in err


@pytest.mark.parametrize(
    "args, message",
    [
        (["simulate", "--bias", "A=1e300"], "azimuth bias of radar 'A': 1e+300 deg is beyond any radar's"),
        (["simulate", "--gain", "A=1e9"], "gain bias of radar 'A': 1e+09 ppm is beyond any radar's"),
        (["simulate", "--range-bias", "A=1e12"], "range bias of radar 'A'"),
        (["simulate", "--time-bias", "A=1e9"], "time bias of radar 'A'"),
        (["simulate", "--bias", "A=0.1", "--bias", "A=0.2"], "--bias: radar 'A' is given twice"),
        (["simulate", "--aircraft", "100000000"], "--aircraft 100,000,000 is more than"),
        (["simulate", "--seed", str(10**23)], "--seed must be a 64-bit integer"),
        (["optimise", "zone", "--starts", "100000000"], "--starts 100,000,000 is more than"),
        (["map", "--levels", "100000000"], "--levels 100,000,000 is more than"),
        (["plan-flight", *FLIGHT, "--zones", "1000"], "--zones 1,000 is more than"),
        (["simulate", "--max-range", "1e-9"], "--max-range must lie in 1–2000 km"),
        (["simulate", "--duration", "1e-9"], "--duration must lie in 1–604800 s"),
        (["simulate", "--speed", "1e-300"], "--speed must lie in 0.01–1 km/s"),
        (["plan-flight", *FLIGHT, "--zone", "1e9,1e9"], "from the nearest radar, beyond any radar's reach"),
        (
            ["plan-flight", "--speed", "1e-300", "--flight-level", "200", "--zone", "50,50"],
            "--speed must lie in 60–1200 kt",
        ),
    ],
)
def test_implausible_and_huge_requests_are_refused_before_the_work(
    tmp_path, capsys, monkeypatch, args, message
):
    monkeypatch.chdir(tmp_path)
    assert message in one_line_error(capsys, *args)
    assert list(tmp_path.iterdir()) == []
