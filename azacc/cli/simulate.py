"""`azacc simulate`: plots of random straight traffic, with every kind of bias, to CSV or ASTERIX."""

import re
from pathlib import Path

import numpy as np

from .._engine.biases import KINDS, simulated_default
from .._estimation.reports import ADSB_SOURCE
from .common import (
    MAX_AIRCRAFT_SPEED_KM_S,
    CLIError,
    altitude_km,
    bounded_option,
    claim_output,
    count_option,
    default_box,
    load_scenario_arg,
    parse_box,
    seed_key,
    setup_x64,
    speed_option,
    staged,
)

# option -> (the kind of bias, its metavar, what it is)
# The options of the true biases, one per kind, as the kind declares them.
BIAS_OPTIONS = {
    kind.option: (
        kind.name,
        f"NAME={kind.file_unit.upper()}",
        f"{kind.described} ({simulated_default(kind)})",
    )
    for kind in KINDS.values()
}


def _adsb_source(text: str) -> tuple[int, int]:
    try:
        sac, sic = (int(v) for v in text.split("/"))
    except ValueError:
        raise CLIError(f"--adsb-source must be SAC/SIC, two integers 0–255, got {text!r}") from None
    if not (0 <= sac <= 255 and 0 <= sic <= 255):
        raise CLIError(f"--adsb-source must be SAC/SIC, two integers 0–255, got {text!r}")
    return sac, sic


def add_parser(sub) -> None:
    """Add this command's options to the `azacc` parser."""

    simp = sub.add_parser(
        "simulate",
        help="simulate radar plots of random straight traffic to a CSV or ASTERIX file",
        description="Simulate plots (eq. 1, rotating radars) of random straight tracks "
        "through a region and write them as CSV (time_s, radar, range_m, azimuth_deg, "
        "aircraft), or as an ASTERIX recording (CAT048 plots, CAT034 north markers), with the "
        "truth beside it as JSON.",
    )
    _add_output_options(simp)
    _add_traffic_options(simp)
    _add_radar_options(simp)
    _add_aircraft_options(simp)


def _add_output_options(simp) -> None:
    simp.add_argument(
        "--scenario",
        metavar="FILE.toml",
        help="scenario file, or a built-in scenario's name (default: novosibirsk)",
    )
    simp.add_argument(
        "--out",
        metavar="PLOTS.csv",
        help="file to write: .csv, .ast/.asterix for ASTERIX, .pcap for a packet capture (default: "
        "azacc_plots.csv, .ast or .pcap by --format)",
    )
    simp.add_argument(
        "--format",
        choices=("csv", "asterix", "pcap"),
        help="csv; asterix: CAT048 records (I048/010 SAC/SIC from the scenario's sac, sic; "
        "/140, /040, /220 the aircraft number, /090 with --flight-level) and a CAT034 north marker "
        "each scan, the radars then seeing to 464 km at most, within I048/040's 256 NM; pcap: the "
        "same datablocks as UDP datagrams on two redundant multicast paths (239.10.1.1:8600, "
        "239.10.2.1:8600), as a capture of a radar network's traffic (default: from --out's "
        "extension, else csv)",
    )
    simp.add_argument(
        "--json", action="store_true", help="print the truth (as written beside the plots) as JSON"
    )


def _add_traffic_options(simp) -> None:
    simp.add_argument("--seed", type=int, default=0, help="random seed (default: 0); the run is reproducible")
    simp.add_argument("--aircraft", type=int, default=10, help="number of aircraft (default: 10)")
    simp.add_argument(
        "--start",
        type=float,
        default=0.0,
        metavar="S",
        help="time of the flights' start, s (default: 0); e.g. 86400 for the second day of an archive",
    )
    simp.add_argument(
        "--duration",
        type=float,
        default=600.0,
        metavar="S",
        help="flight time of each aircraft, s (default: 600)",
    )
    simp.add_argument(
        "--speed",
        default="0.23",
        metavar="SPEED",
        help="ground speed, km/s, or with its unit: 450kt, 830km/h, 230m/s (default: 0.23 km/s)",
    )
    simp.add_argument(
        "--region",
        nargs=4,
        type=float,
        metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
        help="where tracks start, km (default: [study] region, else the map region)",
    )


def _add_radar_options(simp) -> None:
    simp.add_argument(
        "--scan-period",
        type=float,
        metavar="S",
        help="scan period of every radar, s (default: the scenario's scan_period_s, else 5)",
    )
    simp.add_argument(
        "--p-detect",
        type=float,
        help="detection probability of every radar (default: the scenario's p_detect, else 0.9)",
    )
    simp.add_argument(
        "--max-range",
        type=float,
        metavar="KM",
        help="instrumented range of every radar, km (default: the scenario's max_range_km, else unlimited)",
    )
    for option, (_, meta, what) in BIAS_OPTIONS.items():
        simp.add_argument(
            option,
            action="append",
            default=[],
            metavar=meta,
            help=f"true {what}, or with a unit of its kind (A=20ms, A=3arcmin, A=0.02km); repeatable",
        )
    simp.add_argument(
        "--outliers",
        type=float,
        default=0.0,
        metavar="P",
        help="probability that a plot is a gross error (default: 0)",
    )


def _add_aircraft_options(simp) -> None:
    simp.add_argument(
        "--flight-level",
        type=float,
        metavar="FL",
        help="aircraft flight level: the radars then measure slant ranges over the curved Earth, and "
        "the CSV gets an altitude_m column (default: ground ranges on the plane)",
    )
    simp.add_argument(
        "--adsb",
        type=int,
        metavar="NACP",
        help="the aircraft also broadcast ADS-B, written as CAT021 reports once a second from the ground "
        "station --adsb-source, with the position errors of navigation accuracy category NACP (8: σ 38 m, "
        "9: 12 m, 10: 4.1 m, 11: 1.2 m per axis); ASTERIX or pcap output of a geodetic scenario",
    )
    simp.add_argument(
        "--adsb-source",
        default=f"{ADSB_SOURCE[0]}/{ADSB_SOURCE[1]}",
        metavar="SAC/SIC",
        help=f"the SAC/SIC of the ADS-B ground station (default: {ADSB_SOURCE[0]}/{ADSB_SOURCE[1]})",
    )


NUMBER_UNIT = re.compile(
    r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?nan|[+-]?inf)\s*([A-Za-z]*)\s*$"
)


def _given_biases(args, scene) -> dict:
    """{kind: {radar index: value}} library units from --bias, --range-bias, --gain, --time-bias.
    A value is a number in the option's unit, or written with a unit of its kind, as a traffic
    target is (A=20ms, A=3arcmin, A=0.02km)."""
    given = {}
    for option, (kind, _, _) in BIAS_OPTIONS.items():
        entries = given.setdefault(kind, {})
        for item in getattr(args, option[2:].replace("-", "_")):
            name, sep, text = item.partition("=")
            if name in scene.names and scene.index(name) in entries:
                raise CLIError(f"{option}: radar {name!r} is given twice; give each radar once")
            if not sep or name not in scene.names:
                raise CLIError(
                    f"{option} {item!r}: expected NAME=VALUE ({_unit(kind)}) with NAME one of "
                    f"{', '.join(scene.names)}"
                )
            entries[scene.index(name)] = _bias_value(option, kind, item, text)
    return given


def _unit(kind: str) -> str:
    from .._engine.biases import KINDS

    return KINDS[kind].file_unit


def _bias_value(option: str, kind: str, item: str, text: str) -> float:
    """One bias option's value in library units: a number in the kind's file unit, or with a unit."""
    import math

    from .._design.traffic import TARGET_UNITS
    from .._engine.biases import KINDS

    unit = _unit(kind)
    units = [u for u, (k, _) in TARGET_UNITS.items() if k == kind]
    match = NUMBER_UNIT.match(text)
    if match is None:
        raise CLIError(
            f"{option} {item!r}: {text!r} is not a number ({unit}, or with its unit: {', '.join(units)})"
        )
    value, written = float(match.group(1)), match.group(2)
    if not math.isfinite(value):
        raise CLIError(f"{option} {item!r}: the value must be a finite number ({unit})")
    if not written:
        return value / KINDS[kind].file_factor
    if written not in TARGET_UNITS or TARGET_UNITS[written][0] != kind:
        raise CLIError(f"{option} {item!r}: {written!r} is not a unit of {kind} biases: {', '.join(units)}")
    return value * TARGET_UNITS[written][1]


def _sensors_of(args, scenario):
    """The radars' scans: the scenario's, with --scan-period and --p-detect overriding."""
    from .._estimation.simulate import simulation_scans

    try:
        return simulation_scans(
            scenario.scene, scenario.sensors, scan_period=args.scan_period, p_detect=args.p_detect
        )
    except ValueError as e:
        raise CLIError(f"--scan-period/--p-detect: {e}") from None


def _output(args) -> tuple[Path, str]:
    """(--out, its format): --format, else the extension (.csv; .ast or .asterix; .pcap)."""
    from ..io.asterix import SUFFIXES

    default = {"csv": "azacc_plots.csv", "asterix": "azacc_plots.ast", "pcap": "azacc_plots.pcap"}
    if args.out is None:
        fmt = args.format or "csv"
        return claim_output(default[fmt], "--out"), fmt
    out = Path(args.out)
    suffix = out.suffix.lower()
    implied = {".csv": "csv", ".pcap": "pcap", **dict.fromkeys(SUFFIXES, "asterix")}.get(suffix)
    if args.format is None and implied is None:
        raise CLIError(
            f"--out must name a .csv file (or .ast, .asterix for ASTERIX, .pcap for a capture; or "
            f"give --format), got {out}"
        )
    if args.format is not None and implied is not None and implied != args.format:
        raise CLIError(f"--out {out} names a {implied.upper()} file, but --format is {args.format}")
    return claim_output(out, "--out"), args.format or implied


def _traffic_of(args, scenario):
    """The `RandomTraffic` of --aircraft, --duration, --speed, --region and --start."""
    import math

    from .._estimation.simulate import RandomTraffic

    count_option(args.aircraft, "--aircraft")
    bounded_option(args.duration, "--duration", 1.0, 7 * 86400.0, "s", "a scan to a week")
    speed = speed_option(
        args.speed, "--speed", "km/s", 0.01, MAX_AIRCRAFT_SPEED_KM_S, "a helicopter to Mach 3"
    )
    if not math.isfinite(args.start):
        raise CLIError(f"--start must be a finite number of seconds, got {args.start:g}")
    region = args.region if args.region is not None else scenario.study.get("region", default_box(scenario))
    return RandomTraffic(args.aircraft, parse_box(region, "--region"), speed, args.duration, args.start)


def _scene_of(args, scenario, fmt: str):
    """The radars as simulated (--max-range; an ASTERIX file's range limit), and the SAC/SIC of
    each for ASTERIX output (None for CSV)."""
    scene = scenario.scene
    if args.max_range is not None:
        bounded_option(args.max_range, "--max-range", 1.0, 2000.0, "km", "what a surveillance radar reaches")
        scene = scene.replace(max_range=np.full(scene.num_radars, args.max_range))
    if fmt == "csv":
        return scene, None
    from ..io.asterix import RHO_MAX_KM

    sources = scenario.asterix_sources()  # a clear error for radars without sac, sic
    # CAT048 carries ranges below 256 NM: the radars see no farther (10 km spare for the range
    # errors, outliers and slant ranges).
    limit = np.minimum(np.asarray(scene.max_range, np.float64), RHO_MAX_KM - 10)
    return scene.replace(max_range=limit), sources


def _adsb_of(args, scenario, fmt: str) -> tuple[int, int]:
    """The ADS-B ground station's SAC/SIC (--adsb-source), once --adsb is checked against the output."""
    from .._estimation.simulate import check_nacp

    if args.adsb is None:
        return ADSB_SOURCE
    try:
        check_nacp(args.adsb, "--adsb")
    except ValueError as e:
        raise CLIError(str(e)) from None
    if fmt == "csv":
        raise CLIError("--adsb writes CAT021 reports: give --format asterix or pcap (a CSV file holds plots)")
    if scenario.sites is None:
        raise CLIError(
            "--adsb writes WGS-84 positions: the scenario needs a [plane] (a geodetic scenario, such as "
            "--scenario west_siberia)"
        )
    return _adsb_source(args.adsb_source)


def _write_plots(out: Path, fmt: str, simulation, sources) -> np.ndarray:
    """Write the plots (and the ADS-B reports) to `out` as `fmt`; the gross outliers' rows there."""
    plots, reports, outlier = simulation.plots, simulation.reports, simulation.truth.outlier
    sensors, adsb_source = simulation.sensors, simulation.adsb_source
    if fmt == "csv":
        plots.to_csv(staged(out))
        return np.flatnonzero(outlier) + 2
    if fmt == "asterix":
        from ..io.asterix import write_recording

        # An ASTERIX plot is named by its record's byte offset, as `azacc estimate` reports it.
        offsets = write_recording(
            staged(out), plots, sources, sensors, reports=reports, adsb_source=adsb_source
        )
        return offsets[outlier]
    from ..io.asterix import encode_recording
    from ..io.capture import UDP_PAYLOAD_MAX, write_capture

    # Datagrams that fit an Ethernet frame (records of 24 octets at most); a plot is named by
    # the frame that carries it, as `azacc estimate` reports it.
    data, offsets, starts, times = encode_recording(
        plots,
        sources,
        sensors,
        block_records=(UDP_PAYLOAD_MAX - 3) // 24,
        reports=reports,
        adsb_source=adsb_source,
    )
    frames = write_capture(staged(out), data, starts, times)
    return frames[np.searchsorted(starts, offsets, "right") - 1][outlier]


def _write_outputs(out: Path, truth_path: Path, fmt: str, simulation, sources, seed: int) -> dict:
    """Write the plots and the truth beside them; the truth document."""
    import json

    try:
        rows = _write_plots(out, fmt, simulation, sources)
        truth = simulation.truth_document(seed, rows)
        staged(truth_path).write_text(json.dumps(truth, indent=1))
    except OSError as e:
        raise CLIError(f"--out: cannot write {out}: {e.strerror}") from None
    except ValueError as e:  # a plot that ASTERIX cannot carry
        raise CLIError(f"--format {fmt}: cannot write {out}: {e}") from None
    return truth


def run_simulate(args) -> int:
    import json

    setup_x64()
    from .._estimation.simulate import simulate_traffic

    scenario = load_scenario_arg(args.scenario)
    traffic = _traffic_of(args, scenario)
    if not 0 <= args.outliers < 1:
        raise CLIError(f"--outliers must lie in [0, 1), got {args.outliers:g}")
    out, fmt = _output(args)
    truth_path = claim_output(out.with_suffix(".truth.json"), "--out (its truth file)")
    scene, sources = _scene_of(args, scenario, fmt)
    adsb_source = _adsb_of(args, scenario, fmt)
    sensors = _sensors_of(args, scenario)
    traffic.check_memory(scene.num_radars, sensors, "use fewer --aircraft or a shorter --duration")
    key = seed_key(args.seed)
    simulation = simulate_traffic(
        key,
        scene,
        traffic,
        sensors,
        true_biases=_given_biases(args, scene),
        outlier_probability=args.outliers,
        altitude=altitude_km(args.flight_level),
        sites=scenario.sites,
        nacp=args.adsb,
        adsb_source=adsb_source,
    )
    truth = _write_outputs(out, truth_path, fmt, simulation, sources, args.seed)
    if args.json:  # the truth, with where it was written and the plots' counts
        files = {"plots_file": str(out), "truth_file": str(truth_path)}
        print(json.dumps({**truth, **simulation.counts(), **files}))
        return 0
    print(simulation.summary(scenario.name, args.seed))
    print(f"  plots written to {out}, truth to {truth_path}")
    return 0
