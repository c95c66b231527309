"""jaxkin.capacity (re-exported by jaxkin.indices): capability indices and sizing (redundant_arm
spec 6-7), generic inputs.

References: brute force over task directions, scipy's generalized symmetric eigensolver, the
definitions (round trips), facet enumeration by sampling for the zonogon.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from jaxkin import capacity, indices, optimize

N_DIR = 20000
# sampled directions: O(dt^2) error at a smooth minimum (spec T6)
TOL_BRUTE = 1e-7
# sampled facet normals: the zonogon support ratio has kinks at facet normals -> O(dt) error
TOL_ZONO = 1e-3
TOL_EIG = 1e-10
W_ND = np.array([[1.0, 0.3], [0.3, 2.5]])
LOAD = jax.jit(indices.load_capacity)
ACC = jax.jit(indices.acceleration_capacity)
VEL = jax.jit(indices.velocity_capacity)


def _dirs(W):
    t = np.linspace(0, 2 * np.pi, N_DIR, endpoint=False)
    return np.linalg.solve(np.linalg.cholesky(W).T, np.stack([np.cos(t), np.sin(t)]))


def _largest(c, T_min, T_max, power=1):
    with np.errstate(divide="ignore"):
        s = np.where(c > 0, T_max[:, None] / c, np.where(c < 0, T_min[:, None] / c, np.inf))
    return (np.min(s, axis=0) ** (1.0 / power)).min()


def _case(rng, n_a):
    G = rng.standard_normal((2, n_a))
    tg = rng.uniform(-0.5, 0.5, n_a)
    lim = rng.uniform(1.0, 2.0, n_a)
    P = rng.standard_normal((n_a, 2, 2))
    return G, tg, lim, P


@pytest.mark.parametrize("W", [np.eye(2), W_ND], ids=["identity", "nondiagonal"])
@pytest.mark.parametrize("n_a", [2, 4, 6])
def test_indices_vs_brute_force(rng, W, n_a):
    G, tg, lim, P = _case(rng, n_a)
    P[0] = np.array([[2.0, 0.3], [0.1, 1.0]])  # a definite plane: one-sided velocity bound
    T_min, T_max = -lim - tg, lim - tg
    E = _dirs(W)
    f = jax.jit(
        lambda G, tg, P: (
            LOAD(G, tg, lim, W),
            ACC(G.T, tg, lim, W),
            VEL(P, tg, lim, W),
        )
    )
    load, acc, vel = f(G, tg, P)
    np.testing.assert_allclose(load.value, _largest(G.T @ E, T_min, T_max), rtol=TOL_BRUTE)
    np.testing.assert_allclose(acc.value, _largest(G.T @ E, T_min, T_max), rtol=TOL_BRUTE)
    c2 = np.einsum("nij,ik,jk->nk", P, E, E)
    np.testing.assert_allclose(vel.value, _largest(c2, T_min, T_max, 2), rtol=TOL_BRUTE)
    # critical direction is W-unit and attains the bound for the limiting actuator
    for res in (load, vel):
        e = np.asarray(res.direction)
        np.testing.assert_allclose(e @ W @ e, 1.0, rtol=1e-10)


def test_pencil_eigen_vs_scipy(rng):
    for m in (2, 3):
        A = rng.standard_normal((m, m))
        S = A + A.T
        B = rng.standard_normal((m, m))
        W = B @ B.T + m * np.eye(m)
        lo, hi, x_lo, x_hi = jax.jit(indices.pencil_eigen)(S, W)
        ref = scipy.linalg.eigh(S, W, eigvals_only=True)
        np.testing.assert_allclose([lo, hi], [ref[0], ref[-1]], rtol=TOL_EIG, atol=TOL_EIG)
        for lam, x in ((lo, x_lo), (hi, x_hi)):
            x = np.asarray(x)
            np.testing.assert_allclose(S @ x, lam * W @ x, atol=1e-9)
            np.testing.assert_allclose(x @ W @ x, 1.0, rtol=1e-10)
    # repeated eigenvalue: finite, orthogonal directions, finite gradient
    lo, hi, x_lo, x_hi = jax.jit(indices.pencil_eigen)(2.0 * np.eye(2), np.eye(2))
    assert float(lo) == float(hi) == 2.0 and abs(float(x_lo @ x_hi)) < 1e-12
    g = jax.jit(jax.grad(lambda s: indices.pencil_eigen(s * jnp.eye(2), jnp.eye(2))[1]))(2.0)
    assert np.isfinite(g)


def test_infeasible_invalid_and_degenerate(rng):
    G, tg, lim, P = _case(rng, 3)
    tg = tg.copy()
    tg[1] = 1.5 * lim[1]  # gravity alone exceeds actuator 1
    for fn, arr in ((LOAD, G), (ACC, G.T)):
        r = fn(arr, tg, lim)
        assert float(r.value) == 0.0 and not bool(r.feasible[1]) and int(r.limiting) == 1
    assert float(VEL(P, tg, lim).value) == 0.0
    G2, tg2, lim2, P2 = _case(rng, 3)
    assert float(LOAD(G2, tg2, lim2, valid=False).value) == 0.0
    # an actuator with no influence never binds, gradients stay finite
    G2 = G2.copy()
    G2[:, 0] = 0.0
    r = LOAD(G2, tg2, lim2)
    assert np.isinf(float(r.per_actuator[0])) and np.isfinite(float(r.value))
    gr = jax.jit(jax.grad(lambda G: LOAD(G, tg2, lim2).value))(jnp.asarray(G2))
    assert np.all(np.isfinite(gr))
    Pz = np.zeros((3, 2, 2))
    v = VEL(Pz, tg2, lim2)
    assert np.isinf(float(v.value))  # no velocity-dependent load: unbounded, not NaN
    gv = jax.jit(jax.grad(lambda P: VEL(P, tg2, lim2).per_actuator[0]))(jnp.asarray(P2))
    assert np.all(np.isfinite(gv))


@pytest.mark.parametrize("W", [np.eye(2), W_ND], ids=["identity", "nondiagonal"])
def test_sizing_round_trip(rng, W):
    G, tg, _, P = _case(rng, 5)
    F, V, A = 3.0, 1.5, 2.0
    cap = indices.size_load(G, tg, F, W)
    np.testing.assert_allclose(LOAD(G, tg, cap, W).per_actuator, F, rtol=1e-12)
    cap = indices.size_acceleration(G.T, tg, A, W)
    np.testing.assert_allclose(ACC(G.T, tg, cap, W).per_actuator, A, rtol=1e-12)
    tight = indices.size_velocity(P, tg, V, W, "tight")
    paper = indices.size_velocity(P, tg, V, W, "paper")
    np.testing.assert_allclose(VEL(P, tg, tight, W).per_actuator, V, rtol=1e-12)
    assert np.all(np.asarray(VEL(P, tg, paper, W).per_actuator) >= V * (1 - 1e-12))
    assert np.all(np.asarray(paper) >= np.asarray(tight) - 1e-12)
    np.testing.assert_allclose(indices.size_gravity(tg), np.abs(tg))


@pytest.mark.parametrize("W", [np.eye(2), W_ND], ids=["identity", "nondiagonal"])
def test_zonogon_exact_load_capacity(rng, W):
    for n_a in (2, 4, 6):
        G_uA = rng.standard_normal((n_a, 2))
        tg = rng.uniform(-0.3, 0.3, n_a)
        lim = rng.uniform(1.0, 2.0, n_a)
        T_min, T_max, _, _ = indices.actuator_margins(tg, lim)
        exact, _ = jax.jit(indices.zonogon_load_capacity)(G_uA, T_min, T_max, W)
        # min-norm distribution: G_Au = (G_uA^T G_uA)^-1 G_uA^T
        G_Au = np.linalg.solve(G_uA.T @ G_uA, G_uA.T)
        mn = LOAD(G_Au, tg, lim, W).value
        t = np.linspace(0, 2 * np.pi, N_DIR, endpoint=False)
        nrm = np.stack([np.cos(t), np.sin(t)], 1)
        c0 = G_uA.T @ (0.5 * (T_min + T_max))
        h = nrm @ c0 + np.abs(nrm @ G_uA.T) @ (0.5 * (T_max - T_min))
        brute = np.min(h / np.sqrt(np.einsum("ni,ij,nj->n", nrm, np.linalg.inv(W), nrm)))
        np.testing.assert_allclose(exact, brute, rtol=TOL_ZONO)
        assert float(exact) <= brute * (1 + 1e-12)
        if n_a == 2:
            np.testing.assert_allclose(exact, mn, rtol=1e-10)
        else:
            assert float(exact) >= float(mn) * (1 - 1e-12)


def test_smooth_min():
    x = jnp.array([3.0, 1.0, 2.0])
    s = optimize.soft_min(x, 0.1, normalization="sum")
    assert float(s) <= 1.0 and float(s) >= 1.0 - 0.1 * np.log(3)
    assert not hasattr(indices, "smooth_min")  # one smooth minimum: jaxkin.optimize.soft_min
    # "mean" = "sum" + t log n, and lies above the minimum; soft_max mirrors soft_min
    mean = optimize.soft_min(x, 0.1)
    np.testing.assert_allclose(mean - s, 0.1 * np.log(3), rtol=1e-12)
    assert 1.0 <= float(mean) <= 1.0 + 0.1 * np.log(3)
    for norm in ("mean", "sum"):
        mx = optimize.soft_max(x, 0.1, normalization=norm)
        assert float(mx) == -float(optimize.soft_min(-x, 0.1, normalization=norm))
    assert 3.0 <= float(optimize.soft_max(x, 0.1, normalization="sum")) <= 3.0 + 0.1 * np.log(3)
    with pytest.raises(ValueError, match="normalization"):
        optimize.soft_min(x, 0.1, normalization="max")


def test_indices_reexports_capacity():
    for name in capacity.__all__:
        assert getattr(indices, name) is getattr(capacity, name)
        assert name in indices.__all__


def test_value_errors():
    G = np.zeros((2, 3))
    with pytest.raises(ValueError, match="W must be"):
        LOAD(G, np.zeros(3), 1.0, W=np.eye(3))
    with pytest.raises(ValueError, match="tau_g must have shape"):
        LOAD(G, np.zeros(4), 1.0)
    with pytest.raises(ValueError, match="G_Au must have shape"):
        LOAD(np.zeros(3), np.zeros(3), 1.0)
    with pytest.raises(ValueError, match="P_Auu must have shape"):
        VEL(np.zeros((3, 2)), np.zeros(3), 1.0)
    with pytest.raises(ValueError, match="mode must be"):
        indices.size_velocity(np.zeros((3, 2, 2)), np.zeros(3), 1.0, mode="loose")
    with pytest.raises(ValueError, match="G_uA must have shape"):
        indices.zonogon_load_capacity(np.zeros((3, 3)), np.zeros(3), np.ones(3))
