"""Core dynamics against Pinocchio and MuJoCo, identities, and transform checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin as jk
from experiments import peers
from jaxkin.testing import random_tree
from tests.helpers import TOL_F32_REL, TOL_PEER, TraceCounter, assert_close

# MuJoCo's mj_inverse on the exported MJCF: same rigid-body equations, different recursion
TOL_MUJOCO = 1e-8
# identities between two of our own algorithms (CRBA vs RNEA columns, energy): round-off only
TOL_IDENTITY = 1e-10
SEEDS = range(8)


def _state(rng, nb):
    return rng.normal(size=nb), rng.normal(size=nb), rng.normal(size=nb)


@pytest.mark.parametrize("seed", SEEDS)
def test_rnea_mass_matrix_fext_match_pinocchio(seed):
    rng = np.random.default_rng(100 + seed)
    nb = int(rng.integers(1, 16))
    model = random_tree(seed, nb)
    pm = peers.to_pinocchio(model)
    q, qd, qdd = _state(rng, nb)
    f_ext = rng.normal(size=(nb, 6))
    assert_close(jk.rnea(model, q, qd, qdd), peers.pinocchio_rnea(pm, q, qd, qdd), TOL_PEER)
    assert_close(
        jk.rnea(model, q, qd, qdd, f_ext), peers.pinocchio_rnea(pm, q, qd, qdd, f_ext), TOL_PEER
    )
    assert_close(jk.mass_matrix(model, q), peers.pinocchio_crba(pm, q), TOL_PEER)


@pytest.mark.parametrize("seed", SEEDS)
def test_rnea_matches_mujoco_inverse(seed):
    rng = np.random.default_rng(200 + seed)
    nb = 15
    # random numbering: the export must map MuJoCo's depth-first dof order back
    model = random_tree(seed, nb, depth_first=seed % 2 == 0)
    q, qd, qdd = _state(rng, nb)
    assert_close(jk.rnea(model, q, qd, qdd), peers.mujoco_inverse(model, q, qd, qdd), TOL_MUJOCO)


def test_mjcf_merges_massless_bodies():
    rng = np.random.default_rng(3)
    # a universal joint as two revolute joints with a massless body between them
    joints = [
        jk.Joint("revolute", (0, 0, 1)),
        jk.Joint("revolute", (1, 0, 0), parent=0),
        jk.Joint("revolute", (0, 1, 0), parent=1, origin=(0.1, 0.2, 0.0)),
        jk.Joint("prismatic", (0, 0, 1), parent=2, origin=(0, 0, -0.4)),
    ]
    bodies = [
        jk.Body(0.0),
        jk.Body(2.0, com=(0.0, 0.1, -0.2), inertia=np.diag([0.02, 0.03, 0.04])),
        jk.Body(0.0),
        jk.Body(1.5, com=(0.05, 0, -0.1), inertia=np.diag([0.01, 0.01, 0.015])),
    ]
    model = jk.Model.from_tree(joints, bodies)
    assert model.massless == (True, False, True, False)
    xml = jk.export.to_mjcf(model)
    assert xml.count("<body") == 2
    q, qd, qdd = _state(rng, 4)
    assert_close(jk.rnea(model, q, qd, qdd), peers.mujoco_inverse(model, q, qd, qdd), TOL_MUJOCO)


def test_massless_branching_body_is_rejected_by_export():
    joints = [
        jk.Joint("revolute", (0, 0, 1)),
        jk.Joint("revolute", (1, 0, 0), parent=0),
        jk.Joint("revolute", (1, 0, 0), parent=0),
    ]
    bodies = [
        jk.Body(0.0),
        jk.Body(1.0, inertia=np.eye(3) * 0.01),
        jk.Body(1.0, inertia=np.eye(3) * 0.01),
    ]
    with pytest.raises(ValueError, match="massless"):
        jk.export.to_mjcf(jk.Model.from_tree(joints, bodies))


def _identity_terms(model, q, qd, qdd):
    """Every quantity the identities compare, as one program (one compilation per tree)."""
    z = jnp.zeros_like(q)
    tau = jk.rnea(model, q, qd, qdd)
    return dict(
        M=jk.mass_matrix(model, q),
        g=jk.rnea(model, q, z, z),
        b=jk.rnea(model, q, qd, z),
        gravity_torques=jk.gravity_torques(model, q),
        bias_torques=jk.bias_torques(model, q, qd),
        tau=tau,
        kinetic_energy=jk.kinetic_energy(model, q, qd),
        grad_potential=jax.grad(lambda x: jk.potential_energy(model, x))(q),
        forward_dynamics=jk.forward_dynamics(model, q, qd, tau),
    )


@pytest.fixture(scope="module")
def identity_terms():
    # jitted once for the module (eager op-by-op dispatch of a 15-body recursion is slow; jit =
    # eager is tested below); each tree's topology compiles once, all terms together
    return jax.jit(_identity_terms)


@pytest.mark.parametrize("seed", SEEDS)
def test_identities(seed, identity_terms):
    rng = np.random.default_rng(300 + seed)
    nb = int(rng.integers(2, 16))
    model = random_tree(seed, nb, depth_first=False)
    q, qd, qdd = _state(rng, nb)
    t = {k: np.asarray(v) for k, v in identity_terms(model, q, qd, qdd).items()}
    M, g, b = t["M"], t["g"], t["b"]
    # M symmetric positive definite
    assert_close(M, M.T, TOL_IDENTITY)
    assert np.linalg.eigvalsh(M).min() > 0
    assert_close(t["gravity_torques"], g, TOL_IDENTITY)
    assert_close(t["bias_torques"], b, TOL_IDENTITY)
    # rnea is affine in qdd with slope M
    assert_close(t["tau"], M @ qdd + b, TOL_IDENTITY)
    # kinetic energy 1/2 qd^T M qd
    assert_close(t["kinetic_energy"], 0.5 * qd @ M @ qd, TOL_IDENTITY)
    # gravity torques are the gradient of the potential energy
    assert_close(t["grad_potential"], g, TOL_IDENTITY)
    # forward dynamics inverts inverse dynamics
    assert_close(t["forward_dynamics"], qdd, 1e-8)


def test_lagrange_equations_by_autodiff():
    """tau = d/dt dL/dqd - dL/dq computed by autodiff of T - U equals rnea."""
    rng = np.random.default_rng(7)
    nb = 6
    model = random_tree(11, nb)
    q, qd, qdd = _state(rng, nb)

    def lagrangian(q, qd):
        return jk.kinetic_energy(model, q, qd) - jk.potential_energy(model, q)

    dL_dqd = jax.grad(lagrangian, argnums=1)
    d2_qd = jax.jit(jax.jacfwd(dL_dqd, argnums=1))(q, qd)
    d2_q = jax.jit(jax.jacfwd(dL_dqd, argnums=0))(q, qd)
    dL_dq = jax.jit(jax.grad(lagrangian, argnums=0))(q, qd)
    tau_lagrange = d2_qd @ qdd + d2_q @ qd - dL_dq
    assert_close(jk.rnea(model, q, qd, qdd), tau_lagrange, TOL_IDENTITY)


def test_joint_wrenches_project_to_tau_and_balance():
    rng = np.random.default_rng(8)
    nb = 10
    model = random_tree(5, nb)
    q, qd, qdd = _state(rng, nb)
    f_ext = rng.normal(size=(nb, 6))
    W = np.asarray(jk.joint_wrenches(model, q, qd, qdd, f_ext))
    R, p, s = (np.asarray(x) for x in jk.joint_frames(model, q))
    tau = np.asarray(jk.rnea(model, q, qd, qdd, f_ext))
    for i in range(nb):
        proj = s[i] @ W[i, :3] if model.kinds[i] == "revolute" else s[i] @ W[i, 3:]
        assert abs(proj - tau[i]) < TOL_IDENTITY
    # a leaf body in static balance: the transmitted force equals its weight minus f_ext
    model0 = model
    z = np.zeros(nb)
    W0 = np.asarray(jk.joint_wrenches(model0, q, z, z))
    for i in range(nb):
        sub = model0.subtree(i)
        weight = -sum(float(model0.mass[j]) for j in sub) * np.asarray(model0.gravity)
        assert_close(W0[i, 3:], weight, TOL_IDENTITY)


def test_point_jacobian_matches_autodiff_and_jdot():
    rng = np.random.default_rng(9)
    nb = 8
    model = random_tree(2, nb, chain=True)
    q, qd, _ = _state(rng, nb)
    point = rng.normal(size=3) * 0.1
    body = nb - 1
    J = jk.point_jacobian(model, q, body, point)
    J_ad = jax.jacfwd(lambda x: jk.point_position(model, x, body, point))(q)
    assert_close(J, J_ad, TOL_IDENTITY)
    assert_close(jk.point_velocity(model, q, qd, body, point), J @ qd, TOL_IDENTITY)
    # Jdot qd = d/dt (J qd) along qd with qdd = 0
    jdqd = jax.jvp(lambda x: jk.point_jacobian(model, x, body, point) @ qd, (q,), (qd,))[1]
    assert_close(jk.point_jdot_qdot(model, q, qd, body, point), jdqd, TOL_IDENTITY)
    Jb = jk.body_jacobian(model, q, body)
    assert_close(Jb[3:], jk.point_jacobian(model, q, body), TOL_IDENTITY)
    Jbb = jk.body_jacobian(model, q, body, frame="body")
    R = jk.forward_kinematics(model, q)[0][body]
    assert_close(Jbb[:3], R.T @ Jb[:3], TOL_IDENTITY)


def test_structure_folding_does_not_change_results():
    rng = np.random.default_rng(10)
    nb = 12
    folded = random_tree(4, nb, p_coordinate_axis=0.8)
    generic = random_tree(4, nb, p_coordinate_axis=0.8, exploit_structure=False)
    assert any(c >= 0 for c in folded.axis_code) and all(c < 0 for c in generic.axis_code)
    q, qd, qdd = _state(rng, nb)
    assert_close(jk.rnea(folded, q, qd, qdd), jk.rnea(generic, q, qd, qdd), 1e-12)
    assert_close(jk.mass_matrix(folded, q), jk.mass_matrix(generic, q), 1e-12)


def test_planar_model_matches_closed_form_double_pendulum():
    """A planar 2-link arm (axes along y, motion in x-z) against the textbook closed form."""
    l1, m1, m2, lc1, lc2, I1, I2, g = 0.7, 2.0, 1.5, 0.3, 0.25, 0.08, 0.05, 9.81
    joints = [
        jk.Joint("revolute", (0, 1, 0)),
        jk.Joint("revolute", (0, 1, 0), parent=0, origin=(l1, 0, 0)),
    ]
    bodies = [
        jk.Body(m1, (lc1, 0, 0), np.diag([0.01, I1, 0.01])),
        jk.Body(m2, (lc2, 0, 0), np.diag([0.01, I2, 0.01])),
    ]
    model = jk.Model.from_tree(joints, bodies, gravity=(0, 0, -g))
    q, qd, qdd = np.array([0.3, -0.8]), np.array([1.1, -0.4]), np.array([0.5, 2.0])
    # rotation about +y by q takes +x towards -z: the angle below horizontal is q, so the
    # heights are -l sin(q) and gravity torques are -m g l cos(q) (the textbook arm mirrored)
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    M11 = I1 + I2 + m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2)
    M12 = I2 + m2 * (lc2**2 + l1 * lc2 * c2)
    M22 = I2 + m2 * lc2**2
    h = m2 * l1 * lc2 * s2
    C = np.array([-h * qd[1] * (2 * qd[0] + qd[1]), h * qd[0] ** 2])
    gq = (
        np.array(
            [
                (m1 * lc1 + m2 * l1) * g * np.cos(q[0]) + m2 * lc2 * g * np.cos(q[0] + q[1]),
                m2 * lc2 * g * np.cos(q[0] + q[1]),
            ]
        )
        * -1.0
    )
    tau = np.array([[M11, M12], [M12, M22]]) @ qdd + C + gq
    assert_close(jk.rnea(model, q, qd, qdd), tau, 1e-12)


def test_transforms_jit_vmap_one_trace_and_float32():
    rng = np.random.default_rng(11)
    nb, n = 15, 16
    model = random_tree(1, nb)
    Q, QD, QDD = (rng.normal(size=(n, nb)) for _ in range(3))
    counter = TraceCounter(jk.rnea)
    f = jax.jit(jax.vmap(counter, in_axes=(None, 0, 0, 0)))
    out = f(model, Q, QD, QDD)
    out2 = f(model, Q + 1.0, QD, QDD)  # new values, same shapes: no retrace
    assert counter.count == 1
    single = jax.jit(jk.rnea)
    loop = np.stack([np.asarray(single(model, Q[k], QD[k], QDD[k])) for k in range(n)])
    assert_close(out, loop, 1e-12)
    # jit = eager (op by op) on one state
    assert_close(jk.rnea(model, Q[0], QD[0], QDD[0]), loop[0], 1e-12)
    assert not np.allclose(out, out2)
    # vmap over designs (in_axes=(0, None, ...)): a batch of two models, the second with every
    # mass and inertia doubled. tau is linear in the inertial parameters (m, m c, I), gravity
    # included (its torques are m g terms), so the doubled design needs exactly twice the torques
    models = jax.tree_util.tree_map(lambda x: jnp.stack([x, x * 1.0]), model)
    models = models.replace(
        mass=models.mass.at[1].multiply(2.0), inertia=models.inertia.at[1].multiply(2.0)
    )
    tau_d = jax.vmap(jk.rnea, in_axes=(0, None, None, None))(models, Q[0], QD[0], QDD[0])
    assert_close(tau_d[0], out[0], 1e-12)
    assert_close(tau_d[1], 2.0 * tau_d[0], 1e-12 * (1 + np.abs(out[0]).max()))
    assert not np.allclose(tau_d[1], tau_d[0])
    # float32 end to end
    m32 = model.astype(jnp.float32)
    t32 = jax.jit(jk.rnea)(m32, *(jnp.asarray(x[0], jnp.float32) for x in (Q, QD, QDD)))
    assert t32.dtype == jnp.float32
    assert_close(t32, out[0], atol=TOL_F32_REL * (1 + np.abs(out[0]).max()))


def test_gradients_wrt_design_parameters_match_finite_differences():
    rng = np.random.default_rng(12)
    nb = 6
    model = random_tree(3, nb, chain=True)
    q, qd, qdd = _state(rng, nb)

    def loss(origin, mass):
        m = model.replace(origin=origin, mass=mass)
        return jnp.sum(jk.rnea(m, q, qd, qdd) ** 2)

    go, gm = jax.grad(loss, argnums=(0, 1))(model.origin, model.mass)
    h = 1e-6
    e = np.zeros(nb)
    e[2] = h
    fd_m = (loss(model.origin, model.mass + e) - loss(model.origin, model.mass - e)) / (2 * h)
    E = np.zeros((nb, 3))
    E[4, 1] = h
    fd_o = (loss(model.origin + E, model.mass) - loss(model.origin - E, model.mass)) / (2 * h)
    assert abs(gm[2] - fd_m) < 1e-5 * (1 + abs(fd_m))
    assert abs(go[4, 1] - fd_o) < 1e-5 * (1 + abs(fd_o))


def test_bad_inputs_raise_value_error_naming_the_argument():
    good = [jk.Joint("revolute", (0, 0, 1))]
    body = [jk.Body(1.0, inertia=np.eye(3) * 0.1)]
    with pytest.raises(ValueError, match="kind"):
        jk.Model.from_tree([jk.Joint("spherical", (0, 0, 1))], body)
    with pytest.raises(ValueError, match="unit vector"):
        jk.Model.from_tree([jk.Joint("revolute", (0, 0, 2))], body)
    with pytest.raises(ValueError, match="mass"):
        jk.Model.from_tree(good, [jk.Body(-1.0)])
    with pytest.raises(ValueError, match="parent"):
        jk.Model.from_tree([jk.Joint("revolute", (0, 0, 1), parent=3)], body)
    with pytest.raises(ValueError, match="axis"):
        jk.Model.from_tree([jk.Joint("revolute", (0, 1))], body)
    with pytest.raises(ValueError, match="inertia"):
        jk.Model.from_tree(good, [jk.Body(1.0, inertia=np.ones((2, 2)))])
    with pytest.raises(ValueError, match="bodies"):
        jk.Model.from_tree(good, body * 2)
    model = jk.Model.from_tree(good, body)
    with pytest.raises(ValueError, match="q must have shape"):
        jk.rnea(model, np.zeros(2), np.zeros(1), np.zeros(1))
    with pytest.raises(ValueError, match="qdd"):
        jk.rnea(model, np.zeros(1), np.zeros(1), np.zeros((1, 1)))
    with pytest.raises(ValueError, match="f_ext"):
        jk.rnea(model, np.zeros(1), np.zeros(1), np.zeros(1), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="frame"):
        jk.point_jacobian(model, np.zeros(1), 0, frame="local")
    with pytest.raises(ValueError, match="body"):
        jk.point_jacobian(model, np.zeros(1), 5)
