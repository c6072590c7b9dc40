"""Series extracted from a log for the figures: runs, metrics, constraints, solver stats."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vkctask.errors import LogError, VkcError
from vkctask.log import METADATA_NAME, LogReader
from vkctask.spec import chains, parse_spec_text
from vkctask.urdf import load_urdf


@dataclass(frozen=True)
class Run:
    """One log to plot and the name its lines get in legends."""

    label: str
    log: LogReader


def run_label(log: LogReader) -> str:
    """The spec name from the log's metadata, else the file's stem."""
    name = log.metadata.get(METADATA_NAME, {}).get("spec_name", "")
    return name or log.path.stem


def make_runs(logs: Sequence[LogReader]) -> list[Run]:
    """Runs with distinct labels: spec names; when two runs share one (two runs of one
    spec), every run is named by its file (its stem, else its path); a file given twice
    gets `` (2)``, `` (3)``, ...
    """
    labels = [run_label(log) for log in logs]
    if len(set(labels)) < len(labels):
        labels = [log.path.stem for log in logs]
    if len(set(labels)) < len(labels):
        labels = [str(log.path) for log in logs]
    runs: list[Run] = []
    seen: dict[str, int] = {}
    for log, label in zip(logs, labels, strict=True):
        seen[label] = seen.get(label, 0) + 1
        if seen[label] > 1:
            label = f"{label} ({seen[label]})"
        runs.append(Run(label, log))
    return runs


def phase_switches(log: LogReader) -> list[tuple[float, str]]:
    """``(time [s], message)`` of each phase switch of a run (``/events`` of kind ``phase``
    after t = 0): where a run changes controller (spec ``phases:``, the paper's Fig. 4).
    """
    if not log.has_topic("/events"):
        return []
    return [
        (t, str(m.get("message", "")))
        for t, m in log.messages("/events")
        if m.get("kind") == "phase" and t > 0
    ]


@dataclass
class JointRanges:
    """The position-limited joints one stage solves for: limits and logged positions."""

    stage: str
    names: list[str]
    lower: np.ndarray
    upper: np.ndarray
    t: np.ndarray
    position: np.ndarray  # (ticks, joints)


def joint_ranges(log: LogReader) -> dict[str, JointRanges] | None:
    """Per stage name, its joints with both position limits (from the spec and URDF the log
    carries) and their positions on ``/joint_states``; ``None`` if the log lacks these.
    """
    att = log.attachments
    if "spec.yaml" not in att or "robot.urdf" not in att or not log.has_topic("/joint_states"):
        return None
    try:
        spec = parse_spec_text(att["spec.yaml"].decode("utf-8"), check_urdf=False)
        tree = load_urdf("robot.urdf", text=att["robot.urdf"].decode("utf-8"))
        ch = chains(spec, tree)
    except (VkcError, UnicodeDecodeError, KeyError):
        return None
    msgs = log.messages("/joint_states")
    if not msgs:
        return None
    names = list(msgs[0][1].get("name", []))
    t = np.array([tt for tt, _ in msgs], dtype=float)
    pos = _padded([list(m.get("position", [])) for _, m in msgs])
    out: dict[str, JointRanges] = {}
    for i, stage in enumerate(spec.controller.stages):
        keep = [
            (k, n)
            for k, n in enumerate(names)
            if n in ch.stage_variables(spec.controller.method, i)
            and n in tree.joints
            and np.isfinite(tree.joints[n].lower)
            and np.isfinite(tree.joints[n].upper)
        ]
        cols = [k for k, _ in keep]
        out[stage.name] = JointRanges(
            stage=stage.name,
            names=[n for _, n in keep],
            lower=np.array([tree.joints[n].lower for _, n in keep], dtype=float),
            upper=np.array([tree.joints[n].upper for _, n in keep], dtype=float),
            t=t,
            position=pos[:, cols] if cols else np.zeros((len(t), 0)),
        )
    return out


def _float(x: Any) -> float:
    return np.nan if x is None else float(x)


def keyed_series(
    log: LogReader, topic: str, field: str
) -> tuple[np.ndarray, list[str], np.ndarray]:
    """Times, keys and values (one column per key) of a ``{key: float}`` field of ``topic``.

    Keys are taken in first-seen order over the whole log; a key missing at a tick is NaN.
    """
    msgs = log.messages(topic)
    keys: list[str] = []
    try:
        for _, m in msgs:
            for key in m[field]:
                if key not in keys:
                    keys.append(key)
        values = np.array(
            [[_float(m[field].get(k)) for k in keys] for _, m in msgs], dtype=float
        ).reshape(len(msgs), len(keys))
    except (KeyError, TypeError, AttributeError, ValueError) as err:
        raise LogError(f"{log.path}: {topic} messages lack a valid {field!r}: {err!r}") from err
    return np.array([t for t, _ in msgs], dtype=float), keys, values


def _padded(rows: list[list[Any]]) -> np.ndarray:
    width = max((len(r) for r in rows), default=0)
    out = np.full((len(rows), width), np.nan)
    for i, r in enumerate(rows):
        out[i, : len(r)] = [_float(x) for x in r]
    return out


@dataclass
class ConstraintSeries:
    """One constraint over a run; arrays have one row per ``/constraints`` message.

    A tick at which the constraint was not reported is NaN (``active`` False).
    """

    stage: str
    name: str
    kind: str
    sense: str
    t: np.ndarray
    value: np.ndarray
    bound: np.ndarray
    margin: np.ndarray
    slack: np.ndarray
    slack_cost: np.ndarray
    active: np.ndarray
    violation: np.ndarray

    @property
    def key(self) -> str:
        """``stage/name``: how figures name the constraint."""
        return f"{self.stage}/{self.name}"

    @property
    def has_slack(self) -> bool:
        """True if the constraint was ever reported with a slack variable."""
        return self.slack.shape[1] > 0 or bool(np.nan_to_num(self.slack_cost).any())


def constraint_series(log: LogReader) -> dict[str, ConstraintSeries]:
    """Every constraint of ``/constraints``, by ``stage/name``, in first-seen order."""
    msgs = log.messages("/constraints")
    times = np.array([t for t, _ in msgs], dtype=float)
    per_key: dict[str, list[dict[str, Any] | None]] = {}
    try:
        for i, (_, m) in enumerate(msgs):
            for c in m["constraints"]:
                key = f"{c['stage']}/{c['name']}"
                rows = per_key.setdefault(key, [None] * len(msgs))
                rows[i] = c
    except (KeyError, TypeError) as err:
        raise LogError(f"{log.path}: /constraints messages lack {err!r}") from err
    out: dict[str, ConstraintSeries] = {}
    for key, rows in per_key.items():
        first = next(r for r in rows if r is not None)
        try:
            out[key] = ConstraintSeries(
                stage=str(first["stage"]),
                name=str(first["name"]),
                kind=str(first["kind"]),
                sense=str(first["sense"]),
                t=times,
                value=_padded([r["value"] if r else [] for r in rows]),
                bound=_padded([r["bound"] if r else [] for r in rows]),
                margin=np.array([_float(r["margin"]) if r else np.nan for r in rows]),
                slack=_padded([r["slack"] if r else [] for r in rows]),
                slack_cost=np.array([_float(r["slack_cost"]) if r else np.nan for r in rows]),
                active=np.array([bool(r["active"]) if r else False for r in rows]),
                violation=np.array([_float(r["violation"]) if r else np.nan for r in rows]),
            )
        except (KeyError, TypeError, ValueError) as err:
            raise LogError(f"{log.path}: constraint {key} in /constraints lacks {err!r}") from err
    return out


@dataclass
class StageTimes:
    """Solve and total time [s] of one QP stage per ``/solver`` message (NaN if absent)."""

    name: str
    t: np.ndarray
    solve_time: np.ndarray
    total_time: np.ndarray


def solver_series(log: LogReader) -> tuple[np.ndarray, np.ndarray, dict[str, StageTimes]]:
    """Times, tick time [s] and the per-stage times of ``/solver``."""
    msgs = log.messages("/solver")
    times = np.array([t for t, _ in msgs], dtype=float)
    stages: dict[str, StageTimes] = {}
    try:
        tick = np.array([_float(m["tick_time"]) for _, m in msgs], dtype=float)
        for i, (_, m) in enumerate(msgs):
            for s in m["stages"]:
                st = stages.get(s["name"])
                if st is None:
                    nan = np.full(len(msgs), np.nan)
                    st = stages[s["name"]] = StageTimes(s["name"], times, nan, nan.copy())
                st.solve_time[i] = _float(s["solve_time"])
                st.total_time[i] = _float(s["total_time"])
    except (KeyError, TypeError, ValueError) as err:
        raise LogError(f"{log.path}: /solver messages lack {err!r}") from err
    return times, tick, stages
