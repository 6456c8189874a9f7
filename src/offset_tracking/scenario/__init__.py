"""Scenarios: the file schema (built from the components' own parameter models), the built-in
library, and :meth:`Scenario.build`, the one way to get the parts of a run."""

from .library import builtin_scenario_text, builtin_scenarios, load_scenario
from .schema import InitialSpec, PathSpec, RunParts, Scenario, ScenarioError, SimulationSettings

__all__ = ["Scenario", "ScenarioError", "RunParts", "PathSpec", "InitialSpec", "SimulationSettings",
           "load_scenario", "builtin_scenarios", "builtin_scenario_text"]
