"""Reference reports: aircraft positions from a sensor without biases of its own (ADS-B, CAT021),
the reference that registration is made against.

A report gives an aircraft's horizontal position at an instant with a stated accuracy: ADS-B's
navigation accuracy category NACp bounds the horizontal position error (95 %), from which each
report's σ per axis follows (`NACP_EPU_M`, `sigma_from_nacp`). Reports are associated with the
radars' plots of the same aircraft by its identifier (the Mode S address, I021/080 ↔ I048/220:
the same six hex digits) and time; `estimate_biases` then fits each leg to the plots and the
reports together, so that the reports fix what the radars alone cannot (a common translation,
a common time offset).
"""

import dataclasses
import math

import numpy as np

from .._results import ShortRepr

# NACp → the 95 % bound on the horizontal position error (EPU), m (RTCA DO-260B, table 2-14);
# NACp 0 (unknown, ≥ 10 NM) has no bound.
NACP_EPU_M = {
    1: 18520.0,  # < 10 NM
    2: 7408.0,  # < 4 NM
    3: 3704.0,  # < 2 NM
    4: 1852.0,  # < 1 NM
    5: 926.0,  # < 0.5 NM
    6: 555.6,  # < 0.3 NM
    7: 185.2,  # < 0.1 NM
    8: 92.6,  # < 0.05 NM
    9: 30.0,
    10: 10.0,
    11: 3.0,
}
# A circular normal error with σ per axis has its 95 % radius at √(−2 ln 0.05) σ ≈ 2.448 σ.
EPU_PER_SIGMA = math.sqrt(-2 * math.log(0.05))
MIN_NACP = 8  # reports of a lower NACp (EPU ≥ 185 m) are left out: they add nothing a radar lacks
ADSB_SOURCE = (0, 200)  # the SAC/SIC of the ADS-B ground station simulated reports come from, unless told


def sigma_from_nacp(nacp) -> np.ndarray:
    """The position σ per axis, km, of reports of NACp `nacp` (array): the category's EPU taken as
    the 95 % radius of a circular normal error (EPU / 2.448); NaN for NACp 0 (no bound)."""
    nacp = np.asarray(nacp)
    table = np.full(16, np.nan)
    for k, epu in NACP_EPU_M.items():
        table[k] = epu / 1000 / EPU_PER_SIGMA
    return table[np.clip(nacp, 0, 15)]


@dataclasses.dataclass(frozen=True, repr=False)
class Reports(ShortRepr):
    """Reference reports, one row each (NumPy arrays of equal length).

    - `time` (N,) s, on the same clock as the plots they go with; `aircraft` (N,) an index into
      `aircraft_ids` (for ADS-B the Mode S address as six upper-case hex digits, as the plots of
      I048/220 are named).
    - `position` (N, 2): for `frame` "wgs84" the geodetic latitude and longitude, degrees; for
      "plane" x and y km on the scene's tangent plane (simulated reports of plane scenes).
    - `sigma` (N,) km: each report's position error, 1σ per axis.
    - `altitude` (N,) km or None (geometric height, else the barometric flight level; not fitted).
    - `row`: each report's record offset (bytes, or frames of a capture) in its file, or None.
    """

    time: np.ndarray
    aircraft: np.ndarray
    aircraft_ids: tuple[str, ...]
    position: np.ndarray
    sigma: np.ndarray
    frame: str = "wgs84"
    altitude: np.ndarray | None = None
    row: np.ndarray | None = None

    FRAMES = ("wgs84", "plane")

    def __post_init__(self):
        if self.frame not in self.FRAMES:
            raise ValueError(f"Reports: frame must be one of {', '.join(self.FRAMES)}, got {self.frame!r}")
        n = np.shape(self.time)[0]
        if np.shape(self.position) != (n, 2):
            raise ValueError(f"Reports: position must be ({n}, 2), got {np.shape(self.position)}")
        for name in ("aircraft", "sigma") + (() if self.altitude is None else ("altitude",)):
            if np.shape(getattr(self, name)) != (n,):
                raise ValueError(f"Reports: {name} must be ({n},), got {np.shape(getattr(self, name))}")
        sigma = np.asarray(self.sigma)
        if n and not (np.all(np.isfinite(sigma)) and np.all(sigma > 0)):
            raise ValueError("Reports: every sigma must be finite and > 0 km")

    def __len__(self) -> int:
        return int(np.shape(self.time)[0])

    def select(self, mask) -> "Reports":
        """The rows where `mask` is true."""
        return dataclasses.replace(
            self,
            time=self.time[mask],
            aircraft=self.aircraft[mask],
            position=self.position[mask],
            sigma=self.sigma[mask],
            altitude=None if self.altitude is None else self.altitude[mask],
            row=None if self.row is None else self.row[mask],
        )

    def on_plane(self, plane) -> "Reports":
        """The reports on `plane` (a `TangentPlane`): frame "plane", x and y km. Reports already
        on a plane are returned as they are."""
        if self.frame == "plane":
            return self
        xy = plane.to_plane(self.position[:, 0], self.position[:, 1]) if len(self) else np.zeros((0, 2))
        return dataclasses.replace(self, position=np.asarray(xy, np.float64).reshape(-1, 2), frame="plane")

    @classmethod
    def empty(cls, frame: str = "wgs84") -> "Reports":
        """No reports."""
        return cls(np.zeros(0), np.zeros(0, int), (), np.zeros((0, 2)), np.zeros(0), frame)
