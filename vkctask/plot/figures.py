"""The figures: the paper's Figs. 3-5, a constraint dashboard, closed-loop error, solver time.

Each builder takes the runs to overlay and returns a matplotlib :class:`Figure` (created
without pyplot, so nothing global and no display is involved) and a list of warnings. With
one run, lines are named by what they show (arm, VKC coordinate, constraint); with several
(``--compare``), every line's label starts with its run's label and each run has one colour.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from vkctask.errors import LogError
from vkctask.metrics import coefficient_of_variation
from vkctask.plot.catalog import FIGURE_DESCRIPTIONS
from vkctask.plot.data import (
    ConstraintSeries,
    JointRanges,
    Run,
    constraint_series,
    joint_ranges,
    keyed_series,
    phase_switches,
    solver_series,
)
from vkctask.plot.scene import scene

TIME_LABEL = "time [s]"
_STYLES = ("-", "--", ":", "-.")
_SENSE = {"eq": "=", "le": "≤", "ge": "≥"}


def kind_unit(kind: str) -> str:
    """Unit of a constraint kind's reported value and bound, from the kind registry."""
    from vkctask.constraints.registry import kinds

    return next((k.unit for k in kinds() if k.name == kind), "task units")


Builder = Callable[[Sequence[Run]], tuple[Figure, list[str]]]
#: A builder of stills at chosen times [s] (``None``: its default times).
TimedBuilder = Callable[[Sequence[Run], Sequence[float] | None], tuple[Figure, list[str]]]


@dataclass(frozen=True)
class FigureSpec:
    """A figure ``vkc plot`` can write: its builder and the channels it needs."""

    name: str
    description: str
    needs: tuple[str, ...]
    build: Builder
    build_at: TimedBuilder | None = None


def _label(runs: Sequence[Run], run: Run, what: str) -> str:
    if len(runs) == 1:
        return what
    return f"{run.label}: {what}" if what else run.label


def _color(runs: Sequence[Run], i: int, k: int) -> str:
    # One colour per run when comparing; one colour per line otherwise.
    return f"C{i % 10}" if len(runs) > 1 else f"C{k % 10}"


def _style(runs: Sequence[Run], k: int) -> str:
    return _STYLES[k % len(_STYLES)] if len(runs) > 1 else "-"


def _finish(ax: Axes, ylabel: str, title: str, legend: bool = True) -> None:
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small", loc="best")


def _empty(ax: Axes, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.4")


def mark_phases(fig: Figure, runs: Sequence[Run]) -> None:
    """Draw each phase switch of the runs as a vertical line on every time axis of ``fig``
    (the paper's Fig. 4 marks its switch from the VKC to master-slave the same way).
    """
    switches = [(t, msg) for run in runs for t, msg in phase_switches(run.log)]
    if not switches:
        return
    timed = [ax for ax in fig.axes if ax.get_xlabel() == TIME_LABEL]
    axes = {a for ax in timed for a in ax.get_shared_x_axes().get_siblings(ax)}
    for ax in sorted(axes, key=lambda a: fig.axes.index(a)):
        for t, _ in switches:
            ax.axvline(t, color="tab:blue", linewidth=1.5, linestyle="--", alpha=0.8)
    top = min(axes, key=lambda a: fig.axes.index(a))
    for t, msg in switches:
        top.annotate(
            msg.removeprefix("phase "),
            (t, 1.0),
            xycoords=("data", "axes fraction"),
            xytext=(3, -3),
            textcoords="offset points",
            va="top",
            fontsize="small",
            color="tab:blue",
        )


# -- Fig. 3 -----------------------------------------------------------------------------------


def fig3(runs: Sequence[Run]) -> tuple[Figure, list[str]]:
    """‖J_1 q̇_1‖ and ‖J_2 q̇_2‖ over time (the paper's Fig. 3) and ‖J_1 q̇_1 − J_2 q̇_2‖."""
    fig = Figure(figsize=(9, 6.5), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    for i, run in enumerate(runs):
        t, arms, norms = keyed_series(run.log, "/metrics", "twist_norm")
        for k, arm in enumerate(arms):
            top.plot(
                t,
                norms[:, k],
                _style(runs, k),
                color=_color(runs, i, k),
                label=_label(runs, run, f"‖J q̇‖ {arm}"),
            )
        td, diff = run.log.series("/metrics", lambda m: m["twist_difference_norm"])
        bottom.plot(td, diff, color=_color(runs, i, 0), label=_label(runs, run, ""))
    _finish(
        top,
        "‖J_i q̇_i‖₂ [m/s, rad/s]",
        "End-effector twist norm of each arm (paper Fig. 3; the conflict in Eq. (5))",
    )
    _finish(
        bottom,
        "‖J₁q̇₁ − J₂q̇₂‖₂ [m/s, rad/s]",
        "Difference of the two arms' twists (zero under coordination, Eq. (8))",
        legend=len(runs) > 1,
    )
    bottom.set_xlabel(TIME_LABEL)
    return fig, []


# -- Fig. 4 -----------------------------------------------------------------------------------


def fig4(runs: Sequence[Run]) -> tuple[Figure, list[str]]:
    """γ_m of both arms, Eq. (9) (left) and the dual-arm measure, Eq. (12) (right): Fig. 4."""
    fig = Figure(figsize=(12, 4.5), layout="constrained")
    left, right = fig.subplots(1, 2, sharex=True)
    for i, run in enumerate(runs):
        t, arms, gamma = keyed_series(run.log, "/metrics", "manipulability")
        for k, arm in enumerate(arms):
            left.plot(
                t,
                gamma[:, k],
                _style(runs, k),
                color=_color(runs, i, k),
                label=_label(runs, run, f"γ_m {arm}"),
            )
        td, dual = run.log.series("/metrics", lambda m: m["dual_arm_manipulability"])
        cv = coefficient_of_variation(dual)
        spread = f"CV {cv:.3g}" if math.isfinite(cv) else "CV n/a"
        right.plot(
            td,
            dual,
            color=_color(runs, i, 0),
            label=f"{run.label} ({spread})" if len(runs) > 1 else f"γ_dm ({spread})",
        )
    _finish(left, "γ_m = √det(J Jᵀ) [m³]", "Manipulability of each arm, Eq. (9)")
    _finish(right, "γ_dm [m³]", "Dual-arm manipulability, Eq. (12)")
    left.set_xlabel(TIME_LABEL)
    right.set_xlabel(TIME_LABEL)
    fig.suptitle("Paper Fig. 4: manipulability of the two arms and of both together")
    return fig, []


# -- Fig. 5 -----------------------------------------------------------------------------------


def _constraints_of_kind(series: dict[str, ConstraintSeries], kind: str) -> list[ConstraintSeries]:
    return [c for c in series.values() if c.kind == kind]


def _plot_against_bound(
    ax: Axes, runs: Sequence[Run], i: int, run: Run, items: list[ConstraintSeries], what: str
) -> None:
    k = 0
    for c in items:
        for j in range(c.value.shape[1]):
            suffix = f"[{j}]" if c.value.shape[1] > 1 else ""
            color = _color(runs, i, k)
            ax.plot(c.t, c.value[:, j], color=color, label=_label(runs, run, f"{c.key}{suffix}"))
            if j < c.bound.shape[1]:
                ax.plot(
                    c.t,
                    c.bound[:, j],
                    "--",
                    color=color,
                    alpha=0.7,
                    label=_label(runs, run, f"bound {_SENSE.get(c.sense, c.sense)} {what}"),
                )
            k += 1


def fig5(runs: Sequence[Run]) -> tuple[Figure, list[str]]:
    """χ̇, slack costs w_i‖ν_i‖², height vs bound (11), obstacle distance vs bound (10): Fig. 5."""
    warnings: list[str] = []
    fig = Figure(figsize=(9, 11), layout="constrained")
    ax_chi, ax_slack, ax_height, ax_obst = fig.subplots(4, 1, sharex=True)
    found = {"height": False, "obstacle": False, "slack": False}
    for i, run in enumerate(runs):
        msgs = run.log.messages("/vkc")
        names = msgs[0][1].get("name", []) if msgs else []
        t, chi_dot = run.log.series("/vkc", lambda m: m["velocity"])
        chi_dot = chi_dot.reshape(len(t), -1)
        if len(runs) == 1:
            for k in range(chi_dot.shape[1]):
                name = names[k] if k < len(names) else f"χ̇[{k}]"
                ax_chi.plot(t, chi_dot[:, k], color=_color(runs, i, k), label=name)
        else:
            ax_chi.plot(
                t,
                np.linalg.norm(chi_dot, axis=1),
                color=_color(runs, i, 0),
                label=_label(runs, run, "‖χ̇‖"),
            )
        series = constraint_series(run.log)
        k = 0
        for c in series.values():
            if c.has_slack:
                found["slack"] = True
                ax_slack.plot(
                    c.t,
                    c.slack_cost,
                    _style(runs, k),
                    color=_color(runs, i, k),
                    label=_label(runs, run, c.key),
                )
                k += 1
        for kind, ax, what in (("height", ax_height, "γ_dh"), ("obstacle", ax_obst, "d")):
            items = _constraints_of_kind(series, kind)
            if items:
                found[kind] = True
                _plot_against_bound(ax, runs, i, run, items, what)
    chi_label = "‖χ̇‖ [m/s, rad/s]" if len(runs) > 1 else "χ̇ [m/s, rad/s]"
    _finish(ax_chi, chi_label, "Virtual chain velocity χ̇ (from QP1, Eq. (7))")
    _finish(ax_slack, "w‖ν‖² [cost]", "Slack costs w_i‖ν_i‖² (Tables I and II)")
    _finish(ax_height, "height [m]", "End-effector height and its bound, Eq. (11)")
    _finish(ax_obst, "clearance [m]", "Base–obstacle distance and its bound, Eq. (10)")
    ax_obst.set_xlabel(TIME_LABEL)
    for key, ax, text in (
        ("slack", ax_slack, "no constraint with a slack in /constraints"),
        ("height", ax_height, "no constraint of kind 'height' in /constraints"),
        ("obstacle", ax_obst, "no constraint of kind 'obstacle' in /constraints"),
    ):
        if not found[key]:
            _empty(ax, text)
            warnings.append(text)
    fig.suptitle("Paper Fig. 5: multiple-constraint satisfaction")
    return fig, warnings


# -- constraint dashboard ---------------------------------------------------------------------


def _band(ax: Axes, c: ConstraintSeries, color: str, rows: range) -> None:
    if c.sense not in ("le", "ge") or not np.nan_to_num(c.margin).any():
        return
    for j in rows:
        if j >= c.bound.shape[1]:
            continue
        bound = c.bound[:, j]
        other = bound - c.margin if c.sense == "le" else bound + c.margin
        ax.fill_between(c.t, bound, other, color=color, alpha=0.15, linewidth=0)


@dataclass(frozen=True)
class _Panel:
    """One dashboard panel: a constraint, or the linear/angular half of a twist task, or a
    joint_limits constraint drawn as each joint's position within its range.
    """

    key: str
    rows: range | None = None  # value rows shown (None: all)
    part: str = ""
    joints: bool = False


_TWIST_HALVES = {
    "closed_loop": ("translation", "rotation"),
}


def _panels(
    keys: list[str],
    per_run: list[dict[str, ConstraintSeries]],
    ranges: list[dict[str, JointRanges] | None],
) -> list[_Panel]:
    panels: list[_Panel] = []
    for key in keys:
        c = next(series[key] for series in per_run if key in series)
        if c.kind == "joint_limits" and all(r is not None for r in ranges):
            # Each joint within its range; a stage without position-limited joints has no
            # bounds to show, so it gets no panel.
            if any(r is not None and r.get(c.stage) and r[c.stage].names for r in ranges):
                panels.append(_Panel(key, joints=True))
            continue
        width = c.value.shape[1]
        if width and width % 6 == 0:
            # Twist tasks (admittance: 6 rows; coordination: 6 per arm): 18 or 36 lines in one
            # panel read as noise, so each three-row half (linear, angular) is a panel.
            lin, ang = _TWIST_HALVES.get(c.kind, ("linear", "angular"))
            for k in range(width // 3):
                who = f"arm {k // 2 + 1} " if width > 6 else ""
                panels.append(_Panel(key, range(3 * k, 3 * k + 3), who + (ang if k % 2 else lin)))
        else:
            panels.append(_Panel(key))
    return panels


def _rows_panel(
    ax: Axes, runs: Sequence[Run], per_run: list[dict[str, ConstraintSeries]], panel: _Panel
) -> None:
    twin: Axes | None = None
    kind = sense = ""
    split = panel.rows is not None
    for i, (run, series) in enumerate(zip(runs, per_run, strict=True)):
        c = series.get(panel.key)
        if c is None:
            continue
        kind, sense = c.kind, c.sense
        rows = panel.rows if panel.rows is not None else range(c.value.shape[1])
        _band(
            ax, c, _color(runs, i, 1) if len(runs) == 1 and not split else _color(runs, i, 0), rows
        )
        for n, j in enumerate(rows):
            if j >= c.value.shape[1]:
                continue
            # Split twist panels: one colour per component (x, y, z); else one per run.
            color = _color(runs, i, n) if split else _color(runs, i, 0)
            bound_color = color if split or len(runs) > 1 else _color(runs, i, 1)
            comp = "xyz"[n] if split else ""
            first = n == 0 or split
            ax.plot(
                c.t,
                c.value[:, j],
                color=color,
                linewidth=1.0,
                label=_label(runs, run, f"value {comp}".strip()) if first else None,
            )
            if j < c.bound.shape[1]:
                ax.plot(
                    c.t,
                    c.bound[:, j],
                    "--",
                    color=bound_color,
                    linewidth=1.0,
                    label=_label(runs, run, f"bound {comp}".strip()) if first else None,
                )
            if c.has_slack and j < c.slack.shape[1]:
                twin = twin or ax.twinx()
                twin.plot(
                    c.t,
                    c.slack[:, j],
                    ":",
                    color=color if split or len(runs) > 1 else "0.35",
                    linewidth=1.0,
                    label=_label(runs, run, f"slack ν {comp}".strip()) if first else None,
                )
    units = kind_unit(kind)
    if split and panel.rows is not None:
        units = units.split(", ")[-1 if panel.rows.start % 6 else 0]
    part = f" {panel.part}," if panel.part else ""
    title = f"{panel.key} ({kind},{part} value {_SENSE.get(sense, sense)} bound)"
    _finish(ax, f"value [{units}]", title, legend=False)
    handles, labels = ax.get_legend_handles_labels()
    if twin is not None:
        twin.set_ylabel("slack ν [row units]")
        h2, l2 = twin.get_legend_handles_labels()
        handles, labels = handles + h2, labels + l2
    if handles:
        ax.legend(handles, labels, fontsize="x-small", loc="best", ncol=2 if split else 1)


def _joints_panel(
    ax: Axes,
    runs: Sequence[Run],
    per_run: list[dict[str, ConstraintSeries]],
    ranges: list[dict[str, JointRanges] | None],
    panel: _Panel,
) -> None:
    """Each joint's position within its range, ``(q − lower)/(upper − lower)``: the limits are
    0 and 1, the margin band (the constraint's margin, in each joint's own scale) inside.
    """
    stage = ""
    for i, (run, series, rng) in enumerate(zip(runs, per_run, ranges, strict=True)):
        c = series.get(panel.key)
        if c is None or rng is None or c.stage not in rng:
            continue
        stage = c.stage
        jr = rng[c.stage]
        margin = float(np.nanmax(c.margin)) if np.isfinite(c.margin).any() else 0.0
        span = jr.upper - jr.lower
        frac = (jr.position - jr.lower) / span
        for k, name in enumerate(jr.names):
            color = _color(runs, i, k) if len(runs) == 1 else _color(runs, i, 0)
            style = "-" if len(runs) == 1 else _style(runs, k)
            ax.plot(
                jr.t, frac[:, k], style, color=color, linewidth=1.0, label=_label(runs, run, name)
            )
            if margin > 0 and (len(runs) == 1 or k == 0):
                m = margin / span[k]
                ax.axhspan(0.0, m, color=color, alpha=0.08, linewidth=0)
                ax.axhspan(1.0 - m, 1.0, color=color, alpha=0.08, linewidth=0)
    for y in (0.0, 1.0):
        ax.axhline(y, color="k", linestyle="--", linewidth=1.0)
    ax.set_ylim(-0.05, 1.05)
    title = f"{panel.key} (joint_limits: each joint of {stage} within its range)"
    _finish(ax, "position in range [0 = lower, 1 = upper]", title, legend=False)
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(handles, labels, fontsize="xx-small", loc="best", ncol=2)


def constraints(runs: Sequence[Run]) -> tuple[Figure, list[str]]:
    """One panel per constraint: value, bound, margin band (Sec. IV-D) and slack ν.

    A twist task (6 rows: admittance, coordination, closed loop) gets two panels, linear and
    angular. A joint_limits constraint shows each joint's position within its range with the
    margin band (from the spec and URDF in the log); a stage whose joints have no position
    limits has no bounds, so no panel.
    """
    per_run = [constraint_series(run.log) for run in runs]
    ranges = [joint_ranges(run.log) for run in runs]
    warnings = []
    has_limits = any(c.kind == "joint_limits" for series in per_run for c in series.values())
    if has_limits and any(r is None for r in ranges):
        warnings.append(
            "joint_limits drawn as distance to the nearer limit: a log lacks its spec, URDF "
            "or /joint_states"
        )
    keys: list[str] = []
    for series in per_run:
        keys += [k for k in series if k not in keys]
    if not keys:
        raise LogError("/constraints holds no constraint")
    panels = _panels(keys, per_run, ranges)
    if not panels:
        raise LogError("/constraints holds no constraint with bounds to show")
    ncols = 1 if len(panels) == 1 else 2
    nrows = math.ceil(len(panels) / ncols)
    fig = Figure(figsize=(7 * ncols, 3.2 * nrows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, sharex=True, squeeze=False)).ravel()
    for ax, panel in zip(axes, panels, strict=False):
        if panel.joints:
            _joints_panel(ax, runs, per_run, ranges, panel)
        else:
            _rows_panel(ax, runs, per_run, panel)
    for ax in axes[len(panels) :]:
        ax.set_visible(False)
    for ax in axes[max(0, len(panels) - ncols) : len(panels)]:
        ax.set_xlabel(TIME_LABEL)
        ax.tick_params(labelbottom=True)
    fig.suptitle("Constraints: value, bound and margin band (Sec. IV-D), slack ν")
    return fig, warnings


# -- closed loop and solver -------------------------------------------------------------------


def closed_loop(runs: Sequence[Run]) -> tuple[Figure, list[str]]:
    """Translation and rotation error of the closed-loop constraint, Eqs. (2)-(3)."""
    fig = Figure(figsize=(9, 6), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    for i, run in enumerate(runs):
        t, trans = run.log.series("/metrics", lambda m: m["closed_loop_translation_error"])
        _, rot = run.log.series("/metrics", lambda m: m["closed_loop_rotation_error"])
        top.plot(t, trans, color=_color(runs, i, 0), label=_label(runs, run, "translation"))
        bottom.plot(t, rot, color=_color(runs, i, 1), label=_label(runs, run, "rotation"))
    _finish(top, "translation error [m]", "Closed-loop error, Eqs. (2)-(3): translation")
    _finish(bottom, "rotation error [rad]", "Closed-loop error, Eqs. (2)-(3): rotation angle")
    bottom.set_xlabel(TIME_LABEL)
    return fig, []


def solver(runs: Sequence[Run]) -> tuple[Figure, list[str]]:
    """Solve time per QP stage over time and as a histogram (Algorithm 1's two QPs)."""
    fig = Figure(figsize=(12, 4.5), layout="constrained")
    left, right = fig.subplots(1, 2)
    for i, run in enumerate(runs):
        t, tick, stages = solver_series(run.log)
        k = 0
        for k, st in enumerate(stages.values()):
            color = _color(runs, i, k)
            left.plot(
                t,
                1e3 * st.solve_time,
                _style(runs, k),
                color=color,
                label=_label(runs, run, st.name),
            )
            finite = st.solve_time[np.isfinite(st.solve_time) & (st.solve_time > 0)]
            if finite.size:
                lo, hi = 1e3 * finite.min(), 1e3 * finite.max()
                right.hist(
                    1e3 * finite,
                    bins=np.geomspace(lo, hi * (1 + 1e-9) if hi > lo else lo * 1.01, 41),
                    histtype="step",
                    color=color,
                    linestyle=_style(runs, k),
                    label=_label(runs, run, st.name),
                )
        left.plot(
            t,
            1e3 * tick,
            ":",
            color=_color(runs, i, k + 1),
            label=_label(runs, run, "whole tick"),
        )
    _finish(left, "solve time [ms]", "QP solve time per stage over time (Algorithm 1)")
    left.set_xlabel(TIME_LABEL)
    # Solve times span decades (a warm DAQP solve vs a cold or hard one): log scales, with
    # log-spaced bins, so both the bulk and the rare slow ticks are visible.
    right.set_xscale("log")
    right.set_yscale("log")
    _finish(right, "ticks [count]", "Distribution of QP solve time per stage (log scales)")
    right.set_xlabel("solve time [ms]")
    return fig, []


def physics(runs: Sequence[Run]) -> tuple[Figure, list[str]]:
    """The mujoco engine's figure (:mod:`vkctask.plot.physics`, its own module)."""
    from vkctask.plot.physics import physics as build

    return build(runs)


#: Every figure, in the order ``vkc plot`` writes them.
_BUILDERS: dict[str, tuple[tuple[str, ...], Builder]] = {
    "fig3": (("/metrics",), fig3),
    "fig4": (("/metrics",), fig4),
    "fig5": (("/vkc", "/constraints"), fig5),
    "constraints": (("/constraints",), constraints),
    "closed_loop": (("/metrics",), closed_loop),
    "solver": (("/solver",), solver),
    "physics": (("/physics",), physics),
}
_TIMED: dict[str, tuple[tuple[str, ...], TimedBuilder]] = {"scene": (("/tf",), scene)}
assert set(_BUILDERS) | set(_TIMED) == set(FIGURE_DESCRIPTIONS), "every figure needs a builder"


def _untimed(build: TimedBuilder) -> Builder:
    return lambda runs: build(runs, None)


FIGURES: dict[str, FigureSpec] = {
    name: (
        FigureSpec(name, FIGURE_DESCRIPTIONS[name], *_BUILDERS[name])
        if name in _BUILDERS
        else FigureSpec(
            name,
            FIGURE_DESCRIPTIONS[name],
            _TIMED[name][0],
            _untimed(_TIMED[name][1]),
            _TIMED[name][1],
        )
    )
    for name in FIGURE_DESCRIPTIONS
}
