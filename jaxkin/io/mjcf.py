"""A :class:`jaxkin.Model` from an MJCF or URDF file, read through MuJoCo's own compiler.

``mujoco.MjModel`` compiles the file (MJCF, or URDF, which MuJoCo also parses): masses, centres
of mass and inertias are the compiled ones (MuJoCo infers them from the geoms where the file has
no ``<inertial>``), placements are the compiled ``body_pos``/``body_quat``, joints the compiled
``jnt_type``/``jnt_axis``/``jnt_pos``, the armature ``dof_armature``, the gravity
``opt.gravity``. This module maps that compiled tree onto jaxkin's one-joint-per-body tree:

- a body with several joints becomes a chain of bodies, one per joint, the intermediate ones
  massless, in MuJoCo's joint order;
- a body without joints (welded to its parent) is merged into the body it is welded to (its
  mass, COM and inertia added by the parallel-axis theorem); bodies welded to the world
  (static bodies, mocap bodies) carry no dynamics and are dropped;
- a joint frame sits at the MuJoCo joint's anchor (``jnt_pos``), so a jaxkin body's origin is
  the anchor of its joint, and the MuJoCo body's frame is the jaxkin body's frame translated
  by -jnt_pos (:class:`MjcfInfo` gives every MuJoCo body's jaxkin index and offset);
- a hinge or slide with a reference position (``qpos0`` != 0, MJCF ``ref``) has the reference
  folded into its placement, so jaxkin's q equals MuJoCo's ``qpos`` (MuJoCo uses qpos - qpos0);
- hinge -> "revolute", slide -> "prismatic", ball -> "ball", free -> "free" (world frame,
  MuJoCo's layout).

The Model keeps MuJoCo's ``qpos``/``qvel`` layout and conventions, so ``MjData.qpos``, ``qvel``
and ``qacc`` pass to ``jk.rnea`` unchanged and its torques equal MuJoCo's ``qfrc_inverse`` of
the rigid-body dynamics: MuJoCo's passive forces (joint springs and dampers, gravity
compensation, fluid forces) and constraint forces (contacts, joint limits, equality
constraints) are not rigid-body dynamics and are not in the Model. Compare with ``mj_inverse``
after :func:`rigid_body_only` (disables constraints, springs and dampers).

Elements that the Model cannot represent, and what happens (a warning names the element and
how many there are; ``strict=True`` turns each warning into a ValueError):

- tendons, equality constraints, gravity compensation, fluid forces (``opt.density`` or
  ``opt.viscosity`` > 0), actuators with activation dynamics (``dyntype`` != none): ignored,
  with a warning. Plain actuators (motors, servos without activation dynamics) only map
  controls to forces, they do not change the rigid-body dynamics: ignored silently.
- flexes (deformable bodies): refused (ValueError).
- a free joint below a moving body: refused (ValueError; MuJoCo's free-joint position is in
  the world while its velocity adds the parent's).

References:
    MuJoCo documentation, "Modeling: MJCF" and "Computation" (mj_kinematics, mj_inverse,
    mj_fullM), https://mujoco.readthedocs.io.
"""

from __future__ import annotations

import dataclasses
import os
import warnings

import numpy as np

__all__ = ["MjcfInfo", "from_mjcf", "from_urdf", "from_mjmodel", "load", "rigid_body_only"]


@dataclasses.dataclass(frozen=True)
class MjcfInfo:
    """How the MuJoCo model maps onto the jaxkin Model.

    Attributes:
        body_index: MuJoCo body name -> jaxkin body index whose frame carries it (-1: the world,
            for bodies welded to the world).
        body_offset: MuJoCo body name -> (R (3, 3), p (3,)): the MuJoCo body frame in that
            jaxkin body's frame (a point x in the MuJoCo body is R x + p in the jaxkin body).
        joint_index: MuJoCo joint name -> jaxkin body index of that joint.
        ignored: descriptions of the elements that were ignored (the warnings' text).
    """

    body_index: dict
    body_offset: dict
    joint_index: dict
    ignored: tuple


def _quat_to_matrix(q):
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _axis_angle(u, a):
    u = np.asarray(u, float)
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K


def rigid_body_only(mjmodel):
    """Disable MuJoCo's constraints, springs and dampers on ``mjmodel`` (in place), so that
    ``mj_inverse``'s ``qfrc_inverse`` is the rigid-body inverse dynamics M qacc + bias (with
    armature) that ``jk.rnea`` computes. Returns ``mjmodel``."""
    import mujoco

    if not isinstance(mjmodel, mujoco.MjModel):
        raise ValueError(f"mjmodel must be a mujoco.MjModel, got {type(mjmodel).__name__}")
    D = mujoco.mjtDisableBit
    mjmodel.opt.disableflags |= int(D.mjDSBL_CONSTRAINT | D.mjDSBL_SPRING | D.mjDSBL_DAMPER)
    return mjmodel


def _compile(source, what: str):
    import mujoco

    if isinstance(source, mujoco.MjModel):
        return source, "<MjModel>"
    if isinstance(source, os.PathLike) or (
        isinstance(source, str) and not source.lstrip().startswith("<")
    ):
        path = os.fspath(source)
        if not os.path.exists(path):
            raise FileNotFoundError(f"{what}: no such file {path}")
        try:
            return mujoco.MjModel.from_xml_path(path), path
        except ValueError as e:
            raise ValueError(f"{path}: MuJoCo could not compile it: {e}") from None
    if isinstance(source, str):
        try:
            return mujoco.MjModel.from_xml_string(source), "<xml string>"
        except ValueError as e:
            raise ValueError(f"<xml string>: MuJoCo could not compile it: {e}") from None
    raise ValueError(
        f"{what} must be a file path, an XML string or a mujoco.MjModel, got {type(source).__name__}"
    )


def _unsupported(mm, where: str):
    """(warnings, errors) for the elements the Model cannot represent."""
    import mujoco

    warn, err = [], []
    if mm.ntendon:
        warn.append(f"{mm.ntendon} tendon(s) ignored (passive/actuator forces, not rigid-body)")
    if mm.neq:
        warn.append(f"{mm.neq} equality constraint(s) ignored")
    if mm.nu and np.any(mm.actuator_dyntype != int(mujoco.mjtDyn.mjDYN_NONE)):
        n = int(np.sum(mm.actuator_dyntype != int(mujoco.mjtDyn.mjDYN_NONE)))
        warn.append(f"{n} actuator(s) with activation dynamics ignored")
    if np.any(mm.body_gravcomp != 0):
        warn.append("gravity compensation (body gravcomp) ignored")
    if mm.opt.density > 0 or mm.opt.viscosity > 0:
        warn.append("fluid forces (option density/viscosity) ignored")
    if getattr(mm, "nflex", 0):
        err.append(f"{mm.nflex} flex(es) (deformable bodies) cannot be represented")
    return [f"{where}: {w}" for w in warn], [f"{where}: {e}" for e in err]


def load(source, dtype=None, exploit_structure: bool = True, strict: bool = False):
    """Compile an MJCF/URDF file (or XML string, or a ``mujoco.MjModel``) into a Model.

    Args:
        source: a path to an .xml (MJCF) or .urdf file, an MJCF/URDF XML string, or a compiled
            ``mujoco.MjModel``.
        dtype: float dtype of the Model's leaves (default: JAX's default float).
        exploit_structure: as in :meth:`jaxkin.Model.from_tree`.
        strict: raise ValueError instead of warning for ignored elements.
    Returns:
        (model, info): the :class:`jaxkin.Model` (MuJoCo's qpos/qvel layout) and
        :class:`MjcfInfo`.
    Raises:
        FileNotFoundError: no such file.
        ValueError: MuJoCo's compiler message with the file name (malformed file); an element
            that cannot be represented (see the module docstring); a bad ``source`` type.
    """
    import mujoco

    import jaxkin as jk

    mm, where = _compile(source, "source")
    warn, err = _unsupported(mm, where)
    if err or (strict and warn):
        raise ValueError("; ".join(err + (warn if strict else [])))
    for w in warn:
        warnings.warn(w, stacklevel=3)
    if mm.nv == 0:
        raise ValueError(f"{where}: the model has no joints (nothing moves)")

    def name(kind, i, fallback):
        return mujoco.mj_id2name(mm, kind, i) or fallback

    OBJ_BODY, OBJ_JOINT = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_JOINT
    JT = mujoco.mjtJoint
    joints, acc, names = [], [], []  # acc: per jaxkin body [m, h (3,), J (3, 3)] about its origin
    attach = {0: (-1, np.eye(3), np.zeros(3))}  # MuJoCo body -> (jaxkin index, R, p)
    body_index, body_offset, joint_index = {}, {}, {}
    for b in range(1, mm.nbody):
        k, R, p = attach[int(mm.body_parentid[b])]
        # the body frame at qpos0 in jaxkin body k's frame
        Rb = R @ _quat_to_matrix(mm.body_quat[b])
        pb = p + R @ mm.body_pos[b]
        bname = name(OBJ_BODY, b, f"body{b}")
        for jid in range(mm.body_jntadr[b], mm.body_jntadr[b] + mm.body_jntnum[b]):
            jt = int(mm.jnt_type[jid])
            jname = name(OBJ_JOINT, jid, f"{bname}_joint{jid - mm.body_jntadr[b]}")
            a = np.asarray(mm.jnt_pos[jid], float)
            u = np.asarray(mm.jnt_axis[jid], float)
            ref = float(mm.qpos0[mm.jnt_qposadr[jid]])
            if jt == JT.mjJNT_FREE:
                if k != -1 or mm.body_jntnum[b] != 1:
                    raise ValueError(
                        f"{where}: free joint {jname!r} must be the only joint of a body "
                        "attached to the world"
                    )
                joints.append(jk.Joint("free", parent=-1, name=jname))
                Rb, pb = np.eye(3), np.zeros(3)
            elif jt == JT.mjJNT_BALL:
                joints.append(
                    jk.Joint("ball", parent=k, origin=pb + Rb @ a, rotation=Rb, name=jname)
                )
                Rb, pb = np.eye(3), -a
            elif jt == JT.mjJNT_HINGE:
                # R(u, q - ref) = R(u, -ref) R(u, q): the reference folds into the placement
                joints.append(
                    jk.Joint(
                        "revolute",
                        axis=u,
                        parent=k,
                        origin=pb + Rb @ a,
                        rotation=Rb @ _axis_angle(u, -ref),
                        name=jname,
                    )
                )
                Rb, pb = np.eye(3), -a
            elif jt == JT.mjJNT_SLIDE:
                joints.append(
                    jk.Joint(
                        "prismatic",
                        axis=u,
                        parent=k,
                        origin=pb - ref * (Rb @ u),
                        rotation=Rb,
                        name=jname,
                    )
                )
                Rb, pb = np.eye(3), np.zeros(3)
            else:  # pragma: no cover - MuJoCo has four joint types
                raise ValueError(f"{where}: joint {jname!r} has an unknown type {jt}")
            k = len(joints) - 1
            acc.append([0.0, np.zeros(3), np.zeros((3, 3))])
            names.append(jname)
            joint_index[jname] = k
        attach[b] = (k, Rb, pb)
        body_index[bname] = k
        body_offset[bname] = (Rb, pb)
        if k >= 0 and (mm.body_mass[b] > 0 or np.any(mm.body_inertia[b] > 0)):
            m = float(mm.body_mass[b])
            c = pb + Rb @ mm.body_ipos[b]
            Ri = Rb @ _quat_to_matrix(mm.body_iquat[b])
            Ic = Ri @ np.diag(mm.body_inertia[b]) @ Ri.T
            acc[k][0] += m
            acc[k][1] = acc[k][1] + m * c
            # inertia about the jaxkin body origin (parallel axis)
            acc[k][2] = acc[k][2] + Ic + m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
    bodies = []
    for m, h, J in acc:
        if m > 0:
            c = h / m
            Ic = J - m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
            Ic = 0.5 * (Ic + Ic.T)
        else:
            c, Ic = np.zeros(3), J
        bodies.append(jk.Body(mass=m, com=c, inertia=Ic))
    model = jk.Model.from_tree(
        joints,
        bodies,
        gravity=np.asarray(mm.opt.gravity, float),
        dtype=dtype,
        exploit_structure=exploit_structure,
        armature=np.asarray(mm.dof_armature, float) if np.any(mm.dof_armature) else None,
    )
    info = MjcfInfo(body_index, body_offset, joint_index, tuple(warn))
    return model, info


def from_mjcf(source, dtype=None, exploit_structure: bool = True, strict: bool = False):
    """The Model of an MJCF file or string (see :func:`load`; the info is dropped)."""
    return load(source, dtype=dtype, exploit_structure=exploit_structure, strict=strict)[0]


def from_urdf(path, dtype=None, exploit_structure: bool = True, strict: bool = False):
    """The Model of a URDF file, compiled by MuJoCo's URDF parser (see :func:`load`)."""
    return load(path, dtype=dtype, exploit_structure=exploit_structure, strict=strict)[0]


def from_mjmodel(mjmodel, dtype=None, exploit_structure: bool = True, strict: bool = False):
    """The Model of a compiled ``mujoco.MjModel`` (see :func:`load`)."""
    import mujoco

    if not isinstance(mjmodel, mujoco.MjModel):
        raise ValueError(f"mjmodel must be a mujoco.MjModel, got {type(mjmodel).__name__}")
    return load(mjmodel, dtype=dtype, exploit_structure=exploit_structure, strict=strict)[0]
