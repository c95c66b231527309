"""jk.integrate / difference / neutral / random_configuration (MuJoCo's conventions).

Checked against MuJoCo's own mj_integratePos / mj_differentiatePos, for exact inversion
(1e-12), unit quaternions, the small-angle branches, and the transforms (jit, vmap, one trace,
float32)."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import jaxkin as jk
from jaxkin.configuration import quat_exp, quat_log, quat_mul
from jaxkin.export import to_mjcf
from tests.helpers import TOL_F32_REL, TraceCounter, assert_close, check_jit_vmap

# integrate then difference: a few products of unit quaternions, float64 round-off
TOL_INV = 1e-12


@pytest.fixture(scope="module")
def model():
    joints = [
        jk.Joint("free"),
        jk.Joint("revolute", axis=(0, 0, 1), parent=0, origin=(0.1, 0, 0)),
        jk.Joint("ball", parent=1, origin=(0, 0.2, 0)),
        jk.Joint("prismatic", axis=(1, 0, 0), parent=2),
    ]
    bodies = [jk.Body(1.0, inertia=(0.1, 0.2, 0.3)) for _ in joints]
    return jk.Model.from_tree(joints, bodies)


def test_layout_neutral_and_random(model):
    assert (model.nq, model.nv) == (13, 11)
    assert model.q_slice == ((0, 7), (7, 8), (8, 12), (12, 13))
    assert model.v_slice == ((0, 6), (6, 7), (7, 10), (10, 11))
    assert_close(jk.neutral(model), [0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0], 0.0)
    q = jk.random_configuration(model, jax.random.PRNGKey(0))
    assert q.shape == (13,)
    assert_close(jnp.linalg.norm(q[3:7]), 1.0, 1e-15)
    assert_close(jnp.linalg.norm(q[8:12]), 1.0, 1e-15)
    assert q[3] >= 0 and q[8] >= 0
    assert np.abs(np.asarray(q[:3])).max() <= 1.0 and abs(float(q[7])) <= np.pi
    # a simple model keeps q + v dt
    simple = jk.Model.from_tree([jk.Joint("revolute", axis=(0, 0, 1))], [jk.Body(1.0)])
    assert_close(jk.integrate(simple, jnp.array([0.5]), jnp.array([2.0]), 0.1), [0.7], 1e-15)
    assert_close(jk.difference(simple, jnp.array([0.5]), jnp.array([0.7])), [0.2], 1e-15)


@pytest.mark.parametrize("seed", range(3))
def test_integrate_difference_inverse_and_unit(model, seed):
    rng = np.random.default_rng(seed)
    q0 = jk.random_configuration(model, jax.random.PRNGKey(seed))
    for scale in (1.0, 1e-5, 1e-9):  # the generic and the small-angle branches
        v = rng.normal(size=model.nv) * scale
        # rotation vectors below pi (difference returns the shorter way round)
        for a, b in ((3, 6), (7, 10)):
            v[a:b] *= min(1.0, 2.5 / np.linalg.norm(v[a:b]))
        q1 = jk.integrate(model, q0, v, 1.0)
        assert_close(jnp.linalg.norm(q1[3:7]), 1.0, 1e-15)
        assert_close(jnp.linalg.norm(q1[8:12]), 1.0, 1e-15)
        assert_close(jk.difference(model, q0, q1), v, TOL_INV, what=f"scale {scale}")
    # difference then integrate reaches the other configuration (quaternions up to sign)
    q1 = jk.random_configuration(model, jax.random.PRNGKey(seed + 100))
    q2 = np.array(jk.integrate(model, q0, jk.difference(model, q0, q1)))
    q1 = np.asarray(q1)
    for a, b in ((3, 7), (8, 12)):
        q2[a:b] *= np.sign(q2[a:b] @ q1[a:b])
    assert_close(q2, q1, TOL_INV)


def test_quaternion_stays_unit_over_many_steps(model):
    rng = np.random.default_rng(0)
    q = jk.random_configuration(model, jax.random.PRNGKey(1))
    step = jax.jit(lambda q, v: jk.integrate(model, q, v, 1e-2))
    for _ in range(500):
        q = step(q, rng.normal(size=model.nv) * 10)
    assert_close(jnp.linalg.norm(q[3:7]), 1.0, 1e-14)
    assert_close(jnp.linalg.norm(q[8:12]), 1.0, 1e-14)


def test_matches_mujoco_integrate_and_differentiate(model):
    mm = mujoco.MjModel.from_xml_string(to_mjcf(model))
    rng = np.random.default_rng(3)
    q0 = np.asarray(jk.random_configuration(model, jax.random.PRNGKey(3)))
    v = rng.normal(size=model.nv)
    dt = 0.37
    qm = q0.copy()
    mujoco.mj_integratePos(mm, qm, v, dt)
    assert_close(jk.integrate(model, q0, v, dt), qm, 1e-14, what="mj_integratePos")
    vm = np.zeros(model.nv)
    mujoco.mj_differentiatePos(mm, vm, dt, q0, qm)
    assert_close(jk.difference(model, q0, qm) / dt, vm, 1e-10, what="mj_differentiatePos")


def test_quaternion_maps():
    w = jnp.array([0.3, -0.2, 0.5])
    q = quat_exp(w)
    assert_close(quat_log(q), w, 1e-15)
    assert_close(quat_log(-q), w, 1e-15)  # q and -q are one rotation
    assert_close(quat_mul(q, jnp.array([q[0], -q[1], -q[2], -q[3]])), [1, 0, 0, 0], 1e-15)
    # finite, exact first-order gradients at the identity (the small-angle branches)
    J = jax.jacfwd(quat_exp)(jnp.zeros(3))
    assert_close(J, np.vstack([np.zeros(3), 0.5 * np.eye(3)]), 1e-15)
    Jl = jax.jacfwd(quat_log)(jnp.array([1.0, 0, 0, 0]))
    assert_close(Jl, np.hstack([np.zeros((3, 1)), 2 * np.eye(3)]), 1e-15)


def test_jit_vmap_one_trace_float32(model):
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    Q0 = jax.vmap(lambda k: jk.random_configuration(model, k))(keys)
    V = np.random.default_rng(0).normal(size=(4, model.nv))
    Q1 = check_jit_vmap(lambda q, v: jk.integrate(model, q, v, 0.5), (Q0, V), (0, 0), 1e-14)
    D = check_jit_vmap(lambda a, b: jk.difference(model, a, b), (Q0, Q1), (0, 0), 1e-12)
    assert_close(D, 0.5 * V, 1e-12)
    counter = TraceCounter(lambda k: jk.random_configuration(model, k))
    f = jax.jit(jax.vmap(counter))
    f(keys), f(jax.random.split(jax.random.PRNGKey(1), 4))
    assert counter.count == 1
    m32 = model.astype(jnp.float32)
    q32 = jk.integrate(m32, Q0[0].astype(jnp.float32), V[0].astype(np.float32), 0.5)
    assert q32.dtype == jnp.float32
    assert_close(q32, Q1[0], TOL_F32_REL)
    assert_close(jk.difference(m32, Q0[0].astype(jnp.float32), q32), 0.5 * V[0], 1e-5)


def test_bad_inputs(model):
    q = jk.neutral(model)
    with pytest.raises(ValueError, match=r"q must have shape \(nq,\) = \(13,\)"):
        jk.integrate(model, q[:-1], jnp.zeros(11))
    with pytest.raises(ValueError, match=r"v must have shape \(nv,\) = \(11,\)"):
        jk.integrate(model, q, jnp.zeros(13))
    with pytest.raises(ValueError, match="dt must be a scalar"):
        jk.integrate(model, q, jnp.zeros(11), jnp.ones(2))
    with pytest.raises(ValueError, match=r"q1 must have shape \(nq,\)"):
        jk.difference(model, q, q[:-1])
    with pytest.raises(ValueError, match="angle must be > 0"):
        jk.random_configuration(model, jax.random.PRNGKey(0), angle=0.0)
