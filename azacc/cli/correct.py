"""`azacc correct`: a recording with its radars' biases removed, from a corrections file."""

from pathlib import Path

from .common import CLIError, add_capture_option, claim_output, print_json, staged, udp_destinations


def add_parser(sub) -> None:
    """Add this command's options to the `azacc` parser."""
    p = sub.add_parser(
        "correct",
        help="write a recording with its radars' biases removed (the file of estimate --corrections)",
        description="Write RECORDING (ASTERIX datablocks, or a pcap/pcapng capture) again with every "
        "CAT048 and CAT001 plot of a radar in the corrections file corrected: I048/040 (I001/040) range "
        "and azimuth without the radar's azimuth, range and gain biases, I048/140 (I001/141) without "
        "its time offset. Radars are matched by SAC/SIC; every other byte is kept (in a capture, the "
        "UDP checksums are updated).",
    )
    p.add_argument("recording", metavar="RECORDING", help="ASTERIX recording or packet capture")
    p.add_argument(
        "--corrections",
        required=True,
        metavar="FILE.json",
        help="the biases to remove, as `azacc estimate --corrections` writes them",
    )
    p.add_argument("--out", required=True, metavar="CORRECTED", help="the corrected recording to write")
    add_capture_option(p)
    p.add_argument("--json", action="store_true", help="print the account of what was corrected as JSON")


def run(args) -> int:
    from .._corrections import Corrections
    from ..io.asterix import correct_records
    from ..io.capture import CaptureError, capture_format, patch_capture

    out = claim_output(args.out, "--out")
    destinations = udp_destinations(args)
    corrections = Corrections.read(args.corrections)
    sources = corrections.by_source()
    if not sources:
        raise CLIError(
            f"{args.corrections}: no radar gives its sac and sic; ASTERIX names radars by SAC/SIC "
            "(give the scenario's radars sac and sic, and estimate again)"
        )
    path = Path(args.recording)
    try:
        data = path.read_bytes()
    except IsADirectoryError:
        raise CLIError(f"{path}: is a directory, not a recording") from None
    counts: dict = {}

    def fix(datablocks: bytes) -> bytes:
        fixed, seen = correct_records(datablocks, corrections.biases, sources)
        counts.update(seen)
        return fixed

    capture = capture_format(data[:4])
    try:
        if capture is None:
            if destinations:
                raise CLIError(f"--udp applies to packet captures; {path} is ASTERIX datablocks")
            corrected, account = fix(data), None
        else:
            corrected, account = patch_capture(data, fix, destinations)
    except CaptureError as e:
        raise CLIError(f"{path}, byte {e.offset}: {e.message}") from None
    except ValueError as e:
        where = "" if capture is None else " of its UDP payloads, joined"
        raise CLIError(f"{path}: {e}{where}") from None
    if not counts:
        raise CLIError(f"{path}: no CAT048 record to correct")
    staged(out).write_bytes(corrected)
    radars = []
    for (sac, sic), n in sorted(counts.items()):
        k = sources.get((sac, sic))
        radars.append(
            {
                "sac": sac,
                "sic": sic,
                "radar": None if k is None else corrections.names[k],
                "records": n,
                "corrected": k is not None,
            }
        )
    if args.json:
        print_json({"recording": str(path), "out": str(out), "radars": radars, "capture": account})
        return 0
    print(f"{path.name} → {out}: " + ("ASTERIX datablocks" if capture is None else f"{capture} capture"))
    for r in radars:
        who = f"{r['sac']}/{r['sic']}" + (f" ({r['radar']})" if r["radar"] else "")
        state = "corrected" if r["corrected"] else "left as they were (not in the corrections file)"
        print(f"  {who}: {r['records']:,} plot records {state}")
    if account and account["not_in_place"]:
        print(f"  {account['not_in_place']:,} datagrams reassembled from IP fragments left as they were")
    kinds = ", ".join(corrections.biases) or "none (every bias is 0)"
    print(f"  biases removed: {kinds}")
    return 0
