"""A pytest plugin: a per-test time limit that also catches hangs inside native code.

``faulthandler.dump_traceback_later`` runs its own C thread, so it fires even when every Python
thread is blocked in XLA (the futex-wait hang of issue 17): it prints every thread's stack and
ends the process (exit code 1), so CI fails instead of waiting. The limit is
``$JAXKIN_TEST_TIMEOUT_S`` (default 600 s; 0 disables), or a ``@pytest.mark.time_limit(s)``
marker on the test. Enable it for the whole suite with ``pytest_plugins =
["test_reliability.watchdog"]`` in tests/conftest.py (``tests/test_reliability/conftest.py``
enables it for this folder).
"""

from __future__ import annotations

import faulthandler
import os

import pytest

DEFAULT_S = 600.0


def limit_for(item) -> float:
    mark = item.get_closest_marker("time_limit")
    if mark is not None and mark.args:
        return float(mark.args[0])
    return float(os.environ.get("JAXKIN_TEST_TIMEOUT_S", DEFAULT_S))


_OUT: list = []


def _terminal(config):
    """A file on the real stderr (pytest's capture redirects fd 2 to a temporary file)."""
    if not _OUT:
        fd = None
        capman = config.pluginmanager.getplugin("capturemanager")
        glob = getattr(capman, "_global_capturing", None)
        err = getattr(glob, "err", None)
        fd = getattr(err, "targetfd_save", None)
        _OUT.append(os.fdopen(os.dup(fd if fd is not None else 2), "w"))
    return _OUT[0]


def pytest_configure(config):
    config.addinivalue_line("markers", "time_limit(s): end the run if this test takes > s seconds")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item):
    limit = limit_for(item)
    if limit > 0:
        out = _terminal(item.config)
        faulthandler.dump_traceback_later(limit, exit=True, file=out)
    try:
        yield
    finally:
        if limit > 0:
            faulthandler.cancel_dump_traceback_later()
