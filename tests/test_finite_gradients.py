"""Finite gradients at the boundaries: heights of zero, zero range, clipped slant ranges, the
horizon's edges (hardening, round 2). Where the exact derivative is infinite or undefined the
library documents 0; elsewhere the gradients equal central differences."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import azacc

SCENE = azacc.Scene(
    positions=[[0, 0], [150, 20], [40, 200]],
    sigma_range=[0.045, 0.12, 0.07],
    sigma_azimuth=np.radians([0.05, 0.15, 0.08]),
    n=[60, 60, 30],
    names=["A", "B", "C"],
)  # the README's scene: antenna heights 0
POINTS = np.array([[80.0, 60.0], [300.0, 300.0], [0.0, 0.0]])


def finite_tree(tree):
    return all(bool(jnp.all(jnp.isfinite(leaf))) for leaf in jax.tree.leaves(tree))


@pytest.mark.parametrize("transition", [0.0, 5.0])
@pytest.mark.parametrize("altitude", [0.0, 9.0])
@pytest.mark.slow
def test_gradients_of_j_with_a_flight_level_are_finite_at_zero_heights(altitude, transition):
    def total(scene, a):
        j = azacc.J(scene, POINTS[:2], altitude=a, transition=transition)
        return jnp.sum(jnp.where(jnp.isfinite(j), j, 0.0))

    g_scene, g_alt = jax.grad(total, argnums=(0, 1))(SCENE, altitude)
    assert finite_tree(g_scene) and bool(jnp.isfinite(g_alt))
    if altitude == 0:
        return  # every radar's horizon is 0 km there: J is at its smooth edges' extreme, only finite
    # Where the derivative exists it is the central difference (a radar's x position).
    h = 1e-4
    moved = [SCENE.replace(positions=SCENE.positions.at[1, 0].add(s)) for s in (h, -h)]
    fd = (total(moved[0], altitude) - total(moved[1], altitude)) / (2 * h)
    assert float(g_scene.positions[1, 0]) == pytest.approx(float(fd), rel=1e-5, abs=1e-12)


def test_height_gradients_match_differences_off_zero():
    scene = SCENE.replace(height=np.array([0.03, 0.05, 0.02]))
    # A point that radars 0 and 1 see near their horizons at FL30, on smooth edges, so that
    # their heights matter.
    point = np.array([[60.0, 120.0]])

    def f(h):
        return azacc.J(scene.replace(height=h), point, altitude=0.9, transition=5.0)[0]

    g = jax.grad(f)(scene.height)
    e = 1e-6
    fd = [(f(scene.height.at[k].add(e)) - f(scene.height.at[k].add(-e))) / (2 * e) for k in range(3)]
    np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-12)
    assert (np.abs(g) > 0).all()


def test_slant_and_ground_range_gradients_are_finite_everywhere():
    d_ground, d_radar, d_alt = jax.grad(azacc.slant_range, argnums=(0, 1, 2))(0.0, 0.01, 0.01)
    assert all(math.isfinite(float(v)) for v in (d_ground, d_radar, d_alt))
    # Off the cone ρ = 0 the gradient is the difference quotient.
    g = jax.grad(azacc.slant_range)(50.0, 0.01, 9.0)
    fd = (azacc.slant_range(50.0 + 1e-5, 0.01, 9.0) - azacc.slant_range(50.0 - 1e-5, 0.01, 9.0)) / 2e-5
    assert float(g) == pytest.approx(float(fd), rel=1e-7)
    # Ground range: 0 with gradient 0 where the slant range is shorter than the height difference
    # (noise near the radar) or equal to it (overhead); the inverse of slant_range elsewhere.
    for slant in (0.5, 1.0):
        value, grad = jax.value_and_grad(azacc.ground_range)(slant, 0.0, 1.0)
        assert float(value) == 0.0 and float(grad) == 0.0
    s = azacc.slant_range(120.0, 0.02, 10.0)
    assert float(azacc.ground_range(s, 0.02, 10.0)) == pytest.approx(120.0, rel=1e-12)
    g = jax.grad(azacc.ground_range)(s, 0.02, 10.0)
    assert float(g) == pytest.approx(1 / float(jax.grad(azacc.slant_range)(120.0, 0.02, 10.0)), rel=1e-9)


def test_horizon_gradient_is_the_analytic_one_off_zero_and_zero_at_zero():
    scene = SCENE.replace(height=np.array([0.0, 0.03, 0.1]))
    g = jax.jacobian(lambda h: azacc.horizon_range(scene.replace(height=h), 9.0))(scene.height)
    two_kr = 2 * (4 / 3) * 6371.0
    np.testing.assert_allclose(np.diag(g)[1:], 0.5 * np.sqrt(two_kr / scene.height[1:]), rtol=1e-12)
    assert float(g[0, 0]) == 0.0  # documented: infinite there, taken as 0


@pytest.mark.slow
def test_validation_table_never_prints_nan():
    scene = azacc.Scene(
        positions=[[0, 0], [100, 0]], sigma_range=[0.05] * 2, sigma_azimuth=np.radians([0.05] * 2), n=[60] * 2
    )
    # On the radars' baseline (J infinite) and on a radar's site.
    v = azacc.validate(scene, [[50.0, 0.0], [0.0, 0.0], [50.0, 50.0]], key=jax.random.key(0), trials=20)
    table = v.table()
    assert "nan" not in table.lower() and table.count("J = ∞") == 2
    assert np.isnan(v.ratio[:2]).all() and np.isfinite(v.ratio[2])


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_a_radar_past_its_smooth_edge_counts_out_alike_on_every_path(dtype):
    """Far outside a smooth edge v_k underflows to below 1/√(max float) (float32 first): every
    solver then counts the radar out (+inf variance, `unseen_log`), and the gradients of the
    radars that see stay finite — the general path's too (it made NaN in float32 before)."""
    scene = jax.tree.map(
        lambda a: a.astype(dtype) if hasattr(a, "astype") else a, azacc.scenarios.novosibirsk()
    )
    point = np.array([[400.0, 400.0]], dtype)  # radar A's v: 1e-23 (float32 floor 5e-20), B's 0
    general = dict(biases=("azimuth", "range"), reference=azacc.Reference(0.03, 40))
    closed = azacc.J_k(scene, point, altitude=9.0, transition=2.0)[0]
    variances = azacc.J_k(scene, point, altitude=9.0, transition=2.0, **general)[0]
    np.testing.assert_array_equal(np.isinf(variances), np.isinf(closed))
    assert np.all(np.isfinite(closed[2:])) and np.isinf(closed[:2]).all() == (dtype == np.float32)

    def f(a):
        return azacc.J(scene, point, altitude=a, transition=2.0, in_view=True, **general).sum()

    assert np.isfinite(jax.grad(f)(jnp.asarray(9.0, dtype)))
