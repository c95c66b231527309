"""Test configuration: float64 on for every test (never on import of the library), fixed seeds, and
JAX's persistent compilation cache in a user cache folder, so a second run of the suite reuses the
compiled kernels of the first.

The cache folder is ``$JAXKIN_JAX_CACHE`` if set (``off`` disables the cache), else
``$XDG_CACHE_HOME/jaxkin/jax`` (``~/.cache/jaxkin/jax``). Entries are keyed by the computation, the
JAX/XLA version and the XLA flags, so a stale entry is never used for another setting.
"""

import os

import jax
import numpy as np
import pytest

from experiments.runner import compile_cache_dir

jax.config.update("jax_enable_x64", True)


_CACHE = compile_cache_dir()  # the folder rules the study runner uses too
if _CACHE is not None:
    _CACHE.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(_CACHE))
    # cache every compilation: most of the suite's time is many small compiles
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


# every test runs under the watchdog (tests/test_reliability/watchdog.py): a test that runs past
# $JAXKIN_TEST_TIMEOUT_S (here 1200 s unless set; 0 disables) dumps every thread's stack and ends
# the run, so a hang inside XLA fails CI instead of waiting
os.environ.setdefault("JAXKIN_TEST_TIMEOUT_S", "1200")
from test_reliability.watchdog import pytest_configure, pytest_runtest_call  # noqa: E402, F401


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)
