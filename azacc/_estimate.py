"""Estimating the biases from plots: the segment GLS of eq. (5), and nonlinear least squares
over whole tracks."""

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ._biases import KINDS, bias_kinds, kind_index
from ._covariance import frozen_geometry
from ._identifiability import explain
from ._measurement import polar, residuals, true_instant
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
    bias_col = (r[radar, None] * e2[radar])[:, :, None] * jax.nn.one_hot(radar, m, dtype=marks.dtype)[
        :, None, :
    ]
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
        raise ValueError(
            f"{len(plots)} plots cannot determine 4 track parameters and {scene.num_radars} biases"
        )
    silent = [n for k, n in enumerate(scene.names) if not np.any(plots.radar == k)]
    if silent:
        raise ValueError(f"radar {silent[0]!r} has no plots in this segment, so its bias cannot be estimated")
    dtype = scene.dtype
    marks = plots.marks(scene.positions, scene.height)  # slant ranges (with altitudes) to the plane
    centre = marks.mean(0) if centre is None else np.asarray(centre, dtype=np.float64)
    t_ref = float(plots.time.mean())
    y, cov = _gls_segment_jit(
        scene,
        jnp.asarray(marks, dtype),
        jnp.asarray(plots.time - t_ref, dtype),
        jnp.asarray(plots.radar),
        jnp.asarray(centre, dtype),
    )
    y, cov = np.asarray(y), np.asarray(cov)
    if not np.all(np.isfinite(cov)):
        raise ValueError(
            "the segment's information matrix is singular: the radars are collinear with it "
            "or a radar's plots cannot separate its bias from the track"
        )
    eps, delta = small_region(scene, marks, centre)
    return SegmentEstimate(
        names=scene.names,
        biases=y[4:],
        covariance=cov[4:, 4:],
        std=np.sqrt(np.diag(cov)[4:]),
        state=y[:4],
        state_covariance=cov[:4, :4],
        t_ref=t_ref,
        centre=centre,
        epsilon=eps,
        delta=delta,
        small_region=bool(eps < epsilon_max and delta < delta_max),
    )


_gls_segment_jit = eqx.filter_jit(gls_segment)


# --------------------------------------------------------------------------- whole tracks

V_SCALE = 100.0  # velocities are solved for in km per 100 s, biases in their kinds' scales: O(1) unknowns


def bias_scales(kinds: tuple[str, ...], m: int) -> np.ndarray:
    """The solver scale of every entry of a kind-major bias vector (qM,), library units."""
    return np.repeat([KINDS[k].solver_scale for k in kinds], m)


class TrackProblem(eqx.Module):
    """Plots of straight legs x = x0 + v τ sharing the radars' biases (eq. 1): what the
    Levenberg–Marquardt residuals need. `weight` is 1 for plots in use, 0 for rejected ones;
    `altitude` (N,) km when `range` holds slant ranges."""

    scene: Scene
    tau: jax.Array
    leg: jax.Array
    radar: jax.Array
    range: jax.Array
    azimuth: jax.Array
    weight: jax.Array
    scales: jax.Array  # (qM,) the bias unknowns are value / scale
    kinds: tuple[str, ...] = eqx.field(static=True)
    altitude: jax.Array | None = None


def unpack(y, problem: TrackProblem):
    """Legs (L, 4) km, km/s and the biases {kind: (M,)} in library units from the unknowns."""
    legs, b = y
    m = problem.scene.num_radars
    b = b * problem.scales
    values = {k: b[j * m : (j + 1) * m] for j, k in enumerate(problem.kinds)}
    return jnp.concatenate([legs[:, :2], legs[:, 2:] / V_SCALE], -1), values


def plot_residuals(legs, values, p: TrackProblem):
    """Normalised residuals (N, 2) of range and azimuth, eq. (1) through `_measurement`."""
    tau = true_instant(p.tau, p.radar, values.get("time"))
    x = legs[p.leg, :2] + legs[p.leg, 2:] * tau[:, None]
    rng, az = polar(x, p.radar, p.scene.positions, p.scene.height, p.altitude, values)
    return residuals(
        p.range, p.azimuth, rng, az, p.scene.sigma_range[p.radar], p.scene.sigma_azimuth[p.radar]
    )


def track_residuals(y, p: TrackProblem):
    """The weighted residuals as one vector: the least-squares function."""
    legs, values = unpack(y, p)
    return (plot_residuals(legs, values, p) * p.weight[:, None]).reshape(-1)


@eqx.filter_jit
def _solve_tracks(y0, problem: TrackProblem, max_steps: int):
    solver = optx.LevenbergMarquardt(rtol=1e-10, atol=1e-12)
    sol = optx.least_squares(track_residuals, solver, y0, problem, max_steps=max_steps, throw=False)
    jac = jax.jacfwd(lambda y: track_residuals(y, problem))(sol.value)
    flat = jnp.concatenate([jac[0].reshape(jac[0].shape[0], -1), jac[1]], -1)
    res = plot_residuals(*unpack(sol.value, problem), problem)
    return sol.value, sol.result == optx.RESULTS.successful, sol.stats["num_steps"], flat, res


@dataclasses.dataclass(frozen=True)
class BiasEstimate:
    """Biases estimated from plots by nonlinear least squares over straight legs.

    - `kinds`: the kinds estimated; `biases` (qM,) kind-major (all radars' first kind, then the
      next kind, …) in library units (rad, km, 1, s) — for azimuth alone, the (M,) azimuth biases;
      `covariance` (qM, qM), the bias block of the inverse Gauss–Newton information (the
      Cramér–Rao bound at the estimate); `std` (qM,). `value(kind)` and `std_of(kind)` give
      one kind's (M,) entries.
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
    kinds: tuple[str, ...] = ("azimuth",)

    def _block(self, kind: str, vector):
        m = len(self.names)
        j = kind_index(self.kinds, kind)
        return vector[j * m : (j + 1) * m]

    def value(self, kind: str = "azimuth") -> np.ndarray:
        """One kind's estimates (M,), library units."""
        return self._block(kind, self.biases)

    def std_of(self, kind: str = "azimuth") -> np.ndarray:
        """One kind's standard deviations (M,), library units."""
        return self._block(kind, self.std)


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
            raise ValueError(
                f"aircraft {plots.aircraft_ids[ac]!r} has {rows.size} plots; "
                f"a straight leg needs at least {_MIN_LEG_PLOTS}"
            )
        t = plots.time[rows]
        piece = (
            np.zeros(rows.size, int)
            if leg_duration is None
            else np.floor((t - t.min()) / leg_duration).astype(int)
        )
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


def _bias_information(info: np.ndarray, qm: int):
    """The biases' information with the legs eliminated (Schur complement), and the diagonal of
    their information before the elimination (the scale of the identifiability test)."""
    legs = info[:-qm, :-qm]
    cross = info[:-qm, -qm:]
    solved = np.linalg.lstsq(legs, cross, rcond=None)[0]
    return info[-qm:, -qm:] - cross.T @ solved, np.diag(info)[-qm:].copy()


def estimate_biases(
    plots: Plots,
    scene: Scene,
    *,
    biases=("azimuth",),
    leg_duration: float | None = None,
    gate_probability: float = 1e-4,
    max_rounds: int = 5,
    max_steps: int = 100,
) -> BiasEstimate:
    """Estimate the radars' biases from raw polar plots of whole tracks.

    Every aircraft flies straight legs with unknown start and velocity (one leg per aircraft, or
    legs of at most `leg_duration` s); all share the radar biases. Levenberg–Marquardt
    (optimistix) fits the ranges and azimuths of eq. (1), normalised by each radar's σ's. Gross
    outliers are rejected by a χ² gate and the fit repeated until the set of rejected plots no
    longer changes.

    **Arguments:**

    - `plots`: the plots (`read_plots` or `simulate`); `scene`: the radars (sites and σ's).
    - `biases`: the kinds to estimate ("azimuth", "range", "gain", "time"; default azimuth).
    - `leg_duration`: cut each aircraft's track into legs of at most this many seconds (for
      turning traffic); None for one straight leg per aircraft.
    - `gate_probability`: a plot is rejected when its residual χ² (2 dof) would be exceeded with
      this probability by a good plot (default 1e-4: threshold 18.4).
    - `max_rounds`: most gating rounds; `max_steps`: most Levenberg–Marquardt steps per round.

    **Returns:**

    A `BiasEstimate`. A `ValueError` naming what cannot be told apart when the plots cannot
    identify the kinds asked (e.g. a common time offset without a reference sensor).
    """
    kinds = bias_kinds(biases)
    if tuple(plots.names) != tuple(scene.names):
        raise ValueError(f"the plots name radars {plots.names}, the scene {scene.names}")
    if not 0 < gate_probability < 1:
        raise ValueError("gate_probability must lie in (0, 1)")
    m = scene.num_radars
    qm = len(kinds) * m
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
        legs0[j] = [coef[0, 0], coef[0, 1], coef[1, 0] * V_SCALE, coef[1, 1] * V_SCALE]
    y = (jnp.asarray(legs0, dtype), jnp.zeros(qm, dtype))
    arr = {
        name: jnp.asarray(v, dtype)
        for name, v in (("tau", tau), ("range", plots.range), ("azimuth", plots.azimuth))
    }
    altitude = None if plots.altitude is None else jnp.asarray(plots.altitude, dtype)
    scales = bias_scales(kinds, m)
    weight = np.ones(len(plots))
    gate = -2 * math.log(gate_probability)
    for rounds in range(1, max_rounds + 1):
        problem = TrackProblem(
            scene,
            arr["tau"],
            jnp.asarray(leg),
            jnp.asarray(plots.radar),
            arr["range"],
            arr["azimuth"],
            jnp.asarray(weight, dtype),
            jnp.asarray(scales, dtype),
            kinds,
            altitude,
        )
        y, ok, steps, jac, res = _solve_tracks(y, problem, max_steps)
        res = np.asarray(res)
        new_weight = (np.sum(res**2, -1) <= gate).astype(float)
        # Stop when the rejected set is stable, or out of rounds: `weight` is always the set fitted.
        if np.array_equal(new_weight, weight) or rounds == max_rounds:
            break
        weight = new_weight
    jac = np.asarray(jac, np.float64)
    info = jac.T @ jac
    if not np.all(np.isfinite(info)):
        raise ValueError(
            "the fit diverged (non-finite Jacobian); check the scenario's radar sites and the plots' units"
        )
    reasons, _, _ = explain(*_bias_information(info, qm), kinds, scene.names, rtol=1e-10)
    if reasons:
        raise ValueError("the biases cannot be estimated from these plots: " + "; ".join(reasons))
    cov = np.linalg.inv(info)
    bias_cov = cov[-qm:, -qm:] * np.outer(scales, scales)
    legs, values = unpack(y, problem)
    legs = np.asarray(legs)
    estimate = np.concatenate([np.asarray(values[k]) for k in kinds])
    used = weight > 0
    rms_r = np.array([np.sqrt(np.mean(res[used & (plots.radar == k), 0] ** 2)) for k in range(m)])
    rms_a = np.array([np.sqrt(np.mean(res[used & (plots.radar == k), 1] ** 2)) for k in range(m)])
    chi2 = float(np.sum(res[used] ** 2))
    return BiasEstimate(
        names=scene.names,
        biases=estimate,
        covariance=bias_cov,
        std=np.sqrt(np.diag(bias_cov)),
        legs=legs,
        leg_t_ref=t_ref,
        leg_aircraft=np.array([plots.aircraft[leg == j][0] for j in range(n_legs)]),
        plot_leg=leg,
        residuals=res,
        outliers=np.flatnonzero(~used),
        rms_range=rms_r,
        rms_azimuth=rms_a,
        chi2=chi2,
        dof=int(2 * used.sum() - 4 * n_legs - qm),
        converged=bool(ok),
        steps=int(steps),
        rounds=rounds,
        kinds=kinds,
    )
