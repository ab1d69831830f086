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

import math

import jax
import jax.numpy as jnp
import numpy as np

# Effective Earth radius for the radar horizon: 4/3 of 6371 km (standard refraction).
EARTH_RADIUS_KM = 6371.0
REFRACTION_K = 4.0 / 3.0


def array_namespace(*arrays):
    """NumPy for NumPy inputs (float64 whatever JAX's precision), jax.numpy for JAX arrays."""
    return jnp if any(isinstance(a, jax.Array) for a in arrays) else np


def safe_sqrt(x):
    """√x for x > 0 and 0 elsewhere, with finite gradients everywhere: 0 where x ≤ 0, where √'s
    own is infinite (at 0) or undefined (a clipped or rounded-negative argument). The double
    where keeps the infinite branch out of the reverse pass (NaN = 0 · inf otherwise). NumPy
    inputs: √max(x, 0)."""
    xp = array_namespace(x)
    if xp is np:
        return np.sqrt(np.maximum(x, 0.0))
    positive = x > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)


def horizon(radar_height_km, altitude_km):
    """Radar horizon, km: √(2kRh_radar) + √(2kRh_target) with k = 4/3 (standard refraction) and
    R = 6371 km. NumPy or JAX arrays; finite gradients (`safe_sqrt`: 0 at a height of exactly 0,
    where the derivative is infinite)."""
    two_kr = 2 * REFRACTION_K * EARTH_RADIUS_KM
    return safe_sqrt(two_kr * radar_height_km) + safe_sqrt(two_kr * altitude_km)


def slant_range(ground_km, radar_height_km, altitude_km, earth_radius_km: float = EARTH_RADIUS_KM):
    """Slant range, km, from a radar at `radar_height_km` to a target at `altitude_km` whose
    ground range (surface arc, or distance on the plane) is `ground_km`. Broadcasts.
    Differentiable with finite gradients everywhere (0 at zero range, where ρ has a cone)."""
    xp = array_namespace(ground_km, radar_height_km, altitude_km)
    a = earth_radius_km + xp.asarray(radar_height_km)
    b = earth_radius_km + xp.asarray(altitude_km)
    half = xp.sin(xp.asarray(ground_km) / (2 * earth_radius_km))
    # ρ² = (a − b)² + 4ab sin²(θ/2): no cancellation at short range.
    return safe_sqrt((a - b) ** 2 + 4 * a * b * half * half)


def ground_range(slant_km, radar_height_km, altitude_km, earth_radius_km: float = EARTH_RADIUS_KM):
    """Ground range, km, of a target at `altitude_km` seen at slant range `slant_km` by a radar at
    `radar_height_km`: the inverse of `slant_range`. A slant range shorter than the height
    difference (noise near the radar) gives ground range 0, with gradient 0. Broadcasts."""
    xp = array_namespace(slant_km, radar_height_km, altitude_km)
    a = earth_radius_km + xp.asarray(radar_height_km)
    b = earth_radius_km + xp.asarray(altitude_km)
    s2 = (xp.asarray(slant_km) ** 2 - (a - b) ** 2) / (4 * a * b)
    # Finite gradients everywhere: 0 where the slant range is clipped (shorter than the height
    # difference, or beyond the antipode), where the exact derivative is infinite or undefined.
    inside = (s2 > 0) & (s2 < 1)
    arc = xp.arcsin(safe_sqrt(xp.where(inside, s2, 0.25)))
    return 2 * earth_radius_km * xp.where(inside, arc, xp.where(s2 >= 1, math.pi / 2, 0.0))
