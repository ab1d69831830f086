"""Progress that tells the truth: compilation shown as such, the time left from measured steps."""

import io

import numpy as np
import pytest

from azacc.cli import common


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def terminal_progress(monkeypatch):
    clock = Clock()
    err = io.StringIO()
    err.isatty = lambda: True
    monkeypatch.setattr(common.time, "perf_counter", clock)
    monkeypatch.setattr(common.sys, "stderr", err)
    return clock, err


def test_time_left_counts_steps_after_compilation(monkeypatch):
    clock, err = terminal_progress(monkeypatch)
    with common.grid_progress() as progress:
        assert err.getvalue().endswith("compiling …\033[K")
        clock.now = 50.0  # the first tile: 49 s of compilation, 1 s of work
        progress(10, 100)
        assert "left" not in err.getvalue().split("\r")[-1]  # no rate yet
        clock.now = 52.0  # 2 s for the next 10 %: the 80 % left take 16 s
        progress(20, 100)
        last = err.getvalue().split("\r")[-1]
    assert "about 16 s left" in last, last


def test_a_new_stage_restarts_the_rate(monkeypatch):
    clock, err = terminal_progress(monkeypatch)
    with common.step_progress() as progress:
        clock.now = 5.0
        progress(10, 100, 1.5)
        clock.now = 6.0
        progress(20, 100, 1.4)
        clock.now = 30.0  # a second stage compiles and starts again from step 10
        progress(10, 100, 1.3)
        assert "left" not in err.getvalue().split("\r")[-1]
        clock.now = 33.0
        progress(20, 100, 1.2)
    assert "about 24 s left" in err.getvalue().split("\r")[-1]


@pytest.mark.slow
def test_zones_progress_reports_a_positive_surrogate_over_all_stages():
    import jax

    import azacc
    from azacc._design.campaign import optimise_zones

    scene = azacc.Scene(
        positions=[[0.0, 0.0], [150.0, 20.0], [40.0, 200.0]],
        sigma_range=[0.05] * 3,
        sigma_azimuth=np.radians([0.05] * 3),
        n=[30] * 3,
        max_range=[300.0] * 3,
    )
    calls = []
    optimise_zones(
        scene, (-50, 200, -50, 250), 2, starts=2, max_steps=20, key=jax.random.key(0),
        progress=lambda *c: calls.append(c),
    )  # fmt: skip
    steps, totals, best = (np.array(c, float) for c in zip(*calls))
    assert (best > 0).all() and np.isfinite(best).all()
    assert len(set(totals)) == 1 and totals[0] == 40  # two stages (coverage) of 20 steps
    assert (np.diff(steps) > 0).all() and steps[-1] <= totals[0]


def test_times_to_target_read_in_a_sensible_unit():
    from azacc._design.traffic import hours_text

    assert [hours_text(h) for h in (0.00588, 0.5, 3.0, 200.0, np.inf)] == [
        "21.2 s",
        "30 min",
        "3 h",
        "8.33 days",
        "never",
    ]
