"""The extractors from undecoded messages equal the definition of the series, or defer to it.

:data:`vkctask.expect.fast.RAW_SERIES` reads ``/constraints``, ``/solver``, ``/vkc`` and
``/metrics`` blocks with msgspec into typed structs; :data:`vkctask.expect.series.TOPIC_SERIES`
(the stdlib's JSON decode, then Python over the dicts) defines what every series is. Here
they agree bit for bit on messages with nulls, names that come and go, optional keys present
or absent; blocks of another shape (a field missing, a string where a number is, a name twice
in one message, a ``NaN`` literal) give ``None``, and :class:`LogSeries` then reads them by
the definition, with its errors. On every shipped spec's log the two are compared in
``tests/expect/test_shipped_series.py``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import vkctask.expect.fast as fast_module
from vkctask.errors import LogError
from vkctask.expect import LogSeries
from vkctask.expect.fast import RAW_SERIES
from vkctask.expect.series import TOPIC_SERIES
from vkctask.log import LogWriter

NAN = math.nan


def encode(m: dict[str, Any] | bytes) -> bytes:
    return m if isinstance(m, bytes) else json.dumps(m, allow_nan=True).encode()


def compare(topic: str, msgs: list[dict[str, Any] | bytes]) -> bool:
    """Whether the fast extractor read the block (then: equal to the definition, bit for bit)."""
    datas = [encode(m) for m in msgs]
    t = np.arange(len(datas), dtype=np.int64) * 5_000_000 / 1e9
    got = RAW_SERIES[topic](t, datas)
    if got is None:
        return False
    want = TOPIC_SERIES[topic]([(float(ts), json.loads(d)) for ts, d in zip(t, datas, strict=True)])
    assert sorted(got) == sorted(want)
    for name, s in want.items():
        gt, gv = got[name]
        assert gt.dtype == s.t.dtype and gv.dtype == s.values.dtype, name
        np.testing.assert_array_equal(gt, s.t, err_msg=name)
        np.testing.assert_array_equal(gv, s.values, err_msg=name)
        assert gv.tobytes() == s.values.tobytes(), name  # NaN payloads and signed zeros too
    return True


def constraint(
    name: str, violation: Any = 0.1, slack_cost: Any = 0.01, active: Any = True
) -> dict[str, Any]:
    return {
        "name": name,
        "stage": "qp1",
        "kind": "height",
        "sense": "le",
        "margin": 0.0,
        "value": [0.5, None, -0.0],
        "bound": [1.0, 2.0, 3.0],
        "slack": [],
        "slack_cost": slack_cost,
        "active": active,
        "violation": violation,
    }


def test_constraints_with_nulls_and_names_that_come_and_go() -> None:
    msgs: list[dict[str, Any] | bytes] = []
    for k in range(40):
        names = ["height", "obstacle"] if k < 15 else ["height", "coordination", "obstacle"]
        if k >= 30:
            names = ["obstacle"]
        msgs.append(
            {
                "constraints": [
                    constraint(
                        n,
                        violation=None if k % 7 == 0 else 0.1 * k + j,
                        slack_cost=-0.0 if k % 5 == 0 else 1e-300 * k,
                        active=bool(k % 2),
                    )
                    for j, n in enumerate(names)
                ]
            }
        )
    assert compare("/constraints", msgs)
    assert compare("/constraints", [{"constraints": []}] * 3)
    assert compare("/constraints", [{"constraints": [constraint("a", 1, 0, False)]}])  # ints


@pytest.mark.parametrize(
    "odd",
    [
        {"constraints": [constraint("a"), constraint("a")]},  # a name twice
        {"constraints": [{k: v for k, v in constraint("a").items() if k != "violation"}]},
        {"constraints": [constraint("a", violation="0.5")]},  # a string
        b'{"constraints": [{"name": "a", "violation": NaN, "slack_cost": 0, "active": true}]}',
    ],
    ids=["twice", "missing", "string", "nan-literal"],
)
def test_constraints_of_another_shape_defer_to_the_definition(odd: dict[str, Any] | bytes) -> None:
    good: dict[str, Any] = {"constraints": [constraint("a")]}
    assert not compare("/constraints", [good, odd, good])


def solver(names: list[str], fallback: Any = False, tick: Any = 3e-4) -> dict[str, Any]:
    return {
        "stages": [
            {
                "name": n,
                "status": "optimal",
                "iterations": k + 1,
                "solve_time": 1e-5 * (k + 1),
                "total_time": 1.0,
            }
            for k, n in enumerate(names)
        ],
        "tick_time": tick,
        "fallback": fallback,
        "reason": None,
    }


def test_solver_with_fallbacks_nulls_and_stages_that_change() -> None:
    msgs: list[dict[str, Any] | bytes] = [
        solver(["qp1", "qp2"], fallback=k % 3 == 0, tick=None if k == 4 else 1e-4 * k)
        for k in range(10)
    ]
    msgs += [solver(["qp1"], fallback=None), solver([], fallback=True), solver(["qp2", "qp1"])]
    assert compare("/solver", msgs)
    assert not compare("/solver", [solver(["qp1", "qp1"])])  # a stage twice
    assert not compare("/solver", [solver(["qp1"], fallback=1)])  # not a boolean


def metrics(k: int, **extra: Any) -> dict[str, Any]:
    out: dict[str, Any] = {
        "manipulability": {"right": 0.1 * k, "left": None if k == 2 else 0.2},
        "dual_arm_manipulability": 0.01 * k,
        "closed_loop_translation_error": 1e-7 * k,
        "closed_loop_rotation_error": 1e-6,
        "twist_norm": {"right": 0.5, "left": 0.25 * k},
        "twist_difference_norm": 1e-3,
    }
    out.update(extra)
    return out


def test_metrics_with_and_without_the_optional_keys() -> None:
    assert compare("/metrics", [metrics(k) for k in range(5)])  # an old log: none of them
    full = {
        "manipulability_gap": 1e-7,
        "dual_arm_ratio": 0.08,
        "tool_velocity_difference_norm": None,
    }
    drift = {"vkc_drift": {"translation": 1e-4, "rotation": 2e-4}}
    msgs: list[dict[str, Any] | bytes] = [metrics(k, **full) for k in range(4)]
    msgs += [metrics(4, **full, **drift), metrics(5, vkc_drift=None), metrics(6, vkc_drift={})]
    msgs += [metrics(7, **full, vkc_drift={"translation": 3.0})]
    assert compare("/metrics", msgs)  # optional keys read when the first has them; drift when any
    odd = metrics(1)
    odd["manipulability"] = {"right": 1.0}  # an arm missing
    assert not compare("/metrics", [metrics(0), odd])
    assert not compare(
        "/metrics", [{k: v for k, v in metrics(0).items() if k != "twist_difference_norm"}]
    )


def test_vkc_velocities() -> None:
    names = ["vkc_x", "vkc_y", "vkc_z"]
    msgs: list[dict[str, Any] | bytes] = [
        {
            "name": names,
            "position": [0.0] * 4,
            "velocity": [0.1 * k, None if k == 3 else -0.0, 1e-9],
        }
        for k in range(6)
    ]
    assert compare("/vkc", msgs)
    assert compare("/vkc", [{"name": [], "velocity": []}] * 2)
    assert not compare("/vkc", [{"velocity": [1.0]}])  # the first message names no joint
    assert not compare(
        "/vkc", [{"name": ["a"], "velocity": [1.0]}, {"name": ["a"], "velocity": [1.0, 2.0]}]
    )


def write(path: Path, constraints: list[dict[str, Any]]) -> LogSeries:
    meta = {"spec_name": "odd", "rate_hz": 10.0, "duration": len(constraints) / 10.0}
    with LogWriter(path, metadata=meta) as log:
        for k, c in enumerate(constraints):
            log.write("/constraints", k / 10.0, {"constraints": [c]})
    return LogSeries.open(str(path))


def test_a_log_of_another_shape_reads_by_the_definition_with_its_errors(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    used: list[bool] = []
    fast: Callable[..., Any] = RAW_SERIES["/constraints"]

    def spy(t: np.ndarray, datas: list[bytes]) -> Any:
        out = fast(t, datas)
        used.append(out is not None)
        return out

    monkeypatch.setitem(fast_module.RAW_SERIES, "/constraints", spy)
    log = write(tmp_path / "a.mcap", [constraint("a", violation=0.5 * k) for k in range(5)])
    s = log.get("constraint.a.violation")
    assert s is not None and used == [True]
    np.testing.assert_array_equal(s.values, 0.5 * np.arange(5))

    used.clear()
    log = write(tmp_path / "b.mcap", [constraint("a", violation="0.5")] * 3)
    s = log.get("constraint.a.violation")  # the definition reads float("0.5")
    assert s is not None and used == [False]
    np.testing.assert_array_equal(s.values, [0.5, 0.5, 0.5])

    missing = {k: v for k, v in constraint("a").items() if k != "slack_cost"}
    log = write(tmp_path / "c.mcap", [missing])
    with pytest.raises(LogError, match="/constraints: messages lack a field"):
        log.get("constraint.a.violation")
