"""A `GridMap` as an `xarray.Dataset` with NetCDF-CF metadata, and the `.nc` files written from it.

The dataset has dimensions (y, x, radar):

- coordinates `x`, `y` (km, CF projection coordinates on the tangent plane), `radar` (names),
  `radar_x`, `radar_y` (km); for geodetic scenarios 2-D `lat`, `lon` (degrees, WGS84) from the
  `TangentPlane`, and the scalar `crs`, the plane as a CF grid mapping;
- data variables `J` (y, x), `J_k` (y, x, radar) and `visible` (y, x), when the map holds them;
- attributes: the scenario, the kind mapped and the kinds estimated, the flight level and
  altitude, the schedule, the unit and azacc's version.

The variables and the attributes `title`, `radar_names`, `unit` are those of the Zarr stores
`stream_grid` writes, so a map reads the same from either. Needs the `xarray` package
(`pip install 'azacc[netcdf]'`, which also brings h5netcdf for NetCDF-4 files).

The grid mapping. azacc's plane is PROJ's `sterea`, EPSG method 9809 (oblique stereographic:
the ellipsoid mapped conformally to a sphere, then projected), scale 1 at the tangent point.
CF's nearest mapping is `stereographic`, whose parameters are written, but a reader that takes
CF's name literally (PROJ's `stere`, on the ellipsoid) places points some 0.05 km off at 400 km
from the tangent point, 0.25 km at 1000 km. The `crs_wkt` attribute names method 9809 exactly;
pyproj (`CRS.from_cf`), GDAL and rioxarray read it first.
"""

from pathlib import Path

import numpy as np

TITLE = "azacc bias-estimation accuracy map"
FOOT_KM = 0.3048e-3
ENGINES = ("h5netcdf", "netcdf4", "scipy")  # NetCDF-4 (HDF5), NetCDF-4 (libnetcdf), NetCDF-3


def _xarray():
    try:
        import xarray
    except ImportError:
        raise ValueError(
            "a map as an xarray Dataset or a .nc file needs the xarray package: "
            "pip install 'azacc[netcdf]' (or pip install xarray h5netcdf), or save to .npz"
        ) from None
    return xarray


def plane_crs(plane):
    """The pyproj `CRS` of a `TangentPlane` (its own definition, `TangentPlane.crs`)."""
    return plane.crs


def grid_mapping(plane) -> dict:
    """The CF grid-mapping attributes of a `TangentPlane` (see the module's docstring)."""
    crs = plane_crs(plane)
    ellipsoid = crs.ellipsoid
    return {
        "grid_mapping_name": "stereographic",
        "latitude_of_projection_origin": float(plane.lat_deg),
        "longitude_of_projection_origin": float(plane.lon_deg),
        "scale_factor_at_projection_origin": 1.0,
        "false_easting": 0.0,
        "false_northing": 0.0,
        "semi_major_axis": float(ellipsoid.semi_major_metre),
        "inverse_flattening": float(ellipsoid.inverse_flattening),
        "reference_ellipsoid_name": "WGS 84",
        "longitude_of_prime_meridian": 0.0,
        "crs_wkt": crs.to_wkt(),
        "comment": "PROJ +proj=sterea (EPSG method 9809, oblique stereographic), x east and y north "
        "in km; crs_wkt is exact, the CF stereographic parameters approximate it",
    }


def to_dataset(grid, unit: str | None = None):
    """The `GridMap` `grid` as an `xarray.Dataset`, criteria in `unit` (default rad for azimuth
    maps, the kind's display unit m, ppm or ms otherwise), coordinates in km."""
    from .._engine.biases import criterion_unit

    xr = _xarray()
    unit, convert = criterion_unit(grid.kind, unit)
    return xr.Dataset(
        _variables(grid, unit, convert), coords=_coordinates(grid), attrs=_attributes(grid, unit)
    )


_X_ATTRS = {
    "units": "km",
    "standard_name": "projection_x_coordinate",
    "long_name": "x (east) on the tangent plane",
    "axis": "X",
}
_Y_ATTRS = {
    "units": "km",
    "standard_name": "projection_y_coordinate",
    "long_name": "y (north) on the tangent plane",
    "axis": "Y",
}


def _coordinates(grid) -> dict:
    """The dataset's coordinates: x, y (km), the radars and their sites, and on a tangent plane
    lat, lon (degrees) and the grid mapping `crs`."""
    x = np.asarray(grid.x, np.float64)
    y = np.asarray(grid.y, np.float64)
    positions = np.asarray(grid.positions, np.float64)
    coords = {
        "x": ("x", x, dict(_X_ATTRS)),
        "y": ("y", y, dict(_Y_ATTRS)),
        "radar": ("radar", np.array(grid.names, dtype=str), {"long_name": "radar name"}),
        "radar_x": ("radar", positions[:, 0], {"units": "km", "long_name": "radar site, x (east)"}),
        "radar_y": ("radar", positions[:, 1], {"units": "km", "long_name": "radar site, y (north)"}),
    }
    if grid.plane is not None:
        lat, lon = grid.plane.to_geodetic(np.stack(np.meshgrid(x, y), -1))
        coords["lat"] = (
            ("y", "x"),
            np.asarray(lat, np.float64),
            {"units": "degrees_north", "standard_name": "latitude", "long_name": "latitude (WGS84)"},
        )
        coords["lon"] = (
            ("y", "x"),
            np.asarray(lon, np.float64),
            {"units": "degrees_east", "standard_name": "longitude", "long_name": "longitude (WGS84)"},
        )
        coords["crs"] = ((), np.int32(0), grid_mapping(grid.plane))
    return coords


def _variables(grid, unit: str, convert) -> dict:
    """The dataset's data variables: J, and J_k and visible where the map has them, criteria in
    `unit` (`convert`: from library units)."""
    kind = grid.kind
    mapped = {"grid_mapping": "crs"} if grid.plane is not None else {}
    data = {
        "J": (
            ("y", "x"),
            np.asarray(convert(grid.J), np.float64),
            {
                "units": unit,
                "long_name": f"J: root sum of the variances of the radars' {kind} biases",
                "bias_kind": grid.kind,
                **mapped,
            },
        )
    }
    if grid.J_k is not None:
        data["J_k"] = (
            ("y", "x", "radar"),
            np.asarray(convert(grid.J_k), np.float64),
            {
                "units": unit,
                "long_name": f"J_k: standard deviation of each radar's {kind} bias",
                "bias_kind": grid.kind,
                **mapped,
            },
        )
    if grid.visible is not None:
        data["visible"] = (
            ("y", "x"),
            np.asarray(grid.visible, np.int32),
            {"units": "1", "long_name": "number of radars that see the point", **mapped},
        )
    return data


def _attributes(grid, unit: str) -> dict:
    """The dataset's global attributes: CF conventions, azacc's version, the radars, the
    criterion, and the scenario, schedule, altitude and tangent point where known."""
    from .. import __version__

    attrs = {
        "title": TITLE,
        "Conventions": "CF-1.8",
        "source": f"azacc {__version__}",
        "azacc_version": __version__,
        "radar_names": ",".join(grid.names),
        "unit": unit,
        "criterion_kind": grid.kind,
        "biases": ",".join(grid.biases),
    }
    if grid.scenario is not None:
        attrs["scenario"] = grid.scenario
    if grid.schedule is not None:
        attrs["schedule"] = grid.schedule
    if grid.altitude is not None:
        attrs["altitude_km"] = float(grid.altitude)
        attrs["flight_level"] = round(float(grid.altitude) / FOOT_KM / 100, 6)
    if grid.plane is not None:
        attrs["tangent_point_lat_deg"] = float(grid.plane.lat_deg)
        attrs["tangent_point_lon_deg"] = float(grid.plane.lon_deg)
    return attrs


def netcdf_engine(engine: str | None = None) -> str:
    """The xarray engine a `.nc` file is written with: `engine` itself, or the first installed
    of h5netcdf (NetCDF-4), netCDF4 (NetCDF-4) and scipy (NetCDF-3)."""
    if engine is not None:
        if engine not in ENGINES:
            raise ValueError(f"unknown NetCDF engine {engine!r}; allowed: {', '.join(ENGINES)}")
        return engine
    import importlib.util

    if importlib.util.find_spec("h5netcdf") and importlib.util.find_spec("h5py"):
        return "h5netcdf"
    if importlib.util.find_spec("netCDF4"):
        return "netcdf4"
    return "scipy"


def write_netcdf(grid, path: str | Path, unit: str | None = None, engine: str | None = None) -> Path:
    """Write `to_dataset(grid, unit)` to the `.nc` file `path` with `netcdf_engine(engine)`."""
    path = Path(path)
    ds = to_dataset(grid, unit)
    engine = netcdf_engine(engine)
    # No missing values: J is inf where it cannot be estimated, never a fill value.
    encoding = {name: {"_FillValue": None} for name in ds.variables if ds[name].dtype.kind == "f"}
    try:
        ds.to_netcdf(path, engine=engine, encoding=encoding)
    except ImportError as e:  # an engine named but not installed
        raise ValueError(f"{path}: writing NetCDF with {engine} needs {e.name or engine}: {e}") from None
    return path
