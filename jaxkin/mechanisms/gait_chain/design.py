"""The Design of the gait chain: subject, static geometry, segment fractions and study knobs.

:class:`Design` is a frozen dataclass pytree (numbers are leaves, so designs vmap and take
gradients; the three string options are static). The factories build one from the subject and
the static geometry (:func:`design_from_geometry`, spec 5.3 fallbacks for missing pieces) or from
tabulated segment parameters (:func:`design_from_segment_params`); a static standing trial is read
by :func:`jaxkin.mechanisms.gait_chain.frames.design_from_static`. :func:`segment_parameters`
turns a Design into the mass, COM and inertia of the four massive segments (spec 5.3, 5.5, 11).

Arrays of per-side geometry are ``(2, 3)``: row 0 left, row 1 right. Per-segment fractions are
``(4,)`` in the order (HAT, thigh, shank, foot). The added mass is not scaled by ``mass_scale``
(it is a real load, not a body fraction).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.mechanisms.gait_chain.anthropometry import (
    ADDED_MASS_VARIANTS,
    FOOT_LENGTH_DEFAULT,
    HIP_HALF_WIDTH_FRAC,
    L_HAT_FRAC,
    L_SHANK_FRAC,
    L_THIGH_FRAC,
    WINTER,
    inertia_about_com,
    merge_point_mass,
    table_fractions,
)
from jaxkin.numerics import concrete, real_array
from jaxkin.spatial import safe_norm

__all__ = [
    "SEGMENTS",
    "SIDES",
    "N_DOF",
    "COP_REFERENCES",
    "Design",
    "design_from_geometry",
    "design_from_segment_params",
    "segment_parameters",
    "check_shape",
    "side_index",
    "mirror_y",
]

SEGMENTS = ("hat", "thigh", "shank", "foot")
SIDES = ("left", "right")
N_DOF = 15
COP_REFERENCES = ("world", "foot_fixed")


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


def check_shape(x, shape, name, dtype=None):
    """``x`` as a real JAX array of ``dtype``; raises ValueError naming ``name`` unless of ``shape``.

    None, a string, a complex or non-numeric value is refused as by
    :func:`jaxkin.numerics.real_array` (integer input becomes float); ``shape`` is exact.
    """
    x = real_array(x, name)
    if dtype is not None:
        x = x.astype(dtype)
    if x.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {shape}, got {x.shape}")
    return x


def side_index(side: str) -> int:
    """0 for "left", 1 for "right" (the row of the per-side arrays); ValueError naming ``side``."""
    if side not in SIDES:
        raise ValueError(f"side must be one of {SIDES}, got {side!r}")
    return SIDES.index(side)


def mirror_y(v):
    """The mirror image of a point or vector (..., 3) through the X-Z plane (y -> -y)."""
    v = real_array(v, "v")
    if v.ndim < 1 or v.shape[-1] != 3:
        raise ValueError(f"v must be a point or vector of shape (..., 3), got shape {v.shape}")
    return v * jnp.array([1.0, -1.0, 1.0], v.dtype)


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
    M = real_array(body_mass, "body_mass").astype(dtype)
    H = real_array(height, "height").astype(dtype)
    for name, v in (("body_mass", M), ("height", H)):
        if v.shape != ():
            raise ValueError(f"{name} must be a scalar, got shape {v.shape}")
        vc = concrete(v)
        if vc is not None and not float(vc) > 0:
            raise ValueError(f"{name} must be > 0, got {float(vc)}")

    def per_side(v, default_left, name):
        if v is None:
            v = default_left
        v = jnp.asarray(v, dtype)
        if v.shape == (3,):
            v = jnp.stack([v, mirror_y(v).astype(dtype)])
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
    s_ub = check_shape(
        jnp.stack([z, z, L_HAT_FRAC * H]) if s_ub is None else s_ub, (3,), "s_ub", dtype
    )
    frac = table_fractions(table)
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
    Raises:
        ValueError: naming the argument: a shape other than (3,), None, a string or complex
        value, a mass <= 0, an inertia < 0, a zero-length p_knee / p_ankle / p_toe (the radius
        of gyration divides by it), a body_mass that is not a scalar > 0 (concrete input only:
        the fractions are computed with numpy).
    """
    arrs = {}
    for n, v in (("masses", masses), ("com_fracs", com_fracs), ("inertias", inertias)):
        a = np.asarray(check_shape(v, (3,), n), float)
        arrs[n] = a
    masses, com_fracs, inertias = arrs["masses"], arrs["com_fracs"], arrs["inertias"]
    if not np.all(masses > 0):  # NaN fails too: the fractions divide by the masses
        raise ValueError(f"masses must be > 0 kg (thigh, shank, foot), got {masses}")
    if not np.all(inertias >= 0):
        raise ValueError(f"inertias must be >= 0 kg m^2 (thigh, shank, foot), got {inertias}")
    if body_mass is None:
        M = float(masses.sum())
    else:
        M = float(check_shape(body_mass, (), "body_mass"))
        if not M > 0:
            raise ValueError(f"body_mass must be a scalar > 0 kg, got {M}")
    L = []
    for n, p in (("p_knee", p_knee), ("p_ankle", p_ankle), ("p_toe", p_toe)):
        L.append(float(np.linalg.norm(np.asarray(check_shape(p, (3,), n), float))))
        if not L[-1] > 0:
            raise ValueError(f"{n} must be a nonzero (3,) vector (a segment length), got {p!r}")
    L = np.array(L)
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


# ----------------------------------------------------------------------------- segment parameters


def segment_parameters(design: Design, side: str = "left"):
    """Mass, COM and inertia of the HAT, thigh, shank and foot (spec 5.3, 5.5, 11.1-11.4a).

    Args:
        design: the Design.
        side: "left" or "right".
    Returns:
        (m (4,) kg, c (4, 3) m, I_C (4, 3, 3) kg m^2): COM in each segment's frame ({UB}, {TH},
        {SH}, {FT}), inertia about the COM in that frame. Order (HAT, thigh, shank, foot).
    """
    if not isinstance(design, Design):
        raise ValueError(f"design must be a gait_chain Design, got {type(design).__name__}")
    s = side_index(side)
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
        I = design.inertia_scale * inertia_about_com(
            m, ell, L, design.rho_sag[k], design.rho_trans[k], design.rho_long[k]
        )
        ms.append(m)
        cs.append(c)
        Is.append(I)
    if design.added_mass_variant == "concentrated" and side == design.added_mass_side:
        # spec 5.5: merge the point mass m_a at r_a = f_a p_A into the shank
        ra = design.added_mass_frac * ells[2]
        ms[2], cs[2], Is[2] = merge_point_mass(ms[2], cs[2], Is[2], design.added_mass, ra)
    return jnp.stack(ms), jnp.stack(cs), jnp.stack(Is)
