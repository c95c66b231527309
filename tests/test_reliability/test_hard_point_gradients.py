"""Gradients stay finite at the hard points: identity quaternions, zero velocities, contact at
zero normal velocity, a straight elbow, the ends of the smoothing spline.

Each test differentiates (jax.grad / jax.jacfwd) through the public function at the point where a
plain formula divides by zero or takes sqrt(0) (|w| = 0 in quat_exp, |v| = 0 in quat_log, a zero
tangential impulse, a rank-deficient Jacobian), and asserts every entry is finite. The spherical
module's singular pose (D_m = 0, S1 = S3) is covered by
tests/test_mechanisms/test_spherical_module.py::test_no_nan_at_or_near_singular_pose.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin as jk
from impact import external
from jaxkin import smoothing
from jaxkin.mechanisms import landing_body as lb
from jaxkin.mechanisms import redundant_arm as ra

from .fuzz_table import _free_ball


def _all_finite(tree) -> bool:
    return all(bool(np.all(np.isfinite(np.asarray(x)))) for x in jax.tree_util.tree_leaves(tree))


def _sum(tree):
    return sum(jnp.sum(x) for x in jax.tree_util.tree_leaves(tree))


def test_ball_free_rnea_and_integrate_at_identity_quaternion():
    m = _free_ball()
    q = jk.neutral(m)  # identity quaternions, zero position
    v = jnp.zeros(m.nv)

    def f(q, qd, qdd):
        return jnp.sum(jk.rnea(m, q, qd, qdd) ** 2)

    g = jax.jit(jax.grad(f, argnums=(0, 1, 2)))(q, v, v)
    assert _all_finite(g)
    # quat_exp at w = 0 and the renormalisation: d integrate / d (q, v, dt) at v = 0
    Jq, Jv, Jdt = jax.jit(jax.jacfwd(lambda q, v, dt: jk.integrate(m, q, v, dt), (0, 1, 2)))(
        q, v, 0.01
    )
    assert _all_finite((Jq, Jv, Jdt))
    # at v = 0 the quaternion moves by q * (0, dt w / 2): the first-order identity
    np.testing.assert_allclose(Jv[3:7, 3:6], 0.005 * np.eye(4)[:, 1:], rtol=0, atol=1e-12)
    # quat_log at the identity (difference of equal configurations)
    Jd = jax.jit(jax.jacfwd(lambda q1: jk.difference(m, q, q1)))(q)
    assert _all_finite(Jd)


def test_core_rnea_at_zero_velocity():
    """d tau / d qd at qd = 0 is 2 C-like terms, 0 there for every joint kind."""
    chain = jk.Model.from_tree(
        [jk.Joint("revolute", axis=(0, 0, 1)), jk.Joint("revolute", axis=(0, 1, 0), parent=0)],
        [jk.Body(1.0, com=(0.3, 0, 0), inertia=(0.01, 0.02, 0.03)), jk.Body(0.5, com=(0, 0, 0.2))],
    )
    for m, q in ((chain, jnp.array([0.3, -0.4])), (_free_ball(), jk.neutral(_free_ball()))):
        z = jnp.zeros(m.nv)

        def tau(qd, m=m, q=q, z=z):
            return jk.rnea(m, q, qd, z)

        J, H = jax.jit(lambda z: (jax.jacfwd(tau)(z), jax.jacfwd(jax.jacfwd(tau))(z)))(z)
        assert _all_finite((J, H))
        np.testing.assert_allclose(J, 0.0, rtol=0, atol=1e-12)  # Coriolis is quadratic in qd


@pytest.mark.parametrize("contact", external.CONTACTS)
@pytest.mark.parametrize("pose", ["bent", "straight"])
def test_impact_at_zero_normal_velocity(contact, pose):
    d = lb.Design.paper()
    q = lb.posture(d, pose)
    M = lb.mass_matrix(d, q)
    J = lb.toe_jacobian(d, q)
    qd = jnp.zeros(M.shape[0])  # touching, not approaching: zero normal and tangential speed

    def f(qd, M, J):
        return _sum(external.contact_impulse(M, J, qd, contact=contact))

    g = jax.grad(f, argnums=(0, 1, 2))(qd, M, J)
    assert _all_finite(g)


@pytest.mark.parametrize("pose", ["bent", "straight"])
def test_landing_body_inverse_dynamics_at_rest(pose):
    d = lb.Design.paper()
    q = lb.posture(d, pose)  # "straight": the knee at its boundary
    z = jnp.zeros_like(q)
    g = jax.grad(lambda q, qd: jnp.sum(lb.inverse_dynamics(d, q, qd, z) ** 2), (0, 1))(q, z)
    assert _all_finite(g)


@pytest.mark.parametrize("variant", ["serial", "redundant4"])
def test_redundant_arm_with_straight_elbow(variant):
    d = ra.Design.paper(variant)
    q = jnp.array([0.4, 0.0])  # theta2 = 0: the elbow straight, the hand Jacobian singular
    g, gc = jax.jit(
        lambda q: (
            jax.jacfwd(lambda q: ra.kic(d, q))(q),
            jax.jacfwd(lambda q: ra.capacities(d, q))(q),
        )
    )(q)
    assert _all_finite((g, gc))


def test_smoothing_spline_at_its_ends():
    t = jnp.linspace(0.0, 1.0, 40)
    y = jnp.sin(3.0 * t) + 0.1 * t**2
    p = smoothing.smoothing_parameter(6.0, float(t[1] - t[0]))

    def f(y, x):
        fit = smoothing.spline_fit(t, y, p)
        return _sum(smoothing.spline_evaluate(fit, x, nder=2))

    x = jnp.array([0.0, 1.0])  # the first and last knot
    gy, gx = jax.jit(jax.grad(f, argnums=(0, 1)))(y, x)
    assert _all_finite((gy, gx))


@pytest.mark.parametrize(
    "p",
    [
        (0.0, 0.0, 0.32),  # L_m = L1 + L2: the pantograph fully stretched (workspace boundary)
        (0.16, 0.0, 0.12),  # s_1 = 0: leg 1's bar normal to its plane (singular)
    ],
)
def test_pantograph_at_boundary_and_singular_pose(p):
    from jaxkin.mechanisms import pantograph_haptic as ph

    d = ph.Design.paper()

    def f(p):
        sol = ph.ik_full(d, p, jnp.eye(3), 0)
        meas = ph.singularity_measures(d, p, jnp.eye(3), 0)
        return jnp.sum(sol.theta) + _sum(meas)

    g = jax.jit(jax.grad(f))(jnp.asarray(p))
    assert _all_finite(g), g
