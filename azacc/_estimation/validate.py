"""Monte Carlo evidence that estimators reach J: RMSE of simulated estimates against J and J_k."""

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.random as jr
import numpy as np
import optimistix as optx

from .._engine.criteria import bias_covariance
from .._engine.measurement import polar
from .._engine.scene import Scene
from .._engine.schedule import bias_covariance_schedule
from .._engine.sensors import Scans
from .._limits import check_count
from .._memory import check_memory
from .._results import ShortRepr
from .estimate import V_SCALE, TrackProblem, bias_scales, track_residuals
from .segment import DEFAULT_DELTA, DEFAULT_EPSILON, gls_segment, small_region
from .simulate import detection_times
from .tracks import Track


@dataclasses.dataclass(frozen=True, repr=False)
class Validation(ShortRepr):
    """Monte Carlo RMSE of the bias estimates at each zone, against the model.

    Per zone (leading axis Z): `rmse` (Z,) rad of the whole bias vector and `rmse_k` (Z, M) per
    radar; `J_schedule`, `J_k_schedule` from eq. (5) for the simulated instants (no balance
    assumption) and `J`, `J_k` from the closed form (8) with the simulated counts; `ratio` =
    rmse / J_schedule with its statistical standard error `ratio_se` (from Var|e|² = 2 tr P² for
    Gaussian errors); `epsilon`, `delta`, `small_region` of each segment; `n_plots`; `failed`,
    trials whose nonlinear fit did not converge (left out of the RMSE).
    """

    zones: np.ndarray
    estimator: str
    trials: int
    rmse: np.ndarray
    rmse_k: np.ndarray
    J_schedule: np.ndarray
    J_k_schedule: np.ndarray
    J: np.ndarray
    J_k: np.ndarray
    ratio: np.ndarray
    ratio_k: np.ndarray
    ratio_se: np.ndarray
    epsilon: np.ndarray
    delta: np.ndarray
    small_region: np.ndarray
    n_plots: np.ndarray
    failed: np.ndarray

    def table(self) -> str:
        rows = [
            f"{'zone (x, y) km':>18} {'plots':>6} {'ε':>7} {'δ':>7} {'J, mdeg':>9} {'RMSE, mdeg':>11} "
            f"{'RMSE/J':>7} {'± 1σ':>6}  small region"
        ]
        for z in range(len(self.zones)):
            x, y = self.zones[z]
            note = ""
            if not np.isfinite(self.J_schedule[z]):
                note = "  (J = ∞: the radars cannot tell the biases apart here; no ratio)"
            elif not np.isfinite(self.rmse[z]):
                note = "  (every trial's fit failed)"
            rows.append(
                f"{f'({x:.0f}, {y:.0f})':>18} {self.n_plots[z]:>6} {_shown(self.epsilon[z], 7, 3)} "
                f"{_shown(self.delta[z], 7, 3)} {_shown(1e3 * math.degrees(self.J_schedule[z]), 9, 2)} "
                f"{_shown(1e3 * math.degrees(self.rmse[z]), 11, 2)} {_shown(self.ratio[z], 7, 3)} "
                f"{_shown(self.ratio_se[z], 6, 3)}  {'yes' if self.small_region[z] else 'NO'}{note}"
            )
        return "\n".join(rows)


def _shown(value: float, width: int, digits: int) -> str:
    """A table cell: the number, ∞ for +inf, — where it is undefined (never "nan")."""
    if np.isnan(value):
        return f"{'—':>{width}}"
    return f"{'∞':>{width}}" if np.isinf(value) else f"{value:>{width}.{digits}f}"


def _ratio(rmse, j):
    """RMSE / J, undefined (NaN) where J is +inf (nothing to compare) or the RMSE unknown."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(np.isfinite(j) & np.isfinite(rmse), rmse / np.where(np.isfinite(j), j, 1.0), np.nan)


def _segment_track(zone, duration, speed, heading_deg, turn_deg) -> Track:
    """A segment of `duration` s centred on `zone`, with an optional turn of `turn_deg` midway."""
    h = math.radians(heading_deg)
    v1 = speed * np.array([math.sin(h), math.cos(h)])
    if turn_deg == 0:
        return Track.straight(np.asarray(zone) - v1 * duration / 2, v1, duration)
    h2 = h + math.radians(turn_deg)
    v2 = speed * np.array([math.sin(h2), math.cos(h2)])
    return Track.from_legs(np.asarray(zone) - v1 * duration / 2, [v1, v2], [duration / 2, duration / 2])


def _measure(key, scene: Scene, true, radar, biases):
    """Polar plots of eq. (1) for true positions (N, 2): ranges and azimuths, one trial."""
    w = jr.normal(key, true.shape, true.dtype)
    rng, az = polar(true, radar, scene.positions, biases={"azimuth": biases})
    return rng + scene.sigma_range[radar] * w[:, 0], az + scene.sigma_azimuth[radar] * w[:, 1]


@eqx.filter_jit
def _trials_segment(keys, scene, true, tau, radar, biases, centre):
    def one(key):
        rng, az = _measure(key, scene, true, radar, biases)
        marks = scene.positions[radar] + rng[:, None] * jnp.stack([jnp.sin(az), jnp.cos(az)], -1)
        y, _ = gls_segment(scene, marks, tau, radar, centre)
        return y[4:] - biases

    return jax.vmap(one)(keys)


@eqx.filter_jit
def _trials_track(keys, scene, true, tau, radar, biases, state0):
    """Nonlinear least squares on the raw polar plots of one straight leg, per trial."""
    solver = optx.LevenbergMarquardt(rtol=1e-10, atol=1e-12)
    ones = jnp.ones(tau.shape, tau.dtype)
    y0 = (jnp.concatenate([state0[:2], state0[2:] * V_SCALE])[None], jnp.zeros_like(biases))
    scales = jnp.asarray(bias_scales(("azimuth",), biases.shape[0]), biases.dtype)

    def one(key):
        rng, az = _measure(key, scene, true, radar, biases)
        problem = TrackProblem(scene, tau, jnp.zeros_like(radar), radar, rng, az, ones, scales, ("azimuth",))
        sol = optx.least_squares(track_residuals, solver, y0, problem, max_steps=50, throw=False)
        return sol.value[1] * scales - biases, sol.result == optx.RESULTS.successful

    return jax.vmap(one)(keys)


def _segment_schedule(scene: Scene, track, sensors: Scans, zone) -> tuple[np.ndarray, np.ndarray]:
    """The instants (N,) s at which each radar detects the segment `track`, and which radar (N,)."""
    pos = np.asarray(scene.positions, dtype=np.float64)
    times, radar = [], []
    for k in range(scene.num_radars):
        t = detection_times(track, pos[k], sensors.scan_period[k], sensors.phase[k], -np.inf, np.inf)
        times.append(t)
        radar.append(np.full(t.size, k))
    times, radar = np.concatenate(times), np.concatenate(radar)
    silent = [scene.names[k] for k in range(scene.num_radars) if not np.any(radar == k)]
    if silent:
        raise ValueError(f"radar {silent[0]!r} never sees the segment at zone {tuple(zone)}: lengthen it")
    return times, radar


def _trial_errors(estimator: str, keys, scene: Scene, zone, true, times, radar, biases):
    """The estimation errors (trials, M) rad of `estimator` over the trials of `keys`, and how
    many trials failed to converge (left out of the errors)."""
    dtype = scene.dtype
    tau = times - times.mean()
    args = (
        keys,
        scene,
        jnp.asarray(true, dtype),
        jnp.asarray(tau, dtype),
        jnp.asarray(radar),
        jnp.asarray(biases, dtype),
    )
    if estimator == "segment":
        return np.asarray(_trials_segment(*args, jnp.asarray(zone, dtype))), 0
    a = np.column_stack([np.ones_like(tau), tau])
    coef = np.linalg.lstsq(a, true, rcond=None)[0]
    state0 = jnp.asarray([coef[0, 0], coef[0, 1], coef[1, 0], coef[1, 1]], dtype)
    err, ok = (np.asarray(v) for v in _trials_track(*args, state0))
    return err[ok], int(np.sum(~ok))


def _zone_row(scene: Scene, zone, true, times, radar, err, failed: int) -> dict:
    """One zone's line of a `Validation`: the RMSEs of `err`, J of the real schedule and of the
    balanced closed form, the ratio's standard error, the small-region test, the counts."""
    cov = np.asarray(bias_covariance_schedule(scene, zone, times, radar))
    counts = np.bincount(radar, minlength=scene.num_radars).astype(float)
    closed = np.asarray(bias_covariance(scene.replace(n=counts), zone))
    # ratio² = mean|e|² / tr P has standard error sqrt(2 tr P²) / (tr P √R); the ratio half of it.
    finite = np.all(np.isfinite(cov)) and np.trace(cov) > 0 and len(err) > 0
    se = 0.5 * np.sqrt(2 * np.trace(cov @ cov)) / np.trace(cov) / math.sqrt(len(err)) if finite else np.nan
    eps, delta = small_region(scene, true, zone)
    return dict(
        rmse=np.sqrt(np.mean(np.sum(err**2, -1))),
        rmse_k=np.sqrt(np.mean(err**2, 0)),
        Js=np.sqrt(np.trace(cov)),
        Jks=np.sqrt(np.diag(cov)),
        J=np.sqrt(np.trace(closed)),
        Jk=np.sqrt(np.diag(closed)),
        se=se,
        eps=eps,
        delta=delta,
        n=times.size,
        failed=failed,
    )


def validate(
    scene: Scene,
    zones,
    *,
    key: jax.Array,
    trials: int = 2000,
    estimator: str = "segment",
    duration: float = 60.0,
    speed: float = 0.25,
    heading_deg: float = 45.0,
    turn_deg: float = 0.0,
    sensors: Scans | None = None,
    true_biases=None,
) -> Validation:
    """Monte Carlo: simulate a segment through each zone, estimate the biases, compare with J.

    **Arguments:**

    - `scene`: the radars (sites, σ's); `zones`: (Z, 2) km, the segments' centres.
    - `key`: `jax.random` key; `trials`: Monte Carlo trials per zone.
    - `estimator`: "segment" (GLS of eq. 5 linearised at the zone) or "track" (nonlinear least
      squares on the raw polar plots, one straight leg).
    - `duration` s, `speed` km/s, `heading_deg` (clockwise from north): the segment; `turn_deg`:
      a turn midway (the estimators still assume a straight segment: a departure from the model).
    - `sensors`: scan periods and phases (default 5 s, phase 0). Every scan detects: `p_detect`
      and `max_range` are not used, so that all trials share one schedule and one J.
    - `true_biases`: the radars' true azimuth biases (M,) rad (default 0.1° for every radar).

    **Returns:**

    A `Validation`; `.table()` prints it.
    """
    if isinstance(trials, (int, np.integer)) and not isinstance(trials, bool) and trials < 2:
        raise ValueError(f"validate: trials must be an integer ≥ 2 (an RMSE needs samples), got {trials!r}")
    trials = check_count(trials, "trials")
    if estimator not in ("segment", "track"):
        raise ValueError(f"estimator must be 'segment' or 'track'; got {estimator!r}")
    zones = np.atleast_2d(np.asarray(zones, dtype=np.float64))
    sensors = (Scans.make(scene) if sensors is None else sensors).per_radar(scene.num_radars)
    biases = (
        np.full(scene.num_radars, math.radians(0.1))
        if true_biases is None
        else np.asarray(true_biases, np.float64)
    )
    rows = []
    for z, zone in enumerate(zones):
        track = _segment_track(zone, duration, speed, heading_deg, turn_deg)
        times, radar = _segment_schedule(scene, track, sensors, zone)
        # Every trial holds its plots' polar measurements, marks and residuals at once (vmapped):
        # about 16 float64 a plot (3 KB a trial of 48 plots measured), and the GLS normal equations of 4 + M unknowns.
        check_memory(
            trials * (16 * times.size + (4 + scene.num_radars) ** 2) * 8.0,
            f"validate with {trials:,} trials of {times.size:,} plots at zone {tuple(map(float, zone))}",
            "use fewer trials (an RMSE's relative standard error is about 1/√(2 trials)) or a shorter segment",
        )
        keys, true = jr.split(jr.fold_in(key, z), trials), track.position(times)
        err, failed = _trial_errors(estimator, keys, scene, zone, true, times, radar, biases)
        rows.append(_zone_row(scene, zone, true, times, radar, err, failed))
    out = {name: [row[name] for row in rows] for name in rows[0]}
    rmse, rmse_k = np.array(out["rmse"]), np.array(out["rmse_k"])
    js, jks = np.array(out["Js"]), np.array(out["Jks"])
    eps, delta = np.array(out["eps"]), np.array(out["delta"])
    return Validation(
        zones=zones,
        estimator=estimator,
        trials=trials,
        rmse=rmse,
        rmse_k=rmse_k,
        J_schedule=js,
        J_k_schedule=jks,
        J=np.array(out["J"]),
        J_k=np.array(out["Jk"]),
        ratio=_ratio(rmse, js),
        ratio_k=_ratio(rmse_k, jks),
        ratio_se=np.array(out["se"]),
        epsilon=eps,
        delta=delta,
        small_region=(eps < DEFAULT_EPSILON) & (delta < DEFAULT_DELTA) & (turn_deg == 0),
        n_plots=np.array(out["n"]),
        failed=np.array(out["failed"]),
    )
