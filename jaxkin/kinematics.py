"""Forward kinematics of a kinematic tree: body poses, joint axes, velocities, accelerations.

All outputs are in world coordinates. Spatial velocities/accelerations of a body are given at
the world origin (Featherstone's convention in the world frame): ``V = [omega; v_O]`` with v_O
the velocity of the body-fixed point that coincides with the world origin. Use
:func:`point_velocity` for the velocity of a point.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxkin.model import Model, check_q
from jaxkin.spatial import rot_axis

__all__ = [
    "forward_kinematics",
    "joint_frames",
    "body_velocities",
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


def joint_frames(model: Model, q):
    """Per-body world pose and world joint axis.

    Args:
        model: the tree.
        q: (nb,) joint coordinates (rad or m).
    Returns:
        R (nb, 3, 3) body orientations, p (nb, 3) body origins (= joint origins after a
        prismatic displacement), s (nb, 3) unit joint axes, world frame.
    """
    q = check_q(model, q)
    Rs, ps, ss = [], [], []
    for i in range(model.nb):
        k = model.parents[i]
        Rp = None if k < 0 else Rs[k]
        pp = None if k < 0 else ps[k]
        # joint frame at zero displacement
        if model.rot_identity[i]:
            Rf = Rp
        else:
            Rf = model.rotation[i] if Rp is None else Rp @ model.rotation[i]
        o = model.origin[i]
        pj = o if Rp is None else pp + Rp @ o
        code, sign = model.axis_code[i], model.axis_sign[i]
        if code >= 0:
            s_w = (jnp.eye(3, dtype=q.dtype)[code] if Rf is None else Rf[:, code]) * sign
        else:
            s_w = model.axis[i] if Rf is None else Rf @ model.axis[i]
        if model.kinds[i] == "revolute":
            if code >= 0:
                R = _rmul_elementary(Rf, code, jnp.cos(q[i]), sign * jnp.sin(q[i]))
            else:
                Rj = rot_axis(model.axis[i], q[i])
                R = Rj if Rf is None else Rf @ Rj
            p = pj
        else:
            R = jnp.eye(3, dtype=q.dtype) if Rf is None else Rf
            p = pj + s_w * q[i]
        Rs.append(R)
        ps.append(p)
        ss.append(s_w)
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


def motion_subspace(model: Model, p, s):
    """World-frame motion subspaces S (nb, 6) = [s; p x s] (revolute) or [0; s] (prismatic)."""
    cols = []
    for i in range(model.nb):
        if model.kinds[i] == "revolute":
            cols.append(jnp.concatenate([s[i], jnp.cross(p[i], s[i])]))
        else:
            cols.append(jnp.concatenate([jnp.zeros_like(s[i]), s[i]]))
    return jnp.stack(cols)


def body_velocities(model: Model, q, qd):
    """Spatial velocity of every body at the world origin, [omega; v_O], world frame (nb, 6)."""
    qd = check_q(model, qd, "qd")
    _, p, s = joint_frames(model, q)
    S = motion_subspace(model, p, s)
    V = []
    for i in range(model.nb):
        k = model.parents[i]
        vi = S[i] * qd[i]
        V.append(vi if k < 0 else V[k] + vi)
    return jnp.stack(V)


def point_position(model: Model, q, body: int, point):
    """World position of ``point`` (body frame, m) on ``body``."""
    R, p = forward_kinematics(model, q)
    return p[body] + R[body] @ jnp.asarray(point, dtype=R.dtype)


def point_velocity(model: Model, q, qd, body: int, point):
    """World velocity (m/s) of ``point`` (body frame) on ``body``."""
    x = point_position(model, q, body, point)
    V = body_velocities(model, q, qd)[body]
    return V[3:] + jnp.cross(V[:3], x)


def point_acceleration(model: Model, q, qd, qdd, body: int, point):
    """World (classical) acceleration of ``point`` on ``body`` (no gravity), m/s^2."""
    from jaxkin.dynamics import _spatial_kinematics

    R, p, s, S, V, A = _spatial_kinematics(model, q, qd, qdd, gravity=False)
    x = p[body] + R[body] @ jnp.asarray(point, dtype=R.dtype)
    w, v0 = V[body][:3], V[body][3:]
    al, a0 = A[body][:3], A[body][3:]
    return a0 + jnp.cross(al, x) + jnp.cross(w, v0 + jnp.cross(w, x))
