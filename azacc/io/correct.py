"""A corrected recording: ASTERIX datablocks, or a pcap/pcapng capture of them, with the radars'
biases of a corrections file removed from their plot records (`azacc correct`)."""

import dataclasses
from pathlib import Path

from .._estimation.corrections import Corrections
from .asterix import correct_records
from .capture import capture_format, patch_capture


@dataclasses.dataclass(frozen=True)
class CorrectedRecording:
    """What `correct_recording` did: the `corrections` applied, `records` {(SAC, SIC): plot
    records} of every radar in the recording (each path's copy counted in a capture), `capture`
    (the capture's format, or None for raw ASTERIX datablocks) and `account` (the capture's:
    `fragmented` datagrams left as they were, `cut_short_at_byte`, …; None without a capture)."""

    corrections: Corrections
    records: dict
    capture: str | None = None
    account: dict | None = None

    def radars(self) -> list[dict]:
        """Per radar of the recording, by SAC/SIC: `sac`, `sic`, `radar` (its name in the
        corrections, or None), `records` and whether they were `corrected`."""
        sources = self.corrections.by_source()
        return [
            {
                "sac": sac,
                "sic": sic,
                "radar": self.corrections.names[sources[sac, sic]] if (sac, sic) in sources else None,
                "records": n,
                "corrected": (sac, sic) in sources,
            }
            for (sac, sic), n in sorted(self.records.items())
        ]

    def as_dict(self, recording, out) -> dict:
        """The account as JSON-ready data.

        **Arguments:**

        - `recording`, `out`: the paths of the recording read and of the corrected one written.

        **Returns:**

        `recording`, `out`, `radars` (`radars()`) and `capture` (the capture's account, or None).
        """
        return {
            "recording": str(recording),
            "out": str(out),
            "radars": self.radars(),
            "capture": self.account,
        }

    def summary(self, recording, out) -> str:
        """The account as text, two-space indented after its first line.

        **Arguments:**

        - `recording`, `out`: the paths of the recording read and of the corrected one written.

        **Returns:**

        The recording's name → `out` and what it holds; a line per radar (its plot records,
        corrected or left as they were); what of a capture was copied as it was; the kinds
        removed.
        """
        what = "ASTERIX datablocks" if self.capture is None else f"{self.capture} capture"
        lines = [f"{Path(recording).name} → {out}: {what}"]
        every = "" if self.capture is None else " (each path's copy counted)"
        for r in self.radars():
            who = f"{r['sac']}/{r['sic']}" + (f" ({r['radar']})" if r["radar"] else "")
            state = "corrected" if r["corrected"] else "left as they were (not in the corrections file)"
            lines.append(f"  {who}: {r['records']:,} plot records{every} {state}")
        account = self.account
        if account and account["fragmented"]:
            lines.append(
                f"  {account['fragmented']:,} datagrams reassembled from IP fragments left as they were"
            )
        if account and account["cut_short_at_byte"] is not None:
            lines.append(
                f"  the capture is cut short at byte {account['cut_short_at_byte']:,}: what follows is copied "
                "as it was"
            )
        lines.append(f"  biases removed: {', '.join(self.corrections.biases) or 'none (every bias is 0)'}")
        return "\n".join(lines)


def correct_recording(data: bytes, corrections: Corrections) -> tuple[bytes, CorrectedRecording]:
    """A recording with its radars' biases removed (`azacc.io.asterix.correct_records`).

    **Arguments:**

    - `data`: the recording, ASTERIX datablocks or a pcap/pcapng capture of them (every path's
      copy corrected, the UDP checksums updated).
    - `corrections`: the biases to remove, its radars matched by SAC/SIC.

    **Returns:**

    (the corrected bytes, a `CorrectedRecording`). Raises `azacc.io.errors.DecodeError` for data
    that is not ASTERIX, and `ValueError` where the recording has no plot record, or none of a
    radar of the corrections.
    """
    sources = corrections.sources()
    records: dict = {}

    def fix(datablocks: bytes) -> bytes:
        fixed, seen = correct_records(datablocks, corrections.biases, sources)
        records.update(seen)
        return fixed

    capture = capture_format(data[:4])
    corrected, account = (fix(data), None) if capture is None else patch_capture(data, fix)
    if not records:
        raise ValueError("no CAT048 or CAT001 plot record to correct")
    if not set(records) & set(sources):
        seen = ", ".join(f"{a}/{b}" for a, b in sorted(records))
        wanted = ", ".join(f"{a}/{b}" for a, b in sorted(sources))
        raise ValueError(
            f"none of the radars of {corrections.path} ({wanted}) is in the recording, whose plots come "
            f"from SAC/SIC {seen}"
        )
    return corrected, CorrectedRecording(corrections, records, capture, account)
