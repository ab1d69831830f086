"""The closed form (8) of the azimuth-bias covariance P_λλ (docs/model.md, eqs. (6) and (8)) and
the frozen geometry of a zone. Where the radars see is the coverage model's (`_engine.coverage`):
the kernels read its visibility terms, never its formula.

The closed form holds for balanced schedules (eq. 7): O(M) per point with no M×M inverse. Its
kernels work on flat arrays of points and loop over radars, accumulating a few per-point scalars;
XLA fuses the whole loop into one pass over memory. (Arrays shaped (points, radars) and reduced
over the radar axis are an order of magnitude slower.) Their reverse-mode derivative is written
by hand (`criteria_flat`, a custom VJP): two sweeps of the same loop. Explicit and rotating-radar
schedules (eq. 5, the velocity estimated too) live in `_schedule`, several bias kinds in
`_information`.

They are plain functions of the scene and the points, so they compose with `jax.jit`,
`jax.vmap` and `jax.grad` in every argument (reverse mode: see `criteria_flat`).

Degenerate geometry never yields NaN: at a point on top of a radar (closer than 16 ε (|p_k| + 1 km),
where the offset is rounding noise of the coordinates) or where the
range-only position information K is singular (all radars collinear with the point), every
variance is +inf. K counts as singular when det K ≤ 16 ε (tr K)², ε the dtype's machine epsilon:
below that the computed determinant is rounding noise.
"""

import functools
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._custom_types import Array, ArrayLike, Float
from .coverage import (
    AbstractCoverage,
    Coverage,
    CoverageModel,
    VisibilityTerms,
    seen_by,
    sight_of,
    visibility,
)
from .measurement import line_of_sight, plot_information
from .scene import Scene

# Radar loops up to this length are unrolled (one fused kernel); longer ones use fori_loop.
_UNROLL_MAX = 32
# The identifiability rule's one threshold: a matrix counts as singular when its inverse's scale
# factor (a determinant against its trace², or 1/tr of a scaled inverse) is at most
# SINGULAR_RTOL × size × ε (docs/model.md, section 10). Every solver uses this constant.
SINGULAR_RTOL = 16


def as_points(scene: Scene, points) -> Array:
    """Points as an array in the scene's dtype: the scene's precision is the computation's."""
    points = jnp.asarray(points)
    if points.ndim < 1 or points.shape[-1] != 2:
        raise ValueError(
            f"points must have shape (..., 2) with (x, y) in km on the last axis, got {points.shape}"
        )
    return points.astype(scene.dtype)


def radar_loop(scene: Scene | int, body, init, unroll: bool | None = None):
    """Fold `body(k, carry)` over the radars k = 0..M-1 (M the scene's, or an int): unrolled
    (`k` a Python int; one fused kernel) up to `_UNROLL_MAX` radars unless `unroll` says,
    else a `fori_loop` (`k` traced)."""
    m = scene if isinstance(scene, int) else scene.num_radars
    if (m <= _UNROLL_MAX) if unroll is None else unroll:
        carry = init
        for k in range(m):
            carry = body(k, carry)
        return carry
    return jax.lax.fori_loop(0, m, body, init)


def _radar_map(scene: Scene, f):
    """Stack `f(k)` over the radars k = 0..M-1 on a leading axis."""
    m = scene.num_radars
    if m <= _UNROLL_MAX:
        return jnp.stack([f(k) for k in range(m)])
    return jax.vmap(f)(jnp.arange(m))


def on_radar_r2(scene: Scene, k):
    """Squared range below which a point counts as on radar k: (16 ε (|p_k| + 1 km))².

    Below it the offset from the radar is rounding noise of the coordinates, and 1/r⁴ would
    overflow float32.
    """
    p = scene.positions[k]
    tol = SINGULAR_RTOL * jnp.finfo(p.dtype).eps * (jnp.abs(p[0]) + jnp.abs(p[1]) + 1)
    return jax.lax.stop_gradient(tol * tol)


def clip_far(v):
    """Coordinates clipped to ±sqrt(max float) / 8 km, so that no squared range overflows.

    A point that far (1.7e153 km in float64, 2.3e18 km in float32) is degenerate — every radar
    sees it along one line — and stays so after the clip: its criteria are +inf, by the
    singularity test, and never NaN; its gradients are finite. A clip costs nothing in the fused
    kernels (a test and a select on the offsets cost 7× there).
    """
    limit = far_limit(v.dtype)
    return jnp.clip(v, -limit, limit)


def far_limit(dtype, power: int = 2) -> float:
    """The far-point clip's bound, km: the `power`-th root of the largest float / 8, so that a
    product of `power` coordinates or ranges never overflows (`clip_far`: squared ranges; the
    information of several kinds: `power` 4)."""
    return float(np.finfo(dtype).max ** (1 / power) / 8)


def _offsets(scene: Scene, k, x, y):
    """Offsets of the points from radar k, the reciprocal squared range (safe), and 'on radar k'."""
    dx = clip_far(x) - scene.positions[k, 0]
    dy = clip_far(y) - scene.positions[k, 1]
    r2 = dx * dx + dy * dy
    at_radar = r2 <= on_radar_r2(scene, k)
    inv_r2 = 1 / jnp.where(at_radar, 1, r2)  # double-where: finite gradients elsewhere
    return dx, dy, inv_r2, at_radar


def _range_weights(scene: Scene):
    return scene.n / scene.sigma_range**2


def _singular(kxx, kxy, kyy, at_radar):
    """Where P_λλ is infinite, and det K made safe to divide by."""
    det = kxx * kyy - kxy * kxy
    eps = jnp.finfo(det.dtype).eps
    singular = at_radar | (det <= SINGULAR_RTOL * eps * (kxx + kyy) ** 2)
    return singular, jnp.where(singular, 1, det)


def _position_information(scene: Scene, x, y, cover: Coverage | None = None):
    """K of eq. (8), the information on the position carried by the ranges of the radars that see
    each point (weights v_k n_k / σ_r,k²)."""
    w = _range_weights(scene)

    def body(k, carry):
        kxx, kxy, kyy, at = carry
        dx, dy, inv_r2, at_k = _offsets(scene, k, x, y)
        v = visibility(scene, k, dx * dx + dy * dy, cover, dx, dy)
        a = w[k] * inv_r2 if v is None else v * w[k] * inv_r2
        at_k = at_k if v is None else at_k & (v > 0)
        return kxx + a * dx * dx, kxy + a * dx * dy, kyy + a * dy * dy, at | at_k

    zero = jnp.zeros_like(x)
    return radar_loop(scene, body, (zero, zero, zero, jnp.zeros(x.shape, bool)))


def background_variance(scene: Scene) -> Float[Array, " radars"]:
    """σ_A,k² / n_k, the floor of each bias variance (the diagonal of F_λλ⁻¹, eq. 6), rad²."""
    return scene.sigma_azimuth**2 / scene.n


def trace_flat(
    scene: Scene, x, y, cover: Coverage | None = None, in_view: bool = False, *, custom: bool = True
):
    """J² at flat points x, y by eq. (8) in one pass over the radars.

    With b_k = e_2k / r_k = (dy, −dx)/r², Σ_k b_kᵀ adj(K) b_k = K_yy G_yy + 2 K_xy G_xy + K_xx G_xx,
    where G = Σ_k g_k (dx, dy)(dx, dy)ᵀ / r⁴; so K and G accumulate together. With coverage K
    weighs each radar's ranges by its visibility v_k, and

    - `in_view=False` (the honest J): J² = Σ_k P_kk over all radars, P_kk = σ_A,k²/(v_k n_k) +
      b_kᵀ K⁻¹ b_k (g_k = 1); +inf where some radar does not see the point (see
      `VisibilityTerms` for smooth edges);
    - `in_view=True`: J over the radars that see the point, Σ_k v_k² P_kk = Σ_k v_k σ_A,k²/n_k +
      v_k² b_kᵀ K⁻¹ b_k (g_k = v_k²).

    Reverse-mode derivatives by the hand-derived adjoint of `criteria_flat` (`custom=False`: by
    plain autodiff); forward mode (`jax.jvp`, `jax.jacfwd`) needs `custom=False`.
    """
    return criteria_flat(scene, x, y, cover, in_view, diagonal=False, custom=custom)[0]


def diagonal_flat(scene: Scene, x, y, cover: Coverage | None = None, *, custom: bool = True):
    """The diagonal of P_λλ at flat points x, y by eq. (8), shape x.shape + (M,).

    With coverage, P_kk = σ_A,k² / (v_k n_k) + b_kᵀ K⁻¹ b_k: +inf where radar k does not see
    (`VisibilityTerms`). Derivatives as for `trace_flat`.
    """
    return criteria_flat(scene, x, y, cover, trace=False, custom=custom)[1]


# ---------------------------------------------------------------------------------------------
# The closed form's kernels with a hand-derived adjoint.
#
# Plain reverse-mode AD of the radar loop makes XLA:CPU compile each radar parameter's reduction
# over the points as its own fusion with a copy of the elementwise work. The adjoint below is two
# sweeps of the same loop instead: per point, the adjoints of the accumulated sums (K, G and the
# floor sum); per radar, one stacked reduction over the points of the few quantities the kernel
# reads of it (position, n/σ_r², σ_A²/n, the coverage model's edges). Those per-radar quantities are
# computed from the Scene by plain JAX outside the custom VJP, so cotangents reach every Scene field.


class KernelRadars(NamedTuple):
    """What the closed form reads of each radar: `positions` (M, 2) km, `weight` n/σ_r² (M,)
    1/km², `floor` σ_A²/n (M,) rad², and `edges`, the coverage model's per-radar parameters (a
    tuple of (M,) arrays; the annulus: min_range and min(max_range, horizon), km; none without
    coverage)."""

    positions: Array
    weight: Array
    floor: Array
    edges: tuple = ()


def kernel_radars(scene: Scene, cover: AbstractCoverage | None) -> tuple[KernelRadars, CoverageModel | None]:
    """The per-radar inputs of the kernels, differentiable in every Scene field they depend on,
    and the coverage model they read the visibility of (static; None: every radar sees
    everywhere)."""
    sight = sight_of(scene, cover)
    radars = KernelRadars(scene.positions, _range_weights(scene), background_variance(scene))
    if sight is None:
        return radars, None
    try:
        hash(sight.model)
    except TypeError:
        raise ValueError(
            "the coverage's transition is traced here (a Coverage passed through jax.jit, or its width "
            "a JAX array): J, J_k and maps of azimuth biases need it as a Python number of km; close "
            "over the Coverage instead (its altitude may be traced)"
        ) from None
    return radars._replace(edges=tuple(sight.edges)), sight.model


def _leaves(radars: KernelRadars) -> tuple:
    """The kernels' per-radar inputs in the order of their reduction columns (positions first)."""
    return (radars.positions, radars.weight, radars.floor, *radars.edges)


def _geometry(radars: KernelRadars, k, x, y):
    """Offsets from radar k, r², 1/r² (safe) and 'on radar k' (as `_offsets`)."""
    p = radars.positions[k]
    dx = clip_far(x) - p[0]
    dy = clip_far(y) - p[1]
    r2 = dx * dx + dy * dy
    tol = SINGULAR_RTOL * jnp.finfo(p.dtype).eps * (jnp.abs(p[0]) + jnp.abs(p[1]) + 1)
    at = r2 <= jax.lax.stop_gradient(tol * tol)
    return dx, dy, r2, 1 / jnp.where(at, 1, r2), at


def _visibility(
    radars: KernelRadars, k, dx, dy, r2, model: CoverageModel, slopes: bool = False
) -> VisibilityTerms:
    """Radar k's visibility terms at the points, from the coverage model."""
    return model.terms(tuple(edge[k] for edge in radars.edges), dx, dy, r2, slopes)


def _terms(radars: KernelRadars, k, dx, dy, r2, inv_r2, model, in_view):
    """Radar k's weights at the points: a (on (dx, dy)(dx, dy)ᵀ in K), g (on u uᵀ in G), f (its
    share of the floor sum), whether J's point is lost ('at'), and v, 1/v, unseen."""
    w, floor = radars.weight[k], radars.floor[k]
    if model is None:
        one = jnp.ones_like(r2)
        return w * inv_r2, one, floor * one, None, (one, one, jnp.zeros(r2.shape, bool))
    v, inv_v, unseen, _ = _visibility(radars, k, dx, dy, r2, model)
    if in_view:
        return v * w * inv_r2, v * v, v * floor, v > 0, (v, inv_v, unseen)
    return v * w * inv_r2, jnp.ones_like(r2), floor * inv_v, None, (v, inv_v, unseen)


def _sums(radars: KernelRadars, x, y, model, in_view, with_g: bool = True, unroll: bool | None = None):
    """One sweep: K, G and the floor sum at the points, 'at' for J (lost points) and for J_k."""
    m = radars.positions.shape[0]

    def body(k, carry):
        kxx, kxy, kyy, gxx, gxy, gyy, fl, at_j, at_d = carry
        dx, dy, r2, inv_r2, at_k = _geometry(radars, k, x, y)
        a, g, f, keep, (v, _, unseen) = _terms(radars, k, dx, dy, r2, inv_r2, model, in_view)
        at_d = at_d | (at_k if model is None else at_k & (v > 0))
        if model is None:
            at_j = at_j | at_k
        elif in_view:
            at_j = at_j | (at_k & keep)
        else:
            at_j = at_j | at_k | unseen
        kxx, kxy, kyy = kxx + a * dx * dx, kxy + a * dx * dy, kyy + a * dy * dy
        if with_g:
            ux, uy = dx * inv_r2, dy * inv_r2
            gxx, gxy, gyy, fl = gxx + g * ux * ux, gxy + g * ux * uy, gyy + g * uy * uy, fl + f
        return kxx, kxy, kyy, gxx, gxy, gyy, fl, at_j, at_d

    zero = jnp.zeros_like(x)
    false = jnp.zeros(x.shape, bool)
    return radar_loop(m, body, (zero,) * 7 + (false, false), unroll)


def _trace_value(sums):
    kxx, kxy, kyy, gxx, gxy, gyy, fl, at_j, _ = sums
    singular, det = _singular(kxx, kxy, kyy, at_j)
    return jnp.where(singular, jnp.inf, fl + (kyy * gyy + 2 * kxy * gxy + kxx * gxx) / det)


def _diagonal_value(radars, x, y, sums, model):
    kxx, kxy, kyy, *_, at_d = sums
    singular, det = _singular(kxx, kxy, kyy, at_d)
    m = radars.positions.shape[0]

    def variance(k):
        dx, dy, r2, inv_r2, _ = _geometry(radars, k, x, y)
        ux, uy = dx * inv_r2, dy * inv_r2
        q = kyy * uy * uy + 2 * kxy * ux * uy + kxx * ux * ux
        if model is None:
            return radars.floor[k] + q / det
        _, inv_v, unseen, _ = _visibility(radars, k, dx, dy, r2, model)
        return jnp.where(unseen, jnp.inf, radars.floor[k] * inv_v + q / det)

    # Mapped, not an unrolled stack: on 10⁶-point J and J_k maps the stack of M rows took 1.1×
    # as long at M = 4 and 8, 1.8× at M = 12, 2.3–2.7× at M = 24.
    stacked = jax.vmap(variance)(jnp.arange(m))
    return jnp.where(singular, jnp.inf, stacked)  # (M, N): one row per radar


def _criteria_plain(radars: KernelRadars, x, y, model, in_view, want, unroll=None):
    """(J², J_k² (N, M)) as `want` = (trace?, diagonal?) asks, each None when not asked: plain
    JAX, differentiated by ordinary autodiff (the reference of the custom adjoint)."""
    want_t, want_d = want
    sums = _sums(radars, x, y, model, in_view, with_g=want_t, unroll=unroll)
    trace = _trace_value(sums) if want_t else None
    diagonal = _diagonal_value(radars, x, y, sums, model) if want_d else None
    return trace, diagonal


# `moving`: a static tuple of the radars whose positions alone carry a gradient (criteria_flat
# stops it at the others'), or None. When nothing else is differentiated the reverse pass then
# sweeps only those radars: siting two radars costs the per-point adjoints and two radars' rows.
@functools.partial(jax.custom_vjp, nondiff_argnums=(3, 4, 5, 6, 7))
def _criteria_custom(radars: KernelRadars, x, y, model, in_view, want, moving, unroll):
    return _criteria_plain(radars, x, y, model, in_view, want, unroll)


def _criteria_fwd(radars, x, y, model, in_view, want, moving, unroll):
    # symbolic_zeros: each input says whether it is perturbed, so the reverse pass reduces only
    # what is asked for (moving two sites needs no reduction for σ's or edges, nor the points').
    # Columns: the positions' two, the weight, the floor, the coverage model's edges; the points.
    need = tuple(() if leaf.perturbed else None for leaf in _leaves(radars))
    need = (need[0], *need, () if x.perturbed or y.perturbed else None)
    value = lambda leaf: leaf.value  # noqa: E731
    radars = KernelRadars(*map(value, radars[:3]), tuple(map(value, radars.edges)))
    x, y = x.value, y.value
    want_t, want_d = want
    sums = _sums(radars, x, y, model, in_view, with_g=want_t, unroll=unroll)
    trace = _trace_value(sums) if want_t else None
    diagonal = _diagonal_value(radars, x, y, sums, model) if want_d else None
    return (trace, diagonal), (radars, x, y, sums, diagonal, need)


def _needs(residuals, cotangents, want):
    """(columns of the per-radar reductions wanted, points' gradient wanted, want) for a reverse
    pass: `want` narrowed to the outputs whose cotangent is not symbolically zero."""
    need = residuals[-1]
    cols = {j for j in range(len(need) - 1) if need[j] is not None}
    live = tuple(
        w and not isinstance(ct, jax.custom_derivatives.SymbolicZero) for w, ct in zip(want, cotangents)
    )
    return cols, need[-1] is not None, live


# K's adjoint. Each output is a quadratic form bᵀ K⁻¹ b (b = rot(u), as in eq. (8)), whose
# derivative with respect to radar j's weight a_j (K = Σ a_j d_j d_jᵀ) is −(d_jᵀ K⁻¹ b)². The
# adjoints carry C = Σ c b bᵀ per point (the outputs' cotangents on b bᵀ, G's included) and apply
# K⁻¹ to d_j, never to b: where one radar dominates K (a point the others barely see), K⁻¹ b is
# cond(K) times larger than d_jᵀ K⁻¹ b and forming K⁻¹ C K⁻¹ first (as plain autodiff does) loses
# cond(K)² ε of it; K⁻¹ d_j keeps the error at cond(K) ε.


def _inverse(kxx, kxy, kyy, det):
    """K⁻¹ = adj(K) / det per point, as (mxx, mxy, myy)."""
    inv = 1 / det
    return kyy * inv, -kxy * inv, kxx * inv


def _weight_adjoint(inverse, cmat, dx, dy):
    """For radar j's offsets: d(Σ c bᵀK⁻¹b)/d a_j = −yᵀ C y with y = K⁻¹ d_j, and its derivative
    with respect to d_j at fixed a_j, −2 K⁻¹ C y."""
    mxx, mxy, myy = inverse
    cxx, cxy, cyy = cmat
    yx, yy = mxx * dx + mxy * dy, mxy * dx + myy * dy
    wx, wy = cxx * yx + cxy * yy, cxy * yx + cyy * yy
    return -(yx * wx + yy * wy), -2 * (mxx * wx + mxy * wy), -2 * (mxy * wx + myy * wy)


def _point_adjoints(want_t, c, sums, det):
    """Per point, before the sweeps: C from J²'s cotangent c (G in the rotated frame) and the
    adjoints (bxx, bxy, byy) of G's entries."""
    kxx, kxy, kyy, gxx, gxy, gyy = sums[:6]
    zero = jnp.zeros_like(kxx)
    if not want_t:
        return (zero, zero, zero), (zero, zero, zero)
    ci = c / det
    return (c * gyy, -c * gxy, c * gxx), (ci * kxx, 2 * ci * kxy, ci * kyy)


def _diagonal_share(ck, kxx, kxy, kyy, ux, uy, inv_det):
    """Radar k's J_k² = floor / v + uᵀ K u / det (= bᵀ K⁻¹ b): its share ck b bᵀ of C, and
    d/d(ux, uy) = 2 ck K u / det."""
    zx = (kxx * ux + kxy * uy) * inv_det
    zy = (kxy * ux + kyy * uy) * inv_det
    return (ck * uy * uy, -ck * ux * uy, ck * ux * ux), 2 * ck * zx, 2 * ck * zy


def _adjoint_det(sums, want):
    """One det K made safe for the reverse pass: singular only where every wanted output is (an
    output whose point is singular gets a zero cotangent, so it adds nothing there)."""
    kxx, kxy, kyy, *_, at_j, at_d = sums
    want_t, want_d = want
    at = at_j & at_d if want_t and want_d else (at_j if want_t else at_d)
    return _singular(kxx, kxy, kyy, at)[1]


def _point_terms(want, residuals, cotangents):
    """Per point, before the sweeps: J²'s cotangent c (zero where J is infinite), C, G's adjoint,
    K⁻¹ and, for J_k, 1/det K and the cotangents (M, N) (zero where J_k is infinite)."""
    want_t, want_d = want
    _, x, _, sums, diagonal, _ = residuals
    ct_t, ct_d = cotangents
    kxx, kxy, kyy, *_, at_j, at_d = sums
    c, det = jnp.zeros_like(x), None
    if want_t:
        singular, det = _singular(kxx, kxy, kyy, at_j)
        c = jnp.where(singular, 0, ct_t)
    cmat, gadj = _point_adjoints(want_t, c, sums, det)
    inverse = _inverse(kxx, kxy, kyy, _adjoint_det(sums, want))
    inv_det_d = ct_d = None
    if want_d:
        inv_det_d = 1 / _singular(kxx, kxy, kyy, at_d)[1]
        ct_d = jnp.where(jnp.isfinite(diagonal), cotangents[1], 0)
    return c, cmat, gadj, inverse, inv_det_d, ct_d


def _diagonal_rows(radars, k, ck, x, y, sums, inv_det_d, model):
    """Sweep 1 for radar k, J_k² = floor_k / v_k + q_k / det K against its cotangent ck: its share
    of C, the offsets' adjoints (ex, ey) and the rows of its other inputs {column: per point}."""
    kxx, kxy, kyy = sums[:3]
    dx, dy, r2, inv_r2, _ = _geometry(radars, k, x, y)
    ux, uy = dx * inv_r2, dy * inv_r2
    share, hx, hy = _diagonal_share(ck, kxx, kxy, kyy, ux, uy, inv_det_d)
    # d(q_k / det) / d(ux, uy), then through u = (dx, dy) / r²
    ex = hx * (inv_r2 - 2 * ux * ux) - hy * 2 * ux * uy
    ey = hy * (inv_r2 - 2 * uy * uy) - hx * 2 * ux * uy
    rows = {}
    if model is None:
        rows[3] = ck
    else:
        _, inv_v, _, pullback = _visibility(radars, k, dx, dy, r2, model, slopes=True)
        rows[3] = ck * inv_v
        if pullback is not None:
            gx, gy, ge = pullback(-ck * radars.floor[k] * inv_v)  # d(floor / v) / d ln v
            ex, ey = ex + gx, ey + gy
            rows.update({4 + j: g for j, g in enumerate(ge)})
    return share, ex, ey, rows


def _sum_rows(radars, k, x, y, terms, model, in_view, want_t):
    """Sweep 2 for radar k: its terms of K, G and the floor sum against their per-point adjoints
    (`terms` from `_point_terms`, C complete): the offsets' adjoints (ex, ey) and the rows of its
    other inputs {column: per point}."""
    c, cmat, (bxx, bxy, byy), inverse = terms[:4]
    dx, dy, r2, inv_r2, _ = _geometry(radars, k, x, y)
    w, floor = radars.weight[k], radars.floor[k]
    sk, skx, sky = _weight_adjoint(inverse, cmat, dx, dy)  # K's adjoint against d dᵀ
    ux, uy = dx * inv_r2, dy * inv_r2
    sg = bxx * ux * ux + bxy * ux * uy + byy * uy * uy  # G's adjoint against u uᵀ
    sgx = (2 * bxx * ux + bxy * uy) * inv_r2
    sgy = (bxy * ux + 2 * byy * uy) * inv_r2
    if model is None:
        v, g, f_coef, pullback = 1, 1, c, None
    else:
        v, inv_v, _, pullback = _visibility(radars, k, dx, dy, r2, model, slopes=True)
        g, f_coef = (v * v, c * v) if in_view else (1, c * inv_v)
    kk = w * inv_r2  # K's term is v w (dx, dy)(dx, dy)ᵀ / r²
    ex = v * kk * (skx - 2 * sk * ux) + g * (sgx - 4 * sg * ux)
    ey = v * kk * (sky - 2 * sk * uy) + g * (sgy - 4 * sg * uy)
    rows = {2: v * inv_r2 * sk}
    if want_t:
        rows[3] = f_coef
    if pullback is not None:
        # d(term) / d ln v: K's and G's terms scale as v and g, the floor as v (in view) or 1/v.
        dlog = v * kk * sk + (2 * g * sg + f_coef * floor if in_view else -f_coef * floor)
        gx, gy, ge = pullback(dlog)
        ex, ey = ex + gx, ey + gy
        rows.update({4 + j: e for j, e in enumerate(ge)})
    return ex, ey, rows


def _criteria_bwd_loop(model, in_view, want, residuals, cotangents):
    """The reverse pass: per point the adjoints of the sums, then a loop over the radars (rolled:
    XLA:CPU runs it 1.5–3× faster than unrolled or mapped, which materialise (radars, points)
    rows) reducing each radar's rows over the points, only for the inputs perturbed."""
    cols, need_xy, (want_t, want_d) = _needs(residuals, cotangents, want)
    radars, x, y, sums, _, _ = residuals
    m = radars.positions.shape[0]
    terms = _point_terms((want_t, want_d), residuals, cotangents)
    c, cmat, gadj, inverse, inv_det_d, ct_d = terms
    zero = jnp.zeros_like(x)
    gx = gy = zero
    n_edges = len(radars.edges)
    per_radar = jnp.zeros((m, 4 + n_edges), x.dtype)  # d/d(px, py, weight, floor, *edges)

    def reduce(carry, k, ex, ey, rows):
        """Add radar k's reductions over the points (`rows`: column → per point) and its
        offsets' adjoints to the points' gradient."""
        gx, gy, per_radar = carry
        rows = {**rows, 0: -ex, 1: -ey}
        named = sorted(j for j in rows if j in cols)
        if named:
            totals = jnp.sum(jnp.stack([rows[j] for j in named]), axis=-1)
            per_radar = per_radar.at[k, jnp.array(named)].add(totals)
        if need_xy:
            gx, gy = gx + ex, gy + ey
        return gx, gy, per_radar

    if want_d:

        def body1(k, carry):
            cmat, rest = carry
            share, ex, ey, rows = _diagonal_rows(radars, k, ct_d[k], x, y, sums, inv_det_d, model)
            return tuple(cj + sj for cj, sj in zip(cmat, share)), reduce(rest, k, ex, ey, rows)

        cmat, (gx, gy, per_radar) = radar_loop(m, body1, (cmat, (gx, gy, per_radar)), unroll=False)
        terms = (c, cmat, gadj, inverse)

    def body2(k, carry):
        ex, ey, rows = _sum_rows(radars, k, x, y, terms, model, in_view, want_t)
        return reduce(carry, k, ex, ey, rows)

    gx, gy, per_radar = radar_loop(m, body2, (gx, gy, per_radar), unroll=False)
    limit = far_limit(x.dtype)
    gx = jnp.where(jnp.abs(x) <= limit, gx, 0)  # the clip of far points passes no gradient
    gy = jnp.where(jnp.abs(y) <= limit, gy, 0)
    edges = tuple(per_radar[:, 4 + j] for j in range(n_edges))
    d_radars = KernelRadars(per_radar[:, :2], per_radar[:, 2], per_radar[:, 3], edges)
    return d_radars, gx, gy


def _criteria_bwd_moving(model, in_view, want, residuals, cotangents, only):
    """The reverse pass when only the positions of the radars `only` are differentiated: sweep 1
    (J_k) maps over every radar for its share of C, sweep 2 over the radars `only` alone, each
    reducing its two position columns over the points."""
    _, _, (want_t, want_d) = _needs(residuals, cotangents, want)
    radars, x, y, sums, _, _ = residuals
    m = radars.positions.shape[0]
    terms = _point_terms((want_t, want_d), residuals, cotangents)
    c, cmat, gadj, inverse, inv_det_d, ct_d = terms
    ks = jnp.asarray(only)
    ex = ey = 0
    if want_d:

        def sweep1(k, ck):
            share, ex, ey, _ = _diagonal_rows(radars, k, ck, x, y, sums, inv_det_d, model)
            return share, ex, ey

        share, ex, ey = jax.vmap(sweep1)(jnp.arange(m), ct_d)
        cmat = tuple(cj + jnp.sum(sj, 0) for cj, sj in zip(cmat, share))
        ex, ey = ex[ks], ey[ks]
    terms = (c, cmat, gadj, inverse)
    ex2, ey2 = jax.vmap(lambda k: _sum_rows(radars, k, x, y, terms, model, in_view, want_t)[:2])(ks)
    totals = jnp.stack([-jnp.sum(ex + ex2, -1), -jnp.sum(ey + ey2, -1)], -1)
    zeros = jnp.zeros(m, x.dtype)
    positions = jnp.zeros((m, 2), x.dtype).at[ks].set(totals)
    edges = tuple(zeros for _ in radars.edges)
    return KernelRadars(positions, zeros, zeros, edges), jnp.zeros_like(x), jnp.zeros_like(y)


def _criteria_bwd(model, in_view, want, moving, unroll, residuals, cotangents):
    # Where only the `moving` radars' positions are differentiated, sweep 2 maps over those alone
    # (sweep 1, for J_k, still over all: mapped, so not beyond _UNROLL_MAX radars). `unroll`
    # concerns the forward only: the general reverse pass always loops.
    del unroll
    m = residuals[0].positions.shape[0]
    cols, need_xy, (_, want_d) = _needs(residuals, cotangents, want)
    if moving is not None and cols <= {0, 1} and not need_xy and (m <= _UNROLL_MAX or not want_d):
        return _criteria_bwd_moving(model, in_view, want, residuals, cotangents, moving)
    return _criteria_bwd_loop(model, in_view, want, residuals, cotangents)


_criteria_custom.defvjp(_criteria_fwd, _criteria_bwd, symbolic_zeros=True)


def criteria_flat(
    scene: Scene,
    x,
    y,
    cover: Coverage | None = None,
    in_view: bool = False,
    *,
    trace: bool = True,
    diagonal: bool = True,
    custom: bool = True,
    radars_first: bool = False,
    moving=None,
    unroll: bool | None = None,
):
    """J² and every J_k² at flat points x, y by eq. (8), from one sweep's per-point sums.

    **Arguments:**

    - `scene`: the radars; `x`, `y`: flat arrays of points, km.
    - `cover`: coverage (None: the radars see everywhere); `in_view`: which J, as for `J`.
    - `trace`, `diagonal`: which outputs to compute (the other is None).
    - `radars_first`: J_k² shaped (M, N) instead of (N, M): the kernel's own layout, which
      XLA:CPU writes 2–3× faster than the transposed one (maps transpose on the host).
    - `custom`: True (default) differentiates by the hand-derived adjoint (two sweeps of the
      radar loop); False by plain autodiff (the reference). The custom adjoint is reverse mode
      only: `jax.jvp`/`jax.jacfwd` through it raise; `jax.grad`, `jax.vjp`, `jax.linearize`
      followed by a transpose (optimistix's BFGS), `jax.jit` and `jax.vmap` all work.
    - `moving`: None (default), or the indices of the only radars whose positions carry a
      gradient (the others' positions are constants here: `stop_gradient`). When nothing else is
      differentiated the reverse pass then sweeps those radars only, which is what siting a few
      radars among many needs.
    - `unroll`: unroll the forward's radar loop into one fused kernel (True) or loop (False);
      None (default) unrolls up to 32 radars. Unrolled J maps run several times faster; under
      `vmap` over many tiles and an optimiser's linearisation the loop compiles in half the
      time and runs faster (`optimise_sites`). The reverse pass always loops (rolled).

    **Returns:**

    (J² (N,) rad², J_k² (N, M) or (M, N) rad²), +inf where degenerate or unseen, as `trace_flat` and
    `diagonal_flat`; gradients finite where the value is, zero from infinite points.
    """
    radars, model = kernel_radars(scene, cover)
    want = (bool(trace), bool(diagonal))
    if moving is not None:
        moving = tuple(sorted({int(k) for k in moving}))
        free = np.zeros(scene.num_radars, bool)
        free[list(moving)] = True
        p = radars.positions
        radars = radars._replace(positions=jnp.where(free[:, None], p, jax.lax.stop_gradient(p)))
    if custom:
        trace, rows = _criteria_custom(radars, x, y, model, bool(in_view), want, moving, unroll)
    else:
        trace, rows = _criteria_plain(radars, x, y, model, bool(in_view), want, unroll)
    if radars_first or rows is None:
        return trace, rows
    return trace, rows.T


def flatten_points(scene: Scene, points):
    points = as_points(scene, points)
    flat = points.reshape(-1, 2)
    return points.shape[:-1], flat[:, 0], flat[:, 1]


def closed_form_covariance(
    scene: Scene, points: Float[ArrayLike, "*batch 2"], cover: Coverage | None = None
) -> Float[Array, "*batch radars radars"]:
    """Covariance P_λλ of the GLS bias estimates for balanced schedules, eq. (8).

    P_λλ(x*) = diag(σ_A,k² / n_k) + B K⁻¹ Bᵀ, with K = Σ_k (n_k / σ_r,k²) e_1k e_1kᵀ and row k of
    B equal to e_2kᵀ / r_k. Valid when all radars' mean measurement instants coincide (eq. 7).

    **Arguments:**

    - `scene`: the radars.
    - `points`: observation-zone centres x*, shape (..., 2), km.
    - `cover`: where the radars see, a `Coverage` (see `J`); None: the scene's range limits.

    **Returns:**

    P_λλ, shape `points.shape[:-1] + (M, M)`, rad². +inf everywhere at degenerate points (on a
    radar, or K singular); with coverage, row and column k of a radar that does not see the point
    are 0 but for P_kk = +inf.
    """
    batch, x, y = flatten_points(scene, points)
    cover = Coverage() if cover is None else cover
    kxx, kxy, kyy, at = _position_information(scene, x, y, cover)
    singular, det = _singular(kxx, kxy, kyy, at)
    dx = clip_far(x)[:, None] - scene.positions[:, 0]
    dy = clip_far(y)[:, None] - scene.positions[:, 1]
    r2 = dx * dx + dy * dy
    on_radar = jnp.stack([on_radar_r2(scene, k) for k in range(scene.num_radars)])
    inv_r2 = 1 / jnp.where(r2 <= on_radar, 1, r2)
    bx, by = dy * inv_r2, -dx * inv_r2  # rows of B: e_2k / r_k
    # B adj(K) Bᵀ / det K, adj(K) = [[K_yy, −K_xy], [−K_xy, K_xx]]
    kyy_, kxy_, kxx_ = (v[:, None, None] for v in (kyy, kxy, kxx))
    bxk, byk = bx[:, :, None], by[:, :, None]
    bxl, byl = bx[:, None, :], by[:, None, :]
    geometric = kyy_ * bxk * bxl - kxy_ * (bxk * byl + byk * bxl) + kxx_ * byk * byl
    cov = jnp.diag(background_variance(scene)) + geometric / det[:, None, None]
    vis = [visibility(scene, k, r2[:, k], cover, dx[:, k], dy[:, k]) for k in range(scene.num_radars)]
    if vis[0] is not None:
        vis = jnp.stack(vis, -1)
        seen = seen_by(vis)
        both = seen[:, :, None] & seen[:, None, :]
        floor = jnp.diag(background_variance(scene)) / jnp.where(seen, vis, 1)[:, :, None]
        cov = jnp.where(both, floor + geometric / det[:, None, None], 0)
        cov = jnp.where(jnp.eye(scene.num_radars, dtype=bool) & ~seen[:, :, None], jnp.inf, cov)
    cov = jnp.where(singular[:, None, None], jnp.inf, cov)
    m = scene.num_radars
    return cov.reshape(batch + (m, m))


def frozen_geometry(scene: Scene, point, seen=None):
    """r_k, e_1k, e_2k at one point (eq. 2) and the weights (D_k D_kᵀ)⁻¹ of eq. (5); and 'on a
    radar' (one of the radars in `seen`, default all).

    e_2k is e_1k turned clockwise by 90°: the direction of increasing azimuth.
    """
    d = point - scene.positions  # (M, 2)
    r2 = jnp.sum(d * d, axis=-1)
    at_radar = r2 <= jnp.stack([on_radar_r2(scene, k) for k in range(scene.num_radars)])
    if seen is not None:
        at_radar = at_radar & seen
    r = jnp.sqrt(jnp.where(at_radar, 1, r2))
    e1, e2 = line_of_sight(d, r)
    w = plot_information(e1, e2, r, scene.sigma_range, scene.sigma_azimuth)
    return r, e1, e2, w, jnp.any(at_radar)


closed_form_covariance = eqx.filter_jit(closed_form_covariance)
