"""Several controllers on one scenario, side by side, measured against the offline reference.

Each method's run is reported with its termination and its verdict (``degraded``: it reached the
end saturating or far off the path for long), its controller statuses counted, the statistics of
its implement error per segment, and its distance to the reference: the excess of its peak over
the reference's in millimetres everywhere, and the ratio of the two peaks only where the
reference's peak is above :data:`RATIO_FLOOR` (1 mm), since a ratio to a reference of ~1e-6 m (every
front implement on the ideal plant) says nothing. The reference is the offline optimum
(:mod:`~offset_tracking.studies.optimum`) replayed in the same simulator; a plan that failed or
did not verify gets neither excess nor ratio, and the comparison says why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Callable, Sequence

import numpy as np

from ..controllers import LAWS
from ..io.tables import write_table
from ..scenario import Scenario
from ..simulation import RunResult, simulate
from .optimum import OfflineOptimum, solve_offline_optimum

__all__ = ["OPTIMUM", "RATIO_FLOOR", "Comparison", "compare"]

OPTIMUM = "offline_optimum"
#: m: below this reference peak a ratio to it is not given (the excess in mm still is).
RATIO_FLOOR = 1e-3


def status_counts(statuses: dict[str, int]) -> str:
    """The controller statuses of a run as one short text, the most frequent first: ``ok 1158,
    saturated 2``."""
    return ", ".join(f"{k} {v}" for k, v in sorted(statuses.items(), key=lambda kv: -kv[1]))


@dataclass
class Comparison:
    """Runs of several methods on one scenario.

    Parameters
    ----------
    scenario : Scenario
        The scenario every method ran.
    results : dict of str to RunResult
        The runs by method, in the order asked for, with the offline reference's replay (when
        computed) under :data:`OPTIMUM`.
    optimum_seconds : float
        Time (s) the offline reference took to compute.
    optimum : OfflineOptimum, optional
        The offline plan itself: a reference only when ``optimum.verified``.
    """

    scenario: Scenario
    results: dict[str, RunResult] = field(default_factory=dict)
    optimum_seconds: float = float("nan")
    optimum: OfflineOptimum | None = None

    @property
    def reference(self) -> RunResult | None:
        """The replay of a verified offline plan, or None (none computed, or it failed)."""
        if self.optimum is None or not self.optimum.verified:
            return None
        return self.results.get(OPTIMUM)

    def rows(self) -> list[dict]:
        """One row per method and segment.

        Returns
        -------
        list of dict
            ``method``, ``segment``, ``termination``, ``verdict``, ``statuses`` (counts as text),
            the statistics (m), ``excess_mm`` (the peak's excess over the reference's, mm),
            ``peak_ratio_to_reference`` (NaN where the reference is below :data:`RATIO_FLOOR`)
            and the controller's µs per call (median, max).
        """
        ref = self.reference
        out = []
        for method, run in self.results.items():
            t = run.controller_seconds * 1e6
            for segment, m in run.metrics.items():
                if m["n"] == 0:
                    continue
                ref_peak = ref.metrics.get(segment, {}).get("max_abs", math.nan) if ref is not None else math.nan
                out.append({
                    "method": method, "segment": segment, "termination": run.termination, "verdict": run.verdict,
                    "statuses": status_counts(run.statuses),
                    **{k: m[k] for k in ("max_abs", "median_abs", "iqr_abs", "median", "rms", "n")},
                    "excess_mm": (m["max_abs"] - ref_peak) * 1e3 if math.isfinite(ref_peak) else math.nan,
                    "peak_ratio_to_reference": (m["max_abs"] / ref_peak if math.isfinite(ref_peak)
                                                and ref_peak >= RATIO_FLOOR else math.nan),
                    "us_per_call_median": float(np.median(t)) if t.size else math.nan,
                    "us_per_call_max": float(np.max(t)) if t.size else math.nan,
                })
        return out

    def reference_note(self) -> str:
        """One line on the reference: what it is, or why there is none."""
        if self.optimum is None:
            return "no offline reference computed"
        if not self.optimum.verified:
            return f"offline reference FAILED, no excess or ratio: {self.optimum.message}"
        return (f"offline reference: {self.optimum.nature}; peak {self.optimum.peak:.4g} m "
                f"(replay − prediction {self.optimum.replay_difference:.1e} m); ratios only above "
                f"{RATIO_FLOOR * 1e3:g} mm")

    def write_csv(self, file: str | FilePath) -> None:
        """The rows (:meth:`rows`) as a CSV table."""
        write_table(file, self.rows())

    def write_logs(self, folder: str | FilePath, stem: str) -> list[FilePath]:
        """Each method's log as ``FOLDER/STEM_METHOD_log.csv`` (one row per control step).

        Returns
        -------
        list of pathlib.Path
            The files written.
        """
        folder = FilePath(folder)
        written = []
        for method, run in self.results.items():
            file = folder / f"{stem}_{method}_log.csv"
            run.write_csv(file)
            written.append(file)
        return written

    def markdown(self, segments: bool = True) -> str:
        """The rows as a Markdown table (all segments, or the whole run only), and the note on the
        reference."""
        lines = ["| method | segment | termination (verdict) | max \\|e_I\\| (m) | median \\|e_I\\| (m) | IQR \\|e_I\\| (m) | RMS (m) | "
                 "excess over reference (mm) | peak / reference | µs per call (median / max) | statuses |",
                 "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---|"]
        for r in self.rows():
            if not segments and r["segment"] != "all":
                continue
            end = r["termination"] if r["verdict"] == r["termination"] else f"{r['termination']}, **{r['verdict']}**"
            if r["termination"] != "end":
                end = f"**{r['termination']}**"
            ratio = "—" if not math.isfinite(r["peak_ratio_to_reference"]) else f"{r['peak_ratio_to_reference']:.1f}"
            excess = "—" if not math.isfinite(r["excess_mm"]) else f"{r['excess_mm']:.1f}"
            timing = ("—" if r["method"] == OPTIMUM else
                      f"{r['us_per_call_median']:.0f} / {r['us_per_call_max']:.0f}")
            lines.append(f"| {r['method']} | {r['segment']} | {end} | {r['max_abs']:.4f} | {r['median_abs']:.4f} | "
                         f"{r['iqr_abs']:.4f} | {r['rms']:.4f} | {excess} | {ratio} | {timing} | {r['statuses']} |")
        return "\n".join(lines) + "\n\n" + self.reference_note() + "\n"


def compare(scenario: Scenario, laws: Sequence[str], optimum: bool = True,
            progress: Callable[[str], None] | None = None) -> Comparison:
    """Run each law of ``laws`` on ``scenario`` with :meth:`Scenario.params_for` (the scenario's
    own parameters for it, else the paper's or the law's defaults), then, with ``optimum``, the
    offline reference (minimum peak |e_I|), replayed and verified in the same simulator.

    Parameters
    ----------
    scenario : Scenario
        The scenario every method runs.
    laws : sequence of str
        Law names of :data:`~offset_tracking.controllers.LAWS`, in the order the results keep.
    optimum : bool, default True
        Also compute the offline reference (its replay is under :data:`OPTIMUM`).
    progress : callable, optional
        Called with each method's name (a law, or :data:`OPTIMUM`) before it runs.

    Returns
    -------
    Comparison
        The runs by method, the offline plan and the time (s) it took to compute.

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
        if best.replay is not None:
            comparison.results[OPTIMUM] = best.replay  # replayed in the simulator by the solver (exact measurements)
        comparison.optimum = best
        comparison.optimum_seconds = best.seconds
    return comparison
