"""The four-phase landing of the planar body: flight, toe contact, cushioning, recovery.

One jit-compilable, vmappable (over postures or designs) and differentiable function,
:func:`simulate`, following landing_body spec sections 2-6:

1. flight from rest with the toe ``drop_height`` above the ground, the posture held (actuated
   accelerations zero, the passive ones from ``jk.mass_matrix`` / ``jk.rnea``);
2. toe impact (:func:`impact.contact_impulse`, joint condition ``locked``), then the toe pivot
   chain: task (top point, foot angle), the foot rolling down at its post-impact rate
   (``T2 = beta0 / |beta0'+|``) and the top point at its post-impact velocity, one redundant DOF;
3. heel impact (flat-foot contact) from the state at the end of phase 2, then the ankle chain:
   the top point follows a quintic from its post-impact position and velocity down by
   ``depth`` in ``T3 = 2 depth / |v0z|``;
4. recovery: a rest-to-rest quintic back up by ``depth`` in ``rise_time``.

The redundant DOF is resolved in the null space (:func:`zmp.nullspace.resolve`) with
``zmp_mode`` "com_servo" (default: a critically damped servo of the horizontal COM to the most
stable point), "exact" (the ZMP pinned to the MSP, the source's method; unstable zero dynamics,
kept for comparison) or "weighted" (least squares of both). J, H, J_m and J_c come from automatic
differentiation of the chain's forward kinematics (``jk.forward_kinematics``); joint torques and
the ground reaction from ``jk.joint_wrenches`` of the fixed chain.

**Deviation from the spec's "fixed dt = 1 ms":** each phase is integrated with a fixed *number*
of steps (``steps``, defaults giving about 1 ms for the named postures) and
``dt_k = T_k / n_k``. Phase durations depend on the posture (through the impulses); with a fixed
step count every posture has the same array shapes (vmap) and the landing is a smooth function of
the posture (``jax.grad`` sees the phase durations instead of a discontinuous step count). The
integrator is the second-order Taylor step ``q += qd dt + qdd dt^2 / 2; qd += qdd dt`` (exact for
the constant accelerations of the flight and of the foot roll).

**Task tracking (deviation):** the task inverse is damped (``task_damping`` = 0.05 by default;
with the exact J^+ the straight posture's nearly stretched knee makes phase 2 diverge) and the
planned top-point path gets a task-space PD correction (``task_kp``, ``task_kd`` = 100 1/s^2,
20 1/s) so that the damped solution does not drift; set them to 0 for the spec's open-loop form.
Phase 4 starts from the *planned* end of phase 3 (at rest), so phases 3 and 4 share one scan.

**The toe pivot:** phase 2 is the fixed-toe chain of the source. A frictionless (or sliding) toe
impact leaves the toe a tangential velocity; the pivot chain drops it (reported as
``toe_slip_speed``). The foot angle is a planned coordinate, so the pivot carries a moment
(reported as ``pivot_moment``; a real pivot carries none).

**Impulse history [choice]:** in phase 2 the flat-foot (heel) impulse that a heel strike at that
instant would produce; in phase 3 (foot already stopped) the normal impulse that would stop the
body at that instant with the joints locked (minus its vertical momentum); NaN elsewhere.

References:
    B. R. So, B.-J. Yi, W. Kim, "Landing motion analysis of human-body model considering impact
    and ZMP condition", 2005, sections II-IV.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

import impact
import jaxkin as jk
from jaxkin.mechanisms import landing_body as lb
from zmp.nullspace import resolve, small_solve, zmp_constraint
from zmp.zmp import stability_index, zmp_from_planar_wrench

__all__ = [
    "LandingResult",
    "ImpactReport",
    "simulate",
    "metrics",
    "objective",
    "squat",
    "SquatResult",
    "ZMP_MODES",
    "DEFAULT_STEPS",
    "DEFAULT_TORQUE_LIMITS",
    "quintic",
    "locked_mask",
    "toe_impact",
]

ZMP_MODES = ("com_servo", "exact", "weighted")
TOE_CONTACTS = ("frictionless", "sticking")
# steps per phase (flight, toe contact, cushioning, recovery): ~1 ms for the named postures
DEFAULT_STEPS = (450, 50, 200, 800)
# [choice] torque limits (hip, knee, ankle), N m, both legs lumped (about twice one leg's maximum
# isometric strength) for the optimisation's penalty
DEFAULT_TORQUE_LIMITS = (500.0, 500.0, 400.0)
_V_FLOOR = 0.05  # m/s, floor of |v0z| in T3 = 2 d / |v0z|
_RATE_FLOOR = 0.5  # rad/s, floor of the foot's rolling rate in T2 = beta0 / rate


class ImpactReport(NamedTuple):
    """One impact: external impulse, joint impulses, S and the velocity jump.

    Attributes:
        impulse: (2,) toe (P_x, P_z) or (3,) heel (P_x, P_z, M_ccw), N s (N m s).
        normal_impulse: () N s, P_z.
        joint: (3, 3) planar impulse (F_x, F_z, M_ccw) through hip, knee, ankle, transmitted from
            the ground side to the body side (the spec's P_j), N s and N m s.
        joint_magnitude: (3,) |(F_x, F_z)| of each joint impulse, N s.
        S: (3, 3, k) d joint / d impulse.
        effective_mass: () kg along the normal.
        qd_minus, qd_plus: (6,) floating-base velocities before and after.
    """

    impulse: jax.Array
    normal_impulse: jax.Array
    joint: jax.Array
    joint_magnitude: jax.Array
    S: jax.Array
    effective_mass: jax.Array
    qd_minus: jax.Array
    qd_plus: jax.Array


class LandingResult(NamedTuple):
    """Time histories of a landing (N = sum(steps) samples) and its impacts.

    Attributes:
        t: (N,) s. phase: (N,) int 1..4.
        q, qd, qdd: (N, 6) floating-base coordinates and their rates (after each step's
            acceleration is evaluated: q[i] is the state at t[i], qdd[i] the acceleration used).
        tau: (N, 3) hip, knee, ankle torques (N m; CCW generalized forces of theta1..3).
        grf: (N, 2) ground reaction force (F_x, F_z), N (NaN in flight). cop: (N,) its centre
            of pressure x, m.
        x_zmp, phi_x: (N,) ZMP (m) and stability index (NaN in flight).
        x_msp, x_bsr: (N,) the support region's centre and half-length (m).
        pivot_moment: (N,) moment the toe pivot carries in phase 2 (N m; 0 elsewhere).
        impulse_history: (N,) N s (see the module docstring; NaN in phases 1 and 4).
        toe, heel: :class:`ImpactReport`.
        durations: (4,) s. toe_slip_speed: () m/s, dropped by the pivot chain.
        task_error: () m, the largest top-point tracking error in phases 3-4.
    """

    t: jax.Array
    phase: jax.Array
    q: jax.Array
    qd: jax.Array
    qdd: jax.Array
    tau: jax.Array
    grf: jax.Array
    cop: jax.Array
    x_zmp: jax.Array
    phi_x: jax.Array
    x_msp: jax.Array
    x_bsr: jax.Array
    pivot_moment: jax.Array
    impulse_history: jax.Array
    toe: ImpactReport
    heel: ImpactReport
    durations: jax.Array
    toe_slip_speed: jax.Array
    task_error: jax.Array


class SquatResult(NamedTuple):
    """Histories of :func:`squat`: t, phi, phid, phidd (N, 3), top (N, 2), x_com, x_zmp, phi_x (N,)."""

    t: jax.Array
    phi: jax.Array
    phid: jax.Array
    phidd: jax.Array
    top: jax.Array
    x_com: jax.Array
    x_zmp: jax.Array
    phi_x: jax.Array


# --------------------------------------------------------------------------- helpers


def quintic(p0, v0, p1, T, t):
    """Quintic from (p0, v0, a = 0) to (p1, v = 0, a = 0) over T: (p, v, a) at t (per coordinate)."""
    tau = jnp.clip(t / T, 0.0, 1.0)
    D = p1 - p0 - v0 * T
    V = -v0 * T
    c3, c4, c5 = 10 * D - 4 * V, -15 * D + 7 * V, 6 * D - 3 * V
    p = p0 + v0 * T * tau + c3 * tau**3 + c4 * tau**4 + c5 * tau**5
    v = v0 + (3 * c3 * tau**2 + 4 * c4 * tau**3 + 5 * c5 * tau**4) / T
    a = (6 * c3 * tau + 12 * c4 * tau**2 + 20 * c5 * tau**3) / T**2
    return p, v, a


def _cubic(p0, v0, p1, v1, T, t):
    """Cubic Hermite from (p0, v0) to (p1, v1) over T: (p, v, a) at t."""
    a2 = (3 * (p1 - p0) - (2 * v0 + v1) * T) / T**2
    a3 = (2 * (p0 - p1) + (v0 + v1) * T) / T**3
    return p0 + v0 * t + a2 * t**2 + a3 * t**3, v0 + 2 * a2 * t + 3 * a3 * t**2, 2 * a2 + 6 * a3 * t


def locked_mask(locked):
    """The joint condition as a (6,) boolean mask over q (passive coordinates never locked).

    Args:
        locked: None/False (all free), True (hip, knee, ankle locked), a (3,) mask over (hip,
            knee, ankle) or a (6,) mask over q.
    """
    if locked is None or locked is False:
        return None
    if locked is True:
        return jnp.asarray(lb.ACTUATED)
    m = jnp.asarray(locked)
    if m.shape == (3,):
        return jnp.concatenate([jnp.zeros(3, bool), m.astype(bool)])
    if m.shape == (6,):
        return m.astype(bool) & jnp.asarray(lb.ACTUATED)
    raise ValueError(
        f"locked must be None, a bool, a (3,) mask over (hip, knee, ankle) or a (6,) mask over q, "
        f"got shape {m.shape}"
    )


def _check_options(zmp_mode, toe_contact, steps, drop_height, depth, rise_time):
    if zmp_mode not in ZMP_MODES:
        raise ValueError(f"zmp_mode must be one of {ZMP_MODES}, got {zmp_mode!r}")
    if toe_contact not in TOE_CONTACTS:
        raise ValueError(f"toe_contact must be one of {TOE_CONTACTS}, got {toe_contact!r}")
    steps = tuple(steps)
    if len(steps) != 4 or any((not isinstance(s, int | np.integer)) or s < 1 for s in steps):
        raise ValueError(
            f"steps must be 4 positive integers (flight, toe, cushion, recovery), got {steps}"
        )
    for name, v in (("drop_height", drop_height), ("depth", depth), ("rise_time", rise_time)):
        try:
            fv = float(v)
        except (
            TypeError,
            jax.errors.ConcretizationTypeError,
            jax.errors.TracerArrayConversionError,
        ):
            continue
        if not fv > 0:
            raise ValueError(f"{name} must be > 0, got {fv}")
    return steps


class _Chain(NamedTuple):
    """A fixed-base planar chain: the jk.Model (for inverse dynamics) and its planar data.

    Links in chain order from the ground; ``length``, ``frac`` (COM from the chain's proximal
    end), ``mass``, ``inertia`` (K,); ``root`` (2,) the root joint's (x, z).
    """

    model: jk.Model
    root: jax.Array
    length: jax.Array
    frac: jax.Array
    mass: jax.Array
    inertia: jax.Array


def _make_chain(design, kind, root):
    root = jnp.asarray(root, dtype=design.length.dtype)
    if kind == "toe":
        model, order = lb.toe_chain(design, root), (3, 2, 1, 0)
    else:
        model, order = lb.ankle_chain(design, root), (2, 1, 0)
    idx = jnp.array(order)
    return _Chain(
        model,
        root,
        design.length[idx],
        1.0 - design.com_fraction[idx],
        design.mass[idx],
        design.inertia[idx],
    )


def _positions(chain: _Chain, phi):
    """(2 + 2K,): top point (x, z), then link COM x (K) and z (K) of the chain's bodies.

    The planar forward kinematics of the chain (the same as ``jk.forward_kinematics`` of
    ``chain.model``, checked in the tests), written in closed form so that its derivatives
    (J and Jdot phid by forward-mode autodiff) stay small inside the time loop.
    """
    psi = jnp.cumsum(phi)
    ex, ez = jnp.cos(psi), jnp.sin(psi)
    lx, lz = chain.length * ex, chain.length * ez
    jx = chain.root[0] + jnp.cumsum(lx) - lx  # proximal joint of each link
    jz = chain.root[1] + jnp.cumsum(lz) - lz
    comx = jx + chain.frac * lx
    comz = jz + chain.frac * lz
    top = jnp.stack([jx[-1] + lx[-1], jz[-1] + lz[-1]])
    return jnp.concatenate([top, comx, comz])


def _kinematics(chain: _Chain, phi, phid):
    """pos, J = d pos / d phi, h = Jdot phid (all by forward-mode autodiff)."""
    f = lambda x: _positions(chain, x)
    J, pos = jax.jacfwd(lambda x: (f(x), f(x)), has_aux=True)(phi)
    h = jax.jvp(lambda x: jax.jvp(f, (x,), (phid,))[1], (phi,), (phid,))[1]
    return pos, J, h


def _chain_to_q(chain: _Chain, phi, psi_ft=None):
    """Floating-base q (6,) of a toe chain (psi_ft None) or an ankle chain (foot angle psi_ft)."""
    top = _positions(chain, phi)[0:2]
    phi0 = jnp.sum(phi) - jnp.pi
    if psi_ft is None:  # toe chain: phi = (psi_ft + pi, -theta3, -theta2, -theta1)
        return jnp.stack([top[0], top[1], phi0, -phi[3], -phi[2], -phi[1]])
    # ankle chain: phi = (psi_ca + pi, -theta2, -theta1)
    return jnp.stack([top[0], top[1], phi0, -phi[2], -phi[1], psi_ft - (phi[0] - jnp.pi)])


def _floating_state(chain, phi, phid, phidd, psi_ft=None):
    """(q, qd, qdd) of the floating-base model from a chain state (the chain's root fixed)."""
    f = lambda x: _chain_to_q(chain, x, psi_ft)
    q, qd = jax.jvp(f, (phi,), (phid,))
    qdd = jax.jvp(lambda x: jax.jvp(f, (x,), (phid,))[1], (phi,), (phid,))[1]
    return q, qd, qdd + jax.jvp(f, (phi,), (phidd,))[1]


def _step_dynamics(
    chain,
    phi,
    phid,
    task_J,
    task_h,
    task_udd,
    x_msp,
    g,
    static,
    zmp_mode,
    omega,
    damping,
    task_damping,
    w_zmp,
    w_com,
    pos,
    J,
    h,
):
    """One resolution step: phidd, ZMP, torques and ground reaction of a fixed chain.

    ``static`` = (m_s, x_s, z_s) a static body (the flat foot) or None.
    """
    K = chain.mass.shape[0]
    m, I = chain.mass, chain.inertia
    comx, comz = pos[2 : 2 + K], pos[2 + K :]
    Jx, Jz = J[2 : 2 + K], J[2 + K :]
    hx, hz = h[2 : 2 + K], h[2 + K :]
    n = phi.shape[0]
    Jpsi = jnp.tril(jnp.ones((K, n), phi.dtype))  # psi_k = sum_{j<=k} phi_j
    m_tot = jnp.sum(m)
    mx = jnp.sum(m * comx)
    if static is not None:
        m_s, x_s, _ = static
        m_tot = m_tot + m_s
        mx = mx + m_s * x_s
    x_c = mx / m_tot
    J_c = (m @ Jx) / m_tot
    h_c = (m @ hx) / m_tot
    xd_c = J_c @ phid
    xdd_des = -(omega**2) * (x_c - x_msp) - 2.0 * omega * xd_c  # critically damped COM servo
    J_m, b = zmp_constraint(m, I, comx, comz, Jx, Jz, hx, hz, Jpsi, x_msp, g)
    if static is not None:
        b = b + m_s * g * (x_s - x_msp)
    if zmp_mode == "com_servo":
        A, y = J_c[None], (xdd_des - h_c)[None]
    elif zmp_mode == "exact":
        A, y = J_m[None], (-b)[None]
    else:
        sz, sc = jnp.sqrt(w_zmp), jnp.sqrt(w_com)
        A = jnp.stack([sz * J_m, sc * J_c])
        y = jnp.stack([-sz * b, sc * (xdd_des - h_c)])
    phidd, _, _ = resolve(task_J, task_h, task_udd, A, y, damping, task_damping)
    # ZMP of the resulting motion, source eq. (19)
    xdd = Jx @ phidd + hx
    zdd = Jz @ phidd + hz
    psidd = Jpsi @ phidd
    num = jnp.sum(m * (zdd + g) * comx) - jnp.sum(m * xdd * comz) + jnp.sum(I * psidd)
    den = jnp.sum(m * (zdd + g))
    if static is not None:
        num = num + m_s * g * x_s
        den = den + m_s * g
    x_zmp = num / den
    # inverse dynamics of the fixed chain (one RNEA): joint torques and the root's wrench
    Wj = jk.joint_wrenches(chain.model, phi, phid, phidd)
    tau_chain = -Wj[:, 1]  # axis (0, -1, 0): tau = s . n
    F = jnp.stack([Wj[0, 3], Wj[0, 5]])
    M_root = -Wj[0, 1]  # CCW, about the root joint
    return dict(
        phidd=phidd,
        x_zmp=x_zmp,
        tau_chain=tau_chain,
        F_root=F,
        M_root=M_root,
        x_c=x_c,
        com_z=comz,
        Jz=Jz,
    )


def _impact_report(design, model6, q, qd_minus, contact, locked, restitution, mu, with_S=True):
    """Toe ('frictionless'|'sticking') or heel ('flat') impact on the floating-base model."""
    M = jk.mass_matrix(model6, q)
    if contact == "flat":
        Jc = lb.foot_jacobian(design, q, "heel")
    else:
        Jc = lb.toe_jacobian(design, q)
    res = impact.contact_impulse(M, Jc, qd_minus, (0.0, 1.0), restitution, contact, locked, mu)
    P = res.impulse
    z = jnp.zeros_like(P[0])
    if contact == "flat":
        Pw = jnp.stack([z, -P[2], z, P[0], z, P[1]])  # [moment about the heel; force]
        pt = (0.0, 0.0, 0.0)
        cols = jnp.array([3, 5, 1])  # (P_x, P_z, M_ccw) <- (f_x, f_z, -n_y) of Pw
        sign = jnp.array([1.0, 1.0, -1.0])
    else:
        Pw = jnp.stack([P[0], z, P[1]])
        pt = jnp.stack([design.length[3], z, z])
        cols = jnp.array([0, 2])
        sign = jnp.array([1.0, 1.0])
    W, S = impact.joint_impulses(
        model6, q, res.dqd, 5, Pw, pt, locked=locked, mass_matrix=M, with_S=with_S
    )
    # joints hip, knee, ankle = bodies 3..5; ground side -> body side is minus parent -> child
    joint = -lb.planar_wrench(W[3:6])
    if with_S:
        S_pl = -jnp.stack([S[3:6, 3], S[3:6, 5], -S[3:6, 1]], axis=1)  # (3 joints, 3, len(Pw))
        S_pl = S_pl[:, :, cols] * sign
    else:
        S_pl = jnp.zeros((3, 3, P.shape[0]), q.dtype)
    mag = jnp.sqrt(jnp.sum(joint[:, :2] ** 2, axis=1) + jnp.finfo(q.dtype).tiny)
    rep = ImpactReport(
        impulse=P,
        normal_impulse=P[1],
        joint=joint,
        joint_magnitude=mag,
        S=S_pl,
        effective_mass=res.effective_mass,
        qd_minus=qd_minus,
        qd_plus=res.qd_plus,
    )
    return rep, res


# --------------------------------------------------------------------------- the landing


def _landing(
    design,
    angles,
    drop_height,
    locked,
    toe_contact,
    restitution,
    mu,
    zmp_mode,
    omega,
    damping,
    task_damping,
    task_kp,
    task_kd,
    depth,
    rise_time,
    toe_time,
    support_floor,
    steps,
    w_zmp,
    w_com,
    phi_threshold,
    torque_limits,
    record,
):
    steps = _check_options(zmp_mode, toe_contact, steps, drop_height, depth, rise_time)
    n1, n2, n3, n4 = steps
    q_touch = lb.posture(design, angles)
    dtype = q_touch.dtype
    design = design.astype(dtype)
    g = design.gravity
    L = design.length
    lock = locked_mask(locked)
    model6 = lb.build(design)
    tau_lim = jnp.asarray(torque_limits, dtype)
    nan = jnp.asarray(jnp.nan, dtype)
    kp = jnp.asarray(task_kp, dtype)
    kd = jnp.asarray(task_kd, dtype)

    # ---------------- phase 1: flight, posture held (actuated qdd = 0), from rest
    h0 = jnp.asarray(drop_height, dtype)
    q0 = q_touch + jnp.zeros(6, dtype).at[1].set(h0)
    T1 = jnp.sqrt(2.0 * h0 / g)
    dt1 = T1 / n1

    # generalized accelerations of the passive coordinates from one batched RNEA:
    # columns of M_vv = rnea(q, 0, e_j) - g(q), the bias rnea(q, qd, 0)
    E = jnp.concatenate([jnp.zeros((2, 6), dtype), jnp.eye(6, dtype=dtype)[:3]], axis=0)

    def flight(carry, i):
        q, qd = carry
        qds = jnp.concatenate([qd[None], jnp.zeros((4, 6), dtype)], axis=0)
        r = jax.vmap(lambda a, b: jk.rnea(model6, q, a, b))(qds, E)
        bias, Mcols = r[0], r[2:] - r[1]  # Mcols[j] = M[:, j], j passive
        qdd_v = small_solve(Mcols[:, :3].T, -bias[:3])
        qdd = jnp.concatenate([qdd_v, jnp.zeros(3, dtype)])
        out = None
        if record:
            tau = bias[3:] + qdd_v @ Mcols[:, 3:]  # = rnea(q, qd, qdd) on the actuated joints
            out = dict(t=i * dt1, q=q, qd=qd, qdd=qdd, tau=tau)
        return (q + qd * dt1 + 0.5 * qdd * dt1**2, qd + qdd * dt1), out

    (q1, qd1m), ys1 = jax.lax.scan(flight, (q0, jnp.zeros(6, dtype)), jnp.arange(n1, dtype=dtype))

    # ---------------- toe impact
    toe_rep, toe_res = _impact_report(
        design, model6, q1, qd1m, toe_contact, lock, restitution, mu, with_S=record
    )
    toe_xz = lb.toe_position(design, q1)
    toe_slip = toe_res.v_plus[0]

    # ---------------- phase 2: toe pivot chain, task (top point, foot angle)
    chain2 = _make_chain(design, "toe", toe_xz)
    phi2 = lb.q_to_toe_chain(q1)
    phid2 = jax.jvp(lb.q_to_toe_chain, (q1,), (toe_rep.qd_plus,))[1]
    beta0 = jnp.pi - phi2[0]
    betad0 = -phid2[0]
    if toe_time is None:
        rate = jnp.maximum(-betad0, _RATE_FLOOR)
        T2 = beta0 / rate
        betad1 = -rate
    else:
        T2 = jnp.asarray(toe_time, dtype)
        betad1 = betad0
    dt2 = T2 / n2
    e_foot = jnp.zeros(4, dtype).at[0].set(1.0)
    u2_0 = _positions(chain2, phi2)[0:2]
    ud2_0 = jax.jvp(lambda x: _positions(chain2, x)[0:2], (phi2,), (phid2,))[1]

    def toe_step(carry, i):
        phi, phid, acc = carry
        t = i * dt2
        pos, J, h = _kinematics(chain2, phi, phid)
        _, _, bdd = _cubic(beta0, betad0, 0.0, betad1, T2, t)
        task_J = jnp.concatenate([J[0:2], e_foot[None]], axis=0)
        task_h = jnp.concatenate([h[0:2], jnp.zeros(1, dtype)])
        # top point at its post-impact velocity (task feedback on that line); phi1 = pi - beta
        u_d = u2_0 + ud2_0 * t
        u_fb = kp * (u_d - pos[0:2]) + kd * (ud2_0 - J[0:2] @ phid)
        udd = jnp.concatenate([u_fb, -bdd[None]])
        beta = jnp.pi - phi[0]
        s = jnp.maximum(L[3] * (1.0 - beta / beta0), support_floor)
        x_msp = toe_xz[0] - 0.5 * s
        x_bsr = 0.5 * s
        st = _step_dynamics(
            chain2,
            phi,
            phid,
            task_J,
            task_h,
            udd,
            x_msp,
            g,
            None,
            zmp_mode,
            omega,
            damping,
            task_damping,
            w_zmp,
            w_com,
            pos,
            J,
            h,
        )
        phidd = st["phidd"]
        tc = st["tau_chain"]
        tau = jnp.stack([-tc[3], -tc[2], -tc[1]])
        pen_tau = jnp.sum(jax.nn.relu(jnp.abs(tau) / tau_lim - 1.0) ** 2) * dt2
        acc = dict(
            pen_tau=acc["pen_tau"] + pen_tau,
            peak_tau=jnp.maximum(acc["peak_tau"], jnp.abs(tau)),
        )
        out = None
        if record:
            q, qd, qdd = _floating_state(chain2, phi, phid, phidd)
            # the heel-strike impulse a flat-foot contact at this instant would produce
            M6 = jk.mass_matrix(model6, q)
            heel = impact.contact_impulse(
                M6, lb.foot_jacobian(design, q), qd, (0.0, 1.0), restitution, "flat", lock, mu
            )
            cop = zmp_from_planar_wrench(st["F_root"], st["M_root"], toe_xz)
            x_zmp = st["x_zmp"]
            out = dict(
                t=T1 + t,
                q=q,
                qd=qd,
                qdd=qdd,
                tau=tau,
                grf=st["F_root"],
                cop=cop,
                x_zmp=x_zmp,
                phi_x=stability_index(x_zmp, x_msp, x_bsr),
                x_msp=x_msp,
                x_bsr=x_bsr,
                pivot_moment=tc[0],
                impulse_history=heel.impulse[1],
            )
        new = (phi + phid * dt2 + 0.5 * phidd * dt2**2, phid + phidd * dt2, acc)
        return new, out

    acc0 = dict(pen_tau=jnp.zeros((), dtype), peak_tau=jnp.zeros(3, dtype))
    (phi2e, phid2e, acc2), ys2 = jax.lax.scan(
        toe_step, (phi2, phid2, acc0), jnp.arange(n2, dtype=dtype)
    )

    # ---------------- heel impact (flat foot)
    q2, qd2m = jax.jvp(lambda x: _chain_to_q(chain2, x), (phi2e,), (phid2e,))
    heel_rep, _ = _impact_report(
        design, model6, q2, qd2m, "flat", lock, restitution, mu, with_S=record
    )
    qd2p = heel_rep.qd_plus

    # ---------------- phases 3-4 (one scan): ankle chain, task = top point
    ankle_xz = lb.heel_position(design, q2)
    psi_ft = jnp.sum(q2[2:])
    chain3 = _make_chain(design, "ankle", ankle_xz)
    phi3 = lb.q_to_ankle_chain(q2)
    phid3 = jnp.stack([jnp.sum(qd2p[2:5]), -qd2p[4], -qd2p[3]])
    x_ft = ankle_xz[0] + design.com_fraction[3] * L[3] * jnp.cos(psi_ft)
    z_ft = ankle_xz[1] + design.com_fraction[3] * L[3] * jnp.sin(psi_ft)
    static = (design.mass[3], x_ft, z_ft)
    x_msp34 = ankle_xz[0] + 0.5 * L[3]
    x_bsr34 = 0.5 * L[3]
    u0 = _positions(chain3, phi3)[0:2]
    ud0 = jax.jvp(lambda x: _positions(chain3, x)[0:2], (phi3,), (phid3,))[1]
    T3 = 2.0 * depth / jnp.maximum(jnp.abs(ud0[1]), _V_FLOOR)
    u3_end = u0 + jnp.stack([0.5 * ud0[0] * T3, -jnp.asarray(depth, dtype)])
    u4_end = u3_end + jnp.stack([0.0 * T3, jnp.asarray(depth, dtype)])
    T4 = jnp.asarray(rise_time, dtype)
    dt3, dt4 = T3 / n3, T4 / n4
    zero2 = jnp.zeros(2, dtype)

    def ankle_step(carry, i):
        phi, phid, acc = carry
        in3 = i < n3
        dt = jnp.where(in3, dt3, dt4)
        t = jnp.where(in3, i * dt3, (i - n3) * dt4)
        pos, J, h = _kinematics(chain3, phi, phid)
        # phase 3: quintic from the post-impact state down by depth; phase 4: rest-to-rest up
        p0 = jnp.where(in3, u0, u3_end)
        v0 = jnp.where(in3, ud0, zero2)
        p1 = jnp.where(in3, u3_end, u4_end)
        ud, vd, ad = quintic(p0, v0, p1, jnp.where(in3, T3, T4), t)
        udd = ad + kp * (ud - pos[0:2]) + kd * (vd - J[0:2] @ phid)
        st = _step_dynamics(
            chain3,
            phi,
            phid,
            J[0:2],
            h[0:2],
            udd,
            x_msp34,
            g,
            static,
            zmp_mode,
            omega,
            damping,
            task_damping,
            w_zmp,
            w_com,
            pos,
            J,
            h,
        )
        phidd = st["phidd"]
        tc = st["tau_chain"]
        tau = jnp.stack([-tc[2], -tc[1], -tc[0]])
        x_zmp = st["x_zmp"]
        phix = stability_index(x_zmp, x_msp34, x_bsr34)
        acc = dict(
            pen_tau=acc["pen_tau"] + jnp.sum(jax.nn.relu(jnp.abs(tau) / tau_lim - 1.0) ** 2) * dt,
            peak_tau=jnp.maximum(acc["peak_tau"], jnp.abs(tau)),
            pen_phi=acc["pen_phi"] + jax.nn.relu(phi_threshold - phix) ** 2 * dt,
            min_phi=jnp.minimum(acc["min_phi"], phix),
            task_err=jnp.maximum(acc["task_err"], jnp.max(jnp.abs(pos[0:2] - ud))),
        )
        out = None
        if record:
            q, qd, qdd = _floating_state(chain3, phi, phid, phidd, psi_ft)
            Fz = st["F_root"][1] + design.mass[3] * g
            M_a = st["M_root"] + (x_ft - ankle_xz[0]) * design.mass[3] * g
            cop = zmp_from_planar_wrench(jnp.stack([st["F_root"][0], Fz]), M_a, ankle_xz)
            # phase 3: minus the vertical momentum of the moving links (the stop impulse)
            ih = jnp.where(in3, -jnp.sum(chain3.mass * (st["Jz"] @ phid)), nan)
            out = dict(
                t=jnp.where(in3, T1 + T2, T1 + T2 + T3) + t,
                q=q,
                qd=qd,
                qdd=qdd,
                tau=tau,
                grf=jnp.stack([st["F_root"][0], Fz]),
                cop=cop,
                x_zmp=x_zmp,
                phi_x=phix,
                x_msp=x_msp34,
                x_bsr=x_bsr34,
                pivot_moment=0.0 * t,
                impulse_history=ih,
            )
        new = (phi + phid * dt + 0.5 * phidd * dt**2, phid + phidd * dt, acc)
        return new, out

    acc3 = dict(
        pen_tau=acc2["pen_tau"],
        peak_tau=acc2["peak_tau"],
        pen_phi=jnp.zeros((), dtype),
        min_phi=jnp.asarray(jnp.inf, dtype),
        task_err=jnp.zeros((), dtype),
    )
    (_, _, acc4), ys3 = jax.lax.scan(
        ankle_step, (phi3, phid3, acc3), jnp.arange(n3 + n4, dtype=jnp.int32)
    )

    durations = jnp.stack([T1, T2, T3, T4])
    summary = dict(
        toe=toe_rep,
        heel=heel_rep,
        durations=durations,
        toe_slip_speed=jnp.abs(toe_slip),
        acc=acc4,
    )
    if not record:
        return summary

    def cat(key, fill1=None):
        if fill1 is None:
            first = ys1[key]
        else:
            first = jnp.broadcast_to(fill1, (n1,) + jnp.shape(ys2[key])[1:]).astype(dtype)
        return jnp.concatenate([first, ys2[key], ys3[key]], axis=0)

    phase = jnp.concatenate([jnp.full(n1, 1), jnp.full(n2, 2), jnp.full(n3, 3), jnp.full(n4, 4)])
    return LandingResult(
        t=cat("t"),
        phase=phase,
        q=cat("q"),
        qd=cat("qd"),
        qdd=cat("qdd"),
        tau=cat("tau"),
        grf=cat("grf", nan),
        cop=cat("cop", nan),
        x_zmp=cat("x_zmp", nan),
        phi_x=cat("phi_x", nan),
        x_msp=cat("x_msp", nan),
        x_bsr=cat("x_bsr", nan),
        pivot_moment=cat("pivot_moment", 0.0),
        impulse_history=cat("impulse_history", nan),
        toe=toe_rep,
        heel=heel_rep,
        durations=durations,
        toe_slip_speed=jnp.abs(toe_slip),
        task_error=acc4["task_err"],
    )


def toe_impact(
    design,
    posture,
    drop_height=1.0,
    locked=None,
    contact="frictionless",
    restitution=0.0,
    mu=0.8,
):
    """The toe impact at the end of a free fall from ``drop_height`` (closed form, no scan).

    The body falls from rest without rotating, so it touches down in ``posture`` with every
    point moving at (0, -sqrt(2 g h)).

    Returns:
        (:class:`ImpactReport`, :class:`impact.ImpactResult`).
    """
    if contact not in TOE_CONTACTS:
        raise ValueError(f"contact must be one of {TOE_CONTACTS}, got {contact!r}")
    q = lb.posture(design, posture)
    design = design.astype(q.dtype)
    v = jnp.sqrt(2.0 * design.gravity * jnp.asarray(drop_height, q.dtype))
    qd = jnp.zeros(6, q.dtype).at[1].set(-v)
    return _impact_report(
        design, lb.build(design), q, qd, contact, locked_mask(locked), restitution, mu
    )


def _kw(
    drop_height=1.0,
    locked=None,
    toe_contact="frictionless",
    restitution=0.0,
    mu=0.8,
    zmp_mode="com_servo",
    omega=4.0,
    damping=1e-3,
    task_damping=0.05,
    task_kp=100.0,
    task_kd=20.0,
    depth=0.35,
    rise_time=0.8,
    toe_time=None,
    support_floor=0.01,
    steps=DEFAULT_STEPS,
    w_zmp=1.0,
    w_com=1.0,
    phi_threshold=0.2,
    torque_limits=DEFAULT_TORQUE_LIMITS,
):
    return dict(locals())


def simulate(design, posture, drop_height=1.0, **options) -> LandingResult:
    """Four-phase landing of the planar body (jit-, vmap- and grad-compatible).

    Args:
        design: :class:`jaxkin.mechanisms.landing_body.Design`.
        posture: a posture name ("straight", "bent") or (4,) angles (trunk lean, hip flexion,
            knee flexion, foot pitch), rad.
        drop_height: toe height above the ground at release (m); the body falls from rest.
        **options: keyword options, defaults in brackets:
            locked [None]: joint condition during both impacts (None/False free, True locked, or
            a (3,) hip/knee/ankle or (6,) mask); toe_contact ["frictionless"] or "sticking";
            restitution [0]; mu [0.8]; zmp_mode ["com_servo"], "exact", "weighted"; omega [4]
            rad/s (COM servo); damping [1e-3] (null-space damped inverse); task_damping [0.05]
            (damped task inverse J^+: with the exact J^+ the straight posture's near-stretched
            knee makes phase 2 diverge); task_kp, task_kd [100, 20] (task-space feedback on
            the planned top-point path, 1/s^2 and 1/s); depth [0.35] m (phase-3 descent d3); rise_time [0.8] s (T4); toe_time
            [None] (T2 given, else beta0 / |beta0'+|); support_floor [0.01] m; steps
            [(450, 50, 200, 800)] per phase; w_zmp, w_com [1, 1] ("weighted" mode);
            phi_threshold [0.2], torque_limits [(500, 500, 400)] N m (used by
            :func:`objective`).
    Returns:
        :class:`LandingResult`.
    Raises:
        ValueError: unknown option or mode, a bad posture name or shape, non-positive heights.
    """
    kw = _options(drop_height, options)
    return _landing(design, posture, record=True, **kw)


def _options(drop_height, options):
    allowed = set(_kw())
    bad = set(options) - allowed
    if bad:
        raise ValueError(
            f"unknown option(s) {sorted(bad)}; allowed: {sorted(allowed - {'drop_height'})}"
        )
    return _kw(drop_height=drop_height, **options)


def metrics(design, posture, drop_height=1.0, **options):
    """Scalar landing measures without time histories (cheaper; differentiable).

    Returns:
        dict: toe_impulse, heel_impulse (normal, N s), max_joint_impulse (N s, over both
        impacts and the three joints), min_phi_34 (the smallest stability index in phases 3-4),
        penalty_phi (int relu(phi_threshold - Phi_x)^2 dt over phases 3-4, s), penalty_tau
        (int sum relu(|tau| / tau_max - 1)^2 dt over phases 2-4, s), peak_tau (3,) N m,
        durations (4,) s, task_error (m).
    """
    kw = _options(drop_height, options)
    s = _landing(design, posture, record=False, **kw)
    acc = s["acc"]
    return dict(
        toe_impulse=jnp.abs(s["toe"].normal_impulse),
        heel_impulse=jnp.abs(s["heel"].normal_impulse),
        max_joint_impulse=jnp.maximum(
            jnp.max(s["toe"].joint_magnitude), jnp.max(s["heel"].joint_magnitude)
        ),
        min_phi_34=acc["min_phi"],
        penalty_phi=acc["pen_phi"],
        penalty_tau=acc["pen_tau"],
        peak_tau=acc["peak_tau"],
        durations=s["durations"],
        task_error=acc["task_err"],
    )


def objective(
    design,
    angles,
    drop_height=1.0,
    weights=(1.0, 1.0, 1.0, 100.0, 100.0),
    **options,
):
    """Scalar landing objective (spec section 7.3), differentiable in the posture angles.

    ``J = w_toe |P_toe| + w_heel |P_heel| + w_int max_joint |P_j| + w_phi penalty_phi +
    w_tau penalty_tau`` (see :func:`metrics`; impulses in N s, penalties in s).

    Args:
        design: the body.
        angles: (4,) posture angles (trunk lean, hip, knee, foot pitch), rad.
        drop_height: m.
        weights: (w_toe, w_heel, w_int, w_phi, w_tau).
        **options: as :func:`simulate`.
    Returns:
        () the objective.
    """
    m = metrics(design, angles, drop_height, **options)
    w = jnp.asarray(weights, dtype=m["toe_impulse"].dtype)
    if w.shape != (5,):
        raise ValueError(
            f"weights must have 5 entries (toe, heel, internal, phi, tau), got {w.shape}"
        )
    return (
        w[0] * m["toe_impulse"]
        + w[1] * m["heel_impulse"]
        + w[2] * m["max_joint_impulse"]
        + w[3] * m["penalty_phi"]
        + w[4] * m["penalty_tau"]
    )


# --------------------------------------------------------------------------- the squat check


def squat(
    design,
    phi0,
    depth=0.2,
    down_time=0.5,
    up_time=0.8,
    steps=(500, 800),
    zmp_mode="com_servo",
    omega=4.0,
    damping=1e-3,
    task_damping=0.0,
    w_zmp=1.0,
    w_com=1.0,
    ankle=(0.0, 0.0),
) -> SquatResult:
    """Phases 3-4 alone from rest: a rest-to-rest squat of the top point by ``depth`` and back.

    Args:
        design: the body.
        phi0: (3,) initial ankle-chain coordinates (see ``landing_body.ankle_chain``), at rest.
        depth: m; down_time, up_time: s; steps: (n_down, n_up).
        zmp_mode, omega, damping, task_damping, w_zmp, w_com: as :func:`simulate`.
        ankle: (2,) the ankle's (x, z); the foot lies flat ahead of it.
    Returns:
        :class:`SquatResult`.
    """
    if zmp_mode not in ZMP_MODES:
        raise ValueError(f"zmp_mode must be one of {ZMP_MODES}, got {zmp_mode!r}")
    phi0 = jnp.asarray(phi0)
    if phi0.shape != (3,):
        raise ValueError(f"phi0 must have shape (3,), got {phi0.shape}")
    dtype = phi0.dtype
    design = design.astype(dtype)
    g, L = design.gravity, design.length
    ankle = jnp.asarray(ankle, dtype)
    chain = _make_chain(design, "ankle", ankle)
    x_ft = ankle[0] + design.com_fraction[3] * L[3]
    static = (design.mass[3], x_ft, ankle[1])
    x_msp, x_bsr = ankle[0] + 0.5 * L[3], 0.5 * L[3]

    def run(phi, phid, p1, T, n, t_off):
        dt = T / n
        p0 = _positions(chain, phi)[0:2]
        v0 = jax.jvp(lambda x: _positions(chain, x)[0:2], (phi,), (phid,))[1]

        def step(carry, i):
            phi, phid = carry
            t = i * dt
            pos, J, h = _kinematics(chain, phi, phid)
            _, _, ad = quintic(p0, v0, p0 + p1, T, t)
            st = _step_dynamics(
                chain,
                phi,
                phid,
                J[0:2],
                h[0:2],
                ad,
                x_msp,
                g,
                static,
                zmp_mode,
                omega,
                damping,
                task_damping,
                w_zmp,
                w_com,
                pos,
                J,
                h,
            )
            phidd = st["phidd"]
            out = dict(
                t=t_off + t,
                phi=phi,
                phid=phid,
                phidd=phidd,
                top=pos[0:2],
                x_com=st["x_c"],
                x_zmp=st["x_zmp"],
                phi_x=stability_index(st["x_zmp"], x_msp, x_bsr),
            )
            return (phi + phid * dt + 0.5 * phidd * dt**2, phid + phidd * dt), out

        return jax.lax.scan(step, (phi, phid), jnp.arange(n, dtype=dtype))

    z = jnp.zeros((), dtype)
    (phi1, phid1), ys1 = run(
        phi0, jnp.zeros(3, dtype), jnp.stack([z, -depth + z]), down_time + z, steps[0], z
    )
    _, ys2 = run(phi1, phid1, jnp.stack([z, depth + z]), up_time + z, steps[1], down_time + z)
    cat = {k: jnp.concatenate([ys1[k], ys2[k]]) for k in ys1}
    return SquatResult(**cat)
