"""The bad-spec corpus: one defect per file, each reported at the expected place."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from vkctask.errors import SpecError
from vkctask.spec import load_spec

from .conftest import BAD, GOOD_BASE

EXPECTED: dict[str, dict[str, str | None]] = yaml.safe_load(
    (BAD / "expected.yaml").read_text(encoding="utf-8")
)
FILES = sorted(p.name for p in BAD.glob("*.yaml") if p.name != "expected.yaml")


def test_corpus_is_large_and_fully_described() -> None:
    assert len(FILES) >= 25
    assert sorted(EXPECTED) == FILES


def test_base_of_the_corpus_is_valid() -> None:
    load_spec(GOOD_BASE)


@pytest.mark.parametrize("name", FILES)
def test_bad_spec_reports_its_one_defect(name: str) -> None:
    want = EXPECTED[name]
    path = BAD / name
    with pytest.raises(SpecError) as info:
        load_spec(path)
    issues = info.value.issues
    assert len(issues) == 1, [i.format() for i in issues]
    issue = issues[0]
    assert issue.file == str(path)
    at = None if issue.line is None else f"{issue.line}:{issue.column}"
    assert at == want["at"]
    assert issue.path == want["path"]
    assert str(want["message"]) in issue.message
    line = issue.format()
    assert line.startswith(f"{path}:{at}:" if at else f"{path}:")
    if want["path"]:
        assert f" {want['path']}: " in line


def test_every_defect_differs_from_the_valid_base() -> None:
    base = GOOD_BASE.read_text(encoding="utf-8").replace("../../robots", "../../../robots")
    same = [n for n in FILES if Path(BAD / n).read_text(encoding="utf-8") == base]
    assert same == []
