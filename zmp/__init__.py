"""zmp: zero-moment point, stability index, null-space redundancy resolution, landing planner.

``zmp.landing`` (the four-phase landing of the planar body) is a submodule: ``import zmp.landing``
or ``from zmp import landing``.
"""

from zmp import landing, nullspace
from zmp.nullspace import damped_pinv, nullspace_projector, resolve, zmp_constraint
from zmp.zmp import (
    inertial_wrench,
    stability_index,
    zmp,
    zmp_from_planar_wrench,
    zmp_from_wrench,
)

__all__ = [
    "damped_pinv",
    "inertial_wrench",
    "landing",
    "nullspace",
    "nullspace_projector",
    "resolve",
    "stability_index",
    "zmp",
    "zmp_constraint",
    "zmp_from_planar_wrench",
    "zmp_from_wrench",
]
