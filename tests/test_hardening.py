"""Hardening, by class of defect: no NaN from finite input, implausible values, oversized requests,
duplicates and malformed numbers in plot files, failure reasons that survive."""

import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import azacc
from azacc.cli import main


@pytest.fixture(scope="module")
def scene():
    return azacc.scenarios.novosibirsk()


@pytest.mark.parametrize("x", [1e155, 1e200, 1e300, np.inf, -np.inf])
@pytest.mark.slow
def test_far_points_are_infinite_never_nan(scene, x):
    points = np.array([[x, 0.0], [0.0, x], [x, x], [100.0, 200.0]])
    for criterion in (azacc.J(scene, points), azacc.J_k(scene, points)):
        c = np.asarray(criterion)
        assert not np.isnan(c).any() and np.all(np.isposinf(c[:3])) and np.all(np.isfinite(c[3]))
    cov = np.asarray(azacc.bias_covariance(scene, points[:3]))
    assert not np.isnan(cov).any()
    general = np.asarray(
        azacc.bias_covariance(scene, points, ("azimuth", "range"), reference=azacc.Reference(0.03, 60))
    )
    # With a reference sensor a far zone is not degenerate (the reference fixes the track): finite.
    assert not np.isnan(general).any() and np.all(np.isfinite(general[3]))
    grad = jax.grad(
        lambda p: jnp.sum(
            jnp.where(
                jnp.isfinite(azacc.J(scene.replace(positions=p), points)),
                azacc.J(scene.replace(positions=p), points),
                0,
            )
        )
    )(scene.positions)
    assert np.all(np.isfinite(np.asarray(grad)))


def test_float32_far_point_is_infinite_not_nan():
    scene32 = jax.tree.map(
        lambda a: a.astype(jnp.float32) if hasattr(a, "astype") else a, azacc.scenarios.novosibirsk()
    )
    j = np.asarray(azacc.J(scene32, np.array([[1e20, 0.0], [100.0, 200.0]], np.float32)))
    assert np.isposinf(j[0]) and np.isfinite(j[1])


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("sigma_range", [1e-160, 0.1, 0.07, 0.07], r"n / sigma_range² = .* overflows float64"),
        ("n", [1e308, 60, 30, 30], r"n / sigma_range² = .* overflows float64"),
    ],
)
def test_weights_that_overflow_are_an_error(scene, field, value, match):
    with pytest.raises(ValueError, match=match):
        scene.replace(**{field: value})


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("sigma_azimuth", [0.05, 0.15, 0.08, 0.08], r"were degrees given as radians"),
        ("sigma_range", [45.0, 120.0, 70.0, 70.0], r"were metres given as km"),
    ],
)
def test_implausible_units_warn(scene, field, value, match):
    with pytest.warns(azacc.PlausibilityWarning, match=match):
        scene.replace(**{field: value})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scene.replace(sigma_azimuth=np.radians([0.05, 0.15, 0.08, 0.08]))  # plausible: silent


def test_names_differing_by_whitespace_are_refused(scene):
    with pytest.raises(ValueError, match=r"radar name 'A ' \(index 0\) has leading or trailing spaces"):
        scene.replace(names=["A ", "B", "C", "D"])


def test_oversized_requests_are_refused_before_allocating(scene, tmp_path, capsys, monkeypatch):
    with pytest.raises(ValueError, match=r"a map of 400,001 × 600,001 points .* needs .*TiB.*coarser step"):
        azacc.evaluate_grid(scene, np.linspace(-100, 300, 400_001), np.linspace(-100, 500, 600_001))
    monkeypatch.chdir(tmp_path)
    assert main(["map", "--step", "0.001"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "a map of 400,001 × 600,001 points needs 1.75 TiB" in err
    assert main(["map", "--step", "0.0001"]) == 2
    assert "--step 0.0001 km gives 4,000,001 grid lines along x" in capsys.readouterr().err
    assert main(["sensitivities", "--region", "50", "250", "100", "400", "--region-step", "0.001"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--region-step" in err and "--step " not in err
    assert main(["map", "--region", "0", "nan", "0", "10"]) == 2
    assert "must be finite" in capsys.readouterr().err


@pytest.mark.slow
def test_plot_files_duplicates_repeated_columns_and_odd_numbers(scene, tmp_path, capsys):
    track = azacc.Track.straight([50.0, 100.0], [0.2, 0.15], 300.0)
    plots, _ = azacc.simulate(
        jax.random.key(0),
        scene,
        [track, azacc.Track.straight([200.0, 50.0], [-0.1, 0.2], 300.0)],
        np.radians([0.1, -0.05, 0.08, 0.02]),
    )
    path = plots.to_csv(tmp_path / "p.csv")
    lines = path.read_text().splitlines()
    doubled = tmp_path / "doubled.csv"
    doubled.write_text("\n".join([lines[0], *lines[1:], *lines[1:6]]) + "\n")
    read = azacc.read_plots(doubled, scene.names)
    assert len(read) == len(plots) and read.duplicates.tolist() == list(range(len(lines) + 1, len(lines) + 6))
    assert azacc.read_plots(path, scene.names).duplicates is None
    assert main(["estimate", str(doubled)]) == 0
    assert "exact duplicate plots dropped: 5" in capsys.readouterr().out
    repeated = tmp_path / "repeated.csv"
    repeated.write_text(lines[0] + ",range_m\n" + "\n".join(line + ",1" for line in lines[1:]) + "\n")
    with pytest.raises(azacc.PlotFileError, match=r"column 'range_m' appears twice \(columns 3 and 6\)"):
        azacc.read_plots(repeated, scene.names)
    odd = tmp_path / "odd.csv"
    cells = lines[1].split(",")
    cells[2] = "1_000"
    odd.write_text("\n".join([lines[0], ",".join(cells), *lines[2:]]) + "\n")
    with pytest.raises(azacc.PlotFileError, match=r"row 2: column 'range_m' is not a number: '1_000'"):
        azacc.read_plots(odd, scene.names)


@pytest.mark.slow
def test_slant_ranges_read_as_ground_ranges_warn(scene):
    scene30 = scene.replace(height=np.full(4, 0.03))
    tracks = [
        azacc.Track.straight([50.0 + 30 * i, 100.0 + 25 * i], [0.2, 0.1 - 0.03 * i], 400.0) for i in range(6)
    ]
    plots, _ = azacc.simulate(
        jax.random.key(2), scene30, tracks, np.radians([0.1, -0.05, 0.08, 0.02]), altitude=9.144
    )
    good = azacc.estimate_biases(plots, scene30)
    assert good.warnings == ()
    import dataclasses

    bad = azacc.estimate_biases(dataclasses.replace(plots, altitude=None), scene30)
    assert bad.warnings and "slant ranges read as ground ranges" in bad.warnings[0]


def test_sensitivities_over_a_radar_site_is_a_clear_error(scene, capsys):
    region = np.array([[0.0, 0.0], [100.0, 100.0], [150.0, 250.0]])  # (0, 0) is radar A
    with pytest.raises(ValueError, match=r"infinite at 1 of its points \(\(0, 0\) km, on radar 'A'\)"):
        azacc.sensitivities(scene, region)


def test_bad_sweeps_and_validations_are_errors_not_nan(scene):
    region = np.array([[100.0, 100.0], [150.0, 250.0]])
    with pytest.raises(ValueError, match=r"value 0 of 'n' is 0; it must be > 0"):
        azacc.sweep(scene, region, "n", "C", [0.0, -1.0])
    with pytest.raises(ValueError, match=r"trials must be an integer ≥ 2"):
        azacc.validate(scene, [[100.0, 100.0]], key=jax.random.key(0), trials=0)


def test_failure_reasons_survive(scene):
    result = azacc.optimise_zone(scene, (-100, 300, -100, 500), starts=4, max_steps=2)
    assert len(result.reasons) == 4 and all(isinstance(r, str) and r for r in result.reasons)
    assert any(r.startswith("not converged within max_steps") for r in result.reasons)
    assert math.isfinite(result.value)


def test_oversized_simulations_and_estimations_are_refused(scene, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "--aircraft", "1000000", "--duration", "100000"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "simulating about" in err and "use fewer --aircraft" in err
    from azacc import _memory

    plots, _ = azacc.simulate(
        jax.random.key(0), scene, azacc.Track.straight([50.0, 100.0], [0.2, 0.1], 100.0), 0.0
    )
    monkeypatch.setattr(_memory, "available_bytes", lambda: 10_000)  # a machine with 10 kB free
    with pytest.raises(
        ValueError, match=r"estimating 4 biases from [0-9,]+ plots needs .* estimate the recording in parts"
    ):
        azacc.estimate_biases(plots, scene)


@pytest.mark.slow
def test_float32_estimation_sees_the_same_degeneracy_as_float64(scene):
    tracks = [
        azacc.Track.straight([50.0 + 40 * i, 100.0 + 30 * i], [0.2, 0.1 - 0.05 * i], 300.0) for i in range(4)
    ]
    plots, _ = azacc.simulate(jax.random.key(4), scene, tracks, {"time": 1.0})
    s32 = jax.tree.map(lambda a: a.astype(jnp.float32) if hasattr(a, "astype") else a, scene)
    for s in (scene, s32):
        with pytest.raises(ValueError, match="a common time offset"):
            azacc.estimate_biases(plots, s, biases=("time",))


@pytest.mark.slow
def test_smooth_coverage_weighs_variances_alike_on_both_paths(scene):
    covered = scene.replace(max_range=[150.0, 150.0, 300.0, 300.0])
    points = np.array([[100.0, 200.0], [50.0, 50.0], [300.0, 450.0]])
    negligible = azacc.Reference(1e3, 1e-6)  # forces the general path, changes nothing
    for transition in (0.0, 20.0):
        closed = np.asarray(azacc.J(covered, points, transition=transition))
        general = np.asarray(azacc.J(covered, points, transition=transition, reference=negligible))
        np.testing.assert_allclose(general, closed, rtol=1e-9)


def test_robust_start_with_tied_instants_and_first_kind_default(scene):
    from azacc._estimation.estimate import robust_lines

    tau = np.array([-3.0, 1.0, 1.0, 1.0, 1.0, 5.0])
    truth = np.array([50.0, 60.0, -0.1, 0.3])
    marks = truth[:2] + truth[2:] * tau[:, None]
    lines, gross = robust_lines(marks, tau, np.zeros(6, int), 1, np.full(6, 0.1))
    np.testing.assert_allclose(lines[0], truth, atol=1e-9)
    assert not gross.any()
    tied = np.array([-3.0, 1.0, 1.0, 1.0, 1.0])  # every instant but one on the median: no 'late' half
    lines, gross = robust_lines(
        truth[:2] + truth[2:] * tied[:, None], tied, np.zeros(5, int), 1, np.full(5, 0.1)
    )
    np.testing.assert_allclose(lines[0], truth, atol=1e-9)
    assert not gross.any()


@pytest.mark.parametrize(
    "kw",
    [
        {"biases": ("azimuth", "range")},
        {"biases": ("azimuth", "range"), "reference": azacc.Reference(0.03, 60)},
        {"biases": ("azimuth", "gain"), "reference": azacc.Reference(0.03, 60)},
    ],
)
@pytest.mark.slow
def test_general_path_gradients_are_finite_where_it_is_infinite(scene, kw):
    points = np.array([[0.0, 0.0], [1e200, 0.0], [100.0, 200.0], [np.inf, 0.0]])  # on A, far, fine, inf

    def f(p):
        j = azacc.J(scene.replace(positions=p), points, **kw)
        return jnp.sum(jnp.where(jnp.isfinite(j), j, 0))

    assert np.all(np.isfinite(np.asarray(jax.grad(f)(scene.positions))))
    assert np.isposinf(float(azacc.J(scene, points[:1], **kw)[0]))


# --- round 2, class 11: left from the last round -------------------------------------------------


@pytest.mark.parametrize("shape", [(3, 2), (2, 2, 2)])
def test_a_wrongly_shaped_velocity_is_named(shape):
    """`pooled_covariance` (and every function through the same flattening) says which velocity
    shapes it takes instead of a raw broadcast error; a shape that broadcasts is taken."""
    scene = azacc.scenarios.builtin("novosibirsk").scene
    zones = np.array([[10.0, 20.0], [100.0, 200.0]])
    with pytest.raises(
        ValueError, match=r"velocity must have shape \(2,\) for every point or \(2, 2\), one per point, km/s"
    ):
        azacc.pooled_covariance(scene, zones, biases=("azimuth", "time"), velocity=np.full(shape, 0.2))
    for fine in ((2,), (1, 2), (2, 2)):
        cov = azacc.pooled_covariance(scene, zones, biases=("azimuth", "time"), velocity=np.full(fine, 0.2))
        assert cov.shape == (8, 8)


def test_with_a_reference_one_radar_in_view_is_enough():
    """Where one radar sees a point and a reference sensor reports there, J over the radars in
    view is finite: the map marks only the points no radar sees (without a reference: fewer
    than two)."""
    scene = azacc.scenarios.builtin("novosibirsk").scene.replace(max_range=np.full(4, 120.0))
    x = np.linspace(-150.0, 400.0, 23)
    y = np.linspace(-150.0, 500.0, 27)
    plain = azacc.evaluate_grid(scene, x, y, in_view=True)
    with_reference = azacc.evaluate_grid(scene, x, y, reference=azacc.Reference(0.03, 60), in_view=True)
    one = with_reference.visible == 1
    assert one.any() and (with_reference.visible == 0).any()
    assert np.isfinite(with_reference.J[one]).all()  # estimable: the reference fixes the track
    assert np.array_equal(with_reference.too_few(), with_reference.visible == 0)
    assert np.array_equal(plain.too_few(), plain.visible < 2) and not plain.reference
    assert with_reference.reference and with_reference.needs == 1


@pytest.mark.parametrize("far", [1e300, 1e20, 4.0001e4])
def test_a_waypoint_beyond_the_earth_is_refused_not_nan(far):
    from azacc._design.traffic import hourly_information
    from azacc.io.routes import Route

    scene = azacc.scenarios.novosibirsk()
    route = Route("far", np.array([[0.0, 0.0], [far, 0.0]]), 10.0, 0.2, None)
    with pytest.raises(ValueError, match=r"^route 'far': waypoints must be finite, within 40,000 km"):
        hourly_information(scene, [route], np.full(4, 0.2))
    with pytest.raises(ValueError, match=r"^waypoints must be finite, within 40,000 km"):
        azacc.leg_information(scene, [0.0, 0.0], [far, 0.0], 0.2, 0.2)
    # At the bound itself: a long leg, and finite information.
    edge = Route("edge", np.array([[0.0, 0.0], [4e4, 0.0]]), 10.0, 0.2, None)
    assert np.isfinite(np.asarray(hourly_information(scene, [edge], np.full(4, 0.2)))).all()
