"""pytest plugin: every spec file with an ``expect:`` or ``baseline:`` block is a test.

Registered through the ``pytest11`` entry point, so ``pytest my_specs/`` collects each such
``*.yaml``/``*.yml`` file as one test item named after the spec (``-k pr2_fig5`` selects it).
The item runs the spec's simulation to a log, evaluates every expectation on it and compares
the baseline; a failure lists each claim (metric, window, measured value, bound, when the worst
sample happened) and each baseline difference. JUnit XML gets one testcase per spec, with the
claims as properties; parallel runs (pytest-xdist) work, each worker writing its own logs.

Options (see ``docs/testing.md``):

``--vkc-duration S``
    simulate at most S seconds per spec (``full``: the spec's duration). The ini option
    ``vkc_duration`` sets the default. Claims whose window lies beyond are reported as not
    evaluated, never as passed; later phases the run ends before as ``NOT REACHED``.
``--vkc-update-baselines``
    rewrite the baselines that drifted or are missing, and print what changed. Failing
    expectations still fail.
``--vkc-log-dir DIR``
    keep the run logs in DIR (default: pytest's temporary directory).

Specs simulating at least ``vkc_slow_duration`` seconds (ini, default 10) get the ``slow``
marker (``-m "not slow"`` skips them); every spec item has the ``vkc`` marker.
"""

from __future__ import annotations

import math
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from vkctask.spec.models import Spec

_SPEC_HINT = re.compile(rb"^version:", re.MULTILINE)
_CLAIM_HINT = re.compile(rb"^(expect|baseline):", re.MULTILINE)
_UPDATES = "vkc_baseline_update"
_SKIPPED = "vkc_not_evaluated"


def pytest_addoption(parser: pytest.Parser) -> None:
    """The plugin's command-line options and ini keys."""
    group = parser.getgroup("vkctask", "vkctask spec files")
    group.addoption(
        "--vkc-duration",
        metavar="S",
        default=None,
        help="Simulate at most S seconds of each spec ('full': the spec's own duration).",
    )
    group.addoption(
        "--vkc-update-baselines",
        action="store_true",
        default=False,
        help="Rewrite spec baselines that drifted or are missing, and print what changed.",
    )
    group.addoption(
        "--vkc-log-dir",
        metavar="DIR",
        default=None,
        help="Keep the spec runs' MCAP logs in DIR (default: pytest's temporary directory).",
    )
    parser.addini("vkc_duration", "Default of --vkc-duration (seconds, or 'full').", default="")
    parser.addini(
        "vkc_slow_duration",
        "Specs simulating at least this many seconds get the `slow` marker.",
        default="10",
    )


def _duration_option(config: pytest.Config) -> float | None:
    raw = config.getoption("--vkc-duration")
    where = "--vkc-duration"
    if raw is None:
        raw, where = str(config.getini("vkc_duration")), "ini option vkc_duration"
    raw = str(raw).strip()
    if raw in ("", "full"):
        return None
    try:
        value = float(raw)
    except ValueError:
        raise pytest.UsageError(f"{where}: expected seconds or 'full' (got {raw!r})") from None
    if not (value > 0 and math.isfinite(value)):
        raise pytest.UsageError(f"{where}: must be > 0 seconds (got {raw})")
    return value


def pytest_configure(config: pytest.Config) -> None:
    """Register the plugin's markers."""
    config.addinivalue_line("markers", "vkc: a vkctask spec file run by the vkctask plugin")
    config.addinivalue_line(
        "markers", "slow: a long test (vkctask: a spec simulating >= vkc_slow_duration s)"
    )
    config.stash[_DURATION] = _duration_option(config)
    try:
        config.stash[_SLOW] = float(str(config.getini("vkc_slow_duration")))
    except ValueError:
        raise pytest.UsageError("ini option vkc_slow_duration: expected seconds") from None
    gatherer = _Gatherer()
    config.stash[_REPORTS] = gatherer
    config.pluginmanager.register(gatherer, "vkctask-gatherer")


_DURATION = pytest.StashKey[float | None]()
_SLOW = pytest.StashKey[float]()
_REPORTS = pytest.StashKey["_Gatherer"]()


def _is_spec_file(path: Path) -> bool:
    if path.suffix not in (".yaml", ".yml"):
        return False
    try:
        head = path.read_bytes()
    except OSError:
        return False
    if not (_SPEC_HINT.search(head) and _CLAIM_HINT.search(head)):
        return False
    import yaml

    try:
        data = yaml.safe_load(head)
    except yaml.YAMLError:
        return True  # looks like a spec: collect it, so that its error is reported
    if not isinstance(data, dict):
        return True
    return bool(data.get("expect")) or data.get("baseline") is not None


def pytest_collect_file(file_path: Path, parent: pytest.Collector) -> pytest.Collector | None:
    """A spec file with claims or a baseline becomes a test."""
    if _is_spec_file(file_path):
        return SpecFile.from_parent(parent, path=file_path)
    return None


class SpecFile(pytest.File):
    """A spec file: validated at collection, one :class:`SpecItem`."""

    def collect(self) -> Iterator[SpecItem]:
        """The one item of the spec file."""
        from vkctask.spec import load_spec

        spec = load_spec(self.path)
        yield SpecItem.from_parent(self, name=spec.name, spec=spec)

    def repr_failure(  # type: ignore[override]
        self, excinfo: pytest.ExceptionInfo[BaseException]
    ) -> str | Any:
        """A spec that does not load: its issues, one per line."""
        from vkctask.errors import SpecError, VkcError

        if isinstance(excinfo.value, SpecError):
            return "invalid spec:\n" + "\n".join(i.format() for i in excinfo.value.issues)
        if isinstance(excinfo.value, VkcError):
            return f"error: {excinfo.value}"
        return super().repr_failure(excinfo)


class SpecCheckFailed(Exception):
    """A spec's claims or baseline did not hold (the report is the message)."""


class SpecItem(pytest.Item):
    """Run one spec, evaluate its ``expect:`` entries on the log, compare its baseline."""

    def __init__(self, *, spec: Spec, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.spec = spec
        self.add_marker("vkc")
        if self.duration >= self.config.stash[_SLOW]:
            self.add_marker("slow")

    @property
    def duration(self) -> float:
        """Simulated seconds: the spec's, capped by ``--vkc-duration``."""
        cap = self.config.stash[_DURATION]
        full = self.spec.simulation.duration
        return full if cap is None else min(full, cap)

    def _log_path(self) -> Path:
        name = re.sub(r"[^A-Za-z0-9_.-]", "_", self.spec.name)
        out = self.config.getoption("--vkc-log-dir")
        if out is not None:
            folder = Path(out)
            folder.mkdir(parents=True, exist_ok=True)
            return folder / f"{name}.mcap"
        factory = getattr(self.config, "_tmp_path_factory", None)
        folder = factory.mktemp(name) if factory is not None else Path(tempfile.mkdtemp())
        return Path(folder) / f"{name}.mcap"

    def runtest(self) -> None:
        """Run the spec, then check its claims and baseline on the log."""
        from vkctask.expect.baseline import write_baseline
        from vkctask.expect.check import check_log
        from vkctask.sim.runner import run_spec

        spec = self.spec
        log_path = self._log_path()
        run = run_spec(spec, log_path=log_path, duration=self.duration, expect=False)
        result = check_log(log_path, spec)
        update = self.config.getoption("--vkc-update-baselines")
        lines = [self._header(run.summary.fallbacks)]
        updated: list[str] = []
        b = result.baseline
        if update and b is not None and b.status in ("drift", "missing"):
            assert result.recorded is not None
            write_baseline(b.file, result.recorded)
            rec = result.recorded
            if b.status == "missing":
                traj = " and joint trajectories" if rec.trajectories is not None else ""
                updated = [f"{b.file}: recorded for {spec.name} ({len(rec.metrics)} metrics{traj})"]
            else:
                updated = [
                    f"{b.file}: rewritten for {spec.name}, {len(b.differences)} change(s):",
                    *(f"  {d}" for d in b.differences),
                ]
            self.user_properties.append((_UPDATES, "\n".join(updated)))
        lines += result.lines()
        lines.append(f"log: {log_path} (vkc check / vkc plot it)")
        self.user_properties.append(("vkc_log", str(log_path)))
        for k, o in enumerate(result.outcomes):
            self.user_properties.append((f"expect[{k}]", o.line()))
        if b is not None:
            self.user_properties.append(("baseline", b.status))
        not_compared = b is not None and b.status == "not_compared"
        if result.skipped or result.partial or result.unreached or not_compared:
            parts = [f"{len(result.skipped)} not evaluated"] if result.skipped else []
            parts += [f"{len(result.partial)} partly evaluated"] if result.partial else []
            parts += [f"{len(result.unreached)} phase(s) not reached"] if result.unreached else []
            parts += ["baseline not compared"] if not_compared else []
            what = ", ".join(parts)
            self.user_properties.append((_SKIPPED, what))
        failed_baseline = b is not None and not b.ok and not updated
        if update and b is not None and b.status == "not_compared":
            failed_baseline = True
            lines.append("cannot update the baseline from a run shorter than it")
        if result.failed or failed_baseline:
            why = [f"{len(result.failed)} claim(s) failed"] if result.failed else []
            if failed_baseline and b is not None:
                why.append(f"baseline {b.status.replace('_', ' ')}")
            first = result.failed[0].line() if result.failed else (b.lines()[0] if b else "")
            raise SpecCheckFailed("\n".join([f"{spec.name}: {', '.join(why)}: {first}", *lines]))
        self.add_report_section("call", "vkc", "\n".join(lines))
        evaluated = len(result.outcomes) - len(result.skipped)
        if evaluated == 0 and (b is None or not_compared):
            pytest.skip(f"{spec.name}: no claim can be evaluated on a {self.duration:g} s run")

    def _header(self, fallbacks: int) -> str:
        full = self.spec.simulation.duration
        span = f"{self.duration:g} s" + (f" of {full:g} s" if self.duration < full else "")
        falls = f", {fallbacks} solver fallback(s)" if fallbacks else ""
        return f"{self.spec.name} ({self.path.name}): {span} simulated{falls}"

    def repr_failure(
        self, excinfo: pytest.ExceptionInfo[BaseException], style: Any = None
    ) -> str | Any:
        """Every failed claim and baseline difference, one per line."""
        from vkctask.errors import VkcError

        if isinstance(excinfo.value, SpecCheckFailed):
            return str(excinfo.value)
        if isinstance(excinfo.value, VkcError):
            return f"{self.spec.name}: error: {excinfo.value}"
        return super().repr_failure(excinfo)

    def reportinfo(self) -> tuple[Path, int | None, str]:
        """Where the item comes from, for pytest's report."""
        return self.path, None, f"vkc spec {self.spec.name}"


class _Gatherer:
    """Gathers baseline updates and not-evaluated claims from the reports (on the xdist
    controller too: workers' reports arrive there with their user properties).
    """

    def __init__(self) -> None:
        self.items: list[tuple[str, str, str]] = []

    def pytest_runtest_logreport(self, report: pytest.TestReport) -> None:
        if report.when != "call":
            return
        for key, value in report.user_properties:
            if key in (_UPDATES, _SKIPPED):
                self.items.append((key, report.nodeid, str(value)))


def pytest_report_header(config: pytest.Config) -> str | None:
    """The duration cap in the report header, when set."""
    cap = config.stash.get(_DURATION, None)
    if cap is None:
        return None
    return f"vkctask: spec runs capped at {cap:g} s simulated (--vkc-duration / vkc_duration)"


def pytest_terminal_summary(terminalreporter: Any, config: pytest.Config) -> None:
    """The spec runs' summary at the end of the session."""
    gatherer = config.stash.get(_REPORTS, None)
    reports = gatherer.items if gatherer is not None else []
    updates = [v for k, _, v in reports if k == _UPDATES]
    skipped = [(n, v) for k, n, v in reports if k == _SKIPPED]
    if config.getoption("--vkc-update-baselines"):
        terminalreporter.section("vkctask baselines")
        if not updates:
            terminalreporter.write_line("no baseline changed")
        for text in updates:
            for line in text.splitlines():
                terminalreporter.write_line(line)
    if skipped:
        terminalreporter.section("vkctask: claims beyond the shortened runs (--vkc-duration)")
        for nodeid, what in skipped:
            terminalreporter.write_line(f"{nodeid}: {what}")
