"""The nonlinear measurement equation (1), written once for the simulator, the estimators and the
Monte Carlo validation.

Radar k at p_k reports, for an aircraft whose true position at the plot's true instant is x,

    range   ρ = (1 + g_k) ρ_0(x) + b_k      ρ_0: |x − p_k| on the plane, or the slant range
                                             over the curved Earth when the altitude is known
    azimuth a = azimuth(x − p_k) + Δ_k      clockwise from north

and stamps the plot τ_k late: the plot stamped t shows the aircraft where it was at t − τ_k. The
random errors (σ_r,k, σ_A,k) are added by the simulator; the estimators divide the residuals
by them. Works on NumPy arrays (the simulator, float64 whatever JAX's precision) and on JAX
arrays (the estimators, under jit and autodiff).
"""

import math

import numpy as np

from .biases import KINDS
from .earth import array_namespace, slant_range


def true_instant(stamp, radar, time_bias):
    """The instant a plot stamped `stamp` s shows: stamp − τ_k (`time_bias` (M,) s, or None)."""
    return stamp if time_bias is None else stamp - time_bias[radar]


def polar(positions, radar, sites, heights=None, altitude=None, biases=None):
    """Noise-free range (km) and azimuth (rad, clockwise from north, not wrapped) of eq. (1).

    **Arguments:**

    - `positions`: the aircraft's true positions (N, 2) km at the plots' true instants.
    - `radar`: (N,) index of the radar of each plot; `sites`: (M, 2) km.
    - `heights`: (M,) antenna heights km and `altitude` (N,) km: slant ranges over the curved
      Earth (both needed); None: ranges on the plane.
    - `biases`: {kind: (M,) library units} (any of "azimuth", "range", "gain"; "time" acts on the
      instant, see `true_instant`); None: unbiased.
    """
    xp = array_namespace(positions, sites, altitude)
    d = positions - sites[radar]
    rng = xp.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)
    if altitude is not None:
        rng = slant_range(rng, heights[radar], altitude)
        if xp is np:
            rng = np.asarray(rng, dtype=np.float64)
    return biased(rng, xp.arctan2(d[..., 0], d[..., 1]), radar, biases)


def biased(rng, azimuth, radar, biases=None):
    """Eq. (1)'s biases on noise-free ranges (km) and azimuths (rad) of radars `radar` (N,):
    `biases` {kind: (M,) library units}, as in `polar` ("time" acts on the instant). Each kind
    enters as it declares (`BiasKind.enters`), in eq. (1)'s order (`BiasKind.stage`)."""
    for kind in sorted((KINDS[k] for k in biases or {} if KINDS[k].enters), key=lambda k: k.stage):
        rng, azimuth = kind.enters(rng, azimuth, biases[kind.name][radar])
    return rng, azimuth


def unbiased(rng, azimuth, radar, biases=None):
    """The inverse of `biased`: what radars `radar` would report without `biases` ({kind: (M,)
    library units}), from what they reported (ranges km, azimuths rad, not wrapped)."""
    for kind in sorted((KINDS[k] for k in biases or {} if KINDS[k].leaves), key=lambda k: -k.stage):
        rng, azimuth = kind.leaves(rng, azimuth, biases[kind.name][radar])
    return rng, azimuth


def line_of_sight(d, r):
    """The unit vectors of eq. (2) at offsets `d` (..., 2) km from a radar, of ranges `r` (...,)
    (made safe by the caller where d is 0): e₁ along the line of sight, e₂ = e₁ turned clockwise
    by 90°, the direction of increasing azimuth."""
    xp = array_namespace(d, r)
    e1 = d / r[..., None]
    return e1, xp.stack([e1[..., 1], -e1[..., 0]], -1)


def plot_information(e1, e2, r, sigma_range, sigma_azimuth):
    """(D_k D_kᵀ)⁻¹ of eq. (5), what one plot tells of the position: e₁e₁ᵀ / σ_r² + e₂e₂ᵀ /
    (r σ_A)², (..., 2, 2): the range error along the line of sight, the azimuth's r σ_A across it.
    `e1`, `e2` (..., 2) and `r`, `sigma_range`, `sigma_azimuth` broadcast over the leading axes."""
    xp = array_namespace(e1, r)

    def outer(a):
        return a[..., :, None] * a[..., None, :]

    return (
        outer(e1) / (xp.asarray(sigma_range) ** 2)[..., None, None]
        + outer(e2) / ((r * sigma_azimuth) ** 2)[..., None, None]
    )


def wrap_angle(a):
    """An angle difference wrapped into [−π, π)."""
    xp = array_namespace(a)
    return xp.remainder(a + math.pi, 2 * math.pi) - math.pi


def residuals(
    measured_range, measured_azimuth, predicted_range, predicted_azimuth, sigma_range, sigma_azimuth
):
    """Normalised residuals (N, 2): range and wrapped azimuth, each divided by its σ."""
    xp = array_namespace(measured_range, predicted_range)
    da = wrap_angle(measured_azimuth - predicted_azimuth)
    return xp.stack([(measured_range - predicted_range) / sigma_range, da / sigma_azimuth], -1)
