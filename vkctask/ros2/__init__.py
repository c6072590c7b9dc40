"""ROS 2 over DDS: ``vkc serve`` (the controller against live topics) and ``vkc robot-sim``
(the simulation as a robot on the other side). Needs the ``ros2`` extra (CycloneDDS).

Modules: :mod:`.messages` (ROS 2 message types with ROS 2's DDS naming), :mod:`.layout`
(``robot_io:`` resolved against the robot: topics, joint groups, limits), :mod:`.inputs`
(checking incoming messages), :mod:`.bus` (participant, QoS, loopback configuration),
:mod:`.cdr` (the inputs decoded straight from their CDR bytes), :mod:`.session` (the live
session's log), :mod:`.warm` (the tick kept warm between joint states), :mod:`.serve` and
:mod:`.robot_sim` (the two loops).
Only :mod:`.layout` and :mod:`.inputs` work without CycloneDDS. See docs/robot.md.
"""

from __future__ import annotations

import importlib.util

from vkctask.errors import VkcError


class Ros2Unavailable(VkcError):
    """The ``ros2`` extra (CycloneDDS) is not installed."""


def require_cyclonedds() -> None:
    """Raise :class:`Ros2Unavailable` with the install command if CycloneDDS is missing."""
    if importlib.util.find_spec("cyclonedds") is None:
        raise Ros2Unavailable("ROS 2 support needs CycloneDDS: pip install 'vkctask[ros2]'")
