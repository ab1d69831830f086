"""Simulated radar plots: the nonlinear measurement equation (1) in polar form.

Radar k rotates with period T_k; its beam points north at the instants φ_k + j T_k and sweeps
clockwise, so it sees a target at azimuth a at φ_k + (j + a / 2π) T_k. It detects with
probability P_d,k within its maximum range, and measures

    range   ρ = |x − p_k| + σ_r,k w¹
    azimuth a = azimuth(x − p_k) + Δ_k + σ_A,k w²   (clockwise from north, wrapped into [0, 2π))

so a positive bias Δ_k means the radar reports azimuths larger (clockwise) than the truth. All
randomness comes from the explicit `jax.random` key.
"""

import dataclasses
import math

import jax
import jax.random as jr
import numpy as np

from ._earth import slant_range
from ._plots import Plots
from ._scene import Scene
from ._tracks import Track

TWO_PI = 2 * math.pi


@dataclasses.dataclass(frozen=True)
class Sensors:
    """How each radar samples: scan period (s), phase (s), detection probability, maximum range (km).

    Scalars are broadcast to every radar.
    """

    scan_period: np.ndarray
    phase: np.ndarray
    p_detect: np.ndarray
    max_range: np.ndarray

    @classmethod
    def make(cls, scene: Scene, scan_period=5.0, phase=0.0, p_detect=1.0, max_range=np.inf) -> "Sensors":
        m = scene.num_radars
        values = {}
        for name, v in (("scan_period", scan_period), ("phase", phase), ("p_detect", p_detect), ("max_range", max_range)):
            arr = np.broadcast_to(np.asarray(v, dtype=np.float64), (m,)).copy()
            values[name] = arr
        for k, name in enumerate(scene.names):
            if not (np.isfinite(values["scan_period"][k]) and values["scan_period"][k] > 0):
                raise ValueError(f"Sensors: scan_period of radar {name!r} must be > 0 s")
            if not (0 < values["p_detect"][k] <= 1):
                raise ValueError(f"Sensors: p_detect of radar {name!r} must lie in (0, 1]")
            if not values["max_range"][k] > 0:
                raise ValueError(f"Sensors: max_range of radar {name!r} must be > 0 km")
        return cls(**values)


@dataclasses.dataclass(frozen=True)
class Truth:
    """What the simulation knows: true biases (M,) rad; per plot the true position (N, 2) km,
    whether it was made a gross outlier; and the tracks."""

    biases: np.ndarray
    positions: np.ndarray
    outlier: np.ndarray
    tracks: tuple[Track, ...]


def azimuth_of(d) -> np.ndarray:
    """Azimuth of offsets d (..., 2) = (east, north): clockwise from north, in [0, 2π)."""
    return np.arctan2(d[..., 0], d[..., 1]) % TWO_PI


def detection_times(track: Track, site, period: float, phase: float, t_start: float, t_end: float) -> np.ndarray:
    """Instants at which a clockwise-sweeping radar at `site` sees the aircraft, within both spans.

    The beam has swept g(t) = (t − φ)/T − α(t)/2π times past the target, α the target's azimuth
    unwrapped along the track; detections are the instants where g is an integer. Unwrapping
    keeps a target that crosses north from being seen twice, or missed, in one scan. (g
    increases as long as the beam outruns the target's angular motion, i.e. beyond a few hundred
    metres from the radar.)
    """
    lo, hi = max(track.start, t_start), min(track.end, t_end)
    if hi < lo:
        return np.zeros(0)
    ts = np.linspace(lo, hi, max(2, math.ceil((hi - lo) / (period / 8)) + 1))
    alpha = np.unwrap(azimuth_of(track.position(ts) - site))
    g = (ts - phase) / period - alpha / TWO_PI
    j = np.arange(math.ceil(g[0]), math.floor(g[-1]) + 1)
    t = np.interp(j, g, ts)
    for _ in range(3):  # refine on the exact azimuth, on the branch of the unwrapped samples
        exact = azimuth_of(track.position(t) - site)
        a = exact + TWO_PI * np.round((np.interp(t, ts, alpha) - exact) / TWO_PI)
        t = phase + period * (j + a / TWO_PI)
    return t[(t >= lo) & (t <= hi)]


def simulate(
    key: jax.Array,
    scene: Scene,
    tracks,
    biases,
    sensors: Sensors | None = None,
    *,
    t_start: float = -np.inf,
    t_end: float = np.inf,
    outlier_probability: float = 0.0,
    outlier_range_km: float = 2.0,
    outlier_azimuth_deg: float = 2.0,
    altitude=None,
) -> tuple[Plots, Truth]:
    """Simulate the plots of every radar of `scene` on every track.

    **Arguments:**

    - `key`: a `jax.random` key; the only source of randomness.
    - `scene`: the radars (positions, σ_range, σ_azimuth; `n` is not used: counts follow from
      the scans).
    - `tracks`: a `Track` or a sequence of them (one per aircraft).
    - `biases`: the radars' true azimuth biases Δ_k, (M,) rad.
    - `sensors`: scan periods, phases, detection probabilities and maximum ranges (default: 5 s
      scans, phase 0, always detected, unlimited range).
    - `t_start`, `t_end`: only plots within this window, s.
    - `outlier_probability`: chance that a plot is a gross error, offset by 1–2 × `outlier_range_km`
      in range and 1–2 × `outlier_azimuth_deg` in azimuth, random signs.
    - `altitude`: the aircraft's altitude, km (one value, or one per track): the radars then
      measure slant ranges from their antenna heights (`scene.height`) over the curved Earth
      (`azacc.slant_range`), and the plots carry the altitude. None: ranges on the plane.

    **Returns:**

    `(plots, truth)`, the plots sorted by time.
    """
    tracks = (tracks,) if isinstance(tracks, Track) else tuple(tracks)
    sensors = Sensors.make(scene) if sensors is None else sensors
    biases = np.broadcast_to(np.asarray(biases, dtype=np.float64), (scene.num_radars,))
    if not np.isfinite(biases).all():
        raise ValueError("biases must be finite (rad)")
    if not 0 <= outlier_probability < 1:
        raise ValueError("outlier_probability must lie in [0, 1)")
    pos = np.asarray(scene.positions, dtype=np.float64)
    rows_t, rows_k, rows_a = [], [], []
    for ac, track in enumerate(tracks):
        for k in range(scene.num_radars):
            t = detection_times(track, pos[k], sensors.scan_period[k], sensors.phase[k], t_start, t_end)
            rows_t.append(t)
            rows_k.append(np.full(t.size, k))
            rows_a.append(np.full(t.size, ac))
    t = np.concatenate(rows_t)
    k = np.concatenate(rows_k).astype(int)
    ac = np.concatenate(rows_a).astype(int)
    true = np.empty((t.size, 2))
    for a, track in enumerate(tracks):
        true[ac == a] = track.position(t[ac == a])
    d = true - pos[k]
    true_range = np.hypot(d[:, 0], d[:, 1])

    kd, kr, ka, ko, ks = jr.split(key, 5)
    n = t.size
    detected = np.asarray(jr.uniform(kd, (n,))) < sensors.p_detect[k]
    visible = detected & (true_range <= sensors.max_range[k])
    w = np.asarray(jr.normal(kr, (n, 2)))
    sr = np.asarray(scene.sigma_range, dtype=np.float64)[k]
    sa = np.asarray(scene.sigma_azimuth, dtype=np.float64)[k]
    if altitude is not None:
        alt = np.broadcast_to(np.asarray(altitude, np.float64), (len(tracks),))
        if not (np.isfinite(alt).all() and (alt >= 0).all()):
            raise ValueError("altitude must be finite and ≥ 0 km")
        alt = alt[ac]
        measured = np.asarray(slant_range(true_range, np.asarray(scene.height, np.float64)[k], alt))
    else:
        measured = true_range
    rng = measured + sr * w[:, 0]
    az = azimuth_of(d) + biases[k] + sa * w[:, 1]
    outlier = np.asarray(jr.uniform(ko, (n,))) < outlier_probability
    mag = 1 + np.asarray(jr.uniform(ka, (n, 2)))
    sign = np.where(np.asarray(jr.bernoulli(ks, 0.5, (n, 2))), 1.0, -1.0)
    rng = rng + outlier * sign[:, 0] * mag[:, 0] * outlier_range_km
    az = az + outlier * sign[:, 1] * mag[:, 1] * math.radians(outlier_azimuth_deg)
    keep = visible
    order = np.argsort(t[keep], kind="stable")

    def pick(a):
        return a[keep][order]

    plots = Plots(pick(t), pick(k), np.maximum(pick(rng), 0.0), pick(az) % TWO_PI, pick(ac), scene.names,
                  tuple(str(i + 1) for i in range(len(tracks))), altitude=None if altitude is None else pick(alt))  # fmt: skip
    return plots, Truth(biases.copy(), pick(true), pick(outlier), tracks)
