"""jaxkin.mechanisms.redundant_arm: spec section 9 (T1-T9), transform checks, ValueErrors.

References: autodiff and finite differences of the explicit loop-closure solution, the
implicit-function route (jaxkin.kic.implicit), the Lagrange equations by autodiff of explicit
energies (written here, independently of the library), the textbook 2R closed form, brute force
over task directions, the reference values of spec 2.3.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxkin import indices, optimize
from jaxkin import kic as jkic
from jaxkin.mechanisms import redundant_arm as ra

# closed-form KICs vs autodiff of the explicit solution: same function, float64 round-off
TOL_KIC = 1e-12
# central differences h = 1e-5 rad: O(h^2) truncation + O(eps/h) round-off
TOL_FD, H_FD = 1e-8, 1e-5
# dynamics by two routes (RNEA+embedding vs Lagrange by autodiff), relative, O(1e3) flops on O(1e3)
TOL_DYN = 1e-11
# chart change: the inverse chart Jacobian amplifies round-off roughly with cond^3 (spec T4)
TOL_CHART = 1e-10
# brute force over 20 000 directions: discretisation error O(dt^2) ~ 5e-8 relative (spec T6)
TOL_BRUTE = 1e-7
N_DIR = 20000
# reference values of spec 2.3 are printed to 4 decimals
TOL_TABLE = 5e-5
# float32 vs float64 of the capabilities (relative): conditioning of the force distribution
TOL_F32 = 2e-3

DEG = np.pi / 180
W_ND = np.array([[1.0, 0.3], [0.3, 2.5]])
POSTURES = np.deg2rad([[0.0, 90.0], [45.0, 60.0], [-30.0, 120.0], [70.0, 40.0], [10.0, 145.0]])


# module-level jitted functions with the design as an argument: one compilation per structure
CAP = jax.jit(ra.capacities)
DETAIL = jax.jit(ra.capacities_detail)
ACT = jax.jit(ra.actuator_dynamics)
KIC_ALL = jax.jit(ra.kic_all)


@pytest.fixture(scope="module")
def d4():
    return ra.Design.paper("redundant4")


# ----------------------------------------------------------------------------- explicit geometry


def _R(a):
    return jnp.array([[jnp.cos(a), -jnp.sin(a)], [jnp.sin(a), jnp.cos(a)]])


def _world(design, q, body, p):
    """Explicit position of a body-fixed point (no KIC code)."""
    if body == 0:
        return jnp.asarray(p)
    if body == 1:
        return _R(q[0]) @ p
    E = design.l1 * jnp.stack([jnp.cos(q[0]), jnp.sin(q[0])])
    return E + _R(q[0] + q[1]) @ p


def _leg_explicit(design, leg):
    def f(q):
        w = _world(design, q, leg.distal, leg.Q) - _world(design, q, leg.proximal, leg.P)
        return jnp.stack([jnp.sqrt(w @ w), jnp.arctan2(w[1], w[0])])

    return f


# ----------------------------------------------------------------------------- T1 KICs


def test_t1_reference_values_of_spec(d4):
    """Spec 2.3 reference postures, all six actuators (length and lever arms)."""
    table = {
        (0, 90): [(1.2472, -0.3355, 0), (0.9291, 0.4490, 0), (1.2984, -0.2467, -0.3485),
                  (1.1248, 0.5294, 0.1403), (0.6671, 0, -0.2436), (0.6576, 0, 0.1977)],
        (45, 60): [(0.9291, -0.4490, 0), (1.2472, 0.3355, 0), (1.2489, -0.2988, -0.3025),
                   (1.4090, 0.3391, 0.1116), (0.7837, 0, -0.1955), (0.5549, 0, 0.1849)],
    }  # fmt: skip
    for th, rows in table.items():
        k = KIC_ALL(d4, jnp.deg2rad(jnp.array(th, float)))
        np.testing.assert_allclose(k.lengths, [r[0] for r in rows], atol=TOL_TABLE)
        np.testing.assert_allclose(k.G_A, [r[1:] for r in rows], atol=TOL_TABLE)


def test_t1_kic_vs_autodiff_fd_implicit(d4):
    legs = d4.legs

    @jax.jit
    def closed(q):
        k = ra.kic_all(d4, q)
        beta = jnp.stack([lk.beta for lk in k.legs])
        g_beta = jnp.stack([lk.g_psi for lk in k.legs]) + jnp.array(
            [[float(leg.proximal >= 1), 0.0] for leg in legs]
        )
        H_beta = jnp.stack([lk.H_psi for lk in k.legs])
        return k.lengths, k.G_A, k.H_A, beta, g_beta, H_beta, k.u, k.J, k.H_u

    def explicit(q):
        return jnp.stack([_leg_explicit(d4, leg)(q) for leg in legs])  # (N, 2): l, beta

    hand = lambda q: _world(d4, q, 2, jnp.array([1.4, 0.0]))

    @jax.jit
    def ad(q):
        return (jax.jacfwd(explicit)(q), jax.hessian(explicit)(q), jax.jacfwd(hand)(q),
                jax.hessian(hand)(q))  # fmt: skip

    # implicit-function route of spec 3.4: residual P + l e(beta) - Q = 0 for x = (l, beta)
    def implicit(q, x, leg):
        P = _world(d4, q, leg.proximal, leg.P)
        Q = _world(d4, q, leg.distal, leg.Q)
        return P + x[0] * jnp.stack([jnp.cos(x[1]), jnp.sin(x[1])]) - Q

    @jax.jit
    def imp(q, x):
        return [
            jkic.implicit(lambda qq, xx, _, leg=leg: implicit(qq, xx, leg), q, x[n])
            for n, leg in enumerate(legs)
        ]

    fx = jax.jit(explicit)
    for q in POSTURES:
        l, G_l, H_l, beta, g_b, H_b, u, J, H_u = closed(q)
        G_ad, H_ad, J_ad, Hu_ad = ad(q)
        np.testing.assert_allclose(G_l, G_ad[:, 0], atol=TOL_KIC)
        np.testing.assert_allclose(H_l, H_ad[:, 0], atol=TOL_KIC)
        np.testing.assert_allclose(g_b, G_ad[:, 1], atol=TOL_KIC)
        np.testing.assert_allclose(H_b, H_ad[:, 1], atol=TOL_KIC)
        np.testing.assert_allclose(J, J_ad, atol=TOL_KIC)
        np.testing.assert_allclose(H_u, Hu_ad, atol=TOL_KIC)
        G_fd = np.stack([(fx(q + H_FD * e) - fx(q - H_FD * e)) / (2 * H_FD) for e in np.eye(2)], -1)
        np.testing.assert_allclose(G_l, G_fd[:, 0], atol=TOL_FD)
        np.testing.assert_allclose(g_b, G_fd[:, 1], atol=TOL_FD)
        for n, (G, H) in enumerate(imp(q, jnp.stack([l, beta], 1))):
            np.testing.assert_allclose(G[0], G_l[n], atol=TOL_KIC * 10)
            np.testing.assert_allclose(H[0], H_l[n], atol=TOL_KIC * 10)
            np.testing.assert_allclose(H[1], H_b[n], atol=TOL_KIC * 10)


def test_t1_lever_identities(d4):
    for q in POSTURES:
        k = KIC_ALL(d4, q)
        E = 1.1 * np.array([np.cos(q[0]), np.sin(q[0])])
        cross = lambda a, b: a[0] * b[1] - a[1] * b[0]
        for leg, lk in zip(d4.legs, k.legs):
            P, Q, l = np.asarray(lk.P), np.asarray(lk.Q), float(lk.length)
            if leg.proximal == 0:
                np.testing.assert_allclose(lk.g_l[0], cross(P, Q) / l, atol=TOL_KIC)
            else:
                assert abs(float(lk.g_l[0])) < TOL_KIC
            if leg.distal == 2:
                np.testing.assert_allclose(lk.g_l[1], cross(P - E, Q - E) / l, atol=TOL_KIC)
            else:
                assert abs(float(lk.g_l[1])) < TOL_KIC


# ----------------------------------------------------------------------------- T2, T3, T5 dynamics


def _three_legs(design):
    """a1 (base -> upper arm), a3 (base -> forearm), a5 (upper arm -> forearm): every leg kind."""
    legs = tuple(leg for leg in design.legs if leg.name in ("a1", "a3", "a5"))
    return design.replace(legs=legs, W_A=jnp.eye(len(legs)))


def _massive(design, rng):
    legs = []
    for leg in design.legs:
        m = rng.uniform(5, 30, 2)
        legs.append(
            leg.__class__(P=leg.P, Q=leg.Q, limit=leg.limit, m_c=m[0], I_c=rng.uniform(0.1, 1),
                          s_c=rng.uniform(0.1, 0.4), m_r=m[1], I_r=rng.uniform(0.1, 1),
                          s_r=rng.uniform(0.1, 0.3), proximal=leg.proximal, distal=leg.distal,
                          name=leg.name, massive=True)
        )  # fmt: skip
    return design.replace(legs=tuple(legs))


def _lagrangian(design):
    """Explicit energies of the closed chain in q (bodies, positions, angles written out)."""
    g = design.gravity

    def coords(q):
        ang = [q[0], q[0] + q[1]]
        com = [_world(design, q, 1, jnp.array([design.rc1, 0.0])),
               _world(design, q, 2, jnp.array([design.rc2, 0.0]))]  # fmt: skip
        mass = [design.m1, design.m2]
        inert = [design.I1, design.I2]
        for leg in design.legs:
            if not leg.massive:
                continue
            P = _world(design, q, leg.proximal, leg.P)
            w = _world(design, q, leg.distal, leg.Q) - P
            l = jnp.sqrt(w @ w)
            e = w / l
            b = jnp.arctan2(w[1], w[0])
            ang += [b, b]
            com += [P + leg.s_c * e, P + (l - leg.s_r) * e]
            mass += [leg.m_c, leg.m_r]
            inert += [leg.I_c, leg.I_r]
        return jnp.stack(ang), jnp.stack(com), mass, inert

    def L(q, qd):
        (ang, com, mass, inert), (w, v, _, _) = jax.jvp(coords, (q,), (qd,))
        T = sum(0.5 * mass[b] * v[b] @ v[b] + 0.5 * inert[b] * w[b] ** 2 for b in range(len(mass)))
        U = -sum(mass[b] * g @ com[b] for b in range(len(mass)))
        return T - U

    return L


def _lagrange(L, q, qd, qdd):
    M = jax.hessian(L, 1)(q, qd)
    C = jax.jacfwd(jax.grad(L, 1), 0)(q, qd)
    return M @ qdd + C @ qd - jax.grad(L, 0)(q, qd), M


@pytest.mark.slow  # several compilations of the 6- to 8-body open trees / Lagrangians
def test_t2_closed_chain_dynamics_vs_lagrange(d4, rng):
    design = _massive(_three_legs(d4), rng)
    L = _lagrangian(design)

    @jax.jit
    def both(q, qd, qdd):
        I, P, tg = ra.dynamics(design, q)
        tau = I @ qdd + jkic.quadratic(P, qd) + tg
        tau_ref, M = _lagrange(L, q, qd, qdd)
        # velocity-dependent part of tau, tau_v(qd) = tau(q, qd, 0) - tau(q, 0, 0), is quadratic:
        # its Hessian / 2 by exact polarization, 1/2 H_jk = (tau_v(e_j + e_k) - tau_v(e_j) - tau_v(e_k)) / 2
        vs = jnp.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
        tv = jax.vmap(lambda v: _lagrange(L, q, v, jnp.zeros(2))[0])(vs)
        tv = tv - tv[0]
        off = 0.5 * (tv[3] - tv[1] - tv[2])
        Hv = jnp.stack([jnp.stack([tv[1], off], -1), jnp.stack([off, tv[2]], -1)], -1)
        return tau, tau_ref, I, M, P, Hv

    for _ in range(3):
        q = rng.uniform([-0.7, 0.6], [1.5, 2.6])
        tau, tau_ref, I, M, P, Hv = both(q, rng.standard_normal(2), rng.standard_normal(2))
        np.testing.assert_allclose(tau, tau_ref, rtol=TOL_DYN, atol=TOL_DYN * np.abs(tau_ref).max())
        np.testing.assert_allclose(I, M, rtol=TOL_DYN)
        Psym = 0.5 * (P + np.swapaxes(P, 1, 2))
        np.testing.assert_allclose(Psym, Hv, atol=TOL_DYN * np.abs(Hv).max())


def test_t3_serial_massless_equals_textbook():
    d = ra.Design.paper("serial")
    f = jax.jit(lambda q: ra.dynamics(d, q))
    m1, m2, l1, rc1, rc2, I1, I2, g = 418.46, 361.46, 1.10, 0.55, 0.70, 43.8632, 85.5336, 9.81
    for q in POSTURES:
        I, P, tg = f(q)
        c2, s2 = np.cos(q[1]), np.sin(q[1])
        M11 = I1 + I2 + m1 * rc1**2 + m2 * (l1**2 + rc2**2 + 2 * l1 * rc2 * c2)
        M12 = I2 + m2 * (rc2**2 + l1 * rc2 * c2)
        M22 = I2 + m2 * rc2**2
        np.testing.assert_allclose(I, [[M11, M12], [M12, M22]], rtol=TOL_DYN)
        h = m2 * l1 * rc2 * s2
        # Christoffel form: tau_1 = -h (2 qd1 qd2 + qd2^2), tau_2 = h qd1^2
        Pref = np.array([[[0, -h], [-h, -h]], [[h, 0], [0, 0]]])
        np.testing.assert_allclose(0.5 * (P + np.swapaxes(P, 1, 2)), Pref, atol=TOL_DYN * abs(h))
        g1 = (m1 * rc1 + m2 * l1) * g * np.cos(q[0]) + m2 * rc2 * g * np.cos(q[0] + q[1])
        g2 = m2 * rc2 * g * np.cos(q[0] + q[1])
        np.testing.assert_allclose(tg, [g1, g2], rtol=TOL_DYN, atol=1e-9)
    # the massless closed-loop arms have the same dynamics
    d4 = ra.Design.paper("redundant4")
    for a, b in zip(jax.jit(lambda q: ra.dynamics(d4, q))(POSTURES[1]), f(POSTURES[1])):
        np.testing.assert_allclose(a, b, rtol=TOL_DYN, atol=1e-9)


@pytest.mark.slow  # several compilations of the 6- to 8-body open trees / Lagrangians
def test_t5_hand_space_dynamics(d4, rng):
    design = _massive(_three_legs(d4), rng)
    L = _lagrangian(design)

    @jax.jit
    def both(q, ud, udd):
        J, H_u, G_A, _ = ra.kic(design, q)
        qd = jnp.linalg.solve(J, ud)
        qdd = jnp.linalg.solve(J, udd - jkic.quadratic(H_u, qd))
        tau_q, _ = _lagrange(L, q, qd, qdd)
        T_min_norm = G_A @ jnp.linalg.solve(G_A.T @ G_A, tau_q)
        I_Au, P_Auu, tg, *_ = ra.actuator_dynamics(design, q)
        return T_min_norm, I_Au @ udd + jkic.quadratic(P_Auu, ud) + tg

    for _ in range(3):
        q = rng.uniform([-0.7, 0.6], [1.5, 2.6])
        a, b = both(q, rng.standard_normal(2), rng.standard_normal(2))
        np.testing.assert_allclose(b, a, rtol=TOL_DYN, atol=TOL_DYN * np.abs(a).max())


# ----------------------------------------------------------------------------- T4 chart invariance


@pytest.mark.parametrize(
    "variant,chart", [("biarticular", (0, 1)), ("redundant2", (0, 2)), ("redundant4", (1, 4))]
)
def test_t4_chart_invariance(variant, chart, rng):
    design = ra.Design.paper(variant)
    if variant == "biarticular":  # with leg inertia, so the chart change of the tree KICs is tested
        design = _massive(design, rng)

    @jax.jit
    def both(q):
        out = []
        for c in (None, chart):
            Iu, Pu, _, _ = ra.hand_dynamics(design, q, c)
            G_Au, tg, _ = ra.actuator_loads(design, q, c)
            out.append((Iu, Pu, G_Au, tg))
        G_s = ra.kic(design, q)[2][jnp.array(chart)]
        return out, jnp.linalg.cond(G_s)

    checked = 0
    for q in POSTURES:
        (a, b), cond = both(q)
        if cond > 30:
            continue
        checked += 1
        for x, y in zip(a, b):
            np.testing.assert_allclose(y, x, rtol=TOL_CHART, atol=TOL_CHART * np.abs(x).max())
    assert checked >= 2


# ----------------------------------------------------------------------------- T6 brute force


def _brute(design, q, W):
    """Per direction the largest magnitude keeping every actuator in [T_min, T_max]; min over dirs."""
    I_Au, P_Auu, tg, G_Au, _, _ = ACT(design, q)
    lim = np.asarray(ra.limits(design))
    T_min, T_max = -lim - np.asarray(tg), lim - np.asarray(tg)
    t = np.linspace(0, 2 * np.pi, N_DIR, endpoint=False)
    L = np.linalg.cholesky(W)
    E = np.linalg.solve(L.T, np.stack([np.cos(t), np.sin(t)]))  # (2, N): e^T W e = 1

    def largest(c, power):  # c (N_A, N_dir): actuator change per unit magnitude^power
        with np.errstate(divide="ignore"):
            s = np.where(c > 0, T_max[:, None] / c, np.where(c < 0, T_min[:, None] / c, np.inf))
        return np.min(s, axis=0) ** (1.0 / power)

    F = largest(np.asarray(G_Au).T @ E, 1).min()
    A = largest(np.asarray(I_Au) @ E, 1).min()
    V = largest(np.einsum("nij,ik,jk->nk", np.asarray(P_Auu), E, E), 2).min()
    return F, V, A, np.asarray(P_Auu), np.asarray(tg), lim


@pytest.mark.parametrize("W", [np.eye(2), W_ND], ids=["identity", "nondiagonal"])
@pytest.mark.parametrize("variant", ["serial", "biarticular", "redundant4"])
def test_t6_indices_vs_brute_force(variant, W):
    design = ra.Design.paper(variant, W=W)
    for q in POSTURES[:3]:
        F, V, A, P_Auu, tg, lim = _brute(design, q, W)
        load, vel, acc = CAP(design, q)
        np.testing.assert_allclose(load, F, rtol=TOL_BRUTE)
        np.testing.assert_allclose(vel, V, rtol=TOL_BRUTE)
        np.testing.assert_allclose(acc, A, rtol=TOL_BRUTE)


def test_t6_literal_eq41_quotient_fails_for_nondiagonal_W():
    """The printed quotient e^T W^-1 P e / e^T e (eq. 41) gives the pencil's extremes only for W ~ I."""
    design = ra.Design.paper("redundant4", W=W_ND)
    _, P_Auu, *_ = ACT(design, POSTURES[0])
    Wi = np.linalg.inv(W_ND)
    worst = 0.0
    for P in np.asarray(P_Auu):
        S = 0.5 * (P + P.T)
        lo, hi, _, _ = indices.pencil_eigen(S, W_ND)
        lit = np.linalg.eigvals(Wi @ S).real  # what eq. 41 and 43 call symmetric
        wrong = np.linalg.eigvalsh(0.5 * (Wi @ S + (Wi @ S).T))  # the printed quotient's extremes
        np.testing.assert_allclose(np.sort(lit), [lo, hi], rtol=1e-10)  # right eigenvalues...
        worst = max(worst, abs(wrong[-1] - hi) / abs(hi))
    assert worst > 0.01  # ...but the printed quotient is off


# ----------------------------------------------------------------------------- T7 sizing round trip


@pytest.mark.parametrize("W", [np.eye(2), W_ND], ids=["identity", "nondiagonal"])
def test_t7_sizing_round_trip(W):
    design = ra.Design.paper("redundant4", W=W)
    q = POSTURES[2]
    req = dict(F_req=100.0, V_req=1.0, A_req=2.0)
    sz = jax.jit(lambda q: ra.sizing_at(design, q, **req))(q)

    def per(key, cap):
        legs = tuple(
            leg.__class__(**{**leg.__dict__, "limit": jnp.asarray(c)})
            for leg, c in zip(design.legs, cap)
        )
        d = design.replace(legs=legs)
        return DETAIL(d, q)[key].per_actuator

    np.testing.assert_allclose(per("load", sz["load"]), 100.0, rtol=1e-10)
    np.testing.assert_allclose(per("acceleration", sz["acc"]), 2.0, rtol=1e-10)
    np.testing.assert_allclose(per("velocity", sz["vel_tight"]), 1.0, rtol=1e-10)
    assert np.all(np.asarray(per("velocity", sz["vel_paper"])) >= 1.0 - 1e-12)
    assert np.all(np.asarray(sz["vel_paper"]) >= np.asarray(sz["vel_tight"]) - 1e-9)


# ----------------------------------------------------------------------------- T8 scaling / rotation


def test_t8_scaling_and_rotation():
    d = ra.Design.paper("redundant4", g=0.0)
    s = 2.5
    ds = d.replace(
        legs=tuple(leg.__class__(**{**leg.__dict__, "limit": leg.limit * s}) for leg in d.legs)
    )
    f = CAP
    for q in POSTURES[:3]:
        a, b = np.array(f(d, q)), np.array(f(ds, q))
        np.testing.assert_allclose(b, a * np.array([s, np.sqrt(s), s]), rtol=1e-12)
    dg = ra.Design.paper("biarticular", W=W_ND)
    alpha = 0.4
    c, si = np.cos(alpha), np.sin(alpha)
    R = np.array([[c, -si], [si, c]])
    dr = ra.rotate(dg, alpha).replace(W=jnp.asarray(R @ W_ND @ R.T))
    for q in POSTURES[:3]:
        a = np.array(f(dg, q))
        b = np.array(f(dr, q + np.array([alpha, 0.0])))
        np.testing.assert_allclose(b, a, rtol=1e-10)


# ----------------------------------------------------------------------------- T9 degeneracies


@pytest.mark.slow  # several compilations of the 6- to 8-body open trees / Lagrangians
def test_t9_degeneracies():
    d4 = ra.Design.paper("redundant4")
    f = jax.jit(jax.vmap(lambda q: ra.capacities(d4, q)))
    th2 = np.array([1e-1, 1e-2, 1e-3, 1e-5, 0.0])
    F, V, A = (np.asarray(x) for x in f(np.stack([np.full_like(th2, 0.3), th2], 1)))
    assert np.all(np.isfinite(F)) and np.all(np.isfinite(V)) and np.all(np.isfinite(A))
    assert np.all(np.diff(A) < 0) and np.all(np.diff(V) < 0) and A[-1] == 0 and V[-1] == 0
    assert A[-2] < 1e-3 * A[0] and V[-2] < 1e-2 * V[0]
    assert F[-1] > 0.5 * F[0]  # J-free force distribution: finite at the hand singularity
    # (2) near its singular set: det G_q^A = 0 along theta1 at theta2 = 40 deg (root near 85 deg)
    d2 = ra.Design.paper("biarticular")
    det = jax.jit(jax.vmap(lambda q: jnp.linalg.det(ra.kic(d2, q)[2])))
    t1 = np.deg2rad(np.linspace(-45, 90, 2701))
    T2 = np.deg2rad(40.0)
    qs = np.stack([t1, np.full_like(t1, T2)], 1)
    dv = np.asarray(det(qs))
    k = np.flatnonzero(np.sign(dv[1:]) != np.sign(dv[:-1]))
    assert k.size >= 1
    lo, hi = t1[k[0]], t1[k[0] + 1]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if np.sign(det(np.array([[mid, T2]]))[0]) == np.sign(dv[k[0]]):
            lo = mid
        else:
            hi = mid
    g = jax.jit(jax.vmap(lambda q: ra.capacities(d2, q)))
    near = np.array([[lo + dq, T2] for dq in (1e-2, 1e-4, 1e-6, 0.0)])
    for x in g(near):
        x = np.asarray(x)
        assert np.all(np.isfinite(x)) and x[-1] == 0.0 and x[-2] < 1e-2 * max(x[0], 1e-30)
    # no NaN/Inf on a grid, every variant
    for v in ra.VARIANTS:
        dv_ = ra.Design.paper(v)
        grid = ra.workspace_grid(dv_, step_deg=9.0)
        out = jax.jit(jax.vmap(lambda q, dv_=dv_: ra.capacities(dv_, q)))(grid)
        assert all(np.all(np.isfinite(np.asarray(x))) for x in out), v


# ----------------------------------------------------------------------------- transforms, errors


@pytest.mark.slow  # several compilations of the 6- to 8-body open trees / Lagrangians
def test_jit_vmap_one_trace_float32():
    from helpers import TraceCounter

    d4 = ra.Design.paper("biarticular")

    fn = TraceCounter(lambda q: ra.capacities(d4, q))
    jf = jax.jit(jax.vmap(fn))
    out = jf(POSTURES)
    out2 = jf(POSTURES)
    assert fn.count == 1
    single = jax.jit(lambda q: ra.capacities(d4, q))
    eager = ra.capacities(d4, POSTURES[0])
    for k, q in enumerate(POSTURES):
        for a, b in zip(out, single(q)):
            np.testing.assert_allclose(a[k], b, rtol=1e-12)
    for a, b, c in zip(out, out2, eager):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_allclose(a[0], c, rtol=1e-12)
    d32 = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), d4)
    out32 = jax.jit(jax.vmap(lambda q: ra.capacities(d32, q)))(jnp.asarray(POSTURES, jnp.float32))
    for a, b in zip(out32, out):
        assert a.dtype == jnp.float32
        np.testing.assert_allclose(a, b, rtol=TOL_F32)


@pytest.mark.slow  # several compilations of the 6- to 8-body open trees / Lagrangians
def test_grad_wrt_geometry_is_finite():
    d4 = ra.Design.paper("redundant2")

    def worst(design):
        F, V, A = jax.vmap(lambda q: ra.capacities(design, q))(jnp.asarray(POSTURES))
        return optimize.soft_min(F / 1e4, 0.01, normalization="sum") + optimize.soft_min(
            A / 10, 0.01, normalization="sum"
        )

    g = jax.jit(jax.grad(worst))(d4)
    leaves = [np.asarray(leg.P) for leg in g.legs] + [np.asarray(leg.Q) for leg in g.legs]
    assert all(np.all(np.isfinite(x)) for x in leaves)
    assert max(np.abs(x).max() for x in leaves) > 0


def test_value_errors(d4):
    with pytest.raises(ValueError, match="variant.*'tetra'"):
        ra.Design.paper("tetra")
    with pytest.raises(ValueError, match="serial_capacity"):
        ra.Design.paper("serial", serial_capacity="magic")
    with pytest.raises(ValueError, match="W must be"):
        ra.Design.paper("serial", W=np.eye(3))
    with pytest.raises(ValueError, match="W_A must be"):
        ra.Design.paper("redundant4", W_A=np.eye(2))
    with pytest.raises(ValueError, match="workspace_deg"):
        ra.Design.paper(workspace_deg=((10, 0), (30, 150)))
    with pytest.raises(ValueError, match="q must have shape"):
        ra.capacities(d4, jnp.zeros(3))
    with pytest.raises(ValueError, match="chart must be"):
        ra.dynamics(d4, jnp.zeros(2), chart=(0, 0))
    with pytest.raises(ValueError, match="chart"):
        ra.dynamics(ra.Design.paper("serial"), jnp.zeros(2), chart=(0, 1))
    with pytest.raises(ValueError, match="mode must be"):
        ra.size_actuators(d4, np.zeros((3, 2)), mode="loose")
    with pytest.raises(ValueError, match="grid must have shape"):
        ra.size_actuators(d4, np.zeros(3))
    with pytest.raises(ValueError, match="proximal"):
        ra.Leg.make("x", 2, (0, 0), 2, (0, 0))
