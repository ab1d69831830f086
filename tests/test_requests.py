"""The typed question (`Registration`, `Criterion`, the one solver selector) and every design
function asked about range, gain and time biases and with a reference sensor, against eq. (5)
written literally here, finite differences of it, and brute force.

The literal reference: at a zone x* on a balanced schedule (eq. 7) the track's velocity
decouples, so the information on (x_0, β) is Σ_k n_k Ĉ_kᵀ W_k Ĉ_k with Ĉ_k = [I₂, radar k's bias
columns], W_k = (D_k D_kᵀ)⁻¹ frozen at x*, plus (n_ref / σ_ref²) on the x_0 block for a reference
sensor; P is the bias block of its inverse. It is continuous in n, σ and the sites, so finite
differences of it check the library's gradients.
"""

import re
from pathlib import Path

import jax
import numpy as np
import pytest

import azacc
from azacc._engine.criterion import criterion_of
from azacc._engine.requests import Solver, select_solver

from .test_registration import REF

ROOT = Path(__file__).resolve().parents[1]


def literal_covariance(positions, sigma_range, sigma_azimuth, n, point, kinds, velocity=None, reference=None):
    """The bias block of the zone's information inverse, written from the paper (see above)."""
    m, q = len(positions), len(kinds)
    info = np.zeros((2 + q * m, 2 + q * m))
    for k in range(m):
        d = np.asarray(point, float) - positions[k]
        r = np.hypot(*d)
        e1 = d / r
        e2 = np.array([e1[1], -e1[0]])
        w = np.outer(e1, e1) / sigma_range[k] ** 2 + np.outer(e2, e2) / (r * sigma_azimuth[k]) ** 2
        c = np.zeros((2, 2 + q * m))
        c[:, :2] = np.eye(2)
        for j, kind in enumerate(kinds):
            c[:, 2 + j * m + k] = {
                "azimuth": r * e2,
                "range": e1,
                "gain": r * e1,
                "time": -np.asarray(velocity if velocity is not None else (0.0, 0.0), float),
            }[kind]
        info += n[k] * c.T @ w @ c
    if reference is not None:
        info[:2, :2] += reference.n / reference.sigma_position**2 * np.eye(2)
    d = 1 / np.sqrt(np.diag(info))
    return (np.linalg.inv(info * d[:, None] * d[None, :]) * d[:, None] * d[None, :])[2:, 2:]


def literal_J(fields, point, kinds, kind, radar=None, reference=None, velocity=None):
    """J (radar None) or J_k of `kind` from the literal covariance; fields = (positions, σ_r, σ_A, n)."""
    m = len(fields[0])
    p = literal_covariance(*fields, point, kinds, velocity, reference)
    j = kinds.index(kind)
    block = np.diag(p)[j * m : (j + 1) * m]
    return float(np.sqrt(block.sum() if radar is None else block[radar]))


def fields_of(scene):
    return tuple(
        np.asarray(v, float) for v in (scene.positions, scene.sigma_range, scene.sigma_azimuth, scene.n)
    )


def literal_mean(scene_fields, region, kinds, kind, radar=None, reference=None):
    return float(np.mean([literal_J(scene_fields, p, kinds, kind, radar, reference) for p in region]))


@pytest.fixture(scope="module")
def scene():
    return azacc.Scene(
        positions=np.array([[0.0, 0.0], [180.0, 30.0], [60.0, 170.0]]),
        sigma_range=np.array([0.05, 0.08, 0.06]),
        sigma_azimuth=np.radians([0.05, 0.08, 0.06]),
        n=np.array([40.0, 55.0, 30.0]),
        names=("A", "B", "C"),
    )


REGION = np.array([[70.0, 60.0], [95.0, 80.0], [60.0, 95.0], [110.0, 50.0]])
GAIN = azacc.Registration(("azimuth", "gain"), reference=REF)


# --------------------------------------------------------------------------- the request types


def test_registration_is_checked_when_built():
    with pytest.raises(ValueError, match="velocity"):
        azacc.Registration(("azimuth", "time"))
    with pytest.raises(ValueError, match="unknown bias kind"):
        azacc.Registration(("azimuth", "elevation"))
    with pytest.raises(ValueError, match="twice"):
        azacc.Registration("range,range")
    with pytest.raises(ValueError, match="finite"):
        azacc.Registration("time", velocity=(np.nan, 0.2))
    with pytest.raises(ValueError, match="shape"):
        azacc.Registration("time", velocity=0.2)
    with pytest.raises(ValueError, match=r"azacc\.Reference"):
        azacc.Registration(reference=(0.03, 40))
    reg = azacc.Registration("azimuth,range", reference=REF)
    assert reg.kinds == ("azimuth", "range") and "reference σ 30 m" in repr(reg)
    with pytest.raises(ValueError, match="not both"):
        azacc.J(azacc.scenarios.novosibirsk(), [100.0, 100.0], registration=reg, biases=("range",))


@pytest.mark.parametrize(
    "text, expected",
    [
        (None, azacc.Criterion()),
        ("J", azacc.Criterion("J")),
        ("J:range", azacc.Criterion("J", "range")),
        ("range", azacc.Criterion("J", "range")),
        ("J_view:gain", azacc.Criterion("J_view", "gain")),
        ("J_k=B", azacc.Criterion("J_k", radar="B")),
        ("J_k:time=B", azacc.Criterion("J_k", "time", "B")),
        ("worst", azacc.Criterion("worst")),
        ("worst:range", azacc.Criterion("worst", "range")),
    ],
)
def test_one_criterion_grammar(text, expected):
    parsed = azacc.Criterion.parse(text)
    assert parsed == expected
    assert azacc.Criterion.parse(str(parsed)) == parsed  # its text reads back


@pytest.mark.parametrize("text", ["J_k", "J:", "J_k:range", "J=B", "worst:", "elevation", "J:elevation", 3])
def test_criterion_grammar_refuses(text):
    with pytest.raises(ValueError, match="criterion"):
        azacc.Criterion.parse(text)


def test_the_older_keywords_make_the_same_criterion():
    assert criterion_of(None, "B") == azacc.Criterion("J_k", radar="B")
    assert criterion_of("range", "B") == azacc.Criterion("J_k", "range", "B")
    assert criterion_of(None, None, True) == azacc.Criterion("J_view")
    with pytest.raises(ValueError, match="over several radars: do not also name"):
        criterion_of("worst", "B")
    with pytest.raises(ValueError, match="names its radar: do not also name"):
        criterion_of("J_k=A", "B")


def test_the_selector():
    assert select_solver(azacc.Registration()) is Solver.CLOSED_FORM
    assert select_solver(azacc.Registration(reference=REF)) is Solver.WOODBURY
    assert select_solver(azacc.Registration("range")) is Solver.WOODBURY
    scans = azacc.Scans(5.0, 600.0)
    instants = azacc.Instants(np.arange(6.0), np.arange(6) % 3)
    assert select_solver(azacc.Registration(), azacc.Balanced()) is Solver.CLOSED_FORM
    assert select_solver(azacc.Registration(), scans) is Solver.SCAN_AZIMUTH
    assert select_solver(azacc.Registration("gain"), scans) is Solver.SCAN_WOODBURY
    assert select_solver(azacc.Registration(), instants) is Solver.SCAN_WOODBURY
    for schedule in (scans, instants):
        with pytest.raises(ValueError, match="takes no reference sensor"):
            select_solver(azacc.Registration(reference=REF), schedule)
    with pytest.raises(ValueError, match="needs its observation window"):
        select_solver(azacc.Registration(), azacc.Scans(5.0))
    with pytest.raises(ValueError, match=r"schedule must be azacc\.Balanced"):
        select_solver(azacc.Registration(), "scans")


def test_no_module_but_the_selector_compares_kind_tuples():
    pattern = re.compile(r"[!=]= \(\"azimuth\",\)")
    hits = [
        str(path.relative_to(ROOT))
        for path in sorted((ROOT / "azacc").rglob("*.py"))
        if pattern.search(path.read_text())
        and path.relative_to(ROOT).as_posix() != "azacc/_engine/requests.py"
    ]
    assert hits == []


# ------------------------------------------------------- the design functions, against eq. (5)


def test_region_objective_and_J_k_equal_literal_eq5(scene):
    fields = fields_of(scene)
    for criterion, kind, radar in (
        ("J:gain", "gain", None),
        ("J_k:gain=B", "gain", 1),
        ("J", "azimuth", None),
    ):
        got = float(azacc.region_objective(scene, REGION, registration=GAIN, criterion=criterion))
        want = literal_mean(fields, REGION, GAIN.kinds, kind, radar, REF)
        assert got == pytest.approx(want, rel=1e-9)


def test_sensitivities_of_a_gain_study_equal_finite_differences_of_eq5(scene):
    fields = fields_of(scene)
    s = azacc.sensitivities(scene, REGION, registration=GAIN, criterion="J:gain")
    assert s.kind == "gain" and "ppm" in s.table()
    assert s.value == pytest.approx(literal_mean(fields, REGION, GAIN.kinds, "gain", None, REF), rel=1e-9)

    def objective(i, k, step, component=None):
        changed = [f.copy() for f in fields]
        if component is None:
            changed[i][k] += step
        else:
            changed[i][k, component] += step
        return literal_mean(changed, REGION, GAIN.kinds, "gain", None, REF)

    grads = [
        np.asarray(s.gradient.positions),
        np.asarray(s.gradient.sigma_range),
        None,
        np.asarray(s.gradient.n),
    ]
    for i, name in ((0, "positions"), (1, "sigma_range"), (3, "n")):
        for k in range(scene.num_radars):
            for c in (0, 1) if i == 0 else (None,):
                h = 1e-4 * (1.0 if i == 0 else float(fields[i][k]))
                fd = (objective(i, k, h, c) - objective(i, k, -h, c)) / (2 * h)
                got = grads[i][k] if c is None else grads[i][k, c]
                # central differences: truncation O(h²) and rounding ε J / h, both ≪ 1e-5 relative
                assert got == pytest.approx(fd, rel=1e-5, abs=1e-7 * abs(s.value)), (name, k, c)
    # recomputed what-ifs: the literal with σ_range halved
    halved = [f.copy() for f in fields]
    halved[1][2] *= 0.5
    assert s.halve_sigma_range[2] == pytest.approx(
        literal_mean(halved, REGION, GAIN.kinds, "gain", None, REF), rel=1e-9
    )


def test_sweep_of_a_range_study_equals_eq5(scene):
    reg = azacc.Registration(("range",), reference=REF)
    values = np.array([0.02, 0.05, 0.1])
    sw = azacc.sweep(scene, REGION, "sigma_range", "C", values, registration=reg, criterion="J_k=A")
    fields = fields_of(scene)
    for v, got in zip(values, sw.objective):
        changed = [f.copy() for f in fields]
        changed[1][2] = v
        assert got == pytest.approx(literal_mean(changed, REGION, reg.kinds, "range", 0, REF), rel=1e-9)
    assert " m" in sw.table() and "J_k (radar A)" in sw.table()


def test_worst_is_refused_where_one_zone_is_asked(scene):
    with pytest.raises(ValueError, match="campaign"):
        azacc.region_objective(scene, REGION, criterion="worst")
    with pytest.raises(ValueError, match="not among"):
        azacc.region_objective(scene, REGION, registration=GAIN, criterion="J:range")


@pytest.mark.slow
def test_optimise_sites_for_a_gain_registration_with_a_reference_equals_brute_force(scene):
    bounds = (130.0, 260.0, -60.0, 40.0)  # no region point in it: a radar there has J = +inf
    xs, ys = np.linspace(*bounds[:2], 33), np.linspace(*bounds[2:], 33)
    fields = fields_of(scene)

    def at(site):
        moved = [f.copy() for f in fields]
        moved[0][1] = site
        return literal_mean(moved, REGION, GAIN.kinds, "azimuth", None, REF)

    grid = np.array([[at(np.array([x, y])) for x in xs] for y in ys])
    iy, ix = np.unravel_index(np.argmin(grid), grid.shape)
    result = azacc.optimise_sites(scene, "B", bounds, REGION, registration=GAIN, starts=8, max_steps=150)
    landscape = azacc.site_landscape(scene, "B", xs, ys, REGION, registration=GAIN)
    np.testing.assert_allclose(landscape, grid, rtol=1e-9)
    assert result.success
    # The optimum is no worse than the best grid node, and lies within a grid step of it (or at
    # a node's value: a flat valley).
    assert result.value <= grid[iy, ix] * (1 + 1e-6)
    assert result.value == pytest.approx(at(np.asarray(result.scene.positions)[1]), rel=1e-9)
    step = xs[1] - xs[0]
    assert np.hypot(*(np.asarray(result.scene.positions)[1] - [xs[ix], ys[iy]])) < 2 * step


@pytest.mark.slow
def test_optimise_zone_for_gain_biases_equals_brute_force(scene):
    bounds = (40.0, 140.0, 30.0, 130.0)
    xs, ys = np.linspace(*bounds[:2], 41), np.linspace(*bounds[2:], 41)
    fields = fields_of(scene)
    grid = np.array([[literal_J(fields, (x, y), GAIN.kinds, "gain", 2, REF) for x in xs] for y in ys])
    result = azacc.optimise_zone(scene, bounds, registration=GAIN, criterion="J_k:gain=C", starts=6)
    assert result.success
    assert result.value <= grid.min() * (1 + 1e-6)
    assert result.value == pytest.approx(
        literal_J(fields, result.point, GAIN.kinds, "gain", 2, REF), rel=1e-9
    )


# ------------------------------------------------------------------------------------- maps


KIND_SETS = [
    azacc.Registration(),
    azacc.Registration(("azimuth", "gain"), reference=REF),
    azacc.Registration(("range",)),
    azacc.Registration(("time",), velocity=(0.2, -0.1), reference=REF),
]


@pytest.mark.parametrize("registration", KIND_SETS, ids=lambda r: "+".join(r.kinds))
def test_stream_grid_equals_evaluate_grid_for_every_kind_set(scene, registration, tmp_path):
    xr = pytest.importorskip("xarray")
    pytest.importorskip("zarr")
    x, y = np.linspace(20.0, 150.0, 7), np.linspace(10.0, 140.0, 5)
    kind = registration.kinds[-1]
    grid = azacc.evaluate_grid(scene, x, y, registration=registration, kind=kind, tile_points=16)
    store = azacc.stream_grid(
        scene, x, y, tmp_path / "m.zarr", per_radar=True, registration=registration, kind=kind, tile_points=16
    )
    data = xr.open_zarr(store.path)
    shown = azacc.KINDS[kind].display_factor if kind != "azimuth" else 1.0
    np.testing.assert_allclose(data["J"].values, grid.J * shown, rtol=1e-12)
    np.testing.assert_allclose(data["J_k"].values, grid.J_k * shown, rtol=1e-12)
    assert data.attrs["kind"] == kind and data.attrs["biases"] == list(registration.kinds)
    fields = fields_of(scene)
    for iy, ix in ((0, 0), (2, 3), (4, 6)):
        want = literal_J(
            fields,
            (x[ix], y[iy]),
            registration.kinds,
            kind,
            None,
            registration.reference,
            None if registration.velocity is None else np.asarray(registration.velocity),
        )
        assert grid.J[iy, ix] == pytest.approx(want, rel=1e-9)


@pytest.mark.parametrize("kinds", [("range",), ("gain",), ("azimuth", "range")])
def test_scans_map_of_other_kinds_equals_bias_covariance_scans(scene, kinds):
    x, y = np.linspace(30.0, 150.0, 4), np.linspace(20.0, 140.0, 3)
    scans = azacc.Scans(np.array([4.0, 5.0, 6.0]), window=120.0, phase=np.array([0.0, 1.3, 2.1]))
    reg = azacc.Registration(kinds)
    grid = azacc.evaluate_grid(scene, x, y, scans=scans, registration=reg, kind=kinds[-1])
    points = np.stack(np.meshgrid(x, y), -1)
    p = azacc.bias_covariance_scans(
        scene, points, scans.scan_period, scans.window, phase=scans.phase, registration=reg
    )
    m = scene.num_radars
    j = len(kinds) - 1
    sigma = np.sqrt(np.diagonal(np.asarray(p), axis1=-2, axis2=-1))[..., j * m : (j + 1) * m]
    np.testing.assert_allclose(grid.J_k, sigma, rtol=1e-9)
    np.testing.assert_allclose(grid.J, np.sqrt(np.sum(sigma**2, -1)), rtol=1e-9)
    assert np.isfinite(grid.J).all() == (kinds != ("azimuth", "range"))  # that pair: no zone alone


def test_a_registration_is_a_pytree_gradients_flow_into_its_velocity(scene):
    # A Registration is a pytree: J under jax.grad through the velocity of a time registration.
    reg = azacc.Registration(("time",), velocity=np.array([0.2, -0.1]), reference=REF)

    def j_of(v):
        return azacc.J(
            scene, REGION[0], registration=azacc.Registration(("time",), velocity=v, reference=REF)
        )

    g = jax.grad(j_of)(np.array([0.2, -0.1]))
    h = 1e-6
    fd = [
        (
            j_of(np.array([0.2 + h * (i == 0), -0.1 + h * (i == 1)]))
            - j_of(np.array([0.2 - h * (i == 0), -0.1 - h * (i == 1)]))
        )
        / (2 * h)
        for i in range(2)
    ]
    np.testing.assert_allclose(g, fd, rtol=1e-5)
    assert float(azacc.J(scene, REGION[0], registration=reg)) == pytest.approx(
        literal_J(fields_of(scene), REGION[0], ("time",), "time", None, REF, (0.2, -0.1)), rel=1e-9
    )


# ------------------------------------------------- the coverage and the schedule, as types

LOW = 1.0  # km: a horizon of √(2 · 4/3 · 6371 km · 1 km) ≈ 130 km, so that REGION's far points are unseen
COVERAGE_CALLS = {
    "J": lambda s, **c: azacc.J(s, REGION, in_view=True, **c),
    "J_k": lambda s, **c: azacc.J_k(s, REGION, registration=GAIN, **c),
    "bias_covariance": lambda s, **c: azacc.bias_covariance(s, REGION, registration=GAIN, **c),
    "bias_information": lambda s, **c: azacc.bias_information(s, REGION, registration=GAIN, **c),
    "pooled_covariance": lambda s, **c: azacc.pooled_covariance(s, REGION, registration=GAIN, **c),
    "region_objective": lambda s, **c: azacc.region_objective(s, REGION, in_view=True, **c),
    "sensitivities": lambda s, **c: azacc.sensitivities(s, REGION, in_view=True, **c).value,
    "sweep": lambda s, **c: azacc.sweep(s, REGION, "n", "B", [20.0, 80.0], criterion="J_view", **c).objective,
    "evaluate_grid": lambda s, **c: (
        azacc.evaluate_grid(s, [40.0, 90.0, 140.0], [30.0, 80.0], in_view=True, **c).J
    ),
}


@pytest.mark.parametrize("name", sorted(COVERAGE_CALLS))
def test_every_accuracy_function_takes_one_coverage(scene, name):
    """`coverage=Coverage(...)` is the question's coverage wherever `altitude=`/`transition=` are:
    the same answer, which differs from the answer without coverage (so it reached the model)."""
    call = COVERAGE_CALLS[name]
    typed = np.asarray(call(scene, coverage=azacc.Coverage(LOW, 4.0)))
    loose = np.asarray(call(scene, altitude=LOW, transition=4.0))
    np.testing.assert_array_equal(typed, loose)
    without = np.nan_to_num(np.asarray(call(scene)), posinf=1e300)
    assert not np.allclose(np.nan_to_num(typed, posinf=1e300), without, rtol=1e-6, atol=0)


BOTH_FORMS = {
    **COVERAGE_CALLS,
    "identifiability": lambda s, **c: azacc.identifiability(s, REGION, **c),
    "bias_covariance_scans": lambda s, **c: azacc.bias_covariance_scans(s, REGION, 5.0, 600.0, **c),
    "stream_grid": lambda s, **c: azacc.stream_grid(s, [0.0, 1.0], [0.0, 1.0], "unused.zarr", **c),
    "site_landscape": lambda s, **c: azacc.site_landscape(s, "C", [50.0, 60.0], [170.0], REGION, **c),
    "optimise_zone": lambda s, **c: azacc.optimise_zone(s, (0.0, 100.0, 0.0, 100.0), **c),
    "optimise_sites": lambda s, **c: azacc.optimise_sites(s, "C", (0.0, 100.0, 100.0, 200.0), REGION, **c),
    "optimise_zones": lambda s, **c: azacc.optimise_zones(s, (0.0, 100.0, 0.0, 100.0), 2, **c),
}


@pytest.mark.parametrize("name", sorted(BOTH_FORMS))
def test_coverage_given_in_both_forms_is_refused_before_any_work(scene, name):
    with pytest.raises(ValueError, match="give either coverage= or altitude="):
        BOTH_FORMS[name](scene, coverage=azacc.Coverage(LOW), altitude=LOW)
    with pytest.raises(ValueError, match=r"coverage must be an azacc\.Coverage"):
        BOTH_FORMS[name](scene, coverage=(LOW, 0.0))


@pytest.mark.slow
def test_the_optimisers_take_one_coverage(scene):
    """The optimisers' question has a sharp coverage (values are reported with it); the smooth
    edges they work on are their own setting, `transition=` (default `DEFAULT_TRANSITION_KM`)."""
    box = (0.0, 100.0, 0.0, 100.0)
    cover = azacc.Coverage(LOW)
    for width in ({}, {"transition": 0.0}, {"transition": 3.0}):
        typed = azacc.optimise_zone(scene, box, starts=2, max_steps=8, in_view=True, coverage=cover, **width)
        plain = azacc.optimise_zone(scene, box, starts=2, max_steps=8, in_view=True, altitude=LOW, **width)
        np.testing.assert_array_equal(typed.points, plain.points)
    typed = azacc.optimise_zones(scene, box, 2, starts=2, max_steps=8, coverage=cover, transition=3.0)
    plain = azacc.optimise_zones(scene, box, 2, starts=2, max_steps=8, altitude=LOW, transition=3.0)
    np.testing.assert_array_equal(typed.zones, plain.zones)


def test_a_design_question_has_a_sharp_coverage(scene):
    box = (0.0, 100.0, 0.0, 100.0)
    for call in (
        lambda c: azacc.optimise_zone(scene, box, coverage=c),
        lambda c: azacc.optimise_zones(scene, box, 2, coverage=c),
        lambda c: azacc.optimise_sites(scene, "C", (0.0, 100.0, 100.0, 200.0), REGION, coverage=c),
        lambda c: azacc.site_landscape(scene, "C", [50.0], [170.0], REGION, coverage=c),
    ):
        with pytest.raises(ValueError, match="a design question's coverage is sharp"):
            call(azacc.Coverage(LOW, 2.0))


def test_coverage_checks_what_it_is_built_with():
    for args, what in (
        (("9",), "altitude"),
        ((True,), "altitude"),
        ((object(),), "altitude"),
        ((-1.0,), "altitude"),
        ((9.0, None), "transition"),
        ((9.0, "2"), "transition"),
        ((9.0, float("nan")), "transition"),
    ):
        with pytest.raises(ValueError, match=f"^{what} must be"):
            azacc.Coverage(*args)
    with pytest.raises(ValueError, match="altitude must be a finite number"):
        azacc.Coverage(9.0)._replace(altitude=-5.0)
    assert repr(azacc.Coverage(9.144, 2.0)) == "Coverage(altitude=9.144, transition=2)"
    # JAX rebuilds it from its leaves (tracers, placeholders) unchecked, and it stays a Coverage.
    rebuilt = jax.tree_util.tree_map(lambda v: v, azacc.Coverage(9.0, 1.0))
    assert isinstance(rebuilt, azacc.Coverage) and rebuilt == (9.0, 1.0)


def test_a_coverage_traced_through_jit_is_refused_with_what_to_do(scene):
    with pytest.raises(ValueError, match="close over the Coverage instead"):
        jax.jit(lambda c: azacc.J(scene, REGION, coverage=c))(azacc.Coverage(LOW))
    # Its altitude may be traced: closed over, the width stays a number.
    traced = jax.jit(lambda a: azacc.J(scene, REGION, coverage=azacc.Coverage(a, 2.0)))(LOW)
    np.testing.assert_allclose(traced, azacc.J(scene, REGION, coverage=azacc.Coverage(LOW, 2.0)), rtol=1e-12)


def test_bad_schedules_name_the_setting(scene):
    cases = (
        (azacc.Scans([5.0, 5.0], 600.0), "scan_period must be one value or 3 values"),
        (azacc.Scans(5.0, "600"), "window must be one number of seconds"),
        (azacc.Scans("5", 600.0), "scan_period must be numbers"),
        (azacc.Instants([], []), "needs at least one measurement"),
        (azacc.Instants(None, None), "times must be a 1-D array of numbers"),
        (azacc.Instants([0.0, 1.0], [0.5, 1.0]), "radar must hold integer radar indices"),
    )
    for schedule, message in cases:
        with pytest.raises(ValueError, match=message):
            azacc.bias_covariance(scene, REGION, schedule=schedule)
    with pytest.raises(ValueError, match="scan_period must be one value or 3 values"):
        azacc.evaluate_grid(scene, [0.0, 50.0], [0.0, 50.0], schedule=azacc.Scans([5.0, 5.0], 600.0))


def test_bias_covariance_answers_every_schedule(scene):
    """One entry for every schedule: `schedule=` gives what the schedule's own function gives."""
    rng = np.random.default_rng(3)
    times, radar = rng.uniform(0.0, 600.0, 90), np.arange(90) % 3
    kinds = ("azimuth", "range")
    np.testing.assert_array_equal(
        azacc.bias_covariance(scene, REGION, kinds, schedule=azacc.Instants(times, radar)),
        azacc.bias_covariance_schedule(scene, REGION, times, radar, biases=kinds),
    )
    scans = azacc.Scans([4.0, 5.0, 12.0], 600.0, phase=[0.0, 1.0, 2.5])
    np.testing.assert_array_equal(
        azacc.bias_covariance(scene, REGION, kinds, schedule=scans, coverage=azacc.Coverage(3.0)),
        azacc.bias_covariance_scans(scene, REGION, *scans[:2], phase=scans.phase, biases=kinds, altitude=3.0),
    )
    np.testing.assert_array_equal(
        azacc.bias_covariance(scene, REGION, kinds, schedule=azacc.Balanced()),
        azacc.bias_covariance(scene, REGION, kinds),
    )
    with pytest.raises(ValueError, match="takes no coverage"):
        azacc.bias_covariance(scene, REGION, schedule=azacc.Instants(times, radar), altitude=3.0)
    with pytest.raises(ValueError, match="sharp coverage edges only"):
        azacc.bias_covariance(scene, REGION, schedule=scans, altitude=3.0, transition=1.0)
    with pytest.raises(ValueError, match="takes no reference sensor"):
        azacc.bias_covariance(scene, REGION, reference=REF, schedule=scans)


def test_maps_take_the_schedule_as_a_type(scene, tmp_path):
    x, y = [40.0, 90.0, 140.0], [30.0, 80.0]
    scans = azacc.Scans([4.0, 5.0, 12.0], 600.0)
    typed = azacc.evaluate_grid(scene, x, y, schedule=scans)
    assert typed.schedule == "exact"
    np.testing.assert_array_equal(typed.J, azacc.evaluate_grid(scene, x, y, scans=scans).J)
    streamed = azacc.stream_grid(scene, x, y, tmp_path / "m.zarr", schedule=scans)
    assert streamed.best[2] == pytest.approx(np.nanmin(typed.J), rel=1e-12)
    with pytest.raises(ValueError, match="explicit instants belong to one zone"):
        azacc.evaluate_grid(scene, x, y, schedule=azacc.Instants([0.0, 1.0], [0, 1]))
    with pytest.raises(ValueError, match="give either schedule= or scans="):
        azacc.evaluate_grid(scene, x, y, schedule=scans, scans=scans)
    with pytest.raises(ValueError, match="needs its observation window"):
        azacc.stream_grid(scene, x, y, tmp_path / "n.zarr", schedule=azacc.Scans(5.0))


def test_flown_legs_flights_and_traffic_take_the_registration(scene):
    """A flown track's velocity is its own: the legs, the flight plan and the traffic take a
    `Registration` without one (or `velocity="track"`), and give what `biases=`/`reference=` give."""
    flown = azacc.Registration(("azimuth", "time"), velocity="track", reference=REF)
    assert flown.along_track and flown.velocity is None
    leg = ((20.0, 40.0), (120.0, 90.0), 0.2, 0.2)
    np.testing.assert_array_equal(
        azacc.leg_information(scene, *leg, registration=flown),
        azacc.leg_information(scene, *leg, ("azimuth", "time"), REF),
    )
    route = np.array([[20.0, 40.0], [120.0, 90.0], [60.0, 150.0]])
    np.testing.assert_array_equal(
        azacc.path_information(
            scene, route, 0.2, 0.2, registration=azacc.Registration("range", reference=REF)
        ),
        azacc.path_information(scene, route, 0.2, 0.2, "range", REF),
    )
    with pytest.raises(ValueError, match="velocity is its own"):
        azacc.leg_information(scene, *leg, registration=azacc.Registration("time", velocity=(0.2, 0.0)))
    with pytest.raises(ValueError, match="give either registration= or"):
        azacc.path_information(scene, route, 0.2, 0.2, "range", registration=azacc.Registration("range"))
    # A zone's question needs the aircraft's velocity for "time": refused, with what to give.
    with pytest.raises(ValueError, match=r"needs the aircraft's: Registration\(\.\.\., velocity="):
        azacc.bias_covariance(scene, REGION, registration=flown)
    with pytest.raises(ValueError, match='or "track"'):
        azacc.Registration("time", velocity="along")


def test_flown_legs_take_a_sharp_coverage(scene):
    leg = ((20.0, 40.0), (200.0, 90.0), 0.2, 0.2)
    typed = azacc.leg_information(scene, *leg, coverage=azacc.Coverage(LOW))
    np.testing.assert_array_equal(typed, azacc.leg_information(scene, *leg, altitude=LOW))
    assert not np.allclose(typed, azacc.leg_information(scene, *leg), rtol=1e-6, atol=0)
    with pytest.raises(ValueError, match="between the coverage's sharp edges"):
        azacc.leg_information(scene, *leg, coverage=azacc.Coverage(LOW, 2.0))
    with pytest.raises(ValueError, match="give either coverage= or altitude="):
        azacc.path_information(scene, np.array(leg[:2]), 0.2, 0.2, altitude=LOW, coverage=azacc.Coverage(LOW))
