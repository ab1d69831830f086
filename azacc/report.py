"""The registration report: one self-contained HTML page (figures embedded as PNG) that the
people who run registration can read, file and send — `azacc estimate … --report report.html`.

It holds what the estimate says and how far to trust it: the per-radar table (each bias ± 1σ,
the plots used and rejected, the aircraft, the RMS normalised residuals), the fit's χ²/dof
against the range its σ's allow, the ADS-B reference, the correlations that matter (the common
mode of the gains, each radar's azimuth bias against its time offset, any pair beyond |ρ| 0.5),
what could not be estimated and why, and three figures: the correlations, the residuals against
azimuth, range and time per radar, and a map of the tracks and radars. Like `azacc.plotting`,
it imports matplotlib and sits at the edge: the numerical core never imports it.
"""

import base64
import html
import io
import math

import numpy as np

from ._engine.biases import display_unit, to_display
from ._units import value_and_sigma

__all__ = ["registration_report"]

CORRELATION_SHOWN = 0.5  # pairs of estimates with |ρ| beyond this are listed


def _png(fig) -> str:
    """The figure as an <img> of an embedded PNG (and the figure closed)."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    data = base64.b64encode(buffer.getvalue()).decode("ascii")
    return f'<img class="figure" alt="figure" src="data:image/png;base64,{data}">'


def _clock(seconds: float) -> str:
    """Seconds since the recording's first midnight as [day +N] hh:mm:ss."""
    days, rest = divmod(float(seconds), 86400.0)
    h, rest = divmod(rest, 3600.0)
    m, s = divmod(rest, 60.0)
    return (f"day +{int(days)} " if days else "") + f"{int(h):02d}:{int(m):02d}:{s:04.1f}"


def _correlations(estimate) -> list[str]:
    """Sentences on the correlations that matter, most correlated first."""
    cov = np.asarray(estimate.covariance, np.float64)
    sd = np.sqrt(np.diag(cov))
    rho = cov / np.outer(sd, sd)
    names, kinds, m = estimate.names, estimate.kinds, len(estimate.names)
    lines = []
    if "gain" in kinds:
        j = kinds.index("gain")
        block = cov[j * m : (j + 1) * m, j * m : (j + 1) * m]
        common = math.sqrt(float(np.sum(block))) / m
        lines.append(
            f"Common mode of the gains (their mean): σ {to_display('gain', common):.3g} ppm, against a median "
            f"σ of one gain of {to_display('gain', float(np.median(np.sqrt(np.diag(block))))):.3g} ppm"
        )
    if "azimuth" in kinds and "time" in kinds:
        a, t = kinds.index("azimuth"), kinds.index("time")
        pairs = ", ".join(f"{n} {rho[a * m + k, t * m + k]:+.2f}" for k, n in enumerate(names))
        lines.append(f"Azimuth bias against time offset of the same radar: ρ {pairs}")
    labels = [f"{n} {kind}" for kind in kinds for n in names]
    i, j = np.triu_indices(len(labels), 1)
    strong = np.flatnonzero(np.abs(rho[i, j]) > CORRELATION_SHOWN)
    for s in strong[np.argsort(-np.abs(rho[i, j][strong]))][:12]:
        lines.append(f"{labels[i[s]]} and {labels[j[s]]}: ρ {rho[i[s], j[s]]:+.2f}")
    if not strong.size:
        lines.append(f"No two estimates are correlated beyond |ρ| {CORRELATION_SHOWN:g}")
    return lines


def _radar_table(estimate, plots, scene, sac_sic) -> str:
    kinds = estimate.kinds
    head = "".join(f"<th>{html.escape(k)}, {display_unit(k)}</th>" for k in kinds)
    rows = []
    per_plot = plots is not None and estimate.plot_leg is not None
    for k, name in enumerate(estimate.names):
        r = scene.index(name)
        pair = sac_sic[r] if sac_sic and sac_sic[r] is not None else None
        cells = "".join(
            "<td>{} ± {}</td>".format(
                *value_and_sigma(
                    float(to_display(kind, estimate.value(kind)[k])),
                    float(to_display(kind, estimate.std_of(kind)[k])),
                )
            )
            for kind in kinds
        )
        if per_plot:
            mine = plots.radar == r
            rejected = f"{int(np.sum(mine[estimate.outliers])):,}"
            aircraft = np.unique(plots.aircraft[mine & (estimate.plot_leg >= 0)]).size
        else:
            rejected = aircraft = "–"
        used = "–" if estimate.plots_used is None else f"{int(estimate.plots_used[k]):,}"
        rows.append(
            f"<tr><td>{html.escape(name)}</td><td>{'' if pair is None else f'{pair[0]}/{pair[1]}'}</td>{cells}"
            f"<td>{used}</td><td>{rejected}</td>"
            f"<td>{aircraft}</td><td>{estimate.rms_range[k]:.2f}</td><td>{estimate.rms_azimuth[k]:.2f}</td></tr>"
        )
    for name, why in estimate.unestimated.items():
        rows.append(
            f'<tr class="missing"><td>{html.escape(name)}</td><td colspan="{len(kinds) + 6}">not estimated: '
            f"{html.escape(why)}</td></tr>"
        )
    return (
        "<table><tr><th>radar</th><th>SAC/SIC</th>" + head + "<th>plots used</th><th>rejected</th>"
        "<th>aircraft</th><th>RMS range</th><th>RMS azimuth</th></tr>" + "".join(rows) + "</table>"
    )


def _not_identified(estimate) -> list[str]:
    lines = [f"{name}: not estimated — {why}" for name, why in estimate.unestimated.items()]
    missing = [k for k in ("azimuth", "range", "gain", "time") if k not in estimate.kinds]
    if missing:
        lines.append(f"Not estimated (not asked for): {', '.join(missing)}")
    if "time" not in estimate.kinds and estimate.reference is None:
        lines.append(
            "Time offsets: without a reference sensor only their differences show; a common offset moves "
            "every plot along its track, which the track absorbs — record ADS-B (CAT021) with the radars"
        )
    for why, index in estimate.skipped.items():
        lines.append(f"Left out before the fit: {why} ({index.size:,} plots)")
    return lines


STYLE = """
body { font-family: sans-serif; margin: 2em auto; max-width: 72em; color: #222; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th { background: #eee; } td:first-child { text-align: left; font-weight: bold; }
tr.missing td { color: #a33; text-align: left; }
img.figure { max-width: 100%; display: block; margin: 1em 0; border: 1px solid #ddd; }
.warning { color: #a33; }
"""
# Marks the page once every figure has loaded, so that a browser (or a test) can tell.
SCRIPT = """
window.addEventListener("load", function () {
  var images = Array.from(document.images);
  var ok = images.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
  document.body.setAttribute("data-figures", ok + " of " + images.length + " loaded");
});
"""


def registration_report(estimate, plots, scene, *, scenario=None, recording=None, source=None) -> str:
    """The registration report of `estimate` (a `BiasEstimate`) as one HTML page (a str).

    **Arguments:**

    - `estimate`, and the `plots` it was estimated from (in one piece, for the residuals and the
      map; for an archive in chunks, None: the page then holds the tables only), `scene`.
    - `scenario`: the `Scenario` (its name, SAC/SIC and, when geodetic, its sites and plane).
    - `recording`: the ASTERIX `Recording` account, whose summary line is shown; `source`: the
      file(s) estimated, as shown.
    """
    from . import plotting

    title = f"Registration — {scenario.name}" if scenario is not None else "Registration"
    sites = None if scenario is None else scenario.sites
    plane = None if scenario is None else scenario.plane
    sac_sic = () if scenario is None else scenario.sac_sic
    dof = max(estimate.dof, 1)
    half = 3.29 * math.sqrt(2 / dof)
    facts = []
    if source is not None:
        facts.append(f"Data: {html.escape(str(source))}")
    if recording is not None:
        facts.append(f"Read: {html.escape(recording.summary())}")
    if estimate.span is not None:
        first, last = estimate.span
        facts.append(f"Time span: {_clock(first)} – {_clock(last)} ({(last - first) / 3600:.3g} h)")
    used = None if estimate.plots_used is None else int(np.sum(estimate.plots_used))
    facts.append(
        (f"{used:,} plots fitted, " if used is not None else "")
        + f"{estimate.outliers.size:,} rejected, {len(estimate.legs):,} straight legs"
    )
    ref = estimate.reference
    if ref is not None:
        facts.append(
            f"ADS-B reference: {ref.used:,} of {ref.reports:,} reports fitted, {ref.outliers.size:,} rejected, "
            f"{ref.unmatched:,} outside every radar track; RMS normalised residual {ref.rms[0]:.2f} east, "
            f"{ref.rms[1]:.2f} north"
        )
    else:
        facts.append("No reference sensor: the radars are registered against each other")
    facts.append(
        f"χ²/dof = {estimate.chi2 / dof:.3f} over {estimate.dof:,} degrees of freedom (the σ's allow "
        f"{1 - half:.3f}–{1 + half:.3f}); {'converged' if estimate.converged else 'NOT converged'} in "
        f"{estimate.steps} steps, {estimate.rounds} round(s)"
    )
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title><style>{STYLE}</style><script>{SCRIPT}</script></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        "<ul>" + "".join(f"<li>{f}</li>" for f in facts) + "</ul>",
    ]
    parts += [f'<p class="warning">Warning: {html.escape(w)}</p>' for w in estimate.warnings]
    parts += [
        "<h2>Biases per radar</h2>",
        "<p>Each bias ± 1σ (the Cramér–Rao bound at the estimate); measured = true + bias: subtract each "
        "bias from what its radar reports. RMS columns: normalised residuals, ≈ 1 when the σ's are right.</p>",
        _radar_table(estimate, plots, scene, sac_sic),
        "<h2>Correlations that matter</h2>",
        "<ul>" + "".join(f"<li>{html.escape(c)}</li>" for c in _correlations(estimate)) + "</ul>",
        _png(plotting.plot_correlations(estimate)),
        "<h2>What could not be identified</h2>",
    ]
    missing = _not_identified(estimate)
    parts.append(
        "<ul>" + "".join(f"<li>{html.escape(c)}</li>" for c in missing) + "</ul>"
        if missing
        else "<p>Every radar and every kind asked for was estimated.</p>"
    )
    if plots is not None and estimate.residuals is not None:
        parts += [
            "<h2>Residuals</h2>",
            f"<p>At most {plotting.MAX_POINTS_PER_PANEL:,} plots a panel, evenly sampled.</p>",
            _png(plotting.plot_residuals(estimate, plots, scene)),
            "<h2>Tracks and radars</h2>",
            _png(plotting.plot_registration_map(estimate, plots, scene, sites=sites, plane=plane)),
        ]
    else:
        parts.append("<p>An archive in chunks: residuals and tracks are not kept, so not drawn.</p>")
    parts.append("</body></html>")
    return "\n".join(parts)
