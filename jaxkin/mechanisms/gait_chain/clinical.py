"""Gait from a C3D file: Plug-in Gait markers and force plates to both legs' angles, moments, powers.

:func:`gait_from_c3d` runs, for each leg, the conventional gait model's joint centres
(:mod:`.markers`), the segment frames and joint angles of spec 1.2 and 3, the smoothing spline of
spec 4, the force plates assigned to the feet (:func:`jaxkin.io.force_plates`,
:func:`~jaxkin.mechanisms.gait_chain.plates.plate_series_to_ground`), and the 15-joint chain's
inverse dynamics through the library's one RNEA (:func:`~.dynamics.joint_loads`). It is an edge
function on concrete data (numpy in, numpy out); the constructions it calls are pure and jit-able.

Conventions: lab axes turned (by a multiple of 90 deg about Z) so that the subject walks along
+X (spec 1.1: X anterior, Y left, Z up). Angles and moments in the clinical signs of spec 8.3:
positive = hip flexion, knee flexion, ankle dorsiflexion (sagittal), adduction / varus /
inversion (frontal), internal rotation (transverse), on both sides. Moments are the internal
joint moments (the proximal segment on the distal one) and have the sign of the motion they
would drive: a positive sagittal knee moment is a flexor moment. ``moment_frame`` chooses the
axes of the moment's components: "distal" (the distal segment's x, y, z: frontal, sagittal,
transverse; the Plug-in Gait default), "proximal", or "joint" (the generalised forces about the
Euler axes of the joint, spec 8.1). Powers are sum_k tau_k qd_k over the joint's three
coordinates (W; per kg in the outputs), the same in every frame choice.

Missing data are reported, never filled silently: a frame where a marker a side needs is NaN in
the file gets NaN outputs on that side and appears in ``GaitResult.gaps``. (Inside the analysis
window the trajectory is interpolated across the gap only to let the smoothing spline run;
the outputs at the gap frames are masked.) A frame whose foot is in stance off the plates has
angles but no moments or powers (NaN).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from jaxkin.io.c3d import C3DData, PlateSignal, force_plates, read_c3d
from jaxkin.io.markers import gaps
from jaxkin.mechanisms.gait_chain.design import design_from_geometry
from jaxkin.mechanisms.gait_chain.dynamics import anatomical_sign, joint_loads
from jaxkin.mechanisms.gait_chain.events import gait_events, zeni_events
from jaxkin.mechanisms.gait_chain.frames import (
    foot_frame,
    joint_angles,
    segment_frame,
    smooth,
    static_geometry,
)
from jaxkin.mechanisms.gait_chain.markers import (
    HJC_METHODS,
    Subject,
    ankle_joint_centre,
    hip_joint_centre_davis,
    hip_joint_centre_harrington,
    knee_joint_centre,
    leg_length_from_markers,
    pelvis_axes,
    pelvis_origin,
    subject_measures,
)
from jaxkin.mechanisms.gait_chain.plates import plate_series_to_ground

__all__ = [
    "MARKER_NAMES",
    "MARKER_ALIASES",
    "JOINTS",
    "PLANES",
    "MOMENT_FRAMES",
    "FOOT_ASSIGN_MAX_M",
    "EVENT_MERGE_S",
    "SideResult",
    "GaitResult",
    "gait_from_c3d",
]

JOINTS = ("hip", "knee", "ankle")
PLANES = ("sagittal", "frontal", "transverse")
MOMENT_FRAMES = ("distal", "proximal", "joint")
PELVIS = ("LASI", "RASI", "SACR")
LEG = ("THI", "KNE", "TIB", "ANK", "TOE")
OPTIONAL = ("HEE", "KNM", "ANM")  # heel, medial femoral epicondyle, medial malleolus
MARKER_NAMES = PELVIS + ("LPSI", "RPSI") + tuple(s + m for s in "LR" for m in LEG + OPTIONAL)
# other names of the same landmark in common files (bmc_Gait.c3d: VSAC, LSHA / RSHA, and the
# medial markers stored under the lateral ones' names, read as "LKNE#2", "LANK#2")
MARKER_ALIASES = {
    "SACR": ("VSAC",),
    "TIB": ("SHA",),
    "KNM": ("KNE#2", "MKNE", "KNEM", "MKN"),
    "ANM": ("ANK#2", "MMA", "MAK", "MMAL", "MED"),
}
# a plate contact belongs to the foot whose markers (ankle, toe, heel) are within this
# horizontal distance of the COP on average; otherwise it is left unassigned (and reported)
FOOT_ASSIGN_MAX_M = 0.25
# a marker-based event closer than this to a plate event of the same kind is the same event
EVENT_MERGE_S = 0.15
# the impulse-momentum mass estimate needs at least this long a run with both feet's forces known
MASS_IMPULSE_MIN_S = 0.3
G = 9.81


@dataclasses.dataclass(frozen=True)
class SideResult:
    """One leg's outputs, one row per C3D frame (NaN where not defined).

    Attributes:
        angle_deg: (T, 3, 3) [joint (hip, knee, ankle), plane (sagittal, frontal, transverse)].
        moment_Nm: (T, 3, 3) internal joint moments (N m), components in ``moment_frame``.
        power_W: (T, 3) joint powers (W).
        cycle_pct: (T,) percent of the gait cycle (foot strike to foot strike) or NaN.
        cycles: list of (t_start, t_end, kinetics_complete) per gait cycle.
        events: list of (kind "FS" / "FO", time_s, source "plate" / "markers").
        kinetics: (T,) bool, the ground force on this foot is known (plate or swing).
        grf: (T, 3) N, cop: (T, 3) m (NaN out of plate contact), free_moment: (T,) N m.
        centres: dict "HJC", "KJC", "AJC" -> (T, 3) m (walking-aligned lab frame).
    """

    angle_deg: np.ndarray
    moment_Nm: np.ndarray
    power_W: np.ndarray
    cycle_pct: np.ndarray
    cycles: list
    events: list
    kinetics: np.ndarray
    grf: np.ndarray
    cop: np.ndarray
    free_moment: np.ndarray
    centres: dict


@dataclasses.dataclass(frozen=True)
class GaitResult:
    """Result of :func:`gait_from_c3d`.

    Attributes:
        frame: (T,) frame numbers as in the file; time_s: (T,) s; rate_hz.
        left, right: :class:`SideResult`.
        subject: the completed :class:`~.markers.Subject`; mass_kg and mass_estimated. Without a
            subject mass it is estimated from the plates: by impulse-momentum over the longest run
            of frames where both feet's forces are known (>= 0.3 s), else by the mean vertical
            force in single support; both are in ``mass_candidates`` (kg, NaN if unavailable).
        gaps: marker -> list of (first, last) file frames where it is missing (the required and
            optional markers of the model); window: (first, last) frames analysed.
        file_events: the file's EVENT group as (context, label, time_s).
        plates: per plate a dict (index, contacts [(first, last, side or None)], cop_inside
            fraction of loaded frames, notes).
        notes: list of strings (aliases used, rotations, fallbacks).
        moment_frame: as passed.
    """

    frame: np.ndarray
    time_s: np.ndarray
    rate_hz: float
    left: SideResult
    right: SideResult
    subject: Subject
    mass_kg: float
    mass_estimated: bool
    gaps: dict
    window: tuple
    file_events: list
    plates: list
    notes: list
    moment_frame: str
    mass_candidates: dict = dataclasses.field(default_factory=dict)

    def side(self, side: str) -> SideResult:
        if side not in ("left", "right"):
            raise ValueError(f"side must be 'left' or 'right', got {side!r}")
        return self.left if side == "left" else self.right


# ----------------------------------------------------------------------------- markers


def _resolve_markers(data: C3DData, marker_names: dict | None, notes: list) -> dict:
    """Canonical marker name -> (T, 3) array (or None for an absent optional marker)."""
    mk = dict(data.points.markers)
    # a common subject prefix ("A22:LASI") is dropped
    pre = {n.split(":", 1)[0] for n in mk if ":" in n}
    if len(pre) == 1 and all(":" in n for n in mk):
        p = pre.pop() + ":"
        mk = {n[len(p) :]: v for n, v in mk.items()}
        notes.append(f"marker prefix {p!r} removed")
    marker_names = dict(marker_names or {})
    bad = [k for k in marker_names if k not in MARKER_NAMES]
    if bad:
        raise ValueError(
            f"marker_names: unknown marker name(s) {bad}; allowed: {list(MARKER_NAMES)}"
        )
    out = {}
    for name in MARKER_NAMES:
        label = marker_names.get(name)
        if label is not None:
            if label not in mk:
                raise ValueError(
                    f"marker_names[{name!r}] = {label!r} is not in the file; available: {', '.join(mk)}"
                )
            out[name] = np.asarray(mk[label], float)
            continue
        if name in mk:
            out[name] = np.asarray(mk[name], float)
            continue
        side, base = (name[0], name[1:]) if name[1:] in LEG + OPTIONAL else ("", name)
        for alt in MARKER_ALIASES.get(base, ()):
            if side + alt in mk:
                out[name] = np.asarray(mk[side + alt], float)
                notes.append(f"{name} read from {side + alt}")
                break
        else:
            out[name] = None
    if out["SACR"] is None and out["LPSI"] is not None and out["RPSI"] is not None:
        out["SACR"] = 0.5 * (out["LPSI"] + out["RPSI"])
        notes.append("SACR = midpoint of LPSI and RPSI")
    need = PELVIS + tuple(s + m for s in "LR" for m in LEG)
    missing = [n for n in need if out[n] is None]
    if missing:
        raise ValueError(
            f"{Path(data.points.source).name}: required marker(s) {missing} not in the file "
            f"(map other labels with marker_names); available: {', '.join(mk)}"
        )
    return out


def _rotation_to_walk_x(O: np.ndarray) -> tuple[np.ndarray, float]:
    """Rotation about Z by a multiple of 90 deg that turns the main displacement to +X."""
    ok = np.all(np.isfinite(O), axis=1)
    d = O[ok][-1] - O[ok][0]
    ang = np.arctan2(d[1], d[0])
    k = int(np.round(ang / (np.pi / 2)))
    a = -k * np.pi / 2
    c, s = np.round(np.cos(a)), np.round(np.sin(a))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), float(np.degrees(a))


def _fill(x: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """Linear interpolation across NaN samples inside [lo, hi] (for the spline only)."""
    y = x[lo : hi + 1].copy()
    ok = np.all(np.isfinite(y), axis=1)
    if ok.all():
        return y
    if not ok.any():
        return np.full_like(y, np.nan)
    idx = np.arange(y.shape[0])
    for c in range(3):
        y[:, c] = np.interp(idx, idx[ok], y[ok, c])
    return y


# ----------------------------------------------------------------------------- plates


def _frame_mean(x: np.ndarray, T: int) -> np.ndarray:
    per = x.shape[0] // T
    return x[: per * T].reshape(T, per, -1).mean(axis=1)


def _rotate_plate(p: PlateSignal, Rz: np.ndarray) -> PlateSignal:
    return dataclasses.replace(p, R=Rz @ p.R, origin=Rz @ p.origin, corners=p.corners @ Rz.T)


# ----------------------------------------------------------------------------- events


def _stance_state(events: list, t: np.ndarray) -> np.ndarray:
    """Per frame: 1 stance, 0 swing, -1 unknown, from alternating FS / FO events."""
    state = np.full(t.shape, -1, int)
    ev = sorted(events, key=lambda e: e[1])
    if not ev:
        return state
    first_kind, first_t = ev[0][0], ev[0][1]
    state[t < first_t] = 0 if first_kind == "FS" else 1
    for (k0, t0, _), (k1, t1, _) in zip(ev[:-1], ev[1:]):
        sel = (t >= t0) & (t < t1)
        if k0 == "FS" and k1 == "FO":
            state[sel] = 1
        elif k0 == "FO" and k1 == "FS":
            state[sel] = 0
    last_kind, last_t = ev[-1][0], ev[-1][1]
    state[t >= last_t] = 1 if last_kind == "FS" else 0
    return state


def _merge_events(plate_ev: list, marker_ev: list) -> list:
    out = list(plate_ev)
    for kind, tm, src in marker_ev:
        if not any(k == kind and abs(tp - tm) < EVENT_MERGE_S for k, tp, _ in plate_ev):
            out.append((kind, tm, src))
    return sorted(out, key=lambda e: e[1])


# ----------------------------------------------------------------------------- pipeline


def _positive_number(x, name: str, unit: str) -> float:
    """``x`` as a positive finite float (a real number or 0-d array); ValueError naming ``name``."""
    ok = not isinstance(x, bool | str | bytes) and x is not None and np.ndim(x) == 0
    if ok:
        try:
            ok = np.isrealobj(x) and np.issubdtype(np.asarray(x).dtype, np.number)
        except (TypeError, ValueError):
            ok = False
    if not ok or not (np.isfinite(x) and x > 0):
        raise ValueError(f"{name} must be a positive finite number ({unit}), got {x!r}")
    return float(x)


def gait_from_c3d(
    c3d,
    subject: dict | None = None,
    marker_names: dict | None = None,
    hjc: str = "davis",
    fc_hz: float = 6.0,
    order: int = 5,
    moment_frame: str = "distal",
    threshold: float = 20.0,
    moment_unit: str | None = None,
) -> GaitResult:
    """Both legs' angles, moments and powers from a C3D file with Plug-in Gait markers and plates.

    Args:
        c3d: a path to a .c3d file, or a :class:`jaxkin.io.C3DData` (e.g. with markers edited).
        subject: dict of :data:`~.markers.SUBJECT_KEYS` (SI units); missing measures are filled
            by :func:`~.markers.subject_measures` and listed in ``result.subject.estimated``.
        marker_names: canonical name (:data:`MARKER_NAMES`) -> the file's label, for files that
            name a marker differently (common aliases, :data:`MARKER_ALIASES`, are tried first).
        hjc: "davis" (Davis et al. 1991, the conventional gait model) or "harrington" (2007).
        fc_hz: cut-off (Hz, half-amplitude) of the smoothing spline on the joint coordinates.
        order: 5 (quintic, Woltring) or 3 (cubic) spline.
        moment_frame: "distal", "proximal" or "joint" (see the module docstring).
        threshold: N, vertical force above which a plate is loaded (COP defined only there).
        moment_unit: override for the plates' moment channels ("Nm" / "Nmm"), see
            :func:`jaxkin.io.force_plates`.
    Returns:
        :class:`GaitResult`.
    Raises:
        FileNotFoundError: ``c3d`` a path to no file.
        ValueError: ``c3d`` neither a path nor a C3DData, ``subject`` / ``marker_names`` not
            None or a dict, fc_hz / threshold not positive finite numbers, an order that is not
            an odd integer >= 3, an unknown marker name or a required marker absent from the
            file, a file without force plates, a bad subject key or value, an unknown hjc /
            moment_frame / moment_unit, no frame where all markers are present, no body mass and no
            single-support frame on a plate to estimate it from.
    """
    if not isinstance(hjc, str) or hjc not in HJC_METHODS:
        raise ValueError(f"hjc must be one of {HJC_METHODS}, got {hjc!r}")
    if not isinstance(moment_frame, str) or moment_frame not in MOMENT_FRAMES:
        raise ValueError(f"moment_frame must be one of {MOMENT_FRAMES}, got {moment_frame!r}")
    fc_hz = _positive_number(fc_hz, "fc_hz", "Hz")
    threshold = _positive_number(threshold, "threshold", "N")
    if (
        isinstance(order, bool)
        or not isinstance(order, int | np.integer)
        or order < 3
        or order % 2 == 0
    ):
        raise ValueError(
            f"order must be an odd integer >= 3 (5 = quintic, 3 = cubic), got {order!r}"
        )
    order = int(order)
    for name, v in (("subject", subject), ("marker_names", marker_names)):
        if v is not None and not isinstance(v, dict):
            raise ValueError(f"{name} must be None or a dict, got {type(v).__name__}")
    if moment_unit is not None and not isinstance(moment_unit, str):
        raise ValueError(f"moment_unit must be None, 'Nm' or 'Nmm', got {moment_unit!r}")
    if isinstance(c3d, C3DData):
        data = c3d
    else:
        if not isinstance(c3d, str | os.PathLike):
            raise ValueError(
                f"c3d must be a path to a .c3d file or a jaxkin.io.C3DData, got {type(c3d).__name__}"
            )
        if not Path(c3d).is_file():
            raise FileNotFoundError(f"c3d file {c3d} not found")
        data = read_c3d(c3d)
    notes: list = []
    plates = force_plates(data, moment_unit=moment_unit)  # raises without plates
    mk = _resolve_markers(data, marker_names, notes)
    T = data.points.n_frames
    rate = float(data.points.rate_hz)
    frame = np.arange(T) + int(data.first_frame)
    t = np.arange(T) / rate
    need = {s: PELVIS + tuple(s[0].upper() + m for m in LEG) for s in ("left", "right")}
    # gaps of every model marker that the file has (file frame numbers)
    gap_report = {}
    for n, v in mk.items():
        if v is None:
            continue
        g = gaps(~np.all(np.isfinite(v), axis=1))
        if g:
            gap_report[n] = [(int(frame[a]), int(frame[b])) for a, b in g]
    present = {
        s: np.all([np.all(np.isfinite(mk[n]), axis=1) for n in need[s]], axis=0) for s in need
    }
    both = present["left"] & present["right"]
    if not both.any():
        raise ValueError("no frame in which every required marker of both legs is present")
    lo, hi = int(np.flatnonzero(both)[0]), int(np.flatnonzero(both)[-1])
    W = np.arange(lo, hi + 1)
    tw = t[W]
    # turn the lab so that the subject walks along +X (spec 1.1)
    Rz, rot_deg = _rotation_to_walk_x(pelvis_origin(mk["LASI"], mk["RASI"]))
    if rot_deg != 0.0:
        notes.append(f"lab turned by {rot_deg:.0f} deg about Z (walking along +X)")
    mw = {n: (None if v is None else _fill(v, lo, hi) @ Rz.T) for n, v in mk.items()}
    # optional markers may be missing in the window entirely (e.g. HEE in sample 03)
    mw = {n: (None if v is None or not np.all(np.isfinite(v)) else v) for n, v in mw.items()}
    plates = [_rotate_plate(p, Rz) for p in plates]
    # subject
    legs = tuple(leg_length_from_markers(mw[f"{s}ASI"], mw[f"{s}KNE"], mw[f"{s}ANK"]) for s in "LR")
    given = dict(subject or {})
    medial = {P + b: mw[P + b] for P in "LR" for b in ("KNM", "ANM") if mw[P + b] is not None}
    subj = subject_measures(given, legs, data.marker_diameter())
    # medial markers: joint centre at the midpoint (the medial-marker variant of the model);
    # the width, when the subject does not give it, is the marker distance less one diameter
    widths = {"knee_width_m": list(subj.knee_width_m), "ankle_width_m": list(subj.ankle_width_m)}
    est = dict(subj.estimated)
    for i, (P, side) in enumerate((("L", "left"), ("R", "right"))):
        for base, lat, key in (("KNM", "KNE", "knee_width_m"), ("ANM", "ANK", "ankle_width_m")):
            if P + base in medial and f"{side}_{key}" not in given:
                d = float(np.median(np.linalg.norm(mw[P + lat] - mw[P + base], axis=1)))
                widths[key][i] = d - subj.marker_diameter_m
                est[f"{side}_{key}"] = f"medial marker {P + base}: distance - marker diameter"
                notes.append(f"{P + lat[:3]} joint centre: midpoint of {P + lat} and {P + base}")
    subj = dataclasses.replace(
        subj, knee_width_m=tuple(widths["knee_width_m"]),
        ankle_width_m=tuple(widths["ankle_width_m"]), estimated=est,
    )  # fmt: skip
    r = subj.marker_radius_m
    # pelvis and joint centres (pure functions, vectorised over the frames)
    O = pelvis_origin(mw["LASI"], mw["RASI"])
    R_UB = pelvis_axes(mw["LASI"], mw["RASI"], mw["SACR"])
    asis = float(np.median(np.linalg.norm(mw["LASI"] - mw["RASI"], axis=1)))
    depth = float(np.median(np.linalg.norm(np.asarray(O) - mw["SACR"], axis=1)))
    leg_mk = {n: mw[n] for n in mw if mw[n] is not None and n[1:] in LEG + ("KNM", "ANM")}
    seg = _jit("kinematics")(
        leg_mk, O, R_UB, jnp.asarray(subj.leg_length_m), asis, depth,
        jnp.asarray(subj.knee_width_m), jnp.asarray(subj.ankle_width_m), r, hjc,
    )  # fmt: skip
    centres = {s: {k: np.asarray(seg[s][k]) for k in ("HJC", "KJC", "AJC")} for s in seg}
    geo = static_geometry(seg["left"], seg["right"])
    # plates: frame means of the analog samples, COP only where loaded
    pl_info, per_plate = [], []
    for p in plates:
        F = _frame_mean(p.force, T)
        M = _frame_mean(p.moment, T)
        grf, cop, Tz, con = (
            np.asarray(x) for x in _jit("plates")(F, M, p.origin, p.R, p.surface, threshold)
        )
        per_plate.append((grf, cop, Tz, con))
        inside = p.contains(cop[con]).mean() if con.any() else float("nan")
        pl_info.append(
            {"index": p.index, "type": p.plate_type, "cop_inside": float(inside),
             "notes": list(p.notes), "contacts": []}
        )  # fmt: skip
    # assignment of each contact to a foot by the foot markers
    foot_pt = {}
    for s in ("left", "right"):
        P = s[0].upper()
        pts = [mw[P + "ANK"], mw[P + "TOE"]] + (
            [mw[P + "HEE"]] if mw[P + "HEE"] is not None else []
        )
        full = np.full((T, 3), np.nan)
        full[W] = np.mean(pts, axis=0)
        full[~present[s]] = np.nan
        foot_pt[s] = full
    side_force = {s: (np.zeros((T, 3)), np.full((T, 3), np.nan), np.zeros(T), np.zeros(T, bool))
                  for s in ("left", "right")}  # fmt: skip
    plate_ev = {"left": [], "right": []}
    for k, (grf, cop, Tz, con) in enumerate(per_plate):
        for a, b in gaps(con):
            dist = {
                s: np.nanmean(np.linalg.norm(cop[a : b + 1, :2] - foot_pt[s][a : b + 1, :2], axis=1))
                if np.isfinite(foot_pt[s][a : b + 1, 0]).any() else np.inf
                for s in ("left", "right")
            }  # fmt: skip
            s = min(dist, key=dist.get)
            owner = s if dist[s] < FOOT_ASSIGN_MAX_M else None
            pl_info[k]["contacts"].append((int(frame[a]), int(frame[b]), owner))
            if owner is None:
                continue
            g, c, m, on = side_force[owner]
            sl = slice(a, b + 1)
            if on[sl].any():
                notes.append(
                    f"{owner} foot on two plates at once (frames {frame[a]}-{frame[b]}): summed"
                )
                wsum = g[sl, 2:3] + grf[sl, 2:3]
                c[sl] = np.where(
                    on[sl, None], (c[sl] * g[sl, 2:3] + cop[sl] * grf[sl, 2:3]) / wsum, cop[sl]
                )
            else:
                c[sl] = cop[sl]
            g[sl] += grf[sl]
            m[sl] += Tz[sl]
            on[sl] = True
            st, fo = gait_events(t, np.where(np.arange(T) < a - 1, 0.0,
                                             np.where(np.arange(T) > b + 1, 0.0, grf[:, 2])),
                                 threshold)  # fmt: skip
            if a > 0:
                plate_ev[owner] += [("FS", float(x), "plate") for x in st[:1]]
            if b < T - 1:
                plate_ev[owner] += [("FO", float(x), "plate") for x in fo[-1:]]
    # marker events (Zeni) and the merged list per side
    events, state = {}, {}
    sac = np.full(T, np.nan)
    sac[W] = mw["SACR"][:, 0]
    for s in ("left", "right"):
        P = s[0].upper()
        heel_name = P + "HEE" if mw[P + "HEE"] is not None else P + "ANK"
        hx, tx = np.full(T, np.nan), np.full(T, np.nan)
        hx[W], tx[W] = mw[heel_name][:, 0], mw[P + "TOE"][:, 0]
        hx[~present[s]] = np.nan
        tx[~present[s]] = np.nan
        fs, fo = zeni_events(t, hx, tx, sac)
        mev = [("FS", float(x), "markers") for x in fs] + [("FO", float(x), "markers") for x in fo]
        events[s] = _merge_events(plate_ev[s], mev)
        state[s] = _stance_state(events[s], t)
    if heel_name.endswith("ANK"):
        notes.append("no heel marker: the Zeni foot strikes use the ankle marker")
    # body mass: (1) impulse-momentum over the longest run of frames in which both feet's
    # forces are known (plate or swing): m = int F_z dt / (g T + v_z(t1) - v_z(t0)), with the
    # mid-ASIS vertical velocity standing in for the COM's; (2) the mean total vertical force
    # over single support on a plate / g (biased low by the mid-stance valley of F_z)
    mass_est = subj.mass_kg is None
    fz_tot = side_force["left"][0][:, 2] + side_force["right"][0][:, 2]
    ss = np.zeros(T, bool)
    for s, o in (("left", "right"), ("right", "left")):
        ss |= side_force[s][3] & (state[o] == 0) & ~side_force[o][3] & present[o]
    mass_ss = float(np.mean(fz_tot[ss]) / G) if ss.any() else float("nan")
    known_both = np.ones(T, bool)
    for s in ("left", "right"):
        known_both &= (side_force[s][3] | (state[s] == 0)) & present[s]
    runs = [(a, b) for a, b in gaps(known_both) if b - a >= 2]
    mass_imp = float("nan")
    if runs:
        a, b = max(runs, key=lambda ab: ab[1] - ab[0])
        oz = np.full(T, np.nan)
        oz[W] = np.asarray(O)[:, 2]
        vz = np.gradient(oz, 1.0 / rate)
        dv = np.nanmean(vz[b - 1 : b + 2]) - np.nanmean(vz[a - 1 : a + 2])
        dur = (b - a) / rate
        if dur >= MASS_IMPULSE_MIN_S and np.isfinite(dv):
            # trapezoid over frames a..b
            imp = float(np.sum(0.5 * (fz_tot[a:b] + fz_tot[a + 1 : b + 1])) / rate)
            mass_imp = imp / (G * dur + dv)
    mass_info = {"single_support_kg": mass_ss, "impulse_kg": mass_imp}
    if mass_est:
        if np.isfinite(mass_imp):
            mass = mass_imp
            how = f"impulse-momentum over {(b - a) / rate:.2f} s with both feet's forces known"
        elif np.isfinite(mass_ss):
            mass = mass_ss
            how = f"mean vertical force over {int(ss.sum())} single-support frames"
        else:
            raise ValueError(
                "subject mass_kg not given and no single-support frame on a plate to estimate it from"
            )
        notes.append(
            f"body mass ESTIMATED: {mass:.1f} kg ({how}); single-support mean gives "
            f"{mass_ss:.1f} kg, impulse-momentum {mass_imp:.1f} kg"
        )
    else:
        mass = float(subj.mass_kg)
    design = design_from_geometry(
        body_mass=mass, height=subj.height_m, p_hip=geo["p_hip"], p_knee=geo["p_knee"],
        p_ankle=geo["p_ankle"], p_toe=geo["p_toe"], contact_threshold=threshold,
    )  # fmt: skip
    results = {}
    for s in ("left", "right"):
        g, c, m, on = side_force[s]
        known = on | (state[s] == 0)
        gw = np.where(on[W, None], g[W], 0.0)
        cw = np.where(on[W, None], c[W], 0.0)
        mw_ = np.where(on[W], m[W], 0.0)
        seg_s = {k: seg[s][k] for k in ("O_UB", "R_UB", "R_TH", "R_SH", "R_FT")}
        qs, qd, L = _jit("dynamics")(design, seg_s, jnp.asarray(tw), gw, cw, mw_, fc_hz, order, s)
        sign = anatomical_sign(s)
        tau = np.asarray(L["tau"])
        qs_a = np.degrees(np.asarray(qs) * sign)
        ang = np.full((T, 3, 3), np.nan)
        mom = np.full((T, 3, 3), np.nan)
        pw = np.full((T, 3), np.nan)
        for j, (jn, j0) in enumerate(zip(JOINTS, (6, 9, 12))):
            ang[W, j] = qs_a[:, j0 : j0 + 3]
            sg = sign[j0 : j0 + 3]
            if moment_frame == "joint":
                mom[W, j] = tau[:, j0 : j0 + 3] * sg
            else:
                v = np.asarray(L[f"{jn}_moment_{moment_frame}"])  # components x, y, z
                mom[W, j] = v[:, [1, 0, 2]] * sg  # (sagittal=y, frontal=x, transverse=z)
            pw[W, j] = np.sum(tau[:, j0 : j0 + 3] * np.asarray(qd)[:, j0 : j0 + 3], axis=1)
        bad = ~present[s]
        ang[bad] = np.nan
        kin_bad = bad | ~known
        mom[kin_bad] = np.nan
        pw[kin_bad] = np.nan
        # gait cycles: foot strike to the next foot strike of the same foot
        fs_t = [e[1] for e in events[s] if e[0] == "FS"]
        pct = np.full(T, np.nan)
        cycles = []
        for t0, t1 in zip(fs_t[:-1], fs_t[1:]):
            sel = (t >= t0) & (t < t1)
            pct[sel] = 100.0 * (t[sel] - t0) / (t1 - t0)
            cycles.append((float(t0), float(t1), bool(np.all(known[sel] & present[s][sel]))))
        cop_out = np.where(on[:, None], c, np.nan)
        results[s] = SideResult(
            angle_deg=ang, moment_Nm=mom, power_W=pw, cycle_pct=pct, cycles=cycles,
            events=events[s], kinetics=known & present[s], grf=g, cop=cop_out,
            free_moment=np.where(on, m, np.nan),
            centres={k: _pad(v, W, T) for k, v in centres[s].items()},
        )  # fmt: skip
    return GaitResult(
        frame=frame, time_s=t, rate_hz=rate, left=results["left"], right=results["right"],
        subject=subj, mass_kg=mass, mass_estimated=mass_est, gaps=gap_report,
        window=(int(frame[lo]), int(frame[hi])), file_events=data.events(), plates=pl_info,
        notes=notes, moment_frame=moment_frame, mass_candidates=mass_info,
    )  # fmt: skip


def _kinematics(mk, O, R_UB, legs, asis, depth, knee_w, ankle_w, r, hjc):
    """Joint centres and segment dicts of both legs over the frames (pure; jitted by the caller)."""
    seg = {}
    for i, s in enumerate(("left", "right")):
        P = s[0].upper()
        if hjc == "davis":
            H = hip_joint_centre_davis(R_UB, O, legs, asis, r, s)
        else:
            H = hip_joint_centre_harrington(R_UB, O, asis, depth, s)
        if P + "KNM" in mk:
            K = 0.5 * (mk[P + "KNE"] + mk[P + "KNM"])
        else:
            K = knee_joint_centre(H, mk[P + "THI"], mk[P + "KNE"], knee_w[i], r)
        if P + "ANM" in mk:
            A = 0.5 * (mk[P + "ANK"] + mk[P + "ANM"])
        else:
            A = ankle_joint_centre(K, mk[P + "TIB"], mk[P + "ANK"], ankle_w[i], r)
        sgn = 1.0 if s == "left" else -1.0  # lateral is the subject's left on the left leg
        l_th = sgn * (mk[P + "KNE"] - K)
        l_sh = sgn * (mk[P + "ANK"] - A)
        seg[s] = {
            "O_UB": O,
            "R_UB": R_UB,
            "R_TH": segment_frame(H, K, l_th),
            "R_SH": segment_frame(K, A, l_sh),
            "R_FT": foot_frame(A, mk[P + "TOE"], l_sh),
            "HJC": H,
            "KJC": K,
            "AJC": A,
            "TOE": mk[P + "TOE"],
        }
    return seg


def _dynamics(design, seg, t, grf, cop, free_moment, fc_hz, order, side):
    """q (smoothed), qd and the joint loads of one leg (pure; jitted by the caller)."""
    q = joint_angles(seg, warn=False)
    qs, qd, qdd = smooth(t, q, fc_hz=fc_hz, order=order)
    return qs, qd, joint_loads(design, qs, qd, qdd, grf, cop, free_moment, side=side)


_JIT: dict = {}


def _jit(name: str):
    """The pipeline's two heavy steps, compiled once per process and array shape (edge level)."""
    if name not in _JIT:
        import jax

        _JIT["kinematics"] = jax.jit(_kinematics, static_argnames=("hjc",))
        _JIT["dynamics"] = jax.jit(_dynamics, static_argnames=("order", "side"))
        _JIT["plates"] = jax.jit(plate_series_to_ground)
    return _JIT[name]


def _pad(v: np.ndarray, W: np.ndarray, T: int) -> np.ndarray:
    out = np.full((T,) + v.shape[1:], np.nan)
    out[W] = v
    return out
