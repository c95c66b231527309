"""Rotations, Euler angles (all 24 orders, both ways, gimbal lock), spatial algebra."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jaxkin import spatial as sp
from jaxkin.testing import random_rotation
from tests.helpers import assert_close

# closed-form trigonometry in float64
TOL = 1e-12
# Euler extraction at gimbal lock goes through atan2 of entries of size ~eps: looser
TOL_SINGULAR = 1e-9

# jitted once for the module (eager op-by-op dispatch of these compiles every primitive)
_exp = jax.jit(sp.exp_so3)
_log = jax.jit(sp.log_so3)
_q2m = jax.jit(sp.quat_to_matrix)
_m2q = jax.jit(sp.matrix_to_quat)


@pytest.mark.parametrize("order", sp.EULER_ORDERS)
def test_euler_round_trip_and_scipy(order, rng):
    proper = order[0].lower() == order[2].lower()
    for _ in range(5):
        a = rng.uniform(-np.pi, np.pi, 3)
        a[1] = rng.uniform(0.1, np.pi - 0.1) if proper else rng.uniform(-1.4, 1.4)
        R = sp.euler_to_matrix(a, order)
        # scipy: upper case intrinsic, lower case extrinsic, same meaning as ours
        assert_close(R, Rotation.from_euler(order, a).as_matrix(), TOL)
        b, singular = sp.matrix_to_euler(R, order)
        assert not bool(singular)
        assert_close(b, a, TOL)


@pytest.mark.parametrize("order", sp.EULER_ORDERS)
def test_euler_gimbal_lock_branch(order, rng):
    proper = order[0].lower() == order[2].lower()
    a = rng.uniform(-1, 1, 3)
    for mid in [0.0, np.pi] if proper else [np.pi / 2, -np.pi / 2]:
        a[1] = mid
        R = sp.euler_to_matrix(a, order)
        b, singular = sp.matrix_to_euler(R, order)
        assert bool(singular)
        assert np.all(np.isfinite(b))
        assert_close(sp.euler_to_matrix(b, order), R, TOL_SINGULAR)


def test_euler_bad_order():
    with pytest.raises(ValueError, match="order"):
        sp.euler_to_matrix(np.zeros(3), "XXY")
    with pytest.raises(ValueError, match="angles"):
        sp.euler_to_matrix(np.zeros(2), "XYZ")


def test_elementary_rotations_and_rodrigues(rng):
    a = 0.7
    for k, f in enumerate((sp.rotx, sp.roty, sp.rotz)):
        e = np.zeros(3)
        e[k] = 1
        assert_close(f(a), sp.rot_axis(e, a), TOL)
        assert_close(f(a), Rotation.from_rotvec(e * a).as_matrix(), TOL)
    w = rng.normal(size=3)
    assert_close(_exp(w), Rotation.from_rotvec(w).as_matrix(), TOL)
    assert_close(_log(_exp(w)), w if np.linalg.norm(w) < np.pi else w, 1e-10)
    # exp near zero: finite gradient
    g = jax.jit(jax.jacfwd(sp.exp_so3))(jnp.zeros(3))
    assert np.all(np.isfinite(g))
    for _ in range(5):
        R = random_rotation(rng)
        assert_close(_q2m(_m2q(R)), R, TOL)
        assert_close(_exp(_log(R)), R, 1e-9)


def test_spatial_transforms_consistent(rng):
    E = random_rotation(rng)
    r = rng.normal(size=3)
    v = rng.normal(size=6)
    f = rng.normal(size=6)
    X = sp.plux(E, r)
    assert_close(sp.transform_motion(E, r, v), X @ v, TOL)
    assert_close(sp.transform_force(E, r, f), np.linalg.inv(X).T @ f, 1e-11)
    # power is invariant
    assert abs((X @ v) @ sp.transform_force(E, r, f) - v @ f) < 1e-11
    E2, r2 = sp.inv_plux(X)
    assert_close(E2, E, TOL)
    assert_close(r2, r, 1e-11)
    # crm / crf duality and the Jacobi-like identity crm(v) v = 0
    assert_close(sp.crf(v), -sp.crm(v).T, TOL)
    assert_close(sp.crm(v) @ v, np.zeros(6), TOL)
    assert_close(sp.xlt(r), sp.plux(np.eye(3), r), TOL)
    # shift_wrench: moment about r
    n2 = sp.shift_wrench(f, r)
    assert_close(n2[:3], f[:3] - np.cross(r, f[3:]), TOL)


def test_planar_algebra_matches_spatial(rng):
    th = 0.4
    r = rng.normal(size=2)
    v = rng.normal(size=3)

    # embed: planar (w_y, v_x, v_z) <-> spatial [0, w_y, 0, v_x, 0, v_z]
    def emb(p):
        return np.array([0, p[0], 0, p[1], 0, p[2]])

    E = np.asarray(sp.roty(th)).T
    X6 = sp.plux(E, np.array([r[0], 0, r[1]]))
    X3 = sp.planar_plux(th, r)
    assert_close(emb(X3 @ v), X6 @ emb(v), TOL)
    m = rng.normal(size=3)
    assert_close(emb(sp.planar_crm(v) @ m), sp.crm(emb(v)) @ emb(m), TOL)


def test_safe_helpers_gradients():
    g = jax.jit(jax.grad(sp.safe_norm))(jnp.zeros(3))
    assert np.all(np.isfinite(g))
    assert float(sp.safe_div(1.0, 0.0)) == 0.0
    assert np.isfinite(jax.jit(jax.grad(lambda b: sp.safe_div(1.0, b)))(0.0))
