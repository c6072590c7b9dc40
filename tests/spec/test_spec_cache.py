"""The cache of validated specs (``vkctask/spec/cache.py``): a spec loaded before with the same
inputs reads back equal to a fresh load without being validated; any changed input (the spec's
bytes, an override, the URDF, a CSV wrench file, the code, the registered kinds, a broken
entry) validates again; a bad spec is never cached and is reported exactly as ``load_spec``
reports it, with its file, line and key.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import vkctask.spec.cache as spec_cache
from vkctask.errors import SpecError
from vkctask.spec import Spec, load_spec
from vkctask.spec.cache import cache_dir, inputs, load_spec_cached
from vkctask.spec.digest import resolved_yaml, spec_hash

ROOT = Path(__file__).resolve().parents[2]
PR2 = ROOT / "specs" / "pr2_fig5.yaml"


@pytest.fixture(autouse=True)
def _own_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("VKCTASK_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv(spec_cache.ENV_SPEC_CACHE, raising=False)


def _validations(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Count the validations (``Spec.model_validate``) from now on."""
    seen: list[int] = []
    validate = Spec.model_validate.__func__  # type: ignore[attr-defined]

    def counted(cls: type[Spec], *args: object, **kwargs: object) -> Spec:
        seen.append(1)
        return validate(cls, *args, **kwargs)  # type: ignore[no-any-return]

    monkeypatch.setattr(Spec, "model_validate", classmethod(counted))
    return seen


def _values(x: object) -> object:
    """Comparable plain values of a parsed URDF's dataclasses (numpy arrays as lists)."""
    if dataclasses.is_dataclass(x):
        return {f.name: _values(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, dict):
        return {k: _values(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_values(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    return x


def _same(a: Spec, b: Spec) -> None:
    assert dict(a) == dict(b)  # every field (the private URDF tree holds numpy arrays)
    assert resolved_yaml(a) == resolved_yaml(b)
    assert spec_hash(a) == spec_hash(b)
    assert a.source == b.source and a.urdf_path == b.urdf_path
    assert _values(a.urdf_tree()) == _values(b.urdf_tree())
    assert [(n, t, dict(s)) for n, t, s in a.phase_specs()] == [
        (n, t, dict(s)) for n, t, s in b.phase_specs()
    ]


def _copy_spec(tmp_path: Path, name: str = "pr2.yaml") -> Path:
    """pr2_fig5 beside a copy of its URDF (so that the test may edit both)."""
    text = PR2.read_text()
    fresh = load_spec(PR2)
    urdf = tmp_path / "robot.urdf"
    urdf.write_bytes(fresh.urdf_path.read_bytes())
    text = text.replace(fresh.robot.urdf, str(urdf))
    spec = tmp_path / name
    spec.write_text(text)
    return spec


@pytest.mark.parametrize("overrides", [[], ["controller.rate_hz=100"]])
def test_a_cached_spec_reads_back_as_a_fresh_load_without_validating(
    monkeypatch: pytest.MonkeyPatch, overrides: list[str]
) -> None:
    fresh = load_spec(PR2, overrides)
    seen = _validations(monkeypatch)
    first = load_spec_cached(PR2, overrides)
    assert len(seen) == 1 and len(list(cache_dir().glob("*.pickle"))) == 1
    again = load_spec_cached(PR2, overrides)
    assert len(seen) == 1  # read back, not validated
    assert again is not first
    _same(again, fresh)
    _same(first, fresh)
    # the digests came with it, and belong to that object only: a copy dumps itself
    renamed = again.model_copy(update={"name": "renamed"})
    assert spec_hash(renamed) != spec_hash(again)
    assert resolved_yaml(renamed) == resolved_yaml(fresh).replace(
        b"name: pr2_fig5", b"name: renamed"
    )


def test_any_changed_input_validates_again(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = _copy_spec(tmp_path)
    seen = _validations(monkeypatch)
    load_spec_cached(path)
    load_spec_cached(path)
    assert len(seen) == 1
    load_spec_cached(path, ["controller.rate_hz=100"])  # another override
    assert len(seen) == 2
    path.write_text(path.read_text() + "\n# a comment\n")  # the spec's bytes
    load_spec_cached(path)
    assert len(seen) == 3
    urdf = Path(load_spec(path).robot.urdf)
    urdf.write_text(urdf.read_text() + "\n<!-- edited -->\n")  # the URDF
    seen.clear()
    load_spec_cached(path)
    assert len(seen) == 1
    load_spec_cached(path)
    assert len(seen) == 1
    monkeypatch.setattr(spec_cache, "_code_stamp", lambda: b"other code")  # vkctask's code
    load_spec_cached(path)
    assert len(seen) == 2
    monkeypatch.setenv(spec_cache.ENV_SPEC_CACHE, "0")  # switched off
    load_spec_cached(path)
    load_spec_cached(path)
    assert len(seen) == 4


def test_a_csv_wrench_file_is_an_input(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = _copy_spec(tmp_path)
    csv = tmp_path / "push.csv"
    csv.write_text("t,fx,fy,fz,tx,ty,tz\n0,0,0,0,0,0,0\n1,5,0,0,0,0,0\n")
    spec = load_spec(path, ["simulation.wrench={type: csv, path: push.csv}"])
    assert csv in inputs(spec)
    seen = _validations(monkeypatch)
    load_spec_cached(path, ["simulation.wrench={type: csv, path: push.csv}"])
    load_spec_cached(path, ["simulation.wrench={type: csv, path: push.csv}"])
    assert len(seen) == 1
    csv.write_text("t,fx,fy,fz,tx,ty,tz\n1,0,0,0,0,0,0\n0,5,0,0,0,0,0\n")  # time goes back
    with pytest.raises(SpecError) as cached:
        load_spec_cached(path, ["simulation.wrench={type: csv, path: push.csv}"])
    with pytest.raises(SpecError) as fresh:
        load_spec(path, ["simulation.wrench={type: csv, path: push.csv}"])
    assert cached.value.issues == fresh.value.issues


def test_a_bad_spec_is_never_cached_and_reads_as_load_spec_words_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _copy_spec(tmp_path)
    good = path.read_text()
    load_spec_cached(path)
    bad = good.replace("rate_hz: 200", "rate_hz: -200")
    assert bad != good
    path.write_text(bad)
    for _ in range(2):
        with pytest.raises(SpecError) as cached:
            load_spec_cached(path)
        with pytest.raises(SpecError) as fresh:
            load_spec(path)
        assert cached.value.issues == fresh.value.issues
        issue = cached.value.issues[0]
        assert issue.file == str(path) and issue.path == "controller.rate_hz" and issue.line
    assert len(list(cache_dir().glob("*.pickle"))) == 1  # only the good one
    # an override that breaks it, and a URDF that loses a link the spec names
    with pytest.raises(SpecError) as cached:
        load_spec_cached(path.with_name("missing.yaml"))
    with pytest.raises(SpecError) as fresh:
        load_spec(path.with_name("missing.yaml"))
    assert cached.value.issues == fresh.value.issues
    path.write_text(good)
    spec = load_spec_cached(path)
    urdf = spec.urdf_path
    urdf.write_text(urdf.read_text().replace(spec.robot.torso, "no_such_torso"))
    with pytest.raises(SpecError) as cached:
        load_spec_cached(path)
    with pytest.raises(SpecError) as fresh:
        load_spec(path)
    assert cached.value.issues == fresh.value.issues
    assert any(i.path == "robot.torso" for i in cached.value.issues)


def test_a_broken_entry_or_an_unwritable_cache_only_validates_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen = _validations(monkeypatch)
    load_spec_cached(PR2)
    (entry,) = cache_dir().glob("*.pickle")
    entry.write_bytes(entry.read_bytes()[:100])  # truncated
    _same(load_spec_cached(PR2), load_spec(PR2))
    assert len(seen) == 3  # the cached load validated again (and the reference load)
    seen.clear()
    load_spec_cached(PR2)  # the entry was replaced
    assert not seen
    blocked = tmp_path / "blocked"
    blocked.write_text("a file where the cache folder would be")
    monkeypatch.setenv("VKCTASK_CACHE_DIR", str(blocked))
    _same(load_spec_cached(PR2), load_spec(PR2))


def test_the_inputs_are_every_file_a_load_reads(tmp_path: Path) -> None:
    """Every file that loading a spec opens, beside the spec file and Python's own modules, is
    one of :func:`inputs` (so an entry records all of them): traced with an audit hook in a
    fresh process, for pr2_fig5 and for a CSV wrench scenario.
    """
    csv = tmp_path / "push.csv"
    csv.write_text("t,fx,fy,fz,tx,ty,tz\n0,0,0,0,0,0,0\n1,5,0,0,0,0,0\n")
    code = textwrap.dedent(
        f"""
        import sys
        from pathlib import Path
        from vkctask.spec import load_spec
        from vkctask.spec.cache import inputs
        cases = ([], ["simulation.wrench={{type: csv, path: {csv}}}"])
        for overrides in cases:  # every module a load imports, imported
            load_spec({str(PR2)!r}, overrides)
        opened = []
        def hook(event, args):
            if event == "open" and isinstance(args[0], (str, Path)):
                opened.append(str(Path(args[0]).resolve()))
        sys.addaudithook(hook)
        for overrides in cases:
            spec = load_spec({str(PR2)!r}, overrides)
            read = {{p for p in opened if not p.endswith((".py", ".pyc", ".so"))}}
            read.discard(str(Path({str(PR2)!r}).resolve()))
            known = {{str(p.resolve()) for p in inputs(spec)}}
            print(sorted(read - known), len(read & known))
            opened.clear()
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"},
    )
    lines = out.stdout.split("\n")
    assert lines[0] == "[] 1"  # the URDF, and nothing else
    assert lines[1] == "[] 2"  # the URDF and the CSV file
