"""What cannot be told apart, and why, in a surveillance engineer's words.

The null space of the scaled bias information (see `_information`) holds the combinations of
biases that the plots cannot see. Each known degeneracy of radar registration is a family of such
combinations; a null space that contains one is named by it:

- a radar with no information (it sees no zone, or has no plots): all of its kinds;
- one radar's range offset and gain (every zone it sees lies at one range from it);
- a common time offset: the same τ for every radar moves every plot along its track;
- a common translation: range offsets (with azimuth biases) that shift every radar's plots by one
  vector, which the track's position absorbs.

Whatever is left is reported as the parameters it involves.
"""

import dataclasses

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._results import ShortRepr
from .biases import parameter_names
from .covariance import SINGULAR_RTOL, as_points
from .coverage import Coverage, coverage_of
from .information import pooled_information, request
from .requests import Solver, select_solver
from .scene import Scene
from .sensors import Reference

# Compiled as one program: run eagerly, its few hundred operations were compiled one by one
# (about 150 programs, 20 s of a cold `azacc map` whose map is +inf everywhere).
_pooled_information = eqx.filter_jit(pooled_information)


@dataclasses.dataclass(frozen=True, repr=False)
class Identifiability(ShortRepr):
    """Whether a set of bias kinds can be estimated, and what cannot be told apart.

    - `identifiable`: True when every bias is estimable.
    - `reasons`: one sentence per degeneracy found (empty when identifiable).
    - `parameters`: 'kind:radar' for each entry of the kind-major bias vector.
    - `null_space`: (qM, d) orthonormal combinations of the scaled parameters that the plots
      cannot see (d = 0 when identifiable).
    - `smallest`: the smallest eigenvalue of the scaled information (the fraction of the
      worst-determined combination's information that survives the track's estimation).
    """

    identifiable: bool
    reasons: tuple[str, ...]
    parameters: tuple[str, ...]
    null_space: np.ndarray
    smallest: float

    def __str__(self) -> str:
        if self.identifiable:
            return "identifiable: every bias can be estimated"
        return "not identifiable:\n" + "\n".join(f"  - {r}" for r in self.reasons)


def _and(words) -> str:
    words = list(words)
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]


def _null_space(info: np.ndarray, scale: np.ndarray, tol: float):
    d = 1 / np.sqrt(np.where(scale > 0, scale, 1))
    s = info * np.outer(d, d)
    s[scale <= 0, :] = 0
    s[:, scale <= 0] = 0
    eigval, eigvec = np.linalg.eigh((s + s.T) / 2)
    return eigvec[:, eigval <= tol], float(eigval.min())


def _supported_on(null: np.ndarray, mask: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """An orthonormal basis (qM, d) of the null-space vectors with no weight outside `mask`."""
    if null.shape[1] == 0:
        return np.zeros((null.shape[0], 0))
    outside = null[~mask]
    if outside.size == 0:
        return null
    _, sv, vt = np.linalg.svd(outside, full_matrices=True)
    sv = np.concatenate([sv, np.zeros(vt.shape[0] - sv.size)])
    return null @ vt[sv <= tol].T


def _in_span(null: np.ndarray, direction: np.ndarray, tol: float = 1e-6) -> bool:
    direction = direction / np.linalg.norm(direction)
    return bool(np.linalg.norm(direction - null @ (null.T @ direction)) < tol)


def variance_shares(covariance, parts) -> np.ndarray:
    """Each part's share of every parameter's variance, (parts, n): (P I_f P)_ii / P_ii, with
    P = (Σ_f I_f)⁻¹ the `covariance` (n, n) and I_f the `parts` (parts, n, n) of its information
    (a route's flights, an archive's files). The shares sum to 1 over the parts (Σ_f P I_f P =
    P), and a part whose information is null (a file whose every track one radar alone saw, for
    azimuth biases) has share 0. NaN where P_ii is not a positive finite number."""
    cov = np.asarray(covariance, np.float64)
    part = np.einsum("ia,rab,ib->ri", cov, np.asarray(parts, np.float64), cov)
    diag = np.diag(cov)
    positive = np.isfinite(diag) & (diag > 0)
    return np.where(positive, part / np.where(positive, diag, 1.0), np.nan)


def explain(info, scale, kinds, names, rtol=None) -> tuple[list[str], np.ndarray, float]:
    """The reasons, the null space and the smallest scaled eigenvalue of a bias information
    (qM, qM) with the diagonal `scale` (qM,) of the information before the tracks' elimination.

    Each reason explains some directions of the null space, in this order: radars that see
    nothing shared, kinds one radar cannot tell apart, a common time offset, and whatever is left
    (a common translation, or a named combination)."""
    # Rounding of the dtype the information was computed in sets the noise floor: read it first.
    floor = 1e3 * float(np.finfo(np.asarray(info).dtype).eps)
    info, scale = np.asarray(info, np.float64), np.asarray(scale, np.float64)
    m, q = len(names), len(kinds)
    tol = SINGULAR_RTOL * q * m * np.finfo(np.float64).eps if rtol is None else rtol
    null, smallest = _null_space(info, scale, max(tol, floor))
    reasons, explained = _radar_reasons(null, scale, kinds, names)
    common = _common_time_offset(scale, kinds, m)
    if common is not None and _in_span(null, common, 1e-4):
        reasons.append(
            "a common time offset: the same time offset of every radar moves all plots along the "
            "track, which the track's timing absorbs — add a reference sensor (ADS-B: reference= in the "
            "model, a recording's CAT021 reports in estimation); radar plots alone never fix it (estimate "
            'the others without "time")'
        )
        explained.append(common)
    reasons += _unexplained_reasons(null, explained, kinds, names)
    if null.shape[1] and not reasons:
        reasons.append("the bias information is singular")
    return reasons, null, smallest


def _radar_reasons(null, scale, kinds, names) -> tuple[list[str], list[np.ndarray]]:
    """The reasons of single radars — those that see nothing shared, and the kinds one radar
    cannot tell apart — and the null-space directions they explain."""
    m, q = len(names), len(kinds)
    explained, blind = [], []
    alike: dict[tuple[str, ...], list[str]] = {}  # kinds a radar cannot tell apart -> radars
    for k, name in enumerate(names):
        own = np.zeros(q * m, bool)
        own[[j * m + k for j in range(q)]] = True
        if np.all(scale[own] <= 0) or all(_in_span(null, np.eye(q * m)[i]) for i in np.flatnonzero(own)):
            blind.append(name)
            explained += [np.eye(q * m)[i] for i in np.flatnonzero(own)]
            continue
        basis = _supported_on(null, own)
        if basis.shape[1]:
            weight = np.linalg.norm(basis, axis=1)
            alike.setdefault(
                tuple(kind for j, kind in enumerate(kinds) if weight[j * m + k] > 1e-3), []
            ).append(name)
            explained += list(basis.T)
    reasons = []
    if blind:
        reasons.append(
            f"{_radars(blind)}: no bias can be told apart from the tracks — "
            + ("it sees" if len(blind) == 1 else "they see")
            + " no zone, or no aircraft that another radar (or a reference sensor) sees too"
        )
    for group, who in alike.items():
        if set(group) == {"range", "gain"}:
            reasons.append(
                f"{_radars(who)}: range offset and range gain cannot be told apart — every zone seen lies "
                "at one range from the radar; add a zone at another range"
            )
        else:
            reasons.append(
                f"{_radars(who)}: the {_and(group)} biases cannot be told apart — they move the radar's "
                "plots alike at every zone it sees; add zones at other ranges and directions"
                + (", or on other headings" if "time" in group else "")
            )
    return reasons, explained


def _radars(names: list[str]) -> str:
    return f"radar {names[0]!r}" if len(names) == 1 else "radars " + ", ".join(map(repr, names))


def _common_time_offset(scale, kinds, m: int) -> np.ndarray | None:
    """The direction (qM,) of one time offset shared by every radar, in the scaled coordinates;
    None where time is not asked or no radar's time offset has information."""
    if "time" not in kinds:
        return None
    common = np.zeros(len(kinds) * m)
    time = [kinds.index("time") * m + k for k in range(m)]
    common[time] = np.sqrt(np.where(scale > 0, scale, 0))[time]
    return common if np.any(common) else None


def _unexplained_reasons(null, explained, kinds, names) -> list[str]:
    """The reason for the null space's directions that `explained` does not span: a common
    translation where it moves several radars, else the combination of biases it holds."""
    m, q = len(names), len(kinds)
    if explained:
        basis = np.linalg.qr(np.column_stack(explained))[0]
        rest = null - basis @ (basis.T @ null)
    else:
        rest = null
    u, sv, _ = np.linalg.svd(rest, full_matrices=False) if rest.size else (None, np.zeros(0), None)
    rest = u[:, sv > 1e-6] if sv.size else np.zeros((q * m, 0))
    if not rest.shape[1]:
        return []
    weight = np.linalg.norm(rest, axis=1).reshape(q, m)
    involved = [kinds[j] for j in range(q) if weight[j].max() > 1e-3]
    if int(np.sum(weight.max(0) > 1e-3)) >= 2:
        # What the track's position absorbs: shifts that move every radar's plots alike.
        return [
            f"a common translation ({rest.shape[1]} direction{'s' if rest.shape[1] > 1 else ''}): "
            f"the {_and(involved)} biases of all radars can shift every plot by one vector, which "
            "the track's position absorbs — pool zones seen from different directions (and ranges), or "
            "add a reference sensor (ADS-B)"
        ]
    params = parameter_names(tuple(kinds), tuple(names))
    top = [i for i in np.argsort(-weight.T.reshape(-1)) if weight.T.reshape(-1)[i] > 1e-3][:4]
    return [f"a combination of {', '.join(params[i] for i in top)} cannot be seen by the plots"]


def identifiability(
    scene: Scene,
    zones,
    biases=None,
    velocity=None,
    reference: Reference | None = None,
    *,
    weights=None,
    coverage: Coverage | None = None,
    altitude=None,
    registration=None,
) -> Identifiability:
    """Which biases zones flown by separate tracks can estimate, and what they cannot tell apart.

    **Arguments:** as `pooled_covariance` (`zones` (Z, 2) km, or one zone (2,); a `registration`
    instead of `biases`, `velocity`, `reference`; a `coverage` instead of `altitude`).

    **Returns:**

    An `Identifiability`; `str()` of it reads as a report.
    """
    kinds, velocity, reference = request(scene, registration, biases, velocity, reference)
    zones = as_points(scene, zones).reshape(-1, 2)
    w = jnp.ones(zones.shape[0], scene.dtype) if weights is None else jnp.asarray(weights).astype(scene.dtype)
    info, scale, _, _ = _pooled_information(
        scene, zones, kinds, velocity, reference, coverage_of(coverage, altitude), w
    )
    reasons, null, smallest = explain(
        np.asarray(info),
        np.asarray(scale),
        kinds,
        scene.names,
        SINGULAR_RTOL * len(kinds) * scene.num_radars * float(np.finfo(np.asarray(info).dtype).eps),
    )
    return Identifiability(
        not reasons, tuple(reasons), tuple(parameter_names(kinds, scene.names)), null, smallest
    )


def one_zone_reason(
    scene: Scene, point, registration, where: str, cover: Coverage | None = None
) -> str | None:
    """Why no single zone can answer `registration`'s question, as one sentence, or None.

    The closed form's question (azimuth alone, no reference sensor) is answered by one zone
    wherever the geometry allows, so None. Beyond it, what one zone's plots cannot tell apart does
    not depend on where the zone is (a common translation, range against gain, a common time
    offset): `identifiability` at `point` (2,) km says it for every point. `where` names the
    place searched ("on this map", "in the box")."""
    if select_solver(registration) is Solver.CLOSED_FORM:
        return None
    report = identifiability(scene, [point], coverage=cover, registration=registration)
    if report.identifiable:
        return None
    return (
        f"{', '.join(registration.kinds)} cannot be estimated from one zone anywhere {where}: "
        + "; ".join(report.reasons)
    )
