"""Study redundant_arm: a smoke run writes the summary keys of spec 10 with sane values."""

from __future__ import annotations

import json

import numpy as np
import pytest

from experiments.runner import load, run_study

VARIANTS = (
    "serial_equivalent_lever",
    "serial_literal",
    "serial_linear",
    "biarticular",
    "redundant2",
    "redundant4",
)


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    # ~60 s CPU: one XLA compilation per arm structure (5 variants, E3, E4, E6)
    out = tmp_path_factory.mktemp("redundant_arm")
    summary = run_study("redundant_arm", out, smoke=True)
    return summary, out / "redundant_arm"


@pytest.mark.slow
def test_summary_keys_and_values(smoke):
    s, out = smoke
    for idx in ("load", "vel", "acc"):
        for v in VARIANTS:
            for stat in ("min", "p5", "median", "mean", "max", "cov", "zero_frac"):
                assert f"{idx}_{stat}_{v}" in s
            assert s[f"{idx}_min_{v}"] <= s[f"{idx}_median_{v}"] <= s[f"{idx}_max_{v}"]
        assert 0.0 <= s[f"frac_{idx}_redundant4_gt_biarticular"] <= 1.0
        assert f"ratio_median_{idx}_biarticular_redundant4" in s
    for n in range(1, 7):
        for c in ("gravity", "load", "vel_paper", "vel_tight", "acc"):
            assert np.isfinite(s[f"size_a{n}_{c}_N"]) and s[f"size_a{n}_{c}_N"] > 0
        # each criterion needs at least the gravity capacity; the paper rule bounds the tight one
        assert s[f"size_a{n}_load_N"] >= s[f"size_a{n}_gravity_N"]
        assert s[f"size_a{n}_vel_paper_N"] >= s[f"size_a{n}_vel_tight_N"] - 1e-6
    assert isinstance(s["biarticular_singular_found"], bool)
    # spec 2.4: equivalent lever torques 13 500 / 7 500 N m
    assert abs(s["serial_torque_limit_shoulder_Nm"] - 13500) < 5
    assert abs(s["serial_torque_limit_elbow_Nm"] - 7500) < 5
    # E7: the zonogon is never smaller than the min-norm capacity; equal without redundancy
    assert s["e7_exact_ge_minnorm_redundant4"] and s["e7_exact_ge_minnorm_redundant2"]
    assert abs(s["e7_ratio_median_biarticular"] - 1.0) < 1e-8
    assert s["e6_grad_finite"]
    on_disk = json.loads((out / "summary.json").read_text())
    assert set(on_disk) == set(s)
    for f in ("maps.csv", "sizing.csv", "stats.csv", "notes.md", "maps_joint.png", "maps_hand.png"):
        assert (out / f).exists(), f


def test_config_errors():
    with pytest.raises(ValueError, match="step_deg"):
        load("redundant_arm", overrides={"step_deg": -1.0})
    with pytest.raises(ValueError, match="unknown config key"):
        load("redundant_arm", overrides={"stepdeg": 1.0})
