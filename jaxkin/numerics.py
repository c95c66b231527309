"""Small numerical helpers shared across the library: concrete-value checks and gradient-safe
elementary functions (finite values and finite gradients at the points where the plain function
has none).

``concrete(x)`` lets input checks run eagerly and be skipped under ``jit`` (a traced value has no
concrete value); the ``safe_*`` functions follow the double-``where`` pattern, so the branch that
is not taken never produces a NaN that would leak into the gradient.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["concrete", "safe_sqrt", "safe_norm", "guard"]


def concrete(x, dtype=None):
    """``x`` as a numpy array if it is concrete (not a tracer), else None.

    Args:
        x: any array-like or a JAX tracer.
        dtype: optional numpy dtype to convert to (e.g. ``float``).

    Returns:
        ``np.asarray(x, dtype)``, or None when ``x`` is traced (under jit, vmap or grad) or cannot be
        converted.
    """
    try:
        return np.asarray(x, dtype=dtype)
    except (
        jax.errors.TracerArrayConversionError,
        jax.errors.ConcretizationTypeError,
        TypeError,
        ValueError,
    ):
        return None


def safe_sqrt(x, tiny=0.0):
    """sqrt(x) for x > tiny, else 0; its gradient is finite everywhere (0 where x <= tiny)."""
    ok = x > tiny
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, x, 1.0)), 0.0)


def safe_norm(x, axis=-1, tiny=0.0):
    """Euclidean norm along ``axis`` with a finite gradient at 0 (0 there)."""
    return safe_sqrt(jnp.sum(x * x, axis=axis), tiny)


def guard(d, tiny):
    """``d`` with ``|d| >= tiny`` (sign kept, + at 0): a finite stand-in for a divisor."""
    return jnp.where(jnp.abs(d) < tiny, jnp.where(d < 0, -tiny, tiny), d)
