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
from typing import Any

import numpy as np
import orjson

from vkctask.sim.engines import PhysicsSample
from vkctask.types import FloatArray

_OPT = orjson.OPT_SERIALIZE_NUMPY


def _dumps(x: Any) -> bytes:
    return orjson.dumps(x, option=_OPT)


def physics_width(nq: int) -> int:
    """Length of the physics part of a tick's row."""
    return 3 + 3 + 6 + 6 + nq + 7


def physics_row(sample: PhysicsSample) -> FloatArray:
    """The tick's physics numbers, flat (module docstring)."""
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


def physics_encoder(joint_names: list[str]) -> Callable[[FloatArray, FloatArray], bytes]:
    """An encoder of one tick's ``/physics`` message (schema ``vkctask.Physics``) from its
    physics row and command ``qdot``; the constant parts are encoded once.
    """
    nq = len(joint_names)
    names = _dumps(joint_names)

    def encode(phys: FloatArray, qdot: FloatArray) -> bytes:
        f, tau = phys[0:3], phys[3:6]
        return b"".join(
            [
                b'{"internal_force":',
                _dumps(f),
                b',"internal_torque":',
                _dumps(tau),
                b',"internal_force_norm":',
                _dumps(float(np.linalg.norm(f))),
                b',"internal_torque_norm":',
                _dumps(float(np.linalg.norm(tau))),
                b',"applied_force":',
                _dumps(phys[6:9]),
                b',"applied_torque":',
                _dumps(phys[9:12]),
                b',"sensed_force":',
                _dumps(phys[12:15]),
                b',"sensed_torque":',
                _dumps(phys[15:18]),
                b',"name":',
                names,
                b',"velocity_commanded":',
                _dumps(qdot),
                b',"velocity_measured":',
                _dumps(phys[18 : 18 + nq]),
                b',"object_position":',
                _dumps(phys[18 + nq : 21 + nq]),
                b',"object_orientation":',
                _dumps(phys[21 + nq : 25 + nq]),
                b"}",
            ]
        )

    return encode
