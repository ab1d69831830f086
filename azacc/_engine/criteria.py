"""The model's answers: the covariance of the bias estimates for any schedule (`bias_covariance`),
the paper's accuracy criteria J(x*) and J_k(x*), and the background floor."""

import equinox as eqx
import jax.numpy as jnp

from .._custom_types import Array, ArrayLike, Float
from .covariance import background_variance, diagonal_flat, flatten_points, trace_flat
from .coverage import Coverage, coverage_of
from .criterion import DEFAULT_P, Criterion
from .information import balanced_covariance, kind_variances, view_weights
from .requests import (
    Balanced,
    Instants,
    Registration,
    Schedule,
    Solver,
    registration_of,
    schedule_of,
    select_solver,
)
from .scene import Scene
from .schedule import bias_covariance_scans, bias_covariance_schedule, checked_schedule, scans_variances
from .sensors import Reference, Scans

BALANCED = Balanced()  # the default schedule (eq. 7)


def kind_variances_at(
    scene: Scene, points, registration: Registration, kind, cover: Coverage, schedule: Schedule = BALANCED
):
    """(batch, the variances (N, M) of `kind` of every radar at the N flattened `points`, the
    weights (N, M) J over the radars in view gives them, or None where they are all 1), by the
    solver `select_solver` picks: on the balanced schedule the closed form's diagonal or the
    Woodbury solve; on scans their O(M) variances; on explicit instants the diagonal of eq. (5).
    `schedule` comes checked (`checked_schedule`)."""
    j = registration.index(kind)
    m = scene.num_radars
    if isinstance(schedule, Scans):
        variances = scans_variances(scene, points, *schedule, cover, registration)
        batch = variances.shape[:-1]
        return batch, variances.reshape(-1, variances.shape[-1])[:, j * m : (j + 1) * m], None
    if isinstance(schedule, Instants):
        cov = bias_covariance_schedule(scene, points, *schedule, registration=registration)
        diagonal = jnp.diagonal(cov, axis1=-2, axis2=-1)
        return diagonal.shape[:-1], diagonal.reshape(-1, diagonal.shape[-1])[:, j * m : (j + 1) * m], None
    batch, x, y = flatten_points(scene, points)
    if select_solver(registration) is Solver.CLOSED_FORM:
        return batch, diagonal_flat(scene, x, y, cover), view_weights(scene, x, y, cover)
    velocity = registration.velocity_in(scene.dtype)
    if velocity is not None:
        velocity = jnp.broadcast_to(velocity, batch + (2,)).reshape(-1, 2)
    return batch, *kind_variances(scene, x, y, registration.kinds, j, velocity, registration.reference, cover)


def criterion_at(
    scene: Scene,
    points,
    criterion: Criterion,
    registration: Registration,
    cover: Coverage,
    schedule: Schedule = BALANCED,
    *,
    radar=None,
    smooth: bool = False,
    p: float = DEFAULT_P,
):
    """The `criterion` at `points` (..., 2), shape (...): its `evaluate` (`radar`, `smooth`, `p`
    as there) of the per-radar variances of `kind_variances_at`, except J and J_view on the
    balanced closed form, which its kernel sums itself (`trace_flat`: one pass, its own adjoint).
    `schedule` comes checked (`checked_schedule`). Traced by its callers' programs (`J`'s, the
    design questions'), so that a J_k criterion's radar index may be traced."""
    closed_form = select_solver(registration, schedule) is Solver.CLOSED_FORM
    if criterion.of in ("J", "J_view") and closed_form:
        batch, x, y = flatten_points(scene, points)
        return jnp.sqrt(trace_flat(scene, x, y, cover, criterion.in_view)).reshape(batch)
    batch, variances, weights = kind_variances_at(
        scene, points, registration, criterion.kind, cover, schedule
    )
    return criterion.evaluate(variances, weights, radar=radar, smooth=smooth, p=p).reshape(batch)


def bias_covariance(
    scene: Scene,
    points: Float[ArrayLike, "*batch 2"],
    biases=None,
    velocity=None,
    reference: Reference | None = None,
    *,
    coverage: Coverage | None = None,
    schedule: Schedule | None = None,
    altitude=None,
    transition: float | None = None,
    registration: Registration | None = None,
) -> Float[Array, "*batch qm qm"]:
    """Covariance of the GLS bias estimates at observation zones, for any schedule.

    On the balanced schedule (eq. 7, the default), with azimuth biases alone and no reference
    sensor, this is the closed form (8), P_λλ = diag(σ_A,k² / n_k) + B K⁻¹ Bᵀ, O(M) per point;
    otherwise the inverse of the bias information of eq. (5) with one column per (kind, radar).
    A real schedule (the radars' `Scans` over a window, or explicit `Instants`) is eq. (5) with
    its instants, the track's velocity estimated too (`bias_covariance_scans`,
    `bias_covariance_schedule`).

    **Arguments:**

    - `scene`: the radars.
    - `points`: observation-zone centres x*, shape (..., 2), km.
    - `biases`: the kinds estimated, a sequence of "azimuth", "range", "gain", "time" (or one
      comma-separated string); default azimuth only.
    - `velocity`: the aircraft's velocity, km/s, (2,) or broadcastable to `points`; needed for
      "time" (a time offset moves a plot along the track), unused otherwise.
    - `reference`: a `Reference` sensor (ADS-B) observing the same zones, or None (balanced
      schedules only).
    - `coverage` (or `altitude`, `transition`): where the radars see (see `J`); sharp edges with
      `Scans`; none with `Instants` (the schedule says which radar measures when).
    - `schedule`: `Balanced()` (default), a `Scans` with its `window`, or `Instants(times, radar)`.
    - `registration`: a `Registration` holding `biases`, `velocity` and `reference` (give one
      form or the other).

    **Returns:**

    P, shape `points.shape[:-1] + (qM, qM)`, parameters kind-major (all radars' first kind,
    then all radars' second kind, …), in rad, km, 1, s (and their products). +inf everywhere
    where the biases are not identifiable (on a radar, collinear geometry, a degeneracy of the
    kinds: see `identifiability`); with coverage, a radar that does not see the point has +inf
    variances (zero covariances on the balanced schedule, +inf rows and columns on scans), and
    the rest is the covariance of the radars that see it.
    """
    registration = registration_of(registration, biases, velocity, reference)
    cover = coverage_of(coverage, altitude, transition)
    schedule = schedule_of(schedule)
    select_solver(registration, schedule)  # refuses what the schedule cannot answer
    if isinstance(schedule, Scans):
        period, window, phase, p_detect = schedule
        return bias_covariance_scans(
            scene,
            points,
            period,
            window,
            phase=phase,
            p_detect=p_detect,
            coverage=cover,
            registration=registration,
        )
    if isinstance(schedule, Instants):
        checked_schedule(scene, registration, cover, schedule)  # refuses coverage
        return bias_covariance_schedule(scene, points, *schedule, registration=registration)
    return balanced_covariance(scene, points, registration, cover)


def J(
    scene: Scene,
    points: Float[ArrayLike, "*batch 2"],
    *,
    coverage: Coverage | None = None,
    schedule: Schedule | None = None,
    altitude=None,
    transition: float | None = None,
    biases=None,
    kind: str | None = None,
    velocity=None,
    reference: Reference | None = None,
    in_view: bool = False,
    registration: Registration | None = None,
) -> Float[Array, "*batch"]:
    """Overall accuracy of all bias estimates, J(x*) = sqrt(tr P_λλ(x*)), for any schedule.

    **Arguments:**

    - `scene`: the radars.
    - `points`: observation-zone centres x*, shape (..., 2), km.
    - `coverage`: where the radars see (a `Coverage`: the target's altitude for the radar
      horizon, the width of smooth visibility edges); default the scene's range limits alone,
      sharp. `altitude` (km; None: no horizon limit), `transition` (km; 0: sharp): the same as
      keyword arguments (give one form or the other).
    - `schedule`: when the radars measure: `Balanced()` (default, eq. 7), the radars' `Scans`
      with their `window` (sharp coverage), or `Instants(times, radar)` (no coverage), as for
      `bias_covariance`.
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
    cover = coverage_of(coverage, altitude, transition)
    schedule = checked_schedule(scene, registration, cover, schedule)
    return _J(scene, points, Criterion.over_radars(in_view, kind), registration, cover, schedule)


_J = eqx.filter_jit(criterion_at)  # J's program: the criterion, registration and schedule static or leaves


def J_k(
    scene: Scene,
    points: Float[ArrayLike, "*batch 2"],
    *,
    coverage: Coverage | None = None,
    schedule: Schedule | None = None,
    altitude=None,
    transition: float | None = None,
    biases=None,
    kind: str | None = None,
    velocity=None,
    reference: Reference | None = None,
    registration: Registration | None = None,
) -> Float[Array, "*batch radars"]:
    """Accuracy of each radar's bias estimate, J_k(x*) = sqrt(P_λλ,kk(x*)), for any schedule.

    **Arguments:**

    - `scene`: the radars.
    - `points`: observation-zone centres x*, shape (..., 2), km.

    **Returns:**

    J_k, shape `points.shape[:-1] + (M,)`, rad; J² = Σ_k J_k² without coverage. +inf at
    degenerate points, and where radar k does not see the point. `coverage` (or `altitude`, `transition`), `schedule`,
    `registration` (or `biases`, `velocity`, `reference`), `kind`: as `J` (J_k of one kind, in its library unit).
    Derivatives as for `J` (reverse mode only).
    """
    registration = registration_of(registration, biases, velocity, reference)
    cover = coverage_of(coverage, altitude, transition)
    schedule = checked_schedule(scene, registration, cover, schedule)
    return _J_k(scene, points, registration, kind, cover, schedule)


@eqx.filter_jit
def _J_k(scene: Scene, points, registration: Registration, kind, cover: Coverage, schedule: Schedule):
    batch, variances, _ = kind_variances_at(scene, points, registration, kind, cover, schedule)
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
