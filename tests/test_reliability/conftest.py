"""The watchdog (a per-test time limit that also catches native hangs) is enabled for the whole
suite by tests/conftest.py."""
