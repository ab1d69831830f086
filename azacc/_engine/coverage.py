"""Where the radars see: the `Coverage` of a network (the target's altitude for the horizon, the
width of smooth visibility edges), its edges and the visibility v_k of eq. (8).

A coverage model is one interface, `CoverageModel`, that everything else is written against: the
visibility v_k at points, with its safe inverse, "unseen" and the slopes of ln v_k for the closed
form's adjoint (`terms`); the sharp test of "sees" (`sees`); where a straight line crosses the
edges, and which of its stretches a radar sees (`crossings`, `sees_along`, `line_pieces`); and how
far a radar can see (`reach`). A model reads per-radar parameters, its `edges`, computed once from
the scene (`Sight`). The annulus — min_range ≤ r ≤ min(max_range, horizon), with logistic edges
of width w — is its first implementation, `Annulus`, chosen by `Coverage.sight`.
"""

import abc
import dataclasses
import math
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._custom_types import Array
from .earth import array_namespace, horizon
from .scene import Scene


class CoverageModel(abc.ABC):
    """How a family of coverage decides where a radar sees: its static half (hashable, so that the
    kernels compile one program per model), given per radar the `edges` it reads (a tuple of
    arrays, one entry per radar each; differentiable), and the offsets (dx, dy) km of points from
    the radar with r2 = dx² + dy² (passed, since every caller has it). NumPy or JAX arrays, as
    the method says.

    A new model (a sector, a terrain mask) is one subclass with its `Sight`-building coverage;
    the closed form's kernels, the flown legs, culling, the simulator's test and the plots' rings
    read it through these methods only."""

    @property
    @abc.abstractmethod
    def smooth(self) -> bool:
        """Whether v_k is differentiable across the edges (else a 0/1 step)."""

    @abc.abstractmethod
    def sees(self, edges, dx, dy, r2):
        """Whether the radar sees the points, with its sharp (nominal) edges: bool, NumPy or JAX."""

    @abc.abstractmethod
    def terms(self, edges, dx, dy, r2, slopes: bool = False) -> "VisibilityTerms":
        """v_k at the points, 1 / v_k made safe, "unseen", and with `slopes` the pullback of
        ln v_k (JAX)."""

    def visibility(self, edges, dx, dy, r2):
        """v_k ∈ [0, 1] at the points (JAX)."""
        return self.terms(edges, dx, dy, r2).v

    @abc.abstractmethod
    def crossings(self, edges, line: "Line"):
        """(M, C) distances s ∈ [0, length] km along `line` at which a radar's sharp visibility may
        change (extra ones are harmless)."""

    @abc.abstractmethod
    def sees_along(self, edges, line: "Line", s):
        """(M, ...) bool: whether radar k sees the point at distance s[k, ...] km along `line`."""

    @abc.abstractmethod
    def reach(self, edges) -> np.ndarray:
        """(M,) km, NumPy float64: the farthest range at which the radar contributes anything (inf:
        unlimited): beyond it v_k = 0, or below float64 rounding on smooth edges."""


class VisibilityTerms(NamedTuple):
    """A radar's visibility at points, as the closed form reads it (`CoverageModel.terms`).

    - `v`: v_k ∈ [0, 1].
    - `inverse`: 1 / v_k made safe: exact where v_k has underflowed; 1 where `unseen`.
    - `unseen`: where the radar counts as not seeing (smooth edges: the `unseen_log` threshold;
      sharp ones: v_k = 0).
    - `pullback`: None (sharp edges: no gradient flows through a step), or a function taking a
      cotangent c of ln v_k per point to `(c ∂ln v/∂dx, c ∂ln v/∂dy, (c ∂ln v/∂e_j for each of
      the radar's edges e_j))`, per point. (A pullback, not the slopes themselves, so that XLA
      fuses the slopes with their cotangent: forming them apart made the adjoint 2× slower.)
    """

    v: Array
    inverse: Array
    unseen: Array
    pullback: Callable | None = None


class Line(NamedTuple):
    """A straight line start + s · along, 0 ≤ s ≤ `length` km, as each of M radars sees it.

    - `offset`: (M, 2) km, the start seen from each radar (start − position).
    - `along`: (2,) the unit direction ((0, 1) for a line of length 0); `length`: km.
    - `closest`: (M,) km, the s of each radar's closest approach (unclipped).
    - `across`: (M,) km, the line's signed distance from each radar.
    """

    offset: Array
    along: Array
    length: Array
    closest: Array
    across: Array


def line_through(scene: Scene, start, end) -> Line:
    """The `Line` from `start` to `end`, (2,) km each, seen from the scene's radars."""
    delta = end - start
    length2 = jnp.sum(delta * delta)
    moves = length2 > 0
    length = jnp.where(moves, jnp.sqrt(jnp.where(moves, length2, 1)), 0)
    along = jnp.where(moves, delta / jnp.where(moves, length, 1), jnp.array([0.0, 1.0], scene.dtype))
    across = jnp.stack([along[1], -along[0]])
    offset = start - scene.positions  # (M, 2)
    return Line(offset, along, length, -offset @ along, offset @ across)


class Sight(NamedTuple):
    """A coverage's answer for one scene: its `model` (a `CoverageModel`) and the per-radar
    `edges` the model reads, a tuple of (M,) arrays (differentiable in the scene)."""

    model: CoverageModel
    edges: tuple


@dataclasses.dataclass(frozen=True)
class Annulus(CoverageModel):
    """The annulus: a radar sees min_range ≤ r ≤ min(max_range, horizon), its `edges` (lo, hi)
    km; with `width` w > 0 km (or a traced width) each edge is a logistic step of width w, v_k =
    σ((r − lo)/w) σ((hi − r)/w) (an edge lo = 0 or hi = inf is absent)."""

    width: float = 0.0

    @property
    def smooth(self) -> bool:
        return isinstance(self.width, jax.Array) or float(self.width) > 0

    def sees(self, edges, dx, dy, r2):
        return _inside(edges, r2)

    def terms(self, edges, dx, dy, r2, slopes: bool = False) -> VisibilityTerms:
        lo, hi = edges
        if not self.smooth:
            v = _inside(edges, r2).astype(r2.dtype)
            return VisibilityTerms(v, jnp.ones_like(r2), v <= 0)
        w = self.width
        r = jnp.sqrt(r2 + jnp.finfo(r2.dtype).tiny)
        has_lo, has_hi = lo > 0, jnp.isfinite(hi)
        zn = (r - lo) / w
        zf = (jnp.where(has_hi, hi, 0) - r) / w
        v = jnp.where(has_lo, jax.nn.sigmoid(zn), 1) * jnp.where(has_hi, jax.nn.sigmoid(zf), 1)
        # 1 / v = (1 + e^−z_near)(1 + e^−z_far) = exp(s), s = Σ softplus(−z): exact where v itself
        # has underflowed, with a derivative bounded by its value.
        s = jnp.where(has_lo, jax.nn.softplus(-zn), 0) + jnp.where(has_hi, jax.nn.softplus(-zf), 0)
        unseen = s >= unseen_log(r2.dtype)
        inverse = jnp.exp(jnp.where(unseen, 0, s))
        if not slopes:
            return VisibilityTerms(v, inverse, unseen)
        cn = jnp.where(has_lo, jax.nn.sigmoid(-zn), 0) / w  # (1 − near) / w
        cf = jnp.where(has_hi, jax.nn.sigmoid(-zf), 0) / w  # (1 − far) / w

        def pullback(c):
            radial = c * (cn - cf) / r  # c d ln v / dr, over r: the offsets' share is radial · (dx, dy)
            return radial * dx, radial * dy, (c * -cn, c * cf)

        return VisibilityTerms(v, inverse, unseen, pullback)

    def crossings(self, edges, line: Line):
        lo, hi = edges
        return jnp.stack([*_circle_crossings(line, hi), *_circle_crossings(line, lo)], -1)

    def sees_along(self, edges, line: Line, s):
        lo, hi = (e.reshape(e.shape + (1,) * (s.ndim - 1)) for e in edges)
        shape = (-1,) + (1,) * (s.ndim - 1)
        d = s - line.closest.reshape(shape)
        across = line.across.reshape(shape)
        return _inside((lo, hi), d * d + across * across)

    def reach(self, edges) -> np.ndarray:
        # Beyond 40 widths a smooth edge has fallen below e⁻⁴⁰, under float64 rounding.
        return np.asarray(edges[1], np.float64) + 40 * self.width


def _inside(edges, r2):
    """The annulus's one sharp test, lo² ≤ r2 ≤ hi² (NumPy or JAX)."""
    lo, hi = edges
    return (r2 <= hi * hi) & (r2 >= lo * lo)


def _circle_crossings(line: Line, radius):
    """Where `line` meets the circle of `radius` about each radar, clipped to [0, length]; the
    closest approach (a harmless extra split) where it does not."""
    s_ca, c, length = line.closest, line.across, line.length
    disc = radius * radius - c * c
    meets = jnp.isfinite(radius) & (disc > 0)
    h = jnp.sqrt(jnp.where(meets, disc, 1))  # double-where: finite gradients where it does not meet
    h = jnp.where(meets, h, 0)
    return jnp.clip(s_ca - h, 0, length), jnp.clip(s_ca + h, 0, length)


def line_pieces(sight: Sight, line: Line, splits=()):
    """`line` cut, per radar, into pieces on which its sharp visibility is constant: at 0, the
    length, the model's crossings and the extra `splits` ((M,) km each, within [0, length]).

    **Returns:** `(s0, s1, seen)`, (M, P) each: the pieces' ends, km along the line, sorted, and
    whether the radar sees each piece."""
    zero = jnp.zeros_like(line.closest)
    breaks = jnp.sort(
        jnp.concatenate(
            [
                jnp.stack([zero, jnp.broadcast_to(line.length, zero.shape), *splits], -1),
                sight.model.crossings(sight.edges, line),
            ],
            -1,
        ),
        -1,
    )
    s0, s1 = breaks[:, :-1], breaks[:, 1:]
    return s0, s1, sight.model.sees_along(sight.edges, line, (s0 + s1) / 2)


class _CoverageFields(NamedTuple):
    altitude: float | None = None
    transition: float = 0.0


class AbstractCoverage:
    """A coverage as a question asks it (`coverage=`): what builds its `Sight` for a scene. The
    accuracy functions take any of them; `Coverage` (the annulus) is the first."""

    __slots__ = ()

    def sees_everywhere(self, scene: Scene) -> bool:
        """Whether every radar of `scene` sees everywhere (static): the kernels then skip the
        visibility altogether."""
        raise NotImplementedError

    def sight(self, scene: Scene, host: bool = False) -> Sight:
        """The `Sight` of `scene`'s radars: the model and its per-radar edges (JAX arrays, or with
        `host` NumPy ones, computed on the host)."""
        raise NotImplementedError

    @property
    def smooth(self) -> bool:
        """Whether its edges are differentiable (smooth), or a radar sees a point or does not."""
        raise NotImplementedError

    def sharp(self) -> "AbstractCoverage":
        """The same coverage with sharp edges: what real schedules, flown legs and reported values
        take."""
        raise NotImplementedError


class Coverage(_CoverageFields, AbstractCoverage):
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

    def sees_everywhere(self, scene: Scene) -> bool:
        return not scene.coverage and self.altitude is None

    def sharp(self) -> "Coverage":
        return self._replace(transition=0.0)

    def sight(self, scene: Scene, host: bool = False) -> Sight:
        """The annulus: edges (`coverage_edges`) and the logistic width `transition`."""
        if not host:
            return Sight(Annulus(self.transition), coverage_edges(scene, self))
        altitude = None if self.altitude is None else np.asarray(self.altitude, scene.dtype)
        fields = (scene.min_range, scene.max_range, scene.height)
        return Sight(Annulus(self.transition), sight_limits(*(np.asarray(v) for v in fields), altitude))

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
    smooth cover blurs them by its `transition` (`Annulus`). The annulus's edges, read through
    `Coverage.sight` by the kernels, legs, culling and the plots; the campaign's inset shrinks
    them."""
    altitude = None if cover is None or cover.altitude is None else jnp.asarray(cover.altitude, scene.dtype)
    return sight_limits(scene.min_range, scene.max_range, scene.height, altitude)


def sight_of(scene: Scene, cover: AbstractCoverage | None) -> Sight | None:
    """The `Sight` of `cover` on `scene`, or None where every radar sees everywhere (no cover, or
    one that `sees_everywhere`): the one place that asks a coverage for its model."""
    if cover is None or cover.sees_everywhere(scene):
        return None
    return cover.sight(scene)


def radar_edges(sight: Sight, k) -> tuple:
    """Radar k's entries of the sight's per-radar `edges`."""
    return tuple(edge[k] for edge in sight.edges)


def visibility(scene: Scene, k, r2, cover: AbstractCoverage | None, dx=None, dy=None):
    """v_k ∈ [0, 1] at points at squared ranges r2 from radar k (offsets dx, dy km, for a model
    that needs the direction; the annulus reads r2 alone), or None where every radar sees
    everywhere.

    With `Coverage`: radar k sees a point at range r when min_range ≤ r ≤ min(max_range,
    horizon). Sharp by default; with `transition` w > 0 each edge is a logistic step of width w
    (km), so that gradients exist for the optimisers (`Annulus`).
    """
    sight = sight_of(scene, cover)
    if sight is None:
        return None
    return sight.model.visibility(radar_edges(sight, k), dx, dy, r2)


def seen_at(scene: Scene, points, cover: AbstractCoverage | None = None) -> np.ndarray:
    """(..., M) bool: whether each radar sees each of `points` (..., 2) km, with the sharp edges
    of `cover`; True everywhere without coverage. NumPy on the host, in the scene's dtype: for
    reports and counts, no program compiled."""
    points = np.asarray(points, scene.dtype)
    d = points[..., None, :] - np.asarray(scene.positions)
    r2 = np.sum(d**2, -1)
    if cover is None or cover.sees_everywhere(scene):
        return np.ones(r2.shape, bool)
    sight = cover.sight(scene, host=True)
    return sight.model.sees(sight.edges, d[..., 0], d[..., 1], r2)


def seen_from(scene: Scene, radar, offsets, altitude=None) -> np.ndarray:
    """(N,) bool on the host: whether radar `radar[i]` sees the point `offsets[i]` (N, 2) km from
    it, a target at `altitude[i]` km ((N,), or None: no horizon), with the sharp edges of
    `Coverage` at each point's own altitude (the simulator's plots, one altitude per aircraft)."""
    radar = np.asarray(radar, int)
    d = np.asarray(offsets, np.float64)
    fields = (scene.min_range, scene.max_range, scene.height)
    edges = sight_limits(*(np.asarray(v, np.float64)[radar] for v in fields), altitude)
    return Annulus().sees(edges, d[:, 0], d[:, 1], np.sum(d * d, -1))


def reach(scene: Scene, cover: AbstractCoverage | None) -> np.ndarray:
    """How far each radar can see, (M,) km, NumPy float64 (inf: unlimited): beyond it a radar
    contributes nothing (exactly with sharp edges; below float64 rounding with smooth ones). For
    culling and the plots' coverage rings."""
    cover = Coverage() if cover is None else cover
    sight = cover.sight(scene)
    return sight.model.reach(sight.edges)


def unseen_log(dtype) -> float:
    """The one threshold of "radar k does not see" on a smooth edge: −ln v_k ≥ ln(max float) / 2,
    v_k below 1e-154 in float64 and 5e-20 in float32. Beyond it σ_A,k² / (v_k n_k) is meaningless
    and its derivative overflows; every solver counts the radar out there."""
    return float(np.log(np.finfo(dtype).max) / 2)


def seen_by(vis):
    """Where a radar of visibility `vis` (`visibility`) counts as seeing: v_k above the
    `unseen_log` threshold (with sharp edges: v_k = 1)."""
    return vis > math.exp(-unseen_log(vis.dtype))


def coverage_of(coverage: AbstractCoverage | None = None, altitude=None, transition=None) -> AbstractCoverage:
    """The coverage of a call: `coverage` itself, or a `Coverage` built from the keyword arguments
    `altitude` and `transition` (never both)."""
    if coverage is not None:
        if not isinstance(coverage, AbstractCoverage):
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
