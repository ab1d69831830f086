"""Track estimation at recording scale: time and peak memory of `estimate_biases` against the
number of plots and aircraft.

    python benchmarks/estimation_scale.py [--plots 1e4 1e5 1e6] [--kinds azimuth,range,gain]
                                          [--reference SIGMA_M]

Each row simulates straight traffic over the Novosibirsk radars (5–10 s scans, aircraft of about
250 plots each), then times one estimation (compile included: a recording is estimated once) and
reads the process's peak resident memory. Rows run in separate processes so that each peak is
its own. `--reference SIGMA_M` adds ADS-B reports of every aircraft (one per 1.6 s, about as
many reports as plots, σ SIGMA_M per axis) fitted as the reference, for any kinds ("time"
included). Figures: benchmarks/README.md.
"""

import argparse
import dataclasses
import json
import math
import resource
import subprocess
import sys
import time


def one(plots: int, kinds: str, reference_m: float | None = None) -> dict:
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    import azacc

    scene = azacc.scenarios.novosibirsk()
    rng = np.random.default_rng(0)
    sensors = azacc.Scans.make(scene, scan_period=[5, 5, 10, 10], phase=[0, 1, 2, 3])
    per_aircraft = 250  # ~ 4 radars over 400 s
    aircraft = max(4, plots // per_aircraft)
    tracks = []
    for _ in range(aircraft):
        start = rng.uniform([-50.0, -50.0], [300.0, 450.0])
        heading = rng.uniform(0, 2 * math.pi)
        tracks.append(
            azacc.Track.straight(start, 0.22 * np.array([math.sin(heading), math.cos(heading)]), 400.0)
        )
    truth = {"azimuth": np.radians([0.1, -0.05, 0.08, 0.02]), "range": [0.1, -0.05, 0.0, 0.05], "gain": 1e-4,
             "time": [0.3, 0.1, -0.2, 0.4]}  # fmt: skip
    kinds = tuple(kinds.split(","))
    t0 = time.perf_counter()
    sim, _ = azacc.simulate(jax.random.key(1), scene, tracks, {k: truth[k] for k in kinds}, sensors)
    reports = 0
    if reference_m is not None:
        ref = azacc.simulate_reports(jax.random.key(2), tracks, sigma=reference_m / 1000, period=1.6)
        sim, reports = dataclasses.replace(sim, reference=ref), len(ref)
    t_sim = time.perf_counter() - t0
    t0 = time.perf_counter()
    est = azacc.estimate_biases(sim, scene, biases=kinds)
    t_est = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2  # GiB (Linux: KiB)
    return {
        "plots": len(sim),
        "reports": reports,
        "aircraft": aircraft,
        "kinds": ",".join(kinds),
        "simulate_s": round(t_sim, 2),
        "estimate_s": round(t_est, 2),
        "steps": est.steps,
        "rounds": est.rounds,
        "peak_GiB": round(peak, 2),
        "chi2_per_dof": round(est.chi2 / est.dof, 4),
    }


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--plots", nargs="+", type=float, default=[1e4, 1e5, 1e6])
    parser.add_argument("--kinds", default="azimuth")
    parser.add_argument("--reference", type=float, metavar="SIGMA_M", help="ADS-B reports of this σ, m")
    parser.add_argument("--one", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(one(int(args.one), args.kinds, args.reference)))
        return
    print(
        f"{'plots':>9} {'reports':>9} {'aircraft':>8} {'kinds':>22} {'simulate, s':>11} {'estimate, s':>11} {'steps':>5} "
        f"{'peak, GiB':>9} {'χ²/dof':>7}"
    )
    for n in args.plots:
        run = subprocess.run(
            [sys.executable, __file__, "--one", str(n), "--kinds", args.kinds]
            + ([] if args.reference is None else ["--reference", str(args.reference)]),
            capture_output=True,
            text=True,
            check=True,
        )
        r = json.loads(run.stdout.strip().splitlines()[-1])
        print(
            f"{r['plots']:>9,} {r['reports']:>9,} {r['aircraft']:>8} {r['kinds']:>22} {r['simulate_s']:>11} {r['estimate_s']:>11} "
            f"{r['steps']:>5} {r['peak_GiB']:>9} {r['chi2_per_dof']:>7}"
        )


if __name__ == "__main__":
    main()
