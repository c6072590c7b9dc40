"""Synthetic run logs: known series on a known time grid, written with the real LogWriter."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from vkctask.expect import LogSeries
from vkctask.log import LogWriter

RATE = 10.0  # Hz: ticks at t = 0, 0.1, ..., 0.9 for a 1 s run


def write_log(
    path: Path,
    *,
    violation: np.ndarray,
    gamma: np.ndarray | None = None,
    fallback_at: tuple[int, ...] = (),
    duration: float | None = None,
) -> Path:
    """A log of ``len(violation)`` ticks at 10 Hz: constraint ``height`` with ``violation``,
    dual-arm manipulability ``gamma``; ticks in ``fallback_at`` fell back (no reports)."""
    n = len(violation)
    gamma = np.linspace(1.0, 2.0, n) if gamma is None else gamma
    meta = {"spec_name": "synthetic", "rate_hz": RATE, "duration": duration or n / RATE}
    with LogWriter(path, metadata=meta) as log:
        for k in range(n):
            t = k / RATE
            fell = k in fallback_at
            log.write(
                "/joint_states",
                t,
                {"name": ["j1", "j2"], "position": [0.1 * k, -0.2 * k], "velocity": [1.0, -2.0]},
            )
            log.write(
                "/solver",
                t,
                {
                    "stages": [
                        {
                            "name": "qp1",
                            "status": "optimal",
                            "iterations": 2,
                            "solve_time": 1e-4,
                            "total_time": 2e-4,
                        }
                    ],
                    "tick_time": 3e-4,
                    "fallback": fell,
                    "reason": "infeasible" if fell else None,
                },
            )
            if fell:
                continue
            log.write(
                "/constraints",
                t,
                {
                    "constraints": [
                        {
                            "name": "height",
                            "stage": "qp1",
                            "kind": "height",
                            "sense": "le",
                            "value": [0.0],
                            "bound": [0.0],
                            "margin": 0.0,
                            "slack": [0.0],
                            "slack_cost": float(violation[k]) ** 2,
                            "active": bool(violation[k] > 0),
                            "violation": float(violation[k]),
                        }
                    ]
                },
            )
            log.write(
                "/metrics",
                t,
                {
                    "manipulability": {"right": 1.0, "left": 1.0},
                    "dual_arm_manipulability": float(gamma[k]),
                    "closed_loop_translation_error": 0.0,
                    "closed_loop_rotation_error": 0.0,
                    "twist_norm": {"right": 0.0, "left": 0.0},
                    "twist_difference_norm": 0.0,
                },
            )
    return path


@pytest.fixture
def make_log(tmp_path: Path) -> Callable[..., LogSeries]:
    counter = iter(range(1000))

    def make(**kwargs: object) -> LogSeries:
        path = tmp_path / f"log{next(counter)}.mcap"
        return LogSeries.open(str(write_log(path, **kwargs)))  # type: ignore[arg-type]

    return make
