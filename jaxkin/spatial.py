"""Rotations, Euler angles, and spatial (6-D) and planar (3-D) vector algebra.

Conventions: spatial motion and force vectors are ordered [angular; linear] (Featherstone);
Pinocchio orders [linear; angular], permute when comparing. Rotations are active and
right-handed. Planar vectors live in the x-z plane with rotation about +y:
planar motion = (omega_y, v_x, v_z), planar force = (n_y, f_x, f_z).

Everything is pure jax.numpy, without a batch axis: ``vmap`` for batches.

References:
    R. Featherstone, Rigid Body Dynamics Algorithms, Springer 2008 (crm, crf, xlt, plux).
    K. Shoemake, Euler angle conversion, Graphics Gems IV, 1994 (any Euler order).
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxkin.numerics import real_array

__all__ = [
    "rotx",
    "roty",
    "rotz",
    "rot_axis",
    "skew",
    "unskew",
    "exp_so3",
    "log_so3",
    "euler_to_matrix",
    "matrix_to_euler",
    "EULER_ORDERS",
    "safe_norm",
    "safe_div",
    "crm",
    "crf",
    "xlt",
    "rot",
    "plux",
    "inv_plux",
    "transform_motion",
    "transform_force",
    "shift_wrench",
    "planar_rot",
    "planar_xlt",
    "planar_plux",
    "planar_crm",
    "planar_crf",
    "quat_to_matrix",
    "matrix_to_quat",
]


def _broadcast(a, b, name):
    """ValueError naming ``name`` when the shapes of a and b do not broadcast."""
    try:
        jnp.broadcast_shapes(a.shape, b.shape)
    except ValueError:
        raise ValueError(
            f"{name} must broadcast with shape {a.shape}, got shape {b.shape}"
        ) from None


def safe_norm(x, axis=-1, eps=1e-30):
    """Euclidean norm with a finite (zero) gradient at x = 0."""
    x = real_array(x, "x")
    sq = jnp.sum(x * x, axis=axis)
    nz = sq > eps
    return jnp.where(nz, jnp.sqrt(jnp.where(nz, sq, 1.0)), 0.0)


def safe_div(a, b, eps=1e-30):
    """a / b, with 0 where |b| <= eps (and a finite gradient there)."""
    a, b = real_array(a, "a"), real_array(b, "b")
    _broadcast(a, b, "b")
    ok = jnp.abs(b) > eps
    return jnp.where(ok, a / jnp.where(ok, b, 1.0), 0.0)


def rotx(a):
    """Rotation by angle a (rad) about x."""
    a = real_array(a, "a")
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(c), jnp.zeros_like(c)
    return jnp.stack([jnp.stack([o, z, z]), jnp.stack([z, c, -s]), jnp.stack([z, s, c])])


def roty(a):
    """Rotation by angle a (rad) about y."""
    a = real_array(a, "a")
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(c), jnp.zeros_like(c)
    return jnp.stack([jnp.stack([c, z, s]), jnp.stack([z, o, z]), jnp.stack([-s, z, c])])


def rotz(a):
    """Rotation by angle a (rad) about z."""
    a = real_array(a, "a")
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(c), jnp.zeros_like(c)
    return jnp.stack([jnp.stack([c, -s, z]), jnp.stack([s, c, z]), jnp.stack([z, z, o])])


_ROT = (rotx, roty, rotz)


def skew(w):
    """hat(w): the 3x3 matrix with hat(w) @ x = w x x."""
    w = real_array(w, "w", (3,))
    z = jnp.zeros_like(w[0])
    return jnp.stack(
        [jnp.stack([z, -w[2], w[1]]), jnp.stack([w[2], z, -w[0]]), jnp.stack([-w[1], w[0], z])]
    )


def unskew(S):
    """The vector of the skew-symmetric part of S."""
    S = real_array(S, "S", (3, 3))
    return 0.5 * jnp.stack([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])


def rot_axis(axis, angle):
    """Rodrigues: rotation by ``angle`` about the unit vector ``axis``."""
    axis, angle = real_array(axis, "axis", (3,)), real_array(angle, "angle", ())
    K = skew(axis)
    return jnp.eye(3, dtype=K.dtype) + jnp.sin(angle) * K + (1.0 - jnp.cos(angle)) * (K @ K)


def exp_so3(w):
    """Exp(hat(w)) by Rodrigues, with a Taylor branch near 0 (finite gradients)."""
    w = real_array(w, "w", (3,))
    th2 = jnp.sum(w * w)
    small = th2 < 1e-12
    th2s = jnp.where(small, 1.0, th2)
    th = jnp.sqrt(th2s)
    a = jnp.where(small, 1.0 - th2 / 6.0, jnp.sin(th) / th)
    b = jnp.where(small, 0.5 - th2 / 24.0, (1.0 - jnp.cos(th)) / th2s)
    K = skew(w)
    return jnp.eye(3, dtype=K.dtype) + a * K + b * (K @ K)


def log_so3(R):
    """Rotation vector w with exp_so3(w) = R (angle in [0, pi])."""
    R = real_array(R, "R", (3, 3))
    c = jnp.clip(0.5 * (jnp.trace(R) - 1.0), -1.0, 1.0)
    th = jnp.arccos(c)
    v = unskew(R)
    s = jnp.sin(th)
    small = th < 1e-6
    near_pi = th > jnp.pi - 1e-4
    w_gen = v * jnp.where(small, 1.0 + th * th / 6.0, th / jnp.where(small, 1.0, s))
    # near pi: axis from the symmetric part, sign from v
    B = 0.5 * (R + R.T) - c * jnp.eye(3, dtype=R.dtype)
    k = jnp.argmax(jnp.abs(jnp.diagonal(B)))
    col = B[:, k]
    ax = col / safe_norm(col)
    ax = jnp.where(jnp.dot(ax, v) < 0, -ax, ax)
    return jnp.where(near_pi, th * ax, w_gen)


def quat_to_matrix(q):
    """Rotation of the quaternion q = (w, x, y, z) (normalised here)."""
    q = real_array(q, "q", (4,))
    q = q / safe_norm(q)
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.stack(
        [
            jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)]),
            jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)]),
            jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]),
        ]
    )


def matrix_to_quat(R):
    """Quaternion (w, x, y, z), w >= 0, of a rotation matrix (Shepperd's method)."""
    R = real_array(R, "R", (3, 3))
    tr = jnp.trace(R)
    d = jnp.diagonal(R)
    cands = jnp.stack([tr, d[0], d[1], d[2]])
    k = jnp.argmax(cands)
    q0 = jnp.stack([1 + tr, R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    q1 = jnp.stack([R[2, 1] - R[1, 2], 1 + 2 * d[0] - tr, R[0, 1] + R[1, 0], R[0, 2] + R[2, 0]])
    q2 = jnp.stack([R[0, 2] - R[2, 0], R[0, 1] + R[1, 0], 1 + 2 * d[1] - tr, R[1, 2] + R[2, 1]])
    q3 = jnp.stack([R[1, 0] - R[0, 1], R[0, 2] + R[2, 0], R[1, 2] + R[2, 1], 1 + 2 * d[2] - tr])
    q = jnp.stack([q0, q1, q2, q3])[k]
    q = q / safe_norm(q)
    return jnp.where(q[0] < 0, -q, q)


# ----------------------------------------------------------------------------- Euler angles

_AX = {"x": 0, "y": 1, "z": 2}
EULER_ORDERS = tuple(
    o
    for base in ("xyz", "xzy", "yxz", "yzx", "zxy", "zyx", "xyx", "xzx", "yxy", "yzy", "zxz", "zyz")
    for o in (base.upper(), base)
)


def _parse_order(order: str):
    if not isinstance(order, str) or order not in EULER_ORDERS:
        raise ValueError(
            f"order must be one of {', '.join(EULER_ORDERS)} (upper case: intrinsic, "
            f"lower case: extrinsic), got {order!r}"
        )
    intrinsic = order.isupper()
    axes = [_AX[c] for c in order.lower()]
    return axes, intrinsic


def euler_to_matrix(angles, order: str = "XYZ"):
    """Rotation from three Euler angles.

    Args:
        angles: (3,) rad, in the order the axes are named.
        order: one of ``EULER_ORDERS``. Upper case = intrinsic (rotating axes):
            "XYZ" gives R = Rx(a0) Ry(a1) Rz(a2). Lower case = extrinsic (fixed axes):
            "xyz" gives R = Rz(a2) Ry(a1) Rx(a0).
    Returns:
        R (3, 3).
    """
    axes, intrinsic = _parse_order(order)
    angles = real_array(angles, "angles", (3,))
    Rs = [_ROT[a](angles[k]) for k, a in enumerate(axes)]
    if intrinsic:
        return Rs[0] @ Rs[1] @ Rs[2]
    return Rs[2] @ Rs[1] @ Rs[0]


def matrix_to_euler(R, order: str = "XYZ", eps: float = 1e-9):
    """Euler angles of R in any of the 24 conventions (inverse of :func:`euler_to_matrix`).

    Tait-Bryan orders return the middle angle in [-pi/2, pi/2], proper orders in [0, pi].
    At gimbal lock (|cos(middle)| < eps resp. |sin(middle)| < eps) the third angle is set to 0
    and the first absorbs the whole rotation about the common axis (the singular branch).

    Returns:
        (angles (3,), singular: bool).
    """
    axes, intrinsic = _parse_order(order)
    R = real_array(R, "R", (3, 3))
    if not intrinsic:
        # R = R_k(c) R_j(b) R_i(a): the intrinsic order reversed, angles reversed
        rev = "".join("xyz"[a] for a in axes[::-1]).upper()
        ang, sing = matrix_to_euler(R, rev, eps)
        return ang[::-1], sing
    i, j, k = axes
    if i != k:  # Tait-Bryan: R = R_i(a) R_j(b) R_k(c)
        e = 1.0 if (j - i) % 3 == 1 else -1.0
        sb = jnp.clip(e * R[i, k], -1.0, 1.0)
        b = jnp.arcsin(sb)
        a = jnp.arctan2(-e * R[j, k], R[k, k])
        c = jnp.arctan2(-e * R[i, j], R[i, i])
        singular = jnp.sqrt(R[i, i] ** 2 + R[i, j] ** 2) < eps
        a_s = jnp.arctan2(e * R[k, j], R[j, j])
        a = jnp.where(singular, a_s, a)
        c = jnp.where(singular, 0.0, c)
        return jnp.stack([a, b, c]), singular
    # proper Euler: R = R_i(a) R_j(b) R_i(c), m the remaining axis
    m = 3 - i - j
    e = 1.0 if (j - i) % 3 == 1 else -1.0
    b = jnp.arccos(jnp.clip(R[i, i], -1.0, 1.0))
    a = jnp.arctan2(R[j, i], -e * R[m, i])
    c = jnp.arctan2(R[i, j], e * R[i, m])
    singular = jnp.sqrt(R[j, i] ** 2 + R[m, i] ** 2) < eps
    cb = jnp.sign(R[i, i])
    a_s = jnp.arctan2(-e * R[j, m] * cb, R[m, m] * cb)
    a = jnp.where(singular, a_s, a)
    c = jnp.where(singular, 0.0, c)
    return jnp.stack([a, b, c]), singular


# ----------------------------------------------------------------------------- spatial algebra


def crm(v):
    """Spatial cross product for motion vectors: crm(v) @ m = v x m. v = [w; v0]."""
    v = real_array(v, "v", (6,))
    w, u = v[:3], v[3:]
    W, U = skew(w), skew(u)
    Z = jnp.zeros_like(W)
    return jnp.block([[W, Z], [U, W]])


def crf(v):
    """Spatial cross product for force vectors: crf(v) = -crm(v).T."""
    v = real_array(v, "v", (6,))
    return -crm(v).T


def rot(E):
    """Plucker transform of a pure rotation: coordinates change by E (3x3)."""
    E = real_array(E, "E", (3, 3))
    Z = jnp.zeros_like(E)
    return jnp.block([[E, Z], [Z, E]])


def xlt(r):
    """Plucker transform of a pure translation by r (Featherstone xlt)."""
    r = real_array(r, "r", (3,))
    eye = jnp.eye(3, dtype=r.dtype)
    Z = jnp.zeros((3, 3), dtype=eye.dtype)
    return jnp.block([[eye, Z], [-skew(r), eye]])


def plux(E, r):
    """Plucker motion transform from A to B, B at position r (in A) and rotated so that
    coordinates transform by E: X = [[E, 0], [-E hat(r), E]]."""
    E, r = real_array(E, "E", (3, 3)), real_array(r, "r", (3,))
    Z = jnp.zeros_like(E)
    return jnp.block([[E, Z], [-E @ skew(r), E]])


def inv_plux(X):
    """(E, r) of a Plucker motion transform X = plux(E, r)."""
    X = real_array(X, "X", (6, 6))
    E = X[:3, :3]
    r = -unskew(E.T @ X[3:, :3])
    return E, r


def transform_motion(E, r, v):
    """plux(E, r) @ v without forming the 6x6 matrix."""
    E, r, v = real_array(E, "E", (3, 3)), real_array(r, "r", (3,)), real_array(v, "v", (6,))
    w, u = v[:3], v[3:]
    return jnp.concatenate([E @ w, E @ (u - jnp.cross(r, w))])


def transform_force(E, r, f):
    """plux(E, r)^{-T} @ f (force transform A -> B) without the 6x6 matrix."""
    E, r, f = real_array(E, "E", (3, 3)), real_array(r, "r", (3,)), real_array(f, "f", (6,))
    n, F = f[:3], f[3:]
    return jnp.concatenate([E @ (n - jnp.cross(r, F)), E @ F])


def shift_wrench(f, r):
    """Moment of the wrench f = [n_O; F] (moment about O) taken about the point r instead."""
    f, r = real_array(f, "f", (6,)), real_array(r, "r", (3,))
    return jnp.concatenate([f[:3] - jnp.cross(r, f[3:]), f[3:]])


# ----------------------------------------------------------------------------- planar (x-z plane)


def planar_rot(theta):
    """2x2 rotation of the x-z coordinates by theta about +y: (x, z) -> R (x, z)."""
    theta = real_array(theta, "theta")
    c, s = jnp.cos(theta), jnp.sin(theta)
    return jnp.stack([jnp.stack([c, s]), jnp.stack([-s, c])])


def planar_plux(theta, r):
    """Planar Plucker motion transform (3x3) for motion (w_y, v_x, v_z): frame B rotated by
    theta about y and at r = (x, z) in A."""
    theta, r = real_array(theta, "theta", ()), real_array(r, "r", (2,))
    E = planar_rot(theta).T
    x, z = r[0], r[1]
    o = jnp.ones_like(theta)
    zz = jnp.zeros_like(theta)
    # v_B = E (v_A - r x w), with w = w_y e_y: r x w = (-w z, w x) in (x, z)
    top = jnp.stack([o, zz, zz])
    rows = (
        jnp.stack([E[0, 0] * z - E[0, 1] * x, E[0, 0], E[0, 1]]),
        jnp.stack([E[1, 0] * z - E[1, 1] * x, E[1, 0], E[1, 1]]),
    )
    return jnp.stack([top, rows[0], rows[1]])


def planar_xlt(r):
    """Planar pure translation by r = (x, z)."""
    r = real_array(r, "r", (2,))
    return planar_plux(jnp.zeros_like(r[0]), r)


def planar_crm(v):
    """Planar motion cross product: crm(v) @ m = v x m for v = (w, vx, vz)."""
    v = real_array(v, "v", (3,))
    w, vx, vz = v[0], v[1], v[2]
    z = jnp.zeros_like(w)
    # omega = w e_y; e_y x e_x = -e_z, e_y x e_z = e_x; (vx, 0, vz) x e_y = (-vz, 0, vx)
    return jnp.stack([jnp.stack([z, z, z]), jnp.stack([-vz, z, w]), jnp.stack([vx, -w, z])])


def planar_crf(v):
    """Planar force cross product: -planar_crm(v).T."""
    v = real_array(v, "v", (3,))
    return -planar_crm(v).T
