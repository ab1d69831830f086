"""GridMap.to_xarray and `.nc` files: NetCDF-CF content that reads back whole, from either engine."""

import dataclasses
import importlib.util

import numpy as np
import pytest

xr = pytest.importorskip("xarray")

import azacc
from azacc.cli import main
from azacc.io.xarray import netcdf_engine

# NetCDF-4 through h5netcdf when it is installed (the test extra has it), NetCDF-3 through scipy.
ENGINES = ["scipy"] + (["h5netcdf"] if importlib.util.find_spec("h5netcdf") else [])
PLANE = azacc.TangentPlane(55.01, 82.65)


@pytest.fixture(scope="module")
def described():
    """A Novosibirsk map with every field: J_k, visible counts (an altitude), the metadata."""
    scene = azacc.scenarios.novosibirsk()
    x, y = np.linspace(-100, 300, 9), np.linspace(-100, 500, 7)
    grid = azacc.evaluate_grid(scene, x, y, altitude=9.144)
    assert grid.visible is not None and grid.altitude == 9.144 and grid.schedule == "balanced"
    return dataclasses.replace(grid, scenario="Novosibirsk", plane=PLANE, schedule="exact")


@pytest.mark.parametrize("engine", ENGINES)
def test_a_map_with_every_attribute_round_trips_through_nc(described, tmp_path, engine):
    path = described.save(tmp_path / "g.nc", unit="deg", engine=engine)
    with xr.open_dataset(path) as ds:
        assert dict(ds.sizes) == {"y": 7, "x": 9, "radar": 4}
        assert ds["J"].dims == ("y", "x") and ds["J_k"].dims == ("y", "x", "radar")
        np.testing.assert_allclose(ds["J"].values, np.degrees(described.J), rtol=1e-14)
        np.testing.assert_allclose(ds["J_k"].values, np.degrees(described.J_k), rtol=1e-14)
        np.testing.assert_array_equal(ds["visible"].values, described.visible)
        np.testing.assert_array_equal(ds["x"].values, described.x)
        np.testing.assert_array_equal(ds["y"].values, described.y)
        assert list(ds["radar"].values) == ["A", "B", "C", "D"]
        np.testing.assert_array_equal(ds["radar_x"].values, described.positions[:, 0])
        np.testing.assert_array_equal(ds["radar_y"].values, described.positions[:, 1])
        assert ds["J"].attrs["units"] == ds["J_k"].attrs["units"] == "deg"
        assert ds["visible"].attrs["units"] == "1" and ds["visible"].dtype == np.int32
        for axis in "xy":
            assert ds[axis].attrs["units"] == "km"
            assert ds[axis].attrs["standard_name"] == f"projection_{axis}_coordinate"
            assert ds[axis].attrs["long_name"]
        assert ds["radar_x"].attrs["units"] == "km"
        attrs = ds.attrs
        assert attrs["title"] == "azacc bias-estimation accuracy map" and attrs["Conventions"] == "CF-1.8"
        assert attrs["scenario"] == "Novosibirsk" and attrs["schedule"] == "exact"
        assert attrs["criterion_kind"] == "azimuth" and attrs["biases"] == "azimuth"
        assert attrs["unit"] == "deg" and attrs["radar_names"] == "A,B,C,D"
        assert attrs["azacc_version"] == azacc.__version__
        assert attrs["altitude_km"] == pytest.approx(9.144) and attrs["flight_level"] == pytest.approx(300)
        # The tangent plane: a CF grid mapping that the data variables name.
        assert ds["J"].attrs["grid_mapping"] == ds["J_k"].attrs["grid_mapping"] == "crs"
        crs = ds["crs"].attrs
        assert crs["grid_mapping_name"] == "stereographic"
        assert crs["latitude_of_projection_origin"] == 55.01
        assert crs["longitude_of_projection_origin"] == 82.65
        assert crs["scale_factor_at_projection_origin"] == 1
        assert crs["false_easting"] == crs["false_northing"] == 0
        assert crs["semi_major_axis"] == 6378137.0
        # lat/lon of the points, for a map of a geodetic scenario
        lat, lon = PLANE.to_geodetic(np.stack(np.meshgrid(described.x, described.y), -1))
        np.testing.assert_allclose(ds["lat"].values, lat, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ds["lon"].values, lon, rtol=0, atol=1e-12)
        assert ds["lat"].attrs["units"] == "degrees_north" and ds["lon"].attrs["units"] == "degrees_east"


def test_the_grid_mapping_reads_back_as_the_plane(described):
    """pyproj reads the file's CRS (crs_wkt first) as azacc's plane: PROJ's sterea, to the metre."""
    from pyproj import CRS, Transformer

    crs = CRS.from_cf(described.to_xarray()["crs"].attrs)
    forward = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    lat, lon = np.array([55.01, 52.0, 58.5, 62.0]), np.array([82.65, 80.0, 86.0, 95.0])
    x, y = forward.transform(lon, lat)
    np.testing.assert_allclose(np.stack([x, y], -1), PLANE.to_plane(lat, lon), rtol=0, atol=1e-9)


def test_the_default_engine_is_netcdf4_when_installed(described, tmp_path):
    engine = netcdf_engine()
    if "h5netcdf" in ENGINES:
        assert engine == "h5netcdf"
    path = described.save(tmp_path / "default.nc")  # rad, the default unit
    with xr.open_dataset(path) as ds:
        np.testing.assert_allclose(ds["J"].values, described.J, rtol=1e-15)
        assert ds["J"].attrs["units"] == "rad"
    magic = path.read_bytes()[:4]
    assert magic == (b"\x89HDF" if engine in ("h5netcdf", "netcdf4") else b"CDF\x02")
    with pytest.raises(ValueError, match="unknown NetCDF engine 'hdf'"):
        described.save(tmp_path / "x.nc", engine="hdf")


def test_geodetic_scenario_has_lat_lon_of_its_plane(tmp_path):
    scenario = azacc.scenarios.builtin("west_siberia")
    x, y = np.arange(-300, 301, 100.0), np.arange(-300, 301, 150.0)
    grid = azacc.evaluate_grid(scenario.scene, x, y, per_radar=False)
    grid = dataclasses.replace(grid, scenario=scenario.name, plane=scenario.plane)
    path = grid.save(tmp_path / "ws.nc", unit="arcmin")
    with xr.open_dataset(path) as ds:
        assert ds["lat"].dims == ds["lon"].dims == ("y", "x") and "J_k" not in ds
        for ix, iy in [(0, 0), (3, 2), (6, 4), (1, 3)]:
            lat, lon = scenario.plane.to_geodetic(np.array([x[ix], y[iy]]))
            assert float(ds["lat"][iy, ix]) == pytest.approx(float(lat), abs=1e-12)
            assert float(ds["lon"][iy, ix]) == pytest.approx(float(lon), abs=1e-12)
        assert float(ds["lat"].sel(x=0.0, y=0.0)) == pytest.approx(55.01, abs=1e-9)
        np.testing.assert_allclose(ds["J"].values, np.degrees(grid.J) * 60, rtol=1e-14)
        assert ds.attrs["scenario"] == "West Siberia (illustrative)" and "altitude_km" not in ds.attrs
        assert ds["crs"].attrs["latitude_of_projection_origin"] == scenario.plane.lat_deg


def test_a_plane_map_has_no_lat_lon_nor_grid_mapping():
    scene = azacc.scenarios.novosibirsk()
    grid = azacc.evaluate_grid(scene, np.linspace(0, 100, 3), np.linspace(0, 100, 4))
    ds = grid.to_xarray()
    assert "lat" not in ds.coords and "crs" not in ds.coords and "visible" not in ds
    assert "grid_mapping" not in ds["J"].attrs and "scenario" not in ds.attrs
    assert ds.attrs["schedule"] == "balanced" and ds["J"].attrs["units"] == "rad"


def test_other_kinds_are_written_in_their_display_unit(tmp_path):
    x, y = np.array([0.0, 1.0]), np.array([0.0, 1.0, 2.0])
    j = np.full((3, 2), 0.004)  # km
    grid = azacc.GridMap(
        x, y, j, None, ("A", "B"), np.zeros((2, 2)), biases=("azimuth", "range"), kind="range"
    )
    ds = xr.open_dataset(grid.save(tmp_path / "r.nc"))
    np.testing.assert_allclose(ds["J"].values, 4.0)
    assert ds["J"].attrs["units"] == "m" and ds.attrs["biases"] == "azimuth,range"
    assert ds.attrs["criterion_kind"] == "range" and "range biases" in ds["J"].attrs["long_name"]
    ds.close()
    with pytest.raises(ValueError, match="written in m, not 'deg'"):
        grid.to_xarray(unit="deg")


def test_nc_and_zarr_carry_the_same_content(tmp_path):
    pytest.importorskip("zarr")
    scene = azacc.scenarios.novosibirsk()
    x, y = np.linspace(-100, 300, 11), np.linspace(-100, 500, 13)
    grid = azacc.evaluate_grid(scene, x, y, altitude=9.0)
    azacc.stream_grid(scene, x, y, tmp_path / "g.zarr", per_radar=True, unit="deg", altitude=9.0)
    nc = xr.open_dataset(grid.save(tmp_path / "g.nc", unit="deg"))
    zarr = xr.open_zarr(tmp_path / "g.zarr")
    assert set(zarr.variables) <= set(nc.variables)
    for name in zarr.variables:
        if name == "radar":
            assert list(nc[name].values) == list(zarr[name].values) == list(scene.names)
        else:
            np.testing.assert_allclose(nc[name].values, zarr[name].values, rtol=1e-13)
        assert nc[name].dims == zarr[name].dims
        if "units" in zarr[name].attrs:
            assert nc[name].attrs["units"] == zarr[name].attrs["units"]
    assert {k: nc.attrs[k] for k in ("title", "unit")} == {k: zarr.attrs[k] for k in ("title", "unit")}
    assert nc.attrs["radar_names"].split(",") == list(zarr.attrs["radar_names"])
    nc.close()


def test_cli_save_grid_nc_records_the_scenario(tmp_path, capsys):
    out = tmp_path / "g.nc"
    args = ["map", "--scenario", "west_siberia", "--region", "-200", "200", "-200", "200", "--step", "50"]
    assert (
        main([*args, "--flight-level", "300", "--out", str(tmp_path / "m.png"), "--save-grid", str(out)]) == 0
    )
    capsys.readouterr()
    with xr.open_dataset(out) as ds:
        assert ds.attrs["scenario"] == "West Siberia (illustrative)" and ds.attrs["schedule"] == "balanced"
        assert ds.attrs["flight_level"] == pytest.approx(300) and ds["J"].attrs["units"] == "deg"
        assert ds["crs"].attrs["longitude_of_projection_origin"] == 82.65 and ds["lat"].shape == (9, 9)
        assert list(ds["radar"].values) == ["NSK", "BRN", "KEM", "TOM", "KLP"]
        assert "visible" in ds and "J_k" in ds


def test_without_xarray_nc_is_a_clear_error(described, tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "xarray", None)  # import xarray raises ImportError
    with pytest.raises(ValueError, match=r"needs the xarray package: pip install 'azacc\[netcdf\]'"):
        described.save(tmp_path / "g.nc")
    described.save(tmp_path / "g.npz")  # .npz needs NumPy alone
