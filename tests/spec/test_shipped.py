"""Every shipped spec validates; the committed JSON Schema is current."""

from __future__ import annotations

import json

import pytest

from vkctask.spec import Spec, chains, json_schema, json_schema_text, load_spec
from vkctask.urdf import load_urdf

from .conftest import ROOT, SPECS

SHIPPED = sorted(p.name for p in SPECS.glob("*.yaml"))
SCHEMA_LINE = "# yaml-language-server: $schema=../docs/spec.schema.json"


def test_the_expected_specs_are_shipped() -> None:
    for name in (
        "pr2_fig5.yaml",
        "pr2_fig4_vkc.yaml",
        "pr2_fig4_master_slave.yaml",
        "pr2_naive.yaml",
        "twoarm_vkc.yaml",
    ):
        assert name in SHIPPED


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_spec_validates(name: str) -> None:
    spec = load_spec(SPECS / name)
    assert isinstance(spec, Spec)
    assert spec.name == name.removesuffix(".yaml")


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_spec_names_its_schema(name: str) -> None:
    first = (SPECS / name).read_text(encoding="utf-8").splitlines()[0]
    assert first == SCHEMA_LINE


def test_committed_schema_is_current() -> None:
    committed = (ROOT / "docs" / "spec.schema.json").read_text(encoding="utf-8")
    assert committed == json_schema_text(), "run `vkc schema > docs/spec.schema.json`"


def test_schema_is_json_and_describes_every_property() -> None:
    schema = json.loads(json_schema_text())
    assert schema == json.loads(json.dumps(json_schema()))
    missing = []
    for name, definition in {"Spec": schema, **schema["$defs"]}.items():
        for prop, body in definition.get("properties", {}).items():
            if not body.get("description"):
                missing.append(f"{name}.{prop}")
    assert missing == []


def test_paper_dof_counts() -> None:
    fig5 = load_spec(SPECS / "pr2_fig5.yaml")
    ch = chains(fig5, load_urdf(fig5.urdf_path))
    assert ch.dof == 17
    assert ch.common == ("base_x", "base_y", "base_theta")
    assert ch.nv == 6
    twoarm = load_spec(SPECS / "twoarm_vkc.yaml")
    ch2 = chains(twoarm, load_urdf(twoarm.urdf_path))
    assert ch2.common == ("torso_yaw_joint",)
    assert [len(j) for _, j in ch2.arms] == [4, 4]


def test_master_slave_spec_matches_table_iii() -> None:
    spec = load_spec(SPECS / "pr2_fig4_master_slave.yaml")
    (stage,) = spec.controller.stages
    kinds = [c.type for c in stage.constraints]
    assert kinds == ["admittance", "closed_loop", "joint_limits", "velocity_limits"]
    assert sorted(o.chain for o in stage.objectives if o.type == "manipulability") == [
        "left",
        "right",
    ]
    assert spec.controller.master == "right"


def test_fig4_wrench_is_one_newton_on_every_axis() -> None:
    for name in ("pr2_fig4_vkc.yaml", "pr2_fig4_master_slave.yaml", "pr2_naive.yaml"):
        wrench = load_spec(SPECS / name).simulation.wrench
        assert wrench.type == "sine"
        assert wrench.amplitude == [1.0] * 6


def test_spec_reference_doc_is_current() -> None:
    from vkctask.spec.reference import render_doc

    doc = (ROOT / "docs" / "spec.md").read_text(encoding="utf-8")
    assert doc == render_doc(doc), "regenerate docs/spec.md with vkctask.spec.reference.render_doc"
    for model in ("HeightConstraint", "SineWrench", "PiecewiseLinearTarget", "ExpectSpec"):
        assert f"### {model}" in doc
