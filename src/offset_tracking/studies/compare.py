"""Several controllers on one scenario, side by side, measured against the offline optimum."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Callable, Sequence

import numpy as np

from ..controllers import LAWS, CommandReplay
from ..io.tables import write_table
from ..scenario import Scenario
from ..simulation import RunResult, simulate
from .optimum import solve_offline_optimum

__all__ = ["OPTIMUM", "Comparison", "compare"]

OPTIMUM = "offline_optimum"


@dataclass
class Comparison:
    """Runs of several methods on one scenario; ``results`` keeps the order asked for, with the
    offline optimum (when computed) under :data:`OPTIMUM`."""

    scenario: Scenario
    results: dict[str, RunResult] = field(default_factory=dict)
    optimum_seconds: float = float("nan")

    def rows(self) -> list[dict]:
        """One row per method and segment: the termination and the verdict (``degraded``: reached
        the end saturating or off the path for long), the statistics, the ratio of the peak to the
        optimum's, and the controller's time per call."""
        best = self.results.get(OPTIMUM)
        out = []
        for method, run in self.results.items():
            t = run.controller_seconds * 1e6
            verdict = run.verdict
            for segment, m in run.metrics.items():
                if m["n"] == 0:
                    continue
                ref = best.metrics.get(segment, {}).get("max_abs", np.nan) if best is not None else np.nan
                out.append({
                    "method": method, "segment": segment, "termination": run.termination, "verdict": verdict,
                    **{k: m[k] for k in ("max_abs", "median_abs", "iqr_abs", "median", "rms", "n")},
                    "peak_ratio_to_optimum": m["max_abs"] / ref if ref and np.isfinite(ref) and ref > 0 else np.nan,
                    "us_per_call_median": float(np.median(t)) if t.size else np.nan,
                    "us_per_call_max": float(np.max(t)) if t.size else np.nan,
                })
        return out

    def write_csv(self, file: str | FilePath) -> None:
        write_table(file, self.rows())

    def markdown(self, segments: bool = True) -> str:
        lines = ["| method | segment | max \\|e_I\\| (m) | median \\|e_I\\| (m) | IQR \\|e_I\\| (m) | RMS (m) | "
                 "peak / optimum | µs per call (median / max) | verdict |",
                 "|---|---|---:|---:|---:|---:|---:|---:|---|"]
        for r in self.rows():
            if not segments and r["segment"] != "all":
                continue
            ratio = "—" if not np.isfinite(r["peak_ratio_to_optimum"]) else f"{r['peak_ratio_to_optimum']:.1f}"
            timing = ("—" if r["method"] == OPTIMUM else
                      f"{r['us_per_call_median']:.0f} / {r['us_per_call_max']:.0f}")
            lines.append(f"| {r['method']} | {r['segment']} | {r['max_abs']:.4f} | {r['median_abs']:.4f} | "
                         f"{r['iqr_abs']:.4f} | {r['rms']:.4f} | {ratio} | {timing} | {r['verdict']} |")
        return "\n".join(lines) + "\n"


def compare(scenario: Scenario, laws: Sequence[str], optimum: bool = True,
            progress: Callable[[str], None] | None = None) -> Comparison:
    """Run each law of ``laws`` on ``scenario`` with :meth:`Scenario.params_for` (the scenario's
    own parameters for it, else the paper's or the law's defaults), then, with ``optimum``, the
    offline optimum (minimum peak |e_I|) replayed in the same simulator.

    Parameters
    ----------
    scenario : Scenario
        The scenario every method runs.
    laws : sequence of str
        Law names of :data:`~offset_tracking.controllers.LAWS`, in the order the results keep.
    optimum : bool, default True
        Also compute the offline optimum (its commands replayed), under :data:`OPTIMUM`.
    progress : callable, optional
        Called with each method's name (a law, or :data:`OPTIMUM`) before it runs.

    Returns
    -------
    Comparison
        The runs by method, and the time (s) the optimum took to compute.

    Raises
    ------
    ValueError
        When a law is unknown.
    """
    unknown = [law for law in laws if law not in LAWS]
    if unknown:
        raise ValueError(f"unknown law(s) {', '.join(unknown)}; known: {', '.join(LAWS)}")
    comparison = Comparison(scenario)
    for law in laws:
        if progress:
            progress(law)
        comparison.results[law] = simulate(scenario, scenario.build_controller(scenario.params_for(law)))
    if optimum:
        if progress:
            progress(OPTIMUM)
        best = solve_offline_optimum(scenario, "peak")
        replay = CommandReplay(best.commands, scenario.simulation.control_period, scenario.vehicle,
                               scenario.implement, name=OPTIMUM)
        comparison.results[OPTIMUM] = simulate(scenario, replay)
        comparison.optimum_seconds = best.seconds
    return comparison
