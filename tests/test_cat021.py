"""ADS-B: CAT021 target reports read as `azacc.Reports`, the reference recorded with the plots.

The encoder below packs CAT021 records with `struct` from the specification (EUROCONTROL ASTERIX
Part 12, CAT021 edition 2.6; 2.1 to 2.5 differ only where a test says so): the FSPEC over FRN
1..49, I021/010 SAC/SIC, /040 (ATP, then SIM and TST in its first extension), /071, /073, /077
times of day (1/128 s), /130 (180°/2²³) and /131 (180°/2³⁰) positions, /080 the target
address, /140 geometric height (6.25 ft), /145 flight level (1/4 FL), /090 quality (NACp in its
first extension), /170 the callsign (ICAO 6-bit characters), and the items that must be
skipped: the compounds /220, /110 (TIS, FX-extended; TID, repeated) and /295 (a primary of up to
four octets), the repetition /250, the FX item /271, the explicit RE and SP, and every fixed
item between. It shares nothing with the decoder under test; libasterix (a complete third-party
codec) reads the same bytes, and the two decodings are compared field by field.
"""

import math
import struct

import numpy as np
import pytest

import azacc
from azacc import PlotFileError
from azacc._estimation.reports import MIN_NACP, Reports, sigma_from_nacp
from azacc.io.asterix import (
    DAY_S,
    FL_KM,
    encode_reports,
    nacp_of_sigma,
    read_recording,
    write_recording,
)

from .test_asterix import NAMES, SOURCES, datablock, fspec, record048

FT_KM = 0.3048 / 1000
HI_LSB = 180 / 2**30  # I021/131, degrees
LO_LSB = 180 / 2**23  # I021/130
FRN = {
    "010": 1, "040": 2, "161": 3, "015": 4, "071": 5, "130": 6, "131": 7, "072": 8, "150": 9,
    "151": 10, "080": 11, "073": 12, "074": 13, "075": 14, "076": 15, "140": 16, "090": 17,
    "210": 18, "070": 19, "230": 20, "145": 21, "152": 22, "200": 23, "155": 24, "157": 25,
    "160": 26, "165": 27, "077": 28, "170": 29, "020": 30, "220": 31, "146": 32, "148": 33,
    "110": 34, "016": 35, "008": 36, "271": 37, "132": 38, "250": 39, "260": 40, "400": 41,
    "295": 42, "RE": 48, "SP": 49,
}  # fmt: skip
# The fixed items that no test reads, and their octets.
FIXED = {
    "161": 2, "015": 1, "072": 3, "150": 2, "151": 2, "074": 4, "075": 3, "076": 4, "210": 1,
    "070": 2, "230": 2, "152": 2, "200": 1, "155": 2, "157": 2, "160": 4, "165": 2, "020": 1,
    "146": 2, "148": 2, "016": 1, "008": 1, "132": 1, "260": 7, "400": 1,
}  # fmt: skip
ICAO = {**{chr(ord("A") + i): 1 + i for i in range(26)}, " ": 0x20, **{str(i): 0x30 + i for i in range(10)}}


# --- the test's own encoder -------------------------------------------------------------------


def record021(items: dict) -> bytes:
    """A CAT021 record of {item: its octets}, in FRN order."""
    frns = {FRN[k]: v for k, v in items.items()}
    return fspec(frns) + b"".join(frns[k] for k in sorted(frns))


def tod(t_s: float) -> bytes:
    return (round(t_s * 128) % round(DAY_S * 128)).to_bytes(3, "big")


def descriptor(*, sim=False, tst=False, extents=1) -> bytes:
    """I021/040: ATP = 1 (a 24-bit ICAO address), then `extents` - 1 extensions (SIM, TST in the
    first)."""
    octets = [0x20] + [0] * (extents - 1)
    if extents > 1:
        octets[1] = (0x20 if sim else 0) | (0x10 if tst else 0)
    for i in range(extents - 1):
        octets[i] |= 1
    return bytes(octets)


def high_position(lat, lon) -> bytes:
    return struct.pack(">ii", round(lat / HI_LSB), round(lon / HI_LSB))


def low_position(lat, lon) -> bytes:
    return b"".join((round(v / LO_LSB) & 0xFFFFFF).to_bytes(3, "big") for v in (lat, lon))


def quality(nacp, extents=2) -> bytes:
    """I021/090: NUCp/NIC 8 in the first octet, NACp in the second (absent with one extent)."""
    octets = [8 << 1] + [0] * (extents - 1)
    if extents > 1:
        octets[1] = (1 << 7) | (nacp << 1)  # NICbaro 1, SIL 0, NACp
    for i in range(extents - 1):
        octets[i] |= 1
    return bytes(octets)


def callsign(text: str) -> bytes:
    word = 0
    for ch in text.ljust(8):
        word = word << 6 | ICAO[ch]
    return word.to_bytes(6, "big")


def met(ws=None, wd=None, tmp=None, trb=None) -> bytes:
    """I021/220: a compound of WS, WD, TMP (2 octets each) and TRB (1)."""
    primary, body = 0, b""
    for bit, value, fmt in ((0x80, ws, ">H"), (0x40, wd, ">H"), (0x20, tmp, ">h"), (0x10, trb, ">B")):
        if value is not None:
            primary |= bit
            body += struct.pack(fmt, value)
    return bytes([primary]) + body


def intent(tis_octets=1, tid=0) -> bytes:
    """I021/110: TIS (FX-extended, `tis_octets`), TID (a repetition of 15-octet points)."""
    tis = bytes([0x80 | (1 if i < tis_octets - 1 else 0) for i in range(tis_octets)])
    points = bytes([tid]) + b"".join(bytes([0x80 | i]) + bytes(range(14)) for i in range(tid))
    return bytes([0x80 | (0x40 if tid else 0)]) + tis + (points if tid else b"")


def bds(n) -> bytes:
    """I021/250: `n` Mode S BDS registers of 8 octets."""
    return bytes([n]) + b"".join(struct.pack(">Q", 0x1122334455660000 + i) for i in range(n))


def ageing(subfields) -> bytes:
    """I021/295: a compound of 23 one-octet ages, its primary FX-extended (4 octets at most)."""
    last = max(subfields)
    primary = [0] * (last // 7 + 1)
    for j in subfields:
        primary[j // 7] |= 0x80 >> (j % 7)
    for i in range(len(primary) - 1):
        primary[i] |= 1
    return bytes(primary) + bytes(10 + j for j in sorted(subfields))


# --- libasterix, the reference decoder ----------------------------------------------------------


def lib_fields(record: bytes, edition="2_6") -> dict:
    """What libasterix decodes of one CAT021 record: SIM/TST, the time read (071, else 073,
    else 077), address, position (131, else 130), height km (140, else 145), NACp, callsign."""
    pytest.importorskip("asterix.generated")
    from asterix import generated
    from asterix.base import Bits

    cat = getattr(generated, f"Cat_021_{edition}")
    parsed = cat.cv_uap.parse(Bits.from_bytes(record))
    assert not isinstance(parsed, ValueError), parsed
    (r,) = parsed

    def item(name):
        found = r.get_item(name)
        return None if found is None else found.variation

    out = {"sim": False, "time": None, "address": None, "position": None, "height": None, "nacp": None}
    if (d := item("040")) is not None and d.get_item("SIM") is not None:
        out["sim"] = bool(d.get_item("SIM").variation.as_uint() or d.get_item("TST").variation.as_uint())
    for name in ("077", "073", "071"):  # the last one present wins
        if item(name) is not None:
            out["time"] = item(name).content.as_quantity("s")
    if item("080") is not None:
        out["address"] = item("080").as_uint()
    for name in ("130", "131"):
        if item(name) is not None:
            v = item(name)
            out["position"] = tuple(v.get_item(k).variation.content.as_quantity("°") for k in ("LAT", "LON"))
    if item("145") is not None:
        out["height"] = item("145").content.as_quantity("FL") * FL_KM
    if item("140") is not None:
        out["height"] = item("140").content.as_quantity("ft") * FT_KM
    if (q := item("090")) is not None and q.get_item("NACP") is not None:
        out["nacp"] = q.get_item("NACP").variation.as_uint()
    if item("170") is not None:
        out["callsign"] = item("170").content.as_string().strip()
    return out


def expected_reason(f: dict) -> str | None:
    """Why the reader leaves a record out, from libasterix's decoding (None: kept)."""
    if f["sim"]:
        return "simulated or test"
    if f["address"] is None:
        return "no address"
    if f["time"] is None:
        return "no time"
    if f["position"] is None:
        return "no position"
    if f["nacp"] is None or f["nacp"] > 11:
        return "no NACp"
    if f["nacp"] < MIN_NACP:
        return "low NACp"
    return None


def radar_block(t_s=1.0) -> bytes:
    """A CAT048 plot of radar A: a recording needs radar plots to be read."""
    return datablock(48, [record048(7, 1, t_s, 30, 10, address=0xABC001)])


def blocks_of(records, sizes, first: int) -> tuple[bytes, list[int]]:
    """CAT021 datablocks of `records`, `sizes` records each (cycled), starting at byte `first`:
    (their bytes, each record's offset)."""
    out, offsets, pos, i, k = [], [], first, 0, 0
    while i < len(records):
        chunk = records[i : i + sizes[k % len(sizes)]]
        pos += 3
        for r in chunk:
            offsets.append(pos)
            pos += len(r)
        out.append(datablock(21, chunk))
        i, k = i + len(chunk), k + 1
    return b"".join(out), offsets


# --- decoding ---------------------------------------------------------------------------------


def random_record(rng, i: int) -> tuple[bytes, dict]:
    """A record with a random choice of every item read and of items to skip; and what was put
    in it (time, lat, lon of the items that the reader must pick)."""
    items, truth = {"010": struct.pack(">BB", 20 + i % 3, 5)}, {}
    if rng.random() < 0.9:
        sim = rng.random() < 0.05
        tst = rng.random() < 0.05
        items["040"] = descriptor(sim=sim, tst=tst, extents=int(rng.choice([1, 2, 3, 5])))
    t = 3600.0 + 0.37 * i
    u = rng.random()
    if u < 0.6:
        items["071"] = tod(t)
        if rng.random() < 0.3:
            items["073"], items["077"] = tod(t + 0.5), tod(t + 0.9)  # 071 wins
    elif u < 0.8:
        items["073"] = tod(t)
        if rng.random() < 0.5:
            items["077"] = tod(t + 0.9)  # 073 wins
    elif u < 0.93:
        items["077"] = tod(t)
    truth["time"] = t
    lat, lon = rng.uniform(-90, 90), rng.uniform(-180, 180)
    u = rng.random()
    if u < 0.55:
        items["131"] = high_position(lat, lon)
    elif u < 0.8:
        items["130"] = low_position(lat, lon)
    elif u < 0.95:
        items["131"] = high_position(lat, lon)
        items["130"] = low_position(lat + 1, lon + 1)  # 131 wins
    truth["position"] = (lat, lon)
    if rng.random() < 0.95:
        items["080"] = int(rng.choice([0xABCDEF, 0x3C0001, 0x000042, 0x7FFFFF])).to_bytes(3, "big")
    u = rng.random()
    if u < 0.4:
        items["140"] = struct.pack(">h", int(rng.integers(-2000, 8000)))
    elif u < 0.7:
        items["145"] = struct.pack(">h", int(rng.integers(-40, 1800)))
    elif u < 0.85:
        items["140"] = struct.pack(">h", int(rng.integers(-2000, 8000)))
        items["145"] = struct.pack(">h", int(rng.integers(-40, 1800)))  # 140 wins
    u = rng.random()
    if u < 0.85:
        nacp = int(rng.choice([7, 8, 9, 10, 11, 11, 12, 0, 3]))
        items["090"] = quality(nacp, extents=int(rng.choice([2, 3, 4])))
    elif u < 0.95:
        items["090"] = quality(0, extents=1)  # no NACp
    if rng.random() < 0.3:
        items["170"] = callsign(str(rng.choice(["SBI1234", "AFL5", "N123AB  ", "DLH9KX"])))
    # Items to skip, of every kind.
    for name, size in FIXED.items():
        if rng.random() < 0.15:
            items[name] = bytes(rng.integers(0, 256, size, dtype=np.uint8))
    if rng.random() < 0.4:
        items["220"] = met(*(int(v) if rng.random() < 0.5 else None for v in rng.integers(0, 100, 4)))
        if items["220"] == b"\x00":
            items["220"] = met(ws=5)
    if rng.random() < 0.4:
        items["110"] = intent(1, int(rng.integers(0, 3)))
    if rng.random() < 0.3:
        items["250"] = bds(int(rng.integers(0, 3)))
    if rng.random() < 0.4:
        items["295"] = ageing(sorted(set(rng.choice(23, int(rng.integers(1, 6)), replace=False).tolist())))
    if rng.random() < 0.3:
        items["271"] = b"\x0b\x50"  # 2.2 and later: FX set in the first octet, L+W 5 in the second
    if rng.random() < 0.1:
        items["SP"] = b"\x04sp!"
    if rng.random() < 0.1:
        items["RE"] = b"\x03re"
    return record021(items), truth


def test_every_item_read_and_skipped_agrees_with_libasterix(tmp_path):
    rng = np.random.default_rng(21)
    made = [random_record(rng, i) for i in range(400)]
    records = [m[0] for m in made]
    head = radar_block()
    data, offsets = blocks_of(records, [1, 7, 3, 20, 2], len(head))
    path = tmp_path / "adsb.ast"
    path.write_bytes(head + data)
    recording = read_recording(path, NAMES, SOURCES)
    reports = recording.reports
    assert recording.cat021_records == len(records) and len(recording.plots) == 1

    lib = [lib_fields(r) for r in records]
    reasons = [expected_reason(f) for f in lib]
    counts = {}
    for why in reasons:
        if why is not None:
            counts[why] = counts.get(why, 0) + 1
    assert recording.adsb_skipped == counts
    assert {"simulated or test", "no address", "no time", "no position", "no NACp", "low NACp"} <= set(counts)
    kept = [i for i, why in enumerate(reasons) if why is None]
    assert len(reports) == len(kept) > 100
    np.testing.assert_array_equal(reports.row, [offsets[i] for i in kept])
    np.testing.assert_allclose(reports.time, [lib[i]["time"] for i in kept], rtol=0, atol=1e-9)
    np.testing.assert_allclose(reports.time, [made[i][1]["time"] for i in kept], rtol=0, atol=0.5 / 128)
    assert [reports.aircraft_ids[a] for a in reports.aircraft] == [f"{lib[i]['address']:06X}" for i in kept]
    np.testing.assert_allclose(reports.position, [lib[i]["position"] for i in kept], rtol=0, atol=1e-12)
    # Against what was encoded, to the LSB of the item read (I021/131 where both are present).
    lsb = np.array([HI_LSB if "131" in _items_of(records[i]) else LO_LSB for i in kept])
    truth = np.array([made[i][1]["position"] for i in kept])
    assert np.all(np.abs(reports.position - truth) <= lsb[:, None] / 2 + 1e-12)
    heights = np.array([np.nan if lib[i]["height"] is None else lib[i]["height"] for i in kept])
    np.testing.assert_allclose(reports.altitude, heights, rtol=0, atol=1e-12)  # NaN where neither
    assert np.isnan(reports.altitude).any() and np.isfinite(reports.altitude).any()
    np.testing.assert_array_equal(reports.sigma, sigma_from_nacp([lib[i]["nacp"] for i in kept]))
    # Callsigns: each address's last, of the records not simulated.
    last = {}
    for f, why in zip(lib, reasons):
        if "callsign" in f and f["address"] is not None and why != "simulated or test":
            last[f"{f['address']:06X}"] = f["callsign"]
    assert recording.callsigns == last and last
    assert recording.adsb_sources == {(20, 5): 134, (21, 5): 133, (22, 5): 133}


def _items_of(record: bytes) -> set:
    """The items a record's FSPEC announces."""
    frns, k = set(), 0
    while True:
        octet = record[k]
        frns |= {7 * k + j + 1 for j in range(7) if octet & (0x80 >> j)}
        k += 1
        if not octet & 1:
            break
    return {name for name, frn in FRN.items() if frn in frns}


def test_variable_items_of_every_kind_are_skipped_by_their_length(tmp_path):
    """Records that differ only in the items skipped: each must be read at the same values.
    I021/110 with a TIS of two octets (an FX extension, which libasterix does not take) and TID
    points, I021/295 with a primary of four octets, I021/250, I021/220, and edition 2.1's I021/271
    whose second octet has no FX (its last bit is L+W's, here set)."""
    base = {
        "010": b"\x01\x02",
        "040": descriptor(extents=2),
        "071": tod(1000.0),
        "131": high_position(55.25, 82.75),
        "080": b"\xab\xcd\xef",
        "140": struct.pack(">h", 4800),
        "090": quality(10, 3),
    }
    variants = [
        {},
        {"110": intent(2, 0)},
        {"110": intent(3, 2)},
        {"110": intent(1, 1), "295": ageing([0, 8, 15, 22])},
        {"220": met(1, 2, -3, 4), "250": bds(2), "271": b"\x01\x50"},
        {"271": b"\x01\x05", "SP": b"\x02x"},  # edition 2.1: L+W = 5, its last bit set
        {"295": ageing([22]), "RE": b"\x05abcd"},
    ]
    # three rounds of every variant in one datablock (each at its own time: not copies)
    times = 1000.0 + 10 * np.arange(3)[:, None] + np.arange(len(variants))
    records = [
        record021({**base, **v, "071": tod(times[r, k])}) for r in range(3) for k, v in enumerate(variants)
    ]
    # and a block of records alike but for the values of their compounds' subfields
    same = [
        record021(
            {
                **base,
                "071": tod(1100.0 + k),
                "220": met(ws=k, trb=k),
                "110": intent(1, 2),
                "271": b"\x01\x05",  # edition 2.1's: the last bit is L+W's
                "295": ageing([0, 8, 15, 22]),
            }
        )
        for k in range(20)
    ]
    head = radar_block()
    data, offsets = blocks_of(records + same, [len(records), len(same)], len(head))
    path = tmp_path / "skip.ast"
    path.write_bytes(head + data)
    reports = read_recording(path, NAMES, SOURCES).reports
    assert len(reports) == len(records) + len(same)
    np.testing.assert_array_equal(reports.row, offsets)
    np.testing.assert_allclose(reports.time, np.r_[times.ravel(), 1100.0 + np.arange(20)])
    np.testing.assert_allclose(reports.position, [[55.25, 82.75]] * len(reports), atol=HI_LSB / 2)
    np.testing.assert_allclose(reports.altitude, 4800 * 6.25 * FT_KM)
    assert reports.aircraft_ids == ("ABCDEF",)
    # libasterix agrees where it reads the record: 2.6 for all but the two-octet TIS and 2.1's
    # I021/271; edition 2.1 for that one.
    pytest.importorskip("asterix.generated")
    for k, r in enumerate(records[: len(variants)] + same[:3]):
        if k in (1, 2):
            continue
        f = lib_fields(r, "2_1" if k == 5 or k >= len(variants) else "2_6")
        assert f["time"] == reports.time[k if k < len(variants) else len(records) + k - len(variants)]
        assert f["address"] == 0xABCDEF and f["nacp"] == 10
    from asterix.base import Bits
    from asterix.generated import Cat_021_2_6

    assert isinstance(Cat_021_2_6.cv_uap.parse(Bits.from_bytes(records[5])), ValueError)


def test_a_block_alike_in_length_but_not_in_layout_is_walked_record_by_record(tmp_path):
    """Blocks of records of one FSPEC and one length are read at once when the octets that tell
    their lengths agree. Here a record four octets short (I021/040 of one extent, I021/090 of two)
    is followed by one four octets long (I021/090 of nine extents, edition 2.7's): the block is a
    whole number of records of the first one's length, and four octets into the long record its
    SAC/SIC (203/17) and I021/040 (21 02 hex) read as the FSPEC (CB 11 21 02): records spaced
    evenly by a check of FSPECs alone would start there. Each must be read where it is."""

    def one(k, descriptor=b"\x21\x02", extents=5):
        return record021(
            {
                "010": b"\xcb\x11",
                "040": descriptor,
                "071": tod(500.0 + k),
                "131": high_position(10.0 + k / 100, 20.0),
                "080": (0x100 + k).to_bytes(3, "big"),
                "090": quality(11, extents),
                "077": tod(501.0 + k),
            }
        )

    alike = [one(k) for k in range(40)]
    odd = {17: {"descriptor": b"\x20", "extents": 2}, 18: {"extents": 9}}
    mixed = [one(100 + k, **odd.get(k, {})) for k in range(40)]
    assert alike[0][:4] == mixed[18][4:8] == b"\xcb\x11\x21\x02"
    assert len({len(r) for r in alike}) == 1 and sum(map(len, mixed)) == sum(map(len, alike))
    head = radar_block()
    data, offsets = blocks_of(alike + mixed, [40], len(head))
    path = tmp_path / "alike.ast"
    path.write_bytes(head + data)
    reports = read_recording(path, NAMES, SOURCES).reports
    k = np.r_[np.arange(40), 100 + np.arange(40)]
    np.testing.assert_array_equal(reports.row, offsets)
    np.testing.assert_allclose(reports.time, 500.0 + k)
    np.testing.assert_allclose(reports.position[:, 0], 10.0 + k / 100, atol=HI_LSB / 2)
    assert [reports.aircraft_ids[a] for a in reports.aircraft] == [f"{0x100 + j:06X}" for j in k]
    np.testing.assert_array_equal(reports.sigma, sigma_from_nacp(11))
    for r in (alike[0], mixed[17], mixed[18]):
        assert lib_fields(r, "2_7")["nacp"] == 11


# --- times --------------------------------------------------------------------------------------


def test_reports_and_plots_share_one_clock_through_midnight(tmp_path):
    """CAT021 times of day are unwrapped with the radars' in file order: the first record is a
    report before midnight, plots and reports after it, and a late report from before it."""

    def report(t, address=0xABCDEF):
        return record021(
            {"010": b"\x09\x09", "071": tod(t), "131": high_position(50, 80),
             "080": address.to_bytes(3, "big"), "090": quality(9)}
        )  # fmt: skip

    blocks = [
        datablock(21, [report(86399.0)]),
        datablock(48, [record048(7, 1, 86399.5, 40, 20, address=0xABCDEF)]),
        datablock(21, [report(0.25)]),
        datablock(48, [record048(7, 2, 1.0, 40, 20, address=0xABCDEF)]),
        datablock(21, [report(86399.75, 0x123456), report(2.0)]),
    ]
    path = tmp_path / "midnight.ast"
    path.write_bytes(b"".join(blocks))
    recording = read_recording(path, NAMES, SOURCES)
    np.testing.assert_allclose(recording.reports.time, [86399.0, 86400.25, 86399.75, 86402.0])
    np.testing.assert_allclose(recording.plots.time, [86399.5, 86401.0])
    assert recording.days == 1
    assert recording.reports.aircraft_ids == ("ABCDEF", "123456")
    assert recording.plots.aircraft_ids == ("ABCDEF",)  # the same aircraft, the same name


# --- what is left out, and the account ------------------------------------------------------------


def test_copies_through_two_stations_are_dropped_and_the_account_says_so(tmp_path):
    def report(sac, t, nacp=9):
        return record021(
            {"010": bytes([sac, 1]), "071": tod(t), "131": high_position(50, 80),
             "080": b"\xab\xcd\xef", "090": quality(nacp), "170": callsign("SBI1234")}
        )  # fmt: skip

    head = radar_block()
    records = [report(1, 10.0), report(2, 10.0), report(1, 11.0), report(2, 11.0, nacp=7)]
    data, offsets = blocks_of(records, [4], len(head))
    path = tmp_path / "copies.ast"
    path.write_bytes(head + data)
    recording = read_recording(path, NAMES, SOURCES)
    assert recording.adsb_skipped == {"low NACp": 1, "duplicate": 1}
    np.testing.assert_array_equal(recording.reports.row, [offsets[0], offsets[2]])
    assert recording.adsb_sources == {(1, 1): 2, (2, 1): 2}
    assert recording.callsigns == {"ABCDEF": "SBI1234"}
    line = recording.summary()
    assert "4 CAT021 records" in line and "2 ADS-B reports of 1 aircraft" in line
    assert f"1 low NACp (< {MIN_NACP}), 1 duplicate" in line
    report_dict = recording.as_dict()
    assert report_dict["reports"] == 2 and report_dict["cat021_records"] == 4
    assert report_dict["adsb_skipped"] == {"low NACp": 1, "duplicate": 1}
    assert report_dict["adsb_sources"] == {"1/1": 2, "2/1": 2}
    assert report_dict["callsigns"] == {"ABCDEF": "SBI1234"}


def test_without_cat021_there_is_no_reference_and_without_plots_no_recording(tmp_path):
    path = tmp_path / "radar.ast"
    path.write_bytes(radar_block())
    recording = read_recording(path, NAMES, SOURCES)
    assert recording.reports is None and recording.plots.reference is None
    assert recording.cat021_records == 0 and "CAT021" not in recording.summary()
    assert recording.as_dict()["reports"] is None
    only = record021(
        {"010": b"\x01\x01", "071": tod(5.0), "131": high_position(1, 2), "080": b"\x00\x00\x01"}
    )
    path.write_bytes(datablock(21, [only]))
    with pytest.raises(PlotFileError, match=r"no CAT048 or CAT001 plots .*1 CAT021 records.*1 no NACp"):
        read_recording(path, NAMES, SOURCES)


GOOD = record021(
    {"010": b"\x01\x01", "071": tod(5.0), "131": high_position(1, 2), "080": b"\x00\x00\x01",
     "090": quality(9)}
)  # fmt: skip
HEAD = radar_block()
BAD = {
    "a truncated item": (
        datablock(21, [GOOD, GOOD[:-3]]),
        len(HEAD) + 3 + len(GOOD),
        "CAT021 record: its items run past the end of its datablock",
    ),
    "a TID repetition past its block": (
        datablock(21, [record021({"010": b"\x01\x01", "110": b"\x40\x09" + bytes(20)})]),
        len(HEAD) + 3,
        "its items run past the end of its datablock",
    ),
    "a spare FRN": (
        datablock(21, [b"\x81\x01\x01\x01\x01\x01\x40\x01\x01"]),
        len(HEAD) + 3,
        "its FSPEC sets FRN 44, which the UAP does not define",
    ),
    "an undefined I021/295 subfield": (
        datablock(21, [record021({"010": b"\x01\x01", "295": b"\x01\x01\x01\x02\x00"})]),
        len(HEAD) + 3,
        "item I021/295 announces subfield 28, which it does not define",
    ),
    "an FSPEC past its block": (datablock(21, [b"\xff\xff"]), len(HEAD) + 3, "FSPEC runs past"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_corrupt_cat021_is_one_error_naming_the_byte(tmp_path, case):
    block, offset, message = BAD[case]
    path = tmp_path / "bad.ast"
    path.write_bytes(HEAD + block + HEAD)  # a block after: an item past its block, not past the file
    with pytest.raises(PlotFileError) as error:
        read_recording(path, NAMES, SOURCES)
    text = str(error.value)
    assert text.startswith(f"{path}, byte {offset}: ") and message in text, text


def test_reports_in_a_capture_are_located_by_frame(tmp_path):
    from .test_capture import GROUP_A, ethernet, ipv4, pcap, udp

    later = record021(
        {"010": b"\x01\x01", "071": tod(6.0), "131": high_position(1, 2), "080": b"\x00\x00\x01",
         "090": quality(9)}
    )  # fmt: skip
    payloads = [radar_block(), datablock(21, [GOOD]), datablock(21, [later])]
    path = tmp_path / "adsb.pcap"
    path.write_bytes(pcap([(1.0 + i, ethernet(ipv4(udp(p), GROUP_A))) for i, p in enumerate(payloads)]))
    recording = read_recording(path, NAMES, SOURCES)
    np.testing.assert_array_equal(recording.reports.row, [2, 3])
    np.testing.assert_allclose(recording.reports.time, [5.0, 6.0])


# --- writing, and the round trips -----------------------------------------------------------------


def test_nacp_of_sigma_is_the_most_accurate_category_not_claiming_more():
    table = sigma_from_nacp(np.arange(1, 12))
    np.testing.assert_array_equal(nacp_of_sigma(table), np.arange(1, 12))
    np.testing.assert_array_equal(nacp_of_sigma(table * 0.999), np.arange(1, 12))
    np.testing.assert_array_equal(nacp_of_sigma(table * 1.001), np.arange(0, 11))
    assert nacp_of_sigma(0.001) == 11 and nacp_of_sigma(100.0) == 0
    sigma = np.random.default_rng(3).uniform(1e-4, 7.0, 200)
    assert np.all(sigma_from_nacp(nacp_of_sigma(sigma)) >= sigma)


def some_reports(rng, n=300, ids=("ABCDEF", "3C6544", "000001")) -> Reports:
    return Reports(
        np.sort(rng.uniform(40000, 50000, n)),
        rng.integers(0, len(ids), n),
        ids,
        np.stack([rng.uniform(-89.9, 89.9, n), rng.uniform(-180, 180, n)], -1),
        sigma_from_nacp(rng.choice([8, 9, 10, 11], n)),
        altitude=np.where(rng.random(n) < 0.8, rng.uniform(-0.3, 15.0, n), np.nan),
    )


def test_encode_reports_round_trips_through_the_reader_and_libasterix(tmp_path):
    rng = np.random.default_rng(8)
    reports = some_reports(rng)
    head = radar_block()
    data = encode_reports(reports, 9, 3, block_records=50)
    path = tmp_path / "rt.ast"
    path.write_bytes(head + data)
    back = read_recording(path, NAMES, SOURCES)
    got = back.reports
    assert back.cat021_records == len(reports) == len(got) and not back.adsb_skipped
    assert back.adsb_sources == {(9, 3): len(reports)}
    assert got.aircraft_ids == tuple(dict.fromkeys(reports.aircraft_ids[a] for a in reports.aircraft))
    assert [got.aircraft_ids[a] for a in got.aircraft] == [reports.aircraft_ids[a] for a in reports.aircraft]
    assert np.max(np.abs(got.time - reports.time)) <= 0.5 / 128 + 1e-9
    assert np.max(np.abs(got.position - reports.position)) <= HI_LSB / 2 + 1e-12
    np.testing.assert_array_equal(np.isnan(got.altitude), np.isnan(reports.altitude))
    finite = np.isfinite(reports.altitude)
    assert np.max(np.abs(got.altitude[finite] - reports.altitude[finite])) <= 6.25 / 2 * FT_KM + 1e-12
    np.testing.assert_allclose(got.sigma, reports.sigma, rtol=1e-12)  # σ's of the table come back
    # The rows are the records' offsets: libasterix finds each record there, with the same fields.
    pytest.importorskip("asterix.generated")
    for i in range(0, len(got), 7):
        start = got.row[i] - len(head)
        record = data[start : start + (24 if finite[i] else 22)]
        f = lib_fields(record)
        assert f["time"] == got.time[i] and f"{f['address']:06X}" == got.aircraft_ids[got.aircraft[i]]
        np.testing.assert_allclose(f["position"], got.position[i], rtol=0, atol=1e-12)
        assert sigma_from_nacp(f["nacp"]) == got.sigma[i] and not f["sim"]
        if finite[i]:
            assert f["height"] == pytest.approx(got.altitude[i], abs=1e-12)
        else:
            assert f["height"] is None


def test_write_recording_with_reports_keeps_plots_and_addresses(tmp_path):
    """Plots and reports of the simulator's aircraft "1", "2": the same addresses in I048/220
    and I021/080; the plots read as without the reports."""
    rng = np.random.default_rng(5)
    n = 200
    plots = azacc.Plots(
        np.sort(rng.uniform(0, 300, n)),
        rng.integers(0, 2, n),
        rng.uniform(5, 300, n),
        rng.uniform(0, 2 * math.pi, n),
        rng.integers(0, 2, n),
        NAMES,
        ("1", "2"),
        altitude=np.full(n, 10.0),
    )
    reports = some_reports(rng, 150, ids=("2", "1", "3"))
    reports = Reports(
        np.sort(rng.uniform(0, 300, 150)), reports.aircraft, reports.aircraft_ids, reports.position,
        reports.sigma, altitude=reports.altitude,
    )  # fmt: skip
    write_recording(tmp_path / "a.ast", plots, SOURCES)
    offsets = write_recording(tmp_path / "b.ast", plots, SOURCES, reports=reports, adsb_source=(9, 9))
    alone = read_recording(tmp_path / "a.ast", NAMES, SOURCES)
    both = read_recording(tmp_path / "b.ast", NAMES, SOURCES)
    for field in ("time", "radar", "range", "azimuth", "aircraft", "altitude"):
        np.testing.assert_array_equal(getattr(alone.plots, field), getattr(both.plots, field))
    assert both.plots.aircraft_ids == alone.plots.aircraft_ids
    assert [both.plots.aircraft_ids[a] for a in both.plots.aircraft] == [
        f"{int(plots.aircraft_ids[a]):06X}" for a in plots.aircraft
    ]
    np.testing.assert_array_equal(both.plots.row, offsets)
    got = both.reports
    assert [got.aircraft_ids[a] for a in got.aircraft] == [
        f"{int(reports.aircraft_ids[a]):06X}" for a in reports.aircraft
    ]
    assert np.all(np.diff(got.row) > 0) and np.max(np.abs(got.time - reports.time)) <= 0.5 / 128
    data = (tmp_path / "b.ast").read_bytes()
    assert all(data[r : r + 3] in (b"\xcb\x11\x60", b"\xcb\x11\x20") for r in got.row)
    with pytest.raises(ValueError, match="adsb_source"):
        write_recording(tmp_path / "c.ast", plots, SOURCES, reports=reports)
    with pytest.raises(ValueError, match="frame 'plane'"):
        encode_reports(
            Reports(np.zeros(1), np.zeros(1, int), ("1",), np.zeros((1, 2)), np.ones(1), "plane"), 1, 1
        )
    with pytest.raises(ValueError, match="sac must be an integer"):
        encode_reports(reports, 256, 1)


def test_the_reader_reads_what_libasterix_writes(tmp_path):
    """Records made by libasterix's own encoder, with items of every kind around those read."""
    pytest.importorskip("asterix.generated")
    from asterix.generated import Cat_021_2_6 as Cat021

    made = [
        Cat021.cv_record.create(
            {
                "010": (("SAC", 4), ("SIC", 9)),
                "040": (0b0010000, 0b0000000, 0b0000000) if i % 2 else (0b0010000,),
                "071": (200.0 + i, "s"),
                "131": (("LAT", (55.5 + i / 10, "°")), ("LON", (-82.25 + i, "°"))),
                "080": 0x3C0000 + i,
                "140": (30000.0 + 100 * i, "ft"),
                "090": (0, 8 + i % 4, 0),  # NUCp/NIC; NICbaro SIL NACp (its low bits); SILS SDA GVA
                "170": f"TEST{i}",
                "220": {"WS": 10 + i, "TRB": 3},
                "110": {"TIS": (0b1000000,)},
                "250": [0x1122334455667788] * (i % 3),
                "295": {"AOS": 1, "SCC": 2, "MET": i},
                "271": (0, 0),
                "SP": b"xy" * i,
            }
        )
        for i in range(6)
    ]
    path = tmp_path / "lib.ast"
    path.write_bytes(radar_block() + Cat021.create(made).unparse().to_bytes())
    recording = read_recording(path, NAMES, SOURCES)
    got = recording.reports
    np.testing.assert_allclose(got.time, 200.0 + np.arange(6))
    np.testing.assert_allclose(got.position[:, 0], 55.5 + np.arange(6) / 10, atol=HI_LSB / 2)
    np.testing.assert_allclose(got.position[:, 1], -82.25 + np.arange(6), atol=HI_LSB / 2)
    np.testing.assert_allclose(got.altitude, (30000.0 + 100 * np.arange(6)) * FT_KM)
    np.testing.assert_array_equal(got.sigma, sigma_from_nacp(8 + np.arange(6) % 4))
    assert got.aircraft_ids == tuple(f"{0x3C0000 + i:06X}" for i in range(6))
    assert recording.callsigns == {f"{0x3C0000 + i:06X}": f"TEST{i}" for i in range(6)}
    assert recording.adsb_sources == {(4, 9): 6}
