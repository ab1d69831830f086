"""Slant range and ground range over a spherical Earth.

A radar at height h_r above the surface measures the straight-line (slant) range ρ to a target at
altitude h. With a = R + h_r, b = R + h and the Earth-centre angle θ between them,

    ρ² = a² + b² − 2ab cos θ,        ground range s = R θ

(the arc on the surface between the radar's foot and the target's). The plane of azacc is the
stereographic plane tangent near the radars, where distances from a site equal surface arcs to
within (s / 2R)² relative (0.05 % at 300 km): the ground range is the range on the plane.

Works on NumPy and JAX arrays alike (jnp), and is differentiable: the track estimator predicts
slant ranges from positions on the plane with it.
"""

import jax.numpy as jnp

from ._covariance import EARTH_RADIUS_KM


def slant_range(ground_km, radar_height_km, altitude_km, earth_radius_km: float = EARTH_RADIUS_KM):
    """Slant range, km, from a radar at `radar_height_km` to a target at `altitude_km` whose
    ground range (surface arc, or distance on the plane) is `ground_km`. Broadcasts."""
    a = earth_radius_km + jnp.asarray(radar_height_km)
    b = earth_radius_km + jnp.asarray(altitude_km)
    half = jnp.sin(jnp.asarray(ground_km) / (2 * earth_radius_km))
    # ρ² = (a − b)² + 4ab sin²(θ/2): no cancellation at short range.
    return jnp.sqrt((a - b) ** 2 + 4 * a * b * half * half)


def ground_range(slant_km, radar_height_km, altitude_km, earth_radius_km: float = EARTH_RADIUS_KM):
    """Ground range, km, of a target at `altitude_km` seen at slant range `slant_km` by a radar at
    `radar_height_km`: the inverse of `slant_range`. A slant range shorter than the height
    difference (noise near the radar) gives ground range 0. Broadcasts."""
    a = earth_radius_km + jnp.asarray(radar_height_km)
    b = earth_radius_km + jnp.asarray(altitude_km)
    s2 = (jnp.asarray(slant_km) ** 2 - (a - b) ** 2) / (4 * a * b)
    return 2 * earth_radius_km * jnp.arcsin(jnp.sqrt(jnp.clip(s2, 0.0, 1.0)))
