"""Inverse dynamics of the lower limb during gait as one 15-joint open chain (Song 2004).

The chain (spec gait_chain.md, section 2): three prismatic root joints (Y, X, Z), then the upper
body (HAT) orientation, hip, knee and ankle as three revolute joints each (y, then x, then z),
for 15 coordinates. Only bodies 6 (HAT), 9 (thigh), 12 (shank) and 15 (foot) carry mass. The
chain is built as a generic :class:`jaxkin.Model` and every torque comes from the library's one
RNEA (:func:`jaxkin.rnea` / :func:`jaxkin.joint_wrenches`), with the ground wrench as the external
spatial force on the foot body ([moment about the world origin; force], world coordinates).

Conventions (spec section 1): world X anterior (walking direction), Y to the subject's left, Z up;
segment frames x anterior, y to the subject's LEFT on both legs, z superior (proximal). Joint
coordinates and torques are raw (right-hand rule about the joint axis, spec 8.3); use
:func:`anatomical` for clinical signs. Index 0 of a ``(T, 15)`` array is joint 1 of the spec.

Per ARCHITECTURE, functions take no batch axis. The functions of API.md that take ``(T, ...)``
time series (:func:`joint_angles`, :func:`inverse_dynamics`, :func:`smooth`) are the documented
exception: they vmap the per-sample functions (:func:`joint_angles_sample`,
:func:`inverse_dynamics_sample`), which are public too.

Deviations and choices (each a parameter):
- Arrays of per-side geometry are ``(2, 3)``: row 0 left, row 1 right. Per-segment fractions are
  ``(4,)`` in the order (HAT, thigh, shank, foot).
- The transverse radius of gyration is split into ``rho_trans`` (about the segment's medio-lateral
  axis: its y axis made orthogonal to the long axis) and ``rho_sag`` (about the third axis), so
  that de Leva's table can be used; Winter gives one value and both default to it (spec 5.3).
- Without a static trial, the hip half-width (0.047 H) and the ankle-to-2nd-metatarsal foot length
  (0.12 m) are this module's defaults; the source gives neither.
- The added mass is not scaled by ``mass_scale`` (it is a real load, not a body fraction).
- NaN inputs raise ``ValueError`` when the inputs are concrete (eager calls); inside ``jit``
  they cannot be checked and propagate as NaN (never masked).

References:
    S.J. Song, "An Inverse Dynamic Analysis of Lower Limbs During Gait", 2004.
    D.A. Winter, Biomechanics and Motor Control of Human Movement, 2nd ed., Wiley 1990, Table 3.1
        (4.1 in the 3rd/4th eds.).
    P. de Leva, "Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters", J. Biomech.
        29 (1996) 1223-1230.
    J.J. Craig, Introduction to Robotics, 1986 (iterative Newton-Euler, the normative form of
        spec 6; the library's spatial RNEA gives the same tau).
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.dynamics import joint_wrenches, rnea
from jaxkin.kinematics import forward_kinematics
from jaxkin.model import Body, Joint, Model
from jaxkin.spatial import matrix_to_euler, safe_norm

__all__ = [
    "Design",
    "SEGMENTS",
    "SIDES",
    "N_DOF",
    "BODY_UB",
    "BODY_TH",
    "BODY_SH",
    "BODY_FT",
    "HIP",
    "KNEE",
    "ANKLE",
    "MIRROR_SIGN",
    "WINTER",
    "build",
    "build_tree",
    "segment_parameters",
    "design_from_geometry",
    "design_from_static",
    "design_from_segment_params",
    "static_geometry",
    "read_de_leva",
    "orthonormalize",
    "segment_frame",
    "foot_frame",
    "pelvis_frame",
    "segments_from_landmarks",
    "joint_angles",
    "joint_angles_sample",
    "chain_frames",
    "ground_wrench",
    "inverse_dynamics",
    "inverse_dynamics_sample",
    "inverse_dynamics_tree_sample",
    "joint_loads",
    "joint_loads_sample",
    "anatomical",
    "anatomical_sign",
    "mirror_state",
    "plate_to_ground",
    "ground_to_plate",
    "walking_direction",
    "rotate_about_z",
    "align_walking_direction",
    "gait_events",
    "normalize_cycle",
    "cop_in_foot",
    "smooth",
]

SEGMENTS = ("hat", "thigh", "shank", "foot")
SIDES = ("left", "right")
N_DOF = 15
# 0-based body indices of the four massive bodies (spec bodies 6, 9, 12, 15)
BODY_UB, BODY_TH, BODY_SH, BODY_FT = 5, 8, 11, 14
HIP, KNEE, ANKLE = slice(6, 9), slice(9, 12), slice(12, 15)
# spec section 9: q_R = S * q_L, tau_R = S * tau_L for a mirror-image motion and load
MIRROR_SIGN = np.array([-1, 1, 1, 1, -1, -1, 1, -1, -1, 1, -1, -1, 1, -1, -1], dtype=float)

# Winter (1990) anthropometric table, (HAT, thigh, shank, foot): mass / M, COM from proximal / L,
# radius of gyration about the COM / L (spec 5.1); longitudinal radii: de Leva female (spec 5.3)
WINTER = {
    "mass_frac": (0.678, 0.100, 0.0465, 0.0145),
    "com_frac": (0.626, 0.433, 0.433, 0.500),
    "rho": (0.496, 0.323, 0.302, 0.475),
    "rho_long": (0.171, 0.162, 0.092, 0.139),
}
# fallback lengths from the Drillis-Contini proportions (spec 5.3), fractions of height
L_THIGH_FRAC, L_SHANK_FRAC, L_HAT_FRAC = 0.245, 0.246, 0.288
# defaults of this module (the source gives none): hip half-width / H, ankle-to-MT2 length (m)
HIP_HALF_WIDTH_FRAC = 0.047
FOOT_LENGTH_DEFAULT = 0.12
# spec 3: gimbal lock threshold on c2, and the warning threshold sin(5 deg)
SINGULAR_EPS = 1e-9
WARN_C2 = float(np.sin(np.deg2rad(5.0)))

COP_REFERENCES = ("world", "foot_fixed")
ADDED_MASS_VARIANTS = ("concentrated", "distributed")
SEGMENT_KEYS = ("R_UB", "R_TH", "R_SH", "R_FT", "O_UB")
JOINT_CENTRE_KEYS = ("HJC", "KJC", "AJC", "TOE")


def _static(default):
    return dataclasses.field(default=default, metadata=dict(static=True))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Design:
    """Subject, static geometry, segment fractions and the study knobs of the gait chain.

    Leaves (SI units): ``body_mass`` (kg), ``height`` (m); per side ``(2, 3)`` arrays, row 0 left,
    row 1 right: ``p_hip`` (HJC in {UB}), ``p_knee`` (KJC in {TH}), ``p_ankle`` (AJC in {SH}),
    ``p_toe`` (toe landmark in {FT}); ``s_ub`` (3,) (h_mid -> shoulders in {UB});
    ``(4,)`` fractions in the order (HAT, thigh, shank, foot): ``mass_frac``, ``com_frac``,
    ``rho_sag``, ``rho_trans``, ``rho_long``; ``added_mass`` (kg) at ``added_mass_frac`` of the
    shank; study knobs ``mass_scale`` (kappa, spec 11.2), ``inertia_scale`` (1 on, 0 off, 11.1),
    ``length_scale`` (lambda, 11.4a); ``gravity`` (m/s^2), ``contact_threshold`` (N).
    Static: ``added_mass_side`` ("left" | "right"), ``added_mass_variant`` ("concentrated" |
    "distributed", spec 5.5), ``cop_reference`` ("world" | "foot_fixed", spec 7.3).
    """

    body_mass: jax.Array
    height: jax.Array
    p_hip: jax.Array
    p_knee: jax.Array
    p_ankle: jax.Array
    p_toe: jax.Array
    s_ub: jax.Array
    mass_frac: jax.Array
    com_frac: jax.Array
    rho_sag: jax.Array
    rho_trans: jax.Array
    rho_long: jax.Array
    added_mass: jax.Array
    added_mass_frac: jax.Array
    mass_scale: jax.Array
    inertia_scale: jax.Array
    length_scale: jax.Array
    gravity: jax.Array
    contact_threshold: jax.Array
    added_mass_side: str = _static("left")
    added_mass_variant: str = _static("concentrated")
    cop_reference: str = _static("world")

    def __post_init__(self):
        if self.added_mass_side not in SIDES:
            raise ValueError(
                f"added_mass_side must be one of {SIDES}, got {self.added_mass_side!r}"
            )
        if self.added_mass_variant not in ADDED_MASS_VARIANTS:
            raise ValueError(
                f"added_mass_variant must be one of {ADDED_MASS_VARIANTS}, "
                f"got {self.added_mass_variant!r}"
            )
        if self.cop_reference not in COP_REFERENCES:
            raise ValueError(
                f"cop_reference must be one of {COP_REFERENCES}, got {self.cop_reference!r}"
            )

    @staticmethod
    def paper(config: str = "symmetric") -> Design:
        """The source's subject (H = 1.48 m, M = 50.7 kg) with Winter's table (spec 5.4, 5.5).

        Args:
            config: "symmetric" (no load) or "asymmetric" (4 kg on the left shank at its COM).
        The static geometry is the fallback of spec 5.3 (the source's static trial is not
        available): thigh 0.245 H, shank 0.246 H, HAT 0.288 H, hip half-width 0.047 H, foot
        (ankle to 2nd metatarsal head) 0.12 m.
        """
        if config not in ("symmetric", "asymmetric"):
            raise ValueError(f"config must be 'symmetric' or 'asymmetric', got {config!r}")
        d = design_from_geometry(body_mass=50.7, height=1.48)
        if config == "asymmetric":
            d = dataclasses.replace(d, added_mass=jnp.asarray(4.0, d.body_mass.dtype))
        return d

    def replace(self, **kw) -> Design:
        """A copy with some fields replaced (numbers converted to arrays)."""
        kw = {
            k: (v if isinstance(v, str) else jnp.asarray(v, dtype=self.body_mass.dtype))
            for k, v in kw.items()
        }
        return dataclasses.replace(self, **kw)

    def astype(self, dtype) -> Design:
        """The same design with every leaf cast to ``dtype``."""
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), self)


def _arr(x, shape, name, dtype=None):
    x = jnp.asarray(x, dtype=dtype)
    if x.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {x.shape}")
    return x


def _concrete(x):
    try:
        return np.asarray(x)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError, TypeError):
        return None


def _side_index(side: str) -> int:
    if side not in SIDES:
        raise ValueError(f"side must be one of {SIDES}, got {side!r}")
    return SIDES.index(side)


def _mirror_y(v):
    return jnp.asarray(v) * jnp.array([1.0, -1.0, 1.0])


# ----------------------------------------------------------------------------- designs


def design_from_geometry(
    body_mass=50.7,
    height=1.48,
    p_hip=None,
    p_knee=None,
    p_ankle=None,
    p_toe=None,
    s_ub=None,
    table: str = "winter",
    dtype=None,
    **knobs,
) -> Design:
    """A Design from the subject and the static geometry (missing pieces: spec 5.3 fallbacks).

    Args:
        body_mass: M (kg); height: H (m).
        p_hip: (3,) left HJC in {UB}, or (2, 3) left and right; default (0, +-0.047 H, 0). A (3,)
            left vector is mirrored (y -> -y) for the right side; likewise below.
        p_knee: KJC in {TH}, (3,) or (2, 3); default (0, 0, -0.245 H).
        p_ankle: AJC in {SH}; default (0, 0, -0.246 H).
        p_toe: toe landmark (head of the 2nd metatarsal) in {FT}; default (0.12, 0, 0) m.
        s_ub: (3,) h_mid -> shoulder midpoint in {UB}; default (0, 0, 0.288 H).
        table: "winter" (default), "de_leva_female" or "de_leva_male" (see :func:`read_de_leva`).
        dtype: leaf dtype (default: JAX's default float).
        **knobs: any other Design field (added_mass, mass_scale, cop_reference, ...).
    Raises:
        ValueError: bad shapes, a non-positive body_mass or height, an unknown table or knob.
    """
    dtype = dtype or jnp.zeros(()).dtype
    M = jnp.asarray(body_mass, dtype)
    H = jnp.asarray(height, dtype)
    for name, v in (("body_mass", M), ("height", H)):
        if v.shape != ():
            raise ValueError(f"{name} must be a scalar, got shape {v.shape}")
        vc = _concrete(v)
        if vc is not None and not float(vc) > 0:
            raise ValueError(f"{name} must be > 0, got {float(vc)}")

    def per_side(v, default_left, name):
        if v is None:
            v = default_left
        v = jnp.asarray(v, dtype)
        if v.shape == (3,):
            v = jnp.stack([v, _mirror_y(v).astype(dtype)])
        if v.shape != (2, 3):
            raise ValueError(
                f"{name} must have shape (3,) (left, mirrored) or (2, 3), got {v.shape}"
            )
        return v

    z = jnp.zeros((), dtype)
    p_hip = per_side(p_hip, jnp.stack([z, HIP_HALF_WIDTH_FRAC * H, z]), "p_hip")
    p_knee = per_side(p_knee, jnp.stack([z, z, -L_THIGH_FRAC * H]), "p_knee")
    p_ankle = per_side(p_ankle, jnp.stack([z, z, -L_SHANK_FRAC * H]), "p_ankle")
    p_toe = per_side(p_toe, jnp.stack([z + FOOT_LENGTH_DEFAULT, z, z]), "p_toe")
    s_ub = _arr(jnp.stack([z, z, L_HAT_FRAC * H]) if s_ub is None else s_ub, (3,), "s_ub", dtype)
    frac = _table(table)
    fields = dict(
        body_mass=M,
        height=H,
        p_hip=p_hip,
        p_knee=p_knee,
        p_ankle=p_ankle,
        p_toe=p_toe,
        s_ub=s_ub,
        mass_frac=jnp.asarray(frac["mass_frac"], dtype),
        com_frac=jnp.asarray(frac["com_frac"], dtype),
        rho_sag=jnp.asarray(frac["rho_sag"], dtype),
        rho_trans=jnp.asarray(frac["rho_trans"], dtype),
        rho_long=jnp.asarray(frac["rho_long"], dtype),
        added_mass=jnp.zeros((), dtype),
        added_mass_frac=jnp.asarray(0.433, dtype),
        mass_scale=jnp.ones((), dtype),
        inertia_scale=jnp.ones((), dtype),
        length_scale=jnp.ones((), dtype),
        gravity=jnp.asarray(9.81, dtype),
        contact_threshold=jnp.asarray(20.0, dtype),
    )
    names = {f.name for f in dataclasses.fields(Design)}
    for k, v in knobs.items():
        if k not in names or k in ("body_mass", "height"):
            raise ValueError(f"unknown Design field {k!r}; allowed: {sorted(names)}")
        fields[k] = v if isinstance(v, str) else jnp.asarray(v, dtype)
    for k in ("mass_frac", "com_frac", "rho_sag", "rho_trans", "rho_long"):
        if fields[k].shape != (4,):
            raise ValueError(
                f"{k} must have shape (4,) (HAT, thigh, shank, foot), got {fields[k].shape}"
            )
    return Design(**fields)


def _table(table: str) -> dict:
    if table == "winter":
        return dict(
            mass_frac=WINTER["mass_frac"],
            com_frac=WINTER["com_frac"],
            rho_sag=WINTER["rho"],
            rho_trans=WINTER["rho"],
            rho_long=WINTER["rho_long"],
        )
    if table in ("de_leva_female", "de_leva_male"):
        return read_de_leva("F" if table.endswith("female") else "M")
    raise ValueError(f"table must be 'winter', 'de_leva_female' or 'de_leva_male', got {table!r}")


def read_de_leva(sex: str = "F") -> dict:
    """de Leva (1996) thigh, shank and foot parameters from ``anthropometry/bmc_tables``.

    Read from ``BSP_ZdeLeva.txt`` in the external data folder (:func:`jaxkin.data_paths.external_dir`).
    Rows used: Thigh (HJC-KJC), Shank (KJC-AJC), Foot (HEEL-TTIP). de Leva's foot runs heel to
    toe tip, not ankle to 2nd metatarsal as this chain's foot: its fractions are applied to the
    chain's foot length (an approximation, stated). de Leva has no HAT segment: the HAT keeps
    Winter's COM and radii, with mass fraction 1 - 2 (thigh + shank + foot) so the fractions sum
    to 1. Sagittal radius -> ``rho_sag`` (antero-posterior axis), transverse -> ``rho_trans``
    (medio-lateral axis), longitudinal -> ``rho_long``.

    Args:
        sex: "F" or "M".
    Returns:
        dict of (4,) tuples: mass_frac, com_frac, rho_sag, rho_trans, rho_long.
    """
    from jaxkin.data_paths import external_dir

    if sex not in ("F", "M"):
        raise ValueError(f"sex must be 'F' or 'M', got {sex!r}")
    path = external_dir("anthropometry", "bmc_tables", "BSP_ZdeLeva.txt")
    rows = {}
    for line in path.read_text().splitlines()[2:]:
        cols = [c.strip() for c in line.split("\t")]
        if len(cols) >= 13 and cols[0]:
            rows[cols[0]] = [float(x) for x in cols[3:13]]
    k = 0 if sex == "F" else 1
    out = {n: [None] * 4 for n in ("mass_frac", "com_frac", "rho_sag", "rho_trans", "rho_long")}
    for i, seg in ((1, "Thigh"), (2, "Shank"), (3, "Foot")):
        v = rows[seg]
        out["mass_frac"][i] = v[0 + k] / 100
        out["com_frac"][i] = v[2 + k] / 100
        out["rho_sag"][i] = v[4 + k] / 100
        out["rho_trans"][i] = v[6 + k] / 100
        out["rho_long"][i] = v[8 + k] / 100
    out["mass_frac"][0] = 1.0 - 2 * sum(out["mass_frac"][1:])
    out["com_frac"][0] = WINTER["com_frac"][0]
    out["rho_sag"][0] = out["rho_trans"][0] = WINTER["rho"][0]
    out["rho_long"][0] = WINTER["rho_long"][0]
    return {n: tuple(v) for n, v in out.items()}


def design_from_segment_params(
    masses, com_fracs, inertias, p_knee, p_ankle, p_toe, p_hip=(0.0, 0.0, 0.0), body_mass=None, **kw
) -> Design:
    """A Design whose thigh, shank and foot have given masses, COM fractions and inertias.

    For benchmarks with tabulated segment parameters (e.g. the ISB benchmark): the fractions of
    the Design are set so that spec 5.3 reproduces the given values exactly for an isotropic
    transverse inertia.

    Args:
        masses: (3,) kg, thigh, shank, foot.
        com_fracs: (3,) COM position as a fraction of p_knee, p_ankle, p_toe from the proximal joint.
        inertias: (3,) kg m^2, transverse inertia about the COM (also used for the longitudinal).
        p_knee, p_ankle, p_toe: (3,) geometry of the left side (mirrored for the right).
        p_hip: (3,) HJC in {UB}; body_mass: M (default: the sum of the masses; the HAT gets
            mass_frac 0, i.e. a massless frame at the hip).
    """
    masses = np.asarray(masses, float)
    com_fracs = np.asarray(com_fracs, float)
    inertias = np.asarray(inertias, float)
    for n, v in (("masses", masses), ("com_fracs", com_fracs), ("inertias", inertias)):
        if v.shape != (3,):
            raise ValueError(f"{n} must have shape (3,) (thigh, shank, foot), got {v.shape}")
    M = float(masses.sum()) if body_mass is None else float(body_mass)
    L = np.array([np.linalg.norm(np.asarray(p, float)) for p in (p_knee, p_ankle, p_toe)])
    rho = np.sqrt(inertias / masses) / L
    mass_frac = np.concatenate([[1.0 - masses.sum() / M], masses / M])
    mass_frac[0] = max(mass_frac[0], 0.0)
    return design_from_geometry(
        body_mass=M,
        height=kw.pop("height", 1.0),
        p_hip=p_hip,
        p_knee=p_knee,
        p_ankle=p_ankle,
        p_toe=p_toe,
        mass_frac=mass_frac,
        com_frac=np.concatenate([[WINTER["com_frac"][0]], com_fracs]),
        rho_sag=np.concatenate([[WINTER["rho"][0]], rho]),
        rho_trans=np.concatenate([[WINTER["rho"][0]], rho]),
        rho_long=np.concatenate([[WINTER["rho_long"][0]], rho]),
        **kw,
    )


def static_geometry(static_left: Mapping, static_right: Mapping | None = None) -> dict:
    """Static-trial geometry (spec 3): p_hip, p_knee, p_ankle, p_toe per side, averaged over frames.

    Args:
        static_left, static_right: segment dicts (see :func:`joint_angles`) that include the joint
            centres "HJC", "KJC", "AJC", "TOE" (T, 3) in {G}. Without ``static_right`` the right side
            is the mirror image of the left.
    Returns:
        dict with "p_hip", "p_knee", "p_ankle", "p_toe" (2, 3) and "h_mid" (3,).
    """
    sides = [static_left, static_right]
    out = {k: [] for k in ("p_hip", "p_knee", "p_ankle", "p_toe")}
    for s in sides:
        if s is None:
            for k in out:
                out[k].append(_mirror_y(out[k][0]))
            continue
        seg = _check_segments(s, need_centres=True)
        R = {k: orthonormalize(seg[k]) for k in ("R_UB", "R_TH", "R_SH", "R_FT")}

        def local(Rk, a, b):
            return jnp.mean(jnp.einsum("tji,tj->ti", Rk, b - a), axis=0)

        out["p_hip"].append(local(R["R_UB"], seg["O_UB"], seg["HJC"]))
        out["p_knee"].append(local(R["R_TH"], seg["HJC"], seg["KJC"]))
        out["p_ankle"].append(local(R["R_SH"], seg["KJC"], seg["AJC"]))
        out["p_toe"].append(local(R["R_FT"], seg["AJC"], seg["TOE"]))
    res = {k: jnp.stack(v) for k, v in out.items()}
    res["h_mid"] = jnp.mean(res["p_hip"], axis=0)
    return res


def design_from_static(
    static_left: Mapping, static_right: Mapping | None = None, body_mass=50.7, height=1.48, **kw
) -> Design:
    """A Design with the geometry of a static standing trial (spec 3) and Winter's table.

    Args: as :func:`static_geometry`, plus body_mass (kg), height (m) and any keyword of
        :func:`design_from_geometry` (table, s_ub, knobs).
    """
    g = static_geometry(static_left, static_right)
    return design_from_geometry(
        body_mass=body_mass,
        height=height,
        p_hip=g["p_hip"],
        p_knee=g["p_knee"],
        p_ankle=g["p_ankle"],
        p_toe=g["p_toe"],
        **kw,
    )


# ----------------------------------------------------------------------------- segment parameters


def _inertia_about_com(m, ell, L, rho_sag, rho_trans, rho_long):
    """Spec 5.3 generalised: I_C = m L^2 (rho_l^2 u u^T + rho_t^2 v v^T + rho_s^2 w w^T), segment frame.

    u = ell / L (long axis), v = the frame's y axis made orthogonal to u (medio-lateral), w = u x v.
    With rho_sag = rho_trans = rho this is spec 5.3's m (rho L)^2 (I - u u^T) + m (rho_l L)^2 u u^T.
    """
    dt = ell.dtype
    u = ell / L
    ey = jnp.array([0.0, 1.0, 0.0], dt)
    vy = ey - jnp.dot(ey, u) * u
    v = vy / safe_norm(vy)
    w = jnp.cross(u, v)
    return (
        m
        * L**2
        * (
            rho_long**2 * jnp.outer(u, u)
            + rho_trans**2 * jnp.outer(v, v)
            + rho_sag**2 * jnp.outer(w, w)
        )
    )


def segment_parameters(design: Design, side: str = "left"):
    """Mass, COM and inertia of the HAT, thigh, shank and foot (spec 5.3, 5.5, 11.1-11.4a).

    Args:
        design: the Design.
        side: "left" or "right".
    Returns:
        (m (4,) kg, c (4, 3) m, I_C (4, 3, 3) kg m^2): COM in each segment's frame ({UB}, {TH},
        {SH}, {FT}), inertia about the COM in that frame. Order (HAT, thigh, shank, foot).
    """
    s = _side_index(side)
    lam = design.length_scale
    h_mid = jnp.mean(design.p_hip, axis=0)
    ells = [design.s_ub, lam * design.p_knee[s], lam * design.p_ankle[s], lam * design.p_toe[s]]
    M = design.body_mass
    if design.added_mass_variant == "distributed":
        M = M + design.added_mass  # spec 5.5: fractions applied to M + m_a
    ms, cs, Is = [], [], []
    for k, ell in enumerate(ells):
        L = safe_norm(ell)
        m = design.mass_scale * design.mass_frac[k] * M
        o_prox = h_mid if k == 0 else jnp.zeros(3, ell.dtype)
        c = o_prox + design.com_frac[k] * ell  # spec 5.3: c = o_prox + f l
        I = design.inertia_scale * _inertia_about_com(
            m, ell, L, design.rho_sag[k], design.rho_trans[k], design.rho_long[k]
        )
        ms.append(m)
        cs.append(c)
        Is.append(I)
    if design.added_mass_variant == "concentrated" and side == design.added_mass_side:
        # spec 5.5: merge the point mass m_a at r_a = f_a p_A into the shank
        m, c, I = ms[2], cs[2], Is[2]
        ma = design.added_mass
        ra = design.added_mass_frac * ells[2]
        m2 = m + ma
        c2 = (m * c + ma * ra) / jnp.where(m2 > 0, m2, 1.0)
        d1, d2 = c - c2, ra - c2
        eye = jnp.eye(3, dtype=c.dtype)
        I2 = (
            I
            + m * (jnp.dot(d1, d1) * eye - jnp.outer(d1, d1))
            + ma * (jnp.dot(d2, d2) * eye - jnp.outer(d2, d2))
        )
        ms[2], cs[2], Is[2] = m2, c2, I2
    return jnp.stack(ms), jnp.stack(cs), jnp.stack(Is)


# ----------------------------------------------------------------------------- the chain

_EX, _EY, _EZ = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
_ROOT_AXES = (("prismatic", _EY), ("prismatic", _EX), ("prismatic", _EZ))
_EULER_AXES = (_EY, _EX, _EZ)  # spec 2: y, then x, then z for every rotation triple
JOINT_NAMES = (
    "root_y", "root_x", "root_z", "ub_flex", "ub_add", "ub_rot",
    "hip_flex", "hip_add", "hip_rot", "knee_flex", "knee_add", "knee_rot",
    "ankle_flex", "ankle_add", "ankle_rot",
)  # fmt: skip


def _leg_joints(design: Design, side: str, parent: int, m, c, I, length_joints: bool, prefix=""):
    """Joints and bodies of one leg (hip, thigh, knee, shank, ankle, foot) hanging off ``parent``."""
    s = _side_index(side)
    lam = design.length_scale
    dt = m.dtype
    zero3 = jnp.zeros(3, dt)
    joints, bodies = [], []
    seg_origin = {1: design.p_hip[s], 2: lam * design.p_knee[s], 3: lam * design.p_ankle[s]}
    for k, jname in ((1, "hip"), (2, "knee"), (3, "ankle")):
        origin = seg_origin[k]
        if length_joints and k in (2, 3):
            # spec 11.4b2: a massless prismatic joint along the static unit vector before the joint
            u = origin / safe_norm(origin)
            joints.append(
                Joint("prismatic", u, parent + len(joints), origin, name=f"{prefix}{jname}_len")
            )
            bodies.append(Body(jnp.zeros((), dt), zero3, jnp.zeros((3, 3), dt)))
            origin = zero3
        for a, (axis, ax_name) in enumerate(zip(_EULER_AXES, ("flex", "add", "rot"))):
            joints.append(
                Joint(
                    "revolute",
                    axis,
                    parent + len(joints),
                    origin if a == 0 else zero3,
                    name=f"{prefix}{jname}_{ax_name}",
                )
            )
            if a < 2:
                bodies.append(Body(jnp.zeros((), dt), zero3, jnp.zeros((3, 3), dt)))
            else:
                bodies.append(
                    Body(m[k], c[k], I[k], name=f"{prefix}{('thigh', 'shank', 'foot')[k - 1]}")
                )
    return joints, bodies


def _root_joints(m, c, I):
    dt = m.dtype
    zero3 = jnp.zeros(3, dt)
    joints, bodies = [], []
    for i, (kind, axis) in enumerate(_ROOT_AXES + tuple(("revolute", a) for a in _EULER_AXES)):
        joints.append(Joint(kind, axis, i - 1, zero3, name=JOINT_NAMES[i]))
        if i < 5:
            bodies.append(Body(jnp.zeros((), dt), zero3, jnp.zeros((3, 3), dt)))
        else:
            bodies.append(Body(m[0], c[0], I[0], name="hat"))
    return joints, bodies


def build(design: Design, side: str = "left", length_joints: bool = False) -> Model:
    """The 15-joint chain of spec 2 for one leg, as a generic Model.

    Args:
        design: the Design.
        side: "left" or "right" (spec 9: the right HJC, geometry and no added mass).
        length_joints: insert massless prismatic joints along the static thigh and shank axes
            before the knee and ankle joints (spec 11.4b2): 17 coordinates, ordered
            [root(6), hip(3), knee_len, knee(3), ankle_len, ankle(3)].
    Returns:
        Model with 15 (or 17) bodies; massive bodies at indices BODY_UB, BODY_TH, BODY_SH, BODY_FT
        (with length_joints: 5, 8, 12, 16). Gravity (0, 0, -design.gravity).
    """
    m, c, I = segment_parameters(design, side)
    joints, bodies = _root_joints(m, c, I)
    lj, lb = _leg_joints(design, side, 5, m, c, I, length_joints)
    g = design.gravity
    dt = m.dtype
    return Model.from_tree(
        joints + lj, bodies + lb, gravity=jnp.stack([0 * g, 0 * g, -g]), dtype=dt
    )


def build_tree(design: Design) -> Model:
    """The two-leg tree of spec 9: six root joints, the HAT, then the left and right leg branches.

    Returns:
        Model with 24 bodies: 0-5 root and HAT (as the chain), 6-14 the left leg (hip, knee,
        ankle), 15-23 the right leg. The added mass goes to ``design.added_mass_side``.
    """
    mL, cL, IL = segment_parameters(design, "left")
    mR, cR, IR = segment_parameters(design, "right")
    joints, bodies = _root_joints(mL, cL, IL)
    lj, lb = _leg_joints(design, "left", 5, mL, cL, IL, False, prefix="l_")
    rj, rb = _leg_joints(design, "right", 5, mR, cR, IR, False, prefix="r_")
    # the right branch starts again at the HAT (body 5): re-parent its first joint
    rj = [
        dataclasses.replace(j, parent=(5 if k == 0 else j.parent + len(lj)))
        for k, j in enumerate(rj)
    ]
    g = design.gravity
    return Model.from_tree(
        joints + lj + rj, bodies + lb + rb, gravity=jnp.stack([0 * g, 0 * g, -g]), dtype=mL.dtype
    )


# ----------------------------------------------------------------------------- frames from landmarks


def orthonormalize(R):
    """The nearest rotation matrix (polar / SVD projection), for (..., 3, 3)."""
    U, _, Vt = jnp.linalg.svd(R)
    d = jnp.sign(jnp.linalg.det(U @ Vt))
    D = jnp.ones(R.shape[:-1], R.dtype).at[..., 2].set(d)
    return (U * D[..., None, :]) @ Vt


def _unit(v):
    return v / safe_norm(v)[..., None]


def segment_frame(P, D, l):
    """Thigh/shank frame from landmarks (spec 1.2): z = (P - D)/|P - D|, x = l x z, y = z x x.

    Args:
        P, D: (..., 3) proximal and distal joint centres, {G}; l: (..., 3) a medio-lateral
            direction pointing to the subject's left.
    Returns:
        (..., 3, 3) rotation, columns = the frame's axes in {G}.
    """
    z = _unit(P - D)
    x = _unit(jnp.cross(l, z))
    y = jnp.cross(z, x)
    return jnp.stack([x, y, z], axis=-1)


def foot_frame(A, T, l):
    """Foot frame (spec 1.2): x = (T - A)/|T - A|, z = x x l / |x x l|, y = z x x."""
    x = _unit(T - A)
    z = _unit(jnp.cross(x, l))
    y = jnp.cross(z, x)
    return jnp.stack([x, y, z], axis=-1)


def pelvis_frame(lasi, rasi, sacr):
    """Upper-body (pelvis) frame: y from the right to the left ASIS, x forward in the pelvic plane
    (from the sacrum toward the ASIS midpoint, orthogonalised), z = x x y up (spec 1.2)."""
    y = _unit(lasi - rasi)
    a = 0.5 * (lasi + rasi) - sacr
    x = _unit(a - jnp.sum(a * y, axis=-1, keepdims=True) * y)
    z = jnp.cross(x, y)
    return jnp.stack([x, y, z], axis=-1)


def segments_from_landmarks(
    O_UB, R_UB, HJC, KJC, AJC, TOE, lateral_thigh, lateral_shank=None, lateral_foot=None
) -> dict:
    """Segment dict of one leg (see :func:`joint_angles`) from joint centres and lateral directions.

    Args:
        O_UB: (T, 3) root point; R_UB: (T, 3, 3) upper-body frame (e.g. :func:`pelvis_frame`).
        HJC, KJC, AJC, TOE: (T, 3) joint centres and toe landmark, {G}.
        lateral_thigh, lateral_shank, lateral_foot: (T, 3) directions to the subject's left (e.g.
            medial -> lateral epicondyle on the left leg, lateral -> medial on the right); the shank
            and foot default to the thigh's.
    """
    lateral_shank = lateral_thigh if lateral_shank is None else lateral_shank
    lateral_foot = lateral_shank if lateral_foot is None else lateral_foot
    return {
        "O_UB": jnp.asarray(O_UB),
        "R_UB": jnp.asarray(R_UB),
        "R_TH": segment_frame(HJC, KJC, lateral_thigh),
        "R_SH": segment_frame(KJC, AJC, lateral_shank),
        "R_FT": foot_frame(AJC, TOE, lateral_foot),
        "HJC": jnp.asarray(HJC),
        "KJC": jnp.asarray(KJC),
        "AJC": jnp.asarray(AJC),
        "TOE": jnp.asarray(TOE),
    }


# ----------------------------------------------------------------------------- joint angles


def _check_segments(segments: Mapping, need_centres: bool = False, batched: bool = True) -> dict:
    if not isinstance(segments, Mapping):
        raise ValueError(
            f"segments must be a mapping with keys {SEGMENT_KEYS}, got {type(segments).__name__}"
        )
    keys = SEGMENT_KEYS + (JOINT_CENTRE_KEYS if need_centres else ())
    missing = [k for k in keys if k not in segments]
    if missing:
        raise ValueError(f"segments is missing keys {missing} (required: {list(keys)})")
    out = {}
    T = None
    for k in keys:
        v = jnp.asarray(segments[k])
        want = (3, 3) if k.startswith("R_") else (3,)
        lead = v.shape[: v.ndim - len(want)]
        if v.shape[len(lead) :] != want or len(lead) != (1 if batched else 0):
            shape = ("(T, " if batched else "(") + ", ".join(map(str, want)) + ")"
            raise ValueError(f"segments[{k!r}] must have shape {shape}, got {v.shape}")
        if batched:
            if T is None:
                T = lead[0]
            elif lead[0] != T:
                raise ValueError(
                    f"segments[{k!r}] has {lead[0]} frames, expected {T} like the others"
                )
        vc = _concrete(v)
        if vc is not None and not np.all(np.isfinite(vc)):
            bad = np.flatnonzero(
                ~np.all(
                    np.isfinite(vc.reshape(vc.shape[0], -1) if batched else vc.reshape(1, -1)),
                    axis=1,
                )
            )
            raise ValueError(
                f"segments[{k!r}] contains NaN/inf (frames {bad[:10].tolist()}{' ...' if len(bad) > 10 else ''}): "
                "fill or cut marker gaps before computing joint angles"
            )
        out[k] = v
    if batched and T is not None and T < 1:
        raise ValueError("segments must have at least one frame")
    return out


def _relative_rotations(seg):
    R = [orthonormalize(seg[k]) for k in ("R_UB", "R_TH", "R_SH", "R_FT")]
    # eq. 1: P_D R = (G_P R)^T G_D R, with G_G R = I
    return [R[0]] + [jnp.swapaxes(R[i], -1, -2) @ R[i + 1] for i in range(3)]


def _euler_yxz(R):
    """eq. 3: (theta1, theta2, theta3) of R = Rot(y,t1) Rot(x,t2) Rot(z,t3), singular flag, c2."""
    ang, singular = matrix_to_euler(R, "YXZ", eps=SINGULAR_EPS)
    c2 = jnp.sqrt(R[1, 0] ** 2 + R[1, 1] ** 2)
    # theta2 in the two-argument form of eq. 3 (better conditioned than arcsin near 90 deg)
    th2 = jnp.arctan2(-R[1, 2], c2)
    return ang[0], th2, ang[2], singular, c2


def joint_angles_sample(segments: Mapping):
    """Joint coordinates of one frame (spec 3), without the cross-frame rules.

    Args:
        segments: dict of one frame: "R_UB", "R_TH", "R_SH", "R_FT" (3, 3) and "O_UB" (3,), {G}.
    Returns:
        (q (15,), singular (4,) bool, c2 (4,)): at gimbal lock (c2 < 1e-9) theta3 = 0 and theta1
        takes the combined angle (the library's singular branch); :func:`joint_angles` applies
        the hold-previous-theta3 rule across frames.
    """
    seg = _check_segments(segments, batched=False)
    th1, th2, th3, sing, c2 = jax.vmap(_euler_yxz)(jnp.stack(_relative_rotations(seg)))
    O = seg["O_UB"]
    q = jnp.concatenate(
        [jnp.stack([O[1], O[0], O[2]]), jnp.stack([th1, th2, th3], axis=1).reshape(-1)]
    )
    return q, sing, c2


def joint_angles(segments: Mapping, return_info: bool = False, warn: bool = True):
    """Joint coordinates q(t) of the chain from segment poses (spec 3, eqs. 1-3).

    Args:
        segments: dict with "R_UB", "R_TH", "R_SH", "R_FT" (T, 3, 3) segment orientations and
            "O_UB" (T, 3) root point, all in {G} (optional joint centres are ignored here).
            Rotations are re-orthonormalised (SVD) first.
        return_info: also return {"singular": (T, 4) bool, "c2": (T, 4)}.
        warn: emit a warning when c2 < sin(5 deg) in any frame (only for concrete inputs).
    Returns:
        q (T, 15): [Y, X, Z of O_UB, then (theta1, theta2, theta3) of (G,UB), (UB,TH), (TH,SH),
        (SH,FT)]. At gimbal lock theta3 keeps the previous frame's value (0 at the first) and
        theta1 is solved from the defined combination; theta1 and theta3 are unwrapped over time.
    Raises:
        ValueError: a missing key, a wrong shape, NaN/inf in a concrete input (naming the key and
            the frames).
    """
    seg = _check_segments(segments)
    Rrel = jnp.stack(_relative_rotations(seg), axis=1)  # (T, 4, 3, 3)
    th1, th2, th3, sing, c2 = jax.vmap(jax.vmap(_euler_yxz))(Rrel)
    T = th1.shape[0]
    # singular rule (spec 3): hold theta3 from the last regular frame (0 before any)
    idx = jnp.arange(T)[:, None] * jnp.ones((1, 4), jnp.int32)
    last = jax.lax.cummax(jnp.where(sing, -1, idx), axis=0)
    th3_hold = jnp.where(last >= 0, jnp.take_along_axis(th3, jnp.maximum(last, 0), axis=0), 0.0)
    r23 = Rrel[..., 1, 2]
    # theta2 = +pi/2 (r23 < 0): theta1 - theta3 defined; theta2 = -pi/2: theta1 + theta3 defined
    th1 = jnp.where(sing, th1 + jnp.where(r23 < 0, 1.0, -1.0) * th3_hold, th1)
    th3 = jnp.where(sing, th3_hold, th3)
    th1 = jnp.unwrap(th1, axis=0)
    th3 = jnp.unwrap(th3, axis=0)
    O = seg["O_UB"]
    q = jnp.concatenate(
        [O[:, 1:2], O[:, 0:1], O[:, 2:3], jnp.stack([th1, th2, th3], axis=2).reshape(T, 12)], axis=1
    )
    if warn:
        c2c = _concrete(c2)
        if c2c is not None and c2c.min() < WARN_C2:
            warnings.warn(
                f"joint_angles: second Euler angle within 5 deg of +-90 deg (min c2 = {c2c.min():.3g}); "
                "the joint rates are badly conditioned there",
                RuntimeWarning,
                stacklevel=2,
            )
    if return_info:
        return q, {"singular": sing, "c2": c2}
    return q


def chain_frames(design: Design, q, side: str = "left"):
    """World orientation and origin of {UB}, {TH}, {SH}, {FT} from the chain's FK (one sample).

    Returns:
        (R (4, 3, 3), o (4, 3)).
    """
    R, p = forward_kinematics(build(design, side), _arr(q, (N_DOF,), "q"))
    idx = jnp.array([BODY_UB, BODY_TH, BODY_SH, BODY_FT])
    return R[idx], p[idx]


# ----------------------------------------------------------------------------- ground wrench


def ground_wrench(design: Design, grf, cop, free_moment=0.0):
    """The ground wrench on the foot as a world spatial force (spec 7.1-7.2).

    Args:
        design: supplies ``contact_threshold`` (N).
        grf: (3,) N, force of the ground on the foot, {G}.
        cop: (3,) m, centre of pressure, {G} (may be NaN while out of contact).
        free_moment: scalar N m, free moment T_z about the vertical through the COP.
    Returns:
        (w (6,) [moment about the world origin; force], contact bool). Without contact
        (F_z <= threshold) w = 0; a NaN force is passed through (never masked).
    """
    dt = design.body_mass.dtype
    grf = _arr(grf, (3,), "grf", dt)
    cop = _arr(cop, (3,), "cop", dt)
    Tz = _arr(free_moment, (), "free_moment", dt)
    contact = ~(grf[2] <= design.contact_threshold)  # NaN counts as contact: it propagates
    F = jnp.where(contact, grf, 0.0)
    c = jnp.where(contact, cop, 0.0)
    Tz = jnp.where(contact, Tz, 0.0)
    n_O = jnp.cross(c, F) + Tz * jnp.array([0.0, 0.0, 1.0], dt)  # eq. 7.2 about the world origin
    return jnp.concatenate([n_O, F]), contact


def _f_ext(design: Design, model: Model, q, grf, cop, free_moment, cop_local, foot: int):
    if design.cop_reference == "foot_fixed":
        if cop_local is None:
            raise ValueError(
                "cop_local (the COP in the measured foot frame, see cop_in_foot) is required when "
                "design.cop_reference == 'foot_fixed'"
            )
        # spec 7.3 foot_fixed: the COP is attached to the foot: c = o_15 + R_15 r
        R, p = forward_kinematics(model, q)
        r = _arr(cop_local, (3,), "cop_local", R.dtype)
        cop = p[foot] + R[foot] @ r
    w, _ = ground_wrench(design, grf, cop, free_moment)
    return jnp.zeros((model.nb, 6), w.dtype).at[foot].set(w)


def _check_state(model: Model, q, qd, qdd):
    out = []
    for name, x in (("q", q), ("qd", qd), ("qdd", qdd)):
        x = jnp.asarray(x)
        if x.shape != (model.nb,):
            raise ValueError(f"{name} must have shape ({model.nb},), got {x.shape}")
        out.append(x)
    return out


def inverse_dynamics_sample(
    design: Design,
    q,
    qd,
    qdd,
    grf,
    cop,
    free_moment=0.0,
    side: str = "left",
    cop_local=None,
    length_joints=False,
):
    """Generalised forces of the chain at one sample (spec 6-7), by the library's RNEA.

    Args:
        design: the Design.
        q, qd, qdd: (15,) (or (17,) with length_joints) joint coordinates, rates, accelerations.
        grf: (3,) N ground force on the foot, {G}; cop: (3,) m COP, {G}; free_moment: N m.
        side: "left" or "right".
        cop_local: (3,) COP in the measured foot frame (required for cop_reference "foot_fixed").
        length_joints: the chain of spec 11.4b2 (see :func:`build`).
    Returns:
        tau (15,) (or (17,)): tau = M qdd + h + g - J_foot^T w_ext (N, N m), raw signs (spec 8.3).
    """
    model = build(design, side, length_joints)
    q, qd, qdd = _check_state(model, q, qd, qdd)
    foot = model.nb - 1
    f_ext = _f_ext(design, model, q, grf, cop, free_moment, cop_local, foot)
    return rnea(model, q, qd, qdd, f_ext)


def _check_series(name, x, T, tail, dtype):
    x = jnp.asarray(x, dtype)
    if x.shape == tail and tail == ():
        return jnp.broadcast_to(x, (T,))
    if x.shape != (T,) + tail:
        raise ValueError(f"{name} must have shape {(T,) + tail}, got {x.shape}")
    return x


def _check_nan_inputs(grf, cop, thr):
    g, c = _concrete(grf), _concrete(cop)
    if g is None or c is None:
        return
    if not np.all(np.isfinite(g)):
        bad = np.flatnonzero(~np.all(np.isfinite(g), axis=-1))
        raise ValueError(f"grf contains NaN/inf (samples {bad[:10].tolist()})")
    thr = None if thr is None else _concrete(thr)
    # with per-frame designs (design_axis=0) the threshold may vary: use the smallest
    contact = g[..., 2] > (0.0 if thr is None else float(np.min(thr)))
    badc = contact & ~np.all(np.isfinite(c), axis=-1)
    if np.any(badc):
        raise ValueError(
            f"cop contains NaN/inf where the foot is in contact (samples {np.flatnonzero(badc)[:10].tolist()})"
        )


def inverse_dynamics(
    design: Design,
    q,
    qd,
    qdd,
    grf,
    cop,
    free_moment=0.0,
    side: str = "left",
    cop_local=None,
    design_axis=None,
    length_joints: bool = False,
):
    """Joint moments over a trial: :func:`inverse_dynamics_sample` vmapped over T samples.

    Args:
        design: the Design (shared by all samples), or with ``design_axis=0`` a Design whose
            leaves have a leading T axis (per-frame geometry, spec 11.4b1).
        q, qd, qdd: (T, 15) joint coordinates, rates, accelerations.
        grf: (T, 3) N ground force on the foot, {G}; cop: (T, 3) m COP, {G} (NaN allowed out of
            contact); free_moment: scalar or (T,) N m.
        side: "left" or "right".
        cop_local: (T, 3) COP in the measured foot frame (cop_reference "foot_fixed").
        design_axis: None or 0.
        length_joints: the 17-coordinate chain of spec 11.4b2.
    Returns:
        tau (T, 15): raw generalised forces (tau[:, 6:9] hip, 9:12 knee, 12:15 ankle; N m).
    Raises:
        ValueError: bad shapes; NaN in a concrete grf, or in cop during contact.
    """
    _side_index(side)
    n = N_DOF + (2 if length_joints else 0)
    q = jnp.asarray(q)
    if q.ndim != 2 or q.shape[1] != n:
        raise ValueError(f"q must have shape (T, {n}), got {q.shape}")
    T = q.shape[0]
    dt = jnp.result_type(q, design.body_mass)
    qd = _check_series("qd", qd, T, (n,), dt)
    qdd = _check_series("qdd", qdd, T, (n,), dt)
    grf = _check_series("grf", grf, T, (3,), dt)
    cop = _check_series("cop", cop, T, (3,), dt)
    Tz = _check_series("free_moment", free_moment, T, (), dt)
    if design_axis not in (None, 0):
        raise ValueError(f"design_axis must be None or 0, got {design_axis!r}")
    _check_nan_inputs(grf, cop, design.contact_threshold)
    cl = None if cop_local is None else _check_series("cop_local", cop_local, T, (3,), dt)

    def one(d, qk, qdk, qddk, gk, ck, tk, clk):
        return inverse_dynamics_sample(d, qk, qdk, qddk, gk, ck, tk, side, clk, length_joints)

    return jax.vmap(one, in_axes=(design_axis, 0, 0, 0, 0, 0, 0, None if cl is None else 0))(
        design, q, qd, qdd, grf, cop, Tz, cl
    )


def inverse_dynamics_tree_sample(design: Design, q, qd, qdd, grf, cop, free_moment=(0.0, 0.0)):
    """Generalised forces of the two-leg tree (spec 9) at one sample.

    Args:
        q, qd, qdd: (24,) [root and HAT (6), left hip/knee/ankle (9), right (9)].
        grf, cop: (2, 3) per foot (row 0 left, row 1 right), {G}; free_moment: (2,).
    Returns:
        tau (24,).
    """
    model = build_tree(design)
    q, qd, qdd = _check_state(model, q, qd, qdd)
    dt = q.dtype
    grf = _arr(grf, (2, 3), "grf", dt)
    cop = _arr(cop, (2, 3), "cop", dt)
    Tz = _arr(free_moment, (2,), "free_moment", dt)
    wL, _ = ground_wrench(design, grf[0], cop[0], Tz[0])
    wR, _ = ground_wrench(design, grf[1], cop[1], Tz[1])
    f_ext = jnp.zeros((model.nb, 6), dt).at[14].set(wL).at[23].set(wR)
    return rnea(model, q, qd, qdd, f_ext)


# ----------------------------------------------------------------------------- joint loads


def joint_loads_sample(
    design: Design, q, qd, qdd, grf, cop, free_moment=0.0, side="left", cop_local=None
):
    """Full moment and force vectors at the hip, knee and ankle (spec 8.2), one sample.

    Returns:
        dict with, for j in ("hip", "knee", "ankle"): ``{j}_moment_world``, ``{j}_force_world``,
        ``{j}_moment_distal``, ``{j}_force_distal``, ``{j}_moment_proximal``,
        ``{j}_force_proximal`` (3,) each: the wrench the proximal segment exerts on the distal one,
        moment about the joint centre (N m, N), in {G}, the distal and the proximal segment frame;
        and ``tau`` (15,) the joint-axis projections (= :func:`inverse_dynamics_sample`).
    """
    model = build(design, side)
    q, qd, qdd = _check_state(model, q, qd, qdd)
    f_ext = _f_ext(design, model, q, grf, cop, free_moment, cop_local, BODY_FT)
    W = joint_wrenches(model, q, qd, qdd, f_ext)
    R, _ = forward_kinematics(model, q)
    out = {}
    for j, dist, prox in (
        ("hip", BODY_TH, BODY_UB),
        ("knee", BODY_SH, BODY_TH),
        ("ankle", BODY_FT, BODY_SH),
    ):
        n, f = W[dist, :3], W[dist, 3:]
        out[f"{j}_moment_world"], out[f"{j}_force_world"] = n, f
        out[f"{j}_moment_distal"], out[f"{j}_force_distal"] = R[dist].T @ n, R[dist].T @ f
        out[f"{j}_moment_proximal"], out[f"{j}_force_proximal"] = R[prox].T @ n, R[prox].T @ f
    out["tau"] = rnea(model, q, qd, qdd, f_ext)
    return out


def joint_loads(design: Design, q, qd, qdd, grf, cop, free_moment=0.0, side="left", cop_local=None):
    """:func:`joint_loads_sample` over T samples: dict of (T, 3) arrays and tau (T, 15)."""
    q = jnp.asarray(q)
    if q.ndim != 2 or q.shape[1] != N_DOF:
        raise ValueError(f"q must have shape (T, {N_DOF}), got {q.shape}")
    T = q.shape[0]
    dt = jnp.result_type(q, design.body_mass)
    Tz = _check_series("free_moment", free_moment, T, (), dt)
    _check_nan_inputs(grf, cop, design.contact_threshold)
    return jax.vmap(
        lambda *a: joint_loads_sample(design, *a[:6], side, a[6]),
        in_axes=(0, 0, 0, 0, 0, 0, None if cop_local is None else 0),
    )(q, qd, qdd, grf, cop, Tz, cop_local)


# ----------------------------------------------------------------------------- signs and mirror


def anatomical_sign(side: str = "left") -> np.ndarray:
    """Sign factors of spec 8.3 (15,): anatomical = sign * raw (1 for the six root DOFs).

    Positive = hip flexion, knee flexion, ankle dorsiflexion, adduction/varus/inversion and
    internal rotation, on both sides.
    """
    s = _side_index(side)
    lr = -1.0 if s == 0 else 1.0
    sign = np.ones(N_DOF)
    for j0, flex in ((6, -1.0), (9, 1.0), (12, -1.0)):
        sign[j0] = flex
        sign[j0 + 1] = sign[j0 + 2] = lr
    return sign


def anatomical(x, side: str = "left"):
    """q or tau (..., 15) in the anatomical sign convention of spec 8.3."""
    x = jnp.asarray(x)
    if x.shape[-1:] != (N_DOF,):
        raise ValueError(f"x must have a last axis of {N_DOF}, got {x.shape}")
    return x * jnp.asarray(anatomical_sign(side), x.dtype)


def mirror_state(q, grf, cop, free_moment):
    """The mirror image through the X-Z plane (spec 9): (S q, diag(1,-1,1) F, diag(1,-1,1) c, -T_z).

    Works for single samples or time series (last axis 15 resp. 3).
    """
    D = jnp.array([1.0, -1.0, 1.0])
    return (
        jnp.asarray(q) * jnp.asarray(MIRROR_SIGN),
        jnp.asarray(grf) * D,
        jnp.asarray(cop) * D,
        -jnp.asarray(free_moment),
    )


# ----------------------------------------------------------------------------- force plate


def plate_to_ground(
    F_p, M_p, plate_origin=(0.0, 0.0, 0.0), R_plate=None, surface=0.0, threshold=20.0
):
    """Force-plate signal -> ground force, COP and free moment on the foot (spec 7.4), one sample.

    Args:
        F_p: (3,) N, force the foot exerts on the plate, plate axes.
        M_p: (3,) N m, moment the foot exerts on the plate about the plate reference point O_p.
        plate_origin: (3,) O_p in {G}; R_plate: (3, 3) G_p R (default identity).
        surface: s, signed coordinate of the top surface along z_p from O_p (m).
        threshold: N; below it (|F_z| <= threshold) there is no contact: cop = 0, T = 0.
    Returns:
        (grf (3,), cop (3,), free_moment scalar, contact bool), {G}.
    """
    F_p = _arr(F_p, (3,), "F_p")
    dt = F_p.dtype
    M_p = _arr(M_p, (3,), "M_p", dt)
    O = _arr(plate_origin, (3,), "plate_origin", dt)
    R = jnp.eye(3, dtype=dt) if R_plate is None else _arr(R_plate, (3, 3), "R_plate", dt)
    Fz = F_p[2]
    contact = jnp.abs(Fz) > threshold
    Fz_safe = jnp.where(contact, Fz, 1.0)
    # spec 7.4: r_x = (s F_x - M_y)/F_z, r_y = (M_x + s F_y)/F_z, r_z = s
    rx = (surface * F_p[0] - M_p[1]) / Fz_safe
    ry = (M_p[0] + surface * F_p[1]) / Fz_safe
    r = jnp.where(contact, jnp.stack([rx, ry, jnp.asarray(surface, dt)]), 0.0)
    T = jnp.where(contact, M_p[2] - r[0] * F_p[1] + r[1] * F_p[0], 0.0)
    cop = jnp.where(contact, O + R @ r, 0.0)
    grf = -(R @ F_p)
    Tvec = -T * R[:, 2]  # free-moment vector on the foot
    return grf, cop, Tvec[2], contact


def ground_to_plate(grf, cop, free_moment, plate_origin=(0.0, 0.0, 0.0), R_plate=None, surface=0.0):
    """Inverse of :func:`plate_to_ground` for a horizontal plate: (F_p, M_p) in plate axes.

    M_p = r x F_p + T z_p (spec 13.9), with r the COP relative to O_p in plate axes.
    """
    grf = _arr(grf, (3,), "grf")
    dt = grf.dtype
    O = _arr(plate_origin, (3,), "plate_origin", dt)
    R = jnp.eye(3, dtype=dt) if R_plate is None else _arr(R_plate, (3, 3), "R_plate", dt)
    F_p = -(R.T @ grf)
    r = R.T @ (_arr(cop, (3,), "cop", dt) - O)
    r = r.at[2].set(surface)
    T = -jnp.asarray(free_moment, dt) / R[2, 2]
    M_p = jnp.cross(r, F_p) + T * jnp.array([0.0, 0.0, 1.0], dt)
    return F_p, M_p


# ----------------------------------------------------------------------------- walking direction


def walking_direction(O_UB) -> float:
    """+1 if the root point moves along +X over the trial, -1 along -X (concrete input only)."""
    O = np.asarray(O_UB)
    if O.ndim != 2 or O.shape[1] != 3:
        raise ValueError(f"O_UB must have shape (T, 3), got {O.shape}")
    dx = float(O[-1, 0] - O[0, 0])
    return 1.0 if dx >= 0 else -1.0


def rotate_about_z(angle, segments: Mapping | None = None, grf=None, cop=None, free_moment=None):
    """Rotate every global quantity of a trial about Z (spec 1.1; angle pi for walking in -X).

    Args:
        angle: rad; segments: dict of (T, 3, 3) rotations ("R_*") and (T, 3) points; grf, cop:
            (T, 3); free_moment: (T,) (a vertical vector: unchanged).
    Returns:
        (segments, grf, cop, free_moment) rotated (None stays None).
    """
    c, s = jnp.cos(angle), jnp.sin(angle)
    Rz = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    seg = None
    if segments is not None:
        seg = {}
        for k, v in segments.items():
            v = jnp.asarray(v)
            seg[k] = jnp.einsum("ij,...jk->...ik", Rz, v) if k.startswith("R_") else v @ Rz.T
    rot = lambda x: None if x is None else jnp.asarray(x) @ Rz.T
    return seg, rot(grf), rot(cop), free_moment


def align_walking_direction(segments: Mapping, grf=None, cop=None, free_moment=None):
    """Rotate a trial walked in -X by 180 deg about Z so that it walks along +X (spec 1.1).

    Returns:
        (segments, grf, cop, free_moment, direction) with direction the detected +1 / -1.
    """
    d = walking_direction(segments["O_UB"])
    if d > 0:
        return dict(segments), grf, cop, free_moment, d
    return (*rotate_about_z(np.pi, segments, grf, cop, free_moment), d)


# ----------------------------------------------------------------------------- gait cycle


def gait_events(t, fz, threshold=20.0):
    """Foot strikes and toe-offs from the vertical ground force (spec 8.4), by threshold crossing.

    Args:
        t: (T,) s; fz: (T,) N, F_G . Z of one plate; threshold: N.
    Returns:
        (strikes, toe_offs): numpy arrays of crossing times (linear interpolation), s.
        Edge utility on concrete data (not for jit).
    """
    t = np.asarray(t, float)
    fz = np.asarray(fz, float)
    if t.shape != fz.shape or t.ndim != 1:
        raise ValueError(f"t and fz must be 1-D of equal length, got {t.shape} and {fz.shape}")
    on = np.nan_to_num(fz, nan=0.0) > threshold
    strikes, offs = [], []
    for k in np.flatnonzero(on[1:] != on[:-1]):
        f0, f1 = np.nan_to_num(fz[k]), np.nan_to_num(fz[k + 1])
        a = (threshold - f0) / (f1 - f0) if f1 != f0 else 0.0
        tc = t[k] + a * (t[k + 1] - t[k])
        (strikes if on[k + 1] else offs).append(tc)
    return np.array(strikes), np.array(offs)


def normalize_cycle(t, y, t_start, t_end, n: int = 101):
    """Resample y(t) over one gait cycle [t_start, t_end] to 0..100 % (n points), linear interp.

    Args:
        t: (T,) s, increasing; y: (T,) or (T, k); t_start, t_end: s.
    Returns:
        (percent (n,), y (n,) or (n, k)).
    """
    t = jnp.asarray(t)
    y = jnp.asarray(y)
    if t.ndim != 1 or y.shape[0] != t.shape[0]:
        raise ValueError(
            f"y must have the length of t ({t.shape}) on its first axis, got {y.shape}"
        )
    if n < 2:
        raise ValueError(f"n must be >= 2, got {n}")
    tc = _concrete(t_start), _concrete(t_end)
    if tc[0] is not None and tc[1] is not None and not float(tc[1]) > float(tc[0]):
        raise ValueError(f"t_end must be > t_start, got {float(tc[0])} .. {float(tc[1])}")
    pct = jnp.linspace(0.0, 100.0, n)
    tq = t_start + (t_end - t_start) * pct / 100.0
    if y.ndim == 1:
        return pct, jnp.interp(tq, t, y)
    return pct, jax.vmap(lambda col: jnp.interp(tq, t, col), in_axes=1, out_axes=1)(
        y.reshape(y.shape[0], -1)
    ).reshape((n,) + y.shape[1:])


def cop_in_foot(segments: Mapping, cop):
    """COP in the measured foot frame, r = (G_FT R)^T (c_G - AJC) (spec 7.3 foot_fixed), (T, 3)."""
    seg = _check_segments(segments, need_centres=True)
    R = orthonormalize(seg["R_FT"])
    return jnp.einsum("tji,tj->ti", R, jnp.asarray(cop) - seg["AJC"])


# ----------------------------------------------------------------------------- smoothing


def smooth(t, y, fc_hz: float = 6.0, order: int = 5, **kw):
    """Quintic (order 5) Woltring-type smoothing spline with analytic derivatives (spec 4).

    A thin wrapper over :mod:`jaxkin.smoothing` (imported lazily).

    Args:
        t: (T,) s sample times; y: (T,) or (T, k) data; fc_hz: cut-off (half-amplitude, spec 4.2);
        order: spline degree 2m - 1 (5 = quintic, 3 = cubic); **kw: passed through.
    Returns:
        (y, yd, ydd) smoothed values and first and second derivatives, shapes of y.
    """
    from jaxkin import smoothing

    return smoothing.smooth(t, y, fc_hz=fc_hz, order=order, **kw)
