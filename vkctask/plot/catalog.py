"""The figures ``vkc plot`` can write, by name and description.

No matplotlib here: the CLI reads this for its help text and argument checks without paying
for the plotting stack. :data:`vkctask.plot.figures.FIGURES` attaches a builder to each name.
"""

FIGURE_DESCRIPTIONS: dict[str, str] = {
    "fig3": "‖J_i q̇_i‖ of both arms (paper Fig. 3)",
    "fig4": "γ_m (9) and γ_dm (12) over time (paper Fig. 4)",
    "fig5": "χ̇, slack costs, height (11), obstacle distance (10) (paper Fig. 5)",
    "constraints": "one panel per constraint: value, bound, margin, slack",
    "closed_loop": "closed-loop error (2)-(3)",
    "solver": "QP solve time per stage",
    "scene": "the robot, held object, obstacles and wrench in 3D at the times of --at",
    "physics": "mujoco runs: internal force between the hands, sensed vs applied wrench, "
    "joint velocity tracking (the physical Fig. 3)",
}
