"""Fair tuning: search a law's gains, within its documented ranges, to minimise a metric of the
implement error on a scenario, so that every method is compared under its most favourable
conditions (the paper tuned by hand).

The search is scipy's differential evolution (global, derivative-free, seeded, bounded) over the
law's ``tuning_ranges`` (or ranges given by the caller), starting from a population that includes
the current parameters. A run that does not reach the end of the path (lost, timeout) scores its
metric plus a penalty of 10 m, so a tuner never prefers it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy.optimize import differential_evolution

from ..controllers import LAWS, LawParams
from ..metrics import STATISTICS
from ..scenario import Scenario
from ..simulation import simulate

__all__ = ["TuningResult", "tune", "check_tuning", "evaluate", "MAX_BUDGET"]

_FAILED_PENALTY = 10.0
#: The most simulations a tuning may spend (its history stays in memory and in the JSON file).
MAX_BUDGET = 10_000


@dataclass
class TuningResult:
    law: str
    metric: str
    segment: str
    best: LawParams
    best_value: float
    start_value: float
    evaluations: int
    history: list[tuple[dict, float]] = field(default_factory=list)

    def toml(self) -> str:
        """The tuned parameters as a ``[controller]`` table for a scenario file."""
        lines = ["[controller]"]
        for key, value in self.best.model_dump().items():
            lines.append(f"{key} = {value!r}" if not isinstance(value, str) else f'{key} = "{value}"')
        return "\n".join(lines) + "\n"


def evaluate(scenario: Scenario, params: LawParams, metric: str = "max_abs", segment: str = "all") -> float:
    """The ``metric`` of the implement error over ``segment`` for one run with ``params``
    (+10 m if the run did not reach the end)."""
    run = simulate(scenario, scenario.build_controller(params))
    value = run.metrics.get(segment, {}).get(metric, math.nan)
    if not math.isfinite(value):
        value = _FAILED_PENALTY
    return value + (0.0 if run.termination == "end" else _FAILED_PENALTY)


def check_tuning(scenario: Scenario, law: str, metric: str = "max_abs", segment: str = "all",
                 budget: int = 200) -> None:
    """Refuse a tuning that cannot be done, before any simulation (what :func:`tune` checks first).

    Parameters
    ----------
    scenario : Scenario
        The scenario the law would be tuned on.
    law : str
        A law name.
    metric : str, default "max_abs"
        A statistic of :data:`~offset_tracking.metrics.STATISTICS`.
    segment : str, default "all"
        ``"all"`` or a segment of the scenario's path.
    budget : int, default 200
        Simulations, 1 … :data:`MAX_BUDGET`.

    Raises
    ------
    ValueError
        Naming the unknown law, metric or segment, or the budget out of range.
    """
    if law not in LAWS:
        raise ValueError(f"unknown law {law!r}; known: {', '.join(LAWS)}")
    if not 1 <= budget <= MAX_BUDGET:
        raise ValueError(f"budget must be 1 … {MAX_BUDGET} simulations, got {budget}")
    if metric not in STATISTICS:
        raise ValueError(f"unknown metric {metric!r}; known: {', '.join(STATISTICS)}")
    seg_names = {"all", *(s.name for s in scenario.build_path().segments)}
    if segment not in seg_names:
        raise ValueError(f"unknown segment {segment!r}; this path has: {', '.join(sorted(seg_names))}")


def tune(scenario: Scenario, law: str, metric: str = "max_abs", segment: str = "all", budget: int = 200,
         seed: int = 0, ranges: dict[str, tuple[float, float]] | None = None,
         progress: Callable[[int, float], None] | None = None) -> TuningResult:
    """Tune ``law`` on ``scenario``; ``budget`` bounds the number of simulations (about).

    Parameters
    ----------
    scenario : Scenario
        The scenario the law is tuned on.
    law : str
        A law name of :data:`~offset_tracking.controllers.LAWS`; the search starts from its
        parameters here (:meth:`Scenario.params_for`).
    metric : str, default "max_abs"
        The statistic of e_I (m) minimised, one of :data:`~offset_tracking.metrics.STATISTICS`.
    segment : str, default "all"
        The path segment it is taken over (``"all"``: the whole path).
    budget : int, default 200
        About how many simulations the search may run.
    seed : int, default 0
        Seed of the search (its initial population and differential evolution).
    ranges : dict, optional
        Parameter name → (low, high) searched; default the law's ``tuning_ranges``.
    progress : callable, optional
        Called after each simulation with the number run so far and the best value so far (m).

    Returns
    -------
    TuningResult
        The best parameters and their value, the starting value, the number of simulations and
        their history; never worse than the start.

    Raises
    ------
    ValueError
        An unknown law, metric or segment, a budget beyond :data:`MAX_BUDGET`, or a law without
        tunable parameters.
    """
    check_tuning(scenario, law, metric, segment, budget)
    model = LAWS[law][0]
    start = scenario.params_for(law)
    ranges = dict(ranges or model.tuning_ranges)
    if not ranges:
        raise ValueError(f"{law} has no tunable parameters")
    names = list(ranges)
    bounds = [ranges[n] for n in names]
    history: list[tuple[dict, float]] = []

    def params_of(x: np.ndarray) -> LawParams:
        return model(**{**start.model_dump(), **{n: float(v) for n, v in zip(names, x)}})

    def objective(x: np.ndarray) -> float:
        value = evaluate(scenario, params_of(x), metric, segment)
        history.append(({n: float(v) for n, v in zip(names, x)}, value))
        if progress:
            progress(len(history), min(v for _, v in history))
        return value

    start_value = evaluate(scenario, start, metric, segment)
    popsize = max(5, min(15, budget // (4 * len(names))))
    pop = popsize * len(names)
    maxiter = max(1, budget // pop - 1)
    rng = np.random.default_rng(seed)
    lo, hi = np.array(bounds, float).T
    init = lo + rng.random((pop, len(names))) * (hi - lo)
    x0 = np.array([getattr(start, n) for n in names], float)
    init[0] = np.clip(x0, lo, hi)
    result = differential_evolution(objective, bounds, maxiter=maxiter, init=init, seed=seed, polish=False,
                                    tol=1e-6, updating="immediate")
    best_params = params_of(result.x)
    best_value = float(result.fun)
    if start_value <= best_value:  # the search never returns worse than where it started
        best_params, best_value = start, start_value
    return TuningResult(law, metric, segment, best_params, best_value, start_value, len(history), history)
