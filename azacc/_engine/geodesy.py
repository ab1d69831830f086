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

    def latlon(self, x: float, y: float) -> list[float]:
        """[lat, lon] degrees (WGS84, longitude in [-180, 180)) of the point (x, y) km."""
        lat, lon = self.to_geodetic(np.array([x, y], dtype=float))
        return [float(lat), (float(lon) + 180) % 360 - 180]

    def latlon_text(self, x: float, y: float) -> str:
        """ "55.0100° N 82.6500° E": the point (x, y) km in words."""
        lat, lon = self.latlon(x, y)
        return f"{abs(lat):.4f}° {'N' if lat >= 0 else 'S'} {abs(lon):.4f}° {'E' if lon >= 0 else 'W'}"

    @classmethod
    def centred_on(cls, lat_deg, lon_deg) -> "TangentPlane":
        """The plane tangent at the centroid of the given sites (mean of their unit vectors)."""
        lat, lon = np.radians(np.asarray(lat_deg, float)), np.radians(np.asarray(lon_deg, float))
        v = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], -1).mean(0)
        return cls(
            math.degrees(math.atan2(v[2], math.hypot(v[0], v[1]))), math.degrees(math.atan2(v[1], v[0]))
        )


def _enu_axes(lat_deg, lon_deg) -> np.ndarray:
    """The local east, north, up unit vectors in ECEF, (..., 3, 3): rows e, n, u."""
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    zero = np.zeros_like(sl)
    return np.stack(
        [
            np.stack([-so, co, zero], -1),
            np.stack([-sl * co, -sl * so, cl], -1),
            np.stack([cl * co, cl * so, sl], -1),
        ],
        -2,
    )


@functools.cache
def _transformers():
    from pyproj import Geod, Transformer

    to_ecef = Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
    return to_ecef, Transformer.from_crs("EPSG:4978", "EPSG:4979", always_xy=True), Geod(ellps="WGS84")


@dataclasses.dataclass(frozen=True)
class RadarSites:
    """The radars of a geodetic scenario on the WGS84 ellipsoid: what each one measures.

    A radar measures from its own site in its own local frame: the azimuth clockwise from its
    own (true) north, and the range as the straight line from its antenna, or, where the
    target's altitude is unknown, as the geodesic on the ellipsoid. The tangent plane's grid
    north differs from a radar's north by the meridian convergence (about sin φ · Δλ: 1.4° at
    300 km from the tangent point in Siberia), and distances on the plane from surface arcs by
    the plane's scale, so a plot cannot be placed on the plane by the plane's own polar
    coordinates. `measure` gives a radar's true measurement of a point on the plane, `locate`
    the inverse, both exact (through geodetic, ECEF and the radar's east-north-up frame: no
    refraction, heights above the ellipsoid); `plane_polar` re-expresses measured plots as
    eq. (1) on the plane (`azacc.slant_range` and grid azimuths from the sites on the plane)
    would give them, which is what the estimators fit.

    - `plane`: the tangent plane; `lat_deg`, `lon_deg` (M,) the sites; `height_km` (M,) the
      antenna heights above the ellipsoid.
    """

    plane: TangentPlane
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    height_km: np.ndarray

    @classmethod
    def of(cls, plane: TangentPlane, scene) -> "RadarSites":
        """The sites of `scene`'s radars (positions on `plane`, antenna heights)."""
        lat, lon = plane.to_geodetic(np.asarray(scene.positions, np.float64))
        height = np.broadcast_to(np.asarray(scene.height, np.float64), lat.shape)
        return cls(plane, np.atleast_1d(lat), np.atleast_1d(lon), np.array(height))

    def _ecef(self, lat_deg, lon_deg, height_km) -> np.ndarray:
        x, y, z = _transformers()[0].transform(lon_deg, lat_deg, 1e3 * np.asarray(height_km, np.float64))
        return np.stack([x, y, z], -1) / 1e3

    def measure(self, radar, points, altitude=None) -> tuple[np.ndarray, np.ndarray]:
        """What radar `radar` (N,) measures of targets at `points` (N, 2) km on the plane:
        (range km, azimuth rad in [0, 2π) from the radar's north). With `altitude` (N,) km the
        range is the slant range from the antenna; without, the geodesic distance on the
        ellipsoid and the geodesic's azimuth."""
        radar = np.asarray(radar)
        lat, lon = self.plane.to_geodetic(np.asarray(points, np.float64))
        if altitude is None:
            az, _, dist = _transformers()[2].inv(self.lon_deg[radar], self.lat_deg[radar], lon, lat)
            return np.asarray(dist) / 1e3, np.radians(np.asarray(az)) % (2 * math.pi)
        d = self._ecef(lat, lon, altitude) - self._ecef(
            self.lat_deg[radar], self.lon_deg[radar], self.height_km[radar]
        )
        enu = np.einsum("nij,nj->ni", _enu_axes(self.lat_deg[radar], self.lon_deg[radar]), d)
        return np.linalg.norm(enu, axis=-1), np.arctan2(enu[:, 0], enu[:, 1]) % (2 * math.pi)

    def locate(self, radar, range_km, azimuth, altitude=None) -> np.ndarray:
        """The points (N, 2) km on the plane that radar `radar` (N,) measures at `range_km` and
        `azimuth` (rad from its north): the inverse of `measure`. A slant range too short for
        the altitude (noise near the radar) is taken as straight up or down."""
        radar = np.asarray(radar)
        rng = np.asarray(range_km, np.float64)
        az = np.asarray(azimuth, np.float64)
        lat0, lon0 = self.lat_deg[radar], self.lon_deg[radar]
        if altitude is None:
            lon, lat, _ = _transformers()[2].fwd(lon0, lat0, np.degrees(az), 1e3 * rng)
            return self.plane.to_plane(lat, lon)
        h = np.asarray(altitude, np.float64)
        origin = self._ecef(lat0, lon0, self.height_km[radar])
        axes = _enu_axes(lat0, lon0)
        # The elevation at which the ray reaches the altitude: a sphere of the local radius to
        # start, then Newton steps on the ellipsoid (the sphere's slope), to well under a mm.
        a = np.linalg.norm(origin, axis=-1)
        b = a + h - self.height_km[radar]
        with np.errstate(divide="ignore", invalid="ignore"):
            sin_e = np.clip((b**2 - a**2 - rng**2) / (2 * a * rng), -1.0, 1.0)
        elevation = np.arcsin(np.nan_to_num(sin_e))
        for _ in range(4):
            ce, se = np.cos(elevation), np.sin(elevation)
            local = np.stack([ce * np.sin(az), ce * np.cos(az), se], -1) * rng[:, None]
            target = origin + np.einsum("nji,nj->ni", axes, local)
            x, y, z = _transformers()[1].transform(*(1e3 * target.T))
            reached = np.asarray(z) / 1e3
            slope = a * rng * ce / np.maximum(np.hypot(a + rng * se, rng * ce), 1e-12)
            with np.errstate(divide="ignore", invalid="ignore"):
                step = np.where(slope > 1e-9 * np.maximum(rng, 1e-9), (h - reached) / slope, 0.0)
            elevation = np.clip(elevation + np.nan_to_num(step), -math.pi / 2, math.pi / 2)
        return self.plane.to_plane(np.asarray(y), np.asarray(x))

    def plane_polar(
        self, radar, range_km, azimuth, altitude, positions, heights
    ) -> tuple[np.ndarray, np.ndarray]:
        """Measured (range km, azimuth rad) re-expressed as eq. (1) on the plane gives them: the
        target placed exactly (`locate`), then its range from the site `positions` (M, 2) km on
        the plane (`azacc.slant_range` with the antenna `heights` (M,) km when `altitude` is
        known) and its grid azimuth. Non-finite inputs stay non-finite."""
        from .earth import slant_range

        radar = np.asarray(radar)
        d = self.locate(radar, range_km, azimuth, altitude) - np.asarray(positions, np.float64)[radar]
        ground = np.hypot(d[:, 0], d[:, 1])
        rng = (
            ground
            if altitude is None
            else slant_range(ground, np.asarray(heights, np.float64)[radar], altitude)
        )
        return np.asarray(rng, np.float64), np.arctan2(d[:, 0], d[:, 1]) % (2 * math.pi)
