"""Kinematics: URDF → joint tree, forward kinematics, Jacobians (spatial, body, point), their
derivatives (Appendix II, Lemma 1), manipulability and its gradient (Eq. (9)), the virtual
kinematic chain, configuration integration. Conventions: Murray–Li–Sastry, twist ``[v; ω]``.
"""

from vkctask.model.chain import manipulability_and_gradient, serial_jacobian_derivative
from vkctask.model.kinematics import JacobianHandle, Kinematics
from vkctask.model.robot import RobotModel, wrap_angle
from vkctask.model.vkc import (
    VirtualChain,
    VirtualJoint,
    VkcState,
    midpoint_frame,
    prismatic,
    revolute,
    spherical,
)

__all__ = [
    "JacobianHandle",
    "Kinematics",
    "RobotModel",
    "VirtualChain",
    "VirtualJoint",
    "VkcState",
    "manipulability_and_gradient",
    "midpoint_frame",
    "prismatic",
    "revolute",
    "serial_jacobian_derivative",
    "spherical",
    "wrap_angle",
]
