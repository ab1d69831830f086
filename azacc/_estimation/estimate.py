"""Estimating the biases from plots of whole tracks: nonlinear least squares over straight legs,
block-structured so that it scales to recordings, robust to gross plots.

Unknowns: every leg's start and velocity (4 each) and the shared biases of the kinds asked (qM).
Each plot's residual depends on its own leg and on the biases only, so the Gauss–Newton normal
equations have an arrow structure: a 4 × 4 block per leg, the qM × qM bias block, and the
couplings between them. Levenberg–Marquardt steps eliminate the legs by the Schur complement —
O(plots) work and O(legs) memory a step, never a dense Jacobian. At the solution the reduced
bias information is the inverse of the bias block of the inverse Gauss–Newton information: the
Cramér–Rao bound.

A reference sensor (ADS-B reports, `Plots.reference`) adds rows of its own: a report of an
aircraft at instant t is a residual (x(t) − report) / σ_report of the leg flying at t, which
depends on the leg only (no bias of its own, no time offset), so each report adds to its leg's
block and nothing to the bias block. Reports are associated with the radar tracks of their
aircraft by identifier and time; they fix what radars alone cannot (a common translation, a
common time offset), and let one radar be registered on its own.

Robustness: each leg starts from a robust straight-line fit to the plotted marks (medians of the
track's two halves, then Tukey-biweight reweighting), which leaves gross plots out before the
first step; after the fit a χ² gate rejects what still does not fit, and refits, without ever
letting the gate take more than half of a leg's plots.
"""

import dataclasses
import math
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._engine.biases import KINDS, bias_kinds, display_unit, kind_index, to_display
from .._engine.elimination import track_factor
from .._engine.identifiability import explain, variance_shares
from .._engine.measurement import polar, residuals, true_instant
from .._engine.scene import Scene
from .._limits import check_count
from .._memory import check_memory
from .._results import ShortRepr
from .._shapes import bucket
from .._units import value_and_sigma
from .chunks import holder_for
from .plots import Plots

V_SCALE = 100.0  # velocities are solved for in km per 100 s, biases in their kinds' scales: O(1) unknowns


def bias_scales(kinds: tuple[str, ...], m: int) -> np.ndarray:
    """The solver scale of every entry of a kind-major bias vector (qM,), library units."""
    return np.repeat([KINDS[k].solver_scale for k in kinds], m)


class ReferenceRows(eqx.Module):
    """Reference reports of a `TrackProblem`: each one's instant `tau` (R,) s from its leg's
    reference instant, its `leg` (R,), its `position` (R, 2) km on the plane, its `sigma` (R,)
    km (1σ per axis) and `weight` (R,), 1 in use and 0 rejected."""

    tau: jax.Array
    leg: jax.Array
    position: jax.Array
    sigma: jax.Array
    weight: jax.Array


class TrackProblem(eqx.Module):
    """Plots of straight legs x = x0 + v τ sharing the radars' biases (eq. 1): what the residuals
    need. `weight` is 1 for plots in use, 0 for rejected ones; `altitude` (N,) km when `range`
    holds slant ranges; `scales` (qM,): the bias unknowns are value / scale; `reference`: the
    reference reports fitted with the plots (`ReferenceRows`), or None."""

    scene: Scene
    tau: jax.Array
    leg: jax.Array
    radar: jax.Array
    range: jax.Array
    azimuth: jax.Array
    weight: jax.Array
    scales: jax.Array
    kinds: tuple[str, ...] = eqx.field(static=True)
    altitude: jax.Array | None = None
    reference: ReferenceRows | None = None


def unpack(y, problem: TrackProblem):
    """Legs (L, 4) km, km/s and the biases {kind: (M,)} in library units from the unknowns."""
    legs, b = y
    m = problem.scene.num_radars
    b = b * problem.scales
    values = {k: b[j * m : (j + 1) * m] for j, k in enumerate(problem.kinds)}
    return jnp.concatenate([legs[..., :2], legs[..., 2:] / V_SCALE], -1), values


def plot_residuals(legs, values, p: TrackProblem):
    """Normalised residuals (N, 2) of range and azimuth, eq. (1) through `_measurement`; the
    residuals of rejected plots (weight 0) are 0, however gross."""
    tau = true_instant(p.tau, p.radar, values.get("time"))
    x = legs[p.leg, :2] + legs[p.leg, 2:] * tau[:, None]
    rng, az = polar(x, p.radar, p.scene.positions, p.scene.height, p.altitude, values)
    res = residuals(p.range, p.azimuth, rng, az, p.scene.sigma_range[p.radar], p.scene.sigma_azimuth[p.radar])
    return jnp.where(p.weight[:, None] > 0, res, 0)


def report_residuals(legs, ref: ReferenceRows):
    """Normalised residuals (R, 2), east and north, of reference reports: (x(t) − report) / σ of
    the leg flying at the report's instant — no bias, no time offset; 0 where rejected."""
    x = legs[ref.leg, :2] + legs[ref.leg, 2:] * ref.tau[:, None]
    return jnp.where(ref.weight[:, None] > 0, (x - ref.position) / ref.sigma[:, None], 0)


def track_residuals(y, p: TrackProblem):
    """The residuals as one vector, the plots' then the reports': the least-squares function
    (used by `validate`)."""
    legs, values = unpack(y, p)
    r = plot_residuals(legs, values, p).reshape(-1)
    if p.reference is None:
        return r
    return jnp.concatenate([r, report_residuals(legs, p.reference).reshape(-1)])


def _report_jacobian(ref: ReferenceRows):
    """The Jacobian (R, 2, 4) of the reports' residuals with respect to their legs' unknowns
    (x0, y0 km; vx, vy in km per `V_SCALE` s): [I, τ/V_SCALE · I] / σ, written out — a report has
    no bias column, so it needs no autodiff."""
    t = ref.tau / V_SCALE
    one, zero = jnp.ones_like(t), jnp.zeros_like(t)
    rows = jnp.stack([jnp.stack([one, zero, t, zero], -1), jnp.stack([zero, one, zero, t], -1)], -2)
    return rows / ref.sigma[:, None, None]


def _normal_equations(y, p: TrackProblem, n_legs: int):
    """The cost Σ r² and the arrow-structured Gauss–Newton system at y: per-leg A (L, 4, 4),
    couplings B (L, 4, qM), bias block C (qM, qM), gradients g_l (L, 4) and g_b (qM,). Reference
    reports add to A and g_l only.

    A plot's residual depends on its leg and on its own radar's q biases only, so its bias
    Jacobian has q columns, not qM: C is block-diagonal over the radars (entries between kinds of
    one radar) and each leg couples to the radars that saw it. Assembled by sums over radars and
    (leg, radar) pairs, the work per plot is O(q), whatever the number of radars."""
    legs, b = y
    r, jl, jo = _jacobians(legs, b, p)
    m, q = p.scene.num_radars, len(p.kinds)
    w = p.weight[:, None, None]
    wl, wo = jl * w, jo * w
    a = jax.ops.segment_sum(jnp.einsum("nai,naj->nij", wl, jl), p.leg, num_segments=n_legs)
    pairs = jax.ops.segment_sum(
        jnp.einsum("nai,naj->nij", wl, jo), p.leg * m + p.radar, num_segments=n_legs * m
    )
    bb = jnp.moveaxis(pairs.reshape(n_legs, m, 4, q), 1, 3).reshape(n_legs, 4, q * m)  # kind-major
    own = jax.ops.segment_sum(jnp.einsum("nai,naj->nij", wo, jo), p.radar, num_segments=m)  # (M, q, q)
    c = jnp.einsum("kij,kl->ikjl", own, jnp.eye(m, dtype=own.dtype)).reshape(q * m, q * m)
    gl = jax.ops.segment_sum(jnp.einsum("nai,na->ni", wl, r), p.leg, num_segments=n_legs)
    gb = jax.ops.segment_sum(jnp.einsum("nai,na->ni", wo, r), p.radar, num_segments=m).T.reshape(q * m)
    cost = jnp.sum(r**2)
    ref = p.reference
    if ref is not None:
        rr = report_residuals(unpack(y, p)[0], ref)
        jr = _report_jacobian(ref) * ref.weight[:, None, None]
        a = a + jax.ops.segment_sum(jnp.einsum("nai,naj->nij", jr, jr), ref.leg, num_segments=n_legs)
        gl = gl + jax.ops.segment_sum(jnp.einsum("nai,na->ni", jr, rr), ref.leg, num_segments=n_legs)
        cost = cost + jnp.sum(rr**2)
    return cost, a, bb, c, gl, gb


def _jacobians(legs, b, p: TrackProblem):
    """Per plot: residual (N, 2) and its Jacobians with respect to its leg (N, 2, 4) and its own
    radar's biases of each kind (N, 2, q), by forward-mode autodiff of the measurement equation."""
    m = p.scene.num_radars
    own = jnp.arange(len(p.kinds)) * m  # kind j of radar k is entry j·M + k

    def one(leg_y, tau, radar, rng, az, weight, alt):
        q = TrackProblem(
            p.scene,
            tau[None],
            jnp.zeros((1,), jnp.int32),
            radar[None],
            rng[None],
            az[None],
            weight[None],
            p.scales,
            p.kinds,
            None if alt is None else alt[None],
        )

        def f(leg_y, b_own):
            return track_residuals((leg_y[None], b.at[own + radar].set(b_own)), q)

        b_own = b[own + radar]
        jl, jo = jax.jacfwd(f, argnums=(0, 1))(leg_y, b_own)
        return f(leg_y, b_own), jl, jo

    alt = p.altitude
    return jax.vmap(one, in_axes=(0, 0, 0, 0, 0, 0, None if alt is None else 0))(
        legs[p.leg], p.tau, p.radar, p.range, p.azimuth, p.weight, alt
    )


# Every chunk's arrays are padded to a bucket size (`_shapes.bucket`) so that chunks of similar
# sizes, and recordings of similar sizes, share one compiled program (padding: weight-0 copies of
# a plot, and legs without plots, which the elimination leaves out).


@eqx.filter_jit
def _reduce_kernel(legs, b, mu, p: TrackProblem, n_legs: int):
    """One chunk's share of a step: the legs eliminated with damping μ. Returns A_d⁻¹g (L, 4),
    A_d⁻¹B (L, 4, qM) for the legs' update, and the sums it adds to the bias system: C (qM, qM),
    Σ BᵀA_d⁻¹B, g_b, Σ BᵀA_d⁻¹g, and the cost Σ r². With μ = 0, C − Σ BᵀA⁻¹B is the reduced bias
    information."""
    cost, a, bb, c, gl, gb = _normal_equations((legs, b), p, n_legs)
    # The legs' blocks damped by μ (Marquardt: μ diag A) and factored by the one rule of the
    # track's elimination (`track_factor`: equilibrated, a leg without plots in use — padding —
    # left out, lifted where singular); at μ = 0, C − Σ BᵀA⁻¹B is `eliminate`'s information.
    solved = track_factor(a, mu).solve(jnp.concatenate([bb, gl[..., None]], -1))
    ainv_b, ainv_g = solved[..., :-1], solved[..., -1]
    t = jnp.einsum("lia,lib->ab", bb, ainv_b)
    u = jnp.einsum("lia,li->a", bb, ainv_g)
    return ainv_g, ainv_b, c, t, gb, u, cost


@eqx.filter_jit
def _bias_step(c, t, gb, u, mu):
    """The damped bias step from the chunks' sums: the Schur complement S = C + μ diag C − Σ BᵀA_d⁻¹B
    solved (Jacobi-scaled) for −g_b + Σ BᵀA_d⁻¹g; and the step in units of the biases' standard
    deviations, √diag S⁻¹ (the test of convergence)."""
    s = c + mu * jnp.diag(jnp.diag(c)) - t
    rhs = -gb + u
    d = 1 / jnp.sqrt(jnp.where(jnp.diag(s) > 0, jnp.diag(s), 1))
    scaled = s * d[:, None] * d[None, :]
    db = d * jnp.linalg.solve(scaled, d * rhs)
    sd = d * jnp.sqrt(jnp.abs(jnp.diag(jnp.linalg.inv(scaled))))
    return db, jnp.max(jnp.abs(db) / jnp.where(sd > 0, sd, 1))


def _cost(y, p):
    return jnp.sum(track_residuals(y, p) ** 2)


@eqx.filter_jit
def _trial_kernel(legs, ainv_g, ainv_b, db, b_trial, p: TrackProblem):
    """The legs' update for the bias step db, the trial's cost, and the squared norms of the
    update, the trial legs and the present legs (for the step's relative size)."""
    dl = -ainv_g - jnp.einsum("lia,a->li", ainv_b, db)
    trial = legs + dl
    return trial, _cost((trial, b_trial), p), jnp.sum(dl**2), jnp.sum(trial**2), jnp.sum(legs**2)


@eqx.filter_jit
def _residual_kernel(legs, b, p: TrackProblem):
    legs, values = unpack((legs, b), p)
    reports = None if p.reference is None else report_residuals(legs, p.reference)
    return plot_residuals(legs, values, p), reports


@dataclasses.dataclass(frozen=True, repr=False)
class ReferenceFit(ShortRepr):
    """What the reference reports (ADS-B) did in a fit: `reports` given, `used` fitted,
    `unmatched` left out because no radar track of their aircraft spans their instant,
    `outliers` (indices into the reports given, over the chunks in order) rejected by the robust
    start or the χ² gate, and `rms` (2,) the RMS normalised residual east and north of those used
    (≈ 1 when their σ's, from NACp, are right)."""

    reports: int
    used: int
    unmatched: int
    outliers: np.ndarray
    rms: np.ndarray

    def as_dict(self) -> dict:
        return {
            "reports": self.reports,
            "used": self.used,
            "unmatched": self.unmatched,
            "outliers": int(self.outliers.size),
            "rms_east": float(self.rms[0]),
            "rms_north": float(self.rms[1]),
        }

    def summary(self) -> str:
        """One line: the reports fitted, rejected and unmatched, and their RMS normalised residuals."""
        return (
            f"ADS-B reference: {self.used:,} of {self.reports:,} reports fitted, {self.outliers.size:,} "
            f"rejected, {self.unmatched:,} outside every radar track; RMS normalised residual "
            f"{self.rms[0]:.2f} east, {self.rms[1]:.2f} north (≈ 1 when the σ's from NACp are right)"
        )


@dataclasses.dataclass(frozen=True)
class BiasEstimate:
    """Biases estimated from plots by nonlinear least squares over straight legs.

    - `kinds`: the kinds estimated; `biases` (qM,) kind-major (all radars' first kind, then the
      next kind, …) in library units (rad, km, 1, s) — for azimuth alone, the (M,) azimuth biases;
      `covariance` (qM, qM), the bias block of the inverse Gauss–Newton information (the
      Cramér–Rao bound at the estimate); `std` (qM,). `value(kind)` and `std_of(kind)` give
      one kind's (M,) entries.
    - `legs`: (L, 4) x0, y0 km and vx, vy km/s of each leg at its reference instant `leg_t_ref`;
      `leg_aircraft`: the aircraft of each leg; `plot_leg`: the leg of every plot.
    - `residuals`: (N, 2) normalised range and azimuth residuals of every plot.
    - `outliers`: indices of the plots rejected (by the robust start or the χ² gate with 2
      degrees of freedom beyond its 1 − `gate_probability` quantile).
    - `rms_range`, `rms_azimuth`: (M,) RMS normalised residuals per radar over the plots used
      (≈ 1 when the model and the σ's are right); `chi2`, `dof`: of the fit.
    - `converged`: the last solve converged; `steps`: its steps; `rounds`: solves (gating rounds).
    - `warnings`: sentences on what the fit statistics say is wrong with the model (empty when
      χ²/dof lies within its 99.9 % range for the plots' σ's).
    - `skipped`: {reason: indices of the plots left out before the fit} (tracks too brief for a
      leg, tracks one radar sees twice a scan: `track_pieces`); their `plot_leg` is −1 and their `residuals` 0, and they are not
      `outliers`. Per-plot arrays and indices refer to the plots given.
    - `unestimated`: {radar name: why} for the radars left out (no usable plots); `names`,
      `biases` and the per-radar arrays hold the other radars only.
    - `plots_used`: (M,) plots each radar contributed to the fit; `span`: the first and last
      time stamp of the plots fitted, s; `chunks`: one `ChunkReport` per chunk (its plots, what
      it used, its outliers' rows).
    - `reference`: what the reference reports did (`ReferenceFit`), or None without reports.
    """

    names: tuple[str, ...]
    biases: np.ndarray
    covariance: np.ndarray
    std: np.ndarray
    legs: np.ndarray
    leg_t_ref: np.ndarray
    leg_aircraft: np.ndarray
    plot_leg: np.ndarray
    residuals: np.ndarray
    outliers: np.ndarray
    rms_range: np.ndarray
    rms_azimuth: np.ndarray
    chi2: float
    dof: int
    converged: bool
    steps: int
    rounds: int
    kinds: tuple[str, ...] = ("azimuth",)
    warnings: tuple[str, ...] = ()
    skipped: dict = dataclasses.field(default_factory=dict)
    unestimated: dict = dataclasses.field(default_factory=dict)
    plots_used: np.ndarray | None = None
    span: tuple[float, float] | None = None
    chunks: tuple["ChunkReport", ...] = ()
    reference: "ReferenceFit | None" = None

    def as_dict(self) -> dict:
        """The estimate as JSON-ready data: per radar each kind's bias and 1σ in the kind's display
        unit (deg, m, ppm, ms; `unit` says which) and the plots it used; the fit's χ²/dof, degrees
        of freedom and counts; what was skipped, what could not be estimated, and the warnings."""
        radars = {}
        for k, name in enumerate(self.names):
            entry = {
                kind: {
                    "bias": float(to_display(kind, self.value(kind)[k])),
                    "std": float(to_display(kind, self.std_of(kind)[k])),
                    "unit": display_unit(kind),
                }
                for kind in self.kinds
            }
            if self.plots_used is not None:
                entry["plots"] = int(self.plots_used[k])
            radars[name] = entry
        return {
            "kinds": list(self.kinds),
            "radars": radars,
            "chi2_per_dof": self.chi2 / max(self.dof, 1),
            "dof": int(self.dof),
            "legs": len(self.legs),
            "outliers": int(self.outliers.size),
            "skipped": {why: int(index.size) for why, index in self.skipped.items()},
            "unestimated": dict(self.unestimated),
            "converged": bool(self.converged),
            "warnings": list(self.warnings),
            "reference": None if self.reference is None else self.reference.as_dict(),
        }

    def summary_dict(self) -> dict:
        """The estimate as `azacc estimate --json` prints it: `biases` per radar each kind's value
        and σ in the kind's file unit (`azimuth_deg`, `azimuth_std_deg`, `range_m`, …), the
        `kinds`, `chi2_per_dof`, `warnings`, `skipped` (plots per reason), `unestimated` (radar:
        why) and the `reference` fit (or None)."""
        table = {n: {} for n in self.names}
        for kind in self.kinds:
            spec = KINDS[kind]
            for k, n in enumerate(self.names):
                table[n][spec.file_key()] = float(spec.to_file(self.value(kind)[k]))
                table[n][spec.file_key(std=True)] = float(spec.to_file(self.std_of(kind)[k]))
        return {
            "biases": table,
            "kinds": list(self.kinds),
            "chi2_per_dof": self.chi2 / max(self.dof, 1),
            "warnings": list(self.warnings),
            "skipped": {why: int(index.size) for why, index in self.skipped.items()},
            "unestimated": dict(self.unestimated),
            "reference": None if self.reference is None else self.reference.as_dict(),
        }

    def table(self, plot_counts) -> str:
        """The per-radar table as text, two-space indented.

        **Arguments:**

        - `plot_counts`: (M,) the plots column, one count per radar of `names` (the plots fitted,
          as the caller counts them).

        **Returns:**

        A heading and a line per radar: each kind's bias ± 1σ in its display unit (deg, m, ppm,
        ms; the value to the σ's precision), the plots, the RMS normalised residuals of range and
        azimuth; then a line per radar not estimated and per reason plots were skipped.
        """
        lines = [
            f"  {'radar':<8}"
            + "".join(f"{KINDS[kind].heading():>14}{'± 1σ':>9}" for kind in self.kinds)
            + f"{'plots':>7}{'RMS range':>11}{'RMS azimuth':>13}"
        ]
        for k, name in enumerate(self.names):
            cells = "".join(
                "{:>14}{:>9}".format(
                    *value_and_sigma(
                        float(to_display(kind, self.value(kind)[k])),
                        float(to_display(kind, self.std_of(kind)[k])),
                    )
                )
                for kind in self.kinds
            )
            lines.append(
                f"  {name:<8}{cells}{plot_counts[k]:>7}{self.rms_range[k]:>11.2f}{self.rms_azimuth[k]:>13.2f}"
            )
        lines += [f"  {name:<8}not estimated: {why}" for name, why in self.unestimated.items()]
        lines += [f"  skipped: {why}: {index.size:,} plots" for why, index in self.skipped.items()]
        return "\n".join(lines)

    def fit_summary(self) -> str:
        """The fit's lines, two-space indented: the reference reports, the warnings, χ²/dof and
        convergence."""
        lines = [] if self.reference is None else [f"  {self.reference.summary()}"]
        lines += [f"  warning: {warning}" for warning in self.warnings]
        lines.append(
            f"  χ²/dof = {self.chi2 / max(self.dof, 1):.3f} (RMS columns: normalised residuals, ≈ 1 when the "
            f"σ's are right); {'converged' if self.converged else 'NOT converged'} in {self.steps} steps, "
            f"{self.rounds} round(s)"
        )
        return "\n".join(lines)

    def outlier_rows(self, plots: Plots) -> np.ndarray:
        """The rows (or frames, records) of the outliers in `plots`' file, else their indices."""
        return plots.row[self.outliers] if plots.row is not None else self.outliers

    def summary(self, name: str, plots: Plots, where: str = "rows") -> str:
        """The estimate from one plot file as text: a line of what it comes from (scenario `name`),
        the table (`table`), the outliers and the exact duplicates dropped (their first ten rows,
        `where` naming how they count: "rows", or "records at bytes" …), and the fit (`fit_summary`).

        **Arguments:**

        - `name`: the scenario's name.
        - `plots`: the plots the estimate is of (those given to `estimate_biases`).
        - `where`: what the plots' rows are.
        """
        used = self.plot_leg >= 0
        counts = [int(np.sum(used & (plots.radar == plots.names.index(n)))) for n in self.names]
        rows = self.outlier_rows(plots)
        lines = [
            f"{name}: biases from {int(used.sum()):,} plots of {np.unique(plots.aircraft[used]).size} aircraft "
            f"({int(self.plot_leg.max()) + 1} straight legs)",
            self.table(counts),
            f"  outliers rejected: {rows.size}" + (f" ({where} {_first_ten(rows)})" if rows.size else ""),
        ]
        if plots.duplicates is not None:
            lines.append(
                f"  exact duplicate plots dropped: {plots.duplicates.size} ({where} {_first_ten(plots.duplicates)})"
            )
        lines.append(self.fit_summary())
        return "\n".join(lines)

    def archive_summary(self, name: str, files: int) -> str:
        """The estimate from an archive, a chunk per file, as text.

        **Arguments:**

        - `name`: the scenario's name; `files`: the files the archive holds.

        **Returns:**

        A line of what the biases come from (the plots of the files that add information, and
        those of files that fit only their own legs), the table (`table`, its plots column
        counting the informative files' plots), a line per file (`ChunkReport.summary`), and the
        fit (`fit_summary`).
        """
        useful = [c for c in self.chunks if c.used and c.informative]
        idle = [c for c in self.chunks if c.used and not c.informative]
        head = (
            f"{name}: biases from {sum(c.used for c in useful):,} plots in {len(useful)} of {files} "
            f"files ({len(self.legs):,} straight legs)"
        )
        if idle:
            head += (
                f"; {sum(c.used for c in idle):,} plots of {len(idle)} file{'s' * (len(idle) > 1)} fit only "
                "their own legs"
            )
        counts = sum((c.radar_used for c in useful), np.zeros(len(self.names), int))
        lines = [head, self.table(counts), *(f"  {c.summary()}" for c in self.chunks), self.fit_summary()]
        return "\n".join(lines)

    def __repr__(self) -> str:
        shown = ", ".join(
            f"{name}: "
            + ", ".join(
                "{} {} ± {} {}".format(
                    kind, *value_and_sigma(v[kind]["bias"], v[kind]["std"]), v[kind]["unit"]
                )
                for kind in self.kinds
            )
            for name, v in self.as_dict()["radars"].items()
        )
        return f"BiasEstimate({shown}; χ²/dof {self.chi2 / max(self.dof, 1):.3f})"

    def _block(self, kind: str | None, vector):
        m = len(self.names)
        j = kind_index(self.kinds, kind)
        return vector[j * m : (j + 1) * m]

    def value(self, kind: str | None = None) -> np.ndarray:
        """One kind's estimates (M,), library units (default: the first kind estimated)."""
        return self._block(kind, self.biases)

    def std_of(self, kind: str | None = None) -> np.ndarray:
        """One kind's standard deviations (M,), library units (default: the first kind)."""
        return self._block(kind, self.std)


def _first_ten(rows) -> str:
    """The first ten of `rows`, comma-separated, with " …" after them when there are more."""
    return ", ".join(map(str, rows[:10])) + (" …" if len(rows) > 10 else "")


MIN_LEG_PLOTS = 4  # a straight leg has four unknowns
# A chunk whose share of every bias's variance is below this adds nothing (`ChunkReport`): of the
# azimuth biases, a chunk of one-radar legs leaves rounding (about 1e-15); of range offsets, which
# bend a straight leg, such a chunk still gives a little (1e-5 of it in the tests' archive).
NO_SHARE = 1e-6
MAX_CHI2_PER_DOF = 10.0  # beyond it a fit is refused (estimate_biases' max_chi2_per_dof)
MAX_GAP_S = 300.0
STEP_TOLERANCE = 1e-10  # converged: a step below this fraction of every bias's σ (_solve)  # a longer gap between an aircraft's plots starts a new track (track_pieces)


def legs_of(plots: Plots, leg_duration: float | None) -> np.ndarray:
    """Leg index of every plot: per aircraft, consecutive pieces of at most `leg_duration` s.

    A piece with fewer than four plots cannot fix a straight leg; it joins the leg before it (or,
    for an aircraft's first piece, the one after).
    """
    leg = np.empty(len(plots), dtype=int)
    order = np.lexsort((plots.time, plots.aircraft))
    aircraft = plots.aircraft[order]
    starts = np.flatnonzero(np.r_[True, aircraft[1:] != aircraft[:-1]])
    ends = np.r_[starts[1:], aircraft.size]
    count = 0
    for lo, hi in zip(starts, ends):
        rows = order[lo:hi]
        if rows.size < MIN_LEG_PLOTS:
            raise ValueError(
                f"aircraft {plots.aircraft_ids[aircraft[lo]]!r} has {rows.size} plots; "
                f"a straight leg needs at least {MIN_LEG_PLOTS}"
            )
        t = plots.time[rows]
        if leg_duration is None:
            leg[rows] = count
            count += 1
            continue
        piece = np.floor((t - t[0]) / leg_duration).astype(np.int64)
        pieces, sizes = np.unique(piece, return_counts=True)
        groups = np.empty(pieces.size, int)
        g, size = -1, 0
        for i, n in enumerate(sizes):  # merge pieces too small to fix a leg into the one before
            if g >= 0 and (n < MIN_LEG_PLOTS or size < MIN_LEG_PLOTS):
                size += n
            else:
                g, size = g + 1, n
            groups[i] = g
        if g > 0 and size < MIN_LEG_PLOTS:
            groups[groups == g] = g - 1
        leg[rows] = count + groups[np.searchsorted(pieces, piece)]
        count += int(groups.max()) + 1
    return leg


def _group_median(values, group, n_groups):
    """The median of `values` within each group (vectorised: one sort)."""
    order = np.lexsort((values, group))
    g = group[order]
    counts = np.bincount(g, minlength=n_groups)
    first = np.r_[0, np.cumsum(counts)[:-1]]
    lo = first + (counts - 1) // 2
    hi = first + counts // 2
    v = values[order]
    return 0.5 * (v[np.minimum(lo, v.size - 1)] + v[np.minimum(hi, v.size - 1)])


def robust_lines(marks, tau, leg, n_legs: int, floor_km, iterations: int = 4):
    """Straight lines (L, 4) = x0, y0, vx, vy through each leg's marks, robust to gross plots, and
    the plots they leave out (bool (N,)).

    Start: the medians of the leg's first and second halves in time (a gross plot cannot move a
    median); then weighted least squares with Tukey's biweight, c = 4.685 robust standard
    deviations of the distances to the line (1.4826 MAD, at least `floor_km` (N,)). Works on
    any finite input: a gross mark gets weight 0 and never enters a sum.
    """
    mid = _group_median(tau, leg, n_legs)
    late = tau > mid[leg]
    # A leg whose instants do not fall on both sides of its median (ties) splits by rank instead:
    # its later half in time order.
    counts = np.bincount(leg, minlength=n_legs)
    one_sided = np.bincount(leg, late, minlength=n_legs)
    tied = (one_sided == 0) | (one_sided == counts)
    if tied.any():
        order = np.lexsort((tau, leg))
        rank = np.empty(leg.size, int)
        rank[order] = np.arange(leg.size) - np.r_[0, np.cumsum(counts)[:-1]][leg[order]]
        late = np.where(tied[leg], rank >= counts[leg] // 2, late)
    halves = [~late, late]
    centres = []
    for half in halves:
        h_leg = np.where(half, leg, n_legs)  # the other half goes to a spare group
        centres.append(
            [
                _group_median(np.where(half, v, 0.0), h_leg, n_legs + 1)[:n_legs]
                for v in (tau, marks[:, 0], marks[:, 1])
            ]
        )
    (t1, x1, y1), (t2, x2, y2) = centres
    dt = np.where(np.abs(t2 - t1) > 0, t2 - t1, 1.0)
    v = np.stack([(x2 - x1) / dt, (y2 - y1) / dt], -1)
    x0 = np.stack([x1, y1], -1) - v * t1[:, None]
    lines = np.concatenate([x0, v], -1)
    keep = np.ones(leg.size, bool)
    for _ in range(iterations):
        pred = lines[leg, :2] + lines[leg, 2:] * tau[:, None]
        dist = np.hypot(*(marks - pred).T)
        scale = np.maximum(1.4826 * _group_median(dist, leg, n_legs)[leg], floor_km)
        u = dist / (4.685 * scale)
        w = np.where(u < 1, (1 - np.minimum(u, 1) ** 2) ** 2, 0.0)
        keep = w > 0
        safe = np.where(keep[:, None], marks, 0.0)
        s = [np.bincount(leg, w * tau**p, minlength=n_legs) for p in range(3)]
        sx = [np.bincount(leg, w * tau**p * safe[:, c], minlength=n_legs) for p in range(2) for c in range(2)]
        det = s[0] * s[2] - s[1] ** 2
        ok = det > 1e-12 * np.maximum(s[0] * s[2], 1e-300)
        det = np.where(ok, det, 1.0)
        vx = (s[0] * sx[2] - s[1] * sx[0]) / det
        vy = (s[0] * sx[3] - s[1] * sx[1]) / det
        px = (sx[0] - s[1] * vx) / np.where(s[0] > 0, s[0], 1)
        py = (sx[1] - s[1] * vy) / np.where(s[0] > 0, s[0], 1)
        lines = np.where(ok[:, None], np.stack([px, py, vx, vy], -1), lines)
    return lines, ~keep


def _bias_reasons(info, scale, kinds, names):
    # The information's own dtype sets explain's noise floor (float32: 1e3 ε32 ≈ 1e-4).
    return explain(np.asarray(info), np.asarray(scale, np.float64), kinds, names, rtol=1e-10)[0]


def _gate(chi2, leg, n_legs, gate, max_fraction=0.5):
    """Plots to keep: χ² within the gate, except that no leg loses more than `max_fraction` of
    its plots (it keeps its best-fitting ones): a gate cannot eat a whole track."""
    keep = chi2 <= gate
    total = np.bincount(leg, minlength=n_legs)
    kept = np.bincount(leg, keep.astype(int), minlength=n_legs)
    short = np.flatnonzero(kept < np.ceil((1 - max_fraction) * total))
    for j in short:
        rows = np.flatnonzero(leg == j)
        best = rows[np.argsort(chi2[rows])[: int(np.ceil((1 - max_fraction) * rows.size))]]
        keep[best] = True
    return keep


def estimate_biases(
    plots,
    scene: Scene,
    *,
    biases=("azimuth",),
    leg_duration: float | None = None,
    gate_probability: float = 1e-4,
    max_rounds: int = 5,
    max_steps: int = 100,
    progress: Callable[[str, int, float], None] | None = None,
    sites=None,
    max_chi2_per_dof: float = MAX_CHI2_PER_DOF,
    max_gap: float = MAX_GAP_S,
    client=None,
    spill=None,
) -> BiasEstimate:
    """Estimate the radars' biases from raw polar plots of whole tracks.

    Every aircraft flies straight legs with unknown start and velocity (one leg per aircraft, or
    legs of at most `leg_duration` s); all share the radar biases. Levenberg–Marquardt fits the
    ranges and azimuths of eq. (1), normalised by each radar's σ's, eliminating the legs block by
    block (O(plots) time, O(legs) memory). Gross plots are left out by a robust start and a χ²
    gate, and the fit repeated until the set of rejected plots no longer changes.

    The fit is a reduction over chunks: each chunk of plots (a file, a time slice) eliminates its
    own legs and adds its share to the bias system, so that an archive larger than memory, or
    spread over a cluster, gives the estimate the same plots give in memory.

    **Arguments:**

    - `plots`: the plots (`read_plots` or `simulate`) — or a sequence of chunks, each `Plots` or
      a callable that reads them (`plot_files`); a track never spans two chunks. `scene`: the
      radars (sites and σ's).
    - `biases`: the kinds to estimate ("azimuth", "range", "gain", "time"; default azimuth).
    - `leg_duration`: cut each aircraft's track into legs of at most this many seconds (for
      turning traffic); None for one straight leg per aircraft.
    - `gate_probability`: a plot is rejected when its residual χ² (2 dof) would be exceeded with
      this probability by a good plot (default 1e-4: threshold 18.4).
    - `max_rounds`: most gating rounds; `max_steps`: most Levenberg–Marquardt steps per round.
    - `progress`: called as `progress(stage, step, cost)` after every step.
    - `sites`: the radars' `RadarSites` when the plots are what real radars measure on the
      Earth (each from its own north, slant ranges over the ellipsoid: any geodetic scenario,
      `Scenario.sites`); each plot is then placed exactly and re-expressed on the tangent plane
      before the fit. None: the plots are eq. (1) on the plane (the scene's own geometry).
    - `max_gap`: an aircraft's plots are one track only while no more than this many seconds
      pass without a plot of it (default 300 s); a later plot starts a new track (the identifier
      flown again, or a gross time stamp), fitted by legs of its own (`track_pieces`).
    - `max_chi2_per_dof`: refuse a fit whose χ²/dof exceeds this (default 10, far beyond the
      99.9 % range of any fit with more than 20 degrees of freedom, 1 ± 3.29 √(2/dof)): the
      model does not describe the plots, and the `ValueError` names the likely causes; `math.inf`
      accepts any fit (its `warnings` still say what is wrong).
    - `client`: a `dask.distributed.Client`: the chunks are read and held by its workers, each
      pass runs there in parallel (the extra `azacc[distributed]`).
    - `spill`: keep each chunk on disk between passes, so that memory holds one chunk at a time:
      True (in the system's temporary directory), a directory, or False (default: when there are
      several chunks and no `client`).

    **Returns:**

    A `BiasEstimate`. Its per-plot arrays (`plot_leg`, `residuals`) refer to the plots given —
    for several chunks they are None (they would hold the whole archive), and `outliers` and
    `skipped` index the chunks' plots one after the other. A `ValueError` naming what cannot be
    told apart when the plots cannot identify the kinds asked (e.g. a common time offset without
    a reference sensor), or naming the rows when the fit fails.
    """
    kinds = bias_kinds(biases)
    max_rounds, max_steps = check_count(max_rounds, "max_rounds"), check_count(max_steps, "max_steps")
    if not 0 < gate_probability < 1:
        raise ValueError("gate_probability must lie in (0, 1)")
    if leg_duration is not None and not (math.isfinite(leg_duration) and leg_duration > 0):
        raise ValueError(f"leg_duration must be a positive number of seconds, got {leg_duration:g}")
    if not (math.isfinite(max_gap) and max_gap > 0):
        raise ValueError(f"max_gap must be a positive number of seconds, got {max_gap:g}")
    sources = [plots] if isinstance(plots, Plots) else list(plots)
    if not sources:
        raise ValueError("no plots: the sequence of chunks is empty")
    with holder_for(len(sources), client, spill) as chunks:
        dtype = np.dtype(scene.dtype).name
        summaries = chunks.start(_prepare, sources, scene, sites, len(kinds), leg_duration, max_gap, dtype)
        return _estimate(chunks, summaries, scene, kinds, leg_duration, gate_probability,
                         max_rounds, max_steps, progress, max_chi2_per_dof)  # fmt: skip


@dataclasses.dataclass(frozen=True, repr=False)
class ChunkReport(ShortRepr):
    """One chunk's part in an estimate: `label` (its file, or None for plots given in memory),
    `plots` (its plots), `used` (those fitted: kept by the gates, each on its leg), `outlier_rows`
    (the rows, frames or records of its plots rejected, as `Plots.row` numbers them, else their
    indices), and `share` (q, M): its part of each bias's variance, kind-major
    (`variance_shares`: the chunks' shares sum to 1); `radar_used` (M,): its plots fitted per
    radar.

    A chunk can be fitted and add nothing: where one radar alone sees each of its legs, a radar's
    azimuth bias, gain and time offset move a straight leg into another straight leg, and the legs
    absorb them. `informative` says whether it adds more than `NO_SHARE` to some bias."""

    label: str | None
    plots: int
    used: int
    outlier_rows: np.ndarray
    share: np.ndarray | None = None
    radar_used: np.ndarray | None = None

    @property
    def informative(self) -> bool:
        """Whether the chunk's plots add information on some bias (its share beyond `NO_SHARE`)."""
        return self.share is None or bool(np.nanmax(self.share, initial=0.0) > NO_SHARE)

    def as_dict(self, names, kinds) -> dict:
        """The chunk's part as JSON-ready data.

        **Arguments:**

        - `names`, `kinds`: the estimate's radars and kinds (the axes of `share`).

        **Returns:**

        `file` (its label), `plots`, `used`, `outlier_rows`, `informative`, and `share` {kind:
        {radar: its share of the bias's variance, 0 to 1}} (a share below 0 from rounding as 0).
        """
        return {
            "file": self.label,
            "plots": self.plots,
            "used": self.used,
            "outlier_rows": [int(r) for r in self.outlier_rows],
            "informative": self.informative,
            "share": {
                kind: {name: max(float(self.share[j, k]), 0.0) for k, name in enumerate(names)}
                for j, kind in enumerate(kinds)
            },
        }

    def summary(self) -> str:
        """One line: the chunk's plots, those fitted, its outliers (the first ten rows), and whether
        it adds no bias information."""
        rows = self.outlier_rows
        line = f"{self.label}: {self.plots:,} plots, {self.used:,} fitted, {len(rows)} outliers"
        if len(rows):
            line += f" (rows {_first_ten(rows)})"
        if self.used and not self.informative:
            line += "; adds no bias information (its legs absorb it: one radar alone saw each)"
        return line


@dataclasses.dataclass
class LegChunk:
    """One chunk's share of the fit: its plots in use, padded to bucket sizes (`bucket`), its
    legs and the step pending on them.

    - `tau`, `leg`, `radar`, `range`, `azimuth`, `altitude` (or None), `weight`: (P,) the
      problem's arrays; the first `n` are plots of the source, the rest weight-0 padding.
    - `index`: (n,) each plot's index in its source; `rows`: its row (or frame, or record) there.
    - The reference reports, padded to a bucket size of their own (all None without reports):
      `ref_tau`, `ref_leg`, `ref_position` (R, 2) km, `ref_sigma` km, `ref_weight` (R,), the
      first `n_ref` real; `ref_index` (n_ref,) each one's index in the source's reports and
      `ref_rows` its row there.
    - `legs`: (Lp, 4) the legs' unknowns (solver units), the first `n_legs` real; `t_ref`,
      `leg_aircraft` (n_legs,): each leg's reference instant and aircraft (an index into the
      source's `aircraft_ids`).
    - `trial`, `ainv_g`, `ainv_b`: the step under trial and the solves that made it.
    """

    tau: np.ndarray
    leg: np.ndarray
    radar: np.ndarray
    range: np.ndarray
    azimuth: np.ndarray
    altitude: np.ndarray | None
    weight: np.ndarray
    n: int
    n_legs: int
    legs: np.ndarray
    t_ref: np.ndarray
    leg_aircraft: np.ndarray
    index: np.ndarray
    rows: np.ndarray | None
    label: str | None = None
    trial: np.ndarray | None = None
    ainv_g: np.ndarray | None = None
    ainv_b: np.ndarray | None = None
    n_ref: int = 0
    ref_tau: np.ndarray | None = None
    ref_leg: np.ndarray | None = None
    ref_position: np.ndarray | None = None
    ref_sigma: np.ndarray | None = None
    ref_weight: np.ndarray | None = None
    ref_index: np.ndarray | None = None
    ref_rows: np.ndarray | None = None

    def problem(self, fit: "_Fit", every: bool = False) -> TrackProblem:
        """The chunk as a `TrackProblem`; `every`: all its plots and reports weighted 1 (padding 0)."""
        dtype = fit.scene.dtype
        weight = (np.arange(self.weight.size) < self.n) if every else self.weight
        reference = None
        if self.ref_tau is not None:
            ref_weight = (np.arange(self.ref_weight.size) < self.n_ref) if every else self.ref_weight
            reference = ReferenceRows(
                jnp.asarray(self.ref_tau, dtype), jnp.asarray(self.ref_leg), jnp.asarray(self.ref_position, dtype),
                jnp.asarray(self.ref_sigma, dtype), jnp.asarray(ref_weight, dtype),
            )  # fmt: skip
        return TrackProblem(
            fit.scene, jnp.asarray(self.tau, dtype), jnp.asarray(self.leg), jnp.asarray(self.radar),
            jnp.asarray(self.range, dtype), jnp.asarray(self.azimuth, dtype), jnp.asarray(weight, dtype),
            jnp.asarray(fit.scales, dtype), fit.kinds,
            None if self.altitude is None else jnp.asarray(self.altitude, dtype), reference,
        )  # fmt: skip

    def row_labels(self) -> tuple[np.ndarray, np.ndarray | None]:
        """The row (or frame, record, else index) in its source of each plot and each report."""
        plots = self.index if self.rows is None else self.rows
        if self.ref_tau is None:
            return plots, None
        return plots, self.ref_index if self.ref_rows is None else self.ref_rows

    def commit(self, accept: bool) -> None:
        """Take the step under trial (`accept`) or drop it."""
        if accept and self.trial is not None:
            self.legs = self.trial
        self.trial = None


@dataclasses.dataclass(frozen=True)
class _Fit:
    """What every pass needs besides a chunk: the radars fitted, the kinds and their scales."""

    scene: Scene
    kinds: tuple[str, ...]
    scales: np.ndarray


def _pad(values: np.ndarray, size: int, fill=None) -> np.ndarray:
    """`values` padded to `size` with copies of its first entry (or `fill`)."""
    extra = size - values.shape[0]
    if extra <= 0:
        return values
    pad = np.repeat(
        values[:1] if fill is None else np.full((1,) + values.shape[1:], fill, values.dtype), extra, 0
    )
    return np.concatenate([values, pad])


def _prepare(source, scene: Scene, sites, n_kinds: int, leg_duration, max_gap, dtype: str):
    """A chunk's state from its source: the plots read (a callable source is read here, on the
    worker that holds the chunk), placed on the plane, cut into tracks and legs, each leg started
    by a robust line. Returns (chunk or None, what the estimate needs to know of it)."""
    given, label = _read_source(source, scene, dtype)
    m = scene.num_radars
    n_reports = 0 if given.reference is None else len(given.reference)
    if not len(given):  # a file or a window's slice without plots: nothing to add
        return None, {
            "size": 0,
            "aircraft": len(given.aircraft_ids),
            "seen": np.zeros(m, int),
            "present": np.zeros(m, int),
            "left_out": {},
            "causes": [],
            "label": label,
            "ground": given.altitude is None,
            "time": None,
            "reports": n_reports,
            "reports_matched": 0,
        }
    if sites is None and given.reference is not None and given.reference.frame != "plane":
        raise ValueError(
            f"{label + ': ' if label else ''}the reference reports are WGS-84 positions, and the scene is a "
            "plane: give the radars' sites (a geodetic scenario: sites=scenario.sites) to place them"
        )
    plots = given if sites is None else given.on_plane(sites, scene)
    track, left_out = _track_pieces(plots, max_gap)
    usable = track >= 0
    summary = {
        "size": len(given),
        "aircraft": len(given.aircraft_ids),
        "seen": np.bincount(plots.radar[usable], minlength=m),
        "present": np.bincount(plots.radar, minlength=m),
        "left_out": left_out,
        "causes": likely_causes(given, leg_duration),
        "label": label,
        "ground": given.altitude is None,
        "time": (float(np.min(given.time[usable])), float(np.max(given.time[usable])))
        if usable.any()
        else None,
        "reports": n_reports,
        "reports_matched": 0,
    }
    if not usable.any():
        return None, summary
    # Real traffic always has aircraft seen too briefly to fix a leg, identifiers flown again
    # later or shared by several aircraft, and radars that saw none of the rest: left out and
    # reported, never fatal to the other radars' estimates.
    index = np.flatnonzero(usable)
    plots, of_aircraft = _tracks_as_aircraft(plots, track, usable)
    leg = legs_of(plots, leg_duration)
    n_legs = int(leg.max()) + 1
    reference = plots.reference
    ref_leg, ref_index = (
        (np.zeros(0, int), np.zeros(0, int))
        if reference is None
        else associate(reference, given.aircraft_ids, of_aircraft, plots, leg)
    )
    summary["reports_matched"] = int(ref_index.size)
    _check_chunk_memory(scene, n_kinds, len(plots), ref_index.size, n_legs, label)
    reported = (
        None if reference is None or not ref_index.size else (reference.select(ref_index), ref_leg, ref_index)
    )
    first = np.r_[True, np.diff(np.sort(leg)) > 0]
    leg_aircraft = of_aircraft[plots.aircraft[np.argsort(leg, kind="stable")][first]]
    chunk = _start_chunk(
        plots, leg, n_legs, scene, reported, index=index, leg_aircraft=leg_aircraft, label=label
    )
    return chunk, summary


def _read_source(source, scene: Scene, dtype: str) -> tuple[Plots, str | None]:
    """A chunk's plots (a callable source read here) and its label (None for plots in memory),
    refused where they or this process do not go with the scene."""
    if np.dtype(scene.dtype).name != dtype:  # a scene pickled to a process whose JAX lacks x64
        raise ValueError(
            f"the scene is {dtype}, but this process runs JAX in {np.dtype(scene.dtype).name}: start the "
            "Dask workers with JAX_ENABLE_X64=1 in their environment (or estimate in float32)"
        )
    given = source if isinstance(source, Plots) else source()
    label = None if isinstance(source, Plots) else str(getattr(source, "path", source))
    if tuple(given.names) != tuple(scene.names):
        raise ValueError(
            f"{label + ': ' if label else ''}the plots name radars {given.names}, the scene {scene.names}"
        )
    return given, label


def _tracks_as_aircraft(plots: Plots, track, usable) -> tuple[Plots, np.ndarray]:
    """The usable plots with each track an "aircraft" of the fit (legs never join plots of two
    tracks), and each track's aircraft in `plots`."""
    ids, track = np.unique(track[usable], return_inverse=True)
    of_aircraft = np.zeros(ids.size, int)
    of_aircraft[track] = plots.aircraft[usable]
    plots = dataclasses.replace(
        plots.select(usable), aircraft=track, aircraft_ids=tuple(str(i) for i in range(ids.size))
    )
    return plots, of_aircraft


def _check_chunk_memory(scene: Scene, n_kinds: int, n: int, n_ref: int, n_legs: int, label) -> None:
    """A `ValueError` where a chunk of `n` plots, `n_ref` reports and `n_legs` legs would not fit."""
    m = scene.num_radars
    check_memory(  # per row its residual and Jacobian rows, per (leg, radar) a coupling block; temporaries
        (bucket(n) * 2 * (4 + n_kinds) + bucket(n_ref) * 2 * 4 + bucket(n_legs) * m * 4 * n_kinds)
        * np.dtype(scene.dtype).itemsize
        * 6,
        f"estimating {n_kinds * m} biases from {n:,} plots{' of ' + label if label else ''}",
        "estimate the recording in parts (a sequence of files or time slices, each a chunk: "
        "estimate_biases([...]), azacc estimate FILE FILE ...), or fewer kinds at once",
    )


def _start_chunk(
    plots: Plots, leg, n_legs: int, scene: Scene, reported, *, index, leg_aircraft, label
) -> LegChunk:
    """The chunk of `plots` on legs `leg`, each leg started by a robust line through its marks
    and reports together (reports are marks of their own), the gross plots and reports left out
    (weight 0). `reported`: (the reports, their legs, their indices in the source's reports),
    or None; `index`, `leg_aircraft`, `label`: the chunk's (`LegChunk`)."""
    if reported is not None:
        reported, ref_leg, ref_index = reported
    n = len(plots)
    counts = np.bincount(leg, minlength=n_legs)
    t_ref = np.bincount(leg, plots.time, minlength=n_legs) / counts
    tau = plots.time - t_ref[leg]
    marks = plots.marks(scene.positions, scene.height)
    floor = 3 * np.hypot(
        np.asarray(scene.sigma_range)[plots.radar], plots.range * np.asarray(scene.sigma_azimuth)[plots.radar]
    )
    ref_tau = None if reported is None else reported.time - t_ref[ref_leg]
    both = (marks, tau, leg, floor)
    if reported is not None:
        both = (
            np.concatenate([marks, reported.position]),
            np.r_[tau, ref_tau],
            np.r_[leg, ref_leg],
            np.r_[floor, 3 * reported.sigma],
        )
    with np.errstate(over="ignore", invalid="ignore"):
        lines, gross = robust_lines(
            np.nan_to_num(both[0], posinf=1e300, neginf=-1e300), *both[1:3], n_legs, both[3]
        )
    legs0 = np.concatenate([lines[:, :2], lines[:, 2:] * V_SCALE], -1)
    p = bucket(n)
    chunk = LegChunk(
        tau=_pad(tau, p),
        leg=_pad(leg, p),
        radar=_pad(plots.radar, p),
        range=_pad(plots.range, p),
        azimuth=_pad(plots.azimuth, p),
        altitude=None if plots.altitude is None else _pad(plots.altitude, p),
        weight=_pad((~gross[:n]).astype(float), p, 0.0),
        n=n,
        n_legs=n_legs,
        legs=_pad(legs0, bucket(n_legs), 0.0),
        t_ref=t_ref,
        leg_aircraft=leg_aircraft,
        index=index,
        rows=None if plots.row is None else plots.row,
        label=label,
    )
    if reported is not None:
        r = bucket(len(reported))
        chunk.n_ref, chunk.ref_index = len(reported), ref_index
        chunk.ref_tau, chunk.ref_leg = _pad(ref_tau, r, 0.0), _pad(ref_leg, r, 0)
        chunk.ref_position, chunk.ref_sigma = _pad(reported.position, r, 0.0), _pad(reported.sigma, r, 1.0)
        chunk.ref_weight = _pad((~gross[n:]).astype(float), r, 0.0)
        chunk.ref_rows = reported.row
    return chunk


def _latest(group_a, time_a, group_b, time_b) -> np.ndarray:
    """For each b, the index of the a of its group with the latest time ≤ its own, or −1."""
    n_a = len(group_a)
    group = np.r_[group_a, group_b]
    order = np.lexsort((np.r_[np.zeros(n_a), np.ones(len(group_b))], np.r_[time_a, time_b], group))
    position = np.arange(order.size)
    last = np.maximum.accumulate(np.where(order < n_a, position, -1))
    found = np.full(len(group_b), -1)
    at_b = order >= n_a
    a = np.where(last[at_b] >= 0, order[np.maximum(last[at_b], 0)], -1)
    same = (a >= 0) & (group[np.maximum(a, 0)] == group[order[at_b]])
    found[order[at_b] - n_a] = np.where(same, a, -1)
    return found


def associate(reports, aircraft_ids, track_aircraft, plots: Plots, leg) -> tuple[np.ndarray, np.ndarray]:
    """The reports that fall on a radar track: (the leg of each, their indices in `reports`).

    A report goes with the track of its aircraft (the same identifier: `aircraft_ids` are the
    plots' own, `track_aircraft` (T,) each track's aircraft among them; `plots.aircraft` holds
    the tracks) whose plots span its instant, and with the leg of that track flying then (the
    last leg started by then). Reports of aircraft no radar tracked, or outside every track's
    span, are left out: a leg seen by reports alone says nothing of the biases."""
    number = {name: k for k, name in enumerate(aircraft_ids)}
    of_report = np.array([number.get(name, -1) for name in reports.aircraft_ids], int)
    aircraft = of_report[reports.aircraft] if len(reports) else np.zeros(0, int)
    n_tracks = track_aircraft.size
    first = np.full(n_tracks, np.inf)
    last = np.full(n_tracks, -np.inf)
    np.minimum.at(first, plots.aircraft, plots.time)
    np.maximum.at(last, plots.aircraft, plots.time)
    track = _latest(track_aircraft, first, aircraft, reports.time)
    on = (aircraft >= 0) & (track >= 0)
    on[on] &= reports.time[on] <= last[track[on]]
    n_legs = int(leg.max()) + 1
    leg_first = np.full(n_legs, np.inf)
    np.minimum.at(leg_first, leg, plots.time)
    leg_track = np.zeros(n_legs, int)
    leg_track[leg] = plots.aircraft
    index = np.flatnonzero(on)
    return _latest(leg_track, leg_first, track[index], reports.time[index]), index


def _restrict(chunk: LegChunk | None, remap: np.ndarray):
    """The chunk with its radars renumbered among the radars fitted."""
    if chunk is not None:
        chunk.radar = remap[chunk.radar]
    return chunk, None


def _reduce_pass(chunk: LegChunk | None, fit: _Fit, accept: bool, b, mu):
    if chunk is None:
        return None, None
    chunk.commit(accept)
    ainv_g, ainv_b, *sums = _reduce_kernel(
        jnp.asarray(chunk.legs, fit.scene.dtype), jnp.asarray(b), jnp.asarray(mu, b.dtype), chunk.problem(fit),
        chunk.legs.shape[0],
    )  # fmt: skip
    chunk.ainv_g, chunk.ainv_b = np.asarray(ainv_g), np.asarray(ainv_b)
    return chunk, [np.asarray(s) for s in sums]


def _trial_pass(chunk: LegChunk | None, fit: _Fit, b_trial, db):
    if chunk is None:
        return None, None
    trial, *sums = _trial_kernel(
        jnp.asarray(chunk.legs, fit.scene.dtype), jnp.asarray(chunk.ainv_g), jnp.asarray(chunk.ainv_b),
        jnp.asarray(db), jnp.asarray(b_trial), chunk.problem(fit),
    )  # fmt: skip
    chunk.trial, chunk.ainv_g, chunk.ainv_b = np.asarray(trial), None, None
    return chunk, [float(s) for s in sums]


def _chi2(chunk: LegChunk, fit: _Fit, b) -> tuple:
    """Every plot's normalised residuals (n, 2) and χ² (inf where not finite); the same of the
    reports (n_ref, 2), (n_ref,) — None without reports."""
    plots, reports = _residual_kernel(
        jnp.asarray(chunk.legs, fit.scene.dtype), jnp.asarray(b), chunk.problem(fit, every=True)
    )

    def squared(res):
        with np.errstate(over="ignore"):
            chi2 = np.sum(res.astype(np.float64) ** 2, -1)
        return res, np.where(np.isfinite(chi2), chi2, np.inf)

    res, chi2 = squared(np.asarray(plots)[: chunk.n])
    if reports is None:
        return res, chi2, None, None
    return res, chi2, *squared(np.asarray(reports)[: chunk.n_ref])


def _gate_pass(chunk: LegChunk | None, fit: _Fit, accept: bool, b, gate: float, adopt: bool):
    """χ² gating, of the plots and of the reports (each leg keeping at least half of each):
    whether the gate would change the rows in use, and the new sets adopted where `adopt` (the
    fit goes on)."""
    if chunk is None:
        return None, False
    chunk.commit(accept)
    _, chi2, _, chi2_ref = _chi2(chunk, fit, b)
    changed = False
    for weights, leg, n, values in (
        (chunk.weight, chunk.leg, chunk.n, chi2),
        (chunk.ref_weight, chunk.ref_leg, chunk.n_ref, chi2_ref),
    ):
        if values is None:
            continue
        weight = _gate(values, leg[:n], chunk.n_legs, gate).astype(float)
        changed |= not np.array_equal(weight, weights[:n])
        if adopt:
            weights[:n] = weight
    return chunk, changed


def _final_pass(chunk: LegChunk | None, fit: _Fit, accept: bool, b, per_plot: bool):
    """What the estimate reports of the chunk at the solution."""
    if chunk is None:
        return None, None
    chunk.commit(accept)
    dtype = fit.scene.dtype
    _, _, c, t, *_ = _reduce_kernel(
        jnp.asarray(chunk.legs, dtype),
        jnp.asarray(b),
        jnp.asarray(0, dtype),
        chunk.problem(fit),
        chunk.legs.shape[0],
    )
    res, chi2, res_ref, chi2_ref = _chi2(chunk, fit, b)
    used = chunk.weight[: chunk.n] > 0
    radar = chunk.radar[: chunk.n]
    m = fit.scene.num_radars
    res_used = np.where(used[:, None], res, 0.0)
    rows, ref_rows = chunk.row_labels()
    reference, worst_of = None, (np.where(used, chi2, -np.inf), rows)
    if res_ref is not None:
        ref_used = chunk.ref_weight[: chunk.n_ref] > 0
        reference = {
            "used": int(ref_used.sum()),
            "squares": np.sum(np.where(ref_used[:, None], res_ref, 0.0) ** 2, 0),
            "outliers": chunk.ref_index[~ref_used],
        }
        worst_of = (np.r_[worst_of[0], np.where(ref_used, chi2_ref, -np.inf)], np.r_[rows, ref_rows])
    worst = np.argsort(-worst_of[0])[:5]
    every = chunk.problem(fit, every=True)
    legs, _ = unpack((jnp.asarray(chunk.legs, dtype), jnp.asarray(b)), every)
    return chunk, {
        "c": np.asarray(c, np.float64),
        "t": np.asarray(t, np.float64),
        "used": np.bincount(radar[used], minlength=m),
        "squares": np.stack([np.bincount(radar, res_used[:, j] ** 2, minlength=m) for j in range(2)]),
        "chi2": float(np.sum(res_used**2))
        + (0.0 if reference is None else float(np.sum(reference["squares"]))),
        "n_used": int(used.sum()) + (0 if reference is None else reference["used"]),
        "plots_used": int(used.sum()),
        "n_legs": chunk.n_legs,
        "outliers": chunk.index[~used],
        "outlier_rows": rows[~used],
        "worst": (
            np.r_[chi2, chi2_ref if chi2_ref is not None else []][worst],
            worst_of[1][worst],
            chunk.label,
        ),
        "legs": np.asarray(legs)[: chunk.n_legs],
        "t_ref": chunk.t_ref,
        "leg_aircraft": chunk.leg_aircraft,
        "plot_leg": chunk.leg[: chunk.n] if per_plot else None,
        "residuals": res if per_plot else None,
        "index": chunk.index if per_plot else None,
        "reference": reference,
    }


def _sums(parts) -> list:
    """The chunks' results added up, entry by entry (in float64)."""
    parts = [p for p in parts if p is not None]
    return [sum(np.asarray(p[j], np.float64) for p in parts) for j in range(len(parts[0]))]


def _estimate(chunks, summaries, scene, kinds, leg_duration, gate_probability, max_rounds, max_steps,
              progress, max_chi2_per_dof) -> BiasEstimate:  # fmt: skip
    """`estimate_biases` once every chunk is prepared: which radars can be fitted, the fit, and
    the estimate assembled from the chunks' reports."""
    sizes = np.array([s["size"] for s in summaries])
    offsets = np.r_[0, np.cumsum(sizes)[:-1]]
    seen = sum(s["seen"] for s in summaries) > 0
    present = sum(s["present"] for s in summaries) > 0
    skipped = _merge_left_out([s["left_out"] for s in summaries], offsets)
    causes = list(dict.fromkeys(c for s in summaries for c in s["causes"]))
    unestimated = {
        scene.names[k]: "no plots" if not present[k] else "no plots of an aircraft with a leg"
        for k in np.flatnonzero(~seen)
    }
    referenced = any(s["reports"] for s in summaries)
    if seen.sum() < (1 if referenced else 2):  # beside reference reports, one radar suffices
        detail = "; ".join(f"{n}: {why}" for n, why in unestimated.items())
        left = "".join(f"; left out: {why} ({index.size:,} plots)" for why, index in skipped.items())
        cause = "".join(f"; {c}" for c in causes)
        if seen.sum() == 1:  # one radar, no reference: nothing ties its biases down
            (alone,) = [n for n, s in zip(scene.names, seen) if s]
            raise ValueError(
                f"radar {alone!r} alone cannot tell its biases from its tracks: it needs a second radar "
                f"that sees the same aircraft, or reference reports (ADS-B, CAT021){left}{cause}"
            )
        need = "one radar" if referenced else "two radars (or one beside reference reports)"
        raise ValueError(f"the biases need plots from at least {need}, and {detail}{left}{cause}")
    if not seen.all():
        scene = scene.radars(np.flatnonzero(seen))
        chunks.map(_restrict, np.cumsum(seen) - 1)
    fit = _Fit(scene, kinds, bias_scales(kinds, scene.num_radars))
    try:
        b, ok, steps, rounds, accept = _fit(chunks, fit, gate_probability, max_rounds, max_steps, progress)
        per_plot = len(summaries) == 1
        finals = chunks.map(_final_pass, fit, accept, b, per_plot)
        result = _assemble(finals, summaries, offsets, fit, b, ok, steps, rounds, per_plot)
    except ValueError as e:
        if not causes:
            raise
        raise ValueError(f"{e}; the plots themselves look wrong: {'; '.join(causes)}") from None
    if result.dof > 0 and result.chi2 / result.dof > max_chi2_per_dof:
        cause = causes or [
            "turning aircraft (cut them into legs), σ's far below the radars', or the wrong scenario"
        ]
        raise ValueError(
            f"the fit is rejected: χ²/dof = {result.chi2 / result.dof:,.4g}, beyond {max_chi2_per_dof:g} (the σ's "
            f"allow 1 ± {3.29 * math.sqrt(2 / result.dof):.2g}): the plots are not straight legs with these "
            f"σ's — {'; '.join(cause)} (accept it anyway: max_chi2_per_dof=math.inf, "
            "or azacc estimate --accept-bad-fit)"
        )
    return dataclasses.replace(result, skipped=skipped, unestimated=unestimated)


def _information(chunks, fit: _Fit, accept: bool, b):
    """The reduced bias information and the bias block's diagonal (solver units), over the chunks."""
    c, t, *_ = _sums(chunks.map(_reduce_pass, fit, accept, b, 0.0))
    return c - t, np.diag(c)


def _fit(chunks, fit: _Fit, gate_probability, max_rounds, max_steps, progress):
    """Identifiability, then Levenberg–Marquardt and χ² gating in rounds until the plots in use no
    longer change: (biases in solver units, converged, steps, rounds, the last step's acceptance)."""
    dtype = np.dtype(fit.scene.dtype)
    b = np.zeros(len(fit.scales), dtype)
    info, scale = _information(chunks, fit, False, b)
    reasons = _bias_reasons(info.astype(dtype), scale, fit.kinds, fit.scene.names)
    if reasons:
        raise ValueError("the biases cannot be estimated from these plots: " + "; ".join(reasons))
    gate = -2 * math.log(gate_probability)
    accept = False
    for rounds in range(1, max_rounds + 1):
        b, ok, steps, accept = _solve(chunks, fit, b, accept, max_steps, progress, f"round {rounds}")
        last = rounds == max_rounds
        changed = any(chunks.map(_gate_pass, fit, accept, b, gate, not last))
        accept = False
        # Stop when the rejected set is stable, or out of rounds: the set in use is the set fitted.
        if not changed or last:
            break
    return b, ok, steps, rounds, accept


def _solve(chunks, fit: _Fit, b, accept, max_steps, progress, label):
    """Levenberg–Marquardt until the step no longer moves the biases: (b, converged, steps, the
    last step's acceptance). Each step is two passes: the legs eliminated (the bias system's sums),
    then the trial's cost; the chunks take or drop the trial at the next pass.

    Converged: a step smaller than `STEP_TOLERANCE` of every bias's standard deviation (10⁴ ε in
    float32), so that chunkings of one recording, whose sums differ only in rounding, end within
    1e-9 σ of each other — a test on the cost alone cannot tell steps below √(rounding) σ apart."""
    dtype = b.dtype
    mu = 1e-3
    tiny = 1e3 * float(np.finfo(dtype).eps)
    tolerance = max(STEP_TOLERANCE, 1e4 * float(np.finfo(dtype).eps))
    for step in range(1, max_steps + 1):
        c, t, gb, u, before = _sums(chunks.map(_reduce_pass, fit, accept, b, mu))
        db, sigmas = _bias_step(*(jnp.asarray(x, dtype) for x in (c, t, gb, u)), jnp.asarray(mu, dtype))
        db, sigmas = np.asarray(db), float(sigmas)
        trial_cost, dl2, trial2, old2 = _sums(chunks.map(_trial_pass, fit, b + db, db))
        # A step whose effect on the cost (≈ its size² in σ's) is below the cost's rounding is
        # taken unless it raises the cost beyond that rounding: the cost cannot judge it.
        rounding = 1e3 * float(np.finfo(dtype).eps) * abs(float(before))
        accept = bool(
            np.isfinite(trial_cost)
            and (trial_cost <= before or (sigmas**2 <= rounding and trial_cost <= before + rounding))
        )
        if accept:
            b = (b + db).astype(dtype)
        mu = mu / 3 if accept else mu * 4
        cost = float(trial_cost if accept else before)
        size = math.sqrt(dl2 + float(np.sum(db.astype(np.float64) ** 2))) / (
            1 + math.sqrt((trial2 if accept else old2) + float(np.sum(b.astype(np.float64) ** 2)))
        )
        if progress is not None:
            progress(label, step, cost)
        if not math.isfinite(cost):
            return b, False, step, accept
        # A step below the tolerance is converged whether taken or not (a rejected one only
        # differs by rounding); otherwise a rejected step raises the damping and tries again.
        if sigmas < tolerance or size < tiny:
            return b, True, step, accept
        if mu > 1e16:
            return b, accept, step, accept
    return b, False, max_steps, accept


def _assemble(finals, summaries, offsets, fit: _Fit, b, ok, steps, rounds, per_plot) -> BiasEstimate:
    """The estimate from the chunks' reports at the solution."""
    aircraft_offsets = np.r_[0, np.cumsum([s["aircraft"] for s in summaries])[:-1]]
    reports = [
        (f, o, a, s) for f, o, a, s in zip(finals, offsets, aircraft_offsets, summaries) if f is not None
    ]
    c = sum(f["c"] for f, *_ in reports)
    t = sum(f["t"] for f, *_ in reports)
    info, scale = c - t, np.diag(c)
    kinds, names = fit.kinds, fit.scene.names
    if not (np.all(np.isfinite(info)) and np.all(np.isfinite(b))):
        worst = sorted(
            ((v, row, f["worst"][2]) for f, *_ in reports for v, row in zip(*f["worst"][:2])),
            key=lambda w: -w[0],
        )[:5]
        rows = ", ".join(f"{row}{' of ' + label if label else ''}" for _, row, label in worst)
        raise ValueError(
            f"the fit diverged; the plots that fit worst are rows {rows} — check them, the scenario's "
            "radar sites and the plots' units"
        )
    reasons = _bias_reasons(info.astype(np.dtype(fit.scene.dtype)), scale, kinds, names)
    if reasons:
        raise ValueError("the biases cannot be estimated from these plots: " + "; ".join(reasons))
    d = 1 / np.sqrt(scale)
    cov = d[:, None] * np.linalg.inv(info * d[:, None] * d[None, :]) * d[None, :]
    scales = np.asarray(fit.scales, np.float64)
    bias_cov = cov * np.outer(scales, scales)
    estimate = np.asarray(b, np.float64) * scales
    # What each chunk's plots add to every bias, after its legs are eliminated: its share of the
    # variance (0 for a chunk whose every leg one radar alone saw: those plots fit their legs only).
    zero = np.zeros_like(info)
    shares = variance_shares(cov, [zero if f is None else f["c"] - f["t"] for f in finals])
    n_k = sum(f["used"] for f, *_ in reports)
    squares = sum(f["squares"] for f, *_ in reports)
    rms = np.sqrt(squares / np.maximum(n_k, 1))
    chi2 = float(sum(f["chi2"] for f, *_ in reports))
    n_legs = sum(f["n_legs"] for f, *_ in reports)
    dof = int(2 * sum(f["n_used"] for f, *_ in reports) - 4 * n_legs - len(estimate))
    leg_aircraft = np.concatenate([f["leg_aircraft"] + a for f, _, a, _ in reports])
    plot_leg = residuals = None
    if per_plot:
        ((f, _, _, s),) = reports
        plot_leg = np.full(s["size"], -1)
        plot_leg[f["index"]] = f["plot_leg"]
        residuals = np.zeros((s["size"], 2), f["residuals"].dtype)
        residuals[f["index"]] = f["residuals"]
    ground = any(s["ground"] for s in summaries)
    reference = _reference_fit(finals, summaries) if any(s["reports"] for s in summaries) else None
    return BiasEstimate(
        names=names,
        biases=estimate,
        covariance=bias_cov,
        std=np.sqrt(np.diag(bias_cov)),
        legs=np.concatenate([f["legs"] for f, *_ in reports]),
        leg_t_ref=np.concatenate([f["t_ref"] for f, *_ in reports]),
        leg_aircraft=leg_aircraft,
        plot_leg=plot_leg,
        residuals=residuals,
        outliers=np.concatenate([f["outliers"] + o for f, o, *_ in reports]),
        rms_range=rms[0],
        rms_azimuth=rms[1],
        plots_used=n_k,
        chi2=chi2,
        dof=dof,
        converged=bool(ok),
        steps=int(steps),
        rounds=rounds,
        kinds=kinds,
        reference=reference,
        warnings=_fit_warnings(chi2, dof, ground),
        span=(min(s["time"][0] for *_, s in reports), max(s["time"][1] for *_, s in reports)),
        chunks=tuple(
            ChunkReport(
                s["label"],
                s["size"],
                0 if f is None else f["plots_used"],
                np.zeros(0, int) if f is None else f["outlier_rows"],
                share.reshape(len(kinds), -1),
                np.zeros(len(names), int) if f is None else f["used"],
            )
            for f, s, share in zip(finals, summaries, shares)
        ),
    )


def _reference_fit(finals, summaries) -> ReferenceFit:
    """What the reference reports did, over the chunks' final reports."""
    report_offsets = np.r_[0, np.cumsum([s["reports"] for s in summaries])[:-1]]
    fitted = [(f["reference"], o) for f, o in zip(finals, report_offsets) if f is not None and f["reference"]]
    used = sum(r["used"] for r, _ in fitted)
    squares = sum((r["squares"] for r, _ in fitted), np.zeros(2))
    return ReferenceFit(
        reports=int(sum(s["reports"] for s in summaries)),
        used=int(used),
        unmatched=int(sum(s["reports"] - s["reports_matched"] for s in summaries)),
        outliers=np.concatenate([np.zeros(0, int)] + [r["outliers"] + o for r, o in fitted]),
        rms=np.sqrt(squares / max(used, 1)),
    )


def _merge_left_out(parts, offsets) -> dict[str, np.ndarray]:
    """The chunks' plots left out before the fit, {reason: indices over the chunks in order}."""
    merged: dict[str, list] = {}
    for part, offset in zip(parts, offsets):
        for why, (tracks, index) in part.items():
            entry = merged.setdefault(why, [0, []])
            entry[0] += tracks
            entry[1].append(index + offset)
    return {f"{tracks} {why}": np.concatenate(index) for why, (tracks, index) in merged.items()}


def track_pieces(plots: Plots, max_gap: float = MAX_GAP_S) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Each plot's track, or −1 for the plots left out, and {reason: their indices}.

    An aircraft's plots form one track while no more than `max_gap` s pass between successive
    plots of it (any radar's); a longer gap starts a new track: the identifier flown again later,
    or a time stamp far from the others (a gross one ends alone). Left out: tracks of fewer than
    `MIN_LEG_PLOTS` plots, and tracks that one radar sees twice in one scan (two plots closer
    than half that radar's typical interval between successive plots of a track): several
    aircraft under one identifier, such as Mode 3/A 7000 without a Mode S address.
    """
    if not (math.isfinite(max_gap) and max_gap > 0):
        raise ValueError(f"max_gap must be a positive number of seconds, got {max_gap:g}")
    track, left_out = _track_pieces(plots, max_gap)
    return track, {f"{tracks} {why}": index for why, (tracks, index) in left_out.items()}


def _track_pieces(plots: Plots, max_gap: float):
    """`track_pieces` with the reasons unformatted: {why: (tracks, plot indices)}."""
    n = len(plots)
    order = np.lexsort((plots.time, plots.aircraft))
    a, t = plots.aircraft[order], plots.time[order]
    with np.errstate(invalid="ignore", over="ignore"):
        joined = (a[1:] == a[:-1]) & (np.diff(t) <= max_gap)
    track = np.empty(n, int)
    track[order] = np.cumsum(np.r_[True, ~joined]) - 1
    reasons = {}
    few = np.bincount(track, minlength=n)[track] < MIN_LEG_PLOTS
    # Successive plots of one track by one radar: a scan apart, or more where it missed some.
    order = np.lexsort((plots.time, plots.radar, track))
    p, k = track[order], plots.radar[order]
    with np.errstate(invalid="ignore", over="ignore"):
        dt = np.diff(plots.time[order])
    pair = (p[1:] == p[:-1]) & (k[1:] == k[:-1]) & ~few[order][1:] & np.isfinite(dt)
    interval = np.full(len(plots.names), np.nan)
    for radar in np.unique(k[1:][pair]):
        interval[radar] = np.median(dt[pair & (k[1:] == radar)])
    with np.errstate(invalid="ignore"):
        twice = pair & (dt < 0.5 * interval[k[1:]])
    shared = np.isin(track, np.unique(p[1:][twice]))
    for left_out, why in (
        (few, f"aircraft tracks with fewer than {MIN_LEG_PLOTS} plots (too few for a leg)"),
        (
            shared & ~few,
            "tracks seen twice in one scan by one radar (an identifier shared by several aircraft, "
            "e.g. Mode 3/A 7000 without a Mode S address)",
        ),
    ):
        if left_out.any():
            reasons[why] = (np.unique(track[left_out]).size, np.flatnonzero(left_out))
    track[few | shared] = -1
    return track, reasons


def likely_causes(plots: Plots, leg_duration: float | None) -> list[str]:
    """What most likely makes plots misfit straight legs, read from the plots themselves: the
    telltales of a file written wrong (no aircraft column, radians, constant or concatenated
    times, identifiers reused), each in words; empty when none shows."""
    causes = []
    t = plots.time
    span = float(np.max(t) - np.min(t)) if len(plots) else 0.0
    per_aircraft = np.bincount(plots.aircraft, minlength=len(plots.aircraft_ids))
    if np.count_nonzero(per_aircraft) == 1 and len(plots) > 100:
        causes.append(
            "one aircraft holds every plot: the file has no aircraft column, so every track is fitted as one "
            "line (associate the plots into tracks, or give an aircraft column)"
        )
    if np.max(plots.azimuth, initial=0.0) < math.radians(2 * math.pi) + 1e-9:
        causes.append("every azimuth is below 6.3°: azimuths written in radians where degrees are expected")
    if span == 0:
        causes.append("every plot has one time stamp: the times are missing or constant")
    elif span > 86400:
        causes.append(f"the plots span {span / 86400:.3g} days: recordings of several days concatenated?")
    if leg_duration is None and span > 0:
        first = np.full(per_aircraft.size, np.inf)
        last = np.full(per_aircraft.size, -np.inf)
        np.minimum.at(first, plots.aircraft, t)
        np.maximum.at(last, plots.aircraft, t)
        longest = float(np.max(last - first))
        if longest > 3600:
            causes.append(
                f"an aircraft is seen for {longest / 3600:.3g} h as one straight leg: turns, or an identifier "
                "used again later (cut the tracks into legs with leg_duration / --leg-duration)"
            )
    return causes


def _fit_warnings(chi2: float, dof: int, ground_ranges: bool) -> tuple[str, ...]:
    """What χ²/dof beyond its 99.9 % range (normal approximation, ±3.29 √(2 dof)) suggests."""
    if dof < 1:
        return ()
    half = 3.29 * math.sqrt(2 * dof)
    if dof - half <= chi2 <= dof + half:
        return ()
    causes = (
        "bias kinds in the plots that are not estimated (--biases), σ's in the scenario that are not the "
        "radars', or turning aircraft (cut them into legs)"
    )
    if ground_ranges:
        causes = "slant ranges read as ground ranges (give the altitude), " + causes
    return (
        f"χ²/dof = {chi2 / dof:.3f} lies outside {1 - half / dof:.3f}–{1 + half / dof:.3f}, the range "
        f"the σ's allow for {dof:,} degrees of freedom: the model does not fit these plots — {causes}",
    )
