"""External (contact) impulse of an instantaneous impact, in closed form.

Integrating ``M q'' + C + G = S^T tau + J^T F`` over an impact of vanishing duration (positions
fixed, finite forces deliver no impulse) gives

    M dqd = J^T P,        J qd+ = -e J qd-  along the constrained directions,

so with ``W = J M^-1 J^T`` (the inverse operational-space inertia at the contact):

- frictionless point contact (So, Yi, Kim eq. 9-17): ``P = -(1 + e) (n . v-) / (n^T W n) n``;
- sticking point contact: ``P = W^-1 dv`` with ``dv = -v- - e (n . v-) n`` (tangential velocity
  stopped), checked against the Coulomb cone ``|P_t| <= mu P_n``; outside it the planar/spatial
  sliding impulse ``P = P_n (n + mu d)``, ``d`` the unit tangential direction of the sticking
  impulse, ``P_n`` from the normal restitution condition;
- flat contact: every row of J is constrained (e.g. a foot's planar twist): the linear rows
  (the first ``len(normal)``) as for sticking, the remaining (angular) rows stopped; P is a wrench
  impulse.

Joint condition: a ``locked`` mask over q makes those coordinates rigid during the impact
(``dqd_locked = 0``; the joint transmits an impulsive torque ``(M dqd - J^T P)_locked``). This is
done with the projected matrix ``Pf M Pf + Pl`` (Pf, Pl the diagonal free/locked masks), so the
mask may be traced (vmap over joint conditions).

``variant="source_reduced"`` is the source's expression ``W_src = G_a (I*_aa)^-1 G_a^T`` with the
reduced inertia of the actuated coordinates of a free-floating system, kept for comparison only:
block inversion gives ``J M^-1 J^T = J_v M_vv^-1 J_v^T + W_src``, so the source drops the first term
(landing_body spec section 3, [correction]); its impulse does not satisfy the restitution law.

References:
    I. D. Walker, "Impact configurations and measures for kinematically redundant and multiple
    armed robot systems", IEEE Trans. Robot. Autom. 10(5), 1994 (effective mass n^T W n).
    B. R. So, B.-J. Yi, W. Kim, 2005, eq. (9-17).
    S. H. Lee, B.-J. Yi, S. H. Kim, Y. K. Kwak, IROS 2000.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.numerics import real_array, solve_small
from jaxkin.spatial import safe_norm

__all__ = ["ImpactResult", "contact_impulse", "CONTACTS", "VARIANTS", "effective_mass"]

CONTACTS = ("frictionless", "sticking", "flat")
VARIANTS = ("full", "source_reduced")


class ImpactResult(NamedTuple):
    """Result of :func:`contact_impulse` (a pytree).

    Attributes:
        impulse: (k,) contact impulse in the coordinates of J's rows (N s; N m s for angular rows).
        qd_plus: (n,) post-impact generalized velocity.
        effective_mass: () kg, ``1 / (n^T W n)`` along the normal (Walker's measure).
        dqd: (n,) velocity jump ``qd_plus - qd_minus``.
        W: (k, k) the inverse effective inertia ``J M^-1 J^T`` used (locked coordinates removed).
        locked_impulse: (n,) generalized impulse ``M dqd - J^T P`` carried by the locked
            coordinates (zero on free ones).
        v_minus: (k,) contact velocity ``J qd_minus`` before the impact.
        v_plus: (k,) contact velocity ``J qd_plus`` after it.
        in_cone: () bool, the sticking impulse satisfies ``|P_t| <= mu P_n`` (True for the
            frictionless and flat contacts).
    """

    impulse: jax.Array
    qd_plus: jax.Array
    effective_mass: jax.Array
    dqd: jax.Array
    W: jax.Array
    locked_impulse: jax.Array
    v_minus: jax.Array
    v_plus: jax.Array
    in_cone: jax.Array


def coordinate_mask(mask, n: int, name: str = "locked"):
    """A boolean mask over the n coordinates of q, or None (shared by the impact modules).

    Args:
        mask: None, or (n,) booleans (a list, numpy array or a traced array).
        n: the number of coordinates.
        name: the parameter's name for the ValueError.
    Returns:
        None, or the (n,) bool array.
    """
    if mask is None:
        return None
    if isinstance(mask, jax.Array | np.ndarray) or hasattr(mask, "shape"):
        m = jnp.asarray(mask)
    else:
        m = jnp.asarray(np.asarray(mask, dtype=bool))
    if m.shape != (n,):
        raise ValueError(f"{name} must be a boolean mask of shape ({n},) over q, got {m.shape}")
    return m.astype(bool)


def impulse_response(M, J, locked=None):
    """X = M^-1 J^T (n, k) with locked coordinates held fixed: the velocity jump dqd = X P.

    Solved with the projected matrix ``Pf M Pf + Pl`` (Pf, Pl the diagonal free/locked masks),
    so the mask may be traced.

    Args:
        M: (n, n) mass matrix; J: (k, n) contact Jacobian.
        locked: None or (n,) bool mask (:func:`coordinate_mask`) of the rigid coordinates.
    Returns:
        X (n, k), zero on the locked rows.
    """
    if locked is None:
        return solve_small(M, J.T)
    free = (~locked).astype(M.dtype)
    Mt = free[:, None] * M * free[None, :] + jnp.diag(1.0 - free)
    return solve_small(Mt, free[:, None] * J.T)


def effective_mass(M, J, normal=(0.0, 1.0), locked=None):
    """Walker's effective mass ``1 / (n^T J M^-1 J^T n)`` (kg) at a contact, along ``normal``."""
    M, J, n = _check(M, J, None, normal)
    locked = coordinate_mask(locked, M.shape[0], "locked")
    W = J @ impulse_response(M, J, locked)
    nk = jnp.zeros(J.shape[0], W.dtype).at[: n.shape[0]].set(n)
    return 1.0 / (nk @ W @ nk)


def _check(M, J, qd_minus, normal):
    M = real_array(M, "M")
    J = real_array(J, "J")
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise ValueError(f"M must be a square (n, n) mass matrix (no batch axis), got {M.shape}")
    n = M.shape[0]
    if J.ndim != 2 or J.shape[1] != n:
        raise ValueError(f"J must have shape (k, {n}) (contact Jacobian), got {J.shape}")
    nrm = real_array(normal, "normal").astype(M.dtype)
    if nrm.ndim != 1 or nrm.shape[0] > J.shape[0] or nrm.shape[0] not in (2, 3):
        raise ValueError(
            f"normal must be a (2,) planar or (3,) spatial unit vector with at most {J.shape[0]} "
            f"entries (the linear rows of J), got shape {nrm.shape}"
        )
    try:
        nv = np.asarray(normal, dtype=float)
        if abs(np.linalg.norm(nv) - 1.0) > 1e-6:
            raise ValueError(f"normal must be a unit vector, got {nv.tolist()}")
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        pass
    if qd_minus is not None:
        qd_minus = real_array(qd_minus, "qd_minus").astype(M.dtype)
        if qd_minus.shape != (n,):
            raise ValueError(f"qd_minus must have shape ({n},), got {qd_minus.shape}")
        return M, J.astype(M.dtype), nrm, qd_minus
    return M, J.astype(M.dtype), nrm


def _check_scalar_param(value, name, lo, hi=None):
    try:
        v = float(value)
    except (TypeError, jax.errors.ConcretizationTypeError, jax.errors.TracerArrayConversionError):
        return
    if v < lo or (hi is not None and v > hi):
        rng = f"[{lo}, {hi}]" if hi is not None else f">= {lo}"
        raise ValueError(f"{name} must be in {rng}, got {v}")


def contact_impulse(
    M,
    J,
    qd_minus,
    normal=(0.0, 1.0),
    restitution=0.0,
    contact: str = "frictionless",
    locked=None,
    mu=0.8,
    variant: str = "full",
    passive=None,
) -> ImpactResult:
    """Closed-form contact impulse and post-impact velocity.

    Args:
        M: (n, n) joint-space mass matrix at the impact configuration.
        J: (k, n) contact Jacobian, world frame: for point contacts the rows are the contact
            point's linear velocity (k = 2 planar (x, z) or 3 spatial); for ``contact="flat"`` the
            rows are a twist whose first ``len(normal)`` rows are linear (e.g. a planar foot
            (x, z, angle)).
        qd_minus: (n,) pre-impact generalized velocity.
        normal: (2,) or (3,) unit ground normal, in the linear rows' coordinates.
        restitution: Newton's coefficient e in [0, 1] along the normal.
        contact: "frictionless" (impulse along the normal only, default), "sticking" (the
            tangential velocity stopped; Coulomb check with ``mu``, sliding impulse outside the
            cone) or "flat" (every row of J constrained; angular rows stopped).
        locked: optional (n,) boolean mask of coordinates that are rigid during the impact.
        mu: Coulomb friction coefficient for "sticking".
        variant: "full" (default, ``W = J M^-1 J^T``) or "source_reduced" (the source's
            ``G_a I*_aa^-1 G_a^T``, comparison only; needs ``passive``; frictionless only).
        passive: (n,) boolean mask of the unactuated (floating-base) coordinates, for
            ``variant="source_reduced"``.
    Returns:
        :class:`ImpactResult`.
    Raises:
        ValueError: bad shapes, unknown contact or variant, e outside [0, 1], mu < 0.
    """
    if contact not in CONTACTS:
        raise ValueError(f"contact must be one of {CONTACTS}, got {contact!r}")
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    if qd_minus is None:
        raise ValueError("qd_minus must be an (n,) array of pre-impact velocities, got None")
    M, J, n, qd_minus = _check(M, J, qd_minus, normal)
    _check_scalar_param(restitution, "restitution", 0.0, 1.0)
    _check_scalar_param(mu, "mu", 0.0)
    nq, k = M.shape[0], J.shape[0]
    d = n.shape[0]
    if contact != "flat" and k != d:
        raise ValueError(
            f"J must have {d} rows (the contact point's linear velocity) for contact={contact!r} "
            f"with a {d}-D normal, got {k}"
        )
    locked = coordinate_mask(locked, nq, "locked")
    e = jnp.asarray(restitution, M.dtype)
    nk = jnp.zeros(k, M.dtype).at[:d].set(n)  # the normal in J's row space
    v_minus = J @ qd_minus
    X = impulse_response(M, J, locked)  # dqd = X P
    W = J @ X  # W = J M^-1 J^T (locked coordinates removed)
    in_cone = jnp.asarray(True)

    if variant == "source_reduced":
        if contact != "frictionless":
            raise ValueError("variant='source_reduced' is defined for contact='frictionless' only")
        if passive is None:
            raise ValueError(
                "passive (a boolean mask over q) is required for variant='source_reduced'"
            )
        pm = np.asarray(passive, dtype=bool)
        if pm.shape != (nq,):
            raise ValueError(f"passive must be a boolean mask of shape ({nq},), got {pm.shape}")
        iv, ia = np.flatnonzero(pm), np.flatnonzero(~pm)
        Mvv, Mva, Maa = M[np.ix_(iv, iv)], M[np.ix_(iv, ia)], M[np.ix_(ia, ia)]
        # I*_aa = M_aa - M_av M_vv^-1 M_va;  G_a = J_a - J_v M_vv^-1 M_va  (source eq. 12-14)
        K = solve_small(Mvv, Mva)
        I_aa = Maa - Mva.T @ K
        G_a = J[:, ia] - J[:, iv] @ K
        W_used = G_a @ solve_small(I_aa, G_a.T)
    else:
        W_used = W

    nWn = nk @ W_used @ nk
    vn = nk @ v_minus
    if contact == "frictionless":
        # eq. (17): P = -(1 + e) (v_I . n) / (n^T W n) along n
        P = (-(1.0 + e) * vn / nWn) * nk
    else:
        # target velocity change: tangential (and angular) rows stopped, normal to -e v_n
        dv = -v_minus - e * vn * nk
        P_stick = solve_small(W, dv)
        if contact == "flat":
            P = P_stick
        else:
            Pn = nk @ P_stick
            Pt = P_stick - Pn * nk
            Pt_norm = safe_norm(Pt)
            mu_ = jnp.asarray(mu, M.dtype)
            in_cone = Pt_norm <= mu_ * Pn
            # sliding (planar/spatial Coulomb impulse): P = P_n (n + mu t), t along P_t
            t = Pt / jnp.maximum(Pt_norm, jnp.finfo(M.dtype).tiny ** 0.5)
            dirn = nk + mu_ * t
            Pn_slide = -(1.0 + e) * vn / (nk @ W @ dirn)
            P = jnp.where(in_cone, P_stick, Pn_slide * dirn)
    dqd = X @ P
    qd_plus = qd_minus + dqd
    locked_impulse = M @ dqd - J.T @ P
    if locked is not None:
        locked_impulse = jnp.where(locked, locked_impulse, 0.0)
    else:
        locked_impulse = jnp.zeros_like(locked_impulse)
    return ImpactResult(
        impulse=P,
        qd_plus=qd_plus,
        effective_mass=1.0 / nWn,
        dqd=dqd,
        W=W_used,
        locked_impulse=locked_impulse,
        v_minus=v_minus,
        v_plus=J @ qd_plus,
        in_cone=in_cone,
    )
