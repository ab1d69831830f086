"""Packet captures (azacc.io.capture): pcap and pcapng written by an encoder of this file, read
through the reader that `estimate`, `traffic --routes` and `read_plots` use.

The encoder packs every layer with `struct` from its specification: pcap (the libpcap file format,
micro- and nanosecond, both byte orders), pcapng (IETF draft-ietf-opsawg-pcapng: section header,
interface description with if_tsresol, enhanced and simple packet blocks), Ethernet II with
802.1Q/802.1ad tags, Linux cooked captures v1 and v2, IPv4 (RFC 791, with its header checksum and
fragments), IPv6 (RFC 8200, with the fragment header), UDP (RFC 768). It shares nothing with the
reader under test (which uses dpkt). The ASTERIX inside comes from test_asterix's encoder; every
capture must give exactly the plots of the same datablocks read as a raw file.
"""

import json
import math
import struct

import numpy as np
import pytest

from azacc import PlotFileError, read_plots
from azacc.cli import main
from azacc.io.asterix import read_recording
from azacc.io.capture import Destination, capture_format

from .test_asterix import NAMES, SOURCES, datablock, fspec, north_marker, record048

GROUP_A, GROUP_B = "239.10.1.1", "239.10.2.1"
PORT = 8600
SOURCE = "10.0.0.7"


# --- the test's own encoder -------------------------------------------------------------------


def ip4(text: str) -> bytes:
    return bytes(int(x) for x in text.split("."))


def ip6(text: str) -> bytes:
    import ipaddress

    return ipaddress.IPv6Address(text).packed


def checksum(header: bytes) -> int:
    total = sum(struct.unpack(f">{len(header) // 2}H", header))
    while total >> 16:
        total = (total & 0xFFFF) + (total >> 16)
    return ~total & 0xFFFF


def udp(payload: bytes, dport: int = PORT, sport: int = 40000) -> bytes:
    return struct.pack(">HHHH", sport, dport, 8 + len(payload), 0) + payload  # checksum 0: none (IPv4)


def ipv4(payload: bytes, dst: str, *, proto=17, ident=1, offset=0, more=False, src=SOURCE) -> bytes:
    flags = (0x2000 if more else 0) | (offset // 8)
    header = struct.pack(
        ">BBHHHBBH4s4s", 0x45, 0, 20 + len(payload), ident, flags, 16, proto, 0, ip4(src), ip4(dst)
    )
    return header[:10] + struct.pack(">H", checksum(header)) + header[12:] + payload


def ipv4_fragments(datagram: bytes, dst: str, size: int, ident: int) -> list[bytes]:
    """A UDP datagram (with its header) in IPv4 fragments of `size` bytes (a multiple of 8)."""
    return [
        ipv4(datagram[o : o + size], dst, ident=ident, offset=o, more=o + size < len(datagram))
        for o in range(0, len(datagram), size)
    ]


def ipv6(payload: bytes, dst: str, *, nxt=17, src="fd00::7") -> bytes:
    return struct.pack(">IHBB16s16s", 6 << 28, len(payload), nxt, 64, ip6(src), ip6(dst)) + payload


def ipv6_fragments(datagram: bytes, dst: str, size: int, ident: int) -> list[bytes]:
    out = []
    for o in range(0, len(datagram), size):
        more = o + size < len(datagram)
        header = struct.pack(">BBHI", 17, 0, (o // 8) << 3 | more, ident)
        out.append(ipv6(header + datagram[o : o + size], dst, nxt=44))
    return out


def ethernet(packet: bytes, ether_type: int = 0x0800, vlans=()) -> bytes:
    tags = b"".join(struct.pack(">HH", tpid, vid) for tpid, vid in vlans)
    return (
        b"\x01\x00\x5e\x0a\x01\x01"
        + b"\x02\x00\x00\x00\x00\x07"
        + tags
        + struct.pack(">H", ether_type)
        + packet
    )


def sll(packet: bytes, protocol: int = 0x0800) -> bytes:
    return struct.pack(">HHH8sH", 0, 1, 6, b"\x02\x00\x00\x00\x00\x07\x00\x00", protocol) + packet


def sll2(packet: bytes, protocol: int = 0x0800) -> bytes:
    return struct.pack(">HHIHBB8s", protocol, 0, 2, 1, 0, 6, b"\x02\x00\x00\x00\x00\x07\x00\x00") + packet


def pcap(packets, link=1, *, nanosecond=False, big=False) -> bytes:
    """(time s, frame bytes) packets as a pcap file."""
    e = ">" if big else "<"
    out = [struct.pack(e + "IHHiIII", 0xA1B23C4D if nanosecond else 0xA1B2C3D4, 2, 4, 0, 0, 65535, link)]
    for t, frame in packets:
        sec, frac = int(t), round((t - int(t)) * (1e9 if nanosecond else 1e6))
        out.append(struct.pack(e + "IIII", sec, frac, len(frame), len(frame)) + frame)
    return b"".join(out)


def _block(kind: int, body: bytes) -> bytes:
    body += b"\0" * (-len(body) % 4)
    return struct.pack("<II", kind, 12 + len(body)) + body + struct.pack("<I", 12 + len(body))


def pcapng(packets, links, *, tsresol=6, simple=False) -> bytes:
    """(interface, time s, frame bytes) packets as a little-endian pcapng file of interfaces `links`."""
    out = [_block(0x0A0D0D0A, struct.pack("<IHHq", 0x1A2B3C4D, 1, 0, -1))]
    for link in links:
        option = struct.pack("<HHB3x", 9, 1, tsresol) + struct.pack("<HH", 0, 0)  # if_tsresol, end
        out.append(_block(1, struct.pack("<HHI", link, 0, 65535) + option))
    for iface, t, frame in packets:
        if simple:
            out.append(_block(3, struct.pack("<I", len(frame)) + frame))
            continue
        ticks = round(t * 10**tsresol)
        out.append(
            _block(
                6,
                struct.pack("<IIIII", iface, ticks >> 32, ticks & 0xFFFFFFFF, len(frame), len(frame)) + frame,
            )
        )
    return b"".join(out)


def sector_message(sac, sic, tod_s, sector) -> bytes:
    """CAT034 sector crossing: I034/010, I034/000 = 2, I034/030, I034/020 (360°/2⁸)."""
    tod = (round(tod_s * 128)).to_bytes(3, "big")
    return fspec([1, 2, 3, 4]) + struct.pack(">BBB", sac, sic, 2) + tod + bytes([sector])


# --- the traffic -------------------------------------------------------------------------------


def traffic() -> list[bytes]:
    """Datagram payloads of two radars over 100 s: plots, north markers, sector messages."""
    rng = np.random.default_rng(3)
    payloads = []
    for j in range(20):
        t = 5.0 * j
        plots = [
            record048(
                7,
                1 + (i % 2),
                t + 0.01 * i,
                rng.uniform(20, 200),
                rng.uniform(0, 360),
                address=0x3C0000 + i,
                fl=300 + i,
            )
            for i in range(6)
        ]
        blocks = [datablock(48, plots[:3]), datablock(48, plots[3:])]
        if j % 4 == 0:
            blocks.append(datablock(34, [north_marker(7, 1, t), north_marker(7, 2, t + 0.5)]))
        if j % 4 == 2:
            blocks.append(datablock(34, [sector_message(7, 1, t, 64)]))
        payloads.append(b"".join(blocks))
    return payloads


def raw_file(tmp_path, payloads) -> object:
    path = tmp_path / "raw.ast"
    path.write_bytes(b"".join(payloads))
    return read_recording(path, NAMES, SOURCES)


def same_plots(a, b) -> None:
    for field in ("time", "radar", "range", "azimuth", "aircraft", "altitude"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    assert a.aircraft_ids == b.aircraft_ids


FRAMINGS = {
    "pcap Ethernet": lambda d: pcap([(t, ethernet(ipv4(udp(p), GROUP_A))) for t, p in d]),
    "pcap ns big-endian": lambda d: pcap(
        [(t, ethernet(ipv4(udp(p), GROUP_A))) for t, p in d], nanosecond=True, big=True
    ),
    "pcap 802.1Q + 802.1ad": lambda d: pcap(
        [(t, ethernet(ipv4(udp(p), GROUP_A), vlans=((0x88A8, 100), (0x8100, 7)))) for t, p in d]
    ),
    "pcap SLL": lambda d: pcap([(t, sll(ipv4(udp(p), GROUP_A))) for t, p in d], link=113),
    "pcap SLL2": lambda d: pcap([(t, sll2(ipv4(udp(p), GROUP_A))) for t, p in d], link=276),
    "pcap raw IP": lambda d: pcap([(t, ipv4(udp(p), GROUP_A)) for t, p in d], link=101),
    "pcap IPv6": lambda d: pcap([(t, ethernet(ipv6(udp(p), "ff15::1"), 0x86DD)) for t, p in d]),
    "pcapng two interfaces": lambda d: pcapng(
        [(i % 2, t, (ethernet if i % 2 == 0 else sll2)(ipv4(udp(p), GROUP_A))) for i, (t, p) in enumerate(d)],
        [1, 276],
        tsresol=9,
    ),
    "pcapng simple blocks": lambda d: pcapng(
        [(0, t, ipv4(udp(p), GROUP_A)) for t, p in d], [101], simple=True
    ),
    "pcap IPv4 fragments": lambda d: pcap(
        [(t, ethernet(f)) for i, (t, p) in enumerate(d) for f in ipv4_fragments(udp(p), GROUP_A, 48, i)]
    ),
    "pcap IPv6 fragments": lambda d: pcap(
        [
            (t, ethernet(f, 0x86DD))
            for i, (t, p) in enumerate(d)
            for f in ipv6_fragments(udp(p), "ff15::1", 56, i)
        ]
    ),
}


@pytest.mark.parametrize("framing", list(FRAMINGS))
def test_every_framing_gives_the_plots_of_the_raw_datablocks(tmp_path, framing):
    payloads = traffic()
    raw = raw_file(tmp_path, payloads)
    path = tmp_path / "capture.bin"  # no telling suffix: the format is read from the content
    path.write_bytes(FRAMINGS[framing]([(1000.0 + 5 * j, p) for j, p in enumerate(payloads)]))
    recording = read_recording(path, NAMES, SOURCES)
    same_plots(recording.plots, raw.plots)
    assert recording.north_markers == raw.north_markers == {"A": 5, "B": 5}
    assert recording.sector_messages == raw.sector_messages == {"A": 5}
    capture = recording.capture
    assert capture.datablocks == sum(len(p) > 0 for p in payloads) * 2 + 10
    assert capture.repeated == {} and capture.skipped == {}
    assert sum(capture.destinations.values()) == len(payloads)
    if "fragments" in framing:
        assert capture.reassembled == len(payloads)
    # Each plot is located by the frame that carried its record (1-based, as Wireshark counts).
    if "fragments" not in framing:  # one frame per datagram
        np.testing.assert_array_equal(recording.plots.row, 1 + np.repeat(np.arange(20), 6))


def test_a_redundant_path_is_dropped_and_counted_north_markers_included(tmp_path):
    payloads = traffic()
    raw = raw_file(tmp_path, payloads)
    packets = []
    for j, p in enumerate(payloads):  # path B a few ms behind path A, on another group
        packets.append((j * 5.0, ethernet(ipv4(udp(p), GROUP_A))))
        packets.append((j * 5.0 + 0.003, ethernet(ipv4(udp(p), GROUP_B))))
    path = tmp_path / "two-paths.pcap"
    path.write_bytes(pcap(packets))
    recording = read_recording(path, NAMES, SOURCES)
    same_plots(recording.plots, raw.plots)
    assert recording.north_markers == {"A": 5, "B": 5}  # not doubled
    assert recording.capture.repeated == {48: 40, 34: 10}
    assert recording.capture.destinations == {f"{GROUP_A}:{PORT}": 20, f"{GROUP_B}:{PORT}": 20}
    assert recording.duplicates == 0
    assert (
        "50 datablocks repeated on a redundant path dropped (CAT034 ×10, CAT048 ×40)" in recording.summary()
    )


def test_everything_skipped_is_counted_with_its_reason(tmp_path):
    payloads = traffic()
    raw = raw_file(tmp_path, payloads)
    arp = ethernet(b"\0" * 28, 0x0806)
    tcp = ethernet(ipv4(b"\0" * 20, GROUP_A, proto=6))
    dns = ethernet(ipv4(udp(b"\x12\x34\x01\x00\x00\x01\x00\x00\x00\x00\x00\x00", dport=53), "10.0.0.1"))
    lone = ethernet(ipv4_fragments(udp(payloads[0]), GROUP_A, 48, 999)[0])  # its other fragments lost
    packets = [(0, t, f) for t, f in ((0.1, arp), (0.2, tcp), (0.3, dns), (0.4, lone))]
    packets += [(0, 1.0 + 5 * j, ethernet(ipv4(udp(p), GROUP_A))) for j, p in enumerate(payloads)]
    packets.append((1, 200.0, b"\x00" * 40))  # an interface of a link type azacc does not read
    path = tmp_path / "mixed.pcapng"
    path.write_bytes(pcapng(packets, [1, 147]))
    recording = read_recording(path, NAMES, SOURCES)
    same_plots(recording.plots, raw.plots)
    capture = recording.capture
    assert capture.packets == len(packets)
    assert capture.links == {"Ethernet": len(packets) - 1, "link type 147": 1}
    assert capture.skipped == {
        "ARP": 1,
        "TCP": 1,
        "UDP to port 53 (not ASTERIX)": 1,
        "link type 147 (not read)": 1,
        "IP fragments never completed": 1,
    }
    line = recording.summary()
    assert line.startswith("mixed.pcapng: pcapng capture, 25 packets") and "ARP ×1" in line
    assert json.loads(json.dumps(recording.as_dict()))["capture"]["skipped"]["TCP"] == 1


def test_destinations_select_the_datagrams(tmp_path):
    payloads = traffic()
    packets = [(5.0 * j, ethernet(ipv4(udp(p), GROUP_A))) for j, p in enumerate(payloads)]
    other = [datablock(48, [record048(7, 2, 3.0 + j, 50, 10, address=0xABC, fl=300)]) for j in range(3)]
    packets += [(200.0 + j, ethernet(ipv4(udp(p, dport=9000), GROUP_B))) for j, p in enumerate(other)]
    path = tmp_path / "groups.pcap"
    path.write_bytes(pcap(packets))
    everything = read_recording(path, NAMES, SOURCES)
    assert len(everything.plots) == 123
    for wanted in (f"{GROUP_A}:{PORT}", GROUP_A, f":{PORT}"):
        kept = read_recording(path, NAMES, SOURCES, destinations=[wanted])
        assert len(kept.plots) == 120
        assert kept.capture.skipped == {f"ASTERIX to {GROUP_B}:9000, not asked for": 3}
    both = read_recording(path, NAMES, SOURCES, destinations=[":8600", f"{GROUP_B}:9000"])
    assert len(both.plots) == 123
    with pytest.raises(
        PlotFileError, match=f"no UDP datagram of ASTERIX.*ASTERIX to {GROUP_A}:{PORT}, not asked for ×20"
    ):
        read_recording(path, NAMES, SOURCES, destinations=[":7777"])
    # The API takes one destination or several, as text, a port number or a Destination.
    for one in (f"{GROUP_A}:{PORT}", PORT, Destination.parse(f":{PORT}"), [PORT]):
        assert len(read_plots(path, NAMES, sensors=SOURCES, destinations=one)) == 120
    with pytest.raises(
        PlotFileError, match=r"neither ADDRESS\[:PORT\] text, a port in 1\.\.65535 nor a Destination"
    ):
        read_plots(path, NAMES, sensors=SOURCES, destinations=[8600.5])
    raw = tmp_path / "raw.ast"
    raw.write_bytes(b"".join(payloads))
    with pytest.raises(PlotFileError, match="select the datagrams of a packet capture"):
        read_plots(raw, NAMES, sensors=SOURCES, destinations=[":8600"])


@pytest.mark.parametrize(
    ("text", "address", "port"),
    [("239.1.1.1:8600", "239.1.1.1", 8600), (":8600", None, 8600), ("239.1.1.1", "239.1.1.1", None),
     ("[ff15::1]:8600", "ff15::1", 8600), ("ff15::1", "ff15::1", None)],
)  # fmt: skip
def test_destination_parse(text, address, port):
    d = Destination.parse(text)
    assert (None if d.address is None else str(d.address), d.port) == (address, port)
    assert Destination.parse(str(d)) == d


@pytest.mark.parametrize(
    ("text", "message"),
    [("", "give an address"), (":0", "1..65535"), (":http", "1..65535"), ("radar:80", "not an IP address"),
     ("[ff15::1", "written \\[ADDRESS\\]:PORT"), ("1.2.3.4:5:6", "not an IP address")],
)  # fmt: skip
def test_destination_parse_refuses(text, message):
    with pytest.raises(ValueError, match=message):
        Destination.parse(text)


def test_a_capture_cut_short_reads_its_whole_packets(tmp_path):
    payloads = traffic()
    data = pcap([(5.0 * j, ethernet(ipv4(udp(p), GROUP_A))) for j, p in enumerate(payloads)])
    path = tmp_path / "cut.pcap"
    path.write_bytes(data[:-10])
    recording = read_recording(path, NAMES, SOURCES)
    assert len(recording.plots) == 19 * 6
    assert recording.capture.cut_short is not None and "cut short at byte" in recording.summary()
    ng = pcapng([(0, 5.0 * j, ipv4(udp(p), GROUP_A)) for j, p in enumerate(payloads)], [101])
    path.write_bytes(ng[:-10])
    assert len(read_recording(path, NAMES, SOURCES).plots) == 19 * 6


def test_bad_captures_raise_one_error_naming_the_file_and_where(tmp_path):
    path = tmp_path / "bad.pcapng"
    good = pcapng([(0, 1.0, ipv4(udp(traffic()[0]), GROUP_A))], [101])
    shb = struct.unpack_from("<I", good, 4)[0]
    path.write_bytes(good[:shb] + struct.pack("<II", 1, 13) + good[shb + 8 :])
    with pytest.raises(PlotFileError, match=rf"bad.pcapng, byte {shb}: pcapng block .* length 13"):
        read_recording(path, NAMES, SOURCES)
    path.write_bytes(pcapng([(3, 1.0, b"x")], [101]))
    with pytest.raises(PlotFileError, match="interface 3, but 1 are described"):
        read_recording(path, NAMES, SOURCES)
    path.write_bytes(pcap([(1.0, ethernet(b"\0" * 28, 0x0806))]))
    with pytest.raises(
        PlotFileError, match=r"no UDP datagram of ASTERIX datablocks \(pcap capture, 1 packets"
    ):
        read_recording(path, NAMES, SOURCES)
    # A record that breaks its datablock: located by the frame that carried it.
    broken = datablock(48, [fspec([1, 2, 30])])  # FRN 30: not in CAT048's UAP
    path.write_bytes(
        pcap([(1.0, ipv4(udp(traffic()[0]), GROUP_A)), (2.0, ipv4(udp(broken), GROUP_A))], link=101)
    )
    with pytest.raises(PlotFileError, match=r"bad.pcapng, frame 2: "):
        read_recording(path, NAMES, SOURCES)


def test_capture_format_by_magic():
    assert capture_format(pcap([])) == "pcap" and capture_format(pcap([], big=True)) == "pcap"
    assert capture_format(pcap([], nanosecond=True)) == "pcap" and capture_format(pcapng([], [1])) == "pcapng"
    assert capture_format(b"time_s,radar") is None and capture_format(datablock(48, [])) is None


@pytest.mark.slow
def test_estimate_and_traffic_read_a_capture(tmp_path, capsys):
    """`azacc estimate` of a two-path pcapng capture equals that of the raw datablocks (the same
    plots, so the same numbers), and prints the capture's account first; `traffic --routes` reads it."""
    import jax

    import azacc
    from azacc.io.asterix import write_recording

    scenario = azacc.scenarios.builtin("novosibirsk")
    tracks = [
        azacc.Track.straight([60.0, 120.0], [0.2, 0.12], 200.0),
        azacc.Track.straight([200.0, 300.0], [-0.15, -0.18], 200.0),
        azacc.Track.straight([120.0, 50.0], [0.0, 0.23], 200.0),
    ]
    sensors = azacc.Scans.make(scenario.scene, scan_period=[5, 5, 10, 10], p_detect=0.9)
    plots, _ = azacc.simulate(
        jax.random.key(2), scenario.scene, tracks, np.radians([0.1, -0.05, 0.05, 0.1]), sensors, altitude=10.0
    )
    raw = tmp_path / "raw.ast"
    write_recording(raw, plots, scenario, block_records=40)
    data = raw.read_bytes()
    blocks, pos = [], 0
    while pos < len(data):
        length = data[pos + 1] << 8 | data[pos + 2]
        blocks.append(data[pos : pos + length])
        pos += length
    packets = [
        (g, 0.01 * j + 0.002 * g, ethernet(ipv4(udp(b), (GROUP_A, GROUP_B)[g])))
        for j, b in enumerate(blocks)
        for g in (0, 1)
    ]
    capture = tmp_path / "capture.pcapng"
    capture.write_bytes(pcapng(packets, [1, 1]))
    results = []
    for path in (raw, capture):
        assert main(["estimate", str(path), "--json"]) == 0
        results.append(json.loads(capsys.readouterr().out))
    assert results[0]["biases"] == results[1]["biases"]
    assert results[1]["recording"]["capture"]["repeated"] == {"48": len(blocks)}
    assert main(["estimate", str(capture), "--udp", f"{GROUP_B}:{PORT}"]) == 0
    out = capsys.readouterr().out
    assert (
        out.startswith("capture.pcapng: pcapng capture,")
        and f"ASTERIX to {GROUP_A}:{PORT}, not asked for" in out
    )
    assert main(["traffic", "--routes", str(capture), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)
    assert main(["estimate", str(capture), "--udp", "nowhere"]) == 2
    assert "--udp 'nowhere': 'nowhere' is not an IP address" in capsys.readouterr().err
    assert math.isfinite(results[1]["chi2_per_dof"])
    # `simulate --format pcap` writes the datablocks `--format asterix` writes, on two paths: the
    # same estimate, the outliers named by their frames.
    estimates = []
    for out in ("sim.ast", "net.pcap"):
        args = [
            "simulate",
            "--out",
            str(tmp_path / out),
            "--aircraft",
            "3",
            "--duration",
            "150",
            "--outliers",
            "0.02",
        ]
        assert main(args) == 0
        capsys.readouterr()
        assert main(["estimate", str(tmp_path / out), "--json"]) == 0
        estimates.append(json.loads(capsys.readouterr().out))
    assert estimates[0]["biases"] == estimates[1]["biases"]
    for stem, estimate in zip(("sim", "net"), estimates):  # byte offsets, then frames
        truth = json.loads((tmp_path / f"{stem}.truth.json").read_text())
        assert sorted(estimate["outlier_rows"]) == sorted(truth["outlier_rows"]) != []


def parse_pcap(data: bytes) -> list[tuple[float, bytes]]:
    """The test's own pcap reader (little-endian, microseconds): (time, frame) of each packet."""
    magic, _, _, _, _, _, link = struct.unpack_from("<IHHiIII", data)
    assert magic == 0xA1B2C3D4 and link == 1
    out, pos = [], 24
    while pos < len(data):
        sec, usec, caplen, length = struct.unpack_from("<IIII", data, pos)
        assert caplen == length
        out.append((sec + usec / 1e6, data[pos + 16 : pos + 16 + caplen]))
        pos += 16 + caplen
    return out


def test_write_capture_writes_what_a_network_carries(tmp_path):
    """Each datablock once per path, in an Ethernet frame to the group's multicast MAC, an IPv4
    header with a valid checksum (or IPv6), a UDP length that counts the datablock; and it reads
    back as the plots of the raw datablocks, each located by its frame."""
    from azacc.io.capture import EPOCH_2026, write_capture

    payloads = traffic()
    data = b"".join(payloads)
    starts, pos = [], 0
    while pos < len(data):
        starts.append(pos)
        pos += data[pos + 1] << 8 | data[pos + 2]
    times = np.arange(len(starts)) * 0.5
    path = tmp_path / "w.pcap"
    frames = write_capture(path, data, starts, times, paths=("239.10.1.1:8600", "[ff15::9]:8700"))
    packets = parse_pcap(path.read_bytes())
    assert len(packets) == 2 * len(starts)
    ends = starts[1:] + [len(data)]
    for j, (start, end) in enumerate(zip(starts, ends)):
        (t4, f4), (t6, f6) = packets[2 * j], packets[2 * j + 1]
        assert t4 == t6 == pytest.approx(EPOCH_2026 + times[j], abs=1e-6)
        assert f4[:6] == b"\x01\x00\x5e\x0a\x01\x01" and f4[12:14] == b"\x08\x00"
        header = f4[14:34]
        assert checksum(header) == 0 and header[9] == 17 and header[16:20] == ip4("239.10.1.1")
        dport, ulen = struct.unpack_from(">xxHH", f4, 34)
        assert (dport, ulen) == (8600, 8 + end - start) and f4[42:] == data[start:end]
        assert f6[:2] == b"\x33\x33" and f6[12:14] == b"\x86\xdd" and f6[14 + 24 : 14 + 40] == ip6("ff15::9")
        assert f6[14 + 40 + 8 :] == data[start:end]
    recording = read_recording(path, NAMES, SOURCES)
    raw = raw_file(tmp_path, payloads)
    same_plots(recording.plots, raw.plots)
    assert sum(recording.capture.repeated.values()) == len(starts)
    np.testing.assert_array_equal(frames, 1 + 2 * np.arange(len(starts)))
    with pytest.raises(ValueError, match="each needs an address and a port"):
        write_capture(path, data, starts, times, paths=(":8600",))


def test_a_pcap_header_that_is_not_one_is_a_clear_error(tmp_path):
    path = tmp_path / "h.pcap"
    path.write_bytes(pcap([])[:20])
    with pytest.raises(PlotFileError, match="a pcap file header is 24 bytes, the file has 20"):
        read_recording(path, NAMES, SOURCES)
    header = bytearray(pcap([(1.0, ethernet(ipv4(udp(traffic()[0]), GROUP_A)))]))
    header[4] = 3
    path.write_bytes(bytes(header))
    with pytest.raises(PlotFileError, match=r"h\.pcap, byte 4: pcap version 3, not 2"):
        read_recording(path, NAMES, SOURCES)


def test_corrupt_lengths_are_errors_not_captures_cut_short(tmp_path):
    """A length no packet can have is a corrupt file (one error with the byte), not the end of a
    capture copied while running; dpkt's own errors on a bad block come out as one such error."""
    payloads = traffic()
    data = bytearray(pcap([(5.0 * j, ethernet(ipv4(udp(p), GROUP_A))) for j, p in enumerate(payloads)]))
    third = 24 + sum(16 + len(ethernet(ipv4(udp(p), GROUP_A))) for p in payloads[:2])
    data[third + 8 : third + 12] = struct.pack("<I", 0x10000000)
    path = tmp_path / "bad.pcap"
    path.write_bytes(bytes(data))
    with pytest.raises(
        PlotFileError, match=rf"bad.pcap, byte {third}: packet 3: a header of captured length 268,435,456"
    ):
        read_recording(path, NAMES, SOURCES)
    ng = bytearray(pcapng([(0, 1.0, ipv4(udp(payloads[0]), GROUP_A))], [101]))
    shb = struct.unpack_from("<I", ng, 4)[0]
    ng[shb + 4 : shb + 8] = struct.pack("<I", 0xFFFFFFF0)
    path.write_bytes(bytes(ng))
    with pytest.raises(
        PlotFileError, match=rf"byte {shb}: pcapng block of type 0x1 with length 4,294,967,280"
    ):
        read_recording(path, NAMES, SOURCES)
    ng = bytearray(pcapng([(0, 1.0, ipv4(udp(payloads[0]), GROUP_A))], [101]))
    length = struct.unpack_from("<I", ng, shb + 4)[0]
    ng[shb + length - 4 : shb + length] = struct.pack("<I", length + 4)  # trailer disagrees
    path.write_bytes(bytes(ng))
    with pytest.raises(
        PlotFileError, match=rf"byte {shb}: pcapng interface description block that cannot be decoded"
    ):
        read_recording(path, NAMES, SOURCES)
    path.write_bytes(pcapng([], [1])[:4])
    with pytest.raises(PlotFileError, match="a pcapng section header is at least 28 bytes, the file has 4"):
        read_recording(path, NAMES, SOURCES)


def test_a_capture_cut_short_says_how_much_is_unread(tmp_path):
    payloads = traffic()
    data = pcap([(5.0 * j, ethernet(ipv4(udp(p), GROUP_A))) for j, p in enumerate(payloads)])
    path = tmp_path / "cut.pcap"
    path.write_bytes(data[:-10])
    last = len(ethernet(ipv4(udp(payloads[-1]), GROUP_A))) + 16
    summary = read_recording(path, NAMES, SOURCES).summary()
    assert (
        f"cut short at byte {len(data) - last:,}: its last {last - 10:,} bytes, part of a packet, are not read"
        in summary
    )


def test_an_empty_capture_is_named_as_one(tmp_path):
    path = tmp_path / "zero.pcap"
    path.write_bytes(b"")
    with pytest.raises(PlotFileError, match=r"zero\.pcap: empty file, no ASTERIX datablocks"):
        read_plots(path, NAMES, sensors=SOURCES)
