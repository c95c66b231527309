"""Inverse dynamics (recursive Newton-Euler), joint reaction wrenches, mass matrix (CRBA).

The recursion runs in world coordinates with spatial vectors at the world origin, so no
coordinate transform is needed between bodies: velocities and accelerations propagate by
addition, forces accumulate by addition. Gravity enters as a fictitious base acceleration
a_0 = [0; -g]. Each body's inertia acts through its momentum h = [H_O; L],
L = m (v_O + omega x c), H_O = I_c omega + c x L, and f = I a + v x* h.

Force/wrench convention: [moment; force]; moments about the world origin unless stated.

References:
    R. Featherstone, Rigid Body Dynamics Algorithms (2008), ch. 5-6 (RNEA, CRBA).
    J. J. Craig, Introduction to Robotics (2005), sec. 6.5 (iterative Newton-Euler).
"""

from __future__ import annotations

import jax.numpy as jnp
import jax.scipy.linalg as jsl

from jaxkin.kinematics import joint_frames, motion_subspace
from jaxkin.model import Model, check_q
from jaxkin.spatial import skew

__all__ = [
    "rnea",
    "joint_wrenches",
    "mass_matrix",
    "gravity_torques",
    "bias_torques",
    "forward_dynamics",
    "spatial_inertias",
    "kinetic_energy",
    "potential_energy",
    "center_of_mass",
]


def _check_fext(model: Model, f_ext, dtype):
    if f_ext is None:
        return None
    f_ext = jnp.asarray(f_ext, dtype=dtype)
    if f_ext.shape != (model.nb, 6):
        raise ValueError(
            f"f_ext must have shape ({model.nb}, 6) [moment about the world origin; force], "
            f"world frame, got {f_ext.shape}"
        )
    return f_ext


def _crm_mul(V, M):
    """crm(V) @ M for spatial vectors V = [w; v], M = [m_w; m_v]."""
    w, v = V[:3], V[3:]
    return jnp.concatenate([jnp.cross(w, M[:3]), jnp.cross(w, M[3:]) + jnp.cross(v, M[:3])])


def _spatial_kinematics(model: Model, q, qd, qdd, gravity: bool = True):
    """Outward pass: (R, p, s, S, V, A) with V, A spatial at the world origin, world frame."""
    q = check_q(model, q)
    qd = check_q(model, qd, "qd")
    qdd = check_q(model, qdd, "qdd")
    R, p, s = joint_frames(model, q)
    S = motion_subspace(model, p, s)
    dt = R.dtype
    a0 = jnp.concatenate([jnp.zeros(3, dt), -model.gravity.astype(dt)]) if gravity else None
    V, A = [], []
    for i in range(model.nb):
        k = model.parents[i]
        vJ = S[i] * qd[i]
        vi = vJ if k < 0 else V[k] + vJ
        ai = S[i] * qdd[i] + _crm_mul(vi, vJ)
        base = (a0 if a0 is not None else None) if k < 0 else A[k]
        ai = ai if base is None else base + ai
        V.append(vi)
        A.append(ai)
    return R, p, s, S, jnp.stack(V), jnp.stack(A)


def _body_inertia_world(model: Model, R, p, i):
    """(m, c, Ic) of body i: mass, world COM, world inertia about the COM."""
    c = p[i] + R[i] @ model.com[i]
    Ic = R[i] @ model.inertia[i] @ R[i].T
    return model.mass[i], c, Ic


def _body_force(model: Model, R, p, V, A, i):
    """f_i = I_i a_i + v_i x* (I_i v_i): net spatial force on body i, about the world origin."""
    m, c, Ic = _body_inertia_world(model, R, p, i)
    w, v0 = V[i][:3], V[i][3:]
    al, a0 = A[i][:3], A[i][3:]
    L = m * (v0 + jnp.cross(w, c))
    H = Ic @ w + jnp.cross(c, L)
    F_lin = m * (a0 + jnp.cross(al, c))
    F_ang = Ic @ al + jnp.cross(c, F_lin)
    n = F_ang + jnp.cross(w, H) + jnp.cross(v0, L)
    F = F_lin + jnp.cross(w, L)
    return jnp.concatenate([n, F])


def _transmitted(model: Model, q, qd, qdd, f_ext):
    """Inward pass: the wrench each joint transmits (about the world origin) and S, p."""
    R, p, s, S, V, A = _spatial_kinematics(model, q, qd, qdd)
    f_ext = _check_fext(model, f_ext, R.dtype)
    f = []
    for i in range(model.nb):
        fi = jnp.zeros(6, R.dtype) if model.massless[i] else _body_force(model, R, p, V, A, i)
        if f_ext is not None:
            fi = fi - f_ext[i]
        f.append(fi)
    for i in reversed(range(model.nb)):
        k = model.parents[i]
        if k >= 0:
            f[k] = f[k] + f[i]
    return jnp.stack(f), S, p


def rnea(model: Model, q, qd, qdd, f_ext=None):
    """Inverse dynamics by recursive Newton-Euler: tau = M(q) qdd + C(q, qd) qd + g(q) - J^T f_ext.

    Args:
        model: the tree.
        q, qd, qdd: (nb,) joint positions, velocities, accelerations (rad, m; per s, per s^2).
        f_ext: optional (nb, 6) external spatial forces on each body, [moment; force], world
            coordinates, moment about the world origin (N m, N).
    Returns:
        tau (nb,): joint torques (N m) / forces (N).
    """
    f, S, _ = _transmitted(model, q, qd, qdd, f_ext)
    return jnp.sum(S * f, axis=1)


def joint_wrenches(model: Model, q, qd, qdd, f_ext=None):
    """The full reaction wrench each joint transmits from its parent to its body.

    Args: as :func:`rnea`.
    Returns:
        (nb, 6) [moment; force], world coordinates, moment about each joint's origin (N m, N).
        Its projection on the joint's motion axis is the joint torque of :func:`rnea`.
    """
    f, _, p = _transmitted(model, q, qd, qdd, f_ext)
    n = f[:, :3] - jnp.cross(p, f[:, 3:])
    return jnp.concatenate([n, f[:, 3:]], axis=1)


def spatial_inertias(model: Model, q):
    """World-frame 6x6 spatial inertia of every body about the world origin, (nb, 6, 6)."""
    R, p = joint_frames(model, q)[:2]
    out = []
    for i in range(model.nb):
        m, c, Ic = _body_inertia_world(model, R, p, i)
        cx = skew(c)
        top = jnp.concatenate([Ic + m * cx @ cx.T, m * cx], axis=1)
        bot = jnp.concatenate([m * cx.T, m * jnp.eye(3, dtype=R.dtype)], axis=1)
        out.append(jnp.concatenate([top, bot], axis=0))
    return jnp.stack(out)


def mass_matrix(model: Model, q):
    """Joint-space inertia matrix by the composite-rigid-body algorithm.

    Args:
        model: the tree.
        q: (nb,) joint coordinates.
    Returns:
        M (nb, nb), symmetric positive definite when every joint moves mass.
    """
    q = check_q(model, q)
    R, p, s = joint_frames(model, q)
    S = motion_subspace(model, p, s)
    I = list(spatial_inertias(model, q))
    nb = model.nb
    for i in reversed(range(nb)):
        k = model.parents[i]
        if k >= 0:
            I[k] = I[k] + I[i]
    M = [[None] * nb for _ in range(nb)]
    zero = jnp.zeros((), R.dtype)
    for i in range(nb):
        F = I[i] @ S[i]
        for j in model.ancestors(i):
            M[i][j] = M[j][i] = jnp.dot(S[j], F)
    rows = [jnp.stack([zero if x is None else x for x in row]) for row in M]
    return jnp.stack(rows)


def gravity_torques(model: Model, q):
    """g(q) = rnea(q, 0, 0): the torques that hold the tree still against gravity."""
    z = jnp.zeros_like(check_q(model, q))
    return rnea(model, q, z, z)


def bias_torques(model: Model, q, qd):
    """C(q, qd) qd + g(q) = rnea(q, qd, 0)."""
    return rnea(model, q, qd, jnp.zeros_like(check_q(model, qd, "qd")))


def forward_dynamics(model: Model, q, qd, tau, f_ext=None):
    """qdd = M^{-1} (tau - C qd - g + J^T f_ext), by a Cholesky solve of the CRBA mass matrix."""
    M = mass_matrix(model, q)
    b = rnea(model, q, qd, jnp.zeros_like(jnp.asarray(qd)), f_ext)
    L = jnp.linalg.cholesky(M)
    return jsl.cho_solve((L, True), jnp.asarray(tau) - b)


def kinetic_energy(model: Model, q, qd):
    """Kinetic energy (J) summed over bodies, from the body velocities."""
    from jaxkin.kinematics import body_velocities

    R, p = joint_frames(model, q)[:2]
    V = body_velocities(model, q, qd)
    T = jnp.zeros((), R.dtype)
    for i in range(model.nb):
        m, c, Ic = _body_inertia_world(model, R, p, i)
        w = V[i][:3]
        vc = V[i][3:] + jnp.cross(w, c)
        T = T + 0.5 * m * jnp.dot(vc, vc) + 0.5 * jnp.dot(w, Ic @ w)
    return T


def potential_energy(model: Model, q):
    """Gravitational potential energy (J), zero at the world origin: -sum m g . c."""
    R, p = joint_frames(model, q)[:2]
    U = jnp.zeros((), R.dtype)
    for i in range(model.nb):
        m, c, _ = _body_inertia_world(model, R, p, i)
        U = U - m * jnp.dot(model.gravity.astype(R.dtype), c)
    return U


def center_of_mass(model: Model, q):
    """(total mass, world COM (3,))."""
    R, p = joint_frames(model, q)[:2]
    mt = jnp.sum(model.mass)
    mc = sum(model.mass[i] * (p[i] + R[i] @ model.com[i]) for i in range(model.nb))
    return mt, mc / mt
