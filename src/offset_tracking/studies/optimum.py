"""The offline optimum of a run (``control-laws.md`` §8): the steering profile that minimises the
implement's peak error (or its squared error) over the whole run, path and plant known in advance,
noise-free. No causal controller can do better in the same simulation; it is the yardstick of
:func:`offset_tracking.studies.compare.compare`.

The problem is the NMPC's model (:class:`~offset_tracking.controllers.optimal_control.TrackingProblem`)
over the whole run, warm-started from a closed-loop run of the scenario's own controller.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..controllers.optimal_control import PathSplines, TrackingProblem
from ..simulation import simulate

__all__ = ["OfflineOptimum", "solve_offline_optimum"]


@dataclass
class OfflineOptimum:
    """The offline optimum of a scenario: the command for each control step, and what it predicts."""

    commands: np.ndarray
    predicted_errors: np.ndarray
    objective: str
    success: bool
    status: str
    seconds: float
    iterations: int


def solve_offline_optimum(scenario, objective: Literal["peak", "squared"] = "peak",
                          rate_weight: float = 1e-4) -> OfflineOptimum:
    """Solve one optimal control problem over the whole run of ``scenario`` (noise-free, path known).

    The problem has one interval per control step with the simulator's integration substeps, so the
    optimal commands replayed in the simulator (:class:`~offset_tracking.controllers.CommandReplay`)
    reproduce its trajectory. It is warm-started from a closed-loop run of the scenario's own
    controller, whose length (in control steps, plus two) sets N.
    """
    warm = simulate(scenario)
    log = warm.log
    n = len(log["t"]) + 2
    sim = scenario.simulation
    substeps = int(round(sim.control_period / sim.integration_step))
    path = warm.path
    speed = sim.speed
    splines = PathSplines(path, -abs(scenario.implement.longitudinal) - 10.0, path.length + speed * n * sim.control_period + 10.0)
    problem = TrackingProblem(splines, scenario.vehicle, scenario.implement, scenario.actuator,
                              speed, sim.control_period, substeps, n, objective=objective, rate_weight=rate_weight)

    def pad(a: np.ndarray, extra: int) -> np.ndarray:
        return np.concatenate([a, np.repeat(a[-1:], extra, axis=0)])

    states = np.column_stack([log["x"], log["y"], log["heading"], log["steering_actual"]])
    # X_(k+1) of the guess is the logged state at step k+1.
    states = pad(states[1:], n - (len(states) - 1))
    commands = pad(log["steering_command"], n - len(log["t"]))
    foot = pad(log["implement_s"][1:], n - (len(log["t"]) - 1))
    x0 = np.array([log["x"][0], log["y"][0], log["heading"][0], log["steering_actual"][0]])
    out = problem.solve(x0, 0.0, problem.initial_guess(states, commands, foot))
    return OfflineOptimum(out["commands"], out["errors"], objective, out["success"], out["status"],
                          out["seconds"], out["iterations"])
