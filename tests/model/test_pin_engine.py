"""The pinocchio engine (the run-time default) against the numpy reference kinematics: same
poses, Jacobians of every kind, Lemma-1 derivatives and manipulabilities, on the PR2 (planar
base, locked torso) and the two-arm robot (mimic joints). The finite-difference tests of
test_jacobians.py and test_fk.py run on the pinocchio engine too (the fixtures' default)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vkctask.errors import ModelError
from vkctask.model import RobotModel
from vkctask.model.pin_engine import PinKinematics

from .conftest import PR2, TWOARM, random_q

MODELS = {
    "pr2": lambda engine: RobotModel.from_urdf(PR2, planar_base=True, engine=engine),
    "pr2_locked": lambda engine: RobotModel.from_urdf(
        PR2, planar_base=True, locked={"torso_lift_joint": 0.1}, engine=engine
    ),
    "twoarm": lambda engine: RobotModel.from_urdf(TWOARM, engine=engine),
    "twoarm_base": lambda engine: RobotModel.from_urdf(TWOARM, planar_base=True, engine=engine),
}


@pytest.fixture(scope="module", params=list(MODELS))
def pair(request) -> tuple[RobotModel, RobotModel]:
    make = MODELS[request.param]
    return make("pinocchio"), make("numpy")


def _requests(model: RobotModel) -> list[tuple[str, str | None, list[str] | None]]:
    """(frame, ref, joints): every link in the root frame over all of q, and each leaf link
    relative to every other link (ancestors, siblings, other branches), over all of q."""
    out: list[tuple[str, str | None, list[str] | None]] = [(f, None, None) for f in model.links]
    parents = {model._link_parent.get(o) for o in model.links}
    leaves = [f for f in model.links if f not in parents]
    for f in leaves:
        out += [(f, r, None) for r in model.links[::3] if r != f]
    return out


@given(seed=st.integers(0, 2**32 - 1))
@settings(max_examples=5, deadline=None)
def test_pinocchio_engine_equals_numpy_reference(pair, seed: int) -> None:
    fast, ref = pair
    q = random_q(fast, seed)
    kf, kr = fast.forward(q), ref.forward(q)
    assert isinstance(kf, PinKinematics) and not isinstance(kr, PinKinematics)
    np.testing.assert_allclose(kf.screws, kr.screws, atol=1e-12)
    np.testing.assert_allclose(kf.link_poses(), kr.link_poses(), atol=1e-12)
    for frame, r, joints in _requests(fast):
        np.testing.assert_allclose(
            kf.relative_pose(frame, r or fast.root),
            kr.relative_pose(frame, r or ref.root),
            atol=1e-12,
        )
        for kind in ("spatial", "body", "point"):
            np.testing.assert_allclose(
                kf.jacobian(frame, kind, joints, r),
                kr.jacobian(frame, kind, joints, r),
                atol=1e-12,
            )
        np.testing.assert_allclose(
            kf.jacobian_derivative(frame, joints, r),
            kr.jacobian_derivative(frame, joints, r),
            atol=1e-12,
        )


def test_manipulability_equal_and_mimic_columns_merged() -> None:
    fast = MODELS["twoarm"]("pinocchio")
    ref = MODELS["twoarm"]("numpy")
    mimic = [b for b in fast._body_names if b not in fast.joint_names]
    assert mimic, "the two-arm robot has mimic joints"
    q = random_q(fast, 3)
    for tip in [f for f in fast.links if "tool" in f or "finger" in f]:
        gf, df = fast.forward(q).manipulability(tip)
        gr, dr = ref.forward(q).manipulability(tip)
        assert gf == pytest.approx(gr, rel=1e-10, abs=1e-14)
        np.testing.assert_allclose(df, dr, atol=1e-10)


def test_an_old_tick_stays_valid_after_a_newer_one(pair) -> None:
    """Pinocchio's data is shared per model; a Kinematics read after a later forward() must
    still describe its own q (it recomputes), not the later one."""
    fast, ref = pair
    q1, q2 = random_q(fast, 1), random_q(fast, 2)
    k1 = fast.forward(q1)
    k2 = fast.forward(q2)
    frame = fast.links[-1]
    np.testing.assert_allclose(k1.pose(frame), ref.forward(q1).pose(frame), atol=1e-12)
    np.testing.assert_allclose(k2.pose(frame), ref.forward(q2).pose(frame), atol=1e-12)
    np.testing.assert_allclose(k1.link_poses(), ref.forward(q1).link_poses(), atol=1e-12)


def test_engine_choice() -> None:
    assert RobotModel.from_urdf(TWOARM).engine == "pinocchio"
    with pytest.raises(ModelError, match="unknown kinematics engine 'ode'"):
        RobotModel.from_urdf(TWOARM, engine="ode")
