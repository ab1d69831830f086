"""`azacc estimate`: the radars' biases from a plot file (CSV, or an ASTERIX recording)."""

import dataclasses
import math
from pathlib import Path

import numpy as np

from .._engine.biases import KINDS, to_display
from .._units import value_and_sigma
from .common import (
    CLIError,
    add_cluster_options,
    add_recording_options,
    altitude_km,
    claim_output,
    cluster_client,
    fit_progress,
    kinds_of,
    load_scenario_arg,
    print_json,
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
        nargs="+",
        help="plot file: CSV (time_s, radar, range_m, azimuth_deg[, aircraft][, altitude_m]), an "
        "ASTERIX recording (CAT048 or CAT001 plots, radars by the scenario's sac/sic; CAT034/CAT002 "
        "north markers), "
        "or a pcap/pcapng capture of ASTERIX over UDP, told apart by content; several files (or quoted "
        "glob patterns such as 'archive/*.pcap') are an archive, estimated one file at a time as chunks "
        "of one fit (a track never spans two files)",
    )
    add_recording_options(est)
    add_cluster_options(est)
    est.add_argument(
        "--json",
        action="store_true",
        help='print {"biases": {"NAME": {"azimuth_deg": ..., "azimuth_std_deg": ..., "range_m": ..., '
        '"range_std_m": ...}}} with the keys of the kinds estimated (gain_ppm, time_s …), and the fit',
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
        "--report",
        metavar="FILE.html",
        help="write the registration report: one self-contained HTML page (figures embedded) with the "
        "per-radar table, the fit's statistics, the ADS-B reference, the correlations that matter, the "
        "residuals per radar, a map of the tracks, and what could not be identified",
    )
    est.add_argument(
        "--accept-bad-fit",
        action="store_true",
        help="print the biases even when χ²/dof is beyond 10, where the model does not describe the plots "
        "(by default such a fit is refused, with its likely causes)",
    )


def run_estimate(args) -> int:
    setup_x64()
    from .._estimation.estimate import MAX_CHI2_PER_DOF, estimate_biases
    from ..io.plotfiles import is_url, plot_files, read_plot_file

    if args.corrections is not None:  # outputs first, before any input is read
        if Path(args.corrections).suffix.lower() != ".json":
            raise CLIError(f"--corrections must name a .json file, got {args.corrections}")
        claim_output(args.corrections, "--corrections")
    if args.report is not None:
        if Path(args.report).suffix.lower() not in (".html", ".htm"):
            raise CLIError(f"--report must name an .html file, got {args.report}")
        claim_output(args.report, "--report")
    scenario = load_scenario_arg(args.scenario)
    scene = scenario.scene
    if args.leg_duration is not None and not (np.isfinite(args.leg_duration) and args.leg_duration > 0):
        raise CLIError(f"--leg-duration must be a positive number of seconds, got {args.leg_duration:g}")
    if not 0 < args.gate < 1:
        raise CLIError(f"--gate must lie in (0, 1), got {args.gate:g}")
    altitude = altitude_km(args.flight_level)
    kinds = kinds_of(args, scenario)
    options = dict(
        biases=kinds,
        leg_duration=args.leg_duration,
        gate_probability=args.gate,
        sites=scenario.sites,
        max_chi2_per_dof=math.inf if args.accept_bad_fit else MAX_CHI2_PER_DOF,
    )
    files = plot_files(
        args.plots,
        scene.names,
        sensors=scenario,
        destinations=udp_destinations(args),
        altitude=altitude,
        reference=not args.no_reference,
    )
    if len(files) > 1 or is_url(files[0].path) or args.workers is not None or args.scheduler is not None:
        return _estimate_archive(args, scenario, files, options)
    (path,) = args.plots
    # An ASTERIX recording's radars are the scenario's sac/sic (a clear error where they lack them).
    plots, recording = read_plot_file(
        path, scene.names, sensors=scenario, destinations=udp_destinations(args)
    )
    if altitude is not None:
        if plots.altitude is not None:
            if recording is not None:
                raise CLIError(f"{path} carries flight levels (I048/090): drop --flight-level")
            raise CLIError(f"{path} has an altitude_m column: drop --flight-level (or the column)")
        plots = dataclasses.replace(plots, altitude=np.full(len(plots), altitude))
    if args.no_reference:
        plots = dataclasses.replace(plots, reference=None)
    if recording is not None and not args.json:
        print(recording.summary())  # what was read comes first, before the fit's progress
    try:
        with fit_progress() as progress:
            result = estimate_biases(plots, scene, progress=progress, **options)
    except ValueError as e:  # what the plots cannot give, named by their file
        raise CLIError(f"{path}: {e}") from None
    _write_corrections(args, result, scenario, path)
    _write_report(args, result, plots, scenario, recording, path)
    if args.json:
        rows = plots.row[result.outliers] if plots.row is not None else result.outliers
        summary = {
            **_json_summary(result),
            "outlier_rows": [int(r) for r in rows],
            "duplicate_rows": [] if plots.duplicates is None else [int(r) for r in plots.duplicates],
        }
        if recording is not None:  # rows are the records' byte offsets
            summary["recording"] = recording.as_dict()
        print_json(summary)
        return 0
    used = result.plot_leg >= 0
    counts = {n: int(np.sum(used & (plots.radar == scene.index(n)))) for n in result.names}
    print(
        f"{scenario.name}: biases from {int(used.sum()):,} plots of "
        f"{np.unique(plots.aircraft[used]).size} aircraft "
        f"({int(result.plot_leg.max()) + 1} straight legs)"
    )
    _print_table(result, [counts[n] for n in result.names])
    rows = plots.row[result.outliers] if plots.row is not None else result.outliers
    shown = ", ".join(map(str, rows[:10])) + (" …" if rows.size > 10 else "")
    where = "rows" if recording is None else f"records at {recording.where}"
    print(f"  outliers rejected: {rows.size}" + (f" ({where} {shown})" if rows.size else ""))
    if plots.duplicates is not None:
        shown = ", ".join(map(str, plots.duplicates[:10])) + (" …" if plots.duplicates.size > 10 else "")
        print(f"  exact duplicate plots dropped: {plots.duplicates.size} ({where} {shown})")
    _print_fit(result)
    return 0


def _json_summary(result) -> dict:
    table = {n: {} for n in result.names}
    for kind in result.kinds:
        spec = KINDS[kind]
        for k, n in enumerate(result.names):
            table[n][spec.file_key()] = float(spec.to_file(result.value(kind)[k]))
            table[n][spec.file_key(std=True)] = float(spec.to_file(result.std_of(kind)[k]))
    return {
        "biases": table,
        "kinds": list(result.kinds),
        "chi2_per_dof": result.chi2 / max(result.dof, 1),
        "warnings": list(result.warnings),
        "skipped": {why: int(index.size) for why, index in result.skipped.items()},
        "unestimated": dict(result.unestimated),
        "reference": None if result.reference is None else result.reference.as_dict(),
    }


def _write_corrections(args, result, scenario, source) -> None:
    if args.corrections is None:
        return
    import json

    from .._estimation.corrections import corrections_document

    document = corrections_document(result, scenario, source, result.span)
    staged(args.corrections).write_text(json.dumps(document, indent=1) + "\n", encoding="utf-8")


def _write_report(args, result, plots, scenario, recording, source) -> None:
    if args.report is None:
        return
    from ..report import registration_report

    page = registration_report(
        result, plots, scenario.scene, scenario=scenario, recording=recording, source=source
    )
    staged(args.report).write_text(page, encoding="utf-8")


def _print_table(result, counts) -> None:
    print(
        f"  {'radar':<8}"
        + "".join(f"{KINDS[kind].heading():>14}{'± 1σ':>9}" for kind in result.kinds)
        + f"{'plots':>7}{'RMS range':>11}{'RMS azimuth':>13}"
    )
    for k, name in enumerate(result.names):
        cells = "".join(
            "{:>14}{:>9}".format(
                *value_and_sigma(
                    float(to_display(kind, result.value(kind)[k])),
                    float(to_display(kind, result.std_of(kind)[k])),
                )
            )
            for kind in result.kinds
        )
        print(f"  {name:<8}{cells}{counts[k]:>7}{result.rms_range[k]:>11.2f}{result.rms_azimuth[k]:>13.2f}")
    for name, why in result.unestimated.items():
        print(f"  {name:<8}not estimated: {why}")
    for why, index in result.skipped.items():
        print(f"  skipped: {why}: {index.size:,} plots")


def _print_fit(result) -> None:
    ref = result.reference
    if ref is not None:
        print(
            f"  ADS-B reference: {ref.used:,} of {ref.reports:,} reports fitted, {ref.outliers.size:,} rejected, "
            f"{ref.unmatched:,} outside every radar track; RMS normalised residual {ref.rms[0]:.2f} east, "
            f"{ref.rms[1]:.2f} north (≈ 1 when the σ's from NACp are right)"
        )
    for warning in result.warnings:
        print(f"  warning: {warning}")
    print(
        f"  χ²/dof = {result.chi2 / max(result.dof, 1):.3f} (RMS columns: normalised residuals, ≈ 1 when the σ's are right); "
        f"{'converged' if result.converged else 'NOT converged'} in {result.steps} steps, {result.rounds} round(s)"
    )


def _estimate_archive(args, scenario, files, options) -> int:
    """Several files: one fit with each file a chunk, read where it is held (this process, one at a
    time, or a Dask cluster's workers); the files' outliers by file."""
    from .._estimation.estimate import estimate_biases
    from .._estimation.plots import PlotFileError

    label = f"{files[0].path} … ({len(files)} files)" if len(files) > 1 else str(files[0].path)
    try:
        with cluster_client(args) as client, fit_progress() as progress:
            result = estimate_biases(files, scenario.scene, progress=progress, client=client, **options)
    except PlotFileError:
        raise  # names its file and row already
    except ValueError as e:
        raise CLIError(f"{label}: {e}") from None
    _write_corrections(args, result, scenario, label)
    _write_report(args, result, None, scenario, None, label)
    per_file = [
        {
            "file": c.label,
            "plots": c.plots,
            "used": c.used,
            "outlier_rows": [int(r) for r in c.outlier_rows],
            "informative": c.informative,
            "share": {
                kind: {name: max(float(c.share[j, k]), 0.0) for k, name in enumerate(result.names)}
                for j, kind in enumerate(result.kinds)
            },
        }
        for c in result.chunks
    ]
    if args.json:
        print_json({**_json_summary(result), "files": per_file})
        return 0
    useful = [c for c in result.chunks if c.used and c.informative]
    idle = [c for c in result.chunks if c.used and not c.informative]
    print(
        f"{scenario.name}: biases from {sum(c.used for c in useful):,} plots in {len(useful)} of {len(files)} "
        f"files ({len(result.legs):,} straight legs)"
        + (
            f"; {sum(c.used for c in idle):,} plots of {len(idle)} file{'s' * (len(idle) > 1)} fit only their own legs"
            if idle
            else ""
        )
    )
    # The plots column counts what the biases come from: the files that add information.
    _print_table(result, sum((c.radar_used for c in useful), np.zeros(len(result.names), int)))
    for entry in per_file:
        rows = entry["outlier_rows"]
        shown = ", ".join(map(str, rows[:10])) + (" …" if len(rows) > 10 else "")
        print(
            f"  {entry['file']}: {entry['plots']:,} plots, {entry['used']:,} fitted, {len(rows)} outliers"
            + (f" (rows {shown})" if rows else "")
            + (
                "; adds no bias information (its legs absorb it: one radar alone saw each)"
                if entry["used"] and not entry["informative"]
                else ""
            )
        )
    _print_fit(result)
    return 0
