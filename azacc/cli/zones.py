"""`azacc optimise zones`: several observation zones at once, a calibration campaign."""

from .common import (
    CLIError,
    add_kind_options,
    altitude_km,
    count_option,
    default_box,
    figure_path,
    kinds_of,
    load_scenario_arg,
    parse_box,
    pick,
    print_json,
    save_figure,
    seed_key,
    setup_x64,
    step_progress,
    velocity_arg,
)


def add_parser(osub) -> None:
    """Add the `zones` target to the `azacc optimise` subparsers `osub`."""
    p = osub.add_parser(
        "zones",
        help="several zones pooled: where a calibration campaign should fly",
        description="Place COUNT observation zones in a box together so that a criterion of their "
        "pooled bias covariance is smallest. Each zone is flown by its own track; a radar "
        "that sees no zone has an unestimated bias (+inf). The value printed is the exact "
        "criterion at the zones found, with sharp coverage.",
    )
    p.add_argument("--count", type=int, default=3, metavar="N", help="number of zones (default: %(default)s)")
    add_kind_options(p)
    p.add_argument(
        "--criterion",
        metavar="KIND|worst[:KIND]",
        help="a kind among --biases (its J over all radars; default: the first kind), or worst[:KIND], "
        "the worst radar's σ of the kind",
    )
    p.add_argument("--radar", metavar="NAME", help="minimise this radar's σ of the criterion's kind instead")
    p.add_argument(
        "--scenario",
        metavar="FILE.toml",
        help="scenario file, or a built-in scenario's name (default: novosibirsk)",
    )
    p.add_argument(
        "--bounds",
        nargs=4,
        type=float,
        metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
        help="box the zones must lie in, km (default: [study] bounds, else the [map] region, else the "
        "radars' extent, padded)",
    )
    p.add_argument(
        "--flight-level",
        type=float,
        metavar="FL",
        help="target flight level (hundreds of feet) for the radar horizon; default: no horizon limit",
    )
    p.add_argument(
        "--weights",
        nargs="+",
        type=float,
        metavar="W",
        help="count multiplier of each zone (a leg flown twice as long counts 2); default 1 each",
    )
    p.add_argument("--starts", type=int, metavar="N", help="number of starts (default: the library's, 16)")
    p.add_argument(
        "--max-steps", type=int, metavar="N", help="BFGS steps per start (default: the library's, 200)"
    )
    p.add_argument(
        "--seed", type=int, help="random starts from this seed (default: deterministic Halton starts)"
    )
    p.add_argument("--json", action="store_true", help="print the result as JSON (library and display units)")
    p.add_argument(
        "--plot", metavar="FILE", help="write a map of the zones over the radars: .png, .svg or .pdf"
    )


def _search_options(args) -> dict:
    """The optimiser's settings given on the command line (the library's defaults otherwise)."""
    options = {}
    if args.starts is not None:
        options["starts"] = count_option(args.starts, "--starts")
    if args.max_steps is not None:
        options["max_steps"] = count_option(args.max_steps, "--max-steps")
    return options


def _level(args) -> str:
    return "" if args.flight_level is None else f", FL{args.flight_level:g}"


def _plot(args, scenario, result, box, altitude, path) -> list[str]:
    """Draw the zones over the radars into `path` (None: no figure); the files written."""
    if path is None:
        return []
    from ..plotting import plot_zones

    title = f"{len(result.zones)} zones for {result.label()}, {scenario.name}{_level(args)}"
    fig = plot_zones(scenario.scene, result, altitude=altitude, bounds=box, plane=scenario.plane, title=title)
    save_figure(fig, path, "--plot")
    return [str(path)]


def run(args) -> int:
    """Run `azacc optimise zones` with the parsed `args`; returns the exit status."""
    setup_x64()
    from .._design.campaign import optimise_zones

    scenario = load_scenario_arg(args.scenario)
    scene = scenario.scene
    kinds = kinds_of(args, scenario)
    reference = None if args.no_reference else scenario.reference
    count = count_option(args.count, "--count", "zones")
    if args.radar is not None and args.radar not in scene.names:
        raise CLIError(f"--radar: unknown radar {args.radar!r}; the scenario has {', '.join(scene.names)}")
    box = parse_box(pick(args.bounds, scenario.study, "bounds", default_box(scenario)), "--bounds")
    altitude = altitude_km(args.flight_level)
    plot = None if args.plot is None else figure_path(args.plot, "--plot")
    options = _search_options(args)
    progress = step_progress("surrogate", "")
    try:
        with progress:
            result = optimise_zones(
                scene,
                box,
                count,
                kinds,
                args.criterion,
                args.radar,
                velocity_arg(args),
                reference,
                weights=args.weights,
                key=seed_key(args.seed),
                altitude=altitude,
                progress=progress,
                **options,
            )
    except ValueError as e:
        raise CLIError(str(e)) from None
    figures = _plot(args, scenario, result, box, altitude, plot)
    if args.json:
        print_json({"scenario": scenario.name, **result.as_dict(scenario.plane), "figures": figures})
        return 0
    where = f"x {box[0]:g}..{box[1]:g} km, y {box[2]:g}..{box[3]:g} km"
    print(
        f"{scenario.name}: {count} zones for {result.label()}, biases {', '.join(result.kinds)}, "
        f"in {where}{_level(args)} ({result.outcome()})"
    )
    print("\n".join(result.summary(scenario.plane)))
    if figures:
        print(f"  map written to {figures[0]}")
    return 0
