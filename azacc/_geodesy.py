"""WGS84 sites and the tangent plane, at the I/O boundary (pyproj). The JAX core stays in km.

The plane is the oblique stereographic projection about a tangent point (PROJ's `sterea`, as ATC
system planes use), scale 1 at the tangent point, x east and y north in km.
"""

import dataclasses
import functools
import math

import numpy as np


@dataclasses.dataclass(frozen=True)
class TangentPlane:
    """The stereographic plane tangent to the WGS84 ellipsoid at (`lat_deg`, `lon_deg`)."""

    lat_deg: float
    lon_deg: float

    def __post_init__(self):
        if not (math.isfinite(self.lat_deg) and -90 <= self.lat_deg <= 90):
            raise ValueError(f"tangent point latitude must lie in [-90, 90] degrees, got {self.lat_deg}")
        if not (math.isfinite(self.lon_deg) and -180 <= self.lon_deg <= 360):
            raise ValueError(f"tangent point longitude must lie in [-180, 360] degrees, got {self.lon_deg}")

    @functools.cached_property
    def crs(self):
        """The plane as a pyproj `CRS` (PROJ's sterea at the tangent point, km)."""
        from pyproj import CRS

        return CRS.from_proj4(
            f"+proj=sterea +lat_0={self.lat_deg!r} +lon_0={self.lon_deg!r} +k=1 "
            "+x_0=0 +y_0=0 +ellps=WGS84 +units=km +no_defs"
        )

    @functools.cached_property
    def _transformers(self):
        from pyproj import Transformer

        plane = self.crs
        forward = Transformer.from_crs("EPSG:4326", plane, always_xy=True)
        return forward, Transformer.from_crs(plane, "EPSG:4326", always_xy=True)

    def to_plane(self, lat_deg, lon_deg) -> np.ndarray:
        """Geodetic latitude and longitude (degrees) to plane coordinates (..., 2) km."""
        x, y = self._transformers[0].transform(np.asarray(lon_deg, float), np.asarray(lat_deg, float))
        return np.stack([x, y], -1)

    def to_geodetic(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Plane coordinates (..., 2) km to (latitude, longitude) in degrees."""
        points = np.asarray(points, float)
        lon, lat = self._transformers[1].transform(points[..., 0], points[..., 1])
        return np.asarray(lat), np.asarray(lon)

    @classmethod
    def centred_on(cls, lat_deg, lon_deg) -> "TangentPlane":
        """The plane tangent at the centroid of the given sites (mean of their unit vectors)."""
        lat, lon = np.radians(np.asarray(lat_deg, float)), np.radians(np.asarray(lon_deg, float))
        v = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], -1).mean(0)
        return cls(
            math.degrees(math.atan2(v[2], math.hypot(v[0], v[1]))), math.degrees(math.atan2(v[1], v[0]))
        )
