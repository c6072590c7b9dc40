"""Simulation: wrench scenarios and the fixed-step runner that drives a controller and logs."""

from vkctask.sim.runner import RunResult, RunSummary, run_spec
from vkctask.sim.scenario import WrenchScenario, wrench_scenario

__all__ = ["RunResult", "RunSummary", "WrenchScenario", "run_spec", "wrench_scenario"]
