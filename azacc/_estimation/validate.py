"""Monte Carlo evidence that estimators reach J: RMSE of simulated estimates against J and J_k,
per bias kind."""

import dataclasses
import math
from collections.abc import Mapping

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.random as jr
import numpy as np
import optimistix as optx

from .._engine.biases import KINDS, bias_values, display_unit, to_display
from .._engine.criteria import bias_covariance
from .._engine.measurement import polar
from .._engine.requests import Registration, flown_registration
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

DEFAULT_AZIMUTH_BIAS = math.radians(0.1)  # rad, every radar's true azimuth bias unless given
# The kinds each estimator estimates: the segment's GLS (eq. 5) azimuth biases alone, the
# track's nonlinear least squares every kind.
ESTIMATES = {"segment": ("azimuth",), "track": tuple(KINDS)}


def _first_kind(name: str, doc: str) -> property:
    """The first kind's slice of a per-kind field (the kind J reads by default)."""
    return property(lambda self: getattr(self, name)[:, 0], doc=doc)


@dataclasses.dataclass(frozen=True, repr=False)
class Validation(ShortRepr):
    """Monte Carlo RMSE of the bias estimates at each zone, against the model, per bias kind.

    Per zone (leading axis Z) and kind (axis q, the `kinds` estimated, in library units: rad, km,
    1, s): `rmse_per_kind` (Z, q) of each kind's bias vector over the radars and `rmse_k_per_kind`
    (Z, q, M) per radar (`names`); `J_schedule_per_kind`, `J_k_schedule_per_kind` from eq. (5)
    for the simulated instants (no balance assumption) and `J_per_kind`, `J_k_per_kind` from the
    balanced closed form (8) (the general solver beyond azimuth) with the simulated counts;
    `ratio_per_kind` = RMSE / J_schedule with its statistical standard error `ratio_se_per_kind`
    (from Var|e|² = 2 tr P² for Gaussian errors, P the kind's block), `ratio_k_per_kind` per
    radar. +inf in J where one segment cannot tell the kinds apart (docs/model.md, section 8), and
    then no ratio (NaN).

    `rmse`, `rmse_k`, `J_schedule`, `J_k_schedule`, `J`, `J_k`, `ratio`, `ratio_k`, `ratio_se`:
    the first kind's (Z,) and (Z, M) — the azimuth biases' for the default registration.

    Per zone: `epsilon`, `delta`, `small_region` of each segment; `n_plots`; `failed`, trials
    whose nonlinear fit did not converge (left out of the RMSE).

    `table()` and `summary()` print it, `as_dict()` is its JSON-ready form.
    """

    zones: np.ndarray
    estimator: str
    trials: int
    names: tuple[str, ...]
    kinds: tuple[str, ...]
    rmse_per_kind: np.ndarray
    rmse_k_per_kind: np.ndarray
    J_schedule_per_kind: np.ndarray
    J_k_schedule_per_kind: np.ndarray
    J_per_kind: np.ndarray
    J_k_per_kind: np.ndarray
    ratio_per_kind: np.ndarray
    ratio_k_per_kind: np.ndarray
    ratio_se_per_kind: np.ndarray
    epsilon: np.ndarray
    delta: np.ndarray
    small_region: np.ndarray
    n_plots: np.ndarray
    failed: np.ndarray

    rmse = _first_kind("rmse_per_kind", "(Z,) the first kind's RMSE over the radars, library units.")
    rmse_k = _first_kind("rmse_k_per_kind", "(Z, M) the first kind's RMSE per radar.")
    J_schedule = _first_kind(
        "J_schedule_per_kind", "(Z,) the first kind's J of eq. (5), the simulated instants."
    )
    J_k_schedule = _first_kind("J_k_schedule_per_kind", "(Z, M) the first kind's J_k of eq. (5).")
    J = _first_kind("J_per_kind", "(Z,) the first kind's J, balanced, with the simulated counts.")
    J_k = _first_kind("J_k_per_kind", "(Z, M) the first kind's J_k, balanced, with the simulated counts.")
    ratio = _first_kind("ratio_per_kind", "(Z,) the first kind's RMSE / J_schedule.")
    ratio_k = _first_kind("ratio_k_per_kind", "(Z, M) the first kind's RMSE_k / J_k_schedule.")
    ratio_se = _first_kind("ratio_se_per_kind", "(Z,) the standard error of `ratio`.")

    def index(self, kind: str) -> int:
        """The position of `kind` on the kind axis, or a `ValueError` naming those estimated."""
        if kind not in self.kinds:
            raise ValueError(f"kind {kind!r} was not estimated; the kinds are {', '.join(self.kinds)}")
        return self.kinds.index(kind)

    def table(self) -> str:
        """The zones as text: a line per zone and kind — the plots, ε, δ, J of the simulated
        instants and the RMSE in the kind's unit (azimuth in mdeg, else m, ppm, ms), RMSE / J
        with its 1σ, and whether the small-region condition holds. One kind: its unit in the
        headings; several: a column naming the kind and its unit."""
        single = len(self.kinds) == 1
        unit = _table_unit(self.kinds[0])[0] if single else None
        rows = [
            f"{'zone (x, y) km':>18} {'plots':>6} {'ε':>7} {'δ':>7} "
            + ("" if single else f"{'kind':<14}")
            + f"{'J' + (f', {unit}' if single else ''):>9} {'RMSE' + (f', {unit}' if single else ''):>11} "
            f"{'RMSE/J':>7} {'± 1σ':>6}  small region"
        ]
        for z in range(len(self.zones)):
            x, y = self.zones[z]
            for j, kind in enumerate(self.kinds):
                unit, shown = _table_unit(kind)
                note = ""
                if not np.isfinite(self.J_schedule_per_kind[z, j]):
                    note = "  (J = ∞: the radars cannot tell the biases apart here; no ratio)"
                elif not np.isfinite(self.rmse_per_kind[z, j]):
                    note = "  (every trial's fit failed)"
                elif self.failed[z] and j == 0:
                    note = f"  ({self.failed[z]:,} of {self.trials:,} fits failed: the RMSE is of the others)"
                head = (
                    f"{f'({x:.0f}, {y:.0f})':>18} {self.n_plots[z]:>6} {_shown(self.epsilon[z], 7, 3)} "
                    f"{_shown(self.delta[z], 7, 3)} "
                    if j == 0
                    else " " * 42
                )
                region = ("yes" if self.small_region[z] else "NO") if j == 0 else "   "
                rows.append(
                    head
                    + ("" if single else f"{f'{kind}, {unit}':<14}")
                    + f"{_shown(shown(self.J_schedule_per_kind[z, j]), 9, 2)} "
                    f"{_shown(shown(self.rmse_per_kind[z, j]), 11, 2)} {_shown(self.ratio_per_kind[z, j], 7, 3)} "
                    f"{_shown(self.ratio_se_per_kind[z, j], 6, 3)}  {region}{note}"
                )
        return "\n".join(rows)

    def summary(self) -> str:
        """A line saying what was simulated (estimator, trials, kinds, radars), then `table()`."""
        failed = int(np.sum(self.failed))
        return "\n".join(
            [
                f"Monte Carlo validation: {self.trials:,} trials per zone, estimator {self.estimator!r}, "
                f"{', '.join(self.kinds)} biases of {len(self.names)} radars"
                + (f"; {failed:,} fits failed" if failed else ""),
                self.table(),
            ]
        )

    def as_dict(self) -> dict:
        """JSON-ready: the estimator, trials, kinds and radars, and per zone its centre (km),
        plots, ε, δ, small region and failed fits, and per kind (in its display unit: deg, m,
        ppm, ms; `unit` says which) J of the simulated instants and balanced, the RMSE, the ratio
        and its standard error, and per radar J_k, the RMSE and the ratio; null where a number is
        not finite (J = ∞, no ratio)."""

        def number(kind, v):
            v = float(v)
            return None if not math.isfinite(v) else (float(to_display(kind, v)) if kind else v)

        zones = []
        for z in range(len(self.zones)):
            per_kind = {}
            for j, kind in enumerate(self.kinds):
                per_kind[kind] = {
                    "unit": display_unit(kind),
                    "J_schedule": number(kind, self.J_schedule_per_kind[z, j]),
                    "J": number(kind, self.J_per_kind[z, j]),
                    "rmse": number(kind, self.rmse_per_kind[z, j]),
                    "ratio": number(None, self.ratio_per_kind[z, j]),
                    "ratio_se": number(None, self.ratio_se_per_kind[z, j]),
                    "radars": {
                        name: {
                            "J_k_schedule": number(kind, self.J_k_schedule_per_kind[z, j, k]),
                            "J_k": number(kind, self.J_k_per_kind[z, j, k]),
                            "rmse": number(kind, self.rmse_k_per_kind[z, j, k]),
                            "ratio": number(None, self.ratio_k_per_kind[z, j, k]),
                        }
                        for k, name in enumerate(self.names)
                    },
                }
            zones.append(
                {
                    "zone_km": [float(c) for c in self.zones[z]],
                    "plots": int(self.n_plots[z]),
                    "epsilon": number(None, self.epsilon[z]),
                    "delta": number(None, self.delta[z]),
                    "small_region": bool(self.small_region[z]),
                    "failed": int(self.failed[z]),
                    "kinds": per_kind,
                }
            )
        return {
            "estimator": self.estimator,
            "trials": int(self.trials),
            "kinds": list(self.kinds),
            "radars": list(self.names),
            "zones": zones,
        }


def _table_unit(kind: str):
    """(unit, conversion from library units) of a kind in `Validation.table`: azimuth in mdeg (J
    is a few thousandths of a degree), the others in their display units."""
    if kind == "azimuth":
        return "mdeg", lambda v: 1e3 * to_display(kind, v)
    return display_unit(kind), lambda v: to_display(kind, v)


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


def _measure(key, scene: Scene, true, radar, values):
    """Polar plots of eq. (1) for true positions (N, 2): ranges and azimuths, one trial, carrying
    every kind's true biases `values` {kind: (M,)} (time acts on the stamps, not here)."""
    w = jr.normal(key, true.shape, true.dtype)
    rng, az = polar(true, radar, scene.positions, biases=values)
    return rng + scene.sigma_range[radar] * w[:, 0], az + scene.sigma_azimuth[radar] * w[:, 1]


@eqx.filter_jit
def _trials_segment(keys, scene, true, tau, radar, values, centre):
    def one(key):
        rng, az = _measure(key, scene, true, radar, values)
        marks = scene.positions[radar] + rng[:, None] * jnp.stack([jnp.sin(az), jnp.cos(az)], -1)
        y, _ = gls_segment(scene, marks, tau, radar, centre)
        return y[4:] - values["azimuth"]

    return jax.vmap(one)(keys)


@eqx.filter_jit
def _trials_track(keys, scene, true, tau, radar, values, state0, kinds):
    """Nonlinear least squares of every kind of `kinds` on the raw polar plots of one straight
    leg, per trial: the errors (trials, qM) kind-major and whether each fit converged."""
    m = scene.num_radars
    solver = optx.LevenbergMarquardt(rtol=1e-10, atol=1e-12)
    ones = jnp.ones(tau.shape, tau.dtype)
    truth = jnp.concatenate([values[kind] for kind in kinds])
    y0 = (jnp.concatenate([state0[:2], state0[2:] * V_SCALE])[None], jnp.zeros_like(truth))
    scales = jnp.asarray(bias_scales(kinds, m), truth.dtype)

    def one(key):
        rng, az = _measure(key, scene, true, radar, values)
        problem = TrackProblem(scene, tau, jnp.zeros_like(radar), radar, rng, az, ones, scales, kinds)
        sol = optx.least_squares(track_residuals, solver, y0, problem, max_steps=50, throw=False)
        return sol.value[1] * scales - truth, sol.result == optx.RESULTS.successful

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


def _straight_fit(times, true) -> tuple[np.ndarray, np.ndarray]:
    """The straight line through the true positions (N, 2) km at `times` (N,) s by least squares:
    its position at the mean instant and its velocity (2,) km/s — the segment as the estimators
    and the bound take it (the segment's own velocity where it does not turn)."""
    tau = times - times.mean()
    coef = np.linalg.lstsq(np.column_stack([np.ones_like(tau), tau]), true, rcond=None)[0]
    return coef[0], coef[1]


def _trial_errors(estimator: str, keys, scene: Scene, zone, true, times, radar, values, kinds, state0):
    """The estimation errors (trials, qM) kind-major, library units, of `estimator` over the
    trials of `keys`, and how many trials failed to converge (left out of the errors). The plots
    are stamped τ_k late (the "time" kind): the estimators see the stamps."""
    dtype = scene.dtype
    stamps = times + values["time"][radar]
    args = (
        keys,
        scene,
        jnp.asarray(true, dtype),
        jnp.asarray(stamps - times.mean(), dtype),
        jnp.asarray(radar),
        {kind: jnp.asarray(v, dtype) for kind, v in values.items()},
    )
    if estimator == "segment":
        return np.asarray(_trials_segment(*args, jnp.asarray(zone, dtype))), 0
    err, ok = (np.asarray(v) for v in _trials_track(*args, jnp.asarray(state0, dtype), kinds))
    return err[ok], int(np.sum(~ok))


def _zone_row(scene: Scene, zone, true, times, radar, err, failed: int, registration: Registration) -> dict:
    """One zone's line of a `Validation`: per kind the RMSEs of `err`, J of the real schedule and
    of the balanced closed form, the ratio's standard error; the small-region test, the counts."""
    m, q = scene.num_radars, len(registration.kinds)
    cov = np.asarray(bias_covariance_schedule(scene, zone, times, radar, registration=registration))
    counts = np.bincount(radar, minlength=m).astype(float)
    closed = np.asarray(bias_covariance(scene.replace(n=counts), zone, registration=registration))
    blocks = [cov[j * m : (j + 1) * m, j * m : (j + 1) * m] for j in range(q)]
    errors = err.reshape(len(err), q, m)
    # ratio² = mean|e|² / tr P has standard error sqrt(2 tr P²) / (tr P √R), P the kind's block
    # (its errors are Gaussian whatever the other kinds'); the ratio has half of it.
    se = []
    for p in blocks:
        finite = np.all(np.isfinite(p)) and np.trace(p) > 0 and len(err) > 0
        se.append(
            0.5 * np.sqrt(2 * np.trace(p @ p)) / np.trace(p) / math.sqrt(len(err)) if finite else np.nan
        )
    eps, delta = small_region(scene, true, zone)
    with np.errstate(invalid="ignore"):  # no trial converged: the RMSE is undefined (NaN)
        rmse_k = np.sqrt(np.mean(errors**2, 0)) if len(err) else np.full((q, m), np.nan)
    return dict(
        rmse=np.sqrt(np.sum(rmse_k**2, -1)),
        rmse_k=rmse_k,
        Js=np.sqrt(np.diagonal(cov).reshape(q, m).sum(-1)),
        Jks=np.sqrt(np.diagonal(cov)).reshape(q, m),
        J=np.sqrt(np.diagonal(closed).reshape(q, m).sum(-1)),
        Jk=np.sqrt(np.diagonal(closed)).reshape(q, m),
        se=np.array(se),
        eps=eps,
        delta=delta,
        n=times.size,
        failed=failed,
    )


def _true_values(true_biases, scene: Scene, kinds: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Every kind's true biases {kind: (M,)} library units, read by the simulator's parser
    (`bias_values`); default 0.1° of azimuth for every radar where azimuth is estimated. A kind
    given (not 0) that is not estimated is refused: the estimators would absorb it unseen."""
    if true_biases is None:
        true_biases = {"azimuth": DEFAULT_AZIMUTH_BIAS} if "azimuth" in kinds else {}
    values = bias_values(true_biases, scene.num_radars, scene.names)
    given = set(true_biases) if isinstance(true_biases, Mapping) else {"azimuth"}
    unestimated = [
        kind for kind in KINDS if kind in given and kind not in kinds and np.any(values[kind] != 0)
    ]
    if unestimated:
        raise ValueError(
            f"true_biases gives {unestimated[0]} biases, which the registration does not estimate "
            f"({', '.join(kinds)}): add {unestimated[0]!r} to the Registration's kinds, or leave them out"
        )
    return values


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
    registration: Registration | None = None,
) -> Validation:
    """Monte Carlo: simulate a segment through each zone, estimate the biases, compare with J.

    **Arguments:**

    - `scene`: the radars (sites, σ's); `zones`: (Z, 2) km, the segments' centres.
    - `key`: `jax.random` key; `trials`: Monte Carlo trials per zone.
    - `estimator`: "segment" (GLS of eq. 5 linearised at the zone; azimuth biases only) or
      "track" (nonlinear least squares on the raw polar plots, one straight leg; every kind).
    - `duration` s, `speed` km/s, `heading_deg` (clockwise from north): the segment; `turn_deg`:
      a turn midway (the estimators still assume a straight segment: a departure from the model).
    - `sensors`: scan periods and phases (default 5 s, phase 0). Every scan detects: `p_detect`
      and `max_range` are not used, so that all trials share one schedule and one J.
    - `true_biases`: the radars' true biases, as `simulate` takes them: an (M,) array of azimuth
      biases (rad), or a mapping {kind: (M,) or scalar} of "azimuth" (rad), "range" (km), "gain"
      (1), "time" (s: the plots are stamped that late); kinds not given are 0, but azimuth is
      0.1° for every radar when nothing is given and azimuth is estimated. Only kinds the
      registration estimates may be given.
    - `registration`: what is estimated, an `azacc.Registration` (default azimuth alone). The
      segment is its own flown track, so its velocity is the segment's: a registration with
      "time" is built `Registration(kinds, velocity="track")`, and none takes a velocity of its
      own. No reference sensor: J of the simulated instants (eq. 5) takes none yet.

    **Returns:**

    A `Validation`, per zone and kind; `.table()` prints it. One segment (one zone) cannot tell
    several kinds apart, nor a common time offset (docs/model.md, section 8): there J is +inf
    and the table says so.
    """
    if isinstance(trials, (int, np.integer)) and not isinstance(trials, bool) and trials < 2:
        raise ValueError(f"validate: trials must be an integer ≥ 2 (an RMSE needs samples), got {trials!r}")
    trials = check_count(trials, "trials")
    if estimator not in ESTIMATES:
        raise ValueError(f"estimator must be 'segment' or 'track'; got {estimator!r}")
    registration = flown_registration(registration)
    kinds = registration.kinds
    if registration.reference is not None:
        raise ValueError(
            "validate takes no reference sensor: its bound, J of the simulated instants (eq. 5), takes "
            "none yet; give the Registration without one"
        )
    others = [kind for kind in kinds if kind not in ESTIMATES[estimator]]
    if others:
        raise ValueError(
            f"estimator {estimator!r} (the GLS of eq. 5) estimates azimuth biases alone, not "
            f"{', '.join(others)}: use estimator='track'"
        )
    zones = np.atleast_2d(np.asarray(zones, dtype=np.float64))
    if zones.ndim != 2 or zones.shape[-1] != 2 or zones.shape[0] == 0 or not np.isfinite(zones).all():
        raise ValueError(f"validate: zones must be finite (Z, 2) km, Z ≥ 1; got shape {zones.shape}")
    for name, value, rule in (
        ("duration", duration, lambda v: v > 0),
        ("speed", speed, lambda v: v > 0),
        ("heading_deg", heading_deg, lambda v: True),
        ("turn_deg", turn_deg, lambda v: True),
    ):
        if (
            isinstance(value, (str, bytes, bool))
            or np.ndim(value) != 0
            or not (np.isfinite(value) and rule(value))
        ):
            what = "a finite number > 0" if name in ("duration", "speed") else "a finite number"
            raise ValueError(f"validate: {name} must be {what}; got {value!r}")
    sensors = (Scans.make(scene) if sensors is None else sensors).per_radar(scene.num_radars)
    values = _true_values(true_biases, scene, kinds)
    q = len(kinds)
    rows = []
    for z, zone in enumerate(zones):
        track = _segment_track(zone, duration, speed, heading_deg, turn_deg)
        times, radar = _segment_schedule(scene, track, sensors, zone)
        # Every trial holds its plots' polar measurements, marks and residuals at once (vmapped):
        # about 16 float64 a plot (3 KB a trial of 48 plots measured), and the normal equations
        # of 4 + qM unknowns.
        check_memory(
            trials * (16 * times.size + (4 + q * scene.num_radars) ** 2) * 8.0,
            f"validate with {trials:,} trials of {times.size:,} plots at zone {tuple(map(float, zone))}",
            "use fewer trials (an RMSE's relative standard error is about 1/√(2 trials)) or a shorter segment",
        )
        keys, true = jr.split(jr.fold_in(key, z), trials), track.position(times)
        start, velocity = _straight_fit(times, true)
        err, failed = _trial_errors(
            estimator, keys, scene, zone, true, times, radar, values, kinds, np.r_[start, velocity]
        )
        bound = Registration(kinds, velocity=velocity)
        rows.append(_zone_row(scene, zone, true, times, radar, err, failed, bound))
    out = {name: np.array([row[name] for row in rows]) for name in rows[0]}
    eps, delta = out["eps"], out["delta"]
    return Validation(
        zones=zones,
        estimator=estimator,
        trials=trials,
        names=tuple(scene.names),
        kinds=kinds,
        rmse_per_kind=out["rmse"],
        rmse_k_per_kind=out["rmse_k"],
        J_schedule_per_kind=out["Js"],
        J_k_schedule_per_kind=out["Jks"],
        J_per_kind=out["J"],
        J_k_per_kind=out["Jk"],
        ratio_per_kind=_ratio(out["rmse"], out["Js"]),
        ratio_k_per_kind=_ratio(out["rmse_k"], out["Jks"]),
        ratio_se_per_kind=out["se"],
        epsilon=eps,
        delta=delta,
        small_region=(eps < DEFAULT_EPSILON) & (delta < DEFAULT_DELTA) & (turn_deg == 0),
        n_plots=out["n"],
        failed=out["failed"],
    )
