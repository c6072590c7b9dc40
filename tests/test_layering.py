"""Data flows one way: no module imports (at top level or inside a function) from a layer above
its own, so there is no import cycle (``docs/architecture.md``).

Each layer may import any layer listed before it. Break the rule (e.g. let the compiler import
the controller, as it once did) and this test names the import.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "vkctask"

#: Lowest first. A module's layer is the longest prefix of its dotted name listed here.
LAYERS: list[tuple[str, ...]] = [
    (
        "vkctask.types",
        "vkctask.errors",
        "vkctask.conventions",
        "vkctask.urdf",
        "vkctask.wrench_csv",
        "vkctask.metrics",
        "vkctask.cache",
        "vkctask.native",
        "vkctask.log_child",  # the standard library only: vkc starts the log writer with it
    ),
    ("vkctask.schema", "vkctask.layout"),
    ("vkctask.model",),
    ("vkctask.log",),
    ("vkctask.constraints",),
    ("vkctask.spec",),
    ("vkctask.expect",),
    ("vkctask.compiler",),
    ("vkctask.posture",),
    ("vkctask.controller",),
    ("vkctask.sim",),
    ("vkctask.ros2",),
    ("vkctask.study",),
    ("vkctask.plot",),
    ("vkctask.cli", "vkctask.__main__", "vkctask.pytest_plugin", "vkctask"),
]


def _layer(module: str) -> int:
    best, rank = -1, -1
    for i, names in enumerate(LAYERS):
        for name in names:
            if (module == name or module.startswith(name + ".")) and len(name) > best:
                best, rank = len(name), i
    assert rank >= 0, f"module {module} has no layer; add it to LAYERS"
    return rank


def _modules() -> list[tuple[str, Path]]:
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts.pop()
        out.append((".".join(parts), path))
    return out


def _imports(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
        elif isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
    return [(line, m) for line, m in found if m == "vkctask" or m.startswith("vkctask.")]


@pytest.mark.parametrize(("module", "path"), _modules(), ids=lambda v: str(v))
def test_module_imports_only_from_layers_below(module: str, path: Path) -> None:
    own = _layer(module)
    bad = [
        f"{path.name}:{line} imports {target}"
        for line, target in _imports(path)
        if target != "vkctask" and _layer(target) > own
    ]
    assert not bad, f"{module} (layer {own}) imports from a higher layer: {bad}"


def test_the_rule_catches_an_upward_import(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from vkctask.controller import Controller\n")
    [(_, target)] = _imports(bad)
    assert _layer(target) > _layer("vkctask.compiler.build")
