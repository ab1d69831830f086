"""Batched studies: many scenes at once (same M), and sweeps of one radar's parameter.

`stack_scenes` stacks scenes into one Scene whose arrays carry a leading batch axis, for
`jax.vmap(lambda s: azacc.J(s, points))(stacked)`. `sweep` evaluates a region objective for every
value of one radar's field (a candidate site, an accuracy, a count, a range limit) in one vmapped,
jit-compiled call, split over all devices (`jax.sharding`) when there are several.
"""

import dataclasses
import math
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._engine.biases import display_unit, to_display
from .._engine.coverage import Coverage, coverage_of
from .._engine.criterion import criterion_label
from .._engine.requests import Registration, Schedule, schedule_name
from .._engine.scene import Scene
from .._engine.schedule import checked_schedule
from .._results import ShortRepr
from .._sharding import batch_sharding, place
from .objectives import (
    aggregate_values,
    check_aggregate,
    check_region,
    criterion_values,
    design_request,
    region_objective,
)
from .siting import value_entries, value_text

# field -> (Scene attribute, unit shown in tables, factor from the library's unit to it)
FIELDS = {
    "position": ("positions", "km", 1.0),
    "sigma_range": ("sigma_range", "m", 1000.0),
    "sigma_azimuth": ("sigma_azimuth", "deg", 180 / math.pi),
    "n": ("n", "", 1.0),
    "max_range": ("max_range", "km", 1.0),
    "min_range": ("min_range", "km", 1.0),
    "height": ("height", "m", 1000.0),
}


def stack_scenes(scenes: Sequence[Scene]) -> Scene:
    """One Scene whose arrays have a leading axis over `scenes` (same M, names and coverage), for
    `jax.vmap`: `jax.vmap(lambda s: azacc.J(s, points))(stack_scenes(scenes))` → (S, P)."""
    scenes = list(scenes)
    if not scenes:
        raise ValueError("stack_scenes: no scenes")
    first = scenes[0]
    for i, s in enumerate(scenes[1:], start=1):
        if s.num_radars != first.num_radars or s.names != first.names or s.coverage != first.coverage:
            raise ValueError(
                f"stack_scenes: scene {i} differs from scene 0 in its radars (M, names or coverage); "
                "a batch needs the same radars with different values"
            )
    return jax.tree.map(lambda *a: jnp.stack(a), *scenes)


@dataclasses.dataclass(frozen=True, repr=False)
class Sweep(ShortRepr):
    """A sweep of one radar's field: `values` (K,) or (K, 2) in the library's units (km, rad),
    `objective` (K,), the aggregate of the criterion over the region for each, in the library unit
    of its `kind` (rad for azimuth); `baseline` the scene's own; `label` the criterion's name."""

    field: str
    radar: str
    values: np.ndarray
    objective: np.ndarray
    baseline: float
    aggregate: str
    kind: str = "azimuth"
    label: str = "J"

    @property
    def best(self) -> tuple[np.ndarray, float]:
        """(value, objective) of the best (smallest) finite objective."""
        i = int(np.nanargmin(np.where(np.isfinite(self.objective), self.objective, np.nan)))
        return self.values[i], float(self.objective[i])

    def table(self, unit: str = "deg") -> str:
        """A readable table: each value (in m, deg, km as fits the field), the objective and its
        change from the baseline."""
        _, shown, factor = FIELDS[self.field]
        head = f"{self.field} of {self.radar}" + (f", {shown}" if shown else "")
        unit = display_unit(self.kind, unit)
        lines = [f"{head:>24}  {self.aggregate + ' ' + self.label + ', ' + unit:>14}  {'vs now':>8}"]
        for v, f in zip(self.values, self.objective):
            text = f"({v[0] * factor:.1f}, {v[1] * factor:.1f})" if np.ndim(v) else f"{float(v) * factor:.4g}"
            lines.append(
                f"{text:>24}  {to_display(self.kind, f, unit):>14.5g}  {100 * (f / self.baseline - 1):>+7.2f}%"
            )
        return "\n".join(lines)

    def summary(self, unit: str = "deg") -> str:
        """The sweep in a line or two: the best value against the scene's own, in the criterion's
        display unit; why no value is finite, when none is."""
        _, shown, factor = FIELDS[self.field]
        head = f"Sweep of {self.field} of radar {self.radar} ({len(self.values)} values): {self.aggregate} {self.label}"
        if not np.any(np.isfinite(self.objective)):
            return (
                f"{head} is infinite for every value: the region is not seen by enough radars, or "
                "one zone cannot tell the kinds apart (identifiability); shrink the region or take J_view"
            )
        value, best = self.best
        text = (
            f"({value[0] * factor:.1f}, {value[1] * factor:.1f})"
            if np.ndim(value)
            else f"{float(value) * factor:.4g}"
        )
        change = 100 * (best / self.baseline - 1) if np.isfinite(self.baseline) else float("nan")
        return (
            f"{head}: best {text}{' ' + shown if shown else ''}, {value_text(self.kind, best, unit)} "
            f"({change:+.2f}% against the scene's {value_text(self.kind, self.baseline, unit)})"
        )

    def as_dict(self, unit: str = "deg") -> dict:
        """JSON-ready: the field and radar, each value in library units with its objective (library
        and display units; null where infinite), the baseline and the best value."""

        def entries(value):
            return {
                k: (v if np.isfinite(v) else None)
                for k, v in value_entries(self.kind, value, unit, "objective").items()
            }

        finite = np.any(np.isfinite(self.objective))
        return {
            "field": self.field,
            "radar": self.radar,
            "aggregate": self.aggregate,
            "criterion": self.label,
            "kind": self.kind,
            "values": [
                {"value": np.asarray(v).tolist(), **entries(f)} for v, f in zip(self.values, self.objective)
            ],
            "baseline": entries(self.baseline),
            "best": {"value": np.asarray(self.best[0]).tolist(), **entries(self.best[1])} if finite else None,
        }


@eqx.filter_jit
def _sweep(
    scene: Scene, attr: str, k: int, values, region, weights, aggregate: str, cover: Coverage, question
):
    radar, in_view, registration, kind, schedule = question

    def one(v):
        column = getattr(scene, attr)
        changed = eqx.tree_at(lambda s: getattr(s, attr), scene, column.at[k].set(v))
        values = criterion_values(changed, region, radar, cover, in_view, registration, kind, schedule)
        return aggregate_values(values, weights, aggregate)

    return jax.vmap(one)(values)


def sweep(
    scene: Scene,
    region,
    field: str,
    radar: int | str,
    values,
    *,
    weights=None,
    aggregate: str = "mean",
    coverage: Coverage | None = None,
    altitude=None,
    transition: float | None = None,
    devices: Sequence[jax.Device] | None = None,
    registration: Registration | None = None,
    criterion=None,
    schedule: Schedule | None = None,
) -> Sweep:
    """The region objective (aggregate of J over `region`) for each value of one radar's field.

    **Arguments:**

    - `scene`, `region` (P, 2) km, `weights`, `aggregate` ("mean" or "max"), `coverage` (or
      `altitude`, `transition`): as for `region_objective`.
    - `field`: "position" (values (K, 2) km: candidate sites), "sigma_range" (km),
      "sigma_azimuth" (rad), "n", "max_range", "min_range", "height" (km).
    - `radar`: the radar changed, by index or name.
    - `values`: the K values, in the library's units.
    - `devices`: split the K scenes over these devices (default: `jax.local_devices()`); K need
      not divide evenly (then the batch is replicated).
    - `registration`, `criterion`: what is estimated together and the criterion aggregated (a
      `Criterion` or its text: J (default), J:KIND, J_view, J_k[:KIND]=RADAR), and `schedule`
      (balanced, scans or instants), as for `region_objective`.

    **Returns:**

    A `Sweep` (`.objective`, `.best`, `.table()`).
    """
    if field not in FIELDS:
        raise ValueError(f"sweep: unknown field {field!r}; one of {', '.join(FIELDS)}")
    k = scene.index(radar)
    attr = FIELDS[field][0]
    values = np.asarray(values, dtype=np.float64)
    want = (2,) if field == "position" else ()
    if values.ndim != 1 + len(want) or values.shape[1:] != want or values.shape[0] == 0:
        raise ValueError(
            f"sweep: values of {field!r} must have shape (K{', 2' if want else ''}), got {values.shape}"
        )
    if not np.isfinite(values).all() and field != "max_range":
        raise ValueError(f"sweep: values of {field!r} must be finite")
    # The same rules as the Scene's, for every value swept (vmap skips the Scene's checks).
    rules = {
        "sigma_range": (0.0, "> 0 km"),
        "sigma_azimuth": (0.0, "> 0 rad"),
        "n": (0.0, "> 0"),
        "max_range": (0.0, "> 0 km"),
        "min_range": (-1e-300, "≥ 0 km"),
        "height": (-1e-300, "≥ 0 km"),
    }
    if field in rules:
        low, rule = rules[field]
        bad = np.flatnonzero(~(values > low))
        if bad.size:
            raise ValueError(f"sweep: value {bad[0]} of {field!r} is {values[bad[0]]:g}; it must be {rule}")
    if field in ("max_range", "min_range") and not scene.coverage:
        scene = scene.replace(max_range=scene.max_range)  # switch coverage on
    region, weights = check_region(region, weights)
    check_aggregate(aggregate)
    registration, kr, kind, in_view = design_request(scene, registration, criterion, None, False)
    cover = coverage_of(coverage, altitude, transition)
    checked = checked_schedule(scene, registration, cover, schedule)
    if field == "n" and schedule_name(checked) != "balanced":
        raise ValueError(
            "sweep: n does not enter a real schedule (its scans or instants give the counts); sweep "
            "the scans' settings instead, or n on the balanced schedule"
        )
    question = (kr, in_view, registration, kind, checked)
    sharding = batch_sharding(devices)
    batch = place(jnp.asarray(values, scene.dtype), sharding)
    objective = np.asarray(
        _sweep(scene, attr, k, batch, region.astype(scene.dtype), weights, aggregate, cover, question)
    )
    baseline = float(
        region_objective(
            scene,
            region,
            weights,
            aggregate=aggregate,
            coverage=cover,
            registration=registration,
            criterion=criterion,
            schedule=schedule,
        )
    )
    label = criterion_label(
        None if kr is None else scene.names[kr], "azimuth", in_view
    )  # the unit shows the kind
    return Sweep(field, scene.names[k], values, objective, baseline, aggregate, kind, label)
