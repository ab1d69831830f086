"""Many starts at once: an optimistix minimiser stepped under `jax.vmap`, with a history.

`optimistix.minimise` runs one solve to completion inside a while loop. The design optimisers want
more: the objective's history for a convergence plot, and progress on long runs. So this driver
calls the solver's own `init`, `step` and `terminate` (the same three calls `optimistix.minimise`
makes), vmapped over the starts, in jit-compiled segments of a few steps; finished starts are
frozen. Failures never raise inside vmap: they are reported per start (optimistix's `throw=False`
convention).

The starts are padded to a bucket (the next power of two) with copies of the first start that are
frozen from the outset and dropped from the result: one compilation serves every start count
within a bucket, rather than one per count.
"""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._compilation import LOOP_EMITTERS, quick_jit
from .._sharding import batch_sharding, place

ProgressFn = Callable[[int, int, float], None]


class MultiStartResult(eqx.Module):
    """Per-start outcome of `multistart_minimise` (leading axis: starts)."""

    y: np.ndarray  # final iterate of each start
    value: np.ndarray  # objective at y
    success: np.ndarray  # converged by the solver's own criterion
    steps: np.ndarray  # steps taken
    history: np.ndarray  # (steps + 1, starts) objective after each step
    reasons: tuple[str, ...] = ()  # per start: "converged", or why not (optimistix's message)


def default_solver(rtol: float = 1e-7, atol: float = 1e-9) -> optx.AbstractMinimiser:
    return optx.BFGS(rtol=rtol, atol=atol)


_TAGS: frozenset = frozenset()
_OPTIONS: dict = {}


def _with_aux(fn):
    return lambda y, args: (fn(y, args), None)


# `fn`, `solver` and `segment` are static (hashed): with a module-level `fn`, repeated solves
# reuse the compiled segment; everything that varies between solves travels in `args`.
def start_bucket(count: int) -> int:
    """The number of starts actually run for `count` starts: the next power of two (≥ 1)."""
    if count < 1:
        raise ValueError(f"the number of starts must be ≥ 1; got {count}")
    return 1 << (int(count) - 1).bit_length()


def pad_starts(y0, bucket: int) -> np.ndarray:
    """`y0` (starts, ...) padded to `bucket` starts with copies of its first start, in NumPy (a
    jnp operation here would compile once per start count)."""
    y0 = np.asarray(y0)
    count = y0.shape[0]
    if bucket == count:
        return y0
    return np.concatenate([y0, np.broadcast_to(y0[:1], (bucket - count, *y0.shape[1:]))])


# A cheap objective (a few points per start: the zone and campaign optimisers) makes the BFGS
# segment's run time small beside its compilation: that program is then compiled for compile time
# (`QUICK_COMPILE`), as is the starts' initial state, which runs once. Siting, whose objective is
# a region per start, keeps LLVM's default level for its segment, with XLA:CPU's loop emitters
# (`LOOP_EMITTERS`), which compile it in about half the time for a run a few per cent to 2× longer.


def _first_step_evaluates(solver) -> bool:
    """optimistix's quasi-Newton solvers spend their first step evaluating the start and accept
    it: after it, the state holds f(y0) at y0 (pinned by tests/test_honest.py). The driver then
    takes the history's first row from that step rather than compiling the objective alone."""
    return isinstance(solver, optx.AbstractQuasiNewton)


@quick_jit  # runs once per solve
def _init(fn, solver, y0, active, args):
    f_struct = jax.ShapeDtypeStruct((), y0.dtype)

    def one(y, live):
        state = solver.init(_with_aux(fn), y, args, _OPTIONS, f_struct, None, _TAGS)
        false = jnp.array(False)
        f0 = jnp.array(jnp.inf, y.dtype) if _first_step_evaluates(solver) else fn(y, args)
        # Padding starts (live False) are done from the outset: frozen, never stepped.
        return y, state, ~live, false, jnp.array(0), f0, optx.RESULTS.successful

    return jax.vmap(one)(y0, active)


def _segment(fn, solver, carry, args, segment: int):
    fn_aux = _with_aux(fn)

    def step_one(carry):
        y, state, done, _, steps, _, _ = carry
        new_y, new_state, _ = solver.step(fn_aux, y, args, _OPTIONS, state, _TAGS)
        terminate, result = solver.terminate(fn_aux, new_y, args, _OPTIONS, new_state, _TAGS)
        ok = result == optx.RESULTS.successful
        # optimistix's quasi-Newton states hold f at the accepted iterate (`f_info.f`, pinned by
        # tests/test_design.py); other solvers pay one evaluation.
        new_f = new_state.f_info.f if hasattr(new_state, "f_info") else fn(new_y, args)
        new = (new_y, new_state, terminate | ~ok, terminate & ok, steps + 1, new_f, result)
        return jax.tree.map(lambda a, b: jnp.where(done, a, b), carry, new)

    def body(c, _):
        c = jax.vmap(step_one)(c)
        return c, c[5]

    return jax.lax.scan(body, carry, None, length=segment)


_run_segment = {False: eqx.filter_jit(_segment, compiler_options=LOOP_EMITTERS), True: quick_jit(_segment)}


def multistart_minimise(
    fn: Callable,
    y0: jax.Array,
    args,
    *,
    solver: optx.AbstractMinimiser | None = None,
    max_steps: int = 200,
    segment: int = 10,
    progress: ProgressFn | None = None,
    devices=None,
    count: int | None = None,
    cheap: bool = False,
) -> MultiStartResult:
    """Minimise the scalar `fn(y, args)` from every start in `y0` (leading axis: starts).

    Pass a module-level `fn` and put all data in `args`, so that later solves reuse the
    compilation. The starts are padded to `start_bucket(len(y0))` (frozen copies of the first,
    dropped from the result), so that start counts in one bucket share it too; a caller that has
    padded them already (with `pad_starts`, to keep its own work on one shape) says how many are
    real with `count`. `max_steps` is rounded up to a whole number of segments; progress is reported
    after each segment as `progress(steps_done, max_steps, best_value)`. The starts are split
    over `devices` (default: `jax.local_devices()`) when their number divides evenly; every
    start runs the same steps either way, so the results do not depend on the split. `cheap`
    says that `fn` costs a few points per start, so that its segment is compiled for compile time
    (`QUICK_COMPILE`).
    """
    solver = default_solver() if solver is None else solver
    max_steps = -(-max_steps // segment) * segment  # whole segments: one compiled shape
    count = len(y0) if count is None else int(count)
    if not 1 <= count <= len(y0):
        raise ValueError(f"count must be between 1 and the {len(y0)} starts given; got {count}")
    bucket = start_bucket(len(y0))
    dtype = y0.dtype
    y0 = place(jnp.asarray(pad_starts(y0, bucket), dtype), batch_sharding(devices))
    carry = _init(fn, solver, y0, jnp.asarray(np.arange(bucket) < count), args)
    history = [] if _first_step_evaluates(solver) else [np.asarray(carry[5])[:count]]
    done_steps = 0
    while done_steps < max_steps and not np.asarray(carry[2]).all():  # on the host: no program
        carry, fs = _run_segment[cheap](fn, solver, carry, args, segment)
        fs = np.asarray(fs)[:, :count]
        if not history:  # the first step's value is the start's (`_first_step_evaluates`)
            history.append(fs[0])
        history.extend(fs)
        done_steps += segment
        if progress is not None:
            progress(done_steps, max_steps, float(np.nanmin(np.asarray(carry[5])[:count])))
    # Cut in NumPy: slicing device arrays would compile once per start count.
    y, _, done, converged, steps, f, result = carry
    y, done, converged, steps, f = (np.asarray(a)[:count] for a in (y, done, converged, steps, f))
    result = jax.tree.map(lambda a: np.asarray(a)[:count], result)
    # Converged: terminated by the solver's own criterion, successfully, at a finite value.
    success = converged & np.isfinite(f)
    return MultiStartResult(
        y, f, success, steps, np.stack(history), _reasons(success, done, f, result, max_steps)
    )


# optimistix's outcomes, by their public names (`optx.RESULTS[item]` is the message).
_OUTCOMES = (
    "max_steps_reached",
    "nonlinear_divergence",
    "nonlinear_max_steps_reached",
    "singular",
    "breakdown",
    "stagnation",
    "nonfinite",
    "nonfinite_input",
)


def _reasons(success, done, f, result, max_steps: int) -> tuple[str, ...]:
    """Why each start ended, in words: failures keep their reason (optimistix's message)."""
    success, done, f = np.asarray(success), np.asarray(done), np.asarray(f)
    out = []
    for i in range(success.size):
        if success[i]:
            out.append("converged")
        elif not done[i]:
            out.append(f"not converged within max_steps = {max_steps}")
        elif not np.isfinite(f[i]):
            out.append("the objective became infinite (a start where the criterion is infinite)")
        else:
            item = jax.tree.map(lambda a, i=i: a[i], result)
            names = [
                n for n in _OUTCOMES if hasattr(optx.RESULTS, n) and bool(item == getattr(optx.RESULTS, n))
            ]
            out.append(optx.RESULTS[getattr(optx.RESULTS, names[0])].split("\n")[0] if names else "failed")
    return tuple(out)
