"""Results show themselves at a REPL in a line: numbers and short arrays by value, long arrays by
shape (issue 20: `GridMap`, `ZoneResult` and `Plots` printed whole arrays)."""

import dataclasses

import equinox as eqx
import jax
import numpy as np

import azacc
from azacc._results import ShortRepr, short


def test_a_map_repr_names_shapes_not_numbers():
    scene = azacc.scenarios.novosibirsk()
    grid = azacc.evaluate_grid(scene, np.linspace(-100, 300, 201), np.linspace(-100, 400, 251))
    text = repr(grid)
    assert text.startswith("GridMap(x=f64[201], y=f64[251], J=f64[251,201], J_k=f64[251,201,4],")
    assert "names=('A', 'B', 'C', 'D')" in text and "kind='azimuth'" in text
    assert "\n" not in text and "array(" not in text and len(text) < 400


def test_short_arrays_and_numbers_are_shown_by_value():
    assert short(np.array([211.66506419, 321.85046013])) == "[211.665, 321.85]"
    assert short(np.array([True, False])) == "[True, False]"
    assert short(np.zeros((2, 2))) == "f64[2,2]"  # 2-D: by shape, never a multi-line dump
    assert short(jax.numpy.zeros(5, jax.numpy.float32)) == "f32[5]"
    assert short(np.array(["a", "b", "c", "d", "e"])) == "str[5]"
    assert short(np.float64(0.000510528141)) == "0.000510528" and short(np.int64(3)) == "3"
    assert short(tuple("abcdefghij")) == "(10 items)" and short(("x",)) == "('x',)"
    assert short("w" * 100).endswith("…'") and len(short("w" * 100)) == 80


def test_every_public_result_has_a_short_repr():
    # Every public dataclass result either shares ShortRepr or writes its own __repr__ (equinox
    # modules, such as Scene and the requests, print shapes already).
    results = [
        getattr(azacc, name)
        for name in azacc.__all__
        if isinstance(getattr(azacc, name), type)
        and dataclasses.is_dataclass(getattr(azacc, name))
        and not issubclass(getattr(azacc, name), eqx.Module)
    ]
    assert len(results) >= 15
    for cls in results:
        own = "__repr__" in cls.__dict__ and not issubclass(cls, ShortRepr)
        assert issubclass(cls, ShortRepr) or own, cls.__name__
        # A dataclass-generated __repr__ would shadow the shared one.
        if issubclass(cls, ShortRepr):
            assert cls.__repr__ is ShortRepr.__repr__, cls.__name__


def test_plots_and_a_zone_result_in_one_line():
    n = 100_000
    plots = azacc.Plots(
        np.arange(n, dtype=float), np.zeros(n, int), np.ones(n), np.zeros(n), np.zeros(n, int), ("A",), ("a",)
    )
    text = repr(plots)
    assert text.startswith("Plots(time=f64[100000], radar=i64[100000],") and len(text) < 400
    scene = azacc.scenarios.novosibirsk()
    zone = azacc.optimise_zone(scene, (-100.0, 300.0, -100.0, 400.0), starts=2, max_steps=5)
    text = repr(zone)
    x, y = zone.point
    assert f"point=[{x:.6g}, {y:.6g}]" in text and "history=f64[" in text and "\n" not in text
