"""`azacc map`: J or J_k of one kind over a region, a picture and a summary."""

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from .._units import from_rad
from .common import (
    CLIError,
    add_kind_options,
    altitude_km,
    axis_lines,
    claim_output,
    count_option,
    criterion_name,
    default_box,
    figure_path,
    grid_progress,
    kinds_of,
    load_scenario_arg,
    nice_step,
    parse_criterion,
    print_json,
    registration_arg,
    save_figure,
    setup_x64,
    staged,
)


def add_parser(sub) -> None:
    """Add this command's options to the `azacc` parser."""
    m = sub.add_parser(
        "map",
        help="map J or J_k over a region and write a PNG",
        description="Map J (or J_k of one radar) over a region, write a PNG and print a summary. "
        "With no options: the paper's Fig. 2 (Novosibirsk scenario).",
    )
    _add_what_options(m)
    _add_how_options(m)
    add_kind_options(m)


def _add_what_options(m) -> None:
    """What to map: the scenario, the figure, the criterion and its unit, the region and step."""
    from .._units import ANGLE_UNITS

    m.add_argument(
        "--scenario",
        metavar="FILE.toml",
        help="scenario file, or a built-in scenario's name (default: novosibirsk)",
    )
    m.add_argument(
        "--out",
        metavar="FILE",
        default="azacc_map.png",
        help="figure to write: .png, .svg or .pdf (default: %(default)s)",
    )
    m.add_argument(
        "--criterion",
        default="J",
        metavar="J[:KIND]|J_view[:KIND]|J_k[:KIND]=NAME",
        help="J (every radar's bias of a kind: with coverage +inf where a radar does not see the point), "
        "J_view (J over the radars in view of each point: a one-zone view) or J_k=NAME (the bias of "
        "radar NAME); :KIND picks the kind (default: the first of --biases), e.g. J:range or "
        "J_k:gain=A; default J",
    )
    m.add_argument("--unit", default="deg", choices=list(ANGLE_UNITS), help="angle unit (default: deg)")
    m.add_argument(
        "--region",
        nargs=4,
        type=float,
        metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
        help="map extent, km (default: the scenario's [map] region, else the radars' extent "
        "padded; the built-in scenario's is the paper's -100 300 -100 500)",
    )
    m.add_argument(
        "--step",
        type=float,
        metavar="KM",
        help="grid spacing, km (default: [map] step_km, else about 1/500 of the extent)",
    )


def _add_how_options(m) -> None:
    """How to map it: the schedule, the horizon, the drawing, the files and the JSON."""
    m.add_argument(
        "--schedule",
        choices=["balanced", "exact"],
        default="balanced",
        help="balanced: the closed form (8); exact: eq. (5) for the radars' real scan instants "
        "(needs scan_period_s and window_s in the scenario)",
    )
    m.add_argument(
        "--graticule",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="draw latitude/longitude lines on maps of geodetic scenarios (default: on)",
    )
    m.add_argument(
        "--flight-level",
        type=float,
        metavar="FL",
        help="target flight level (hundreds of feet) for the radar horizon; default: no horizon limit",
    )
    m.add_argument(
        "--save-grid",
        metavar="FILE",
        help="also write the numbers: FILE.npz (NumPy) or FILE.nc (NetCDF, xarray)",
    )
    m.add_argument(
        "--vmax",
        type=float,
        metavar="VALUE",
        help="top of the colour scale, in the criterion's unit (default: the 90th percentile; higher values "
        "share the top colour)",
    )
    m.add_argument("--levels", type=int, default=20, metavar="N", help="colour levels (default: %(default)s)")
    m.add_argument(
        "--json", action="store_true", help="print the summary as JSON (values in the criterion's unit)"
    )


@dataclasses.dataclass(frozen=True)
class MapRequest:
    """What `azacc map` was asked, its options read and checked: the criterion (`radar` name or
    None, `kind`, `in_view`) and what is estimated (`kinds`, `registration`), the grid (`box`
    km, `step` km, axes `x`, `y` km), where the radars see (`coverage`, a `Coverage`: the
    horizon at --flight-level) and when they measure (`schedule`: `Balanced()`, or the
    scenario's `Scans` for --schedule exact)."""

    kinds: tuple
    radar: str | None
    kind: str
    in_view: bool
    registration: object
    box: tuple
    step: float
    x: np.ndarray
    y: np.ndarray
    coverage: object = None
    schedule: object = None

    @property
    def exact(self) -> bool:
        """Whether the schedule is the radars' real scans (eq. 5), not the balanced one."""
        from .._engine.sensors import Scans

        return isinstance(self.schedule, Scans)


def _map_request(args, scenario) -> MapRequest:
    """The criterion and the grid of the options (else the scenario's [map] table, else the
    radars' extent)."""
    kinds = kinds_of(args, scenario)
    radar, kind, in_view = parse_criterion(args.criterion, scenario.scene.names, kinds)
    registration = registration_arg(args, scenario, kinds)
    xmin, xmax, ymin, ymax = args.region if args.region is not None else default_box(scenario)
    step = (
        args.step
        if args.step is not None
        else scenario.map.get("step_km", nice_step(xmax - xmin, ymax - ymin))
    )
    if not (np.isfinite(step) and step > 0):
        raise CLIError(f"--step must be a positive number of km, got {step:g}")
    x = axis_lines(xmin, xmax, step, "x")
    y = axis_lines(ymin, ymax, step, "y")
    return MapRequest(tuple(kinds), radar, kind, in_view, registration, (xmin, xmax, ymin, ymax), step, x, y)


def _claim_outputs(args, out: Path) -> None:
    """--save-grid and the difference map of --schedule exact, checked before the work."""
    if args.save_grid and Path(args.save_grid).suffix not in (".npz", ".nc"):
        raise CLIError(f"--save-grid must end in .npz or .nc, got {args.save_grid}")
    if args.save_grid and Path(args.save_grid).suffix == ".nc":
        import importlib.util

        if importlib.util.find_spec("xarray") is None:  # before the map is computed, not after
            raise CLIError("--save-grid FILE.nc needs xarray: pip install 'azacc[netcdf]', or use FILE.npz")
    if args.save_grid:
        claim_output(args.save_grid, "--save-grid")
    if args.schedule == "exact":
        claim_output(_difference_path(out), "--out (its difference map)")


def _difference_path(out: Path) -> Path:
    return out.with_name(out.stem + "_difference.png")


def run_map(args) -> int:
    setup_x64()
    from .._engine.biases import display_unit
    from .._engine.coverage import Coverage
    from .._engine.criteria import background_floor
    from .._engine.requests import Balanced
    from .._maps.grid import explain_infinite

    scenario = load_scenario_arg(args.scenario)
    request = _map_request(args, scenario)
    out = figure_path(args.out)
    levels = count_option(args.levels, "--levels")
    _claim_outputs(args, out)
    start = time.perf_counter()
    request = dataclasses.replace(
        request,
        coverage=Coverage(altitude_km(args.flight_level)),
        schedule=scenario.require_scans() if args.schedule == "exact" else Balanced(),
    )
    radar = request.radar
    grid = _evaluate(scenario, request, per_radar=radar is not None or bool(args.save_grid))
    elapsed = time.perf_counter() - start
    reason = explain_infinite(
        scenario.scene, grid, radar, registration=request.registration, altitude=request.coverage.altitude
    )
    if reason is not None:
        raise CLIError(reason)
    unit = display_unit(request.kind, args.unit)
    # The map knows its scenario and plane: the file it is saved to and its summary name them.
    grid = dataclasses.replace(grid, scenario=scenario.name, plane=scenario.plane)
    _write_map(args, scenario, request, grid, unit, levels, out)
    floor = background_floor(scenario.scene, request.registration, radar)
    lines = _summary_lines(args, scenario, request, grid, floor, unit, out, elapsed)
    if args.json:
        print_json(
            {
                "scenario": scenario.name,
                **grid.as_dict(radar, args.unit),
                "biases": list(request.kinds),
                "region_km": list(request.box),
                "step_km": request.step,
                "points": request.x.size * request.y.size,
                "seconds": elapsed,
                "floor": None if floor is None else float(from_rad(floor, unit)),
                "figure": str(out),
                "grid": args.save_grid,
                "summary": lines,
            }
        )
    else:
        print("\n".join(lines))
    return 0


def _evaluate(scenario, request: MapRequest, per_radar: bool):
    """The map of `request` over its grid, with progress on stderr."""
    from .._maps.grid import evaluate_grid

    with grid_progress() as progress:
        return evaluate_grid(
            scenario.scene,
            request.x,
            request.y,
            per_radar=per_radar,
            coverage=request.coverage,
            schedule=request.schedule,
            progress=progress,
            registration=request.registration,
            kind=request.kind,
            in_view=request.in_view,
        )


def _write_map(args, scenario, request: MapRequest, grid, unit: str, levels: int, out: Path) -> None:
    """The map's figure to --out and, with --save-grid, its numbers."""
    from ..plotting import plot_map

    label = criterion_name(request.radar, request.kind, request.in_view)
    title = f"{label}{' (over the radars in view)' if request.in_view else ''}, {scenario.name}: " + (
        "real scan schedule, eq. (5)" if request.exact else "balanced schedules, eq. (8)"
    )
    if args.flight_level is not None:
        title += f", FL{args.flight_level:g}"
    graticule = args.graticule and scenario.plane is not None
    save_figure(
        plot_map(
            grid,
            request.radar,
            unit=unit,
            title=title,
            plane=scenario.plane if graticule else None,
            levels=levels,
            vmax=args.vmax,
            label=label,
        ),
        out,
        "--out",
    )
    if args.save_grid:
        # evaluate_grid records the altitude and the schedule; the file also names the scenario
        # and, for a geodetic one, its tangent plane (lat/lon of the points, the CF grid mapping).
        try:
            grid.save(staged(args.save_grid), unit=unit)
        except OSError as e:
            raise CLIError(f"--save-grid: cannot write {args.save_grid}: {e.strerror}") from None


def _summary_lines(args, scenario, request: MapRequest, grid, floor, unit: str, out: Path, elapsed: float):
    """The summary: the header, the map's own (`GridMap.summary`), what is estimated, the exact
    schedule's difference, the background floor, the files written."""
    label = criterion_name(request.radar, request.kind, request.in_view)
    xmin, xmax, ymin, ymax = request.box
    lines = [
        f"{scenario.name}: {label} over x {xmin:g}..{xmax:g} km, y {ymin:g}..{ymax:g} km, "
        f"step {request.step:g} km ({request.x.size * request.y.size:,} points, {elapsed:.2f} s)",
        *grid.summary(request.radar, args.unit),
    ]
    reference = request.registration.reference
    if floor is None:
        lines.append(
            f"  biases estimated together: {', '.join(request.kinds)}"
            + (
                f"; reference sensor: σ {1000 * reference.sigma_position:g} m, {reference.n:g} reports"
                if reference
                else ""
            )
        )
    if request.exact:
        lines.append(_exact_difference(scenario, request, grid, label, out))
    if floor is not None:
        lines.append(grid.floor_line(floor, request.radar, unit))
    lines.append(f"  map written to {out}" + (f", grid to {args.save_grid}" if args.save_grid else ""))
    return lines


def _exact_difference(scenario, request: MapRequest, grid, label: str, out: Path) -> str:
    """Map the exact schedule's criterion against the balanced closed form (8) to the difference
    figure beside --out; the summary's line of how far they differ."""
    from .._maps.grid import evaluate_grid
    from ..plotting import plot_difference

    radar = request.radar
    closed_grid = evaluate_grid(
        scenario.scene,
        request.x,
        request.y,
        per_radar=radar is not None,
        coverage=request.coverage,
        in_view=request.in_view,
    )
    values, closed = grid.criterion(radar), closed_grid.criterion(radar)
    both = np.isfinite(values) & np.isfinite(closed)
    diff = np.abs(values[both] / closed[both] - 1)
    diff_out = _difference_path(out)
    save_figure(
        plot_difference(
            grid,
            closed_grid,
            radar,
            title=f"{label}, {scenario.name}: real schedule (5) against balanced (8)",
        ),
        diff_out,
        "--out",
    )
    return (
        f"  exact schedule against the balanced closed form (8): differs by at most {100 * diff.max():.3g} % "
        f"(median {100 * np.median(diff):.2g} %); difference map written to {diff_out}"
    )
