"""Packet captures (pcap, pcapng): the ASTERIX datablocks that radars send over UDP.

Surveillance data travels as UDP datagrams, usually to a multicast group, each datagram one or
more whole ASTERIX datablocks, often on two redundant paths (two groups, or two networks) that
carry the same datablocks. A recording in the field is a capture of that traffic. `extract` turns
one into what `azacc.io.asterix` reads — the datablocks in capture order — and an account of what
it skipped and why (`Capture`):

- **Formats**, told by their magic number, not by the file's name: pcap (micro- or nanosecond
  time stamps, either byte order) and pcapng (any number of sections and interfaces, each with its
  own link type and time resolution; enhanced, simple and obsolete packet blocks).
- **Link types**: Ethernet (802.1Q and 802.1ad VLAN tags), Linux cooked capture v1 and v2 (SLL,
  SLL2: `tcpdump -i any`), raw IP (LINKTYPE_RAW, IPV4, IPV6) and BSD loopback. Packets of other
  link types are counted, not read.
- **IP**: IPv4 and IPv6; fragmented datagrams are reassembled (IPv4 fragments, the IPv6 fragment
  header); fragments of a datagram that never completes are counted. Only UDP is read; every
  other protocol is counted by its name.
- **Which datagrams**: every UDP datagram whose payload is a whole sequence of ASTERIX datablocks
  (each a category ≠ 0 and a length ≥ 3, together exactly the payload); other UDP traffic (DNS,
  NTP, …) is counted by destination port. `destinations` keeps only the datagrams sent to the
  given addresses and/or ports (`Destination.parse`: "239.1.1.1:8600", ":8600", "[ff15::1]:8600").
- **Redundant paths**: a datablock whose bytes equal those of one already taken within the last
  `REPEAT_WINDOW_S` seconds of capture time is a copy (the second path, or one packet captured on
  two interfaces): dropped and counted per category, north markers included. Every ASTERIX
  datablock carries a time of day, so two equal datablocks that close together are one message.

A capture cut short (a file copied while the capture was running) ends at the last whole packet
and says so; a file whose headers are not a capture's raises `DecodeError` with the byte offset.

**Why dpkt.** dpkt (BSD licence, pure Python, no dependencies) decodes every layer needed
here — Ethernet with its VLAN tags, SLL, SLL2, loopback, IPv4, IPv6 with its extension headers,
UDP — and pcapng's blocks, and it is imported only when a capture needs it. scapy reads the same
but is some 10× slower per packet and takes a second to import; pyshark needs Wireshark
installed. Three things are done here instead, each for a measured reason
(benchmarks/capture_read.py): the pcap file's 16-byte packet headers are walked in place (dpkt's
reader costs ~12 µs a packet and gives no offsets to say where a capture is cut short); the
commonest frame — IPv4 without options or fragments carrying UDP, in Ethernet II or raw IP — is
read in place by `_plain_udp` (~4 µs, against ~35 µs to build dpkt's objects), every other frame
going through dpkt; and pcapng's blocks are walked by their 8-byte headers and handed to dpkt's
block classes, because dpkt's pcapng reader applies the first interface's link type and time
resolution to every packet.

Each datablock keeps the number of the frame that carried it (1-based, as Wireshark numbers
them), so that the plots of a capture are located by frame (`Plots.row`).
"""

import collections
import dataclasses
import ipaddress
import math
import struct

import numpy as np

from .errors import DecodeError

REPEAT_WINDOW_S = 60.0
# Where `write_capture` sends the datablocks unless told: two redundant multicast paths.
DEFAULT_PATHS = ("239.10.1.1:8600", "239.10.2.1:8600")
# Datagrams larger than this would be fragmented on an Ethernet of MTU 1500 (1500 - 20 - 8).
UDP_PAYLOAD_MAX = 1472
EPOCH_2026 = 1767225600.0  # 2026-01-01T00:00:00Z: the date `write_capture` puts its times of day on
_PCAP_MAGICS = (b"\xd4\xc3\xb2\xa1", b"\xa1\xb2\xc3\xd4", b"\x4d\x3c\xb2\xa1", b"\xa1\xb2\x3c\x4d")
_PCAPNG_MAGIC = b"\x0a\x0d\x0d\x0a"
# Link types (tcpdump.org/linktypes.html) read, by name.
_LINK_NAMES = {
    0: "BSD loopback",
    1: "Ethernet",
    12: "raw IP",
    14: "raw IP",
    101: "raw IP",
    108: "BSD loopback",
    113: "Linux cooked (SLL)",
    228: "raw IPv4",
    229: "raw IPv6",
    276: "Linux cooked (SLL2)",
}
_PROTOCOLS = {1: "ICMP", 2: "IGMP", 6: "TCP", 17: "UDP", 58: "ICMPv6", 89: "OSPF", 103: "PIM", 112: "VRRP"}
_ETHER_TYPES = {0x0806: "ARP", 0x88CC: "LLDP", 0x8035: "RARP", 0x8863: "PPPoE", 0x8864: "PPPoE"}


def capture_format(head: bytes) -> str | None:
    """ "pcap", "pcapng", or None: what a file starting with `head` is, by its magic number."""
    if head[:4] in _PCAP_MAGICS:
        return "pcap"
    if head[:4] == _PCAPNG_MAGIC:
        return "pcapng"
    return None


@dataclasses.dataclass(frozen=True)
class Destination:
    """Datagrams sent to `address` (any when None) and `port` (any when None)."""

    address: ipaddress.IPv4Address | ipaddress.IPv6Address | None = None
    port: int | None = None

    @classmethod
    def parse(cls, text: str) -> "Destination":
        """From "ADDRESS:PORT", "ADDRESS", ":PORT", "[IPv6]:PORT" or a bare IPv6 address."""
        text = text.strip()
        host, port = text, None
        if text.startswith("["):
            host, sep, rest = text[1:].partition("]")
            if not sep or (rest and not rest.startswith(":")):
                raise ValueError(f"{text!r}: an IPv6 destination with a port is written [ADDRESS]:PORT")
            port = rest[1:] or None
        elif text.count(":") == 1:
            host, port = text.split(":")
        try:
            address = ipaddress.ip_address(host) if host else None
        except ValueError:
            raise ValueError(
                f"{text!r}: {host!r} is not an IP address (give ADDRESS, ADDRESS:PORT or :PORT)"
            ) from None
        if port is not None:
            if not port.isdigit() or not 0 < int(port) < 65536:
                raise ValueError(f"{text!r}: the port must be an integer in 1..65535, got {port!r}")
            port = int(port)
        if address is None and port is None:
            raise ValueError(f"{text!r}: give an address, a port, or both")
        return cls(address, port)

    def matches(self, address: bytes, port: int) -> bool:
        return (self.port is None or self.port == port) and (
            self.address is None or self.address.packed == address
        )

    def __str__(self) -> str:
        host = "" if self.address is None else str(self.address)
        if self.address is not None and self.address.version == 6 and self.port is not None:
            host = f"[{host}]"
        return host + ("" if self.port is None else f":{self.port}")


def _endpoint(address: bytes, port: int) -> str:
    return str(Destination(ipaddress.ip_address(address), port))


@dataclasses.dataclass(frozen=True)
class Capture:
    """What a capture held and what was taken from it.

    - `format`: "pcap" or "pcapng"; `links`: {link type's name: packets}; `packets`: all packets.
    - `destinations`: {"address:port": UDP datagrams of ASTERIX taken}.
    - `datablocks`: datablocks taken; `repeated`: {category: datablocks dropped as copies of one
      taken within `REPEAT_WINDOW_S` (a redundant path)}.
    - `reassembled`: datagrams reassembled from IP fragments.
    - `skipped`: {why: packets (or datagrams) not read}, e.g. "TCP", "ARP", "UDP to port 53 (not
      ASTERIX)", "ASTERIX to 239.1.1.1:8600, not asked for", "IP fragments never completed".
    - `cut_short`: the byte offset where a truncated capture ends, else None; `unread`: the
      bytes after it.
    """

    format: str
    packets: int
    links: dict
    destinations: dict
    datablocks: int
    repeated: dict
    reassembled: int
    skipped: dict
    cut_short: int | None = None
    unread: int = 0

    def summary(self) -> str:
        links = ", ".join(f"{name} ×{n:,}" for name, n in self.links.items())
        parts = [f"{self.format} capture, {self.packets:,} packets ({links})"]
        sent = ", ".join(f"{d} ×{n:,}" for d, n in self.destinations.items())
        datagrams = sum(self.destinations.values())
        parts.append(f"{datagrams:,} UDP datagrams of ASTERIX" + (f" ({sent})" if sent else ""))
        if self.reassembled:
            parts.append(f"{self.reassembled:,} reassembled from IP fragments")
        if self.repeated:
            cats = ", ".join(f"CAT{c:03d} ×{n:,}" for c, n in sorted(self.repeated.items()))
            parts.append(
                f"{sum(self.repeated.values()):,} datablocks repeated on a redundant path dropped ({cats})"
            )
        if self.skipped:
            parts.append("skipped: " + ", ".join(f"{why} ×{n:,}" for why, n in self.skipped.items()))
        if self.cut_short is not None:
            parts.append(
                f"the capture is cut short at byte {self.cut_short:,}: its last {self.unread:,} bytes, "
                "part of a packet, are not read"
            )
        return "; ".join(parts)

    def as_dict(self) -> dict:
        return {
            "format": self.format,
            "packets": self.packets,
            "links": dict(self.links),
            "destinations": dict(self.destinations),
            "datablocks": self.datablocks,
            "repeated": {str(c): n for c, n in sorted(self.repeated.items())},
            "reassembled": self.reassembled,
            "skipped": dict(self.skipped),
            "cut_short_at_byte": self.cut_short,
            "unread_bytes": self.unread,
        }


@dataclasses.dataclass(frozen=True)
class Extracted:
    """The datablocks of a capture: `data` (their bytes, in capture order), `starts` (offset of
    each datablock in `data`) and `frames` (the frame that carried it), and the `Capture`."""

    data: bytes
    starts: np.ndarray
    frames: np.ndarray
    capture: Capture

    def frame_of(self, offsets) -> np.ndarray:
        """The frames holding the bytes at `offsets` of `data`."""
        offsets = np.asarray(offsets, np.int64)
        if not self.starts.size:
            return np.zeros(offsets.shape, np.int64)
        return self.frames[np.clip(np.searchsorted(self.starts, offsets, "right") - 1, 0, None)]


# A packet longer than this is a corrupt length field, not a capture cut short (the largest
# snap length tcpdump and Wireshark write is 262,144 bytes).
MAX_PACKET = 1 << 18


def _cut_short(tally, pos: int, size: int) -> None:
    tally.cut_short = pos
    tally.unread = size - pos


def _pcap_packets(buf: bytes, tally):
    """(frame, time s, link type, bytes, their offset in the file) of each packet of a pcap
    file: a 24-byte header (magic, version, snap length, link type), then per packet a 16-byte
    header (seconds, micro- or nanoseconds, captured and original length) and its captured
    bytes. A capture cut short ends at its last whole packet (`tally.cut_short`); a length no
    packet can have is a `DecodeError`."""
    if len(buf) < 24:
        raise DecodeError(0, f"a pcap file header is 24 bytes, the file has {len(buf)}")
    order = "<" if buf[:4] in (_PCAP_MAGICS[0], _PCAP_MAGICS[2]) else ">"
    divisor = 1e9 if buf[:4] in (_PCAP_MAGICS[2], _PCAP_MAGICS[3]) else 1e6
    major, _, _, _, snaplen, link = struct.unpack_from(order + "HHiIII", buf, 4)
    if major != 2:
        raise DecodeError(4, f"pcap version {major}, not 2")
    link &= 0xFFFF  # the upper bits carry the FCS length
    header = struct.Struct(order + "IIII").unpack_from
    pos, frame, size = 24, 0, len(buf)
    while pos < size:
        if pos + 16 > size:
            return _cut_short(tally, pos, size)
        sec, frac, caplen, length = header(buf, pos)
        if caplen > max(MAX_PACKET, snaplen) or caplen > max(length, 1) or frac >= divisor:
            raise DecodeError(
                pos,
                f"packet {frame + 1}: a header of captured length {caplen:,}, original length {length:,}, "
                f"fraction of a second {frac:,}, is not a pcap packet's (a corrupt file?)",
            )
        if pos + 16 + caplen > size:
            return _cut_short(tally, pos, size)
        frame += 1
        yield frame, sec + frac / divisor, link, buf[pos + 16 : pos + 16 + caplen], pos + 16
        pos += 16 + caplen


def _pcapng_packets(buf: bytes, tally):
    """`_pcap_packets` of a pcapng file: its blocks walked here, each decoded by dpkt's block
    classes (every interface keeps its own link type and time resolution)."""
    import dpkt

    if len(buf) < 28:
        raise DecodeError(0, f"a pcapng section header is at least 28 bytes, the file has {len(buf)}")
    pos, frame, size = 0, 0, len(buf)
    section = _PcapngSection()
    while pos < size:
        if size - pos < 12:
            return _cut_short(tally, pos, size)
        kind, length = section.block_header(buf, pos)
        if pos + length > size:
            return _cut_short(tally, pos, size)
        read = _PCAPNG_BLOCKS.get(kind)
        try:
            packet = None if read is None else read[1](section, buf, pos, length, kind)
        except (dpkt.Error, IndexError, struct.error, ValueError, OverflowError) as e:
            if isinstance(e, DecodeError):
                raise
            raise DecodeError(
                pos, f"pcapng {read[0]} block that cannot be decoded ({type(e).__name__}: {e})"
            ) from None
        if packet is not None:
            frame += 1
            yield frame, *packet
        pos += length


class _PcapngSection:
    """The state of a pcapng file's current section while its blocks are read: its byte order,
    and its interfaces (link type, time stamps' divisor to seconds, their offset s)."""

    def __init__(self):
        self.little, self.interfaces = True, []

    def block_header(self, buf: bytes, pos: int) -> tuple[int, int]:
        """(type, length) of the block at `pos`; a section header sets the byte order and
        forgets the interfaces. `DecodeError` for a length no block can have."""
        if buf[pos : pos + 4] == _PCAPNG_MAGIC:
            bom = buf[pos + 8 : pos + 12]
            if bom not in (b"\x4d\x3c\x2b\x1a", b"\x1a\x2b\x3c\x4d"):
                raise DecodeError(pos, "pcapng section header with an unknown byte-order magic")
            self.little, self.interfaces = bom == b"\x4d\x3c\x2b\x1a", []
        kind, length = struct.unpack_from("<II" if self.little else ">II", buf, pos)
        if length < 12 or length % 4 or length > MAX_PACKET + 64 * 1024:
            raise DecodeError(
                pos,
                f"pcapng block of type {kind:#x} with length {length:,} (not a multiple of 4 in 12..{MAX_PACKET + 65536:,})",
            )
        return kind, length

    def interface(self, buf: bytes, pos: int, length: int, kind: int) -> None:
        """An interface description block: its link type, time resolution and offset."""
        from dpkt import pcapng

        block = buf[pos : pos + length]
        idb = (pcapng.InterfaceDescriptionBlockLE if self.little else pcapng.InterfaceDescriptionBlock)(block)
        divisor, offset = 1e6, 0
        for opt in idb.opts:
            if opt.code == pcapng.PCAPNG_OPT_IF_TSRESOL:
                value = opt.data[0]
                divisor = float((2 if value & 0x80 else 10) ** (value & 0x7F))
            elif opt.code == pcapng.PCAPNG_OPT_IF_TSOFFSET:
                offset = struct.unpack("<q" if self.little else ">q", opt.data[:8])[0]
        self.interfaces.append((idb.linktype, divisor, offset))

    def packet(self, buf: bytes, pos: int, length: int, kind: int) -> tuple:
        """An (obsolete, type 2) packet block or an enhanced packet block (type 6): (time s,
        link type, bytes, their offset in the file)."""
        from dpkt import pcapng

        cls = {
            (6, True): pcapng.EnhancedPacketBlockLE,
            (6, False): pcapng.EnhancedPacketBlock,
            (2, True): pcapng.PacketBlockLE,
            (2, False): pcapng.PacketBlock,
        }[kind, self.little]
        packet = cls(buf[pos : pos + length])
        iface = packet.iface_id if kind == 6 else packet.iface_id & 0xFFFF
        if iface >= len(self.interfaces):
            raise DecodeError(
                pos, f"pcapng packet of interface {iface}, but {len(self.interfaces)} are described"
            )
        link, divisor, offset = self.interfaces[iface]
        t = offset + ((packet.ts_high << 32) | packet.ts_low) / divisor
        return t, link, packet.pkt_data, pos + 28

    def simple_packet(self, buf: bytes, pos: int, length: int, kind: int) -> tuple:
        """A simple packet block: interface 0, no time stamp (None)."""
        if not self.interfaces:
            raise DecodeError(pos, "pcapng simple packet block before any interface is described")
        (original,) = struct.unpack_from("<I" if self.little else ">I", buf, pos + 8)
        return None, self.interfaces[0][0], buf[pos + 12 : pos + 12 + min(original, length - 16)], pos + 12


# The pcapng blocks read, by type: (name, reader); the others are skipped.
_PCAPNG_BLOCKS = {
    1: ("interface description", _PcapngSection.interface),
    2: ("packet", _PcapngSection.packet),
    6: ("enhanced packet", _PcapngSection.packet),
    3: ("simple packet", _PcapngSection.simple_packet),
}


class _Reassembly:
    """IP fragments gathered by datagram until each is whole."""

    def __init__(self):
        self.pending: dict = {}
        self.done = 0

    def add(self, key, offset: int, more: bool, data: bytes):
        """The whole payload once every fragment of `key` is in, else None."""
        pieces, last = self.pending.setdefault(key, ({}, [None]))
        pieces[offset] = data
        if not more:
            last[0] = offset + len(data)
        if last[0] is None:
            return None
        out, at = [], 0
        for start in sorted(pieces):
            if start > at:
                return None
            out.append(pieces[start][at - start :])
            at = max(at, start + len(pieces[start]))
        if at < last[0]:
            return None
        del self.pending[key]
        self.done += 1
        return b"".join(out)[: last[0]]

    def left(self) -> int:
        return sum(len(pieces) for pieces, _ in self.pending.values())


def _network(link: int, data: bytes):
    """The IP packet (a dpkt IP or IP6) of a frame, or the name of what it is instead."""
    import dpkt

    try:
        if link == 1:
            frame = dpkt.ethernet.Ethernet(data)
        elif link == 113:
            frame = dpkt.sll.SLL(data)
        elif link == 276:
            frame = dpkt.sll2.SLL2(data)
        elif link in (0, 108):
            frame = dpkt.loopback.Loopback(data)
        elif link in (12, 14, 101, 228, 229):
            version = data[0] >> 4 if data else 0
            if version not in (4, 6):
                return "raw packets that are not IP"
            return (dpkt.ip.IP if version == 4 else dpkt.ip6.IP6)(data)
        else:
            return None
    except (dpkt.Error, struct.error, IndexError):
        return "frames too short for their headers"
    ip = frame.data
    if isinstance(ip, (dpkt.ip.IP, dpkt.ip6.IP6)):
        return ip
    ether = getattr(frame, "type", getattr(frame, "ethtype", None))
    return _ETHER_TYPES.get(ether, f"EtherType {ether:#06x}" if isinstance(ether, int) else "not IP")


_IPV4_AT = {1: 14, 12: 0, 14: 0, 101: 0, 228: 0}  # where an IPv4 header starts, by link type


def _plain_udp(link: int, data: bytes):
    """(destination address, port, payload, its offset in the frame) of the commonest frame — IPv4 without options or
    fragments carrying UDP, in Ethernet II without VLAN tags or in raw IP — read in place; None
    for any other frame (which `_network` and `_udp` then decode with dpkt). About ten times
    faster per packet than decoding it into dpkt's objects."""
    at = _IPV4_AT.get(link)
    if at is None or len(data) < at + 28 or data[at] != 0x45 or data[at + 9] != 17:
        return None
    if at and data[12:14] != b"\x08\x00":
        return None
    total, flags = data[at + 2] << 8 | data[at + 3], data[at + 6] << 8 | data[at + 7]
    ulen = data[at + 24] << 8 | data[at + 25]
    if flags & 0x3FFF or not 8 <= ulen <= total - 20 or len(data) < at + 20 + ulen:
        return None
    return (
        data[at + 16 : at + 20],
        data[at + 22] << 8 | data[at + 23],
        data[at + 28 : at + 20 + ulen],
        at + 28,
    )


def _fragment(ip):
    """(datagram key, offset in bytes, whether more fragments follow) of an IP packet that is a
    fragment (IPv4 MF or offset, or an IPv6 fragment header), else None."""
    import dpkt

    if isinstance(ip, dpkt.ip.IP):
        if ip.mf or ip.offset:
            return (4, ip.src, ip.dst, ip.id, ip.p), ip.offset * 8, bool(ip.mf)  # 8-octet units
        return None
    if (header := ip.extension_hdrs.get(44)) is not None:
        return (6, ip.src, ip.dst, header.id), header.frag_off * 8, bool(header.m_flag)
    return None


def _udp(ip, reassembly: _Reassembly):
    """(destination address, port, payload, -1 when reassembled from fragments else None) of an
    IP packet's UDP datagram; a string saying what it is instead; None while a fragmented
    datagram is incomplete."""
    import dpkt

    fragment = _fragment(ip)
    udp = ip.data
    if fragment is not None:
        whole = reassembly.add(*fragment, ip.data if isinstance(ip.data, bytes) else bytes(ip.data))
        if whole is None:
            return None
        if ip.p == 17:
            try:
                udp = dpkt.udp.UDP(whole)
            except dpkt.Error:
                return "UDP headers cut short"
    if ip.p != 17:
        return _PROTOCOLS.get(ip.p, f"IP protocol {ip.p}")
    if not isinstance(udp, dpkt.udp.UDP):
        return "UDP headers cut short"
    if udp.ulen < 8 or len(udp.data) < udp.ulen - 8:
        return "UDP datagrams cut short by the capture's snap length"
    return ip.dst, udp.dport, bytes(udp.data[: udp.ulen - 8]), None if fragment is None else -1


def _datablocks(payload: bytes) -> list | None:
    """The (start, end) of each datablock when `payload` is exactly a sequence of them, else None."""
    out, pos = [], 0
    while pos < len(payload):
        if len(payload) - pos < 3 or payload[pos] == 0:
            return None
        length = payload[pos + 1] << 8 | payload[pos + 2]
        if length < 3 or pos + length > len(payload):
            return None
        out.append((pos, pos + length))
        pos += length
    return out or None


def _located(data: bytes, payload: bytes, port: int) -> int:
    """Where a whole (unfragmented) datagram's payload lies in its frame: after a UDP header of
    its port and length; -1 if not found."""
    at = data.find(payload, 8)
    while at >= 0:
        header = data[at - 8 : at]
        if header[2] << 8 | header[3] == port and header[4] << 8 | header[5] == len(payload) + 8:
            return at
        at = data.find(payload, at + 1)
    return -1


@dataclasses.dataclass
class _Tally:
    """What a walk over a capture's packets counted."""

    format: str
    packets: int = 0
    links: collections.Counter = dataclasses.field(default_factory=collections.Counter)
    skipped: collections.Counter = dataclasses.field(default_factory=collections.Counter)
    reassembly: _Reassembly = dataclasses.field(default_factory=_Reassembly)
    cut_short: int | None = None
    unread: int = 0

    def counted(self) -> dict:
        """What was skipped, with the fragments of datagrams that never completed."""
        left = self.reassembly.left()
        return dict(self.skipped) | ({"IP fragments never completed": left} if left else {})


def _datagrams(buf: bytes, destinations: tuple, tally: _Tally):
    """(frame, time s or None, address, port, payload, its datablocks' (start, end), the
    payload's offset in the file or -1 where it is not in one piece) of every UDP datagram of
    ASTERIX datablocks sent to `destinations`; what is not one is counted in `tally`."""
    skipped = tally.skipped
    for frame, t, link, data, at in (_pcap_packets if tally.format == "pcap" else _pcapng_packets)(
        buf, tally
    ):
        tally.packets += 1
        name = _LINK_NAMES.get(link)
        if name is None:
            tally.links[f"link type {link}"] += 1
            skipped[f"link type {link} (not read)"] += 1
            continue
        tally.links[name] += 1
        got = _plain_udp(link, data)
        if got is None:
            ip = _network(link, data)
            if isinstance(ip, str):
                skipped[ip] += 1
                continue
            got = _udp(ip, tally.reassembly)
            if got is None:
                continue
            if isinstance(got, str):
                skipped[got] += 1
                continue
        address, port, payload, inside = got
        blocks = _datablocks(payload)
        if blocks is None:
            skipped[f"UDP to port {port} (not ASTERIX)"] += 1
            continue
        if destinations and not any(d.matches(address, port) for d in destinations):
            skipped[f"ASTERIX to {_endpoint(address, port)}, not asked for"] += 1
            continue
        if inside is None:
            inside = _located(data, payload, port)
        yield frame, t, address, port, payload, blocks, at + inside if inside >= 0 else -1


def _tally_of(buf: bytes) -> _Tally:
    fmt = capture_format(buf)
    if fmt is None:
        raise DecodeError(0, "neither a pcap nor a pcapng file (no magic number)")
    return _Tally(fmt)


def destinations_of(value) -> tuple:
    """`Destination`s from one or several of: a `Destination`, its text (`Destination.parse`),
    or a port number; None or () for every datagram."""
    if value is None:
        return ()
    if isinstance(value, (str, int, Destination)):
        value = (value,)
    out = []
    for item in value:
        if isinstance(item, Destination):
            out.append(item)
        elif isinstance(item, str):
            out.append(Destination.parse(item))
        elif isinstance(item, int) and not isinstance(item, bool) and 0 < item < 65536:
            out.append(Destination(None, int(item)))
        else:
            raise ValueError(
                f"destinations: {item!r} is neither ADDRESS[:PORT] text, a port in 1..65535 nor a Destination"
            )
    return tuple(out)


def extract(buf: bytes, destinations=()) -> Extracted:
    """The ASTERIX datablocks of a pcap or pcapng capture `buf` (see the module's docstring),
    keeping only datagrams sent to `destinations` (`destinations_of`) when any are given."""
    tally = _tally_of(buf)
    sent: collections.Counter = collections.Counter()
    repeated: collections.Counter = collections.Counter()
    seen: dict = {}  # datablock bytes → time taken, pruned to the window as it grows
    prune_at = 1 << 16
    pieces, starts, frames = [], [], []
    size = 0
    t_last = 0.0
    for frame, t, address, port, payload, blocks, _ in _datagrams(buf, destinations_of(destinations), tally):
        sent[address, port] += 1
        t = t_last if t is None else t
        t_last = t
        if len(seen) > prune_at:
            seen = {block: when for block, when in seen.items() if when >= t - REPEAT_WINDOW_S}
            prune_at = max(1 << 16, 2 * len(seen))
        for start, end in blocks:
            block = payload[start:end]
            if t - seen.get(block, -math.inf) <= REPEAT_WINDOW_S:
                repeated[block[0]] += 1
                continue
            seen[block] = t
            pieces.append(block)
            starts.append(size)
            frames.append(frame)
            size += end - start
    capture = Capture(
        tally.format,
        tally.packets,
        dict(tally.links),
        {_endpoint(address, port): n for (address, port), n in sent.items()},
        len(pieces),
        dict(repeated),
        tally.reassembly.done,
        tally.counted(),
        tally.cut_short,
        tally.unread,
    )
    return Extracted(b"".join(pieces), np.array(starts, np.int64), np.array(frames, np.int64), capture)


def _fold(total: int) -> int:
    """A sum folded into 16 bits with end-around carry (ones'-complement addition)."""
    while total >> 16:
        total = (total & 0xFFFF) + (total >> 16)
    return total


def _ones_sum(data: bytes) -> int:
    """The ones'-complement sum of `data` as big-endian 16-bit words (zero-padded)."""
    return _fold(int(np.frombuffer(data + b"\0" * (len(data) % 2), ">u2").sum(dtype=np.int64)))


def _patched_checksum(checksum: int, old: bytes, new: bytes) -> int:
    """A UDP checksum after `old` payload bytes became `new` (RFC 1624: HC' = ~(~HC + ~m + m'));
    0 (no checksum, IPv4) stays 0."""
    if checksum == 0:
        return 0
    total = _fold((~checksum & 0xFFFF) + (~_ones_sum(old) & 0xFFFF) + _ones_sum(new))
    return (~total & 0xFFFF) or 0xFFFF


def patch_capture(buf: bytes, fix) -> tuple[bytes, dict]:
    """The capture `buf` with the payload of every UDP datagram of ASTERIX replaced by
    `fix(payloads)` — `fix` takes the payloads joined and returns bytes of the same length — and
    each UDP checksum updated; every other byte kept. A `DecodeError` of `fix` is re-raised
    naming the frame. Returns (the new capture, {"datagrams": patched, "fragmented": datagrams
    reassembled from IP fragments, left as they were, "cut_short_at_byte": where a capture cut
    short ends, or None}).
    """
    tally = _tally_of(buf)
    located, frames, fragmented = [], [], 0
    for frame, *_, payload, _, at in _datagrams(buf, (), tally):
        if at < 0:
            fragmented += 1
        else:
            located.append((at, payload))
            frames.append(frame)
    joined = b"".join(p for _, p in located)
    try:
        fixed = fix(joined)
    except DecodeError as e:
        starts = np.cumsum([0] + [len(p) for _, p in located[:-1]])
        frame = frames[int(np.searchsorted(starts, e.offset, "right")) - 1]
        raise DecodeError(located[frames.index(frame)][0], f"frame {frame}: {e.message}") from None
    if len(fixed) != len(joined):
        raise ValueError("patch_capture: the fixed payloads must keep their length")
    out = bytearray(buf)
    pos = 0
    for at, payload in located:
        new = fixed[pos : pos + len(payload)]
        pos += len(payload)
        if new == payload:
            continue
        out[at : at + len(new)] = new
        checksum = out[at - 2] << 8 | out[at - 1]
        out[at - 2 : at] = _patched_checksum(checksum, payload, new).to_bytes(2, "big")
    return bytes(out), {
        "datagrams": len(located),
        "fragmented": fragmented,
        "cut_short_at_byte": tally.cut_short,
    }


def write_capture(
    path,
    data: bytes,
    starts,
    times,
    paths=DEFAULT_PATHS,
    *,
    source: str = "10.0.0.1",
    epoch: float = EPOCH_2026,
) -> np.ndarray:
    """Write ASTERIX datablocks (`data`, each starting at `starts`, sent at `times`, s of the day)
    as a pcap capture of Ethernet frames: each datablock one UDP datagram (from 10.0.0.1, or fd00::1), sent on
    every one of `paths` (destinations "ADDRESS:PORT", IPv4 or IPv6, the first path first), time
    stamped `epoch + time`. Returns the frame (1-based) of each datablock on the first path.

    Raises `ValueError` for a path without an address and a port, and for a datablock longer than
    65,507 bytes (what one UDP datagram carries); datablocks are written whole, unfragmented.
    """
    import dpkt

    paths = destinations_of(paths)
    if not paths or any(p.address is None or p.port is None for p in paths):
        raise ValueError(
            f"paths: each needs an address and a port, got {', '.join(map(str, paths)) or 'none'}"
        )
    src = {4: ipaddress.IPv4Address("10.0.0.1"), 6: ipaddress.IPv6Address("fd00::1")}
    starts = np.asarray(starts, np.int64)
    ends = np.r_[starts[1:], len(data)]
    with open(path, "wb") as f:
        writer = dpkt.pcap.Writer(f, snaplen=65535, linktype=dpkt.pcap.DLT_EN10MB)
        for start, end, t in zip(starts, ends, np.asarray(times, np.float64)):
            block = data[start:end]
            if len(block) > 65507:
                raise ValueError(f"a datablock of {len(block)} bytes, more than one UDP datagram carries")
            for p in paths:
                udp = dpkt.udp.UDP(sport=50000, dport=p.port, ulen=8 + len(block), data=block)
                if p.address.version == 4:
                    ip = dpkt.ip.IP(src=src[4].packed, dst=p.address.packed, p=17, ttl=16, data=udp)
                    mac = b"\x01\x00\x5e" + (int(p.address) & 0x7FFFFF).to_bytes(3, "big")
                    kind = dpkt.ethernet.ETH_TYPE_IP
                else:
                    ip = dpkt.ip6.IP6(
                        src=src[6].packed, dst=p.address.packed, nxt=17, hlim=16, plen=len(udp), data=udp
                    )
                    mac = b"\x33\x33" + p.address.packed[-4:]
                    kind = dpkt.ethernet.ETH_TYPE_IP6
                frame = dpkt.ethernet.Ethernet(dst=mac, src=b"\x02\x00\x00\x00\x00\x01", type=kind, data=ip)
                writer.writepkt(bytes(frame), ts=epoch + float(t))
    return 1 + len(paths) * np.arange(starts.size)
