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

__all__ = ["concrete", "safe_sqrt", "safe_norm", "guard", "real_array"]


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
    x = real_array(x, "x")
    ok = x > tiny
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, x, 1.0)), 0.0)


def safe_norm(x, axis=-1, tiny=0.0):
    """Euclidean norm along ``axis`` with a finite gradient at 0 (0 there)."""
    x = real_array(x, "x")
    return safe_sqrt(jnp.sum(x * x, axis=axis), tiny)


def guard(d, tiny):
    """``d`` with ``|d| >= tiny`` (sign kept, + at 0): a finite stand-in for a divisor."""
    d, tiny = real_array(d, "d"), real_array(tiny, "tiny", ())
    return jnp.where(jnp.abs(d) < tiny, jnp.where(d < 0, -tiny, tiny), d)


def real_array(x, name: str, shape=None):
    """``x`` as a real floating JAX array, or ``ValueError`` naming the argument ``name``.

    For the entry of public functions: None, a string, a ragged list, a complex or non-numeric
    dtype, or (with ``shape``) a shape other than ``shape`` raise ``ValueError`` naming ``name``
    and what is allowed. Integer and bool inputs become floats. Only dtypes and shapes are
    checked, so this works on tracers (under jit, vmap, grad) too.

    Args:
        x: the argument.
        name: its parameter name (for the message).
        shape: the required shape, a tuple whose ``None`` entries match any size; None: any.
    Returns:
        a floating JAX array (the default float dtype for integer input).
    Raises:
        ValueError: ``x`` is not a real array (of ``shape``).
    """
    want = "a real array" + (f" of shape {shape}" if shape is not None else "")
    if x is None or isinstance(x, str | bytes):
        raise ValueError(f"{name} must be {want}, got {x!r}")
    try:
        dt = jnp.asarray(x).dtype if isinstance(x, list | tuple) else jnp.result_type(x)
    except (TypeError, ValueError):
        dt = None
    if dt is None or not (
        jnp.issubdtype(dt, jnp.floating)
        or jnp.issubdtype(dt, jnp.integer)
        or jnp.issubdtype(dt, jnp.bool_)
    ):
        raise ValueError(f"{name} must be {want}, got {type(x).__name__} of dtype {dt}")
    try:
        a = jnp.asarray(x)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} must be {want} ({e})") from None
    if not jnp.issubdtype(a.dtype, jnp.floating):
        a = a.astype(jnp.result_type(float))
    if shape is not None and (
        a.ndim != len(shape) or any(w is not None and w != n for w, n in zip(shape, a.shape))
    ):
        raise ValueError(f"{name} must be {want}, got shape {a.shape}")
    return a
