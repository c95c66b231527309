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

__all__ = [
    "concrete",
    "safe_sqrt",
    "safe_norm",
    "guard",
    "real_array",
    "SMALL_N",
    "solve_small",
    "inv_small",
    "det_small",
    "sym3_eigvals",
    "svdvals",
    "sincos",
]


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


# -- small dense linear algebra without LAPACK custom calls ----------------------------------------
#
# jaxlib 0.10's batched LAPACK kernels block an XLA intra-op worker per call while their batch runs
# on the same pool; two of them run at once by XLA:CPU's thunk executor can deadlock the process
# under JAX's default flags (issue 17; tests/test_reliability/lapack_deadlock.py). For the small
# matrices of mechanisms (2 x 2 ... 12 x 12) plain arithmetic is also faster than a custom call per
# batch: these helpers unroll LU with partial pivoting (the same algorithm as LAPACK's getrf /
# getrs) and fall back to ``jnp.linalg`` above SMALL_N.

SMALL_N = 12


def _lu_small(A, B=None):
    """Unrolled LU with partial pivoting of A (..., n, n) applied to B (..., n, k).

    Returns (U (..., n, n) upper-triangular, B' = L^-1 P B or None, sign of the permutation)."""
    n = A.shape[-1]
    eye = jnp.eye(n, dtype=A.dtype)
    sign = jnp.ones(A.shape[:-2], A.dtype)
    for k in range(n - 1):
        col = jnp.abs(A[..., k:, k])
        p = jnp.argmax(col, axis=-1) + k  # pivot row (first maximum, as getrf)
        e = jax.nn.one_hot(p, n, dtype=A.dtype)  # (..., n)
        ek = eye[k]
        # swap rows k and p by arithmetic (a no-op when p == k)
        rp = jnp.einsum("...i,...ij->...j", e, A)
        d = ek - e
        A = A + d[..., :, None] * (rp - A[..., k, :])[..., None, :]
        if B is not None:
            bp = jnp.einsum("...i,...ij->...j", e, B)
            B = B + d[..., :, None] * (bp - B[..., k, :])[..., None, :]
        sign = jnp.where(p == k, sign, -sign)
        # multipliers (..., n-k-1); a zero pivot (the column below is zero too) gives zero
        # multipliers, as getrf does, so a singular A has det 0 instead of NaN
        piv = A[..., k : k + 1, k]
        zero = piv == 0
        f = jnp.where(zero, 0.0, A[..., k + 1 :, k] / jnp.where(zero, 1.0, piv))
        A = A.at[..., k + 1 :, :].add(-f[..., :, None] * A[..., k : k + 1, :])
        if B is not None:
            B = B.at[..., k + 1 :, :].add(-f[..., :, None] * B[..., k : k + 1, :])
    return A, B, sign


def _back_small(U, B):
    n = U.shape[-1]
    rows = [None] * n
    for i in range(n - 1, -1, -1):
        r = B[..., i, :]
        for j in range(i + 1, n):
            r = r - U[..., i, j, None] * rows[j]
        rows[i] = r / U[..., i, i, None]
    return jnp.stack(rows, axis=-2)


def _square(A, name):
    A = real_array(A, name)
    if A.ndim < 2 or A.shape[-1] != A.shape[-2]:
        raise ValueError(f"{name} must be a square (..., n, n) matrix, got shape {A.shape}")
    return A


def solve_small(A, B):
    """A^-1 B for small square A (..., n, n) and B (..., n) or (..., n, k), without a LAPACK call
    for n <= SMALL_N (unrolled LU with partial pivoting; ``jnp.linalg.solve`` above). A singular A
    gives inf/NaN, as ``jnp.linalg.solve`` does: guard the caller."""
    A = _square(A, "A")
    B = real_array(B, "B")
    n = A.shape[-1]
    vec = B.ndim == 1 or B.ndim == A.ndim - 1  # as jnp.linalg.solve: a vector or a matrix
    if B.ndim < 1 or B.shape[-1 if vec else -2] != n:
        raise ValueError(f"B must have shape (..., {n}) or (..., {n}, k), got shape {B.shape}")
    Bm = B[..., None] if vec else B
    if n > SMALL_N or n == 0:
        X = jnp.linalg.solve(A, Bm)
        return X[..., 0] if vec else X
    dtype = jnp.result_type(A, Bm)
    shape = jnp.broadcast_shapes(A.shape[:-2], Bm.shape[:-2])
    A = jnp.broadcast_to(A.astype(dtype), shape + A.shape[-2:])
    Bm = jnp.broadcast_to(Bm.astype(dtype), shape + Bm.shape[-2:])
    U, Bp, _ = _lu_small(A, Bm)
    X = _back_small(U, Bp)
    return X[..., 0] if vec else X


def inv_small(A):
    """A^-1 for small square A (..., n, n) (see ``solve_small``)."""
    A = _square(A, "A")
    n = A.shape[-1]
    if n > SMALL_N or n == 0:
        return jnp.linalg.inv(A)
    return solve_small(A, jnp.broadcast_to(jnp.eye(n, dtype=A.dtype), A.shape))


def det_small(A):
    """det A for small square A (..., n, n), without a LAPACK call for n <= SMALL_N."""
    A = _square(A, "A")
    n = A.shape[-1]
    if n > SMALL_N or n == 0:
        return jnp.linalg.det(A)
    if n == 1:
        return A[..., 0, 0]
    if n == 2:
        return A[..., 0, 0] * A[..., 1, 1] - A[..., 0, 1] * A[..., 1, 0]
    if n == 3:
        return jnp.einsum("...i,...i->...", A[..., 0, :], jnp.cross(A[..., 1, :], A[..., 2, :]))
    U, _, sign = _lu_small(A)
    return sign * jnp.prod(jnp.diagonal(U, axis1=-2, axis2=-1), axis=-1)


def sym3_eigvals(A):
    """(..., 3) ascending eigenvalues of symmetric 3 x 3 matrices A (..., 3, 3) in closed form
    (trigonometric solution of the characteristic cubic, O. K. Smith, Comm. ACM 4(4) 168, 1961),
    without a LAPACK call.

    q = tr A / 3, p = sqrt(tr((A - qI)^2) / 6), r = det((A - qI) / p) / 2, phi = acos(r) / 3:
    lambda = q + 2 p cos(phi + 2 pi k / 3). r is clipped just inside [-1, 1] and p kept positive,
    so the value and gradient stay finite at repeated eigenvalues (where the gradient of the
    individual eigenvalues is not defined). Accurate to about 1e-9 relative near repeated
    eigenvalues (the clip), to rounding elsewhere."""
    A = _square(A, "A")
    if A.shape[-1] != 3:
        raise ValueError(f"A must be (..., 3, 3), got shape {A.shape}")
    q = jnp.trace(A, axis1=-2, axis2=-1) / 3.0
    B = A - q[..., None, None] * jnp.eye(3, dtype=A.dtype)
    p = safe_sqrt(jnp.sum(B * B, axis=(-2, -1)) / 6.0, 1e-300)
    p = jnp.maximum(p, 1e-30 * jnp.maximum(jnp.abs(q), 1e-300))
    C = B / p[..., None, None]
    r = jnp.clip(det_small(C) / 2.0, -1.0 + 1e-12, 1.0 - 1e-12)
    phi = jnp.arccos(r) / 3.0
    hi = q + 2.0 * p * jnp.cos(phi)
    lo = q + 2.0 * p * jnp.cos(phi + 2.0 * np.pi / 3.0)
    return jnp.stack([lo, 3.0 * q - hi - lo, hi], axis=-1)


# ---- sin and cos of one argument by one range reduction -----------------------------------------
# XLA:CPU evaluates jnp.sin and jnp.cos separately, each with its own range reduction, and its
# float64 versions do not vectorise well (about 30 ns per pair here). sincos reduces x once to
# r in [-pi/4, pi/4] with x = k pi/2 + r (Cody & Waite: pi/2 split in three parts so that k times
# the first is exact), evaluates the Taylor polynomials of sin r and cos r (to r^17 and r^18:
# truncation below 1e-19 on [-pi/4, pi/4]) by Horner's rule in r^2, and picks sign and swap by
# the quadrant k mod 4. Plain arithmetic: it vectorises and fuses with its neighbours.

# pi/2 = P1 + P2 + P3, each with 33 significant bits (float64), or 8-12 (float32), so k * P1 and
# k * P2 are exact for |k| < 2^20 (float64) or 2^12 (float32); the values of fdlibm's and
# Cephes' reductions
_PIO2_F64 = (1.57079632673412561417e00, 6.07710050630396597660e-11, 2.02226624871116645580e-21)
_PIO2_F32 = (1.5703125, 4.837512969970703125e-4, 7.54978995489188216e-8)
_SIN_C = tuple((-1.0) ** j / float(np.prod(np.arange(1, 2 * j + 2))) for j in range(9))
_COS_C = tuple((-1.0) ** j / float(np.prod(np.arange(1, 2 * j + 1))) for j in range(10))


def svdvals(A):
    """(..., min(m, k)) singular values of A (..., m, k), descending (``jnp.linalg.svd`` without
    U and V). A matrix with a non-finite entry gives NaN singular values without calling LAPACK
    on it: LAPACK's scaling routine rejects an all-inf matrix and prints "On entry to DLASCL
    parameter number 4 had an illegal value" to stdout for every such matrix of a batch."""
    A = real_array(A, "A")
    if A.ndim < 2 or 0 in A.shape[-2:]:
        raise ValueError(f"A must be a (..., m, k) matrix with m, k >= 1, got shape {A.shape}")
    ok = jnp.all(jnp.isfinite(A), axis=(-2, -1))
    s = jnp.linalg.svd(jnp.where(ok[..., None, None], A, 0.0), compute_uv=False)
    return jnp.where(ok[..., None], s, jnp.nan)


def sincos(x):
    """(sin x, cos x) of real x (any shape) from one range reduction and two polynomials.

    Accurate to about 1 ulp for |x| up to 1e5 (float64) or 1e3 (float32), well beyond any joint
    angle; beyond that the reduction loses bits (use jnp.sin / jnp.cos). Differentiable: the
    derivative is (cos x, -sin x) by the same formulas (a custom JVP), so gradients stay on the
    fast path. NaN and inf give NaN, as jnp.sin does."""
    return _sincos(real_array(x, "x"))


def _sincos_impl(x):
    p1, p2, p3 = _PIO2_F32 if x.dtype == jnp.float32 else _PIO2_F64
    k = jnp.round(x * (2.0 / np.pi))
    r = ((x - k * p1) - k * p2) - k * p3
    r2 = r * r
    s = _SIN_C[-1]
    for c in _SIN_C[-2::-1]:
        s = s * r2 + c
    s = s * r
    c_ = _COS_C[-1]
    for c in _COS_C[-2::-1]:
        c_ = c_ * r2 + c
    n = jnp.mod(k, 4.0)  # quadrant: x = k pi/2 + r
    swap = (n == 1.0) | (n == 3.0)
    sin = jnp.where(swap, c_, s)
    cos = jnp.where(swap, s, c_)
    sin = jnp.where(n >= 2.0, -sin, sin)
    cos = jnp.where((n == 1.0) | (n == 2.0), -cos, cos)
    return sin, cos


@jax.custom_jvp
def _sincos(x):
    return _sincos_impl(x)


@_sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    s, c = _sincos(x)
    return (s, c), (c * dx, -s * dx)
