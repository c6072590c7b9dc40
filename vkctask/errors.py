"""Typed errors raised by library code. Only the CLI turns them into messages and exit codes."""

from __future__ import annotations

from dataclasses import dataclass


class VkcError(Exception):
    """Base class of every error vkctask raises on purpose."""


@dataclass(frozen=True)
class SpecIssue:
    """One problem in a spec, located as precisely as we can.

    ``path`` is the dotted key path (``controller.stages[0].constraints[1].gain``); ``line`` and
    ``column`` are 1-based positions in ``file`` (``None`` when the key does not exist there).
    """

    file: str
    path: str
    message: str
    line: int | None = None
    column: int | None = None

    def format(self) -> str:
        """``file:line:column: path: message``, as the CLI prints it."""
        loc = self.file
        if self.line is not None:
            loc += f":{self.line}"
            if self.column is not None:
                loc += f":{self.column}"
        where = f" {self.path}:" if self.path else ""
        return f"{loc}:{where} {self.message}"


class SpecError(VkcError):
    """A spec is invalid. Carries every issue found, not only the first."""

    def __init__(self, issues: list[SpecIssue]):
        self.issues = list(issues)
        super().__init__("\n".join(i.format() for i in self.issues))


class ModelError(VkcError):
    """A robot model cannot be built or queried (bad URDF, unknown frame or joint, ...)."""


class CompileError(VkcError):
    """A controller stage cannot be compiled (for example, a term that breaks DPP)."""


class EngineError(VkcError):
    """A simulation engine cannot be built or run (its extra is not installed, the URDF lacks
    what physics needs, rates that do not divide, ...).
    """


class ScenarioError(VkcError):
    """A wrench scenario is invalid (bad CSV file, NaN or inf values, ...)."""


class SolverError(VkcError):
    """A solver failed and the caller asked to stop on failure (``--strict``)."""


class LogError(VkcError):
    """A log file cannot be read or lacks what was asked of it."""


class StudyError(VkcError):
    """A study cannot be run (an executor that cannot start, a scheduler that cannot be reached)."""
