"""The segment GLS of eq. (5): the biases from the plots of one short straight segment, linearised
at its centre, and the small-region check that says when the linearisation holds."""

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._engine.covariance import frozen_geometry
from .._engine.scene import Scene
from .._results import ShortRepr
from .plots import Plots

# Small-region thresholds (docs/model.md): relative range change ε and direction change δ, per radar.
DEFAULT_EPSILON = 0.05
DEFAULT_DELTA = 0.05


@dataclasses.dataclass(frozen=True, repr=False)
class SegmentEstimate(ShortRepr):
    """GLS of one short straight segment, eq. (5), linearised at `centre` (eq. 2).

    - `biases` (M,) rad and their `covariance` (M, M) rad², P_λλ of eq. (5) for these instants;
      `std` (M,) rad.
    - `state`: (x0, y0, vx, vy) km, km/s at the plots' mean instant `t_ref` s; `state_covariance`.
    - `epsilon`, `delta`: the largest relative range change and direction change from `centre`
      over the plots, every radar; `small_region`: both below their thresholds, i.e. the
      linearisation (and J) can be trusted for this segment.
    """

    names: tuple[str, ...]
    biases: np.ndarray
    covariance: np.ndarray
    std: np.ndarray
    state: np.ndarray
    state_covariance: np.ndarray
    t_ref: float
    centre: np.ndarray
    epsilon: float
    delta: float
    small_region: bool


def gls_segment(scene: Scene, marks, tau, radar, centre):
    """ŷ = (x0, v, λ) and P by eq. (5), with e_1k, e_2k, r_k frozen at `centre` (eqs. 2, 4).

    Plain JAX: vmaps over trials (marks) for Monte Carlo.
    """
    m = scene.num_radars
    r, _, e2, w, _ = frozen_geometry(scene, centre)
    w = w[radar]
    eye = jnp.broadcast_to(jnp.eye(2, dtype=marks.dtype), (tau.size, 2, 2))
    bias_col = (r[radar, None] * e2[radar])[:, :, None] * jax.nn.one_hot(radar, m, dtype=marks.dtype)[
        :, None, :
    ]
    c = jnp.concatenate([eye, tau[:, None, None] * eye, bias_col], -1)  # C_i, (N, 2, 4 + M)
    info = jnp.einsum("nai,nab,nbj->ij", c, w, c)
    rhs = jnp.einsum("nai,nab,nb->i", c, w, marks)
    cov = jnp.linalg.inv(info)
    return cov @ rhs, cov


def small_region(scene: Scene, points, centre) -> tuple[float, float]:
    """(ε, δ) of docs/model.md (section 2): the largest |r_k(x) − r_k(x*)| / r_k(x*) and |e_1k(x) − e_1k(x*)| over
    the points x and every radar k."""
    pos = np.asarray(scene.positions)
    d0 = np.asarray(centre) - pos
    r0 = np.hypot(*d0.T)
    d = np.asarray(points)[:, None, :] - pos[None]
    r = np.hypot(d[..., 0], d[..., 1])
    if np.any(r0 == 0) or np.any(r == 0):  # on a radar: no direction, the approximation fails
        return math.inf, math.inf
    eps = np.max(np.abs(r - r0) / r0)
    delta = np.max(np.hypot(*(d / r[..., None] - d0 / r0[:, None]).transpose(2, 0, 1)))
    return float(eps), float(delta)


def estimate_segment(
    plots: Plots,
    scene: Scene,
    *,
    centre=None,
    epsilon_max: float = DEFAULT_EPSILON,
    delta_max: float = DEFAULT_DELTA,
) -> SegmentEstimate:
    """Estimate the biases from the plots of one short straight segment by GLS, eq. (5).

    **Arguments:**

    - `plots`: the segment's plots (one aircraft, straight and level).
    - `scene`: the radars (positions and σ's; `n` is not used).
    - `centre`: the linearisation point x*, km; default the mean of the plotted marks.
    - `epsilon_max`, `delta_max`: thresholds of the small-region check.

    **Returns:**

    A `SegmentEstimate`.
    """
    if len(plots) < 4 + scene.num_radars:
        raise ValueError(
            f"{len(plots)} plots cannot determine 4 track parameters and {scene.num_radars} biases"
        )
    silent = [n for k, n in enumerate(scene.names) if not np.any(plots.radar == k)]
    if silent:
        raise ValueError(f"radar {silent[0]!r} has no plots in this segment, so its bias cannot be estimated")
    dtype = scene.dtype
    marks = plots.marks(scene.positions, scene.height)  # slant ranges (with altitudes) to the plane
    centre = marks.mean(0) if centre is None else np.asarray(centre, dtype=np.float64)
    t_ref = float(plots.time.mean())
    y, cov = _gls_segment_jit(
        scene,
        jnp.asarray(marks, dtype),
        jnp.asarray(plots.time - t_ref, dtype),
        jnp.asarray(plots.radar),
        jnp.asarray(centre, dtype),
    )
    y, cov = np.asarray(y), np.asarray(cov)
    if not np.all(np.isfinite(cov)):
        raise ValueError(
            "the segment's information matrix is singular: the radars are collinear with it "
            "or a radar's plots cannot separate its bias from the track"
        )
    eps, delta = small_region(scene, marks, centre)
    return SegmentEstimate(
        names=scene.names,
        biases=y[4:],
        covariance=cov[4:, 4:],
        std=np.sqrt(np.diag(cov)[4:]),
        state=y[:4],
        state_covariance=cov[:4, :4],
        t_ref=t_ref,
        centre=centre,
        epsilon=eps,
        delta=delta,
        small_region=bool(eps < epsilon_max and delta < delta_max),
    )


_gls_segment_jit = eqx.filter_jit(gls_segment)
