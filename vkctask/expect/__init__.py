"""Claims about runs, evaluated on their logs: windowed expectations and recorded baselines.

* :mod:`vkctask.expect.series`: the named series of a run log (:class:`LogSeries`);
* :mod:`vkctask.expect.evaluate`: ``expect:`` entries → :class:`Outcome` (value, bound, window,
  when the worst sample happened);
* :mod:`vkctask.expect.baseline`: record a run's metrics (and joint trajectories) and compare a
  later run with them, per-metric tolerances;
* :mod:`vkctask.expect.phases`: the later phases a shortened run did not reach;
* :mod:`vkctask.expect.check`: both on one log (``vkc check``, ``vkc run``, the pytest plugin).

The names an expectation may use, and their checks at spec load, are in
:mod:`vkctask.spec.series` (the spec sits below everything else).
"""

from typing import TYPE_CHECKING, Any

from vkctask.expect.evaluate import Outcome, Window, evaluate
from vkctask.expect.phases import UnreachedPhase, unreached_phases
from vkctask.expect.series import LogSeries, RunInfo, Series

if TYPE_CHECKING:
    from vkctask.expect.baseline import BaselineError, Comparison, Recorded
    from vkctask.expect.check import CheckResult, check_log, spec_from_log

#: Names of the modules that read logs (baselines, ``vkc check``), imported at first use: a
#: run evaluates its claims without them (PEP 562).
_LAZY = {
    "BaselineError": "vkctask.expect.baseline",
    "Comparison": "vkctask.expect.baseline",
    "Recorded": "vkctask.expect.baseline",
    "CheckResult": "vkctask.expect.check",
    "check_log": "vkctask.expect.check",
    "spec_from_log": "vkctask.expect.check",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(module), name)


__all__ = [
    "BaselineError",
    "CheckResult",
    "Comparison",
    "LogSeries",
    "Outcome",
    "Recorded",
    "RunInfo",
    "Series",
    "UnreachedPhase",
    "Window",
    "check_log",
    "evaluate",
    "spec_from_log",
    "unreached_phases",
]
