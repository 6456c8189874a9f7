"""The scorecard: every law on every scenario of the library, on three plants, over seeds.

laws × scenarios × plants (:data:`~offset_tracking.scenario.PLANTS`: ideal, field_flat,
field_slope) × seeds, run through the sweep engine (:func:`~offset_tracking.studies.sweep.run_sweeps`:
one process pool or Dask cluster for every job, finished runs cached), into

* one tidy table (:data:`COLUMNS`): a row per run and path segment, with the scenario, the law, the
  plant, the seed, the termination, the verdict (``degraded`` for a run that reached the end
  saturating or off the path for long: :class:`~offset_tracking.metrics.VerdictParams`), the count
  of each controller status, peak / median / p95 |e_I| (m), the saturated share of the steps and
  the controller's median time per step (µs);
* a Markdown scorecard (:meth:`Scorecard.markdown`): the best laws' table, then a table per plant
  (laws as rows, scenarios as columns, "peak / median" per cell, lost and degraded cells marked),
  and the list of every lost or degraded cell with the evidence;
* a figure (:func:`~offset_tracking.plotting.plot_scorecard`): heat maps of the peak per law and
  scenario, one panel per plant, lost and degraded cells hatched.

A law runs with the scenario's own parameters for it, else the paper's or its defaults
(:meth:`Scenario.params_for`). A run on a plant where nothing is random (the ideal plant of the
library: ideal GNSS, no encoder noise) is the same for every seed, so it runs once, with the first
seed. A cell's peak and median are the median over its seeds of each run's peak and median |e_I|.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Callable, Mapping, Sequence

import numpy as np

from ..controllers import LAWS, Status
from ..io.tables import write_table
from ..metrics import VerdictParams
from ..scenario import PLANTS, Scenario, ScenarioError, builtin_scenarios, load_scenario, with_plant
from ..scenario.plants import is_deterministic
from .sweep import STAT_COLUMNS, Sweep, run_sweeps

__all__ = ["DEFAULT_LAWS", "IMPLEMENT_LAWS", "implement_scenarios", "QUICK_LAWS", "QUICK_SCENARIOS", "DEFAULT_SEEDS", "COLUMNS", "Cell", "Scorecard",
           "scorecard", "library_scenarios", "resolve_laws", "resolve_scenarios", "resolve_plants"]

#: The laws for an implement that moves (towed, side-shift; docs/implements.md): ``laws="implements"``
#: with the steering-only comparison, ``optimal_preview``. On a mounted implement they fall back to
#: a law already in the default set, so the default scorecard leaves them out.
IMPLEMENT_LAWS = ("towed_path_shift", "towed_preview", "sideshift_coordinated", "sideshift_only", "optimal_preview")
#: The laws of the default scorecard: every law but the NMPC (~10 ms per step today: the library
#: on one plant and seed would take it about 9 minutes) and the moving implements' own;
#: ``laws="all"`` adds them.
DEFAULT_LAWS = tuple(law for law in LAWS if law != "nmpc" and law not in IMPLEMENT_LAWS[:-1])
#: ``quick``: the paper's law, ours, the paper's with the sideslip observer, and the
#: predecessor's backstepping with it (which oscillates and loses paths: the verdicts get tested).
QUICK_LAWS = ("optimal_predictive", "optimal_preview", "optimal_predictive_slip", "backstepping_slip")
#: ``quick``: one scenario of each kind of the library, front and rear implements mixed.
QUICK_SCENARIOS = ("row_offset_rear", "sinuous_row_front", "s_bends_rear_v2", "uturn_front",
                   "uturn_semicircle_rear", "long_pass_rear", "coverage_front", "side_tool_rear")
#: Seeds per cell on a plant with random effects (the field plants).
DEFAULT_SEEDS = 5

_STATUS_COLUMNS = tuple(f"status_{s.value}" for s in Status)
#: Columns of the tidy table, in order (statistics in m; see the module docstring).
COLUMNS = ("scenario", "law", "plant", "seed", "termination", "verdict", "degraded_by", "segment", "steps",
           "travelled", *_STATUS_COLUMNS, *STAT_COLUMNS, "saturated", "saturated_share", "saturated_distance",
           "over_threshold_distance", "us_per_step")

#: Typical controller time per step (µs) of the slow laws, to start the slowest jobs first.
_LAW_COST_US = {"nmpc": 10_000.0, "pure_pursuit": 72.0, "pure_pursuit_offset": 117.0, "stanley": 25.0,
                "optimal_preview": 11.0}


def library_scenarios() -> list[str]:
    """The built-in scenario library (docs/scenarios.md): every built-in scenario but the paper's
    paths 1 and 2 (``path1_*``, ``path2_*``).

    Returns
    -------
    list of str
        Scenario names, sorted.
    """
    return [n for n in builtin_scenarios() if not n.startswith(("path1_", "path2_")) and not n.endswith(_MOVING)]


#: Name endings of the built-in scenarios with an implement that moves.
_MOVING = ("_towed", "_sideshift")


def implement_scenarios() -> list[str]:
    """The built-in scenarios with an implement that moves (``*_towed``, ``*_sideshift``;
    docs/implements.md), path 1's included.

    Returns
    -------
    list of str
        Scenario names, sorted.
    """
    return [n for n in builtin_scenarios() if n.endswith(_MOVING)]


def _resolve(spec: str | Sequence[str] | None, what: str, aliases: Mapping[str, Sequence[str]],
             known: Sequence[str] | None) -> list[str]:
    """Names from a list or a comma-separated text: None is the first alias, an alias alone its
    names; else each must be one of ``known`` (None: anything), each name kept once."""
    if spec is None:
        names = [next(iter(aliases))]
    else:
        names = [s.strip() for s in (spec.split(",") if isinstance(spec, str) else spec) if s.strip()]
    if len(names) == 1 and names[0] in aliases:
        return list(aliases[names[0]])
    if not names:
        raise ValueError(f"no {what} given")
    unknown = [n for n in names if known is not None and n not in known]
    if unknown:
        raise ValueError(f"unknown {what}(s) {', '.join(unknown)}; known: {', '.join(known or ())} "
                         f"(or {', '.join(aliases)})")
    return list(dict.fromkeys(names))


def resolve_laws(spec: str | Sequence[str] | None) -> list[str]:
    """Law names from a list or a comma-separated text, in the order given; None or ``"default"``
    is :data:`DEFAULT_LAWS`, ``"all"`` every law (the NMPC too), ``"quick"`` :data:`QUICK_LAWS`,
    ``"implements"`` :data:`IMPLEMENT_LAWS`. An unknown law raises ValueError."""
    return _resolve(spec, "law", {"default": DEFAULT_LAWS, "all": tuple(LAWS), "quick": QUICK_LAWS,
                                  "implements": IMPLEMENT_LAWS}, list(LAWS))


def resolve_scenarios(spec: str | Sequence[str] | None) -> list[str]:
    """Built-in scenario names or TOML files from a list or a comma-separated text, in the order
    given; None or ``"library"`` is :func:`library_scenarios`, ``"quick"`` :data:`QUICK_SCENARIOS`,
    ``"implements"`` :func:`implement_scenarios`."""
    return _resolve(spec, "scenario", {"library": library_scenarios(), "quick": QUICK_SCENARIOS,
                                       "implements": implement_scenarios()}, None)


def resolve_plants(spec: str | Sequence[str] | None) -> list[str]:
    """Plant names from a list or a comma-separated text, in :data:`~offset_tracking.scenario.PLANTS`'s
    order; None or ``"all"`` is every plant. An unknown plant raises ValueError."""
    chosen = _resolve(spec, "plant", {"all": tuple(PLANTS)}, list(PLANTS))
    return [p for p in PLANTS if p in chosen]


@dataclass(frozen=True)
class Cell:
    """One law on one scenario and plant, over its seeds.

    Parameters
    ----------
    runs : int
        Runs (seeds).
    lost : int
        Runs that ended ``lost_path`` or ``timeout``.
    degraded : int
        Runs that reached the end ``degraded``.
    peak : float
        Median over the runs of each run's peak |e_I| (m).
    median : float
        Median over the runs of each run's median |e_I| (m).
    peak_worst : float
        The largest peak |e_I| of its runs (m).
    """

    runs: int
    lost: int
    degraded: int
    peak: float
    median: float
    peak_worst: float

    @property
    def state(self) -> str:
        """``"lost"`` when a run was lost, else ``"degraded"`` when one was degraded, else ``"end"``."""
        return "lost" if self.lost else "degraded" if self.degraded else "end"

    def text(self, digits: int = 3) -> str:
        """The Markdown cell: ``peak / median``, prefixed **lost k/n** or *degraded k/n*.

        Parameters
        ----------
        digits : int, default 3
            Decimals of the numbers (m).

        Returns
        -------
        str
            The cell's text.
        """
        numbers = f"{self.peak:.{digits}f} / {self.median:.{digits}f}"
        marks = []
        if self.lost:
            marks.append(f"**lost {self.lost}/{self.runs}**")
        if self.degraded:
            marks.append(f"*degraded {self.degraded}/{self.runs}*")
        return " ".join([*marks, numbers])


@dataclass
class Scorecard:
    """The runs of a scorecard and its summaries.

    Parameters
    ----------
    rows : list of dict
        The tidy table (:data:`COLUMNS`): a row per run and segment.
    laws : list of str
        The laws, in the order asked for.
    scenarios : list of str
        The scenario names, in the order asked for.
    plants : list of str
        The plants.
    seeds : list of int
        The seeds of a plant with random effects (a deterministic one runs the first only).
    seconds : float, default nan
        Wall time of the runs (s).
    computed : int, default 0
        Runs simulated.
    cached : int, default 0
        Runs read from the cache.
    workers : int, default 1
        Local processes used (or 0 on a Dask cluster).
    single_seed : list of str, default []
        The plants on which every scenario was deterministic (one run per cell).
    """

    rows: list[dict]
    laws: list[str]
    scenarios: list[str]
    plants: list[str]
    seeds: list[int]
    seconds: float = float("nan")
    computed: int = 0
    cached: int = 0
    workers: int = 1
    single_seed: list[str] = field(default_factory=list)
    _cells: dict = field(default_factory=dict, repr=False)

    def runs(self) -> list[dict]:
        """The whole-run rows (``segment == "all"``), one per run.

        Returns
        -------
        list of dict
            The rows, in the table's order.
        """
        return [r for r in self.rows if r["segment"] == "all"]

    def cell(self, plant: str, law: str, scenario: str) -> Cell | None:
        """One law on one scenario and plant, over its seeds.

        Parameters
        ----------
        plant : str
            A plant of the scorecard.
        law : str
            A law of the scorecard.
        scenario : str
            A scenario name of the scorecard.

        Returns
        -------
        Cell or None
            None when the scorecard has no such run.
        """
        if not self._cells:
            groups: dict[tuple, list[dict]] = {}
            for r in self.runs():
                groups.setdefault((r["plant"], r["law"], r["scenario"]), []).append(r)
            for key, rs in groups.items():
                peaks = np.array([float(r["max_abs"]) for r in rs])
                medians = np.array([float(r["median_abs"]) for r in rs])
                self._cells[key] = Cell(len(rs), sum(r["verdict"] in ("lost_path", "timeout") for r in rs),
                                        sum(r["verdict"] == "degraded" for r in rs), float(np.median(peaks)),
                                        float(np.median(medians)), float(peaks.max()))
        return self._cells.get((plant, law, scenario))

    def ranking(self) -> list[str]:
        """The laws, best first: fewest failed runs (lost or degraded), each cell weighing one
        whatever its number of seeds, summed over every plant and scenario; ties broken by the
        median over the cells of the peak |e_I|.

        Returns
        -------
        list of str
            Law names.
        """
        def score(law: str) -> tuple[float, float]:
            cells = [c for p in self.plants for s in self.scenarios if (c := self.cell(p, law, s)) is not None]
            failed = sum((c.lost + c.degraded) / c.runs for c in cells)
            return failed, float(np.median([c.peak for c in cells])) if cells else math.inf
        return sorted(self.laws, key=score)

    def failures(self) -> list[dict]:
        """Every cell with a lost or degraded run, with what the runs say.

        Returns
        -------
        list of dict
            Per cell: plant, law, scenario, runs, lost, degraded, ``where`` (the segments where
            the lost runs ended, after how many metres of travel and with which share of the steps
            saturated) and ``why`` (the degraded runs' criteria, their median saturated distance and
            share and their median distance with |e_I| above the threshold).
        """
        out = []
        by_run: dict[tuple, list[dict]] = {}
        for r in self.rows:
            by_run.setdefault((r["plant"], r["law"], r["scenario"], r["seed"]), []).append(r)
        for plant in self.plants:
            for law in self.laws:
                for scenario in self.scenarios:
                    c = self.cell(plant, law, scenario)
                    if c is None or c.state == "end":
                        continue
                    runs = [rs for (p, lw, s, _), rs in by_run.items() if (p, lw, s) == (plant, law, scenario)]
                    lost = [rs for rs in runs if rs[0]["verdict"] in ("lost_path", "timeout")]
                    degraded = [rs[0] for rs in runs if rs[0]["verdict"] == "degraded"]
                    where: dict[str, list[tuple[float, float]]] = {}
                    for rs in lost:
                        reached = [r["segment"] for r in rs[1:] if int(r["n"]) > 0]
                        seg = reached[-1] if reached else "start"
                        where.setdefault(seg, []).append((float(rs[0]["travelled"]), float(rs[0]["saturated_share"])))
                    why = ""
                    if degraded:
                        kinds = {k for r in degraded for k in str(r["degraded_by"]).split("+") if k}
                        sat = np.median([r["saturated_distance"] for r in degraded])
                        share = np.median([r["saturated_share"] for r in degraded])
                        over = np.median([r["over_threshold_distance"] for r in degraded])
                        why = "+".join(k for k in ("saturation", "error") if k in kinds) + ": "
                        why += f"saturated {sat:.0f} m ({100 * share:.0f} %), " if sat > 0 else ""
                        why += f"|e_I| over threshold for {over:.0f} m"
                    out.append({"plant": plant, "law": law, "scenario": scenario, "runs": c.runs, "lost": c.lost,
                                "degraded": c.degraded,
                                "where": "; ".join(f"{seg} ({len(d)}×, after {np.median([x for x, _ in d]):.0f} m, "
                                                   f"saturated {100 * np.median([y for _, y in d]):.0f} %)"
                                                   for seg, d in where.items()),
                                "why": why})
        return out

    def us_per_step(self, law: str) -> float:
        """Median over the law's runs of its median time per control step.

        Parameters
        ----------
        law : str
            A law of the scorecard.

        Returns
        -------
        float
            µs (NaN without runs).
        """
        t = [float(r["us_per_step"]) for r in self.runs() if r["law"] == law]
        return float(np.median(t)) if t else float("nan")

    # ---- Markdown ---------------------------------------------------------------------------

    def _seeds_text(self) -> str:
        n = len(self.seeds)
        if n == 1:
            return f"seed {self.seeds[0]}"
        return f"{n} seeds ({self.seeds[0]}–{self.seeds[-1]})"

    def plant_table(self, plant: str) -> str:
        """The Markdown table of one plant: laws as rows, scenarios as columns, "peak / median"
        per cell (lost and degraded cells marked), and the law's time per step.

        Parameters
        ----------
        plant : str
            A plant of the scorecard.

        Returns
        -------
        str
            The table.
        """
        lines = ["| law | " + " | ".join(self.scenarios) + " | µs/step |",
                 "|---|" + "---:|" * len(self.scenarios) + "---:|"]
        for law in self.laws:
            cells = [self.cell(plant, law, s) for s in self.scenarios]
            lines.append(f"| {law} | " + " | ".join(c.text() if c else "—" for c in cells)
                         + f" | {self.us_per_step(law):.0f} |")
        return "\n".join(lines) + "\n"

    def best_table(self, n: int = 4, plants: Sequence[str] = ("ideal", "field_slope")) -> str:
        """The best ``n`` laws (:meth:`ranking`) on ``plants``: a table per plant, scenarios as
        rows and the laws as columns, "peak / median" per cell (lost and degraded marked); the
        text the README carries.

        Parameters
        ----------
        n : int, default 4
            How many laws.
        plants : sequence of str, default ("ideal", "field_slope")
            The plants shown (those the scorecard ran).

        Returns
        -------
        str
            Markdown.
        """
        laws = self.ranking()[:n]
        out = []
        for plant in (p for p in plants if p in self.plants):
            seeds = ("one run per cell: nothing random" if plant in self.single_seed
                     else f"median over {self._seeds_text()}" if len(self.seeds) > 1 else self._seeds_text())
            out += [f"**{plant}**: {PLANTS[plant].description}; {seeds}. Peak / median |e_I| (m):", "",
                    "| scenario | " + " | ".join(laws) + " |", "|---|" + "---:|" * len(laws)]
            for s in self.scenarios:
                cells = [self.cell(plant, law, s) for law in laws]
                out.append(f"| {s} | " + " | ".join(c.text() if c else "—" for c in cells) + " |")
            out.append("")
        return "\n".join(out)

    def markdown(self) -> str:
        """The whole scorecard in Markdown: what ran, the best four laws, a table per plant, and
        every lost or degraded cell with the evidence.

        Returns
        -------
        str
            The document (``scorecard.md``).
        """
        n_runs = len(self.runs())
        where = f"{self.workers} local process(es)" if self.workers else "a Dask cluster"
        v = VerdictParams()
        lines = ["# Scorecard", "",
                 f"{len(self.laws)} laws × {len(self.scenarios)} scenarios × {len(self.plants)} plants; "
                 f"{self._seeds_text()} per cell on a plant with random effects, one run on a deterministic "
                 f"one: {n_runs} runs ({self.computed} computed, {self.cached} from the cache) in "
                 f"{self.seconds:.0f} s on {where}.", "",
                 "Cells: peak / median |e_I| (m) over the whole run (the median over the seeds of each run's "
                 "peak and of each run's median). **lost k/n**: k of the n runs ended lost_path (or timeout); "
                 "*degraded k/n*: k runs reached the end with sustained saturation or far off the path for "
                 f"long (the scenario's `[verdict]`, by default: saturated for more than {v.saturation_distance:g} m "
                 f"and {100 * v.saturation_share:g} % of the steps, or |e_I| > {v.error_threshold:g} m for more "
                 f"than {v.error_distance:g} m in all; docs/scorecard.md).", "",
                 "Plants: " + "; ".join(f"`{p}`: {PLANTS[p].description}" for p in self.plants) + ".", "",
                 "## The best four laws", "",
                 "Ranked by the number of failed runs (lost or degraded; each cell weighs one), then by the "
                 "median peak: " + ", ".join(self.ranking()) + ".", "",
                 self.best_table()]
        for plant in self.plants:
            lines += [f"## Plant `{plant}`", "", PLANTS[plant].description + ".", "", self.plant_table(plant)]
        fails = self.failures()
        lines += ["## Lost and degraded cells", ""]
        if not fails:
            lines.append("None.")
        else:
            lines += ["| plant | law | scenario | lost | degraded | where lost (segment, runs, travel, saturated share) | "
                      "why degraded (medians over its degraded runs) |", "|---|---|---|---:|---:|---|---|"]
            for f in fails:
                lines.append(f"| {f['plant']} | {f['law']} | {f['scenario']} | {f['lost']}/{f['runs']} | "
                             f"{f['degraded']}/{f['runs']} | {f['where'] or '—'} | {f['why'] or '—'} |")
        lines += ["", "![scorecard](scorecard.png)", ""]
        return "\n".join(lines)

    # ---- files -------------------------------------------------------------------------------

    def write(self, out: str | FilePath, figure: bool = True) -> list[FilePath]:
        """Write ``scorecard.csv`` (the tidy table), ``scorecard.md`` and ``scorecard.png`` in ``out``.

        Parameters
        ----------
        out : str or pathlib.Path
            The folder (created).
        figure : bool, default True
            Also draw the figure.

        Returns
        -------
        list of pathlib.Path
            The files written.
        """
        out = FilePath(out)
        out.mkdir(parents=True, exist_ok=True)
        written = [write_table(out / "scorecard.csv", self.rows, COLUMNS)]
        md = out / "scorecard.md"
        md.write_text(self.markdown(), encoding="utf-8")
        written.append(md)
        if figure:
            written.append(self.plot(out / "scorecard.png"))
        return written

    def plot(self, file: str | FilePath) -> FilePath:
        """The figure (:func:`~offset_tracking.plotting.plot_scorecard`): the peak per law and
        scenario, one heat map per plant, lost and degraded cells hatched.

        Parameters
        ----------
        file : str or pathlib.Path
            The PNG written.

        Returns
        -------
        pathlib.Path
            ``file``.
        """
        from ..plotting import plot_scorecard

        grids = {p: {(law, s): (c.peak, c.state) for law in self.laws for s in self.scenarios
                     if (c := self.cell(p, law, s)) is not None} for p in self.plants}
        seeds = f"median over {self._seeds_text()}" if len(self.seeds) > 1 else self._seeds_text()
        title = f"Peak |e_I| per law and scenario ({seeds} where the plant is random)"
        return plot_scorecard(grids, self.laws, self.scenarios, file, title=title)


def _cost(scenario: Scenario, length: float, law: str, plant: str) -> float:
    steps = length / scenario.simulation.speed / scenario.simulation.control_period
    return steps * (60.0 + _LAW_COST_US.get(law, 5.0)) * (1.0 if plant == "ideal" else 1.5)


def scorecard(laws: str | Sequence[str] | None = None, scenarios: str | Sequence[str] | None = None,
              plants: str | Sequence[str] | None = None, seeds: int = DEFAULT_SEEDS, first_seed: int = 0,
              workers: int = 1, cache: str | FilePath | None = None, scheduler: str | None = None,
              progress: Callable[[int, int], None] | None = None) -> Scorecard:
    """Run laws × scenarios × plants × seeds through the sweep engine.

    Parameters
    ----------
    laws : str or sequence of str, optional
        Laws (:func:`resolve_laws`); default :data:`DEFAULT_LAWS`, ``"all"`` adds the NMPC.
    scenarios : str or sequence of str, optional
        Built-in names or TOML files (:func:`resolve_scenarios`); default the library.
    plants : str or sequence of str, optional
        Plants (:func:`resolve_plants`); default all three.
    seeds : int, default DEFAULT_SEEDS
        Seeds per cell on a plant with random effects, ≥ 1 (one run on a deterministic one).
    first_seed : int, default 0
        The first seed.
    workers : int, default 1
        Local processes.
    cache : str or pathlib.Path, optional
        Folder of finished runs (reused); None caches nothing.
    scheduler : str, optional
        A Dask scheduler address to run on instead of local processes.
    progress : callable, optional
        Called with (runs done, runs in all).

    Returns
    -------
    Scorecard
        The tidy table and its summaries.

    Raises
    ------
    ValueError
        When a law, scenario or plant is unknown, or ``seeds`` < 1.
    """
    if seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds}")
    law_names, scenario_names, plant_names = resolve_laws(laws), resolve_scenarios(scenarios), resolve_plants(plants)
    seed_list = list(range(first_seed, first_seed + seeds))
    loaded: dict[str, Scenario] = {}
    for name in scenario_names:
        try:
            loaded[name] = load_scenario(name)
        except ScenarioError as exc:
            raise ScenarioError(f"scorecard: {exc}") from None
    lengths = {name: sc.build_path().length for name, sc in loaded.items()}
    entries = []  # (cost, scenario name, plant, law, Sweep)
    single_seed = set(plant_names)
    for name, base in loaded.items():
        for plant in plant_names:
            sc = with_plant(base, plant)
            runs_seeds = seed_list[:1] if is_deterministic(sc) else seed_list
            if not is_deterministic(sc):
                single_seed.discard(plant)
            for law in law_names:
                entries.append((_cost(sc, lengths[name], law, plant), name, plant, law,
                                Sweep(sc, [{"controller.law": law}], runs_seeds)))
    order = sorted(range(len(entries)), key=lambda i: -entries[i][0])  # the slowest first
    tic = time.perf_counter()
    results = run_sweeps([entries[i][4] for i in order], workers=workers, cache=cache, scheduler=scheduler,
                         progress=progress, detail=True)
    seconds = time.perf_counter() - tic
    by_entry = {i: res for i, res in zip(order, results)}
    rows = []
    position = {(n, p, lw): k for k, (n, p, lw) in enumerate(
        (n, p, lw) for p in plant_names for lw in law_names for n in scenario_names)}
    for i in sorted(by_entry, key=lambda i: position[entries[i][1:4]]):
        _, name, plant, law, _ = entries[i]
        display = loaded[name].name if FilePath(name).suffix == ".toml" else name
        for r in by_entry[i].rows:
            rows.append({c: r.get(c, "") for c in COLUMNS} | {"scenario": display, "plant": plant})
    shown = [loaded[n].name if FilePath(n).suffix == ".toml" else n for n in scenario_names]
    computed = sum(r.computed for r in results)
    return Scorecard(rows, law_names, shown, plant_names, seed_list, seconds, computed,
                     sum(r.cached for r in results), 0 if scheduler else workers,
                     [p for p in plant_names if p in single_seed])
