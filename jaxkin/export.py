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
"""

from __future__ import annotations

import numpy as np

from jaxkin.model import Model

__all__ = ["to_mjcf", "MASS_FLOOR"]

# mass (kg) written for a body with zero mass and nonzero rotational inertia (see the module doc)
MASS_FLOOR = 1e-12


def _quat(Rm):
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(Rm).as_quat()
    return (w, x, y, z)


def _f(v):
    return " ".join(f"{float(x):.17g}" for x in np.ravel(v))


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
            several children (MuJoCo cannot represent it and it cannot be merged).
    """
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
            ax = R_last.T @ (R_j @ axis[j])
            kind = "hinge" if model.kinds[j] == "revolute" else "slide"
            s += (
                f'{ind2}<joint name="j{j}" type="{kind}" pos="{_f(anchor)}" axis="{_f(ax)}" '
                'limited="false" damping="0" armature="0"/>\n'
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
