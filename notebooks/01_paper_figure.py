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
# # 01 — The paper's Fig. 2: where can four radars' azimuth biases be estimated?
#
# Bedin's Fig. 2 maps the criterion J(x*) = sqrt(tr P_λλ(x*)) for the four radars of the
# Novosibirsk zone, at (0, 0), (1, −2), (225, 33) and (25, 380) km. J is the RMS error of the
# bias estimates obtained from a short straight track segment centred at x*. This notebook
# reproduces the map with azacc and takes it apart into its two ingredients, eq. (8):
#
# P_λλ(x*) = diag(σ_A,k² / n_k) + B K⁻¹ Bᵀ
#
# - the **background floor** diag(σ_A,k²/n_k): each radar's azimuth noise averaged over its n_k
#   plots. No geometry beats it;
# - the **trilateration term** B K⁻¹ Bᵀ: every radar's azimuths are spent on its own bias, so the
#   aircraft's position comes from the ranges alone (information K), and each bias inherits the
#   cross-range part of that position error divided by the range r_k.
#
# The paper does not give the radars' σ's and counts; azacc's built-in scenario assumes realistic
# ones (`azacc.scenarios.novosibirsk` documents them).
#
# We switch on float64: bias variances are around 1e-7 rad² and the map's contrast is a few per
# cent, so we want every digit. (float32 agrees to about 1e-6 here; the tests state the bound.)

# %%
import jax

jax.config.update("jax_enable_x64", True)

import matplotlib.pyplot as plt
import numpy as np

import azacc
from azacc.plotting import plot_map

scene = azacc.scenarios.novosibirsk()
x = np.arange(-100, 301, 1.0)
y = np.arange(-100, 501, 1.0)
grid = azacc.evaluate_grid(scene, x, y)
floor = float(azacc.background(scene))
bx, by, best = grid.best()
print(f"{grid.J.size:,} points; min J = {np.degrees(best) * 60:.3f} arcmin at ({bx:g}, {by:g}) km")
print(f"background floor = {np.degrees(floor) * 60:.3f} arcmin")

# %% [markdown]
# ## The map
# The colour scale runs from the minimum to the 90th percentile: near each radar J grows without
# bound (r_k → 0 in B), and at the radars themselves it is infinite (grey).

# %%
plot_map(grid, unit="arcmin", title="J, Novosibirsk (balanced schedules, eq. 8)")
plt.show()

# %% [markdown]
# ## How far above the floor?
# The paper's colour levels span 11.15 to 11.35: J varies by under 2 % over most of its map,
# because σ_r ≪ r σ_A (range errors of tens of metres against azimuth errors of hundreds of metres
# at 200 km). The same holds here: share of the map within 1, 2 and 5 % of the floor:

# %%
finite = np.isfinite(grid.J)
excess = grid.J[finite] / floor - 1
for level in (0.01, 0.02, 0.05):
    print(f"J within {100 * level:.0f} % of the floor over {100 * np.mean(excess <= level):.1f} % of the map")

# %% [markdown]
# ## The trilateration term alone
# Its share of the variance, (J² − floor²) / J², shows the geometry the floor hides: it is
# smallest where the radars' range directions cross at large angles, and largest close to a
# radar and along the baselines, where the ranges are collinear.

# %%
share = np.where(finite.reshape(grid.J.shape), 1 - floor**2 / grid.J**2, np.nan)
fig2, ax = plt.subplots(figsize=(6.5, 7), layout="constrained")
levels = np.percentile(share[np.isfinite(share)], np.linspace(0, 95, 20))
c = ax.contourf(x, y, 100 * share, levels=100 * levels, extend="max", cmap="magma")
fig2.colorbar(c, ax=ax, label="trilateration share of J², %")
ax.plot(*np.asarray(scene.positions).T, "^", color="cyan", mec="black")
for (px, py), name in zip(np.asarray(scene.positions), scene.names):
    ax.annotate(
        name,
        (px, py),
        xytext=(5, 5),
        textcoords="offset points",
        color="white",
        bbox=dict(boxstyle="round,pad=0.2", fc="black", alpha=0.6, lw=0),
    )
ax.set_aspect("equal")
ax.set_xlabel("x (east), km")
ax.set_ylabel("y (north), km")
plt.show()

# %% [markdown]
# ## Each radar's own bias, J_k
# The same decomposition holds radar by radar. A radar's bias is best estimated far from it (r_k
# large shrinks its row of B) in a zone that the other radars trilaterate well.

# %%
fig3, axes = plt.subplots(2, 2, figsize=(11, 12), layout="constrained")
for ax, name in zip(axes.ravel(), scene.names):
    plot_map(grid, name, unit="arcmin", ax=ax, title=f"J_k, radar {name}")
plt.show()

# %% [markdown]
# ## The closed form is eq. (5) for balanced schedules
# Eq. (8) assumes every radar's mean measurement instant is the same (eq. 7). Periodic radars
# observing the same window satisfy it; then the general eq. (5), with the velocity estimated,
# gives the same covariance.

# %%
times, radar = [], []
for k, (n, period) in enumerate(zip(np.asarray(scene.n).astype(int), [5.0, 5.0, 10.0, 10.0])):
    times.append(150 + period * (np.arange(n) - (n - 1) / 2))
    radar.append(np.full(n, k))
times, radar = np.concatenate(times), np.concatenate(radar)
point = np.array([bx, by])
closed = np.asarray(azacc.bias_covariance(scene, point))
general = np.asarray(azacc.bias_covariance_schedule(scene, point, times, radar))
print("max relative difference:", np.abs(general - closed).max() / np.abs(closed).max())

# %% [markdown]
# ## Gradients come for free
# J is a differentiable function of everything. For example, how J at the best point responds to
# each radar's azimuth noise (per 0.01°):

# %%
grad = jax.grad(lambda s: azacc.J(s, point))(scene)
for name, g in zip(scene.names, np.asarray(grad.sigma_azimuth)):
    print(f"radar {name}: +0.01° of σ_A raises J by {np.degrees(g * np.radians(0.01)) * 60:.4f} arcmin")
