"""The coverage model's interface (`azacc._engine.coverage`): the annulus's visibility slopes
(its pullback of ln v) against finite differences of ln v, a line's pieces against points sampled along it, reach
against the visibility there, and a second model written in the test, which the closed form's
kernels and their custom adjoint take without a change."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import azacc
from azacc._engine.covariance import criteria_flat
from azacc._engine.coverage import (
    AbstractCoverage,
    Annulus,
    Coverage,
    CoverageModel,
    Sight,
    VisibilityTerms,
    line_pieces,
    line_through,
    reach,
    seen_at,
)

from .helpers import random_points, random_scene


def _covered(rng, m=5):
    return random_scene(rng, m).replace(
        max_range=rng.uniform(150, 400, m), min_range=rng.uniform(5, 30, m), height=rng.uniform(0.01, 0.05, m)
    )


def test_annulus_slopes_are_the_derivatives_of_ln_v():
    rng = np.random.default_rng(0)
    model = Annulus(6.0)
    lo, hi = 20.0, 150.0
    r = np.concatenate([rng.uniform(5, 60, 20), rng.uniform(120, 180, 20)])
    angle = rng.uniform(0, 2 * np.pi, r.size)
    dx, dy = r * np.cos(angle), r * np.sin(angle)

    def log_v(dx, dy, lo, hi):
        return np.log(np.asarray(model.visibility((lo, hi), dx, dy, dx * dx + dy * dy)))

    terms = model.terms(
        (jnp.asarray(lo), jnp.asarray(hi)), dx, dy, jnp.asarray(dx * dx + dy * dy), slopes=True
    )
    gx, gy, (glo, ghi) = terms.pullback(1.0)  # a unit cotangent: the slopes themselves
    gx, gy, glo, ghi = (np.asarray(g) for g in (gx, gy, glo, ghi))
    h = 1e-5  # central differences: error O(h²) ≈ 1e-10 against slopes of order 1/w
    fd = [
        (log_v(dx + h, dy, lo, hi) - log_v(dx - h, dy, lo, hi)) / (2 * h),
        (log_v(dx, dy + h, lo, hi) - log_v(dx, dy - h, lo, hi)) / (2 * h),
        (log_v(dx, dy, lo + h, hi) - log_v(dx, dy, lo - h, hi)) / (2 * h),
        (log_v(dx, dy, lo, hi + h) - log_v(dx, dy, lo, hi - h)) / (2 * h),
    ]
    for slope, diff in zip((gx, gy, glo, ghi), fd):
        np.testing.assert_allclose(slope, diff, rtol=1e-6, atol=1e-9)
    # 1 / v is v's inverse, and exact where v itself underflows
    np.testing.assert_allclose(np.asarray(terms.inverse) * np.asarray(terms.v), 1, rtol=1e-13)
    far = model.terms((jnp.asarray(lo), jnp.asarray(hi)), 0.0, 5000.0, jnp.asarray(5000.0**2))
    assert bool(far.unseen) and float(far.inverse) == 1


def test_sharp_annulus_has_no_slopes_and_counts_v_zero_unseen():
    terms = Annulus(0.0).terms(
        (jnp.asarray(10.0), jnp.asarray(100.0)), 0.0, 0.0, jnp.array([25.0, 400.0, 1e4, 2e4])
    )
    np.testing.assert_array_equal(terms.v, [0, 1, 1, 0])
    np.testing.assert_array_equal(terms.unseen, [True, False, False, True])
    assert terms.pullback is None and isinstance(terms, VisibilityTerms)


@pytest.mark.parametrize("altitude", [None, 3.0])
def test_line_pieces_match_points_sampled_along_the_line(altitude):
    rng = np.random.default_rng(1)
    scene = _covered(rng, 6)
    cover = Coverage(altitude)
    sight = cover.sight(scene)
    for _ in range(12):
        start, end = rng.uniform(-400, 400, (2, 2))
        line = line_through(scene, jnp.asarray(start), jnp.asarray(end))
        s0, s1, seen = (np.asarray(a) for a in line_pieces(sight, line))
        length = float(line.length)
        np.testing.assert_allclose(s0[:, 0], 0, atol=0)
        np.testing.assert_allclose(s1[:, -1], length, rtol=1e-15)
        s = np.linspace(0, length, 4001)
        points = start + s[:, None] * (end - start) / length
        brute = seen_at(scene, points, cover)  # (samples, M)
        for k in range(scene.num_radars):
            piece = np.clip(np.searchsorted(s1[k], s), 0, s1.shape[1] - 1)
            near_break = np.min(np.abs(s[:, None] - s1[k][None, :]), -1) < 1e-6 * (1 + length)
            np.testing.assert_array_equal(seen[k, piece][~near_break], brute[~near_break, k])


def test_reach_is_where_the_visibility_has_fallen_below_rounding():
    rng = np.random.default_rng(2)
    scene = _covered(rng, 4)
    cover = Coverage(3.0, 2.0)
    far = reach(scene, cover)
    hi = cover.sight(scene).edges[1]
    np.testing.assert_array_equal(far, np.asarray(hi, np.float64) + 80.0)
    np.testing.assert_array_equal(reach(scene, Coverage(3.0)), np.asarray(hi, np.float64))
    for k in range(scene.num_radars):
        v = azacc._engine.coverage.visibility(scene, k, jnp.asarray(far[k] ** 2), cover)
        assert float(v) < 1e-17


# A second coverage model, written here: a disc of radius `radius` about each radar with a
# logistic edge of width 5 km, its one edge a field of the coverage. Nothing in the library
# changes to take it.
@dataclasses.dataclass(frozen=True)
class _Disc(CoverageModel):
    width: float = 5.0

    @property
    def smooth(self):
        return True

    def sees(self, edges, dx, dy, r2):
        return r2 <= edges[0] ** 2

    def terms(self, edges, dx, dy, r2, slopes=False):
        (hi,) = edges
        r = jnp.sqrt(r2 + jnp.finfo(r2.dtype).tiny)
        z = (hi - r) / self.width
        s = jax.nn.softplus(-z)
        unseen = s >= azacc._engine.coverage.unseen_log(r2.dtype)
        terms = VisibilityTerms(jax.nn.sigmoid(z), jnp.exp(jnp.where(unseen, 0, s)), unseen)
        if not slopes:
            return terms
        c = jax.nn.sigmoid(-z) / self.width
        return terms._replace(pullback=lambda g: (-g * c / r * dx, -g * c / r * dy, (g * c,)))

    def crossings(self, edges, line):
        raise NotImplementedError

    def sees_along(self, edges, line, s):
        raise NotImplementedError

    def reach(self, edges):
        return np.asarray(edges[0], np.float64) + 40 * self.width


class _DiscCoverage(AbstractCoverage):
    def __init__(self, radius):
        self.radius = radius

    def sees_everywhere(self, scene):
        return False

    def sight(self, scene, host=False):
        return Sight(_Disc(), (jnp.broadcast_to(jnp.asarray(self.radius, scene.dtype), (scene.num_radars,)),))


@pytest.mark.parametrize("in_view", [False, True])
def test_a_second_model_runs_the_kernels_and_their_adjoint(in_view):
    rng = np.random.default_rng(4)
    scene = random_scene(rng, 4, spread_km=150.0)
    points = jnp.asarray(random_points(rng, scene, 40))
    x, y = points[:, 0], points[:, 1]
    # The same disc as an annulus: no blind zone, max_range = radius.
    radius = 200.0  # the points straddle the edge
    annulus = scene.replace(max_range=np.full(4, radius))
    ours = criteria_flat(scene, x, y, _DiscCoverage(radius), in_view)
    theirs = criteria_flat(annulus, x, y, Coverage(None, 5.0), in_view)
    for a, b in zip(ours, theirs):
        np.testing.assert_allclose(a, b, rtol=1e-13)

    def f(positions, radius, custom):
        t, d = criteria_flat(
            scene.replace(positions=positions), x, y, _DiscCoverage(radius), in_view, custom=custom
        )
        return jnp.sum(jnp.where(jnp.isfinite(t), t, 0)) + jnp.sum(jnp.where(jnp.isfinite(d), d, 0))

    custom = jax.grad(f, argnums=(0, 1))(scene.positions, jnp.asarray(radius), True)
    plain = jax.grad(f, argnums=(0, 1))(scene.positions, jnp.asarray(radius), False)
    for a, b in zip(custom, plain):
        np.testing.assert_allclose(a, b, rtol=1e-9)
    assert float(custom[1]) != 0
