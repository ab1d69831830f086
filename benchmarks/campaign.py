"""Time to place a three-zone calibration campaign: optimise_zones against exhaustive search.

    python benchmarks/campaign.py [--repeats 3] [--max-nodes 425]

The problem: the paper's four radars (the `novosibirsk` scenario), azimuth and range biases
estimated together, three zones anywhere in the box x ∈ [−60, 260], y ∈ [−60, 420] km, each
flown by its own track; the criterion is J of the azimuth biases, sqrt(tr P_azimuth), of the
pooled covariance P = (Σ_z I(x_z))⁻¹ (one zone alone cannot separate range offsets from the
track: the informations must be pooled).

Rows:
- azacc.optimise_zones (BFGS from `starts` screened Halton sets under vmap): compile time
  (first call) and time to solution (median of `--repeats` later calls);
- exhaustive search over every set of three distinct nodes of grids of growing size (the nodes'
  informations computed once, every triple's pooled covariance in jit-compiled batches of up to
  2¹⁸; the box's edges are grid lines; "time" without compilation, "first call" with it).

The "excess" column is the distance above the best value, relative to it. The optimiser
converges to about 1e-7; exhaustive search needs the 17 × 25 grid (20 km) for 0.01 %, and its
cost grows as nodes³ (a 10 km grid: 56× the triples).

Typical output (2-core x86_64 shared with other jobs, CPU, float64; see benchmarks/README.md):

| method | triples | first call s | time s | J, deg | excess vs best |
|---|---|---|---|---|---|
| optimise_zones, 4 starts | - | 27.83 | 0.04 | 0.017033 | +0.000 % |
| optimise_zones, 16 starts | - | 9.02 | 0.03 | 0.017033 | +0.000 % |
| exhaustive 5 × 7 grid | 6,545 | 9.04 | 0.05 | 0.017039 | +0.037 % |
| exhaustive 9 × 13 grid | 260,130 | 15.62 | 2.02 | 0.017039 | +0.037 % |
| exhaustive 13 × 19 grid | 2,481,115 | 30.87 | 24.24 | 0.017036 | +0.022 % |
| exhaustive 17 × 25 grid | 12,614,424 | 109.59 | 96.29 | 0.017034 | +0.009 % |
"""

import argparse
import math
import platform
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import numpy as np
from _timing import median_time

import azacc
from azacc._design.campaign import optimise_zones
from azacc._engine.covariance import Coverage
from azacc._engine.information import covariance_from_information, zone_information

BOX = (-60.0, 260.0, -60.0, 420.0)
KINDS = ("azimuth", "range")
COUNT = 3
BATCH = 1 << 18


def triples(g: int) -> np.ndarray:
    """Every (i, j, k) with i < j < k < g, (g choose 3, 3) int32."""
    i, j = np.triu_indices(g, 1)
    counts = g - 1 - j
    pair = np.repeat(np.arange(i.size), counts)
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]])
    k = j[pair] + 1 + (np.arange(pair.size) - offsets[pair])
    return np.stack([i[pair], j[pair], k], -1).astype(np.int32)


@jax.jit
def _batch_values(info, scale, at, idx):
    m = 4
    pooled = info[idx].sum(1)
    cov = covariance_from_information(
        pooled, scale[idx].sum(1), jnp.ones((idx.shape[0], m), bool), at[idx].any(1), m
    )
    values = jnp.sqrt(jnp.sum(jnp.diagonal(cov, axis1=-2, axis2=-1)[:, :m], -1))
    best = jnp.argmin(values)
    return values[best], best


def exhaustive(scene, nx: int, ny: int):
    """(best value, its zones, seconds, first-call seconds, triples) over every triple of an
    nx × ny grid; the time excludes compilation (a first batch is run before the clock starts)."""
    first = time.perf_counter()
    # The box's edges are nodes (the optimum has zones on them); nodes within 1 km of a radar,
    # where the criterion is +inf, are dropped.
    nodes = np.stack(np.meshgrid(np.linspace(*BOX[:2], nx), np.linspace(*BOX[2:], ny)), -1).reshape(-1, 2)
    near = np.hypot(*(nodes[:, None] - np.asarray(scene.positions)[None]).transpose(2, 0, 1)).min(1) < 1
    nodes = nodes[~near]
    pts = jnp.asarray(nodes)
    info, scale, _, at = zone_information(scene, pts[:, 0], pts[:, 1], KINDS, None, None, Coverage())
    idx = triples(len(nodes))
    batch = min(BATCH, 1 << int(np.ceil(np.log2(len(idx)))))
    jax.block_until_ready(_batch_values(info, scale, at, jnp.asarray(np.resize(idx, (batch, 3)))))
    compiled = time.perf_counter() - first
    start = time.perf_counter()
    best, where = math.inf, None
    for lo in range(0, len(idx), batch):
        chunk = idx[lo : lo + batch]
        padded = np.concatenate([chunk, np.repeat(chunk[:1], batch - len(chunk), 0)])
        value, b = _batch_values(info, scale, at, jnp.asarray(padded))
        value = float(value)
        if value < best:
            best, where = value, nodes[padded[int(b)]]
    seconds = time.perf_counter() - start
    return best, where, seconds, compiled + seconds, len(idx)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--max-nodes", type=int, default=425, help="largest grid (nodes) searched exhaustively"
    )
    args = parser.parse_args()
    scene = azacc.scenarios.novosibirsk()
    print(
        f"# {platform.processor() or platform.machine()}, {jax.device_count()} {jax.default_backend()} device(s)"
    )
    print(f"# {scene.num_radars} radars, biases {', '.join(KINDS)}, {COUNT} zones in {BOX} km, J (azimuth)")
    rows = []
    reference = None
    for starts in (4, 8, 16):
        t0 = time.perf_counter()
        first = optimise_zones(scene, BOX, COUNT, KINDS, starts=starts)
        cold = time.perf_counter() - t0
        warm, result = median_time(
            lambda s=starts: optimise_zones(scene, BOX, COUNT, KINDS, starts=s), args.repeats
        )
        assert result.value == first.value
        rows.append((f"optimise_zones, {starts} starts", "-", cold, warm, result.value))
        reference = result.value if reference is None else min(reference, result.value)
    for nx, ny in ((5, 7), (9, 13), (13, 19), (17, 25), (21, 31)):
        if nx * ny > args.max_nodes:
            break
        value, _, seconds, cold, count = exhaustive(scene, nx, ny)
        rows.append((f"exhaustive {nx} × {ny} grid", f"{count:,}", cold, seconds, value))
    print("\n| method | triples | first call s | time s | J, deg | excess vs best |")
    print("|---|---|---|---|---|---|")
    for name, count, cold, warm, value in rows:
        excess = 100 * (value / reference - 1)
        cold_text = "" if math.isnan(cold) else f"{cold:.2f}"
        print(
            f"| {name} | {count} | {cold_text} | {warm:.2f} | {math.degrees(value):.6f} | {excess:+.3f} % |"
        )


if __name__ == "__main__":
    main()
