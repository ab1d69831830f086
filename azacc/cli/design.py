"""`azacc optimise zone|zones|sites` and `azacc sensitivities`: the design commands."""

import numpy as np

from .common import (
    CRITERIA_HELP,
    CLIError,
    add_kind_options,
    altitude_km,
    axis_lines,
    claim_output,
    count_option,
    default_box,
    design_request,
    figure_path,
    format_value,
    latlon_json,
    latlon_text,
    load_scenario_arg,
    parse_box,
    pick,
    print_json,
    region_axes,
    save_figure,
    seed_key,
    setup_x64,
    staged,
    step_progress,
)
from .zones import add_parser as add_zones_parser
from .zones import run as run_zones


def add_parser(sub) -> None:
    """Add this command's options to the `azacc` parser."""
    from .._units import ANGLE_UNITS

    opt = sub.add_parser(
        "optimise",
        help="optimise observation zones or radar sites",
        description="Gradient-based design with many starts (BFGS, optimistix).",
    )
    osub = opt.add_subparsers(dest="target", metavar="TARGET")
    # Targets of `azacc optimise`, one parser each; `optimise zones` lives in cli/zones.py.
    zone = osub.add_parser(
        "zone",
        help="the point of a box where J (or J_k) is smallest",
        description="Find where J, or one radar's J_k, is smallest inside a box.",
    )
    add_zones_parser(osub)
    sites = osub.add_parser(
        "sites",
        help="move radars so that J over a region is smallest",
        description="Move the movable radars inside a box to minimise the mean or "
        "worst-case J over a region of interest. To site a new radar, add it to "
        "the scenario file and name it in --movable.",
    )
    sens = sub.add_parser(
        "sensitivities",
        help="which radar upgrade lowers J over a region most",
        description="Derivatives of the mean or worst-case J over a region with "
        "respect to every radar's σ_range, σ_azimuth, n and position.",
    )
    for p in (zone, sites, sens):
        p.add_argument(
            "--json", action="store_true", help="print the result as JSON (library units and the --unit)"
        )
        p.add_argument(
            "--scenario",
            metavar="FILE.toml",
            help="scenario file, or a built-in scenario's name (default: novosibirsk)",
        )
        p.add_argument(
            "--criterion",
            metavar="J[:KIND]|J_view[:KIND]|J_k[:KIND]=NAME",
            help=f"{CRITERIA_HELP}; KIND one of --biases (default: [study] criterion, else J of the first kind)",
        )
        add_kind_options(p)
        p.add_argument("--unit", default="deg", choices=list(ANGLE_UNITS), help="angle unit (default: deg)")
        p.add_argument(
            "--flight-level",
            type=float,
            metavar="FL",
            help="target flight level (hundreds of feet) for the radar horizon; default: no horizon limit",
        )
    for p in (zone, sites):
        p.add_argument(
            "--bounds",
            nargs=4,
            type=float,
            metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
            help="box the zone or sites must lie in, km (default: [study] bounds)",
        )
        p.add_argument(
            "--starts",
            type=int,
            metavar="N",
            help="number of starts (default: [study] starts, else 16 for a zone, 32 for sites)",
        )
        p.add_argument(
            "--max-steps",
            type=int,
            metavar="N",
            help="BFGS steps per start (default: [study] max_steps, else 100 for a zone, 200 for sites)",
        )
        p.add_argument(
            "--seed", type=int, help="random starts from this seed (default: deterministic Halton starts)"
        )
    for p in (sites, sens):
        p.add_argument(
            "--region",
            nargs=4,
            type=float,
            metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
            help="region of interest, km (default: [study] region)",
        )
        p.add_argument(
            "--region-step",
            type=float,
            metavar="KM",
            help="grid spacing of the region, km (default: [study] region_step_km, or 1/50 of the region)",
        )
        p.add_argument(
            "--aggregate", choices=["mean", "max"], help="mean (default) or worst-case J over the region"
        )
    zone.add_argument(
        "--out",
        metavar="FILE",
        default="azacc_zone.png",
        help="figure to write: .png, .svg or .pdf (default: %(default)s)",
    )
    sites.add_argument(
        "--out",
        metavar="FILE",
        default="azacc_sites.png",
        help="figure to write: .png, .svg or .pdf (default: %(default)s)",
    )
    sites.add_argument(
        "--movable", nargs="+", metavar="NAME", help="radars that may move (default: [study] movable)"
    )
    sites.add_argument(
        "--min-separation",
        type=float,
        metavar="KM",
        help="least distance from a moved radar to any other, km",
    )
    sites.add_argument(
        "--save-scenario",
        metavar="FILE.toml",
        help="also write the scenario with the optimised sites (lat/lon for a geodetic scenario)",
    )
    sites.add_argument(
        "--allowed-polygon",
        nargs="+",
        type=float,
        metavar="X Y",
        help="vertices x1 y1 x2 y2 ... (km) of a polygon the moved radars must stay in",
    )


def _seen_text(seen_by: int, radars: int, scene) -> str:
    return f"seen by {seen_by} of {radars} radars" if scene.coverage or seen_by < radars else ""


def run_zone(args) -> int:
    setup_x64()
    from .._design.siting import optimise_zone
    from .._engine.criteria import background_floor
    from .._maps.grid import evaluate_grid
    from .._units import from_rad
    from ..plotting import plot_convergence, plot_design

    scenario = load_scenario_arg(args.scenario)
    scene, study = scenario.scene, scenario.study
    question = design_request(args, scenario)
    radar, in_view, kind = question.radar, question.in_view, question.kind
    altitude = altitude_km(args.flight_level)
    bounds = parse_box(pick(args.bounds, study, "bounds", default_box(scenario)), "--bounds")
    starts = count_option(pick(args.starts, study, "starts", 16), "--starts")
    max_steps = count_option(pick(args.max_steps, study, "max_steps", 100), "--max-steps")
    out = figure_path(args.out)
    claim_output(out.with_name(out.stem + "_convergence.png"), "--out (its convergence plot)")
    with step_progress() as progress:
        result = optimise_zone(
            scene,
            bounds,
            starts=starts,
            key=seed_key(args.seed),
            max_steps=max_steps,
            altitude=altitude,
            progress=progress,
            registration=question.registration,
            criterion=question.criterion,
        )
    label = question.label()
    unit = args.unit
    floor = background_floor(scene, question.registration, radar)
    x, y = (float(v) for v in result.point)
    figures = []
    if not result.message:  # nothing finite to draw otherwise
        step = max(bounds[1] - bounds[0], bounds[3] - bounds[2]) / 300
        grid = evaluate_grid(
            scene,
            axis_lines(bounds[0], bounds[1], step, "x"),
            axis_lines(bounds[2], bounds[3], step, "y"),
            per_radar=radar is not None,
            altitude=altitude,
            in_view=in_view,
            registration=question.registration,
            kind=kind,
        )
        fig = plot_design(
            grid,
            unit=unit,
            radar=radar,
            label=label,
            zone_points=result.points,
            title=f"Best zone for {label}, {scenario.name}",
        )
        fig.axes[0].plot(x, y, "*", color="yellow", mec="black", ms=20, zorder=5)
        save_figure(fig, out, "--out")
        conv = out.with_name(out.stem + "_convergence.png")
        save_figure(plot_convergence(result.history, label=label, best=result.best_start), conv, "--out")
        figures = [str(out), str(conv)]
    if args.json:
        print_json(
            {
                "point_km": [x, y],
                "point_lat_lon": latlon_json(scenario, x, y),
                "criterion": label,
                "kind": kind,
                "biases": list(question.registration.kinds),
                "in_view": in_view,
                **question.as_dict(result.value, unit),
                "floor_rad": floor,
                "converged": bool(result.success),
                "seen_by": result.seen_by,
                "radars": result.radars,
                "message": result.message,
                "steps": int(result.steps),
                "starts": [
                    {
                        "point_km": [float(a), float(b)],
                        "point_lat_lon": latlon_json(scenario, float(a), float(b)),
                        **question.as_dict(v, unit),
                        "reason": r,
                    }
                    for (a, b), v, r in zip(
                        np.asarray(result.points), np.asarray(result.values), result.reasons
                    )
                ],
                "figures": figures,
            }
        )
        return 1 if result.message else 0
    fl = f", FL{args.flight_level:g}" if args.flight_level is not None else ""
    print(
        f"{scenario.name}: best zone for {label}{fl} in x {bounds[0]:g}..{bounds[1]:g} km, "
        f"y {bounds[2]:g}..{bounds[3]:g} km ({starts} starts, converged {int(result.successes.sum())}/{starts}, "
        f"{result.seconds:.2f} s)"
    )
    if result.message:
        print(f"  no zone: {result.message}")
        if radar is None and not in_view:
            print(
                "  (--criterion J_view finds the best zone for the radars that see it, ignoring the others)"
            )
        return 1
    seen = _seen_text(result.seen_by, result.radars, scene)
    if floor is None:
        relation = f"biases {', '.join(question.registration.kinds)}" + (
            "; reference sensor" if question.registration.reference is not None else ""
        )
    elif in_view and result.seen_by < result.radars:
        relation = (
            f"{100 * (result.value / floor - 1):+.2f} % against the floor of all radars "
            f"{format_value(from_rad(floor, unit), unit)}: {label} counts only the {result.seen_by} radars "
            "that see it"
        )
    else:
        relation = f"{100 * (result.value / floor - 1):.2f} % above the floor {format_value(from_rad(floor, unit), unit)}"
    print(
        f"  best point: ({x:.1f}, {y:.1f}) km{latlon_text(scenario, x, y)}"
        f"{'; ' + seen if seen else ''}, {label} = {question.text(result.value, unit)} "
        f"({relation}; {result.steps} steps, {'converged' if result.success else 'NOT converged'})"
    )
    print(f"  map written to {figures[0]}, convergence to {figures[1]}")
    return 0


def run_sites(args) -> int:
    setup_x64()
    import dataclasses
    from pathlib import Path

    from .._design.siting import landscape_axes, optimise_sites, site_landscape
    from .._maps.grid import GridMap, evaluate_grid
    from .._scenario import write_scenario
    from ..plotting import plot_convergence, plot_design

    scenario = load_scenario_arg(args.scenario)
    scene, study = scenario.scene, scenario.study
    question = design_request(args, scenario)
    radar, in_view, kind = question.radar, question.in_view, question.kind
    altitude = altitude_km(args.flight_level)
    if args.save_scenario is not None and Path(args.save_scenario).suffix != ".toml":
        raise CLIError(f"--save-scenario must name a .toml file, got {args.save_scenario}")
    if args.save_scenario is not None:
        claim_output(args.save_scenario, "--save-scenario")
    movable = pick(args.movable, study, "movable", [])
    if not movable:
        raise CLIError(
            "nothing is movable: name the radars that may move with --movable NAME (or [study] movable)"
        )
    for name in movable:
        if name not in scene.names:
            raise CLIError(f"--movable: unknown radar {name!r}; the scenario has {', '.join(scene.names)}")
    default = default_box(scenario)
    bounds = parse_box(pick(args.bounds, study, "bounds", default), "--bounds")
    region_box, region = region_axes(args, scenario, default)
    aggregate = pick(args.aggregate, study, "aggregate", "mean")
    min_sep = float(pick(args.min_separation, study, "min_separation_km", 0.0))
    if not (np.isfinite(min_sep) and min_sep >= 0):
        raise CLIError(f"--min-separation must be a distance ≥ 0 km, got {min_sep:g}")
    polygon = pick(args.allowed_polygon, study, "allowed_polygon")
    if polygon is not None:
        polygon = np.asarray(polygon, dtype=float).reshape(-1, 2) if len(np.ravel(polygon)) % 2 == 0 else None
        if polygon is None or len(polygon) < 3:
            raise CLIError("--allowed-polygon needs at least three vertices given as x y pairs (km)")
    starts = count_option(pick(args.starts, study, "starts", 32), "--starts")
    max_steps = count_option(pick(args.max_steps, study, "max_steps", 200), "--max-steps")
    out = figure_path(args.out)
    claim_output(out.with_name(out.stem + "_convergence.png"), "--out (its convergence plot)")
    with step_progress() as progress:
        result = optimise_sites(
            scene,
            movable,
            bounds,
            region,
            aggregate=aggregate,
            min_separation=min_sep,
            allowed=polygon,
            starts=starts,
            key=seed_key(args.seed),
            max_steps=max_steps,
            altitude=altitude,
            progress=progress,
            registration=question.registration,
            criterion=question.criterion,
        )
    unit = args.unit
    label = f"{'mean' if aggregate == 'mean' else 'worst-case'} {question.label()}"
    old = np.asarray(scene.positions)[list(result.movable)]
    new = np.asarray(result.scene.positions)[list(result.movable)]
    extent = (
        min(bounds[0], region_box[0]),
        max(bounds[1], region_box[1]),
        min(bounds[2], region_box[2]),
        max(bounds[3], region_box[3]),
    )
    figures = []
    if not result.message:  # nothing finite to draw otherwise
        if len(result.movable) == 1:
            # One movable radar: the map shows the objective itself against that radar's site.
            xs, ys = landscape_axes(bounds, region)
            values = site_landscape(
                scene,
                result.movable[0],
                xs,
                ys,
                region,
                aggregate=aggregate,
                altitude=altitude,
                registration=question.registration,
                criterion=question.criterion,
            )
            grid = GridMap(
                xs,
                ys,
                values,
                None,
                result.scene.names,
                np.asarray(result.scene.positions),
                biases=question.registration.kinds,
                kind=kind,
            )
            map_label = f"{label} over the region vs site of {scene.names[result.movable[0]]}"
            map_radar = None
        else:
            step = max(extent[1] - extent[0], extent[3] - extent[2]) / 300
            grid = evaluate_grid(
                result.scene,
                axis_lines(extent[0], extent[1], step, "x"),
                axis_lines(extent[2], extent[3], step, "y"),
                per_radar=radar is not None,
                altitude=altitude,
                in_view=in_view,
                registration=question.registration,
                kind=kind,
            )
            map_label, map_radar = question.label(), radar
        fig = plot_design(
            grid,
            unit=unit,
            radar=map_radar,
            label=map_label,
            old_sites=old,
            new_sites=new,
            region_box=region_box,
            bounds=bounds,
            polygon=polygon,
            title=f"Sites for {label}, {scenario.name}",
        )
        save_figure(fig, out, "--out")
        conv = out.with_name(out.stem + "_convergence.png")
        save_figure(plot_convergence(result.history, label=label, best=result.best_start), conv, "--out")
        figures = [str(out), str(conv)]
    saved = None
    if args.save_scenario is not None and not result.message:
        try:
            write_scenario(dataclasses.replace(scenario, scene=result.scene), staged(args.save_scenario))
            saved = str(args.save_scenario)
        except OSError as e:
            raise CLIError(f"--save-scenario: cannot write {args.save_scenario}: {e.strerror}") from None

    if args.json:
        print_json(
            {
                "criterion": label,
                "kind": kind,
                "biases": list(question.registration.kinds),
                "in_view": in_view,
                "moved": {
                    scene.names[k]: {
                        "from_km": a.tolist(),
                        "to_km": b.tolist(),
                        "from_lat_lon": latlon_json(scenario, *a),
                        "to_lat_lon": latlon_json(scenario, *b),
                    }
                    for k, (a, b) in zip(result.movable, zip(old, new))
                },
                **question.as_dict(result.initial_value, unit, "initial_value"),
                **question.as_dict(result.value, unit),
                "converged": bool(result.success),
                "feasible_starts": int(result.feasible.sum()),
                "reasons": list(result.reasons),
                "unseen_points": result.unseen_points,
                "message": result.message,
                "figures": figures,
                "scenario_file": saved,
            }
        )
        return 1 if result.message else 0
    print(
        f"{scenario.name}: sites for {label} over x {region_box[0]:g}..{region_box[1]:g} km, "
        f"y {region_box[2]:g}..{region_box[3]:g} km ({len(region):,} points); {starts} starts"
    )
    print(f"  {'radar':<8}{'from (x, y) km':>20}{'to (x, y) km':>22}{'moved':>11}")
    for k, (a, b) in zip(result.movable, zip(old, new)):
        print(
            f"  {scene.names[k]:<8}{f'({a[0]:.1f}, {a[1]:.1f})':>20}{f'({b[0]:.1f}, {b[1]:.1f})':>22}"
            f"{np.hypot(*(b - a)):>8.1f} km"
        )
        if scenario.plane is not None:
            print(f"  {'':<8}{latlon_text(scenario, *a)[2:]:>20}{latlon_text(scenario, *b)[2:]:>22}")
    if np.isfinite(result.initial_value):
        change = f"({100 * (result.value / result.initial_value - 1):+.2f} %)"
    else:
        change = (
            "(infinite at the initial sites: a radar on a region point, degenerate geometry, or region "
            "points that some radar does not see)"
        )
    print(
        f"  {label}: {question.text(result.initial_value, unit)} -> {question.text(result.value, unit)} {change}"
    )
    print(
        f"  starts converged {int(result.successes.sum())}/{starts}, feasible {int(result.feasible.sum())}/{starts}; "
        f"reported start {'converged' if result.success else 'did NOT converge'}; {result.seconds:.2f} s"
    )
    if result.message:
        print(f"  no finite optimum: {result.message}")
        if args.save_scenario is not None:
            print(f"  no scenario written to {args.save_scenario}")
    else:
        print(f"  map written to {figures[0]}, convergence to {figures[1]}")
    if saved:
        print(f"  scenario with the optimised sites written to {saved}")
    return 1 if result.message else 0


def run_sensitivities(args) -> int:
    setup_x64()
    from .._design.sensitivity import sensitivities

    scenario = load_scenario_arg(args.scenario)
    question = design_request(args, scenario)
    region_box, region = region_axes(args, scenario, default_box(scenario))
    aggregate = pick(args.aggregate, scenario.study, "aggregate", "mean")
    result = sensitivities(
        scenario.scene,
        region,
        aggregate=aggregate,
        altitude=altitude_km(args.flight_level),
        registration=question.registration,
        criterion=question.criterion,
    )
    u = question.library_unit  # the JSON keys' unit: rad for azimuth, as before; km, ratio or s
    centre = ((region_box[0] + region_box[1]) / 2, (region_box[2] + region_box[3]) / 2)
    if args.json:
        g = result.gradient
        what, who, pct = result.best_upgrade()
        print_json(
            {
                "criterion": result.label,
                "kind": question.kind,
                "biases": list(question.registration.kinds),
                "in_view": question.in_view,
                "region_km": list(region_box),
                "region_centre_lat_lon": latlon_json(scenario, *centre),
                **question.as_dict(result.value, args.unit),
                "per_radar": {
                    name: {
                        f"d_value_d_sigma_range_{u}_per_km": float(g.sigma_range[k]),
                        f"d_value_d_sigma_azimuth{'' if u == 'rad' else f'_{u}_per_rad'}": float(
                            g.sigma_azimuth[k]
                        ),
                        f"d_value_d_n_{u}": float(g.n[k]),
                        f"d_value_d_position_{u}_per_km": [float(v) for v in g.positions[k]],
                        f"halve_sigma_azimuth_{u}": float(result.halve_sigma_azimuth[k]),
                        f"halve_sigma_range_{u}": float(result.halve_sigma_range[k]),
                        f"double_n_{u}": float(result.double_n[k]),
                    }
                    for k, name in enumerate(result.names)
                },
                "best_upgrade": {"change": what, "radar": who, "decrease_percent": pct},
            }
        )
        return 0
    print(
        f"{scenario.name}: region x {region_box[0]:g}..{region_box[1]:g} km, y {region_box[2]:g}..{region_box[3]:g} km "
        f"({len(region):,} points{'; centre' + latlon_text(scenario, *centre)[1:] if scenario.plane else ''})"
    )
    print(result.table(args.unit))
    return 0


def run_optimise(args) -> int:
    targets = {"zone": run_zone, "zones": run_zones, "sites": run_sites}
    if args.target is None:
        raise CLIError(f"say what to optimise: {', '.join(f'azacc optimise {t}' for t in targets)}")
    return targets[args.target](args)
