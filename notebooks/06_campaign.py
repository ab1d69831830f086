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
# # 06 — A calibration campaign for West Siberia: zones, a flight plan, and the traffic it replaces
#
# The paper asks where *one* observation zone should be. A surveillance engineer calibrating a
# network asks three other questions:
#
# 1. **Where should the calibration aircraft fly, and in how many legs?** On a network no zone is
#    seen by every radar, and range offsets and gains need zones at different ranges: a campaign
#    is several zones, pooled.
# 2. **What does each leg buy each radar?** A flight is a sequence of legs; each adds information,
#    transits included.
# 3. **With the traffic we already have, how long until every radar's bias is known to 0.01°?**
#    Routine registration pools hours of opportunity traffic.
#
# We take them in turn for the illustrative `west_siberia` network (five radars with coverage
# limits, at flight level 300), estimating azimuth biases, range offsets and range gains together.
#
# float64 is switched on: gains of 1e-4 sit beside positions of 1e2 km and azimuths of 1e-3 rad,
# and identifiability is decided on the smallest eigenvalues of the information.

# %%
import jax

jax.config.update("jax_enable_x64", True)

import matplotlib.pyplot as plt
import numpy as np

import azacc
from azacc.io.routes import Route
from azacc.plotting import plot_flight, plot_map, plot_traffic, plot_zones

scenario = azacc.scenarios.builtin("west_siberia")
scene, plane = scenario.scene, scenario.plane
names = scene.names
altitude = 30_000 * 0.3048 / 1000  # FL300, km
biases = ("azimuth", "range", "gain")
KINDS = azacc.KINDS
rates = azacc.scan_rates(scenario.sensors, scene.num_radars)  # plots/s: P_d / T of each radar
print("plots/s while seen:", ", ".join(f"{n} {r:.3f}" for n, r in zip(names, rates)))

# %% [markdown]
# ## One zone cannot serve the network
#
# With coverage, the honest criterion J sums the bias variances of **all** radars: a radar that
# does not see the zone has an unestimated bias, and J is +inf there. "J over the radars in view"
# (J_view) is the one-zone view; it is small on coverage fringes seen by two radars, which is why
# no optimiser uses it by default. Where does each criterion have its best point?

# %%
grid = azacc.evaluate_grid(
    scene, np.linspace(-500, 500, 201), np.linspace(-400, 400, 161), altitude=altitude, in_view=True
)
honest = azacc.evaluate_grid(
    scene, np.linspace(-500, 500, 201), np.linspace(-400, 400, 161), altitude=altitude
)
finite = np.isfinite(honest.criterion())
print(f"points seen by all {scene.num_radars} radars: {finite.mean():.1%} of the map")
x, y, value = grid.best()
seen = azacc.J_k(scene, [x, y], altitude=altitude)
print(
    f"best J_view {np.degrees(value):.4f}° at ({x:.0f}, {y:.0f}) km, "
    f"seen by {int(np.isfinite(seen).sum())} of {scene.num_radars} radars"
)
fig, ax = plt.subplots(figsize=(7, 5.5))
plot_map(grid, ax=ax)
ax.set_title("J over the radars in view (FL300): a one-zone view, not a campaign's answer")
plt.show()

# %% [markdown]
# ## Three zones for azimuth, range and gain
#
# `optimise_zones` places the zones together: their informations add, and the criterion is that
# of the pooled covariance — here J of the azimuth biases over all radars, with the range offsets
# and gains estimated alongside. Every radar must see some zone, and each radar's gain needs
# zones at different ranges from it.

# %%
box = (-450, 450, -350, 350)
zones = azacc.optimise_zones(scene, box, 3, biases=biases, altitude=altitude, starts=8)
print(f"J (azimuth) = {np.degrees(zones.value):.4f}°, found in {zones.seconds:.0f} s")
for z, (zx, zy) in enumerate(zones.zones):
    lat, lon = plane.to_geodetic([[zx, zy]])
    radars = [n for n, s in zip(names, zones.seen[z]) if s]
    print(
        f"zone {z + 1}: ({zx:6.0f}, {zy:6.0f}) km  {lat[0]:.2f}°N {lon[0]:.2f}°E  seen by {', '.join(radars)}"
    )
print(azacc.identifiability(scene, zones.zones, biases, altitude=altitude))

# %% [markdown]
# Each radar's σ of each kind, in display units (deg, m, ppm):

# %%
sigma = zones.sigmas()
print("radar " + "".join(f"{kind:>14}" for kind in biases))
for k, name in enumerate(names):
    row = "".join(
        f"{KINDS[kind].to_display(sigma[kind][k]):11.4g} {KINDS[kind].display_unit:<2}" for kind in biases
    )
    print(f"{name:5} {row}")

fig, ax = plt.subplots(figsize=(7, 5.5))
plot_zones(scene, zones, ax=ax, altitude=altitude)
plt.show()

# %% [markdown]
# ## A flyable plan
#
# An aircraft based at Novosibirsk flies the three zones as 50 km legs at 250 kt, in the shortest
# order, and returns. The information of every leg is integrated *along* it — the lines of sight
# turn as the aircraft flies, which the zone centres alone do not see — and the transits count
# too. `gains` says what each leg buys: how much each radar's σ would grow without it.

# %%
speed = 250 * 1.852 / 3600  # 250 kt in km/s
base = plane.to_plane(55.01, 82.65)  # the Novosibirsk airport, km
plan = azacc.plan_flight(scene, zones.zones, speed, altitude, base=base, rates=rates, biases=biases)
print(f"{len(plan.leg_names)} legs, {plan.total_distance:.0f} km, {plan.total_time / 3600:.1f} h")
for leg, name in enumerate(plan.leg_names):
    buys = plan.gains[leg, 0]  # azimuth
    best = int(np.nanargmax(np.where(np.isfinite(buys), buys, np.inf)))
    print(
        f"{name:>8}: {plan.distances[leg]:5.0f} km, {plan.durations[leg] / 60:5.1f} min; "
        f"buys most for {names[best]}'s azimuth"
    )
print(
    "σ azimuth after the flight:",
    ", ".join(f"{n} {np.degrees(v):.4f}°" for n, v in zip(names, plan.sigma[0])),
)

fig, ax = plt.subplots(figsize=(7, 5.5))
plot_flight(scene, plan, altitude=altitude, ax=ax)
plt.show()

# %% [markdown]
# ## Or wait for the traffic
#
# Routine traffic along airways brings information every hour; it grows linearly in time, so each
# σ falls as 1/√t. Five made-up airways (illustrative, not real traffic) at their flight levels:


# %%
def route(name, lat_lon, flights_per_hour, speed_kt=450, flight_level=350):
    points = np.array([plane.to_plane(lat, lon) for lat, lon in lat_lon])
    return Route(name, points, flights_per_hour, speed_kt * 1.852 / 3600, flight_level * 0.03048)


routes = [
    route("W-E overflight", [(55.6, 78.0), (55.2, 82.65), (55.0, 88.6)], 6),
    route("Novosibirsk-Tomsk", [(55.01, 82.65), (56.5, 84.95)], 2, 420, 300),
    route("Barnaul-Kemerovo", [(53.35, 83.77), (55.35, 86.1)], 1, 400, 280),
    route("Kolpashevo-Novosibirsk", [(58.3, 82.9), (55.01, 82.65)], 1, 420, 300),
    route("S-N overflight", [(52.0, 85.0), (58.5, 84.0)], 3),
]
information = azacc.traffic_information(scene, routes, rates, biases)
targets = {"azimuth": np.radians(0.005), "range": 0.05, "gain": 300e-6}  # 0.005°, 50 m, 300 ppm
forecast = azacc.time_to_target(information, targets)
flight_hours = plan.total_time / 3600
print(f"hours of traffic to reach 0.005°, 50 m, 300 ppm (the flight plan: {flight_hours:.1f} h in the air)")
print("radar " + "".join(f"{kind:>10}" for kind in biases))
for k, name in enumerate(names):
    print(f"{name:5} " + "".join(f"{forecast.hours[kind][k]:9.2f}h" for kind in biases))
for j, kind in enumerate(biases):
    # Hours of traffic that match the flight's worst σ of this kind: information grows linearly.
    sigma_flight = np.max(plan.sigma[j])
    match = np.max(forecast.sigma_1h[j]) ** 2 / sigma_flight**2
    print(
        f"{kind}: the flight leaves the worst radar at {KINDS[kind].to_display(sigma_flight):.4g} "
        f"{KINDS[kind].display_unit}; the traffic matches that after {match:.2f} h"
    )

fig, ax = plt.subplots(figsize=(7, 5.5))
plot_traffic(scene, routes, forecast, plane=plane, ax=ax)
plt.show()

# %% [markdown]
# Here thirteen flights an hour cross the network on long airways, and the traffic matches the
# flight's accuracy well within the flight's own time: along a long leg the lines of sight turn,
# and plots at very different ranges separate the gains from the range offsets. Information is
# linear in the traffic, so the hours scale with it: with a tenth of the flights every number in
# the table is ten times larger, and a dedicated flight becomes the quicker answer — first for
# the radar the airways serve least (the weakest above). `azacc optimise zones`,
# `azacc plan-flight` and `azacc traffic` answer the same questions from the command line, with
# `--json` for scripts.
