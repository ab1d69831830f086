"""Estimating the biases from plots: the segment GLS of eq. (5), and nonlinear least squares
over whole tracks."""

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ._covariance import frozen_geometry
from ._earth import slant_range
from ._plots import Plots
from ._scene import Scene

# Small-region thresholds (MODEL.md): relative range change ε and direction change δ, per radar.
DEFAULT_EPSILON = 0.05
DEFAULT_DELTA = 0.05


# --------------------------------------------------------------------------- segment, eq. (5)


@dataclasses.dataclass(frozen=True)
class SegmentEstimate:
    """GLS of one short straight segment, eq. (5), linearised at `centre` (eq. 2).

    - `biases` (M,) rad and their `covariance` (M, M) rad², P_λλ of eq. (5) for these instants;
      `std` (M,) rad.
    - `state`: (x0, y0, vx, vy) km, km/s at the plots' mean instant `t_ref` s; `state_covariance`.
    - `epsilon`, `delta`: the largest relative range change and direction change from `centre`
      over the plots, every radar; `small_region`: both below their thresholds, i.e. the
      linearisation (and J) can be trusted for this segment.
    """

    names: tuple[str, ...]
    biases: np.ndarray
    covariance: np.ndarray
    std: np.ndarray
    state: np.ndarray
    state_covariance: np.ndarray
    t_ref: float
    centre: np.ndarray
    epsilon: float
    delta: float
    small_region: bool


def gls_segment(scene: Scene, marks, tau, radar, centre):
    """ŷ = (x0, v, λ) and P by eq. (5), with e_1k, e_2k, r_k frozen at `centre` (eqs. 2, 4).

    Plain JAX: vmaps over trials (marks) for Monte Carlo.
    """
    m = scene.num_radars
    r, _, e2, w, _ = frozen_geometry(scene, centre)
    w = w[radar]
    eye = jnp.broadcast_to(jnp.eye(2, dtype=marks.dtype), (tau.size, 2, 2))
    bias_col = (r[radar, None] * e2[radar])[:, :, None] * jax.nn.one_hot(radar, m, dtype=marks.dtype)[:, None, :]
    c = jnp.concatenate([eye, tau[:, None, None] * eye, bias_col], -1)  # C_i, (N, 2, 4 + M)
    info = jnp.einsum("nai,nab,nbj->ij", c, w, c)
    rhs = jnp.einsum("nai,nab,nb->i", c, w, marks)
    cov = jnp.linalg.inv(info)
    return cov @ rhs, cov


def small_region(scene: Scene, points, centre) -> tuple[float, float]:
    """(ε, δ) of MODEL.md: the largest |r_k(x) − r_k(x*)| / r_k(x*) and |e_1k(x) − e_1k(x*)| over
    the points x and every radar k."""
    pos = np.asarray(scene.positions)
    d0 = np.asarray(centre) - pos
    r0 = np.hypot(*d0.T)
    d = np.asarray(points)[:, None, :] - pos[None]
    r = np.hypot(d[..., 0], d[..., 1])
    eps = np.max(np.abs(r - r0) / r0)
    delta = np.max(np.hypot(*(d / r[..., None] - d0 / r0[:, None]).transpose(2, 0, 1)))
    return float(eps), float(delta)


def estimate_segment(
    plots: Plots,
    scene: Scene,
    *,
    centre=None,
    epsilon_max: float = DEFAULT_EPSILON,
    delta_max: float = DEFAULT_DELTA,
) -> SegmentEstimate:
    """Estimate the biases from the plots of one short straight segment by GLS, eq. (5).

    **Arguments:**

    - `plots`: the segment's plots (one aircraft, straight and level).
    - `scene`: the radars (positions and σ's; `n` is not used).
    - `centre`: the linearisation point x*, km; default the mean of the plotted marks.
    - `epsilon_max`, `delta_max`: thresholds of the small-region check.

    **Returns:**

    A `SegmentEstimate`.
    """
    if len(plots) < 4 + scene.num_radars:
        raise ValueError(f"{len(plots)} plots cannot determine 4 track parameters and {scene.num_radars} biases")
    silent = [n for k, n in enumerate(scene.names) if not np.any(plots.radar == k)]
    if silent:
        raise ValueError(f"radar {silent[0]!r} has no plots in this segment, so its bias cannot be estimated")
    dtype = scene.dtype
    marks = plots.marks(scene.positions, scene.height)  # slant ranges (with altitudes) to the plane
    centre = marks.mean(0) if centre is None else np.asarray(centre, dtype=np.float64)
    t_ref = float(plots.time.mean())
    y, cov = _gls_segment_jit(scene, jnp.asarray(marks, dtype), jnp.asarray(plots.time - t_ref, dtype),
                              jnp.asarray(plots.radar), jnp.asarray(centre, dtype))  # fmt: skip
    y, cov = np.asarray(y), np.asarray(cov)
    if not np.all(np.isfinite(cov)):
        raise ValueError("the segment's information matrix is singular: the radars are collinear with it "
                         "or a radar's plots cannot separate its bias from the track")  # fmt: skip
    eps, delta = small_region(scene, marks, centre)
    return SegmentEstimate(
        names=scene.names, biases=y[4:], covariance=cov[4:, 4:], std=np.sqrt(np.diag(cov)[4:]),
        state=y[:4], state_covariance=cov[:4, :4], t_ref=t_ref, centre=centre, epsilon=eps, delta=delta,
        small_region=bool(eps < epsilon_max and delta < delta_max),
    )  # fmt: skip


_gls_segment_jit = eqx.filter_jit(gls_segment)


# --------------------------------------------------------------------------- whole tracks

_V_SCALE = 100.0  # velocities are solved for in km per 100 s, biases in mrad: all O(1) unknowns
_B_SCALE = 1e-3


def polar_residuals(scene: Scene, legs, biases, tau, leg, radar, rng, azimuth, altitude=None):
    """Normalised residuals (N, 2) of range and azimuth for straight legs x = x0 + v τ (eq. 1);
    with the plots' `altitude` (N,) km, `rng` are slant ranges (over the curved Earth)."""
    x = legs[leg, :2] + legs[leg, 2:] * tau[:, None]
    d = x - scene.positions[radar]
    predicted_range = jnp.sqrt(jnp.sum(d * d, -1))
    if altitude is not None:
        predicted_range = slant_range(predicted_range, scene.height[radar], altitude)
    predicted_azimuth = jnp.arctan2(d[:, 0], d[:, 1]) + biases[radar]
    da = jnp.remainder(azimuth - predicted_azimuth + math.pi, 2 * math.pi) - math.pi
    return jnp.stack([(rng - predicted_range) / scene.sigma_range[radar], da / scene.sigma_azimuth[radar]], -1)


class _TrackProblem(eqx.Module):
    scene: Scene
    tau: jax.Array
    leg: jax.Array
    radar: jax.Array
    range: jax.Array
    azimuth: jax.Array
    weight: jax.Array  # 1 for plots in use, 0 for rejected outliers
    altitude: jax.Array | None = None  # per plot, km, when `range` holds slant ranges


def _unpack(y):
    legs, b = y
    return jnp.concatenate([legs[:, :2], legs[:, 2:] / _V_SCALE], -1), b * _B_SCALE


def _track_residuals(y, p: _TrackProblem):
    legs, biases = _unpack(y)
    res = polar_residuals(p.scene, legs, biases, p.tau, p.leg, p.radar, p.range, p.azimuth, p.altitude)
    return (res * p.weight[:, None]).reshape(-1)


@eqx.filter_jit
def _solve_tracks(y0, problem: _TrackProblem, max_steps: int):
    solver = optx.LevenbergMarquardt(rtol=1e-10, atol=1e-12)
    sol = optx.least_squares(_track_residuals, solver, y0, problem, max_steps=max_steps, throw=False)
    jac = jax.jacfwd(lambda y: _track_residuals(y, problem))(sol.value)
    flat = jnp.concatenate([jac[0].reshape(jac[0].shape[0], -1), jac[1]], -1)
    res = polar_residuals(problem.scene, *_unpack(sol.value), problem.tau, problem.leg, problem.radar,
                          problem.range, problem.azimuth, problem.altitude)  # fmt: skip
    return sol.value, sol.result == optx.RESULTS.successful, sol.stats["num_steps"], flat, res


@dataclasses.dataclass(frozen=True)
class BiasEstimate:
    """Biases estimated from plots by nonlinear least squares over straight legs.

    - `biases` (M,) rad; `covariance` (M, M) rad², the bias block of the inverse Gauss–Newton
      information; `std` (M,) rad.
    - `legs`: (L, 4) x0, y0 km and vx, vy km/s of each leg at its reference instant `leg_t_ref`;
      `leg_aircraft`: the aircraft of each leg; `plot_leg`: the leg of every plot.
    - `residuals`: (N, 2) normalised range and azimuth residuals of every plot.
    - `outliers`: indices of the plots rejected by the gate (χ² with 2 degrees of freedom beyond
      its 1 − `gate_probability` quantile).
    - `rms_range`, `rms_azimuth`: (M,) RMS normalised residuals per radar over the plots used
      (≈ 1 when the model and the σ's are right); `chi2`, `dof`: of the fit.
    - `converged`: the last solve converged; `steps`: its steps; `rounds`: solves (gating rounds).
    """

    names: tuple[str, ...]
    biases: np.ndarray
    covariance: np.ndarray
    std: np.ndarray
    legs: np.ndarray
    leg_t_ref: np.ndarray
    leg_aircraft: np.ndarray
    plot_leg: np.ndarray
    residuals: np.ndarray
    outliers: np.ndarray
    rms_range: np.ndarray
    rms_azimuth: np.ndarray
    chi2: float
    dof: int
    converged: bool
    steps: int
    rounds: int


_MIN_LEG_PLOTS = 4  # a straight leg has four unknowns


def _legs_of(plots: Plots, leg_duration: float | None) -> np.ndarray:
    """Leg index of every plot: per aircraft, consecutive pieces of at most `leg_duration` s.

    A piece with fewer than four plots cannot fix a straight leg; it joins the leg before it (or,
    for an aircraft's first piece, the one after).
    """
    leg = np.empty(len(plots), dtype=int)
    count = 0
    for ac in np.unique(plots.aircraft):
        rows = np.flatnonzero(plots.aircraft == ac)
        if rows.size < _MIN_LEG_PLOTS:
            raise ValueError(f"aircraft {plots.aircraft_ids[ac]!r} has {rows.size} plots; "
                             f"a straight leg needs at least {_MIN_LEG_PLOTS}")  # fmt: skip
        t = plots.time[rows]
        piece = np.zeros(rows.size, int) if leg_duration is None else np.floor((t - t.min()) / leg_duration).astype(int)
        groups: list[list[int]] = []
        sizes: list[int] = []
        for j in np.unique(piece):
            n = int(np.sum(piece == j))
            if groups and (n < _MIN_LEG_PLOTS or sizes[-1] < _MIN_LEG_PLOTS):
                groups[-1].append(j)
                sizes[-1] += n
            else:
                groups.append([j])
                sizes.append(n)
        if len(groups) > 1 and sizes[-1] < _MIN_LEG_PLOTS:
            groups[-2].extend(groups.pop())
        label = np.empty(piece.max() + 1, int)
        for g, members in enumerate(groups):
            label[members] = g
        leg[rows] = count + label[piece]
        count += len(groups)
    return leg


def _unidentifiable(info: np.ndarray, m: int) -> list[int]:
    """Radars whose bias lies (in part) in the null space of the Gauss–Newton information."""
    scale = np.sqrt(np.clip(np.diag(info), 1e-300, None))
    eigval, eigvec = np.linalg.eigh(info / np.outer(scale, scale))
    null = eigvec[:, eigval <= 1e-10 * eigval.max()]
    return [k for k in range(m) if null.size and np.max(np.abs(null[-m + k])) > 1e-3]


def estimate_biases(
    plots: Plots,
    scene: Scene,
    *,
    leg_duration: float | None = None,
    gate_probability: float = 1e-4,
    max_rounds: int = 5,
    max_steps: int = 100,
) -> BiasEstimate:
    """Estimate the radars' azimuth biases from raw polar plots of whole tracks.

    Every aircraft flies straight legs with unknown start and velocity (one leg per aircraft, or
    legs of at most `leg_duration` s); all share the radar biases. Levenberg–Marquardt
    (optimistix) fits the ranges and azimuths of eq. (1), normalised by each radar's σ's. Gross
    outliers are rejected by a χ² gate and the fit repeated until the set of rejected plots no
    longer changes.

    **Arguments:**

    - `plots`: the plots (`read_plots` or `simulate`); `scene`: the radars (sites and σ's).
    - `leg_duration`: cut each aircraft's track into legs of at most this many seconds (for
      turning traffic); None for one straight leg per aircraft.
    - `gate_probability`: a plot is rejected when its residual χ² (2 dof) would be exceeded with
      this probability by a good plot (default 1e-4: threshold 18.4).
    - `max_rounds`: most gating rounds; `max_steps`: most Levenberg–Marquardt steps per round.

    **Returns:**

    A `BiasEstimate`.
    """
    if tuple(plots.names) != tuple(scene.names):
        raise ValueError(f"the plots name radars {plots.names}, the scene {scene.names}")
    if not 0 < gate_probability < 1:
        raise ValueError("gate_probability must lie in (0, 1)")
    m = scene.num_radars
    silent = [scene.names[k] for k in range(m) if not np.any(plots.radar == k)]
    if silent:
        raise ValueError(f"radar {silent[0]!r} has no plots, so its bias cannot be estimated")
    dtype = scene.dtype
    leg = _legs_of(plots, leg_duration)
    n_legs = int(leg.max()) + 1
    t_ref = np.array([plots.time[leg == j].mean() for j in range(n_legs)])
    tau = plots.time - t_ref[leg]
    # Start from straight lines fitted to the plotted marks, biases zero.
    marks = plots.marks(scene.positions, scene.height)
    legs0 = np.zeros((n_legs, 4))
    for j in range(n_legs):
        rows = leg == j
        a = np.column_stack([np.ones(rows.sum()), tau[rows]])
        coef = np.linalg.lstsq(a, marks[rows], rcond=None)[0]
        legs0[j] = [coef[0, 0], coef[0, 1], coef[1, 0] * _V_SCALE, coef[1, 1] * _V_SCALE]
    y = (jnp.asarray(legs0, dtype), jnp.zeros(m, dtype))
    arr = {name: jnp.asarray(v, dtype) for name, v in (("tau", tau), ("range", plots.range), ("azimuth", plots.azimuth))}
    altitude = None if plots.altitude is None else jnp.asarray(plots.altitude, dtype)
    weight = np.ones(len(plots))
    gate = -2 * math.log(gate_probability)
    for rounds in range(1, max_rounds + 1):
        problem = _TrackProblem(scene, arr["tau"], jnp.asarray(leg), jnp.asarray(plots.radar),
                                arr["range"], arr["azimuth"], jnp.asarray(weight, dtype), altitude)  # fmt: skip
        y, ok, steps, jac, res = _solve_tracks(y, problem, max_steps)
        res = np.asarray(res)
        new_weight = (np.sum(res**2, -1) <= gate).astype(float)
        # Stop when the rejected set is stable, or out of rounds: `weight` is always the set fitted.
        if np.array_equal(new_weight, weight) or rounds == max_rounds:
            break
        weight = new_weight
    info = np.asarray(jac).T @ np.asarray(jac)
    if not np.all(np.isfinite(info)):
        raise ValueError("the fit diverged (non-finite Jacobian); check the scenario's radar sites and the plots' units")
    bad = _unidentifiable(info, m)
    if bad:
        raise ValueError(
            f"the bias of radar {', '.join(repr(scene.names[k]) for k in bad)} cannot be told apart from the tracks: "
            "a bias is identifiable only from aircraft that other radars see too"
        )
    cov = np.linalg.inv(info)
    bias_cov = cov[-m:, -m:] * _B_SCALE**2
    legs, biases = (np.asarray(a) for a in _unpack(y))
    used = weight > 0
    rms_r = np.array([np.sqrt(np.mean(res[used & (plots.radar == k), 0] ** 2)) for k in range(m)])
    rms_a = np.array([np.sqrt(np.mean(res[used & (plots.radar == k), 1] ** 2)) for k in range(m)])
    chi2 = float(np.sum(res[used] ** 2))
    return BiasEstimate(
        names=scene.names, biases=biases, covariance=bias_cov, std=np.sqrt(np.diag(bias_cov)), legs=legs,
        leg_t_ref=t_ref, leg_aircraft=np.array([plots.aircraft[leg == j][0] for j in range(n_legs)]),
        plot_leg=leg, residuals=res, outliers=np.flatnonzero(~used), rms_range=rms_r, rms_azimuth=rms_a,
        chi2=chi2, dof=int(2 * used.sum() - 4 * n_legs - m), converged=bool(ok), steps=int(steps), rounds=rounds,
    )  # fmt: skip
