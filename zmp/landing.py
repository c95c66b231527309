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
4. recovery: a rest-to-rest quintic back up by ``depth`` in ``rise_time`` (1.2 s), the height
   capped at ``stand_fraction`` (0.95) of the body's reach above the ankle.

The redundant DOF is resolved in the null space (:func:`zmp.nullspace.resolve`) with
``zmp_mode`` "com_servo" (default: a critically damped servo of the horizontal COM to the most
stable point), "exact" (the ZMP pinned to the MSP, the source's method; unstable zero dynamics,
kept for comparison) or "weighted" (least squares of both). J, H, J_m and J_c come from
forward-mode automatic differentiation of the chain's closed-form planar kinematics
(``landing_body.chain_points``, a sum of link vectors; the tests check it against
``jk.forward_kinematics`` of the chain models), not from ``jk.forward_kinematics`` itself, which
would make the derivatives inside the time loop much larger; joint torques and the ground
reaction come from ``jk.joint_wrenches`` (RNEA) of the fixed chain.

**Structure:** each phase is one function (:func:`_flight`, :func:`_strike` for the toe and the
heel impacts, :func:`_toe_contact`, :func:`_cushioning` and :func:`_recovery` planning phases 3
and 4, :func:`_ankle_phases` integrating both); a :class:`_State` (time, floating-base q and qd,
the running measures) is handed from each to the next.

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
The top-point profiles are ``jaxkin.trajectory.quintic`` (with the start rate ``v0``).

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
from jaxkin import trajectory
from jaxkin.mechanisms import landing_body as lb
from jaxkin.numerics import concrete, real_array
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
    "locked_mask",
    "toe_impact",
]

ZMP_MODES = ("com_servo", "exact", "weighted")
TOE_CONTACTS = ("frictionless", "sticking")
FLIGHTS = ("closed_form", "integrated")
# steps per phase (flight, toe contact, cushioning, recovery): ~1 ms for the named postures
DEFAULT_STEPS = (450, 50, 200, 800)
# [choice] torque limits (hip, knee, ankle), N m, both legs lumped (about twice one leg's maximum
# isometric strength) for the optimisation's penalty
DEFAULT_TORQUE_LIMITS = (500.0, 500.0, 400.0)
_V_FLOOR = 0.05  # m/s, floor of |v0z| in T3 = 2 d / |v0z|
_RATE_FLOOR = 0.5  # rad/s, floor of the foot's rolling rate in T2 = beta0 / rate
_BETA_MIN = 1e-9  # rad: a foot pitched less than this at touchdown lands flat (no phase-2 roll)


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
        finite: () bool, every history is finite (False: the planned motion diverged, e.g. the
            straight posture's phase 2 with an exact task inverse; the histories are then not
            usable).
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
    finite: jax.Array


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


def _cubic(p0, v0, p1, v1, T, t):
    """Cubic Hermite from (p0, v0) to (p1, v1) over T: (p, v, a) at t."""
    a2 = (3 * (p1 - p0) - (2 * v0 + v1) * T) / T**2
    a3 = (2 * (p0 - p1) + (v0 + v1) * T) / T**3
    return p0 + v0 * t + a2 * t**2 + a3 * t**3, v0 + 2 * a2 * t + 3 * a3 * t**2, 2 * a2 + 6 * a3 * t


_LOCKED_FORMS = "None, a bool, a (3,) mask over (hip, knee, ankle) or a (6,) mask over q"


def locked_mask(locked):
    """The joint condition as a (6,) boolean mask over q (passive coordinates never locked).

    Args:
        locked: None/False (all free), True (hip, knee, ankle locked), a (3,) mask over (hip,
            knee, ankle) or a (6,) mask over q.
    Returns:
        None (all joints free) or a (6,) boolean array.
    Raises:
        ValueError: ``locked`` is none of these (a string, a wrong shape).
    """
    if locked is None or locked is False:
        return None
    if locked is True:
        return jnp.asarray(lb.ACTUATED)
    if isinstance(locked, str):
        raise ValueError(f"locked must be {_LOCKED_FORMS}, got the string {locked!r}")
    try:
        m = jnp.asarray(locked)
    except (TypeError, ValueError) as e:
        raise ValueError(f"locked must be {_LOCKED_FORMS}, got {locked!r}") from e
    if m.shape == (3,):
        return jnp.concatenate([jnp.zeros(3, bool), m.astype(bool)])
    if m.shape == (6,):
        return m.astype(bool) & jnp.asarray(lb.ACTUATED)
    raise ValueError(f"locked must be {_LOCKED_FORMS}, got shape {m.shape}")


class _Options(NamedTuple):
    """The landing's keyword options with their defaults (see :func:`simulate`)."""

    drop_height: object = 1.0
    locked: object = None
    toe_contact: str = "frictionless"
    flight: str = "closed_form"
    restitution: object = 0.0
    mu: object = 0.8
    zmp_mode: str = "com_servo"
    omega: object = 4.0
    damping: object = 1e-3
    task_damping: object = 0.05
    task_kp: object = 100.0
    task_kd: object = 20.0
    depth: object = 0.35
    rise_time: object = 1.2
    stand_fraction: object = 0.95
    stand_over_msp: object = 1.0
    toe_time: object = None
    support_floor: object = 0.01
    steps: tuple = DEFAULT_STEPS
    w_zmp: object = 1.0
    w_com: object = 1.0
    phi_threshold: object = 0.2
    torque_limits: tuple = DEFAULT_TORQUE_LIMITS


def _options(drop_height, options) -> _Options:
    """Validated :class:`_Options` from ``simulate``'s keywords."""
    allowed = set(_Options._fields)
    bad = set(options) - allowed
    if bad:
        raise ValueError(
            f"unknown option(s) {sorted(bad)}; allowed: {sorted(allowed - {'drop_height'})}"
        )
    opt = _Options(drop_height=drop_height, **options)
    if opt.zmp_mode not in ZMP_MODES:
        raise ValueError(f"zmp_mode must be one of {ZMP_MODES}, got {opt.zmp_mode!r}")
    if opt.toe_contact not in TOE_CONTACTS:
        raise ValueError(f"toe_contact must be one of {TOE_CONTACTS}, got {opt.toe_contact!r}")
    if not isinstance(opt.flight, str) or opt.flight not in FLIGHTS:
        raise ValueError(f"flight must be one of {FLIGHTS}, got {opt.flight!r}")
    if not isinstance(opt.steps, tuple | list):
        raise ValueError(
            f"steps must be 4 positive integers (flight, toe, cushion, recovery), got {opt.steps!r}"
        )
    steps = tuple(opt.steps)
    if len(steps) != 4 or any((not isinstance(s, int | np.integer)) or s < 1 for s in steps):
        raise ValueError(
            f"steps must be 4 positive integers (flight, toe, cushion, recovery), got {steps}"
        )
    for name in ("drop_height", "depth", "rise_time"):
        v = concrete(real_array(getattr(opt, name), name, ()), float)
        if v is not None and not v > 0:
            raise ValueError(f"{name} must be > 0, got {float(v)}")
    for name, lo, hi in (("stand_fraction", 0.0, 1.0), ("stand_over_msp", 0.0, 1.0)):
        v = concrete(getattr(opt, name), float)
        if v is not None and not (lo < v <= hi if name == "stand_fraction" else lo <= v <= hi):
            raise ValueError(
                f"{name} must be in {'(' if name == 'stand_fraction' else '['}{lo:g}, {hi:g}], got {float(v)}"
            )
    return opt._replace(steps=steps)


class _Resolution(NamedTuple):
    """How a redundant chain's accelerations are resolved (see :func:`simulate`'s options)."""

    zmp_mode: str
    omega: object
    damping: object
    task_damping: object
    w_zmp: object
    w_com: object
    g: object


class _Chain(NamedTuple):
    """A fixed-base planar chain: the jk.Model (for inverse dynamics) and its planar data.

    ``kind`` "toe" or "ankle" (``landing_body.CHAIN_LINKS``); ``root`` (2,) the root joint's
    (x, z); ``mass``, ``inertia`` (K,) of the links in chain order from the ground.
    """

    design: lb.Design
    kind: str
    model: jk.Model
    root: jax.Array
    mass: jax.Array
    inertia: jax.Array


def _make_chain(design, kind, root):
    root = jnp.asarray(root, dtype=design.length.dtype)
    if kind == "toe":
        model = lb.toe_chain(design, root)
    else:
        model = lb.ankle_chain(design, root)
    idx = jnp.array(lb.CHAIN_LINKS[kind])
    return _Chain(design, kind, model, root, design.mass[idx], design.inertia[idx])


def _positions(chain: _Chain, phi):
    """(2 + 2K,): top point, link COM x (K) and z (K) (``landing_body.chain_points``)."""
    return lb.chain_points(chain.design, chain.kind, phi, chain.root)


def _kinematics(chain: _Chain, phi, phid):
    """pos, J = d pos / d phi, h = Jdot phid (all by forward-mode autodiff of the closed form)."""
    f = lambda x: _positions(chain, x)
    J, pos = jax.jacfwd(lambda x: (f(x), f(x)), has_aux=True)(phi)
    h = jax.jvp(lambda x: jax.jvp(f, (x,), (phid,))[1], (phi,), (phid,))[1]
    return pos, J, h


def _chain_to_q_fn(chain: _Chain, psi_ft=None):
    """phi -> floating-base q (6,) of a toe chain (psi_ft None) or an ankle chain."""
    if chain.kind == "toe":
        return lambda x: lb.toe_chain_to_q(chain.design, x, chain.root)
    return lambda x: lb.ankle_chain_to_q(chain.design, x, chain.root, psi_ft)


def _floating_state(chain, phi, phid, phidd, psi_ft=None):
    """(q, qd, qdd) of the floating-base model from a chain state (the chain's root fixed)."""
    f = _chain_to_q_fn(chain, psi_ft)
    q, qd = jax.jvp(f, (phi,), (phid,))
    qdd = jax.jvp(lambda x: jax.jvp(f, (x,), (phid,))[1], (phi,), (phid,))[1]
    return q, qd, qdd + jax.jvp(f, (phi,), (phidd,))[1]


class _StepOut(NamedTuple):
    """One resolution step of a fixed chain (:func:`_step_dynamics`)."""

    phidd: jax.Array
    x_zmp: jax.Array
    tau_chain: jax.Array
    F_root: jax.Array
    M_root: jax.Array
    x_c: jax.Array
    Jz: jax.Array


def _step_dynamics(
    res: _Resolution, chain, phi, phid, task_J, task_h, task_udd, x_msp, static, kin
) -> _StepOut:
    """One resolution step: phidd, ZMP, torques and ground reaction of a fixed chain.

    ``static`` = (m_s, x_s, z_s) a static body (the flat foot) or None; ``kin`` = (pos, J, h)
    from :func:`_kinematics`.
    """
    pos, J, h = kin
    g = res.g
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
    # critically damped COM servo (spec section 6): xdd_c,des = -w^2 (x_c - x_msp) - 2 w xd_c
    xdd_des = -(res.omega**2) * (x_c - x_msp) - 2.0 * res.omega * xd_c
    J_m, b = zmp_constraint(m, I, comx, comz, Jx, Jz, hx, hz, Jpsi, x_msp, g)
    if static is not None:
        b = b + m_s * g * (x_s - x_msp)
    if res.zmp_mode == "com_servo":
        A, y = J_c[None], (xdd_des - h_c)[None]
    elif res.zmp_mode == "exact":
        A, y = J_m[None], (-b)[None]
    else:
        sz, sc = jnp.sqrt(res.w_zmp), jnp.sqrt(res.w_com)
        A = jnp.stack([sz * J_m, sc * J_c])
        y = jnp.stack([-sz * b, sc * (xdd_des - h_c)])
    phidd, _, _ = resolve(task_J, task_h, task_udd, A, y, res.damping, res.task_damping)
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
    return _StepOut(phidd, x_zmp, tau_chain, F, M_root, x_c, Jz)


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


class _Setup(NamedTuple):
    """What every phase of one landing shares: the body, the options and derived constants."""

    design: lb.Design
    model6: jk.Model
    lock: object  # (6,) bool mask or None
    opt: _Options
    res: _Resolution
    record: bool
    dtype: object
    tau_lim: jax.Array
    kp: jax.Array
    kd: jax.Array
    nan: jax.Array


class _Measures(NamedTuple):
    """Running measures of a landing (the optimisation's penalties and peaks)."""

    pen_tau: jax.Array  # int sum relu(|tau| / tau_max - 1)^2 dt over phases 2-4, s
    peak_tau: jax.Array  # (3,) max |tau| over phases 2-4, N m
    pen_phi: jax.Array  # int relu(phi_threshold - Phi_x)^2 dt over phases 3-4, s
    min_phi: jax.Array  # min Phi_x over phases 3-4
    task_err: jax.Array  # max top-point tracking error over phases 3-4, m


class _State(NamedTuple):
    """The landing's state handed from one phase to the next (a pytree).

    ``t`` the time reached (s), ``q``, ``qd`` (6,) the floating-base state there, ``measures``
    the running :class:`_Measures`.
    """

    t: jax.Array
    q: jax.Array
    qd: jax.Array
    measures: _Measures


class _Segment(NamedTuple):
    """A top-point quintic of phases 3-4: from (p0, v0) to rest at p1 in T (s), n steps."""

    p0: jax.Array
    v0: jax.Array
    p1: jax.Array
    T: jax.Array
    n: int


class _FlatFoot(NamedTuple):
    """The foot flat on the ground after heel strike and the ankle chain above it."""

    chain: _Chain
    psi_ft: jax.Array  # the foot's absolute angle, rad
    static: tuple  # (mass, COM x, COM z) of the static foot
    x_msp: jax.Array
    x_bsr: jax.Array


def _posture(design, posture, name="posture"):
    """lb.posture with the argument named ``name`` when it is None (lb names name_or_angles)."""
    if posture is None:
        raise ValueError(f"{name} must be a posture name or (4,) angles in rad, got None")
    return lb.posture(design, posture)


def _setup(design, angles, opt: _Options, record: bool):
    """(:class:`_Setup`, the touchdown configuration q (6,))."""
    q_touch = _posture(design, angles)
    dtype = q_touch.dtype
    design = design.astype(dtype)
    res = _Resolution(
        opt.zmp_mode,
        opt.omega,
        opt.damping,
        opt.task_damping,
        opt.w_zmp,
        opt.w_com,
        design.gravity,
    )
    s = _Setup(
        design=design,
        model6=lb.build(design),
        lock=locked_mask(opt.locked),
        opt=opt,
        res=res,
        record=record,
        dtype=dtype,
        tau_lim=jnp.asarray(opt.torque_limits, dtype),
        kp=jnp.asarray(opt.task_kp, dtype),
        kd=jnp.asarray(opt.task_kd, dtype),
        nan=jnp.asarray(jnp.nan, dtype),
    )
    return s, q_touch


def _flight(s: _Setup, q_touch):
    """Phase 1: free fall from rest with the posture held (actuated qdd = 0).

    With ``flight`` "closed_form" (default) the fall is evaluated in closed form: from rest with
    the posture held, every body's acceleration is gravity's (the passive accelerations are
    (0, -g, 0) for any design, the joint torques zero), so q(t) = q0 - g t^2 / 2 e_z and
    qd(t) = -g t e_z, the exact solution of the integrator below. The recorded torques come
    from one RNEA per sampled state (all states at once, no time loop). "integrated" runs the
    time loop (the passive accelerations solved from the mass matrix and the bias each step),
    the check that the closed form holds; it costs about two thirds of a landing.

    Returns:
        (:class:`_State` at touchdown, the phase's records or None).
    """
    dtype, n1 = s.dtype, s.opt.steps[0]
    h0 = jnp.asarray(s.opt.drop_height, dtype)
    q0 = q_touch + jnp.zeros(6, dtype).at[1].set(h0)
    T1 = jnp.sqrt(2.0 * h0 / s.design.gravity)  # the toe falls h0 from rest
    dt1 = T1 / n1
    z = jnp.zeros((), dtype)
    measures = _Measures(
        pen_tau=z,
        peak_tau=jnp.zeros(3, dtype),
        pen_phi=z,
        min_phi=jnp.asarray(jnp.inf, dtype),
        task_err=z,
    )
    if s.opt.flight == "closed_form":
        a = jnp.zeros(6, dtype).at[1].set(-s.design.gravity)  # qdd of the fall
        q1 = q_touch + jnp.zeros(6, dtype).at[1].set(h0 - 0.5 * s.design.gravity * T1**2)
        ys = None
        if s.record:
            t = jnp.arange(n1, dtype=dtype) * dt1
            q = q0 + 0.5 * t[:, None] ** 2 * a
            qd = t[:, None] * a
            qdd = jnp.broadcast_to(a, (n1, 6))
            tau = jax.vmap(lambda x, v: jk.rnea(s.model6, x, v, a)[3:])(q, qd)
            ys = dict(t=t, q=q, qd=qd, qdd=qdd, tau=tau)
        return _State(T1, q1, a * T1, measures), ys
    # generalized accelerations of the passive coordinates from one batched RNEA:
    # columns of M_vv = rnea(q, 0, e_j) - g(q), the bias rnea(q, qd, 0)
    E = jnp.concatenate([jnp.zeros((2, 6), dtype), jnp.eye(6, dtype=dtype)[:3]], axis=0)

    def step(carry, i):
        q, qd = carry
        qds = jnp.concatenate([qd[None], jnp.zeros((4, 6), dtype)], axis=0)
        r = jax.vmap(lambda a, b: jk.rnea(s.model6, q, a, b))(qds, E)
        bias, Mcols = r[0], r[2:] - r[1]  # Mcols[j] = M[:, j], j passive
        qdd_v = small_solve(Mcols[:, :3].T, -bias[:3])
        qdd = jnp.concatenate([qdd_v, jnp.zeros(3, dtype)])
        out = None
        if s.record:
            tau = bias[3:] + qdd_v @ Mcols[:, 3:]  # = rnea(q, qd, qdd) on the actuated joints
            out = dict(t=i * dt1, q=q, qd=qd, qdd=qdd, tau=tau)
        # second-order Taylor step (exact for the constant accelerations of the fall)
        return (q + qd * dt1 + 0.5 * qdd * dt1**2, qd + qdd * dt1), out

    (q1, qd1), ys = jax.lax.scan(step, (q0, jnp.zeros(6, dtype)), jnp.arange(n1, dtype=dtype))
    return _State(T1, q1, qd1, measures), ys


def _strike(s: _Setup, st: _State, contact):
    """An impact at ``st`` ("frictionless"/"sticking" toe or "flat" foot): (state after, report, result)."""
    o = s.opt
    rep, res = _impact_report(
        s.design, s.model6, st.q, st.qd, contact, s.lock, o.restitution, o.mu, with_S=s.record
    )
    return st._replace(qd=rep.qd_plus), rep, res


def _toe_contact(s: _Setup, st: _State):
    """Phase 2: the foot rolls down about the toe (toe pivot chain; task = top point, foot angle).

    The foot angle beta follows the cubic from (beta0, beta0'+) to (0, beta1') in T2 (with
    ``toe_time`` None: T2 = beta0 / |beta0'+| at the constant rate); the top point keeps its
    post-impact velocity (task-space PD on that line).

    Returns:
        (:class:`_State` just before heel strike, the phase's records or None).
    """
    o, dtype, n2 = s.opt, s.dtype, s.opt.steps[1]
    L = s.design.length
    toe_xz = lb.toe_position(s.design, st.q)
    chain = _make_chain(s.design, "toe", toe_xz)
    phi2 = lb.q_to_toe_chain(st.q)
    phid2 = jax.jvp(lb.q_to_toe_chain, (st.q,), (st.qd,))[1]
    beta0 = jnp.pi - phi2[0]
    betad0 = -phid2[0]
    # a foot that touches down flat (beta0 ~ 0: toe and heel at once) has no roll: phase 2
    # lasts 0 s (toe_time None) and its steps count no torque peak
    rolls = beta0 > _BETA_MIN
    beta0_s = jnp.where(rolls, beta0, 1.0)
    if o.toe_time is None:
        rate = jnp.maximum(-betad0, _RATE_FLOOR)
        T2 = jnp.where(rolls, beta0_s / rate, 0.0)
        betad1 = -rate
    else:
        T2 = jnp.asarray(o.toe_time, dtype)
        betad1 = betad0
    T2_s = jnp.where(T2 > 0, T2, 1.0)  # the cubic's duration (0 s: any finite plan, dt = 0)
    dt2 = T2 / n2
    e_foot = jnp.zeros(4, dtype).at[0].set(1.0)
    u2_0 = _positions(chain, phi2)[0:2]
    ud2_0 = jax.jvp(lambda x: _positions(chain, x)[0:2], (phi2,), (phid2,))[1]

    def step(carry, i):
        phi, phid, pen_tau, peak_tau = carry
        t = i * dt2
        pos, J, h = _kinematics(chain, phi, phid)
        _, _, bdd = _cubic(beta0, betad0, 0.0, betad1, T2_s, t)
        task_J = jnp.concatenate([J[0:2], e_foot[None]], axis=0)
        task_h = jnp.concatenate([h[0:2], jnp.zeros(1, dtype)])
        # top point at its post-impact velocity (task feedback on that line); phi1 = pi - beta
        u_d = u2_0 + ud2_0 * t
        u_fb = s.kp * (u_d - pos[0:2]) + s.kd * (ud2_0 - J[0:2] @ phid)
        udd = jnp.concatenate([u_fb, -bdd[None]])
        # support region: the contacting length s(t) = l_ft (1 - beta / beta0) from the toe
        beta = jnp.pi - phi[0]
        sup = jnp.maximum(L[3] * (1.0 - jnp.where(rolls, beta / beta0_s, 0.0)), o.support_floor)
        x_msp = toe_xz[0] - 0.5 * sup
        x_bsr = 0.5 * sup
        r = _step_dynamics(s.res, chain, phi, phid, task_J, task_h, udd, x_msp, None, (pos, J, h))
        phidd = r.phidd
        tc = r.tau_chain
        tau = jnp.stack([-tc[3], -tc[2], -tc[1]])
        pen_tau = pen_tau + jnp.sum(jax.nn.relu(jnp.abs(tau) / s.tau_lim - 1.0) ** 2) * dt2
        peak_tau = jnp.maximum(peak_tau, jnp.where(T2 > 0, jnp.abs(tau), 0.0))
        out = None
        if s.record:
            q, qd, qdd = _floating_state(chain, phi, phid, phidd)
            # the heel-strike impulse a flat-foot contact at this instant would produce
            M6 = jk.mass_matrix(s.model6, q)
            heel = impact.contact_impulse(
                M6,
                lb.foot_jacobian(s.design, q),
                qd,
                (0.0, 1.0),
                o.restitution,
                "flat",
                s.lock,
                o.mu,
            )
            out = dict(
                t=st.t + t,
                q=q,
                qd=qd,
                qdd=qdd,
                tau=tau,
                grf=r.F_root,
                cop=zmp_from_planar_wrench(r.F_root, r.M_root, toe_xz),
                x_zmp=r.x_zmp,
                phi_x=stability_index(r.x_zmp, x_msp, x_bsr),
                x_msp=x_msp,
                x_bsr=x_bsr,
                pivot_moment=tc[0],
                impulse_history=heel.impulse[1],
            )
        new = (phi + phid * dt2 + 0.5 * phidd * dt2**2, phid + phidd * dt2, pen_tau, peak_tau)
        return new, out

    m = st.measures
    (phi2e, phid2e, pen_tau, peak_tau), ys = jax.lax.scan(
        step, (phi2, phid2, m.pen_tau, m.peak_tau), jnp.arange(n2, dtype=dtype)
    )
    q2, qd2 = jax.jvp(_chain_to_q_fn(chain), (phi2e,), (phid2e,))
    m = m._replace(pen_tau=pen_tau, peak_tau=peak_tau)
    return _State(st.t + T2, q2, qd2, m), ys, T2


def _flat_foot(s: _Setup, st: _State) -> _FlatFoot:
    """The foot flat after heel strike: the ankle chain, the static foot, the support region."""
    L = s.design.length
    ankle_xz = lb.heel_position(s.design, st.q)
    psi_ft = jnp.sum(st.q[2:])
    chain = _make_chain(s.design, "ankle", ankle_xz)
    x_ft = ankle_xz[0] + s.design.com_fraction[3] * L[3] * jnp.cos(psi_ft)
    z_ft = ankle_xz[1] + s.design.com_fraction[3] * L[3] * jnp.sin(psi_ft)
    # phases 3-4 support: the whole foot, centre its midpoint, half-length l_ft / 2
    return _FlatFoot(
        chain, psi_ft, (s.design.mass[3], x_ft, z_ft), ankle_xz[0] + 0.5 * L[3], 0.5 * L[3]
    )


def _ankle_state(st: _State):
    """(phi, phid) of the ankle chain from the floating-base state (the foot at rest)."""
    qd = st.qd
    return lb.q_to_ankle_chain(st.q), jnp.stack([jnp.sum(qd[2:5]), -qd[4], -qd[3]])


def _cushioning(s: _Setup, foot: _FlatFoot, st: _State) -> _Segment:
    """Phase 3: the top point's quintic from its post-impact state down by ``depth``.

    T3 = 2 depth / |v0z| (the quintic with displacement v0 T / 2 is monotone); x travels
    v0x T3 / 2.
    """
    dtype = s.dtype
    phi3, phid3 = _ankle_state(st)
    u0 = _positions(foot.chain, phi3)[0:2]
    ud0 = jax.jvp(lambda x: _positions(foot.chain, x)[0:2], (phi3,), (phid3,))[1]
    T3 = 2.0 * s.opt.depth / jnp.maximum(jnp.abs(ud0[1]), _V_FLOOR)
    u3_end = u0 + jnp.stack([0.5 * ud0[0] * T3, -jnp.asarray(s.opt.depth, dtype)])
    return _Segment(u0, ud0, u3_end, T3, s.opt.steps[2])


def _recovery(s: _Setup, foot: _FlatFoot, seg3: _Segment) -> _Segment:
    """Phase 4: a rest-to-rest quintic of the top point from the planned end of phase 3 up to a
    standing point, in ``rise_time``.

    [choice, deviation from the spec's "raises the point by d3"] The standing point's height is
    ``min(z3_end + depth, z_ankle + stand_fraction * reach)`` with ``reach = l_ub + l_th + l_ca``
    (the top point's distance from the ankle with the body straight): rising by ``depth`` from
    a posture whose top point started nearly at full reach (the straight posture: 99.9 %) drives
    the chain through the stretched-knee singularity, where the ZMP and the torques blow up.
    Its horizontal position moves by ``stand_over_msp`` (0: stays, the spec; 1: ends above the
    support's centre, as a person stands up over the foot) of the way to the most stable point.
    """
    dtype = s.dtype
    L = s.design.length
    o = s.opt
    reach = L[0] + L[1] + L[2]
    z_cap = foot.chain.root[1] + jnp.asarray(o.stand_fraction, dtype) * reach
    z_end = jnp.minimum(seg3.p1[1] + jnp.asarray(o.depth, dtype), z_cap)
    x_end = seg3.p1[0] + jnp.asarray(o.stand_over_msp, dtype) * (foot.x_msp - seg3.p1[0])
    u4_end = jnp.stack([x_end, z_end])
    zero2 = jnp.zeros(2, dtype)
    return _Segment(seg3.p1, zero2, u4_end, jnp.asarray(o.rise_time, dtype), o.steps[3])


def _ankle_phases(s: _Setup, foot: _FlatFoot, st: _State, seg3: _Segment, seg4: _Segment):
    """Phases 3 and 4 in one scan on the ankle chain, the top point tracking seg3 then seg4.

    Returns:
        (:class:`_State` at the end, the records or None).
    """
    o, n3, n4 = s.opt, seg3.n, seg4.n
    chain, static = foot.chain, foot.static
    ankle_xz = chain.root
    x_ft = static[1]
    dt3, dt4 = seg3.T / n3, seg4.T / n4
    phi3, phid3 = _ankle_state(st)

    def step(carry, i):
        phi, phid, m = carry
        in3 = i < n3
        dt = jnp.where(in3, dt3, dt4)
        t = jnp.where(in3, i * dt3, (i - n3) * dt4)
        pos, J, h = _kinematics(chain, phi, phid)
        p0 = jnp.where(in3, seg3.p0, seg4.p0)
        v0 = jnp.where(in3, seg3.v0, seg4.v0)
        p1 = jnp.where(in3, seg3.p1, seg4.p1)
        ud, vd, ad = trajectory.quintic(t, p0, p1, jnp.where(in3, seg3.T, seg4.T), v0)
        udd = ad + s.kp * (ud - pos[0:2]) + s.kd * (vd - J[0:2] @ phid)
        r = _step_dynamics(
            s.res, chain, phi, phid, J[0:2], h[0:2], udd, foot.x_msp, static, (pos, J, h)
        )
        phidd = r.phidd
        tc = r.tau_chain
        tau = jnp.stack([-tc[2], -tc[1], -tc[0]])
        phix = stability_index(r.x_zmp, foot.x_msp, foot.x_bsr)
        m = _Measures(
            pen_tau=m.pen_tau + jnp.sum(jax.nn.relu(jnp.abs(tau) / s.tau_lim - 1.0) ** 2) * dt,
            peak_tau=jnp.maximum(m.peak_tau, jnp.abs(tau)),
            pen_phi=m.pen_phi + jax.nn.relu(o.phi_threshold - phix) ** 2 * dt,
            min_phi=jnp.minimum(m.min_phi, phix),
            task_err=jnp.maximum(m.task_err, jnp.max(jnp.abs(pos[0:2] - ud))),
        )
        out = None
        if s.record:
            q, qd, qdd = _floating_state(chain, phi, phid, phidd, foot.psi_ft)
            g, m_ft = s.design.gravity, s.design.mass[3]
            Fz = r.F_root[1] + m_ft * g
            M_a = r.M_root + (x_ft - ankle_xz[0]) * m_ft * g
            # phase 3: minus the vertical momentum of the moving links (the stop impulse)
            ih = jnp.where(in3, -jnp.sum(chain.mass * (r.Jz @ phid)), s.nan)
            out = dict(
                t=jnp.where(in3, st.t, st.t + seg3.T) + t,
                q=q,
                qd=qd,
                qdd=qdd,
                tau=tau,
                grf=jnp.stack([r.F_root[0], Fz]),
                cop=zmp_from_planar_wrench(jnp.stack([r.F_root[0], Fz]), M_a, ankle_xz),
                x_zmp=r.x_zmp,
                phi_x=phix,
                x_msp=foot.x_msp,
                x_bsr=foot.x_bsr,
                pivot_moment=0.0 * t,
                impulse_history=ih,
            )
        new = (phi + phid * dt + 0.5 * phidd * dt**2, phid + phidd * dt, m)
        return new, out

    m0 = st.measures
    (phi_e, phid_e, m), ys = jax.lax.scan(
        step, (phi3, phid3, m0), jnp.arange(n3 + n4, dtype=jnp.int32)
    )
    q, qd = jax.jvp(_chain_to_q_fn(chain, foot.psi_ft), (phi_e,), (phid_e,))
    return _State(st.t + seg3.T + seg4.T, q, qd, m), ys


def _landing(design, angles, opt: _Options, record: bool):
    """The four phases in order, each handing its :class:`_State` to the next."""
    s, q_touch = _setup(design, angles, opt, record)
    st, ys1 = _flight(s, q_touch)  # phase 1
    T1 = st.t
    st, toe_rep, toe_res = _strike(s, st, opt.toe_contact)  # toe impact
    toe_slip = toe_res.v_plus[0]
    st, ys2, T2 = _toe_contact(s, st)  # phase 2
    st, heel_rep, _ = _strike(s, st, "flat")  # heel impact
    foot = _flat_foot(s, st)
    seg3 = _cushioning(s, foot, st)  # phase 3
    seg4 = _recovery(s, foot, seg3)  # phase 4
    st, ys3 = _ankle_phases(s, foot, st, seg3, seg4)
    durations = jnp.stack([T1, T2, seg3.T, seg4.T])
    m = st.measures
    if not record:
        return dict(
            toe=toe_rep,
            heel=heel_rep,
            durations=durations,
            toe_slip_speed=jnp.abs(toe_slip),
            measures=m,
        )
    return _assemble(s, (ys1, ys2, ys3), toe_rep, heel_rep, durations, toe_slip, m)


def _assemble(s: _Setup, ys, toe_rep, heel_rep, durations, toe_slip, m) -> LandingResult:
    """The phases' records as one :class:`LandingResult` (phase 1 filled where it has none)."""
    ys1, ys2, ys3 = ys
    n1, n2, n3, n4 = s.opt.steps
    nan = s.nan

    def cat(key, fill1=None):
        if fill1 is None:
            first = ys1[key]
        else:
            first = jnp.broadcast_to(fill1, (n1,) + jnp.shape(ys2[key])[1:]).astype(s.dtype)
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
        task_error=m.task_err,
        finite=jnp.all(jnp.isfinite(cat("q")))
        & jnp.all(jnp.isfinite(cat("qd")))
        & jnp.all(jnp.isfinite(cat("tau"))),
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
    q = _posture(design, posture)
    h = real_array(drop_height, "drop_height", ())
    hc = concrete(h, float)  # None under jit: checked on concrete input only
    if hc is not None and not (np.isfinite(hc) and hc > 0):
        raise ValueError(f"drop_height must be a positive finite height in m, got {float(hc)}")
    restitution, mu = real_array(restitution, "restitution", ()), real_array(mu, "mu", ())
    design = design.astype(q.dtype)
    v = jnp.sqrt(2.0 * design.gravity * h.astype(q.dtype))
    qd = jnp.zeros(6, q.dtype).at[1].set(-v)
    return _impact_report(
        design, lb.build(design), q, qd, contact, locked_mask(locked), restitution, mu
    )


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
            flight ["closed_form"] or "integrated" (phase 1 in closed form or by the time
            loop, the check; see :func:`_flight`);
            restitution [0]; mu [0.8]; zmp_mode ["com_servo"], "exact", "weighted"; omega [4]
            rad/s (COM servo); damping [1e-3] (null-space damped inverse); task_damping [0.05]
            (damped task inverse J^+: with the exact J^+ the straight posture's near-stretched
            knee makes phase 2 diverge); task_kp, task_kd [100, 20] (task-space feedback on
            the planned top-point path, 1/s^2 and 1/s); depth [0.35] m (phase-3 descent
            d3); rise_time [1.2] s (T4: [choice] longer than the spec's 0.8 s, which leaves the
            omega = 4 rad/s COM servo (1 + omega T) exp(-omega T) = 17 % of its error, against
            5 % at 1.2 s); stand_fraction [0.95] and stand_over_msp [0] (the standing point
            phase 4 rises to, see :func:`_recovery`); toe_time
            [None] (T2 given, else beta0 / |beta0'+|); support_floor [0.01] m; steps
            [(450, 50, 200, 800)] per phase; w_zmp, w_com [1, 1] ("weighted" mode);
            phi_threshold [0.2], torque_limits [(500, 500, 400)] N m (used by
            :func:`objective`).
    Returns:
        :class:`LandingResult`.
    Raises:
        ValueError: unknown option or mode, a bad posture name or shape, non-positive heights.
    """
    return _landing(design, posture, _options(drop_height, options), True)


def metrics(design, posture, drop_height=1.0, **options):
    """Scalar landing measures without time histories (cheaper; differentiable).

    Returns:
        dict: toe_impulse, heel_impulse (normal, N s), max_joint_impulse (N s, over both
        impacts and the three joints), min_phi_34 (the smallest stability index in phases 3-4),
        penalty_phi (int relu(phi_threshold - Phi_x)^2 dt over phases 3-4, s), penalty_tau
        (int sum relu(|tau| / tau_max - 1)^2 dt over phases 2-4, s), peak_tau (3,) N m,
        durations (4,) s, task_error (m), finite (() bool: the running measures are finite;
        False where the planned motion diverged).
    """
    s = _landing(design, posture, _options(drop_height, options), False)
    acc = s["measures"]
    return dict(
        toe_impulse=jnp.abs(s["toe"].normal_impulse),
        heel_impulse=jnp.abs(s["heel"].normal_impulse),
        max_joint_impulse=jnp.maximum(
            jnp.max(s["toe"].joint_magnitude), jnp.max(s["heel"].joint_magnitude)
        ),
        min_phi_34=acc.min_phi,
        penalty_phi=acc.pen_phi,
        penalty_tau=acc.pen_tau,
        peak_tau=acc.peak_tau,
        durations=s["durations"],
        task_error=acc.task_err,
        finite=jnp.isfinite(acc.pen_tau) & jnp.isfinite(acc.min_phi) & jnp.isfinite(acc.pen_phi),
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
    if angles is None:
        raise ValueError("angles must be (4,) posture angles in rad, got None")
    m = metrics(design, angles, drop_height, **options)
    w = real_array(weights, "weights").astype(m["toe_impulse"].dtype)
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
    Raises:
        ValueError: naming the argument: a design that is not a landing_body Design, a phi0
        that is not a real (3,) array, depth / down_time / up_time not real scalars (or <= 0
        where concrete), steps not two positive ints, an unknown zmp_mode.
    """
    if zmp_mode not in ZMP_MODES:
        raise ValueError(f"zmp_mode must be one of {ZMP_MODES}, got {zmp_mode!r}")
    lb._check_design(design)
    phi0 = real_array(phi0, "phi0")  # integer angles become floats (the design keeps floats)
    if phi0.shape != (3,):
        raise ValueError(f"phi0 must have shape (3,), got {phi0.shape}")
    dtype = phi0.dtype
    for name, v in (("depth", depth), ("down_time", down_time), ("up_time", up_time)):
        vc = concrete(real_array(v, name, ()), float)
        if vc is not None and not vc > 0:
            raise ValueError(f"{name} must be > 0, got {float(vc)}")
    depth, down_time, up_time = (
        real_array(v, "-", ()).astype(dtype) for v in (depth, down_time, up_time)
    )
    if (
        not isinstance(steps, tuple | list)
        or len(steps) != 2
        or any(isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1 for n in steps)
    ):
        raise ValueError(f"steps must be 2 positive integers (n_down, n_up), got {steps!r}")
    steps = tuple(int(n) for n in steps)
    design = design.astype(dtype)
    g, L = design.gravity, design.length
    ankle = jnp.asarray(ankle, dtype)
    chain = _make_chain(design, "ankle", ankle)
    x_ft = ankle[0] + design.com_fraction[3] * L[3]
    static = (design.mass[3], x_ft, ankle[1])
    x_msp, x_bsr = ankle[0] + 0.5 * L[3], 0.5 * L[3]

    res = _Resolution(zmp_mode, omega, damping, task_damping, w_zmp, w_com, g)

    def run(phi, phid, p1, T, n, t_off):
        dt = T / n
        p0 = _positions(chain, phi)[0:2]
        v0 = jax.jvp(lambda x: _positions(chain, x)[0:2], (phi,), (phid,))[1]

        def step(carry, i):
            phi, phid = carry
            t = i * dt
            pos, J, h = _kinematics(chain, phi, phid)
            _, _, ad = trajectory.quintic(t, p0, p0 + p1, T, v0)
            st = _step_dynamics(
                res, chain, phi, phid, J[0:2], h[0:2], ad, x_msp, static, (pos, J, h)
            )
            phidd = st.phidd
            out = dict(
                t=t_off + t,
                phi=phi,
                phid=phid,
                phidd=phidd,
                top=pos[0:2],
                x_com=st.x_c,
                x_zmp=st.x_zmp,
                phi_x=stability_index(st.x_zmp, x_msp, x_bsr),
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
