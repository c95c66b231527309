"""Independent NumPy oracle for the pantograph haptic device IK (spec pantograph_haptic.md).

Written differently from the library on purpose: the handle-joint angle alpha is found by a
scalar root search (scipy brentq) of the plane condition n_i . Q_i(alpha) = R_Q along the bar
sweep, the branch picked by the intrinsic test n_i . (h_i x d_i) < 0 of spec 3.2, and the
pantograph elbows by intersecting two circles in the plane; the motor angles are read off the
elbow positions.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _circle_intersections(c0, r0, c1, r1):
    """Both intersection points of two circles in R^2 (ValueError if none)."""
    dvec = c1 - c0
    dist = np.linalg.norm(dvec)
    a = (r0**2 - r1**2 + dist**2) / (2 * dist)
    hh = r0**2 - a**2
    if hh < 0:
        raise ValueError("circles do not meet")
    mid = c0 + a * dvec / dist
    perp = np.array([-dvec[1], dvec[0]]) / dist
    return mid + np.sqrt(hh) * perp, mid - np.sqrt(hh) * perp


def ik(L1, L2, L3, R0, R1, SL1, p, R, delta=(0.0, 2 * np.pi / 3, 4 * np.pi / 3), eps=None):
    """Motor angles (6,) rad and alpha (3,) rad of the working branch."""
    eps = delta if eps is None else eps
    RQ = R0 - SL1
    theta, alpha = [], []
    for dl, ep in zip(delta, eps):
        n = np.array([np.cos(dl), np.sin(dl), 0.0])
        y = np.array([-np.sin(dl), np.cos(dl), 0.0])
        E = p + R1 * R @ _rz(ep) @ np.array([1.0, 0.0, 0.0])
        h = R @ _rz(ep) @ np.array([0.0, 1.0, 0.0])

        def Q(a, E=E, ep=ep):
            return E + L3 * (R @ _rz(ep) @ _ry(a) @ np.array([0.0, 0.0, -1.0]))

        def g(a, n=n, Q=Q):
            return n @ Q(a) - RQ

        # roots of g on a fine grid of the full turn, then brentq
        grid = np.linspace(-np.pi, np.pi, 3601)
        vals = np.array([g(a) for a in grid])
        roots = [
            brentq(g, grid[k], grid[k + 1], xtol=1e-15)
            for k in range(len(grid) - 1)
            if vals[k] * vals[k + 1] < 0
        ]
        work = [a for a in roots if n @ np.cross(h, (Q(a) - E) / L3) < 0]
        if len(work) != 1:
            raise ValueError(f"expected one working root, got {work}")
        a = work[0]
        alpha.append(a)
        q = Q(a)
        uv = np.array([y @ q, q[2]])  # in-plane coordinates about M' = R_Q n
        e1, e2 = _circle_intersections(np.zeros(2), L1, uv, L2)
        angs = sorted(np.arctan2(e[1], e[0]) for e in (e1, e2))
        # theta_1 is the elbow clockwise of the line M'Q (theta_m - theta_p)
        th_m = np.arctan2(uv[1], uv[0])
        d1 = [np.arctan2(np.sin(t - th_m), np.cos(t - th_m)) for t in angs]
        t1 = angs[int(np.argmin(d1))]
        t2 = angs[int(np.argmax(d1))]
        theta += [
            th_m + np.arctan2(np.sin(t1 - th_m), np.cos(t1 - th_m)),
            th_m + np.arctan2(np.sin(t2 - th_m), np.cos(t2 - th_m)),
        ]
    return np.array(theta), np.array(alpha)
