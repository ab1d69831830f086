"""ASTERIX recordings: radar plots (CAT048, CAT001), north markers (CAT034, CAT002) and ADS-B
target reports (CAT021) in EUROCONTROL's binary format.

A recording is a file of concatenated datablocks, each `CAT (1 byte) | LEN (2 bytes, big-endian,
the whole block) | records`. A record starts with its FSPEC (field specification: one bit per
item of the category's UAP, seven to an octet, the last bit of each octet set when another
octet follows), then the items present, in UAP order.

What is read, from every CAT048 record (UAP of edition 1.32; the items read are unchanged since
edition 1.15, and every other item is skipped by its length):

- I048/010 SAC/SIC: the radar, matched to the scenario's `sac`, `sic` (`Scenario.asterix_sources`);
- I048/140 time of day, 1/128 s. It wraps at midnight: the times are unwrapped in file order (a
  step back of more than 12 h is a new day), so a recording through 00:00 keeps increasing times,
  counted from the midnight before its first record;
- I048/040 RHO (1/256 NM, 1 NM = 1.852 km) and THETA (360°/2¹⁶), the measured slant range and
  azimuth;
- the aircraft: I048/220 aircraft address (labelled by its six hex digits), else I048/161 track
  number (a radar's own numbering: labelled `RADAR/track N`), else a valid I048/070 Mode 3/A
  code (labelled `A` and four octal digits);
- I048/090 flight level (1/4 FL; invalid or garbled codes are ignored): the plots' altitude,
  FL × 100 ft, and then `range` holds slant ranges. A plot without a flight level takes that of
  its aircraft's plots, interpolated in time; when no plot of the recording has one, the ranges
  are ground ranges (`Plots.altitude` is None) as in a CSV file without `altitude_m`.

From CAT034 (edition 1.29 UAP) the north markers (I034/000 = 1) of each radar give its scan
period: I034/041 antenna rotation period where present, else the median spacing of the markers'
I034/030 times; sector messages (I034/000 = 2) are counted.

Legacy radars send CAT001 (editions 1.2 to 1.4; its plot and track UAPs, chosen per record by
I001/020 TYP) with CAT002 service messages. A CAT001 record is read as a CAT048 one: I001/010,
I001/040 (RHO in 1/128 NM), I001/070, I001/090, I001/161 (tracks); its time, I001/141, is the
time of day modulo 512 s, completed from the full time (I002/030, or I034/030) of its radar's
service message before it in the file, else of the first one after it. CAT002 north markers and
sector messages count as CAT034's.

ADS-B ground stations send CAT021 (editions 2.1 to 2.6: one record layout, the UAP taken from
libasterix's generated specification; edition 2.1's I021/271 is read at its two octets). Its
reports are the reference that registration is made against (`azacc.Reports`, in
`Plots.reference`): positions from the aircraft's own navigation, without the radars' biases.
From every CAT021 record, of any ground station:

- I021/040: a report with SIM or TST set (a simulated or test target) is left out;
- the time, on the plots' clock: I021/071 time of applicability for position, else I021/073
  time of message reception for position, else I021/077 time of report transmission (1/128 s),
  unwrapped with the radars' times (I048/140, I034/030, I002/030) in file order, so that ADS-B
  and radar stay consistent through midnight;
- I021/080 target address, naming the aircraft by its six hex digits as I048/220 does;
- I021/131 high-resolution position (180°/2³⁰), else I021/130 (180°/2²³): latitude, longitude;
- I021/140 geometric height (6.25 ft), else I021/145 flight level (1/4 FL): the altitude,
  carried, not fitted (NaN in a report with neither);
- I021/090 NACp (its first extension): each report's σ, `azacc._estimation.reports.sigma_from_nacp` (the
  NACp table's source and the 95 % radius convention are given there); reports below
  `MIN_NACP`, or without a NACp, are left out;
- I021/170 the callsign, kept in the account (`Recording.callsigns`).

Reports left out are counted by reason (`Recording.adsb_skipped`), exact copies (one report
through two ground stations) among them. A recording of CAT021 alone has no plots to estimate
from, and is refused as one without CAT048 or CAT001 plots.

Other categories are skipped whole and counted; so are CAT048 records without
I048/010, I048/140, I048/040 or an identity, and those of a SAC/SIC that the scenario does not
name (with the pairs seen). `read_recording` returns the plots with this account, a `Recording`.
`Plots.row` holds each plot's record's byte offset in the file (a CSV file's plots hold their
line numbers), and `Plots.duplicates` the offsets of records dropped as exact copies of earlier
ones, as for CSV.

A file that cannot be a recording — a length field < 3 or past the end of the file, an FSPEC or
an item running past its datablock, an FSPEC bit that the UAP does not define — raises one
`PlotFileError` naming the file and the byte offset of the datablock or record.

**Why a decoder of its own.** libasterix (PyPI, Zoran Bošnjak; MIT in its metadata, a BSD-3
licence text; pure Python, every category and edition) is a complete, well-kept codec, and the
tests check this module against it. It is too slow for recordings here: ~180 µs a CAT048 record
to decode and ~280 µs to encode on the development machine, so ~3 minutes for 10⁶ plots, and its
6 MB generated module takes ~1.3 s to import (~10 s and 0.5 GB the first time, when Python
compiles it). This module reads exactly the items above: a Python walk finds each record's start
(its layout is cached per FSPEC, so a record costs an FSPEC read and a dictionary look-up), then
NumPy gathers every field of every record at once; the writer packs all records as one NumPy
array. A datablock whose records are alike to its first — one FSPEC, and the same octets
wherever an item's length is told (FX bits, repetition counts, compound primaries) — has every
record start found at once, whatever items of variable length it holds (CAT021's always do).
It reads 10⁶ records in 2–3 s (peak memory ~0.4 GB), CAT048 and CAT021 alike, in datablocks of
some hundred records; a datablock costs ~7 µs of Python, so a file of one record to a block
reads at ~7 s per 10⁶. It needs nothing beyond NumPy.
"""

import dataclasses
import math
from array import array
from pathlib import Path

import numpy as np

from .._estimation.plots import PlotFileError, Plots
from .._estimation.reports import MIN_NACP, NACP_EPU_M, Reports, sigma_from_nacp
from .capture import Capture, capture_format, destinations_of, extract
from .errors import DecodeError, open_plot_file, reading

NM_KM = 1.852
FL_KM = 100 * 0.3048 / 1000  # one flight level (100 ft), km
DAY_S = 86400.0
RHO_MAX_KM = 65535 / 256 * NM_KM  # the largest range I048/040 can carry, ≈ 474.1 km
SUFFIXES = (".ast", ".asterix")  # ASTERIX datablocks; an empty file so named (or a capture's) is read as one
CAPTURE_SUFFIXES = (".pcap", ".pcapng", ".cap")

# Item kinds of a UAP: a fixed number of octets; an FX-extended item (octets of 7 bits, the last
# bit set while another octet follows; its size the most octets it may have, 0 for no limit);
# a repetition (a count octet, then that many elements of `size` octets); a compound (a primary
# part of FX octets, one bit per subfield, then the subfields present); an explicit item (a
# length octet counting itself).
_FIXED, _FX, _REP, _COMPOUND, _EXPLICIT, _RFS = range(6)  # kind None: a spare FRN
# CAT048, edition 1.32, FRN 1..28: (item, kind, size); a compound's size lists its subfields
# (octets, ("rep", element octets), or ("fx",): FX-extended octets), None for spare bits.
_UAP048 = (
    ("010", _FIXED, 2), ("140", _FIXED, 3), ("020", _FX, 0), ("040", _FIXED, 4),
    ("070", _FIXED, 2), ("090", _FIXED, 2), ("130", _COMPOUND, (1,) * 7),
    ("220", _FIXED, 3), ("240", _FIXED, 6), ("250", _REP, 8), ("161", _FIXED, 2),
    ("042", _FIXED, 4), ("200", _FIXED, 4), ("170", _FX, 0),
    ("210", _FIXED, 4), ("030", _FX, 0), ("080", _FIXED, 2), ("100", _FIXED, 4),
    ("110", _FIXED, 2), ("120", _COMPOUND, (2, ("rep", 6))), ("230", _FIXED, 2),
    ("260", _FIXED, 7), ("055", _FIXED, 1), ("050", _FIXED, 2), ("065", _FIXED, 1),
    ("060", _FIXED, 2), ("SP", _EXPLICIT, 0), ("RE", _EXPLICIT, 0),
)  # fmt: skip
# CAT034, edition 1.29, FRN 1..14.
_UAP034 = (
    ("010", _FIXED, 2), ("000", _FIXED, 1), ("030", _FIXED, 3), ("020", _FIXED, 1),
    ("041", _FIXED, 2), ("050", _COMPOUND, (1, None, None, 1, 1, 2)),
    ("060", _COMPOUND, (1, None, None, 1, 1, 1)),
    ("070", _REP, 2), ("100", _FIXED, 8), ("110", _FIXED, 1), ("120", _FIXED, 8),
    ("090", _FIXED, 2), ("RE", _EXPLICIT, 0), ("SP", _EXPLICIT, 0),
)  # fmt: skip
# CAT001, edition 1.2 to 1.4: two UAPs, chosen by I001/020 TYP (0: plot, 1: track); FRN 16..19
# of the plot UAP are spare (None), FRN 21 of both is random field sequencing.
_UAP001_PLOT = (
    ("010", _FIXED, 2), ("020", _FX, 0), ("040", _FIXED, 4), ("070", _FIXED, 2),
    ("090", _FIXED, 2), ("130", _FX, 0), ("141", _FIXED, 2), ("050", _FIXED, 2),
    ("120", _FIXED, 1), ("131", _FIXED, 1), ("080", _FIXED, 2), ("100", _FIXED, 4),
    ("060", _FIXED, 2), ("030", _FX, 0), ("150", _FIXED, 1),
    ("", None, None), ("", None, None), ("", None, None), ("", None, None),
    ("SP", _EXPLICIT, 0), ("RFS", _RFS, 0),
)  # fmt: skip
_UAP001_TRACK = (
    ("010", _FIXED, 2), ("020", _FX, 0), ("161", _FIXED, 2), ("040", _FIXED, 4),
    ("042", _FIXED, 4), ("200", _FIXED, 4), ("070", _FIXED, 2), ("090", _FIXED, 2),
    ("141", _FIXED, 2), ("130", _FX, 0), ("131", _FIXED, 1), ("120", _FIXED, 1),
    ("170", _FX, 0), ("210", _FX, 0), ("050", _FIXED, 2), ("080", _FIXED, 2),
    ("100", _FIXED, 4), ("060", _FIXED, 2), ("030", _FX, 0), ("SP", _EXPLICIT, 0),
    ("RFS", _RFS, 0), ("150", _FIXED, 1),
)  # fmt: skip
# CAT002, edition 1.0 to 1.2 (its service messages: north markers, sector crossings).
_UAP002 = (
    ("010", _FIXED, 2), ("000", _FIXED, 1), ("020", _FIXED, 1), ("030", _FIXED, 3),
    ("041", _FIXED, 2), ("050", _FX, 0), ("060", _FX, 0), ("070", _REP, 2),
    ("100", _FIXED, 8), ("090", _FIXED, 2), ("080", _FX, 0), ("", None, None),
    ("SP", _EXPLICIT, 0), ("RFS", _RFS, 0),
)  # fmt: skip
# CAT021, editions 2.1 to 2.6, FRN 1..49 (libasterix's generated specification, checked edition
# by edition): I021/040 has 3 extents in 2.1 to 2.5 and 5 in 2.6, I021/090 4 (9 in 2.7): both
# are read by their FX bits. I021/271 has 2 octets at most: its second has no FX in 2.1 (its
# last bit is L+W's), and one that must be 0 from 2.2. FRN 43..47 are spare.
_UAP021 = (
    ("010", _FIXED, 2), ("040", _FX, 0), ("161", _FIXED, 2), ("015", _FIXED, 1),
    ("071", _FIXED, 3), ("130", _FIXED, 6), ("131", _FIXED, 8),
    ("072", _FIXED, 3), ("150", _FIXED, 2), ("151", _FIXED, 2), ("080", _FIXED, 3),
    ("073", _FIXED, 3), ("074", _FIXED, 4), ("075", _FIXED, 3),
    ("076", _FIXED, 4), ("140", _FIXED, 2), ("090", _FX, 0), ("210", _FIXED, 1),
    ("070", _FIXED, 2), ("230", _FIXED, 2), ("145", _FIXED, 2),
    ("152", _FIXED, 2), ("200", _FIXED, 1), ("155", _FIXED, 2), ("157", _FIXED, 2),
    ("160", _FIXED, 4), ("165", _FIXED, 2), ("077", _FIXED, 3),
    ("170", _FIXED, 6), ("020", _FIXED, 1), ("220", _COMPOUND, (2, 2, 2, 1)),
    ("146", _FIXED, 2), ("148", _FIXED, 2), ("110", _COMPOUND, (("fx",), ("rep", 15))),
    ("016", _FIXED, 1),
    ("008", _FIXED, 1), ("271", _FX, 2), ("132", _FIXED, 1), ("250", _REP, 8),
    ("260", _FIXED, 7), ("400", _FIXED, 1), ("295", _COMPOUND, (1,) * 23),
    ("", None, None), ("", None, None), ("", None, None), ("", None, None), ("", None, None),
    ("RE", _EXPLICIT, 0), ("SP", _EXPLICIT, 0),
)  # fmt: skip
# The UAPs of each category read: CAT001's chosen per record.
_UAPS = {
    48: (_UAP048,),
    34: (_UAP034,),
    1: (_UAP001_PLOT, _UAP001_TRACK),
    2: (_UAP002,),
    21: (_UAP021,),
}
# The items read: plots (CAT048, CAT001) and service messages (CAT034, CAT002).
_SERVICE = ("010", "000", "030", "041")
_READ001 = ("010", "040", "070", "090", "141", "161")
# The CAT048 items read.
_READ048 = ("010", "140", "040", "070", "090", "220", "161")
# The CAT021 items read: source, descriptor (SIM, TST), times, address, positions, heights,
# quality (NACp), identification.
_READ021 = ("010", "040", "071", "073", "077", "080", "130", "131", "140", "145", "090", "170")


@dataclasses.dataclass(frozen=True)
class Recording:
    """The plots of an ASTERIX recording, and the account of what was read and what was not.

    - `plots`: the CAT048 plots of the scenario's radars (`Plots`; `row` holds byte offsets).
    - `size`: bytes; `datablocks`: datablocks read; `records`: CAT048 records read.
    - `unknown_sources`: {(SAC, SIC): records} of radars the scenario does not name, skipped.
    - `incomplete`: {what is missing: byte offsets of the CAT048 records skipped for it}, for
      "I048/010", "I048/140", "I048/040", "identity" (no I048/220, I048/161 or valid I048/070)
      and "flight level" (no I048/090, nor any of its aircraft's plots, when others have one).
    - `categories`: {category: datablocks} skipped (neither 48 nor 34).
    - `north_markers`: {radar: CAT034 north markers}; `scan_periods`: {radar: s} from them.
      A radar is named by the scenario, or "SAC/SIC" when the scenario does not name it.
    - `sector_messages`: {radar: CAT034 sector crossing messages}.
    - `days`: how many midnights the recording crosses; `duplicates`: records dropped as exact
      copies of earlier ones.
    - `capture`: for a packet capture, its `azacc.io.capture.Capture` (packets, datagrams, the
      datablocks repeated on a redundant path, what was skipped); the offsets above (`incomplete`,
      the plots' `row` and `duplicates`, the reports' `row`) are then frame numbers. None for a
      file of datablocks.
    - `cat001_records`, `cat021_records`: records of those categories read.
    - `reports`: the ADS-B reports of the CAT021 records (`plots.reference`, an `azacc.Reports`),
      None when the recording has none; `adsb_skipped`: {reason: CAT021 records left out}, for
      "simulated or test" (I021/040 SIM or TST set), "no address" (no I021/080), "no time" (no
      I021/071, /073 or /077), "no position" (no I021/131 or /130, or one beyond ±90°, ±180°),
      "no NACp" (no I021/090 NACp, or a reserved one), "low NACp" (below `MIN_NACP`) and
      "duplicate" (an exact copy of an earlier report), each record under its first reason.
    - `adsb_sources`: {(SAC, SIC): CAT021 records} of the ground stations (any is read);
      `callsigns`: {address: the last I021/170 callsign of the aircraft}.
    """

    path: Path
    plots: Plots
    size: int
    datablocks: int
    records: int
    unknown_sources: dict = dataclasses.field(default_factory=dict)
    incomplete: dict = dataclasses.field(default_factory=dict)
    categories: dict = dataclasses.field(default_factory=dict)
    north_markers: dict = dataclasses.field(default_factory=dict)
    scan_periods: dict = dataclasses.field(default_factory=dict)
    days: int = 0
    duplicates: int = 0
    sector_messages: dict = dataclasses.field(default_factory=dict)
    capture: Capture | None = None
    cat001_records: int = 0
    cat021_records: int = 0
    adsb_skipped: dict = dataclasses.field(default_factory=dict)
    adsb_sources: dict = dataclasses.field(default_factory=dict)
    callsigns: dict = dataclasses.field(default_factory=dict)

    @property
    def reports(self) -> Reports | None:
        """The ADS-B reports (`plots.reference`), None without CAT021 records."""
        return self.plots.reference

    @property
    def where(self) -> str:
        """How the offsets of records are counted: "bytes", or "frames" for a capture."""
        return "bytes" if self.capture is None else "frames"

    def summary(self) -> str:
        """One line: what was read and what was skipped."""
        head = f"{self.path.name}: " + ("" if self.capture is None else self.capture.summary() + "; ")
        parts = [
            f"{head}ASTERIX, {self.datablocks:,} datablocks, {self.records:,} CAT048 records"
            + (f", {self.cat001_records:,} CAT001 records" if self.cat001_records else "")
            + (f", {self.cat021_records:,} CAT021 records" if self.cat021_records else "")
            + " → "
            f"{len(self.plots):,} plots of {len(self.plots.aircraft_ids):,} aircraft"
            + (
                ""
                if self.reports is None
                else f", {len(self.reports):,} ADS-B reports of {len(self.reports.aircraft_ids):,} aircraft"
            )
        ]
        if self.adsb_skipped:
            reasons = ", ".join(
                f"{n:,} {why}" + (f" (< {MIN_NACP})" if why == "low NACp" else "")
                for why, n in self.adsb_skipped.items()
            )
            parts.append(f"CAT021 records skipped: {reasons}")
        if self.unknown_sources:
            pairs = ", ".join(f"{a}/{b} ×{n:,}" for (a, b), n in sorted(self.unknown_sources.items()))
            parts.append(f"{sum(self.unknown_sources.values()):,} of unknown SAC/SIC skipped ({pairs})")
        for what, offsets in self.incomplete.items():
            shown = ", ".join(map(str, offsets[:5])) + (" …" if len(offsets) > 5 else "")
            parts.append(f"{len(offsets):,} without {what} skipped ({self.where} {shown})")
        if self.north_markers:
            periods = ", ".join(f"{n} {p:.3g} s" for n, p in self.scan_periods.items())
            parts.append(
                f"{sum(self.north_markers.values()):,} north markers"
                + (f" (scan periods {periods})" if periods else "")
            )
        if self.sector_messages:
            parts.append(f"{sum(self.sector_messages.values()):,} sector messages")
        if self.categories:
            cats = ", ".join(f"CAT{c:03d} ×{n:,}" for c, n in sorted(self.categories.items()))
            parts.append(f"datablocks skipped: {cats}")
        if self.days:
            parts.append(f"crosses midnight {self.days}×")
        if self.duplicates:
            parts.append(f"{self.duplicates:,} duplicate records dropped")
        return "; ".join(parts)

    def as_dict(self) -> dict:
        """The account as JSON-ready values (no plots)."""
        return {
            "file": str(self.path),
            "datablocks": self.datablocks,
            "records": self.records,
            "cat001_records": self.cat001_records,
            "cat021_records": self.cat021_records,
            "plots": len(self.plots),
            "reports": None if self.reports is None else len(self.reports),
            "adsb_skipped": dict(self.adsb_skipped),
            "adsb_sources": {f"{a}/{b}": n for (a, b), n in sorted(self.adsb_sources.items())},
            "callsigns": dict(self.callsigns),
            "unknown_sac_sic": {f"{a}/{b}": n for (a, b), n in sorted(self.unknown_sources.items())},
            "skipped": {what: [int(o) for o in offsets] for what, offsets in self.incomplete.items()},
            "skipped_categories": {str(c): n for c, n in sorted(self.categories.items())},
            "north_markers": dict(self.north_markers),
            "scan_periods_s": dict(self.scan_periods),
            "sector_messages": dict(self.sector_messages),
            "midnights": self.days,
            "duplicates": self.duplicates,
            "offsets": self.where,
            "capture": None if self.capture is None else self.capture.as_dict(),
        }


def is_asterix(head: bytes, suffix: str = "") -> bool:
    """Whether a file that starts with `head` (its first few KiB) is ASTERIX — datablocks, or a
    packet capture of them (`azacc.io.capture`) — rather than CSV.

    A capture starts with its magic number. Text has no control characters other than tab and
    line breaks; ASTERIX datablocks are binary (length fields, FSPECs, small codes), so a head
    with a control byte is ASTERIX, and the parser then names the byte where the file stops
    being a plausible sequence of datablocks. Anything else is CSV, whose reader says if it is
    not UTF-8. An empty file is ASTERIX when its name ends in .ast, .asterix, .pcap, .pcapng or
    .cap.
    """
    if not head:
        return suffix.lower() in SUFFIXES + CAPTURE_SUFFIXES
    return capture_format(head) is not None or any(b < 0x20 and b not in b"\t\n\r\f\v" for b in head[:4096])


def _sources(sources, names) -> dict:
    """{(SAC, SIC): radar index} from {(SAC, SIC): name} (or a Scenario), checked."""
    if hasattr(sources, "asterix_sources"):
        sources = sources.asterix_sources()
    index = {n: k for k, n in enumerate(names)}
    out = {}
    for key, name in dict(sources).items():
        if (
            not isinstance(key, tuple)
            or len(key) != 2
            or not all(isinstance(v, (int, np.integer)) and 0 <= v <= 255 for v in key)
        ):
            raise ValueError(f"sensors: key {key!r} must be a (SAC, SIC) pair of integers in [0, 255]")
        if name not in index:
            raise ValueError(
                f"sensors: radar {name!r} of SAC/SIC {key[0]}/{key[1]} is not among {', '.join(names)}"
            )
        out[(int(key[0]), int(key[1]))] = index[name]
    return out


def _layout(uap, key: bytes, offset: int, category: int):
    """The layout of the records whose FSPEC is `key`: (octets of the FSPEC and the fixed items,
    the steps after the FSPEC, {item: its offset in the record, less the lengths of the variable
    items before it}, {item: the variable items present before it}); the steps are None when
    every item present has a fixed length."""
    fixed, steps, where, before, variable = len(key), [], {}, {}, []
    for octet, byte in enumerate(key):
        for bit in range(7):
            if not byte & (0x80 >> bit):
                continue
            frn = 7 * octet + bit
            if frn >= len(uap) or uap[frn][1] is None:
                raise DecodeError(
                    offset,
                    f"CAT{category:03d} record: its FSPEC sets FRN {frn + 1}, which the UAP does not define",
                )
            item, kind, size = uap[frn]
            if kind == _RFS:
                raise DecodeError(
                    offset, f"CAT{category:03d} record: random field sequencing (FRN {frn + 1}) is not read"
                )
            where[item], before[item] = fixed, tuple(variable)
            if kind == _FIXED:
                fixed += size
                if steps and steps[-1][0] == _FIXED:
                    steps[-1] = (_FIXED, steps[-1][1] + size, item)
                else:
                    steps.append((_FIXED, size, item))
            else:
                variable.append(item)
                steps.append((kind, size, item))
    return fixed, (tuple(steps) if variable else None), where, before


def _fx_octets(buf: bytes, p: int, most: int = 0) -> int:
    """The octets of the FX-extended item that starts at `p`, at most `most` (0: no limit)."""
    q, last = p, (p + most - 1 if most else -1)
    while buf[q] & 1 and q != last:
        q += 1
    return q + 1 - p


def _announced(buf: bytes, p: int) -> tuple[list, int]:
    """The subfields (0-based) that the primary part of a compound item at `p` announces, and
    the offset after that primary part."""
    q, subfields = p, []
    while True:
        subfields.extend(7 * (q - p) + j for j in range(7) if buf[q] & (0x80 >> j))
        q += 1
        if not buf[q - 1] & 1:
            return subfields, q


def _compound_octets(buf: bytes, p: int, size, item: str, record: int, category: int) -> int:
    """The octets of the compound item that starts at `p` (`size`: its subfields, as in the
    UAP): its primary part, then the subfields it announces."""
    subfields, q = _announced(buf, p)
    n = q - p
    for j in subfields:
        sub = size[j] if j < len(size) else None
        if sub is None:
            raise DecodeError(
                record,
                f"CAT{category:03d} record: item I{category:03d}/{item} announces subfield {j + 1}, "
                "which it does not define",
            )
        if not isinstance(sub, tuple):
            n += sub
        elif sub[0] == "rep":
            n += 1 + sub[1] * buf[p + n]
        else:  # FX-extended octets
            n += _fx_octets(buf, p + n)
    return n


def _variable(buf: bytes, p: int, kind: int, size, item: str, record: int, category: int) -> int:
    """The octets of the variable-length item that starts at `p`."""
    if kind == _FX:
        return _fx_octets(buf, p, size)
    if kind == _REP:
        return 1 + size * buf[p]
    if kind == _EXPLICIT:
        if buf[p] < 1:
            raise DecodeError(record, f"CAT{category:03d} record: item I{category:03d}/{item} has length 0")
        return buf[p]
    return _compound_octets(buf, p, size, item, record, category)


def _walk(buf: bytes, pos: int, end: int, uaps, category: int, layouts: dict, starts: array) -> None:
    """Append (record offset << 16 | layout id) to `starts` for every record of the datablock
    whose records span [pos, end). `uaps`: the category's UAP, or CAT001's two (plot, track),
    chosen by each record's I001/020 TYP bit (a layout is then keyed by its FSPEC and TYP)."""
    append, chosen = starts.append, len(uaps) > 1
    first = pos
    try:
        while pos < end:
            f = _fspec_end(buf, pos, end, category)
            lid, fixed, steps, _, _ = _record_layout(buf, pos, f, uaps, category, layouts)
            nxt = _record_end(buf, pos, f, fixed, steps, category)
            if nxt > end:
                raise DecodeError(
                    pos, f"CAT{category:03d} record: its items run past the end of its datablock (byte {end})"
                )
            # A block of records alike to its first (its FSPEC, and the same octets wherever the
            # length of an item is told): every start at once.
            if (
                pos == first
                and not chosen
                and end - pos >= 8 * (nxt - pos)
                and _alike(buf, pos, end, nxt - pos, _marks(buf, pos, f + 1, steps))
            ):
                starts.extend(range(pos << 16 | lid, end << 16, (nxt - pos) << 16))
                return
            append(pos << 16 | lid)
            pos = nxt
    except IndexError:
        raise DecodeError(pos, f"CAT{category:03d} record: its items run past the end of the file") from None


def _fspec_end(buf: bytes, pos: int, end: int, category: int) -> int:
    """The offset of the last octet of the FSPEC of the record at `pos` (its datablock ends at
    `end`)."""
    f = pos
    while buf[f] & 1:
        f += 1
        if f >= end:
            raise DecodeError(pos, f"CAT{category:03d} record: its FSPEC runs past the end of its datablock")
    return f


def _record_layout(buf: bytes, pos: int, f: int, uaps, category: int, layouts: dict) -> tuple:
    """The layout (its id, then `_layout`'s) of the record at `pos`, whose FSPEC ends at `f`,
    from `layouts` ({key: layout}) or made and added there. `uaps` as `_walk`'s."""
    key, uap = buf[pos : f + 1], uaps[0]
    if len(uaps) > 1:  # I001/020 (FRN 2) follows I001/010 (FRN 1, 2 octets) when present
        typ = buf[f + 1 + 2 * (key[0] >> 7)] >> 7 if key[0] & 0x40 else 0
        key, uap = key + bytes([typ]), uaps[typ]
    layout = layouts.get(key)
    if layout is None:
        if len(layouts) > 0xFFFF:
            raise DecodeError(pos, f"CAT{category:03d}: more than 65,536 different FSPECs")
        fspec = key[:-1] if len(uaps) > 1 else key
        layout = layouts[key] = (len(layouts), *_layout(uap, fspec, pos, category))
    return layout


def _record_end(buf: bytes, pos: int, f: int, fixed: int, steps, category: int) -> int:
    """The offset after the record at `pos` (its FSPEC ends at `f`; `fixed`, `steps`: its
    layout's)."""
    if steps is None:
        return pos + fixed
    nxt = f + 1
    for kind, size, item in steps:
        nxt += size if kind == _FIXED else _variable(buf, nxt, kind, size, item, pos, category)
    return nxt


class _Marks:
    """The octets that tell the length of the record at `pos`, gathered: their offsets in the
    record, and the bits of each that count."""

    def __init__(self, pos: int, at: int):
        self.pos = pos
        self.offsets, self.masks = list(range(at - pos)), [0xFF] * (at - pos)  # the FSPEC

    def add(self, q: int, mask: int) -> None:
        self.offsets.append(q - self.pos)
        self.masks.append(mask)

    def fx(self, buf: bytes, q: int, most: int = 0) -> int:
        """The FX bits of the octets from `q` (at most `most`); returns the offset after them."""
        last = q + most - 1 if most else -1
        while True:
            self.add(q, 0x01)
            if not buf[q] & 1 or q == last:
                return q + 1
            q += 1

    def compound(self, buf: bytes, at: int, size) -> None:
        """A compound item's primary part, then what tells the lengths of its subfields."""
        q = self.fx(buf, at)
        for r in range(at, q):
            self.add(r, 0xFE)
        for j in _announced(buf, at)[0]:
            sub = size[j]
            if not isinstance(sub, tuple):
                q += sub
            elif sub[0] == "rep":
                self.add(q, 0xFF)
                q += 1 + sub[1] * buf[q]
            else:
                q = self.fx(buf, q)


def _marks(buf: bytes, pos: int, at: int, steps) -> tuple[list, list]:
    """The octets that tell the length of the record at `pos` (its FSPEC ends before `at`; its
    layout's `steps`): (their offsets in the record, the bits of each that count). A record
    alike in these to one that was walked has its layout and its length."""
    marks = _Marks(pos, at)
    for kind, size, item in steps or ():
        if kind == _FIXED:
            at += size
            continue
        n = _variable(buf, at, kind, size, item, pos, 0)
        if kind == _FX:
            marks.fx(buf, at, size)
        elif kind == _COMPOUND:  # its primary part, then what tells the lengths of its subfields
            marks.compound(buf, at, size)
        else:  # a repetition's count, an explicit length
            marks.add(at, 0xFF)
        at += n
    return marks.offsets, marks.masks


def _alike(buf: bytes, pos: int, end: int, length: int, marks) -> bool:
    """Whether [pos, end) is a whole number of `length`-octet records, every one alike to the
    first in the octets `marks` (`_marks`: offsets and the bits that count)."""
    if (end - pos) % length:
        return False
    offsets, masks = marks
    rows = np.frombuffer(buf, np.uint8, end - pos, pos).reshape(-1, length)[:, offsets]
    return not ((rows ^ rows[0]) & np.array(masks, np.uint8)).any()


def _read_blocks(buf: bytes, layouts: dict) -> tuple:
    """Walk the datablocks: ({category read: record starts}, {skipped category: datablocks},
    datablocks), for the categories of `_UAPS` (`layouts` gets each one's layouts)."""
    size = len(buf)
    starts = {cat: array("q") for cat in _UAPS}
    for cat in _UAPS:
        layouts.setdefault(cat, {})
    skipped: dict[int, int] = {}
    pos = blocks = 0
    while pos < size:
        cat = buf[pos]
        length = buf[pos + 1] << 8 | buf[pos + 2] if size - pos >= 3 else None
        problem = None
        if length is None:
            problem = (
                f"{size - pos} trailing byte(s), too few for a datablock header (3 bytes): truncated file?"
            )
        elif cat == 0:
            problem = "category 0 is not an ASTERIX category"
        elif length < 3:
            problem = f"CAT{cat:03d} datablock: length field {length} < 3 (the header alone is 3 bytes)"
        elif pos + length > size:
            problem = (
                f"CAT{cat:03d} datablock: length field {length} runs past the end of the file "
                f"({size - pos} bytes left): truncated file?"
            )
        if problem is not None:
            if pos == 0:
                problem = "neither a UTF-8 CSV file nor an ASTERIX recording: " + problem
            raise DecodeError(pos, problem)
        if cat in _UAPS:
            _walk(buf, pos + 3, pos + length, _UAPS[cat], cat, layouts[cat], starts[cat])
        else:
            skipped[cat] = skipped.get(cat, 0) + 1
        pos += length
        blocks += 1
    return starts, skipped, blocks


_POPCOUNT = np.array([bin(i).count("1") for i in range(256)], np.int64)


def _fx_length(b: np.ndarray, o: np.ndarray, most: int = 0) -> np.ndarray:
    """Octets of the FX-extended items at offsets `o`, at most `most` (0: no limit)."""
    n = np.ones(o.size, np.int64)
    more = (b[o] & 1).astype(bool)
    k = 1
    while more.any() and k != most:
        n += more
        more &= (b[np.where(more, o + k, 0)] & 1).astype(bool)
        k += 1
    return n


def _fields(b: np.ndarray, starts: array, layouts: dict, items, uap) -> tuple:
    """(record offsets (N,), {item: offsets (N,), -1 where absent}) for the records `starts`,
    the variable-length items before each item accounted for, per layout (`uap`: every UAP the
    layouts come from, for the variable items' kinds)."""
    packed = np.frombuffer(starts, np.int64) if len(starts) else np.zeros(0, np.int64)
    rec, lid = packed >> 16, packed & 0xFFFF
    kinds = {item: (kind, size) for table in uap for item, kind, size in table if kind not in (None, _FIXED)}
    needed = _needed(items, layouts)
    variables = [v for v in needed if v in kinds]
    base, after = _layout_tables(layouts, needed, variables)
    offsets, lengths = {}, np.zeros((rec.size, max(len(variables), 1)), np.int64)
    for item in _in_order(needed, variables, after):
        i = needed.index(item)
        r = base[lid, i] if rec.size else np.zeros(0, np.int64)
        has = r >= 0
        if not has.any():
            offsets[item] = np.full(rec.size, -1, np.int64)
            continue
        o = np.where(has, rec + r + np.sum(after[lid, i] * lengths, -1), -1)
        offsets[item] = o
        if item in kinds:
            n = _lengths(b, o, has, item, *kinds[item])
            lengths[:, variables.index(item)] = np.where(has, n, 0)
    return rec, {item: offsets[item] for item in items}


def _needed(items, layouts: dict) -> list:
    """The items asked for and every variable item before one of them in some layout."""
    needed, todo = [], list(items)
    while todo:
        item = todo.pop()
        if item not in needed:
            needed.append(item)
            todo.extend(v for _, (_, _, _, _, before) in layouts.items() for v in before.get(item, ()))
    return needed


def _layout_tables(layouts: dict, needed: list, variables: list) -> tuple[np.ndarray, np.ndarray]:
    """(base (layouts, items): each `needed` item's offset in the records of each layout, less
    the lengths of the variable items before it, -1 where absent; after (layouts, items,
    variables): whether each of `variables` comes before the item in the layout)."""
    base = np.full((max(len(layouts), 1), len(needed)), -1, np.int64)
    after = np.zeros((max(len(layouts), 1), len(needed), max(len(variables), 1)), bool)
    for _, (k, _, _, where, before) in layouts.items():
        base[k] = [where.get(item, -1) for item in needed]
        for i, item in enumerate(needed):
            for v in before.get(item, ()):
                after[k, i, variables.index(v)] = True
    return base, after


def _in_order(needed: list, variables: list, after: np.ndarray) -> list:
    """The `needed` items, each once the lengths of the variable items before it are known."""
    order, pending = [], list(needed)
    while pending:
        ready = next(
            x
            for x in pending
            if all(variables[j] in order for j in np.flatnonzero(after[:, needed.index(x)].any(0)))
        )
        order.append(ready)
        pending.remove(ready)
    return order


def _lengths(b: np.ndarray, o: np.ndarray, has: np.ndarray, item: str, kind: int, size) -> np.ndarray:
    """(N,) the octets of the variable item `item` (`kind`, `size` of its UAP) at offsets `o`,
    where `has`."""
    at = np.where(has, o, 0)
    if kind == _FX:
        return _fx_length(b, at, size)
    if kind == _REP:
        return 1 + size * b[at].astype(np.int64)
    if kind == _EXPLICIT:
        return b[at].astype(np.int64)
    if len(size) <= 7 and all(sub == 1 for sub in size):
        # a compound of 1-octet subfields (I048/130), announced by its first octet
        return _fx_length(b, at) + _POPCOUNT[b[at] & 0xFE]
    # any other compound, record by record (the walk has checked them)
    view = memoryview(b)
    n = np.zeros(o.size, np.int64)
    n[has] = [_variable(view, int(p), kind, size, item, 0, 0) for p in o[has]]
    return n


def _source_lookup(sources: dict) -> np.ndarray:
    """(65536,) radar index of every SAC/SIC word, -1 for those not in {(SAC, SIC): index}."""
    lookup = np.full(1 << 16, -1, np.int64)
    for (sac, sic), k in sources.items():
        lookup[sac << 8 | sic] = k
    return lookup


TRUNCATED_TICKS = 1 << 16  # I001/141: the time of day modulo 512 s, in 1/128 s


def complete_truncated(truncated, reference) -> np.ndarray:
    """Times (1/128 s since the recording's first midnight) from CAT001's truncated times of day
    (I001/141, modulo 512 s) and a full time near each (`reference`, same unit): the time of
    day whose remainder is `truncated` nearest the reference, on its day or the next or the
    previous one (a day, 86,400 s, is not a whole number of 512 s periods: the remainders
    restart at every midnight)."""
    truncated, reference = np.asarray(truncated, np.int64), np.asarray(reference, np.int64)
    day, period = int(DAY_S * 128), TRUNCATED_TICKS
    midnight = reference - reference % day
    of_day = reference - midnight
    same = truncated + period * np.round((of_day - truncated) / period).astype(np.int64)
    same = np.where(same >= day, same - period, same)
    same = np.where(same < 0, same + period, same)
    last = truncated + period * ((day - 1 - truncated) // period)  # the previous day's last
    candidates = np.stack([same, day + truncated, last - day])
    best = np.argmin(np.abs(candidates - of_day), axis=0)
    return midnight + np.take_along_axis(candidates, best[None], 0)[0]


def _uint(b: np.ndarray, o: np.ndarray, octets: int) -> np.ndarray:
    """Big-endian unsigned integers of `octets` bytes at offsets `o` (0 where o < 0)."""
    if o.size and o.min() < 0:
        o = np.where(o >= 0, o, 0)
    v = np.zeros(o.size, np.int64)
    for j in range(octets):
        v = v << 8 | b[o + j]
    return v


def _unwrap_days(offsets: np.ndarray, tod: np.ndarray) -> tuple[np.ndarray, int]:
    """Days to add to each time of day (1/128 s) taken in file order (`offsets`): a step back
    of more than half a day is a midnight, a step forward of more than half a day a late record
    from before one. Returns (days (N,), midnights crossed)."""
    if tod.size == 0:
        return np.zeros(0, np.int64), 0
    order = np.argsort(offsets, kind="stable")
    step = np.diff(tod[order])
    half = int(DAY_S * 128 / 2)
    k = np.concatenate([[0], np.cumsum((step < -half).astype(np.int64) - (step > half))])
    days = np.empty_like(k)
    days[order] = k
    return days, int(k.max() - k.min())


def _int(b: np.ndarray, o: np.ndarray, octets: int) -> np.ndarray:
    """Big-endian two's complement integers of `octets` bytes at offsets `o` (0 where o < 0)."""
    v = _uint(b, o, octets)
    return v - ((v >> (8 * octets - 1)) << (8 * octets))


def _numbered(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(each key's number (N,), the distinct keys in the order numbered): 0, 1, … in order of
    first appearance."""
    ids, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty(ids.size, np.int64)
    rank[order] = np.arange(ids.size)
    return rank[inverse.ravel()], ids[order]


def _copies(columns) -> np.ndarray:
    """(N,) whether each row of the integer `columns` (each (N,)) repeats an earlier row exactly."""
    n = columns[0].size
    # Sort by a hash of the row (stable: copies stay in file order), compare neighbours.
    digest = np.zeros(n, np.uint64)
    with np.errstate(over="ignore"):
        for c in columns:
            digest = (digest ^ c.astype(np.uint64)) * np.uint64(0x9E3779B97F4A7C15)
    order = np.argsort(digest, kind="stable")
    repeat = np.zeros(n, bool)
    if n > 1:
        same = digest[order[1:]] == digest[order[:-1]]
        for c in columns:
            same &= c[order[1:]] == c[order[:-1]]
        repeat[order[1:]] = same
    return repeat


# ICAO's 6-bit characters of I021/170 (Annex 10, vol. IV): A–Z, space, 0–9; others are dropped.
_ICAO_CHARS = {
    **{i: chr(ord("A") + i - 1) for i in range(1, 27)},
    0x20: " ",
    **{0x30 + i: str(i) for i in range(10)},
}
LAT_LSB_DEG = 180 / 2**30  # I021/131; I021/130's LSB is 128 of these, 180/2²³ °
FT_KM = 0.3048 / 1000
HEIGHT_LSB_FT = 6.25  # I021/140
_GREATER_THAN = 0x7FFF  # I021/140: a height above what it can carry


def _callsign(code: int) -> str:
    """The callsign of an I021/170 word (eight 6-bit characters, the first in the top bits)."""
    return "".join(_ICAO_CHARS.get(code >> (42 - 6 * i) & 0x3F, "") for i in range(8)).strip()


def _reports(b: np.ndarray, rec: np.ndarray, o: dict, ticks: np.ndarray, has_t: np.ndarray):
    """The ADS-B reports of the CAT021 records at offsets `rec` (their items at `o`, their times
    `ticks` 1/128 s where `has_t`): (`Reports`, {reason: records skipped}, {(SAC, SIC): records},
    {address: callsign}); None without CAT021 records."""
    if rec.size == 0:
        return None
    sid = _uint(b, o["010"], 2)
    pairs, counts = np.unique(sid[o["010"] >= 0], return_counts=True)
    sources = {(int(p) >> 8, int(p) & 0xFF): int(n) for p, n in zip(pairs, counts)}
    descriptor = _extension(b, o["040"])  # I021/040's first extension: DCR GBS SIM TST SAA CL FX
    flagged = (descriptor >= 0) & (_uint(b, descriptor, 1) & 0x30 != 0)
    has_address = o["080"] >= 0
    address = _uint(b, o["080"], 3)
    lat, lon, placed = _adsb_positions(b, o)
    quality = _extension(b, o["090"])  # I021/090's first extension: NICbaro SIL NACp FX
    nacp = np.where(quality >= 0, _uint(b, quality, 1) >> 1 & 0x0F, -1)
    known = (nacp >= 0) & (nacp <= max(NACP_EPU_M))  # 12..15 are reserved
    keep, skipped = _screened(
        rec.size,
        (
            (flagged, "simulated or test"),
            (~has_address, "no address"),
            (~has_t, "no time"),
            (~placed, "no position"),
            (~known, "no NACp"),
            (nacp < MIN_NACP, "low NACp"),
        ),
    )
    height, fl = _int(b, o["140"], 2), _int(b, o["145"], 2)
    has_height = (o["140"] >= 0) & (height != _GREATER_THAN)
    has_fl = o["145"] >= 0
    # Exact copies (the same report through two ground stations, or sent twice) are dropped.
    altitude_code = np.where(has_height, height, np.where(has_fl, (1 << 20) + fl, 1 << 40))
    kept = np.flatnonzero(keep)
    repeat = _copies([c[kept] for c in (ticks, address, lat, lon, altitude_code, nacp)])
    if repeat.any():
        skipped["duplicate"] = int(repeat.sum())
    kept = kept[~repeat]
    aircraft, ids = _numbered(address[kept])
    altitude = None
    if (has_height[kept] | has_fl[kept]).any():
        altitude = np.where(
            has_height[kept],
            height[kept] * HEIGHT_LSB_FT * FT_KM,
            np.where(has_fl[kept], fl[kept] / 4 * FL_KM, np.nan),
        )
    reports = Reports(
        ticks[kept] / 128,
        aircraft,
        tuple(f"{a:06X}" for a in ids),
        np.stack([lat[kept], lon[kept]], -1) * LAT_LSB_DEG,
        sigma_from_nacp(nacp[kept]),
        "wgs84",
        altitude,
        rec[kept],
    )
    return reports, skipped, sources, _callsigns(b, o, address, has_address & (o["170"] >= 0) & ~flagged)


def _extension(b: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The offsets of the second octet of the FX items at `at`, -1 where one has none."""
    more = (at >= 0) & (b[np.where(at >= 0, at, 0)] & 1).astype(bool)
    return np.where(more, at + 1, -1)


def _adsb_positions(b: np.ndarray, o: dict) -> tuple:
    """(latitude, longitude (N,) in LAT_LSB_DEG, whether each is a position within ±90°, ±180°)
    of CAT021 records: I021/131, else I021/130."""
    high, low = o["131"] >= 0, o["130"] >= 0
    lat = np.where(high, _int(b, o["131"], 4), 128 * _int(b, o["130"], 3))  # LAT_LSB_DEG
    lon = np.where(
        high,
        _int(b, np.where(high, o["131"] + 4, -1), 4),
        128 * _int(b, np.where(low, o["130"] + 3, -1), 3),
    )
    placed = (high | low) & (np.abs(lat) <= 1 << 29) & (np.abs(lon) <= 1 << 30)  # ±90°, ±180°
    return lat, lon, placed


def _screened(n: int, reasons) -> tuple[np.ndarray, dict]:
    """(which of `n` records are kept (N,), {reason: records left out}): `reasons` are (bad
    (N,), reason), each record counted under its first."""
    keep = np.ones(n, bool)
    skipped = {}
    for bad, why in reasons:
        if (keep & bad).any():
            skipped[why] = int((keep & bad).sum())
        keep &= ~bad
    return keep, skipped


def _callsigns(b: np.ndarray, o: dict, address: np.ndarray, named: np.ndarray) -> dict:
    """{address: callsign}: each aircraft's last I021/170 callsign in the file, of the records
    `named`."""
    callsigns = {}
    if named.any():
        code = _uint(b, o["170"], 6)[named][::-1]
        who, last = np.unique(address[named][::-1], return_index=True)
        for a, c in zip(who, code[last]):
            text = _callsign(int(c))
            if text:
                callsigns[f"{a:06X}"] = text
    return callsigns


def read_recording(
    path: str | Path, names, sensors, *, data: bytes | None = None, destinations=()
) -> Recording:
    """Read an ASTERIX recording: the CAT048 plots of the radars `names`, identified by
    `sensors` ({(SAC, SIC): radar name}, or a `Scenario` with `sac`, `sic` for every radar).
    `data`: the file's bytes, when already read (`path` then only names it).

    A packet capture (pcap, pcapng) is read through `azacc.io.capture`: its UDP datagrams of
    ASTERIX, those sent to `destinations` (`Destination`s, or strings `Destination.parse` reads)
    when any are given; `Recording.capture` says what it held, and the plots' `row` are frame
    numbers.

    Raises `PlotFileError` naming the file and the byte offset for a file that is not a
    sequence of datablocks, and for no plots of some radar of `names` (as `read_plots` does);
    `ScenarioError` for a scenario whose radars lack `sac`, `sic`.
    """
    path = Path(path)
    names = tuple(names)
    if sensors is None:
        raise PlotFileError(
            f"{path}: an ASTERIX recording identifies its radars by SAC/SIC (I048/010): give each "
            "radar of the scenario `sac` and `sic` keys (read_plots(..., sensors={(sac, sic): name}))"
        )
    if hasattr(sensors, "asterix_sources"):
        sensors = sensors.asterix_sources()
    try:
        source_index = _sources(sensors, names)
        destinations = destinations_of(destinations)
    except ValueError as e:
        raise PlotFileError(f"{path}: {e}") from None
    if data is not None:
        return _decode(path, data, names, source_index, destinations)
    with open_plot_file(path) as f, reading(path):
        buf = f.read()
    return _decode(path, buf, names, source_index, destinations)


def _decode(path: Path, buf: bytes, names: tuple, source_index: dict, destinations: tuple) -> Recording:
    if capture_format(buf[:4]) is None:
        if destinations:
            raise PlotFileError(
                f"{path}: destinations ({', '.join(map(str, destinations))}) select the datagrams of a "
                "packet capture; this file is ASTERIX datablocks without packets"
            )
        try:
            return _read(path, buf, names, source_index)
        except DecodeError as e:
            raise PlotFileError(f"{path}, byte {e.offset}: {e.message}") from None
    try:
        extracted = extract(buf, destinations)
    except DecodeError as e:
        raise PlotFileError(f"{path}, byte {e.offset}: {e.message}") from None
    if not extracted.data:
        raise PlotFileError(f"{path}: no UDP datagram of ASTERIX datablocks ({extracted.capture.summary()})")
    try:
        recording = _read(path, extracted.data, names, source_index, extracted.capture)
    except DecodeError as e:
        frame = int(extracted.frame_of(e.offset))
        raise PlotFileError(f"{path}, frame {frame}: {e.message}") from None
    plots, reports = recording.plots, recording.reports
    if reports is not None:
        reports = dataclasses.replace(reports, row=extracted.frame_of(reports.row))
    frames = dataclasses.replace(
        plots,
        row=extracted.frame_of(plots.row),
        duplicates=None if plots.duplicates is None else extracted.frame_of(plots.duplicates),
        reference=reports,
    )
    incomplete = {
        what: tuple(int(f) for f in extracted.frame_of(v)) for what, v in recording.incomplete.items()
    }
    return dataclasses.replace(recording, plots=frames, size=len(buf), incomplete=incomplete)


def _read(
    path: Path, buf: bytes, names: tuple, source_index: dict, capture: Capture | None = None
) -> Recording:
    if not buf:
        raise PlotFileError(f"{path}: empty file, no ASTERIX datablocks")
    layouts: dict = {}
    starts, skipped, blocks = _read_blocks(buf, layouts)
    b = np.frombuffer(buf, np.uint8)
    rec48, o48 = _fields(b, starts[48], layouts[48], _READ048, _UAPS[48])
    rec01, o01 = _fields(b, starts[1], layouts[1], _READ001, _UAPS[1])
    rec_s, o_s = _service_fields(b, starts, layouts)
    rec21, o21 = _fields(b, starts[21], layouts[21], _READ021, _UAPS[21])
    lookup = _source_lookup(source_index)
    ((ticks48, has48), (ticks_s, has_s), (ticks21, has21)), midnights = _clock(
        b, [(rec48, o48["140"]), (rec_s, o_s["030"]), (rec21, _time021(o21))]
    )
    sid_s = np.where(o_s["010"] >= 0, _uint(b, o_s["010"], 2), -1)
    ticks01, has01 = _complete_cat001(b, rec01, o01, rec_s[has_s], sid_s[has_s], ticks_s[has_s])
    north_markers, scan_periods, sector_messages = _service_messages(
        b, o_s, sid_s, ticks_s, has_s, lambda sid: _radar_name(sid, lookup, names)
    )
    table = _plot_records(b, (rec48, o48, ticks48, has48), (rec01, o01, ticks01, has01))
    radar, identity, keep, unknown_sources, incomplete = _usable(b, table, lookup)
    adsb = _reports(b, rec21, o21, ticks21, has21)
    plots = _plots_of(b, table, names, radar, identity, keep, incomplete, None if adsb is None else adsb[0])
    recording = Recording(
        path,
        plots,
        len(buf),
        blocks,
        int(rec48.size),
        unknown_sources,
        {what: tuple(int(x) for x in v) for what, v in incomplete.items()},
        skipped,
        north_markers,
        scan_periods,
        midnights,
        0 if plots.duplicates is None else int(plots.duplicates.size),
        sector_messages,
        capture,
        int(rec01.size),
        cat021_records=int(rec21.size),
        adsb_skipped={} if adsb is None else adsb[1],
        adsb_sources={} if adsb is None else adsb[2],
        callsigns={} if adsb is None else adsb[3],
    )
    if len(plots) == 0:
        raise PlotFileError(
            f"{path}: no CAT048 or CAT001 plots of the scenario's radars ({recording.summary()})"
        )
    return recording


def _service_fields(b: np.ndarray, starts: dict, layouts: dict) -> tuple:
    """(record offsets (N,), {item: offsets (N,)}) of the service messages, CAT034's then
    CAT002's, for the items `_SERVICE`."""
    service = [_fields(b, starts[c], layouts[c], _SERVICE, _UAPS[c]) for c in (34, 2)]
    rec = np.concatenate([r for r, _ in service])
    return rec, {item: np.concatenate([o[item] for _, o in service]) for item in _SERVICE}


def _time021(o21: dict) -> np.ndarray:
    """The offsets of each CAT021 record's time: I021/071, else /073, else /077 (-1: none)."""
    return np.where(o21["071"] >= 0, o21["071"], np.where(o21["073"] >= 0, o21["073"], o21["077"]))


def _clock(b: np.ndarray, timed: list) -> tuple[list, int]:
    """Full times of day (3 octets, 1/128 s) of several kinds of record, unwrapped together in
    file order (`_unwrap_days`), so that plots, service messages and ADS-B reports stay on one
    clock through midnight. `timed`: [(record offsets (N,), offsets of their times (N,), -1 where
    absent)]. Returns ([(ticks (N,), 1/128 s since the midnight before the first record, 0 where
    absent; whether each has a time (N,))], midnights crossed)."""
    tods = [(rec, _uint(b, o, 3), o >= 0) for rec, o in timed]
    days, midnights = _unwrap_days(
        np.concatenate([rec[has] for rec, _, has in tods]),
        np.concatenate([tod[has] for _, tod, has in tods]),
    )
    out, at = [], 0
    for rec, tod, has in tods:
        ticks = np.zeros(rec.size, np.int64)
        n = int(has.sum())
        ticks[has] = tod[has] + days[at : at + n] * int(DAY_S * 128)
        out.append((ticks, has))
        at += n
    return out, midnights


def _complete_cat001(b: np.ndarray, rec01, o01: dict, rec_s, sid_s, ticks_s) -> tuple:
    """CAT001's times: I001/141 holds the time of day modulo 512 s, completed by its radar's
    service message (CAT002, or CAT034; those with a time: offsets `rec_s`, SAC/SIC words
    `sid_s`, times `ticks_s`) before it in the file, else the first one after it. Returns
    (ticks (N,), 1/128 s; whether each record has a time (N,))."""
    sid01, has141 = _uint(b, o01["010"], 2), (o01["141"] >= 0) & (o01["010"] >= 0)
    truncated = _uint(b, o01["141"], 2)
    has01, ticks01 = np.zeros(rec01.size, bool), np.zeros(rec01.size, np.int64)
    for sid in np.unique(sid01[has141]):
        mine, theirs = has141 & (sid01 == sid), sid_s == sid
        if theirs.any():
            order = np.argsort(rec_s[theirs], kind="stable")
            full = ticks_s[theirs][order]
            reference = full[np.clip(np.searchsorted(rec_s[theirs][order], rec01[mine]) - 1, 0, None)]
            ticks01[mine] = complete_truncated(truncated[mine], reference)
            has01[mine] = True
    return ticks01, has01


def _radar_name(sid, lookup: np.ndarray, names: tuple) -> str:
    """The scenario's name of a SAC/SIC word (`lookup`: `_source_lookup`), else "SAC/SIC"."""
    k = int(lookup[sid])
    return names[k] if k >= 0 else f"{sid >> 8}/{sid & 0xFF}"


def _service_messages(b: np.ndarray, o_s: dict, sid_s, ticks_s, has_s, radar_name) -> tuple:
    """The service messages (I034/000, I002/000 = 1 north marker, 2 sector crossing) of each
    radar (SAC/SIC words `sid_s`, -1 without I034/010; times `ticks_s` where `has_s`; named by
    `radar_name`): ({radar: north markers}, {radar: scan period s}, {radar: sector messages}).
    The scan period is the median I034/041 where given, else the markers' median spacing."""
    north_markers, scan_periods, sector_messages = {}, {}, {}
    message = np.where((sid_s >= 0) & (o_s["000"] >= 0), _uint(b, o_s["000"], 1), 0)
    for sid, n in zip(*np.unique(sid_s[message == 2], return_counts=True)):
        sector_messages[radar_name(sid)] = int(n)
    marker = message == 1
    period = _uint(b, o_s["041"], 2)
    for sid in np.unique(sid_s[marker]):
        mine = marker & (sid_s == sid)
        name = radar_name(sid)
        north_markers[name] = int(mine.sum())
        given = mine & (o_s["041"] >= 0)
        times = np.sort(ticks_s[mine & has_s])
        if given.any():
            scan_periods[name] = float(np.median(period[given])) / 128
        elif times.size >= 2:
            scan_periods[name] = float(np.median(np.diff(times))) / 128
    return north_markers, scan_periods, sector_messages


@dataclasses.dataclass(frozen=True)
class _PlotRecords:
    """The plot records of CAT048 and CAT001 as one table (N,): each record's category (48 or
    1), byte offset `rec`, item offsets `o` ({item: (N,)}, -1 where absent; named by CAT048's
    items), time `ticks` (1/128 s since the first midnight) where `has_t`, whether it carries a
    time item (`stamped`), RHO (`rho256`, 1/256 NM) and THETA (360°/2¹⁶)."""

    cat: np.ndarray
    rec: np.ndarray
    o: dict
    has_t: np.ndarray
    ticks: np.ndarray
    stamped: np.ndarray
    rho256: np.ndarray
    theta: np.ndarray

    def note(self, incomplete: dict, bad: np.ndarray, what48: str, what01: str) -> None:
        """Add the offsets of the records `bad` to `incomplete`, under `what48` for CAT048's,
        `what01` for CAT001's, each list sorted."""
        for what, c in ((what48, 48), (what01, 1)):
            sel = bad & (self.cat == c)
            if sel.any():
                incomplete[what] = np.sort(
                    np.concatenate([incomplete.get(what, np.zeros(0, np.int64)), self.rec[sel]])
                )


def _plot_records(b: np.ndarray, cat048: tuple, cat001: tuple) -> _PlotRecords:
    """The `_PlotRecords` of CAT048 and CAT001, each given as (record offsets, {item: offsets},
    ticks, whether each has a time)."""
    rec48, o48, ticks48, has48 = cat048
    rec01, o01, ticks01, has01 = cat001
    absent = np.full(rec01.size, -1, np.int64)  # CAT001 has no I001/220
    o = {
        item: np.concatenate([o48[item], o01.get(item, absent)])
        for item in ("010", "040", "070", "090", "161", "220")
    }
    return _PlotRecords(
        cat=np.repeat([48, 1], [rec48.size, rec01.size]),
        rec=np.concatenate([rec48, rec01]),
        o=o,
        has_t=np.concatenate([has48, has01]),
        ticks=np.concatenate([ticks48, ticks01]),
        stamped=np.concatenate([has48, o01["141"] >= 0]),
        rho256=np.concatenate([_uint(b, o48["040"], 2), 2 * _uint(b, o01["040"], 2)]),
        theta=_uint(b, o["040"] + 2 * (o["040"] >= 0), 2),
    )


def _identity(b: np.ndarray, o: dict, radar: np.ndarray) -> np.ndarray:
    """(N,) each plot's aircraft as a key (`_aircraft_name` reads it): its I048/220 address,
    else its radar's I048/161 track number, else a valid I048/070 Mode 3/A code; -1 for none."""
    address = _uint(b, o["220"], 3)
    track = _uint(b, o["161"], 2) & 0x0FFF
    mode_a = _uint(b, o["070"], 2)
    valid_a = (o["070"] >= 0) & ((mode_a & 0xC000) == 0)
    return np.where(
        o["220"] >= 0,
        (1 << 40) | address,
        np.where(
            o["161"] >= 0,
            (2 << 40) | (radar << 12) | track,
            np.where(valid_a, (3 << 40) | (mode_a & 0x0FFF), -1),
        ),
    )


def _aircraft_name(key, names: tuple) -> str:
    """The label of an aircraft key of `_identity`: six hex digits, "RADAR/track N" or "A" and
    four octal digits."""
    kind, value = int(key) >> 40, int(key) & ((1 << 40) - 1)
    if kind == 1:
        return f"{value:06X}"
    if kind == 2:
        return f"{names[value >> 12]}/track {value & 0x0FFF}"
    return f"A{value:04o}"


def _usable(b: np.ndarray, t: _PlotRecords, lookup: np.ndarray) -> tuple:
    """Which plot records make plots: (radar index (N,), -1 for none; aircraft key (N,),
    `_identity`; keep (N,); {(SAC, SIC): records} of unknown radars; {what is missing: offsets}
    of the records skipped for it)."""
    has_source = t.o["010"] >= 0
    sid = _uint(b, t.o["010"], 2)
    radar = np.where(has_source, lookup[sid], -1)
    unknown = has_source & (radar < 0)
    pairs, counts = np.unique(sid[unknown], return_counts=True)
    unknown_sources = {(int(p) >> 8, int(p) & 0xFF): int(n) for p, n in zip(pairs, counts)}
    keep = radar >= 0
    identity = _identity(b, t.o, radar)
    incomplete: dict[str, np.ndarray] = {}
    for bad, what48, what01 in (
        (~has_source, "I048/010", "I001/010"),
        (keep & ~t.stamped, "I048/140", "I001/141"),
        (keep & t.stamped & ~t.has_t, "", "time of day (no CAT002 of its radar)"),
        (keep & t.has_t & (t.o["040"] < 0), "I048/040", "I001/040"),
        (keep & t.has_t & (t.o["040"] >= 0) & (identity < 0), "identity", "identity"),
    ):
        t.note(incomplete, bad, what48, what01)
        keep &= ~bad
    return radar, identity, keep, unknown_sources, incomplete


def _fill_flight_levels(t: _PlotRecords, kept, aircraft, has_fl, fl, incomplete: dict) -> tuple:
    """Flight levels (FL, NaN where unknown) of the plots `kept` (indices into `t`; aircraft
    numbers `aircraft`; `has_fl` where known) filled from the same aircraft's plots,
    interpolated in time; the plots still without one are dropped and noted in `incomplete`.
    Returns (flight levels, aircraft, kept)."""
    t_kept = t.ticks[kept] / 128
    for a in np.unique(aircraft[~has_fl]):
        mine = aircraft == a
        known = mine & has_fl
        if known.any():
            order = np.argsort(t_kept[known], kind="stable")
            fill = mine & ~has_fl
            fl[fill] = np.interp(t_kept[fill], t_kept[known][order], fl[known][order])
    missing = np.isnan(fl)
    if missing.any():
        dropped = np.zeros(t.rec.size, bool)
        dropped[kept[missing]] = True
        t.note(incomplete, dropped, "flight level", "flight level")
        fl, aircraft, kept = fl[~missing], aircraft[~missing], kept[~missing]
    return fl, aircraft, kept


def _plots_of(b, t: _PlotRecords, names, radar, identity, keep, incomplete: dict, reference) -> Plots:
    """The `Plots` of the records `keep` of `t` (I048/090 the altitude, filled in or the plot
    dropped into `incomplete`; aircraft numbered in order of first appearance, as the CSV reader
    does), exact copies of earlier plots dropped into `Plots.duplicates`."""
    fl_word = _uint(b, t.o["090"], 2)
    has_fl = (t.o["090"] >= 0) & ((fl_word & 0xC000) == 0)
    quarter_fl = np.where(fl_word & 0x2000, (fl_word & 0x3FFF) - 0x4000, fl_word & 0x3FFF)
    aircraft, ids = _numbered(identity[keep])
    aircraft_ids = tuple(_aircraft_name(key, names) for key in ids)
    kept = np.flatnonzero(keep)
    altitude = None
    if has_fl[kept].any():
        fl = np.where(has_fl[kept], quarter_fl[kept] / 4.0, np.nan)
        if not has_fl[kept].all():
            fl, aircraft, kept = _fill_flight_levels(t, kept, aircraft, has_fl[kept], fl, incomplete)
        altitude = fl * FL_KM
    # Renumber the aircraft when some were dropped with their plots.
    used, aircraft = np.unique(aircraft, return_inverse=True)
    aircraft_ids = tuple(aircraft_ids[i] for i in used)
    aircraft = aircraft.ravel()
    rho, theta = t.rho256[kept], t.theta[kept]
    columns = [t.ticks[kept], radar[kept], rho, theta, aircraft]
    if altitude is not None:
        columns.append(quarter_fl[kept] if has_fl[kept].all() else np.round(altitude * 1e6).astype(np.int64))
    repeat = _copies(columns)
    offsets = t.rec[kept]
    duplicates = offsets[repeat]
    unique = ~repeat
    return Plots(
        t.ticks[kept][unique] / 128,
        radar[kept][unique],
        rho[unique] / 256 * NM_KM,
        (theta[unique] / 65536) * (2 * math.pi),
        aircraft[unique],
        names,
        aircraft_ids,
        offsets[unique],
        None if altitude is None else altitude[unique],
        duplicates if duplicates.size else None,
        reference,
    )


_HEX_DIGITS = set("0123456789ABCDEFabcdef")


def _address_book(*ids) -> dict:
    """{aircraft id: 24-bit address} for I048/220 and I021/080, one book for the plots and the
    reports of a recording, so that an aircraft keeps its address in both: the ids themselves
    when all are integers below 2²⁴ (the simulator numbers its aircraft 1, 2, …), else their
    value when all are six hex digits (as this module names addresses), else 1, 2, … in order of
    first appearance."""
    names = list(dict.fromkeys(a for group in ids for a in group))
    for base in (10, 16):
        if base == 16 and not all(len(a) == 6 and set(a) <= _HEX_DIGITS for a in names):
            break
        try:
            numbers = [int(a, base) for a in names]
        except ValueError:
            continue
        if all(0 <= v < 1 << 24 for v in numbers) and len(set(numbers)) == len(numbers):
            return dict(zip(names, numbers))
    if len(names) >= 1 << 24:
        raise ValueError("more than 2²⁴ − 1 aircraft: a 24-bit address cannot tell them apart")
    return {a: k + 1 for k, a in enumerate(names)}


def _addresses(plots: Plots, book: dict | None = None) -> np.ndarray:
    """(N,) 24-bit aircraft addresses of the plots, from `book` (`_address_book`, by default the
    plots' own)."""
    book = _address_book(plots.aircraft_ids) if book is None else book
    return np.array([book[a] for a in plots.aircraft_ids], np.int64).reshape(-1)[plots.aircraft]


def _bytes(values: np.ndarray, octets: int) -> np.ndarray:
    """(N, octets) big-endian bytes of integers (two's complement for negative ones)."""
    values = np.asarray(values, np.int64)
    return np.stack([(values >> (8 * (octets - 1 - j))) & 0xFF for j in range(octets)], -1).astype(np.uint8)


def nacp_of_sigma(sigma) -> np.ndarray:
    """The NACp (I021/090) of reports of σ `sigma` km per axis (array): the largest category
    whose σ (`azacc._estimation.reports.sigma_from_nacp`, its EPU / 2.448) is at least `sigma`, so that a
    report never claims more accuracy than it has and a σ of the table reads back exactly; 0
    ("unknown", which the reader leaves out) beyond NACp 1's 7.6 km."""
    table = sigma_from_nacp(np.arange(1, max(NACP_EPU_M) + 1))  # decreasing with the category
    sigma = np.asarray(sigma, np.float64)
    return np.sum(table >= sigma[..., None] * (1 - 1e-9), -1).astype(np.int64)


def _report_rows(reports: Reports, sac: int, sic: int, book: dict) -> tuple[np.ndarray, np.ndarray]:
    """CAT021 records of `reports`: ((N, 24) octets, each record's length (N,), 22 without
    I021/140). Addresses from `book` (`_address_book`)."""
    for name, value in (("sac", sac), ("sic", sic)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= value <= 255:
            raise ValueError(f"{name} must be an integer in [0, 255] (I021/010), got {value!r}")
    if reports.frame != "wgs84":
        raise ValueError(
            f"reports on frame {reports.frame!r}: CAT021 carries latitude and longitude (frame 'wgs84')"
        )
    n = len(reports)
    position = np.asarray(reports.position, np.float64).reshape(-1, 2)
    lat, lon = position[:, 0], position[:, 1]
    if not (np.all(np.isfinite(position)) and np.all(np.abs(lat) <= 90)):
        raise ValueError("a report's latitude is not finite or beyond ±90°")
    lat = np.round(lat / LAT_LSB_DEG).astype(np.int64)
    lon = np.round(((lon + 180) % 360 - 180) / LAT_LSB_DEG).astype(np.int64)
    ticks = np.round(np.asarray(reports.time, np.float64) * 128).astype(np.int64) % int(DAY_S * 128)
    address = np.array([book[a] for a in reports.aircraft_ids], np.int64).reshape(-1)[
        np.asarray(reports.aircraft, np.int64)
    ]
    if reports.altitude is None:
        height = np.full(n, np.nan)
    else:
        height = np.round(np.asarray(reports.altitude, np.float64) / FT_KM / HEIGHT_LSB_FT)
    has_height = np.isfinite(height)
    if np.any(np.abs(height[has_height]) >= _GREATER_THAN):
        raise ValueError("a height beyond ±204,793 ft, the most I021/140 can carry")
    height = np.where(has_height, height, 0).astype(np.int64)
    nacp = nacp_of_sigma(reports.sigma)
    quality = np.stack([np.ones(n, np.int64), nacp << 1], -1).astype(np.uint8)  # I021/090, two octets
    head = np.concatenate(
        [
            # FSPEC: FRN 1 /010, 2 /040, 5 /071, 7 /131; 11 /080; 16 /140, 17 /090.
            np.stack([np.full(n, 0xCB), np.full(n, 0x11), np.where(has_height, 0x60, 0x20)], -1).astype(
                np.uint8
            ),
            np.tile(np.array([sac, sic, 0x20], np.uint8), (n, 1)),  # /040: ATP 1, a 24-bit address
            _bytes(ticks, 3),
            _bytes(lat, 4),
            _bytes(lon, 4),
            _bytes(address, 3),
        ],
        -1,
    )
    tail = np.where(
        has_height[:, None],
        np.concatenate([_bytes(height, 2), quality], -1),
        np.concatenate([quality, np.zeros((n, 2), np.uint8)], -1),
    )
    return np.concatenate([head, tail], -1).reshape(n, 24), np.where(has_height, 24, 22)


BLOCK_WINDOW_S = 1.0  # a datablock holds one category's records of one second at most


def _datablocks(tables, block_records: int) -> tuple:
    """Records as datablocks, one category to a block, at most `block_records` to one and all of
    one second (`BLOCK_WINDOW_S`), as a radar sends a datablock per sector and a ground station
    one per second: the categories of a recording are not cut into blocks of a record or two
    where their records alternate. The blocks are in the time order of their first records, the
    records of a block in time order. `tables`: [(category, octets (N, W), lengths (N,), times s
    (N,))], blocks starting at equal times in the order of `tables`. Returns (the bytes, [each
    table's records' offsets (N,)], each datablock's start (B,), the time of its first record
    (B,))."""
    index = np.concatenate([np.full(len(t[3]), i) for i, t in enumerate(tables)]).astype(np.int64)
    which = np.concatenate([np.arange(len(t[3])) for t in tables]).astype(np.int64)
    times = np.concatenate([np.asarray(t[3], np.float64) for t in tables])
    window = np.floor(times / BLOCK_WINDOW_S)
    order = np.lexsort((times, index, window))
    index, which, times, window = index[order], which[order], times[order], window[order]
    cuts = np.flatnonzero((np.diff(index) != 0) | (np.diff(window) != 0)) + 1
    first = np.r_[0, cuts] if index.size else np.zeros(0, np.int64)
    runs = []  # (first time, table, records) of every block
    for k, run, at in zip(index[first], np.split(which, cuts) if index.size else [], first):
        for start in range(0, run.size, block_records):
            runs.append((times[at + start], int(k), run[start : start + block_records]))
    runs.sort(key=lambda r: (r[0], r[1]))
    pieces, pos, blocks = [], 0, []
    offsets = [np.zeros(len(t[3]), np.int64) for t in tables]
    for time, k, chunk in runs:
        cat, rows, lengths, _ = tables[k]
        size = lengths[chunk]
        body = rows[chunk]
        if np.any(size != rows.shape[1]):
            body = body[np.arange(rows.shape[1]) < size[:, None]]
        length = 3 + body.size
        if length > 0xFFFF:
            raise ValueError(
                f"block_records={block_records}: a CAT{cat:03d} datablock of {length:,} bytes, "
                "beyond the 65,535 its length field can carry"
            )
        blocks.append((pos, time))
        pieces.append(bytes([cat, length >> 8, length & 0xFF]))
        pieces.append(body.tobytes())
        offsets[k][chunk] = pos + 3 + np.cumsum(size) - size
        pos += length
    starts = np.array([b[0] for b in blocks], np.int64)
    return b"".join(pieces), offsets, starts, np.array([b[1] for b in blocks], np.float64)


def encode_reports(reports: Reports, sac: int, sic: int, *, block_records: int = 256) -> bytes:
    """`reports` (frame "wgs84") as CAT021 datablocks of edition 2.x, from the ground station
    `sac`, `sic`: I021/010, I021/040 (ATP: a 24-bit address; SIM = TST = 0), I021/071 the time
    of day of applicability (1/128 s), I021/131 latitude and longitude (180°/2³⁰), I021/080 the
    address (`_address_book` of the reports' aircraft ids), I021/140 the altitude as geometric
    height (6.25 ft) where it is finite, I021/090 the NACp (`nacp_of_sigma`: the read σ is the
    table's, at least the report's). Records in time order, at most `block_records` to a
    datablock. Raises `ValueError` for reports on a plane, a latitude beyond ±90° or a height
    beyond I021/140's."""
    rows, lengths = _report_rows(reports, sac, sic, _address_book(reports.aircraft_ids))
    return _datablocks([(21, rows, lengths, reports.time)], block_records)[0]


def write_recording(
    path: str | Path,
    plots: Plots,
    sensors,
    scans=None,
    *,
    block_records: int = 256,
    reports: Reports | None = None,
    adsb_source: tuple[int, int] | None = None,
) -> np.ndarray:
    """Write `plots` (and `reports`, CAT021 from `adsb_source`) as an ASTERIX recording
    (`encode_recording`); returns each plot's record's byte offset (N,)."""
    data, offsets, _, _ = encode_recording(
        plots, sensors, scans, block_records=block_records, reports=reports, adsb_source=adsb_source
    )
    Path(path).write_bytes(data)
    return offsets


def encode_recording(
    plots: Plots,
    sensors,
    scans=None,
    *,
    block_records: int = 256,
    reports: Reports | None = None,
    adsb_source: tuple[int, int] | None = None,
) -> tuple:
    """`plots` as ASTERIX datablocks: (their bytes, each plot's record's byte offset (N,), each
    datablock's start offset (B,) and the time of its first record, s (B,)).

    - CAT048 records: I048/010 SAC/SIC from `sensors` ({(SAC, SIC): radar name}, or a Scenario),
      I048/140 the time of day (time mod 24 h, 1/128 s), I048/040 range and azimuth (1/256 NM,
      360°/2¹⁶), I048/090 the flight level (1/4 FL) when the plots carry altitudes, I048/220 the
      aircraft address (`_address_book`).
    - CAT034 north markers (I034/010, /000 = 1, /030, /041 the scan period), when `scans` (the
      radars' `Scans`) is given: one per scan of every radar, at phase + j × period, over the
      span of the plots.
    - CAT021 records of `reports` (`encode_reports`), when given, from the ground station
      `adsb_source` (SAC, SIC); an aircraft of the same id in the plots and the reports has one
      address in both. `plots.reference` is written only when passed as `reports`.

    Datablocks as `_datablocks` makes them: one category's records of one second at most
    `block_records` to a block, the blocks in time order (at equal times a north marker first,
    then plots, then reports). Raises `ValueError` for a
    radar without SAC/SIC, a range beyond 256 NM, a flight level beyond I048/090's ±2048 FL, and
    what `encode_reports` refuses.
    """
    names = tuple(plots.names)
    pair_of = _radar_pairs(sensors, names, plots.radar)
    if reports is not None and adsb_source is None:
        raise ValueError("reports need the SAC/SIC of their ground station: adsb_source=(sac, sic)")
    book = _address_book(plots.aircraft_ids, () if reports is None else reports.aircraft_ids)
    sac_sic = np.array([pair_of.get(k, (0, 0)) for k in range(len(names))], np.int64).reshape(-1, 2)
    rows048 = _plot_rows(plots, sac_sic, book)
    rows034, t34 = np.zeros((0, 9), np.uint8), np.zeros(0)
    if scans is not None and len(plots):
        rows034, t34 = _north_marker_rows(plots, scans.per_radar(len(names)), sorted(pair_of), sac_sic)
    tables = [
        (34, rows034, np.full(t34.size, rows034.shape[1]), t34),
        (48, rows048, np.full(len(plots), rows048.shape[1]), np.asarray(plots.time, np.float64)),
    ]
    if reports is not None:
        rows021, lengths021 = _report_rows(reports, *adsb_source, book)
        tables.append((21, rows021, lengths021, np.asarray(reports.time, np.float64)))
    data, offsets, starts, times = _datablocks(tables, block_records)
    return data, offsets[1], starts, times


def _radar_pairs(sensors, names: tuple, radar) -> dict:
    """{radar index: (SAC, SIC)} from `sensors` (as `encode_recording`'s); `ValueError` for a
    radar of the plots (indices `radar`) without one."""
    pair_of = {k: pair for pair, k in _sources(sensors, names).items()}
    missing = sorted({names[k] for k in np.unique(radar) if k not in pair_of})
    if missing:
        raise ValueError(
            f"no SAC/SIC for radar(s) {', '.join(missing)}: ASTERIX names each radar by its SAC/SIC"
        )
    return pair_of


def _plot_rows(plots: Plots, sac_sic: np.ndarray, book: dict) -> np.ndarray:
    """(N, 12 or 14) the octets of the CAT048 records of `plots`: I048/010 (`sac_sic`, (M, 2)
    per radar), /140, /040, /090 when the plots carry altitudes, /220 (addresses from `book`).
    `ValueError` for a range beyond 256 NM or a flight level beyond ±2048 FL."""
    n = len(plots)
    rho = np.round(np.asarray(plots.range, np.float64) / NM_KM * 256).astype(np.int64)
    bad = np.flatnonzero((rho < 0) | (rho > 0xFFFF))
    if bad.size:
        raise ValueError(
            f"{bad.size} plot(s) at ranges beyond 256 NM ({RHO_MAX_KM:.1f} km), the most I048/040 can "
            f"carry (the first: plot {bad[0]}, {plots.range[bad[0]]:.1f} km)"
        )
    theta = (
        np.round(np.degrees(np.asarray(plots.azimuth, np.float64)) % 360 / 360 * 65536).astype(np.int64)
        % 65536
    )
    ticks = np.round(np.asarray(plots.time, np.float64) * 128).astype(np.int64) % int(DAY_S * 128)
    fields = [
        np.full((n, 1), 0x80 | 0x40 | 0x10 | (0x04 if plots.altitude is not None else 0) | 0x01, np.uint8),
        np.full((n, 1), 0x80, np.uint8),
        sac_sic[plots.radar].astype(np.uint8),
        _bytes(ticks, 3),
        _bytes(rho, 2),
        _bytes(theta, 2),
    ]
    if plots.altitude is not None:
        quarter = np.round(np.asarray(plots.altitude, np.float64) / FL_KM * 4).astype(np.int64)
        if np.any(np.abs(quarter) >= 0x2000):
            raise ValueError("a flight level beyond ±2048 FL, the most I048/090 can carry")
        fields.append(_bytes(quarter & 0x3FFF, 2))
    fields.append(_bytes(_addresses(plots, book), 3))
    return np.concatenate(fields, -1) if n else np.zeros((0, 14), np.uint8)


def _north_marker_rows(plots: Plots, scans, radars: list, sac_sic: np.ndarray) -> tuple:
    """The CAT034 north markers of `radars` (indices, with `scans` per radar) over the span of
    the plots, one per scan at phase + j × period: ((K, 9) octets of I034/010, /000 = 1, /030,
    /041; their times s (K,)). `ValueError` for a scan period beyond I034/041's 512 s."""
    lo, hi = float(np.min(plots.time)), float(np.max(plots.time))
    marks, which = [], []
    for k in radars:
        period, phase = float(scans.scan_period[k]), float(scans.phase[k])
        if not 0 < period < 512:
            raise ValueError(f"radar {plots.names[k]!r}: scan period {period:g} s beyond I034/041's 512 s")
        j = np.arange(math.ceil((lo - phase) / period), math.floor((hi - phase) / period) + 1)
        marks.append(phase + j * period)
        which.append(np.full(j.size, k))
    t34 = np.concatenate(marks) if marks else np.zeros(0)
    k34 = np.concatenate(which).astype(np.int64) if which else np.zeros(0, np.int64)
    period = np.round(np.asarray(scans.scan_period, np.float64)[k34] * 128).astype(np.int64)
    rows = np.concatenate(
        [
            np.full((t34.size, 1), 0x80 | 0x40 | 0x20 | 0x08, np.uint8),
            sac_sic[k34].astype(np.uint8),
            np.ones((t34.size, 1), np.uint8),
            _bytes(np.round(t34 * 128).astype(np.int64) % int(DAY_S * 128), 3),
            _bytes(period, 2),
        ],
        -1,
    )
    return rows, t34


def correct_records(data: bytes, biases: dict, sources: dict) -> tuple[bytes, dict]:
    """ASTERIX datablocks `data` with each CAT048 and CAT001 record of a radar in `sources`
    ({(SAC, SIC): index into the (M,) arrays of `biases`}, {kind: library units}) corrected in
    place: I048/040 or I001/040 RHO and THETA to what the radar would report without its
    azimuth, range and gain biases (`azacc._engine.measurement.unbiased`), and I048/140 or I001/141
    moved back by its time offset; every other byte kept. RHO is rounded to its LSB (1/256 NM,
    CAT001 1/128 NM) and clipped to what it can carry.

    Returns (the corrected bytes, {(SAC, SIC): plot records} of every radar in `data`, those of
    `sources` corrected); raises `DecodeError` for data that is not a sequence of datablocks.
    """
    from .._engine.measurement import unbiased

    layouts: dict = {}
    starts, _, _ = _read_blocks(data, layouts)
    b = np.frombuffer(data, np.uint8)
    lookup = _source_lookup(sources)
    out, counts = b.copy(), {}
    # (category, its items, RHO's LSBs in a NM, the time item and its octets, its period in ticks)
    for cat, items, rho_per_nm, time_item, octets, period in (
        (48, _READ048, 256, "140", 3, int(DAY_S * 128)),
        (1, _READ001, 128, "141", 2, TRUNCATED_TICKS),
    ):
        _, o = _fields(b, starts[cat], layouts[cat], items, _UAPS[cat])
        sid = _uint(b, o["010"], 2)
        radar = np.where(o["010"] >= 0, lookup[sid], -1)
        position = (radar >= 0) & (o["040"] >= 0)
        if position.any() and any(kind in biases for kind in ("azimuth", "range", "gain")):
            at, k = o["040"][position], radar[position]
            rho, theta = _uint(b, at, 2), _uint(b, at + 2, 2)
            rng, azimuth = unbiased(rho / rho_per_nm * NM_KM, theta / 65536 * (2 * math.pi), k, biases)
            rho = np.clip(np.round(rng / NM_KM * rho_per_nm), 0, 0xFFFF).astype(np.int64)
            theta = np.round(azimuth / (2 * math.pi) * 65536).astype(np.int64) % 65536
            for j, value in enumerate((rho >> 8, rho & 0xFF, theta >> 8, theta & 0xFF)):
                out[at + j] = value
        stamped = (radar >= 0) & (o[time_item] >= 0)
        if stamped.any() and "time" in biases:
            at, k = o[time_item][stamped], radar[stamped]
            shift = np.round(np.asarray(biases["time"])[k] * 128).astype(np.int64)
            ticks = (_uint(b, at, octets) - shift) % period
            for j in range(octets):
                out[at + j] = (ticks >> (8 * (octets - 1 - j))) & 0xFF
        for p, c in zip(*np.unique(sid[o["010"] >= 0], return_counts=True)):
            key = (int(p) >> 8, int(p) & 0xFF)
            counts[key] = counts.get(key, 0) + int(c)
    return out.tobytes(), counts
