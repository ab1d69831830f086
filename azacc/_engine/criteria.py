"""The paper's accuracy criteria J(x*) and J_k(x*), and the background floor."""

import equinox as eqx
import jax.numpy as jnp

from .._custom_types import Array, ArrayLike, Float
from .covariance import background_variance, diagonal_flat, flatten_points, trace_flat
from .coverage import Coverage
from .information import kind_trace, kind_variances
from .requests import Registration, Solver, registration_of, select_solver
from .scene import Scene
from .sensors import Reference


def _general(scene, points, registration: Registration, kind, altitude, transition):
    """(batch, variances (N, M) of the criterion's kind, J's weights), or None for the closed form."""
    j = registration.index(kind)
    if select_solver(registration) is Solver.CLOSED_FORM:
        return None
    batch, x, y = flatten_points(scene, points)
    velocity = registration.velocity_in(scene.dtype)
    if velocity is not None:
        velocity = jnp.broadcast_to(velocity, batch + (2,)).reshape(-1, 2)
    cover = Coverage(altitude, transition)
    return batch, *kind_variances(scene, x, y, registration.kinds, j, velocity, registration.reference, cover)


@eqx.filter_jit
def J(
    scene: Scene,
    points: Float[ArrayLike, "*batch 2"],
    *,
    altitude=None,
    transition: float = 0.0,
    biases=None,
    kind: str | None = None,
    velocity=None,
    reference: Reference | None = None,
    in_view: bool = False,
    registration: Registration | None = None,
) -> Float[Array, "*batch"]:
    """Overall accuracy of all bias estimates, J(x*) = sqrt(tr P_λλ(x*)), for balanced schedules.

    **Arguments:**

    - `scene`: the radars.
    - `points`: observation-zone centres x*, shape (..., 2), km.
    - `altitude`: the target's altitude, km, for the radar horizon; None for no horizon limit.
    - `transition`: width of the visibility edges, km; 0 (default) for sharp coverage.
    - `registration`: what is estimated together (a `Registration`: the kinds, the aircraft's
      velocity for "time", a reference sensor); default azimuth biases alone. `biases`,
      `velocity`, `reference`: the same as keyword arguments (give one form or the other).
    - `kind`: the kind whose accuracy J measures, sqrt of the trace of its block of P, in its
      library unit (rad, km, 1, s); default the first of `biases`.
    - `in_view`: with coverage, which radars J sums over (without coverage both are the same).
      False (default, the honest J): all of them, J² = Σ_k P_kk, +inf where any radar does not
      see the point; with a transition P_kk = σ_A,k²/(v_k n_k) + b_kᵀK⁻¹b_k grows to +inf as
      the visibility v_k → 0. True: only the radars that see the point, J² = Σ_k v_k² P_kk
      (visibility v_k ∈ {0, 1}, ∈ [0, 1] with a transition) — J "over the radars in view",
      which rewards points on the fringe seen by two radars.

    **Returns:**

    J, shape `points.shape[:-1]`, rad (the kind's unit). +inf at degenerate points (on a radar,
    all radars collinear with the point), where fewer than two radars see it, and, unless
    `in_view`, where any radar does not see it.

    Differentiable by `jax.grad` in the scene and the points: the closed form (azimuth biases, no
    reference) through a hand-derived adjoint that costs a few forward passes
    (`criteria_flat`); any other question through the Woodbury solve's own reverse pass
    (`woodbury_blocks`). Both are reverse mode only: `jax.jvp`/`jax.jacfwd` of J raise.
    """
    registration = registration_of(registration, biases, velocity, reference)
    general = _general(scene, points, registration, kind, altitude, transition)
    if general is not None:
        batch, variances, weights = general
        if in_view:
            return jnp.sqrt(kind_trace(variances, weights)).reshape(batch)
        return jnp.sqrt(total_variance(variances)).reshape(batch)
    batch, x, y = flatten_points(scene, points)
    cover = Coverage(altitude, transition)
    return jnp.sqrt(trace_flat(scene, x, y, cover, in_view)).reshape(batch)


def total_variance(variances):
    """Σ_k P_kk over all M radars (N, M) → (N,): +inf where any is +inf (no NaN gradients)."""
    finite = jnp.isfinite(variances)
    total = jnp.sum(jnp.where(finite, variances, 0), -1)
    return jnp.where(jnp.all(finite, -1), total, jnp.inf)


@eqx.filter_jit
def J_k(
    scene: Scene,
    points: Float[ArrayLike, "*batch 2"],
    *,
    altitude=None,
    transition: float = 0.0,
    biases=None,
    kind: str | None = None,
    velocity=None,
    reference: Reference | None = None,
    registration: Registration | None = None,
) -> Float[Array, "*batch radars"]:
    """Accuracy of each radar's bias estimate, J_k(x*) = sqrt(P_λλ,kk(x*)), balanced schedules.

    **Arguments:**

    - `scene`: the radars.
    - `points`: observation-zone centres x*, shape (..., 2), km.

    **Returns:**

    J_k, shape `points.shape[:-1] + (M,)`, rad; J² = Σ_k J_k² without coverage. +inf at
    degenerate points, and where radar k does not see the point. `altitude`, `transition`,
    `registration` (or `biases`, `velocity`, `reference`), `kind`: as `J` (J_k of one kind, in its library unit).
    Derivatives as for `J` (reverse mode only).
    """
    registration = registration_of(registration, biases, velocity, reference)
    general = _general(scene, points, registration, kind, altitude, transition)
    if general is not None:
        batch, variances, _ = general
        return jnp.sqrt(variances).reshape(batch + (scene.num_radars,))
    batch, x, y = flatten_points(scene, points)
    variances = diagonal_flat(scene, x, y, Coverage(altitude, transition))
    return jnp.sqrt(variances).reshape(batch + (scene.num_radars,))


@eqx.filter_jit
def background(scene: Scene) -> Float[Array, ""]:
    """The floor of J that no geometry beats, sqrt(Σ_k σ_A,k² / n_k), rad (eq. 6)."""
    return jnp.sqrt(jnp.sum(background_variance(scene)))


@eqx.filter_jit
def background_k(scene: Scene) -> Float[Array, " radars"]:
    """The floor of each J_k, σ_A,k / sqrt(n_k), rad (eq. 6)."""
    return jnp.sqrt(background_variance(scene))


def background_floor(scene: Scene, registration: Registration | None = None, radar=None) -> float | None:
    """The floor (eq. 6) that no geometry beats, rad, of J (`radar` None) or of J_k of `radar`
    (a name or an index), where one bounds the question: azimuth biases of radars alone, the
    closed form's. None for other kinds or beside a reference sensor, which have no such floor."""
    if select_solver(registration_of(registration)) is not Solver.CLOSED_FORM:
        return None
    if radar is None:
        return float(background(scene))
    return float(background_k(scene)[scene.index(radar)])
