"""Spherical-module studies: protocol structural checks (spec 10), the published values of
spec 14, and smoke runs of every study with their summary keys."""

import json
import math

import numpy as np
import pytest

from experiments import spherical as sp
from experiments.runner import load, run_study
from jaxkin.mechanisms import spherical_module as sm

# protocol identities are exact in exact arithmetic; float64 round-off on O(100) N m values
TOL_STRUCT = 1e-9
# time reversal maps sample i to n-1-i exactly (uniform grid with both end points)

DESIGN, SUBJECT = sm.Design.paper(), sm.Subject.paper()


@pytest.fixture(scope="module")
def balance():
    return {
        "pitch": sp.balance_test(DESIGN, SUBJECT, "pitch"),
        "roll": sp.balance_test(DESIGN, SUBJECT, "roll"),
    }


def test_balance_pitch_structure(balance):
    # spec 10.1: dyad 1 holds still, T3 = -T2, rate3 = -rate2; only the n plate torque
    r = balance["pitch"]
    assert np.max(np.abs(r["input_rate_d1"])) < TOL_STRUCT
    assert np.max(np.abs(r["input_torque_d1"])) < TOL_STRUCT
    np.testing.assert_allclose(r["input_torque_d3"], -r["input_torque_d2"], atol=TOL_STRUCT)
    np.testing.assert_allclose(r["input_rate_d3"], -r["input_rate_d2"], atol=TOL_STRUCT)
    assert np.max(np.abs(r["plate_torque_o"])) < TOL_STRUCT
    assert np.max(np.abs(r["plate_torque_a"])) < TOL_STRUCT
    # sampling rule: dt <= 1 ms with both end points
    assert r["t"][0] == 0.0 and r["t"][-1] == 2.0 and np.max(np.diff(r["t"])) <= 1e-3 + 1e-15
    # spec 14: +217.2 -> -217.2 N m (printed digit)
    assert round(float(r["plate_torque_n"][0]), 1) == 217.2
    assert round(float(r["plate_torque_n"][-1]), 1) == -217.2


def test_balance_roll_structure(balance):
    # spec 10.2: T1(t) = -T1(T - t), T3(t) = -T2(T - t); only the o plate torque
    r = balance["roll"]
    np.testing.assert_allclose(r["input_torque_d1"], -r["input_torque_d1"][::-1], atol=TOL_STRUCT)
    np.testing.assert_allclose(r["input_torque_d3"], -r["input_torque_d2"][::-1], atol=TOL_STRUCT)
    assert np.max(np.abs(r["plate_torque_n"])) < TOL_STRUCT
    assert np.max(np.abs(r["plate_torque_o"])) > 100.0


def test_balance_power_identity(balance):
    # spec 13.8: sum_m T_m theta1_dot_m = (G^T T) . omega = (T_in - T_grav) . omega
    for axis, r in balance.items():
        k = "n" if axis == "pitch" else "o"
        _, qd, _ = sp._mods()[2].cubic(r["t"], -math.radians(20), math.radians(20), 2.0)
        np.testing.assert_allclose(
            r["input_power_total"], r[f"plate_torque_{k}"] * np.asarray(qd), atol=1e-8
        )


def test_load_tests_structure_and_published_value():
    # spec 10.3: pitch: T_p,o = T_p,a = 0; roll: only omega_p,o, so n and a powers vanish
    r = sp.load_test(DESIGN, "pitch", "bangbang")
    assert np.max(np.abs(r["subject_torque_o"])) < TOL_STRUCT
    assert np.max(np.abs(r["subject_torque_a"])) < TOL_STRUCT
    assert np.all(r["power_total"] <= TOL_STRUCT)  # paper sign: powers <= 0
    i = int(np.argmin(r["subject_torque_n"]))
    assert round(float(r["subject_torque_n"][i]), 1) == -52.4  # spec 14
    assert abs(r["t"][i] - 1.0) < 1e-9
    r = sp.load_test(DESIGN, "roll", "constvel")
    assert np.max(np.abs(r["power_n"])) < TOL_STRUCT
    assert np.max(np.abs(r["power_a"])) < TOL_STRUCT
    assert np.max(np.abs(r["subject_torque_n"])) > 1e-3  # coupling torques exist in roll
    np.testing.assert_allclose(r["power_total"], r["power_o"], atol=TOL_STRUCT)


def test_cone_variants_kinematics():
    rate = 2 * math.pi / 10
    v2 = sp.cone_test(DESIGN, "v2", rate, dt=1e-3)
    v3 = sp.cone_test(DESIGN, "v3", rate, dt=1e-3)
    v1 = sp.cone_test(DESIGN, "v1", rate, dt=1e-3)
    assert v2["t"][-1] == pytest.approx(10.0)
    # same poses in V2 and V3 (same cond(G)); V1 gets closer to a singularity
    np.testing.assert_allclose(v2["cond_G"], v3["cond_G"], atol=1e-12)
    assert np.max(v1["cond_G"]) > 2 * np.max(v3["cond_G"])
    # V3 total power = T . (rate e_Z) is <= 0
    assert np.all(v3["power_total"] <= 0)
    # ... and 3-fold periodic in psi: the V3 pose at psi + 120 deg is Q R(psi) Q^T with
    # Q = Rz(120 deg), the paper design maps onto itself under Q (dyads permuted) and
    # Q e_Z = e_Z, so T(psi + 120 deg) = Q T(psi) and T . e_Z repeats. 3 x 667 = 2001 poses
    # (the load tests' batch shape: no new compilation)
    _, _, trajectory = sp._mods()
    psi = np.linspace(0.0, 2 * math.pi / 3, 667, endpoint=False)
    psi = (psi[None] + 2 * math.pi / 3 * np.arange(3)[:, None]).ravel()
    R, w, _ = trajectory.cone(psi / rate, math.radians(20.0), rate, "precession")
    w = np.zeros_like(w)
    w[:, 2] = rate  # V3: omega = rate e_Z
    p = sp._damper_series(DESIGN, R, w, 100.0)["power_total"].reshape(3, 667)
    np.testing.assert_allclose(p[1], p[0], atol=TOL_STRUCT)
    np.testing.assert_allclose(p[2], p[0], atol=TOL_STRUCT)
    assert p[0, 0] == pytest.approx(v3["power_total"][0], abs=TOL_STRUCT)  # psi = 0: V3 itself
    assert np.ptp(p) > 1e-3 * np.max(np.abs(p))  # periodic, not trivially constant
    with pytest.raises(ValueError, match="variant"):
        sp.cone_test(DESIGN, "v4", rate)


def test_bad_protocol_arguments():
    with pytest.raises(ValueError, match="axis"):
        sp.balance_test(DESIGN, SUBJECT, "yaw")
    with pytest.raises(ValueError, match="profile"):
        sp.load_test(DESIGN, "pitch", "sine")


def _summary(tmp_path, name):
    s = run_study(name, tmp_path, smoke=True)
    on_disk = json.loads((tmp_path / name / "summary.json").read_text())
    assert set(on_disk) == set(s)
    assert (tmp_path / name / "notes.md").exists()
    assert list((tmp_path / name).glob("*.png"))
    return s


def _check_keys(s, tests, series):
    for t in tests:
        for se in series:
            for st in ("t0", "tend", "min", "max"):
                key = f"{t}.{se}.{st}"
                assert key in s and s[key] is not None and np.isfinite(s[key]), key


def test_study_balance_smoke(tmp_path):
    s = _summary(tmp_path, "spherical_balance")
    _check_keys(s, ["balance_pitch", "balance_roll", "balance_roll_1s"], sp.BALANCE_SERIES)
    assert round(s["balance_pitch.plate_torque_n.t0"], 1) == 217.2
    assert round(s["balance_pitch.plate_torque_n.tend"], 1) == -217.2
    assert abs(s["balance_pitch.input_torque_d1.max"]) < TOL_STRUCT
    # 1-s roll: the same torque from gravity at the ends, larger inertial part and power
    assert s["balance_roll_1s.input_power_d1.max"] > s["balance_roll.input_power_d1.max"]
    assert (tmp_path / "spherical_balance" / "balance_pitch.csv").exists()
    assert (tmp_path / "spherical_balance" / "extremes.csv").exists()


def test_study_load_smoke(tmp_path):
    s = _summary(tmp_path, "spherical_load")
    tests = [f"load_{a}_{p}" for a in ("pitch", "roll") for p in ("bangbang", "cubic", "constvel")]
    _check_keys(s, tests, sp.LOAD_SERIES)
    assert round(s["load_pitch_bangbang.subject_torque_n.min"], 1) == -52.4
    assert s["derived.load_pitch_bangbang.peak_torque_t_s"] == pytest.approx(1.0)
    assert s["derived.load_pitch.peak_ratio_bangbang_to_constvel"] > 1.0
    assert s["load_pitch_cubic.power_total.max"] <= TOL_STRUCT


def test_study_cone_smoke(tmp_path):
    s = _summary(tmp_path, "spherical_cone")
    tests = ["cone_nominal", "cone_paper", "cone_v1_nominal", "cone_v2_nominal"]
    _check_keys(s, tests, sp.LOAD_SERIES)
    # the faster paper rate gives proportionally larger damper torques (T ~ rate)
    ratio = s["cone_paper.subject_torque_a.min"] / s["cone_nominal.subject_torque_a.min"]
    assert ratio == pytest.approx(10.0 / 9.8, rel=1e-3)  # sampled extremes: grid offsets


def test_study_workspace_smoke(tmp_path):
    s = _summary(tmp_path, "spherical_workspace")
    for key in ("workspace_20", "workspace_35"):
        assert s[f"{key}.cond.min"] >= 1.0
        assert s[f"{key}.reachable.min"] == 1.0
        assert 0 < s[f"{key}.inv_cond.min"] <= 1.0
    assert s["workspace_35.cond.max"] >= s["workspace_20.cond.max"]


# central finite differences of the twist-angle objective (float64, O(1) values): step and
# agreement (truncation ~ h^2 |third derivative|, round-off ~ eps |f| / h)
FD_STEP = 1e-6
TOL_FD = 1e-6


@pytest.mark.slow  # ~50 s on 2 busy cores: compiles the objective, its gradient and the checks
def test_optimize_gradient_matches_finite_differences():
    # the optimiser's gradient (autodiff through soft min, soft max and the penalties) at the
    # source's design, against central differences of the same objective
    import jax
    import jax.numpy as jnp

    _, cfg, _, _ = load("spherical_optimize", smoke=True)
    prob = sp._alpha_problem(cfg)
    x = jnp.asarray(prob.x_paper)
    ev = prob.evaluate(x, 1.0)
    bound = cfg.torque_bound_factor * float(ev["peak_input_torque_Nm"])
    f = jax.jit(lambda z: prob.objective(z, bound))
    g = np.asarray(jax.jit(jax.grad(lambda z: prob.objective(z, bound)))(x))
    fd = np.array(
        [
            (float(f(x.at[i].add(FD_STEP))) - float(f(x.at[i].add(-FD_STEP)))) / (2 * FD_STEP)
            for i in range(4)
        ]
    )
    np.testing.assert_allclose(g, fd, atol=TOL_FD)
    assert np.max(np.abs(g)) > 1e-3  # the source's design is not stationary
    # the smooth terms bound the exact ones (soft min/max with 'sum' normalisation)
    ex = jax.jit(lambda z: prob.exact(z, bound))(x)
    assert float(ex["softmin_inv_cond_frobenius"]) <= float(ex["worst_inv_cond_frobenius"])
    assert float(ex["softmax_torque_ratio"]) >= float(ex["peak_input_torque_Nm"]) / bound
    assert bool(sp._exact_feasible(cfg, ex, bound))  # the source's design meets the constraints
    # twist angles where no workspace pose is reachable (D_m = 0 everywhere; found by the DE
    # baseline): the objective was -inf ("best"), now finite and no better than the source's,
    # with a finite gradient
    a_bad = jnp.radians(jnp.array([74.055, 53.477, 129.679, 52.475]))
    f_bad = float(jax.jit(lambda a: prob.objective_alpha(a, bound))(a_bad))
    assert np.isfinite(f_bad) and f_bad > float(f(x))
    g_bad = jax.jit(jax.grad(lambda a: prob.objective_alpha(a, bound)))(a_bad)
    assert np.all(np.isfinite(np.asarray(g_bad)))


@pytest.mark.slow  # large compilations (gradient of the vmapped objective, exact check, DE batch)
def test_study_optimize_smoke(tmp_path):
    s = _summary(tmp_path, "spherical_optimize")
    _, cfg, _, _ = load("spherical_optimize", smoke=True)
    assert s["paper.alpha0_deg"] == pytest.approx(45.0)
    assert s["paper.alpha1_deg"] == pytest.approx(90.0)
    for i in range(4):
        assert np.isfinite(s[f"optimum.alpha{i}_deg"])
        assert np.isfinite(s[f"baseline.alpha{i}_deg"])
    assert s["n_starts"] == cfg.n_starts
    assert s["paper.exact_feasible"]
    # the best exactly-feasible optimum is no worse than the source's design (start 0 is one)
    assert s["optimum.exact_feasible"]
    assert s["objective_best"] <= s["objective_paper"] + 1e-12
    assert s["objective_best"] == pytest.approx(s["optimum.objective"], rel=1e-12)
    for k in ("converged_fraction", "feasible_fraction", "converged_feasible_fraction"):
        assert 0.0 <= s[k] <= 1.0
    assert s["feasible_fraction"] >= 1.0 / cfg.n_starts
    # exact re-check: the conservative smooth terms bound the exact ones at both optima
    for name in ("optimum", "baseline"):
        assert s[f"{name}.softmin_inv_cond_frobenius"] <= s[f"{name}.worst_inv_cond_frobenius"]
        ratio = s[f"{name}.peak_input_torque_Nm"] / s["torque_bound_Nm"]
        assert s[f"{name}.softmax_torque_ratio"] >= ratio
    # the baseline: same wall-time budget, its own evaluations counted
    assert s["baseline.method"] == "scipy.optimize.differential_evolution"
    assert s["baseline.evaluations"] >= cfg.de_popsize * 4
    # stopped at the budget, or earlier when its population converged
    assert s["baseline.budget_s"] > 0
    stopped = s["baseline.wall_s"] >= s["baseline.budget_s"]
    assert stopped == (s["baseline.stopped_by"] == "budget")
    assert s["baseline.budget_s"] == pytest.approx(cfg.de_time_factor * s["wall_s"])
    assert np.isfinite(s["baseline.objective_best"])
    assert s["evaluations"] == cfg.n_starts * (cfg.steps + 1)
    optima = (tmp_path / "spherical_optimize" / "optima.csv").read_text().splitlines()
    assert len(optima) == cfg.n_starts + 1
    # the paper design's peak input torque, recomputed by the balance protocol (balance_test,
    # input_torque_parts) at the optimisation's samples: pitch and roll, n_balance samples each
    q0, q1 = (math.radians(a) for a in cfg.balance_q_deg)
    dt = cfg.balance_T / (cfg.n_balance - 1)
    peak = 0.0
    for axis in ("pitch", "roll"):
        r = sp.balance_test(DESIGN, SUBJECT, axis, cfg.balance_T, q0, q1, dt)
        assert r["t"].size == cfg.n_balance
        peak = max(peak, *(np.max(np.abs(r[f"input_torque_d{m}"])) for m in (1, 2, 3)))
    assert s["paper.peak_input_torque_Nm"] == pytest.approx(peak, rel=TOL_STRUCT)
    assert s["torque_bound_Nm"] == pytest.approx(cfg.torque_bound_factor * peak, rel=TOL_STRUCT)
