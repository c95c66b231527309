"""Ball and free joints in the core: rnea, mass matrix, Jacobians, energies against MuJoCo and
Pinocchio on random trees built in code, the velocity conventions, gradients at the identity.

The trees mix free, ball, revolute and prismatic joints at random placements. MuJoCo reads them
through ``jk.export.to_mjcf`` (its qpos/qvel layout is jaxkin's); Pinocchio is built here with
JointModelFreeFlyer / JointModelSpherical, whose conventions differ and are mapped:
quaternion (x, y, z, w) vs (w, x, y, z), and the free-flyer's linear velocity in the body frame
(v_pin = R^T v, a_pin = R^T a - omega_b x v_pin, force_pin = R^T force).
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import jaxkin as jk
from jaxkin import batched
from jaxkin.export import to_mjcf
from jaxkin.io.mjcf import rigid_body_only
from tests.helpers import TOL_F32_REL, TOL_FD, TOL_PEER, assert_close, check_jit_vmap

# MuJoCo / Pinocchio against jaxkin on O(1) trees: a different operation order, O(1e-13) seen
TOL_MJ = TOL_PEER


def random_tree(seed, kinds=("free", "ball", "revolute", "ball", "prismatic", "revolute")):
    """A tree with the given joint kinds (the first one at the root; a free joint only there),
    numbered depth-first (each parent on the path to the previous body), as MuJoCo numbers the
    dofs of the exported file."""
    rng = np.random.default_rng(seed)
    joints, bodies, path = [], [], []
    for i, kind in enumerate(kinds):
        parent = -1 if i == 0 else int(rng.choice(path))
        path = path[: path.index(parent) + 1] if parent >= 0 else []
        path.append(i)
        if kind == "free":
            assert i == 0
            joints.append(jk.Joint("free", name=f"j{i}"))
        else:
            ax = rng.normal(size=3)
            joints.append(
                jk.Joint(
                    kind,
                    axis=ax / np.linalg.norm(ax) if kind in ("revolute", "prismatic") else None,
                    parent=parent,
                    origin=rng.normal(size=3) * 0.3,
                    rotation=Rotation.random(random_state=rng).as_matrix(),
                )
            )
        Rr = Rotation.random(random_state=rng).as_matrix()
        Ic = Rr @ np.diag(rng.uniform(0.05, 0.1, 3)) @ Rr.T
        bodies.append(jk.Body(mass=1 + rng.random(), com=rng.normal(size=3) * 0.1, inertia=Ic))
    return jk.Model.from_tree(joints, bodies)


def random_state(model, seed):
    rng = np.random.default_rng(seed)
    q = np.asarray(jk.random_configuration(model, jax.random.PRNGKey(seed)))
    return q, rng.normal(size=model.nv), rng.normal(size=model.nv)


@pytest.fixture(scope="module")
def tree():
    # small (compile time): a free root, a ball below it, a revolute below the ball
    return random_tree(3, ("free", "ball", "revolute"))


@pytest.fixture(scope="module")
def fns(tree):
    return dict(
        rnea=jax.jit(lambda q, v, a: jk.rnea(tree, q, v, a)),
        M=jax.jit(lambda q: jk.mass_matrix(tree, q)),
    )


def mujoco_of(model):
    mm = rigid_body_only(mujoco.MjModel.from_xml_string(to_mjcf(model)))
    return mm, mujoco.MjData(mm)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rnea_mass_matrix_jacobian_match_mujoco(seed):
    kinds = (("free", "ball", "revolute", "ball", "prismatic"), ("ball", "ball", "revolute"))[
        seed % 2
    ]
    model = random_tree(seed, kinds)
    mm, d = mujoco_of(model)
    assert (mm.nq, mm.nv) == (model.nq, model.nv)
    q, v, a = random_state(model, seed)
    d.qpos[:], d.qvel[:], d.qacc[:] = q, v, a
    mujoco.mj_inverse(mm, d)
    assert_close(jk.rnea(model, q, v, a), d.qfrc_inverse, TOL_MJ, what="rnea vs mj_inverse")
    M = np.zeros((mm.nv, mm.nv))
    mujoco.mj_fullM(mm, d, M)
    assert_close(jk.mass_matrix(model, q), M, TOL_MJ, what="CRBA vs mj_fullM")
    mujoco.mj_forward(mm, d)
    for b in range(model.nb):
        jp, jr = np.zeros((3, mm.nv)), np.zeros((3, mm.nv))
        mujoco.mj_jacBody(mm, d, jp, jr, mm.body(f"b{b}").id)
        J = jk.body_jacobian(model, q, b)
        assert_close(J[:3], jr, TOL_MJ, what="angular Jacobian")
        assert_close(J[3:], jp, TOL_MJ, what="linear Jacobian")


def _pin_model(model):
    import pinocchio as pin

    pm = pin.Model()
    ids = []
    for i in range(model.nb):
        parent = 0 if model.parents[i] < 0 else ids[model.parents[i]]
        placement = pin.SE3(
            np.asarray(model.rotation[i], float), np.asarray(model.origin[i], float)
        )
        kind = model.kinds[i]
        ax = np.asarray(model.axis[i], float)
        jm = {
            "free": pin.JointModelFreeFlyer,
            "ball": pin.JointModelSpherical,
            "revolute": lambda: pin.JointModelRevoluteUnaligned(ax),
            "prismatic": lambda: pin.JointModelPrismaticUnaligned(ax),
        }[kind]()
        jid = pm.addJoint(parent, jm, placement, f"j{i}")
        pm.appendBodyToJoint(
            jid,
            pin.Inertia(
                float(model.mass[i]),
                np.asarray(model.com[i], float),
                np.asarray(model.inertia[i], float),
            ),
            pin.SE3.Identity(),
        )
        ids.append(jid)
    pm.gravity = pin.Motion(np.asarray(model.gravity, float), np.zeros(3))
    return pm


def _to_pin(model, q, v, a):
    """jaxkin/MuJoCo (q, v, a) -> Pinocchio's, and T with v_jaxkin = T v_pin (torques: T^T)."""
    qp, vp, ap = [], [], []
    T = np.eye(model.nv)
    for kind, (i0, i1), (j0, j1) in zip(model.kinds, model.q_slice, model.v_slice):
        x, u, du = q[i0:i1], v[j0:j1], a[j0:j1]
        if kind == "ball":
            qp.append(np.r_[x[1:], x[0]])
            vp.append(u)
            ap.append(du)
        elif kind == "free":
            quat = x[3:] / np.linalg.norm(x[3:])
            R = Rotation.from_quat(np.r_[quat[1:], quat[0]]).as_matrix()
            vl = R.T @ u[:3]
            qp.append(np.r_[x[:3], quat[1:], quat[0]])
            vp.append(np.r_[vl, u[3:]])
            # v_world = R v_l => a_world = R (a_l + omega_b x v_l)
            ap.append(np.r_[R.T @ du[:3] - np.cross(u[3:], vl), du[3:]])
            T[j0 : j0 + 3, j0 : j0 + 3] = R
        else:
            qp.append(x)
            vp.append(u)
            ap.append(du)
    return np.concatenate(qp), np.concatenate(vp), np.concatenate(ap), T


@pytest.mark.parametrize("seed", [0, 1])
def test_rnea_mass_matrix_match_pinocchio_free_flyer_and_spherical(seed):
    import pinocchio as pin

    model = random_tree(seed + 10)
    pm = _pin_model(model)
    data = pm.createData()
    q, v, a = random_state(model, seed)
    qp, vp, ap, T = _to_pin(model, q, v, a)
    assert_close(pin.integrate(pm, qp, np.zeros(pm.nv)), qp, 1e-14, what="quaternion mapping")
    tau_pin = pin.rnea(pm, data, qp, vp, ap)
    # power balance: tau_pin . v_pin = tau . v with v = T v_pin, so tau_pin = T^T tau
    assert_close(T.T @ np.asarray(jk.rnea(model, q, v, a)), tau_pin, TOL_MJ, what="rnea")
    Mp = pin.crba(pm, data, qp)
    Mp = np.triu(Mp) + np.triu(Mp, 1).T
    assert_close(T.T @ np.asarray(jk.mass_matrix(model, q)) @ T, Mp, TOL_MJ, what="CRBA")


def test_free_joint_velocity_convention_by_finite_differences(tree):
    """v's free part is the world velocity of the body origin and the body-frame angular
    velocity: the body pose along integrate(q, v, t) moves at those rates."""
    q, v, _ = random_state(tree, 5)
    h = 1e-6

    def pose(t):
        R, p = jk.forward_kinematics(tree, jk.integrate(tree, jnp.asarray(q), jnp.asarray(v), t))
        return np.asarray(R[0]), np.asarray(p[0])

    (Rm, pm_), (Rp, pp) = pose(-h), pose(h)
    R0, _ = pose(0.0)
    assert_close((pp - pm_) / (2 * h), v[:3], TOL_FD, what="free: world linear velocity")
    Wb = R0.T @ (Rp - Rm) / (2 * h)
    assert_close(np.array([Wb[2, 1], Wb[0, 2], Wb[1, 0]]), v[3:6], TOL_FD, what="body omega")
    # the Jacobian of every body is the derivative along integrate (ball joints included)
    for b in range(tree.nb):
        J = np.asarray(jk.body_jacobian(tree, q, b))

        def pb(t, b=b):
            return np.asarray(
                jk.forward_kinematics(tree, jk.integrate(tree, jnp.asarray(q), jnp.asarray(v), t))[
                    1
                ][b]
            )

        assert_close(J[3:] @ v, (pb(h) - pb(-h)) / (2 * h), TOL_FD, what=f"body {b} velocity")


def test_forward_dynamics_inverts_rnea_and_energy_identities(tree, fns):
    q, v, a = random_state(tree, 7)
    tau = fns["rnea"](q, v, a)
    assert_close(jk.forward_dynamics(tree, q, v, tau), a, 1e-9, what="FD(ID) = qdd")
    M = fns["M"](q)
    assert_close(jk.kinetic_energy(tree, q, v), 0.5 * v @ M @ v, 1e-10, what="T = v'Mv/2")
    # gravity torques are the power of gravity: g(q) . v = d/dt U along integrate
    h = 1e-6
    U = [jk.potential_energy(tree, jk.integrate(tree, q, v, t)) for t in (-h, h)]
    assert_close(jk.gravity_torques(tree, q) @ v, (U[1] - U[0]) / (2 * h), TOL_FD, what="g.v")
    assert_close(
        jk.bias_torques(tree, q, v), fns["rnea"](q, v, np.zeros(tree.nv)), 1e-12, what="bias"
    )
    # joint wrenches project onto the motion subspaces: the free root's is the whole wrench
    W = jk.joint_wrenches(tree, q, v, a)
    R0 = np.asarray(jk.forward_kinematics(tree, q)[0][0])
    assert_close(W[0, 3:], tau[:3], 1e-10, what="free joint: world force")
    assert_close(R0.T @ W[0, :3], tau[3:6], 1e-10, what="free joint: body moment about origin")


def test_point_jacobian_and_jdot_qdot_match_finite_differences(tree):
    q, v, _ = random_state(tree, 8)
    b, pt = tree.nb - 1, np.array([0.1, -0.2, 0.05])
    J = np.asarray(jk.point_jacobian(tree, q, b, pt))
    h = 1e-5

    def x(t):
        return np.asarray(jk.point_position(tree, jk.integrate(tree, q, v, t), b, pt))

    assert_close(J @ v, (x(h) - x(-h)) / (2 * h), TOL_FD, what="J v = dx/dt")
    # at qdd = 0 (straight line in the velocity coordinates) the acceleration is Jdot v
    acc = (x(h) - 2 * x(0.0) + x(-h)) / h**2
    assert_close(jk.point_jdot_qdot(tree, q, v, b, pt), acc, 1e-4, what="Jdot v")
    Jb = np.asarray(jk.point_jacobian(tree, q, b, pt, frame="body"))
    R = np.asarray(jk.forward_kinematics(tree, q)[0][b])
    assert_close(Jb, R.T @ J, 1e-12)


def test_gradients_finite_at_identity_quaternion(tree):
    q = jk.neutral(tree)
    v = jnp.ones(tree.nv) * 0.3
    g = jax.grad(lambda q: jnp.sum(jk.rnea(tree, q, v, v) ** 2))(q)
    assert np.all(np.isfinite(np.asarray(g)))
    gd = jax.jacfwd(lambda u: jk.integrate(tree, q, u, 1.0))(jnp.zeros(tree.nv))
    assert np.all(np.isfinite(np.asarray(gd)))
    gl = jax.jacrev(lambda q1: jk.difference(tree, q, q1))(q)
    assert np.all(np.isfinite(np.asarray(gl)))
    # the derivative of rnea along a tangent direction matches finite differences
    u = np.random.default_rng(0).normal(size=tree.nv)
    _, jvp = jax.jvp(lambda t: jk.rnea(tree, jk.integrate(tree, q, u, t), v, v), (0.0,), (1.0,))
    h = 1e-6
    fd = (
        jk.rnea(tree, jk.integrate(tree, q, u, h), v, v)
        - jk.rnea(tree, jk.integrate(tree, q, u, -h), v, v)
    ) / (2 * h)
    assert_close(jvp, fd, 1e-5)


def test_jit_vmap_one_trace_and_float32(tree):
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    Q = jax.vmap(lambda k: jk.random_configuration(tree, k))(keys)
    V = np.random.default_rng(1).normal(size=(3, tree.nv))
    out = check_jit_vmap(lambda q, v: jk.rnea(tree, q, v, v), (Q, V), (0, 0), atol=1e-10)
    m32 = tree.astype(jnp.float32)
    out32 = jax.vmap(lambda q, v: jk.rnea(m32, q, v, v))(Q.astype(np.float32), V.astype(np.float32))
    assert out32.dtype == jnp.float32
    scale = np.abs(np.asarray(out)).max()
    assert_close(out32, out, TOL_F32_REL * scale, what="float32")


def test_batched_rnea_routes_ball_free_models(tree):
    keys = jax.random.split(jax.random.PRNGKey(2), 5)
    Q = jax.vmap(lambda k: jk.random_configuration(tree, k))(keys)
    V = np.random.default_rng(2).normal(size=(5, tree.nv))
    ref = jax.vmap(lambda q, v: jk.rnea(tree, q, v, v))(Q, V)
    assert_close(batched.rnea(tree, Q, V, V), ref, 1e-12)


def test_armature_adds_to_diagonal_and_torques():
    base = random_tree(4, ("free", "revolute", "ball"))
    arm = np.arange(1, base.nv + 1) * 0.01
    m = base.replace(armature=jnp.asarray(arm))
    q, v, a = random_state(base, 4)
    assert_close(jk.mass_matrix(m, q) - jk.mass_matrix(base, q), np.diag(arm), 1e-14)
    assert_close(jk.rnea(m, q, v, a) - jk.rnea(base, q, v, a), arm * a, 1e-12)


def test_bad_inputs(tree):
    q, v, _ = random_state(tree, 0)
    with pytest.raises(ValueError, match=r"q must have shape \(nq,\)"):
        jk.rnea(tree, q[:-1], v, v)
    with pytest.raises(ValueError, match=r"qd must have shape \(nv,\)"):
        jk.rnea(tree, q, q, v)
    with pytest.raises(ValueError, match=r"qdd must have shape \(nv,\)"):
        jk.rnea(tree, q, v, q)
    with pytest.raises(ValueError, match="kind must be one of"):
        jk.Model.from_tree([jk.Joint("spherical")], [jk.Body(1.0)])
    with pytest.raises(ValueError, match="axis is required"):
        jk.Model.from_tree([jk.Joint("revolute")], [jk.Body(1.0)])
    with pytest.raises(ValueError, match="armature must have shape"):
        jk.Model.from_tree([jk.Joint("ball")], [jk.Body(1.0, inertia=(1, 1, 1))], armature=[1.0])
    with pytest.raises(ValueError, match="free joint exports to MuJoCo only"):
        to_mjcf(
            jk.Model.from_tree(
                [jk.Joint("free", origin=(1.0, 0, 0))], [jk.Body(1.0, inertia=(1, 1, 1))]
            )
        )


LARGE_KINDS = ("free", "revolute", "revolute", "ball", "prismatic", "revolute", "ball", "revolute")


def test_large_tree_scan_path_matches_mujoco():
    """Above UNROLL_MAX_BODIES a model with ball/free joints runs as scans over its runs of
    one-coordinate bodies with the ball/free bodies between them: same torques as MuJoCo."""
    from jaxkin import dynamics

    model = random_tree(21, LARGE_KINDS)
    assert model.nb > dynamics.UNROLL_MAX_BODIES
    mm, d = mujoco_of(model)
    q, v, a = random_state(model, 21)
    d.qpos[:], d.qvel[:], d.qacc[:] = q, v, a
    mujoco.mj_inverse(mm, d)
    tau, W = jax.jit(lambda q, v, a: (jk.rnea(model, q, v, a), jk.joint_wrenches(model, q, v, a)))(
        q, v, a
    )
    assert_close(tau, d.qfrc_inverse, TOL_MJ, what="scan path vs mj_inverse")
    # the free root transmits the whole wrench: force (world) and moment (body frame)
    R0 = np.asarray(jk.forward_kinematics(model, q)[0][0])
    assert_close(W[0, 3:], tau[:3], 1e-10)
    assert_close(R0.T @ W[0, :3], tau[3:6], 1e-10)


@pytest.mark.slow
def test_large_tree_scan_path_external_forces():
    """The external forces enter as -sum_i J_i^T f_i (J_i body i's Jacobian at the world
    origin)."""
    model = random_tree(21, LARGE_KINDS)
    q, v, a = random_state(model, 21)
    f_ext = np.random.default_rng(21).normal(size=(model.nb, 6))

    @jax.jit
    def run(q, v, a, f):
        tau, tau_f = jk.rnea(model, q, v, a), jk.rnea(model, q, v, a, f)
        _, p = jk.forward_kinematics(model, q)
        gen = 0.0
        for i in range(model.nb):
            J = jk.body_jacobian(model, q, i)
            Jv_origin = J[3:] + jnp.cross(p[i], J[:3], axis=0)  # v_O = v_p - w x p
            gen = gen + J[:3].T @ f[i, :3] + Jv_origin.T @ f[i, 3:]
        return tau, tau_f, gen

    tau, tau_f, gen = run(q, v, a, f_ext)
    assert_close(tau_f, tau - gen, 1e-10, what="external forces")
