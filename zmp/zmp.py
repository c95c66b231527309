"""Zero-moment point (ZMP) from kinematics or from a ground wrench, and the stability index.

The ZMP is the point p on the ground plane z = h about which the horizontal moment of gravity
and the inertial forces vanishes (Vukobratovic). For links k with COM c_k, mass m_k, world
inertia I_k and rate of angular momentum about the COM dH_k:

    f_k = m_k (g - a_k),   tau_k = -dH_k,   n_O = sum c_k x f_k + tau_k,   F = sum f_k,

and p is the point of the plane where ``n_O - p x F`` has no horizontal component
(:func:`zmp_from_wrench`). With g = (0, 0, -g) this is source eq. (19-20):

    x = [sum m (z'' + g) x - sum m x'' (z - h) - sum dH_y] / sum m (z'' + g)
    y = [sum m (z'' + g) y - sum m y'' (z - h) + sum dH_x] / sum m (z'' + g)

and in the planar CCW convention of the landing body (-sum dH_y = +sum I psi'') eq. (19) exactly.

References:
    M. Vukobratovic, B. Borovac, "Zero-moment point - thirty five years of its life", 2004.
    Q. Huang, S. Sugano, I. Kato, "Stability control for a mobile manipulator using a potential
    method", IROS 1994 (the stability index); So, Yi, Kim 2005, eq. (19-21).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxkin.dynamics import world_inertia
from jaxkin.kinematics import body_motion
from jaxkin.model import Model, check_model, check_q, check_v
from jaxkin.numerics import real_array
from jaxkin.spatial import safe_div

__all__ = [
    "zmp",
    "zmp_from_wrench",
    "zmp_from_planar_wrench",
    "inertial_wrench",
    "stability_index",
]


def inertial_wrench(model: Model, q, qd, qdd):
    """Gravity plus inertial (d'Alembert) wrench of all bodies, [moment about the origin; force].

    Args:
        model: the tree (its gravity is used).
        q, qd, qdd: (nb,) coordinates, velocities, accelerations.
    Returns:
        (6,) world frame: ``sum_k [c_k x f_k - dH_k; f_k]`` with ``f_k = m_k (g - a_ck)``.
    """
    check_model(model)
    q = check_q(model, q)
    qd, qdd = check_v(model, qd, "qd"), check_v(model, qdd, "qdd")
    R, p, _, _, V, A = body_motion(model, q, qd, qdd)
    g = model.gravity.astype(R.dtype)
    n = jnp.zeros(3, R.dtype)
    F = jnp.zeros(3, R.dtype)
    for i in range(model.nb):
        if model.massless[i]:
            continue
        m, c, Ic = world_inertia(model.mass[i], model.com[i], model.inertia[i], R[i], p[i])
        w, v0 = V[i][:3], V[i][3:]
        al, a0 = A[i][:3], A[i][3:]
        ac = a0 + jnp.cross(al, c) + jnp.cross(w, v0 + jnp.cross(w, c))  # COM acceleration
        dH = Ic @ al + jnp.cross(w, Ic @ w)  # rate of angular momentum about the COM
        f = m * (g - ac)
        n = n + jnp.cross(c, f) - dH
        F = F + f
    return jnp.concatenate([n, F])


def zmp_from_wrench(force, moment, point=(0.0, 0.0, 0.0), ground_height=0.0):
    """ZMP (= centre of pressure) of a wrench on the plane z = ground_height.

    Args:
        force: (3,) N, world frame (the ground reaction, or the gravity + inertial force).
        moment: (3,) N m, about ``point``, world frame.
        point: (3,) m, where ``moment`` is taken.
        ground_height: m.
    Returns:
        (2,) the (x, y) of the point where the wrench's horizontal moment vanishes, m. The
        division by F_z is guarded (finite where F_z = 0; meaningless there).
    """
    F = real_array(force, "force", (3,))
    n = real_array(moment, "moment", (3,)).astype(F.dtype)
    o = real_array(point, "point", (3,)).astype(F.dtype)
    ground_height = real_array(ground_height, "ground_height", ())
    dz = o[2] - ground_height
    # n_p = n + (o - p) x F; n_p,x = n_p,y = 0 solved for p = (px, py, h)
    px = o[0] - safe_div(n[1] + dz * F[0], F[2])
    py = o[1] + safe_div(n[0] - dz * F[1], F[2])
    return jnp.stack([px, py])


def zmp_from_planar_wrench(force, moment, point=(0.0, 0.0), ground_height=0.0):
    """Planar ZMP x of a wrench (F_x, F_z) with CCW moment ``moment`` about ``point`` (x, z)."""
    F = real_array(force, "force", (2,))
    moment = real_array(moment, "moment", ()).astype(F.dtype)
    o = real_array(point, "point", (2,)).astype(F.dtype)
    ground_height = real_array(ground_height, "ground_height", ())
    # M_p = M + (o - p) x F = 0 with the planar cross a x b = a_x b_z - a_z b_x
    return o[0] + safe_div(moment - (o[1] - ground_height) * F[0], F[1])


def zmp(model: Model, q, qd, qdd, planar: bool = False, ground_height=0.0):
    """ZMP of a tree from its motion (source eq. 19-20).

    Args:
        model: the tree; gravity along -z.
        q, qd, qdd: (nb,) coordinates, velocities, accelerations.
        planar: True for a model moving in the x-z plane: return x only.
        ground_height: height h of the ground plane, m.
    Returns:
        x () if ``planar`` else (x, y) (2,), m, world frame.
    """
    check_model(model)
    q = check_q(model, q)
    qd, qdd = check_v(model, qd, "qd"), check_v(model, qdd, "qdd")
    if not isinstance(planar, bool | np.bool_):
        raise ValueError(f"planar must be a bool, got {planar!r}")
    ground_height = real_array(ground_height, "ground_height", ())
    w = inertial_wrench(model, q, qd, qdd)
    p = zmp_from_wrench(w[3:], w[:3], ground_height=ground_height)
    return p[0] if planar else p


def stability_index(x_zmp, x_msp, x_bsr):
    """Phi_x = 1 - ((x_zmp - x_msp) / x_bsr)^2 (source eq. 21).

    1 at the most stable point x_msp, 0 at the edge of the support region (half-length x_bsr),
    negative outside it (the body would tip).
    """
    x_zmp = real_array(x_zmp, "x_zmp")
    x_msp, x_bsr = real_array(x_msp, "x_msp"), real_array(x_bsr, "x_bsr")
    return 1.0 - jnp.square(safe_div(x_zmp - x_msp, x_bsr))
