"""Archive estimation: throughput and peak memory per worker of `estimate_biases` over many files,
in one process (chunks spilled to disk) and on a local Dask cluster of 1 and 2 worker processes.

    python benchmarks/archive_scale.py [--files 20] [--plots-per-file 1e5] [--workers 1 2]

The archive: `--files` ASTERIX recordings (CAT048) of straight traffic over the Novosibirsk radars,
each a slice of one day, every file simulated with the same biases. Each configuration runs in a
fresh process (its compilation included, as a user's run) and reports the wall time, the plots
per second per worker, the LM steps, and the peak resident memory of the process or of each
worker. The estimates of every configuration are compared with the first (max |Δ|/σ). Figures:
benchmarks/README.md.
"""

import argparse
import json
import math
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TRUTH_DEG = [0.1, -0.05, 0.08, 0.02]


def make_archive(directory: Path, files: int, per_file: int) -> list[str]:
    import jax

    jax.config.update("jax_enable_x64", True)
    import dataclasses

    import numpy as np

    import azacc
    from azacc.io.asterix import write_recording

    scenario = azacc.scenarios.builtin("novosibirsk")
    scene = scenario.scene.replace(max_range=np.full(4, 450.0))  # within what I048/040 carries
    sensors = azacc.Sensors.make(scene, scan_period=[5, 5, 10, 10], phase=[0, 1, 2, 3])
    rng = np.random.default_rng(0)
    slot = 80000.0 / files  # each file a slice of one day (ASTERIX carries the time of day)
    paths = []
    for f in range(files):
        tracks = []
        for _ in range(max(4, per_file // 250)):  # ~ 250 plots per aircraft
            start = rng.uniform([-50.0, -50.0], [300.0, 450.0])
            heading = rng.uniform(0, 2 * math.pi)
            tracks.append(
                azacc.Track.straight(start, 0.22 * np.array([math.sin(heading), math.cos(heading)]), 400.0)
            )
        plots, _ = azacc.simulate(
            jax.random.key(f), scene, tracks, {"azimuth": np.radians(TRUTH_DEG)}, sensors
        )
        plots = dataclasses.replace(plots, time=plots.time + f * slot + 10.0)
        path = directory / f"part{f:04d}.ast"
        write_recording(path, plots, scenario.asterix_sources())
        paths.append(str(path))
    return paths


def one(paths: list[str], workers: int) -> dict:
    import jax

    jax.config.update("jax_enable_x64", True)
    import azacc

    scenario = azacc.scenarios.builtin("novosibirsk")
    files = azacc.plot_files(paths, scenario.scene.names, sensors=scenario)
    t0 = time.perf_counter()
    if workers == 0:
        est = azacc.estimate_biases(files, scenario.scene)
        peaks = [resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2]
    else:
        import distributed

        with distributed.LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
            env={"JAX_ENABLE_X64": "1"},
        ) as cluster, distributed.Client(cluster) as client:  # fmt: skip
            t0 = time.perf_counter()  # the cluster's start is not the estimate's
            est = azacc.estimate_biases(files, scenario.scene, client=client)
            peaks = list(
                client.run(lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2).values()
            )
    seconds = time.perf_counter() - t0
    plots = int(sum(c.plots for c in est.chunks))
    return {
        "workers": workers,
        "plots": plots,
        "seconds": round(seconds, 1),
        "per_worker": round(plots / seconds / max(workers, 1)),
        "steps": est.steps,
        "rounds": est.rounds,
        "peak_GiB": round(max(peaks), 2),
        "biases": est.biases.tolist(),
        "std": est.std.tolist(),
    }


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--files", type=int, default=20)
    parser.add_argument("--plots-per-file", type=float, default=1e5)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="0: one process, spilled")
    parser.add_argument("--one", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        paths, workers = json.loads(args.one)
        print(json.dumps(one(paths, workers)))
        return
    import numpy as np

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        paths = make_archive(Path(tmp), args.files, int(args.plots_per_file))
        size = sum(Path(p).stat().st_size for p in paths) / 1e6
        print(f"archive: {args.files} files, {size:.0f} MB, simulated in {time.perf_counter() - t0:.0f} s")
        print(f"{'workers':>8} {'plots':>11} {'wall, s':>8} {'plots/s/worker':>15} {'steps':>5} {'rounds':>6} "
              f"{'peak, GiB':>9} {'max |Δ|/σ':>10}")  # fmt: skip
        first = None
        for workers in [0, *args.workers]:
            run = subprocess.run(
                [sys.executable, __file__, "--one", json.dumps([paths, workers])],
                capture_output=True, text=True, check=True,
            )  # fmt: skip
            r = json.loads(run.stdout.strip().splitlines()[-1])
            first = first or r
            delta = np.max(np.abs(np.subtract(r["biases"], first["biases"])) / np.asarray(first["std"]))
            label = "1 (spill)" if workers == 0 else str(workers)
            print(f"{label:>8} {r['plots']:>11,} {r['seconds']:>8} {r['per_worker']:>15,} {r['steps']:>5} "
                  f"{r['rounds']:>6} {r['peak_GiB']:>9} {delta:>10.1e}")  # fmt: skip


if __name__ == "__main__":
    main()
