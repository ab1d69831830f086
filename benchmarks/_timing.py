"""Timing shared by the benchmark scripts."""

import statistics
import time

import jax


def median_time(f, repeats: int):
    """(median wall time in s over `repeats` calls of f, the last result); waits for JAX results."""
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = jax.block_until_ready(f())
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def as_float32(scene):
    """The same scene with float32 arrays (the library follows its inputs' dtype)."""
    import jax.numpy as jnp

    return jax.tree.map(lambda a: a.astype(jnp.float32) if hasattr(a, "astype") else a, scene)
