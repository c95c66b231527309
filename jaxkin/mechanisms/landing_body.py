"""Planar four-link human-body model for landing (upper body, thigh, calf, foot).

The body moves in the sagittal x-z plane (x forward, z up, ground z = 0). Angles are measured
counter-clockwise (CCW) from +x towards +z; a positive planar moment is CCW. In jaxkin's 3-D types
a CCW rotation in the x-z plane is a rotation about -y, so every revolute joint here has the axis
(0, -1, 0) and a CCW planar moment M is the world moment vector (0, -M, 0).

Floating-base coordinates (phase 1, spec section 1):
``q = (x0, z0, phi0, theta1, theta2, theta3)``: the top point of the upper body, the absolute
direction of the upper-body axis (top -> hip), then the relative hip, knee and ankle angles. Link
directions are ``psi_ub = phi0``, ``psi_th = phi0 + theta1``, ``psi_ca = psi_th + theta2``,
``psi_ft = psi_ca + theta3``. The first three coordinates are passive, the last three actuated.

Dynamics are those of a generic :class:`jaxkin.Model` (prismatic x, prismatic z, revolute y for the
floating base, then hip, knee, ankle): ``jk.mass_matrix`` and ``jk.rnea``, nothing re-derived.

Two fixed-base chains are provided for the contact phases (spec section 2): the phase-2 *toe
chain* (a revolute pivot at the toe, then ankle, knee, hip; coordinates
``phi = (psi_ft + pi, -theta3, -theta2, -theta1)``, the absolute direction toe -> ankle and the
relative angles of the reversed chain) and the phase-3/4 *ankle chain* with the foot flat on the
ground (``phi = (psi_ca + pi, -theta2, -theta1)``). Their bodies are the same links traversed
from the ground, so each COM sits at ``(1 - c) l`` from the new proximal end. Their planar
kinematics in closed form (:func:`chain_points`) and the maps between chain and floating-base
coordinates (:func:`q_to_toe_chain`, :func:`toe_chain_to_q`, :func:`q_to_ankle_chain`,
:func:`ankle_chain_to_q`) serve the landing simulation (``zmp.landing``).

References:
    B. R. So, B.-J. Yi, W. Kim, "Landing motion analysis of human-body model considering impact
    and ZMP condition", 2005 (eq. 1-3: the toe position).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

import jaxkin as jk
from jaxkin.numerics import concrete, real_array

__all__ = [
    "Design",
    "POSTURES",
    "LINKS",
    "build",
    "posture",
    "posture_angles",
    "link_directions",
    "joint_points",
    "toe_position",
    "heel_position",
    "center_of_mass",
    "mass_matrix",
    "inverse_dynamics",
    "toe_jacobian",
    "heel_jacobian",
    "foot_jacobian",
    "toe_chain",
    "ankle_chain",
    "CHAIN_LINKS",
    "chain_points",
    "q_to_toe_chain",
    "toe_chain_to_q",
    "q_to_ankle_chain",
    "ankle_chain_to_q",
    "planar_wrench",
    "PASSIVE",
    "ACTUATED",
]

LINKS = ("upper_body", "thigh", "calf", "foot")
# touchdown postures (trunk lean, hip flexion, knee flexion, foot pitch), degrees [choice]
POSTURES = {"straight": (0.0, 5.0, 5.0, 30.0), "bent": (20.0, 45.0, 70.0, 30.0)}
# coordinate masks over q: the floating base is passive, hip/knee/ankle actuated
PASSIVE = (True, True, True, False, False, False)
ACTUATED = tuple(not p for p in PASSIVE)
# the links of the contact chains, in chain order from the ground (indices into LINKS)
CHAIN_LINKS = {"toe": (3, 2, 1, 0), "ankle": (2, 1, 0)}
_AXIS = (0.0, -1.0, 0.0)  # CCW in the x-z plane


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Design:
    """Segment parameters, order (upper body, thigh, calf, foot); SI units.

    Attributes:
        length: (4,) m, link lengths (foot: ankle/heel to toe).
        mass: (4,) kg (thigh, calf, foot: both legs lumped).
        inertia: (4,) kg m^2, about each COM, in the sagittal plane.
        com_fraction: (4,) COM position along each link from its proximal end (top point, hip,
            knee, ankle), as a fraction of its length [choice: 0.5].
        gravity: m/s^2, magnitude along -z.
    """

    length: jax.Array
    mass: jax.Array
    inertia: jax.Array
    com_fraction: jax.Array
    gravity: jax.Array

    @staticmethod
    def paper(com_fraction=0.5) -> Design:
        """The source's table (So, Yi, Kim 2005); COM fractions are a [choice] (default 0.5)."""
        return Design(
            length=jnp.asarray([0.5184, 0.441, 0.4428, 0.2]),
            mass=jnp.asarray([34.00, 14.0013, 6.0225, 1.2]),
            inertia=jnp.asarray([0.3004, 0.1306, 0.0554, 0.0027]),
            com_fraction=jnp.broadcast_to(jnp.asarray(com_fraction, dtype=float), (4,)),
            gravity=jnp.asarray(9.81),
        )

    def astype(self, dtype) -> Design:
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), self)


def _check_design(design: Design):
    if not isinstance(design, Design):
        raise ValueError(f"design must be a landing_body.Design, got {type(design).__name__}")
    for name in ("length", "mass", "inertia", "com_fraction"):
        if jnp.shape(getattr(design, name)) != (4,):
            raise ValueError(
                f"design.{name} must have shape (4,) (upper body, thigh, calf, foot), "
                f"got {jnp.shape(getattr(design, name))}"
            )
    lengths = concrete(design.length)
    if lengths is None:  # traced: checked at run time only through the model
        return
    if np.any(lengths <= 0):
        raise ValueError(f"design.length must be positive, got {lengths.tolist()}")


def _check_q(q, n=6, name="q"):
    q = real_array(q, name)
    if q.shape != (n,):
        raise ValueError(
            f"{name} must have shape ({n},) (no batch axis: use jax.vmap), got {q.shape}"
        )
    return q


def _link_body(design: Design, k: int, reversed_: bool):
    """jk.Body of link k with its COM on the body x axis (from the chain's proximal end)."""
    c = design.com_fraction[k]
    frac = 1.0 - c if reversed_ else c
    Ik = design.inertia[k]
    zero = jnp.zeros_like(Ik)
    return jk.Body(
        mass=design.mass[k],
        com=jnp.stack([frac * design.length[k], zero, zero]),
        inertia=jnp.stack([Ik, Ik, Ik]),
        name=LINKS[k],
    )


def _gravity(design: Design):
    g = jnp.asarray(design.gravity)
    z = jnp.zeros_like(g)
    return jnp.stack([z, z, -g])


def build(design: Design) -> jk.Model:
    """The floating-base model: bodies (x slider, z slider, upper body, thigh, calf, foot).

    Args:
        design: the segment parameters.
    Returns:
        A 6-body jk.Model whose coordinates are ``q = (x0, z0, phi0, theta1, theta2, theta3)``.
        Bodies 0 and 1 are massless sliders; body 5 (foot) carries the toe at (l_ft, 0, 0) and
        the heel (= ankle) at its origin.
    """
    _check_design(design)
    L = design.length
    z = jnp.zeros_like(L[0])
    joints = [
        jk.Joint("prismatic", (1.0, 0.0, 0.0), -1, name="x0"),
        jk.Joint("prismatic", (0.0, 0.0, 1.0), 0, name="z0"),
        jk.Joint("revolute", _AXIS, 1, name="phi0"),
        jk.Joint("revolute", _AXIS, 2, origin=jnp.stack([L[0], z, z]), name="hip"),
        jk.Joint("revolute", _AXIS, 3, origin=jnp.stack([L[1], z, z]), name="knee"),
        jk.Joint("revolute", _AXIS, 4, origin=jnp.stack([L[2], z, z]), name="ankle"),
    ]
    bodies = [jk.Body(0.0, name="x_slider"), jk.Body(0.0, name="z_slider")]
    bodies += [_link_body(design, k, False) for k in range(4)]
    return jk.Model.from_tree(
        joints, bodies, gravity=_gravity(design), dtype=jnp.asarray(design.length).dtype
    )


def toe_chain(design: Design, toe=(0.0, 0.0)) -> jk.Model:
    """The phase-2 chain: pivot at the toe, then ankle, knee, hip (bodies foot, calf, thigh, ub).

    Args:
        design: the segment parameters.
        toe: (2,) m, the toe's (x, z) on the ground.
    Returns:
        A 4-body fixed-base jk.Model, coordinates ``phi = (psi_ft + pi, -theta3, -theta2,
        -theta1)``; the top point is body 3's point (l_ub, 0, 0).
    """
    _check_design(design)
    L = design.length
    toe = real_array(toe, "toe", (2,)).astype(L.dtype)
    z = jnp.zeros_like(L[0])
    joints = [
        jk.Joint("revolute", _AXIS, -1, origin=jnp.stack([toe[0], z, toe[1]]), name="toe"),
        jk.Joint("revolute", _AXIS, 0, origin=jnp.stack([L[3], z, z]), name="ankle"),
        jk.Joint("revolute", _AXIS, 1, origin=jnp.stack([L[2], z, z]), name="knee"),
        jk.Joint("revolute", _AXIS, 2, origin=jnp.stack([L[1], z, z]), name="hip"),
    ]
    bodies = [_link_body(design, k, True) for k in (3, 2, 1, 0)]
    return jk.Model.from_tree(
        joints,
        bodies,
        gravity=_gravity(design),
        dtype=jnp.asarray(design.length).dtype,
        planar=True,
    )


def ankle_chain(design: Design, ankle=(0.0, 0.0)) -> jk.Model:
    """The phase-3/4 chain with the foot flat and fixed: ankle, knee, hip (bodies calf, thigh, ub).

    Args:
        design: the segment parameters.
        ankle: (2,) m, the ankle's (x, z) (on the ground: the heel is the ankle point).
    Returns:
        A 3-body fixed-base jk.Model, coordinates ``phi = (psi_ca + pi, -theta2, -theta1)``; the
        top point is body 2's point (l_ub, 0, 0). The fixed foot is not a body of this model.
    """
    _check_design(design)
    L = design.length
    ankle = real_array(ankle, "ankle", (2,)).astype(L.dtype)
    z = jnp.zeros_like(L[0])
    joints = [
        jk.Joint("revolute", _AXIS, -1, origin=jnp.stack([ankle[0], z, ankle[1]]), name="ankle"),
        jk.Joint("revolute", _AXIS, 0, origin=jnp.stack([L[2], z, z]), name="knee"),
        jk.Joint("revolute", _AXIS, 1, origin=jnp.stack([L[1], z, z]), name="hip"),
    ]
    bodies = [_link_body(design, k, True) for k in (2, 1, 0)]
    return jk.Model.from_tree(
        joints,
        bodies,
        gravity=_gravity(design),
        dtype=jnp.asarray(design.length).dtype,
        planar=True,
    )


def posture_angles(name_or_angles, dtype=None):
    """(lambda, h, k, beta) in rad from a posture name or a (4,) array of angles in rad.

    Raises:
        ValueError: unknown name (the message lists the names) or a wrong shape.
    """
    if isinstance(name_or_angles, str):
        if name_or_angles not in POSTURES:
            raise ValueError(
                f"name_or_angles: unknown posture {name_or_angles!r}; "
                f"named postures: {', '.join(sorted(POSTURES))}"
            )
        return jnp.deg2rad(jnp.asarray(POSTURES[name_or_angles], dtype=dtype))
    a = real_array(name_or_angles, "name_or_angles")
    a = a if dtype is None else a.astype(dtype)
    if a.shape != (4,):
        raise ValueError(
            "name_or_angles must be a posture name or (4,) angles (trunk lean, hip flexion, "
            f"knee flexion, foot pitch) in rad, got shape {a.shape}"
        )
    return a


def posture(design: Design, name_or_angles, dtype=None):
    """Touchdown configuration with the toe at the origin.

    Args:
        design: the segment parameters.
        name_or_angles: "straight", "bent", or (4,) angles (trunk lean lambda, hip flexion h,
            knee flexion k, foot pitch beta), rad: psi_ub = -pi/2 - lambda,
            psi_th = psi_ub + lambda + h, psi_ca = psi_th - k, psi_ft = -beta.
    Returns:
        q (6,) = (x0, z0, phi0, theta1, theta2, theta3), m and rad.
    Raises:
        ValueError: an unknown posture name (listing the names) or a wrong shape.
    """
    _check_design(design)
    dtype = dtype or jnp.asarray(design.length).dtype
    lam, h, k, beta = posture_angles(name_or_angles, dtype)
    psi_ub = -jnp.pi / 2 - lam
    psi_th = psi_ub + lam + h
    psi_ca = psi_th - k
    psi_ft = -beta
    psi = jnp.stack([psi_ub, psi_th, psi_ca, psi_ft])
    L = design.length.astype(psi.dtype)
    # eq. (1-2) solved for (x0, z0) with the toe at the origin
    x0 = -jnp.sum(L * jnp.cos(psi))
    z0 = -jnp.sum(L * jnp.sin(psi))
    return jnp.stack([x0, z0, psi_ub, psi_th - psi_ub, psi_ca - psi_th, psi_ft - psi_ca])


def link_directions(q):
    """psi (4,): absolute CCW directions of (upper body, thigh, calf, foot), rad."""
    q = _check_q(q)
    return jnp.cumsum(q[2:])


def joint_points(design: Design, q):
    """(5, 2) (x, z) of the top point, hip, knee, ankle (= heel) and toe, m, world frame."""
    q = _check_q(q)
    R, p = jk.forward_kinematics(build(design), q)
    toe = p[5] + R[5] @ jnp.stack([design.length[3], 0.0 * q[0], 0.0 * q[0]])
    pts = jnp.concatenate([p[2:6], toe[None]], axis=0)
    return pts[:, jnp.array([0, 2])]


def toe_position(design: Design, q):
    """(x_I, z_I) of the toe (m, world), source eq. (1-2)."""
    return jk.point_position(build(design), _check_q(q), 5, _toe_point(design))[jnp.array([0, 2])]


def heel_position(design: Design, q):
    """(x, z) of the heel (= ankle point), m, world."""
    return jk.point_position(build(design), _check_q(q), 5, (0.0, 0.0, 0.0))[jnp.array([0, 2])]


def _toe_point(design):
    z = jnp.zeros_like(design.length[3])
    return jnp.stack([design.length[3], z, z])


def center_of_mass(design: Design, q):
    """(x, z) of the whole body's COM, m, world."""
    _, c = jk.center_of_mass(build(design), _check_q(q))
    return c[jnp.array([0, 2])]


def mass_matrix(design: Design, q):
    """Floating-base joint-space inertia M(q) (6, 6) by jk.mass_matrix (CRBA)."""
    return jk.mass_matrix(build(design), _check_q(q))


def inverse_dynamics(design: Design, q, qd, qdd, f_ext=None):
    """M q'' + C + G - J^T f_ext (6,) by jk.rnea (generalized forces: N, N, N m, N m x3)."""
    return jk.rnea(
        build(design), _check_q(q), _check_q(qd, name="qd"), _check_q(qdd, name="qdd"), f_ext
    )


def toe_jacobian(design: Design, q):
    """J_I (2, 6): (xdot_I, zdot_I) = J_I qdot, world frame."""
    J = jk.point_jacobian(build(design), _check_q(q), 5, _toe_point(design))
    return J[jnp.array([0, 2])]


def heel_jacobian(design: Design, q):
    """(2, 6): the heel's (= ankle's) planar velocity Jacobian, world frame."""
    J = jk.point_jacobian(build(design), _check_q(q), 5, (0.0, 0.0, 0.0))
    return J[jnp.array([0, 2])]


def foot_jacobian(design: Design, q, point: str = "heel"):
    """(3, 6): the foot's planar twist (xdot, zdot of ``point``, psidot_ft CCW), world frame.

    Args:
        point: "heel" (default; the ankle) or "toe": where the linear rows are taken.
    """
    q = _check_q(q)
    model = build(design)
    if point == "heel":
        pt = (0.0, 0.0, 0.0)
    elif point == "toe":
        pt = _toe_point(design)
    else:
        raise ValueError(f"point must be 'heel' or 'toe', got {point!r}")
    Jv = jk.point_jacobian(model, q, 5, pt)
    Jw = jk.body_jacobian(model, q, 5)[:3]
    return jnp.stack([Jv[0], Jv[2], -Jw[1]])


def planar_wrench(w):
    """A (..., 6) jaxkin wrench [moment; force] as the planar (..., 3) (F_x, F_z, M_ccw)."""
    w = real_array(w, "w")
    if w.ndim == 0 or w.shape[-1] != 6:
        raise ValueError(f"w must be a (..., 6) spatial wrench [moment; force], got {w.shape}")
    return jnp.stack([w[..., 3], w[..., 5], -w[..., 1]], axis=-1)


# ---------------------------------------------------------------- chain coordinate maps


def q_to_toe_chain(q):
    """phi (4,) of :func:`toe_chain` from q (6,): (psi_ft + pi, -theta3, -theta2, -theta1).

    The map is linear in the angles; apply it to qdot / qddot as well (the toe fixed).
    """
    q = _check_q(q)
    psi_ft = jnp.sum(q[2:])
    return jnp.stack([psi_ft + jnp.pi, -q[5], -q[4], -q[3]])


def chain_points(design: Design, kind: str, phi, root=(0.0, 0.0)):
    """Closed-form planar forward kinematics of a contact chain (:func:`toe_chain`, :func:`ankle_chain`).

    Link k of the chain (order :data:`CHAIN_LINKS`) has the absolute direction
    ``psi_k = phi_0 + ... + phi_k`` and runs from its proximal joint ``j_k`` to
    ``j_k + l_k (cos psi_k, sin psi_k)``; its COM sits at the fraction ``1 - c_k`` of its length
    from that joint (the link is traversed from its distal end). The same points as
    ``jk.forward_kinematics`` of the chain model, in closed form so that their derivatives stay
    small inside a time loop.

    Args:
        design: the segment parameters.
        kind: "toe" (phi (4,)) or "ankle" (phi (3,)).
        phi: (K,) chain coordinates, rad.
        root: (2,) m, the root joint's (x, z) (the toe or the ankle), world frame.
    Returns:
        (2 + 2K,): the top point (x, z), then the link COM x (K,) and z (K,), m, world frame.
    Raises:
        ValueError: an unknown ``kind`` or a wrong shape of ``phi``.
    """
    _check_design(design)
    if not isinstance(kind, str) or kind not in CHAIN_LINKS:
        raise ValueError(f"kind must be one of {sorted(CHAIN_LINKS)}, got {kind!r}")
    idx = jnp.array(CHAIN_LINKS[kind])
    phi = _check_q(phi, len(CHAIN_LINKS[kind]), "phi")
    length = design.length[idx]
    frac = 1.0 - design.com_fraction[idx]
    root = real_array(root, "root", (2,)).astype(design.length.dtype)
    psi = jnp.cumsum(phi)
    lx, lz = length * jnp.cos(psi), length * jnp.sin(psi)
    jx = root[0] + jnp.cumsum(lx) - lx  # proximal joint of each link
    jz = root[1] + jnp.cumsum(lz) - lz
    comx = jx + frac * lx
    comz = jz + frac * lz
    top = jnp.stack([jx[-1] + lx[-1], jz[-1] + lz[-1]])
    return jnp.concatenate([top, comx, comz])


def toe_chain_to_q(design: Design, phi, toe=(0.0, 0.0)):
    """q (6,) from the toe-chain coordinates phi (4,) and the toe's (x, z) (m).

    The inverse of :func:`q_to_toe_chain` with the top point from :func:`chain_points`:
    ``phi = (psi_ft + pi, -theta3, -theta2, -theta1)``, ``phi0 = sum(phi) - pi``.
    """
    _check_design(design)
    phi = _check_q(phi, 4, "phi")
    toe = real_array(toe, "toe", (2,))
    top = chain_points(design, "toe", phi, toe)[0:2]
    phi0 = jnp.sum(phi) - jnp.pi
    return jnp.stack([top[0], top[1], phi0, -phi[3], -phi[2], -phi[1]])


def q_to_ankle_chain(q):
    """phi (3,) of :func:`ankle_chain` from q (6,): (psi_ca + pi, -theta2, -theta1)."""
    q = _check_q(q)
    psi_ca = jnp.sum(q[2:5])
    return jnp.stack([psi_ca + jnp.pi, -q[4], -q[3]])


def ankle_chain_to_q(design: Design, phi, ankle=(0.0, 0.0), psi_ft=0.0):
    """q (6,) from the ankle-chain coordinates phi (3,), the ankle's (x, z) and the foot angle.

    The inverse of :func:`q_to_ankle_chain` for a foot at the absolute angle ``psi_ft`` (rad;
    0: flat): ``phi = (psi_ca + pi, -theta2, -theta1)``, ``theta3 = psi_ft - psi_ca``.
    """
    _check_design(design)
    phi = _check_q(phi, 3, "phi")
    ankle = real_array(ankle, "ankle", (2,))
    psi_ft = real_array(psi_ft, "psi_ft", ())
    top = chain_points(design, "ankle", phi, ankle)[0:2]
    phi0 = jnp.sum(phi) - jnp.pi
    psi_ca = phi[0] - jnp.pi
    return jnp.stack([top[0], top[1], phi0, -phi[2], -phi[1], psi_ft - psi_ca])
