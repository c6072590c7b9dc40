"""Study fixtures: a small study of the two-arm spec, short enough for CI."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TWOARM = ROOT / "specs" / "twoarm_vkc.yaml"

#: Three runs of 0.25 s: two amplitudes that run, one (a scalar) that is invalid, under a noise
#: wrench whose seed each run derives from its overrides.
SMALL = f"""\
spec: {TWOARM}
set:
  simulation.duration: 0.25
  simulation.wrench: {{type: noise, std: [0.5, 0.5, 0.5, 0, 0, 0.2]}}
axes:
  - path: simulation.wrench.std
    name: std
    values: [[0.5, 0.5, 0.5, 0, 0, 0.2], [2, 2, 2, 0, 0, 0.5], 3]
    labels: [low, high, scalar]
seed: {{paths: [simulation.wrench.seed]}}
metrics: [chi_dot_norm.max, closed_loop.translation_error.max, fallbacks]
"""


@pytest.fixture
def small_study(tmp_path: Path) -> Path:
    """The path of :data:`SMALL` written to a study file."""
    path = tmp_path / "small.yaml"
    path.write_text(SMALL)
    return path
