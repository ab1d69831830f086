"""The `azacc` command line. It sits at the edge: it imports the core, never the reverse."""

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

_DEFAULT_SCENARIO = "novosibirsk"


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


def _parser() -> argparse.ArgumentParser:
    from ._units import ANGLE_UNITS

    parser = argparse.ArgumentParser(
        prog="azacc",
        description="Accuracy of radar azimuth-bias estimation (after D. A. Bedin).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    m = sub.add_parser(
        "map",
        help="map J or J_k over a region and write a PNG",
        description="Map J (or J_k of one radar) over a region, write a PNG and print a summary. "
        "With no options: the paper's Fig. 2 (Novosibirsk scenario).",
    )
    m.add_argument(
        "--scenario",
        metavar="FILE.toml",
        help="scenario file, or a built-in scenario's name (default: novosibirsk)",
    )
    m.add_argument(
        "--out", metavar="FILE.png", default="azacc_map.png", help="PNG to write (default: %(default)s)"
    )
    m.add_argument(
        "--criterion",
        default="J",
        metavar="J[:KIND]|J_k[:KIND]=NAME",
        help="J (all biases of a kind) or J_k=NAME (the bias of radar NAME); :KIND picks the kind "
        "(default: the first of --biases), e.g. J:range or J_k:gain=A; default J",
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
    _kind_options(m)
    sub.add_parser("scenarios", help="list the built-in scenarios")

    opt = sub.add_parser(
        "optimise",
        help="optimise observation zones or radar sites",
        description="Gradient-based design with many starts (BFGS, optimistix).",
    )
    osub = opt.add_subparsers(dest="target", metavar="TARGET")
    zone = osub.add_parser(
        "zone",
        help="the point of a box where J (or J_k) is smallest",
        description="Find where J, or one radar's J_k, is smallest inside a box.",
    )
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
            "--scenario",
            metavar="FILE.toml",
            help="scenario file, or a built-in scenario's name (default: novosibirsk)",
        )
        p.add_argument(
            "--criterion", metavar="J|J_k=NAME", help="J (default) or J_k=NAME; or [study] criterion"
        )
        p.add_argument("--unit", default="deg", choices=list(ANGLE_UNITS), help="angle unit (default: deg)")
    for p in (zone, sites):
        p.add_argument(
            "--bounds",
            nargs=4,
            type=float,
            metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
            help="box the zone or sites must lie in, km (default: [study] bounds)",
        )
        p.add_argument(
            "--starts", type=int, metavar="N", help="number of starts (default: 16 zone, 32 sites)"
        )
        p.add_argument(
            "--max-steps", type=int, metavar="N", help="BFGS steps per start (default: 100 zone, 200 sites)"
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
        "--out", metavar="FILE.png", default="azacc_zone.png", help="PNG to write (default: %(default)s)"
    )
    sites.add_argument(
        "--out", metavar="FILE.png", default="azacc_sites.png", help="PNG to write (default: %(default)s)"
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
        "--allowed-polygon",
        nargs="+",
        type=float,
        metavar="X Y",
        help="vertices x1 y1 x2 y2 ... (km) of a polygon the moved radars must stay in",
    )
    simp = sub.add_parser(
        "simulate",
        help="simulate radar plots of random straight traffic to a CSV file",
        description="Simulate plots (eq. 1, rotating radars) of random straight tracks "
        "through a region and write them as CSV (time_s, radar, range_m, azimuth_deg, "
        "aircraft), with the truth beside it as JSON.",
    )
    simp.add_argument(
        "--scenario",
        metavar="FILE.toml",
        help="scenario file, or a built-in scenario's name (default: novosibirsk)",
    )
    simp.add_argument(
        "--out", metavar="PLOTS.csv", default="azacc_plots.csv", help="CSV to write (default: %(default)s)"
    )
    simp.add_argument("--seed", type=int, default=0, help="random seed (default: 0); the run is reproducible")
    simp.add_argument("--aircraft", type=int, default=10, help="number of aircraft (default: 10)")
    simp.add_argument(
        "--duration",
        type=float,
        default=600.0,
        metavar="S",
        help="flight time of each aircraft, s (default: 600)",
    )
    simp.add_argument(
        "--speed", type=float, default=0.23, metavar="KM_S", help="ground speed, km/s (default: 0.23)"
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
        simp.add_argument(option, action="append", default=[], metavar=meta, help=f"true {what}; repeatable")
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

    est = sub.add_parser(
        "estimate",
        help="estimate the radars' biases from a plot CSV file",
        description="Estimate every radar's biases (azimuth; with --biases also range offset, range "
        "gain and time offset) from plots by nonlinear least squares over straight legs (optimistix "
        "Levenberg-Marquardt), with outlier gating.",
    )
    est.add_argument(
        "plots",
        metavar="PLOTS.csv",
        help="plot file: time_s, radar, range_m, azimuth_deg[, aircraft][, altitude_m]",
    )
    est.add_argument(
        "--biases",
        metavar="KIND[,KIND...]",
        help="bias kinds to estimate: azimuth, range, gain, time (default: [study] biases, else azimuth)",
    )
    est.add_argument(
        "--scenario",
        metavar="FILE.toml",
        help="scenario file naming the radars (default: built-in Novosibirsk)",
    )
    est.add_argument(
        "--json",
        action="store_true",
        help='print {"biases": {"NAME": {"bias_deg": ..., "std_deg": ..., "range_m": ..., "range_std_m": ...}}} '
        "with the keys of the kinds estimated (gain_ppm, time_s …)",
    )
    est.add_argument(
        "--flight-level",
        type=float,
        metavar="FL",
        help="the ranges are slant ranges of aircraft at this flight level (for files without an "
        "altitude_m column)",
    )
    est.add_argument(
        "--leg-duration",
        type=float,
        metavar="S",
        help="cut each aircraft's track into straight legs of at most S seconds (default: one leg)",
    )
    est.add_argument(
        "--gate",
        type=float,
        default=1e-4,
        metavar="P",
        help="reject a plot whose residual a good plot would exceed with probability P (default: 1e-4)",
    )
    return parser


def _kind_options(p) -> None:
    """--biases, --velocity and --no-reference: the registration model's options."""
    p.add_argument(
        "--biases",
        metavar="KIND[,KIND...]",
        help="bias kinds estimated together: azimuth, range, gain, time (default: [study] biases, else azimuth)",
    )
    p.add_argument(
        "--velocity",
        nargs=2,
        type=float,
        metavar=("VX", "VY"),
        help='the aircraft\'s velocity, km/s (needed with the "time" kind)',
    )
    p.add_argument(
        "--no-reference", action="store_true", help="ignore the scenario's [[reference]] sensor (ADS-B)"
    )


def _kinds_of(args, scenario) -> tuple[str, ...]:
    from ._biases import bias_kinds

    try:
        return bias_kinds(args.biases if args.biases is not None else scenario.biases)
    except ValueError as e:
        raise CLIError(f"--biases: {e}") from None


def _nice_step(width: float, height: float) -> float:
    """1, 2 or 5 × 10^k km, giving about 500 grid lines along the longer side."""
    raw = max(width, height) / 500
    power = 10 ** np.floor(np.log10(raw))
    return float(power * min((m for m in (1, 2, 5, 10) if m * power >= raw), default=10))


# Grid lines along one axis beyond which a request is refused before anything is allocated.
_MAX_AXIS_LINES = 1_000_000


def _axis(
    lo: float, hi: float, step: float, name: str, region="--region", step_option="--step"
) -> np.ndarray:
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise CLIError(
            f"{region}: the bounds must be finite numbers of km, got {name}min {lo:g}, {name}max {hi:g}"
        )
    if lo >= hi:
        raise CLIError(f"{region}: {name}min must be below {name}max, got {lo:g} and {hi:g}")
    if not (np.isfinite(step) and step > 0):
        raise CLIError(f"{step_option} must be a positive number of km, got {step:g}")
    count = int(np.floor((hi - lo) / step + 1e-9)) + 1
    if count < 2:
        raise CLIError(f"{step_option} {step:g} km leaves fewer than two grid lines along {name}")
    if count > _MAX_AXIS_LINES:
        raise CLIError(
            f"{step_option} {step:g} km gives {count:,} grid lines along {name} ({hi - lo:g} km): "
            f"at most {_MAX_AXIS_LINES:,}; use a coarser {step_option} or a smaller {region}"
        )
    return lo + step * np.arange(count)


def _load(path: str | None):
    """A scenario file, or a built-in scenario by name (`azacc scenarios` lists them)."""
    from . import scenarios
    from ._scenario import read_scenario

    if path is None:
        return scenarios.builtin(_DEFAULT_SCENARIO)
    if not Path(path).exists() and path in scenarios.names():
        return scenarios.builtin(path)
    return read_scenario(path)


def _radar_of(criterion: str, names: tuple[str, ...]) -> str | None:
    if criterion == "J":
        return None
    if criterion.startswith("J_k="):
        name = criterion.removeprefix("J_k=")
        if name not in names:
            raise CLIError(f"--criterion: unknown radar {name!r}; the scenario has {', '.join(names)}")
        return name
    raise CLIError(f"--criterion must be J or J_k=NAME, got {criterion!r}")


def _criterion_of(criterion: str, names: tuple[str, ...], kinds: tuple[str, ...]) -> tuple[str | None, str]:
    """(radar or None, kind) of --criterion J[:KIND] or J_k[:KIND]=NAME."""
    head, sep, name = criterion.partition("=")
    base, colon, kind = head.partition(":")
    if base not in ("J", "J_k") or (base == "J") == bool(sep) or (colon and not kind):
        raise CLIError(f"--criterion must be J[:KIND] or J_k[:KIND]=NAME, got {criterion!r}")
    kind = kind or kinds[0]
    if kind not in kinds:
        raise CLIError(f"--criterion: kind {kind!r} is not among --biases ({', '.join(kinds)})")
    return (_radar_of(f"J_k={name}", names) if sep else None), kind


class _Progress:
    """A one-line progress report on a terminal's stderr (nothing when stderr is not a terminal)."""

    def __init__(self, describe):
        self.describe = describe
        self.shown = False

    def __call__(self, *state) -> None:
        if sys.stderr.isatty():
            print(f"\r  {self.describe(*state)}", end="", file=sys.stderr, flush=True)
            self.shown = True

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        if self.shown:
            print(file=sys.stderr)


def _grid_progress():
    return _Progress(
        lambda done, total: f"evaluated {done:,} of {total:,} points ({100 * done / total:.0f} %)"
    )


def _step_progress():
    return _Progress(
        lambda steps, total, best: f"step {steps} of at most {total}: best objective {best:.6g} × floor"
    )


def _fmt(value: float, unit: str) -> str:
    return f"{value:.4g} {unit}"


def _altitude_km(flight_level: float | None) -> float | None:
    """--flight-level (hundreds of feet) in km, or None."""
    if flight_level is None:
        return None
    if not (np.isfinite(flight_level) and flight_level >= 0):
        raise CLIError(f"--flight-level must be ≥ 0, got {flight_level:g}")
    return flight_level * 100 * 0.3048 / 1000


def _run_map(args) -> int:
    _setup_x64()
    from ._biases import display_unit, to_display
    from ._criteria import background, background_k
    from ._grid import evaluate_grid
    from ._units import from_rad
    from .plotting import criterion_label, plot_map

    scenario = _load(args.scenario)
    scene = scenario.scene
    kinds = _kinds_of(args, scenario)
    radar, kind = _criterion_of(args.criterion, scene.names, kinds)
    reference = None if args.no_reference else scenario.reference
    general = kinds != ("azimuth",) or reference is not None
    xmin, xmax, ymin, ymax = args.region if args.region is not None else _default_box(scenario)
    step = (
        args.step
        if args.step is not None
        else scenario.map.get("step_km", _nice_step(xmax - xmin, ymax - ymin))
    )
    if not (np.isfinite(step) and step > 0):
        raise CLIError(f"--step must be a positive number of km, got {step:g}")
    x = _axis(xmin, xmax, step, "x")
    y = _axis(ymin, ymax, step, "y")
    out = _png(args.out)
    if args.save_grid and Path(args.save_grid).suffix not in (".npz", ".nc"):
        raise CLIError(f"--save-grid must end in .npz or .nc, got {args.save_grid}")

    total = x.size * y.size
    start = time.perf_counter()
    altitude = _altitude_km(args.flight_level)
    scans = scenario.require_scans() if args.schedule == "exact" else None
    with _grid_progress() as progress:
        grid = evaluate_grid(
            scene,
            x,
            y,
            per_radar=radar is not None or bool(args.save_grid),
            altitude=altitude,
            scans=scans,
            progress=progress,
            biases=kinds,
            kind=kind,
            velocity=args.velocity,
            reference=reference,
        )
    elapsed = time.perf_counter() - start
    values = grid.criterion(radar)
    finite = np.isfinite(values)
    if not finite.any():
        if general:
            from ._identifiability import identifiability

            centre = [(xmin + xmax) / 2, (ymin + ymax) / 2]
            velocity = args.velocity
            report = identifiability(scene, [centre], kinds, velocity, reference, altitude=altitude)
            if not report.identifiable:
                raise CLIError(
                    f"{', '.join(kinds)} cannot be estimated from one zone anywhere on this map: "
                    + "; ".join(report.reasons)
                )
        raise CLIError(
            "the criterion is infinite everywhere on this map: the radars and the region are degenerate (collinear)"
        )
    label = criterion_label(radar, kind)
    unit = display_unit(kind, args.unit)
    floor = float(background(scene) if radar is None else background_k(scene)[scene.index(radar)])
    bx, by, best = grid.best(radar)
    iy, ix = np.unravel_index(np.argmax(np.where(finite, values, -np.inf)), values.shape)
    worst = float(values[iy, ix])
    zone = finite & (values <= 1.01 * best)

    title = f"{label}, {scenario.name}: " + (
        "real scan schedule, eq. (5)" if scans else "balanced schedules, eq. (8)"
    )
    if args.flight_level is not None:
        title += f", FL{args.flight_level:g}"
    graticule = args.graticule and scenario.plane is not None
    _save(
        plot_map(grid, radar, unit=unit, title=title, plane=scenario.plane if graticule else None),
        out,
        "--out",
    )
    if args.save_grid:
        try:
            grid.save(args.save_grid, unit=unit)
        except OSError as e:
            raise CLIError(f"--save-grid: cannot write {args.save_grid}: {e.strerror}") from None

    print(
        f"{scenario.name}: {label} over x {xmin:g}..{xmax:g} km, y {ymin:g}..{ymax:g} km, "
        f"step {step:g} km ({total:,} points, {elapsed:.2f} s)"
    )
    print(f"  min {label}: {_fmt(to_display(kind, best, unit), unit)} at ({bx:g}, {by:g}) km")
    print(f"  max {label}: {_fmt(to_display(kind, worst, unit), unit)} at ({x[ix]:g}, {y[iy]:g}) km")
    if general:
        print(
            f"  biases estimated together: {', '.join(kinds)}"
            + (
                f"; reference sensor: σ {1000 * reference.sigma_position:g} m, {reference.n:g} reports"
                if reference
                else ""
            )
        )
    print(f"  best zone: {label} within 1 % of its min over {100 * zone.mean():.1f} % of the map")
    if scans is not None:
        from .plotting import plot_difference

        closed_grid = evaluate_grid(scene, x, y, per_radar=radar is not None, altitude=altitude)
        closed = closed_grid.criterion(radar)
        both = finite & np.isfinite(closed)
        diff = np.abs(values[both] / closed[both] - 1)
        diff_out = out.with_name(out.stem + "_difference.png")
        _save(
            plot_difference(
                grid,
                closed_grid,
                radar,
                title=f"{label}, {scenario.name}: real schedule (5) against balanced (8)",
            ),
            diff_out,
            "--out",
        )
        print(
            f"  exact schedule against the balanced closed form (8): differs by at most {100 * diff.max():.3g} % "
            f"(median {100 * np.median(diff):.2g} %); difference map written to {diff_out}"
        )
    if general:
        pass  # the floor (8) is that of azimuth biases alone
    elif grid.visible is None:
        print(
            f"  background floor: {_fmt(from_rad(floor, unit), unit)} "
            f"(min is {100 * (best / floor - 1):.2f} % above it)"
        )
    else:
        print(
            f"  background floor of all radars: {_fmt(from_rad(floor, unit), unit)} (with coverage J counts "
            "only the radars that see a point, so it may lie below)"
        )
    if grid.visible is not None:
        few = grid.visible < 2
        print(f"  seen by fewer than two radars (no estimate, hatched): {100 * few.mean():.1f} % of the map")
        finite = finite | few
    if not finite.all():
        print(
            f"  {np.count_nonzero(~finite)} point(s) with {label} = inf (on a radar, collinear geometry, "
            "or the radar does not see them), drawn grey"
        )
    print(f"  map written to {out}" + (f", grid to {args.save_grid}" if args.save_grid else ""))
    return 0


def _setup_x64():
    import jax

    # J varies by a few per cent across a map and the design objectives by less: float64 keeps
    # every digit (float32's error bound is in the README).
    jax.config.update("jax_enable_x64", True)
    _compilation_cache(jax)
    import matplotlib

    matplotlib.use("Agg")  # files only, never a window


def _compilation_cache(jax) -> None:
    """JAX's persistent compilation cache for the command line: the second run of a command
    skips XLA compilation. In $AZACC_COMPILATION_CACHE (a directory; "0" switches it off), else
    in the user's cache directory ($XDG_CACHE_HOME or ~/.cache)/azacc/jax."""
    import os

    where = os.environ.get("AZACC_COMPILATION_CACHE")
    if where == "0":
        return
    if where is None:
        where = str(Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "azacc" / "jax")
    try:
        Path(where).mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # a read-only home: run without the cache
    jax.config.update("jax_compilation_cache_dir", where)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def _pick(option, study: dict, key: str, default=None):
    return option if option is not None else study.get(key, default)


def _box(values, name: str) -> tuple[float, float, float, float]:
    from ._constraints import check_bounds

    try:
        return tuple(float(v) for v in check_bounds(values, name))
    except ValueError as e:
        raise CLIError(str(e)) from None


def _default_box(scenario) -> tuple[float, float, float, float]:
    """The [map] region, else the radars' extent padded by a quarter (at least 50 km), rounded."""
    if "region" in scenario.map:
        return tuple(float(v) for v in scenario.map["region"])
    pos = np.asarray(scenario.scene.positions)
    lo, hi = pos.min(0), pos.max(0)
    pad = max(50.0, 0.25 * float(np.max(hi - lo)))
    lo, hi = np.floor((lo - pad) / 10) * 10, np.ceil((hi + pad) / 10) * 10
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def _criterion(args, scenario) -> str | None:
    return _radar_of(_pick(args.criterion, scenario.study, "criterion", "J"), scenario.scene.names)


def _region(args, scenario, default_box):
    box = _box(_pick(args.region, scenario.study, "region", default_box), "--region")
    step = _pick(
        args.region_step, scenario.study, "region_step_km", max(box[1] - box[0], box[3] - box[2]) / 50
    )
    if not (np.isfinite(step) and step > 0):
        raise CLIError(f"--region-step must be a positive number of km, got {step:g}")
    x = _axis(box[0], box[1], step, "x", step_option="--region-step")
    y = _axis(box[2], box[3], step, "y", step_option="--region-step")
    from ._memory import check_memory

    try:  # the objective and its gradient hold a few dozen numbers per point and radar
        check_memory(
            x.size * y.size * scenario.scene.num_radars * 8 * 48,
            f"a region of {x.size:,} × {y.size:,} points",
            "use a coarser --region-step or a smaller --region",
        )
    except ValueError as e:
        raise CLIError(str(e)) from None
    return box, np.stack(np.meshgrid(x, y), -1).reshape(-1, 2)


def _count(value, name: str) -> int:
    if value < 1:
        raise CLIError(f"{name} must be at least 1, got {value}")
    return int(value)


def _key(seed):
    import jax

    return None if seed is None else jax.random.key(seed)


def _save(fig, path: Path, option: str) -> None:
    import matplotlib.pyplot as plt

    try:
        fig.savefig(path, dpi=120)
    except OSError as e:
        raise CLIError(f"{option}: cannot write {path}: {e.strerror}") from None
    finally:
        plt.close(fig)


def _png(path: str) -> Path:
    out = Path(path)
    if out.suffix.lower() != ".png":
        raise CLIError(f"--out must name a .png file, got {out}")
    return out


def _run_zone(args) -> int:
    _setup_x64()
    from ._criteria import background, background_k
    from ._design import optimise_zone
    from ._grid import evaluate_grid
    from ._units import from_rad
    from .plotting import criterion_label, plot_convergence, plot_design

    scenario = _load(args.scenario)
    scene, study = scenario.scene, scenario.study
    radar = _criterion(args, scenario)
    bounds = _box(_pick(args.bounds, study, "bounds", _default_box(scenario)), "--bounds")
    starts = _count(_pick(args.starts, study, "starts", 16), "--starts")
    max_steps = _count(_pick(args.max_steps, study, "max_steps", 100), "--max-steps")
    out = _png(args.out)
    with _step_progress() as progress:
        result = optimise_zone(
            scene, bounds, radar, starts=starts, key=_key(args.seed), max_steps=max_steps, progress=progress
        )
    label = criterion_label(radar)
    unit = args.unit
    floor = float(background(scene) if radar is None else background_k(scene)[scene.index(radar)])
    step = max(bounds[1] - bounds[0], bounds[3] - bounds[2]) / 300
    grid = evaluate_grid(
        scene,
        _axis(bounds[0], bounds[1], step, "x"),
        _axis(bounds[2], bounds[3], step, "y"),
        per_radar=radar is not None,
    )
    fig = plot_design(
        grid,
        unit=unit,
        radar=radar,
        zone_points=result.points,
        title=f"Best zone for {label}, {scenario.name}",
    )
    fig.axes[0].plot(*result.point, "*", color="yellow", mec="black", ms=20, zorder=5)
    _save(fig, out, "--out")
    conv = out.with_name(out.stem + "_convergence.png")
    _save(plot_convergence(result.history, label=label, best=result.best_start), conv, "--out")
    x, y = result.point
    print(
        f"{scenario.name}: best zone for {label} in x {bounds[0]:g}..{bounds[1]:g} km, y {bounds[2]:g}..{bounds[3]:g} km "
        f"({starts} starts, converged {int(result.successes.sum())}/{starts}, {result.seconds:.2f} s)"
    )
    print(
        f"  best point: ({x:.1f}, {y:.1f}) km, {label} = {_fmt(from_rad(result.value, unit), unit)} "
        f"({100 * (result.value / floor - 1):.2f} % above the floor {_fmt(from_rad(floor, unit), unit)}; "
        f"{result.steps} steps, {'converged' if result.success else 'NOT converged'})"
    )
    print(f"  map written to {out}, convergence to {conv}")
    return 0


def _run_sites(args) -> int:
    _setup_x64()
    from ._design import optimise_sites, site_landscape
    from ._grid import GridMap, evaluate_grid
    from ._units import from_rad
    from .plotting import criterion_label, plot_convergence, plot_design

    scenario = _load(args.scenario)
    scene, study = scenario.scene, scenario.study
    radar = _criterion(args, scenario)
    movable = _pick(args.movable, study, "movable", [])
    if not movable:
        raise CLIError(
            "nothing is movable: name the radars that may move with --movable NAME (or [study] movable)"
        )
    for name in movable:
        if name not in scene.names:
            raise CLIError(f"--movable: unknown radar {name!r}; the scenario has {', '.join(scene.names)}")
    default = _default_box(scenario)
    bounds = _box(_pick(args.bounds, study, "bounds", default), "--bounds")
    region_box, region = _region(args, scenario, default)
    aggregate = _pick(args.aggregate, study, "aggregate", "mean")
    min_sep = float(_pick(args.min_separation, study, "min_separation_km", 0.0))
    if not (np.isfinite(min_sep) and min_sep >= 0):
        raise CLIError(f"--min-separation must be a distance ≥ 0 km, got {min_sep:g}")
    polygon = _pick(args.allowed_polygon, study, "allowed_polygon")
    if polygon is not None:
        polygon = np.asarray(polygon, dtype=float).reshape(-1, 2) if len(np.ravel(polygon)) % 2 == 0 else None
        if polygon is None or len(polygon) < 3:
            raise CLIError("--allowed-polygon needs at least three vertices given as x y pairs (km)")
    starts = _count(_pick(args.starts, study, "starts", 32), "--starts")
    max_steps = _count(_pick(args.max_steps, study, "max_steps", 200), "--max-steps")
    out = _png(args.out)
    with _step_progress() as progress:
        result = optimise_sites(
            scene,
            movable,
            bounds,
            region,
            aggregate=aggregate,
            radar=radar,
            min_separation=min_sep,
            allowed=polygon,
            starts=starts,
            key=_key(args.seed),
            max_steps=max_steps,
            progress=progress,
        )
    unit = args.unit
    label = f"{'mean' if aggregate == 'mean' else 'worst-case'} {criterion_label(radar)}"
    old = np.asarray(scene.positions)[list(result.movable)]
    new = np.asarray(result.scene.positions)[list(result.movable)]
    extent = (
        min(bounds[0], region_box[0]),
        max(bounds[1], region_box[1]),
        min(bounds[2], region_box[2]),
        max(bounds[3], region_box[3]),
    )
    if len(result.movable) == 1:
        # One movable radar: the map shows the objective itself against that radar's site.
        xs, ys = np.linspace(bounds[0], bounds[1], 81), np.linspace(bounds[2], bounds[3], 81)
        values = site_landscape(scene, result.movable[0], xs, ys, region, aggregate=aggregate, radar=radar)
        grid = GridMap(xs, ys, values, None, result.scene.names, np.asarray(result.scene.positions))
        map_label = f"{label} over the region vs site of {scene.names[result.movable[0]]}"
        map_radar = None
    else:
        step = max(extent[1] - extent[0], extent[3] - extent[2]) / 300
        grid = evaluate_grid(
            result.scene,
            _axis(extent[0], extent[1], step, "x"),
            _axis(extent[2], extent[3], step, "y"),
            per_radar=radar is not None,
        )
        map_label, map_radar = None, radar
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
    _save(fig, out, "--out")
    conv = out.with_name(out.stem + "_convergence.png")
    _save(plot_convergence(result.history, label=label, best=result.best_start), conv, "--out")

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
    if np.isfinite(result.initial_value):
        change = f"({100 * (result.value / result.initial_value - 1):+.2f} %)"
    else:
        change = "(at the initial sites a radar stands on a region point or the geometry is degenerate)"
    print(
        f"  {label}: {_fmt(from_rad(result.initial_value, unit), unit)} -> "
        f"{_fmt(from_rad(result.value, unit), unit)} {change}"
    )
    print(
        f"  starts converged {int(result.successes.sum())}/{starts}, feasible {int(result.feasible.sum())}/{starts}; "
        f"reported start {'converged' if result.success else 'did NOT converge'}; {result.seconds:.2f} s"
    )
    print(f"  map written to {out}, convergence to {conv}")
    return 0


def _run_sensitivities(args) -> int:
    _setup_x64()
    from ._sensitivity import sensitivities

    scenario = _load(args.scenario)
    radar = _criterion(args, scenario)
    region_box, region = _region(args, scenario, _default_box(scenario))
    aggregate = _pick(args.aggregate, scenario.study, "aggregate", "mean")
    result = sensitivities(scenario.scene, region, aggregate=aggregate, radar=radar)
    print(
        f"{scenario.name}: region x {region_box[0]:g}..{region_box[1]:g} km, y {region_box[2]:g}..{region_box[3]:g} km "
        f"({len(region):,} points)"
    )
    print(result.table(args.unit))
    return 0


def _true_biases(args, scene, key) -> dict:
    """{kind: (M,)} library units from --bias, --range-bias, --gain, --time-bias (azimuth
    biases not given are drawn from N(0, 0.1°))."""
    import math

    import jax

    from ._biases import KINDS

    values = {kind: np.zeros(scene.num_radars) for kind in KINDS}
    values["azimuth"] = np.radians(0.1) * np.asarray(jax.random.normal(key, (scene.num_radars,)), np.float64)
    for option, kind, items in (
        ("--bias", "azimuth", args.bias),
        ("--range-bias", "range", args.range_bias),
        ("--gain", "gain", args.gain),
        ("--time-bias", "time", args.time_bias),
    ):
        unit = {"azimuth": "degrees", "range": "metres", "gain": "ppm", "time": "seconds"}[kind]
        for item in items:
            name, sep, text = item.partition("=")
            if not sep or name not in scene.names:
                raise CLIError(
                    f"{option} {item!r}: expected NAME=VALUE ({unit}) with NAME one of {', '.join(scene.names)}"
                )
            try:
                value = float(text)
            except ValueError:
                raise CLIError(f"{option} {item!r}: {text!r} is not a number of {unit}") from None
            if not math.isfinite(value):
                raise CLIError(f"{option} {item!r}: the value must be a finite number of {unit}")
            k = scene.index(name)
            values[kind][k] = value if kind == "time" else KINDS[kind].from_display(value)
            if kind == "azimuth":
                values[kind][k] = math.radians(value)
    return values


def _sensors_of(args, scenario):
    """The radars' scans: the scenario's, with --scan-period and --p-detect overriding."""
    from ._sensors import Scans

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


def _run_simulate(args) -> int:
    import json
    import math

    _setup_x64()
    import jax

    from ._biases import KINDS
    from ._simulate import simulate
    from ._tracks import Track

    scenario = _load(args.scenario)
    scene = scenario.scene
    if args.aircraft < 1:
        raise CLIError(f"--aircraft must be at least 1, got {args.aircraft}")
    for name, value in (("--duration", args.duration), ("--speed", args.speed)):
        if not (np.isfinite(value) and value > 0):
            raise CLIError(f"{name} must be a positive number, got {value:g}")
    if args.max_range is not None:
        if not args.max_range > 0:
            raise CLIError(f"--max-range must be > 0 km, got {args.max_range:g}")
        scene = scene.replace(max_range=np.full(scene.num_radars, args.max_range))
    if not 0 <= args.outliers < 1:
        raise CLIError(f"--outliers must lie in [0, 1), got {args.outliers:g}")
    out = Path(args.out)
    if out.suffix.lower() != ".csv":
        raise CLIError(f"--out must name a .csv file, got {out}")
    key = jax.random.key(args.seed)
    k_bias, k_tracks, k_sim = jax.random.split(key, 3)
    values = _true_biases(args, scene, k_bias)
    box = _box(
        args.region if args.region is not None else scenario.study.get("region", _default_box(scenario)),
        "--region",
    )
    draws = np.asarray(jax.random.uniform(k_tracks, (args.aircraft, 3)))
    tracks = []
    for u in draws:
        start = np.array([box[0] + u[0] * (box[1] - box[0]), box[2] + u[1] * (box[3] - box[2])])
        heading = 2 * math.pi * u[2]
        tracks.append(
            Track.straight(
                start, args.speed * np.array([math.sin(heading), math.cos(heading)]), args.duration
            )
        )
    sensors = _sensors_of(args, scenario)
    altitude = _altitude_km(args.flight_level)
    plots, truth = simulate(
        k_sim, scene, tracks, values, sensors, outlier_probability=args.outliers, altitude=altitude
    )
    counts = np.bincount(plots.radar, minlength=scene.num_radars)
    shown = [k for k in KINDS if k == "azimuth" or np.any(values[k] != 0)]

    def edge(kind, v):
        return math.degrees(v) if kind == "azimuth" else (v if kind == "time" else KINDS[kind].to_display(v))

    keys = {"azimuth": "azimuth_deg", "range": "range_m", "gain": "gain_ppm", "time": "time_s"}
    try:
        plots.to_csv(out)
        truth_path = out.with_suffix(".truth.json")
        truth_path.write_text(
            json.dumps(
                {
                    "seed": args.seed,
                    "biases_deg": {n: math.degrees(b) for n, b in zip(scene.names, values["azimuth"])},
                    "biases": {
                        n: {keys[kind]: float(edge(kind, values[kind][k])) for kind in KINDS}
                        for k, n in enumerate(scene.names)
                    },
                    "scan_period_s": dict(zip(scene.names, map(float, sensors.scan_period))),
                    "outlier_rows": (np.flatnonzero(truth.outlier) + 2).tolist(),
                    "tracks": [
                        {"aircraft": str(i + 1), "times_s": t.times.tolist(), "points_km": t.points.tolist()}
                        for i, t in enumerate(tracks)
                    ],
                },
                indent=1,
            )
        )
    except OSError as e:
        raise CLIError(f"--out: cannot write {out}: {e.strerror}") from None
    print(
        f"{scenario.name}: {len(plots):,} plots of {args.aircraft} aircraft over {args.duration:g} s (seed {args.seed})"
    )
    heads = {"azimuth": "bias, deg", "range": "range, m", "gain": "gain, ppm", "time": "time, s"}
    print(f"  {'radar':<8}{'plots':>7}{'scan, s':>9}" + "".join(f"{'true ' + heads[k]:>17}" for k in shown))
    for k, name in enumerate(scene.names):
        print(
            f"  {name:<8}{counts[k]:>7}{sensors.scan_period[k]:>9.3g}"
            + "".join(f"{edge(kind, values[kind][k]):>+17.4f}" for kind in shown)
        )
    if args.outliers > 0:
        print(f"  {int(truth.outlier.sum())} gross outliers")
    print(f"  plots written to {out}, truth to {truth_path}")
    return 0


def _run_estimate(args) -> int:
    import json
    import math

    _setup_x64()
    from ._estimate import estimate_biases
    from ._plots import read_plots

    scenario = _load(args.scenario)
    scene = scenario.scene
    if args.leg_duration is not None and not (np.isfinite(args.leg_duration) and args.leg_duration > 0):
        raise CLIError(f"--leg-duration must be a positive number of seconds, got {args.leg_duration:g}")
    if not 0 < args.gate < 1:
        raise CLIError(f"--gate must lie in (0, 1), got {args.gate:g}")
    plots = read_plots(args.plots, scene.names)
    altitude = _altitude_km(args.flight_level)
    if altitude is not None:
        if plots.altitude is not None:
            raise CLIError(f"{args.plots} has an altitude_m column: drop --flight-level (or the column)")
        plots = dataclasses.replace(plots, altitude=np.full(len(plots), altitude))
    kinds = _kinds_of(args, scenario)
    result = estimate_biases(
        plots, scene, biases=kinds, leg_duration=args.leg_duration, gate_probability=args.gate
    )
    # Library units to the file format's: degrees, metres, ppm, seconds.
    edge = {"azimuth": math.degrees, "range": lambda v: 1e3 * v, "gain": lambda v: 1e6 * v, "time": float}
    keys = {
        "azimuth": ("bias_deg", "std_deg"),
        "range": ("range_m", "range_std_m"),
        "gain": ("gain_ppm", "gain_std_ppm"),
        "time": ("time_s", "time_std_s"),
    }
    if args.json:
        table = {n: {} for n in scene.names}
        for kind in kinds:
            for k, n in enumerate(scene.names):
                table[n][keys[kind][0]] = edge[kind](float(result.value(kind)[k]))
                table[n][keys[kind][1]] = edge[kind](float(result.std_of(kind)[k]))
        rows = plots.row[result.outliers] if plots.row is not None else result.outliers
        summary = {
            "biases": table,
            "kinds": list(kinds),
            "chi2_per_dof": result.chi2 / max(result.dof, 1),
            "outlier_rows": [int(r) for r in rows],
            "duplicate_rows": [] if plots.duplicates is None else [int(r) for r in plots.duplicates],
            "warnings": list(result.warnings),
        }
        print(json.dumps(summary))
        return 0
    counts = np.bincount(plots.radar, minlength=scene.num_radars)
    print(
        f"{scenario.name}: biases from {len(plots):,} plots of {len(plots.aircraft_ids)} aircraft "
        f"({int(result.plot_leg.max()) + 1} straight legs)"
    )
    heads = {"azimuth": "bias, deg", "range": "range, m", "gain": "gain, ppm", "time": "time, s"}
    print(
        f"  {'radar':<8}"
        + "".join(f"{heads[kind]:>12}{'± 1σ':>9}" for kind in kinds)
        + f"{'plots':>7}{'RMS range':>11}{'RMS azimuth':>13}"
    )
    for k, name in enumerate(scene.names):
        cells = "".join(
            f"{edge[kind](result.value(kind)[k]):>+12.4f}{edge[kind](result.std_of(kind)[k]):>9.4f}"
            for kind in kinds
        )
        print(f"  {name:<8}{cells}{counts[k]:>7}{result.rms_range[k]:>11.2f}{result.rms_azimuth[k]:>13.2f}")
    rows = plots.row[result.outliers] if plots.row is not None else result.outliers
    shown = ", ".join(map(str, rows[:10])) + (" …" if rows.size > 10 else "")
    print(f"  outliers rejected: {rows.size}" + (f" (rows {shown})" if rows.size else ""))
    if plots.duplicates is not None:
        shown = ", ".join(map(str, plots.duplicates[:10])) + (" …" if plots.duplicates.size > 10 else "")
        print(f"  exact duplicate plots dropped: {plots.duplicates.size} (rows {shown})")
    for warning in result.warnings:
        print(f"  warning: {warning}")
    print(
        f"  χ²/dof = {result.chi2 / max(result.dof, 1):.3f} (RMS columns: normalised residuals, ≈ 1 when the σ's are right); "
        f"{'converged' if result.converged else 'NOT converged'} in {result.steps} steps, {result.rounds} round(s)"
    )
    return 0


def _run_optimise(args) -> int:
    if args.target is None:
        raise CLIError("say what to optimise: azacc optimise zone, or azacc optimise sites")
    return {"zone": _run_zone, "sites": _run_sites}[args.target](args)


def _run_scenarios(args) -> int:
    from . import scenarios

    for name in scenarios.names():
        s = scenarios.builtin(name)
        print(f"{name}: {s.scene.num_radars} radars ({', '.join(s.scene.names)}) — {s.description}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    import os

    try:
        commands = {
            "map": _run_map,
            "scenarios": _run_scenarios,
            "optimise": _run_optimise,
            "sensitivities": _run_sensitivities,
            "simulate": _run_simulate,
            "estimate": _run_estimate,
        }
        return commands[args.command](args)
    except (CLIError, ValueError, OSError) as e:
        # CLIError, ScenarioError, PlotFileError and the library's ValueErrors all say what to fix.
        # AZACC_DEBUG=1 shows the traceback instead.
        if os.environ.get("AZACC_DEBUG"):
            raise
        command = " ".join(filter(None, [args.command, getattr(args, "target", None)]))
        message = f"{e.filename}: {e.strerror}" if isinstance(e, OSError) and e.filename else str(e)
        print(f"azacc {command}: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
