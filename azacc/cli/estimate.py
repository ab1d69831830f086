"""`azacc estimate`: the radars' biases from a plot file (CSV, or an ASTERIX recording)."""

import dataclasses
import math
from pathlib import Path

import numpy as np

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


def _claim_outputs(args) -> None:
    """--corrections and --report, checked before any input is read."""
    if args.corrections is not None:
        if Path(args.corrections).suffix.lower() != ".json":
            raise CLIError(f"--corrections must name a .json file, got {args.corrections}")
        claim_output(args.corrections, "--corrections")
    if args.report is not None:
        if Path(args.report).suffix.lower() not in (".html", ".htm"):
            raise CLIError(f"--report must name an .html file, got {args.report}")
        claim_output(args.report, "--report")


def _fit_options(args, scenario) -> dict:
    """`estimate_biases`' options from --biases, --leg-duration, --gate and --accept-bad-fit."""
    from .._estimation.estimate import MAX_CHI2_PER_DOF

    if args.leg_duration is not None and not (np.isfinite(args.leg_duration) and args.leg_duration > 0):
        raise CLIError(f"--leg-duration must be a positive number of seconds, got {args.leg_duration:g}")
    if not 0 < args.gate < 1:
        raise CLIError(f"--gate must lie in (0, 1), got {args.gate:g}")
    return dict(
        biases=kinds_of(args, scenario),
        leg_duration=args.leg_duration,
        gate_probability=args.gate,
        sites=scenario.sites,
        max_chi2_per_dof=math.inf if args.accept_bad_fit else MAX_CHI2_PER_DOF,
    )


def _read_plots(args, path, scenario, altitude):
    """One plot file's plots (with --flight-level and --no-reference applied), and its recording
    (None for a CSV file)."""
    from ..io.plotfiles import read_plot_file

    # An ASTERIX recording's radars are the scenario's sac/sic (a clear error where they lack them).
    plots, recording = read_plot_file(
        path, scenario.scene.names, sensors=scenario, destinations=udp_destinations(args)
    )
    if altitude is not None:
        if plots.altitude is not None:
            if recording is not None:
                raise CLIError(f"{path} carries flight levels (I048/090): drop --flight-level")
            raise CLIError(f"{path} has an altitude_m column: drop --flight-level (or the column)")
        plots = dataclasses.replace(plots, altitude=np.full(len(plots), altitude))
    if args.no_reference:
        plots = dataclasses.replace(plots, reference=None)
    return plots, recording


def run_estimate(args) -> int:
    setup_x64()
    from ..io.plotfiles import is_url, plot_files

    _claim_outputs(args)
    scenario = load_scenario_arg(args.scenario)
    options = _fit_options(args, scenario)
    altitude = altitude_km(args.flight_level)
    files = plot_files(
        args.plots,
        scenario.scene.names,
        sensors=scenario,
        destinations=udp_destinations(args),
        altitude=altitude,
        reference=not args.no_reference,
    )
    if len(files) > 1 or is_url(files[0].path) or args.workers is not None or args.scheduler is not None:
        return _estimate_archive(args, scenario, files, options)
    (path,) = args.plots
    plots, recording = _read_plots(args, path, scenario, altitude)
    if recording is not None and not args.json:
        print(recording.summary())  # what was read comes first, before the fit's progress
    result = _fit(plots, scenario, options, path)
    _write_corrections(args, result, scenario, path)
    _write_report(args, result, plots, scenario, recording, path)
    if args.json:
        _print_json(result, plots, recording)
    else:
        where = "rows" if recording is None else f"records at {recording.where}"
        print(result.summary(scenario.name, plots, where))
    return 0


def _fit(source, scenario, options, label, client=None):
    """`estimate_biases` of `source` (plots, or an archive's files), its errors named by `label`."""
    from .._estimation.estimate import estimate_biases
    from .._estimation.plots import PlotFileError

    try:
        with fit_progress() as progress:
            return estimate_biases(source, scenario.scene, progress=progress, client=client, **options)
    except PlotFileError:
        raise  # names its file and row already
    except ValueError as e:  # what the plots cannot give, named by their file
        raise CLIError(f"{label}: {e}") from None


def _print_json(result, plots, recording) -> None:
    summary = {
        **result.summary_dict(),
        "outlier_rows": [int(r) for r in result.outlier_rows(plots)],
        "duplicate_rows": [] if plots.duplicates is None else [int(r) for r in plots.duplicates],
    }
    if recording is not None:  # rows are the records' byte offsets
        summary["recording"] = recording.as_dict()
    print_json(summary)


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


def _estimate_archive(args, scenario, files, options) -> int:
    """Several files: one fit with each file a chunk, read where it is held (this process, one at a
    time, or a Dask cluster's workers); the files' outliers by file."""
    label = f"{files[0].path} … ({len(files)} files)" if len(files) > 1 else str(files[0].path)
    with cluster_client(args) as client:
        result = _fit(files, scenario, options, label, client)
    _write_corrections(args, result, scenario, label)
    _write_report(args, result, None, scenario, None, label)
    if args.json:
        per_file = [c.as_dict(result.names, result.kinds) for c in result.chunks]
        print_json({**result.summary_dict(), "files": per_file})
    else:
        print(result.archive_summary(scenario.name, len(files)))
    return 0
