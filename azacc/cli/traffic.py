"""`azacc traffic`: how long opportunity traffic takes to bring every radar's biases below a target."""

import math
from pathlib import Path

from .common import (
    CLIError,
    add_capture_option,
    altitude_km,
    figure_path,
    kinds_of,
    load_scenario_arg,
    print_json,
    save_figure,
    setup_x64,
    udp_destinations,
)


def add_parser(sub) -> None:
    """Add this command's options to the `azacc` parser."""
    p = sub.add_parser(
        "traffic",
        help="how many hours of routine traffic until every radar's bias σ is below a target",
        description="Pool the expected bias information of routine traffic along routes (flights per "
        "hour, speed, flight level) and say, per radar and bias kind, the σ after one hour and the "
        "hours until σ is below --target (information grows linearly in time: σ(t) = σ(1 h)/√t). "
        "Routes come from a route file (GeoJSON or CSV) or from the tracks of a plot file (CSV or "
        "ASTERIX: each aircraft's straight legs, flown once per recording).",
    )
    p.add_argument(
        "--scenario",
        metavar="FILE.toml",
        help="scenario file or built-in scenario name (default: built-in Novosibirsk); its scan "
        "periods and detection probabilities give the plot rates",
    )
    p.add_argument(
        "--routes",
        required=True,
        metavar="FILE",
        help="routes: GeoJSON or CSV route file, or a plot file (CSV with time_s, radar, range_m, "
        "azimuth_deg, aircraft; or an ASTERIX recording) whose tracks are the routes",
    )
    p.add_argument(
        "--target",
        action="append",
        metavar="SIGMA",
        help="target σ with its unit, one per kind, repeatable: 0.01deg (azimuth; also arcmin, mrad, "
        "rad), 20m (range; km), 5ppm (gain), 2ms (time; s)",
    )
    p.add_argument(
        "--biases",
        metavar="KIND[,KIND...]",
        help="bias kinds estimated together: azimuth, range, gain, time (default: [study] biases, else azimuth)",
    )
    p.add_argument(
        "--flight-level",
        type=float,
        metavar="FL",
        help="flight level of routes that give none, and of plot files without altitudes (default: "
        "none, ranges on the plane and no radar horizon)",
    )
    p.add_argument(
        "--leg-duration",
        type=float,
        metavar="S",
        help="with a plot file: cut each aircraft's track into straight legs of at most S seconds "
        "(default: one leg per aircraft)",
    )
    add_capture_option(p)
    p.add_argument(
        "--reference",
        nargs=2,
        type=float,
        metavar=("SIGMA_M", "RATE_HZ"),
        help="a reference sensor (ADS-B) reporting every flight's position: its σ per axis in m and "
        "its reports per second (fixes a common time offset; default: radar plots alone)",
    )
    p.add_argument("--json", action="store_true", help="print the forecast as one JSON document")
    p.add_argument(
        "--plot",
        metavar="FILE",
        help="draw the routes coloured by their share of the weakest radar's information, over the "
        "radars and their coverage (.png, .svg or .pdf)",
    )


def _is_plot_file(path: Path) -> bool:
    """A plot file (ASTERIX, or CSV with the plot columns), not a route file."""
    from ..io.asterix import is_asterix

    try:
        with path.open("rb") as f:
            head = f.read(4096)
    except OSError as e:
        raise CLIError(f"--routes: cannot read {path}: {e.strerror}") from None
    if is_asterix(head, path.suffix):
        return True
    first = head.decode("utf-8-sig", errors="replace").splitlines()[:1]
    columns = {c.strip() for c in first[0].split(",")} if first else set()
    return {"time_s", "radar", "range_m", "azimuth_deg"} <= columns


def routes_of(args, scenario):
    """(routes, what they came from) for --routes."""
    import dataclasses

    import numpy as np

    path = Path(args.routes)
    altitude = altitude_km(args.flight_level)
    if args.leg_duration is not None and not (math.isfinite(args.leg_duration) and args.leg_duration > 0):
        raise CLIError(f"--leg-duration must be a positive number of seconds, got {args.leg_duration:g}")
    if _is_plot_file(path):
        from .._design.traffic import routes_from_plots
        from ..io.plotfiles import read_plot_file

        plots, recording = read_plot_file(
            path, scenario.scene.names, sensors=scenario, destinations=udp_destinations(args)
        )
        if recording is not None and not args.json:
            print(recording.summary())  # what was read, and what was skipped, first
        if altitude is not None and plots.altitude is None:
            plots = dataclasses.replace(plots, altitude=np.full(len(plots), altitude))
        routes = routes_from_plots(
            plots, scenario.scene, leg_duration=args.leg_duration, sites=scenario.sites
        )
        return routes, "plots"
    if args.leg_duration is not None:
        raise CLIError("--leg-duration applies to plot files only; a route file gives its legs")
    if args.udp:
        raise CLIError("--udp applies to packet captures only; this is a route file")
    from ..io.routes import read_routes

    routes = read_routes(path, plane=scenario.plane, flight_level=args.flight_level)
    return routes, "routes"


def _reference(args):
    """The --reference sensor (σ m, rate /s) as a `Reference` (km, reports per second), or None."""
    if args.reference is None:
        return None
    from .._engine.sensors import Reference

    sigma_m, rate_hz = args.reference
    if not (math.isfinite(sigma_m) and sigma_m > 0 and math.isfinite(rate_hz) and rate_hz > 0):
        raise CLIError(
            f"--reference: σ (m) and the rate (reports per second) must be finite and > 0, got "
            f"{sigma_m:g} m and {rate_hz:g} /s"
        )
    return Reference.checked(sigma_m / 1000, rate_hz)


def run(args) -> int:
    """Run `azacc traffic` with parsed `args`; the exit status."""
    setup_x64()
    from .._design.traffic import check_targets, parse_targets, time_to_target, traffic_information
    from .._engine.routes import scan_rates
    from .._engine.sensors import Scans

    scenario = load_scenario_arg(args.scenario)
    scene = scenario.scene
    kinds = kinds_of(args, scenario)
    try:  # before any work: a target for a kind not in --biases is refused at once
        targets = check_targets(parse_targets(args.target), kinds)
    except ValueError as e:
        raise CLIError(f"--target: {e}") from None
    out = None if args.plot is None else figure_path(args.plot, "--plot")
    routes, source = routes_of(args, scenario)
    scans = scenario.sensors if scenario.sensors is not None else Scans.make(scene)
    info = traffic_information(scene, routes, scan_rates(scans, scene.num_radars), kinds, _reference(args))
    forecast = time_to_target(info, targets)
    if out is not None:
        from ..plotting import plot_traffic

        save_figure(plot_traffic(scene, routes, forecast, plane=scenario.plane), out, "--plot")
    flights = sum(float(r.flights_per_hour) for r in routes)
    if args.json:
        summary = forecast.as_dict()
        summary.update(scenario=scenario.name, routes_file=str(args.routes), source=source)
        summary["reference"] = (
            None if args.reference is None else {"sigma_m": args.reference[0], "rate_hz": args.reference[1]}
        )
        summary["flights_per_hour"] = flights
        print_json(summary)
        return 0
    origin = "tracks of the plot file" if source == "plots" else "routes"
    print(
        f"{scenario.name}: {len(routes)} {origin}, {flights:.3g} flights per hour; biases "
        f"{', '.join(kinds)} (σ after t hours = σ(1 h)/√t)"
    )
    print("\n".join(forecast.summary()))
    if out is not None:
        print(f"  wrote {out}")
    return 0


run_traffic = run  # the name the other commands' runners follow (run_map, run_estimate …)
