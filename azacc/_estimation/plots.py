"""Radar plots: the table of measurements, and its CSV file format.

CSV columns: `time_s, radar, range_m, azimuth_deg` and optionally `aircraft` and `altitude_m`.
`radar` holds the radar's name from the scenario file; azimuths are clockwise from north and are
wrapped into [0°, 360°); `aircraft` is any identifier (a number or a call sign). Without
`altitude_m` the ranges are ground ranges on the plane; with it (the target's altitude, from Mode
C for example) they are the radar's slant ranges, and the estimators convert with the Earth's
curvature (`azacc.slant_range`).

`azacc.io.plotfiles` reads a plot file of any format (CSV here, ASTERIX recordings and packet
captures in `azacc.io.asterix`), told apart by content, not by name.
"""

import csv
import dataclasses
import io
import math
import re
from pathlib import Path

import numpy as np

from .._results import ShortRepr
from .reports import Reports

REQUIRED = ("time_s", "radar", "range_m", "azimuth_deg")
_NUMBER = re.compile(r"^[+-]?((\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|inf|infinity|nan)$", re.IGNORECASE)
OPTIONAL = ("aircraft", "altitude_m")


class PlotFileError(ValueError):
    """A plot file that cannot be read; the message names the file, the row or the column."""


@dataclasses.dataclass(frozen=True, repr=False)
class Plots(ShortRepr):
    """Measurements, one row each (NumPy arrays of equal length).

    - `time`: s; `radar`: radar index into `names`; `range`: km; `azimuth`: rad, clockwise from
      north in [0, 2π); `aircraft`: integer id into `aircraft_ids`.
    - `row`: the line of each plot in the file it was read from (None for simulated plots).
    - `altitude`: the target's altitude at each plot, km, when `range` holds slant ranges; None
      when `range` is the ground range on the plane.
    - `duplicates`: the rows of the file dropped because they repeat an earlier row exactly (a
      plot counted twice would shrink the σ's and pull the biases), or None.
    - `reference`: the reference reports (ADS-B) recorded with the plots, `azacc.Reports`, or
      None; `estimate_biases` fits them with the plots of the same aircraft (`select` keeps them
      whole).
    """

    time: np.ndarray
    radar: np.ndarray
    range: np.ndarray
    azimuth: np.ndarray
    aircraft: np.ndarray
    names: tuple[str, ...]
    aircraft_ids: tuple[str, ...]
    row: np.ndarray | None = None
    altitude: np.ndarray | None = None
    duplicates: np.ndarray | None = None  # rows of the file dropped as exact copies of earlier rows
    reference: Reports | None = None

    def __len__(self) -> int:
        return self.time.size

    def select(self, mask) -> "Plots":
        """The rows where `mask` is true."""
        return dataclasses.replace(
            self,
            time=self.time[mask],
            radar=self.radar[mask],
            range=self.range[mask],
            azimuth=self.azimuth[mask],
            aircraft=self.aircraft[mask],
            row=None if self.row is None else self.row[mask],
            altitude=None if self.altitude is None else self.altitude[mask],
        )

    def during(self, start: float, stop: float) -> "Plots":
        """The plots, and the reference reports, with time stamps in [start, stop) s."""
        part = self.select((self.time >= start) & (self.time < stop))
        if self.reference is None:
            return part
        t = self.reference.time
        return dataclasses.replace(part, reference=self.reference.select((t >= start) & (t < stop)))

    def on_plane(self, sites, scene) -> "Plots":
        """The plots as eq. (1) on the tangent plane gives them: plots that radars on the Earth
        measured (each from its own north; `sites`, a `RadarSites`) placed exactly and their
        range and azimuth re-expressed from `scene`'s sites on the plane (`RadarSites.plane_polar`);
        the reference reports placed on the same plane.
        """
        rng, az = sites.plane_polar(
            self.radar, self.range, self.azimuth, self.altitude, scene.positions, scene.height
        )
        reference = None if self.reference is None else self.reference.on_plane(sites.plane)
        return dataclasses.replace(self, range=rng, azimuth=az, reference=reference)

    def ground_ranges(self, heights) -> np.ndarray:
        """The ranges on the plane, km: `range` itself, or its slant ranges converted with the
        radars' antenna `heights` (M,) km and the plots' altitudes."""
        if self.altitude is None:
            return self.range
        from .._engine.earth import ground_range

        return np.asarray(
            ground_range(self.range, np.asarray(heights, np.float64)[self.radar], self.altitude)
        )

    def marks(self, positions, heights=None) -> np.ndarray:
        """The plotted marks (N, 2) km: each radar's site plus the measured (ground) range along
        the measured azimuth; slant ranges are converted with the antenna `heights` (M,) km."""
        p = np.asarray(positions)[self.radar]
        heights = np.zeros(len(self.names)) if heights is None else heights
        ground = self.ground_ranges(heights)
        return p + ground[:, None] * np.stack([np.sin(self.azimuth), np.cos(self.azimuth)], -1)

    def to_csv(self, path: str | Path) -> Path:
        """Write the plots in the CSV format above (range in m, azimuth in degrees)."""
        path = Path(path)
        with path.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow([*REQUIRED, "aircraft"] + (["altitude_m"] if self.altitude is not None else []))
            for i, (t, k, r, a, ac) in enumerate(
                zip(self.time, self.radar, self.range, self.azimuth, self.aircraft)
            ):
                extra = [] if self.altitude is None else [f"{1000 * self.altitude[i]:.1f}"]
                w.writerow(
                    [
                        f"{t:.3f}",
                        self.names[k],
                        f"{1000 * r:.2f}",
                        f"{math.degrees(a):.6f}",
                        self.aircraft_ids[ac],
                        *extra,
                    ]
                )
        return path


def read_csv(path: Path, f, names) -> Plots:
    """The plots of the CSV file `path`, open as the binary file `f` (a UTF-8 text, with or
    without a BOM), for the scenario's radar `names`; `PlotFileError` naming the row or column."""
    # -sig: files saved by spreadsheets start with a BOM
    text = io.TextIOWrapper(f, encoding="utf-8-sig", newline="")
    reader = csv.reader(text)
    try:
        return _parse(path, reader, tuple(names))
    except UnicodeDecodeError:
        raise PlotFileError(f"{path}: not a text (UTF-8 CSV) file") from None
    except csv.Error as e:  # a cell over the csv module's limit (128 KiB), a NUL byte, …
        raise PlotFileError(
            f"{path}, line {reader.line_num}: not a CSV row a plot file can hold ({e})"
        ) from None
    finally:
        text.detach()  # the caller opened `f` and closes it


def _parse(path: Path, reader, names) -> Plots:
    header = _header(path, reader)
    col = {h: header.index(h) for h in header}
    rows, aircraft_ids = _rows(path, reader, header, col, names)
    if not rows:
        raise PlotFileError(f"{path}: no plots after the header")
    times, radars, ranges, azimuths, aircraft, lines, altitudes = (list(v) for v in zip(*rows))
    keys = list(zip(times, radars, ranges, azimuths, aircraft, altitudes))
    first: dict = {}
    unique = np.array([first.setdefault(key, i) == i for i, key in enumerate(keys)])
    duplicates = np.asarray(lines)[~unique]
    if duplicates.size:
        times, radars, ranges, azimuths, aircraft, lines, altitudes = (
            list(np.asarray(v)[unique]) for v in (times, radars, ranges, azimuths, aircraft, lines, altitudes)
        )
    radars = np.asarray(radars)  # a radar without plots is the estimator's to report, not fatal here
    return Plots(
        np.asarray(times),
        radars,
        np.asarray(ranges),
        np.asarray(azimuths),
        np.asarray(aircraft),
        names,
        tuple(aircraft_ids),
        np.asarray(lines),
        np.asarray(altitudes) if "altitude_m" in col else None,
        duplicates if duplicates.size else None,
    )


def _header(path: Path, reader) -> list[str]:
    """The columns of a plot CSV file's header, checked: each named once, the `REQUIRED` ones
    present, none beyond `REQUIRED` and `OPTIONAL`."""
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise PlotFileError(
            f"{path}: empty file; expected a header {','.join(REQUIRED)}[,aircraft]"
        ) from None
    for i, h in enumerate(header):
        if h in header[:i]:
            raise PlotFileError(
                f"{path}: column {h!r} appears twice (columns {header.index(h) + 1} and {i + 1}); "
                "each column must be named once"
            )
    for col in REQUIRED:
        if col not in header:
            raise PlotFileError(f"{path}: missing column {col!r}; the header has {', '.join(header)}")
    unknown = [h for h in header if h not in REQUIRED + OPTIONAL]
    if unknown:
        raise PlotFileError(
            f"{path}: unknown column {unknown[0]!r}; allowed: {', '.join(REQUIRED + OPTIONAL)}"
        )
    return header


def _rows(path: Path, reader, header: list, col: dict, names) -> tuple[list, dict]:
    """The plots of the rows after the header, blank rows skipped: ([(time s, radar index,
    range km, azimuth rad in [0, 2π), aircraft number, line, altitude km)], {aircraft id: its
    number}, numbered in order of first appearance; aircraft "1" without an aircraft column)."""
    index = {n: k for k, n in enumerate(names)}
    numeric = ("time_s", "range_m", "azimuth_deg") + (("altitude_m",) if "altitude_m" in col else ())
    rows, aircraft_ids = [], {}
    for line, row in enumerate(reader, start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(header):
            raise PlotFileError(f"{path}, row {line}: {len(row)} cells, the header has {len(header)}")
        values = _numbers(path, line, row, col, numeric)
        radar = row[col["radar"]].strip()
        if radar not in index:
            raise PlotFileError(
                f"{path}, row {line}: unknown radar {radar!r}; the scenario has {', '.join(names)}"
            )
        ac = row[col["aircraft"]].strip() if "aircraft" in col else "1"
        rows.append(
            (
                values["time_s"],
                index[radar],
                values["range_m"] / 1000,
                math.radians(values["azimuth_deg"]) % (2 * math.pi),
                aircraft_ids.setdefault(ac, len(aircraft_ids)),
                line,
                values.get("altitude_m", 0.0) / 1000,
            )
        )
    return rows, aircraft_ids


def _numbers(path: Path, line: int, row: list, col: dict, numeric: tuple) -> dict:
    """{column: value} of the `numeric` cells of the row at `line`, checked: numbers, finite, a
    range and an altitude ≥ 0."""
    values = {}
    for name in numeric:
        cell = row[col[name]].strip()
        if not _NUMBER.match(cell):  # float() alone would take "1_000"
            raise PlotFileError(f"{path}, row {line}: column {name!r} is not a number: {cell!r}")
        v = float(cell)
        if not math.isfinite(v):
            raise PlotFileError(f"{path}, row {line}: column {name!r} must be finite, got {cell!r}")
        values[name] = v
    if values["range_m"] < 0:
        raise PlotFileError(f"{path}, row {line}: range_m must be ≥ 0, got {values['range_m']:g}")
    if values.get("altitude_m", 0.0) < 0:
        raise PlotFileError(f"{path}, row {line}: altitude_m must be ≥ 0, got {values['altitude_m']:g}")
    return values
