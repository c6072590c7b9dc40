"""Check a run log against a spec's ``expect:`` entries and its baseline (``vkc check``).

The log alone is enough: without a spec, the spec attached to the log (``spec.yaml``, the
resolved spec of the run) gives the expectations. A baseline is compared only when the spec
file is given, since its path is relative to that file.

A live session's log (``vkc serve``) is checked the same way over the session: its time
starts at the first tick, its windows are relative to that start, and a window beyond the
session's end is not evaluated. Its baseline is not applicable: a baseline is the trajectory
of a simulated run, a session is whatever the robot did.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from vkctask.errors import LogError, SpecError
from vkctask.expect.baseline import Comparison, Recorded, compare
from vkctask.expect.evaluate import Outcome, evaluate
from vkctask.expect.phases import UnreachedPhase, unreached_phases
from vkctask.expect.series import LogSeries
from vkctask.log import METADATA_NAME
from vkctask.spec.loader import parse_spec_text
from vkctask.spec.models import Spec

ATTACHED_SPEC = "spec.yaml"


@dataclass
class CheckResult:
    """Expectations and baseline of one log."""

    log_path: Path
    spec_name: str
    outcomes: list[Outcome]
    baseline: Comparison | None = None
    #: What the run gives for its baseline (to write it under --vkc-update-baselines).
    recorded: Recorded | None = None
    notes: list[str] = field(default_factory=list)
    #: Later phases of the spec that the (shortened) run never switched to.
    unreached: list[UnreachedPhase] = field(default_factory=list)

    @property
    def failed(self) -> list[Outcome]:
        """The claims that failed."""
        return [o for o in self.outcomes if o.status == "fail"]

    @property
    def skipped(self) -> list[Outcome]:
        """The claims the log does not cover."""
        return [o for o in self.outcomes if o.status == "skipped"]

    @property
    def partial(self) -> list[Outcome]:
        """The claims evaluated on part of their window."""
        return [o for o in self.outcomes if o.partial]

    @property
    def ok(self) -> bool:
        """No expectation failed and the baseline (if compared) matches."""
        return not self.failed and (self.baseline is None or self.baseline.ok)

    def lines(self) -> list[str]:
        """The report: one line per expectation, the phases not reached, then the baseline's
        lines and any notes.
        """
        out = [o.line() for o in self.outcomes]
        out += [p.line() for p in self.unreached]
        if self.baseline is not None:
            out += self.baseline.lines()
        out += [f"note: {n}" for n in self.notes]
        return out


def spec_from_log(log: LogSeries) -> Spec:
    """The spec attached to a run log (validated without its URDF, which may not be here)."""
    data = log.log.attachments.get(ATTACHED_SPEC)
    if data is None:
        raise LogError(f"{log.log.path}: no attached {ATTACHED_SPEC}; give the SPEC to check")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise LogError(f"{log.log.path}: attached {ATTACHED_SPEC} is not UTF-8: {err}") from None
    return parse_spec_text(text, file=f"{log.log.path}:{ATTACHED_SPEC}", check_urdf=False)


def check_log(log: LogSeries | Path | str, spec: Spec | None = None) -> CheckResult:
    """Evaluate ``spec``'s expectations (default: the log's attached spec) on ``log`` and,
    when ``spec`` came from a file and has a ``baseline:``, compare with it.

    Raises :class:`~vkctask.errors.LogError` for an unreadable log and
    :class:`~vkctask.errors.SpecError` for an invalid attached spec.
    """
    series = log if isinstance(log, LogSeries) else LogSeries.open(str(log))
    notes: list[str] = []
    given = spec is not None
    if spec is None:
        try:
            spec = spec_from_log(series)
        except SpecError as err:
            raise LogError(
                f"{series.log.path}: its attached spec is invalid: "
                + "; ".join(i.format() for i in err.issues)
            ) from None
    meta = series.log.metadata.get(METADATA_NAME, {})
    if given and meta.get("spec_name") not in (None, spec.name):
        notes.append(f"the log comes from spec `{meta.get('spec_name')}`, not `{spec.name}`")
    if series.log.truncated:
        notes.append("the log was truncated (a killed run): checked up to its last tick")
    live = series.info.live
    # A live session is checked over what it covered (windows from its first tick); a run
    # of the spec, against the spec's duration (a shortened run marks what it lacks).
    outcomes = evaluate(spec.expect, series, None if live else spec.simulation.duration)
    comparison, recorded = None, None
    if spec.baseline is not None:
        if live:
            notes.append(
                "baseline not compared: not applicable to a live `vkc serve` session (the "
                "baseline is a simulated run of the spec; the robot's motion is not)"
            )
        elif spec.source is None:
            notes.append("baseline not compared: give the spec file (its path is relative to it)")
        else:
            path = spec.resolve(spec.baseline.file)
            comparison, recorded = compare(series, spec.baseline, path, spec.simulation.duration)
    unreached = unreached_phases(spec, series.info.ticks, series.info.rate_hz)
    return CheckResult(series.log.path, spec.name, outcomes, comparison, recorded, notes, unreached)
