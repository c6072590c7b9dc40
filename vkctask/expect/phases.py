"""The phases (``phases:``, paper Fig. 4) a run did not reach.

A run shortened below the spec's ``simulation.duration`` (``vkc run --duration``,
``pytest --vkc-duration``), or a log cut short by a killed run, may end before a later phase
starts. That phase never drove the robot: the run, ``vkc check`` and the pytest plugin say so
(``NOT REACHED``) rather than leave it unmentioned.
"""

from __future__ import annotations

from dataclasses import dataclass

from vkctask.spec.models import Spec


@dataclass(frozen=True)
class UnreachedPhase:
    """A phase that starts at or after the last tick of a run."""

    name: str
    #: Its start time in the spec [s].
    start: float
    #: Where the run ended [s] (ticks / rate).
    run_end: float

    def line(self) -> str:
        """One human-readable line."""
        return (
            f"NOT REACHED phase {self.name} (from t = {self.start:g} s): "
            f"the run ends at {self.run_end:g} s"
        )


def unreached_phases(spec: Spec, ticks: int, rate_hz: float) -> list[UnreachedPhase]:
    """The later phases of ``spec`` that a run of ``ticks`` control ticks at ``rate_hz`` never
    switched to: the runner switches at tick ``round(start · rate_hz)``, so a phase is reached
    iff that tick is one of the run's ``0 … ticks − 1``.
    """
    end = ticks / rate_hz
    return [
        UnreachedPhase(name, start, end)
        for name, start, _ in spec.phase_specs()[1:]
        if round(start * rate_hz) >= ticks
    ]
