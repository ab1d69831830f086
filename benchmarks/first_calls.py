"""What a user waits for on a first call: each design function of the guides, in a fresh process
with the persistent compilation cache off, timed on its first call (compilation included) and its
second (the same arguments, compiled).

    python benchmarks/first_calls.py                       # this checkout
    python benchmarks/first_calls.py --compare ../before   # and another checkout, alternating
    python benchmarks/first_calls.py --repeats 3           # medians of three processes each
    python benchmarks/first_calls.py --programs 5          # and each case's five costliest programs

With `--compare` each case runs in both trees in turn (fresh processes, the same machine state),
so the two columns are comparable; the machine is shared, so read ratios, not absolute figures.

Where the first call's time goes, from JAX's monitoring events (`jax.monitoring`): how many
programs XLA compiled, and the seconds spent tracing them to jaxprs, lowering them to MLIR and
compiling them in XLA; the rest of the first call is running them and Python.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

CASES = [
    "grad_J_kinds",
    "zone",
    "zone_gain",
    "sites",
    "sites_gain",
    "zones_gain",
    "zones_cover",
    "plan_flight",
    "guide_sites",
    "guide_worst",
]

SETUP = """
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import numpy as np
import azacc
scene = azacc.Scene(positions=[[0, 0], [150, 20], [40, 200]], sigma_range=[0.045, 0.12, 0.07],
                    sigma_azimuth=np.radians([0.05, 0.15, 0.08]), n=[60, 60, 30], names=["A", "B", "C"])
region = np.stack(np.meshgrid(np.linspace(50, 250, 50), np.linspace(100, 400, 50)), -1).reshape(-1, 2)
box = (-100, 300, -100, 500)
gains = azacc.Registration(("azimuth", "gain"), reference=azacc.Reference(sigma_position=0.03, n=40))
new = azacc.Scene(np.vstack([scene.positions, [[0, 0]]]), [*scene.sigma_range, 0.07],
                  [*scene.sigma_azimuth, np.radians(0.08)], [*scene.n, 30], names=[*scene.names, "E"])
kinds = ("azimuth", "range", "gain")
siberia = azacc.scenarios.builtin("west_siberia")

def grad_J_kinds():
    # jax.grad of J for a range + time registration with a reference, in the sites and the point
    reference = azacc.Reference(sigma_position=0.05, n=20)
    def j(x):
        s = azacc.Scene(x[:6].reshape(3, 2), scene.sigma_range, scene.sigma_azimuth, scene.n,
                        max_range=jnp.full(3, 400.0))
        return azacc.J(s, x[6:], biases=("range", "time"), velocity=jnp.array([0.2, 0.1]),
                       reference=reference, transition=20.0)
    return jax.block_until_ready(jax.grad(j)(jnp.concatenate([scene.positions.ravel(), jnp.array([30.0, 45.0])])))

CALLS = {
    "grad_J_kinds": grad_J_kinds,
    "zone": lambda: azacc.optimise_zone(scene, box, radar="C", starts=8),
    "zone_gain": lambda: azacc.optimise_zone(scene, box, starts=8, registration=gains, criterion="J:gain"),
    "sites": lambda: azacc.optimise_sites(new, "E", box, region, aggregate="mean", starts=8),
    "sites_gain": lambda: azacc.optimise_sites(new, "E", box, region, aggregate="mean", starts=8,
                                               registration=gains, criterion="J:gain"),
    "zones_gain": lambda: azacc.optimise_zones(scene, box, 3, biases=kinds, starts=8),
    # a campaign on a coverage network (two stages of smooth edges), the campaign guide's
    "zones_cover": lambda: azacc.optimise_zones(siberia.scene, siberia.map["region"], 2, biases=kinds,
                                                altitude=9.144, starts=8),
    # the siting guide's call as written: a separation and an allowed polygon
    "guide_sites": lambda: azacc.optimise_sites(new, "E", box, region, aggregate="mean", min_separation=20.0,
                                                allowed=[[0, 0], [300, 0], [300, 500]], starts=8),
    # the campaign guide's second campaign: the worst radar's gain
    "guide_worst": lambda: azacc.optimise_zones(scene, box, 3, biases=kinds, criterion="worst:gain", starts=8),
    "plan_flight": lambda: azacc.plan_flight(scene, [[60.0, 90.0], [120.0, 150.0], [20.0, 120.0]],
                                             250 * 1.852 / 3600, altitude=9.144, base=(0.0, 0.0),
                                             rates=0.2, biases=kinds),
}
"""

RUN = """
import collections, json, sys, time
from jax import monitoring
from jax._src import dispatch  # the events' names (not public API; 0.4.x to 0.10 agree)
{setup}
EVENTS = {{dispatch.JAXPR_TRACE_EVENT: "trace", dispatch.JAXPR_TO_MLIR_MODULE_EVENT: "lower",
          dispatch.BACKEND_COMPILE_EVENT: "compile"}}
spent = collections.Counter()
programs = collections.Counter()
times = collections.Counter()
compiled = []

def listen(event, duration, **kwargs):
    if event in EVENTS:
        spent[EVENTS[event]] += duration
        if EVENTS[event] == "compile":
            compiled.append(duration)
            programs[kwargs.get("fun_name", "?")] += duration
            times[kwargs.get("fun_name", "?")] += 1

monitoring.register_event_duration_secs_listener(listen)
call = CALLS[sys.argv[1]]
t = time.perf_counter(); call(); first = time.perf_counter() - t
count = len(compiled)
t = time.perf_counter(); call(); second = time.perf_counter() - t
print(json.dumps({{"first": first, "second": second, "programs": count, "recompiled": len(compiled) - count,
                  **spent, "costliest": [(n, s, times[n]) for n, s in programs.most_common()]}}))
"""


def run(case: str, tree: str | None) -> dict:
    env = dict(os.environ, JAX_ENABLE_COMPILATION_CACHE="false")
    if tree is not None:
        env["PYTHONPATH"] = os.path.abspath(tree)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as cwd:  # not this checkout: `python -c` imports from its cwd first
        out = subprocess.run(
            [sys.executable, "-c", RUN.format(setup=SETUP), case],
            env=env,
            cwd=cwd,
            capture_output=True,
            text=True,
        )
    if out.returncode != 0:
        raise SystemExit(f"{case} ({tree or 'this checkout'}) failed:\n{out.stderr[-2000:]}")
    result = json.loads(out.stdout.strip().splitlines()[-1])
    result["process"] = time.perf_counter() - start
    return result


COLUMNS = ("first", "second", "programs", "trace", "lower", "compile")


def median(values):
    return float(np.median(values))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--compare", help="another checkout to time beside this one")
    parser.add_argument("--cases", nargs="+", default=CASES, choices=CASES)
    parser.add_argument("--repeats", type=int, default=1, help="processes per case and tree (medians)")
    parser.add_argument("--programs", type=int, default=0, help="list each case's costliest programs")
    args = parser.parse_args()
    trees = [None] if args.compare is None else [args.compare, None]
    names = {None: "this"} if args.compare is None else {args.compare: "compare", None: "this"}
    print(
        f"fresh process each, persistent compilation cache off; seconds, medians of {args.repeats};\n"
        "programs: XLA compilations in the first call; trace/lower/compile: JAX's and XLA's seconds in it"
    )
    header = "".join(f"  {names[t]:>7}: first second programs  trace  lower compile" for t in trees)
    print(f"{'case':<12}{header}")
    for case in args.cases:
        runs = {tree: [] for tree in trees}
        for _ in range(args.repeats):  # alternating the trees, so that both see the same machine
            for tree in trees:
                runs[tree].append(run(case, tree))
        cells = []
        for tree in trees:
            m = {c: median([r.get(c, 0.0) for r in runs[tree]]) for c in COLUMNS}
            cells.append(
                f"  {'':>7}  {m['first']:5.1f} {m['second']:6.2f} {m['programs']:8.0f}"
                f" {m['trace']:6.1f} {m['lower']:6.1f} {m['compile']:7.1f}"
            )
            if any(r["recompiled"] for r in runs[tree]):
                cells[-1] += " (the second call compiled again)"
        print(f"{case:<12}" + "".join(cells), flush=True)
        for tree in trees:
            for name, seconds, times in runs[tree][-1]["costliest"][: args.programs]:
                print(f"    {names[tree]:>7} {seconds:6.2f} s  {times} × {name}", flush=True)


if __name__ == "__main__":
    main()
