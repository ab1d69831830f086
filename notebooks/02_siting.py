# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 02 — Siting a fifth radar for the Novosibirsk zone
#
# A network planner wants a fifth radar, E, so that the azimuth biases of all five radars are
# estimated as well as possible over a region of interest between the existing four. Every
# quantity in azacc is differentiable in the radar sites, so a quasi-Newton optimiser
# (optimistix's BFGS) can search for the site; many starts run at once under `jax.vmap`, because
# J over a region is not convex in the sites. We check the answer against exhaustive search and
# then ask which *upgrade* of the network would pay off most.
#
# float64 throughout: the objective changes by parts in 10⁴ across the candidate sites, and the
# optimiser's tolerances are relative.

# %%
import jax

jax.config.update("jax_enable_x64", True)

import matplotlib.pyplot as plt
import numpy as np

import azacc
from azacc.plotting import plot_convergence, plot_design

base = azacc.scenarios.novosibirsk()
# E: an en-route SSR like C and D (an assumption, as for the paper's radars).
scene = azacc.Scene(
    np.vstack([base.positions, [[150.0, 250.0]]]),
    np.append(base.sigma_range, 0.070),
    np.append(base.sigma_azimuth, np.radians(0.08)),
    np.append(base.n, 30.0),
    names=[*base.names, "E"],
)
box = (-100.0, 300.0, -100.0, 500.0)  # where E may stand: the paper's map
region_box = (50.0, 250.0, 100.0, 400.0)  # where the traffic is
x, y = np.linspace(50, 250, 50), np.linspace(100, 400, 50)
region = np.stack(np.meshgrid(x, y), -1).reshape(-1, 2)

result = azacc.optimise_sites(scene, "E", box, region, starts=16)
site = np.asarray(result.scene.positions)[4]
print(
    f"E goes to ({site[0]:.1f}, {site[1]:.1f}) km; mean J {np.degrees(result.initial_value) * 60:.4f} -> "
    f"{np.degrees(result.value) * 60:.4f} arcmin; {int(result.successes.sum())}/16 starts converged "
    f"in {result.seconds:.2f} s (compilation included)"
)

# %% [markdown]
# ## Against exhaustive search
# `site_landscape` evaluates the objective with E at every node of a grid: what the optimiser
# avoids. Its minimum on a 2.5 km grid should match the optimiser's to a fraction of a per cent.

# %%
cx, cy = np.linspace(*box[:2], 161), np.linspace(*box[2:], 241)
landscape = azacc.site_landscape(scene, "E", cx, cy, region)
iy, ix = np.unravel_index(np.argmin(landscape), landscape.shape)
print(
    f"brute force: ({cx[ix]:.1f}, {cy[iy]:.1f}) km, {np.degrees(landscape.min()) * 60:.6f} arcmin; "
    f"optimiser {np.degrees(result.value) * 60:.6f} arcmin "
    f"({100 * (result.value / landscape.min() - 1):+.4f} %)"
)

grid = azacc.GridMap(cx, cy, landscape, None, result.scene.names, np.asarray(result.scene.positions))
plot_design(
    grid,
    unit="arcmin",
    label="mean J over the region vs site of E",
    title="Where to put E",
    old_sites=np.asarray(scene.positions)[4:],
    new_sites=site[None],
    region_box=region_box,
    bounds=box,
)
plt.show()

# %% [markdown]
# The best site is on the edge of the allowed box, far west of the region. The landscape tells
# why: placing E *inside* the region is the worst choice, because every bias, E's own included,
# is poorly estimated close to a radar (b_k = e_2k / r_k grows as r_k → 0), and the region is
# averaged over. From far away E still adds range directions that cross those of A–D.
#
# Several starts end in local minima (the landscape is rippled near the region), which is why the
# optimiser runs many:

# %%
plot_convergence(result.history, label="mean J", best=result.best_start)
plt.show()

# %% [markdown]
# ## Constraints: land, and distance from the other radars
# Suppose E must stand east of x = 100 km (say, on land) and at least 30 km from every other
# radar. Sites then move onto the polygon's edge, and the objective pays for it.

# %%
land = np.array([[100.0, -100.0], [300.0, -100.0], [300.0, 500.0], [100.0, 500.0]])
constrained = azacc.optimise_sites(scene, "E", box, region, allowed=land, min_separation=30.0, starts=16)
s2 = np.asarray(constrained.scene.positions)[4]
print(
    f"constrained: E at ({s2[0]:.1f}, {s2[1]:.1f}) km, mean J {np.degrees(constrained.value) * 60:.4f} arcmin "
    f"({100 * (constrained.value / result.value - 1):+.2f} % against the free optimum)"
)

# %% [markdown]
# ## Which upgrade pays off most?
# The gradient of the mean J with respect to every radar's σ's, n and site, and the exact effect
# of halving a noise or doubling a count, radar by radar:

# %%
print(azacc.sensitivities(result.scene, region).table("arcmin"))
