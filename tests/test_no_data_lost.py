"""Nothing the user did not name as the output is ever deleted or overwritten (hardening, round 2)."""

import numpy as np
import pytest

import azacc

pytest.importorskip("zarr")


def small_scene():
    return azacc.Scene(
        positions=[[0.0, 0.0], [100.0, 10.0], [30.0, 120.0]],
        sigma_range=[0.05] * 3,
        sigma_azimuth=np.radians([0.05] * 3),
        n=[30] * 3,
    )


AXES = (np.arange(0.0, 101.0, 25.0), np.arange(0.0, 101.0, 25.0))


def test_stream_grid_refuses_a_directory_that_is_not_a_map_store(tmp_path):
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
    store = tmp_path / "map.zarr"
    store.mkdir()  # empty: fine
    first = azacc.stream_grid(small_scene(), *AXES, store)
    again = azacc.stream_grid(small_scene(), *AXES, store)  # an earlier store: replaced
    assert again.best == pytest.approx(first.best)
