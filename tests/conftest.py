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


# The CLI keeps JAX's persistent compilation cache in ~/.cache/azacc; the tests run without it
# (test_cli checks the cache itself, in a directory of its own).
import os

os.environ.setdefault("AZACC_COMPILATION_CACHE", "0")


@pytest.fixture(autouse=True, scope="module")
def _fresh_jax_caches():
    """Each test module starts from empty JAX caches: the compiled programs of earlier modules are
    not kept for the whole session (a session holds thousands; XLA:CPU once crashed compiling in
    one that had run 380 tests before, and not alone)."""
    yield
    jax.clear_caches()
