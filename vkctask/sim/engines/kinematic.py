"""The kinematic engine: the world does exactly what the controller commands.

The wrench is sensed as applied, and ``q`` and ``χ`` are integrated from the command
(:meth:`Controller.integrate`: ``q`` on its manifold, continuous joints wrapped, ``χ`` on SO(3)).
The grasp is a constraint on the plan only; there is no object and no internal force.
"""

from __future__ import annotations

from vkctask.controller import Command, Controller, State
from vkctask.sim.engines.base import Engine
from vkctask.types import FloatArray


class KinematicEngine(Engine):
    """Perfect tracking and perfect sensing (the paper's own simulation)."""

    name = "kinematic"

    def __init__(self, controller: Controller) -> None:
        self.controller = controller

    def initial_state(self) -> State:
        """The controller's initial state (the spec's initial configuration)."""
        return self.controller.initial_state()

    def sense(self, applied: FloatArray) -> FloatArray:
        """The applied wrench, sensed exactly."""
        return applied

    def advance(self, state: State, command: Command, applied: FloatArray) -> State:
        """Integrate the command over one period (:meth:`Controller.integrate`)."""
        return self.controller.integrate(state, command)
