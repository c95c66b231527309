"""Spherical 3-DOF parallel module (Cox-Tesar type, three R-R-R dyads): kinematics and dynamics.

A fixed base, a top plate and three identical dyads; all nine revolute axes meet at the centre
O, so the plate pose is a rotation matrix ``R = [n o a]`` (plate frame in the world frame G).
The actuated inputs are the three base joints ``theta1^(m)``. Conventions (spec sections 1-3):

* World frame G: Z up, X along Z x s1^(1); plate frame t = (n, o, a), home pose R = I.
* Twist angles alpha0 (base cone about -Z), alpha1 (s1-s2), alpha2 (s2-s3), alpha3 (plate cone
  about a); dyad placement angles gamma = (0, 2 pi/3, 4 pi/3).
* Joint angles follow Craig's modified DH table of the spec (section 2.3); ``ik`` returns
  ``theta[m] = (theta1, theta2, theta3)`` of dyad m, each in (-pi, pi].
* Working modes: ``sigma_m = sign(D_m)``, ``D_m = (s1 x s2) . s3``; the +arccos root of the
  closure equation is sigma = +1. ``branch`` is either an int 0..7 or an explicit tuple
  ``(s1, s2, s3)`` of +-1. Mapping: bit m of the int (m = 0, 1, 2 for dyads 1, 2, 3) set means
  sigma_m = -1, i.e. ``sigma_m = 1 - 2 * ((branch >> m) & 1)``::

      0 (+,+,+)  1 (-,+,+)  2 (+,-,+)  3 (-,-,+)  4 (+,+,-)  5 (-,+,-)  6 (+,-,-)  7 (-,-,-)

  0 is the 3-fold symmetric assembly, 7 its mirror image.
* Velocities: ``theta1_dot = G omega`` with omega the plate angular velocity in G
  (``R_dot = hat(omega) R``); torques and wrenches in G unless a name says plate frame.

Implementation notes. The middle axis s2 used by ``jacobian``/``input_torques`` is built from
s1 and s3 directly (s2 = a s1 + b s3 + c s1 x s3, with c fixed by the working mode), which needs
no trigonometric function; ``ik`` evaluates the closed forms of the spec (atan2/arccos). The
inverse of A (rows s2 x s3) is written with cross products (closed form, no generic solve).
Every sqrt/arccos/division is guarded, so values and gradients stay finite at singular and
unreachable poses, where ``valid`` flags the result. ``fk`` (all assembly modes) uses the
quaternion-quadric Macaulay null-space method; it calls ``jnp.linalg.eig`` and therefore
runs on CPU only (no reverse-mode derivative through it: use ``fk_track`` to differentiate
a chosen solution).

References:
    S.-P. Kim, Kinematic and dynamic analysis of a spherical three degree of freedom joint
    rehabilitation exercise equipment (2009, in Korean): eqs. 2-30 ("paper eq. N").
    jaxkin design spec ``spherical_module.md`` (corrections of section 12).
    R. I. Alizade, N. R. Tagiyev, J. Duffy, A forward and reverse displacement analysis of an
    in-parallel spherical manipulator, Mech. Mach. Theory 29 (1994).
    C. Gosselin, J. Angeles, The optimum kinematic design of a spherical three-degree-of-freedom
    parallel manipulator, J. Mech. Transm. Autom. Des. 111 (1989).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin import closure, spatial
from jaxkin.numerics import concrete, guard, real_array, safe_sqrt, svdvals

__all__ = [
    "Design",
    "Subject",
    "BRANCHES",
    "STANDARD_GRAVITY",
    "branch_sigma",
    "base_rotations",
    "base_axes",
    "plate_axes_local",
    "plate_axes",
    "joint_axes",
    "dyad_rotations",
    "ik",
    "ik_half_angle",
    "jacobian_factors",
    "jacobian",
    "jacobian_inverse",
    "singularity_measures",
    "hessians",
    "joint_accel",
    "dyad_joint_rates",
    "friction_plate_torque",
    "plate_wrenches",
    "input_torques",
    "input_torque_parts",
    "damper_subject_torque",
    "plate_from_axes",
    "plate_from_two_axes",
    "fk_substituted",
    "select_by_theta13",
    "fk_residual",
    "fk_track",
    "fk",
    "fk_details",
]

STANDARD_GRAVITY = 9.80665  # m/s^2; spec section 8 item 5 (reproduces the paper's numbers)

# branch int b -> sigma: bit m set means sigma_m = -1 (see module docstring)
BRANCHES = tuple(tuple(1 - 2 * ((b >> m) & 1) for m in range(3)) for b in range(8))


# ----------------------------------------------------------------------------- data


@functools.partial(
    jax.tree_util.register_dataclass,
    data_fields=["alpha0", "alpha1", "alpha2", "alpha3", "gamma"],
    meta_fields=[],
)
@dataclasses.dataclass(frozen=True)
class Design:
    """Architecture of the module (angles in rad).

    Args:
        alpha0: angle between each base axis s1 and -Z (base cone half-angle).
        alpha1: arc of the proximal link, s1 . s2 = cos(alpha1); sin(alpha1) != 0.
        alpha2: arc of the distal link, s2 . s3 = cos(alpha2); sin(alpha2) != 0.
        alpha3: angle between each plate axis s3 and the plate normal a, 0 < alpha3 < pi/2.
        gamma: (3,) placement angles of the dyads about Z. The plate-orientation formulas of
            paper eq. 18 and the triad constant k3 assume the 120 deg spacing.
    """

    alpha0: float = math.pi / 4
    alpha1: float = math.pi / 2
    alpha2: float = math.pi / 2
    alpha3: float = math.pi / 4
    gamma: tuple = (0.0, 2 * math.pi / 3, 4 * math.pi / 3)

    @classmethod
    def paper(cls) -> Design:
        """The source's architecture: alpha0 = alpha3 = pi/4, alpha1 = alpha2 = pi/2."""
        return cls()


@functools.partial(
    jax.tree_util.register_dataclass,
    data_fields=["mass", "com_height", "Ixx", "Iyy", "Izz", "height"],
    meta_fields=[],
)
@dataclasses.dataclass(frozen=True)
class Subject:
    """The subject standing on the plate (rigid, one body), SI units.

    Args:
        mass: kg.
        com_height: centre-of-mass height above the soles h (m).
        Ixx, Iyy, Izz: principal inertias about the centre of mass (kg m^2) about the plate
            axes n (medio-lateral, pitch), o (anterior-posterior, roll), a (vertical).
        height: body height (m), context only.
    """

    mass: float = 68.4
    com_height: float = 0.903
    Ixx: float = 9.63
    Iyy: float = 10.13
    Izz: float = 0.86
    height: float = 1.661

    @classmethod
    def paper(cls) -> Subject:
        """Korean adult male in his 50s, paper Table 2."""
        return cls()


# ----------------------------------------------------------------------------- checks


def _check_design(design):
    if not isinstance(design, Design):
        raise ValueError(f"design must be a spherical_module.Design, got {type(design).__name__}")
    for name in ("alpha1", "alpha2"):
        v = concrete(getattr(design, name), float)
        if v is not None and np.any(np.abs(np.sin(v)) < 1e-9):
            raise ValueError(f"design.{name} must have sin({name}) != 0, got {float(np.max(v))!r}")
    v = concrete(design.alpha3, float)
    if v is not None and np.any((v <= 0) | (v >= math.pi / 2)):
        raise ValueError(f"design.alpha3 must satisfy 0 < alpha3 < pi/2, got {v!r}")
    v = concrete(design.alpha0, float)
    if v is not None and np.any((v <= 0) | (v >= math.pi)):
        raise ValueError(f"design.alpha0 must satisfy 0 < alpha0 < pi, got {v!r}")
    if len(design.gamma) != 3:
        raise ValueError(f"design.gamma must have 3 entries, got {len(design.gamma)}")


def _check_shape(name, x, shape):
    try:
        sh = jnp.shape(x) if x is not None and not isinstance(x, str | bytes) else None
    except (TypeError, ValueError):
        sh = None
    if sh != shape:
        raise ValueError(f"{name} must have shape {shape}, got {sh if sh is not None else x!r}")
    real_array(x, name, shape)  # the dtype: real (complex, strings, objects named)


def branch_sigma(branch) -> tuple[int, int, int]:
    """The working-mode signs (sigma1, sigma2, sigma3) of ``branch`` (int 0..7 or a +-1 tuple)."""
    if isinstance(branch, bool):
        raise ValueError(f"branch must be an int 0..7 or a tuple of three +-1, got {branch!r}")
    if isinstance(branch, int | np.integer):
        if not 0 <= int(branch) <= 7:
            raise ValueError(f"branch must be an int 0..7 or a tuple of three +-1, got {branch!r}")
        return BRANCHES[int(branch)]
    if isinstance(branch, tuple | list) and len(branch) == 3:
        if all(not isinstance(s, bool) and s in (1, -1) for s in branch):
            return tuple(int(s) for s in branch)
    raise ValueError(f"branch must be an int 0..7 or a tuple of three +-1, got {branch!r}")


def _tiny(dtype):
    return float(jnp.finfo(dtype).eps)


def _dtype(*xs):
    return jnp.result_type(*[jnp.asarray(x) for x in xs], float)


def _safe_arccos(x, tiny):
    inside = jnp.abs(x) < 1.0 - tiny
    return jnp.where(inside, jnp.arccos(jnp.where(inside, x, 0.0)), jnp.where(x > 0, 0.0, jnp.pi))


def _safe_atan2(y, x, tiny):
    ok = y * y + x * x > tiny * tiny
    return jnp.arctan2(jnp.where(ok, y, 0.0), jnp.where(ok, x, 1.0))


def _wrap(a):
    return jnp.mod(a + jnp.pi, 2 * jnp.pi) - jnp.pi


def _rows(*vs):
    return jnp.stack(vs)


# ----------------------------------------------------------------------------- geometry


def base_rotations(design):
    """^G R_b^(m) = Rz(gamma_m) Rx(pi - alpha0) for m = 1..3 (spec 2.3). Returns (3, 3, 3)."""
    _check_design(design)
    Rx = spatial.rotx(jnp.pi - design.alpha0)
    return jnp.stack([spatial.rotz(g) @ Rx for g in design.gamma])


def base_axes(design):
    """Input axes s1^(m) = Rz(gamma_m) (0, -sin a0, -cos a0) as rows, (3, 3), world frame."""
    _check_design(design)
    sa0, ca0 = jnp.sin(design.alpha0), jnp.cos(design.alpha0)
    out = []
    for g in design.gamma:
        cg, sg = jnp.cos(g), jnp.sin(g)
        out.append(jnp.stack([sg * sa0, -cg * sa0, -ca0 * jnp.ones_like(cg)]))
    return jnp.stack(out)


def plate_axes_local(design):
    """Plate-frame axes v_m = (sin a3 sin g_m, -sin a3 cos g_m, cos a3) as rows, (3, 3)."""
    _check_design(design)
    sa3, ca3 = jnp.sin(design.alpha3), jnp.cos(design.alpha3)
    return jnp.stack(
        [
            jnp.stack([sa3 * jnp.sin(g), -sa3 * jnp.cos(g), ca3 * jnp.ones_like(sa3)])
            for g in design.gamma
        ]
    )


def plate_axes(design, R):
    """Plate axes s3^(m) = R v_m as rows (3, 3), world frame (paper eq. 17)."""
    V = plate_axes_local(design)
    _check_shape("R", R, (3, 3))
    return jnp.stack([R @ V[m] for m in range(3)])


def _middle_axes(design, S1, S3, sigma, tiny):
    """s2^(m) from s1, s3 and the working mode; also D_m and the reach radicand.

    s2 = a s1 + b s3 + c (s1 x s3) with s2.s1 = cos a1, s2.s3 = cos a2, |s2| = 1; then
    D = (s1 x s2).s3 = -c (1 - k^2), k = s1.s3, so sigma = sign(D) fixes the sign of c.
    """
    ca1, ca2 = jnp.cos(design.alpha1), jnp.cos(design.alpha2)
    S2, D, rad = [], [], []
    for m in range(3):
        s1, s3 = S1[m], S3[m]
        k = jnp.dot(s1, s3)
        den = 1.0 - k * k  # |s1 x s3|^2
        ok = den > tiny
        den_s = jnp.where(ok, den, 1.0)
        a = (ca1 - k * ca2) / den_s
        b = (ca2 - k * ca1) / den_s
        base = a * s1 + b * s3
        r = 1.0 - jnp.dot(base, base)  # = c^2 (1 - k^2)
        r = jnp.where(ok, r, -1.0)
        c = -sigma[m] * safe_sqrt(r, tiny * tiny) / jnp.where(ok, jnp.sqrt(den_s), 1.0)
        S2.append(base + c * jnp.cross(s1, s3))
        D.append(sigma[m] * safe_sqrt(r * den, tiny * tiny))
        rad.append(r)
    return jnp.stack(S2), jnp.stack(D), jnp.stack(rad)


def joint_axes(design, R, branch=0):
    """World-frame joint axes of all dyads for plate pose R.

    Returns:
        (S1, S2, S3): each (3, 3), row m = axis of dyad m+1 (s1 input, s2 middle, s3 plate).
    """
    _check_shape("R", R, (3, 3))
    sigma = branch_sigma(branch)
    tiny = _tiny(_dtype(R))
    S1 = base_axes(design).astype(_dtype(R))
    S3 = plate_axes(design, R)
    S2, _, _ = _middle_axes(design, S1, S3, sigma, tiny)
    return S1, S2, S3


def dyad_rotations(design, m, theta):
    """Frames of dyad m (0, 1, 2) for its joint angles theta = (theta1, theta2, theta3).

    Returns:
        (R_Gb, R_G1, R_G2, R_G3, R_Gt), each (3, 3) (spec 2.3, loop closure paper eq. 2).
    """
    _check_design(design)
    if m not in (0, 1, 2):
        raise ValueError(f"m must be 0, 1 or 2 (dyad index), got {m!r}")
    _check_shape("theta", theta, (3,))
    g = design.gamma[m]
    R_Gb = spatial.rotz(g) @ spatial.rotx(jnp.pi - design.alpha0)
    R_G1 = R_Gb @ spatial.rotz(theta[0] + jnp.pi)
    R_G2 = R_G1 @ spatial.rotx(design.alpha1) @ spatial.rotz(theta[1])
    R_G3 = R_G2 @ spatial.rotx(design.alpha2) @ spatial.rotz(theta[2])
    R_Gt = R_G3 @ spatial.rotx(design.alpha3) @ spatial.rotz(jnp.pi - g)
    return R_Gb, R_G1, R_G2, R_G3, R_Gt


# ----------------------------------------------------------------------------- inverse position


def _to_base(design, m, w):
    """(^G R_b^(m))^T w = Rx(pi - a0)^T Rz(-g) w, written out."""
    g = design.gamma[m]
    cg, sg = jnp.cos(g), jnp.sin(g)
    ca0, sa0 = jnp.cos(design.alpha0), jnp.sin(design.alpha0)
    u0 = cg * w[0] + sg * w[1]
    u1 = -sg * w[0] + cg * w[1]
    u2 = w[2]
    return u0, -ca0 * u1 + sa0 * u2, -sa0 * u1 - ca0 * u2


def ik(design, R, branch=0):
    """Inverse position analysis: all joint angles for plate orientation R (spec 3.1-3.4).

    Args:
        design: Design.
        R: (3, 3) plate orientation ^G R_t.
        branch: working mode, int 0..7 or a tuple of three +-1 (see module docstring).

    Returns:
        (theta (3, 3), valid): theta[m] = (theta1, theta2, theta3) of dyad m+1 (rad, in
        (-pi, pi]); valid is False when some dyad cannot reach R (|W| > rho, paper eq. 7) or sits
        exactly on its leg boundary (rho = 0). Invalid rows are finite but meaningless.

    References:
        Paper eqs. 3-11 (closure eq. 7 solved with atan2/arccos instead of eq. 8).
    """
    _check_shape("R", R, (3, 3))
    _check_design(design)
    sigma = branch_sigma(branch)
    dtype = _dtype(R)
    tiny = _tiny(dtype)
    V = plate_axes_local(design)
    sa1, ca1 = jnp.sin(design.alpha1), jnp.cos(design.alpha1)
    sa2, ca2 = jnp.sin(design.alpha2), jnp.cos(design.alpha2)
    thetas, oks = [], []
    for m in range(3):
        g = design.gamma[m]
        s3 = R @ V[m]
        z3x, z3y, z3z = _to_base(design, m, s3)  # eq. 3
        x3 = -jnp.cos(g) * R[:, 0] - jnp.sin(g) * R[:, 1]  # R (^3R_t)^T e_x
        x3 = _to_base(design, m, x3)  # eq. 4
        # eq. 7: P s1 + Q c1 + W = 0
        P, Q, W = sa1 * z3x, -sa1 * z3y, ca2 - ca1 * z3z
        rho2 = P * P + Q * Q
        ok = (rho2 > tiny * tiny) & (W * W <= rho2 * (1.0 + 8 * tiny))
        rho = safe_sqrt(rho2, tiny * tiny)
        nz = rho > 0
        rho_s = jnp.where(nz, rho, 1.0)
        # theta1 = atan2(P, Q) + sigma arccos(-W / rho), composed without evaluating the angles:
        # sin/cos of phi = atan2(P, Q) and of psi = arccos(-W / rho)
        sphi, cphi = jnp.where(nz, P / rho_s, 0.0), jnp.where(nz, Q / rho_s, 1.0)
        cpsi = jnp.clip(-W / rho_s, -1.0, 1.0)
        spsi = safe_sqrt(1.0 - cpsi * cpsi, tiny * tiny)
        s1 = sphi * cpsi + sigma[m] * cphi * spsi
        c1 = cphi * cpsi - sigma[m] * sphi * spsi
        th1 = _safe_atan2(s1, c1, tiny)
        # eq. 9
        s2 = (-c1 * z3x - s1 * z3y) / sa2
        c2 = (ca1 * ca2 - z3z) / (sa1 * sa2)
        th2 = _safe_atan2(s2, c2, tiny)
        n2 = safe_sqrt(s2 * s2 + c2 * c2, tiny * tiny)
        n2 = jnp.where(n2 > 0, n2, 1.0)
        # section 3.4: r^T x3 with r = Rz(th1 + pi) Rx(a1) Rz(th2)
        y0 = -c1 * x3[0] - s1 * x3[1]
        y1 = s1 * x3[0] - c1 * x3[1]
        y2 = x3[2]
        c2n, s2n = c2 / n2, s2 / n2
        r1x = c2n * y0 + ca1 * s2n * y1 + sa1 * s2n * y2
        r2x = -s2n * y0 + ca1 * c2n * y1 + sa1 * c2n * y2
        r3x = -sa1 * y1 + ca1 * y2
        th3 = _safe_atan2(ca2 * r2x + sa2 * r3x, r1x, tiny)
        thetas.append(jnp.stack([th1, th2, th3]))
        oks.append(ok)
    return jnp.stack(thetas), oks[0] & oks[1] & oks[2]


def ik_half_angle(design, R, branch=0):
    """theta1 of each dyad by the paper's half-angle form (paper eq. 8); a test oracle only.

    Degenerate at A = W - Q = 0 (root at theta1 = pi). Returns theta1 (3,) wrapped.
    """
    _check_shape("R", R, (3, 3))
    sigma = branch_sigma(branch)
    V = plate_axes_local(design)
    sa1, ca1, ca2 = jnp.sin(design.alpha1), jnp.cos(design.alpha1), jnp.cos(design.alpha2)
    out = []
    for m in range(3):
        z3x, z3y, z3z = _to_base(design, m, R @ V[m])
        P, Q, W = sa1 * z3x, -sa1 * z3y, ca2 - ca1 * z3z
        A, B, C = W - Q, P, W + Q
        disc = jnp.sqrt(jnp.maximum(B * B - A * C, 0.0))
        # t = tan(theta1/2); the +arccos root (sigma = +1) is the one with -B - disc (D > 0)
        t = (-B - sigma[m] * disc) / A
        out.append(_wrap(2 * jnp.arctan(t)))
    return jnp.stack(out)


# ----------------------------------------------------------------------------- velocity


def jacobian_factors(design, R, branch=0):
    """A (rows s2 x s3) and D (D_m = (s1 x s2).s3) with A omega = diag(D) theta1_dot (spec 5.1).

    Returns:
        (A (3, 3), D (3,)).
    """
    S1, S2, S3 = joint_axes(design, R, branch)
    A = jnp.stack([jnp.cross(S2[m], S3[m]) for m in range(3)])
    D = jnp.stack([jnp.dot(jnp.cross(S1[m], S2[m]), S3[m]) for m in range(3)])
    return A, D


def _kin(design, R, branch):
    """Shared closed-form pieces: S1, S2, S3, A rows, D (guarded), det A (guarded), tiny."""
    _check_shape("R", R, (3, 3))
    sigma = branch_sigma(branch)
    dtype = _dtype(R)
    tiny = _tiny(dtype)
    S1 = base_axes(design).astype(dtype)
    S3 = plate_axes(design, R)
    S2, D, rad = _middle_axes(design, S1, S3, sigma, tiny)
    A = jnp.stack([jnp.cross(S2[m], S3[m]) for m in range(3)])
    return S1, S2, S3, A, D, rad, tiny


def jacobian(design, R, branch=0):
    """Input Jacobian G with theta1_dot = G omega (omega in the world frame), paper eq. 22-23.

    Row m is g_m = (s2 x s3) / ((s1 x s2).s3). For alpha1 = alpha2 = pi/2 it does not depend on
    the working mode. At a leg singularity (D_m = 0) the row is large but finite.

    Args:
        design: Design.
        R: (3, 3) plate orientation.
        branch: working mode (int 0..7 or +-1 tuple).

    Returns:
        G (3, 3), rad/rad.
    """
    _, _, _, A, D, _, tiny = _kin(design, R, branch)
    Dg = guard(D, tiny)
    return A / Dg[:, None]


def _adjugate_rows(A):
    """Rows of det(A) A^{-T}: (a2 x a3, a3 x a1, a1 x a2), and det(A)."""
    c0 = jnp.cross(A[1], A[2])
    c1 = jnp.cross(A[2], A[0])
    c2 = jnp.cross(A[0], A[1])
    return jnp.stack([c0, c1, c2]), jnp.dot(A[0], c0)


def jacobian_inverse(design, R, branch=0):
    """G^{-1} = A^{-1} diag(D) (paper eq. 24), closed form; large but finite at det A = 0."""
    _, _, _, A, D, _, tiny = _kin(design, R, branch)
    C, detA = _adjugate_rows(A)
    # A^{-1} = C^T / det A
    return (C.T / guard(detA, tiny)) * D[None, :]


def singularity_measures(design, R, branch=0):
    """Distances to singularity at pose R.

    Returns:
        dict with ``D`` (3,) leg (type-I) measures, ``detA`` parallel (type-II) measure,
        ``sigma`` (3,) singular values of G (descending), ``cond`` = sigma_max/sigma_min,
        ``inv_cond`` = sigma_min/sigma_max in [0, 1], ``reach`` (3,) the reach radicands
        (>= 0 inside the workspace of each dyad).
    """
    _, _, _, A, D, rad, tiny = _kin(design, R, branch)
    G = A / guard(D, tiny)[:, None]
    _, detA = _adjugate_rows(A)
    s = svdvals(G)
    smax = jnp.maximum(s[0], tiny)
    return {
        "D": D,
        "detA": detA,
        "sigma": s,
        "cond": smax / jnp.maximum(s[-1], tiny * smax),
        "inv_cond": s[-1] / smax,
        "reach": rad,
    }


def dyad_joint_rates(design, R, omega, branch=0):
    """All joint rates (theta1, theta2, theta3)_dot of each dyad, J_m^{-1} omega (spec 5.1).

    J_m = [s1 s2 s3]; its inverse has rows (s2 x s3, s3 x s1, s1 x s2) / D_m.
    Returns (3, 3): row m = dyad m+1.
    """
    _check_shape("omega", omega, (3,))
    S1, S2, S3, _, D, _, tiny = _kin(design, R, branch)
    Dg = guard(D, tiny)
    out = []
    for m in range(3):
        Jinv = jnp.stack(
            [jnp.cross(S2[m], S3[m]), jnp.cross(S3[m], S1[m]), jnp.cross(S1[m], S2[m])]
        )
        out.append(Jinv @ omega / Dg[m])
    return jnp.stack(out)


def friction_plate_torque(design, R, tau_f, branch=0):
    """Plate torque T_f = sum_m J_m^{-T} tau_f^(m) of joint friction torques (spec 7).

    Args:
        tau_f: (3, 3) friction torques, row m = (joint 1, 2, 3) of dyad m+1 (N m, +theta sense).

    Returns:
        T_f (3,), world frame, N m.
    """
    _check_shape("tau_f", tau_f, (3, 3))
    S1, S2, S3, _, D, _, tiny = _kin(design, R, branch)
    Dg = guard(D, tiny)
    T = 0.0
    for m in range(3):
        T = (
            T
            + (
                jnp.cross(S2[m], S3[m]) * tau_f[m, 0]
                + jnp.cross(S3[m], S1[m]) * tau_f[m, 1]
                + jnp.cross(S1[m], S2[m]) * tau_f[m, 2]
            )
            / Dg[m]
        )
    return T


# ----------------------------------------------------------------------------- acceleration


def hessians(design, R, branch=0):
    """Second-order influence H_m (corrected paper eq. 26, spec section 6): (3, 3, 3).

    theta1_ddot_m = g_m . omega_dot + omega^T H_m omega, with
    H = -(1/D) sym[(c1 (s1.s3) - c2) g g^T + 2 g (s3 x u)^T + s2 s3^T - c2 I], u = s1 x s2.
    """
    S1, S2, S3, A, D, _, tiny = _kin(design, R, branch)
    ca1, ca2 = jnp.cos(design.alpha1), jnp.cos(design.alpha2)
    Dg = guard(D, tiny)
    eye = jnp.eye(3, dtype=S1.dtype)
    Hs = []
    for m in range(3):
        s1, s2, s3 = S1[m], S2[m], S3[m]
        g = A[m] / Dg[m]
        u = jnp.cross(s1, s2)
        M = (
            (ca1 * jnp.dot(s1, s3) - ca2) * jnp.outer(g, g)
            + 2 * jnp.outer(g, jnp.cross(s3, u))
            + jnp.outer(s2, s3)
            - ca2 * eye
        )
        Hs.append(-0.5 * (M + M.T) / Dg[m])
    return jnp.stack(Hs)


def joint_accel(design, R, omega, omega_dot, branch=0):
    """Input accelerations theta1_ddot = G omega_dot + h(omega), h_m = omega^T H_m omega (3,)."""
    _check_shape("omega", omega, (3,))
    _check_shape("omega_dot", omega_dot, (3,))
    G = jacobian(design, R, branch)
    H = hessians(design, R, branch)
    return G @ omega_dot + jnp.einsum("i,mij,j->m", omega, H, omega)


# ----------------------------------------------------------------------------- dynamics


def plate_wrenches(
    R, omega, omega_dot, subject, parallel_axis=False, plate_offset=0.0, g=STANDARD_GRAVITY
):
    """Inertial and gravity moments about O of the subject on the plate (paper eq. 27-28).

    Args:
        R: (3, 3) plate orientation.
        omega, omega_dot: (3,) plate angular velocity / acceleration, world frame (rad/s, rad/s^2).
        subject: Subject.
        parallel_axis: static bool. False (paper): the COM inertia is used about O. True: the
            physically consistent I_O = I_c + m (h + d)^2 diag(1, 1, 0) (plate frame).
        plate_offset: d, distance from O to the plate surface (m); the paper uses 0.
        g: gravitational acceleration (m/s^2).

    Returns:
        (T_in, T_grav), each (3,) N m, world frame: T_in = I_G omega_dot + omega x I_G omega,
        T_grav = r_c x (0, 0, -m g), r_c = (h + d) R e_z.
    """
    _check_shape("R", R, (3, 3))
    _check_shape("omega", omega, (3,))
    _check_shape("omega_dot", omega_dot, (3,))
    if not isinstance(subject, Subject):
        raise ValueError(
            f"subject must be a spherical_module.Subject, got {type(subject).__name__}"
        )
    if not isinstance(parallel_axis, bool):
        raise ValueError(f"parallel_axis must be a Python bool, got {parallel_axis!r}")
    _check_shape("plate_offset", plate_offset, ())
    _check_shape("g", g, ())
    lever = subject.com_height + plate_offset
    Ip = jnp.stack([subject.Ixx, subject.Iyy, subject.Izz]).astype(_dtype(R))
    if parallel_axis:
        extra = subject.mass * lever**2
        Ip = Ip + jnp.stack([extra, extra, 0.0 * extra]).astype(Ip.dtype)
    # I_G w = R diag(Ip) R^T w
    wp = R.T @ omega
    wdp = R.T @ omega_dot
    Iw = R @ (Ip * wp)
    T_in = R @ (Ip * wdp) + jnp.cross(omega, Iw)
    rc = lever * R[:, 2]
    mg = subject.mass * g
    # r_c x (0, 0, -m g)
    T_grav = jnp.stack([-rc[1] * mg, rc[0] * mg, 0.0 * rc[2]])
    return T_in, T_grav


def _as_vec3(name, x, dtype):
    x = real_array(x, name).astype(dtype)
    if x.shape == ():
        return jnp.broadcast_to(x, (3,))
    _check_shape(name, x, (3,))
    return x


def _inv_transpose_apply(design, R, branch, x):
    """G^{-T} x = diag(D) A^{-T} x, closed form."""
    _, _, _, A, D, _, tiny = _kin(design, R, branch)
    C, detA = _adjugate_rows(A)
    return D * (C @ x) / guard(detA, tiny)


def input_torques(
    design,
    R,
    omega,
    omega_dot,
    subject,
    t_ext=0.0,
    t_friction=0.0,
    branch=0,
    parallel_axis=False,
    plate_offset=0.0,
    g=STANDARD_GRAVITY,
):
    """Actuator torques T_theta = G^{-T} (T_in - T_ext - T_f - T_grav) (paper eq. 30).

    Args:
        design: Design.
        R: (3, 3) plate orientation.
        omega, omega_dot: (3,) world frame.
        subject: Subject.
        t_ext: (3,) or 0, torque applied to the plate by the subject (N m, world frame).
        t_friction: (3,) or 0, friction torque on the plate from the joints (N m, world frame);
            see ``friction_plate_torque``.
        branch: working mode.
        parallel_axis, plate_offset, g: see ``plate_wrenches``.

    Returns:
        T_theta (3,) N m; a positive T_theta_m drives +theta1^(m).
    """
    _check_shape("R", R, (3, 3))
    T_in, T_grav = plate_wrenches(R, omega, omega_dot, subject, parallel_axis, plate_offset, g)
    dtype = T_in.dtype
    x = T_in - _as_vec3("t_ext", t_ext, dtype) - _as_vec3("t_friction", t_friction, dtype) - T_grav
    return _inv_transpose_apply(design, R, branch, x)


def input_torque_parts(design, R, omega, omega_dot, subject, branch=0, **kw):
    """Balance-test decomposition: (inertial G^{-T} T_in, gravity -G^{-T} T_grav), each (3,)."""
    T_in, T_grav = plate_wrenches(R, omega, omega_dot, subject, **kw)
    return (
        _inv_transpose_apply(design, R, branch, T_in),
        _inv_transpose_apply(design, R, branch, -T_grav),
    )


def damper_subject_torque(design, R, omega, damping, branch=0, sign="physical"):
    """Torque the subject applies against torsional dampers on the inputs (spec 10.3).

    Quasi-static balance 0 = G^T tau_d + T_ext with tau_d = -c theta1_dot gives
    T_subj = c G^T G omega (sign="physical", power >= 0). sign="paper" returns the paper's
    plotted convention T_paper = -T_subj.

    Returns:
        (3,) N m, world frame.
    """
    if sign not in ("physical", "paper"):
        raise ValueError(f"sign must be 'physical' or 'paper', got {sign!r}")
    _check_shape("omega", omega, (3,))
    _check_shape("damping", damping, ())
    G = jacobian(design, R, branch)
    T = damping * (G.T @ (G @ omega))
    return T if sign == "physical" else -T


# ----------------------------------------------------------------------------- forward position


def plate_from_axes(design, S3):
    """R = [n o a] from all three plate axes (paper eq. 18, 120 deg spacing). S3 rows (3, 3)."""
    _check_design(design)
    _check_shape("S3", S3, (3, 3))
    sa3, ca3 = jnp.sin(design.alpha3), jnp.cos(design.alpha3)
    n = (S3[1] - S3[2]) / (jnp.sqrt(3.0) * sa3)
    o = (S3[1] + S3[2] - 2 * S3[0]) / (3 * sa3)
    a = (S3[0] + S3[1] + S3[2]) / (3 * ca3)
    return jnp.stack([n, o, a], axis=1)


def _orthonormalize(R, steps=2):
    for _ in range(steps):
        R = 0.5 * R @ (3.0 * jnp.eye(3, dtype=R.dtype) - R.T @ R)
    return R


def plate_from_two_axes(design, g1, g2):
    """R = [g1 g2 g1xg2][v1 v2 v1xv2]^{-1}, re-orthonormalised (spec 4.2); exact if g1.g2 = k3."""
    _check_shape("g1", g1, (3,))
    _check_shape("g2", g2, (3,))
    V = plate_axes_local(design).astype(_dtype(g1))
    v1, v2 = V[0], V[1]
    Gm = jnp.stack([g1, g2, jnp.cross(g1, g2)], axis=1)
    Vm = jnp.stack([v1, v2, jnp.cross(v1, v2)], axis=1)
    C, detV = _adjugate_rows(Vm.T)  # rows of det(Vm) Vm^{-1} ... (Vm^T)^{-T} = Vm^{-1}
    Vinv = C / detV
    return _orthonormalize(Gm @ Vinv)


def _s2_from_theta1(design, theta1):
    """s2^(m) = ^G R_b^(m) (-sa1 sin th1, sa1 cos th1, ca1) as rows (3, 3)."""
    Rb = base_rotations(design).astype(_dtype(theta1))
    sa1, ca1 = jnp.sin(design.alpha1), jnp.cos(design.alpha1)
    return jnp.stack(
        [
            Rb[m]
            @ jnp.stack([-sa1 * jnp.sin(theta1[m]), sa1 * jnp.cos(theta1[m]), ca1 + 0 * theta1[m]])
            for m in range(3)
        ]
    )


def _circle(design, m, th1):
    """Circle of s3^(m) given theta1^(m): s3 = A sin th2 + B cos th2 + C (paper eq. 12)."""
    g = design.gamma[m]
    p = spatial.rotz(g) @ spatial.rotx(jnp.pi - design.alpha0) @ spatial.rotz(th1 + jnp.pi)
    sa1, ca1 = jnp.sin(design.alpha1), jnp.cos(design.alpha1)
    sa2, ca2 = jnp.sin(design.alpha2), jnp.cos(design.alpha2)
    p1, p2, p3 = p[:, 0], p[:, 1], p[:, 2]
    return sa2 * p1, -sa2 * (ca1 * p2 + sa1 * p3), ca2 * (ca1 * p3 - sa1 * p2)


def fk_substituted(design, th11, th12, th22):
    """Forward position with substituted inputs theta1^(1), theta1^(2), theta2^(2) (paper 14-18).

    Returns:
        (R (2, 3, 3), valid (2,)): the candidates for tau = +1, -1 (spec 4.3 step 3); tau = +1
        has (s2^(1) x s3^(1)).s3^(2) < 0. valid is False when the closure has no real root.
    """
    _check_design(design)
    for name, x in (("th11", th11), ("th12", th12), ("th22", th22)):
        _check_shape(name, x, ())
    dtype = _dtype(th11, th12, th22)
    tiny = _tiny(dtype)
    sa3, ca3 = jnp.sin(design.alpha3), jnp.cos(design.alpha3)
    k3 = ca3**2 - 0.5 * sa3**2
    A2, B2, C2 = _circle(design, 1, th12)
    s32 = A2 * jnp.sin(th22) + B2 * jnp.cos(th22) + C2
    A1, B1, C1 = _circle(design, 0, th11)
    # eq. 15: A sin th21 + B cos th21 + C = 0
    A, B, C = jnp.dot(s32, A1), jnp.dot(s32, B1), jnp.dot(s32, C1) - k3
    rho2 = A * A + B * B
    ok = (rho2 > tiny * tiny) & (C * C <= rho2 * (1.0 + 8 * tiny))
    rho = jnp.where(rho2 > tiny * tiny, jnp.sqrt(jnp.where(rho2 > tiny * tiny, rho2, 1.0)), 1.0)
    base = _safe_atan2(A, B, tiny)
    acos = _safe_arccos(-C / rho, tiny * tiny)
    Rs = []
    for tau in (1.0, -1.0):
        th21 = base + tau * acos
        s31 = A1 * jnp.sin(th21) + B1 * jnp.cos(th21) + C1
        Rs.append(plate_from_two_axes(design, s31, s32))
    return jnp.stack(Rs), jnp.stack([ok, ok])


def select_by_theta13(design, R_candidates, valid, th13, branch=0):
    """Pick the candidate of ``fk_substituted`` whose IK theta1^(3) is closest to ``th13``.

    Returns:
        (R (3, 3), valid): valid is False when no candidate is valid.
    """
    _check_shape("R_candidates", R_candidates, (2, 3, 3))
    _check_shape("valid", valid, (2,))
    if not jnp.issubdtype(jnp.result_type(valid), jnp.bool_):
        raise ValueError(f"valid must be a (2,) bool array, got dtype {jnp.result_type(valid)}")
    _check_shape("th13", th13, ())
    errs = []
    for i in range(2):
        th, ok = ik(design, R_candidates[i], branch)
        e = jnp.abs(_wrap(th[2, 0] - th13))
        errs.append(jnp.where(valid[i] & ok, e, jnp.inf))
    pick = errs[1] < errs[0]
    return jnp.where(pick, R_candidates[1], R_candidates[0]), jnp.isfinite(jnp.minimum(*errs))


def fk_residual(design, theta_in, R):
    """Closure residuals f_m = s2^(m)(theta1) . (R v_m) - cos(alpha2) (spec 4.4 eq. *), (3,)."""
    _check_shape("theta_in", theta_in, (3,))
    _check_shape("R", R, (3, 3))
    S2 = _s2_from_theta1(design, theta_in)
    S3 = plate_axes(design, R)
    return jnp.sum(S2 * S3, axis=1) - jnp.cos(design.alpha2)


def _closure_residual(theta_in, R, design):
    """fk_residual in the argument order of ``jaxkin.closure.newton`` (q, x, params)."""
    return fk_residual(design, theta_in, R)


def _closure_jacobian(theta_in, R, design):
    """d f / d delta along R <- Exp(delta) R: rows s3^(m) x s2^(m) (spec 4.4 a), (3, 3)."""
    S2 = _s2_from_theta1(design, theta_in)
    S3 = plate_axes(design, R)
    return jnp.stack([jnp.cross(S3[m], S2[m]) for m in range(3)])


def _so3_retract(R, delta):
    """R <- Exp(delta) R, re-orthonormalised (one step): the chart of the Newton steps."""
    return _orthonormalize(spatial.exp_so3(delta) @ R, steps=1)


def _newton(design, theta_in, R0, iters, tol=None):
    """Newton on SO(3) (spec 4.4 a): J delta = -f with J rows s3 x s2 (the derivative of f along
    R <- Exp(delta) R), steps capped to |delta| <= 0.5 rad, by ``jaxkin.closure.newton``."""
    return closure.newton(
        _closure_residual,
        theta_in,
        R0,
        design,
        n_steps=iters,
        max_step=0.5,
        retract=_so3_retract,
        jacobian=_closure_jacobian,
        tol=tol,
        ord=jnp.inf,
    )


def fk_track(design, theta_in, R0=None, iters=30):
    """Tracking forward position: Newton on SO(3) from R0 (spec 4.4 a).

    Differentiable through the implicit-function rule (the custom JVP of
    ``jaxkin.closure.newton``, never through the steps): a change d theta of the
    inputs moves the plate by the rotation vector G^{-1} d theta (R_dot = hat(G^{-1} theta_dot) R);
    design tangents are handled by the same rule.

    Args:
        design: Design.
        theta_in: (3,) input angles theta1^(m) (rad).
        R0: (3, 3) start pose (default home, identity).
        iters: fixed number of Newton steps (static).

    Returns:
        (R (3, 3), converged): converged = max |f| below 1e-10 (float64) / 1e-4 (float32).
    """
    _check_design(design)
    _check_shape("theta_in", theta_in, (3,))
    dtype = _dtype(theta_in)
    if R0 is not None:
        _check_shape("R0", R0, (3, 3))
    R0 = jnp.eye(3, dtype=dtype) if R0 is None else jnp.asarray(R0, dtype)
    if not isinstance(iters, int) or iters < 1:
        raise ValueError(f"iters must be a positive int, got {iters!r}")
    tol = 1e-10 if dtype == jnp.float64 else 1e-4
    sol = _newton(design, theta_in, R0, iters, tol)
    return sol.x, sol.residual < tol


# -- all assembly modes: quaternion quadrics + Macaulay null space (spec 4.4 b)


def _monomials(deg):
    return [e for e in itertools.product(range(deg + 1), repeat=4) if sum(e) == deg][::-1]


@functools.lru_cache(maxsize=1)
def _macaulay_tables():
    mon2, mon3, mon4 = _monomials(2), _monomials(3), _monomials(4)
    idx4 = {e: i for i, e in enumerate(mon4)}
    pairs = [(j, k) for j in range(4) for k in range(j, 4)]
    rows, cols, ms, js, ks, fac = [], [], [], [], [], []
    for m in range(3):
        for bi, beta in enumerate(mon2):
            r = m * len(mon2) + bi
            for j, k in pairs:
                e = list(beta)
                e[j] += 1
                e[k] += 1
                rows.append(r)
                cols.append(idx4[tuple(e)])
                ms.append(m)
                js.append(j)
                ks.append(k)
                fac.append(1.0 if j == k else 2.0)
    unit = np.eye(4, dtype=int)
    shift = np.array([[idx4[tuple(np.add(gm, unit[k]))] for k in range(4)] for gm in mon3])
    pick = [idx4[(4, 0, 0, 0)], idx4[(3, 1, 0, 0)], idx4[(3, 0, 1, 0)], idx4[(3, 0, 0, 1)]]
    rng = np.random.default_rng(20090901)
    P, _ = np.linalg.qr(rng.standard_normal((4, 4)))
    c = rng.standard_normal(4)
    return (
        np.array(rows),
        np.array(cols),
        np.array(ms),
        np.array(js),
        np.array(ks),
        np.array(fac),
        shift,
        np.array(pick),
        P,
        c,
        len(mon2) * 3,
        len(mon4),
    )


def _quadric(s2, v, ca2):
    """Q with s2 . R~(q) v - ca2 |q|^2 = q^T Q q, q = (q0, r) (spec 4.4 b step 1)."""
    sv = jnp.dot(s2, v)
    w = jnp.cross(v, s2)
    blk = (-(sv + ca2)) * jnp.eye(3, dtype=s2.dtype) + jnp.outer(v, s2) + jnp.outer(s2, v)
    top = jnp.concatenate([jnp.stack([sv - ca2]), w])
    bottom = jnp.concatenate([w[:, None], blk], axis=1)
    return jnp.concatenate([top[None, :], bottom], axis=0)


def fk_details(design, theta_in, polish_iters=8):
    """All real assembly modes for inputs theta1^(m), with diagnostics (spec 4.4 b).

    Returns:
        dict: ``R`` (8, 3, 3) solutions (valid ones first), ``valid`` (8,), ``residual`` (8,)
        max |f| after polishing, ``n_real`` number of valid solutions, ``gap`` the singular-value
        ratio s[26]/s[0] of the Macaulay matrix, ``degenerate`` (gap absent: a solution curve or
        a multiple root; then all valid are False), ``imag`` (8,) imaginary parts.
    """
    _check_design(design)
    _check_shape("theta_in", theta_in, (3,))
    if not isinstance(polish_iters, int) or polish_iters < 0:
        raise ValueError(f"polish_iters must be a non-negative int, got {polish_iters!r}")
    dtype = _dtype(theta_in)
    f64 = dtype == jnp.float64
    rows, cols, ms, js, ks, fac, shift, pick, P, c, nr, nc = _macaulay_tables()
    S2 = _s2_from_theta1(design, theta_in)
    V = plate_axes_local(design).astype(dtype)
    ca2 = jnp.cos(design.alpha2)
    Pj = jnp.asarray(P, dtype)
    Qs = jnp.stack([Pj.T @ _quadric(S2[m], V[m], ca2) @ Pj for m in range(3)])
    Qs = Qs / jnp.max(jnp.abs(Qs))
    vals = jnp.asarray(fac, dtype) * Qs[ms, js, ks]
    M = jnp.zeros((nr, nc), dtype).at[rows, cols].add(vals)
    _, s, Vh = jnp.linalg.svd(M, full_matrices=True)
    N = Vh[27:].T  # (35, 8) null space
    gap = s[26] / s[0]
    degenerate = gap < (1e-9 if f64 else 1e-4)
    Ah = N[shift[:, 0]]
    Bg = jnp.einsum("k,gkn->gn", jnp.asarray(c, dtype), N[shift])
    X = jnp.linalg.lstsq(Ah, Bg)[0]
    _, vecs = jnp.linalg.eig(X)
    K = N.astype(vecs.dtype) @ vecs  # (35, 8): monomial evaluations at the 8 points
    Y = K[pick]  # (4, 8)
    big = jnp.take_along_axis(Y, jnp.argmax(jnp.abs(Y), axis=0)[None, :], axis=0)
    Y = Y / big
    imag = jnp.max(jnp.abs(Y.imag), axis=0)
    q = Pj @ Y.real  # (4, 8)
    Rs = jax.vmap(lambda qq: spatial.quat_to_matrix(qq))(q.T)
    if polish_iters:
        Rs = jax.vmap(lambda R: _newton(design, theta_in, R, polish_iters).x)(Rs)
    res = jax.vmap(lambda R: jnp.max(jnp.abs(fk_residual(design, theta_in, R))))(Rs)
    ok = (imag < (1e-6 if f64 else 1e-2)) & (res < (1e-9 if f64 else 1e-4)) & ~degenerate
    # deduplicate: drop a solution equal to an earlier valid one
    dist = jnp.sqrt(jnp.sum((Rs[:, None] - Rs[None, :]) ** 2, axis=(2, 3)))
    earlier = jnp.tril(jnp.ones((8, 8), bool), -1)
    keep = []
    for i in range(8):
        dup = jnp.any(earlier[i] & ok & (dist[i] < (1e-7 if f64 else 1e-3)))
        keep.append(ok[i] & ~dup)
        ok = ok.at[i].set(keep[-1])
    valid = jnp.stack(keep)
    order = jnp.argsort(~valid, stable=True)
    return {
        "R": Rs[order],
        "valid": valid[order],
        "residual": res[order],
        "n_real": jnp.sum(valid),
        "gap": gap,
        "degenerate": degenerate,
        "imag": imag[order],
    }


def fk(design, theta_in):
    """All real forward-position solutions (assembly modes) for the inputs theta1^(1..3).

    Quaternion quadrics and the null space of the degree-4 Macaulay matrix (spec 4.4 b),
    eigenvectors of the shift matrix, each root polished by Newton on SO(3). CPU only
    (``jnp.linalg.eig``); not differentiable as a whole (use ``fk_track`` from a solution).

    Args:
        design: Design.
        theta_in: (3,) input angles (rad).

    Returns:
        (R (8, 3, 3), valid (8,)): the real solutions first, padded with valid = False.
    """
    d = fk_details(design, theta_in)
    return d["R"], d["valid"]
