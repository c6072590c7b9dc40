"""Stage layouts as data: which variable blocks each QP stage solves, in priority order.

A controller method is a named preset of a layout (``vkc``, ``master_slave``, ``naive``), not
a branch in the code: the spec checks, the compiler and the reports all derive a stage's
variables, the variables decided before it, and the stage's required kinds from here.

Variable blocks: ``base`` (the common chain q̇s, planar base included), ``vkc`` (the virtual
chain χ̇) and ``arms`` (q̇1 and q̇2, the two branches), or one arm alone: ``master`` (the arm
``controller.master`` names, q̇1 of Sec. III-C) and ``slave`` (the other arm, q̇2).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

Block = Literal["base", "vkc", "arms", "master", "slave"]

#: How each block is written in messages and docs.
BLOCK_SYMBOLS: dict[str, tuple[str, ...]] = {
    "base": ("q̇s",),
    "vkc": ("χ̇",),
    "arms": ("q̇1", "q̇2"),
    "master": ("q̇1 (master)",),
    "slave": ("q̇2 (slave)",),
}

#: The blocks that hold arm joints.
ARM_BLOCKS: tuple[Block, ...] = ("arms", "master", "slave")


@dataclass(frozen=True)
class StageLayout:
    """One stage: the blocks it solves and the kinds it must hold (kind, message if missing)."""

    variables: tuple[Block, ...]
    requires: tuple[tuple[str, str], ...] = ()

    @property
    def label(self) -> str:
        """The stage's variables as the paper writes them, e.g. ``(q̇s, χ̇)``."""
        return "(" + ", ".join(s for b in self.variables for s in BLOCK_SYMBOLS[b]) + ")"


@dataclass(frozen=True)
class Layout:
    """A method: its stages in priority order and how the admittance task reaches F_v.

    ``admittance`` is ``vkc`` (Eq. (7): through the VKC), ``master`` (Eq. (6): through the
    master arm) or ``arms`` (Eq. (5): through both arms).
    """

    name: str
    stages: tuple[StageLayout, ...]
    admittance: Literal["vkc", "master", "arms"]
    description: str = ""

    @property
    def uses_vkc(self) -> bool:
        """Whether some stage solves χ̇ (the spec then needs a ``vkc`` section)."""
        return any("vkc" in s.variables for s in self.stages)

    def solves(self, stage: int, block: Block) -> bool:
        """Whether stage ``stage`` solves ``block``."""
        return block in self.stages[stage].variables

    def solves_an_arm(self, stage: int) -> bool:
        """Whether stage ``stage`` solves the joints of at least one arm."""
        return any(b in ARM_BLOCKS for b in self.stages[stage].variables)

    def arm_roles(self, stage: int) -> tuple[str, ...]:
        """The arms stage ``stage`` solves, by role: ``("master", "slave")`` for ``arms``."""
        out: list[str] = []
        for b in self.stages[stage].variables:
            out += ["master", "slave"] if b == "arms" else [b] if b in ARM_BLOCKS else []
        return tuple(out)

    @property
    def splits_arms(self) -> bool:
        """Whether the arms are solved apart (a ``master`` or ``slave`` block)."""
        return any(b in ("master", "slave") for s in self.stages for b in s.variables)

    def decided_before(self, stage: int) -> tuple[Block, ...]:
        """The blocks solved by earlier stages and not again by ``stage`` (data for it)."""
        out: list[Block] = []
        for s in self.stages[:stage]:
            for b in s.variables:
                if b not in out and b not in self.stages[stage].variables:
                    out.append(b)
        return tuple(out)

    def refined(self, stage: int) -> tuple[Block, ...]:
        """The blocks ``stage`` solves again after an earlier stage (under freeze rows)."""
        before = {b for s in self.stages[:stage] for b in s.variables}
        return tuple(b for b in self.stages[stage].variables if b in before)

    def stage_of(self, block: Block) -> int | None:
        """The stage that solves ``block`` (``None``: no stage does)."""
        for i, s in enumerate(self.stages):
            if block in s.variables:
                return i
        return None

    def counts(self) -> str:
        """``exactly 2 stages ((q̇s, χ̇), (q̇1, q̇2))``-style text for messages."""
        n = len(self.stages)
        labels = ", ".join(s.label for s in self.stages)
        return f"exactly {n} stage{'s' if n > 1 else ''} ({labels})"


PRESETS: dict[str, Layout] = {
    "vkc": Layout(
        "vkc",
        (
            StageLayout(("base", "vkc")),
            StageLayout(
                ("arms",), (("coordination", "stage 2 of method vkc needs `coordination` (8)"),)
            ),
        ),
        admittance="vkc",
        description="Algorithm 1: stage 1 over (q̇s, χ̇), stage 2 over (q̇1, q̇2) (Tables I–II)",
    ),
    "master_slave": Layout(
        "master_slave",
        (
            StageLayout(
                ("base", "arms"),
                (
                    (
                        "closed_loop",
                        "method master_slave needs `closed_loop` (2)–(3) to move the slave arm",
                    ),
                ),
            ),
        ),
        admittance="master",
        description="Eq. (6): one stage over (q̇s, q̇1, q̇2) (Table III)",
    ),
    "vkc_refine": Layout(
        "vkc_refine",
        (
            StageLayout(("base", "vkc")),
            StageLayout(
                ("arms",),
                (("coordination", "stage 2 of method vkc_refine needs `coordination` (8)"),),
            ),
            StageLayout(("arms",)),
        ),
        admittance="vkc",
        description=(
            "Algorithm 1 and a third stage over (q̇1, q̇2) for secondary tasks, under freeze rows "
            "that keep stage 2's task values"
        ),
    ),
    "master_slave_strict": Layout(
        "master_slave_strict",
        (
            StageLayout(("base", "master")),
            StageLayout(
                ("slave",),
                (
                    (
                        "closed_loop",
                        "stage 2 of method master_slave_strict needs `closed_loop` (2)–(3) to "
                        "move the slave arm",
                    ),
                ),
            ),
        ),
        admittance="master",
        description=(
            "Sec. III-C read strictly: stage 1 over (q̇s, q̇1) with the master chain (6), "
            "stage 2 over the slave's q̇2 alone with the closed loop (2)–(3), q̇s and q̇1 fixed"
        ),
    ),
    "naive": Layout(
        "naive",
        (StageLayout(("base", "arms")),),
        admittance="arms",
        description="Eq. (5): one stage over (q̇s, q̇1, q̇2)",
    ),
}


#: The preset names, as the spec language spells them (kept equal to ``PRESETS``).
MethodName = Literal["vkc", "master_slave", "master_slave_strict", "vkc_refine", "naive"]
assert set(get_args(MethodName)) == set(PRESETS), "MethodName must list every preset"


def layout(method: str) -> Layout:
    """The layout of a method (a preset name); raises ``KeyError`` for an unknown one."""
    return PRESETS[method]
