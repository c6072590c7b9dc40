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
    Run,
    constraint_series,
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
    (the paper's Fig. 4 marks its switch from the VKC to master-slave the same way)."""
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


def _band(ax: Axes, c: ConstraintSeries, color: str) -> None:
    if c.sense not in ("le", "ge") or not np.nan_to_num(c.margin).any():
        return
    for j in range(c.bound.shape[1]):
        bound = c.bound[:, j]
        other = bound - c.margin if c.sense == "le" else bound + c.margin
        ax.fill_between(c.t, bound, other, color=color, alpha=0.15, linewidth=0)


def constraints(runs: Sequence[Run]) -> tuple[Figure, list[str]]:
    """One panel per constraint: value, bound, margin band (Sec. IV-D) and slack ν."""
    per_run = [constraint_series(run.log) for run in runs]
    keys: list[str] = []
    for series in per_run:
        keys += [k for k in series if k not in keys]
    if not keys:
        raise LogError("/constraints holds no constraint")
    ncols = 1 if len(keys) == 1 else 2
    nrows = math.ceil(len(keys) / ncols)
    fig = Figure(figsize=(7 * ncols, 3.2 * nrows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, sharex=True, squeeze=False)).ravel()
    for ax, key in zip(axes, keys, strict=False):
        twin: Axes | None = None
        kind = sense = ""
        for i, (run, series) in enumerate(zip(runs, per_run, strict=True)):
            c = series.get(key)
            if c is None:
                continue
            kind, sense = c.kind, c.sense
            value_color = _color(runs, i, 0)
            bound_color = _color(runs, i, 1) if len(runs) == 1 else value_color
            for j in range(c.value.shape[1]):
                ax.plot(
                    c.t,
                    c.value[:, j],
                    color=value_color,
                    linewidth=1.0,
                    label=_label(runs, run, "value") if j == 0 else None,
                )
            for j in range(c.bound.shape[1]):
                ax.plot(
                    c.t,
                    c.bound[:, j],
                    "--",
                    color=bound_color,
                    linewidth=1.0,
                    label=_label(runs, run, "bound") if j == 0 else None,
                )
            _band(ax, c, bound_color)
            if c.has_slack and c.slack.shape[1] > 0:
                twin = twin or ax.twinx()
                for j in range(c.slack.shape[1]):
                    twin.plot(
                        c.t,
                        c.slack[:, j],
                        ":",
                        color=value_color if len(runs) > 1 else "0.35",
                        linewidth=1.0,
                        label=_label(runs, run, "slack ν") if j == 0 else None,
                    )
        units = kind_unit(kind)
        title = f"{key} ({kind}, value {_SENSE.get(sense, sense)} bound)"
        _finish(ax, f"value [{units}]", title, legend=False)
        handles, labels = ax.get_legend_handles_labels()
        if twin is not None:
            twin.set_ylabel("slack ν [row units]")
            h2, l2 = twin.get_legend_handles_labels()
            handles, labels = handles + h2, labels + l2
        if handles:
            ax.legend(handles, labels, fontsize="x-small", loc="best")
    for ax in axes[len(keys) :]:
        ax.set_visible(False)
    for ax in axes[max(0, len(keys) - ncols) : len(keys)]:
        ax.set_xlabel(TIME_LABEL)
        ax.tick_params(labelbottom=True)
    fig.suptitle("Constraints: value, bound and margin band (Sec. IV-D), slack ν")
    return fig, []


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
            finite = st.solve_time[np.isfinite(st.solve_time)]
            if finite.size:
                right.hist(
                    1e3 * finite,
                    bins=40,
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
    _finish(right, "ticks [count]", "Distribution of QP solve time per stage")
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
