"""Export a Model as MJCF for MuJoCo (validation and viewing).

Each jaxkin body becomes an MJCF body with one hinge/slide joint. A massless body (mass and
inertia exactly zero) is merged into its only child: MuJoCo rejects moving bodies without mass
but allows several joints on one body, applied in order from the parent, each at its own anchor
and axis expressed in the body frame at the reference configuration. A massless body with no
child or with several children cannot be merged and is refused (``ValueError``). Joint damping,
armature and friction are zero, contact is off, so ``mj_inverse`` returns the rigid-body torques.

One value is not the model's: a body with zero mass but a nonzero rotational inertia (a pure
rotor) is written with mass ``MASS_FLOOR`` (1e-12 kg), since MuJoCo needs a positive mass on a
body with inertia; the XML says so in a comment on that body. Its effect on the torques is of
order ``MASS_FLOOR`` times the body's accelerations (far below float64 round-off of the other
terms). Every other mass is written as given.

:func:`to_osim` writes an OpenSim model document (.osim) of the same tree (one CustomJoint per
body, massless bodies kept, the same rotor rule), for OpenSim's inverse dynamics as a peer and
to open a jaxkin model in OpenSim.
"""

from __future__ import annotations

import numpy as np

from jaxkin.model import Model, check_model
from jaxkin.numerics import concrete, real_array

__all__ = ["to_mjcf", "to_osim", "MASS_FLOOR", "OSIM_VERSION", "EULER_ROUNDTRIP_EPS"]

# mass (kg) written for a body with zero mass and nonzero rotational inertia (see the module doc)
MASS_FLOOR = 1e-12


def _quat(Rm):
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(Rm).as_quat()
    return (w, x, y, z)


def _f(v):
    return " ".join(f"{float(x):.17g}" for x in np.ravel(v))


def _check_name(name):
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")


def to_mjcf(model: Model, name: str = "model", timestep: float = 0.001) -> str:
    """The model as an MJCF string (loads with ``mujoco.MjModel.from_xml_string``).

    Joint ``j<i>`` is jaxkin body ``i``'s joint. MuJoCo numbers joints and dofs (the qpos/qvel
    order) depth-first through the body tree as written here: roots in body order, each body
    followed by its subtree, children in body order. That equals the jaxkin body order only
    when the model is numbered depth-first; in general map it through the joint names, e.g.
    ``mm.joint(f"j{i}").dofadr[0]`` (``experiments.peers.mjcf_dof_index``).

    Args:
        model: the jaxkin model (not batched).
        name: the MJCF model name.
        timestep: simulation step (s), written to ``<option>``.
    Returns:
        The MJCF document as a string.
    Raises:
        ValueError: ``model`` has a massless body (zero mass and inertia) that has no child or
            several children (MuJoCo cannot represent it and it cannot be merged); a free joint
            that is not a root with zero origin and identity rotation (MuJoCo's free-joint qpos
            is the world pose); a ball joint merged into a body of another orientation; per-dof
            armature values that differ within one joint (MuJoCo has one per joint).

    Ball and free joints are written as MuJoCo ``ball`` / ``free`` joints (the same qpos/qvel
    conventions, see :class:`jaxkin.Joint`); the model's ``armature`` is written per joint.
    """
    check_model(model)
    _check_name(name)
    t = concrete(real_array(timestep, "timestep", ()), float)
    if t is None or not (np.isfinite(t) and t > 0):
        raise ValueError(f"timestep must be a positive finite number of seconds, got {timestep!r}")
    nb = model.nb
    axis = np.asarray(model.axis, float)
    origin = np.asarray(model.origin, float)
    rotation = np.asarray(model.rotation, float)
    mass = np.asarray(model.mass, float)
    com = np.asarray(model.com, float)
    inertia = np.asarray(model.inertia, float)
    children = model.children
    massless = [mass[i] == 0.0 and not np.any(inertia[i]) for i in range(nb)]
    # merged[i] = True: body i is merged into its single child
    merged = [massless[i] and len(children[i]) == 1 for i in range(nb)]
    for i in range(nb):
        if massless[i] and not merged[i]:
            raise ValueError(
                f"body {i} is massless with {len(children[i])} children: MuJoCo cannot "
                "represent it; give it a small mass"
            )

    arm_all = None if model.armature is None else np.asarray(model.armature, float)

    def armature_of(j):
        if arm_all is None:
            return "0"
        a, b = model.v_slice[j]
        vals = arm_all[a:b]
        if np.any(vals != vals[0]):
            raise ValueError(
                f"body {j}: MuJoCo has one armature per joint, got different values {vals}"
            )
        return f"{vals[0]:.17g}"

    def emit(i, indent):
        # chain of merged massless bodies i -> ... -> last (a body with mass)
        chain = [i]
        while merged[chain[-1]]:
            chain.append(children[chain[-1]][0])
        last = chain[-1]
        # frame of each joint's zero configuration, relative to the parent body of chain[0]
        R, p = np.eye(3), np.zeros(3)
        frames = []
        for j in chain:
            R_j = R @ rotation[j]
            p_j = p + R @ origin[j]
            frames.append((R_j, p_j))
            R, p = R_j, p_j
        R_last, p_last = frames[-1]
        s = f'{indent}<body name="b{last}" pos="{_f(p_last)}" quat="{_f(_quat(R_last))}">\n'
        ind2 = indent + "  "
        for j, (R_j, p_j) in zip(chain, frames):
            anchor = R_last.T @ (p_j - p_last)
            arm = armature_of(j)
            kind = model.kinds[j]
            if kind == "free":
                if len(chain) > 1 or model.parents[j] >= 0:
                    raise ValueError(
                        f"body {j} has a free joint that is not a root with mass of its own: "
                        "MuJoCo needs a free joint alone on a child of the world"
                    )
                if np.any(origin[j] != 0) or np.any(rotation[j] != np.eye(3)):
                    raise ValueError(
                        f"body {j}: a free joint exports to MuJoCo only with a zero origin and "
                        "an identity rotation (MuJoCo's free-joint qpos is the world pose)"
                    )
                s += f'{ind2}<joint name="j{j}" type="free" armature="{arm}" damping="0"/>\n'
                continue
            if kind == "ball":
                if np.abs(R_j - R_last).max() > 1e-12:
                    raise ValueError(
                        f"body {j}: a ball joint merged into a body with another orientation "
                        "cannot be written to MuJoCo (its quaternion would change frame)"
                    )
                s += (
                    f'{ind2}<joint name="j{j}" type="ball" pos="{_f(anchor)}" '
                    f'limited="false" damping="0" armature="{arm}"/>\n'
                )
                continue
            ax = R_last.T @ (R_j @ axis[j])
            kind = "hinge" if kind == "revolute" else "slide"
            s += (
                f'{ind2}<joint name="j{j}" type="{kind}" pos="{_f(anchor)}" axis="{_f(ax)}" '
                f'limited="false" damping="0" armature="{arm}"/>\n'
            )
        if mass[last] > 0 or np.any(inertia[last]):
            I = inertia[last]
            full = (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])
            m = mass[last]
            if m == 0.0:
                m = MASS_FLOOR
                s += (
                    f"{ind2}<!-- body {last}: mass 0 with nonzero rotational inertia; written as "
                    f"mass {MASS_FLOOR:g} kg (MuJoCo needs a positive mass) -->\n"
                )
            s += f'{ind2}<inertial pos="{_f(com[last])}" mass="{m:.17g}" fullinertia="{_f(full)}"/>\n'
        for c in children[last]:
            s += emit(c, ind2)
        s += f"{indent}</body>\n"
        return s

    body_xml = "".join(emit(i, "    ") for i in range(nb) if model.parents[i] < 0)
    g = np.asarray(model.gravity, float)
    return (
        f'<mujoco model="{name}">\n'
        '  <compiler angle="radian" autolimits="false" balanceinertia="false" boundmass="0" '
        'boundinertia="0"/>\n'
        f'  <option timestep="{timestep}" gravity="{_f(g)}" integrator="RK4">\n'
        '    <flag contact="disable"/>\n'
        "  </option>\n"
        "  <worldbody>\n"
        f"{body_xml}"
        "  </worldbody>\n"
        "</mujoco>\n"
    )


# ---------------------------------------------------------------------------------------------
# OpenSim
# ---------------------------------------------------------------------------------------------

# OpenSim .osim document version written by to_osim (the 4.x format)
OSIM_VERSION = 40000
# round trip of a placement rotation through OpenSim's body-fixed X-Y-Z Euler angles: largest
# allowed entry error of the rebuilt matrix, in units of the model dtype's eps (a rotation
# matrix rebuilds to a few eps; more means the matrix is not a rotation, refused)
EULER_ROUNDTRIP_EPS = 1000


def _euler_xyz(Rm):
    """Body-fixed X-Y-Z angles (rad) of a rotation: R = Rx(a) Ry(b) Rz(c) (OpenSim's orientation)."""
    import warnings

    from scipy.spatial.transform import Rotation

    with warnings.catch_warnings():
        # gimbal lock (b = +-pi/2): scipy sets c = 0 and warns; the angles still rebuild R
        warnings.simplefilter("ignore", UserWarning)
        ang = Rotation.from_matrix(Rm).as_euler("XYZ")
    back = Rotation.from_euler("XYZ", ang).as_matrix()
    return ang, float(np.abs(back - Rm).max())


def _complete_basis(a):
    """Two unit vectors b, c with (a, b, c) right-handed orthonormal (a a unit vector)."""
    e = np.zeros(3)
    e[int(np.argmin(np.abs(a)))] = 1.0
    b = np.cross(a, e)
    b /= np.linalg.norm(b)
    return b, np.cross(a, b)


def _transform_axis(name, axis, coord=None):
    """One OpenSim TransformAxis: the coordinate through f(q) = q, or no coordinate, f = 0."""
    if coord is None:
        coords, fn = "", "<Constant><value>0</value></Constant>"
    else:
        coords, fn = coord, "<LinearFunction><coefficients>1 0</coefficients></LinearFunction>"
    return (
        f'            <TransformAxis name="{name}">\n'
        f"              <coordinates>{coords}</coordinates>\n"
        f"              <axis>{_f(axis)}</axis>\n"
        f"              <function>{fn}</function>\n"
        "            </TransformAxis>\n"
    )


def to_osim(model: Model, name: str = "model") -> str:
    """The model as an OpenSim model document (.osim XML; loads with ``opensim.Model(path)``).

    Names: jaxkin body ``i`` becomes OpenSim Body ``b<i>``, moved by the CustomJoint ``j<i>``
    with the single Coordinate ``q<i>`` (rad for a revolute joint, m for a prismatic one);
    bodies and joints are named as in :func:`to_mjcf`. OpenSim orders the state's Q and U (and the generalised
    forces of ``InverseDynamicsSolver``) by its multibody tree, which need not equal the jaxkin
    body order nor the order of ``Model.getCoordinateSet()``; map through the names, e.g.
    ``model.getCoordinateSet().get(f"q{i}")`` with ``setValue`` / ``setSpeedValue``, and for U
    entries (accelerations, forces) the U index of that coordinate (e.g. found by setting its
    speed alone to one and reading ``state.getU()``).

    Frames: each joint has a parent PhysicalOffsetFrame ``b<i>_offset`` on its parent body (on
    ground for a root) at the jaxkin joint placement: translation ``model.origin[i]`` (m, parent
    body frame) and orientation ``model.rotation[i]`` written as OpenSim's body-fixed X-Y-Z
    Euler angles (rad). The child frame ``b<i>_child`` is the body frame itself (identity offset),
    so OpenSim's body frame is the jaxkin body frame and the COM, inertia and joint axis are
    written as given: Body ``mass`` (kg), ``mass_center`` (m, body frame) and ``inertia`` = [Ixx
    Iyy Izz Ixy Ixz Iyz] about the COM in the body frame (kg m^2; OpenSim's convention, the same
    tensor as jaxkin's ``model.inertia``). Gravity is the model's (m/s^2, ground frame).

    Joints: every joint is a CustomJoint whose SpatialTransform moves along the jaxkin axis
    (expressed in the joint's parent offset frame, as jaxkin's ``model.axis``): a revolute joint
    has ``rotation1`` about the axis with ``LinearFunction`` f(q) = q, a prismatic joint has
    ``translation1`` along it; the other five TransformAxes carry no coordinate (``Constant``
    0) and complete the axis to an orthonormal basis (OpenSim needs independent axes). A
    CustomJoint is used instead of PinJoint / SliderJoint because those fix the axis to the
    offset frames' z (pin) or x (slider) axis: an arbitrary jaxkin axis would need an extra
    rotated child offset frame, so OpenSim's body frame would differ from jaxkin's. With a
    CustomJoint one joint type covers both kinds and the frames and axis stay as in jaxkin.

    Massless bodies (mass and inertia zero, e.g. between the coordinates of a free root) are
    written as massless OpenSim bodies: unlike MuJoCo, OpenSim (Simbody) accepts them inside a
    chain, and inverse dynamics does not invert a mass matrix (a massless leaf body loads and
    gives zero torque; forward simulation of such a model in OpenSim is not checked here). No
    forces, contacts,
    muscles, limits (coordinate ranges are +-1e6, not clamped) or damping are written, so
    OpenSim's ``InverseDynamicsSolver`` returns the rigid-body torques of :func:`jaxkin.rnea`.
    One value is not the model's, as in :func:`to_mjcf`: a body with zero mass but nonzero
    rotational inertia (a pure rotor) is written with mass ``MASS_FLOOR`` (a comment in the XML
    says so), because OpenSim replaces the inertia of a massless body by zero; the torques change
    by order ``MASS_FLOOR`` times the body's accelerations.

    Args:
        model: the jaxkin model (not batched, concrete values: not inside ``jit``).
        name: the OpenSim model name (letters, digits, ``_``, ``-``, ``.``).
    Returns:
        The .osim document as a string.
    Raises:
        ValueError: ``name`` is not a plain identifier; ``model`` is batched or traced; a
            value is not finite; a placement rotation does not survive the round trip through
            Euler angles to ``EULER_ROUNDTRIP_EPS`` times the dtype's eps (not a rotation).

    References:
        Seth, A., Hicks, J. L., Uchida, T. K., et al. (2018). OpenSim: Simulating
        musculoskeletal dynamics and neuromuscular control to study human and animal movement.
        PLoS Comput Biol 14(7): e1006223.
        OpenSim documentation, "OpenSim Models" / API reference for CustomJoint,
        SpatialTransform, TransformAxis, PhysicalOffsetFrame and Body (inertia about the mass
        center, [Ixx Iyy Izz Ixy Ixz Iyz]), simtk-confluence.stanford.edu / opensim.stanford.edu.
    """
    check_model(model)
    import re

    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.\-]+", name):
        raise ValueError(f"name must be a non-empty identifier of [A-Za-z0-9_.-], got {name!r}")
    nb = model.nb
    try:
        leaves = dict(
            axis=np.asarray(model.axis, float),
            origin=np.asarray(model.origin, float),
            rotation=np.asarray(model.rotation, float),
            mass=np.asarray(model.mass, float),
            com=np.asarray(model.com, float),
            inertia=np.asarray(model.inertia, float),
            gravity=np.asarray(model.gravity, float),
        )
    except Exception as e:  # a tracer cannot become a numpy array
        raise ValueError(
            "model must hold concrete values (export outside jit/grad), got a traced model"
        ) from e
    shapes = dict(
        axis=(nb, 3),
        origin=(nb, 3),
        rotation=(nb, 3, 3),
        mass=(nb,),
        com=(nb, 3),
        inertia=(nb, 3, 3),
        gravity=(3,),
    )
    for k, v in leaves.items():
        if v.shape != shapes[k]:
            raise ValueError(
                f"model.{k} must have shape {shapes[k]} (one unbatched model), got {v.shape}"
            )
        if not np.all(np.isfinite(v)):
            raise ValueError(f"model.{k} must be finite: OpenSim cannot represent NaN or inf")
    axis, origin, rotation = leaves["axis"], leaves["origin"], leaves["rotation"]
    mass, com, inertia, g = leaves["mass"], leaves["com"], leaves["inertia"], leaves["gravity"]

    rot_tol = EULER_ROUNDTRIP_EPS * float(np.finfo(np.asarray(model.rotation).dtype).eps)
    bodies, joints = [], []
    for i in range(nb):
        I = inertia[i]
        six = (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])
        m = mass[i]
        note = ""
        if m == 0.0 and np.any(I):
            # OpenSim resets the inertia of a massless body to zero (with a warning): a pure
            # rotor gets MASS_FLOOR, as in to_mjcf
            m = MASS_FLOOR
            note = (
                f"      <!-- body {i}: mass 0 with nonzero rotational inertia; written as mass "
                f"{MASS_FLOOR:g} kg (OpenSim zeroes the inertia of a massless body) -->\n"
            )
        bodies.append(
            f"{note}"
            f'      <Body name="b{i}">\n'
            f"        <mass>{m:.17g}</mass>\n"
            f"        <mass_center>{_f(com[i])}</mass_center>\n"
            f"        <inertia>{_f(six)}</inertia>\n"
            "      </Body>\n"
        )
        ang, err = _euler_xyz(rotation[i])
        if err > rot_tol:
            raise ValueError(
                f"model.rotation[{i}] must be a rotation matrix: its X-Y-Z Euler angles rebuild "
                f"it only to {err:.3g} (allowed {rot_tol:.3g})"
            )
        a = axis[i] / np.linalg.norm(axis[i])
        b, c = _complete_basis(a)
        ex, ey, ez = np.eye(3)
        coord = f"q{i}"
        if model.kinds[i] == "revolute":
            rot, trans, rc, tc = (a, b, c), (ex, ey, ez), (coord, None, None), (None,) * 3
        elif model.kinds[i] == "prismatic":
            rot, trans, rc, tc = (ex, ey, ez), (a, b, c), (None,) * 3, (coord, None, None)
        else:
            raise ValueError(
                f"model.kinds[{i}] must be 'revolute' or 'prismatic' for OpenSim, got "
                f"{model.kinds[i]!r}"
            )
        st = "".join(_transform_axis(f"rotation{k + 1}", rot[k], rc[k]) for k in range(3))
        st += "".join(_transform_axis(f"translation{k + 1}", trans[k], tc[k]) for k in range(3))
        parent = "/ground" if model.parents[i] < 0 else f"/bodyset/b{model.parents[i]}"
        label = str(model.names[i]).replace("--", "- -") if model.names else ""
        joints.append(
            f"      <!-- jaxkin joint {i} ({model.kinds[i]}, {label}) -->\n"
            f'      <CustomJoint name="j{i}">\n'
            f"        <socket_parent_frame>b{i}_offset</socket_parent_frame>\n"
            f"        <socket_child_frame>b{i}_child</socket_child_frame>\n"
            "        <coordinates>\n"
            f'          <Coordinate name="{coord}">\n'
            "            <default_value>0</default_value>\n"
            "            <default_speed_value>0</default_speed_value>\n"
            "            <range>-1000000 1000000</range>\n"
            "            <clamped>false</clamped>\n"
            "            <locked>false</locked>\n"
            "          </Coordinate>\n"
            "        </coordinates>\n"
            "        <frames>\n"
            f'          <PhysicalOffsetFrame name="b{i}_offset">\n'
            f"            <socket_parent>{parent}</socket_parent>\n"
            f"            <translation>{_f(origin[i])}</translation>\n"
            f"            <orientation>{_f(ang)}</orientation>\n"
            "          </PhysicalOffsetFrame>\n"
            f'          <PhysicalOffsetFrame name="b{i}_child">\n'
            f"            <socket_parent>/bodyset/b{i}</socket_parent>\n"
            "            <translation>0 0 0</translation>\n"
            "            <orientation>0 0 0</orientation>\n"
            "          </PhysicalOffsetFrame>\n"
            "        </frames>\n"
            "        <SpatialTransform>\n"
            f"{st}"
            "        </SpatialTransform>\n"
            "      </CustomJoint>\n"
        )
    return (
        '<?xml version="1.0" encoding="UTF-8" ?>\n'
        f'<OpenSimDocument Version="{OSIM_VERSION}">\n'
        f'  <Model name="{name}">\n'
        f"    <!-- exported by jaxkin.export.to_osim: {nb} bodies b<i>, joints j<i>, "
        "coordinates q<i> (i = jaxkin body index) -->\n"
        f"    <gravity>{_f(g)}</gravity>\n"
        '    <Ground name="ground"/>\n'
        '    <BodySet name="bodyset">\n'
        "      <objects>\n"
        f"{''.join(bodies)}"
        "      </objects>\n"
        "    </BodySet>\n"
        '    <JointSet name="jointset">\n'
        "      <objects>\n"
        f"{''.join(joints)}"
        "      </objects>\n"
        "    </JointSet>\n"
        "  </Model>\n"
        "</OpenSimDocument>\n"
    )
