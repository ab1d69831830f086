"""`azacc optimise zone|zones|sites` and `azacc sensitivities`: the design commands."""

import dataclasses
from pathlib import Path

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
        _add_question_options(p)
    for p in (zone, sites):
        _add_search_options(p)
    for p in (sites, sens):
        _add_region_options(p)
    _add_out_option(zone, "azacc_zone.png")
    _add_out_option(sites, "azacc_sites.png")
    _add_sites_options(sites)


def _add_question_options(p) -> None:
    """What every design command asks: the scenario, the criterion and its kinds, the unit."""
    from .._units import ANGLE_UNITS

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


def _add_search_options(p) -> None:
    """The multistart search of `optimise zone` and `optimise sites`: box, starts, steps, seed."""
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


def _add_region_options(p) -> None:
    """The region of interest of `optimise sites` and `sensitivities`, and its aggregate."""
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


def _add_out_option(p, default: str) -> None:
    p.add_argument(
        "--out",
        metavar="FILE",
        default=default,
        help="figure to write: .png, .svg or .pdf (default: %(default)s)",
    )


def _add_sites_options(sites) -> None:
    """What only `optimise sites` takes: the movable radars and their constraints, the scenario out."""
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


def _convergence_path(out: Path) -> Path:
    return out.with_name(out.stem + "_convergence.png")


def _claim_figures(option: str) -> Path:
    """--out and its convergence plot, claimed before the work."""
    out = figure_path(option)
    claim_output(_convergence_path(out), "--out (its convergence plot)")
    return out


def _search_arguments(args, scenario, question, starts: int, max_steps: int) -> dict:
    """The keyword arguments of `optimise_zone` and `optimise_sites` that both take, from the
    options (else [study], else the command's `starts` and `max_steps`)."""
    study = scenario.study
    altitude = altitude_km(args.flight_level)
    bounds = parse_box(pick(args.bounds, study, "bounds", default_box(scenario)), "--bounds")
    return dict(
        bounds=bounds,
        starts=count_option(pick(args.starts, study, "starts", starts), "--starts"),
        max_steps=count_option(pick(args.max_steps, study, "max_steps", max_steps), "--max-steps"),
        key=seed_key(args.seed),
        altitude=altitude,
        registration=question.registration,
        criterion=question.criterion,
    )


def _save_figures(fig, result, label: str, out: Path) -> list[str]:
    """Write the design map `fig` to `out` and the convergence plot beside it; their paths."""
    from ..plotting import plot_convergence

    save_figure(fig, out, "--out")
    conv = _convergence_path(out)
    save_figure(plot_convergence(result.history, label=label, best=result.best_start), conv, "--out")
    return [str(out), str(conv)]


def run_zone(args) -> int:
    setup_x64()
    from .._design.siting import optimise_zone

    scenario = load_scenario_arg(args.scenario)
    question = design_request(args, scenario)
    request = _search_arguments(args, scenario, question, starts=16, max_steps=100)
    out = _claim_figures(args.out)
    with step_progress() as progress:
        result = optimise_zone(scenario.scene, **request, progress=progress)
    result = dataclasses.replace(result, plane=scenario.plane)
    figures = [] if result.message else _zone_figures(result, scenario, question, request, args.unit, out)
    if args.json:
        print_json({**result.as_dict(args.unit), "figures": figures})
        return 1 if result.message else 0
    bounds, starts = request["bounds"], request["starts"]
    fl = f", FL{args.flight_level:g}" if args.flight_level is not None else ""
    print(
        f"{scenario.name}: best zone for {result.label}{fl} in x {bounds[0]:g}..{bounds[1]:g} km, "
        f"y {bounds[2]:g}..{bounds[3]:g} km ({starts} starts, converged {int(result.successes.sum())}/{starts}, "
        f"{result.seconds:.2f} s)"
    )
    print("\n".join(result.summary(args.unit)))
    if result.message:
        return 1
    print(f"  map written to {figures[0]}, convergence to {figures[1]}")
    return 0


def _zone_figures(result, scenario, question, request: dict, unit: str, out: Path) -> list[str]:
    """The map of the criterion over the box with every start's end and the best point, and the
    convergence plot; their paths."""
    from .._maps.grid import evaluate_grid
    from ..plotting import plot_design

    bounds, label = request["bounds"], result.label
    step = max(bounds[1] - bounds[0], bounds[3] - bounds[2]) / 300
    grid = evaluate_grid(
        scenario.scene,
        axis_lines(bounds[0], bounds[1], step, "x"),
        axis_lines(bounds[2], bounds[3], step, "y"),
        per_radar=question.radar is not None,
        altitude=request["altitude"],
        in_view=question.in_view,
        registration=question.registration,
        kind=question.kind,
    )
    fig = plot_design(
        grid,
        unit=unit,
        radar=question.radar,
        label=label,
        zone_points=result.points,
        title=f"Best zone for {label}, {scenario.name}",
    )
    x, y = (float(v) for v in result.point)
    fig.axes[0].plot(x, y, "*", color="yellow", mec="black", ms=20, zorder=5)
    return _save_figures(fig, result, label, out)


def _sites_arguments(args, scenario, question) -> tuple[dict, tuple]:
    """The keyword arguments of `optimise_sites` from the options (else [study]), and the region's
    box (xmin, xmax, ymin, ymax) km."""
    study = scenario.study
    request = _search_arguments(args, scenario, question, starts=32, max_steps=200)
    movable = pick(args.movable, study, "movable", [])
    if not movable:
        raise CLIError(
            "nothing is movable: name the radars that may move with --movable NAME (or [study] movable)"
        )
    region_box, region = region_axes(args, scenario, default_box(scenario))
    min_sep = pick(args.min_separation, study, "min_separation_km", 0.0)
    polygon = pick(args.allowed_polygon, study, "allowed_polygon")
    if polygon is not None:
        if len(np.ravel(polygon)) % 2:
            raise CLIError("--allowed-polygon takes its vertices as x y pairs (km): an even count of numbers")
        polygon = np.reshape(np.asarray(polygon, dtype=float), (-1, 2))
    # The library's checks, named by the option.
    from .._design.constraints import check_polygon, check_separation

    for option, check in (
        ("--movable", lambda: [scenario.scene.index(name) for name in movable]),
        ("--min-separation", lambda: check_separation(min_sep)),
        ("--allowed-polygon", lambda: polygon is None or check_polygon(polygon)),
    ):
        try:
            check()
        except ValueError as e:
            raise CLIError(f"{option}: {e}") from None
    aggregate = pick(args.aggregate, study, "aggregate", "mean")
    request.update(
        movable=movable, region=region, aggregate=aggregate, min_separation=min_sep, allowed=polygon
    )
    return request, region_box


def _claim_scenario_file(path) -> None:
    if path is not None and Path(path).suffix != ".toml":
        raise CLIError(f"--save-scenario must name a .toml file, got {path}")
    if path is not None:
        claim_output(path, "--save-scenario")


def run_sites(args) -> int:
    setup_x64()
    from .._design.siting import optimise_sites

    scenario = load_scenario_arg(args.scenario)
    question = design_request(args, scenario)
    _claim_scenario_file(args.save_scenario)
    request, region_box = _sites_arguments(args, scenario, question)
    out = _claim_figures(args.out)
    with step_progress() as progress:
        result = optimise_sites(scenario.scene, **request, progress=progress)
    result = dataclasses.replace(result, plane=scenario.plane)
    figures = []
    saved = None
    if not result.message:  # nothing finite to draw or save otherwise
        figures = _sites_figures(result, scenario, question, request, region_box, args.unit, out)
        saved = _save_scenario(scenario, result, args.save_scenario)
    if args.json:
        print_json({**result.as_dict(args.unit), "figures": figures, "scenario_file": saved})
        return 1 if result.message else 0
    print(
        f"{scenario.name}: sites for {result.label} over x {region_box[0]:g}..{region_box[1]:g} km, "
        f"y {region_box[2]:g}..{region_box[3]:g} km ({len(request['region']):,} points); {request['starts']} starts"
    )
    print("\n".join(result.summary(args.unit)))
    if result.message and args.save_scenario is not None:
        print(f"  no scenario written to {args.save_scenario}")
    if not result.message:
        print(f"  map written to {figures[0]}, convergence to {figures[1]}")
    if saved:
        print(f"  scenario with the optimised sites written to {saved}")
    return 1 if result.message else 0


def _save_scenario(scenario, result, path) -> str | None:
    """Write the scenario with the optimised sites to --save-scenario, if given; its path."""
    from .._scenario import write_scenario

    if path is None:
        return None
    try:
        write_scenario(dataclasses.replace(scenario, scene=result.scene), staged(path))
    except OSError as e:
        raise CLIError(f"--save-scenario: cannot write {path}: {e.strerror}") from None
    return str(path)


def _sites_map(result, scene, question, request: dict, region_box):
    """(map, its label, its radar) under the sites: with one movable radar, the objective itself
    against that radar's site; else the criterion at the new sites over the box and the region."""
    from .._design.siting import landscape_axes, site_landscape
    from .._maps.grid import GridMap, evaluate_grid

    bounds, region = request["bounds"], request["region"]
    if len(result.movable) == 1:
        xs, ys = landscape_axes(bounds, region)
        keys = ("aggregate", "altitude", "registration", "criterion")
        values = site_landscape(scene, result.movable[0], xs, ys, region, **{k: request[k] for k in keys})
        positions = np.asarray(result.scene.positions)
        grid = GridMap(
            xs, ys, values, None, result.scene.names, positions, biases=result.biases, kind=result.kind
        )
        return grid, f"{result.label} over the region vs site of {scene.names[result.movable[0]]}", None
    lo = np.minimum(bounds, region_box)[[0, 2]]
    hi = np.maximum(bounds, region_box)[[1, 3]]
    step = max(hi - lo) / 300
    grid = evaluate_grid(
        result.scene,
        axis_lines(lo[0], hi[0], step, "x"),
        axis_lines(lo[1], hi[1], step, "y"),
        per_radar=question.radar is not None,
        altitude=request["altitude"],
        in_view=question.in_view,
        registration=question.registration,
        kind=question.kind,
    )
    return grid, question.label(), question.radar


def _sites_figures(result, scenario, question, request: dict, region_box, unit: str, out: Path) -> list[str]:
    """The map with the old and new sites, the box, the region and the polygon, and the
    convergence plot; their paths."""
    from ..plotting import plot_design

    grid, map_label, map_radar = _sites_map(result, scenario.scene, question, request, region_box)
    moved = list(result.movable)
    fig = plot_design(
        grid,
        unit=unit,
        radar=map_radar,
        label=map_label,
        old_sites=result.initial_sites,
        new_sites=np.asarray(result.scene.positions)[moved],
        region_box=region_box,
        bounds=request["bounds"],
        polygon=request["allowed"],
        title=f"Sites for {result.label}, {scenario.name}",
    )
    return _save_figures(fig, result, result.label, out)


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
    centre = ((region_box[0] + region_box[1]) / 2, (region_box[2] + region_box[3]) / 2)
    if args.json:
        print_json(
            {
                "criterion": result.label,
                "kind": question.kind,
                "biases": list(question.registration.kinds),
                "in_view": question.in_view,
                "region_km": list(region_box),
                "region_centre_lat_lon": latlon_json(scenario, *centre),
                **question.as_dict(result.value, args.unit),
                **result.as_dict(),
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
