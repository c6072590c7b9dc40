"""Figures from run logs: the paper's Figs. 3-5, a constraint dashboard, closed loop, solver.

:func:`plot_log` writes the figures of one log (or several overlaid with ``compare``) and
returns a :class:`PlotResult`: the files written and, per figure, the error that stopped it
(a channel the figure needs that the log lacks). One figure's failure never stops the
others; a log that cannot be read at all raises :class:`~vkctask.errors.LogError`.
:func:`build_figures` returns the matplotlib figures themselves (used by the tests). Nothing
here prints; matplotlib is used without pyplot, so no display and no global state are
involved.

The names below load on first use (PEP 562), so that importing :mod:`vkctask.plot.catalog`
(the figure names, for the CLI's help) does not import matplotlib.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from vkctask.plot.data import Run, make_runs, run_label
    from vkctask.plot.figures import FIGURES, FigureSpec
    from vkctask.plot.render import FORMATS, PlotResult, build_figures, plot_log

_WHERE = {
    "FIGURES": "vkctask.plot.figures",
    "FigureSpec": "vkctask.plot.figures",
    "FORMATS": "vkctask.plot.render",
    "PlotResult": "vkctask.plot.render",
    "build_figures": "vkctask.plot.render",
    "plot_log": "vkctask.plot.render",
    "Run": "vkctask.plot.data",
    "make_runs": "vkctask.plot.data",
    "run_label": "vkctask.plot.data",
}

__all__ = [
    "FIGURES",
    "FORMATS",
    "FigureSpec",
    "PlotResult",
    "Run",
    "build_figures",
    "make_runs",
    "plot_log",
    "run_label",
]


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'vkctask.plot' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
