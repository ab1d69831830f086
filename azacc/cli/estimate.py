"""`azacc estimate`: the radars' biases from a plot file (CSV, or an ASTERIX recording)."""

import dataclasses
from pathlib import Path

import numpy as np

from .common import (
    CLIError,
    add_capture_option,
    altitude_km,
    claim_output,
    fit_progress,
    kinds_of,
    load_scenario_arg,
    setup_x64,
    staged,
    udp_destinations,
)


def add_parser(sub) -> None:
    """Add this command's options to the `azacc` parser."""

    est = sub.add_parser(
        "estimate",
        help="estimate the radars' biases from a plot CSV file, an ASTERIX recording or a packet capture",
        description="Estimate every radar's biases (azimuth; with --biases also range offset, range "
        "gain and time offset) from plots by nonlinear least squares over straight legs ("
        "Levenberg-Marquardt, the legs eliminated block by block), with outlier gating.",
    )
    est.add_argument(
        "plots",
        metavar="PLOTS",
        help="plot file: CSV (time_s, radar, range_m, azimuth_deg[, aircraft][, altitude_m]), an "
        "ASTERIX recording (CAT048 or CAT001 plots, radars by the scenario's sac/sic; CAT034/CAT002 "
        "north markers), "
        "or a pcap/pcapng capture of ASTERIX over UDP, told apart by content",
    )
    add_capture_option(est)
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
    est.add_argument(
        "--corrections",
        metavar="FILE.json",
        help="write what a tracker's registration takes: per radar (name, SAC/SIC) each bias with its σ "
        "and unit, the plots used, the data's time span, χ²/dof and the counts",
    )
    est.add_argument(
        "--accept-bad-fit",
        action="store_true",
        help="print the biases even when χ²/dof is beyond 10, where the model does not describe the plots "
        "(by default such a fit is refused, with its likely causes)",
    )


def run_estimate(args) -> int:
    import json
    import math

    setup_x64()
    from .._estimate import MAX_CHI2_PER_DOF, estimate_biases
    from .._plots import read_plot_file

    if args.corrections is not None:  # outputs first, before any input is read
        if Path(args.corrections).suffix.lower() != ".json":
            raise CLIError(f"--corrections must name a .json file, got {args.corrections}")
        claim_output(args.corrections, "--corrections")
    scenario = load_scenario_arg(args.scenario)
    scene = scenario.scene
    if args.leg_duration is not None and not (np.isfinite(args.leg_duration) and args.leg_duration > 0):
        raise CLIError(f"--leg-duration must be a positive number of seconds, got {args.leg_duration:g}")
    if not 0 < args.gate < 1:
        raise CLIError(f"--gate must lie in (0, 1), got {args.gate:g}")
    # An ASTERIX recording's radars are the scenario's sac/sic (a clear error where they lack them).
    plots, recording = read_plot_file(
        args.plots, scene.names, sensors=scenario, destinations=udp_destinations(args)
    )
    altitude = altitude_km(args.flight_level)
    if altitude is not None:
        if plots.altitude is not None:
            if recording is not None:
                raise CLIError(f"{args.plots} carries flight levels (I048/090): drop --flight-level")
            raise CLIError(f"{args.plots} has an altitude_m column: drop --flight-level (or the column)")
        plots = dataclasses.replace(plots, altitude=np.full(len(plots), altitude))
    kinds = kinds_of(args, scenario)
    if recording is not None and not args.json:
        print(recording.summary())  # what was read comes first, before the fit's progress
    try:
        with fit_progress() as progress:
            result = estimate_biases(
                plots,
                scene,
                biases=kinds,
                leg_duration=args.leg_duration,
                gate_probability=args.gate,
                progress=progress,
                sites=scenario.sites,
                max_chi2_per_dof=math.inf if args.accept_bad_fit else MAX_CHI2_PER_DOF,
            )
    except ValueError as e:  # what the plots cannot give, named by their file
        raise CLIError(f"{args.plots}: {e}") from None
    if args.corrections is not None:
        from .._corrections import corrections_document

        used = result.plot_leg >= 0
        span = (np.min(plots.time[used]), np.max(plots.time[used]))
        document = corrections_document(result, scenario, args.plots, span)
        staged(args.corrections).write_text(json.dumps(document, indent=1) + "\n", encoding="utf-8")
    # Library units to the file format's: degrees, metres, ppm, seconds.
    edge = {"azimuth": math.degrees, "range": lambda v: 1e3 * v, "gain": lambda v: 1e6 * v, "time": float}
    keys = {
        "azimuth": ("bias_deg", "std_deg"),
        "range": ("range_m", "range_std_m"),
        "gain": ("gain_ppm", "gain_std_ppm"),
        "time": ("time_s", "time_std_s"),
    }
    if args.json:
        table = {n: {} for n in result.names}
        for kind in kinds:
            for k, n in enumerate(result.names):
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
            "skipped": {why: int(index.size) for why, index in result.skipped.items()},
            "unestimated": dict(result.unestimated),
        }
        if recording is not None:  # rows are the records' byte offsets
            summary["recording"] = recording.as_dict()
        print(json.dumps(summary))
        return 0
    used = result.plot_leg >= 0
    counts = {n: int(np.sum(used & (plots.radar == scene.index(n)))) for n in result.names}
    print(
        f"{scenario.name}: biases from {int(used.sum()):,} plots of "
        f"{np.unique(plots.aircraft[used]).size} aircraft "
        f"({int(result.plot_leg.max()) + 1} straight legs)"
    )
    heads = {"azimuth": "bias, deg", "range": "range, m", "gain": "gain, ppm", "time": "time, s"}
    print(
        f"  {'radar':<8}"
        + "".join(f"{heads[kind]:>12}{'± 1σ':>9}" for kind in kinds)
        + f"{'plots':>7}{'RMS range':>11}{'RMS azimuth':>13}"
    )
    for k, name in enumerate(result.names):
        cells = "".join(
            f"{edge[kind](result.value(kind)[k]):>+12.4f}{edge[kind](result.std_of(kind)[k]):>9.4f}"
            for kind in kinds
        )
        print(
            f"  {name:<8}{cells}{counts[name]:>7}{result.rms_range[k]:>11.2f}{result.rms_azimuth[k]:>13.2f}"
        )
    for name, why in result.unestimated.items():
        print(f"  {name:<8}not estimated: {why}")
    for why, index in result.skipped.items():
        print(f"  skipped: {why}: {index.size:,} plots")
    rows = plots.row[result.outliers] if plots.row is not None else result.outliers
    shown = ", ".join(map(str, rows[:10])) + (" …" if rows.size > 10 else "")
    where = "rows" if recording is None else f"records at {recording.where}"
    print(f"  outliers rejected: {rows.size}" + (f" ({where} {shown})" if rows.size else ""))
    if plots.duplicates is not None:
        shown = ", ".join(map(str, plots.duplicates[:10])) + (" …" if plots.duplicates.size > 10 else "")
        print(f"  exact duplicate plots dropped: {plots.duplicates.size} ({where} {shown})")
    for warning in result.warnings:
        print(f"  warning: {warning}")
    print(
        f"  χ²/dof = {result.chi2 / max(result.dof, 1):.3f} (RMS columns: normalised residuals, ≈ 1 when the σ's are right); "
        f"{'converged' if result.converged else 'NOT converged'} in {result.steps} steps, {result.rounds} round(s)"
    )
    return 0
