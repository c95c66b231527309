"""impact.joint_impulses: the impulsive Newton-Euler pass closes, free joints carry no moment,
locked joints carry the locked impulse, S is the linear map, and it agrees with a hand recursion."""

import jax.numpy as jnp
import numpy as np
import pytest

import impact
import jaxkin as jk
from jaxkin.mechanisms import landing_body as lb
from jaxkin.testing import random_tree
from tests.helpers import TOL_F64, assert_close

# impulses of O(100) N s through four bodies: float64 round-off with margin
TOL_CLOSURE = 1e-9
V_DROP = float(np.sqrt(2 * 9.81))


def _impact(locked, name="bent", contact="frictionless"):
    d = lb.Design.paper()
    q = lb.posture(d, name)
    M, J = lb.mass_matrix(d, q), lb.toe_jacobian(d, q)
    qd = jnp.array([0.0, -V_DROP, 0.0, 0.0, 0.0, 0.0])
    r = impact.contact_impulse(M, J, qd, contact=contact, locked=locked, mu=10.0)
    P3 = jnp.array([r.impulse[0], 0.0, r.impulse[1]])
    toe = (float(d.length[3]), 0.0, 0.0)
    W, S = impact.joint_impulses(lb.build(d), q, r.dqd, 5, P3, toe, locked=locked)
    return d, q, r, P3, W, S


@pytest.mark.parametrize("contact", ["frictionless", "sticking"])
@pytest.mark.parametrize("locked", [None, lb.ACTUATED])
def test_newton_euler_closes_and_free_joints_carry_no_moment(locked, contact):
    d, q, r, P3, W, S = _impact(locked, contact=contact)
    # the floating base: nothing holds the top point, so the pass closes to round-off
    assert_close(W[:3], np.zeros((3, 6)), atol=TOL_CLOSURE)
    moments = -np.asarray(W[3:, 1])  # CCW impulsive moment about each actuated joint's axis
    if locked is None:
        assert_close(moments, 0.0, atol=TOL_CLOSURE)
    else:
        assert np.all(np.abs(moments) > 1e-3)
        assert_close(moments, np.asarray(r.locked_impulse)[3:], atol=TOL_CLOSURE)
    # S is dF/dP: F = S P
    assert_close(jnp.einsum("ijk,k->ij", S, P3), W, atol=TOL_CLOSURE)


def test_matches_a_hand_newton_euler_recursion_from_the_free_end():
    """Spec section 4: m_ub dv_ub = P_hip, ..., m_ft dv_ft = P - P_ankle (closure)."""
    d, q, r, P3, W, _ = _impact(lb.ACTUATED)
    model = lb.build(d)
    R, p = jk.forward_kinematics(model, q)
    V = jk.body_velocities(model, q, r.dqd)
    dv = [
        np.asarray(V[i][3:] + jnp.cross(V[i][:3], p[i] + R[i] @ model.com[i]))[[0, 2]]
        for i in range(2, 6)
    ]
    m = np.asarray(d.mass)
    P_hip = m[0] * dv[0]
    P_knee = P_hip + m[1] * dv[1]
    P_ankle = P_knee + m[2] * dv[2]
    closure = P_ankle + m[3] * dv[3]
    assert_close(closure, np.asarray(r.impulse), atol=TOL_CLOSURE)
    # the jk pass gives parent -> child; the spec's P_j is ground side -> body side = minus it
    for j, Pj in zip((3, 4, 5), (P_hip, P_knee, P_ankle)):
        assert_close(np.asarray(W[j])[[3, 5]], -Pj, atol=TOL_CLOSURE)


def test_source_reduced_impulse_does_not_close():
    """With the source's reduced W the impulse is not the momentum change of the computed jump:
    the pass then leaves a residual at the floating base."""
    d = lb.Design.paper()
    q = lb.posture(d, "bent")
    M, J = lb.mass_matrix(d, q), lb.toe_jacobian(d, q)
    qd = jnp.array([0.0, -V_DROP, 0.0, 0.0, 0.0, 0.0])
    r_src = impact.contact_impulse(M, J, qd, variant="source_reduced", passive=lb.PASSIVE)
    r_full = impact.contact_impulse(M, J, qd)
    # the source's impulse applied with the true (full) velocity jump of the restitution law
    P3 = jnp.array([r_src.impulse[0], 0.0, r_src.impulse[1]])
    W, _ = impact.joint_impulses(lb.build(d), q, r_full.dqd, 5, P3, (0.2, 0.0, 0.0))
    assert float(jnp.max(jnp.abs(W[:3]))) > 1e-2


def test_generic_tree_wrench_impulse(rng):
    """A random fixed-base tree: the root joint's impulse balances the momentum jump."""
    model = random_tree(3, 4)
    q = jnp.asarray(rng.normal(size=4))
    M = jk.mass_matrix(model, q)
    body = 3
    Jv = jk.point_jacobian(model, q, body, (0.1, 0.0, 0.0))
    P = jnp.asarray(rng.normal(size=3))
    dqd = jnp.linalg.solve(M, Jv.T @ P)
    W, S = impact.joint_impulses(model, q, dqd, body, P, (0.1, 0.0, 0.0))
    # moment about each joint axis equals the generalized impulse M dqd - J^T P = 0
    _, _, s = jk.joint_frames(model, q)
    tau = np.array(
        [
            float(jnp.dot(s[i], W[i, :3]))
            if model.kinds[i] == "revolute"
            else float(jnp.dot(s[i], W[i, 3:]))
            for i in range(4)
        ]
    )
    assert_close(tau, 0.0, atol=TOL_F64)
    assert_close(jnp.einsum("ijk,k->ij", S, P), W, atol=TOL_F64)


def test_bad_inputs():
    d = lb.Design.paper()
    q = lb.posture(d, "bent")
    with pytest.raises(ValueError, match="contact_impulse"):
        impact.joint_impulses(lb.build(d), q, jnp.zeros(6), 5, jnp.zeros(2))
    with pytest.raises(ValueError, match="contact_body"):
        impact.joint_impulses(lb.build(d), q, jnp.zeros(6), 7, jnp.zeros(3))
    with pytest.raises(ValueError, match="dqd"):
        impact.joint_impulses(lb.build(d), q, jnp.zeros(5), 5, jnp.zeros(3))
