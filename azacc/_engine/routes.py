"""The bias information gathered along a flown path: straight legs, each its own track.

A zone (`_information`) freezes the geometry at one point. A calibration aircraft flies legs of
tens to hundreds of km, and along a leg the geometry changes: the exact information of the leg
is eq. (5) with the per-plot geometry,

    F = Σ_i [H_i | C_k(i)(x_i)]ᵀ W_k(i)(x_i) [H_i | C_k(i)(x_i)],     H_i = [I₂, t_i I₂],

over the plots of every radar, the track θ = (x_0, v) of the leg then eliminated by the Schur
complement (eq. 6, `eliminate`): I = F_ββ − F_βθ F_θθ⁻¹ F_θβ. Radar k measures at a rate
ρ_k = P_d,k / T_k plots/s while it sees the aircraft, so the sum becomes ∫ ρ_k v_k(t) (…) dt over
the leg.

The integral is taken per radar, over the part of the leg that radar sees: the coverage model
cuts the leg where the radar's sharp visibility changes (`line_pieces`; for the annulus, where the
circles r = min_range and r = min(max_range, horizon) cross the leg's line, in closed form) and
says which pieces it sees; the leg is also split at s_ca, the point of closest approach (s the
distance along the leg, c the signed distance of the line from the radar). On each piece the integrand is smooth but, for a radar close to the line, peaked (the
cross-range weight falls as 1/r²): the substitution s = s_ca + b sinh u (b = |c|, r = b cosh u)
flattens it, and Gauss–Legendre in u then converges exponentially (16 nodes per piece reach
rounding on realistic legs; the tests check this against a plot-by-plot sum). Per radar the
accumulation needs only a few small moments (q × q, 2 × q and 2 × 2 blocks, weighted by 1, t,
t²), so the work is O(M · nodes) per leg.

Time is measured from the leg's middle (a reparametrisation of x_0 that leaves the bias block
unchanged and keeps F_θθ well conditioned). The "time" kind's column is −v with the leg's own
velocity. Legs of a path are flown by separate tracks (the aircraft turns between legs), so
their informations add.
"""

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._custom_types import Array, ArrayLike, Float
from .._limits import check_count
from .biases import KINDS
from .covariance import on_radar_r2
from .coverage import Coverage, coverage_of, line_pieces, line_through
from .elimination import eliminate
from .information import covariance_from_information
from .measurement import line_of_sight, plot_information
from .requests import Registration, flown_registration
from .scene import Scene
from .sensors import Reference

# Closest-approach distance below which the sinh substitution uses this floor (km): a leg that
# passes within a metre of a radar without a blind zone is still integrated, less exactly.
_CLOSEST_FLOOR_KM = 1e-3
DEFAULT_NODES = 16


class LegInformation(NamedTuple):
    """The information of each leg of a path, its track eliminated.

    - `info`: (L, qM, qM) bias information per leg, kind-major, in the inverse squares of the
      kinds' library units (1/rad², 1/km², 1, 1/s²).
    - `scale`: (L, qM) the diagonal of F_ββ, the information each parameter would carry with the
      track known (for the identifiability test of `_information`).
    - `seen`: (L, M) whether radar k sees some stretch of the leg.
    """

    info: Array
    scale: Array
    seen: Array


# No route on the Earth runs farther from a tangent plane's origin than its circumference; beyond
# it a waypoint is a unit slip (m for km), and the leg integrals would overflow to NaN.
MAX_WAYPOINT_KM = 40_000.0


def scan_rates(scans, num_radars: int | None = None) -> np.ndarray:
    """Plot rates ρ_k = P_d,k / T_k (plots/s) of rotating radars.

    **Arguments:**

    - `scans`: a `Scans` (scan periods s, detection probabilities), e.g. `Scenario.sensors`.
    - `num_radars`: M, to broadcast scalar settings (default: the length of the periods).

    **Returns:**

    (M,) float64 NumPy array, plots/s.
    """
    m = num_radars if num_radars is not None else np.size(scans.scan_period)
    per = scans.per_radar(m)
    return np.asarray(per.p_detect, float) / np.asarray(per.scan_period, float)


def _flown_altitude(coverage, altitude):
    """The aircraft's altitude km (or None) of a leg's `coverage` (sharp) or `altitude`, checked."""
    if coverage is not None:
        coverage = coverage_of(coverage, altitude)
        if coverage.smooth:
            raise ValueError(
                "flown legs integrate between the coverage's sharp edges: its transition must be 0"
            )
        altitude = coverage.altitude
    if altitude is not None:
        if not isinstance(altitude, jax.core.Tracer) and not (np.isfinite(altitude) and altitude >= 0):
            raise ValueError(
                f"altitude must be finite and ≥ 0 km (the flight level's height), got {altitude}"
            )
    return altitude


def _checked(
    scene: Scene,
    waypoints,
    speed,
    rates,
    biases,
    reference,
    altitude,
    nodes,
    legs=None,
    registration=None,
    coverage=None,
):
    registration = flown_registration(registration, biases, reference)
    kinds, reference = registration.kinds, registration.reference
    dtype = scene.dtype
    waypoints = jnp.asarray(waypoints).astype(dtype)
    if waypoints.ndim != 2 or waypoints.shape[-1] != 2 or waypoints.shape[0] < 2:
        raise ValueError(
            f"waypoints must have shape (W, 2) with W ≥ 2 (x, y in km, in flying order), got {waypoints.shape}"
        )
    legs = waypoints.shape[0] - 1 if legs is None else legs
    speed = jnp.asarray(speed).astype(dtype)
    if speed.ndim > 1 or (speed.ndim == 1 and speed.shape[0] not in (1, legs)):
        raise ValueError(f"speed must be a scalar or ({legs},), one per leg, km/s; got shape {speed.shape}")
    speed = jnp.broadcast_to(speed, (legs,))
    rates = jnp.asarray(rates).astype(dtype)
    m = scene.num_radars
    if rates.ndim > 1 or (rates.ndim == 1 and rates.shape[0] != m):
        raise ValueError(f"rates must be a scalar or ({m},), one per radar, plots/s; got shape {rates.shape}")
    rates = jnp.broadcast_to(rates, (m,))
    for what, value, rule, ok in (
        (
            "waypoints",
            waypoints,
            f"finite, within {MAX_WAYPOINT_KM:,g} km of the plane's origin (the Earth's circumference)",
            lambda v: np.all(np.abs(v) <= MAX_WAYPOINT_KM),
        ),
        ("speed", speed, "finite and > 0 km/s", lambda v: np.all(np.isfinite(v) & (v > 0))),
        ("rates", rates, "finite and ≥ 0 plots/s", lambda v: np.all(np.isfinite(v) & (v >= 0))),
    ):
        if not isinstance(value, jax.core.Tracer) and not ok(np.asarray(value)):
            raise ValueError(f"{what} must be {rule}, got {np.asarray(value).tolist()}")
    if reference is not None:  # checked by the Registration: its numbers as floats
        reference = Reference.checked(*reference)
    altitude = _flown_altitude(coverage, altitude)
    # An array, not a Python float (which `eqx.filter_jit` would hold static): one compiled
    # program of the legs for every flight level.
    altitude = None if altitude is None else jnp.asarray(altitude).astype(dtype)
    return waypoints, speed, rates, kinds, reference, altitude, check_count(nodes, "nodes")


def _leg_blocks(scene: Scene, start, end, speed, rates, kinds, reference, altitude, nodes: int):
    """One leg's bias information (qM, qM), diag F_ββ (qM,), and which radars see it (M,)."""
    dtype = scene.dtype
    m, q = scene.num_radars, len(kinds)
    line = line_through(scene, start, end)
    offset, along, length, s_ca = line.offset, line.along, line.length, line.closest
    b = jnp.maximum(jnp.abs(line.across), _CLOSEST_FLOOR_KM)

    # (M, P) pieces, visibility constant on each (the annulus: P = 6), split at s_ca too.
    s0, s1, vis = line_pieces(Coverage(altitude).sight(scene), line, (jnp.clip(s_ca, 0, length),))

    x_gl, w_gl = np.polynomial.legendre.leggauss(nodes)
    x_gl, w_gl = jnp.asarray(x_gl, dtype), jnp.asarray(w_gl, dtype)
    u0 = jnp.arcsinh((s0 - s_ca[:, None]) / b[:, None])
    u1 = jnp.arcsinh((s1 - s_ca[:, None]) / b[:, None])
    half = (u1 - u0) / 2
    u = ((u0 + u1) / 2)[..., None] + half[..., None] * x_gl  # (M, 6, n)
    s = s_ca[:, None, None] + b[:, None, None] * jnp.sinh(u)
    ds = b[:, None, None] * jnp.cosh(u) * half[..., None] * w_gl  # km per node

    safe_speed = speed
    t = (s - length / 2) / safe_speed  # s, from the leg's middle
    weight = jnp.where(vis[..., None], ds, 0) * (rates / safe_speed)[:, None, None]  # plots per node

    d = offset[:, None, None, :] + s[..., None] * along  # (M, 6, n, 2) from radar k to the node
    r2 = jnp.sum(d * d, -1)
    on = jnp.stack([on_radar_r2(scene, k) for k in range(m)])[:, None, None]
    at_radar = r2 <= on
    weight = jnp.where(at_radar, 0, weight)
    r = jnp.sqrt(jnp.where(at_radar, 1, r2))
    e1, e2 = line_of_sight(d, r)
    w = plot_information(e1, e2, r, scene.sigma_range[:, None, None], scene.sigma_azimuth[:, None, None])
    velocity = jnp.broadcast_to(along * speed, e1.shape)
    cols = jnp.stack([KINDS[kind].column(r, e1, e2, velocity) for kind in kinds], -1)  # (M, 6, n, 2, q)
    wc = jnp.einsum("mpnab,mpnbq->mpnaq", w, cols)

    moment = lambda f, x: jnp.einsum("mpn,mpn...->m...", f, x)  # noqa: E731
    a_kk = moment(weight, jnp.einsum("mpnaq,mpnar->mpnqr", cols, wc))  # (M, q, q)
    g0, g1 = moment(weight, wc), moment(weight * t, wc)  # (M, 2, q)
    w0, w1, w2 = (jnp.sum(moment(weight * t**j, w), 0) for j in range(3))  # (2, 2) each

    f_tt = jnp.block([[w0, w1], [w1, w2]])
    if reference is not None:
        duration = length / speed
        rate = reference.weight()  # n read as reports/s: n / σ² per second of flight
        eye = jnp.eye(2, dtype=dtype)
        f_tt = f_tt + rate * jnp.block([[duration * eye, 0 * eye], [0 * eye, duration**3 / 12 * eye]])
    f_bb = jnp.einsum("mjl,mk->jmlk", a_kk, jnp.eye(m, dtype=dtype)).reshape(q * m, q * m)
    f_tb = jnp.transpose(jnp.concatenate([g0, g1], 1), (1, 2, 0)).reshape(4, q * m)  # kind-major

    # θ = (x_0, v) eliminated (eq. 6) by the one rule of `eliminate` (F_θθ's entries span t⁰ … t²:
    # it equilibrates them); a leg no radar sees has F_θθ = 0 and F_θβ = 0, and its information is 0.
    info = eliminate(f_bb, f_tb.T, f_tt)
    seen = jnp.sum(jnp.where(vis, s1 - s0, 0), -1) > 0
    seen = seen & (rates > 0)
    return info, jnp.diagonal(f_bb), seen


@eqx.filter_jit
def _legs(scene, starts, ends, speed, rates, kinds, reference, altitude, nodes):
    def one(start, end, v):
        return _leg_blocks(scene, start, end, v, rates, kinds, reference, altitude, nodes)

    return LegInformation(*jax.vmap(one)(starts, ends, speed))


def segments_information(
    scene: Scene,
    starts: Float[ArrayLike, "legs 2"],
    ends: Float[ArrayLike, "legs 2"],
    speed,
    rates,
    biases=None,
    reference: Reference | None = None,
    altitude=None,
    nodes: int = DEFAULT_NODES,
    *,
    coverage: Coverage | None = None,
    registration: Registration | None = None,
) -> LegInformation:
    """The information of separate straight legs (not joined into one path), each its own track.

    **Arguments:** `starts`, `ends`: (L, 2) km, the legs' ends; `speed`: km/s, a scalar or (L,);
    the others as `leg_information`.

    **Returns:**

    A `LegInformation` with L legs.
    """
    starts, ends = jnp.asarray(starts), jnp.asarray(ends)
    if starts.ndim != 2 or starts.shape != ends.shape or starts.shape[-1] != 2:
        raise ValueError(
            f"starts and ends must both have shape (L, 2) km, got {starts.shape} and {ends.shape}"
        )
    both = jnp.concatenate([starts, ends])
    both, speed, rates, kinds, reference, altitude, nodes = _checked(
        scene, both, speed, rates, biases, reference, altitude, nodes, starts.shape[0], registration, coverage
    )
    n = starts.shape[0]
    return _legs(scene, both[:n], both[n:], speed, rates, kinds, reference, altitude, nodes)


def per_leg_information(
    scene: Scene,
    waypoints: Float[ArrayLike, "waypoints 2"],
    speed,
    rates,
    biases=None,
    reference: Reference | None = None,
    altitude=None,
    nodes: int = DEFAULT_NODES,
    *,
    coverage: Coverage | None = None,
    registration: Registration | None = None,
) -> LegInformation:
    """The bias information of every leg of a polyline, each leg its own track.

    **Arguments:** as `path_information`.

    **Returns:**

    A `LegInformation`: `info` (L, qM, qM), `scale` (L, qM), `seen` (L, M), L = W − 1 legs.
    """
    args = _checked(
        scene, waypoints, speed, rates, biases, reference, altitude, nodes, None, registration, coverage
    )
    waypoints, speed, rates, kinds, reference, altitude, nodes = args
    return _legs(scene, waypoints[:-1], waypoints[1:], speed, rates, kinds, reference, altitude, nodes)


def leg_information(
    scene: Scene,
    start: Float[ArrayLike, "2"],
    end: Float[ArrayLike, "2"],
    speed,
    rates,
    biases=None,
    reference: Reference | None = None,
    altitude=None,
    nodes: int = DEFAULT_NODES,
    *,
    coverage: Coverage | None = None,
    registration: Registration | None = None,
) -> Float[Array, "qm qm"]:
    """The bias information of one straight leg flown at constant speed, its track eliminated.

    The expected information of eq. (5) with the geometry varying along the leg, every radar
    plotting at its rate while it sees the aircraft, the track (x_0, v) eliminated by the Schur
    complement (eq. 6); see the module docstring for the quadrature.

    **Arguments:**

    - `scene`: the radars (coverage: their `max_range`, `min_range` and `height`).
    - `start`, `end`: the leg's ends, (2,) km on the plane.
    - `speed`: ground speed, km/s (> 0).
    - `rates`: plot rates, (M,) or a scalar, plots/s (P_d,k / T_k: `scan_rates(scans)`).
    - `biases`: the kinds estimated (as `bias_covariance`; default azimuth alone); "time" uses
      the leg's own velocity.
    - `reference`: a `Reference` sensor reporting all along the leg, or None; its `n` is read here
      as a **rate**, reports/s (ADS-B: about 0.5–2 /s), and `sigma_position` in km.
    - `registration`: a `Registration` holding `biases` and `reference` instead, without a
      velocity (or with `velocity="track"`): a flown leg's is its own.
    - `altitude`: the aircraft's altitude, km (the radar horizon); None: no horizon limit. Or
      `coverage`, a `Coverage` with sharp edges (the legs are integrated between them).
    - `nodes`: Gauss–Legendre nodes per piece of the leg (static).

    **Returns:**

    I, (qM, qM), kind-major, in the inverse squares of the kinds' library units. 0 where no
    radar sees the leg. Informations of separately flown legs (and zones) add.
    """
    points = jnp.stack([jnp.asarray(start), jnp.asarray(end)])
    legs = per_leg_information(
        scene,
        points,
        speed,
        rates,
        biases,
        reference,
        altitude,
        nodes,
        coverage=coverage,
        registration=registration,
    )
    return legs.info[0]


def path_information(
    scene: Scene,
    waypoints: Float[ArrayLike, "waypoints 2"],
    speed,
    rates,
    biases=None,
    reference: Reference | None = None,
    altitude=None,
    nodes: int = DEFAULT_NODES,
    *,
    coverage: Coverage | None = None,
    registration: Registration | None = None,
) -> Float[Array, "qm qm"]:
    """The bias information of a polyline flown leg by leg, each leg its own track (the aircraft
    turns between legs): the sum of the legs' `leg_information`.

    **Arguments:**

    - `waypoints`: (W, 2) km, in flying order (W ≥ 2; a repeated waypoint is a leg of length 0,
      which adds nothing).
    - `speed`: km/s, a scalar or (W − 1,) one per leg.
    - the others as `leg_information`.

    **Returns:**

    I, (qM, qM), kind-major, library units.
    """
    return jnp.sum(
        per_leg_information(
            scene,
            waypoints,
            speed,
            rates,
            biases,
            reference,
            altitude,
            nodes,
            coverage=coverage,
            registration=registration,
        ).info,
        0,
    )


def path_covariance(
    scene: Scene,
    waypoints: Float[ArrayLike, "waypoints 2"],
    speed,
    rates,
    biases=None,
    reference: Reference | None = None,
    altitude=None,
    nodes: int = DEFAULT_NODES,
    extra: Float[ArrayLike, "qm qm"] | None = None,
    *,
    coverage: Coverage | None = None,
    registration: Registration | None = None,
) -> Float[Array, "qm qm"]:
    """The covariance of the bias estimates from a flown path: `path_information` inverted with
    the library's identifiability test (+inf everywhere where the biases are not identifiable;
    a radar that sees no leg has +inf variances and zero covariances).

    **Arguments:** as `path_information`, and `extra`: an information (qM, qM) gathered
    elsewhere (other flights, zones), added before inverting.

    **Returns:**

    P, (qM, qM), kind-major, library units.
    """
    legs = per_leg_information(
        scene,
        waypoints,
        speed,
        rates,
        biases,
        reference,
        altitude,
        nodes,
        coverage=coverage,
        registration=registration,
    )
    return covariance_of_legs(scene, legs, extra)


def covariance_of_legs(scene: Scene, legs: LegInformation, extra=None, mask=None) -> Array:
    """P from the legs of a `LegInformation` (all, or those where `mask` (L,) is true), plus an
    `extra` information (qM, qM); +inf where not identifiable (see `path_covariance`)."""
    mask = jnp.ones(legs.info.shape[0], bool) if mask is None else jnp.asarray(mask, bool)
    if extra is not None:
        extra = jnp.asarray(extra).astype(legs.info.dtype)
        qm = legs.info.shape[-1]
        if extra.shape != (qm, qm):
            raise ValueError(f"extra information must have shape ({qm}, {qm}), got {extra.shape}")
    return _covariance_of_legs(scene, legs, extra, mask)


@eqx.filter_jit
def _covariance_of_legs(scene: Scene, legs: LegInformation, extra, mask) -> Array:
    w = mask.astype(legs.info.dtype)
    info = jnp.einsum("l,lij->ij", w, legs.info)
    scale = jnp.einsum("l,li->i", w, legs.scale)
    seen = jnp.any(legs.seen & mask[:, None], 0)
    if extra is not None:
        qm = info.shape[0]
        info = info + extra
        q = qm // scene.num_radars
        diag = jnp.diagonal(extra)
        scale = scale + diag
        seen = seen | jnp.any(diag.reshape(q, scene.num_radars) > 0, 0)
    return covariance_from_information(
        info[None], scale[None], seen[None], jnp.zeros(1, bool), scene.num_radars
    )[0]
