"""The engine interface: what the simulated world does between two control ticks.

A tick of the runner, for any engine::

    wrench = engine.sense(applied)          # what the controller is told (h_v at F_v)
    cmd = controller.step(state, wrench, t)
    state = engine.advance(state, cmd, applied)

``applied`` is the scenario's wrench ``h_v(t_k)``, the push of the human on the object. The
kinematic engine senses it exactly and integrates the command; a physics engine applies it to a
body, reports what its force-torque sensors measure, and returns the measured joint positions.
The VKC positions ``χ`` are the controller's own (virtual) state: every engine integrates them
from ``χ̇`` as the controller does.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

from vkctask.controller import Command, State
from vkctask.types import FloatArray


class PhysicsSample(NamedTuple):
    """What a physics engine measured at one control tick (every vector a flat array; an
    immutable record, made once per tick).

    * ``internal_force`` / ``internal_torque``: the internal wrench between the hands, in the
      object frame (N, N·m): half the difference of the two hands' wrenches on the object at
      its origin, the part of the grasp wrench in the null space of the grasp map.
    * ``applied``: the scenario's wrench on the object; ``sensed``: the controller's input, both
      ``(fx, fy, fz, tx, ty, tz)`` at the object frame in its coordinates.
    * ``hand_wrenches``: each hand's wrench on the object (12 numbers, object frame).
    * ``velocity``: measured joint velocities, in ``RobotModel.joint_names`` order.
    * ``object_pose``: position (m) and quaternion ``x, y, z, w`` of the object in the world.
    * ``row`` (optional): the same numbers as one flat array in the log's row layout
      (:func:`vkctask.sim.physics_log.physics_row`), when the engine measured into it (the
      fields are then views of it): the log keeps it as it is instead of concatenating.
    """

    internal_force: FloatArray
    internal_torque: FloatArray
    applied: FloatArray
    sensed: FloatArray
    hand_wrenches: FloatArray
    velocity: FloatArray
    object_pose: FloatArray
    row: FloatArray | None = None

    @classmethod
    def from_row(cls, row: FloatArray, hand_wrenches: FloatArray) -> PhysicsSample:
        """The sample whose fields are views of ``row``, a flat array in the log's layout:
        internal force (3), internal torque (3), applied (6), sensed (6), velocity (nq), object
        pose (7).
        """
        v = len(row) - 7
        return cls(
            row[0:3], row[3:6], row[6:12], row[12:18], hand_wrenches, row[18:v], row[v:], row
        )


class Engine(ABC):
    """One simulated world a controller runs against (see the module docstring)."""

    #: The name used in ``simulation.engine``.
    name: str = ""
    #: Whether :meth:`sample` reports physics every tick (the log then has ``/physics``).
    physical: bool = False

    @abstractmethod
    def initial_state(self) -> State:
        """The state the run starts from (the spec's initial configuration)."""

    @abstractmethod
    def sense(self, applied: FloatArray) -> FloatArray:
        """The wrench the controller is given this tick, ``(f, τ)`` at F_v."""

    @abstractmethod
    def advance(self, state: State, command: Command, applied: FloatArray) -> State:
        """Run the world for one control period under ``command`` and ``applied``."""

    def sample(self) -> PhysicsSample | None:
        """What the engine measured at the last :meth:`sense` (``None``: nothing physical)."""
        return None
