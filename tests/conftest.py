"""Test-wide settings.

Hypothesis explores new examples on every local run. Under CI (``CI`` set) it is
derandomised, so that a red CI means the change broke something rather than that a new random
example was drawn; a failure found locally is reproduced with the seed hypothesis prints.
"""

from __future__ import annotations

import os

import matplotlib
from hypothesis import settings

matplotlib.use("Agg")

#: The pytest plugin's tests drive pytest on spec folders they write.
pytest_plugins = ["pytester"]
#: Spec files under tests/data are inputs of tests (the bad-spec corpus), not spec tests.
collect_ignore = ["data"]

settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
