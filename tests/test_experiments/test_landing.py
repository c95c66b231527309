"""The landing studies run in smoke mode and write their summaries."""

import json

import numpy as np
import pytest

from experiments.runner import run_study


@pytest.mark.slow
def test_landing_impulses_smoke(tmp_path):
    s = run_study("landing_impulses", tmp_path, smoke=True)
    for p in ("straight", "bent"):
        for c in ("free", "locked"):
            for j in ("external", "hip", "knee", "ankle"):
                assert np.isfinite(s[f"{p}.{c}.{j}_impulse_Ns"])
                assert np.isfinite(s[f"{p}.{c}.sticking.{j}_impulse_Ns"])
            # with free joints only the light foot is stopped: far below the locked value
        assert s[f"{p}.locked.external_impulse_Ns"] > 20 * s[f"{p}.free.external_impulse_Ns"]
    assert (tmp_path / "landing_impulses" / "impulses_bar.png").exists()
    assert json.loads((tmp_path / "landing_impulses" / "summary.json").read_text())


@pytest.mark.slow
def test_landing_simulation_smoke(tmp_path):
    s = run_study("landing_simulation", tmp_path, smoke=True)
    for p in ("straight", "bent"):
        for k in ("min_stability_index_phase34", "final_stability_index", "heel_impulse_Ns"):
            assert s[f"{p}.{k}"] is not None and np.isfinite(s[f"{p}.{k}"])
        for j in ("hip", "knee", "ankle"):
            assert s[f"{p}.peak_torque_Nm.{j}"] > 0
            assert s[f"{p}.peak_torque_to_limit.{j}"] == pytest.approx(
                s[f"{p}.peak_torque_Nm.{j}"] / s[f"torque_limit_Nm.{j}"]
            )
        assert s[f"{p}.min_stability_index_phase34"] <= s[f"{p}.final_stability_index"]
        # the source's Fig. 7c/8c: both postures settle at the end of phase 4 (free joints)
        assert s[f"{p}.finite"] and s[f"{p}.final_stability_index"] >= 0.99
        # the sensitivity table ran and contains the default
        assert s[f"sensitivity.default.{p}.final_stability_index"] == pytest.approx(
            s[f"{p}.final_stability_index"], rel=1e-9
        )
    # the source's ordering: the straight posture varies more early on
    assert s["straight_varies_more_early"]
    assert (tmp_path / "landing_simulation" / "landing_bent_free.png").exists()
    notes = (tmp_path / "landing_simulation" / "notes.md").read_text()
    assert "cannot be followed" in notes and "Sensitivity" in notes


@pytest.mark.slow
def test_landing_optimization_smoke(tmp_path):
    s = run_study("landing_optimization", tmp_path, smoke=True)
    for k in ("best.objective", "straight.objective", "bent.objective", "locked.best.objective"):
        assert np.isfinite(s[k])
    assert s["best.objective"] > 0 and s["locked.best.objective"] > s["best.objective"]
    assert 10.0 <= s["best.foot_deg"] <= 50.0
    # feasibility of the final starts: a fraction, and a best feasible objective when any is
    for pre in ("", "locked."):
        assert 0.0 <= s[pre + "feasible_fraction"] <= 1.0
        assert s[pre + "n_feasible"] == round(s[pre + "feasible_fraction"] * s["n_starts"])
        bf = s[pre + "best_feasible.objective"]
        assert (bf is None) == (s[pre + "n_feasible"] == 0)
        if bf is not None:
            assert bf >= s[pre + "best.objective"]
            assert s[pre + "best_feasible.min_stability_index_phase34"] >= 0.2
        # the gradient-free baseline: the same objective, de_time_factor x the gradient's time
        assert s[pre + "baseline.method"] == "scipy.optimize.differential_evolution"
        assert s[pre + "baseline.budget_s"] == pytest.approx(0.1 * s[pre + "wall_s"])
        assert np.isfinite(s[pre + "baseline.objective_best"])
        assert s[pre + "baseline.evaluations"] >= s[pre + "baseline.popsize_rows"]
        assert 10.0 <= s[pre + "baseline.foot_deg"] <= 50.0
        assert isinstance(s[pre + "baseline.feasible"], bool)
    assert (tmp_path / "landing_optimization" / "pareto.png").exists()


def test_landing_mujoco_rigid_limits_match_the_closed_forms(tmp_path):
    """MuJoCo with the joints removed (locked) or passive (free), frictionless and sticking:
    the toe's normal impulse to the end of compression within 1 % of the closed forms."""
    s = run_study("landing_mujoco", tmp_path, smoke=True)
    for joints in ("free", "locked"):
        for contact in ("frictionless", "sticking"):
            pre = f"{joints}.{contact}."
            cf = s[f"closed_form.{pre}toe_normal_impulse_Ns"]
            mj = s[f"mujoco.{pre}toe_normal_impulse_Ns"]
            assert abs(mj - cf) <= 0.01 * cf, (pre, mj, cf)
            # momentum: m dv_com + m g t = the summed contact force over the compression
            P = s[f"mujoco.{pre}contact_impulse_z_Ns"]
            assert s[f"mujoco.{pre}momentum_residual_Ns"] <= 1e-3 * P
            # the soft contact rebounds a little (the closed form has e = 0)
            assert 0 <= s[f"mujoco.{pre}restitution"] < 0.5
    assert (
        s["closed_form.locked.frictionless.toe_normal_impulse_Ns"]
        > 20 * (s["closed_form.free.frictionless.toe_normal_impulse_Ns"])
    )
    for kp in (0.0, 1e6):  # the servo illustration ran
        assert np.isfinite(s[f"servo.kp_{kp:g}.toe_impulse_window_Ns"])
    assert (tmp_path / "landing_mujoco" / "mujoco_impulse.png").exists()


# forward-mode and reverse-mode gradients of the same smooth function: float64 round-off
TOL_FWD_REV = 1e-13


def test_forward_mode_gradient_equals_jax_grad():
    """The landing optimisation's gradient wrapper: value, jax.grad, vmap and jit as the plain
    function's (a closed form with the landing objective's shape: (4,) -> ())."""
    import jax
    import jax.numpy as jnp

    from experiments.landing import forward_mode_gradient

    jax.config.update("jax_enable_x64", True)

    def f(a):
        return jnp.sin(a[0]) * jnp.exp(a[1] * a[2]) + a[3] ** 3 / (1.0 + a[0] ** 2)

    g = forward_mode_gradient(f)
    A = jnp.asarray(np.random.default_rng(3).uniform(-1.0, 1.0, (16, 4)))
    v1, g1 = jax.jit(jax.vmap(jax.value_and_grad(g)))(A)
    v0, g0 = jax.vmap(jax.value_and_grad(f))(A)
    np.testing.assert_allclose(np.asarray(v1), np.asarray(v0), rtol=TOL_FWD_REV)
    np.testing.assert_allclose(np.asarray(g1), np.asarray(g0), rtol=TOL_FWD_REV, atol=TOL_FWD_REV)
