"""Loading a study file (or the one-line ``--grid`` form) into a validated :class:`Study`.

The YAML is read by the spec loader's positioned composer, pydantic's errors become the same
located :class:`~vkctask.errors.SpecIssue` lines as a spec's, and the checks below add what
pydantic cannot see: override paths that do not parse, axis names that clash, labels that do
not match their values, spec files that do not exist, repeats without seeds. Options given on
the command line (``--grid``, ``--zip``, ``--set``) are merged into the data before validation
and their issues are located at the option (``<--grid PATH=[...]>``).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from vkctask.errors import SpecError, SpecIssue
from vkctask.schema.base import did_you_mean
from vkctask.spec.messages import issues_from_validation
from vkctask.spec.overrides import parse_path
from vkctask.spec.source import SourceMap
from vkctask.spec.yaml_text import compose, parse_value
from vkctask.study.labels import value_label
from vkctask.study.models import (
    RESERVED_COLUMNS,
    Bundle,
    BundleAxis,
    Combination,
    KeyAxis,
    SeedSpec,
    Study,
    ZipAxes,
    axis_kind,
)

#: Top-level keys that make a YAML file a spec rather than a study.
_SPEC_KEYS = ("robot", "controller")


@dataclass(frozen=True)
class LoadedStudy:
    """A validated study and where its relative spec paths are anchored."""

    study: Study
    name: str
    root: Path
    file: str

    def resolve(self, spec: str) -> Path:
        """A spec path of the study, made absolute against the study file's folder."""
        p = Path(spec)
        return (p if p.is_absolute() else self.root / p).resolve()


def is_study_file(path: str | Path) -> bool:
    """True if ``path`` holds a study (a mapping without a spec's ``robot``/``controller``)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return False
    data, _, issues = compose(text, str(path))
    return not issues and isinstance(data, dict) and not any(k in data for k in _SPEC_KEYS)


def _cli_axis(text: str, label: str) -> tuple[dict[str, Any] | None, list[SpecIssue]]:
    if "=" not in text:
        return None, [
            SpecIssue(label, "", "expected PATH=[V1,V2,...], e.g. controller.rate_hz=[100,200]")
        ]
    raw_path, raw_value = text.split("=", 1)
    value, issues = parse_value(raw_value, label)
    if issues:
        return None, issues
    if not isinstance(value, list) or not value:
        return None, [
            SpecIssue(label, raw_path.strip(), "values must be a non-empty YAML list, e.g. [1,2,3]")
        ]
    return {"path": raw_path.strip(), "values": value}, []


@dataclass(frozen=True)
class CliOptions:
    """What the command line adds to a study: axes, overrides, repeats, seeds, metrics."""

    grids: Sequence[str] = ()
    zips: Sequence[str] = ()
    sets: Sequence[str] = ()
    repeats: int | None = None
    seed_paths: Sequence[str] = ()
    metrics: Sequence[str] = ()


def _merge_cli(data: dict[str, Any], smap: SourceMap, cli: CliOptions) -> list[SpecIssue]:
    issues: list[SpecIssue] = []
    grids, zips, sets = cli.grids, cli.zips, cli.sets
    if cli.repeats is not None:
        data["repeats"] = cli.repeats
        smap.overrides[("repeats",)] = f"<--repeats {cli.repeats}>"
    if cli.seed_paths:
        old = data.get("seed")
        seed: dict[str, Any] = old if isinstance(old, dict) else {}
        data["seed"] = {**seed, "paths": list(cli.seed_paths)}
        smap.overrides[("seed", "paths")] = (
            "<--seed-path " + " --seed-path ".join(cli.seed_paths) + ">"
        )
    if cli.metrics:
        data["metrics"] = list(cli.metrics)
        smap.overrides[("metrics",)] = "<--metric " + " --metric ".join(cli.metrics) + ">"
    axes = data.setdefault("axes", [])
    if not isinstance(axes, list):
        return issues  # pydantic reports it
    for text in grids:
        label = f"<--grid {text}>"
        axis, problems = _cli_axis(text, label)
        issues.extend(problems)
        if axis is not None:
            smap.overrides[("axes", len(axes))] = label
            axes.append(axis)
    zipped = []
    for text in zips:
        axis, problems = _cli_axis(text, f"<--zip {text}>")
        issues.extend(problems)
        if axis is not None:
            zipped.append(axis)
    if zipped:
        smap.overrides[("axes", len(axes))] = "<--zip " + " --zip ".join(zips) + ">"
        axes.append({"zip": zipped} if len(zipped) > 1 else zipped[0])
    base = data.setdefault("set", {})
    if not isinstance(base, dict):
        return issues
    for text in sets:
        label = f"<--set {text}>"
        if "=" not in text:
            issues.append(SpecIssue(label, "", "expected PATH=VALUE, e.g. controller.rate_hz=100"))
            continue
        raw_path, raw_value = text.split("=", 1)
        value, problems = parse_value(raw_value, label)
        issues.extend(problems)
        if not problems:
            base[raw_path.strip()] = value
            smap.overrides[("set", raw_path.strip())] = label
    return issues


def _simple_axes(study: Study) -> list[tuple[tuple[str | int, ...], KeyAxis | BundleAxis]]:
    out: list[tuple[tuple[str | int, ...], KeyAxis | BundleAxis]] = []
    for i, entry in enumerate(study.axes):
        if isinstance(entry, ZipAxes):
            out.extend((("axes", i, "zip", j), a) for j, a in enumerate(entry.zip))
        else:
            out.append((("axes", i), entry))
    return out


def _check(loaded: LoadedStudy, smap: SourceMap) -> list[SpecIssue]:
    study = loaded.study
    issues: list[SpecIssue] = []

    def bad_path(where: tuple[str | int, ...], text: str, *, at_key: bool = False) -> None:
        if parse_path(text) is None:
            msg = (
                f"malformed key path `{text}`; use keys and [index], e.g. controller.stages[0].name"
            )
            issues.append(smap.issue(where, msg, at_key=at_key))

    def check_spec(where: tuple[str | int, ...], spec: str | None) -> None:
        if spec is not None and not loaded.resolve(spec).is_file():
            issues.append(smap.issue(where, f"spec file not found: {loaded.resolve(spec)}"))

    def check_set(where: tuple[str | int, ...], mapping: dict[str, Any]) -> None:
        for key in mapping:
            bad_path((*where, key), key, at_key=True)

    check_spec(("spec",), study.spec)
    check_set(("set",), study.set)
    columns: dict[str, tuple[str | int, ...]] = {}
    every_value_has_spec = False
    for where, axis in _simple_axes(study):
        col = axis.column
        name_at = (
            (*where, "name") if isinstance(axis, BundleAxis) or axis.name else (*where, "path")
        )
        if col in RESERVED_COLUMNS:
            issues.append(
                smap.issue(
                    name_at, f"axis name `{col}` is a summary column; give the axis a `name`"
                )
            )
        elif col in columns:
            issues.append(
                smap.issue(name_at, f"two axes are named `{col}`; give one of them a `name`")
            )
        columns.setdefault(col, where)
        if isinstance(axis, KeyAxis):
            bad_path((*where, "path"), axis.path)
            if axis.labels is not None and len(axis.labels) != len(axis.values):
                issues.append(
                    smap.issue(
                        (*where, "labels"),
                        f"needs one label per value ({len(axis.values)}), got {len(axis.labels)}",
                    )
                )
                continue
            labels = axis.labels or [value_label(v) for v in axis.values]
        else:
            for j, bundle in enumerate(axis.values):
                check_set((*where, "values", j, "set"), bundle.set)
                check_spec((*where, "values", j, "spec"), bundle.spec)
            labels = [b.label for b in axis.values]
            every_value_has_spec |= all(b.spec is not None for b in axis.values)
        seen: dict[str, int] = {}
        for j, lab in enumerate(labels):
            if lab in seen:
                issues.append(
                    smap.issue(
                        (*where, "values", j),
                        f"value {j + 1} has the same label `{lab}` as value {seen[lab] + 1}; "
                        "runs would get the same name (give the axis `labels`)",
                    )
                )
            seen.setdefault(lab, j)
    for i, combo in enumerate(study.combinations):
        check_set(("combinations", i, "set"), combo.set)
        check_spec(("combinations", i, "spec"), combo.spec)
    if study.spec is None:
        grid_needs = bool(study.axes) or not study.combinations
        if (grid_needs and not every_value_has_spec) or any(
            c.spec is None for c in study.combinations
        ):
            issues.append(smap.issue((), "missing required key `spec` (the base spec file)"))
    if study.repeats > 1 and study.seed is None:
        issues.append(
            smap.issue(
                ("repeats",),
                "repeats need `seed: {paths: [...]}` (where each run's seed goes); "
                "without it every repeat is the same run",
            )
        )
    if study.seed is not None:
        for j, p in enumerate(study.seed.paths):
            bad_path(("seed", "paths", j), p)
        for j, col in enumerate(study.seed.vary_with or []):
            if col not in columns:
                hint = did_you_mean(col, columns)
                issues.append(smap.issue(("seed", "vary_with", j), f"no axis `{col}`{hint}"))
    return issues


def _model_for(path: tuple[str | int, ...], data: Any) -> type[BaseModel] | None:
    """The study model whose mapping sits at ``path`` of ``data`` (axes by their keys)."""
    model: type[BaseModel] | None = Study
    node = data
    for i, part in enumerate(path):
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            return None
        parent = path[i - 1] if i else None
        if isinstance(part, int):
            if parent in ("axes", "zip"):
                kind = axis_kind(node)
                model = ZipAxes if kind == "zip" else KeyAxis if kind == "key" else BundleAxis
            elif parent == "combinations":
                model = Combination
            elif parent == "values" and model is BundleAxis:
                model = Bundle
            else:
                model = None
        elif part == "seed" and model is Study:
            model = SeedSpec
        elif part not in ("axes", "zip", "values", "combinations"):
            model = None
    return model


def _hint_unknown_keys(issues: list[SpecIssue], data: Any) -> list[SpecIssue]:
    """Add "did you mean" to unknown keys in the axes (a union pydantic's messages cannot name)."""
    out = []
    for issue in issues:
        m = re.fullmatch(r"unknown key `([^`]*)`", issue.message)
        path = parse_path(issue.path) if issue.path else None
        model = _model_for(path[:-1], data) if m and path else None
        if m and model is not None:
            keys = [f.alias or n for n, f in model.model_fields.items()]
            issue = replace(issue, message=issue.message + did_you_mean(m.group(1), keys))
        out.append(issue)
    return out


def _validate(data: Any, smap: SourceMap, root: Path, file: str, default_name: str) -> LoadedStudy:
    try:
        study = Study.model_validate(data)
    except ValidationError as exc:
        issues = issues_from_validation(exc, data, smap, Study)
        raise SpecError(_hint_unknown_keys(issues, data)) from None
    loaded = LoadedStudy(study, study.name or default_name, root, file)
    issues = _check(loaded, smap)
    if issues:
        raise SpecError(issues)
    return loaded


def load_study(path: str | Path, cli: CliOptions | None = None) -> LoadedStudy:
    """Load and validate the study file ``path``, adding command-line axes and overrides.

    Raises :class:`SpecError` with every issue found, each located in the file (or at the
    command-line option it came from).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        reason = err.strerror or type(err).__name__
        raise SpecError([SpecIssue(str(path), "", f"cannot read study file: {reason}")]) from None
    except UnicodeDecodeError as err:
        raise SpecError([SpecIssue(str(path), "", f"not UTF-8 text (byte {err.start})")]) from None
    data, smap, issues = compose(text, str(path))
    if issues:
        raise SpecError(issues)
    if not isinstance(data, dict):
        raise SpecError([SpecIssue(str(path), "", "a study file must be a mapping of keys")])
    issues = _merge_cli(data, smap, cli or CliOptions())
    if issues:
        raise SpecError(issues)
    return _validate(data, smap, p.resolve().parent, str(path), p.stem or "study")


def study_from_spec(
    spec: str | Path, cli: CliOptions | None = None, *, name: str | None = None
) -> LoadedStudy:
    """The one-line form: a study of ``spec`` over the ``--grid``/``--zip`` axes."""
    data: dict[str, Any] = {"spec": str(spec), "axes": [], "set": {}}
    smap = SourceMap("<command line>")
    smap.overrides[("spec",)] = f"<SPEC {spec}>"
    issues = _merge_cli(data, smap, cli or CliOptions())
    if issues:
        raise SpecError(issues)
    default = f"{Path(spec).stem}_sweep" if name is None else name
    return _validate(data, smap, Path.cwd(), "<command line>", default)
