"""impact: closed-form impulses of instantaneous contacts (external) and joint impulses (internal).

Generic: the functions take a mass matrix, a contact Jacobian and a jaxkin Model, not a specific
mechanism. See ``jaxkin.mechanisms.landing_body`` for the landing body's matrices.
"""

from impact.external import CONTACTS, VARIANTS, ImpactResult, contact_impulse, effective_mass
from impact.internal import contact_wrench, joint_impulses

__all__ = [
    "CONTACTS",
    "VARIANTS",
    "ImpactResult",
    "contact_impulse",
    "contact_wrench",
    "effective_mass",
    "joint_impulses",
]
