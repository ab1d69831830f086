"""Plot files of every format, read by their content: CSV (`azacc._estimation.plots`), ASTERIX datablocks
and pcap/pcapng captures of ASTERIX over UDP (`azacc.io.asterix`); local paths, glob patterns
and fsspec URLs; the files of an archive as chunks read where they are held (`PlotFile`)."""

import dataclasses
from pathlib import Path

import numpy as np

from .._estimation.plots import PlotFileError, Plots, read_csv
from .asterix import is_asterix, read_recording
from .errors import open_plot_file, reading


def read_plots(path: str | Path, names, *, sensors=None, destinations=()) -> Plots:
    """Read a plot file — CSV, ASTERIX datablocks, or a pcap/pcapng capture of ASTERIX over UDP
    (told apart by content, not by name); `names` are the scenario's radar names (the CSV
    `radar` column's values).

    An ASTERIX recording names its radars by SAC/SIC: `sensors` maps them, {(sac, sic): name},
    or pass the `Scenario`, whose radars give `sac` and `sic`; CSV files ignore it.
    `destinations` ("ADDRESS:PORT", ":PORT", … see `azacc.io.capture.Destination`) keeps only
    the datagrams of a capture sent there. `read_plot_file` returns the recording's account of
    what was skipped too.

    Raises `PlotFileError` naming the row (as numbered in the file, header = 1) or the column for
    an unknown radar, a missing column, a non-numeric or NaN cell, a negative range, or a radar of
    the scenario without plots; for ASTERIX, the byte offset of a truncated or corrupt datablock.
    """
    return read_plot_file(path, names, sensors=sensors, destinations=destinations)[0]


@dataclasses.dataclass(frozen=True)
class PlotFile:
    """A plot file of an archive, read when called: a chunk that `estimate_biases` reads where it
    is held (a Dask worker, or this process one file at a time). `names`, `sensors` and
    `destinations` as `read_plots`; `altitude`: km, the target altitude of files whose ranges are
    slant ranges and that carry no altitudes of their own (None: as read); `reference`: keep the
    file's reference reports (ADS-B), else drop them."""

    path: Path | str
    names: tuple[str, ...]
    sensors: object = None
    destinations: tuple = ()
    altitude: float | None = None
    reference: bool = True

    def __call__(self) -> Plots:
        if is_url(self.path):
            plots = _read_url(str(self.path), self.names, self.sensors, self.destinations)
        else:
            plots = read_plots(self.path, self.names, sensors=self.sensors, destinations=self.destinations)
        if not self.reference:
            plots = dataclasses.replace(plots, reference=None)
        if self.altitude is None:
            return plots
        if plots.altitude is not None:
            raise PlotFileError(f"{self.path}: the file carries its plots' altitudes; give no altitude")
        return dataclasses.replace(plots, altitude=np.full(len(plots), float(self.altitude)))

    def __str__(self) -> str:
        return str(self.path)


def is_url(path) -> bool:
    """Whether `path` is an fsspec URL (s3://…, https://…, file://…) rather than a local path."""
    return isinstance(path, str) and "://" in path


def _fsspec():
    try:
        import fsspec
    except ImportError:
        raise PlotFileError(
            "URLs of plot files are read through fsspec, which is not installed: pip install fsspec "
            "(it comes with the extra azacc[distributed]), and the package of the URL's protocol (s3fs, …)"
        ) from None
    return fsspec


def _read_url(url: str, names, sensors, destinations) -> Plots:
    """A plot file at an fsspec URL: fetched into a temporary file and read as `read_plots`
    does; errors name the URL."""
    import tempfile

    fsspec = _fsspec()
    try:
        with fsspec.open(url, "rb") as f:
            data = f.read()
    except (OSError, ValueError) as e:
        raise PlotFileError(f"{url}: cannot read: {e}") from None
    with tempfile.TemporaryDirectory(prefix="azacc-url-") as tmp:
        local = Path(tmp) / (Path(url.split("://", 1)[1]).name or "plots")
        local.write_bytes(data)
        try:
            return read_plots(local, names, sensors=sensors, destinations=destinations)
        except PlotFileError as e:
            raise PlotFileError(str(e).replace(str(local), url)) from None


def plot_files(
    paths, names, *, sensors=None, destinations=(), altitude: float | None = None, reference: bool = True
) -> list[PlotFile]:
    """The plot files of an archive, one chunk each, in the order given: `paths` are paths, glob
    patterns (`*`, `?`, `[…]`, `**`) or fsspec URLs (`s3://bucket/2026-12/*.pcap`, `file://…`;
    fsspec and the protocol's package installed), each pattern's matches sorted by name. A
    `PlotFileError` for a pattern that matches nothing or a path that is not a file. `sensors`
    (a `Scenario` or {(SAC, SIC): name}), `destinations`, `altitude` and `reference` as `PlotFile`."""
    if isinstance(paths, (str, Path)):
        paths = [paths]
    files = []
    named: dict[str, str] = {}
    for pattern in map(str, paths):
        for path in _url_matches(pattern) if is_url(pattern) else _local_matches(pattern):
            key = str(path) if is_url(path) else str(Path(path).resolve())
            if key in named:  # its plots would count twice, and the σ's shrink by √2
                raise PlotFileError(
                    f"{path}: named twice (as {named[key]!r} and {pattern!r}); give each file once"
                )
            named[key] = pattern
            files.append(PlotFile(path, tuple(names), sensors, tuple(destinations), altitude, reference))
    return files


def _url_matches(pattern: str):
    """The files (URLs) of an fsspec URL pattern, sorted; `PlotFileError` for none."""
    fsspec = _fsspec()
    try:
        fs, _, found = fsspec.get_fs_token_paths(pattern)
    except (OSError, ValueError, ImportError) as e:
        raise PlotFileError(f"{pattern}: cannot open: {e}") from None
    found = sorted(p for p in found if not fs.isdir(p))
    if not found:
        raise PlotFileError(f"{pattern}: matches no file")
    for p in found:
        yield fs.unstrip_protocol(p)


def _local_matches(pattern: str):
    """The files (`Path`s) of a local path or glob pattern, sorted, each checked as it comes:
    `PlotFileError` for a pattern that matches nothing, a directory, a missing file."""
    import glob

    if glob.has_magic(pattern):
        matches = sorted(glob.glob(pattern, recursive=True))
        if not matches:
            raise PlotFileError(f"{pattern}: matches no file")
    else:
        matches = [pattern]
    for match in matches:
        if Path(match).is_dir():
            raise PlotFileError(f"{match}: is a directory, not a plot file")
        if not Path(match).exists():
            raise PlotFileError(f"{match}: no such plot file")
        yield Path(match)


def read_plot_file(path: str | Path, names, *, sensors=None, destinations=()):
    """`(plots, recording)`: as `read_plots`, with the `azacc.io.asterix.Recording` of an ASTERIX
    file or capture (what was read and skipped), None for CSV. The file is opened once (a pipe
    works)."""
    path = Path(path)
    names = tuple(names)
    with open_plot_file(path) as f:
        with reading(path):
            head = f.peek(4096)[:4096]
            if is_asterix(head, path.suffix):
                recording = read_recording(path, names, sensors, data=f.read(), destinations=destinations)
                return recording.plots, recording
        if destinations:
            raise PlotFileError(
                f"{path}: destinations select the datagrams of a packet capture; this is a CSV file"
            )
        return read_csv(path, f, names), None
