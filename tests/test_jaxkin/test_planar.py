"""The planar recursion (``Model.from_tree(planar=True)``): rnea and joint_wrenches of a tree that
moves in the x-z plane, against the 3-D recursion of the same model and against Pinocchio, under
jit, vmap, jvp, grad and float32; the build-time checks of the declaration."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin as jk
from tests.helpers import TraceCounter, assert_close

# the planar and the 3-D recursions sum the same terms in other orders: float64 round-off on
# torques of O(10-100) N m
TOL_PLANAR_ABS = 1e-11
# float32 against float64, relative to the largest torque
TOL_F32_REL = 1e-4
# Pinocchio's RNEA of the same tree (float64)
TOL_PIN_ABS = 1e-9


def planar_tree(seed, nb, parents=None, armature=False):
    """A random tree of revolute joints about +-y, origins, COMs and gravity in the x-z plane,
    inertias with I_xz (a body-frame tensor rotated about y), and its 3-D twin."""
    rng = np.random.default_rng(seed)
    if parents is None:
        parents = [-1] + [int(rng.integers(0, i)) for i in range(1, nb)]
    joints, bodies = [], []
    for i in range(nb):
        sign = 1.0 if rng.uniform() < 0.5 else -1.0
        o = rng.normal(size=3) * 0.4
        o[1] = 0.0
        joints.append(jk.Joint("revolute", (0.0, sign, 0.0), parents[i], origin=o))
        c = rng.normal(size=3) * 0.2
        c[1] = 0.0
        a = rng.uniform(0, np.pi)
        Ry = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
        inertia = Ry @ np.diag(rng.uniform(0.01, 0.3, 3)) @ Ry.T
        mass = 0.0 if (i == 0 and nb > 2) else float(rng.uniform(0.5, 8.0))
        bodies.append(jk.Body(mass, com=c, inertia=inertia))
    g = (float(rng.normal()), 0.0, -9.81)
    arm = rng.uniform(0, 0.1, nb) if armature else None
    m = jk.Model.from_tree(joints, bodies, gravity=g, planar=True, armature=arm)
    return m, dataclasses.replace(m, planar=False)


def _states(seed, n, nb):
    rng = np.random.default_rng(seed)
    return tuple(jnp.asarray(rng.normal(size=(n, nb)) * s) for s in (1.5, 2.0, 5.0))


@pytest.mark.parametrize("nb", [1, 2, 3, 4, 6, 9])
def test_planar_equals_the_3d_recursion(nb):
    m, m3 = planar_tree(nb, nb, armature=nb == 4)
    assert m.planar and not m3.planar
    Q, QD, QDD = _states(nb, 5, nb)
    for q, qd, qdd in zip(Q, QD, QDD):
        assert_close(jk.rnea(m, q, qd, qdd), jk.rnea(m3, q, qd, qdd), atol=TOL_PLANAR_ABS)
        W, W3 = jk.joint_wrenches(m, q, qd, qdd), jk.joint_wrenches(m3, q, qd, qdd)
        assert W.shape == (nb, 6)
        assert_close(W, W3, atol=TOL_PLANAR_ABS)
    # a serial chain too (the landing's chains are serial)
    m, m3 = planar_tree(nb + 100, nb, parents=list(range(-1, nb - 1)))
    q, qd, qdd = (x[0] for x in _states(nb + 100, 1, nb))
    assert_close(jk.joint_wrenches(m, q, qd, qdd), jk.joint_wrenches(m3, q, qd, qdd), atol=1e-11)


def test_planar_against_pinocchio():
    pin = pytest.importorskip("pinocchio")
    del pin
    from experiments import peers

    for nb in (3, 5):
        m, _ = planar_tree(10 + nb, nb)
        pm = peers.to_pinocchio(m)
        Q, QD, QDD = _states(20 + nb, 3, nb)
        for q, qd, qdd in zip(Q, QD, QDD):
            ref = peers.pinocchio_rnea(pm, np.asarray(q), np.asarray(qd), np.asarray(qdd))
            assert_close(jk.rnea(m, q, qd, qdd), ref, atol=TOL_PIN_ABS)


def test_planar_transforms_jit_vmap_jvp_grad_float32():
    nb = 4
    m, m3 = planar_tree(7, nb)
    Q, QD, QDD = _states(7, 16, nb)
    counted = TraceCounter(lambda q, qd, qdd: jk.joint_wrenches(m, q, qd, qdd))
    f = jax.jit(jax.vmap(counted))
    W = f(Q, QD, QDD)
    f(Q + 0.1, QD, QDD)
    assert counted.count == 1  # one compile for the batch
    for k in (0, 7, 15):  # vmap = loop = the 3-D recursion
        assert_close(W[k], jk.joint_wrenches(m3, Q[k], QD[k], QDD[k]), atol=TOL_PLANAR_ABS)
    # forward and reverse derivatives through the planar recursion equal the 3-D ones
    q, qd, qdd = Q[3], QD[3], QDD[3]
    e = jnp.asarray(np.random.default_rng(1).normal(size=nb))
    t = jax.jvp(lambda x: jk.rnea(m, x, qd, qdd), (q,), (e,))[1]
    t3 = jax.jvp(lambda x: jk.rnea(m3, x, qd, qdd), (q,), (e,))[1]
    assert_close(t, t3, atol=1e-10)
    g = jax.grad(lambda x, v: jnp.sum(jk.joint_wrenches(m, x, v, qdd) ** 2), (0, 1))(q, qd)
    g3 = jax.grad(lambda x, v: jnp.sum(jk.joint_wrenches(m3, x, v, qdd) ** 2), (0, 1))(q, qd)
    scale = float(jnp.max(jnp.abs(g3[0])))
    assert_close(g[0], g3[0], atol=1e-10 * scale)
    assert_close(g[1], g3[1], atol=1e-10 * scale)
    # design gradient: the mass of body 2 (every design number stays a leaf)
    gm = jax.grad(lambda mm: jnp.sum(jk.rnea(mm, q, qd, qdd)))(m)
    gm3 = jax.grad(lambda mm: jnp.sum(jk.rnea(mm, q, qd, qdd)))(m3)
    assert_close(gm.mass, gm3.mass, atol=1e-10)
    assert_close(gm.origin[:, [0, 2]], gm3.origin[:, [0, 2]], atol=1e-10)
    # float32
    m32 = jax.tree_util.tree_map(lambda x: x.astype(jnp.float32), m)
    tau32 = jk.rnea(m32, q.astype(jnp.float32), qd.astype(jnp.float32), qdd.astype(jnp.float32))
    tau64 = jk.rnea(m3, q, qd, qdd)
    assert tau32.dtype == jnp.float32
    assert_close(tau32, tau64, atol=TOL_F32_REL * float(jnp.max(jnp.abs(tau64))))


def test_planar_model_built_inside_jit_and_external_forces():
    """Traced values are taken as declared; f_ext takes the 3-D path (same result)."""
    nb = 3
    m, m3 = planar_tree(3, nb)
    q, qd, qdd = (x[0] for x in _states(3, 1, nb))

    def build(L):
        joints = [
            jk.Joint("revolute", (0.0, -1.0, 0.0), i - 1, origin=jnp.stack([L, 0.0 * L, 0.1 * L]))
            for i in range(nb)
        ]
        bodies = [jk.Body(2.0 + i, com=jnp.stack([0.5 * L, 0.0 * L, 0.0 * L])) for i in range(nb)]
        return jk.Model.from_tree(joints, bodies, planar=True)

    tau = jax.jit(lambda L: jk.rnea(build(L), q, qd, qdd))(0.4)
    ref = jk.rnea(dataclasses.replace(build(0.4), planar=False), q, qd, qdd)
    assert_close(tau, ref, atol=TOL_PLANAR_ABS)
    fx = jnp.asarray(np.random.default_rng(5).normal(size=(nb, 6)))
    assert_close(jk.rnea(m, q, qd, qdd, fx), jk.rnea(m3, q, qd, qdd, fx), atol=1e-12)


def test_planar_declaration_is_checked():
    y = (0.0, 1.0, 0.0)
    ok_joint = jk.Joint("revolute", y, -1, origin=(0.3, 0.0, 0.1))
    ok_body = jk.Body(1.0, com=(0.1, 0.0, 0.0), inertia=(0.1, 0.2, 0.3))
    jk.Model.from_tree([ok_joint], [ok_body], planar=True)  # accepted
    bad = [
        ([jk.Joint("revolute", (1.0, 0.0, 0.0), -1)], [ok_body], {}, "revolute about \\+-y"),
        ([jk.Joint("prismatic", y, -1)], [ok_body], {}, "joints\\[0\\] is prismatic"),
        ([jk.Joint("revolute", y, -1, origin=(0.0, 0.2, 0.0))], [ok_body], {}, "origin with y = 0"),
        ([ok_joint], [jk.Body(1.0, com=(0.0, 0.1, 0.0))], {}, "com with y = 0"),
        (
            [ok_joint],
            [jk.Body(1.0, inertia=np.array([[1, 0.1, 0], [0.1, 1, 0], [0, 0, 1.0]]))],
            {},
            "I_xy = I_yz = 0",
        ),
        ([ok_joint], [ok_body], {"gravity": (0.0, -9.81, 0.0)}, "g_y = 0"),
        ([ok_joint], [ok_body], {"exploit_structure": False}, "exploit_structure=True"),
        (
            [jk.Joint("revolute", y, -1, rotation=np.eye(3)[[1, 0, 2]] * [1, -1, 1])],
            [ok_body],
            {},
            "placement rotation",
        ),
    ]
    for joints, bodies, kw, msg in bad:
        with pytest.raises(ValueError, match=msg):
            jk.Model.from_tree(joints, bodies, planar=True, **kw)
    with pytest.raises(ValueError, match="planar must be True or False"):
        jk.Model.from_tree([ok_joint], [ok_body], planar="yes")
