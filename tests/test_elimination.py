"""The elimination of a track (`azacc._engine.elimination`) against the Schur complement computed
literally: the dense information inverted, its bias block inverted back (plain NumPy)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from azacc._engine.covariance import SINGULAR_RTOL
from azacc._engine.elimination import eliminate, track_factor


def literal(f, n):
    """I = ((F⁻¹)_ββ)⁻¹ of a dense information F whose first n parameters are the biases."""
    return np.linalg.inv(np.linalg.inv(f)[:n, :n])


def random_information(rng, n, p, rows=60, spread=1.0):
    """A well-conditioned information HᵀH over n biases and p track parameters, the track's
    columns scaled by `spread` (units: km against km/s against 1/s)."""
    h = rng.normal(size=(rows, n + p))
    h[:, n:] *= spread
    return h.T @ h


def blocks(f, n):
    return jnp.asarray(f[:n, :n]), jnp.asarray(f[:n, n:]), jnp.asarray(f[n:, n:])


def relative(a, b):
    return np.max(np.abs(np.asarray(a) - b)) / np.max(np.abs(b))


@pytest.mark.parametrize("p", [2, 4])
@pytest.mark.parametrize("n", [1, 6, 12])
@pytest.mark.parametrize("spread", [1.0, 1e3])
def test_equals_the_literal_schur_complement(rng, p, n, spread):
    f = random_information(rng, n, p, spread=spread)
    # The literal inverse loses cond(F) ε; this conditioning is mild (cond ≲ 1e2 once equilibrated).
    assert relative(eliminate(*blocks(f, n)), literal(f, n)) < 1e-12


def test_batched_equals_one_by_one_and_jit(rng):
    f = np.stack([random_information(rng, 5, 4) for _ in range(7)])
    batch = np.asarray(
        jax.jit(eliminate)(jnp.asarray(f[:, :5, :5]), jnp.asarray(f[:, :5, 5:]), jnp.asarray(f[:, 5:, 5:]))
    )
    for b, one in zip(batch, f):
        assert relative(b, literal(one, 5)) < 1e-12
    np.testing.assert_array_equal(batch, batch.transpose(0, 2, 1))  # symmetric by construction


def test_a_track_without_information_leaves_the_bias_block():
    """A leg no radar sees, a zone outside every coverage: F_θθ = 0 and no coupling."""
    f_bb = np.diag([3.0, 0.0, 2.0])
    got = eliminate(jnp.asarray(f_bb), jnp.zeros((3, 4)), jnp.zeros((4, 4)))
    np.testing.assert_array_equal(np.asarray(got), f_bb)


def test_a_track_parameter_without_information_is_left_out(rng):
    """A zero row and column of F_θθ (a zero-length leg: no velocity information) eliminates the
    other parameters alone."""
    n = 4
    f = random_information(rng, n, 3)
    padded = np.zeros((n + 4, n + 4))
    padded[: n + 3, : n + 3] = f  # the fourth track parameter has no information, no coupling
    assert relative(eliminate(*blocks(padded, n)), literal(f, n)) < 1e-12


def test_a_singular_track_is_eliminated_by_the_pseudo_inverse_with_finite_gradients(rng):
    """A leg seen at one instant t₀: F_θθ = [[W, t₀W], [t₀W, t₀²W]] has rank 2, the coupling lies
    in its range, and the information is the generalised Schur complement F_ββ − F_βθ F_θθ⁺ F_θβ
    (the position-only elimination). The rule's ridge δ = SINGULAR_RTOL · p · ε moves the part
    in the range by about δ / λ, λ ≳ 1 / cond(W̃) the scaled range's smallest eigenvalue: the
    bound below allows that, times 10 for the rounding of the reference."""
    n, t0 = 5, 3.0
    zone = random_information(rng, n, 2)  # biases and a position
    f_bb, g, w = zone[:n, :n], zone[:n, n:], zone[n:, n:]
    f_bt = np.concatenate([g, t0 * g], 1)
    f_tt = np.block([[w, t0 * w], [t0 * w, t0 * t0 * w]])
    expected = f_bb - f_bt @ np.linalg.pinv(f_tt) @ f_bt.T
    assert relative(literal(zone, n), expected) < 1e-12  # the two references agree
    factor = track_factor(jnp.asarray(f_tt))
    assert bool(factor.singular)
    got = eliminate(jnp.asarray(f_bb), jnp.asarray(f_bt), jnp.asarray(f_tt))
    scaled_cond = np.linalg.cond(w / np.sqrt(np.outer(np.diag(w), np.diag(w))))
    assert relative(got, expected) < 10 * SINGULAR_RTOL * 4 * np.finfo(float).eps * scaled_cond
    grad = jax.grad(lambda a: jnp.sum(eliminate(jnp.asarray(f_bb), jnp.asarray(f_bt), a)))(jnp.asarray(f_tt))
    assert np.all(np.isfinite(np.asarray(grad)))
    # A regular track is factored as it is: not lifted.
    assert not bool(track_factor(jnp.asarray(random_information(rng, 0, 4))).singular)


def test_gradient_matches_central_differences(rng):
    n, p = 3, 4
    f = random_information(rng, n, p)
    direction = rng.normal(size=(n + p, n + p))
    direction = direction + direction.T

    def value(t):
        g = f + t * direction
        return float(jnp.sum(eliminate(*blocks(g, n)) ** 2))

    def traced(t):
        g = jnp.asarray(f) + t * jnp.asarray(direction)
        return jnp.sum(eliminate(g[:n, :n], g[:n, n:], g[n:, n:]) ** 2)

    h = 1e-5
    numeric = (value(h) - value(-h)) / (2 * h)
    np.testing.assert_allclose(float(jax.grad(traced)(0.0)), numeric, rtol=1e-7)


def test_damped_factor_solves_the_marquardt_system(rng):
    """`track_factor(F, μ)` solves (F + μ diag F) x = b, the estimator's damped leg block."""
    f = random_information(rng, 0, 4, spread=30.0)
    b = rng.normal(size=(4, 3))
    for mu in (0.0, 1e-3, 10.0):
        got = track_factor(jnp.asarray(f), mu).solve(jnp.asarray(b))
        expected = np.linalg.solve(f + mu * np.diag(np.diag(f)), b)
        assert relative(got, expected) < 1e-12
