"""Bias monitoring over an archive: one estimate per time window (an hour, a day), each bias as a
time series with its σ, and the windows where a bias moved by more than chance allows.

A window's estimate is `estimate_biases` on the plots of that window (every file that overlaps it,
sliced to it: a track crossing the window's edge is two tracks). Estimates of disjoint windows
rest on disjoint plots, so they are independent: a steady bias's successive difference
d = x_b − x_a is N(0, σ_a² + σ_b²) and its z = d / √(σ_a² + σ_b²) standard normal. A bias
moved where |z| > k, with k set from the false-alarm rate α asked: k = Φ⁻¹(1 − α / 2n) for a
series of n successive differences (Bonferroni), so that a steady bias raises any alarm over the
whole archive with probability at most α.
"""

import dataclasses
import itertools
import math
from collections.abc import Callable
from statistics import NormalDist

import numpy as np

from .._engine.biases import display_unit, kind_index, to_display
from .._results import ShortRepr
from .._units import value_and_sigma
from .chunks import holder_for
from .plots import Plots

MAX_WINDOWS = 100_000  # more windows than this is a window of seconds, not of tracks


@dataclasses.dataclass(frozen=True, repr=False)
class TimeSlice(ShortRepr):
    """The plots of `source` (`Plots`, or a callable that reads them, such as a `PlotFile`) with
    time stamps in [start, stop) s, and its reference reports of that time: a window's share of
    a file, read when called."""

    source: object
    start: float
    stop: float

    def __call__(self) -> Plots:
        plots = self.source if isinstance(self.source, Plots) else self.source()
        return plots.during(self.start, self.stop)

    def __str__(self) -> str:
        return f"{getattr(self.source, 'path', 'plots')} [{self.start:g} s, {self.stop:g} s)"


@dataclasses.dataclass(frozen=True)
class Change:
    """A bias that moved: `radar`, `kind`, the `window` (index) it moved into and that window's
    `start` s; `step` (library units) and its standard deviation `std`; `z` = step / std."""

    radar: str
    kind: str
    window: int
    start: float
    step: float
    std: float
    z: float

    def as_dict(self) -> dict:
        return {
            "radar": self.radar,
            "kind": self.kind,
            "window": self.window,
            "start_s": self.start,
            "step": float(to_display(self.kind, self.step)),
            "std": float(to_display(self.kind, self.std)),
            "unit": display_unit(self.kind),
            "z": self.z,
        }


@dataclasses.dataclass(frozen=True)
class Monitoring:
    """Each bias over the windows of an archive.

    - `names`, `kinds`: the radars and kinds; `starts` (W,) s: each window's start; `window` s.
    - `values`, `std`: (W, qM) kind-major estimates and σ's, library units; NaN where a window
      gave no estimate of that radar (`failures` {window: why} when it gave none at all).
    - `plots`: (W,) the plots each window's fit used, of the files that add bias information
      (`ChunkReport.informative`: not those whose legs one radar alone saw).
    - `false_alarm`: α, the chance that a steady bias raises an alarm over the whole archive;
      `threshold`: the |z| it sets; `changes`: the biases that moved, in time order.
    """

    names: tuple[str, ...]
    kinds: tuple[str, ...]
    starts: np.ndarray
    window: float
    values: np.ndarray
    std: np.ndarray
    plots: np.ndarray
    failures: dict
    false_alarm: float
    threshold: float
    changes: tuple[Change, ...]

    def series(self, kind: str | None = None, radar: str | int = 0) -> tuple[np.ndarray, np.ndarray]:
        """One bias's (values, std) over the windows, library units."""
        k = radar if isinstance(radar, int) else self.names.index(radar)
        j = kind_index(self.kinds, kind) * len(self.names) + k
        return self.values[:, j], self.std[:, j]

    def as_dict(self) -> dict:
        """JSON-ready: per window its start and each radar's biases with σ (display units; null
        where not estimated), the changes, the threshold and the windows without an estimate."""

        def shown(kind, v):
            return None if not math.isfinite(v) else float(to_display(kind, v))

        m = len(self.names)
        windows = []
        for w, start in enumerate(self.starts):
            radars = {
                name: {
                    kind: {
                        "bias": shown(kind, self.values[w, j * m + k]),
                        "std": shown(kind, self.std[w, j * m + k]),
                        "unit": display_unit(kind),
                    }
                    for j, kind in enumerate(self.kinds)
                }
                for k, name in enumerate(self.names)
            }
            entry = {"start_s": float(start), "plots": int(self.plots[w]), "radars": radars}
            if w in self.failures:
                entry["failure"] = self.failures[w]
            windows.append(entry)
        return {
            "kinds": list(self.kinds),
            "window_s": self.window,
            "false_alarm": self.false_alarm,
            "threshold_z": self.threshold,
            "changes": [c.as_dict() for c in self.changes],
            "windows": windows,
        }

    def summary(self) -> list[str]:
        """The changes and the failures in lines of text, each indented two spaces: every bias
        that moved (display units, with its z and the window it moved into), or that none did;
        the first ten windows without an estimate and why, and how many more."""
        lines = []
        for c in self.changes:
            d = c.as_dict()
            step, std = value_and_sigma(d["step"], d["std"])
            lines.append(
                f"  {c.radar} {c.kind}: moved {step} ± {std} {d['unit']} (z = {c.z:+.1f}) "
                f"into window {c.window} (from {c.start:g} s)"
            )
        if not self.changes:
            lines.append("  no bias moved")
        for w, why in list(self.failures.items())[:10]:
            lines.append(f"  window {w} (from {self.starts[w]:g} s): no estimate — {why}")
        if len(self.failures) > 10:
            lines.append(
                f"  … and {len(self.failures) - 10} more windows without an estimate (--json lists them)"
            )
        return lines

    def __repr__(self) -> str:
        moved = "; ".join(
            "{} {} {} ± {} {} in window {}".format(
                c.radar,
                c.kind,
                *value_and_sigma(float(to_display(c.kind, c.step)), float(to_display(c.kind, c.std))),
                display_unit(c.kind),
                c.window,
            )
            for c in self.changes
        )
        return (
            f"Monitoring({len(self.starts)} windows of {self.window:g} s, {len(self.failures)} without an "
            f"estimate; |z| > {self.threshold:.2f} (α = {self.false_alarm:g}): {moved or 'no bias moved'})"
        )


def change_threshold(false_alarm: float, tests: int) -> float:
    """|z| beyond which a successive difference is an alarm: Φ⁻¹(1 − α / 2n) for n tests."""
    if not 0 < false_alarm < 1:
        raise ValueError(f"false_alarm must lie in (0, 1), got {false_alarm:g}")
    return NormalDist().inv_cdf(1 - false_alarm / (2 * max(tests, 1)))


def detect_changes(values, std, false_alarm: float):
    """The alarms of (W, n) series with σ's (NaN where missing): (threshold, [(window, column,
    step, its σ, z)]) comparing each window with the last one before it that has an estimate."""
    values, std = np.asarray(values, np.float64), np.asarray(std, np.float64)
    valid = np.isfinite(values) & np.isfinite(std)
    tests = int(max((valid[:, j].sum() - 1 for j in range(values.shape[1])), default=0))
    k = change_threshold(false_alarm, tests)
    alarms = []
    for j in range(values.shape[1]):
        rows = np.flatnonzero(valid[:, j])
        for a, b in itertools.pairwise(rows):
            step = values[b, j] - values[a, j]
            sd = math.hypot(std[a, j], std[b, j])
            z = step / sd if sd > 0 else math.inf
            if abs(z) > k:
                alarms.append((int(b), j, float(step), float(sd), float(z)))
    return k, sorted(alarms)


def _span(source):
    plots = source if isinstance(source, Plots) else source()
    return None, (float(np.min(plots.time)), float(np.max(plots.time))) if len(plots) else None


def monitor(
    sources,
    scene,
    *,
    window: float = 86400.0,
    origin: float | None = None,
    biases=("azimuth",),
    false_alarm: float = 1e-3,
    client=None,
    progress: Callable[[int, int], None] | None = None,
    **options,
) -> Monitoring:
    """Estimate the biases in every window of an archive and flag the windows where one moved.

    **Arguments:**

    - `sources`: the archive's chunks in any order — `Plots`, or callables that read them
      (`plot_files`); `scene`: the radars.
    - `window`: its length, s (default a day); `origin`: where windows start, s (default the
      first plot's time rounded down to a whole window).
    - `biases`: the kinds to estimate; `false_alarm`: α, the chance that a steady bias raises an
      alarm over the whole archive (default 1e-3).
    - `client`: a `dask.distributed.Client` for every window's fit (`estimate_biases`).
    - `progress`: called as `progress(window, windows)` after each window.
    - `options`: further `estimate_biases` arguments (`leg_duration`, `sites`, `gate_probability`, …).

    **Returns:** a `Monitoring`. A window whose plots give no estimate (too few, one radar) is
    left out of the series, its reason in `failures`; it never stops the others.
    """
    from .._engine.biases import bias_kinds
    from .estimate import estimate_biases

    kinds = bias_kinds(biases)
    if not (math.isfinite(window) and window > 0):
        raise ValueError(f"window must be a positive number of seconds, got {window:g}")
    if origin is not None and not math.isfinite(origin):
        raise ValueError(f"origin must be a finite time, s, got {origin:g}")
    sources = [sources] if isinstance(sources, Plots) else list(sources)
    with holder_for(len(sources), client, spill=False) as spans_of:
        spans = spans_of.start(_span, sources)
    origin, count = _window_count(spans, window, origin)
    m, qm = scene.num_radars, len(kinds) * scene.num_radars
    values = np.full((count, qm), np.nan)
    std = np.full((count, qm), np.nan)
    plots = np.zeros(count, int)
    failures = {}
    for w in range(count):
        lo, hi = origin + w * window, origin + (w + 1) * window
        slices = [
            TimeSlice(s, lo, hi) for s, span in zip(sources, spans) if span and span[0] < hi and span[1] >= lo
        ]
        try:
            if not slices:
                raise ValueError("no plots")
            est = estimate_biases(slices, scene, biases=kinds, client=client, **options)
        except ValueError as e:
            failures[w] = str(e)
        else:
            values[w], std[w] = _window_row(est, scene.names, kinds)
            plots[w] = sum(c.used for c in est.chunks if c.informative)  # not those fitting their legs only
        if progress is not None:
            progress(w + 1, count)
    if len(failures) == count:
        w, why = next(iter(failures.items()))
        raise ValueError(
            f"no window of {window:g} s gave an estimate (window {w}: {why}); a window must hold tracks "
            "that several radars see (hours or days)"
        )
    threshold, alarms = detect_changes(values, std, false_alarm)
    starts = origin + window * np.arange(count)
    changes = tuple(
        Change(scene.names[j % m], kinds[j // m], b, float(starts[b]), step, sd, z)
        for b, j, step, sd, z in alarms
    )
    return Monitoring(
        scene.names,
        kinds,
        starts,
        float(window),
        values,
        std,
        plots,
        failures,
        false_alarm,
        threshold,
        changes,
    )


def _window_count(spans, window: float, origin: float | None) -> tuple[float, int]:
    """(where the windows start, s; how many there are) over the files' time `spans` (s, or
    None for an empty file), or a `ValueError` that says what to change."""
    known = [s for s in spans if s is not None]
    if not known:
        raise ValueError("the archive holds no plots")
    first = min(s[0] for s in known)
    last = max(s[1] for s in known)
    origin = math.floor(first / window) * window if origin is None else float(origin)
    if origin > first:
        raise ValueError(f"origin {origin:g} s lies after the first plot ({first:g} s)")
    count = math.floor((last - origin) / window) + 1
    if count > MAX_WINDOWS:
        raise ValueError(
            f"{count:,} windows of {window:g} s over the archive's {last - first:,.0f} s: at most {MAX_WINDOWS:,}; "
            "a window must hold whole tracks (hours or days, not seconds)"
        )
    return origin, count


def _window_row(est, names, kinds) -> tuple[np.ndarray, np.ndarray]:
    """One window's (values, std) (qM,), kind-major in the order of `names`, library units, from
    its `BiasEstimate` `est` (which may name the radars in another order, or fewer: NaN there)."""
    m = len(names)
    values = np.full(len(kinds) * m, np.nan)
    std = np.full(len(kinds) * m, np.nan)
    for j, kind in enumerate(kinds):
        for k, name in enumerate(est.names):
            values[j * m + names.index(name)] = est.value(kind)[k]
            std[j * m + names.index(name)] = est.std_of(kind)[k]
    return values, std
