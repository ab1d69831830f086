"""examples/multihost_map.py without zarr says so in one line before any process starts (it ended
in the coordinator's 30 s timeout and a traceback, process 0 having failed alone)."""

import builtins
import importlib.util
import sys
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "multihost_map.py"


def _example():
    spec = importlib.util.spec_from_file_location("multihost_map", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_without_zarr_the_example_refuses_at_once(monkeypatch, capsys):
    real = builtins.__import__

    def no_zarr(name, *args, **kwargs):
        if name == "zarr" or name.startswith("zarr."):
            raise ImportError("No module named 'zarr'")
        return real(name, *args, **kwargs)

    example = _example()
    monkeypatch.setattr(builtins, "__import__", no_zarr)
    monkeypatch.setattr(sys, "argv", ["multihost_map.py", "--processes", "2"])
    launched = []
    monkeypatch.setattr(example, "launch", lambda args: launched.append(args) or 0)
    assert example.main() == 2
    assert launched == []
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "needs zarr" in err and "azacc[zarr]" in err


def test_with_zarr_it_goes_on_to_launch(monkeypatch):
    example = _example()
    monkeypatch.setattr(sys, "argv", ["multihost_map.py", "--processes", "2"])
    launched = []
    monkeypatch.setattr(example, "launch", lambda args: launched.append(args.processes) or 0)
    assert example.main() == 0 and launched == [2]
