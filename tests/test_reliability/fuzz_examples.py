"""Valid example calls of the fuzz table (:mod:`fuzz_table`) for the Model-taking core, impact,
zmp and the mechanisms, with the fixtures they share (built once, on first use).

Fixtures: a 3-body chain (revolute z, revolute y, prismatic x; nq = nv = 3) and
:func:`fuzz_table._free_ball` (a free base and a ball joint); each mechanism's paper or default
design. An example is a function returning the argument dict (called once per mutation, so it
only looks the fixtures up).
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import numpy as np

from .fuzz_base import _QFB, _R, _V3, _V6, _VFB, Fuzz, _ex, _free_ball

# ----------------------------------------------------------------------------- fixtures


@functools.cache
def chain3():
    """A 3-body serial chain: revolute z, revolute y, prismatic x (nq = nv = 3)."""
    import jaxkin as jk

    return jk.Model.from_tree(
        [
            jk.Joint("revolute", axis=(0.0, 0.0, 1.0)),
            jk.Joint("revolute", axis=(0.0, 1.0, 0.0), parent=0, origin=(0.0, 0.0, 0.3)),
            jk.Joint("prismatic", axis=(1.0, 0.0, 0.0), parent=1, origin=(0.4, 0.0, 0.0)),
        ],
        [
            jk.Body(2.0, com=(0.0, 0.0, 0.15), inertia=(0.02, 0.02, 0.01)),
            jk.Body(1.5, com=(0.2, 0.0, 0.0), inertia=(0.01, 0.03, 0.03)),
            jk.Body(0.5, com=(0.05, 0.0, 0.0), inertia=(0.001, 0.002, 0.002)),
        ],
    )


_Q3 = np.array([0.3, -0.4, 0.1])
_QD3 = np.array([0.5, -0.2, 0.3])
_QDD3 = np.array([-0.1, 0.4, 0.2])
_F3 = np.zeros((3, 6))
_F3[2] = [0.1, 0.0, -0.2, 1.0, 0.5, -2.0]


def _c3(**kw):
    return lambda: {"model": chain3(), **kw}


def _fb(**kw):
    return lambda: {"model": _free_ball(), **kw}


CORE = {
    # jaxkin.kinematics (the chain; body_frames/multi_joint_frame are in fuzz_table)
    "jaxkin.kinematics.forward_kinematics": Fuzz(_c3(q=_Q3)),
    "jaxkin.kinematics.joint_frames": Fuzz(_c3(q=_Q3)),
    "jaxkin.kinematics.body_motion": Fuzz(
        _c3(q=_Q3, qd=_QD3, qdd=_QDD3, base_acceleration=np.array([0, 0, 0, 0, 0, 9.81]))
    ),
    "jaxkin.kinematics.body_velocities": Fuzz(_fb(q=_QFB, qd=_VFB)),
    "jaxkin.kinematics.point_position": Fuzz(_c3(q=_Q3, body=2, point=_V3)),
    "jaxkin.kinematics.point_velocity": Fuzz(_c3(q=_Q3, qd=_QD3, body=2, point=_V3)),
    "jaxkin.kinematics.point_acceleration": Fuzz(_c3(q=_Q3, qd=_QD3, qdd=_QDD3, body=1, point=_V3)),
    "jaxkin.kinematics.joint_frame": Fuzz(
        lambda: {
            "R_parent": _R,
            "p_parent": _V3,
            "rotation": _R.T,
            "origin": -_V3,
            "axis": np.array([0.0, 0.6, 0.8]),
            "q": 0.3,
            "revolute": True,
        }
    ),
    "jaxkin.kinematics.motion_axis": Fuzz(
        lambda: {"p": _V3, "s": np.array([0.0, 0.6, 0.8]), "revolute": True}
    ),
    "jaxkin.kinematics.motion_subspace": Fuzz(_c3(p=np.array([_V3, -_V3, 2 * _V3]), s=np.eye(3))),
    "jaxkin.kinematics.motion_step": Fuzz(
        lambda: {"S": _V6, "qd": 0.3, "qdd": -0.2, "V_parent": _V6[::-1].copy(), "A_parent": _V6}
    ),
    # jaxkin.dynamics
    "jaxkin.dynamics.rnea": Fuzz(_c3(q=_Q3, qd=_QD3, qdd=_QDD3, f_ext=_F3)),
    "jaxkin.dynamics.joint_wrenches": Fuzz(_fb(q=_QFB, qd=_VFB, qdd=_VFB[::-1].copy())),
    "jaxkin.dynamics.spatial_inertias": Fuzz(_c3(q=_Q3)),
    "jaxkin.dynamics.mass_matrix": Fuzz(_c3(q=_Q3)),
    "jaxkin.dynamics.gravity_torques": Fuzz(_fb(q=_QFB)),
    "jaxkin.dynamics.bias_torques": Fuzz(_c3(q=_Q3, qd=_QD3)),
    "jaxkin.dynamics.forward_dynamics": Fuzz(
        _c3(q=_Q3, qd=_QD3, tau=np.array([1.0, -2.0, 0.5]), f_ext=_F3)
    ),
    "jaxkin.dynamics.kinetic_energy": Fuzz(_c3(q=_Q3, qd=_QD3)),
    "jaxkin.dynamics.potential_energy": Fuzz(_fb(q=_QFB)),
    "jaxkin.dynamics.center_of_mass": Fuzz(_c3(q=_Q3)),
    "jaxkin.dynamics.world_inertia": Fuzz(
        lambda: {
            "mass": 1.5,
            "com": _V3,
            "inertia": np.diag([0.1, 0.2, 0.25]),
            "R": _R,
            "p": -_V3,
        }
    ),
    "jaxkin.dynamics.body_force": Fuzz(
        lambda: {
            "m": 1.5,
            "c": _V3,
            "Ic": np.diag([0.1, 0.2, 0.25]),
            "V": _V6,
            "A": _V6[::-1].copy(),
        }
    ),
    # jaxkin.jacobians
    "jaxkin.jacobians.point_jacobian": Fuzz(_c3(q=_Q3, body=2, point=_V3, frame="body")),
    "jaxkin.jacobians.body_jacobian": Fuzz(_fb(q=_QFB, body=1, frame="world")),
    "jaxkin.jacobians.point_jdot_qdot": Fuzz(_c3(q=_Q3, qd=_QD3, body=2, point=_V3)),
    # jaxkin.export (strings out)
    "jaxkin.export.to_mjcf": Fuzz(_fb(name="m", timestep=0.002)),
    "jaxkin.export.to_osim": Fuzz(_c3(name="m")),
    # impact.internal
    "impact.internal.contact_wrench": Fuzz(
        _c3(q=_Q3, contact_body=2, contact_impulse=np.array([0.0, 0.0, 3.0]), contact_point=_V3)
    ),
    "impact.internal.joint_impulses": Fuzz(
        _c3(
            q=_Q3,
            dqd=_QD3,
            contact_body=2,
            contact_impulse=np.array([0.0, 0.0, 3.0]),
            contact_point=_V3,
            locked=np.array([False, True, False]),
        )
    ),
    # zmp
    "zmp.zmp.inertial_wrench": Fuzz(_c3(q=_Q3, qd=_QD3, qdd=_QDD3)),
    "zmp.zmp.zmp": Fuzz(_c3(q=_Q3, qd=_QD3, qdd=_QDD3, planar=False, ground_height=0.0)),
    "zmp.nullspace.resolve": Fuzz(
        lambda: {
            "J": np.array([[1.0, 0.5, 0.2], [0.0, 1.0, -0.3]]),
            "Jdot_qd": np.array([0.1, -0.2]),
            "udd": np.array([1.0, 0.5]),
            "A": np.array([[1.0, 1.0, 1.0]]),
            "y": np.array([0.2]),
            "damping": 1e-3,
        }
    ),
    "zmp.nullspace.zmp_constraint": Fuzz(
        lambda: {
            "mass": np.array([1.0, 2.0]),
            "inertia": np.array([0.1, 0.2]),
            "com_x": np.array([0.1, -0.1]),
            "com_z": np.array([0.5, 1.0]),
            "Jx": np.array([[1.0, 0.2, 0.0], [0.3, 1.0, 0.1]]),
            "Jz": np.array([[0.1, 0.2, 0.3], [0.3, 0.0, 0.1]]),
            "hx": np.array([0.1, 0.2]),
            "hz": np.array([-0.1, 0.3]),
            "Jpsi": np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0]]),
            "x_msp": 0.05,
            "g": 9.81,
        }
    ),
}


# ----------------------------------------------------------------------------- mechanisms


@functools.cache
def _sph():
    """(design, R, theta_in (3,), th (3, 3) all joint angles) of the spherical module."""
    from jaxkin import spatial
    from jaxkin.mechanisms import spherical_module as sm

    d = sm.Design()
    R = np.asarray(spatial.exp_so3(np.array([0.1, -0.08, 0.05])))
    th, _ = sm.ik(d, R)
    th = np.asarray(th)
    return d, R, th[:, 0].copy(), th


def _sm(**kw):
    def f():
        d, R, theta_in, th = _sph()
        from jaxkin.mechanisms import spherical_module as sm

        env = {"design": d, "R": R, "theta_in": theta_in, "th": th, "subject": sm.Subject()}
        return {
            k: (env[v[1:]] if isinstance(v, str) and v.startswith("$") else v)
            for k, v in kw.items()
        }

    return f


_W = np.array([0.3, -0.2, 0.4])
_WD = np.array([-0.5, 0.1, 0.2])
_SM = "jaxkin.mechanisms.spherical_module."
SPHERICAL = {
    _SM + "base_axes": Fuzz(_sm(design="$design")),
    _SM + "base_rotations": Fuzz(_sm(design="$design")),
    _SM + "plate_axes_local": Fuzz(_sm(design="$design")),
    _SM + "branch_sigma": Fuzz(_ex(branch=3)),
    _SM + "plate_axes": Fuzz(_sm(design="$design", R="$R")),
    _SM + "joint_axes": Fuzz(_sm(design="$design", R="$R", branch=0)),
    _SM + "dyad_rotations": Fuzz(lambda: {"design": _sph()[0], "m": 1, "theta": _sph()[3][1]}),
    _SM + "ik": Fuzz(_sm(design="$design", R="$R", branch=0)),
    _SM + "ik_half_angle": Fuzz(_sm(design="$design", R="$R", branch=0)),
    _SM + "jacobian_factors": Fuzz(_sm(design="$design", R="$R", branch=0)),
    _SM + "jacobian": Fuzz(_sm(design="$design", R="$R", branch=0)),
    _SM + "jacobian_inverse": Fuzz(_sm(design="$design", R="$R", branch=0)),
    _SM + "singularity_measures": Fuzz(_sm(design="$design", R="$R", branch=0)),
    _SM + "dyad_joint_rates": Fuzz(_sm(design="$design", R="$R", omega=_W, branch=0)),
    _SM + "friction_plate_torque": Fuzz(
        _sm(design="$design", R="$R", tau_f=np.outer(_WD, [1.0, 0.5, 0.2]), branch=0)
    ),
    _SM + "hessians": Fuzz(_sm(design="$design", R="$R", branch=0)),
    _SM + "joint_accel": Fuzz(_sm(design="$design", R="$R", omega=_W, omega_dot=_WD)),
    _SM + "plate_wrenches": Fuzz(
        _sm(R="$R", omega=_W, omega_dot=_WD, subject="$subject", plate_offset=0.01, g=9.81)
    ),
    _SM + "input_torques": Fuzz(
        _sm(
            design="$design",
            R="$R",
            omega=_W,
            omega_dot=_WD,
            subject="$subject",
            t_ext=np.array([0.1, 0.2, -0.1]),
            t_friction=np.array([0.01, 0.0, 0.02]),
            branch=0,
            plate_offset=0.0,
            g=9.81,
        )
    ),
    _SM + "input_torque_parts": Fuzz(
        _sm(design="$design", R="$R", omega=_W, omega_dot=_WD, subject="$subject", branch=0)
    ),
    _SM + "damper_subject_torque": Fuzz(
        _sm(design="$design", R="$R", omega=_W, damping=0.5, branch=0, sign="paper")
    ),
    _SM + "plate_from_axes": Fuzz(
        lambda: {"design": _sph()[0], "S3": np.stack(_sph_two_axes_c()[2])}
    ),
    _SM + "plate_from_two_axes": Fuzz(lambda: _sph_two_axes()),
    _SM + "fk_substituted": Fuzz(
        lambda: {
            "design": _sph()[0],
            "th11": _sph()[3][0, 0],
            "th12": _sph()[3][1, 0],
            "th22": _sph()[3][1, 1],
        }
    ),
    _SM + "select_by_theta13": Fuzz(lambda: _sph_select()),
    _SM + "fk_residual": Fuzz(_sm(design="$design", theta_in="$theta_in", R="$R")),
    _SM + "fk_track": Fuzz(_sm(design="$design", theta_in="$theta_in", R0=np.eye(3), iters=20)),
    _SM + "fk_details": Fuzz(_sm(design="$design", theta_in="$theta_in", polish_iters=4)),
    _SM + "fk": Fuzz(_sm(design="$design", theta_in="$theta_in")),
}


@functools.cache
def _sph_two_axes_c():
    from jaxkin.mechanisms import spherical_module as sm

    d, R, _, _ = _sph()
    S3 = np.asarray(sm.plate_axes(d, R))
    return S3[0].copy(), S3[1].copy(), S3


def _sph_two_axes():
    g1, g2, _ = _sph_two_axes_c()
    return {"design": _sph()[0], "g1": g1, "g2": g2}


@functools.cache
def _sph_select_c():
    from jaxkin.mechanisms import spherical_module as sm

    d, _, _, th = _sph()
    Rc, valid = sm.fk_substituted(d, th[0, 0], th[1, 0], th[1, 1])
    return np.asarray(Rc), np.asarray(valid)


def _sph_select():
    Rc, valid = _sph_select_c()
    return {
        "design": _sph()[0],
        "R_candidates": Rc,
        "valid": valid,
        "th13": _sph()[3][2, 0],
        "branch": 0,
    }


@functools.cache
def _panto():
    """(design, p, R, theta, Q (3, 3) sphere centres, alpha (3,)) of the pantograph haptic."""
    from jaxkin.mechanisms import pantograph_haptic as ph

    d = ph.Design()
    p0, R0, _ = ph.reference_pose(d)
    from jaxkin import spatial

    p = np.asarray(p0) + np.array([0.005, -0.004, 0.003])
    R = np.asarray(spatial.exp_so3(np.array([0.05, -0.04, 0.03]))) @ np.asarray(R0)
    theta = np.asarray(ph.ik(d, p, R)[0])
    Q = np.asarray(ph.sphere_centres(d, theta)[0])
    alpha = np.asarray(ph.cold_start_alpha(d, theta))
    return d, p, R, theta, Q, alpha


def _ph(**kw):
    def f():
        d, p, R, theta, Q, alpha = _panto()
        env = {"design": d, "p": p, "R": R, "theta": theta, "Q": Q, "alpha": alpha}
        return {
            k: (env[v[1:]] if isinstance(v, str) and v.startswith("$") else v)
            for k, v in kw.items()
        }

    return f


_PH = "jaxkin.mechanisms.pantograph_haptic."
_POSE = {"design": "$design", "p": "$p", "R": "$R"}
PANTOGRAPH = {
    # a design-check helper: its message names the design parameter ``name`` (here L1)
    _PH + "check_length": Fuzz(
        _ex(name="L1", value=0.08, positive=True), alias=(("value", "'L1'"),)
    ),
    _PH + "check_pose": Fuzz(_ph(p="$p", R="$R")),
    _PH + "leg_angles_as_arrays": Fuzz(_ph(design="$design", names=("delta", "eps"))),
    _PH + "euler_xyz": Fuzz(_ex(u=0.1, v=-0.2, gamma=0.3)),
    _PH + "euler_rates_matrix": Fuzz(_ex(u=0.1, v=-0.2)),
    _PH + "unit_vector": Fuzz(_ex(v=_V3)),
    _PH + "ik_full": Fuzz(_ph(**_POSE, branch=0)),
    _PH + "ik": Fuzz(_ph(**_POSE, branch=0)),
    _PH + "reciprocal_screws": Fuzz(_ph(**_POSE, branch=0)),
    _PH + "jacobian": Fuzz(_ph(**_POSE, branch=0)),
    _PH + "jacobian_ik": Fuzz(_ph(**_POSE, branch=0)),
    _PH + "singularity_measures": Fuzz(_ph(**_POSE, branch=0)),
    _PH + "rrr_limit_angle": Fuzz(_ex(p_d=0.01, t=0.005, L=0.02)),
    _PH + "rrr_offset_for_limit": Fuzz(_ex(theta_lim=0.5, p_d=0.01, t=0.005, n_iter=40)),
    _PH + "feasibility": Fuzz(
        _ph(
            **_POSE,
            branch=0,
            s_min=1e-3,
            m_L=1e-3,
            z_min=0.0,
            theta_lim=0.3,
            motor_range=(-3.0, 3.0),
            kappa_min=1e-3,
        )
    ),
    _PH + "feasible": Fuzz(_ph(**_POSE)),
    _PH + "feasibility_margins": Fuzz(
        _ph(
            **_POSE,
            branch=0,
            s_min=1e-3,
            m_L=1e-3,
            z_min=0.0,
            theta_lim=0.3,
            motor_range=(-3.0, 3.0),
            kappa_min=1e-3,
        )
    ),
    _PH + "smooth_feasible": Fuzz(_ph(**_POSE, temperature=0.02)),
    _PH + "sphere_centres": Fuzz(_ph(design="$design", theta="$theta")),
    _PH + "distance_residual": Fuzz(_ph(design="$design", alpha="$alpha", Q="$Q")),
    _PH + "pose_from_alpha": Fuzz(_ph(design="$design", alpha="$alpha", Q="$Q")),
    _PH + "assembly_mode": Fuzz(_ph(design="$design", alpha="$alpha", Q="$Q")),
    _PH + "reference_theta": Fuzz(_ex(dtype=float)),
    _PH + "reference_pose": Fuzz(_ph(design="$design")),
    _PH + "reference_mode": Fuzz(_ph(design="$design")),
    _PH + "cold_start_alpha": Fuzz(_ph(design="$design", theta="$theta")),
    _PH + "fk_solve": Fuzz(_ph(design="$design", theta="$theta", mode="any", max_iter=30)),
    _PH + "fk": Fuzz(_ph(design="$design", theta="$theta", mode="reference", max_iter=30)),
    _PH + "fk_continuation": Fuzz(_ph(design="$design", theta="$theta", n_steps=3, max_iter=20)),
    _PH + "fk_multistart": Fuzz(_ph(design="$design", theta="$theta", n_grid=2, max_iter=20)),
}


@functools.cache
def _rival():
    from jaxkin.mechanisms import haptic_rivals as hr

    d = hr.Design()
    p, R = hr.reference_pose(d)
    return d, np.asarray(p) + np.array([0.003, -0.002, 0.004]), np.asarray(R)


def _hr(**kw):
    def f():
        d, p, R = _rival()
        env = {"design": d, "p": p, "R": R}
        return {
            k: (env[v[1:]] if isinstance(v, str) and v.startswith("$") else v)
            for k, v in kw.items()
        }

    return f


_HR = "jaxkin.mechanisms.haptic_rivals."
RIVALS = {
    _HR + "feasibility": Fuzz(_hr(**_POSE, m_L=1e-3, z_min=0.0, ball_limit=1.0, kappa_min=1e-3)),
    _HR + "feasible": Fuzz(_hr(**_POSE)),
    _HR + "ik": Fuzz(_hr(**_POSE)),
    _HR + "ik_full": Fuzz(_hr(**_POSE)),
    _HR + "jacobian": Fuzz(_hr(**_POSE)),
    _HR + "jacobian_ik": Fuzz(_hr(**_POSE)),
    _HR + "reference_pose": Fuzz(_hr(design="$design", dtype=float)),
}


@functools.cache
def _landing():
    """(design, q (6,) at the bent touchdown, phi toe (4,), phi ankle (3,)) of landing_body."""
    from jaxkin.mechanisms import landing_body as lb

    d = lb.Design.paper()
    q = np.asarray(lb.posture(d, "bent"))
    return d, q, np.asarray(lb.q_to_toe_chain(q)), np.asarray(lb.q_to_ankle_chain(q))


def _lb(**kw):
    def f():
        d, q, phi_t, phi_a = _landing()
        env = {"design": d, "q": q, "phi_t": phi_t, "phi_a": phi_a}
        return {
            k: (env[v[1:]] if isinstance(v, str) and v.startswith("$") else v)
            for k, v in kw.items()
        }

    return f


_Q6D = np.array([0.1, -0.3, 0.2, 0.5, -0.4, 0.3])
_LB = "jaxkin.mechanisms.landing_body."
LANDING_BODY = {
    _LB + "build": Fuzz(_lb(design="$design")),
    _LB + "toe_chain": Fuzz(_lb(design="$design", toe=np.array([0.1, 0.0]))),
    _LB + "ankle_chain": Fuzz(_lb(design="$design", ankle=np.array([0.1, 0.05]))),
    _LB + "posture_angles": Fuzz(_ex(name_or_angles="bent", dtype=None)),
    _LB + "posture": Fuzz(_lb(design="$design", name_or_angles=np.array([0.3, 0.7, 1.1, 0.5]))),
    _LB + "link_directions": Fuzz(_lb(q="$q")),
    _LB + "joint_points": Fuzz(_lb(design="$design", q="$q")),
    _LB + "toe_position": Fuzz(_lb(design="$design", q="$q")),
    _LB + "heel_position": Fuzz(_lb(design="$design", q="$q")),
    _LB + "center_of_mass": Fuzz(_lb(design="$design", q="$q")),
    _LB + "mass_matrix": Fuzz(_lb(design="$design", q="$q")),
    _LB + "inverse_dynamics": Fuzz(
        _lb(design="$design", q="$q", qd=_Q6D, qdd=_Q6D[::-1].copy(), f_ext=np.zeros((6, 6)))
    ),
    _LB + "toe_jacobian": Fuzz(_lb(design="$design", q="$q")),
    _LB + "heel_jacobian": Fuzz(_lb(design="$design", q="$q")),
    _LB + "foot_jacobian": Fuzz(_lb(design="$design", q="$q", point="toe")),
    _LB + "planar_wrench": Fuzz(_ex(w=_V6)),
    _LB + "q_to_toe_chain": Fuzz(_lb(q="$q")),
    _LB + "q_to_ankle_chain": Fuzz(_lb(q="$q")),
    _LB + "chain_points": Fuzz(
        _lb(design="$design", kind="toe", phi="$phi_t", root=np.array([0.0, 0.0]))
    ),
    _LB + "toe_chain_to_q": Fuzz(_lb(design="$design", phi="$phi_t", toe=np.array([0.0, 0.0]))),
    _LB + "ankle_chain_to_q": Fuzz(
        _lb(design="$design", phi="$phi_a", ankle=np.array([0.1, 0.0]), psi_ft=0.1)
    ),
}


@functools.cache
def _arm():
    from jaxkin.mechanisms import redundant_arm as ra

    d = ra.Design.paper("redundant4")
    return d, np.array([0.3, 1.5])


def _ra(**kw):
    def f():
        d, q = _arm()
        env = {"design": d, "q": q, "leg": d.legs[0], "legs": d.legs, "workspace": d.workspace}
        return {
            k: (env[v[1:]] if isinstance(v, str) and v.startswith("$") else v)
            for k, v in kw.items()
        }

    return f


_RA = "jaxkin.mechanisms.redundant_arm."
_DQ = {"design": "$design", "q": "$q"}
REDUNDANT_ARM = {
    _RA + "base_point": Fuzz(_ex(rho=0.5, beta=0.3)),
    _RA + "build": Fuzz(_ra(design="$design")),
    _RA + "limits": Fuzz(_ra(design="$design")),
    _RA + "scale_levers": Fuzz(_ra(design="$design", s=1.2)),
    _RA + "with_leg_masses": Fuzz(
        _ra(design="$design", m_c=10.0, I_c=0.2, s_c=0.2, m_r=5.0, I_r=0.1, s_r=0.2)
    ),
    _RA + "rotate": Fuzz(_ra(design="$design", alpha=0.2)),
    _RA + "point_kic": Fuzz(_ra(**_DQ, body=1, p=np.array([0.3, 0.1]))),
    _RA + "leg_kic": Fuzz(_ra(**_DQ, leg="$leg")),
    _RA + "kic_all": Fuzz(_ra(**_DQ)),
    _RA + "kic": Fuzz(_ra(**_DQ)),
    _RA + "dynamics": Fuzz(_ra(**_DQ)),
    _RA + "hand_dynamics": Fuzz(_ra(**_DQ)),
    _RA + "actuator_loads": Fuzz(_ra(**_DQ)),
    _RA + "actuator_dynamics": Fuzz(_ra(**_DQ)),
    _RA + "capacities_detail": Fuzz(_ra(**_DQ)),
    _RA + "capacities": Fuzz(_ra(**_DQ)),
    _RA + "workspace_grid": Fuzz(_ra(design="$design", step_deg=30.0, theta2_min_deg=40.0)),
    _RA + "sizing_at": Fuzz(_ra(**_DQ, F_req=100.0, V_req=1.0, A_req=2.0)),
    _RA + "size_actuators": Fuzz(
        _ra(design="$design", grid=np.array([[0.3, 1.5], [0.1, 1.0]]), F_req=100.0, mode="paper")
    ),
    _RA + "equivalent_lever": Fuzz(
        _ra(legs="$legs", workspace="$workspace", l1=1.1, step_deg=15.0)
    ),
}

_LANDING_OPTS = {"steps": (20, 5, 10, 20)}
_ZL = "zmp.landing."
ZMP_LANDING = {
    # the simulation compiles a scan per call: few parameters mutated
    _ZL + "simulate": Fuzz(
        _lb(design="$design", posture="bent", drop_height=0.5, **_LANDING_OPTS),
        only=("design", "posture", "drop_height", "steps"),
    ),
    _ZL + "metrics": Fuzz(
        _lb(design="$design", posture="bent", drop_height=0.5, **_LANDING_OPTS),
        only=("posture", "drop_height"),
    ),
    _ZL + "objective": Fuzz(
        _lb(
            design="$design",
            angles=np.array([0.3, 0.7, 1.1, 0.5]),
            drop_height=0.5,
            **_LANDING_OPTS,
        ),
        only=("angles", "drop_height", "weights"),
    ),
    _ZL + "toe_impact": Fuzz(
        _lb(
            design="$design",
            posture="bent",
            drop_height=0.5,
            locked=np.array([True, False, True]),
            contact="sticking",
            restitution=0.0,
            mu=0.8,
        )
    ),
    _ZL + "squat": Fuzz(
        _lb(design="$design", phi0="$phi_a", depth=0.1, down_time=0.5, up_time=0.5, steps=(20, 20)),
        only=("design", "phi0", "depth", "down_time", "steps", "zmp_mode"),
    ),
}

# ----------------------------------------------------------------------------- capacity, indices
_GAU = np.array([[0.5, -0.2, 0.3, 0.1], [0.1, 0.4, -0.2, 0.3]])  # (m = 2, N_A = 4)
_TG = np.array([100.0, -50.0, 20.0, 10.0])
_LIM = np.array([3000.0, 3000.0, 2500.0, 2000.0])
_PA = np.stack([np.array([[1.0, 0.2], [0.2, 0.5]]) * (k + 1) for k in range(4)])
_W2 = np.array([[1.0, 0.1], [0.1, 2.0]])
_CP = "jaxkin.capacity."
CAPACITY = {
    _CP + "actuator_margins": Fuzz(_ex(tau_g=_TG, limit=_LIM)),
    _CP + "load_capacity": Fuzz(_ex(G_Au=_GAU, tau_g=_TG, limit=_LIM, W=_W2, valid=True)),
    _CP + "acceleration_capacity": Fuzz(_ex(I_Au=_GAU.T.copy(), tau_g=_TG, limit=_LIM, W=_W2)),
    _CP + "pencil_eigen": Fuzz(_ex(S=np.array([[1.0, 0.3], [0.3, -0.5]]), W=_W2)),
    _CP + "velocity_capacity": Fuzz(_ex(P_Auu=_PA, tau_g=_TG, limit=_LIM, W=_W2)),
    _CP + "zonogon_load_capacity": Fuzz(
        _ex(G_uA=_GAU.T.copy(), T_min=-_LIM, T_max=_LIM, W=_W2, valid=True)
    ),
    _CP + "size_gravity": Fuzz(_ex(tau_g=_TG)),
    _CP + "size_load": Fuzz(_ex(G_Au=_GAU, tau_g=_TG, F_req=100.0, W=_W2)),
    _CP + "size_acceleration": Fuzz(_ex(I_Au=_GAU.T.copy(), tau_g=_TG, A_req=2.0, W=_W2)),
    _CP + "size_velocity": Fuzz(_ex(P_Auu=_PA, tau_g=_TG, V_req=1.0, W=_W2, mode="paper")),
}
_J6 = np.array(
    [
        [1.0, 0.2, 0.0, 0.1, 0.0, 0.3],
        [0.0, 1.0, 0.3, 0.0, 0.2, 0.0],
        [0.1, 0.0, 1.0, 0.2, 0.0, 0.1],
        [0.0, 0.1, 0.0, 1.0, 0.3, 0.0],
        [0.2, 0.0, 0.1, 0.0, 1.0, 0.2],
        [0.0, 0.3, 0.0, 0.1, 0.0, 1.0],
    ]
)
_JS = np.stack([_J6, 1.1 * _J6, _J6.T.copy()])
_IX = "jaxkin.indices."
INDICES = {
    _IX + "condition_number": Fuzz(_ex(J=_J6)),
    _IX + "inverse_condition_number": Fuzz(_ex(J=_J6)),
    _IX + "singular_values": Fuzz(_ex(J=_J6)),
    _IX + "manipulability": Fuzz(_ex(J=_J6)),
    _IX + "split_jacobian": Fuzz(_ex(J=_J6, n_lin=3)),
    _IX + "isotropy_split": Fuzz(_ex(J=_J6, n_lin=3)),
    _IX + "payload_split": Fuzz(_ex(J=_J6, n_lin=3)),
    _IX + "sensitivity": Fuzz(_ex(J=_J6, E=np.eye(3), n_lin=3)),
    _IX + "global_average": Fuzz(
        _ex(
            values=np.array([1.0, 2.0, 3.0]),
            weights=np.array([1.0, 1.0, 2.0]),
            mask=np.array([True, False, True]),
        )
    ),
    _IX + "global_min_max": Fuzz(
        _ex(values=np.array([1.0, 2.0, 3.0]), mask=np.array([True, False, True]))
    ),
    _IX + "gci": Fuzz(_ex(Js=_JS, mask=np.array([True, True, False]), weights=np.ones(3), n_lin=3)),
    _IX + "gpi": Fuzz(_ex(Js=_JS, mask=np.array([True, True, False]), weights=np.ones(3), n_lin=3)),
}


# ----------------------------------------------------------------------------- kic, closure
def _residual(q, x, params):
    """A 1-loop closure: x - a sin(q0) - 0.1 x^3 = 0 (n_q = 1, n_x = 1)."""
    import jax.numpy as jnp

    a = 0.5 if params is None else params
    return jnp.stack([x[0] - a * jnp.sin(q[0]) - 0.1 * x[0] ** 3])


def _f_kic(y):
    import jax.numpy as jnp

    return jnp.stack([jnp.sin(y[0]) * y[1], y[0] ** 2 + jnp.cos(y[1])])


@functools.cache
def _chain():
    from jaxkin import closure

    return closure.ClosedChain(_residual, n_q=1, n_x=1)


_G2 = np.array([[1.0, 0.3], [-0.2, 0.8]])
_H2 = np.stack([np.array([[0.1, 0.2], [0.2, -0.1]]), np.array([[0.3, 0.0], [0.0, 0.2]])])
_I2 = np.array([[2.0, 0.3], [0.3, 1.0]])
_KC = "jaxkin.kic."
_CL = "jaxkin.closure."
KIC = {
    _KC + "gdot": Fuzz(_ex(A=_G2, B=_H2)),
    _KC + "congruence": Fuzz(_ex(C=_G2, B=_H2)),
    _KC + "quadratic": Fuzz(_ex(H=_H2, yd=np.array([0.3, -0.4]))),
    _KC + "chain_rule": Fuzz(_ex(G_yz=_G2, H_yz=_H2, G_xy=_G2.T.copy(), H_xy=-_H2)),
    _KC + "inverse": Fuzz(_ex(G=_G2, H=_H2)),
    _KC + "transfer": Fuzz(_ex(G=_G2, H=_H2, I=_I2, P=_H2)),
    _KC + "embed": Fuzz(_ex(I=_I2, P=_H2, tau_g=np.array([1.0, -2.0]), G=_G2, H=_H2)),
    _KC + "operational_space": Fuzz(
        _ex(I_qq=_I2, P_qqq=_H2, tau_g_q=np.array([1.0, -2.0]), J=_G2, H_u=_H2)
    ),
    _KC + "autodiff": Fuzz(_ex(f=_f_kic, y=np.array([0.3, -0.2])), positional=("f", "y")),
    _KC + "implicit": Fuzz(
        _ex(residual=_residual, q=np.array([0.4]), x=np.array([0.19827]), params=0.5)
    ),
    _KC + "closure_kic": Fuzz(lambda: {"chain": _chain(), "q": np.array([0.4]), "params": 0.5}),
    _KC + "power_from_rnea": Fuzz(_c3(phi=_Q3)),
    _KC + "tree_arrays": Fuzz(_c3(phi=_Q3)),
    _CL + "solve": Fuzz(
        lambda: {"chain": _chain(), "q": np.array([0.4]), "params": 0.5, "guess": np.zeros(1)}
    ),
    _CL + "tree_coordinates": Fuzz(
        lambda: {"chain": _chain(), "q": np.array([0.4]), "x": np.array([0.2])}
    ),
    _CL + "newton": Fuzz(
        _ex(residual=_residual, q=np.array([0.4]), x0=np.zeros(1), params=0.5, n_steps=8),
        only=("q", "x0", "params", "n_steps"),
    ),
    _CL + "newton_solve": Fuzz(
        _ex(residual=_residual, q=np.array([0.4]), x0=np.zeros(1), params=0.5, n_steps=8),
        only=("q", "x0", "params", "n_steps"),
    ),
}


# ----------------------------------------------------------------------------- gait chain
@functools.cache
def _gait():
    """(design, q (15,), segments of 4 frames (from the chain's FK), t (4,)) of gait_chain."""
    from jaxkin.mechanisms.gait_chain import design as gd
    from jaxkin.mechanisms.gait_chain import dynamics as gy

    d = gd.design_from_geometry()
    q = np.array([0.1, 0.0, 0.9, 0.05, -0.02, 0.1, 0.3, 0.05, -0.1, -0.5, 0.0, 0.0, 0.2, 0.05, 0.1])
    qs = np.stack([q + 0.01 * k for k in range(4)])
    frames = [gy.chain_frames(d, qk) for qk in qs]
    R = np.stack([np.asarray(f[0]) for f in frames])  # (T, 4, 3, 3)
    p = np.stack([np.asarray(f[1]) for f in frames])
    seg = {"R_UB": R[:, 0], "R_TH": R[:, 1], "R_SH": R[:, 2], "R_FT": R[:, 3], "O_UB": p[:, 0]}
    seg.update(HJC=p[:, 1], KJC=p[:, 2], AJC=p[:, 3], TOE=p[:, 3] + np.array([0.12, 0.0, 0.0]))
    return d, q, seg, np.linspace(0.0, 0.03, 4)


def _gc(**kw):
    def f():
        d, q, seg, t = _gait()
        seg1 = {k: v[0] for k, v in seg.items()}
        env = {
            "design": d,
            "q": q,
            "seg": seg,
            "seg1": seg1,
            "t": t,
            "q24": np.concatenate([q[:6], q[6:], q[6:]]),
            "qs": np.stack([q + 0.01 * k for k in range(4)]),
            **{k: seg[k] for k in ("O_UB", "R_UB", "HJC", "KJC", "AJC", "TOE")},
        }
        return {
            k: (env[v[1:]] if isinstance(v, str) and v.startswith("$") else v)
            for k, v in kw.items()
        }

    return f


_TS = np.linspace(0.0, 1.0, 30)
_YS = np.sin(2 * np.pi * _TS) + 0.01 * np.cos(37 * _TS)
_GRF = np.array([10.0, -5.0, 600.0])
_COP = np.array([0.1, 0.05, 0.0])
_Q15D = np.linspace(-0.3, 0.4, 15)
_GC = "jaxkin.mechanisms.gait_chain."
_P3 = np.array([[0.2, 0.1, 0.9], [0.2, -0.1, 0.9], [0.0, 0.0, 0.95]])
GAIT = {
    _GC + "design.check_shape": Fuzz(_ex(x=_V3, shape=(3,), name="x"), only=("x",)),
    _GC + "design.mirror_y": Fuzz(_ex(v=_V3)),
    _GC + "design.side_index": Fuzz(_ex(side="right")),
    _GC + "design.design_from_geometry": Fuzz(_ex(body_mass=60.0, height=1.6, table="winter")),
    _GC + "design.segment_parameters": Fuzz(_gc(design="$design", side="left")),
    _GC + "dynamics.anatomical": Fuzz(_gc(x="$q", side="right")),
    _GC + "dynamics.anatomical_sign": Fuzz(_ex(side="right")),
    _GC + "dynamics.build": Fuzz(_gc(design="$design", side="left", length_joints=False)),
    _GC + "dynamics.build_tree": Fuzz(_gc(design="$design")),
    _GC + "dynamics.chain_frames": Fuzz(_gc(design="$design", q="$q", side="left")),
    _GC + "dynamics.inverse_dynamics_sample": Fuzz(
        _gc(design="$design", q="$q", qd=_Q15D, qdd=-_Q15D, grf=_GRF, cop=_COP, free_moment=0.1)
    ),
    _GC + "dynamics.joint_loads_sample": Fuzz(
        _gc(design="$design", q="$q", qd=_Q15D, qdd=-_Q15D, grf=_GRF, cop=_COP, free_moment=0.1)
    ),
    _GC + "dynamics.inverse_dynamics_tree_sample": Fuzz(
        _gc(
            design="$design",
            q="$q24",
            qd=np.linspace(-0.3, 0.4, 24),
            qdd=np.linspace(0.3, -0.4, 24),
            grf=np.stack([_GRF, _GRF]),
            cop=np.stack([_COP, -_COP]),
            free_moment=np.array([0.1, -0.1]),
        )
    ),
    _GC + "dynamics.mirror_state": Fuzz(_gc(q="$q", grf=_GRF, cop=_COP, free_moment=0.1)),
    _GC + "frames.check_segments": Fuzz(_gc(segments="$seg", need_centres=True, batched=True)),
    _GC + "frames.joint_angles_sample": Fuzz(_gc(segments="$seg1")),
    _GC + "frames.joint_angles": Fuzz(_gc(segments="$seg", return_info=False, warn=False)),
    _GC + "frames.orthonormalize": Fuzz(_ex(R=_R + 0.01)),
    _GC + "frames.foot_frame": Fuzz(
        _ex(A=_P3[0], T=_P3[0] + np.array([0.15, 0.0, -0.02]), l=np.array([0.0, 1.0, 0.0]))
    ),
    _GC + "frames.segment_frame": Fuzz(
        _ex(P=_P3[0], D=_P3[0] - np.array([0.0, 0.0, 0.4]), l=np.array([0.0, 1.0, 0.0]))
    ),
    _GC + "frames.pelvis_frame": Fuzz(
        _ex(lasi=_P3[0], rasi=_P3[1], sacr=_P3[2] - np.array([0.2, 0.0, 0.0]))
    ),
    _GC + "markers.pelvis_axes": Fuzz(
        _ex(lasi=_P3[0], rasi=_P3[1], sacr=_P3[2] - np.array([0.2, 0.0, 0.0]))
    ),
    _GC + "markers.pelvis_origin": Fuzz(_ex(lasi=_P3[0], rasi=_P3[1])),
    _GC + "markers.sacrum": Fuzz(_ex(sacr=None, lpsi=_P3[0] - 0.2, rpsi=_P3[1] - 0.2)),
    _GC + "markers.chord_joint_centre": Fuzz(
        _ex(
            proximal=np.array([0.0, 0.1, 0.9]),
            wand=np.array([0.05, 0.2, 0.7]),
            lateral=np.array([0.0, 0.15, 0.5]),
            delta=0.06,
        )
    ),
    _GC + "markers.knee_joint_centre": Fuzz(
        _ex(
            hjc=np.array([0.0, 0.1, 0.9]),
            thi=np.array([0.05, 0.2, 0.7]),
            kne=np.array([0.0, 0.15, 0.5]),
            knee_width=0.1,
            marker_radius=0.007,
        )
    ),
    _GC + "markers.ankle_joint_centre": Fuzz(
        _ex(
            kjc=np.array([0.0, 0.1, 0.5]),
            tib=np.array([0.05, 0.2, 0.3]),
            ank=np.array([0.0, 0.15, 0.08]),
            ankle_width=0.07,
            marker_radius=0.007,
        )
    ),
    _GC + "markers.hip_joint_centre_davis": Fuzz(
        _ex(
            R_pelvis=np.eye(3),
            origin=np.array([0.0, 0.0, 0.9]),
            leg_length=np.array([0.85, 0.86]),
            asis_distance=0.24,
            marker_radius=0.007,
            side="left",
        )
    ),
    _GC + "markers.hip_joint_centre_harrington": Fuzz(
        _ex(
            R_pelvis=np.eye(3),
            origin=np.array([0.0, 0.0, 0.9]),
            pelvic_width=0.24,
            pelvic_depth=0.15,
            side="right",
        )
    ),
    _GC + "markers.leg_length_from_markers": Fuzz(
        _ex(
            asis=np.array([[0.0, 0.1, 0.9]] * 3),
            kne=np.array([[0.0, 0.12, 0.5]] * 3),
            ank=np.array([[0.0, 0.12, 0.08]] * 3),
        )
    ),
    _GC + "markers.subject_measures": Fuzz(
        _ex(given={"mass_kg": 60.0, "height_m": 1.6}, marker_leg_length=(0.85, 0.86))
    ),
    _GC + "plates.plate_to_ground": Fuzz(
        _ex(
            F_p=np.array([5.0, -3.0, -600.0]),
            M_p=np.array([20.0, -10.0, 1.0]),
            plate_origin=np.array([0.2, 0.3, -0.04]),
            R_plate=np.eye(3),
            surface=0.0,
            threshold=20.0,
        )
    ),
    _GC + "plates.plate_series_to_ground": Fuzz(
        _ex(
            F_p=np.array([[5.0, -3.0, -600.0]] * 3),
            M_p=np.array([[20.0, -10.0, 1.0]] * 3),
            threshold=20.0,
        )
    ),
    _GC + "plates.ground_to_plate": Fuzz(
        _ex(grf=_GRF, cop=_COP, free_moment=0.1, plate_origin=np.zeros(3), surface=0.0)
    ),
    _GC + "plates.ground_wrench": Fuzz(_gc(design="$design", grf=_GRF, cop=_COP, free_moment=0.1)),
    _GC + "plates.cop_in_foot": Fuzz(_gc(segments="$seg", cop=np.stack([_COP] * 4))),
    _GC + "events.gait_events": Fuzz(
        _ex(
            t=np.linspace(0.0, 0.9, 10),
            fz=np.array([0, 0, 300, 600, 700, 600, 300, 0, 0, 0.0]),
            threshold=20.0,
        )
    ),
    _GC + "events.normalize_cycle": Fuzz(
        _ex(
            t=np.linspace(0.0, 1.0, 11),
            y=np.sin(np.linspace(0.0, 1.0, 11)),
            t_start=0.1,
            t_end=0.9,
            n=21,
        )
    ),
    _GC + "events.rotate_about_z": Fuzz(
        _gc(
            angle=np.pi,
            segments="$seg",
            grf=np.stack([_GRF] * 4),
            cop=np.stack([_COP] * 4),
            free_moment=np.zeros(4),
        )
    ),
    _GC + "events.align_walking_direction": Fuzz(
        _gc(
            segments="$seg",
            grf=np.stack([_GRF] * 4),
            cop=np.stack([_COP] * 4),
            free_moment=np.zeros(4),
        )
    ),
    _GC + "events.walking_direction": Fuzz(
        _ex(O_UB=np.array([[0.0, 0.0, 0.9], [0.1, 0.0, 0.9], [0.2, 0.0, 0.9]]))
    ),
    _GC + "events.zeni_events": Fuzz(
        _ex(
            t=np.linspace(0.0, 2.0, 41),
            heel_x=0.3 * np.sin(np.linspace(0.0, 4 * np.pi, 41)),
            toe_x=0.3 * np.sin(np.linspace(0.0, 4 * np.pi, 41) - 0.5) + 0.1,
            sacrum_x=np.zeros(41),
        )
    ),
    _GC + "anthropometry.inertia_about_com": Fuzz(
        _ex(m=5.0, ell=np.array([0.0, 0.0, 1.0]), L=0.4, rho_sag=0.3, rho_trans=0.3, rho_long=0.1)
    ),
    _GC + "anthropometry.merge_point_mass": Fuzz(
        _ex(
            m=5.0,
            c=np.array([0.0, 0.0, -0.2]),
            I=np.diag([0.1, 0.1, 0.02]),
            ma=1.0,
            ra=np.array([0.0, 0.0, -0.3]),
        )
    ),
    _GC + "anthropometry.table_fractions": Fuzz(_ex(table="winter")),
    _GC + "anthropometry.read_de_leva": Fuzz(_ex(sex="M")),
    _GC + "design.design_from_segment_params": Fuzz(
        _ex(
            masses=np.array([7.0, 3.2, 1.0]),
            com_fracs=np.array([0.43, 0.43, 0.5]),
            inertias=np.array([0.1, 0.04, 0.004]),
            p_knee=np.array([0.0, 0.0, -0.4]),
            p_ankle=np.array([0.0, 0.0, -0.4]),
            p_toe=np.array([0.15, 0.0, -0.05]),
            body_mass=60.0,
        )
    ),
    _GC + "dynamics.inverse_dynamics": Fuzz(
        _gc(
            design="$design",
            q="$qs",
            qd=np.stack([_Q15D] * 4),
            qdd=np.stack([-_Q15D] * 4),
            grf=np.stack([_GRF] * 4),
            cop=np.stack([_COP] * 4),
            free_moment=np.zeros(4),
        )
    ),
    _GC + "dynamics.joint_loads": Fuzz(
        _gc(
            design="$design",
            q="$qs",
            qd=np.stack([_Q15D] * 4),
            qdd=np.stack([-_Q15D] * 4),
            grf=np.stack([_GRF] * 4),
            cop=np.stack([_COP] * 4),
        )
    ),
    _GC + "frames.static_geometry": Fuzz(_gc(static_left="$seg", static_right="$seg")),
    _GC + "frames.design_from_static": Fuzz(
        _gc(static_left="$seg", static_right="$seg", body_mass=60.0, height=1.6)
    ),
    _GC + "frames.segments_from_landmarks": Fuzz(
        _gc(
            O_UB="$O_UB",
            R_UB="$R_UB",
            HJC="$HJC",
            KJC="$KJC",
            AJC="$AJC",
            TOE="$TOE",
            lateral_thigh=np.tile([0.0, 1.0, 0.0], (4, 1)),
        )
    ),
    _GC + "frames.smooth": Fuzz(_ex(t=_TS, y=_YS, fc_hz=6.0, order=5)),
}


# ----------------------------------------------------------------------------- numerics helpers
def _loss(x):
    import jax.numpy as jnp

    return jnp.sum((x - 1.0) ** 2)


def _pose_fn(p, R):
    import jax.numpy as jnp

    return jnp.sum(p * p) < 0.04


def _opt():
    import optax

    return optax.adam(0.1)


@functools.cache
def _spline():
    """A cubic smoothing-spline fit of (_TS, _YS) (the dict of jaxkin.smoothing.spline_fit)."""
    from jaxkin import smoothing

    return smoothing.spline_fit(_TS, _YS, 1e-6, order=3)


def _al_fun(x):
    """min |x - 1|^2 subject to x_0 <= 0.5 (for jaxkin.optimize.augmented_lagrangian)."""
    import jax.numpy as jnp

    return jnp.sum((x - 1.0) ** 2), jnp.stack([x[0] - 0.5])


def _sketch():
    """A sweep sketch (element, code, count) of the values (1, 2 | 3, 4) for two elements."""
    from jaxkin import sweep

    code = sweep._sketch_codes(np.array([1.0, 2.0, 3.0, 4.0]), sweep._sketch_gamma(0.01))
    return (np.array([0, 0, 1, 1]), code, np.ones(4, np.int64))


_BOX = ((-0.3, 0.3), (-0.3, 0.3), (-0.3, 0.3))


@functools.cache
def _cow():
    """The constant-orientation workspace of _pose_fn (a ball of radius 0.2) on a 5 cm grid."""
    from jaxkin import workspace

    return workspace.constant_orientation_workspace(_pose_fn, h=0.05, box=_BOX, enlarge=0)


@functools.cache
def _multistart():
    """A 2-start :func:`jaxkin.optimize.multistart` result (5 Adam steps on _loss)."""
    from jaxkin import optimize

    return optimize.multistart(_loss, np.stack([_V3, -_V3]), _opt(), 5)


_SM2 = "jaxkin.smoothing."
_WS = "jaxkin.workspace."
_OP = "jaxkin.optimize."
MISC = {
    _SM2 + "butterworth_smooth": Fuzz(
        _ex(t=np.linspace(0.0, 1.0, 60), y=np.sin(np.linspace(0, 6, 60)), fc_hz=6.0, order=3)
    ),
    _SM2 + "smooth": Fuzz(_ex(t=_TS, y=_YS, fc_hz=6.0, order=5), only=("t", "y", "fc_hz", "order")),
    _SM2 + "smoothing_operators": Fuzz(_ex(t=_TS, fc_hz=6.0, order=3)),
    _SM2 + "spline_fit": Fuzz(_ex(t=_TS, y=_YS, p=1e-6, order=3)),
    _SM2 + "spline_evaluate": Fuzz(
        lambda: {"fit": _spline(), "x": np.linspace(0.1, 0.9, 7), "nder": 2}
    ),
    _WS + "grid_axes": Fuzz(_ex(lo=-0.1, hi=0.1, h=0.05)),
    _WS + "tilt_torsion_matrix": Fuzz(_ex(phi=0.3, theta=0.4, sigma=-0.2)),
    _WS + "matrix_to_tilt_torsion": Fuzz(_ex(R=_R)),
    _WS + "tilt_reach": Fuzz(
        _ex(
            projected=np.array([[True, True, False], [True, False, False]]),
            thetas=np.array([0.0, 0.1, 0.2]),
        )
    ),
    _WS + "evaluate": Fuzz(
        _ex(fn=_pose_fn, P=np.array([[0.1, 0.0, 0.0], [0.3, 0.0, 0.0]]), R=np.eye(3), chunk=4),
        positional=("fn", "P", "R"),
    ),
    _WS + "constant_orientation_workspace": Fuzz(
        lambda: {"fn": _pose_fn, "R": np.eye(3), "h": 0.05, "box": _BOX, "enlarge": 1, "chunk": 64},
        only=("R", "h", "box", "enlarge", "chunk"),
    ),
    _WS + "projection_measures": Fuzz(lambda: {"cow": _cow()}),
    _WS + "orientation_workspace": Fuzz(
        lambda: {
            "fn": _pose_fn,
            "p": np.array([0.1, 0.0, 0.05]),
            "phi_step": 1.0,
            "theta_step": 0.5,
            "sigma_step": 1.0,
            "theta_max": 1.0,
            "chunk": 64,
        },
        only=("p", "phi_step", "theta_step", "sigma_step", "theta_max", "chunk"),
    ),
    "jaxkin.sweep.percentiles_from_sketch": Fuzz(
        lambda: {
            "sketch": _sketch(),
            "shape": (2,),
            "lo": np.array([1.0, 3.0]),
            "hi": np.array([2.0, 4.0]),
            "percentiles": (50.0, 100.0),
            "rel_accuracy": 0.01,
        }
    ),
    _OP + "box": Fuzz(_ex(u=_V3, lo=-1.0, hi=2.0)),
    _OP + "unbox": Fuzz(_ex(x=np.array([0.1, 0.5, 1.5]), lo=-1.0, hi=2.0)),
    _OP + "hinge_penalty": Fuzz(_ex(x=_V3, bound=0.1, weight=2.0, upper=True)),
    _OP + "soft_min": Fuzz(_ex(x=_V3, temperature=0.1, normalization="mean")),
    _OP + "soft_max": Fuzz(_ex(x=_V3, temperature=0.1, normalization="sum")),
    _OP + "al_penalty": Fuzz(_ex(c=_V3, lam=np.array([0.1, 0.0, 0.2]), mu=10.0)),
    _OP + "minimize": Fuzz(
        lambda: {"loss_fn": _loss, "params0": _V3, "optimizer": _opt(), "steps": 5},
        only=("params0", "steps"),
    ),
    _OP + "multistart": Fuzz(
        lambda: {
            "loss_fn": _loss,
            "starts": np.stack([_V3, -_V3]),
            "optimizer": _opt(),
            "steps": 5,
        },
        only=("starts", "steps"),
    ),
    _OP + "best_of": Fuzz(lambda: {"result": _multistart()}),
    _OP + "augmented_lagrangian": Fuzz(
        lambda: {
            "fun": _al_fun,
            "params0": _V3,
            "optimizer": _opt(),
            "outer": 2,
            "inner": 5,
            "mu0": 10.0,
            "mu_growth": 4.0,
            "mu_max": 1e6,
            "tol": 1e-3,
            "gtol": 1e-2,
        },
        only=("params0", "outer", "inner", "mu0", "mu_growth", "mu_max", "tol", "gtol"),
    ),
    "jaxkin.testing.random_rotation": Fuzz(lambda: {"rng": np.random.default_rng(0)}),
    "jaxkin.testing.random_tree": Fuzz(_ex(seed=3, nb=4, p_prismatic=0.25, chain=False)),
    "jaxkin.testing.concurrent_lapack_pairs": Fuzz(_ex(hlo_text="HloModule m\n")),
    "jaxkin.io.markers.gaps": Fuzz(_ex(mask=np.array([False, True, True, False, True]))),
}
# ----------------------------------------------------------------------------- batched kernels
# the 3-body chain, 3 states (chunk 2: the batch is padded to whole chunks), so that each call
# compiles only small scans
_QB = np.stack([_Q3 + 0.1 * k for k in range(3)])  # (N, nq) = (3, 3)
_QDB = np.stack([_QD3 - 0.2 * k for k in range(3)])
_QDDB = np.stack([_QDD3 + 0.3 * k for k in range(3)])
_FB = np.stack([_F3 * (1.0 + k) for k in range(3)])  # (N, nb, 6)
_BT = "jaxkin.batched."


def _devices():
    import jax

    return jax.local_devices()


BATCHED = {
    _BT + "rnea": Fuzz(
        _c3(Q=_QB, QD=_QDB, QDD=_QDDB, f_ext=_FB, chunk=2, devices=None, group=1, n_sub=2)
    ),
    # the entry checks are rnea's (one shared function): the state and force arguments only
    _BT + "joint_wrenches": Fuzz(
        _c3(Q=_QB, QD=_QDB, QDD=_QDDB, f_ext=_FB, chunk=2, devices=None, group=1, n_sub=2),
        only=("Q", "QDD", "f_ext"),
    ),
    _BT + "rnea_columns": Fuzz(
        # columns: (nq, N) rows, f_ext [nb][6] of (N,) columns
        _c3(q=_QB.T, qd=_QDB.T, qdd=_QDDB.T, f_ext=_FB.transpose(1, 2, 0), stage=None, group=1)
    ),
    _BT + "rnea_flop_count": Fuzz(_c3(dtype="float64")),
    _BT + "mass_matrix": Fuzz(_c3(Q=_QB, chunk=2, devices=None, group=3, n_sub=2)),
    _BT + "mass_matrix_columns": Fuzz(_c3(q=_QB.T, stage=None, group=3)),
    _BT + "mass_matrix_flop_count": Fuzz(_c3(dtype="float64")),
    _BT + "local_mesh": Fuzz(lambda: {"devices": _devices()}),
    # 4 states: a leading axis that 1, 2 or 4 devices divide
    _BT + "shard_batch": Fuzz(lambda: {"x": np.concatenate([_QB, _QB[:1]]), "devices": _devices()}),
}

# ----------------------------------------------------------------------------- files and paths
_SUBJECT_TOML = Path(__file__).resolve().parent / "data" / "subject.toml"


def _sample03():
    from jaxkin.data_paths import external_dir

    return str(external_dir("gait_c3d_samples", "c3dorg_sample03_gait-raw.c3d"))


FILES = {
    # *parts: two positional parts; a missing path is the documented FileNotFoundError, whose
    # message names the path it built ("reference data <path> not found")
    "jaxkin.data_paths.external_dir": Fuzz(
        _ex(**{"parts[0]": "gait_c3d_samples", "parts[1]": "bmc_Gait.c3d", "must_exist": True}),
        positional=("parts[0]", "parts[1]"),
        alias=(("parts[0]", "reference data"), ("parts[1]", "reference data")),
        raises=(FileNotFoundError,),
    ),
    _GC + "markers.read_subject_toml": Fuzz(
        lambda: {"path": str(_SUBJECT_TOML)},
        alias=(("path", "subject file"),),
        raises=(FileNotFoundError,),
    ),
    # the smallest sample trial (its moment channels hold N mm, see test_gait_c3d.py); the mass
    # is given, so that moment_unit=None (the file's own label, Nm: COPs off the plates, no
    # single-support frame to weigh the subject on) is a valid call too
    _GC + "clinical.gait_from_c3d": Fuzz(
        lambda: {
            "c3d": _sample03(),
            "subject": {"mass_kg": 70.0},
            "marker_names": None,
            "hjc": "davis",
            "fc_hz": 6.0,
            "order": 5,
            "moment_frame": "distal",
            "threshold": 20.0,
            "moment_unit": "Nmm",
        },
        raises=(FileNotFoundError,),
    ),
}
EXAMPLES = {
    **CORE,
    **SPHERICAL,
    **PANTOGRAPH,
    **RIVALS,
    **LANDING_BODY,
    **REDUNDANT_ARM,
    **ZMP_LANDING,
    **CAPACITY,
    **INDICES,
    **KIC,
    **GAIT,
    **MISC,
    **BATCHED,
    **FILES,
}

# a valid call of these takes > 2 s here (it compiles a solver loop or a long scan): fuzzed by the
# slow campaign only (test_full_fuzz_campaign_matches_known_failures), not by the fast suite
_HEAVY = (
    "jaxkin.kic.closure_kic",
    "jaxkin.kic.power_from_rnea",
    "jaxkin.mechanisms.gait_chain.clinical.gait_from_c3d",
    "jaxkin.mechanisms.gait_chain.dynamics.inverse_dynamics",
    "jaxkin.mechanisms.gait_chain.frames.smooth",
    "jaxkin.mechanisms.pantograph_haptic.fk",
    "jaxkin.mechanisms.pantograph_haptic.fk_continuation",
    "jaxkin.mechanisms.pantograph_haptic.fk_multistart",
    "jaxkin.mechanisms.pantograph_haptic.jacobian_ik",
    "jaxkin.mechanisms.redundant_arm.actuator_dynamics",
    "jaxkin.mechanisms.redundant_arm.capacities",
    "jaxkin.mechanisms.redundant_arm.size_actuators",
    "jaxkin.mechanisms.spherical_module.fk",
    "jaxkin.smoothing.smoothing_operators",
    "jaxkin.smoothing.spline_evaluate",
    "zmp.landing.metrics",
    "zmp.landing.simulate",
    "zmp.landing.squat",
)
# documented NaN outputs (zmp.landing.LandingResult: NaN in flight / outside phases 2-3)
_NAN_OK = {
    "zmp.landing.simulate": ("grf", "cop", "x_zmp", "phi_x", "x_msp", "x_bsr", "impulse_history"),
}
# documented +inf with a flag (jaxkin.capacity.CapacityResult: ``value`` is +inf where
# ``bounded`` is False, ``per_actuator[n]`` where ``binds[n]`` is False: no task load reaches an
# actuator, e.g. the all-zero G_Au / I_Au that the int-dtype mutation rounds the example to)
_CAP_FLAGS = (("value", "bounded"), ("per_actuator", "binds"))
_FLAGGED = {
    _CP + "load_capacity": _CAP_FLAGS,
    _CP + "acceleration_capacity": _CAP_FLAGS,
    _CP + "velocity_capacity": _CAP_FLAGS,
}
EXAMPLES = {
    k: dataclasses.replace(
        e, heavy=k in _HEAVY, nan_ok=_NAN_OK.get(k, ()), flagged=_FLAGGED.get(k, ())
    )
    for k, e in EXAMPLES.items()
}

# examples whose fuzz inputs still fail (count of failing mutations in the full run of this
# round; the library's entry checks are not written yet): listed in pending_names.PENDING, so the
# table keeps them Pending until their functions are fixed (then delete the line here and there).
# Empty since issue 17's third round (the 33 once listed are fuzzed: regressions in
# test_fuzz_table.py::test_gait_dynamics_plates_events_design_name_bad_inputs and
# ::test_squat_closure_capacity_rival_findings).
TODO_FAILURES: dict = {}
