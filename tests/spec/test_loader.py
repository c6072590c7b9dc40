"""Loader behaviour: positions, all-errors-at-once, defaults, overrides, targets, paths."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml
from pydantic import ValidationError

from vkctask.constraints.targets import target_of
from vkctask.errors import SpecError, SpecIssue
from vkctask.spec import (
    ConstantTarget,
    ConstantWrench,
    HeightConstraint,
    PiecewiseLinearTarget,
    RampTarget,
    SineTarget,
    Spec,
    VelocityLimitsConstraint,
    load_spec,
    parse_spec_text,
)

from .conftest import DATA, GOOD_BASE


def _issues(text: str, overrides: list[str] | None = None) -> list[SpecIssue]:
    with pytest.raises(SpecError) as info:
        parse_spec_text(text, file="s.yaml", source=GOOD_BASE, overrides=overrides or [])
    return info.value.issues


def _load(text: str, overrides: list[str] | None = None) -> Spec:
    return parse_spec_text(text, file="s.yaml", source=GOOD_BASE, overrides=overrides or [])


def test_all_structural_errors_reported_at_once(good_text: str) -> None:
    text = good_text.replace("duration: 1.0", "duration: -2").replace(
        "{type: closed_loop}", "{type: closed_loop, gain: 0, margin: 1}"
    )
    issues = _issues(text)
    got = {(i.path, i.message) for i in issues}
    assert ("simulation.duration", "must be > 0 (got -2)") in got
    assert ("controller.stages[1].constraints[1].gain", "must be > 0 (got 0)") in got
    assert any(
        i.path.endswith("constraints[1].margin") and "unknown key" in i.message for i in issues
    )
    assert len(issues) == 3


def test_cross_checks_collect_every_problem(good_text: str) -> None:
    text = good_text.replace("torso: torso_link", "torso: torso_link\n  locked: {nope: 1}").replace(
        "tip: left_tool", "tip: left_tol"
    )
    issues = _issues(text)
    assert [i.path for i in issues] == ["robot.arms[1].tip", "robot.locked.nope"]
    assert "did you mean `left_tool`?" in issues[0].message


def test_missing_key_points_at_parent_mapping(good_text: str) -> None:
    (issue,) = _issues(good_text.replace("  duration: 1.0\n", "  obstacles: []\n"))
    assert (issue.path, issue.line, issue.column) == ("simulation.duration", 26, 3)
    assert issue.message == "missing required key `duration`"


def test_duplicate_key_names_both_lines(good_text: str) -> None:
    (issue,) = _issues(good_text.replace("version: 1\n", "version: 1\nversion: 1\n"))
    assert issue.line == 2
    assert "line 1" in issue.message and "line 2" in issue.message


def test_yaml_syntax_error_has_position() -> None:
    (issue,) = _issues("version: 1\nrobot: [a, b\n")
    assert issue.message.startswith("YAML syntax error")
    assert issue.line is not None and issue.column is not None


def test_multiple_documents_are_rejected(good_text: str) -> None:
    (issue,) = _issues(good_text + "---\nversion: 1\n")
    assert "YAML syntax error" in issue.message


def test_defaults_are_filled(good_text: str) -> None:
    spec = load_spec(GOOD_BASE)
    assert spec.name == "good_base"
    assert spec.controller.rate_hz == 200
    assert spec.controller.solver.name == "daqp"
    assert spec.controller.solver.path == "fast"
    assert spec.vkc is not None and spec.vkc.parent == "torso_link"
    assert spec.vkc.anchor == "midpoint"
    assert spec.output.log == "runs/good_base.mcap"
    assert spec.log_path == Path("runs/good_base.mcap")
    assert spec.simulation.wrench.type == "zero"
    coord = spec.controller.stages[1].constraints[0]
    assert coord.type == "coordination" and coord.gain == 0.0
    assert spec.controller.master is None


def test_constraint_names_are_derived(good_text: str) -> None:
    text = good_text.replace(
        "        - {type: closed_loop}\n",
        "        - {type: closed_loop}\n"
        "        - {type: height, frame: right_tool, target: 0.9}\n"
        "        - {type: height, name: height_2, frame: left_tool, target: 0.9}\n"
        "        - {type: height, frame: left_tool, target: 1.0}\n",
    ).replace("{type: joint_limits, margin: 0.05}", "{type: joint_limits}")
    spec = _load(text)
    names = [c.name for s in spec.controller.stages for c in s.constraints]
    assert names == [
        "admittance",
        "joint_limits",
        "coordination",
        "closed_loop",
        "height",
        "height_2",
        "height_3",
    ]


def test_explicit_duplicate_constraint_names_are_errors(good_text: str) -> None:
    text = good_text.replace("{type: closed_loop}", "{type: closed_loop, name: same}").replace(
        "{type: coordination, slack_weight: 100}", "{type: coordination, name: same}"
    )
    (issue,) = _issues(text)
    assert issue.path == "controller.stages[1].constraints[1].name"
    assert "duplicate constraint name `same`" in issue.message


ONE_STAGE = (
    "controller.stages=[{name: qp, constraints: "
    "[{type: admittance, damping: [1, 1, 1, 1, 1, 1]}, {type: closed_loop}]}]"
)


def test_master_defaults_to_first_arm(good_text: str) -> None:
    spec = _load(good_text, ["controller.method=master_slave", ONE_STAGE])
    assert spec.controller.master == "right"
    (issue,) = _issues(
        good_text, ["controller.method=master_slave", ONE_STAGE, "controller.master=lft"]
    )
    assert issue.path == "controller.master" and "did you mean `left`?" in issue.message
    (issue,) = _issues(good_text, ["controller.master=left"])
    assert issue.message == "only used by methods master_slave and master_slave_strict"


def test_spec_is_immutable_after_loading(good_text: str) -> None:
    """Every section of a loaded spec is frozen, down to one constraint entry."""
    spec = _load(good_text, ["controller.method=master_slave", ONE_STAGE])
    before = spec.model_dump(mode="json")
    stage = spec.controller.stages[0]
    for model, field, value in [
        (spec, "name", "other"),
        (spec.controller, "master", "left"),
        (spec.controller, "rate_hz", 100.0),
        (stage, "constraints", []),
        (stage.constraints[0], "name", "renamed"),
        (spec.output, "log", "elsewhere.mcap"),
        (spec.simulation, "duration", 1.0),
        (spec.robot, "torso", "base_link"),
    ]:
        with pytest.raises(ValidationError, match="frozen"):
            setattr(model, field, value)
    assert spec.vkc is not None
    with pytest.raises(ValidationError, match="frozen"):
        spec.vkc.parent = "base_link"
    assert spec.model_dump(mode="json") == before


def test_derived_defaults_leave_the_given_models_alone(good_text: str) -> None:
    """Deriving defaults builds new models: a controller passed in keeps ``master=None``."""
    base = _load(good_text, ["controller.method=master_slave", ONE_STAGE])
    given = base.controller.model_copy(update={"master": None})
    data = {**base.model_dump(), "controller": given, "output": {}}
    spec = Spec.model_validate(data)
    assert spec.controller.master == "right" and given.master is None
    assert spec.output.log == f"runs/{spec.name}.mcap"


def test_name_and_source_and_resolve() -> None:
    spec = load_spec(GOOD_BASE)
    assert spec.source == GOOD_BASE.resolve()
    assert spec.urdf_path == (DATA.parent.parent / "robots" / "twoarm" / "twoarm.urdf").resolve()
    assert spec.resolve("/abs/x.csv") == Path("/abs/x.csv")
    text_spec = parse_spec_text(GOOD_BASE.read_text(), check_urdf=False)
    assert text_spec.source is None and text_spec.name == "spec"


def test_resolved_dump_round_trips(good_text: str) -> None:
    spec = load_spec(GOOD_BASE)
    dumped = spec.model_dump(mode="json")
    again = parse_spec_text(yaml.safe_dump(dumped), source=GOOD_BASE)
    assert again.model_dump(mode="json") == dumped


def test_unreadable_and_non_utf8_files(tmp_path: Path) -> None:
    with pytest.raises(SpecError) as info:
        load_spec(tmp_path / "missing.yaml")
    assert "cannot read spec file" in info.value.issues[0].message
    bad = tmp_path / "latin1.yaml"
    bad.write_bytes(b"version: 1\nname: caf\xe9\n")
    with pytest.raises(SpecError) as info:
        load_spec(bad)
    assert "not UTF-8" in info.value.issues[0].message


def test_alias_bomb_is_rejected() -> None:
    rows = ["a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for prev, name in zip("abcde", "bcdef", strict=True):
        rows.append(f"{name}: &{name} [" + ", ".join([f"*{prev}"] * 10) + "]")
    (issue,) = _issues("\n".join(rows) + "\n")
    assert "expands to more than" in issue.message


# ------------------------------------------------------------------ overrides


def test_override_changes_values(good_text: str) -> None:
    spec = _load(
        good_text,
        [
            "controller.rate_hz=100",
            "controller.stages[1].constraints[1].gain=2",
            "vkc.velocity_limit=0.5",
            "simulation.wrench={type: constant, value: [1, 0, 0, 0, 0, 0]}",
            "controller.stages[0].constraints[2]={type: velocity_limits, scale: 0.5}",
        ],
    )
    assert spec.controller.rate_hz == 100
    assert spec.controller.stages[1].constraints[1].gain == 2
    assert spec.vkc is not None and spec.vkc.velocity_limit == 0.5
    wrench = spec.simulation.wrench
    assert isinstance(wrench, ConstantWrench) and wrench.value == [1, 0, 0, 0, 0, 0]
    limits = spec.controller.stages[0].constraints[2]
    assert isinstance(limits, VelocityLimitsConstraint) and limits.scale == 0.5


def test_override_errors_point_at_the_override(good_text: str) -> None:
    (issue,) = _issues(good_text, ["controller.rate_hz=-1"])
    assert issue.format() == (
        "<--set controller.rate_hz=-1>: controller.rate_hz: must be > 0 (got -1)"
    )
    (issue,) = _issues(good_text, ["controller.stages[0].constraints[0].slak_weight=3"])
    assert issue.file.startswith("<--set ")
    assert "did you mean `slack_weight`?" in issue.message


@pytest.mark.parametrize(
    ("override", "fragment"),
    [
        ("controller.rate_hz", "expected PATH=VALUE"),
        ("controller..rate_hz=1", "malformed key path"),
        ("[0]=1", "malformed key path"),
        ("controller.stages[7].name=x", "index [7] out of range"),
        ("controller.method.x=1", "is not a mapping"),
        ("robot[0]=1", "is not a list"),
        ("controller.rate_hz=[1, 2", "YAML syntax error"),
        ("controller.rate_hz=!!python/name:os.system", "unsupported YAML tag"),
    ],
)
def test_malformed_overrides(good_text: str, override: str, fragment: str) -> None:
    issues = _issues(good_text, [override])
    assert len(issues) == 1
    assert issues[0].file == f"<--set {override}>"
    assert fragment in issues[0].message


def test_override_can_append_to_a_list(good_text: str) -> None:
    spec = _load(
        good_text,
        ["simulation.obstacles[0]={type: point, name: p, position: [1, 2, 0]}"],
    )
    assert spec.simulation.obstacles[0].name == "p"


# ------------------------------------------------------------------ targets


def test_plain_number_target_is_a_constant(good_text: str) -> None:
    text = good_text.replace(
        "        - {type: closed_loop}\n",
        "        - {type: closed_loop}\n        - {type: height, frame: right_tool, target: 0.7}\n",
    )
    spec = _load(text)
    height = spec.controller.stages[1].constraints[2]
    assert isinstance(height, HeightConstraint)
    assert isinstance(height.target, ConstantTarget)
    target = target_of(height.target)
    assert target.value(3.0) == 0.7 and target.rate(3.0) == 0.0
    assert height.model_dump(mode="json")["target"] == {"type": "constant", "value": 0.7}


@pytest.mark.parametrize(
    "spec",
    [
        SineTarget(type="sine", offset=0.2, amplitude=0.1, frequency=0.5, phase=0.3),
        RampTarget(type="ramp", start=1.0, end=-1.0, t_start=0.5, t_end=2.5),
        PiecewiseLinearTarget(type="piecewise_linear", points=[[0, 0], [1, 2], [3, -1]]),
    ],
)
def test_target_rate_is_the_time_derivative(
    spec: SineTarget | RampTarget | PiecewiseLinearTarget,
) -> None:
    target = target_of(spec)
    h = 1e-6
    for t in (0.25, 0.75, 1.3, 2.0, 2.9, 4.0):
        fd = (target.value(t + h) - target.value(t - h)) / (2 * h)
        assert math.isclose(target.rate(t), fd, rel_tol=1e-5, abs_tol=1e-6), t


def test_ramp_and_piecewise_values() -> None:
    ramp = target_of(RampTarget(type="ramp", start=1.0, end=3.0, t_start=1.0, t_end=2.0))
    assert [ramp.value(t) for t in (0.0, 1.5, 5.0)] == [1.0, 2.0, 3.0]
    assert [ramp.rate(t) for t in (0.0, 1.0, 1.5, 2.0)] == [0.0, 2.0, 2.0, 0.0]
    pw = target_of(PiecewiseLinearTarget(type="piecewise_linear", points=[[0, 0], [1, 2], [3, -2]]))
    assert [pw.value(t) for t in (-1.0, 0.0, 0.5, 1.0, 2.0, 9.0)] == [0.0, 0.0, 1.0, 2.0, 0.0, -2.0]
    assert [pw.rate(t) for t in (-1.0, 0.0, 0.5, 1.0, 2.9, 3.0)] == [0.0, 2.0, 2.0, -2.0, -2.0, 0.0]
    sine = target_of(SineTarget(type="sine", offset=1.0, amplitude=2.0, frequency=0.25))
    assert sine.value(1.0) == pytest.approx(3.0) and sine.rate(0.0) == pytest.approx(math.pi)
