"""ASTERIX recordings (azacc.io.asterix): decoding against an encoder written here, the round trip
through `azacc simulate --format asterix`, the estimator on a recording, and one clear error
(with its byte offset) for each bad file.

The encoder below packs CAT048 and CAT034 records with `struct` from the specification (EUROCONTROL
ASTERIX Part 4, CAT048 edition 1.32, CAT034 edition 1.29): FSPEC, I048/010 SAC/SIC, /140 time
of day (1/128 s), /020 target report descriptor, /040 RHO (1/256 NM) and THETA (360°/2¹⁶),
/070 Mode 3/A, /090 flight level (1/4 FL), /130, /220 aircraft address, /161 track number, and
raw bytes for any other item. It shares nothing with the decoder under test. libasterix, a
complete third-party codec, checks both directions where it is installed.
"""

import json
import math
import struct

import jax
import numpy as np
import pytest

import azacc
from azacc.cli import main
from azacc.io.asterix import DAY_S, FL_KM, NM_KM, read_recording, write_recording

NAMES = ("A", "B")
SOURCES = {(7, 1): "A", (7, 2): "B"}
RHO_LSB_KM = NM_KM / 256
THETA_LSB_RAD = 2 * math.pi / 65536


# --- the test's own encoder -------------------------------------------------------------------


def fspec(frns) -> bytes:
    """The FSPEC announcing the (1-based) FRNs `frns`."""
    octets = [0] * ((max(frns) + 6) // 7)
    for frn in frns:
        octets[(frn - 1) // 7] |= 0x80 >> ((frn - 1) % 7)
    for i in range(len(octets) - 1):
        octets[i] |= 1  # FX: another octet follows
    return bytes(octets)


def record048(
    sac,
    sic,
    tod_s=None,
    rho_nm=None,
    theta_deg=None,
    *,
    address=None,
    track=None,
    mode_a=None,
    fl=None,
    descriptor=b"\x40",  # I048/020: TYP = single SSR detection, no extension
    extra=None,  # {FRN: the item's bytes}
) -> bytes:
    items = dict(extra or {})
    if sac is not None:
        items[1] = struct.pack(">BB", sac, sic)
    if tod_s is not None:
        items[2] = (round(tod_s * 128) % round(DAY_S * 128)).to_bytes(3, "big")
    if descriptor is not None:
        items[3] = descriptor
    if rho_nm is not None:
        items[4] = struct.pack(">HH", round(rho_nm * 256), round(theta_deg / 360 * 65536) % 65536)
    if mode_a is not None:
        items[5] = struct.pack(">H", int(mode_a, 8))  # V = G = L = 0, four octal digits
    if fl is not None:
        items[6] = struct.pack(">H", round(fl * 4) & 0x3FFF)  # V = G = 0, 14-bit two's complement
    if address is not None:
        items[8] = address.to_bytes(3, "big")
    if track is not None:
        items[11] = struct.pack(">H", track)
    return fspec(items) + b"".join(items[k] for k in sorted(items))


def north_marker(sac, sic, tod_s) -> bytes:
    """CAT034 north marker: I034/010, I034/000 = 1, I034/030."""
    return (
        fspec([1, 2, 3])
        + struct.pack(">BBB", sac, sic, 1)
        + (round(tod_s * 128) % round(DAY_S * 128)).to_bytes(3, "big")
    )


def datablock(category, records) -> bytes:
    body = b"".join(records)
    return struct.pack(">BH", category, 3 + len(body)) + body


def encode_plots(plots: azacc.Plots, sources: dict, per_block: int = 20) -> bytes:
    """`plots` as CAT048 datablocks: even aircraft by address (I048/220), odd ones by Mode 3/A."""
    pair = {name: key for key, name in sources.items()}
    records = []
    for i in range(len(plots)):
        ac = int(plots.aircraft[i])
        who = {"address": 0x3C0000 + ac} if ac % 2 == 0 else {"mode_a": f"{1000 + ac:04o}"[-4:]}
        fl = None if plots.altitude is None else plots.altitude[i] / FL_KM
        records.append(
            record048(
                *pair[plots.names[plots.radar[i]]],
                plots.time[i],
                plots.range[i] / NM_KM,
                math.degrees(plots.azimuth[i]),
                fl=fl,
                **who,
            )
        )
    return b"".join(datablock(48, records[j : j + per_block]) for j in range(0, len(records), per_block))


def write(tmp_path, data: bytes, name="rec.ast"):
    path = tmp_path / name
    path.write_bytes(data)
    return path


# --- decoding ---------------------------------------------------------------------------------


def test_decoded_values_equal_the_encoded_within_resolution(tmp_path):
    rng = np.random.default_rng(1)
    n = 400
    tod = np.sort(rng.uniform(0, 80000, n))
    rho = rng.uniform(0.5, 255.9, n)  # NM
    theta = rng.uniform(0, 360, n)
    fl = rng.uniform(-10, 600, n)
    sic = rng.integers(1, 3, n)
    ac = rng.integers(0, 5, n)
    variable = [  # items of variable length before and after those read: each must be skipped
        {},
        {7: b"\xa8\x10\x20\x30"},  # I048/130: SRL, SAM, PAM
        {10: b"\x02" + bytes(16)},  # I048/250: two BDS registers
        {14: b"\x01\x02", 16: b"\x03\x04"},  # I048/170 (2 octets), I048/030 (2 codes)
        {20: b"\xc0\x00\x05\x02" + bytes(12)},  # I048/120: CAL, RDS × 2
        {27: b"\x04abc", 28: b"\x02z"},  # SP, RE: explicit lengths
    ]
    records = [
        record048(
            7,
            int(sic[i]),
            tod[i],
            rho[i],
            theta[i],
            address=0xABC000 + int(ac[i]),
            fl=fl[i],
            descriptor=b"\x41\x02" if i % 3 else b"\x20",  # I048/020 of one or two octets
            extra=variable[i % len(variable)],
        )
        for i in range(n)
    ]
    path = write(tmp_path, b"".join(datablock(48, records[j : j + 7]) for j in range(0, n, 7)))
    recording = read_recording(path, NAMES, SOURCES)
    plots = recording.plots
    assert recording.records == n and len(plots) == n and not recording.incomplete
    assert np.all(np.abs(plots.time - tod) <= 0.5 / 128 + 1e-9)
    assert np.all(np.abs(plots.range - rho * NM_KM) <= RHO_LSB_KM / 2 + 1e-12)
    dtheta = (plots.azimuth - np.radians(theta) + math.pi) % (2 * math.pi) - math.pi
    assert np.all(np.abs(dtheta) <= THETA_LSB_RAD / 2 + 1e-12)
    assert np.all(np.abs(plots.altitude - fl * FL_KM) <= FL_KM / 8 + 1e-12)
    np.testing.assert_array_equal(plots.radar, sic - 1)
    assert [plots.aircraft_ids[a] for a in plots.aircraft] == [f"{0xABC000 + a:06X}" for a in ac]
    np.testing.assert_array_equal(plots.row[:2], [3, 3 + len(records[0])])  # byte offsets


def test_identity_falls_back_to_track_number_then_mode_3a(tmp_path):
    records = [
        record048(7, 1, 10.0, 50, 10, address=0x123456, track=9, mode_a="7000"),
        record048(7, 1, 11.0, 50, 10, track=9, mode_a="7000"),
        record048(7, 2, 12.0, 50, 10, track=9, mode_a="7000"),  # B's track 9: another aircraft
        record048(7, 2, 13.0, 50, 10, mode_a="7000"),
        record048(7, 1, 14.0, 50, 10, mode_a="1234"),
        record048(7, 1, 15.0, 50, 10),  # no identity at all: skipped, reported
    ]
    path = write(tmp_path, datablock(48, records))
    recording = read_recording(path, NAMES, SOURCES)
    plots = recording.plots
    assert [plots.aircraft_ids[a] for a in plots.aircraft] == [
        "123456",
        "A/track 9",
        "B/track 9",
        "A7000",
        "A1234",
    ]
    assert plots.altitude is None  # no I048/090 anywhere: ground ranges, as a CSV without altitude_m
    assert recording.incomplete == {"identity": (3 + sum(map(len, records[:5])),)}


def test_midnight_rollover_keeps_times_increasing(tmp_path):
    tods = [86390.0, 86399.5, 0.25, 86399.75, 5.0, 3600.0]  # a late pre-midnight plot after 00:00
    records = [record048(7, 1 + i % 2, t, 40, 20, address=1) for i, t in enumerate(tods)]
    markers = [north_marker(7, 1, t) for t in (86395.0, 0.0, 5.0)]
    data = (
        datablock(48, records[:2]) + datablock(34, markers[:1]) + datablock(48, records[2:4])
        + datablock(34, markers[1:]) + datablock(48, records[4:])
    )  # fmt: skip
    recording = read_recording(write(tmp_path, data), NAMES, SOURCES)
    np.testing.assert_allclose(recording.plots.time, [86390.0, 86399.5, 86400.25, 86399.75, 86405.0, 90000.0])
    assert recording.days == 1 and "crosses midnight 1×" in recording.summary()
    assert recording.north_markers == {"A": 3}
    assert recording.scan_periods == {"A": pytest.approx(5.0)}  # from the markers' spacing


def test_unknown_sources_other_categories_and_missing_items_are_counted(tmp_path):
    good = [record048(7, 1, 1.0, 30, 10, address=1), record048(7, 2, 2.0, 30, 10, address=1)]
    unknown = [record048(9, 9, 3.0, 30, 10, address=2)] * 3
    no_position = record048(7, 1, 4.0, None, None, address=1)
    no_source = record048(None, None, 5.0, 30, 10, address=1)
    cat062 = datablock(62, [b"\x80\x07\x01"])  # system tracks: not read
    blocks = [datablock(48, good), cat062, datablock(48, unknown), datablock(48, [no_position, no_source])]
    data = b"".join(blocks)
    recording = read_recording(write(tmp_path, data), NAMES, SOURCES)
    assert len(recording.plots) == 2
    assert recording.unknown_sources == {(9, 9): 3}
    assert recording.categories == {62: 1}
    start = len(b"".join(blocks[:3])) + 3
    assert recording.incomplete == {"I048/010": (start + len(no_position),), "I048/040": (start,)}
    line = recording.summary()
    assert (
        "3 of unknown SAC/SIC skipped (9/9 ×3)" in line
        and f"without I048/040 skipped (bytes {start})" in line
    )
    assert "CAT062 ×1" in line
    assert recording.as_dict()["unknown_sac_sic"] == {"9/9": 3}


def test_flight_levels_fill_in_from_the_aircraft_and_duplicates_are_dropped(tmp_path):
    records = [
        record048(7, 1, 10.0, 30, 10, address=1, fl=300),
        record048(7, 2, 15.0, 30, 10, address=1),  # filled in: FL 310, halfway in time
        record048(7, 1, 20.0, 30, 10, address=1, fl=320),
        record048(7, 2, 20.0, 30, 10, address=2),  # an aircraft without any flight level: skipped
        record048(7, 1, 20.0, 30, 10, address=1, fl=320),  # an exact copy: dropped
    ]
    recording = read_recording(write(tmp_path, datablock(48, records)), NAMES, SOURCES)
    plots = recording.plots
    np.testing.assert_allclose(plots.altitude / FL_KM, [300, 310, 320])
    offsets = 3 + np.cumsum([0] + [len(r) for r in records])
    np.testing.assert_array_equal(plots.duplicates, [offsets[4]])
    assert recording.incomplete == {"flight level": (offsets[3],)} and recording.duplicates == 1


def test_read_plots_tells_the_formats_apart_by_content(tmp_path):
    data = datablock(48, [record048(7, 1, 1.0, 30, 10, address=1), record048(7, 2, 2.0, 30, 10, address=1)])
    ast_named_csv = write(tmp_path, data, "recording.csv")
    plots = azacc.read_plots(ast_named_csv, NAMES, sensors=SOURCES)
    np.testing.assert_allclose(plots.range, 30 * NM_KM)
    # The CSV path is unchanged, whatever the name, and ignores `sensors`.
    text = "time_s,radar,range_m,azimuth_deg,aircraft\n0,A,1000,-10,x\n1,B,2000,370,x\n"
    for name in ("plots.csv", "plots.ast"):
        (tmp_path / name).write_text(text)
        for kwargs in ({}, {"sensors": SOURCES}):
            back = azacc.read_plots(tmp_path / name, NAMES, **kwargs)
            np.testing.assert_allclose(np.degrees(back.azimuth), [350, 10], atol=1e-12)
            np.testing.assert_array_equal(back.row, [2, 3])
    with pytest.raises(azacc.PlotFileError, match="row 3: unknown radar 'Q'"):
        (tmp_path / "bad.csv").write_text("time_s,radar,range_m,azimuth_deg\n0,A,1000,10\n1,Q,1000,10\n")
        azacc.read_plots(tmp_path / "bad.csv", NAMES)
    with pytest.raises(azacc.PlotFileError, match="identifies its radars by SAC/SIC"):
        azacc.read_plots(ast_named_csv, NAMES)


# --- bad files --------------------------------------------------------------------------------

FIRST = record048(7, 1, 1.0, 30, 10, address=1)
GOOD = datablock(48, [FIRST, record048(7, 2, 2.0, 30, 10, address=1)])
BAD = {
    "truncated": (GOOD + GOOD[:-4], len(GOOD), f"length field {len(GOOD)} runs past the end of the file"),
    "length < 3": (GOOD + b"\x30\x00\x02" + GOOD, len(GOOD), "length field 2 < 3"),
    "length too short": (
        GOOD[:2] + bytes([GOOD[2] - 3]) + GOOD[3:],
        3 + len(FIRST),
        "run past the end of its datablock",
    ),
    "FSPEC past the record": (GOOD + datablock(48, [b"\xff\xff"]), len(GOOD) + 3, "FSPEC runs past"),
    "undefined FRN": (GOOD + datablock(48, [b"\x01\x01\x01\x01\x80"]), len(GOOD) + 3, "FRN 29"),
    "trailing bytes": (GOOD + b"\x30\x00", len(GOOD), "2 trailing byte(s)"),
    "garbage after": (GOOD + b"\x00\x9c\xf1\x17garbage", len(GOOD), "category 0"),
    "garbage": (
        bytes(np.random.default_rng(5).integers(0, 256, 3000, dtype=np.uint8)),
        0,
        "neither a UTF-8 CSV",
    ),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_files_raise_one_error_with_the_byte_offset(tmp_path, case):
    data, offset, message = BAD[case]
    path = write(tmp_path, data)
    with pytest.raises(azacc.PlotFileError) as error:
        azacc.read_plots(path, NAMES, sensors=SOURCES)
    text = str(error.value)
    assert text.startswith(f"{path}, byte {offset}: ") and message in text, text


def test_a_bad_recording_is_one_line_and_exit_2(tmp_path, capsys):
    path = write(tmp_path, datablock(48, [record048(1, 1, 1.0, 30, 10, address=1)])[:-1])
    assert main(["estimate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{path}, byte 0: neither a UTF-8 CSV" in err


# --- scenarios: sac, sic ----------------------------------------------------------------------


def _data(**extra):
    radar = {"x_km": 0.0, "y_km": 0.0, "sigma_range_m": 50.0, "sigma_azimuth_deg": 0.05, "n": 10}
    return {
        "radar": [{"name": "A", **radar, **extra.get("A", {})}, {"name": "B", **radar, **extra.get("B", {})}]
    }


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ({"A": {"sac": 256, "sic": 1}}, "radar #1 ('A'): key 'sac' must be an integer in [0, 255]"),
        ({"A": {"sac": 1, "sic": 1.5}}, "key 'sic' must be an integer in [0, 255]"),
        ({"A": {"sac": True, "sic": 1}}, "key 'sac' must be an integer"),
        ({"B": {"sac": 1}}, "radar #2 ('B'): key 'sac' needs 'sic' too"),
        (
            {"A": {"sac": 1, "sic": 2}, "B": {"sac": 1, "sic": 2}},
            "radar #2 ('B'): keys 'sac', 'sic' = 1, 2 are also radar #1's",
        ),
    ],
)
def test_bad_sac_sic_is_a_clear_scenario_error(extra, message):
    from azacc._scenario import parse_scenario

    with pytest.raises(
        azacc.ScenarioError, match=message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")
    ):
        parse_scenario(_data(**extra), "s.toml")


def test_sources_from_the_scenario_and_the_builtins(tmp_path, capsys):
    from azacc._scenario import parse_scenario

    scenario = parse_scenario(_data(A={"sac": 0, "sic": 255}, B={"sac": 3, "sic": 4}), "s.toml")
    assert scenario.asterix_sources() == {(0, 255): "A", (3, 4): "B"}
    with pytest.raises(azacc.ScenarioError, match="radar\\(s\\) 'B' lack `sac` and `sic`"):
        parse_scenario(_data(A={"sac": 0, "sic": 1}), "s.toml").asterix_sources()
    for name in azacc.scenarios.names():
        sources = azacc.scenarios.builtin(name).asterix_sources()
        assert sorted(sources.values()) == sorted(azacc.scenarios.builtin(name).scene.names)
    # The command line says which radar lacks them, reading or writing.
    toml = tmp_path / "plain.toml"
    toml.write_text(
        "\n".join(
            f'[[radar]]\nname = "{n}"\nx_km = {x}\ny_km = 0.0\nsigma_range_m = 50.0\nsigma_azimuth_deg = 0.05\nn = 10\n'
            for n, x in (("A", 0.0), ("B", 50.0))
        )
    )
    assert main(["simulate", "--scenario", str(toml), "--out", str(tmp_path / "p.ast")]) == 2
    assert "'A', 'B' lack `sac` and `sic`" in capsys.readouterr().err
    path = write(tmp_path, GOOD)
    assert main(["estimate", str(path), "--scenario", str(toml)]) == 2
    assert "lack `sac` and `sic`" in capsys.readouterr().err


# --- writing, and the round trips -------------------------------------------------------------


def test_the_writer_refuses_what_cat048_cannot_carry(tmp_path):
    plots = azacc.Plots(
        np.array([0.0, 1.0]),
        np.array([0, 1]),
        np.array([10.0, 480.0]),
        np.zeros(2),
        np.zeros(2, int),
        NAMES,
        ("1",),
    )
    with pytest.raises(ValueError, match="beyond 256 NM"):
        write_recording(tmp_path / "p.ast", plots, SOURCES)
    with pytest.raises(ValueError, match="no SAC/SIC for radar\\(s\\) B"):
        write_recording(tmp_path / "p.ast", plots, {(7, 1): "A"})


def test_simulate_to_asterix_reads_as_the_csv_route(tmp_path, capsys):
    common = ["--seed", "2", "--aircraft", "3", "--duration", "200", "--region", "0", "200", "0", "300"]
    common += ["--flight-level", "330", "--outliers", "0.02"]
    assert main(["simulate", "--out", str(tmp_path / "p.csv"), *common]) == 0
    assert main(["simulate", "--format", "asterix", "--out", str(tmp_path / "p.ast"), *common]) == 0
    capsys.readouterr()
    scenario = azacc.scenarios.builtin("novosibirsk")
    names = scenario.scene.names
    csv_plots = azacc.read_plots(tmp_path / "p.csv", names)
    ast_plots = azacc.read_plots(tmp_path / "p.ast", names, sensors=scenario)
    assert len(ast_plots) == len(csv_plots) > 300
    np.testing.assert_array_equal(ast_plots.radar, csv_plots.radar)
    np.testing.assert_array_equal(ast_plots.aircraft, csv_plots.aircraft)
    assert [int(a, 16) for a in ast_plots.aircraft_ids] == [int(a) for a in csv_plots.aircraft_ids]
    # Quantisation: 1/128 s, 1/256 NM, 360°/2¹⁶, 1/4 FL (the CSV adds its own 1 ms, 1 cm, 1e-6°, 0.1 m).
    assert np.max(np.abs(ast_plots.time - csv_plots.time)) <= 0.5 / 128 + 5e-4
    assert np.max(np.abs(ast_plots.range - csv_plots.range)) <= RHO_LSB_KM / 2 + 1e-5
    dazimuth = (ast_plots.azimuth - csv_plots.azimuth + math.pi) % (2 * math.pi) - math.pi
    assert np.max(np.abs(dazimuth)) <= THETA_LSB_RAD / 2 + 1e-7
    assert np.max(np.abs(ast_plots.altitude - csv_plots.altitude)) <= FL_KM / 8 + 1e-4
    # The truth names the outliers by their records' byte offsets; north markers give the scans.
    truth = json.loads((tmp_path / "p.truth.json").read_text())
    assert truth["outlier_rows"] and set(truth["outlier_rows"]) <= set(ast_plots.row.tolist())
    recording = read_recording(tmp_path / "p.ast", names, scenario)
    assert recording.scan_periods == {n: pytest.approx(p) for n, p in truth["scan_period_s"].items()}


@pytest.mark.slow
def test_estimate_from_an_independently_encoded_recording(tmp_path, capsys):
    """Plots simulated here, encoded by this file's encoder, read by `azacc estimate`: the biases
    within 4.5 σ. Quantisation (RHO 1/256 NM: σ 2.1 m; THETA 360°/2¹⁶: σ 0.0016°; time 1/128 s:
    σ 2 ms, 0.5 m at 0.23 km/s) adds under 0.2 % to the variances of the built-in radars (σ_r ≥ 45 m,
    σ_A ≥ 0.05°), so the scene's σ's stand. The recording also holds north markers, a radar the
    scenario does not know, a CAT062 block and a record without I048/040: reported, not fitted."""
    scenario = azacc.scenarios.builtin("novosibirsk")
    scene = scenario.scene
    tracks = [
        azacc.Track.straight([60.0, 120.0], [0.2, 0.12], 300.0),
        azacc.Track.straight([200.0, 300.0], [-0.15, -0.18], 300.0),
        azacc.Track.straight([120.0, 50.0], [0.0, 0.23], 300.0),
        azacc.Track.straight([40.0, 350.0], [0.22, -0.05], 300.0),
    ]
    sensors = azacc.Scans.make(scene, scan_period=[5, 5, 10, 10], phase=[0, 1.3, 2.1, 7.7], p_detect=0.9)
    truth = np.radians([0.1, -0.06, 0.05, 0.12])
    plots, _ = azacc.simulate(jax.random.key(11), scene, tracks, truth, sensors, altitude=330 * FL_KM)
    sources = scenario.asterix_sources()
    data = encode_plots(plots, sources)
    data += datablock(34, [north_marker(1, 1, t) for t in np.arange(0, 300, 5.0)])
    data += datablock(48, [record048(5, 5, 10.0, 40, 30, address=9)] * 4)  # unknown SAC/SIC
    data += datablock(62, [b"\x80\x05\x05"])
    data += datablock(48, [record048(1, 1, 11.0, None, None, address=9)])
    path = write(tmp_path, data, "recording.ast")
    assert main(["estimate", str(path), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    report = result["recording"]
    assert report["plots"] == len(plots) and report["unknown_sac_sic"] == {"5/5": 4}
    assert report["skipped_categories"] == {"62": 1} and len(report["skipped"]["I048/040"]) == 1
    assert report["scan_periods_s"] == {"A": 5.0}
    assert 0.8 < result["chi2_per_dof"] < 1.25
    for k, name in enumerate(scene.names):
        b = result["biases"][name]
        assert abs(b["azimuth_deg"] - math.degrees(truth[k])) < 4.5 * b["azimuth_std_deg"], (name, b)
    assert main(["estimate", str(path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("recording.ast: ASTERIX,") and "4 of unknown SAC/SIC skipped (5/5 ×4)" in out


# --- libasterix, a third-party codec, as the reference ------------------------------------------


def test_libasterix_reads_what_the_writer_writes_and_writes_what_the_reader_reads(tmp_path):
    pytest.importorskip("asterix.generated")
    from asterix.base import Bits
    from asterix.generated import Cat_034_1_29 as Cat034
    from asterix.generated import Cat_048_1_32 as Cat048

    rng = np.random.default_rng(3)
    n = 60
    plots = azacc.Plots(
        np.sort(rng.uniform(0, 100, n)),
        rng.integers(0, 2, n),
        rng.uniform(1, 470, n),
        rng.uniform(0, 2 * math.pi, n),
        rng.integers(0, 3, n),
        NAMES,
        ("5", "17", "4000"),
        altitude=rng.uniform(0, 12, n),
    )
    scans = azacc.Scans.make(
        azacc.Scene([[0, 0], [50, 0]], [0.05] * 2, [1e-3] * 2, [1, 1], names=NAMES), [4.0, 6.0]
    )
    write_recording(tmp_path / "w.ast", plots, SOURCES, scans)
    data = (tmp_path / "w.ast").read_bytes()
    got, markers, pos = [], [], 0
    while pos < len(data):
        length = data[pos + 1] << 8 | data[pos + 2]
        cat = Cat048 if data[pos] == 48 else Cat034
        for r in cat.cv_uap.parse(Bits.from_bytes(data[pos + 3 : pos + length])):
            i010 = r.get_item("010").variation
            sac_sic = (i010.get_item("SAC").variation.as_uint(), i010.get_item("SIC").variation.as_uint())
            if cat is Cat034:
                markers.append((sac_sic, r.get_item("041").variation.content.as_quantity("s")))
                continue
            i040 = r.get_item("040").variation
            got.append(
                (
                    SOURCES[sac_sic],
                    r.get_item("140").variation.content.as_quantity("s"),
                    i040.get_item("RHO").variation.content.as_quantity("NM") * NM_KM,
                    math.radians(i040.get_item("THETA").variation.content.as_quantity("°")),
                    r.get_item("090").variation.get_item("FL").variation.content.as_quantity("FL") * FL_KM,
                    r.get_item("220").variation.as_uint(),
                )
            )
        pos += length
    assert len(got) == n
    assert [g[0] for g in got] == [NAMES[k] for k in plots.radar]
    np.testing.assert_allclose([g[1] for g in got], plots.time, atol=0.5 / 128 + 1e-9)
    np.testing.assert_allclose([g[2] for g in got], plots.range, atol=RHO_LSB_KM / 2 + 1e-9)
    dtheta = (np.array([g[3] for g in got]) - plots.azimuth + math.pi) % (2 * math.pi) - math.pi
    assert np.max(np.abs(dtheta)) <= THETA_LSB_RAD / 2 + 1e-12
    np.testing.assert_allclose([g[4] for g in got], plots.altitude, atol=FL_KM / 8 + 1e-9)
    assert [g[5] for g in got] == [int(plots.aircraft_ids[a]) for a in plots.aircraft]
    assert {m for m in markers} == {((7, 1), 4.0), ((7, 2), 6.0)}

    # The other way: libasterix encodes records with items of variable length; this module reads them.
    made = [
        Cat048.cv_record.create(
            {
                "010": (("SAC", 7), ("SIC", 1 + i % 2)),
                "140": (100.0 + i, "s"),
                "020": (0b0100000, 0b0000001) if i % 2 else (0b0100000,),
                "040": (("RHO", (10.0 + i, "NM")), ("THETA", (3.0 * i, "°"))),
                "070": 0o4000 + i,
                "090": (0, 0, ("FL", (250.0 + i, "FL"))),
                "130": {"SRL": 5, "SAM": 200},
                "250": [0x1122334455667788] * (i % 3),
                "161": 100 + i,
                "170": (0, 0),
                "120": {"CAL": 5, "RDS": [1, 2]},
                "SP": b"abc",
            }
        )
        for i in range(8)
    ]
    path = write(tmp_path, Cat048.create(made).unparse().to_bytes() + Cat034.create([
        Cat034.cv_record.create({"000": 1, "010": (("SAC", 7), ("SIC", 1)), "030": (99.0, "s"), "041": (4.5, "s")})
    ]).unparse().to_bytes())  # fmt: skip
    recording = read_recording(path, NAMES, SOURCES)
    back = recording.plots
    np.testing.assert_allclose(back.time, 100.0 + np.arange(8))
    np.testing.assert_allclose(back.range, (10.0 + np.arange(8)) * NM_KM)
    np.testing.assert_allclose(np.degrees(back.azimuth), 3.0 * np.arange(8), atol=360 / 65536)
    np.testing.assert_allclose(back.altitude, (250.0 + np.arange(8)) * FL_KM)
    assert back.aircraft_ids == tuple(f"{n}/track {100 + i}" for i, n in zip(range(8), "AB" * 4))
    assert recording.scan_periods == {"A": 4.5}
