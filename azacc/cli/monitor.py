"""`azacc monitor`: each bias over the windows of an archive, and the windows where one moved."""

import math
import re

from .common import (
    CLIError,
    Progress,
    add_cluster_options,
    add_recording_options,
    altitude_km,
    cluster_client,
    figure_path,
    kinds_of,
    load_scenario_arg,
    print_json,
    save_figure,
    setup_x64,
    udp_destinations,
)

UNITS = {"s": 1.0, "m": 60.0, "h": 3600.0, "d": 86400.0}


def duration(text: str) -> float:
    """A window's length: seconds, or a number with s, m, h or d ("1d", "6h", "90m")."""
    match = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([smhd]?)\s*", text)
    if not match or float(match[1]) <= 0:
        raise CLIError(
            f"--window must be a positive duration such as 1d, 6h, 90m or 3600 (seconds), got {text!r}"
        )
    return float(match[1]) * UNITS[match[2] or "s"]


def add_parser(sub) -> None:
    p = sub.add_parser(
        "monitor",
        help="each bias over the windows (hours, days) of an archive, and the windows where one moved",
        description="Estimate every radar's biases in each window of an archive of plot files (CSV, ASTERIX, "
        "pcap/pcapng), draw each bias as a time series with its σ, and flag the windows where a bias moved "
        "beyond chance: |z| of the difference between successive windows above the threshold that the "
        "false-alarm rate sets for the whole archive.",
    )
    p.add_argument(
        "archive", metavar="FILE", nargs="+", help="the archive's plot files (or quoted glob patterns)"
    )
    p.add_argument(
        "--window", default="1d", metavar="DURATION", help="window length: 1d, 6h, 90m, 3600 (default 1d)"
    )
    p.add_argument(
        "--origin",
        type=float,
        metavar="S",
        help="where windows start, s (default: the first plot, whole windows)",
    )
    p.add_argument(
        "--false-alarm",
        type=float,
        default=1e-3,
        metavar="ALPHA",
        help="chance that a steady bias raises an alarm anywhere in the archive (default 1e-3)",
    )
    p.add_argument(
        "--figure", default="azacc_monitor.png", metavar="FILE", help="the figure (default azacc_monitor.png)"
    )
    p.add_argument("--json", action="store_true", help="print the windows, biases, σ's and changes as JSON")
    add_recording_options(p)
    add_cluster_options(p)


def run(args) -> int:
    window = duration(args.window)
    if not 0 < args.false_alarm < 1:
        raise CLIError(f"--false-alarm must lie in (0, 1), got {args.false_alarm:g}")
    if args.origin is not None and not math.isfinite(args.origin):
        raise CLIError(f"--origin must be a finite time, s, got {args.origin:g}")
    figure = figure_path(args.figure, "--figure")
    setup_x64()
    from .._estimation.monitor import monitor
    from ..io.plotfiles import plot_files
    from ..plotting import plot_monitoring

    scenario = load_scenario_arg(args.scenario)
    kinds = kinds_of(args, scenario)
    files = plot_files(
        args.archive,
        scenario.scene.names,
        sensors=scenario,
        destinations=udp_destinations(args),
        altitude=altitude_km(args.flight_level),
        reference=not args.no_reference,
    )
    progress = Progress(lambda done, total: f"window {done} of {total}", lambda done, total: done / total)
    with cluster_client(args) as client, progress:
        result = monitor(
            files,
            scenario.scene,
            window=window,
            origin=args.origin,
            biases=kinds,
            false_alarm=args.false_alarm,
            client=client,
            progress=progress,
            leg_duration=args.leg_duration,
            sites=scenario.sites,
        )
    save_figure(plot_monitoring(result), figure, "--figure")
    if args.json:
        print_json(result.as_dict())
        return 0
    print(
        f"{scenario.name}: {len(result.starts)} windows of {args.window} from {len(files)} files; "
        f"{len(result.failures)} without an estimate; alarms at |z| > {result.threshold:.2f} "
        f"(false-alarm rate {args.false_alarm:g} over the archive)"
    )
    print("\n".join(result.summary()))
    print(f"  figure: {figure}")
    return 0
