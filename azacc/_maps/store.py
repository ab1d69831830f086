"""Grids larger than memory: tiles streamed to a Zarr store that xarray opens.

`stream_grid` evaluates the same tiles as `evaluate_grid` and writes each one into a Zarr array
as soon as it is back from the device, so host memory holds a tile or two, whatever the grid's
size. The store's chunks are the tiles: processes of a multi-host run (`part=`) write disjoint
chunks of one store. Needs the `zarr` package (`pip install 'azacc[zarr]'`).
"""

import dataclasses
import functools
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .._engine.biases import display_unit, to_display
from .._engine.coverage import Coverage, coverage_of
from .._engine.requests import Registration, Schedule, schedule_of
from .._engine.scene import Scene
from .._engine.sensors import Scans
from .._results import ShortRepr
from .grid import DEFAULT_TILE_POINTS, check_axes, evaluate_tiles, grid_plan, map_registration, prepare_scans


@dataclasses.dataclass(frozen=True, repr=False)
class StreamedGrid(ShortRepr):
    """What `stream_grid` wrote: the store's `path`, the grid `shape` (ny, nx), the `unit` of the
    criteria, the tiles this process wrote, and the best point among them (x km, y km, value in
    `unit`). Open the numbers with `xarray.open_zarr(path)` (variables J, J_k, visible; coordinates
    x, y in km, radar)."""

    path: Path
    shape: tuple[int, int]
    unit: str
    tiles_written: int
    best: tuple[float, float, float]


def _zarr():
    try:
        import zarr
    except ImportError:
        raise ValueError(
            "streaming a grid needs the zarr package: pip install 'azacc[zarr]' (or pip install zarr)"
        ) from None
    return zarr


TITLE = "azacc bias-estimation accuracy map"


def _check_replaceable(path: Path) -> None:
    """Refuse to replace what is not an earlier map store: `create` empties `path`, and a user's
    directory (or file) named by mistake must never be lost. Absent, an empty directory or a store
    this function wrote (its title in `.zattrs`) may be replaced."""
    import json

    if not path.exists() or (path.is_dir() and not any(path.iterdir())):
        return
    try:
        title = json.loads((path / ".zattrs").read_text(encoding="utf-8")).get("title")
    except (OSError, ValueError, AttributeError):
        title = None
    if title != TITLE:
        what = "directory" if path.is_dir() else "file"
        raise ValueError(
            f"{path}: an existing {what} that is not an azacc map store; refusing to replace it "
            "(name a new path, or remove it yourself)"
        )


def _create_store(zarr, path: Path, scene: Scene, x, y, chunks, *, unit, attrs, per_radar, visible) -> None:
    """A new map store at `path`: the axes written, J (and J_k, the radars' names, the number of
    radars that see each point where `visible`) empty in tiles of `chunks`, the map's `attrs`.

    Zarr format 2 with xarray's `_ARRAY_DIMENSIONS` and consolidated metadata: what every xarray
    and zarr reader opens without warnings."""
    root = zarr.open_group(str(path), mode="w", zarr_format=2)
    root.attrs.update(title=TITLE, radar_names=list(scene.names), unit=unit, **attrs)

    def array(name, dims, shape, dtype, chunk=None, fill=None, units=None):
        arr = root.create_array(name, shape=shape, chunks=chunk or shape, dtype=dtype, fill_value=fill)
        arr.attrs["_ARRAY_DIMENSIONS"] = list(dims)
        if units:
            arr.attrs["units"] = units
        return arr

    m = scene.num_radars
    array("x", ("x",), x.shape, "f8", units="km")[:] = x
    array("y", ("y",), y.shape, "f8", units="km")[:] = y
    array("J", ("y", "x"), (y.size, x.size), "f8", chunks, np.nan, unit)
    if per_radar:
        array("J_k", ("y", "x", "radar"), (y.size, x.size, m), "f8", chunks + (m,), np.nan, unit)
        names = np.array(scene.names)
        array("radar", ("radar",), names.shape, names.dtype)[:] = names
    if visible:
        array("visible", ("y", "x"), (y.size, x.size), "i4", chunks, -1)
    zarr.consolidate_metadata(str(path))


def stream_grid(
    scene: Scene,
    x,
    y,
    path: str | Path,
    *,
    per_radar: bool = False,
    unit: str = "rad",
    tile_points: int = DEFAULT_TILE_POINTS,
    coverage: Coverage | None = None,
    schedule: Schedule | None = None,
    altitude=None,
    transition: float | None = None,
    in_view: bool = False,
    scans: Scans | None = None,
    cull: bool = True,
    devices=None,
    part: tuple[int, int] | None = None,
    create: bool = True,
    progress: Callable[[int, int], None] | None = None,
    registration: Registration | None = None,
    kind: str | None = None,
) -> StreamedGrid:
    """Evaluate J (and J_k) on the mesh of `x`, `y` tile by tile into the Zarr store `path`.

    Arguments as for `evaluate_grid` (`coverage`, `schedule`; `in_view`: J over the radars in
    view instead of all radars; `registration` and `kind`: the kinds estimated and the one
    mapped), plus:

    - `path`: the store (a directory, conventionally `*.zarr`); replaced when `create` if it is
      an earlier map store or an empty directory, refused (`ValueError`) if it is anything else.
    - `unit`: the unit an azimuth criterion is stored in (`"rad"`, `"deg"`, `"arcmin"`,
      `"mrad"`); another kind is stored in its display unit (m, ppm, ms), recorded as `unit`.
    - `part`: `(i, count)`: write only every count-th tile from the i-th, for one of `count`
      processes sharing the work (`jax.process_index()`, `jax.process_count()`).
    - `create`: create the store (True; one process does this, before the others write with
      False).

    Peak host memory is about two tiles (2**20 points: some 40 MB with J_k for 4 radars).
    """
    zarr = _zarr()
    x, y = check_axes(x, y, tile_points)
    if part is not None and not (isinstance(part, tuple) and len(part) == 2 and 0 <= part[0] < part[1]):
        raise ValueError(f"part must be (index, count) with 0 ≤ index < count, got {part!r}")
    path = Path(path)
    cover = coverage_of(coverage, altitude, transition)
    schedule = schedule_of(schedule, scans)
    with_coverage = scene.coverage or cover.altitude is not None
    registration = map_registration(registration, None, None, None, schedule)
    j_kind = registration.index(kind)
    mapped = registration.kinds[j_kind]
    shown = functools.partial(to_display, mapped, angle_unit=unit)
    unit = display_unit(mapped, unit)
    prepared = prepare_scans(scene, schedule, cover)
    plan = grid_plan(scene, x, y, tile_points, cover, prepared, cull, devices, in_view, registration)
    chunks = (min(plan.rows, y.size), min(plan.width, x.size))
    if create:
        _check_replaceable(path)
        _create_store(
            zarr,
            path,
            scene,
            x,
            y,
            chunks,
            unit=unit,
            attrs=dict(
                criterion="J over the radars in view" if in_view else "J over all radars",
                biases=list(registration.kinds),
                kind=mapped,
            ),
            per_radar=per_radar,
            visible=with_coverage,
        )
    root = zarr.open_group(str(path), mode="r+")
    total = x.size * y.size
    done, count = 0, 0
    best = (float(x[0]), float(y[0]), np.inf)  # as GridMap.best() where J is +inf everywhere
    for r0, c0, j, jk, vis in evaluate_tiles(
        scene,
        x,
        y,
        plan,
        per_radar=per_radar,
        cover=cover,
        scans=prepared,
        part=part,
        registration=registration,
        kind=j_kind,
        in_view=in_view,
    ):
        nr, nc = j.shape
        root["J"][r0 : r0 + nr, c0 : c0 + nc] = shown(j)
        if per_radar:
            root["J_k"][r0 : r0 + nr, c0 : c0 + nc] = shown(jk)
        if with_coverage:
            root["visible"][r0 : r0 + nr, c0 : c0 + nc] = vis
        iy, ix = np.unravel_index(np.argmin(j), j.shape)
        if j[iy, ix] < best[2]:
            best = (float(x[c0 + ix]), float(y[r0 + iy]), float(j[iy, ix]))
        done += nr * nc
        count += 1
        if progress is not None:
            progress(done, total if part is None else -(-total // part[1]))
    return StreamedGrid(path, (y.size, x.size), unit, count, (best[0], best[1], float(shown(best[2]))))
