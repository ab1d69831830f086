"""`azacc correct` and `azacc.io.asterix.correct_records`: a recording with its radars' biases
removed, every other byte kept.

The recordings are built by test_asterix's encoder, whose layout this file knows independently
of the decoder: a CAT048 record of FRNs 1, 2, 3, 4, 6, 8 is a 2-octet FSPEC, I048/010 (2),
I048/140 (3) at +4, I048/020 (1), I048/040 (4) at +8, I048/090 (2), I048/220 (3). The expected
values are eq. (1)'s biases undone here: ρ₀ = (ρ − b)/(1 + g), θ₀ = θ − Δ, t₀ = t − τ.
"""

import json
import math
import re
import struct

import numpy as np
import pytest

from azacc.cli import main
from azacc.io.asterix import NM_KM, correct_records, read_recording
from azacc.io.capture import write_capture

from .test_asterix import NAMES, SOURCES, datablock, record048
from .test_capture import checksum, ethernet, ipv4, ipv4_fragments, pcap, udp

RECORD = 2 + 2 + 3 + 1 + 4 + 2 + 3
BIAS = {"A": {"azimuth": 0.12, "range": 150.0, "gain": 300.0, "time": 40.0}, "B": {"azimuth": -0.07}}


def recording(n=40):
    """(datablocks, their starts, times, the records' (radar, t, ρ NM, θ deg)) of radars A, B and
    an unknown SAC/SIC 9/9."""
    rng = np.random.default_rng(5)
    truth, blocks = [], []
    for j in range(n // 4):
        records = []
        for i in range(4):
            sac, sic = ((7, 1), (7, 2), (9, 9), (7, 1))[i]
            t, rho, theta = 100.0 + j + 0.1 * i, rng.uniform(10, 200), rng.uniform(0, 360)
            records.append(record048(sac, sic, t, rho, theta, address=0x100 + i, fl=300))
            truth.append(((sac, sic), round(t * 128), round(rho * 256), round(theta / 360 * 65536) % 65536))
        blocks.append(datablock(48, records))
    starts = np.cumsum([0] + [len(b) for b in blocks[:-1]])
    return b"".join(blocks), starts, 100.0 + np.arange(len(blocks)), truth


def corrections_file(tmp_path, radars=None, document=None):
    doc = {"format": "azacc bias corrections", "version": 1, "radars": {}}
    units = {"azimuth": "deg", "range": "m", "gain": "ppm", "time": "ms"}
    for name, kinds in (BIAS if radars is None else radars).items():
        sac, sic = {"A": (7, 1), "B": (7, 2)}[name]
        entry = {kind: {"bias": v, "std": 0.01, "unit": units[kind]} for kind, v in kinds.items()}
        doc["radars"][name] = {"sac": sac, "sic": sic, **entry}
    doc.update(document or {})
    path = tmp_path / "corrections.json"
    path.write_text(json.dumps(doc))
    return path


def expected(truth):
    """Each record's corrected (ticks, RHO, THETA) words, eq. (1) undone."""
    out = []
    for pair, ticks, rho, theta in truth:
        name = SOURCES.get(pair)
        b = BIAS.get(name, {})
        r = ((rho / 256 * NM_KM) - b.get("range", 0) / 1e3) / (1 + b.get("gain", 0) / 1e6)
        a = theta / 65536 * 360 - b.get("azimuth", 0)
        out.append(
            (
                (ticks - round(b.get("time", 0) / 1e3 * 128)) % (86400 * 128),
                min(max(round(r / NM_KM * 256), 0), 0xFFFF),
                round(a / 360 * 65536) % 65536,
            )
        )
    return out


def fields_of(data: bytes, n: int):
    """(ticks, RHO, THETA) of each record, by the known layout."""
    out = []
    pos = 0
    while pos < len(data):
        length = data[pos + 1] << 8 | data[pos + 2]
        for r in range(pos + 3, pos + length, RECORD):
            ticks = int.from_bytes(data[r + 4 : r + 7], "big")
            out.append((ticks, *struct.unpack_from(">HH", data, r + 8)))
        pos += length
    assert len(out) == n
    return out


def changed_outside_fields(old: bytes, new: bytes) -> np.ndarray:
    """Offsets of bytes that differ and lie outside every record's I048/140 and I048/040."""
    diff = np.flatnonzero(np.frombuffer(old, np.uint8) != np.frombuffer(new, np.uint8))
    allowed = np.zeros(len(old), bool)
    pos = 0
    while pos < len(old):
        length = old[pos + 1] << 8 | old[pos + 2]
        for r in range(pos + 3, pos + length, RECORD):
            allowed[r + 4 : r + 7] = allowed[r + 8 : r + 12] = True
        pos += length
    return diff[~allowed[diff]]


def test_the_biases_are_removed_and_every_other_byte_kept(tmp_path):
    data, _, _, truth = recording()
    from azacc._estimation.corrections import Corrections

    corrections = Corrections.read(corrections_file(tmp_path))
    fixed, counts = correct_records(data, corrections.biases, corrections.by_source())
    assert fields_of(fixed, len(truth)) == expected(truth)
    assert changed_outside_fields(data, fixed).size == 0
    assert counts == {(7, 1): 20, (7, 2): 10, (9, 9): 10}
    # The unknown radar's records are untouched.
    unknown = [i for i, t in enumerate(truth) if t[0] == (9, 9)]
    before = fields_of(data, len(truth))
    assert all(fields_of(fixed, len(truth))[i] == before[i] for i in unknown)


def udp_checksum_ok(frame: bytes) -> bool:
    """The test's own check of an Ethernet/IPv4/UDP frame's checksum (pseudo-header included)."""
    ip = frame[14:34]
    length = struct.unpack_from(">H", frame, 38)[0]
    datagram = frame[34 : 34 + length]
    if datagram[6:8] == b"\0\0":
        return True
    pseudo = ip[12:20] + struct.pack(">BBH", 0, 17, length)
    return checksum(pseudo + datagram + b"\0" * (length % 2)) == 0


def test_a_capture_is_corrected_in_place_with_its_checksums(tmp_path, capsys):
    data, starts, times, truth = recording()
    capture = tmp_path / "net.pcap"
    write_capture(capture, data, starts, times)  # two paths, UDP checksums set (dpkt)
    raw = tmp_path / "net.ast"
    raw.write_bytes(data)
    corrections = corrections_file(tmp_path)
    assert (
        main(
            [
                "correct",
                str(capture),
                "--corrections",
                str(corrections),
                "--out",
                str(tmp_path / "fixed.pcap"),
                "--json",
            ]
        )
        == 0
    )
    account = json.loads(capsys.readouterr().out)
    assert account["capture"] == {"datagrams": 2 * len(starts), "fragmented": 0, "cut_short_at_byte": None}
    assert {(r["sac"], r["sic"]): (r["records"], r["corrected"]) for r in account["radars"]} == {
        (7, 1): (40, True),
        (7, 2): (20, True),
        (9, 9): (20, False),
    }
    assert (
        main(["correct", str(raw), "--corrections", str(corrections), "--out", str(tmp_path / "fixed.ast")])
        == 0
    )
    assert "7/1 (A): 20 plot records corrected" in capsys.readouterr().out
    fixed_raw = (tmp_path / "fixed.ast").read_bytes()
    assert fields_of(fixed_raw, len(truth)) == expected(truth)
    fixed = (tmp_path / "fixed.pcap").read_bytes()
    old = capture.read_bytes()
    assert len(fixed) == len(old)
    # The capture reads as the corrected datablocks; its frames differ only in payload fields
    # and UDP checksums, and every checksum is right.
    a, b = (
        read_recording(p, NAMES, SOURCES).plots for p in (tmp_path / "fixed.pcap", tmp_path / "fixed.ast")
    )
    np.testing.assert_array_equal(a.range, b.range)
    np.testing.assert_array_equal(a.time, b.time)
    from .test_capture import parse_pcap

    for (_, f_old), (_, f_new) in zip(parse_pcap(old), parse_pcap(fixed)):
        assert f_old[:40] == f_new[:40] and udp_checksum_ok(f_new) and udp_checksum_ok(f_old)
        assert f_old[40:42] != f_new[40:42]  # the checksum changed with the payload


def test_fragments_are_left_and_counted(tmp_path, capsys):
    data, starts, _, _ = recording(8)
    payloads = [data[s:e] for s, e in zip(starts, [*starts[1:], len(data)])]
    frames = [(1.0, ethernet(ipv4(udp(payloads[0]), "239.10.1.1")))]
    frames += [(2.0, ethernet(f)) for f in ipv4_fragments(udp(payloads[1]), "239.10.1.1", 40, 7)]
    capture = tmp_path / "frag.pcap"
    capture.write_bytes(pcap(frames))
    out = tmp_path / "fixed.pcap"
    assert (
        main(["correct", str(capture), "--corrections", str(corrections_file(tmp_path)), "--out", str(out)])
        == 0
    )
    assert "1 datagrams reassembled from IP fragments left as they were" in capsys.readouterr().out
    fixed = out.read_bytes()
    assert (
        fixed[-sum(len(f) + 16 for _, f in frames[1:]) :]
        == capture.read_bytes()[-sum(len(f) + 16 for _, f in frames[1:]) :]
    )
    first = 24 + 16 + len(frames[0][1])
    assert fixed[:first] != capture.read_bytes()[:first]  # the whole datagram was corrected


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"format": "something"}, "not a corrections file"),
        ({"version": 7}, "corrections version 7"),
        ({"radars": []}, '"radars" must map'),
    ],
)
def test_a_file_that_is_not_corrections_is_named(tmp_path, capsys, change, message):
    data, *_ = recording(4)
    raw = tmp_path / "r.ast"
    raw.write_bytes(data)
    path = corrections_file(tmp_path, document=change)
    assert main(["correct", str(raw), "--corrections", str(path), "--out", str(tmp_path / "o.ast")]) == 2
    err = capsys.readouterr().err
    assert "corrections.json" in err and message in err
    assert not (tmp_path / "o.ast").exists()


@pytest.mark.parametrize(
    ("radar", "kind", "bias", "unit", "message"),
    [
        ("A", "gain", 5.0, "m", "radar 'A': \"gain\": a gain bias is given in ppm, not 'm'"),
        ("A", "azimuth", "1e999", "deg", 'radar \'A\': "azimuth" needs a finite "bias"'),
        ("A", "range", 1e9, "m", "radar 'A': \"range\" bias 1e+09 m is beyond any radar's"),
        ("A", "gain", -1e6, "ppm", "radar 'A': \"gain\" bias -1e+06 ppm is beyond any radar's"),
        ("B", "azimuth", 1e300, "deg", "radar 'B': \"azimuth\" bias 1e+300 deg is beyond any radar's"),
    ],
)
def test_a_bad_entry_names_the_radar_and_the_key(tmp_path, radar, kind, bias, unit, message):
    """Bad units, non-finite and implausible values (a range offset of 10⁶ km, a gain of −100 %,
    an azimuth of 10³⁰⁰ degrees) are refused, naming the file, the radar and the key."""
    from azacc._estimation.corrections import Corrections

    path = corrections_file(tmp_path, {radar: {kind: 0.0}})
    text = (
        path.read_text()
        .replace('"bias": 0.0', f'"bias": {bias}')
        .replace(
            f'"unit": "{ {"azimuth": "deg", "range": "m", "gain": "ppm", "time": "ms"}[kind] }"',
            f'"unit": "{unit}"',
        )
    )
    path.write_text(text)
    with pytest.raises(ValueError, match=re.escape(message)) as error:
        Corrections.read(path)
    assert str(error.value).startswith(str(path))


def test_a_directory_is_not_a_corrections_file(tmp_path):
    from azacc._estimation.corrections import Corrections

    with pytest.raises(ValueError, match="is a directory, not a corrections file"):
        Corrections.read(tmp_path)


def test_what_cannot_be_corrected_is_refused(tmp_path, capsys):
    data, *_ = recording(4)
    raw = tmp_path / "r.ast"
    raw.write_bytes(data)
    corrections = corrections_file(tmp_path)
    args = ["correct", str(raw), "--corrections", str(corrections)]
    assert main([*args, "--out", str(raw)]) == 2
    assert "is this command's input" in capsys.readouterr().err
    csv = tmp_path / "p.csv"
    csv.write_text("time_s,radar,range_m,azimuth_deg\n1,A,1000,10\n")
    assert (
        main(["correct", str(csv), "--corrections", str(corrections), "--out", str(tmp_path / "o.csv")]) == 2
    )
    assert "a text (CSV) plot file; `azacc correct` takes ASTERIX recordings" in capsys.readouterr().err
    empty = tmp_path / "zero.pcap"
    empty.write_bytes(b"")
    assert (
        main(["correct", str(empty), "--corrections", str(corrections), "--out", str(tmp_path / "o.pcap")])
        == 2
    )
    assert "zero.pcap: empty file" in capsys.readouterr().err
    other = tmp_path / "other.ast"
    other.write_bytes(datablock(48, [record048(9, 9, 1.0, 30, 10, address=1)]))
    assert (
        main(["correct", str(other), "--corrections", str(corrections), "--out", str(tmp_path / "o.ast")])
        == 2
    )
    assert "none of the radars of" in capsys.readouterr().err
    doc = json.loads(corrections.read_text())
    for entry in doc["radars"].values():
        del entry["sac"], entry["sic"]
    corrections.write_text(json.dumps(doc))
    assert main([*args, "--out", str(tmp_path / "o.ast")]) == 2
    assert "no radar gives its sac and sic" in capsys.readouterr().err
    assert not (tmp_path / "o.ast").exists()


@pytest.mark.slow
def test_estimate_then_correct_then_estimate_finds_no_bias(tmp_path, capsys):
    """The loop a surveillance engineer runs: estimate → corrections → correct → estimate again:
    the second estimate's biases are zero within 4 σ (the same plots, less their biases)."""
    sim = tmp_path / "net.pcap"
    assert main(["simulate", "--out", str(sim), "--aircraft", "4", "--duration", "200"]) == 0
    corrections = tmp_path / "c.json"
    assert main(["estimate", str(sim), "--corrections", str(corrections), "--biases", "azimuth,range"]) == 0
    fixed = tmp_path / "fixed.pcap"
    assert main(["correct", str(sim), "--corrections", str(corrections), "--out", str(fixed)]) == 0
    capsys.readouterr()
    assert main(["estimate", str(fixed), "--json", "--biases", "azimuth,range"]) == 0
    again = json.loads(capsys.readouterr().out)
    for name, b in again["biases"].items():
        assert abs(b["azimuth_deg"]) < 4 * b["azimuth_std_deg"], (name, b)
        assert abs(b["range_m"]) < 4 * b["range_std_m"], (name, b)


def test_cat001_plots_are_corrected_at_their_own_resolution(tmp_path):
    """CAT001: RHO in 1/128 NM and the truncated time I001/141 (modulo 512 s), corrected as
    CAT048's are; the CAT002 markers untouched."""
    from azacc._estimation.corrections import Corrections

    from .test_cat001 import marker002, plot001

    rng = np.random.default_rng(8)
    truth, blocks = [], []
    for j in range(12):
        t, rho, theta = 500.0 + 3 * j, rng.uniform(10, 200), rng.uniform(0, 360)  # crosses 512 s
        blocks.append(datablock(2, [marker002(7, 1, t - 0.5)]))
        blocks.append(datablock(1, [plot001(7, 1, t, rho, theta, mode_a="1000", fl=300)]))
        truth.append((t, round(rho * 128) / 128, round(theta / 360 * 65536) / 65536 * 360))
    data = b"".join(blocks)
    corrections = Corrections.read(corrections_file(tmp_path))
    fixed, counts = correct_records(data, corrections.biases, corrections.by_source())
    assert counts == {(7, 1): 12}
    path = tmp_path / "fixed.ast"
    path.write_bytes(fixed)
    plots = read_recording(path, NAMES, SOURCES).plots
    b = BIAS["A"]
    rho0 = (np.array([x[1] for x in truth]) * NM_KM - b["range"] / 1e3) / (1 + b["gain"] / 1e6)
    assert np.all(np.abs(plots.range - rho0) <= NM_KM / 256 + 1e-9)  # half an LSB of 1/128 NM
    dtheta = (plots.azimuth - np.radians([x[2] - b["azimuth"] for x in truth]) + math.pi) % (
        2 * math.pi
    ) - math.pi
    assert np.max(np.abs(dtheta)) <= math.pi / 65536 + 1e-12
    # Times: each 40 ms earlier, to the 1/128 s of I001/141 (the markers are not moved).
    np.testing.assert_allclose(plots.time, [x[0] - 0.040 for x in truth], atol=1 / 128)
