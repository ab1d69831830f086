"""Counts a request may ask for (hardening, round 2, class 6): one table, `azacc._limits`, read by
the library's entry points before any work and by the CLI's count options."""

import jax
import numpy as np
import pytest

import azacc
from azacc._design.constraints import halton
from azacc._limits import COUNT_LIMITS, check_count

from .helpers import one_line_error


def scene():
    return azacc.Scene(
        positions=[[0.0, 0.0], [150.0, 20.0], [40.0, 200.0]],
        sigma_range=[0.05] * 3,
        sigma_azimuth=np.radians([0.05] * 3),
        n=[30] * 3,
        names=["A", "B", "C"],
    )


BOX = (-100.0, 300.0, -100.0, 300.0)
BAD_BOX = (1.0, 0.0, 0.0, 1.0)  # refused later than the counts: it shows which check runs first


def test_check_count_takes_whole_numbers_up_to_the_bound():
    most = COUNT_LIMITS["starts"][0]
    assert check_count(most, "starts") == most
    assert check_count(np.int64(3), "starts") == 3
    assert check_count(1e3, "starts") == 1000 and isinstance(check_count(1e3, "starts"), int)
    for bad in (0, -1, 2.5, float("nan"), float("inf"), True, "16", None):
        with pytest.raises(ValueError, match=r"^starts must be a whole number ≥ 1; got"):
            check_count(bad, "starts")
    with pytest.raises(ValueError, match=f"^starts {most + 1:,} is more than .*at most {most:,}") as e:
        check_count(most + 1, "starts")
    assert "\n" not in str(e.value) and "try other random starts" in str(e.value)
    # the message names what the caller calls the count, the bound is the table's entry
    with pytest.raises(ValueError, match=r"^--count 51 is more than .*\(at most 50\): plan the campaign"):
        check_count(51, "--count", "zones")


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda s: azacc.optimise_zone(s, BAD_BOX, starts=10**8), "starts 100,000,000 is more than"),
        (lambda s: azacc.optimise_zone(s, BAD_BOX, starts=1e11), "starts 100,000,000,000 is more than"),
        (lambda s: azacc.optimise_zone(s, BAD_BOX, max_steps=10**12), "max_steps 1,000,000,000,000 is more"),
        (lambda s: azacc.optimise_zone(s, BAD_BOX, starts=0.5), "starts must be a whole number"),
        (
            lambda s: azacc.optimise_sites(s, "C", BAD_BOX, [[80.0, 60.0]], starts=10**8),
            "starts 100,000,000 is more than",
        ),
        (
            lambda s: azacc.optimise_sites(s, "C", BAD_BOX, [[80.0, 60.0]], max_steps=10**6),
            "max_steps 1,000,000 is more than",
        ),
        (lambda s: azacc.optimise_zones(s, BOX, 2, starts=10**8), "starts 100,000,000 is more than"),
        (lambda s: azacc.optimise_zones(s, BOX, 10**6), "count 1,000,000 is more than .*at most 50"),
        (lambda s: azacc.optimise_zones(s, BOX, 2, max_steps=10**9), "max_steps 1,000,000,000 is more"),
        (
            lambda s: azacc.plan_flight(s, np.full((51, 2), 50.0), -1.0, None),
            "zones 51 is more than .*at most 50",
        ),
        (
            lambda s: azacc.plan_flight(s, [[50.0, 50.0]], 0.2, None, headings=10**8),
            "headings 100,000,000 is more than",
        ),
        (
            lambda s: azacc.plan_flight(s, [[50.0, 50.0]], 0.2, None, nodes=10**7),
            "nodes 10,000,000 is more than",
        ),
    ],
)
def test_the_library_refuses_huge_counts_before_any_work(call, match):
    # A bad box (or speed) is checked after the counts: the count's message proves the order.
    with pytest.raises(ValueError, match=match) as e:
        call(scene())
    assert "\n" not in str(e.value)


@pytest.mark.parametrize(
    "options, match",
    [
        (dict(max_rounds=0), "^max_rounds must be a whole number ≥ 1; got 0"),  # was an UnboundLocalError
        (dict(max_rounds=10**6), "^max_rounds 1,000,000 is more than .*the χ² gate settles"),
        (dict(max_steps=2.5), "^max_steps must be a whole number ≥ 1; got 2.5"),  # was a TypeError
        (dict(max_steps=10**9), "^max_steps 1,000,000,000 is more than"),
    ],
)
def test_the_estimator_bounds_its_rounds_and_steps(options, match):
    plots = azacc.Plots(
        np.zeros(8), np.zeros(8, int), np.ones(8), np.zeros(8), np.zeros(8, int), ("A", "B", "C"), ("a",)
    )
    with pytest.raises(ValueError, match=match):
        azacc.estimate_biases(plots, scene(), **options)


@pytest.mark.parametrize(
    "trials, match",
    [
        (10**7, r"^trials 10,000,000 is more than .*1/√\(2 trials\)"),
        (1, r"^validate: trials must be an integer ≥ 2"),
        (2.5, r"^trials must be a whole number ≥ 1; got 2.5"),
        (True, r"^trials must be a whole number"),
    ],
)
def test_validate_bounds_its_trials_before_any_work(trials, match):
    with pytest.raises(ValueError, match=match):
        azacc.validate(scene(), [[100.0, 200.0]], key=jax.random.key(0), trials=trials)


def test_validate_refuses_trials_beyond_memory_with_one_line(monkeypatch):
    import azacc._memory

    # 10⁶ trials of one zone's ~48 plots: over 6 GB by the stated estimate, with 1 GB available.
    monkeypatch.setattr(azacc._memory, "available_bytes", lambda: 2**30)
    with pytest.raises(
        ValueError, match=r"^validate with 1,000,000 trials of \d+ plots at zone .*fewer trials"
    ):
        azacc.validate(scene(), [[100.0, 200.0]], key=jax.random.key(0), trials=10**6)


def test_plot_map_bounds_its_levels_before_drawing():
    pytest.importorskip("matplotlib")
    from azacc.plotting import plot_map

    with pytest.raises(ValueError, match=r"^levels 100,000,000 is more than .*at most 1,000"):
        plot_map(None, levels=10**8)  # refused before the grid is looked at


def test_the_cli_reads_the_librarys_bounds(capsys, monkeypatch):
    # One table: lowering the library's bound lowers the CLI's.
    monkeypatch.setitem(COUNT_LIMITS, "starts", (3, "a test's bound"))
    err = one_line_error(capsys, "optimise", "zone", "--starts", "4")
    assert "--starts 4 is more than can be done in reasonable time (at most 3): a test's bound" in err
    monkeypatch.setitem(COUNT_LIMITS, "zones", (2, "a test's bound"))
    assert "--count 3 is more than" in one_line_error(capsys, "optimise", "zones", "--count", "3")


@pytest.mark.parametrize(
    "args, message",
    [
        (["optimise", "zones", "--count", "51"], "--count 51 is more than"),
        (["optimise", "zones", "--starts", "4097"], "--starts 4,097 is more than"),
        (["optimise", "sites", "--movable", "D", "--starts", "5000"], "--starts 5,000 is more than"),
        (["optimise", "zone", "--max-steps", "100001"], "--max-steps 100,001 is more than"),
        (["map", "--levels", "0"], "--levels must be a whole number ≥ 1; got 0"),
        (["simulate", "--aircraft", "1000001"], "--aircraft 1,000,001 is more than"),
    ],
)
def test_cli_counts_are_refused_with_one_line(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    assert message in one_line_error(capsys, *args)
    assert list(tmp_path.iterdir()) == []


def textbook_halton(count, dims, skip=1):
    primes = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53, 59, 61, 67, 71, 73, 79, 83, 89]
    out = np.zeros((count, dims))
    for d in range(dims):
        for n in range(count):
            f, r, k = 1.0, 0.0, n + skip
            while k > 0:
                f /= primes[d]
                r += f * (k % primes[d])
                k //= primes[d]
            out[n, d] = r
    return out


@pytest.mark.parametrize("count, dims, skip", [(1000, 24, 1), (3000, 2, 7), (1, 1, 0), (0, 3, 1)])
def test_halton_is_the_textbook_sequence(count, dims, skip):
    # Vectorised so that the starts' bound (millions of points) takes seconds: the same numbers.
    np.testing.assert_array_equal(halton(count, dims, skip), textbook_halton(count, dims, skip))
