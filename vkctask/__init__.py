"""vkctask: whole-body velocity control of mobile dual-arm robots with a virtual kinematic chain.

Data flows one way: spec → robot model → constraints/compiler → controller → simulation → log →
plot, with a thin CLI on top. Library code raises :class:`vkctask.errors.VkcError` subclasses;
only :mod:`vkctask.cli` prints and exits.
"""

__version__ = "0.1.0"
