"""The calibration flight plan: legs through the observation zones, in the shortest order.

A calibration aircraft flies each zone as a straight leg through its centre, and transits from
one zone to the next (from and back to its airport, if given). Every leg — zone legs and transits
alike — is flown as its own track, and its information is counted along it (`_routes`); the
plan's covariance is that of all legs pooled, and each leg is valued by what removing it would
cost each radar (leave-one-out).
"""

import dataclasses
import itertools

import jax
import jax.numpy as jnp
import numpy as np

from .._compilation import quick_jit
from .._engine.biases import display_unit, to_display
from .._engine.requests import Registration, flown_registration
from .._engine.routes import (
    DEFAULT_NODES,
    LegInformation,
    covariance_of_legs,
    segments_information,
)
from .._engine.scene import Scene
from .._engine.sensors import Reference
from .._limits import check_count
from .._results import ShortRepr

EXACT_TOUR_MAX = 8  # zones up to which the tour is exact (all permutations)
DEFAULT_RATE = 0.2  # plots/s: a 5 s scan with P_d = 1, where no rates are given


@dataclasses.dataclass(frozen=True, repr=False)
class FlightPlan(ShortRepr):
    """A calibration flight, legs in flying order.

    - `waypoints`: (W, 2) km on the plane, in flying order (the base first and last, if given).
    - `leg_names`: L = W − 1 names: "zone i" (i counts the zones as given, from 1) or "transit"
      (none where one zone leg ends where the next begins, or at the base).
    - `zone_of_leg`: (L,) the zone each leg flies (index into the zones given), −1 for transits.
    - `order`: (Z,) the zones' indices in flying order.
    - `headings`: (Z,) each zone leg's flying direction, deg clockwise from north, per zone as given.
    - `distances`, `durations`: (L,) km and s per leg; `total_distance` km, `total_time` s.
    - `covariance`: (qM, qM) the bias covariance from all legs pooled, kind-major, library units
      (+inf where not identifiable).
    - `sigma`: (q, M) the standard deviation of each kind of each radar, library units.
    - `gains`: (L, q, M) what each leg buys: σ without that leg − σ with the whole plan (≥ 0,
      library units; +inf where the plan without it cannot estimate that bias; 0 where the whole
      plan cannot either).
    - `kinds`, `names`: the bias kinds and the radars' names; `speed` km/s, `altitude` km (or
      None), `leg_length` km.
    """

    waypoints: np.ndarray
    leg_names: tuple[str, ...]
    zone_of_leg: np.ndarray
    order: np.ndarray
    headings: np.ndarray
    distances: np.ndarray
    durations: np.ndarray
    total_distance: float
    total_time: float
    covariance: np.ndarray
    sigma: np.ndarray
    gains: np.ndarray
    kinds: tuple[str, ...]
    names: tuple[str, ...]
    speed: float
    altitude: float | None
    leg_length: float
    zones: np.ndarray | None = None

    def _shown(self, kind: str, value, angle_unit: str) -> float:
        return float(to_display(kind, float(value), angle_unit))

    def _per_radar(self, kind: str, values, angle_unit: str) -> dict:
        return {r: self._shown(kind, values[k], angle_unit) for k, r in enumerate(self.names)}

    def as_dict(self, angle_unit: str = "deg", plane=None) -> dict:
        """JSON-ready: the kinds and their display units (`angle_unit` for azimuth), speed km/s,
        altitude km, the zones (km), the order and headings (deg), the waypoints (km, and degrees
        on a geodetic `plane`, else null), every leg's distance km, duration s and what it buys
        each radar (display units; null where infinite), the totals and every radar's σ."""
        lat, lon = (None, None) if plane is None else plane.to_geodetic(self.waypoints)
        return {
            "biases": list(self.kinds),
            "units": {kind: display_unit(kind, angle_unit) for kind in self.kinds},
            "speed_km_s": self.speed,
            "altitude_km": self.altitude,
            "zones_km": None if self.zones is None else self.zones.tolist(),
            "order": [int(z) for z in self.order],
            "headings_deg": [float(h) for h in self.headings],
            "waypoints": [
                {
                    "x_km": float(x),
                    "y_km": float(y),
                    "lat_deg": None if lat is None else float(lat[i]),
                    "lon_deg": None if lon is None else float(lon[i]),
                }
                for i, (x, y) in enumerate(self.waypoints)
            ],
            "legs": [
                {
                    "name": name,
                    "zone": int(self.zone_of_leg[i]) if self.zone_of_leg[i] >= 0 else None,
                    "distance_km": float(self.distances[i]),
                    "duration_s": float(self.durations[i]),
                    "gains": {
                        kind: self._per_radar(kind, self.gains[i, j], angle_unit)
                        for j, kind in enumerate(self.kinds)
                    },
                }
                for i, name in enumerate(self.leg_names)
            ],
            "total_distance_km": self.total_distance,
            "total_time_s": self.total_time,
            "sigma": {
                kind: self._per_radar(kind, self.sigma[j], angle_unit) for j, kind in enumerate(self.kinds)
            },
        }

    def leg_text(self, i: int, angle_unit: str = "deg") -> str:
        """Leg `i` in words: its name, km, minutes, and per kind the radar it helps most and by
        how much (σ without it − σ with it, display units; "essential" where the plan cannot
        estimate that bias without it)."""
        bought = []
        for j, kind in enumerate(self.kinds):
            k = int(np.argmax(self.gains[i, j]))
            value = self.gains[i, j, k]
            if value > 0:
                unit = display_unit(kind, angle_unit)
                text = (
                    "essential"
                    if not np.isfinite(value)
                    else f"−{self._shown(kind, value, angle_unit):.3g} {unit}"
                )
                bought.append(f"{kind} {self.names[k]} {text}")
        what = ("; buys most: " + ", ".join(bought)) if bought else ""
        name = self.leg_names[i]
        return f"{i + 1:2d}. {name:9s} {self.distances[i]:7.1f} km {self.durations[i] / 60:6.1f} min{what}"

    def summary(self, angle_unit: str = "deg") -> list[str]:
        """The plan in lines of text: every leg (`leg_text`, indented two spaces), then per kind
        every radar's σ from the whole plan (display units, `angle_unit` for azimuth)."""
        lines = [f"  {self.leg_text(i, angle_unit)}" for i in range(len(self.leg_names))]
        for j, kind in enumerate(self.kinds):
            values = ", ".join(
                f"{r} {self._shown(kind, self.sigma[j, k], angle_unit):.3g}" for k, r in enumerate(self.names)
            )
            lines.append(f"σ {kind} ({display_unit(kind, angle_unit)}): {values}")
        return lines


def _distances(points: np.ndarray) -> np.ndarray:
    return np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))


def tour_length(points, order, start=None, closed: bool = False) -> float:
    """Length (km) of the tour visiting `points[order]` in turn, from `start` if given (and back
    to it, or to the first point without a start, when `closed`)."""
    points = np.asarray(points, float)
    seq = points[np.asarray(order, int)]
    if start is not None:
        seq = np.concatenate([np.asarray(start, float)[None], seq])
    if closed:
        seq = np.concatenate([seq, seq[:1]])
    return float(np.sum(np.hypot(*np.diff(seq, axis=0).T)))


def _sequence_cost(dist, seq, fixed: bool, closed: bool) -> float:
    """Cost of a node sequence over the matrix `dist` (node 0 the fixed start if `fixed`)."""
    total = float(np.sum(dist[seq[:-1], seq[1:]]))
    if closed:
        total += float(dist[seq[-1], seq[0]])
    return total


def shortest_tour(points, start=None, closed: bool = False) -> np.ndarray:
    """The order visiting every point once with the shortest total distance.

    Exact (every permutation) up to `EXACT_TOUR_MAX` points; beyond, the best nearest-neighbour
    tour (from every possible first point) improved by 2-opt (reversing stretches until no
    reversal shortens it), which leaves no crossing legs.

    **Arguments:**

    - `points`: (Z, 2) km.
    - `start`: (2,) km, where the tour starts (an airport), or None (any first point).
    - `closed`: return to `start` (or to the first point) at the end.

    **Returns:**

    (Z,) int, the points' indices in visiting order.
    """
    points = np.asarray(points, float)
    if points.ndim != 2 or points.shape[1] != 2 or points.shape[0] < 1:
        raise ValueError(f"points must have shape (Z, 2) km with Z ≥ 1, got {points.shape}")
    z = points.shape[0]
    fixed = start is not None
    nodes = np.concatenate([np.asarray(start, float)[None], points]) if fixed else points
    dist = _distances(nodes)
    offset = 1 if fixed else 0
    if z <= EXACT_TOUR_MAX:
        best = _exact_tour(dist, fixed, closed)
    else:
        best = _two_opt(dist, _nearest_neighbour_tour(dist, fixed, closed), fixed, closed)
    return best[offset:] - offset


def _exact_tour(dist, fixed: bool, closed: bool) -> np.ndarray:
    """The shortest node sequence over the matrix `dist`, of every permutation (node 0 first if
    `fixed`)."""
    offset = 1 if fixed else 0
    perms = np.array(list(itertools.permutations(range(offset, len(dist)))), int)
    seqs = np.concatenate([np.zeros((len(perms), 1), int), perms], 1) if fixed else perms
    cost = np.sum(dist[seqs[:, :-1], seqs[:, 1:]], 1)
    if closed:
        cost = cost + dist[seqs[:, -1], seqs[:, 0]]
    return seqs[int(np.argmin(cost))]


def _nearest_neighbour_tour(dist, fixed: bool, closed: bool) -> np.ndarray:
    """The shortest nearest-neighbour node sequence over `dist`, from node 0 if `fixed`, else
    from whichever first node makes it shortest."""
    best, best_cost = None, np.inf
    for first in [0] if fixed else range(len(dist)):
        seq, left = [first], set(range(len(dist))) - {first}
        while left:
            nxt = min(left, key=lambda j: dist[seq[-1], j])
            seq.append(nxt)
            left.remove(nxt)
        seq = np.array(seq)
        cost = _sequence_cost(dist, seq, fixed, closed)
        if cost < best_cost:
            best, best_cost = seq, cost
    return best


def _two_opt(dist, best: np.ndarray, fixed: bool, closed: bool) -> np.ndarray:
    """`best` improved by reversing stretches (node 0 kept first if `fixed`) until no reversal
    shortens it."""
    best_cost = _sequence_cost(dist, best, fixed, closed)
    improved = True
    while improved:
        improved = False
        for i in range(1 if fixed else 0, len(best) - 1):
            for j in range(i + 1, len(best)):
                trial = best.copy()
                trial[i : j + 1] = best[i : j + 1][::-1]
                cost = _sequence_cost(dist, trial, fixed, closed)
                if cost < best_cost - 1e-12 * max(best_cost, 1):
                    best, best_cost, improved = trial, cost, True
    return best


def _scaled_logdet(info: np.ndarray, scale: np.ndarray) -> float:
    """log det of the information scaled by its known-track diagonal: unit-free, so kinds in rad,
    km, 1 and s weigh alike (D-optimality); a tiny ridge keeps unidentifiable sets comparable."""
    d = 1 / np.sqrt(np.where(scale > 0, scale, 1))
    s = info * d[:, None] * d[None, :]
    return float(np.linalg.slogdet(s + 1e-9 * np.eye(len(s)))[1])


def _choose_headings(info, scale, sweeps: int = 3) -> np.ndarray:
    """Per zone, the candidate heading that maximises the pooled scaled log det, by coordinate
    ascent from each zone's own best. info (Z, H, qM, qM), scale (Z, H, qM)."""
    z, h = info.shape[:2]
    pick = np.array(
        [int(np.argmax([_scaled_logdet(info[i, j], scale[i, j]) for j in range(h)])) for i in range(z)]
    )
    for _ in range(sweeps):
        changed = False
        for i in range(z):
            rest = [k for k in range(z) if k != i]
            base_info = sum((info[k, pick[k]] for k in rest), np.zeros_like(info[0, 0]))
            base_scale = sum((scale[k, pick[k]] for k in rest), np.zeros_like(scale[0, 0]))
            values = [_scaled_logdet(base_info + info[i, j], base_scale + scale[i, j]) for j in range(h)]
            best = int(np.argmax(values))
            if values[best] > values[pick[i]] + 1e-12:
                pick[i], changed = best, True
        if not changed:
            break
    return pick


def _orientations(entries, exits, start, end) -> np.ndarray:
    """Which way to fly each zone leg (0: entry first, 1: reversed), zones in flying order, for
    the shortest transits: exact dynamic programming over the two directions per zone."""
    z = len(entries)
    ends = np.stack(
        [np.stack([entries, exits], 1), np.stack([exits, entries], 1)], 1
    )  # (Z, 2 dirs, 2 ends, 2)
    cost = np.zeros(2) if start is None else np.hypot(*(ends[0, :, 0] - start).T)
    back = np.zeros((z, 2), int)
    for i in range(1, z):
        step = np.hypot(*(ends[i - 1, :, 1][:, None] - ends[i, :, 0][None]).transpose(2, 0, 1))  # (2, 2)
        total = cost[:, None] + step
        back[i] = np.argmin(total, 0)
        cost = np.min(total, 0)
    if end is not None:
        cost = cost + np.hypot(*(ends[-1, :, 1] - end).T)
    choice = np.zeros(z, int)
    choice[-1] = int(np.argmin(cost))
    for i in range(z - 1, 0, -1):
        choice[i - 1] = back[i, choice[i]]
    return choice


@quick_jit  # runs once per plan
def _leave_one_out(scene, legs: LegInformation):
    n = legs.info.shape[0]
    masks = jnp.concatenate([jnp.ones((1, n), bool), ~jnp.eye(n, dtype=bool)])
    return jax.vmap(lambda mask: covariance_of_legs(scene, legs, None, mask))(masks)


def plan_flight(
    scene: Scene,
    zones,
    speed,
    altitude,
    base=None,
    rates=None,
    biases=None,
    reference: Reference | None = None,
    leg_length: float = 50.0,
    headings: int = 6,
    return_to_base: bool = True,
    nodes: int = DEFAULT_NODES,
    *,
    registration: Registration | None = None,
) -> FlightPlan:
    """Plan a calibration flight through observation zones.

    Order: the shortest tour through the zones' centres (`shortest_tour`: exact up to 8 zones,
    else nearest neighbour + 2-opt), from `base` and back to it if given, else an open path
    starting at whichever zone makes it shortest. Each zone is flown as a straight leg of
    `leg_length` km through its centre; which way round is then chosen for the shortest transits
    (exactly, given the order).

    Direction of the zone legs: among `headings` directions evenly spaced over 180° (0°, 30°, …
    for 6), the one that makes the pooled information of all zone legs largest in the
    D-optimal sense (log det of the information scaled by what each bias would carry with the
    tracks known: unit-free across kinds), found by coordinate ascent over the zones. This
    rather than "across the weakest radar's line of sight": the information along a leg depends
    on how the geometry changes over it for every radar at once (and on the coverage edges it
    crosses), which only evaluating the legs captures; the cost is Z × `headings` leg
    integrals. Transit legs count in the plan's covariance but not in this choice (they depend on
    the order, which is chosen from the centres).

    **Arguments:**

    - `scene`: the radars.
    - `zones`: (Z, 2) km, the zones' centres (e.g. `optimise_zones(...).zones`).
    - `speed`: ground speed, km/s (> 0).
    - `altitude`: flight altitude, km (the radar horizon), or None (no horizon limit).
    - `base`: (2,) km, the airport, or None.
    - `rates`: plot rates, (M,) or a scalar, plots/s (`scan_rates(scans)`); default 0.2 (a 5 s
      scan, P_d = 1).
    - `biases`, `reference`: as `leg_information` (the reference's `n` is a rate, reports/s); or
      a `registration` holding them (without a velocity: each leg's is its own).
    - `leg_length`: km flown through each zone (> 0).
    - `headings`: how many directions to try per zone (≥ 1).
    - `return_to_base`: fly back to `base` at the end (ignored without a base).
    - `nodes`: Gauss–Legendre nodes per piece of a leg.

    **Returns:**

    A `FlightPlan`.
    """
    registration = flown_registration(registration, biases, reference)
    kinds = registration.kinds
    zones, speed, leg_length, headings, base = _checked_plan(zones, speed, leg_length, headings, base)
    rates = DEFAULT_RATE if rates is None else rates
    common = dict(altitude=altitude, nodes=nodes, registration=registration)
    # The headings' trial legs and the plan's legs on one shape, so that their information is one
    # compiled program: Z × `headings` trial legs, and at most 2Z + 1 legs in the plan (a transit
    # before each zone leg and one back to base).
    count = max(len(zones) * headings, 2 * len(zones) + 1)
    common.update(count=count)
    half, pick = _zone_legs(scene, zones, speed, rates, leg_length, headings, common)
    closed = base is not None and return_to_base
    order = shortest_tour(zones, base, closed=closed)
    entries = zones[order] - half[pick[order]]
    exits = zones[order] + half[pick[order]]
    flip = _orientations(entries, exits, base, base if closed else None)
    entries, exits = np.where(flip[:, None], exits, entries), np.where(flip[:, None], entries, exits)
    waypoints, names, zone_of_leg = _waypoints(order, entries, exits, base, closed)
    direction = np.zeros(len(zones))
    step = exits - entries
    direction[order] = np.degrees(np.arctan2(step[:, 0], step[:, 1])) % 360

    legs = _padded_legs(scene, waypoints[:-1], waypoints[1:], speed, rates, **common)
    covs = np.asarray(_leave_one_out(scene, legs))
    sigma = np.sqrt(np.diagonal(covs, axis1=-2, axis2=-1))  # (1 + L, qM)
    q, m = len(kinds), scene.num_radars
    full, without = sigma[0], sigma[1:]
    with np.errstate(invalid="ignore"):
        gains = np.where(np.isfinite(full), np.maximum(without - full, 0), 0.0)
    distances = np.hypot(*np.diff(waypoints, axis=0).T)
    durations = distances / speed
    return FlightPlan(
        waypoints=waypoints,
        leg_names=tuple(names),
        zone_of_leg=np.array(zone_of_leg, int),
        order=np.asarray(order, int),
        headings=direction,
        distances=distances,
        durations=durations,
        total_distance=float(distances.sum()),
        total_time=float(durations.sum()),
        covariance=covs[0],
        sigma=full.reshape(q, m),
        gains=gains.reshape(-1, q, m),
        kinds=kinds,
        names=scene.names,
        speed=speed,
        altitude=None if altitude is None else float(altitude),
        leg_length=leg_length,
        zones=zones,
    )


def _checked_plan(zones, speed, leg_length, headings, base):
    """`plan_flight`'s (zones (Z, 2) km, speed km/s, leg_length km, headings, base (2,) km or
    None), checked, or a `ValueError` that says which argument to change."""
    zones = np.asarray(zones, dtype=np.float64)
    if zones.ndim != 2 or zones.shape[1] != 2 or zones.shape[0] < 1:
        raise ValueError(f"zones must have shape (Z, 2) km with Z ≥ 1, got {zones.shape}")
    if not np.isfinite(zones).all():
        raise ValueError("zones must be finite (km)")
    check_count(zones.shape[0], "zones")
    speed = float(speed)
    if not (np.isfinite(speed) and speed > 0):
        raise ValueError(f"speed must be finite and > 0 km/s, got {speed:g}")
    leg_length = float(leg_length)
    if not (np.isfinite(leg_length) and leg_length > 0):
        raise ValueError(f"leg_length must be finite and > 0 km, got {leg_length:g}")
    headings = check_count(headings, "headings")
    if base is not None:
        base = np.asarray(base, dtype=np.float64)
        if base.shape != (2,) or not np.isfinite(base).all():
            raise ValueError(f"base must be a finite (x, y) in km, got {base.tolist()}")
    return zones, speed, leg_length, headings, base


def _zone_legs(scene, zones, speed, rates, leg_length: float, headings: int, common):
    """(half (H, 2) km: half a zone leg along each of `headings` directions evenly spaced over
    180° clockwise from north; (Z,) the direction chosen per zone, `_choose_headings`)."""
    angles = np.arange(headings) * np.pi / headings  # clockwise from north
    unit = np.stack([np.sin(angles), np.cos(angles)], -1)  # (H, 2)
    half = leg_length / 2 * unit
    starts = (zones[:, None, :] - half[None]).reshape(-1, 2)
    ends = (zones[:, None, :] + half[None]).reshape(-1, 2)
    trial = _padded_legs(scene, starts, ends, speed, rates, **common)
    z, qm = zones.shape[0], trial.info.shape[-1]
    pick = _choose_headings(
        np.asarray(trial.info).reshape(z, headings, qm, qm), np.asarray(trial.scale).reshape(z, headings, qm)
    )
    return half, pick


def _padded_legs(scene, starts, ends, speed, rates, count: int, **common) -> LegInformation:
    """`segments_information` of the legs `starts` → `ends` (L, 2) km, L ≤ `count`, evaluated on
    `count` legs (the first repeated) so that every call of a plan compiles one program; the
    padding is cut off in NumPy (slicing device arrays would compile per length)."""
    n = len(starts)
    padded = [np.concatenate([a, np.repeat(a[:1], count - n, 0)]) for a in (starts, ends)]
    legs = segments_information(scene, *padded, speed, rates, **common)
    return LegInformation(*(np.asarray(a)[:n] for a in legs))


def _waypoints(order, entries, exits, base, closed: bool):
    """(waypoints (W, 2) km, leg names, (L,) zone of each leg or −1): the zone legs from
    `entries` to `exits` in flying order, with transits between them where one does not end at
    the next's start, from `base` (and back to it when `closed`) if given."""
    points, names, zone_of_leg = [], [], []
    if base is not None:
        points.append(base)
    for i, zone in enumerate(order):
        if points and np.any(points[-1] != entries[i]):  # no transit where one leg ends at the next's start
            names.append("transit")
            zone_of_leg.append(-1)
        if not points or np.any(points[-1] != entries[i]):
            points.append(entries[i])
        points.append(exits[i])
        names.append(f"zone {zone + 1}")
        zone_of_leg.append(int(zone))
    if closed and np.any(points[-1] != base):
        points.append(base)
        names.append("transit")
        zone_of_leg.append(-1)
    return np.array(points), names, zone_of_leg
