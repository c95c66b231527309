"""landing_body: postures, kinematics (source eq. 1-3), dynamics against a Lagrangian, chains."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin as jk
from jaxkin.mechanisms import landing_body as lb
from tests.helpers import TOL_F32_REL, TOL_F64, TOL_PEER, assert_close

# Lagrangian by autodiff vs CRBA / RNEA: both float64 round-off on O(10) numbers
TOL_LAGRANGE = 1e-9


def _toe_closed_form(design, q):
    """Source eq. (1-3) in NumPy."""
    L = np.asarray(design.length)
    psi = np.cumsum(np.asarray(q)[2:])
    return np.array(
        [q[0] + np.sum(L * np.cos(psi)), q[1] + np.sum(L * np.sin(psi)), psi[3] - np.pi]
    )


def _random_q(rng):
    return jnp.asarray(np.concatenate([rng.normal(size=2), rng.uniform(-2, 2, size=4)]))


def test_named_postures_put_the_toe_at_the_origin_with_the_spec_angles():
    d = lb.Design.paper()
    for name, (lam, h, k, beta) in lb.POSTURES.items():
        q = lb.posture(d, name)
        assert_close(lb.toe_position(d, q), [0.0, 0.0])
        psi = np.rad2deg(np.asarray(lb.link_directions(q)))
        assert_close(psi, [-90 - lam, -90 + h, -90 + h - k, -beta], atol=1e-9)


def test_posture_errors_name_the_parameter():
    d = lb.Design.paper()
    with pytest.raises(ValueError, match="straight") as e:
        lb.posture(d, "crouch")
    assert "name_or_angles" in str(e.value) and "bent" in str(e.value)
    with pytest.raises(ValueError, match="name_or_angles"):
        lb.posture(d, jnp.zeros(3))
    with pytest.raises(ValueError, match="q must have shape"):
        lb.toe_jacobian(d, jnp.zeros(5))
    with pytest.raises(ValueError, match="design.length"):
        lb.build(
            lb.Design.paper().__class__(
                **{**lb.Design.paper().__dict__, "length": jnp.array([0.5, -0.4, 0.4, 0.2])}
            )
        )


def test_kinematics_match_source_eq_1_to_3(rng):
    d = lb.Design.paper()
    for _ in range(5):
        q = _random_q(rng)
        ref = _toe_closed_form(d, np.asarray(q))
        assert_close(lb.toe_position(d, q), ref[:2])
        pts = np.asarray(lb.joint_points(d, q))
        assert_close(pts[0], np.asarray(q)[:2])
        assert_close(pts[4], ref[:2])


def test_toe_jacobian_is_the_derivative_of_the_toe_position(rng):
    d = lb.Design.paper()
    q = _random_q(rng)
    J_ad = jax.jacfwd(lambda x: lb.toe_position(d, x))(q)
    assert_close(lb.toe_jacobian(d, q), J_ad)
    # the foot twist: heel rows and the foot angle rate (= sum of the angle rates)
    Jf = lb.foot_jacobian(d, q)
    assert_close(Jf[:2], jax.jacfwd(lambda x: lb.heel_position(d, x))(q))
    assert_close(Jf[2], [0, 0, 1, 1, 1, 1])


def test_dynamics_agree_with_a_lagrangian_by_autodiff(rng):
    """M and M qdd + C + G from jk (CRBA, RNEA) = Euler-Lagrange of T, V written from eq. 1-3."""
    d = lb.Design.paper()
    L, m, I, c, g = (
        np.asarray(x) for x in (d.length, d.mass, d.inertia, d.com_fraction, d.gravity)
    )

    def coms(q):
        psi = jnp.cumsum(q[2:])
        e = jnp.stack([jnp.cos(psi), jnp.sin(psi)], axis=1)
        joints = q[:2] + jnp.cumsum(L[:, None] * e, axis=0) - L[:, None] * e
        return joints + (c * L)[:, None] * e, psi

    def lagrangian(q, qd):
        (x, psi), (v, w) = jax.jvp(coms, (q,), (qd,))
        T = 0.5 * jnp.sum(m * jnp.sum(v**2, axis=1)) + 0.5 * jnp.sum(I * w**2)
        V = jnp.sum(m * g * x[:, 1])
        return T - V

    @jax.jit
    def both(q, qd, qdd):
        M_lag = jax.hessian(lagrangian, argnums=1)(q, qd)
        dLdq = jax.grad(lagrangian, 0)(q, qd)
        mixed = jax.jacfwd(jax.grad(lagrangian, 1), 0)(q, qd)
        tau_lag = M_lag @ qdd + mixed @ qd - dLdq  # Euler-Lagrange
        return M_lag, tau_lag, lb.mass_matrix(d, q), lb.inverse_dynamics(d, q, qd, qdd)

    for _ in range(3):
        q, qd, qdd = (
            _random_q(rng),
            jnp.asarray(rng.normal(size=6)),
            jnp.asarray(rng.normal(size=6)),
        )
        M_lag, tau_lag, M, tau = both(q, qd, qdd)
        assert_close(M, M_lag, atol=TOL_LAGRANGE)
        assert_close(tau, tau_lag, atol=TOL_LAGRANGE)


def test_the_model_exports_to_mujoco_with_the_same_mass_matrix(rng):
    import mujoco  # a hard dependency of the project

    d = lb.Design.paper()
    model = lb.build(d)
    mm = mujoco.MjModel.from_xml_string(jk.export.to_mjcf(model))
    data = mujoco.MjData(mm)
    q = np.asarray(_random_q(rng))
    data.qpos[:] = q
    mujoco.mj_forward(mm, data)
    M = np.zeros((6, 6))
    for j in range(6):  # M e_j by mj_mulM (independent of the sparse storage's name)
        col = np.zeros(6)
        mujoco.mj_mulM(mm, data, col, np.eye(6)[j].copy())
        M[:, j] = col
    assert_close(M, lb.mass_matrix(d, q), atol=TOL_PEER)


@pytest.mark.parametrize("kind", ["toe", "ankle"])
def test_contact_chains_reproduce_the_floating_body(rng, kind):
    """The fixed chains place every link where the floating model does; their maps invert."""
    d = lb.Design.paper()
    q = lb.posture(d, "bent")
    if kind == "toe":
        phi = lb.q_to_toe_chain(q)
        assert_close(lb.toe_chain_to_q(d, phi, lb.toe_position(d, q)), q)
        chain = lb.toe_chain(d, lb.toe_position(d, q))
        links = (3, 2, 1, 0)
    else:
        q = q.at[5].set(-jnp.sum(q[2:5]))  # foot flat
        phi = lb.q_to_ankle_chain(q)
        assert_close(lb.ankle_chain_to_q(d, phi, lb.heel_position(d, q)), q)
        chain = lb.ankle_chain(d, lb.heel_position(d, q))
        links = (2, 1, 0)
    _, c_chain = jk.center_of_mass(chain, phi)
    model = lb.build(d)
    R, p = jk.forward_kinematics(model, q)
    c_float = sum(d.mass[k] * (p[k + 2] + R[k + 2] @ model.com[k + 2]) for k in links)
    c_float = c_float / sum(d.mass[k] for k in links)
    assert_close(c_chain, c_float)


@pytest.mark.parametrize("kind", ["toe", "ankle"])
def test_chain_points_are_the_forward_kinematics_of_the_chain_model(rng, kind):
    """The closed-form chain kinematics (used inside the landing's time loop) = jk's FK."""
    d = lb.Design.paper()
    links = lb.CHAIN_LINKS[kind]
    K = len(links)
    root = jnp.asarray(rng.normal(size=2))
    phi = jnp.asarray(rng.uniform(-2, 2, size=K))
    model = lb.toe_chain(d, root) if kind == "toe" else lb.ankle_chain(d, root)
    R, p = jk.forward_kinematics(model, phi)
    top = p[K - 1] + R[K - 1] @ jnp.array([float(d.length[0]), 0.0, 0.0])
    com = jnp.stack([p[k] + R[k] @ model.com[k] for k in range(K)])
    pts = lb.chain_points(d, kind, phi, root)
    assert_close(pts[:2], top[jnp.array([0, 2])])
    assert_close(pts[2 : 2 + K], com[:, 0])
    assert_close(pts[2 + K :], com[:, 2])
    with pytest.raises(ValueError, match="kind"):
        lb.chain_points(d, "heel", phi)
    with pytest.raises(ValueError, match="phi"):
        lb.chain_points(d, kind, jnp.zeros(K + 1))


def test_transforms_jit_vmap_float32(rng):
    from tests.helpers import check_jit_vmap

    d = lb.Design.paper()
    A = jnp.asarray(rng.uniform(0.0, 1.0, size=(4, 4)))
    fn = lambda a: (lb.mass_matrix(d, lb.posture(d, a)), lb.toe_jacobian(d, lb.posture(d, a)))
    check_jit_vmap(fn, (A,), (0,), atol=TOL_F64)
    # float32 against float64
    d32 = d.astype(jnp.float32)
    M32 = jax.jit(lambda a: lb.mass_matrix(d32, lb.posture(d32, a)))(A[0].astype(jnp.float32))
    assert M32.dtype == jnp.float32
    M64 = lb.mass_matrix(d, lb.posture(d, A[0]))
    np.testing.assert_allclose(M32, M64, rtol=TOL_F32_REL, atol=TOL_F32_REL * float(jnp.max(M64)))
