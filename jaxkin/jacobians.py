"""Point and body Jacobians of a kinematic tree, and the bias acceleration Jdot qdot.

Frames are explicit: ``frame="world"`` gives world coordinates; ``frame="body"`` gives the
coordinates of the body frame. Body Jacobians are ordered [angular; linear] and describe the
velocity of the body-frame origin (not Featherstone's velocity at the world origin).
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxkin.kinematics import body_frames, joint_frames, point_acceleration
from jaxkin.model import Model, check_body, check_model, check_q, check_v
from jaxkin.numerics import real_array

__all__ = ["point_jacobian", "body_jacobian", "point_jdot_qdot", "FRAMES"]

FRAMES = ("world", "body")


def _check(model: Model, body: int, frame: str):
    check_model(model)
    check_body(model, body)
    if frame not in FRAMES:
        raise ValueError(f"frame must be one of {FRAMES}, got {frame!r}")


def point_jacobian(model: Model, q, body: int, point=(0.0, 0.0, 0.0), frame: str = "world"):
    """Linear-velocity Jacobian of a point fixed on a body: v = J qd.

    Args:
        model: the tree.
        q: (nb,) joint coordinates.
        body: index of the body carrying the point (static).
        point: (3,) the point in the body's frame (m).
        frame: "world" (default) or "body": the coordinates in which v is expressed.
    Returns:
        J (3, nv) (columns in the qvel layout for ball/free joints).
    """
    _check(model, body, frame)
    point = real_array(point, "point", (3,))
    if not model.simple:
        Rs, ps, _, S = body_frames(model, q)
        x = ps[body] + Rs[body] @ jnp.asarray(point, dtype=Rs[0].dtype)
        # point velocity per unit rate: v_O + omega x x, from the spatial columns at the origin
        J = _general_columns(model, body, S, lambda Sj: Sj[3:] + jnp.cross(Sj[:3], x, axis=0))
        return J if frame == "world" else Rs[body].T @ J
    q = check_q(model, q)
    R, p, s = joint_frames(model, q)
    x = p[body] + R[body] @ jnp.asarray(point, dtype=R.dtype)
    anc = set(model.ancestors(body))
    cols = []
    for j in range(model.nb):
        if j not in anc:
            cols.append(jnp.zeros(3, R.dtype))
        elif model.kinds[j] == "revolute":
            cols.append(jnp.cross(s[j], x - p[j]))
        else:
            cols.append(s[j])
    J = jnp.stack(cols, axis=1)
    return J if frame == "world" else R[body].T @ J


def _general_columns(model: Model, body: int, S, col):
    """Stack col(S_j) (k, nv_j) for the ancestors j of body, zeros elsewhere: (k, nv)."""
    anc = set(model.ancestors(body))
    blocks = []
    k = None
    for j in range(model.nb):
        if j in anc:
            blocks.append(col(S[j]))
            k = blocks[-1].shape[0]
        else:
            blocks.append(None)
    return jnp.concatenate(
        [
            jnp.zeros((k, S[j].shape[1]), S[j].dtype) if b is None else b
            for j, b in enumerate(blocks)
        ],
        axis=1,
    )


def body_jacobian(model: Model, q, body: int, frame: str = "world"):
    """Jacobian of the body's angular velocity and its origin's velocity, (6, nv) [w; v]."""
    _check(model, body, frame)
    if not model.simple:
        Rs, ps, _, S = body_frames(model, q)
        x = ps[body]
        J = _general_columns(
            model,
            body,
            S,
            lambda Sj: jnp.concatenate([Sj[:3], Sj[3:] + jnp.cross(Sj[:3], x, axis=0)]),
        )
        if frame == "body":
            Rb = Rs[body]
            J = jnp.concatenate([Rb.T @ J[:3], Rb.T @ J[3:]], axis=0)
        return J
    q = check_q(model, q)
    R, p, s = joint_frames(model, q)
    anc = set(model.ancestors(body))
    cols = []
    for j in range(model.nb):
        z = jnp.zeros(3, R.dtype)
        if j not in anc:
            cols.append(jnp.concatenate([z, z]))
        elif model.kinds[j] == "revolute":
            cols.append(jnp.concatenate([s[j], jnp.cross(s[j], p[body] - p[j])]))
        else:
            cols.append(jnp.concatenate([z, s[j]]))
    J = jnp.stack(cols, axis=1)
    if frame == "body":
        J = jnp.concatenate([R[body].T @ J[:3], R[body].T @ J[3:]], axis=0)
    return J


def point_jdot_qdot(model: Model, q, qd, body: int, point=(0.0, 0.0, 0.0)):
    """Jdot(q, qd) qd of :func:`point_jacobian` (world frame): the point's acceleration at qdd = 0."""
    _check(model, body, "world")
    qd = check_v(model, qd, "qd")
    return point_acceleration(model, q, qd, jnp.zeros_like(qd), body, point)
