"""Stone Soup ↔ azacc: detections of bearing-range radars as `Plots`, plots as detections, and a
scene's radars as Stone Soup sensors. Needs Stone Soup (`pip install 'azacc[stonesoup]'`).

Conventions, pinned by tests/test_stonesoup.py against Stone Soup itself:

- Stone Soup's `CartesianToBearingRange` measures the bearing counter-clockwise from the x axis
  (east) and the range, in that order (`noise_covar` is diag(σ_bearing², σ_range²)); azacc's
  azimuth is clockwise from north: **azimuth = π/2 − bearing** (mod 2π).
- The state vector holds x and y at the indices `mapping` (Stone Soup's constant-velocity
  ordering [x, vx, y, vy] by default: mapping (0, 2)); the sensor's site is the model's
  `translation_offset`, its orientation the `rotation_offset` [roll, pitch, yaw].
- A yaw ψ (rotation about z, counter-clockwise positive) makes the bearing the sensor measures
  smaller by ψ, so the azimuth larger by ψ: a radar turned by the yaw ψ, whose reports are read
  as if it were not, has the **azacc azimuth bias Δ = +ψ** (clockwise positive, docs/model.md §1).
  `rotation="bias"` (default) reads the reports that way: the yaw is the misalignment azacc
  estimates. `rotation="known"` takes the yaw as a surveyed orientation and undoes it (azimuth =
  π/2 − bearing − ψ), as Stone Soup's own `inverse_function` does; only unknown biases remain.
- Lengths: Stone Soup has no unit of its own; azacc assumes metres (`length_unit="m"`), or
  `"km"`. Angles are radians on both sides. Times: `Plots.time` is seconds after `epoch`.
- Stone Soup's bearing-range model is 2-D: its ranges are ranges on the plane (ground ranges).
"""

import datetime
from collections.abc import Callable, Iterable, Sequence

import numpy as np

from .._engine.scene import Scene
from .._estimation.plots import Plots

LENGTH_UNITS = {"m": 1e-3, "km": 1.0}  # km per unit
DEFAULT_EPOCH = datetime.datetime(2000, 1, 1)  # naive, as Stone Soup's examples' timestamps
ROTATIONS = ("bias", "known")


def _imports():
    try:
        from stonesoup.models.measurement.nonlinear import CartesianToBearingRange
        from stonesoup.sensor.radar import RadarBearingRange
        from stonesoup.types.angle import Bearing
        from stonesoup.types.array import CovarianceMatrix, StateVector
        from stonesoup.types.detection import Detection
    except ImportError:
        raise ValueError(
            "azacc.interop.stonesoup needs Stone Soup: pip install 'azacc[stonesoup]' (or pip install stonesoup)"
        ) from None
    return CartesianToBearingRange, RadarBearingRange, CovarianceMatrix, StateVector, Detection, Bearing


def _km_per(length_unit: str) -> float:
    try:
        return LENGTH_UNITS[length_unit]
    except KeyError:
        raise ValueError(f"unknown length unit {length_unit!r}; allowed: {', '.join(LENGTH_UNITS)}") from None


def _check_rotation(rotation: str) -> None:
    if rotation not in ROTATIONS:
        raise ValueError(f"rotation must be one of {', '.join(map(repr, ROTATIONS))}, got {rotation!r}")


def bearing_to_azimuth(bearing):
    """Stone Soup's bearing (rad, counter-clockwise from east) as azacc's azimuth (rad, clockwise
    from north, in [0, 2π))."""
    return np.mod(np.pi / 2 - np.asarray(bearing, np.float64), 2 * np.pi)


def azimuth_to_bearing(azimuth):
    """azacc's azimuth (rad, clockwise from north) as Stone Soup's bearing, in [−π, π)."""
    return np.mod(np.pi / 2 - np.asarray(azimuth, np.float64) + np.pi, 2 * np.pi) - np.pi


def _yaws(orientation, m: int) -> np.ndarray:
    yaw = np.broadcast_to(np.asarray(0.0 if orientation is None else orientation, np.float64), (m,))
    if not np.isfinite(yaw).all():
        raise ValueError("orientation: the sensors' yaws must be finite (rad)")
    return yaw.copy()


def measurement_models(
    scene: Scene,
    *,
    orientation=None,
    length_unit: str = "m",
    ndim_state: int = 4,
    mapping: Sequence[int] = (0, 2),
):
    """One Stone Soup `CartesianToBearingRange` per radar of `scene`: its site (and antenna
    height, as z) as `translation_offset`, the yaw `orientation` (M,) rad (default 0) as
    `rotation_offset` [0, 0, yaw], `noise_covar` diag(σ_azimuth², σ_range²)."""
    CartesianToBearingRange, _, CovarianceMatrix, StateVector, _, _ = _imports()
    per = _km_per(length_unit)
    yaw = _yaws(orientation, scene.num_radars)
    pos = np.asarray(scene.positions, np.float64) / per
    height = np.asarray(scene.height, np.float64) / per
    sr = np.asarray(scene.sigma_range, np.float64) / per
    sa = np.asarray(scene.sigma_azimuth, np.float64)
    return [
        CartesianToBearingRange(
            ndim_state=ndim_state,
            mapping=tuple(mapping),
            noise_covar=CovarianceMatrix(np.diag([sa[k] ** 2, sr[k] ** 2])),
            translation_offset=StateVector([pos[k, 0], pos[k, 1], height[k]]),
            rotation_offset=StateVector([0.0, 0.0, yaw[k]]),
        )
        for k in range(scene.num_radars)
    ]


def sensors_from_scene(
    scene: Scene,
    *,
    orientation=None,
    length_unit: str = "m",
    ndim_state: int = 4,
    position_mapping: Sequence[int] = (0, 2),
    seed: int | None = None,
):
    """The radars of `scene` as Stone Soup `RadarBearingRange` sensors, in the scene's order.

    Each stands at its site (x, y, antenna height) in `length_unit` (default metres), turned by
    its yaw `orientation` (M,) rad (default 0: x axis east), with noise diag(σ_azimuth²,
    σ_range²) and the scene's `max_range` (unlimited without coverage). Their detections, read
    by `plots_from_detections`, carry the azimuth bias Δ_k = yaw_k. `seed`: sensor k gets
    `seed + k` (reproducible noise); None: NumPy's global state.
    """
    _, RadarBearingRange, _, StateVector, _, _ = _imports()
    models = measurement_models(
        scene,
        orientation=orientation,
        length_unit=length_unit,
        ndim_state=ndim_state,
        mapping=position_mapping,
    )
    per = _km_per(length_unit)
    max_range = np.asarray(scene.max_range, np.float64) / per
    return [
        RadarBearingRange(
            ndim_state=ndim_state,
            position_mapping=tuple(position_mapping),
            noise_covar=model.noise_covar,
            position=StateVector(np.asarray(model.translation_offset, np.float64)),
            orientation=StateVector(np.asarray(model.rotation_offset, np.float64)),
            max_range=float(max_range[k]),
            **({} if seed is None else {"seed": seed + k}),
        )
        for k, model in enumerate(models)
    ]


def _aircraft_of(detection) -> str:
    if "aircraft" in detection.metadata:
        return str(detection.metadata["aircraft"])
    path = getattr(detection, "groundtruth_path", None)
    path_id = getattr(path, "id", None) if path is not None else None
    if path_id is not None:
        return str(path_id)
    raise ValueError(
        f"a detection at {detection.timestamp} names no aircraft: give it metadata['aircraft'], make it "
        "a TrueDetection of a GroundTruthPath (sensor.measure of the paths), or pass aircraft=…"
    )


def _radar_of(model, detection, scene: Scene, sites_km, per: float, tolerance_km: float) -> int:
    name = detection.metadata.get("radar")
    if name is not None:
        if str(name) not in scene.names:
            raise ValueError(
                f"a detection's metadata names radar {name!r}; the scene has {', '.join(scene.names)}"
            )
        return scene.names.index(str(name))
    offset = np.asarray(model.translation_offset, np.float64).ravel()[:2] * per
    distance = np.hypot(*(sites_km - offset).T)
    k = int(np.argmin(distance))
    if not distance[k] <= tolerance_km:
        raise ValueError(
            f"a detection's sensor stands at ({offset[0]:g}, {offset[1]:g}) km (translation_offset in "
            f"{'metres' if per == 1e-3 else 'km'}), {distance[k]:.3g} km from the nearest radar of the scene, "
            f"{scene.names[k]!r}: no radar there (check length_unit and the plane), or give "
            "metadata['radar']"
        )
    return k


def _detection_row(
    det, CartesianToBearingRange, scene, sites, per, tolerance_km, rotation, aircraft
) -> tuple:
    """One detection as (timestamp, radar index, aircraft, ground range km, bearing rad), its
    measurement model checked: a bearing-range one, timed, neither rolled nor pitched."""
    model = det.measurement_model
    if not isinstance(model, CartesianToBearingRange):
        raise ValueError(
            f"a detection at {det.timestamp} has measurement model {type(model).__name__}; "
            "azacc reads CartesianToBearingRange (bearing, range) detections"
        )
    if det.timestamp is None:
        raise ValueError("a detection has no timestamp; azacc's plots need the instant of each")
    roll, pitch, yaw = (float(v) for v in np.asarray(model.rotation_offset, np.float64).ravel()[:3])
    if roll != 0 or pitch != 0:
        raise ValueError(
            f"a detection's model is rolled or pitched (rotation_offset {roll:g}, {pitch:g}, {yaw:g} rad); "
            "the bearing-range model is 2-D: only a yaw is allowed"
        )
    k = _radar_of(model, det, scene, sites, per, tolerance_km)
    bearing = float(det.state_vector[0, 0]) + (yaw if rotation == "known" else 0.0)
    who = str(aircraft(det)) if aircraft is not None else _aircraft_of(det)
    return det.timestamp, k, who, float(det.state_vector[1, 0]) * per, bearing


def plots_from_detections(
    detections: Iterable,
    scene: Scene,
    *,
    length_unit: str = "m",
    rotation: str = "bias",
    epoch: datetime.datetime | None = None,
    aircraft: Callable | None = None,
    tolerance_km: float = 1e-3,
) -> Plots:
    """Stone Soup detections of bearing-range radars as azacc `Plots` (ground ranges).

    **Arguments:**

    - `detections`: Stone Soup `Detection`s whose `measurement_model` is a
      `CartesianToBearingRange` (as `RadarBearingRange.measure` makes them), in any iterable; a
      set's are sorted by time, radar and aircraft, a sequence's keep their order.
    - `scene`: the radars. A detection's radar is `metadata["radar"]` (a name) when present, else
      the radar whose site lies within `tolerance_km` of its model's `translation_offset`.
    - `length_unit`: of the detections' ranges and offsets, "m" (default) or "km".
    - `rotation`: "bias" (default): the model's yaw is the radar's misalignment, left in the
      azimuths, so that it shows as the azimuth bias Δ = +yaw; "known": the yaw is undone.
      Roll and pitch must be 0 (a 2-D model).
    - `epoch`: time 0 of `Plots.time` (default: the earliest detection).
    - `aircraft`: `aircraft(detection)` → the aircraft's identifier; default
      `metadata["aircraft"]`, else the id of the `TrueDetection`'s ground-truth path.
    """
    CartesianToBearingRange = _imports()[0]
    _check_rotation(rotation)
    per = _km_per(length_unit)
    is_set = isinstance(detections, (set, frozenset))
    detections = list(detections)
    if not detections:
        raise ValueError("no detections")
    sites = np.asarray(scene.positions, np.float64)
    rows = [
        _detection_row(det, CartesianToBearingRange, scene, sites, per, tolerance_km, rotation, aircraft)
        for det in detections
    ]
    if is_set:
        rows.sort(key=lambda r: (r[0], r[1], r[2], r[3], r[4]))
    if epoch is None:
        epoch = min(r[0] for r in rows)
    ids: dict[str, int] = {}
    for r in rows:
        ids.setdefault(r[2], len(ids))
    time = np.array([(r[0] - epoch).total_seconds() for r in rows])
    ranges = np.array([r[3] for r in rows])
    if not (np.isfinite(ranges).all() and (ranges >= 0).all()):
        raise ValueError("the detections' ranges must be finite and ≥ 0")
    return Plots(
        time,
        np.array([r[1] for r in rows], dtype=int),
        ranges,
        bearing_to_azimuth([r[4] for r in rows]),
        np.array([ids[r[2]] for r in rows], dtype=int),
        scene.names,
        tuple(ids),
    )


def detections_from_plots(
    plots: Plots,
    scene: Scene,
    *,
    length_unit: str = "m",
    orientation=None,
    rotation: str = "bias",
    epoch: datetime.datetime = DEFAULT_EPOCH,
    ndim_state: int = 4,
    mapping: Sequence[int] = (0, 2),
) -> list:
    """azacc `Plots` as a list of Stone Soup `Detection`s (in the plots' order), the inverse of
    `plots_from_detections` with the same `length_unit`, `rotation` and `epoch`.

    Each detection holds [bearing, range] in `length_unit` (default metres), the instant
    `epoch + time` (Python's datetime: to the microsecond), metadata {"radar": name,
    "aircraft": id}, and its radar's `CartesianToBearingRange` (`measurement_models`: site,
    yaw `orientation` (M,) rad, default 0, σ's of the scene). With `rotation="bias"` the
    bearings are the plots' azimuths as reported (the model's yaw is the misalignment that they
    carry); with "known" the yaw is taken out of them (bearing = π/2 − azimuth − yaw), so that the
    model's inverse gives the plotted marks. Slant-range plots (with altitudes) are converted to
    ground ranges with the scene's antenna heights.
    """
    _, _, _, StateVector, Detection, Bearing = _imports()
    _check_rotation(rotation)
    if tuple(plots.names) != tuple(scene.names):
        raise ValueError(f"the plots name radars {plots.names}, the scene {scene.names}")
    per = _km_per(length_unit)
    models = measurement_models(
        scene, orientation=orientation, length_unit=length_unit, ndim_state=ndim_state, mapping=mapping
    )
    yaw = _yaws(orientation, scene.num_radars)
    ranges = np.asarray(plots.ground_ranges(np.asarray(scene.height, np.float64)), np.float64) / per
    bearing = azimuth_to_bearing(plots.azimuth)
    if rotation == "known":
        bearing = azimuth_to_bearing(plots.azimuth + yaw[plots.radar])
    detections = []
    for i in range(len(plots)):
        k = int(plots.radar[i])
        detections.append(
            Detection(
                StateVector([Bearing(bearing[i]), ranges[i]]),
                timestamp=epoch + datetime.timedelta(seconds=float(plots.time[i])),
                measurement_model=models[k],
                metadata={"radar": scene.names[k], "aircraft": plots.aircraft_ids[plots.aircraft[i]]},
            )
        )
    return detections


__all__ = [
    "azimuth_to_bearing",
    "bearing_to_azimuth",
    "detections_from_plots",
    "measurement_models",
    "plots_from_detections",
    "sensors_from_scene",
]
