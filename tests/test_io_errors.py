"""The one home of a plot file's opening errors (`azacc.io.errors.open_plot_file`, `reading`):
the same message from every reader, whatever the format."""

import errno
import re
from pathlib import Path

import pytest

import azacc
from azacc.io.asterix import read_recording
from azacc.io.errors import cannot_read, open_plot_file, reading
from azacc.io.plotfiles import read_plot_file

NAMES = ("A",)
SENSORS = {(1, 2): "A"}


def _denied(self, *args, **kwargs):
    raise PermissionError(errno.EACCES, "Permission denied", str(self))


def test_open_plot_file_opens_a_file_for_binary_reading(tmp_path):
    path = tmp_path / "p.ast"
    path.write_bytes(b"\x30\x00\x03")
    with open_plot_file(path) as f:
        assert f.peek(3)[:3] == b"\x30\x00\x03"
        assert f.read() == b"\x30\x00\x03"


@pytest.mark.parametrize(
    "case, message",
    [
        ("missing", "{path}: no such plot file"),
        ("directory", "{path}: is a directory, not a plot file"),
        ("denied", "{path}: cannot read: Permission denied"),
    ],
)
def test_every_reader_says_the_same_of_a_file_it_cannot_open(tmp_path, monkeypatch, case, message):
    path = tmp_path / "plots.ast"
    if case == "directory":
        path.mkdir()
    elif case == "denied":
        path.write_bytes(b"")
        monkeypatch.setattr(Path, "open", _denied)
    expected = "^" + re.escape(message.format(path=path)) + "$"
    with pytest.raises(azacc.PlotFileError, match=expected):
        open_plot_file(path)
    with pytest.raises(azacc.PlotFileError, match=expected):
        read_plot_file(path, NAMES, sensors=SENSORS)
    with pytest.raises(azacc.PlotFileError, match=expected):
        read_recording(path, NAMES, SENSORS)
    with pytest.raises(azacc.PlotFileError, match=expected):
        azacc.read_plots(path, NAMES, sensors=SENSORS)


def test_reading_turns_an_os_error_into_cannot_read(tmp_path):
    path = tmp_path / "p.csv"
    with pytest.raises(azacc.PlotFileError, match=re.escape(f"{path}: cannot read: Input/output error")):
        with reading(path):
            raise OSError(errno.EIO, "Input/output error")
    error = cannot_read(path, OSError(errno.EACCES, "Permission denied"))
    assert isinstance(error, azacc.PlotFileError)
    assert str(error) == f"{path}: cannot read: Permission denied"


def test_reading_lets_other_errors_through(tmp_path):
    with pytest.raises(KeyError):
        with reading(tmp_path / "p.csv"):
            raise KeyError("x")
