"""Segment tables of the gait chain: Winter (1990), de Leva (1996), the spec 5.3 inertia and the
added mass of spec 5.5 (parallel-axis merge).

The functions here know nothing of :class:`~jaxkin.mechanisms.gait_chain.design.Design`: they turn
tables and segment geometry into fractions, inertias and merged point masses, and
:func:`~jaxkin.mechanisms.gait_chain.design.segment_parameters` composes them for a Design.

References:
    D.A. Winter, Biomechanics and Motor Control of Human Movement, 2nd ed., Wiley 1990, Table 3.1
        (4.1 in the 3rd/4th eds.).
    P. de Leva, "Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters", J. Biomech.
        29 (1996) 1223-1230.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxkin.numerics import concrete, real_array
from jaxkin.spatial import safe_norm

__all__ = [
    "WINTER",
    "TABLES",
    "L_THIGH_FRAC",
    "L_SHANK_FRAC",
    "L_HAT_FRAC",
    "HIP_HALF_WIDTH_FRAC",
    "FOOT_LENGTH_DEFAULT",
    "ADDED_MASS_VARIANTS",
    "table_fractions",
    "read_de_leva",
    "inertia_about_com",
    "merge_point_mass",
]

# Winter (1990) anthropometric table, (HAT, thigh, shank, foot): mass / M, COM from proximal / L,
# radius of gyration about the COM / L (spec 5.1); longitudinal radii: de Leva female (spec 5.3)
WINTER = {
    "mass_frac": (0.678, 0.100, 0.0465, 0.0145),
    "com_frac": (0.626, 0.433, 0.433, 0.500),
    "rho": (0.496, 0.323, 0.302, 0.475),
    "rho_long": (0.171, 0.162, 0.092, 0.139),
}
TABLES = ("winter", "de_leva_female", "de_leva_male")
# fallback lengths from the Drillis-Contini proportions (spec 5.3), fractions of height
L_THIGH_FRAC, L_SHANK_FRAC, L_HAT_FRAC = 0.245, 0.246, 0.288
# defaults of this package (the source gives none): hip half-width / H, ankle-to-MT2 length (m)
HIP_HALF_WIDTH_FRAC = 0.047
FOOT_LENGTH_DEFAULT = 0.12
# spec 5.5: the added mass as a point mass on the shank, or spread over the body fractions
ADDED_MASS_VARIANTS = ("concentrated", "distributed")


def table_fractions(table: str) -> dict:
    """Per-segment fractions of a named table, (HAT, thigh, shank, foot).

    Args:
        table: "winter", "de_leva_female" or "de_leva_male" (see :func:`read_de_leva`).
    Returns:
        dict of (4,) tuples: mass_frac, com_frac, rho_sag, rho_trans, rho_long. Winter gives one
        transverse radius: rho_sag = rho_trans = Winter's rho (spec 5.3).
    Raises:
        ValueError: an unknown table.
    """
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

    Read from ``BSP_ZdeLeva.txt`` in the package data (:func:`jaxkin.data_paths.external_dir`).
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
    Raises:
        ValueError: sex not "F" or "M".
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


def inertia_about_com(m, ell, L, rho_sag, rho_trans, rho_long):
    """Spec 5.3 generalised: I_C = m L^2 (rho_l^2 u u^T + rho_t^2 v v^T + rho_s^2 w w^T).

    u = ell / L (long axis), v = the frame's y axis made orthogonal to u (medio-lateral), w = u x v.
    With rho_sag = rho_trans = rho this is spec 5.3's m (rho L)^2 (I - u u^T) + m (rho_l L)^2 u u^T.

    Args:
        m: segment mass (kg); ell: (3,) proximal -> distal joint vector in the segment frame (m);
        L: |ell| (m); rho_sag, rho_trans, rho_long: radii of gyration / L about w, v, u.
    Returns:
        (3, 3) inertia about the COM in the segment frame (kg m^2).
    """
    m, L = real_array(m, "m", ()), real_array(L, "L", ())
    rho_sag, rho_trans = real_array(rho_sag, "rho_sag", ()), real_array(rho_trans, "rho_trans", ())
    rho_long = real_array(rho_long, "rho_long", ())
    ell = real_array(ell, "ell", (3,))
    Lc = concrete(L, float)
    if Lc is not None and Lc < 0:
        raise ValueError(f"L must be >= 0 (m), got {float(Lc)}")
    dt = ell.dtype
    # L = 0 (a point segment): I_C = 0, with finite values and gradients (u unused there)
    u = ell / jnp.where(L > 0, L, 1.0)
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


def merge_point_mass(m, c, I, ma, ra):
    """A rigid body with a point mass added (spec 5.5, concentrated): parallel-axis theorem.

    Args:
        m: body mass (kg); c: (3,) its COM (m); I: (3, 3) its inertia about c (kg m^2);
        ma: the point mass (kg); ra: (3,) where it sits (m), same frame as c.
    Returns:
        (m2, c2 (3,), I2 (3, 3)): the merged mass, COM and inertia about the new COM.
    """
    m, ma = real_array(m, "m", ()), real_array(ma, "ma", ())
    c, ra = real_array(c, "c", (3,)), real_array(ra, "ra", (3,))
    I = real_array(I, "I", (3, 3))
    m2 = m + ma
    c2 = (m * c + ma * ra) / jnp.where(m2 > 0, m2, 1.0)
    d1, d2 = c - c2, ra - c2
    eye = jnp.eye(3, dtype=c.dtype)
    I2 = (
        I
        + m * (jnp.dot(d1, d1) * eye - jnp.outer(d1, d1))
        + ma * (jnp.dot(d2, d2) * eye - jnp.outer(d2, d2))
    )
    return m2, c2, I2
