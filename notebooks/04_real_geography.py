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
# # 04 — Real geography: WGS84 sites, coverage at two flight levels, real scan schedules
#
# The paper's model lives on a plane with radars that see everywhere and a balanced schedule
# (eq. 7). A real network has sites in latitude/longitude, radars that see only so far (their
# instrumented range, a blind zone overhead, and the radar horizon, which depends on the
# aircraft's altitude), and radars that rotate at different rates and phases. This notebook maps
# the illustrative West Siberia network (`azacc scenarios`) with all of that, and measures when
# the balance assumption (7) behind the fast closed form (8) is safe.

# %%
import jax

jax.config.update("jax_enable_x64", True)

import matplotlib.pyplot as plt
import numpy as np

import azacc
from azacc.plotting import plot_difference, plot_map

scenario = azacc.scenarios.builtin("west_siberia")
scene, plane = scenario.scene, scenario.plane
print(scenario.description)
print(f"tangent point {plane.lat_deg}°N {plane.lon_deg}°E")
for name, (x, y), h, rmax in zip(
    scene.names, np.asarray(scene.positions), np.asarray(scene.height), np.asarray(scene.max_range)
):
    lat, lon = plane.to_geodetic(np.array([x, y]))
    print(
        f"  {name}: {float(lat):.2f}°N {float(lon):.2f}°E -> ({x:7.1f}, {y:7.1f}) km, antenna {1000 * h:.0f} m, "
        f"range {rmax:.0f} km, n = {float(scene.n[scene.index(name)]):.0f}"
    )

# %% [markdown]
# ## Coverage at two flight levels
#
# The radar horizon d = √(2kRh_radar) + √(2kRh_target) (k = 4/3) shrinks fast with the aircraft's
# altitude: for a 25 m antenna it is about 250 km at FL100 (3 km) and 415 km at FL300 (9 km).
# Over *all* radars J is +inf wherever one of them cannot see (its bias is not estimated): at
# these flight levels no point of the map is seen by all five. These maps show the one-zone view,
# J over the radars that see each point (`in_view=True`, `azacc map --criterion J_view`); where
# fewer than two see, there is no estimate (hatched). A network that no zone serves needs several
# zones: notebook 06.

# %%
x = np.arange(-250, 350.1, 4.0)
y = np.arange(-250, 450.1, 4.0)
fl_km = {100: 100 * 100 * 0.3048 / 1000, 300: 300 * 100 * 0.3048 / 1000}
grids = {fl: azacc.evaluate_grid(scene, x, y, altitude=alt, in_view=True) for fl, alt in fl_km.items()}
for fl, alt in fl_km.items():
    horizon = np.asarray(azacc.horizon_range(scene, alt))
    g = grids[fl]
    print(
        f"FL{fl}: horizon {horizon.min():.0f}–{horizon.max():.0f} km; seen by ≥ 2 radars over "
        f"{100 * np.mean(g.visible >= 2):.1f} % of the map; median J there "
        f"{np.degrees(np.median(g.J[g.visible >= 2])):.4f}°"
    )

fig, axes = plt.subplots(1, 2, figsize=(14, 7.5), layout="constrained")
for ax, (fl, g) in zip(axes, grids.items()):
    plot_map(g, unit="deg", title=f"J over the radars in view, FL{fl}", plane=plane, ax=ax)
plt.show()

# %% [markdown]
# ## The real scan schedule against the balanced closed form
#
# Each radar sees the aircraft when its beam passes the aircraft's azimuth: at
# t = φ_k + T_k (j + a_k/2π). With different periods T_k and phases φ_k the radars' mean
# instants differ (by up to a period, depending on where the aircraft is), so the balance
# condition (7) holds only approximately. `evaluate_grid(..., scans=...)` evaluates the general
# eq. (5) for those actual instants (`azacc map --schedule exact`).

# %%
scans = scenario.scans
print("scan periods", scans.scan_period, "s, phases", scans.phase, "s, window", scans.window, "s")
exact = azacc.evaluate_grid(scene, x, y, altitude=fl_km[300], scans=scans, in_view=True)
closed = grids[300]
both = np.isfinite(exact.J) & np.isfinite(closed.J)
diff = np.abs(exact.J[both] / closed.J[both] - 1)
print(
    f"FL300, {scans.window:g} s window: |exact/closed − 1| median {100 * np.median(diff):.3f} %, "
    f"99th percentile {100 * np.percentile(diff, 99):.3f} %, max {100 * diff.max():.3f} %"
)
plot_difference(exact, closed, title="J at FL300: real schedule (5) against balanced (8)")
plt.show()

# %% [markdown]
# The difference jumps across the line due north of each radar (there the aircraft's azimuth
# passes from 360° to 0°, and the instant the beam reaches it within a scan moves by a whole
# period) and is largest where the estimate rests on few radars of different periods. How it
# scales with the window: the offsets of the mean instants are at most one scan period, so the
# error of (7) falls like (T / window)².

# %%
pts = np.stack(np.meshgrid(np.linspace(-150, 250, 21), np.linspace(-150, 350, 26)), -1).reshape(-1, 2)
plain = scene.replace(
    max_range=np.full(5, np.inf), min_range=np.zeros(5)
)  # all radars, for a clean comparison
period = np.asarray(scans.scan_period)
rows = []
for window in (60.0, 120.0, 300.0, 600.0, 1800.0):
    real = np.diagonal(azacc.bias_covariance_scans(plain, pts, period, window, phase=scans.phase), 0, -2, -1)
    balanced = np.diagonal(azacc.bias_covariance(plain.replace(n=np.floor(window / period)), pts), 0, -2, -1)
    j_real, j_bal = np.sqrt(real.sum(-1)), np.sqrt(balanced.sum(-1))
    ok = np.isfinite(j_real) & np.isfinite(j_bal)
    rows.append((window, np.max(np.abs(j_real[ok] / j_bal[ok] - 1))))
print(f"{'window, s':>10} {'max |J_exact/J_closed − 1|':>28}")
for window, d in rows:
    print(f"{window:>10g} {100 * d:>27.3f} %")

# %% [markdown]
# **When is (7) safe?** For the usual windows of a few minutes, with scan periods of 5–10 s, the
# closed form is within a fraction of a per cent of the real schedule everywhere, and within a few
# hundredths of a per cent over most of the map: far below the uncertainty of the σ's themselves.
# Windows under a minute (a handful of scans of the slow radars) are where the exact schedule
# matters.
#
# ## Slant range
#
# Radars measure slant range. On the plane the estimators need ground range; with the plots'
# altitude (the CSV's `altitude_m` column, or `azacc estimate --flight-level`) the conversion
# uses the Earth's curvature. How large is the correction an estimator would otherwise miss?

# %%
ground = np.array([5.0, 20.0, 50.0, 100.0, 200.0, 400.0])
for fl, alt in fl_km.items():
    slant = np.asarray(azacc.slant_range(ground, 0.025, alt))
    print(
        f"FL{fl}: slant − ground at "
        + ", ".join(f"{g:g} km: {1000 * (s - g):.0f} m" for g, s in zip(ground, slant))
    )

# %% [markdown]
# Hundreds of metres to kilometres: many times the range noise (45–120 m). Ignored, it bends every
# track and the estimator's outlier gate throws away good plots (see `tests/test_earth.py`).
#
# ## The optimiser on the geodetic scenario, with coverage
#
# Where should a calibration flight at FL300 go to estimate KEM's bias best? The optimiser uses a
# smooth visibility edge (`transition` km) so that its gradients exist.

# %%
zone = azacc.optimise_zone(scene, (-250, 350, -250, 450), radar="KEM", altitude=fl_km[300], transition=2.0)
lat, lon = plane.to_geodetic(zone.point)
print(
    f"best zone for KEM at FL300: ({zone.point[0]:.1f}, {zone.point[1]:.1f}) km = "
    f"{float(lat):.3f}°N {float(lon):.3f}°E, J_k = {np.degrees(zone.value):.4f}°"
)
kem = azacc.evaluate_grid(scene, x, y, altitude=fl_km[300])
finite = np.isfinite(kem.J_k[..., scene.index("KEM")])
print(
    f"grid minimum of J_k(KEM): {np.degrees(kem.J_k[..., scene.index('KEM')][finite].min()):.4f}° (4 km grid)"
)
