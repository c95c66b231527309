"""This folder runs under the watchdog (a per-test time limit that also catches native hangs)."""

from .watchdog import pytest_configure, pytest_runtest_call  # noqa: F401 (pytest hooks)
