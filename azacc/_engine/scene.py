"""The scene: all radars of a network as one pytree of stacked arrays."""

import warnings
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._custom_types import Array, ArrayLike, Float
from .._dtypes import common_float_dtype

# Beyond these a value is almost surely typed in the wrong unit (degrees as radians, metres as km).
PLAUSIBLE_SIGMA_AZIMUTH_RAD = np.radians(2.0)
PLAUSIBLE_SIGMA_RANGE_KM = 2.0
# Below these no surveillance radar measures (a metre, 36″): in a scenario file the other slip,
# km in the metres key (0.07 for 70 m) or radians in the degrees key (0.0014 for 0.08°). Only
# scenario files are checked against them; the library takes any σ > 0 (limits, tests).
MIN_PLAUSIBLE_SIGMA_AZIMUTH_RAD = np.radians(0.01)
MIN_PLAUSIBLE_SIGMA_RANGE_KM = 0.001


class PlausibilityWarning(UserWarning):
    """A value that no radar has: most likely a unit mistake (the message says which)."""


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


class Scene(eqx.Module):
    """M radars on the tangent plane, stacked on a leading axis.

    A `Scene` is a pytree: every numeric field is a leaf, so `jax.grad` of any criterion with
    respect to a scene gives a scene of gradients, and scenes stack for `jax.vmap`.

    **Arguments:**

    - `positions`: radar sites, shape (M, 2), km; x east, y north on the tangent plane.
    - `sigma_range`: standard deviation of each radar's random range error, shape (M,), km.
    - `sigma_azimuth`: standard deviation of each radar's random azimuth error, shape (M,), rad.
    - `n`: number of measurements each radar makes in the observation window, shape (M,).
      Real values are allowed (an expected count, e.g. window / scan period × P_detect).
    - `names`: one distinct name per radar (static). Default: "R1", "R2", ….

    Shapes, M ≥ 1 (one radar is estimated against a reference sensor) and names are checked at construction. Values (finite, σ > 0, n > 0) are
    checked when they are concrete; inside `jax.jit`/`jax.grad` tracing they cannot be, and it is
    the caller's job to pass valid values there.

    Coverage (keyword-only; a scene without them sees everywhere):

    - `max_range`: instrumented range, (M,) km (default unlimited).
    - `min_range`: blind zone / cone of silence, (M,) km (default 0).
    - `height`: antenna height above the surface, (M,) km (default 0): with a target altitude,
      the radar horizon √(2kRh_radar) + √(2kRh_target) also limits the range (k = 4/3).

    Further error kinds (range offset, range gain, time offset) will be added the same way, as
    keyword arguments with defaults, so code written against this signature keeps working.
    """

    positions: Float[Array, "radars 2"]
    sigma_range: Float[Array, " radars"]
    sigma_azimuth: Float[Array, " radars"]
    n: Float[Array, " radars"]
    max_range: Float[Array, " radars"]
    min_range: Float[Array, " radars"]
    height: Float[Array, " radars"]
    names: tuple[str, ...] = eqx.field(static=True)
    coverage: bool = eqx.field(static=True)  # whether max_range or min_range were given

    def __init__(
        self,
        positions: Float[ArrayLike, "radars 2"],
        sigma_range: Float[ArrayLike, " radars"],
        sigma_azimuth: Float[ArrayLike, " radars"],
        n: Float[ArrayLike, " radars"],
        names: Sequence[str] | None = None,
        *,
        max_range: Float[ArrayLike, " radars"] | None = None,
        min_range: Float[ArrayLike, " radars"] | None = None,
        height: Float[ArrayLike, " radars"] | None = None,
    ):
        dtype = common_float_dtype(positions, sigma_range, sigma_azimuth, n)
        self.positions = jnp.asarray(positions).astype(dtype)
        self.sigma_range = jnp.asarray(sigma_range).astype(dtype)
        self.sigma_azimuth = jnp.asarray(sigma_azimuth).astype(dtype)
        self.n = jnp.asarray(n).astype(dtype)
        m = self.positions.shape[0] if self.positions.ndim == 2 else 0
        self.coverage = max_range is not None or min_range is not None
        self.max_range = jnp.broadcast_to(
            jnp.asarray(jnp.inf if max_range is None else max_range).astype(dtype), (m,)
        )
        self.min_range = jnp.broadcast_to(
            jnp.asarray(0.0 if min_range is None else min_range).astype(dtype), (m,)
        )
        self.height = jnp.broadcast_to(jnp.asarray(0.0 if height is None else height).astype(dtype), (m,))
        if self.positions.ndim != 2 or self.positions.shape[-1] != 2:
            raise ValueError(
                f"Scene: positions must have shape (M, 2) (x, y in km per radar), "
                f"got shape {self.positions.shape}"
            )
        m = self.positions.shape[0]
        if names is None:
            names = tuple(f"R{k + 1}" for k in range(m))
        self.names = tuple(str(s) for s in names)

    def __check_init__(self):
        m = self.positions.shape[0]
        if m < 1:
            raise ValueError("Scene: give at least one radar (two without a reference sensor)")
        for field in ("sigma_range", "sigma_azimuth", "n"):
            shape = getattr(self, field).shape
            if shape != (m,):
                raise ValueError(f"Scene: {field} must have shape ({m},), one value per radar, got {shape}")
        if len(self.names) != m:
            raise ValueError(f"Scene: names must hold {m} names, one per radar, got {len(self.names)}")
        seen = {}
        for k, name in enumerate(self.names):
            if not name.strip():
                raise ValueError(f"Scene: radar {k} has an empty name")
            if name != name.strip():
                raise ValueError(
                    f"Scene: radar name {name!r} (index {k}) has leading or trailing spaces; "
                    "files match names without them"
                )
            if name in seen:
                raise ValueError(f"Scene: radar name {name!r} is used twice (radars {seen[name]} and {k})")
            seen[name] = k
        self._check_values()

    def _check_values(self):
        checks = (
            ("positions", "finite (km)", lambda v: np.isfinite(v).all(axis=-1)),
            ("sigma_range", "finite and > 0 (km)", lambda v: np.isfinite(v) & (v > 0)),
            ("sigma_azimuth", "finite and > 0 (rad)", lambda v: np.isfinite(v) & (v > 0)),
            ("n", "finite and > 0 (measurements)", lambda v: np.isfinite(v) & (v > 0)),
            ("max_range", "> 0 km", lambda v: v > 0),
            ("min_range", "finite and ≥ 0 km", lambda v: np.isfinite(v) & (v >= 0)),
            ("height", "finite and ≥ 0 km", lambda v: np.isfinite(v) & (v >= 0)),
        )
        for field, rule, ok in checks:
            value = getattr(self, field)
            if not _is_concrete(value):
                continue
            value = np.asarray(value)
            bad = np.flatnonzero(~ok(value))
            if bad.size:
                k = int(bad[0])
                raise ValueError(
                    f"Scene: {field} of radar {self.names[k]!r} (index {k}) must be {rule}, "
                    f"got {value[k].tolist()}"
                )
        self._check_scale()
        if _is_concrete(self.max_range) and _is_concrete(self.min_range):
            bad = np.flatnonzero(np.asarray(self.max_range) <= np.asarray(self.min_range))
            if bad.size:
                k = int(bad[0])
                raise ValueError(
                    f"Scene: radar {self.names[k]!r} (index {k}): max_range "
                    f"{float(self.max_range[k]):g} km is not above min_range {float(self.min_range[k]):g} km"
                )

    def _check_scale(self):
        """The information weights n/σ² must be finite in the scene's dtype (else every criterion
        would be NaN or 0), and σ's far outside any radar's raise a `PlausibilityWarning`."""
        fields = (self.sigma_range, self.sigma_azimuth, self.n)
        if not all(_is_concrete(v) for v in fields):
            return
        sr, sa, n = (np.asarray(v, np.float64) for v in fields)
        big = float(np.finfo(self.dtype).max)
        for k, name in enumerate(self.names):
            for what, sigma, unit in (("sigma_range", sr[k], "km"), ("sigma_azimuth", sa[k], "rad")):
                with np.errstate(over="ignore", divide="ignore"):
                    weight = n[k] / sigma**2
                if not weight < big / 1e6:
                    raise ValueError(
                        f"Scene: radar {name!r}: n / {what}² = {n[k]:g} / ({sigma:g} {unit})² overflows "
                        f"{np.dtype(self.dtype).name}; {what} or n is far outside any radar's"
                    )
            if sa[k] > PLAUSIBLE_SIGMA_AZIMUTH_RAD:
                warnings.warn(
                    f"Scene: sigma_azimuth of radar {name!r} is {sa[k]:g} rad = {np.degrees(sa[k]):.3g}°, "
                    "beyond any surveillance radar's (~0.03–0.3°): were degrees given as radians? "
                    "(use np.radians, or sigma_azimuth_deg in scenario files)",
                    PlausibilityWarning,
                    stacklevel=4,
                )
            if sr[k] > PLAUSIBLE_SIGMA_RANGE_KM:
                warnings.warn(
                    f"Scene: sigma_range of radar {name!r} is {sr[k]:g} km, beyond any surveillance "
                    "radar's (~0.03–0.3 km): were metres given as km? (sigma_range_m in scenario files)",
                    PlausibilityWarning,
                    stacklevel=4,
                )

    @property
    def num_radars(self) -> int:
        """M, the number of radars."""
        return self.positions.shape[0]

    @property
    def dtype(self) -> np.dtype:
        """The floating dtype of the scene's arrays."""
        return self.positions.dtype

    def replace(self, **changes) -> "Scene":
        """A new scene with some fields changed, e.g. `scene.replace(n=2 * scene.n)`; validated."""
        fields = {
            k: getattr(self, k) for k in ("positions", "sigma_range", "sigma_azimuth", "n", "names", "height")
        }
        if self.coverage:
            fields.update(max_range=self.max_range, min_range=self.min_range)
        allowed = set(fields) | {"max_range", "min_range"}
        unknown = set(changes) - allowed
        if unknown:
            raise ValueError(
                f"Scene.replace: unknown field {sorted(unknown)[0]!r}; fields: {', '.join(sorted(allowed))}"
            )
        fields.update(changes)
        return Scene(**fields)

    def radars(self, indices) -> "Scene":
        """The scene of the radars `indices` (a sequence of indices, in that order)."""
        idx = np.asarray(indices, dtype=int)
        fields = {
            k: getattr(self, k)[idx] for k in ("positions", "sigma_range", "sigma_azimuth", "n", "height")
        }
        if self.coverage:
            fields.update(max_range=self.max_range[idx], min_range=self.min_range[idx])
        return Scene(names=tuple(self.names[k] for k in idx), **fields)

    def index(self, radar: int | str) -> int:
        """The index of `radar`, given by name or index; a clear `ValueError` if there is none."""
        if isinstance(radar, str):
            try:
                return self.names.index(radar)
            except ValueError:
                raise ValueError(
                    f"unknown radar {radar!r}; the scene has {', '.join(map(repr, self.names))}"
                ) from None
        k = int(radar)
        if not -self.num_radars <= k < self.num_radars:
            raise ValueError(f"radar index {k} out of range for a scene of {self.num_radars} radars")
        return k % self.num_radars
