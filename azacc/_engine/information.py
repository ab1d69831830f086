"""Bias information of observation zones for any set of bias kinds, pooled zones, and the
covariance with its identifiability test.

At a zone x* with frozen geometry (r_k, e_1k, e_2k, W_k = (D_k D_kᵀ)⁻¹) radar k's plots move by
C_k β, C_k the 2 × qM block of its columns (`_biases`). For balanced schedules (eq. 7) the
velocity decouples from the biases, and eliminating the zone's track position x_0 by the Schur
complement (eq. 6, `eliminate`: the one rule of `elimination`) leaves the bias information

    I(x*) = F_ββ − G F⁻¹ Gᵀ,   F_ββ = Σ_k n_k C_kᵀ W_k C_k,   G = Σ_k n_k C_kᵀ W_k,
    F = Σ_k n_k W_k + (n_ref / σ_ref²) I₂   (the reference sensor, if any).

Zones flown by separate tracks add their informations; P = (Σ_z I(x_z))⁻¹. With azimuth biases
alone and no reference this is the closed form (8), which `bias_covariance` keeps as its fast
path (tested equal).

At one zone F_ββ is block-diagonal (one q × q block per radar) and G has two columns, so P is a
Woodbury solve, O(M q²) per point (`woodbury_solve`: P = A⁻¹ + A⁻¹ G T⁻¹ Gᵀ A⁻¹ with A = F_ββ and
the 2 × 2 T = F − Gᵀ A⁻¹ G, the position information with the biases free; T = K of eq. (8) for
azimuth biases alone). `bias_covariance`, `J`, `J_k` and maps take that path; pooled zones sum
full qM × qM informations and invert them once.

Identifiability is decided on S = D I D with D = diag(F_ββ)^(-1/2), the information scaled by
what each parameter would carry if the tracks were known: unit-free, its diagonal ≤ 1. The set
counts as unidentifiable when 1 / tr(S⁻¹) — a lower bound on S's smallest eigenvalue within a
factor qM, computed without an eigendecomposition — is at most 16 qM ε (ε the dtype's machine
epsilon): below it, the computed eigenvalue is rounding noise. Then every entry of P is +inf.
Per point the Woodbury diagonal gives tr(S⁻¹) = Σ_i F_ββ,ii P_ii, so the test is the same; the
factorisations of each seen radar's scaled block and of the scaled T are tested with the same
threshold, since S is singular exactly when one of them is (`woodbury_solve`).
"""

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._custom_types import Array, ArrayLike, Float
from .biases import KINDS
from .covariance import as_points, closed_form_covariance, far_limit, on_radar_r2, radar_loop
from .coverage import Coverage, coverage_of, seen_by, visibility
from .elimination import eliminate, singular_threshold, spd_inverse, spd_inverses
from .measurement import line_of_sight, plot_information
from .requests import Registration, Solver, registration_of, select_solver
from .scene import Scene
from .sensors import Reference


def request(scene: Scene, registration, biases=None, velocity=None, reference=None):
    """(kinds, velocity in the scene's dtype or None, reference) of a call's `Registration` (or of
    the keyword arguments that build one: `registration_of`)."""
    registration = registration_of(registration, biases, velocity, reference)
    return registration.kinds, registration.velocity_in(scene.dtype), registration.reference


def stacked_blocks(block, m: int):
    """`block(k)` (a radar's part of the information, as `woodbury_blocks` takes it: lists of
    (N,) arrays) for every radar, stacked on a leading radar axis: a (M, N, q, q), u (M, N, q, p),
    f (M, N, p, p), seen and at (M, N). One program whatever M (`k` is traced)."""
    a, u, f, seen, at = jax.vmap(block)(jnp.arange(m))
    return _matrix(a), _matrix(u), _matrix(f), seen, at


def _matrix(rows):
    """A list of lists of (..., N) arrays as one array (..., N, rows, columns)."""
    return jnp.stack([jnp.stack(row, -1) for row in rows], -2)


def zone_blocks(scene: Scene, x, y, kinds, velocity, reference, cover: Coverage | None):
    """The blocks of the zone information, balanced schedules (eq. 7), per flat point, radar-major:
    a = n_k C_kᵀ W_k C_k (N, M, q, q), u = n_k C_kᵀ W_k (N, M, q, 2), F (N, 2, 2) (with the
    reference), which radars see (N, M), and whether the point is on a radar that sees it (N,):
    every radar's `zone_block`. Counts are scaled by the visibility (smooth coverage)."""
    n = x.shape[0]
    vel = None if velocity is None else jnp.broadcast_to(velocity, (n, 2))
    block = functools.partial(zone_block, kinds=kinds, transition=None if cover is None else cover.transition)
    args = (scene, clip_zone(x), clip_zone(y), vel, None if cover is None else cover.altitude)
    a, u, f, seen, at = stacked_blocks(lambda k: block(k, args), scene.num_radars)
    f = jnp.sum(f, 0)
    if reference is not None:
        f = f + reference.weight() * jnp.eye(2, dtype=f.dtype)
    return jnp.swapaxes(a, 0, 1), jnp.swapaxes(u, 0, 1), f, seen.T, jnp.any(at, 0)


# Batches of fewer points than this (an optimiser's starts, one criterion's few points) take the
# compact layout for the value too: there the program's size matters, not its speed per point.
FUSED_MIN_POINTS = 1024


@functools.partial(jax.custom_vjp, nondiff_argnums=(0, 1))
def woodbury_blocks(block, m: int, args, f_extra, degenerate):
    """The diagonal of `woodbury_solve` from each radar's part of the information: the maps' and
    criteria's kernel for every solver but the closed form and the scan-azimuth kernel.

    `block(k, args)` gives radar k's part at the flat points: its bias block a (q × q list of
    (N,) arrays), coupling u (q × p list), track information f (p × p list), which points it sees
    (N,) bool and where it sits on one of them (N,) bool; `k` may be traced, and `args` (a pytree
    of arrays) holds everything the part is differentiated in. `f_extra` (p × p list, or None)
    is added to the track information (a reference sensor); `degenerate` (N,) bool marks points
    known to be +inf.

    One arithmetic in two layouts. The value of a batch of `FUSED_MIN_POINTS` or more comes from
    two fused passes over the radars, O(1) memory per point and radar (`fused_woodbury`), which
    maps need for their throughput; smaller batches' values and every gradient come from the
    blocks stacked over the radars (`stacked_woodbury`), one compact program whose reverse pass
    compiles in seconds where the unrolled passes' took half a minute. Reverse mode only, as the
    closed form's adjoint: `jax.jvp` raises.

    **Returns:** the variances, a list of q arrays (M, N) (kind j of radar k at [j][k]).
    """
    if degenerate.size < FUSED_MIN_POINTS:
        return stacked_woodbury(functools.partial(block, args=args), m, f_extra, degenerate)
    return fused_woodbury(functools.partial(block, args=args), m, f_extra, degenerate)


def _stacked_of(block, m, degenerate):
    return lambda args, f_extra: stacked_woodbury(functools.partial(block, args=args), m, f_extra, degenerate)


def _woodbury_blocks_fwd(block, m, args, f_extra, degenerate):
    if degenerate.size < FUSED_MIN_POINTS:
        value, pullback = jax.vjp(_stacked_of(block, m, degenerate), args, f_extra)
        return value, (pullback, None)
    return woodbury_blocks(block, m, args, f_extra, degenerate), (None, (args, f_extra, degenerate))


def _woodbury_blocks_bwd(block, m, residuals, cotangents):
    pullback, inputs = residuals
    if pullback is None:  # the value came from the fused passes: differentiate the stacked layout
        args, f_extra, degenerate = inputs
        _, pullback = jax.vjp(_stacked_of(block, m, degenerate), args, f_extra)
    return (*pullback(cotangents), None)


woodbury_blocks.defvjp(_woodbury_blocks_fwd, _woodbury_blocks_bwd)


def stacked_woodbury(block, m: int, f_extra, degenerate):
    """`woodbury_blocks`' variances with `block(k)` stacked over the radars, by
    `woodbury_arrays`: one compact program whatever M (its reverse pass, and the whole of it for
    small batches)."""
    a, u, f, seen, at = stacked_blocks(block, m)
    track = jnp.sum(jnp.where(seen[..., None, None], f, 0), 0)
    if f_extra is not None:
        track = track + _matrix(f_extra)
    variances, _ = woodbury_arrays(a, u, track, seen, degenerate | jnp.any(at, 0))
    return [variances[..., j] for j in range(variances.shape[-1])]


def fused_woodbury(block, m: int, f_extra, degenerate):
    """`woodbury_blocks`' variances in two fused passes over the radars `block(k)`, O(1) memory
    per point and radar (in the manner of the closed form's loops): its value.

    The first pass accumulates F and the scaled T = F − Σ_k Ũ_kᵀ Ã_k⁻¹ Ũ_k; the second gives each
    radar's variances. Identifiability by the scaled blocks (see `woodbury_solve`): +inf where a
    seen radar's 1/tr(Ã_k⁻¹) or 1/tr(T̃⁻¹ F̃) is at most 16 qM ε. Each radar's block is made
    safe from its own test before it is inverted, and T from its, so that gradients stay finite.

    **Returns:** the variances, a list of q arrays (M, N) (kind j of radar k at [j][k]).
    """
    shapes = jax.eval_shape(block, 0)
    q, p = len(shapes[0]), len(shapes[2])
    sg = jax.lax.stop_gradient

    def scaled(k):
        a, u, f, seen, at = block(k)
        d = [jnp.where(a[i][i] > 0, a[i][i], 1) ** -0.5 for i in range(q)]
        missing = seen & ~(sum(jnp.where(a[i][i] > 0, 0, 1) for i in range(q)) == 0)
        a_s = [[jnp.where(seen, a[i][j] * d[i] * d[j], float(i == j)) for j in range(q)] for i in range(q)]
        u_s = [[jnp.where(seen, u[i][j] * d[i], 0) for j in range(p)] for i in range(q)]
        dtype = d[0].dtype
        threshold = singular_threshold(q * m, dtype)
        trial = spd_inverse([[sg(v) for v in row] for row in a_s])
        ok = ~seen | (1 / sum(trial[i][i] for i in range(q)) > threshold)
        a_s = [[jnp.where(ok, a_s[i][j], float(i == j)) for j in range(q)] for i in range(q)]
        a_inv = spd_inverse(a_s)
        z = _matmul(a_inv, u_s)
        return a_inv, z, u_s, f, d, seen, at | missing | ~ok

    def first(k, carry):
        f_acc, t_acc, bad, any_seen = carry
        _, z, u_s, f, _, seen, bad_k = scaled(k)
        utz = _matmul(_transpose(u_s), z)
        f_acc = [[f_acc[i][j] + jnp.where(seen, f[i][j], 0) for j in range(p)] for i in range(p)]
        t_acc = [[t_acc[i][j] + jnp.where(seen, utz[i][j], 0) for j in range(p)] for i in range(p)]
        return f_acc, t_acc, bad | bad_k, any_seen | seen

    shape, dtype = degenerate.shape, shapes[2][0][0].dtype

    def zeros():
        return [[jnp.zeros(shape, dtype) for _ in range(p)] for _ in range(p)]

    f0 = (
        zeros()
        if f_extra is None
        else [[jnp.broadcast_to(v, shape).astype(dtype) for v in row] for row in f_extra]
    )
    init = (f0, zeros(), degenerate, jnp.zeros(shape, bool))
    f_acc, t_acc, bad, any_seen = radar_loop(m, first, init)
    e = [jnp.where(f_acc[i][i] > 0, f_acc[i][i], 1) ** -0.5 for i in range(p)]
    f_s = [[f_acc[i][j] * e[i] * e[j] for j in range(p)] for i in range(p)]
    t_s = [[f_s[i][j] - t_acc[i][j] * e[i] * e[j] for j in range(p)] for i in range(p)]
    threshold = singular_threshold(q * m, f_s[0][0].dtype)
    trial = spd_inverse([[sg(v) for v in row] for row in t_s])
    inner_ok = 1 / sum(trial[i][j] * sg(f_s[j][i]) for i in range(p) for j in range(p)) > threshold
    bad = bad | ~inner_ok | ~any_seen
    t_s = [[jnp.where(bad, float(i == j), t_s[i][j]) for j in range(p)] for i in range(p)]
    t_inv = spd_inverse(t_s)
    t_inv = [[t_inv[i][j] * e[i] * e[j] for j in range(p)] for i in range(p)]  # T⁻¹ in D-scaled units

    def second(k):
        # Radar k's variances in D-scaled units (the diagonal of S̃⁻¹), its scales d², and 'seen'.
        a_inv, z, _, _, d, seen, _ = scaled(k)
        zt = _matmul(z, t_inv)
        scaled_var = jnp.stack([a_inv[i][i] + sum(a * b for a, b in zip(z[i], zt[i])) for i in range(q)])
        return scaled_var, jnp.stack([d[i] * d[i] for i in range(q)]), seen

    if m <= 32:
        parts = [second(k) for k in range(m)]
        scaled_var, d2 = (jnp.stack([part[i] for part in parts], 1) for i in range(2))  # (q, M, N)
        seen = jnp.stack([part[2] for part in parts])  # (M, N)
    else:
        scaled_var, d2, seen = jax.vmap(second, out_axes=(1, 1, 0))(jnp.arange(m))
    # The documented test on the whole scaled complement too (module docstring): 1/tr(S̃⁻¹), from
    # the diagonal just computed, at most 16 qM ε is +inf. The block and p × p tests above keep
    # the inverses finite; this one catches a p × p matrix that passed its own test by rounding.
    trace = jnp.sum(jnp.where(seen[None], sg(scaled_var), 0), (0, 1))
    bad = bad | ~(1 / jnp.where(trace > 0, trace, jnp.inf) > threshold)
    out = ~seen[None] | bad[None, None]
    per_radar = jnp.where(out, jnp.inf, scaled_var * d2)
    return [per_radar[j] for j in range(q)]


def zone_block(k, args, kinds, transition):
    """Radar k's part of the balanced zone information (a `block` of `woodbury_blocks`, with
    `kinds` and `transition` bound): `args` = (scene, x, y, velocity, altitude), flat points
    x, y (N,) km already clipped (`clip_zone`, once for every radar), `velocity` (N, 2) km/s or
    None; `transition` None for no coverage at all."""
    scene, x, y, velocity, altitude = args
    cover = None if transition is None else Coverage(altitude, transition)
    q = len(kinds)
    w, c, r2, at = radar_geometry(scene, k, x, y, kinds, velocity)
    counts = scene.n[k]
    seen = jnp.ones(x.shape, bool)
    vis = visibility(scene, k, r2, cover)
    if vis is not None:
        seen = seen_by(vis)
        counts = counts * jnp.where(seen, vis, 0)
    wc = [[counts * (w[i][0] * c[0][j] + w[i][1] * c[1][j]) for j in range(q)] for i in range(2)]
    a = [[c[0][i] * wc[0][j] + c[1][i] * wc[1][j] for j in range(q)] for i in range(q)]
    u = [[wc[0][i], wc[1][i]] for i in range(q)]
    f = [[counts * w[i][j] for j in range(2)] for i in range(2)]
    return a, u, f, seen, at & seen


def clip_zone(x):
    """Zone coordinates clipped where every zone is far beyond any radar: the information holds
    products of up to four ranges (r e₂ columns through G F⁻¹ Gᵀ), so at the fourth root of the
    largest float / 8 (1e76 km in float64, 2e9 km in float32)."""
    limit = far_limit(x.dtype, 4)
    return jnp.clip(x, -limit, limit)


def radar_geometry(scene: Scene, k, x, y, kinds, velocity):
    """Radar k's frozen geometry at flat (clipped) points: W_k (2 × 2 list of (N,)), the kinds'
    columns (2 × q list), r² and "on radar k" (N,)."""
    dx = x - scene.positions[k, 0]
    dy = y - scene.positions[k, 1]
    r2 = dx * dx + dy * dy
    at = r2 <= on_radar_r2(scene, k)
    r = jnp.sqrt(jnp.where(at, 1, r2))
    e1, e2 = line_of_sight(jnp.stack([dx, dy], -1), r)
    plot = plot_information(e1, e2, r, scene.sigma_range[k], scene.sigma_azimuth[k])
    w = [[plot[..., i, j] for j in range(2)] for i in range(2)]
    cols = [KINDS[kind].column(r, e1, e2, velocity) for kind in kinds]
    return w, [[col[..., i] for col in cols] for i in range(2)], r2, at


def zone_information(scene: Scene, x, y, kinds, velocity, reference, cover: Coverage | None):
    """Per flat point: the bias information I (N, qM, qM), diag(F_ββ) (N, qM), which radars see
    (N, M), and whether the point is on a radar that sees it (N,)."""
    a, u, f, seen, at = zone_blocks(scene, x, y, kinds, velocity, reference, cover)
    n, m, q, _ = a.shape
    f_bb = jnp.einsum("nmjp,mk->njmpk", a, jnp.eye(m, dtype=a.dtype)).reshape(n, q * m, q * m)
    g = jnp.swapaxes(u, 1, 2).reshape(n, q * m, 2)  # row j*M + k: (n_k W_k C_k[:, j])ᵀ
    info = eliminate(f_bb, g, f)  # x_0 eliminated (eq. 6); a zone nobody sees keeps F_ββ = 0
    scale = jnp.diagonal(f_bb, axis1=-2, axis2=-1)
    return info, scale, seen, at


def covariance_from_information(info, scale, seen, degenerate, num_radars: int):
    """P = I⁻¹ with the identifiability test of this module's docstring, batched over a leading
    axis. Radars that see nothing (`seen` (N, M) false) are left out: their variances are +inf,
    their covariances 0, and the rest is P of the radars that see. +inf everywhere where the
    rest is not identifiable or `degenerate`."""
    _n, qm = scale.shape
    q = qm // num_radars
    unseen = ~jnp.tile(seen, (1, q))  # (N, qM), kind-major like the parameters
    out = unseen[:, :, None] | unseen[:, None, :]
    eye = jnp.eye(qm, dtype=info.dtype)
    positive = scale > 0
    d = 1 / jnp.sqrt(jnp.where(positive, scale, 1))
    s = jnp.where(out, eye, info * d[:, :, None] * d[:, None, :])
    no_information = jnp.any(~unseen & ~positive, -1)

    def invert(s):
        factor = jax.scipy.linalg.cho_factor(s)
        identity = jnp.eye(qm, dtype=info.dtype)
        return jax.vmap(lambda c: jax.scipy.linalg.cho_solve((c, False), identity))(factor[0])

    # Decide first, without gradients, which points are unidentifiable; then invert again with
    # those points' matrices replaced by the identity (double-where), so that their +inf
    # carries no NaN into the gradients of the others, or into their own.
    trial = invert(jax.lax.stop_gradient(s))
    lowest = 1 / jnp.trace(trial, axis1=-2, axis2=-1)
    bad = degenerate | no_information | ~(lowest > singular_threshold(qm, info.dtype))
    bad = bad | ~jnp.all(jnp.isfinite(trial), (-2, -1)) | jnp.all(unseen, -1)
    inverse = invert(jnp.where(bad[:, None, None], eye, s))
    cov = inverse * d[:, :, None] * d[:, None, :]
    cov = jnp.where(out, jnp.where(eye > 0, jnp.inf, 0), cov)
    return jnp.where(bad[:, None, None], jnp.inf, cov)


# In the fused passes small matrices are nested lists of arrays (one array per entry, over
# points): the algebra below unrolls into elementwise work that XLA fuses. Stacked (i, j, ...)
# arrays with broadcast multiply-and-sum, or batched LAPACK calls, run an order of magnitude slower
# per point on CPU; `woodbury_arrays` takes them where a compact program matters more.


def _matmul(a, b):
    """a @ b for nested lists (i × j) @ (j × k)."""
    return [[sum(a[i][j] * b[j][k] for j in range(len(b))) for k in range(len(b[0]))] for i in range(len(a))]


def _transpose(a):
    return [list(row) for row in zip(*a)]


def woodbury_arrays(a, u, f, seen, degenerate):
    """`woodbury_solve`'s diagonal with the radars on a leading axis: `a` (M, N, q, q), `u`
    (M, N, q, p), `f` (N, p, p), `seen` (M, N) bool, `degenerate` (N,) bool. A compact program
    (the small inverses unrolled on their entries, over every radar and point at once), for
    everything but the maps' fused passes.

    **Returns:** the variances (M, N, q), and the scaled parts (Ã⁻¹ (M, N, q, q), Z = Ã⁻¹Ũ
    (M, N, q, p), T̃⁻¹ (N, p, p), D (M, N, q), the unidentifiable points (N,)) for the full
    covariance."""
    m, _, q, p = u.shape
    threshold = singular_threshold(q * m, a.dtype)
    sg = jax.lax.stop_gradient
    diag_a = jnp.diagonal(a, axis1=-2, axis2=-1)
    d = jnp.where(diag_a > 0, diag_a, 1) ** -0.5  # (M, N, q)
    no_information = jnp.any(seen & jnp.any(~(diag_a > 0), -1), 0)
    diag_f = jnp.diagonal(f, axis1=-2, axis2=-1)
    e = jnp.where(diag_f > 0, diag_f, 1) ** -0.5  # (N, p)
    eye_q, eye_p = jnp.eye(q, dtype=a.dtype), jnp.eye(p, dtype=a.dtype)
    sees = seen[..., None, None]
    a_s = jnp.where(sees, a * d[..., :, None] * d[..., None, :], eye_q)
    u_s = jnp.where(sees, u * d[..., :, None] * e[None, :, None, :], 0)
    f_s = f * e[:, :, None] * e[:, None, :]

    def parts(a_s, u_s, f_s):
        a_inv = spd_inverses(a_s)
        z = a_inv @ u_s
        t_inv = spd_inverses(f_s - jnp.sum(jnp.where(sees, jnp.swapaxes(u_s, -1, -2) @ z, 0), 0))
        diag = jnp.diagonal(a_inv, axis1=-2, axis2=-1) + jnp.sum((z @ t_inv[None]) * z, -1)
        return a_inv, z, t_inv, diag

    # Decide first, without gradients, which points are unidentifiable; then solve again with
    # those points' matrices replaced by the identity (double-where), so that their +inf carries
    # no NaN into the gradients of the others, or into their own.
    a_inv, _, t_inv, diag = parts(sg(a_s), sg(u_s), sg(f_s))
    block_ok = 1 / jnp.trace(a_inv, axis1=-2, axis2=-1) > threshold  # (M, N)
    inner_ok = 1 / jnp.sum(t_inv * jnp.swapaxes(sg(f_s), -1, -2), (-2, -1)) > threshold
    trace_ok = 1 / jnp.sum(jnp.where(seen[..., None], diag, 0), (0, 2)) > threshold
    bad = degenerate | no_information | ~jnp.all(block_ok | ~seen, 0) | ~inner_ok | ~trace_ok
    bad = bad | ~jnp.any(seen, 0)
    a_s = jnp.where(bad[None, :, None, None], eye_q, a_s)
    u_s = jnp.where(bad[None, :, None, None], 0, u_s)
    f_s = jnp.where(bad[:, None, None], eye_p, f_s)
    a_inv, z, t_inv, diag = parts(a_s, u_s, f_s)
    variances = jnp.where((~seen | bad)[..., None], jnp.inf, diag * d * d)
    return variances, (a_inv, z, t_inv, d, bad)


def woodbury_solve(a, u, f, seen, degenerate, *, full: bool = False):
    """The bias covariance P = (A − U F⁻¹ Uᵀ)⁻¹ of the information of eq. (5) with the track
    eliminated, in O(M) per point by the Woodbury identity, batched over points.

    A = F_ββ is block-diagonal, one q × q block A_k per radar; U = F_βθ couples the biases to
    the p track parameters (p = 2: the position, balanced schedules; p = 4: position and
    velocity); F = F_θθ. Then

        P = A⁻¹ + A⁻¹ U T⁻¹ Uᵀ A⁻¹,   T = F − Uᵀ A⁻¹ U   (p × p: the track information with the
                                                          biases free),

    evaluated on the scaled blocks Ã = D A D, Ũ = D U E, F̃ = E F E (D = diag(A)^(-1/2),
    E = diag(F)^(-1/2)), where every entry is at most 1 in magnitude.

    Identifiability is decided as in this module's docstring: +inf where 1/tr(S⁻¹) ≤ 16 qM ε,
    S the information scaled by diag(A); tr(S⁻¹) = Σ_i A_ii P_ii comes from the Woodbury
    diagonal. Since with X = Ã^(-1/2) Ũ F̃^(-1/2) the Schur complements I − XXᵀ and I − XᵀX share
    their eigenvalues below 1, S is singular exactly when a seen radar's own block Ã_k or the
    p × p matrix F̃^(-1/2) T̃ F̃^(-1/2) is; both are tested with the same threshold (1/tr(Ã_k⁻¹),
    1/tr(T̃⁻¹ F̃)), guarding the diagonal where a factorisation is rounding noise.

    This is the elimination of the track (eq. 6) by another algebra than `eliminate`'s, on
    purpose: forming the qM × qM information and inverting it is O(M³) per point, the Woodbury
    form O(M). The p × p matrix it inverts is T, the track with the biases free, not F_θθ, and a
    singular T means unidentifiable biases (+inf), where `eliminate` lifts an undetermined track.
    It shares the rule's equilibration by the diagonals, its threshold (`singular_threshold`)
    and its small inverses (`spd_inverses`).

    **Arguments:**

    - `a`: (N, M, q, q) the radars' bias blocks A_k = Σ C_kᵀ W_k C_k (library units⁻²).
    - `u`: (N, M, q, p) the couplings U_k.
    - `f`: (N, p, p) the track information.
    - `seen`: (N, M) bool, the radars that measure at each point: the others have +inf
      variances and zero covariances, and P is that of the radars that see.
    - `degenerate`: (N,) bool, points known to be degenerate (on a radar): +inf everywhere.
    - `full`: also return the full covariance.

    **Returns:**

    The variances (N, q, M) (kind-major), and with `full` the covariance (N, qM, qM), kind-major;
    +inf everywhere at unidentifiable points. Gradients are finite wherever the result is.
    """
    n, m, q, _ = u.shape
    variances, (a_inv, z, t_inv, d, bad) = woodbury_arrays(
        jnp.swapaxes(a, 0, 1), jnp.swapaxes(u, 0, 1), f, seen.T, degenerate
    )
    variances = jnp.transpose(variances, (1, 2, 0))  # (N, q, M)
    if not full:
        return variances
    # Blocks (k, l) of the scaled covariance: δ_kl Ã_k⁻¹ + Z_k T̃⁻¹ Z_lᵀ, kind-major.
    zt = jnp.einsum("knip,npr->knir", z, t_inv)
    cov = jnp.einsum("knir,lnjr->nikjl", zt, z)
    cov = cov + jnp.einsum("knij,kl->nikjl", a_inv, jnp.eye(m, dtype=a.dtype))
    dn = jnp.transpose(d, (1, 2, 0))  # (N, q, M)
    cov = cov * dn[:, :, :, None, None] * dn[:, None, None, :, :]
    both = seen[:, None, :, None, None] & seen[:, None, None, None, :]
    cov = jnp.where(both, cov, 0).reshape(n, q * m, q * m)
    cov = jnp.where(jnp.eye(q * m, dtype=bool) & ~jnp.tile(seen, (1, q))[:, :, None], jnp.inf, cov)
    return variances, jnp.where(bad[:, None, None], jnp.inf, cov)


def _flat_velocity(velocity, batch):
    """The velocity (2,) or one per point (*batch, 2), km/s, as (N, 2); a wrong shape is a
    `ValueError` saying which are allowed (shapes are static: checked when traced)."""
    if velocity is None:
        return None
    shape, target = tuple(jnp.shape(velocity)), tuple(batch) + (2,)
    try:
        fits = shape[-1:] == (2,) and np.broadcast_shapes(shape, target) == target
    except ValueError:
        fits = False
    if not fits:
        raise ValueError(
            f"velocity must have shape (2,) for every point or {target}, one per point, km/s; got {shape}"
        )
    return jnp.broadcast_to(velocity, batch + (2,)).reshape(-1, 2)


@eqx.filter_jit
def _general_covariance(scene, points, kinds, velocity, reference, cover):
    batch = points.shape[:-1]
    flat = points.reshape(-1, 2)
    a, u, f, seen, at = zone_blocks(
        scene, flat[:, 0], flat[:, 1], kinds, _flat_velocity(velocity, batch), reference, cover
    )
    _, cov = woodbury_solve(a, u, f, seen, at, full=True)
    qm = len(kinds) * scene.num_radars
    return cov.reshape(batch + (qm, qm))


@eqx.filter_jit
def _information(scene, points, kinds, velocity, reference, cover):
    batch = points.shape[:-1]
    flat = points.reshape(-1, 2)
    info, _, _, _ = zone_information(
        scene, flat[:, 0], flat[:, 1], kinds, _flat_velocity(velocity, batch), reference, cover
    )
    qm = len(kinds) * scene.num_radars
    return info.reshape(batch + (qm, qm))


def balanced_covariance(scene: Scene, points, registration: Registration, cover: Coverage):
    """`bias_covariance` for a balanced schedule (eq. 7): the closed form (8) for azimuth biases
    alone without a reference, else the inverse of the information of eq. (5), one column per
    (kind, radar), by the Woodbury solve (see the module docstring)."""
    if select_solver(registration) is Solver.CLOSED_FORM:
        return closed_form_covariance(scene, points, cover)
    kinds, velocity, reference = request(scene, registration)
    points = as_points(scene, points)
    return _general_covariance(scene, points, kinds, velocity, reference, cover)


def bias_information(
    scene: Scene,
    points: Float[ArrayLike, "*batch 2"],
    biases=None,
    velocity=None,
    reference: Reference | None = None,
    *,
    coverage: Coverage | None = None,
    altitude=None,
    transition: float | None = None,
    registration: Registration | None = None,
) -> Float[Array, "*batch qm qm"]:
    """The bias information I(x*) of a zone (its track eliminated), balanced schedules.

    **Arguments:** as `bias_covariance`.

    **Returns:**

    I, shape `points.shape[:-1] + (qM, qM)`, kind-major, in the inverse squares of the kinds'
    library units (1/rad², 1/km², 1, 1/s²). Informations of zones flown by separate tracks add.
    """
    kinds, velocity, reference = request(scene, registration, biases, velocity, reference)
    points = as_points(scene, points)
    return _information(
        scene, points, kinds, velocity, reference, coverage_of(coverage, altitude, transition)
    )


def pooled_covariance(
    scene: Scene,
    zones: Float[ArrayLike, "zones 2"],
    biases=None,
    velocity=None,
    reference: Reference | None = None,
    *,
    weights=None,
    coverage: Coverage | None = None,
    altitude=None,
    transition: float | None = None,
    registration: Registration | None = None,
) -> Float[Array, "qm qm"]:
    """Covariance of the bias estimates from several zones, each flown by its own track.

    The zones' informations add: P = (Σ_z w_z I(x_z))⁻¹.

    **Arguments:**

    - `scene`, `biases`, `reference`, `coverage` (or `altitude`, `transition`): as `bias_covariance`; the
      reference sensor reports over every zone.
    - `zones`: (Z, 2) km, the zones' centres.
    - `velocity`: (2,) km/s for every zone, or (Z, 2) one per zone (needed for "time").
    - `weights`: (Z,) count multipliers (a zone flown twice as long counts 2); default 1.

    **Returns:**

    P, (qM, qM), kind-major, library units. +inf everywhere where the set is not identifiable
    (see `identifiability` for why); with coverage, a radar that sees no zone has +inf
    variances and zero covariances.
    """
    kinds, velocity, reference = request(scene, registration, biases, velocity, reference)
    zones = as_points(scene, zones)
    if zones.ndim != 2:
        raise ValueError(f"zones must have shape (Z, 2) km, got {zones.shape}")
    w = jnp.ones(zones.shape[0], scene.dtype) if weights is None else jnp.asarray(weights).astype(scene.dtype)
    if w.shape != (zones.shape[0],):
        raise ValueError(f"weights must have shape ({zones.shape[0]},), one per zone, got {w.shape}")
    if not isinstance(w, jax.core.Tracer) and not bool(jnp.all(jnp.isfinite(w) & (w >= 0))):
        raise ValueError(f"weights must be finite counts ≥ 0 (a zone flown twice as long counts 2), got {w}")
    return _pooled(scene, zones, kinds, velocity, reference, coverage_of(coverage, altitude, transition), w)


@eqx.filter_jit
def _pooled(scene, zones, kinds, velocity, reference, cover, w):
    info, scale, seen, at = pooled_information(scene, zones, kinds, velocity, reference, cover, w)
    return covariance_from_information(info[None], scale[None], seen[None], at[None], scene.num_radars)[0]


def pooled_information(scene, zones, kinds, velocity, reference, cover, w):
    """Σ_z w_z I(x_z), Σ_z w_z diag F_ββ(x_z), radars seeing any zone, any zone on a radar."""
    info, scale, seen, at = zone_information(
        scene, zones[:, 0], zones[:, 1], kinds, _flat_velocity(velocity, zones.shape[:-1]), reference, cover
    )
    return (
        jnp.einsum("z,zij->ij", w, info),
        jnp.einsum("z,zi->i", w, scale),
        jnp.any(seen & (w[:, None] > 0), 0),
        jnp.any(at & (w > 0)),
    )


def kind_variances(scene: Scene, x, y, kinds, j: int, velocity, reference, cover):
    """The variances (N, M) of kind `kinds[j]` of every radar at flat points x, y (general path,
    O(M) per point by `woodbury_solve`), and the weights (N, M) that J gives them: v_k², as in the
    closed form (1 with sharp edges)."""
    n = x.shape[0]
    vel = None if velocity is None else jnp.broadcast_to(velocity, (n, 2))
    extra = None
    if reference is not None:
        extra = [[reference.weight() if i == j else 0.0 for j in range(2)] for i in range(2)]
        extra = [[jnp.asarray(v, x.dtype) for v in row] for row in extra]
    block = functools.partial(zone_block, kinds=kinds, transition=None if cover is None else cover.transition)
    args = (scene, clip_zone(x), clip_zone(y), vel, None if cover is None else cover.altitude)
    variances = woodbury_blocks(block, scene.num_radars, args, extra, jnp.zeros(n, bool))[j].T
    return variances, view_weights(scene, x, y, cover)


def view_weights(scene: Scene, x, y, cover):
    """The weights (N, M) that J over the radars in view gives each radar's variance at flat points
    x, y: v_k², the visibility squared, as the closed form weighs them (1 without coverage)."""
    vis = [
        visibility(scene, k, (x - scene.positions[k, 0]) ** 2 + (y - scene.positions[k, 1]) ** 2, cover)
        for k in range(scene.num_radars)
    ]
    if vis[0] is None:
        return jnp.ones(x.shape + (scene.num_radars,), x.dtype)
    return jnp.stack(vis, -1) ** 2
