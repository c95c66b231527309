"""Independent NumPy oracle: Craig's iterative Newton-Euler of gait_chain spec section 6.

Written from the spec's equations (frame-local 3-vector form, outward then inward pass), not
from jaxkin's spatial RNEA, so agreement checks both the chain construction and the recursion.
A serial chain only: joint i moves body i relative to body i-1.
"""

from __future__ import annotations

import numpy as np


def rot(axis, q):
    """Rot(a, q) by Rodrigues' formula."""
    a = np.asarray(axis, float)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(q) * K + (1 - np.cos(q)) * K @ K


def craig_rnea(
    kinds, axes, offsets, masses, coms, inertias, q, qd, qdd, g=9.81, F_ext=None, N_ext=None
):
    """tau of a serial chain by spec 6.2-6.4.

    Args:
        kinds: sequence of "R"/"P"; axes: (n, 3) a_i; offsets: (n, 3) p_i in {i-1};
        masses (n,), coms (n, 3) in {i}, inertias (n, 3, 3) about the COM in {i};
        q, qd, qdd: (n,); F_ext, N_ext: (3,) external force and moment on the last body, about
            its origin, in its frame (spec 7.2).
    Returns:
        tau (n,).
    """
    n = len(kinds)
    axes = np.asarray(axes, float)
    R, P = [], []
    for i in range(n):
        if kinds[i] == "R":
            R.append(rot(axes[i], q[i]))
            P.append(np.asarray(offsets[i], float))
        else:
            R.append(np.eye(3))
            P.append(np.asarray(offsets[i], float) + q[i] * axes[i])
    w = np.zeros(3)
    wd = np.zeros(3)
    vd = np.array([0.0, 0.0, g])  # spec 6.2
    F, N = [], []
    for i in range(n):
        Rt = R[i].T
        a = axes[i]
        vd_new = Rt @ (np.cross(wd, P[i]) + np.cross(w, np.cross(w, P[i])) + vd)
        if kinds[i] == "R":
            w_new = Rt @ w + qd[i] * a
            wd_new = Rt @ wd + np.cross(Rt @ w, qd[i] * a) + qdd[i] * a
        else:
            w_new = Rt @ w
            wd_new = Rt @ wd
            vd_new = vd_new + 2 * np.cross(w_new, qd[i] * a) + qdd[i] * a
        w, wd, vd = w_new, wd_new, vd_new
        c = np.asarray(coms[i], float)
        Ic = np.asarray(inertias[i], float)
        vdc = np.cross(wd, c) + np.cross(w, np.cross(w, c)) + vd
        F.append(masses[i] * vdc)
        N.append(Ic @ wd + np.cross(w, Ic @ w))
    f = -np.zeros(3) if F_ext is None else -np.asarray(F_ext, float)  # f_16 = -F_ext
    nn = np.zeros(3) if N_ext is None else -np.asarray(N_ext, float)  # n_16 = -N_ext
    R_next, P_next = np.eye(3), np.zeros(3)
    tau = np.zeros(n)
    for i in reversed(range(n)):
        c = np.asarray(coms[i], float)
        f_new = R_next @ f + F[i]
        n_new = N[i] + R_next @ nn + np.cross(c, F[i]) + np.cross(P_next, R_next @ f)
        f, nn = f_new, n_new
        tau[i] = axes[i] @ (nn if kinds[i] == "R" else f)
        R_next, P_next = R[i], P[i]
    return tau


def chain_fk(kinds, axes, offsets, q):
    """World orientation and origin of every frame (spec 2, forward kinematics)."""
    Rg, o = np.eye(3), np.zeros(3)
    Rs, os_ = [], []
    for i in range(len(kinds)):
        Pi = np.asarray(offsets[i], float) + (
            q[i] * np.asarray(axes[i], float) if kinds[i] == "P" else 0
        )
        o = o + Rg @ Pi
        Rg = Rg @ (rot(axes[i], q[i]) if kinds[i] == "R" else np.eye(3))
        Rs.append(Rg)
        os_.append(o)
    return np.array(Rs), np.array(os_)
