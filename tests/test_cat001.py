"""Legacy radars: CAT001 plots and tracks with CAT002 north markers, read as radar plots.

The encoder below packs records with `struct` from the specification (EUROCONTROL ASTERIX Part 2a,
CAT001 edition 1.2; Part 2b, CAT002 edition 1.0): the plot UAP (FRN 1 I001/010, 2 /020, 3 /040
RHO 1/128 NM and THETA 360°/2¹⁶, 4 /070, 5 /090 1/4 FL, 6 /130 FX, 7 /141 truncated time 1/128 s
modulo 512 s) and the track UAP (1 /010, 2 /020 with TYP = 1, 3 /161, 4 /040, 5 /042, 6 /200,
7 /070, 8 /090, 9 /141, 10 /130, 13 /170), and CAT002 north markers (I002/010, /000 = 1, /030,
/041). It shares nothing with the decoder; libasterix checks both directions.
"""

import math
import struct

import numpy as np
import pytest

from azacc.io.asterix import FL_KM, NM_KM, read_recording

from .test_asterix import NAMES, SOURCES, datablock, fspec, record048

RHO_LSB_NM = 1 / 128


def plot001(
    sac, sic, tod_s, rho_nm, theta_deg, *, mode_a=None, fl=None, characteristics=b"\x0b\x06"
) -> bytes:
    """A CAT001 plot: /010, /020 (TYP 0), /040, /070, /090, /130 (two FX octets), /141."""
    items = {1: struct.pack(">BB", sac, sic), 2: b"\x20"}
    if rho_nm is not None:
        items[3] = struct.pack(">HH", round(rho_nm * 128), round(theta_deg / 360 * 65536) % 65536)
    if mode_a is not None:
        items[4] = struct.pack(">H", int(mode_a, 8))
    if fl is not None:
        items[5] = struct.pack(">H", round(fl * 4) & 0x3FFF)
    items[6] = characteristics
    if tod_s is not None:
        items[7] = struct.pack(">H", round(tod_s * 128) % 65536)
    return fspec(items) + b"".join(items[k] for k in sorted(items))


def track001(sac, sic, tod_s, rho_nm, theta_deg, track: int, *, fl=None) -> bytes:
    """A CAT001 track: /010, /020 (TYP 1), /161, /040, /042, /200, /090, /141, /130 after the
    time (an FX item of two octets), /170 (FX)."""
    items = {
        1: struct.pack(">BB", sac, sic),
        2: b"\xa0",
        3: struct.pack(">H", track),
        4: struct.pack(">HH", round(rho_nm * 128), round(theta_deg / 360 * 65536) % 65536),
        5: struct.pack(">hh", 64, -128),
        6: struct.pack(">HH", 1638, 1820),
        9: struct.pack(">H", round(tod_s * 128) % 65536),
        10: b"\x0b\x06",
        13: b"\x01\x00",
    }
    if fl is not None:
        items[8] = struct.pack(">H", round(fl * 4) & 0x3FFF)
    return fspec(items) + b"".join(items[k] for k in sorted(items))


def marker002(sac, sic, tod_s, period_s=None) -> bytes:
    """A CAT002 north marker: /010, /000 = 1, /030 (full time of day), /041."""
    items = {1: struct.pack(">BB", sac, sic), 2: b"\x01", 4: round(tod_s * 128).to_bytes(3, "big")}
    if period_s is not None:
        items[5] = struct.pack(">H", round(period_s * 128))
    return fspec(items) + b"".join(items[k] for k in sorted(items))


def legacy_recording(rng, start_s=1000.0, span_s=1100.0):
    """Radar A (7/1) on CAT001 (plots by Mode 3/A, tracks by number) with CAT002 markers every
    4 s, radar B (7/2) on CAT048: ((time, radar, ρ km, θ rad, aircraft id, FL) truth, bytes,
    the number of north markers)."""
    blocks, truth, markers = [], [], 0
    t_marker = start_s
    t = start_s + 0.3
    while t < start_s + span_s:
        while t_marker <= t:
            blocks.append(datablock(2, [marker002(7, 1, t_marker, 4.0)]))
            markers += 1
            t_marker += 4.0
        rho, theta, fl = rng.uniform(5, 250), rng.uniform(0, 360), rng.uniform(50, 400)
        code = int(rng.integers(2))
        if code == 0:
            blocks.append(datablock(1, [plot001(7, 1, t, rho, theta, mode_a="4321", fl=fl)]))
            who = "A4321"
        else:
            blocks.append(datablock(1, [track001(7, 1, t, rho, theta, 77, fl=fl)]))
            who = "A/track 77"
        truth.append((t, "A", rho * NM_KM, math.radians(theta), who, fl))
        blocks.append(datablock(48, [record048(7, 2, t + 0.1, rho, theta, address=0xABCDEF, fl=fl)]))
        truth.append((t + 0.1, "B", rho * NM_KM, math.radians(theta), "ABCDEF", fl))
        t += rng.uniform(2.0, 9.0)
    return truth, b"".join(blocks), markers


def test_cat001_plots_and_tracks_with_cat002_times(tmp_path):
    """Truncated times completed across several 512 s wraps, both UAPs (the track's I001/130
    after its time), flight levels, identities; CAT048 plots of another radar beside them."""
    truth, data, markers = legacy_recording(np.random.default_rng(4))
    path = tmp_path / "legacy.ast"
    path.write_bytes(data)
    recording = read_recording(path, NAMES, SOURCES)
    plots = recording.plots
    assert len(plots) == len(truth) and recording.cat001_records == len(truth) // 2
    order = np.argsort([t[0] for t in truth], kind="stable")
    truth = [truth[i] for i in order]
    got = np.argsort(plots.time, kind="stable")
    np.testing.assert_allclose(plots.time[got], [t[0] for t in truth], atol=0.5 / 128 + 1e-9)
    assert [plots.names[k] for k in plots.radar[got]] == [t[1] for t in truth]
    lsb = np.where(plots.radar[got] == 0, RHO_LSB_NM, 1 / 256) * NM_KM
    assert np.all(np.abs(plots.range[got] - [t[2] for t in truth]) <= lsb / 2 + 1e-9)
    dtheta = (plots.azimuth[got] - [t[3] for t in truth] + math.pi) % (2 * math.pi) - math.pi
    assert np.max(np.abs(dtheta)) <= math.pi / 65536 + 1e-12
    assert [plots.aircraft_ids[a] for a in plots.aircraft[got]] == [t[4] for t in truth]
    np.testing.assert_allclose(plots.altitude[got] / FL_KM, [t[5] for t in truth], atol=0.125 + 1e-9)
    assert markers > 200 and recording.north_markers == {"A": markers}
    assert recording.scan_periods == {"A": 4.0}
    assert "CAT001 records" in recording.summary()


def test_a_cat001_plot_before_any_marker_takes_the_first_after_and_one_without_is_counted(tmp_path):
    blocks = [
        datablock(1, [plot001(7, 1, 511.5, 30, 10, mode_a="1000")]),  # before the marker, 511.5 s
        datablock(2, [marker002(7, 1, 512.25)]),  # the next 512 s period has begun
        datablock(1, [plot001(7, 1, 512.5, 30, 10, mode_a="1000")]),  # truncated to 0.5 s
        datablock(1, [plot001(7, 2, 3.0, 30, 10, mode_a="1000")]),  # radar B: no CAT002 at all
        datablock(48, [record048(7, 2, 600.0, 40, 20, address=1)]),
    ]
    path = tmp_path / "edge.ast"
    path.write_bytes(b"".join(blocks))
    recording = read_recording(path, NAMES, SOURCES)
    a = recording.plots.radar == 0
    np.testing.assert_allclose(np.sort(recording.plots.time[a]), [511.5, 512.5])
    offset_b = sum(len(x) for x in blocks[:3]) + 3
    assert recording.incomplete == {"time of day (no CAT002 of its radar)": (offset_b,)}
    assert len(recording.plots) == 3


def test_bad_cat001_records_are_named(tmp_path):
    from azacc import PlotFileError

    no_position = plot001(7, 1, 10.0, None, None, mode_a="1000")
    path = tmp_path / "bad.ast"
    path.write_bytes(datablock(2, [marker002(7, 1, 9.0)]) + datablock(1, [no_position]))
    with pytest.raises(
        PlotFileError, match=r"no CAT048 or CAT001 plots .*1 without I001/040 skipped \(bytes 13\)"
    ):
        read_recording(path, NAMES, SOURCES)
    spare = bytes([0x80 | 0x40 | 0x01, 0x01, 0x08]) + b"\x07\x01\x20"  # FRN 19: a spare FRN
    path.write_bytes(datablock(1, [spare]))
    with pytest.raises(
        PlotFileError, match=r"byte 3: CAT001 record: its FSPEC sets FRN 19, which the UAP does not define"
    ):
        read_recording(path, NAMES, SOURCES)
    rfs = bytes([0x80 | 0x40 | 0x01, 0x01, 0x02]) + b"\x07\x01\x20"  # FRN 21: random field sequencing
    path.write_bytes(datablock(1, [rfs]))
    with pytest.raises(PlotFileError, match=r"random field sequencing \(FRN 21\) is not read"):
        read_recording(path, NAMES, SOURCES)


def test_libasterix_agrees_in_both_directions(tmp_path):
    """libasterix (a complete third-party codec) reads this file's CAT001/CAT002 encoding as it
    was meant, and azacc reads what libasterix writes, with variable items in both UAPs."""
    pytest.importorskip("asterix.generated")
    from asterix.base import Bits
    from asterix.generated import Cat_001_1_2 as Cat001
    from asterix.generated import Cat_002_1_0 as Cat002

    # This file's encoder, read by libasterix.
    uap = Cat001.cv_uap  # libasterix is told which of CAT001's UAPs a block's records use
    (plot,) = uap.parse("plot", Bits.from_bytes(plot001(7, 1, 300.25, 100.5, 45.0, mode_a="1234", fl=310)))
    (track,) = uap.parse("track", Bits.from_bytes(track001(7, 2, 12.0, 10.0, 90.0, 77, fl=5)))
    assert plot.get_item("040").variation.get_item("RHO").variation.content.as_quantity("NM") == 100.5
    assert plot.get_item("141").variation.content.as_quantity("s") == 300.25
    assert plot.get_item("070").variation.get_item("MODE3A").variation.as_uint() == 0o1234
    assert track.get_item("161").variation.as_uint() == 77
    assert track.get_item("141").variation.content.as_quantity("s") == 12.0
    marker = Cat002.cv_uap.parse(Bits.from_bytes(marker002(7, 1, 299.0, 4.0)))[0]
    assert marker.get_item("030").variation.content.as_quantity("s") == 299.0

    # libasterix's encoding, read by azacc.
    plots = Cat001.cv_uap.cv_uaps["plot"]
    tracks = Cat001.cv_uap.cv_uaps["track"]
    made = []
    for i in range(6):
        source = (("SAC", 7), ("SIC", 1))
        position = (("RHO", (20.0 + i, "NM")), ("THETA", (10.0 * i, "°")))
        if i % 2 == 0:
            made.append(
                plots.create(
                    {"010": source, "020": (0b0010000, 0b0000000) if i % 4 else (0b0010000,), "040": position,
                     "070": 0o1000 + i, "090": (0, 0, ("HGT", (200.0 + i, "FL"))), "130": [0b1010101, 3],
                     "141": (300.0 + i, "s"), "120": 5, "030": [1, 2]}
                )
            )  # fmt: skip
        else:
            made.append(
                tracks.create(
                    {"010": source, "020": (0b1010000,), "161": 40 + i, "040": position,
                     "042": (("X", (1.0, "NM")), ("Y", (2.0, "NM"))), "090": (0, 0, ("HGT", (200.0 + i, "FL"))),
                     "141": (300.0 + i, "s"), "130": [5, 7], "170": [0b0000000], "210": [0b0000000]}
                )
            )  # fmt: skip
    service = Cat002.cv_record.create(
        {"010": (("SAC", 7), ("SIC", 1)), "000": 1, "030": (299.0, "s"), "041": (4.0, "s")}
    )
    path = tmp_path / "lib.ast"
    path.write_bytes(Cat002.create([service]).unparse().to_bytes() + Cat001.create(made).unparse().to_bytes())
    recording = read_recording(path, NAMES, SOURCES)
    got = recording.plots
    np.testing.assert_allclose(got.time, 300.0 + np.arange(6))
    np.testing.assert_allclose(got.range, (20.0 + np.arange(6)) * NM_KM)
    np.testing.assert_allclose(np.degrees(got.azimuth), 10.0 * np.arange(6), atol=180 / 65536 + 1e-9)  # ½ LSB
    np.testing.assert_allclose(got.altitude / FL_KM, 200.0 + np.arange(6))
    assert [got.aircraft_ids[a] for a in got.aircraft] == [
        "A1000",
        "A/track 41",
        "A1002",
        "A/track 43",
        "A1004",
        "A/track 45",
    ]
    assert recording.scan_periods == {"A": 4.0}


def test_truncated_times_restart_at_midnight():
    """I001/141 is the time of day modulo 512 s, and a day is not a whole number of 512 s: after
    midnight the remainders restart. References just before and after midnight, plots either
    side, and a reference late in the day with a plot before it."""
    from azacc.io.asterix import complete_truncated

    day = 86400 * 128
    cases = [  # (true time s since the first midnight, reference s)
        (86403.3, 86398.0),  # the plot after midnight, the marker before
        (86399.5, 86401.0),  # the plot before midnight, the marker after
        (86400.0 + 700.25, 86400.0 + 690.0),
        (43210.5, 43200.0),
        (5.0, 0.5),
        (2 * 86400.0 + 1.0, 2 * 86400.0 - 3.0),
    ]
    true = np.round(np.array([c[0] for c in cases]) * 128).astype(np.int64)
    truncated = (true % day) % 65536
    reference = np.round(np.array([c[1] for c in cases]) * 128).astype(np.int64)
    np.testing.assert_array_equal(complete_truncated(truncated, reference), true)


def test_cat001_after_midnight_reads_the_right_time(tmp_path):
    """The reviewer's case: a CAT002 marker at 86,398 s, the next after midnight at 2 s, a CAT001
    plot at 3.3 s of the next day: 86,403.3 s since the first midnight (was 128 s late)."""
    blocks = [
        datablock(2, [marker002(7, 1, 86398.0)]),
        datablock(48, [record048(7, 2, 86398.5, 40, 20, address=1)]),
        datablock(2, [marker002(7, 1, 2.0)]),
        datablock(1, [plot001(7, 1, 3.3, 30, 10, mode_a="1000")]),
        datablock(48, [record048(7, 2, 3.5, 40, 20, address=1)]),
    ]
    path = tmp_path / "midnight.ast"
    path.write_bytes(b"".join(blocks))
    plots = read_recording(path, NAMES, SOURCES).plots
    np.testing.assert_allclose(np.sort(plots.time), [86398.5, 86403.3, 86403.5], atol=0.5 / 128)
