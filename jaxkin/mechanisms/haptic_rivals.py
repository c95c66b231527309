"""The rival 6-DOF haptic devices of the comparison: the UCI hand controller and the KAIST master.

Leg model of spec ``pantograph_haptic.md`` section 11.2 (assumptions marked [choice] there): each
leg is a planar linkage in a plane that swings about a passive, horizontal, tangential hinge at
the base (axis y_i through M_i = R0 n_i, tilt beta_i), with the two motors in that plane, and a
ball joint at the linkage tip E_i = p + R1 R Rz(eps_i) e_x on the handle (no bar).

- UCI (Long and Collins 1992): a kite pantograph, both motors at M_i (motor spacing B = 0).
- KAIST (Jin, Woo and Kwon 1999): a five-bar, motor axes at M_i +- (B/2) y_i, elbows outwards.

The five-bar formula with B = 0 is exactly the kite's (theta_R = theta_m - theta_p, theta_L =
theta_m + theta_p), so one model with the leaf ``B`` covers both devices.

Conventions as in :mod:`jaxkin.mechanisms.pantograph_haptic`: theta_dot = J (v_P; omega) in {b},
theta ordered (th_R1, th_L1, th_R2, th_L2, th_R3, th_L3) (motor at +B/2 first).

References:
    G. L. Long, C. L. Collins, A pantograph linkage parallel platform master hand controller for
    force-reflection, ICRA 1992.
    B.-D. Jin, K.-Y. Woo, D.-S. Kwon, 6-DOF force-reflecting master controller using a five-bar
    parallel mechanism (1999).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin import spatial
from jaxkin.mechanisms.pantograph_haptic import (
    check_length,
    check_pose,
    leg_angles_as_arrays,
    unit_vector,
)
from jaxkin.numerics import real_array, safe_sqrt, svdvals

__all__ = [
    "Design",
    "RivalIK",
    "VARIANTS",
    "ik",
    "ik_full",
    "jacobian",
    "jacobian_ik",
    "feasibility",
    "feasible",
    "reference_pose",
]

_TINY = 1e-30  # radicand floor of the safe square roots (as in pantograph_haptic)

VARIANTS = ("uci", "kaist")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Design:
    """Geometry of a rival device (SI units; all fields are leaves).

    Attributes:
        L1: proximal links, m. L2: distal links, m.
        B: distance between the two motor axes of a leg, m (0: UCI kite; 60 mm: KAIST five-bar).
        R0: base hinge radius, m. R1: handle ball-joint radius, m.
        delta: (3,) leg placement angles, rad. eps: (3,) handle placement angles, rad.
    """

    L1: jax.Array | float = 0.19
    L2: jax.Array | float = 0.19
    B: jax.Array | float = 0.0
    R0: jax.Array | float = 0.128
    R1: jax.Array | float = 0.128
    delta: jax.Array | tuple = (0.0, 2.0 * np.pi / 3.0, 4.0 * np.pi / 3.0)
    eps: jax.Array | tuple = (0.0, 2.0 * np.pi / 3.0, 4.0 * np.pi / 3.0)

    def __post_init__(self):
        for name in ("L1", "L2", "R0", "R1"):
            check_length(name, getattr(self, name), positive=True)
        check_length("B", self.B, positive=False)
        leg_angles_as_arrays(self)

    @classmethod
    def paper(cls, variant: str = "uci") -> Design:
        """The comparison dimensions of spec 11.1: "uci" L1 = L2 = 190 mm; "kaist" also B = 60 mm."""
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
        return cls(B=0.0) if variant == "uci" else cls(B=0.06)


def _check_design(design):
    """ValueError naming ``design`` unless it is a haptic_rivals.Design."""
    if not isinstance(design, Design):
        raise ValueError(f"design must be a haptic_rivals.Design, got {type(design).__name__}")


class RivalIK(NamedTuple):
    theta: jax.Array  # (6,) rad
    valid: jax.Array  # () bool
    beta: jax.Array  # (3,) hinge angles, rad
    ball_angle: jax.Array  # (3,) angle between the handle normal and the leg axis, rad
    E: jax.Array  # (3, 3) ball centres, m
    D: jax.Array  # (3, 2) motor-to-tip distances, m
    motors: jax.Array  # (3, 2, 3) motor points
    elbows: jax.Array  # (3, 2, 3)
    m: jax.Array  # (3, 3) motor-axis directions
    zd: jax.Array  # (3,) tip height above the hinge, m


def ik_full(design: Design, p, R) -> RivalIK:
    """Closed-form IK of a rival leg set (spec 11.2), all intermediates."""
    _check_design(design)
    p, R = check_pose(p, R)
    dt = p.dtype
    L1, L2, Bm, R0, R1 = (
        jnp.asarray(x, dt) for x in (design.L1, design.L2, design.B, design.R0, design.R1)
    )
    dl = jnp.asarray(design.delta, dt)
    n = jnp.stack([jnp.cos(dl), jnp.sin(dl), jnp.zeros_like(dl)], axis=-1)
    y = jnp.stack([-jnp.sin(dl), jnp.cos(dl), jnp.zeros_like(dl)], axis=-1)
    z3 = jnp.array([0.0, 0.0, 1.0], dt)
    e = jnp.asarray(design.eps, dt)
    a = jnp.stack([jnp.cos(e), jnp.sin(e), jnp.zeros_like(e)], axis=-1) @ R.T
    E = p + R1 * a
    M = R0 * n
    d = E - M
    yy = jnp.sum(d * y, axis=-1)
    r = jnp.sum(d * n, axis=-1)
    zd = d[:, 2]
    beta = jnp.arctan2(r, zd)
    w = safe_sqrt(r * r + zd * zd, _TINY)
    up = jnp.cos(beta)[:, None] * z3 + jnp.sin(beta)[:, None] * n
    m = jnp.cos(beta)[:, None] * n - jnp.sin(beta)[:, None] * z3
    half = 0.5 * Bm
    offs = jnp.stack([half, -half])  # motor R at +B/2, motor L at -B/2
    yrel = yy[:, None] - offs[None, :]  # (3, 2)
    D2 = yrel * yrel + w[:, None] ** 2
    D = safe_sqrt(D2, _TINY)
    Ds = jnp.where(D > 1e-15, D, 1.0)
    cphi = (D2 + L1 * L1 - L2 * L2) / (2.0 * Ds * L1)
    phi = jnp.arctan2(safe_sqrt(1.0 - cphi * cphi, _TINY), cphi)
    sgn = jnp.array([-1.0, 1.0], dt)  # elbows outwards: R minus, L plus
    theta2 = jnp.arctan2(w[:, None], yrel) + sgn * phi
    motors = M[:, None, :] + offs[None, :, None] * y[:, None, :]
    elbows = motors + L1 * (
        jnp.cos(theta2)[..., None] * y[:, None, :] + jnp.sin(theta2)[..., None] * up[:, None, :]
    )
    reach = (D > jnp.abs(L1 - L2)) & (D < L1 + L2) & (jnp.abs(cphi) < 1.0)
    bvec = R[:, 2]
    leg = unit_vector(d)
    ball = jnp.arctan2(spatial.safe_norm(jnp.cross(leg, bvec), axis=-1), leg @ bvec)
    valid = jnp.all(reach) & jnp.all(w > 1e-12)
    return RivalIK(theta2.reshape(6), valid, beta, ball, E, D, motors, elbows, m, zd)


def ik(design: Design, p, R):
    """Closed-form IK: (theta (6,) rad, valid () bool)."""
    _check_design(design)
    s = ik_full(design, p, R)
    return s.theta, s.valid


def jacobian(design: Design, p, R):
    """Rival Jacobian by reciprocal lines along the distal links (spec 11.2): theta_dot = J (v_P; omega).

    Row = [t^T, ((E_i - P) x t)^T] / W, t = (E_i - elbow)/L2, W = m_i.((E_i - motor) x t).
    """
    _check_design(design)
    p, R = check_pose(p, R)
    s = ik_full(design, p, R)
    L2 = jnp.asarray(design.L2, p.dtype)
    t = (s.E[:, None, :] - s.elbows) / L2
    W = jnp.einsum("ik,ijk->ij", s.m, jnp.cross(s.E[:, None, :] - s.motors, t))
    mom = jnp.cross((s.E - p)[:, None, :], t)
    rows = jnp.concatenate([t, mom], axis=-1)
    Ws = jnp.where(jnp.abs(W) > 1e-300, W, 1e-300)
    return (rows / Ws[..., None]).reshape(6, 6)


def jacobian_ik(design: Design, p, R):
    """Rival Jacobian by forward-mode differentiation of the IK (check of :func:`jacobian`).

    Returns:
        (J (6, 6), valid () bool), like :func:`ik`: J = d theta / d (v_P; omega) where the IK has
        a solution (``valid``); where it has none (an unreachable pose, whose IK derivative is
        NaN) J is zeros and ``valid`` False. The IK is then differentiated at the
        :func:`reference_pose` instead (double ``where``), so no NaN reaches J or its gradient.
    """
    _check_design(design)
    p, R = check_pose(p, R)
    valid = ik_full(design, p, R).valid
    p0, R0 = reference_pose(design, p.dtype)
    p_s, R_s = jnp.where(valid, p, p0), jnp.where(valid, R, R0)

    def th(xi):
        return ik_full(design, p_s + xi[:3], spatial.exp_so3(xi[3:]) @ R_s).theta

    J = jax.jacfwd(th)(jnp.zeros(6, p.dtype))
    return jnp.where(valid, J, 0.0), valid


def feasibility(
    design: Design, p, R, *, m_L=1e-3, z_min=0.0, ball_limit=None, kappa_min=None
) -> dict:
    """Feasibility of a rival pose: reach with margin m_L (m), tip above the hinge by z_min (m),
    ball-joint deflection <= ball_limit (rad, None: off), 1/CN(J) >= kappa_min (None: off).

    Returns:
        dict ``reach``, ``above``, ``ball``, ``conditioning``, ``feasible`` (each () bool).
    """
    _check_design(design)
    m_L, z_min = real_array(m_L, "m_L", ()), real_array(z_min, "z_min", ())
    if ball_limit is not None:
        ball_limit = real_array(ball_limit, "ball_limit", ())
    if kappa_min is not None:
        kappa_min = real_array(kappa_min, "kappa_min", ())
    s = ik_full(design, p, R)
    dt = s.E.dtype
    L1, L2 = jnp.asarray(design.L1, dt), jnp.asarray(design.L2, dt)
    reach = jnp.all((s.D > jnp.abs(L1 - L2) + m_L) & (s.D < L1 + L2 - m_L)) & s.valid
    above = jnp.all(s.zd > z_min)
    true = jnp.asarray(True)
    ball = true if ball_limit is None else jnp.all(s.ball_angle <= ball_limit)
    cond = true
    if kappa_min is not None:
        sv = svdvals(jacobian(design, p, R))
        cond = sv[-1] >= kappa_min * sv[0]
    return {
        "reach": reach,
        "above": above,
        "ball": ball,
        "conditioning": cond,
        "feasible": reach & above & ball & cond,
    }


def feasible(design: Design, p, R, **kw):
    """() bool: the rival pose is feasible (keywords as :func:`feasibility`)."""
    _check_design(design)
    return feasibility(design, p, R, **kw)["feasible"]


def reference_pose(design: Design, dtype=float):
    """Handle pose with every proximal link at 45 deg from the in-plane vertical (spec 11.2).

    theta_R = 45 deg, theta_L = 135 deg, beta = 0: the tip is at in-plane height
    L1 sin 45 + sqrt(L2^2 - (B/2 + L1 cos 45)^2) above M_i, with R = I and p on the axis.
    """
    _check_design(design)
    L1, L2, Bm = (jnp.asarray(x, dtype) for x in (design.L1, design.L2, design.B))
    c = jnp.cos(jnp.asarray(np.pi / 4, dtype))
    z = L1 * c + safe_sqrt(L2 * L2 - (0.5 * Bm + L1 * c) ** 2, _TINY)
    return jnp.stack([0.0 * z, 0.0 * z, z]), jnp.eye(3, dtype=dtype)
