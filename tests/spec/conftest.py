"""Shared paths for the spec tests."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SPECS = ROOT / "specs"
DATA = ROOT / "tests" / "data"
BAD = DATA / "bad_specs"
GOOD_BASE = DATA / "good_base.yaml"


@pytest.fixture
def good_text() -> str:
    """A small valid spec (twoarm, method vkc) whose relative paths work from tests/data."""
    return GOOD_BASE.read_text(encoding="utf-8")
