"""jaxkin: differentiable, jit-compiled, vmapped kinematics and dynamics in JAX.

Pure functions without a batch axis: add ``jax.jit`` and ``jax.vmap`` at the edge. Enable
float64 with ``jax.config.update("jax_enable_x64", True)`` when you need it (the library never
does it for you).
"""

from jaxkin import export, spatial
from jaxkin.configuration import difference, integrate, neutral, random_configuration
from jaxkin.dynamics import (
    bias_torques,
    center_of_mass,
    forward_dynamics,
    gravity_torques,
    joint_wrenches,
    kinetic_energy,
    mass_matrix,
    potential_energy,
    rnea,
    spatial_inertias,
)
from jaxkin.jacobians import body_jacobian, point_jacobian, point_jdot_qdot
from jaxkin.kinematics import (
    body_velocities,
    forward_kinematics,
    joint_frames,
    point_acceleration,
    point_position,
    point_velocity,
)
from jaxkin.model import Body, Joint, Model

__all__ = [
    "Body",
    "Joint",
    "Model",
    "bias_torques",
    "body_jacobian",
    "body_velocities",
    "center_of_mass",
    "difference",
    "export",
    "forward_dynamics",
    "forward_kinematics",
    "gravity_torques",
    "integrate",
    "joint_frames",
    "joint_wrenches",
    "kinetic_energy",
    "mass_matrix",
    "neutral",
    "point_acceleration",
    "point_jacobian",
    "point_jdot_qdot",
    "point_position",
    "point_velocity",
    "potential_energy",
    "random_configuration",
    "rnea",
    "spatial",
    "spatial_inertias",
]

__version__ = "0.1.0"
