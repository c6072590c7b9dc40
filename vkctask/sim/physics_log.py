"""What a physics engine's tick adds to the log: a slice of the tick's row of numbers, and per
block the ``/physics`` messages and the metric series (:class:`vkctask.sim.blocks.BlockRecorder`).

Row layout (:func:`physics_row`): internal force (3), internal torque (3), applied wrench (6),
sensed wrench (6), measured joint velocities (nq), object pose (position 3, quaternion x, y, z,
w 4).

Series (flat metrics ``<name>.max|min|mean|final``, see ``docs/run.md``):
``internal_force`` and ``internal_torque`` (norms of the internal wrench between the hands, N
and N·m), ``sensing_error.force`` / ``sensing_error.torque`` (‖sensed − applied‖, what the
controller was told versus what the human did), ``velocity_tracking_error`` (max over the joints
of |q̇_measured − q̇_commanded|).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import orjson

from vkctask.sim.engines import PhysicsSample
from vkctask.types import FloatArray


def physics_width(nq: int) -> int:
    """Length of the physics part of a tick's row."""
    return 3 + 3 + 6 + 6 + nq + 7


def physics_row(sample: PhysicsSample) -> FloatArray:
    """The tick's physics numbers, flat (module docstring): the sample's own ``row`` when the
    engine measured into one (the mujoco engine does), else its fields concatenated.
    """
    if sample.row is not None:
        return sample.row
    return np.concatenate(
        [
            sample.internal_force,
            sample.internal_torque,
            sample.applied,
            sample.sensed,
            sample.velocity,
            sample.object_pose,
        ]
    )


def measured_velocity(phys: FloatArray, nq: int) -> FloatArray:
    """The measured joint velocities of one row's physics part."""
    return phys[18 : 18 + nq]


def physics_series_block(phys: FloatArray, qdot: FloatArray) -> dict[str, FloatArray]:
    """The metric series of a block: ``phys`` (B, width), the commands ``qdot`` (B, nq)."""
    nq = qdot.shape[1]
    err = phys[:, 12:18] - phys[:, 6:12]
    track = np.abs(phys[:, 18 : 18 + nq] - qdot)
    return {
        "internal_force": np.linalg.norm(phys[:, 0:3], axis=1),
        "internal_torque": np.linalg.norm(phys[:, 3:6], axis=1),
        "sensing_error.force": np.linalg.norm(err[:, :3], axis=1),
        "sensing_error.torque": np.linalg.norm(err[:, 3:], axis=1),
        "velocity_tracking_error": track.max(axis=1) if nq else np.zeros(len(phys)),
    }


def physics_encoder(
    joint_names: list[str],
) -> Callable[[FloatArray, FloatArray, dict[str, FloatArray]], list[bytes]]:
    """An encoder of a block's ``/physics`` messages (schema ``vkctask.Physics``), one per tick,
    from the block's physics rows ``phys`` (B, width), commands ``qdot`` (B, nq) and metric
    series (:func:`physics_series_block`, whose norms the messages carry, so the log's
    ``internal_force_norm`` is the number the run's metrics were computed from).

    Vectorised per block: the block's numbers become Python floats in one ``tolist`` each and
    every message is one ``orjson`` call (the same bytes as serialising the numpy slices).
    """
    nq = len(joint_names)
    names = list(joint_names)

    def encode(phys: FloatArray, qdot: FloatArray, series: dict[str, FloatArray]) -> list[bytes]:
        rows, cmds = phys.tolist(), qdot.tolist()
        f_norm = series["internal_force"].tolist()
        tau_norm = series["internal_torque"].tolist()
        out = []
        for r, cmd, fn, tn in zip(rows, cmds, f_norm, tau_norm, strict=True):
            out.append(
                orjson.dumps(
                    {
                        "internal_force": r[0:3],
                        "internal_torque": r[3:6],
                        "internal_force_norm": fn,
                        "internal_torque_norm": tn,
                        "applied_force": r[6:9],
                        "applied_torque": r[9:12],
                        "sensed_force": r[12:15],
                        "sensed_torque": r[15:18],
                        "name": names,
                        "velocity_commanded": cmd,
                        "velocity_measured": r[18 : 18 + nq],
                        "object_position": r[18 + nq : 21 + nq],
                        "object_orientation": r[21 + nq : 25 + nq],
                    }
                )
            )
        return out

    return encode
