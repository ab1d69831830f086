import os
from pathlib import Path

# JAX's persistent compilation cache, in a directory of the project's own (git-ignored): a program
# is compiled once per run — by whichever test process (pytest-xdist worker, `azacc` subprocess,
# notebook kernel) needs it first — and loaded by the others, and a second run of the suite
# compiles only what changed. Set before JAX is imported, so that every child process inherits it;
# AZACC_COMPILATION_CACHE points the command line's own cache at the same directory.
CACHE = Path(__file__).resolve().parent.parent / ".cache" / "jax"
CACHE.mkdir(parents=True, exist_ok=True)
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(CACHE))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")
os.environ.setdefault("AZACC_COMPILATION_CACHE", os.environ["JAX_COMPILATION_CACHE_DIR"])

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


# Compiled programs are kept across test modules (a program shared by several is compiled once).
# A long session would hold them all: past this much resident memory a process lets them go at the
# end of a module, and reloads from the persistent cache what it needs again. (Clearing after
# every module instead recompiled the shared kernels some 35 times a run.)
MEMORY_BUDGET_BYTES = 4 * 2**30


def _resident_bytes() -> int:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0  # no /proc: never clear


@pytest.fixture(autouse=True, scope="module")
def _bounded_jax_caches():
    yield
    if _resident_bytes() > MEMORY_BUDGET_BYTES:
        jax.clear_caches()
