"""Points per second of J over a 4-million-point grid, M = 4 (the Novosibirsk scene).

    python benchmarks/grid_throughput.py [--points 4000000] [--repeats 5]

Rows:
- azacc.evaluate_grid / azacc.J: the closed form (8), jit-compiled, float64 and float32;
- the closed form vectorised in plain NumPy (float64);
- the closed form in JAX written with (points, radars) arrays reduced over the radar axis, to show
  what the memory layout costs;
- eq. (5) as the paper writes it, per point with N = 40 measurements: a Python/NumPy loop, and a
  jit + vmap JAX version (inverse of the 8×8 information matrix per point). These are timed on a
  subset of the points and reported per point.

Every JAX function is compiled once before timing, results are waited for with
block_until_ready, and a trace counter guards against retracing. Times are medians of the repeats.
"""

import argparse
import platform

import jax

jax.config.update("jax_enable_x64", True)  # float64 rows; float32 rows cast explicitly

import jax.numpy as jnp
import numpy as np
from _timing import median_time

import azacc

TRACES = {}


def counted(name, f):
    def wrapper(*args):
        TRACES[name] = TRACES.get(name, 0) + 1
        return f(*args)

    return jax.jit(wrapper)


def numpy_closed_form(positions, sigma_range, sigma_azimuth, n, x, y):
    """Eq. (8) vectorised over points with NumPy, loop over radars."""
    kxx = np.zeros_like(x)
    kxy, kyy, gxx, gxy, gyy = (np.zeros_like(x) for _ in range(5))
    for k in range(positions.shape[0]):
        dx, dy = x - positions[k, 0], y - positions[k, 1]
        inv = 1 / (dx * dx + dy * dy)
        a, g = n[k] / sigma_range[k] ** 2 * inv, inv * inv
        kxx += a * dx * dx
        kxy += a * dx * dy
        kyy += a * dy * dy
        gxx += g * dx * dx
        gxy += g * dx * dy
        gyy += g * dy * dy
    det = kxx * kyy - kxy * kxy
    return np.sqrt(np.sum(sigma_azimuth**2 / n) + (kyy * gyy + 2 * kxy * gxy + kxx * gxx) / det)


def jax_points_by_radars(scene, points):
    """Eq. (8) with (points, radars)-shaped intermediates reduced over the radar axis."""
    d = points[:, None, :] - scene.positions[None]  # (P, M, 2)
    r2 = jnp.sum(d * d, axis=-1)
    e1 = d / jnp.sqrt(r2)[..., None]
    w = scene.n / scene.sigma_range**2
    kxx = jnp.sum(w * e1[..., 0] ** 2, axis=1)
    kxy = jnp.sum(w * e1[..., 0] * e1[..., 1], axis=1)
    kyy = jnp.sum(w * e1[..., 1] ** 2, axis=1)
    bx, by = e1[..., 1] / jnp.sqrt(r2), -e1[..., 0] / jnp.sqrt(r2)  # e_2 / r, (P, M)
    adj = kyy[:, None] * bx**2 - 2 * kxy[:, None] * bx * by + kxx[:, None] * by**2
    q = jnp.sum(adj, axis=1) / (kxx * kyy - kxy**2)
    return jnp.sqrt(jnp.sum(scene.sigma_azimuth**2 / scene.n) + q)


def schedule(n_total=40, m=4):
    """N = 40 measurements, 10 per radar, every 10 s over the same window (eq. 7 holds)."""
    times = np.tile(np.arange(n_total // m) * 10.0, m)
    radar = np.repeat(np.arange(m), n_total // m)
    return times, radar


def eq5_numpy_point(pos, sr, sa, point, times, radar):
    m = pos.shape[0]
    info = np.zeros((4 + m, 4 + m))
    for t, k in zip(times, radar):
        d = point - pos[k]
        r = np.hypot(d[0], d[1])
        e1 = d / r
        e2 = np.array([e1[1], -e1[0]])
        c = np.zeros((2, 4 + m))
        c[0, 0] = c[1, 1] = 1
        c[0, 2] = c[1, 3] = t
        c[:, 4 + k] = r * e2
        dd = np.column_stack([e1 * sr[k], e2 * r * sa[k]])
        info += c.T @ np.linalg.inv(dd @ dd.T) @ c
    p = np.linalg.inv(info)[4:, 4:]
    return np.sqrt(np.trace(p))


def eq5_jax(scene, points, times, radar):
    m = scene.num_radars
    onehot = jax.nn.one_hot(radar, m, dtype=points.dtype)

    def one(point):
        d = point - scene.positions[radar]  # (N, 2)
        r = jnp.sqrt(jnp.sum(d * d, -1))
        e1 = d / r[:, None]
        e2 = jnp.stack([e1[:, 1], -e1[:, 0]], -1)
        eye = jnp.broadcast_to(jnp.eye(2, dtype=points.dtype), (times.size, 2, 2))
        c = jnp.concatenate(
            [eye, times[:, None, None] * eye, (r[:, None] * e2)[:, :, None] * onehot[:, None, :]], -1
        )
        sr, sa = scene.sigma_range[radar], scene.sigma_azimuth[radar]
        dmat = jnp.stack([e1 * sr[:, None], e2 * (r * sa)[:, None]], -1)
        w = jnp.linalg.inv(dmat @ jnp.swapaxes(dmat, -1, -2))
        info = jnp.einsum("nai,nab,nbj->ij", c, w, c)
        return jnp.sqrt(jnp.trace(jnp.linalg.inv(info)[4:, 4:]))

    return jax.vmap(one)(points)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--points", type=int, default=4_000_000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    side = round(np.sqrt(args.points))
    scene64 = azacc.scenarios.novosibirsk()
    x = np.linspace(-100, 300, side)
    y = np.linspace(-100, 500, side)
    total = side * side
    rows = []

    for dtype in (jnp.float64, jnp.float32):
        scene = jax.tree.map(lambda a: a.astype(dtype), scene64)
        name = np.dtype(dtype).name
        azacc.evaluate_grid(scene, x, y)  # compile both tile kernels for this grid's tile shape
        t, _ = median_time(lambda: azacc.evaluate_grid(scene, x, y, per_radar=False).J, args.repeats)
        rows.append(("azacc.evaluate_grid (J only), eq. (8)", name, total / t))
        t, _ = median_time(lambda: azacc.evaluate_grid(scene, x, y).J, args.repeats)
        rows.append(("azacc.evaluate_grid (J and J_k), eq. (8)", name, total / t))
        points = jnp.asarray(np.stack(np.meshgrid(x, y), -1).reshape(-1, 2), dtype)
        f = counted(f"J-{name}", lambda s, p: azacc.J(s, p))
        f(scene, points).block_until_ready()
        t, _ = median_time(lambda: f(scene, points), args.repeats)
        rows.append(("jax.jit(azacc.J) on a (P, 2) array", name, total / t))
        g = counted(f"layout-{name}", jax_points_by_radars)
        g(scene, points).block_until_ready()
        t, _ = median_time(lambda: g(scene, points), args.repeats)
        rows.append(("JAX, (points, radars) layout", name, total / t))

    pos, sr, sa, n = (
        np.asarray(a) for a in (scene64.positions, scene64.sigma_range, scene64.sigma_azimuth, scene64.n)
    )
    mx, my = (a.ravel() for a in np.meshgrid(x, y))
    t, _ = median_time(lambda: numpy_closed_form(pos, sr, sa, n, mx, my), args.repeats)
    rows.append(("NumPy, closed form (8) vectorised", "float64", total / t))

    times, radar = schedule()
    sub = 200
    idx = np.random.default_rng(0).choice(total, sub, replace=False)
    sub_points = np.column_stack([mx[idx], my[idx]])
    t, _ = median_time(lambda: [eq5_numpy_point(pos, sr, sa, p, times, radar) for p in sub_points], 3)
    rows.append(("NumPy loop, eq. (5) per point, N = 40", "float64", sub / t))
    sub_jax = 200_000
    pts = jnp.asarray(np.column_stack([mx[:sub_jax], my[:sub_jax]]))
    h = counted("eq5", lambda s, p: eq5_jax(s, p, jnp.asarray(times), jnp.asarray(radar)))
    h(scene64, pts).block_until_ready()
    t, _ = median_time(lambda: h(scene64, pts), 3)
    rows.append(("JAX jit+vmap, eq. (5) per point, N = 40", "float64", sub_jax / t))

    retraced = {k: v for k, v in TRACES.items() if v != 1}
    assert not retraced, f"retraced: {retraced}"

    reference = next(r[2] for r in rows if r[0].startswith("NumPy, closed"))
    print(
        f"# {platform.processor() or platform.machine()}, {jax.device_count()} JAX device(s) "
        f"({jax.devices()[0].platform}), jax {jax.__version__}, grid {side}×{side} = {total:,} points, M = 4"
    )
    print(f"| {'method':<45} | {'dtype':<7} | {'points/s':>10} | {'vs NumPy (8)':>12} |")
    print(f"|{'-' * 47}|{'-' * 9}|{'-' * 12}|{'-' * 14}|")
    for method, dtype, rate in rows:
        print(f"| {method:<45} | {dtype:<7} | {rate:>10.3g} | {rate / reference:>11.3g}× |")


if __name__ == "__main__":
    main()
