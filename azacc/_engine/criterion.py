"""The criterion: which accuracy is read from the covariance of the bias estimates (`Criterion`,
with the one parser of its text form shared by the library, the scenario files and the command
line), its name in words, and its one evaluation from a kind's per-radar variances
(`Criterion.evaluate`).

A new criterion is this module and its tests: a name in `CRITERIA` (the parser reads it), its
reduction in `Criterion.evaluate`, its words in `criterion_label`. Every consumer — `J` and the
design questions (`criteria.criterion_at`), the maps' tiles, the campaign's pooled covariance —
reads the per-radar variances its solver produces and calls `evaluate`; only J and J_view on the
closed form (8) are fused into that solver's kernel (`trace_flat`, with its own adjoint).
"""

import dataclasses

import jax
import jax.numpy as jnp
from jax.scipy.special import logsumexp

from .biases import KINDS
from .requests import Registration

CRITERIA = ("J", "J_view", "J_k", "worst")
# Exponent of the smooth worst case (a weighted power mean). It lies between w̃*^(1/p) times the
# true maximum and the maximum, w̃* the normalised weight of the worst point (or of all points
# within a whisker of it): 0.93 at w̃* = 1 % for p = 64.
DEFAULT_P = 64.0
CRITERION_GRAMMAR = "J[:KIND], J_view[:KIND], J_k[:KIND]=RADAR, worst[:KIND] or a kind's name"


@dataclasses.dataclass(frozen=True)
class Criterion:
    """Which accuracy is read from the covariance of the bias estimates.

    - `of`: "J" (√ of the trace of the kind's block over all radars: +inf where any radar does
      not see), "J_view" (the same over the radars in view of each point), "J_k" (one radar's
      standard deviation), or "worst" (the largest radar's; a smooth power mean where an
      optimiser needs gradients).
    - `kind`: the bias kind it measures; None for the first kind estimated.
    - `radar`: for "J_k", the radar's name or index.

    `Criterion.parse(text)` reads the one text form shared by the library, scenario files and the
    command line: `J`, `J:range`, `J_view`, `J_k=NAME`, `J_k:gain=NAME`, `worst`, `worst:time`, or a
    kind's name alone (J of that kind).
    """

    of: str = "J"
    kind: str | None = None
    radar: str | int | None = None

    def __post_init__(self):
        if self.of not in CRITERIA:
            raise ValueError(f"criterion must be one of {', '.join(CRITERIA)}; got {self.of!r}")
        if (self.of == "J_k") != (self.radar is not None):
            raise ValueError("criterion J_k names one radar (J_k=NAME), and only J_k names a radar")
        if self.kind is not None and self.kind not in KINDS:
            raise ValueError(f"criterion: unknown bias kind {self.kind!r}; allowed: {', '.join(KINDS)}")

    @classmethod
    def parse(cls, text) -> "Criterion":
        """The criterion of a text (see the class), a `Criterion` (returned as is) or None (J)."""
        if text is None:
            return cls()
        if isinstance(text, Criterion):
            return text
        if not isinstance(text, str):
            raise ValueError(f"criterion must be {CRITERION_GRAMMAR}; got {text!r}")
        head, eq, radar = text.strip().partition("=")
        of, colon, kind = head.partition(":")
        if of in KINDS and not colon and not eq:
            return cls("J", of)
        if of not in CRITERIA or (colon and not kind) or (of == "J_k") != bool(eq) or (eq and not radar):
            raise ValueError(f"criterion must be {CRITERION_GRAMMAR}; got {text!r}")
        return cls(of, kind or None, radar or None)

    @property
    def in_view(self) -> bool:
        return self.of == "J_view"

    @property
    def worst(self) -> bool:
        return self.of == "worst"

    def kind_in(self, registration: Registration) -> str:
        """The kind measured, checked to be among those `registration` estimates."""
        return registration.kinds[registration.index(self.kind)]

    def radar_index(self, scene) -> int | None:
        """The index of the J_k radar in `scene` (None for the others), or a `ValueError`."""
        return None if self.radar is None else scene.index(self.radar)

    @classmethod
    def over_radars(cls, in_view: bool = False, kind: str | None = None) -> "Criterion":
        """J of `kind` over all radars, or over the radars in view (`in_view`)."""
        return cls("J_view" if in_view else "J", kind)

    def evaluate(self, variances, weights=None, *, radar=None, smooth: bool = False, p: float = DEFAULT_P):
        """The criterion from the variances (..., M) of its kind, one per radar (+inf where a
        radar's bias is not estimated), in the kind's library unit; shape (...):

        - "J": √(Σ_k P_kk) over all radars, +inf where any is +inf;
        - "J_view": √(Σ_k w_k P_kk) over the radars with a finite variance (those in view;
          `weights` w_k = v_k², the visibility squared, as the closed form weighs them; default
          1), +inf where none has;
        - "J_k": √P_kk of the radar of index `radar` (`radar_index`; a traced integer too, so
          that one compiled program serves every radar; default the criterion's own radar where
          it is an index);
        - "worst": the largest √P_kk; with `smooth`, the power mean of order `p` of the √P_kk
          (`power_mean`), which an optimiser can differentiate.
        """
        if radar is not None and self.of != "J_k":
            raise ValueError(f"criterion {self} is not one radar's: it takes no radar index")
        if self.of == "J":
            return jnp.sqrt(total_variance(variances))
        if self.of == "J_view":
            return jnp.sqrt(kind_trace(variances, weights))
        if self.of == "J_k":
            radar = self.radar if radar is None else radar
            if isinstance(radar, str):
                raise ValueError(
                    f"criterion {self} names its radar: give its index (Criterion.radar_index(scene))"
                )
            m = jnp.shape(variances)[-1]
            if not isinstance(radar, jax.core.Tracer) and not -m <= int(radar) < m:
                raise ValueError(f"criterion {self}: radar index {int(radar)} out of range for {m} radars")
            return jnp.sqrt(jnp.take(variances, radar, axis=-1))
        sigmas = jnp.sqrt(variances)
        return power_mean(sigmas, p=p) if smooth else jnp.max(sigmas, -1)

    def __str__(self) -> str:
        text = self.of + (f":{self.kind}" if self.kind is not None else "")
        return text + (f"={self.radar}" if self.radar is not None else "")


def criterion_of(criterion=None, radar=None, in_view: bool = False) -> Criterion:
    """The `Criterion` of a call: `criterion` (a Criterion or its text), with the older keyword
    arguments `radar=` (J_k of that radar, of the criterion's kind) and `in_view=` (J over the
    radars in view)."""
    crit = Criterion.parse(criterion)
    if radar is not None:
        if crit.of != "J" or in_view:
            what = "names its radar" if crit.of == "J_k" else "is over several radars"
            raise ValueError(f"criterion {crit} {what}: do not also name radar={radar!r}")
        return Criterion("J_k", crit.kind, radar)
    if in_view:
        if crit.of not in ("J", "J_view"):
            raise ValueError(f"in_view=True asks for J over the radars in view, not {crit}")
        return Criterion("J_view", crit.kind)
    return crit


def criterion_label(radar: str | None, kind: str = "azimuth", in_view: bool = False) -> str:
    """A criterion's name for titles, colour bars and summaries: "J", "J_view" (J over the radars
    in view), "J_k (radar NAME)"; the kind named unless azimuth ("J (range)")."""
    if radar is not None:
        return f"J_k (radar {radar})" if kind == "azimuth" else f"J_k (radar {radar}, {kind})"
    name = "J_view" if in_view else "J"
    return name if kind == "azimuth" else f"{name} ({kind})"


def total_variance(variances):
    """Σ_k P_kk over all M radars (N, M) → (N,): +inf where any is +inf (no NaN gradients)."""
    finite = jnp.isfinite(variances)
    total = jnp.sum(jnp.where(finite, variances, 0), -1)
    return jnp.where(jnp.all(finite, -1), total, jnp.inf)


def kind_trace(variances, weights=None):
    """J² of one kind from its variances (N, M): Σ_k w_k P_kk over the radars with a finite variance
    (those that see the point; w_k = v_k², the visibility squared, as the closed form weighs them);
    +inf where none has."""
    finite = jnp.isfinite(variances)
    weights = jnp.ones_like(variances) if weights is None else weights
    total = jnp.sum(jnp.where(finite, weights * jnp.where(finite, variances, 0), 0), -1)
    return jnp.where(jnp.any(finite, -1), total, jnp.inf)


def power_mean(values, weights=None, *, p: float = DEFAULT_P):
    """(Σ w̃ v^p)^(1/p) over the last axis, w̃ = w / Σ w (default uniform): the smooth worst case
    of `values` ≥ 0, differentiable everywhere; between w̃*^(1/p) times the maximum and the
    maximum (see `DEFAULT_P`). In the log domain (no overflow for any p); an infinite value makes
    it infinite, and the double `where` keeps the gradient finite."""
    w = (
        jnp.ones_like(values)
        if weights is None
        else jnp.broadcast_to(jnp.asarray(weights, values.dtype), values.shape)
    )
    w = w / jnp.sum(w, -1, keepdims=True)
    used = w > 0
    infinite = jnp.any(used & ~jnp.isfinite(values), -1)
    safe = jnp.where(used & jnp.isfinite(values), values, 1)
    logs = jnp.where(used, p * jnp.log(safe), -jnp.inf)
    return jnp.where(infinite, jnp.inf, jnp.exp(logsumexp(logs, axis=-1, b=w) / p))
