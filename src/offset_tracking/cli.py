"""The command line: ``offset-tracking simulate | demo | compare | tune | monte-carlo | sweep | scorecard | reproduce |
evaluate | replay | export-bag | path | laws | scenario``."""

from __future__ import annotations

import json
import sys
from pathlib import Path as FilePath
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from .scenario import ScenarioError, builtin_scenario_text, builtin_scenarios, load_scenario
from .simulation import RunResult, simulate

app = typer.Typer(
    help="Path following for the implement of agricultural robots: simulate the paper's optimal "
    "predictive law and friends on scenario files.",
    no_args_is_help=True,
    add_completion=False,
)
scenario_app = typer.Typer(help="List and print the built-in scenarios.", no_args_is_help=True)
app.add_typer(scenario_app, name="scenario")
console = Console(width=None if sys.stdout.isatty() else 120)

DEMO_SCENARIOS = {"front": "path1_front", "rear": "path1_rear"}
#: The paper's three methods, our preview law, the NMPC and the offline optimum: the validation figure.
PAPER_METHODS = ("lateral_servoing", "backstepping", "optimal_predictive", "optimal_preview", "nmpc")


def _run_with_progress(names_or_files: dict[str, str]) -> dict[str, RunResult]:
    results = {}
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                  TimeElapsedColumn(), console=console, transient=True) as progress:
        for label, source in names_or_files.items():
            scenario = load_scenario(source)
            task = progress.add_task(f"simulating {scenario.name}", total=1.0)
            results[label] = simulate(scenario, progress=lambda f, task=task: progress.update(task, completed=f))
            progress.update(task, completed=1.0)
    return results


def _metrics_table(title: str, results: dict[str, RunResult]) -> Table:
    table = Table(title=title, title_justify="left")
    for col in ("run", "segment", "max |e_I| (m)", "median |e_I| (m)", "IQR |e_I| (m)", "median e_I (m)",
                "RMS (m)", "samples"):
        table.add_column(col, justify="left" if col in ("run", "segment") else "right")
    for label, result in results.items():
        for seg, m in result.metrics.items():
            if m["n"] == 0:
                continue
            table.add_row(label if seg == "all" else "", seg, f"{m['max_abs']:.4f}", f"{m['median_abs']:.4f}",
                          f"{m['iqr_abs']:.4f}", f"{m['median']:+.4f}", f"{m['rms']:.4f}", str(m["n"]))
    return table


def _timing(result: RunResult) -> dict[str, float]:
    t = result.controller_seconds * 1e6
    return {"median_us": float(np.median(t)), "p99_us": float(np.percentile(t, 99)), "calls": int(t.size)}


def _summary(result: RunResult) -> dict:
    return {
        "scenario": result.scenario.name,
        "termination": result.termination,
        "verdict": result.verdict,
        "statuses": result.statuses,
        "metrics_m": result.metrics,
        "controller_time_per_call": _timing(result),
    }


def _fail(exc: Exception) -> None:
    console.print(f"[bold red]error:[/] {exc}", highlight=False)
    raise typer.Exit(code=2)


@app.command("simulate")
def simulate_cmd(
    scenario: Annotated[str, typer.Argument(help="A scenario TOML file, or the name of a built-in scenario "
                                                  "(see 'offset-tracking scenario list').")],
    out: Annotated[FilePath, typer.Option(help="Folder for the log (CSV), the figure and the metrics (JSON).")] = FilePath("out"),
    figure: Annotated[bool, typer.Option(help="Write the figure (PNG).")] = True,
) -> None:
    """Run one scenario in closed loop: writes OUT/NAME.csv, OUT/NAME.png, OUT/NAME.json and prints
    max / median / IQR / RMS of the implement error per path segment."""
    try:
        results = _run_with_progress({"run": scenario})
    except (ScenarioError, ValueError) as exc:
        _fail(exc)
    result = results["run"]
    name = result.scenario.name
    out.mkdir(parents=True, exist_ok=True)
    result.write_csv(out / f"{name}.csv")
    (out / f"{name}.json").write_text(json.dumps(_summary(result), indent=2), encoding="utf-8")
    written = [out / f"{name}.csv", out / f"{name}.json"]
    if figure:
        from .plotting import plot_run

        written.append(plot_run(result, out / f"{name}.png"))
    console.print(_metrics_table(f"{name}: implement error per segment", {name: result}))
    timing = _timing(result)
    console.print(f"termination: {result.termination} (verdict: {result.verdict}); statuses: {result.statuses}; controller "
                  f"{timing['median_us']:.1f} µs per call (median, p99 {timing['p99_us']:.1f} µs)")
    console.print("wrote " + ", ".join(str(p) for p in written))


@app.command("demo")
def demo_cmd(
    out: Annotated[FilePath, typer.Option(help="Folder for the figures, logs and summary.")] = FilePath("out"),
    optimum: Annotated[bool, typer.Option(help="Solve the offline optimum too (about 3 s).")] = True,
) -> None:
    """The built-in paper-like scenario: path 1 (L1, C1, C2, L2) with the implement at the front and
    at the rear. Runs the paper's optimal predictive law (Table 1 parameters) and every alternative
    (lateral servoing, backstepping, rear-axle chained form, pure pursuit and its offset variant,
    Stanley, the NMPC) and the offline optimum; writes the validation figure, the trajectories, per-run
    figures and logs of the optimal predictive law, the comparison tables and a summary."""
    from .controllers import LAWS
    from .plotting import plot_run, plot_trajectories, plot_validation

    out.mkdir(parents=True, exist_ok=True)
    comparisons = {label: _run_comparison(load_scenario(name), list(LAWS), optimum)
                   for label, name in DEMO_SCENARIOS.items()}
    results = {label: c.results["optimal_predictive"] for label, c in comparisons.items()}
    written = []
    for label, result in results.items():
        result.write_csv(out / f"{result.scenario.name}.csv")
        written.append(plot_run(result, out / f"{result.scenario.name}.png"))
        comparisons[label].write_csv(out / f"{result.scenario.name}_compare.csv")
    shown = [*PAPER_METHODS, "offline_optimum"]
    written.append(plot_validation(
        {f"{label} implement": {m: c.results[m] for m in shown if m in c.results} for label, c in comparisons.items()},
        out / "validation.png"))
    classics = ["optimal_predictive", "rear_axle", "pure_pursuit", "pure_pursuit_offset", "stanley"]
    written.append(plot_validation(
        {f"{label} implement": {m: c.results[m] for m in classics} for label, c in comparisons.items()},
        out / "classics.png"))
    written.append(plot_trajectories(results["rear"].path, results, out / "trajectories.png"))
    summary = {label: {**_summary(r), "comparison": comparisons[label].rows()} for label, r in results.items()}
    (out / "summary.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
    (out / "summary.md").write_text(_markdown_summary(results, comparisons), encoding="utf-8")
    written += [out / "summary.json", out / "summary.md"]
    console.print(_metrics_table("Path 1, optimal predictive law (paper's Table 1 parameters)", results))
    for label, comparison in comparisons.items():
        console.print(_comparison_table(f"Path 1, {label} implement: every method (whole run)", comparison,
                                        segments=False))
    for label, result in results.items():
        t = _timing(result)
        console.print(f"{label}: termination {result.termination}, statuses {result.statuses}, optimal predictive "
                      f"law {t['median_us']:.1f} µs per call (median; p99 {t['p99_us']:.1f} µs)")
    console.print("wrote " + ", ".join(str(p) for p in written))


def _markdown_summary(results: dict[str, RunResult], comparisons: dict) -> str:
    lines = ["# Demo: path 1", "",
             "Implement lateral error e_I (m) of the optimal predictive law per segment (exact error, at the "
             "implement's own foot point).", "",
             "| implement | segment | max abs | median abs | IQR abs | median | RMS |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for label, result in results.items():
        for seg, m in result.metrics.items():
            if m["n"]:
                lines.append(f"| {label} | {seg} | {m['max_abs']:.4f} | {m['median_abs']:.4f} | "
                             f"{m['iqr_abs']:.4f} | {m['median']:+.4f} | {m['rms']:.4f} |")
    for label, comparison in comparisons.items():
        lines += ["", f"## Every method, {label} implement", "", comparison.markdown(segments=False)]
    lines += ["", "Optimal predictive law, time per call (µs, this machine):", ""]
    for label, result in results.items():
        t = _timing(result)
        lines.append(f"- {label}: median {t['median_us']:.1f}, p99 {t['p99_us']:.1f} ({t['calls']} calls)")
    lines += ["", "![validation](validation.png)", "", "![classics](classics.png)", "",
              "![trajectories](trajectories.png)", ""]
    return "\n".join(lines)


def _run_comparison(scenario, laws: list[str], optimum: bool):
    from .studies.compare import compare

    with Progress(TextColumn("{task.description}"), TimeElapsedColumn(), console=console, transient=True) as progress:
        task = progress.add_task(f"{scenario.name}: starting", total=None)
        result = compare(scenario, laws, optimum,
                         progress=lambda law: progress.update(task, description=f"{scenario.name}: {law}"))
    return result


def _comparison_table(title: str, comparison, segments: bool = True) -> Table:
    table = Table(title=title, title_justify="left")
    for col in ("method", "segment", "max |e_I|", "median |e_I|", "IQR |e_I|", "RMS", "peak/opt", "µs/call", "verdict"):
        table.add_column(col, justify="left" if col in ("method", "segment") else "right")
    for r in comparison.rows():
        if not segments and r["segment"] != "all":
            continue
        ratio = r["peak_ratio_to_optimum"]
        table.add_row(r["method"] if r["segment"] == "all" else "", r["segment"], f"{r['max_abs']:.4f}",
                      f"{r['median_abs']:.4f}", f"{r['iqr_abs']:.4f}", f"{r['rms']:.4f}",
                      "—" if not np.isfinite(ratio) else f"{ratio:.3g}",
                      "—" if not np.isfinite(r["us_per_call_median"]) or r["method"] == "offline_optimum"
                      else f"{r['us_per_call_median']:.0f}", r["verdict"] if r["segment"] == "all" else "")
    return table


@app.command("compare")
def compare_cmd(
    scenario: Annotated[str, typer.Argument(help="A scenario TOML file or a built-in scenario name.")],
    controllers: Annotated[str, typer.Option(help="Comma-separated laws, or 'all'.")] = "all",
    optimum: Annotated[bool, typer.Option(help="Also solve the offline optimum (the lower bound).")] = True,
    out: Annotated[FilePath, typer.Option(help="Folder for the figure, the table (CSV, Markdown) and the logs.")] = FilePath("out"),
) -> None:
    """Run several controllers on one scenario: writes OUT/NAME_compare.png (e_I along s with the
    segments shaded, box plots per method), OUT/NAME_compare.csv and .md (max / median / IQR / RMS
    per method and segment, ratio of the peak to the offline optimum's, time per call)."""
    from .controllers import LAWS
    from .plotting import plot_validation

    laws = list(LAWS) if controllers.strip() == "all" else [c.strip() for c in controllers.split(",") if c.strip()]
    try:
        sc = load_scenario(scenario)
        comparison = _run_comparison(sc, laws, optimum)
    except (ScenarioError, ValueError) as exc:
        _fail(exc)
    out.mkdir(parents=True, exist_ok=True)
    stem = out / f"{sc.name}_compare"
    comparison.write_csv(stem.with_suffix(".csv"))
    stem.with_suffix(".md").write_text(comparison.markdown(), encoding="utf-8")
    figure = plot_validation({sc.name: comparison.results}, stem.with_suffix(".png"))
    console.print(_comparison_table(f"{sc.name}: implement error per method (m)", comparison))
    console.print(f"wrote {stem.with_suffix('.csv')}, {stem.with_suffix('.md')}, {figure}")


@app.command("tune")
def tune_cmd(
    scenario: Annotated[str, typer.Argument(help="A scenario TOML file or a built-in scenario name.")],
    law: Annotated[str, typer.Option(help="The law to tune (see 'offset-tracking compare --help').")],
    metric: Annotated[str, typer.Option(help="max_abs, median_abs, rms, iqr_abs, ...")] = "max_abs",
    segment: Annotated[str, typer.Option(help="'all' or a segment name of the path.")] = "all",
    budget: Annotated[int, typer.Option(min=10, help="About how many simulations to spend.")] = 200,
    seed: Annotated[int, typer.Option(help="Seed of the search.")] = 0,
    out: Annotated[FilePath, typer.Option(help="Folder for the result (JSON and a TOML snippet).")] = FilePath("out"),
) -> None:
    """Search a law's gains within its documented ranges (differential evolution) to minimise a
    metric of the implement error; prints the best parameters as a [controller] table."""
    from .studies.tuning import tune

    try:
        sc = load_scenario(scenario)
        with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                      TimeElapsedColumn(), console=console, transient=True) as progress:
            task = progress.add_task(f"tuning {law}", total=budget)
            result = tune(sc, law, metric, segment, budget, seed,
                          progress=lambda n, best: progress.update(
                              task, completed=min(n, budget), description=f"tuning {law}: best {best:.4f} m"))
    except (ScenarioError, ValueError) as exc:
        _fail(exc)
    out.mkdir(parents=True, exist_ok=True)
    stem = out / f"{sc.name}_tuned_{law}"
    stem.with_suffix(".toml").write_text(result.toml(), encoding="utf-8")
    stem.with_suffix(".json").write_text(json.dumps({
        "law": law, "metric": metric, "segment": segment, "start_value_m": result.start_value,
        "best_value_m": result.best_value, "evaluations": result.evaluations, "best": result.best.model_dump(),
        "history": result.history}, indent=2), encoding="utf-8")
    console.print(f"{law} on {sc.name}: {metric} over {segment} {result.start_value:.4f} m → {result.best_value:.4f} m "
                  f"in {result.evaluations} runs")
    typer.echo(result.toml(), nl=False)
    console.print(f"wrote {stem.with_suffix('.toml')}, {stem.with_suffix('.json')}")


@app.command("monte-carlo")
def monte_carlo_cmd(
    scenario: Annotated[str, typer.Argument(help="A scenario TOML file or a built-in scenario name.")],
    controllers: Annotated[str, typer.Option(help="Comma-separated laws.")] = "optimal_predictive",
    runs: Annotated[int, typer.Option(min=1, help="Seeds per law.")] = 20,
    seed: Annotated[int, typer.Option(min=0, help="First seed.")] = 0,
    workers: Annotated[int, typer.Option(min=1, help="Processes to run in parallel.")] = 2,
    out: Annotated[FilePath, typer.Option(help="Folder for the per-run table (CSV) and the figure.")] = FilePath("out"),
) -> None:
    """Run a scenario with many seeds (its noise, bias and dropouts) for each law; prints the median
    and quartiles across runs of the peak and of the median |e_I|, writes every run's metrics and a
    box plot of the peaks."""
    from .studies.monte_carlo import monte_carlo
    from .plotting import plot_peaks

    laws = [c.strip() for c in controllers.split(",") if c.strip()]
    try:
        sc = load_scenario(scenario)
        for law in laws:
            sc.params_for(law)
        with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                      TimeElapsedColumn(), console=console, transient=True) as progress:
            task = progress.add_task(f"{sc.name}: Monte Carlo", total=runs * len(laws))
            result = monte_carlo(sc, laws, runs, seed, workers, progress=lambda k, n: progress.update(task, completed=k))
    except (ScenarioError, ValueError) as exc:
        _fail(exc)
    out.mkdir(parents=True, exist_ok=True)
    stem = out / f"{sc.name}_monte_carlo"
    result.write_csv(stem.with_suffix(".csv"))
    figure = plot_peaks(result, stem.with_suffix(".png"))
    table = Table(title=f"{sc.name}: {runs} seeds per law (m)", title_justify="left")
    for col in ("law", "reached end", "degraded", "peak: median", "peak: IQR", "peak: worst", "median |e_I|: median",
                "median |e_I|: IQR"):
        table.add_column(col, justify="left" if col == "law" else "right", no_wrap=col == "law")
    for law, s in result.summary().items():
        table.add_row(law, f"{s['reached_end']}/{s['runs']}", str(s["degraded"]), f"{s['peak_median']:.4f}",
                      f"{s['peak_q25']:.4f}–{s['peak_q75']:.4f}", f"{s['peak_max']:.4f}",
                      f"{s['median_median']:.4f}", f"{s['median_q25']:.4f}–{s['median_q75']:.4f}")
    console.print(table)
    console.print(f"wrote {stem.with_suffix('.csv')}, {figure}")


class _Stages:
    """A rich progress bar per named stage, fed by ``callback(stage, done, total)``."""

    def __init__(self, progress: Progress) -> None:
        self.progress = progress
        self.tasks: dict[str, int] = {}

    def __call__(self, stage: str, done: int, total: int) -> None:
        if stage not in self.tasks:
            self.tasks[stage] = self.progress.add_task(stage, total=total)
        self.progress.update(self.tasks[stage], completed=done, total=total)


def _stage_progress() -> Progress:
    return Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                    TimeElapsedColumn(), console=console)


@app.command("sweep")
def sweep_cmd(
    scenario: Annotated[str, typer.Argument(help="A scenario TOML file or a built-in scenario name.")],
    param: Annotated[list[str], typer.Option(
        "--param", "-p", help="A swept field: 'section.field=v1,v2' (list), 'section.field=lo:hi:n' (n values, "
        "ends included) or, with --random, 'section.field=lo:hi'. Repeat for several fields.")] = [],
    zip_: Annotated[bool, typer.Option("--zip", help="Take the lists side by side instead of their product.")] = False,
    random: Annotated[int, typer.Option(min=0, help="Draw this many random points (Latin hypercube) in the "
                                                    "lo:hi ranges instead of a grid.")] = 0,
    seeds: Annotated[int, typer.Option(min=1, help="Seeds per point.")] = 1,
    first_seed: Annotated[int, typer.Option(min=0, help="First seed.")] = 0,
    workers: Annotated[int, typer.Option(min=1, help="Local processes.")] = 2,
    scheduler: Annotated[str | None, typer.Option(help="A Dask scheduler address (tcp://host:8786): run there "
                                                       "instead of locally.")] = None,
    cache: Annotated[FilePath | None, typer.Option(help="Folder of finished runs (reused when nothing that "
                                                        "affects them changed).")] = FilePath("out/cache"),
    no_cache: Annotated[bool, typer.Option("--no-cache", help="Recompute everything, store nothing.")] = False,
    out: Annotated[FilePath, typer.Option(help="The tidy table (CSV): one row per run and segment.")]
    = FilePath("out/sweep.csv"),
    plot: Annotated[str | None, typer.Option(help="A swept field to plot the median |e_I| (25–75 % band) and "
                                                  "the peak against.")] = None,
) -> None:
    """Run a scenario over a grid, a list or random samples of any of its fields, times many seeds,
    in parallel (or on Dask), caching finished runs; writes one tidy table and prints the median
    over seeds of each point's peak and median |e_I|."""
    from .studies.sweep import Sweep, grid_of, parse_axis, random_points, read_table, run_sweep, summarise, zipped

    try:
        sc = load_scenario(scenario)
        axes = dict(parse_axis(p) for p in param)
        if random:
            bad = [k for k, v in axes.items() if not isinstance(v, tuple)]
            if bad:
                raise ValueError(f"--random needs lo:hi ranges, not lists, for {', '.join(bad)}")
            points = random_points(random, axes, seed=first_seed)
        else:
            bad = [k for k, v in axes.items() if isinstance(v, tuple)]
            if bad:
                raise ValueError(f"lo:hi ranges are for --random; give lo:hi:n or a list for {', '.join(bad)}")
            points = zipped(axes) if zip_ else grid_of(axes)
        sweep = Sweep(sc, points, range(first_seed, first_seed + seeds))
        with _stage_progress() as progress:
            stages = _Stages(progress)
            result = run_sweep(sweep, workers=workers, cache=None if no_cache else cache, scheduler=scheduler,
                               progress=lambda d, n: stages(f"{sc.name}: sweep", d, n))
    except (ScenarioError, ValueError, RuntimeError, OSError) as exc:
        _fail(exc)
    table_file = result.write_csv(out)
    keys = list(axes)
    rows = read_table(table_file)  # the summary and the figure read the tidy table
    summary = summarise(rows, by=keys) if keys else summarise(rows, by=["law"])
    table = Table(title=f"{sc.name}: {len(points)} points × {seeds} seeds, whole run (m; median over seeds)",
                  title_justify="left")
    for col in (*keys, "reached end", "degraded", "peak", "median |e_I|", "q25–q75 |e_I|"):
        table.add_column(col, justify="right")
    for r in summary:
        table.add_row(*(f"{r[k]:.4g}" if isinstance(r[k], float) else str(r[k]) for k in keys),
                      f"{r['reached_end']}/{r['runs']}", str(r["degraded"]), f"{r['max_abs']:.4f}", f"{r['median_abs']:.4f}",
                      f"{r['q25_abs']:.4f}–{r['q75_abs']:.4f}")
    console.print(table)
    written = [table_file]
    if plot:
        from .plotting import plot_sweep

        if plot not in keys:
            _fail(ValueError(f"--plot {plot!r} is not a swept field ({', '.join(keys) or 'none'})"))
        if not all(isinstance(r[plot], (int, float)) and not isinstance(r[plot], bool) for r in summary):
            _fail(ValueError(f"--plot {plot!r}: its values are not numbers; plot a numeric field"))
        written.append(plot_sweep(summary, plot, out.with_suffix(".png"), title=sc.name))
    console.print(f"{result.computed} runs computed, {result.cached} from the cache; wrote "
                  + ", ".join(str(w) for w in written))


@app.command("scorecard")
def scorecard_cmd(
    out: Annotated[FilePath, typer.Option(help="Folder for scorecard.csv, scorecard.md and scorecard.png.")]
    = FilePath("out/scorecard"),
    quick: Annotated[bool, typer.Option(help="A token amount of work (4 laws, one scenario of each kind, one seed; "
                                             "under 2 minutes on 2 cores), for tests.")] = False,
    laws: Annotated[str | None, typer.Option(help="Comma-separated laws, 'default' (every law but the NMPC) or "
                                                  "'all' (the NMPC too: slow).")] = None,
    scenarios: Annotated[str | None, typer.Option(help="Comma-separated built-in names or TOML files, or "
                                                       "'library' (default: the built-in library).")] = None,
    plants: Annotated[str | None, typer.Option(help="Comma-separated plants: ideal, field_flat, field_slope "
                                                    "(default: all three).")] = None,
    seeds: Annotated[int | None, typer.Option(min=1, help="Seeds per cell on the field plants (default 5; 1 with "
                                                          "--quick); the deterministic ideal plant runs one.")] = None,
    first_seed: Annotated[int, typer.Option(min=0, help="First seed.")] = 0,
    workers: Annotated[int, typer.Option(min=1, help="Local processes.")] = 2,
    scheduler: Annotated[str | None, typer.Option(help="A Dask scheduler address (tcp://host:8786): run there "
                                                       "instead of locally.")] = None,
    cache: Annotated[FilePath | None, typer.Option(help="Folder of finished runs (default OUT/cache).")] = None,
    no_cache: Annotated[bool, typer.Option("--no-cache", help="Recompute everything, store nothing.")] = False,
    figure: Annotated[bool, typer.Option(help="Draw the figure (PNG).")] = True,
) -> None:
    """Every law on every scenario of the library, on three plants (ideal, field on flat ground,
    field on a cross slope), over seeds: writes OUT/scorecard.csv (a row per run and segment),
    OUT/scorecard.md (the best four laws, a table per plant, every lost or degraded cell) and
    OUT/scorecard.png (heat maps of the peak |e_I|)."""
    from .studies.scorecard import DEFAULT_SEEDS, scorecard

    try:
        with _stage_progress() as progress:
            stages = _Stages(progress)
            card = scorecard(laws=laws or ("quick" if quick else None),
                             scenarios=scenarios or ("quick" if quick else None), plants=plants,
                             seeds=seeds or (1 if quick else DEFAULT_SEEDS), first_seed=first_seed, workers=workers,
                             cache=None if no_cache else (cache or out / "cache"), scheduler=scheduler,
                             progress=lambda d, n: stages("scorecard", d, n))
        written = card.write(out, figure=figure)
    except (ScenarioError, ValueError, RuntimeError, OSError) as exc:
        _fail(exc)
    for plant in card.plants:
        table = Table(title=f"plant {plant}: peak / median |e_I| (m); runs lost, degraded", title_justify="left")
        table.add_column("law", no_wrap=True)
        for column in ("runs", "lost", "degraded", "median peak", "median median", "µs/step"):
            table.add_column(column, justify="right")
        for law in card.laws:
            cells = [c for s in card.scenarios if (c := card.cell(plant, law, s)) is not None]
            table.add_row(law, str(sum(c.runs for c in cells)), str(sum(c.lost for c in cells)),
                          str(sum(c.degraded for c in cells)), f"{np.median([c.peak for c in cells]):.3f}",
                          f"{np.median([c.median for c in cells]):.3f}", f"{card.us_per_step(law):.0f}")
        console.print(table)
    console.print(f"best four: {', '.join(card.ranking()[:4])}")
    console.print(f"{len(card.runs())} runs ({card.computed} computed, {card.cached} from the cache) in "
                  f"{card.seconds:.0f} s; wrote " + ", ".join(str(w) for w in written))


@app.command("reproduce")
def reproduce_cmd(
    out: Annotated[FilePath, typer.Option(help="Folder for the report, its figures and tables.")]
    = FilePath("out/reproduce"),
    quick: Annotated[bool, typer.Option(help="A token amount of work (2 seeds, a token tuning), for tests.")] = False,
    seeds: Annotated[int | None, typer.Option(min=1, help="Seeds per field-plant point (default 20; 2 with "
                                                          "--quick).")] = None,
    tune_budget: Annotated[int | None, typer.Option(min=4, help="Simulations per law and implement in the "
                                                                "tuning (default 150).")] = None,
    workers: Annotated[int, typer.Option(min=1, help="Local processes.")] = 2,
    scheduler: Annotated[str | None, typer.Option(help="A Dask scheduler address: run the sweeps there.")] = None,
    cache: Annotated[FilePath | None, typer.Option(help="Folder of finished runs (default OUT/cache).")] = None,
) -> None:
    """Reproduce the paper's two experiments (path 1 validation, front and rear, Table 1 and tuned
    gains, ideal and field plant; path 2 prediction horizon, Table 2) and write OUT/report.md with
    its figures and tidy tables, comparing our numbers with the paper's statements."""
    from .studies.reproduce import ReproduceConfig, reproduce

    overrides = {k: v for k, v in (("seeds", seeds), ("tune_budget", tune_budget)) if v is not None}
    config = (ReproduceConfig.quick_mode if quick else ReproduceConfig)(workers=workers, scheduler=scheduler,
                                                                        cache=cache, **overrides)
    try:
        with _stage_progress() as progress:
            report = reproduce(out, config, progress=_Stages(progress))
    except (ScenarioError, ValueError, RuntimeError, OSError) as exc:
        _fail(exc)
    table = Table(title="The paper's statements against our simulation", title_justify="left")
    for col in ("statement", "where", "ours", "verdict"):
        table.add_column(col)
    for c in report.claims:
        table.add_row(c["statement"], c["where"], c["ours_text"],
                      f"[green]{c['verdict']}[/]" if c["verdict"] == "agrees" else f"[red]{c['verdict']}[/]")
    console.print(table)
    console.print("best horizon (Experiment 2): " + ", ".join(f"{p} plant {h:.1f} m"
                                                              for p, h in report.best_horizon.items()))
    console.print(f"report written in {report.seconds:.0f} s: {out / 'report.md'}")


def _numbers(text: str, option: str, count: int) -> tuple[float, ...]:
    """'a,b' → (a, b) for options like --implement -2.0,-0.5 (clear error otherwise)."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != count:
        raise typer.BadParameter(f"expected {count} comma-separated numbers, got {text!r}", param_hint=option)
    return values


def _topics(assignments: list[str] | None) -> dict[str, str]:
    """['pose=/gps/fix', 'heading='] → {'pose': '/gps/fix', 'heading': ''}."""
    out = {}
    for item in assignments or []:
        role, sep, topic = item.partition("=")
        if not sep:
            raise typer.BadParameter(f"expected ROLE=TOPIC, got {item!r}", param_hint="--topic")
        out[role.strip()] = topic.strip()
    return out


@app.command("evaluate")
def evaluate_cmd(
    log: Annotated[FilePath, typer.Argument(help="A logged run: CSV (t, x, y, heading, steering, speed — or "
                                                 "latitude, longitude) or a rosbag2 (folder, .db3 or .mcap).")],
    path: Annotated[FilePath, typer.Option("--path", help="The reference path file (CSV, NMEA, GeoJSON, "
                                                          "Fields2Cover, rosbag2 nav_msgs/Path).")],
    implement: Annotated[str, typer.Option("--implement", help="I_s,I_y (m, robot frame: I_s > 0 in front, "
                                                               "I_y > 0 to the left), e.g. --implement=-2.0,-0.5.")],
    out: Annotated[FilePath, typer.Option(help="Folder for the evaluated log (CSV), the figure (PNG) and the "
                                               "metrics (JSON).")] = FilePath("out"),
    topic: Annotated[list[str] | None, typer.Option(help="ROLE=TOPIC for a bag (roles: pose, heading, steering, "
                                                         "speed, command; an empty TOPIC means none); repeatable.")] = None,
    pose_offset: Annotated[str | None, typer.Option(help="a_x,a_y (m, robot frame) of the logged point when it "
                                                         "is not the rear axle (an antenna, base_link).")] = None,
    figure: Annotated[bool, typer.Option(help="Write the figure (PNG).")] = True,
) -> None:
    """Measure a logged run against a path as a simulation is measured: the exact implement error
    e_I along the log and max / median / IQR / RMS per path segment. Writes OUT/NAME_evaluated.csv
    (the simulator's log columns), OUT/NAME_evaluation.json and OUT/NAME_evaluation.png."""
    from .field.evaluate import evaluate_files
    from .plant.vehicle import Implement

    i_s, i_y = _numbers(implement, "--implement", 2)
    offset = _numbers(pose_offset, "--pose-offset", 2) if pose_offset else None
    try:
        evaluation = evaluate_files(log, path, Implement(i_s, i_y), topics=_topics(topic), pose_offset=offset)
    except (ValueError, OSError) as exc:
        _fail(exc)
    written = evaluation.write(out, figure=figure)
    console.print(_metrics_table(f"{evaluation.name}: implement error per segment", {evaluation.name: evaluation}))
    console.print(f"source: {escape(evaluation.run.source)}", highlight=False)
    for warning in evaluation.warnings:
        console.print(f"[yellow]warning:[/] {escape(warning)}", highlight=False)
    console.print("wrote " + ", ".join(str(p) for p in written))


@app.command("replay")
def replay_cmd(
    log: Annotated[FilePath, typer.Argument(help="A logged run (CSV or rosbag2), with the measured steering.")],
    scenario: Annotated[str, typer.Option(help="Scenario (file or built-in name) giving the robot, the implement, "
                                               "the law and, without --path, the path.")],
    path: Annotated[FilePath | None, typer.Option("--path", help="The reference path file, instead of the "
                                                                 "scenario's path.")] = None,
    law: Annotated[str | None, typer.Option(help="Replay this law (the scenario's parameters for it, else its "
                                                 "defaults) instead of the scenario's controller.")] = None,
    period: Annotated[float | None, typer.Option(help="Control period (s); default: one step per logged pose.")] = None,
    out: Annotated[FilePath, typer.Option(help="Folder for the replay's CSV.")] = FilePath("out"),
    topic: Annotated[list[str] | None, typer.Option(help="ROLE=TOPIC for a bag; repeatable.")] = None,
    bag: Annotated[FilePath | None, typer.Option(help="Also write the replay as a rosbag2 folder (commands as "
                                                      "AckermannDriveStamped, errors as TrackingError).")] = None,
    storage: Annotated[str, typer.Option(help="Storage of --bag: 'mcap' or 'sqlite3'.")] = "mcap",
) -> None:
    """Run a law open-loop on a logged run (what it would have commanded, step by step, and its
    status); compares with the logged commands when the log has them. Writes OUT/NAME_replay.csv
    (and, with --bag, a ROS 2 bag to view in Foxglove or PlotJuggler)."""
    from .field.replay import replay
    from .io.logs import read_log

    try:
        sc = load_scenario(scenario)
        frame = None
        if path is not None:
            from .io.paths import load_path

            loaded = load_path(path)
            reference, frame = loaded.path, loaded.frame
        else:
            reference = sc.build_path()
        run = read_log(log, frame=frame, topics=_topics(topic))
        controller = sc.build_controller(sc.params_for(law) if law else None)
        result = replay(run, reference, sc.implement, controller, period=period,
                        lost_distance=sc.simulation.lost_distance, stale_after=sc.gnss.stale_after)
    except (ScenarioError, ValueError, OSError) as exc:
        _fail(exc)
    out.mkdir(parents=True, exist_ok=True)
    file = result.write_csv(out / f"{FilePath(log).stem}_replay.csv")
    if bag is not None:
        try:
            file = f"{file}, {result.write_bag(bag, storage=storage)} ({storage})"
        except (ValueError, OSError) as exc:
            _fail(exc)
    console.print(f"replayed {result.law} on {escape(run.source)}: {len(result.log['t'])} steps; statuses "
                  f"{result.statuses}", highlight=False)
    difference = result.command_difference()
    if np.isfinite(difference):
        console.print(f"max |replayed − logged command| = {difference:.3g} rad")
    for warning in run.warnings:
        console.print(f"[yellow]warning:[/] {escape(warning)}", highlight=False)
    console.print(f"wrote {file}")


@app.command("export-bag")
def export_bag_cmd(
    scenario: Annotated[str, typer.Argument(help="A scenario TOML file, or the name of a built-in scenario.")],
    bag: Annotated[FilePath, typer.Argument(help="The rosbag2 folder to create (must not exist).")],
    storage: Annotated[str, typer.Option(help="'sqlite3' or 'mcap'.")] = "mcap",
    origin: Annotated[str | None, typer.Option(help="LAT,LON (degrees): also write sensor_msgs/NavSatFix, the "
                                                    "local frame's origin there.")] = None,
) -> None:
    """Simulate a scenario and write the run as a ROS 2 bag for Foxglove / PlotJuggler: /odom
    (nav_msgs/Odometry), /steering/measured and /cmd_ackermann (AckermannDriveStamped),
    /offset_tracking/tracking_error (TrackingError), /fix with --origin; definitions embedded."""
    from .geometry.geo import LocalFrame
    from .simulation import run_to_bag

    frame = LocalFrame.around(*_numbers(origin, "--origin", 2)) if origin else None
    try:
        result = _run_with_progress({"run": scenario})["run"]
        written = run_to_bag(result, bag, storage=storage, frame=frame)
    except (ScenarioError, ValueError, OSError) as exc:
        _fail(exc)
    console.print(_metrics_table(f"{result.scenario.name}: implement error per segment", {"run": result}))
    console.print(f"wrote {written} ({storage})")


@app.command("laws")
def laws_cmd() -> None:
    """Every steering law with its parameters: default, meaning, range (Markdown)."""
    from .controllers import parameter_reference

    typer.echo(parameter_reference())


@scenario_app.command("list")
def scenario_list() -> None:
    """Names of the built-in scenarios."""
    for name in builtin_scenarios():
        console.print(name)


@scenario_app.command("show")
def scenario_show(name: Annotated[str, typer.Argument(help="A built-in scenario name.")]) -> None:
    """Print a built-in scenario's TOML (a starting point for your own: redirect it to a file)."""
    try:
        typer.echo(builtin_scenario_text(name), nl=False)
    except ScenarioError as exc:
        _fail(exc)


path_app = typer.Typer(help="Import recorded or planned paths (CSV, NMEA, GeoJSON, Fields2Cover, ROS 2 bag).",
                       no_args_is_help=True)
app.add_typer(path_app, name="path")


def _load_path_file(file: FilePath, format: str | None, noise: float | None, frame: str):
    import warnings

    from .io.paths import PathDataWarning, load_path

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PathDataWarning)  # printed from LoadedPath.warnings instead
        try:
            return load_path(file, format, noise=noise, frame_kind=frame)
        except ValueError as exc:  # PathFormatError, PathDataError, a bad frame
            _fail(exc)


def _print_loaded(loaded) -> None:
    path = loaded.path
    curvature = path.curvature_array(np.linspace(0.0, path.length, max(2, int(path.length / 0.05))))
    table = Table(title=f"{escape(str(loaded.source))} ({loaded.format})", title_justify="left", show_header=False)
    table.add_column("", justify="left")
    table.add_column("", justify="left")
    table.add_row("length", f"{path.length:.3f} m")
    table.add_row("points", f"{len(loaded.points)} kept")
    table.add_row("curvature", f"{curvature.min():+.4f} … {curvature.max():+.4f} 1/m "
                               f"(min radius {1.0 / max(np.abs(curvature).max(), 1e-12):.2f} m)")
    table.add_row("frame", json.dumps(loaded.frame.to_dict()) if loaded.frame else "local x/y (m) as in the file")
    for key, value in loaded.metadata.items():
        table.add_row(key, escape(str(value)))
    for seg in path.segments:
        table.add_row(f"segment {seg.name}", f"{seg.start:.3f} – {seg.end:.3f} m")
    console.print(table)
    for message in loaded.warnings:
        console.print(f"[yellow]warning:[/] {escape(message)}", highlight=False)


@path_app.command("import")
def path_import(
    file: Annotated[FilePath, typer.Argument(help="path file, or a ROS 2 bag folder")],
    format: Annotated[str | None, typer.Option(help="csv, nmea, geojson, fields2cover or rosbag (default: guessed)")] = None,
    out: Annotated[FilePath | None, typer.Option(help="write the fitted path here (CSV: s, x, y, heading, "
                                                     "curvature, lat, lon, segment; .geojson: lat/lon)")] = None,
    noise: Annotated[float | None, typer.Option(help="position σ per axis (m); default per format "
                                                     "(0.015 recordings, 0.005 planned paths)")] = None,
    frame: Annotated[str, typer.Option(help="local frame of geographic input: enu or utm")] = "enu",
) -> None:
    """Read a path file, clean and fit it; print what was found; optionally write the fitted path."""
    if frame not in ("enu", "utm"):
        _fail(ValueError(f"--frame must be 'enu' or 'utm', got {frame!r}"))
    loaded = _load_path_file(file, format, noise, frame)
    _print_loaded(loaded)
    if out is not None:
        from .io.paths import save_path_csv, save_path_geojson

        if out.suffix.lower() in (".geojson", ".json"):
            if loaded.frame is None:
                _fail(ValueError(f"{file}: local x/y input has no geographic frame; write a .csv instead"))
            save_path_geojson(loaded, out)
        else:
            save_path_csv(loaded, out)
        console.print(f"wrote {out}")


@path_app.command("info")
def path_info(
    file: Annotated[FilePath, typer.Argument(help="path file, or a ROS 2 bag folder")],
    format: Annotated[str | None, typer.Option(help="csv, nmea, geojson, fields2cover or rosbag (default: guessed)")] = None,
) -> None:
    """Length, number of points, curvature range, segments, frame and warnings of a path file."""
    _print_loaded(_load_path_file(file, format, None, "enu"))


if __name__ == "__main__":  # pragma: no cover
    app()
