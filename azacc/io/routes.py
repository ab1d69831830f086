"""Routes on file: flight plans and polylines written as CSV and GeoJSON, route files read back.

Written files:

- CSV, one row per waypoint: `waypoint` (0, 1, …), `x_km`, `y_km` (the scenario's plane),
  `lat_deg`, `lon_deg` (WGS-84, empty for a plane scenario), `leg` (the name of the leg that
  leaves the waypoint, empty on the last), `eta_s` (time of arrival from the first waypoint, s).
- GeoJSON (RFC 7946, WGS-84 lon/lat): a LineString feature for the route and one Point feature
  per waypoint carrying the CSV's columns as properties. Only for geodetic scenarios (those with
  a tangent plane, `azacc._engine.geodesy.TangentPlane`): a plane scenario has no lon/lat.

Route files read (`read_routes`), for the traffic commands:

- CSV with `x_km`, `y_km` and/or `lat_deg`, `lon_deg` columns, optionally `route` (the route's
  name; rows of one route in flying order; without it the whole file is one route named after
  it) and `flights_per_hour`, `speed_kt`, `flight_level` (constant within a route).
- GeoJSON: LineString features (a FeatureCollection, one Feature or a bare geometry), with
  properties `name`, `flights_per_hour`, `speed_kt`, `flight_level`; other geometries (the
  waypoints' Points this module writes) are skipped.

Units: km on the plane, knots (1 kt = 1.852 km/h) and flight levels (100 ft) at the file's edge;
a `Route` holds km, km/s and km.
"""

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from .._units import SPEED_UNITS

KNOT_KM_S = SPEED_UNITS["kt"]  # km/s per knot
FLIGHT_LEVEL_KM = 100 * 0.3048 / 1000  # km per flight level (100 ft)
CSV_COLUMNS = ("waypoint", "x_km", "y_km", "lat_deg", "lon_deg", "leg", "eta_s")
# What the traffic of one route can be, at the file's edge: (least, most, why). Beyond them a
# value is a typo or a unit slip, and the forecast's information overflows (1e308 flights an
# hour, 1e-300 kt ended in NumPy's "Eigenvalues did not converge").
ROUTE_BOUNDS = {  # key: (least, most, the unit and why)
    "flights_per_hour": (
        0.0,
        3600.0,
        "an hour: one aircraft a second at most, where radar separation (3–5 NM) allows about 100 an "
        "hour on one route at one level",
    ),
    "speed_kt": (5.0, 2000.0, "kt: a slow helicopter to Mach 3"),
    "flight_level": (0.0, 1000.0, "hundreds of feet: the ground to 30 km"),
}
MAX_FLIGHTS_PER_HOUR = ROUTE_BOUNDS["flights_per_hour"][1]


@dataclasses.dataclass(frozen=True)
class Route:
    """A route flown by traffic.

    - `name`: the route's name.
    - `waypoints`: (W, 2) km on the scenario's plane, in flying order (W ≥ 2).
    - `flights_per_hour`: how many aircraft fly it per hour (0–3600: `ROUTE_BOUNDS`, which route
      files are read against, with their speeds in kt and flight levels).
    - `speed_km_s`: their ground speed, km/s (> 0).
    - `altitude_km`: their altitude, km (≥ 0), from the flight level.
    """

    name: str
    waypoints: np.ndarray
    flights_per_hour: float
    speed_km_s: float
    altitude_km: float


def _as_waypoints(waypoints) -> np.ndarray:
    waypoints = np.asarray(waypoints, dtype=np.float64)
    if waypoints.ndim != 2 or waypoints.shape[1] != 2 or waypoints.shape[0] < 2:
        raise ValueError(f"waypoints must have shape (W, 2) km with W ≥ 2, got {waypoints.shape}")
    if not np.isfinite(waypoints).all():
        raise ValueError("waypoints must be finite (km)")
    return waypoints


def _columns(waypoints, plane, legs, eta_s):
    w = waypoints.shape[0]
    legs = [""] * (w - 1) if legs is None else [str(x) for x in legs]
    if len(legs) != w - 1:
        raise ValueError(f"legs must name the {w - 1} legs between {w} waypoints, got {len(legs)} names")
    if eta_s is None:
        eta_s = np.full(w, np.nan)
    eta_s = np.asarray(eta_s, dtype=np.float64)
    if eta_s.shape != (w,):
        raise ValueError(f"eta_s must hold one time per waypoint ({w},), s; got shape {eta_s.shape}")
    if plane is None:
        lat = lon = np.full(w, np.nan)
    else:
        lat, lon = plane.to_geodetic(waypoints)
    return legs + [""], eta_s, np.asarray(lat, float), np.asarray(lon, float)


def _number(v: float, digits: int) -> str:
    return "" if not math.isfinite(v) else f"{v:.{digits}f}"


def write_route_csv(path, waypoints, plane=None, legs=None, eta_s=None) -> Path:
    """Write a polyline as CSV, one row per waypoint (columns: see the module docstring).

    **Arguments:**

    - `path`: the file to write.
    - `waypoints`: (W, 2) km on the plane, in flying order.
    - `plane`: the scenario's `TangentPlane` (for `lat_deg`, `lon_deg`), or None (left empty).
    - `legs`: W − 1 names of the legs (e.g. "zone 1", "transit"), or None.
    - `eta_s`: (W,) time of arrival at each waypoint, s, or None (left empty).

    **Returns:**

    The path written.
    """
    path = Path(path)
    waypoints = _as_waypoints(waypoints)
    legs, eta, lat, lon = _columns(waypoints, plane, legs, eta_s)
    with path.open("w", newline="") as f:
        out = csv.writer(f)
        out.writerow(CSV_COLUMNS)
        for i, (x, y) in enumerate(waypoints):
            out.writerow(
                [
                    i,
                    f"{x:.6f}",
                    f"{y:.6f}",
                    _number(lat[i], 8),
                    _number(lon[i], 8),
                    legs[i],
                    _number(eta[i], 3),
                ]
            )
    return path


def route_geojson(waypoints, plane, legs=None, eta_s=None, properties=None) -> dict:
    """A polyline as a GeoJSON FeatureCollection (WGS-84 lon/lat): a LineString and its waypoints.

    **Arguments:**

    - `waypoints`, `legs`, `eta_s`: as `write_route_csv`.
    - `plane`: the scenario's `TangentPlane`; a plane scenario (None) has no lon/lat, and is
      refused with a `ValueError`.
    - `properties`: a dict of further properties of the LineString (e.g. its name).

    **Returns:**

    The FeatureCollection as a dict (for `json.dump`).
    """
    if plane is None:
        raise ValueError(
            "GeoJSON needs WGS-84 coordinates, and this scenario has none (its radars are given in "
            "x_km, y_km with no [plane] table): write the CSV instead, or add a [plane] table "
            "(lat_deg, lon_deg of the tangent point) to the scenario"
        )
    waypoints = _as_waypoints(waypoints)
    legs, eta, lat, lon = _columns(waypoints, plane, legs, eta_s)
    line = {
        "type": "Feature",
        "geometry": {"type": "LineString", "coordinates": [[float(a), float(b)] for a, b in zip(lon, lat)]},
        "properties": dict(properties or {}),
    }
    points = [
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": [float(lon[i]), float(lat[i])]},
            "properties": {
                "waypoint": i,
                "x_km": float(waypoints[i, 0]),
                "y_km": float(waypoints[i, 1]),
                "leg": legs[i],
                "eta_s": float(eta[i]) if math.isfinite(eta[i]) else None,
            },
        }
        for i in range(waypoints.shape[0])
    ]
    return {"type": "FeatureCollection", "features": [line, *points]}


def write_route_geojson(path, waypoints, plane, legs=None, eta_s=None, properties=None) -> Path:
    """Write `route_geojson(waypoints, plane, legs, eta_s, properties)` to `path`; returns it."""
    collection = route_geojson(waypoints, plane, legs, eta_s, properties)
    path = Path(path)
    with path.open("w") as f:
        json.dump(collection, f, indent=1)
        f.write("\n")
    return path


def flight_plan_prefix(path) -> Path:
    """A flight plan's file prefix from what a user typed: `flight`, or `flight.csv` or
    `flight.geojson` (its suffix dropped, so that no file is called flight.csv.csv)."""
    path = Path(path)
    return path.with_suffix("") if path.suffix.lower() in (".csv", ".geojson") else path


def flight_plan_paths(prefix, plane=None) -> list[Path]:
    """The files `write_flight_plan` writes: PREFIX.csv and, with a `plane`, PREFIX.geojson."""
    prefix = Path(prefix)
    paths = [prefix.with_name(prefix.name + ".csv")]
    return paths if plane is None else [*paths, prefix.with_name(prefix.name + ".geojson")]


def write_flight_plan(prefix, plan, plane=None) -> list[Path]:
    """Write a `FlightPlan` as PREFIX.csv and, for a geodetic scenario, PREFIX.geojson.

    **Arguments:**

    - `prefix`: the files' path without suffix.
    - `plan`: an `azacc.FlightPlan`.
    - `plane`: the scenario's `TangentPlane`, or None (a plane scenario: CSV only).

    **Returns:**

    The paths written.
    """
    paths = flight_plan_paths(prefix, plane)
    eta = np.concatenate([[0.0], np.cumsum(plan.durations)])
    names = list(plan.leg_names)
    csv_path = write_route_csv(paths[0], plan.waypoints, plane, names, eta)
    if plane is None:
        return [csv_path]
    properties = {
        "name": "calibration flight",
        "total_time_s": float(plan.total_time),
        "total_distance_km": float(plan.total_distance),
        "speed_kt": float(plan.speed / KNOT_KM_S),
        "flight_level": float(plan.altitude / FLIGHT_LEVEL_KM),
    }
    geo = write_route_geojson(paths[1], plan.waypoints, plane, names, eta, properties)
    return [csv_path, geo]


def _route(name, points, values, defaults, where) -> Route:
    settings = {}
    for key, (least, most, why) in ROUTE_BOUNDS.items():
        given = {v for v in values.get(key, []) if v is not None}
        if len(given) > 1:
            raise ValueError(
                f"{where}: route {name!r} has several values of {key!r} ({sorted(given)}); give one"
            )
        value = given.pop() if given else defaults[key]
        if value is None:
            raise ValueError(
                f"{where}: route {name!r} has no {key!r}: add it to the file (a column or property) "
                "or give a default"
            )
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: route {name!r}: {key!r} must be a number, got {value!r}") from None
        if not (math.isfinite(value) and least <= value <= most):
            raise ValueError(
                f"{where}: route {name!r}: {key!r} must lie in {least:g}–{most:g} {why}; got {value:g}"
            )
        settings[key] = value
    points = np.asarray(points, dtype=np.float64)
    if points.shape[0] < 2:
        raise ValueError(f"{where}: route {name!r} needs at least 2 waypoints, got {points.shape[0]}")
    if not np.isfinite(points).all():
        raise ValueError(f"{where}: route {name!r} has a waypoint that is not finite")
    return Route(
        name,
        points,
        settings["flights_per_hour"],
        settings["speed_kt"] * KNOT_KM_S,
        settings["flight_level"] * FLIGHT_LEVEL_KM,
    )


def _float(text, where, column):
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{where}: column {column!r} must be a number, got {text!r}") from None


def _read_csv(path: Path, plane, defaults) -> list[Route]:
    rows = _csv_rows(path)
    columns = set(rows[0]) if rows else set()
    has_xy = {"x_km", "y_km"} <= columns
    has_ll = {"lat_deg", "lon_deg"} <= columns
    if not has_xy and not has_ll:
        raise ValueError(
            f"{path}: a route CSV needs columns x_km, y_km (km on the plane) or lat_deg, lon_deg"
        )
    routes: dict[str, dict] = {}
    for i, row in enumerate(rows):
        where = f"{path}, row {i + 2}"
        name = (row.get("route") or "").strip() or path.stem
        route = routes.setdefault(name, {"points": [], "values": {}})
        route["points"].append(_waypoint(row, plane, where))
        for key in ("flights_per_hour", "speed_kt", "flight_level"):
            text = (row.get(key) or "").strip()
            if text:
                route["values"].setdefault(key, []).append(_float(text, where, key))
    if not routes:
        raise ValueError(f"{path}: no waypoints")
    return [_route(n, r["points"], r["values"], defaults, str(path)) for n, r in routes.items()]


def _csv_rows(path: Path) -> list[dict]:
    """The rows of the route CSV file `path`, {column: cell}; `ValueError` for a file that is
    not UTF-8 CSV."""
    with path.open(newline="", encoding="utf-8-sig") as f:
        reader = csv.DictReader(f)
        try:
            return list(reader)
        except csv.Error as e:  # a cell over the csv module's limit (128 KiB), a NUL byte, …
            raise ValueError(
                f"{path}, line {reader.line_num}: not a CSV row a route file can hold ({e})"
            ) from None
        except UnicodeDecodeError:
            raise ValueError(f"{path}: not a text (UTF-8 CSV) file") from None


def _waypoint(row: dict, plane, where: str) -> np.ndarray:
    """(2,) km on the plane: the waypoint of a route CSV row, from lat_deg, lon_deg when there is
    a tangent `plane`, else from x_km, y_km; `ValueError` (at `where`) for neither."""
    lat, lon = (row.get("lat_deg") or "").strip(), (row.get("lon_deg") or "").strip()
    x, y = (row.get("x_km") or "").strip(), (row.get("y_km") or "").strip()
    if plane is not None and lat and lon:
        return plane.to_plane(_float(lat, where, "lat_deg"), _float(lon, where, "lon_deg"))
    if x and y:
        return np.array([_float(x, where, "x_km"), _float(y, where, "y_km")])
    if lat and lon:
        raise ValueError(
            f"{where}: the waypoint is given in lat_deg, lon_deg only, and no tangent plane "
            "was given: use a geodetic scenario (or give x_km, y_km)"
        )
    raise ValueError(f"{where}: the waypoint has neither x_km, y_km nor lat_deg, lon_deg")


def _read_geojson(path: Path, plane, defaults) -> list[Route]:
    data = _json(path)
    if plane is None:
        raise ValueError(
            f"{path}: GeoJSON routes are in WGS-84 lon/lat, and this scenario has no tangent plane "
            "(radars in x_km, y_km): give the routes as CSV with x_km, y_km, or use a geodetic scenario"
        )
    routes = []
    for i, feature in enumerate(_features(path, data)):
        if feature is None:
            continue
        route = _feature_route(feature, f"{path}, feature {i}", plane, defaults, len(routes) + 1)
        if route is not None:
            routes.append(route)
    if not routes:
        raise ValueError(f"{path}: no LineString feature (a route is a LineString of [lon, lat] positions)")
    return routes


def _json(path: Path):
    """The JSON value of the file `path`; `ValueError` for one that is not JSON."""
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON: {e}") from None
    except RecursionError:
        raise ValueError(f"{path}: nested too deeply to be GeoJSON") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a UTF-8 text file, so not GeoJSON") from None


def _features(path: Path, data) -> list:
    """The features of a GeoJSON value: a FeatureCollection's, a Feature, or a geometry as one
    feature without properties."""
    if not isinstance(data, dict):
        raise ValueError(f"{path}: GeoJSON must be an object (FeatureCollection, Feature or geometry)")
    if data.get("type") == "FeatureCollection":
        features = data.get("features", [])
        if not isinstance(features, list):
            raise ValueError(f"{path}: a FeatureCollection's 'features' must be a list of features")
        return features
    if data.get("type") == "Feature":
        return [data]
    return [{"type": "Feature", "geometry": data, "properties": {}}]


def _feature_route(feature, where: str, plane, defaults, number: int) -> Route | None:
    """The `Route` of a GeoJSON feature (named by its `name` property, else "route `number`"),
    None for a feature that is not a LineString; `ValueError` (at `where`) for a malformed one."""
    if not isinstance(feature, dict):
        raise ValueError(f"{where}: a feature must be an object with 'geometry' and 'properties'")
    geometry = feature.get("geometry") or {}
    props = feature.get("properties") or {}
    for key, value in (("geometry", geometry), ("properties", props)):
        if not isinstance(value, dict):
            raise ValueError(f"{where}: '{key}' must be an object, got {type(value).__name__}")
    if geometry.get("type") != "LineString":
        return None
    name = str(props.get("name") or f"route {number}")
    try:
        lonlat = np.asarray([c[:2] for c in geometry["coordinates"]], dtype=np.float64)
    except (KeyError, TypeError, ValueError, IndexError):
        raise ValueError(f"{where}: a LineString needs coordinates [[lon, lat], ...] in degrees") from None
    if lonlat.ndim != 2 or lonlat.shape[1] != 2 or lonlat.shape[0] < 2:
        raise ValueError(f"{where}: route {name!r} needs at least 2 positions [lon, lat] in degrees")
    if not np.isfinite(lonlat).all() or (np.abs(lonlat[:, 1]) > 90).any():
        raise ValueError(f"{where}: route {name!r} has a position outside [-180, 360] × [-90, 90] degrees")
    points = plane.to_plane(lonlat[:, 1], lonlat[:, 0])
    values = {k: [props[k]] for k in ("flights_per_hour", "speed_kt", "flight_level") if k in props}
    return _route(name, points, values, defaults, where)


def read_routes(
    path, plane=None, *, flights_per_hour=None, speed_kt=None, flight_level=None
) -> list["Route"]:
    """Read the routes of a CSV or GeoJSON file (formats: see the module docstring).

    **Arguments:**

    - `path`: a `.csv` file, or a `.geojson` / `.json` file.
    - `plane`: the scenario's `TangentPlane` (needed for lon/lat), or None for a plane scenario.
    - `flights_per_hour`, `speed_kt` (kt), `flight_level` (hundreds of feet): defaults for routes
      whose file does not give them; a route with neither is refused.

    **Returns:**

    A list of `Route`, in file order, waypoints in km on the plane.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such route file")
    defaults = {"flights_per_hour": flights_per_hour, "speed_kt": speed_kt, "flight_level": flight_level}
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return _read_csv(path, plane, defaults)
    if suffix in (".geojson", ".json"):
        return _read_geojson(path, plane, defaults)
    raise ValueError(f"{path}: unknown route file type {suffix!r}; allowed: .csv, .geojson, .json")
