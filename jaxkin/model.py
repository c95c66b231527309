"""Kinematic trees: ``Joint``, ``Body`` and the ``Model`` pytree.

Joint kinds: "revolute" and "prismatic" (one coordinate), "ball" (unit quaternion, nq = 4,
nv = 3) and "free" (position and quaternion, nq = 7, nv = 6), with MuJoCo's qpos/qvel
conventions (see :class:`Joint`). ``Model.from_mjcf`` / ``from_urdf`` read a file through
MuJoCo's compiler (:mod:`jaxkin.io.mjcf`).

A Model keeps its topology (parents, joint kinds, which joints have a coordinate axis, which
bodies are massless) as static Python data, hashed into the compiled program, and every number
(axes, placements, masses, inertias, gravity) as an array leaf, so that ``jax.vmap`` sweeps
designs and ``jax.grad`` reaches every parameter.

Trace-time structure (see PERFORMANCE.md): when a joint axis is exactly +-x, +-y or +-z at
build time, the joint rotation is applied as an elementary rotation (two columns mixed by
cos/sin) instead of a generic Rodrigues product; when a placement rotation is exactly the
identity the product is skipped; a body whose mass is exactly zero at build time contributes
no inertia. Values given as tracers (a Model built inside ``jit``/``grad``) take the generic
path, so derivatives with respect to those values stay exact. Derivatives with respect to an
axis or a rotation that was folded at build time are not propagated (they are constants of
the topology); build from traced values when you need them.

A tree declared ``planar`` (``from_tree(..., planar=True)``: revolute joints about +-y, every
origin, COM and gravity in the x-z plane) runs ``rnea`` and ``joint_wrenches`` as a scalar
recursion in that plane: the same numbers to round-off, without the 3-vectors and 3x3 products
that XLA:CPU handles poorly under ``vmap``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.numerics import concrete, real_array

__all__ = ["Joint", "Body", "Model", "JOINT_KINDS"]

JOINT_KINDS = ("revolute", "prismatic", "ball", "free")
# coordinates (nq) and velocities (nv) of each joint kind
JOINT_NQ = {"revolute": 1, "prismatic": 1, "ball": 4, "free": 7}
JOINT_NV = {"revolute": 1, "prismatic": 1, "ball": 3, "free": 6}


@dataclasses.dataclass(frozen=True)
class Joint:
    """A joint: one-DOF ("revolute", "prismatic") or multi-DOF ("ball", "free").

    Coordinates and velocities follow MuJoCo's conventions (quaternions ordered (w, x, y, z)):

    - "revolute" / "prismatic": q = angle (rad) / displacement (m) about / along ``axis``.
    - "ball": q = unit quaternion (4,), the body's orientation in the joint frame; v = angular
      velocity (3,), rad/s, in the body frame (MuJoCo's ball joint; Pinocchio's
      JointModelSpherical with its quaternion reordered (x, y, z, w)).
    - "free": q = (position (3,) m, unit quaternion (4,)), the body origin's position and the
      body's orientation in the joint frame; v = (linear velocity (3,) of the body origin, m/s,
      in the joint frame; angular velocity (3,), rad/s, in the body frame). With the joint frame
      the world (parent -1, zero origin, identity rotation) this is MuJoCo's free joint
      (``qvel[0:3]`` world linear velocity of the body origin, ``qvel[3:6]`` body angular
      velocity). Pinocchio's JointModelFreeFlyer uses the body frame for both: v_lin_pin =
      R^T v_lin (see ``tests/test_jaxkin/test_free_joints.py`` for the mapping).

    Args:
        kind: one of :data:`JOINT_KINDS`.
        axis: unit 3-vector, in the joint frame (revolute, prismatic); ignored (may be None)
            for "ball" and "free".
        parent: index of the parent body (-1 = world); must be smaller than this joint's index.
        origin: (3,) m, the joint frame's origin in the parent body's frame at q = 0.
        rotation: (3, 3) or None (identity), the joint frame's orientation in the parent frame.
        name: optional label.
    """

    kind: str
    axis: Sequence[float] | None = None
    parent: int = -1
    origin: Sequence[float] = (0.0, 0.0, 0.0)
    rotation: object = None
    name: str = ""


@dataclasses.dataclass(frozen=True)
class Body:
    """A rigid body: mass (kg), centre of mass (m, body frame), inertia about the COM (kg m^2,
    body frame)."""

    mass: float
    com: Sequence[float] = (0.0, 0.0, 0.0)
    inertia: object = None
    name: str = ""


def _check_planar(joints, bodies, codes, rid, gravity):
    """from_tree(planar=True): the static conditions always, the values where concrete."""
    for i, (jt, bd) in enumerate(zip(joints, bodies)):
        if jt.kind != "revolute" or codes[i] != 1:
            raise ValueError(
                f"planar=True needs every joint revolute about +-y (axis (0, +-1, 0), known at "
                f"build time, exploit_structure=True); joints[{i}] is {jt.kind} with axis "
                f"{jt.axis!r}"
            )
        if not rid[i]:
            raise ValueError(
                f"planar=True needs joints without a placement rotation; joints[{i}].rotation "
                "is set (or exploit_structure=False)"
            )
        for name, v, idx in (
            (f"joints[{i}].origin", jt.origin, (1,)),
            (f"bodies[{i}].com", bd.com, (1,)),
            (f"bodies[{i}].inertia", bd.inertia, "off"),
        ):
            c = None if v is None else concrete(v)
            if c is None:
                continue
            c = np.asarray(c, float)
            if idx == "off":
                if c.shape == (3,):
                    continue  # diagonal
                bad = abs(c[0, 1]) + abs(c[1, 0]) + abs(c[1, 2]) + abs(c[2, 1]) > 0
                what = "I_xy = I_yz = 0"
            else:
                bad = c[1] != 0
                what = "y = 0"
            if bad:
                raise ValueError(f"planar=True needs {name} with {what}, got {c.tolist()}")
    gc = concrete(gravity)
    if gc is not None and np.asarray(gc, float)[1] != 0:
        raise ValueError(f"planar=True needs gravity with g_y = 0, got {np.asarray(gc).tolist()}")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Model:
    """A kinematic tree; body i moves with joint i. Build with :meth:`Model.from_tree`.

    Leaves (arrays): ``axis (nb, 3)``, ``origin (nb, 3)``, ``rotation (nb, 3, 3)``, ``mass (nb,)``,
    ``com (nb, 3)``, ``inertia (nb, 3, 3)``, ``gravity (3,)``, ``armature`` (None or (nv,):
    rotor inertia per velocity coordinate, kg m^2 or kg, added to the mass matrix's diagonal
    and to the torques as armature * qdd, as MuJoCo's ``dof_armature``).
    Static: ``parents``, ``kinds``, ``axis_code`` (0/1/2 = x/y/z, -1 generic), ``axis_sign``,
    ``rot_identity``, ``massless``, ``names``, ``planar`` (the model moves in the x-z plane:
    :meth:`from_tree`'s ``planar``).

    Body i's coordinates are ``q[q_slice[i][0]:q_slice[i][1]]`` and its velocities
    ``v[v_slice[i][0]:v_slice[i][1]]`` (contiguous, in body order, as MuJoCo's qpos/qvel); a
    model of revolute and prismatic joints only has nq = nv = nb and q_slice[i] = (i, i + 1).
    """

    axis: jax.Array
    origin: jax.Array
    rotation: jax.Array
    mass: jax.Array
    com: jax.Array
    inertia: jax.Array
    gravity: jax.Array
    armature: jax.Array | None = None
    parents: tuple = dataclasses.field(metadata=dict(static=True), default=())
    kinds: tuple = dataclasses.field(metadata=dict(static=True), default=())
    axis_code: tuple = dataclasses.field(metadata=dict(static=True), default=())
    axis_sign: tuple = dataclasses.field(metadata=dict(static=True), default=())
    rot_identity: tuple = dataclasses.field(metadata=dict(static=True), default=())
    massless: tuple = dataclasses.field(metadata=dict(static=True), default=())
    names: tuple = dataclasses.field(metadata=dict(static=True), default=())
    planar: bool = dataclasses.field(metadata=dict(static=True), default=False)

    @property
    def nb(self) -> int:
        """Number of bodies (= joints = coordinates)."""
        return len(self.parents)

    @property
    def simple(self) -> bool:
        """True when every joint is revolute or prismatic (one coordinate per body)."""
        return all(k in ("revolute", "prismatic") for k in self.kinds)

    @property
    def nq(self) -> int:
        """Number of configuration coordinates (quaternions count 4)."""
        return sum(JOINT_NQ[k] for k in self.kinds)

    @property
    def nv(self) -> int:
        """Number of velocity coordinates (degrees of freedom)."""
        return sum(JOINT_NV[k] for k in self.kinds)

    @property
    def q_slice(self) -> tuple:
        """(start, stop) of each body's coordinates in q."""
        out, a = [], 0
        for k in self.kinds:
            out.append((a, a + JOINT_NQ[k]))
            a += JOINT_NQ[k]
        return tuple(out)

    @property
    def v_slice(self) -> tuple:
        """(start, stop) of each body's velocities in v (and of its torques)."""
        out, a = [], 0
        for k in self.kinds:
            out.append((a, a + JOINT_NV[k]))
            a += JOINT_NV[k]
        return tuple(out)

    @property
    def children(self) -> tuple:
        return tuple(tuple(j for j, p in enumerate(self.parents) if p == i) for i in range(self.nb))

    def ancestors(self, i: int) -> tuple:
        """Indices of i and its ancestors, from i up to the root."""
        out = []
        while i >= 0:
            out.append(i)
            i = self.parents[i]
        return tuple(out)

    def subtree(self, i: int) -> tuple:
        return tuple(j for j in range(self.nb) if i in self.ancestors(j))

    def replace(self, **kw) -> Model:
        return dataclasses.replace(self, **kw)

    @staticmethod
    def from_tree(
        joints: Sequence[Joint],
        bodies: Sequence[Body],
        gravity=(0.0, 0.0, -9.81),
        dtype=None,
        exploit_structure: bool = True,
        armature=None,
        planar: bool = False,
    ) -> Model:
        """Build a Model from joints and bodies (body i moves with joint i).

        Args:
            joints: sequence of :class:`Joint`, parents before children.
            bodies: sequence of :class:`Body`, same length.
            gravity: (3,) m/s^2, world frame.
            dtype: float dtype of the leaves (default: JAX's default float).
            exploit_structure: fold coordinate axes, identity placements and zero masses at
                build time (see the module docstring).
            armature: None or (nv,) rotor inertias (kg m^2 or kg) per velocity coordinate,
                added to the mass matrix's diagonal (MuJoCo's ``dof_armature``).
            planar: declare that the tree moves in the x-z plane: every joint revolute about
                +-y with no placement rotation, every origin and COM with y = 0, every
                inertia with I_xy = I_yz = 0, gravity with g_y = 0. ``rnea`` and
                ``joint_wrenches`` then run the planar recursion (scalars per body instead of
                3-vectors and 3x3 matrices; the same numbers to round-off, several times
                faster under ``vmap``). The conditions are checked on concrete values; values
                given as tracers (a model built inside ``jit``) are taken as declared.
        Raises:
            ValueError: mismatched lengths, a bad parent index, an unknown joint kind, a
                non-unit axis, a negative mass, a non-symmetric or non-PSD inertia, bad shapes.
        """
        joints, bodies = list(joints), list(bodies)
        nb = len(joints)
        if nb == 0:
            raise ValueError("joints must not be empty")
        if len(bodies) != nb:
            raise ValueError(f"bodies must have one entry per joint ({nb}), got {len(bodies)}")
        dtype = dtype or jnp.zeros(()).dtype
        parents, kinds, codes, signs, rid, massless, names = [], [], [], [], [], [], []
        axes, origins, rots, masses, coms, inertias = [], [], [], [], [], []
        for i, (jt, bd) in enumerate(zip(joints, bodies)):
            if not isinstance(jt, Joint):
                raise ValueError(f"joints[{i}] must be a jaxkin.Joint, got {type(jt).__name__}")
            if not isinstance(bd, Body):
                raise ValueError(f"bodies[{i}] must be a jaxkin.Body, got {type(bd).__name__}")
            if jt.kind not in JOINT_KINDS:
                raise ValueError(f"joints[{i}].kind must be one of {JOINT_KINDS}, got {jt.kind!r}")
            p = int(jt.parent)
            if not -1 <= p < i:
                raise ValueError(
                    f"joints[{i}].parent must be -1 (world) or an earlier body index < {i}, got {p}"
                )
            multi = jt.kind in ("ball", "free")
            if jt.axis is None and not multi:
                raise ValueError(f"joints[{i}].axis is required for a {jt.kind} joint")
            ax = jnp.zeros(3, dtype) if multi else jnp.asarray(jt.axis, dtype=dtype)
            if ax.shape != (3,):
                raise ValueError(f"joints[{i}].axis must have shape (3,), got {ax.shape}")
            code, sign = -1, 1
            axc = None if multi else concrete(jt.axis)
            if axc is not None:
                axc = axc.astype(float)
                if abs(np.linalg.norm(axc) - 1.0) > 1e-6:
                    raise ValueError(
                        f"joints[{i}].axis must be a unit vector, got {axc.tolist()} "
                        f"(norm {np.linalg.norm(axc):.6g})"
                    )
                nz = np.flatnonzero(axc)
                if exploit_structure and len(nz) == 1 and abs(abs(axc[nz[0]]) - 1.0) == 0.0:
                    code, sign = int(nz[0]), int(np.sign(axc[nz[0]]))
            org = jnp.asarray(jt.origin, dtype=dtype)
            if org.shape != (3,):
                raise ValueError(f"joints[{i}].origin must have shape (3,), got {org.shape}")
            if jt.rotation is None:
                rmat = jnp.eye(3, dtype=dtype)
                ident = exploit_structure
            else:
                rmat = jnp.asarray(jt.rotation, dtype=dtype)
                if rmat.shape != (3, 3):
                    raise ValueError(
                        f"joints[{i}].rotation must have shape (3, 3), got {rmat.shape}"
                    )
                rc = concrete(jt.rotation)
                ident = False
                if rc is not None:
                    rc = rc.astype(float)
                    if np.abs(rc.T @ rc - np.eye(3)).max() > 1e-6 or np.linalg.det(rc) < 0:
                        raise ValueError(f"joints[{i}].rotation must be a proper rotation matrix")
                    ident = exploit_structure and bool(np.all(rc == np.eye(3)))
            m = jnp.asarray(bd.mass, dtype=dtype)
            if m.shape != ():
                raise ValueError(f"bodies[{i}].mass must be a scalar, got shape {m.shape}")
            mc = concrete(bd.mass)
            zero_mass = False
            if mc is not None:
                if float(mc) < 0 or not np.isfinite(float(mc)):
                    raise ValueError(f"bodies[{i}].mass must be >= 0, got {float(mc)}")
                zero_mass = exploit_structure and float(mc) == 0.0
            c = jnp.asarray(bd.com, dtype=dtype)
            if c.shape != (3,):
                raise ValueError(f"bodies[{i}].com must have shape (3,), got {c.shape}")
            inert = (
                jnp.zeros((3, 3), dtype) if bd.inertia is None else jnp.asarray(bd.inertia, dtype)
            )
            if inert.shape == (3,):
                inert = jnp.diag(inert)
            if inert.shape != (3, 3):
                raise ValueError(
                    f"bodies[{i}].inertia must have shape (3, 3) or (3,) (diagonal), got {inert.shape}"
                )
            ic = concrete(inert)
            if ic is not None:
                ic = ic.astype(float)
                if np.abs(ic - ic.T).max() > 1e-9 * max(1.0, np.abs(ic).max()):
                    raise ValueError(f"bodies[{i}].inertia must be symmetric")
                if np.linalg.eigvalsh(0.5 * (ic + ic.T)).min() < -1e-12 * max(
                    1.0, np.abs(ic).max()
                ):
                    raise ValueError(f"bodies[{i}].inertia must be positive semi-definite")
                if zero_mass and np.abs(ic).max() > 0:
                    zero_mass = False
            parents.append(p)
            kinds.append(jt.kind)
            codes.append(code)
            signs.append(sign)
            rid.append(bool(ident))
            massless.append(bool(zero_mass))
            names.append(jt.name or bd.name or f"body{i}")
            axes.append(ax)
            origins.append(org)
            rots.append(rmat)
            masses.append(m)
            coms.append(c)
            inertias.append(inert)
        g = jnp.asarray(gravity, dtype=dtype)
        if g.shape != (3,):
            raise ValueError(f"gravity must have shape (3,), got {g.shape}")
        if not isinstance(planar, bool | np.bool_):
            raise ValueError(f"planar must be True or False, got {planar!r}")
        if planar:
            _check_planar(joints, bodies, codes, rid, gravity)
        nv = sum(JOINT_NV[k] for k in kinds)
        arm = None
        if armature is not None:
            arm = jnp.asarray(armature, dtype=dtype)
            if arm.shape != (nv,):
                raise ValueError(f"armature must have shape (nv,) = ({nv},), got {arm.shape}")
            ac = concrete(armature)
            if ac is not None and (
                np.any(np.asarray(ac, float) < 0) or not np.all(np.isfinite(ac))
            ):
                raise ValueError("armature must be finite and >= 0")
        return Model(
            axis=jnp.stack(axes),
            origin=jnp.stack(origins),
            rotation=jnp.stack(rots),
            mass=jnp.stack(masses),
            com=jnp.stack(coms),
            inertia=jnp.stack(inertias),
            gravity=g,
            armature=arm,
            parents=tuple(parents),
            kinds=tuple(kinds),
            axis_code=tuple(codes),
            axis_sign=tuple(signs),
            rot_identity=tuple(rid),
            massless=tuple(massless),
            names=tuple(names),
            planar=bool(planar),
        )

    @staticmethod
    def from_mjcf(source, dtype=None, exploit_structure: bool = True, strict: bool = False):
        """A Model from an MJCF file, an MJCF string or a ``mujoco.MjModel``, compiled by MuJoCo.

        The Model keeps MuJoCo's qpos/qvel layout and conventions (``MjData.qpos``, ``qvel``,
        ``qacc`` pass to :func:`jaxkin.rnea` unchanged; its torques equal ``qfrc_inverse`` with
        passive forces and constraints disabled, see :func:`jaxkin.io.mjcf.rigid_body_only`).
        Joint names are kept (``model.names``); :func:`jaxkin.io.mjcf.load` also returns where
        each MuJoCo body sits. See :mod:`jaxkin.io.mjcf` for the mapping, and for the elements
        that are ignored with a warning (tendons, equality constraints, actuators with
        activation dynamics, gravity compensation, fluid forces) or refused (flexes).

        Args:
            source: path (.xml) or XML string or ``mujoco.MjModel``.
            dtype: float dtype of the leaves; exploit_structure: as in :meth:`from_tree`.
            strict: raise ValueError instead of warning for an ignored element.
        Raises:
            FileNotFoundError: no such file.
            ValueError: a malformed file (MuJoCo's message, with the file name), an element
                that cannot be represented.
        """
        from jaxkin.io.mjcf import from_mjcf

        return from_mjcf(source, dtype=dtype, exploit_structure=exploit_structure, strict=strict)

    @staticmethod
    def from_urdf(path, dtype=None, exploit_structure: bool = True, strict: bool = False):
        """A Model from a URDF file, compiled by MuJoCo's URDF parser (as :meth:`from_mjcf`)."""
        from jaxkin.io.mjcf import from_urdf

        return from_urdf(path, dtype=dtype, exploit_structure=exploit_structure, strict=strict)

    def astype(self, dtype) -> Model:
        """The same model with every leaf cast to ``dtype``."""
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), self)


def check_model(model, name: str = "model") -> None:
    """ValueError naming ``name`` unless ``model`` is a :class:`Model` (for function entries)."""
    if not isinstance(model, Model):
        raise ValueError(f"{name} must be a jaxkin.Model, got {type(model).__name__}")


def check_body(model: Model, body, name: str = "body") -> int:
    """``body`` as a static body index in [0, nb); ValueError naming ``name`` otherwise."""
    if isinstance(body, bool) or not isinstance(body, int | np.integer) or not 0 <= body < model.nb:
        raise ValueError(f"{name} must be an integer index in [0, {model.nb}), got {body!r}")
    return int(body)


def check_q(model: Model, x, name: str = "q", coords: bool | None = None):
    """x as a real array of shape (nq,) (= (nb,) without ball/free joints); ValueError naming
    ``name`` otherwise (also for None, strings, complex input; ``model`` not a Model names
    model). For a velocity-like argument of a model with ball/free joints use
    :func:`check_v` (``coords``: True for a configuration, default ``name == "q"``)."""
    check_model(model)
    x = real_array(x, name)
    coords = name == "q" if coords is None else coords
    n = model.nq if coords else model.nv
    if x.shape != (n,):
        what = "nq" if coords else "nv"
        raise ValueError(
            f"{name} must have shape ({what},) = ({n},) for this model (no batch axis: use "
            f"jax.vmap), got {x.shape}"
        )
    return x


def check_v(model: Model, x, name: str = "qd"):
    """x as a real array of shape (nv,); ValueError naming ``name`` otherwise."""
    check_model(model)
    x = real_array(x, name)
    if x.shape != (model.nv,):
        raise ValueError(
            f"{name} must have shape (nv,) = ({model.nv},) for this model (no batch axis: use "
            f"jax.vmap), got {x.shape}"
        )
    return x
