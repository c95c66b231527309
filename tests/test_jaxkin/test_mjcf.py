"""Model.from_mjcf / from_urdf: the vendored dm-control models and small files against MuJoCo's
own mj_inverse (qfrc_inverse) and mj_fullM, poses against mj_kinematics, Pinocchio's MJCF
parser, the documented warnings and errors, and the to_mjcf round trip."""

import warnings

import jax
import mujoco
import numpy as np
import pytest

import jaxkin as jk
from jaxkin.data_paths import external_dir
from jaxkin.export import to_mjcf
from jaxkin.io.mjcf import load, rigid_body_only
from tests.helpers import TOL_PEER, assert_close

# jaxkin vs MuJoCo on the compiled model: different operation order; torques are O(100) N m on
# the humanoid, so an absolute 1e-8 (the bound) with ~1e-13 seen
TOL_MJ = 1e-8

FAST = ("hopper", "cheetah", "walker")
SLOW = ("humanoid", "humanoid_CMU")


def path_of(name):
    return str(external_dir("mjcf", f"{name}.xml"))


def check_against_mujoco(model, info, mm, seed, fns=None):
    """rnea vs qfrc_inverse, CRBA vs mj_fullM, body poses vs mj_kinematics at a random state."""
    rigid_body_only(mm)
    d = mujoco.MjData(mm)
    rng = np.random.default_rng(seed)
    q = np.asarray(jk.random_configuration(model, jax.random.PRNGKey(seed)))
    v, a = rng.normal(size=model.nv), rng.normal(size=model.nv)
    d.qpos[:], d.qvel[:], d.qacc[:] = q, v, a
    mujoco.mj_inverse(mm, d)
    assert np.all(d.qfrc_passive == 0) and np.all(d.qfrc_constraint == 0)
    rnea = fns["rnea"] if fns else (lambda q, v, a: jk.rnea(model, q, v, a))
    M_fn = fns["M"] if fns else (lambda q: jk.mass_matrix(model, q))
    assert_close(rnea(q, v, a), d.qfrc_inverse, TOL_MJ, what="rnea vs qfrc_inverse")
    M = np.zeros((mm.nv, mm.nv))
    mujoco.mj_fullM(mm, d, M)
    assert_close(M_fn(q), M, TOL_MJ, what="CRBA vs mj_fullM")
    R, p = jk.forward_kinematics(model, q)
    for b in range(1, mm.nbody):
        k = info.body_index[mm.body(b).name]
        if k < 0:
            continue
        Ro, po = info.body_offset[mm.body(b).name]
        assert_close(p[k] + R[k] @ po, d.xpos[b], 1e-12, what="body origin")
        assert_close(R[k] @ Ro, d.xmat[b].reshape(3, 3), 1e-12, what="body orientation")


@pytest.mark.parametrize("name", FAST)
def test_vendored_planar_models_match_mujoco(name):
    model, info = load(path_of(name))
    mm = mujoco.MjModel.from_xml_path(path_of(name))
    assert (model.nq, model.nv) == (mm.nq, mm.nv)
    assert model.names == tuple(mm.joint(j).name for j in range(mm.njnt))
    assert model.armature is not None or not np.any(mm.dof_armature)
    for seed in range(2):
        check_against_mujoco(model, info, mm, seed)


@pytest.mark.slow
@pytest.mark.parametrize("name", SLOW)
def test_vendored_humanoids_match_mujoco(name):
    model, info = load(path_of(name))
    mm = mujoco.MjModel.from_xml_path(path_of(name))
    assert model.kinds[0] == "free" and (model.nq, model.nv) == (mm.nq, mm.nv)
    fns = dict(
        rnea=jax.jit(lambda q, v, a: jk.rnea(model, q, v, a)),
        M=jax.jit(lambda q: jk.mass_matrix(model, q)),
    )
    for seed in range(2):
        check_against_mujoco(model, info, mm, seed, fns)


@pytest.mark.slow
def test_humanoid_matches_pinocchio_mjcf_parser():
    """Pinocchio builds the humanoid from the same file (its free-flyer velocity is local)."""
    import pinocchio as pin
    from scipy.spatial.transform import Rotation

    path = path_of("humanoid")
    model = jk.Model.from_mjcf(path)
    pm = pin.buildModelFromMJCF(path)
    assert pm.nv == model.nv
    pm.armature[:] = np.asarray(model.armature)
    data = pm.createData()
    rng = np.random.default_rng(0)
    q = np.asarray(jk.random_configuration(model, jax.random.PRNGKey(0)))
    v, a = rng.normal(size=model.nv), rng.normal(size=model.nv)
    R = Rotation.from_quat(np.r_[q[4:7], q[3]]).as_matrix()
    vl = R.T @ v[:3]
    qp = np.r_[q[:3], q[4:7], q[3], q[7:]]
    vp = np.r_[vl, v[3:]]
    ap = np.r_[R.T @ a[:3] - np.cross(v[3:6], vl), a[3:]]
    T = np.eye(model.nv)
    T[:3, :3] = R
    tau = jax.jit(lambda q, v, a: jk.rnea(model, q, v, a))(q, v, a)
    assert_close(T.T @ np.asarray(tau), pin.rnea(pm, data, qp, vp, ap), TOL_MJ)
    Mp = pin.crba(pm, data, qp)
    Mp = np.triu(Mp) + np.triu(Mp, 1).T
    M = jax.jit(lambda q: jk.mass_matrix(model, q))(q)
    assert_close(T.T @ np.asarray(M) @ T, Mp, TOL_MJ)


# a body with three joints (anchors, a hinge with ref), a welded child, a ball, armature
XML = """
<mujoco model="t">
  <option gravity="0.3 -0.2 -9.7"/>
  <worldbody>
    <body name="static" pos="0 0 1" euler="0.1 0 0">
      <body name="a" pos="0.1 0.2 0.3" quat="0.9 0.1 0.3 0.2">
        <joint name="h0" type="hinge" axis="0 1 0" pos="0.05 0 0" ref="0.4" armature="0.02"/>
        <joint name="s0" type="slide" axis="1 1 0" ref="0.1"/>
        <joint name="h1" type="hinge" axis="1 0 0.5" pos="0 0.1 -0.02"/>
        <geom type="capsule" size="0.05" fromto="0 0 0 0.3 0 0"/>
        <body name="welded" pos="0.3 0 0" euler="0 0.5 0">
          <geom type="box" size="0.05 0.1 0.02" pos="0.02 0 0"/>
          <body name="b" pos="0.1 0 0">
            <joint name="ball" type="ball" pos="0.02 0.01 0"/>
            <inertial pos="0.1 0 0" mass="0.7" fullinertia="0.02 0.025 0.03 0.001 0 0.002"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_joint_chains_welds_ref_anchor_armature_match_mujoco():
    model, info = load(XML)
    mm = mujoco.MjModel.from_xml_string(XML)
    assert model.names == ("h0", "s0", "h1", "ball")
    assert model.kinds == ("revolute", "prismatic", "revolute", "ball")
    assert model.massless == (True, True, False, False)
    assert info.body_index == {"static": -1, "a": 2, "welded": 2, "b": 3}
    assert info.joint_index["ball"] == 3
    assert_close(model.gravity, [0.3, -0.2, -9.7], 0.0)
    assert_close(model.armature, [0.02, 0, 0, 0, 0, 0], 0.0)
    for seed in range(3):
        check_against_mujoco(model, info, mm, seed)


def test_round_trip_through_to_mjcf():
    model = jk.Model.from_mjcf(XML)
    back, _ = load(to_mjcf(model))
    q = np.asarray(jk.random_configuration(model, jax.random.PRNGKey(0)))
    v = np.random.default_rng(0).normal(size=model.nv)
    assert back.kinds == model.kinds and (back.nq, back.nv) == (model.nq, model.nv)
    assert_close(jk.rnea(back, q, v, v), jk.rnea(model, q, v, v), TOL_PEER)
    assert_close(jk.mass_matrix(back, q), jk.mass_matrix(model, q), TOL_PEER)
    # a free root and ball joints built in code survive the round trip
    joints = [jk.Joint("free"), jk.Joint("ball", parent=0, origin=(0.1, 0.2, 0.0))]
    bodies = [
        jk.Body(1.2, com=(0.01, 0, 0), inertia=(0.1, 0.2, 0.25)),
        jk.Body(0.5, (0, 0, 0.1), (0.01, 0.02, 0.02)),
    ]
    fb = jk.Model.from_tree(joints, bodies, armature=[0.0] * 6 + [0.03] * 3)
    fb2 = jk.Model.from_mjcf(to_mjcf(fb))
    assert fb2.kinds == ("free", "ball")
    q = np.asarray(jk.random_configuration(fb, jax.random.PRNGKey(1)))
    v = np.random.default_rng(1).normal(size=fb.nv)
    assert_close(jk.rnea(fb2, q, v, v), jk.rnea(fb, q, v, v), TOL_PEER)
    assert_close(jk.mass_matrix(fb2, q), jk.mass_matrix(fb, q), TOL_PEER)


URDF = """<?xml version="1.0"?>
<robot name="arm2">
  <link name="base"/>
  <link name="l1">
    <inertial><origin xyz="0 0 0.2" rpy="0.1 0 0"/><mass value="2.0"/>
      <inertia ixx="0.03" ixy="0.001" ixz="0" iyy="0.031" iyz="0" izz="0.005"/></inertial>
  </link>
  <link name="l2">
    <inertial><origin xyz="0 0.05 0.15"/><mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.011" iyz="0" izz="0.002"/></inertial>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.4" rpy="0.2 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
</robot>
"""


def test_urdf_matches_mujoco(tmp_path):
    f = tmp_path / "arm2.urdf"
    f.write_text(URDF)
    model, info = load(str(f))
    assert model.names == ("j1", "j2") and model.kinds == ("revolute", "revolute")
    assert_close(jk.Model.from_urdf(str(f)).mass, [2.0, 1.0], 0.0)
    check_against_mujoco(model, info, mujoco.MjModel.from_xml_path(str(f)), 0)


def test_unsupported_elements_warn_or_raise():
    xml = """
    <mujoco>
      <worldbody>
        <body name="a"><joint name="h" axis="0 0 1"/><geom size="0.1"/><site name="s1"/>
          <body name="b" pos="0 0 0.3"><joint name="h2" axis="0 1 0"/><geom size="0.1"/>
            <site name="s2"/></body></body>
      </worldbody>
      <tendon><spatial name="t"><site site="s1"/><site site="s2"/></spatial></tendon>
      <equality><joint joint1="h" joint2="h2"/></equality>
      <actuator><general joint="h" dyntype="filter" dynprm="0.1"/></actuator>
    </mujoco>"""
    with pytest.warns(UserWarning) as rec:
        model = jk.Model.from_mjcf(xml)
    text = " ".join(str(w.message) for w in rec)
    assert "1 tendon(s) ignored" in text
    assert "1 equality constraint(s) ignored" in text
    assert "1 actuator(s) with activation dynamics ignored" in text
    assert model.nv == 2
    with pytest.raises(ValueError, match="tendon"):
        jk.Model.from_mjcf(xml, strict=True)
    # a plain motor does not change the dynamics: no warning
    plain = xml.split("<tendon>")[0] + '<actuator><motor joint="h"/></actuator></mujoco>'
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        jk.Model.from_mjcf(plain)


def test_malformed_and_bad_sources(tmp_path):
    bad = tmp_path / "broken.xml"
    bad.write_text("<mujoco><worldbody><body><joint type='hinge'/></worldbody></mujoco>")
    with pytest.raises(ValueError, match=r"broken\.xml: MuJoCo could not compile it: .*"):
        jk.Model.from_mjcf(str(bad))
    with pytest.raises(FileNotFoundError, match="no such file"):
        jk.Model.from_mjcf(str(tmp_path / "missing.xml"))
    with pytest.raises(ValueError, match="source must be a file path, an XML string"):
        jk.Model.from_mjcf(3)
    with pytest.raises(ValueError, match="no joints"):
        jk.Model.from_mjcf("<mujoco><worldbody><body><geom size='1'/></body></worldbody></mujoco>")


@pytest.fixture(scope="module")
def panda():
    path = str(external_dir("mjcf", "panda", "panda.urdf"))
    # the second finger's <mimic> becomes a MuJoCo equality constraint: ignored, with a warning
    with pytest.warns(UserWarning, match="panda.urdf: 1 equality constraint"):
        model, info = load(path)
    return path, model, info


def test_vendored_panda_urdf_matches_mujoco_and_pinocchio(panda):
    """The Panda arm URDF: MuJoCo's compile against mj_inverse, and Pinocchio's own URDF
    parser (an independent reading of the same file) against jaxkin."""
    import pinocchio as pin

    path, model, info = panda
    assert model.nv == 9 and model.names[0] == "panda_joint1"
    fns = dict(
        rnea=jax.jit(lambda q, v, a: jk.rnea(model, q, v, a)),
        M=jax.jit(lambda q: jk.mass_matrix(model, q)),
    )
    check_against_mujoco(model, info, mujoco.MjModel.from_xml_path(path), 0, fns)
    pm = pin.buildModelFromUrdf(path)
    assert [pm.names[i] for i in range(1, pm.njoints)] == list(model.names)
    data = pm.createData()
    rng = np.random.default_rng(1)
    q = np.asarray(jk.random_configuration(model, jax.random.PRNGKey(1), distance=0.04))
    v, a = rng.normal(size=9), rng.normal(size=9)
    assert_close(fns["rnea"](q, v, a), pin.rnea(pm, data, q, v, a), TOL_MJ, what="Pinocchio")
    Mp = pin.crba(pm, data, q)
    assert_close(fns["M"](q), np.triu(Mp) + np.triu(Mp, 1).T, TOL_MJ, what="Pinocchio CRBA")
