"""Configuration-space operations for models with ball and free joints (nq != nv).

The velocity conventions are MuJoCo's (see :class:`jaxkin.Joint`): a ball joint's velocity is
the body-frame angular velocity; a free joint's is the joint-frame (world) linear velocity of
the body origin followed by the body-frame angular velocity. Integration is therefore MuJoCo's
``mj_integratePos``: q_lin += v_lin dt (a free joint's translation and rotation integrate
separately, on R^3 x SO(3), not on SE(3) as Pinocchio's free-flyer does) and
quat <- quat * exp(omega dt / 2) (right multiplication: omega is in the body frame).
:func:`difference` is its exact inverse (MuJoCo's ``mj_differentiatePos`` with dt = 1).

Quaternions are (w, x, y, z). Everything is pure jax.numpy without a batch axis.

References:
    MuJoCo documentation, "Computation: Notation" (joint coordinates) and the functions
    mj_integratePos / mj_differentiatePos.
    J. Sola, "Quaternion kinematics for the error-state Kalman filter", arXiv:1711.02508
    (2017), sec. 4.3 (exp and log maps of unit quaternions).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.model import Model, check_q, check_v
from jaxkin.numerics import concrete, real_array

__all__ = [
    "integrate",
    "difference",
    "neutral",
    "random_configuration",
    "normalize",
    "quat_mul",
    "quat_conj",
    "quat_exp",
    "quat_log",
]


def _check_model(model):
    if not isinstance(model, Model):
        raise ValueError(f"model must be a jaxkin.Model, got {type(model).__name__}")


def quat_mul(a, b):
    """Hamilton product a * b of (w, x, y, z) quaternions."""
    a, b = real_array(a, "a", (4,)), real_array(b, "b", (4,))
    aw, av = a[0], a[1:]
    bw, bv = b[0], b[1:]
    w = aw * bw - jnp.dot(av, bv)
    v = aw * bv + bw * av + jnp.cross(av, bv)
    return jnp.concatenate([w[None], v])


def quat_conj(a):
    """Conjugate (the inverse of a unit quaternion)."""
    a = real_array(a, "a", (4,))
    return jnp.concatenate([a[:1], -a[1:]])


def quat_exp(w):
    """Unit quaternion of the rotation vector w (rad): (cos(|w|/2), sin(|w|/2) w/|w|).

    A Taylor branch below |w|^2 = 1e-8 keeps the value and the gradient finite at w = 0
    (sin(t/2)/t = 1/2 - t^2/48 + O(t^4)).
    """
    w = real_array(w, "w", (3,))
    t2 = jnp.dot(w, w)
    small = t2 < 1e-8
    t = jnp.sqrt(jnp.where(small, 1.0, t2))
    c = jnp.where(small, 1.0 - t2 / 8.0, jnp.cos(0.5 * t))
    k = jnp.where(small, 0.5 - t2 / 48.0, jnp.sin(0.5 * t) / t)
    return jnp.concatenate([c[None], k * w])


def quat_log(q):
    """Rotation vector (rad) of a unit quaternion, angle in [0, pi] (q and -q give the same).

    w = 2 atan2(|v|, |q_w|) v / |v| * sign(q_w); below |v|^2 = 1e-12 the ratio is its series
    2 / q_w (1 - |v|^2 / (3 q_w^2)), finite with finite gradients at the identity.
    """
    q = real_array(q, "q", (4,))
    q = jnp.where(q[0] < 0, -q, q)
    qw, v = q[0], q[1:]
    n2 = jnp.dot(v, v)
    small = n2 < 1e-12
    n = jnp.sqrt(jnp.where(small, 1.0, n2))
    qw_s = jnp.where(small, qw, 1.0)
    ratio = jnp.where(
        small,
        2.0 / qw_s * (1.0 - n2 / (3.0 * qw_s * qw_s)),
        2.0 * jnp.arctan2(n, qw) / n,
    )
    return ratio * v


def normalize(model: Model, q):
    """q with every ball/free quaternion scaled to unit norm (other coordinates unchanged)."""
    _check_model(model)
    q = check_q(model, real_array(q, "q"))
    if model.simple:
        return q
    parts = []
    for kind, (a, b) in zip(model.kinds, model.q_slice):
        x = q[a:b]
        if kind == "ball":
            x = x / jnp.linalg.norm(x)
        elif kind == "free":
            x = jnp.concatenate([x[:3], x[3:] / jnp.linalg.norm(x[3:])])
        parts.append(x)
    return jnp.concatenate(parts)


def integrate(model: Model, q, v, dt=1.0):
    """The configuration reached from q at constant velocity v after dt (MuJoCo's convention).

    Args:
        model: the tree.
        q: (nq,) configuration.
        v: (nv,) velocity (rad/s, m/s; body-frame angular velocity for ball/free joints,
            joint-frame linear velocity of the body origin for free joints).
        dt: scalar time step (s).
    Returns:
        (nq,) configuration; quaternions are unit (renormalised after the product).
    """
    _check_model(model)
    q = check_q(model, real_array(q, "q"))
    v = check_v(model, real_array(v, "v"), "v")
    dt = real_array(dt, "dt")
    if dt.shape != ():
        raise ValueError(f"dt must be a scalar, got shape {dt.shape}")
    if model.simple:
        return q + v * dt
    parts = []
    for kind, (a, b), (c, d) in zip(model.kinds, model.q_slice, model.v_slice):
        x, u = q[a:b], v[c:d]
        if kind in ("revolute", "prismatic"):
            parts.append(x + u * dt)
        elif kind == "ball":
            parts.append(_quat_step(x, u * dt))
        else:
            parts.append(jnp.concatenate([x[:3] + u[:3] * dt, _quat_step(x[3:], u[3:] * dt)]))
    return jnp.concatenate(parts)


def _quat_step(quat, w):
    """quat * exp(w), renormalised."""
    out = quat_mul(quat, quat_exp(w))
    return out / jnp.linalg.norm(out)


def difference(model: Model, q0, q1):
    """The velocity v with integrate(model, q0, v, 1) = q1 (MuJoCo's mj_differentiatePos, dt=1).

    Args:
        model: the tree.
        q0, q1: (nq,) configurations (unit quaternions).
    Returns:
        (nv,) v; a quaternion's part is log(q0^-1 q1), the body-frame rotation vector, angle in
        [0, pi] (the shorter way round).
    """
    _check_model(model)
    q0 = check_q(model, real_array(q0, "q0"), "q0", coords=True)
    q1 = check_q(model, real_array(q1, "q1"), "q1", coords=True)
    if model.simple:
        return q1 - q0
    parts = []
    for kind, (a, b) in zip(model.kinds, model.q_slice):
        x0, x1 = q0[a:b], q1[a:b]
        if kind in ("revolute", "prismatic"):
            parts.append(x1 - x0)
        elif kind == "ball":
            parts.append(quat_log(quat_mul(quat_conj(x0), x1)))
        else:
            parts.append(
                jnp.concatenate([x1[:3] - x0[:3], quat_log(quat_mul(quat_conj(x0[3:]), x1[3:]))])
            )
    return jnp.concatenate(parts)


def neutral(model: Model, dtype=None):
    """The zero configuration: 0 for revolute/prismatic, identity quaternions, zero positions.

    Args:
        model: the tree.
        dtype: float dtype (default: the model's).
    Returns:
        (nq,) configuration.
    """
    _check_model(model)
    dtype = dtype or model.origin.dtype
    parts = []
    for kind in model.kinds:
        if kind == "ball":
            parts.append(jnp.array([1.0, 0.0, 0.0, 0.0], dtype))
        elif kind == "free":
            parts.append(jnp.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], dtype))
        else:
            parts.append(jnp.zeros(1, dtype))
    return jnp.concatenate(parts)


def random_configuration(
    model: Model, key, angle: float = jnp.pi, distance: float = 1.0, dtype=None
):
    """A random configuration: revolute angles uniform in [-angle, angle] (rad), prismatic and
    free-joint positions uniform in [-distance, distance] (m), quaternions uniform on SO(3)
    (a normalised 4-D Gaussian, sign fixed to w >= 0).

    Args:
        model: the tree.
        key: a ``jax.random`` key.
        angle: half-range of the revolute angles (rad), > 0.
        distance: half-range of the positions (m), > 0.
        dtype: float dtype (default: the model's).
    Returns:
        (nq,) configuration.
    """
    _check_model(model)
    angle, distance = real_array(angle, "angle", ()), real_array(distance, "distance", ())
    for name, x in (("angle", angle), ("distance", distance)):
        c = concrete(x)
        if c is not None and not (np.isfinite(c) and c > 0):
            raise ValueError(f"{name} must be > 0 and finite, got {float(c)!r}")
    dtype = dtype or model.origin.dtype
    try:
        keys = jax.random.split(key, 2 * model.nb)
    except (TypeError, ValueError) as e:
        raise ValueError(f"key must be a jax.random key, got {key!r} ({e})") from None
    parts = []
    for i, kind in enumerate(model.kinds):
        k1, k2 = keys[2 * i], keys[2 * i + 1]
        if kind == "revolute":
            parts.append(jax.random.uniform(k1, (1,), dtype, -angle, angle))
        elif kind == "prismatic":
            parts.append(jax.random.uniform(k1, (1,), dtype, -distance, distance))
        else:
            g = jax.random.normal(k2, (4,), dtype)
            g = g / jnp.linalg.norm(g)
            g = jnp.where(g[0] < 0, -g, g)
            if kind == "ball":
                parts.append(g)
            else:
                parts.append(
                    jnp.concatenate([jax.random.uniform(k1, (3,), dtype, -distance, distance), g])
                )
    return jnp.concatenate(parts)
