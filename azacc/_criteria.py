"""The paper's accuracy criteria J(x*) and J_k(x*), and the background floor."""

import equinox as eqx
import jax.numpy as jnp

from ._covariance import _flatten, background_variance, diagonal_flat, trace_flat
from ._custom_types import Array, ArrayLike, Float
from ._scene import Scene


@eqx.filter_jit
def J(scene: Scene, points: Float[ArrayLike, "*batch 2"]) -> Float[Array, "*batch"]:
    """Overall accuracy of all bias estimates, J(x*) = sqrt(tr P_λλ(x*)), for balanced schedules.

    **Arguments:**

    - `scene`: the radars.
    - `points`: observation-zone centres x*, shape (..., 2), km.

    **Returns:**

    J, shape `points.shape[:-1]`, rad. +inf at degenerate points (on a radar, or all radars
    collinear with the point).
    """
    batch, x, y = _flatten(scene, points)
    return jnp.sqrt(trace_flat(scene, x, y)).reshape(batch)


@eqx.filter_jit
def J_k(scene: Scene, points: Float[ArrayLike, "*batch 2"]) -> Float[Array, "*batch radars"]:
    """Accuracy of each radar's bias estimate, J_k(x*) = sqrt(P_λλ,kk(x*)), balanced schedules.

    **Arguments:**

    - `scene`: the radars.
    - `points`: observation-zone centres x*, shape (..., 2), km.

    **Returns:**

    J_k, shape `points.shape[:-1] + (M,)`, rad; J² = Σ_k J_k². +inf at degenerate points.
    """
    batch, x, y = _flatten(scene, points)
    return jnp.sqrt(diagonal_flat(scene, x, y)).reshape(batch + (scene.num_radars,))


@eqx.filter_jit
def background(scene: Scene) -> Float[Array, ""]:
    """The floor of J that no geometry beats, sqrt(Σ_k σ_A,k² / n_k), rad (eq. 6)."""
    return jnp.sqrt(jnp.sum(background_variance(scene)))


@eqx.filter_jit
def background_k(scene: Scene) -> Float[Array, " radars"]:
    """The floor of each J_k, σ_A,k / sqrt(n_k), rad (eq. 6)."""
    return jnp.sqrt(background_variance(scene))
