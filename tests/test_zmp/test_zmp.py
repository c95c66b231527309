"""zmp.zmp / zmp_from_wrench / stability_index: statics, the Newton-Euler identity, eq. (19)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin as jk
import zmp
from jaxkin.mechanisms import landing_body as lb
from jaxkin.testing import random_tree
from tests.helpers import TOL_F64, assert_close, check_jit_vmap


def test_static_zmp_is_the_com_projection(rng):
    model = random_tree(7, 5)
    for _ in range(3):
        q = jnp.asarray(rng.normal(size=5))
        z = jnp.zeros(5)
        _, c = jk.center_of_mass(model, q)
        assert_close(zmp.zmp(model, q, z, z), c[:2], atol=TOL_F64)
    d = lb.Design.paper()
    q = lb.posture(d, "bent")
    z6 = jnp.zeros(6)
    assert_close(zmp.zmp(lb.build(d), q, z6, z6, planar=True), lb.center_of_mass(d, q)[0])


def test_zmp_equals_the_centre_of_pressure_of_the_rnea_ground_reaction(rng):
    """Spatial: the ZMP of the motion is the COP of the wrench the world transmits to the root."""
    model = random_tree(11, 4)
    q, qd, qdd = (jnp.asarray(rng.normal(size=4)) for _ in range(3))
    W = jk.joint_wrenches(model, q, qd, qdd)  # world -> each root body, about its joint origin
    _, p, _ = jk.joint_frames(model, q)
    roots = [i for i in range(model.nb) if model.parents[i] < 0]
    F = sum(W[i, 3:] for i in roots)
    n_O = sum(W[i, :3] + jnp.cross(p[i], W[i, 3:]) for i in roots)  # about the world origin
    for h in (0.0, 0.3):
        cop = zmp.zmp_from_wrench(F, n_O, ground_height=h)
        assert_close(zmp.zmp(model, q, qd, qdd, ground_height=h), cop, atol=1e-8)


def test_planar_zmp_matches_source_eq_19(rng):
    d = lb.Design.paper()
    q = lb.posture(d, "bent")
    qd, qdd = jnp.asarray(rng.normal(size=6)), jnp.asarray(rng.normal(size=6))
    model = lb.build(d)
    m, I = np.asarray(d.mass), np.asarray(d.inertia)

    def coms(x):
        R, p = jk.forward_kinematics(model, x)
        return jnp.stack([(p[i] + R[i] @ model.com[i])[jnp.array([0, 2])] for i in range(2, 6)])

    c, v = jax.jvp(coms, (q,), (qd,))
    a = (
        jax.jvp(lambda x: jax.jvp(coms, (x,), (qd,))[1], (q,), (qd,))[1]
        + jax.jvp(coms, (q,), (qdd,))[1]
    )
    psidd = np.cumsum(np.asarray(qdd)[2:])
    c, a = np.asarray(c), np.asarray(a)
    g = 9.81
    x_ref = (
        np.sum(m * (a[:, 1] + g) * c[:, 0]) - np.sum(m * a[:, 0] * c[:, 1]) + np.sum(I * psidd)
    ) / np.sum(m * (a[:, 1] + g))
    assert_close(zmp.zmp(model, q, qd, qdd, planar=True), x_ref, atol=TOL_F64)
    # the planar wrench form agrees with the spatial one
    w = zmp.inertial_wrench(model, q, qd, qdd)
    assert_close(zmp.zmp_from_planar_wrench(w[jnp.array([3, 5])], -w[1]), x_ref, atol=TOL_F64)


def test_stability_index_values():
    assert_close(zmp.stability_index(0.1, 0.1, 0.05), 1.0)
    assert_close(zmp.stability_index(0.15, 0.1, 0.05), 0.0)
    assert_close(zmp.stability_index(0.05, 0.1, 0.05), 0.0)
    assert float(zmp.stability_index(0.2, 0.1, 0.05)) < 0


def test_transforms(rng):
    model = random_tree(5, 3)
    Q = jnp.asarray(rng.normal(size=(4, 3, 3)))
    fn = lambda x: zmp.zmp(model, x[0], x[1], x[2])
    check_jit_vmap(fn, (Q,), (0,), atol=TOL_F64)
    z32 = jax.jit(lambda x: zmp.zmp(model.astype(jnp.float32), x[0], x[1], x[2]))(
        Q[0].astype(jnp.float32)
    )
    assert z32.dtype == jnp.float32
    np.testing.assert_allclose(z32, fn(Q[0]), atol=1e-4)
    with pytest.raises(ValueError, match="q must have shape"):
        zmp.zmp(model, jnp.zeros(2), jnp.zeros(3), jnp.zeros(3))
