"""Reproduce the paper's two experiments and write a report anyone can regenerate.

``offset-tracking reproduce`` (or :func:`reproduce`) runs, and writes under ``out/reproduce/``:

Experiment 1 (validation, path 1 = L1 C1 C2 L2, built-in scenarios ``path1_front`` and
``path1_rear``): the paper's three methods (lateral servoing, backstepping, the optimal predictive
law) with the parameters of its Table 1 and with the gains found by a fair tuning (scipy's
differential evolution over each law's documented ranges, minimising the peak |e_I| of the ideal
run, the same budget for every law), on the ideal plant (one deterministic run) and on the field
plant of ``path1_rear_field`` (hydraulic steering with dead time, RTK GNSS at 10 Hz with noise,
bias, latency and dropouts, grass sideslip; on flat ground, see :func:`field_plant`; a Monte
Carlo over seeds).

Experiment 2 (prediction horizon, path 2 = L1 C1 C2 L2 C3 L3, scenario ``path2_rear``, implement
(−2.0, −0.5)): s_h from 0.5 to 3.5 m with the λ, k_θ and s_t = 0.10 m of the paper's Table 2,
on the ideal plant and the field plant (Monte Carlo); plus, as a sensitivity check that separates
the horizon from the retuned gains, a finer grid of s_h with the s_h = 2.0 m gains held fixed.

The figures, the tables (Markdown in the report, tidy CSV beside it) and ``results.json`` are
all made from the same numbers, and the report compares them with the paper's statements,
saying plainly where our simulation disagrees. Runs go through :mod:`~offset_tracking.studies.sweep`:
in parallel, cached (a second ``reproduce`` only rebuilds the report), optionally on Dask.

Statistics: for one run, the median and quartiles are those of |e_I| over the run's samples
(every control step, i.e. uniform in distance at constant speed), the peak is max |e_I|. Across
the seeds of a Monte Carlo we report the median over runs of each of these (and, for the peak,
its quartiles across runs).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Any, Callable

import numpy as np

from ..controllers import LawParams
from ..io.tables import json_text, read_table, write_table
from ..plotting import plot_horizon, plot_trajectories, plot_validation
from ..scenario import Scenario, load_scenario, plant_sections
from ..simulation import RunResult, simulate
from .sweep import Sweep, SweepResult, apply_changes, code_fingerprint, parallel_map, run_sweep, summarise, zipped
from .tuning import tune

__all__ = ["ReproduceConfig", "Report", "reproduce", "PAPER_METHODS", "TABLE2", "PAPER_CLAIMS",
           "field_plant"]

#: The methods compared in the paper's Experiment 1.
PAPER_METHODS = ("lateral_servoing", "backstepping", "optimal_predictive")

#: Table 2 of the paper: s_h (m) → λ (1/m), k_θ (1/m); s_t = 0.10 m for all.
TABLE2 = {0.5: (0.15, 0.35), 1.0: (0.15, 0.35), 1.5: (0.175, 0.35), 2.0: (0.175, 0.4),
          2.5: (0.2, 0.4), 3.0: (0.2, 0.6), 3.5: (0.2, 0.6)}
TABLE2_STEP = 0.10

#: What the paper states, with the criterion we use to call our number in agreement.
PAPER_CLAIMS = {
    "peak_optimal": ("peak |e_I| of the optimal law ≈ 0.15 m", (0.10, 0.20)),
    "peak_others": ("peak |e_I| of lateral servoing and backstepping ≈ 0.6 m", (0.40, 0.80)),
    "reduction": ("optimal peak ≈ 75 % lower than each of the others'", (60.0, 90.0)),
    "median_zero": ("median e_I near zero (signed median within ±2 cm, median |e_I| below 5 cm)", (0.02, 0.05)),
    "best_horizon": ("optimal horizon ≈ 2.0 m (= |I_s|)", (1.5, 2.5)),
}

SIDES = ("front", "rear")


def field_plant(scenario: Scenario, slope: float = 0.0) -> Scenario:
    """``scenario`` on the field plant of the built-in ``path1_rear_field`` (its actuator, GNSS and
    grass sideslip), on flat ground by default (``slope`` in rad; the built-in field scenario's
    0.1 rad cross slope adds a steady sideslip that no law here without slip compensation rejects,
    and the paper reports a median near zero, so its field was taken as flat), renamed
    ``NAME_field``. It is the scorecard's ``field_flat`` plant (:data:`~offset_tracking.scenario.PLANTS`)."""
    sections = plant_sections("field_flat")
    sections["slip"]["slope"] = slope
    return scenario.with_changes(name=f"{scenario.name}_field", **sections)


@dataclass
class ReproduceConfig:
    """How much work: ``seeds`` per Monte Carlo point, the tuning ``tune_budget`` (simulations per
    law and implement), ``workers`` local processes, or a Dask ``scheduler`` address."""

    seeds: int = 20
    tune_budget: int = 150
    workers: int = field(default_factory=lambda: max(1, os.cpu_count() or 1))
    scheduler: str | None = None
    cache: FilePath | None = None
    fine_horizons: tuple[float, ...] = tuple(float(h) for h in np.round(np.arange(0.25, 4.01, 0.25), 2))
    quick: bool = False

    @classmethod
    def quick_mode(cls, **overrides: Any) -> "ReproduceConfig":
        """A few seconds' worth, for tests: 2 seeds, a token tuning, 4 fine horizons."""
        return cls(**{"seeds": 2, "tune_budget": 12, "fine_horizons": (1.0, 2.0, 3.0, 4.0), "quick": True,
                      **overrides})


Progress = Callable[[str, int, int], None]


@dataclass
class Report:
    """Everything the report shows: the tables (lists of rows), the claims, and the files."""

    exp1: list[dict]
    exp2: list[dict]
    exp2_fine: list[dict]
    tuned: dict[str, dict[str, dict]]
    claims: list[dict]
    best_horizon: dict[str, float]
    files: list[FilePath]
    seconds: float
    config: ReproduceConfig


# ---- tuning ----------------------------------------------------------------------------------------

def _tune_job(args: tuple) -> tuple[str, str, dict, float, float]:
    side, law, budget = args
    result = tune(load_scenario(f"path1_{side}"), law, budget=budget, seed=0)
    return side, law, result.best.model_dump(), result.start_value, result.best_value


def _tuned_gains(config: ReproduceConfig, progress: Progress | None) -> dict[str, dict[str, dict]]:
    """``tuned[side][law] = {"params", "start", "best"}``, cached under the config's cache folder
    (keyed by the budget and the code's fingerprint)."""
    cache_file = None
    if config.cache is not None:
        cache_file = FilePath(config.cache) / f"tuning-{config.tune_budget}-{code_fingerprint()[:16]}.json"
        if cache_file.exists():
            return json.loads(cache_file.read_text(encoding="utf-8"))
    jobs = [(side, law, config.tune_budget) for side in SIDES for law in PAPER_METHODS]
    tuned: dict[str, dict[str, dict]] = {side: {} for side in SIDES}
    if progress:
        progress("tuning the gains (Experiment 1)", 0, len(jobs))
    workers = min(config.workers, len(jobs))
    outcomes = []
    # the pool stops at once on Ctrl-C (parallel_map), instead of finishing every tuning first
    for k, out in enumerate(parallel_map(_tune_job, jobs, workers) if workers > 1 else map(_tune_job, jobs)):
        outcomes.append(out)
        if progress:
            progress("tuning the gains (Experiment 1)", k + 1, len(jobs))
    for side, law, params, start, best in outcomes:
        tuned[side][law] = {"params": params, "start": start, "best": best}
    if cache_file is not None:
        cache_file.parent.mkdir(parents=True, exist_ok=True)
        cache_file.write_text(json_text(tuned, indent=1), encoding="utf-8")
    return tuned


# ---- the experiments -----------------------------------------------------------------------------

def _controller_point(params: LawParams | dict, tag: str) -> dict:
    values = params if isinstance(params, dict) else params.model_dump()
    return {"tag": tag, **{f"controller.{k}": v for k, v in values.items()}}


def _sweep(scenario: Scenario, points: list[dict], seeds: range | list[int], config: ReproduceConfig,
           label: str, progress: Progress | None) -> SweepResult:
    cb = (lambda d, n: progress(label, d, n)) if progress else None
    return run_sweep(Sweep(scenario, points, seeds), workers=config.workers, cache=config.cache,
                     scheduler=config.scheduler, progress=cb)


def _exp1_points(side: str, tuned: dict) -> list[dict]:
    base = load_scenario(f"path1_{side}")
    points = []
    for gains in ("paper", "tuned"):
        for law in PAPER_METHODS:
            params = base.params_for(law) if gains == "paper" else tuned[side][law]["params"]
            points.append(_controller_point(params, f"{gains}:{law}"))
    return points


def _exp2_points(fine_horizons: tuple[float, ...]) -> dict[str, list[dict]]:
    horizons = list(TABLE2)
    table = zipped({"controller.horizon": horizons,
                    "controller.convergence_rate": [TABLE2[h][0] for h in horizons],
                    "controller.heading_gain": [TABLE2[h][1] for h in horizons],
                    "controller.horizon_step": [TABLE2_STEP] * len(horizons)})
    lam, k_theta = TABLE2[2.0]
    fixed = [{"controller.horizon": h, "controller.convergence_rate": lam, "controller.heading_gain": k_theta,
              "controller.horizon_step": TABLE2_STEP} for h in fine_horizons]
    return {"exp2": table, "exp2_fixed": fixed}


def _run_experiments(config: ReproduceConfig, tuned: dict, progress: Progress | None) -> list[dict]:
    """Every run of both experiments as one tidy table: a row per run and path segment, with the
    columns ``experiment`` (exp1, exp2, exp2_fixed), ``side``, ``plant`` and the sweep's."""
    rows: list[dict] = []
    plants = (("ideal", lambda sc: sc, [0]), ("field", field_plant, list(range(config.seeds))))
    for side in SIDES:
        base = load_scenario(f"path1_{side}")
        for plant, make, seeds in plants:
            result = _sweep(make(base), _exp1_points(side, tuned), seeds, config,
                            f"Experiment 1, {side} implement, {plant} plant", progress)
            rows += [{"experiment": "exp1", "side": side, "plant": plant, **r} for r in result.rows]
    base = load_scenario("path2_rear")
    for plant, make, seeds in plants:
        for experiment, points in _exp2_points(config.fine_horizons).items():
            label = "Table 2 gains" if experiment == "exp2" else "fixed gains"
            result = _sweep(make(base), points, seeds, config, f"Experiment 2, {plant} plant, {label}", progress)
            rows += [{"experiment": experiment, "side": "rear", "plant": plant, **r} for r in result.rows]
    return rows


def exp1_summary(table: list[dict]) -> list[dict]:
    """Experiment 1 per side, gains (paper/tuned), plant (ideal/field) and method, from the tidy
    table: the statistics of :func:`~offset_tracking.studies.sweep.summarise` and the signed median."""
    rows = []
    sel = [r for r in table if r["experiment"] == "exp1"]
    for s in summarise(sel, by=["side", "plant", "tag"]):
        gains, law = s["tag"].split(":")
        runs = [r for r in sel if r["segment"] == "all" and (r["side"], r["plant"], r["tag"]) ==
                (s["side"], s["plant"], s["tag"])]
        rows.append({"side": s["side"], "gains": gains, "plant": s["plant"], "method": law,
                     "runs": s["runs"], "reached_end": s["reached_end"],
                     "max_abs": s["max_abs"], "max_abs_q25": s["max_abs_q25"], "max_abs_q75": s["max_abs_q75"],
                     "median_abs": s["median_abs"], "q25_abs": s["q25_abs"], "q75_abs": s["q75_abs"],
                     "median_signed": float(np.median([r["median"] for r in runs]))})
    order = {(side, plant, gains, law): i for i, (plant, side, gains, law) in enumerate(
        (p, sd, g, m) for p in ("ideal", "field") for sd in SIDES for g in ("paper", "tuned") for m in PAPER_METHODS)}
    return sorted(rows, key=lambda r: order[(r["side"], r["plant"], r["gains"], r["method"])])


def exp2_summary(table: list[dict], experiment: str = "exp2") -> list[dict]:
    """Experiment 2 per plant and s_h (``experiment`` = exp2 for Table 2's gains, exp2_fixed for
    the fixed gains), from the tidy table."""
    sel = [r for r in table if r["experiment"] == experiment]
    out = []
    for s in summarise(sel, by=["plant", "controller.horizon", "controller.convergence_rate",
                                "controller.heading_gain"]):
        out.append({"plant": s["plant"], "horizon": s["controller.horizon"],
                    "convergence_rate": s["controller.convergence_rate"],
                    "heading_gain": s["controller.heading_gain"], "runs": s["runs"],
                    "reached_end": s["reached_end"], "median_abs": s["median_abs"],
                    "q25_abs": s["q25_abs"], "q75_abs": s["q75_abs"], "max_abs": s["max_abs"]})
    return out


def _figure_runs(tuned: dict) -> dict[str, dict[str, RunResult]]:
    """The seed-0 runs of Experiment 1 whose logs the figures draw, keyed ``side/plant/gains``."""
    runs: dict[str, dict[str, RunResult]] = {}
    for side in SIDES:
        base = load_scenario(f"path1_{side}")
        for plant, scenario in (("ideal", base), ("field", field_plant(base))):
            for point in _exp1_points(side, tuned):
                gains, law = point["tag"].split(":")
                if (plant, gains) == ("field", "tuned"):
                    continue
                sc = apply_changes(scenario, {**point, "simulation.seed": 0})
                runs.setdefault(f"{side}/{plant}/{gains}", {})[law] = simulate(sc)
    return runs


def best_horizons(rows: list[dict]) -> dict[str, float]:
    """Per plant, the s_h whose median |e_I| is smallest."""
    out = {}
    for plant in dict.fromkeys(r["plant"] for r in rows):
        rs = [r for r in rows if r["plant"] == plant]
        out[plant] = float(min(rs, key=lambda r: r["median_abs"])["horizon"])
    return out


# ---- claims -------------------------------------------------------------------------------------

def _verdict(value: float, bounds: tuple[float, float]) -> str:
    return "agrees" if bounds[0] <= value <= bounds[1] else "disagrees"


def _claims(exp1: list[dict], best: dict[str, float]) -> list[dict]:
    """Our numbers against each statement of the paper, per implement side and plant (Table 1 gains,
    the paper's conditions), with the criterion and the verdict."""
    out = []

    def row(claim: str, where: str, value: float, text: str) -> None:
        statement, bounds = PAPER_CLAIMS[claim]
        out.append({"claim": claim, "statement": statement, "where": where, "ours": value, "ours_text": text,
                    "criterion": f"{bounds[0]:g} … {bounds[1]:g}", "verdict": _verdict(value, bounds)})

    for plant in ("ideal", "field"):
        for side in SIDES:
            sel = {r["method"]: r for r in exp1 if r["side"] == side and r["plant"] == plant and r["gains"] == "paper"}
            opt = sel["optimal_predictive"]["max_abs"]
            others = {m: sel[m]["max_abs"] for m in PAPER_METHODS if m != "optimal_predictive"}
            where = f"{side}, {plant}"
            row("peak_optimal", where, opt, f"{opt:.3f} m")
            for m, v in others.items():
                row("peak_others", f"{where}, {m}", v, f"{v:.3f} m")
            for m, v in others.items():  # against each baseline: a failing one would flatter the law
                reduction = 100.0 * (1.0 - opt / v) if v > 0 else math.nan
                lost = sel[m]["runs"] - sel[m]["reached_end"]
                note = f"; {m} lost the path in {lost} of {sel[m]['runs']} runs" if lost else ""
                row("reduction", f"{where}, vs {m}", reduction, f"{reduction:.1f} % ({opt:.3f} m vs {v:.3f} m{note})")
            med = sel["optimal_predictive"]
            ok = abs(med["median_signed"]) <= PAPER_CLAIMS["median_zero"][1][0] and \
                med["median_abs"] <= PAPER_CLAIMS["median_zero"][1][1]
            out.append({"claim": "median_zero", "statement": PAPER_CLAIMS["median_zero"][0], "where": where,
                        "ours": med["median_signed"],
                        "ours_text": f"median e_I {med['median_signed']:+.4f} m, median |e_I| {med['median_abs']:.4f} m",
                        "criterion": "|median| ≤ 0.02, median |e_I| ≤ 0.05",
                        "verdict": "agrees" if ok else "disagrees"})
    for plant, h in best.items():
        row("best_horizon", f"rear, {plant}", h, f"{h:.1f} m")
    return out


# ---- the report ---------------------------------------------------------------------------------

def _fmt(x: float, digits: int = 4) -> str:
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}f}"


def _exp1_table(rows: list[dict], plant: str) -> list[str]:
    spread = plant == "field"
    head = ("| implement | gains | method | max \\|e_I\\| (m) | " + ("peak q25–q75 across seeds (m) | " if spread else "")
            + "median \\|e_I\\| (m) | q25 \\|e_I\\| (m) | q75 \\|e_I\\| (m) | median e_I (m) | runs reaching the end |")
    lines = [head, "|" + "---|" * 3 + "---:|" * (6 + spread)]
    for r in rows:
        if r["plant"] != plant:
            continue
        cells = [r["side"], r["gains"], r["method"], _fmt(r["max_abs"])]
        if spread:
            cells.append(f"{_fmt(r['max_abs_q25'])}–{_fmt(r['max_abs_q75'])}")
        cells += [_fmt(r["median_abs"]), _fmt(r["q25_abs"]), _fmt(r["q75_abs"]), f"{r['median_signed']:+.4f}",
                  f"{r['reached_end']}/{r['runs']}"]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _exp2_table(rows: list[dict], best: dict[str, float]) -> list[str]:
    lines = ["| s_h (m) | λ (1/m) | k_θ (1/m) | ideal: median \\|e_I\\| (m) | ideal: q25–q75 (m) | ideal: max (m) | "
             "field: median \\|e_I\\| (m) | field: q25–q75 (m) | field: max (m) |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    by = {(r["plant"], r["horizon"]): r for r in rows}
    for h in sorted({r["horizon"] for r in rows}):
        i, f = by.get(("ideal", h)), by.get(("field", h))
        cells = [f"{h:.1f}", f"{i['convergence_rate']:g}", f"{i['heading_gain']:g}"]
        for plant, r in (("ideal", i), ("field", f)):
            mark = " **(best)**" if best.get(plant) == h else ""
            cells += [_fmt(r["median_abs"]) + mark, f"{_fmt(r['q25_abs'])}–{_fmt(r['q75_abs'])}", _fmt(r["max_abs"])]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _tuned_table(tuned: dict) -> list[str]:
    lines = ["| implement | method | tuned gains | peak, Table 1 gains (m) | peak, tuned (m) |",
             "|---|---|---|---:|---:|"]
    for side in SIDES:
        for law in PAPER_METHODS:
            t = tuned[side][law]
            gains = ", ".join(f"{k} {v:.3g}" for k, v in t["params"].items()
                              if k in ("convergence_rate", "heading_gain", "horizon", "lateral_gain"))
            lines.append(f"| {side} | {law} | {gains} | {_fmt(t['start'])} | {_fmt(t['best'])} |")
    return lines


def _cell(text: str) -> str:
    """Text safe inside a Markdown table cell."""
    return text.replace("|", "\\|")


def _claims_section(claims: list[dict]) -> list[str]:
    lines = ["| paper's statement | where (implement, plant) | ours | criterion | verdict |", "|---|---|---|---|---|"]
    for c in claims:
        lines.append(f"| {_cell(c['statement'])} | {c['where']} | {_cell(c['ours_text'])} | {_cell(c['criterion'])} "
                     f"| {c['verdict']} |")
    lines.append("")
    bad = [c for c in claims if c["verdict"] == "disagrees"]
    if not bad:
        lines.append("Every statement of the paper is matched by our simulation within the criteria above.")
        return lines
    lines.append("**Where our simulation disagrees with the paper**, in plain words:")
    lines.append("")
    for c in bad:
        lines.append(f"- *{_cell(c['statement'])}* — {c['where']}: we get {_cell(c['ours_text'])} "
                     f"(criterion {_cell(c['criterion'])}).")
    lines += ["", "Why this can differ: the paper's path dimensions, robot, steering actuator and ground are not "
              "given in full, so path 1 and path 2 and the plants here are our reconstructions (README, "
              "\"Built-in scenarios\"); the paper's lateral servoing and backstepping are described by reference to "
              "its predecessor and are our reconstructions too (docs/laws.md); its peaks are field measurements "
              "of single runs, ours are simulated (ideal plant: one deterministic run; field plant: the median "
              "over seeds)."]
    return lines


def _fixed_gains_sentence(best: dict[str, float]) -> str:
    lo, hi = PAPER_CLAIMS["best_horizon"][1]
    where = ", ".join(f"s_h = {h:.2f} m ({plant} plant)" for plant, h in best.items())
    if all(lo <= h <= hi for h in best.values()):
        verdict = (f"within {lo:g}–{hi:g} m as well, so the optimum near |I_s| is not only an effect of "
                   "retuning the gains for each horizon")
    else:
        verdict = (f"not everywhere within {lo:g}–{hi:g} m: part of the optimum seen with Table 2 comes from "
                   "retuning the gains for each horizon")
    return f"With the gains held fixed (the s_h = 2.0 m row of Table 2) the smallest median \\|e_I\\| is at {where}: {verdict}."


def _write_report(out: FilePath, rep: Report, figures: dict[str, FilePath]) -> FilePath:
    cfg = rep.config
    rel = {k: v.relative_to(out).as_posix() for k, v in figures.items()}
    lines = [
        "# Reproducing the paper: optimal predictive control of an offset point",
        "",
        f"Generated by `offset-tracking reproduce{' --quick' if cfg.quick else ''}` (offset-tracking, code "
        f"fingerprint `{code_fingerprint()[:12]}`) in {rep.seconds:.0f} s: {cfg.seeds} seeds per field-plant point, "
        f"a tuning budget of {cfg.tune_budget} simulations per law and implement. Every number below is in "
        "the tidy tables beside this file (`runs.csv`: every run and segment; `exp1.csv`, `exp2.csv`, `exp2_fixed_gains.csv`, `results.json`); "
        "the statistics are defined in the module docstring of `offset_tracking.studies.reproduce`.",
        "",
        "Plants: *ideal* = the kinematic bicycle with a first-order steering lag (τ 0.3 s) and rate limit "
        "(0.5 rad/s), exact measurements; *field* = the built-in `path1_rear_field` plant (hydraulic steering "
        "τ 0.4 s, 0.25 rad/s, dead time 0.25 s, dead band and bias; RTK GNSS 10 Hz σ 1.5 cm with bias, "
        "latency 50 ms and 1 % dropouts; grass sideslip, flat ground), a Monte Carlo over seeds.",
        "",
        "## Comparison with the paper's statements",
        "",
        *_claims_section(rep.claims),
        "",
        "## Experiment 1: validation on path 1",
        "",
        "Implement lateral error along the path (front implement on top, rear below) and its distribution "
        "per method, Table 1 gains, ideal plant:",
        "",
        f"![Experiment 1, Table 1 gains, ideal plant]({rel['exp1_paper_ideal']})",
        "",
        "The same on the field plant (seed 0):",
        "",
        f"![Experiment 1, Table 1 gains, field plant]({rel['exp1_paper_field']})",
        "",
        "With the fairly tuned gains, ideal plant:",
        "",
        f"![Experiment 1, tuned gains, ideal plant]({rel['exp1_tuned_ideal']})",
        "",
        "### Ideal plant",
        "",
        *_exp1_table(rep.exp1, "ideal"),
        "",
        f"### Field plant (median over {cfg.seeds} seeds)",
        "",
        *_exp1_table(rep.exp1, "field"),
        "",
        "### The tuned gains (ideal plant, minimising the peak |e_I|)",
        "",
        *_tuned_table(rep.tuned),
        "",
        "## Experiment 2: the prediction horizon on path 2",
        "",
        "Median |e_I| over the run with its 25–75 % band against s_h (rear implement (−2.0, −0.5)); solid: "
        "the gains of the paper's Table 2 for each s_h; dashed: the s_h = 2.0 m gains held fixed.",
        "",
        f"![Experiment 2]({rel['exp2']})",
        "",
        *_exp2_table(rep.exp2, rep.best_horizon),
        "",
        "Best horizon (smallest median \\|e_I\\|, Table 2 gains): "
        + ", ".join(f"{plant} plant {h:.1f} m" for plant, h in rep.best_horizon.items())
        + "; the paper finds 2.0 m, the implement's longitudinal offset.",
        "",
        _fixed_gains_sentence(best_horizons(rep.exp2_fine)),
        "",
        "| s_h (m) | ideal: median \\|e_I\\| (m) | ideal: max (m) | field: median \\|e_I\\| (m) | field: max (m) |",
        "|---:|---:|---:|---:|---:|",
    ]
    fine = {(r["plant"], r["horizon"]): r for r in rep.exp2_fine}
    for h in sorted({r["horizon"] for r in rep.exp2_fine}):
        i, f = fine[("ideal", h)], fine[("field", h)]
        lines.append(f"| {h:.2f} | {_fmt(i['median_abs'])} | {_fmt(i['max_abs'])} | {_fmt(f['median_abs'])} | "
                     f"{_fmt(f['max_abs'])} |")
    lines += ["", f"![Path 2 with the best horizon]({rel['exp2_path']})", ""]
    file = out / "report.md"
    file.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return file


def reproduce(out: str | FilePath = "out/reproduce", config: ReproduceConfig | None = None,
              progress: Progress | None = None) -> Report:
    """Run both experiments and write ``out/report.md`` with its figures and tables."""
    config = config or ReproduceConfig()
    if config.seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {config.seeds}")
    out = FilePath(out)
    out.mkdir(parents=True, exist_ok=True)
    if config.cache is None:
        config.cache = out / "cache"
    tic = time.perf_counter()
    tuned = _tuned_gains(config, progress)
    runs_file = write_table(out / "runs.csv", _run_experiments(config, tuned, progress))
    table = read_table(runs_file)  # the summaries, and so the figures and the report, read the tidy table
    exp1, exp2, exp2_fine = exp1_summary(table), exp2_summary(table), exp2_summary(table, "exp2_fixed")
    runs = _figure_runs(tuned)
    best = best_horizons(exp2)
    claims = _claims(exp1, best)
    figures = {}
    for gains, plant in (("paper", "ideal"), ("paper", "field"), ("tuned", "ideal")):
        panels = {f"{side} implement": runs[f"{side}/{plant}/{gains}"] for side in SIDES}
        figures[f"exp1_{gains}_{plant}"] = plot_validation(panels, out / f"exp1_{gains}_{plant}.png")
    figures["exp2"] = plot_horizon(exp2, exp2_fine, implement_offset=2.0, file=out / "exp2_horizon.png")
    path2 = load_scenario("path2_rear")
    h = best["ideal"]
    best_run = simulate(apply_changes(path2, {"controller.horizon": h, "controller.convergence_rate": TABLE2[h][0],
                                              "controller.heading_gain": TABLE2[h][1]}))
    figures["exp2_path"] = plot_trajectories(best_run.path, {f"s_h = {h:.1f} m": best_run}, out / "exp2_path.png")
    files = [runs_file, write_table(out / "exp1.csv", exp1), write_table(out / "exp2.csv", exp2),
             write_table(out / "exp2_fixed_gains.csv", exp2_fine)]
    report = Report(exp1, exp2, exp2_fine, tuned, claims, best, [], time.perf_counter() - tic, config)
    results = {"exp1": exp1, "exp2": exp2, "exp2_fixed_gains": exp2_fine, "tuned": tuned, "claims": claims,
               "best_horizon": best, "seeds": config.seeds, "tune_budget": config.tune_budget,
               "code": code_fingerprint()}
    (out / "results.json").write_text(json_text(results, indent=1), encoding="utf-8")  # NaN as null
    files.append(out / "results.json")
    files.append(_write_report(out, report, figures))
    report.files = [*files, *figures.values()]
    report.seconds = time.perf_counter() - tic
    return report
