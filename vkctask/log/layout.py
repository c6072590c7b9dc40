"""The Foxglove layout vkctask ships (``vkctask/log/foxglove/vkctask_layout.json``)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def layout_path() -> Path:
    """The Foxglove layout for vkctask logs: the 3D panel on ``world`` with the scene topics
    (:mod:`vkctask.log.scene`), plots of the paper's quantities (Figs. 3-5: γ_m (9), γ_dm (12),
    ‖J_i q̇_i‖, the clearance (10) and height (11) with their bounds, slack costs) and the
    constraint table. Import it in Foxglove with Layout → Import from file.
    """
    return Path(str(resources.files("vkctask.log").joinpath("foxglove/vkctask_layout.json")))
