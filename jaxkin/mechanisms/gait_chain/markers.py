"""Joint centres of the conventional gait model from Plug-in Gait / Helen Hayes markers.

The marker set (lower body): LASI, RASI (anterior superior iliac spines), SACR (or LPSI and RPSI,
whose midpoint stands in for it), and per side (prefix L or R) THI (thigh wand), KNE (lateral
femoral epicondyle), TIB (shank wand), ANK (lateral malleolus), TOE (2nd metatarsal head), HEE
(heel, optional). This module gives the pure constructions of the conventional gait model:

- the pelvis frame (:func:`pelvis_axes`, origin at the mid-ASIS, :func:`pelvis_origin`);
- the hip joint centre by the regression of Davis et al. (1991) (:func:`hip_joint_centre_davis`)
  or of Harrington et al. (2007) (:func:`hip_joint_centre_harrington`);
- the knee and ankle joint centres by the chord construction (:func:`chord_joint_centre`,
  :func:`knee_joint_centre`, :func:`ankle_joint_centre`);
- subject measures (:class:`Subject`) from arguments or a small TOML file
  (:func:`read_subject_toml`), with documented fallbacks for the missing ones
  (:func:`subject_measures`).

Units: metres (the published regressions in mm are converted). Lab / pelvis axes as in spec 1:
x anterior, y to the subject's left, z up. The geometric functions broadcast over leading axes
(one sample or a time series), contain no ``jax.jit`` and are safe under ``jax.vmap``/``jit``.

Static-trial offsets of the commercial model (thigh and shank rotation offsets from the KAD,
tibial torsion, the foot's plantarflexion and rotation offsets) are not applied here: they need a
static trial, which the sample files do not carry (see the gait_c3d study's notes).

References:
    R.B. Davis, S. Ounpuu, D. Tyburski, J.R. Gage, "A gait analysis data collection and reduction
        technique", Hum. Mov. Sci. 10 (1991) 575-587 (hip regression, chord construction).
    M.P. Kadaba, H.K. Ramakrishnan, M.E. Wootten, "Measurement of lower extremity kinematics
        during level walking", J. Orthop. Res. 8 (1990) 383-392 (the Helen Hayes marker set).
    M.E. Harrington, A.B. Zavatsky, S.E.M. Lawson, Z. Yuan, T.N. Theologis, "Prediction of the hip
        joint centre in adults, children, and patients with cerebral palsy based on magnetic
        resonance imaging", J. Biomech. 40 (2007) 595-602.
    D.A. Winter, Biomechanics and Motor Control of Human Movement, 4th ed., Wiley 2009, Fig. 4.1
        (segment lengths as fractions of height).
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from jaxkin.mechanisms.gait_chain.frames import _points, pelvis_frame
from jaxkin.numerics import real_array, safe_norm, safe_sqrt

__all__ = [
    "DAVIS_THETA_RAD",
    "DAVIS_BETA_RAD",
    "DEFAULT_MARKER_DIAMETER",
    "LEG_LENGTH_FRAC",
    "KNEE_WIDTH_FRAC",
    "ANKLE_WIDTH_FRAC",
    "SUBJECT_KEYS",
    "HJC_METHODS",
    "Subject",
    "pelvis_origin",
    "pelvis_axes",
    "sacrum",
    "hip_joint_centre_davis",
    "hip_joint_centre_harrington",
    "chord_joint_centre",
    "knee_joint_centre",
    "ankle_joint_centre",
    "read_subject_toml",
    "subject_measures",
    "leg_length_from_markers",
]

# Davis et al. (1991): the HJC lies at angle theta = 28.4 deg and beta = 18 deg in the pelvis
# frame (the values as used by the conventional gait model, 0.5 rad and 0.314 rad)
DAVIS_THETA_RAD = 0.5
DAVIS_BETA_RAD = 0.314
# a 14 mm marker, the common Plug-in Gait size; used only when the file and the subject omit it
DEFAULT_MARKER_DIAMETER = 0.014
# Winter (2009) Fig. 4.1: greater trochanter 0.530 H, lateral malleolus 0.039 H above the floor:
# trochanter-to-malleolus 0.491 H, this package's stand-in for the ASIS-to-malleolus leg length
LEG_LENGTH_FRAC = 0.491
# knee and ankle widths as fractions of height (typical adult skin-to-skin widths, ~100 mm and
# ~70 mm at H = 1.75 m): this package's choice when neither the subject nor medial markers give
# them; every value from here is reported as an estimate
KNEE_WIDTH_FRAC = 0.057
ANKLE_WIDTH_FRAC = 0.040
HJC_METHODS = ("davis", "harrington")

SUBJECT_KEYS = (
    "mass_kg",
    "height_m",
    "left_leg_length_m",
    "right_leg_length_m",
    "left_knee_width_m",
    "right_knee_width_m",
    "left_ankle_width_m",
    "right_ankle_width_m",
    "marker_diameter_m",
)


def _lengths(**named):
    """Real arrays of the scalar-like arguments ``named``, else ValueError naming the argument."""
    return [real_array(x, name) for name, x in named.items()]


def _rotation(R_pelvis):
    R = real_array(R_pelvis, "R_pelvis")
    if R.ndim < 2 or R.shape[-2:] != (3, 3):
        raise ValueError(f"R_pelvis must be a (..., 3, 3) rotation, got shape {R.shape}")
    return R


def _unit(v):
    return v / safe_norm(v)[..., None]


def _side_sign(side: str) -> float:
    if side not in ("left", "right"):
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    return 1.0 if side == "left" else -1.0


# ----------------------------------------------------------------------------- pelvis


def sacrum(sacr=None, lpsi=None, rpsi=None):
    """The sacral point: SACR, or the midpoint of LPSI and RPSI when SACR is not given (..., 3)."""
    if sacr is not None:
        return _points(sacr=sacr)[0]
    if lpsi is None or rpsi is None:
        raise ValueError("sacrum needs sacr, or both lpsi and rpsi")
    lpsi, rpsi = _points(lpsi=lpsi, rpsi=rpsi)
    return 0.5 * (lpsi + rpsi)


def pelvis_origin(lasi, rasi):
    """Origin of the conventional-gait-model pelvis: the midpoint of the two ASIS markers (..., 3)."""
    lasi, rasi = _points(lasi=lasi, rasi=rasi)
    return 0.5 * (lasi + rasi)


def pelvis_axes(lasi, rasi, sacr):
    """Pelvis orientation (Davis et al. 1991): y from RASI to LASI, x forward in the plane of the
    three markers (from the sacrum toward the mid-ASIS, made orthogonal to y), z = x x y up.

    Args:
        lasi, rasi, sacr: (..., 3) marker positions (m), lab frame.
    Returns:
        (..., 3, 3) rotation, columns = the pelvis axes in the lab frame (= :func:`pelvis_frame`).
    """
    return pelvis_frame(*_points(lasi=lasi, rasi=rasi, sacr=sacr))


# ----------------------------------------------------------------------------- hip


def hip_joint_centre_davis(R_pelvis, origin, leg_length, asis_distance, marker_radius, side):
    """Hip joint centre by the regression of Davis et al. (1991), in the lab frame.

    In the pelvis frame (origin mid-ASIS, x anterior, y left, z up), with lengths in mm,
    ``C = 0.115 L_mean - 15.3``, ``x_dis = 0.1288 L - 48.56`` (ASIS-to-trochanter distance),
    ``a = asis_distance / 2``, ``r`` the marker radius, theta = 28.4 deg, beta = 18 deg:

        X = C cos(theta) sin(beta) - (x_dis + r) cos(beta)
        Y = +-(a - C sin(theta))            (+ left, - right)
        Z = -C cos(theta) cos(beta) - (x_dis + r) sin(beta)

    Args:
        R_pelvis: (..., 3, 3) pelvis axes (:func:`pelvis_axes`); origin: (..., 3) mid-ASIS, m.
        leg_length: (2,) m, left and right leg lengths (ASIS to medial malleolus); C uses their
            mean and x_dis the side's own value, as in the conventional gait model.
        asis_distance: m, inter-ASIS distance (scalar or (...)).
        marker_radius: m.
        side: "left" or "right".
    Returns:
        (..., 3) HJC in the lab frame (m).
    """
    s = _side_sign(side)
    R_pelvis, (origin,) = _rotation(R_pelvis), _points(origin=origin)
    L = real_array(leg_length, "leg_length")
    if L.ndim == 0 or L.shape[0] != 2:
        raise ValueError(f"leg_length must be (2,) left and right leg lengths (m), got {L.shape}")
    marker_radius, asis_distance = _lengths(
        marker_radius=marker_radius, asis_distance=asis_distance
    )
    L_side = L[0] if s > 0 else L[1]
    mm = 1e3
    C = 0.115 * jnp.mean(L) * mm - 15.3
    x_dis = 0.1288 * L_side * mm - 48.56
    r = jnp.asarray(marker_radius) * mm
    a = 0.5 * jnp.asarray(asis_distance) * mm
    ct, st = np.cos(DAVIS_THETA_RAD), np.sin(DAVIS_THETA_RAD)
    cb, sb = np.cos(DAVIS_BETA_RAD), np.sin(DAVIS_BETA_RAD)
    X = C * ct * sb - (x_dis + r) * cb
    Y = s * (a - C * st)
    Z = -C * ct * cb - (x_dis + r) * sb
    local = jnp.stack(jnp.broadcast_arrays(X, Y, Z), axis=-1) / mm
    return jnp.asarray(origin) + jnp.einsum("...ij,...j->...i", R_pelvis, local)


def hip_joint_centre_harrington(R_pelvis, origin, pelvic_width, pelvic_depth, side):
    """Hip joint centre by Harrington et al. (2007) (the regression on pelvic width and depth).

    In the pelvis frame (origin mid-ASIS; x anterior, y left, z up), lengths in mm, PW the
    inter-ASIS distance and PD the distance from the mid-ASIS to the mid-PSIS (the sacral point):

        X = -0.24 PD - 9.9,    Y = +-(0.33 PW + 7.3)  (+ left),    Z = -0.30 PW - 10.9

    (the paper's ISB frame has y up and z right; rewritten here in the pelvis axes of spec 1.)

    Args:
        R_pelvis: (..., 3, 3); origin: (..., 3) mid-ASIS (m); pelvic_width, pelvic_depth: m.
        side: "left" or "right".
    Returns:
        (..., 3) HJC in the lab frame (m).
    """
    s = _side_sign(side)
    R_pelvis, (origin,) = _rotation(R_pelvis), _points(origin=origin)
    pelvic_width, pelvic_depth = _lengths(pelvic_width=pelvic_width, pelvic_depth=pelvic_depth)
    mm = 1e3
    PW = pelvic_width * mm
    PD = pelvic_depth * mm
    X = -0.24 * PD - 9.9
    Y = s * (0.33 * PW + 7.3)
    Z = -0.30 * PW - 10.9
    local = jnp.stack(jnp.broadcast_arrays(X, Y, Z), axis=-1) / mm
    return jnp.asarray(origin) + jnp.einsum("...ij,...j->...i", R_pelvis, local)


# ----------------------------------------------------------------------------- chord


def chord_joint_centre(proximal, wand, lateral, delta):
    """The chord construction of the conventional gait model (Davis et al. 1991).

    The joint centre J lies in the plane of the proximal joint centre P, the wand marker W and the
    lateral marker L, at distance ``delta`` from L, with the angle P-J-L a right angle (J on the
    circle of diameter PL, Thales), on the medial side: the side of the line L-P away from the wand.
    With D = |P - L|, u = (P - L)/D and v the in-plane unit normal to u pointing away from W:

        J = L + delta (delta / D) u + delta sqrt(1 - (delta / D)^2) v

    Args:
        proximal: (..., 3) P (the hip centre for the knee, the knee centre for the ankle), m.
        wand: (..., 3) W (THI for the knee, TIB for the ankle), m.
        lateral: (..., 3) L (KNE, ANK), m.
        delta: m, joint half-width plus marker radius (scalar or (...)), 0 <= delta < D.
    Returns:
        (..., 3) J, m. Where delta >= D the square root is clipped at 0 (J on the line L-P).
    """
    P, W, L = _points(proximal=proximal, wand=wand, lateral=lateral)
    d = real_array(delta, "delta")[..., None]
    e = P - L
    D = safe_norm(e)[..., None]
    u = e / D
    w = W - L
    w_perp = w - jnp.sum(w * u, axis=-1, keepdims=True) * u
    v = -_unit(w_perp)
    c = d / D
    return L + d * (c * u + safe_sqrt(1.0 - c**2) * v)


def knee_joint_centre(hjc, thi, kne, knee_width, marker_radius):
    """Knee joint centre: :func:`chord_joint_centre` (HJC, THI, KNE, knee_width / 2 + r)."""
    hjc, thi, kne = _points(hjc=hjc, thi=thi, kne=kne)
    knee_width, marker_radius = _lengths(knee_width=knee_width, marker_radius=marker_radius)
    return chord_joint_centre(hjc, thi, kne, 0.5 * knee_width + marker_radius)


def ankle_joint_centre(kjc, tib, ank, ankle_width, marker_radius):
    """Ankle joint centre: :func:`chord_joint_centre` (KJC, TIB, ANK, ankle_width / 2 + r).

    Without a static trial the tibial torsion is zero (the plane of KJC, TIB and ANK is used as is).
    """
    kjc, tib, ank = _points(kjc=kjc, tib=tib, ank=ank)
    ankle_width, marker_radius = _lengths(ankle_width=ankle_width, marker_radius=marker_radius)
    return chord_joint_centre(kjc, tib, ank, 0.5 * ankle_width + marker_radius)


# ----------------------------------------------------------------------------- subject


@dataclasses.dataclass(frozen=True)
class Subject:
    """Subject measures of the conventional gait model (SI units).

    Attributes:
        mass_kg: body mass (None: estimate it from the ground force, see the pipeline).
        height_m: standing height.
        leg_length_m: (left, right), ASIS to medial malleolus.
        knee_width_m, ankle_width_m: (left, right), skin-to-skin widths at the epicondyles and
            the malleoli.
        marker_diameter_m: marker diameter.
        estimated: names of the fields that were filled by a fallback (see
            :func:`subject_measures`), with how, e.g. {"height_m": "leg length / 0.491"}.
    """

    mass_kg: float | None
    height_m: float
    leg_length_m: tuple[float, float]
    knee_width_m: tuple[float, float]
    ankle_width_m: tuple[float, float]
    marker_diameter_m: float
    estimated: dict = dataclasses.field(default_factory=dict)

    @property
    def marker_radius_m(self) -> float:
        return 0.5 * self.marker_diameter_m


def read_subject_toml(path) -> dict:
    """Subject measures from a TOML file (keys of :data:`SUBJECT_KEYS`, SI units).

    Example::

        mass_kg = 72.0
        height_m = 1.78
        left_knee_width_m = 0.105

    Raises:
        FileNotFoundError: no such file.
        ValueError: ``path`` not a str or path-like; not valid TOML; a key that is not one of
            :data:`SUBJECT_KEYS`, or a value that is not a number.
    """
    if not isinstance(path, str | os.PathLike):
        raise ValueError(f"path must be a path to a TOML file, got {type(path).__name__}")
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"subject file {p} not found")
    with open(p, "rb") as f:
        try:
            d = tomllib.load(f)
        except tomllib.TOMLDecodeError as e:
            raise ValueError(f"subject file {p.name}: not valid TOML ({e})") from e
    return check_subject_dict(d, where=f"subject file {p.name}")


def check_subject_dict(d: dict, where: str = "subject") -> dict:
    """Check the keys and values of a subject dict (see :func:`read_subject_toml`)."""
    bad = [k for k in d if k not in SUBJECT_KEYS]
    if bad:
        raise ValueError(f"{where}: unknown key(s) {bad}; allowed: {list(SUBJECT_KEYS)}")
    out = {}
    for k, v in d.items():
        if v is None:
            continue
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ValueError(f"{where}: {k} must be a number, got {v!r}")
        if not np.isfinite(v) or v <= 0:
            raise ValueError(f"{where}: {k} must be a positive finite number, got {v}")
        out[k] = float(v)
    return out


def leg_length_from_markers(asis, kne, ank) -> float:
    """Leg length estimate from markers: the median over frames of |ASIS - KNE| + |KNE - ANK| (m).

    The tape measure of the conventional gait model runs from the ASIS to the medial malleolus
    via the knee; this path along the lateral markers stands in for it (concrete data, NaN frames
    ignored).
    """
    a, k, n = (np.asarray(x, float) for x in _points(asis=asis, kne=kne, ank=ank))
    s = np.linalg.norm(a - k, axis=-1) + np.linalg.norm(k - n, axis=-1)
    s = s[np.isfinite(s)]
    if s.size == 0:
        raise ValueError(
            "leg_length_from_markers: no frame with asis, kne and ank (the ASIS, KNE and ANK "
            "markers) all present"
        )
    return float(np.median(s))


def subject_measures(
    given: dict | None = None,
    marker_leg_length: tuple[float, float] | None = None,
    marker_diameter_from_file: float | None = None,
) -> Subject:
    """Complete the subject measures; every fallback is recorded in ``Subject.estimated``.

    Fallbacks, in order:
    - leg length: the marker estimate (:func:`leg_length_from_markers`) else
      ``LEG_LENGTH_FRAC * height`` (Winter 2009, Fig. 4.1: trochanter 0.530 H to malleolus 0.039 H);
    - height: the mean leg length / ``LEG_LENGTH_FRAC``;
    - knee and ankle widths: ``KNEE_WIDTH_FRAC * H`` and ``ANKLE_WIDTH_FRAC * H``;
    - marker diameter: the file's value (e.g. PROCESSING:MarkerDiameter) else
      ``DEFAULT_MARKER_DIAMETER`` (14 mm);
    - mass: left None (the pipeline estimates it from single-support vertical force).

    Args:
        given: dict of :data:`SUBJECT_KEYS` (checked: unknown keys and non-positive values raise).
        marker_leg_length: (left, right) leg lengths measured on the markers (m) or None.
        marker_diameter_from_file: the file's marker diameter (m) or None.
    Raises:
        ValueError: an unknown key, a negative / zero / non-finite value, or neither height nor
            a leg length to start from.
    """
    if marker_leg_length is not None:
        mll = np.asarray(real_array(marker_leg_length, "marker_leg_length"), float)
        if mll.shape != (2,):
            raise ValueError(
                f"marker_leg_length must be (left, right) in m or None, got shape {mll.shape}"
            )
        marker_leg_length = (float(mll[0]), float(mll[1]))
    g = check_subject_dict(dict(given or {}))
    est = {}
    legs = [g.get("left_leg_length_m"), g.get("right_leg_length_m")]
    H = g.get("height_m")
    for i, side in enumerate(("left", "right")):
        if legs[i] is None:
            if marker_leg_length is not None and np.isfinite(marker_leg_length[i]):
                legs[i] = float(marker_leg_length[i])
                est[f"{side}_leg_length_m"] = "markers: median |ASIS-KNE| + |KNE-ANK|"
            elif H is not None:
                legs[i] = LEG_LENGTH_FRAC * H
                est[f"{side}_leg_length_m"] = f"{LEG_LENGTH_FRAC} * height"
    if legs[0] is None and legs[1] is not None:
        legs[0] = legs[1]
        est["left_leg_length_m"] = "the right leg's"
    if legs[1] is None and legs[0] is not None:
        legs[1] = legs[0]
        est["right_leg_length_m"] = "the left leg's"
    if legs[0] is None:
        raise ValueError("subject: give height_m or a leg length (or markers to measure one)")
    if H is None:
        H = float(np.mean(legs)) / LEG_LENGTH_FRAC
        est["height_m"] = f"mean leg length / {LEG_LENGTH_FRAC}"
    widths = {}
    for key, frac in (("knee_width_m", KNEE_WIDTH_FRAC), ("ankle_width_m", ANKLE_WIDTH_FRAC)):
        pair = []
        for side in ("left", "right"):
            v = g.get(f"{side}_{key}")
            if v is None:
                v = frac * H
                est[f"{side}_{key}"] = f"{frac} * height"
            pair.append(v)
        widths[key] = tuple(pair)
    md = g.get("marker_diameter_m")
    if md is None:
        if marker_diameter_from_file is not None and marker_diameter_from_file > 0:
            md = float(marker_diameter_from_file)
            est["marker_diameter_m"] = "from the C3D file"
        else:
            md = DEFAULT_MARKER_DIAMETER
            est["marker_diameter_m"] = f"default {DEFAULT_MARKER_DIAMETER} m"
    return Subject(
        mass_kg=g.get("mass_kg"),
        height_m=float(H),
        leg_length_m=(float(legs[0]), float(legs[1])),
        knee_width_m=widths["knee_width_m"],
        ankle_width_m=widths["ankle_width_m"],
        marker_diameter_m=float(md),
        estimated=est,
    )
