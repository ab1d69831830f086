"""`azacc correct`: a recording with its radars' biases removed, from a corrections file."""

from pathlib import Path

from .common import CLIError, claim_output, print_json, staged


def add_parser(sub) -> None:
    """Add this command's options to the `azacc` parser."""
    p = sub.add_parser(
        "correct",
        help="write a recording with its radars' biases removed (the file of estimate --corrections)",
        description="Write RECORDING (ASTERIX datablocks, or a pcap/pcapng capture) again with every "
        "CAT048 and CAT001 plot of a radar in the corrections file corrected: I048/040 (I001/040) range "
        "and azimuth without the radar's azimuth, range and gain biases, I048/140 (I001/141) without "
        "its time offset. Radars are matched by SAC/SIC; every other byte is kept (in a capture, every "
        "path's copy is corrected and the UDP checksums are updated).",
    )
    p.add_argument("recording", metavar="RECORDING", help="ASTERIX recording or packet capture")
    p.add_argument(
        "--corrections",
        required=True,
        metavar="FILE.json",
        help="the biases to remove, as `azacc estimate --corrections` writes them",
    )
    p.add_argument("--out", required=True, metavar="CORRECTED", help="the corrected recording to write")
    p.add_argument("--json", action="store_true", help="print the account of what was corrected as JSON")


def run(args) -> int:
    from .._estimation.corrections import Corrections
    from ..io.asterix import correct_records, is_asterix
    from ..io.capture import capture_format, patch_capture
    from ..io.errors import DecodeError

    out = claim_output(args.out, "--out")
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
    if not data:
        raise CLIError(f"{path}: empty file, no ASTERIX datablocks to correct")
    if not is_asterix(data[:4096], path.suffix):
        raise CLIError(
            f"{path}: a text (CSV) plot file; `azacc correct` takes ASTERIX recordings and packet captures"
        )
    counts: dict = {}

    def fix(datablocks: bytes) -> bytes:
        fixed, seen = correct_records(datablocks, corrections.biases, sources)
        counts.update(seen)
        return fixed

    capture = capture_format(data[:4])
    try:
        corrected, account = (fix(data), None) if capture is None else patch_capture(data, fix)
    except DecodeError as e:
        raise CLIError(f"{path}, byte {e.offset}: {e.message}") from None
    if not counts:
        raise CLIError(f"{path}: no CAT048 or CAT001 plot record to correct")
    if not set(counts) & set(sources):
        seen = ", ".join(f"{a}/{b}" for a, b in sorted(counts))
        wanted = ", ".join(f"{a}/{b}" for a, b in sorted(sources))
        raise CLIError(
            f"{path}: none of the radars of {args.corrections} ({wanted}) is in the recording, whose "
            f"plots come from SAC/SIC {seen}"
        )
    staged(out).write_bytes(corrected)
    radars = [
        {
            "sac": sac,
            "sic": sic,
            "radar": corrections.names[sources[sac, sic]] if (sac, sic) in sources else None,
            "records": n,
            "corrected": (sac, sic) in sources,
        }
        for (sac, sic), n in sorted(counts.items())
    ]
    if args.json:
        print_json({"recording": str(path), "out": str(out), "radars": radars, "capture": account})
        return 0
    print(f"{path.name} → {out}: " + ("ASTERIX datablocks" if capture is None else f"{capture} capture"))
    every = "" if capture is None else " (each path's copy counted)"
    for r in radars:
        who = f"{r['sac']}/{r['sic']}" + (f" ({r['radar']})" if r["radar"] else "")
        state = "corrected" if r["corrected"] else "left as they were (not in the corrections file)"
        print(f"  {who}: {r['records']:,} plot records{every} {state}")
    if account and account["fragmented"]:
        print(f"  {account['fragmented']:,} datagrams reassembled from IP fragments left as they were")
    if account and account["cut_short_at_byte"] is not None:
        print(
            f"  the capture is cut short at byte {account['cut_short_at_byte']:,}: what follows is copied as it was"
        )
    kinds = ", ".join(corrections.biases) or "none (every bias is 0)"
    print(f"  biases removed: {kinds}")
    return 0
