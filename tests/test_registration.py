"""Bias kinds, reference sensors and pooled zones against an independent, literal eq. (5).

The reference below is written from the paper and the kinds' table, not from azacc: one zone
centre x*, a balanced schedule (every radar's instants symmetric about 0), and for every
measurement i the 2 × (4 + qM) matrix C_i = [I₂, τ_i I₂, bias columns] with the weight
W_i = (D D ᵀ)⁻¹ of its radar frozen at x*; a reference sensor adds C = [I₂, τ I₂, 0] with
W = I₂ / σ_ref². The information is Σ_i C_iᵀ W_i C_i and the bias covariance the bias block of
its inverse.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import azacc

from .helpers import random_points

# One reference sensor for the whole file: a Reference holds Python floats, which the library's
# jitted functions take as static, so every distinct value would compile anew.
REF = azacc.Reference(sigma_position=0.03, n=40)
KINDS = ("azimuth", "range", "gain", "time")


# --------------------------------------------------------------------------- literal reference


def realistic_scene(rng, m: int, spread_km: float = 250.0) -> azacc.Scene:
    """M radars: σ_r 30–100 m, σ_A 0.03°–0.1°, integer n 20–80 (the literal sums need counts)."""
    return azacc.Scene(
        positions=rng.uniform(-spread_km, spread_km, (m, 2)),
        sigma_range=rng.uniform(0.03, 0.1, m),
        sigma_azimuth=np.radians(rng.uniform(0.03, 0.1, m)),
        n=rng.integers(20, 81, m).astype(float),
    )


def bias_column(kind: str, r: float, e1, e2, velocity):
    """The plot shift per unit bias of radar k at the zone (the kinds' table)."""
    if kind == "azimuth":
        return r * e2  # rad: the plot turns about the radar
    if kind == "range":
        return e1  # km
    if kind == "gain":
        return r * e1  # range (1 + g) r
    if kind == "time":
        return -np.asarray(velocity, dtype=np.float64)  # stamped τ late: the plot shows x(t − τ)
    raise AssertionError(kind)


def literal_plots(scene, point, kinds, velocity=None, reference=None, weight: int = 1):
    """(C_i, W_i) for every measurement of one zone, eq. (4) frozen at x*.

    Radar k measures weight × n_k times at τ = linspace(−T_k, T_k, ·) (T_k its own), the
    reference sensor weight × n_ref times: every mean instant is 0, the balance condition.
    """
    pos = np.asarray(scene.positions, np.float64)
    sr, sa, n = (np.asarray(v, np.float64) for v in (scene.sigma_range, scene.sigma_azimuth, scene.n))
    m, q = pos.shape[0], len(kinds)
    width = 4 + q * m
    cs, ws = [], []
    for k in range(m):
        d = np.asarray(point, np.float64) - pos[k]
        r = np.hypot(*d)
        e1 = d / r
        e2 = np.array([e1[1], -e1[0]])  # e1 turned clockwise (x east, y north)
        w = np.outer(e1, e1) / sr[k] ** 2 + np.outer(e2, e2) / (r * sa[k]) ** 2
        count = round(n[k] * weight)
        half = 3.0 * count + 17.0 * k  # a different span per radar; the mean is 0 regardless
        for tau in np.linspace(-half, half, count):
            c = np.zeros((2, width))
            c[:, :2] = np.eye(2)
            c[:, 2:4] = tau * np.eye(2)
            for j, kind in enumerate(kinds):
                c[:, 4 + j * m + k] = bias_column(kind, r, e1, e2, velocity)
            cs.append(c)
            ws.append(w)
    if reference is not None:
        count = round(reference.n * weight)
        for tau in np.linspace(-150.0, 150.0, count):
            c = np.zeros((2, width))
            c[:, :2] = np.eye(2)
            c[:, 2:4] = tau * np.eye(2)
            cs.append(c)
            ws.append(np.eye(2) / reference.sigma_position**2)
    return np.array(cs), np.array(ws)


def literal_information(scene, point, kinds, velocity=None, reference=None, weight: int = 1):
    """Σ_i C_iᵀ W_i C_i, (4 + qM) square: track (x0, v) first, then the biases."""
    cs, ws = literal_plots(scene, point, kinds, velocity, reference, weight)
    return np.einsum("nai,nab,nbj->ij", cs, ws, cs)


def scaled_inverse(a):
    """a⁻¹ through the equilibrated matrix D a D, D = diag(a)^(-1/2) (the units differ widely)."""
    d = 1 / np.sqrt(np.diag(a))
    return np.linalg.inv(a * d[:, None] * d[None, :]) * d[:, None] * d[None, :]


def literal_covariance(scene, point, kinds, velocity=None, reference=None):
    """The bias block of (Σ_i C_iᵀ W_i C_i)⁻¹: eq. (5)."""
    return scaled_inverse(literal_information(scene, point, kinds, velocity, reference))[4:, 4:]


def literal_bias_information(scene, point, kinds, velocity=None, reference=None, weight: int = 1):
    """The zone's bias information, its own track (x0, v) eliminated by the Schur complement."""
    a = literal_information(scene, point, kinds, velocity, reference, weight)
    return a[4:, 4:] - a[4:, :4] @ np.linalg.solve(a[:4, :4], a[:4, 4:])


def literal_pooled(scene, zones, kinds, velocities=None, reference=None, weights=None):
    """(Σ_z I(x_z))⁻¹, every zone flown by its own track."""
    weights = [1] * len(zones) if weights is None else weights
    velocities = [None] * len(zones) if velocities is None else velocities
    info = sum(
        literal_bias_information(scene, z, kinds, v, reference, w)
        for z, v, w in zip(zones, velocities, weights)
    )
    return scaled_inverse(info)


def eq8(scene, point):
    """The closed form (8): P = diag(σ_A² / n) + B K⁻¹ Bᵀ, azimuth biases, no reference."""
    pos = np.asarray(scene.positions, np.float64)
    sr, sa, n = (np.asarray(v, np.float64) for v in (scene.sigma_range, scene.sigma_azimuth, scene.n))
    d = np.asarray(point) - pos
    r = np.hypot(d[:, 0], d[:, 1])
    e1 = d / r[:, None]
    e2 = np.stack([e1[:, 1], -e1[:, 0]], -1)
    k = np.einsum("m,ma,mb->ab", n / sr**2, e1, e1)
    b = e2 / r[:, None]
    return np.diag(sa**2 / n) + b @ np.linalg.solve(k, b.T)


def scaled_error(actual, expected):
    """max |actual − expected| / sqrt(expected_ii expected_jj): every entry on its own scale."""
    actual, expected = np.asarray(actual, np.float64), np.asarray(expected, np.float64)
    assert np.all(np.isfinite(actual)), "expected a finite covariance"
    d = 1 / np.sqrt(np.diag(expected))
    return np.max(np.abs(actual - expected) * d[:, None] * d[None, :])


def random_velocity(rng, size=None):
    """Aircraft velocities, 150–280 m/s in random directions, km/s."""
    shape = () if size is None else (size,)
    speed = rng.uniform(0.15, 0.28, shape)
    heading = rng.uniform(0, 2 * np.pi, shape)
    return np.stack([speed * np.sin(heading), speed * np.cos(heading)], -1)


def zones_around(scene, directions_deg, distances_km):
    """Zones at given bearings and distances from the radars' centroid, (Z, 2) km."""
    centre = np.asarray(scene.positions).mean(0)
    a = np.radians(np.asarray(directions_deg, np.float64))
    dist = np.asarray(distances_km, np.float64)
    return centre + np.stack([dist * np.sin(a), dist * np.cos(a)], -1)


# ---------------------------------------------------------------- 1. one zone against eq. (5)


def test_literal_reference_reduces_to_the_closed_form(rng):
    # The reference itself, azimuth alone without a reference sensor: eq. (5) summed
    # measurement by measurement equals the closed form (8) on a balanced schedule.
    scene = realistic_scene(rng, 4)
    for point in random_points(rng, scene, 3, min_distance_km=30.0):
        assert scaled_error(literal_covariance(scene, point, ("azimuth",)), eq8(scene, point)) < 1e-10


@pytest.mark.parametrize("m", [2, 3, 5, 6])
def test_azimuth_without_reference_equals_literal_and_closed_form(rng, m):
    scene = realistic_scene(rng, m)
    points = random_points(rng, scene, 4, min_distance_km=30.0)
    cov = np.asarray(azacc.bias_covariance(scene, points))
    assert cov.shape == (4, m, m)
    for point, c in zip(points, cov):
        assert scaled_error(c, literal_covariance(scene, point, ("azimuth",))) < 1e-8
        assert scaled_error(c, eq8(scene, point)) < 1e-8
    # The general path (the same request through the information) agrees with the closed form.
    info = np.asarray(azacc.bias_information(scene, points))
    for point, i, c in zip(points, info, cov):
        assert scaled_error(np.linalg.inv(i), c) < 1e-8
        assert scaled_error(np.linalg.inv(literal_bias_information(scene, point, ("azimuth",))), c) < 1e-8


# (kinds, with a reference sensor, M): each identifiable at a single zone.
ONE_ZONE_CASES = [
    (("azimuth",), True, 3),
    (("range",), False, 3),
    (("gain",), False, 4),
    (("azimuth", "range"), True, 2),
    (("range", "azimuth"), True, 4),
    (("azimuth", "gain"), True, 5),
    (("gain", "azimuth"), True, 3),
    (("azimuth", "time"), True, 3),
    (("time", "azimuth"), True, 6),
    (("range", "time"), True, 2),
    (("time",), True, 4),
]


@pytest.mark.parametrize(("kinds", "with_reference", "m"), ONE_ZONE_CASES)
@pytest.mark.slow
def test_one_zone_equals_literal_eq5(rng, kinds, with_reference, m):
    scene = realistic_scene(rng, m)
    reference = REF if with_reference else None
    points = random_points(rng, scene, 3, min_distance_km=30.0)
    velocity = random_velocity(rng, 3) if "time" in kinds else None
    cov = np.asarray(azacc.bias_covariance(scene, points, kinds, velocity, reference))
    q = len(kinds)
    assert cov.shape == (3, q * m, q * m)
    info = np.asarray(azacc.bias_information(scene, points, kinds, velocity, reference))
    for i, point in enumerate(points):
        v = None if velocity is None else velocity[i]
        expected = literal_covariance(scene, point, kinds, v, reference)
        assert scaled_error(cov[i], expected) < 1e-8, (kinds, i)
        # The information itself, each entry on the scale sqrt(I_ii I_jj).
        lit = literal_bias_information(scene, point, kinds, v, reference)
        d = 1 / np.sqrt(np.diag(lit))
        assert np.max(np.abs(info[i] - lit) * d[:, None] * d[None, :]) < 1e-10


def test_kind_order_permutes_the_parameters(rng):
    # ("range", "azimuth") is ("azimuth", "range") with the two kinds' blocks swapped.
    m = 3
    scene = realistic_scene(rng, m)
    point = random_points(rng, scene, 1, min_distance_km=30.0)[0]
    ar = np.asarray(azacc.bias_covariance(scene, point, ("azimuth", "range"), reference=REF))
    ra = np.asarray(azacc.bias_covariance(scene, point, ("range", "azimuth"), reference=REF))
    perm = np.r_[m : 2 * m, 0:m]
    assert scaled_error(ra, ar[np.ix_(perm, perm)]) < 1e-12
    # The comma-separated spelling is the same request.
    same = np.asarray(azacc.bias_covariance(scene, point, "range, azimuth", reference=REF))
    assert scaled_error(same, ra) < 1e-14


def test_reference_sensor_only_improves(rng):
    # A reference sensor adds information: P without it minus P with it is positive semi-definite,
    # and the azimuth variances shrink.
    scene = realistic_scene(rng, 4)
    point = random_points(rng, scene, 1, min_distance_km=30.0)[0]
    without = np.asarray(azacc.bias_covariance(scene, point))
    with_ref = np.asarray(azacc.bias_covariance(scene, point, reference=REF))
    assert np.all(np.diag(with_ref) < np.diag(without))
    d = 1 / np.sqrt(np.diag(without))
    excess = np.linalg.eigvalsh((without - with_ref) * d[:, None] * d[None, :])
    assert excess.min() > -1e-12
    assert scaled_error(with_ref, literal_covariance(scene, point, ("azimuth",), reference=REF)) < 1e-8


# -------------------------------------------------------------------------- 2. pooled zones


# (kinds, with a reference, M, Z, velocity per zone, weights)
POOLED_CASES = [
    (("azimuth",), False, 3, 2, False, None),
    (("azimuth", "range"), False, 3, 2, False, None),
    (("azimuth", "range"), True, 4, 3, False, (2, 1, 3)),
    (("azimuth", "range", "gain"), False, 3, 3, False, None),
    (("gain", "azimuth", "range"), True, 4, 4, False, (2, 1, 3, 1)),
    (("range", "gain"), False, 2, 3, False, (1, 2, 1)),
    (("azimuth", "time"), True, 3, 3, True, None),
    (("time", "range"), True, 4, 2, True, (3, 1)),
    (("azimuth", "range", "time"), True, 3, 4, True, None),
]


@pytest.mark.parametrize(("kinds", "with_reference", "m", "z", "per_zone", "weights"), POOLED_CASES)
@pytest.mark.slow
def test_pooled_equals_sum_of_literal_informations(rng, kinds, with_reference, m, z, per_zone, weights):
    scene = realistic_scene(rng, m)
    reference = REF if with_reference else None
    zones = random_points(rng, scene, z, min_distance_km=30.0)
    velocity, velocities = None, None
    if "time" in kinds:
        velocity = random_velocity(rng, z) if per_zone else random_velocity(rng)
        velocities = list(velocity) if per_zone else [velocity] * z
    w = None if weights is None else np.asarray(weights, np.float64)
    cov = np.asarray(azacc.pooled_covariance(scene, zones, kinds, velocity, reference, weights=w))
    assert cov.shape == (len(kinds) * m,) * 2
    expected = literal_pooled(scene, zones, kinds, velocities, reference, weights)
    assert scaled_error(cov, expected) < 1e-8


def test_pooled_weights_are_repeated_zones(rng):
    # Weight 2 on a zone is the zone listed twice; a single zone is bias_covariance there.
    scene = realistic_scene(rng, 3)
    zones = random_points(rng, scene, 2, min_distance_km=30.0)
    kinds = ("azimuth", "range")
    weighted = azacc.pooled_covariance(scene, zones, kinds, reference=REF, weights=np.array([2.0, 1.0]))
    repeated = azacc.pooled_covariance(scene, zones[[0, 0, 1]], kinds, reference=REF)
    assert scaled_error(weighted, repeated) < 1e-12
    single = azacc.pooled_covariance(scene, zones[:1], kinds, reference=REF)
    assert scaled_error(single, azacc.bias_covariance(scene, zones[0], kinds, reference=REF)) < 1e-12
    # A weight of 1/2 on every zone doubles the covariance.
    half = azacc.pooled_covariance(scene, zones, kinds, reference=REF, weights=np.array([0.5, 0.5]))
    full = azacc.pooled_covariance(scene, zones, kinds, reference=REF)
    assert scaled_error(half, 2 * np.asarray(full)) < 1e-12


# ------------------------------------------------------------------------- 3. identifiability


def _all_inf(cov):
    cov = np.asarray(cov)
    return not np.isnan(cov).any() and np.all(np.isposinf(cov))


@pytest.mark.slow
def test_degeneracies_give_inf_and_their_cures_are_finite():
    scene = azacc.scenarios.novosibirsk()
    m = scene.num_radars
    zone = np.array([120.0, 160.0])
    velocity = np.array([0.2, -0.1])

    # A common translation: azimuth + range at one zone without a reference sensor…
    assert _all_inf(azacc.bias_covariance(scene, zone, ("azimuth", "range")))
    # …is fixed by a reference sensor,
    cov = np.asarray(azacc.bias_covariance(scene, zone, ("azimuth", "range"), reference=REF))
    assert cov.shape == (2 * m, 2 * m) and np.all(np.isfinite(cov)) and np.all(np.diag(cov) > 0)
    # …or by two zones in different directions, each flown by its own track.
    two = zones_around(scene, [30.0, 200.0], [180.0, 150.0])
    cov = np.asarray(azacc.pooled_covariance(scene, two, ("azimuth", "range")))
    assert np.all(np.isfinite(cov)) and np.all(np.diag(cov) > 0)

    # Range offset and gain are collinear at one zone (e1 and r e1), reference or not…
    assert _all_inf(azacc.bias_covariance(scene, zone, ("range", "gain")))
    assert _all_inf(azacc.bias_covariance(scene, zone, ("range", "gain"), reference=REF))
    # …one zone pooled is still one zone,
    assert _all_inf(azacc.pooled_covariance(scene, zone[None], ("range", "gain"), reference=REF))
    # …and zones at different ranges from every radar separate them.
    spread = zones_around(scene, [10.0, 130.0, 250.0], [60.0, 200.0, 330.0])
    pos = np.asarray(scene.positions)
    ranges = np.hypot(*(spread[:, None, :] - pos[None]).transpose(2, 0, 1))  # (Z, M)
    assert np.all(np.ptp(ranges, axis=0) > 30.0)
    cov = np.asarray(azacc.pooled_covariance(scene, spread, ("range", "gain")))
    assert np.all(np.isfinite(cov)) and np.all(np.diag(cov) > 0)

    # A time offset shared by all radars moves every plot by −τ v: a translation of the track.
    assert _all_inf(azacc.bias_covariance(scene, zone, ("time",), velocity))
    assert _all_inf(azacc.bias_covariance(scene, zone, ("azimuth", "time"), velocity))
    assert _all_inf(azacc.pooled_covariance(scene, spread, ("time",), velocity))
    # The reference sensor pins the track: azimuth + time is identifiable with it.
    cov = np.asarray(azacc.bias_covariance(scene, zone, ("azimuth", "time"), velocity, REF))
    assert np.all(np.isfinite(cov)) and np.all(np.diag(cov) > 0)
    # Batched: the inf is per point, not spread to the others.
    points = np.stack([zone, np.asarray(scene.positions)[0]])  # the second point on radar A
    cov = np.asarray(azacc.bias_covariance(scene, points, ("azimuth", "range"), reference=REF))
    assert np.all(np.isfinite(cov[0])) and _all_inf(cov[1])


def test_literal_reference_sees_the_same_degeneracies():
    # The degenerate requests above are singular in the literal eq. (5) too: the equilibrated
    # information has an eigenvalue at rounding level, while the cures leave it well away from 0.
    scene = azacc.scenarios.novosibirsk()
    zone = np.array([120.0, 160.0])
    velocity = np.array([0.2, -0.1])

    def lowest(info):
        d = 1 / np.sqrt(np.diag(info))
        return np.linalg.eigvalsh(info * d[:, None] * d[None, :]).min()

    assert lowest(literal_information(scene, zone, ("azimuth", "range"))) < 1e-12
    assert lowest(literal_information(scene, zone, ("range", "gain"), reference=REF)) < 1e-12
    assert lowest(literal_information(scene, zone, ("time",), velocity)) < 1e-12
    assert lowest(literal_information(scene, zone, ("azimuth", "range"), reference=REF)) > 1e-6
    assert lowest(literal_information(scene, zone, ("azimuth", "time"), velocity, REF)) > 1e-6


def test_request_errors():
    scene = azacc.scenarios.novosibirsk()
    zone = np.array([120.0, 160.0])
    with pytest.raises(ValueError, match="velocity"):
        azacc.bias_covariance(scene, zone, ("azimuth", "time"), reference=REF)
    with pytest.raises(ValueError, match="velocity"):
        azacc.pooled_covariance(scene, zone[None], ("time",), reference=REF)
    with pytest.raises(ValueError, match="unknown bias kind"):
        azacc.bias_covariance(scene, zone, ("azimuth", "elevation"))
    with pytest.raises(ValueError, match="unknown bias kind"):
        azacc.pooled_covariance(scene, zone[None], "azimuth,rnage")
    with pytest.raises(ValueError, match="twice"):
        azacc.bias_covariance(scene, zone, ("azimuth", "range", "azimuth"), reference=REF)
    with pytest.raises(ValueError, match="at least one"):
        azacc.bias_covariance(scene, zone, ())


# ------------------------------------------------------------------------------ 4. Monte Carlo


def test_monte_carlo_pooled_gls_reaches_the_covariance():
    """Simulate the linear plots y_i = C_i θ + e_i, e_i ~ N(0, W_i⁻¹), for azimuth + range + gain
    over 3 zones (each zone its own track x0, v), estimate θ by GLS, and compare the sample
    covariance of the bias estimates with `pooled_covariance`.

    Statistics: the error u = β̂ − β is exactly N(0, P) if P is right, with known mean 0, so
    the sample covariance is S = Σ u uᵀ / R over R trials and tr S is the mean of R independent
    copies of |u|². For u ~ N(0, P), E|u|² = tr P and Var |u|² = 2 tr(P²) (Isserlis), so the
    standard error of tr S is sqrt(2 tr(P²) / R); by the central limit theorem (R = 4000) a
    deviation beyond 5 of them has probability below 1e-6. The raw trace is dominated by the
    range offsets (km²); the trace after scaling every parameter by a fixed factor (1/√ of the
    literal variances, D u ~ N(0, D P D)) weighs every variance alike and has the same law with
    D P D in place of P. Both are checked.
    """
    rng = np.random.default_rng(11)
    scene = azacc.Scene(
        [[0.0, 0.0], [180.0, 30.0], [60.0, 210.0]],
        [0.04, 0.09, 0.06],
        np.radians([0.04, 0.09, 0.06]),
        [30, 24, 36],
    )
    kinds = ("azimuth", "range", "gain")
    m, q, z, trials = scene.num_radars, len(kinds), 3, 4000
    zones = np.array([[90.0, 80.0], [-120.0, 260.0], [300.0, -90.0]])
    qm = q * m
    width = 4 * z + qm
    blocks_c, blocks_w = [], []
    for i, point in enumerate(zones):
        cs, ws = literal_plots(scene, point, kinds)
        big = np.zeros((cs.shape[0], 2, width))
        big[:, :, 4 * i : 4 * i + 4] = cs[:, :, :4]  # this zone's own track
        big[:, :, 4 * z :] = cs[:, :, 4:]  # the biases, shared by all zones
        blocks_c.append(big)
        blocks_w.append(ws)
    cs, ws = np.concatenate(blocks_c), np.concatenate(blocks_w)
    info = np.einsum("nai,nab,nbj->ij", cs, ws, cs)
    # Noise with covariance W_i⁻¹ = L_i L_iᵀ; the estimate's error is info⁻¹ Σ C_iᵀ W_i e_i.
    chol = np.linalg.cholesky(np.linalg.inv(ws))
    noise = np.einsum("nab,tnb->tna", chol, rng.standard_normal((trials, cs.shape[0], 2)))
    score = np.einsum("nai,nab,tnb->ti", cs, ws, noise)
    d = 1 / np.sqrt(np.diag(info))
    errors = (np.linalg.solve(info * d[:, None] * d[None, :], (score * d).T).T * d)[:, 4 * z :]

    p = np.asarray(azacc.pooled_covariance(scene, zones, kinds))
    assert scaled_error(p, scaled_inverse(info)[4 * z :, 4 * z :]) < 1e-8
    sample = errors.T @ errors / trials
    standard_error = np.sqrt(2 * np.trace(p @ p) / trials)
    assert abs(np.trace(sample) - np.trace(p)) < 5 * standard_error
    s = 1 / np.sqrt(np.diag(scaled_inverse(info))[4 * z :])
    ps = p * s[:, None] * s[None, :]
    standard_error = np.sqrt(2 * np.trace(ps @ ps) / trials)
    assert abs(np.trace(sample * s[:, None] * s[None, :]) - np.trace(ps)) < 5 * standard_error
    # Each kind's own variances, the same way (the gain's are otherwise lost in the sum).
    for j in range(q):
        block = slice(j * m, (j + 1) * m)
        pb = ps[block, block]
        se = np.sqrt(2 * np.trace(pb @ pb) / trials)
        assert abs(np.trace((sample * s[:, None] * s[None, :])[block, block]) - np.trace(pb)) < 5 * se


# ------------------------------------------------------------------------------- 5. gradients


def _check_gradient(f, x, rtol=1e-5, h=1e-2):
    """jax.grad of f at x against central differences of step h km in every coordinate.

    Why h = 10 m: with a reference sensor these functions hardly move with the sites, |∇f| ≈
    4e-6 |f| per km, so the rounding noise of a difference, ≈ 2 ε |f| / (2h) ≈ 2e-16 |f| / h,
    is 5e-11 / h relative to |∇f|: 5e-9 at h = 10 m, but 5e-7 at 0.1 m and worse below.
    The truncation error h² f‴ / 6 is ≈ (h / L)² relative for geometry varying on L ≈ 100 km:
    1e-8 at 10 m. Both are far below rtol (measured: 1e-8 at 10 m). Components near 0 are held
    to rtol × 1e-3 × the largest component."""
    grad = np.asarray(jax.grad(f)(jnp.asarray(x)))
    f = jax.jit(f)  # one compiled evaluation for the 2 × 2M differences
    fd = np.zeros_like(x)
    for idx in np.ndindex(x.shape):
        up, down = x.copy(), x.copy()
        up[idx] += h
        down[idx] -= h
        fd[idx] = (float(f(jnp.asarray(up))) - float(f(jnp.asarray(down)))) / (2 * h)
    assert np.all(np.isfinite(grad))
    err = np.abs(grad - fd)
    bound = rtol * np.maximum(np.abs(fd), 1e-3 * np.abs(fd).max())
    assert np.all(err <= bound), f"worst error / bound = {np.max(err / bound):.3g}"
    # Not vacuous: the function does depend on the sites, well above the differences' noise.
    assert np.abs(fd).max() > 1e-6 * abs(float(f(jnp.asarray(x))))
    return grad


@pytest.mark.slow
def test_gradient_of_pooled_covariance_wrt_positions():
    scene = azacc.scenarios.novosibirsk()
    m = scene.num_radars
    zones = zones_around(scene, [40.0, 170.0, 290.0], [150.0, 220.0, 180.0])
    kinds = ("azimuth", "range")
    x = np.asarray(scene.positions, np.float64)

    def total_variance(p):
        cov = azacc.pooled_covariance(scene.replace(positions=p), zones, kinds, reference=REF)
        return jnp.sum(jnp.diagonal(cov))

    def azimuth_rms(p):  # rad: the root of the azimuth block's trace
        cov = azacc.pooled_covariance(scene.replace(positions=p), zones, kinds, reference=REF)
        return jnp.sqrt(jnp.trace(cov[:m, :m]))

    _check_gradient(total_variance, x)
    _check_gradient(azimuth_rms, x)

    # And the single-zone covariance (the same information, one zone) through bias_covariance.
    def single(p):
        cov = azacc.bias_covariance(scene.replace(positions=p), zones[0], kinds, reference=REF)
        return jnp.sqrt(jnp.trace(cov[:m, :m]))

    _check_gradient(single, x)


# ---------------------------------------------------------------------------------- 6. float32


@pytest.mark.slow
def test_float32_agrees_with_float64():
    """azimuth + range with a reference, float32 scene against float64 on the same (rounded)
    inputs. Forming the information costs a few ε32 per entry; the inverse of the equilibrated
    information S magnifies that by at most its condition number κ(S), so every entry of the
    covariance, on its own scale sqrt(P_ii P_jj), should agree to about c κ(S) ε32 with c a small
    constant (summation over the radars and zones, the Cholesky solve). κ(S) is computed here
    from the float64 information; c = 64 covers the accumulation of M + 2 terms per entry.
    Measured on these zones: κ(S) ≈ 1.8 and errors ≤ 4.2 κ ε32 (5e-7 .. 9e-7 of the scale)."""
    scene64 = azacc.scenarios.novosibirsk()
    fields = ("positions", "sigma_range", "sigma_azimuth", "n")
    as32 = {f: np.asarray(getattr(scene64, f), np.float32) for f in fields}
    scene32 = azacc.Scene(**as32)
    scene64 = azacc.Scene(**{f: v.astype(np.float64) for f, v in as32.items()})
    assert scene32.dtype == np.float32
    kinds = ("azimuth", "range")
    points = zones_around(scene64, [20.0, 100.0, 230.0, 320.0], [120.0, 200.0, 90.0, 260.0])
    points32 = points.astype(np.float32)
    points64 = points32.astype(np.float64)
    eps32 = np.finfo(np.float32).eps

    cov32 = np.asarray(azacc.bias_covariance(scene32, points32, kinds, reference=REF))
    cov64 = np.asarray(azacc.bias_covariance(scene64, points64, kinds, reference=REF))
    info64 = np.asarray(azacc.bias_information(scene64, points64, kinds, reference=REF))
    assert cov32.dtype == np.float32
    for c32, c64, i64 in zip(cov32, cov64, info64):
        d = 1 / np.sqrt(np.diag(i64))
        kappa = np.linalg.cond(i64 * d[:, None] * d[None, :])
        assert scaled_error(c32, c64) < 64 * kappa * eps32, (scaled_error(c32, c64), kappa)

    zones32 = points32[:3]
    p32 = np.asarray(azacc.pooled_covariance(scene32, zones32, kinds, reference=REF))
    p64 = np.asarray(azacc.pooled_covariance(scene64, zones32.astype(np.float64), kinds, reference=REF))
    pooled = info64[:3].sum(0)
    d = 1 / np.sqrt(np.diag(pooled))
    kappa = np.linalg.cond(pooled * d[:, None] * d[None, :])
    assert p32.dtype == np.float32
    assert scaled_error(p32, p64) < 64 * kappa * eps32, (scaled_error(p32, p64), kappa)

    # A harder request, azimuth + range + gain pooled without a reference: κ(S) ≈ 6e3 here, and
    # the same bound holds (measured: 0.1 κ ε32).
    kinds = ("azimuth", "range", "gain")
    zones32 = zones_around(scene64, [10.0, 130.0, 250.0], [60.0, 200.0, 330.0]).astype(np.float32)
    zones64 = zones32.astype(np.float64)
    p32 = np.asarray(azacc.pooled_covariance(scene32, zones32, kinds))
    p64 = np.asarray(azacc.pooled_covariance(scene64, zones64, kinds))
    pooled = np.asarray(azacc.bias_information(scene64, zones64, kinds)).sum(0)
    d = 1 / np.sqrt(np.diag(pooled))
    kappa = np.linalg.cond(pooled * d[:, None] * d[None, :])
    assert kappa > 100  # the bound is not met trivially by a well-conditioned case
    assert scaled_error(p32, p64) < 64 * kappa * eps32, (scaled_error(p32, p64), kappa)
