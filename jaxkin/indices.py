"""Performance indices of mechanisms: singular values, conditioning, manipulability, global
averages over a workspace.

Small composable pure functions. Each takes one Jacobian (no batch axis): vmap over poses and
reduce with :func:`global_average` for workspace-averaged (global) indices.

References:
    J. K. Salisbury, J. J. Craig, Articulated hands: force control and kinematic issues (1982).
    T. Yoshikawa, Manipulability of robotic mechanisms, IJRR 4(2) (1985).
    C. Gosselin, J. Angeles, A global performance index for the kinematic optimization of
    robotic manipulators, J. Mech. Des. 113 (1991).
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = [
    "singular_values",
    "condition_number",
    "inverse_condition_number",
    "manipulability",
    "global_average",
    "global_min_max",
]


def singular_values(J):
    """Singular values of J, descending."""
    return jnp.linalg.svd(J, compute_uv=False)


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


def global_average(values, weights=None, mask=None):
    """Workspace average: sum(w v) / sum(w) over the samples where ``mask`` is True.

    Args:
        values: (n,) index values at n sampled poses.
        weights: (n,) sample weights (e.g. volume elements), default 1.
        mask: (n,) bool, the samples inside the workspace (default all).
    """
    values = jnp.asarray(values)
    w = jnp.ones_like(values) if weights is None else jnp.asarray(weights, values.dtype)
    if mask is not None:
        w = jnp.where(mask, w, 0.0)
        values = jnp.where(mask, values, 0.0)
    tot = jnp.sum(w)
    return jnp.where(tot > 0, jnp.sum(w * values) / jnp.where(tot > 0, tot, 1.0), jnp.nan)


def global_min_max(values, mask=None):
    """(min, max) of ``values`` over the masked samples."""
    values = jnp.asarray(values)
    if mask is None:
        return jnp.min(values), jnp.max(values)
    return jnp.min(jnp.where(mask, values, jnp.inf)), jnp.max(jnp.where(mask, values, -jnp.inf))
