"""Export a Model as MJCF for MuJoCo (validation and viewing).

Each jaxkin body becomes an MJCF body with one hinge/slide joint. A massless body (mass and
inertia exactly zero) is merged into its only child: MuJoCo rejects moving bodies without mass
but allows several joints on one body, applied in order from the parent, each at its own anchor
and axis expressed in the body frame at the reference configuration. Joint damping, armature and
friction are zero, contact is off, so ``mj_inverse`` returns the rigid-body torques.
"""

from __future__ import annotations

import numpy as np

from jaxkin.model import Model

__all__ = ["to_mjcf"]


def _quat(Rm):
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(Rm).as_quat()
    return (w, x, y, z)


def _f(v):
    return " ".join(f"{float(x):.17g}" for x in np.ravel(v))


def to_mjcf(model: Model, name: str = "model", timestep: float = 0.001) -> str:
    """The model as an MJCF string (loads with ``mujoco.MjModel.from_xml_string``).

    The MuJoCo joint order (and qpos/qvel order) equals the jaxkin body order.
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
            m = max(mass[last], 1e-12)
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
