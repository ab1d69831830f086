"""`azacc simulate`: plots of random straight traffic, with every kind of bias, to CSV or ASTERIX."""

from pathlib import Path

import numpy as np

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

ADSB_SOURCE = (0, 200)  # the ground station --adsb writes from, unless told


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
    for option, meta, what in (
        ("--bias", "NAME=DEG", "azimuth bias, degrees (others are drawn from N(0, 0.1°))"),
        ("--range-bias", "NAME=M", "range offset, metres (others 0)"),
        ("--gain", "NAME=PPM", "range gain, parts per million (others 0)"),
        ("--time-bias", "NAME=S", "time-stamp offset, seconds: the radar stamps its plots S late (others 0)"),
    ):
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


def _true_biases(args, scene, key) -> dict:
    """{kind: (M,)} library units from --bias, --range-bias, --gain, --time-bias (azimuth
    biases not given are drawn from N(0, 0.1°)). A value is a number in the option's unit, or
    written with a unit of its kind, as a traffic target is (A=20ms, A=3arcmin, A=0.02km)."""
    import math
    import re

    import jax

    from .._design.traffic import TARGET_UNITS
    from .._engine.biases import KINDS

    values = {kind: np.zeros(scene.num_radars) for kind in KINDS}
    values["azimuth"] = np.radians(0.1) * np.asarray(jax.random.normal(key, (scene.num_radars,)), np.float64)
    number_unit = re.compile(
        r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?nan|[+-]?inf)\s*([A-Za-z]*)\s*$"
    )
    for option, kind, items in (
        ("--bias", "azimuth", args.bias),
        ("--range-bias", "range", args.range_bias),
        ("--gain", "gain", args.gain),
        ("--time-bias", "time", args.time_bias),
    ):
        unit = KINDS[kind].file_unit  # a bare number's
        units = [u for u, (k, _) in TARGET_UNITS.items() if k == kind]
        given = set()
        for item in items:
            name, sep, text = item.partition("=")
            if name in given:
                raise CLIError(f"{option}: radar {name!r} is given twice; give each radar once")
            given.add(name)
            if not sep or name not in scene.names:
                raise CLIError(
                    f"{option} {item!r}: expected NAME=VALUE ({unit}) with NAME one of {', '.join(scene.names)}"
                )
            match = number_unit.match(text)
            if match is None:
                raise CLIError(
                    f"{option} {item!r}: {text!r} is not a number ({unit}, or with its unit: "
                    f"{', '.join(units)})"
                )
            value, written = float(match.group(1)), match.group(2)
            if not math.isfinite(value):
                raise CLIError(f"{option} {item!r}: the value must be a finite number ({unit})")
            k = scene.index(name)
            if written:
                if written not in TARGET_UNITS or TARGET_UNITS[written][0] != kind:
                    raise CLIError(
                        f"{option} {item!r}: {written!r} is not a unit of {kind} biases: {', '.join(units)}"
                    )
                values[kind][k] = value * TARGET_UNITS[written][1]
            else:
                values[kind][k] = value / KINDS[kind].file_factor
    return values


def _sensors_of(args, scenario):
    """The radars' scans: the scenario's, with --scan-period and --p-detect overriding."""
    from .._engine.sensors import Scans

    scene = scenario.scene
    base = scenario.sensors
    period = args.scan_period if args.scan_period is not None else (5.0 if base is None else base.scan_period)
    p_detect = args.p_detect if args.p_detect is not None else (0.9 if base is None else base.p_detect)
    if base is None or args.scan_period is not None:
        # Radars do not start their scans together: spread the phases over one period.
        phase = np.asarray(period) * np.arange(scene.num_radars) / scene.num_radars
    else:
        phase = base.phase
    try:
        return Scans.make(scene, scan_period=period, phase=phase, p_detect=p_detect)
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


def run_simulate(args) -> int:
    import dataclasses
    import json
    import math

    setup_x64()
    import jax

    from .._engine.biases import KINDS, to_display
    from .._estimation.simulate import simulate
    from .._estimation.tracks import Track

    scenario = load_scenario_arg(args.scenario)
    scene = scenario.scene
    count_option(args.aircraft, "--aircraft")
    bounded_option(args.duration, "--duration", 1.0, 7 * 86400.0, "s", "a scan to a week")
    speed = speed_option(
        args.speed, "--speed", "km/s", 0.01, MAX_AIRCRAFT_SPEED_KM_S, "a helicopter to Mach 3"
    )
    if args.max_range is not None:
        bounded_option(args.max_range, "--max-range", 1.0, 2000.0, "km", "what a surveillance radar reaches")
        scene = scene.replace(max_range=np.full(scene.num_radars, args.max_range))
    if not 0 <= args.outliers < 1:
        raise CLIError(f"--outliers must lie in [0, 1), got {args.outliers:g}")
    out, fmt = _output(args)
    truth_path = claim_output(out.with_suffix(".truth.json"), "--out (its truth file)")
    sources = None
    if fmt in ("asterix", "pcap"):
        from ..io.asterix import RHO_MAX_KM

        sources = scenario.asterix_sources()  # a clear error for radars without sac, sic
        # CAT048 carries ranges below 256 NM: the radars see no farther (10 km spare for the
        # range errors, outliers and slant ranges).
        scene = scene.replace(max_range=np.minimum(np.asarray(scene.max_range, np.float64), RHO_MAX_KM - 10))
    adsb_source = None
    if args.adsb is not None:
        from .._estimation.reports import MIN_NACP, NACP_EPU_M

        if not MIN_NACP <= args.adsb <= max(NACP_EPU_M):
            raise CLIError(f"--adsb must be a NACp from {MIN_NACP} to {max(NACP_EPU_M)}, got {args.adsb}")
        if fmt == "csv":
            raise CLIError(
                "--adsb writes CAT021 reports: give --format asterix or pcap (a CSV file holds plots)"
            )
        if scenario.sites is None:
            raise CLIError(
                "--adsb writes WGS-84 positions: the scenario needs a [plane] (a geodetic scenario, such as "
                "--scenario west_siberia)"
            )
        adsb_source = _adsb_source(args.adsb_source)
    sensors = _sensors_of(args, scenario)
    from .._memory import check_memory

    # About 40 bytes a candidate detection in the simulator's arrays, a few copies of them.
    expected = args.aircraft * scene.num_radars * args.duration / float(np.min(sensors.scan_period))
    try:
        check_memory(
            expected * 40 * 8,
            f"simulating about {expected:,.0f} plots",
            "use fewer --aircraft or a shorter --duration",
        )
    except ValueError as e:
        raise CLIError(str(e)) from None
    key = seed_key(args.seed)
    k_bias, k_tracks, k_sim = jax.random.split(key, 3)
    values = _true_biases(args, scene, k_bias)
    box = parse_box(
        args.region if args.region is not None else scenario.study.get("region", default_box(scenario)),
        "--region",
    )
    draws = np.asarray(jax.random.uniform(k_tracks, (args.aircraft, 3)))
    tracks = []
    for u in draws:
        start = np.array([box[0] + u[0] * (box[1] - box[0]), box[2] + u[1] * (box[3] - box[2])])
        heading = 2 * math.pi * u[2]
        tracks.append(
            Track.straight(start, speed * np.array([math.sin(heading), math.cos(heading)]), args.duration)
        )
    altitude = altitude_km(args.flight_level)
    plots, truth = simulate(
        k_sim,
        scene,
        tracks,
        values,
        sensors,
        outlier_probability=args.outliers,
        altitude=altitude,
        sites=scenario.sites,
    )
    reports = None
    if adsb_source is not None:
        from .._estimation.reports import sigma_from_nacp
        from .._estimation.simulate import simulate_reports

        reports = simulate_reports(jax.random.fold_in(key, 21), tracks, sigma=float(sigma_from_nacp(args.adsb)),
                                   altitude=altitude, sites=scenario.sites)  # fmt: skip
    if args.start:
        if not math.isfinite(args.start):
            raise CLIError(f"--start must be a finite number of seconds, got {args.start:g}")
        plots = dataclasses.replace(plots, time=plots.time + args.start)
        if reports is not None:
            reports = dataclasses.replace(reports, time=reports.time + args.start)
    counts = np.bincount(plots.radar, minlength=scene.num_radars)
    shown = [k for k in KINDS if k == "azimuth" or np.any(values[k] != 0)]

    try:
        if fmt == "asterix":
            from ..io.asterix import write_recording

            # An ASTERIX plot is named by its record's byte offset, as `azacc estimate` reports it.
            rows = write_recording(staged(out), plots, sources, sensors, reports=reports,
                                   adsb_source=adsb_source)[truth.outlier]  # fmt: skip
        elif fmt == "pcap":
            from ..io.asterix import encode_recording
            from ..io.capture import UDP_PAYLOAD_MAX, write_capture

            # Datagrams that fit an Ethernet frame (records of 24 octets at most); a plot
            # is named by the frame that carries it, as `azacc estimate` reports it.
            data, offsets, starts, times = encode_recording(
                plots, sources, sensors, block_records=(UDP_PAYLOAD_MAX - 3) // 24, reports=reports,
                adsb_source=adsb_source,
            )  # fmt: skip
            frames = write_capture(staged(out), data, starts, times)
            rows = frames[np.searchsorted(starts, offsets, "right") - 1][truth.outlier]
        else:
            plots.to_csv(staged(out))
            rows = np.flatnonzero(truth.outlier) + 2
        truth_doc = {
            "seed": args.seed,
            "biases_deg": {n: math.degrees(b) for n, b in zip(scene.names, values["azimuth"])},
            "biases": {
                n: {spec.file_key(): float(spec.to_file(values[kind][k])) for kind, spec in KINDS.items()}
                for k, n in enumerate(scene.names)
            },
            "scan_period_s": dict(zip(scene.names, map(float, sensors.scan_period))),
            "outlier_rows": [int(r) for r in rows],
            "adsb": None
            if reports is None
            else {"reports": len(reports), "nacp": args.adsb, "sac_sic": list(adsb_source)},
            "tracks": [
                {
                    "aircraft": str(i + 1),
                    "times_s": (t.times + args.start).tolist(),
                    "points_km": t.points.tolist(),
                }
                for i, t in enumerate(tracks)
            ],
        }
        staged(truth_path).write_text(json.dumps(truth_doc, indent=1))
    except OSError as e:
        raise CLIError(f"--out: cannot write {out}: {e.strerror}") from None
    except ValueError as e:  # a plot that ASTERIX cannot carry
        raise CLIError(f"--format {fmt}: cannot write {out}: {e}") from None
    if args.json:  # the truth, with where it was written and the plots' counts
        counts_by_radar = {n: int(c) for n, c in zip(scene.names, counts)}
        print(
            json.dumps(
                {
                    **truth_doc,
                    "plots": len(plots),
                    "plots_per_radar": counts_by_radar,
                    "plots_file": str(out),
                    "truth_file": str(truth_path),
                }
            )
        )
        return 0
    print(
        f"{scenario.name}: {len(plots):,} plots of {args.aircraft} aircraft over {args.duration:g} s (seed {args.seed})"
    )
    print(
        f"  {'radar':<8}{'plots':>7}{'scan, s':>9}"
        + "".join(f"{'true ' + KINDS[k].heading():>19}" for k in shown)
    )
    for k, name in enumerate(scene.names):
        print(
            f"  {name:<8}{counts[k]:>7}{sensors.scan_period[k]:>9.3g}"
            + "".join(f"{to_display(kind, values[kind][k]):>+19.4f}" for kind in shown)
        )
    if args.outliers > 0:
        print(f"  {int(truth.outlier.sum())} gross outliers")
    if reports is not None:
        print(
            f"  {len(reports):,} ADS-B reports (CAT021, NACp {args.adsb}, SAC/SIC {adsb_source[0]}/{adsb_source[1]})"
        )
    print(f"  plots written to {out}, truth to {truth_path}")
    return 0
