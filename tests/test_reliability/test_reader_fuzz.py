"""Readers on damaged copies of the repo's C3D, ISB and Winter files: they return, or raise a
ValueError / FileNotFoundError naming the file, within a time limit per example; nothing else."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from .reader_fuzz import DAMAGE, _copy_target, campaign, damage, targets, try_one

_TARGETS = targets()


@settings(
    max_examples=20,
    deadline=None,  # the time limit is try_one's SIGALRM (a hang fails, it does not wait)
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    name=st.sampled_from(sorted(_TARGETS)),
    kind=st.sampled_from(DAMAGE),
    seed=st.integers(0, 2**32 - 1),
)
def test_damaged_file_is_read_or_named(tmp_path, name, kind, seed):
    src, reader = _TARGETS[name]
    path = _copy_target(name, src, tmp_path)
    path.write_bytes(damage(src.read_bytes(), kind, np.random.default_rng(seed)))
    out = try_one(reader, path)
    assert not out.startswith("FAIL"), (name, kind, seed, out)


@pytest.mark.slow
def test_reader_campaign_twenty_damaged_copies_per_file():
    fig = campaign(20, seed=3)
    assert fig["damaged_inputs"] == 20 * len(_TARGETS)
    assert fig["failures"] == []
    assert fig["outcomes"]["ValueError naming the file"] > fig["damaged_inputs"] // 2
