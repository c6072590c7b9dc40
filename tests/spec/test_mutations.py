"""Property test: random mutations of a valid spec only ever raise SpecError."""

from __future__ import annotations

import contextlib
import copy
from typing import Any

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vkctask.errors import SpecError
from vkctask.spec import parse_spec_text

from .conftest import GOOD_BASE, SPECS

BASES = {
    "good_base": (GOOD_BASE, yaml.safe_load(GOOD_BASE.read_text(encoding="utf-8"))),
    "pr2_fig5": (
        SPECS / "pr2_fig5.yaml",
        yaml.safe_load((SPECS / "pr2_fig5.yaml").read_text(encoding="utf-8")),
    ),
}

ODD_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([-1, 0, -1e-9, 1e300, -0.0, 1.5, 7]),
    st.text(max_size=8),
    st.sampled_from(["vkc", "right", "torso_link", "base_x", "midpoint", "type", "zero"]),
    st.lists(st.integers(-3, 3), max_size=7),
    st.dictionaries(st.sampled_from(["type", "name", "gain", "x"]), st.integers(-2, 2), max_size=2),
)


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            out.extend(_paths(v, (*prefix, k)))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out.extend(_paths(v, (*prefix, i)))
    return out


def _mutate(data: Any, path: tuple[Any, ...], op: str, value: Any) -> Any:
    if not path:
        return value if op != "delete" else {}
    parent = data
    for part in path[:-1]:
        parent = parent[part]
    last = path[-1]
    if op == "delete":
        del parent[last]
    elif op == "replace":
        parent[last] = value
    elif op == "scale":
        old = parent[last]
        if isinstance(old, int | float) and not isinstance(old, bool):
            parent[last] = -abs(old) - 1 if value is None else old * 1e9
        else:
            parent[last] = value
    elif op == "rename" and isinstance(last, str):
        parent[last + "x"] = parent.pop(last)
    else:
        parent[last] = value
    return data


mutation = st.tuples(
    st.sampled_from(sorted(BASES)),
    st.integers(min_value=0),
    st.sampled_from(["delete", "replace", "scale", "rename"]),
    ODD_VALUES,
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(mutation, min_size=1, max_size=3))
def test_mutated_spec_raises_only_spec_error(mutations: list[tuple[str, int, str, Any]]) -> None:
    base_name = mutations[0][0]
    source, base = BASES[base_name]
    data = copy.deepcopy(base)
    for _, index, op, value in mutations:
        paths = _paths(data)
        data = _mutate(data, paths[index % len(paths)], op, value)
    try:
        text = yaml.safe_dump(data, allow_unicode=True)
    except yaml.YAMLError:
        return
    try:
        spec = parse_spec_text(text, file="mutated.yaml", source=source)
    except SpecError as err:
        assert err.issues, "a SpecError carries at least one issue"
        for issue in err.issues:
            assert issue.message
            assert issue.format().startswith("mutated.yaml")
        return
    # Some mutations keep the spec valid (e.g. a new gain of 7): it must then dump cleanly.
    spec.model_dump(mode="json")


@settings(max_examples=60, deadline=None)
@given(st.text(max_size=80))
def test_arbitrary_text_raises_only_spec_error(text: str) -> None:
    with contextlib.suppress(SpecError):
        parse_spec_text(text, file="t.yaml", source=GOOD_BASE)


@settings(max_examples=60, deadline=None)
@given(
    st.sampled_from(["controller.rate_hz", "robot.arms[0].tip", "vkc.joints[1]", "simulation"]),
    st.text(max_size=20),
)
def test_arbitrary_override_raises_only_spec_error(path: str, value: str) -> None:
    with contextlib.suppress(SpecError):
        parse_spec_text(
            GOOD_BASE.read_text(encoding="utf-8"),
            file="t.yaml",
            source=GOOD_BASE,
            overrides=[f"{path}={value}"],
        )
