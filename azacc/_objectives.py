"""Objectives over a region of interest: weighted mean or worst case of J or J_k."""

import jax.numpy as jnp
import numpy as np
from jax.scipy.special import logsumexp

from ._covariance import Coverage
from ._criteria import J, J_k, background, background_k
from ._custom_types import Array, ArrayLike, Float
from ._scene import Scene

AGGREGATES = ("mean", "max")
# Exponent of the smooth worst case (a weighted power mean). It lies between w̃*^(1/p) times the
# true maximum and the maximum, w̃* the normalised weight of the worst point (or of all points
# within a whisker of it): 0.93 at w̃* = 1 % for p = 64.
DEFAULT_P = 64.0


def check_region(region, weights=None):
    """Validate a region (P, 2) km and optional weights (P,); returns them as arrays."""
    region = jnp.asarray(region)
    if region.ndim != 2 or region.shape[-1] != 2 or region.shape[0] == 0:
        raise ValueError(
            f"region must be a non-empty array of points of shape (P, 2), km; got shape {region.shape}"
        )
    if weights is not None:
        weights = jnp.asarray(weights)
        if weights.shape != region.shape[:1]:
            raise ValueError(
                f"weights must have shape ({region.shape[0]},), one per region point; got {weights.shape}"
            )
        w = np.asarray(weights)
        if not (np.isfinite(w).all() and (w >= 0).all() and w.sum() > 0):
            raise ValueError("weights must be finite, ≥ 0 and not all zero")
    return region, weights


def check_aggregate(aggregate: str) -> str:
    if aggregate not in AGGREGATES:
        raise ValueError(f"aggregate must be one of {', '.join(AGGREGATES)}; got {aggregate!r}")
    return aggregate


def criterion_values(scene: Scene, points, radar: int | None, cover: Coverage | None = None) -> Array:
    """J (radar=None) or J_k of radar index `radar` at `points`, rad."""
    cover = Coverage() if cover is None else cover
    if radar is None:
        return J(scene, points, altitude=cover.altitude, transition=cover.transition)
    return J_k(scene, points, altitude=cover.altitude, transition=cover.transition)[..., radar]


def criterion_floor(scene: Scene, radar: int | None) -> Array:
    """The background floor of the criterion: a fixed scale for normalising objectives."""
    return background(scene) if radar is None else background_k(scene)[radar]


def aggregate_values(
    values, weights=None, aggregate: str = "mean", *, smooth: bool = False, p: float = DEFAULT_P
):
    """Weighted mean, worst case, or smooth worst case (weighted power mean of order p) of `values`."""
    w = jnp.ones_like(values) if weights is None else jnp.asarray(weights).astype(values.dtype)
    w = w / jnp.sum(w)
    if aggregate == "mean":
        return jnp.sum(w * values)
    if not smooth:
        return jnp.max(jnp.where(w > 0, values, -jnp.inf))
    # (Σ w v^p)^(1/p) in the log domain: no overflow for any p. An infinite value (a point on a
    # radar) makes it infinite; the double where keeps the gradient finite.
    used = w > 0
    infinite = jnp.any(used & ~jnp.isfinite(values))
    safe = jnp.where(used & jnp.isfinite(values), values, 1)
    logs = jnp.where(used, p * jnp.log(safe), -jnp.inf)
    return jnp.where(infinite, jnp.inf, jnp.exp(logsumexp(logs, b=w) / p))


def region_objective(
    scene: Scene,
    region: Float[ArrayLike, "points 2"],
    weights: Float[ArrayLike, " points"] | None = None,
    *,
    aggregate: str = "mean",
    radar: int | str | None = None,
    smooth: bool = False,
    p: float = DEFAULT_P,
    altitude=None,
    transition: float = 0.0,
) -> Float[Array, ""]:
    """The aggregate of J (or J_k of one radar) over a region of interest.

    **Arguments:**

    - `scene`: the radars.
    - `region`: points of the region of interest, shape (P, 2), km.
    - `weights`: traffic weights, shape (P,), ≥ 0 (normalised here); default uniform.
    - `aggregate`: "mean" (weighted mean) or "max" (worst case over points of non-zero weight).
    - `radar`: None for J, or a radar's index or name for its J_k.
    - `smooth`: with "max", use the smooth surrogate (Σ w̃ J^p)^(1/p), w̃ = w / Σ w, which is
      differentiable everywhere and lies between w̃*^(1/p) times the true maximum and the
      maximum, w̃* the normalised weight of the worst point (see `DEFAULT_P`). The optimisers use
      it; report the true maximum.
    - `p`: order of the smooth worst case (default 64).
    - `altitude`, `transition`: coverage, as for `J`.

    **Returns:**

    The aggregate, rad; differentiable with respect to every field of `scene` and to `region`.
    """
    region, weights = check_region(region, weights)
    check_aggregate(aggregate)
    k = None if radar is None else scene.index(radar)
    values = criterion_values(scene, region, k, Coverage(altitude, transition))
    return aggregate_values(values, weights, aggregate, smooth=smooth, p=p)
