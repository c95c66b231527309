"""Every study's smoke test gets a time limit, so that a hang fails the run instead of waiting.

The limit is enforced by the suite's watchdog (``tests/test_reliability/watchdog.py``, a
``faulthandler`` timer that also fires inside a native XLA hang). The limits are about 3x the
smoke runs' times measured on the project's 2-core machine under CI load (two pytest workers); a
test that already carries its own ``time_limit`` marker keeps it.
"""

from __future__ import annotations

import pytest

SMOKE_TIME_LIMIT_S = 600.0
# the smoke runs measured above 200 s under load (landing_optimization: 229 s, 2026-12-18)
SMOKE_TIME_LIMITS_S = {"test_landing_optimization_smoke": 900.0}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if "smoke" not in item.name or item.get_closest_marker("time_limit") is not None:
            continue
        limit = SMOKE_TIME_LIMITS_S.get(item.originalname, SMOKE_TIME_LIMIT_S)
        item.add_marker(pytest.mark.time_limit(limit))
