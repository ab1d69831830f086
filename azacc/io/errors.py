"""The errors of the plot-file readers: `DecodeError`, bytes of a binary format (ASTERIX
datablocks, packet captures) that are not what their format says, at a byte offset, which readers
turn into a `PlotFileError` naming the file; and the opening of a plot file (`open_plot_file`,
`reading`), whose failures every reader reports in the same words."""

import contextlib
from pathlib import Path
from typing import BinaryIO

from .._estimation.plots import PlotFileError


class DecodeError(ValueError):
    """`message` about the bytes at `offset` (of the file, or of the data being decoded)."""

    def __init__(self, offset: int, message: str):
        super().__init__(f"byte {offset}: {message}")
        self.offset, self.message = offset, message


def open_plot_file(path: Path) -> BinaryIO:
    """The plot file `path` opened for binary reading (buffered: `peek` works).

    Arguments:
        path: the file.

    Returns:
        The open file, for the caller to close.

    Raises `PlotFileError` naming the file for one that does not exist, a directory, and one
    that cannot be opened (the system's reason: permission denied, …).
    """
    try:
        return path.open("rb")
    except FileNotFoundError:
        raise PlotFileError(f"{path}: no such plot file") from None
    except IsADirectoryError:
        raise PlotFileError(f"{path}: is a directory, not a plot file") from None
    except OSError as e:
        raise cannot_read(path, e) from None


def cannot_read(path: Path, error: OSError) -> PlotFileError:
    """The error of a plot file that could not be read.

    Arguments:
        path: the file.
        error: why it could not be read (its `strerror` is the reason given).

    Returns:
        The `PlotFileError` "PATH: cannot read: REASON", for the caller to raise.
    """
    return PlotFileError(f"{path}: cannot read: {error.strerror}")


@contextlib.contextmanager
def reading(path: Path):
    """A context in which an `OSError` (reading the plot file `path`) becomes `cannot_read`'s
    `PlotFileError`; other exceptions pass through.

    Arguments:
        path: the file being read, named in the error.
    """
    try:
        yield
    except OSError as e:
        raise cannot_read(path, e) from None
