"""The kind interface: what one module declares to add a constraint kind to vkctask.

A kind module holds, for one ``type:`` of ``controller.stages[].constraints``: its spec model
(a pydantic model with ``type: Literal[...]``), the run-time rows (a :class:`Constraint` or
:class:`BoundConstraint` subclass: support declared once, rows filled in place every tick),
its report unit, where it may be placed (:meth:`Kind.check`), the links it names (checked
against the URDF), and its builder from the spec (:meth:`Kind.build`). One line in
:mod:`vkctask.constraints.registry` (or :func:`~vkctask.constraints.registry.register` from
outside the package) makes it part of the spec language, the checks, the compiler, the
reports and the plots. See docs/architecture.md, "How to add a kind".
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from vkctask.constraints.base import BoundConstraint, Constraint, DualArm, Grasp
from vkctask.layout import Block, Layout
from vkctask.types import IntArray

if TYPE_CHECKING:
    from vkctask.schema.constraint import ConstraintBase

#: A location below a constraint entry (e.g. ``("frame",)``) and a message.
Issue = tuple[tuple[str | int, ...], str]


@dataclass(frozen=True)
class Placement:
    """Where a constraint entry sits, as the spec checks see it (no URDF, no model)."""

    layout: Layout
    stage: int
    arm_names: tuple[str, ...]
    obstacle_names: tuple[str, ...]
    master: str | None = None

    def solves(self, block: Block) -> bool:
        """Whether this stage solves ``block``."""
        return self.layout.solves(self.stage, block)

    def solves_an_arm(self) -> bool:
        """Whether this stage solves the joints of at least one arm."""
        return self.layout.solves_an_arm(self.stage)

    def decided(self, block: Block) -> bool:
        """Whether an earlier stage solved ``block`` (it is data here)."""
        return block in self.layout.decided_before(self.stage)

    @property
    def label(self) -> str:
        """This stage's variables, e.g. ``(q̇s, χ̇)``."""
        return self.layout.stages[self.stage].label


@dataclass(frozen=True)
class BuildEnv:
    """What a kind's builder may read: the spec, the robot, the grasp at the start, and the
    stage it is built for.
    """

    spec: Any  # vkctask.spec.models.Spec (typed loosely: the spec layer sits above kinds)
    robot: DualArm
    layout: Layout
    stage: int
    columns: IntArray  # the stage's own columns of u
    urdf_root: str  # the URDF's root link (below a planar base)
    grasp: Grasp


class Kind(ABC):
    """One constraint kind (see the module docstring)."""

    #: The spec's ``type:`` tag.
    name: ClassVar[str]
    #: The pydantic model of one entry (``type: Literal[name]``).
    spec: ClassVar[type[ConstraintBase]]
    #: Unit of the reported task value (for dashboards).
    unit: ClassVar[str]
    #: At most this many entries of the kind per stage (``None``: no limit).
    max_per_stage: ClassVar[int | None] = None
    #: Exactly this many entries per spec, and the message if not (``None``: any number).
    per_spec: ClassVar[tuple[int, str] | None] = None
    #: :meth:`moving_links`: the stage must move at least one of them (not each).
    any_moving: ClassVar[bool] = False

    def check(self, entry: Any, where: Placement) -> Iterable[Issue]:
        """Spec-level rules of one entry at its place (default: none)."""
        return ()

    def links(self, entry: Any) -> Iterable[tuple[str, str]]:
        """``(field, link)`` for every URDF link the entry names (checked to exist); ``field``
        is the key below the entry, dotted for nested keys (``"a.link"``).
        """
        return ()

    def moving_links(self, entry: Any) -> Iterable[tuple[str, str]]:
        """``(field, link)`` whose motion the rows act through: the stage must solve the
        block that moves each (an arm link in an arms stage, a base link in a base stage).
        """
        return ()

    @abstractmethod
    def build(self, entry: Any, env: BuildEnv) -> list[Constraint | BoundConstraint]:
        """The run-time rows (or bounds) of one entry."""
