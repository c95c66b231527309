"""Natural smoothing splines (Woltring/GCVSPL type) with analytic derivatives, and a Butterworth equivalent.

For each channel the smoother returns the function ``s`` that minimises (gait_chain spec sec. 4.1)

    C(s) = sum_k w_k (y_k - s(t_k))^2 + p * integral (s^(m)(t))^2 dt,

a natural spline of degree ``2m - 1`` with knots at the samples (``m = 3``: quintic, the source's
"5th-order Woltring filter"; ``m = 2``: the natural cubic smoothing spline). It is computed exactly
(spec sec. 4.3): B-spline basis of degree ``2m - 1`` on the knots ``[t_1 x 2m, t_2 .. t_{n-1},
t_n x 2m]`` (``n + 2m - 2`` functions), design matrix ``B``, penalty ``Omega_ij = int B_i^(m)
B_j^(m)`` by ``m``-point Gauss-Legendre per knot interval (exact: the integrand has degree
``2m - 2``), then ``(B^T W B + p Omega) c = B^T W y``. The system is symmetric positive definite
and banded (half-bandwidth ``2m - 1``); it is factored once by a banded Cholesky (``lax.scan``
over rows) and solved for all channels at once, so the cost is O(n m^2) and a 6001-sample record
at 10 kHz is as cheap as a 100-sample one. Time is rescaled internally to units of the mean
sample interval, which keeps the system well scaled at any sample rate.

Cut-off map (spec sec. 4.2): for uniform sampling with interval ``T`` the smoother acts as the
zero-phase filter ``H(w) = 1 / (1 + (w / w0)^(2m))`` with ``p = 1 / (T w0^(2m))``. ``w0 = 2 pi
fc`` for the half-amplitude (-6 dB, Woltring's) definition, ``w0 = 2 pi fc (sqrt 2 - 1)^(-1/(2m))``
for the half-power (-3 dB) one.

The Butterworth equivalent (spec sec. 4.4): an order-``m`` Butterworth low-pass run forward and
backward (combined gain ``1 / (1 + (f / fc)^(2m))`` in prewarped frequency, gain 1/2 at ``fc``),
ends padded by odd reflection, derivatives by central differences (second-order one-sided at the
ends).

Record ends (spec sec. 4.5): derivative estimates degrade within about one cut-off period (~0.1 s
at 6 Hz) of the ends of a record: analyse a cycle that sits inside a longer record.

All functions are pure JAX (no jit inside), take ``y`` of shape ``(T,)`` or ``(T, C)`` (channels
share the factorisation) and work under ``jax.jit``/``jax.vmap``/``jax.grad`` in float32 and
float64. Call them under ``jax.jit``: eager (op-by-op) dispatch compiles each of the many small
operations separately, which costs seconds to tens of seconds per new shape. Parameters that set
shapes or the filter design (``order``, ``fc_hz`` of the Butterworth
filter, ``cutoff_definition``) are static Python values.

Missing data: give the affected samples weight ``w_k = 0``; their values (NaN for a gap) are then
ignored and the spline bridges them. Nothing here replaces NaN silently: a NaN in ``y`` with a
non-zero weight propagates to the output.

Numerical range: the normal equations are formed and factored in the working precision, and
their rounding grows with ``p' = (2 pi fc T)^(-2m)`` (the smoothing parameter in sample units).
In float64 the relative error of the smoothed values is about ``3e-15 p'``: < 1e-7 for fs/fc up
to ~100 with the quintic (gait data: fs/fc = 20 at 120 Hz and 6 Hz), but ~1e-3 at fs/fc = 500
(10 kHz, 20 Hz). Decimate, or use a higher cut-off, for such ratios. In float32 keep
fs/fc below ~20.

References:
    H. J. Woltring, "A Fortran package for generalized, cross-validatory spline smoothing and
        differentiation", Advances in Engineering Software 8(2), 104-113, 1986.
    C. H. Reinsch, "Smoothing by spline functions", Numerische Mathematik 10, 177-183, 1967.
    C. de Boor, A Practical Guide to Splines, Springer, 1978 (B-spline recurrences).
    D. A. Winter, Biomechanics and Motor Control of Human Movement, 4th ed., Wiley, 2009, sec. 2.2
        (zero-lag Butterworth filtering).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.numerics import concrete, real_array

__all__ = [
    "CUTOFF_DEFINITIONS",
    "butterworth_coefficients",
    "butterworth_filtfilt",
    "butterworth_smooth",
    "cutoff_frequency",
    "smooth",
    "smoothing_operators",
    "smoothing_parameter",
    "spline_evaluate",
    "spline_fit",
    "transfer_function",
]

CUTOFF_DEFINITIONS = ("half_amplitude", "half_power")


# ----------------------------------------------------------------------------- argument checks


def _half_order(order: int) -> int:
    """Half-order m from the spline order (degree) 2m - 1."""
    if isinstance(order, bool) or not isinstance(order, int | np.integer):
        raise ValueError(
            f"order must be an odd integer >= 3 (3 = cubic, 5 = quintic), got {order!r}"
        )
    if order < 3 or order % 2 != 1:
        raise ValueError(f"order must be an odd integer >= 3 (3 = cubic, 5 = quintic), got {order}")
    return (int(order) + 1) // 2


def _check_cutoff_definition(cutoff_definition: str) -> None:
    if cutoff_definition not in CUTOFF_DEFINITIONS:
        raise ValueError(
            f"cutoff_definition must be one of {CUTOFF_DEFINITIONS}, got {cutoff_definition!r}"
        )


def _check_positive_static(name: str, value) -> None:
    real_array(value, name, ())  # None, a string, complex or an array: ValueError naming it
    try:
        v = float(value)
    except (TypeError, jax.errors.ConcretizationTypeError):
        return  # traced: cannot be checked at trace time
    if not (v > 0.0 and math.isfinite(v)):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")


def _prep_y(t, y):
    """(t (n,), y (n, C), squeeze flag) with shape checks (t strictly increasing where concrete)."""
    t = real_array(t, "t")
    if t.ndim != 1:
        raise ValueError(f"t must be a 1-D array of sample times (s), got shape {t.shape}")
    tc = concrete(t, float)  # None under jit: checked on concrete input only
    if tc is not None and tc.size > 1 and not np.all(np.diff(tc) > 0):
        raise ValueError("t must be strictly increasing sample times (s)")
    y = real_array(y, "y")
    if not jnp.issubdtype(y.dtype, jnp.floating):
        y = y.astype(t.dtype)
    squeeze = y.ndim == 1
    if squeeze:
        y = y[:, None]
    if y.ndim != 2 or y.shape[0] != t.shape[0]:
        raise ValueError(
            f"y must have shape (T,) or (T, C) with T = len(t) = {t.shape[0]}, got {y.shape}"
        )
    dtype = jnp.result_type(t.dtype, y.dtype)
    return t.astype(dtype), y.astype(dtype), squeeze


# ----------------------------------------------------------------------------- cut-off map


def _omega0(fc_hz, m: int, cutoff_definition: str):
    """w0 (rad/s) of H = 1/(1 + (w/w0)^(2m)) for a cut-off fc (spec sec. 4.2)."""
    _check_cutoff_definition(cutoff_definition)
    w = 2.0 * jnp.pi * fc_hz
    if cutoff_definition == "half_power":
        # |H| = 1/sqrt(2) at fc  <=>  (fc/f0)^(2m) = sqrt(2) - 1
        w = w * (math.sqrt(2.0) - 1.0) ** (-1.0 / (2 * m))
    return w


def smoothing_parameter(fc_hz, dt, order: int = 5, cutoff_definition: str = "half_amplitude"):
    """Smoothing parameter p of the spline criterion for a cut-off frequency (spec sec. 4.2).

    Args:
        fc_hz: cut-off frequency (Hz), > 0.
        dt: sample interval T (s), > 0.
        order: spline degree 2m - 1 (5 = quintic, the default; 3 = cubic).
        cutoff_definition: "half_amplitude" (gain 1/2 at fc, Woltring's) or "half_power"
            (gain 1/sqrt(2) at fc).

    Returns:
        p = 1 / (T w0^(2m)), in s^(2m - 1) for unit weights (e.g. 4.180e-8 s^5 for 6 Hz, 120 Hz,
        quintic).
    """
    m = _half_order(order)
    _check_positive_static("fc_hz", fc_hz)
    _check_positive_static("dt", dt)
    w0 = _omega0(fc_hz, m, cutoff_definition)
    return 1.0 / (dt * w0 ** (2 * m))


def cutoff_frequency(p, dt, order: int = 5, cutoff_definition: str = "half_amplitude"):
    """Inverse of :func:`smoothing_parameter`: the cut-off (Hz) of smoothing parameter p."""
    m = _half_order(order)
    _check_positive_static("p", p)
    _check_positive_static("dt", dt)
    _check_cutoff_definition(cutoff_definition)
    w0 = (p * dt) ** (-1.0 / (2 * m))
    if cutoff_definition == "half_power":
        w0 = w0 / (math.sqrt(2.0) - 1.0) ** (-1.0 / (2 * m))
    return w0 / (2.0 * jnp.pi)


def transfer_function(f_hz, fc_hz, order: int = 5, cutoff_definition: str = "half_amplitude"):
    """Asymptotic gain 1 / (1 + (f/f0)^(2m)) of the smoother (long uniform records, spec 4.2)."""
    _check_positive_static("fc_hz", fc_hz)
    f_hz = real_array(f_hz, "f_hz")
    m = _half_order(order)
    w0 = _omega0(fc_hz, m, cutoff_definition)
    return 1.0 / (1.0 + (2.0 * jnp.pi * f_hz / w0) ** (2 * m))


# ----------------------------------------------------------------------------- B-splines


def _knots(tau, m: int):
    """Knot vector [tau_1 x 2m, tau_2 .. tau_{n-1}, tau_n x 2m] (length n + 4m - 2)."""
    k = 2 * m
    return jnp.concatenate([jnp.repeat(tau[:1], k), tau[1:-1], jnp.repeat(tau[-1:], k)])


def _span(tau, x, m: int):
    """Knot-span index mu (into the knot vector) of each x; the last sample uses the last span."""
    n = tau.shape[0]
    i = jnp.clip(jnp.searchsorted(tau, x, side="right") - 1, 0, n - 2)
    return i + (2 * m - 1)


def _ratio(num, den):
    """num/den with 0/0 := 0 (repeated knots), gradient-safe."""
    ok = den > 0
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), 0.0)


def _local_basis(u, mu, x, degree: int, nder: int):
    """Non-zero B-splines of ``degree`` and their derivatives at x (Cox-de Boor recurrence).

    Args:
        u: knot vector.
        mu: (N,) span index per point (u[mu] <= x <= u[mu + 1]).
        x: (N,) points.
        degree: spline degree p.
        nder: highest derivative wanted.

    Returns:
        (nder + 1, N, p + 1): entry [d, k, r] = d-th derivative of B_{mu - p + r} at x_k.
    """
    # D[k][d]: (N, k + 1), d-th derivative of the degree-k B-splines B_{mu - k + r, k}
    D = [[jnp.ones_like(x)[:, None]]]
    for k in range(1, degree + 1):
        r = jnp.arange(k + 1)
        j = mu[:, None] - k + r[None, :]  # global index of B_{j, k}
        uj = u[j]
        ujk = u[j + k]
        uj1 = u[j + 1]
        ujk1 = u[j + k + 1]
        a = _ratio(jnp.ones_like(uj), ujk - uj)  # 1/(u_{j+k} - u_j)
        b = _ratio(jnp.ones_like(uj), ujk1 - uj1)  # 1/(u_{j+k+1} - u_{j+1})
        row = []
        for d in range(0, min(k, nder) + 1):
            prev = D[k - 1][d] if d == 0 else D[k - 1][d - 1]
            zero = jnp.zeros_like(prev[:, :1])
            left = jnp.concatenate([zero, prev], axis=1)  # B_{j, k-1}
            right = jnp.concatenate([prev, zero], axis=1)  # B_{j+1, k-1}
            if d == 0:
                # B_{j,k} = (x - u_j)/(u_{j+k} - u_j) B_{j,k-1} + (u_{j+k+1} - x)/(...) B_{j+1,k-1}
                row.append((x[:, None] - uj) * a * left + (ujk1 - x[:, None]) * b * right)
            else:
                # D^d B_{j,k} = k [D^{d-1} B_{j,k-1}/(u_{j+k}-u_j) - D^{d-1} B_{j+1,k-1}/(...)]
                row.append(k * (a * left - b * right))
        D.append(row)
    out = []
    for d in range(nder + 1):
        out.append(D[degree][d] if d < len(D[degree]) else jnp.zeros_like(D[degree][0]))
    return jnp.stack(out)


def _band_add(band, rows, cols, vals):
    """Scatter-add vals into a lower band store band[r, r - c] (only c <= r kept)."""
    k = rows - cols
    keep = k >= 0
    kk = jnp.where(keep, k, 0)
    return band.at[rows, kk].add(jnp.where(keep, vals, 0.0))


def _normal_equations(tau, w, p_scaled, m: int):
    """Lower band of B^T W B + p Omega, and B (row values, column start) at the samples."""
    n = tau.shape[0]
    degree = 2 * m - 1
    nb = n + 2 * m - 2
    u = _knots(tau, m)
    dtype = tau.dtype
    # design matrix at the samples: sample k sits in span k + degree (the last in the last span)
    mu = _span(tau, tau, m)
    Bk = _local_basis(u, mu, tau, degree, 0)[0]  # (n, degree + 1)
    cols = mu[:, None] - degree + jnp.arange(degree + 1)[None, :]
    band = jnp.zeros((nb, degree + 1), dtype)
    wB = w[:, None] * Bk
    rows_o = jnp.broadcast_to(cols[:, :, None], (n, degree + 1, degree + 1))
    cols_o = jnp.broadcast_to(cols[:, None, :], (n, degree + 1, degree + 1))
    band = _band_add(band, rows_o, cols_o, wB[:, :, None] * Bk[:, None, :])
    # penalty: m-point Gauss-Legendre on each knot interval [tau_i, tau_{i+1}] (exact)
    xg, wg = np.polynomial.legendre.leggauss(m)
    a, b = tau[:-1], tau[1:]
    h = b - a
    xq = (0.5 * (a + b))[:, None] + 0.5 * h[:, None] * jnp.asarray(xg, dtype)[None, :]
    wq = 0.5 * h[:, None] * jnp.asarray(wg, dtype)[None, :]
    mu_i = jnp.arange(n - 1) + degree
    mu_q = jnp.repeat(mu_i, m)
    Dq = _local_basis(u, mu_q, xq.reshape(-1), degree, m)[m]  # (m (n-1), degree + 1)
    cq = mu_q[:, None] - degree + jnp.arange(degree + 1)[None, :]
    wqf = wq.reshape(-1)
    rows_q = jnp.broadcast_to(cq[:, :, None], cq.shape + (degree + 1,))
    cols_q = jnp.broadcast_to(cq[:, None, :], cq.shape + (degree + 1,))
    pen = (p_scaled * wqf)[:, None, None] * Dq[:, :, None] * Dq[:, None, :]
    band = _band_add(band, rows_q, cols_q, pen)
    return band, Bk, cols, u


def _band_cholesky(band):
    """Banded Cholesky A = L L^T; band[r, k] = A[r, r - k] -> same layout for L."""
    nb, bw1 = band.shape
    bw = bw1 - 1
    dtype = band.dtype

    def step(P, arow):
        # P[a, b] = L[j - bw + a, j - bw + b] (previous bw rows, columns j-bw .. j-1)
        a_off = arow[1:][::-1]  # A[j, j-bw .. j-1]
        r = jax.scipy.linalg.solve_triangular(P, a_off, lower=True)
        d2 = arow[0] - jnp.dot(r, r)
        ljj = jnp.sqrt(jnp.where(d2 > 0, d2, jnp.finfo(dtype).tiny))
        Pn = jnp.zeros_like(P)
        Pn = Pn.at[:-1, :-1].set(P[1:, 1:]).at[-1, :-1].set(r[1:]).at[-1, -1].set(ljj)
        return Pn, jnp.concatenate([ljj[None], r[::-1]])

    P0 = jnp.eye(bw, dtype=dtype)
    _, L = jax.lax.scan(step, P0, band)
    # rows j < bw: entries referring to columns < 0 came out as r = A(=0) / 1 = 0
    return L


def _band_solve(L, rhs):
    """Solve L L^T c = rhs for rhs (nb, C) with L in lower band layout."""
    nb, bw1 = L.shape
    bw = bw1 - 1
    C = rhs.shape[1]
    dtype = rhs.dtype

    def fwd(zprev, inp):
        lrow, b = inp  # lrow[k] = L[j, j-k]; zprev[k-1] = z[j-k]
        zj = (b - lrow[1:] @ zprev) / lrow[0]
        return jnp.concatenate([zj[None], zprev[:-1]]), zj

    _, z = jax.lax.scan(fwd, jnp.zeros((bw, C), dtype), (L, rhs))
    # Lt[j, k] = L[j + k, j] = L_band[j + k, k]
    idx = jnp.arange(nb)[:, None] + jnp.arange(bw1)[None, :]
    valid = idx < nb
    Lt = jnp.where(valid, L[jnp.where(valid, idx, 0), jnp.arange(bw1)[None, :]], 0.0)

    def bwd(cnext, inp):
        lcol, zj = inp  # lcol[k] = L[j+k, j]; cnext[k-1] = c[j+k]
        cj = (zj - lcol[1:] @ cnext) / lcol[0]
        return jnp.concatenate([cj[None], cnext[:-1]]), cj

    _, c = jax.lax.scan(bwd, jnp.zeros((bw, C), dtype), (Lt, z), reverse=True)
    return c


def _band_matvec(band, c):
    """A @ c for symmetric A in lower band layout band[r, k] = A[r, r - k]; c (nb, C)."""
    nb, bw1 = band.shape
    out = band[:, 0, None] * c
    for k in range(1, bw1):
        # lower part: A[r, r-k] c[r-k]; upper part: A[r, r+k] = band[r+k, k], times c[r+k]
        out = out.at[k:].add(band[k:, k, None] * c[:-k])
        out = out.at[:-k].add(band[k:, k, None] * c[k:])
    return out


def _scaled_time(t):
    """(tau, T): times in units of the mean sample interval T, tau_1 = 0."""
    n = t.shape[0]
    T = (t[-1] - t[0]) / (n - 1)
    return (t - t[0]) / T, T


def spline_fit(t, y, p, order: int = 5, w=None, refine: int = 2):
    """Coefficients of the natural smoothing spline of order 2m - 1 (spec sec. 4.3).

    Args:
        t: (n,) strictly increasing sample times (s), n >= 2m.
        y: (n,) or (n, C) samples (any unit).
        p: smoothing parameter (s^(2m-1) times the unit of w), > 0; see smoothing_parameter.
        order: spline degree 2m - 1 (5 quintic, 3 cubic).
        w: optional (n,) non-negative weights (default 1); 0 drops a sample (missing data).
        refine: steps of iterative refinement of the banded solve (static). The system's
            condition number grows like (2 pi fc T)^(-2m) (about 1e11 for a quintic at 20 Hz and
            10 kHz); each step recovers digits lost to it.

    Returns:
        dict with "coef" ((n + 2m - 2, C) B-spline coefficients), "knots" (scaled), "t0" and "T"
        (s; the time scaling) and "m"; pass it to :func:`spline_evaluate`.
    """
    m = _half_order(order)
    t, y, squeeze = _prep_y(t, y)
    n = t.shape[0]
    if n < 2 * m:
        raise ValueError(f"t: the order-{order} spline needs at least {2 * m} samples, got {n}")
    if w is None:
        w = jnp.ones((n,), t.dtype)
    else:
        w = jnp.asarray(w, t.dtype)
        if w.shape != (n,):
            raise ValueError(f"w must have shape ({n},) (one weight per sample), got {w.shape}")
    # a sample with zero weight does not enter the fit: its value (NaN for a gap) is ignored
    y = jnp.where(w[:, None] > 0, y, 0.0)
    tau, T = _scaled_time(t)
    # p * int (d^m s/dt^m)^2 dt = p T^(1 - 2m) int (d^m s/dtau^m)^2 dtau
    p = real_array(p, "p", ()).astype(t.dtype)
    pc = concrete(p, float)
    if pc is not None and not (np.isfinite(pc) and pc > 0):
        # p = 0 has no roughness term: the n + 2m - 2 coefficients are not determined by n samples
        raise ValueError(f"p must be a finite smoothing parameter > 0, got {float(pc)!r}")
    p_scaled = p * T ** (1 - 2 * m)
    band, Bk, cols, u = _normal_equations(tau, w, p_scaled, m)
    nb = n + 2 * m - 2
    rhs = (
        jnp.zeros((nb, y.shape[1]), t.dtype)
        .at[cols]
        .add((w[:, None] * Bk)[:, :, None] * y[:, None, :])
    )
    L = _band_cholesky(band)
    coef = _band_solve(L, rhs)
    for _ in range(int(refine)):
        # iterative refinement: c += A^-1 (b - A c)
        coef = coef + _band_solve(L, rhs - _band_matvec(band, coef))
    return {
        "coef": coef[:, 0] if squeeze else coef,
        "knots": u,
        "tau": tau,
        "t0": t[0],
        "T": T,
        "m": m,
    }


def spline_evaluate(fit, x, nder: int = 2):
    """Values and derivatives of a fitted spline at times x.

    Args:
        fit: the dict returned by :func:`spline_fit`.
        x: (N,) times (s) inside [t_1, t_n] (outside, the end polynomial pieces are continued).
        nder: highest derivative (0 .. 2m - 1).

    Returns:
        tuple of nder + 1 arrays (N,) or (N, C): s, s' (unit/s), s'' (unit/s^2), ...
    Raises:
        ValueError: naming the argument: a fit that is not a spline_fit dict, x not a real 1-D
        array, nder not an int in 0 .. 2m - 1.
    """
    keys = ("coef", "knots", "tau", "t0", "T", "m")
    what = f"the dict returned by spline_fit (keys {keys})"
    if not isinstance(fit, dict) or "m" not in fit:
        raise ValueError(f"fit must be {what}, got {type(fit).__name__}")
    m = fit["m"]
    degree = 2 * m - 1
    if isinstance(nder, bool) or not isinstance(nder, int | np.integer) or not 0 <= nder <= degree:
        raise ValueError(f"nder must be an int in 0..{degree}, got {nder!r}")
    missing = [k for k in keys if k not in fit]
    if missing:
        raise ValueError(f"fit must be {what}, missing {missing}")
    x = real_array(x, "x")
    if hasattr(fit["T"], "dtype"):
        x = x.astype(fit["T"].dtype)
    if x.ndim != 1:
        raise ValueError(f"x must be a 1-D array of times (s), got shape {x.shape}")
    xs = (x - fit["t0"]) / fit["T"]
    mu = _span(fit["tau"], xs, m)
    Db = _local_basis(fit["knots"], mu, xs, degree, nder)  # (nder+1, N, degree+1)
    cols = mu[:, None] - degree + jnp.arange(degree + 1)[None, :]
    coef = fit["coef"]
    c = coef[cols]  # (N, degree+1[, C])
    out = []
    for d in range(nder + 1):
        if coef.ndim == 1:
            v = jnp.sum(Db[d] * c, axis=1)
        else:
            v = jnp.einsum("nr,nrc->nc", Db[d], c)
        out.append(v / fit["T"] ** d)
    return tuple(out)


def smooth(
    t,
    y,
    fc_hz=6.0,
    order: int = 5,
    cutoff_definition: str = "half_amplitude",
    w=None,
    t_eval=None,
    p=None,
):
    """Smooth and differentiate with the natural smoothing spline (Woltring's quintic by default).

    Args:
        t: (T,) strictly increasing sample times (s); uniform for the cut-off map to hold.
        y: (T,) or (T, C) samples, channels independent (they share one factorisation).
        fc_hz: cut-off frequency (Hz), > 0; mapped to p by :func:`smoothing_parameter` with the
            mean sample interval. Ignored when ``p`` is given.
        order: spline degree 2m - 1: 5 (quintic, m = 3, the spec's default) or 3 (cubic), ...
        cutoff_definition: "half_amplitude" (default, gain 1/2 at fc) or "half_power".
        w: optional (T,) weights (default 1; 0 for missing samples).
        t_eval: optional (N,) evaluation times (s); default the sample times.
        p: optional smoothing parameter (overrides fc_hz).

    Returns:
        (y_s, yd, ydd): smoothed values, first (unit/s) and second (unit/s^2) derivatives, each of
        the shape of y (or (N, ...) at t_eval).

    References:
        gait_chain spec sec. 4; Woltring (1986).
    """
    m = _half_order(order)
    t_arr, _, _ = _prep_y(t, y)
    n = t_arr.shape[0]
    if n < 2 * m:
        raise ValueError(f"t: the order-{order} spline needs at least {2 * m} samples, got {n}")
    if p is None:
        _check_positive_static("fc_hz", fc_hz)
        dt = (t_arr[-1] - t_arr[0]) / (n - 1)
        p = smoothing_parameter(fc_hz, dt, order, cutoff_definition)
    else:
        _check_cutoff_definition(cutoff_definition)
    fit = spline_fit(t, y, p, order, w)
    x = t_arr if t_eval is None else t_eval
    return spline_evaluate(fit, x, 2)


def smoothing_operators(
    t, fc_hz=6.0, order: int = 5, cutoff_definition: str = "half_amplitude", p=None
):
    """The linear maps S_d (d = 0, 1, 2) from samples to s^(d)(t_k), as dense (T, T) matrices.

    ``smooth(t, y)[d] == S_d @ y`` (spec sec. 4.3, 14); for short records (memory T^2).
    """
    t_arr = real_array(t, "t")
    if t_arr.ndim != 1:
        raise ValueError(f"t must be a 1-D array of sample times (s), got shape {t_arr.shape}")
    eye = jnp.eye(t_arr.shape[0], dtype=jnp.result_type(t_arr.dtype, float))
    return smooth(t_arr, eye, fc_hz, order, cutoff_definition, p=p)


# ----------------------------------------------------------------------------- Butterworth


def butterworth_coefficients(fc_hz: float, fs_hz: float, order: int = 3):
    """Digital Butterworth low-pass (b, a) by the bilinear transform with prewarping.

    Args:
        fc_hz: cut-off (Hz) of ONE pass (gain 1/sqrt(2)); forward-backward it is the -6 dB point.
        fs_hz: sample rate (Hz); fc_hz < fs_hz / 2.
        order: filter order N (3 is the quintic spline's equivalent, spec sec. 4.4).

    Returns:
        (b, a) numpy arrays of length N + 1, a[0] = 1.
    """
    if isinstance(order, bool) or not isinstance(order, int | np.integer) or order < 1:
        raise ValueError(f"order must be a positive integer, got {order!r}")
    _check_positive_static("fc_hz", fc_hz)
    _check_positive_static("fs_hz", fs_hz)
    fc_hz, fs_hz = float(fc_hz), float(fs_hz)
    if not fs_hz > 0:
        raise ValueError(f"fs_hz must be positive, got {fs_hz}")
    if not 0 < fc_hz < fs_hz / 2:
        raise ValueError(f"fc_hz must be in (0, fs_hz/2) = (0, {fs_hz / 2}), got {fc_hz}")
    # analog prototype poles on the unit circle, scaled to the prewarped cut-off
    wa = 2.0 * fs_hz * math.tan(math.pi * fc_hz / fs_hz)
    k = np.arange(order)
    poles = wa * np.exp(1j * np.pi * (2 * k + order + 1) / (2 * order))
    # bilinear transform s -> 2 fs (z - 1)/(z + 1): zeros all at z = -1
    zp = (2 * fs_hz + poles) / (2 * fs_hz - poles)
    a = np.real(np.poly(zp))
    b = np.real(np.poly(-np.ones(order)))
    b = b * (np.sum(a) / np.sum(b))  # unit DC gain
    return b, a


def _lfilter(b, a, x, zi):
    """Direct-form II transposed IIR filter along axis 0 (x (n, C)); zi (N, C) initial state."""
    N = len(a) - 1
    bj = jnp.asarray(b, x.dtype)
    aj = jnp.asarray(a, x.dtype)

    def step(z, xk):
        yk = bj[0] * xk + z[0]
        zn = jnp.concatenate([z[1:], jnp.zeros_like(z[:1])]) + bj[1:, None] * xk - aj[1:, None] * yk
        return zn, yk

    if N == 0:
        return bj[0] * x
    _, y = jax.lax.scan(step, zi, x)
    return y


def _steady_state(b, a):
    """Initial DF2T state for a unit step already in progress (numpy)."""
    N = len(a) - 1
    # z = A z + (b[1:] - a[1:] b0) u in steady state, with the companion-like update of _lfilter
    A = np.zeros((N, N))
    A[:, 0] = -a[1:]
    A[: N - 1, 1:] += np.eye(N - 1)
    rhs = b[1:] - a[1:] * b[0]
    return np.linalg.solve(np.eye(N) - A, rhs)


def butterworth_filtfilt(y, fc_hz: float, fs_hz: float, order: int = 3, pad: int | None = None):
    """Zero-lag Butterworth: order-N low-pass forward then backward (spec sec. 4.4).

    Args:
        y: (T,) or (T, C) uniformly sampled signal.
        fc_hz: per-pass cut-off (Hz); the combined gain 1/(1 + (f/fc)^(2N)) is 1/2 there.
        fs_hz: sample rate (Hz).
        order: N (per pass); 3 matches the quintic spline's asymptotic form.
        pad: samples of odd reflection added at each end (default 3 * (N + 1) * (fs/fc)/(2 pi),
            capped at T - 1).

    Returns:
        the filtered signal, shape of y.
    """
    b, a = butterworth_coefficients(fc_hz, fs_hz, order)
    y = real_array(y, "y")
    if not jnp.issubdtype(y.dtype, jnp.floating):
        y = y.astype(jnp.result_type(float))
    squeeze = y.ndim == 1
    if squeeze:
        y = y[:, None]
    if y.ndim != 2:
        raise ValueError(f"y must have shape (T,) or (T, C), got {y.shape}")
    n = y.shape[0]
    if pad is None:
        pad = int(3 * (order + 1) * fs_hz / (2 * math.pi * fc_hz))
    pad = int(min(max(pad, 0), n - 1))
    if pad < 0 or n < 2:
        raise ValueError(f"y needs at least 2 samples, got {n}")
    # odd reflection about the end samples: 2 y_0 - y_{pad..1}, y, 2 y_{n-1} - y_{n-2..n-1-pad}
    head = 2 * y[:1] - y[1 : pad + 1][::-1]
    tail = 2 * y[-1:] - y[n - 1 - pad : n - 1][::-1]
    x = jnp.concatenate([head, y, tail])
    zi = jnp.asarray(_steady_state(b, a), y.dtype)[:, None]
    f = _lfilter(b, a, x, zi * x[:1])
    f = _lfilter(b, a, f[::-1], zi * f[-1:])[::-1]
    out = f[pad : pad + n]
    return out[:, 0] if squeeze else out


def _central_diff(y, dt):
    """First derivative: central differences, second-order one-sided at the ends."""
    d = jnp.concatenate(
        [
            (-3 * y[:1] + 4 * y[1:2] - y[2:3]) / (2 * dt),
            (y[2:] - y[:-2]) / (2 * dt),
            (3 * y[-1:] - 4 * y[-2:-1] + y[-3:-2]) / (2 * dt),
        ]
    )
    return d


def _second_diff(y, dt):
    """Second derivative: central, second-order one-sided (4 points) at the ends."""
    return jnp.concatenate(
        [
            (2 * y[:1] - 5 * y[1:2] + 4 * y[2:3] - y[3:4]) / dt**2,
            (y[2:] - 2 * y[1:-1] + y[:-2]) / dt**2,
            (2 * y[-1:] - 5 * y[-2:-1] + 4 * y[-3:-2] - y[-4:-3]) / dt**2,
        ]
    )


def butterworth_smooth(
    t, y, fc_hz: float = 6.0, order: int = 3, cutoff_definition: str = "half_amplitude"
):
    """Zero-lag Butterworth equivalent of the smoothing spline, with central-difference derivatives.

    Args:
        t: (T,) uniform sample times (s), T >= 4; only the mean interval is used.
        y: (T,) or (T, C).
        fc_hz: cut-off (Hz): with "half_amplitude" the combined gain is 1/2 at fc (the spline's
            cut-off, spec sec. 4.4); with "half_power" it is 1/sqrt(2) at fc.
        order: per-pass order N (3 = the quintic spline's equivalent).
        cutoff_definition: as in :func:`smooth` (static).

    Returns:
        (y_f, yd, ydd) like :func:`smooth`.
    """
    _check_cutoff_definition(cutoff_definition)
    real_array(t, "t")  # None, a string, complex: ValueError naming t
    _check_positive_static("fc_hz", fc_hz)
    try:
        t_np = np.asarray(t, dtype=float)  # concrete sample times: they set the filter design
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError) as e:
        raise ValueError(
            "t must be concrete for butterworth_smooth (it sets the filter design)"
        ) from e
    t_arr, y_arr, squeeze = _prep_y(t, y)
    n = t_arr.shape[0]
    if n < 4:
        raise ValueError(f"t: need at least 4 samples, got {n}")
    try:
        dt = float((t_np[-1] - t_np[0]) / (n - 1))
    except (TypeError, ValueError) as e:
        raise ValueError(
            "t must be concrete for butterworth_smooth (it sets the filter design)"
        ) from e
    fc = float(fc_hz)
    if cutoff_definition == "half_power":
        # gain 1/sqrt(2) at fc: per-pass cut-off fc (sqrt 2 - 1)^(-1/(2N)) in prewarped frequency
        fc = fc * (math.sqrt(2.0) - 1.0) ** (-1.0 / (2 * order))
    yf = butterworth_filtfilt(y_arr, fc, 1.0 / dt, order)
    yd = _central_diff(yf, dt)
    ydd = _second_diff(yf, dt)
    if squeeze:
        return yf[:, 0], yd[:, 0], ydd[:, 0]
    return yf, yd, ydd
