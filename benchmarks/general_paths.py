"""The general paths' cost per map: the closed form (8) against exact schedules (scans, eq. (5))
and several bias kinds, dense (one M×M or qM×qM inverse per point: before) against Woodbury
(O(M) per point: after), in one run, on the same points.

    python benchmarks/general_paths.py [--points 100000 1000000] [--dense-points 2000] [--repeats 3]

Every case maps the variances of all radars (J_k, the costlier output) over flat points in tiles
of 2**16 points, each case compiled first; medians of `--repeats`. Dense cases run on at most
`--dense-points` points (at M = 50 a qM×qM factorisation per point takes minutes per 10⁵
points) and are reported per point and extrapolated to the map's size. Woodbury results are
checked against the dense ones on the shared points (largest relative difference of the finite
variances).

Typical output (this 2-core shared CPU machine, float64, 2026-12-14, under load from other
jobs: dense figures especially are noisy, ±2×):

    devices: [CpuDevice(id=0)], tiles of 65536 points, medians of 3
      M    points case                                       s  µs/point  × closed  check
      4    100000 closed form (8), azimuth               0.012     0.116       1.0
      4    100000 exact schedule (scans): dense (before)     0.005     2.267      19.6   (2000 points, × 50 = 0.2 s)
      4    100000 exact schedule (scans): Woodbury (after)     0.072     0.718       6.2  max rel. diff 1.2e-13, same +inf: True
      4    100000 azimuth+range + ADS-B (qM = 8): dense (before)     0.006     2.896      25.0   (2000 points, × 50 = 0.3 s)
      4    100000 azimuth+range + ADS-B (qM = 8): Woodbury (after)     0.063     0.625       5.4  max rel. diff 2.2e-13, same +inf: True
      4   1000000 closed form (8), azimuth               0.096     0.096       1.0
      4   1000000 exact schedule (scans): dense (before)     0.003     1.556      16.3   (2000 points, × 500 = 1.6 s)
      4   1000000 exact schedule (scans): Woodbury (after)     0.907     0.907       9.5  max rel. diff 9.6e-14, same +inf: True
      4   1000000 azimuth+range + ADS-B (qM = 8): dense (before)     0.005     2.606      27.2   (2000 points, × 500 = 2.6 s)
      4   1000000 azimuth+range + ADS-B (qM = 8): Woodbury (after)     0.683     0.683       7.1  max rel. diff 1.7e-13, same +inf: True
     50    100000 closed form (8), azimuth               0.058     0.576       1.0
     50    100000 exact schedule (scans): dense (before)     0.204   102.014     177.2   (2000 points, × 50 = 10.2 s)
     50    100000 exact schedule (scans): Woodbury (after)     0.990     9.902      17.2  max rel. diff 1.4e-12, same +inf: True
     50    100000 azimuth+range + ADS-B (qM = 100): dense (before)     4.500  2250.003    3907.4   (2000 points, × 50 = 225.0 s)
     50    100000 azimuth+range + ADS-B (qM = 100): Woodbury (after)     0.830     8.303      14.4  max rel. diff 1.9e-12, same +inf: True
     50   1000000 closed form (8), azimuth               0.515     0.515       1.0
     50   1000000 exact schedule (scans): dense (before)     0.358   178.997     347.9   (2000 points, × 500 = 179.0 s)
     50   1000000 exact schedule (scans): Woodbury (after)    10.061    10.061      19.6  max rel. diff 1.1e-12, same +inf: True
     50   1000000 azimuth+range + ADS-B (qM = 100): dense (before)     1.128   564.236    1096.6   (2000 points, × 500 = 564.2 s)
     50   1000000 azimuth+range + ADS-B (qM = 100): Woodbury (after)     4.855     4.855       9.4  max rel. diff 1.9e-12, same +inf: True
"""

import argparse
import statistics
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import azacc
from azacc import _schedule
from azacc._covariance import Coverage, diagonal_flat, frozen_geometry
from azacc._information import covariance_from_information, kind_variances, zone_information

TILE = 1 << 16
KINDS = ("azimuth", "range")
REFERENCE = azacc.Reference(0.03, 60.0)


def scene_of(m, rng):
    """M radars with realistic accuracies over a 1000 km square (float64)."""
    return azacc.Scene(
        positions=rng.uniform(-500, 500, (m, 2)),
        sigma_range=rng.uniform(0.03, 0.15, m),
        sigma_azimuth=np.radians(rng.uniform(0.03, 0.2, m)),
        n=rng.integers(10, 61, m).astype(float),
    )


def scans_of(m, rng, dtype):
    period = jnp.asarray(rng.uniform(4, 12, m), dtype)
    phase = jnp.asarray(rng.uniform(0, 4, m), dtype)
    return period, jnp.asarray(300.0, dtype), phase, jnp.ones(m, dtype)


@eqx.filter_jit
def closed_form(scene, x, y, extra):
    return diagonal_flat(scene, x, y)


def _dense_scan_variances(scene, point, scan_period, window, phase, p_detect):
    """The dense exact-schedule path this benchmark measures as "before" (azacc up to the Woodbury
    rewrite): the expected scan moments, the 4 × 4 track block and an M × M Schur complement
    inverted by Cholesky at each point."""
    d = point - scene.positions
    azimuth = jnp.remainder(jnp.arctan2(d[:, 0], d[:, 1]), 2 * jnp.pi)
    s0, s1, s2 = _schedule.detection_moments(azimuth, scan_period, window, phase, p_detect)
    m = scene.num_radars
    r, _, e2, w, _ = frozen_geometry(scene, point)
    wc = jnp.einsum("kab,kb->ka", w, r[:, None] * e2)
    moments = jnp.stack([jnp.stack([s0, s1], -1), jnp.stack([s1, s2], -1)], -2)
    f_tt = jnp.einsum("kij,kab->iajb", moments, w).reshape(4, 4)
    f_tl = jnp.concatenate([s0[:, None] * wc, s1[:, None] * wc], axis=1).T
    scale = 1 / jnp.sqrt(s0 / scene.sigma_azimuth**2)
    g = f_tl * scale[None, :]
    schur = jnp.eye(m, dtype=g.dtype) - g.T @ jnp.linalg.solve(f_tt, g)
    factor = jax.scipy.linalg.cho_factor(schur)
    inverse = jax.scipy.linalg.cho_solve(factor, jnp.eye(m, dtype=g.dtype))
    return jnp.diagonal(inverse) * scale * scale


@eqx.filter_jit
def schedule_dense(scene, x, y, scans):
    points = jnp.stack([x, y], -1)
    return jax.vmap(_dense_scan_variances, in_axes=(None, 0, None, None, None, None))(scene, points, *scans)


@eqx.filter_jit
def schedule_woodbury(scene, x, y, scans):
    return _schedule.scans_variances(scene, jnp.stack([x, y], -1), *scans)


@eqx.filter_jit
def kinds_dense(scene, x, y, extra):
    info, scale, seen, at = zone_information(scene, x, y, KINDS, None, REFERENCE, Coverage())
    cov = covariance_from_information(info, scale, seen, at, scene.num_radars)
    return jnp.diagonal(cov, axis1=-2, axis2=-1)[:, : scene.num_radars]


@eqx.filter_jit
def kinds_woodbury(scene, x, y, extra):
    return kind_variances(scene, x, y, KINDS, 0, None, REFERENCE, Coverage())[0]


def timed(f, scene, x, y, extra, repeats):
    """(median s over the points x, y in tiles, the variances)."""
    tiles = [(x[i : i + TILE], y[i : i + TILE]) for i in range(0, x.size, TILE)]
    jax.block_until_ready(f(scene, *tiles[0], extra))  # compile (the last tile may compile again)
    if len(tiles) > 1:
        jax.block_until_ready(f(scene, *tiles[-1], extra))
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = [jax.block_until_ready(f(scene, tx, ty, extra)) for tx, ty in tiles]
        times.append(time.perf_counter() - start)
    return statistics.median(times), np.concatenate([np.asarray(o) for o in out])


def worst(a, b):
    finite = np.isfinite(a) & np.isfinite(b)
    same = np.array_equal(np.isfinite(a), np.isfinite(b))
    return float(np.max(np.abs(a[finite] - b[finite]) / np.abs(b[finite]))), same


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--points", type=int, nargs="+", default=[100_000, 1_000_000])
    parser.add_argument("--dense-points", type=int, default=2_000)
    parser.add_argument("--radars", type=int, nargs="+", default=[4, 50])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    jax.config.update("jax_enable_x64", True)  # the library's reference precision
    rng = np.random.default_rng(0)
    print(f"devices: {jax.devices()}, tiles of {TILE} points, medians of {args.repeats}")
    print(f"{'M':>3} {'points':>9} {'case':<34} {'s':>9} {'µs/point':>9} {'× closed':>9}  check")
    for m in args.radars:
        scene = scene_of(m, rng)
        scans = scans_of(m, rng, scene.dtype)
        for n in args.points:
            x = jnp.asarray(rng.uniform(-700, 700, n))
            y = jnp.asarray(rng.uniform(-700, 700, n))
            nd = min(n, args.dense_points)
            t_closed, _ = timed(closed_form, scene, x, y, None, args.repeats)
            rows = [("closed form (8), azimuth", t_closed, n, "")]
            for name, dense, woodbury, extra in [
                ("exact schedule (scans)", schedule_dense, schedule_woodbury, scans),
                (f"{'+'.join(KINDS)} + ADS-B (qM = {2 * m})", kinds_dense, kinds_woodbury, None),
            ]:
                t_after, after = timed(woodbury, scene, x, y, extra, args.repeats)
                t_before, before = timed(dense, scene, x[:nd], y[:nd], extra, args.repeats)
                err, same = worst(after[:nd], before)
                check = f"max rel. diff {err:.1e}, same +inf: {same}"
                rows.append((f"{name}: dense (before)", t_before, nd, ""))
                rows.append((f"{name}: Woodbury (after)", t_after, n, check))
            for name, t, count, check in rows:
                per_point = t / count
                ratio = per_point / (t_closed / n)
                note = "" if count == n else f" ({count} points, × {n / count:.0f} = {per_point * n:.1f} s)"
                print(
                    f"{m:>3} {n:>9} {name:<34} {t:>9.3f} {1e6 * per_point:>9.3f} {ratio:>9.1f}  {check}{note}"
                )


if __name__ == "__main__":
    main()
