"""How a result shows itself at a REPL: one home for the short repr every result shares.

A result is a frozen dataclass of arrays and numbers. Its default dataclass repr dumps every
array (a 300 × 300 map is 90,000 numbers); `ShortRepr` shows the numbers and short arrays (up
to `INLINE` entries, rounded) and, for longer arrays, their dtype and shape as equinox writes
them (`f64[300,300]`). Results inherit it with `@dataclasses.dataclass(frozen=True, repr=False)`.
"""

import dataclasses

import numpy as np

INLINE = 4  # arrays of at most this many entries are shown by value
_KINDS = {"f": "f", "i": "i", "u": "u", "b": "bool", "c": "c", "U": "str", "O": "object"}


def _array(value) -> str:
    a = np.asarray(value)
    if a.ndim <= 1 and a.size <= INLINE and a.dtype.kind in "fiub":
        return "[" + ", ".join(short(v) for v in a.tolist()) + "]"
    kind = _KINDS.get(a.dtype.kind, a.dtype.kind)
    bits = "" if kind in ("bool", "str", "object") else str(8 * a.dtype.itemsize)
    return f"{kind}{bits}[{','.join(map(str, a.shape))}]"


def _container(value) -> str:
    if isinstance(value, dict):
        if len(value) > INLINE:
            return f"{{{len(value)} entries}}"
        return "{" + ", ".join(f"{k!r}: {short(v)}" for k, v in value.items()) + "}"
    if len(value) > 2 * INLINE:
        return f"({len(value)} items)" if isinstance(value, tuple) else f"[{len(value)} items]"
    inner = ", ".join(short(v) for v in value)
    return f"({inner}{',' * (len(value) == 1)})" if isinstance(value, tuple) else f"[{inner}]"


def _scalar(value) -> str:
    if isinstance(value, (bool, np.bool_)) or value is None:
        return repr(None if value is None else bool(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.6g}"
    return repr(value if len(value) <= 80 else value[:77] + "…")  # a str


def short(value) -> str:
    """One field's value as `ShortRepr` shows it."""
    if value is None or isinstance(value, (bool, int, float, str, np.bool_, np.number)):
        return _scalar(value)
    if hasattr(value, "shape") and hasattr(value, "dtype"):  # NumPy and JAX arrays
        return _array(value)
    if isinstance(value, (dict, tuple, list)):
        return _container(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return f"{type(value).__name__}(…)"
    text = repr(value)
    return text if len(text) <= 60 and "\n" not in text else f"{type(value).__name__}(…)"


class ShortRepr:
    """A dataclass repr that shows numbers and short arrays, and long arrays by shape only."""

    def __repr__(self) -> str:
        fields = (f for f in dataclasses.fields(self) if f.repr)
        return (
            f"{type(self).__name__}("
            + ", ".join(f"{f.name}={short(getattr(self, f.name))}" for f in fields)
            + ")"
        )
