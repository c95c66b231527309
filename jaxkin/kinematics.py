"""Forward kinematics of a kinematic tree: body poses, joint axes, velocities, accelerations.

Ball and free joints (see :class:`jaxkin.Joint` for their coordinates) take the general path
(:func:`multi_joint_frame`, per-body motion subspaces S_i (6, nv_i)); a model of revolute and
prismatic joints only keeps the one-coordinate path, specialised at trace time.

All outputs are in world coordinates. Spatial velocities/accelerations of a body are given at
the world origin (Featherstone's convention in the world frame): ``V = [omega; v_O]`` with v_O
the velocity of the body-fixed point that coincides with the world origin. Use
:func:`point_velocity` for the velocity of a point.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.model import Model, check_body, check_model, check_q, check_v
from jaxkin.numerics import real_array
from jaxkin.spatial import quat_to_matrix, rot_axis, skew

__all__ = [
    "forward_kinematics",
    "joint_frames",
    "body_velocities",
    "body_motion",
    "BodyMotion",
    "joint_frame",
    "multi_joint_frame",
    "body_frames",
    "motion_axis",
    "motion_subspace",
    "motion_step",
    "point_position",
    "point_velocity",
    "point_acceleration",
]


def _rmul_elementary(M, code: int, c, s):
    """M @ R_code(angle), R elementary about x/y/z, with c = cos, s = sin of the angle."""
    if M is None:  # identity: the elementary rotation itself
        one = jnp.ones_like(c)
        z = jnp.zeros_like(c)
        if code == 0:
            return jnp.stack([jnp.stack([one, z, z]), jnp.stack([z, c, -s]), jnp.stack([z, s, c])])
        if code == 1:
            return jnp.stack([jnp.stack([c, z, s]), jnp.stack([z, one, z]), jnp.stack([-s, z, c])])
        return jnp.stack([jnp.stack([c, -s, z]), jnp.stack([s, c, z]), jnp.stack([z, z, one])])
    m0, m1, m2 = M[:, 0], M[:, 1], M[:, 2]
    if code == 0:
        cols = (m0, c * m1 + s * m2, c * m2 - s * m1)
    elif code == 1:
        cols = (c * m0 - s * m2, m1, s * m0 + c * m2)
    else:
        cols = (c * m0 + s * m1, c * m1 - s * m0, m2)
    return jnp.stack(cols, axis=1)


def _joint_frame_args(R_parent, p_parent, rotation, origin):
    """Checked (R_parent, p_parent, rotation, origin) of a joint_frame / multi_joint_frame call."""
    if (R_parent is None) != (p_parent is None):
        raise ValueError("R_parent and p_parent must both be arrays or both None (the world)")
    if R_parent is not None:
        R_parent = real_array(R_parent, "R_parent", (3, 3))
        p_parent = real_array(p_parent, "p_parent", (3,))
    return (
        R_parent,
        p_parent,
        real_array(rotation, "rotation", (3, 3)),
        real_array(origin, "origin", (3,)),
    )


def joint_frame(
    R_parent,
    p_parent,
    rotation,
    origin,
    axis,
    q,
    revolute,
    axis_code: int = -1,
    axis_sign: float = 1.0,
    rot_identity: bool = False,
):
    """One outward step of the pose pass: a body's world pose and joint axis from its parent's.

    R = R_parent R_0 R_joint(q) (revolute) or R_parent R_0 (prismatic), p = p_parent + R_parent o
    (+ s q for a prismatic joint), s = R_parent R_0 a, with (o, R_0) the joint frame in the parent
    frame at q = 0 and a the joint axis in that frame.

    Args:
        R_parent, p_parent: (3, 3), (3,) the parent body's world orientation and origin (m), or
            None for the world (identity, origin: the products are skipped at trace time).
        rotation: (3, 3) R_0; origin: (3,) o (m); axis: (3,) unit a, joint frame.
        q: scalar joint coordinate (rad or m).
        revolute: the joint kind, a Python bool (branch folded at trace time) or a traced bool
            scalar (both kinds evaluated, one selected: for a ``lax.scan`` over mixed bodies).
        axis_code: 0/1/2 when ``axis`` is known at trace time to be +-x/+-y/+-z (elementary
            rotation, static bool ``revolute`` only), -1 generic (Rodrigues).
        axis_sign: the sign of that coordinate axis (used with ``axis_code`` >= 0).
        rot_identity: True when ``rotation`` is known to be the identity (product skipped).
    Returns:
        (R (3, 3), p (3,), s (3,)): the body's world orientation, origin (m) and unit joint
        axis, world frame.
    """
    R_parent, p_parent, rotation, origin = _joint_frame_args(R_parent, p_parent, rotation, origin)
    axis = real_array(axis, "axis", (3,))
    q = real_array(q, "q", ())
    if not isinstance(revolute, bool | np.bool_):
        revolute = real_array(revolute, "revolute", ()) != 0  # a traced kind (lax.scan)
    # joint frame at zero displacement
    if rot_identity:
        Rf = R_parent
    else:
        Rf = rotation if R_parent is None else R_parent @ rotation
    pj = origin if R_parent is None else p_parent + R_parent @ origin
    code, sign = axis_code, axis_sign
    if code >= 0:
        s_w = (jnp.eye(3, dtype=q.dtype)[code] if Rf is None else Rf[:, code]) * sign
    else:
        s_w = axis if Rf is None else Rf @ axis
    if not isinstance(revolute, (bool, np.bool_)):
        # traced kind: a zero angle (prismatic) or a zero displacement (revolute)
        Rj = rot_axis(axis, jnp.where(revolute, q, 0.0))
        R = Rj if Rf is None else Rf @ Rj
        return R, pj + jnp.where(revolute, 0.0, q) * s_w, s_w
    if revolute:
        if code >= 0:
            R = _rmul_elementary(Rf, code, jnp.cos(q), sign * jnp.sin(q))
        else:
            Rj = rot_axis(axis, q)
            R = Rj if Rf is None else Rf @ Rj
        return R, pj, s_w
    R = jnp.eye(3, dtype=q.dtype) if Rf is None else Rf
    return R, pj + s_w * q, s_w


def multi_joint_frame(kind: str, R_parent, p_parent, rotation, origin, q, rot_identity=False):
    """One outward step for a ball or free joint: the body's world pose and motion subspace.

    ball: R = R_f Rq(q), p = p_f; free: R = R_f Rq(q[3:]), p = p_f + R_f q[:3], with
    (p_f, R_f) = (p_parent + R_parent o, R_parent R_0) the joint frame in the world and Rq the
    rotation of a (w, x, y, z) quaternion (normalised, as MuJoCo does).

    Args:
        kind: "ball" or "free" (static).
        R_parent, p_parent: the parent's world pose, or None for the world.
        rotation, origin: (3, 3) R_0 and (3,) o, the joint frame in the parent frame.
        q: (4,) quaternion (ball) or (7,) position and quaternion (free).
        rot_identity: True when R_0 is known to be the identity.
    Returns:
        (R (3, 3), p (3,), S): S (6, nv) the world-frame motion subspace at the world origin,
        [angular; linear] per unit velocity: ball, the three body-frame rotation rates about p,
        S = [R; [p]x R]; free, first the three translation rates along the joint frame's axes,
        [0; R_f], then the three body-frame rotation rates.
    """
    if kind not in ("ball", "free"):
        raise ValueError(f"kind must be 'ball' or 'free', got {kind!r}")
    R_parent, p_parent, rotation, origin = _joint_frame_args(R_parent, p_parent, rotation, origin)
    q = real_array(q, "q", (4,) if kind == "ball" else (7,))
    if rot_identity:
        Rf = R_parent
    else:
        Rf = rotation if R_parent is None else R_parent @ rotation
    pj = origin if R_parent is None else p_parent + R_parent @ origin
    quat = q if kind == "ball" else q[3:]
    Rq = quat_to_matrix(quat)
    R = Rq if Rf is None else Rf @ Rq
    if kind == "ball":
        p = pj
    else:
        p = pj + (q[:3] if Rf is None else Rf @ q[:3])
    S_rot = jnp.concatenate([R, skew(p) @ R], axis=0)
    if kind == "ball":
        return R, p, S_rot
    Rf3 = jnp.eye(3, dtype=R.dtype) if Rf is None else Rf
    S_lin = jnp.concatenate([jnp.zeros((3, 3), R.dtype), Rf3], axis=0)
    return R, p, jnp.concatenate([S_lin, S_rot], axis=1)


def body_frames(model: Model, q):
    """The pose pass for any model: per-body R, p, joint axis s and motion subspace S_i.

    Args:
        model: the tree (any joint kinds).
        q: (nq,) joint coordinates.
    Returns:
        (R list of (3, 3), p list of (3,), s list of (3,) (zero for ball/free), S list of
        (6, nv_i)), world frame, body order.
    """
    if not isinstance(model, Model):
        raise ValueError(f"model must be a jaxkin.Model, got {type(model).__name__}")
    q = check_q(model, real_array(q, "q"))
    Rs, ps, ss, Ss = [], [], [], []
    for i in range(model.nb):
        k = model.parents[i]
        a, b = model.q_slice[i]
        kind = model.kinds[i]
        Rp = None if k < 0 else Rs[k]
        pp = None if k < 0 else ps[k]
        if kind in ("revolute", "prismatic"):
            R, p, s = joint_frame(
                Rp,
                pp,
                model.rotation[i],
                model.origin[i],
                model.axis[i],
                q[a],
                kind == "revolute",
                axis_code=model.axis_code[i],
                axis_sign=model.axis_sign[i],
                rot_identity=model.rot_identity[i],
            )
            S = motion_axis(p, s, kind == "revolute")[:, None]
        else:
            R, p, S = multi_joint_frame(
                kind, Rp, pp, model.rotation[i], model.origin[i], q[a:b], model.rot_identity[i]
            )
            s = jnp.zeros(3, R.dtype)
        Rs.append(R)
        ps.append(p)
        ss.append(s)
        Ss.append(S)
    return Rs, ps, ss, Ss


def joint_frames(model: Model, q):
    """Per-body world pose and world joint axis (the pose pass, :func:`joint_frame` per body).

    Args:
        model: the tree.
        q: (nq,) joint coordinates (rad or m; quaternions for ball/free joints).
    Returns:
        R (nb, 3, 3) body orientations, p (nb, 3) body origins (= joint origins after a
        prismatic displacement), s (nb, 3) unit joint axes (zero rows for ball/free joints),
        world frame.
    """
    check_model(model)
    if not model.simple:
        Rs, ps, ss, _ = body_frames(model, q)
        return jnp.stack(Rs), jnp.stack(ps), jnp.stack(ss)
    q = check_q(model, q)
    Rs, ps, ss = [], [], []
    for i in range(model.nb):
        k = model.parents[i]
        R, p, s = joint_frame(
            None if k < 0 else Rs[k],
            None if k < 0 else ps[k],
            model.rotation[i],
            model.origin[i],
            model.axis[i],
            q[i],
            model.kinds[i] == "revolute",
            axis_code=model.axis_code[i],
            axis_sign=model.axis_sign[i],
            rot_identity=model.rot_identity[i],
        )
        Rs.append(R)
        ps.append(p)
        ss.append(s)
    return jnp.stack(Rs), jnp.stack(ps), jnp.stack(ss)


def forward_kinematics(model: Model, q):
    """Body frames in the world.

    Args:
        model: the tree.
        q: (nb,) joint coordinates.
    Returns:
        (R (nb, 3, 3), p (nb, 3)): orientation and origin of each body frame, world frame.
    """
    R, p, _ = joint_frames(model, q)
    return R, p


def motion_axis(p, s, revolute):
    """World-frame motion subspace of one joint at the world origin: [s; p x s] or [0; s].

    Args:
        p: (3,) the joint's world position (m); s: (3,) its unit world axis.
        revolute: Python bool (folded at trace time) or traced bool scalar (selected).
    Returns:
        S (6,) [angular; linear]: the body's spatial velocity at the world origin per unit rate.
    """
    p, s = real_array(p, "p", (3,)), real_array(s, "s", (3,))
    if not isinstance(revolute, bool | np.bool_):
        revolute = real_array(revolute, "revolute", ()) != 0
    if isinstance(revolute, (bool, np.bool_)):
        if revolute:
            return jnp.concatenate([s, jnp.cross(p, s)])
        return jnp.concatenate([jnp.zeros_like(s), s])
    return jnp.where(
        revolute, jnp.concatenate([s, jnp.cross(p, s)]), jnp.concatenate([jnp.zeros_like(s), s])
    )


def motion_subspace(model: Model, p, s):
    """World-frame motion subspaces S (nb, 6) = [s; p x s] (revolute) or [0; s] (prismatic)."""
    check_model(model)
    p = real_array(p, "p", (model.nb, 3))
    s = real_array(s, "s", (model.nb, 3))
    return jnp.stack(
        [motion_axis(p[i], s[i], model.kinds[i] == "revolute") for i in range(model.nb)]
    )


def _crm_mul(V, M):
    """crm(V) @ M = V x M for spatial motion vectors V = [w; v], M = [m_w; m_v]."""
    w, v = V[:3], V[3:]
    return jnp.concatenate([jnp.cross(w, M[:3]), jnp.cross(w, M[3:]) + jnp.cross(v, M[:3])])


def motion_step(S, qd, qdd, V_parent, A_parent):
    """One outward step of the velocity / acceleration pass (Featherstone eq. 5.7, world frame).

    v_i = v_parent + S qd,  a_i = a_parent + (S qdd + v_i x S qd), spatial at the world origin
    (S is constant in the body, so its rate is v_i x S).

    Args:
        S: (6,) the joint's motion subspace (:func:`motion_axis`).
        qd, qdd: scalar joint rate and acceleration; ``qdd`` None skips the acceleration.
        V_parent, A_parent: (6,) the parent's spatial velocity and acceleration, or None for
            the world at rest (``A_parent`` carries a base acceleration such as [0; -g]).
    Returns:
        (V (6,), A (6,) or None).
    """
    S, qd = real_array(S, "S", (6,)), real_array(qd, "qd", ())
    if qdd is not None:
        qdd = real_array(qdd, "qdd", ())
    if V_parent is not None:
        V_parent = real_array(V_parent, "V_parent", (6,))
    if A_parent is not None:
        A_parent = real_array(A_parent, "A_parent", (6,))
    vJ = S * qd
    V = vJ if V_parent is None else V_parent + vJ
    if qdd is None:
        return V, None
    A = S * qdd + _crm_mul(V, vJ)
    return V, (A if A_parent is None else A_parent + A)


class BodyMotion(NamedTuple):
    """Every body's pose and spatial motion (world frame; spatial vectors at the world origin).

    Attributes:
        R: (nb, 3, 3) orientations. p: (nb, 3) origins (m). s: (nb, 3) unit joint axes.
        S: (nb, 6) motion subspaces; for a model with ball/free joints, a tuple of (6, nv_i). V: (nb, 6) spatial velocities [omega; v_O].
        A: (nb, 6) spatial accelerations [omega_dot; a_O] (None when no qdd was given).
    """

    R: jax.Array
    p: jax.Array
    s: jax.Array
    S: jax.Array
    V: jax.Array
    A: jax.Array | None


def body_motion(model: Model, q, qd, qdd=None, base_acceleration=None) -> BodyMotion:
    """The outward pass: poses, velocities and (optionally) accelerations of every body.

    Unrolled at trace time (:func:`joint_frame` and :func:`motion_step` per body, in body order).

    Args:
        model: the tree.
        q, qd: (nb,) joint coordinates and rates.
        qdd: optional (nb,) joint accelerations (None: no accelerations).
        base_acceleration: optional (6,) spatial acceleration of the world [angular; linear],
            e.g. [0; -g] to fold gravity into the accelerations (Featherstone sec. 5.3); None =
            an inertial world.
    Returns:
        :class:`BodyMotion`; the accelerations (including ``base_acceleration``) give the
        classical point accelerations by :func:`point_acceleration`'s formula.
    """
    check_model(model)
    if base_acceleration is not None:
        base_acceleration = real_array(base_acceleration, "base_acceleration", (6,))
    if not model.simple:
        return _body_motion_general(model, q, qd, qdd, base_acceleration)
    qd = check_q(model, qd, "qd")
    if qdd is not None:
        qdd = check_q(model, qdd, "qdd")
    R, p, s = joint_frames(model, q)
    S = motion_subspace(model, p, s)
    a0 = None if base_acceleration is None else jnp.asarray(base_acceleration).astype(R.dtype)
    V, A = [], []
    for i in range(model.nb):
        k = model.parents[i]
        Vi, Ai = motion_step(
            S[i],
            qd[i],
            None if qdd is None else qdd[i],
            None if k < 0 else V[k],
            a0 if k < 0 else A[k],
        )
        V.append(Vi)
        A.append(Ai)
    return BodyMotion(R, p, s, S, jnp.stack(V), None if qdd is None else jnp.stack(A))


def _body_motion_general(model: Model, q, qd, qdd, base_acceleration) -> BodyMotion:
    """:func:`body_motion` for any joint kinds: v_i = v_k + S_i u_i, a_i = a_k + S_i du_i + c_i.

    c_i = v_i x (S_i u_i) for the joints whose motion axes are fixed in the body (revolute,
    prismatic, ball); a free joint's translation axes are fixed in the parent instead, so
    c_i = v_k x (S_lin u_lin) + v_i x (S_rot u_rot) (Featherstone eq. 5.7 with S-dot per
    column; with a world parent this is MuJoCo's cdof_dot).
    """
    qd = check_v(model, qd, "qd")
    if qdd is not None:
        qdd = check_v(model, qdd, "qdd")
    Rs, ps, ss, Ss = body_frames(model, q)
    dt = Rs[0].dtype
    a0 = None if base_acceleration is None else jnp.asarray(base_acceleration).astype(dt)
    V, A = [], []
    for i in range(model.nb):
        k = model.parents[i]
        a, b = model.v_slice[i]
        S = Ss[i]
        Vp = None if k < 0 else V[k]
        vJ = S @ qd[a:b]
        Vi = vJ if Vp is None else Vp + vJ
        Ai = None
        if qdd is not None:
            if model.kinds[i] == "free":
                vlin = S[:, :3] @ qd[a : a + 3]
                c = _crm_mul(Vi, vJ - vlin)
                if Vp is not None:
                    c = c + _crm_mul(Vp, vlin)
            else:
                c = _crm_mul(Vi, vJ)
            Ai = S @ qdd[a:b] + c
            Ap = a0 if k < 0 else A[k]
            if Ap is not None:
                Ai = Ap + Ai
        V.append(Vi)
        A.append(Ai)
    return BodyMotion(
        jnp.stack(Rs),
        jnp.stack(ps),
        jnp.stack(ss),
        tuple(Ss),
        jnp.stack(V),
        None if qdd is None else jnp.stack(A),
    )


def body_velocities(model: Model, q, qd):
    """Spatial velocity of every body at the world origin, [omega; v_O], world frame (nb, 6)."""
    return body_motion(model, q, qd).V


def point_position(model: Model, q, body: int, point):
    """World position of ``point`` (body frame, m) on ``body``."""
    check_model(model)
    body, point = check_body(model, body), real_array(point, "point", (3,))
    R, p = forward_kinematics(model, q)
    return p[body] + R[body] @ jnp.asarray(point, dtype=R.dtype)


def point_velocity(model: Model, q, qd, body: int, point):
    """World velocity (m/s) of ``point`` (body frame) on ``body``."""
    check_model(model)
    body, point = check_body(model, body), real_array(point, "point", (3,))
    x = point_position(model, q, body, point)
    V = body_velocities(model, q, qd)[body]
    return V[3:] + jnp.cross(V[:3], x)


def point_acceleration(model: Model, q, qd, qdd, body: int, point):
    """World (classical) acceleration of ``point`` on ``body`` (no gravity), m/s^2."""
    check_model(model)
    body, point = check_body(model, body), real_array(point, "point", (3,))
    if qdd is None:
        raise ValueError("qdd must be a real array of shape (nv,), got None")
    R, p, _, _, V, A = body_motion(model, q, qd, qdd)
    x = p[body] + R[body] @ jnp.asarray(point, dtype=R.dtype)
    w, v0 = V[body][:3], V[body][3:]
    al, a0 = A[body][:3], A[body][3:]
    return a0 + jnp.cross(al, x) + jnp.cross(w, v0 + jnp.cross(w, x))
