"""What the commands share: scenarios and options parsed into the library's arguments, progress
on a terminal, figures written, errors as one line (`CLIError`)."""

import contextlib
import contextvars
import dataclasses
import os
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

DEFAULT_SCENARIO = "novosibirsk"


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


def add_kind_options(p) -> None:
    """--biases, --velocity and --no-reference: the registration model's options."""
    p.add_argument(
        "--biases",
        metavar="KIND[,KIND...]",
        help="bias kinds estimated together: azimuth, range, gain, time (default: [study] biases, else azimuth)",
    )
    p.add_argument(
        "--velocity",
        nargs=2,
        metavar=("VX", "VY"),
        help="the aircraft's velocity east and north, km/s, or each with its unit (450kt 0, "
        '0 230m/s; needed with the "time" kind)',
    )
    p.add_argument(
        "--no-reference", action="store_true", help="ignore the scenario's [[reference]] sensor (ADS-B)"
    )


def kinds_of(args, scenario) -> tuple[str, ...]:
    from .._engine.biases import bias_kinds

    try:
        return bias_kinds(args.biases if args.biases is not None else scenario.biases)
    except ValueError as e:
        raise CLIError(f"--biases: {e}") from None


def add_capture_option(p) -> None:
    """--udp: which datagrams of a packet capture hold the radars' ASTERIX."""
    p.add_argument(
        "--udp",
        action="append",
        default=[],
        metavar="[ADDRESS][:PORT]",
        help="with a packet capture (pcap, pcapng): read only the UDP datagrams sent to this address "
        "and/or port, e.g. 239.10.1.1:8600 or :8600; repeat for several (default: every UDP "
        "datagram that holds ASTERIX datablocks)",
    )


def add_recording_options(p) -> None:
    """The options of the commands that read radar recordings (`estimate`, `monitor`): which kinds,
    which radars, the aircraft's height and the legs, and which datagrams of a capture."""
    p.add_argument(
        "--biases",
        metavar="KIND[,KIND...]",
        help="bias kinds to estimate: azimuth, range, gain, time (default: [study] biases, else azimuth)",
    )
    p.add_argument(
        "--scenario",
        metavar="FILE.toml",
        help="scenario file naming the radars (default: built-in Novosibirsk)",
    )
    p.add_argument(
        "--flight-level",
        type=float,
        metavar="FL",
        help="the ranges are slant ranges of aircraft at this flight level (for files without an "
        "altitude_m column)",
    )
    p.add_argument(
        "--leg-duration",
        type=float,
        metavar="S",
        help="cut each aircraft's track into straight legs of at most S seconds (default: one leg)",
    )
    p.add_argument(
        "--no-reference",
        action="store_true",
        help="leave out the recording's ADS-B reports (CAT021), which are otherwise fitted as the reference "
        "of the aircraft they share with the radars (and make time offsets identifiable)",
    )
    add_capture_option(p)


def udp_destinations(args) -> tuple:
    """The `Destination`s of --udp."""
    from ..io.capture import Destination

    try:
        return tuple(Destination.parse(text) for text in args.udp)
    except ValueError as e:
        raise CLIError(f"--udp {e}") from None


def nice_step(width: float, height: float) -> float:
    """1, 2 or 5 × 10^k km, giving about 500 grid lines along the longer side."""
    raw = max(width, height) / 500
    power = 10 ** np.floor(np.log10(raw))
    return float(power * min((m for m in (1, 2, 5, 10) if m * power >= raw), default=10))


# Grid lines along one axis beyond which a request is refused before anything is allocated.
MAX_AXIS_LINES = 1_000_000


def axis_lines(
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
    if count > MAX_AXIS_LINES:
        raise CLIError(
            f"{step_option} {step:g} km gives {count:,} grid lines along {name} ({hi - lo:g} km): "
            f"at most {MAX_AXIS_LINES:,}; use a coarser {step_option} or a smaller {region}"
        )
    return lo + step * np.arange(count)


def load_scenario_arg(path: str | None):
    """A scenario file, or a built-in scenario by name (`azacc scenarios` lists them)."""
    from .. import scenarios
    from .._scenario import read_scenario

    if path is None:
        return scenarios.builtin(DEFAULT_SCENARIO)
    if not Path(path).exists() and path in scenarios.names():
        return scenarios.builtin(path)
    return read_scenario(path)


def radar_of(criterion: str, names: tuple[str, ...]) -> str | None:
    if criterion == "J":
        return None
    if criterion.startswith("J_k="):
        name = criterion.removeprefix("J_k=")
        if name not in names:
            raise CLIError(f"--criterion: unknown radar {name!r}; the scenario has {', '.join(names)}")
        return name
    raise CLIError(f"--criterion must be J or J_k=NAME, got {criterion!r}")


CRITERIA_HELP = (
    "J: every radar's bias, the honest network criterion (+inf where a radar does not see the point); "
    "J_view: J over the radars in view of each point only, a one-zone view; J_k=NAME: radar NAME's bias"
)


def parse_criterion(
    criterion: str, names: tuple[str, ...], kinds: tuple[str, ...] = ("azimuth",)
) -> tuple[str | None, str, bool]:
    """(radar or None, kind, in_view) of --criterion J[:KIND], J_view[:KIND] or J_k[:KIND]=NAME,
    read by the library's one parser (`Criterion.parse`)."""
    from .._engine.criterion import Criterion

    try:
        crit = Criterion.parse(criterion)
    except ValueError:
        crit = None
    if crit is None or crit.worst or criterion in kinds:
        raise CLIError(f"--criterion must be J[:KIND], J_view[:KIND] or J_k[:KIND]=NAME, got {criterion!r}")
    kind = crit.kind or kinds[0]
    if kind not in kinds:
        raise CLIError(f"--criterion: kind {kind!r} is not among --biases ({', '.join(kinds)})")
    return (radar_of(f"J_k={crit.radar}", names) if crit.radar is not None else None), kind, crit.in_view


def criterion_of(criterion: str, names: tuple[str, ...], kinds: tuple[str, ...]) -> tuple[str | None, str]:
    """(radar or None, kind) of --criterion J[:KIND] or J_k[:KIND]=NAME (`parse_criterion` also
    reads J_view)."""
    radar, kind, in_view = parse_criterion(criterion, names, kinds)
    if in_view:
        raise CLIError(f"--criterion must be J[:KIND] or J_k[:KIND]=NAME here, got {criterion!r}")
    return radar, kind


def criterion_name(radar: str | None, kind: str = "azimuth", in_view: bool = False) -> str:
    """The criterion's name in summaries (`azacc._engine.criterion.criterion_label`)."""
    from .._engine.criterion import criterion_label

    return criterion_label(radar, kind, in_view)


def latlon_text(scenario, x: float, y: float) -> str:
    """ ", 55.0100° N 82.6500° E" for a point (km) of a geodetic scenario; "" for a plane one."""
    return "" if scenario.plane is None else ", " + scenario.plane.latlon_text(x, y)


def latlon_json(scenario, x: float, y: float) -> list[float] | None:
    """[lat, lon] degrees (WGS84) of a point (km) of a geodetic scenario; None for a plane one."""
    return None if scenario.plane is None else scenario.plane.latlon(x, y)


class Progress:
    """Progress of a long command on stderr, with the time left when the work's fraction is known.

    The first report arrives after the work's first step, which includes its compilation: until
    then the line says "compiling …", and the time left is estimated from the steps measured
    after it (the rate since the first report), never from the compilation. On a terminal one
    line is rewritten in place; elsewhere (a log, CI) a line is written at most every `every`
    seconds, and nothing for work that ends sooner.
    """

    def __init__(self, describe, fraction=None, every: float = 10.0):
        self.describe = describe
        self.fraction = fraction
        self.every = every
        self.start = time.perf_counter()
        self.last = self.start
        self.first = None  # (instant, fraction) of the first report: compilation is behind it
        self.fraction_shown = None
        self.shown = False
        self.tty = sys.stderr.isatty()

    def __call__(self, *state) -> None:
        now = time.perf_counter()
        text = self.describe(*state)
        f = None if self.fraction is None else self.fraction(*state)
        if self.first is None or (
            f is not None and self.fraction_shown is not None and f < self.fraction_shown
        ):
            self.first = (now, f)  # the first report, or a new stage (compiled anew) begins
        elif f is not None and 0 < f < 1 and self.first[1] is not None and f > self.first[1]:
            t0, f0 = self.first
            if now - t0 > 1:
                text += f", about {_duration((now - t0) * (1 - f) / (f - f0))} left"
        self.fraction_shown = f
        self._show(text, now)

    def _show(self, text: str, now: float) -> None:
        if self.tty:
            print(f"\r  {text}\033[K", end="", file=sys.stderr, flush=True)
            self.shown = True
        elif now - self.last >= self.every:
            print(f"  {text}", file=sys.stderr, flush=True)
            self.last = now

    def __enter__(self):
        if self.tty:  # replaced by the first report, after the first step's compilation
            self._show("compiling …", self.start)
        return self

    def __exit__(self, *exc) -> None:
        if self.shown:
            print(file=sys.stderr)


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def grid_progress():
    return Progress(
        lambda done, total: f"evaluated {done:,} of {total:,} points ({100 * done / total:.0f} %)",
        lambda done, total: done / total,
    )


def step_progress(objective: str = "objective", unit: str = "× floor"):
    """Steps of an optimiser reporting `progress(steps, max_steps, best)`, `best` > 0."""
    return Progress(
        lambda steps, total, best: (
            f"step {steps} of at most {total}: best {objective} {best:.6g} {unit}".rstrip()
        ),
        lambda steps, total, best: steps / total,
    )


def fit_progress():
    return Progress(lambda stage, step, cost: f"fitting, {stage}, step {step}: χ² = {cost:.6g}")


def print_json(obj) -> None:
    """One JSON document on stdout (non-finite numbers as null, so that any parser reads it)."""
    import json
    import math

    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return v

    print(json.dumps(clean(obj)))


def format_value(value: float, unit: str) -> str:
    return f"{value:.4g} {unit}"


def altitude_km(flight_level: float | None) -> float | None:
    """--flight-level (hundreds of feet) in km, or None."""
    if flight_level is None:
        return None
    if not (np.isfinite(flight_level) and flight_level >= 0):
        raise CLIError(f"--flight-level must be ≥ 0, got {flight_level:g}")
    return flight_level * 100 * 0.3048 / 1000


def setup_x64():
    """Every command calls this first: float64, the persistent compilation cache, matplotlib's
    file-only backend."""
    import jax

    # J varies by a few per cent across a map and the design objectives by less: float64 keeps
    # every digit (float32's error bound is in the README).
    jax.config.update("jax_enable_x64", True)
    compilation_cache(jax)
    import matplotlib

    matplotlib.use("Agg")  # files only, never a window


def compilation_cache(jax) -> None:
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


def pick(option, study: dict, key: str, default=None):
    return option if option is not None else study.get(key, default)


def parse_box(values, name: str) -> tuple[float, float, float, float]:
    from .._design.constraints import check_bounds

    try:
        return tuple(float(v) for v in check_bounds(values, name))
    except ValueError as e:
        raise CLIError(str(e)) from None


def default_box(scenario) -> tuple[float, float, float, float]:
    """The [map] region; else where two radars (one beside the reference sensor) can see
    (`seen_box`)."""
    if "region" in scenario.map:
        return tuple(float(v) for v in scenario.map["region"])
    from .._maps.culling import seen_box

    return seen_box(scenario.scene, reference=scenario.reference is not None)


def study_criterion(args, scenario) -> str | None:
    return radar_of(pick(args.criterion, scenario.study, "criterion", "J"), scenario.scene.names)


def registration_arg(args, scenario, kinds):
    """The `Registration` of --biases (`kinds`), --velocity and --no-reference (else the
    scenario's [[reference]] sensor)."""
    from .._engine.requests import Registration, VelocityNeeded

    reference = None if args.no_reference else scenario.reference
    try:
        return Registration(kinds, velocity=velocity_arg(args), reference=reference)
    except VelocityNeeded as e:  # the library's decision, in this command's words
        raise CLIError(
            f'--biases with "{e.kind}" needs the aircraft\'s velocity: give --velocity VX VY (km/s)'
        ) from None
    except ValueError as e:
        raise CLIError(f"--velocity: {e}") from None


@dataclasses.dataclass(frozen=True)
class DesignQuestion:
    """What a design command asks of the model: the `registration`, the `criterion` text and
    what it names (`radar` or None, `kind`, `in_view`)."""

    registration: object
    criterion: str
    radar: str | None
    kind: str
    in_view: bool

    def label(self) -> str:
        return criterion_name(self.radar, self.kind, self.in_view)

    @property
    def library_unit(self) -> str:
        """The criterion's library unit as JSON keys spell it: rad, km, ratio (gain) or s."""
        from .._design.siting import json_unit

        return json_unit(self.kind)

    def text(self, value: float, unit: str) -> str:
        """A value of the criterion in its display unit (`unit` for azimuth)."""
        from .._design.siting import value_text

        return value_text(self.kind, value, unit)

    def as_dict(self, value: float, unit: str, key: str = "value") -> dict:
        """JSON entries of a value: in library units (`KEY_rad` for azimuth, as before), and in
        the display unit (`KEY_deg`, `KEY_m`, `KEY_ppm`, `KEY_ms`)."""
        from .._design.siting import value_entries

        return value_entries(self.kind, value, unit, key)


def design_request(args, scenario) -> DesignQuestion:
    """The question of --biases, --velocity, --no-reference and --criterion J[:KIND]|J_view[:KIND]|
    J_k[:KIND]=NAME (else [study] criterion, else J)."""
    kinds = kinds_of(args, scenario)
    criterion = pick(args.criterion, scenario.study, "criterion", "J")
    radar, kind, in_view = parse_criterion(criterion, scenario.scene.names, kinds)
    return DesignQuestion(registration_arg(args, scenario, kinds), criterion, radar, kind, in_view)


def region_axes(args, scenario, default_box):
    box = parse_box(pick(args.region, scenario.study, "region", default_box), "--region")
    step = pick(
        args.region_step, scenario.study, "region_step_km", max(box[1] - box[0], box[3] - box[2]) / 50
    )
    if not (np.isfinite(step) and step > 0):
        raise CLIError(f"--region-step must be a positive number of km, got {step:g}")
    x = axis_lines(box[0], box[1], step, "x", step_option="--region-step")
    y = axis_lines(box[2], box[3], step, "y", step_option="--region-step")
    from .._memory import check_memory

    try:  # the objective and its gradient hold a few dozen numbers per point and radar
        check_memory(
            x.size * y.size * scenario.scene.num_radars * 8 * 48,
            f"a region of {x.size:,} × {y.size:,} points",
            "use a coarser --region-step or a smaller --region",
        )
    except ValueError as e:
        raise CLIError(str(e)) from None
    return box, np.stack(np.meshgrid(x, y), -1).reshape(-1, 2)


def count_option(value, name: str, limit: str | None = None) -> int:
    """A count option as an int: a whole number from 1 to the library's bound (`COUNT_LIMITS` of
    `limit`, by default the option's own name: --max-steps is max_steps), else one line."""
    from .._limits import check_count

    try:
        return check_count(value, name, name.lstrip("-").replace("-", "_") if limit is None else limit)
    except ValueError as e:
        raise CLIError(str(e)) from None


def bounded_option(value: float, name: str, lo: float, hi: float, unit: str, what: str) -> float:
    """A number option within what is physically possible for radars and aircraft: `lo`–`hi` in
    `unit` (`what` says whose bound it is), else one line saying so."""
    if not (np.isfinite(value) and lo <= value <= hi):
        raise CLIError(f"{name} must lie in {lo:g}–{hi:g} {unit} ({what}), got {value:g}")
    return float(value)


_SPEED = re.compile(r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan|inf)\s*([A-Za-z/]*)\s*$")


def speed_option(text, name: str, unit: str, lo: float, hi: float, what: str) -> float:
    """A speed option in km/s: a number in the command's own `unit`, or with its unit written
    after it (450kt, 0.23km/s, 830km/h, 230m/s: `SPEED_UNITS`), so that every command takes
    either; within `lo`–`hi` `unit` (`what` says whose bound it is), else one line, which names
    the other unit where a bare number fits it instead (450 for km/s: 450kt?)."""
    from .._units import SPEED_UNITS

    allowed = ", ".join(SPEED_UNITS)
    match = _SPEED.match(str(text))
    if match is None:
        raise CLIError(
            f"{name} must be a speed: a number in {unit}, or with its unit ({allowed}); got {text!r}"
        )
    number, written = float(match.group(1)), match.group(2)
    if written and written not in SPEED_UNITS:
        raise CLIError(f"{name}: unknown speed unit {written!r} in {text!r}; allowed: {allowed}")
    value = number * SPEED_UNITS[written or unit] / SPEED_UNITS[unit]
    if not (np.isfinite(value) and lo <= value <= hi):
        meant = [
            other
            for other in ("kt", "km/s")
            if not written and other != unit and lo <= number * SPEED_UNITS[other] / SPEED_UNITS[unit] <= hi
        ]
        hint = f"; for {number:g} {meant[0]}, write {name} {number:g}{meant[0]}" if meant else ""
        raise CLIError(f"{name} must lie in {lo:g}–{hi:g} {unit} ({what}), got {text}{hint}")
    return value * SPEED_UNITS[unit]


MAX_AIRCRAFT_SPEED_KM_S = 1.0  # Mach 3: the fastest an aircraft a radar registers on flies


def velocity_arg(args) -> tuple[float, float] | None:
    """--velocity VX VY as km/s: each component a signed number in km/s or with its unit
    (`SPEED_UNITS`: 450kt, -230m/s), so that it reads like every other speed option."""
    from .._units import SPEED_UNITS

    if args.velocity is None:
        return None
    components = []
    for text, axis in zip(args.velocity, ("VX", "VY")):
        match = _SPEED.match(str(text))
        written = "" if match is None else match.group(2)
        if match is None or (written and written not in SPEED_UNITS):
            raise CLIError(
                f"--velocity: {axis} must be a speed, a number in km/s or with its unit "
                f"({', '.join(SPEED_UNITS)}), got {text!r}"
            )
        value = float(match.group(1)) * SPEED_UNITS[written or "km/s"]
        if not np.isfinite(value):
            raise CLIError(f"--velocity: {axis} must be finite, got {text!r}")
        components.append(value)
    speed = float(np.hypot(*components))
    if speed > MAX_AIRCRAFT_SPEED_KM_S:
        raise CLIError(
            f"--velocity: a speed of {speed:.4g} km/s is beyond any aircraft's (Mach 3, "
            f"{MAX_AIRCRAFT_SPEED_KM_S:g} km/s): the components are km/s unless written with their unit (450kt)"
        )
    return components[0], components[1]


def seed_key(seed):
    """A `jax.random` key from --seed (None: the command's deterministic starts)."""
    import jax

    if seed is None:
        return None
    if not -(2**63) <= seed < 2**63:
        raise CLIError(f"--seed must be a 64-bit integer (|seed| < 2**63), got {seed}")
    return jax.random.key(seed)


class Outputs:
    """The files one command writes, all or nothing.

    Each output is claimed before any work (`claim`: its directory exists and is writable, it is
    not one of the command's inputs nor another output, not a directory), written under its own
    name in a hidden temporary directory beside it (`stage`), and moved into place only when the
    whole command has succeeded (`commit`): a failure leaves nothing half-written and replaces
    nothing, and no file the user did not name as an output is ever touched.
    """

    def __init__(self, inputs=()):
        self.inputs = {Path(p).resolve(): option for option, p in inputs}
        self.claimed: dict[Path, str] = {}
        self.temporary: dict[Path, Path] = {}  # an output's directory -> its staging directory
        self.staged: dict[Path, Path] = {}  # an output -> where it is written for now

    def claim(self, path, option: str) -> Path:
        path = Path(path)
        resolved = path.resolve()
        if resolved in self.inputs:
            raise CLIError(
                f"{option}: {path} is this command's input ({self.inputs[resolved]}); write to another file"
            )
        for other, other_option in self.claimed.items():
            if other.resolve() == resolved and other_option != option:
                raise CLIError(f"{option} and {other_option} both name {path}: give each its own file")
        if path.is_dir():
            raise CLIError(f"{option}: {path} is a directory; name a file")
        parent = path.parent
        if not parent.is_dir():
            raise CLIError(f"{option}: the directory {parent} does not exist (create it first)")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise CLIError(f"{option}: cannot write in {parent} (permission denied)")
        self.claimed[path] = option
        return path

    def stage(self, path) -> Path:
        """Where to write the claimed output `path` for now: the same name, in a staging directory."""
        path = Path(path)
        if path not in self.claimed:
            self.claim(path, "output")
        if path.parent not in self.temporary:
            self.temporary[path.parent] = Path(tempfile.mkdtemp(prefix=".azacc-partial-", dir=path.parent))
        self.staged[path] = self.temporary[path.parent] / path.name
        return self.staged[path]

    def commit(self) -> None:
        for path, staged in self.staged.items():
            if staged.exists():  # a writer may derive names from a prefix: what it wrote is moved
                os.replace(staged, path)

    def discard(self) -> None:
        for directory in self.temporary.values():
            shutil.rmtree(directory, ignore_errors=True)
        self.temporary.clear()


_OUTPUTS: contextvars.ContextVar[Outputs | None] = contextvars.ContextVar("azacc_outputs", default=None)


@contextlib.contextmanager
def command_outputs(inputs=()):
    """The `Outputs` of the command run inside: committed when it returns, discarded if it raises."""
    outputs = Outputs(inputs)
    token = _OUTPUTS.set(outputs)
    try:
        yield outputs
        outputs.commit()
    finally:
        outputs.discard()
        _OUTPUTS.reset(token)


def claim_output(path, option: str) -> Path:
    """Check an output path before the work (`Outputs.claim`), in the running command."""
    outputs = _OUTPUTS.get()
    return Path(path) if outputs is None else outputs.claim(path, option)


def staged(path) -> Path:
    """The path to write a claimed output to (`Outputs.stage`); itself outside a command."""
    outputs = _OUTPUTS.get()
    return Path(path) if outputs is None else outputs.stage(path)


def save_figure(fig, path: Path, option: str) -> None:
    import matplotlib.pyplot as plt

    try:
        fig.savefig(staged(path), dpi=120)
    except OSError as e:
        raise CLIError(f"{option}: cannot write {path}: {e.strerror}") from None
    finally:
        plt.close(fig)


FIGURE_FORMATS = (".png", ".svg", ".pdf")


def figure_path(path: str, option: str = "--out") -> Path:
    """A figure option as a claimed output path (`claim_output`), its format one matplotlib
    writes (PNG, or SVG/PDF for print and editing)."""
    out = Path(path)
    if out.suffix.lower() not in FIGURE_FORMATS:
        raise CLIError(f"{option} must name a .png, .svg or .pdf file, got {out}")
    return claim_output(out, option)


def add_cluster_options(p) -> None:
    """--workers / --scheduler: run on a Dask cluster (the extra azacc[distributed])."""
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="run on a local Dask cluster of N worker processes, the files read and held by the workers "
        "(needs the extra: pip install 'azacc[distributed]')",
    )
    g.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on the Dask cluster whose scheduler is at ADDRESS (e.g. tcp://host:8786); its workers "
        "need azacc installed, the files at the same paths, and JAX_ENABLE_X64=1 in their environment",
    )


@contextlib.contextmanager
def cluster_client(args):
    """The `distributed.Client` that --workers or --scheduler ask for, or None; closed after."""
    if args.workers is None and args.scheduler is None:
        yield None
        return
    try:
        import distributed
    except ImportError:
        raise CLIError(
            "--workers and --scheduler run on Dask, which is not installed: pip install 'azacc[distributed]'"
        ) from None
    if args.scheduler is not None:
        try:
            client = distributed.Client(args.scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as e:
            raise CLIError(f"--scheduler {args.scheduler}: cannot reach the scheduler ({e})") from None
        with client:
            yield client
        return
    if args.workers < 1:
        raise CLIError(f"--workers must be at least 1, got {args.workers}")
    import logging

    # Workers in float64, with this command's compilation cache, one thread each.
    env = {
        "JAX_ENABLE_X64": "1",
        **{k: os.environ[k] for k in ("AZACC_COMPILATION_CACHE",) if k in os.environ},
    }
    with (
        distributed.LocalCluster(
            n_workers=args.workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            env=env,
            silence_logs=logging.ERROR,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        yield client
