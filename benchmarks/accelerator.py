"""A prepared accelerator (GPU) run: a few minutes, one table, JSON beside it.

    python benchmarks/accelerator.py [--out accelerator.json]

Run it on the machine with the accelerator, after `pip install -e . 'jax[cuda12]'` (or the JAX
build for that device). It prints the device, then:

1. J over a grid against grid size (10⁶, 10⁷, 10⁸ points), float32 and float64, M = 4;
2. J against M (4 … 512, coverage, dense and radars-in-view tiles), 10⁷ points, float32;
3. gradient / forward cost of the mean of J over 10⁶ points;
4. optimise_sites, 256 starts, one new radar over a 50 × 50 region.

Each row is the median of 5 warm calls. Every size is chosen to finish within about 3 minutes
on one H100; pass `--quick` to run one tenth of each.
"""

import argparse
import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import numpy as np
from _timing import as_float32, gradient_ratio, median_time
from suite import network

import azacc


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="accelerator.json")
    p.add_argument("--quick", action="store_true")
    args = p.parse_args()
    scale = 0.1 if args.quick else 1.0
    device = jax.devices()[0]
    print(
        f"device: {device.device_kind} ({device.platform}), {jax.device_count()} device(s), jax {jax.__version__}"
    )
    results = {"device": device.device_kind, "platform": device.platform}
    start = time.perf_counter()

    base = azacc.scenarios.novosibirsk()
    f32 = as_float32(base)
    print("\n1. J against grid size, M = 4")
    print(f"{'points':>12} {'float64 pts/s':>14} {'float32 pts/s':>14}")
    rows = []
    for size in (1e6, 1e7, 1e8):
        n = int(np.sqrt(size * scale))
        x, y = np.linspace(-300, 700, n), np.linspace(-300, 700, n)
        rate = {}
        for name, scene in (("f64", base), ("f32", f32)):
            f = lambda: azacc.evaluate_grid(scene, x, y, per_radar=False, tile_points=1 << 24)  # noqa: E731
            f()
            t, _ = median_time(f, 5)
            rate[name] = n * n / t
        print(f"{n * n:>12,} {rate['f64']:>14.3g} {rate['f32']:>14.3g}")
        rows.append(dict(points=n * n, **rate))
    results["grid"] = rows

    print("\n2. J against M (coverage 150–300 km, constant density), float32")
    print(f"{'M':>5} {'dense pts/s':>13} {'tiled pts/s':>13}")
    rows = []
    for m in (4, 16, 64, 256, 512):
        scene = as_float32(network(m))
        side = float(np.sqrt(m) * 150)
        n = int(np.sqrt(1e7 * scale))
        x, y = np.linspace(0, side, n), np.linspace(0, side, n)
        rate = {}
        for cull in (False, True):
            f = lambda: azacc.evaluate_grid(scene, x, y, per_radar=False, cull=cull, tile_points=1 << 20)  # noqa: E731
            f()
            t, _ = median_time(f, 5)
            rate["tiled" if cull else "dense"] = n * n / t
        print(f"{m:>5} {rate['dense']:>13.3g} {rate['tiled']:>13.3g}")
        rows.append(dict(M=m, **rate))
    results["radars"] = rows

    print("\n3. Gradient / forward, mean J over 10⁶ points, M = 4, float64")
    region = jnp.asarray(np.random.default_rng(0).uniform(-100, 400, (int(1e6 * scale), 2)))
    tf, tg = gradient_ratio(base, region, 5)
    print(f"forward {1e3 * tf:.2f} ms, gradient {1e3 * tg:.2f} ms, ratio {tg / tf:.2f}")
    results["gradient"] = dict(forward_s=tf, grad_s=tg, ratio=tg / tf)

    print("\n4. optimise_sites, 256 starts, 50 × 50 region")
    region = np.stack(np.meshgrid(np.linspace(50, 250, 50), np.linspace(0, 400, 50)), -1).reshape(-1, 2)
    five = azacc.Scene(
        np.vstack([base.positions, [[100.0, 100.0]]]),
        np.append(base.sigma_range, 0.07),
        np.append(base.sigma_azimuth, np.radians(0.08)),
        np.append(base.n, 30.0),
        names=base.names + ("E",),
    )

    def run():
        return azacc.optimise_sites(
            five, ["E"], (-100, 300, -100, 500), region, starts=256, max_steps=100
        ).value

    t0 = time.perf_counter()
    run()
    first = time.perf_counter() - t0
    t, value = median_time(run, 5)
    print(f"first call {first:.2f} s, warm {t:.3f} s, mean J {np.degrees(value):.5f} deg")
    results["sites"] = dict(first_s=first, warm_s=t)

    results["total_s"] = time.perf_counter() - start
    Path(args.out).write_text(json.dumps(results, indent=1))
    print(f"\n{results['total_s']:.0f} s in all; written {args.out}")


if __name__ == "__main__":
    main()
