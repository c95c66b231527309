"""The benchmarks study in its smoke configuration: keys, correctness beside speed, outputs."""

import math

import pytest

from experiments.runner import run_study

# the fast RNEA and Pinocchio agree to float64 round-off on O(100) N m torques
TOL_TORQUE_ABS = 1e-9

KEYS = (
    "rnea_gait.states_per_s_f64",
    "rnea_gait.states_per_s_f32",
    "rnea_gait.ratio_vs_pinocchio_loop",
    "rnea_gait.ratio_vs_pinocchio_parallel",
    "rnea_gait.ratio_vs_mjx",
    "spherical.configs_per_s_f64",
    "pantograph.configs_per_s_f64",
    "landing.postures_per_s",
    "landing.grad_postures_per_s",
    "rnea_gait.flops_per_state_hand",
    "rnea_gait.flops_per_state_xla",
)


@pytest.mark.slow
def test_benchmarks_smoke(tmp_path):
    s = run_study("benchmarks", tmp_path, smoke=True)
    for k in KEYS:
        assert k in s, k
    assert s["rnea_gait.states_per_s_f64"] > 0 and s["rnea_gait.states_per_s_f32"] > 0
    assert s["rnea_gait.ratio_vs_pinocchio_loop"] > 0
    # speed numbers come with correctness: the fast path against jk.rnea and Pinocchio
    assert s["rnea_gait.max_abs_diff_vs_jk_rnea"] < TOL_TORQUE_ABS
    assert s["rnea_gait.max_abs_diff_vs_pinocchio"] < TOL_TORQUE_ABS
    assert s["rnea_gait.max_abs_diff_parallel_vs_loop"] < TOL_TORQUE_ABS
    # the materialised kernel stays within 2x of the arithmetic it emits (XLA:CPU duplicated
    # it ~10x without the stages), and the folded hand count is far below the textbook's
    hand = s["rnea_gait.flops_per_state_hand"]
    assert hand < 0.5 * s["rnea_gait.flops_per_state_hand_textbook"]
    assert hand <= s["rnea_gait.flops_per_state_xla"] < 2.0 * hand
    assert s["rnea_gait.sincos_per_state_hand"] == 12
    # the smoke table skips MJX and the landing: reported as null, not as a number
    assert s["rnea_gait.ratio_vs_mjx"] is None and s["landing.postures_per_s"] is None
    for k in ("spherical.configs_per_s_f64", "pantograph.configs_per_s_f64"):
        assert s[k] is None or (s[k] > 0 and math.isfinite(s[k]))
    out = tmp_path / "benchmarks"
    for name in ("summary.json", "throughput.csv", "throughput_vs_batch.png", "notes.md"):
        assert (out / name).exists(), name
