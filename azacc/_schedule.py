"""Bias covariance for explicit schedules and rotating radars' scans: eqs. (5)–(6) with the track
θ = (x_0, y_0, v_x, v_y) estimated together with the biases, O(M) per point.

At a zone with frozen geometry, radar k's plots at instants t (centred) carry the information

    F_θθ = Σ_k [[S0_k W_k, S1_k W_k], [S1_k W_k, S2_k W_k]],
    F_θβ,k = [S0_k W_k C_k; S1_k W_k C_k],      F_ββ,k = S0_k C_kᵀ W_k C_k,

with S0_k, S1_k, S2_k the count and the first and second moments of its instants, C_k its 2 × q
bias columns (`_biases`). F_ββ is block-diagonal (one q × q block per radar) and the coupling
has four columns, so the Schur complement (6) is a rank-4 update of a block diagonal: P is a
Woodbury solve with a 4 × 4 inner matrix (`woodbury_solve`), and its diagonal costs O(M q²) per
point. Identifiability is decided as for balanced schedules (`_information`): +inf where
1/tr(S⁻¹) ≤ 16 qM ε, S the bias information scaled by diag(F_ββ).

For schedules satisfying eq. (7) this equals `bias_covariance`.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._covariance import Coverage, as_points, radar_loop, visibility
from ._custom_types import Array, ArrayLike, Float, Int
from ._information import (
    check_request,
    frozen_zone_geometry,
    kind_columns,
    radar_geometry,
    woodbury_radar_loop,
    woodbury_solve,
)
from ._scene import Scene
from ._sensors import check_scans


def schedule_moments(scene: Scene, times, radar):
    """Per-radar count, first and second moment (M,) of the measurement instants, centred on their
    mean (a shift of the time origin only reparametrises x_0)."""
    m = scene.num_radars
    t = times - jnp.mean(times)
    s0 = jax.ops.segment_sum(jnp.ones_like(t), radar, num_segments=m)
    s1 = jax.ops.segment_sum(t, radar, num_segments=m)
    s2 = jax.ops.segment_sum(t * t, radar, num_segments=m)
    return s0, s1, s2


def check_schedule(scene: Scene, times, radar):
    """Times and radar indices checked: shapes always; values when concrete (ValueError), else at
    run time (eqx.error_if). Returns them as arrays, times in the scene's dtype."""
    times = jnp.asarray(times)
    radar = jnp.asarray(radar)
    if times.ndim != 1 or radar.shape != times.shape:
        raise ValueError(
            f"times and radar must be 1-D arrays of equal length (one entry per measurement), "
            f"got shapes {times.shape} and {radar.shape}"
        )
    if not jnp.issubdtype(radar.dtype, jnp.integer):
        raise ValueError(f"radar must hold integer radar indices, got dtype {radar.dtype}")
    if not isinstance(radar, jax.core.Tracer):
        r = np.asarray(radar)
        bad = np.flatnonzero((r < 0) | (r >= scene.num_radars))
        if bad.size:
            raise ValueError(
                f"radar[{bad[0]}] = {r[bad[0]]} is not a radar index; allowed 0..{scene.num_radars - 1}"
            )
    if not isinstance(times, jax.core.Tracer) and not np.isfinite(np.asarray(times)).all():
        raise ValueError("times must be finite (seconds)")
    m = scene.num_radars
    radar = eqx.error_if(radar, (radar < 0) | (radar >= m), "radar indices must lie in 0..M-1")
    return times.astype(scene.dtype), radar


def scan_moments(scene: Scene, x, y, scan_period, window, phase, p_detect):
    """Expected count, first and second moment (N, M) of each radar's detection instants at flat
    points x, y (N,) km.

    Radar k sweeps clockwise with period T_k from phase φ_k: over [0, window] it scans
    N_k = ⌊window / T_k⌋ times and sees the target at t_kj = φ_k + T_k (j + a_k / 2π), a_k the
    target's azimuth from it, each time with probability P_d,k (`p_detect`, (N, M) or (M,)).
    Times are taken from the window's middle, which only reparametrises x_0 and keeps the moments
    well conditioned.
    """
    dx = x[:, None] - scene.positions[:, 0]
    dy = y[:, None] - scene.positions[:, 1]
    # double-where: arctan2's gradient is 0/0 on a radar (where everything is +inf anyway)
    at = dx * dx + dy * dy == 0
    azimuth = jnp.remainder(jnp.arctan2(jnp.where(at, 1, dx), jnp.where(at, 1, dy)), 2 * jnp.pi)
    return detection_moments(azimuth, scan_period, window, phase, p_detect)


def detection_moments(azimuth, scan_period, window, phase, p_detect):
    """(count, first, second moment) of a radar's expected detection instants for a target at
    `azimuth` (rad, clockwise from north): N = ⌊window / T⌋ scans, each seen with probability
    `p_detect`, at t_j = φ + T (j + a / 2π) − window / 2, j = 0..N−1 (see `scan_moments`)."""
    n = jnp.floor(window / scan_period)
    c = phase + scan_period * azimuth / (2 * jnp.pi) - window / 2
    t = scan_period
    s0 = p_detect * n + 0 * c
    s1 = p_detect * (n * c + t * n * (n - 1) / 2)
    s2 = p_detect * (n * c * c + c * t * n * (n - 1) + t * t * (n - 1) * n * (2 * n - 1) / 6)
    return s0, s1, s2


def schedule_blocks(scene: Scene, x, y, s0, s1, s2, kinds, velocity):
    """The blocks of eq. (5) at flat points x, y (N,) km for moments s0, s1, s2 (N, M), radar-major:
    F_ββ,k (N, M, q, q), F_βθ,k (N, M, q, 4), F_θθ (N, 4, 4) with θ = (x_0, y_0, v_x, v_y), and
    "on radar" (N, M)."""
    n = x.shape[0]
    r, e1, e2, w, _, at_radar = frozen_zone_geometry(scene, x, y)
    vel = None if velocity is None else jnp.broadcast_to(velocity, (n, 2))
    cols = kind_columns(kinds, r, e1, e2, vel)  # (N, M, 2, q)
    q = len(kinds)
    # Entry by entry (a broadcast multiply-and-sum over 2 × 2 axes runs far slower on XLA:CPU).
    c = [[cols[..., i, j] for j in range(q)] for i in range(2)]
    wm = [[w[..., i, j] for j in range(2)] for i in range(2)]
    wc = [[wm[i][0] * c[0][j] + wm[i][1] * c[1][j] for j in range(q)] for i in range(2)]  # W_k C_k
    a = jnp.stack(
        [jnp.stack([s0 * (c[0][i] * wc[0][j] + c[1][i] * wc[1][j]) for j in range(q)], -1) for i in range(q)],
        -2,
    )
    u = jnp.stack(
        [jnp.stack([s0 * wc[0][i], s0 * wc[1][i], s1 * wc[0][i], s1 * wc[1][i]], -1) for i in range(q)], -2
    )
    s = [[s0, s1], [s1, s2]]
    f = jnp.stack(
        [
            jnp.stack([jnp.sum(s[ti][tj] * wm[i][j], 1) for tj in range(2) for j in range(2)], -1)
            for ti in range(2)
            for i in range(2)
        ],
        -2,
    )
    return a, u, f, at_radar


def _solve(scene, x, y, s0, s1, s2, kinds, velocity, seen, full):
    """Variances (N, q, M) (and the covariance) for moments (N, M); `seen` None: every radar must
    measure (else +inf everywhere), else only those (at least two)."""
    a, u, f, at_radar = schedule_blocks(scene, x, y, s0, s1, s2, kinds, velocity)
    if seen is None:
        degenerate = jnp.any(at_radar, -1) | jnp.any(s0 <= 0, -1)
        seen = jnp.ones(s0.shape, bool)
    else:
        degenerate = jnp.any(at_radar & seen, -1) | (jnp.sum(seen, -1) < 2)
    return woodbury_solve(a, u, f, seen, degenerate, full=full)


def _flat(points, velocity):
    flat = points.reshape(-1, 2)
    if velocity is not None:
        velocity = jnp.broadcast_to(velocity, points.shape[:-1] + (2,)).reshape(-1, 2)
    return flat[:, 0], flat[:, 1], velocity


def bias_covariance_schedule(
    scene: Scene,
    points: Float[ArrayLike, "*batch 2"],
    times: Float[ArrayLike, " measurements"],
    radar: Int[ArrayLike, " measurements"],
    *,
    biases=("azimuth",),
    velocity=None,
) -> Float[Array, "*batch qm qm"]:
    """Covariance of the GLS bias estimates for an explicit schedule, eqs. (5)–(6).

    No balance assumption: the straight-line position and velocity are estimated with the biases
    and eliminated by the Schur complement (6), O(M) per point (module docstring). For schedules
    satisfying eq. (7) this equals `bias_covariance`.

    **Arguments:**

    - `scene`: the radars. `scene.n` is not used: the counts come from the schedule.
    - `points`: observation-zone centres x*, shape (..., 2), km.
    - `times`: measurement instants t_i, shape (N,), s.
    - `radar`: index k(i) of the radar making measurement i, shape (N,), integers in 0..M-1.
    - `biases`: the kinds estimated (as `bias_covariance`); default azimuth only.
    - `velocity`: the aircraft's velocity, km/s, (2,) or broadcastable to `points`; needed for
      "time" (its column −v), unused otherwise (the track's velocity is estimated either way).

    **Returns:**

    P, shape `points.shape[:-1] + (qM, qM)`, kind-major, in rad, km, 1, s (and their products).
    +inf everywhere at degenerate points (on a radar, a radar without measurements, or an
    unidentifiable geometry or set of kinds).
    """
    kinds, velocity = check_request(scene, biases, velocity, None)
    points = as_points(scene, points)
    times, radar = check_schedule(scene, times, radar)
    return _schedule_covariance(scene, points, times, radar, kinds, velocity)


@eqx.filter_jit
def _schedule_covariance(scene, points, times, radar, kinds, velocity):
    x, y, vel = _flat(points, velocity)
    s0, s1, s2 = (
        jnp.broadcast_to(s, (x.shape[0], scene.num_radars)) for s in schedule_moments(scene, times, radar)
    )
    _, cov = _solve(scene, x, y, s0, s1, s2, kinds, vel, None, True)
    qm = len(kinds) * scene.num_radars
    return cov.reshape(points.shape[:-1] + (qm, qm))


def bias_covariance_scans(
    scene: Scene,
    points: Float[ArrayLike, "*batch 2"],
    scan_period: Float[ArrayLike, " radars"],
    window: float,
    *,
    phase: Float[ArrayLike, " radars"] = 0.0,
    p_detect: Float[ArrayLike, " radars"] = 1.0,
    altitude=None,
    biases=("azimuth",),
    velocity=None,
) -> Float[Array, "*batch qm qm"]:
    """Bias covariance for rotating radars over an observation window: the real schedule, eq. (5)/(6).

    Radars with different scan periods and phases see the target at instants whose means differ
    (and depend on the target's azimuth), so the balance condition (7) holds only approximately;
    this evaluates eq. (5) with the actual instants, in closed form per point (no N×N work, O(M)
    per point).

    **Arguments:**

    - `scene`: the radars (`n` is not used: counts follow from the scans).
    - `points`: observation-zone centres, (..., 2) km.
    - `scan_period`: (M,) s; `window`: the observation window, s; `phase`: (M,) s, the instant
      each radar's beam points north; `p_detect`: (M,) detection probabilities (expected
      information).
    - `altitude`: the target's altitude, km, for the radar horizon (with the scene's range
      limits): only the radars that see a point measure there; the rows and columns of the
      others are +inf, and the rest is P of the radars that see it (sharp edges).
    - `biases`, `velocity`: the kinds estimated and the aircraft's velocity (km/s, for "time"),
      as `bias_covariance_schedule`.

    **Returns:**

    P, shape `points.shape[:-1] + (qM, qM)`, kind-major, library units; +inf at degenerate
    points and where fewer than two radars see the point.
    """
    kinds, velocity = check_request(scene, biases, velocity, None)
    points = as_points(scene, points)
    m = scene.num_radars
    dtype = scene.dtype
    args = [jnp.broadcast_to(jnp.asarray(v).astype(dtype), (m,)) for v in (scan_period, phase, p_detect)]
    check_scans(args[0], window, args[2])
    return scans_covariance(
        scene,
        points,
        args[0],
        jnp.asarray(window, dtype),
        args[1],
        args[2],
        Coverage(altitude),
        kinds,
        velocity,
    )


def _scan_solve(scene, points, scan_period, window, phase, p_detect, cover, kinds, velocity, full):
    x, y, vel = _flat(points, velocity)
    with_coverage = cover is not None and (scene.coverage or cover.altitude is not None)
    seen = None
    if with_coverage:
        sharp = cover._replace(transition=0.0)
        r2 = [
            (x - scene.positions[k, 0]) ** 2 + (y - scene.positions[k, 1]) ** 2
            for k in range(scene.num_radars)
        ]
        seen = jnp.stack([visibility(scene, k, r2[k], sharp) for k in range(scene.num_radars)], -1) > 0
        p_detect = jnp.where(seen, p_detect, 0)
    s0, s1, s2 = scan_moments(scene, x, y, scan_period, window, phase, p_detect)
    out = _solve(scene, x, y, s0, s1, s2, kinds, vel, seen, full)
    if full and seen is not None:
        # As ever for scans: an unseen radar's whole rows and columns are +inf.
        both = jnp.tile(seen, (1, len(kinds)))
        variances, cov = out
        out = variances, jnp.where(both[:, :, None] & both[:, None, :], cov, jnp.inf)
    return out


@eqx.filter_jit
def scans_covariance(
    scene, points, scan_period, window, phase, p_detect, cover=None, kinds=("azimuth",), velocity=None
):
    """`bias_covariance_scans` on checked arrays: P (..., qM, qM), kind-major; `cover` a `Coverage`
    (sharp edges) or None."""
    _, cov = _scan_solve(scene, points, scan_period, window, phase, p_detect, cover, kinds, velocity, True)
    qm = len(kinds) * scene.num_radars
    return cov.reshape(points.shape[:-1] + (qm, qm))


def scan_block(scene: Scene, x, y, scan_period, window, phase, p_detect, cover, kinds, velocity):
    """`block(k)` for `woodbury_radar_loop`: radar k's part of eq. (5) for its scans at flat points
    x, y (N,) km (sharp coverage), θ = (x_0, y_0, v_x, v_y)."""
    q = len(kinds)
    limit = float(np.finfo(x.dtype).max ** 0.25 / 8)
    x, y = jnp.clip(x, -limit, limit), jnp.clip(y, -limit, limit)

    def block(k):
        w, c, r2, at = radar_geometry(scene, k, x, y, kinds, velocity)
        dx, dy = x - scene.positions[k, 0], y - scene.positions[k, 1]
        # double-where: arctan2's gradient is 0/0 on the radar (where everything is +inf anyway)
        azimuth = jnp.remainder(jnp.arctan2(jnp.where(at, 1, dx), jnp.where(at, 1, dy)), 2 * jnp.pi)
        pd = p_detect[k]
        seen = jnp.ones(x.shape, bool)
        vis = visibility(scene, k, r2, cover)
        if vis is not None:
            seen = vis > 0
            pd = jnp.where(seen, pd, 0)
        s0, s1, s2 = detection_moments(azimuth, scan_period[k], window, phase[k], pd)
        wc = [[w[i][0] * c[0][j] + w[i][1] * c[1][j] for j in range(q)] for i in range(2)]
        a = [[s0 * (c[0][i] * wc[0][j] + c[1][i] * wc[1][j]) for j in range(q)] for i in range(q)]
        u = [[s0 * wc[0][i], s0 * wc[1][i], s1 * wc[0][i], s1 * wc[1][i]] for i in range(q)]
        s = [[s0, s1], [s1, s2]]
        f = [[s[ti][tj] * w[i][j] for tj in range(2) for j in range(2)] for ti in range(2) for i in range(2)]
        return a, u, f, seen, at & seen

    return block


@eqx.filter_jit
def scans_variances(
    scene, points, scan_period, window, phase, p_detect, cover=None, kinds=("azimuth",), velocity=None
):
    """The diagonal of `scans_covariance` alone, (..., qM) kind-major, O(M q²) per point in two
    fused passes over the radars (`woodbury_radar_loop`), for maps.

    **Arguments:** `scene`; `points` (..., 2) km; `scan_period` (M,) s, `window` s, `phase` (M,) s,
    `p_detect` (M,), checked as by `bias_covariance_scans`; `cover` a `Coverage` or None (sharp
    edges); `kinds` a tuple of kind names; `velocity` (2,) or (..., 2) km/s (for "time") or None.

    **Returns:** the variances (..., qM), library units squared; +inf for radars that do not see
    a point, and everywhere at degenerate points (and where fewer than two radars see it).
    """
    x, y, vel = _flat(points, velocity)
    with_coverage = cover is not None and (scene.coverage or cover.altitude is not None)
    sharp = cover._replace(transition=0.0) if with_coverage else None
    block = scan_block(scene, x, y, scan_period, window, phase, p_detect, sharp, kinds, vel)
    degenerate = jnp.zeros(x.shape, bool)
    if with_coverage:

        def count(k, total):
            r2 = (x - scene.positions[k, 0]) ** 2 + (y - scene.positions[k, 1]) ** 2
            return total + (visibility(scene, k, r2, sharp) > 0).astype(jnp.int32)

        degenerate = radar_loop(scene, count, jnp.zeros(x.shape, jnp.int32)) < 2
    variances = woodbury_radar_loop(scene, block, len(kinds), 4, None, degenerate)
    qm = len(kinds) * scene.num_radars
    return jnp.concatenate(variances).T.reshape(points.shape[:-1] + (qm,))
