"""Projectors, damped pseudo-inverses and redundancy resolution with a ZMP or COM constraint.

Task acceleration (So, Yi, Kim eq. 31-32):

    u'' = J phi'' + phi'^T H phi',      phi'' = J^+ (u'' - phi'^T H phi') + N eps,  N = I - J^+ J.

A secondary linear condition ``A phi'' = y`` (1 or more rows) is met as well as the null space
allows it with the damped solution

    eps = (A N)^+_lambda (y - A phi''_0),   phi''_0 = J^+ (u'' - phi'^T H phi'),

(landing_body spec section 6, [correction] of eq. 33), ``(B)^+_lambda = B^T (B B^T + lambda^2)^-1``.
For the ZMP-at-MSP condition ``A = J_m``, ``y = -b`` (:func:`zmp_constraint`); for the COM servo
``A = J_c``, ``y = x_c''_des - phi'^T H_c phi'``.

References:
    Y. Nakamura, Advanced Robotics: Redundancy and Optimization, 1991 (damped least squares).
    So, Yi, Kim 2005, eq. (25-33).
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxkin.numerics import real_array, solve_small

__all__ = ["small_solve", "damped_pinv", "nullspace_projector", "resolve", "zmp_constraint"]


def small_solve(G, B):
    """G^-1 B for a small square G (closed-form adjugate for sizes 1-3, else LU).

    Cramer's rule keeps the compiled time loops (and their reverse-mode derivatives) small.
    """
    G = real_array(G, "G")
    B = real_array(B, "B")
    if G.ndim != 2 or G.shape[0] != G.shape[1] or G.shape[0] == 0:
        raise ValueError(f"G must be a square (n, n) matrix, got shape {G.shape}")
    n = G.shape[0]
    if B.ndim not in (1, 2) or B.shape[0] != n:
        raise ValueError(f"B must have shape ({n},) or ({n}, k), got shape {B.shape}")
    if n == 1:
        return B / G[0, 0]
    if n == 2:
        det = G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]
        adj = jnp.stack([jnp.stack([G[1, 1], -G[0, 1]]), jnp.stack([-G[1, 0], G[0, 0]])])
        return (adj @ B) / det
    if n == 3:
        c0 = jnp.cross(G[1], G[2])
        c1 = jnp.cross(G[2], G[0])
        c2 = jnp.cross(G[0], G[1])
        det = jnp.dot(G[0], c0)
        adj = jnp.stack([c0, c1, c2], axis=1)
        return (adj @ B) / det
    return solve_small(G, B)


def damped_pinv(A, damping=0.0):
    """Right damped pseudo-inverse A^T (A A^T + damping^2 I)^-1 of a wide (m, n) matrix A.

    With damping = 0 and A of full row rank it is the Moore-Penrose inverse.
    """
    A = real_array(A, "A")
    if A.ndim != 2 or 0 in A.shape:
        raise ValueError(f"A must be a 2-D (m, n) matrix, got shape {A.shape}")
    damping = real_array(damping, "damping", ())
    m = A.shape[0]
    G = A @ A.T + jnp.square(jnp.asarray(damping, A.dtype)) * jnp.eye(m, dtype=A.dtype)
    return small_solve(G, A).T


def nullspace_projector(J, damping=0.0):
    """N = I - J^+ J (n, n): projects joint accelerations onto motions that leave the task still."""
    J = real_array(J, "J")
    if J.ndim != 2 or 0 in J.shape:
        raise ValueError(f"J must be a 2-D (m, n) task Jacobian, got shape {J.shape}")
    return jnp.eye(J.shape[1], dtype=J.dtype) - damped_pinv(J, damping) @ J


def resolve(J, Jdot_qd, udd, A=None, y=None, damping=1e-3, task_damping=0.0):
    """Redundancy resolution at the acceleration level with a secondary linear condition.

    Args:
        J: (m, n) task Jacobian, m < n.
        Jdot_qd: (m,) the task's bias acceleration phi'^T H phi'.
        udd: (m,) desired task acceleration.
        A: optional (r, n) secondary condition rows (``A phi'' = y``).
        y: (r,) its right-hand side.
        damping: lambda of the null-space damped inverse ``(A N)^+_lambda``.
        task_damping: damping of the task inverse J^+ (0: the exact pseudo-inverse).
    Returns:
        (qdd (n,), eps (n,) the null-space vector, N (n, n)).
    """
    J = real_array(J, "J")
    if J.ndim != 2:
        raise ValueError(f"J must be a 2-D (m, n) task Jacobian, got shape {J.shape}")
    Jdot_qd = real_array(Jdot_qd, "Jdot_qd", (J.shape[0],))
    udd = real_array(udd, "udd", (J.shape[0],))
    task_damping = real_array(task_damping, "task_damping", ())
    Jp = damped_pinv(J, task_damping)
    N = jnp.eye(J.shape[1], dtype=J.dtype) - Jp @ J
    qdd0 = Jp @ (jnp.asarray(udd) - jnp.asarray(Jdot_qd))  # eq. (32), particular part
    if A is None:
        return qdd0, jnp.zeros_like(qdd0), N
    if y is None:
        raise ValueError("y must be a real array of shape (r,) when A is given, got None")
    A = jnp.atleast_2d(real_array(A, "A").astype(J.dtype))
    y = jnp.atleast_1d(real_array(y, "y").astype(J.dtype))
    if A.shape[1] != J.shape[1] or y.shape != (A.shape[0],):
        raise ValueError(
            f"A must have shape (r, {J.shape[1]}) (as many columns as J) and y shape (r,), got "
            f"{A.shape} and {y.shape}"
        )
    eps = damped_pinv(A @ N, damping) @ (y - A @ qdd0)  # corrected eq. (33)
    return qdd0 + N @ eps, eps, N


def zmp_constraint(mass, inertia, com_x, com_z, Jx, Jz, hx, hz, Jpsi, x_msp, g):
    """The ZMP-at-MSP condition r = J_m phi'' + b = 0 of a planar chain (source eq. 25-30).

    ``r = sum m (z'' + g)(x - x_msp) - sum m x'' z + sum I psi''`` with the COM accelerations
    ``x'' = Jx phi'' + hx``, ``z'' = Jz phi'' + hz`` and ``psi'' = Jpsi phi''``.

    Args:
        mass, inertia: (K,) link masses (kg) and inertias (kg m^2).
        com_x, com_z: (K,) COM positions (m).
        Jx, Jz: (K, n) COM Jacobians; hx, hz: (K,) their bias accelerations.
        Jpsi: (K, n) link-angle Jacobians (CCW).
        x_msp: m; g: m/s^2 (magnitude).
    Returns:
        (J_m (n,), b ()).
    """
    mass = real_array(mass, "mass")
    if mass.ndim != 1:
        raise ValueError(f"mass must be a real array of shape (K,), got shape {mass.shape}")
    (K,) = mass.shape

    def like(v, nm, shape, ref):
        v = real_array(v, nm)
        if v.shape != shape:
            raise ValueError(f"{nm} must have shape {shape} to match {ref}, got {v.shape}")
        return v

    inertia, com_x, com_z, hx, hz = (
        like(v, nm, (K,), f"mass {mass.shape}")
        for v, nm in (
            (inertia, "inertia"),
            (com_x, "com_x"),
            (com_z, "com_z"),
            (hx, "hx"),
            (hz, "hz"),
        )
    )
    Jx = real_array(Jx, "Jx")
    if Jx.ndim != 2 or Jx.shape[0] != K:
        raise ValueError(f"Jx must have shape (K, n) = ({K}, n) to match mass, got {Jx.shape}")
    n = Jx.shape[1]
    Jz = like(Jz, "Jz", (K, n), f"Jx {Jx.shape}")
    Jpsi = like(Jpsi, "Jpsi", (K, n), f"Jx {Jx.shape}")
    x_msp, g = real_array(x_msp, "x_msp", ()), real_array(g, "g", ())
    dx = com_x - x_msp
    J_m = (mass * dx) @ Jz - (mass * com_z) @ Jx + inertia @ Jpsi
    b = jnp.sum(mass * (hz + g) * dx) - jnp.sum(mass * hx * com_z)
    return J_m, b
