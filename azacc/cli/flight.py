"""`azacc plan-flight`: a calibration flight through the best observation zones."""

import numpy as np

from .._units import SPEED_UNITS
from .common import (
    CLIError,
    altitude_km,
    claim_output,
    count_option,
    default_box,
    figure_path,
    kinds_of,
    load_scenario_arg,
    parse_box,
    pick,
    print_json,
    save_figure,
    setup_x64,
    speed_option,
    staged,
    step_progress,
)

KNOT_KM_S = SPEED_UNITS["kt"]
MAX_ZONE_DISTANCE_KM = 2000.0  # no surveillance radar sees farther


def add_parser(sub) -> None:
    """Add the `plan-flight` command to the `azacc` parser."""
    p = sub.add_parser(
        "plan-flight",
        help="plan a calibration flight through the best observation zones",
        description="Find the observation zones that estimate the biases best (or take them from "
        "--zone), fly each as a straight leg, in the shortest order from the base, and report the "
        "legs, their times and what each buys every radar; write the route as CSV (and GeoJSON for "
        "geodetic scenarios).",
    )
    p.add_argument(
        "--scenario",
        metavar="FILE.toml",
        help="scenario file, or a built-in scenario's name (default: novosibirsk)",
    )
    p.add_argument("--zones", type=int, metavar="N", help="number of zones to find (azacc.optimise_zones)")
    p.add_argument(
        "--zone",
        action="append",
        metavar="X,Y|LAT,LONdeg",
        help="a zone's centre: km on the plane, or degrees with deg after them for a geodetic scenario "
        "(repeat for several; a negative first number as --zone=-10,5); instead of --zones",
    )
    p.add_argument(
        "--speed",
        required=True,
        metavar="SPEED",
        help="ground speed, knots, or with its unit: 0.23km/s, 830km/h, 230m/s",
    )
    p.add_argument(
        "--flight-level", type=float, required=True, metavar="FL", help="flight level, hundreds of feet"
    )
    p.add_argument(
        "--biases",
        metavar="KIND[,KIND...]",
        help="bias kinds estimated together: azimuth, range, gain, time (default: [study] biases, else azimuth)",
    )
    p.add_argument(
        "--base",
        metavar="LAT,LON|X,Ykm",
        help="the airport the flight starts from and returns to: degrees for a geodetic scenario, "
        "km on the plane otherwise, or either with its unit after it, as for --zone (X,Ykm, "
        "LAT,LONdeg; a negative first number as --base=-10,5)",
    )
    p.add_argument(
        "--bounds",
        nargs=4,
        type=float,
        metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
        help="box the zones must lie in, km (default: [study] bounds, else the radars' extent)",
    )
    p.add_argument(
        "--leg-length", type=float, metavar="KM", help="length flown through each zone, km (default 50)"
    )
    p.add_argument(
        "--no-reference", action="store_true", help="ignore the scenario's [[reference]] sensor (ADS-B)"
    )
    p.add_argument(
        "--out",
        metavar="PREFIX",
        default="azacc_flight",
        help="write PREFIX.csv (and PREFIX.geojson for geodetic scenarios) (default: %(default)s)",
    )
    p.add_argument("--plot", metavar="FILE", help="draw the route over the radars: .png, .svg or .pdf")
    p.add_argument("--json", action="store_true", help="print the plan as JSON (library and display units)")
    p.add_argument(
        "--unit", default="deg", choices=["deg", "arcmin", "mrad", "rad"], help="angle unit (default: deg)"
    )


def _point(text: str, option: str, plane, default: str) -> np.ndarray:
    """A point option as (x, y) km on the scenario's plane: two numbers A,B in `default` ("km"
    or "deg"), or with their unit after them: X,Ykm on the plane, LAT,LONdeg (WGS-84 degrees,
    through the geodetic scenario's plane), so that --zone and --base take a point alike."""
    body, unit = text.strip(), default
    for suffix, meaning in (("km", "km"), ("deg", "deg"), ("°", "deg")):
        if body.endswith(suffix):
            body, unit = body.removesuffix(suffix).strip(), meaning
            break
    try:
        a, b = (float(v) for v in body.split(","))
    except ValueError:
        raise CLIError(
            f"{option}: give two numbers separated by a comma (X,Y km, or LAT,LONdeg), got {text!r}"
        ) from None
    if not (np.isfinite(a) and np.isfinite(b)):
        raise CLIError(f"{option}: the numbers must be finite, got {text!r}")
    if unit == "km":
        return np.array([a, b])
    if plane is None:
        raise CLIError(
            f"{option}: {text!r} is in degrees, but the scenario is not geodetic (it has no [plane]): "
            "give X,Y in km on its plane"
        )
    if not (-90 <= a <= 90 and -180 <= b <= 360):
        raise CLIError(
            f"{option}: {text!r} is not a latitude in [-90, 90] and a longitude in [-180, 360] degrees"
        )
    return np.asarray(plane.to_plane(a, b), float)


def _rates_and_reference(scenario):
    """Plot rates from the scenario's scans (5 s where a radar gives none), and its reference sensor
    as a rate (n over the window), or None where the scenario has no window."""
    from .._engine.routes import scan_rates
    from .._engine.sensors import Reference

    scene = scenario.scene
    rates = None if scenario.sensors is None else scan_rates(scenario.sensors, scene.num_radars)
    reference = scenario.reference
    if reference is not None:
        window = None if scenario.scans is None else scenario.scans.window
        reference = None if window is None else Reference(reference.sigma_position, reference.n / window)
    return rates, reference


def _given_zones(args, scene, plane) -> np.ndarray:
    """(Z, 2) km, the --zone centres, each within a radar's reach."""
    zones = np.array([_point(z, "--zone", plane, "km") for z in args.zone])
    sites = np.asarray(scene.positions, float)
    nearest = np.min(np.hypot(*(zones[:, None, :] - sites[None]).transpose(2, 0, 1)), axis=1)
    if (nearest > MAX_ZONE_DISTANCE_KM).any():
        raise CLIError(
            f"--zone {args.zone[int(np.argmax(nearest))]} lies {nearest.max():,.0f} km from the nearest "
            f"radar, beyond any radar's reach ({MAX_ZONE_DISTANCE_KM:g} km): give the zone in km on the scenario's plane"
            + ("" if plane is None else ", or as LAT,LONdeg")
        )
    return zones


def _found_zones(args, scenario, kinds, speed, altitude, reference):
    """The --zones N zones that `optimise_zones` finds in --bounds: its `ZonesResult`."""
    from .._design.campaign import optimise_zones
    from .._engine.biases import needing_velocity

    count = count_option(args.zones, "--zones")
    bounds = parse_box(pick(args.bounds, scenario.study, "bounds", default_box(scenario)), "--bounds")
    velocity = (
        (0.0, speed) if needing_velocity(kinds) else None
    )  # the zones' search needs one; legs use their own
    with step_progress("surrogate", "") as progress:
        return optimise_zones(
            scenario.scene,
            bounds,
            count,
            biases=kinds,
            velocity=velocity,
            reference=reference,
            altitude=altitude,
            progress=progress,
        )


def _write(plan, prefix, written, plane, plot, scenario, altitude) -> list[str]:
    """Write the plan's route files (claimed as `written`) and its figure `plot` (or None); the
    files written."""
    from ..io.routes import write_flight_plan

    temporary = [staged(p) for p in written]  # PREFIX.csv (and .geojson) in one staging directory
    write_flight_plan(temporary[0].with_name(prefix.name), plan, plane)
    files = [str(f) for f in written]
    if plot is not None:
        from ..plotting import plot_flight

        title = f"Calibration flight, {scenario.name}"
        save_figure(
            plot_flight(scenario.scene, plan, altitude=altitude, plane=plane, title=title), plot, "--plot"
        )
        files.append(str(plot))
    return files


def run(args) -> int:
    """Run `azacc plan-flight`; returns the exit status."""
    setup_x64()
    from .._design.flight import plan_flight
    from ..io.routes import flight_plan_paths, flight_plan_prefix

    scenario = load_scenario_arg(args.scenario)
    scene, plane = scenario.scene, scenario.plane
    kinds = kinds_of(args, scenario)
    altitude = altitude_km(args.flight_level)
    speed = speed_option(args.speed, "--speed", "kt", 60.0, 1200.0, "a calibration aircraft's")
    plot = None if args.plot is None else figure_path(args.plot, "--plot")  # refused before any work
    prefix = flight_plan_prefix(args.out)
    written = [claim_output(p, "--out") for p in flight_plan_paths(prefix, plane)]
    rates, reference = _rates_and_reference(scenario)
    if args.no_reference:
        reference = None
    base = None if args.base is None else _point(args.base, "--base", plane, "km" if plane is None else "deg")
    if (args.zones is None) == (args.zone is None):
        raise CLIError("give either --zones N (find them) or --zone X,Y (repeated), not both nor neither")
    found = None if args.zone is not None else _found_zones(args, scenario, kinds, speed, altitude, reference)
    zones = _given_zones(args, scene, plane) if found is None else np.asarray(found.zones, float)
    options = {} if args.leg_length is None else {"leg_length": args.leg_length}
    plan = plan_flight(
        scene, zones, speed, altitude, base=base, rates=rates, biases=kinds, reference=reference, **options
    )
    files = _write(plan, prefix, written, plane, plot, scenario, altitude)
    if args.json:
        print_json(
            {
                "scenario": scenario.name,
                **plan.as_dict(args.unit, plane),
                "zones_found": found is not None,
                "files": files,
            }
        )
        return 0
    print(
        f"Calibration flight over {scenario.name}: {len(zones)} zones, {plan.total_distance:.1f} km, "
        f"{plan.total_time / 60:.1f} min at {speed / KNOT_KM_S:.0f} kt, FL{args.flight_level:g}"
    )
    print("\n".join(plan.summary(args.unit)))
    print("wrote " + ", ".join(files))
    return 0
