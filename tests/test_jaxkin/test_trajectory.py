"""Motion profiles (jaxkin.trajectory): closed forms, end conditions, derivatives, transforms."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxkin import spatial, trajectory

# closed-form polynomials on O(1) numbers: round-off only
TOL_EXACT = 1e-12
# rate/acceleration vs numerical differentiation of the position (central, h = 1e-6)
TOL_FD = 1e-6
FD_H = 1e-6

Q0, Q1, T = -0.35, 0.35, 2.0
PROFILES = {
    "cubic": trajectory.cubic,
    "quintic": trajectory.quintic,
    "bang_bang": trajectory.bang_bang,
    "trapezoid": lambda t, q0, q1, T: trajectory.trapezoid(t, q0, q1, T, 0.1),
}


@pytest.mark.parametrize("name", list(PROFILES))
def test_end_values_hold_and_rates_match_finite_differences(name):
    f = jax.jit(PROFILES[name], static_argnums=3)
    t = jnp.array([-1.0, 0.0, T, T + 1.0])
    q, qd, qdd = f(t, Q0, Q1, T)
    np.testing.assert_allclose(q, [Q0, Q0, Q1, Q1], atol=TOL_EXACT)
    np.testing.assert_allclose(qd, 0.0, atol=TOL_EXACT)
    assert qdd[0] == 0.0 and qdd[-1] == 0.0
    # interior points away from switching times: qd and qdd are the derivatives of q
    ts = jnp.array([0.037, 0.31, 0.77, 1.23, 1.61, 1.93])
    q, qd, qdd = f(ts, Q0, Q1, T)
    qp, qdp, _ = f(ts + FD_H, Q0, Q1, T)
    qm, qdm, _ = f(ts - FD_H, Q0, Q1, T)
    np.testing.assert_allclose(qd, (qp - qm) / (2 * FD_H), atol=TOL_FD)
    np.testing.assert_allclose(qdd, (qdp - qdm) / (2 * FD_H), atol=TOL_FD)
    # and by autodiff
    dq = jax.vmap(jax.grad(lambda s: f(s, Q0, Q1, T)[0]))(ts)
    np.testing.assert_allclose(dq, qd, atol=TOL_EXACT)


def test_closed_forms_of_spec_9():
    D = Q1 - Q0
    t = jnp.linspace(0, T, 11)
    tau = t / T
    q, qd, qdd = trajectory.cubic(t, Q0, Q1, T)
    np.testing.assert_allclose(q, Q0 + D * (3 * tau**2 - 2 * tau**3), atol=TOL_EXACT)
    np.testing.assert_allclose(qdd, (6 * D / T**2) * (1 - 2 * tau), atol=TOL_EXACT)
    # bang-bang: a = 4 D / T^2, peak rate a T / 2 at T / 2
    q, qd, qdd = trajectory.bang_bang(jnp.array([0.5, 1.0, 1.5]), Q0, Q1, T)
    a = 4 * D / T**2
    np.testing.assert_allclose(q, [Q0 + a * 0.125, 0.5 * (Q0 + Q1), Q1 - a * 0.125], atol=TOL_EXACT)
    np.testing.assert_allclose(qd, [a * 0.5, a * 1.0, a * 0.5], atol=TOL_EXACT)
    np.testing.assert_allclose(qdd, [a, a, -a], atol=TOL_EXACT)
    # trapezoid: cruise rate D / (T - t_a), displacement exactly D, continuity at t_a, T - t_a
    t_a = 0.1
    v = D / (T - t_a)
    tt = jnp.array([t_a - 1e-9, t_a + 1e-9, 1.0, T - t_a - 1e-9, T - t_a + 1e-9, T])
    q, qd, qdd = trajectory.trapezoid(tt, Q0, Q1, T, t_a)
    np.testing.assert_allclose(qd[:5], v, atol=1e-6)
    np.testing.assert_allclose(np.diff(np.asarray(q))[[0, 3]], 0.0, atol=1e-8)
    assert abs(float(q[-1]) - Q1) < TOL_EXACT
    np.testing.assert_allclose(qdd[2], 0.0, atol=TOL_EXACT)
    # quintic: zero end accelerations, symmetric
    _, _, qdd = trajectory.quintic(jnp.array([0.0, T]), Q0, Q1, T)
    np.testing.assert_allclose(qdd, 0.0, atol=TOL_EXACT)


def test_quintic_with_a_start_rate():
    """From (q0, v0, 0) to (q1, rest, 0): boundary values, derivatives, the rest-to-rest case."""
    q0, q1, v0, T = 1.0, 0.5, -2.0, 0.4
    f = jax.jit(lambda t, v0: trajectory.quintic(t, q0, q1, T, v0))
    q, qd, qdd = f(jnp.array([0.0, T]), v0)
    np.testing.assert_allclose(q, [q0, q1], atol=TOL_EXACT)
    np.testing.assert_allclose(qd, [v0, 0.0], atol=TOL_EXACT)
    np.testing.assert_allclose(qdd, [0.0, 0.0], atol=1e-9)
    ts = jnp.array([0.013, 0.11, 0.2, 0.29, 0.387])
    q, qd, qdd = f(ts, v0)
    qp, qdp, _ = f(ts + FD_H, v0)
    qm, qdm, _ = f(ts - FD_H, v0)
    np.testing.assert_allclose(qd, (qp - qm) / (2 * FD_H), atol=TOL_FD)
    np.testing.assert_allclose(qdd, (qdp - qdm) / (2 * FD_H), atol=TOL_FD * 10)
    # v0 = 0 is the rest-to-rest minimum-jerk profile D (10 tau^3 - 15 tau^4 + 6 tau^5)
    tau = ts / T
    np.testing.assert_allclose(
        f(ts, 0.0)[0], q0 + (q1 - q0) * (10 * tau**3 - 15 * tau**4 + 6 * tau**5), atol=TOL_EXACT
    )
    # the displacement v0 T / 2 (the landing's phase-3 choice) is monotone
    t = jnp.linspace(0, 0.4, 101)
    _, qd, _ = trajectory.quintic(t, 0.0, -0.4, 0.4, -2.0)
    assert np.all(np.asarray(qd) <= 1e-12)


def test_trapezoid_total_displacement_by_integration():
    # integrating qd over [0, T] gives exactly D (the reason for v = D / (T - t_a))
    t = np.linspace(0, T, 200001)
    _, qd, _ = trajectory.trapezoid(jnp.asarray(t), Q0, Q1, T, 0.25)
    np.testing.assert_allclose(np.trapezoid(np.asarray(qd), t), Q1 - Q0, atol=1e-8)


@pytest.mark.parametrize("mode", trajectory.CONE_MODES)
def test_cone_angular_velocity_and_acceleration(mode):
    tilt, rate = math.radians(20), 2 * math.pi / 10
    t = jnp.array([0.0, 1.3, 4.0, 7.7])
    R, w, wd = jax.jit(trajectory.cone, static_argnums=3)(t, tilt, rate, mode)
    assert R.shape == (4, 3, 3) and w.shape == (4, 3)
    np.testing.assert_allclose(R[0], spatial.rotx(-tilt), atol=TOL_EXACT)
    # R_dot R^T = hat(omega) and omega_dot by central differences
    Rp, wp, _ = trajectory.cone(t + FD_H, tilt, rate, mode)
    Rm, wm, _ = trajectory.cone(t - FD_H, tilt, rate, mode)
    for i in range(4):
        W = ((Rp[i] - Rm[i]) / (2 * FD_H)) @ R[i].T
        np.testing.assert_allclose(spatial.unskew(W), w[i], atol=TOL_FD)
        np.testing.assert_allclose((wp[i] - wm[i]) / (2 * FD_H), wd[i], atol=TOL_FD)
    # the plate normal stays on the cone of half-angle tilt about Z
    np.testing.assert_allclose(R[:, 2, 2], math.cos(tilt), atol=TOL_EXACT)
    if mode == "precession":
        np.testing.assert_allclose(
            jnp.linalg.norm(w, axis=1), 2 * math.sin(tilt / 2) * rate, atol=TOL_EXACT
        )


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="T must be"):
        trajectory.cubic(0.0, 0.0, 1.0, -1.0)
    with pytest.raises(ValueError, match="t_a"):
        trajectory.trapezoid(0.0, 0.0, 1.0, 1.0, 0.8)
    with pytest.raises(ValueError, match="mode"):
        trajectory.cone(0.0, 0.1, 1.0, "spin")


def test_float32_and_vmap():
    t = jnp.linspace(0, T, 7, dtype=jnp.float32)
    q, qd, qdd = jax.jit(trajectory.trapezoid, static_argnums=(3, 4))(
        t, jnp.float32(Q0), jnp.float32(Q1), T, 0.1
    )
    assert q.dtype == jnp.float32
    q64, _, _ = trajectory.trapezoid(t.astype(jnp.float64), Q0, Q1, T, 0.1)
    np.testing.assert_allclose(q, q64, atol=1e-6)
    qs = jax.vmap(lambda s: trajectory.cubic(s, Q0, Q1, T)[0])(t.astype(jnp.float64))
    np.testing.assert_allclose(
        qs, trajectory.cubic(t.astype(jnp.float64), Q0, Q1, T)[0], atol=TOL_EXACT
    )
