"""J and J_k over the mesh of two coordinate axes, evaluated tile by tile in bounded memory."""

import dataclasses
from collections.abc import Callable
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from typing import NamedTuple

from ._covariance import Coverage, _bias_covariance_scans, _visibility, diagonal_flat, trace_flat
from ._scene import Scene
from ._units import from_rad

DEFAULT_TILE_POINTS = 1 << 20


class Scans(NamedTuple):
    """Rotating radars over an observation window (see `bias_covariance_scans`): scan periods (M,)
    s, the window s, phases (M,) s and detection probabilities (M,)."""

    scan_period: object
    window: float
    phase: object = 0.0
    p_detect: object = 1.0


@dataclasses.dataclass(frozen=True)
class GridMap:
    """J (and optionally J_k) on a grid; arrays are NumPy, indexed [iy, ix].

    **Fields:**

    - `x`: (nx,) km, `y`: (ny,) km, the grid axes.
    - `J`: (ny, nx) rad.
    - `J_k`: (ny, nx, M) rad, or None when not computed.
    - `names`: the radars' names; `positions`: (M, 2) km.
    - `visible`: (ny, nx) number of radars that see each point, or None without coverage.
    """

    x: np.ndarray
    y: np.ndarray
    J: np.ndarray
    J_k: np.ndarray | None
    names: tuple[str, ...]
    positions: np.ndarray
    visible: np.ndarray | None = None

    def criterion(self, radar: int | str | None = None) -> np.ndarray:
        """J (radar=None) or J_k of one radar (index or name), shape (ny, nx), rad."""
        if radar is None:
            return self.J
        if self.J_k is None:
            raise ValueError("this map holds J only; evaluate it with per_radar=True for J_k")
        if isinstance(radar, str):
            if radar not in self.names:
                raise ValueError(f"unknown radar {radar!r}; the map has {', '.join(map(repr, self.names))}")
            return self.J_k[..., self.names.index(radar)]
        return self.J_k[..., int(radar)]

    def best(self, radar: int | str | None = None) -> tuple[float, float, float]:
        """(x km, y km, value rad) of the grid point where the criterion is smallest."""
        values = self.criterion(radar)
        iy, ix = np.unravel_index(np.argmin(values), values.shape)
        return float(self.x[ix]), float(self.y[iy]), float(values[iy, ix])

    def save(self, path: str | Path, unit: str = "rad") -> Path:
        """Write the map to `.npz` (NumPy) or `.nc` (NetCDF-3, opens with xarray; needs scipy).

        Criteria are stored in `unit`; coordinates in km. Returns the path written.
        """
        path = Path(path)
        data = {"x_km": self.x, "y_km": self.y, "J": from_rad(self.J, unit)}
        if self.J_k is not None:
            data["J_k"] = from_rad(self.J_k, unit)
        if path.suffix == ".npz":
            np.savez_compressed(
                path, **data, radar_names=np.array(self.names), radar_positions_km=self.positions,
                unit=np.array(unit),
            )  # fmt: skip
        elif path.suffix == ".nc":
            _write_netcdf(path, data, self.names, self.positions, unit)
        else:
            raise ValueError(f"{path}: unknown grid format {path.suffix!r}; use .npz or .nc")
        return path


def _write_netcdf(path, data, names, positions, unit):
    try:
        from scipy.io import netcdf_file
    except ImportError:
        raise ValueError(f"{path}: writing NetCDF needs scipy (pip install scipy), or use .npz") from None
    with netcdf_file(path, "w") as f:
        f.title = "azacc bias-estimation accuracy map"
        f.radar_names = ",".join(names)
        f.createDimension("x", data["x_km"].size)
        f.createDimension("y", data["y_km"].size)
        f.createDimension("radar", len(names))
        for name, dims, values, units in (
            ("x", ("x",), data["x_km"], "km"),
            ("y", ("y",), data["y_km"], "km"),
            ("radar_x", ("radar",), positions[:, 0], "km"),
            ("radar_y", ("radar",), positions[:, 1], "km"),
            ("J", ("y", "x"), data["J"], unit),
            ("J_k", ("y", "x", "radar"), data.get("J_k"), unit),
        ):
            if values is None:
                continue
            var = f.createVariable(name, "f8", dims)
            var[:] = np.asarray(values, dtype=np.float64)
            var.units = units


def _tile_points(xpad, ypad, c0, r0, width: int, rows: int):
    xs = jax.lax.dynamic_slice_in_dim(xpad, c0, width)
    ys = jax.lax.dynamic_slice_in_dim(ypad, r0, rows)
    px = jnp.broadcast_to(xs[None, :], (rows, width)).reshape(-1)
    py = jnp.broadcast_to(ys[:, None], (rows, width)).reshape(-1)
    return px, py


# One jitted function per output: XLA:CPU runs a single-output fusion several times faster than
# one with two outputs, so J and J_k are separate calls (J costs a tenth of J_k).
# c0, r0 are arrays (traced), width, rows Python ints (static): one compile for all tiles.
@eqx.filter_jit
def _tile_J(scene: Scene, xpad, ypad, c0, r0, width: int, rows: int, cover):
    return jnp.sqrt(trace_flat(scene, *_tile_points(xpad, ypad, c0, r0, width, rows), cover)).reshape(rows, width)


@eqx.filter_jit
def _tile_J_k(scene: Scene, xpad, ypad, c0, r0, width: int, rows: int, cover):
    variances = diagonal_flat(scene, *_tile_points(xpad, ypad, c0, r0, width, rows), cover)
    return jnp.sqrt(variances).reshape(rows, width, scene.num_radars)


@eqx.filter_jit
def _tile_scans(scene: Scene, xpad, ypad, c0, r0, width: int, rows: int, scans, cover):
    px, py = _tile_points(xpad, ypad, c0, r0, width, rows)
    cov = _bias_covariance_scans(scene, jnp.stack([px, py], -1), *scans, cover)
    var = jnp.diagonal(cov, axis1=-2, axis2=-1)
    seen = jnp.isfinite(var)
    j2 = jnp.where(jnp.sum(seen, -1) >= 2, jnp.sum(jnp.where(seen, var, 0), -1), jnp.inf)
    return jnp.sqrt(j2).reshape(rows, width), jnp.sqrt(var).reshape(rows, width, scene.num_radars)


@eqx.filter_jit
def _tile_visible(scene: Scene, xpad, ypad, c0, r0, width: int, rows: int, cover):
    px, py = _tile_points(xpad, ypad, c0, r0, width, rows)
    seen = [_visibility(scene, k, (px - scene.positions[k, 0]) ** 2 + (py - scene.positions[k, 1]) ** 2, cover) > 0
            for k in range(scene.num_radars)]  # fmt: skip
    return sum(s.astype(jnp.int32) for s in seen).reshape(rows, width)


def evaluate_grid(
    scene: Scene,
    x,
    y,
    *,
    per_radar: bool = True,
    tile_points: int = DEFAULT_TILE_POINTS,
    altitude=None,
    transition: float = 0.0,
    scans: Scans | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> GridMap:
    """J and J_k (balanced schedules, eq. 8) on the mesh of the axes `x` and `y`.

    The grid is cut into tiles of about `tile_points` points, each one jit-compiled call, so device
    memory stays bounded whatever the grid size; the host holds only the results (8 bytes a point
    for J in float64, and 8·M more with `per_radar`).

    **Arguments:**

    - `scene`: the radars.
    - `x`: (nx,) km, east; `y`: (ny,) km, north.
    - `per_radar`: also compute J_k (default True); False is faster and M+1 times smaller.
    - `tile_points`: points per tile (default 2**20).
    - `altitude`, `transition`: coverage, as for `J` (altitude in km).
    - `scans`: evaluate eq. (5) for the real schedule of rotating radars (`Scans`) instead of the
      balanced closed form (8); ~200× slower (batched small solves); sharp coverage edges.
    - `progress`: called as `progress(points_done, points_total)` after each tile.

    **Returns:**

    A `GridMap` with J of shape (ny, nx) and J_k of shape (ny, nx, M), in rad.
    """
    x = np.asarray(x)
    y = np.asarray(y)
    if x.ndim != 1 or y.ndim != 1 or x.size == 0 or y.size == 0:
        raise ValueError(f"x and y must be non-empty 1-D axes (km), got shapes {x.shape} and {y.shape}")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError("x and y must be finite (km)")
    if tile_points < 1:
        raise ValueError(f"tile_points must be ≥ 1, got {tile_points}")
    dtype = scene.dtype
    width = min(x.size, tile_points)
    rows = min(y.size, max(1, tile_points // width))
    nxt, nyt = -(-x.size // width), -(-y.size // rows)
    # Pad the axes to whole tiles (edge values, discarded) so that every tile has one shape: one compile.
    xpad = jnp.asarray(np.pad(x, (0, nxt * width - x.size), mode="edge"), dtype)
    ypad = jnp.asarray(np.pad(y, (0, nyt * rows - y.size), mode="edge"), dtype)
    m = scene.num_radars
    out_j = np.empty((y.size, x.size), dtype)
    out_k = np.empty((y.size, x.size, m), dtype) if per_radar else None
    cover = Coverage(altitude, transition)
    with_coverage = scene.coverage or altitude is not None
    if scans is not None:
        if with_coverage and transition != 0:
            raise ValueError("real-schedule maps (scans) take sharp coverage edges only: transition must be 0")
        period, phase, p_detect = (jnp.broadcast_to(jnp.asarray(v).astype(dtype), (scene.num_radars,))
                                   for v in (scans.scan_period, scans.phase, scans.p_detect))  # fmt: skip
        scans = (period, jnp.asarray(scans.window, dtype), phase, p_detect)
    out_v = np.empty((y.size, x.size), np.int32) if with_coverage else None
    total, done = x.size * y.size, 0
    tiles = [(r0, c0) for r0 in range(0, y.size, rows) for c0 in range(0, x.size, width)]

    def launch(r0, c0):
        base = (scene, xpad, ypad, jnp.asarray(c0), jnp.asarray(r0), width, rows)
        if scans is not None:
            j, jk = _tile_scans(*base, scans, cover)
            return j, jk if per_radar else None, _tile_visible(*base, cover) if with_coverage else None
        args = base + (cover,)
        return (_tile_J(*args), _tile_J_k(*args) if per_radar else None,
                _tile_visible(*args) if with_coverage else None)  # fmt: skip

    pending = launch(*tiles[0])
    for i, (r0, c0) in enumerate(tiles):
        result = pending
        if i + 1 < len(tiles):
            pending = launch(*tiles[i + 1])  # dispatched before this tile is copied back
        nr, nc = min(rows, y.size - r0), min(width, x.size - c0)
        out_j[r0 : r0 + nr, c0 : c0 + nc] = np.asarray(result[0])[:nr, :nc]
        if per_radar:
            out_k[r0 : r0 + nr, c0 : c0 + nc] = np.asarray(result[1])[:nr, :nc]
        if with_coverage:
            out_v[r0 : r0 + nr, c0 : c0 + nc] = np.asarray(result[2])[:nr, :nc]
        done += nr * nc
        if progress is not None:
            progress(done, total)
    return GridMap(x, y, out_j, out_k, scene.names, np.asarray(scene.positions), out_v)
