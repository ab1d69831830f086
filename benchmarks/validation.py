"""Monte Carlo validation of J: RMSE of real estimators over many trials, against J.

    python benchmarks/validation.py [--trials 2000] [--estimator segment|track] [--plot FILE.png]

For the Novosibirsk radars (5 s terminal, 10 s en-route scans, phases spread), a 60 s straight
segment at 250 m/s through each zone of a 5 × 7 grid, then the departures: zones near a radar,
long segments, and a 90° turn. Prints RMSE / J per zone with its statistical standard error
(from Var|e|² = 2 tr P² for Gaussian errors) and the small-region measures ε, δ.
"""

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np

import azacc


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=2000)
    parser.add_argument("--estimator", default="segment", choices=["segment", "track"])
    parser.add_argument("--plot", metavar="FILE.png", help="also draw the ratio map")
    args = parser.parse_args()
    scene = azacc.scenarios.novosibirsk()
    sensors = azacc.Sensors.make(scene, scan_period=[5, 5, 10, 10], phase=[0, 1.25, 2.5, 3.75])
    key = jax.random.key(0)
    gx, gy = np.linspace(-50, 250, 5), np.linspace(-50, 450, 7)
    zones = np.stack(np.meshgrid(gx, gy), -1).reshape(-1, 2)
    start = time.perf_counter()
    v = azacc.validate(scene, zones, key=key, trials=args.trials, estimator=args.estimator, sensors=sensors)
    print(
        f"# {args.estimator} estimator, {args.trials} trials per zone, 60 s segments ({time.perf_counter() - start:.1f} s)"
    )
    print(v.table())
    held = v.small_region
    print(
        f"\nsmall-region zones: {held.sum()} of {held.size}; RMSE/J in "
        f"[{v.ratio[held].min():.3f}, {v.ratio[held].max():.3f}]; largest |ratio − 1| / σ = "
        f"{np.max(np.abs(v.ratio[held] - 1) / v.ratio_se[held]):.2f}"
    )
    print(f"all zones: RMSE/J in [{v.ratio.min():.3f}, {v.ratio.max():.3f}]")

    print("\n# departures from the model")
    cases = [
        ("near radar C (20 km)", dict(zones=[[225.0, 53.0]])),
        ("near radar C (9 km)", dict(zones=[[220.0, 40.0]])),
        ("near radar C (5 km)", dict(zones=[[228.0, 37.0]])),
        ("near radars A/B (25 km)", dict(zones=[[15.0, 20.0]])),
        ("600 s segment", dict(zones=[[150.0, 250.0]], duration=600.0)),
        ("1800 s segment", dict(zones=[[150.0, 250.0]], duration=1800.0)),
        ("90° turn midway", dict(zones=[[150.0, 250.0]], turn_deg=90.0)),
        ("90° turn, 600 s", dict(zones=[[150.0, 250.0]], duration=600.0, turn_deg=90.0)),
    ]
    print(f"{'case':<26} {'ε':>7} {'δ':>7} {'RMSE/J':>8} {'± 1σ':>6}  {'RMSE/J, track estimator':>24}")
    for name, kw in cases:
        seg = azacc.validate(scene, key=key, trials=args.trials, sensors=sensors, **kw)
        trk = azacc.validate(scene, key=key, trials=args.trials, sensors=sensors, estimator="track", **kw)
        print(
            f"{name:<26} {seg.epsilon[0]:>7.3f} {seg.delta[0]:>7.3f} {seg.ratio[0]:>8.3f} {seg.ratio_se[0]:>6.3f}  "
            f"{trk.ratio[0]:>24.3f}"
        )

    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 7), layout="constrained")
        sc = ax.scatter(zones[:, 0], zones[:, 1], c=v.ratio, cmap="coolwarm", vmin=0.8, vmax=1.2, s=200)
        fig.colorbar(sc, ax=ax, label="RMSE / J")
        ax.plot(*np.asarray(scene.positions).T, "^k")
        ax.set_aspect("equal")
        fig.savefig(args.plot, dpi=100)


if __name__ == "__main__":
    main()
