"""The state-integration step of the runner: the kinematic "plant" applies the command exactly.

This is the one place the simulated robot's state advances, so another engine (physics in the
loop, a real robot) replaces this step and nothing else of the loop.
"""

from __future__ import annotations

from vkctask.controller import Command, Controller, State


def integrate_kinematic(controller: Controller, state: State, command: Command) -> State:
    """Apply the command for one control tick: ``q`` on its manifold (planar base, continuous
    joints wrap), ``χ`` on SO(3) (:meth:`Controller.integrate`)."""
    return controller.integrate(state, command)
