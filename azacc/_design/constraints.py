"""Constraints for the design optimisers: boxes, separations, allowed polygons.

Boxes are enforced exactly by the smooth reparametrisation x = c + h sin(u): every u is feasible,
and an optimum on the boundary is a stationary point at finite u (|sin u| = 1), which a
quasi-Newton method reaches quickly (a sigmoid would push u to infinity instead). Separations and
polygons are enforced by quadratic penalties during the optimisation and checked exactly after it.
"""

import jax.numpy as jnp
import numpy as np


def _namespace(*arrays):
    """NumPy where every argument is a NumPy array or number (host-side work: the starts, the
    end points, a feasibility check), else jax.numpy. Eager jax.numpy on the host compiles one
    small program per operation and shape, which a first call waits for (benchmarks/first_calls.py);
    NumPy compiles nothing. The formulas below are written once for both."""
    return np if all(isinstance(a, (np.ndarray, np.generic, float, int)) for a in arrays) else jnp


def check_bounds(bounds, name: str = "bounds") -> np.ndarray:
    """(xmin, xmax, ymin, ymax) km as an array, with xmin < xmax and ymin < ymax."""
    b = np.asarray(bounds, dtype=np.float64)
    if b.shape != (4,) or not np.isfinite(b).all():
        raise ValueError(f"{name} must be four finite numbers (xmin, xmax, ymin, ymax) km; got {bounds!r}")
    if not (b[0] < b[1] and b[2] < b[3]):
        raise ValueError(f"{name} must have xmin < xmax and ymin < ymax; got {tuple(b.tolist())}")
    return b


def box_to_unconstrained(points, bounds):
    """u with x = c + h sin(u) (see the module docstring); NumPy for NumPy arguments."""
    xp = _namespace(points, bounds)
    centre, half = _centre_half(bounds, xp)
    return xp.arcsin(xp.clip((points - centre) / half, -1, 1))


def unconstrained_to_box(u, bounds):
    """x = c + h sin(u) in the box `bounds`; NumPy for NumPy arguments."""
    xp = _namespace(u, bounds)
    centre, half = _centre_half(bounds, xp)
    return centre + half * xp.sin(u)


def _centre_half(bounds, xp):
    b = xp.asarray(bounds)
    lo, hi = b[np.array([0, 2])], b[np.array([1, 3])]
    return (lo + hi) / 2, (hi - lo) / 2


def check_separation(min_separation) -> float:
    """The least distance between a moved radar and any other, km: a finite number ≥ 0."""
    if isinstance(min_separation, (str, bytes, bool)) or not (
        np.ndim(min_separation) == 0 and np.isfinite(min_separation) and min_separation >= 0
    ):
        raise ValueError(f"min_separation must be a finite distance ≥ 0 km; got {min_separation!r}")
    return float(min_separation)


def check_polygon(vertices) -> np.ndarray:
    """Vertices (V, 2) km; a repeated closing vertex and repeated consecutive vertices are dropped."""
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 2 or not np.isfinite(v).all():
        raise ValueError(
            f"an allowed polygon needs at least three finite (x, y) km vertices; got shape {v.shape}"
        )
    keep = np.any(v != np.roll(v, 1, axis=0), axis=1)
    v = v[keep] if keep.any() else v[:1]
    if v.shape[0] < 3:
        raise ValueError(
            f"an allowed polygon needs at least three distinct (x, y) km vertices; got {v.shape[0]}"
        )
    return v


def polygon_signed_distance(points, vertices):
    """Distance from `points` (..., 2) to the polygon's boundary, negative inside, km.

    The polygon is closed implicitly (last vertex to first) and may be concave; inside is decided
    by the even-odd rule. NumPy for NumPy arguments.
    """
    xp = _namespace(points, vertices)
    a = vertices
    b = xp.roll(vertices, -1, axis=0)
    p = points[..., None, :]
    ab = b - a
    length2 = xp.sum(ab * ab, -1)
    t = xp.clip(xp.sum((p - a) * ab, -1) / xp.where(length2 > 0, length2, 1), 0, 1)
    nearest = a + t[..., None] * ab
    d2 = xp.sum((p - nearest) ** 2, -1)
    dist = xp.sqrt(xp.min(d2, axis=-1) + 1e-30)
    # Even-odd rule: count edges crossed by a ray towards +x.
    py = points[..., None, 1]
    px = points[..., None, 0]
    straddles = (a[:, 1] > py) != (b[:, 1] > py)
    x_cross = a[:, 0] + (py - a[:, 1]) * ab[:, 0] / xp.where(ab[:, 1] == 0, 1, ab[:, 1])
    inside = xp.sum(straddles & (px < x_cross), -1) % 2 == 1
    return xp.where(inside, -dist, dist)


def separation_violation(positions, movable, min_separation):
    """Σ over pairs involving a movable radar of max(0, d_min − d)², km²."""
    m = positions.shape[0]
    i, j = np.triu_indices(m, 1)
    involved = np.isin(i, movable) | np.isin(j, movable)
    i, j = i[involved], j[involved]
    if i.size == 0:
        return jnp.zeros((), positions.dtype)
    d = jnp.sqrt(jnp.sum((positions[i] - positions[j]) ** 2, -1) + 1e-30)
    return jnp.sum(jnp.maximum(min_separation - d, 0) ** 2)


def halton(count: int, dims: int, skip: int = 1) -> np.ndarray:
    """The first `count` points of the Halton sequence in [0, 1)^dims (deterministic starts).

    The radical inverse of every index at once, digit by digit (the same operations as the
    textbook loop, so the same numbers, at a few digits' vector passes instead of a Python loop
    per point: the starts' bound, `COUNT_LIMITS`, asks for millions of points)."""
    primes = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53, 59, 61, 67, 71, 73, 79, 83, 89]
    if dims > len(primes):
        raise ValueError(f"at most {len(primes)} dimensions of Halton starts; got {dims}")
    out = np.zeros((count, dims))
    for d in range(dims):
        base = primes[d]
        k = np.arange(skip, count + skip, dtype=np.int64)
        f, r = 1.0, np.zeros(count)
        while k.any():
            f /= base
            r += f * (k % base)
            k //= base
        out[:, d] = r
    return out
