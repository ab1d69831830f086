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


def gradient_ratio(scene, region, repeats: int = 7):
    """(forward s, gradient s) of the mean of J over `region`, the gradient with respect to every
    field of the scene; both compiled first, medians of `repeats`."""
    import azacc

    fwd = jax.jit(lambda s: azacc.region_objective(s, region))
    grad = jax.jit(jax.grad(lambda s: azacc.region_objective(s, region)))
    jax.block_until_ready(fwd(scene))
    jax.block_until_ready(grad(scene))
    tf, _ = median_time(lambda: fwd(scene), repeats)
    tg, _ = median_time(lambda: grad(scene), repeats)
    return tf, tg
