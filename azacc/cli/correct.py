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


def _read_recording(path: Path) -> bytes:
    """The recording's bytes, refused where it is no ASTERIX recording or capture."""
    from ..io.asterix import is_asterix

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
    return data


def run(args) -> int:
    from .._estimation.corrections import Corrections
    from ..io.correct import correct_recording
    from ..io.errors import DecodeError

    out = claim_output(args.out, "--out")
    corrections = Corrections.read(args.corrections)
    corrections.sources()  # a file without SAC/SIC is refused before the recording is read
    path = Path(args.recording)
    data = _read_recording(path)
    try:
        corrected, done = correct_recording(data, corrections)
    except DecodeError as e:
        raise CLIError(f"{path}, byte {e.offset}: {e.message}") from None
    except ValueError as e:
        raise CLIError(f"{path}: {e}") from None
    staged(out).write_bytes(corrected)
    if args.json:
        print_json(done.as_dict(path, out))
    else:
        print(done.summary(path, out))
    return 0
