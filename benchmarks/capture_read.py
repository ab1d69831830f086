"""Reading recordings at scale: ASTERIX datablocks against packet captures of the same datablocks.

    python benchmarks/capture_read.py [--records 1e6] [--repeats 3] [--per-datagram 104] [--adsb]

Writes N CAT048 records (two radars, 1,000 aircraft with addresses and flight levels) as a raw
ASTERIX file and as pcap captures of Ethernet/IPv4/UDP datagrams — one datablock of
`--per-datagram` records per datagram (104 records, 1,459 bytes, fill an Ethernet frame) — on one
path and on two redundant paths,
then times `read_recording` of each (median of the repeats; the capture's time includes dpkt's
import once). `--adsb`: half the records are CAT021 ADS-B reports of the same aircraft (24
octets each, so 61 records fill a datagram). Figures: benchmarks/README.md.
"""

import argparse
import math
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", type=float, default=1e6)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--per-datagram", type=int)
    parser.add_argument("--adsb", action="store_true", help="half the records CAT021 reports")
    args = parser.parse_args(argv)
    width = 24 if args.adsb else 14  # the octets of the longest record written

    from azacc import Plots, Reports
    from azacc.io.asterix import encode_recording, read_recording
    from azacc.io.capture import UDP_PAYLOAD_MAX, write_capture

    total = int(args.records)
    n = total // 2 if args.adsb else total
    rng = np.random.default_rng(0)
    names, sources = ("A", "B"), {(7, 1): "A", (7, 2): "B"}
    plots = Plots(
        time=np.sort(rng.uniform(0, 3600, n)),
        radar=rng.integers(0, 2, n),
        range=rng.uniform(5, 400, n),
        azimuth=rng.uniform(0, 2 * math.pi, n),
        aircraft=rng.integers(0, 1000, n),
        names=names,
        aircraft_ids=tuple(str(i) for i in range(1000)),
        altitude=rng.uniform(3, 12, n),
    )
    most = (UDP_PAYLOAD_MAX - 3) // width
    per_datagram = most if args.per_datagram is None else args.per_datagram
    if not 1 <= per_datagram <= most:
        parser.error(f"--per-datagram: 1 to {most} records fill one Ethernet frame")
    reports = None
    if args.adsb:
        m = total - n
        reports = Reports(
            time=np.sort(rng.uniform(0, 3600, m)),
            aircraft=rng.integers(0, 1000, m),
            aircraft_ids=plots.aircraft_ids,
            position=np.stack([rng.uniform(50, 60, m), rng.uniform(75, 90, m)], -1),
            sigma=np.full(m, 0.0123),
            altitude=rng.uniform(3, 12, m),
        )
    data, _, starts, times = encode_recording(
        plots, sources, block_records=per_datagram, reports=reports, adsb_source=(0, 200)
    )
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        files = {"ASTERIX datablocks": Path(tmp, "raw.ast")}
        files["ASTERIX datablocks"].write_bytes(data)
        files["pcap, one path"] = Path(tmp, "one.pcap")
        write_capture(files["pcap, one path"], data, starts, times, paths=("239.10.1.1:8600",))
        files["pcap, two paths"] = Path(tmp, "two.pcap")
        write_capture(files["pcap, two paths"], data, starts, times)
        for what, path in files.items():
            seconds = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                recording = read_recording(path, names, sources)
                seconds.append(time.perf_counter() - t0)
            assert len(recording.plots) == n, (what, len(recording.plots))
            assert recording.reports is None or len(recording.reports) == total - n
            packets = recording.capture.packets if recording.capture else 0
            rows.append((what, path.stat().st_size / 1e6, packets, statistics.median(seconds)))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2
    what = f"{n:,} CAT048 and {total - n:,} CAT021 records" if args.adsb else f"{n:,} CAT048 records"
    print(f"{what}, {len(starts):,} datablocks; Python {sys.version.split()[0]}")
    print("| file | size, MB | packets | read, s (median) | records/s |")
    print("|------|----------|---------|------------------|-----------|")
    for what, size, packets, s in rows:
        print(f"| {what} | {size:.1f} | {packets:,} | {s:.2f} | {total / s:,.0f} |")
    print(f"peak RSS of the process: {peak:.2f} GiB")


if __name__ == "__main__":
    main()
