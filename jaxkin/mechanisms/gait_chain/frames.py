"""Segment frames from landmarks, joint angles (spec 1.2, 3) and the static trial of the gait chain.

A trial enters the chain as a *segment dict*: "R_UB", "R_TH", "R_SH", "R_FT" (T, 3, 3) segment
orientations (columns = the frame's axes in {G}) and "O_UB" (T, 3) the root point, optionally with
the joint centres "HJC", "KJC", "AJC", "TOE" (T, 3). :func:`segments_from_landmarks` builds one
from joint centres and lateral directions; :func:`joint_angles` turns it into q (T, 15) by the
YXZ Euler angles of the relative rotations (spec 3, eqs. 1-3), with the gimbal-lock rule across
frames; :func:`smooth` gives q, qd, qdd (spec 4). A static standing trial gives the Design's
geometry (:func:`static_geometry`, :func:`design_from_static`).

NaN inputs raise ``ValueError`` when the inputs are concrete (eager calls); inside ``jit`` they
cannot be checked and propagate as NaN (never masked).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.mechanisms.gait_chain.design import Design, design_from_geometry, mirror_y
from jaxkin.numerics import concrete, det_small, real_array
from jaxkin.spatial import matrix_to_euler, safe_norm

__all__ = [
    "SEGMENT_KEYS",
    "JOINT_CENTRE_KEYS",
    "SINGULAR_EPS",
    "WARN_C2",
    "orthonormalize",
    "segment_frame",
    "foot_frame",
    "pelvis_frame",
    "segments_from_landmarks",
    "check_segments",
    "joint_angles_sample",
    "joint_angles",
    "static_geometry",
    "design_from_static",
    "smooth",
]

SEGMENT_KEYS = ("R_UB", "R_TH", "R_SH", "R_FT", "O_UB")
JOINT_CENTRE_KEYS = ("HJC", "KJC", "AJC", "TOE")
# spec 3: gimbal lock threshold on c2, and the warning threshold sin(5 deg)
SINGULAR_EPS = 1e-9
WARN_C2 = float(np.sin(np.deg2rad(5.0)))


def orthonormalize(R):
    """The nearest rotation matrix (polar / SVD projection), for (..., 3, 3)."""
    R = real_array(R, "R")
    if R.ndim < 2 or R.shape[-2:] != (3, 3):
        raise ValueError(f"R must be a (..., 3, 3) matrix, got shape {R.shape}")
    U, _, Vt = jnp.linalg.svd(R)
    d = jnp.sign(det_small(U @ Vt))
    D = jnp.ones(R.shape[:-1], R.dtype).at[..., 2].set(d)
    return (U * D[..., None, :]) @ Vt


def _unit(v):
    return v / safe_norm(v)[..., None]


def _points(**named):
    """The (..., 3) marker arrays ``named`` (name=value) as real arrays whose batch shapes
    broadcast, else ValueError naming the offending argument."""
    out, shape, first = [], None, None
    for name, x in named.items():
        x = real_array(x, name)
        if x.ndim == 0 or x.shape[-1] != 3:
            raise ValueError(f"{name} must be a (..., 3) point array (m), got shape {x.shape}")
        try:
            shape = x.shape if shape is None else jnp.broadcast_shapes(shape, x.shape)
        except ValueError:
            raise ValueError(
                f"{name} must broadcast with {first}: shapes {x.shape} and {shape}"
            ) from None
        first = first or name
        out.append(x)
    return [jnp.broadcast_to(x, shape) for x in out]  # one (..., 3) shape for every point


def segment_frame(P, D, l):
    """Thigh/shank frame from landmarks (spec 1.2): z = (P - D)/|P - D|, x = l x z, y = z x x.

    Args:
        P, D: (..., 3) proximal and distal joint centres, {G}; l: (..., 3) a medio-lateral
            direction pointing to the subject's left.
    Returns:
        (..., 3, 3) rotation, columns = the frame's axes in {G}.
    """
    P, D, l = _points(P=P, D=D, l=l)
    z = _unit(P - D)
    x = _unit(jnp.cross(l, z))
    y = jnp.cross(z, x)
    return jnp.stack([x, y, z], axis=-1)


def foot_frame(A, T, l):
    """Foot frame (spec 1.2): x = (T - A)/|T - A|, z = x x l / |x x l|, y = z x x."""
    A, T, l = _points(A=A, T=T, l=l)
    x = _unit(T - A)
    z = _unit(jnp.cross(x, l))
    y = jnp.cross(z, x)
    return jnp.stack([x, y, z], axis=-1)


def pelvis_frame(lasi, rasi, sacr):
    """Upper-body (pelvis) frame: y from the right to the left ASIS, x forward in the pelvic plane
    (from the sacrum toward the ASIS midpoint, orthogonalised), z = x x y up (spec 1.2)."""
    lasi, rasi, sacr = _points(lasi=lasi, rasi=rasi, sacr=sacr)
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
    Raises:
        ValueError: naming the argument: None, a string or complex value, a point array that is
        not (..., 3) or does not broadcast with the others, an R_UB that is not (..., 3, 3).
    """
    lateral_shank = lateral_thigh if lateral_shank is None else lateral_shank
    lateral_foot = lateral_shank if lateral_foot is None else lateral_foot
    # checked here under the caller's names (segment_frame / foot_frame name theirs P, D, l)
    (O_UB,) = _points(O_UB=O_UB)
    shape = O_UB.shape
    pts = {}
    for name, x in (("HJC", HJC), ("KJC", KJC), ("AJC", AJC), ("TOE", TOE)):
        (pts[name],) = _points(**{name: x})
        if pts[name].shape != shape:
            raise ValueError(f"{name} must have the shape of O_UB {shape}, got {pts[name].shape}")
    for name, x in (
        ("lateral_thigh", lateral_thigh),
        ("lateral_shank", lateral_shank),
        ("lateral_foot", lateral_foot),
    ):
        (x,) = _points(**{name: x})
        try:
            ok = jnp.broadcast_shapes(x.shape, shape) == shape
        except ValueError:
            ok = False
        if not ok:
            raise ValueError(
                f"{name} must be (3,) or broadcast to the shape of O_UB {shape}, got {x.shape}"
            )
        pts[name] = jnp.broadcast_to(x, shape)
    HJC, KJC, AJC, TOE = (pts[k] for k in ("HJC", "KJC", "AJC", "TOE"))
    l_th, l_sh, l_ft = (pts[k] for k in ("lateral_thigh", "lateral_shank", "lateral_foot"))
    R_UB = real_array(R_UB, "R_UB")
    if R_UB.shape != O_UB.shape[:-1] + (3, 3):
        raise ValueError(
            f"R_UB must have shape {O_UB.shape[:-1] + (3, 3)} (a rotation per O_UB point), "
            f"got {R_UB.shape}"
        )
    return {
        "O_UB": O_UB,
        "R_UB": R_UB,
        "R_TH": segment_frame(HJC, KJC, l_th),
        "R_SH": segment_frame(KJC, AJC, l_sh),
        "R_FT": foot_frame(AJC, TOE, l_ft),
        "HJC": HJC,
        "KJC": KJC,
        "AJC": AJC,
        "TOE": TOE,
    }


# ----------------------------------------------------------------------------- joint angles


def check_segments(segments: Mapping, need_centres: bool = False, batched: bool = True) -> dict:
    """Validate a segment dict: keys, shapes, equal frame counts, finite concrete values.

    Args:
        segments: the segment dict (see :func:`joint_angles`).
        need_centres: also require the joint centres "HJC", "KJC", "AJC", "TOE".
        batched: (T, ...) arrays (True) or one frame (False).
    Returns:
        dict of the required keys as JAX arrays.
    Raises:
        ValueError: a missing key, a wrong shape, NaN/inf in a concrete input (naming the key and
            the frames).
    """
    if not isinstance(segments, Mapping):
        raise ValueError(
            f"segments must be a mapping with keys {SEGMENT_KEYS}, got {type(segments).__name__}"
        )
    for name, flag in (("need_centres", need_centres), ("batched", batched)):
        if not isinstance(flag, bool | np.bool_):
            raise ValueError(f"{name} must be True or False, got {flag!r}")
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
        vc = concrete(v)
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


_ROT_KEYS = ("R_UB", "R_TH", "R_SH", "R_FT")


def _orthonormalize_segments(seg):
    """The four segment rotations orthonormalised by one batched SVD (one LAPACK call: independent
    calls can deadlock XLA:CPU under JAX's default flags, see jaxkin.testing.concurrent_lapack_pairs)."""
    Rs = jnp.broadcast_arrays(*(jnp.asarray(seg[k]) for k in _ROT_KEYS))
    return tuple(orthonormalize(jnp.stack(Rs)))


def _relative_rotations(seg):
    R = list(_orthonormalize_segments(seg))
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
    seg = check_segments(segments, batched=False)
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
    seg = check_segments(segments)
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
        c2c = concrete(c2)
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


# ----------------------------------------------------------------------------- static trial


def static_geometry(static_left: Mapping, static_right: Mapping | None = None) -> dict:
    """Static-trial geometry (spec 3): p_hip, p_knee, p_ankle, p_toe per side, averaged over frames.

    Args:
        static_left, static_right: segment dicts (see :func:`joint_angles`) that include the joint
            centres "HJC", "KJC", "AJC", "TOE" (T, 3) in {G}. Without ``static_right`` the right side
            is the mirror image of the left.
    Returns:
        dict with "p_hip", "p_knee", "p_ankle", "p_toe" (2, 3) and "h_mid" (3,).
    """
    if not isinstance(static_left, Mapping):
        raise ValueError(
            f"static_left must be a segment mapping (the right side may be None, mirrored), got "
            f"{type(static_left).__name__}"
        )
    sides = [static_left, static_right]
    out = {k: [] for k in ("p_hip", "p_knee", "p_ankle", "p_toe")}
    for s in sides:
        if s is None:
            for k in out:
                out[k].append(mirror_y(out[k][0]))
            continue
        seg = check_segments(s, need_centres=True)
        R = dict(zip(_ROT_KEYS, _orthonormalize_segments(seg)))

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
