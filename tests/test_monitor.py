"""Bias monitoring: the change detector against its stated false-alarm rate and power (Monte
Carlo of its own statistics), and the whole pipeline on a simulated month in which one radar's
azimuth bias steps on day 12."""

import dataclasses
import json
import math
import re

import jax
import numpy as np
import pytest

import azacc
from azacc._estimation.monitor import change_threshold, detect_changes

DAY = 86400.0
STEP_DAY, STEP = 12, math.radians(0.05)
BASE = {"azimuth": np.radians([0.1, -0.05, 0.08, 0.02])}


def test_steady_series_raise_alarms_at_most_at_the_stated_rate():
    """20,000 steady series of 30 windows, σ's varying by window: the fraction with any alarm is at
    most α (Bonferroni is conservative), within 4 binomial standard errors."""
    rng = np.random.default_rng(0)
    alpha, n, w = 0.05, 20_000, 30
    std = rng.uniform(0.5, 2.0, (w, n))
    values = 3.0 + std * rng.standard_normal((w, n))
    k, alarms = detect_changes(values, std, alpha)
    assert k == pytest.approx(change_threshold(alpha, w - 1))
    rate = len({j for _, j, *_ in alarms}) / n
    assert rate <= alpha + 4 * math.sqrt(alpha * (1 - alpha) / n)
    assert rate > 0.5 * alpha  # and not a detector that never speaks


def test_a_step_is_found_in_its_window():
    """A step of k + 3 standard deviations of the difference is found (power Φ(3) = 0.9987 per
    series) and located in the window it starts."""
    rng = np.random.default_rng(1)
    alpha, n, w, at = 1e-3, 1000, 30, 12
    std = np.full((w, n), 1.0)
    k = change_threshold(alpha, w - 1)
    values = std * rng.standard_normal((w, n))
    values[at:] += (k + 3) * math.sqrt(2)
    _, alarms = detect_changes(values, std, alpha)
    found = {j for b, j, *_ in alarms if b == at}
    assert n - len(found) <= 8  # misses ~ Binomial(1000, 0.00135): P(> 8) < 1e-4
    assert sum(1 for b, *_ in alarms if b != at) <= 5  # false alarms: Binomial(n, ≤ α)


def test_missing_windows_are_skipped_and_thresholds_checked():
    values = np.array([[0.0], [np.nan], [10.0]])
    std = np.ones((3, 1))
    k, alarms = detect_changes(values, std, 1e-3)
    assert k == pytest.approx(change_threshold(1e-3, 1))
    assert [(b, j) for b, j, *_ in alarms] == [(2, 0)]  # window 2 against window 0
    with pytest.raises(ValueError, match="false_alarm"):
        change_threshold(1.5, 3)


@pytest.mark.parametrize(
    "value, sigma, shown",
    [
        (0.123456, 0.0021, ("+0.1235", "0.0021")),
        (0.123456, 0.0999, ("+0.12", "0.10")),  # σ rounds up to 0.10: still two digits, two places
        (-0.5, 0.25, ("-0.50", "0.25")),
        (1234.5, 560.0, ("+1230", "560")),
        (12.3456789, 0.00021, ("+12.34568", "0.00021")),
        (3.0, math.inf, ("+3", "inf")),
    ],
)
def test_a_value_and_its_sigma_show_the_same_places(value, sigma, shown):
    from azacc._units import value_and_sigma

    assert value_and_sigma(value, sigma) == shown


def test_the_monitoring_summary_writes_a_step_to_its_sigmas_places():
    from azacc._estimation.monitor import Change, Monitoring

    change = Change("B", "azimuth", 2, 2 * DAY, math.radians(0.050021), math.radians(0.000704), 70.9)
    text = repr(
        Monitoring(
            ("A", "B"),
            ("azimuth",),
            np.arange(4) * DAY,
            DAY,
            np.zeros((4, 2)),
            np.ones((4, 2)),
            np.zeros(4, int),
            {},
            1e-3,
            3.9,
            (change,),
        )
    )
    assert "B azimuth +0.05002 ± 0.00070 deg in window 2" in text  # was +0.05 beside 0.0007


@pytest.fixture(scope="module")
def scene():
    return azacc.scenarios.novosibirsk()


@pytest.fixture(scope="module")
def month(scene):
    """30 days of ten aircraft each over the Novosibirsk radars; radar B's azimuth bias steps by
    0.05° from day 12 on. Days 20 and 21 come in one file (a window's slice of a file)."""
    rng = np.random.default_rng(2)
    sensors = azacc.Sensors.make(scene, scan_period=[5, 5, 10, 10], phase=[0, 1, 2, 3])
    days = []
    for day in range(30):
        tracks = [
            azacc.Track.straight(
                rng.uniform([-50, 0], [250, 400]), 0.2 * np.array([math.sin(h), math.cos(h)]), 500.0
            )
            for h in rng.uniform(0, 2 * math.pi, 10)
        ]
        biases = {"azimuth": BASE["azimuth"] + np.array([0, STEP if day >= STEP_DAY else 0, 0, 0])}
        plots, _ = azacc.simulate(jax.random.key(day), scene, tracks, biases, sensors)
        days.append(dataclasses.replace(plots, time=plots.time + day * DAY + 3600.0))
    two = days[20]
    joined = dataclasses.replace(
        two,
        **{
            f: np.concatenate([getattr(two, f), getattr(days[21], f)])
            for f in ("time", "radar", "range", "azimuth")
        },
        aircraft=np.concatenate([two.aircraft, days[21].aircraft + len(two.aircraft_ids)]),
        aircraft_ids=two.aircraft_ids + tuple(f"b{a}" for a in days[21].aircraft_ids),
    )
    return days[:20] + [joined] + days[22:]


@pytest.mark.slow
def test_a_month_with_a_step_on_day_12(month, scene):
    alpha = 1e-3
    result = azacc.monitor(month, scene, window=DAY, false_alarm=alpha)
    assert len(result.starts) == 30 and not result.failures
    assert result.threshold == pytest.approx(change_threshold(alpha, 29))
    value, std = result.series("azimuth", "B")
    assert np.all(np.abs(value - BASE["azimuth"][1] - STEP * (np.arange(30) >= STEP_DAY)) < 5 * std)
    # Detected in the right window, and no alarm elsewhere (the other radars' series are steady:
    # each raises one with probability ≤ α = 1e-3).
    assert [(c.radar, c.kind, c.window) for c in result.changes] == [("B", "azimuth", STEP_DAY)]
    (change,) = result.changes
    assert abs(change.step - STEP) < 5 * change.std
    assert result.starts[STEP_DAY] == pytest.approx(STEP_DAY * DAY)
    doc = result.as_dict()
    assert doc["changes"][0]["window"] == STEP_DAY and len(doc["windows"]) == 30
    assert doc["changes"][0]["step"] == pytest.approx(math.degrees(change.step))


def test_monitor_input_errors(scene, month):
    with pytest.raises(ValueError, match="window"):
        azacc.monitor(month[:2], scene, window=0.0)
    with pytest.raises(ValueError, match="origin"):
        azacc.monitor(month[:2], scene, origin=1e9)


def test_a_window_without_an_estimate_is_reported(scene, month):
    """A window whose plots come from one radar gives no estimate; it is named, not fatal."""
    lone = month[1].select(month[1].radar == 0)
    result = azacc.monitor([month[0], lone, month[2]], scene, window=DAY)
    assert list(result.failures) == [1] and "needs a second radar" in result.failures[1]
    assert np.all(np.isnan(result.values[1])) and np.all(np.isfinite(result.values[[0, 2]]))


@pytest.mark.slow
def test_cli_monitor_json_and_figure(month, tmp_path, capsys):
    from azacc.cli import main

    for day in (10, 11, 12, 13):
        month[day].to_csv(tmp_path / f"day{day:02d}.csv")
    fig = tmp_path / "monitor.png"
    assert (
        main(["monitor", str(tmp_path / "day*.csv"), "--window", "1d", "--json", "--figure", str(fig)]) == 0
    )
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["windows"]) == 4 and fig.stat().st_size > 10_000
    assert [(c["radar"], c["window"]) for c in doc["changes"]] == [("B", 2)]
    assert main(["monitor", str(tmp_path / "day*.csv"), "--window", "1d", "--figure", str(fig)]) == 0
    (line,) = [row for row in capsys.readouterr().out.splitlines() if " moved " in row]
    step, sigma = re.search(r"moved [+-]\d+\.(\d+) ± \d+\.(\d+) deg", line).groups()
    assert len(step) == len(sigma)  # the step to its σ's two significant digits
    assert main(["monitor", str(tmp_path / "day1*.csv"), "--window", "0h"]) == 2


def test_windows_that_cannot_hold_tracks_are_refused(scene, month):
    with pytest.raises(ValueError, match="at most 100,000"):
        azacc.monitor(month[:3], scene, window=1.0)
    with pytest.raises(ValueError, match=r"no window of 86400 s gave an estimate.*needs a second radar"):
        azacc.monitor([month[1].select(month[1].radar == 0)], scene)
    with pytest.raises(ValueError, match="origin must be a finite"):
        azacc.monitor(month[:1], scene, origin=math.nan)
