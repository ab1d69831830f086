"""Gradients of region objectives at the forward's cost: the closed form's hand-derived adjoint.

    python benchmarks/gradients.py            # --repeats 15 [--map-points 1000000] [--no-map] [--no-siting]

First the national siting case end to end (`optimise_sites`, two sites among 50 radars, 8 starts;
its first call includes compilation). Then each row times the mean of J over a region (`trace_flat`, eq. (8)) and its gradient with respect
to the movable radars' positions (or every field of the Scene), by plain autodiff ("before",
`custom=False`) and by the custom VJP ("after"), alternating the four calls in one run and
taking medians, after checking that both paths give the same values and gradients. A second
table times the region objective as `optimise_sites` evaluates it (the region in tiles that keep
only the radars in reach, the reverse pass over the moving radars only) against every radar at
every point; a third compares a J map with a J-and-every-J_k map. Typical output and the machine:
benchmarks/README.md, "gradients.py".
"""

import argparse
import statistics
import time

import jax

jax.config.update("jax_enable_x64", True)  # the library's reference precision

import jax.numpy as jnp
import numpy as np
from siting import problem

import azacc
from azacc._engine.covariance import trace_flat
from azacc._engine.coverage import Coverage


def national(coverage: bool, m: int = 50, seed: int = 0):
    """M radars, one per 150 × 150 km, 250 km coverage (or none); a 120 × 120-point region over
    the middle of the network; the first two radars are the movable sites."""
    rng = np.random.default_rng(seed)
    side = np.sqrt(m) * 150.0
    scene = azacc.Scene(
        positions=rng.uniform(0, side, (m, 2)),
        sigma_range=rng.uniform(0.03, 0.15, m),
        sigma_azimuth=np.radians(rng.uniform(0.03, 0.2, m)),
        n=rng.integers(10, 61, m).astype(float),
        max_range=np.full(m, 250.0) if coverage else None,
    )
    axis = np.linspace(0.2 * side, 0.8 * side, 120)
    region = np.stack(np.meshgrid(axis, axis), -1).reshape(-1, 2)
    return scene, region


def cases():
    """(label, scene, region, cover, movable radars or None for every Scene field)."""
    novosibirsk, region = problem(("E",))
    covered, big = national(True)
    open_, _ = national(False)
    cover = Coverage(None, 0.0)
    return [
        ("Novosibirsk + E, 50×50 region, one site", novosibirsk, region, None, [4]),
        ("50 radars, 250 km coverage, 120×120, two sites", covered, big, cover, [0, 1]),
        ("50 radars, no coverage, 120×120, two sites", open_, big, None, [0, 1]),
        ("50 radars, 250 km coverage, 120×120, every field", covered, big, cover, None),
        # The optimisers' smooth edges (2 km): the adjoint's slopes of ln v.
        ("50 radars, 250 km smooth coverage, 120×120, two sites", covered, big, Coverage(None, 2.0), [0, 1]),
    ]


def objective(scene, region, cover, movable, custom: bool):
    """(f(params), params): mean J (over the radars in view) as a function of the parameters."""
    x, y = jnp.asarray(region[:, 0]), jnp.asarray(region[:, 1])

    def mean_j(s):
        return jnp.mean(jnp.sqrt(trace_flat(s, x, y, cover, in_view=True, custom=custom)))

    if movable is None:
        return mean_j, scene
    index = jnp.asarray(movable)

    def of_sites(sites):
        return mean_j(scene.replace(positions=scene.positions.at[index].set(sites)))

    return of_sites, scene.positions[index]


def gradient_table(repeats: int):
    print("| case | before: forward ms | gradient ms | ratio | after: forward ms | gradient ms | ratio |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for label, scene, region, cover, movable in cases():
        calls = {}
        for custom in (False, True):
            f, params = objective(scene, region, cover, movable, custom)
            fwd, grad = jax.jit(f), jax.jit(jax.grad(f))
            calls[custom] = (fwd, grad, params)
        (f0, g0, p), (f1, g1, _) = calls[False], calls[True]
        np.testing.assert_allclose(f1(p), f0(p), rtol=1e-12)
        for a, b in zip(jax.tree.leaves(g1(p)), jax.tree.leaves(g0(p))):
            scale = float(jnp.max(jnp.abs(b)))
            np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-10 * scale)
        times = {key: [] for key in ("f0", "g0", "f1", "g1")}
        for _ in range(repeats):  # alternate, so that the machine's load falls on all four alike
            for key, fn in (("f0", f0), ("g0", g0), ("f1", f1), ("g1", g1)):
                start = time.perf_counter()
                jax.block_until_ready(fn(p))
                times[key].append(time.perf_counter() - start)
        med = {key: statistics.median(v) * 1e3 for key, v in times.items()}
        print(
            f"| {label} | {med['f0']:.2f} | {med['g0']:.2f} | {med['g0'] / med['f0']:.1f}× "
            f"| {med['f1']:.2f} | {med['g1']:.2f} | {med['g1'] / med['f1']:.1f}× |"
        )


def map_table(points: int, repeats: int):
    scene = azacc.scenarios.novosibirsk()
    covered, _ = national(True)
    side = round(np.sqrt(points))
    print(f"\n| map, {side}×{side} points | J only ms | J and all J_k ms | ratio |")
    print("|---|---:|---:|---:|")
    for label, s, lo, hi in (
        ("Novosibirsk, M = 4", scene, -300.0, 300.0),
        ("50 radars, 250 km coverage (culled tiles)", covered, 0.0, 1060.0),
    ):
        axis = np.linspace(lo, hi, side)
        kw = dict(in_view=True) if s.coverage else {}
        for per_radar in (False, True):  # compile
            azacc.evaluate_grid(s, axis, axis, per_radar=per_radar, **kw)
        times = {False: [], True: []}
        for _ in range(repeats):
            for per_radar in (False, True):
                start = time.perf_counter()
                azacc.evaluate_grid(s, axis, axis, per_radar=per_radar, **kw)
                times[per_radar].append(time.perf_counter() - start)
        tj, tk = (statistics.median(times[b]) * 1e3 for b in (False, True))
        print(f"| {label} | {tj:.1f} | {tk:.1f} | {tk / tj:.2f}× |")


def sites_table(repeats: int):
    """The region objective as `optimise_sites` evaluates it (tiles that keep only the radars in
    reach, and a reverse pass over the moving radars alone) against the whole scene at every point
    (the custom adjoint over every radar): mean J over the radars in view, two sites."""
    from azacc._maps.culling import region_tiles, tiled_criterion

    scene, region = national(True)
    cover = Coverage(None, 2.0)  # optimise_sites' smooth edges (DEFAULT_TRANSITION_KM)
    idx = jnp.asarray([0, 1])
    x, y = jnp.asarray(region[:, 0]), jnp.asarray(region[:, 1])
    tiles = region_tiles(scene, region, None, cover, [0, 1])

    def place(sites):
        return scene.replace(positions=scene.positions.at[idx].set(sites))

    def whole(sites):
        return jnp.mean(jnp.sqrt(trace_flat(place(sites), x, y, cover, in_view=True)))

    def tiled(sites):
        values = tiled_criterion(place(sites), tiles, None, cover, True, moving=2)
        return jnp.sum(values * tiles.weights) / jnp.sum(tiles.weights)

    p = scene.positions[idx]
    calls = {name: (jax.jit(f), jax.jit(jax.grad(f))) for name, f in (("whole", whole), ("tiled", tiled))}
    np.testing.assert_allclose(calls["tiled"][0](p), calls["whole"][0](p), rtol=1e-12)
    np.testing.assert_allclose(calls["tiled"][1](p), calls["whole"][1](p), rtol=1e-8)
    times = {(name, kind): [] for name in calls for kind in (0, 1)}
    for _ in range(repeats):
        for name, fns in calls.items():
            for kind in (0, 1):
                start = time.perf_counter()
                jax.block_until_ready(fns[kind](p))
                times[name, kind].append(time.perf_counter() - start)
    med = {key: statistics.median(v) * 1e3 for key, v in times.items()}
    print(
        f"\n| sites objective, 50 radars, 120×120 ({tiles.points.shape[0]} tiles of ≤ {tiles.radars} radars) "
        "| forward ms | gradient ms | gradient / forward | gradient / whole forward |"
    )
    print("|---|---:|---:|---:|---:|")
    for name, label in (("whole", "every radar at every point"), ("tiled", "tiles + moving radars' sweep")):
        f, g = med[name, 0], med[name, 1]
        print(f"| {label} | {f:.2f} | {g:.2f} | {g / f:.1f}× | {g / med['whole', 0]:.1f}× |")


def national_siting():
    """optimise_sites end to end: two sites among 50 radars, 8 starts, J over the radars in view."""
    scene, region = national(True)
    side = np.sqrt(50) * 150
    box = (0.2 * side, 0.8 * side, 0.2 * side, 0.8 * side)
    print("\n| national siting, 2 sites, 8 starts | seconds | steps (max) | mean J, arcmin |")
    print("|---|---:|---:|---:|")
    for label in ("first call (compiles)", "second call"):
        start = time.perf_counter()
        result = azacc.optimise_sites(scene, [0, 1], box, region, starts=8, in_view=True)
        seconds = time.perf_counter() - start
        value = np.degrees(result.value) * 60
        print(f"| {label} | {seconds:.1f} | {int(np.max(result.steps))} | {value:.5f} |")
    print()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--map-points", type=int, default=1_000_000)
    parser.add_argument("--no-map", action="store_true")
    parser.add_argument("--no-siting", action="store_true", help="skip the end-to-end optimise_sites case")
    args = parser.parse_args()
    print(f"jax {jax.__version__}, {jax.devices()[0].platform}, float64, medians of {args.repeats}\n")
    if not args.no_siting:
        national_siting()  # first: its first call is the one that compiles
    gradient_table(args.repeats)
    sites_table(args.repeats)
    if not args.no_map:
        map_table(args.map_points, max(3, args.repeats // 3))


if __name__ == "__main__":
    main()
