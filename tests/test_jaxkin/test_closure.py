"""jaxkin.closure: dependent-coordinate solve of closed chains, implicit derivatives.

References: closed-form circle intersections of the four-bar and five-bar (closure_linkages.py),
central finite differences, jax autodiff of the closed form.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from closure_linkages import (
    FIVEBAR,
    FIVEBAR_CF,
    FIVEBAR_PARAMS,
    FOURBAR,
    FOURBAR_CF,
    FOURBAR_PARAMS,
    fivebar_closed,
    fourbar_closed,
)
from helpers import TraceCounter, check_jit_vmap

from jaxkin import closure, kic, spatial

# Newton to convergence in float64: the solution agrees with the closed form to round-off
TOL_SOLVE = 1e-12
# implicit derivatives vs autodiff of the closed form: same quantity, different operation order
TOL_AD = 1e-10
# central differences h = 1e-5: O(h^2) truncation ~ 1e-10 plus O(eps/h) round-off ~ 1e-11
TOL_FD1 = 1e-8
H_FD1 = 1e-5
# second differences h = 1e-4: O(h^2) ~ 1e-8 plus O(eps/h^2) ~ 1e-8
TOL_FD2 = 1e-6
H_FD2 = 1e-4
# float32 vs float64 of the same solve: ~1e-7 relative round-off amplified by the conditioning
TOL_F32 = 1e-4

CASES = {
    "fourbar": (FOURBAR, FOURBAR_CF, FOURBAR_PARAMS, fourbar_closed, np.array([0.7])),
    "fivebar": (FIVEBAR, FIVEBAR_CF, FIVEBAR_PARAMS, fivebar_closed, np.array([1.9, 1.2])),
}


def _guess(cf, q, p, shift=0.15):
    """A start close to, but not at, the closed-form branch."""
    return cf(jnp.asarray(q), p) + shift


def _newton_x(chain, cf, p):
    def f(q):
        return closure.solve(chain, q, p, guess=_guess(cf, jax.lax.stop_gradient(q), p)).x

    return f


@pytest.mark.parametrize("name", list(CASES))
def test_newton_matches_closed_form(name):
    chain, _, p, cf, q = CASES[name]
    sol = jax.jit(lambda q: closure.solve(chain, q, p, guess=_guess(cf, q, p)))(q)
    assert bool(sol.converged)
    assert float(sol.residual) < TOL_SOLVE
    np.testing.assert_allclose(sol.x, cf(jnp.asarray(q), p), atol=TOL_SOLVE)


@pytest.mark.parametrize("name", list(CASES))
def test_implicit_derivatives_equal_autodiff(name):
    """G, H by the implicit-function theorem = jacfwd / hessian of the Newton solution (custom_jvp)
    = jacfwd / hessian of the closed form; jacrev agrees with jacfwd."""
    chain, _, p, cf, q = CASES[name]
    f = _newton_x(chain, cf, p)
    G_ad, H_ad, G_rev = jax.jit(lambda q: (jax.jacfwd(f)(q), jax.hessian(f)(q), jax.jacrev(f)(q)))(
        q
    )
    G_cf, H_cf = jax.jit(lambda q: (jax.jacfwd(cf)(q, p), jax.hessian(cf)(q, p)))(jnp.asarray(q))
    res = jax.jit(lambda q: kic.closure_kic(chain, q, p, guess=_guess(cf, q, p)))(q)
    assert bool(res.converged)
    np.testing.assert_allclose(res.G, G_ad, atol=TOL_AD)
    np.testing.assert_allclose(res.H, H_ad, atol=TOL_AD)
    np.testing.assert_allclose(G_rev, G_ad, atol=TOL_AD)
    np.testing.assert_allclose(res.G, G_cf, atol=TOL_AD)
    np.testing.assert_allclose(res.H, H_cf, atol=TOL_AD)
    # the closed-form chain gives the same KICs through the same interface
    chain_cf = FOURBAR_CF if name == "fourbar" else FIVEBAR_CF
    res_cf = jax.jit(lambda q: kic.closure_kic(chain_cf, q, p))(q)
    np.testing.assert_allclose(res_cf.G, res.G, atol=TOL_AD)
    np.testing.assert_allclose(res_cf.H, res.H, atol=TOL_AD)


@pytest.mark.parametrize("name", list(CASES))
def test_derivatives_vs_finite_differences(name):
    chain, _, p, cf, q = CASES[name]
    guess = _guess(cf, q, p)
    fx = jax.jit(lambda q: closure.solve(chain, q, p, guess=guess).x)
    res = jax.jit(lambda q: kic.closure_kic(chain, q, p, guess=guess))(q)
    n = q.shape[0]
    G_fd = np.stack(
        [
            (fx(q + H_FD1 * np.eye(n)[j]) - fx(q - H_FD1 * np.eye(n)[j])) / (2 * H_FD1)
            for j in range(n)
        ],
        axis=1,
    )
    np.testing.assert_allclose(res.G, G_fd, atol=TOL_FD1)
    h = H_FD2
    H_fd = np.zeros((2, n, n))
    for j in range(n):
        for k in range(n):
            ej, ek = h * np.eye(n)[j], h * np.eye(n)[k]
            H_fd[:, j, k] = (
                fx(q + ej + ek) - fx(q + ej - ek) - fx(q - ej + ek) + fx(q - ej - ek)
            ) / (4 * h * h)
    np.testing.assert_allclose(res.H, H_fd, atol=TOL_FD2)


@pytest.mark.parametrize("name", list(CASES))
def test_parameter_gradients(name):
    """d x / d params through the implicit rule = autodiff of the closed form."""
    chain, _, p, cf, q = CASES[name]
    guess = _guess(cf, q, p)
    fx = lambda pp: closure.solve(chain, q, pp, guess=guess).x
    dx_dp, dx_dp_rev = jax.jit(lambda pp: (jax.jacfwd(fx)(pp), jax.jacrev(fx)(pp)))(p)
    ref = jax.jit(jax.jacfwd(lambda pp: cf(jnp.asarray(q), pp)))(p)
    np.testing.assert_allclose(dx_dp, ref, atol=TOL_AD)
    np.testing.assert_allclose(dx_dp_rev, ref, atol=TOL_AD)


def test_unreachable_returns_flag_inside_jit():
    """A four-bar that cannot close (coupler + rocker too short): converged False, finite, no raise."""
    p = jnp.array([0.3, 0.2, 0.2, 1.0])
    q = jnp.array([0.0])
    sol = jax.jit(lambda q: closure.solve(FOURBAR, q, p, guess=jnp.array([0.5, 2.0])))(q)
    assert not bool(sol.converged)
    assert np.isfinite(float(sol.residual)) and float(sol.residual) > 0.1
    assert np.all(np.isfinite(sol.x))
    res = jax.jit(lambda q: kic.closure_kic(FOURBAR, q, p, guess=jnp.array([0.5, 2.0])))(q)
    assert not bool(res.converged)
    assert np.all(np.isfinite(res.G)) and np.all(np.isfinite(res.H))
    g = jax.jit(
        jax.grad(lambda q: jnp.sum(kic.closure_kic(FOURBAR, q, p, guess=jnp.array([0.5, 2.0])).G))
    )(q)
    assert np.all(np.isfinite(g))


@pytest.mark.parametrize("name", list(CASES))
def test_jit_vmap_one_trace(name, rng):
    chain, _, p, cf, q0 = CASES[name]
    qs = q0 + 0.05 * rng.standard_normal((2, q0.shape[0]))  # vmap == loop: two suffice
    guesses = np.stack([np.asarray(_guess(cf, q, p)) for q in qs])

    def fn(q, guess):
        r = kic.closure_kic(chain, q, p, guess=guess)
        return r.x, r.G, r.H, r.converged, r.residual

    out = check_jit_vmap(fn, (qs, guesses), (0, 0))
    assert np.all(out[3])


@pytest.mark.parametrize("name", list(CASES))
def test_float32(name):
    chain, _, p, cf, q = CASES[name]
    q32 = jnp.asarray(q, jnp.float32)
    p32 = p.astype(jnp.float32)
    g32 = _guess(cf, q32, p32).astype(jnp.float32)
    res = jax.jit(lambda q: kic.closure_kic(chain, q, p32, guess=g32))(q32)
    assert res.x.dtype == jnp.float32 and res.G.dtype == jnp.float32 and res.H.dtype == jnp.float32
    assert bool(res.converged)
    ref = jax.jit(lambda q: kic.closure_kic(chain, q, p, guess=_guess(cf, q, p)))(q)
    np.testing.assert_allclose(res.x, ref.x, atol=TOL_F32)
    np.testing.assert_allclose(res.G, ref.G, atol=TOL_F32)
    np.testing.assert_allclose(res.H, ref.H, atol=10 * TOL_F32)


def test_tree_coordinates_order():
    chain = closure.ClosedChain(FOURBAR.residual, n_q=1, n_x=2, independent=(1,))
    phi = closure.tree_coordinates(chain, jnp.array([5.0]), jnp.array([1.0, 2.0]))
    np.testing.assert_array_equal(phi, [1.0, 5.0, 2.0])
    assert chain.dependent == (0, 2)


def test_value_errors():
    p = FOURBAR_PARAMS
    with pytest.raises(ValueError, match="q must have shape"):
        closure.solve(FOURBAR, jnp.zeros(2), p)
    with pytest.raises(ValueError, match="guess must have shape"):
        closure.solve(FOURBAR, jnp.zeros(1), p, guess=jnp.zeros(3))
    with pytest.raises(ValueError, match="n_q and n_x"):
        closure.ClosedChain(FOURBAR.residual, n_q=0, n_x=2)
    with pytest.raises(ValueError, match="independent"):
        closure.ClosedChain(FOURBAR.residual, n_q=1, n_x=2, independent=(3,))
    with pytest.raises(ValueError, match="n_steps"):
        closure.ClosedChain(FOURBAR.residual, n_q=1, n_x=2, n_steps=-1)
    bad = closure.ClosedChain(lambda q, x, p: jnp.zeros(3), n_q=1, n_x=2)
    with pytest.raises(ValueError, match="residual must return shape"):
        closure.solve(bad, jnp.zeros(1), p)
    with pytest.raises(ValueError, match="chain must be"):
        closure.solve("fourbar", jnp.zeros(1), p)


# ----------------------------------------------------------------------------- closure.newton


def _sqrt_residual(q, x, p):
    """x_i^2 = p q_i: closed form x = sqrt(p q) on the positive branch."""
    return x * x - p * q


def _sqrt_closed(q, p):
    return jnp.sqrt(p * q)


Q_SQRT = np.array([0.7, 1.9, 3.1])
P_SQRT = 1.3


def _sqrt_jacobian(q, x, p):
    """The closed form of Phi_x = diag(2 x)."""
    return jnp.diag(2.0 * x)


def _newton_sqrt(q, p, **kw):
    kw.setdefault("n_steps", 30)
    return closure.newton(_sqrt_residual, q, jnp.ones(3), p, **kw)


def test_generic_newton_converged_flag_and_residual():
    @jax.jit
    def run(q):
        return _newton_sqrt(q, P_SQRT), _newton_sqrt(q, -1.0), _newton_sqrt(q, -1.0, ord=jnp.inf)

    sol, bad, inf = run(Q_SQRT)
    assert bool(sol.converged)
    assert float(sol.residual) < TOL_SOLVE
    np.testing.assert_allclose(sol.x, _sqrt_closed(Q_SQRT, P_SQRT), atol=TOL_SOLVE)
    # x^2 = -q has no real root: converged False, finite values, residual reported
    assert not bool(bad.converged)
    assert np.all(np.isfinite(bad.x)) and float(bad.residual) > 0.5
    # the max-norm variant reports max |r_i|
    r = _sqrt_residual(Q_SQRT, inf.x, -1.0)
    np.testing.assert_allclose(float(inf.residual), np.max(np.abs(r)), rtol=1e-15)


def test_generic_newton_implicit_derivatives():
    """jacfwd / jacrev / hessian (q) and jacfwd (p) of the solve = autodiff of the closed form
    = central finite differences; none of it goes through the iterations."""
    q = jnp.asarray(Q_SQRT)

    def f(q, p):
        return _newton_sqrt(q, p).x

    def f_an(q, p):  # the same solve with the closed-form Jacobian
        return _newton_sqrt(q, p, jacobian=_sqrt_jacobian).x

    jf, jr, hs, jp, cf, an = jax.jit(
        lambda q, p: (
            jax.jacfwd(f)(q, p),
            jax.jacrev(f)(q, p),
            jax.hessian(f)(q, p),
            jax.jacfwd(f, 1)(q, p),
            (
                jax.jacfwd(_sqrt_closed)(q, p),
                jax.hessian(_sqrt_closed)(q, p),
                jax.jacfwd(_sqrt_closed, 1)(q, p),
            ),
            (f_an(q, p), jax.hessian(f_an)(q, p)),
        )
    )(q, P_SQRT)
    np.testing.assert_allclose(an[0], _sqrt_closed(q, P_SQRT), atol=TOL_SOLVE)
    np.testing.assert_allclose(an[1], cf[1], atol=TOL_AD)
    np.testing.assert_allclose(jf, cf[0], atol=TOL_AD)
    np.testing.assert_allclose(jr, cf[0], atol=TOL_AD)
    np.testing.assert_allclose(hs, cf[1], atol=TOL_AD)
    np.testing.assert_allclose(jp, cf[2], atol=TOL_AD)
    # central differences of the solve, all 2 * (3 + 1) evaluations in one vmapped call
    e = H_FD1 * np.eye(4)
    qp = np.concatenate([np.asarray(q)[None] + e[:, :3], np.asarray(q)[None] - e[:, :3]])
    pp = P_SQRT + np.concatenate([e[:, 3], -e[:, 3]])
    xs = np.asarray(jax.jit(jax.vmap(f))(qp, pp))
    fd = (xs[:4] - xs[4:]) / (2 * H_FD1)  # (4, 3): rows d/dq_j (j < 3) and d/dp
    np.testing.assert_allclose(jf, fd[:3].T, atol=TOL_FD1)
    np.testing.assert_allclose(jp, fd[3], atol=TOL_FD1)


def _atan_res(q, x, p):
    return jnp.arctan(x - q)


def test_generic_newton_step_cap_damping_line_search_stop():
    q = jnp.asarray(Q_SQRT)
    x0 = jnp.full(3, 20.0)

    @jax.jit
    def run(q, x0):
        nw = partial(closure.newton, _sqrt_residual, q)
        q1, x1 = jnp.zeros(1), jnp.full(1, 2.0)
        return {
            "cap2": nw(x0, P_SQRT, n_steps=2, max_step=0.1),
            "capped": nw(x0, P_SQRT, n_steps=400, max_step=0.1),
            "damped": nw(x0, P_SQRT, n_steps=3, damping=10.0),
            "plain3": nw(x0, P_SQRT, n_steps=3),
            "singular": nw(jnp.zeros(3), P_SQRT, n_steps=1),
            "full": closure.newton(_atan_res, q1, x1, None, n_steps=8),
            "ls": closure.newton(_atan_res, q1, x1, None, n_steps=8, line_search=14),
            "stop12": nw(x0, P_SQRT, n_steps=12, stop_at_tol=True, tol=1e-8),
            "stop40": nw(x0, P_SQRT, n_steps=40, stop_at_tol=True, tol=1e-8),
        }

    r = run(q, x0)
    # step cap: every step moves x by at most max_step (2-norm); the cap leaves the root unchanged
    assert 0.1 < float(jnp.linalg.norm(r["cap2"].x - x0)) <= 2 * 0.1 * (1 + 1e-12)
    assert bool(r["capped"].converged)
    np.testing.assert_allclose(r["capped"].x, _sqrt_closed(q, P_SQRT), atol=TOL_SOLVE)
    # heavy damping shortens the steps (slower convergence); a singular A gives a finite step
    assert float(r["damped"].residual) > float(r["plain3"].residual)
    assert np.all(np.isfinite(r["singular"].x))
    # line search: full Newton on arctan(x) = 0 from x0 = 2 diverges, backtracking converges
    assert not bool(r["full"].converged) and bool(r["ls"].converged)
    # stop_at_tol: the fixed-length loop returns what an early exit would, steps counted
    a, b = r["stop12"], r["stop40"]
    assert bool(a.converged) and 0 < int(a.steps) < 12 and int(a.steps) == int(b.steps)
    np.testing.assert_array_equal(a.x, b.x)
    c = jax.jit(lambda x0: closure.newton(_sqrt_residual, q, x0, P_SQRT, n_steps=int(a.steps)))(x0)
    np.testing.assert_array_equal(a.x, c.x)
    assert int(c.steps) == int(a.steps)


def _so3_res(w, R, _):
    """R e_x and the z-component of R e_y equal those of Exp(w): 3 equations for R in SO(3)."""
    Rt = spatial.exp_so3(w)
    return jnp.stack([R[1, 0] - Rt[1, 0], R[2, 0] - Rt[2, 0], R[2, 1] - Rt[2, 1]])


def _so3_retract(R, d):
    return spatial.exp_so3(d) @ R


def test_generic_newton_retract_so3():
    """Unknowns on SO(3) through a retraction; the derivative along the manifold equals
    jacfwd of the closed form Exp(w)."""

    def solve_R(w):
        return closure.newton(_so3_res, w, jnp.eye(3), None, n_steps=20, retract=_so3_retract)

    w = jnp.array([0.3, -0.5, 0.2])
    sol, J, J_cf = jax.jit(
        lambda w: (
            solve_R(w),
            jax.jacfwd(lambda w: solve_R(w).x)(w),
            jax.jacfwd(spatial.exp_so3)(w),
        )
    )(w)
    assert bool(sol.converged)
    np.testing.assert_allclose(sol.x, spatial.exp_so3(w), atol=TOL_SOLVE)
    np.testing.assert_allclose(J, J_cf, atol=TOL_AD)


def test_generic_newton_jit_vmap(rng):
    """jit(vmap) traces once and equals the jitted solve (and its derivative) per sample."""
    qs = Q_SQRT + 0.1 * rng.standard_normal((2, 3))

    def fn(q):
        s = _newton_sqrt(q, P_SQRT, n_steps=20)
        G = jax.jacfwd(lambda qq: _newton_sqrt(qq, P_SQRT, n_steps=20).x)(q)
        return s.x, s.converged, s.residual, s.steps, G

    counter = TraceCounter(fn)
    batched = jax.jit(jax.vmap(counter))
    out, again = batched(qs), batched(qs)
    assert counter.count == 1
    single = jax.jit(fn)
    for k in range(len(qs)):
        jax.tree_util.tree_map(
            lambda a, b: np.testing.assert_allclose(np.asarray(a)[k], b, atol=TOL_SOLVE),
            out,
            single(qs[k]),
        )
    jax.tree_util.tree_map(np.testing.assert_array_equal, out, again)
    assert np.all(out[1])


def test_generic_newton_value_errors():
    q, x0 = jnp.asarray(Q_SQRT), jnp.ones(3)
    with pytest.raises(ValueError, match="n_steps"):
        closure.newton(_sqrt_residual, q, x0, 1.0, n_steps=-1)
    with pytest.raises(ValueError, match="ord"):
        closure.newton(_sqrt_residual, q, x0, 1.0, ord=1)
    with pytest.raises(ValueError, match="max_step"):
        closure.newton(_sqrt_residual, q, x0, 1.0, max_step=0.0)
    with pytest.raises(ValueError, match="damping"):
        closure.newton(_sqrt_residual, q, x0, 1.0, damping=-1.0)
    with pytest.raises(ValueError, match="line_search"):
        closure.newton(_sqrt_residual, q, x0, 1.0, line_search=-2)
    with pytest.raises(ValueError, match="residual must return shape"):
        closure.newton(lambda q, x, p: x[:2], q, x0, None)
    with pytest.raises(ValueError, match="x0 must have shape"):
        closure.newton(_sqrt_residual, q, jnp.ones((3, 1)), 1.0)
