"""The public API inventory and its fuzz table: every public function has an entry; bad input
gives finite results or a ValueError naming the argument (hypothesis picks the mutations)."""

import importlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from .fuzz_examples import EXAMPLES, TODO_FAILURES
from .fuzz_table import (
    KNOWN_FAILURES,
    TABLE,
    Covered,
    Fuzz,
    Pending,
    campaign,
    classify,
    entry_mutations,
    failure_key,
)
from .inventory import public_functions
from .pending_names import PENDING

_FUNCS = public_functions()
_FUZZ = sorted(k for k, e in TABLE.items() if isinstance(e, Fuzz))
_FAST = [k for k in _FUZZ if not TABLE[k].heavy]  # the fast suite's share (heavy: slow campaign)


def test_every_public_function_has_an_entry():
    missing = sorted(set(_FUNCS) - set(TABLE))
    assert not missing, f"public functions without a fuzz-table entry: {missing}"
    stale = sorted(set(TABLE) - set(_FUNCS))
    assert not stale, f"fuzz-table entries of no public function: {stale}"
    assert all(isinstance(e, Fuzz | Covered | Pending) for e in TABLE.values())
    assert all(e.reason for e in TABLE.values() if isinstance(e, Pending))
    # pending_names.PENDING is exactly the Pending entries (it only shrinks as examples pass)
    assert {k for k, e in TABLE.items() if isinstance(e, Pending)} == set(PENDING)
    assert set(TODO_FAILURES) <= set(PENDING) and set(TODO_FAILURES) <= set(EXAMPLES)


def test_valid_examples_give_finite_results():
    for key in _FAST:
        e = TABLE[key]
        out = classify(
            _FUNCS[key],
            e.example(),
            "-",
            True,
            positional=e.positional,
            nan_ok=e.nan_ok,
            flagged=e.flagged,
            raises=e.raises,
        )
        assert out == "finite", (key, out)


@settings(
    max_examples=60,
    deadline=None,  # each call has classify's SIGALRM limit
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(key=st.sampled_from(_FAST), data=st.data())
def test_bad_input_is_finite_or_named(key, data):
    entry = TABLE[key]
    muts = entry_mutations(entry)
    arg, label, bad, fin = data.draw(st.sampled_from(muts))
    kw = {**entry.example(), arg: bad}
    out = classify(
        _FUNCS[key],
        kw,
        arg,
        fin,
        positional=entry.positional,
        alias=entry.alias,
        nan_ok=entry.nan_ok,
        flagged=entry.flagged,
        raises=entry.raises,
    )
    if out.startswith("FAIL"):
        assert failure_key(key, arg, label) in KNOWN_FAILURES, out


@pytest.mark.slow
def test_full_fuzz_campaign_matches_known_failures():
    fig = campaign()
    found = {f.split(": FAIL")[0] for f in fig["failures"]}
    assert found == KNOWN_FAILURES, sorted(found ^ KNOWN_FAILURES)
    assert fig["inputs_tried"] > 800


# ----------------------------------------------------------------------------- regressions
# bugs the fuzzing found, fixed at the entry of the functions (jaxkin.numerics.real_array)


def test_trajectory_profiles_name_bad_arguments():
    from jaxkin import trajectory

    t = np.linspace(0.0, 1.0, 5)
    with pytest.raises(ValueError, match="q0 must be a real array"):
        trajectory.cubic(t, None, 1.0, 1.0)  # was TypeError from inside JAX
    with pytest.raises(ValueError, match="q1 must broadcast with t"):
        trajectory.quintic(t, 0.0, np.zeros(2), 1.0)
    with pytest.raises(ValueError, match=r"T must broadcast with t, q0 and q1"):
        trajectory.bang_bang(t, 0.0, 1.0, np.ones(2))
    # one duration / start rate per coordinate broadcasts (zmp.landing passes v0 per task axis)
    q, qd, _ = trajectory.quintic(0.3, np.zeros(2), np.ones(2), 1.0, np.array([0.5, -0.5]))
    assert q.shape == (2,) and np.all(np.isfinite(np.asarray(qd)))
    with pytest.raises(ValueError, match="t_a must be a real array"):
        trajectory.trapezoid(t, 0.0, 1.0, 1.0, t_a="0.1")
    with pytest.raises(ValueError, match="rate must be a real array"):
        trajectory.cone(t, 0.3, 1j)
    q, qd, qdd = jax.jit(trajectory.cubic)(t, 0.0, 1.0, 1.0)  # still traceable
    np.testing.assert_allclose(q[-1], 1.0, rtol=0, atol=1e-12)


def test_zmp_impact_and_numerics_name_bad_arguments():
    from impact import external
    from jaxkin import numerics, smoothing
    from zmp import nullspace

    zmp_mod = importlib.import_module("zmp.zmp")  # the package exports a function zmp

    with pytest.raises(ValueError, match=r"force must be a real array of shape \(3,\)"):
        zmp_mod.zmp_from_wrench(np.zeros(0), np.zeros(3))  # was IndexError
    with pytest.raises(ValueError, match="moment must be"):
        zmp_mod.zmp_from_planar_wrench(np.array([1.0, 700.0]), "3")
    with pytest.raises(ValueError, match="G must be a square"):
        nullspace.small_solve(np.ones((2, 2, 2)), np.ones(2))  # was silent inf
    with pytest.raises(ValueError, match="damping must be"):
        nullspace.damped_pinv(np.ones((1, 3)), damping=np.zeros(0))  # was IndexError
    with pytest.raises(ValueError, match="qd_minus must be"):
        external.contact_impulse(np.eye(2), np.eye(2), None)  # was an unpacking ValueError
    with pytest.raises(ValueError, match="fs_hz must be a positive finite number"):
        smoothing.butterworth_filtfilt(np.zeros(50), 6.0, np.inf)  # was OverflowError
    with pytest.raises(ValueError, match="fc_hz must be a real array"):
        smoothing.transfer_function(np.ones(2), None)
    with pytest.raises(ValueError, match=r"tiny must be a real array of shape \(\)"):
        numerics.guard(np.ones(3), np.ones(2))
    with pytest.raises(ValueError, match="x must be a real array"):
        numerics.real_array([1.0, [2.0]], "x")


def test_spatial_names_bad_arguments():
    from jaxkin import spatial

    with pytest.raises(ValueError, match=r"v must be a real array of shape \(6,\)"):
        spatial.crm(np.zeros((2, 6)))  # was a silently wrong 6x6 of the first rows
    with pytest.raises(ValueError, match=r"R must be a real array of shape \(3, 3\)"):
        spatial.log_so3(np.eye(3)[:, :2])  # was IndexError
    with pytest.raises(ValueError, match="R must be a real array"):
        spatial.matrix_to_quat(np.eye(3) + 0j)  # was a complex result
    with pytest.raises(ValueError, match="angle must be a real array"):
        spatial.rot_axis(np.array([0.0, 0.0, 1.0]), None)  # was TypeError
    with pytest.raises(ValueError, match=r"r must be a real array of shape \(2,\)"):
        spatial.planar_xlt(np.zeros(0))  # was IndexError
    with pytest.raises(ValueError, match="b must broadcast"):
        spatial.safe_div(np.ones(3), np.ones(2))
    with pytest.raises(ValueError, match="a must be a real array"):
        spatial.rotx("0.3")
    # still traceable (shape/dtype checks only), values unchanged, int input promoted
    w = np.array([0.3, -0.2, 0.5])
    R = jax.jit(spatial.exp_so3)(w)
    np.testing.assert_allclose(jax.jit(spatial.log_so3)(R), w, rtol=0, atol=1e-6)
    np.testing.assert_allclose(spatial.rotz(0), np.eye(3), rtol=0, atol=0)
    Xs = jax.vmap(spatial.xlt)(np.stack([w, -w]))
    np.testing.assert_allclose(Xs[1], spatial.xlt(-w), rtol=0, atol=0)


def test_mjcf_readers_name_bad_arguments():
    pytest.importorskip("mujoco")
    from jaxkin.io import mjcf

    for bad in (None, "<mujoco/>", np.eye(3)):
        with pytest.raises(ValueError, match="mjmodel must be a mujoco.MjModel"):
            mjcf.rigid_body_only(bad)  # was AttributeError
        with pytest.raises(ValueError, match="mjmodel must be a mujoco.MjModel"):
            mjcf.from_mjmodel(bad)


def test_configuration_names_bad_arguments():
    import jaxkin as jk
    from jaxkin import configuration as cfg

    from .fuzz_table import _QFB, _VFB, _free_ball

    m = _free_ball()
    with pytest.raises(ValueError, match="model must be a jaxkin.Model"):
        cfg.integrate(None, _QFB, _VFB)  # was AttributeError
    with pytest.raises(ValueError, match="q must be a real array"):
        cfg.integrate(m, "abc", _VFB)  # was TypeError from jnp.asarray
    with pytest.raises(ValueError, match="dt must be a scalar"):
        cfg.integrate(m, _QFB, _VFB, dt=np.ones(2))
    with pytest.raises(ValueError, match=r"q must be a real array of shape \(4,\)"):
        cfg.quat_log(np.zeros(3))  # was IndexError-free garbage
    with pytest.raises(ValueError, match="angle must be a real array"):
        cfg.random_configuration(m, jax.random.PRNGKey(0), angle="1")  # was ValueError of float
    with pytest.raises(ValueError, match="distance must be > 0 and finite"):
        cfg.random_configuration(m, jax.random.PRNGKey(0), distance=np.inf)
    with pytest.raises(ValueError, match="key must be a jax.random key"):
        cfg.random_configuration(m, None)  # was TypeError
    # unchanged values: difference inverts integrate
    q1 = cfg.integrate(m, _QFB, _VFB, 0.5)
    np.testing.assert_allclose(cfg.difference(m, _QFB, q1), 0.5 * _VFB, rtol=0, atol=1e-6)
    assert jk.random_configuration is cfg.random_configuration


def test_core_model_functions_name_bad_arguments():
    """Entry checks of the Model-taking core (found by the fuzz examples of fuzz_examples.py)."""
    import jaxkin as jk
    from jaxkin import dynamics, kinematics

    from .fuzz_examples import _F3, _Q3, _QD3, _QDD3, chain3

    m = chain3()
    with pytest.raises(ValueError, match="model must be a jaxkin.Model"):
        jk.rnea(None, _Q3, _QD3, _QDD3)  # was AttributeError
    with pytest.raises(ValueError, match="model must be a jaxkin.Model"):
        jk.mass_matrix(None, _Q3)  # was AttributeError ('NoneType' has no attribute 'simple')
    with pytest.raises(ValueError, match="model must be a jaxkin.Model"):
        jk.forward_kinematics(None, _Q3)
    with pytest.raises(ValueError, match="q must be a real array"):
        jk.point_jacobian(m, "abc", 2)  # was TypeError from inside JAX
    with pytest.raises(ValueError, match="qd must be a real array"):
        jk.kinetic_energy(m, _Q3, _QD3 + 1j)
    with pytest.raises(ValueError, match=r"qdd must have shape \(nv,\)"):
        jk.rnea(m, _Q3, _QD3, _QDD3[:2])
    with pytest.raises(ValueError, match="qdd must be a real array"):
        jk.rnea(m, _Q3, _QD3, None)  # was TypeError ('NoneType' object is not subscriptable)
    with pytest.raises(ValueError, match=r"point must be a real array of shape \(3,\)"):
        jk.point_position(m, _Q3, 2, np.zeros(2))  # was TypeError from dot_general
    with pytest.raises(ValueError, match="body must be an integer index"):
        jk.point_velocity(m, _Q3, _QD3, np.ones(2), np.zeros(3))  # was a silent broadcast
    with pytest.raises(ValueError, match="f_ext must be a real array"):
        jk.rnea(m, _Q3, _QD3, _QDD3, "abc")
    with pytest.raises(ValueError, match="tau must have shape"):
        jk.forward_dynamics(m, _Q3, _QD3, np.zeros(2), _F3)  # was TypeError from the solve
    with pytest.raises(ValueError, match=r"base_acceleration must be a real array of shape \(6,\)"):
        kinematics.body_motion(m, _Q3, _QD3, _QDD3, np.zeros(3))
    with pytest.raises(ValueError, match=r"origin must be a real array of shape \(3,\)"):
        kinematics.joint_frame(None, None, np.eye(3), None, np.array([0.0, 0.0, 1.0]), 0.3, True)
    with pytest.raises(ValueError, match="R_parent and p_parent"):
        kinematics.joint_frame(np.eye(3), None, np.eye(3), np.zeros(3), np.eye(3)[2], 0.3, True)
    with pytest.raises(ValueError, match=r"q must be a real array of shape \(\)"):
        kinematics.joint_frame(None, None, np.eye(3), np.zeros(3), np.eye(3)[2], np.ones(2), True)
    with pytest.raises(ValueError, match=r"V must be a real array of shape \(6,\)"):
        dynamics.body_force(1.0, np.zeros(3), np.eye(3), np.zeros(3), np.zeros(6))
    with pytest.raises(ValueError, match=r"R must be a real array of shape \(3, 3\)"):
        dynamics.world_inertia(1.0, np.zeros(3), np.eye(3), None, np.zeros(3))
    with pytest.raises(ValueError, match="timestep must be a positive finite number"):
        jk.export.to_mjcf(m, timestep=-0.001)
    with pytest.raises(ValueError, match="model must be a jaxkin.Model"):
        jk.export.to_osim(None)
    # values unchanged, still traceable; integer coordinates are promoted to floats
    tau = jax.jit(lambda q: jk.rnea(m, q, _QD3, _QDD3))(_Q3)
    np.testing.assert_allclose(tau, jk.rnea(m, _Q3, _QD3, _QDD3), rtol=0, atol=1e-12)
    R, p = jk.forward_kinematics(m, np.zeros(3, dtype=np.int32))
    np.testing.assert_allclose(R[0], np.eye(3), rtol=0, atol=0)
    assert jnp_dtype_is_float(p)


def jnp_dtype_is_float(x):
    return np.issubdtype(np.asarray(x).dtype, np.floating)


def test_zmp_and_impact_model_functions_name_bad_arguments():
    from impact import internal
    from zmp import nullspace

    from .fuzz_examples import _Q3, _QD3, _QDD3, chain3

    zmp_mod = importlib.import_module("zmp.zmp")
    m = chain3()
    with pytest.raises(ValueError, match="qdd must be a real array"):
        zmp_mod.zmp(m, _Q3, _QD3, None)  # was TypeError
    with pytest.raises(ValueError, match="q must be a real array"):
        zmp_mod.zmp(m, _Q3 + 1j, _QD3, _QDD3)  # was a ValueError naming 'force'
    with pytest.raises(ValueError, match="J must be a 2-D"):
        nullspace.resolve(np.ones((2, 2, 3)), np.zeros(2), np.zeros(2))  # named 'A' before
    with pytest.raises(ValueError, match=r"udd must be a real array of shape \(2,\)"):
        nullspace.resolve(np.ones((2, 3)), np.zeros(2), np.zeros(0))  # was TypeError
    with pytest.raises(ValueError, match="hz must be a real array"):
        nullspace.zmp_constraint(
            *(np.ones(2),) * 4,
            np.ones((2, 3)),
            np.ones((2, 3)),
            np.ones(2),
            None,
            np.ones((2, 3)),
            0.0,
            9.81,
        )  # was TypeError
    with pytest.raises(ValueError, match="contact_point must be a real array"):
        internal.contact_wrench(m, _Q3, 2, np.ones(3), "abc")  # was a ValueError of float()
    with pytest.raises(ValueError, match=r"contact_impulse must be a real array"):
        internal.joint_impulses(m, _Q3, _QD3, 2, None)
    with pytest.raises(ValueError, match="model must be a jaxkin.Model"):
        internal.joint_impulses(None, _Q3, _QD3, 2, np.ones(3))


def test_mechanism_entry_checks_name_bad_arguments():
    from jaxkin.mechanisms import landing_body as lb
    from jaxkin.mechanisms import pantograph_haptic as ph
    from jaxkin.mechanisms import redundant_arm as ra
    from jaxkin.mechanisms import spherical_module as sm

    d = sm.Design()
    with pytest.raises(ValueError, match="R must"):
        sm.ik(d, np.eye(3) + 0j)  # was a complex result
    with pytest.raises(ValueError, match="omega must"):
        sm.dyad_joint_rates(d, np.eye(3), "abc")
    dp = ph.Design()
    p, R, _ = ph.reference_pose(dp)
    with pytest.raises(ValueError, match="p must be a real array"):
        ph.ik(dp, None, R)  # was ValueError of jnp.array(None)
    with pytest.raises(ValueError, match="branch must be 0"):
        ph.ik(dp, p, R, np.zeros(2))  # was the ambiguous truth value of an array
    with pytest.raises(ValueError, match="q must be a real array"):
        lb.link_directions("abc")
    with pytest.raises(ValueError, match="q must be a real array"):
        ra.kic(ra.Design.paper("redundant4"), np.array([0.3, 1.5]) + 1j)


def test_indices_kic_capacity_optimize_name_bad_arguments():
    """Entry checks added for the fuzz examples of indices, kic, capacity and optimize."""
    from jaxkin import capacity, indices, kic, optimize

    J = np.array([[1.0, 0.2, 0.0], [0.0, 1.0, 0.3], [0.1, 0.0, 1.0]])
    with pytest.raises(ValueError, match="J must be a real array"):
        indices.condition_number(None)  # was TypeError from svd
    with pytest.raises(ValueError, match="J must be a non-empty 2-D matrix"):
        indices.manipulability(np.zeros(0))  # was TypeError (svd rank)
    with pytest.raises(ValueError, match="n_lin must be an int"):
        indices.split_jacobian(J, None)  # was TypeError ('<' with None)
    with pytest.raises(ValueError, match="n_lin must be an int"):
        indices.sensitivity(J, np.eye(2), np.nan)  # was a message naming E's shape
    with pytest.raises(ValueError, match=r"mask must have the shape of values \(3,\)"):
        indices.global_average(np.ones(3), mask=np.ones(2, bool))  # was a broadcasting error
    with pytest.raises(ValueError, match="values must be a non-empty"):
        indices.global_min_max(np.zeros(0))
    G, H = np.eye(2), np.zeros((2, 2, 2))
    with pytest.raises(ValueError, match="G must be a real array"):
        kic.inverse("abc", H)  # was TypeError from inside JAX
    with pytest.raises(ValueError, match=r"yd must be a real array of shape \(2,\)"):
        kic.quadratic(H, np.zeros(0))  # was an einsum ValueError
    with pytest.raises(ValueError, match=r"to match G_xy \(2, 1\)"):
        kic.chain_rule(G, H, np.ones((2, 1)), H)  # named H_xy only
    with pytest.raises(ValueError, match=r"tau_g must be a real array of shape \(2,\)"):
        kic.embed(np.eye(2), H, np.zeros(1), G, H)  # was TypeError from dot_general
    with pytest.raises(ValueError, match="I_qq must have shape"):
        kic.operational_space(np.eye(3), H, np.zeros(2), G, H)  # named I (transfer's name)
    with pytest.raises(ValueError, match="residual must be a callable"):
        kic.implicit(None, np.zeros(1), np.zeros(1))  # was TypeError
    GA, tg = np.ones((2, 4)), np.zeros(4)
    with pytest.raises(ValueError, match="limit must be a scalar or have shape"):
        capacity.actuator_margins(tg, np.ones(3))  # was a broadcasting error
    with pytest.raises(ValueError, match="valid must be a real array"):
        capacity.load_capacity(GA, tg, 1.0, valid=None)  # was TypeError from where
    with pytest.raises(ValueError, match=r"tau_g must have shape \(3,\) to match G_Au"):
        capacity.load_capacity(np.ones((2, 3)), tg, 1.0)
    with pytest.raises(ValueError, match="F_req must be a real array"):
        capacity.size_load(GA, tg, None)  # was TypeError
    with pytest.raises(ValueError, match=r"W must be a real array of shape \(2, 2\)"):
        capacity.pencil_eigen(np.eye(2), np.eye(1))  # was a non-finite result
    with pytest.raises(ValueError, match="temperature must be a positive finite number"):
        optimize.soft_min(np.ones(3), 0)  # was a silent NaN
    with pytest.raises(ValueError, match="x must have at least one entry"):
        optimize.soft_max(np.zeros(0))  # was a silent -inf
    with pytest.raises(ValueError, match="lo must broadcast"):
        optimize.box(np.zeros(3), np.zeros(2), 1.0)  # was TypeError from mul
    with pytest.raises(ValueError, match=r"lam must have the shape of c \(3,\)"):
        optimize.al_penalty(np.zeros(3), np.zeros(2), 1.0)
    with pytest.raises(ValueError, match="params0 must be a real array"):
        optimize.minimize(lambda p: (p**2).sum(), "abc", None, 3)  # was TypeError
    # traced arguments still pass (checks on shapes and dtypes only)
    f = jax.jit(lambda t: optimize.soft_min(jnp_ones3() * t, t))
    np.testing.assert_allclose(f(0.5), 0.5, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        jax.jit(indices.inverse_condition_number)(np.diag([2.0, 1.0])), 0.5, rtol=0, atol=1e-15
    )


def jnp_ones3():
    import jax.numpy as jnp

    return jnp.ones(3)


def test_mechanism_landing_workspace_testing_name_bad_arguments():
    from jaxkin import testing, workspace
    from jaxkin.io import markers
    from jaxkin.mechanisms import haptic_rivals as hr
    from jaxkin.mechanisms import landing_body as lb
    from jaxkin.mechanisms import pantograph_haptic as ph
    from jaxkin.mechanisms import redundant_arm as ra
    from zmp import landing

    dp = ph.Design()
    p, R, alpha = ph.reference_pose(dp)
    theta = ph.reference_theta()
    with pytest.raises(ValueError, match="max_iter must be an int"):
        ph.fk(dp, theta, max_iter=None)  # was a message naming closure.newton's n_steps
    with pytest.raises(ValueError, match=r"motor_range must be \(lo, hi\)"):
        ph.feasibility(dp, p, R, motor_range=np.zeros(1))  # was an unpacking ValueError
    with pytest.raises(ValueError, match="temperature must be a positive finite number"):
        ph.smooth_feasible(dp, p, R, temperature=0)  # was a silent NaN
    with pytest.raises(ValueError, match=r"Q must be a real array of shape \(3, 3\)"):
        ph.assembly_mode(dp, alpha, np.zeros((2, 3)))  # was IndexError
    with pytest.raises(ValueError, match="gamma must be a real array"):
        ph.euler_xyz(0.1, 0.2, None)  # named spatial's 'a'
    with pytest.raises(ValueError, match="theta_lim, p_d and t must broadcast"):
        ph.rrr_offset_for_limit(np.ones(2), np.ones(3), 0.005)  # was a scan carry TypeError
    hd = hr.Design()
    hp, hR = hr.reference_pose(hd)
    with pytest.raises(ValueError, match="m_L must be a real array"):
        hr.feasibility(hd, hp, hR, m_L=None)  # was TypeError
    d = lb.Design.paper()
    with pytest.raises(ValueError, match=r"toe must be a real array of shape \(2,\)"):
        lb.toe_chain(d, np.zeros(0))  # was IndexError
    with pytest.raises(ValueError, match="psi_ft must be a real array"):
        lb.ankle_chain_to_q(d, np.zeros(3), psi_ft="abc")
    with pytest.raises(ValueError, match="design must be a landing_body.Design"):
        lb.chain_points(None, "toe", np.zeros(4))  # was AttributeError
    with pytest.raises(ValueError, match="w must be a"):
        lb.planar_wrench(np.zeros(0))  # was IndexError
    da = ra.Design.paper("redundant4")
    with pytest.raises(ValueError, match="body must be 0"):
        ra.point_kic(da, np.array([0.3, 1.5]), np.ones(2), np.zeros(2))  # ambiguous truth value
    with pytest.raises(ValueError, match="leg must be a redundant_arm.Leg"):
        ra.leg_kic(da, np.array([0.3, 1.5]), None)  # was AttributeError
    with pytest.raises(ValueError, match="step_deg must be a real array"):
        ra.workspace_grid(da, step_deg="abc")  # was TypeError
    with pytest.raises(ValueError, match="F_req must be a real array"):
        ra.sizing_at(da, np.array([0.3, 1.5]), F_req=None)  # was TypeError
    with pytest.raises(ValueError, match="step_deg must be a finite number > 0"):
        ra.equivalent_lever(da.legs, da.workspace, 1.1, step_deg=np.nan)  # numpy arange error
    with pytest.raises(ValueError, match="legs must be a tuple of redundant_arm.Leg"):
        ra.equivalent_lever(None, da.workspace)  # was TypeError ('NoneType' not iterable)
    with pytest.raises(ValueError, match="posture must be a posture name"):
        landing.toe_impact(d, None)  # named lb's name_or_angles
    with pytest.raises(ValueError, match="drop_height must be a positive finite height"):
        landing.toe_impact(d, "bent", drop_height=-1.0)  # was a silent NaN (sqrt)
    with pytest.raises(ValueError, match="mu must be a real array"):
        landing.toe_impact(d, "bent", mu=np.zeros(0))  # was TypeError from mul
    with pytest.raises(ValueError, match="steps must be 4 positive integers"):
        landing.simulate(d, "bent", steps=None)  # was TypeError ('NoneType' not iterable)
    with pytest.raises(ValueError, match="sigma must be a real array"):
        workspace.tilt_torsion_matrix(0.1, 0.2, None)
    with pytest.raises(ValueError, match="lo must be a real array"):
        workspace.grid_axes(None, 1.0, 0.1)  # was TypeError
    with pytest.raises(ValueError, match="projected must be"):
        workspace.tilt_reach(np.ones((2, 2, 3), bool), np.zeros(3))  # was a silent NaN
    with pytest.raises(ValueError, match="fn must be a callable"):
        workspace.evaluate(None, np.zeros((2, 3)), np.eye(3))
    with pytest.raises(ValueError, match="mask must be a 1-D boolean array"):
        markers.gaps(np.ones((2, 3), bool))
    with pytest.raises(ValueError, match="nb must be an int"):
        testing.random_tree(0, None)  # was TypeError
    with pytest.raises(ValueError, match="rng must be a numpy.random.Generator"):
        testing.random_rotation(None)  # was AttributeError
    # valid calls unchanged
    assert markers.gaps(np.array([False, True, True, False, True])) == [(1, 2), (4, 4)]
    np.testing.assert_allclose(workspace.grid_axes(0.0, 0.2, 0.1), [0.0, 0.1, 0.2], atol=1e-15)


def test_closure_and_smoothing_name_bad_arguments():
    from jaxkin import closure, smoothing

    def res(q, x, params):
        return x - 0.5 * q[:1]

    chain = closure.ClosedChain(res, n_q=1, n_x=1)
    with pytest.raises(ValueError, match="q must be a real array"):
        closure.solve(chain, None)  # was a ValueError of jnp.asarray(None)
    with pytest.raises(ValueError, match="chain must be a jaxkin.closure.ClosedChain"):
        closure.tree_coordinates(None, np.zeros(1), np.zeros(1))  # was AttributeError
    with pytest.raises(ValueError, match="x0 must be a real array"):
        closure.newton_solve(res, np.zeros(1), "abc", None, 4)  # was TypeError
    with pytest.raises(ValueError, match="x0 must have shape"):
        closure.newton(res, np.zeros(1), np.zeros(0))  # was IndexError
    t = np.linspace(0.0, 1.0, 30)
    y = np.sin(2 * np.pi * t)
    with pytest.raises(ValueError, match="t must be strictly increasing"):
        smoothing.spline_fit(np.round(t), y, 1e-6)  # was a silent NaN (repeated times)
    with pytest.raises(ValueError, match="y must be a real array"):
        smoothing.smooth(t, "abc", 6.0)  # was TypeError from inside JAX
    with pytest.raises(ValueError, match="fc_hz must be"):
        smoothing.butterworth_smooth(t, y, None)  # was TypeError from float()
    with pytest.raises(ValueError, match="p must be a real array"):
        smoothing.spline_fit(t, y, np.ones(2))  # was TypeError from mul


def test_gait_marker_and_frame_functions_name_bad_arguments():
    from jaxkin.mechanisms.gait_chain import frames, markers

    p = np.array([0.0, 0.1, 0.9])
    with pytest.raises(ValueError, match="wand must be a real array"):
        markers.chord_joint_centre(p, None, p + 0.1, 0.05)  # was a ValueError of jnp.asarray
    with pytest.raises(ValueError, match=r"lateral must be a \(\.\.\., 3\) point array"):
        markers.chord_joint_centre(p, p - 0.1, p[:2], 0.05)  # was TypeError from sub
    with pytest.raises(ValueError, match="R_pelvis must be a"):
        markers.hip_joint_centre_harrington(np.eye(2), p, 0.24, 0.15, "left")  # einsum error
    with pytest.raises(ValueError, match="leg_length must be"):
        markers.hip_joint_centre_davis(np.eye(3), p, 0.85, 0.24, 0.007, "left")  # IndexError
    with pytest.raises(ValueError, match="asis, kne and ank"):
        markers.leg_length_from_markers(np.full((2, 3), np.nan), np.ones((2, 3)), np.ones((2, 3)))
    with pytest.raises(ValueError, match="marker_leg_length must be"):
        markers.subject_measures({"height_m": 1.6}, marker_leg_length=(0.85,))  # IndexError
    with pytest.raises(ValueError, match="R must be a"):
        frames.orthonormalize(np.zeros(3))  # was an svd TypeError
    # one medio-lateral direction for a batch of landmarks broadcasts (was a stack ValueError)
    P = np.array([[0.0, 0.1, 0.9], [0.01, 0.1, 0.9]])
    R = frames.segment_frame(P, P - np.array([0.0, 0.0, 0.4]), np.array([0.0, 1.0, 0.0]))
    assert R.shape == (2, 3, 3)
    np.testing.assert_allclose(np.asarray(R[0]), np.eye(3), rtol=0, atol=1e-12)


def test_gait_anthropometry_names_bad_arguments():
    from jaxkin.mechanisms.gait_chain import anthropometry as an

    with pytest.raises(ValueError, match=r"ell must be a real array of shape \(3,\)"):
        an.inertia_about_com(5.0, np.zeros(2), 0.4, 0.3, 0.3, 0.1)  # was TypeError (dot)
    with pytest.raises(ValueError, match=r"I must be a real array of shape \(3, 3\)"):
        an.merge_point_mass(5.0, np.zeros(3), np.eye(2), 1.0, np.ones(3))  # was TypeError (add)


def test_gait_and_spline_degenerate_inputs():
    """Found by the fuzzer (int-dtype and None mutations): a zero-length segment, p = 0, None
    designs and segment dicts."""
    from jaxkin import smoothing
    from jaxkin.mechanisms.gait_chain import anthropometry as an
    from jaxkin.mechanisms.gait_chain import design as gd
    from jaxkin.mechanisms.gait_chain import events, frames

    I0 = an.inertia_about_com(5.0, np.zeros(3), 0.0, 0.3, 0.3, 0.1)  # was NaN (ell / 0)
    np.testing.assert_array_equal(np.asarray(I0), np.zeros((3, 3)))
    g = jax.grad(
        lambda L: an.inertia_about_com(5.0, jnp.stack([0.0 * L, 0.0 * L, -L]), L, 0.3, 0.3, 0.1)[
            0, 0
        ]
    )
    assert np.isfinite(float(g(0.0)))
    with pytest.raises(ValueError, match="L must be >= 0"):
        an.inertia_about_com(5.0, np.zeros(3), -0.1, 0.3, 0.3, 0.1)
    t = np.linspace(0.0, 1.0, 12)
    with pytest.raises(ValueError, match="p must be a finite smoothing parameter > 0"):
        smoothing.spline_fit(t, np.sin(t), 0.0)  # was NaN (singular normal equations)
    with pytest.raises(ValueError, match="design must be a gait_chain Design"):
        gd.segment_parameters(None)
    with pytest.raises(ValueError, match="segments must be a segment mapping"):
        events.align_walking_direction(None)
    with pytest.raises(ValueError, match="static_left must be a segment mapping"):
        frames.static_geometry(None)
    seg = {k: np.eye(3) for k in ("R_UB", "R_TH", "R_SH", "R_FT")} | {"O_UB": np.zeros(3)}
    with pytest.raises(ValueError, match="batched must be True or False"):
        frames.check_segments(seg, batched=None)


def test_gait_dynamics_plates_events_design_name_bad_inputs():
    """Issue 17, the gait_chain entries once in fuzz_examples.TODO_FAILURES: each input below
    failed (the fuzzer's label and the old error in the comment); now a ValueError names it."""
    from jaxkin.mechanisms.gait_chain import design as gd
    from jaxkin.mechanisms.gait_chain import dynamics as gy
    from jaxkin.mechanisms.gait_chain import events, frames, plates

    d = gd.design_from_geometry()
    with pytest.raises(ValueError, match="x must be a real array"):
        gd.check_shape("abc", (3,), "x")  # string: TypeError of jnp.asarray
    with pytest.raises(ValueError, match=r"v must be a point or vector of shape \(\.\.\., 3\)"):
        gd.mirror_y(np.zeros(2))  # one element short: TypeError (mul)
    with pytest.raises(ValueError, match="height must be a real array"):
        gd.design_from_geometry(height=None)  # ValueError of jnp.array not naming height
    seg_args = dict(
        EXAMPLES["jaxkin.mechanisms.gait_chain.design.design_from_segment_params"].example()
    )
    seg_args.pop("body_mass")
    with pytest.raises(ValueError, match="masses must be > 0"):
        gd.design_from_segment_params(**{**seg_args, "masses": -seg_args["masses"]})  # NaN rho
    with pytest.raises(ValueError, match="inertias must be >= 0"):
        gd.design_from_segment_params(**{**seg_args, "inertias": -seg_args["inertias"] - 1})
    with pytest.raises(ValueError, match="p_knee must be a nonzero"):  # int dtype: rounds to 0
        gd.design_from_segment_params(**{**seg_args, "p_knee": np.zeros(3, np.int32)})
    with pytest.raises(ValueError, match="p_toe must be a real array"):
        gd.design_from_segment_params(**{**seg_args, "p_toe": None})  # was NaN (norm of None)
    with pytest.raises(ValueError, match=r"body_mass must have shape \(\)"):
        gd.design_from_segment_params(**seg_args, body_mass=np.ones(2))  # TypeError of float()
    q = np.array([0.1, 0.0, 0.9, 0.05, -0.02, 0.1, 0.3, 0.05, -0.1, -0.5, 0, 0, 0.2, 0.05, 0.1])
    g, c = np.array([10.0, -5.0, 600.0]), np.array([0.1, 0.05, 0.0])
    with pytest.raises(ValueError, match="qd must be a real array"):
        gy.inverse_dynamics_sample(d, q, "abc", q, g, c)  # string: TypeError of jnp.asarray
    with pytest.raises(ValueError, match="x must be a real array"):
        gy.anatomical(None)
    with pytest.raises(ValueError, match="grf must have a last axis of 3"):
        gy.mirror_state(q, g[:2], c, 0.1)  # TypeError (mul)
    qs = np.stack([q] * 4)
    with pytest.raises(ValueError, match=r"cop must have shape \(4, 3\)"):
        gy.joint_loads(d, qs, qs, qs, np.stack([g] * 4), np.zeros((4, 2)))  # error inside vmap
    with pytest.raises(ValueError, match="design must be a gait_chain Design"):
        gy.inverse_dynamics(None, qs, qs, qs, np.stack([g] * 4), np.stack([c] * 4))
    with pytest.raises(ValueError, match=r"surface must have shape \(\)"):
        plates.plate_to_ground(-g, np.zeros(3), surface=np.zeros(2))  # stack error
    with pytest.raises(ValueError, match="threshold must be a real array"):
        plates.plate_series_to_ground(-np.stack([g] * 3), np.zeros((3, 3)), threshold=None)
    with pytest.raises(ValueError, match=r"free_moment must have shape \(\)"):
        plates.ground_to_plate(g, c, np.zeros(2))  # TypeError (mul)
    with pytest.raises(ValueError, match="design must be a gait_chain Design"):
        plates.ground_wrench(None, g, c)  # AttributeError
    with pytest.raises(ValueError, match="n must be an int >= 2"):
        events.normalize_cycle(np.linspace(0, 1, 5), np.ones(5), 0.1, 0.9, n=np.nan)
    with pytest.raises(ValueError, match="t_start must be a real array"):
        events.normalize_cycle(np.linspace(0, 1, 5), np.ones(5), None, 0.9)  # TypeError float()
    with pytest.raises(ValueError, match="threshold must be a real array"):
        events.gait_events(np.linspace(0, 1, 5), np.ones(5), threshold="abc")  # UFuncTypeError
    with pytest.raises(ValueError, match="toe_x must be a real array"):
        events.zeni_events(np.linspace(0, 1, 5), np.ones(5), "abc", np.ones(5))
    with pytest.raises(ValueError, match=r"grf must have shape \(\.\.\., 3\)"):
        events.rotate_about_z(np.pi, None, np.zeros((4, 2)))  # dot_general TypeError
    with pytest.raises(ValueError, match="angle must be a real array"):
        events.rotate_about_z(np.ones(2))  # concatenate TypeError
    P = np.tile([0.0, 0.1, 0.9], (4, 1))
    with pytest.raises(ValueError, match="KJC must be a real array"):  # was named D
        frames.segments_from_landmarks(P, np.stack([np.eye(3)] * 4), P, None, P, P, P)
    with pytest.raises(ValueError, match="TOE must have the shape of O_UB"):
        frames.segments_from_landmarks(P, np.stack([np.eye(3)] * 4), P, P, P, P[None], P)
    # the checks keep valid input valid: a turn by pi about z maps (x, y, z) -> (-x, -y, z)
    _, g2, c2, _ = events.rotate_about_z(np.pi, None, g, c)
    np.testing.assert_allclose(np.asarray(g2), [-10.0, 5.0, 600.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(c2), [-0.1, -0.05, 0.0], rtol=0, atol=1e-12)


def test_squat_closure_capacity_rival_findings():
    """Issue 17, the rest of fuzz_examples.TODO_FAILURES (the fuzzer's label in each comment)."""
    from jaxkin import capacity, closure, kic
    from jaxkin.mechanisms import haptic_rivals as hr
    from jaxkin.mechanisms import landing_body as lb
    from zmp import landing

    d = lb.Design.paper()
    phi = np.asarray(lb.q_to_ankle_chain(np.asarray(lb.posture(d, "bent"))))
    with pytest.raises(ValueError, match="design must be a landing_body.Design"):
        landing.squat(None, phi)  # None: AttributeError (astype)
    with pytest.raises(ValueError, match="depth must be a real array"):
        landing.squat(d, phi, depth=None)  # None: TypeError (unary -)
    with pytest.raises(ValueError, match="down_time must be > 0"):
        landing.squat(d, phi, down_time=0)  # int dtype (0.5 -> 0): named T, not down_time
    with pytest.raises(ValueError, match="steps must be 2 positive integers"):
        landing.squat(d, phi, steps=(20,))  # one element short: IndexError
    with pytest.raises(ValueError, match="phi0 must be a real array"):
        landing.squat(d, "abc")

    def res(q, x, params):
        return jnp.stack([x[0] - params * jnp.sin(q[0]) - 0.1 * x[0] ** 3])

    q, x0 = np.array([0.4]), np.zeros(1)
    with pytest.raises(ValueError, match="params must be None or a pytree of real numeric"):
        closure.newton(res, q, x0, "abc")  # string: TypeError inside the residual
    with pytest.raises(ValueError, match="params must be None or a pytree of real numeric"):
        closure.newton_solve(res, q, x0, 0.5 + 1j, 8)  # complex: named A (the step's matrix)
    with pytest.raises(ValueError, match=r"residual must return shape \(1,\).*params \(2,\)"):
        closure.newton_solve(res, q, x0, np.ones(2), 8)  # extra batch axis: dot_general error
    with pytest.raises(ValueError, match=r"residual\(q, x0, params\) fails for q \(0,\)"):
        closure.newton(res, np.zeros(0), x0, 0.5)  # empty q: IndexError inside the residual
    chain = closure.ClosedChain(res, n_q=1, n_x=1)
    with pytest.raises(ValueError, match="params must be None or a pytree of real numeric"):
        closure.solve(chain, q, "abc")
    with pytest.raises(ValueError, match=r"residual must return shape \(1,\).*params \(0,\)"):
        kic.implicit(res, q, np.array([0.2]), np.zeros(0))  # empty: jacfwd shape error
    x = closure.newton(res, q, x0, 0.5).x  # the checks keep valid input valid
    np.testing.assert_allclose(float(res(q, x, 0.5)[0]), 0.0, rtol=0, atol=1e-12)

    # capacity: an all-zero G_Au / I_Au (the int-dtype mutation) is +inf by design, now flagged
    tg, lim = np.array([100.0, -50.0, 20.0, 10.0]), np.full(4, 3000.0)
    r = capacity.load_capacity(np.zeros((2, 4)), tg, lim)
    assert np.isposinf(float(r.value)) and not bool(r.bounded)
    assert not np.any(np.asarray(r.binds)) and np.all(np.isposinf(np.asarray(r.per_actuator)))
    G = np.array([[0.5, -0.2, 0.3, 0.1], [0.1, 0.4, -0.2, 0.3]])
    r = capacity.acceleration_capacity(G.T, tg, lim)
    assert bool(r.bounded) and np.all(np.asarray(r.binds)) and np.isfinite(float(r.value))
    G[:, 1] = 0.0  # actuator 1 never binds: its +inf is flagged, the index stays finite
    r = capacity.load_capacity(G, tg, lim)
    assert bool(r.bounded) and np.asarray(r.binds).tolist() == [True, False, True, True]
    # the zonogon of all-zero generators is the point {0}: inradius 0 (was +inf)
    v, n = capacity.zonogon_load_capacity(np.zeros((4, 2)), -lim, lim)
    assert float(v) == 0.0 and np.all(np.isfinite(np.asarray(n)))

    # rival Jacobian by the IK at an unreachable pose (p rounded to 0): zeros and a flag, not NaN
    dr = hr.Design()
    p, R = hr.reference_pose(dr)
    J0, ok0 = hr.jacobian_ik(dr, np.zeros(3), np.asarray(R))
    assert not bool(ok0) and np.all(np.asarray(J0) == 0.0)
    g = jax.grad(lambda z: jnp.sum(hr.jacobian_ik(dr, jnp.stack([0 * z, 0 * z, z]), R)[0]))
    assert np.isfinite(float(g(0.0)))  # the double where keeps the NaN out of the gradient
    J1, ok1 = hr.jacobian_ik(dr, p, R)
    J = np.asarray(hr.jacobian(dr, p, R))
    assert bool(ok1)
    np.testing.assert_allclose(np.asarray(J1), J, rtol=0, atol=1e-9 * np.abs(J).max())


def test_spline_evaluate_names_bad_arguments():
    """spline_evaluate was Pending (no example); its first fuzz run found these."""
    from jaxkin import smoothing

    t = np.linspace(0.0, 1.0, 12)
    fit = smoothing.spline_fit(t, np.sin(t), 1e-6, order=3)
    x = np.linspace(0.1, 0.9, 5)
    with pytest.raises(ValueError, match="fit must be the dict returned by spline_fit"):
        smoothing.spline_evaluate(None, x)  # TypeError: not subscriptable
    with pytest.raises(ValueError, match="x must be a real array"):
        smoothing.spline_evaluate(fit, "abc")  # ValueError of jnp.asarray not naming x
    with pytest.raises(ValueError, match=r"nder must be an int in 0\.\.3"):
        smoothing.spline_evaluate(fit, x, None)  # TypeError ('<=' with None)
    with pytest.raises(ValueError, match=r"nder must be an int in 0\.\.3"):
        smoothing.spline_evaluate(fit, x, np.array([2, 2]))  # ambiguous truth value
    s, ds = smoothing.spline_evaluate(fit, x, np.int32(1))  # a numpy int is an int
    np.testing.assert_allclose(np.asarray(s), np.sin(x), rtol=0, atol=1e-3)
    np.testing.assert_allclose(np.asarray(ds), np.cos(x), rtol=0, atol=2e-2)


def test_multistart_and_best_of_name_bad_arguments():
    """multistart / best_of were Pending (no example); their first fuzz run found these."""
    import optax

    from jaxkin import optimize

    def loss(x):
        return jnp.sum((x - 1.0) ** 2)

    with pytest.raises(ValueError, match="starts must be a pytree of real arrays"):
        optimize.multistart(loss, None, optax.adam(0.1), 5)  # vmap's own ValueError
    with pytest.raises(ValueError, match="starts must be a real array"):
        optimize.multistart(loss, "abc", optax.adam(0.1), 5)  # TypeError (not a JAX type)
    with pytest.raises(ValueError, match="starts must have one leading start axis"):
        optimize.multistart(loss, {"a": np.zeros((2, 3)), "b": np.zeros((3, 3))}, optax.adam(0.1))
    with pytest.raises(ValueError, match="result must be a multistart OptResult"):
        optimize.best_of(None)  # AttributeError
    r = optimize.multistart(loss, np.stack([np.zeros(3), np.full(3, 0.9)]), optax.adam(0.1), 5)
    _, best, k = optimize.best_of(r)
    assert int(k) == 1 and float(best) == float(np.min(np.asarray(r.best_loss)))


def test_augmented_lagrangian_names_bad_arguments():
    """augmented_lagrangian was Pending (no example); its first fuzz run found these (39)."""
    import optax

    from jaxkin import optimize

    def fun(x):
        return jnp.sum((x - 1.0) ** 2), jnp.stack([x[0] - 0.5])

    x0, opt = np.array([0.3, -0.2, 0.5]), optax.adam(0.1)
    with pytest.raises(ValueError, match="outer must be an int >= 1"):
        optimize.augmented_lagrangian(fun, x0, opt, outer=None)  # TypeError of int()
    with pytest.raises(ValueError, match="inner must be an int >= 1"):
        optimize.augmented_lagrangian(fun, x0, opt, inner=np.inf)  # OverflowError
    with pytest.raises(ValueError, match="mu_max must be a real array"):
        optimize.augmented_lagrangian(fun, x0, opt, mu_max="abc")  # TypeError (minimum)
    with pytest.raises(ValueError, match="mu_growth must be a real array"):
        optimize.augmented_lagrangian(fun, x0, opt, mu_growth=np.ones(2))  # truth value
    with pytest.raises(ValueError, match="tol must be a real array"):
        optimize.augmented_lagrangian(fun, x0, opt, tol=None)  # TypeError in the scan
    with pytest.raises(ValueError, match="params0 must be a pytree of real arrays"):
        optimize.augmented_lagrangian(fun, None, opt)
    with pytest.raises(ValueError, match=r"fun\(params0\) fails for params0 of shape \(0,\)"):
        optimize.augmented_lagrangian(fun, np.zeros(0), opt)  # IndexError inside fun
    with pytest.raises(ValueError, match="lam0 must have shape"):
        optimize.augmented_lagrangian(fun, x0, opt, lam0=np.zeros(2))
    # int params0 (was OverflowError: an int loss history cannot hold inf) now runs as floats
    r = optimize.augmented_lagrangian(fun, np.zeros(3, np.int32), opt, outer=2, inner=5)
    assert np.all(np.isfinite(np.asarray(r.params)))


def test_workspace_sweeps_name_bad_arguments():
    """The workspace sweeps were Pending (no example); their first fuzz run found 38 failures."""
    from jaxkin import workspace

    def fn(p, R):
        return jnp.sum(p * p) < 0.045  # a ball of radius 0.212: nodes up to 0.2 inside

    box = ((-0.3, 0.3), (-0.3, 0.3), (-0.3, 0.3))
    cow = workspace.constant_orientation_workspace
    with pytest.raises(ValueError, match="enlarge must be an int >= 0"):
        cow(fn, h=0.05, box=box, enlarge=None)  # TypeError (None + 1)
    with pytest.raises(ValueError, match="box must be finite"):
        cow(fn, h=0.05, box=np.full((3, 2), np.nan))  # named lo (grid_axes' argument)
    with pytest.raises(ValueError, match="R must be a real array"):
        cow(fn, R="abc", h=0.05, box=box)
    ow = workspace.orientation_workspace
    p = np.array([0.1, 0.0, 0.05])
    with pytest.raises(ValueError, match="phi_step must be a finite number"):
        ow(fn, p, phi_step=np.inf)  # was "P is empty"
    with pytest.raises(ValueError, match="theta_step must be a real array"):
        ow(fn, p, theta_step=None)  # TypeError ('>' with None)
    with pytest.raises(ValueError, match="theta_max must be a finite number"):
        ow(fn, p, theta_max=np.nan)  # named hi (grid_axes' argument)
    with pytest.raises(ValueError, match="cow must be a COWResult"):
        workspace.projection_measures(None)  # AttributeError
    res = cow(fn, h=0.05, box=box, enlarge=0)
    m = workspace.projection_measures(res)  # on a 5 cm grid
    assert m["x_extent_m"] == pytest.approx(0.45, abs=1e-12)  # nodes -0.2 .. 0.2, plus h


def test_percentiles_from_sketch_names_bad_arguments():
    """percentiles_from_sketch was Pending (no example); its first fuzz run found 26 failures."""
    from jaxkin import sweep

    vals = np.array([1.0, 2.0, 3.0, 4.0])
    code = sweep._sketch_codes(vals, sweep._sketch_gamma(0.01))
    sk = (np.array([0, 0, 1, 1]), code, np.ones(4, np.int64))
    lo, hi = np.array([1.0, 3.0]), np.array([2.0, 4.0])
    f = sweep.percentiles_from_sketch
    with pytest.raises(ValueError, match=r"sketch must be \(element, code, count\)"):
        f(None, (2,), lo, hi, (50.0,), 0.01)  # TypeError: cannot unpack
    with pytest.raises(ValueError, match=r"sketch must be \(element, code, count\)"):
        f(tuple(x.astype(complex) for x in sk), (2,), lo, hi, (50.0,), 0.01)  # was NaN
    with pytest.raises(ValueError, match="shape must be a tuple of ints"):
        f(sk, None, lo, hi, (50.0,), 0.01)  # TypeError of int()
    with pytest.raises(ValueError, match=r"hi must broadcast to shape \(2,\)"):
        f(sk, (2,), lo, np.zeros(0), (50.0,), 0.01)
    with pytest.raises(ValueError, match=r"percentiles must be a sequence of values in \[0, 100\]"):
        f(sk, (2,), lo, hi, (np.nan,), 0.01)  # ValueError of int(NaN) not naming percentiles
    with pytest.raises(ValueError, match="rel_accuracy must be a real array"):
        f(sk, (2,), lo, hi, (50.0,), None)  # TypeError (1 + None)
    # the (3, K) stack a sweep stores and the tuple give the same, within rel_accuracy
    P = f(np.stack(sk), (2,), lo, hi, (0.0, 100.0), 0.01)
    np.testing.assert_allclose(P, [[1.0, 3.0], [2.0, 4.0]], rtol=0.01)
    np.testing.assert_array_equal(P, f(sk, (2,), lo, hi, (0.0, 100.0), 0.01))


def test_batched_kernels_name_bad_arguments():
    """jaxkin.batched was Pending (no example); its first fuzz run found 60 failures."""
    import jaxkin as jk
    from jaxkin import batched

    from .fuzz_examples import _FB, _QB, _QDB, _QDDB, chain3

    m = chain3()
    with pytest.raises(ValueError, match="model must be a jaxkin.Model"):
        batched.rnea(None, _QB, _QDB, _QDDB)  # AttributeError ('NoneType' has no attribute 'nb')
    with pytest.raises(ValueError, match="Q must be a real array"):
        batched.rnea(m, None, _QDB, _QDDB)  # jnp.asarray's ValueError, not naming Q
    with pytest.raises(ValueError, match="QD must be a real array"):
        batched.rnea(m, _QB, _QDB + 1j, _QDDB)  # named x (numerics.sincos's argument)
    with pytest.raises(ValueError, match="QDD must be a real array"):
        batched.rnea(m, _QB, _QDB, "abc")  # TypeError (not a valid JAX type)
    with pytest.raises(ValueError, match="f_ext must be a real array"):
        batched.rnea(m, _QB, _QDB, _QDDB, "abc")  # float('abc'), not naming f_ext
    with pytest.raises(ValueError, match="Q must be a real array"):
        batched.mass_matrix(m, "abc")  # TypeError
    with pytest.raises(ValueError, match="model must be a jaxkin.Model"):
        batched.mass_matrix(None, _QB)
    with pytest.raises(ValueError, match="devices must be None or a non-empty sequence"):
        batched.mass_matrix(m, _QB, devices=[])
    q, qd, qdd, fe = _QB.T, _QDB.T, _QDDB.T, _FB.transpose(1, 2, 0)
    with pytest.raises(ValueError, match=r"q must be a sequence of nq = 3 arrays.*got 2"):
        batched.rnea_columns(m, np.stack([q, q]), qd, qdd)  # IndexError
    with pytest.raises(ValueError, match="qd must be a sequence of nv = 3 arrays"):
        batched.rnea_columns(m, q, None, qdd)  # TypeError (not subscriptable)
    with pytest.raises(ValueError, match=r"qdd must hold arrays of one common shape \(3,\)"):
        batched.rnea_columns(m, q, qd, qdd[:, :2])  # TypeError (mul of (2,) and (3,))
    with pytest.raises(ValueError, match=r"q\[0\] must be a real array"):
        batched.rnea_columns(m, q + 1j, qd, qdd)  # named x (numerics.sincos's argument)
    with pytest.raises(ValueError, match=r"f_ext must be None or a nested sequence \[nb\]\[6\]"):
        batched.rnea_columns(m, q, qd, qdd, np.stack([fe, fe]))  # IndexError
    with pytest.raises(ValueError, match="group must be a positive integer"):
        batched.rnea_columns(m, q, qd, qdd, group="abc")  # TypeError of range()
    with pytest.raises(ValueError, match="stage must be None or a callable"):
        batched.rnea_columns(m, q, qd, qdd, stage=3)
    with pytest.raises(ValueError, match="q must be a sequence of nq = 3 arrays"):
        batched.mass_matrix_columns(m, np.zeros(0))  # IndexError
    with pytest.raises(ValueError, match="model must be a jaxkin.Model"):
        batched.rnea_flop_count(None)  # AttributeError
    with pytest.raises(ValueError, match="dtype must be a floating dtype"):
        batched.rnea_flop_count(m, "no_such_option")  # TypeError (data type not understood)
    with pytest.raises(ValueError, match="dtype must be a floating dtype"):
        batched.mass_matrix_flop_count(m, 3)  # TypeError (cannot interpret '3')
    with pytest.raises(ValueError, match="x must be a numeric array"):
        batched.shard_batch("abc")  # TypeError (not a valid JAX type)
    with pytest.raises(ValueError, match="devices must be None or a non-empty sequence"):
        batched.local_mesh(3)  # TypeError ('int' object is not iterable)
    if len(jax.local_devices()) > 1:  # make's XLA_FLAGS: 2 host devices
        with pytest.raises(ValueError, match="x must have a leading batch axis whose length"):
            batched.shard_batch(np.zeros((2 * len(jax.local_devices()) + 1, 3)))  # device_put: no x
    # the checks keep valid input valid: under jit, against vmap(jk.rnea) / vmap(jk.mass_matrix)
    tau = jax.jit(lambda Q: batched.rnea(m, Q, _QDB, _QDDB, _FB, chunk=2))(_QB)
    ref = jax.vmap(lambda a, b, c, f: jk.rnea(m, a, b, c, f))(_QB, _QDB, _QDDB, _FB)
    np.testing.assert_allclose(tau, ref, rtol=1e-12, atol=1e-12)
    M = batched.mass_matrix(m, _QB, chunk=2)
    np.testing.assert_allclose(M, jax.vmap(lambda a: jk.mass_matrix(m, a))(_QB), atol=1e-12)
    # integer states run in the model's float dtype (as mass_matrix did before)
    Qi = np.round(_QB).astype(np.int32)
    tau_i = batched.rnea(m, Qi, 0 * Qi, 0 * Qi)
    assert tau_i.dtype == m.origin.dtype
    zero = np.zeros_like(_QB)
    np.testing.assert_allclose(tau_i, batched.rnea(m, Qi.astype(float), zero, zero), atol=0)
    assert batched.rnea_flop_count(m) == batched.rnea_flop_count(m, "float64")


def test_path_and_file_entries_name_bad_arguments(monkeypatch, tmp_path):
    """external_dir, read_subject_toml, gait_from_c3d were Pending; their first fuzz run found
    24 failures (TypeError of Path(None), comparisons of None, jit's unhashable static order)."""
    from jaxkin import data_paths
    from jaxkin.mechanisms.gait_chain import markers
    from jaxkin.mechanisms.gait_chain.clinical import gait_from_c3d

    from .fuzz_examples import _SUBJECT_TOML, _sample03

    with pytest.raises(ValueError, match=r"parts\[1\] must be a str or path-like"):
        data_paths.external_dir("gait_c3d_samples", None)  # TypeError
    with pytest.raises(FileNotFoundError, match="reference data .*no_such_file"):
        data_paths.external_dir("no_such_file")
    # $JAXKIN_EXTERNAL_DATA: another root of the same layout
    monkeypatch.setenv("JAXKIN_EXTERNAL_DATA", str(tmp_path))
    assert data_paths.external_dir("a", "b.txt", must_exist=False) == tmp_path / "a" / "b.txt"
    with pytest.raises(FileNotFoundError, match=r"from \$JAXKIN_EXTERNAL_DATA"):
        data_paths.external_dir("a")
    monkeypatch.delenv("JAXKIN_EXTERNAL_DATA")
    assert data_paths.external_dir() == data_paths.PACKAGE_DATA

    with pytest.raises(ValueError, match="path must be a path to a TOML file"):
        markers.read_subject_toml(None)  # TypeError of Path(None)
    with pytest.raises(FileNotFoundError, match="subject file"):
        markers.read_subject_toml(tmp_path / "none.toml")
    d = markers.read_subject_toml(str(_SUBJECT_TOML))
    assert d == {"mass_kg": 72.0, "height_m": 1.78, "left_knee_width_m": 0.105}

    c3d = _sample03()
    with pytest.raises(ValueError, match="c3d must be a path to a .c3d file or a jaxkin.io"):
        gait_from_c3d(None)  # TypeError of Path(None)
    with pytest.raises(FileNotFoundError, match="c3d file no_such_option not found"):
        gait_from_c3d("no_such_option")  # named "data file" (read_c3d's), not c3d
    with pytest.raises(ValueError, match=r"fc_hz must be a positive finite number \(Hz\)"):
        gait_from_c3d(c3d, fc_hz=None)  # TypeError ('>' with None)
    with pytest.raises(ValueError, match="fc_hz must be a positive finite number"):
        gait_from_c3d(c3d, fc_hz=np.ones(2))  # ambiguous truth value
    with pytest.raises(ValueError, match=r"threshold must be a positive finite number \(N\)"):
        gait_from_c3d(c3d, threshold=np.inf)  # named the mass estimate (no loaded frame)
    with pytest.raises(ValueError, match="order must be an odd integer >= 3"):
        gait_from_c3d(c3d, order=np.array(5.0))  # jit: unhashable static argument
    with pytest.raises(ValueError, match="moment_unit must be None, 'Nm' or 'Nmm'"):
        gait_from_c3d(c3d, moment_unit=3)  # AttributeError (int has no strip)
    with pytest.raises(ValueError, match="subject must be None or a dict"):
        gait_from_c3d(c3d, subject=[("mass_kg", 70.0)])
