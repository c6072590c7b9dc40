"""``--set dotted.path=value`` overrides applied to spec data before validation.

A path is keys separated by dots with optional list indices
(``controller.stages[0].constraints[1].gain``); the value is parsed as YAML with the same safe
loader as a file. Missing mapping keys are created; a list index must exist (or equal the
list's length, which appends). Problems are issues whose file is ``<--set PATH=VALUE>``.
"""

from __future__ import annotations

import re
from typing import Any

from vkctask.errors import SpecIssue
from vkctask.spec.source import Path, SourceMap, format_path


class Override(str):
    """A ``PATH=VALUE`` override that a command-line option stands for (``--duration 5`` is
    ``simulation.duration=5``): validated like ``--set``, but messages name the option.
    """

    label: str

    def __new__(cls, text: str, label: str) -> Override:
        """An override ``key=value`` and how to name it in messages."""
        obj = super().__new__(cls, text)
        obj.label = label
        return obj


_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_\-]*)|\[(\d+)\]")


def parse_path(text: str) -> Path | None:
    """``a.b[0].c`` → ``("a", "b", 0, "c")``; ``None`` when malformed."""
    parts: list[str | int] = []
    pos = 0
    expect_key = True
    while pos < len(text):
        if text[pos] == "." and not expect_key and parts:
            pos += 1
            expect_key = True
            continue
        m = _TOKEN.match(text, pos)
        if m is None:
            return None
        if m.group(1) is not None:
            if not expect_key:
                return None
            parts.append(m.group(1))
        else:
            if not parts:
                return None
            parts.append(int(m.group(2)))
        expect_key = False
        pos = m.end()
    if expect_key or not parts:
        return None
    return tuple(parts)


def apply_overrides(data: Any, smap: SourceMap, overrides: list[str]) -> list[SpecIssue]:
    """Apply each ``PATH=VALUE`` in order to ``data`` (a dict, changed in place)."""
    issues: list[SpecIssue] = []
    for text in overrides:
        label = text.label if isinstance(text, Override) else f"<--set {text}>"
        if "=" not in text:
            issues.append(SpecIssue(label, "", "expected PATH=VALUE, e.g. controller.rate_hz=100"))
            continue
        raw_path, raw_value = text.split("=", 1)
        path = parse_path(raw_path.strip())
        if path is None:
            issues.append(
                SpecIssue(
                    label,
                    raw_path,
                    "malformed key path; use keys and [index], e.g. controller.stages[0].name",
                )
            )
            continue
        from vkctask.spec.yaml_text import parse_value  # PyYAML only when there is a value

        value, value_issues = parse_value(raw_value, label)
        if value_issues:
            issues.extend(SpecIssue(label, format_path(path), i.message) for i in value_issues)
            continue
        problem = _set(data, path, value)
        if problem:
            issues.append(SpecIssue(label, format_path(path), problem))
            continue
        smap.overrides[path] = label
    return issues


def _set(data: Any, path: Path, value: Any) -> str | None:
    node = data
    for i, part in enumerate(path):
        last = i == len(path) - 1
        where = format_path(path[:i]) or "the spec root"
        if isinstance(part, str):
            if not isinstance(node, dict):
                return f"cannot set key `{part}`: {where} is not a mapping"
            if last:
                node[part] = value
                return None
            if part not in node or node[part] is None:
                node[part] = [] if isinstance(path[i + 1], int) else {}
            node = node[part]
        else:
            if not isinstance(node, list):
                return f"cannot index [{part}]: {where} is not a list"
            index = part
            if index == len(node):
                node.append(value if last else ({} if isinstance(path[i + 1], str) else []))
            elif not 0 <= index < len(node):
                return f"index [{part}] out of range: {where} has {len(node)} entries"
            elif last:
                node[index] = value
            if last:
                return None
            node = node[index]
    return None
