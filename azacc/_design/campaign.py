"""A calibration campaign: several observation zones at once, their informations pooled.

On a network no single zone serves every radar, and with the registration kinds pooling is a
necessity (a gain is identifiable only from zones at different ranges from its radar, range
offsets only from more than one zone: `docs/model.md`, section 8). `optimise_zones` places
`count` zones in a box so that a criterion of the pooled covariance P = (Σ_z w_z I(x_z))⁻¹ is
smallest.

The exact criterion is +inf wherever the pooled set is not identifiable (a radar that sees no
zone, range offset and gain of a radar seen from one range only, …): no gradient there. The
optimiser therefore works on a finite, smooth surrogate, on smooth visibility edges:

    log c_ε + log(1 + η tr(S_ε⁻¹)) + Σ_k log(1 + η / Σ_z w_z v_zk)

- c_ε is the criterion computed from the regularised information I + ε D, D = diag of the pooled
  Σ_z w_z n_k C_kᵀ W_k C_k (what each bias would carry if the tracks were known), a prior of
  relative weight ε = `REGULARISATION` on every bias;
- S_ε = D^(-1/2) I D^(-1/2) + ε 1 is the scaled information of the identifiability test
  (`_information`): tr(S_ε⁻¹), the test's own statistic, is about 1/ε along a degeneracy, so the
  middle term is a barrier of height log(η/ε) there and about η tr(S⁻¹) (10⁻⁴) at a sound design;
- v_zk is radar k's smooth visibility at zone z: a radar that no zone sees costs about
  log(η / v), which falls linearly as the nearest zone approaches its coverage (with coverage only).

The smooth edges are centred `EDGE_INSET` widths inside the sharp ones (`inset_coverage`), so
that the optimiser cannot lean on a radar's half-visibility just outside its coverage; a second
stage continues every start on edges `REFINE` times sharper, for zones that belong near an edge.

A criterion restricted to one kind or one radar would otherwise be blind to a degeneracy
elsewhere, which makes the exact value +inf all the same. Values are always reported exactly:
sharp coverage, no regularisation, +inf where the set is not identifiable; the reported start
is the one with the best exact value.
"""

import dataclasses
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._compilation import quick_jit
from .._engine.biases import KINDS, display_unit, kind_index, to_display
from .._engine.coverage import Coverage, coverage_edges, seen_at, visibility
from .._engine.criterion import DEFAULT_P, Criterion, criterion_of
from .._engine.information import covariance_from_information, pooled_information, request
from .._engine.requests import Registration
from .._engine.scene import Scene
from .._engine.sensors import Reference
from .._limits import check_count
from .._results import ShortRepr
from .constraints import box_to_unconstrained, check_bounds, halton, unconstrained_to_box
from .objectives import optimiser_coverage
from .optimise import ProgressFn, multistart_minimise

# Relative weight of the prior on every bias in the optimiser's surrogate (float64; float32 uses
# 1024 ε, above its rounding noise). The surrogate's variances exceed the exact ones by about
# ε / λ, λ the eigenvalue of the scaled information along them: negligible once identifiable.
REGULARISATION = 1e-10
# Weight of the surrogate's identifiability and coverage barriers (module docstring). The
# identifiability barrier's height is log(1 + η/ε): 9.2 in float64, but only 0.008 in float32
# (ε = 1024 ε₃₂ there), where degenerate starts are left to the exact ranking of the results.
BARRIER = 1e-6
# Candidate start sets screened per start (`optimise_zones`).
SCREENED = 8
# Nodes per side of the lattice of coincident candidate sets (`candidate_families`).
COINCIDENT_GRID = 48
# With coverage, the second stage's edges are this many times sharper than the first's.
REFINE = 8.0
# The optimiser's smooth visibility edges lie this many transition widths inside the sharp ones.
EDGE_INSET = 4.0


def inset_coverage(scene: Scene, altitude, margin: float) -> Scene:
    """The scene with its coverage (instrumented range, and the horizon at `altitude` km) shrunk
    by `margin` km at both edges, for the optimiser's smooth visibility (used with altitude None).

    A logistic edge centred on the sharp one gives a zone just outside the coverage a visibility
    of about one half, and pooled zones exploit it: a radar "seen" a little from a second range
    has its range offset and gain told apart, which the sharp coverage denies (+inf). Centred
    `margin` = 4 widths inside, the smooth visibility is below 2 % outside the coverage, and the
    optimiser prefers zones that the radars certainly see."""
    low, limit = (np.asarray(edge, dtype=np.float64) for edge in coverage_edges(scene, Coverage(altitude)))
    middle = np.where(np.isfinite(limit), (low + limit) / 2, np.inf)
    high = np.where(np.isfinite(limit), np.maximum(limit - margin, middle), np.inf)
    low = np.where(low > 0, np.minimum(low + margin, middle), 0.0)
    low = np.minimum(low, np.nextafter(high, 0))
    return scene.replace(max_range=high.astype(scene.dtype), min_range=low.astype(scene.dtype))


@dataclasses.dataclass(frozen=True, repr=False)
class ZonesResult(ShortRepr):
    """Outcome of `optimise_zones`.

    - `zones`: (count, 2) km, the best zones found; `value`: the exact criterion of the pooled
      covariance there, in the kind's library unit (rad, km, 1, s); +inf where no start found an
      identifiable campaign.
    - `covariance`: (qM, qM) the exact pooled covariance at `zones`, kind-major, library units.
    - `kinds`: the bias kinds estimated; `kind`: the criterion's kind; `worst`: the criterion is
      the worst radar's J_k of that kind; `radar`: the index of the radar whose J_k was
      minimised, or None.
    - `weights`: (count,) the zones' count multipliers.
    - `seen`: (count, M) whether radar k sees zone z (sharp coverage; all True without coverage).
    - `success`: the best start converged and its exact value is finite; `steps`: its steps.
    - `zones_per_start` (starts, count, 2) km, `values` (exact), `successes`, `steps_per_start`,
      `reasons` ("converged", or why the start failed): the same for every start.
    - `history`: (rows, starts) exp of the optimiser's surrogate after each step: the
      regularised, smooth-coverage criterion times the barriers' factors (module docstring), in
      the kind's library unit, close to the criterion at an identifiable campaign; with coverage
      the two stages' histories (`max_steps` + 1 rows at most each) one after the other; +inf
      where the surrogate exceeds the float range (zones far from a radar's sharp edge).
    - `steps_per_start`: steps of both stages; each start reports the stage with the better exact
      value (its zones, value, success and reason).
    - `best_start`: the index of the reported start; `seconds`: wall time.
    - `names`: the radars' names, in the scene's order.
    """

    zones: np.ndarray
    value: float
    covariance: np.ndarray
    kinds: tuple[str, ...]
    kind: str
    worst: bool
    radar: int | None
    weights: np.ndarray
    seen: np.ndarray
    success: bool
    steps: int
    zones_per_start: np.ndarray
    values: np.ndarray
    successes: np.ndarray
    steps_per_start: np.ndarray
    history: np.ndarray
    best_start: int
    seconds: float
    reasons: tuple[str, ...] = ()
    names: tuple[str, ...] = ()

    def sigmas(self) -> dict[str, np.ndarray]:
        """{kind: (M,) standard deviation of every radar's bias of that kind}, library units
        (+inf for a radar that no zone shows, or everywhere when the set is not identifiable)."""
        m = self.covariance.shape[0] // len(self.kinds)
        diag = np.diagonal(self.covariance)
        return {kind: np.sqrt(diag[j * m : (j + 1) * m]) for j, kind in enumerate(self.kinds)}

    def weakest(self, kind: str | None = None) -> str:
        """The name of the radar whose bias of `kind` (default: the criterion's) is worst known
        (as `TrafficForecast.weakest` names it; `names.index` gives its index)."""
        return self.names[int(np.argmax(self.sigmas()[self.kind if kind is None else kind]))]

    def label(self) -> str:
        """The criterion in words: "J (azimuth, all radars)", "worst radar's σ range" or
        "σ gain of B"."""
        if self.radar is not None:
            return f"σ {self.kind} of {self.names[self.radar]}"
        if self.worst:
            return f"worst radar's σ {self.kind}"
        return f"J ({self.kind}, all radars)"

    def zones_lat_lon(self, plane=None) -> np.ndarray | None:
        """(count, 2) the zones' latitude and longitude, degrees, on the geodetic `plane` (a
        `TangentPlane`), or None without one."""
        if plane is None:
            return None
        lat, lon = plane.to_geodetic(self.zones)
        return np.stack([lat, lon], -1)

    def outcome(self) -> str:
        """The starts in words: "16 starts, converged 15/16, identifiable 16/16, 2.31 s"."""
        starts = len(self.values)
        return (
            f"{starts} starts, converged {int(self.successes.sum())}/{starts}, identifiable "
            f"{int(np.isfinite(self.values).sum())}/{starts}, {self.seconds:.2f} s"
        )

    def as_dict(self, plane=None) -> dict:
        """JSON-ready: the criterion, the zones (km, and degrees on a geodetic `plane`), who sees
        each, the value and every radar's σ of every kind in library and display units, the
        weakest radar, convergence and every start's zones, value and reason."""
        names, sigmas = self.names, self.sigmas()
        latlon = self.zones_lat_lon(plane)

        def sigma(kind, i):
            return {
                "value": float(sigmas[kind][i]),
                "unit": KINDS[kind].unit,
                "display": float(to_display(kind, sigmas[kind][i])),
                "display_unit": display_unit(kind),
            }

        return {
            "biases": list(self.kinds),
            "criterion": {
                "kind": self.kind,
                "worst": self.worst,
                "radar": None if self.radar is None else names[self.radar],
                "label": self.label(),
            },
            "zones_km": self.zones.tolist(),
            "zones_lat_lon_deg": None if latlon is None else latlon.tolist(),
            "weights": self.weights.tolist(),
            "seen_by": [[names[k] for k in np.flatnonzero(row)] for row in self.seen],
            "value": float(self.value),
            "value_unit": KINDS[self.kind].unit,
            "value_display": float(to_display(self.kind, self.value)),
            "display_unit": display_unit(self.kind),
            "sigmas": {name: {k: sigma(k, i) for k in self.kinds} for i, name in enumerate(names)},
            "weakest_radar": self.weakest(),
            "converged": bool(self.success),
            "steps": int(self.steps),
            "seconds": float(self.seconds),
            "starts": [
                {"zones_km": z.tolist(), "value": float(v), "reason": r}
                for z, v, r in zip(self.zones_per_start, self.values, self.reasons)
            ],
        }

    def summary(self, plane=None) -> list[str]:
        """The campaign in lines of text, each indented two spaces: every zone (km, and degrees
        on a geodetic `plane`) with its weight and the radars that see it, the criterion's value
        (or why it is +inf), a table of every radar's σ of every kind (display units), and the
        weakest radar."""
        names, sigmas, kind = self.names, self.sigmas(), self.kind
        latlon = self.zones_lat_lon(plane)
        label, unit = self.label(), display_unit(kind)
        lines = []
        for z, (x, y) in enumerate(self.zones):
            place = "" if latlon is None else f"  {latlon[z, 0]:.4f}°N {latlon[z, 1]:.4f}°E"
            seen = ", ".join(names[k] for k in np.flatnonzero(self.seen[z])) or "no radar"
            lines.append(
                f"  zone {z + 1}: ({x:.1f}, {y:.1f}) km{place}  weight {self.weights[z]:g}, seen by {seen}"
            )
        if np.isfinite(self.value):
            lines.append(
                f"  {label} = {float(to_display(kind, self.value)):.4g} {unit} "
                f"({'converged' if self.success else 'NOT converged'}, {self.steps} steps)"
            )
        else:
            lines.append(
                f"  {label} = inf: no start found an identifiable campaign (a radar sees no zone, or its "
                "kinds cannot be told apart); try more --count, --starts, or a larger --bounds"
            )
        header = "".join(f"{f'σ {k}, {display_unit(k)}':>18}" for k in self.kinds)
        lines.append(f"  {'radar':<8}{header}")
        for i, name in enumerate(names):
            row = "".join(f"{to_display(k, sigmas[k][i]):>18.4g}" for k in self.kinds)
            lines.append(f"  {name:<8}{row}")
        weak = names.index(self.weakest())
        lines.append(
            f"  weakest radar for {kind}: {names[weak]} "
            f"(σ {float(to_display(kind, sigmas[kind][weak])):.4g} {unit})"
        )
        return lines


def zones_request(scene: Scene, kinds: tuple[str, ...], criterion, radar) -> tuple[int, Criterion]:
    """(the criterion's kind index among `kinds`, the `Criterion` with its J_k radar as an index)."""
    crit = criterion_of(criterion, radar)
    if crit.in_view:
        raise ValueError(
            "a campaign's criterion is over all radars (each zone is seen by those in view of it): "
            "use J, J_k=RADAR or worst, not J_view"
        )
    return kind_index(kinds, crit.kind), dataclasses.replace(crit, radar=crit.radar_index(scene))


class _ZonesProblem(eqx.Module):
    scene: Scene  # the radars, as reported
    smooth_scene: Scene  # the optimiser's: coverage inset by `EDGE_INSET` transitions (see `inset_coverage`)
    bounds: jax.Array
    weights: jax.Array
    velocity: jax.Array | None
    reference: Reference | None
    regularisation: float = eqx.field(static=True)
    kinds: tuple[str, ...] = eqx.field(static=True)
    kind: int = eqx.field(static=True)
    criterion: Criterion = eqx.field(static=True)  # its J_k radar an index
    p: float = eqx.field(static=True)
    # The optimiser's (smooth edges): a leaf, its width traced, so that both stages (and any
    # width) run one compiled program.
    cover: Coverage
    report_cover: Coverage = eqx.field(static=True)  # the reported values' (sharp)


def pick_criterion(
    variances, kind: int, num_radars: int, criterion: Criterion, *, smooth: bool, p: float = DEFAULT_P
):
    """`criterion` (its J_k radar an index) from the diagonal (..., qM) of a covariance, read from
    the block of the kind of index `kind` (`Criterion.evaluate`; the worst radar's as a power mean
    of order `p` when smooth)."""
    block = variances[..., kind * num_radars : (kind + 1) * num_radars]
    return criterion.evaluate(block, radar=criterion.radar, smooth=smooth, p=p)


def _surrogate(info, scale, regularisation: float, num_kinds: int):
    """(diag((I + ε D)⁻¹), tr(S_ε⁻¹)) with D = diag(scale), computed on the scaled
    S_ε = D^(-1/2) I D^(-1/2) + ε 1 (unit-free, diagonal ≤ 1 + ε), always positive definite. D is
    floored at ε_machine times its largest entry of the same kind, so that a bias nobody sees keeps
    a finite variance."""
    eps = jnp.finfo(info.dtype).eps
    blocks = scale.reshape(num_kinds, -1)
    floor = eps * jnp.max(blocks, -1, keepdims=True) + jnp.finfo(info.dtype).tiny
    d = jnp.where(blocks > floor, blocks, floor).reshape(-1)
    root = 1 / jnp.sqrt(d)
    s = info * root[:, None] * root[None, :]
    s = (s + s.T) / 2 + regularisation * jnp.eye(s.shape[0], dtype=s.dtype)
    factor = jax.scipy.linalg.cho_factor(s)
    inverse = jax.scipy.linalg.cho_solve(factor, jnp.eye(s.shape[0], dtype=s.dtype))
    return jnp.diagonal(inverse) / d, jnp.trace(inverse)


def _zones_fn(u, problem: _ZonesProblem):
    """The optimiser's objective, the surrogate of the module docstring at the zones of `u`."""
    zones = unconstrained_to_box(u, problem.bounds)
    scene = problem.smooth_scene
    info, scale, _, _ = pooled_information(
        scene, zones, problem.kinds, problem.velocity, problem.reference, problem.cover, problem.weights
    )
    variances, spread = _surrogate(info, scale, problem.regularisation, len(problem.kinds))
    value = pick_criterion(
        variances, problem.kind, scene.num_radars, problem.criterion, smooth=True, p=problem.p
    )
    objective = jnp.log(value) + jnp.log1p(BARRIER * spread)
    for k in range(scene.num_radars):
        r2 = jnp.sum((zones - scene.positions[k]) ** 2, -1)
        v = visibility(scene, k, r2, problem.cover)
        if v is not None:
            objective = objective + jnp.log1p(
                BARRIER / (jnp.sum(problem.weights * v) + jnp.finfo(v.dtype).tiny)
            )
    return objective


@quick_jit  # a few chunks per call
def _surrogates(u, problem: _ZonesProblem):
    return jax.vmap(_zones_fn, in_axes=(0, None))(u, problem)


@quick_jit  # a few chunks per call
def _exact(zones, problem: _ZonesProblem):
    """The exact pooled covariance (S, qM, qM) and criterion (S,) at every start's zones (S, Z, 2)."""

    def one(z):
        return pooled_information(
            problem.scene,
            z,
            problem.kinds,
            problem.velocity,
            problem.reference,
            problem.report_cover,
            problem.weights,
        )

    info, scale, seen, at = jax.vmap(one)(zones)
    cov = covariance_from_information(info, scale, seen, at, problem.scene.num_radars)
    value = pick_criterion(
        jnp.diagonal(cov, axis1=-2, axis2=-1),
        problem.kind,
        problem.scene.num_radars,
        problem.criterion,
        smooth=False,
    )
    return cov, value


def zone_starts(bounds, count: int, starts: int, key) -> np.ndarray:
    """(starts, count, 2) km: start s holds the Halton points s·count … s·count + count − 1 of the
    box (consecutive points of a low-discrepancy sequence, so every start's zones spread over the
    box; deterministic), or uniform draws from the `jax.random` key `key`."""
    b = np.asarray(bounds, dtype=np.float64)
    if key is None:
        unit = halton(starts * count, 2).reshape(starts, count, 2)
    else:
        unit = np.asarray(jax.random.uniform(key, (starts, count, 2), dtype=jnp.float32), dtype=np.float64)
    lo, hi = b[[0, 2]], b[[1, 3]]
    return lo + (hi - lo) * unit


def candidate_families(bounds, count: int, size: int, key) -> tuple[np.ndarray, ...]:
    """Candidate start sets (·, count, 2) km of three families: `size` spread sets
    (`zone_starts`); coincident sets, every zone at one node of a `COINCIDENT_GRID`² grid over
    the box, edges included (a zone observed `count` times, which spread starts never reach: the
    optimum of many scenes; a lattice, because that optimum often lies on an edge); and the
    spread sets with each one's zone nearest an edge moved onto it. One family for one zone."""
    spread = zone_starts(bounds, count, size, key)
    if count == 1:
        return (spread,)
    b = np.asarray(bounds, dtype=np.float64)
    x, y = np.linspace(b[0], b[1], COINCIDENT_GRID), np.linspace(b[2], b[3], COINCIDENT_GRID)
    nodes = np.stack(np.meshgrid(x, y), -1).reshape(-1, 1, 2)
    coincident = np.repeat(nodes, count, axis=1)
    gaps = np.stack(
        [spread[..., 0] - b[0], b[1] - spread[..., 0], spread[..., 1] - b[2], b[3] - spread[..., 1]], -1
    )
    rows = np.arange(size)
    z = np.argmin(gaps.min(-1), -1)  # per set, its zone nearest an edge, and that edge
    side = np.argmin(gaps[rows, z], -1)
    edges = spread.copy()
    edges[rows, z, side // 2] = b[side]
    return spread, coincident, edges


def _in_chunks(f, x, size: int) -> np.ndarray:
    """f over the leading axis of `x` (NumPy) in chunks of `size` (the last one padded with
    copies of its first row), so that one compiled shape serves any number of rows; the chunks
    are cut in NumPy, so that no program is compiled for them."""
    out = []
    for start in range(0, x.shape[0], size):
        chunk = x[start : start + size]
        pad = size - chunk.shape[0]
        if pad:
            chunk = np.concatenate([chunk, np.repeat(chunk[:1], pad, axis=0)])
        out.append(np.asarray(f(chunk))[: size - pad])
    return np.concatenate(out)


def distinct_best(candidates, order, quota: int, bounds) -> np.ndarray:
    """The indices of `quota` candidate sets, best first in `order`, each farther than an eighth
    of the box's diagonal (RMS over its zones, taken in sorted order) from those chosen before
    it, so that the starts explore several basins; the next best fill any shortfall."""
    b = np.asarray(bounds, dtype=np.float64)
    apart = np.hypot(b[1] - b[0], b[3] - b[2]) / 8
    keys = np.sort(candidates.view(np.complex128)[..., 0], -1)  # zones as x + iy, order-free
    chosen: list[int] = []
    for i in order:
        if len(chosen) == quota:
            break
        if all(np.sqrt(np.mean(np.abs(keys[i] - keys[j]) ** 2)) > apart for j in chosen):
            chosen.append(int(i))
    rest = [int(i) for i in order if i not in chosen]
    return np.array(chosen + rest[: quota - len(chosen)], dtype=np.int64)


def start_quotas(count: int, starts: int) -> tuple[int, ...]:
    """How many of `starts` come from each of `candidate_families`: a quarter each coincident
    and on the boundary once there are four starts, the rest spread."""
    if count == 1:
        return (starts,)
    share = starts // 4
    return starts - 2 * share, share, share


def _stage_progress(progress, stage: int, stages: int):
    """`progress` of one stage of several, as steps of the whole run and the surrogate itself
    (the solver's value is its log)."""

    def report(steps, total, best_log):
        with np.errstate(over="ignore"):
            progress(stage * total + steps, stages * total, float(np.exp(best_log)))

    return report


def optimise_zones(
    scene: Scene,
    bounds,
    count: int,
    biases=None,
    criterion=None,
    radar: int | str | None = None,
    velocity=None,
    reference: Reference | None = None,
    *,
    registration: Registration | None = None,
    weights=None,
    starts: int = 16,
    key: jax.Array | None = None,
    initial_zones=None,
    max_steps: int = 200,
    coverage: Coverage | None = None,
    altitude=None,
    transition: float | None = None,
    progress: ProgressFn | None = None,
    devices=None,
) -> ZonesResult:
    """The `count` observation zones in a box whose pooled informations estimate the biases best.

    Each zone is flown by its own straight track; the zones share the biases, so their bias
    informations add (`pooled_covariance`). A radar that sees no zone has an unestimated bias:
    its variances, and any criterion over all radars, are +inf.

    **Arguments:**

    - `scene`: the radars.
    - `bounds`: (xmin, xmax, ymin, ymax) km, the box every zone lies in.
    - `count`: the number of zones, ≥ 1.
    - `biases`: the kinds estimated together ("azimuth", "range", "gain", "time", or one
      comma-separated string).
    - `criterion`: a `Criterion` or its text: J (default; "J:KIND" or a kind's name alone for
      another kind than the first): √(tr P) over that kind's block, all radars; "worst" or
      "worst:KIND": the largest J_k of the kind over the radars (optimised through the smooth
      power mean of `DEFAULT_P`, reported exactly); "J_k[:KIND]=RADAR": one radar's.
    - `radar`: a radar's index or name: its own J_k of the criterion's kind instead.
    - `registration`: a `Registration` holding `biases`, `velocity` and `reference` (give one
      form or the other).
    - `velocity`: the aircraft's velocity, km/s, (2,) for every zone or (count, 2) one per zone;
      needed for "time".
    - `reference`: a `Reference` sensor (ADS-B) reporting over every zone, or None.
    - `weights`: (count,) count multipliers, > 0 (a zone flown twice as long counts 2); default 1.
    - `starts`: number of starts: Halton sets of `count` zones (deterministic) or, with `key`
      (a `jax.random` key), uniform draws: the `starts` best by the optimiser's surrogate of
      `SCREENED` × `starts` such sets.
    - `initial_zones`: (starts, count, 2) km, explicit starts in the box instead (`starts` and
      `key` are then unused).
    - `max_steps`: BFGS steps per start.
    - `coverage` (or `altitude`, km): where the radars see (see `J`; None: the scene's range
      limits, no horizon), with sharp edges: values are reported with them.
    - `transition`: the optimiser's own setting, not part of the question: the width of the
      smooth visibility edges it works on, km (default `DEFAULT_TRANSITION_KM`, 2 km, with
      coverage, else 0), centred `EDGE_INSET` widths inside the
      sharp edges; with coverage a second stage continues every start on edges `REFINE` times
      sharper. Values are reported with sharp coverage.
    - `progress`: called as `progress(steps, max_steps, best_surrogate)` after every segment of
      steps, `steps` counted over all stages (at most `max_steps` per stage, one stage per
      edge width); the surrogate (> 0) is the smoothed pooled criterion times its barriers.
    - `devices`: split the starts over these devices (default: `jax.local_devices()`).

    **Returns:**

    A `ZonesResult`: `.zones` (count, 2) km and `.value`, the exact criterion there (rad, km, 1
    or s, the kind's library unit).
    """
    started = time.perf_counter()
    b = check_bounds(bounds)
    count = check_count(count, "count", "zones")
    starts = check_count(starts, "starts")
    max_steps = check_count(max_steps, "max_steps")
    kinds, velocity, reference = request(scene, registration, biases, velocity, reference)
    kind, crit = zones_request(scene, kinds, criterion, radar)
    altitude, transition = optimiser_coverage(scene, coverage, altitude, transition)
    w, widths = _checked_settings(scene, count, velocity, weights, transition, altitude)
    regularisation = max(REGULARISATION, 1024 * float(jnp.finfo(scene.dtype).eps))
    problem = _zones_problem(scene, b, w, velocity, reference, kinds, (kind, crit), altitude, regularisation)
    first = _at_width(problem, widths[0], altitude)
    if initial_zones is None:
        x0 = _screened_starts(first, b, count, starts, key)
    else:
        x0 = _checked_initial_zones(initial_zones, count, b)
    run = _solve_stages(problem, widths, x0, altitude, max_steps, progress, devices)
    best = run.best()
    return ZonesResult(
        zones=run.zones[best],
        value=float(run.values[best]),
        covariance=run.cov[best],
        kinds=kinds,
        kind=kinds[kind],
        worst=crit.worst,
        radar=crit.radar,
        weights=w,
        seen=zones_seen(scene, run.zones[best], altitude),
        success=bool(run.successes[best]) and bool(np.isfinite(run.values[best])),
        steps=int(run.steps[best]),
        zones_per_start=run.zones,
        values=run.values,
        successes=run.successes,
        steps_per_start=run.steps,
        history=np.concatenate(run.histories),
        best_start=best,
        seconds=time.perf_counter() - started,
        reasons=tuple(run.reasons),
        names=tuple(scene.names),
    )


def _zones_problem(
    scene: Scene,
    bounds,
    weights,
    velocity,
    reference,
    kinds,
    criterion,
    altitude,
    regularisation=REGULARISATION,
) -> _ZonesProblem:
    """The problem of `optimise_zones` and `zones_criterion`, `criterion` = (kind index,
    `Criterion`) as `zones_request` gives it; its optimiser's edges sharp until `_at_width` sets
    them."""
    kind, crit = criterion
    return _ZonesProblem(
        scene=scene,
        smooth_scene=scene,
        bounds=jnp.asarray(bounds, scene.dtype),
        weights=jnp.asarray(weights, scene.dtype),
        velocity=velocity,
        reference=reference,
        regularisation=regularisation,
        kinds=kinds,
        kind=kind,
        criterion=crit,
        p=DEFAULT_P,
        cover=Coverage(altitude, 0.0),
        report_cover=Coverage(altitude, 0.0),
    )


def _checked_settings(scene: Scene, count: int, velocity, weights, transition, altitude):
    """`optimise_zones`' checked (weights (count,), edge widths of its stages in km), or a
    `ValueError` that says which argument to change; `transition` and `altitude` come checked
    from `optimiser_coverage`."""
    if velocity is not None and velocity.shape not in ((2,), (count, 2)):
        raise ValueError(
            f"velocity must have shape (2,) for every zone or ({count}, 2), one per zone, km/s; got {velocity.shape}"
        )
    if weights is None:
        w = np.ones(count)
    else:
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (count,) or not (np.isfinite(w).all() and (w > 0).all()):
            raise ValueError(
                f"weights must be {count} finite count multipliers > 0, one per zone; got {np.asarray(weights)!r}"
            )
    covered = scene.coverage or altitude is not None
    # With coverage, a second stage on edges `REFINE` times sharper (and nearer the sharp ones)
    # recovers what the first stage's inset edges cost zones that belong near a coverage edge.
    if covered and transition > 0:
        return w, [float(transition), float(transition) / REFINE]
    return w, [float(transition)]


def _at_width(problem: _ZonesProblem, width: float, altitude) -> _ZonesProblem:
    """`problem` with the optimiser's smooth visibility edges `width` km wide: with coverage,
    centred `EDGE_INSET` widths inside the sharp edges (`inset_coverage`)."""
    scene = problem.scene
    if (scene.coverage or altitude is not None) and width > 0:
        smooth_scene = inset_coverage(scene, altitude, EDGE_INSET * width)
        cover = Coverage(None, jnp.asarray(width, scene.dtype))
    else:
        smooth_scene, cover = scene, Coverage(altitude, width)
    return dataclasses.replace(problem, smooth_scene=smooth_scene, cover=cover)


def _screened_starts(problem: _ZonesProblem, b, count: int, starts: int, key) -> np.ndarray:
    """(starts, count, 2) km: the best of `SCREENED` × as many candidate sets of each family
    (`candidate_families`, `start_quotas`), by their exact value, then (where that is +inf, not
    identifiable) by the surrogate, which is flat far from identifiable until a zone nears the
    coverage that would cure it; spread apart (`distinct_best`)."""
    families = candidate_families(b, count, SCREENED * starts, key)
    # Evaluated in chunks of the shapes compiled anyway (the screened sets' surrogate, and
    # the exact values of `starts` sets after the solve): no program compiled for this alone.
    dtype = problem.scene.dtype
    candidates = np.concatenate(families).astype(dtype)
    exact = _in_chunks(lambda z: _exact(z, problem)[1], candidates, starts)
    surrogate = _in_chunks(
        lambda u: _surrogates(u, problem),
        box_to_unconstrained(candidates, np.asarray(b, dtype)),
        SCREENED * starts,
    )
    x0, at = [], 0
    for family, quota in zip(families, start_quotas(count, starts)):
        mine = slice(at, at + len(family))
        at += len(family)
        order = np.lexsort((surrogate[mine], exact[mine]))
        x0.append(family[distinct_best(family, order, quota, b)])
    return np.concatenate(x0)


def _checked_initial_zones(initial_zones, count: int, b) -> np.ndarray:
    """`initial_zones` as (starts, count, 2) km, or a `ValueError` if not finite or not in the box."""
    x0 = np.asarray(initial_zones, dtype=np.float64)
    if x0.ndim == 2:
        x0 = x0[None]
    if x0.ndim != 3 or x0.shape[1:] != (count, 2) or not np.isfinite(x0).all():
        raise ValueError(
            f"initial_zones must be finite, of shape (starts, {count}, 2) or ({count}, 2), km; "
            f"got shape {np.shape(initial_zones)}"
        )
    lo, hi = b[[0, 2]], b[[1, 3]]
    if not ((x0 >= lo) & (x0 <= hi)).all():
        raise ValueError(f"initial_zones must lie in the bounds {tuple(b.tolist())} km")
    return x0


@dataclasses.dataclass
class _StageRun:
    """Per start, the outcome of the stages so far: zones (S, Z, 2) km, exact covariances and
    values, the surrogate, success, steps (all stages), reasons; and every stage's history."""

    zones: np.ndarray
    cov: np.ndarray
    values: np.ndarray
    surrogate: np.ndarray
    successes: np.ndarray
    steps: np.ndarray
    reasons: list
    histories: list

    def keep_better(self, other: "_StageRun") -> "_StageRun":
        """Per start, the stage with the better exact value (`other`, the sharper, on a tie);
        steps and histories of both."""
        better = other.values <= self.values

        def pick(new, old):
            return np.where(better.reshape(better.shape + (1,) * (new.ndim - 1)), new, old)

        return _StageRun(
            zones=pick(other.zones, self.zones),
            cov=pick(other.cov, self.cov),
            values=pick(other.values, self.values),
            surrogate=pick(other.surrogate, self.surrogate),
            successes=pick(other.successes, self.successes),
            steps=self.steps + other.steps,
            reasons=[r if b else old for r, b, old in zip(other.reasons, better, self.reasons)],
            histories=self.histories + other.histories,
        )

    def best(self) -> int:
        """The reported start: the best exact value, or where nothing is identifiable, the start
        nearest to it by the surrogate."""
        finite = np.isfinite(self.values)
        if finite.any():
            return int(np.argmin(np.where(finite, self.values, np.inf)))
        return int(np.argmin(np.where(np.isfinite(self.surrogate), self.surrogate, np.inf)))


def _solve_stages(problem, widths, x0, altitude, max_steps, progress, devices) -> _StageRun:
    """Minimise the surrogate of `problem` from every start `x0` (S, Z, 2) km on each edge width
    of `widths` (km) in turn, each stage continuing the last."""
    # The box's change of variables in NumPy on the host (no program of its own).
    dtype = problem.scene.dtype
    bounds = np.asarray(problem.bounds)
    u = box_to_unconstrained(np.asarray(x0, dtype), bounds)
    run = None
    for stage, width in enumerate(widths):
        stage_problem = _at_width(problem, width, altitude)
        solved = multistart_minimise(
            _zones_fn,
            u,
            stage_problem,
            max_steps=max_steps,
            progress=None if progress is None else _stage_progress(progress, stage, len(widths)),
            devices=devices,
            cheap=True,
        )
        u = np.asarray(solved.y)
        zones = unconstrained_to_box(u, bounds)
        cov, values = (np.asarray(a) for a in _exact(zones, stage_problem))
        with np.errstate(over="ignore"):  # a surrogate beyond the float range is +inf there
            history = np.exp(np.asarray(solved.history))
        this = _StageRun(
            zones=np.asarray(zones),
            cov=cov,
            values=values,
            surrogate=np.asarray(solved.value),
            successes=np.asarray(solved.success),
            steps=np.asarray(solved.steps),
            reasons=list(solved.reasons),
            histories=[history],
        )
        run = this if run is None else run.keep_better(this)
    return run


def zones_criterion(
    scene: Scene,
    zones,
    biases=None,
    criterion=None,
    radar: int | str | None = None,
    velocity=None,
    reference: Reference | None = None,
    *,
    registration: Registration | None = None,
    weights=None,
    altitude=None,
) -> float:
    """The exact criterion of `optimise_zones` at given zones (sharp coverage).

    **Arguments:** as `optimise_zones`, with `zones` (Z, 2) km.

    **Returns:**

    The criterion, in the kind's library unit (rad, km, 1, s); +inf where the pooled set is not
    identifiable or a radar the criterion covers sees no zone.
    """
    kinds, velocity, reference = request(scene, registration, biases, velocity, reference)
    kind, crit = zones_request(scene, kinds, criterion, radar)
    zones = jnp.asarray(zones).astype(scene.dtype)
    if zones.ndim != 2 or zones.shape[-1] != 2 or zones.shape[0] == 0:
        raise ValueError(f"zones must have shape (Z, 2) km with Z ≥ 1; got {zones.shape}")
    count = zones.shape[0]
    w = jnp.ones(count, scene.dtype) if weights is None else jnp.asarray(weights).astype(scene.dtype)
    if w.shape != (count,):
        raise ValueError(f"weights must have shape ({count},), one per zone; got {w.shape}")
    problem = _zones_problem(scene, np.zeros(4), w, velocity, reference, kinds, (kind, crit), altitude)
    _, value = _exact(zones[None], problem)
    return float(value[0])


def zones_seen(scene: Scene, zones, altitude=None) -> np.ndarray:
    """(Z, M) bool: whether radar k sees zone z (sharp coverage: instrumented range, and the
    horizon at `altitude` km; everywhere when the scene has no coverage and `altitude` is None).

    **Arguments:** `scene`; `zones` (Z, 2) km; `altitude`, km or None.
    """
    return seen_at(scene, np.asarray(zones).reshape(-1, 2), Coverage(altitude))
