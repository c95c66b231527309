"""The 15-joint chain of the gait model and its inverse dynamics (spec 2, 6-9), by the library's RNEA.

:func:`build` makes the one-leg chain of spec 2 as a generic :class:`jaxkin.Model` (three
prismatic root joints Y, X, Z, then the HAT, hip, knee and ankle as revolute y, x, z triples;
only bodies 6, 9, 12, 15 carry mass), :func:`build_tree` the two-leg tree of spec 9. Every torque
comes from :func:`jaxkin.rnea` / :func:`jaxkin.joint_wrenches` with the ground wrench of
:func:`~jaxkin.mechanisms.gait_chain.plates.ground_wrench` as the external spatial force on the
foot. Joint coordinates and torques are raw (right-hand rule about the joint axis, spec 8.3);
:func:`anatomical` gives the clinical signs, :func:`mirror_state` the mirror image of spec 9.

Per ARCHITECTURE, functions take no batch axis; :func:`inverse_dynamics` and :func:`joint_loads`
take ``(T, ...)`` time series (the documented exception) and vmap the per-sample functions.

References:
    S.J. Song, "An Inverse Dynamic Analysis of Lower Limbs During Gait", 2004.
    J.J. Craig, Introduction to Robotics, 1986 (iterative Newton-Euler, the normative form of
        spec 6; the library's spatial RNEA gives the same tau).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.dynamics import joint_wrenches, rnea
from jaxkin.kinematics import forward_kinematics
from jaxkin.mechanisms.gait_chain.design import (
    N_DOF,
    Design,
    check_shape,
    segment_parameters,
    side_index,
)
from jaxkin.mechanisms.gait_chain.plates import ground_wrench
from jaxkin.model import Body, Joint, Model
from jaxkin.numerics import concrete, real_array
from jaxkin.spatial import safe_norm

__all__ = [
    "BODY_UB",
    "BODY_TH",
    "BODY_SH",
    "BODY_FT",
    "HIP",
    "KNEE",
    "ANKLE",
    "MIRROR_SIGN",
    "JOINT_NAMES",
    "build",
    "build_tree",
    "chain_frames",
    "inverse_dynamics",
    "inverse_dynamics_sample",
    "inverse_dynamics_tree_sample",
    "joint_loads",
    "joint_loads_sample",
    "anatomical",
    "anatomical_sign",
    "mirror_state",
]

# 0-based body indices of the four massive bodies (spec bodies 6, 9, 12, 15)
BODY_UB, BODY_TH, BODY_SH, BODY_FT = 5, 8, 11, 14
HIP, KNEE, ANKLE = slice(6, 9), slice(9, 12), slice(12, 15)
# spec section 9: q_R = S * q_L, tau_R = S * tau_L for a mirror-image motion and load
MIRROR_SIGN = np.array([-1, 1, 1, 1, -1, -1, 1, -1, -1, 1, -1, -1, 1, -1, -1], dtype=float)

# ----------------------------------------------------------------------------- the chain

_EX, _EY, _EZ = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
_ROOT_AXES = (("prismatic", _EY), ("prismatic", _EX), ("prismatic", _EZ))
_EULER_AXES = (_EY, _EX, _EZ)  # spec 2: y, then x, then z for every rotation triple
JOINT_NAMES = (
    "root_y", "root_x", "root_z", "ub_flex", "ub_add", "ub_rot",
    "hip_flex", "hip_add", "hip_rot", "knee_flex", "knee_add", "knee_rot",
    "ankle_flex", "ankle_add", "ankle_rot",
)  # fmt: skip


def _leg_joints(design: Design, side: str, parent: int, m, c, I, length_joints: bool, prefix=""):
    """Joints and bodies of one leg (hip, thigh, knee, shank, ankle, foot) hanging off ``parent``."""
    s = side_index(side)
    lam = design.length_scale
    dt = m.dtype
    zero3 = jnp.zeros(3, dt)
    joints, bodies = [], []
    seg_origin = {1: design.p_hip[s], 2: lam * design.p_knee[s], 3: lam * design.p_ankle[s]}
    for k, jname in ((1, "hip"), (2, "knee"), (3, "ankle")):
        origin = seg_origin[k]
        if length_joints and k in (2, 3):
            # spec 11.4b2: a massless prismatic joint along the static unit vector before the joint
            u = origin / safe_norm(origin)
            joints.append(
                Joint("prismatic", u, parent + len(joints), origin, name=f"{prefix}{jname}_len")
            )
            bodies.append(Body(jnp.zeros((), dt), zero3, jnp.zeros((3, 3), dt)))
            origin = zero3
        for a, (axis, ax_name) in enumerate(zip(_EULER_AXES, ("flex", "add", "rot"))):
            joints.append(
                Joint(
                    "revolute",
                    axis,
                    parent + len(joints),
                    origin if a == 0 else zero3,
                    name=f"{prefix}{jname}_{ax_name}",
                )
            )
            if a < 2:
                bodies.append(Body(jnp.zeros((), dt), zero3, jnp.zeros((3, 3), dt)))
            else:
                bodies.append(
                    Body(m[k], c[k], I[k], name=f"{prefix}{('thigh', 'shank', 'foot')[k - 1]}")
                )
    return joints, bodies


def _root_joints(m, c, I):
    dt = m.dtype
    zero3 = jnp.zeros(3, dt)
    joints, bodies = [], []
    for i, (kind, axis) in enumerate(_ROOT_AXES + tuple(("revolute", a) for a in _EULER_AXES)):
        joints.append(Joint(kind, axis, i - 1, zero3, name=JOINT_NAMES[i]))
        if i < 5:
            bodies.append(Body(jnp.zeros((), dt), zero3, jnp.zeros((3, 3), dt)))
        else:
            bodies.append(Body(m[0], c[0], I[0], name="hat"))
    return joints, bodies


def build(design: Design, side: str = "left", length_joints: bool = False) -> Model:
    """The 15-joint chain of spec 2 for one leg, as a generic Model.

    Args:
        design: the Design.
        side: "left" or "right" (spec 9: the right HJC, geometry and no added mass).
        length_joints: insert massless prismatic joints along the static thigh and shank axes
            before the knee and ankle joints (spec 11.4b2): 17 coordinates, ordered
            [root(6), hip(3), knee_len, knee(3), ankle_len, ankle(3)].
    Returns:
        Model with 15 (or 17) bodies; massive bodies at indices BODY_UB, BODY_TH, BODY_SH, BODY_FT
        (with length_joints: 5, 8, 12, 16). Gravity (0, 0, -design.gravity).
    """
    m, c, I = segment_parameters(design, side)
    joints, bodies = _root_joints(m, c, I)
    lj, lb = _leg_joints(design, side, 5, m, c, I, length_joints)
    g = design.gravity
    dt = m.dtype
    return Model.from_tree(
        joints + lj, bodies + lb, gravity=jnp.stack([0 * g, 0 * g, -g]), dtype=dt
    )


def build_tree(design: Design) -> Model:
    """The two-leg tree of spec 9: six root joints, the HAT, then the left and right leg branches.

    Returns:
        Model with 24 bodies: 0-5 root and HAT (as the chain), 6-14 the left leg (hip, knee,
        ankle), 15-23 the right leg. The added mass goes to ``design.added_mass_side``.
    """
    mL, cL, IL = segment_parameters(design, "left")
    mR, cR, IR = segment_parameters(design, "right")
    joints, bodies = _root_joints(mL, cL, IL)
    lj, lb = _leg_joints(design, "left", 5, mL, cL, IL, False, prefix="l_")
    rj, rb = _leg_joints(design, "right", 5, mR, cR, IR, False, prefix="r_")
    # the right branch starts again at the HAT (body 5): re-parent its first joint
    rj = [
        dataclasses.replace(j, parent=(5 if k == 0 else j.parent + len(lj)))
        for k, j in enumerate(rj)
    ]
    g = design.gravity
    return Model.from_tree(
        joints + lj + rj, bodies + lb + rb, gravity=jnp.stack([0 * g, 0 * g, -g]), dtype=mL.dtype
    )


def chain_frames(design: Design, q, side: str = "left"):
    """World orientation and origin of {UB}, {TH}, {SH}, {FT} from the chain's FK (one sample).

    Returns:
        (R (4, 3, 3), o (4, 3)).
    """
    R, p = forward_kinematics(build(design, side), check_shape(q, (N_DOF,), "q"))
    idx = jnp.array([BODY_UB, BODY_TH, BODY_SH, BODY_FT])
    return R[idx], p[idx]


# ----------------------------------------------------------------------------- inverse dynamics


def _f_ext(design: Design, model: Model, q, grf, cop, free_moment, cop_local, foot: int):
    if design.cop_reference == "foot_fixed":
        if cop_local is None:
            raise ValueError(
                "cop_local (the COP in the measured foot frame, see cop_in_foot) is required when "
                "design.cop_reference == 'foot_fixed'"
            )
        # spec 7.3 foot_fixed: the COP is attached to the foot: c = o_15 + R_15 r
        R, p = forward_kinematics(model, q)
        r = check_shape(cop_local, (3,), "cop_local", R.dtype)
        cop = p[foot] + R[foot] @ r
    w, _ = ground_wrench(design, grf, cop, free_moment)
    return jnp.zeros((model.nb, 6), w.dtype).at[foot].set(w)


def _check_design(design):
    if not isinstance(design, Design):
        raise ValueError(f"design must be a gait_chain Design, got {type(design).__name__}")


def _check_state(model: Model, q, qd, qdd):
    out = []
    for name, x in (("q", q), ("qd", qd), ("qdd", qdd)):
        x = real_array(x, name)
        if x.shape != (model.nb,):
            raise ValueError(f"{name} must have shape ({model.nb},), got {x.shape}")
        out.append(x)
    return out


def inverse_dynamics_sample(
    design: Design,
    q,
    qd,
    qdd,
    grf,
    cop,
    free_moment=0.0,
    side: str = "left",
    cop_local=None,
    length_joints=False,
):
    """Generalised forces of the chain at one sample (spec 6-7), by the library's RNEA.

    Args:
        design: the Design.
        q, qd, qdd: (15,) (or (17,) with length_joints) joint coordinates, rates, accelerations.
        grf: (3,) N ground force on the foot, {G}; cop: (3,) m COP, {G}; free_moment: N m.
        side: "left" or "right".
        cop_local: (3,) COP in the measured foot frame (required for cop_reference "foot_fixed").
        length_joints: the chain of spec 11.4b2 (see :func:`build`).
    Returns:
        tau (15,) (or (17,)): tau = M qdd + h + g - J_foot^T w_ext (N, N m), raw signs (spec 8.3).
    """
    model = build(design, side, length_joints)
    q, qd, qdd = _check_state(model, q, qd, qdd)
    foot = model.nb - 1
    f_ext = _f_ext(design, model, q, grf, cop, free_moment, cop_local, foot)
    return rnea(model, q, qd, qdd, f_ext)


def _check_series(name, x, T, tail, dtype):
    x = real_array(x, name).astype(dtype)
    if x.shape == tail and tail == ():
        return jnp.broadcast_to(x, (T,))
    if x.shape != (T,) + tail:
        raise ValueError(f"{name} must have shape {(T,) + tail}, got {x.shape}")
    return x


def _check_nan_inputs(grf, cop, thr):
    g, c = concrete(grf), concrete(cop)
    if g is None or c is None:
        return
    if not np.all(np.isfinite(g)):
        bad = np.flatnonzero(~np.all(np.isfinite(g), axis=-1))
        raise ValueError(f"grf contains NaN/inf (samples {bad[:10].tolist()})")
    thr = None if thr is None else concrete(thr)
    # with per-frame designs (design_axis=0) the threshold may vary: use the smallest
    contact = g[..., 2] > (0.0 if thr is None else float(np.min(thr)))
    badc = contact & ~np.all(np.isfinite(c), axis=-1)
    if np.any(badc):
        raise ValueError(
            f"cop contains NaN/inf where the foot is in contact (samples {np.flatnonzero(badc)[:10].tolist()})"
        )


def inverse_dynamics(
    design: Design,
    q,
    qd,
    qdd,
    grf,
    cop,
    free_moment=0.0,
    side: str = "left",
    cop_local=None,
    design_axis=None,
    length_joints: bool = False,
):
    """Joint moments over a trial: :func:`inverse_dynamics_sample` vmapped over T samples.

    Args:
        design: the Design (shared by all samples), or with ``design_axis=0`` a Design whose
            leaves have a leading T axis (per-frame geometry, spec 11.4b1).
        q, qd, qdd: (T, 15) joint coordinates, rates, accelerations.
        grf: (T, 3) N ground force on the foot, {G}; cop: (T, 3) m COP, {G} (NaN allowed out of
            contact); free_moment: scalar or (T,) N m.
        side: "left" or "right".
        cop_local: (T, 3) COP in the measured foot frame (cop_reference "foot_fixed").
        design_axis: None or 0.
        length_joints: the 17-coordinate chain of spec 11.4b2.
    Returns:
        tau (T, 15): raw generalised forces (tau[:, 6:9] hip, 9:12 knee, 12:15 ankle; N m).
    Raises:
        ValueError: bad shapes; NaN in a concrete grf, or in cop during contact.
    """
    _check_design(design)
    side_index(side)
    if not isinstance(length_joints, bool | np.bool_):
        raise ValueError(f"length_joints must be True or False, got {length_joints!r}")
    n = N_DOF + (2 if length_joints else 0)
    q = real_array(q, "q")
    if q.ndim != 2 or q.shape[1] != n:
        raise ValueError(f"q must have shape (T, {n}), got {q.shape}")
    T = q.shape[0]
    dt = jnp.result_type(q, design.body_mass)
    qd = _check_series("qd", qd, T, (n,), dt)
    qdd = _check_series("qdd", qdd, T, (n,), dt)
    grf = _check_series("grf", grf, T, (3,), dt)
    cop = _check_series("cop", cop, T, (3,), dt)
    Tz = _check_series("free_moment", free_moment, T, (), dt)
    if design_axis not in (None, 0):
        raise ValueError(f"design_axis must be None or 0, got {design_axis!r}")
    _check_nan_inputs(grf, cop, design.contact_threshold)
    cl = None if cop_local is None else _check_series("cop_local", cop_local, T, (3,), dt)

    def one(d, qk, qdk, qddk, gk, ck, tk, clk):
        return inverse_dynamics_sample(d, qk, qdk, qddk, gk, ck, tk, side, clk, length_joints)

    return jax.vmap(one, in_axes=(design_axis, 0, 0, 0, 0, 0, 0, None if cl is None else 0))(
        design, q, qd, qdd, grf, cop, Tz, cl
    )


def inverse_dynamics_tree_sample(design: Design, q, qd, qdd, grf, cop, free_moment=(0.0, 0.0)):
    """Generalised forces of the two-leg tree (spec 9) at one sample.

    Args:
        q, qd, qdd: (24,) [root and HAT (6), left hip/knee/ankle (9), right (9)].
        grf, cop: (2, 3) per foot (row 0 left, row 1 right), {G}; free_moment: (2,).
    Returns:
        tau (24,).
    """
    model = build_tree(design)
    q, qd, qdd = _check_state(model, q, qd, qdd)
    dt = q.dtype
    grf = check_shape(grf, (2, 3), "grf", dt)
    cop = check_shape(cop, (2, 3), "cop", dt)
    Tz = check_shape(free_moment, (2,), "free_moment", dt)
    wL, _ = ground_wrench(design, grf[0], cop[0], Tz[0])
    wR, _ = ground_wrench(design, grf[1], cop[1], Tz[1])
    f_ext = jnp.zeros((model.nb, 6), dt).at[14].set(wL).at[23].set(wR)
    return rnea(model, q, qd, qdd, f_ext)


# ----------------------------------------------------------------------------- joint loads


def joint_loads_sample(
    design: Design, q, qd, qdd, grf, cop, free_moment=0.0, side="left", cop_local=None
):
    """Full moment and force vectors at the hip, knee and ankle (spec 8.2), one sample.

    Returns:
        dict with, for j in ("hip", "knee", "ankle"): ``{j}_moment_world``, ``{j}_force_world``,
        ``{j}_moment_distal``, ``{j}_force_distal``, ``{j}_moment_proximal``,
        ``{j}_force_proximal`` (3,) each: the wrench the proximal segment exerts on the distal one,
        moment about the joint centre (N m, N), in {G}, the distal and the proximal segment frame;
        and ``tau`` (15,) the joint-axis projections (= :func:`inverse_dynamics_sample`).
    """
    model = build(design, side)
    q, qd, qdd = _check_state(model, q, qd, qdd)
    f_ext = _f_ext(design, model, q, grf, cop, free_moment, cop_local, BODY_FT)
    W = joint_wrenches(model, q, qd, qdd, f_ext)
    R, _ = forward_kinematics(model, q)
    out = {}
    for j, dist, prox in (
        ("hip", BODY_TH, BODY_UB),
        ("knee", BODY_SH, BODY_TH),
        ("ankle", BODY_FT, BODY_SH),
    ):
        n, f = W[dist, :3], W[dist, 3:]
        out[f"{j}_moment_world"], out[f"{j}_force_world"] = n, f
        out[f"{j}_moment_distal"], out[f"{j}_force_distal"] = R[dist].T @ n, R[dist].T @ f
        out[f"{j}_moment_proximal"], out[f"{j}_force_proximal"] = R[prox].T @ n, R[prox].T @ f
    out["tau"] = rnea(model, q, qd, qdd, f_ext)
    return out


def joint_loads(design: Design, q, qd, qdd, grf, cop, free_moment=0.0, side="left", cop_local=None):
    """:func:`joint_loads_sample` over T samples: dict of (T, 3) arrays and tau (T, 15).

    Args:
        as :func:`inverse_dynamics` (q, qd, qdd (T, 15); grf, cop (T, 3); free_moment scalar or
        (T,); cop_local (T, 3) or None).
    Raises:
        ValueError: naming the argument: bad shapes or dtypes, None, a non-Design design; NaN in
        a concrete grf, or in cop during contact.
    """
    _check_design(design)
    side_index(side)
    q = real_array(q, "q")
    if q.ndim != 2 or q.shape[1] != N_DOF:
        raise ValueError(f"q must have shape (T, {N_DOF}), got {q.shape}")
    T = q.shape[0]
    dt = jnp.result_type(q, design.body_mass)
    qd = _check_series("qd", qd, T, (N_DOF,), dt)
    qdd = _check_series("qdd", qdd, T, (N_DOF,), dt)
    grf = _check_series("grf", grf, T, (3,), dt)
    cop = _check_series("cop", cop, T, (3,), dt)
    Tz = _check_series("free_moment", free_moment, T, (), dt)
    if cop_local is not None:
        cop_local = _check_series("cop_local", cop_local, T, (3,), dt)
    _check_nan_inputs(grf, cop, design.contact_threshold)
    return jax.vmap(
        lambda *a: joint_loads_sample(design, *a[:6], side, a[6]),
        in_axes=(0, 0, 0, 0, 0, 0, None if cop_local is None else 0),
    )(q, qd, qdd, grf, cop, Tz, cop_local)


# ----------------------------------------------------------------------------- signs and mirror


def anatomical_sign(side: str = "left") -> np.ndarray:
    """Sign factors of spec 8.3 (15,): anatomical = sign * raw (1 for the six root DOFs).

    Positive = hip flexion, knee flexion, ankle dorsiflexion, adduction/varus/inversion and
    internal rotation, on both sides.
    """
    s = side_index(side)
    lr = -1.0 if s == 0 else 1.0
    sign = np.ones(N_DOF)
    for j0, flex in ((6, -1.0), (9, 1.0), (12, -1.0)):
        sign[j0] = flex
        sign[j0 + 1] = sign[j0 + 2] = lr
    return sign


def anatomical(x, side: str = "left"):
    """q or tau (..., 15) in the anatomical sign convention of spec 8.3."""
    x = real_array(x, "x")
    if x.shape[-1:] != (N_DOF,):
        raise ValueError(f"x must have a last axis of {N_DOF}, got {x.shape}")
    return x * jnp.asarray(anatomical_sign(side), x.dtype)


def mirror_state(q, grf, cop, free_moment):
    """The mirror image through the X-Z plane (spec 9): (S q, diag(1,-1,1) F, diag(1,-1,1) c, -T_z).

    Works for single samples or time series (last axis 15 resp. 3).

    Raises:
        ValueError: naming the argument: q not (..., 15), grf or cop not (..., 3), None, a
        string or complex value.
    """
    out = []
    for name, x, n in (("q", q, N_DOF), ("grf", grf, 3), ("cop", cop, 3)):
        x = real_array(x, name)
        if x.shape[-1:] != (n,):
            raise ValueError(f"{name} must have a last axis of {n}, got shape {x.shape}")
        out.append(x)
    q, grf, cop = out
    D = jnp.array([1.0, -1.0, 1.0], grf.dtype)
    return (
        q * jnp.asarray(MIRROR_SIGN, q.dtype),
        grf * D,
        cop * jnp.array([1.0, -1.0, 1.0], cop.dtype),
        -real_array(free_moment, "free_moment"),
    )
