"""The one registry of constraint kinds: ``type:`` tag → :class:`~vkctask.constraints.kind.Kind`.

The spec language (the discriminated union of ``controller.stages[].constraints``), the spec
checks, the compiler and the reports loop over it; nothing else lists kinds. A kind from
outside the package is added with :func:`register` before the spec is loaded.
"""

from __future__ import annotations

from collections.abc import Callable

from vkctask.constraints.admittance import AdmittanceKind
from vkctask.constraints.closed_loop import ClosedLoopKind
from vkctask.constraints.coordination import CoordinationKind
from vkctask.constraints.height import HeightKind
from vkctask.constraints.joint_limits import JointLimitsKind
from vkctask.constraints.kind import Kind
from vkctask.constraints.link_distance import LinkDistanceKind
from vkctask.constraints.obstacle import ObstacleKind
from vkctask.constraints.velocity_limits import VelocityLimitsKind

_KINDS: dict[str, Kind] = {}
_listeners: list[Callable[[], None]] = []


def _add(kind: Kind) -> None:
    if kind.name in _KINDS:
        raise ValueError(f"constraint kind {kind.name!r} is already registered")
    field = kind.spec.model_fields.get("type")
    tags = getattr(field.annotation, "__args__", ()) if field is not None else ()
    if tuple(tags) != (kind.name,):
        raise ValueError(f"kind {kind.name!r}: its spec model needs `type: Literal[{kind.name!r}]`")
    _KINDS[kind.name] = kind


for _kind in (
    AdmittanceKind(),
    CoordinationKind(),
    ClosedLoopKind(),
    HeightKind(),
    ObstacleKind(),
    JointLimitsKind(),
    VelocityLimitsKind(),
    LinkDistanceKind(),
):
    _add(_kind)


def register(kind: Kind) -> Kind:
    """Add a kind (e.g. from a plugin or a test) and rebuild the spec models so that
    ``type: <kind.name>`` validates. Returns the kind.
    """
    _add(kind)
    _changed()
    return kind


def unregister(name: str) -> None:
    """Remove a kind added with :func:`register` (tests) and rebuild the spec models."""
    del _KINDS[name]
    _changed()


def on_change(callback: Callable[[], None]) -> None:
    """Call ``callback`` after every :func:`register` / :func:`unregister` (the spec models
    rebuild their union of kinds this way; the spec layer sits above the kinds).
    """
    _listeners.append(callback)


def _changed() -> None:
    for callback in _listeners:
        callback()


def kinds() -> list[Kind]:
    """Every registered kind, in registration order."""
    return list(_KINDS.values())


def kind(name: str) -> Kind:
    """The kind registered as ``name`` (``KeyError`` if none)."""
    return _KINDS[name]
