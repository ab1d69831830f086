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


def run(args) -> int:
    """Run `azacc plan-flight`; returns the exit status."""
    setup_x64()
    from .._design.flight import plan_flight
    from .._engine.biases import display_unit, to_display
    from ..io.routes import flight_plan_paths, flight_plan_prefix, write_flight_plan

    scenario = load_scenario_arg(args.scenario)
    scene, plane = scenario.scene, scenario.plane
    kinds = kinds_of(args, scenario)
    altitude = altitude_km(args.flight_level)
    speed = speed_option(args.speed, "--speed", "kt", 60.0, 1200.0, "a calibration aircraft's")
    out = None if args.plot is None else figure_path(args.plot, "--plot")  # refused before any work
    prefix = flight_plan_prefix(args.out)
    written = [claim_output(p, "--out") for p in flight_plan_paths(prefix, plane)]
    rates, reference = _rates_and_reference(scenario)
    if args.no_reference:
        reference = None
    base = None
    if args.base is not None:
        base = _point(args.base, "--base", plane, "km" if plane is None else "deg")
    if (args.zones is None) == (args.zone is None):
        raise CLIError("give either --zones N (find them) or --zone X,Y (repeated), not both nor neither")
    if args.zone is not None:
        zones = np.array([_point(z, "--zone", plane, "km") for z in args.zone])
        sites = np.asarray(scene.positions, float)
        nearest = np.min(np.hypot(*(zones[:, None, :] - sites[None]).transpose(2, 0, 1)), axis=1)
        if (nearest > MAX_ZONE_DISTANCE_KM).any():
            raise CLIError(
                f"--zone {args.zone[int(np.argmax(nearest))]} lies {nearest.max():,.0f} km from the nearest "
                f"radar, beyond any radar's reach ({MAX_ZONE_DISTANCE_KM:g} km): give the zone in km on the scenario's plane"
                + ("" if plane is None else ", or as LAT,LONdeg")
            )
        found = None
    else:
        count = count_option(args.zones, "--zones")
        bounds = parse_box(pick(args.bounds, scenario.study, "bounds", default_box(scenario)), "--bounds")
        from .._design.campaign import optimise_zones

        velocity = (
            (0.0, speed) if "time" in kinds else None
        )  # the zones' search needs one; legs use their own
        with step_progress("surrogate", "") as progress:
            found = optimise_zones(
                scene,
                bounds,
                count,
                biases=kinds,
                velocity=velocity,
                reference=reference,
                altitude=altitude,
                progress=progress,
            )
        zones = np.asarray(found.zones, float)
    plan = plan_flight(
        scene,
        zones,
        speed,
        altitude,
        base=base,
        rates=rates,
        biases=kinds,
        reference=reference,
        **({} if args.leg_length is None else {"leg_length": args.leg_length}),
    )
    temporary = [staged(p) for p in written]  # PREFIX.csv (and .geojson) in one staging directory
    write_flight_plan(temporary[0].with_name(prefix.name), plan, plane)
    files = [str(f) for f in written]
    if args.plot is not None:
        from ..plotting import plot_flight

        fig = plot_flight(
            scene, plan, altitude=altitude, plane=plane, title=f"Calibration flight, {scenario.name}"
        )
        save_figure(fig, out, "--plot")
        files.append(str(out))
    units = {kind: display_unit(kind, args.unit) for kind in kinds}

    def shown(kind, value):
        return float(to_display(kind, float(value), args.unit))

    if args.json:
        lat, lon = (None, None) if plane is None else plane.to_geodetic(plan.waypoints)
        print_json(
            {
                "scenario": scenario.name,
                "biases": list(kinds),
                "units": units,
                "speed_km_s": speed,
                "altitude_km": altitude,
                "zones_km": zones.tolist(),
                "zones_found": found is not None,
                "order": [int(z) for z in plan.order],
                "headings_deg": [float(h) for h in plan.headings],
                "waypoints": [
                    {
                        "x_km": float(x),
                        "y_km": float(y),
                        "lat_deg": None if lat is None else float(lat[i]),
                        "lon_deg": None if lon is None else float(lon[i]),
                    }
                    for i, (x, y) in enumerate(plan.waypoints)
                ],
                "legs": [
                    {
                        "name": name,
                        "zone": int(plan.zone_of_leg[i]) if plan.zone_of_leg[i] >= 0 else None,
                        "distance_km": float(plan.distances[i]),
                        "duration_s": float(plan.durations[i]),
                        "gains": {
                            kind: {r: shown(kind, plan.gains[i, j, k]) for k, r in enumerate(plan.names)}
                            for j, kind in enumerate(kinds)
                        },
                    }
                    for i, name in enumerate(plan.leg_names)
                ],
                "total_distance_km": plan.total_distance,
                "total_time_s": plan.total_time,
                "sigma": {
                    kind: {r: shown(kind, plan.sigma[j, k]) for k, r in enumerate(plan.names)}
                    for j, kind in enumerate(kinds)
                },
                "files": files,
            }
        )
        return 0
    print(
        f"Calibration flight over {scenario.name}: {len(zones)} zones, {plan.total_distance:.1f} km, "
        f"{plan.total_time / 60:.1f} min at {speed / KNOT_KM_S:.0f} kt, FL{args.flight_level:g}"
    )
    for i, name in enumerate(plan.leg_names):
        bought = []
        for j, kind in enumerate(kinds):
            k = int(np.argmax(plan.gains[i, j]))
            value = plan.gains[i, j, k]
            if value > 0:
                text = "essential" if not np.isfinite(value) else f"−{shown(kind, value):.3g} {units[kind]}"
                bought.append(f"{kind} {plan.names[k]} {text}")
        what = ("; buys most: " + ", ".join(bought)) if bought else ""
        print(f"  {i + 1:2d}. {name:9s} {plan.distances[i]:7.1f} km {plan.durations[i] / 60:6.1f} min{what}")
    for j, kind in enumerate(kinds):
        values = ", ".join(f"{r} {shown(kind, plan.sigma[j, k]):.3g}" for k, r in enumerate(plan.names))
        print(f"σ {kind} ({units[kind]}): {values}")
    print("wrote " + ", ".join(files))
    return 0
