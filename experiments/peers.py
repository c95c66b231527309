"""The peers used as oracles: a jaxkin Model as a Pinocchio model, MuJoCo inverse dynamics.

Pinocchio orders spatial vectors [linear; angular] and expresses external forces in each joint's
local frame; both are converted here. Pinocchio comes with the ``test`` extra.
"""

from __future__ import annotations

import numpy as np

from jaxkin.model import Model


def to_pinocchio(model: Model, aligned: bool = False):
    """A Pinocchio model with the same joints, placements, inertias and gravity.

    ``aligned=True`` uses Pinocchio's aligned joints (RX/RY/RZ, PX/PY/PZ) where an axis is +x,
    +y or +z, as a Pinocchio user would (the fair choice for benchmarks); otherwise every joint is
    Pinocchio's generic unaligned joint.
    """
    import pinocchio as pin

    pm = pin.Model()
    ids = []
    axis = np.asarray(model.axis, float)
    for i in range(model.nb):
        parent = 0 if model.parents[i] < 0 else ids[model.parents[i]]
        placement = pin.SE3(
            np.asarray(model.rotation[i], float), np.asarray(model.origin[i], float)
        )
        ax = axis[i]
        rev = model.kinds[i] == "revolute"
        code, sign = model.axis_code[i], model.axis_sign[i]
        if aligned and code >= 0 and sign > 0:
            cls = (
                (pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ)
                if rev
                else (pin.JointModelPX, pin.JointModelPY, pin.JointModelPZ)
            )
            jm = cls[code]()
        elif rev:
            jm = pin.JointModelRevoluteUnaligned(ax)
        else:
            jm = pin.JointModelPrismaticUnaligned(ax)
        jid = pm.addJoint(parent, jm, placement, f"j{i}")
        inertia = pin.Inertia(
            float(model.mass[i]),
            np.asarray(model.com[i], float),
            np.asarray(model.inertia[i], float),
        )
        pm.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        ids.append(jid)
    pm.gravity = pin.Motion(np.asarray(model.gravity, float), np.zeros(3))
    return pm


def pinocchio_rnea(pm, q, qd, qdd, f_ext_world=None):
    """Pinocchio's rnea; ``f_ext_world`` (nb, 6) [moment about world origin; force], world frame."""
    import pinocchio as pin

    data = pm.createData()
    q, qd, qdd = (np.asarray(x, float) for x in (q, qd, qdd))
    if f_ext_world is None:
        return pin.rnea(pm, data, q, qd, qdd)
    pin.forwardKinematics(pm, data, q)
    fext = pin.StdVec_Force()
    fext.append(pin.Force.Zero())
    for i in range(1, pm.njoints):
        n_O, F = (
            np.asarray(f_ext_world[i - 1, :3], float),
            np.asarray(f_ext_world[i - 1, 3:], float),
        )
        oMi = data.oMi[i]
        # world wrench about the origin -> local frame about the joint origin
        f_world = pin.Force(F, n_O)
        fext.append(oMi.actInv(f_world))
    return pin.rnea(pm, data, q, qd, qdd, fext)


def pinocchio_crba(pm, q):
    import pinocchio as pin

    data = pm.createData()
    M = pin.crba(pm, data, np.asarray(q, float))
    return np.triu(M) + np.triu(M, 1).T


def mujoco_inverse(model: Model, q, qd, qdd):
    """MuJoCo's mj_inverse on the exported MJCF, in jaxkin's body order.

    MuJoCo numbers the dofs depth-first (see :func:`jaxkin.export.to_mjcf`); the state goes in
    and the torques come out through :func:`mjcf_dof_index`, so any topological numbering works.
    """
    import mujoco

    from jaxkin.export import to_mjcf

    mm = mujoco.MjModel.from_xml_string(to_mjcf(model))
    md = mujoco.MjData(mm)
    dof = mjcf_dof_index(mm, model.nb)
    md.qpos[dof] = q
    md.qvel[dof] = qd
    md.qacc[dof] = qdd
    mujoco.mj_inverse(mm, md)
    return md.qfrc_inverse[dof].copy()


def mjcf_dof_index(mm, nb: int) -> np.ndarray:
    """MuJoCo dof index of each jaxkin joint (MuJoCo numbers dofs depth-first)."""
    return np.array([mm.joint(f"j{i}").dofadr[0] for i in range(nb)])


class OpenSimPeer:
    """An OpenSim model of a jaxkin model (``jk.export.to_osim``) for inverse dynamics.

    Attributes:
        model: the ``opensim.Model`` (system initialised); state: its ``SimTK::State``.
        coordinates: the OpenSim coordinates ``q<i>`` in the jaxkin joint order.
        u_index: (nb,) OpenSim's U (speed) index of each jaxkin coordinate ``q<i>`` (OpenSim
            orders its coordinates by its own tree walk, not by the jaxkin body order).
    """

    def __init__(self, model: Model):
        import os
        import tempfile

        import opensim as osim

        from jaxkin.export import to_osim

        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "model.osim")
            with open(path, "w") as fh:
                fh.write(to_osim(model))
            self.model = osim.Model(path)
        self.state = self.model.initSystem()
        self.nb = model.nb
        self.coordinates = [self.model.getCoordinateSet().get(f"q{i}") for i in range(model.nb)]
        self._solver = osim.InverseDynamicsSolver(self.model)
        self.u_index = self._find_u_index()

    def _find_u_index(self):
        """Set each coordinate's speed alone to 1 and read where it lands in U."""
        out = []
        for i in range(self.nb):
            for c in self.coordinates:
                c.setSpeedValue(self.state, 0.0)
            self.coordinates[i].setSpeedValue(self.state, 1.0)
            U = self.state.getU()
            u = np.array([U.get(k) for k in range(self.state.getNU())])
            if np.count_nonzero(u) != 1:
                raise RuntimeError(f"coordinate q{i} maps to {np.count_nonzero(u)} speeds")
            out.append(int(np.flatnonzero(u)[0]))
        if sorted(out) != list(range(self.nb)):
            raise RuntimeError(f"OpenSim speeds do not map one-to-one: {out}")
        return np.array(out)

    def set_state(self, q, qd):
        """Set every coordinate's value and speed (jaxkin order) and realise velocities."""
        for i, c in enumerate(self.coordinates):
            c.setValue(self.state, float(q[i]), False)
            c.setSpeedValue(self.state, float(qd[i]))
        self.model.realizeVelocity(self.state)

    def inverse(self, q, qd, qdd):
        """OpenSim's generalized forces (N m or N) in the jaxkin joint order."""
        import opensim as osim

        self.set_state(q, qd)
        udot = osim.Vector(self.nb, 0.0)
        for i in range(self.nb):
            udot.set(int(self.u_index[i]), float(qdd[i]))
        tau = self._solver.solve(self.state, udot)
        return np.array([tau.get(k) for k in range(tau.size())])[self.u_index]
