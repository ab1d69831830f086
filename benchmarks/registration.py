"""The registration model's cost: the azimuth-only map before and after the bias kinds arrived,
and the general path (several kinds, a reference sensor) against it.

    python benchmarks/registration.py [--baseline PATH] [--points 241001] [--repeats 5]

`--baseline PATH` names a checkout of azacc from before the kinds (e.g. `git worktree add
/tmp/old e049d33`): its evaluate_grid is timed in the same run, alternating with this one's, in
separate processes; the maps must agree to rounding. Figures: benchmarks/README.md.
"""

import argparse
import json
import statistics
import subprocess
import sys

ROW = r"""
import sys, time, json
sys.path.insert(0, {path!r})
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np
import azacc
scene = azacc.scenarios.novosibirsk()
side = int(round({points} ** 0.5))
x, y = np.linspace(-100, 300, side), np.linspace(-100, 500, side)
kw = {kw}
if "reference" in kw:
    kw["reference"] = azacc.Reference(*kw["reference"])
grid = azacc.evaluate_grid(scene, x, y, per_radar=False, **kw)  # compile
times = []
for _ in range({repeats}):
    t0 = time.perf_counter()
    grid = azacc.evaluate_grid(scene, x, y, per_radar=False, **kw)
    times.append(time.perf_counter() - t0)
finite = np.isfinite(grid.J)
print(json.dumps(dict(times=times, points=int(grid.J.size), checksum=float(np.sum(grid.J[finite])),
                      file=azacc.__file__)))
"""


def run(path, points, repeats, kw):
    code = ROW.format(path=path, points=points, repeats=repeats, kw=kw)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--baseline", help="path of an azacc checkout from before the bias kinds")
    parser.add_argument("--points", type=int, default=241001)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    here = str(__import__("pathlib").Path(__file__).resolve().parent.parent)
    cases = [("this tree: azimuth only, closed form (8)", here, "{}")]
    if args.baseline:
        cases.insert(0, ("baseline: azimuth only, closed form (8)", args.baseline, "{}"))
    general = [
        ("azimuth + range, ADS-B (qM = 8)", '{"biases": ("azimuth", "range"), "reference": (0.03, 60.0)}'),
        (
            "azimuth + range + gain, ADS-B (qM = 12)",
            '{"biases": ("azimuth", "range", "gain"), "kind": "gain", "reference": (0.03, 60.0)}',
        ),
        ("azimuth alone through the general path", '{"reference": (1e9, 1e-9)}'),
    ]
    results = {name: [] for name, _, _ in cases}
    checks = {}
    for _ in range(3):  # alternate baseline and this tree: the machine's noise hits both alike
        for name, path, kw in cases:
            r = run(path, args.points, args.repeats, kw)
            results[name] += r["times"]
            checks[name] = r["checksum"]
    for name, kw in general:
        r = run(here, args.points, args.repeats, kw)
        results[name] = r["times"]
    base = statistics.median(results[cases[-1][0]])
    print(f"{'case':<48} {'median, s':>10} {'points/s':>10} {'vs azimuth (8)':>15}")
    for name, times in results.items():
        t = statistics.median(times)
        print(f"{name:<48} {t:>10.4f} {args.points / t:>10.3g} {t / base:>14.2f}×")
    if args.baseline:
        values = list(checks.values())
        print(
            f"sum of J over the finite points: baseline {values[0]:.15g}, this tree {values[1]:.15g}, "
            f"relative difference {abs(values[1] / values[0] - 1):.2g}"
        )


if __name__ == "__main__":
    main()
