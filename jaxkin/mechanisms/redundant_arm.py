"""Anthropomorphic 2-DOF arm modules with redundant linear actuation (Lee, Yi and Kwak 1995).

Four planar arms share the same two main links (upper arm, forearm) in a vertical plane:
``"serial"`` (revolute actuators at shoulder and elbow), ``"biarticular"`` (two bi-articular
linear actuators a3, a4), ``"redundant2"`` (a1..a4) and ``"redundant4"`` (a1..a6). Every linear
actuator is an R-P-R leg whose length is the actuated coordinate. The module computes the
kinematic influence coefficients (KIC) of the legs and the hand in closed form (spec 3.2-3.3),
the closed-chain dynamics by the open tree (``jaxkin.kic.tree_arrays`` = one RNEA on a
``jaxkin.Model``) embedded by virtual work (``jaxkin.kic.embed``), the hand-space and
actuator-space arrays, the minimum-norm force distribution with the corrected equations of the
spec (section 5), the three capability indices (``jaxkin.indices``) and actuator sizing.

Conventions (spec section 0-1): base frame at the shoulder S, x forward, y up, gravity along -y;
q = (theta1, theta2) the independent coordinates (absolute upper-arm angle, relative elbow angle,
CCW positive); [G_y^x] = dx/dy, H[i, j, k] = d2x_i/dy_j dy_k. The open tree is built in the x-z
plane of ``jaxkin`` (y -> z, joint axes (0, -1, 0)).

Assumptions (all parameters of :class:`Design`, defaults of :meth:`Design.paper`): the actuator
attachment geometry of spec 2.3 (the source's Fig. 4 is not available), CoMs at mid-length,
massless legs, the "equivalent_lever" reading of the serial arm's capacity (spec 2.4), the
workspace of spec 8.

References:
    S. H. Lee, B.-J. Yi, Y. K. Kwak, Performance analysis and optimal actuator sizing for
    anthropomorphic robot modules with redundant actuation (1995).
    R. A. Freeman, D. Tesar, Dynamic modeling of serial and parallel mechanisms/robotic systems
    (1988).
    M. Thomas, H. C. Yuan-Chou, D. Tesar, Optimal actuator sizing for robotic manipulators based
    on local dynamic criteria (1985).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

import jaxkin as jk
from jaxkin import indices
from jaxkin import kic as _kic
from jaxkin.numerics import concrete, inv_small, real_array

__all__ = [
    "VARIANTS",
    "SERIAL_CAPACITIES",
    "LEG_NAMES",
    "Leg",
    "Design",
    "base_point",
    "equivalent_lever",
    "with_leg_masses",
    "scale_levers",
    "rotate",
    "point_kic",
    "leg_kic",
    "kic_all",
    "kic",
    "build",
    "dynamics",
    "hand_dynamics",
    "actuator_loads",
    "actuator_dynamics",
    "capacities",
    "capacities_detail",
    "size_actuators",
    "workspace_grid",
    "sizing_at",
    "limits",
]

VARIANTS = ("serial", "biarticular", "redundant2", "redundant4")
SERIAL_CAPACITIES = ("equivalent_lever", "literal", "linear")
LEG_NAMES = ("a1", "a2", "a3", "a4", "a5", "a6")
_VARIANT_LEGS = {
    "biarticular": ("a3", "a4"),
    "redundant2": ("a1", "a2", "a3", "a4"),
    "redundant4": LEG_NAMES,
}
F_MAX = 30000.0  # N, every linear actuator (source section 4)
K2 = np.array([[0.0, -1.0], [1.0, 0.0]])  # rotation by +90 deg
_AXIS = (0.0, -1.0, 0.0)  # planar revolute axis of the x-z tree: +x turns towards +z (= up)
# relative threshold on the Gram matrix G_q^A^T W_A^-1 G_q^A and on det J (spec 6.5)
SINGULAR_RTOL = 1e-12


def _scalar(x, name):
    """``x`` as a real scalar array (traced values pass), else ValueError naming ``name``."""
    return real_array(x, name, ())


def base_point(rho, beta):
    """A base attachment point from polar coordinates: rho (m) from S at angle beta (rad) from +x."""
    rho, beta = _scalar(rho, "rho"), _scalar(beta, "beta")
    return jnp.stack([rho * jnp.cos(beta), rho * jnp.sin(beta)])


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Leg:
    """One R-P-R linear actuator (spec 2.2-2.3).

    Leaves: ``P`` (2,) m in the proximal body's frame, ``Q`` (2,) m in the distal body's frame,
    ``limit`` N (|T_A| <= limit), cylinder ``m_c`` kg, ``I_c`` kg m^2 (about its CoM), ``s_c`` m
    (CoM distance from P), rod ``m_r``, ``I_r``, ``s_r`` (CoM distance from Q).
    Static: ``proximal`` (0 base, 1 upper arm), ``distal`` (1 upper arm, 2 forearm), ``name``,
    ``massive`` (whether the leg bodies enter the open tree; False = massless legs).
    """

    P: jax.Array
    Q: jax.Array
    limit: jax.Array
    m_c: jax.Array
    I_c: jax.Array
    s_c: jax.Array
    m_r: jax.Array
    I_r: jax.Array
    s_r: jax.Array
    proximal: int = dataclasses.field(metadata=dict(static=True), default=0)
    distal: int = dataclasses.field(metadata=dict(static=True), default=1)
    name: str = dataclasses.field(metadata=dict(static=True), default="")
    massive: bool = dataclasses.field(metadata=dict(static=True), default=False)

    @staticmethod
    def make(name, proximal, P, distal, Q, limit=F_MAX, **inertia):
        """A leg with massless defaults; ValueError on bad bodies or shapes."""
        if proximal not in (0, 1):
            raise ValueError(
                f"legs.{name}.proximal must be 0 (base) or 1 (upper arm), got {proximal}"
            )
        if distal not in (1, 2) or distal <= proximal:
            raise ValueError(
                f"legs.{name}.distal must be 1 (upper arm) or 2 (forearm) and > proximal, got {distal}"
            )
        P, Q = jnp.asarray(P, float), jnp.asarray(Q, float)
        if P.shape != (2,) or Q.shape != (2,):
            raise ValueError(f"legs.{name}.P and .Q must be 2-vectors, got {P.shape}, {Q.shape}")
        keys = ("m_c", "I_c", "s_c", "m_r", "I_r", "s_r")
        for k in inertia:
            if k not in keys:
                raise ValueError(f"legs.{name}: unknown inertia key {k!r}; allowed {keys}")
        vals = {k: jnp.asarray(inertia.get(k, 0.0), float) for k in keys}
        return Leg(
            P=P,
            Q=Q,
            limit=jnp.asarray(limit, float),
            proximal=proximal,
            distal=distal,
            name=name,
            massive=False,
            **vals,
        )


def _paper_legs():
    """The assumed attachment geometry of spec 2.3 (table), F_max = 30 kN each."""
    d = np.deg2rad
    return {
        "a1": Leg.make("a1", 0, base_point(0.45, d(118.0)), 1, (1.00, 0.10)),
        "a2": Leg.make("a2", 0, base_point(0.45, d(-73.0)), 1, (1.00, -0.10)),
        "a3": Leg.make("a3", 0, base_point(0.30, d(130.0)), 2, (0.35, 0.00)),
        "a4": Leg.make("a4", 0, base_point(0.55, d(-85.0)), 2, (-0.15, 0.00)),
        "a5": Leg.make("a5", 1, (0.45, 0.10), 2, (0.25, 0.00)),
        "a6": Leg.make("a6", 1, (0.45, -0.10), 2, (-0.20, 0.00)),
    }


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Design:
    """A 2-DOF arm module (spec sections 1-2, 8). SI units, angles in rad.

    Leaves: main links ``l1, l2`` (m), ``m1, m2`` (kg), ``I1, I2`` (kg m^2, about the CoM, normal
    to the plane), ``rc1, rc2`` (m, CoM distance from the proximal joint along the link);
    ``gravity`` (2,) m/s^2 in the base frame (default (0, -9.81)); ``W`` (2, 2) task weighting;
    ``W_A`` (N_A, N_A) actuator weighting of the force distribution; ``torque_limit`` (2,) N m
    (revolute actuators of the serial arm); ``workspace`` (2, 2) rad rows (theta1, theta2) =
    (min, max); ``legs`` tuple of :class:`Leg` (the linear actuators, in actuator order).
    Static: ``variant`` (one of VARIANTS), ``serial_capacity`` (one of SERIAL_CAPACITIES).
    """

    l1: jax.Array
    l2: jax.Array
    m1: jax.Array
    m2: jax.Array
    I1: jax.Array
    I2: jax.Array
    rc1: jax.Array
    rc2: jax.Array
    gravity: jax.Array
    W: jax.Array
    W_A: jax.Array
    torque_limit: jax.Array
    workspace: jax.Array
    legs: tuple
    variant: str = dataclasses.field(metadata=dict(static=True), default="redundant4")
    serial_capacity: str = dataclasses.field(metadata=dict(static=True), default="equivalent_lever")

    @property
    def revolute(self) -> bool:
        """True when the actuated coordinates are the joint angles (serial arm, revolute drives)."""
        return self.variant == "serial" and self.serial_capacity != "linear"

    @property
    def n_actuators(self) -> int:
        return 2 if self.revolute else len(self.legs)

    @property
    def actuator_names(self) -> tuple:
        return ("shoulder", "elbow") if self.revolute else tuple(leg.name for leg in self.legs)

    def replace(self, **kw) -> Design:
        return dataclasses.replace(self, **kw)

    @staticmethod
    def paper(
        variant: str = "redundant4",
        serial_capacity: str = "equivalent_lever",
        W=None,
        W_A=None,
        workspace_deg=((-45.0, 90.0), (30.0, 150.0)),
        g: float = 9.81,
        lever_scale: float = 1.0,
    ) -> Design:
        """Source Table 1 with the ASSUMED geometry of spec 2.3 and the defaults of 2.4 and 8.

        Main links l = (1.10, 1.40) m, m = (418.46, 361.46) kg, I_zz = (43.8632, 85.5336) kg m^2,
        CoMs at mid-length [assumption], F_max = 30 kN per linear actuator, massless legs
        [choice], workspace theta1 in [-45, 90] deg, theta2 in [30, 150] deg [choice], W = I.
        The attachment points are an assumption (the source's Fig. 4 is not available).

        Args:
            variant: "serial" | "biarticular" | "redundant2" | "redundant4".
            serial_capacity: for "serial": "equivalent_lever" (tau^M_j = F_max r_j, r_j the
                largest mono-articular lever of joint j over the workspace), "literal"
                (30 000 N m) or "linear" (driven by a1 and a5).
            W: (2, 2) task weighting (default I); W_A: actuator weighting (default I).
            workspace_deg: ((theta1 min, max), (theta2 min, max)) in degrees.
            g: gravitational acceleration (m/s^2).
            lever_scale: scales the lever offsets as in spec 10-E5 (base distances of a1-a4,
                forearm points of a3-a6, lateral offsets of the upper-arm points).
        Raises:
            ValueError: unknown variant or serial_capacity, bad W / W_A / workspace.
        """
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
        if serial_capacity not in SERIAL_CAPACITIES:
            raise ValueError(
                f"serial_capacity must be one of {SERIAL_CAPACITIES}, got {serial_capacity!r}"
            )
        ws = np.deg2rad(np.asarray(workspace_deg, float))
        if ws.shape != (2, 2) or np.any(ws[:, 1] <= ws[:, 0]):
            raise ValueError(
                f"workspace_deg must be ((min, max), (min, max)) with min < max, got {workspace_deg}"
            )
        all_legs = _paper_legs()
        if lever_scale != 1.0:
            all_legs = {k: _scale_leg(v, lever_scale) for k, v in all_legs.items()}
        if variant == "serial":
            names = ("a1", "a5") if serial_capacity == "linear" else ()
        else:
            names = _VARIANT_LEGS[variant]
        legs = tuple(all_legs[n] for n in names)
        n_a = 2 if len(legs) == 0 else len(legs)
        if serial_capacity == "literal":
            tlim = np.array([F_MAX, F_MAX])
        else:
            tlim = F_MAX * np.asarray(equivalent_lever(tuple(all_legs.values()), ws, 1.10))
        W = np.eye(2) if W is None else np.asarray(W, float)
        if W.shape != (2, 2) or np.any(np.linalg.eigvalsh(0.5 * (W + W.T)) <= 0):
            raise ValueError(f"W must be a symmetric positive definite (2, 2) matrix, got {W}")
        W_A = np.eye(n_a) if W_A is None else np.asarray(W_A, float)
        if W_A.shape != (n_a, n_a) or np.any(np.linalg.eigvalsh(0.5 * (W_A + W_A.T)) <= 0):
            raise ValueError(
                f"W_A must be a symmetric positive definite ({n_a}, {n_a}) matrix for {variant!r}"
            )
        f = lambda x: jnp.asarray(x, float)
        return Design(
            l1=f(1.10), l2=f(1.40), m1=f(418.46), m2=f(361.46), I1=f(43.8632), I2=f(85.5336),
            rc1=f(0.55), rc2=f(0.70), gravity=f([0.0, -g]), W=f(W), W_A=f(W_A),
            torque_limit=f(tlim), workspace=f(ws), legs=legs, variant=variant,
            serial_capacity=serial_capacity,
        )  # fmt: skip


def _check_design(design):
    """ValueError naming ``design`` unless it is a redundant_arm.Design."""
    if not isinstance(design, Design):
        raise ValueError(f"design must be a redundant_arm.Design, got {type(design).__name__}")


def _scale_leg(leg: Leg, s):
    """Spec 10-E5 lever scaling: base points radially, forearm points, upper-arm lateral offsets."""
    P = leg.P * s if leg.proximal == 0 else leg.P * jnp.array([1.0, s])
    Q = leg.Q * s if leg.distal == 2 else leg.Q * jnp.array([1.0, s])
    return dataclasses.replace(leg, P=P, Q=Q)


def scale_levers(design: Design, s) -> Design:
    """The design with lever offsets scaled by s (spec 10-E5; the serial capacity is not changed)."""
    _check_design(design)
    s = _scalar(s, "s")
    return design.replace(legs=tuple(_scale_leg(leg, s) for leg in design.legs))


def with_leg_masses(design: Design, m_c=20.0, I_c=0.5, s_c=0.25, m_r=10.0, I_r=0.25, s_r=0.25):
    """The design with the same cylinder and rod inertia on every leg (spec 2.2, 10-E5 defaults)."""
    _check_design(design)
    v = {
        n: _scalar(x, n).astype(float)
        for n, x in (
            ("m_c", m_c),
            ("I_c", I_c),
            ("s_c", s_c),
            ("m_r", m_r),
            ("I_r", I_r),
            ("s_r", s_r),
        )
    }
    legs = tuple(
        dataclasses.replace(leg, **v, massive=True)
        for leg in design.legs
    )  # fmt: skip
    return design.replace(legs=legs)


def rotate(design: Design, alpha) -> Design:
    """The whole model rotated by alpha (rad) about S: base points and gravity rotated together.

    Postures map as theta1 -> theta1 + alpha (spec T8); body-fixed points are unchanged.
    """
    _check_design(design)
    alpha = _scalar(alpha, "alpha")
    c, s = jnp.cos(alpha), jnp.sin(alpha)
    R = jnp.array([[c, -s], [s, c]])
    legs = tuple(
        dataclasses.replace(leg, P=R @ leg.P) if leg.proximal == 0 else leg for leg in design.legs
    )
    ws = design.workspace.at[0].add(alpha)
    return design.replace(legs=legs, gravity=R @ design.gravity, workspace=ws)


def limits(design: Design):
    """(N_A,) actuator capacities: N for linear actuators, N m for the serial arm's revolutes."""
    _check_design(design)
    if design.revolute:
        return jnp.asarray(design.torque_limit)
    return jnp.stack([jnp.asarray(leg.limit) for leg in design.legs])


# ----------------------------------------------------------------------------- kinematics (spec 3)


def _rot(a):
    c, s = jnp.cos(a), jnp.sin(a)
    return jnp.stack([jnp.stack([c, -s]), jnp.stack([s, c])])


def _check_q(q):
    q = real_array(q, "q")
    if q.shape != (2,):
        raise ValueError(
            f"q must have shape (2,) = (theta1, theta2) rad (no batch axis: use jax.vmap), got {q.shape}"
        )
    if not jnp.issubdtype(q.dtype, jnp.floating):
        q = q.astype(jnp.zeros(()).dtype)
    return q


def point_kic(design: Design, q, body: int, p):
    """Position and KICs of a point fixed on a main link (spec 3.2).

    Args:
        design: the arm; q: (2,) rad; body: 0 base, 1 upper arm, 2 forearm; p: (2,) m in the
            body's frame.
    Returns:
        (x (2,) m base frame, G (2, 2) = dx/dq, H (2, 2, 2)).
    """
    _check_design(design)
    q = _check_q(q)
    dt = q.dtype
    if isinstance(body, bool) or not isinstance(body, int | np.integer) or body not in (0, 1, 2):
        raise ValueError(f"body must be 0 (base), 1 (upper arm) or 2 (forearm), got {body!r}")
    p = real_array(p, "p", (2,)).astype(dt)
    K = jnp.asarray(K2, dt)
    z = jnp.zeros(2, dt)
    if body == 0:
        return p, jnp.zeros((2, 2), dt), jnp.zeros((2, 2, 2), dt)
    if body == 1:
        x = _rot(q[0]) @ p
        G = jnp.stack([K @ x, z], axis=1)
        H = jnp.zeros((2, 2, 2), dt).at[:, 0, 0].set(-x)
        return x, G, H
    if body == 2:
        E = design.l1 * jnp.stack([jnp.cos(q[0]), jnp.sin(q[0])])
        x = E + _rot(q[0] + q[1]) @ p
        G = jnp.stack([K @ x, K @ (x - E)], axis=1)
        H = jnp.stack(
            [jnp.stack([-x, -(x - E)], axis=1), jnp.stack([-(x - E), -(x - E)], axis=1)], axis=1
        )  # H[:, j, k]
        return x, G, H
    raise ValueError(f"body must be 0 (base), 1 (upper arm) or 2 (forearm), got {body}")


class LegKIC(NamedTuple):
    """Closed-form constraint KICs of one R-P-R leg (spec 3.3)."""

    length: jax.Array  # l (m)
    beta: jax.Array  # absolute cylinder angle (rad)
    psi: jax.Array  # cylinder angle relative to the proximal body (rad)
    g_l: jax.Array  # (2,) lever arms dl/dq (m)
    H_l: jax.Array  # (2, 2)
    g_psi: jax.Array  # (2,) dpsi/dq
    H_psi: jax.Array  # (2, 2)
    P: jax.Array  # (2,) pivot positions, base frame
    Q: jax.Array


def leg_kic(design: Design, q, leg: Leg) -> LegKIC:
    """Length, angle and their first- and second-order KICs of one leg (spec 3.3, closed form)."""
    _check_design(design)
    if not isinstance(leg, Leg):
        raise ValueError(f"leg must be a redundant_arm.Leg, got {type(leg).__name__}")
    q = _check_q(q)
    dt = q.dtype
    P, GP, HP = point_kic(design, q, leg.proximal, leg.P)
    Q, GQ, HQ = point_kic(design, q, leg.distal, leg.Q)
    w, Gw, Hw = Q - P, GQ - GP, HQ - HP
    l = indices_safe_norm(w)
    e = w / l
    ep = jnp.asarray(K2, dt) @ e
    g_l = e @ Gw
    g_b = (ep @ Gw) / l
    H_l = jnp.einsum("i,ijk->jk", e, Hw) + l * jnp.outer(g_b, g_b)
    H_b = (jnp.einsum("i,ijk->jk", ep, Hw) - (jnp.outer(g_l, g_b) + jnp.outer(g_b, g_l))) / l
    beta = jnp.arctan2(w[1], w[0])
    dalpha = jnp.array([float(leg.proximal >= 1), 0.0], dt)
    alpha = q[0] if leg.proximal >= 1 else jnp.zeros((), dt)
    return LegKIC(l, beta, beta - alpha, g_l, H_l, g_b - dalpha, H_b, P, Q)


def indices_safe_norm(w):
    """|w| with a finite gradient at 0 (returns a tiny positive number there)."""
    n2 = jnp.sum(w * w)
    ok = n2 > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, n2, 1.0)), jnp.finfo(w.dtype).tiny ** 0.5)


class ArmKIC(NamedTuple):
    """KICs of an arm at a posture with respect to q (see :func:`kic_all`)."""

    u: jax.Array  # (2,) hand position (m)
    J: jax.Array  # (2, 2) = G_q^u
    H_u: jax.Array  # (2, 2, 2) = H_qq^u
    lengths: jax.Array  # (N_A,) actuated coordinates (m, or rad for revolute actuators)
    G_A: jax.Array  # (N_A, 2) = G_q^A
    H_A: jax.Array  # (N_A, 2, 2) = H_qq^A
    phi: jax.Array  # (n_phi,) open-tree coordinates (theta1, theta2, psi_n, l_n of massive legs)
    G_phi: jax.Array  # (n_phi, 2)
    H_phi: jax.Array  # (n_phi, 2, 2)
    legs: tuple  # LegKIC per leg


def kic_all(design: Design, q) -> ArmKIC:
    """Hand, actuator and open-tree KICs with respect to q = (theta1, theta2) (spec 3.2-3.3)."""
    _check_design(design)
    q = _check_q(q)
    dt = q.dtype
    u, J, H_u = point_kic(design, q, 2, jnp.stack([design.l2, 0.0 * design.l2]))
    lk = tuple(leg_kic(design, q, leg) for leg in design.legs)
    if design.revolute:
        lengths, G_A, H_A = q, jnp.eye(2, dtype=dt), jnp.zeros((2, 2, 2), dt)
    else:
        lengths = jnp.stack([k.length for k in lk])
        G_A = jnp.stack([k.g_l for k in lk])
        H_A = jnp.stack([k.H_l for k in lk])
    phi, G, H = (
        [q[0], q[1]],
        [jnp.eye(2, dtype=dt)[0], jnp.eye(2, dtype=dt)[1]],
        [jnp.zeros((2, 2), dt)] * 2,
    )
    for leg, k in zip(design.legs, lk):
        if leg.massive:
            phi += [k.psi, k.length]
            G += [k.g_psi, k.g_l]
            H += [k.H_psi, k.H_l]
    return ArmKIC(u, J, H_u, lengths, G_A, H_A, jnp.stack(phi), jnp.stack(G), jnp.stack(H), lk)


def kic(design: Design, q):
    """(J = G_q^u (2, 2), H_qq^u (2, 2, 2), G_q^A (N_A, 2), H_qq^A (N_A, 2, 2)) at q."""
    _check_design(design)
    k = kic_all(design, q)
    return k.J, k.H_u, k.G_A, k.H_A


# ----------------------------------------------------------------------------- dynamics (spec 4)


def build(design: Design) -> jk.Model:
    """The open tree (spec 4.1) as a ``jaxkin.Model`` in the x-z plane (y -> z).

    Bodies: upper arm, forearm, then per massive leg a cylinder (revolute psi at P on the
    proximal body) and a rod (prismatic l along the cylinder). Coordinates phi as in
    :class:`ArmKIC`.
    """
    _check_design(design)
    z = jnp.zeros((), jnp.asarray(design.l1).dtype)
    joints = [
        jk.Joint("revolute", _AXIS, -1),
        jk.Joint("revolute", _AXIS, 0, origin=(design.l1, z, z)),
    ]
    bodies = [
        jk.Body(design.m1, com=(design.rc1, z, z), inertia=(z, design.I1, z)),
        jk.Body(design.m2, com=(design.rc2, z, z), inertia=(z, design.I2, z)),
    ]
    for leg in design.legs:
        if not leg.massive:
            continue
        parent = -1 if leg.proximal == 0 else 0
        joints.append(jk.Joint("revolute", _AXIS, parent, origin=(leg.P[0], z, leg.P[1])))
        bodies.append(jk.Body(leg.m_c, com=(leg.s_c, z, z), inertia=(z, leg.I_c, z)))
        joints.append(jk.Joint("prismatic", (1.0, 0.0, 0.0), len(joints) - 1))
        bodies.append(jk.Body(leg.m_r, com=(-leg.s_r, z, z), inertia=(z, leg.I_r, z)))
    g = design.gravity
    return jk.Model.from_tree(joints, bodies, gravity=(g[0], z, g[1]), dtype=z.dtype)


def _chart(design: Design, q, chart):
    """KICs of q, phi, hand and actuators with respect to the independent set (q or a leg pair)."""
    k = kic_all(design, q)
    if chart is None:
        return k
    i, j = _check_chart(design, chart)
    # spec 3.6: s = (l_i, l_j), G_s^q by the inverse set, every KIC by the chain rule
    Gs, Hs = _kic.inverse(k.G_A[jnp.array([i, j])], k.H_A[jnp.array([i, j])])
    J, H_u = _kic.chain_rule(k.J, k.H_u, Gs, Hs)
    G_A, H_A = _kic.chain_rule(k.G_A, k.H_A, Gs, Hs)
    G_phi, H_phi = _kic.chain_rule(k.G_phi, k.H_phi, Gs, Hs)
    return k._replace(J=J, H_u=H_u, G_A=G_A, H_A=H_A, G_phi=G_phi, H_phi=H_phi)


def _check_chart(design, chart):
    if design.revolute:
        raise ValueError(
            "chart: the serial arm with revolute actuators has no leg lengths; use chart=None"
        )
    try:
        i, j = (int(c) for c in chart)
    except (TypeError, ValueError):
        raise ValueError(
            f"chart must be None or a pair of actuator indices, got {chart!r}"
        ) from None
    n = len(design.legs)
    if not (0 <= i < n and 0 <= j < n and i != j):
        raise ValueError(f"chart must be two distinct actuator indices in [0, {n}), got {chart!r}")
    return i, j


def _dyn(design, k):
    model = build(design)
    I, P, tg = _kic.tree_arrays(model, k.phi)
    return _kic.embed(I, P, tg, k.G_phi, k.H_phi)


def dynamics(design: Design, q, chart=None):
    """Closed-chain dynamics in the independent coordinates (spec 4.1-4.2).

    Open-tree arrays from the RNEA (``jaxkin.kic.tree_arrays``), embedded by virtual work.

    Args:
        design: the arm; q: (2,) posture (rad); chart: None for q = (theta1, theta2) or a pair
            (i, j) of actuator indices: then the arrays are with respect to s = (l_i, l_j).
    Returns:
        (I* (2, 2), P* (2, 2, 2), tau_g (2,)): tau = I* qdd + qd^T P* qd + tau_g in the chart.
    """
    _check_design(design)
    return _dyn(design, _chart(design, q, chart))


def _guarded_inverse(J, H_u):
    """Inverse set of the hand KICs with a guard: (G_u^q, H_uu^q, ok)."""
    det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
    scale = jnp.sum(J * J)
    ok = jnp.abs(det) > SINGULAR_RTOL * scale
    Js = jnp.where(ok, J, jnp.eye(2, dtype=J.dtype))
    Gi, Hi = _kic.inverse(Js, jnp.where(ok, H_u, 0.0))
    return Gi, Hi, ok


def hand_dynamics(design: Design, q, chart=None):
    """Hand-space arrays (spec 4.3; source eq. 7-9).

    Returns:
        (I*_uu (2, 2) kg, P*_uuu (2, 2, 2) kg/m, T_u^g (2,) N, ok): T_u = I*_uu udd +
        ud^T P*_uuu ud + T_u^g (+ the force on the environment). ok is False at a hand
        singularity (arrays replaced by finite stand-ins).
    """
    _check_design(design)
    k = _chart(design, q, chart)
    Iq, Pq, tq = _dyn(design, k)
    Gi, Hi, ok = _guarded_inverse(k.J, k.H_u)
    Iu, Pu = _kic.transfer(Gi, Hi, Iq, Pq)
    return Iu, Pu, Gi.T @ tq, ok


def _distribution(design, G_A):
    """D = W_A^-1 G (G^T W_A^-1 G)^-1 (N_A, 2): min-W_A-norm T_A = D tau (spec 5), and validity."""
    WAi = inv_small(design.W_A.astype(G_A.dtype))
    WG = WAi @ G_A
    gram = G_A.T @ WG
    tr = jnp.trace(gram)
    det = gram[0, 0] * gram[1, 1] - gram[0, 1] * gram[1, 0]
    ok = det > SINGULAR_RTOL * tr * tr
    gram_s = jnp.where(ok, gram, jnp.eye(2, dtype=G_A.dtype))
    return WG @ inv_small(gram_s), ok


def actuator_loads(design: Design, q, chart=None):
    """Minimum-norm force distribution and gravity loads (spec 5; eq. 11-15 corrected).

    G_A^u = J (G^T W_A^-1 G)^-1 G^T W_A^-1 with G = G_q^A (J-free form, finite at hand
    singularities); tau_g_A = W_A^-1 G (G^T W_A^-1 G)^-1 tau_g_q. Chart-independent.

    Returns:
        (G_Au (2, N_A): T_A = G_Au^T T_u, tau_g_A (N_A,), valid (bool: Gram matrix regular)).
    """
    _check_design(design)
    k = _chart(design, q, chart)
    _, _, tq = _dyn(design, k)
    D, ok = _distribution(design, k.G_A)
    return (D @ k.J.T).T, D @ tq, ok


def _actuator(design, q, chart):
    k = _chart(design, q, chart)
    Iq, Pq, tq = _dyn(design, k)
    Gi, Hi, hand_ok = _guarded_inverse(k.J, k.H_u)
    Iu, Pu = _kic.transfer(Gi, Hi, Iq, Pq)
    D, ok = _distribution(design, k.G_A)
    G_Au = (D @ k.J.T).T
    return G_Au.T @ Iu, _kic.gdot(G_Au.T, Pu), D @ tq, G_Au, ok, hand_ok, k, Gi


def actuator_dynamics(design: Design, q, chart=None):
    """Actuator-space arrays (spec 4.4): T_A = I*_Au udd + ud^T P*_Auu ud + tau_g_A.

    Returns:
        (I*_Au (N_A, 2), P*_Auu (N_A, 2, 2), tau_g_A (N_A,), G_Au (2, N_A), valid, hand_ok).
    """
    _check_design(design)
    return _actuator(design, q, chart)[:6]


def capacities_detail(design: Design, q, chart=None) -> dict:
    """All three capability indices with per-actuator values, limiting actuators, directions.

    Returns a dict of arrays: ``load``, ``velocity``, ``acceleration``
    (:class:`jaxkin.indices.CapacityResult`), ``load_exact`` (zonogon inradius, spec 10-E7),
    ``tau_g_A``, ``G_Au``, ``valid`` (Gram matrix regular), ``hand_ok`` (J regular),
    ``lengths``, ``G_A`` (w.r.t. the chart).
    """
    _check_design(design)
    I_Au, P_Auu, tg, G_Au, ok, hand_ok, k, Gi = _actuator(design, q, chart)
    lim = limits(design).astype(tg.dtype)
    W = design.W.astype(tg.dtype)
    load = indices.load_capacity(G_Au, tg, lim, W, valid=ok)
    acc = indices.acceleration_capacity(I_Au, tg, lim, W, valid=ok & hand_ok)
    vel = indices.velocity_capacity(P_Auu, tg, lim, W, valid=ok & hand_ok)
    T_min, T_max, _, _ = indices.actuator_margins(tg, lim)
    exact, _ = indices.zonogon_load_capacity(k.G_A @ Gi, T_min, T_max, W, valid=ok & hand_ok)
    return dict(load=load, velocity=vel, acceleration=acc, load_exact=exact, tau_g_A=tg,
                G_Au=G_Au, valid=ok, hand_ok=hand_ok, lengths=k.lengths, G_A=k.G_A)  # fmt: skip


def capacities(design: Design, q):
    """(load N, velocity m/s, acceleration m/s^2) capability indices at q (spec 6; W from design)."""
    _check_design(design)
    d = capacities_detail(design, q)
    return d["load"].value, d["velocity"].value, d["acceleration"].value


# ----------------------------------------------------------------------------- sizing (spec 7)


def workspace_grid(design: Design, step_deg: float = 1.0, theta2_min_deg=None):
    """(n, 2) grid of postures over the design's workspace box, end points included (rad)."""
    _check_design(design)
    ws = np.asarray(design.workspace, float)
    if theta2_min_deg is not None:
        t2 = concrete(_scalar(theta2_min_deg, "theta2_min_deg"), float)
        if t2 is None or not np.isfinite(t2):
            raise ValueError(f"theta2_min_deg must be a finite number, got {theta2_min_deg!r}")
        ws = ws.copy()
        ws[1, 0] = np.deg2rad(t2)
    step = concrete(_scalar(step_deg, "step_deg"), float)
    if step is None or not (np.isfinite(step) and step > 0):
        raise ValueError(f"step_deg must be a finite number > 0, got {step_deg!r}")
    step_deg = float(step)
    axes = [np.deg2rad(np.arange(np.rad2deg(a), np.rad2deg(b) + 1e-9, step_deg)) for a, b in ws]
    t1, t2 = np.meshgrid(axes[0], axes[1], indexing="ij")
    return np.stack([t1.ravel(), t2.ravel()], axis=1)


def sizing_at(design: Design, q, F_req=100.0, V_req=1.0, A_req=2.0):
    """Per-posture required capacities (spec 7): dict of (N_A,) arrays gravity, load, vel_paper,
    vel_tight, acc (independent of the current limits)."""
    _check_design(design)
    F_req, V_req, A_req = _scalar(F_req, "F_req"), _scalar(V_req, "V_req"), _scalar(A_req, "A_req")
    I_Au, P_Auu, tg, G_Au, ok, hand_ok = actuator_dynamics(design, q)
    W = design.W.astype(tg.dtype)
    bad = ~(ok & hand_ok)
    out = dict(
        gravity=indices.size_gravity(tg),
        load=indices.size_load(G_Au, tg, F_req, W),
        vel_paper=indices.size_velocity(P_Auu, tg, V_req, W, "paper"),
        vel_tight=indices.size_velocity(P_Auu, tg, V_req, W, "tight"),
        acc=indices.size_acceleration(I_Au, tg, A_req, W),
    )
    return {k: jnp.where(bad, jnp.inf, v) for k, v in out.items()}


def size_actuators(design: Design, grid, F_req=100.0, V_req=1.0, A_req=2.0, mode="paper"):
    """Actuator sizes over a grid of postures (spec 7): max over q of the per-posture sizes.

    Args:
        design: the arm; grid: (n, 2) postures (rad), e.g. :func:`workspace_grid`.
        F_req (N), V_req (m/s), A_req (m/s^2): required performances; mode: "paper" | "tight"
            for the velocity criterion (both are returned; ``mode`` selects ``velocity``).
    Returns:
        dict name -> (sizes (N_A,), maximizing posture (N_A, 2)) for gravity, load, vel_paper,
        vel_tight, acc and velocity (= vel_<mode>). Evaluated with ``jax.vmap``; call it outside
        ``jit`` or inside, as you like.
    """
    _check_design(design)
    if mode not in indices.SIZING_VELOCITY_MODES:
        raise ValueError(f"mode must be one of {indices.SIZING_VELOCITY_MODES}, got {mode!r}")
    grid = real_array(grid, "grid")
    if grid.ndim != 2 or grid.shape[1] != 2:
        raise ValueError(f"grid must have shape (n, 2) of postures, got {grid.shape}")
    per = jax.vmap(lambda q: sizing_at(design, q, F_req, V_req, A_req))(grid)
    out = {}
    for key, v in per.items():
        n = jnp.argmax(v, axis=0)
        out[key] = (jnp.max(v, axis=0), grid[n])
    out["velocity"] = out[f"vel_{mode}"]
    return out


# ----------------------------------------------------------------------------- serial capacity


def equivalent_lever(legs, workspace, l1: float = 1.10, step_deg: float = 1.0):
    """Largest mono-articular lever per joint over the workspace grid (spec 2.4), (2,) m.

    r_1 over the legs base -> upper arm, r_2 over the legs upper arm -> forearm, each the max of
    |dl/dtheta_j| on the grid. Computed with NumPy from concrete geometry.
    """
    if not isinstance(legs, tuple | list) or not all(isinstance(g, Leg) for g in legs):
        raise ValueError(f"legs must be a tuple of redundant_arm.Leg, got {legs!r}")
    ws = concrete(real_array(workspace, "workspace"), float)
    if ws is None or ws.shape != (2, 2) or not np.all(np.isfinite(ws)):
        raise ValueError(
            "workspace must be a concrete finite (2, 2) box [[theta1 lo, hi], [theta2 lo, hi]] "
            f"(rad), got {workspace!r}"
        )
    l1 = concrete(_scalar(l1, "l1"), float)
    if l1 is None or not np.isfinite(l1):
        raise ValueError(f"l1 must be a finite length in m, got {l1!r}")
    step = concrete(_scalar(step_deg, "step_deg"), float)
    if step is None or not (np.isfinite(step) and step > 0):
        raise ValueError(f"step_deg must be a finite number > 0, got {step_deg!r}")
    step_deg = float(step)
    axes = [np.deg2rad(np.arange(np.rad2deg(a), np.rad2deg(b) + 1e-9, step_deg)) for a, b in ws]
    r = [0.0, 0.0]
    for leg in legs:
        P, Q = np.asarray(leg.P, float), np.asarray(leg.Q, float)
        if leg.proximal == 0 and leg.distal == 1:
            t = axes[0]
            Qw = np.stack(
                [np.cos(t) * Q[0] - np.sin(t) * Q[1], np.sin(t) * Q[0] + np.cos(t) * Q[1]], 1
            )
            w = Qw - P
            lev = (P[0] * Qw[:, 1] - P[1] * Qw[:, 0]) / np.linalg.norm(w, axis=1)  # (P x Q)/l
            r[0] = max(r[0], float(np.abs(lev).max()))
        elif leg.proximal == 1 and leg.distal == 2:
            # relative to the elbow, Q - E turns with theta2 only (upper-arm frame)
            t = axes[1]
            Pe = P - np.array([l1, 0.0])  # P relative to the elbow, upper-arm frame
            Qe = np.stack(
                [np.cos(t) * Q[0] - np.sin(t) * Q[1], np.sin(t) * Q[0] + np.cos(t) * Q[1]], 1
            )
            w = Qe - Pe
            lev = (Pe[0] * Qe[:, 1] - Pe[1] * Qe[:, 0]) / np.linalg.norm(w, axis=1)
            r[1] = max(r[1], float(np.abs(lev).max()))
    return np.array(r)
