"""J and J_k: invariances, gradients, transformations, dtypes and degenerate geometry."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import azacc

from .helpers import assert_gradient_matches, random_points, random_scene


def _rotation(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def test_translation_and_rotation_leave_J_unchanged(rng):
    scene = random_scene(rng, 5)
    points = random_points(rng, scene, 50)
    j = np.asarray(azacc.J(scene, points))
    jk = np.asarray(azacc.J_k(scene, points))
    shift = rng.uniform(-500, 500, 2)
    rot = _rotation(rng.uniform(0, 2 * np.pi))
    moved = scene.replace(positions=np.asarray(scene.positions) @ rot.T + shift)
    moved_points = points @ rot.T + shift
    np.testing.assert_allclose(azacc.J(moved, moved_points), j, rtol=1e-10)
    np.testing.assert_allclose(azacc.J_k(moved, moved_points), jk, rtol=1e-10)


def test_permuting_radars_permutes_J_k(rng):
    scene = random_scene(rng, 6)
    points = random_points(rng, scene, 30)
    perm = rng.permutation(6)
    permuted = azacc.Scene(
        np.asarray(scene.positions)[perm],
        np.asarray(scene.sigma_range)[perm],
        np.asarray(scene.sigma_azimuth)[perm],
        np.asarray(scene.n)[perm],
        names=[scene.names[k] for k in perm],
    )
    np.testing.assert_allclose(
        azacc.J_k(permuted, points), np.asarray(azacc.J_k(scene, points))[:, perm], rtol=1e-12
    )
    np.testing.assert_allclose(azacc.J(permuted, points), azacc.J(scene, points), rtol=1e-12)
    cov = np.asarray(azacc.bias_covariance(scene, points))
    np.testing.assert_allclose(
        azacc.bias_covariance(permuted, points), cov[:, perm][:, :, perm], rtol=1e-12, atol=1e-24
    )


@pytest.mark.slow
def test_output_shapes_follow_the_points(rng):
    scene = random_scene(rng, 3)
    points = random_points(rng, scene, 24).reshape(2, 3, 4, 2)
    assert azacc.J(scene, points).shape == (2, 3, 4)
    assert azacc.J_k(scene, points).shape == (2, 3, 4, 3)
    assert azacc.bias_covariance(scene, points).shape == (2, 3, 4, 3, 3)
    assert azacc.J(scene, points[0, 0, 0]).shape == ()
    times, radar = np.arange(9.0), np.arange(9) % 3
    assert azacc.bias_covariance_schedule(scene, points, times, radar).shape == (2, 3, 4, 3, 3)


@pytest.mark.parametrize("field", ["positions", "sigma_range", "sigma_azimuth", "n"])
@pytest.mark.slow
def test_gradient_of_J_matches_finite_differences(rng, field):
    scene = random_scene(rng, 4)
    points = random_points(rng, scene, 7, min_distance_km=30)

    def objective(value):
        return jnp.sum(azacc.J(scene.replace(**{field: value}), points))

    grad = jax.grad(objective)(jnp.asarray(getattr(scene, field)))
    assert_gradient_matches(grad, objective, np.asarray(getattr(scene, field)))


@pytest.mark.slow
def test_gradient_of_J_k_and_covariance_wrt_points(rng):
    scene = random_scene(rng, 4)
    points = random_points(rng, scene, 5, min_distance_km=30)
    weights = rng.uniform(0.5, 2.0, (5, 4))

    def objective_jk(p):
        return jnp.sum(weights * azacc.J_k(scene, p))

    def objective_schedule(p):
        times, radar = np.linspace(0, 100, 40), np.arange(40) % 4
        return jnp.sum(
            jnp.diagonal(azacc.bias_covariance_schedule(scene, p, times, radar), axis1=-2, axis2=-1)
        )

    for f in (objective_jk, objective_schedule):
        grad = jax.grad(f)(jnp.asarray(points))
        assert_gradient_matches(grad, f, points)


def test_grad_of_whole_scene_is_a_scene(rng):
    scene = random_scene(rng, 3)
    points = random_points(rng, scene, 4)
    grad = jax.grad(lambda s: jnp.sum(azacc.J(s, points)))(scene)
    assert isinstance(grad, azacc.Scene)
    assert grad.positions.shape == (3, 2) and np.all(np.isfinite(grad.n))
    # More measurements can only help: dJ/dn < 0; and noisier azimuths hurt: dJ/dσ_A > 0.
    assert np.all(grad.n < 0) and np.all(grad.sigma_azimuth > 0) and np.all(grad.sigma_range > 0)


@pytest.mark.slow
def test_jit_vmap_and_plain_calls_agree(rng):
    scene = random_scene(rng, 4)
    points = random_points(rng, scene, 16)
    plain = np.asarray(azacc.J(scene, points))
    np.testing.assert_allclose(jax.jit(azacc.J)(scene, points), plain, rtol=1e-14)
    np.testing.assert_allclose(jax.vmap(azacc.J, in_axes=(None, 0))(scene, points), plain, rtol=1e-14)
    jk = np.asarray(azacc.J_k(scene, points))
    np.testing.assert_allclose(jax.vmap(azacc.J_k, in_axes=(None, 0))(scene, points), jk, rtol=1e-14)
    # vmap over a stack of scenes, as in a design study over sigma values.
    scales = jnp.array([0.5, 1.0, 2.0])
    stacked = jax.vmap(lambda c: scene.replace(sigma_range=c * scene.sigma_range))(scales)
    batched = jax.vmap(azacc.J, in_axes=(0, None))(stacked, points)
    for c, row in zip(scales, batched):
        np.testing.assert_allclose(
            row, azacc.J(scene.replace(sigma_range=c * scene.sigma_range), points), rtol=1e-14
        )
    cov = np.asarray(azacc.bias_covariance(scene, points))
    np.testing.assert_allclose(
        jax.vmap(azacc.bias_covariance, in_axes=(None, 0))(scene, points), cov, rtol=1e-14
    )


# float32: K's entries are sums of M rounded terms, relative error ≲ (M + 1) ε each, and
# det K = K_xx K_yy − K_xy² then carries an error ≲ (M + 1) ε (K_xx K_yy + K_xy²) ≤ (M + 1) ε (tr K)²/2,
# i.e. a relative error ≲ (M + 1) ε κ / 2 with κ = (tr K)² / det K (≥ 4; large where the radars'
# directions from the point close up). J² inherits at most that, J half of it; the numerators of
# J_k add a like amount. The documented tolerance, for J and every J_k, is therefore
# |x32 / x64 − 1| ≤ (M + 1) ε₃₂ κ (measured: at most 0.76 of it over 60 random scenes, M = 2..12).
# Where κ > 1 / (16 ε₃₂) ≈ 5e5, float32 reports K singular (J = inf).
FLOAT32_EPS = float(np.finfo(np.float32).eps)


def _kappa(scene, points):
    d = points[:, None, :] - np.asarray(scene.positions)[None]
    e1 = d / np.linalg.norm(d, axis=-1, keepdims=True)
    w = np.asarray(scene.n) / np.asarray(scene.sigma_range) ** 2
    k = np.einsum("k,pka,pkb->pab", w, e1, e1)
    return np.trace(k, axis1=1, axis2=2) ** 2 / np.linalg.det(k)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.slow
def test_float32_within_documented_tolerance_of_float64(seed):
    rng = np.random.default_rng(seed)
    scene = random_scene(rng, int(rng.integers(2, 9)))
    points = random_points(rng, scene, 400)
    kappa = _kappa(scene, points)
    points, kappa = points[kappa < 1e5], kappa[kappa < 1e5]
    scene32 = jax.tree.map(lambda a: a.astype(jnp.float32), scene)
    j32 = azacc.J(scene32, points.astype(np.float32))
    jk32 = azacc.J_k(scene32, points.astype(np.float32))
    assert j32.dtype == jnp.float32 and jk32.dtype == jnp.float32
    bound = (scene.num_radars + 1) * FLOAT32_EPS * kappa
    assert np.all(np.abs(np.asarray(j32, np.float64) / azacc.J(scene, points) - 1) <= bound)
    jk_err = np.abs(np.asarray(jk32, np.float64) / azacc.J_k(scene, points) - 1)
    assert np.all(jk_err <= bound[:, None])


def test_float32_on_the_paper_map():
    scene = azacc.scenarios.novosibirsk()
    x, y = np.arange(-100, 301, 4.0), np.arange(-100, 501, 4.0)
    points = np.stack(np.meshgrid(x, y), -1).reshape(-1, 2)
    points = points[np.all(np.abs(points[:, None] - np.asarray(scene.positions)).sum(-1) > 0, axis=1)]
    scene32 = jax.tree.map(lambda a: a.astype(jnp.float32), scene)
    err = np.abs(
        np.asarray(azacc.J(scene32, points.astype(np.float32)), np.float64) / azacc.J(scene, points) - 1
    )
    assert np.all(err <= (scene.num_radars + 1) * FLOAT32_EPS * _kappa(scene, points))


@pytest.mark.slow
def test_the_scene_dtype_rules_mixed_inputs():
    # A float32 scene with float64 points computes in float32 (no promotion error).
    scene = azacc.scenarios.novosibirsk()
    scene32 = jax.tree.map(lambda a: a.astype(jnp.float32), scene)
    points = np.array([[100.0, 100.0], [200.0, 300.0]])
    for f in (azacc.J, azacc.J_k, azacc.bias_covariance):
        out = f(scene32, points)
        assert out.dtype == jnp.float32
        np.testing.assert_allclose(out, f(scene, points), rtol=1e-5)
    times, radar = np.arange(20.0), np.arange(20) % 4
    assert azacc.bias_covariance_schedule(scene32, points, times, radar).dtype == jnp.float32
    assert azacc.evaluate_grid(scene32, np.linspace(0, 10, 3), np.linspace(0, 10, 3)).J.dtype == np.float32


def test_without_x64_everything_is_float32():
    # The tests switch x64 on; a user's default session does not. Run one in a fresh process.
    import subprocess
    import sys

    code = (
        "import numpy as np, azacc\n"
        "s = azacc.scenarios.novosibirsk()\n"
        "assert s.dtype == np.float32, s.dtype\n"
        "j = azacc.J(s, np.array([[100.0, 100.0]]))\n"
        "assert j.dtype == np.float32 and np.isfinite(j).all()\n"
        "assert azacc.Scene([[0, 0], [1, 0]], [0.1, 0.1], [1e-3, 1e-3], [10, 10]).n.dtype == np.float32\n"
        "import jax; assert not jax.config.jax_enable_x64\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr


def test_float32_near_a_radar_is_inf_or_finite_never_nan():
    scene32 = jax.tree.map(lambda a: a.astype(jnp.float32), azacc.scenarios.novosibirsk())
    offsets = np.array([0.0, 1e-12, 1e-10, 1e-6, 1e-4, 1e-2], np.float32)
    points = np.stack([225.0 + offsets, np.full_like(offsets, 33.0)], -1).astype(np.float32)
    for f in (azacc.J, azacc.J_k, azacc.bias_covariance):
        out = np.asarray(f(scene32, points))
        assert not np.isnan(out).any()
    assert np.isposinf(np.asarray(azacc.J(scene32, points))[:3]).all()


def test_dtype_follows_inputs():
    scene = azacc.Scene(
        np.float32([[0, 0], [1, 0]]), np.float32([0.1, 0.1]), np.float32([1e-3, 1e-3]), np.float32([10, 10])
    )
    assert scene.dtype == np.float32
    assert azacc.J(scene, np.float32([[0.5, 3.0]])).dtype == np.float32
    # Integer counts and positions become the default float.
    assert azacc.Scene([[0, 0], [1, 0]], [0.1, 0.1], [1e-3, 1e-3], [10, 10]).n.dtype == jnp.float64


@pytest.mark.slow
def test_degenerate_points_give_inf_never_nan():
    scene = azacc.Scene([[0.0, 0.0], [100.0, 0.0]], [0.1, 0.1], [1e-3, 1e-3], [10.0, 10.0])
    on_radar = [0.0, 0.0]
    collinear_between = [50.0, 0.0]
    collinear_beyond = [-250.0, 0.0]
    good = [50.0, 40.0]
    points = np.array([on_radar, collinear_between, collinear_beyond, good])
    j = np.asarray(azacc.J(scene, points))
    jk = np.asarray(azacc.J_k(scene, points))
    cov = np.asarray(azacc.bias_covariance(scene, points))
    times, radar = np.linspace(0, 60, 20), np.arange(20) % 2
    cov_s = np.asarray(azacc.bias_covariance_schedule(scene, points, times, radar))
    assert np.all(np.isposinf(j[:3])) and np.all(np.isposinf(jk[:3]))
    assert np.all(np.isposinf(cov[:3])) and np.all(np.isposinf(cov_s[:3]))
    assert np.all(np.isfinite(j[3])) and np.all(np.isfinite(cov[3])) and np.all(np.isfinite(cov_s[3]))
    # Gradients stay finite: the degenerate points contribute nothing, not NaN.
    grad = jax.grad(lambda s: jnp.sum(jnp.where(jnp.isfinite(j), azacc.J(s, points), 0.0)))(scene)
    assert all(np.all(np.isfinite(leaf)) for leaf in jax.tree.leaves(grad))
    gp = jax.grad(lambda p: jnp.sum(jnp.where(jnp.isfinite(j), azacc.J(scene, p), 0.0)))(jnp.asarray(points))
    assert np.all(np.isfinite(gp)) and np.all(gp[:3] == 0)


def test_radar_without_measurements_in_schedule_is_unobservable():
    scene = azacc.Scene([[0.0, 0.0], [100.0, 0.0], [0.0, 100.0]], [0.1] * 3, [1e-3] * 3, [10.0] * 3)
    times, radar = np.linspace(0, 60, 20), np.arange(20) % 2  # radar 2 never measures
    cov = np.asarray(azacc.bias_covariance_schedule(scene, np.array([[50.0, 50.0]]), times, radar))
    assert np.all(np.isposinf(cov))
