"""The metrics of the paper's evidence (docs/results.md): the overlap of the arms' ellipsoids,
the tool-origin velocity difference, the VKC drift, and the CV of (12) per wrench period."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vkctask.metrics import (
    coefficient_of_variation,
    dual_arm_manipulability,
    dual_arm_ratio,
    dual_arm_ratio_batch,
    manipulability,
    manipulability_gap,
    manipulability_gap_batch,
    period_cv,
    tool_velocity_difference_batch,
    vkc_drift_batch,
)
from vkctask.model.lie import exp_se3, exp_so3, make_pose
from vkctask.sim.scenario import wrench_period
from vkctask.spec.models import ConstantWrench, SineWrench


def test_manipulability_gap_is_zero_for_equal_arms_and_one_for_a_singular_arm() -> None:
    assert manipulability_gap(0.3, 0.3) == 0.0
    assert manipulability_gap(0.3, 0.0) == 1.0
    assert manipulability_gap(0.1, 0.3) == pytest.approx(0.5)
    assert math.isnan(manipulability_gap(0.0, 0.0))
    np.testing.assert_allclose(manipulability_gap_batch([1.0, 2.0], [3.0, 2.0]), [0.5, 0.0])


def test_dual_arm_ratio_is_in_unit_interval_and_one_for_equal_ellipsoids() -> None:
    rng = np.random.default_rng(12)
    for _ in range(50):
        j1, j2 = rng.normal(size=(6, 7)), rng.normal(size=(6, 7))
        g1, g2 = manipulability(j1), manipulability(j2)
        r = dual_arm_ratio(dual_arm_manipulability(j1, j2), g1, g2)
        assert 0.0 < r <= 1.0 + 1e-12
    j = rng.normal(size=(6, 7))
    g = manipulability(j)
    assert dual_arm_ratio(dual_arm_manipulability(j, j), g, g) == pytest.approx(1.0)
    # E_2 = E_1 scaled by 2 contains E_1: the intersection is E_1, the ratio 1
    assert dual_arm_ratio(dual_arm_manipulability(j, 2 * j), g, manipulability(2 * j)) == (
        pytest.approx(1.0)
    )
    assert math.isnan(float(dual_arm_ratio_batch([0.0], [0.0], [1.0])[0]))


def test_tool_velocity_difference_is_the_finite_difference_of_the_tool_origins() -> None:
    rng = np.random.default_rng(7)
    g1 = make_pose(exp_so3(rng.normal(size=3)), rng.normal(size=3))
    g2 = make_pose(exp_so3(rng.normal(size=3)), rng.normal(size=3))
    v1, v2 = rng.normal(size=6), rng.normal(size=6)
    h = 1e-6

    def origin_velocity(g: np.ndarray, v: np.ndarray) -> np.ndarray:
        # spatial twist: g(ε) = exp(ε V̂) g
        return (exp_se3(h * v) @ g - exp_se3(-h * v) @ g)[:3, 3] / (2 * h)

    want = np.linalg.norm(origin_velocity(g1, v1) - origin_velocity(g2, v2))
    got = tool_velocity_difference_batch(g1[None], v1[None], g2[None], v2[None])[0]
    assert got == pytest.approx(want, rel=1e-6)
    # one rigid body (equal twists): the origins differ by ω × (t1 − t2), not by zero
    same = tool_velocity_difference_batch(g1[None], v1[None], g2[None], v1[None])[0]
    assert same == pytest.approx(np.linalg.norm(np.cross(v1[3:], g1[:3, 3] - g2[:3, 3])))


def test_vkc_drift_is_the_pose_error_from_where_the_vkc_puts_the_tool() -> None:
    rng = np.random.default_rng(3)
    g_tv = make_pose(exp_so3(rng.normal(size=3)), rng.normal(size=3))
    offset = make_pose(exp_so3(rng.normal(size=3)), rng.normal(size=3))
    at = g_tv @ offset
    t, r = vkc_drift_batch(at[None], g_tv[None], offset)
    assert t[0] == pytest.approx(0.0, abs=1e-12) and r[0] == pytest.approx(0.0, abs=1e-7)
    d = make_pose(exp_so3([0.0, 0.0, 0.3]), [0.01, -0.02, 0.0])
    t, r = vkc_drift_batch((at @ d)[None], g_tv[None], offset)
    assert t[0] == pytest.approx(math.hypot(0.01, 0.02))
    assert r[0] == pytest.approx(0.3)


def test_period_cv_takes_each_full_period_only() -> None:
    t = np.arange(0, 12.0, 0.01)  # 2 full periods of 5 s and a partial one
    x = 2.0 + np.sin(2 * np.pi * 0.2 * t) * np.where(t < 5.0, 0.1, 0.5)
    out = period_cv(t, x, 5.0)
    assert [p for p, _ in out] == [0.0, 5.0]
    assert out[0][1] == pytest.approx(coefficient_of_variation(x[t < 5.0 - 1e-9]))
    assert out[1][1] == pytest.approx(coefficient_of_variation(x[(t >= 5.0) & (t < 10.0)]))
    assert out[1][1] > 4 * out[0][1]
    assert period_cv(t, x, 0.0) == []
    # a run of exactly two periods (last sample one step before 10 s) has both
    t2 = np.arange(0, 10.0, 0.01)
    assert len(period_cv(t2, np.ones_like(t2), 5.0)) == 2


def test_wrench_period() -> None:
    six = [1.0] * 6
    sine = SineWrench(type="sine", amplitude=six, frequency=[0.2] * 6)
    assert wrench_period(sine) == pytest.approx(5.0)
    mixed = SineWrench(type="sine", amplitude=six, frequency=[0.2, 0.4, 0.6, 0.0, 0.2, 0.2])
    assert wrench_period(mixed) == pytest.approx(5.0)
    odd = SineWrench(type="sine", amplitude=six, frequency=[0.2, 0.3, 0.2, 0.2, 0.2, 0.2])
    assert wrench_period(odd) is None
    assert wrench_period(ConstantWrench(type="constant", value=six)) is None


def test_a_run_reports_the_per_period_cv_and_the_drift(tmp_path: object) -> None:
    from pathlib import Path

    from vkctask.expect import LogSeries
    from vkctask.sim import run_spec
    from vkctask.spec import load_spec

    root = Path(__file__).resolve().parents[1]
    spec = load_spec(
        root / "specs/pr2_fig4_vkc.yaml",
        ["simulation.wrench.frequency=[10, 10, 10, 10, 10, 10]"],  # a period of 0.1 s
    )
    res = run_spec(spec, log_path=Path(str(tmp_path)) / "run.mcap", duration=0.35, expect=False)
    m = res.summary.metrics
    assert m["dual_arm_manipulability.period_cv.count"] == 3.0
    log = LogSeries.open(str(res.log_path))
    dual = log.get("dual_arm_manipulability")
    assert dual is not None
    want = [
        coefficient_of_variation(dual.values[(dual.t >= a - 1e-9) & (dual.t < a + 0.1 - 1e-9)])
        for a in (0.0, 0.1, 0.2)
    ]
    assert m["dual_arm_manipulability.period_cv.max"] == pytest.approx(max(want), rel=1e-12)
    assert m["dual_arm_manipulability.period_cv.final"] == pytest.approx(want[-1], rel=1e-12)
    drift = log.get("vkc_drift.translation")
    assert drift is not None and np.all(np.isfinite(drift.values))
    assert m["vkc_drift.translation.max"] == pytest.approx(float(drift.values.max()))
    # coordination gain 1 keeps the tools on the VKC to well under a millimetre here
    assert m["vkc_drift.translation.max"] < 1e-3
