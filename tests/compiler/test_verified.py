"""A stage's fast path is verified against its cvxpy problem once per template, then cached.

The first build of a template builds the cvxpy problem (DPP-checked) and verifies the direct
layout against it; a later build of the same template skips cvxpy altogether (a run's start-up
then imports neither cvxpy nor yourdfpy/trimesh) and gives the same commands; the cvxpy
problem is built when a reference solve asks for it. A different template, changed code, or
``VKCTASK_VERIFY=always`` verifies again.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vkctask.compiler import verified
from vkctask.compiler.qp import QPTemplate
from vkctask.controller import Controller
from vkctask.sim.engines import make_engine
from vkctask.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
SPEC = ROOT / "specs" / "pr2_fig5.yaml"


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv(verified.ENV_DIR, str(tmp_path))
    monkeypatch.delenv(verified.ENV_VERIFY, raising=False)
    return tmp_path / "verified"


def _commands(c: Controller, ticks: int) -> list[np.ndarray]:
    spec = load_spec(SPEC)
    engine = make_engine(spec, c)
    state = engine.initial_state()
    out = []
    for k in range(ticks):
        cmd = c.step(state, np.array([0.0, 1.0, 1.0, 0.5, 0.0, 0.0]), k * c.dt, report=False)
        out.append(np.concatenate([cmd.qdot, cmd.chi_dot]))
        state = engine.advance(state, cmd, np.zeros(6))
    return out


def test_verified_once_then_built_without_cvxpy_giving_the_same_commands(cache: Path) -> None:
    spec = load_spec(SPEC)
    first = Controller.from_spec(spec)
    assert all(s.qp.reference is not None for s in first.stages)  # built and verified
    # Each stage's template and its diagnostic variant (every row soft), verified and recorded.
    assert len(list(cache.iterdir())) == 2 * len(first.stages)
    second = Controller.from_spec(spec)
    assert all(s.qp.reference is None for s in second.stages)  # the cached verification
    for a, b in zip(_commands(first, 20), _commands(second, 20), strict=True):
        np.testing.assert_array_equal(a, b)
    qp = second.stages[0].qp
    ref = qp.solve_reference()  # the definition is there when it is asked for
    assert qp.reference is not None and ref.ok


def test_another_template_or_verify_always_verifies_again(
    cache: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    Controller.from_spec(load_spec(SPEC))
    changed = Controller.from_spec(
        load_spec(SPEC, overrides=["controller.stages[1].objectives[0].weight=2.0"])
    )
    assert changed.stages[0].qp.reference is None  # qp1 is the same template
    assert changed.stages[1].qp.reference is not None  # qp2's weights changed
    with verified.verify_always():  # what vkc validate does
        again = Controller.from_spec(load_spec(SPEC))
    assert all(s.qp.reference is not None for s in again.stages)
    assert all(s.qp.reference is None for s in Controller.from_spec(load_spec(SPEC)).stages)
    monkeypatch.setenv(verified.ENV_VERIFY, "always")
    again = Controller.from_spec(load_spec(SPEC))
    assert all(s.qp.reference is not None for s in again.stages)


def test_the_fingerprint_covers_every_part_of_the_template() -> None:
    def template(**change: object) -> QPTemplate:
        t = QPTemplate(str(change.get("name", "s")))
        t.add_block("a", 2, np.array(change.get("weights", [1.0, 1.0])))
        t.add_rows("g", int(change.get("rows", 3)), change.get("sense", "le"), change.get("w"))  # type: ignore[arg-type]
        return t

    base = verified.fingerprint(template())
    assert verified.fingerprint(template()) == base
    for change in (
        {"name": "t"},
        {"weights": [1.0, 1.0 + 1e-15]},
        {"rows": 4},
        {"sense": "eq"},
        {"w": 10.0},
    ):
        assert verified.fingerprint(template(**change)) != base, change


def test_a_run_with_a_verified_cache_imports_no_cvxpy_yourdfpy_or_trimesh(cache: Path) -> None:
    code = (
        "import sys\n"
        "from vkctask.sim import run_spec\n"
        "from vkctask.spec import load_spec\n"
        f"run_spec(load_spec({str(SPEC)!r}), log_path=sys.argv[1], duration=0.02)\n"
        "heavy = ('cvxpy', 'yourdfpy', 'trimesh', 'matplotlib', 'scipy.linalg', 'rich')\n"
        "print(','.join(m for m in heavy if m in sys.modules))\n"
    )
    env = {**os.environ, verified.ENV_DIR: str(cache.parent)}
    log = str(cache.parent / "run.mcap")
    cold = subprocess.run(
        [sys.executable, "-c", code, log], capture_output=True, text=True, env=env, check=True
    )
    assert "cvxpy" in cold.stdout  # the first run verifies
    warm = subprocess.run(
        [sys.executable, "-c", code, log], capture_output=True, text=True, env=env, check=True
    )
    assert warm.stdout.strip() == ""


def test_the_fingerprint_reads_the_versions_of_cvxpy_daqp_numpy_as_installed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The versions come from the ``dist-info`` folder beside each module, without importing
    it and without ``importlib.metadata``'s search; they are what ``importlib.metadata``
    says, and another version gives another fingerprint."""
    from importlib.metadata import version

    for name in ("cvxpy", "daqp", "numpy"):
        assert verified.installed_version(name) == version(name)
    assert verified.installed_version("vkctask_no_such_module") == "none"
    # a package of its own in a folder with its dist-info: the version is the folder's
    (tmp_path / "vkcfake").mkdir()
    (tmp_path / "vkcfake" / "__init__.py").write_text("raise ImportError('never imported')\n")
    (tmp_path / "vkcfake-1.2.3.dist-info").mkdir()
    monkeypatch.syspath_prepend(str(tmp_path))
    assert verified.installed_version("vkcfake") == "1.2.3"
    template = QPTemplate("s")
    template.add_block("a", 2, np.array([1.0, 1.0]))
    before = verified.fingerprint(template)
    monkeypatch.setattr(verified, "installed_version", lambda name: "9.9.9")
    verified._code_digest.cache_clear()
    try:
        assert verified.fingerprint(template) != before
    finally:
        monkeypatch.undo()
        verified._code_digest.cache_clear()
    assert verified.fingerprint(template) == before
