"""`validate` answers the registration question: every kind the track estimator estimates, per kind
against the bound of its kind's block, and what it cannot answer refused once, by name."""

import json
import math

import jax
import numpy as np
import pytest

import azacc

# The small-region zone of tests/test_estimate.py (ε 0.025, δ 0.041 for these scans).
ZONE = [[150.0, 250.0]]


@pytest.fixture(scope="module")
def scene():
    return azacc.scenarios.novosibirsk()


@pytest.fixture(scope="module")
def sensors(scene):
    return azacc.Sensors.make(scene, scan_period=[5, 5, 10, 10], phase=[0, 1, 2, 3])


def _reaches_j(v, j=0):
    """RMSE / J of kind j is 1 within 4 of its standard errors (derived, as `ratio_se`, from
    Var|e|² = 2 tr P² for Gaussian errors: at 400 trials about 0.029, so the tolerance is ±0.12).
    Two-sided 4σ: a false alarm about once in 16,000 runs; a 20 % departure (6.9σ) is caught with
    probability 0.998, a 10 % one (3.4σ) only with 0.3 — the slow tier's 2,000 trials (σ about
    0.013: 7.7σ) catch that with probability 0.9999."""
    assert v.small_region[0] and v.failed[0] == 0
    assert abs(v.ratio_per_kind[0, j] - 1) < 4 * v.ratio_se_per_kind[0, j]


def test_range_offsets_alone_reach_J_of_their_kind(scene, sensors):
    # One kind per radar is what one segment can tell apart (docs/model.md, section 8).
    v = azacc.validate(
        scene,
        ZONE,
        key=jax.random.key(3),
        trials=400,
        estimator="track",
        sensors=sensors,
        registration=azacc.Registration("range"),
        true_biases={"range": [0.05, -0.03, 0.02, 0.0]},  # km
    )
    assert v.kinds == ("range",) and v.rmse_k_per_kind.shape == (1, 1, 4)
    assert v.ratio_se_per_kind[0, 0] < 0.03
    _reaches_j(v)
    # The first kind's fields are the per-kind arrays' first column.
    np.testing.assert_array_equal(v.ratio, v.ratio_per_kind[:, 0])
    np.testing.assert_array_equal(v.J_k_schedule, v.J_k_schedule_per_kind[:, 0])
    # The bound is the schedule's, of the range block, in km: the table shows it in metres.
    j = v.J_schedule_per_kind[0, 0]
    assert math.isfinite(j) and "J, m" in v.table() and f"{1e3 * j:.2f}" in v.table()


@pytest.mark.slow
@pytest.mark.parametrize(
    "kinds, true",
    [
        (("gain",), {"gain": [50e-6, -20e-6, 0.0, 10e-6]}),
        (("range",), {"range": [0.05, -0.03, 0.02, 0.0]}),
        (("azimuth",), {"azimuth": np.radians([0.1, -0.05, 0.08, 0.02])}),
    ],
)
def test_every_kind_one_segment_can_tell_apart_reaches_J_at_2000_trials(scene, sensors, kinds, true):
    """2,000 trials: the standard error about 0.013, the tolerance ±0.052 (4σ)."""
    v = azacc.validate(
        scene,
        ZONE,
        key=jax.random.key(4),
        trials=2000,
        estimator="track",
        sensors=sensors,
        registration=azacc.Registration(kinds),
        true_biases=true,
    )
    assert v.ratio_se_per_kind[0, 0] < 0.014
    _reaches_j(v)


@pytest.mark.slow
def test_several_kinds_at_one_zone_have_no_ratio_and_say_why(scene, sensors):
    """Azimuth, range and gain together, and time (a common offset), are not identifiable from one
    segment: J = ∞ per kind, no ratio, and the table and JSON say so rather than print NaN."""
    true = {"azimuth": np.radians([0.1, 0, 0, 0]), "range": 0.02, "gain": 1e-5}
    v = azacc.validate(
        scene,
        ZONE,
        key=jax.random.key(0),
        trials=4,
        estimator="track",
        sensors=sensors,
        registration=azacc.Registration(("azimuth", "range", "gain")),
        true_biases=true,
    )
    assert v.kinds == ("azimuth", "range", "gain") and v.J_schedule_per_kind.shape == (1, 3)
    assert np.isinf(v.J_schedule_per_kind).all() and np.isnan(v.ratio_per_kind).all()
    table = v.table()
    assert table.count("J = ∞") == 3 and "nan" not in table.lower()
    for label in ("azimuth, mdeg", "range, m", "gain, ppm"):
        assert label in table
    doc = v.as_dict()
    json.dumps(doc, allow_nan=False)
    assert doc["zones"][0]["kinds"]["range"]["J_schedule"] is None

    timed = azacc.validate(
        scene,
        ZONE,
        key=jax.random.key(0),
        trials=4,
        estimator="track",
        sensors=sensors,
        registration=azacc.Registration("time", velocity="track"),
        true_biases={"time": [0.1, -0.05, 0.0, 0.2]},  # s
    )
    assert np.isinf(timed.J_schedule_per_kind).all() and "J, ms" in timed.table()


def test_a_validation_of_several_kinds_renders_each_in_its_unit():
    """Table, summary, JSON and repr of a `Validation` of two kinds (built directly: fast)."""
    z, q, m = 2, 2, 3
    ones = np.ones((z, q))
    v = azacc.Validation(
        zones=np.array([[10.0, 20.0], [30.0, 40.0]]),
        estimator="track",
        trials=100,
        names=("A", "B", "C"),
        kinds=("azimuth", "time"),
        rmse_per_kind=np.array([[math.radians(2e-3), 0.021], [math.radians(3e-3), np.nan]]),
        rmse_k_per_kind=np.ones((z, q, m)),
        J_schedule_per_kind=np.array([[math.radians(2e-3), 0.020], [math.radians(3e-3), np.inf]]),
        J_k_schedule_per_kind=np.ones((z, q, m)),
        J_per_kind=ones,
        J_k_per_kind=np.ones((z, q, m)),
        ratio_per_kind=np.array([[1.0, 1.05], [1.0, np.nan]]),
        ratio_k_per_kind=np.ones((z, q, m)),
        ratio_se_per_kind=0.03 * ones,
        epsilon=np.array([0.01, 0.02]),
        delta=np.array([0.01, 0.02]),
        small_region=np.array([True, True]),
        n_plots=np.array([36, 40]),
        failed=np.array([0, 0]),
    )
    table = v.table()
    lines = table.splitlines()
    assert len(lines) == 1 + z * q
    assert "azimuth, mdeg" in lines[1] and "2.00" in lines[1]  # 2e-3 ° = 2.00 mdeg
    assert "time, ms" in lines[2] and "20.00" in lines[2] and "21.00" in lines[2]
    assert "J = ∞" in lines[4] and "nan" not in table.lower()
    assert v.summary().splitlines()[0].startswith("Monte Carlo validation: 100 trials per zone")
    doc = v.as_dict()
    json.dumps(doc, allow_nan=False)
    assert doc["kinds"] == ["azimuth", "time"] and doc["radars"] == ["A", "B", "C"]
    entry = doc["zones"][0]["kinds"]["time"]
    assert entry["unit"] == "ms" and entry["J_schedule"] == pytest.approx(20.0) and entry["ratio"] == 1.05
    assert doc["zones"][0]["kinds"]["azimuth"]["unit"] == "deg"
    assert doc["zones"][1]["kinds"]["time"]["J_schedule"] is None
    assert len(repr(v)) < 1000 and "f64[2,2,3]" in repr(v)
    assert v.index("time") == 1
    with pytest.raises(ValueError, match="kind 'range' was not estimated; the kinds are azimuth, time"):
        v.index("range")


def _validate(scene, **kw):
    return azacc.validate(scene, ZONE, key=jax.random.key(0), trials=10, **kw)


def test_what_validate_cannot_answer_is_refused_by_name(scene):
    with pytest.raises(
        ValueError,
        match=r"estimator 'segment' .* azimuth biases alone, not range, gain: use estimator='track'",
    ):
        _validate(scene, registration=azacc.Registration(("azimuth", "range", "gain")))
    with pytest.raises(ValueError, match="unknown bias kind 'bearing'; allowed: azimuth, range, gain, time"):
        _validate(scene, estimator="track", true_biases={"bearing": 0.1})
    with pytest.raises(
        ValueError,
        match=r"true_biases gives range biases, which the registration does not estimate \(azimuth\)",
    ):
        _validate(scene, estimator="track", true_biases={"azimuth": 0.001, "range": 0.05})
    with pytest.raises(ValueError, match=r"true_biases gives azimuth biases.*add 'azimuth'"):
        _validate(scene, estimator="track", registration=azacc.Registration("range"), true_biases=[0.001] * 4)
    with pytest.raises(ValueError, match="range bias of radar 'B': 20000 m is beyond any radar's"):
        _validate(
            scene,
            estimator="track",
            registration=azacc.Registration("range"),
            true_biases={"range": [0, 20, 0, 0]},
        )
    with pytest.raises(
        ValueError, match="validate takes no reference sensor: its bound, J of the simulated instants"
    ):
        _validate(
            scene, estimator="track", registration=azacc.Registration(reference=azacc.Reference(0.03, 60))
        )
    with pytest.raises(ValueError, match=r'a flown track.s velocity is its own.*velocity="track"'):
        _validate(scene, estimator="track", registration=azacc.Registration("time", velocity=(0.2, 0.1)))
    with pytest.raises(ValueError, match=r"registration must be an azacc\.Registration, got str"):
        _validate(scene, registration="range")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(true_biases="0.1"), r"azimuth biases must be numbers \(rad\): one value or 4"),
        (dict(true_biases=[0.001] * 3), r"azimuth biases must be one value or 4 .* got shape \(3,\)"),
        (
            dict(
                estimator="track", registration=azacc.Registration("range"), true_biases={"range": [0.1, 0.2]}
            ),
            r"range biases must be one value or 4 .* got shape \(2,\)",
        ),
        (dict(zones=[]), r"zones must be finite \(Z, 2\) km"),
        (dict(zones=[1.0, 2.0, 3.0]), r"zones must be finite \(Z, 2\) km"),
        (dict(zones=[[np.nan, 1.0]]), r"zones must be finite \(Z, 2\) km"),
        (dict(duration=-60.0), "duration must be a finite number > 0"),
        (dict(speed="fast"), "speed must be a finite number > 0"),
        (dict(heading_deg=np.inf), "heading_deg must be a finite number"),
    ],
)
def test_bad_inputs_are_named_before_any_work(scene, kwargs, match):
    zones = kwargs.pop("zones", ZONE)
    with pytest.raises(ValueError, match=match):
        azacc.validate(scene, zones, key=jax.random.key(0), trials=5, **kwargs)
