"""Real traffic is never fatal: aircraft seen too briefly for a leg are skipped and counted, a
radar with no usable plot is reported while the others are estimated."""

import dataclasses

import jax
import numpy as np
import pytest

import azacc

from .test_estimate import BIASES, _traffic


@pytest.fixture(scope="module")
def scene():
    return azacc.scenarios.novosibirsk()


@pytest.fixture(scope="module")
def plots(scene):
    return _traffic(scene, jax.random.key(11), outliers=0.01)[0]


def with_brief_aircraft(plots, counts=(1, 2, 3)):
    """The plots with aircraft of 1, 2 and 3 plots appended (gross values, to be sure none is used)."""
    ids = plots.aircraft_ids + tuple(f"BRIEF{c}" for c in counts)
    rows = [plots]
    for j, c in enumerate(counts):
        extra = azacc.Plots(
            time=np.linspace(10.0, 20.0, c), radar=np.arange(c) % 4, range=np.full(c, 1e4),
            azimuth=np.zeros(c), aircraft=np.full(c, len(plots.aircraft_ids) + j),
            names=plots.names, aircraft_ids=ids,
        )  # fmt: skip
        rows.append(extra)
    cat = {
        f: np.concatenate([getattr(p, f) for p in rows])
        for f in ("time", "radar", "range", "azimuth", "aircraft")
    }
    return azacc.Plots(names=plots.names, aircraft_ids=ids, **cat)


def test_aircraft_too_brief_for_a_leg_are_skipped_not_fatal(scene, plots):
    ref = azacc.estimate_biases(plots, scene, leg_duration=300.0)
    est = azacc.estimate_biases(with_brief_aircraft(plots), scene, leg_duration=300.0)
    np.testing.assert_allclose(est.biases, ref.biases, rtol=0, atol=1e-9 * ref.std.min())
    ((why, index),) = est.skipped.items()
    assert why.startswith("3 aircraft tracks with fewer than 4 plots")
    np.testing.assert_array_equal(index, len(plots) + np.arange(6))
    # Per-plot results refer to the plots given: the appended ones are not legs, nor outliers.
    np.testing.assert_array_equal(est.outliers, ref.outliers)
    assert (est.plot_leg[len(plots) :] == -1).all() and (est.residuals[len(plots) :] == 0).all()
    np.testing.assert_array_equal(est.plot_leg[: len(plots)], ref.plot_leg)


@pytest.mark.slow
def test_a_radar_without_usable_plots_is_reported_and_the_others_estimated(scene, plots):
    silent = plots.select(plots.radar != 3)  # D saw nothing
    brief_d = with_brief_aircraft(silent, counts=(3,))
    brief_d = dataclasses.replace(
        brief_d, radar=np.where(np.arange(len(brief_d)) >= len(silent), 3, brief_d.radar)
    )
    for given, why in ((silent, "no plots"), (brief_d, "no plots of an aircraft with a leg")):
        est = azacc.estimate_biases(given, scene, leg_duration=300.0)
        assert est.names == ("A", "B", "C") and est.unestimated == {"D": why}
        # The same as estimating the three radars alone.
        alone = azacc.estimate_biases(
            dataclasses.replace(silent, names=("A", "B", "C")), scene.radars([0, 1, 2]), leg_duration=300.0
        )
        np.testing.assert_allclose(est.biases, alone.biases, rtol=0, atol=1e-9 * alone.std.min())
        z = (est.biases - BIASES[:3]) / est.std
        assert np.abs(z).max() < 5


def test_one_radar_with_plots_and_no_reference_is_a_clear_error(scene, plots):
    one = plots.select(plots.radar == 0)
    with pytest.raises(
        ValueError, match=r"^radar 'A' alone cannot tell its biases from its tracks: it needs a second"
    ):
        azacc.estimate_biases(one, scene, leg_duration=300.0)


def test_scene_radars_keeps_every_field(scene):
    sub = scene.replace(height=[0.01, 0.02, 0.03, 0.04], max_range=[100.0, 200, 300, 400]).radars([3, 1])
    assert sub.names == ("D", "B")
    np.testing.assert_array_equal(sub.positions, np.asarray(scene.positions)[[3, 1]])
    np.testing.assert_array_equal(sub.height, [0.04, 0.02])
    np.testing.assert_array_equal(sub.max_range, [400.0, 200.0])


def _variant(plots, **fields):
    return dataclasses.replace(plots, **fields)


@pytest.mark.parametrize(
    "case, cause",
    [
        ("no aircraft column", "one aircraft holds every plot"),
        ("azimuths in radians", "azimuths written in radians"),
        ("an identifier flown again hours later", "an identifier used again later"),
    ],
)
@pytest.mark.slow
def test_a_fit_the_statistics_reject_is_refused_with_its_cause(scene, plots, case, cause):
    if case == "no aircraft column":
        bad = _variant(plots, aircraft=np.zeros(len(plots), int), aircraft_ids=("1",))
    elif case == "azimuths in radians":
        bad = _variant(plots, azimuth=np.radians(plots.azimuth))  # radians read as degrees
    else:  # the same aircraft again three hours later, elsewhere
        later = _variant(plots, time=plots.time + 3 * 3600.0, azimuth=(plots.azimuth + 1.0) % (2 * np.pi))
        bad = azacc.Plots(
            **{f: np.concatenate([getattr(plots, f), getattr(later, f)]) for f in ("time", "radar", "range", "azimuth", "aircraft")},
            names=plots.names, aircraft_ids=plots.aircraft_ids,
        )  # fmt: skip
    with pytest.raises(ValueError) as refused:
        azacc.estimate_biases(bad, scene)
    assert cause in str(refused.value)
    if "the fit is rejected" in str(refused.value):
        accepted = azacc.estimate_biases(bad, scene, max_chi2_per_dof=np.inf)
        assert accepted.chi2 / accepted.dof > 10 and accepted.warnings
    else:  # refused before a fit: the geometry collapses (radians), or nothing is one aircraft
        assert "cannot be estimated" in str(refused.value) or "tracks seen twice in one scan" in str(
            refused.value
        )


@pytest.mark.slow
def test_an_identifier_flown_again_later_is_a_track_of_its_own(scene, plots):
    """Two hours later, elsewhere: with one id the plots are two tracks, as with two ids."""
    later = dataclasses.replace(plots, time=plots.time + 7200.0, aircraft=plots.aircraft)
    cat = {
        f: np.concatenate([getattr(plots, f), getattr(later, f)])
        for f in ("time", "radar", "range", "azimuth")
    }
    same_id = azacc.Plots(**cat, aircraft=np.concatenate([plots.aircraft, later.aircraft]), names=plots.names,
                          aircraft_ids=plots.aircraft_ids)  # fmt: skip
    n_ids = len(plots.aircraft_ids)
    own_ids = azacc.Plots(**cat, aircraft=np.concatenate([plots.aircraft, later.aircraft + n_ids]),
                          names=plots.names, aircraft_ids=plots.aircraft_ids * 2)  # fmt: skip
    a = azacc.estimate_biases(same_id, scene, leg_duration=300.0)
    b = azacc.estimate_biases(own_ids, scene, leg_duration=300.0)
    np.testing.assert_allclose(a.biases, b.biases, rtol=0, atol=1e-9 * b.std.min())
    assert len(a.legs) == len(b.legs) and set(a.leg_aircraft) == set(range(n_ids))


@pytest.mark.slow
def test_several_aircraft_under_one_identifier_are_left_out(scene, plots):
    """Three aircraft squawking 7000 without an address: one radar sees 'it' thrice a scan."""
    shared = np.isin(plots.aircraft, [0, 1])
    squawk = dataclasses.replace(plots, aircraft=np.where(shared, 0, plots.aircraft))
    est = azacc.estimate_biases(squawk, scene, leg_duration=300.0)
    ((why, index),) = est.skipped.items()
    assert why.startswith("1 tracks seen twice in one scan by one radar")
    np.testing.assert_array_equal(index, np.flatnonzero(shared))
    alone = azacc.estimate_biases(plots.select(~shared), scene, leg_duration=300.0)
    np.testing.assert_allclose(est.biases, alone.biases, rtol=0, atol=1e-9 * alone.std.min())


@pytest.mark.parametrize("stamp", [1e20, 1e300, -1e300])
def test_a_gross_time_stamp_is_left_out_like_a_gross_range(scene, plots, stamp):
    gross = dataclasses.replace(plots, time=plots.time.copy())
    gross.time[100] = stamp
    est = azacc.estimate_biases(gross, scene, leg_duration=300.0)
    ((why, index),) = est.skipped.items()
    assert "fewer than 4 plots" in why and list(index) == [100]
    ref = azacc.estimate_biases(plots.select(np.arange(len(plots)) != 100), scene, leg_duration=300.0)
    np.testing.assert_allclose(est.biases, ref.biases, rtol=0, atol=1e-9 * ref.std.min())
