"""Time to site one new radar: optimise_sites against exhaustive search and SciPy.

    python benchmarks/siting.py [--starts 8] [--repeats 5] [--no-pair]

The problem: the paper's four radars plus a fifth, E (σ_r 70 m, σ_A 0.08°, n 30), to be placed
anywhere in the paper's map box x ∈ [−100, 300], y ∈ [−100, 500] km so that the mean J over a
50 × 50-point region of interest, x ∈ [50, 250], y ∈ [100, 400] km, is smallest.

Rows:
- azacc.optimise_sites (BFGS from `--starts` Halton starts under vmap): compile time (first call)
  and time to solution (median of later calls);
- brute force (azacc.site_landscape, jit-compiled) on square candidate grids of growing size; the
  first grid whose best value is within 0.1 % of the optimiser's is "matched accuracy";
- scipy.optimize.minimize (L-BFGS-B with bounds, finite-difference gradients) from the same
  starts, on the closed form vectorised in NumPy: what a user would otherwise write.

The "excess vs best" column is the distance above the optimiser's value, relative to the part
of the objective that siting can change (the objective minus its floor sqrt(Σ σ_A²/n)).

A second table sites two new radars at once (E and F, a 4-D search): exhaustive search costs the
square of the 2-D case.
"""

import argparse
import platform
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np
import scipy.optimize
from _timing import median_time

import azacc
from azacc._design.constraints import halton

BOX = (-100.0, 300.0, -100.0, 500.0)


def problem(new=("E",)):
    base = azacc.scenarios.novosibirsk()
    k = len(new)
    scene = azacc.Scene(
        np.vstack([base.positions, [[150.0, 250.0], [100.0, 200.0]][:k]]),
        np.append(base.sigma_range, [0.07] * k),
        np.append(base.sigma_azimuth, np.radians([0.08] * k)),
        np.append(base.n, [30.0] * k),
        names=[*base.names, *new],
    )
    x, y = np.linspace(50, 250, 50), np.linspace(100, 400, 50)
    region = np.stack(np.meshgrid(x, y), -1).reshape(-1, 2)
    return scene, region


def numpy_mean_j(positions, sigma_range, sigma_azimuth, n, region):
    """Mean J over the region by eq. (8), vectorised over the region with NumPy."""
    x, y = region[:, 0], region[:, 1]
    kxx = np.zeros_like(x)
    kxy, kyy, gxx, gxy, gyy = (np.zeros_like(x) for _ in range(5))
    for k in range(len(positions)):
        dx, dy = x - positions[k, 0], y - positions[k, 1]
        inv = 1 / (dx * dx + dy * dy)
        a, g = n[k] / sigma_range[k] ** 2 * inv, inv * inv
        kxx += a * dx * dx
        kxy += a * dx * dy
        kyy += a * dy * dy
        gxx += g * dx * dx
        gxy += g * dx * dy
        gyy += g * dy * dy
    det = kxx * kyy - kxy * kxy
    return np.mean(np.sqrt(np.sum(sigma_azimuth**2 / n) + (kyy * gyy + 2 * kxy * gxy + kxx * gxx) / det))


def pair_table(starts: int, repeats: int):
    """Two new radars: optimise_sites against exhaustive search over pairs of candidate sites."""
    import jax.numpy as jnp

    scene, region = problem(("E", "F"))
    floor = float(azacc.background(scene))
    azacc.optimise_sites(scene, ["E", "F"], BOX, region, starts=starts, max_steps=150)
    t_opt, result = median_time(
        lambda: azacc.optimise_sites(scene, ["E", "F"], BOX, region, starts=starts, max_steps=150), repeats
    )
    best = result.value

    @jax.jit
    def objective(pair):
        positions = scene.positions.at[4].set(pair[:2]).at[5].set(pair[2:])
        return azacc.region_objective(scene.replace(positions=positions), region)

    rows = [
        (
            f"azacc.optimise_sites, {starts} starts",
            t_opt,
            best,
            f"{int(result.successes.sum())}/{starts} converged",
        )
    ]
    for n in (6, 11, 16):
        xs, ys = np.linspace(BOX[0], BOX[1], n), np.linspace(BOX[2], BOX[3], n)
        cands = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
        pairs = jnp.asarray(
            np.concatenate(np.broadcast_arrays(cands[:, None], cands[None, :]), -1).reshape(-1, 4)
        )

        def brute():
            return float(jnp.min(jax.lax.map(objective, pairs, batch_size=512)))

        brute()
        t, value = median_time(brute, 1)
        rows.append((f"brute force, ({n}×{n})² = {len(pairs):,} pairs", t, value, ""))
    print(f"\n# two new radars, E and F, anywhere in the box; floor {np.degrees(floor) * 60:.5f} arcmin")
    print(f"| {'method':<46} | {'time, s':>8} | {'mean J, arcmin':>14} | {'excess vs best':>14} | note")
    print(f"|{'-' * 48}|{'-' * 10}|{'-' * 16}|{'-' * 16}|------")
    for name, t, value, note in rows:
        excess = (value - best) / (best - floor)
        print(f"| {name:<46} | {t:>8.3g} | {np.degrees(value) * 60:>14.7f} | {excess:>+14.2e} | {note}")
    print(f"Sites found: {np.round(np.asarray(result.scene.positions)[4:], 1).tolist()} km")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--starts", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-pair", action="store_true", help="skip the two-radar table")
    args = parser.parse_args()
    scene, region = problem()
    floor = float(azacc.background(scene))
    rows = []

    start = time.perf_counter()
    first = azacc.optimise_sites(scene, "E", BOX, region, starts=args.starts, max_steps=100)
    compile_s = time.perf_counter() - start
    t_opt, result = median_time(
        lambda: azacc.optimise_sites(scene, "E", BOX, region, starts=args.starts, max_steps=100), args.repeats
    )
    assert np.allclose(first.sites, result.sites)
    best = result.value
    site = np.asarray(result.scene.positions)[4]
    rows.append(
        (
            f"azacc.optimise_sites, {args.starts} starts",
            t_opt,
            best,
            site,
            f"compile + first solve {compile_s:.2f} s; {int(result.successes.sum())}/{args.starts} converged",
        )
    )

    matched = None
    for n in (11, 21, 41, 81, 161, 321, 641):
        xs, ys = np.linspace(BOX[0], BOX[1], n), np.linspace(BOX[2], BOX[3], n)
        azacc.site_landscape(scene, "E", xs, ys, region)  # compile for this size
        t, land = median_time(
            lambda: azacc.site_landscape(scene, "E", xs, ys, region), max(1, args.repeats // 2)
        )
        iy, ix = np.unravel_index(np.argmin(land), land.shape)
        value = float(land[iy, ix])
        tag = ""
        if matched is None and value <= best * (1 + 1e-3):
            matched = (n, t)
            tag = "first grid within 0.1 % of the optimiser"
        rows.append((f"brute force, {n}×{n} candidates", t, value, np.array([xs[ix], ys[iy]]), tag))

    pos = np.asarray(scene.positions)
    sr, sa, nn = (np.asarray(a) for a in (scene.sigma_range, scene.sigma_azimuth, scene.n))

    def scipy_solve():
        starts = np.array(BOX)[[0, 2]] + (np.array(BOX)[[1, 3]] - np.array(BOX)[[0, 2]]) * halton(
            args.starts, 2
        )
        best_run, evals = None, 0
        for x0 in starts:

            def f(site):
                p = pos.copy()
                p[4] = site
                return numpy_mean_j(p, sr, sa, nn, region) / floor

            r = scipy.optimize.minimize(f, x0, method="L-BFGS-B", bounds=[BOX[:2], BOX[2:]])
            evals += r.nfev
            if best_run is None or r.fun < best_run.fun:
                best_run = r
        return best_run, evals

    t_sp, (sp, evals) = median_time(scipy_solve, max(1, args.repeats // 2))
    rows.append(
        (
            f"scipy L-BFGS-B + finite differences, {args.starts} starts",
            t_sp,
            sp.fun * floor,
            sp.x,
            f"{evals} objective evaluations",
        )
    )

    print(
        f"# {platform.machine()}, {jax.device_count()} JAX device(s) ({jax.devices()[0].platform}), jax {jax.__version__}; "
        f"region 50×50 points, one new radar, box {BOX}"
    )
    print(f"# floor sqrt(Σ σ_A²/n) = {np.degrees(floor) * 60:.5f} arcmin")
    print(
        f"| {'method':<46} | {'time, s':>8} | {'mean J, arcmin':>14} | {'excess vs best':>14} | {'site, km':>16} | note"
    )
    print(f"|{'-' * 48}|{'-' * 10}|{'-' * 16}|{'-' * 16}|{'-' * 18}|------")
    for name, t, value, where, note in rows:
        excess = (value - best) / (best - floor)
        print(
            f"| {name:<46} | {t:>8.3g} | {np.degrees(value) * 60:>14.7f} | {excess:>+14.2e} | "
            f"({where[0]:6.1f}, {where[1]:6.1f}) | {note}"
        )
    if matched:
        ratio = matched[1] / t_opt
        verdict = (
            f"the optimiser is {ratio:.1f}× faster"
            if ratio >= 1
            else f"brute force is {1 / ratio:.1f}× faster"
        )
        print(
            f"\nMatched accuracy (0.1 % of the objective): brute force {matched[0]}×{matched[0]} takes "
            f"{matched[1]:.3g} s, optimise_sites {t_opt:.3g} s: {verdict}"
        )
    print(f"SciPy from the same starts: {t_sp:.3g} s, {t_sp / t_opt:.1f}× the optimiser's time")
    if not args.no_pair:
        pair_table(2 * args.starts, max(1, args.repeats // 2))


if __name__ == "__main__":
    main()
