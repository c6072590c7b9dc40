"""``docs/results.md``: the paper's claims (Figs. 3–5) against a study's measured numbers.

Generated, never edited: ``python -m vkctask.plot.results SWEEP -o docs/results.md`` reads a
folder written by ``vkc sweep studies/paper_evidence.yaml`` (``study.json``, every run's
metrics file and log) and writes the page and its figures (``docs/results/*.png``). Every
number in a table is printed beside the first 8 hex digits of the SHA-256 hash of the resolved
spec of the run it comes from (the hash in the run's log metadata and metrics file), so it can
be traced to one run and repeated with ``vkc run SPEC --set ...`` (the overrides are listed).

Each claim gets the paper's wording, the measured comparison (how many of the study's
conditions agree, computed here from the numbers in the tables) and a verdict: **holds** when
every condition agrees, **partly** when some do, **does not hold** when none does, **not
measured** when the study lacks the runs. The verdicts are rules over the numbers, written
below with each table; the prose around them states what the rules compare, not what they
found. The labels of the study's ``reading`` axis (``vkc``, ``ms``, ...) are the vocabulary of
this module: :data:`READINGS` says what each one is.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from vkctask import __version__
from vkctask.errors import VkcError
from vkctask.expect import LogSeries
from vkctask.study.sweep import STUDY_NAME
from vkctask.study.worker import FINISHED, RunRecord, read_record

#: What each label of the study's ``reading`` axis is (``studies/paper_evidence.yaml``).
READINGS: dict[str, str] = {
    "vkc": "Algorithm 1 (Tables I–II), arm manipulability weight 0.01, coordination gain 1",
    "vkc_w10": "Algorithm 1, arm manipulability weight 10",
    "vkc_k0": "Algorithm 1, coordination gain k = 0 (Eq. (8) as printed)",
    "ms": "master-slave, one QP (Table III), closed loop soft (slack weight 1000), weight 0.01",
    "ms_w10": "master-slave, one QP, arm manipulability weight 10",
    "ms_hard": "master-slave, one QP, closed loop hard (no slack, as VKC's)",
    "strict": "master-slave read strictly: (q̇s, q̇1) with (6), then q̇2 alone with (2)–(3)",
    "strict_w10": "strict master-slave, arm manipulability weight 10",
    "switch10": "one run: VKC until 10 s, then master-slave (one QP) — Fig. 4's caption",
    "switch5": "one run: VKC until 5 s, then master-slave",
    "switch15": "one run: VKC until 15 s, then master-slave",
}
#: The runs of the study's ``combinations`` (no axis values), by spec file stem.
FIG5_SPEC = "pr2_fig5"
#: Page and figure names.
FIGURES = ("fig4_cv", "fig4_series", "fig3_twists", "switch")


@dataclass
class Run:
    """One finished run of the study."""

    name: str
    cells: dict[str, str]
    spec: str
    overrides: list[str]
    hash: str
    metrics: dict[str, float]
    log: Path

    def metric(self, key: str) -> float:
        """A metric of the run (NaN if it did not report it)."""
        v = self.metrics.get(key)
        return math.nan if v is None else float(v)

    @property
    def short(self) -> str:
        """The run's spec hash, shortened (8 hex digits)."""
        return self.hash[:8]


@dataclass
class Evidence:
    """A study folder's finished runs, by their axis values."""

    path: Path
    name: str
    labels: dict[str, list[str]]
    runs: list[Run] = field(default_factory=list)
    unfinished: list[str] = field(default_factory=list)

    def find(self, **cells: str) -> Run | None:
        """The run with these axis labels (``None``: not in the study or not finished)."""
        for r in self.runs:
            if all(r.cells.get(k) == v for k, v in cells.items()):
                return r
        return None

    def readings(self) -> list[str]:
        """The ``reading`` labels present, in study order."""
        return list(self.labels.get("reading", []))

    def conditions(self) -> list[tuple[str, str]]:
        """Every (amplitude, posture) of the study, in study order."""
        return [
            (a, p) for a in self.labels.get("amplitude", []) for p in self.labels.get("posture", [])
        ]

    def fig5(self) -> Run | None:
        """The Fig. 5 run (a combination of the study)."""
        for r in self.runs:
            if Path(r.spec).stem == FIG5_SPEC:
                return r
        return None


def read_evidence(path: str | os.PathLike[str]) -> Evidence:
    """Every finished run of the study folder ``path`` (raises :class:`VkcError`)."""
    p = Path(path)
    try:
        meta = json.loads((p / STUDY_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise VkcError(f"{p} is not a study folder ({STUDY_NAME}: {err})") from None
    ev = Evidence(p, str(meta.get("name", p.name)), dict(meta.get("labels", {})))
    records: list[RunRecord] = []
    for f in sorted((p / "runs").glob("*.json")):
        rec = read_record(f)
        if rec is not None:
            records.append(rec)
    for rec in sorted(records, key=lambda r: r.index):
        if rec.status not in FINISHED:
            ev.unfinished.append(f"{rec.name} ({rec.status}: {rec.error})")
            continue
        ev.runs.append(
            Run(
                rec.name,
                dict(rec.cells),
                rec.spec,
                list(rec.overrides),
                rec.spec_hash,
                {k: float(v) for k, v in rec.metrics.items() if v is not None},
                p / rec.log,
            )
        )
    if not ev.runs:
        raise VkcError(f"{p}: no finished run")
    return ev


# ----------------------------------------------------------------------------- formatting


def fmt(v: float) -> str:
    """A number as the page prints it: 3 significant digits (``n/a`` for NaN)."""
    if not math.isfinite(v):
        return "n/a"
    if v == 0.0:
        return "0"
    if 1e-3 <= abs(v) < 1e4:
        return f"{v:.3g}"
    return f"{v:.2e}"


def cell(run: Run | None, key: str) -> str:
    """A table cell: the value and the run's spec hash."""
    if run is None:
        return "—"
    return f"{fmt(run.metric(key))} `{run.short}`"


def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """A Markdown table."""
    out = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return [*out, ""]


@dataclass(frozen=True)
class Comparison:
    """``a`` against ``b`` on ``key`` over the study's conditions: where ``better(a, b)``."""

    a: str
    b: str
    key: str
    pairs: list[tuple[str, str, float, float]]  # amplitude, posture, a, b
    agree: int

    @property
    def n(self) -> int:
        """The number of conditions compared."""
        return len(self.pairs)

    @property
    def verdict(self) -> str:
        """``holds`` (every condition agrees), ``partly``, ``does not hold``, ``not measured``."""
        if self.n == 0:
            return "not measured"
        if self.agree == self.n:
            return "holds"
        return "does not hold" if self.agree == 0 else "partly"

    def ratio_range(self) -> str:
        """The range of ``a / b`` over the conditions."""
        r = [x / y for _, _, x, y in self.pairs if y != 0 and math.isfinite(x / y)]
        return f"{fmt(min(r))}–{fmt(max(r))}" if r else "n/a"

    def line(self, claim: str) -> str:
        """The comparison as a bullet of the page."""
        return (
            f"- {claim}: `{self.a}` vs `{self.b}` on `{self.key}` — in {self.agree} of {self.n} "
            f"conditions (ratio {self.a}/{self.b}: {self.ratio_range()}) → **{self.verdict}**"
        )


def compare(
    ev: Evidence,
    a: str,
    b: str,
    key: str,
    better: Callable[[float, float], bool] = lambda x, y: x < y,
    key_b: str | None = None,
) -> Comparison:
    """Compare two readings on a metric in every condition both have (finite values only)."""
    pairs = []
    for amp, pos in ev.conditions():
        ra, rb = (
            ev.find(reading=a, amplitude=amp, posture=pos),
            ev.find(reading=b, amplitude=amp, posture=pos),
        )
        if ra is None or rb is None:
            continue
        x, y = ra.metric(key), rb.metric(key_b or key)
        if math.isfinite(x) and math.isfinite(y):
            pairs.append((amp, pos, x, y))
    agree = sum(1 for _, _, x, y in pairs if better(x, y))
    return Comparison(a, b, key if key_b is None else f"{key} / {key_b}", pairs, agree)


def pivot(ev: Evidence, key: str, readings: Sequence[str]) -> list[str]:
    """Rows (amplitude, posture) × columns readings of one metric, with hashes."""
    present = [r for r in readings if r in ev.readings()]
    rows = []
    for amp, pos in ev.conditions():
        rows.append(
            [amp, pos]
            + [cell(ev.find(reading=r, amplitude=amp, posture=pos), key) for r in present]
        )
    return table(["amplitude [N]", "posture", *[f"`{r}`" for r in present]], rows)


# ----------------------------------------------------------------------------- figures


def _save(fig: Figure, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)


def figure_cv(ev: Evidence, path: Path, readings: Sequence[str]) -> bool:
    """The CV of (12) over the run against the amplitude, one line per reading, a panel per
    posture.
    """
    postures = ev.labels.get("posture", [])
    amps = ev.labels.get("amplitude", [])
    present = [r for r in readings if r in ev.readings()]
    if not postures or not amps or not present:
        return False
    fig = Figure(figsize=(4.0 * len(postures), 3.2), layout="constrained")
    axes = fig.subplots(1, len(postures), squeeze=False)[0]
    for ax, pos in zip(axes, postures, strict=True):
        for r in present:
            ys = [
                (run.metric("dual_arm_manipulability.cv") if run else math.nan)
                for run in (ev.find(reading=r, amplitude=a, posture=pos) for a in amps)
            ]
            ax.plot([float(a) for a in amps], ys, marker="o", label=r)
        ax.set_title(f"posture {pos}")
        ax.set_xlabel("wrench amplitude [N, N·m]")
        ax.set_ylabel("CV of (12) over the run")
        ax.grid(alpha=0.3)
    axes[-1].legend(fontsize=7)
    _save(fig, path)
    return True


def _series(run: Run, names: Sequence[str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    log = LogSeries.open(str(run.log))
    out = {}
    for n in names:
        s = log.get(n)
        if s is not None:
            out[n] = (s.t, s.values)
    return out


def figure_series(ev: Evidence, path: Path, a: str, b: str, posture: str) -> bool:
    """Fig. 4's layout: per amplitude (rows), γ_m of each arm (left) and γ_dm (right), for
    readings ``a`` (solid) and ``b`` (dashed).
    """
    amps = [
        x
        for x in ev.labels.get("amplitude", [])
        if ev.find(reading=a, amplitude=x, posture=posture)
    ]
    if not amps or ev.find(reading=b, posture=posture) is None:
        return False
    fig = Figure(figsize=(9.0, 2.4 * len(amps)), layout="constrained")
    axes = fig.subplots(len(amps), 2, squeeze=False)
    for row, amp in enumerate(amps):
        for label, style in ((a, "-"), (b, "--")):
            run = ev.find(reading=label, amplitude=amp, posture=posture)
            if run is None:
                continue
            s = _series(
                run, ["manipulability.right", "manipulability.left", "dual_arm_manipulability"]
            )
            for arm in ("right", "left"):
                if f"manipulability.{arm}" in s:
                    t, v = s[f"manipulability.{arm}"]
                    axes[row, 0].plot(t, v, style, lw=1, label=f"{label} {arm}")
            if "dual_arm_manipulability" in s:
                t, v = s["dual_arm_manipulability"]
                axes[row, 1].plot(t, v, style, lw=1, label=label)
        axes[row, 0].set_ylabel(f"{amp} N: γ_m (9)")
        axes[row, 1].set_ylabel("γ_dm (12)")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=7)
    axes[0, 1].legend(fontsize=7)
    _save(fig, path)
    return True


def figure_twists(
    ev: Evidence, path: Path, readings: Sequence[str], amp: str, posture: str
) -> bool:
    """Fig. 3's quantity: ‖J_1 q̇_1‖ and ‖J_2 q̇_2‖ over time, with the twist and tool-origin
    velocity differences, one panel per reading.
    """
    runs: list[tuple[str, Run]] = []
    for r in readings:
        found = ev.find(reading=r, amplitude=amp, posture=posture)
        if found is not None:
            runs.append((r, found))
    if not runs:
        return False
    fig = Figure(figsize=(4.2 * len(runs), 3.2), layout="constrained")
    axes = fig.subplots(1, len(runs), squeeze=False)[0]
    names = [
        "twist_norm.right",
        "twist_norm.left",
        "twist_difference_norm",
        "tool_velocity_difference_norm",
    ]
    for ax, (r, run) in zip(axes, runs, strict=True):
        s = _series(run, names)
        for n in names:
            if n in s:
                ax.plot(*s[n], lw=1, label=n)
        ax.set_title(f"{r}, {amp} N, {posture}")
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=6)
    _save(fig, path)
    return True


def figure_switch(ev: Evidence, path: Path, label: str, posture: str) -> bool:
    """The switch runs: γ_dm over time per amplitude, the switch as a vertical line."""
    runs = [
        ev.find(reading=label, amplitude=a, posture=posture) for a in ev.labels.get("amplitude", [])
    ]
    runs_ok = [r for r in runs if r is not None]
    if not runs_ok:
        return False
    fig = Figure(figsize=(7.0, 3.2), layout="constrained")
    ax = fig.subplots()
    for run in runs_ok:
        s = _series(run, ["dual_arm_manipulability"])
        if "dual_arm_manipulability" in s:
            ax.plot(*s["dual_arm_manipulability"], lw=1, label=f"{run.cells.get('amplitude')} N")
        for t, _ in _phase_starts(run)[1:]:
            ax.axvline(t, color="tab:blue", lw=1.5)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("γ_dm (12)")
    ax.set_title(f"{label}, posture {posture} (blue: the switch to master-slave)")
    ax.legend(fontsize=7)
    _save(fig, path)
    return True


def _phase_starts(run: Run) -> list[tuple[float, str]]:
    from vkctask.log import LogReader
    from vkctask.plot.data import phase_switches

    return [(0.0, ""), *phase_switches(LogReader(str(run.log)))]


# ----------------------------------------------------------------------------- the page


def _claims_fig4(ev: Evidence) -> tuple[list[str], list[Comparison]]:
    lines: list[str] = []
    comps = []
    lower = "lower CV of (12) (steadier)"
    for a, b in (("vkc", "ms"), ("vkc", "ms_hard"), ("vkc", "strict"), ("vkc_w10", "ms_w10")):
        c = compare(ev, a, b, "dual_arm_manipulability.cv")
        comps.append(c)
        lines.append(c.line(f"{lower} over the run"))
        c = compare(ev, a, b, "dual_arm_manipulability.period_cv.mean")
        comps.append(c)
        lines.append(c.line(f"{lower}, mean over the wrench's periods"))
    c = compare(ev, "vkc", "ms", "manipulability_gap.mean")
    comps.append(c)
    lines.append(c.line("a bigger overlap of the arms' (9) (smaller |γ1−γ2|/(γ1+γ2))"))
    c = compare(ev, "vkc", "ms", "dual_arm_ratio.mean", better=lambda x, y: x > y)
    comps.append(c)
    lines.append(c.line("a bigger overlap of the ellipsoids (larger γ_dm/min(γ1, γ2))"))
    return lines, comps


def render(ev: Evidence, out: Path, fig_dir: Path, *, command: str) -> str:
    """The page's Markdown (and its figures, written to ``fig_dir``)."""
    rel = os.path.relpath(fig_dir, out.parent)
    L: list[str] = []
    L += [
        "# Results: the paper's claims, measured",
        "",
        f"<!-- generated by `{command}`; do not edit -->",
        "",
        f"Generated by `{command}` from the study folder `{ev.path.name}` (study "
        f"`{ev.name}`, `studies/paper_evidence.yaml`) with vkctask {__version__}: "
        f"{len(ev.runs)} finished runs"
        + (f", {len(ev.unfinished)} not finished (listed at the end)" if ev.unfinished else "")
        + ". Every number is followed by the first 8 hex digits of its run's spec hash "
        "(the SHA-256 of the resolved spec, in the run's log metadata and metrics file); "
        "the run list at the end maps each hash to its run, spec file and overrides.",
        "",
        "Verdicts are rules over the tables' numbers: **holds** when every condition "
        "(amplitude × posture) agrees with the paper, **partly** when some do, **does not "
        "hold** when none does.",
        "",
        "## The conditions",
        "",
    ]
    L += table(
        ["reading", "what it is"],
        [[f"`{r}`", READINGS.get(r, "(not described)")] for r in ev.readings()],
    )
    L += [
        "Amplitudes: "
        + ", ".join(f"{a} N" for a in ev.labels.get("amplitude", []))
        + " (the six-axis sine wrench of the Fig. 4 specs; the per-period CV takes each of its "
        "full periods). Postures: "
        + ", ".join(f"`{p}`" for p in ev.labels.get("posture", []))
        + " (the overrides are in the run list).",
        "",
    ]
    # ---- Fig. 4
    lines, _ = _claims_fig4(ev)
    L += [
        "## Fig. 4: dual-arm manipulability (12)",
        "",
        "**Claim** (Sec. V-B.1, Fig. 4): the proposed method is better noise-resistant: its "
        "dual-arm manipulability (12) does not vary over time as much as the master-slave "
        "method's, because the manipulability ellipsoids (9) of its two arms overlap more.",
        "",
        "**Measured** (each line: in how many conditions the first reading does better):",
        "",
        *lines,
        "",
        "CV of (12) over the run:",
        "",
    ]
    all_r = ev.readings()
    L += pivot(ev, "dual_arm_manipulability.cv", [r for r in all_r if not r.startswith("switch")])
    L += ["CV of (12), mean over the full periods of the wrench:", ""]
    L += pivot(
        ev,
        "dual_arm_manipulability.period_cv.mean",
        [r for r in all_r if not r.startswith("switch")],
    )
    L += ["|γ1 − γ2| / (γ1 + γ2), mean over the run (0: the arms equally manipulable):", ""]
    L += pivot(ev, "manipulability_gap.mean", [r for r in all_r if not r.startswith("switch")])
    L += ["γ_dm / min(γ1, γ2), mean over the run (1: the smaller ellipsoid inside the other):", ""]
    L += pivot(ev, "dual_arm_ratio.mean", [r for r in all_r if not r.startswith("switch")])
    if figure_cv(
        ev, fig_dir / "fig4_cv.png", ["vkc", "ms", "ms_hard", "strict", "vkc_w10", "ms_w10"]
    ):
        L += [f"![CV of (12) against the amplitude]({rel}/fig4_cv.png)", ""]
    if figure_series(ev, fig_dir / "fig4_series.png", "vkc", "ms", "home"):
        L += [
            f"![Fig. 4 layout: γ_m of each arm and γ_dm, vkc (solid) and ms (dashed)]"
            f"({rel}/fig4_series.png)",
            "",
        ]
    # ---- the switch
    switch = [r for r in all_r if r.startswith("switch")]
    if switch:
        L += [
            "### One run that switches (Fig. 4's caption)",
            "",
            'The caption: "the blue line indicates that we switch from the proposed method '
            'to the master-slave method". Per switch run, the CV of (12) per wrench period '
            "(mean) before the switch (VKC) and after it (master-slave), in the same run:",
            "",
        ]
        rows, agree, n = [], 0, 0
        for r in switch:
            for amp, pos in ev.conditions():
                run = ev.find(reading=r, amplitude=amp, posture=pos)
                if run is None:
                    continue
                before = run.metric("phase.vkc.dual_arm_manipulability.period_cv.mean")
                after = run.metric("phase.master_slave.dual_arm_manipulability.period_cv.mean")
                cvb = run.metric("phase.vkc.dual_arm_manipulability.cv")
                cva = run.metric("phase.master_slave.dual_arm_manipulability.cv")
                if math.isfinite(before) and math.isfinite(after):
                    n += 1
                    agree += before < after
                rows.append(
                    [
                        f"`{r}`",
                        amp,
                        pos,
                        fmt(before),
                        fmt(after),
                        fmt(cvb),
                        fmt(cva),
                        f"`{run.short}`",
                    ]
                )
        L += table(
            [
                "run",
                "amplitude",
                "posture",
                "VKC per-period CV",
                "MS per-period CV",
                "VKC CV",
                "MS CV",
                "spec",
            ],
            rows,
        )
        verdict = (
            "not measured"
            if n == 0
            else "holds"
            if agree == n
            else "does not hold"
            if agree == 0
            else "partly"
        )
        L += [
            f"- (12) steadier before the switch than after it (per-period CV): in {agree} of {n} "
            f"switch runs → **{verdict}**",
            "",
        ]
        if figure_switch(ev, fig_dir / "switch.png", switch[0], "home"):
            L += [f"![γ_dm of a switch run]({rel}/switch.png)", ""]
    # ---- Fig. 3
    L += [
        "## Fig. 3: the arms' twists under master-slave",
        "",
        "**Claim** (Sec. III-B, Fig. 3): under the master-slave method ‖J1 q̇1‖ and ‖J2 q̇2‖ "
        "differ over time (the two arms' end-effector twists are not the same), which the VKC's "
        "coordination constraint (8) prevents.",
        "",
        "**Measured**:",
        "",
    ]
    c1 = compare(ev, "vkc", "ms", "twist_difference_norm.mean")
    c2 = compare(ev, "vkc", "ms_hard", "twist_difference_norm.mean")
    c3 = compare(ev, "ms_hard", "ms", "twist_difference_norm.mean")
    c4 = compare(ev, "vkc", "ms", "tool_velocity_difference_norm.mean")
    L += [
        c1.line("a smaller twist difference ‖J1q̇1 − J2q̇2‖"),
        c2.line("a smaller twist difference than master-slave with a hard closed loop"),
        c3.line("the hard closed loop alone makes master-slave's twist difference smaller"),
        c4.line("a smaller tool-origin velocity difference ‖ṫ1 − ṫ2‖"),
        "",
        "‖J1 q̇1 − J2 q̇2‖, mean over the run [m/s, rad/s mixed as the paper's norm]:",
        "",
    ]
    f3 = [r for r in ("vkc", "vkc_k0", "ms", "ms_hard", "strict") if r in all_r]
    L += pivot(ev, "twist_difference_norm.mean", f3)
    L += ["‖ṫ1 − ṫ2‖ (tool origins), mean over the run [m/s]:", ""]
    L += pivot(ev, "tool_velocity_difference_norm.mean", f3)
    if figure_twists(
        ev, fig_dir / "fig3_twists.png", ["ms", "ms_hard", "vkc"], _first(ev, "amplitude"), "home"
    ):
        L += [f"![Fig. 3: twist norms]({rel}/fig3_twists.png)", ""]
    # ---- strict master-slave and drift
    L += [
        "## The two readings of master-slave, and the VKC's drift",
        "",
        "`ms` is Table III as one QP whose closed-loop rows move both arms; `strict` is Sec. "
        "III-C read literally (the slave alone keeps the grasp). The closed-loop translation "
        "error (max over the run, m) and the fallbacks (solver failures) of each:",
        "",
    ]
    L += pivot(
        ev,
        "closed_loop.translation_error.max",
        [r for r in ("vkc", "ms", "ms_hard", "strict", "strict_w10") if r in all_r],
    )
    L += pivot(
        ev, "fallbacks", [r for r in ("vkc", "ms", "ms_hard", "strict", "strict_w10") if r in all_r]
    )
    c5 = compare(ev, "ms", "strict", "closed_loop.translation_error.max")
    L += [c5.line("one QP keeps the grasp better than the strict reading"), ""]
    L += [
        "VKC drift: the largest distance of a tool frame from where the VKC puts it (max over "
        "the run, m); gain 1 (`vkc`) against the paper's k = 0 (`vkc_k0`):",
        "",
    ]
    L += pivot(
        ev, "vkc_drift.translation.max", [r for r in ("vkc", "vkc_k0", "vkc_w10") if r in all_r]
    )
    c6 = compare(ev, "vkc", "vkc_k0", "vkc_drift.translation.max")
    L += [c6.line("the coordination gain bounds the drift"), ""]
    # ---- Fig. 5
    L += _fig5(ev)
    # ---- runs
    L += ["## The runs", ""]
    rows = [
        [
            f"`{r.short}`",
            r.name,
            f"`{_spec_name(r.spec)}`",
            "<br>".join(f"`{o}`" for o in r.overrides) or "—",
        ]
        for r in ev.runs
    ]
    L += table(["spec hash", "run", "spec", "overrides"], rows)
    if ev.unfinished:
        L += ["Not finished:", "", *[f"- {u}" for u in ev.unfinished], ""]
    return "\n".join(L).rstrip() + "\n"


def _spec_name(spec: str) -> str:
    """A run's spec file as the repository names it (``specs/<file>``), wherever it ran."""
    p = Path(spec)
    return f"{p.parent.name}/{p.name}" if p.parent.name else p.name


def _first(ev: Evidence, column: str) -> str:
    labels = ev.labels.get(column, [])
    return labels[0] if labels else ""


def _fig5(ev: Evidence) -> list[str]:
    run = ev.fig5()
    L = [
        "## Fig. 5: several constraints at once",
        "",
        "**Claim** (Sec. V-B.2, Fig. 5): starting with the base too close to the obstacle and a "
        "tool frame too high, the obstacle constraint (10) and the height constraint (11) "
        "become satisfied over time, the slack costs ‖w_i ν_i‖² go to zero, and χ̇ stays small "
        "while the robot follows the sine wrench.",
        "",
    ]
    if run is None:
        return [*L, "**Not measured**: the study has no Fig. 5 run.", ""]
    keys = sorted(
        k
        for k in run.metrics
        if k.startswith("constraint.")
        and k.endswith(("final_violation", "max_violation", "final_slack_cost"))
    )
    rows = [[f"`{k}`", f"{fmt(run.metric(k))} `{run.short}`"] for k in keys]
    rows += [
        [f"`{k}`", f"{fmt(run.metric(k))} `{run.short}`"]
        for k in ("chi_dot_norm.max", "chi_dot_norm.mean", "fallbacks")
    ]
    L += table(["metric", "value"], rows)
    finals = {k: run.metric(k) for k in keys if k.endswith("final_violation")}
    costs = {k: run.metric(k) for k in keys if k.endswith("final_slack_cost")}
    ok_v = [k for k, v in finals.items() if v <= 1e-3]
    ok_c = [k for k, v in costs.items() if v <= 1e-6]
    n_ok = (len(ok_v) == len(finals)) + (len(ok_c) == len(costs))
    verdict = "holds" if n_ok == 2 else "partly" if n_ok == 1 or ok_v or ok_c else "does not hold"
    L += [
        f"- every constraint satisfied at the end (final violation ≤ 1e-3 in its units): "
        f"{len(ok_v)} of {len(finals)}; every final slack cost ≤ 1e-6: {len(ok_c)} of {len(costs)} "
        f"→ **{verdict}**",
        f"- ‖χ̇‖: max {fmt(run.metric('chi_dot_norm.max'))}, "
        f"mean {fmt(run.metric('chi_dot_norm.mean'))} (`{run.short}`)",
        "",
    ]
    return L


def write_results(
    sweep: str | os.PathLike[str],
    out: str | os.PathLike[str],
    fig_dir: str | os.PathLike[str] | None = None,
    *,
    command: str | None = None,
) -> Path:
    """Write the page ``out`` (and its figures, default ``<out's folder>/results/``) from the
    study folder ``sweep``; returns the page's path.
    """
    ev = read_evidence(sweep)
    page = Path(out)
    figs = Path(fig_dir) if fig_dir is not None else page.parent / "results"
    cmd = command or f"python -m vkctask.plot.results {Path(sweep).name} -o {page.name}"
    text = render(ev, page, figs, command=cmd)
    page.parent.mkdir(parents=True, exist_ok=True)
    page.write_text(text, encoding="utf-8")
    return page


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m vkctask.plot.results SWEEP [-o docs/results.md]``."""
    ap = argparse.ArgumentParser(
        prog="python -m vkctask.plot.results", description=__doc__.split("\n")[0]
    )
    ap.add_argument("sweep", help="the folder `vkc sweep studies/paper_evidence.yaml` wrote")
    ap.add_argument(
        "-o", "--out", default="docs/results.md", help="the page (default docs/results.md)"
    )
    ap.add_argument(
        "--figures", default=None, help="figure folder (default: results/ beside the page)"
    )
    args = ap.parse_args(argv)
    try:
        page = write_results(
            args.sweep,
            args.out,
            args.figures,
            command=f"python -m vkctask.plot.results {args.sweep} -o {args.out}",
        )
    except VkcError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    print(f"wrote {page}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
