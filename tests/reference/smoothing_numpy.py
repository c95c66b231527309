"""Independent dense NumPy/SciPy oracle of the natural smoothing spline (gait_chain spec 4.1).

Minimises sum_k w_k (y_k - s(t_k))^2 + p int (s^(m))^2 over the splines of degree 2m - 1 with the
knots [t_1 x 2m, t_2..t_{n-1}, t_n x 2m]. Basis values and derivatives come from
``scipy.interpolate.BSpline`` (not from jaxkin's recurrence); the penalty integral is computed
by an (m + 2)-point Gauss-Legendre rule per interval (more points than needed: exact), and the
normal equations are solved densely with ``numpy.linalg.solve``.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import BSpline


def natural_smoothing_spline(t, y, p, m=3, w=None):
    """Return a scipy BSpline (of the data's shape) of the natural smoothing spline."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    n = len(t)
    k = 2 * m - 1
    knots = np.concatenate([np.repeat(t[0], k + 1), t[1:-1], np.repeat(t[-1], k + 1)])
    nb = len(knots) - k - 1
    w = np.ones(n) if w is None else np.asarray(w, float)
    eye = np.eye(nb)
    basis = [BSpline(knots, eye[j], k) for j in range(nb)]
    B = np.stack([b(t) for b in basis], axis=1)
    xg, wg = np.polynomial.legendre.leggauss(m + 2)
    xs, ws = [], []
    for a, c in zip(t[:-1], t[1:]):
        xs.append(0.5 * (a + c) + 0.5 * (c - a) * xg)
        ws.append(0.5 * (c - a) * wg)
    xs, ws = np.concatenate(xs), np.concatenate(ws)
    D = np.stack([b.derivative(m)(xs) for b in basis], axis=1)
    Omega = D.T @ (ws[:, None] * D)
    A = B.T @ (w[:, None] * B) + p * Omega
    c = np.linalg.solve(A, B.T @ (w[:, None] * y if y.ndim == 2 else w * y))
    return BSpline(knots, c, k)
