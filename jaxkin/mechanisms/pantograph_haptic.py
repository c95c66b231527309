"""Three-pantograph 6-DOF parallel haptic mechanism (Yoon and Ryu 2001).

Kinematics of the device of the spec ``shared/design/pantograph_haptic.md``: three legs 120 deg
apart, each a kite pantograph in a base-fixed vertical plane (two coaxial motors, links L1
proximal and L2 distal), an RRR spherical joint at the apex (sphere centre Q_i, offset SL1 inwards
from the motor plane), a bar of length L3 and a revolute joint (angle alpha_i) on the handle.

Conventions (spec section 1): SI units; base frame {b} z up; pose (p, R) of the handle frame
{o}; handle twist x = (v_P; omega) in {b}; J (6, 6) maps x to the motor rates
theta_dot = (th11, th21, th12, th22, th13, th23)_dot; the wrench (f; m_P) is J^T tau.

The inverse kinematics and both Jacobians are straight-line closed forms, vectorised over the
three legs (arrays of shape (3, 3): one row per leg), so that ``jit(vmap(...))`` batches well.
The forward kinematics is Newton-Raphson on the three handle-joint angles alpha with a
backtracking line search, validated by the inverse kinematics; its derivative is the implicit
one (J^-1), not the derivative of the iterations.

References:
    J. Yoon, J. Ryu, Analysis and design of a new 6-DOF haptic device using a parallel
    mechanism (2001), eqs. (P1)-(P34); the numbering follows the spec.
    V. Kumar, Instantaneous kinematics of parallel-chain robotic mechanisms (1992).
    C. L. Collins, G. L. Long, The singularity analysis of an in-parallel hand controller for
    force-reflected teleoperation, IEEE T-RA 11(5) (1995).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin import closure, spatial
from jaxkin.numerics import concrete, det_small, real_array, safe_sqrt, svdvals

__all__ = [
    "Design",
    "IKSolution",
    "FKResult",
    "ik",
    "ik_full",
    "fk",
    "fk_solve",
    "fk_continuation",
    "fk_multistart",
    "cold_start_alpha",
    "sphere_centres",
    "pose_from_alpha",
    "distance_residual",
    "assembly_mode",
    "reference_mode",
    "reference_theta",
    "reference_pose",
    "jacobian",
    "jacobian_ik",
    "reciprocal_screws",
    "singularity_measures",
    "rrr_limit_angle",
    "rrr_offset_for_limit",
    "feasibility",
    "feasible",
    "feasibility_margins",
    "smooth_feasible",
    "euler_xyz",
    "euler_rates_matrix",
    "check_length",
    "leg_angles_as_arrays",
    "check_pose",
    "unit_vector",
]

_TINY = 1e-30
BRANCHES = (0, 1)  # 0: working branch of alpha (spec 3.2), 1: the other root
FK_MODES = ("reference", "any", 1, -1)


# ----------------------------------------------------------------------------- design


def check_length(name, value, positive=True):
    """Raise ValueError unless a concrete design length ``name`` is a finite scalar > 0 (>= 0
    with ``positive=False``), metres; traced values pass unchecked."""
    if isinstance(value, (int, float, np.ndarray, np.generic)):
        v = np.asarray(value, dtype=float)
        if v.shape != ():
            raise ValueError(f"design parameter {name!r} must be a scalar, got shape {v.shape}")
        if not np.isfinite(v) or (v <= 0 if positive else v < 0):
            what = "positive" if positive else "non-negative"
            raise ValueError(f"design parameter {name!r} must be {what} (metres), got {value!r}")


def leg_angles_as_arrays(design, names=("delta", "eps")):
    """Check the per-leg angle fields ``names`` of a frozen design (shape (3,), radians) and store
    concrete tuples/lists as float arrays; traced values pass unchecked. Raises ValueError naming
    the field (``design`` itself when it is not a design dataclass with those fields)."""
    if not isinstance(names, tuple | list) or not all(isinstance(n, str) for n in names):
        raise ValueError(f"names must be a tuple of design field names, got {names!r}")
    if (
        not dataclasses.is_dataclass(design)
        or isinstance(design, type)
        or not all(hasattr(design, n) for n in names)
    ):
        raise ValueError(
            f"design must be a mechanism Design with the angle fields {tuple(names)}, got "
            f"{type(design).__name__}"
        )
    for name in names:
        v = getattr(design, name)
        if isinstance(v, (tuple, list, np.ndarray)):
            if np.shape(v) != (3,):
                raise ValueError(
                    f"design parameter {name!r} must have shape (3,), got {np.shape(v)}"
                )
            object.__setattr__(design, name, np.asarray(v, dtype=float))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Design:
    """Geometry of the three-pantograph device (SI units; every field is a pytree leaf).

    Attributes:
        L1: proximal (motor-driven) pantograph link, m.
        L2: distal pantograph link (elbow to apex), m.
        L3: connecting bar from the sphere centre Q_i to the handle joint E_i, m.
        R0: radius of the motor (pantograph) planes, m.
        R1: radius of the handle-joint circle |E_i - P|, m.
        SL1: inward offset of the sphere centre from the motor plane, m (R_Q = R0 - SL1).
        delta: (3,) base placement angles of the pantograph planes, rad.
        eps: (3,) handle placement angles of E_i, rad ([choice] eps = delta).
        p_d: bar diameter of the RRR limit (P28), m ([choice] 10 mm).
        t_bracket: lateral half-thickness of the RRR bracket (P28), m ([choice] 5 mm).
    """

    L1: jax.Array | float = 0.08
    L2: jax.Array | float = 0.08
    L3: jax.Array | float = 0.16
    R0: jax.Array | float = 0.128
    R1: jax.Array | float = 0.128
    SL1: jax.Array | float = 0.0
    delta: jax.Array | tuple = (0.0, 2.0 * np.pi / 3.0, 4.0 * np.pi / 3.0)
    eps: jax.Array | tuple = (0.0, 2.0 * np.pi / 3.0, 4.0 * np.pi / 3.0)
    p_d: jax.Array | float = 0.010
    t_bracket: jax.Array | float = 0.005

    def __post_init__(self):
        for name in ("L1", "L2", "L3", "R0", "R1", "p_d", "t_bracket"):
            check_length(name, getattr(self, name), positive=True)
        check_length("SL1", self.SL1, positive=False)
        leg_angles_as_arrays(self)

    @classmethod
    def paper(cls) -> Design:
        """The source's comparison design: L1 = L2 = 80, L3 = 160, R0 = R1 = 128 mm, SL1 = 0."""
        return cls()

    @classmethod
    def from_mm(cls, L1, L2, L3, R0, R1, SL1=0.0, **kw) -> Design:
        """A design from lengths in millimetres (other keywords as in the constructor)."""
        return cls(
            L1=L1 * 1e-3,
            L2=L2 * 1e-3,
            L3=L3 * 1e-3,
            R0=R0 * 1e-3,
            R1=R1 * 1e-3,
            SL1=SL1 * 1e-3,
            **kw,
        )

    def replace(self, **kw) -> Design:
        """A copy with some fields replaced."""
        return dataclasses.replace(self, **kw)

    @property
    def RQ(self):
        """Radius of the plane of the sphere centres, R_Q = R0 - SL1 (m)."""
        return self.R0 - self.SL1


def _check_design(design):
    """ValueError naming ``design`` unless it is a pantograph_haptic.Design."""
    if not isinstance(design, Design):
        raise ValueError(f"design must be a pantograph_haptic.Design, got {type(design).__name__}")


def _dtype(*xs):
    return jnp.result_type(*[jnp.asarray(x) for x in xs], float)


def check_pose(p, R):
    """(p (3,), R (3, 3)) as arrays of one float dtype; ValueError naming p or R on a bad shape."""
    p = real_array(p, "p")
    R = real_array(R, "R")
    if p.shape != (3,):
        raise ValueError(f"p must have shape (3,) (metres, base frame), got {p.shape}")
    if R.shape != (3, 3):
        raise ValueError(f"R must have shape (3, 3) (rotation matrix), got {R.shape}")
    dt = _dtype(p, R)
    return p.astype(dt), R.astype(dt)


def _check_branch(branch):
    if (
        isinstance(branch, bool)
        or not isinstance(branch, int | np.integer)
        or branch not in BRANCHES
    ):
        raise ValueError(f"branch must be 0 (working root) or 1 (other root), got {branch!r}")


def _check_theta(theta):
    theta = real_array(theta, "theta")
    if theta.shape != (6,):
        raise ValueError(
            f"theta must have shape (6,) (th11, th21, th12, th22, th13, th23 in rad), got {theta.shape}"
        )
    return theta.astype(_dtype(theta))


def _leg_axes(design, dt):
    """Base-fixed unit vectors of the legs, each (3, 3) with one row per leg: n_i, y_i."""
    d = jnp.asarray(design.delta, dt)
    c, s = jnp.cos(d), jnp.sin(d)
    z = jnp.zeros_like(c)
    n = jnp.stack([c, s, z], axis=-1)
    y = jnp.stack([-s, c, z], axis=-1)
    return n, y


def _hand_axes(design, R, dt):
    """Handle-fixed axes in {b}: a_i (radial), h_i (alpha axis), rows per leg; b the normal."""
    e = jnp.asarray(design.eps, dt)
    c, s = jnp.cos(e), jnp.sin(e)
    z = jnp.zeros_like(c)
    a = jnp.stack([c, s, z], axis=-1) @ R.T
    h = jnp.stack([-s, c, z], axis=-1) @ R.T
    return a, h, R[:, 2]


def _wrap(a):
    return jnp.arctan2(jnp.sin(a), jnp.cos(a))


def euler_xyz(u, v, gamma):
    """The source's orientation R(u, v, gamma) = Rx(u) Ry(v) Rz(gamma) (rad, scalars)."""
    u, v, gamma = (real_array(x, n, ()) for x, n in ((u, "u"), (v, "v"), (gamma, "gamma")))
    return spatial.rotx(u) @ spatial.roty(v) @ spatial.rotz(gamma)


def euler_rates_matrix(u, v):
    """E with omega = E (u_dot, v_dot, gamma_dot) for R = Rx(u) Ry(v) Rz(gamma) (spec 6)."""
    u, v = real_array(u, "u", ()), real_array(v, "v", ())
    ex = jnp.array([1.0, 0.0, 0.0], _dtype(u, v))
    Rx = spatial.rotx(u)
    return jnp.stack([ex, Rx[:, 1], (Rx @ spatial.roty(v))[:, 2]], axis=1)


# ----------------------------------------------------------------------------- inverse kinematics


class IKSolution(NamedTuple):
    """Everything the closed-form IK computes (legs along the first axis)."""

    theta: jax.Array  # (6,) motor angles, rad
    valid: jax.Array  # () bool: a real working solution (alpha exists, kite reaches, convex)
    alpha: jax.Array  # (3,) handle-joint angles, rad
    E: jax.Array  # (3, 3) handle joints, m
    Q: jax.Array  # (3, 3) sphere centres, m
    A: jax.Array  # (3, 3) elbows of motor 1, m
    B: jax.Array  # (3, 3) elbows of motor 2, m
    s: jax.Array  # (3,) sqrt(rho^2 - c^2) of (P2); 0 at the double root
    rho: jax.Array  # (3,) sqrt(1 - (n.h)^2)
    Lm: jax.Array  # (3,) |Q_i - M'_i|, m
    cos_alpha: jax.Array  # (3,)
    leg_valid: jax.Array  # (3,) bool
    n: jax.Array  # (3, 3) plane normals n_i
    h: jax.Array  # (3, 3) alpha axes h_i
    d: jax.Array  # (3, 3) bar directions from E_i to Q_i


def ik_full(design: Design, p, R, branch: int = 0) -> IKSolution:
    """Closed-form inverse kinematics with all intermediates (P1-P6, corrected as in spec 3).

    Args:
        design: the geometry.
        p: (3,) handle centre P in {b}, m.
        R: (3, 3) handle orientation (columns: handle axes in {b}).
        branch: 0 = working root of the plane condition (bar below the handle, continuous with
            the reference pose), 1 = the other root.

    Returns:
        IKSolution; at unreachable poses every value stays finite and ``valid`` is False.
    """
    _check_design(design)
    _check_branch(branch)
    p, R = check_pose(p, R)
    dt = p.dtype
    L1, L2, L3 = (jnp.asarray(x, dt) for x in (design.L1, design.L2, design.L3))
    R1, RQ = jnp.asarray(design.R1, dt), jnp.asarray(design.RQ, dt)
    n, y = _leg_axes(design, dt)
    a, h, b = _hand_axes(design, R, dt)
    E = p + R1 * a  # handle joints E_i = p + R1 a_i
    # (P2): A sin(alpha) + B cos(alpha) = c
    Ac = jnp.sum(n * a, axis=-1)
    Bc = n @ b
    c = (n @ p + R1 * Ac - RQ) / L3
    rho2 = Ac * Ac + Bc * Bc
    s2 = rho2 - c * c
    rho_ok = rho2 > 1e-24
    alpha_ok = rho_ok & (s2 >= 0.0)
    s = safe_sqrt(s2, _TINY)
    rho2s = jnp.where(rho_ok, rho2, 1.0)
    sgn = 1.0 if branch == 0 else -1.0
    sin_a = (c * Ac - sgn * s * Bc) / rho2s
    cos_a = (c * Bc + sgn * s * Ac) / rho2s
    alpha = jnp.arctan2(sin_a, cos_a)
    d = -sin_a[:, None] * a - cos_a[:, None] * b  # (P8) bar direction E -> Q
    Q = E + L3 * d
    # (P3)-(P6): pantograph inverse in the plane, relative to M'_i = R_Q n_i
    yq = jnp.sum(y * Q, axis=-1)
    zq = Q[:, 2]
    Lm2 = yq * yq + zq * zq
    Lm = safe_sqrt(Lm2, _TINY)
    th_m = jnp.arctan2(zq, yq)
    Lms = jnp.where(Lm > 1e-15, Lm, 1.0)
    cp = (Lm2 + L1 * L1 - L2 * L2) / (2.0 * Lms * L1)
    reach = (Lm > jnp.abs(L1 - L2)) & (Lm < L1 + L2) & (jnp.abs(cp) < 1.0)
    convex = Lm2 > L1 * L1 - L2 * L2  # convex-kite mode (binds only for L1 > L2)
    th_p = jnp.arctan2(safe_sqrt(1.0 - cp * cp, _TINY), cp)
    th1 = th_m - th_p
    th2 = th_m + th_p
    theta = jnp.stack([th1, th2], axis=-1).reshape(6)
    z3 = jnp.array([0.0, 0.0, 1.0], dt)
    Mp = RQ * n
    A = Mp + L1 * (jnp.cos(th1)[:, None] * y + jnp.sin(th1)[:, None] * z3)
    B = Mp + L1 * (jnp.cos(th2)[:, None] * y + jnp.sin(th2)[:, None] * z3)
    leg_valid = alpha_ok & reach & convex
    return IKSolution(
        theta,
        jnp.all(leg_valid),
        alpha,
        E,
        Q,
        A,
        B,
        s,
        jnp.sqrt(rho2),
        Lm,
        cos_a,
        leg_valid,
        n,
        h,
        d,
    )


def ik(design: Design, p, R, branch: int = 0):
    """Closed-form inverse kinematics (P1-P6).

    Args:
        design: the geometry.
        p: (3,) handle centre in {b}, m.
        R: (3, 3) handle orientation.
        branch: 0 working root of alpha (default), 1 the other root.

    Returns:
        (theta (6,) rad ordered (th11, th21, th12, th22, th13, th23), valid () bool).
    """
    _check_design(design)
    sol = ik_full(design, p, R, branch)
    return sol.theta, sol.valid


# ----------------------------------------------------------------------------- Jacobians


def unit_vector(v):
    """v / |v| along the last axis (v itself where |v| <= 1e-300; finite gradient at 0)."""
    v = real_array(v, "v")
    nrm = spatial.safe_norm(v, axis=-1)
    return v / jnp.where(nrm > 1e-300, nrm, 1.0)[..., None]


def reciprocal_screws(design: Design, p, R, branch: int = 0):
    """Reciprocal force lines of the six motor chains (P23-P27) and their work factors (P22).

    Returns:
        (t (3, 2, 3) unit line directions [leg, motor], W (3, 2) = n_i.((Q_i - M'_i) x t), m,
        sol the IKSolution).
    """
    _check_design(design)
    sol = ik_full(design, p, R, branch)
    Q, E = sol.Q, sol.E
    nN = jnp.cross(Q - E, sol.h)  # (P23) normal of the plane through Q and the alpha axis
    q1 = jnp.cross(Q - sol.A, sol.n)  # (P24) normal of the plane through Q and the elbow axis
    q2 = jnp.cross(Q - sol.B, sol.n)  # (P27)
    t1 = unit_vector(jnp.cross(nN, q1))  # (P25) [fix]: q1 in the denominator
    t2 = unit_vector(jnp.cross(nN, q2))
    t = jnp.stack([t1, t2], axis=1)
    Mp = jnp.asarray(design.RQ, Q.dtype) * sol.n
    W = jnp.einsum("ik,ijk->ij", sol.n, jnp.cross((Q - Mp)[:, None, :], t))
    return t, W, sol


def jacobian(design: Design, p, R, branch: int = 0):
    """6x6 Jacobian by reciprocal screws (P18-P27, spec 5): theta_dot = J (v_P; omega).

    Row 2(i-1)+j is [t_ji^T, ((Q_i - P) x t_ji)^T] / W_ji. Near a serial singularity (W -> 0)
    the rows grow large but stay finite.

    Args:
        design: the geometry.
        p: (3,) handle centre, m; R: (3, 3) orientation.
        branch: alpha root (0 working).

    Returns:
        J (6, 6), columns multiplying (v_P; omega) in {b}, lengths in metres.
    """
    _check_design(design)
    p, R = check_pose(p, R)
    t, W, sol = reciprocal_screws(design, p, R, branch)
    mom = jnp.cross((sol.Q - p)[:, None, :], t)
    rows = jnp.concatenate([t, mom], axis=-1)  # (3, 2, 6)
    Ws = jnp.where(jnp.abs(W) > 1e-300, W, 1e-300)
    return (rows / Ws[..., None]).reshape(6, 6)


def jacobian_ik(design: Design, p, R, branch: int = 0):
    """Jacobian by forward-mode differentiation of the closed-form IK (spec 6).

    Column k perturbs v_P (k < 3) or omega by a left rotation increment exp([xi]x) R (k >= 3).
    """
    _check_design(design)
    p, R = check_pose(p, R)

    def th(xi):
        return ik_full(design, p + xi[:3], spatial.exp_so3(xi[3:]) @ R, branch).theta

    return jax.jacfwd(th)(jnp.zeros(6, p.dtype))


def singularity_measures(design: Design, p, R, branch: int = 0) -> dict:
    """Numerical singularity measures of spec 5.5.

    Returns:
        dict with ``min_abs_W`` (m; serial type -> 0), ``det_Jx`` (parallel type -> 0, the
        6x6 matrix of unit lines (t; (Q - P) x t)), ``inv_condition`` (sigma_min / sigma_max of J),
        ``min_s`` (the smallest s_i of (P2); 0 at the bar-normal case), ``min_line_angle`` (the
        smallest angle between the two lines of a leg, rad).
    """
    _check_design(design)
    p, R = check_pose(p, R)
    t, W, sol = reciprocal_screws(design, p, R, branch)
    mom = jnp.cross((sol.Q - p)[:, None, :], t)
    Jx = jnp.concatenate([t, mom], axis=-1).reshape(6, 6)
    J = jacobian(design, p, R, branch)
    sv = svdvals(J)
    cosang = jnp.abs(jnp.sum(t[:, 0] * t[:, 1], axis=-1))
    sinang = spatial.safe_norm(jnp.cross(t[:, 0], t[:, 1]), axis=-1)
    return {
        "min_abs_W": jnp.min(jnp.abs(W)),
        "det_Jx": det_small(Jx),
        "inv_condition": jnp.where(sv[0] > 0, sv[-1] / jnp.where(sv[0] > 0, sv[0], 1.0), 0.0),
        "min_s": jnp.min(sol.s),
        "min_line_angle": jnp.min(jnp.arctan2(sinang, cosang)),
    }


# ----------------------------------------------------------------------------- RRR limit (P28)


def rrr_limit_angle(p_d, t, L):
    """(P28): smallest bar-to-bracket angle theta_lim = asin(p_d / (2 sqrt(L^2 + t^2))) + atan(t / L).

    Args:
        p_d: bar diameter, m. t: bracket half-thickness, m. L: offset from the R2 axis to the
            bracket corner, m (> 0).

    Returns:
        theta_lim, rad; pi/2 + atan(t/L) where p_d >= 2 sqrt(L^2 + t^2) (no valid pose: the bar
        cannot clear the bracket).
    """
    p_d, t, L = (real_array(x, n) for x, n in ((p_d, "p_d"), (t, "t"), (L, "L")))
    dt = _dtype(p_d, t, L)
    p_d, t, L = p_d.astype(dt), t.astype(dt), L.astype(dt)
    r2 = 2.0 * jnp.sqrt(L * L + t * t)
    ratio = jnp.clip(p_d / r2, 0.0, 1.0)
    return jnp.arcsin(ratio) + jnp.arctan2(t, L)


def rrr_offset_for_limit(theta_lim, p_d, t, n_iter: int = 80):
    """Inverse of (P28): the offset L > 0 that gives ``theta_lim`` (bisection; decreasing in L).

    Returns:
        L, m (the bracket offset); 0 if theta_lim is above the value at L -> 0+.
    """
    if isinstance(n_iter, bool) or not isinstance(n_iter, int | np.integer) or n_iter < 1:
        raise ValueError(f"n_iter must be a positive int (static), got {n_iter!r}")
    theta_lim, p_d, t = (
        real_array(x, n) for x, n in ((theta_lim, "theta_lim"), (p_d, "p_d"), (t, "t"))
    )
    dt = _dtype(theta_lim, p_d, t)
    theta_lim, p_d, t = theta_lim.astype(dt), p_d.astype(dt), t.astype(dt)
    try:
        shape = jnp.broadcast_shapes(theta_lim.shape, p_d.shape, t.shape)
    except ValueError:
        raise ValueError(
            f"theta_lim, p_d and t must broadcast, got shapes {theta_lim.shape}, {p_d.shape}, "
            f"{t.shape}"
        ) from None
    lo = jnp.full(shape, 1e-9, dt)
    hi = jnp.full(shape, 10.0, dt)

    def body(_, lh):
        lo, hi = lh
        mid = 0.5 * (lo + hi)
        too_big = rrr_limit_angle(p_d, t, mid) > theta_lim  # still above: move out
        return jnp.where(too_big, mid, lo), jnp.where(too_big, hi, mid)

    lo, hi = jax.lax.fori_loop(0, n_iter, body, (lo, hi))
    return 0.5 * (lo + hi)


# ----------------------------------------------------------------------------- feasibility (9.1)


def _check_feasibility_options(s_min, m_L, z_min, theta_lim, motor_range, kappa_min):
    """The keywords of :func:`feasibility` as scalars ((2,) for motor_range); ValueError naming
    the keyword otherwise."""
    out = [real_array(x, n, ()) for x, n in ((s_min, "s_min"), (m_L, "m_L"), (z_min, "z_min"))]
    th = None if theta_lim is None else real_array(theta_lim, "theta_lim", ())
    mr = None
    if motor_range is not None:
        mr = real_array(motor_range, "motor_range")
        if mr.shape != (2,):
            raise ValueError(f"motor_range must be (lo, hi) in rad, got shape {mr.shape}")
    ka = None if kappa_min is None else real_array(kappa_min, "kappa_min", ())
    return (*out, th, mr, ka)


def feasibility(
    design: Design,
    p,
    R,
    *,
    branch: int = 0,
    s_min=1e-3,
    m_L=1e-3,
    z_min=0.0,
    theta_lim=None,
    motor_range=None,
    kappa_min=None,
) -> dict:
    """The per-check feasibility of a pose (spec 9.1, F1-F7), each a () bool over the legs.

    Args:
        design, p, R, branch: as in :func:`ik`.
        s_min: F1 lower bound of s_i (dimensionless).
        m_L: F2 pantograph reach margin, m.
        z_min: F4 lowest sphere-centre height, m.
        theta_lim: F6 RRR limit angle, rad (None: off). Bracket direction +n_i ([choice]).
        motor_range: F5 (lo, hi) motor-angle bounds, rad (None: off).
        kappa_min: F7 floor of 1/CN(J) (None: off).

    Returns:
        dict F1..F7 and ``feasible`` (their conjunction).
    """
    _check_design(design)
    s_min, m_L, z_min, theta_lim, motor_range, kappa_min = _check_feasibility_options(
        s_min, m_L, z_min, theta_lim, motor_range, kappa_min
    )
    sol = ik_full(design, p, R, branch)
    dt = sol.Q.dtype
    L1, L2, L3 = (jnp.asarray(x, dt) for x in (design.L1, design.L2, design.L3))
    true = jnp.asarray(True)
    F1 = jnp.all((sol.rho > 1e-12) & (sol.s >= s_min))
    Lm = sol.Lm
    F2 = jnp.all(
        (Lm > jnp.abs(L1 - L2) + m_L)
        & (Lm < L1 + L2 - m_L)
        & (Lm * Lm - (L1 * L1 - L2 * L2) > 2.0 * m_L * jnp.maximum(L1, L2))
    )
    F3 = jnp.all(sol.cos_alpha > 0.0)
    F4 = jnp.all(sol.Q[:, 2] > z_min)
    F5 = true
    if motor_range is not None:
        lo, hi = motor_range
        F5 = jnp.all((sol.theta >= lo) & (sol.theta <= hi))
    F6 = true
    if theta_lim is not None:
        e = -sol.d  # bar direction seen from the joint, (E - Q) / L3
        F6 = jnp.all(jnp.sum(e * sol.n, axis=-1) <= jnp.cos(theta_lim))
    F7 = true
    if kappa_min is not None:
        J = jacobian(design, p, R, branch)
        sv = svdvals(J)
        F7 = sv[-1] >= kappa_min * sv[0]
    ok = F1 & F2 & F3 & F4 & F5 & F6 & F7 & sol.valid
    return {"F1": F1, "F2": F2, "F3": F3, "F4": F4, "F5": F5, "F6": F6, "F7": F7, "feasible": ok}


def feasible(design: Design, p, R, **kw):
    """() bool: the pose passes the feasibility test of spec 9.1 (keywords as :func:`feasibility`)."""
    _check_design(design)
    return feasibility(design, p, R, **kw)["feasible"]


def feasibility_margins(
    design: Design,
    p,
    R,
    *,
    branch: int = 0,
    s_min=1e-3,
    m_L=1e-3,
    z_min=0.0,
    theta_lim=None,
    motor_range=None,
    kappa_min=None,
) -> dict:
    """Signed, smooth margins of the checks F1-F7 of spec 9.1: > 0 where the check passes.

    Each entry has the sign of the matching test of :func:`feasibility` (the same keywords and
    defaults) and is a smooth function of the design and the pose on both sides of the boundary,
    so that a workspace surrogate built from it has a useful gradient. Lengths are divided by
    ell = L1 + L2 (the pantograph reach), so every margin is dimensionless and of order 1:

    - F1: s_i^2 - s_min^2 with s_i^2 = rho_i^2 - c_i^2 of (P2) (negative where alpha does not
      exist; ``feasibility`` tests s_i >= s_min), (3,);
    - F2: (L_m - (L1 - L2) - m_L)/ell, (L_m - (L2 - L1) - m_L)/ell (together L_m > |L1 - L2| +
      m_L), (L1 + L2 - m_L - L_m)/ell and (L_m^2 - (L1^2 - L2^2) - 2 m_L max(L1, L2))/ell^2, (12,);
    - F3: cos alpha_i, (3,); F4: (Q_iz - z_min)/ell, (3,);
    - F5 (motor_range given): (theta - lo)/pi and (hi - theta)/pi, (12,);
    - F6 (theta_lim given): cos(theta_lim) - e_i . n_i, (3,);
    - F7 (kappa_min given): sigma_min(J)/sigma_max(J) - kappa_min, (1,).

    Args:
        design, p, R, branch, s_min, m_L, z_min, theta_lim, motor_range, kappa_min: as in
            :func:`feasibility`.

    Returns:
        dict "F1".."F4" (and "F5".."F7" where requested) of 1-D margin arrays.

    References:
        Spec pantograph_haptic.md 9.1 (the checks), 3.2 (P2) (s_i).
    """
    _check_design(design)
    s_min, m_L, z_min, theta_lim, motor_range, kappa_min = _check_feasibility_options(
        s_min, m_L, z_min, theta_lim, motor_range, kappa_min
    )
    sol = ik_full(design, p, R, branch)
    p, R = check_pose(p, R)
    dt = sol.Q.dtype
    L1, L2, L3 = (jnp.asarray(x, dt) for x in (design.L1, design.L2, design.L3))
    ell = L1 + L2
    # (P2): s^2 = A^2 + B^2 - c^2, recomputed unclipped (ik_full keeps s >= 0)
    n, _ = _leg_axes(design, dt)
    a, _, b = _hand_axes(design, R, dt)
    Ac = jnp.sum(n * a, axis=-1)
    Bc = n @ b
    c = (n @ p + jnp.asarray(design.R1, dt) * Ac - jnp.asarray(design.RQ, dt)) / L3
    s2 = Ac * Ac + Bc * Bc - c * c
    Lm = sol.Lm
    out = {
        "F1": s2 - jnp.asarray(s_min, dt) ** 2,
        "F2": jnp.concatenate(
            [
                (Lm - (L1 - L2) - m_L) / ell,
                (Lm - (L2 - L1) - m_L) / ell,
                (L1 + L2 - m_L - Lm) / ell,
                (Lm * Lm - (L1 * L1 - L2 * L2) - 2.0 * m_L * jnp.maximum(L1, L2)) / (ell * ell),
            ]
        ),
        "F3": sol.cos_alpha,
        "F4": (sol.Q[:, 2] - z_min) / ell,
    }
    if motor_range is not None:
        lo, hi = motor_range
        out["F5"] = jnp.concatenate([(sol.theta - lo) / np.pi, (hi - sol.theta) / np.pi])
    if theta_lim is not None:
        out["F6"] = jnp.cos(theta_lim) - jnp.sum(-sol.d * sol.n, axis=-1)
    if kappa_min is not None:
        sv = svdvals(jacobian(design, p, R, branch))
        out["F7"] = jnp.reshape(sv[-1] / sv[0] - kappa_min, (1,))
    return out


def smooth_feasible(design: Design, p, R, temperature=0.02, **kw):
    """() smooth margin of the whole test of spec 9.1: soft-min of :func:`feasibility_margins`.

    m = -t log sum_k exp(-m_k / t) (t = ``temperature``), a lower bound of the smallest margin
    within t log(K) of it (K the number of margins): m > 0 implies every check passes. A
    workspace surrogate weights a pose by sigmoid(m / tau).

    Args:
        design, p, R: as in :func:`feasibility`; keywords as :func:`feasibility_margins`.
        temperature: t > 0, in the (dimensionless) units of the margins.

    Returns:
        () the smooth margin.
    """
    _check_design(design)
    temperature = real_array(temperature, "temperature", ())
    t = concrete(temperature)  # None under jit: the check runs on concrete input only
    if t is not None and not (np.isfinite(t) and t > 0):
        raise ValueError(f"temperature must be a positive finite number, got {float(t)!r}")
    m = jnp.concatenate(list(feasibility_margins(design, p, R, **kw).values()))
    return -temperature * jax.nn.logsumexp(-m / temperature)


# ----------------------------------------------------------------------------- forward kinematics


def sphere_centres(design: Design, theta):
    """Sphere centres from the motor angles (spec 4.1, the kite form of (P7)).

    Returns:
        (Q (3, 3) m, ok () bool: L2 >= L1 |sin theta_p| on every leg).
    """
    _check_design(design)
    theta = _check_theta(theta)
    dt = theta.dtype
    L1, L2 = jnp.asarray(design.L1, dt), jnp.asarray(design.L2, dt)
    th = theta.reshape(3, 2)
    th_m = 0.5 * (th[:, 0] + th[:, 1])
    th_p = 0.5 * (th[:, 1] - th[:, 0])
    disc = L2 * L2 - (L1 * jnp.sin(th_p)) ** 2
    Lm = L1 * jnp.cos(th_p) + safe_sqrt(disc, _TINY)
    n, y = _leg_axes(design, dt)
    z3 = jnp.array([0.0, 0.0, 1.0], dt)
    Q = jnp.asarray(design.RQ, dt) * n + Lm[:, None] * (
        jnp.cos(th_m)[:, None] * y + jnp.sin(th_m)[:, None] * z3
    )
    return Q, jnp.all((disc >= 0.0) & (Lm > 0.0))


def _check_alpha_Q(alpha, Q):
    """(alpha (3,), Q (3, 3)) as real arrays of one dtype; ValueError naming alpha or Q."""
    alpha, Q = real_array(alpha, "alpha", (3,)), real_array(Q, "Q", (3, 3))
    dt = _dtype(alpha, Q)
    return alpha.astype(dt), Q.astype(dt)


def _oQ(design, alpha):
    """(P8) sphere centres in the handle frame, (3, 3), and their alpha derivatives."""
    dt = alpha.dtype
    e = jnp.asarray(design.eps, dt)
    ce, se = jnp.cos(e), jnp.sin(e)
    R1, L3 = jnp.asarray(design.R1, dt), jnp.asarray(design.L3, dt)
    r = R1 - L3 * jnp.sin(alpha)
    zc = -L3 * jnp.cos(alpha)
    oQ = jnp.stack([ce * r, se * r, zc], axis=-1)
    dr = -L3 * jnp.cos(alpha)
    doQ = jnp.stack([ce * dr, se * dr, L3 * jnp.sin(alpha)], axis=-1)
    return oQ, doQ


_PAIRS = ((0, 1), (1, 2), (2, 0))


def distance_residual(design: Design, alpha, Q):
    """(P9) F_jk(alpha) = |oQ_j - oQ_k|^2 - |Q_j - Q_k|^2 for (j, k) = (1,2), (2,3), (3,1).

    Returns:
        (F (3,) m^2, J_F (3, 3) = dF/dalpha).
    """
    _check_design(design)
    alpha, Q = _check_alpha_Q(alpha, Q)
    oQ, doQ = _oQ(design, alpha)
    F, rows = [], []
    for j, k in _PAIRS:
        dq = oQ[j] - oQ[k]
        F.append(jnp.sum(dq * dq) - jnp.sum((Q[j] - Q[k]) ** 2))
        row = [jnp.zeros((), alpha.dtype)] * 3
        row[j] = 2.0 * jnp.dot(dq, doQ[j])
        row[k] = -2.0 * jnp.dot(dq, doQ[k])
        rows.append(jnp.stack(row))
    return jnp.stack(F), jnp.stack(rows)


def _triangle_frame(X):
    u = unit_vector(X[0] - X[2])
    w = unit_vector(jnp.cross(X[1] - X[0], X[2] - X[0]))
    v = jnp.cross(w, u)
    return jnp.stack([u, v, w], axis=1)


def pose_from_alpha(design: Design, alpha, Q):
    """(P10-P16, corrected): the pose (p, R) that carries the handle triangle oQ(alpha) onto Q."""
    _check_design(design)
    alpha, Q = _check_alpha_Q(alpha, Q)
    oQ, _ = _oQ(design, alpha)
    Fo = _triangle_frame(oQ)
    Fb = _triangle_frame(Q)
    R = Fb @ Fo.T
    p = Q[0] - R @ oQ[0]
    return p, R


def assembly_mode(design: Design, alpha, Q):
    """Assembly-mode label: sign of det(dF/dalpha) at a solution (+1 / -1; 0 exactly singular).

    Two solutions with different labels are separated by a direct-kinematic singularity.
    """
    _check_design(design)
    _, JF = distance_residual(design, alpha, Q)
    return jnp.sign(det_small(JF))


def reference_theta(dtype=float):
    """theta_ref = (45 deg, 135 deg) x 3 (spec 4.4)."""
    return jnp.tile(jnp.array([np.pi / 4, 3 * np.pi / 4], dtype), 3)


def reference_pose(design: Design, dtype=None):
    """Handle pose at theta_ref (closed form: on the base axis, R = I).

    Returns:
        (p (3,), R (3, 3), alpha (3,)).
    """
    _check_design(design)
    dt = dtype or _dtype(design.L1)
    L1, L2, L3 = (jnp.asarray(x, dt) for x in (design.L1, design.L2, design.L3))
    c0 = (jnp.asarray(design.R1, dt) - jnp.asarray(design.RQ, dt)) / L3
    sp = jnp.sin(jnp.asarray(np.pi / 4, dt))
    Lm = L1 * jnp.cos(jnp.asarray(np.pi / 4, dt)) + safe_sqrt(L2 * L2 - (L1 * sp) ** 2, _TINY)
    ca = safe_sqrt(1.0 - c0 * c0, _TINY)
    z = Lm + L3 * ca
    p = jnp.stack([jnp.zeros_like(z), jnp.zeros_like(z), z])
    alpha = jnp.full((3,), jnp.arctan2(c0, ca))
    return p, jnp.eye(3, dtype=dt), alpha


def reference_mode(design: Design, dtype=None):
    """Assembly-mode label of the reference configuration theta_ref."""
    _check_design(design)
    _, _, alpha = reference_pose(design, dtype)
    Q, _ = sphere_centres(design, reference_theta(alpha.dtype))
    return assembly_mode(design, alpha, Q)


def cold_start_alpha(design: Design, theta):
    """Cold-start seed of spec 4.4: handle parallel to the base above the centroid of the Q_i."""
    _check_design(design)
    theta = _check_theta(theta)
    dt = theta.dtype
    Q, _ = sphere_centres(design, theta)
    L3 = jnp.asarray(design.L3, dt)
    c0 = (jnp.asarray(design.R1, dt) - jnp.asarray(design.RQ, dt)) / L3
    p0 = jnp.mean(Q, axis=0) + jnp.stack([0.0 * c0, 0.0 * c0, L3 * safe_sqrt(1.0 - c0 * c0, _TINY)])
    sol = ik_full(design, p0, jnp.eye(3, dtype=dt), 0)
    ok = (sol.rho > 1e-12) & (sol.s > 0.0)
    return jnp.where(ok, sol.alpha, jnp.arcsin(jnp.clip(c0, -1.0, 1.0)))


class FKResult(NamedTuple):
    """Result of the forward kinematics (all fields finite)."""

    p: jax.Array  # (3,) m
    R: jax.Array  # (3, 3)
    alpha: jax.Array  # (3,) rad
    converged: jax.Array  # () bool: validated and (if requested) in the requested mode
    solved: jax.Array  # () bool: max|F| < tol
    validated: jax.Array  # () bool: IK(p, R) reproduces theta (working branch)
    mode: jax.Array  # () +1 / -1 assembly-mode label (sign det dF/dalpha)
    same_mode: jax.Array  # () bool: mode equals the reference configuration's mode
    residual: jax.Array  # () max|F|, m^2
    theta_error: jax.Array  # () max |IK(p, R) - theta|, rad
    iterations: jax.Array  # () int, Newton steps taken
    feasible: jax.Array  # () bool, spec 9.1 F1-F4 with default margins


def _tols(dt, tol, theta_tol):
    f64 = jnp.dtype(dt) == jnp.float64
    tol = (1e-12 if f64 else 1e-7) if tol is None else tol
    theta_tol = (1e-9 if f64 else 1e-3) if theta_tol is None else theta_tol
    return tol, theta_tol


def _alpha_residual(Q, alpha, design):
    """(P9) F(alpha) for the sphere centres Q, in the argument order of ``closure.newton``."""
    return distance_residual(design, alpha, Q)[0]


def _alpha_jacobian(Q, alpha, design):
    """(P9) J_F = dF/dalpha, (3, 3)."""
    return distance_residual(design, alpha, Q)[1]


def _newton_alpha(design, Q, alpha0, max_iter, tol):
    """Newton-Raphson on the distance system with a backtracking line search (spec 4.2).

    ``jaxkin.closure.newton``: at most ``max_iter`` steps, each the longest of 1, 1/2, ...,
    2^-13 (>= 1e-4) that lowers max|F|, frozen once max|F| < tol or when no step length helps.

    Returns:
        (alpha (3,), steps () int, max|F| () m^2).
    """
    sol = closure.newton(
        _alpha_residual,
        Q,
        alpha0,
        design,
        n_steps=max_iter,
        damping=0.0,
        line_search=14,
        jacobian=_alpha_jacobian,
        stop_at_tol=True,
        tol=tol,
        ord=jnp.inf,
    )
    return sol.x, sol.steps, sol.residual


def _pose_residual(theta, x, pose0):
    """theta - IK(p0 + x[:3], Exp(x[3:]) R0) (wrapped), rad: the closure in pose coordinates."""
    design, p0, R0 = pose0
    return _wrap(theta - ik_full(design, p0 + x[:3], spatial.exp_so3(x[3:]) @ R0, 0).theta)


def _pose_jacobian(theta, x, pose0):
    """d _pose_residual / dx = -J(p, R) (the screw Jacobian, exact at x = 0), (6, 6)."""
    design, p0, R0 = pose0
    return -jacobian(design, p0 + x[:3], spatial.exp_so3(x[3:]) @ R0, 0)


def _check_mode(mode):
    if isinstance(mode, bool) or mode not in FK_MODES:
        raise ValueError(f"mode must be one of {FK_MODES}, got {mode!r}")


def fk_solve(
    design: Design,
    theta,
    guess=None,
    *,
    mode="reference",
    max_iter: int = 50,
    tol=None,
    theta_tol=None,
) -> FKResult:
    """Forward kinematics by Newton-Raphson on alpha (spec 4), validated by the IK.

    Args:
        design: the geometry.
        theta: (6,) motor angles, rad.
        guess: None (cold start of spec 4.4), a (3,) alpha seed (tracking: the previous
            sample's alpha), or a pose tuple (p (3,), R (3, 3)) whose IK alpha seeds the solve.
        mode: "reference" (converged requires the reference configuration's assembly mode),
            "any" (any validated working-branch solution), or +1 / -1 (that mode label).
        max_iter: Newton iteration cap (static).
        tol: residual tolerance on max|F|, m^2 (default 1e-12 float64, 1e-7 float32).
        theta_tol: validation tolerance on IK(p, R) - theta, rad (1e-9 / 1e-3).

    Returns:
        FKResult. Derivatives of p and R with respect to theta and the design are the implicit
        ones (dx = J^-1 dtheta), not derivatives of the iterations.
    """
    _check_design(design)
    _check_mode(mode)
    if isinstance(max_iter, bool) or not isinstance(max_iter, int | np.integer) or max_iter < 0:
        raise ValueError(f"max_iter must be an int >= 0 (static), got {max_iter!r}")
    theta = _check_theta(theta)
    dt = theta.dtype
    tol, theta_tol = _tols(dt, tol, theta_tol)
    if guess is None:
        alpha0 = cold_start_alpha(design, theta)
    elif isinstance(guess, (tuple, list)):
        if len(guess) != 2:
            raise ValueError("guess as a pose must be a tuple (p (3,), R (3, 3))")
        alpha0 = ik_full(design, guess[0], guess[1], 0).alpha.astype(dt)
    else:
        alpha0 = jnp.asarray(guess)
        if alpha0.shape != (3,):
            raise ValueError(
                f"guess must be None, alpha (3,) or a pose (p, R); got shape {alpha0.shape}"
            )
        alpha0 = alpha0.astype(dt)
    # the solve itself is not differentiated: implicit derivative below
    d_sg = jax.lax.stop_gradient(design)
    th_sg = jax.lax.stop_gradient(theta)
    Q, q_ok = sphere_centres(d_sg, th_sg)
    al, k, fn = _newton_alpha(d_sg, Q, jax.lax.stop_gradient(alpha0), max_iter, tol)
    p0, R0 = pose_from_alpha(d_sg, al, Q)
    p0, R0 = jax.lax.stop_gradient(p0), jax.lax.stop_gradient(R0)
    solved = (fn < tol) & q_ok
    sol = ik_full(design, p0, R0, 0)
    err = jnp.max(jnp.abs(_wrap(theta - sol.theta)))
    validated = solved & sol.valid & (err < theta_tol)
    lbl = assembly_mode(d_sg, al, Q)
    ref = reference_mode(d_sg, dt)
    same = lbl == ref
    if mode == "reference":
        converged = validated & same
    elif mode == "any":
        converged = validated
    else:
        converged = validated & (lbl == mode)
    # implicit differentiation: one pose-space Newton step from (p0, R0) on theta - IK(x) = 0
    # (closure.newton), whose value change is the (tiny) residual and whose derivative is the
    # implicit one, dx = J^-1 d(theta - IK); none where the solution is not validated
    step = closure.newton(
        _pose_residual,
        theta,
        jnp.zeros(6, dt),
        (design, p0, R0),
        n_steps=1,
        damping=0.0,
        jacobian=_pose_jacobian,
    )
    dx = jnp.where(validated, step.x, 0.0)
    p = p0 + dx[:3]
    R = spatial.exp_so3(dx[3:]) @ R0
    feas = feasible(d_sg, p0, R0)
    return FKResult(p, R, sol.alpha, converged, solved, validated, lbl, same, fn, err, k, feas)


def fk(
    design: Design,
    theta,
    guess=None,
    *,
    mode="reference",
    max_iter: int = 50,
    tol=None,
    theta_tol=None,
):
    """Forward kinematics (spec 4): (p (3,) m, R (3, 3), converged () bool).

    ``converged`` is False when Newton did not converge, when IK(p, R) does not reproduce theta
    on the working branch, or (mode="reference", the default) when the solution found lies in a
    different assembly mode from the reference configuration. See :func:`fk_solve`.
    """
    _check_design(design)
    r = fk_solve(design, theta, guess, mode=mode, max_iter=max_iter, tol=tol, theta_tol=theta_tol)
    return r.p, r.R, r.converged


def fk_continuation(
    design: Design,
    theta,
    n_steps: int = 8,
    theta_ref=None,
    *,
    mode="any",
    max_iter: int = 50,
    tol=None,
    theta_tol=None,
) -> FKResult:
    """Joint-space continuation from theta_ref (spec 4.4 fallback ii).

    Solves at theta_ref + k/n_steps (theta - theta_ref), k = 1..n_steps, each seeded with the
    previous alpha, starting from the closed-form reference alpha. ``converged`` of the result
    also requires every intermediate step to have been validated.
    """
    _check_design(design)
    theta = _check_theta(theta)
    dt = theta.dtype
    if not isinstance(n_steps, int) or n_steps < 1:
        raise ValueError(f"n_steps must be a positive int, got {n_steps!r}")
    th_ref = reference_theta(dt) if theta_ref is None else _check_theta(theta_ref).astype(dt)
    _, _, alpha_ref = reference_pose(design, dt)
    if theta_ref is not None:
        alpha_ref = cold_start_alpha(design, th_ref)

    def step(carry, frac):
        al, ok = carry
        th_k = th_ref + frac * (theta - th_ref)
        r = fk_solve(design, th_k, al, mode="any", max_iter=max_iter, tol=tol, theta_tol=theta_tol)
        al_next = jnp.where(r.validated, jax.lax.stop_gradient(r.alpha), al)
        return (al_next, ok & r.validated), None

    fracs = jnp.arange(1, n_steps, dtype=dt) / n_steps
    (al, ok), _ = jax.lax.scan(step, (alpha_ref, jnp.asarray(True)), fracs)
    r = fk_solve(design, theta, al, mode=mode, max_iter=max_iter, tol=tol, theta_tol=theta_tol)
    return r._replace(converged=r.converged & ok)


def fk_multistart(
    design: Design,
    theta,
    n_grid: int = 5,
    span=np.pi / 3,
    p_ref=None,
    *,
    mode="any",
    max_iter: int = 50,
    tol=None,
    theta_tol=None,
) -> FKResult:
    """Multi-start FK over an alpha grid (spec 4.4 fallback i).

    Seeds alpha on an n_grid^3 grid of +-span around the reference alpha and keeps the validated
    solution whose p is closest to ``p_ref`` (default: the reference pose).
    """
    _check_design(design)
    theta = _check_theta(theta)
    dt = theta.dtype
    if not isinstance(n_grid, int) or n_grid < 1:
        raise ValueError(f"n_grid must be a positive int, got {n_grid!r}")
    pr, _, alpha_ref = reference_pose(design, dt)
    p_ref = pr if p_ref is None else jnp.asarray(p_ref, dt)
    g = jnp.linspace(-span, span, n_grid, dtype=dt) if n_grid > 1 else jnp.zeros(1, dt)
    G = jnp.stack(jnp.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3) + alpha_ref
    rs = jax.vmap(
        lambda a: fk_solve(
            design, theta, a, mode=mode, max_iter=max_iter, tol=tol, theta_tol=theta_tol
        )
    )(G)
    dist = jnp.where(rs.converged, jnp.sum((rs.p - p_ref) ** 2, axis=-1), jnp.inf)
    k = jnp.argmin(dist)
    return jax.tree_util.tree_map(lambda x: x[k], rs)
