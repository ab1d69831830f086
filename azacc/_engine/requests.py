"""The question asked of the accuracy model, as types: what is estimated (`Registration`), when
the radars measure (the schedule: `Balanced`, `Scans`, `Instants`), and the one place that
chooses the solver for a question (`select_solver`). Where the radars see is the fourth part of
the question, `Coverage` (in `coverage`, beside visibility, which it parameterises); which
accuracy is read from the answer is the fifth, `Criterion` (in `criterion`, beside its evaluation).

Every public function that computes accuracy takes these objects (the older keyword arguments
`biases=`, `velocity=`, `reference=` build a `Registration` through `registration_of`;
`altitude=`, `transition=` a `Coverage` through `coverage_of`; `scans=` a schedule through
`schedule_of`). A combination the model cannot answer is refused here, where the request is
built.
"""

import enum
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .biases import bias_kinds, kind_index, needing_velocity
from .sensors import Reference, Scans


class VelocityNeeded(ValueError):
    """A registration of a kind that only a moving target shows (`kind`, "time") was asked
    without the aircraft's velocity. Its message is the library's; a command line words it for
    its own options."""

    def __init__(self, kind: str):
        self.kind = kind
        super().__init__(
            f'bias kind "{kind}" needs the aircraft\'s velocity: pass velocity=(vx, vy) km/s (one for '
            'all zones, or one per zone), or velocity="track" for flown tracks'
        )


class Registration(eqx.Module):
    """What a registration estimates: the bias kinds (together), the aircraft's velocity (needed
    by "time"), and a reference sensor (ADS-B) that sees the same aircraft.

    **Arguments:**

    - `biases`: the kinds estimated together, names among "azimuth", "range", "gain", "time" (a
      sequence, or one comma-separated string); default azimuth alone.
    - `velocity`: the aircraft's velocity (vx, vy) km/s: (2,) for every zone, or broadcastable to
      the zones; required with "time" (a time offset moves a plot along the track), unused
      otherwise. `velocity="track"`: each flown track's own (legs, flights, traffic, where the
      velocity is the leg's); a zone's question then refuses "time".
    - `reference`: a `Reference` sensor, or None.

    Checked when built: an unknown or repeated kind, "time" without a velocity, a velocity of the
    wrong shape or not finite, and a reference that is not a `Reference` are a `ValueError`.

    It is a JAX pytree (an equinox module): the kinds are static, the velocity and the
    reference's numbers are leaves, so gradients flow into them.
    """

    kinds: tuple[str, ...] = eqx.field(static=True)
    velocity: jax.Array | None
    reference: Reference | None
    along_track: bool = eqx.field(static=True)

    def __init__(self, biases=("azimuth",), *, velocity=None, reference=None):
        kinds = bias_kinds(biases)
        self.along_track = isinstance(velocity, str)
        if self.along_track:
            if velocity != "track":
                raise ValueError(
                    f'velocity must be (vx, vy) km/s, or "track" (each flown track\'s own), got {velocity!r}'
                )
            velocity = None
        elif velocity is None and needing_velocity(kinds):
            raise VelocityNeeded(needing_velocity(kinds)[0])
        if velocity is not None:
            if not isinstance(velocity, jax.core.Tracer):
                velocity = (
                    np.asarray(velocity, dtype=np.float64)
                    if not isinstance(velocity, jax.Array)
                    else velocity
                )
                if not bool(np.all(np.isfinite(np.asarray(velocity)))):
                    raise ValueError(
                        f"velocity must be finite, (vx, vy) in km/s, got {np.asarray(velocity).tolist()}"
                    )
            if jnp.ndim(velocity) < 1 or jnp.shape(velocity)[-1] != 2:
                raise ValueError(
                    f"velocity must have shape (..., 2), (vx, vy) in km/s, got {jnp.shape(velocity)}"
                )
        if reference is not None:
            if not isinstance(reference, Reference):
                raise ValueError(f"reference must be an azacc.Reference, got {type(reference).__name__}")
            Reference.checked(*reference)
        self.kinds = kinds
        self.velocity = velocity
        self.reference = reference

    def velocity_in(self, dtype):
        """The velocity of a zone's question as an array of `dtype` (the scene's), or None; a
        `ValueError` where a kind needs it and the registration takes each track's own."""
        if self.along_track and needing_velocity(self.kinds):
            raise ValueError(
                f"this registration takes each flown track's velocity (velocity=\"track\"), but a zone's "
                f'"{needing_velocity(self.kinds)[0]}" bias needs the aircraft\'s: Registration(..., velocity=(vx, vy)) km/s'
            )
        return None if self.velocity is None else jnp.asarray(self.velocity).astype(dtype)

    def index(self, kind: str | None) -> int:
        """The position of `kind` among the kinds (None: the first), or a `ValueError`."""
        return kind_index(self.kinds, kind)

    def __repr__(self) -> str:
        parts = [", ".join(self.kinds)]
        if self.velocity is not None:
            parts.append(f"velocity {np.asarray(self.velocity).shape}")
        if self.along_track:
            parts.append("each track's velocity")
        if self.reference is not None:
            parts.append(f"reference σ {1000 * float(self.reference.sigma_position):g} m")
        return f"Registration({'; '.join(parts)})"


def registration_of(registration=None, biases=None, velocity=None, reference=None) -> Registration:
    """The `Registration` of a call: `registration` itself, or one built from the keyword
    arguments `biases`, `velocity`, `reference` (never both)."""
    if registration is not None:
        if not isinstance(registration, Registration):
            raise ValueError(f"registration must be an azacc.Registration, got {type(registration).__name__}")
        if biases is not None or velocity is not None or reference is not None:
            raise ValueError(
                "give either registration= or biases=/velocity=/reference=, not both "
                "(the registration already holds them)"
            )
        return registration
    return Registration(("azimuth",) if biases is None else biases, velocity=velocity, reference=reference)


def flown_registration(registration=None, biases=None, reference=None) -> Registration:
    """The `Registration` of flown legs, flights and traffic, where each track's velocity is its
    own: `registration` itself (without a velocity of its own), or one built from `biases` and
    `reference` (never both)."""
    if registration is None:
        return Registration(("azimuth",) if biases is None else biases, velocity="track", reference=reference)
    registration = registration_of(registration, biases, None, reference)
    if registration.velocity is not None:
        how = (
            'with velocity="track"'
            if needing_velocity(registration.kinds)
            else 'without one (or velocity="track")'
        )
        raise ValueError(
            f"a flown track's velocity is its own (along the leg, at its speed): build the Registration {how}"
        )
    return registration


# ----- the schedule -------------------------------------------------------------------------------


class Balanced(NamedTuple):
    """The balanced schedule of eq. (7), the default: every radar's n_k measurements (the scene's
    `n`) have the same mean instant, so the track's velocity decouples from the biases and, for
    azimuth biases alone, P has the closed form (8)."""

    def __repr__(self) -> str:
        return "Balanced()"


class Instants(NamedTuple):
    """An explicit schedule of one zone, eq. (5): measurement instants `times` (N,) s and the
    index of the radar making each, `radar` (N,) integers in 0..M-1 (checked against the scene
    where it is used: `bias_covariance_schedule`)."""

    times: object
    radar: object

    def __repr__(self) -> str:
        return f"Instants({np.size(self.times)} measurements)"


# The schedules a question can name: balanced (eq. 7), rotating radars' scans over a window, and
# explicit instants (both eq. 5).
Schedule = Balanced | Scans | Instants


def schedule_of(schedule: Schedule | None = None, scans: Scans | None = None) -> Schedule:
    """The schedule of a call: `schedule` itself (`Balanced()`, a `Scans` with its window, or
    `Instants`), or the older keyword `scans=` (never both); default `Balanced()`."""
    if scans is not None:
        if schedule is not None:
            raise ValueError("give either schedule= or scans=, not both (scans= is a schedule)")
        schedule = scans
    if schedule is None:
        return Balanced()
    if not isinstance(schedule, (Balanced, Scans, Instants)):
        raise ValueError(
            f"schedule must be azacc.Balanced(), an azacc.Scans (with its window) or azacc.Instants; "
            f"got {type(schedule).__name__}"
        )
    if isinstance(schedule, Scans) and schedule.window is None:
        raise ValueError(
            "a Scans schedule for the model needs its observation window: Scans(..., window=SECONDS)"
        )
    return schedule


def schedule_name(schedule: Schedule) -> str:
    """How results record a schedule: "balanced" (eq. 7), or "exact" (eq. 5: scans, instants)."""
    return "balanced" if isinstance(schedule, Balanced) else "exact"


# ----- the one solver selector --------------------------------------------------------------------


class Solver(enum.Enum):
    """The solvers of the bias covariance. Every fast path is a special case of the general one,
    tested equal to it."""

    CLOSED_FORM = "closed form (8): azimuth biases alone, balanced schedules, custom adjoint"
    WOODBURY = "Woodbury over the radars' q × q blocks, any kinds and a reference, O(M q²)"
    SCAN_AZIMUTH = "the scan-azimuth kernel: real schedules, azimuth biases alone"
    SCAN_WOODBURY = "Woodbury over the radars' blocks of real schedules (scans, instants), any kinds"


def select_solver(registration: Registration, schedule: Schedule | None = None) -> Solver:
    """The solver for a question (default schedule: balanced): the one place that looks at which
    kinds are asked. Refuses what the model cannot answer: a reference sensor with a real
    schedule."""
    schedule = schedule_of(schedule)
    azimuth_alone = registration.kinds == ("azimuth",)
    if not isinstance(schedule, Balanced):
        if registration.reference is not None:
            raise ValueError(
                "real-schedule accuracy (scans, explicit instants) takes no reference sensor yet"
            )
        if isinstance(schedule, Scans) and azimuth_alone:
            return Solver.SCAN_AZIMUTH
        return Solver.SCAN_WOODBURY
    if azimuth_alone and registration.reference is None:
        return Solver.CLOSED_FORM
    return Solver.WOODBURY
