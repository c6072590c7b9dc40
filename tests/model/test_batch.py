"""Batched kinematics for the log: every link's pose relative to its parent (``/tf``'s edges)
from the one joint between them equals the relative pose of the two world poses."""

from __future__ import annotations

import numpy as np
import pytest

from vkctask.errors import ModelError
from vkctask.model import RobotModel
from vkctask.model.batch import EdgePoses, LinkPoses, link_poses_batch
from vkctask.model.lie import quaternions_from_rotations


def _edges(model: RobotModel) -> tuple[list[int], list[int]]:
    order = {name: k for k, name in enumerate(model.links)}
    pairs = [(model.parent_link(n) or model.root, n) for n in model.links if n != model.root]
    return [order[p] for p, _ in pairs], [order[c] for _, c in pairs]


@pytest.mark.parametrize("name", ["pr2", "pr2_locked", "twoarm", "twoarm_base"])
def test_edge_poses_equal_the_relative_world_poses(
    name: str, request: pytest.FixtureRequest
) -> None:
    """Revolute, continuous, prismatic, fixed, locked and mimic joints (twoarm's fingers), the
    planar base: translations and quaternions (w ≥ 0) to 1e-13 of ``g_p⁻¹ g_c``'s."""
    model: RobotModel = request.getfixturevalue(name)
    parents, children = _edges(model)
    edges = EdgePoses(model, parents, children)
    assert edges._joint.size > 0 and edges._const.size > 0  # both kinds are exercised
    rng = np.random.default_rng(11)
    lo = np.where(np.isfinite(model.lower), model.lower, -3.0)
    hi = np.where(np.isfinite(model.upper), model.upper, 3.0)
    q = rng.uniform(lo, hi, size=(40, model.nq))
    links = link_poses_batch(model, q)
    gp, gc = links[:, parents], links[:, children]
    rpt = gp[:, :, :3, :3].transpose(0, 1, 3, 2)
    trans = (rpt @ (gc[:, :, :3, 3] - gp[:, :, :3, 3])[..., None])[..., 0]
    quat = quaternions_from_rotations(rpt @ gc[:, :, :3, :3])
    got = edges.translations_and_quaternions(q)
    assert got.shape == (40, len(parents), 7)
    np.testing.assert_allclose(got[..., :3], trans, atol=1e-13)
    np.testing.assert_allclose(got[..., 3:], quat, atol=1e-13)
    assert np.all(got[..., 6] >= 0.0)
    np.testing.assert_allclose(np.linalg.norm(got[..., 3:], axis=2), 1.0, atol=1e-15)


def test_a_pair_that_is_not_one_joint_apart_is_an_error(twoarm: RobotModel) -> None:
    root, tool = twoarm.links.index(twoarm.root), twoarm.links.index("right_tool")
    with pytest.raises(ModelError, match="not one joint below"):
        EdgePoses(twoarm, [root], [tool])


@pytest.mark.parametrize("name", ["pr2", "pr2_locked", "twoarm", "twoarm_base"])
def test_link_poses_of_some_links_are_those_of_every_link(
    name: str, request: pytest.FixtureRequest
) -> None:
    """``LinkPoses`` of one link (the torso, needing the base's joints alone), of the root
    (no joint), of two tools and of every link: bit for bit ``link_poses_batch``'s."""
    model: RobotModel = request.getfixturevalue(name)
    rng = np.random.default_rng(12)
    lo = np.where(np.isfinite(model.lower), model.lower, -3.0)
    hi = np.where(np.isfinite(model.upper), model.upper, 3.0)
    q = rng.uniform(lo, hi, size=(30, model.nq))
    every = link_poses_batch(model, q)
    torso = next(n for n in ("torso_lift_link", "torso_link") if n in model.links)
    tools = [n for n in model.links if n.endswith("_tool") or n.endswith("gripper_tool_frame")]
    for names in ([torso], [model.root], tools, list(model.links)):
        idx = [model.links.index(n) for n in names]
        some = LinkPoses(model, idx)
        got = some(q)
        assert got.shape == (30, len(idx), 4, 4)
        assert np.array_equal(got, every[:, idx])
        if names == [model.root]:
            assert len(some._sub) == 0
    assert len(LinkPoses(model, [model.links.index(torso)])._sub) < model._nb  # fewer bodies
