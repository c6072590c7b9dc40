"""Rules that span sections of a spec, and the cross-checks against the URDF.

They run only on a structurally valid :class:`~vkctask.spec.models.Spec` and report every
problem as a located :class:`~vkctask.errors.SpecIssue`. The URDF is read with
:meth:`Spec.urdf_tree` (parsed once per spec and passed on; the spec sits below the model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from vkctask.constraints.kind import Placement
from vkctask.constraints.registry import kind, kinds
from vkctask.errors import ModelError, ScenarioError, SpecIssue
from vkctask.layout import layout
from vkctask.schema.base import did_you_mean
from vkctask.spec import series
from vkctask.spec.models import (
    PLANAR_BASE_JOINTS,
    WORLD_LINK,
    CsvWrench,
    ManipulabilityObjective,
    Spec,
    SumWrench,
    VelocityNormObjective,
)
from vkctask.spec.source import Path, SourceMap, format_path
from vkctask.urdf import UrdfTree
from vkctask.wrench_csv import read_wrench_csv


@dataclass(frozen=True)
class Chains:
    """The controlled joints of a spec, derived from the URDF tree without the robot model.

    ``common`` are the common-chain joints (planar base first, then URDF joints root → torso),
    ``arms`` each arm's joints (torso → tip); locked and mimic joints are left out. ``virtual``
    are the VKC joint names and ``nv`` the number of virtual velocity coordinates.
    """

    common: tuple[str, ...]
    arms: tuple[tuple[str, tuple[str, ...]], tuple[str, tuple[str, ...]]]
    virtual: tuple[str, ...]
    nv: int

    @property
    def dof(self) -> int:
        """Robot DOF: common chain plus both arms (17 for the paper's PR2)."""
        return len(self.common) + sum(len(j) for _, j in self.arms)

    def stage_variables(
        self, method: str, stage: int, master: str | None = None
    ) -> tuple[str, ...]:
        """Joint names whose velocities are the variables of stage ``stage`` (its layout);
        ``master``: the master arm's name (default: the first arm).
        """
        m = 1 if master is not None and master == self.arms[1][0] else 0
        names = {
            "base": self.common,
            "vkc": self.virtual,
            "arms": self.arms[0][1] + self.arms[1][1],
            "master": self.arms[m][1],
            "slave": self.arms[1 - m][1],
        }
        return tuple(n for b in layout(method).stages[stage].variables for n in names[b])


def _controlled(tree: UrdfTree, joints: list[str], locked: set[str]) -> tuple[str, ...]:
    return tuple(
        j
        for j in joints
        if tree.joints[j].movable and j not in locked and tree.joints[j].mimic_joint is None
    )


def chains(spec: Spec, tree: UrdfTree) -> Chains:
    """The :class:`Chains` of a validated spec (raises :class:`ModelError` on a bad tree)."""
    locked = set(spec.robot.locked)
    base = tuple(j for j in PLANAR_BASE_JOINTS if j not in locked) if spec.robot.planar_base else ()
    common = base + _controlled(tree, tree.path_joints(tree.root, spec.robot.torso), locked)
    arm1, arm2 = spec.robot.arms
    arms = (
        (arm1.name, _controlled(tree, tree.path_joints(spec.robot.torso, arm1.tip), locked)),
        (arm2.name, _controlled(tree, tree.path_joints(spec.robot.torso, arm2.tip), locked)),
    )
    virtual = tuple(j.name for j in spec.vkc.joints) if spec.vkc else ()
    return Chains(common, arms, virtual, spec.vkc.nv if spec.vkc else 0)


class _Locator(Protocol):
    def issue(self, path: Path, message: str, *, at_key: bool = False) -> SpecIssue | None: ...


class _PhaseLocator:
    """Locates a phase's controller issues under ``phases[i].controller``; drops the rest
    (the sections a phase shares with the spec are checked once, for the spec itself).
    """

    def __init__(self, smap: SourceMap, index: int) -> None:
        self.smap = smap
        self.index = index

    def issue(self, path: Path, message: str, *, at_key: bool = False) -> SpecIssue | None:
        if not path or path[0] != "controller":
            return None
        return self.smap.issue(("phases", self.index, *path), message, at_key=at_key)


class _Checker:
    def __init__(self, spec: Spec, smap: _Locator) -> None:
        self.spec = spec
        self.smap = smap
        self.issues: list[SpecIssue] = []

    def err(self, path: Path, message: str, *, at_key: bool = False) -> None:
        issue = self.smap.issue(path, message, at_key=at_key)
        if issue is not None:
            self.issues.append(issue)

    # ------------------------------------------------------------------ structure

    def structure(self) -> None:
        spec = self.spec
        ctl = spec.controller
        method = ctl.method
        lay = layout(method)
        if len(ctl.stages) != len(lay.stages):
            self.err(
                ("controller", "stages"),
                f"method {method} needs {lay.counts()} (got {len(ctl.stages)})",
            )
        if lay.uses_vkc and spec.vkc is None:
            self.err(
                ("controller", "method"),
                f"method {method} needs a `vkc` section (the VKC joints)",
            )
        arm_names = [a.name for a in spec.robot.arms]
        if ctl.master is not None:
            if lay.admittance != "master":
                self.err(
                    ("controller", "master"),
                    "only used by methods master_slave and master_slave_strict",
                )
            elif ctl.master not in arm_names:
                self.err(
                    ("controller", "master"),
                    f"unknown arm `{ctl.master}`; arms are {_names(arm_names)}"
                    f"{did_you_mean(ctl.master, arm_names)}",
                )
        self._unique(
            [(("controller", "stages", i, "name"), s.name) for i, s in enumerate(ctl.stages)],
            "stage name",
        )
        self._unique(
            [
                (("controller", "stages", i, "constraints", k, "name"), c.name or "")
                for i, s in enumerate(ctl.stages)
                for k, c in enumerate(s.constraints)
            ],
            "constraint name",
        )
        obstacle_names = [o.name for o in spec.simulation.obstacles]
        self._unique(
            [
                (("simulation", "obstacles", i, "name"), o.name)
                for i, o in enumerate(spec.simulation.obstacles)
            ],
            "obstacle name",
        )
        if spec.vkc is not None:
            self._unique(
                [(("vkc", "joints", i, "name"), j.name) for i, j in enumerate(spec.vkc.joints)],
                "virtual joint name",
            )
        self._placement(arm_names, obstacle_names)
        self._wrench_files(spec.simulation.wrench, ("simulation", "wrench"))
        ticks = round(spec.simulation.duration * ctl.rate_hz)
        if ticks < 1:
            self.err(
                ("simulation", "duration"),
                f"must cover at least one control tick of 1/rate_hz = {1 / ctl.rate_hz:g} s "
                f"(got {spec.simulation.duration:g} s)",
            )

    def _unique(self, items: list[tuple[Path, str]], what: str) -> None:
        first: dict[str, Path] = {}
        for path, name in items:
            if name in first:
                self.err(path, f"duplicate {what} `{name}` (also at {_fmt(first[name])})")
            else:
                first[name] = path

    def _placement(self, arm_names: list[str], obstacle_names: list[str]) -> None:
        """Each entry's kind checks its place; per-stage and per-spec counts; the layout's
        required kinds.
        """
        ctl = self.spec.controller
        lay = layout(ctl.method)
        per_spec: dict[str, int] = {}
        for i, stage in enumerate(ctl.stages[: len(lay.stages)]):
            sp: Path = ("controller", "stages", i)
            where = Placement(lay, i, tuple(arm_names), tuple(obstacle_names), ctl.master)
            counts: dict[str, int] = {}
            for k, c in enumerate(stage.constraints):
                cp: Path = (*sp, "constraints", k)
                counts[c.type] = counts.get(c.type, 0) + 1
                per_spec[c.type] = per_spec.get(c.type, 0) + 1
                for sub, message in kind(c.type).check(c, where):
                    self.err((*cp, *sub), message)
            for kd in kinds():
                if kd.max_per_stage is not None and counts.get(kd.name, 0) > kd.max_per_stage:
                    many = "one" if kd.max_per_stage == 1 else str(kd.max_per_stage)
                    self.err((*sp, "constraints"), f"at most {many} `{kd.name}` per stage")
            for required, message in lay.stages[i].requires:
                if counts.get(required, 0) == 0:
                    self.err((*sp, "constraints"), message)
            for k, o in enumerate(stage.objectives):
                if isinstance(o, ManipulabilityObjective):
                    self._chain_name(o.chain, (*sp, "objectives", k, "chain"), i, arm_names)
        for kd in kinds():
            if kd.per_spec is not None and per_spec.get(kd.name, 0) != kd.per_spec[0]:
                self.err(
                    ("controller", "stages"),
                    kd.per_spec[1].format(n=per_spec.get(kd.name, 0)),
                )

    def _chain_name(self, chain: str, path: Path, stage: int, arm_names: list[str]) -> None:
        method = self.spec.controller.method
        lay = layout(method)
        allowed: list[str] = []
        if lay.solves(stage, "vkc"):
            allowed += ["vkc", "extended"] if lay.solves(stage, "base") else ["vkc"]
        master = self.spec.controller.master or (arm_names[0] if arm_names else None)
        for role in lay.arm_roles(stage):
            if role == "master":
                allowed += [a for a in arm_names if a == master]
            else:
                allowed += [a for a in arm_names if a != master]
        if lay.solves(stage, "vkc") and not lay.solves(stage, "arms"):
            why = f"stage {stage + 1} of method {method} is over {lay.stages[stage].label}"
        else:
            why = f"this stage is over {lay.stages[stage].label}"
        if chain not in allowed:
            self.err(
                path,
                f"chain must be one of {_names(allowed)} ({why}) (got `{chain}`)"
                f"{did_you_mean(chain, allowed)}",
            )

    def _wrench_files(self, wrench: object, path: Path) -> None:
        if isinstance(wrench, CsvWrench):
            p = self.spec.resolve(wrench.path)
            if not p.is_file():
                self.err((*path, "path"), f"wrench file not found: {p}")
                return
            try:
                read_wrench_csv(p)  # the run's own reader: validate rejects what run rejects
            except ScenarioError as err:
                self.err((*path, "path"), str(err))
        elif isinstance(wrench, SumWrench):
            for i, part in enumerate(wrench.parts):
                self._wrench_files(part, (*path, "parts", i))

    # ------------------------------------------------------------------ URDF

    def urdf(self) -> None:
        spec = self.spec
        robot = spec.robot
        try:
            tree = spec.urdf_tree()
        except ModelError as err:
            self.err(("robot", "urdf"), str(err))
            return
        planar = robot.planar_base is not None
        links = list(tree.links) + ([WORLD_LINK] if planar else [])
        if planar:
            for name in PLANAR_BASE_JOINTS:
                if name in tree.joints:
                    self.err(
                        ("robot", "planar_base"),
                        f"the URDF already has a joint `{name}`, a name planar_base reserves",
                    )
            if WORLD_LINK in tree.links:
                self.err(
                    ("robot", "planar_base"),
                    f"the URDF already has a link `{WORLD_LINK}`, a name planar_base reserves",
                )
        ok = self._link(robot.torso, ("robot", "torso"), tree.links)
        tips_ok = True
        for i, arm in enumerate(robot.arms):
            tp: Path = ("robot", "arms", i, "tip")
            if not self._link(arm.tip, tp, tree.links):
                tips_ok = False
            elif ok and not tree.is_ancestor(robot.torso, arm.tip):
                self.err(tp, f"`{arm.tip}` does not descend from the torso `{robot.torso}`")
                tips_ok = False
            elif ok and arm.tip == robot.torso:
                self.err(tp, "the tip must be below the torso, not the torso itself")
                tips_ok = False
        movable = {n for n, j in tree.joints.items() if j.movable}
        robot_joints = sorted(movable | (set(PLANAR_BASE_JOINTS) if planar else set()))
        self._joint_values(tree, planar, robot_joints)
        if ok and tips_ok:
            self._chains(tree)
        frames_ok = True
        if spec.vkc is not None:
            if spec.vkc.parent is not None:
                frames_ok &= self._vkc_parent(tree, spec.vkc.parent, links, ok)
            for i, j in enumerate(spec.vkc.joints):
                if j.name in tree.joints or (planar and j.name in PLANAR_BASE_JOINTS):
                    self.err(
                        ("vkc", "joints", i, "name"),
                        f"`{j.name}` is already a robot joint; virtual joints need new names",
                    )
        for i, stage in enumerate(spec.controller.stages):
            for k, c in enumerate(stage.constraints):
                cp: Path = ("controller", "stages", i, "constraints", k)
                for field, link in kind(c.type).links(c):
                    frames_ok &= self._link(link, (*cp, *field.split(".")), links)
        if ok and tips_ok and frames_ok:
            try:
                ch = chains(spec, tree)
            except ModelError as err:  # pragma: no cover - guarded by the checks above
                self.err(("robot",), str(err))
                return
            self._stage_frames(tree, ch)
            self._joint_weights(ch)
            if isinstance(self.smap, SourceMap):  # a phase shares the spec's expect: section
                self.issues += series.name_issues(spec, self.smap, ch)

    def _link(self, name: str, path: Path, links: list[str]) -> bool:
        if name in links:
            return True
        self.err(path, f"unknown link `{name}` in the URDF{did_you_mean(name, links)}")
        return False

    def _joint_values(self, tree: UrdfTree, planar: bool, robot_joints: list[str]) -> None:
        robot = self.spec.robot
        all_joints = list(tree.joints) + (list(PLANAR_BASE_JOINTS) if planar else [])
        for section in ("locked", "initial", "velocity_limits"):
            values: dict[str, float] = getattr(robot, section)
            for name, value in values.items():
                jp: Path = ("robot", section, name)
                if name in PLANAR_BASE_JOINTS and planar:
                    continue
                if name in PLANAR_BASE_JOINTS:
                    self.err(jp, f"`{name}` exists only with robot.planar_base", at_key=True)
                    continue
                joint = tree.joints.get(name)
                if joint is None:
                    self.err(
                        jp,
                        f"unknown joint `{name}`{did_you_mean(name, all_joints)}",
                        at_key=True,
                    )
                    continue
                if not joint.movable:
                    self.err(jp, f"`{name}` is a fixed joint", at_key=True)
                    continue
                if joint.mimic_joint is not None and section != "velocity_limits":
                    self.err(
                        jp,
                        f"`{name}` mimics `{joint.mimic_joint}`; set `{joint.mimic_joint}` instead",
                        at_key=True,
                    )
                    continue
                if section == "initial" and name in robot.locked:
                    self.err(
                        jp,
                        f"`{name}` is locked; its position is robot.locked.{name}",
                        at_key=True,
                    )
                    continue
                if section != "velocity_limits" and not (
                    joint.lower - 1e-12 <= value <= joint.upper + 1e-12
                ):
                    self.err(
                        jp,
                        f"must be within the URDF limits [{_num(joint.lower)}, "
                        f"{_num(joint.upper)}] (got {value})",
                    )

    def _chains(self, tree: UrdfTree) -> None:
        robot = self.spec.robot
        locked = set(robot.locked)
        paths = [tree.path_joints(robot.torso, a.tip) for a in robot.arms]
        shared = [j for j in paths[0] if j in paths[1]]
        a1, a2 = robot.arms
        if a1.tip == a2.tip:
            self.err(
                ("robot", "arms", 1, "tip"),
                f"both arms have the tip `{a1.tip}`: the arms share a tip; give each arm its "
                "own tool frame (one link per hand, on separate branches below the torso)",
            )
        elif tree.is_ancestor(a1.tip, a2.tip) or tree.is_ancestor(a2.tip, a1.tip):
            inner, outer = (a1, a2) if tree.is_ancestor(a1.tip, a2.tip) else (a2, a1)
            self.err(
                ("robot", "arms"),
                f"the tip of arm `{inner.name}` (`{inner.tip}`) lies on arm `{outer.name}`'s "
                f"chain {robot.torso} → {outer.tip}: the arms must be separate branches",
            )
        elif shared:
            self.err(
                ("robot", "arms"),
                f"the arms share joints below the torso ({', '.join(shared)}): pick a torso at "
                "the branching link",
            )
        for i, p in enumerate(paths):
            if not _controlled(tree, p, locked):
                self.err(
                    ("robot", "arms", i, "tip"),
                    f"arm `{robot.arms[i].name}` has no movable, unlocked joint",
                )
        common = list(_controlled(tree, tree.path_joints(tree.root, robot.torso), locked))
        if robot.common_joints is not None:
            given = robot.common_joints
            missing = [j for j in common if j not in given]
            extra = [j for j in given if j not in common]
            if missing or extra or given != common:
                parts = []
                if missing:
                    parts.append(f"missing {', '.join(missing)}")
                if extra:
                    parts.append(f"not movable unlocked joints on root → torso: {', '.join(extra)}")
                if not parts:
                    parts.append("the order must be root → torso")
                self.err(
                    ("robot", "common_joints"),
                    f"must equal the path {tree.root} → {robot.torso} [{', '.join(common)}] "
                    f"({'; '.join(parts)})",
                )

    def _vkc_parent(self, tree: UrdfTree, parent: str, links: list[str], torso_ok: bool) -> bool:
        torso = self.spec.robot.torso
        if parent == torso:
            return torso_ok
        if not self._link(parent, ("vkc", "parent"), links):
            return False
        if not torso_ok or parent == torso:
            return True
        locked = set(self.spec.robot.locked)
        if tree.is_ancestor(torso, parent):
            between = tree.path_joints(torso, parent)
        elif parent != WORLD_LINK and tree.is_ancestor(parent, torso):
            between = tree.path_joints(parent, torso)
        else:
            between = None
        if between is None or _controlled(tree, between, locked):
            self.err(
                ("vkc", "parent"),
                f"`{parent}` must be the torso `{torso}` or rigidly attached to it",
            )
            return False
        return True

    def _stage_frames(self, tree: UrdfTree, ch: Chains) -> None:
        """A link a constraint moves must move with the stage's variables: an arm link in the
        stage that solves the arms, a base link in the stage that solves the base.
        """
        method = self.spec.controller.method
        lay = layout(method)
        arm_stage, base_stage = lay.stage_of("arms"), lay.stage_of("base")
        if arm_stage == base_stage:
            return  # one stage moves everything
        torso = self.spec.robot.torso
        arm_joints = set(ch.arms[0][1]) | set(ch.arms[1][1])

        def on_arm(link: str) -> bool:
            if link == WORLD_LINK or not tree.is_ancestor(torso, link):
                return False
            return bool(set(tree.path_joints(torso, link)) & arm_joints)

        for i, stage in enumerate(self.spec.controller.stages[: len(lay.stages)]):
            label = lay.stages[i].label
            for k, c in enumerate(stage.constraints):
                kd = kind(c.type)
                moving = list(kd.moving_links(c))
                problems = []
                for field, link in moving:
                    fp: Path = ("controller", "stages", i, "constraints", k, *field.split("."))
                    arm = on_arm(link)
                    if arm and not lay.solves(i, "arms") and arm_stage is not None:
                        problems.append(
                            (
                                fp,
                                f"`{link}` moves with an arm, but stage {i + 1} of method "
                                f"{method} is over {label}: put this constraint in stage "
                                f"{arm_stage + 1}",
                            )
                        )
                    elif not arm and not lay.solves(i, "base") and base_stage is not None:
                        problems.append(
                            (
                                fp,
                                f"`{link}` does not move with an arm, but stage {i + 1} of method "
                                f"{method} is over {label}: put this constraint in stage "
                                f"{base_stage + 1}",
                            )
                        )
                if kd.any_moving and len(problems) < len(moving):
                    continue  # the stage moves one of the links; the other is data
                for fp, message in problems:
                    self.err(fp, message)

    def _joint_weights(self, ch: Chains) -> None:
        method = self.spec.controller.method
        for i, stage in enumerate(self.spec.controller.stages):
            names = ch.stage_variables(method, i, self.spec.controller.master)
            for k, o in enumerate(stage.objectives):
                if not isinstance(o, VelocityNormObjective):
                    continue
                for name in o.joint_weights:
                    if name not in names:
                        self.err(
                            ("controller", "stages", i, "objectives", k, "joint_weights", name),
                            f"`{name}` is not a variable of this stage{did_you_mean(name, names)}",
                            at_key=True,
                        )


def _fmt(path: Path) -> str:
    return format_path(path)


def _names(names: list[str]) -> str:
    return ", ".join(f"`{n}`" for n in names) if names else "none"


def _num(x: float) -> str:
    return "-inf" if x == -math.inf else "inf" if x == math.inf else f"{x:g}"


def check(spec: Spec, smap: SourceMap) -> list[SpecIssue]:
    """Cross-section rules and the URDF cross-checks of a structurally valid spec."""
    checker = _Checker(spec, smap)
    checker.structure()
    checker.issues += series.window_issues(spec, smap)
    checker.urdf()
    return checker.issues + _phase_issues(spec, smap)


def _phase_issues(spec: Spec, smap: SourceMap) -> list[SpecIssue]:
    """Each later phase's controller obeys every rule the spec's own does; phases start in
    order within the run, at the spec's control rate, with unique names.
    """
    issues: list[SpecIssue] = []
    phases = spec.phase_specs()
    previous = 0.0
    names: dict[str, Path] = {phases[0][0]: ("controller", "method")}
    for i, (name, start, derived) in enumerate(phases[1:]):
        at: Path = ("phases", i)
        if start <= previous:
            issues.append(
                smap.issue(
                    (*at, "start"), f"must be after the previous phase's start ({previous:g} s)"
                )
            )
        if start >= spec.simulation.duration:
            issues.append(
                smap.issue(
                    (*at, "start"),
                    f"must be before the end of the run (simulation.duration = "
                    f"{spec.simulation.duration:g} s)",
                )
            )
        previous = max(previous, start)
        rate = derived.controller.rate_hz
        if rate != spec.controller.rate_hz:
            issues.append(
                smap.issue(
                    (*at, "controller", "rate_hz"),
                    f"every phase runs at the spec's control rate "
                    f"(controller.rate_hz = {spec.controller.rate_hz:g}; got {rate:g})",
                )
            )
        if name in names:
            issues.append(
                smap.issue(
                    (*at, "name"),
                    f"duplicate phase name `{name}` (also {_fmt(names[name])}); give it a `name`",
                )
            )
        names[name] = (*at, "name")
        sub = _Checker(derived, _PhaseLocator(smap, i))
        sub.structure()
        sub.urdf()
        issues += sub.issues
    return issues
