"""The corrections file: what registration hands on to a tracker, and what `azacc correct`
applies to a recording. One home for its format, written and read here.

A JSON document, `{"format": "azacc bias corrections", "version": 1, ...}`: the scenario, the
recording, the data's time span, the convention (measured = true + bias), the fit's χ²/dof and
counts (`BiasEstimate.as_dict`), and `radars`: per radar name its `sac`, `sic` (when the scenario
gives them) and, per kind estimated, `{"bias": value, "std": σ, "unit": unit}` in the kind's
display unit (deg, m, ppm, ms).
"""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from .._engine.biases import KINDS, display_unit, from_display, to_display

FORMAT = "azacc bias corrections"
VERSION = 1


def corrections_document(estimate, scenario, recording, time_span) -> dict:
    """The corrections file's document for a `BiasEstimate` of `recording` (its path) over the
    `scenario`'s radars, `time_span` (first, last) s the plots used."""
    document = {
        "format": FORMAT,
        "version": VERSION,
        "scenario": scenario.name,
        "recording": str(recording),
        "time_span_s": [float(time_span[0]), float(time_span[1])],
        "convention": "measured = true + bias: subtract each bias from what its radar reports",
        **estimate.as_dict(),
    }
    for k, name in enumerate(scenario.scene.names):
        pair = scenario.sac_sic[k] if scenario.sac_sic else None
        if name in document["radars"] and pair is not None:
            document["radars"][name] = {"sac": pair[0], "sic": pair[1], **document["radars"][name]}
    return document


@dataclasses.dataclass(frozen=True)
class Corrections:
    """The biases of a corrections file: `names` (M,), `sac_sic` ((SAC, SIC) or None each) and
    `biases` {kind: (M,) library units; 0 where a radar's entry lacks the kind}."""

    names: tuple
    sac_sic: tuple
    biases: dict
    path: Path | None = None

    @classmethod
    def read(cls, path) -> "Corrections":
        """Read a corrections file; `ValueError` naming the file, the radar and the key for
        anything that is not one."""
        path = Path(path)
        try:
            document = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ValueError(f"{path}: no such corrections file") from None
        except IsADirectoryError:
            raise ValueError(f"{path}: is a directory, not a corrections file") from None
        except OSError as e:
            raise ValueError(f"{path}: cannot read: {e.strerror}") from None
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise ValueError(f"{path}: not a JSON corrections file ({e})") from None
        return cls.from_document(document, path)

    @classmethod
    def from_document(cls, document, path=None) -> "Corrections":
        """The corrections of a parsed corrections file's `document` (read from `path`, named in
        the messages); `ValueError` naming the radar and the key for anything that is not one."""
        where = f"{path}: " if path is not None else ""
        radars = _radars_of(document, where)
        names, pairs, values = [], [], {kind: [] for kind in KINDS}
        for name, entry in radars.items():
            at = f"{where}radar {name!r}: "
            if not isinstance(entry, dict):
                raise ValueError(f"{at}expected an object of biases, got {type(entry).__name__}")
            pairs.append(_source_of(entry, at))
            for kind in KINDS:
                values[kind].append(_bias_of(kind, entry.get(kind), at))
            names.append(name)
        seen = [p for p in pairs if p is not None]
        if len(set(seen)) < len(seen):
            raise ValueError(f"{where}two radars share a SAC/SIC")
        biases = {k: np.array(v) for k, v in values.items() if any(x != 0 for x in v)}
        return cls(tuple(names), tuple(pairs), biases, path)

    def by_source(self) -> dict:
        """{(SAC, SIC): radar index} of the radars that give them."""
        return {pair: k for k, pair in enumerate(self.sac_sic) if pair is not None}

    def sources(self) -> dict:
        """{(SAC, SIC): radar index} (`by_source`), a `ValueError` where no radar gives them:
        ASTERIX names radars by SAC/SIC, so such a file corrects no recording."""
        sources = self.by_source()
        if not sources:
            raise ValueError(
                f"{'' if self.path is None else f'{self.path}: '}no radar gives its sac and sic; ASTERIX names radars by SAC/SIC "
                "(give the scenario's radars sac and sic, and estimate again)"
            )
        return sources


def _radars_of(document, where: str) -> dict:
    """The document's "radars", once its format and version are checked."""
    if not isinstance(document, dict) or document.get("format") != FORMAT:
        raise ValueError(f'{where}not a corrections file (its "format" is not {FORMAT!r})')
    if document.get("version") != VERSION:
        raise ValueError(
            f"{where}corrections version {document.get('version')!r}; this azacc reads {VERSION}"
        )
    radars = document.get("radars")
    if not isinstance(radars, dict) or not radars:
        raise ValueError(f'{where}"radars" must map each radar\'s name to its biases')
    return radars


def _source_of(entry: dict, at: str) -> tuple[int, int] | None:
    """A radar entry's (SAC, SIC), or None where it gives neither."""
    if "sac" not in entry and "sic" not in entry:
        return None
    pair = (entry.get("sac"), entry.get("sic"))
    if not all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 255 for v in pair):
        raise ValueError(f'{at}"sac" and "sic" must both be integers in [0, 255], got {pair}')
    return pair


def _bias_of(kind: str, item, at: str) -> float:
    """One kind's bias of a radar entry in library units (0 where the entry lacks the kind)."""
    if item is None:
        return 0.0
    bias = item.get("bias") if isinstance(item, dict) else None
    if not isinstance(bias, (int, float)) or isinstance(bias, bool) or not math.isfinite(bias):
        raise ValueError(f'{at}"{kind}" needs a finite "bias", got {item!r}')
    try:
        value = float(from_display(kind, bias, item.get("unit", "")))
    except ValueError as e:
        raise ValueError(f'{at}"{kind}": {e}') from None
    spec = KINDS[kind]
    if not abs(value) <= spec.plausible:
        raise ValueError(
            f'{at}"{kind}" bias {bias:g} {item.get("unit")} is beyond any radar\'s (at most '
            f"±{to_display(kind, spec.plausible):g} {display_unit(kind)}): check the value and its unit"
        )
    return value
