"""Link distance: a lower bound on the distance between two capsules attached to links, in the
velocity-damper form of Eq. (10).

A capsule is a segment ``[s, e]`` fixed in a link's frame, swept by a sphere of radius ``r``
(for example a forearm). The clearance of two capsules is

    ``γ = ‖p_a − p_b‖ − r_a − r_b``

with ``(p_a, p_b)`` the closest points of the two segments in the world frame. Keeping
``γ ≥ d + m`` (clearance ``d``, margin ``m``) is one inequality row in the form of Sec. IV-D:

    ``−∂γ/∂q u + ν ≤ k (γ − d − m)``,   ``∂γ/∂q = nᵀ (Jp_a − Jp_b)``,
    ``n = (p_a − p_b) / ‖p_a − p_b‖``

where ``Jp_x = J_v − S(p_x) J_ω`` is the velocity Jacobian of the material point of link x at
the closest point (the closest points' own motion along the segments does not change ``γ`` to
first order: they are minimisers). This departs from the print of Eq. (10) in one respect: the
row is written on the distance itself, not its square, so the gain ``k`` is a rate on metres
(docs/math.md). The rows are checked against central finite differences in the tests.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Literal

import numpy as np
from pydantic import Field

from vkctask.constraints import rows_native
from vkctask.constraints.base import (
    BoundConstraint,
    Constraint,
    DualArm,
    NativeRows,
    RowBlock,
    TickContext,
)
from vkctask.constraints.kind import BuildEnv, Kind
from vkctask.model.lie import skew
from vkctask.schema.base import Vec3, _Model
from vkctask.schema.constraint import InequalityBase
from vkctask.types import FloatArray, IntArray


class CapsuleSpec(_Model):
    """A capsule fixed to a link: the segment ``start → end`` (link frame) and a radius."""

    link: str = Field(min_length=1, description="Link (URDF name) the capsule is attached to.")
    start: Vec3 = Field(default=[0.0, 0.0, 0.0], description="Segment start in the link frame (m).")
    end: Vec3 = Field(
        default=[0.0, 0.0, 0.0],
        description="Segment end in the link frame (m); equal to start for a sphere.",
    )
    radius: float = Field(default=0.0, ge=0, description="Radius (m).")


class LinkDistanceConstraint(InequalityBase):
    """Keep two link capsules at least ``distance`` apart (clearance of their surfaces)."""

    type: Literal["link_distance"] = Field(description="Constraint kind.")
    a: CapsuleSpec = Field(description="First capsule.")
    b: CapsuleSpec = Field(description="Second capsule.")
    distance: float = Field(ge=0, description="Minimum clearance d between the surfaces (m).")


def closest_points(
    p0: FloatArray, p1: FloatArray, q0: FloatArray, q1: FloatArray
) -> tuple[float, float]:
    """Parameters ``(s, t)`` in [0, 1] of the closest points ``p0 + s (p1 − p0)`` and
    ``q0 + t (q1 − q0)`` of two segments (Ericson, Real-Time Collision Detection, 5.1.9).
    """
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    eps = 1e-12
    if a <= eps and e <= eps:
        return 0.0, 0.0
    if a <= eps:
        return 0.0, min(1.0, max(0.0, f / e))
    c = float(d1 @ r)
    if e <= eps:
        return min(1.0, max(0.0, -c / a)), 0.0
    b = float(d1 @ d2)
    denom = a * e - b * b
    s = min(1.0, max(0.0, (b * f - c * e) / denom)) if denom > eps else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        t, s = 0.0, min(1.0, max(0.0, -c / a))
    elif t > 1.0:
        t, s = 1.0, min(1.0, max(0.0, (b - c) / a))
    return s, t


class LinkDistance(NativeRows):
    """The clearance row of two capsules (see the module docstring), ``γ ≥ d + m``."""

    kernel = rows_native.LinkDistanceKernel
    kind = "link_distance"
    unit = "m"
    sense = "le"
    report_sense = "ge"

    def __init__(
        self,
        name: str,
        robot: DualArm,
        a: tuple[str, FloatArray, FloatArray, float],
        b: tuple[str, FloatArray, FloatArray, float],
        distance: float,
        gain: float = 1.0,
        margin: float = 0.0,
        slack_weight: float | None = None,
    ) -> None:
        model = robot.model
        self.links = (a[0], b[0])
        self.segments = (
            (np.asarray(a[1], float), np.asarray(a[2], float)),
            (np.asarray(b[1], float), np.asarray(b[2], float)),
        )
        self.radii = (float(a[3]), float(b[3]))
        self.joints = tuple(tuple(model.path_joints(model.root, link)) for link in self.links)
        support: list[str] = []
        for js in self.joints:
            support += [j for j in js if j not in support]
        index: IntArray = model.indices(support)
        super().__init__(
            name, 1, robot.nu, index, gain=gain, margin=margin, slack_weight=slack_weight
        )
        self.robot = robot
        self.distance = float(distance)
        at = {j: k for k, j in enumerate(support)}
        #: Block columns of each link's path joints.
        self._cols = tuple(np.array([at[j] for j in js], dtype=np.int64) for js in self.joints)

    def witness(self, ctx: TickContext) -> tuple[FloatArray, FloatArray, float]:
        """The closest points ``p_a``, ``p_b`` (world) and the clearance ``γ`` (m)."""
        ends = []
        for link, (start, end) in zip(self.links, self.segments, strict=True):
            g = ctx.relative_pose(link)
            rot, pos = g[:3, :3], g[:3, 3]
            ends.append((rot @ start + pos, rot @ end + pos))
        (p0, p1), (q0, q1) = ends
        s, t = closest_points(p0, p1, q0, q1)
        pa, pb = p0 + s * (p1 - p0), q0 + t * (q1 - q0)
        gamma = float(np.linalg.norm(pa - pb)) - self.radii[0] - self.radii[1]
        return pa, pb, gamma

    def fill_numpy(self, ctx: TickContext, out: RowBlock) -> None:
        """One row ``−nᵀ (Jp_a − Jp_b)`` and its right side ``k (γ − d − m)`` (numpy: the
        reference and the fallback of the native fill).
        """
        pa, pb, gamma = self.witness(ctx)
        diff = pa - pb
        norm = float(np.linalg.norm(diff))
        n = diff / norm if norm > 1e-12 else np.zeros(3)
        out.A[0] = 0.0
        for k, p in enumerate((pa, pb)):
            sign, link, joints, cols = (1.0, -1.0)[k], self.links[k], self.joints[k], self._cols[k]
            jac = ctx.jacobian(link, "spatial", joints, None)  # (6, n_link)
            jp = jac[:3] - skew(p) @ jac[3:]  # (3, n_link): velocity of the material point
            out.A[0, cols] -= sign * (n @ jp)
        out.b[0] = self.gain * (gamma - self.distance - self.margin)

    def task_value(self, ctx: TickContext, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Clearance (m) against the required distance (m)."""
        return np.array([self.witness(ctx)[2]]), np.array([self.distance])


class LinkDistanceKind(Kind):
    """``type: link_distance``: two capsules kept apart, in a stage that moves one of them."""

    name = "link_distance"
    spec = LinkDistanceConstraint
    unit = LinkDistance.unit
    any_moving = True

    def links(self, entry: LinkDistanceConstraint) -> Iterable[tuple[str, str]]:
        """Both capsules' links."""
        yield "a.link", entry.a.link
        yield "b.link", entry.b.link

    def moving_links(self, entry: LinkDistanceConstraint) -> Iterable[tuple[str, str]]:
        """Both links; the stage must move at least one (the other may be decided earlier)."""
        return self.links(entry)

    def build(
        self, entry: LinkDistanceConstraint, env: BuildEnv
    ) -> list[Constraint | BoundConstraint]:
        """One inequality row."""
        a, b = entry.a, entry.b
        return [
            LinkDistance(
                entry.name or entry.type,
                env.robot,
                (a.link, np.asarray(a.start), np.asarray(a.end), a.radius),
                (b.link, np.asarray(b.start), np.asarray(b.end), b.radius),
                entry.distance,
                entry.gain,
                entry.margin,
                entry.slack_weight,
            )
        ]
