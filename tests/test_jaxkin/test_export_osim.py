"""jk.export.to_osim: OpenSim's own inverse dynamics on the exported model equals jk.rnea.

OpenSim (Simbody) is an independent implementation of rigid-body inverse dynamics: the exported
document is loaded with ``opensim.Model``, states are set through the coordinate names ``q<i>``
and ``opensim.InverseDynamicsSolver`` gives the generalised forces, mapped back to the jaxkin
order through each coordinate's U index (OpenSim orders them by its multibody tree).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin as jk
from experiments.peers import OpenSimPeer
from jaxkin.mechanisms import gait_chain as gc
from jaxkin.testing import random_tree
from tests.helpers import off_axis_gait_design

osim = pytest.importorskip("opensim")

# issue 14: OpenSim's inverse dynamics equals ours to 1e-8, absolute, scaled by max(1, |tau|)
TOL_OSIM = 1e-8
# body poses from OpenSim's kinematics against jk.forward_kinematics (m and rotation entries)
TOL_POSE = 1e-12
N_STATES = 20


def _compare(model, rng, n=N_STATES):
    """Largest |tau_osim - tau_jaxkin| / max(1, |tau|) over random states and gravity alone."""
    peer = OpenSimPeer(model)
    assert peer.model.getNumCoordinates() == model.nb
    rnea = jax.jit(jk.rnea)  # one compilation per model, states looped
    err, scale_max = 0.0, 0.0
    z = np.zeros(model.nb)
    for k in range(n):
        q = rng.uniform(-1.5, 1.5, model.nb)
        qd = rng.uniform(-2.0, 2.0, model.nb)
        qdd = rng.uniform(-5.0, 5.0, model.nb)
        # every fourth state: gravity alone (qd = qdd = 0)
        if k % 4 == 0:
            qd, qdd = z, z
        ours = np.asarray(rnea(model, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd)))
        ref = peer.inverse(q, qd, qdd)
        scale = max(1.0, np.abs(ours).max())
        err = max(err, np.abs(ours - ref).max() / scale)
        scale_max = max(scale_max, np.abs(ours).max())
    assert scale_max > 1.0  # the torques are not trivially small
    return err


@pytest.mark.parametrize("side", ["left", "right"])
def test_gait_chain_inverse_dynamics_equals_opensim(side, rng):
    d = off_axis_gait_design(added_mass=4.0, added_mass_frac=0.6, added_mass_side="left")
    model = gc.build(d, side)
    assert model.nb == 15
    assert any(model.massless)  # the free root's massless intermediate bodies are exported
    err = _compare(model, rng)
    assert err < TOL_OSIM, err


def test_gait_two_leg_tree_equals_opensim(rng):
    model = gc.build_tree(off_axis_gait_design(added_mass=2.0, added_mass_frac=0.5))
    assert model.nb == 24
    err = _compare(model, rng, n=8)
    assert err < TOL_OSIM, err


# one random topology (a branching tree, bodies not numbered depth-first, both joint kinds);
# exploit_structure=False keeps the static structure equal across seeds: one compilation
RANDOM_PARENTS = (-1, 0, 0, 1, -1, 3, 2, 4, 1)
RANDOM_KINDS = (
    "revolute",
    "prismatic",
    "revolute",
    "revolute",
    "prismatic",
    "revolute",
    "prismatic",
    "revolute",
    "revolute",
)


def test_random_trees_inverse_dynamics_equal_opensim(rng):
    errs = []
    for seed, gravity in [(0, (0.0, 0.0, -9.81)), (1, (1.0, -3.0, -9.0)), (2, (0.0, -9.81, 0.0))]:
        model = random_tree(
            seed,
            len(RANDOM_PARENTS),
            parents=RANDOM_PARENTS,
            kinds=RANDOM_KINDS,
            gravity=gravity,
            exploit_structure=False,
        )
        errs.append(_compare(model, rng, n=12))
    assert max(errs) < TOL_OSIM, errs


def test_gravity_is_written_and_used(rng):
    """Gravity alone, with gravity switched off: OpenSim's torques vanish as ours do."""
    model = random_tree(4, 5, p_prismatic=0.4)
    peer = OpenSimPeer(model)
    g = peer.model.getGravity()
    np.testing.assert_array_equal([g.get(k) for k in range(3)], np.asarray(model.gravity))
    q, z = rng.uniform(-1, 1, model.nb), np.zeros(model.nb)
    tau_g = peer.inverse(q, z, z)
    assert np.abs(tau_g).max() > 1.0
    m0 = model.replace(gravity=jnp.zeros(3))
    tau0 = OpenSimPeer(m0).inverse(q, z, z)
    assert np.abs(tau0).max() < TOL_OSIM


def test_body_frames_and_coordinates_match(rng):
    """Names, coordinate types and each body's pose in ground agree with forward kinematics."""
    model = random_tree(5, 8, p_prismatic=0.4, depth_first=False)
    peer = OpenSimPeer(model)
    om, state = peer.model, peer.state
    cs = om.getCoordinateSet()
    for i, kind in enumerate(model.kinds):
        mt = cs.get(f"q{i}").getMotionType()
        want = osim.Coordinate.Rotational if kind == "revolute" else osim.Coordinate.Translational
        assert mt == want, (i, kind, mt)
    q = rng.uniform(-1.5, 1.5, model.nb)
    peer.set_state(q, np.zeros(model.nb))
    R, p = jk.forward_kinematics(model, jnp.asarray(q))
    for i in range(model.nb):
        X = om.getBodySet().get(f"b{i}").getTransformInGround(state)
        pos = np.array([X.p().get(k) for k in range(3)])
        rot = np.array([[X.R().get(r, c) for c in range(3)] for r in range(3)])
        np.testing.assert_allclose(pos, np.asarray(p[i]), atol=TOL_POSE, rtol=0)
        np.testing.assert_allclose(rot, np.asarray(R[i]), atol=TOL_POSE, rtol=0)


def test_massless_bodies_and_rotor(rng):
    """Massless links between coordinates, a massless leaf, and a pure rotor (zero mass, nonzero
    inertia: written with MASS_FLOOR since OpenSim would zero its inertia)."""
    joints = [
        jk.Joint("revolute", (0, 0, 1)),
        jk.Joint("revolute", (1, 0, 0), parent=0),
        jk.Joint("prismatic", (0, 0.6, 0.8), parent=1, origin=(0.1, 0.2, 0.0)),
        jk.Joint("revolute", (0, 1, 0), parent=2, origin=(0, 0, -0.4)),
        jk.Joint("revolute", (0.0, 0.8, -0.6), parent=2, origin=(0.2, 0, 0.1)),
    ]
    bodies = [
        jk.Body(0.0),
        jk.Body(0.0),
        jk.Body(2.0, com=(0.0, 0.1, -0.2), inertia=np.diag([0.02, 0.03, 0.04])),
        jk.Body(0.0, inertia=np.diag([0.01, 0.02, 0.025])),
        jk.Body(0.0),
    ]
    model = jk.Model.from_tree(joints, bodies)
    xml = jk.export.to_osim(model)
    assert xml.count("nonzero rotational inertia") == 1
    err = _compare(model, rng)
    assert err < TOL_OSIM, err


def test_bad_input_raises():
    model = random_tree(6, 3)
    with pytest.raises(ValueError, match="model.mass must be finite"):
        jk.export.to_osim(model.replace(mass=model.mass.at[1].set(jnp.nan)))
    with pytest.raises(ValueError, match="model.rotation\\[0\\] must be a rotation matrix"):
        jk.export.to_osim(model.replace(rotation=model.rotation.at[0].set(2.0 * jnp.eye(3))))
    batched = jax.tree_util.tree_map(lambda x: jnp.stack([x, x]), model)
    with pytest.raises(ValueError, match="one unbatched model"):
        jk.export.to_osim(batched)
    with pytest.raises(ValueError, match="concrete values"):
        jax.jit(lambda m: jnp.zeros(len(jk.export.to_osim(m))))(model)
    with pytest.raises(ValueError, match="name must be"):
        jk.export.to_osim(model, name="my model")
