"""Kinematic influence coefficients (KIC) and the transfer of inertia and power arrays.

Notation (Freeman and Tesar 1988): for coordinates x depending on y, ``G = [G_y^x] = dx/dy``
(rows: x, columns: y) and ``H = [H_yy^x]`` with ``H[i, j, k] = d2 x_i / dy_j dy_k`` (symmetric in
j, k), so that

    xd = G yd,        xdd = G ydd + yd^T H yd,      (yd^T H yd)_i = sum_jk H_ijk yd_j yd_k.

The subscript is the independent set, the superscript the dependent set. A 3-index array
X (n, m, m) has planes X[i]. Generalized dot product ``gdot(A, B)_ijk = sum_n A_in B_njk`` (A acts
on the first index); plane-wise congruence ``congruence(C, B)_ijk = sum_pq C_pj B_ipq C_qk``.

Dynamics in influence-coefficient form: ``T = I ydd + yd^T P yd + tau_g`` with the effective
inertia I (m, m) and power array P (m, m, m). A change of coordinates y = y(z) with
(G = G_z^y, H = H_zz^y) transfers them by virtual work (:func:`transfer`):

    I_zz = G^T I G,       P_zzz = congruence(G, gdot(G^T, P)) + gdot(G^T I, H),   tau_z = G^T tau.

This module also provides the KICs of a closed chain's dependent coordinates by implicit
differentiation of its closure residual (:func:`implicit`, :func:`closure_kic`), the inverse set
(:func:`inverse`), the chain rule (:func:`chain_rule`), the open-tree arrays of a ``jaxkin.Model``
from the single RNEA (:func:`tree_arrays`) and operational-space arrays (:func:`operational_space`).

References:
    R. A. Freeman, D. Tesar, Dynamic modeling of serial and parallel mechanisms/robotic systems,
    Part I-II, ASME Trends and Developments in Mechanisms, Machines and Robotics (1988).
    M. Thomas, H. C. Yuan-Chou, D. Tesar, Optimal actuator sizing for robotic manipulators based
    on local dynamic criteria, ASME J. Mech. Transm. Autom. Des. 107 (1985).
    S. H. Lee, B.-J. Yi, Y. K. Kwak, Performance analysis and optimal actuator sizing for
    anthropomorphic robot modules with redundant actuation (1995), eq. 1-10.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxkin import closure as _closure
from jaxkin.dynamics import rnea
from jaxkin.model import Model, check_q
from jaxkin.numerics import inv_small, real_array, solve_small

__all__ = [
    "gdot",
    "congruence",
    "quadratic",
    "chain_rule",
    "inverse",
    "transfer",
    "autodiff",
    "implicit",
    "closure_kic",
    "ClosureKIC",
    "tree_arrays",
    "embed",
    "operational_space",
    "power_from_rnea",
]


def _as2(name, G):
    G = real_array(G, name)
    if G.ndim != 2:
        raise ValueError(
            f"{name} must be a 2-D array (rows: dependent, columns: independent), got {G.shape}"
        )
    return G


def _as3(name, H, n=None, m=None, ref=""):
    """H (n, m, m) as a real array; ``ref`` names the argument the sizes come from."""
    H = real_array(H, name)
    to = f" to match {ref}" if ref else ""
    if H.ndim != 3 or H.shape[1] != H.shape[2]:
        raise ValueError(f"{name} must have shape (n, m, m), got {H.shape}")
    if n is not None and H.shape[0] != n:
        raise ValueError(f"{name} must have {n} planes{to}, got shape {H.shape}")
    if m is not None and H.shape[1] != m:
        raise ValueError(f"{name} planes must be ({m}, {m}){to}, got shape {H.shape}")
    return H


def _callable(name, f):
    if not callable(f):
        raise ValueError(f"{name} must be a callable, got {type(f).__name__}")


def gdot(A, B):
    """Generalized dot product (A o B)_ijk = sum_n A_in B_njk.

    Args:
        A: (P, Q).
        B: (Q, R, S).
    Returns:
        (P, R, S).
    """
    A = _as2("A", A)
    B = real_array(B, "B")
    if B.ndim != 3 or B.shape[0] != A.shape[1]:
        raise ValueError(
            f"B must have shape ({A.shape[1]}, R, S) to match A {A.shape}, got {B.shape}"
        )
    return jnp.einsum("in,njk->ijk", A, B)


def congruence(C, B):
    """Plane-wise congruence (C^T B C)_ijk = sum_pq C_pj B_ipq C_qk.

    Args:
        C: (Q, R).
        B: (P, Q, Q).
    Returns:
        (P, R, R).
    """
    C = _as2("C", C)
    B = _as3("B", B, m=C.shape[0], ref=f"C {C.shape}")
    return jnp.einsum("pj,ipq,qk->ijk", C, B, C)


def quadratic(H, yd):
    """(yd^T H yd)_i = sum_jk H_ijk yd_j yd_k for H (n, m, m) and yd (m,)."""
    H = _as3("H", H)
    yd = real_array(yd, "yd", (H.shape[1],))
    return jnp.einsum("ijk,j,k->i", H, yd, yd)


def chain_rule(G_yz, H_yz, G_xy, H_xy):
    """KICs of z(y(x)): G_x^z = G_y^z G_x^y, H_xx^z = G_y^z o H_xx^y + G_x^y^T H_yy^z G_x^y.

    Args:
        G_yz: (nz, ny) = dz/dy;  H_yz: (nz, ny, ny).
        G_xy: (ny, nx) = dy/dx;  H_xy: (ny, nx, nx).
    Returns:
        (G_xz (nz, nx), H_xz (nz, nx, nx)).
    """
    G_yz, G_xy = _as2("G_yz", G_yz), _as2("G_xy", G_xy)
    if G_yz.shape[1] != G_xy.shape[0]:
        raise ValueError(f"G_yz {G_yz.shape} and G_xy {G_xy.shape} do not chain")
    H_yz = _as3("H_yz", H_yz, G_yz.shape[0], G_yz.shape[1], f"G_yz {G_yz.shape}")
    H_xy = _as3("H_xy", H_xy, G_xy.shape[0], G_xy.shape[1], f"G_xy {G_xy.shape}")
    return G_yz @ G_xy, gdot(G_yz, H_xy) + congruence(G_xy, H_yz)


def inverse(G, H):
    """The inverse set: for x = x(y) square and regular, y as a function of x.

    G_x^y = G^-1 and H_xx^y = -G_x^y o (G_x^y^T H G_x^y) (Freeman-Tesar; Lee-Yi-Kwak eq. 10).
    At a singular G the result is not finite: guard the call where that can happen.

    Args:
        G: (n, n) = dx/dy.
        H: (n, n, n) = d2x/dy2.
    Returns:
        (G_inv (n, n), H_inv (n, n, n)).
    """
    G = _as2("G", G)
    if G.shape[0] != G.shape[1]:
        raise ValueError(f"G must be square to be inverted, got {G.shape}")
    H = _as3("H", H, G.shape[0], G.shape[1], f"G {G.shape}")
    Gi = inv_small(G)
    return Gi, -gdot(Gi, congruence(Gi, H))


def transfer(G, H, I, P):
    """Transfer effective inertia and power arrays to new independent coordinates.

    With y = y(z), G = G_z^y (n, m), H = H_zz^y (n, m, m) and y-space arrays I (n, n), P (n, n, n):

        I_zz  = G^T I G
        P_zzz = G^T (G^T o P) G + (G^T I) o H

    (Freeman-Tesar; Lee-Yi-Kwak eq. 6 and 9.) Generalized forces transfer as tau_z = G^T tau_y.

    Returns:
        (I_zz (m, m), P_zzz (m, m, m)).
    """
    G = _as2("G", G)
    n, m = G.shape
    H = _as3("H", H, n, m, f"G {G.shape}")
    I = _as2("I", I)
    if I.shape != (n, n):
        raise ValueError(f"I must have shape ({n}, {n}) to match G {G.shape}, got {I.shape}")
    P = _as3("P", P, n, n, f"G {G.shape}")
    Iz = G.T @ I @ G
    Pz = congruence(G, gdot(G.T, P)) + gdot(G.T @ I, H)
    return Iz, Pz


def autodiff(f, y, *args):
    """KICs of x = f(y, *args) by automatic differentiation: (x, G = jacfwd, H = hessian)."""
    _callable("f", f)
    y = real_array(y, "y")
    if y.ndim != 1 or y.shape[0] == 0:
        raise ValueError(f"y must be a 1-D coordinate vector, got shape {y.shape}")
    x = f(y, *args)
    G = jax.jacfwd(f)(y, *args)
    H = jax.jacfwd(jax.jacfwd(f))(y, *args)
    return x, G, H


def implicit(residual, q, x, params=None):
    """KICs of the dependent coordinates x(q) defined by residual(q, x, params) = 0.

    Implicit-function theorem: G = -Phi_x^-1 Phi_q and, differentiating once more,

        sum_m (Phi_x)_cm H_mjk = -[ (Phi_qq)_cjk + sum_m (Phi_qx)_cjm G_mk + sum_m G_mj (Phi_xq)_cmk
                                    + sum_mn G_mj (Phi_xx)_cmn G_nk ]

    with every partial derivative of Phi by forward-mode autodiff (Lee-Yi-Kwak spec 3.4).

    Args:
        residual: ``residual(q, x, params) -> (n_x,)``.
        q: (n_q,) independent coordinates; x: (n_x,) a solution of the closure at q.
        params: pytree passed through.
    Returns:
        (G (n_x, n_q), H (n_x, n_q, n_q)). Not finite where Phi_x is singular.
    """
    _callable("residual", residual)
    q, x = real_array(q, "q"), real_array(x, "x")
    if q.ndim != 1 or q.shape[0] == 0:
        raise ValueError(f"q must have shape (n_q,), n_q >= 1, got {q.shape}")
    if x.ndim != 1 or x.shape[0] == 0:
        raise ValueError(f"x must have shape (n_x,), n_x >= 1, got {x.shape}")
    _closure._check_params(params)
    _closure._residual_shape(  # trace time, no evaluation
        residual, q, x, params, x.shape[0], what="one equation per dependent coordinate"
    )
    f = lambda qq, xx: residual(qq, xx, params)
    Phi_q = jax.jacfwd(f, 0)(q, x)
    Phi_x = jax.jacfwd(f, 1)(q, x)
    Phi_qq = jax.jacfwd(jax.jacfwd(f, 0), 0)(q, x)  # (c, j, k)
    Phi_qx = jax.jacfwd(jax.jacfwd(f, 0), 1)(q, x)  # (c, j, m)
    Phi_xx = jax.jacfwd(jax.jacfwd(f, 1), 1)(q, x)  # (c, m, n)
    G = -solve_small(Phi_x, Phi_q)
    rhs = (
        Phi_qq
        + jnp.einsum("cjm,mk->cjk", Phi_qx, G)
        + jnp.einsum("mj,ckm->cjk", G, Phi_qx)  # (Phi_xq)_cmk = (Phi_qx)_ckm
        + jnp.einsum("mj,cmn,nk->cjk", G, Phi_xx, G)
    )
    nq = q.shape[0]
    H = -solve_small(Phi_x, rhs.reshape(rhs.shape[0], nq * nq)).reshape(-1, nq, nq)
    return G, H


class ClosureKIC(NamedTuple):
    """Dependent coordinates of a closed chain with their KICs (see :func:`closure_kic`)."""

    x: jax.Array  # (n_x,) dependent coordinates
    G: jax.Array  # (n_x, n_q) = dx/dq
    H: jax.Array  # (n_x, n_q, n_q) = d2x/dq2
    G_tree: jax.Array  # (n, n_q) = dphi/dq for the whole tree vector
    H_tree: jax.Array  # (n, n_q, n_q)
    converged: jax.Array  # bool
    residual: jax.Array  # residual 2-norm


def closure_kic(chain, q, params=None, guess=None) -> ClosureKIC:
    """Solve a closed chain and return the first- and second-order KICs of its coordinates.

    The KICs come from :func:`implicit` at the solution (no differentiation through the solver);
    where the chain has a closed form they are the same to round-off. Where the solve did not
    converge or Phi_x is singular the KICs are replaced by zeros (check ``converged``).

    Args:
        chain: :class:`jaxkin.closure.ClosedChain`.
        q: (n_q,); params: pytree; guess: (n_x,) Newton start (branch).
    Returns:
        :class:`ClosureKIC`.
    """
    sol = _closure.solve(chain, q, params, guess)
    q = jnp.asarray(q, sol.x.dtype)
    G, H = implicit(chain.residual, q, sol.x, params)
    ok = sol.converged & jnp.all(jnp.isfinite(G)) & jnp.all(jnp.isfinite(H))
    G = jnp.where(ok, G, 0.0)
    H = jnp.where(ok, H, 0.0)
    nq = chain.n_q
    ind = chain.independent if chain.independent is not None else tuple(range(nq))
    Gt = jnp.zeros((chain.n, nq), G.dtype).at[jnp.asarray(ind)].set(jnp.eye(nq, dtype=G.dtype))
    Gt = Gt.at[jnp.asarray(chain.dependent)].set(G)
    Ht = jnp.zeros((chain.n, nq, nq), G.dtype).at[jnp.asarray(chain.dependent)].set(H)
    return ClosureKIC(sol.x, G, H, Gt, Ht, ok, sol.residual)


def power_from_rnea(model: Model, phi):
    """Power array P (n, n, n) of an open tree: P_i = 1/2 d2/dphid2 rnea_i(phi, phid, 0), g off.

    By autodiff (a Hessian in phid; exact because the velocity-dependent part of the inverse
    dynamics is quadratic in phid). Symmetric (Christoffel) form, P[i, j, k] = P[i, k, j].
    :func:`tree_arrays` gets the same array more cheaply by polarization.
    """
    phi = check_q(model, phi, "phi")
    m0 = model.replace(gravity=jnp.zeros_like(model.gravity))
    z = jnp.zeros_like(phi)
    bias = lambda v: rnea(m0, phi, v, z)
    return 0.5 * jax.jacfwd(jax.jacfwd(bias))(z)


def tree_arrays(model: Model, phi):
    """Open-tree arrays from the single RNEA: (I_phiphi, P_phiphiphi, tau_g_phi).

    One ``vmap``-ed RNEA over a batch of unit motions (exact for an inverse dynamics that is
    linear in phidd and quadratic in phid):

        tau_g = rnea(phi, 0, 0),  and with gravity off  I[:, j] = rnea(phi, 0, e_j),
        P[:, j, j] = rnea(phi, e_j, 0),
        P[:, j, k] = (rnea(phi, e_j + e_k, 0) - rnea(phi, e_j, 0) - rnea(phi, e_k, 0)) / 2,

    so that rnea(phi, phid, phidd) = I phidd + phid^T P phid + tau_g, with P in the symmetric
    (Christoffel) form. I equals ``mass_matrix`` and P equals :func:`power_from_rnea` (tests).
    """
    phi = check_q(model, phi, "phi")
    n = phi.shape[0]
    eye = jnp.eye(n, dtype=phi.dtype)
    zn = jnp.zeros((1, n), phi.dtype)
    pairs = [(j, k) for j in range(n) for k in range(j + 1, n)]
    vel = [zn, zn * jnp.ones((n, 1), phi.dtype), eye]
    if pairs:
        vel.append(jnp.stack([eye[j] + eye[k] for j, k in pairs]))
    vel = jnp.concatenate(vel)
    acc = jnp.concatenate([zn, eye, jnp.zeros((vel.shape[0] - n - 1, n), phi.dtype)])
    # gravity only in the first row, so that no gravity term is subtracted (float32 round-off)
    grav = jnp.zeros((vel.shape[0], 3), model.gravity.dtype).at[0].set(model.gravity)
    out = jax.vmap(lambda v, a, g: rnea(model.replace(gravity=g), phi, v, a))(vel, acc, grav)
    tg = out[0]
    I = out[1 : n + 1].T
    d = out[n + 1 : 2 * n + 1]  # (j, i): P[i, j, j]
    P = jnp.zeros((n, n, n), phi.dtype)
    P = P.at[:, jnp.arange(n), jnp.arange(n)].set(d.T)
    if pairs:
        jj = jnp.array([j for j, _ in pairs])
        kk = jnp.array([k for _, k in pairs])
        off = 0.5 * (out[2 * n + 1 :] - d[jj] - d[kk])  # (pair, i)
        P = P.at[:, jj, kk].set(off.T).at[:, kk, jj].set(off.T)
    return 0.5 * (I + I.T), P, tg


def embed(I, P, tau_g, G, H):
    """Constraint embedding by virtual work (Lee-Yi-Kwak eq. 6): arrays in the independent set.

    Args:
        I (n, n), P (n, n, n), tau_g (n,): open-tree arrays in the tree coordinates phi.
        G (n, m) = G_q^phi, H (n, m, m) = H_qq^phi of the closed chain.
    Returns:
        (I_qq (m, m), P_qqq (m, m, m), tau_g_q (m,)), so that the closed chain's generalized
        forces along q are tau_q = I_qq qdd + qd^T P_qqq qd + tau_g_q.
    """
    Iq, Pq = transfer(G, H, I, P)
    G = _as2("G", G)
    tau_g = real_array(tau_g, "tau_g", (G.shape[0],))
    return Iq, Pq, G.T @ tau_g


def operational_space(I_qq, P_qqq, tau_g_q, J, H_u):
    """Operational-space (hand) arrays for a square, regular task Jacobian (eq. 7-9).

    With u = u(q), J = G_q^u, H_u = H_qq^u: G_u^q, H_uu^q by :func:`inverse`, then
    I_uu = G_u^q^T I_qq G_u^q, P_uuu by :func:`transfer`, T_u^g = G_u^q^T tau_g_q.

    Returns:
        (I_uu, P_uuu, T_u_g, G_u^q, H_uu^q).
    """
    # the arguments checked under their own names (inverse and transfer name G, H, I, P)
    J = _as2("J", J)
    m = J.shape[1]
    if J.shape[0] != m:
        raise ValueError(f"J must be square (a regular task Jacobian), got {J.shape}")
    H_u = _as3("H_u", H_u, m, m, f"J {J.shape}")
    I_qq = _as2("I_qq", I_qq)
    if I_qq.shape != (m, m):
        raise ValueError(f"I_qq must have shape ({m}, {m}) to match J {J.shape}, got {I_qq.shape}")
    P_qqq = _as3("P_qqq", P_qqq, m, m, f"J {J.shape}")
    tau_g_q = real_array(tau_g_q, "tau_g_q", (m,))
    Gi, Hi = inverse(J, H_u)
    Iu, Pu = transfer(Gi, Hi, I_qq, P_qqq)
    return Iu, Pu, Gi.T @ tau_g_q, Gi, Hi
