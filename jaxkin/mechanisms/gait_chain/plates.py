"""Force plates and the ground wrench of the gait chain (spec 7).

:func:`plate_to_ground` turns a plate's force and moment (plate axes, about its reference point)
into the ground force, centre of pressure and free moment on the foot in {G} (spec 7.4);
:func:`ground_to_plate` is its inverse (spec 13.9). :func:`ground_wrench` makes the world spatial
force [moment about the world origin; force] that the inverse dynamics applies on the foot body
(spec 7.1-7.2, with the contact threshold); :func:`cop_in_foot` gives the COP in the measured foot
frame for ``cop_reference="foot_fixed"`` (spec 7.3).
"""

from __future__ import annotations

from collections.abc import Mapping

import jax
import jax.numpy as jnp

from jaxkin.mechanisms.gait_chain.design import Design, check_shape
from jaxkin.mechanisms.gait_chain.frames import check_segments, orthonormalize
from jaxkin.numerics import real_array

__all__ = [
    "plate_to_ground",
    "plate_series_to_ground",
    "ground_to_plate",
    "ground_wrench",
    "cop_in_foot",
]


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
    Raises:
        ValueError: naming the argument: a shape other than the above, None (but R_plate), a
        string or complex value (traced values are checked for shape and dtype only).
    """
    F_p = check_shape(F_p, (3,), "F_p")
    dt = F_p.dtype
    M_p = check_shape(M_p, (3,), "M_p", dt)
    O = check_shape(plate_origin, (3,), "plate_origin", dt)
    R = jnp.eye(3, dtype=dt) if R_plate is None else check_shape(R_plate, (3, 3), "R_plate", dt)
    surface = check_shape(surface, (), "surface", dt)
    threshold = check_shape(threshold, (), "threshold", dt)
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


def plate_series_to_ground(
    F_p, M_p, plate_origin=(0.0, 0.0, 0.0), R_plate=None, surface=0.0, threshold=20.0
):
    """:func:`plate_to_ground` over a time series (vmapped over the first axis).

    Args:
        F_p, M_p: (T, 3) plate force (N) and moment about O_p (N m), plate axes; plate_origin,
            R_plate, surface, threshold: as :func:`plate_to_ground` (shared by all samples).
    Returns:
        (grf (T, 3), cop (T, 3), free_moment (T,), contact (T,) bool), {G}; cop = 0 and
        free_moment = 0 where the plate is not loaded (|F_z| <= threshold).
    """
    F_p = real_array(F_p, "F_p")
    if F_p.ndim != 2 or F_p.shape[1] != 3:
        raise ValueError(f"F_p must have shape (T, 3), got {F_p.shape}")
    M_p = real_array(M_p, "M_p").astype(F_p.dtype)
    if M_p.shape != F_p.shape:
        raise ValueError(f"M_p must have the shape of F_p {F_p.shape}, got {M_p.shape}")
    # the per-sample arguments are shared by all samples: checked here, outside the vmap
    plate_origin = check_shape(plate_origin, (3,), "plate_origin", F_p.dtype)
    if R_plate is not None:
        R_plate = check_shape(R_plate, (3, 3), "R_plate", F_p.dtype)
    surface = check_shape(surface, (), "surface", F_p.dtype)
    threshold = check_shape(threshold, (), "threshold", F_p.dtype)
    return jax.vmap(plate_to_ground, in_axes=(0, 0, None, None, None, None))(
        F_p, M_p, plate_origin, R_plate, surface, threshold
    )


def ground_to_plate(grf, cop, free_moment, plate_origin=(0.0, 0.0, 0.0), R_plate=None, surface=0.0):
    """Inverse of :func:`plate_to_ground` for a horizontal plate: (F_p, M_p) in plate axes.

    M_p = r x F_p + T z_p (spec 13.9), with r the COP relative to O_p in plate axes.

    Args:
        grf, cop: (3,) {G}; free_moment: scalar N m; plate_origin, R_plate, surface: as
            :func:`plate_to_ground`.
    Raises:
        ValueError: naming the argument: a shape other than the above, None (but R_plate), a
        string or complex value.
    """
    grf = check_shape(grf, (3,), "grf")
    dt = grf.dtype
    cop = check_shape(cop, (3,), "cop", dt)
    Tz = check_shape(free_moment, (), "free_moment", dt)
    O = check_shape(plate_origin, (3,), "plate_origin", dt)
    R = jnp.eye(3, dtype=dt) if R_plate is None else check_shape(R_plate, (3, 3), "R_plate", dt)
    surface = check_shape(surface, (), "surface", dt)
    F_p = -(R.T @ grf)
    r = R.T @ (cop - O)
    r = r.at[2].set(surface)
    T = -Tz / R[2, 2]
    M_p = jnp.cross(r, F_p) + T * jnp.array([0.0, 0.0, 1.0], dt)
    return F_p, M_p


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
    if not isinstance(design, Design):
        raise ValueError(f"design must be a gait_chain Design, got {type(design).__name__}")
    dt = design.body_mass.dtype
    grf = check_shape(grf, (3,), "grf", dt)
    cop = check_shape(cop, (3,), "cop", dt)
    Tz = check_shape(free_moment, (), "free_moment", dt)
    contact = ~(grf[2] <= design.contact_threshold)  # NaN counts as contact: it propagates
    F = jnp.where(contact, grf, 0.0)
    c = jnp.where(contact, cop, 0.0)
    Tz = jnp.where(contact, Tz, 0.0)
    n_O = jnp.cross(c, F) + Tz * jnp.array([0.0, 0.0, 1.0], dt)  # eq. 7.2 about the world origin
    return jnp.concatenate([n_O, F]), contact


def cop_in_foot(segments: Mapping, cop):
    """COP in the measured foot frame, r = (G_FT R)^T (c_G - AJC) (spec 7.3 foot_fixed), (T, 3).

    Args:
        segments: the measured segments (see :func:`frames.check_segments`), T samples.
        cop: (T, 3) m, {G}.
    Raises:
        ValueError: naming the argument: bad segments, or a cop of another shape, None, a string
        or complex value.
    """
    seg = check_segments(segments, need_centres=True)
    R = orthonormalize(seg["R_FT"])
    cop = check_shape(cop, seg["AJC"].shape, "cop", R.dtype)
    return jnp.einsum("tji,tj->ti", R, cop - seg["AJC"])
