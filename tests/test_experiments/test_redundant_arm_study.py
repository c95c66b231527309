"""Study redundant_arm: a smoke run writes the summary keys of spec 10 with sane values."""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest

from experiments.redundant_arm import e6_problem
from experiments.runner import load, run_study
from jaxkin.mechanisms import redundant_arm as ra

# central differences of the E6 objective (O(1) values) with h = 1e-6 m: O(h^2) truncation
# (curvatures up to ~1e2 / m^2 near the penalties) + O(eps / h) round-off
TOL_E6_FD, H_E6 = 1e-6, 1e-6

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
    # E6 multistart: start 0 is the study's single run (the source's geometry), so the best
    # exactly-feasible start is no worse than it when start 0 is feasible
    _, cfg, _, _ = load("redundant_arm", smoke=True)
    assert s["e6_n_starts"] == cfg.e6_starts
    assert s["e6_evaluations"] == cfg.e6_starts * (cfg.e6_iterations + 1)
    for k in ("e6_converged_fraction", "e6_feasible_fraction"):
        assert 0.0 <= s[k] <= 1.0
    rows = np.genfromtxt(out / "e6_optima.csv", delimiter=",", names=True)
    assert rows.size == cfg.e6_starts
    np.testing.assert_allclose(rows["objective"][0], s["e6_objective_final"], rtol=1e-9)
    if rows["exact_feasible"][0]:
        assert s["e6_objective_best"] <= s["e6_objective_final"] + 1e-12
    assert s["e6_objective_best"] == pytest.approx(rows["objective"][s["e6_best_start"]])
    # the exact min over the grid is >= the smooth ('sum') min of every capability
    assert s["e6_best_exact_worst_mean"] >= s["e6_best_smooth_worst_mean"] - 1e-12
    assert s["e6_baseline.method"] == "scipy.optimize.differential_evolution"
    assert s["e6_baseline.evaluations"] >= cfg.e6_de_popsize * s["e6_n_variables"]
    assert s["e6_baseline.budget_s"] > 0
    stopped = s["e6_baseline.wall_s"] >= s["e6_baseline.budget_s"]
    assert stopped == (s["e6_baseline.stopped_by"] == "budget")
    assert s["e6_baseline.budget_s"] == pytest.approx(cfg.e6_de_time_factor * s["e6_wall_s"])
    assert np.isfinite(s["e6_baseline.objective_best"])
    # E6 constrained (augmented Lagrangian): counts, exact re-check, the baseline beside it
    assert s["e6_al.n_starts"] == cfg.e6_al_starts
    assert s["e6_al.evaluations"] == cfg.e6_al_starts * cfg.e6_al_outer * (cfg.e6_al_inner + 1)
    for k in ("e6_al.converged_fraction", "e6_al.feasible_fraction"):
        assert 0.0 <= s[k] <= 1.0
    al = np.genfromtxt(out / "e6_al_optima.csv", delimiter=",", names=True)
    assert al.size == cfg.e6_al_starts
    assert s["e6_al.objective_best"] == pytest.approx(al["objective"][s["e6_al.best_start"]])
    # the shifts are boxed: the exact shift check holds for every start by construction
    assert np.all(al["max_shift_m"] <= cfg.e6_max_shift + 1e-12)
    assert s["e6_al.objective_start0_final"] == pytest.approx(al["objective"][0])
    if al["exact_feasible"][0]:  # the best feasible start is no worse than start 0
        assert s["e6_al.objective_best"] <= al["objective"][0] + 1e-12
    assert isinstance(s["e6_al.source_exact_feasible"], bool)
    assert s["e6_al.baseline.budget_s"] == pytest.approx(cfg.e6_de_time_factor * s["e6_al.wall_s"])
    assert s["e6_al.baseline.evaluations"] >= cfg.e6_de_popsize * s["e6_n_variables"]
    on_disk = json.loads((out / "summary.json").read_text())
    assert set(on_disk) == set(s)
    for f in ("maps.csv", "sizing.csv", "stats.csv", "notes.md", "maps_joint.png", "maps_hand.png"):
        assert (out / f).exists(), f


def test_config_errors():
    with pytest.raises(ValueError, match="step_deg"):
        load("redundant_arm", overrides={"step_deg": -1.0})
    with pytest.raises(ValueError, match="unknown config key"):
        load("redundant_arm", overrides={"stepdeg": 1.0})


@pytest.mark.slow  # ~35 s: compiles the E6 objective and its gradient (12 postures, 6 legs)
def test_e6_design_gradient_matches_finite_differences():
    # E6 follows jax.grad of its objective w.r.t. the attachment points: check it against central
    # differences along random directions, at the study's start and at a displaced geometry where
    # the shift penalty (moves > e6_max_shift) is active
    _, cfg, _, _ = load("redundant_arm", smoke=True)
    base = ra.Design.paper("redundant4", workspace_deg=(cfg.theta1_deg, cfg.theta2_deg))
    objective, geom0, _, _ = e6_problem(ra, cfg, base)
    value = jax.jit(lambda g: objective(g)[0])
    grad = jax.jit(jax.grad(lambda g: objective(g)[0]))
    rng = np.random.default_rng(7)

    def along(g, v, t):
        return jax.tree_util.tree_map(lambda x, d: x + t * d, g, v)

    def random_dir():
        return jax.tree_util.tree_map(lambda x: rng.normal(size=np.shape(x)), geom0)

    far = along(geom0, random_dir(), 0.1)
    for g in (geom0, far):
        grads = grad(g)
        for _ in range(2):
            v = random_dir()
            ad = sum(
                float(np.sum(np.asarray(a) * b))
                for a, b in zip(jax.tree_util.tree_leaves(grads), jax.tree_util.tree_leaves(v))
            )
            fd = (float(value(along(g, v, H_E6))) - float(value(along(g, v, -H_E6)))) / (2 * H_E6)
            assert abs(fd - ad) <= TOL_E6_FD * max(1.0, abs(ad)), (fd, ad)
