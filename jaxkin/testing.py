"""Random kinematic trees and states for tests, validation studies and benchmarks."""

from __future__ import annotations

import numpy as np

from jaxkin.model import Body, Joint, Model

__all__ = ["random_tree", "random_rotation"]


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random rotation matrix."""
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def random_tree(
    seed: int | np.random.Generator,
    nb: int,
    p_prismatic: float = 0.25,
    p_coordinate_axis: float = 0.4,
    chain: bool = False,
    gravity=(0.0, 0.0, -9.81),
    depth_first: bool = True,
    parents: tuple | None = None,
    kinds: tuple | None = None,
    **kw,
) -> Model:
    """A random tree: random parents, joint kinds, axes, placements, masses and inertias.

    Args:
        seed: int or numpy Generator.
        nb: number of bodies.
        p_prismatic: probability of a prismatic joint.
        p_coordinate_axis: probability that an axis is +-x, +-y or +-z (exercises the folded path).
        chain: a serial chain instead of a random tree.
        depth_first: number the bodies in depth-first order (each subtree contiguous), as
            Pinocchio's CRBA and MuJoCo's dof order assume; False keeps random numbering.
        parents, kinds: a fixed topology (then only the numbers are random), e.g. to stack
            many random designs of one topology and vmap over them with one compilation.
    """
    if not isinstance(seed, np.random.Generator) and (
        isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0
    ):
        raise ValueError(f"seed must be an int >= 0 or a numpy Generator, got {seed!r}")
    if isinstance(nb, bool) or not isinstance(nb, int | np.integer) or nb < 1:
        raise ValueError(f"nb must be an int >= 1 (number of bodies), got {nb!r}")
    for name, v in (("p_prismatic", p_prismatic), ("p_coordinate_axis", p_coordinate_axis)):
        if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
            raise ValueError(f"{name} must be a probability in [0, 1], got {v!r}")
        if not 0.0 <= float(v) <= 1.0:
            raise ValueError(f"{name} must be a probability in [0, 1], got {v!r}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    raw_parents = [i - 1 if chain else int(rng.integers(-1, i)) for i in range(nb)]
    if parents is not None:
        raw_parents = list(parents)
        depth_first = False
    order = list(range(nb))
    if depth_first:
        kids = {i: [j for j in range(nb) if raw_parents[j] == i] for i in range(-1, nb)}
        order, stack = [], list(reversed(kids[-1]))
        while stack:
            i = stack.pop()
            order.append(i)
            stack.extend(reversed(kids[i]))
    new_index = {old: new for new, old in enumerate(order)}
    joints, bodies = [], []
    for i in range(nb):
        rp = raw_parents[order[i]]
        parent = -1 if rp < 0 else new_index[rp]
        kind = "prismatic" if rng.random() < p_prismatic else "revolute"
        if kinds is not None:
            kind = kinds[i]
        if rng.random() < p_coordinate_axis:
            axis = np.zeros(3)
            axis[rng.integers(3)] = rng.choice([-1.0, 1.0])
        else:
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
        rotation = None if rng.random() < 0.3 else random_rotation(rng)
        joints.append(
            Joint(kind, axis, parent=parent, origin=rng.uniform(-0.5, 0.5, 3), rotation=rotation)
        )
        # a solid ellipsoid: physical principal moments (triangle inequality holds)
        mass = float(rng.uniform(0.5, 5.0))
        a, b, c = rng.uniform(0.05, 0.4, 3)
        principal = mass / 5.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
        Rb = random_rotation(rng)
        inertia = Rb @ np.diag(principal) @ Rb.T
        bodies.append(Body(mass=mass, com=rng.uniform(-0.2, 0.2, 3), inertia=inertia))
    return Model.from_tree(joints, bodies, gravity=gravity, **kw)
