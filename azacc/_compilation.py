"""How a program is compiled when its compilation, not its run, is what a user waits for.

XLA:CPU's default pipeline optimises for run time: LLVM at level 2 and, since jaxlib 0.5, MLIR
fusion emitters. For a program that runs once or a few times per call (a design optimiser's
report, a campaign's screening, a flight's legs) or whose every run is short (the BFGS segment of
an objective of a few points per start), that pipeline is most of the first call
(benchmarks/first_calls.py). `QUICK_COMPILE` turns LLVM's optimisation off and takes XLA:CPU's
older loop emitters instead of the fusion emitters: the campaign guide's BFGS segment compiled in
2.4 s of CPU instead of 6.5 s (level 0 alone) or 9.6 s (the default), and ran in 26 ms instead of
21 and 16. A region objective's segment, which runs hundreds of steps over thousands of points,
keeps the default (its run was 7× slower quick).

JAX takes compiler options on top-level programs only: `quick_jit` is for the design layer's own
programs, which are never traced inside a user's transformation; the engine's kernels (a leg's
information, the criteria), which users jit and differentiate, keep `eqx.filter_jit`.

Both options are XLA debug options that every backend accepts; the emitters' one only means
something on the CPU.
"""

import equinox as eqx

# XLA:CPU's loop emitters instead of its fusion emitters, LLVM at its default level: a region
# objective's BFGS segment compiled in 4.1 s of CPU instead of 5.4 (the siting guide's closed
# form; it ran 62 ms a segment instead of 32) and in 9.4 s instead of 16.5 (azimuth + gain with
# ADS-B, the general path; 1.63 s a segment instead of 1.54).
LOOP_EMITTERS = {"xla_cpu_use_fusion_emitters": False}
QUICK_COMPILE = {"xla_backend_optimization_level": 0, **LOOP_EMITTERS}


def quick_jit(fn):
    """`eqx.filter_jit(fn)` compiled for compile time (`QUICK_COMPILE`): for programs whose run
    time is small beside their compilation."""
    return eqx.filter_jit(fn, compiler_options=QUICK_COMPILE)
