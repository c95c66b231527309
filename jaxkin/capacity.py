"""Capability indices of (redundantly) actuated mechanisms and the actuator sizing that inverts
them: load, velocity and acceleration capacity at one posture.

Generic: any number of actuators N_A and task dimension m (closed-form eigenvalues for m = 2), any
SPD task weighting W. Each function takes one posture (no batch axis): vmap over postures. The
names are re-exported by :mod:`jaxkin.indices`.

References:
    M. Thomas, H. C. Yuan-Chou, D. Tesar, Optimal actuator sizing for robotic manipulators based
    on local dynamic criteria (1985) (the three indices and the sizing idea).
    S. H. Lee, B.-J. Yi, Y. K. Kwak, Performance analysis and optimal actuator sizing for
    anthropomorphic robot modules with redundant actuation (1995), sections 3 and 5, with the
    corrections of the redundant_arm spec (sections 6-7, 12).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import jax.scipy.linalg

from jaxkin.numerics import inv_small, real_array, safe_sqrt

__all__ = [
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


class CapacityResult(NamedTuple):
    """A capability index at one posture.

    Attributes:
        value: scalar, the index (min over actuators; 0 where infeasible or invalid).
        per_actuator: (N_A,) the per-actuator values (+inf for an actuator that never binds).
        limiting: int scalar, index of the binding actuator.
        direction: (m,) critical task direction, W-unit (e^T W e = 1).
        feasible: (N_A,) bool, statically feasible actuators (|tau_g| <= limit).
        bounded: bool scalar, False where ``value`` is +inf by design: every actuator is feasible
            and none binds (e.g. an all-zero G_Au or I_Au at a singular Jacobian: no task load
            reaches any actuator).
        binds: (N_A,) bool, False where ``per_actuator`` is +inf by design (that actuator never
            binds: a zero row, or no finite speed bound).
    """

    value: jax.Array
    per_actuator: jax.Array
    limiting: jax.Array
    direction: jax.Array
    feasible: jax.Array
    bounded: jax.Array
    binds: jax.Array


def _w_matrix(W, m, dtype, ref=""):
    if W is None:
        return jnp.eye(m, dtype=dtype)
    W = real_array(W, "W").astype(dtype)
    if W.shape != (m, m):
        to = f" (to match {ref})" if ref else ""
        raise ValueError(
            f"W must be an SPD ({m}, {m}) task weighting matrix{to}, got shape {W.shape}"
        )
    return W


def _vec(name, x, n=None, ref=""):
    x = real_array(x, name)
    if x.ndim != 1 or (n is not None and x.shape[0] != n):
        want = f"({n},)" if n is not None else "(N_A,)"
        to = f" to match {ref}" if ref else ""
        raise ValueError(
            f"{name} must have shape {want}{to} (no batch axis: use jax.vmap), got {x.shape}"
        )
    return x


def _mat(name, x, what):
    """``x`` a real non-empty 2-D array, else ValueError naming ``name`` (``what``: its shape)."""
    x = real_array(x, name)
    if x.ndim != 2 or 0 in x.shape:
        raise ValueError(
            f"{name} must have shape {what} (no batch axis: use jax.vmap), got {x.shape}"
        )
    return x


def _valid(valid):
    """``valid`` as a () bool array (a traced flag passes), else ValueError naming valid."""
    return real_array(valid, "valid", ()) != 0


def _scalar(name, x):
    return real_array(x, name, ())


def actuator_margins(tau_g, limit):
    """Actuator range left after holding gravity (spec 6.1; source eq. 16 and 25 corrected).

    T_min = -T^M - tau_g, T_max = T^M - tau_g; feasible iff |tau_g| <= T^M; symmetric margin
    T_ext = T^M - |tau_g| if feasible else 0.

    Args:
        tau_g: (N_A,) actuator forces that hold the mechanism against gravity (N or N m).
        limit: (N_A,) or scalar capacities T^M > 0.
    Returns:
        (T_min, T_max, T_ext, feasible), each (N_A,).
    """
    tau_g = _vec("tau_g", tau_g)
    limit = real_array(limit, "limit").astype(tau_g.dtype)
    if limit.shape not in ((), tau_g.shape):
        raise ValueError(
            f"limit must be a scalar or have shape {tau_g.shape} to match tau_g, got {limit.shape}"
        )
    limit = jnp.broadcast_to(limit, tau_g.shape)
    T_min = -limit - tau_g
    T_max = limit - tau_g
    feasible = jnp.abs(tau_g) <= limit
    T_ext = jnp.where(feasible, limit - jnp.abs(tau_g), 0.0)
    return T_min, T_max, T_ext, feasible


def _finish(per, T_ext, feasible, dirs, valid, binds):
    """Min over actuators with the binding index and its direction; zeros where invalid.

    ``binds`` (N_A,): the actuators whose ``per`` is finite by construction (the others are the
    +inf of an actuator that never binds); the flags of :class:`CapacityResult` follow from it."""
    per = jnp.where(feasible, per, 0.0)
    n = jnp.argmin(per)
    value = jnp.where(valid, per[n], 0.0)
    per = jnp.where(valid, per, 0.0)
    binds = binds | ~feasible | ~valid  # per_actuator is 0 there
    bounded = ~valid | jnp.any(~feasible) | jnp.any(binds)
    return CapacityResult(value, per, n, dirs[n], feasible, bounded, binds)


def _row_capacity(R, tau_g, limit, W, valid):
    """min_n T_ext,n / (r_n W^-1 r_n^T)^(1/2) for rows r_n of R (N_A, m)."""
    _, _, T_ext, feasible = actuator_margins(tau_g, limit)
    Winv = inv_small(W)
    Wr = R @ Winv  # rows: (W^-1 r_n)^T
    den = jnp.sum(Wr * R, axis=1)  # r_n W^-1 r_n^T
    pos = den > 0
    root = safe_sqrt(den)
    per = jnp.where(pos, T_ext / jnp.where(pos, root, 1.0), jnp.inf)
    dirs = Wr / jnp.where(pos, root, 1.0)[:, None]  # W-unit critical directions
    return _finish(per, T_ext, feasible, dirs, valid, pos)


def load_capacity(G_Au, tau_g, limit, W=None, valid=True) -> CapacityResult:
    """Maximum load-handling capacity (spec 6.2; source eq. 17-24 corrected).

    The radius of the largest W-ball of task forces T_u that every actuator can add to its
    gravity load: F_n = T_ext,n / (g_n^T W^-1 g_n)^(1/2), F = min_n F_n, where g_n is column n of
    G_A^u (T_A = G_A^u^T T_u, the minimum-norm force distribution). Critical direction
    W^-1 g_n* (W-unit).

    Args:
        G_Au: (m, N_A) = G_A^u (the min-norm force distribution, T_A = G_Au^T T_u).
        tau_g: (N_A,) gravity loads of the actuators; limit: (N_A,) or scalar capacities.
        W: (m, m) SPD task weighting (default identity).
        valid: bool scalar; False returns 0 (e.g. a closed-loop singularity).
    Returns:
        :class:`CapacityResult`, value in N (or the unit of T_u).
    """
    G_Au = _mat("G_Au", G_Au, "(m, N_A)")
    tau_g = _vec("tau_g", tau_g, G_Au.shape[1], f"G_Au {G_Au.shape}")
    W = _w_matrix(W, G_Au.shape[0], G_Au.dtype, f"G_Au {G_Au.shape}")
    return _row_capacity(G_Au.T, tau_g, limit, W, _valid(valid))


def acceleration_capacity(I_Au, tau_g, limit, W=None, valid=True) -> CapacityResult:
    """Maximum task acceleration from rest (spec 6.3; source eq. 26-33 corrected).

    T_A = I*_Au udd at ud = 0; a_n = T_ext,n / (r_n W^-1 r_n^T)^(1/2) with r_n = row n of I*_Au.

    Args:
        I_Au: (N_A, m) actuator-space inertia I*_Au = G_A^u^T I*_uu.
        tau_g, limit, W, valid: as :func:`load_capacity`.
    Returns:
        :class:`CapacityResult`, value in m/s^2.
    """
    I_Au = _mat("I_Au", I_Au, "(N_A, m)")
    tau_g = _vec("tau_g", tau_g, I_Au.shape[0], f"I_Au {I_Au.shape}")
    W = _w_matrix(W, I_Au.shape[1], I_Au.dtype, f"I_Au {I_Au.shape}")
    return _row_capacity(I_Au, tau_g, limit, W, _valid(valid))


def pencil_eigen(S, W):
    """Extreme eigenvalues and W-unit eigenvectors of the symmetric-definite pencil S x = lam W x.

    Computed as the eigenvalues of L^-1 S L^-T (W = L L^T); closed form (trace and discriminant)
    for 2 x 2, so the gradients stay finite, ``eigh`` otherwise.

    Args:
        S: (m, m) symmetric; W: (m, m) SPD.
    Returns:
        (lam_min, lam_max, x_min (m,), x_max (m,)) with x^T W x = 1.
    """
    S = _mat("S", S, "(m, m)")
    m = S.shape[0]
    if S.shape != (m, m):
        raise ValueError(f"S must be a square (m, m) matrix, got {S.shape}")
    W = real_array(W, "W", (m, m)).astype(S.dtype)
    L = jnp.linalg.cholesky(W)
    Li = jax.scipy.linalg.solve_triangular(L, jnp.eye(m, dtype=S.dtype), lower=True)
    A = Li @ (0.5 * (S + S.T)) @ Li.T
    if m == 2:
        a, b, d = A[0, 0], A[0, 1], A[1, 1]
        mean = 0.5 * (a + d)
        rad = safe_sqrt(0.25 * (a - d) ** 2 + b * b)
        lo, hi = mean - rad, mean + rad

        def vec(lam):
            # eigenvector of [[a, b], [b, d]] for lam: the larger of (b, lam - a) and (lam - d, b)
            v1 = jnp.stack([b, lam - a])
            v2 = jnp.stack([lam - d, b])
            v = jnp.where(jnp.sum(v1 * v1) >= jnp.sum(v2 * v2), v1, v2)
            nv = jnp.sum(v * v)
            ok = nv > 0
            return jnp.where(
                ok, v / safe_sqrt(jnp.where(ok, nv, 1.0)), jnp.array([1.0, 0.0], S.dtype)
            )

        y_lo = vec(lo)
        y_hi = jnp.where(rad > 0, vec(hi), jnp.stack([-y_lo[1], y_lo[0]]))
    else:
        lam, Y = jnp.linalg.eigh(A)
        lo, hi, y_lo, y_hi = lam[0], lam[-1], Y[:, 0], Y[:, -1]
    # x = L^-T y has x^T W x = y^T y = 1
    return lo, hi, Li.T @ y_lo, Li.T @ y_hi


def _velocity_eigs(P_Auu, W):
    P_Auu = real_array(P_Auu, "P_Auu")
    if P_Auu.ndim != 3 or P_Auu.shape[1] != P_Auu.shape[2] or 0 in P_Auu.shape:
        raise ValueError(f"P_Auu must have shape (N_A, m, m), got {P_Auu.shape}")
    W = _w_matrix(W, P_Auu.shape[1], P_Auu.dtype, f"P_Auu {P_Auu.shape}")
    return jax.vmap(lambda S: pencil_eigen(S, W))(P_Auu)


def velocity_capacity(P_Auu, tau_g, limit, W=None, valid=True) -> CapacityResult:
    """Maximum task speed in every direction (spec 6.4; source eq. 34-45 corrected).

    At udd = 0, T_A,n - tau_g,n = v^2 e^T S_n e (S_n the symmetric part of plane n of P*_Auu,
    e^T W e = 1), bounded by v^2 [lam_min,n, lam_max,n] of the pencil S_n x = lam W x. Then
    v_n^2 = min(T_max,n / lam_max,n if lam_max,n > 0, T_min,n / lam_min,n if lam_min,n < 0),
    v_n = 0 if infeasible, v = min_n v_n. The printed eq. 41 quotient e^T W^-1 P e / e^T e is not
    this bound when W is not a multiple of I (spec 12).

    Args:
        P_Auu: (N_A, m, m) actuator-space power array.
        tau_g, limit, W, valid: as :func:`load_capacity`.
    Returns:
        :class:`CapacityResult`, value in m/s; direction: eigenvector of the binding eigenvalue.
    """
    lo, hi, x_lo, x_hi = _velocity_eigs(P_Auu, W)
    tau_g = _vec("tau_g", tau_g, lo.shape[0], "P_Auu")
    valid = _valid(valid)
    T_min, T_max, T_ext, feasible = actuator_margins(tau_g, limit)
    ph, pl = hi > 0, lo < 0
    v2_hi = jnp.where(ph, T_max / jnp.where(ph, hi, 1.0), jnp.inf)
    v2_lo = jnp.where(pl, T_min / jnp.where(pl, lo, 1.0), jnp.inf)
    v2 = jnp.minimum(v2_hi, v2_lo)
    fin = jnp.isfinite(v2)
    per = jnp.where(fin, safe_sqrt(jnp.where(fin, v2, 1.0)), jnp.inf)
    dirs = jnp.where((v2_hi <= v2_lo)[:, None], x_hi, x_lo)
    return _finish(per, T_ext, feasible, dirs, valid, fin)


def zonogon_load_capacity(G_uA, T_min, T_max, W=None, valid=True):
    """Exact load capacity of a redundantly actuated planar task: W-inradius of the zonogon.

    The task forces the actuators can add to their gravity loads form the zonogon
    Z = {G_uA^T X : T_min <= X <= T_max} (2-D, generators c_n = rows of G_uA). Its facets are
    normal to K c_n, with support h(d) = d^T c0 + sum_n r_n |d^T c_n| (c0 = G_uA^T (T_min +
    T_max)/2, r = (T_max - T_min)/2). The radius of the largest W-ball about the origin inside Z is
    min over facets of h(d) / (d^T W^-1 d)^(1/2) (0 if the origin is outside). It is >= the
    min-norm :func:`load_capacity` (equal for non-redundant actuation).

    Args:
        G_uA: (N_A, 2) = G_u^A (actuated-coordinate rates per task rate).
        T_min, T_max: (N_A,) actuator ranges left after gravity (see :func:`actuator_margins`).
        W: (2, 2) SPD task weighting.
    Returns:
        (value, normal (2,)) the inradius (N) and the unit normal of the binding facet; value 0
        and normal 0 where every row of G_uA is zero (Z is a point).
    """
    G_uA = real_array(G_uA, "G_uA")
    if G_uA.ndim != 2 or G_uA.shape[1] != 2 or G_uA.shape[0] == 0:
        raise ValueError(f"G_uA must have shape (N_A, 2) (planar task), got {G_uA.shape}")
    T_min = _vec("T_min", T_min, G_uA.shape[0], f"G_uA {G_uA.shape}").astype(G_uA.dtype)
    T_max = _vec("T_max", T_max, G_uA.shape[0], f"G_uA {G_uA.shape}").astype(G_uA.dtype)
    W = _w_matrix(W, 2, G_uA.dtype)
    valid = _valid(valid)
    Winv = inv_small(W)
    c0 = G_uA.T @ (0.5 * (T_min + T_max))
    r = 0.5 * (T_max - T_min)
    K = jnp.array([[0.0, -1.0], [1.0, 0.0]], G_uA.dtype)
    d = jnp.concatenate([G_uA @ K.T, -(G_uA @ K.T)], axis=0)  # (2 N_A, 2) facet normals
    h = d @ c0 + jnp.abs(d @ G_uA.T) @ r
    den = jnp.einsum("ni,ij,nj->n", d, Winv, d)
    pos = den > 1e-300
    dist = jnp.where(pos, h / safe_sqrt(jnp.where(pos, den, 1.0)), jnp.inf)
    k = jnp.argmin(dist)
    # all generators zero (e.g. G_uA = 0 at a singular posture): Z is the point {0}, radius 0
    # (was +inf: no facet was left to bind)
    ok = valid & jnp.all(T_min <= T_max) & jnp.any(pos)
    value = jnp.where(ok, jnp.maximum(dist[k], 0.0), 0.0)
    nd = d[k] / jnp.where(pos[k], jnp.sqrt(jnp.where(pos[k], jnp.sum(d[k] ** 2), 1.0)), 1.0)
    return value, nd


def size_gravity(tau_g):
    """Capacity each actuator needs to hold the posture: |tau_g| (N_A,)."""
    return jnp.abs(_vec("tau_g", tau_g))


def size_load(G_Au, tau_g, F_req, W=None):
    """Capacity each actuator needs for a load capacity F_req at this posture (spec 7, eq. 48-49).

    T^M_n = |tau_g,n| + F_req (g_n^T W^-1 g_n)^(1/2) (eq. 48 prints W: corrected to W^-1).

    Returns:
        (N_A,) capacities; take the max over the workspace to size the actuators.
    """
    G_Au = _mat("G_Au", G_Au, "(m, N_A)")
    tau_g = _vec("tau_g", tau_g, G_Au.shape[1], f"G_Au {G_Au.shape}")
    W = _w_matrix(W, G_Au.shape[0], G_Au.dtype, f"G_Au {G_Au.shape}")
    F_req = _scalar("F_req", F_req)
    R = G_Au.T
    return jnp.abs(tau_g) + F_req * safe_sqrt(jnp.sum((R @ inv_small(W)) * R, axis=1))


def size_acceleration(I_Au, tau_g, A_req, W=None):
    """Capacity each actuator needs for an acceleration capacity A_req (spec 7, eq. 52-53).

    T^M_n = |tau_g,n| + A_req (r_n W^-1 r_n^T)^(1/2), r_n = row n of I*_Au.
    """
    I_Au = _mat("I_Au", I_Au, "(N_A, m)")
    tau_g = _vec("tau_g", tau_g, I_Au.shape[0], f"I_Au {I_Au.shape}")
    W = _w_matrix(W, I_Au.shape[1], I_Au.dtype, f"I_Au {I_Au.shape}")
    A_req = _scalar("A_req", A_req)
    return jnp.abs(tau_g) + A_req * safe_sqrt(jnp.sum((I_Au @ inv_small(W)) * I_Au, axis=1))


SIZING_VELOCITY_MODES = ("paper", "tight")


def size_velocity(P_Auu, tau_g, V_req, W=None, mode: str = "paper"):
    """Capacity each actuator needs for a velocity capacity V_req (spec 7, eq. 56-57).

    "paper": |tau_g| + V_req^2 max(|lam_min|, |lam_max|) (the source's rule, an upper bound);
    "tight": max(|tau_g + V_req^2 max(lam_max, 0)|, |tau_g + V_req^2 min(lam_min, 0)|), the exact
    inverse of :func:`velocity_capacity`.
    """
    if mode not in SIZING_VELOCITY_MODES:
        raise ValueError(f"mode must be one of {SIZING_VELOCITY_MODES}, got {mode!r}")
    lo, hi, _, _ = _velocity_eigs(P_Auu, W)
    tau_g = _vec("tau_g", tau_g, lo.shape[0], "P_Auu")
    v2 = _scalar("V_req", V_req) ** 2
    if mode == "paper":
        return jnp.abs(tau_g) + v2 * jnp.maximum(jnp.abs(lo), jnp.abs(hi))
    return jnp.maximum(
        jnp.abs(tau_g + v2 * jnp.maximum(hi, 0.0)), jnp.abs(tau_g + v2 * jnp.minimum(lo, 0.0))
    )
