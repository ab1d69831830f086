"""evaluate_grid: equal to J on the mesh whatever the tiling; saved files read back."""

import numpy as np
import pytest
import scipy.io

import azacc


@pytest.fixture
def scene():
    return azacc.scenarios.novosibirsk()


@pytest.mark.parametrize("tile_points", [7, 64, 1000, 1 << 20])
def test_grid_equals_J_on_the_mesh(scene, tile_points):
    x, y = np.linspace(-100, 300, 23), np.linspace(-100, 500, 17)
    calls = []
    grid = azacc.evaluate_grid(
        scene, x, y, tile_points=tile_points, progress=lambda d, t: calls.append((d, t))
    )
    mesh = np.stack(np.meshgrid(x, y), -1)
    np.testing.assert_allclose(grid.J, azacc.J(scene, mesh), rtol=1e-13)
    np.testing.assert_allclose(grid.J_k, azacc.J_k(scene, mesh), rtol=1e-13)
    assert calls[-1] == (x.size * y.size, x.size * y.size)
    assert [d for d, _ in calls] == sorted(d for d, _ in calls)
    only_j = azacc.evaluate_grid(scene, x, y, tile_points=tile_points, per_radar=False)
    assert only_j.J_k is None
    np.testing.assert_allclose(only_j.J, grid.J, rtol=1e-13)


def test_best_point_and_criterion(scene):
    x, y = np.arange(-100, 301, 10.0), np.arange(-100, 501, 10.0)
    grid = azacc.evaluate_grid(scene, x, y)
    bx, by, value = grid.best()
    assert value == pytest.approx(np.min(grid.J)) and value == pytest.approx(
        float(azacc.J(scene, np.array([bx, by])))
    )
    np.testing.assert_array_equal(grid.criterion("C"), grid.J_k[..., 2])
    with pytest.raises(ValueError, match="J only"):
        azacc.evaluate_grid(scene, x, y, per_radar=False).criterion("C")


def test_bad_axes_raise(scene):
    with pytest.raises(ValueError, match="non-empty 1-D axes"):
        azacc.evaluate_grid(scene, np.zeros((2, 2)), np.arange(3.0))
    with pytest.raises(ValueError, match="must be finite"):
        azacc.evaluate_grid(scene, np.array([0.0, np.nan]), np.arange(3.0))
    with pytest.raises(ValueError, match="tile_points"):
        azacc.evaluate_grid(scene, np.arange(3.0), np.arange(3.0), tile_points=0)


def test_save_npz_and_netcdf_round_trip(scene, tmp_path):
    x, y = np.linspace(-100, 300, 9), np.linspace(-100, 500, 7)
    grid = azacc.evaluate_grid(scene, x, y)
    with np.load(grid.save(tmp_path / "g.npz", unit="arcmin")) as f:
        np.testing.assert_allclose(f["J"], np.degrees(grid.J) * 60, rtol=1e-14)
        np.testing.assert_allclose(f["J_k"], np.degrees(grid.J_k) * 60, rtol=1e-14)
        np.testing.assert_array_equal(f["x_km"], x)
        assert list(f["radar_names"]) == ["A", "B", "C", "D"] and str(f["unit"]) == "arcmin"
    # NetCDF-3 (engine scipy) still opens in a plain NetCDF reader; the default, NetCDF-4 where
    # h5netcdf is installed, and the CF content: tests/test_xarray_grids.py.
    nc3 = grid.save(tmp_path / "g.nc", unit="deg", engine="scipy")
    with scipy.io.netcdf_file(nc3, "r", mmap=False) as f:
        np.testing.assert_allclose(f.variables["J"][:], np.degrees(grid.J), rtol=1e-14)
        assert f.variables["J"].dimensions == ("y", "x") and f.variables["J"].units == b"deg"
        assert f.radar_names == b"A,B,C,D"
    with pytest.raises(ValueError, match=r"use \.npz or \.nc"):
        grid.save(tmp_path / "g.csv")


def test_the_floor_line_is_the_maps_own():
    """`GridMap.floor_line`: the background floor (6) against the map's best, in the unit asked;
    over the radars in view (with coverage) it says the floor may lie above the values."""
    scene = azacc.Scene(
        positions=np.array([[0.0, 0.0], [120.0, 10.0], [40.0, 110.0]]),
        sigma_range=np.full(3, 0.06),
        sigma_azimuth=np.radians(np.full(3, 0.06)),
        n=np.full(3, 40.0),
    )
    floor = float(azacc.background(scene))
    grid = azacc.evaluate_grid(scene, np.linspace(20.0, 100.0, 5), np.linspace(20.0, 90.0, 4))
    best = float(np.min(grid.J))
    assert grid.floor_line(floor, unit="arcmin") == (
        f"  background floor: {np.degrees(floor) * 60:.4g} arcmin (min is {100 * (best / floor - 1):.2f} % above it)"
    )
    seen = azacc.evaluate_grid(scene, [20.0, 60.0], [20.0, 60.0], altitude=1.0, in_view=True)
    assert seen.floor_line(floor).startswith(
        f"  background floor of all radars: {np.degrees(floor):.4g} deg (J_view"
    )
