"""Four-bar and five-bar linkages shared by test_closure.py and test_kic.py.

Planar, in the (x, y) plane of the residuals; the tree models are built in the x-z plane
(y -> z, joint axis (0, -1, 0), so positive angles turn +x towards +z).
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxkin.closure import ClosedChain


def e(a):
    return jnp.stack([jnp.cos(a), jnp.sin(a)])


# ----------------------------------------------------------------------------- four-bar
# params = (a crank, b coupler, c rocker, d ground) m; q = (theta crank,), x = (psi coupler
# angle relative to the crank, theta3 rocker absolute angle); ground pivots O=(0,0), C=(d,0).
FOURBAR_PARAMS = jnp.array([0.3, 0.9, 0.7, 1.0])


def fourbar_residual(q, x, p):
    a, b, c, d = p[0], p[1], p[2], p[3]
    th = q[0]
    return a * e(th) + b * e(th + x[0]) - jnp.stack([d, 0.0 * d]) - c * e(x[1])


def fourbar_closed(q, p):
    """Closed form, 'upper' assembly: coupler-rocker joint D above the line B-C."""
    a, b, c, d = p[0], p[1], p[2], p[3]
    B = a * e(q[0])
    C = jnp.stack([d, 0.0 * d])
    w = C - B
    s = jnp.sqrt(jnp.sum(w**2))
    gam = jnp.arctan2(w[1], w[0])
    alpha = jnp.arccos((b**2 + s**2 - c**2) / (2 * b * s))
    phi_b = gam + alpha  # absolute coupler angle
    D = B + b * e(phi_b)
    th3 = jnp.arctan2(D[1] - C[1], D[0] - C[0])
    return jnp.stack([phi_b - q[0], th3])


FOURBAR = ClosedChain(fourbar_residual, n_q=1, n_x=2, n_steps=12)
FOURBAR_CF = ClosedChain(fourbar_residual, n_q=1, n_x=2, closed_form=fourbar_closed)


# ----------------------------------------------------------------------------- five-bar
# params = (l1, l2 cranks, l3, l4 distal links, d ground) m; q = (theta1, theta2) cranks at
# A1=(0,0), A2=(d,0); x = (phi3, phi4) absolute angles of the distal links meeting at P.
FIVEBAR_PARAMS = jnp.array([0.5, 0.5, 0.8, 0.8, 0.6])


def fivebar_residual(q, x, p):
    l1, l2, l3, l4, d = p[0], p[1], p[2], p[3], p[4]
    B1 = l1 * e(q[0])
    B2 = jnp.stack([d, 0.0 * d]) + l2 * e(q[1])
    return B1 + l3 * e(x[0]) - B2 - l4 * e(x[1])


def fivebar_closed(q, p):
    """Closed form, 'upper' assembly (P above the line B1-B2)."""
    l1, l2, l3, l4, d = p[0], p[1], p[2], p[3], p[4]
    B1 = l1 * e(q[0])
    B2 = jnp.stack([d, 0.0 * d]) + l2 * e(q[1])
    w = B2 - B1
    s = jnp.sqrt(jnp.sum(w**2))
    gam = jnp.arctan2(w[1], w[0])
    alpha = jnp.arccos((l3**2 + s**2 - l4**2) / (2 * l3 * s))
    phi3 = gam + alpha
    P = B1 + l3 * e(phi3)
    phi4 = jnp.arctan2(P[1] - B2[1], P[0] - B2[0])
    return jnp.stack([phi3, phi4])


FIVEBAR = ClosedChain(fivebar_residual, n_q=2, n_x=2, n_steps=12)
FIVEBAR_CF = ClosedChain(fivebar_residual, n_q=2, n_x=2, closed_form=fivebar_closed)
