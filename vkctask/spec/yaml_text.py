"""YAML text → plain Python data with positions: the composing side of :mod:`.source`.

PyYAML is imported here only, so that a run whose spec comes from the cache of validated specs
(:mod:`vkctask.spec.cache`) never imports it; :mod:`.source` keeps the source map and gives
:func:`compose` and :func:`parse_value` from here on first use.
"""

from __future__ import annotations

import re
from typing import Any

import yaml

from vkctask.errors import SpecIssue
from vkctask.spec.source import _STD_TAGS, Path, Pos, SourceMap, format_path


def _pos(mark: yaml.Mark) -> Pos:
    return (mark.line + 1, mark.column + 1)


def _tab_issues(text: str, file: str) -> list[SpecIssue]:
    issues = []
    for n, line in enumerate(text.splitlines(), start=1):
        stripped = line.lstrip(" \t")
        lead = line[: len(line) - len(stripped)]
        if "\t" in lead:
            issues.append(
                SpecIssue(
                    file,
                    "",
                    "tab character in indentation; YAML indents with spaces only",
                    n,
                    lead.index("\t") + 1,
                )
            )
    return issues


class SpecLoader(yaml.SafeLoader):
    """PyYAML's safe loader, plus YAML 1.2's floats: ``1e-9`` is a number, not a string
    (YAML 1.1, which PyYAML follows, needs a dot in the mantissa: ``1.0e-9``).
    """


SpecLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _compose_node(text: str) -> yaml.Node | None:
    """Compose one YAML document (safe loader); raises :class:`yaml.YAMLError`."""
    loader = SpecLoader(text)  # the reader already rejects unprintable characters
    try:
        return loader.get_single_node()
    finally:
        loader.dispose()


def _yaml_error(err: yaml.YAMLError, file: str, text: str) -> SpecIssue:
    if isinstance(err, yaml.reader.ReaderError):
        before = text[: err.position]
        line, col = before.count("\n") + 1, len(before) - (before.rfind("\n") + 1) + 1
        msg = f"character #x{err.character:04x} is not allowed in YAML"
        return SpecIssue(file, "", f"YAML syntax error: {msg}", line, col)
    if isinstance(err, yaml.MarkedYAMLError) and err.problem_mark is not None:
        line, col = _pos(err.problem_mark)
        msg = err.problem or str(err)
        if err.context:
            msg = f"{err.context}: {msg}"
        return SpecIssue(file, "", f"YAML syntax error: {msg}", line, col)
    return SpecIssue(file, "", f"YAML syntax error: {err}")


#: Most nodes a spec may expand to (aliases included): stops "billion laughs" documents.
MAX_NODES = 100_000


class _TooBig(Exception):
    pass


class _Walker:
    """Turns a composed node tree into dicts/lists/scalars, recording positions."""

    def __init__(self, file: str, smap: SourceMap) -> None:
        self.file = file
        self.smap = smap
        self.issues: list[SpecIssue] = []
        self._ctor = SpecLoader("")
        self.count = 0

    def _issue(self, node: yaml.Node, path: Path, message: str) -> None:
        line, col = _pos(node.start_mark)
        self.issues.append(SpecIssue(self.file, format_path(path), message, line, col))

    def walk(self, node: yaml.Node, path: Path) -> Any:
        self.count += 1
        if self.count > MAX_NODES:
            raise _TooBig
        self.smap.values[path] = _pos(node.start_mark)
        if node.tag not in _STD_TAGS:
            tag = node.tag.replace("tag:yaml.org,2002:", "!!")
            self._issue(node, path, f"unsupported YAML tag `{tag}` (a spec is plain data)")
            return None
        if isinstance(node, yaml.MappingNode):
            out: dict[str, Any] = {}
            first: dict[str, yaml.Node] = {}
            for knode, vnode in node.value:
                if not isinstance(knode, yaml.ScalarNode) or knode.tag != "tag:yaml.org,2002:str":
                    key_text = knode.value if isinstance(knode, yaml.ScalarNode) else "?"
                    self._issue(knode, path, f"keys must be strings (got `{key_text}`)")
                    continue
                key = str(knode.value)
                if key in first:
                    prev = first[key].start_mark.line + 1
                    self._issue(
                        knode,
                        (*path, key),
                        f"duplicate key `{key}` (first defined at line {prev}; "
                        f"this one at line {knode.start_mark.line + 1})",
                    )
                    continue
                first[key] = knode
                self.smap.keys[(*path, key)] = _pos(knode.start_mark)
                out[key] = self.walk(vnode, (*path, key))
            return out
        if isinstance(node, yaml.SequenceNode):
            return [self.walk(item, (*path, i)) for i, item in enumerate(node.value)]
        try:
            return self._ctor.construct_object(node, deep=True)
        except yaml.YAMLError as err:
            self._issue(node, path, f"invalid value: {err}")
            return None


def compose(text: str, file: str) -> tuple[Any, SourceMap, list[SpecIssue]]:
    """Parse ``text`` (named ``file`` in messages) into data, its source map and YAML issues."""
    smap = SourceMap(file)
    issues = _tab_issues(text, file)
    if issues:
        return None, smap, issues
    try:
        node = _compose_node(text)
    except yaml.YAMLError as err:
        return None, smap, [_yaml_error(err, file, text)]
    if node is None:
        return None, smap, [SpecIssue(file, "", "empty spec: expected a mapping with `version: 1`")]
    walker = _Walker(file, smap)
    try:
        data = walker.walk(node, ())
    except _TooBig:
        msg = f"the document expands to more than {MAX_NODES} values (alias recursion?)"
        return None, smap, [SpecIssue(file, "", msg)]
    if not isinstance(data, dict) and not walker.issues:
        line, col = _pos(node.start_mark)
        kind = "a list" if isinstance(data, list) else f"a scalar ({data!r})"
        walker.issues.append(
            SpecIssue(file, "", f"the spec must be a mapping of keys, not {kind}", line, col)
        )
    return data, smap, walker.issues


def parse_value(text: str, label: str) -> tuple[Any, list[SpecIssue]]:
    """Parse one ``--set`` value as YAML (safe, same rules as a file), issues under ``label``."""
    if "\t" in text and not text.strip().startswith(("'", '"')):
        text = text.replace("\t", " ")
    smap = SourceMap(label)
    try:
        node = _compose_node(text)
    except yaml.YAMLError as err:
        issue = _yaml_error(err, label, text)
        return None, [SpecIssue(label, "", issue.message)]
    if node is None:
        return None, []
    walker = _Walker(label, smap)
    try:
        value = walker.walk(node, ())
    except _TooBig:
        return None, [SpecIssue(label, "", f"the value expands to more than {MAX_NODES} values")]
    return value, [SpecIssue(label, "", i.message) for i in walker.issues]
