"""jaxkin.batched: the structure-exploiting batched RNEA equals jk.rnea, in every path."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin as jk
from jaxkin import batched
from jaxkin.testing import random_tree

# the bar: the fast path equals jk.rnea to 1e-12 (relative to the torque scale; both are
# float64 recursions of O(1e3) flops on O(1) numbers, different operation order)
TOL_SAME_REL = 1e-12
# float32 against float64 of the same states: ~1e-7 per op, recursion depth 15
TOL_F32_REL = 2e-4


def _gait_model():
    from jaxkin.mechanisms import gait_chain

    return gait_chain.build(gait_chain.Design.paper())


def _states(rng, n, nb, scale=1.0):
    return tuple(scale * rng.normal(size=(n, nb)) for _ in range(3))


def _reference(model, Q, QD, QDD, F=None):
    # eager vmap of jk.rnea: op by op, no compilation of the whole recursion (keeps tests fast)
    if F is None:
        return np.asarray(jax.vmap(lambda a, b, c: jk.rnea(model, a, b, c))(Q, QD, QDD))
    return np.asarray(jax.vmap(lambda a, b, c, f: jk.rnea(model, a, b, c, f))(Q, QD, QDD, F))


def _assert_same(got, ref, rel=TOL_SAME_REL):
    scale = max(1.0, float(np.abs(ref).max()))
    np.testing.assert_allclose(np.asarray(got), ref, rtol=0, atol=rel * scale)


def test_gait_chain_equals_rnea_and_folds(rng):
    model = _gait_model()
    Q, QD, QDD = _states(rng, 700, model.nb)  # not a multiple of chunk * devices: padding
    f = jax.jit(lambda a, b, c: batched.rnea(model, a, b, c, chunk=128))
    _assert_same(f(Q, QD, QDD), _reference(model, Q, QD, QDD))
    # the materialised stages keep one sin/cos evaluation per revolute joint (XLA:CPU recomputed
    # them per output): numerics.sincos's quadrant (one remainder) once per joint, no XLA cosine
    txt = f.lower(Q, QD, QDD).compile().as_text()
    n_rev = sum(k == "revolute" for k in model.kinds)
    assert batched.FAST_SINCOS
    assert len(re.findall(r" remainder\(", txt)) == n_rev
    assert len(re.findall(r" cosine\(", txt)) == 0
    # structure folding: the gait chain's hand count is far below a generic 15-body chain's
    cnt = batched.rnea_flop_count(model)
    generic = batched.rnea_flop_count(random_tree(1, 15, chain=True, p_coordinate_axis=0.0))
    assert cnt["sincos"] == n_rev
    assert cnt["flops"] < 0.4 * generic["flops"]


def test_external_forces_and_random_trees(rng):
    for seed in (0,):
        model = random_tree(seed, 6)  # generic axes, prismatic joints, rotated placements
        Q, QD, QDD = _states(rng, 300, model.nb)
        F = rng.normal(size=(300, model.nb, 6))
        got = jax.jit(lambda a, b, c, f, m=model: batched.rnea(m, a, b, c, f, chunk=64))(
            Q, QD, QDD, F
        )
        _assert_same(got, _reference(model, Q, QD, QDD, F))


def test_traced_model_takes_the_unfolded_path(rng):
    model = random_tree(4, 3, chain=True)
    Q, QD, QDD = _states(rng, 64, model.nb)
    # the model as a jit argument: its numbers are tracers, nothing folds, same torques
    got = jax.jit(lambda m, a, b, c: batched.rnea(m, a, b, c, chunk=32))(model, Q, QD, QDD)
    _assert_same(got, _reference(model, Q, QD, QDD))


def test_float32_and_one_device(rng):
    model = _gait_model()
    Q, QD, QDD = _states(rng, 256, model.nb, scale=0.5)
    ref = _reference(model, Q, QD, QDD)
    m32 = model.astype(jnp.float32)
    args32 = [jnp.asarray(x, jnp.float32) for x in (Q, QD, QDD)]
    dev = jax.local_devices()[:1]
    got = jax.jit(lambda a, b, c: batched.rnea(m32, a, b, c, chunk=128, devices=dev))(*args32)
    assert got.dtype == jnp.float32
    _assert_same(got, ref, rel=TOL_F32_REL)


def test_shape_errors():
    model = random_tree(0, 3)
    z = np.zeros((4, 3))
    with pytest.raises(ValueError, match="QD must have shape"):
        batched.rnea(model, z, np.zeros((4, 2)), z)
    with pytest.raises(ValueError, match="f_ext must have shape"):
        batched.rnea(model, z, z, z, f_ext=np.zeros((4, 3)))
    with pytest.raises(ValueError, match="chunk must be a positive integer"):
        batched.rnea(model, z, z, z, chunk=0)


# ----------------------------------------------------------------------------- ball / free joints
# float32 kernel against float32 jk.rnea (the same precision, another operation order): ~1e-7
# per op on O(10) torques, recursion depth ~10; the bar
TOL_F32_SAME_REL = 1e-5
# the kernel against MuJoCo's mj_inverse: another operation order on O(10-100) N m torques, an
# absolute 1e-8 (the bound; ~1e-13 seen)
TOL_MJ = 1e-8
BALL_FREE_KINDS = (
    ("free", "ball", "revolute", "ball", "prismatic", "revolute"),
    ("ball", "prismatic", "ball", "revolute"),
)


def _ball_free_tree(seed, kinds):
    from tests.test_jaxkin.test_free_joints import random_tree as ball_free_tree

    return ball_free_tree(seed, kinds)


def _ball_free_states(model, n, seed, scale=1.0):
    """Random configurations (quaternions scaled off the unit sphere by ``scale``: both paths
    normalise them), velocities and accelerations."""
    keys = jax.random.split(jax.random.PRNGKey(seed), n)
    Q = scale * np.asarray(jax.vmap(lambda k: jk.random_configuration(model, k))(keys))
    rng = np.random.default_rng(seed)
    return Q, rng.normal(size=(n, model.nv)), rng.normal(size=(n, model.nv))


@pytest.mark.parametrize("kinds", BALL_FREE_KINDS)
def test_ball_free_trees_equal_rnea(kinds):
    model = _ball_free_tree(5, kinds)
    Q, QD, QDD = _ball_free_states(model, 70, 5, scale=1.3)  # 70: padding of the last chunk
    F = np.random.default_rng(5).normal(size=(70, model.nb, 6))
    f = jax.jit(
        lambda a, b, c, e: (
            batched.rnea(model, a, b, c, chunk=16),
            batched.rnea(model, a, b, c, e, chunk=16),
        )
    )
    got, got_f = f(Q, QD, QDD, F)
    assert got.shape == (70, model.nv)
    _assert_same(got, _reference(model, Q, QD, QDD))
    _assert_same(got_f, _reference(model, Q, QD, QDD, F))
    cnt = batched.rnea_flop_count(model)
    assert cnt["sincos"] == sum(k == "revolute" for k in model.kinds) and cnt["flops"] > 0
    _assert_matches_mj_inverse(model, Q[:10], QD[:10], QDD[:10], got[:10])


def _assert_matches_mj_inverse(model, Q, QD, QDD, got, mm=None):
    """The kernel's torques against MuJoCo's mj_inverse (qfrc_inverse) state by state."""
    import mujoco

    if mm is None:
        from tests.test_jaxkin.test_free_joints import mujoco_of

        mm = mujoco_of(model)[0]
    d = mujoco.MjData(mm)
    for q, v, a, t in zip(Q, QD, QDD, np.asarray(got)):
        d.qpos[:], d.qvel[:], d.qacc[:] = q, v, a
        mujoco.mj_inverse(mm, d)
        np.testing.assert_allclose(t, d.qfrc_inverse, rtol=0, atol=TOL_MJ)


def _armature_tree():
    base = _ball_free_tree(6, BALL_FREE_KINDS[0])
    model = base.replace(armature=jnp.asarray(np.linspace(0.01, 0.1, base.nv)))
    return model, _ball_free_states(model, 64, 6)


def test_ball_free_armature():
    model, (Q, QD, QDD) = _armature_tree()
    got = jax.jit(lambda a, b, c: batched.rnea(model, a, b, c, chunk=32))(Q, QD, QDD)
    _assert_same(got, _reference(model, Q, QD, QDD))


def test_ball_free_float32():
    model, (Q, QD, QDD) = _armature_tree()
    m32 = model.astype(jnp.float32)
    args32 = [jnp.asarray(x, jnp.float32) for x in (Q, QD, QDD)]
    got32 = jax.jit(lambda a, b, c: batched.rnea(m32, a, b, c, chunk=32))(*args32)
    assert got32.dtype == jnp.float32
    ref32 = np.asarray(jax.vmap(lambda a, b, c: jk.rnea(m32, a, b, c))(*args32))
    _assert_same(got32, ref32, rel=TOL_F32_SAME_REL)
    # against float64 of the same states
    ref = np.asarray(jax.jit(jax.vmap(lambda a, b, c: jk.rnea(model, a, b, c)))(Q, QD, QDD))
    _assert_same(got32, ref, rel=TOL_F32_REL)


def test_armature_of_a_revolute_model():
    """The armature (MuJoCo's dof_armature) adds armature * qdd in the kernel, as in jk.rnea."""
    base = random_tree(2, 4)
    model = base.replace(armature=jnp.asarray([0.1, 0.0, 0.3, 0.05]))
    Q, QD, QDD = _states(np.random.default_rng(2), 40, model.nb)
    got = jax.jit(lambda a, b, c: batched.rnea(model, a, b, c, chunk=16))(Q, QD, QDD)
    _assert_same(got, _reference(model, Q, QD, QDD))


def _gradient_tree():
    model = _ball_free_tree(7, ("free", "ball", "revolute"))
    return model, _ball_free_states(model, 8, 7)


def test_ball_free_gradients_equal_the_cores():
    """grad through the kernel (quaternion normalisation included) equals the core's, at random
    states and at the identity quaternions (the neutral configuration), where it is finite."""
    model, (Q, QD, QDD) = _gradient_tree()
    # one batch: 8 random states, then the same velocities at the neutral configuration
    Q = np.concatenate([Q, np.tile(np.asarray(jk.neutral(model)), (8, 1))])
    QD, QDD = np.concatenate([QD, QD]), np.concatenate([QDD, QDD])
    W = np.random.default_rng(7).normal(size=(16, model.nv))

    def loss(fn):
        return lambda a, b, c: jnp.sum(W * fn(a, b, c))

    fast = loss(lambda a, b, c: batched.rnea(model, a, b, c, chunk=4))
    core = loss(jax.vmap(lambda a, b, c: jk.rnea(model, a, b, c)))
    g_fast = jax.jit(jax.grad(fast, argnums=(0, 1, 2)))(Q, QD, QDD)
    g_core = jax.grad(core, argnums=(0, 1, 2))(Q, QD, QDD)
    for a, b in zip(g_fast, g_core):
        assert np.all(np.isfinite(np.asarray(a)))
        _assert_same(a, np.asarray(b))


def test_ball_free_jvp_equals_the_cores():
    model, (Q, QD, QDD) = _gradient_tree()
    dQ = np.random.default_rng(8).normal(size=Q.shape)
    _, t_fast = jax.jvp(lambda a: batched.rnea(model, a, QD, QDD, chunk=4), (Q,), (dQ,))
    t_core = jax.jvp(
        lambda a: jax.vmap(lambda x, y, z: jk.rnea(model, x, y, z))(a, QD, QDD), (Q,), (dQ,)
    )[1]
    _assert_same(t_fast, np.asarray(t_core))


def test_large_ball_free_mass_matrix_scan_matches_mujoco():
    """Above UNROLL_MAX_BODIES a ball/free model's CRBA runs as scans and one vectorised block
    (seconds to compile): the unrolled CRBA's matrix and MuJoCo's mj_fullM."""
    import mujoco

    from jaxkin import dynamics
    from tests.test_jaxkin.test_free_joints import LARGE_KINDS, mujoco_of

    for seed, kinds in ((21, LARGE_KINDS), (22, ("ball",) + LARGE_KINDS[1:])):
        model = _ball_free_tree(seed, kinds)
        assert model.nb > dynamics.UNROLL_MAX_BODIES
        q = 1.2 * np.asarray(jk.random_configuration(model, jax.random.PRNGKey(seed)))
        M = np.asarray(jax.jit(lambda x, m=model: jk.mass_matrix(m, x))(q))
        np.testing.assert_array_equal(M, M.T)
        _assert_same(M, np.asarray(dynamics._mass_matrix_general(model, q)))
        mm, d = mujoco_of(model)
        d.qpos[:] = q
        mujoco.mj_forward(mm, d)
        M_mj = np.zeros((mm.nv, mm.nv))
        mujoco.mj_fullM(mm, d, M_mj)
        _assert_same(M, M_mj)


@pytest.mark.slow  # compiles the kernel and the core's scans for 22 and 57 bodies
@pytest.mark.parametrize("name", ("humanoid", "humanoid_CMU"))
def test_humanoids_equal_rnea(name):
    from jaxkin.data_paths import external_dir

    model = jk.Model.from_mjcf(str(external_dir("mjcf", f"{name}.xml")), dtype=jnp.float64)
    assert model.kinds[0] == "free"
    Q, QD, QDD = _ball_free_states(model, 100, 3)
    core = jax.jit(jax.vmap(lambda a, b, c: jk.rnea(model, a, b, c)))
    ref = np.asarray(core(Q, QD, QDD))
    got = jax.jit(lambda a, b, c: batched.rnea(model, a, b, c, chunk=32))(Q, QD, QDD)
    _assert_same(got, ref)
    import mujoco

    from jaxkin.io.mjcf import rigid_body_only

    mm = rigid_body_only(mujoco.MjModel.from_xml_path(str(external_dir("mjcf", f"{name}.xml"))))
    _assert_matches_mj_inverse(model, Q[:20], QD[:20], QDD[:20], got[:20], mm)
    m32 = model.astype(jnp.float32)
    args32 = [jnp.asarray(x, jnp.float32) for x in (Q, QD, QDD)]
    got32 = jax.jit(lambda a, b, c: batched.rnea(m32, a, b, c, chunk=32))(*args32)
    ref32 = np.asarray(jax.jit(jax.vmap(lambda a, b, c: jk.rnea(m32, a, b, c)))(*args32))
    _assert_same(got32, ref32, rel=TOL_F32_SAME_REL)


# ----------------------------------------------------------------------------- mass matrix
# batched.mass_matrix against jk.mass_matrix: both float64 CRBAs, another operation order; the
# issue's bar, relative to the largest entry
TOL_M_SAME_REL = 1e-12
# against MuJoCo's mj_fullM (kg m^2, O(1-10) entries): the absolute bound
TOL_M_MJ = 1e-8
# the float32 kernel against float64 (relative to the largest entry): the bar; a CRBA of
# depth <= 10 in float32 rounds at ~1e-6
TOL_M_F32_REL = 1e-5


def _mass_reference(model, Q):
    return np.asarray(jax.jit(jax.vmap(lambda q: jk.mass_matrix(model, q)))(Q))


def _assert_symmetric(M):
    M = np.asarray(M)
    np.testing.assert_array_equal(M, np.swapaxes(M, -1, -2))


def _check_mass_matrix(model, Q, **kw):
    got = jax.jit(lambda x: batched.mass_matrix(model, x, **kw))(Q)
    assert got.shape == (len(Q), model.nv, model.nv)
    _assert_symmetric(got)
    _assert_same(got, _mass_reference(model, Q), rel=TOL_M_SAME_REL)
    cnt = batched.mass_matrix_flop_count(model)
    assert cnt["sincos"] == sum(k == "revolute" for k in model.kinds) and cnt["flops"] > 0


def test_mass_matrix_random_tree(rng):
    model = random_tree(0, 6)  # generic axes, prismatic joints, rotated placements
    _check_mass_matrix(model, rng.normal(size=(70, model.nq)), chunk=16)  # 70: padding


@pytest.mark.slow  # ~20 s: compiles the 15-body kernel (every stage carries its subtree's columns)
def test_mass_matrix_gait_chain(rng):
    model = _gait_model()
    _check_mass_matrix(model, rng.normal(size=(70, model.nq)), chunk=16)
    _check_mass_matrix(model, rng.normal(size=(70, model.nq)), chunk=16, group=4)


@pytest.mark.slow  # ~6 and ~10 s of compiles; the fast tests cover free/ball/revolute (the
# armature test) and prismatic joints with generic axes (the random tree)
@pytest.mark.parametrize("kinds", BALL_FREE_KINDS)
def test_mass_matrix_ball_free_trees(kinds):
    model = _ball_free_tree(5, kinds)
    Q = _ball_free_states(model, 40, 5, scale=1.3)[0]  # quaternions off the unit sphere
    _check_mass_matrix(model, Q, chunk=8)


def test_mass_matrix_free_base_armature_float32_and_one_device():
    base = _ball_free_tree(6, ("free", "ball", "revolute"))
    model = base.replace(armature=jnp.asarray(np.linspace(0.01, 0.1, base.nv)))
    Q = _ball_free_states(model, 40, 6, scale=1.2)[0]
    got = jax.jit(lambda x: batched.mass_matrix(model, x, chunk=16))(Q)
    _assert_same(got, _mass_reference(model, Q), rel=TOL_M_SAME_REL)
    m32 = model.astype(jnp.float32)
    Q32 = jnp.asarray(Q, jnp.float32)
    dev = jax.local_devices()[:1]
    got32 = jax.jit(lambda x: batched.mass_matrix(m32, x, chunk=16, devices=dev))(Q32)
    assert got32.dtype == jnp.float32
    _assert_symmetric(got32)
    _assert_same(got32, got, rel=TOL_M_F32_REL)


def test_mass_matrix_traced_model_and_one_trace_per_batch_size(monkeypatch, rng):
    model = random_tree(4, 2, chain=True)
    calls = []
    inner = batched.mass_matrix_columns
    monkeypatch.setattr(
        batched, "mass_matrix_columns", lambda *a, **k: calls.append(1) or inner(*a, **k)
    )
    f = jax.jit(lambda m, x: batched.mass_matrix(m, x, chunk=8))  # the model traced: no folding
    for n in (20, 20, 33, 20):
        Q = rng.normal(size=(n, model.nq))
        _assert_same(f(model, Q), _mass_reference(model, Q), rel=TOL_M_SAME_REL)
    assert len(calls) == 2  # one trace per batch size, the chunks and devices inside it


def test_mass_matrix_shape_errors():
    model = random_tree(0, 3)
    with pytest.raises(ValueError, match="Q must have shape"):
        batched.mass_matrix(model, np.zeros((4, 2)))
    with pytest.raises(ValueError, match="chunk must be a positive integer"):
        batched.mass_matrix(model, np.zeros((4, 3)), chunk=0)


@pytest.mark.slow  # ~1 and ~2-4 min: compiles the kernel and the core's CRBA, 22 / 57 bodies
@pytest.mark.parametrize("name", ("humanoid", "humanoid_CMU"))
def test_humanoid_mass_matrix_equals_core_and_mujoco(name):
    import mujoco

    from jaxkin.data_paths import external_dir
    from jaxkin.io.mjcf import rigid_body_only

    path = str(external_dir("mjcf", f"{name}.xml"))
    model = jk.Model.from_mjcf(path, dtype=jnp.float64)
    Q = _ball_free_states(model, 64, 3)[0]
    got = np.asarray(jax.jit(lambda x: batched.mass_matrix(model, x, chunk=16))(Q))
    _assert_symmetric(got)
    ref = np.asarray(jax.jit(jax.vmap(lambda q: jk.mass_matrix(model, q)))(Q))
    _assert_same(got, ref, rel=TOL_M_SAME_REL)
    mm = rigid_body_only(mujoco.MjModel.from_xml_path(path))
    d = mujoco.MjData(mm)
    M_mj = np.zeros((mm.nv, mm.nv))
    for q, M in zip(Q[:16], got[:16]):
        d.qpos[:] = q
        mujoco.mj_forward(mm, d)
        mujoco.mj_fullM(mm, d, M_mj)
        np.testing.assert_allclose(M, M_mj, rtol=0, atol=TOL_M_MJ)
    if name != "humanoid":
        return  # float32 on the 27-dof humanoid only: the 57-body kernel compiles for minutes
    m32 = model.astype(jnp.float32)
    Q32 = jnp.asarray(Q, jnp.float32)
    got32 = jax.jit(lambda x: batched.mass_matrix(m32, x, chunk=16))(Q32)
    assert got32.dtype == jnp.float32
    _assert_same(got32, ref, rel=TOL_M_F32_REL)
