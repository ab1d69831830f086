"""The closed form's hand-derived adjoint (criteria_flat under jax.custom_vjp) against plain
autodiff of the same forward (custom=False) and against central differences: with respect to the
points and every Scene field, with and without coverage, sharp and smooth, J in view and honest,
near radars and at infinite points; jit and vmap; the loop over more than 32 radars; float32."""

import zlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import azacc
from azacc._engine.covariance import criteria_flat
from azacc._engine.coverage import Coverage

from .helpers import assert_gradient_matches, conditioning, random_points, random_scene, visibilities

# (cover, scene has range limits): no coverage; sharp edges; smooth edges; smooth with a horizon
# (altitude: the antenna heights enter).
COVERS = {
    "none": (None, False),
    "sharp": (Coverage(None, 0.0), True),
    "smooth": (Coverage(None, 25.0), True),
    "horizon": (Coverage(9.0, 15.0), True),
}
WANTS = {"J": (True, False), "J_k": (False, True), "both": (True, True)}


def _scene(rng, m, limits: bool):
    scene = random_scene(rng, m)
    if not limits:
        return scene
    return scene.replace(
        max_range=rng.uniform(350, 700, m), min_range=rng.uniform(2, 15, m), height=rng.uniform(0.01, 0.05, m)
    )


def _points(rng, scene, count, cover=None):
    """Random points, plus: 50 m from radar 0 (near a radar), on radar 1 (+inf), one far away
    (+inf: collinear), and points straddling radar 0's edges (smooth coverage): its max_range,
    or its horizon where that is nearer (a point far beyond the real edge would have J_k² ~ 1e24,
    and a gradient entry that cancels between such terms is only known to ε times them)."""
    pos = np.asarray(scene.positions)
    special = [pos[0] + [0.03, 0.04], pos[1], [1e200, 3e199]]
    hi, lo = float(scene.max_range[0]), float(scene.min_range[0])
    if cover is not None and cover.altitude is not None:
        hi = min(hi, float(azacc.horizon_range(scene, cover.altitude)[0]))
    for r in (hi - 20, hi, hi + 30, lo + 1, lo - 1):
        if np.isfinite(r) and r > 0:
            special.append(pos[0] + r * np.array([0.6, 0.8]))
    return np.concatenate([random_points(rng, scene, count), np.array(special)])


def _loss(want, wt, wd):
    """A scalar of the criteria that every output feeds, infinite values left out."""

    def loss(trace, diagonal):
        total = 0.0
        if want[0]:
            total = total + jnp.sum(jnp.where(jnp.isfinite(trace), jnp.sqrt(trace) * wt, 0))
        if want[1]:
            total = total + jnp.sum(jnp.where(jnp.isfinite(diagonal), jnp.sqrt(diagonal) * wd, 0))
        return total

    return loss


def _objective(cover, in_view, want, wt, wd, custom):
    loss = _loss(want, wt, wd)

    def f(scene, x, y):
        trace, diagonal = criteria_flat(
            scene, x, y, cover, in_view, trace=want[0], diagonal=want[1], custom=custom
        )
        return loss(trace, diagonal)

    return f


def _assert_trees_close(a, b, rtol=1e-9, gradients=True):
    for u, v in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        u, v = np.asarray(u), np.asarray(v)
        if gradients:
            assert np.all(np.isfinite(u)), "the custom adjoint gave a non-finite gradient"
        finite = np.isfinite(v)
        scale = np.max(np.abs(v[finite])) if finite.any() else 0.0
        np.testing.assert_allclose(u, v, rtol=rtol, atol=rtol * scale)


@pytest.mark.parametrize("cover_name", list(COVERS))
@pytest.mark.parametrize("in_view", [False, True])
@pytest.mark.parametrize("want_name", list(WANTS))
@pytest.mark.slow
def test_custom_adjoint_equals_plain_autodiff(cover_name, in_view, want_name):
    # A seed of the case's own (Python's hash() of strings changes with every process).
    rng = np.random.default_rng(zlib.crc32(repr((cover_name, in_view, want_name)).encode()))
    cover, limits = COVERS[cover_name]
    want = WANTS[want_name]
    scene = _scene(rng, 5, limits)
    if limits and not in_view:  # reach wide enough that the honest J is finite at most points
        scene = scene.replace(max_range=np.asarray(scene.max_range) + 600)
    points = _points(rng, scene, 40, cover)
    if limits and not in_view:
        # The honest J_k of a point far beyond a smooth edge is astronomically large (σ²/(v n),
        # v ~ e^(−distance/width)): such points swamp the sum, and two correct derivatives of it
        # agree only to ε times them. Keep the random points within a few widths of every edge.
        edge = np.asarray(scene.max_range, float)
        if cover.altitude is not None:
            edge = np.minimum(edge, np.asarray(azacc.horizon_range(scene, cover.altitude)))
        r = np.hypot(*(points[:40, None, :] - np.asarray(scene.positions)[None]).transpose(2, 0, 1))
        near = np.all(r <= edge + 3 * cover.transition, -1)
        extra = [
            p
            for p in random_points(rng, scene, 4000)
            if np.all(np.hypot(*(p - np.asarray(scene.positions)).T) <= edge)
        ]
        points = np.concatenate([points[:40][near], np.array(extra)[: 40 - near.sum()], points[40:]])
    x, y = jnp.asarray(points[:, 0]), jnp.asarray(points[:, 1])
    # Plain autodiff forms K⁻¹CK⁻¹ before contracting it with a radar's d dᵀ, so its weight
    # gradients are only known to ε κ² (κ = cond K); where that exceeds the comparison's 1e-9 the
    # point is left out here and compared with exact arithmetic in the test below.
    known = np.finfo(float).eps * conditioning(scene, points, cover) ** 2 <= 1e-9
    wt = jnp.asarray(rng.uniform(0.5, 1.5, len(points)) * known)
    wd = jnp.asarray(rng.uniform(0.5, 1.5, (len(points), 5)) * known[:, None])
    values = [criteria_flat(scene, x, y, cover, in_view, custom=c) for c in (True, False)]
    _assert_trees_close(values[0], values[1], rtol=1e-14, gradients=False)
    trace, diagonal = (np.asarray(v) for v in values[0])
    assert np.isposinf(trace[42]) and np.all(np.isposinf(diagonal[42]))  # far away: collinear
    if not (cover_name == "sharp" and in_view):  # (inside its min_range radar 1 does not count)
        assert np.isposinf(trace[41])  # on radar 1
    assert np.isfinite(trace).sum() >= 30  # the gradients compared are real ones
    grads = [
        jax.grad(_objective(cover, in_view, want, wt, wd, c), argnums=(0, 1, 2))(scene, x, y)
        for c in (True, False)
    ]
    _assert_trees_close(grads[0], grads[1])
    d_scene, gx, gy = grads[0]
    dead = np.isposinf(trace) & np.all(np.isposinf(diagonal), -1)
    assert dead[42] and np.all(np.asarray(gx)[dead] == 0) and np.all(np.asarray(gy)[dead] == 0)
    assert np.any(np.asarray(d_scene.sigma_azimuth) != 0) and np.any(np.asarray(d_scene.positions) != 0)
    if cover_name == "smooth":
        assert np.any(np.asarray(d_scene.max_range) != 0)  # cotangents reach the edges
    if cover_name == "horizon":  # the horizon (< max_range here) is the edge: the heights move it
        assert np.any(np.asarray(d_scene.height) != 0)


def _exact_weight_gradient(scene, point, v):
    """d(tr B K⁻¹ Bᵀ)/dσ_r,j of eq. (8) at one point in exact rational arithmetic: with
    a_j = v_j n_j / (σ_r,j² r_j²), K = Σ a_j d_j d_jᵀ and b_k = rot(d_k) / r_k², the derivative
    with respect to a_j is −Σ_k (d_jᵀ K⁻¹ b_k)² (the visibilities v are taken as given)."""
    from fractions import Fraction as Q

    pos = np.asarray(scene.positions, float)
    sr, n = np.asarray(scene.sigma_range, float), np.asarray(scene.n, float)
    d = [(Q(float(point[0])) - Q(p[0]), Q(float(point[1])) - Q(p[1])) for p in pos]
    r2 = [dx * dx + dy * dy for dx, dy in d]
    a = [Q(float(v[j])) * Q(n[j]) / (Q(sr[j]) ** 2 * r2[j]) for j in range(len(d))]
    kxx = sum(a[j] * d[j][0] ** 2 for j in range(len(d)))
    kxy = sum(a[j] * d[j][0] * d[j][1] for j in range(len(d)))
    kyy = sum(a[j] * d[j][1] ** 2 for j in range(len(d)))
    det = kxx * kyy - kxy * kxy
    b = [(-dy / r2[k], dx / r2[k]) for k, (dx, dy) in enumerate(d)]
    kb = [((kyy * bx - kxy * by) / det, (kxx * by - kxy * bx) / det) for bx, by in b]  # K⁻¹ b_k
    grad = []
    for j, (dx, dy) in enumerate(d):
        da = -sum((dx * zx + dy * zy) ** 2 for zx, zy in kb)
        grad.append(float(da * a[j] * -2 / Q(sr[j])))  # ∂a_j/∂σ_r,j = −2 a_j / σ_r,j
    return np.array(grad)


@pytest.mark.parametrize("want_name", ["J", "J_k"])
@pytest.mark.slow
def test_weight_gradients_exact_where_one_radar_dominates(want_name):
    """Points at radar 0's smooth horizon that the other radars, far beyond theirs, barely see
    (v ~ 1e-9): K is nearly rank one (cond ~1e9). The honest J and J_k are finite and their
    σ_range gradients must match exact arithmetic to the ε cond K the adjoint promises; plain
    autodiff is only good to ε cond², i.e. not at all here."""
    cover = Coverage(9.0, 15.0)
    scene = azacc.Scene(
        positions=np.array([[0.0, 0.0], [-420.0, -40.0], [-380.0, 90.0], [-450.0, 150.0]]),
        sigma_range=np.array([0.05, 0.08, 0.12, 0.06]),
        sigma_azimuth=np.radians([0.05, 0.1, 0.08, 0.15]),
        n=np.array([20.0, 35.0, 50.0, 12.0]),
        max_range=np.full(4, 900.0),
        min_range=np.full(4, 3.0),
        height=np.full(4, 0.03),
    )
    hi = float(azacc.horizon_range(scene, cover.altitude)[0])
    points = np.array([(hi + dr) * np.array([0.6, 0.8]) for dr in (-20.0, 0.0, 30.0)])
    kappa = conditioning(scene, points, cover)
    assert np.all(kappa > 1e7) and np.all(np.isfinite(kappa))  # the case this test is about
    want = WANTS[want_name]

    def total(sigma_range, point, custom):
        trace, diagonal = criteria_flat(
            scene.replace(sigma_range=sigma_range),
            point[:1],
            point[1:],
            cover,
            False,
            trace=want[0],
            diagonal=want[1],
            custom=custom,
        )
        return jnp.sum(trace) if want[0] else jnp.sum(diagonal)

    v = visibilities(scene, points, cover)[0]
    for point, kap, vp in zip(points, kappa, v):
        exact = _exact_weight_gradient(scene, point, vp)
        args = (jnp.asarray(scene.sigma_range), jnp.asarray(point))
        assert np.isfinite(float(total(*args, True)))
        custom = np.asarray(jax.grad(total)(*args, True))
        plain = np.asarray(jax.grad(total)(*args, False))
        tol = 8 * np.finfo(float).eps * kap
        np.testing.assert_allclose(custom, exact, rtol=tol, atol=tol * np.max(np.abs(exact)))
        # The reason for the custom path's form: on the dominant radar's own entry (a change of
        # J along the one direction that radar fixes) plain autodiff misses by far more.
        assert abs(plain[0] - exact[0]) > 100 * abs(custom[0] - exact[0])


_FIELDS = ["positions", "sigma_range", "sigma_azimuth", "n"]


# One field perturbed at a time: the reverse pass then reduces only that field's columns.
@pytest.mark.parametrize(
    "cover_name, field",
    [("none", f) for f in _FIELDS] + [("smooth", f) for f in _FIELDS + ["max_range", "min_range"]],
)
@pytest.mark.slow
def test_custom_adjoint_matches_central_differences(cover_name, field):
    rng = np.random.default_rng(7)
    cover, limits = COVERS[cover_name]
    scene = _scene(rng, 4, limits)
    points = random_points(rng, scene, 25)
    x, y = jnp.asarray(points[:, 0]), jnp.asarray(points[:, 1])
    wt, wd = jnp.ones(len(points)), jnp.ones((len(points), 4))
    f = _objective(cover, False, (True, True), wt, wd, True)
    base = float(f(scene, x, y))
    assert np.isfinite(base) and base > 0

    def of_field(value):
        return f(scene.replace(**{field: value}), x, y)

    value = np.asarray(getattr(scene, field))
    grad = jax.grad(lambda v: of_field(v))(jnp.asarray(value))
    assert np.any(np.asarray(grad) != 0)
    assert_gradient_matches(grad, lambda v: float(of_field(jnp.asarray(v))), value, rtol=1e-5)


@pytest.mark.slow
def test_custom_adjoint_matches_central_differences_in_the_points():
    rng = np.random.default_rng(8)
    cover, limits = COVERS["smooth"]
    scene = _scene(rng, 4, limits)
    points = random_points(rng, scene, 6)
    wt, wd = jnp.ones(6), jnp.ones((6, 4))
    f = _objective(cover, True, (True, True), wt, wd, True)

    def of_points(p):
        p = jnp.asarray(p)
        return f(scene, p[:, 0], p[:, 1])

    grad = jax.grad(of_points)(jnp.asarray(points))
    assert_gradient_matches(grad, lambda p: float(of_points(p)), points, rtol=1e-5)


@pytest.mark.slow
def test_more_radars_than_the_unrolled_loop():
    rng = np.random.default_rng(9)
    m = 34  # the loops become fori_loops (_UNROLL_MAX = 32)
    scene = _scene(rng, m, True).replace(max_range=np.full(m, 400.0))
    points = random_points(rng, scene, 60)
    x, y = jnp.asarray(points[:, 0]), jnp.asarray(points[:, 1])
    wt, wd = jnp.ones(60), jnp.ones((60, m))
    for cover in (None, Coverage(None, 0.0), Coverage(None, 20.0)):
        f = [_objective(cover, True, (True, True), wt, wd, c) for c in (True, False)]
        grads = [jax.grad(g, argnums=(0, 1, 2))(scene, x, y) for g in f]
        _assert_trees_close(grads[0], grads[1])


@pytest.mark.slow
def test_public_J_gradient_uses_the_adjoint_and_agrees_with_plain(rng):
    scene = _scene(rng, 5, True)
    region = random_points(rng, scene, 30)

    def mean_j(s, custom):
        x, y = jnp.asarray(region[:, 0]), jnp.asarray(region[:, 1])
        from azacc._engine.covariance import trace_flat

        t = trace_flat(s, x, y, Coverage(None, 20.0), True, custom=custom)
        return jnp.mean(jnp.sqrt(t))

    public = jax.grad(lambda s: jnp.mean(azacc.J(s, region, transition=20.0, in_view=True)))(scene)
    plain = jax.grad(lambda s: mean_j(s, False))(scene)
    _assert_trees_close(public, plain)


@pytest.mark.slow
def test_jit_and_vmap_agree_with_plain_calls(rng):
    cover = Coverage(None, 20.0)
    scene = _scene(rng, 4, True)
    points = random_points(rng, scene, 20)
    x, y = jnp.asarray(points[:, 0]), jnp.asarray(points[:, 1])
    f = _objective(cover, False, (True, True), jnp.ones(20), jnp.ones((20, 4)), True)
    grad = jax.grad(f)
    plain = grad(scene, x, y)
    _assert_trees_close(jax.jit(grad)(scene, x, y), plain, rtol=1e-12)
    shifts = jnp.asarray(rng.uniform(-20, 20, (3, 4, 2)))
    scenes = jax.vmap(lambda d: scene.replace(positions=scene.positions + d))(shifts)
    batched = jax.vmap(grad, in_axes=(0, None, None))(scenes, x, y)
    for i in range(3):
        one = grad(scene.replace(positions=scene.positions + shifts[i]), x, y)
        _assert_trees_close(jax.tree.map(lambda a, i=i: a[i], batched), one, rtol=1e-12)


@pytest.mark.slow
def test_forward_mode_needs_the_plain_path(rng):
    scene = random_scene(rng, 3)
    x, y = jnp.asarray([10.0, 50.0]), jnp.asarray([20.0, -40.0])

    def trace(px, custom):
        return criteria_flat(scene, px, y, diagonal=False, custom=custom)[0]

    with pytest.raises(TypeError, match="forward-mode"):
        jax.jvp(lambda px: trace(px, True), (x,), (jnp.ones(2),))
    _, tangent = jax.jvp(lambda px: trace(px, False), (x,), (jnp.ones(2),))
    reverse = jax.grad(lambda px: jnp.sum(trace(px, True)))(x)
    np.testing.assert_allclose(tangent, reverse, rtol=1e-12)  # diagonal Jacobian: same numbers


@pytest.mark.slow
def test_float32_adjoint_within_its_tolerance(rng):
    """float32 against float64: the gradient of J carries the rounding of K⁻¹, about κ ε₃₂ with
    κ = (tr K)² / det K ≲ 10² for these geometries (points ≥ 5 km from the radars), so 10³ ε₃₂
    ≈ 1.2e-4 of the gradient's scale bounds it with room for the sums over 30 points."""
    cover = Coverage(None, 20.0)
    scene = _scene(rng, 4, True)
    points = random_points(rng, scene, 30)
    s32 = jax.tree.map(lambda a: a.astype(jnp.float32) if hasattr(a, "astype") else a, scene)
    out = []
    for s, dtype in ((scene, jnp.float64), (s32, jnp.float32)):
        x, y = jnp.asarray(points[:, 0], dtype), jnp.asarray(points[:, 1], dtype)
        f = _objective(cover, True, (True, True), jnp.ones(30, dtype), jnp.ones((30, 4), dtype), True)
        out.append(jax.grad(f)(s, x, y))
    tol = 1e3 * float(np.finfo(np.float32).eps)
    for a, b in zip(jax.tree.leaves(out[1]), jax.tree.leaves(out[0])):
        assert a.dtype == jnp.float32
        b = np.asarray(b)
        np.testing.assert_allclose(np.asarray(a, np.float64), b, rtol=tol, atol=tol * np.max(np.abs(b)))
