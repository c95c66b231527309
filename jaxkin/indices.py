"""Performance indices of mechanisms: singular values, conditioning, manipulability, global
averages over a workspace.

Small composable pure functions. Each takes one Jacobian (no batch axis): vmap over poses and
reduce with :func:`global_average` for workspace-averaged (global) indices. The capability
indices and actuator sizing (load, velocity, acceleration capacity) live in :mod:`jaxkin.capacity`
and are re-exported here.

References:
    J. K. Salisbury, J. J. Craig, Articulated hands: force control and kinematic issues (1982).
    T. Yoshikawa, Manipulability of robotic mechanisms, IJRR 4(2) (1985).
    C. Gosselin, J. Angeles, A global performance index for the kinematic optimization of
    robotic manipulators, J. Mech. Des. 113 (1991).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.capacity import (
    SIZING_VELOCITY_MODES,
    CapacityResult,
    acceleration_capacity,
    actuator_margins,
    load_capacity,
    pencil_eigen,
    size_acceleration,
    size_gravity,
    size_load,
    size_velocity,
    velocity_capacity,
    zonogon_load_capacity,
)
from jaxkin.numerics import inv_small, real_array, solve_small, svdvals

__all__ = [
    "singular_values",
    "condition_number",
    "inverse_condition_number",
    "manipulability",
    "global_average",
    "global_min_max",
    "split_jacobian",
    "payload_split",
    "isotropy_split",
    "gpi",
    "gci",
    "sensitivity",
    # capability indices and sizing, defined in jaxkin.capacity
    "CapacityResult",
    "actuator_margins",
    "load_capacity",
    "acceleration_capacity",
    "velocity_capacity",
    "pencil_eigen",
    "zonogon_load_capacity",
    "size_gravity",
    "size_load",
    "size_acceleration",
    "size_velocity",
    "SIZING_VELOCITY_MODES",
]


def _matrix(J, name: str = "J"):
    """``J`` as a real non-empty 2-D array (static shape check), or ValueError naming ``name``."""
    J = real_array(J, name)
    if J.ndim != 2 or 0 in J.shape:
        raise ValueError(
            f"{name} must be a non-empty 2-D matrix (no batch axis: use jax.vmap), got shape "
            f"{J.shape}"
        )
    return J


def _check_n_lin(n_lin, lo: int, hi: int):
    """``n_lin`` a Python int in [lo, hi], else ValueError naming n_lin."""
    if isinstance(n_lin, bool) or not isinstance(n_lin, int | np.integer) or not lo <= n_lin <= hi:
        raise ValueError(f"n_lin must be an int in [{lo}, {hi}] (linear columns), got {n_lin!r}")
    return int(n_lin)


def singular_values(J):
    """Singular values of J (m, k), descending."""
    return svdvals(_matrix(J))


def condition_number(J, eps: float = 1e-300):
    """sigma_max / sigma_min (2-norm condition number); a large finite number at singularity."""
    s = singular_values(J)
    return s[0] / jnp.maximum(s[-1], eps * jnp.maximum(s[0], 1.0))


def inverse_condition_number(J):
    """sigma_min / sigma_max in [0, 1]: 0 at a singularity, 1 isotropic. Gradient-safe."""
    s = singular_values(J)
    return jnp.where(s[0] > 0, s[-1] / jnp.where(s[0] > 0, s[0], 1.0), 0.0)


def manipulability(J):
    """Yoshikawa's manipulability sqrt(det(J J^T)) = product of singular values."""
    return jnp.prod(singular_values(J))


def _samples(values, mask):
    """(values (n,) real non-empty, mask None or (n,) bool), or ValueError naming the argument."""
    values = real_array(values, "values")
    if values.ndim != 1 or values.shape[0] == 0:
        raise ValueError(f"values must be a non-empty (n,) array of samples, got {values.shape}")
    if mask is not None:
        mask = real_array(mask, "mask")
        if mask.shape != values.shape:
            raise ValueError(f"mask must have the shape of values {values.shape}, got {mask.shape}")
        mask = mask != 0
    return values, mask


def global_average(values, weights=None, mask=None):
    """Workspace average: sum(w v) / sum(w) over the samples where ``mask`` is True.

    Args:
        values: (n,) index values at n sampled poses.
        weights: (n,) sample weights (e.g. volume elements), default 1.
        mask: (n,) bool, the samples inside the workspace (default all).
    """
    values, mask = _samples(values, mask)
    if weights is None:
        w = jnp.ones_like(values)
    else:
        w = real_array(weights, "weights").astype(values.dtype)
        if w.shape != values.shape:
            raise ValueError(f"weights must have the shape of values {values.shape}, got {w.shape}")
    if mask is not None:
        w = jnp.where(mask, w, 0.0)
        values = jnp.where(mask, values, 0.0)
    tot = jnp.sum(w)
    return jnp.where(tot > 0, jnp.sum(w * values) / jnp.where(tot > 0, tot, 1.0), jnp.nan)


def global_min_max(values, mask=None):
    """(min, max) of ``values`` (n,) over the masked samples ((+inf, -inf) when none is)."""
    values, mask = _samples(values, mask)
    if mask is None:
        return jnp.min(values), jnp.max(values)
    return jnp.min(jnp.where(mask, values, jnp.inf)), jnp.max(jnp.where(mask, values, -jnp.inf))


# ----------------------------------------------------------------------------- haptic split indices
# GPI (force / torque split), GCI (position / orientation split) and sensitivity, as used for the
# pantograph haptic device (Yoon and Ryu 2001, (P31)-(P34); spec pantograph_haptic.md section 8).
# Convention: J maps the twist x = (v_P; omega) to joint rates, so J[:, :n_lin] multiplies the
# linear velocity and J[:, n_lin:] the angular velocity; the wrench (f; m_P) = J^T tau.


def split_jacobian(J, n_lin: int = 3):
    """(J_v, J_w) = (J[:, :n_lin], J[:, n_lin:]): the columns multiplying v_P and omega."""
    J = _matrix(J)
    if J.shape[1] < 2:
        raise ValueError(f"J must have at least 2 columns to split, got shape {J.shape}")
    n_lin = _check_n_lin(n_lin, 1, J.shape[1] - 1)
    return J[:, :n_lin], J[:, n_lin:]


def payload_split(J, n_lin: int = 3) -> dict:
    """Local payload gains (Ozaki et al.; (P33)) of one Jacobian.

    Returns:
        dict: ``max``/``min`` singular values of J; ``force_max``/``force_min`` of J_v (N per
        N m with lengths in m); ``torque_max``/``torque_min`` of J_w (dimensionless).
    """
    Jv, Jw = split_jacobian(J, n_lin)
    s, sv, sw = singular_values(J), singular_values(Jv), singular_values(Jw)
    return {
        "max": s[0],
        "min": s[-1],
        "force_max": sv[0],
        "force_min": sv[-1],
        "torque_max": sw[0],
        "torque_min": sw[-1],
    }


def _ratio(s):
    return jnp.where(s[0] > 0, s[-1] / jnp.where(s[0] > 0, s[0], 1.0), 0.0)


def isotropy_split(J, n_lin: int = 3) -> dict:
    """Local isotropy 1/CN of J (``full``), of J_v (``pos``) and of J_w (``ori``), each in [0, 1]."""
    Jv, Jw = split_jacobian(J, n_lin)
    return {
        "full": _ratio(singular_values(J)),
        "pos": _ratio(singular_values(Jv)),
        "ori": _ratio(singular_values(Jw)),
    }


def _batched(Js):
    Js = real_array(Js, "Js")
    if Js.ndim != 3 or 0 in Js.shape:
        raise ValueError(f"Js must be a stack of Jacobians (n, m, k), got shape {Js.shape}")
    return Js


def gpi(Js, mask=None, weights=None, n_lin: int = 3) -> dict:
    """Global payload index (P31) with the force / torque split (P33).

    GPI = integral of a singular value over the workspace / its volume, as the (weighted) mean
    over the workspace samples.

    Args:
        Js: (n, m, k) Jacobians at n samples.
        mask: (n,) bool, the feasible samples (default all). weights: (n,) volume elements.

    Returns:
        dict with the keys of :func:`payload_split` (NaN where no sample is feasible).
    """
    loc = jax.vmap(lambda J: payload_split(J, n_lin))(_batched(Js))
    return {k: global_average(v, weights, mask) for k, v in loc.items()}


def gci(Js, mask=None, weights=None, n_lin: int = 3) -> dict:
    """Global conditioning index (P32; Gosselin and Angeles) with the position / orientation split.

    Returns:
        dict ``full``, ``pos``, ``ori``: workspace means of 1/CN of J, J_v, J_w.
    """
    loc = jax.vmap(lambda J: isotropy_split(J, n_lin))(_batched(Js))
    return {k: global_average(v, weights, mask) for k, v in loc.items()}


def sensitivity(J, E=None, n_lin: int = 3):
    """Sensitivity (P34; Grace and Colgate): worst-case output error per unit joint error.

    K = J^-1 maps joint increments to the twist increment; S_r = sum_j |K_rj| for each output r
    (m/rad for the n_lin linear rows, rad/rad for the rotational ones). With ``E`` (the Euler
    rate matrix, omega = E angle_rates) the rotational rows are those of E^-1 K.

    Returns:
        (n,) row sums; +inf where J is singular (never NaN).
    """
    J = _matrix(J)
    if J.shape[0] != J.shape[1]:
        raise ValueError(f"J must be square, got shape {J.shape}")
    n = J.shape[0]
    n_lin = _check_n_lin(n_lin, 0, n)
    sv = singular_values(J)
    ok = sv[-1] > 1e-13 * jnp.maximum(sv[0], 1e-300)
    Js = jnp.where(ok, J, jnp.eye(n, dtype=J.dtype))
    K = inv_small(Js)
    if E is not None:
        E = real_array(E, "E").astype(J.dtype)
        if E.shape != (n - n_lin, n - n_lin):
            raise ValueError(f"E must have shape {(n - n_lin, n - n_lin)}, got {E.shape}")
        K = jnp.concatenate([K[:n_lin], solve_small(E, K[n_lin:])], axis=0)
    S = jnp.sum(jnp.abs(K), axis=1)
    return jnp.where(ok, S, jnp.inf)
