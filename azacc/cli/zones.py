"""`azacc optimise zones`: several observation zones at once, a calibration campaign."""

import numpy as np

from .common import (
    CLIError,
    add_kind_options,
    altitude_km,
    count_option,
    default_box,
    figure_path,
    format_value,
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


def _criterion_label(result, names) -> str:
    if result.radar is not None:
        return f"σ {result.kind} of {names[result.radar]}"
    if result.worst:
        return f"worst radar's σ {result.kind}"
    return f"J ({result.kind}, all radars)"


def run(args) -> int:
    """Run `azacc optimise zones` with the parsed `args`; returns the exit status."""
    setup_x64()
    from .._design.campaign import optimise_zones
    from .._engine.biases import KINDS, display_unit, to_display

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
    options = {}
    if args.starts is not None:
        options["starts"] = count_option(args.starts, "--starts")
    if args.max_steps is not None:
        options["max_steps"] = count_option(args.max_steps, "--max-steps")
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
    names = scene.names
    kind = result.kind
    unit = display_unit(kind)
    sigmas = result.sigmas()
    weak = names.index(result.weakest())
    latlon = None
    if scenario.plane is not None:
        lat, lon = scenario.plane.to_geodetic(result.zones)
        latlon = np.stack([lat, lon], -1)
    label = _criterion_label(result, names)
    figures = []
    if plot is not None:
        from ..plotting import plot_zones

        title = f"{count} zones for {label}, {scenario.name}"
        if args.flight_level is not None:
            title += f", FL{args.flight_level:g}"
        fig = plot_zones(
            scene,
            result,
            altitude=altitude,
            bounds=box,
            plane=scenario.plane,
            title=title,
        )
        save_figure(fig, plot, "--plot")
        figures.append(str(plot))
    if args.json:
        print_json(
            {
                "scenario": scenario.name,
                "biases": list(result.kinds),
                "criterion": {
                    "kind": kind,
                    "worst": result.worst,
                    "radar": None if result.radar is None else names[result.radar],
                    "label": label,
                },
                "zones_km": result.zones.tolist(),
                "zones_lat_lon_deg": None if latlon is None else latlon.tolist(),
                "weights": result.weights.tolist(),
                "seen_by": [[names[k] for k in np.flatnonzero(row)] for row in result.seen],
                "value": float(result.value),
                "value_unit": KINDS[kind].unit,
                "value_display": float(to_display(kind, result.value)),
                "display_unit": unit,
                "sigmas": {
                    name: {
                        k: {
                            "value": float(sigmas[k][i]),
                            "unit": KINDS[k].unit,
                            "display": float(to_display(k, sigmas[k][i])),
                            "display_unit": display_unit(k),
                        }
                        for k in result.kinds
                    }
                    for i, name in enumerate(names)
                },
                "weakest_radar": names[weak],
                "converged": bool(result.success),
                "steps": int(result.steps),
                "seconds": float(result.seconds),
                "starts": [
                    {"zones_km": z.tolist(), "value": float(v), "reason": r}
                    for z, v, r in zip(result.zones_per_start, result.values, result.reasons)
                ],
                "figures": figures,
            }
        )
        return 0
    where = f"x {box[0]:g}..{box[1]:g} km, y {box[2]:g}..{box[3]:g} km"
    level = "" if args.flight_level is None else f", FL{args.flight_level:g}"
    starts = len(result.values)
    print(
        f"{scenario.name}: {count} zones for {label}, biases {', '.join(result.kinds)}, in {where}{level} "
        f"({starts} starts, converged {int(result.successes.sum())}/{starts}, identifiable "
        f"{int(np.isfinite(result.values).sum())}/{starts}, {result.seconds:.2f} s)"
    )
    for z, (x, y) in enumerate(result.zones):
        place = "" if latlon is None else f"  {latlon[z, 0]:.4f}°N {latlon[z, 1]:.4f}°E"
        seen = ", ".join(names[k] for k in np.flatnonzero(result.seen[z])) or "no radar"
        print(f"  zone {z + 1}: ({x:.1f}, {y:.1f}) km{place}  weight {result.weights[z]:g}, seen by {seen}")
    if np.isfinite(result.value):
        print(
            f"  {label} = {format_value(float(to_display(kind, result.value)), unit)} "
            f"({'converged' if result.success else 'NOT converged'}, {result.steps} steps)"
        )
    else:
        print(
            f"  {label} = inf: no start found an identifiable campaign (a radar sees no zone, or its "
            "kinds cannot be told apart); try more --count, --starts, or a larger --bounds"
        )
    header = "".join(f"{f'σ {k}, {display_unit(k)}':>18}" for k in result.kinds)
    print(f"  {'radar':<8}{header}")
    for i, name in enumerate(names):
        row = "".join(f"{to_display(k, sigmas[k][i]):>18.4g}" for k in result.kinds)
        print(f"  {name:<8}{row}")
    print(
        f"  weakest radar for {kind}: {names[weak]} "
        f"(σ {format_value(float(to_display(kind, sigmas[kind][weak])), unit)})"
    )
    if figures:
        print(f"  map written to {figures[0]}")
    return 0
