"""Smoke runs of the pantograph studies: summary keys, files and a few values."""

import dataclasses
import json

import numpy as np
import pytest

from experiments.runner import run_study


def _load(tmp_path, name):
    return json.loads((tmp_path / name / "summary.json").read_text())


@pytest.mark.slow
def test_pantograph_comparison_smoke(tmp_path):
    s = run_study("pantograph_comparison", tmp_path, smoke=True)
    assert s == pytest.approx(_load(tmp_path, "pantograph_comparison"), nan_ok=True)
    for k in (
        "gpi_force_max_ratio_min",
        "gpi_force_max_ratio_max",
        "gpi_torque_max_ratio_min",
        "sensitivity_z_ratio_max",
        "sensitivity_gamma_ratio_max",
        "cow_volume_L_proposed",
        "cow_volume_L_uci",
        "cow_volume_L_kaist",
        "cow_volume_L_uci_ball30",
        "tilt_capability_deg_proposed",
        "tilt_capability_deg_uci",
        "tilt_capability_deg_kaist",
    ):
        assert k in s and np.isfinite(s[k]), k
    assert s["gpi_force_max_ratio_min"] <= s["gpi_force_max_ratio_max"]
    # the proposed device's short links give it the larger payload gains (J ~ 1/length)
    assert s["gpi_force_max_ratio_min"] > 1.0
    # a ball-joint limit can only shrink the rivals' workspaces; F6 only shrinks the proposed one
    assert s["cow_volume_L_uci_ball30"] < s["cow_volume_L_uci"]
    assert s["cow_volume_L_proposed_rrr20"] <= s["cow_volume_L_proposed"]
    assert 0.0 < s["tilt_capability_deg_proposed"] <= 90.0
    out = tmp_path / "pantograph_comparison"
    for f in (
        "axis_indices.png",
        "cow_sections.png",
        "orientation_workspace.png",
        "notes.md",
        "axis_indices_proposed.csv",
        "cow_volumes.csv",
    ):
        assert (out / f).exists(), f


def test_pantograph_design_study_smoke(tmp_path):
    s = run_study("pantograph_design_study", tmp_path, smoke=True)
    assert "cow_argmax_L1_over_L2" in s and np.isfinite(s["cow_argmax_L1_over_L2"])
    assert "cow_argmax_R0_over_R1" in s and np.isfinite(s["cow_argmax_R0_over_R1"])
    assert s["cow_argmax_L1_over_L2"] in (0.5, 1.0, 1.5)
    # (P28) inverse for 20 deg with p_d = 10, t = 5 mm (spec T13: 28.4 mm gives 19.97 deg)
    assert s["selected_rrr_offset_mm"] == pytest.approx(28.356, abs=1e-2)
    assert s["selected_cow_volume_L_rrr"] <= s["selected_cow_volume_L_free"]
    # S4-B at SL1 = 0: (P28) leaves no clearance, so the COW is empty and its indices NaN
    assert s["n_empty_cow"] >= 1
    out = tmp_path / "pantograph_design_study"
    notes = (out / "notes.md").read_text()
    assert "| S1 |" in notes and "Trends" in notes
    assert (out / "design_study.csv").exists() and (out / "design_study.png").exists()


@pytest.mark.slow
def test_pantograph_optimize_smoke(tmp_path):
    s = run_study("pantograph_optimize", tmp_path, smoke=True)
    for k in (
        "n_starts",
        "objective_best",
        "objective_paper",
        "cow_volume_L_best",
        "cow_volume_L_paper",
        "tilt_capability_deg_paper",
        "converged_fraction",
        "feasible_fraction",
        "wall_s",
        "baseline.objective_best",
        "baseline.wall_s",
        "baseline.evaluations",
        "baseline.cow_volume_L",
    ):
        assert k in s and np.isfinite(s[k]), k
    # the objective is normalised by the source's design: computed for it, it is 1
    assert s["objective_paper"] == pytest.approx(1.0, abs=1e-12)
    # the reported optimum passed the exact checks (or says it did not)
    if s["best_exact_ok"]:
        assert s["cow_volume_L_best"] >= s["cow_volume_L_paper"]
        assert s["tilt_capability_deg_best"] >= s["tilt_capability_deg_paper"]
    lo, hi = 40.0, 250.0
    for n in ("L1", "L2", "L3", "R0", "R1"):
        assert lo <= s[f"best_{n}_mm"] <= hi
        assert lo <= s[f"baseline.{n}_mm"] <= hi
    out = tmp_path / "pantograph_optimize"
    for f in ("pareto.png", "pareto.csv", "exact_checks.csv", "optima.csv", "notes.md"):
        assert (out / f).exists(), f


# small surrogate grids: the optimiser's tests compile in seconds
SMALL = dict(
    n_region=3,
    cow_dr_mm=75.0,
    cow_dz_mm=80.0,
    cow_n_phi=1,
    tilt_n_phi=2,
    tilt_n_theta=1,
    tilt_sigma_deg=(0.0,),
)
TOL_FD = 1e-6  # central differences at step 1e-5 in the boxed variables, float64


@pytest.fixture(scope="module")
def small_problem():
    import jax

    jax.config.update("jax_enable_x64", True)
    from experiments import pantograph as P

    cfg = P.OptimizeConfig(**SMALL)
    return P, cfg, P._Problem(cfg, 18.0 * P.DEG)


def test_constrained_objective_gradient_matches_finite_differences(small_problem):
    import jax
    import jax.numpy as jnp

    from jaxkin import optimize

    P, cfg, prob = small_problem
    z0 = prob.z_of(P._lengths_of(P.ph.Design.paper()))
    lam, mu = jnp.array([0.3, 0.2, 0.1]), 20.0

    def al(z):  # the inner loss of the augmented Lagrangian the study minimises
        f, c = prob.f_c(prob.L_of(z))
        return -f + optimize.al_penalty(c, lam, mu)

    g = np.asarray(jax.jit(jax.grad(al))(z0))
    fd = np.zeros(5)
    h = 1e-5
    alj = jax.jit(al)
    for k in range(5):
        e = np.zeros(5)
        e[k] = h
        fd[k] = (float(alj(z0 + e)) - float(alj(z0 - e))) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=TOL_FD)
    assert np.all(np.isfinite(g)) and np.max(np.abs(g)) > 1e-3  # a real, non-zero gradient


@pytest.mark.slow
def test_source_start_ends_feasible_and_surrogates_track_exact(small_problem):
    import jax

    P, cfg, prob = small_problem
    L0 = P._lengths_of(P.ph.Design.paper())
    f0, c0 = jax.jit(prob.f_c)(L0)
    # the source is feasible by construction: every scaled constraint is exactly 0
    np.testing.assert_allclose(c0, 0.0, atol=1e-12)
    assert float(f0) == pytest.approx(1.0, abs=1e-12)

    # the study's own multistart (its AL settings) from the source's design and one random start
    res, levels = P._al_starts(
        dataclasses.replace(cfg, n_starts=1, n_pareto=0), prob, np.asarray(L0)
    )
    r = jax.tree_util.tree_map(lambda x: x[0], res)  # start 0 is the source's design
    assert float(r.max_violation) <= cfg.tol
    assert -float(r.objective) >= 1.0 - 1e-9  # and it did not get worse
    assert np.all(np.isfinite(np.asarray(r.history)))
    # the COW surrogate on the coarse wedge grid is within 25 % of the exact volume
    V_exact = P._exact(
        dataclasses.replace(
            cfg,
            h_mm=20.0,
            tilt_phi_step_deg=30.0,
            tilt_sigma_step_deg=30.0,
            tilt_theta_step_deg=3.0,
        ),
        (prob.off, prob.Rs),
        np.asarray(L0),
    )["cow_volume_L"]
    assert float(prob.ref_sur[0]) * 1e3 == pytest.approx(V_exact, rel=0.25)


def test_smooth_margins_have_the_sign_of_the_exact_checks():
    import jax
    import jax.numpy as jnp

    from jaxkin.mechanisms import pantograph_haptic as ph

    jax.config.update("jax_enable_x64", True)
    d = ph.Design.paper()
    rng = np.random.default_rng(3)
    P = rng.uniform([-0.2, -0.2, 0.1], [0.2, 0.2, 0.4], (400, 3))
    ang = rng.uniform(-0.6, 0.6, (400, 3))
    Rs = np.stack([np.asarray(ph.euler_xyz(*a)) for a in ang])
    kw = dict(theta_lim=20 * np.pi / 180, motor_range=(0.0, np.pi), kappa_min=0.05)
    for opts in ({}, *({k: v} for k, v in kw.items())):
        exact = jax.vmap(lambda p, R: ph.feasible(d, p, R, **opts))(P, Rs)
        marg = jax.vmap(
            lambda p, R: jnp.min(
                jnp.concatenate(list(ph.feasibility_margins(d, p, R, **opts).values()))
            )
        )(P, Rs)
        assert np.array_equal(np.asarray(exact), np.asarray(marg) > 0)
        if not opts:
            assert 0 < int(np.sum(exact)) < 400  # both sides of the boundary are sampled
    # the soft-min is a lower bound of the smallest margin, within t log(K)
    m = ph.feasibility_margins(d, P[0], Rs[0])
    allm = jnp.concatenate(list(m.values()))
    sm = ph.smooth_feasible(d, P[0], Rs[0], temperature=0.01)
    assert (
        float(jnp.min(allm)) - 0.01 * np.log(allm.size) - 1e-12 <= float(sm) <= float(jnp.min(allm))
    )


def test_cow_has_the_d3_symmetry_the_surrogate_grid_uses():
    import jax

    from jaxkin import workspace as ws
    from jaxkin.mechanisms import pantograph_haptic as ph

    d = jax.tree_util.tree_map(np.asarray, ph.Design.paper())
    f = lambda p, R, dd: ph.feasible(dd, p, R)  # noqa: E731
    cow = ws.constant_orientation_workspace(f, d, h=0.02)
    m = cow.mask
    assert m.sum() > 100 and np.array_equal(m, m[:, ::-1, :])  # mirror y -> -y (ys symmetric)
    X, Y, Z = np.meshgrid(cow.xs, cow.ys, cow.zs, indexing="ij")
    pts = np.stack([X[m], Y[m], Z[m]], axis=-1)
    c, s = np.cos(2 * np.pi / 3), np.sin(2 * np.pi / 3)
    rot = pts @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T
    assert np.all(ws.evaluate(f, rot, np.eye(3), d))  # rotated by 120 deg: still feasible


def test_bad_config_key_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="sweeps"):
        run_study("pantograph_design_study", tmp_path, smoke=True, overrides={"sweeps": ["S9"]})
    with pytest.raises(ValueError, match="unknown config key"):
        run_study("pantograph_comparison", tmp_path, smoke=True, overrides={"oz": [1.0]})


def test_closed_form_eigenvalues_match_lapack():
    from experiments import pantograph as P

    rng = np.random.default_rng(5)
    for _ in range(20):
        M = rng.normal(size=(6, 3))
        A = M.T @ M
        np.testing.assert_allclose(P._sym3_eigvals(A), np.linalg.eigvalsh(A), rtol=1e-9, atol=1e-12)
    # repeated eigenvalues stay finite (value exact, gradient finite)
    np.testing.assert_allclose(
        P._sym3_eigvals(np.diag([2.0, 2.0, 5.0])), [2.0, 2.0, 5.0], rtol=1e-6
    )
