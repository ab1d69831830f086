"""How many of a thing a request may ask for: counts beyond which a call would run for hours or
exhaust memory rather than answer, each with what to do instead.

One table for the library and the command line: the design optimisers' starts and steps, the
estimator's rounds and steps, a campaign's zones, a flight's headings, a leg's quadrature nodes,
a map's colour levels, a simulation's aircraft, a Monte Carlo's trials. Each public function checks its counts here
before any work or compilation (`check_count`); the CLI reads the same bounds (`cli.common.count_option`). Memory
that depends on more than one count (a map's points times its radars) is `check_memory`'s.
"""

import numpy as np

# name: (the most, what to do instead).
COUNT_LIMITS: dict[str, tuple[int, str]] = {
    "starts": (
        4096,
        "more starts rarely find a better optimum; try other random starts (another key or seed)",
    ),
    "max_steps": (100_000, "a start that has not converged by then will not"),
    "max_rounds": (100, "the χ² gate settles in a few rounds; more change nothing"),
    "zones": (50, "plan the campaign in parts, by region"),
    "headings": (360, "directions half a degree apart give practically the same legs"),
    "nodes": (1024, "Gauss–Legendre converges exponentially: 16 nodes per piece reach rounding"),
    "levels": (1000, "a colour map shows no more levels than that"),
    "aircraft": (1_000_000, "simulate in parts, with different seeds"),
    "trials": (
        1_000_000,
        "a Monte Carlo RMSE's relative standard error is about 1/√(2 trials): 0.07 % at 10⁶ already",
    ),
}


def check_count(value, name: str, limit: str | None = None) -> int:
    """`value` as an int: a whole number from 1 to `COUNT_LIMITS[limit]` (`limit` defaults to
    `name`, which is what the message calls the count: an argument's or an option's name).

    A `ValueError` of one line otherwise, saying how big it may be and what to use instead.
    Whole floats (1e3) are taken; bools, fractions and anything else are not."""
    most, instead = COUNT_LIMITS[name if limit is None else limit]
    whole = isinstance(value, (int, np.integer)) or (
        isinstance(value, (float, np.floating)) and np.isfinite(value) and float(value).is_integer()
    )
    if isinstance(value, (bool, np.bool_)) or not whole or value < 1:
        raise ValueError(f"{name} must be a whole number ≥ 1; got {value!r}")
    if value > most:
        raise ValueError(
            f"{name} {int(value):,} is more than can be done in reasonable time (at most {most:,}): {instead}"
        )
    return int(value)
