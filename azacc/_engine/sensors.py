"""How the sensors sample: the radars' scans, and reference sensors (ADS-B, multilateration).

One description serves the model (eq. (5) for real schedules), the simulator and the scenario
reader. Where a radar sees (maximum and minimum range, antenna height for the horizon) belongs
to the `Scene`, since the model's coverage uses it too.
"""

import math
from typing import NamedTuple

import jax
import numpy as np


class Scans(NamedTuple):
    """Rotating radars: scan periods (M,) s, the observation window s (for the model's real
    schedules; None where only the simulator uses the scans), phases (M,) s (when each beam
    points north) and detection probabilities (M,). Scalars apply to every radar.

    As the schedule of the model's question (`schedule=` of `bias_covariance`, `evaluate_grid`,
    `stream_grid`: eq. (5) at the instants the beams sweep a zone) it needs its `window`.
    `Scans.make(scene, ...)` broadcasts and checks them; `Sensors` is the same class under the
    simulator's former name.
    """

    scan_period: object
    window: float | None = None
    phase: object = 0.0
    p_detect: object = 1.0

    @classmethod
    def make(cls, scene, scan_period=5.0, phase=0.0, p_detect=1.0, window=None) -> "Scans":
        """Per-radar NumPy arrays of the settings for `scene`, checked: a clear `ValueError`
        naming the radar."""
        m = scene.num_radars
        period, ph, p_d = (
            np.broadcast_to(np.asarray(v, dtype=np.float64), (m,)).copy()
            for v in (scan_period, phase, p_detect)
        )
        check_scans(period, window, p_d, ph, scene.names)
        return cls(period, None if window is None else float(window), ph, p_d)

    def __repr__(self) -> str:
        def span(value, unit):
            if isinstance(value, jax.core.Tracer):
                return "traced"
            v = np.asarray(value, dtype=np.float64).ravel()
            lo, hi = (float(v.min()), float(v.max())) if v.size else (math.nan, math.nan)
            return f"{lo:g}{unit}" if lo == hi else f"{lo:g}–{hi:g}{unit}"

        window = "none" if self.window is None else span(self.window, " s")
        return (
            f"Scans(scan periods {span(self.scan_period, ' s')}, window {window}, "
            f"phases {span(self.phase, ' s')}, P_d {span(self.p_detect, '')})"
        )

    def per_radar(self, m: int) -> "Scans":
        """The settings as (M,) float64 NumPy arrays (scalars broadcast)."""
        period, phase, p_d = (
            np.broadcast_to(np.asarray(v, dtype=np.float64), (m,))
            for v in (self.scan_period, self.phase, self.p_detect)
        )
        return Scans(period, self.window, phase, p_d)


Sensors = Scans


def check_scans(scan_period, window, p_detect, phase=0.0, names=None) -> None:
    """Scan periods finite and > 0 s, P_d in (0, 1], phases finite, and the window (unless None)
    finite, > 0 s and holding a scan of every radar; checked when the values are concrete (a
    ValueError naming the setting and the first radar that breaks it, by its name in `names`)."""
    if any(isinstance(v, jax.core.Tracer) for v in (scan_period, window, p_detect, phase)):
        return
    settings = {"scan_period": scan_period, "p_detect": p_detect, "phase": phase}
    rules = {
        "scan_period": (lambda v: np.isfinite(v) & (v > 0), "a finite number of seconds > 0"),
        "p_detect": (lambda v: (v > 0) & (v <= 1), "a probability in (0, 1]"),
        "phase": (np.isfinite, "a finite number of seconds"),
    }
    for name, (ok, rule) in rules.items():
        values = np.atleast_1d(np.asarray(settings[name], dtype=np.float64))
        bad = np.flatnonzero(~ok(values))
        if bad.size:
            who = repr(names[bad[0]]) if names is not None and values.size == len(names) else bad[0]
            raise ValueError(f"Scans: {name} of radar {who} must be {rule}, got {values[bad[0]]:g}")
    if window is None:
        return
    if not (np.isfinite(window) and window > 0):
        raise ValueError(f"Scans: window must be a finite number of seconds > 0, got {window!r}")
    if np.any(np.floor(window / np.asarray(scan_period)) < 1):
        raise ValueError("the window must hold at least one scan of every radar")


# What a reference sensor's position error and report count can be: 1 cm (a surveyed
# transponder) to 10,000 km (a reference that adds nothing), and a billion reports in a window.
REFERENCE_SIGMA_KM = (1e-5, 1e4)
REFERENCE_MAX_REPORTS = 1e9


class Reference(NamedTuple):
    """A reference sensor (ADS-B, multilateration): it reports the aircraft's position with an
    isotropic error `sigma_position` km (1σ per axis), `n` times over the observation window, and
    carries no bias of its own. It fixes what the radars alone cannot: a common translation, a
    common time offset."""

    sigma_position: float
    n: float

    def weight(self) -> float:
        """n / σ², the information on the position it adds, 1/km²."""
        return self.n / self.sigma_position**2

    @classmethod
    def checked(cls, sigma_position, n) -> "Reference":
        """A `Reference` with σ > 0 km and n > 0 (finite), or a clear ValueError."""
        sigma_position, n = float(sigma_position), float(n)
        if not (math.isfinite(sigma_position) and sigma_position > 0):
            raise ValueError(f"Reference: sigma_position must be finite and > 0 km, got {sigma_position:g}")
        lo, hi = REFERENCE_SIGMA_KM
        if not lo <= sigma_position <= hi:
            raise ValueError(
                f"Reference: sigma_position {sigma_position:g} km is outside what a reference sensor has "
                f"({lo:g}–{hi:g} km: from a surveyed transponder to one that adds nothing); check its unit"
            )
        if not (math.isfinite(n) and 0 < n <= REFERENCE_MAX_REPORTS):
            raise ValueError(
                f"Reference: n must be > 0 and at most {REFERENCE_MAX_REPORTS:g} (reports in the window), got {n:g}"
            )
        return cls(sigma_position, n)
