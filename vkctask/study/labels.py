"""Labels of override values and run names made from them.

A run is named from its overrides, ``amplitude=2_method=vkc`` (``_r1`` for its second
repeat), so that its log and metrics file say what it is. Names are file-safe and unique
within a study; a name too long for a file system is shortened with a hash of the whole.
"""

from __future__ import annotations

import hashlib
import json
import re
from typing import Any

_UNSAFE = re.compile(r"[^A-Za-z0-9_.,+=\-]+")
#: Longest run name (characters) before it is shortened with a hash.
MAX_NAME = 120


def value_label(value: Any) -> str:
    """A short text for a value: ``2``, ``0.01``, ``vkc``, ``1,1,1``, ``true``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    if isinstance(value, int | float | str):
        return str(value)
    if isinstance(value, list):
        return ",".join(value_label(v) for v in value)
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def short_hash(text: str, n: int = 8) -> str:
    """The first ``n`` hex digits of the SHA-256 of ``text``."""
    return hashlib.sha256(text.encode()).hexdigest()[:n]


def file_safe(text: str) -> str:
    """``text`` with every run of characters unsafe in file names replaced by ``-``."""
    return _UNSAFE.sub("-", text) or "-"


def run_name(cells: list[tuple[str, str]], repeat: int | None) -> str:
    """``column=label`` joined by ``_`` (``base`` for none), ``_rN`` for repeat N."""
    name = "_".join(f"{file_safe(c)}={file_safe(v)}" for c, v in cells) or "base"
    if repeat is not None:
        name += f"_r{repeat}"
    if len(name) > MAX_NAME:
        name = f"{name[: MAX_NAME - 9]}~{short_hash(name)}"
    return name
