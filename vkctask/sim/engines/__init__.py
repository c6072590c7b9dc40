"""Simulation engines: what executes the controller's commands between two ticks.

``kinematic`` integrates them exactly (the paper's simulation); ``mujoco`` (extra
``vkctask[mujoco]``) runs physics with the object welded to both hands, the scenario's wrench
applied to the object and wrist force-torque sensors as the controller's input.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from vkctask.sim.engines.base import Engine, PhysicsSample
from vkctask.sim.engines.kinematic import KinematicEngine

if TYPE_CHECKING:
    from vkctask.controller import Controller
    from vkctask.spec.models import Spec

ENGINES = ("kinematic", "mujoco")


def make_engine(spec: Spec, controller: Controller) -> Engine:
    """The engine ``spec.simulation.engine`` names, built for ``controller``."""
    if spec.simulation.engine == "mujoco":
        from vkctask.sim.engines.mujoco import MujocoEngine

        return MujocoEngine(controller, spec)
    return KinematicEngine(controller)


__all__ = ["ENGINES", "Engine", "KinematicEngine", "PhysicsSample", "make_engine"]
