"""Obstacle avoidance: Eq. (10)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vkctask.constraints.base import Constraint, DualArm, FloatArray, TickContext


@dataclass(frozen=True)
class Obstacle:
    """A point obstacle (``radius = 0``, 3-D distance) or a vertical infinite cylinder
    (distance in the horizontal plane to its axis, minus the radius)."""

    name: str
    center: FloatArray  # (3,) for a point; (x, y, 0) for a cylinder
    radius: float = 0.0
    vertical_cylinder: bool = False


class ObstacleAvoidance(Constraint):
    """Eq. (10), with the sense of the print corrected for avoidance (docs/math.md).

    For each obstacle, ``γ_o = ‖P (t_wf − t_wo)‖²`` (``P`` = identity for a point, the
    horizontal projection for a vertical cylinder) must stay ``≥ γ_d = (r + d + m)²``, with
    ``d`` the clearance, ``r`` the cylinder radius and ``m`` the margin (metres). One row each:

        ``−∂γ_o/∂q u + ν ≤ k(γ_o − γ_d)``,  ``∂γ_o/∂q = 2 (t_wf − t_wo)ᵀ Pᵀ P Jt_wf``

    with ``Jt_wf`` the point Jacobian of the frame's origin in the world frame.
    """

    kind = "obstacle"
    sense = "le"
    report_sense = "ge"

    def __init__(
        self,
        name: str,
        robot: DualArm,
        frame: str,
        obstacles: list[Obstacle],
        distance: float,
        gain: float = 1.0,
        margin: float = 0.0,
        slack_weight: float | None = None,
    ) -> None:
        super().__init__(
            name, len(obstacles), robot.nu, gain=gain, margin=margin, slack_weight=slack_weight
        )
        self.robot = robot
        self.frame = frame
        self.obstacles = obstacles
        self.distance = float(distance)
        self.joints = tuple(robot.model.path_joints(robot.model.root, frame))
        self.index = robot.model.indices(list(self.joints))
        self.support = self.index
        self.distances = np.zeros(len(obstacles))

    def update(self, ctx: TickContext) -> None:
        t = ctx.relative_pose(self.frame)[:3, 3]
        jt = ctx.jacobian(self.frame, "point", self.joints, None)
        self.A[:] = 0.0
        for k, ob in enumerate(self.obstacles):
            diff = t - ob.center
            if ob.vertical_cylinder:
                diff = diff.copy()
                diff[2] = 0.0
            gamma = float(diff @ diff)
            self.distances[k] = np.sqrt(gamma) - ob.radius
            gamma_d = (ob.radius + self.distance + self.margin) ** 2
            self.A[k, self.index] = -2.0 * diff @ jt
            self.b[k] = self.gain * (gamma - gamma_d)

    def task_value(self, ctx: TickContext, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Clearance to each obstacle's surface (m) against the required distance (m)."""
        return self.distances.copy(), np.full(len(self.obstacles), self.distance)
