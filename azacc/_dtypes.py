"""Dtype resolution: azacc never switches x64 on; dtypes follow the inputs."""

import jax
import jax.numpy as jnp
import numpy as np


def _dtype_of(a) -> np.dtype:
    return a.dtype if hasattr(a, "dtype") else np.asarray(a).dtype


def common_float_dtype(*arrays) -> np.dtype:
    """The floating dtype that holds all `arrays` under the current JAX configuration.

    Integer inputs count as the default float. With x64 disabled this is float32 whatever the
    inputs, as everywhere in JAX; with x64 enabled, float64 inputs stay float64.
    """
    dtypes = []
    for a in arrays:
        dt = _dtype_of(a)
        dtypes.append(dt if jnp.issubdtype(dt, jnp.floating) else jnp.dtype(float))
    # np.result_type rather than jnp's: the latter refuses float32 with float64 under strict
    # promotion, and here the caller asks for exactly that conversion.
    return jax.dtypes.canonicalize_dtype(np.result_type(*dtypes))
