"""The ``robot_io:`` section: how ``vkc serve`` meets a robot over ROS 2 topics.

Topic names are ROS 2 names, relative (resolved under ``vkc serve --namespace``) or absolute
(``/...``). Every field has a default that matches a usual ros2_control setup, so a spec without
``robot_io:`` serves a robot whose joint-group velocity controllers are named after the arms.
The cross-checks against the robot (joints of the groups, the wrench frame) run when the
server is built (:func:`vkctask.ros2.layout.command_layout`), where the robot model exists.
"""

from __future__ import annotations

import re
from typing import Annotated

from pydantic import AfterValidator, Field, WithJsonSchema
from pydantic_core import PydanticCustomError

from vkctask.schema.base import _Model

_NAME = re.compile(r"^/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$")


def _topic(value: str) -> str:
    if not _NAME.match(value):
        raise PydanticCustomError(
            "ros_topic",
            "is not a ROS 2 topic name: tokens of letters, digits and _ (not starting with a "
            "digit) separated by /, optionally starting with / (got '{value}')",
            {"value": value},
        )
    return value


#: A ROS 2 topic name (relative or absolute).
Topic = Annotated[
    str,
    AfterValidator(_topic),
    WithJsonSchema({"type": "string", "pattern": _NAME.pattern}),
]


class InputTopic(_Model):
    """A topic ``vkc serve`` reads; commands drop to zero when it is older than its timeout."""

    topic: Topic = Field(description="ROS 2 topic name.")
    timeout: float | None = Field(
        default=None,
        gt=0,
        description="Oldest message [s] still used (default: robot_io.timeout).",
    )


class WrenchInput(InputTopic):
    """The force-torque measurement (``geometry_msgs/WrenchStamped``)."""

    topic: Topic = Field(default="wrench", description="ROS 2 topic name.")
    frame: str | None = Field(
        default=None,
        description=(
            "Frame the wrench is measured in: `vkc` (already h_v at F_v) or a URDF link (the "
            "sensor frame; force and torque in its axes, torque about its origin). Default: "
            "the message's header.frame_id."
        ),
    )


class CommandGroup(_Model):
    """One ros2_control joint-group velocity controller (``std_msgs/Float64MultiArray``)."""

    topic: Topic = Field(description="Its command topic, e.g. right_arm_controller/commands.")
    joints: list[str] = Field(
        min_length=1, description="Its joints, in the order of the controller's `joints`."
    )


class RobotIoSpec(_Model):
    """ROS 2 topics of ``vkc serve`` and ``vkc robot-sim`` (see docs/robot.md)."""

    timeout: float = Field(
        default=0.1,
        gt=0,
        description="Watchdog [s]: zero velocities when an input is older (PR2: 0.1 s).",
    )
    joint_states: InputTopic = Field(
        default_factory=lambda: InputTopic(topic="joint_states"),
        description="sensor_msgs/JointState in (every controlled joint by name; others ignored).",
    )
    wrench: WrenchInput = Field(
        default_factory=WrenchInput, description="geometry_msgs/WrenchStamped in."
    )
    odometry: InputTopic = Field(
        default_factory=lambda: InputTopic(topic="odom"),
        description="nav_msgs/Odometry in, the base pose in the spec's world frame "
        "(robot.planar_base only).",
    )
    base_command: Topic = Field(
        default="cmd_vel",
        description="geometry_msgs/Twist out: base twist in the base frame (planar base only).",
    )
    groups: list[CommandGroup] | None = Field(
        default=None,
        description=(
            "std_msgs/Float64MultiArray outs, one per joint-group velocity controller; "
            "together they hold every controlled joint but the planar base's, once. Default: "
            "`<arm>_arm_velocity_controller/commands` per arm (its joints), and "
            "`torso_velocity_controller/commands` for other common-chain joints, if any."
        ),
    )
    status: Topic = Field(
        default="vkc/status",
        description="std_msgs/String out: JSON status (state, reason) on every change and at 1 Hz.",
    )
