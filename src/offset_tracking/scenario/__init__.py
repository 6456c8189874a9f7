"""Scenarios: the file schema (built from the components' own parameter models), the built-in
library, the plants a scorecard runs them on (:data:`PLANTS`), and :meth:`Scenario.build`, the one
way to get the parts of a run."""

from .library import builtin_scenario_text, builtin_scenarios, load_scenario
from .plants import PLANTS, plant_sections, with_plant
from .schema import InitialSpec, PathSpec, RunParts, Scenario, ScenarioError, SimulationSettings

__all__ = ["Scenario", "ScenarioError", "RunParts", "PathSpec", "InitialSpec", "SimulationSettings",
           "load_scenario", "builtin_scenarios", "builtin_scenario_text", "PLANTS", "plant_sections", "with_plant"]
