"""The elimination of a track: one rule for every place that removes a track from the information.

A track θ — a zone's position x_0 (p = 2, balanced schedules), a flown leg's start and velocity
(x_0, v) (p = 4), a leg the estimator fits — is estimated from the same plots as the biases β.
Its elimination by the Schur complement (eq. 6) leaves the bias information

    I = F_ββ − F_βθ F_θθ⁻¹ F_θβ.

The rule, written once here (`track_factor`, `eliminate`):

1. Equilibrate F_θθ by its diagonal: F̃ = E F_θθ E, E = diag(F_θθ)^(-1/2), and B̃ = E F_θβ. F̃ is
   unit-free (its entries at most 1 in magnitude), whatever the units of θ (km, km/s) and the
   origin of time.
2. A track parameter without information (a zero diagonal: a leg no radar sees, a zone outside
   every coverage, a padding leg) has no coupling either (F is positive semi-definite): its row
   and column of F̃ become the identity's, which leaves it out exactly.
3. F̃ counts as singular by the identifiability rule's threshold (`SINGULAR_RTOL`): when
   1/tr(F̃⁻¹), a lower bound of its smallest eigenvalue within a factor p, is at most
   SINGULAR_RTOL · p · ε — the plots do not determine the track (a leg seen at one instant).
   That is decided without gradients; a singular F̃ is lifted by a ridge of that same size,
   SINGULAR_RTOL · p · ε · I, which tends to the elimination by the pseudo-inverse (the coupling
   lies in F_θθ's range) and keeps the value and its gradients finite. A regular F̃ is factored
   as it is.
4. Cholesky F̃ = L Lᵀ, unrolled on the entries (p ≤ 4: elementwise work over any batch of
   points or legs, which XLA fuses), Y = L⁻¹ B̃ and I = F_ββ − Yᵀ Y, symmetric by construction
   (F_ββ's two triangles averaged).

Two places eliminate a track by another algebra, for a reason, and share this rule's threshold
and its small inverses (`spd_inverse`, `spd_inverses`):

- The O(M) solvers (`woodbury_solve`, the maps' fused passes, `scan_azimuth_variances`) never
  form the qM × qM information: they need its inverse, P = A⁻¹ + A⁻¹ U T⁻¹ Uᵀ A⁻¹ with
  T = F − Uᵀ A⁻¹ U, over per-radar q × q blocks. There the track's p × p matrix inverted is T
  (the track with the biases free), not F_θθ, and a singular T means unidentifiable biases
  (+inf), not a track to be lifted.
- The estimator's Levenberg–Marquardt step damps the track's block: it factors
  F̃ + μ I (Marquardt's μ diag F_θθ, equilibrated) by `track_factor(..., damping=μ)` and solves
  for the legs' update with the same factor; at μ = 0 its reduced information is `eliminate`'s.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .covariance import SINGULAR_RTOL


def cholesky_entries(a):
    """The lower Cholesky factor of a small symmetric positive definite matrix given as a nested
    list of arrays (n × n, any common shape): the same nested layout, None above the diagonal.
    A matrix that is not positive definite gives NaN."""
    n = len(a)
    low = [[None] * n for _ in range(n)]
    for j in range(n):
        low[j][j] = jnp.sqrt(a[j][j] - sum(low[j][k] * low[j][k] for k in range(j)))
        for i in range(j + 1, n):
            low[i][j] = (a[i][j] - sum(low[i][k] * low[j][k] for k in range(j))) / low[j][j]
    return low


def spd_inverse(a):
    """Inverse of a small symmetric positive definite matrix (nested list, n ≤ 4) by an unrolled
    Cholesky factorisation (`cholesky_entries`). A matrix that is not positive definite gives NaN."""
    n = len(a)
    low = cholesky_entries(a)
    inv = [[None] * n for _ in range(n)]  # L⁻¹, lower triangular
    for i in range(n):
        inv[i][i] = 1 / low[i][i]
        for j in range(i):
            inv[i][j] = -sum(low[i][k] * inv[k][j] for k in range(j, i)) / low[i][i]
    return [[sum(inv[k][i] * inv[k][j] for k in range(max(i, j), n)) for j in range(n)] for i in range(n)]


def spd_inverses(s):
    """Inverses of symmetric positive definite matrices (..., n, n), n ≤ 4, by the unrolled
    Cholesky of `spd_inverse` on their entries; NaN where a matrix is not positive definite."""
    n = s.shape[-1]
    inverse = spd_inverse([[s[..., i, j] for j in range(n)] for i in range(n)])
    return jnp.stack([jnp.stack(row, -1) for row in inverse], -2)


def singular_threshold(size: int, dtype) -> float:
    """The identifiability rule's threshold for a unit-free matrix of `size`: SINGULAR_RTOL ×
    size × ε. A scaled matrix whose 1/tr(inverse) is at most this counts as singular."""
    return SINGULAR_RTOL * size * float(jnp.finfo(dtype).eps)


class TrackFactor(NamedTuple):
    """F_θθ factored by the rule of this module (equilibrated, the parameters without information
    left out, lifted where singular): `scale` E (..., p), the lower factor `low` of F̃ (+ μ I)
    (nested p × p list of (...) arrays, None above the diagonal), and `singular` (...) bool,
    whether F̃ was lifted."""

    scale: jax.Array
    low: list
    singular: jax.Array

    def half_solve(self, rhs):
        """L⁻¹ E rhs for `rhs` (..., p, n): forward substitution on the rows."""
        p = len(self.low)
        rows = [rhs[..., i, :] * self.scale[..., i, None] for i in range(p)]
        out = []
        for i in range(p):
            acc = rows[i] - sum(self.low[i][k][..., None] * out[k] for k in range(i))
            out.append(acc / self.low[i][i][..., None])
        return out

    def solve(self, rhs):
        """F_θθ⁻¹ rhs = E L⁻ᵀ L⁻¹ E rhs for `rhs` (..., p, n) (the damped block's, with damping)."""
        p = len(self.low)
        y = self.half_solve(rhs)
        out = [None] * p
        for i in reversed(range(p)):
            acc = y[i] - sum(self.low[k][i][..., None] * out[k] for k in range(i + 1, p))
            out[i] = acc / self.low[i][i][..., None]
        return jnp.stack([out[i] * self.scale[..., i, None] for i in range(p)], -2)


def track_factor(f_tt, damping=0.0) -> TrackFactor:
    """F_θθ (..., p, p) factored by the rule of this module's docstring: equilibrated by its
    diagonal, a parameter without information replaced by the identity's row and column, lifted
    by SINGULAR_RTOL · p · ε · I where F̃ is singular (decided without gradients), then
    Cholesky of F̃ + `damping` · I (`damping` μ ≥ 0, a scalar or (...): Levenberg–Marquardt's
    μ diag F_θθ in the original units; 0 for the information itself)."""
    p = f_tt.shape[-1]
    diag = jnp.diagonal(f_tt, axis1=-2, axis2=-1)
    positive = diag > 0
    scale = jnp.where(positive, 1 / jnp.sqrt(jnp.where(positive, diag, 1)), 0)
    eye = jnp.eye(p, dtype=f_tt.dtype)
    kept = positive[..., :, None] & positive[..., None, :]
    f_s = jnp.where(kept, f_tt * scale[..., :, None] * scale[..., None, :], eye)
    f_s = f_s + jnp.asarray(damping, f_tt.dtype)[..., None, None] * eye  # the lower triangle is read
    threshold = singular_threshold(p, f_tt.dtype)
    trial = spd_inverses(jax.lax.stop_gradient(f_s))
    singular = ~(1 / jnp.trace(trial, axis1=-2, axis2=-1) > threshold)  # NaN (not positive) too
    f_s = f_s + jnp.where(singular, threshold, 0)[..., None, None] * eye
    low = cholesky_entries([[f_s[..., i, j] for j in range(p)] for i in range(p)])
    return TrackFactor(scale, low, singular)


def eliminate(f_bb, f_bt, f_tt):
    """The bias information with the track eliminated, I = F_ββ − F_βθ F_θθ⁻¹ F_θβ (eq. 6), by the
    rule of this module's docstring (`track_factor`), batched over leading axes.

    **Arguments:**

    - `f_bb`: (..., n, n) the biases' information with the track known.
    - `f_bt`: (..., n, p) the coupling F_βθ of the biases to the track's p parameters.
    - `f_tt`: (..., p, p) the track's information, p ≤ 4 (a zone's x_0: 2; a leg's x_0, v: 4).

    **Returns:**

    I (..., n, n), symmetric, in the units of `f_bb`. A track without information (F_θθ = 0, no
    coupling) leaves F_ββ as it is.
    """
    y = track_factor(f_tt).half_solve(jnp.swapaxes(f_bt, -1, -2))
    symmetric = (f_bb + jnp.swapaxes(f_bb, -1, -2)) / 2  # the rounding of F_ββ's two triangles
    return symmetric - sum(row[..., :, None] * row[..., None, :] for row in y)
