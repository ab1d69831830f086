"""Simulated radar plots: the nonlinear measurement equation (1) (`_measurement`), with every kind
of bias, on rotating radars.

Radar k rotates with period T_k; its beam points north at the instants φ_k + j T_k and sweeps
clockwise, so it sees a target at azimuth a at φ_k + (j + a / 2π) T_k. It detects with
probability P_d,k where it sees (the scene's minimum and maximum range, and the radar horizon
at the aircraft's altitude), and reports eq. (1) plus random errors σ_r,k, σ_A,k, stamping the
plot τ_k late. All randomness comes from the explicit `jax.random` key.
"""

import dataclasses
import math

import jax
import jax.random as jr
import numpy as np

from .._engine.biases import KINDS, bias_values, to_display
from .._engine.coverage import seen_from
from .._engine.measurement import biased, polar
from .._engine.scene import Scene
from .._engine.sensors import Scans
from .._memory import check_memory
from .._results import ShortRepr
from .._shapes import bucket
from .plots import Plots
from .reports import ADSB_SOURCE, MIN_NACP, NACP_EPU_M, Reports, sigma_from_nacp
from .tracks import Track

TWO_PI = 2 * math.pi


@dataclasses.dataclass(frozen=True, repr=False)
class Truth(ShortRepr):
    """What the simulation knows: the true azimuth biases (M,) rad; per plot the true position
    (N, 2) km at its true instant and whether it was made a gross outlier; the tracks; and
    `kinds`, every kind's true biases {kind: (M,)} in library units (rad, km, 1, s)."""

    biases: np.ndarray
    positions: np.ndarray
    outlier: np.ndarray
    tracks: tuple[Track, ...]
    kinds: dict = dataclasses.field(default_factory=dict)


def _draw(sample, key, shape) -> np.ndarray:
    """`sample(key, shape)` as a float64 NumPy array, drawn at a bucketed length (`_shapes.bucket`)
    and cut to `shape[0]`: one compiled program per bucket rather than one per count of
    detections. JAX's partitionable threefry (the default) makes a draw the prefix of a longer
    one, so the numbers are those of a draw of `shape` itself."""
    n = shape[0]
    return np.asarray(sample(key, (bucket(n),) + tuple(shape[1:])), np.float64)[:n]


def azimuth_of(d) -> np.ndarray:
    """Azimuth of offsets d (..., 2) = (east, north): clockwise from north, in [0, 2π)."""
    return np.arctan2(d[..., 0], d[..., 1]) % TWO_PI


def detection_times(
    track: Track, site, period: float, phase: float, t_start: float, t_end: float, azimuth=None
) -> np.ndarray:
    """Instants at which a clockwise-sweeping radar at `site` sees the aircraft, within both spans.

    The beam has swept g(t) = (t − φ)/T − α(t)/2π times past the target, α the target's azimuth
    unwrapped along the track; detections are the instants where g is an integer. Unwrapping
    keeps a target that crosses north from being seen twice, or missed, in one scan. (g
    increases as long as the beam outruns the target's angular motion, i.e. beyond a few hundred
    metres from the radar.) `azimuth`: the radar's azimuth (rad) of points (N, 2) on the plane,
    by default the grid azimuth from `site` (a geodetic radar sweeps from its own north:
    `RadarSites.measure`).
    """
    if azimuth is None:
        azimuth = lambda points: azimuth_of(points - site)  # noqa: E731
    lo, hi = max(track.start, t_start), min(track.end, t_end)
    if hi < lo:
        return np.zeros(0)
    ts = np.linspace(lo, hi, max(2, math.ceil((hi - lo) / (period / 8)) + 1))
    alpha = np.unwrap(azimuth(track.position(ts)))
    g = (ts - phase) / period - alpha / TWO_PI
    j = np.arange(math.ceil(g[0]), math.floor(g[-1]) + 1)
    t = np.interp(j, g, ts)
    for _ in range(3):  # refine on the exact azimuth, on the branch of the unwrapped samples
        exact = azimuth(track.position(t))
        a = exact + TWO_PI * np.round((np.interp(t, ts, alpha) - exact) / TWO_PI)
        t = phase + period * (j + a / TWO_PI)
    return t[(t >= lo) & (t <= hi)]


def simulate(
    key: jax.Array,
    scene: Scene,
    tracks,
    true_biases,
    sensors: Scans | None = None,
    *,
    t_start: float = -np.inf,
    t_end: float = np.inf,
    outlier_probability: float = 0.0,
    outlier_range_km: float = 2.0,
    outlier_azimuth_deg: float = 2.0,
    altitude=None,
    sites=None,
) -> tuple[Plots, Truth]:
    """Simulate the plots of every radar of `scene` on every track.

    **Arguments:**

    - `key`: a `jax.random` key; the only source of randomness.
    - `scene`: the radars (positions, σ_range, σ_azimuth and coverage: minimum and maximum range,
      antenna heights for the horizon; `n` is not used: counts follow from the scans).
    - `tracks`: a `Track` or a sequence of them (one per aircraft).
    - `true_biases`: the radars' true biases (what the plots carry; named apart from the kinds
      an estimator is asked for, `biases=` elsewhere): an (M,) array of azimuth biases (rad), or
      a mapping {kind: (M,) or scalar} of any of "azimuth" (rad), "range" (km), "gain" (1),
      "time" (s).
    - `sensors`: the radars' `Scans` (scan periods, phases, detection probabilities; default 5 s
      scans, phase 0, always detected).
    - `t_start`, `t_end`: only plots detected within this window, s.
    - `outlier_probability`: chance that a plot is a gross error, offset by 1–2 × `outlier_range_km`
      in range and 1–2 × `outlier_azimuth_deg` in azimuth, random signs.
    - `altitude`: the aircraft's altitude, km (one value, or one per track): the radars then
      measure slant ranges from their antenna heights (`scene.height`) over the curved Earth
      (`azacc.slant_range`), see only within the radar horizon, and the plots carry the
      altitude. None: ranges on the plane, no horizon.
    - `sites`: the radars' `RadarSites` for a geodetic scene: each radar then measures from its
      own site and north on the ellipsoid, exactly (slant ranges with `altitude`, geodesic
      distances without), as a real radar writes its plots; None: eq. (1) on the plane.

    **Returns:**

    `(plots, truth)`, the plots sorted by their time stamps.
    """
    tracks = (tracks,) if isinstance(tracks, Track) else tuple(tracks)
    m = scene.num_radars
    sensors = (Scans.make(scene) if sensors is None else sensors).per_radar(m)
    values = bias_values(true_biases, m, scene.names)
    if not 0 <= outlier_probability < 1:
        raise ValueError("outlier_probability must lie in [0, 1)")
    pos = np.asarray(scene.positions, dtype=np.float64)
    rows_t, rows_k, rows_a = [], [], []
    for ac, track in enumerate(tracks):
        for k in range(m):
            azimuth = None if sites is None else _sweep_azimuth(sites, k)
            t = detection_times(
                track, pos[k], sensors.scan_period[k], sensors.phase[k], t_start, t_end, azimuth
            )
            rows_t.append(t)
            rows_k.append(np.full(t.size, k))
            rows_a.append(np.full(t.size, ac))
    t = np.concatenate(rows_t)
    k = np.concatenate(rows_k).astype(int)
    ac = np.concatenate(rows_a).astype(int)
    true = np.empty((t.size, 2))
    for a, track in enumerate(tracks):
        true[ac == a] = track.position(t[ac == a])

    kd, kr, ka, ko, ks = jr.split(key, 5)
    n = t.size
    alt = None
    if altitude is not None:
        alt = np.broadcast_to(np.asarray(altitude, np.float64), (len(tracks),))
        if not (np.isfinite(alt).all() and (alt >= 0).all()):
            raise ValueError("altitude must be finite and ≥ 0 km")
        alt = alt[ac]
    sees = seen_from(scene, k, true - pos[k], alt)
    detected = _draw(jr.uniform, kd, (n,)) < sensors.p_detect[k]
    heights = np.asarray(scene.height, np.float64)
    if sites is None:
        rng, az = polar(true, k, pos, heights, alt, values)
    else:
        rng, az = biased(*sites.measure(k, true, alt), k, values)
    w = _draw(jr.normal, kr, (n, 2))
    rng = rng + np.asarray(scene.sigma_range, dtype=np.float64)[k] * w[:, 0]
    az = az + np.asarray(scene.sigma_azimuth, dtype=np.float64)[k] * w[:, 1]
    outlier = _draw(jr.uniform, ko, (n,)) < outlier_probability
    mag = 1 + _draw(jr.uniform, ka, (n, 2))
    sign = np.where(_draw(lambda key, shape: jr.bernoulli(key, 0.5, shape), ks, (n, 2)), 1.0, -1.0)
    rng = rng + outlier * sign[:, 0] * mag[:, 0] * outlier_range_km
    az = az + outlier * sign[:, 1] * mag[:, 1] * math.radians(outlier_azimuth_deg)
    stamp = t + values["time"][k]  # a radar τ_k late stamps the plot of instant t as t + τ_k
    keep = sees & detected
    order = np.argsort(stamp[keep], kind="stable")

    def pick(a):
        return a[keep][order]

    plots = Plots(
        pick(stamp),
        pick(k),
        np.maximum(pick(rng), 0.0),
        pick(az) % TWO_PI,
        pick(ac),
        scene.names,
        tuple(str(i + 1) for i in range(len(tracks))),
        altitude=None if altitude is None else pick(alt),
    )
    return plots, Truth(values["azimuth"].copy(), pick(true), pick(outlier), tracks, values)


def simulate_reports(
    key: jax.Array,
    tracks,
    *,
    sigma: float = 0.01,
    period: float = 1.0,
    p_detect: float = 1.0,
    t_start: float = -np.inf,
    t_end: float = np.inf,
    altitude=None,
    sites=None,
) -> Reports:
    """Simulate reference reports (ADS-B) of every track: what `Plots.reference` holds.

    Each aircraft reports its position every `period` s from a random phase, with probability
    `p_detect` of each report reaching the ground, and an error of `sigma` km per axis (east,
    north; NACp 10 is about 4 m, NACp 8 about 38 m: `azacc.Reports`' table). The aircraft are
    named as `simulate` names them ("1", "2", …, one per track in order), so the reports go with
    the plots of the same tracks. With `sites` (a geodetic scene's `RadarSites`) the positions
    are WGS-84 latitude and longitude on the sites' tangent plane, as CAT021 carries them; else
    x, y km on the plane. `altitude` (km, one or one per track) is carried, not fitted.
    """
    tracks = (tracks,) if isinstance(tracks, Track) else tuple(tracks)
    if not (math.isfinite(sigma) and sigma > 0):
        raise ValueError(f"sigma must be finite and > 0 km, got {sigma:g}")
    if not (math.isfinite(period) and period > 0):
        raise ValueError(f"period must be finite and > 0 s, got {period:g}")
    if not 0 < p_detect <= 1:
        raise ValueError(f"p_detect must lie in (0, 1], got {p_detect:g}")
    k_phase, k_keep, k_noise = jr.split(key, 3)
    phases = np.asarray(jr.uniform(k_phase, (len(tracks),)), np.float64) * period
    times, aircraft = [], []
    for a, track in enumerate(tracks):
        lo, hi = max(track.start, t_start), min(track.end, t_end)
        if hi < lo:
            continue
        t0 = track.start + phases[a]
        t = t0 + period * np.arange(math.ceil((lo - t0) / period), math.floor((hi - t0) / period) + 1)
        times.append(t)
        aircraft.append(np.full(t.size, a))
    t = np.concatenate(times) if times else np.zeros(0)
    ac = np.concatenate(aircraft).astype(int) if aircraft else np.zeros(0, int)
    keep = _draw(jr.uniform, k_keep, (t.size,)) < p_detect
    t, ac = t[keep], ac[keep]
    true = np.empty((t.size, 2))
    for a, track in enumerate(tracks):
        true[ac == a] = track.position(t[ac == a])
    xy = true + sigma * _draw(jr.normal, k_noise, (t.size, 2))
    order = np.argsort(t, kind="stable")
    t, ac, xy = t[order], ac[order], xy[order]
    alt = None
    if altitude is not None:
        alt = np.broadcast_to(np.asarray(altitude, np.float64), (len(tracks),))[ac]
    ids = tuple(str(i + 1) for i in range(len(tracks)))
    if sites is None:
        return Reports(t, ac, ids, xy, np.full(t.size, float(sigma)), "plane", alt)
    lat, lon = sites.plane.to_geodetic(xy)
    position = np.stack([np.atleast_1d(lat), np.atleast_1d(lon)], -1).reshape(-1, 2)
    return Reports(t, ac, ids, position, np.full(t.size, float(sigma)), "wgs84", alt)


def _sweep_azimuth(sites, k: int):
    """Radar k's own azimuth of points on the plane (the geodesic's, from its north)."""
    return lambda points: sites.measure(np.full(len(points), k), points)[1]


# Random traffic (`simulate_traffic`, `azacc simulate`): what is drawn where the caller gives nothing.
AZIMUTH_BIAS_SPREAD = KINDS["azimuth"].simulated_spread  # rad: azimuth biases not given ~ N(0, this)
DEFAULT_SCAN_PERIOD = 5.0  # s, for radars whose scans no scenario gives
DEFAULT_P_DETECT = 0.9
BYTES_PER_CANDIDATE = 40 * 8  # the simulator's arrays per candidate detection, a few copies of them


def draw_biases(key: jax.Array, num_radars: int, given=None) -> dict[str, np.ndarray]:
    """Every kind's true biases {kind: (M,)} in library units (rad, km, 1, s) for a simulation.

    **Arguments:**

    - `key`: a `jax.random` key, for the azimuth biases not given.
    - `num_radars`: M.
    - `given`: {kind: {radar index: value in library units}}, the biases the caller fixes.

    **Returns:**

    The biases not given of each kind drawn from N(0, its `simulated_spread`: azimuth 0.1°), 0
    for the kinds without one.
    """
    values = {kind: np.zeros(num_radars) for kind in KINDS}
    drawn = [kind for kind in KINDS.values() if kind.simulated_spread > 0]
    keys = [key] if len(drawn) == 1 else list(jr.split(key, len(drawn)))
    for kind, part in zip(drawn, keys):
        values[kind.name] = kind.simulated_spread * np.asarray(jr.normal(part, (num_radars,)), np.float64)
    for kind, entries in (given or {}).items():
        for k, value in entries.items():
            values[kind][k] = value
    return values


def simulation_scans(scene: Scene, base: Scans | None = None, *, scan_period=None, p_detect=None) -> Scans:
    """The radars' scans for a simulation.

    **Arguments:**

    - `scene`: the radars.
    - `base`: their scans as a scenario gives them, or None (5 s scans, detected with
      probability 0.9).
    - `scan_period`: every radar's scan period, s, replacing `base`'s (None: `base`'s).
    - `p_detect`: every radar's detection probability, replacing `base`'s (None: `base`'s).

    **Returns:**

    The `Scans`. Radars do not start their scans together: unless `base` gives the phases (and
    no `scan_period` replaces its periods), they are spread over one period. A `ValueError`
    names a radar's bad value.
    """
    if scan_period is None:
        scan_period = DEFAULT_SCAN_PERIOD if base is None else base.scan_period
        keep_phase = base is not None
    else:
        keep_phase = False
    if p_detect is None:
        p_detect = DEFAULT_P_DETECT if base is None else base.p_detect
    if keep_phase:
        phase = base.phase
    else:
        phase = np.asarray(scan_period) * np.arange(scene.num_radars) / scene.num_radars
    return Scans.make(scene, scan_period=scan_period, phase=phase, p_detect=p_detect)


@dataclasses.dataclass(frozen=True)
class RandomTraffic:
    """Random straight traffic: `aircraft` tracks, each starting at a uniform point of `box`
    (xmin, xmax, ymin, ymax) km on a uniform heading, flying `speed` km/s for `duration` s; the
    plots and reports stamped from `start` s on (the tracks themselves start at 0)."""

    aircraft: int
    box: tuple[float, float, float, float]
    speed: float
    duration: float
    start: float = 0.0

    def tracks(self, key: jax.Array) -> list[Track]:
        """The tracks drawn with `key` (a `jax.random` key): a list of `Track`s, one per
        aircraft, from 0 to `duration` s, positions km."""
        box = self.box
        draws = np.asarray(jr.uniform(key, (self.aircraft, 3)))
        tracks = []
        for u in draws:
            start = np.array([box[0] + u[0] * (box[1] - box[0]), box[2] + u[1] * (box[3] - box[2])])
            heading = TWO_PI * u[2]
            velocity = self.speed * np.array([math.sin(heading), math.cos(heading)])
            tracks.append(Track.straight(start, velocity, self.duration))
        return tracks

    def check_memory(self, num_radars: int, sensors: Scans, fix: str) -> None:
        """A `ValueError` when simulating the traffic would not fit in memory.

        **Arguments:**

        - `num_radars`: the radars that see it.
        - `sensors`: their `Scans` (the shortest scan period, s, bounds the plots).
        - `fix`: what the message tells the user to change.
        """
        expected = self.aircraft * num_radars * self.duration / float(np.min(sensors.scan_period))
        check_memory(expected * BYTES_PER_CANDIDATE, f"simulating about {expected:,.0f} plots", fix)


def check_nacp(nacp: int, name: str = "nacp") -> None:
    """A `ValueError` unless ADS-B reports of NACp `nacp` are ones the estimator uses (8 to 11);
    `name`: what the message calls the value."""
    if not MIN_NACP <= nacp <= max(NACP_EPU_M):
        raise ValueError(f"{name} must be a NACp from {MIN_NACP} to {max(NACP_EPU_M)}, got {nacp}")


@dataclasses.dataclass(frozen=True, repr=False)
class TrafficSimulation(ShortRepr):
    """What `simulate_traffic` made: the `plots` and their `truth` (`Truth`: every kind's true
    biases, the tracks, which plots are gross outliers), the radars' `sensors`, the `traffic`
    asked, and the ADS-B `reports` (None without; of NACp `nacp`, from the ground station
    `adsb_source` SAC/SIC). `names`: the radars'."""

    names: tuple[str, ...]
    plots: Plots
    truth: Truth
    sensors: Scans
    traffic: RandomTraffic
    outlier_probability: float = 0.0
    reports: Reports | None = None
    nacp: int | None = None
    adsb_source: tuple[int, int] = ADSB_SOURCE

    def plots_per_radar(self) -> np.ndarray:
        """(M,) the plots of each radar."""
        return np.bincount(self.plots.radar, minlength=len(self.names))

    def truth_document(self, seed: int, outlier_rows) -> dict:
        """The truth as JSON-ready data (the truth file beside the plots).

        **Arguments:**

        - `seed`: the seed the simulation's key was made from, recorded.
        - `outlier_rows`: each gross outlier's row in the plots file (its line, or its record's
          byte offset, or its frame), as the file's reader numbers it.

        **Returns:**

        `seed`; `biases_deg` (the azimuth biases, degrees) and `biases` (per radar every kind
        in its file unit); `scan_period_s` per radar; `outlier_rows`; `adsb` (the reports' count,
        NACp and SAC/SIC, or None); and `tracks`: per aircraft its `times_s` (from `start`) and
        `points_km`.
        """
        values, start = self.truth.kinds, self.traffic.start
        return {
            "seed": seed,
            "biases_deg": {n: math.degrees(b) for n, b in zip(self.names, values["azimuth"])},
            "biases": {
                n: {spec.file_key(): float(spec.to_file(values[kind][k])) for kind, spec in KINDS.items()}
                for k, n in enumerate(self.names)
            },
            "scan_period_s": dict(zip(self.names, map(float, self.sensors.scan_period))),
            "outlier_rows": [int(r) for r in outlier_rows],
            "adsb": None
            if self.reports is None
            else {"reports": len(self.reports), "nacp": self.nacp, "sac_sic": list(self.adsb_source)},
            "tracks": [
                {
                    "aircraft": str(i + 1),
                    "times_s": (t.times + start).tolist(),
                    "points_km": t.points.tolist(),
                }
                for i, t in enumerate(self.truth.tracks)
            ],
        }

    def counts(self) -> dict:
        """{"plots": all plots, "plots_per_radar": {name: its plots}}, JSON-ready."""
        counts = self.plots_per_radar()
        return {"plots": len(self.plots), "plots_per_radar": {n: int(c) for n, c in zip(self.names, counts)}}

    def summary(self, name: str, seed: int) -> str:
        """The simulation as text, two-space indented after its first line.

        **Arguments:**

        - `name`: the scenario's name; `seed`: the seed the key was made from.

        **Returns:**

        Lines: the plots, aircraft and duration; per radar its plots, scan period (s) and true
        biases in their display units (azimuth, and every other kind not 0 for some radar); the
        gross outliers (when any could be drawn) and the ADS-B reports (when simulated).
        """
        values, sensors, traffic = self.truth.kinds, self.sensors, self.traffic
        counts = self.plots_per_radar()
        shown = [k for k in KINDS if k == "azimuth" or np.any(values[k] != 0)]
        lines = [
            f"{name}: {len(self.plots):,} plots of {traffic.aircraft} aircraft over {traffic.duration:g} s "
            f"(seed {seed})",
            f"  {'radar':<8}{'plots':>7}{'scan, s':>9}"
            + "".join(f"{'true ' + KINDS[k].heading():>19}" for k in shown),
        ]
        for k, radar in enumerate(self.names):
            lines.append(
                f"  {radar:<8}{counts[k]:>7}{sensors.scan_period[k]:>9.3g}"
                + "".join(f"{to_display(kind, values[kind][k]):>+19.4f}" for kind in shown)
            )
        if self.outlier_probability > 0:
            lines.append(f"  {int(self.truth.outlier.sum())} gross outliers")
        if self.reports is not None:
            sac, sic = self.adsb_source
            lines.append(
                f"  {len(self.reports):,} ADS-B reports (CAT021, NACp {self.nacp}, SAC/SIC {sac}/{sic})"
            )
        return "\n".join(lines)


def simulate_traffic(
    key: jax.Array,
    scene: Scene,
    traffic: RandomTraffic,
    sensors: Scans,
    *,
    true_biases=None,
    outlier_probability: float = 0.0,
    altitude: float | None = None,
    sites=None,
    nacp: int | None = None,
    adsb_source: tuple[int, int] = ADSB_SOURCE,
) -> TrafficSimulation:
    """Simulate the plots of random straight traffic, and its ADS-B reports.

    **Arguments:**

    - `key`: a `jax.random` key, the only source of randomness: split into the biases' key, the
      tracks' and the plots'; the reports' is folded from it.
    - `scene`, `sensors`: the radars and their `Scans`.
    - `traffic`: the `RandomTraffic` to draw.
    - `true_biases`: {kind: {radar index: value}} the true biases fixed, library units (rad, km,
      1, s); the others drawn (`draw_biases`).
    - `outlier_probability`, `altitude` (km), `sites`: as `simulate` takes them.
    - `nacp`: the aircraft also broadcast ADS-B with the position errors of this NACp (8 to 11;
      None: no reports), from the ground station `adsb_source` (SAC, SIC).

    **Returns:**

    A `TrafficSimulation`, its plots and reports stamped from `traffic.start` s.
    """
    if nacp is not None:
        check_nacp(nacp)
    k_bias, k_tracks, k_sim = jr.split(key, 3)
    values = draw_biases(k_bias, scene.num_radars, true_biases)
    tracks = traffic.tracks(k_tracks)
    plots, truth = simulate(
        k_sim,
        scene,
        tracks,
        values,
        sensors,
        outlier_probability=outlier_probability,
        altitude=altitude,
        sites=sites,
    )
    reports = None
    if nacp is not None:
        sigma = float(sigma_from_nacp(nacp))
        reports = simulate_reports(jr.fold_in(key, 21), tracks, sigma=sigma, altitude=altitude, sites=sites)
    if traffic.start:
        plots = dataclasses.replace(plots, time=plots.time + traffic.start)
        if reports is not None:
            reports = dataclasses.replace(reports, time=reports.time + traffic.start)
    return TrafficSimulation(
        scene.names, plots, truth, sensors, traffic, outlier_probability, reports, nacp, adsb_source
    )
