"""Sensitivities: which radar upgrade or move pays off most for a region of interest."""

import dataclasses

import equinox as eqx
import jax
import numpy as np

from .._engine.biases import display_unit, to_display
from .._engine.coverage import Coverage, coverage_of
from .._engine.identifiability import one_zone_reason
from .._engine.requests import Registration, Schedule, schedule_name
from .._engine.scene import Scene
from .._engine.schedule import checked_schedule
from .._results import ShortRepr
from .._units import to_rad
from .objectives import check_aggregate, check_region, criterion_values, design_request
from .siting import json_unit, sites_objective, visible_counts


@dataclasses.dataclass(frozen=True, repr=False)
class Sensitivities(ShortRepr):
    """The aggregate of J over a region and its derivatives with respect to every radar field.

    - `value`: the aggregate, in the library unit of the criterion's `kind` (rad for azimuth);
      `gradient`: a `Scene` of derivatives (that unit per km for positions and sigma_range, per
      rad for sigma_azimuth, per measurement for n).
    - `halve_sigma_azimuth`, `halve_sigma_range`, `double_n`: (M,) the aggregate recomputed (not
      linearised) with that change to one radar at a time, same unit.
    - `kind`: the bias kind the criterion measures.
    - `schedule`: "balanced" (eq. 7), or "exact" (scans, instants), whose counts come from the
      schedule: there `n` does not enter, and its columns are left out.
    """

    names: tuple[str, ...]
    label: str
    value: float
    gradient: Scene
    halve_sigma_azimuth: np.ndarray
    halve_sigma_range: np.ndarray
    double_n: np.ndarray
    kind: str = "azimuth"
    schedule: str = "balanced"

    def table(self, unit: str = "arcmin") -> str:
        """A table a person can read, in `unit` ("deg", "arcmin", "mrad" or "rad") for azimuth,
        else in the kind's display unit (m, ppm, ms)."""

        def shown(value):  # the criterion's value in its display unit
            return to_display(self.kind, value, unit)

        shown_unit = display_unit(self.kind, unit)
        g = self.gradient
        d_sr = shown(np.asarray(g.sigma_range) * 0.01)  # per 10 m
        d_sa = shown(np.asarray(g.sigma_azimuth) * to_rad(0.01, "deg"))  # per 0.01°
        d_n = shown(np.asarray(g.n))
        d_pos = np.asarray(g.positions)
        slope = shown(np.hypot(d_pos[:, 0], d_pos[:, 1]))
        # Moving against the gradient lowers the aggregate; bearing clockwise from north.
        bearing = np.degrees(np.arctan2(-d_pos[:, 0], -d_pos[:, 1])) % 360

        def pct(v):
            return [f"{100 * (x / self.value - 1):+.2f} %" for x in v]

        head = (
            f"{self.label} = {shown(self.value):.5g} {shown_unit}. Effect on it of a change to one radar:\n"
            f"{'radar':<8}{'σ_range +10 m':>14}{'σ_az +0.01°':>13}{'n +1':>12}{'move 1 km':>11}"
            f"{'toward':>8}{'halve σ_az':>12}{'halve σ_r':>11}{'double n':>10}"
        )
        rows = [head]
        counted = self.schedule == "balanced"
        for k, name in enumerate(self.names):
            rows.append(
                f"{name:<8}{d_sr[k]:>+14.3g}{d_sa[k]:>+13.3g}"
                + (f"{d_n[k]:>+12.3g}" if counted else f"{'—':>12}")
                + f"{-slope[k]:>+11.3g}{bearing[k]:>7.0f}°"
                f"{pct(self.halve_sigma_azimuth)[k]:>12}{pct(self.halve_sigma_range)[k]:>11}"
                + (f"{pct(self.double_n)[k]:>10}" if counted else f"{'—':>10}")
            )
        rows.append(
            f"(first four columns: change in {shown_unit}, linearised; last three: recomputed, relative)"
        )
        if not counted:
            rows.append("(a real schedule: its scans or instants give the counts, so n does not enter)")
        best = self.best_upgrade()
        rows.append(
            f"Best single upgrade: {best[0]} of radar {best[1]} lowers {self.label} by {best[2]:.2f} %."
        )
        return "\n".join(rows)

    def as_dict(self) -> dict:
        """The sensitivities as JSON-ready data, in library units named in the keys (`json_unit`:
        rad for azimuth, km, ratio or s): `per_radar` {radar: the derivatives with respect to its
        σ_range (per km), σ_azimuth (per rad), n and position (per km), and the criterion after
        halving each σ or doubling n}, and `best_upgrade` {`change`, `radar`,
        `decrease_percent`}."""
        u = json_unit(self.kind)
        counted = self.schedule == "balanced"  # else n does not enter: null
        g = self.gradient
        what, who, pct = self.best_upgrade()
        per_radar = {
            name: {
                f"d_value_d_sigma_range_{u}_per_km": float(g.sigma_range[k]),
                f"d_value_d_sigma_azimuth{'' if u == 'rad' else f'_{u}_per_rad'}": float(g.sigma_azimuth[k]),
                f"d_value_d_n_{u}": float(g.n[k]) if counted else None,
                f"d_value_d_position_{u}_per_km": [float(v) for v in g.positions[k]],
                f"halve_sigma_azimuth_{u}": float(self.halve_sigma_azimuth[k]),
                f"halve_sigma_range_{u}": float(self.halve_sigma_range[k]),
                f"double_n_{u}": float(self.double_n[k]) if counted else None,
            }
            for k, name in enumerate(self.names)
        }
        return {
            "per_radar": per_radar,
            "best_upgrade": {"change": what, "radar": who, "decrease_percent": pct},
        }

    def best_upgrade(self) -> tuple[str, str, float]:
        """(what, radar name, % decrease) of the most effective of the recomputed upgrades."""
        options = {
            "halving σ_azimuth": self.halve_sigma_azimuth,
            "halving σ_range": self.halve_sigma_range,
        }
        if self.schedule == "balanced":  # on a real schedule n does not enter
            options["doubling n"] = self.double_n
        what, values = min(options.items(), key=lambda kv: kv[1].min())
        k = int(np.argmin(values))
        return what, self.names[k], 100 * (1 - values[k] / self.value)


# Module-level programs, the question's settings static: a second call with the same question
# (the same shapes) reuses them. A function jitted inside `sensitivities` was a new one per call,
# and compiled again every time.
@eqx.filter_jit
def _objective(scene: Scene, region, weights, question: dict):
    return sites_objective(scene, region, weights, **question)


@eqx.filter_jit
def _gradient(scene: Scene, region, weights, question: dict):
    return jax.grad(lambda s: sites_objective(s, region, weights, **question))(scene)


def sensitivities(
    scene: Scene,
    region,
    weights=None,
    aggregate: str = "mean",
    *,
    radar: int | str | None = None,
    coverage: Coverage | None = None,
    altitude=None,
    transition: float | None = None,
    in_view: bool = False,
    registration: Registration | None = None,
    criterion=None,
    schedule: Schedule | None = None,
) -> Sensitivities:
    """Gradient of the aggregate of J (or J_k) over a region with respect to every radar field.

    **Arguments:**

    - `scene`: the radars; `region`: (P, 2) km; `weights`: (P,) traffic weights or None.
    - `aggregate`: "mean" or "max" (the true maximum; its gradient is that at the worst point).
    - `radar`: None for J, or a radar's index or name for its J_k.
    - `coverage` (or `altitude`, `transition`): where the radars see, as for `J`; a transition
      width > 0 gives derivatives with respect to the coverage limits too.
    - `in_view`: for J: False (default) for the honest J over all radars (infinite, hence an
      error, where a radar does not see a region point); True for J over the radars in view.
    - `registration`: what is estimated together (a `Registration`: kinds, velocity, reference
      sensor; default azimuth biases alone); `criterion`: a `Criterion` or its text instead of
      `radar` and `in_view` (for example "J:gain", the accuracy of the gain biases).
    - `schedule`: when the radars measure, as for `J` (balanced, the radars' `Scans`, `Instants`).

    **Returns:**

    `Sensitivities`, with `.table()` for people and `.gradient` (a `Scene`) for programs.
    """
    region, weights = check_region(region, weights)
    region = region.astype(scene.dtype)
    check_aggregate(aggregate)
    registration, k, kind, in_view = design_request(scene, registration, criterion, radar, in_view)
    cover = coverage_of(coverage, altitude, transition)
    schedule = checked_schedule(scene, registration, cover, schedule)

    question = dict(
        aggregate=aggregate,
        radar=k,
        cover=cover,
        in_view=in_view,
        registration=registration,
        kind=kind,
        schedule=schedule,
    )

    def f(s):
        return _objective(s, region, weights, question)

    value = f(scene)
    if not np.isfinite(float(value)):
        j = np.asarray(criterion_values(scene, region, k, cover, in_view, registration, kind, schedule))
        bad = np.flatnonzero(~np.isfinite(j))
        reason = one_zone_reason(
            scene, np.asarray(region)[bad[0]], registration, "in the region", cover.sharp()
        )
        if reason is not None:  # a degeneracy of the kinds: no region helps
            raise ValueError(f"the region's {aggregate} of J is infinite: {reason}")
        seen = visible_counts(scene, np.asarray(region), cover.altitude)
        m = scene.num_radars
        if k is None and not in_view and np.any(seen[bad] < m):
            unseen = int(np.count_nonzero(seen < m))
            raise ValueError(
                f"the region's {aggregate} of J is infinite: {unseen} of its {len(seen)} points are not "
                f"seen by all {m} radars, and the honest J counts every radar's bias (+inf where a radar "
                "does not see); shrink the region to where every radar sees, or take J over the radars "
                "in view (in_view=True, --criterion J_view)"
            )
        pos = np.asarray(scene.positions)
        near = [
            f"({region[i, 0]:g}, {region[i, 1]:g}) km"
            + (
                f", on radar {scene.names[int(np.argmin(np.hypot(*(pos - np.asarray(region[i])).T)))]!r}"
                if np.min(np.hypot(*(pos - np.asarray(region[i])).T)) < 1e-6
                else ""
            )
            for i in bad[:3]
        ]
        raise ValueError(
            f"the region's {aggregate} of J is infinite: J is infinite at {bad.size} of its points "
            f"({'; '.join(near)}{' …' if bad.size > 3 else ''}) — on a radar, seen by fewer than two "
            "radars, or collinear with them; move the region off those points"
        )
    gradient = _gradient(scene, region, weights, question)
    m = scene.num_radars

    def what_if(field, factor):
        out = np.empty(m)
        base = np.asarray(getattr(scene, field))
        for j in range(m):
            changed = base.copy()
            changed[j] *= factor
            out[j] = float(f(scene.replace(**{field: changed})))
        return out

    label = (
        ("mean" if aggregate == "mean" else "worst-case")
        + ((" J_view" if in_view else " J") if k is None else f" J_k ({scene.names[k]})")
        + ("" if kind == "azimuth" else f" of the {kind} biases")
    )
    return Sensitivities(
        names=scene.names,
        label=label,
        value=float(value),
        gradient=gradient,
        halve_sigma_azimuth=what_if("sigma_azimuth", 0.5),
        halve_sigma_range=what_if("sigma_range", 0.5),
        double_n=what_if("n", 2.0),
        kind=kind,
        schedule=schedule_name(schedule),
    )
