"""Scenario files: TOML with one `[[radar]]` table per radar, read into a `Scene`.

    name = "My network"            # optional
    description = "..."            # optional

    [[radar]]
    name = "A"
    x_km = 0.0                     # east of the tangent point
    y_km = 0.0                     # north
    sigma_range_m = 45.0           # random range error, 1σ
    sigma_azimuth_deg = 0.05       # random azimuth error, 1σ
    n = 60                         # measurements in the observation window

A radar may instead be placed by `lat_deg`, `lon_deg` (WGS84) and `height_m`; the plane is then
the stereographic plane tangent at the `[plane]` table's `lat_deg`, `lon_deg`, or by default at
the sites' centroid. Instead of `n`, `scan_period_s`, `window_s` and `p_detect` (default 1) give
n = window_s / scan_period_s × p_detect.

For ASTERIX recordings (`azacc.io.asterix`), which name a radar by its data source identifier,
each radar gives `sac` and `sic` (integers 0–255, system area and system identification codes;
the pair unique across the radars):

    sac = 1
    sic = 1

Two optional tables configure the commands:

    [map]                          # azacc map
    region = [-100, 300, -100, 500]   # xmin, xmax, ymin, ymax, km
    step_km = 1.0

    [study]                        # azacc optimise / azacc sensitivities / map / estimate
    criterion = "J"                # or "J_view" (J over the radars in view), or "J_k=NAME"
    biases = ["azimuth", "range"]  # the bias kinds estimated (default ["azimuth"])
    bounds = [-100, 300, -100, 500]   # where zones or sites may lie, km
    region = [50, 250, 100, 400]   # region of interest, km
    region_step_km = 4.0
    movable = ["E"]
    aggregate = "mean"             # or "max"
    min_separation_km = 20.0
    allowed_polygon = [[0, 0], [100, 0], [50, 80]]   # km
    starts = 32
    max_steps = 200

A reference sensor (ADS-B, multilateration) that reports the aircraft's position without bias:

    [[reference]]
    name = "ADS-B"                 # optional
    sigma_position_m = 30.0        # position error, 1σ per axis
    n = 60                         # reports in the window; or rate_hz = 1.0 (with window_s)

Errors name the file, the radar and the key, so that a person can fix the file from the message
alone.
"""

import dataclasses
import math
import tomllib
import warnings
from pathlib import Path

import numpy as np

from ._engine.biases import KINDS
from ._engine.geodesy import RadarSites, TangentPlane
from ._engine.scene import (
    MIN_PLAUSIBLE_SIGMA_AZIMUTH_RAD,
    MIN_PLAUSIBLE_SIGMA_RANGE_KM,
    PLAUSIBLE_SIGMA_AZIMUTH_RAD,
    PLAUSIBLE_SIGMA_RANGE_KM,
    PlausibilityWarning,
    Scene,
)
from ._units import to_rad

_TOP_KEYS = {"name", "description", "radar", "map", "study", "plane", "reference"}
# key: (rule, check); every radar needs the required keys, one way to place it and one to count.
_RADAR_KEYS = {
    "name": ("a non-empty string", lambda v: isinstance(v, str) and v.strip() != ""),
    "x_km": ("a number (km east)", lambda v: _number(v)),
    "y_km": ("a number (km north)", lambda v: _number(v)),
    "lat_deg": ("a number in [-90, 90] (degrees north, WGS84)", lambda v: _number(v) and -90 <= v <= 90),
    "lon_deg": ("a number in [-180, 360] (degrees east, WGS84)", lambda v: _number(v) and -180 <= v <= 360),
    "height_m": ("a number ≥ 0 (antenna height, metres)", lambda v: _number(v) and v >= 0),
    "sigma_range_m": ("a number > 0 (metres)", lambda v: _number(v) and v > 0),
    "sigma_azimuth_deg": ("a number > 0 (degrees)", lambda v: _number(v) and v > 0),
    "n": ("a number > 0 (measurements in the window)", lambda v: _number(v) and v > 0),
    "scan_period_s": ("a number > 0 (seconds)", lambda v: _number(v) and v > 0),
    "window_s": ("a number > 0 (seconds)", lambda v: _number(v) and v > 0),
    "p_detect": ("a number in (0, 1]", lambda v: _number(v) and 0 < v <= 1),
    "phase_s": ("a number (s: when the beam points north)", lambda v: _number(v)),
    "max_range_km": ("a number > 0 (instrumented range, km)", lambda v: _number(v) and v > 0),
    "min_range_km": ("a number ≥ 0 (blind zone, km)", lambda v: _number(v) and v >= 0),
    "sac": ("an integer in [0, 255] (ASTERIX system area code)", lambda v: _byte(v)),
    "sic": ("an integer in [0, 255] (ASTERIX system identification code)", lambda v: _byte(v)),
}
_REQUIRED = ("name", "sigma_range_m", "sigma_azimuth_deg")
_PLANE_KEYS = {  # (check, rule), as for [map] and [study]
    "lat_deg": (lambda v: _number(v) and -90 <= v <= 90, "a number in [-90, 90] (degrees)"),
    "lon_deg": (lambda v: _number(v) and -180 <= v <= 360, "a number in [-180, 360] (degrees)"),
}


class ScenarioError(ValueError):
    """A scenario file that cannot be read; the message names the file, radar and key."""


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A scene with the title, description and command settings of the file it came from."""

    scene: Scene
    name: str
    description: str = ""
    path: Path | None = None
    map: dict = dataclasses.field(default_factory=dict)
    study: dict = dataclasses.field(default_factory=dict)
    plane: TangentPlane | None = None  # the tangent plane, for geodetic scenarios
    heights_m: np.ndarray | None = None  # antenna heights, m (for coverage)
    scans: object = None  # Scans, when every radar gives scan_period_s and one window_s
    sensors: object = None  # Scans of the radars that give scan_period_s (5 s for the others), no window
    reference: object = None  # Reference, from the [[reference]] tables
    sac_sic: tuple = ()  # per radar, its (sac, sic) for ASTERIX, or None where not given

    def asterix_sources(self) -> dict[tuple[int, int], str]:
        """{(SAC, SIC): radar name}, the radars of ASTERIX recordings; a clear `ScenarioError`
        naming the radars without `sac` and `sic`."""
        names = self.scene.names
        missing = [n for n, pair in zip(names, self.sac_sic or (None,) * len(names)) if pair is None]
        if missing:
            raise ScenarioError(
                f"{self.path or self.name}: radar(s) {', '.join(map(repr, missing))} lack `sac` and `sic` "
                "keys: ASTERIX recordings name each radar by its SAC/SIC (I048/010); add e.g. "
                "sac = 1 and sic = 1 to each [[radar]] table"
            )
        return {pair: n for n, pair in zip(names, self.sac_sic)}

    @property
    def sites(self):
        """The radars on the Earth (`RadarSites`: what each measures from its own north) for a
        geodetic scenario; None for one on the plane alone."""
        return None if self.plane is None else RadarSites.of(self.plane, self.scene)

    @property
    def biases(self) -> tuple[str, ...]:
        """The [study] table's bias kinds (default azimuth only)."""
        return tuple(self.study.get("biases", ("azimuth",)))

    def require_scans(self):
        """The scenario's `Scans`, or a clear error saying which keys are missing."""
        if self.scans is None:
            raise ScenarioError(
                f"{self.path or self.name}: a real schedule needs scan_period_s and window_s for "
                "every radar, with the same window_s"
            )
        return self.scans


def _is_box(v) -> bool:
    return isinstance(v, list) and len(v) == 4 and all(_number(x) for x in v) and v[0] < v[1] and v[2] < v[3]


def _is_positive(v) -> bool:
    return _number(v) and v > 0


def _is_count(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 1


def _is_polygon(v) -> bool:
    return (
        isinstance(v, list)
        and len(v) >= 3
        and all(isinstance(p, list) and len(p) == 2 and all(_number(x) for x in p) for p in v)
    )


_BOX = "four numbers [xmin, xmax, ymin, ymax] km with xmin < xmax and ymin < ymax"
_MAP_KEYS = {
    "region": (_is_box, _BOX),
    "step_km": (_is_positive, "a number > 0 (km)"),
}
_STUDY_KEYS = {
    "criterion": (
        lambda v: isinstance(v, str) and (v in ("J", "J_view") or v.startswith("J_k=")),
        '"J", "J_view" or "J_k=NAME"',
    ),
    "biases": (
        lambda v: isinstance(v, list) and v and all(b in KINDS for b in v) and len(set(v)) == len(v),
        f"a list of distinct bias kinds among {', '.join(map(repr, KINDS))}",
    ),
    "bounds": (_is_box, _BOX),
    "region": (_is_box, _BOX),
    "region_step_km": (_is_positive, "a number > 0 (km)"),
    "movable": (
        lambda v: isinstance(v, list) and all(isinstance(x, str) for x in v),
        "a list of radar names",
    ),
    "aggregate": (lambda v: v in ("mean", "max"), '"mean" or "max"'),
    "min_separation_km": (lambda v: _number(v) and v >= 0, "a number ≥ 0 (km)"),
    "allowed_polygon": (_is_polygon, "a list of at least three [x, y] km vertices"),
    "starts": (_is_count, "an integer ≥ 1"),
    "max_steps": (_is_count, "an integer ≥ 1"),
}


def _parse_table(data: dict, table: str, keys: dict, source: str, names) -> dict:
    values = data.get(table, {})
    if not isinstance(values, dict):
        raise ScenarioError(f"{source}: '{table}' must be a table, written [{table}]")
    for key, value in values.items():
        if key not in keys:
            raise ScenarioError(f"{source}: [{table}]: unknown key {key!r}; allowed: {', '.join(keys)}")
        ok, rule = keys[key]
        if not ok(value):
            raise ScenarioError(f"{source}: [{table}]: key {key!r} must be {rule}, got {value!r}")
    named = list(values.get("movable", []))
    if values.get("criterion", "J").startswith("J_k="):
        named.append(values["criterion"].removeprefix("J_k="))
    for name in named:
        if name not in names:
            raise ScenarioError(
                f"{source}: [{table}]: unknown radar {name!r}; the radars are {', '.join(names)}"
            )
    return dict(values)


def _byte(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= 255


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def parse_scenario(data: dict, source: str) -> Scenario:
    """Build a `Scenario` from TOML data already parsed; `source` names it in error messages."""
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise ScenarioError(
            f"{source}: unknown top-level key {unknown[0]!r}; allowed: {', '.join(sorted(_TOP_KEYS))}"
        )
    for key in ("name", "description"):
        if key in data and not isinstance(data[key], str):
            raise ScenarioError(f"{source}: key {key!r} must be a string")
    radars = data.get("radar")
    if radars is None:
        raise ScenarioError(
            f"{source}: no [[radar]] tables; a scenario needs at least one radar (two without a reference sensor)"
        )
    if not isinstance(radars, list) or not all(isinstance(r, dict) for r in radars):
        raise ScenarioError(f"{source}: 'radar' must be an array of tables, written [[radar]]")
    if len(radars) < 1:
        raise ScenarioError(f"{source}: no [[radar]] tables; a scenario needs at least one radar")
    _check_radars(radars, source)
    plane = _plane(data, radars, source)
    scene = _scene(radars, plane)
    return Scenario(
        scene,
        data.get("name", Path(source).stem),
        data.get("description", ""),
        map=_parse_table(data, "map", _MAP_KEYS, source, scene.names),
        study=_parse_table(data, "study", _STUDY_KEYS, source, scene.names),
        plane=plane,
        heights_m=np.array([r.get("height_m", 0.0) for r in radars], dtype=np.float64),
        scans=_scans(radars),
        sensors=_sensors(radars),
        reference=_reference(data, source, radars),
        sac_sic=tuple((r["sac"], r["sic"]) if "sac" in r else None for r in radars),
    )


def _check_radars(radars: list, source: str) -> None:
    """Each [[radar]] table checked (`_check_radar`), its σ's looked at, and names and SAC/SIC
    pairs unique across the tables."""
    names: dict[str, int] = {}
    pairs: dict[tuple[int, int], int] = {}
    for i, radar in enumerate(radars, start=1):
        named = isinstance(radar.get("name"), str) and radar["name"].strip()
        label = f"radar #{i}" + (f" ({radar['name']!r})" if named else "")
        _check_radar(radar, f"{source}: {label}")
        _warn_implausible_sigmas(radar, f"{source}: {label}")
        if radar["name"] in names:
            raise ScenarioError(
                f"{source}: {label}: duplicate radar name {radar['name']!r} "
                f"(also radar #{names[radar['name']]})"
            )
        names[radar["name"]] = i
        if "sac" in radar:
            pair = (radar["sac"], radar["sic"])
            if pair in pairs:
                raise ScenarioError(
                    f"{source}: {label}: keys 'sac', 'sic' = {pair[0]}, {pair[1]} are also radar "
                    f"#{pairs[pair]}'s; each radar needs its own SAC/SIC pair"
                )
            pairs[pair] = i


def _scene(radars: list, plane) -> Scene:
    """The `Scene` of checked [[radar]] tables, in km and rad, sites on `plane` where geodetic."""
    positions = np.array(
        [
            [r["x_km"], r["y_km"]] if "x_km" in r else plane.to_plane(r["lat_deg"], r["lon_deg"])
            for r in radars
        ],
        dtype=np.float64,
    )
    counts = [
        r["n"] if "n" in r else r["window_s"] / r["scan_period_s"] * r.get("p_detect", 1.0) for r in radars
    ]
    coverage = {}
    if any("max_range_km" in r or "min_range_km" in r for r in radars):
        coverage = dict(
            max_range=np.array([r.get("max_range_km", np.inf) for r in radars], dtype=np.float64),
            min_range=np.array([r.get("min_range_km", 0.0) for r in radars], dtype=np.float64),
        )
    with warnings.catch_warnings():
        # The σ's were checked against the Scene's own bounds above, in the file's units and
        # naming the file and key (`_warn_implausible_sigmas`): the Scene's copy, in km and rad
        # and without the file, would say the same thing a second time, and less well.
        warnings.simplefilter("ignore", PlausibilityWarning)
        return Scene(
            height=np.array([r.get("height_m", 0.0) for r in radars], dtype=np.float64) / 1000,
            **coverage,
            positions=positions,
            sigma_range=np.array([r["sigma_range_m"] for r in radars], dtype=np.float64) / 1000,
            sigma_azimuth=to_rad(np.array([r["sigma_azimuth_deg"] for r in radars], dtype=np.float64), "deg"),
            n=np.array(counts, dtype=np.float64),
            names=[r["name"] for r in radars],
        )


_REFERENCE_KEYS = {
    "name": ("a string", lambda v: isinstance(v, str)),
    "sigma_position_m": ("a number > 0 (metres, 1σ per axis)", lambda v: _number(v) and v > 0),
    "n": ("a number > 0 (reports in the observation window)", lambda v: _number(v) and v > 0),
    "rate_hz": ("a number > 0 (reports per second)", lambda v: _number(v) and v > 0),
    "window_s": ("a number > 0 (seconds)", lambda v: _number(v) and v > 0),
}


def _reference(data: dict, source: str, radars: list):
    """The [[reference]] tables as one `Reference` (their informations add), or None."""
    from ._engine.sensors import Reference

    tables = data.get("reference")
    if tables is None:
        return None
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise ScenarioError(f"{source}: 'reference' must be an array of tables, written [[reference]]")
    weight = 0.0
    for i, table in enumerate(tables, start=1):
        where = f"{source}: reference #{i}"
        _check_keys(table, _REFERENCE_KEYS, where, required={"sigma_position_m": "position error, metres"})
        n = _reference_count(table, where, radars)
        try:
            Reference.checked(table["sigma_position_m"] / 1000, n)
        except ValueError as e:
            raise ScenarioError(f"{where}: {str(e).removeprefix('Reference: ')}") from None
        weight += n / (table["sigma_position_m"] / 1000) ** 2
    if len(tables) == 1:
        return Reference(tables[0]["sigma_position_m"] / 1000, n)
    # Several: one sensor carrying their summed information n/σ² (σ 1 km, that many reports).
    return Reference(1.0, weight)


def _reference_count(table: dict, where: str, radars: list) -> float:
    """A [[reference]] table's report count: its `n`, or `rate_hz` × the window (its own
    `window_s`, else the radars' one `window_s`)."""
    if "n" in table and "rate_hz" in table:
        raise ScenarioError(f"{where}: give either n, or rate_hz (with a window), not both")
    if "n" in table:
        return table["n"]
    if "rate_hz" not in table:
        raise ScenarioError(f"{where}: missing key 'n' (reports in the window), or give rate_hz")
    windows = {r["window_s"] for r in radars if "window_s" in r}
    window = table.get("window_s", windows.pop() if len(windows) == 1 else None)
    if window is None:
        raise ScenarioError(f"{where}: rate_hz needs window_s (the radars give no single window_s)")
    return table["rate_hz"] * window


def _check_keys(table: dict, rules: dict, where: str, required: dict) -> None:
    """Every key of `table` known to `rules` (key -> (what it must be, test)) and passing its
    test, and every key of `required` (key -> what it holds) present."""
    unknown = sorted(set(table) - set(rules))
    if unknown:
        raise ScenarioError(f"{where}: unknown key {unknown[0]!r}; allowed: {', '.join(rules)}")
    for key, holds in required.items():
        if key not in table:
            raise ScenarioError(f"{where}: missing key {key!r} ({holds})")
    for key, value in table.items():
        rule, ok = rules[key]
        if not ok(value):
            raise ScenarioError(f"{where}: key {key!r} must be {rule}, got {value!r}")


def _sensors(radars):
    from ._engine.sensors import Scans

    if not any("scan_period_s" in r for r in radars):
        return None
    return Scans(
        np.array([r.get("scan_period_s", 5.0) for r in radars], float),
        None,
        np.array([r.get("phase_s", 0.0) for r in radars], float),
        np.array([r.get("p_detect", 1.0) for r in radars], float),
    )


def _scans(radars):
    """The real-schedule `Scans`: when every radar gives scan_period_s and they share one window_s."""
    windows = {r.get("window_s") for r in radars}
    if not all("scan_period_s" in r for r in radars) or len(windows) != 1 or None in windows:
        return None
    return _sensors(radars)._replace(window=float(windows.pop()))


def _check_radar(radar: dict, where: str) -> None:
    _check_keys(radar, _RADAR_KEYS, where, required={key: _RADAR_KEYS[key][0] for key in _REQUIRED})
    _check_position_keys(radar, where)
    for key, other in (("sac", "sic"), ("sic", "sac")):
        if key in radar and other not in radar:
            raise ScenarioError(f"{where}: key {key!r} needs {other!r} too (the ASTERIX SAC/SIC pair)")
    if radar.get("max_range_km", math.inf) <= radar.get("min_range_km", 0.0):
        raise ScenarioError(
            f"{where}: max_range_km {radar['max_range_km']:g} must be above min_range_km "
            f"{radar.get('min_range_km', 0.0):g}"
        )
    _check_count_keys(radar, where)


def _check_position_keys(radar: dict, where: str) -> None:
    """One whole position: x_km and y_km, or lat_deg and lon_deg."""
    planar, geodetic = {"x_km", "y_km"} & set(radar), {"lat_deg", "lon_deg"} & set(radar)
    if planar and geodetic:
        raise ScenarioError(f"{where}: give either x_km and y_km, or lat_deg and lon_deg, not both")
    for pair in (("x_km", "y_km"), ("lat_deg", "lon_deg")):
        given = [k for k in pair if k in radar]
        if len(given) == 1:
            missing = pair[1 - pair.index(given[0])]
            raise ScenarioError(f"{where}: key {given[0]!r} needs {missing!r} too")
    if not planar and not geodetic:
        raise ScenarioError(
            f"{where}: missing position: give x_km and y_km (km on the plane), or lat_deg and lon_deg (WGS84)"
        )


def _check_count_keys(radar: dict, where: str) -> None:
    """One way of counting the measurements: n, or scan_period_s and window_s (and p_detect)."""
    timing = {"scan_period_s", "window_s", "p_detect"} & set(radar)
    if "phase_s" in radar and "scan_period_s" not in radar:
        raise ScenarioError(f"{where}: key 'phase_s' needs 'scan_period_s' too")
    if "n" in radar and timing:
        raise ScenarioError(f"{where}: give either n, or scan_period_s and window_s (and p_detect), not both")
    if "n" not in radar and not {"scan_period_s", "window_s"} <= timing:
        raise ScenarioError(
            f"{where}: missing key 'n' (measurements in the window), or give "
            "scan_period_s and window_s (and p_detect) to count them"
        )


def _warn_implausible_sigmas(radar: dict, where: str) -> None:
    """A `PlausibilityWarning` naming the file, radar and key of a σ that no surveillance radar
    has, with the likely slip in the file's units (the bounds are the Scene's, `_scene`)."""
    sigma_range, sigma_azimuth = radar["sigma_range_m"], radar["sigma_azimuth_deg"]
    low_r, high_r = 1000 * MIN_PLAUSIBLE_SIGMA_RANGE_KM, 1000 * PLAUSIBLE_SIGMA_RANGE_KM
    low_a, high_a = np.degrees(MIN_PLAUSIBLE_SIGMA_AZIMUTH_RAD), np.degrees(PLAUSIBLE_SIGMA_AZIMUTH_RAD)
    typical_r, typical_a = "30–300 m typically", "0.03–0.3° typically"
    slips = []
    if sigma_range < low_r:
        slips.append(
            f"key 'sigma_range_m' = {sigma_range:g} m is below any surveillance radar's ({typical_r}, "
            f"{low_r:g} m at best): was it written in km? ({sigma_range:g} km = {1000 * sigma_range:g} m)"
        )
    elif sigma_range > high_r:
        slips.append(
            f"key 'sigma_range_m' = {sigma_range:g} m is beyond any surveillance radar's ({typical_r}, "
            f"at most {high_r:g} m): check the value and its unit (metres)"
        )
    if sigma_azimuth < low_a:
        slips.append(
            f"key 'sigma_azimuth_deg' = {sigma_azimuth:g}° is below any surveillance radar's ({typical_a}, "
            f"{low_a:g}° at best): was it written in radians? ({sigma_azimuth:g} rad = "
            f"{np.degrees(sigma_azimuth):.3g}°)"
        )
    elif sigma_azimuth > high_a:
        slips.append(
            f"key 'sigma_azimuth_deg' = {sigma_azimuth:g}° is beyond any surveillance radar's ({typical_a}, "
            f"at most {high_a:g}°): check the value and its unit (degrees)"
        )
    for slip in slips:
        warnings.warn(f"{where}: {slip}", PlausibilityWarning, stacklevel=5)


def _plane(data: dict, radars: list, source: str):
    """The tangent plane: the [plane] table, else the centroid of the geodetic sites; None if none."""
    if data.get("plane") is not None:
        table = _parse_table(data, "plane", _PLANE_KEYS, source, ())
        if set(table) != set(_PLANE_KEYS):
            raise ScenarioError(f"{source}: [plane] needs both lat_deg and lon_deg (the tangent point)")
        return TangentPlane(float(table["lat_deg"]), float(table["lon_deg"]))
    geodetic = [r for r in radars if "lat_deg" in r]
    if not geodetic:
        return None
    if len(geodetic) < len(radars):
        raise ScenarioError(
            f"{source}: radars given in x_km, y_km and others in lat_deg, lon_deg need a "
            "[plane] table naming the tangent point that x_km, y_km refer to"
        )
    return TangentPlane.centred_on([r["lat_deg"] for r in geodetic], [r["lon_deg"] for r in geodetic])


def read_scenario(path: str | Path) -> Scenario:
    """Read a scenario TOML file into a `Scenario` (scene, name, description)."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such scenario file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path}: is a directory, not a scenario file") from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: not valid TOML: {e}") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"{path}: not a text (UTF-8 TOML) file") from None
    return dataclasses.replace(parse_scenario(data, str(path)), path=path)


def load_scenario(path: str | Path) -> Scene:
    """The `Scene` described by the scenario TOML file at `path`.

    Positions are converted to km, `sigma_range_m` to km and `sigma_azimuth_deg` to rad. A bad file
    raises `ScenarioError` (a `ValueError`) naming the file, the radar and the key. The scene only:
    `read_scenario` gives the whole `Scenario` (tangent plane, scans, reference sensor, the [map]
    and [study] tables).
    """
    return read_scenario(path).scene


def _toml_value(value) -> str:
    """One TOML value: a string, a finite number, a boolean, or a list of them."""
    import json

    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # JSON's escapes are TOML's basic string's
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        if not math.isfinite(value):
            raise ValueError(f"a scenario file holds finite numbers only; got {value}")
        # 15 significant digits: a value read from a file comes back as written, without the
        # last-digit noise of the unit conversions (m -> km -> m).
        text = repr(float(f"{float(value):.15g}"))
        return text if ("." in text or "e" in text) else text + ".0"
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise ValueError(f"cannot write {value!r} ({type(value).__name__}) to a scenario file")


def _toml_table(lines: list, header: str, table: dict) -> None:
    lines.append("")
    lines.append(header)
    for key, value in table.items():
        lines.append(f"{key} = {_toml_value(value)}")


def scenario_tables(scenario: Scenario) -> dict:
    """The scenario as the TOML data that `parse_scenario` reads back into it: `name`,
    `description`, `plane`, `radar` (a list of tables), `reference`, `map` and `study`.

    Geodetic scenarios (those with a tangent plane) give each radar's `lat_deg`, `lon_deg` from its
    position on the plane, and name the plane in [plane], so that moved sites keep their meaning.
    Radars are counted by `scan_period_s`, `window_s`, `p_detect` and `phase_s` when the scenario
    has a real schedule (`scenario.scans`) that gives their `n`, else by `n`.
    """
    data: dict = {"name": scenario.name}
    if scenario.description:
        data["description"] = scenario.description
    if scenario.plane is not None:
        data["plane"] = {"lat_deg": float(scenario.plane.lat_deg), "lon_deg": float(scenario.plane.lon_deg)}
    data["radar"] = _radar_tables(scenario)
    if scenario.reference is not None:
        data["reference"] = [
            {
                "sigma_position_m": float(scenario.reference.sigma_position) * 1000,
                "n": float(scenario.reference.n),
            }
        ]
    for table in ("map", "study"):
        if getattr(scenario, table):
            data[table] = dict(getattr(scenario, table))
    return data


def _radar_tables(scenario: Scenario) -> list[dict]:
    """One [[radar]] table per radar of `scenario` (see `scenario_tables`)."""
    scene = scenario.scene
    pos = np.asarray(scene.positions, dtype=np.float64)
    if scenario.plane is not None:
        lat, lon = scenario.plane.to_geodetic(pos)
    timing = _scan_timing(scenario)
    heights = np.asarray(scene.height, np.float64) * 1000
    radars = []
    for k, name in enumerate(scene.names):
        radar: dict = {"name": name}
        pair = scenario.sac_sic[k] if scenario.sac_sic else None
        if pair is not None:
            radar["sac"], radar["sic"] = int(pair[0]), int(pair[1])
        if scenario.plane is not None:
            radar["lat_deg"], radar["lon_deg"] = float(lat[k]), float(lon[k])
        else:
            radar["x_km"], radar["y_km"] = float(pos[k, 0]), float(pos[k, 1])
        if heights[k] != 0:
            radar["height_m"] = float(heights[k])
        radar["sigma_range_m"] = float(scene.sigma_range[k]) * 1000
        radar["sigma_azimuth_deg"] = math.degrees(float(scene.sigma_azimuth[k]))
        radar.update(timing[k] if timing else {"n": float(scene.n[k])})
        if scene.coverage:
            if np.isfinite(float(scene.max_range[k])):
                radar["max_range_km"] = float(scene.max_range[k])
            if float(scene.min_range[k]) > 0:
                radar["min_range_km"] = float(scene.min_range[k])
        radars.append(radar)
    return radars


def _scan_timing(scenario: Scenario) -> list[dict] | None:
    """Each radar's scan_period_s, window_s, phase_s (when not 0) and p_detect, when the
    scenario's real schedule counts its radars' `n`; else None (the radars are written by `n`)."""
    scans, scene = scenario.scans, scenario.scene
    if scans is None:
        return None
    period, phase, p_detect = (
        np.broadcast_to(np.asarray(v, np.float64), (scene.num_radars,))
        for v in (scans.scan_period, scans.phase, scans.p_detect)
    )
    if not np.allclose(scans.window / period * p_detect, np.asarray(scene.n), rtol=1e-12, atol=0):
        return None
    timing = []
    for k in range(scene.num_radars):
        radar = {"scan_period_s": float(period[k]), "window_s": float(scans.window)}
        if phase[k] != 0:
            radar["phase_s"] = float(phase[k])
        radar["p_detect"] = float(p_detect[k])
        timing.append(radar)
    return timing


def write_scenario(scenario: Scenario, path: str | Path) -> Path:
    """Write `scenario` as a scenario TOML file that `read_scenario` reads back into it.

    **Arguments:**

    - `scenario`: the scenario, for example one whose scene `optimise_sites` moved
      (`dataclasses.replace(scenario, scene=result.scene)`).
    - `path`: the file to write (.toml).

    **Returns:**

    The path written. Positions as `x_km`, `y_km`, or for a geodetic scenario `lat_deg`,
    `lon_deg` (WGS84) on its [plane]; see `scenario_tables` for what else is kept.
    """
    data = scenario_tables(scenario)
    lines = [f"name = {_toml_value(data['name'])}"]
    if "description" in data:
        lines.append(f"description = {_toml_value(data['description'])}")
    if "plane" in data:
        _toml_table(lines, "[plane]", data["plane"])
    for radar in data["radar"]:
        _toml_table(lines, "[[radar]]", radar)
    for reference in data.get("reference", []):
        _toml_table(lines, "[[reference]]", reference)
    for table in ("map", "study"):
        if table in data:
            _toml_table(lines, f"[{table}]", data[table])
    path = Path(path)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
