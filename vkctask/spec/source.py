"""YAML → plain Python data, keeping the line and column of every key and value.

PyYAML's ``safe_load`` loses positions and silently keeps the last of two duplicate keys, so a
spec is *composed* into nodes (safe loader, no object construction beyond the standard scalar
tags) and walked by hand. The walk records, for every key path, where the key and its value
start, and collects every YAML-level problem (syntax, duplicate keys, tabs, empty document,
non-mapping root, unsupported tags) as :class:`~vkctask.errors.SpecIssue`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from vkctask.errors import SpecIssue

#: A key path into the spec data: mapping keys and list indices.
Path = tuple[str | int, ...]
Pos = tuple[int, int]

_STD_TAGS = frozenset(
    "tag:yaml.org,2002:" + t
    for t in ("str", "int", "float", "bool", "null", "map", "seq", "timestamp", "binary")
)


def format_path(path: Path) -> str:
    """``("controller", "stages", 0, "gain")`` → ``controller.stages[0].gain``."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else part
    return out


@dataclass
class SourceMap:
    """Where each part of the spec data came from.

    ``values`` maps a path to the start of its value node, ``keys`` to the start of the key that
    introduced it. ``overrides`` maps a path set by ``--set`` to the pseudo-file label of that
    override (``<--set controller.rate_hz=-1>``); everything at or below it is located there.
    """

    file: str
    values: dict[Path, Pos] = field(default_factory=dict)
    keys: dict[Path, Pos] = field(default_factory=dict)
    overrides: dict[Path, str] = field(default_factory=dict)

    def issue(self, path: Path, message: str, *, at_key: bool = False) -> SpecIssue:
        """An issue at ``path``; a path absent from the file is located at its nearest parent."""
        for n in range(len(path), -1, -1):
            label = self.overrides.get(path[:n])
            if label is not None:
                return SpecIssue(label, format_path(path), message)
        pos = self.keys.get(path) if at_key else None
        probe = path
        while pos is None:
            pos = self.values.get(probe)
            if pos is None:
                if not probe:
                    break
                probe = probe[:-1]
        if pos is None:
            return SpecIssue(self.file, format_path(path), message)
        return SpecIssue(self.file, format_path(path), message, pos[0], pos[1])


if TYPE_CHECKING:
    from vkctask.spec.yaml_text import compose as compose
    from vkctask.spec.yaml_text import parse_value as parse_value


def __getattr__(name: str) -> Any:
    """:func:`compose` and :func:`parse_value`, from :mod:`.yaml_text` (PyYAML loads then)."""
    if name in ("compose", "parse_value"):
        from vkctask.spec import yaml_text

        return getattr(yaml_text, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
