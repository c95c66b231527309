"""The benchmarks study in its smoke configuration: keys, correctness beside speed, outputs."""

import math

import pytest

from experiments.runner import run_study

# the fast RNEA and Pinocchio agree to float64 round-off on O(100) N m torques
TOL_TORQUE_ABS = 1e-9

# the sections the smoke table runs: gait kernels, flops, Pinocchio, sweep, spherical, pantograph
RATES = (
    "rnea_gait.states_per_s_f64",
    "rnea_gait.states_per_s_f32",
    "rnea_gait.states_per_cpu_s_f64",
    "rnea_gait.states_per_s_pinocchio_loop",
    "rnea_gait.states_per_s_pinocchio_parallel",
    "rnea_gait.ratio_vs_pinocchio_loop",
    "rnea_gait.ratio_vs_pinocchio_parallel",
    "rnea_gait.states_per_s_opensim_loop",
    "rnea_gait.ratio_vs_opensim_loop",
    "sweep.states_per_s",
    "spherical.configs_per_s_f64",
    "pantograph.configs_per_s_f64",
)
KEYS = (
    *RATES,
    "rnea_gait.flops_per_state_hand",
    "rnea_gait.flops_per_state_xla",
    "rnea_gait.flops_per_state_hand_textbook",
    "rnea_gait.fraction_of_arith_limit",
    "sweep.max_abs_tau",
    "spherical.valid_fraction",
    "spherical.flops_per_config_xla",
    "pantograph.valid_fraction",
    "pantograph.flops_per_config_xla",
    # compile times (first call minus a second), the single call, memory
    "rnea_gait.compile_s",
    "rnea_gait.single_call_us",
    "rnea_gait.pinocchio_single_call_us",
    "gait_pipeline.compile_s",
    "gait_pipeline.frames_per_s",
    "spherical.compile_s",
    "pantograph.compile_s",
    "memory.peak_rss_gb",
    # the one-state column kernel, and the random chain of the smoke's model-size table
    "rnea_gait.single_call_us_batched",
    "rnea_gait.single_compile_s_batched",
    "scaling_bodies.nb5.states_per_s_jaxkin",
    "scaling_bodies.nb5.states_per_s_pinocchio_loop",
    "scaling_bodies.nb5.states_per_s_pinocchio_parallel",
    "scaling_bodies.nb5.compile_s",
)
# throughput keys that carry the spread over the repeats
SPREAD = (
    "rnea_gait.states_per_s_f64",
    "rnea_gait.states_per_s_f32",
    "gait_pipeline.frames_per_s",
    "spherical.configs_per_s_f64",
    "pantograph.configs_per_s_f64",
)
# the sections the smoke table turns off: no number, a reason (key prefix -> its number keys)
SKIPPED = {
    "rnea_gait.mjx": ("rnea_gait.states_per_s_mjx", "rnea_gait.ratio_vs_mjx"),
    "landing": (
        "landing.postures_per_s",
        "landing.grad_postures_per_s",
        "landing.compile_s",
        "landing.grad_compile_s",
        "landing.fwd_grad_postures_per_s",
        "landing.fwd_grad_compile_s",
    ),
    "rnea_gait.states_per_s_textbook_jax": (
        "rnea_gait.states_per_s_textbook_jax",
        "rnea_gait.ratio_vs_textbook_jax",
    ),
    "rnea_gait.flops_per_state_xla_unmaterialised": (
        "rnea_gait.flops_per_state_xla_unmaterialised",
    ),
}


@pytest.mark.slow
def test_benchmarks_smoke(tmp_path):
    s = run_study("benchmarks", tmp_path, smoke=True)
    for k in KEYS:
        assert k in s, k
        assert isinstance(s[k], int | float) and math.isfinite(s[k]), (k, s[k])
    for k in RATES:
        assert s[k] > 0, (k, s[k])
    for k in SPREAD:
        lo, med, hi = s[k + ".min"], s[k + ".median"], s[k + ".max"]
        assert 0 < lo <= med <= hi, (k, lo, med, hi)
        # the headline number is the best repeat
        assert math.isclose(s[k], hi, rel_tol=1e-12), (k, s[k], hi)
    assert s["rnea_gait.single_call_us"] > 0 and s["memory.peak_rss_gb"] > 0.1
    # the peak memory after each section: never decreasing, the last one the run's peak
    after = [v for k, v in s.items() if k.startswith("memory.peak_rss_gb_after.")]
    assert len(after) == 13 and after == sorted(after) and after[0] > 0.1
    assert after[-1] <= s["memory.peak_rss_gb"]
    # speed numbers come with correctness: the fast path against jk.rnea and Pinocchio
    assert s["rnea_gait.max_abs_diff_vs_jk_rnea"] < TOL_TORQUE_ABS
    assert s["rnea_gait.max_abs_diff_vs_pinocchio"] < TOL_TORQUE_ABS
    assert s["rnea_gait.max_abs_diff_vs_opensim"] < TOL_TORQUE_ABS
    assert s["rnea_gait.max_abs_diff_parallel_vs_loop"] < TOL_TORQUE_ABS
    assert s["rnea_gait.single_max_abs_diff_batched"] < TOL_TORQUE_ABS
    assert s["scaling_bodies.nb5.max_abs_diff_vs_pinocchio"] < TOL_TORQUE_ABS
    assert s["rnea_gait.model"] == "gait_chain.build(Design.paper())"
    # the materialised kernel stays within 2x of the arithmetic it emits (XLA:CPU duplicated
    # it ~10x without the stages), and the folded hand count is far below the textbook's; the
    # emitted arithmetic includes the sin/cos polynomials (batched.FAST_SINCOS), which XLA
    # counts as flops (the hand count leaves sin/cos out)
    hand = s["rnea_gait.flops_per_state_hand"]
    assert hand < 0.5 * s["rnea_gait.flops_per_state_hand_textbook"]
    assert s["rnea_gait.sincos_per_state_hand"] == 12
    per_sincos = s["rnea_gait.flops_per_sincos_xla"]
    # one reduction, two polynomials, the quadrant selects: 116 elementwise operations by XLA
    assert 0 <= per_sincos < 200
    emitted = hand + 12 * per_sincos
    assert hand <= s["rnea_gait.flops_per_state_xla"] < 2.0 * emitted
    # the mechanism pipelines ran on poses inside their workspaces
    assert 0 < s["spherical.valid_fraction"] <= 1 and 0 < s["pantograph.valid_fraction"] <= 1
    # sections the smoke table turns off: no number under their keys, a reason instead
    for prefix, number_keys in SKIPPED.items():
        reason = s.get(f"{prefix}_skipped_reason")
        assert isinstance(reason, str) and "config" in reason, (prefix, reason)
        for k in number_keys:
            assert k not in s, k
    assert not [k for k, v in s.items() if v is None], "no null numbers in the summary"
    out = tmp_path / "benchmarks"
    for name in (
        "summary.json",
        "throughput.csv",
        "throughput_vs_batch.png",
        "notes.md",
        "bodies_scaling.csv",
        "throughput_vs_bodies.png",
    ):
        assert (out / name).exists(), name
    notes = (out / "notes.md").read_text()
    assert "as measured while this study was written" not in notes
    for prefix in SKIPPED:
        assert f"`{prefix}` skipped:" in notes, prefix


@pytest.mark.slow  # ~40 s: compiles RNEA and the mass matrix of the 27-dof humanoid
def test_humanoid_benchmark_keys_and_agreement():
    from experiments.bench_models import humanoid_benchmark

    s = humanoid_benchmark(batch=64, repeats=1, loop_n=32, threads=2, mjx=False)
    assert s["rnea_humanoid.nv"] == 27 and s["rnea_humanoid.nq"] == 28
    assert s["rnea_humanoid.states_per_s_jaxkin"] > 0
    # the same states through MuJoCo's mj_inverse and mj_fullM (N m)
    assert s["rnea_humanoid.max_abs_diff_vs_mujoco"] < 1e-8
    assert s["rnea_humanoid.max_abs_diff_batched_vs_mujoco"] < 1e-8
    # the batched kernel and jit(vmap(jk.rnea)): 1e-12 relative to the torque scale
    scale = max(1.0, s["rnea_humanoid.max_abs_tau"])
    assert s["rnea_humanoid.max_abs_diff_batched_vs_vmap"] < 1e-12 * scale
    assert s["rnea_humanoid.mass_matrix_max_abs_diff_vs_mujoco"] < 1e-8
    assert s["rnea_humanoid.mass_matrix_max_abs_diff_batched_vs_mujoco"] < 1e-8
    m_scale = max(1.0, s["rnea_humanoid.max_abs_mass_matrix"])
    assert s["rnea_humanoid.mass_matrix_max_abs_diff_batched_vs_vmap"] < 1e-12 * m_scale
    assert s["rnea_humanoid.mass_matrix_ratio_vs_mujoco_loop"] == pytest.approx(
        s["rnea_humanoid.mass_matrix_states_per_s_jaxkin"]
        / s["rnea_humanoid.mass_matrix_states_per_s_mujoco_loop"]
    )
    assert s["rnea_humanoid.ratio_vs_mujoco_loop"] == pytest.approx(
        s["rnea_humanoid.states_per_s_jaxkin"] / s["rnea_humanoid.states_per_s_mujoco_loop"]
    )
    if "rnea_humanoid.skipped.pinocchio" not in s:
        assert s["rnea_humanoid.max_abs_diff_vs_pinocchio"] < 1e-8


def test_humanoid_notes_report_the_mass_matrix_ratios(monkeypatch):
    """_humanoid's note line names the batched mass-matrix kernel, the vmapped core and the
    ratios against each peer (from bench_models' keys; a stub result, nothing timed)."""
    import types

    import experiments.bench_models as bm
    from experiments import benchmarks

    P = "rnea_humanoid."
    fake = {
        P + "nv": 27,
        P + "states_per_s_jaxkin": 3.0e5,
        P + "states_per_s_jaxkin_vmap": 1.0e5,
        P + "ratio_vs_mujoco_loop": 2.0,
        P + "mass_matrix_states_per_s_jaxkin": 2.5e5,
        P + "mass_matrix_states_per_s_jaxkin_vmap": 9.0e4,
        P + "mass_matrix_ratio_vs_pinocchio_loop": 1.25,
        P + "mass_matrix_ratio_vs_mujoco_loop": 1.5,
    }
    monkeypatch.setattr(bm, "humanoid_benchmark", lambda **kw: dict(fake))
    b = types.SimpleNamespace(cfg=benchmarks.Config(), summary={}, notes=[], skip=None)
    benchmarks._humanoid(b)
    (line,) = b.notes
    assert "`jaxkin.batched.mass_matrix` 2.5e+05 states/s" in line
    assert "`jit(vmap(jk.mass_matrix))` 9e+04" in line
    assert "pinocchio_loop 1.25x, mujoco_loop 1.5x." in line
    assert b.summary[P + "mass_matrix_ratio_vs_mujoco_loop"] == 1.5
