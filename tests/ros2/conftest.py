"""DDS tests start the real thing: CycloneDDS in separate processes on loopback only.

``CYCLONEDDS_URI`` is the shipped loopback configuration (interface 127.0.0.1, multicast
off, peer 127.0.0.1) in this process and every child; each test has a domain id of its own.
Without CycloneDDS the DDS tests skip, except under CI, where they must run.
"""

from __future__ import annotations

import importlib.util
import itertools
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "vkctask" / "ros2" / "cyclonedds-loopback.xml"
HAVE_DDS = importlib.util.find_spec("cyclonedds") is not None
_domains = itertools.count()


def require_dds() -> None:
    if not HAVE_DDS:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail("CycloneDDS (the ros2 extra) must be installed under CI")
        pytest.skip("CycloneDDS (vkctask[ros2]) is not installed")


@pytest.fixture
def dds_env(monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """Loopback-only DDS for this process and its children."""
    require_dds()
    monkeypatch.setenv("CYCLONEDDS_URI", CONFIG.as_uri())
    env = dict(os.environ)
    env["CYCLONEDDS_URI"] = CONFIG.as_uri()
    env.setdefault("MPLBACKEND", "Agg")
    return env


@pytest.fixture
def domain() -> int:
    """A domain id of this test's own: spread by process id so that concurrent test runs on
    one machine do not meet, distinct within the run."""
    return 100 + (os.getpid() * 7 + next(_domains)) % 120


class Procs:
    """Child processes of a test, killed (by their own pid) if still running at the end."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen[str]] = []

    def vkc(self, *args: str, env: dict[str, str], cwd: Path) -> subprocess.Popen[str]:
        p = subprocess.Popen(
            [sys.executable, "-m", "vkctask", *args],
            env=env,
            cwd=cwd,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.procs.append(p)
        return p


@pytest.fixture
def procs() -> Iterator[Procs]:
    p = Procs()
    yield p
    for proc in p.procs:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
