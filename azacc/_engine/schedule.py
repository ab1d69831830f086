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

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._custom_types import Array, ArrayLike, Float, Int
from .covariance import SINGULAR_RTOL, as_points, on_radar_r2, radar_loop
from .coverage import Coverage, coverage_of, visibility
from .information import (
    clip_zone,
    radar_geometry,
    stacked_blocks,
    woodbury_blocks,
    woodbury_solve,
)
from .requests import Instants, Registration, Schedule, Solver, registration_of, schedule_of, select_solver
from .scene import Scene
from .sensors import Scans, check_scans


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
    for name, value in (("times", times), ("radar", radar)):
        if not isinstance(value, jax.core.Tracer) and not _numbers(value):
            raise ValueError(f"{name} must be a 1-D array of numbers (one per measurement), got {value!r}")
    times = jnp.asarray(times)
    radar = jnp.asarray(radar)
    if times.size == 0:
        raise ValueError("an explicit schedule needs at least one measurement (times and radar are empty)")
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
    azimuth = azimuth_of(dx, dy, dx * dx + dy * dy == 0)
    return detection_moments(azimuth, scan_period, window, phase, p_detect)


# atan(z) = z + z w P(w) / Q(w), w = z², |z| ≤ tan(π/8): Cephes' rational approximation (relative
# error ~1e-16), coefficients highest degree first (Q monic).
_ATAN_P = (
    -8.750608600031904122785e-1,
    -1.615753718733365076637e1,
    -7.500855792314704667340e1,
    -1.228866684490136173410e2,
    -6.485021904942025371773e1,
)
_ATAN_Q = (
    2.485846490142306297962e1,
    1.650270098316988542046e2,
    4.328810604912902668951e2,
    4.853903996359136964868e2,
    1.945506571482613964425e2,
)


def azimuth_of(dx, dy, at):
    """Azimuth of the offsets (dx east, dy north), rad clockwise from north in [0, 2π); 0 where
    `at` (on the radar), with finite gradients there.

    The same as `remainder(arctan2(dx, dy), 2π)` to 1 ulp of 2π (9e-16 rad in float64), 3× faster:
    XLA:CPU evaluates a float64 arctan2 by a scalar library call, ~20 ns a point on the 2-core
    machine, where this octant reduction and rational approximation (two divisions) vectorises,
    ~7 ns; at the scans' map kernels it was half of all the time.
    """
    dx, dy = jnp.where(at, 0, dx), jnp.where(at, 1, dy)  # double-where: finite gradients on the radar
    ax, ay = jnp.abs(dx), jnp.abs(dy)
    small, large = jnp.minimum(ax, ay), jnp.maximum(ax, ay)
    folded = small > 0.41421356237309504880 * large  # beyond tan(π/8): atan(s/l) = π/4 + atan((s−l)/(s+l))
    z = jnp.where(folded, small - large, small) / jnp.where(folded, small + large, large)
    w = z * z
    p = (((_ATAN_P[0] * w + _ATAN_P[1]) * w + _ATAN_P[2]) * w + _ATAN_P[3]) * w + _ATAN_P[4]
    q = ((((w + _ATAN_Q[0]) * w + _ATAN_Q[1]) * w + _ATAN_Q[2]) * w + _ATAN_Q[3]) * w + _ATAN_Q[4]
    angle = z + z * w * p / q
    angle = jnp.where(folded, angle + (np.pi / 4 + 3.061616997868382943e-17), angle)  # atan(s/l) ∈ [0, π/4]
    angle = jnp.where(ax > ay, np.pi / 2 - angle, angle)  # from the north axis, in [0, π/2]
    angle = jnp.where(dy < 0, np.pi - angle, angle)
    return jnp.where(dx < 0, 2 * np.pi - angle, angle)


def detection_spread(azimuth, scan_period, window, phase, p_detect):
    """(count S0, mean instant t̄, spread τ) of a radar's expected detections for a target at
    `azimuth` (rad, clockwise from north): N = ⌊window / T⌋ scans, each seen with probability
    `p_detect`, at t_j = φ + T (j + a / 2π) − window / 2, j = 0..N−1 (see `scan_moments`).

    S0 = P_d N, t̄ = S1 / S0 = φ + T a / 2π − window / 2 + T (N − 1) / 2 and τ = S2 − S1² / S0 =
    S0 T² (N² − 1) / 12, which does not depend on the azimuth: free of the cancellation that
    forming it from the moments would suffer."""
    n = jnp.floor(window / scan_period)
    start = phase + scan_period * azimuth / (2 * jnp.pi) - window / 2
    s0 = p_detect * n + 0 * start
    mean = start + scan_period * (n - 1) / 2
    spread = s0 * scan_period**2 * (n * n - 1) / 12
    return s0, mean, spread


def detection_moments(azimuth, scan_period, window, phase, p_detect):
    """(count, first, second moment) of a radar's expected detection instants for a target at
    `azimuth`, as `detection_spread`: S1 = S0 t̄, S2 = S0 t̄² + τ."""
    s0, mean, spread = detection_spread(azimuth, scan_period, window, phase, p_detect)
    return s0, s0 * mean, s0 * mean * mean + spread


def moments_block(w, c, s0, s1, s2):
    """One radar's part of eq. (5) for detection moments s0, s1, s2 (N,) at its frozen geometry
    (`radar_geometry`: W 2 × 2, the kinds' columns 2 × q, lists of (N,)), θ = (x_0, y_0, v_x, v_y):
    F_ββ (q × q), F_βθ (q × 4) and F_θθ (4 × 4), lists of (N,)."""
    q = len(c[0])
    wc = [[w[i][0] * c[0][j] + w[i][1] * c[1][j] for j in range(q)] for i in range(2)]  # W_k C_k
    a = [[s0 * (c[0][i] * wc[0][j] + c[1][i] * wc[1][j]) for j in range(q)] for i in range(q)]
    u = [[s0 * wc[0][i], s0 * wc[1][i], s1 * wc[0][i], s1 * wc[1][i]] for i in range(q)]
    s = [[s0, s1], [s1, s2]]
    f = [[s[ti][tj] * w[i][j] for tj in range(2) for j in range(2)] for ti in range(2) for i in range(2)]
    return a, u, f


def schedule_blocks(scene: Scene, x, y, s0, s1, s2, kinds, velocity):
    """The blocks of eq. (5) at flat points x, y (N,) km for moments s0, s1, s2 (N, M), radar-major:
    F_ββ,k (N, M, q, q), F_βθ,k (N, M, q, 4), F_θθ (N, 4, 4) with θ = (x_0, y_0, v_x, v_y), and
    "on radar" (N, M): every radar's `moments_block`."""
    n = x.shape[0]
    vel = None if velocity is None else jnp.broadcast_to(velocity, (n, 2))
    x, y = clip_zone(x), clip_zone(y)
    moments = jnp.stack([s0, s1, s2], 1)  # (N, 3, M)

    def block(k):
        w, c, _, at = radar_geometry(scene, k, x, y, kinds, vel)
        m = moments[..., k]
        return *moments_block(w, c, m[:, 0], m[:, 1], m[:, 2]), at, at

    a, u, f, at, _ = stacked_blocks(block, scene.num_radars)
    return jnp.swapaxes(a, 0, 1), jnp.swapaxes(u, 0, 1), jnp.sum(f, 0), at.T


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
    biases=None,
    velocity=None,
    registration: Registration | None = None,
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
    - `registration`: a `Registration` holding `biases` and `velocity` instead (no reference
      sensor: explicit schedules are the radars' own).

    **Returns:**

    P, shape `points.shape[:-1] + (qM, qM)`, kind-major, in rad, km, 1, s (and their products).
    +inf everywhere at degenerate points (on a radar, a radar without measurements, or an
    unidentifiable geometry or set of kinds).
    """
    kinds, velocity = _schedule_request(scene, registration, biases, velocity, Instants(times, radar))
    points = as_points(scene, points)
    times, radar = check_schedule(scene, times, radar)
    return _schedule_covariance(scene, points, times, radar, kinds, velocity)


def _schedule_request(scene: Scene, registration, biases, velocity, schedule):
    """(kinds, velocity) of a real-schedule call: its `Registration`, refused with a reference."""
    registration = registration_of(registration, biases, velocity)
    select_solver(registration, schedule)  # refuses what real schedules cannot answer
    return registration.kinds, registration.velocity_in(scene.dtype)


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
    coverage: Coverage | None = None,
    altitude=None,
    biases=None,
    velocity=None,
    registration: Registration | None = None,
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
    - `coverage`: where the radars see, a `Coverage` with sharp edges (transition 0); or
      `altitude`, the target's altitude, km, for the radar horizon (with the scene's range
      limits): only the radars that see a point measure there; the rows and columns of the
      others are +inf, and the rest is P of the radars that see it.
    - `biases`, `velocity`: the kinds estimated and the aircraft's velocity (km/s, for "time"),
      as `bias_covariance_schedule`; or a `registration` holding them.

    **Returns:**

    P, shape `points.shape[:-1] + (qM, qM)`, kind-major, library units; +inf at degenerate
    points and where fewer than two radars see the point.
    """
    kinds, velocity = _schedule_request(scene, registration, biases, velocity, Scans(scan_period, window))
    cover = sharp_coverage(coverage_of(coverage, altitude))
    points = as_points(scene, points)
    period, window, phase, p_detect = scan_arrays(scene, Scans(scan_period, window, phase, p_detect))
    return scans_covariance(scene, points, period, window, phase, p_detect, cover, kinds, velocity)


def scan_arrays(scene: Scene, scans: Scans) -> Scans:
    """The model's `scans` as (M,) arrays of the scene's dtype and its window, checked: each
    setting numbers, one value or one per radar; the window a number of seconds (`check_scans`
    for the values). A `ValueError` names the setting and what is allowed."""
    m = scene.num_radars
    arrays = []
    for name in ("scan_period", "phase", "p_detect"):
        value = getattr(scans, name)
        if not isinstance(value, jax.core.Tracer) and not _numbers(value):
            raise ValueError(
                f"Scans: {name} must be numbers, one value or {m} (one per radar); got {value!r}"
            )
        shape = jnp.shape(value) if isinstance(value, jax.Array) else np.shape(value)
        if shape not in ((), (1,), (m,)):
            raise ValueError(
                f"Scans: {name} must be one value or {m} values (one per radar), got shape {shape}"
            )
        arrays.append(jnp.broadcast_to(jnp.asarray(value).astype(scene.dtype), (m,)))
    window = scans.window
    if not isinstance(window, jax.core.Tracer) and not (_numbers(window) and np.ndim(window) == 0):
        raise ValueError(f"Scans: window must be one number of seconds > 0, got {window!r}")
    check_scans(arrays[0], window, arrays[2], arrays[1], scene.names)
    return Scans(arrays[0], jnp.asarray(window, scene.dtype), arrays[1], arrays[2])


def _numbers(value) -> bool:
    """Integers or floats (a number, a sequence of them, an array), not text nor flags."""
    if isinstance(value, (str, bytes, bool)) or value is None:
        return False
    try:
        return np.asarray(value).dtype.kind in "iuf"
    except (TypeError, ValueError):
        return False


def checked_schedule(scene: Scene, registration: Registration, cover: Coverage, schedule) -> Schedule:
    """The schedule of a question (`schedule_of`), checked against the scene, the registration
    and the coverage before any work: what `select_solver` refuses; a `Scans` as (M,) arrays
    (`scan_arrays`) with sharp coverage; `Instants` checked (`check_schedule`), without coverage
    (the schedule says which radar measures when)."""
    schedule = schedule_of(schedule)
    select_solver(registration, schedule)
    if isinstance(schedule, Scans):
        sharp_coverage(cover)
        return scan_arrays(scene, schedule)
    if isinstance(schedule, Instants):
        if cover != Coverage():
            raise ValueError(
                "an explicit schedule (Instants) says which radar measures when: it takes no coverage"
            )
        return Instants(*check_schedule(scene, *schedule))
    return schedule


def sharp_coverage(cover: Coverage) -> Coverage:
    """`cover`, checked to have sharp edges: a real schedule's radars see a point or do not."""
    if cover.smooth:
        raise ValueError(
            "real-schedule accuracy (scans) takes sharp coverage edges only: transition must be 0"
        )
    return cover


def _scan_solve(scene, points, scan_period, window, phase, p_detect, cover, kinds, velocity, full):
    x, y, vel = _flat(points, velocity)
    with_coverage = cover is not None and (scene.coverage or cover.altitude is not None)
    seen = None
    if with_coverage:
        sharp = cover.sharp()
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


def _sight(scene: Scene, k, r2, p_detect, cover):
    """Where radar k sees the points at squared ranges r2 (sharp `cover`, or None: everywhere) and
    its detection probability there (0 where it does not see)."""
    vis = visibility(scene, k, r2, cover)
    if vis is None:
        return jnp.ones(r2.shape, bool), p_detect[k]
    seen = vis > 0
    return seen, jnp.where(seen, p_detect[k], 0)


def scan_block(k, args, kinds, transition):
    """Radar k's part of eq. (5) for its scans (a `block` of `woodbury_blocks`, with `kinds` and
    `transition` bound: 0 for sharp coverage, None for none), θ = (x_0, y_0, v_x, v_y): `args` =
    (scene, x, y, scan_period, window, phase, p_detect, velocity, altitude), flat points x, y (N,)
    km already clipped (`clip_zone`), `velocity` (N, 2) km/s or None."""
    scene, x, y, scan_period, window, phase, p_detect, velocity, altitude = args
    cover = None if transition is None else Coverage(altitude, transition)
    w, c, r2, at = radar_geometry(scene, k, x, y, kinds, velocity)
    dx, dy = x - scene.positions[k, 0], y - scene.positions[k, 1]
    seen, pd = _sight(scene, k, r2, p_detect, cover)
    s0, s1, s2 = detection_moments(azimuth_of(dx, dy, at), scan_period[k], window, phase[k], pd)
    a, u, f = moments_block(w, c, s0, s1, s2)
    return a, u, f, seen, at & seen


def scan_azimuth_variances(scene: Scene, x, y, scan_period, window, phase, p_detect, cover, degenerate):
    """Azimuth biases alone: the variances of eq. (6) for rotating radars' scans, (M, N), in two
    passes over the radars and a 4 × 4 solve per point: the closed form (8) with the track.

    For the azimuth column C_k = r e₂ the pieces of `woodbury_blocks` reduce to F_ββ,k =
    S0_k / σ_A,k² and Z_k = F_ββ,k⁻¹ F_βθ,k = (b_k, t̄_k b_k): b_k = e₂ / r, the bias's footprint
    of eq. (8), at the mean instant t̄_k (`detection_spread`); the track's information with the
    biases eliminated is

        T = Σ_k S0_k (1, t̄_k)(1, t̄_k)ᵀ ⊗ W_r,k + [[0, 0], [0, τ_k W_k]],

    W_r = e₁e₁ᵀ / σ_r² the range part of W = W_r + W_A, W_A = e₂e₂ᵀ / (r σ_A)²: each radar's
    azimuth bias absorbs its azimuth information but for its spread in time τ_k. So P_kk =
    σ_A,k² / S0_k + Z_kᵀ T⁻¹ Z_k, with T⁻¹ by 2 × 2 blocks. Identifiability as documented (module
    docstring): tr(S̃⁻¹) = Σ_k F_ββ,k P_kk over the radars that see the point; T's blocks are made
    safe where they are singular, so that gradients stay finite. `cover`: sharp coverage or None;
    `degenerate` (N,) bool: points known to be +inf.
    """
    x, y = clip_zone(x), clip_zone(y)
    counts = p_detect * jnp.floor(window / scan_period)  # S0 of the radars that see

    def geometry(k):
        dx, dy = x - scene.positions[k, 0], y - scene.positions[k, 1]
        r2 = dx * dx + dy * dy
        at = r2 <= on_radar_r2(scene, k)
        seen, pd = _sight(scene, k, r2, p_detect, cover)
        s0, mean, spread = detection_spread(azimuth_of(dx, dy, at), scan_period[k], window, phase[k], pd)
        return dx, dy, 1 / jnp.where(at, 1, r2), at & seen, seen, s0, mean, spread

    def first(k, carry):
        t, bad = carry
        dx, dy, inv_r2, at, seen, s0, mean, spread = geometry(k)
        e1 = (dx * dx * inv_r2, dx * dy * inv_r2, dy * dy * inv_r2)  # e₁e₁ᵀ: xx, xy, yy
        e2 = (e1[2], -e1[1], e1[0])  # e₂e₂ᵀ
        inv_range, inv_azimuth = 1 / scene.sigma_range[k] ** 2, inv_r2 / scene.sigma_azimuth[k] ** 2
        wr = s0 * inv_range
        w = (wr, wr * mean, wr * mean * mean + spread * inv_range)
        t = tuple(
            tuple(t[j][i] + w[j] * e1[i] + (spread * inv_azimuth * e2[i] if j == 2 else 0) for i in range(3))
            for j in range(3)
        )
        return t, bad | at | (seen & ~(s0 > 0))

    zero = jnp.zeros_like(x)
    # A rolled loop (two radars a step) for every M: XLA:CPU recomputes the shared work of an
    # unrolled sweep in each of the nine sums' fusions, which grows faster than M (1.6× slower at
    # M = 8, 5× at M = 16, 13× at M = 32 than this loop).
    t, bad = jax.lax.fori_loop(0, scene.num_radars, first, (((zero,) * 3,) * 3, degenerate), unroll=2)
    # T = [[A, B], [B, D]] by blocks (each 2 × 2, symmetric): T⁻¹ from A⁻¹, H = A⁻¹ B and the
    # Schur complement S = D − B H, so that Zᵀ T⁻¹ Z = bᵀ A⁻¹ b + vᵀ S⁻¹ v with v = t̄ b − Hᵀ b.
    a, b, d = t
    a_inv, bad_a = _inverse2(a)
    h = _product2(_full(a_inv), _full(b))
    bh = _product2(_full(b), h)
    s_inv, bad_s = _inverse2((d[0] - bh[0][0], d[1] - bh[0][1], d[2] - bh[1][1]))
    bad = bad | bad_a | bad_s

    def variance(k):
        dx, dy, inv_r2, _, seen, s0, mean, _ = geometry(k)
        bx, by = dy * inv_r2, -dx * inv_r2  # e₂ / r
        vx = mean * bx - (h[0][0] * bx + h[1][0] * by)
        vy = mean * by - (h[0][1] * bx + h[1][1] * by)
        floor = scene.sigma_azimuth[k] ** 2 / jnp.where(s0 > 0, s0, 1)
        return jnp.where(seen, floor + _quadratic(a_inv, bx, by) + _quadratic(s_inv, vx, vy), jnp.inf)

    # Mapped over the radars, not an unrolled stack (as the closed form's J_k rows).
    rows = jax.vmap(variance)(jnp.arange(scene.num_radars))
    scale = counts / scene.sigma_azimuth**2  # F_ββ,k where radar k sees
    # A matrix-vector product: on XLA:CPU 3-5× faster than the same sum as a reduction over radars.
    trace = jnp.dot(scale, jnp.where(jnp.isfinite(rows), jax.lax.stop_gradient(rows), 0))
    threshold = SINGULAR_RTOL * scene.num_radars * jnp.finfo(x.dtype).eps
    bad = bad | ~(1 / jnp.where(trace > 0, trace, jnp.inf) > threshold)
    return jnp.where(bad, jnp.inf, rows)


def _full(a):
    """The symmetric 2 × 2 matrix a = (xx, xy, yy) as a nested list."""
    return [[a[0], a[1]], [a[1], a[2]]]


def _inverse2(a):
    """(Inverse, singular) of the symmetric 2 × 2 matrix a = (xx, xy, yy) of per-point arrays;
    singular where det ≤ 16 ε tr², where the inverse is made finite (identity)."""
    det = a[0] * a[2] - a[1] * a[1]
    singular = ~(det > SINGULAR_RTOL * jnp.finfo(det.dtype).eps * (a[0] + a[2]) ** 2)
    inv_det = 1 / jnp.where(singular, 1, det)
    return tuple(
        jnp.where(singular, float(i != 1), v * inv_det) for i, v in enumerate((a[2], -a[1], a[0]))
    ), singular


def _product2(a, b):
    """The product of 2 × 2 matrices as nested lists."""
    return [[a[i][0] * b[0][j] + a[i][1] * b[1][j] for j in range(2)] for i in range(2)]


def _quadratic(a, u, v):
    """(u, v) a (u, v)ᵀ for the symmetric 2 × 2 matrix a = (xx, xy, yy)."""
    return a[0] * u * u + 2 * a[1] * u * v + a[2] * v * v


@eqx.filter_jit
def scans_variances(scene, points, scan_period, window, phase, p_detect, cover=None, registration=None):
    """The diagonal of `scans_covariance` alone, (..., qM) kind-major, O(M q²) per point in two
    fused passes over the radars, for maps: `scan_azimuth_variances` for azimuth biases alone,
    `woodbury_blocks` for other kinds.

    **Arguments:** `scene`; `points` (..., 2) km; `scan_period` (M,) s, `window` s, `phase` (M,) s,
    `p_detect` (M,), checked as by `bias_covariance_scans`; `cover` a `Coverage` or None (sharp
    edges); `registration` a `Registration` (default azimuth biases alone): its velocity (2,) or
    (..., 2) km/s.

    **Returns:** the variances (..., qM), library units squared; +inf for radars that do not see
    a point, and everywhere at degenerate points (and where fewer than two radars see it).
    """
    registration = Registration() if registration is None else registration
    solver = select_solver(registration, Scans(scan_period, window, phase, p_detect))
    kinds = registration.kinds
    x, y, vel = _flat(points, registration.velocity_in(scene.dtype))
    with_coverage = cover is not None and (scene.coverage or cover.altitude is not None)
    sharp = cover.sharp() if with_coverage else None
    degenerate = jnp.zeros(x.shape, bool)
    if with_coverage:

        def count(k, total):
            r2 = (x - scene.positions[k, 0]) ** 2 + (y - scene.positions[k, 1]) ** 2
            return total + (visibility(scene, k, r2, sharp) > 0).astype(jnp.int32)

        degenerate = radar_loop(scene, count, jnp.zeros(x.shape, jnp.int32)) < 2
    if solver is Solver.SCAN_AZIMUTH:
        rows = scan_azimuth_variances(scene, x, y, scan_period, window, phase, p_detect, sharp, degenerate)
    else:
        block = functools.partial(scan_block, kinds=kinds, transition=None if sharp is None else 0.0)
        args = (
            scene,
            clip_zone(x),
            clip_zone(y),
            scan_period,
            window,
            phase,
            p_detect,
            vel,
            None if sharp is None else sharp.altitude,
        )
        rows = jnp.concatenate(woodbury_blocks(block, scene.num_radars, args, None, degenerate))
    qm = len(kinds) * scene.num_radars
    return rows.T.reshape(points.shape[:-1] + (qm,))
