"""Monte Carlo: a scenario run with many seeds (GNSS noise and bias, dropouts, encoder noise),
and the statistics of its implement error across runs."""

from __future__ import annotations

import csv
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Callable, Sequence

import numpy as np

from .scenario import Scenario
from .simulation import simulate

__all__ = ["MonteCarlo", "monte_carlo", "run_seed"]


def run_seed(scenario: Scenario, law: str, seed: int) -> dict:
    """One run of ``law`` on ``scenario`` with ``simulation.seed = seed``: its whole-run metrics."""
    sc = scenario.with_changes(simulation={"seed": seed})
    run = simulate(sc, sc.build_controller(sc.params_for(law)))
    m = run.metrics["all"]
    return {"law": law, "seed": seed, "termination": run.termination, "max_abs": m["max_abs"],
            "median_abs": m["median_abs"], "rms": m["rms"],
            "saturated": run.statuses.get("saturated", 0), "steps": int(len(run.log["t"]))}


def _run_packed(args: tuple) -> dict:
    return run_seed(*args)


@dataclass
class MonteCarlo:
    scenario: Scenario
    runs: list[dict] = field(default_factory=list)

    def of(self, law: str) -> list[dict]:
        return [r for r in self.runs if r["law"] == law]

    def summary(self) -> dict[str, dict[str, float]]:
        """Per law: median and quartiles across runs of the peak and of the median |e_I|, and how
        many runs reached the end."""
        out = {}
        for law in dict.fromkeys(r["law"] for r in self.runs):
            rows = self.of(law)
            peak = np.array([r["max_abs"] for r in rows])
            med = np.array([r["median_abs"] for r in rows])
            out[law] = {
                "runs": len(rows), "reached_end": sum(r["termination"] == "end" for r in rows),
                "peak_median": float(np.median(peak)), "peak_q25": float(np.percentile(peak, 25)),
                "peak_q75": float(np.percentile(peak, 75)), "peak_max": float(peak.max()),
                "median_median": float(np.median(med)), "median_q25": float(np.percentile(med, 25)),
                "median_q75": float(np.percentile(med, 75)),
            }
        return out

    def write_csv(self, file: str | FilePath) -> None:
        with FilePath(file).open("w", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(self.runs[0]))
            writer.writeheader()
            writer.writerows(self.runs)


def monte_carlo(scenario: Scenario, laws: Sequence[str], runs: int = 20, seed: int = 0, workers: int = 1,
                progress: Callable[[int, int], None] | None = None) -> MonteCarlo:
    """Run each law with seeds ``seed .. seed + runs − 1`` (the same seeds for every law, so they
    meet the same noise); ``workers`` > 1 runs them in that many processes."""
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    jobs = [(scenario, law, s) for law in laws for s in range(seed, seed + runs)]
    result = MonteCarlo(scenario)
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            chunk = max(1, min(25, len(jobs) // (4 * workers)))
            for k, row in enumerate(pool.map(_run_packed, jobs, chunksize=chunk)):
                result.runs.append(row)
                if progress:
                    progress(k + 1, len(jobs))
    else:
        for k, job in enumerate(jobs):
            result.runs.append(run_seed(*job))
            if progress:
                progress(k + 1, len(jobs))
    return result
