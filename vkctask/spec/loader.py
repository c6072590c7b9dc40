"""Loading a spec: YAML with positions → ``--set`` overrides → pydantic → cross-checks."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from vkctask.errors import SpecError, SpecIssue
from vkctask.spec.checks import check
from vkctask.spec.messages import issues_from_validation
from vkctask.spec.models import Spec
from vkctask.spec.overrides import apply_overrides


def parse_spec_text(
    text: str,
    *,
    file: str = "<spec>",
    source: str | Path | None = None,
    overrides: Sequence[str] = (),
    check_urdf: bool = True,
) -> Spec:
    """Validate spec ``text``; ``file`` names it in messages, ``source`` anchors relative paths.

    Raises :class:`SpecError` with every issue found: YAML problems first; otherwise override
    problems and pydantic's complete list; and, when the structure is valid, the cross-section
    rules and the URDF cross-checks (skipped when ``check_urdf`` is false).
    """
    from vkctask.spec.yaml_text import compose  # PyYAML: not for a spec read back from cache

    data, smap, issues = compose(text, file)
    if issues:
        raise SpecError(issues)
    issues = apply_overrides(data, smap, list(overrides))
    if issues:
        raise SpecError(issues)
    src = Path(source) if source is not None else None
    try:
        spec = Spec.model_validate(data, context={"source": src})
    except ValidationError as exc:
        raise SpecError(issues_from_validation(exc, data, smap, Spec)) from None
    spec._source = src.resolve() if src is not None else None
    if check_urdf:
        issues = check(spec, smap)
        if issues:
            raise SpecError(issues)
    return spec


def load_spec(path: str | Path, overrides: Sequence[str] = (), *, check_urdf: bool = True) -> Spec:
    """Load and validate the spec file ``path`` with ``--set`` style ``overrides``.

    Raises :class:`SpecError` (never another exception for bad input): a missing or unreadable
    file is an issue too.
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as err:
        reason = err.strerror or type(err).__name__
        raise SpecError([SpecIssue(str(path), "", f"cannot read spec file: {reason}")]) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise SpecError([SpecIssue(str(path), "", f"not UTF-8 text (byte {err.start})")]) from None
    return parse_spec_text(
        text, file=str(path), source=p, overrides=overrides, check_urdf=check_urdf
    )


def json_schema() -> dict[str, Any]:
    """The JSON Schema of a spec (what ``vkc schema`` prints)."""
    schema = Spec.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["$id"] = "https://vkctask/spec.schema.json"
    return schema


def json_schema_text() -> str:
    """:func:`json_schema` as indented JSON with a final newline."""
    return json.dumps(json_schema(), indent=2, ensure_ascii=False) + "\n"
