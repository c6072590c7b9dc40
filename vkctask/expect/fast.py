"""Series straight from a block of undecoded messages, for the topics where decoding costs most.

The definition of every series is :data:`vkctask.expect.series.TOPIC_SERIES`: an extractor
over decoded JSON messages (dicts). For ``/constraints`` and ``/solver`` that is most of the
cost of evaluating a run's claims: a pr2_fig5 tick's ``/constraints`` message holds ten
constraint objects with their value, bound and slack vectors (3 KB), and orjson builds every
dict, string and float of them (about 80 ms for a 20 s run), then a Python loop picks three
numbers per constraint. Here the messages are decoded with msgspec into small typed
structs that hold only the fields the series read (msgspec skips the others without building
them, about 4× faster on these messages), and the columns are gathered into arrays at once.

An extractor returns ``None`` when a block is not of the shape it knows (a field missing or of
another JSON type, a constraint name twice in one message, JSON that msgspec refuses such as a
``NaN`` literal); :class:`~vkctask.expect.series.LogSeries` then reads that block through the
definition. So these functions only ever agree with the definition or defer to it; the tests
hold them equal bit for bit on every shipped spec's log (``tests/expect/test_fast.py``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import msgspec
import numpy as np
from msgspec import UNSET, UnsetType

from vkctask.spec.series import CONSTRAINT_FIELDS

#: A JSON number, a boolean or null (what the definition's ``float(x)`` / NaN reads).
_Value = float | bool | None


class _Constraint(msgspec.Struct, gc=False):
    name: str
    violation: _Value
    slack_cost: _Value
    active: _Value


class _Constraints(msgspec.Struct, gc=False):
    constraints: list[_Constraint]


class _Stage(msgspec.Struct, gc=False):
    name: str
    solve_time: _Value
    iterations: _Value


class _Solver(msgspec.Struct, gc=False):
    stages: list[_Stage]
    tick_time: _Value
    fallback: bool | None


class _Vector(msgspec.Struct, gc=False):
    velocity: list[_Value]
    name: list[str] | UnsetType = UNSET


class _Metrics(msgspec.Struct, gc=False):
    manipulability: dict[str, _Value]
    twist_norm: dict[str, _Value]
    dual_arm_manipulability: _Value
    closed_loop_translation_error: _Value
    closed_loop_rotation_error: _Value
    twist_difference_norm: _Value
    manipulability_gap: _Value | UnsetType = UNSET
    dual_arm_ratio: _Value | UnsetType = UNSET
    tool_velocity_difference_norm: _Value | UnsetType = UNSET
    vkc_drift: dict[str, _Value] | UnsetType | None = UNSET


_DECODE_CONSTRAINTS = msgspec.json.Decoder(_Constraints).decode
_DECODE_SOLVER = msgspec.json.Decoder(_Solver).decode
_DECODE_VECTOR = msgspec.json.Decoder(_Vector).decode
_DECODE_METRICS = msgspec.json.Decoder(_Metrics).decode
#: The optional scalar metrics (the paper's evidence, issue 12): a series if the first message
#: has the key.
_OPTIONAL = ("manipulability_gap", "dual_arm_ratio", "tool_velocity_difference_norm")
assert CONSTRAINT_FIELDS == ("violation", "slack_cost", "active"), CONSTRAINT_FIELDS

#: Series by name, as (times [s], values): what :class:`~vkctask.expect.series.Series` holds.
Columns = dict[str, tuple[np.ndarray, np.ndarray]]
RawExtract = Callable[[np.ndarray, list[bytes]], "Columns | None"]


def _runs(signatures: list[tuple[str, ...]]) -> list[tuple[int, int]]:
    """``[start, end)`` of each run of messages with the same entry names."""
    out: list[tuple[int, int]] = []
    start = 0
    for k in range(1, len(signatures) + 1):
        if k == len(signatures) or signatures[k] != signatures[start]:
            out.append((start, k))
            start = k
    return out


def _gather(
    t: np.ndarray,
    signatures: list[tuple[str, ...]],
    values: np.ndarray,
    prefix: str,
    fields: tuple[str, ...],
) -> Columns | None:
    """The series ``{prefix}.{entry name}.{field}`` from ``values`` (one row per field; one
    column per entry of every message, in message order), or ``None`` if a message names an
    entry twice. A name absent from some messages has the times of the messages that hold it.
    """
    parts: dict[str, tuple[list[np.ndarray], list[np.ndarray]]] = {}
    row = 0
    for start, end in _runs(signatures):
        run_t = t if (start, end) == (0, len(t)) else t[start:end]  # one array per run, shared
        names = signatures[start]
        k = len(names)
        if len(set(names)) != k:
            return None
        block = values[:, row : row + (end - start) * k].reshape(len(fields), end - start, k)
        row += (end - start) * k
        for j, name in enumerate(names):
            for f, field in enumerate(fields):
                tt, vv = parts.setdefault(f"{prefix}.{name}.{field}", ([], []))
                tt.append(run_t)
                vv.append(block[f, :, j])
    out: Columns = {}
    for key, (tt, vv) in parts.items():
        times = tt[0] if len(tt) == 1 else np.concatenate(tt)
        vals = vv[0].copy() if len(vv) == 1 else np.concatenate(vv)
        out[key] = (times, vals)
    return out


def constraints(t: np.ndarray, datas: list[bytes]) -> Columns | None:
    """``/constraints``: ``constraint.<name>.<field>`` (the definition's ``_constraints``)."""
    try:
        msgs = [_DECODE_CONSTRAINTS(d) for d in datas]
    except (msgspec.DecodeError, msgspec.ValidationError):
        return None
    signatures = [tuple([c.name for c in m.constraints]) for m in msgs]
    cs = [c for m in msgs for c in m.constraints]
    values = np.array(
        [[c.violation for c in cs], [c.slack_cost for c in cs], [c.active for c in cs]],
        dtype=float,
    ).reshape(len(CONSTRAINT_FIELDS), len(cs))
    return _gather(t, signatures, values, "constraint", CONSTRAINT_FIELDS)


def solver(t: np.ndarray, datas: list[bytes]) -> Columns | None:
    """``/solver``: ``tick_time``, ``fallback`` and ``solver.<stage>.<field>`` (the
    definition's ``_solver``).
    """
    try:
        msgs = [_DECODE_SOLVER(d) for d in datas]
    except (msgspec.DecodeError, msgspec.ValidationError):
        return None
    tick = np.array([m.tick_time for m in msgs], dtype=float)
    fallback = np.array([bool(m.fallback) for m in msgs], dtype=float)
    out: Columns = {"tick_time": (t, tick), "fallback": (t, fallback)}
    signatures = [tuple([s.name for s in m.stages]) for m in msgs]
    ss = [s for m in msgs for s in m.stages]
    values = np.array(
        [[s.solve_time for s in ss], [s.iterations for s in ss]], dtype=float
    ).reshape(2, len(ss))
    stages = _gather(t, signatures, values, "solver", ("solve_time", "iterations"))
    if stages is None:
        return None
    out.update(stages)
    return out


def vkc(t: np.ndarray, datas: list[bytes]) -> Columns | None:
    """``/vkc``: ``chi_dot_norm`` and ``vkc.<joint>.velocity`` (the definition's ``_vkc``)."""
    try:
        msgs = [_DECODE_VECTOR(d) for d in datas]
        v = np.array([m.velocity for m in msgs], dtype=float).reshape(len(msgs), -1)
    except (msgspec.DecodeError, msgspec.ValidationError, ValueError):
        return None
    names = msgs[0].name
    if isinstance(names, UnsetType):
        return None
    out: Columns = {"chi_dot_norm": (t, np.linalg.norm(v, axis=1))}
    for k, j in enumerate(names):
        out[f"vkc.{j}.velocity"] = (t, v[:, k].copy())
    return out


def metrics(t: np.ndarray, datas: list[bytes]) -> Columns | None:
    """``/metrics``: the run metrics by name (the definition's ``_metrics``)."""
    try:
        msgs = [_DECODE_METRICS(d) for d in datas]
    except (msgspec.DecodeError, msgspec.ValidationError):
        return None
    first = msgs[0]
    columns: dict[str, list[Any]] = {}
    try:
        for a in first.manipulability:
            columns[f"manipulability.{a}"] = [m.manipulability[a] for m in msgs]
        for a in first.twist_norm:
            columns[f"twist_norm.{a}"] = [m.twist_norm[a] for m in msgs]
    except KeyError:  # an arm missing from a later message: the definition says so
        return None
    columns["dual_arm_manipulability"] = [m.dual_arm_manipulability for m in msgs]
    columns["closed_loop.translation_error"] = [m.closed_loop_translation_error for m in msgs]
    columns["closed_loop.rotation_error"] = [m.closed_loop_rotation_error for m in msgs]
    columns["twist_difference_norm"] = [m.twist_difference_norm for m in msgs]
    for key in _OPTIONAL:  # a series if the first message has it; absent later → NaN
        if getattr(first, key) is not UNSET:
            column = [getattr(m, key) for m in msgs]
            columns[key] = [None if x is UNSET else x for x in column]
    drifts = [m.vkc_drift for m in msgs]
    if any(d is not UNSET for d in drifts):
        ds = [d if isinstance(d, dict) else {} for d in drifts]
        columns["vkc_drift.translation"] = [d.get("translation") for d in ds]
        columns["vkc_drift.rotation"] = [d.get("rotation") for d in ds]
    values = np.array(list(columns.values()), dtype=float).reshape(len(columns), len(msgs))
    return {name: (t, values[k]) for k, name in enumerate(columns)}


#: Topic → its extractor from undecoded messages (the other topics are decoded with orjson and
#: read by the definition).
RAW_SERIES: dict[str, RawExtract] = {
    "/constraints": constraints,
    "/solver": solver,
    "/vkc": vkc,
    "/metrics": metrics,
}
