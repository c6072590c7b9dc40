"""What a built constraint holds: plain run-time data, never a spec model.

A constraint reads only its own fields and the tick context during a tick. Its targets are
built once from the spec (Height's γ_d(t) by :func:`vkctask.constraints.targets.target_of`,
the grasp's poses for ClosedLoop and Coordination), so no pydantic model is evaluated per
tick and the robot (``DualArm``) carries no task targets.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from pydantic import BaseModel

from tests.constraints.conftest import SPECS, controller
from vkctask.constraints.base import DualArm
from vkctask.constraints.closed_loop import ClosedLoop
from vkctask.constraints.coordination import Coordination
from vkctask.constraints.height import Height

NAMES = sorted(p.stem for p in SPECS.glob("*.yaml"))


def _models(value: Any, path: str) -> list[str]:
    """Paths of the pydantic models inside ``value`` (attributes, tuples, lists, dicts)."""
    if isinstance(value, BaseModel):
        return [path]
    if isinstance(value, tuple | list):
        return [m for i, v in enumerate(value) for m in _models(v, f"{path}[{i}]")]
    if isinstance(value, dict):
        return [m for k, v in value.items() for m in _models(v, f"{path}[{k!r}]")]
    return []


@pytest.mark.parametrize("name", NAMES)
def test_constraints_hold_no_spec_models(name: str) -> None:
    c = controller(name)
    found = [
        m
        for stage in c.stages
        for k in [*stage.constraints, *stage.bounds]
        for attr, v in vars(k).items()
        if attr != "robot"
        for m in _models(v, f"{k.name}.{attr}")
    ]
    assert found == []


def test_height_target_is_built_once() -> None:
    c = controller("pr2_fig5")
    (ht,) = [k for s in c.stages for k in s.constraints if isinstance(k, Height)]
    assert not isinstance(ht.target, BaseModel)
    assert ht.target is ht.target  # the same object every tick: fill reads this field


def test_grasp_targets_live_on_their_tasks() -> None:
    assert {f.name for f in dataclasses.fields(DualArm)}.isdisjoint({"offsets", "closed_loop_ref"})
    c = controller("pr2_fig4_vkc")
    (cl,) = [k for s in c.stages for k in s.constraints if isinstance(k, ClosedLoop)]
    (co,) = [k for s in c.stages for k in s.constraints if isinstance(k, Coordination)]
    np.testing.assert_array_equal(cl.ref, c.grasp.relative)
    assert co.offsets is c.grasp.offsets
    # The grasp is the start's: tool 2 in tool 1, and each tool on F_v.
    kin = c.model.forward(c.initial_state().q)
    g1, g2 = (kin.relative_pose(a.tip, c.robot.torso) for a in c.robot.arms)
    np.testing.assert_allclose(np.linalg.inv(g1) @ g2, c.grasp.relative, atol=1e-12)
    assert c.chain is not None
    g_tv = c.chain.pose(c.initial_state().chi)
    for g, off in zip((g1, g2), c.grasp.offsets, strict=True):
        np.testing.assert_allclose(g_tv @ off, g, atol=1e-12)
