"""Where the radars see: the `Coverage` of a network (the target's altitude for the horizon, the
width of smooth visibility edges), its edges and the visibility v_k of eq. (8)."""

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._custom_types import Array
from .earth import array_namespace, horizon
from .scene import Scene


class _CoverageFields(NamedTuple):
    altitude: float | None = None
    transition: float = 0.0


class Coverage(_CoverageFields):
    """Where the radars see: one part of the question every accuracy function is asked, as
    `coverage=` (the keywords `altitude=`, `transition=` build the same).

    **Arguments:**

    - `altitude`: the target's altitude, km above the surface, one for every radar: the radar
      horizon √(2kRh_radar) + √(2kRh_target) limits each radar's range, with the scene's
      `max_range` and `min_range`. None (default): no horizon limit.
    - `transition`: the width, km, of smooth (logistic) visibility edges, so that gradients
      exist across them; 0 (default): sharp edges. The optimisers work on smooth edges and
      report with sharp ones (`optimise_zone`); real schedules and flown legs take sharp edges
      only.

    Checked when built: a negative, non-finite or per-radar altitude and a negative or
    non-finite width are a `ValueError` (a traced altitude, under `jax.grad`, is not checked).

    A width given as a JAX scalar is smooth whatever its value (it must be > 0) and is traced,
    so that one compiled program of `visibility` serves every width (the campaign optimiser's
    stages); the closed form's kernels take a Python number only (their edge mode is static)."""

    __slots__ = ()

    @property
    def smooth(self) -> bool:
        """Whether the visibility edges are logistic steps (a width > 0, or a traced width)."""
        return isinstance(self.transition, jax.Array) or float(self.transition) > 0

    def __new__(cls, altitude=None, transition=0.0):
        # Built by a caller: checked. (JAX rebuilds a Coverage from its leaves — tracers, or the
        # placeholders of its transforms — through `_unflatten`, unchecked.) A traced altitude is
        # checked by its shape.
        if _text_or_flag(altitude) or (altitude is not None and _unknown(altitude)):
            raise ValueError(f"altitude must be a number of km ≥ 0 (the target's) or None, got {altitude!r}")
        if transition is None or _text_or_flag(transition) or _unknown(transition):
            raise ValueError(f"transition must be a number of km ≥ 0 (0: sharp edges), got {transition!r}")
        if (isinstance(altitude, jax.core.Tracer) or _concrete(altitude)) and jnp.ndim(altitude) != 0:
            raise ValueError(
                f"altitude must be one number of km for every radar (the target's), got shape {jnp.shape(altitude)}"
            )
        if _concrete(altitude) and not (np.isfinite(altitude) and altitude >= 0):
            raise ValueError(
                f"altitude must be a finite number of km ≥ 0 (the target's), got {float(altitude):g}"
            )
        if isinstance(transition, jax.Array) and _concrete(transition):
            if np.ndim(transition) != 0 or not (np.isfinite(transition) and transition > 0):
                raise ValueError(
                    f"a transition given as an array must be one finite edge width > 0 km, got {transition}"
                )
        elif _concrete(transition) and not (
            np.ndim(transition) == 0 and math.isfinite(float(transition)) and float(transition) >= 0
        ):
            raise ValueError(
                f"transition must be a finite edge width ≥ 0 km (0: sharp edges), got {transition}"
            )
        return super().__new__(cls, altitude, transition)

    @classmethod
    def _make(cls, iterable):  # `_replace` and copies are checked as a new one is
        return cls(*iterable)

    def __repr__(self) -> str:
        def shown(v):
            return f"{float(v):g}" if _concrete(v) else ("traced" if v is not None else "None")

        return f"Coverage(altitude={shown(self.altitude)}, transition={shown(self.transition)})"


def _concrete(value) -> bool:
    """Whether `value` holds numbers to check: a number, a sequence of them or an array, not None,
    not a tracer, nor a placeholder object of JAX's."""
    if value is None or isinstance(value, jax.core.Tracer):
        return False
    try:
        return np.asarray(value).dtype.kind in "biuf"
    except (TypeError, ValueError):
        return False


def _text_or_flag(value) -> bool:
    """A string or a bool where a number of km belongs (numpy's would take them)."""
    return isinstance(value, (str, bytes, bool, np.bool_))


def _unknown(value) -> bool:
    """Neither a number, an array nor a tracer (None is handled apart)."""
    if isinstance(value, (jax.core.Tracer, jax.Array, np.ndarray, int, float, np.number, list, tuple)):
        return False
    return not _concrete(value)


def _unflatten(_, leaves) -> Coverage:
    return tuple.__new__(Coverage, leaves)


# A pytree of its two fields (the width traced where it is a JAX scalar), rebuilt unchecked.
jax.tree_util.register_pytree_node(Coverage, lambda c: (tuple(c), None), _unflatten)


def horizon_range(scene: Scene, altitude) -> Array:
    """Radar horizon, (M,) km: √(2kRh_radar) + √(2kRh_target), k = 4/3, R = 6371 km.

    Its derivative with respect to a height of exactly 0 (a radar on the ground, a target on
    the surface) is infinite; gradients take it as 0 there, so that they stay finite (to move a
    height off 0 by gradients, start from a small positive one)."""
    return horizon(scene.height, jnp.asarray(altitude, scene.dtype))


def coverage_edges(scene: Scene, cover: Coverage | None) -> tuple[Array, Array]:
    """The annulus each radar sees, `(lo, hi)`, (M,) km each: its `min_range`, and the nearer of
    its `max_range` and its horizon at the cover's altitude (inf: unlimited). Sharp edges; a
    smooth cover blurs them by its `transition` (`visibility`). The one home of the coverage's
    edges: the kernels, legs, culling, the campaign's inset and the plots read them here."""
    altitude = None if cover is None or cover.altitude is None else jnp.asarray(cover.altitude, scene.dtype)
    return sight_limits(scene.min_range, scene.max_range, scene.height, altitude)


def visibility(scene: Scene, k, r2, cover: Coverage | None):
    """v_k ∈ [0, 1] at squared ranges r2, or None where every radar sees everywhere.

    Radar k sees a point at range r when min_range ≤ r ≤ min(max_range, horizon). Sharp by
    default; with `transition` w > 0 each edge is a logistic step of width w (km), so that
    gradients exist for the optimisers.
    """
    if cover is None or (not scene.coverage and cover.altitude is None):
        return None
    lo, limit = (edge[k] for edge in coverage_edges(scene, cover))
    if not cover.smooth:
        return ((r2 <= limit * limit) & (r2 >= lo * lo)).astype(r2.dtype)
    r = jnp.sqrt(r2 + jnp.finfo(r2.dtype).tiny)
    w = cover.transition
    near = jnp.where(lo > 0, jax.nn.sigmoid((r - lo) / w), 1)
    far = jnp.where(
        jnp.isfinite(limit), jax.nn.sigmoid((jnp.where(jnp.isfinite(limit), limit, 0) - r) / w), 1
    )
    return near * far


def seen_at(scene: Scene, points, cover: Coverage | None = None) -> np.ndarray:
    """(..., M) bool: whether each radar sees each of `points` (..., 2) km, with the sharp edges
    of `cover` (`coverage_edges`); True everywhere without coverage. NumPy on the host, in the
    scene's dtype: for reports and counts, no program compiled."""
    points = np.asarray(points, scene.dtype)
    r2 = np.sum((points[..., None, :] - np.asarray(scene.positions)) ** 2, -1)
    if cover is None or (not scene.coverage and cover.altitude is None):
        return np.ones(r2.shape, bool)
    altitude = None if cover.altitude is None else np.asarray(cover.altitude, scene.dtype)
    lo, hi = sight_limits(
        *(np.asarray(v) for v in (scene.min_range, scene.max_range, scene.height)), altitude
    )
    return (r2 >= lo * lo) & (r2 <= hi * hi)


def unseen_log(dtype) -> float:
    """The one threshold of "radar k does not see" on a smooth edge: −ln v_k ≥ ln(max float) / 2,
    v_k below 1e-154 in float64 and 5e-20 in float32. Beyond it σ_A,k² / (v_k n_k) is meaningless
    and its derivative overflows; every solver counts the radar out there."""
    return float(np.log(np.finfo(dtype).max) / 2)


def seen_by(vis):
    """Where a radar of visibility `vis` (`visibility`) counts as seeing: v_k above the
    `unseen_log` threshold (with sharp edges: v_k = 1)."""
    return vis > math.exp(-unseen_log(vis.dtype))


def coverage_of(coverage: Coverage | None = None, altitude=None, transition=None) -> Coverage:
    """The `Coverage` of a call: `coverage` itself, or one built from the keyword arguments
    `altitude` and `transition` (never both)."""
    if coverage is not None:
        if not isinstance(coverage, Coverage):
            raise ValueError(f"coverage must be an azacc.Coverage, got {type(coverage).__name__}")
        if altitude is not None or transition is not None:
            raise ValueError(
                "give either coverage= or altitude=/transition=, not both (the coverage already holds them)"
            )
        return coverage
    return Coverage(altitude, 0.0 if transition is None else transition)


def sight_limits(min_range, max_range, height, altitude):
    """The one formula of where a radar sees, `(lo, hi)` km: its `min_range`, and the nearer of its
    `max_range` and its horizon for a target at `altitude` (None: no horizon). NumPy or JAX arrays,
    broadcast together: one radar per element and one altitude per element (the simulator's
    aircraft), or the (M,) radars of a scene at one altitude (`coverage_edges`)."""
    if altitude is None:
        return min_range, max_range
    xp = array_namespace(max_range, height, altitude)
    return min_range, xp.minimum(max_range, horizon(height, altitude))
