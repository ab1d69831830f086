"""Slant range and ground range over a spherical Earth.

A radar at height h_r above the surface measures the straight-line (slant) range ρ to a target at
altitude h. With a = R + h_r, b = R + h and the Earth-centre angle θ between them,

    ρ² = a² + b² − 2ab cos θ,        ground range s = R θ

(the arc on the surface between the radar's foot and the target's). The plane of azacc is the
stereographic plane tangent near the radars, where distances from a site equal surface arcs to
within (s / 2R)² relative (0.05 % at 300 km): the ground range is the range on the plane.

Works on NumPy arrays (in NumPy, float64) and JAX arrays (in jax.numpy) alike, and is differentiable: the track estimator predicts
slant ranges from positions on the plane with it.
"""

import jax
import jax.numpy as jnp
import numpy as np

# Effective Earth radius for the radar horizon: 4/3 of 6371 km (standard refraction).
EARTH_RADIUS_KM = 6371.0
REFRACTION_K = 4.0 / 3.0


def array_namespace(*arrays):
    """NumPy for NumPy inputs (float64 whatever JAX's precision), jax.numpy for JAX arrays."""
    return jnp if any(isinstance(a, jax.Array) for a in arrays) else np


def slant_range(ground_km, radar_height_km, altitude_km, earth_radius_km: float = EARTH_RADIUS_KM):
    """Slant range, km, from a radar at `radar_height_km` to a target at `altitude_km` whose
    ground range (surface arc, or distance on the plane) is `ground_km`. Broadcasts."""
    xp = array_namespace(ground_km, radar_height_km, altitude_km)
    a = earth_radius_km + xp.asarray(radar_height_km)
    b = earth_radius_km + xp.asarray(altitude_km)
    half = xp.sin(xp.asarray(ground_km) / (2 * earth_radius_km))
    # ρ² = (a − b)² + 4ab sin²(θ/2): no cancellation at short range.
    return xp.sqrt((a - b) ** 2 + 4 * a * b * half * half)


def ground_range(slant_km, radar_height_km, altitude_km, earth_radius_km: float = EARTH_RADIUS_KM):
    """Ground range, km, of a target at `altitude_km` seen at slant range `slant_km` by a radar at
    `radar_height_km`: the inverse of `slant_range`. A slant range shorter than the height
    difference (noise near the radar) gives ground range 0. Broadcasts."""
    xp = array_namespace(slant_km, radar_height_km, altitude_km)
    a = earth_radius_km + xp.asarray(radar_height_km)
    b = earth_radius_km + xp.asarray(altitude_km)
    s2 = (xp.asarray(slant_km) ** 2 - (a - b) ** 2) / (4 * a * b)
    return 2 * earth_radius_km * xp.arcsin(xp.sqrt(xp.clip(s2, 0.0, 1.0)))
