"""The `azacc` command line. It sits at the edge: it imports the core, never the reverse."""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

_DEFAULT_SCENARIO = "novosibirsk"
_DEFAULT_REGION = (-100.0, 300.0, -100.0, 500.0)  # the paper's Fig. 2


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
    m.add_argument("--scenario", metavar="FILE.toml", help="scenario file (default: built-in Novosibirsk)")
    m.add_argument("--out", metavar="FILE.png", default="azacc_map.png", help="PNG to write (default: %(default)s)")
    m.add_argument("--criterion", default="J", metavar="J|J_k=NAME",
                   help="J (all biases) or J_k=NAME (the bias of radar NAME); default J")  # fmt: skip
    m.add_argument("--unit", default="deg", choices=list(ANGLE_UNITS), help="angle unit (default: deg)")
    m.add_argument("--region", nargs=4, type=float, metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
                   default=_DEFAULT_REGION, help="map extent, km (default: -100 300 -100 500)")  # fmt: skip
    m.add_argument("--step", type=float, default=1.0, metavar="KM", help="grid spacing, km (default: 1)")
    m.add_argument("--save-grid", metavar="FILE", help="also write the numbers: FILE.npz (NumPy) or FILE.nc (NetCDF, xarray)")
    sub.add_parser("scenarios", help="list the built-in scenarios")
    return parser


def _axis(lo: float, hi: float, step: float, name: str) -> np.ndarray:
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo >= hi:
        raise CLIError(f"--region: {name}min must be below {name}max, got {lo:g} and {hi:g}")
    count = int(np.floor((hi - lo) / step + 1e-9)) + 1
    if count < 2:
        raise CLIError(f"--step {step:g} km leaves fewer than two grid lines along {name}")
    return lo + step * np.arange(count)


def _load(path: str | None):
    from . import scenarios
    from ._scenario import read_scenario

    return scenarios.builtin(_DEFAULT_SCENARIO) if path is None else read_scenario(path)


def _radar_of(criterion: str, names: tuple[str, ...]) -> str | None:
    if criterion == "J":
        return None
    if criterion.startswith("J_k="):
        name = criterion.removeprefix("J_k=")
        if name not in names:
            raise CLIError(f"--criterion: unknown radar {name!r}; the scenario has {', '.join(names)}")
        return name
    raise CLIError(f"--criterion must be J or J_k=NAME, got {criterion!r}")


def _progress(done: int, total: int) -> None:
    end = "\n" if done == total else "\r"
    print(f"  evaluated {done:,} of {total:,} points ({100 * done / total:.0f} %)", end=end, file=sys.stderr, flush=True)


def _fmt(value: float, unit: str) -> str:
    return f"{value:.4g} {unit}"


def _run_map(args) -> int:
    import jax

    # Bias variances sit five orders of magnitude below the range terms: float64 keeps every
    # digit of the map (float32 agrees to about 1e-4 relative).
    jax.config.update("jax_enable_x64", True)
    import matplotlib

    matplotlib.use("Agg")  # files only, never a window
    import matplotlib.pyplot as plt

    from ._criteria import background, background_k
    from ._grid import DEFAULT_TILE_POINTS, evaluate_grid
    from ._units import from_rad
    from .plotting import criterion_label, plot_map

    scenario = _load(args.scenario)
    scene = scenario.scene
    radar = _radar_of(args.criterion, scene.names)
    if not (np.isfinite(args.step) and args.step > 0):
        raise CLIError(f"--step must be a positive number of km, got {args.step:g}")
    xmin, xmax, ymin, ymax = args.region
    x = _axis(xmin, xmax, args.step, "x")
    y = _axis(ymin, ymax, args.step, "y")
    out = Path(args.out)
    if out.suffix.lower() != ".png":
        raise CLIError(f"--out must name a .png file, got {out}")
    if args.save_grid and Path(args.save_grid).suffix not in (".npz", ".nc"):
        raise CLIError(f"--save-grid must end in .npz or .nc, got {args.save_grid}")

    total = x.size * y.size
    start = time.perf_counter()
    grid = evaluate_grid(
        scene, x, y, per_radar=radar is not None or bool(args.save_grid),
        progress=_progress if total > 4 * DEFAULT_TILE_POINTS else None,
    )  # fmt: skip
    elapsed = time.perf_counter() - start
    values = grid.criterion(radar)
    finite = np.isfinite(values)
    if not finite.any():
        raise CLIError("the criterion is infinite everywhere on this map: the radars and the region are degenerate (collinear)")
    label = criterion_label(radar)
    unit = args.unit
    floor = float(background(scene) if radar is None else background_k(scene)[scene.index(radar)])
    bx, by, best = grid.best(radar)
    iy, ix = np.unravel_index(np.argmax(np.where(finite, values, -np.inf)), values.shape)
    worst = float(values[iy, ix])
    zone = finite & (values <= 1.01 * best)

    title = f"{label}, {scenario.name}: balanced schedules, eq. (8)"
    fig = plot_map(grid, radar, unit=unit, title=title)
    try:
        fig.savefig(out, dpi=120)
    except OSError as e:
        raise CLIError(f"--out: cannot write {out}: {e.strerror}") from None
    finally:
        plt.close(fig)
    if args.save_grid:
        try:
            grid.save(args.save_grid, unit=unit)
        except OSError as e:
            raise CLIError(f"--save-grid: cannot write {args.save_grid}: {e.strerror}") from None

    print(f"{scenario.name}: {label} over x {xmin:g}..{xmax:g} km, y {ymin:g}..{ymax:g} km, "
          f"step {args.step:g} km ({total:,} points, {elapsed:.2f} s)")  # fmt: skip
    print(f"  min {label}: {_fmt(from_rad(best, unit), unit)} at ({bx:g}, {by:g}) km")
    print(f"  max {label}: {_fmt(from_rad(worst, unit), unit)} at ({x[ix]:g}, {y[iy]:g}) km")
    print(f"  best zone: {label} within 1 % of its min over {100 * zone.mean():.1f} % of the map")
    print(f"  background floor: {_fmt(from_rad(floor, unit), unit)} "
          f"(min is {100 * (best / floor - 1):.2f} % above it)")  # fmt: skip
    if not finite.all():
        print(f"  {np.count_nonzero(~finite)} point(s) with {label} = inf (on a radar or collinear geometry), drawn grey")
    print(f"  map written to {out}" + (f", grid to {args.save_grid}" if args.save_grid else ""))
    return 0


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
    from ._scenario import ScenarioError

    try:
        return {"map": _run_map, "scenarios": _run_scenarios}[args.command](args)
    except (CLIError, ScenarioError) as e:
        print(f"azacc {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
