"""The physics figure of a mujoco run (``/physics``): the internal force between the hands, the
paper's Fig. 3 concern as a force in newtons; the sensed wrench beside the applied one; how
well the joints tracked their commands.

Overlay a VKC run and a master-slave run (``vkc plot vkc.mcap --compare ms.mcap``) for the
physical Fig. 3: under master-slave the slave arm's tracking error strains the object.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from vkctask.plot.data import Run
from vkctask.plot.figures import TIME_LABEL, _color, _finish, _label, _style

_AXES = ("x", "y", "z")


def _column(run: Run, key: str) -> tuple[np.ndarray, np.ndarray]:
    t, v = run.log.series("/physics", lambda m: m[key])  # LogError names a missing key
    return np.asarray(t, dtype=float), np.asarray(v, dtype=float)


def physics(runs: Sequence[Run]) -> tuple[Figure, list[str]]:
    """Internal force and torque norms, sensed vs applied force, joint velocity tracking."""
    fig = Figure(figsize=(10, 10), layout="constrained")
    f_ax, t_ax, w_ax, v_ax = fig.subplots(4, 1, sharex=True)
    for i, run in enumerate(runs):
        t, f = _column(run, "internal_force_norm")
        f_ax.plot(t, f, color=_color(runs, i, 0), label=_label(runs, run, "‖f_int‖"))
        t, tau = _column(run, "internal_torque_norm")
        t_ax.plot(t, tau, color=_color(runs, i, 1), label=_label(runs, run, "‖τ_int‖"))
        t, sensed = _column(run, "sensed_force")
        _, applied = _column(run, "applied_force")
        for k, axis in enumerate(_AXES):
            color = _color(runs, i, k)
            w_ax.plot(
                t,
                applied[:, k],
                "--",
                color=color,
                label=_label(runs, run, f"applied f{axis}"),
            )
            w_ax.plot(
                t,
                sensed[:, k],
                _style(runs, 0),
                color=color,
                alpha=0.8,
                label=_label(runs, run, f"sensed f{axis}"),
            )
        t, cmd = _column(run, "velocity_commanded")
        _, meas = _column(run, "velocity_measured")
        err = np.max(np.abs(meas - cmd), axis=1) if cmd.size else np.zeros(len(t))
        v_ax.plot(t, err, color=_color(runs, i, 2), label=_label(runs, run, "max_j |error|"))
    _finish(
        f_ax,
        "‖f_int‖ [N]",
        "Internal force between the hands (weld constraint forces; the physical Fig. 3)",
    )
    _finish(t_ax, "‖τ_int‖ [N·m]", "Internal torque between the hands")
    _finish(
        w_ax,
        "force [N]",
        "Force on the object at F_v: applied by the scenario (dashed), sensed at the wrists "
        "(weight compensated, filtered)",
    )
    _finish(
        v_ax,
        "|q̇ − q̇_cmd| [rad/s, m/s]",
        "Joint velocity tracking: largest error over the joints",
    )
    v_ax.set_xlabel(TIME_LABEL)
    return fig, []
