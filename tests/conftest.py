"""Test-wide settings.

Hypothesis explores new examples on every local run. Under CI (``CI`` set) it is
derandomised, so that a red CI means the change broke something rather than that a new random
example was drawn; a failure found locally is reproduced with the seed hypothesis prints.
Every property test must hold for every example, so both profiles draw from the same space.

Neither profile has a deadline: how long an example takes is a benchmark's business
(benchmarks/), never a unit test's, and on a shared machine hypothesis' default 200 ms per
example fails correct code (a ros2 test that rebuilt its robot in every example did).
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

import matplotlib
from hypothesis import settings

matplotlib.use("Agg")

#: The pytest plugin's tests drive pytest on spec folders they write.
pytest_plugins = ["pytester"]
#: Spec files under tests/data are inputs of tests (the bad-spec corpus), not spec tests.
collect_ignore = ["data"]

#: Each test process verifies stage templates afresh (``vkctask/compiler/verified.py``): its own
#: verification cache, never the user's, removed at exit; subprocesses inherit it.
if "VKCTASK_CACHE_DIR" not in os.environ:
    _cache = tempfile.mkdtemp(prefix="vkctask-test-cache-")
    os.environ["VKCTASK_CACHE_DIR"] = _cache
    atexit.register(shutil.rmtree, _cache, True)

#: CI exercises the compiled kernels: one that cannot be built fails the run instead of
#: quietly taking the numpy path (``vkctask/native``).
if os.environ.get("CI") and "VKCTASK_NATIVE" not in os.environ:
    os.environ["VKCTASK_NATIVE"] = "require"

settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
settings.register_profile("dev", deadline=None, print_blob=True)
settings.load_profile("ci" if os.environ.get("CI") else "dev")
