"""Aircraft tracks: piecewise-straight, constant speed on each leg."""

import numpy as np


class Track:
    """A piecewise-linear trajectory on the tangent plane.

    Build one with `Track.straight`, `Track.from_legs` or `Track.from_waypoints`. The aircraft
    exists from the first knot's time to the last; between knots it flies straight at constant
    speed (turns are instantaneous at the knots).

    **Fields:** `times` (K,) s, increasing; `points` (K, 2) km.
    """

    def __init__(self, times, points):
        times = np.asarray(times, dtype=np.float64)
        points = np.asarray(points, dtype=np.float64)
        if times.ndim != 1 or times.size < 2 or points.shape != (times.size, 2):
            raise ValueError(
                f"a track needs K ≥ 2 times and (K, 2) points; got {times.shape} and {points.shape}"
            )
        if not (np.isfinite(times).all() and np.isfinite(points).all()):
            raise ValueError("track times and points must be finite")
        if np.any(np.diff(times) <= 0):
            raise ValueError("track times must increase strictly")
        self.times, self.points = times, points

    @classmethod
    def straight(cls, start, velocity, duration: float, t0: float = 0.0) -> "Track":
        """From `start` (2,) km at time `t0` s with `velocity` (2,) km/s for `duration` s."""
        start, velocity = np.asarray(start, float), np.asarray(velocity, float)
        return cls([t0, t0 + duration], [start, start + duration * velocity])

    @classmethod
    def from_legs(cls, start, velocities, durations, t0: float = 0.0) -> "Track":
        """Legs flown one after another: `velocities` (L, 2) km/s for `durations` (L,) s."""
        velocities = np.asarray(velocities, float).reshape(-1, 2)
        durations = np.asarray(durations, float).reshape(-1)
        if durations.shape[0] != velocities.shape[0] or np.any(durations <= 0):
            raise ValueError("from_legs needs one positive duration per velocity")
        steps = velocities * durations[:, None]
        points = np.vstack([np.asarray(start, float), np.asarray(start, float) + np.cumsum(steps, axis=0)])
        return cls(t0 + np.concatenate([[0.0], np.cumsum(durations)]), points)

    @classmethod
    def from_waypoints(cls, points, speed, t0: float = 0.0) -> "Track":
        """Through `points` (K, 2) km at `speed` km/s (a scalar, or one per leg)."""
        points = np.asarray(points, float)
        lengths = np.hypot(*np.diff(points, axis=0).T)
        speed = np.broadcast_to(np.asarray(speed, float), lengths.shape)
        if np.any(speed <= 0) or np.any(lengths <= 0):
            raise ValueError("waypoints must be distinct and speeds positive")
        return cls(t0 + np.concatenate([[0.0], np.cumsum(lengths / speed)]), points)

    @property
    def start(self) -> float:
        return float(self.times[0])

    @property
    def end(self) -> float:
        return float(self.times[-1])

    def position(self, t) -> np.ndarray:
        """Positions at times `t` (any shape) within [start, end], km; shape t.shape + (2,)."""
        t = np.asarray(t, float)
        return np.stack(
            [np.interp(t, self.times, self.points[:, 0]), np.interp(t, self.times, self.points[:, 1])], -1
        )

    def leg_of(self, t) -> np.ndarray:
        """Index of the leg flown at each time `t`."""
        return np.clip(
            np.searchsorted(self.times, np.asarray(t, float), side="right") - 1, 0, len(self.times) - 2
        )
