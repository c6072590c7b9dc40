"""Turn pydantic validation errors into located, readable :class:`SpecIssue` lines.

Pydantic's ``loc`` contains union tags (``admittance``, ``function-after[...]``) that are not
keys of the data; they are dropped by walking the ``loc`` against the data. Unknown keys get a
"did you mean" from the valid keys of the model at that place.
"""

from __future__ import annotations

import re
import types
import typing
from typing import Any

from pydantic import BaseModel, ValidationError
from pydantic_core import ErrorDetails

from vkctask.errors import SpecIssue
from vkctask.schema.base import did_you_mean
from vkctask.spec.source import Path, SourceMap


def _num(value: Any) -> str:
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return str(value)


def _show(value: Any) -> str:
    if isinstance(value, float):
        return _num(value)
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    if value is None:
        return "nothing (null)"
    return str(value).lower() if isinstance(value, bool) else str(value)


def _data_path(loc: tuple[int | str, ...], data: Any) -> tuple[Path, list[str | int]]:
    """Split ``loc`` into the path through ``data`` and the union tags skipped on the way."""
    path: list[str | int] = []
    tags: list[str | int] = []
    node = data
    for i, part in enumerate(loc):
        last = i == len(loc) - 1
        if isinstance(node, dict) and isinstance(part, str) and (part in node or last):
            path.append(part)
            node = node.get(part)
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            path.append(part)
            node = node[part]
        else:
            tags.append(part)
    return tuple(path), tags


def _unwrap(ann: Any) -> Any:
    while typing.get_origin(ann) is typing.Annotated:
        ann = typing.get_args(ann)[0]
    return ann


def _members(ann: Any) -> list[Any]:
    if typing.get_origin(ann) is typing.Annotated:
        for meta in typing.get_args(ann)[1:]:
            members = getattr(meta, "members", None)
            if callable(members):  # a union assembled at schema time (the kind registry)
                return list(members())
    ann = _unwrap(ann)
    origin = typing.get_origin(ann)
    if origin is typing.Union or origin is types.UnionType:
        out: list[Any] = []
        for a in typing.get_args(ann):
            out.extend(_members(a))
        return out
    return [ann]


def _tag_of(cls: type[BaseModel]) -> Any:
    field = cls.model_fields.get("type")
    if field is None:
        return None
    args = typing.get_args(field.annotation)
    return args[0] if args else None


def _model_at(root: type[BaseModel], loc: tuple[int | str, ...]) -> type[BaseModel] | None:
    """The model class whose mapping sits at pydantic ``loc`` (tags included), if one does."""
    ann: Any = root
    for part in loc:
        models = [m for m in _members(ann) if isinstance(m, type) and issubclass(m, BaseModel)]
        tagged = [m for m in models if _tag_of(m) == part]
        if tagged:
            ann = tagged[0]
            continue
        for m in models:
            if isinstance(part, str):
                by_alias = {(f.alias or n): f for n, f in m.model_fields.items()}
                if part in by_alias:
                    ann = by_alias[part].annotation
                    break
        else:
            cands = [
                a
                for a in _members(ann)
                if typing.get_origin(a) in (list, dict) and typing.get_args(a)
            ]
            if not cands:
                return None
            ann = typing.get_args(cands[0])[-1]
    models = [m for m in _members(ann) if isinstance(m, type) and issubclass(m, BaseModel)]
    return models[0] if len(models) == 1 else None


def _keys_of(cls: type[BaseModel]) -> list[str]:
    return [f.alias or n for n, f in cls.model_fields.items()]


def _message(err: ErrorDetails, root: type[BaseModel], path: Path) -> str:
    kind = err["type"]
    ctx = err.get("ctx", {}) or {}
    got = err.get("input")
    if kind == "missing":
        return f"missing required key `{path[-1]}`" if path else "missing required key"
    if kind == "extra_forbidden":
        parent = _model_at(root, err["loc"][:-1])
        key = str(err["loc"][-1])
        hint = did_you_mean(key, _keys_of(parent)) if parent else ""
        return f"unknown key `{key}`{hint}"
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        op = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<"}.get(kind, "<=")
        bound = next(iter(ctx.values()))
        return f"must be {op} {_num(bound)} (got {_show(got)})"
    if kind in ("float_type", "float_parsing"):
        return f"must be a number (got {_show(got)})"
    if kind in ("int_type", "int_parsing", "int_from_float"):
        return f"must be an integer (got {_show(got)})"
    if kind == "finite_number":
        return f"must be a finite number (got {_show(got)})"
    if kind in ("string_type", "string_sub_type"):
        return f"must be a string (got {_show(got)})"
    if kind == "string_too_short":
        return "must not be empty"
    if kind in ("list_type", "tuple_type"):
        return f"must be a list (got {_show(got)})"
    if kind in ("dict_type", "model_type", "model_attributes_type", "mapping_type"):
        return f"must be a mapping (got {_show(got)})"
    if kind == "too_short":
        return (
            f"must have at least {ctx.get('min_length')} entries (got {ctx.get('actual_length')})"
        )
    if kind == "too_long":
        return f"must have at most {ctx.get('max_length')} entries (got {ctx.get('actual_length')})"
    if kind == "literal_error":
        expected = re.findall(r"'([^']*)'|(\d+)", str(ctx.get("expected", "")))
        names = [a or b for a, b in expected]
        hint = did_you_mean(str(got), names) if isinstance(got, str) else ""
        if len(names) == 1:
            return f"must be {names[0]} (got {_show(got)})"
        options = ", ".join(f"`{n}`" for n in names)
        return f"must be one of {options} (got {_show(got)}){hint}"
    if kind == "union_tag_invalid":
        names = re.findall(r"'([^']*)'", str(ctx.get("expected_tags", "")))
        hint = did_you_mean(str(ctx.get("tag")), names)
        options = ", ".join(f"`{n}`" for n in names)
        return f"unknown type `{ctx.get('tag')}`; expected one of {options}{hint}"
    if kind == "union_tag_not_found":
        if not isinstance(got, dict):
            return f"must be a mapping with a `type` key (got {_show(got)})"
        return "missing key `type` (it selects the kind)"
    if kind == "bool_type":
        return f"must be true or false (got {_show(got)})"
    return str(err["msg"])


def issues_from_validation(
    exc: ValidationError, data: Any, smap: SourceMap, root: type[BaseModel]
) -> list[SpecIssue]:
    """One :class:`SpecIssue` per pydantic error, located in the YAML source."""
    out: list[SpecIssue] = []
    seen: set[tuple[str, str]] = set()
    for err in exc.errors(include_url=False):
        loc = tuple(err["loc"])
        path, _tags = _data_path(loc, data)
        if err["type"] == "union_tag_invalid":
            path = (*path, "type")
        if err["type"] == "missing":
            path = (*path[:-1], str(loc[-1])) if path and path[-1] == loc[-1] else path
        message = _message(err, root, path)
        issue = smap.issue(path, message, at_key=err["type"] == "extra_forbidden")
        key = (issue.path, issue.message)
        if key not in seen:
            seen.add(key)
            out.append(issue)
    return out
