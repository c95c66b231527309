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
  (0.12 m) are this package's defaults; the source gives neither.
- The added mass is not scaled by ``mass_scale`` (it is a real load, not a body fraction).
- NaN inputs raise ``ValueError`` when the inputs are concrete (eager calls); inside ``jit``
  they cannot be checked and propagate as NaN (never masked).

Modules (one per concern; this package re-exports their public names):
- :mod:`.anthropometry`: Winter's and de Leva's tables, the spec 5.3 inertia, the added mass.
- :mod:`.design`: the :class:`Design` pytree, its factories and :func:`segment_parameters`.
- :mod:`.frames`: segment frames from landmarks, joint angles (Euler YXZ), the static trial,
  smoothing of q.
- :mod:`.dynamics`: the chain and the two-leg tree, inverse dynamics, joint loads, signs, mirror.
- :mod:`.plates`: force plate -> ground force, COP and free moment; the ground wrench.
- :mod:`.events`: walking direction, gait events (plates; markers by Zeni et al. 2008), cycle
  normalisation.
- :mod:`.markers`: the conventional gait model (Plug-in Gait markers): pelvis frame, hip joint
  centre (Davis 1991 / Harrington 2007), chord construction of the knee and ankle centres,
  subject measures.
- :mod:`.clinical`: :func:`gait_from_c3d`, a C3D file to both legs' angles, moments and powers.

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

from jaxkin.mechanisms.gait_chain.anthropometry import (
    ADDED_MASS_VARIANTS,
    FOOT_LENGTH_DEFAULT,
    HIP_HALF_WIDTH_FRAC,
    L_HAT_FRAC,
    L_SHANK_FRAC,
    L_THIGH_FRAC,
    TABLES,
    WINTER,
    read_de_leva,
)
from jaxkin.mechanisms.gait_chain.clinical import GaitResult, SideResult, gait_from_c3d
from jaxkin.mechanisms.gait_chain.design import (
    COP_REFERENCES,
    N_DOF,
    SEGMENTS,
    SIDES,
    Design,
    design_from_geometry,
    design_from_segment_params,
    segment_parameters,
)
from jaxkin.mechanisms.gait_chain.dynamics import (
    ANKLE,
    BODY_FT,
    BODY_SH,
    BODY_TH,
    BODY_UB,
    HIP,
    JOINT_NAMES,
    KNEE,
    MIRROR_SIGN,
    anatomical,
    anatomical_sign,
    build,
    build_tree,
    chain_frames,
    inverse_dynamics,
    inverse_dynamics_sample,
    inverse_dynamics_tree_sample,
    joint_loads,
    joint_loads_sample,
    mirror_state,
)
from jaxkin.mechanisms.gait_chain.events import (
    align_walking_direction,
    gait_events,
    normalize_cycle,
    rotate_about_z,
    walking_direction,
    zeni_events,
)
from jaxkin.mechanisms.gait_chain.frames import (
    JOINT_CENTRE_KEYS,
    SEGMENT_KEYS,
    SINGULAR_EPS,
    WARN_C2,
    design_from_static,
    foot_frame,
    joint_angles,
    joint_angles_sample,
    orthonormalize,
    pelvis_frame,
    segment_frame,
    segments_from_landmarks,
    smooth,
    static_geometry,
)
from jaxkin.mechanisms.gait_chain.markers import (
    Subject,
    ankle_joint_centre,
    chord_joint_centre,
    hip_joint_centre_davis,
    hip_joint_centre_harrington,
    knee_joint_centre,
    pelvis_axes,
    pelvis_origin,
    read_subject_toml,
    subject_measures,
)
from jaxkin.mechanisms.gait_chain.plates import (
    cop_in_foot,
    ground_to_plate,
    ground_wrench,
    plate_series_to_ground,
    plate_to_ground,
)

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
    "plate_series_to_ground",
    "zeni_events",
    "Subject",
    "pelvis_origin",
    "pelvis_axes",
    "hip_joint_centre_davis",
    "hip_joint_centre_harrington",
    "chord_joint_centre",
    "knee_joint_centre",
    "ankle_joint_centre",
    "read_subject_toml",
    "subject_measures",
    "GaitResult",
    "SideResult",
    "gait_from_c3d",
    # constants of the modules, also reachable as gait_chain.X
    "ADDED_MASS_VARIANTS",
    "FOOT_LENGTH_DEFAULT",
    "HIP_HALF_WIDTH_FRAC",
    "L_HAT_FRAC",
    "L_SHANK_FRAC",
    "L_THIGH_FRAC",
    "TABLES",
    "COP_REFERENCES",
    "JOINT_NAMES",
    "JOINT_CENTRE_KEYS",
    "SEGMENT_KEYS",
    "SINGULAR_EPS",
    "WARN_C2",
]
