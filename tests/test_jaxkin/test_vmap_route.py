"""jax.vmap of jk.rnea / jk.mass_matrix routes to jaxkin.batched (custom_vmap), and every
transform around it gives the reference recursion's numbers."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin as jk
from jaxkin import batched, dynamics
from jaxkin.testing import random_tree
from tests.test_jaxkin.test_batched import _ball_free_states, _ball_free_tree
from tests.test_jaxkin.test_planar import planar_tree

# the kernel against the one-state recursion: both float64, another operation order on O(10)
# torques (the bar, relative to the torque scale)
TOL_SAME_REL = 1e-12
# float32 kernel against the float32 recursion (the bar)
TOL_F32_REL = 1e-5
# derivatives take the reference path under both settings: the same operations
TOL_DERIV_REL = 1e-12


@pytest.fixture
def route(monkeypatch):
    """Route every batch (tests use small ones) and count the kernel's calls (one per trace)."""
    calls = {"rnea": 0, "mass": 0, "wrench": 0}
    rnea_b, mass_b = dynamics._rnea_batched, dynamics._mass_matrix_batched
    wrench_b = dynamics._joint_wrenches_batched

    def counted_rnea(*a):
        calls["rnea"] += 1
        return rnea_b(*a)

    def counted_mass(*a):
        calls["mass"] += 1
        return mass_b(*a)

    def counted_wrench(*a):
        calls["wrench"] += 1
        return wrench_b(*a)

    monkeypatch.setattr(dynamics, "ROUTE_MIN_BATCH", 1)
    monkeypatch.setattr(dynamics, "_joint_wrenches_batched", counted_wrench)
    monkeypatch.setattr(dynamics, "_rnea_batched", counted_rnea)
    monkeypatch.setattr(dynamics, "_mass_matrix_batched", counted_mass)
    return calls


def _unrouted(fn, *args):
    old = dynamics.ROUTE_VMAP
    dynamics.ROUTE_VMAP = False
    try:
        return np.asarray(fn(*args))
    finally:
        dynamics.ROUTE_VMAP = old


def _same(got, ref, rel=TOL_SAME_REL):
    got, ref = np.asarray(got), np.asarray(ref)
    assert got.shape == ref.shape and got.dtype == ref.dtype
    scale = max(1.0, float(np.abs(ref).max()))
    np.testing.assert_allclose(got, ref, rtol=0, atol=rel * scale)


def _chain():
    return random_tree(3, 4, chain=True)  # routing does not depend on size


def _states(model, n, seed=0):
    rng = np.random.default_rng(seed)
    return tuple(rng.normal(size=(n, model.nv)) for _ in range(3))


def test_vmap_routes_and_equals_the_recursion(route):
    model = _chain()
    Q, QD, QDD = _states(model, 37, 1)  # not a multiple of the kernel's chunk: padding
    f = jax.jit(jax.vmap(lambda a, b, c: jk.rnea(model, a, b, c)))
    got = f(Q, QD, QDD)
    assert route["rnea"] == 1
    _same(got, _unrouted(f, Q, QD, QDD))
    # one more call of the same shape: no new trace
    f(Q + 0.1, QD, QDD)
    assert route["rnea"] == 1
    # a float32 model and states: float32 out, at the float32 bar
    m32 = model.astype(jnp.float32)
    g = jax.jit(jax.vmap(lambda a, b, c: jk.rnea(m32, a, b, c)))
    Q32, QD32, QDD32 = (x.astype(np.float32) for x in (Q, QD, QDD))
    out32 = g(Q32, QD32, QDD32)
    assert out32.dtype == jnp.float32 and route["rnea"] == 2
    _same(out32, _unrouted(g, Q32, QD32, QDD32), TOL_F32_REL)
    # float32 states with the float64 model compute in float64, as the recursion does
    out = jax.vmap(lambda a, b, c: jk.rnea(model, a, b, c))(Q32, QD32, QDD32)
    assert out.dtype == jnp.float64


def test_unbatched_arguments_external_forces_and_ints(route):
    model = _chain()
    Q, QD, QDD = _states(model, 12, 2)
    F = np.random.default_rng(2).normal(size=(12, model.nb, 6))

    def shared_qd(a, c, f):
        return jk.rnea(model, a, QD[0], c, f)

    got = jax.vmap(shared_qd)(Q, QDD, F)
    assert route["rnea"] == 1
    _same(got, _unrouted(jax.vmap(shared_qd), Q, QDD, F))
    # integer joint values run in the model's float dtype, as the recursion
    Qi = np.round(Q).astype(np.int32)
    h = jax.vmap(lambda a: jk.rnea(model, a, QD[0], QDD[0]))
    got = h(Qi)
    assert got.dtype == jnp.float64
    _same(got, _unrouted(h, Qi))


def test_derivatives_take_the_reference_path(route):
    model = _chain()
    Q, QD, QDD = _states(model, 6, 3)
    W = np.random.default_rng(3).normal(size=(6, model.nv))

    def loss(q):
        return jnp.sum(W * jax.vmap(lambda a, b, c: jk.rnea(model, a, b, c))(q, QD, QDD))

    _same(jax.grad(loss)(Q), _unrouted(jax.grad(loss), Q), TOL_DERIV_REL)
    jf = jax.vmap(jax.jacfwd(lambda a, b, c: jk.rnea(model, a, b, c)))
    _same(jf(Q, QD, QDD), _unrouted(jf, Q, QD, QDD), TOL_DERIV_REL)
    jv = jax.vmap(lambda a, t: jax.jvp(lambda x: jk.rnea(model, x, QD[0], QDD[0]), (a,), (t,)))
    p, t = jv(Q, W)
    p0, t0 = _unrouted(lambda *a: jv(*a)[0], Q, W), _unrouted(lambda *a: jv(*a)[1], Q, W)
    _same(p, p0)
    _same(t, t0, TOL_DERIV_REL)


def test_nested_vmap_traced_and_batched_models(route):
    model = _chain()
    Q, QD, QDD = _states(model, 20, 4)
    ref = _unrouted(jax.vmap(lambda a, b, c: jk.rnea(model, a, b, c)), Q, QD, QDD)
    # vmap of vmap: the inner batch is routed, the outer one batches the kernel generically
    nested = jax.vmap(jax.vmap(lambda a, b, c: jk.rnea(model, a, b, c)))
    got = nested(*(x.reshape(4, 5, -1) for x in (Q, QD, QDD)))
    _same(got.reshape(20, -1), ref)
    n_routed = route["rnea"]
    # a model passed into jit is traced: nothing folds, the generic batching, same torques
    f = jax.jit(jax.vmap(jk.rnea, in_axes=(None, 0, 0, 0)))
    _same(f(model, Q, QD, QDD), ref)
    # a batch of designs (the model vmapped): the generic batching
    designs = jax.tree_util.tree_map(lambda x: jnp.stack([x] * 20), model)
    got = jax.vmap(jk.rnea)(designs, Q, QD, QDD)
    _same(got, ref)
    assert route["rnea"] == n_routed


def test_below_the_threshold_and_switched_off(route, monkeypatch):
    model = _chain()
    Q, QD, QDD = _states(model, 8, 5)
    monkeypatch.setattr(dynamics, "ROUTE_MIN_BATCH", 9)
    jax.vmap(lambda a, b, c: jk.rnea(model, a, b, c))(Q, QD, QDD)
    assert route["rnea"] == 0
    monkeypatch.setattr(dynamics, "ROUTE_MIN_BATCH", 8)
    jax.vmap(lambda a, b, c: jk.rnea(model, a, b, c))(Q, QD, QDD)
    assert route["rnea"] == 1
    monkeypatch.setattr(dynamics, "ROUTE_VMAP", False)
    jax.vmap(lambda a, b, c: jk.rnea(model, a, b, c))(Q, QD, QDD)
    assert route["rnea"] == 1
    # one state is never routed (the reference recursion, one compilation of its own)
    jk.rnea(model, Q[0], QD[0], QDD[0])
    assert route["rnea"] == 1


def test_ball_free_tree_and_mass_matrix(route):
    model = _ball_free_tree(7, ("free", "ball", "revolute"))
    Q, QD, QDD = _ball_free_states(model, 10, 5)
    f = jax.vmap(lambda a, b, c: jk.rnea(model, a, b, c))
    _same(f(Q, QD, QDD), _unrouted(f, Q, QD, QDD))
    m = jax.vmap(lambda a: jk.mass_matrix(model, a))
    _same(m(Q), _unrouted(m, Q))
    assert route["rnea"] == 1 and route["mass"] == 1
    # the mass matrix's gradient (reference path) through the routed primal
    g = jax.grad(lambda q: jnp.sum(jax.vmap(lambda a: jk.mass_matrix(model, a))(q) ** 2))
    _same(g(Q), _unrouted(g, Q), TOL_DERIV_REL)


def test_joint_wrenches_route_and_equal_the_recursion(route):
    """batched.joint_wrenches (the kernel's inward pass keeping the whole wrench) equals the
    reference on a chain with external forces, a ball/free tree (float64) and a planar model
    (float32)."""
    model = _chain()
    Q, QD, QDD = _states(model, 11, 7)
    F = np.random.default_rng(7).normal(size=(11, model.nb, 6))
    w = jax.vmap(lambda a, b, c, e: jk.joint_wrenches(model, a, b, c, e))
    got = w(Q, QD, QDD, F)
    assert got.shape == (11, model.nb, 6) and route["wrench"] == 1
    _same(got, _unrouted(w, Q, QD, QDD, F))
    bf = _ball_free_tree(7, ("free", "ball", "revolute"))
    Qb, QDb, QDDb = _ball_free_states(bf, 9, 7)
    wb = jax.vmap(lambda a, b, c: jk.joint_wrenches(bf, a, b, c))
    _same(wb(Qb, QDb, QDDb), _unrouted(wb, Qb, QDb, QDDb))
    assert route["wrench"] == 2
    # a planar model (its reference is the scalar recursion) in float32, the public function
    pm = planar_tree(3, 3)[0].astype(jnp.float32)
    Xp = [x.astype(np.float32) for x in _states(pm, 9, 8)]
    out32 = batched.joint_wrenches(pm, *Xp, chunk=4)
    assert out32.dtype == jnp.float32
    w32 = jax.vmap(lambda a, b, c: dynamics._joint_wrenches(pm, a, b, c))
    _same(out32, w32(*Xp), TOL_F32_REL)


def test_bad_input_is_named_on_the_routed_path(route):
    model = _chain()
    Q, QD, QDD = _states(model, 4, 6)
    with pytest.raises(ValueError, match="qd"):
        jax.vmap(lambda a, b, c: jk.rnea(model, a, b, c))(Q, QD[:, :-1], QDD)
    with pytest.raises(ValueError, match="model"):
        jax.vmap(lambda a, b, c: jk.rnea("not a model", a, b, c))(Q, QD, QDD)


def test_one_state_column_kernel():
    """batched.rnea / joint_wrenches on one state (the scalar column recursion, what a
    controller calls per step) equal the one-state recursion, jitted once, f64 and f32."""
    model = _chain()
    Q, QD, QDD = _states(model, 2, 9)
    F = np.random.default_rng(9).normal(size=(model.nb, 6))
    traces = []

    def fast(a, b, c, e):
        traces.append(1)
        return batched.rnea(model, a, b, c, e), batched.joint_wrenches(model, a, b, c, e)

    f = jax.jit(fast)
    for k in range(2):
        tau, W = f(Q[k], QD[k], QDD[k], F)
        assert tau.shape == (model.nv,) and W.shape == (model.nb, 6)
        _same(tau, dynamics._rnea(model, Q[k], QD[k], QDD[k], F))
        _same(W, dynamics._joint_wrenches(model, Q[k], QD[k], QDD[k], F))
    assert len(traces) == 1
    m32 = model.astype(jnp.float32)
    x32 = [x[0].astype(np.float32) for x in (Q, QD, QDD)]
    t32 = batched.rnea(m32, *x32)
    assert t32.dtype == jnp.float32
    _same(t32, dynamics._rnea(m32, *x32), TOL_F32_REL)
    with pytest.raises(ValueError, match=r"QD must have shape \(nv,\)"):
        batched.rnea(model, Q[0], QD, QDD[0])
    with pytest.raises(ValueError, match=r"f_ext must have shape \(4, 6\)"):
        batched.rnea(model, Q[0], QD[0], QDD[0], F[None])
