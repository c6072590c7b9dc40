"""Shared pieces of the spec models: the strict base model and fixed-length vectors."""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    WithJsonSchema,
)
from pydantic_core import PydanticCustomError


class _Model(BaseModel):
    """Base of every spec model: unknown keys rejected, no coercion, no NaN, and frozen.

    A loaded spec never changes: assigning a field raises ``ValidationError``
    (``frozen_instance``). Values derived from other sections (constraint names, the master
    arm, the VKC parent, the log path) are filled in while the spec is validated, by field
    validators that return new models (:mod:`vkctask.spec.models.root`).

    ``defer_build``: pydantic builds a model's validator and serializer at its first use
    (a validation, a dump, its JSON Schema), not when the class is defined. A spec read back
    from the cache of validated specs (:mod:`vkctask.spec.cache`) is never validated, so a
    ``vkc run`` of a cached spec builds none of the ~50 models' validators (~30 ms).
    """

    model_config = ConfigDict(
        extra="forbid",
        strict=True,
        allow_inf_nan=False,
        validate_default=False,
        frozen=True,
        defer_build=True,
    )


def _vector_check(
    n: int, *, nonzero: bool = False, positive: bool = False, nonneg: bool = False
) -> AfterValidator:
    """Validator: exactly ``n`` entries, with an optional sign rule."""

    def check(v: list[float]) -> list[float]:
        if len(v) != n:
            raise PydanticCustomError(
                "vector_length",
                "must have exactly {n} entries (got {got})",
                {"n": n, "got": len(v)},
            )
        if nonzero and all(x == 0 for x in v):
            raise PydanticCustomError("vector_zero", "must not be the zero vector", {})
        if positive and any(x <= 0 for x in v):
            bad = [x for x in v if x <= 0]
            raise PydanticCustomError(
                "vector_positive", "every entry must be > 0 (got {bad})", {"bad": bad}
            )
        if nonneg and any(x < 0 for x in v):
            bad = [x for x in v if x < 0]
            raise PydanticCustomError(
                "vector_nonneg", "every entry must be >= 0 (got {bad})", {"bad": bad}
            )
        return v

    return AfterValidator(check)


def _vector_schema(n: int, *, positive: bool = False, nonneg: bool = False) -> WithJsonSchema:
    """JSON Schema of a vector of ``n`` numbers."""
    item: dict[str, Any] = {"type": "number"}
    if positive:
        item["exclusiveMinimum"] = 0
    elif nonneg:
        item["minimum"] = 0
    return WithJsonSchema({"type": "array", "items": item, "minItems": n, "maxItems": n})


Vec2 = Annotated[list[float], _vector_check(2), _vector_schema(2)]
Vec3 = Annotated[list[float], _vector_check(3), _vector_schema(3)]
Axis3 = Annotated[list[float], _vector_check(3, nonzero=True), _vector_schema(3)]
Vec6 = Annotated[list[float], _vector_check(6), _vector_schema(6)]
Pos6 = Annotated[list[float], _vector_check(6, positive=True), _vector_schema(6, positive=True)]
NonNeg6 = Annotated[list[float], _vector_check(6, nonneg=True), _vector_schema(6, nonneg=True)]
_ZEROS6 = [0.0] * 6


def did_you_mean(word: str, candidates: Iterable[str]) -> str:
    """``"; did you mean `x`?"`` for the closest candidate, or ``""``."""
    match = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return f"; did you mean `{match[0]}`?" if match else ""
