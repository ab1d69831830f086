"""The general paths' cost per map: the closed form (8) against exact schedules (scans, eq. (5))
and several bias kinds, dense (one M×M or qM×qM inverse per point: before) against Woodbury
(O(M) per point: after), in one run, on the same points.

    python benchmarks/general_paths.py [--points 100000 1000000] [--dense-points 2000] [--repeats 3]

Exact schedules are timed three ways: dense, the general Woodbury path (any kinds; what maps
used before) and the azimuth kernel maps use now (`scans_variances`, azimuth alone).
Every case maps the variances of all radars (J_k, the costlier output) over flat points in tiles
of 2**16 points, each case compiled first; medians of `--repeats`. Dense cases run on at most
`--dense-points` points (at M = 50 a qM×qM factorisation per point takes minutes per 10⁵
points) and are reported per point and extrapolated to the map's size. Woodbury results are
checked against the dense ones on the shared points (largest relative difference of the finite
variances).

Typical output (the 2-core CPU machine, float64, 2026-12-16, quiet; dense rows left out here,
benchmarks/README.md has them):

    devices: [CpuDevice(id=0)], tiles of 65536 points, medians of 5
      M    points case                                       s  µs/point  × closed  check
      4    100000 closed form (8), azimuth               0.005     0.047       1.0
      4    100000 exact schedule (scans): general Woodbury     0.068     0.682      14.6  max rel. diff 8.9e-14, same +inf: True
      4    100000 exact schedule (scans): azimuth kernel     0.017     0.171       3.7  max rel. diff 6.3e-14, same +inf: True
      4    100000 azimuth+range + ADS-B (qM = 8): Woodbury (after)     0.047     0.474      10.2  max rel. diff 1.4e-13, same +inf: True
      4   1000000 closed form (8), azimuth               0.041     0.041       1.0
      4   1000000 exact schedule (scans): general Woodbury     0.738     0.738      18.0  max rel. diff 9.6e-14, same +inf: True
      4   1000000 exact schedule (scans): azimuth kernel     0.176     0.176       4.3  max rel. diff 2.0e-14, same +inf: True
      4   1000000 azimuth+range + ADS-B (qM = 8): Woodbury (after)     0.495     0.495      12.1  max rel. diff 1.7e-13, same +inf: True
     50    100000 closed form (8), azimuth               0.039     0.394       1.0
     50    100000 exact schedule (scans): general Woodbury     0.836     8.360      21.2  max rel. diff 7.1e-13, same +inf: True
     50    100000 exact schedule (scans): azimuth kernel     0.179     1.791       4.5  max rel. diff 2.9e-15, same +inf: True
     50    100000 azimuth+range + ADS-B (qM = 100): Woodbury (after)     0.785     7.845      19.9  max rel. diff 1.2e-12, same +inf: True
     50   1000000 closed form (8), azimuth               0.402     0.402       1.0
     50   1000000 exact schedule (scans): general Woodbury     8.658     8.658      21.6  max rel. diff 1.1e-12, same +inf: True
     50   1000000 exact schedule (scans): azimuth kernel     1.868     1.868       4.7  max rel. diff 2.6e-14, same +inf: True
     50   1000000 azimuth+range + ADS-B (qM = 100): Woodbury (after)     8.006     8.006      19.9  max rel. diff 1.3e-12, same +inf: True
"""

import argparse
import functools
import statistics
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import azacc
from azacc._engine import schedule as _schedule
from azacc._engine.covariance import Coverage, diagonal_flat, frozen_geometry
from azacc._engine.information import (
    covariance_from_information,
    kind_variances,
    woodbury_blocks,
    zone_information,
)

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
def schedule_general(scene, x, y, scans):
    """Woodbury with per-radar blocks for any kinds (`woodbury_blocks`), the maps' exact
    schedule before the azimuth kernel."""
    block = functools.partial(_schedule.scan_block, kinds=("azimuth",), transition=None)
    args = (scene, x, y, *scans, None, None)
    return jnp.concatenate(woodbury_blocks(block, scene.num_radars, args, None, jnp.zeros(x.shape, bool))).T


@eqx.filter_jit
def schedule_woodbury(scene, x, y, scans):
    """What maps use: `scans_variances`, for azimuth alone `scan_azimuth_variances`."""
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
                if woodbury is schedule_woodbury:
                    t_general, general = timed(schedule_general, scene, x, y, extra, args.repeats)
                    err, same = worst(general[:nd], before)
                    rows.append(
                        (
                            f"{name}: general Woodbury",
                            t_general,
                            n,
                            f"max rel. diff {err:.1e}, same +inf: {same}",
                        )
                    )
                    name = f"{name}: azimuth kernel"
                rows.append(
                    (f"{name}: Woodbury (after)" if woodbury is kinds_woodbury else name, t_after, n, check)
                )
            for name, t, count, check in rows:
                per_point = t / count
                ratio = per_point / (t_closed / n)
                note = "" if count == n else f" ({count} points, × {n / count:.0f} = {per_point * n:.1f} s)"
                print(
                    f"{m:>3} {n:>9} {name:<34} {t:>9.3f} {1e6 * per_point:>9.3f} {ratio:>9.1f}  {check}{note}"
                )


if __name__ == "__main__":
    main()
