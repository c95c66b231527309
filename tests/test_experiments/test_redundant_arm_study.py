"""Study redundant_arm: a smoke run writes the summary keys of spec 10 with sane values."""

from __future__ import annotations

import dataclasses
import json

import jax
import numpy as np
import pytest

from experiments.redundant_arm import _e6_feasible, e6_problem, e6_solver
from experiments.runner import load, run_study
from jaxkin.mechanisms import redundant_arm as ra

# central differences of the E6 objective and constraints (O(1) values) in the normalised
# variables y (1 = 0.15 m) with h = 1e-6: O(h^2) truncation (curvatures up to ~1e3 from the
# soft min / max temperatures, 1 % and 1 mm) + O(eps / h) round-off
TOL_E6_FD, H_E6 = 1e-6, 1e-6
# a feasible start stays feasible: the final largest smooth constraint <= the solver's tolerance
TOL_E6_FEAS = 1e-3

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
    # E6 constrained optimisation (augmented Lagrangian): counts, exact re-check, the baseline
    _, cfg, _, _ = load("redundant_arm", smoke=True)
    assert s["e6_al.n_starts"] == cfg.e6_starts
    assert s["e6_al.evaluations"] == cfg.e6_starts * cfg.e6_outer * (cfg.e6_inner + 1)
    # 8 lever arms with a sign at the source (4 single-joint legs, 2 two-joint legs) + 6 ratios
    assert s["e6_al.n_constraints"] == 14
    for k in (
        "e6_al.converged_fraction",
        "e6_al.feasible_fraction",
        "e6_al.smooth_feasible_fraction",
        "e6_al.converged_feasible_fraction",
    ):
        assert 0.0 <= s[k] <= 1.0
    assert s["e6_al.converged_feasible_fraction"] <= min(
        s["e6_al.converged_fraction"], s["e6_al.feasible_fraction"]
    )
    al = np.genfromtxt(out / "e6_al_optima.csv", delimiter=",", names=True)
    assert al.size == cfg.e6_starts
    assert s["e6_al.objective_best"] == pytest.approx(al["objective"][s["e6_al.best_start"]])
    assert s["e6_objective_final"] == s["e6_al.objective_best"]
    # the shifts are projected onto the box: the exact shift check holds for every start
    assert np.all(al["max_shift_m"] <= cfg.e6_max_shift + 1e-12)
    assert s["e6_al.objective_start0_final"] == pytest.approx(al["objective"][0])
    if al["exact_feasible"][0]:  # the best feasible start is no worse than start 0
        assert s["e6_al.objective_best"] <= al["objective"][0] + 1e-12
    if s["e6_al.best_exact_feasible"]:
        assert s["e6_al.objective_best"] == pytest.approx(s["e6_al.optima_objective_min"])
    # the conservative smooth constraints: smooth-feasible (within e6_tol) implies exactly feasible
    smooth_ok = al["max_violation"] <= 0.0
    assert np.all(al["exact_feasible"][smooth_ok] == 1.0)
    assert isinstance(s["e6_al.source_exact_feasible"], bool)
    assert s["baseline.method"].startswith("scipy.optimize.differential_evolution")
    assert s["baseline.budget_s"] == pytest.approx(cfg.e6_de_time_factor * s["e6_al.wall_s"])
    stopped = s["baseline.wall_s"] >= s["baseline.budget_s"]
    assert stopped == (s["baseline.stopped_by"] == "budget")
    assert s["baseline.evaluations"] >= cfg.e6_de_popsize * s["e6_n_variables"]
    assert np.isfinite(s["baseline.objective_best"])
    assert s["e6.winner"] in (
        "augmented_lagrangian",
        "differential_evolution",
        "tie",
        "neither (no exactly feasible optimum)",
    )
    on_disk = json.loads((out / "summary.json").read_text())
    assert set(on_disk) == set(s)
    for f in ("maps.csv", "sizing.csv", "stats.csv", "notes.md", "maps_joint.png", "maps_hand.png"):
        assert (out / f).exists(), f


def test_config_errors():
    with pytest.raises(ValueError, match="step_deg"):
        load("redundant_arm", overrides={"step_deg": -1.0})
    with pytest.raises(ValueError, match="unknown config key"):
        load("redundant_arm", overrides={"stepdeg": 1.0})


@pytest.fixture(scope="module")
def e6_smoke():
    _, cfg, _, _ = load("redundant_arm", smoke=True)
    base = ra.Design.paper("redundant4", workspace_deg=(cfg.theta1_deg, cfg.theta2_deg))
    return cfg, e6_problem(ra, cfg, base)


@pytest.mark.slow  # ~40 s: compiles the E6 objective, constraints and their VJP (12 postures)
def test_e6_gradient_matches_finite_differences(e6_smoke):
    # E6 follows the VJP of f and c w.r.t. the normalised attachment coordinates: check f and a
    # random combination of the constraints against central differences along random
    # directions, at the source's design (y = 0) and at a displaced design inside the box
    cfg, prob = e6_smoke
    d = prob.z0.size
    rng = np.random.default_rng(7)
    m = len(prob.lever_index) + 6
    wc = rng.normal(size=m)

    def scalar(y):
        f, c = prob.fc(y)
        return jax.numpy.stack([f, c @ wc])

    value = jax.jit(scalar)
    jac = jax.jit(jax.jacrev(scalar))
    for y in (np.zeros(d), 0.5 * rng.uniform(-1.0, 1.0, d)):
        J = np.asarray(jac(y))
        assert np.all(np.isfinite(J))
        for _ in range(2):
            v = rng.normal(size=d)
            ad = J @ v
            fd = (np.asarray(value(y + H_E6 * v)) - np.asarray(value(y - H_E6 * v))) / (2 * H_E6)
            np.testing.assert_allclose(fd, ad, rtol=0, atol=TOL_E6_FD * max(1.0, np.abs(ad).max()))


@pytest.mark.slow  # ~60 s: compiles the constraint batch and the E6 solver (12 postures)
def test_e6_feasible_start_stays_feasible(e6_smoke):
    # from a start inside the (conservative smooth) feasible set the augmented Lagrangian ends
    # feasible, exactly on the grid too, and no worse than the start
    cfg, prob = e6_smoke
    d = prob.z0.size
    rng = np.random.default_rng(3)
    Y = np.concatenate([np.zeros((1, d)), 0.5 * rng.uniform(-1.0, 1.0, (63, d))])
    fc = jax.jit(jax.vmap(prob.fc))
    f, c = (np.asarray(x) for x in fc(Y))
    ok = np.nonzero(np.max(c, axis=1) <= -0.01)[0]  # strictly inside, by 1 % of the units
    assert ok.size, "no feasible start among 64 random designs (half the box)"
    y0 = Y[ok[np.argmin(f[ok])]]
    solve = jax.jit(e6_solver(prob, dataclasses.replace(cfg, e6_outer=3, e6_inner=5)))
    r = solve(y0)
    assert float(r.max_violation) <= TOL_E6_FEAS
    assert float(r.objective) <= float(np.min(f[ok])) + TOL_E6_FEAS
    ex = jax.jit(prob.exact)(np.asarray(r.params))
    assert bool(_e6_feasible(cfg, ex))
