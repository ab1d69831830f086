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
# # 05 — Registration: range offsets, range gains and time offsets besides the azimuth biases
#
# The paper estimates one systematic error per radar, its azimuth bias Δ_k. Real radars also
# carry a range offset b_k, a range gain g_k (range reported as (1 + g_k) r) and a time-stamp
# offset τ_k. Each moves radar k's plots at a zone in its own way:
#
# | kind      | unit here (library) | plot shift at the zone | shown in |
# |-----------|---------------------|------------------------|----------|
# | azimuth   | rad                 | r_k Δ_k e_2k (across)  | deg      |
# | range     | km                  | b_k e_1k (along range) | m        |
# | gain      | 1                   | g_k r_k e_1k           | ppm      |
# | time      | s                   | −τ_k v (along track)   | ms       |
#
# More unknowns from the same plots raise two questions a surveillance engineer must answer
# before trusting a registration: **can** the biases be told apart at all (identifiability), and
# **how well** (the covariance of the estimates). This notebook takes them in turn for the
# paper's four Novosibirsk radars: which kinds one zone identifies and what cures the others
# (pooling zones, an ADS-B reference), maps of the range and gain accuracy, how far apart in range
# zones must be for a gain, what an ADS-B reference buys, and finally a registration from
# simulated traffic.
#
# We switch on float64: the estimates mix gains of 1e-4 with positions of 1e2 km and azimuths of
# 1e-3 rad, and the identifiability test looks at the smallest eigenvalues of the information,
# which single precision would drown in rounding.

# %%
import jax

jax.config.update("jax_enable_x64", True)

import matplotlib.pyplot as plt
import numpy as np

import azacc
from azacc.plotting import plot_map

scene = azacc.scenarios.novosibirsk()
names = scene.names
positions = np.asarray(scene.positions)
sigma_range = np.asarray(scene.sigma_range)  # km
n_plots = np.asarray(scene.n)
KINDS = azacc.KINDS


def show(kind, value):
    """A library value of `kind` in its display unit (deg, m, ppm, ms)."""
    return KINDS[kind].to_display(np.asarray(value))


def sigmas(cov, kinds):
    """{kind: (M,) standard deviations, library units} from a kind-major covariance."""
    sd = np.sqrt(np.diag(np.asarray(cov)))
    m = scene.num_radars
    return {k: sd[j * m : (j + 1) * m] for j, k in enumerate(kinds)}


# An ADS-B reference: 30 m (1σ per axis), 60 reports over the 5-minute window of each zone.
ADSB = azacc.Reference(sigma_position=0.03, n=60)
SPEED = 0.23  # km/s


def velocity(heading_deg):
    """An aircraft's velocity, km/s, on a heading (degrees clockwise from north)."""
    h = np.radians(heading_deg)
    return SPEED * np.array([np.sin(h), np.cos(h)])


one_zone = np.array([150.0, 250.0])
three_zones = np.array([[60.0, 120.0], [200.0, 260.0], [80.0, 420.0]])
v_one = velocity(90)
v_three = np.stack([velocity(h) for h in (90, 210, 330)])
for name, (x, y), s_r, n in zip(names, positions, sigma_range, n_plots):
    r = np.hypot(*(three_zones - (x, y)).T)
    print(
        f"radar {name} at ({x:5.0f}, {y:5.0f}) km, σ_r = {1e3 * s_r:3.0f} m, n = {n:2.0f}; "
        f"ranges to the three zones {', '.join(f'{v:.0f}' for v in r)} km"
    )

# %% [markdown]
# ## 1. Which kinds can be told apart, and from what
#
# A zone is a short straight track segment whose position the estimator does not know: whatever
# moves *every* radar's plots by one common vector looks exactly like the aircraft being
# elsewhere, and is invisible. Counting helps: at one zone each radar measures two coordinates,
# and the unknown track position takes two, so one zone yields 2M − 2 = 6 constraints on the
# biases of our four radars, or 2M = 8 with a reference sensor that knows the position.
#
# The table tries seven sets of kinds on one zone at (150, 250) km, on three zones flown on three
# headings, each with and without the ADS-B reference:

# %%
sets = [
    ("azimuth",),
    ("azimuth", "range"),
    ("azimuth", "gain"),
    ("range", "gain"),
    ("azimuth", "range", "gain"),
    ("azimuth", "time"),
    ("azimuth", "range", "gain", "time"),
]
cases = {
    "1 zone": (one_zone, v_one, None),
    "1 zone + ADS-B": (one_zone, v_one, ADSB),
    "3 zones": (three_zones, v_three, None),
    "3 zones + ADS-B": (three_zones, v_three, ADSB),
}
reports = {}
print(f"{'kinds':<28}" + "".join(f"{case:>17}" for case in cases))
for kinds in sets:
    row = []
    for case, (zones, v, ref) in cases.items():
        reports[kinds, case] = azacc.identifiability(scene, zones, kinds, velocity=v, reference=ref)
        row.append("yes" if reports[kinds, case].identifiable else "—")
    print(f"{'+'.join(kinds):<28}" + "".join(f"{r:>17}" for r in row))

# %% [markdown]
# The reports say why, in words. From one zone the azimuth biases alone are fine (the paper's
# case): a common shift would have to be across range for every radar at once, impossible with
# radars in different directions.

# %%
print(reports[("azimuth",), "1 zone"])

# %% [markdown]
# Azimuth plus range is not: each radar can now move its plots along range (b_k) *and* across it
# (Δ_k), so every radar can produce the same shift, which the track's position absorbs — a common
# translation, two directions of it. A gain at one zone is a range offset g_k r_k in disguise and
# fails the same way.

# %%
print(reports[("azimuth", "range"), "1 zone"])

# %% [markdown]
# Range offset and gain together can never come from one zone, whatever else is known: at one
# range r_k the plot moves by (b_k + g_k r_k) e_1k, and only the sum is seen. ADS-B does not help;
# only a second zone at another range from the radar does.

# %%
print(reports[("range", "gain"), "1 zone + ADS-B"])

# %% [markdown]
# A time offset moves a plot along the aircraft's track by −τ_k v. Pooling zones flown on
# different headings separates the radars' offsets from one another, but not their common part:
# if every radar stamps τ late, every track simply looks τ late, and no number of zones reveals it.
# It takes a sensor with its own clock — ADS-B, whose reports carry GNSS time.

# %%
print(reports[("azimuth", "time"), "3 zones"])

# %% [markdown]
# The cures, then: **pooling zones** seen from different directions removes the common
# translation and, at different ranges, separates range offsets from gains; **a reference
# sensor** fixes the track's position and time outright. With both, all four kinds are
# identifiable from three zones.
#
# ## 2. Maps: where is a range offset or a gain best estimated?
#
# With the ADS-B reference one zone suffices for azimuth+range or azimuth+gain, so the paper's
# map of J generalises: J of the range offset (RMS over the radars, m) when azimuth and range
# biases are estimated together, and J of the gain (ppm) with azimuth and gain, beside the
# paper's azimuth-only map (no reference). A 4 km grid is plenty for maps this smooth.

# %%
x = np.arange(-100, 301, 4.0)
y = np.arange(-100, 501, 4.0)
grid_az = azacc.evaluate_grid(scene, x, y)
grid_range = azacc.evaluate_grid(scene, x, y, biases=("azimuth", "range"), kind="range", reference=ADSB)
grid_gain = azacc.evaluate_grid(scene, x, y, biases=("azimuth", "gain"), kind="gain", reference=ADSB)

fig, axes = plt.subplots(1, 3, figsize=(18, 7.5), layout="constrained")
plot_map(grid_az, unit="arcmin", ax=axes[0], title="J (azimuth), azimuth alone, no reference")
plot_map(grid_range, ax=axes[1], title="J (range), azimuth + range, ADS-B: flat")
flat = float(np.nanmin(np.where(np.isfinite(grid_range.J), grid_range.J, np.nan)))
fig.axes[-1].set_yticks([show("range", flat)], [f"{show('range', flat):.1f}"])  # one value: one tick
plot_map(grid_gain, ax=axes[2], title="J (gain), azimuth + gain, ADS-B")
plt.show()

for grid in (grid_range, grid_gain):
    finite = grid.J[np.isfinite(grid.J)]
    unit = KINDS[grid.kind].display_unit
    print(
        f"J ({grid.kind}): {show(grid.kind, finite.min()):.2f} .. {show(grid.kind, finite.max()):.2f} {unit}"
    )

# %% [markdown]
# The range map is flat — not nearly, exactly. Once ADS-B fixes the aircraft's position, each
# radar's azimuth and range biases soak up its own plots' mean offset, along and across range,
# so that radar says nothing more about the position and its range offset is simply its mean range
# residual against ADS-B: σ_b,k² = σ_r,k² / n_k + σ_ref² / n_ref, wherever the zone is. The gain is
# the same residual read as a fraction of the range, σ_g,k = σ_b,k / r_k: it improves in proportion
# to the range, and the best zone for the gains is the one farthest from all radars (here the
# map's far corner). (On the flat map the "best point" star marks rounding noise.)

# %%
sigma_b = np.sqrt(sigma_range**2 / n_plots + ADSB.sigma_position**2 / ADSB.n)
j_k_range = grid_range.J_k.reshape(-1, scene.num_radars)  # +inf at the grid points on a radar
j_k_range = np.where(np.isfinite(j_k_range), j_k_range, np.nan)
print(f"{'radar':<6} {'σ_b predicted':>14} {'map min .. max, m':>20}")
for k, name in enumerate(names):
    lo, hi = show("range", np.nanmin(j_k_range[:, k])), show("range", np.nanmax(j_k_range[:, k]))
    print(f"{name:<6} {show('range', sigma_b[k]):>12.2f} m {lo:>9.2f} .. {hi:.2f}")
print("\nradar A's gain σ, ppm, against range along its north-east diagonal (σ_b,A / r):")
for r in (50.0, 100.0, 200.0, 400.0):
    point = r * np.array([np.sin(np.pi / 4), np.cos(np.pi / 4)])
    j_k = azacc.J_k(scene, point, biases=("azimuth", "gain"), kind="gain", reference=ADSB)
    expected = show("gain", sigma_b[0] / r)
    print(f"  r = {r:3.0f} km: {show('gain', j_k[0]):6.1f} ppm   (σ_b,A / r = {expected:6.1f})")

# %% [markdown]
# ## 3. How many zones, and how far apart in range, a gain needs
#
# Without a reference, azimuth + range + gain is 12 unknowns and each zone gives 6 constraints:
# two zones just close the count. Put them on a line out from radar C, towards the middle of the
# network, at r₁ = 60 km and r₂ = r₁ + Δr, and follow radar C's gain σ as Δr grows. With the ADS-B
# reference, each zone gives C's range residual with σ_b,C (section 2), and the gain is their
# difference over the separation: σ_g,C = √2 σ_b,C / Δr.

# %%
kinds3 = ("azimuth", "range", "gain")
c = scene.index("C")
direction = np.array([100.0, 250.0]) - positions[c]
direction /= np.linalg.norm(direction)
r1 = 60.0
separations = np.arange(0.0, 241.0, 10.0)
gain_c = {"no reference": [], "ADS-B": []}
for dr in separations:
    pair = np.stack([positions[c] + r1 * direction, positions[c] + (r1 + dr) * direction])
    for label, ref in (("no reference", None), ("ADS-B", ADSB)):
        cov = azacc.pooled_covariance(scene, pair, kinds3, reference=ref)
        gain_c[label].append(sigmas(cov, kinds3)["gain"][c])
gain_c = {label: np.array(v) for label, v in gain_c.items()}
formula = np.sqrt(2) * sigma_b[c] / np.where(separations > 0, separations, np.nan)

print(f"{'Δr, km':>7} {'no reference, ppm':>18} {'ADS-B, ppm':>11} {'√2 σ_b,C / Δr':>14}")
for dr in (0, 20, 50, 100, 200):
    i = int(np.flatnonzero(separations == dr)[0])
    print(
        f"{dr:>7.0f} {show('gain', gain_c['no reference'][i]):>18.4g} "
        f"{show('gain', gain_c['ADS-B'][i]):>11.4g} {show('gain', formula[i]):>14.4g}"
    )

fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
for label, v in gain_c.items():
    ax.semilogy(separations, show("gain", v), "o-", ms=4, label=label)  # +inf is not drawn
ax.semilogy(separations, show("gain", formula), "k--", lw=1, label="√2 σ_b,C / Δr")
ax.annotate(
    "+∞ at Δr = 0", (0, 0.02), xycoords=("data", "axes fraction"), xytext=(4, 0), textcoords="offset points"
)
ax.set_xlabel("range separation Δr of the two zones from radar C, km")
ax.set_ylabel("σ of radar C's gain, ppm")
ax.set_title("Two zones on a line from radar C (azimuth + range + gain)")
ax.legend()
plt.show()

# %% [markdown]
# At Δr = 0 the gain is not identifiable (+inf: the two zones are one range). With ADS-B the σ
# follows √2 σ_b,C / Δr exactly — to estimate a gain to 100 ppm, zones about 190 km apart in
# range. Without a reference the count closes but nothing is left over: the σ's stay in the
# thousands of ppm or worse, erratically (and some range offsets, not shown, in kilometres), for
# any separation — two zones are identifiable on paper and useless in practice.
#
# Three zones give 18 constraints for the 12 unknowns. Their directions matter for the common
# translation and their *ranges* for the gains: three zones in different directions but at one
# range (150 km) from radar C still cannot give C's gain —

# %%
bearings = np.radians([200.0, 260.0, 320.0])
ring = positions[c] + 150.0 * np.stack([np.sin(bearings), np.cos(bearings)], -1)
print(azacc.identifiability(scene, ring, kinds3))

# %% [markdown]
# — while the three zones of section 1, spread in direction and in range from every radar, give
# every bias without any reference:

# %%
sd3 = sigmas(azacc.pooled_covariance(scene, three_zones, kinds3), kinds3)
print(azacc.identifiability(scene, three_zones, kinds3))
print(f"{'radar':<6} {'azimuth, deg':>13} {'range, m':>9} {'gain, ppm':>10}")
for k, name in enumerate(names):
    print(
        f"{name:<6} {show('azimuth', sd3['azimuth'][k]):>13.4f} {show('range', sd3['range'][k]):>9.1f} "
        f"{show('gain', sd3['gain'][k]):>10.1f}"
    )

# %% [markdown]
# ## 4. What ADS-B buys
#
# For the same three zones, the σ of each kind of each radar against the reference's accuracy,
# from 10 m (a precise multilateration) to 1 km (a poor one), 60 reports per zone; dashed, the
# radars' σ's without any reference.

# %%
sigma_ref_m = np.array([10.0, 20.0, 30.0, 50.0, 100.0, 200.0, 300.0, 1000.0])
with_ref = [
    sigmas(
        azacc.pooled_covariance(scene, three_zones, kinds3, reference=azacc.Reference(s / 1e3, 60)), kinds3
    )
    for s in sigma_ref_m
]
units = {kind: KINDS[kind].display_unit for kind in kinds3}
fig, axes = plt.subplots(1, 3, figsize=(16, 4.5), layout="constrained")
for ax, kind in zip(axes, kinds3):
    for k, name in enumerate(names):
        line = ax.semilogx(sigma_ref_m, [show(kind, s[kind][k]) for s in with_ref], "o-", ms=4, label=name)
        ax.axhline(show(kind, sd3[kind][k]), ls="--", lw=1, color=line[0].get_color())
    ax.set_xlabel("σ of the reference, m")
    ax.set_ylabel(f"σ of the {kind} bias, {units[kind]}")
    ax.set_ylim(bottom=0)
    ax.set_title(kind)
axes[0].legend(title="radar")
plt.show()

print(f"{'σ_ref, m':>9} " + " ".join(f"{'J ' + kind + ', ' + units[kind]:>17}" for kind in kinds3))
rms = lambda v: float(np.sqrt(np.sum(v**2)))  # noqa: E731
for s, sd in zip(sigma_ref_m, with_ref):
    print(f"{s:>9.0f} " + " ".join(f"{show(kind, rms(sd[kind])):>17.4g}" for kind in kinds3))
print(f"{'none':>9} " + " ".join(f"{show(kind, rms(sd3[kind])):>17.4g}" for kind in kinds3))

# %% [markdown]
# A good reference (tens of metres) cuts the range and gain σ's by a factor of three to four and
# the azimuth σ's by about a quarter: it replaces the trilateration of the zones' positions, which
# the radars must otherwise do with their own biased plots. Beyond a few hundred metres the
# reference is worth little, and the σ's return to the radars-only values. (And only a reference
# makes a common time offset estimable at all, section 1.)
#
# ## 5. A worked registration from simulated traffic
#
# Ten aircraft fly straight for 10 minutes at 230 m/s across the network. The radars carry
# azimuth, range and gain biases; they rotate (5 s for A and B, 10 s for C and D, staggered) and
# report eq. (1) with their random errors. The nonlinear estimator fits every aircraft's start
# and velocity and the twelve biases to the raw polar plots, no reference.

# %%
key = jax.random.key(5)
k_tracks, k_sim = jax.random.split(key)
u = np.asarray(jax.random.uniform(k_tracks, (10, 3)))
duration = 600.0
tracks = [azacc.Track.straight([20 + 230 * a, 40 + 380 * b], velocity(360 * h), duration) for a, b, h in u]
true = {
    "azimuth": np.radians([0.10, -0.06, 0.04, 0.15]),
    "range": np.array([0.15, -0.10, 0.05, 0.20]),  # km
    "gain": np.array([200e-6, -100e-6, 150e-6, 0.0]),
}
scans = azacc.Scans.make(scene, scan_period=[5, 5, 10, 10], phase=[0, 1.25, 2.5, 3.75])
plots, truth = azacc.simulate(k_sim, scene, tracks, true, scans)
est = azacc.estimate_biases(plots, scene, biases=kinds3)
print(
    f"{len(plots)} plots, {est.outliers.size} rejected by the gate; χ²/dof = {est.chi2 / est.dof:.3f}, "
    f"converged: {est.converged}"
)

# %% [markdown]
# The model's prediction for the same traffic: `pooled_covariance` over zones, each weighted by
# its plots over the 5-minute window behind the scene's counts n. Two ways to place the zones:
# one at each track's midpoint (weight 2), or one every minute along each track (weight 0.2
# each). Either is only a guide. The model assumes balanced schedules and the frozen geometry of
# a short segment; a midpoint zone throws away how each track's ranges change along its 138 km —
# exactly what separates a range offset from a gain — and the along-track zones forget that the
# pieces belong to one straight track. The estimator's σ, on the other hand, is the Cramér–Rao
# bound for these very plots (the inverse Gauss–Newton information at the estimate).

# %%
midpoints = np.array([t.position(0.5 * (t.start + t.end)) for t in tracks])
every_minute = np.concatenate([t.position(t.start + 60.0 * (np.arange(10) + 0.5)) for t in tracks])
window = 300.0  # s, the scene's counts n are per 5 minutes
model_mid = sigmas(
    azacc.pooled_covariance(scene, midpoints, kinds3, weights=np.full(len(midpoints), duration / window)),
    kinds3,
)
model_along = sigmas(
    azacc.pooled_covariance(scene, every_minute, kinds3, weights=np.full(len(every_minute), 60.0 / window)),
    kinds3,
)

print(
    f"{'bias':<10} {'radar':<5} {'unit':<4} {'true':>8} {'estimate':>9} {'σ (CRLB)':>9} {'error/σ':>8} "
    f"{'σ midpoints':>12} {'σ along':>8}"
)
for kind in kinds3:
    for k, name in enumerate(names):
        value, sd = est.value(kind)[k], est.std_of(kind)[k]
        print(
            f"{kind:<10} {name:<5} {units[kind]:<4} {show(kind, true[kind][k]):>+8.3f} "
            f"{show(kind, value):>+9.3f} {show(kind, sd):>9.4g} {(value - true[kind][k]) / sd:>+8.2f} "
            f"{show(kind, model_mid[kind][k]):>12.4g} {show(kind, model_along[kind][k]):>8.4g}"
        )

errors = np.concatenate([(est.value(kind) - true[kind]) / est.std_of(kind) for kind in kinds3])
ratio_mid = np.concatenate([model_mid[kind] / est.std_of(kind) for kind in kinds3])
ratio_along = np.concatenate([model_along[kind] / est.std_of(kind) for kind in kinds3])
print(f"\nRMS error/σ over the 12 biases: {np.sqrt(np.mean(errors**2)):.2f} (1 expected)")
print(f"model σ / estimator σ: midpoints {ratio_mid.min():.2f} .. {ratio_mid.max():.2f}, ", end="")
print(f"every minute {ratio_along.min():.3f} .. {ratio_along.max():.3f}")

# %%
fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 5.5), layout="constrained")
marks = plots.marks(scene.positions)
a1.plot(*marks.T, ".", ms=1, color="0.6", label="plots")
a1.plot(*midpoints.T, "o", color="C1", mec="black", label="midpoint zones")
a1.plot(*positions.T, "^", color="red", mec="black", ms=10, label="radars")
for k, ((px, py), name) in enumerate(zip(positions, names)):
    below = np.any(np.hypot(*(positions[:k] - (px, py)).T) < 10)  # B shares A's site: label it below
    a1.annotate(
        name, (px, py), xytext=(6, -14 if below else 6), textcoords="offset points", fontweight="bold"
    )
a1.set_aspect("equal")
a1.set_xlabel("x (east), km")
a1.set_ylabel("y (north), km")
a1.legend(loc="lower right")
a1.set_title("Simulated traffic")
labels = [f"{kind[:2]}:{name}" for kind in kinds3 for name in names]
at = np.arange(len(labels))
a2.bar(at - 0.2, ratio_mid, 0.4, label="model at the midpoints")
a2.bar(at + 0.2, ratio_along, 0.4, label="model every minute along the tracks")
a2.axhline(1, color="k", lw=1)
a2.set_xticks(at, labels, rotation=60)
a2.set_ylabel("model σ / estimator's σ (CRLB)")
a2.set_ylim(0.8, 1.3)
a2.legend()
a2.set_title("How well the model predicts the estimator's σ")
plt.show()

# %% [markdown]
# The estimates sit within their σ's of the truth, and χ²/dof ≈ 1 says the fit explains the
# plots. The midpoint guide is pessimistic, here by 4 to 17 % (most for the range offsets and
# gains, which live on the range spread it discards); zones every minute along the tracks
# predict the estimator's σ to about 2 %.
#
# ## Conclusion
#
# - **Identifiability first.** From one zone only the paper's azimuth biases are estimable. A
#   range offset or a gain beside them is a common translation, which pooling zones from
#   different directions (or an ADS-B reference) removes; range offset and gain together need
#   zones at different ranges from every radar, which no reference replaces; a common time
#   offset needs a reference, which no number of zones replaces. `azacc.identifiability` says
#   which, in words.
# - **With ADS-B** a radar's range offset is its mean range residual: σ_b² = σ_r²/n + σ_ref²/n_ref,
#   the same everywhere; its gain is that over the range, better far away, and σ_g = √2 σ_b / Δr
#   from two zones Δr apart.
# - **Without a reference** two zones close the count but give useless σ's; three or more,
#   spread in direction and in range from every radar, give usable ones, and a good reference
#   (tens of metres) still cuts them several times.
# - **From traffic** the nonlinear estimator reaches its Cramér–Rao bound; the model predicts
#   that σ well once the zones follow the tracks, roughly from the tracks' midpoints.
