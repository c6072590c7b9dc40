"""A synthetic run log written with the real LogWriter, shaped like the paper's Fig. 5 run."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import pytest

from vkctask.log import LogWriter

ALL_TOPICS = (
    "/joint_states",
    "/vkc",
    "/wrench",
    "/command",
    "/constraints",
    "/metrics",
    "/solver",
    "/events",
    "/tf",
)

MakeLog = Callable[..., Path]


def write_synthetic_log(
    path: Path,
    *,
    spec_name: str | None = "synthetic_fig5",
    topics: Iterable[str] = ALL_TOPICS,
    ticks: int = 120,
    dt: float = 0.05,
    phase: float = 0.0,
    kinds: Iterable[str] | None = None,
) -> Path:
    """Write ``ticks`` ticks of every topic in ``topics``; values are smooth functions of t.

    The height starts above its bound and the obstacle clearance below its bound; both
    converge, and the slack costs decay to zero (as in the paper's Fig. 5). ``kinds`` keeps
    only the constraints of those kinds (default: obstacle, height, joint_limits).
    """
    topics = set(topics)
    metadata = {"vkctask_version": "0.1.0", "spec_hash": "deadbeef"}
    if spec_name is not None:
        metadata["spec_name"] = spec_name
    with LogWriter(
        path,
        metadata=metadata,
        attachments={"spec.yaml": (b"name: synthetic\n", "application/yaml")},
    ) as log:
        for k in range(ticks):
            t = k * dt
            decay = math.exp(-t)
            s = math.sin(2 * math.pi * 0.2 * t + phase)
            if "/joint_states" in topics:
                log.write(
                    "/joint_states",
                    t,
                    {
                        "name": ["base_x", "r_j1", "l_j1"],
                        "position": [0.1 * t, s, -s],
                        "velocity": [0.1, s, -s],
                    },
                )
            if "/vkc" in topics:
                log.write(
                    "/vkc",
                    t,
                    {
                        "name": [
                            "vkc_x",
                            "vkc_y",
                            "vkc_z",
                            "vkc_ball_x",
                            "vkc_ball_y",
                            "vkc_ball_z",
                        ],
                        "position": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
                        "velocity": [0.01 * s, 0.02 * s, -0.01 * s, 0.0, 0.001 * s, 0.0],
                    },
                )
            if "/wrench" in topics:
                log.write(
                    "/wrench",
                    t,
                    {"frame": "virtual", "force": [0, 2 * s, 2 * s], "torque": [s, 0, 0]},
                )
            if "/command" in topics:
                log.write(
                    "/command",
                    t,
                    {
                        "name": ["base_x", "r_j1", "l_j1"],
                        "velocity": [0.1, s, -s],
                        "fallback": False,
                        "reason": None,
                    },
                )
            if "/constraints" in topics:
                rows: list[dict[str, object]] = [
                    {
                        "name": "obstacle",
                        "stage": "qp1",
                        "kind": "obstacle",
                        "sense": "ge",
                        "value": [1.0 - 0.4 * decay],
                        "bound": [1.0],
                        "margin": 0.02,
                        "slack": [0.3 * decay],
                        "slack_cost": 100 * (0.3 * decay) ** 2,
                        "active": decay > 0.1,
                        "violation": 0.4 * decay,
                    },
                    {
                        "name": "height",
                        "stage": "qp2",
                        "kind": "height",
                        "sense": "le",
                        "value": [-0.05 + 0.2 * decay],
                        "bound": [-0.05],
                        "margin": 0.01,
                        "slack": [0.1 * decay],
                        "slack_cost": 100 * (0.1 * decay) ** 2,
                        "active": True,
                        "violation": 0.2 * decay,
                    },
                    {
                        "name": "joint_limits",
                        "stage": "qp2",
                        "kind": "joint_limits",
                        "sense": "le",
                        "value": [s, -s],
                        "bound": [2.0, 2.0],
                        "margin": 0.05,
                        "slack": [],
                        "slack_cost": 0.0,
                        "active": False,
                        "violation": 0.0,
                    },
                ]
                keep = rows if kinds is None else [c for c in rows if c["kind"] in kinds]
                log.write("/constraints", t, {"constraints": keep})
            if "/metrics" in topics:
                log.write(
                    "/metrics",
                    t,
                    {
                        "manipulability": {"right": 0.08 + 0.01 * s, "left": 0.08 - 0.01 * s},
                        "dual_arm_manipulability": 0.07 + 0.002 * s if k != 5 else float("nan"),
                        "closed_loop_translation_error": 1e-4 * (1 + s),
                        "closed_loop_rotation_error": 1e-3 * (1 - s),
                        "twist_norm": {"right": 0.1 + 0.05 * s, "left": 0.1 + 0.04 * s},
                        "twist_difference_norm": 0.01 * abs(s),
                    },
                )
            if "/solver" in topics:
                log.write(
                    "/solver",
                    t,
                    {
                        "stages": [
                            {
                                "name": "qp1",
                                "status": "optimal",
                                "iterations": 2,
                                "solve_time": 3e-5 * (1.5 + s),
                                "total_time": 6e-5,
                            },
                            {
                                "name": "qp2",
                                "status": "optimal",
                                "iterations": 3,
                                "solve_time": 4e-5 * (1.5 - s),
                                "total_time": 8e-5,
                            },
                        ],
                        "tick_time": 2e-4,
                        "fallback": False,
                        "reason": None,
                    },
                )
            if "/events" in topics and k == 0:
                log.write("/events", t, {"kind": "start", "stage": None, "message": "run"})
            if "/tf" in topics:
                T = np.eye(4)
                T[0, 3] = 0.1 * t
                log.write_frame_transforms(t, [("world", "base_footprint", T)])
    return path


@pytest.fixture
def make_log(tmp_path: Path) -> MakeLog:
    """``make_log(name, **kwargs)``: a synthetic log in ``tmp_path`` (see write_synthetic_log)."""

    def make(name: str = "run.mcap", **kwargs: object) -> Path:
        return write_synthetic_log(tmp_path / name, **kwargs)  # type: ignore[arg-type]

    return make
