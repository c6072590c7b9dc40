"""Baselines: a run's metrics (and optionally its joint trajectories) recorded in a JSON file,
and the comparison of a later run with them, metric by metric, with per-metric tolerances.

The metrics of a baseline are, for every deterministic series of the log (all but the
wall-clock ``tick_time`` and ``solver.*`` series), its ``max``, ``min``, ``mean`` and ``final``
over the first ``duration`` seconds (ticks with ``t < duration``), the ``cv`` of
``dual_arm_manipulability``, and the counts ``ticks`` and ``fallbacks``. The simulation is
causal, so the first seconds of a longer run give the same numbers as a run of that length.

Nothing here rewrites a file unless asked (:func:`write_baseline`); the pytest plugin asks only
under ``--vkc-update-baselines`` and prints what changed.
"""

from __future__ import annotations

import fnmatch
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from vkctask import __version__
from vkctask.errors import VkcError
from vkctask.expect.series import TOPIC_SERIES, LogSeries
from vkctask.log import METADATA_NAME
from vkctask.metrics import coefficient_of_variation
from vkctask.spec.models import BaselineSpec

FORMAT = "vkctask-baseline/1"
#: Series that depend on the machine, never recorded.
MACHINE_DEPENDENT = ("tick_time", "solver.")
#: Aggregates recorded for every series.
BASELINE_AGGREGATES = ("max", "min", "mean", "final")

Status = Literal["match", "drift", "missing", "not_compared"]


class BaselineError(VkcError):
    """A baseline file that cannot be read or is not a vkctask baseline."""


@dataclass
class Recorded:
    """What a run gives for its baseline: metrics, and optionally trajectories."""

    duration: float
    metrics: dict[str, float]
    spec_name: str = ""
    spec_hash: str = ""
    trajectories: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        """The baseline as JSON data (the file's content)."""
        out: dict[str, Any] = {
            "format": FORMAT,
            "spec_name": self.spec_name,
            "spec_hash": self.spec_hash,
            "vkctask_version": __version__,
            "duration": self.duration,
            "metrics": {k: _enc(v) for k, v in sorted(self.metrics.items())},
        }
        if self.trajectories is not None:
            out["trajectories"] = self.trajectories
        return out

    @classmethod
    def from_json(cls, data: Any, where: str) -> Recorded:
        """A baseline from JSON data; ``where`` names the file in errors."""
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise BaselineError(f"{where}: not a vkctask baseline (format {FORMAT!r})")
        try:
            metrics = {str(k): _dec(v) for k, v in data["metrics"].items()}
            return cls(
                float(data["duration"]),
                metrics,
                str(data.get("spec_name", "")),
                str(data.get("spec_hash", "")),
                data.get("trajectories"),
            )
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise BaselineError(f"{where}: malformed baseline: {err!r}") from None


def _enc(x: float) -> float | None:
    return None if math.isnan(x) else x


def _dec(x: Any) -> float:
    return math.nan if x is None else float(x)


def _excluded(name: str, patterns: list[str]) -> bool:
    return name.startswith(MACHINE_DEPENDENT) or any(fnmatch.fnmatchcase(name, p) for p in patterns)


def record(log: LogSeries, cfg: BaselineSpec, duration: float) -> Recorded:
    """The baseline of ``log`` over its first ``duration`` s (ticks with ``t < duration``)."""
    limit = duration - 0.5 * log.info.dt
    per_series: dict[str, dict[str, float]] = {}
    for topic in TOPIC_SERIES:  # one topic's series at a time: memory is the largest topic's
        names = [n for n in log.names([topic]) if not _excluded(n, cfg.exclude)]
        log.load(names)
        for name in names:
            s = log.get(name)
            assert s is not None
            per_series[name] = _aggregates(name, s.values[s.t < limit], cfg)
        log.release(n for n in names if n != "fallback")
    metrics: dict[str, float] = {}
    for name in sorted(per_series):
        metrics.update(per_series[name])
    ticks = round(duration * log.info.rate_hz)
    falls = log.fallback_times()
    for key, value in (("ticks", ticks), ("fallbacks", int(np.count_nonzero(falls < limit)))):
        if not _excluded(key, cfg.exclude):
            metrics[key] = float(value)
    meta = log.log.metadata.get(METADATA_NAME, {})
    traj = _trajectories(log, cfg, limit) if cfg.trajectories else None
    return Recorded(duration, metrics, meta.get("spec_name", ""), meta.get("spec_hash", ""), traj)


def _aggregates(name: str, v: np.ndarray, cfg: BaselineSpec) -> dict[str, float]:
    """The recorded aggregates of one series' values ``v`` (none for an empty series)."""
    out: dict[str, float] = {}
    if v.size == 0:
        return out
    for agg, value in (
        ("max", np.max(v)),
        ("min", np.min(v)),
        ("mean", np.mean(v)),
        ("final", v[-1]),
    ):
        key = f"{name}.{agg}"
        if not _excluded(key, cfg.exclude):
            out[key] = float(value)
    if name == "dual_arm_manipulability" and not _excluded(f"{name}.cv", cfg.exclude):
        out[f"{name}.cv"] = coefficient_of_variation(v)
    return out


def _trajectories(log: LogSeries, cfg: BaselineSpec, limit: float) -> dict[str, Any]:
    names = [n for n in log.names(["/joint_states"]) if n.endswith(".position")]
    if not names:
        return {"step": cfg.trajectory_step, "t": [], "joints": {}}
    log.load(names)
    s0 = log.get(names[0])
    assert s0 is not None
    keep = s0.t < limit
    t = s0.t[keep]
    # One sample per step: the first logged tick at or after each multiple of the step.
    slots = np.floor(t / cfg.trajectory_step + 1e-9)
    pick = np.flatnonzero(np.r_[True, np.diff(slots) > 0])
    joints: dict[str, list[float | None]] = {}
    for n in names:
        s = log.get(n)
        assert s is not None
        v = s.values[keep][pick]
        joints[n.removeprefix("joint.").removesuffix(".position")] = [_enc(float(x)) for x in v]
    log.release(names)
    return {
        "step": cfg.trajectory_step,
        "t": [round(float(x), 9) for x in t[pick]],
        "joints": joints,
    }


def tolerance(name: str, cfg: BaselineSpec) -> tuple[float, float]:
    """``(rel_tol, abs_tol)`` of metric ``name``: the first matching pattern, else defaults."""
    for pattern, tol in cfg.tolerances.items():
        if fnmatch.fnmatchcase(name, pattern):
            rel = cfg.rel_tol if tol.rel_tol is None else tol.rel_tol
            ab = cfg.abs_tol if tol.abs_tol is None else tol.abs_tol
            return rel, ab
    return cfg.rel_tol, cfg.abs_tol


def _same(a: float, b: float, rel: float, ab: float) -> bool:
    # NaN matches NaN: e.g. the spread of (12) is undefined when it is 0 throughout.
    return (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=rel, abs_tol=ab)


@dataclass
class Comparison:
    """A run against its baseline: what differs, one line each."""

    status: Status
    file: Path
    differences: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    #: Metrics compared (0 unless the baseline was read).
    compared: int = 0

    @property
    def ok(self) -> bool:
        """Whether the baseline matched (or was not compared)."""
        return self.status in ("match", "not_compared")

    def lines(self) -> list[str]:
        """The comparison as report lines."""
        head = {
            "match": f"baseline {self.file}: {self.compared} metrics within tolerance",
            "drift": f"baseline {self.file}: {len(self.differences)} difference(s)",
            "missing": f"baseline {self.file}: missing",
            "not_compared": f"baseline {self.file}: not compared",
        }[self.status]
        return [head, *(f"  {d}" for d in self.differences), *(f"  note: {n}" for n in self.notes)]


def _fmt(x: float) -> str:
    return "nan" if math.isnan(x) else f"{x:.9g}"


def diff_metrics(got: Recorded, want: Recorded, cfg: BaselineSpec) -> list[str]:
    """One line per metric out of tolerance, added or removed."""
    out: list[str] = []
    for k in sorted(set(want.metrics) | set(got.metrics)):
        if k not in got.metrics:
            out.append(f"{k}: in the baseline ({_fmt(want.metrics[k])}), not in the run")
            continue
        if k not in want.metrics:
            out.append(f"{k}: new in the run ({_fmt(got.metrics[k])}), not in the baseline")
            continue
        a, b = got.metrics[k], want.metrics[k]
        rel, ab = tolerance(k, cfg)
        if not _same(a, b, rel, ab):
            d = abs(a - b)
            r = d / abs(b) if b not in (0.0,) and not math.isnan(d) else math.inf
            out.append(
                f"{k}: {_fmt(a)} vs baseline {_fmt(b)} (|Δ| {d:.3g}, rel {r:.3g}; "
                f"tolerance rel {rel:g}, abs {ab:g})"
            )
    return out


def diff_trajectories(got: Recorded, want: Recorded, tol: float) -> list[str]:
    """One line per joint whose position departs from the baseline by more than ``tol``."""
    g, w = got.trajectories, want.trajectories
    if w is None:
        return [] if g is None else ["trajectories: recorded by the run, not in the baseline"]
    if g is None:
        return ["trajectories: in the baseline, not recorded by the run"]
    if g["t"] != w["t"]:
        return [
            f"trajectories: sample times differ ({len(g['t'])} samples vs {len(w['t'])} in the "
            "baseline; a different rate, decimation or step)"
        ]
    out: list[str] = []
    t = np.asarray(w["t"], dtype=float)
    for joint in sorted(set(g["joints"]) | set(w["joints"])):
        if joint not in g["joints"] or joint not in w["joints"]:
            where = "baseline" if joint in w["joints"] else "run"
            out.append(f"joint {joint}: only in the {where}'s trajectories")
            continue
        a = np.array([_dec(x) for x in g["joints"][joint]])
        b = np.array([_dec(x) for x in w["joints"][joint]])
        d = np.abs(a - b)
        d[np.isnan(a) & np.isnan(b)] = 0.0
        d[np.isnan(d)] = math.inf
        k = int(np.argmax(d))
        if d[k] > tol:
            out.append(
                f"joint {joint} position: {_fmt(a[k])} vs baseline {_fmt(b[k])} at "
                f"t = {t[k]:.3f} s (|Δ| {d[k]:.3g} > {tol:g}; the largest departure)"
            )
    return out


def baseline_duration(cfg: BaselineSpec, spec_duration: float) -> float:
    """The time a baseline covers: its own ``duration``, else the spec's."""
    return cfg.duration if cfg.duration is not None else spec_duration


def read_baseline(path: Path) -> Recorded | None:
    """The baseline at ``path``, ``None`` if there is no such file."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        return None
    except OSError as err:
        raise BaselineError(f"cannot read baseline {path}: {err.strerror or err}") from None
    try:
        data = json.loads(text)
    except ValueError as err:
        raise BaselineError(f"{path}: not JSON: {err}") from None
    return Recorded.from_json(data, str(path))


def compare(
    log: LogSeries, cfg: BaselineSpec, path: Path, spec_duration: float
) -> tuple[Comparison, Recorded | None]:
    """Compare ``log`` with the baseline at ``path``; also returns what the run records
    (``None`` if the run is too short to cover the baseline's time).
    """
    duration = baseline_duration(cfg, spec_duration)
    run_end = log.info.ticks * log.info.dt
    if run_end < duration - 1e-9:
        why = (
            f"the run covers {run_end:g} s, the baseline the first {duration:g} s "
            "(a shortened run: vkc run --duration, pytest --vkc-duration)"
        )
        return Comparison("not_compared", path, notes=[why]), None
    got = record(log, cfg, duration)
    want = read_baseline(path)
    if want is None:
        return Comparison(
            "missing",
            path,
            differences=["no baseline file; record it with pytest --vkc-update-baselines"],
        ), got
    if abs(want.duration - duration) > 1e-9:
        diffs = [
            f"the baseline covers {want.duration:g} s, the spec asks for {duration:g} s "
            "(baseline.duration)"
        ]
        return Comparison("drift", path, differences=diffs), got
    diffs = diff_metrics(got, want, cfg) + diff_trajectories(got, want, cfg.trajectory_tol)
    notes = []
    if want.spec_hash and got.spec_hash and want.spec_hash != got.spec_hash:
        notes.append("the spec changed since the baseline was recorded (its hash differs)")
    status: Status = "drift" if diffs else "match"
    return Comparison(status, path, diffs, notes, compared=len(want.metrics)), got


def write_baseline(path: Path, got: Recorded) -> None:
    """Write ``got`` to ``path`` (parent folders created)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(got.to_json(), indent=1, sort_keys=True) + "\n")
