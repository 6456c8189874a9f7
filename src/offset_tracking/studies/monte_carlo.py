"""Monte Carlo: a scenario run with many seeds (GNSS noise and bias, dropouts, encoder noise),
and the statistics of its implement error across runs."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Callable, Sequence

import numpy as np

from ..io.tables import write_table
from ..scenario import Scenario
from .sweep import Sweep, grid_of, run_sweep

__all__ = ["MonteCarlo", "monte_carlo", "run_seed"]


def run_seed(scenario: Scenario, law: str, seed: int) -> dict:
    """One run of ``law`` on ``scenario`` with ``simulation.seed = seed``: its whole-run metrics."""
    return monte_carlo(scenario, [law], runs=1, seed=seed).runs[0]


@dataclass
class MonteCarlo:
    scenario: Scenario
    runs: list[dict] = field(default_factory=list)

    def of(self, law: str) -> list[dict]:
        return [r for r in self.runs if r["law"] == law]

    def summary(self) -> dict[str, dict[str, float]]:
        """Per law: median and quartiles across runs of the peak and of the median |e_I|, how
        many runs reached the end and how many of those were ``degraded``."""
        out = {}
        for law in dict.fromkeys(r["law"] for r in self.runs):
            rows = self.of(law)
            peak = np.array([r["max_abs"] for r in rows])
            med = np.array([r["median_abs"] for r in rows])
            out[law] = {
                "runs": len(rows), "reached_end": sum(r["termination"] == "end" for r in rows),
                "degraded": sum(r["verdict"] == "degraded" for r in rows),
                "peak_median": float(np.median(peak)), "peak_q25": float(np.percentile(peak, 25)),
                "peak_q75": float(np.percentile(peak, 75)), "peak_max": float(peak.max()),
                "median_median": float(np.median(med)), "median_q25": float(np.percentile(med, 25)),
                "median_q75": float(np.percentile(med, 75)),
            }
        return out

    def write_csv(self, file: str | FilePath) -> None:
        write_table(file, self.runs)


def monte_carlo(scenario: Scenario, laws: Sequence[str], runs: int = 20, seed: int = 0, workers: int = 1,
                progress: Callable[[int, int], None] | None = None, cache: str | FilePath | None = None,
                scheduler: str | None = None) -> MonteCarlo:
    """Run each law with seeds ``seed .. seed + runs − 1`` (the same seeds for every law, so they
    meet the same noise): a :mod:`~offset_tracking.studies.sweep` over ``controller.law`` × seeds,
    so ``workers`` > 1 runs them in that many processes, ``cache`` keeps finished runs and
    ``scheduler`` sends them to a Dask cluster.

    Parameters
    ----------
    scenario : Scenario
        The scenario run.
    laws : sequence of str
        Law names of :data:`~offset_tracking.controllers.LAWS`.
    runs : int, default 20
        Seeds per law, ≥ 1.
    seed : int, default 0
        The first seed (``simulation.seed``).
    workers : int, default 1
        Local processes running the simulations.
    progress : callable, optional
        Called with (runs done, runs in all) as they finish.
    cache : str or pathlib.Path, optional
        Folder keeping finished runs (they are not run again); None caches nothing.
    scheduler : str, optional
        A Dask scheduler address to run them on instead of local processes.

    Returns
    -------
    MonteCarlo
        One row per run: law, seed, termination, verdict (``degraded`` for a run that reached the
        end saturating or off the path for long: the scenario's ``[verdict]``), its whole-run
        ``max_abs``, ``median_abs`` and ``rms`` of e_I (m), and its number of ``saturated`` steps
        and of control ``steps``.

    Raises
    ------
    ValueError
        When ``runs`` < 1.
    """
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    sweep = Sweep(scenario, grid_of({"controller.law": list(laws)}), range(seed, seed + runs))
    table = run_sweep(sweep, workers=workers, cache=cache, scheduler=scheduler, progress=progress)
    keep = ("law", "seed", "termination", "verdict", "max_abs", "median_abs", "rms", "saturated", "steps")
    return MonteCarlo(scenario, [{k: r[k] for k in keep} for r in table.rows if r["segment"] == "all"])
