"""Independent NumPy/SciPy oracle for the spherical 3-DOF module (spec sections 2-4).

Written from the spec, not from the library: the DH chain by explicit matrix products, the
input angle theta1 by the paper's half-angle form (paper eq. 8), and all forward-position
solutions by the 1-D loop scan of spec section 4.4 (c) (bracketing + Brent on both branches,
junctions located on the radicand).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

GAMMA = (0.0, 2 * math.pi / 3, 4 * math.pi / 3)


def rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], float)


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], float)


def chain(alphas, m, theta):
    """Plate pose from dyad m's DH chain (spec 2.3, paper eq. 2)."""
    a0, a1, a2, a3 = alphas
    g = GAMMA[m]
    return (
        rz(g)
        @ rx(math.pi - a0)
        @ rz(theta[0] + math.pi)
        @ rx(a1)
        @ rz(theta[1])
        @ rx(a2)
        @ rz(theta[2])
        @ rx(a3)
        @ rz(math.pi - g)
    )


def v_local(alphas, m):
    a3 = alphas[3]
    g = GAMMA[m]
    return np.array([math.sin(a3) * math.sin(g), -math.sin(a3) * math.cos(g), math.cos(a3)])


def s1_axis(alphas, m):
    return (rz(GAMMA[m]) @ rx(math.pi - alphas[0]))[:, 2]


def s2_axis(alphas, m, th1):
    return (rz(GAMMA[m]) @ rx(math.pi - alphas[0]) @ rz(th1 + math.pi) @ rx(alphas[1]))[:, 2]


def theta1_half_angle(alphas, R, m, sigma):
    """theta1 of dyad m by paper eq. 8 (half-angle); sigma = +1 is the root with D > 0."""
    a0, a1, a2, _ = alphas
    Rb = rz(GAMMA[m]) @ rx(math.pi - a0)
    z3 = Rb.T @ R @ v_local(alphas, m)
    P, Q, W = math.sin(a1) * z3[0], -math.sin(a1) * z3[1], math.cos(a2) - math.cos(a1) * z3[2]
    A, B, C = W - Q, P, W + Q
    disc = B * B - A * C
    if disc < 0:
        return None
    roots = [2 * math.atan((-B + sgn * math.sqrt(disc)) / A) for sgn in (1, -1)]
    for th in roots:
        s1 = s1_axis(alphas, m)
        s2 = s2_axis(alphas, m, th)
        s3 = R @ v_local(alphas, m)
        D = np.dot(np.cross(s1, s2), s3)
        if np.sign(D) == sigma:
            return th
    return None


def plate_from_two(alphas, g1, g2):
    v1, v2 = v_local(alphas, 0), v_local(alphas, 1)
    Gm = np.column_stack([g1, g2, np.cross(g1, g2)])
    Vm = np.column_stack([v1, v2, np.cross(v1, v2)])
    R = Gm @ np.linalg.inv(Vm)
    U, _, Wt = np.linalg.svd(R)
    return U @ Wt


def loop_scan_fk(alphas, theta_in, n=1440):
    """All real plate poses for inputs theta1^(1..3) by the 1-D loop scan (spec 4.4 c).

    phi = theta2^(1) parametrises s3^(1); s3^(2) lies on two circles (two branches zeta = +-);
    r(phi) = s2^(3) . (R v3) - cos a2. Returns a list of rotation matrices.
    """
    a0, a1, a2, a3 = alphas
    ca2 = math.cos(a2)
    k3 = math.cos(a3) ** 2 - 0.5 * math.sin(a3) ** 2
    s2 = [s2_axis(alphas, m, theta_in[m]) for m in range(3)]
    p = rz(GAMMA[0]) @ rx(math.pi - a0) @ rz(theta_in[0] + math.pi)

    def s31(phi):
        # s3^(1) = ^G R_1 Rx(a1) Rz(phi) Rx(a2) e_z  (paper eq. 12)
        return (p @ rx(a1) @ rz(phi) @ rx(a2))[:, 2]

    def parts(phi):
        u = s31(phi)
        w = s2[1]
        cw = np.cross(w, u)
        c2 = np.dot(cw, cw)
        k = np.dot(w, u)
        # x = xi w + eta u + zeta (w x u): x.w = ca2, x.u = k3
        M = np.array([[1.0, k], [k, 1.0]])
        xi, eta = np.linalg.solve(M, [ca2, k3])
        base = xi * w + eta * u
        rad = (1.0 - np.dot(base, base)) / c2
        return u, base, cw, rad

    def resid(phi, branch):
        u, base, cw, rad = parts(phi)
        zeta = branch * math.sqrt(max(rad, 0.0))
        x = base + zeta * cw
        R = plate_from_two(alphas, u, x)
        return np.dot(s2[2], R @ v_local(alphas, 2)) - ca2, R

    phis = np.linspace(-math.pi, math.pi, n + 1)
    rads = np.array([parts(ph)[3] for ph in phis])
    # junctions: sign changes of the radicand, refined by Brent
    intervals = []  # (lo, hi) with rad >= 0 inside
    pos = rads >= 0
    if pos.all():
        intervals = [(-math.pi, math.pi, True)]  # two separate periodic branches
    elif pos.any():
        cross = []
        for i in range(n):
            if pos[i] != pos[i + 1]:
                cross.append(brentq(lambda x: parts(x)[3], phis[i], phis[i + 1], xtol=1e-15))
        # intervals of positivity between crossings (wrap around +-pi)
        start = None
        # rotate so that we start at a crossing into positivity
        cross = sorted(cross)
        for j, c in enumerate(cross):
            nxt = cross[(j + 1) % len(cross)]
            mid = c + ((nxt - c) % (2 * math.pi)) / 2
            mid = (mid + math.pi) % (2 * math.pi) - math.pi
            if parts(mid)[3] > 0:
                hi = nxt if nxt > c else nxt + 2 * math.pi
                intervals.append((c, hi, False))
        del start
    sols = []
    for lo, hi, _periodic in intervals:
        m = max(int((hi - lo) / (2 * math.pi) * n), 16)
        xs = np.linspace(lo, hi, m + 1)
        for br in (1.0, -1.0):
            rs = [resid(x, br)[0] for x in xs]
            for i in range(m):
                if rs[i] == 0.0:
                    sols.append(resid(xs[i], br)[1])
                elif rs[i] * rs[i + 1] < 0:
                    root = brentq(lambda x, b=br: resid(x, b)[0], xs[i], xs[i + 1], xtol=1e-15)
                    sols.append(resid(root, br)[1])
    # deduplicate (junction endpoints are shared by both branches)
    out = []
    for R in sols:
        if all(np.linalg.norm(R - S) > 1e-6 for S in out):
            out.append(R)
    return out
