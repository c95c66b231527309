"""Internal (joint) impulses of an impact by the impulsive Newton-Euler pass.

Over an impact every body's momentum jumps by the impulses acting on it. With the velocity jump
``dqd`` known, the recursive Newton-Euler inward pass with accelerations replaced by ``dqd``,
velocities and gravity set to zero (finite forces deliver no impulse) and the contact impulse as
the external force returns, for every joint, the impulse it transmits from its parent to its
body: this is exactly ``jk.joint_wrenches(model.replace(gravity=0), q, 0, dqd, f_ext=P)``. No
separate recursion is written (ARCHITECTURE.md: one RNEA).

Everything is linear in the contact impulse P: with ``dqd = X J_c^T P`` (X = M^-1, or the locked
variant of :mod:`impact.external`), ``F_int = S P`` with ``S = dF_int/dP`` (the source's [S]
matrix of Lee et al.), obtained here by forward-mode differentiation of the same pass.

Checks that follow (see the tests): at a free joint the impulsive moment about the joint axis
vanishes; at a locked joint it equals the impulsive torque of :func:`impact.contact_impulse`; for a
floating base the wrench the world transmits to the root vanishes (the pass closes on the contact
body to round-off).

References:
    S. H. Lee, B.-J. Yi, S. H. Kim, Y. K. Kwak, "Modeling and analysis of internal impact for
    general classes of robotic mechanism", IROS 2000.
    B. R. So, B.-J. Yi, W. Kim, 2005, section III-B.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

import jaxkin as jk
from impact.external import coordinate_mask, impulse_response
from jaxkin.model import Model, check_body, check_model, check_q
from jaxkin.numerics import real_array

__all__ = ["joint_impulses", "contact_wrench"]


def contact_wrench(
    model: Model, q, contact_body: int, contact_impulse, contact_point=(0.0, 0.0, 0.0)
):
    """The contact impulse as an (nb, 6) f_ext array [moment about the world origin; force].

    Args:
        model: the tree.
        q: (nb,) coordinates.
        contact_body: index of the body that receives the impulse (static int).
        contact_impulse: (3,) a force impulse (N s) at ``contact_point``, or (6,) a wrench
            impulse [moment about the contact point; force], world frame.
        contact_point: (3,) the contact point in the body's frame (m).
    """
    check_model(model)
    contact_body = check_body(model, contact_body, "contact_body")
    q = check_q(model, q)
    contact_point = real_array(contact_point, "contact_point", (3,))
    P = real_array(contact_impulse, "contact_impulse").astype(q.dtype)
    if P.shape not in ((3,), (6,)):
        raise ValueError(
            "contact_impulse must be a (3,) force impulse or a (6,) wrench impulse "
            f"[moment about the contact point; force], world frame, got shape {P.shape}"
        )
    x = jk.point_position(model, q, contact_body, contact_point)
    F = P if P.shape == (3,) else P[3:]
    n = jnp.cross(x, F) if P.shape == (3,) else P[:3] + jnp.cross(x, F)
    f = jnp.zeros((model.nb, 6), q.dtype)
    return f.at[contact_body].set(jnp.concatenate([n, F]))


def _contact_jacobian(model, q, contact_body, contact_point, k):
    """Jacobian whose transpose maps the impulse (k = 3 force, 6 wrench) to generalized impulse."""
    Jv = jk.point_jacobian(model, q, contact_body, contact_point)
    if k == 3:
        return Jv
    Jw = jk.body_jacobian(model, q, contact_body)[:3]
    return jnp.concatenate([Jw, Jv], axis=0)


def joint_impulses(
    model: Model,
    q,
    dqd,
    contact_body: int,
    contact_impulse,
    contact_point=(0.0, 0.0, 0.0),
    locked=None,
    mass_matrix=None,
    with_S: bool = True,
):
    """Impulse transmitted by every joint, by the impulsive Newton-Euler pass, and S = dF/dP.

    Args:
        model: the tree (its gravity is ignored: replaced by zero).
        q: (nb,) configuration at the impact.
        dqd: (nb,) velocity jump over the impact.
        contact_body: index of the body receiving the contact impulse.
        contact_impulse: (3,) force impulse at ``contact_point`` or (6,) wrench impulse
            [moment about the contact point; force], world frame (N s, N m s).
        contact_point: (3,) the contact point in ``contact_body``'s frame (m).
        locked: optional (nb,) boolean mask of coordinates rigid during the impact; used only
            for S (the velocity jump of a unit impulse, ``dqd = X J^T P``).
        mass_matrix: optional (nb, nb) M(q) when the caller has it (else ``jk.mass_matrix``).
        with_S: False to skip S (returned as None).
    Returns:
        (wrenches, S): wrenches (nb, 6) [moment about the joint origin; force], world frame: the
        impulse each joint transmits from its parent to its body (N m s, N s); S (nb, 6, k)
        with k = 3 or 6 the impulse's size: ``wrenches = S @ P`` when ``dqd`` is the response
        to P.
    """
    check_model(model)
    q = check_q(model, q)
    dqd = check_q(model, dqd, "dqd", coords=False)
    contact_point = real_array(contact_point, "contact_point", (3,))
    contact_impulse = real_array(contact_impulse, "contact_impulse")
    if jnp.shape(contact_impulse) not in ((3,), (6,)):
        raise ValueError(
            "contact_impulse must be a (3,) force impulse or a (6,) wrench impulse, got shape "
            f"{jnp.shape(contact_impulse)}"
        )
    if not isinstance(contact_body, int) or not 0 <= contact_body < model.nb:
        raise ValueError(
            f"contact_body must be an integer index in [0, {model.nb}), got {contact_body!r}"
        )
    model0 = model.replace(gravity=jnp.zeros_like(model.gravity))
    zero = jnp.zeros_like(q)

    def wrenches_of(dqd_, P_):
        f_ext = contact_wrench(model0, q, contact_body, P_, contact_point)
        return jk.joint_wrenches(model0, q, zero, dqd_, f_ext)

    P = jnp.asarray(contact_impulse, dtype=q.dtype)
    if not with_S:
        return wrenches_of(dqd, P), None
    # S = dF_int/dP with dqd(P) = X J_c^T P: the same pass on the unit impulses, batched with the
    # actual one (everything is linear in (dqd, P))
    k = P.shape[0]
    Jc = _contact_jacobian(model0, q, contact_body, contact_point, k)
    if mass_matrix is None:
        M = jk.mass_matrix(model0, q)
    else:
        M = real_array(mass_matrix, "mass_matrix", (model.nv, model.nv)).astype(q.dtype)
    X = impulse_response(M, Jc, coordinate_mask(locked, model.nb, "locked"))  # dqd = X P
    dq_cols = jnp.concatenate([dqd[None], X.T], axis=0)
    P_cols = jnp.concatenate([P[None], jnp.eye(k, dtype=q.dtype)], axis=0)
    Wall = jax.vmap(wrenches_of)(dq_cols, P_cols)
    return Wall[0], jnp.moveaxis(Wall[1:], 0, -1)
