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
# # 03 — Do real estimators reach J? And estimating biases from plots
#
# J is a covariance formula: it is only worth trusting if an estimator fed with plots achieves it.
# Here we simulate the radars' plots with the nonlinear polar measurement equation (1) —
# rotating radars, random range and azimuth errors, true biases — estimate the biases over many
# trials, and compare the RMSE with J, zone by zone. Then we estimate the biases of a simulated
# traffic sample, as a surveillance engineer would from recorded plots.
#
# float64 throughout: the estimators solve for biases of 1e-3 rad beside positions of 1e2 km.

# %%
import jax

jax.config.update("jax_enable_x64", True)

import matplotlib.pyplot as plt
import numpy as np

import azacc
from azacc.plotting import plot_map

scene = azacc.scenarios.novosibirsk()
# Terminal radars A, B scan every 5 s, en-route C, D every 10 s, with staggered phases.
sensors = azacc.Sensors.make(scene, scan_period=[5, 5, 10, 10], phase=[0, 1.25, 2.5, 3.75])
key = jax.random.key(2026)

# %% [markdown]
# ## RMSE / J across the map
# At each zone a 60 s straight segment at 250 m/s; 500 trials per zone (the benchmark
# `benchmarks/validation.py` runs 2000). The estimator is the GLS of eq. (5), linearised at the
# zone, so the prediction is J for the simulated instants.

# %%
gx, gy = np.linspace(-50, 250, 5), np.linspace(-50, 450, 7)
zones = np.stack(np.meshgrid(gx, gy), -1).reshape(-1, 2)
v = azacc.validate(scene, zones, key=key, trials=500, sensors=sensors)
print(
    f"RMSE / J over {len(zones)} zones: {v.ratio.min():.3f} .. {v.ratio.max():.3f} "
    f"(statistical standard error about {np.median(v.ratio_se):.3f})"
)

fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 7), layout="constrained")
grid = azacc.evaluate_grid(scene, np.arange(-100, 301, 2.0), np.arange(-100, 501, 2.0))
plot_map(grid, unit="arcmin", ax=a1, title="J for balanced schedules (n from the paper's window)")
sc = a2.scatter(
    zones[:, 0], zones[:, 1], c=v.ratio, cmap="coolwarm", vmin=0.9, vmax=1.1, s=260, edgecolor="k"
)
fig.colorbar(sc, ax=a2, label="Monte Carlo RMSE / J", shrink=0.85)
a2.plot(*np.asarray(scene.positions).T, "^", color="red", mec="black", ms=9)
a2.set_xlim(-100, 300)
a2.set_ylim(-100, 500)
a2.set_aspect("equal")
a2.set_title("RMSE / J, 60 s segments")
plt.show()

# %% [markdown]
# The ratio stays within a few per cent of 1 everywhere on this grid: where the small-region
# condition holds (ε, δ < 0.05) it is 1 within the statistics, and it holds up well beyond.
#
# ## Where the model departs
# The small-region model freezes every radar's geometry at the zone centre and assumes a straight
# segment. It breaks down close to a radar (the direction to it swings during the segment), on
# long segments, and on turns. The nonlinear track estimator, which uses the exact geometry of
# every plot, is shown beside the frozen-geometry GLS:

# %%
cases = {
    "near radar C (9 km)": dict(zones=[[220.0, 40.0]]),
    "1800 s segment": dict(zones=[[150.0, 250.0]], duration=1800.0),
    "90° turn midway": dict(zones=[[150.0, 250.0]], turn_deg=90.0),
}
print(f"{'case':<22} {'ε':>6} {'δ':>6} {'GLS (5)':>8} {'track LM':>9}")
for name, kw in cases.items():
    seg = azacc.validate(scene, key=key, trials=500, sensors=sensors, **kw)
    trk = azacc.validate(scene, key=key, trials=500, sensors=sensors, estimator="track", **kw)
    print(f"{name:<22} {seg.epsilon[0]:>6.2f} {seg.delta[0]:>6.2f} {seg.ratio[0]:>8.3f} {trk.ratio[0]:>9.3f}")

# %% [markdown]
# Near a radar, the frozen-geometry estimator does *worse* than J says and the nonlinear one
# *better*: J itself is the linearised answer and no longer describes either. Long straight
# segments cost the frozen GLS a few per cent; a turn, which neither estimator models here, costs
# both.
#
# ## A worked estimation from traffic
# Ten aircraft on straight tracks for 10 minutes, 90 % detection, 0.5 % gross outliers. The track
# estimator fits every aircraft's start and velocity and the four biases together, gating the
# outliers.

# %%
k_tracks, k_sim = jax.random.split(key)
u = np.asarray(jax.random.uniform(k_tracks, (10, 3)))
tracks = [
    azacc.Track.straight(
        [50 + 200 * a, 100 + 300 * b], 0.23 * np.array([np.sin(6.283 * h), np.cos(6.283 * h)]), 600.0
    )
    for a, b, h in u
]
true_biases = np.radians([0.10, -0.06, 0.04, 0.15])
sensors_traffic = azacc.Sensors.make(
    scene, scan_period=[5, 5, 10, 10], phase=[0, 1.25, 2.5, 3.75], p_detect=0.9
)
plots, truth = azacc.simulate(k_sim, scene, tracks, true_biases, sensors_traffic, outlier_probability=0.005)
est = azacc.estimate_biases(plots, scene)

print(
    f"{len(plots)} plots, {truth.outlier.sum()} gross outliers, {est.outliers.size} rejected; "
    f"χ²/dof = {est.chi2 / est.dof:.3f}, converged: {est.converged}"
)
print(f"{'radar':<6} {'true, deg':>10} {'estimate, deg':>14} {'± 1σ':>8} {'error / σ':>10}")
for k, name in enumerate(scene.names):
    b, s = np.degrees(est.biases[k]), np.degrees(est.std[k])
    print(
        f"{name:<6} {np.degrees(true_biases[k]):>+10.4f} {b:>+14.4f} {s:>8.4f} {(est.biases[k] - true_biases[k]) / est.std[k]:>+10.2f}"
    )

# %%
fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 5), layout="constrained")
marks = plots.marks(scene.positions)
kept = np.ones(len(plots), bool)
kept[est.outliers] = False
a1.plot(*marks[kept].T, ".", ms=1, color="0.4", label="plots")
a1.plot(*marks[~kept].T, "x", color="red", label="rejected outliers")
a1.plot(*np.asarray(scene.positions).T, "^", color="C0", ms=9, label="radars")
a1.set_aspect("equal")
a1.legend()
a1.set_title("Simulated plots")
a2.hist(est.residuals[kept].ravel(), bins=80, density=True, alpha=0.7, label="normalised residuals")
xs = np.linspace(-4, 4, 200)
a2.plot(xs, np.exp(-(xs**2) / 2) / np.sqrt(2 * np.pi), "k", label="N(0, 1)")
a2.legend()
a2.set_title("Residuals of the plots kept")
plt.show()
