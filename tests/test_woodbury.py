"""The O(M) Woodbury paths (`_information.woodbury_solve`, `azacc/_engine/schedule.py`) against dense
references written here: eq. (5) literal, one Jacobian row pair per measurement with the kinds'
extra columns and the full (4 + qM) information inverted; and the balanced Schur complement
I = F_ββ − G F⁻¹ Gᵀ by `jnp.linalg.solve`, with the documented identifiability test applied to it.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import azacc
from azacc._engine import schedule as _schedule
from azacc._engine.coverage import Coverage
from azacc._engine.information import covariance_from_information, kind_variances, zone_information

from .helpers import assert_gradient_matches, random_points, random_scene, rounded_scenes, scan_instants_at

REF = azacc.Reference(0.05, 200.0)
VELOCITY = np.array([0.18, -0.07])  # km/s
EPS = np.finfo(np.float64).eps


# ------------------------------------------------------------------------ dense references


def columns(kind, r, e1, e2, velocity):
    """The plot shift per unit bias at the frozen geometry (docs/model.md, section 8)."""
    return {"azimuth": r * e2, "range": e1, "gain": r * e1, "time": -np.asarray(velocity)}[kind]


def geometry(scene, point, k):
    d = np.asarray(point, np.float64) - np.asarray(scene.positions[k], np.float64)
    r = np.hypot(*d)
    e1 = d / r
    e2 = np.array([e1[1], -e1[0]])
    dk = np.column_stack([e1 * float(scene.sigma_range[k]), e2 * r * float(scene.sigma_azimuth[k])])
    return r, e1, e2, np.linalg.inv(dk @ dk.T)


def eq5_literal(scene, point, times, radar, kinds, velocity=VELOCITY):
    """Eq. (5) summed measurement by measurement, θ = (x0, y0, vx, vy) and qM bias columns; the
    bias block of the inverse, kind-major; and the scaled information's 1/tr(S⁻¹)."""
    m, q = scene.num_radars, len(kinds)
    t = np.asarray(times, np.float64) - np.mean(times)
    info = np.zeros((4 + q * m, 4 + q * m))
    for ti, k in zip(t, radar):
        r, e1, e2, w = geometry(scene, point, k)
        h = np.zeros((2, 4 + q * m))
        h[:, :2] = np.eye(2)
        h[:, 2:4] = ti * np.eye(2)
        for j, kind in enumerate(kinds):
            h[:, 4 + j * m + k] = columns(kind, r, e1, e2, velocity)
        info += h.T @ w @ h
    return dense_covariance(info, 4)


def dense_covariance(info, p):
    """Bias block of the inverse of a (p + qM) information, by the Schur complement with
    `jnp.linalg.solve`, and the documented test's 1/tr(S⁻¹) (S scaled by diag(F_ββ))."""
    f, g, a = info[:p, :p], info[p:, :p], info[p:, p:]
    schur = a - g @ np.asarray(jnp.linalg.solve(f, g.T))
    d = 1 / np.sqrt(np.diag(a))
    s = schur * d[:, None] * d[None, :]
    s_inv = np.asarray(jnp.linalg.solve(s, np.eye(len(s))))
    with np.errstate(invalid="ignore", over="ignore"):  # a singular S: LU noise or inf − inf
        trace = np.trace(s_inv)
    lowest = 1 / trace if np.isfinite(trace) and trace > 0 else 0.0  # singular: LU noise or inf
    return s_inv * d[:, None] * d[None, :], lowest


def balanced_dense(scene, point, kinds, counts, reference=None, velocity=VELOCITY):
    """The balanced zone (eq. 7): x0 and the biases, radar k weighing n_k v_k; kind-major."""
    m, q = scene.num_radars, len(kinds)
    info = np.zeros((2 + q * m, 2 + q * m))
    for k in range(m):
        if counts[k] == 0:
            continue
        r, e1, e2, w = geometry(scene, point, k)
        h = np.zeros((2, 2 + q * m))
        h[:, :2] = np.eye(2)
        for j, kind in enumerate(kinds):
            h[:, 2 + j * m + k] = columns(kind, r, e1, e2, velocity)
        info += counts[k] * h.T @ w @ h
    if reference is not None:
        info[:2, :2] += reference.weight() * np.eye(2)
    seen = np.flatnonzero(np.asarray(counts) > 0)
    if seen.size == 0:
        return np.full((q * m, q * m), np.inf), 0.0
    keep = np.concatenate([np.arange(2), 2 + (np.arange(q)[:, None] * m + seen[None, :]).ravel()])
    cov, lowest = dense_covariance(info[np.ix_(keep, keep)], 2)
    full = np.zeros((q * m, q * m))
    idx = keep[2:] - 2
    full[np.ix_(idx, idx)] = cov
    unseen = np.setdiff1d(np.arange(q * m), idx)
    full[unseen, unseen] = np.inf
    return full, lowest


def scaled_error(got, want):
    """Largest |got − want| on the scale sqrt(P_ii P_jj) of the finite entries."""
    s = np.sqrt(np.abs(np.diag(want)))
    scale = np.outer(s, s)
    finite = np.isfinite(scale)
    return np.max(np.abs(got[finite] - want[finite]) / scale[finite])


def threshold(q, m):
    return 16 * q * m * EPS


def unbalanced_schedule(rng, m, per_radar=12):
    times = np.concatenate([rng.uniform(0, 200, per_radar) + 30 * k for k in range(m)])
    return times, np.repeat(np.arange(m), per_radar)


# ----------------------------------------------------------------- exact schedules, eq. (5)


@pytest.mark.parametrize("kinds", [("azimuth",), ("range",), ("gain",)])
@pytest.mark.slow
def test_schedule_matches_eq5_literal(rng, kinds):
    scene = random_scene(rng, 4)
    times, radar = unbalanced_schedule(rng, 4)
    points = random_points(rng, scene, 12)
    got = np.asarray(_schedule.bias_covariance_schedule(scene, points, times, radar, biases=kinds))
    for p, c in zip(points, got):
        want, lowest = eq5_literal(scene, p, times, radar, kinds)
        assert lowest > 1e-6  # well identified: the comparison is meaningful
        assert scaled_error(c, want) < 1e-10


@pytest.mark.parametrize("kinds", [("azimuth", "range"), ("range", "gain"), ("azimuth", "time"), ("time",)])
@pytest.mark.slow
def test_schedule_unidentifiable_kinds_are_inf(rng, kinds):
    """At one zone, with the track estimated: a translation (azimuth + range), range against gain
    from one range, a common time offset: the dense test says singular, and so does Woodbury."""
    scene = random_scene(rng, 4)
    times, radar = unbalanced_schedule(rng, 4)
    points = random_points(rng, scene, 4)
    got = np.asarray(
        _schedule.bias_covariance_schedule(scene, points, times, radar, biases=kinds, velocity=VELOCITY)
    )
    for p, c in zip(points, got):
        _, lowest = eq5_literal(scene, p, times, radar, kinds)
        assert not lowest > threshold(len(kinds), 4)
        assert np.all(np.isposinf(c))


@pytest.mark.slow
def test_scans_with_kinds_match_eq5_at_the_scan_instants(rng):
    """Every scan detected (p_detect = 1): the scans' moments are those of the actual instants
    t_kj = φ_k + T_k (j + a_k / 2π), which eq. (5) literal sums one by one."""
    m = 4
    scene = random_scene(rng, m)
    period, phase, window = rng.uniform(4, 12, m), rng.uniform(0, 4, m), 240.0
    points = random_points(rng, scene, 6)
    for kinds in [("azimuth",), ("range",), ("gain",)]:
        cov = np.asarray(
            _schedule.bias_covariance_scans(scene, points, period, window, phase=phase, biases=kinds)
        )
        var = np.asarray(
            _schedule.scans_variances(
                scene,
                jnp.asarray(points),
                jnp.asarray(period),
                jnp.asarray(window),
                jnp.asarray(phase),
                jnp.ones(m),
                None,
                azacc.Registration(kinds),
            )
        )
        for p, c, v in zip(points, cov, var):
            times, radar = scan_instants_at(scene, p, period, window, phase)
            want, _ = eq5_literal(scene, p, times, radar, kinds)
            assert scaled_error(c, want) < 1e-9
            np.testing.assert_allclose(v, np.diag(want), rtol=1e-9)


def test_scan_map_kernel_infinite_exactly_where_the_documented_test_fails():  # the fast tier's threshold guard
    """The maps' azimuth kernel (`scans_variances`, azimuth alone) near a degenerate geometry —
    the point approaching the radars' common line — against eq. (5) literal: +inf wherever the
    documented test 1/tr(S̃⁻¹) ≤ 16 qM ε fails by a margin (4×), finite and equal wherever it passes
    by one, to 16 ε κ: κ(S̃) ≤ qM tr(S̃⁻¹) = 1/(16 ε · margin), so ε κ ≤ 1/(16 · margin)."""
    m = 4
    scene = azacc.Scene(
        positions=np.array([[0.0, 0.0], [100.0, 0.0], [250.0, 0.0], [400.0, 0.0]]),
        sigma_range=np.full(m, 0.1),
        sigma_azimuth=np.radians(np.full(m, 0.1)),
        n=np.full(m, 20.0),
    )
    period, phase, window = np.array([5.0, 7.0, 9.0, 11.0]), np.array([0.0, 1.0, 2.0, 3.0]), 300.0
    points = np.stack([np.full(29, 180.0), np.logspace(-9, -2, 29)], -1)
    got = np.asarray(
        _schedule.scans_variances(
            scene,
            jnp.asarray(points),
            jnp.asarray(period),
            jnp.asarray(window),
            jnp.asarray(phase),
            jnp.ones(m),
        )
    )
    passed = failed = 0
    for p, v in zip(points, got):
        times, radar = scan_instants_at(scene, p, period, window, phase)
        want, lowest = eq5_literal(scene, p, times, radar, ("azimuth",))
        margin = lowest / threshold(1, m)
        if margin < 1 / 4:
            assert np.all(np.isposinf(v))
            failed += 1
        elif margin > 4:
            np.testing.assert_allclose(v, np.diag(want), rtol=max(1e-9, 1 / margin))
            passed += 1
    assert passed > 10 and failed > 10


@pytest.mark.slow
def test_schedule_degenerate_points_are_inf_with_finite_gradients(rng):
    scene = random_scene(rng, 4)
    times, radar = unbalanced_schedule(rng, 4)
    on_radar = np.asarray(scene.positions[2])
    cov = np.asarray(_schedule.bias_covariance_schedule(scene, on_radar, times, radar))
    assert np.all(np.isposinf(cov))
    # A radar without measurements: every entry +inf (as documented).
    keep = radar != 1
    cov = np.asarray(_schedule.bias_covariance_schedule(scene, [40.0, 30.0], times[keep], radar[keep]))
    assert np.all(np.isposinf(cov))

    def total(positions, point):
        s = azacc.Scene(positions, scene.sigma_range, scene.sigma_azimuth, scene.n)
        c = _schedule.bias_covariance_schedule(s, point, times, radar, biases=("range",))
        d = jnp.diagonal(c)
        return jnp.sum(jnp.where(jnp.isfinite(d), d, 0))

    for point in [on_radar, np.array([33.0, -12.0])]:
        g = jax.grad(total, argnums=(0, 1))(scene.positions, jnp.asarray(point))
        assert all(np.all(np.isfinite(np.asarray(x))) for x in g)


@pytest.mark.slow
def test_schedule_gradient_matches_central_differences(rng):
    scene = random_scene(rng, 4)
    times, radar = unbalanced_schedule(rng, 4)

    def f(x):
        s = azacc.Scene(jnp.asarray(x[:8]).reshape(4, 2), scene.sigma_range, scene.sigma_azimuth, scene.n)
        c = _schedule.bias_covariance_schedule(s, jnp.asarray(x[8:]), times, radar, biases=("gain",))
        return jnp.sqrt(jnp.trace(c))

    x = np.concatenate([np.asarray(scene.positions).ravel(), [25.0, -40.0]])
    assert_gradient_matches(jax.grad(f)(jnp.asarray(x)), f, x, rtol=1e-6)


# --------------------------------------------------------- several kinds, balanced schedules


KIND_SETS = [
    ("azimuth",),
    ("range",),
    ("azimuth", "range"),
    ("azimuth", "time"),
    ("gain", "time"),
    ("range", "time"),
]


@pytest.mark.parametrize("kinds", KIND_SETS)
@pytest.mark.parametrize("transition", [None, 0.0, 15.0])
@pytest.mark.slow
def test_kinds_match_dense_schur(rng, kinds, transition):
    """bias_covariance (full matrix) and the maps' variances (kind_variances) against the dense
    balanced information with a reference sensor, without coverage, sharp and smooth coverage."""
    m = 5
    scene = random_scene(rng, m)
    if transition is not None:
        scene = azacc.Scene(
            scene.positions,
            scene.sigma_range,
            scene.sigma_azimuth,
            scene.n,
            max_range=np.full(m, 260.0),
            min_range=np.full(m, 20.0),
        )
    cover = Coverage(None, 0.0 if transition is None else transition)
    points = random_points(rng, scene, 30, min_distance_km=8.0)
    got = np.asarray(azacc.bias_covariance(scene, points, kinds, VELOCITY, REF, transition=cover.transition))
    pts = jnp.asarray(points)
    var = np.stack(
        [
            np.asarray(
                kind_variances(scene, pts[:, 0], pts[:, 1], kinds, j, jnp.asarray(VELOCITY), REF, cover)[0]
            )
            for j in range(len(kinds))
        ],
        1,
    )
    info, scale, seen, at = zone_information(
        scene, pts[:, 0], pts[:, 1], kinds, jnp.asarray(VELOCITY), REF, cover
    )
    before = np.asarray(covariance_from_information(info, scale, seen, at, m))  # the dense library path
    compared = 0
    for p, c, v, b in zip(points, got, var, before):
        r = np.hypot(*(np.asarray(scene.positions) - p).T)
        if transition is None:
            vis = np.ones(m)
        elif transition == 0:
            vis = ((r >= 20) & (r <= 260)).astype(float)
        else:
            vis = 1 / (1 + np.exp(-(r - 20) / transition)) / (1 + np.exp(-(260 - r) / transition))
        want, lowest = balanced_dense(scene, p, kinds, np.asarray(scene.n) * vis, REF)
        if not lowest > 1e3 * threshold(len(kinds), m):
            continue  # near the test's edge, rounding decides: compared in the degenerate tests
        compared += 1
        assert scaled_error(c, want) < 1e-9
        assert scaled_error(b, want) < 1e-9
        assert np.array_equal(np.isposinf(c), np.isposinf(want))
        np.testing.assert_allclose(v.ravel(), np.diag(want), rtol=1e-9)
    assert compared > 10


@pytest.mark.slow
def test_kinds_unidentifiable_sets_and_points(rng):
    """Without a reference: a common translation (azimuth + range), range against gain, a common
    time offset — +inf everywhere, as the dense test decides; with a reference the translation
    and time offset are pinned, range against gain from one range stays singular."""
    m = 4
    scene = random_scene(rng, m)
    points = random_points(rng, scene, 8)
    for kinds, reference, singular in [
        (("azimuth", "range"), None, True),
        (("range", "gain"), REF, True),
        (("azimuth", "range", "gain", "time"), REF, True),
        (("time",), None, True),
        (("azimuth", "time"), REF, False),
    ]:
        got = np.asarray(azacc.bias_covariance(scene, points, kinds, VELOCITY, reference))
        for p, c in zip(points, got):
            _, lowest = balanced_dense(scene, p, kinds, np.asarray(scene.n), reference)
            assert (not lowest > threshold(len(kinds), m)) == singular
            assert np.all(np.isposinf(c)) == singular
            assert np.all(np.isfinite(c)) == (not singular)


@pytest.mark.slow
def test_kinds_on_a_radar_collinear_and_unseen(rng):
    # Three radars on a line, the point on it: every e_1k is ±x, and a shift of the track along
    # the line is undone by the range offsets (the dense test agrees).
    scene = azacc.Scene([[0.0, 0.0], [100.0, 0.0], [250.0, 0.0]], [0.1, 0.1, 0.1], [1e-3] * 3, [30.0] * 3)
    points = np.array([[400.0, 0.0], [100.0, 0.0], [50.0, 60.0]])
    cov = np.asarray(azacc.bias_covariance(scene, points, ("range",), reference=None, velocity=None))
    _, lowest = balanced_dense(scene, points[0], ("range",), np.full(3, 30.0))
    assert not lowest > threshold(1, 3)
    assert np.all(np.isposinf(cov[0]))  # collinear
    assert np.all(np.isposinf(cov[1]))  # on a radar
    assert np.all(np.isfinite(cov[2]))
    cov = np.asarray(azacc.bias_covariance(scene, points, ("azimuth", "gain"), reference=REF))
    assert np.all(np.isposinf(cov[1])) and np.all(np.isfinite(cov[2]))
    # A radar that sees nothing (max_range): +inf variance, zero covariances, the rest as if
    # it did not exist.
    covered = azacc.Scene(
        scene.positions, scene.sigma_range, scene.sigma_azimuth, scene.n, max_range=[500.0, 500.0, 120.0]
    )
    point = np.array([50.0, 60.0])
    c = np.asarray(azacc.bias_covariance(covered, point, ("azimuth", "range"), reference=REF))
    want, _ = balanced_dense(covered, point, ("azimuth", "range"), np.array([30.0, 30.0, 0.0]), REF)
    assert np.isposinf(c[2, 2]) and np.isposinf(c[5, 5])
    assert np.all(c[2, [0, 1, 3, 4, 5]] == 0) and np.all(c[[0, 1, 3, 4], 5] == 0)
    assert scaled_error(c, want) < 1e-10


@pytest.mark.slow
def test_kinds_gradients_match_central_differences_and_stay_finite(rng):
    m = 4
    scene = random_scene(rng, m)
    kinds = ("range", "time")

    def j_range(x, transition=0.0):
        s = azacc.Scene(
            jnp.asarray(x[:8]).reshape(m, 2),
            scene.sigma_range,
            scene.sigma_azimuth,
            scene.n,
            max_range=jnp.full(m, 400.0),
        )
        return azacc.J(
            s,
            jnp.asarray(x[8:]),
            biases=kinds,
            kind="range",
            velocity=VELOCITY,
            reference=REF,
            transition=transition,
        )

    x = np.concatenate([np.asarray(scene.positions).ravel(), [30.0, 45.0]])
    assert np.isfinite(float(j_range(x)))
    assert_gradient_matches(jax.grad(j_range)(jnp.asarray(x)), j_range, x, rtol=1e-6)
    smooth = lambda x: j_range(x, 20.0)  # noqa: E731
    assert_gradient_matches(jax.grad(smooth)(jnp.asarray(x)), smooth, x, rtol=1e-6)
    # +inf on a radar and for an unidentifiable set: gradients of the finite part stay finite.
    on = np.concatenate([np.asarray(scene.positions).ravel(), np.asarray(scene.positions[1])])
    assert np.isposinf(float(j_range(on)))
    g = jax.grad(lambda x: jnp.where(jnp.isfinite(j_range(x)), j_range(x), 0))(jnp.asarray(on))
    assert np.all(np.isfinite(np.asarray(g)))

    def j_unidentifiable(x):
        s = azacc.Scene(jnp.asarray(x[:8]).reshape(m, 2), scene.sigma_range, scene.sigma_azimuth, scene.n)
        k = azacc.J_k(s, jnp.asarray(x[8:]), biases=("range", "gain"), reference=REF)
        return jnp.sum(jnp.where(jnp.isfinite(k), k, 0))

    g = jax.grad(j_unidentifiable)(jnp.asarray(x))
    assert np.all(np.isfinite(np.asarray(g)))


@pytest.mark.slow
def test_kinds_float32_agree_with_float64():
    """The float32 Woodbury path against float64 on the same rounded inputs: forming the blocks
    costs a few ε32 per entry, the small inverses magnify it by at most κ(S), so each entry on its
    scale sqrt(P_ii P_jj) agrees to c κ(S) ε32; c = 64 as in test_registration (M + 2 terms)."""
    scene32, scene64 = rounded_scenes(azacc.scenarios.novosibirsk())
    rng = np.random.default_rng(3)
    points32 = random_points(rng, scene64, 10, min_distance_km=20.0).astype(np.float32)
    points64 = points32.astype(np.float64)
    eps32 = np.finfo(np.float32).eps
    kinds = ("azimuth", "range")  # κ(S) of a few units; (range, time) reaches κ ~ 1e5: +inf in float32
    cov32 = np.asarray(azacc.bias_covariance(scene32, points32, kinds, VELOCITY.astype(np.float32), REF))
    cov64 = np.asarray(azacc.bias_covariance(scene64, points64, kinds, VELOCITY, REF))
    info64 = np.asarray(azacc.bias_information(scene64, points64, kinds, VELOCITY, REF))
    assert cov32.dtype == np.float32
    for c32, c64, i64 in zip(cov32, cov64, info64):
        d = 1 / np.sqrt(np.diag(i64))
        kappa = np.linalg.cond(i64 * d[:, None] * d[None, :])
        assert scaled_error(c32.astype(np.float64), c64) < 64 * kappa * eps32
    # Exact schedules in float32, one kind.
    times = np.linspace(0.0, 200.0, 40)
    radar = np.arange(40) % scene64.num_radars
    s32 = np.asarray(
        _schedule.bias_covariance_schedule(scene32, points32[:3], times.astype(np.float32), radar)
    )
    s64 = np.asarray(_schedule.bias_covariance_schedule(scene64, points64[:3], times, radar))
    assert s32.dtype == np.float32
    for c32, c64 in zip(s32, s64):
        assert scaled_error(c32.astype(np.float64), c64) < 1e-3  # κ(S) ≲ 1e2 here: 64 κ ε32 ≈ 8e-4


@pytest.mark.slow
def test_scans_variances_gradients(rng):
    """The maps' kernel (two passes over the radars) differentiates like the rest: against central
    differences in the scene's positions and the point, finite on a radar (+inf there)."""
    m = 4
    scene = random_scene(rng, m)
    period, phase = jnp.asarray(rng.uniform(4, 12, m)), jnp.asarray(rng.uniform(0, 4, m))

    def j_range(x):
        s = azacc.Scene(jnp.asarray(x[:8]).reshape(m, 2), scene.sigma_range, scene.sigma_azimuth, scene.n)
        v = _schedule.scans_variances(
            s,
            jnp.asarray(x[8:]),
            period,
            jnp.asarray(300.0),
            phase,
            jnp.ones(m),
            None,
            azacc.Registration("range"),
        )
        return jnp.sqrt(jnp.sum(jnp.where(jnp.isfinite(v), v, 0)))

    x = np.concatenate([np.asarray(scene.positions).ravel(), [35.0, -20.0]])
    assert_gradient_matches(jax.grad(j_range)(jnp.asarray(x)), j_range, x, rtol=1e-6)
    on = np.concatenate([np.asarray(scene.positions).ravel(), np.asarray(scene.positions[3])])
    assert float(j_range(on)) == 0  # every variance +inf
    assert np.all(np.isfinite(np.asarray(jax.grad(j_range)(jnp.asarray(on)))))


# ------------------------------------------- the value's layout and the gradient's (woodbury_blocks)


@pytest.mark.parametrize("kinds", [("azimuth", "gain"), ("range", "time")])
def test_stacked_layout_equals_the_fused_passes(rng, kinds):
    """`woodbury_blocks` takes its value from two fused passes over the radars and its gradient
    from the same solve with the blocks stacked over the radars: both layouts give the same
    variances, +inf at the same points (on a radar, beyond coverage, a degenerate set)."""
    from functools import partial

    from azacc._engine.information import fused_woodbury, stacked_woodbury, zone_block

    m = 5
    base = random_scene(rng, m)
    scene = azacc.Scene(
        base.positions, base.sigma_range, base.sigma_azimuth, base.n, max_range=np.full(m, 400.0)
    )
    points = np.concatenate(
        [random_points(rng, scene, 40, min_distance_km=5.0), np.asarray(scene.positions[:2])]
    )
    x, y = jnp.asarray(points[:, 0]), jnp.asarray(points[:, 1])
    vel = jnp.broadcast_to(jnp.asarray(VELOCITY), (x.size, 2))
    extra = [[jnp.asarray(REF.weight() if i == j else 0.0) for j in range(2)] for i in range(2)]
    degenerate = jnp.zeros(x.shape, bool)
    for transition in (0.0, 12.0):
        block = partial(zone_block, args=(scene, x, y, vel, None), kinds=kinds, transition=transition)
        fused = np.stack([np.asarray(v) for v in fused_woodbury(block, m, extra, degenerate)])
        stacked = np.stack([np.asarray(v) for v in stacked_woodbury(block, m, extra, degenerate)])
        np.testing.assert_array_equal(np.isinf(fused), np.isinf(stacked))
        assert np.isinf(fused[..., -2:]).all()  # the two points on radars
        assert np.isfinite(fused).any() and np.isinf(fused).any()  # coverage leaves some unseen
        finite = np.isfinite(fused)
        # Both layouts are held to 1e-9 of the dense reference above; between them rounding of
        # the ill-conditioned points (variances ~1e4 × the floor) reaches 1e-10.
        np.testing.assert_allclose(stacked[finite], fused[finite], rtol=1e-9)


def test_the_general_path_is_reverse_mode_only(rng):
    """As documented (docs/model.md, section 10): `jax.grad` works, `jax.jvp` is refused."""
    scene = random_scene(rng, 3)
    j = lambda p: azacc.J(scene, p, biases=("range",), reference=REF)  # noqa: E731
    point = jnp.asarray([20.0, 35.0])
    assert np.all(np.isfinite(np.asarray(jax.grad(j)(point))))
    with pytest.raises(TypeError, match="custom_vjp"):
        jax.jvp(j, (point,), (jnp.ones(2),))
