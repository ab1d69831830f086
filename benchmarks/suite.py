"""The scale benchmark suite: one command, a table and scaling plots.

    python benchmarks/suite.py [--quick] [--out benchmarks/results]

Sections (each prints a table; the numbers go to OUT/suite.json, the plots to OUT/scaling.png):

1. throughput against M (2 … 512 radars at constant density, 150–300 km coverage), dense (every
   radar at every point) and tiled (each tile only the radars in view), J only, float64;
2. throughput against grid size (10⁴ … 10⁸ points), J only, float64 and float32, M = 4;
3. cost of a gradient (of the mean of J over 10⁵ points, with respect to every field of the
   scene) relative to the forward pass — target at most 4×;
4. compile times (first call minus a warm call);
5. peak memory (max RSS) of a 10⁸-point map, in memory (J) and streamed to Zarr (J, J and
   J_k), each in a fresh process;
6. speed-up of grid evaluation and multi-start siting from 1 to 2 devices (host devices made with
   XLA_FLAGS=--xla_force_host_platform_device_count=2, in a fresh process);
7. start-up: `azacc map` on the default scenario, wall time of the whole command (JAX import and
   compilation included), with a cold and a warm persistent compilation cache.

Times are medians of repeats after a warm-up call. `--quick` shrinks every size for a smoke run.
"""

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import numpy as np
from _timing import as_float32, gradient_ratio, median_time

import azacc

HERE = Path(__file__).resolve().parent


def network(m: int, seed: int = 0, density_km2: float = 150.0**2) -> azacc.Scene:
    """M radars at constant density (one per `density_km2`), coverage 150–300 km."""
    rng = np.random.default_rng(seed)
    side = np.sqrt(m * density_km2)
    return azacc.Scene(
        positions=rng.uniform(0, side, (m, 2)),
        sigma_range=rng.uniform(0.03, 0.15, m),
        sigma_azimuth=np.radians(rng.uniform(0.03, 0.2, m)),
        n=rng.integers(10, 61, m).astype(float),
        max_range=rng.uniform(150, 300, m),
        height=np.full(m, 0.02),
    )


def axes_for(points: int, side: float):
    n = round(np.sqrt(points))
    return np.linspace(0, side, n), np.linspace(0, side, n)


def section_radars(quick: bool, rows: list):
    print("\n1. Throughput against M (J only, float64, tiles of 2**16 points for the tiled rows)")
    print(
        f"{'M':>5} {'points':>10} {'dense pts/s':>13} {'tiled pts/s':>13} {'radars/tile':>12} {'tiled/dense':>12}"
    )
    out = []
    for m in [2, 8, 32] if quick else [2, 4, 8, 16, 32, 64, 128, 256, 512]:
        scene = network(m)
        side = float(np.sqrt(m) * 150)
        x, y = axes_for(2e5 if quick else 1e6, side)
        pts = x.size * y.size
        run = {}
        for cull in (False, True):
            f = lambda: azacc.evaluate_grid(scene, x, y, per_radar=False, cull=cull, tile_points=1 << 16)  # noqa: E731
            f()
            t, _ = median_time(f, 3)
            run[cull] = pts / t
        plan = azacc._maps.grid._plan(scene, x, y, 1 << 16, azacc._engine.covariance.Coverage(), True, None)
        in_view = m if plan.views is None else plan.views[0].shape[1]
        print(
            f"{m:>5} {pts:>10,} {run[False]:>13.3g} {run[True]:>13.3g} {in_view:>12} {run[True] / run[False]:>12.2f}"
        )
        out.append(dict(M=m, points=pts, dense=run[False], tiled=run[True], in_view=in_view))
    rows.append(("throughput_vs_M", out))
    return out


def section_grid_size(quick: bool, rows: list):
    print("\n2. Throughput against grid size (J only, M = 4, Novosibirsk)")
    print(f"{'points':>12} {'float64 pts/s':>14} {'float32 pts/s':>14} {'f64 time, s':>12}")
    base = azacc.scenarios.novosibirsk()
    out = []
    sizes = [1e4, 1e5, 1e6] if quick else [1e4, 1e5, 1e6, 1e7, 1e8]
    for size in sizes:
        x, y = axes_for(size, 1000.0)
        x, y = x - 300, y - 300
        res = {}
        for name, scene in (("f64", base), ("f32", as_float32(base))):
            f = lambda: azacc.evaluate_grid(scene, x, y, per_radar=False)  # noqa: E731
            f()
            t, _ = median_time(f, 3 if size < 1e8 else 1)
            res[name] = (x.size * y.size / t, t)
        print(f"{x.size * y.size:>12,} {res['f64'][0]:>14.3g} {res['f32'][0]:>14.3g} {res['f64'][1]:>12.3f}")
        out.append(dict(points=x.size * y.size, f64=res["f64"][0], f32=res["f32"][0]))
    rows.append(("throughput_vs_grid", out))
    return out


def section_gradient(quick: bool, rows: list):
    print("\n3. Gradient cost relative to the forward pass (mean J over a region, w.r.t. the whole scene)")
    print(f"{'M':>4} {'points':>9} {'forward, ms':>12} {'grad, ms':>10} {'ratio':>7}")
    out = []
    for m in (4, 32):
        scene = azacc.scenarios.novosibirsk() if m == 4 else network(m).replace(max_range=np.full(m, np.inf))
        rng = np.random.default_rng(1)
        lo, hi = np.asarray(scene.positions).min(0) - 50, np.asarray(scene.positions).max(0) + 50
        region = jnp.asarray(rng.uniform(lo, hi, (20_000 if quick else 100_000, 2)))
        tf, tg = gradient_ratio(scene, region, 7)
        print(f"{m:>4} {region.shape[0]:>9,} {1e3 * tf:>12.2f} {1e3 * tg:>10.2f} {tg / tf:>7.2f}")
        out.append(dict(M=m, points=int(region.shape[0]), forward_s=tf, grad_s=tg, ratio=tg / tf))
    rows.append(("gradient", out))
    return out


def section_compile(rows: list):
    print("\n4. Compile times (first call minus a warm call, fresh shapes)")
    out = []
    scene = azacc.scenarios.novosibirsk()
    x, y = np.linspace(-100, 300, 333), np.linspace(-100, 500, 444)
    cases = {
        "evaluate_grid J+J_k": lambda: azacc.evaluate_grid(scene, x, y),
        "J on (P, 2)": lambda: azacc.J(scene, np.stack(np.meshgrid(x[:77], y[:55]), -1).reshape(-1, 2)),
        "optimise_zone (16 starts)": lambda: azacc.optimise_zone(scene, (-100, 300, -100, 500), max_steps=50),
    }
    print(f"{'function':<28} {'first, s':>9} {'warm, s':>9} {'compile, s':>11}")
    for name, f in cases.items():
        t0 = time.perf_counter()
        jax.block_until_ready(f())
        first = time.perf_counter() - t0
        warm, _ = median_time(f, 3)
        print(f"{name:<28} {first:>9.3f} {warm:>9.3f} {first - warm:>11.3f}")
        out.append(dict(function=name, first_s=first, warm_s=warm, compile_s=first - warm))
    rows.append(("compile", out))
    return out


_MEMORY = """
import resource, sys, time, jax, numpy as np
jax.config.update("jax_enable_x64", True)
import azacc
n, mode, path = int(sys.argv[1]), sys.argv[2], sys.argv[3]
x = np.linspace(-100, 300, n); y = np.linspace(-100, 500, n)
scene = azacc.scenarios.novosibirsk()
t = time.perf_counter()
if mode == "memory":
    azacc.evaluate_grid(scene, x, y, per_radar=False)
else:
    azacc.stream_grid(scene, x, y, path, per_radar=mode == "stream J_k")
print(n * n, time.perf_counter() - t, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
"""


def section_memory(quick: bool, rows: list):
    print("\n5. Peak memory of a map (fresh process each, float64, M = 4, tiles of 2**20 points)")
    n = 3000 if quick else 10_000
    print(f"{'mode':<30} {'points':>13} {'time, s':>8} {'peak RSS, MB':>13} {'store, MB':>10}")
    out = []
    for mode, label in (
        ("memory", "evaluate_grid, J in memory"),
        ("stream J", "stream_grid to Zarr, J"),
        ("stream J_k", "stream_grid to Zarr, J and J_k"),
    ):
        with tempfile.TemporaryDirectory() as tmp:
            store = Path(tmp) / "m.zarr"
            run = subprocess.run(
                [sys.executable, "-c", _MEMORY, str(n), mode, str(store)],
                capture_output=True,
                text=True,
                check=True,
            )
            points, seconds, rss_mb = map(float, run.stdout.split())
            size = (
                sum(f.stat().st_size for f in store.rglob("*") if f.is_file()) / 2**20
                if store.exists()
                else 0.0
            )
        print(f"{label:<30} {int(points):>13,} {seconds:>8.1f} {rss_mb:>13.0f} {size:>10.0f}")
        out.append(dict(mode=mode, points=int(points), seconds=seconds, peak_rss_mb=rss_mb, store_mb=size))
    print(f"(J alone is {n * n * 8 / 2**20:.0f} MB; J_k for 4 radars {4 * n * n * 8 / 2**20:.0f} MB more)")
    rows.append(("memory", out))
    return out


_DEVICES = """
import json, sys, time, statistics, jax, numpy as np
jax.config.update("jax_enable_x64", True)
import azacc
devs = jax.devices(); assert len(devs) == 2
quick = sys.argv[1] == "1"
scene = azacc.scenarios.novosibirsk()
x, y = np.linspace(-100, 300, 1000 if quick else 2000), np.linspace(-100, 500, 1000 if quick else 2000)
region = np.stack(np.meshgrid(np.linspace(50, 250, 50), np.linspace(0, 400, 50)), -1).reshape(-1, 2)
five = azacc.Scene(np.vstack([scene.positions, [[100.0, 100.0]]]), np.append(scene.sigma_range, 0.07),
                   np.append(scene.sigma_azimuth, np.radians(0.08)), np.append(scene.n, 30.0), names=scene.names + ("E",))
def med(f, r=5):
    f(); ts = []
    for _ in range(r):
        t = time.perf_counter(); jax.block_until_ready(f()); ts.append(time.perf_counter() - t)
    return statistics.median(ts)
out = {}
for label, d in (("1", devs[:1]), ("2", devs)):
    out["grid_" + label] = med(lambda: azacc.evaluate_grid(scene, x, y, per_radar=False, devices=d).J)
    out["sites_" + label] = med(lambda: azacc.optimise_sites(five, ["E"], (-100, 300, -100, 500), region, starts=16,
                                                             max_steps=60, devices=d).value, 3)
print(json.dumps(out))
"""


def section_devices(quick: bool, rows: list):
    print("\n6. From 1 to 2 devices (two host devices on this machine's CPU cores, fresh process)")
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    run = subprocess.run(
        [sys.executable, "-c", _DEVICES, "1" if quick else "0"],
        capture_output=True,
        text=True,
        env=env,
        check=True,
        cwd=HERE,
    )
    res = json.loads(run.stdout.strip().splitlines()[-1])
    print(f"{'work':<34} {'1 device, s':>12} {'2 devices, s':>13} {'speed-up':>9}")
    for key, label in (("grid", "evaluate_grid, J only"), ("sites", "optimise_sites, 16 starts")):
        print(
            f"{label:<34} {res[key + '_1']:>12.3f} {res[key + '_2']:>13.3f} {res[key + '_1'] / res[key + '_2']:>9.2f}"
        )
    rows.append(("devices", res))
    return res


def section_startup(rows: list):
    print("\n7. Start-up: `azacc map` (default scenario), whole command wall time")
    exe = shutil.which("azacc")
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "cache"
        for label, env in (
            ("no cache", {"AZACC_COMPILATION_CACHE": "0"}),
            ("cache, cold", {"AZACC_COMPILATION_CACHE": str(cache)}),
            ("cache, warm", {"AZACC_COMPILATION_CACHE": str(cache)}),
        ):
            times = []
            for _ in range(1 if label == "cache, cold" else 3):
                t = time.perf_counter()
                subprocess.run(
                    [exe, "map", "--out", str(Path(tmp) / "m.png")],
                    check=True,
                    capture_output=True,
                    env=dict(os.environ, **env),
                    cwd=tmp,
                )
                times.append(time.perf_counter() - t)
            out[label] = float(np.median(times))
            print(f"  {label:<12} {out[label]:.2f} s (median of {len(times)})")
    rows.append(("startup", out))
    return out


def plots(vs_m, vs_grid, out_dir: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), layout="constrained")
    panels = (
        (
            vs_m,
            "M",
            (("dense", "dense: every radar at every point"), ("tiled", "tiled: radars in view only")),
            "radars M (constant density)",
            "points / s (J, float64)",
        ),
        (vs_grid, "points", (("f64", "float64"), ("f32", "float32")), "grid points", "points / s (J, M = 4)"),
    )
    for ax, (rows, key, series, xlabel, ylabel) in zip(axes, panels):
        for (name, label), marker in zip(series, ("o-", "s-")):
            ax.loglog([r[key] for r in rows], [r[name] for r in rows], marker, label=label)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.legend()
        ax.grid(True, which="both", alpha=0.3)
    fig.savefig(out_dir / "scaling.png", dpi=110)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="small sizes: a smoke run of a minute or two")
    p.add_argument("--out", default=str(HERE / "results"), help="directory for suite.json and scaling.png")
    args = p.parse_args()
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    machine = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, {jax.devices()[0].platform}, jax {jax.__version__}"
    print(f"azacc {azacc.__version__} scale suite on {machine}")
    rows: list = []
    vs_m = section_radars(args.quick, rows)
    vs_grid = section_grid_size(args.quick, rows)
    section_gradient(args.quick, rows)
    section_compile(rows)
    section_memory(args.quick, rows)
    section_devices(args.quick, rows)
    section_startup(rows)
    plots(vs_m, vs_grid, out_dir)
    (out_dir / "suite.json").write_text(
        json.dumps({"machine": machine, "quick": args.quick, **dict(rows)}, indent=1)
    )
    print(f"\nwritten: {out_dir / 'suite.json'}, {out_dir / 'scaling.png'}")


if __name__ == "__main__":
    main()
