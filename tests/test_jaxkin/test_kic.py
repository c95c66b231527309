"""jaxkin.kic: influence coefficients, inverse set, chain rule, transfer of inertia/power arrays.

References: autodiff (jacfwd / hessian) of explicit maps and of the closed-form four-bar and
five-bar, central finite differences, the Lagrange equations by autodiff of explicit energies,
jk.rnea on random trees.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from closure_linkages import (
    FIVEBAR,
    FIVEBAR_PARAMS,
    FOURBAR,
    FOURBAR_CF,
    FOURBAR_PARAMS,
    fivebar_closed,
    fourbar_closed,
)
from helpers import TraceCounter

import jaxkin as jk
from jaxkin import kic
from jaxkin.testing import random_tree

# same quantity by two autodiff/algebra routes in float64
TOL_AD = 1e-10
# central differences h = 1e-5 (first) and h = 1e-4 (second order): see test_closure.py
TOL_FD1, H_FD1 = 1e-8, 1e-5
TOL_FD2, H_FD2 = 1e-6, 1e-4
# RNEA identities and Lagrange-by-autodiff on O(1..10) numbers: round-off of O(1e3) flops
TOL_DYN_REL = 1e-11
# float32 vs float64
TOL_F32 = 1e-4


def _polar(y):
    """x = (r cos a, r sin a) for y = (r, a)."""
    return jnp.stack([y[0] * jnp.cos(y[1]), y[0] * jnp.sin(y[1])])


def _polar_inv(x):
    return jnp.stack([jnp.sqrt(x[0] ** 2 + x[1] ** 2), jnp.arctan2(x[1], x[0])])


def _map3(z):
    """A smooth map R^2 -> R^3."""
    return jnp.stack([jnp.sin(z[0]) * z[1], z[0] ** 2 + jnp.cos(z[1]), jnp.exp(0.3 * z[0] * z[1])])


def test_gdot_congruence_quadratic(rng):
    A = rng.standard_normal((3, 4))
    B = rng.standard_normal((4, 2, 2))
    C = rng.standard_normal((4, 2))
    D = rng.standard_normal((3, 4, 4))
    ref1 = np.zeros((3, 2, 2))
    ref2 = np.zeros((3, 2, 2))
    for i in range(3):
        ref2[i] = C.T @ D[i] @ C
        for n in range(4):
            ref1[i] += A[i, n] * B[n]
    np.testing.assert_allclose(kic.gdot(A, B), ref1, atol=1e-12)
    np.testing.assert_allclose(kic.congruence(C, D), ref2, atol=1e-12)
    yd = rng.standard_normal(4)
    np.testing.assert_allclose(kic.quadratic(D, yd), [yd @ D[i] @ yd for i in range(3)], atol=1e-12)


def test_chain_rule_equals_autodiff_of_composition():
    x0 = jnp.array([0.4, -0.7])
    y, G_xy, H_xy = kic.autodiff(_polar, x0)
    _, G_yz, H_yz = kic.autodiff(_map3, y)
    G, H = kic.chain_rule(G_yz, H_yz, G_xy, H_xy)
    comp = lambda x: _map3(_polar(x))
    np.testing.assert_allclose(G, jax.jacfwd(comp)(x0), atol=TOL_AD)
    np.testing.assert_allclose(H, jax.hessian(comp)(x0), atol=TOL_AD)


def test_inverse_set_equals_autodiff_of_inverse_map():
    y0 = jnp.array([1.3, 0.6])
    x0, G, H = kic.autodiff(_polar, y0)
    Gi, Hi = kic.inverse(G, H)
    np.testing.assert_allclose(Gi, jax.jacfwd(_polar_inv)(x0), atol=TOL_AD)
    np.testing.assert_allclose(Hi, jax.hessian(_polar_inv)(x0), atol=TOL_AD)


@pytest.mark.parametrize(
    "chain,p,cf,q",
    [
        (FOURBAR, FOURBAR_PARAMS, fourbar_closed, np.array([0.7])),
        (FIVEBAR, FIVEBAR_PARAMS, fivebar_closed, np.array([1.9, 1.2])),
    ],
    ids=["fourbar", "fivebar"],
)
def test_implicit_kic_vs_autodiff_and_fd(chain, p, cf, q):
    """G, H of the implicit-function route = jacfwd / hessian of the closed form = finite differences."""

    @jax.jit
    def all_(q):
        x = cf(q, p)
        G, H = kic.implicit(chain.residual, q, x, p)
        return G, H, jax.jacfwd(cf)(q, p), jax.hessian(cf)(q, p)

    G, H, G_ad, H_ad = all_(jnp.asarray(q))
    np.testing.assert_allclose(G, G_ad, atol=TOL_AD)
    np.testing.assert_allclose(H, H_ad, atol=TOL_AD)
    f = jax.jit(lambda q: cf(q, p))
    n = q.shape[0]
    E = np.eye(n)
    G_fd = np.stack(
        [(f(q + H_FD1 * E[j]) - f(q - H_FD1 * E[j])) / (2 * H_FD1) for j in range(n)], 1
    )
    np.testing.assert_allclose(G, G_fd, atol=TOL_FD1)
    h = H_FD2
    H_fd = np.zeros(H.shape)
    for j in range(n):
        for k in range(n):
            a, b = h * E[j], h * E[k]
            H_fd[:, j, k] = (f(q + a + b) - f(q + a - b) - f(q - a + b) + f(q - a - b)) / (
                4 * h * h
            )
    np.testing.assert_allclose(H, H_fd, atol=TOL_FD2)


def test_tree_arrays_reproduce_rnea(rng):
    model = random_tree(3, 5)
    phi, phid, phidd = (rng.standard_normal(5) for _ in range(3))
    I, P, tg = jax.jit(kic.tree_arrays)(model, phi)
    tau = jk.rnea(model, phi, phid, phidd)
    ref = I @ phidd + kic.quadratic(P, phid) + tg
    np.testing.assert_allclose(ref, tau, rtol=TOL_DYN_REL, atol=TOL_DYN_REL * np.abs(tau).max())
    np.testing.assert_allclose(P, np.swapaxes(P, 1, 2), atol=1e-12)
    # the same arrays by the CRBA and by a Hessian of the RNEA in phid
    np.testing.assert_allclose(I, jk.mass_matrix(model, phi), atol=TOL_DYN_REL * np.abs(I).max())
    P_hess = jax.jit(kic.power_from_rnea)(model, phi)
    np.testing.assert_allclose(P, P_hess, atol=TOL_DYN_REL * np.abs(P).max())


# ----------------------------------------------------------------------------- a massive four-bar
# crank, coupler, rocker with CoM offsets and inertias; tree in the x-z plane (y -> z)
M4 = (2.0, 3.0, 1.5)  # kg
I4 = (0.05, 0.2, 0.08)  # kg m^2 about the CoM, plane normal
C4 = ((0.12, 0.02), (0.4, -0.05), (0.3, 0.03))  # CoM in the body frame (x, y-in-plane)
AX = (0.0, -1.0, 0.0)


def _fourbar_model(p):
    a, d = p[0], p[3]
    joints = [
        jk.Joint("revolute", AX, -1),
        jk.Joint("revolute", AX, 0, origin=(a, 0.0, 0.0)),
        jk.Joint("revolute", AX, -1, origin=(d, 0.0, 0.0)),
    ]
    bodies = [
        jk.Body(m, com=(c[0], 0.0, c[1]), inertia=(0.0, i, 0.0)) for m, i, c in zip(M4, I4, C4)
    ]
    return jk.Model.from_tree(joints, bodies, gravity=(0.0, 0.0, -9.81))


def _rot(a):
    c, s = jnp.cos(a), jnp.sin(a)
    return jnp.array([[c, -s], [s, c]])


def _fourbar_lagrangian(p):
    a, d = p[0], p[3]

    def coords(q):
        x = fourbar_closed(q, p)
        ang = jnp.stack([q[0], q[0] + x[0], x[1]])
        o = [jnp.zeros(2), a * jnp.stack([jnp.cos(q[0]), jnp.sin(q[0])]), jnp.array([d, 0.0])]
        com = [o[b] + _rot(ang[b]) @ jnp.array(C4[b]) for b in range(3)]
        return ang, jnp.stack(com)

    def L(q, qd):
        (ang, com), (w, v) = jax.jvp(coords, (q,), (qd,))
        T = sum(0.5 * M4[b] * v[b] @ v[b] + 0.5 * I4[b] * w[b] ** 2 for b in range(3))
        U = sum(M4[b] * 9.81 * com[b, 1] for b in range(3))
        return T - U

    return L


def _lagrange_tau(L, q, qd, qdd):
    """tau = d/dt dL/dqd - dL/dq by autodiff."""
    M = jax.hessian(L, 1)(q, qd)
    Cq = jax.jacfwd(jax.grad(L, 1), 0)(q, qd)
    return M @ qdd + Cq @ qd - jax.grad(L, 0)(q, qd), M


def test_embedding_equals_lagrange_fourbar():
    p = FOURBAR_PARAMS
    model = _fourbar_model(p)
    L = _fourbar_lagrangian(p)

    @jax.jit
    def both(q, qd, qdd):
        r = kic.closure_kic(FOURBAR_CF, q, p)
        phi = jnp.concatenate([q, r.x])
        I, P, tg = kic.tree_arrays(model, phi)
        Iq, Pq, tgq = kic.embed(I, P, tg, r.G_tree, r.H_tree)
        tau = Iq @ qdd + kic.quadratic(Pq, qd) + tgq
        tau_ref, M_ref = _lagrange_tau(L, q, qd, qdd)
        return tau, tau_ref, Iq, M_ref

    for q, qd, qdd in [(0.7, 1.3, -2.0), (2.4, -0.8, 0.5)]:
        tau, tau_ref, Iq, M_ref = both(jnp.array([q]), jnp.array([qd]), jnp.array([qdd]))
        np.testing.assert_allclose(tau, tau_ref, rtol=TOL_DYN_REL)
        np.testing.assert_allclose(Iq, M_ref, rtol=TOL_DYN_REL)


def test_operational_space_two_link(rng):
    """Hand arrays of a planar 2R: I_uu = J^-T M J^-1 and T_u reproduces J^-T tau for a motion."""
    model = jk.Model.from_tree(
        [jk.Joint("revolute", AX, -1), jk.Joint("revolute", AX, 0, origin=(1.0, 0, 0))],
        [jk.Body(2.0, (0.5, 0, 0), (0, 0.3, 0)), jk.Body(1.5, (0.4, 0, 0), (0, 0.2, 0))],
    )

    def hand(q):
        return jnp.stack(
            [jnp.cos(q[0]) + 0.9 * jnp.cos(q[0] + q[1]), jnp.sin(q[0]) + 0.9 * jnp.sin(q[0] + q[1])]
        )

    @jax.jit
    def run(q, qd, qdd):
        _, J, Hu = kic.autodiff(hand, q)
        I, P, tg = kic.tree_arrays(model, q)
        Iu, Pu, Tg, Gi, Hi = kic.operational_space(I, P, tg, J, Hu)
        ud = J @ qd
        udd = J @ qdd + kic.quadratic(Hu, qd)
        Tu = Iu @ udd + kic.quadratic(Pu, ud) + Tg
        return Tu, jnp.linalg.solve(J.T, jk.rnea(model, q, qd, qdd)), Iu, J, I

    q = jnp.array([0.3, 1.1])
    Tu, ref, Iu, J, I = run(q, jnp.array(rng.standard_normal(2)), jnp.array(rng.standard_normal(2)))
    np.testing.assert_allclose(Tu, ref, rtol=TOL_DYN_REL)
    Ji = np.linalg.inv(J)
    np.testing.assert_allclose(Iu, Ji.T @ I @ Ji, rtol=TOL_DYN_REL)


def check_vmap_one_trace(fn, qs):
    """jit(vmap) = loop of jit, one trace for the batch, jit = eager on the first sample.

    (tests/helpers.check_jit_vmap runs every sample eagerly, which is slow for the RNEA Hessian.)
    """
    counter = TraceCounter(fn)
    jf = jax.jit(jax.vmap(counter))
    out = jf(qs)
    out2 = jf(qs)
    assert counter.count == 1
    single = jax.jit(fn)
    for k in range(qs.shape[0]):
        for a, b in zip(out, single(qs[k])):
            np.testing.assert_allclose(a[k], b, rtol=1e-12, atol=1e-12)
    for a, b in zip(single(qs[0]), fn(qs[0])):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    for a, b in zip(out, out2):
        np.testing.assert_array_equal(a, b)


def test_jit_vmap_and_float32(rng):
    p = FOURBAR_PARAMS
    model = _fourbar_model(p)

    def fn(q):
        r = kic.closure_kic(FOURBAR_CF, q, p)
        I, P, tg = kic.tree_arrays(model, jnp.concatenate([q, r.x]))
        return kic.embed(I, P, tg, r.G_tree, r.H_tree)

    qs = 0.7 + 0.3 * rng.standard_normal((2, 1))  # vmap == loop: two suffice
    check_vmap_one_trace(fn, qs)
    model32 = model.astype(jnp.float32)
    p32 = p.astype(jnp.float32)

    def fn32(q):
        r = kic.closure_kic(FOURBAR_CF, q, p32)
        I, P, tg = kic.tree_arrays(model32, jnp.concatenate([q, r.x]))
        return kic.embed(I, P, tg, r.G_tree, r.H_tree)

    out32 = jax.jit(fn32)(jnp.asarray(qs[0], jnp.float32))
    out64 = jax.jit(fn)(qs[0])
    for a, b in zip(out32, out64):
        assert a.dtype == jnp.float32
        np.testing.assert_allclose(a, b, rtol=TOL_F32, atol=TOL_F32 * np.abs(b).max())


def test_value_errors():
    with pytest.raises(ValueError, match="B must have shape"):
        kic.gdot(np.zeros((2, 3)), np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="A must be a 2-D"):
        kic.gdot(np.zeros(3), np.zeros((3, 2, 2)))
    with pytest.raises(ValueError, match="G must be square"):
        kic.inverse(np.zeros((2, 3)), np.zeros((2, 3, 3)))
    with pytest.raises(ValueError, match="I must have shape"):
        kic.transfer(np.zeros((3, 2)), np.zeros((3, 2, 2)), np.zeros((2, 2)), np.zeros((3, 3, 3)))
    with pytest.raises(ValueError, match="H must have"):
        kic.transfer(np.zeros((3, 2)), np.zeros((2, 2, 2)), np.zeros((3, 3)), np.zeros((3, 3, 3)))
    with pytest.raises(ValueError, match="do not chain"):
        kic.chain_rule(np.zeros((2, 3)), np.zeros((2, 3, 3)), np.zeros((2, 2)), np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="phi must have shape"):
        kic.tree_arrays(_fourbar_model(FOURBAR_PARAMS), np.zeros(2))
    with pytest.raises(ValueError, match="q must have shape"):
        kic.implicit(FOURBAR.residual, np.zeros((1, 1)), np.zeros(2), FOURBAR_PARAMS)
