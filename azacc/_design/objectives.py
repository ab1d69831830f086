"""Objectives over a region of interest: weighted mean or worst case of J or J_k."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._custom_types import Array, ArrayLike, Float
from .._engine.biases import KINDS
from .._engine.coverage import Coverage, coverage_of
from .._engine.criteria import BALANCED, background, background_k, criterion_at
from .._engine.criterion import DEFAULT_P, Criterion, criterion_of, power_mean
from .._engine.requests import Registration, Schedule, registration_of
from .._engine.scene import Scene
from .._engine.schedule import checked_schedule

AGGREGATES = ("mean", "max")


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


def design_request(scene: Scene, registration, criterion, radar, in_view: bool):
    """(registration, J_k radar index or None, the criterion's kind, in_view) of a design call:
    `registration` (None: azimuth biases alone) and the criterion, as `criterion_of` reads it
    (`criterion`, or `radar=` and `in_view=`). The worst radar is a campaign's criterion."""
    registration = registration_of(registration)
    crit = criterion_of(criterion, radar, in_view)
    if crit.worst:
        raise ValueError(
            "criterion 'worst' (the worst radar's J_k) is a campaign's (optimise_zones); here use J, "
            "J_view or J_k=RADAR"
        )
    return registration, crit.radar_index(scene), crit.kind_in(registration), crit.in_view


# Width of the smooth visibility edges on which the optimisers work when there is coverage, km.
DEFAULT_TRANSITION_KM = 2.0


def sharp_question(coverage: Coverage | None, altitude):
    """The altitude of a design question's coverage (`coverage`, or `altitude`; never both): sharp,
    as its values are reported. A smooth coverage is refused: the width an optimiser works on is
    its own setting (`transition=`), not part of the question."""
    if coverage is None:
        return Coverage(altitude).altitude
    coverage_of(coverage, altitude)  # the type, and not both forms
    if coverage.smooth:
        raise ValueError(
            "a design question's coverage is sharp (its values are reported with sharp edges): give "
            "Coverage(altitude), and an optimiser's smoothing width as its transition= argument"
        )
    return coverage.altitude


def optimiser_coverage(scene: Scene, coverage: Coverage | None, altitude, transition) -> tuple[object, float]:
    """(altitude, smoothing width km) of an optimiser's call: the question's sharp coverage
    (`sharp_question`), and the width of the smooth edges the optimiser works on, `transition`
    (default `DEFAULT_TRANSITION_KM`, 2 km, where there is coverage; 0 without)."""
    altitude = sharp_question(coverage, altitude)
    if transition is None:
        transition = DEFAULT_TRANSITION_KM if (scene.coverage or altitude is not None) else 0.0
    if _text_or_none(transition) or not (
        np.ndim(transition) == 0 and np.isfinite(transition) and transition >= 0
    ):
        raise ValueError(f"transition must be a width ≥ 0 km; got {transition!r}")
    return altitude, float(transition)


def _text_or_none(value) -> bool:
    return isinstance(value, (str, bytes, bool)) or value is None


@eqx.filter_jit
def criterion_values(
    scene: Scene,
    points,
    radar,
    cover: Coverage | None = None,
    in_view: bool = False,
    registration: Registration | None = None,
    kind: str | None = None,
    schedule: Schedule = BALANCED,
) -> Array:
    """J (radar=None) or J_k of radar index `radar` at `points`, in the kind's library unit.

    **Arguments:**

    - `scene`: the radars; `points`: (..., 2) km.
    - `radar`: None for J, or a radar's index: a Python int or an integer array (traced under jit,
      so that one compilation serves every radar).
    - `cover`: coverage, as for `J` (default: none).
    - `in_view`: for J only: False (default) for the honest J over all radars (+inf where a radar
      does not see the point), True for J over the radars in view. J_k ignores it.
    - `registration`, `kind`: what is estimated together and the kind the criterion measures
      (default: azimuth biases alone; the first kind).
    - `schedule`: when the radars measure, checked (`checked_schedule`); default balanced.

    **Returns:**

    The criterion, shape `points.shape[:-1]`, in the kind's library unit (rad for azimuth).
    """
    # Under this jit the J_k radar's index is traced: one program for every radar.
    criterion = Criterion.over_radars(in_view, kind) if radar is None else Criterion("J_k", kind, radar)
    return criterion_at(
        scene,
        points,
        criterion,
        registration_of(registration),
        Coverage() if cover is None else cover,
        schedule,
        radar=radar,
    )


def criterion_floor(scene: Scene, radar, kind: str = "azimuth") -> Array:
    """A fixed scale of the criterion for normalising objectives (`radar`: None for J, else an
    index, Python or traced): the background floor (eq. 6) for azimuth; for another kind its
    typical size (`BiasKind.solver_scale`), times √M for J."""
    if kind != "azimuth":
        scale = KINDS[kind].solver_scale * (scene.num_radars**0.5 if radar is None else 1.0)
        return jnp.asarray(scale, scene.dtype)
    return background(scene) if radar is None else background_k(scene)[radar]


def aggregate_values(
    values, weights=None, aggregate: str = "mean", *, smooth: bool = False, p: float = DEFAULT_P
):
    """Weighted mean, worst case, or smooth worst case (weighted power mean of order p) of `values`."""
    if smooth and aggregate == "max":
        return power_mean(values, weights, p=p)
    w = jnp.ones_like(values) if weights is None else jnp.asarray(weights).astype(values.dtype)
    w = w / jnp.sum(w)
    if aggregate == "mean":
        return jnp.sum(w * values)
    return jnp.max(jnp.where(w > 0, values, -jnp.inf))


def region_objective(
    scene: Scene,
    region: Float[ArrayLike, "points 2"],
    weights: Float[ArrayLike, " points"] | None = None,
    *,
    aggregate: str = "mean",
    radar: int | str | None = None,
    smooth: bool = False,
    p: float = DEFAULT_P,
    coverage: Coverage | None = None,
    altitude=None,
    transition: float | None = None,
    in_view: bool = False,
    registration: Registration | None = None,
    criterion=None,
    schedule: Schedule | None = None,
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
    - `coverage` (or `altitude`, `transition`): where the radars see, as for `J`.
    - `in_view`: False (default) aggregates the honest J over all radars: +inf when any radar
      does not see a point of the region (its bias is not estimated there). True aggregates J
      over the radars in view of each point, a one-zone view that ignores the others.
    - `registration`: what is estimated together (a `Registration`: kinds, velocity, reference
      sensor); default azimuth biases alone.
    - `criterion`: a `Criterion` or its text ("J", "J:range", "J_view", "J_k:gain=NAME"), instead
      of `radar` and `in_view`; its kind must be among the registration's.
    - `schedule`: when the radars measure, as for `J`: `Balanced()` (default), the radars' `Scans`
      with their window (sharp coverage), or `Instants` (no coverage).

    **Returns:**

    The aggregate, in the kind's library unit (rad for azimuth); differentiable with respect to
    every field of `scene` and to `region`.
    """
    region, weights = check_region(region, weights)
    check_aggregate(aggregate)
    registration, k, kind, in_view = design_request(scene, registration, criterion, radar, in_view)
    cover = coverage_of(coverage, altitude, transition)
    schedule = checked_schedule(scene, registration, cover, schedule)
    values = criterion_values(scene, region, k, cover, in_view, registration, kind, schedule)
    return aggregate_values(values, weights, aggregate, smooth=smooth, p=p)
