import jax
import pytest

# The tests compare against float64 references to 1e-9; strict promotion catches accidental
# float32/float64 mixing inside the library. Neither is switched on by azacc itself.
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(20261213)
