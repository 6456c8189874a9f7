"""The command line: ``offset-tracking simulate | demo | compare | tune | monte-carlo | sweep | scorecard | reproduce |
evaluate | replay | export-bag | path | laws | scenario``."""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import tempfile
from pathlib import Path as FilePath
from typing import Annotated, Iterable, Iterator, NoReturn

import numpy as np
import typer
from pydantic import ValidationError
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from .io.tables import json_text
from .parameters import problem_lines
from .scenario import RunParts, Scenario, ScenarioError, builtin_scenario_text, builtin_scenarios, load_scenario
from .simulation import RunResult, simulate
from .studies.sweep import MAX_RUNS, MAX_SEEDS, MAX_WORKERS, SweepInterrupted

app = typer.Typer(
    help="Path following for the implement of agricultural robots: simulate the paper's optimal "
    "predictive law and friends on scenario files.",
    no_args_is_help=True,
    add_completion=False,
)
scenario_app = typer.Typer(help="List and print the built-in scenarios.", no_args_is_help=True)
app.add_typer(scenario_app, name="scenario")
console = Console(width=None if sys.stdout.isatty() else 120, soft_wrap=True)  # messages unbroken (paths, errors)

DEMO_SCENARIOS = {"front": "path1_front", "rear": "path1_rear"}
#: The paper's three methods, our preview law, the NMPC and the offline optimum: the validation figure.
PAPER_METHODS = ("lateral_servoing", "backstepping", "optimal_predictive", "optimal_preview", "nmpc")


def _progress(*columns, transient: bool = True) -> Progress:
    """A progress display on a terminal (none in a pipe or a log, where it would only add blank lines)."""
    return Progress(*columns, console=console, transient=transient, disable=not console.is_terminal)


def _run_with_progress(run: Scenario | RunParts) -> RunResult:
    with _progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                   TimeElapsedColumn()) as progress:
        task = progress.add_task(f"simulating {getattr(run, 'scenario', run).name}", total=1.0)
        result = simulate(run, progress=lambda f: progress.update(task, completed=f))
        progress.update(task, completed=1.0)
    return result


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


def _fail(exc: Exception | str, where: str = "") -> NoReturn:
    """Print ``error: ...`` (a parameter model's errors one per line, prefixed by ``where``) and exit 2."""
    if isinstance(exc, ValidationError):
        lines = problem_lines(exc)
        text = f"{where}{lines[0]}" if len(lines) == 1 else "\n".join([f"{where.rstrip(': ')}: {len(lines)} problem(s)",
                                                                       *(f"  - {line}" for line in lines)])
    else:
        text = f"{where}{exc}"
    console.print(f"[bold red]error:[/] {escape(text)}", highlight=False, soft_wrap=True)
    raise typer.Exit(code=2)


def _interrupted(exc: KeyboardInterrupt) -> NoReturn:
    """Ctrl-C: say what was kept, and exit 130 (128 + SIGINT), as a shell does."""
    if isinstance(exc, SweepInterrupted):
        console.print(str(exc), highlight=False, soft_wrap=True)
    else:
        console.print("interrupted", highlight=False)
    raise typer.Exit(code=130)


# ---- where the results go: checked before the work, never over an input -------------------------------

def _cannot_write(target: FilePath | str, exc: OSError) -> NoReturn:
    _fail(f"cannot write {target}: {exc.strerror or exc}")


def _out_folder(folder: FilePath) -> FilePath:
    """Create ``folder`` and probe that a file can be written in it, before any work (a read-only
    folder, or a file of that name, would otherwise be found after it)."""
    try:
        if folder.exists() and not folder.is_dir():
            raise NotADirectoryError(20, "a file of that name exists, not a folder")
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".offset-tracking-probe-"):
            pass
    except OSError as exc:
        _cannot_write(folder, exc)
    return folder


def _out_file(file: FilePath) -> FilePath:
    """Probe that ``file`` can be written (its folder created and writable, not a folder itself)."""
    if file.is_dir():
        _fail(f"cannot write {file}: a folder of that name exists, not a file")
    _out_folder(file.parent)
    if file.exists() and not os.access(file, os.W_OK):
        _fail(f"cannot write {file}: Permission denied")
    return file


def _new_folder(folder: FilePath, what: str) -> FilePath:
    """A folder to create (a ROS 2 bag): it must not exist, and its parent must be writable."""
    if folder.exists():
        _fail(f"{what} {folder} exists already: a bag is written to a new folder")
    _out_folder(folder.parent if str(folder.parent) else FilePath("."))
    return folder


def _not_inputs(outputs: Iterable[FilePath], inputs: Iterable[FilePath | None]) -> None:
    """Refuse to write over an input of the command (``path import X --out X``)."""
    inputs = [FilePath(i) for i in inputs if i is not None and FilePath(i).is_file()]
    for out in outputs:
        for given in inputs:
            if out.exists() and os.path.samefile(out, given) or out.resolve() == given.resolve():
                _fail(f"cannot write {out}: it is an input of this command ({given}); give another output")


def _planned(out: FilePath, names: Iterable[str], inputs: Iterable[FilePath | None]) -> list[FilePath]:
    """The files a command will write in ``out`` (created and probed), none of them an input."""
    files = [_out_folder(out) / name for name in names]
    _not_inputs(files, inputs)
    return files


def _stem(out: FilePath, name: str, suffixes: Iterable[str], scenario: Scenario, source: str) -> FilePath:
    """OUT/NAME, whose NAME.SUFFIX files a command on ``scenario`` will write (:func:`_planned`);
    take them with :func:`_ext` (a NAME may hold dots: ``uturn_rear_v0.5``)."""
    _planned(out, [f"{name}.{x}" for x in suffixes], _inputs(scenario, source))
    return out / name


def _ext(stem: FilePath, suffix: str) -> FilePath:
    """STEM.SUFFIX, keeping every dot of STEM (``Path.with_suffix`` would cut ``v0.5_compare`` at its dot)."""
    return stem.with_name(f"{stem.name}.{suffix}")


def _inputs(scenario: Scenario, source: str) -> list[FilePath]:
    """The files a scenario was read from: its TOML file (unless built in) and its points file."""
    files = [FilePath(source)] if FilePath(source).is_file() else []
    if scenario.path.points_file is not None:
        files.append(FilePath(scenario.base_dir) / scenario.path.points_file)
    return files


@contextlib.contextmanager
def _writing(target: FilePath) -> Iterator[None]:
    """Writing the results: an OSError (disk full, a folder removed meanwhile) is ``cannot write``."""
    try:
        yield
    except OSError as exc:
        _cannot_write(exc.filename or target, exc)


def _scenario(source: str) -> tuple[Scenario, object]:
    """Load and check a scenario (every field, and its consistency on its path) before any work:
    (scenario, its path)."""
    try:
        scenario = load_scenario(source)
        return scenario, scenario.check(source=source)
    except (ScenarioError, ValueError) as exc:
        _fail(exc)


def _finite(value: float | None, option: str, low: float = -math.inf, high: float = math.inf,
            low_open: bool = False) -> float | None:
    """A number option, finite and within its range (a click FLOAT takes 'nan' and 'inf')."""
    if value is None:
        return None
    if not math.isfinite(value):
        _fail(f"{option}: must be finite (got {value})")
    if value < low or (low_open and value == low) or value > high:
        bound = f"> {low:g}" if low_open else f"≥ {low:g}"
        _fail(f"{option}: must be {bound}" + (f" and ≤ {high:g}" if math.isfinite(high) else "") + f" (got {value:g})")
    return value


@app.command("simulate")
def simulate_cmd(
    scenario: Annotated[str, typer.Argument(help="A scenario TOML file, or the name of a built-in scenario "
                                                  "(see 'offset-tracking scenario list').")],
    out: Annotated[FilePath, typer.Option(help="Folder for the log (CSV), the figure and the metrics "
                                               "(JSON).")] = FilePath("out/simulate"),
    figure: Annotated[bool, typer.Option(help="Write the figure (PNG).")] = True,
) -> None:
    """Run one scenario in closed loop.

    Writes OUT/NAME.csv, OUT/NAME.png, OUT/NAME.json and prints max / median / IQR / RMS of the
    implement error per path segment."""
    sc, path = _scenario(scenario)
    name = sc.name
    _stem(out, name, ("csv", "json", "png"), sc, scenario)
    try:
        result = _run_with_progress(sc.build(path=path))
    except (ScenarioError, ValueError) as exc:
        _fail(exc)
    with _writing(out):
        result.write_csv(out / f"{name}.csv")
        (out / f"{name}.json").write_text(json_text(_summary(result)), encoding="utf-8")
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
    optimum: Annotated[bool, typer.Option(help="Solve the offline optimum too (the slowest part: 7–20 s for "
                                                   "each of the two implements).")] = True,
) -> None:
    """The built-in paper-like scenario, every method, the validation figure.

    Path 1 (L1, C1, C2, L2) with the implement at the front and at the rear: runs the paper's
    optimal predictive law (Table 1 parameters) and every alternative (lateral servoing,
    backstepping, rear-axle chained form, pure pursuit and its offset variant, Stanley, the NMPC)
    and the offline optimum; writes the validation figure, the trajectories, per-run figures and
    logs of the optimal predictive law, the comparison tables and a summary."""
    from .controllers import LAWS

    _out_folder(out)
    comparisons = {label: _run_comparison(load_scenario(name), list(LAWS), optimum)
                   for label, name in DEMO_SCENARIOS.items()}
    results = {label: c.results["optimal_predictive"] for label, c in comparisons.items()}
    with _writing(out):
        written = _write_demo(out, comparisons, results)
    console.print(_metrics_table("Path 1, optimal predictive law (paper's Table 1 parameters)", results))
    for label, comparison in comparisons.items():
        console.print(_comparison_table(f"Path 1, {label} implement: every method (whole run)", comparison,
                                        segments=False))
    for label, result in results.items():
        t = _timing(result)
        console.print(f"{label}: termination {result.termination}, statuses {result.statuses}, optimal predictive "
                      f"law {t['median_us']:.1f} µs per call (median; p99 {t['p99_us']:.1f} µs)")
    console.print("wrote " + ", ".join(str(p) for p in written))


def _write_demo(out: FilePath, comparisons: dict, results: dict[str, RunResult]) -> list[FilePath]:
    from .plotting import plot_run, plot_trajectories, plot_validation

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
    (out / "summary.json").write_text(json_text(summary), encoding="utf-8")
    (out / "summary.md").write_text(_markdown_summary(results, comparisons), encoding="utf-8")
    written += [out / "summary.json", out / "summary.md"]
    return written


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
    if result.optimum is not None and not result.optimum.verified:  # never shown as if it were the reference
        console.print(f"[bold red]{escape(scenario.name)}: offline reference failed, no excess or ratio:[/] "
                      f"{escape(result.optimum.message)}")
    return result


def _comparison_table(title: str, comparison, segments: bool = True) -> Table:
    table = Table(title=title, title_justify="left")
    longest = max((len(r["method"]) for r in comparison.rows()), default=6)
    for col in ("method", "segment", "end", "max |e_I|", "median |e_I|", "IQR |e_I|", "RMS", "excess mm", "peak/ref",
                "µs/call", "statuses"):
        # the method's name whole (three laws begin with "optimal"); the other columns fold
        table.add_column(col, justify="left" if col in ("method", "segment", "end", "statuses") else "right",
                         no_wrap=col == "method", min_width=longest if col == "method" else None)
    for r in comparison.rows():
        if not segments and r["segment"] != "all":
            continue
        whole = r["segment"] == "all"
        end = r["termination"] if r["verdict"] == r["termination"] else f"{r['termination']}, {r['verdict']}"
        if r["termination"] != "end" or r["verdict"] != r["termination"]:
            end = f"[bold red]{end}[/]"
        ratio, excess = r["peak_ratio_to_reference"], r["excess_mm"]
        table.add_row(r["method"] if whole else "", r["segment"], end if whole else "", f"{r['max_abs']:.4f}",
                      f"{r['median_abs']:.4f}", f"{r['iqr_abs']:.4f}", f"{r['rms']:.4f}",
                      "—" if not np.isfinite(excess) else f"{excess:.1f}",
                      "—" if not np.isfinite(ratio) else f"{ratio:.3g}",
                      "—" if not np.isfinite(r["us_per_call_median"]) or r["method"] == "offline_optimum"
                      else f"{r['us_per_call_median']:.0f}", escape(r["statuses"]) if whole else "")
    table.caption = comparison.reference_note()
    return table


@app.command("compare")
def compare_cmd(
    scenario: Annotated[str, typer.Argument(help="A scenario TOML file or a built-in scenario name.")],
    controllers: Annotated[str, typer.Option(help="Comma-separated laws, or 'all'.")] = "all",
    optimum: Annotated[bool, typer.Option(help="Also solve the offline reference (the best plan found with the "
                                               "whole path known, verified by replay).")] = True,
    logs: Annotated[bool, typer.Option(help="Also write each method's log (CSV, one row per control step).")] = False,
    out: Annotated[FilePath, typer.Option(help="Folder for the figure (PNG), the table (CSV, Markdown) and, with "
                                               "--logs, the logs.")] = FilePath("out/compare"),
) -> None:
    """Run several controllers on one scenario, side by side, against the offline reference.

    Writes OUT/NAME_compare.png (e_I along s with the segments shaded, box plots per method),
    OUT/NAME_compare.csv and .md (termination, verdict and statuses; max / median / IQR / RMS per
    method and segment; the peak's excess over the reference in mm, and its ratio to it where the
    reference is above 1 mm; time per call) and, with --logs, OUT/NAME_METHOD_log.csv."""
    from .controllers import LAWS
    from .plotting import plot_validation

    laws = list(LAWS) if controllers.strip() == "all" else [c.strip() for c in controllers.split(",") if c.strip()]
    if unknown := [law for law in laws if law not in LAWS] or ([] if laws else ["(none)"]):
        _fail(f"--controllers: unknown law(s) {', '.join(unknown)}; known: {', '.join(LAWS)}")
    sc, _ = _scenario(scenario)
    stem = _stem(out, f"{sc.name}_compare", ("csv", "md", "png"), sc, scenario)
    if logs:
        methods = [*laws, *(["offline_optimum"] if optimum else [])]
        _planned(out, [f"{sc.name}_{m}_log.csv" for m in methods], _inputs(sc, scenario))
    try:
        comparison = _run_comparison(sc, laws, optimum)
    except (ScenarioError, ValueError) as exc:
        _fail(exc)
    with _writing(out):
        comparison.write_csv(_ext(stem, "csv"))
        _ext(stem, "md").write_text(comparison.markdown(), encoding="utf-8")
        figure = plot_validation({sc.name: comparison.results}, _ext(stem, "png"))
        written = [_ext(stem, "csv"), _ext(stem, "md"), figure]
        if logs:
            written += comparison.write_logs(out, sc.name)
    console.print(_comparison_table(f"{sc.name}: implement error per method (m)", comparison))
    console.print("wrote " + ", ".join(str(w) for w in written))


@app.command("tune")
def tune_cmd(
    scenario: Annotated[str, typer.Argument(help="A scenario TOML file or a built-in scenario name.")],
    law: Annotated[str, typer.Option(help="The law to tune (see 'offset-tracking laws').")],
    metric: Annotated[str, typer.Option(help="max_abs, median_abs, rms, iqr_abs, ...")] = "max_abs",
    segment: Annotated[str, typer.Option(help="'all' or a segment name of the path.")] = "all",
    budget: Annotated[int, typer.Option(min=10, help="About how many simulations to spend.")] = 200,
    seed: Annotated[int, typer.Option(help="Seed of the search.")] = 0,
    out: Annotated[FilePath, typer.Option(help="Folder for the result (JSON and a TOML snippet).")]
    = FilePath("out/tune"),
) -> None:
    """Tune a law's gains fairly: the best parameters for a metric of the implement error.

    Searches the law's gains within their documented ranges (differential evolution) to minimise
    a metric of the implement error; prints the best parameters as a \\[controller] table."""
    from .studies.tuning import check_tuning, tune

    sc, _ = _scenario(scenario)
    try:
        check_tuning(sc, law, metric, segment, budget)
    except ValueError as exc:
        _fail(exc)
    stem = _stem(out, f"{sc.name}_tuned_{law}", ("toml", "json"), sc, scenario)
    try:
        with _stage_progress(transient=True) as progress:
            task = progress.add_task(f"tuning {law}", total=budget)
            result = tune(sc, law, metric, segment, budget, seed,
                          progress=lambda n, best: progress.update(
                              task, completed=min(n, budget), description=f"tuning {law}: best {best:.4f} m"))
    except (ScenarioError, ValueError) as exc:
        _fail(exc)
    with _writing(out):
        _ext(stem, "toml").write_text(result.toml(), encoding="utf-8")
        _ext(stem, "json").write_text(json_text({
            "law": law, "metric": metric, "segment": segment, "start_value_m": result.start_value,
            "best_value_m": result.best_value, "evaluations": result.evaluations, "best": result.best.model_dump(),
            "history": result.history}), encoding="utf-8")
    console.print(f"{law} on {sc.name}: {metric} over {segment} {result.start_value:.4f} m → {result.best_value:.4f} m "
                  f"in {result.evaluations} runs")
    typer.echo(result.toml(), nl=False)
    console.print(f"wrote {_ext(stem, 'toml')}, {_ext(stem, 'json')}")


@app.command("monte-carlo")
def monte_carlo_cmd(
    scenario: Annotated[str, typer.Argument(help="A scenario TOML file or a built-in scenario name.")],
    controllers: Annotated[str, typer.Option(help="Comma-separated laws.")] = "optimal_predictive",
    runs: Annotated[int, typer.Option(min=1, max=MAX_SEEDS, help="Seeds per law.")] = 20,
    seed: Annotated[int, typer.Option(min=0, help="First seed.")] = 0,
    workers: Annotated[int, typer.Option(min=1, max=MAX_WORKERS, help="Processes to run in parallel.")] = 2,
    out: Annotated[FilePath, typer.Option(help="Folder for the per-run table (CSV) and the figure.")]
    = FilePath("out/monte-carlo"),
) -> None:
    """Run a scenario with many seeds for each law: the spread of its implement error.

    Each seed draws the scenario's noise, bias and dropouts anew; prints the median and quartiles
    across runs of the peak and of the median |e_I|, writes every run's metrics and a box plot of
    the peaks."""
    from .studies.monte_carlo import monte_carlo
    from .plotting import plot_peaks

    laws = [c.strip() for c in controllers.split(",") if c.strip()]
    sc, _ = _scenario(scenario)
    try:
        if not laws:
            raise ValueError("--controllers: no law given")
        for law in laws:
            sc.params_for(law)
    except ValueError as exc:
        _fail(exc)
    stem = _stem(out, f"{sc.name}_monte_carlo", ("csv", "png"), sc, scenario)
    try:
        with _stage_progress(transient=True) as progress:
            task = progress.add_task(f"{sc.name}: Monte Carlo", total=runs * len(laws))
            result = monte_carlo(sc, laws, runs, seed, workers, progress=lambda k, n: progress.update(task, completed=k))
    except SweepInterrupted as exc:
        _interrupted(exc)
    except (ScenarioError, ValueError) as exc:
        _fail(exc)
    with _writing(out):
        result.write_csv(_ext(stem, "csv"))
        figure = plot_peaks(result, _ext(stem, "png"))
    table = Table(title=f"{sc.name}: {runs} seeds per law (m)", title_justify="left")
    for col in ("law", "reached end", "degraded", "peak: median", "peak: IQR", "peak: worst", "median |e_I|: median",
                "median |e_I|: IQR"):
        table.add_column(col, justify="left" if col == "law" else "right", no_wrap=col == "law")
    for law, s in result.summary().items():
        table.add_row(law, f"{s['reached_end']}/{s['runs']}", str(s["degraded"]), f"{s['peak_median']:.4f}",
                      f"{s['peak_q25']:.4f}–{s['peak_q75']:.4f}", f"{s['peak_max']:.4f}",
                      f"{s['median_median']:.4f}", f"{s['median_q25']:.4f}–{s['median_q75']:.4f}")
    console.print(table)
    console.print(f"wrote {_ext(stem, 'csv')}, {figure}")


class _Stages:
    """A rich progress bar per named stage, fed by ``callback(stage, done, total)``."""

    def __init__(self, progress: Progress) -> None:
        self.progress = progress
        self.tasks: dict[str, int] = {}

    def __call__(self, stage: str, done: int, total: int) -> None:
        if stage not in self.tasks:
            self.tasks[stage] = self.progress.add_task(stage, total=total)
        self.progress.update(self.tasks[stage], completed=done, total=total)


def _stage_progress(transient: bool = False) -> Progress:
    """Bars of counted work (runs, simulations): description, bar, done/total, time."""
    return _progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                     TimeElapsedColumn(), transient=transient)


@app.command("sweep")
def sweep_cmd(
    scenario: Annotated[str, typer.Argument(help="A scenario TOML file or a built-in scenario name.")],
    param: Annotated[list[str], typer.Option(
        "--param", "-p", help="A swept field: 'section.field=v1,v2' (list), 'section.field=lo:hi:n' (n values, "
        "ends included) or, with --random, 'section.field=lo:hi'. Repeat for several fields.")] = [],
    zip_: Annotated[bool, typer.Option("--zip", help="Take the lists side by side instead of their product.")] = False,
    random: Annotated[int, typer.Option(min=0, max=MAX_RUNS, help="Draw this many random points (Latin "
                                                                  "hypercube) in the lo:hi ranges instead of a grid.")] = 0,
    seeds: Annotated[int, typer.Option(min=1, max=MAX_SEEDS, help="Seeds per point.")] = 1,
    first_seed: Annotated[int, typer.Option(min=0, help="First seed.")] = 0,
    workers: Annotated[int, typer.Option(min=1, max=MAX_WORKERS, help="Local processes.")] = 2,
    scheduler: Annotated[str | None, typer.Option(help="A Dask scheduler address (tcp://host:8786): run there "
                                                       "instead of locally.")] = None,
    cache: Annotated[FilePath | None, typer.Option(help="Folder of finished runs (reused when nothing that "
                                                        "affects them changed).")] = FilePath("out/cache"),
    no_cache: Annotated[bool, typer.Option("--no-cache", help="Recompute everything, store nothing.")] = False,
    out: Annotated[FilePath, typer.Option(help="Folder for the tidy table (OUT/NAME_sweep.csv: one row per run "
                                               "and segment) and the figure, or the table's .csv file itself.")]
    = FilePath("out/sweep"),
    plot: Annotated[str | None, typer.Option(help="A swept field to plot the median |e_I| (25–75 % band) and "
                                                  "the peak against.")] = None,
) -> None:
    """Run a scenario over a grid, a list or random samples of any of its fields.

    Each point runs with many seeds, in parallel (or on Dask), finished runs cached (Ctrl-C keeps
    them: a rerun continues); writes one tidy table and prints the median over seeds of each
    point's peak and median |e_I|."""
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
        if plot and plot not in axes:
            raise ValueError(f"--plot {plot!r} is not a swept field ({', '.join(axes) or 'none'})")
        if plot and not all(isinstance(p[plot], (int, float)) and not isinstance(p[plot], bool) for p in points):
            raise ValueError(f"--plot {plot!r}: its values are not numbers; plot a numeric field")
        sc.check(source=scenario)
        sweep = Sweep(sc, points, range(first_seed, first_seed + seeds))
    except (ScenarioError, ValueError) as exc:
        _fail(exc)
    table_file = out if out.suffix.lower() == ".csv" and not out.is_dir() else out / f"{sc.name}_sweep.csv"
    _not_inputs([_out_file(table_file), table_file.with_suffix(".png")], _inputs(sc, scenario))
    if not no_cache and cache is not None:
        _out_folder(cache)
    try:
        with _stage_progress() as progress:
            stages = _Stages(progress)
            result = run_sweep(sweep, workers=workers, cache=None if no_cache else cache, scheduler=scheduler,
                               progress=lambda d, n: stages(f"{sc.name}: sweep", d, n))
    except SweepInterrupted as exc:
        _interrupted(exc)
    except (ScenarioError, ValueError, RuntimeError) as exc:
        _fail(exc)
    except OSError as exc:  # the cache folder once the sweep runs, or a Dask scheduler out of reach
        _cannot_write(exc.filename, exc) if exc.filename else _fail(exc)
    with _writing(table_file):
        result.write_csv(table_file)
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

        with _writing(table_file):
            written.append(plot_sweep(summary, plot, table_file.with_suffix(".png"), title=sc.name))
    console.print(f"{result.computed} runs computed, {result.cached} from the cache; wrote "
                  + ", ".join(str(w) for w in written))


@app.command("scorecard")
def scorecard_cmd(
    out: Annotated[FilePath, typer.Option(help="Folder for scorecard.csv, scorecard.md and scorecard.png.")]
    = FilePath("out/scorecard"),
    quick: Annotated[bool, typer.Option(help="A token amount of work (4 laws, one scenario of each kind, one seed; "
                                             "under 2 minutes on 2 cores), for tests.")] = False,
    laws: Annotated[str | None, typer.Option(help="Comma-separated laws, 'default' (every law but the NMPC and "
                                                  "the moving implements' own), 'all' (the NMPC too: slow) or "
                                                  "'implements' (the laws for a towed implement or a side-shift, "
                                                  "docs/implements.md).")] = None,
    scenarios: Annotated[str | None, typer.Option(help="Comma-separated built-in names or TOML files, "
                                                       "'library' (default: the built-in library) or 'implements' "
                                                       "(its towed and side-shift scenarios).")] = None,
    plants: Annotated[str | None, typer.Option(help="Comma-separated plants: ideal, field_flat, field_slope "
                                                    "(default: all three).")] = None,
    seeds: Annotated[int | None, typer.Option(min=1, max=MAX_SEEDS, help="Seeds per cell on the field plants "
                                                                         "(default 5; 1 with --quick); the "
                                                                         "deterministic ideal plant runs one.")] = None,
    first_seed: Annotated[int, typer.Option(min=0, help="First seed.")] = 0,
    workers: Annotated[int, typer.Option(min=1, max=MAX_WORKERS, help="Local processes.")] = 2,
    scheduler: Annotated[str | None, typer.Option(help="A Dask scheduler address (tcp://host:8786): run there "
                                                       "instead of locally.")] = None,
    cache: Annotated[FilePath | None, typer.Option(help="Folder of finished runs (default OUT/cache).")] = None,
    no_cache: Annotated[bool, typer.Option("--no-cache", help="Recompute everything, store nothing.")] = False,
    figure: Annotated[bool, typer.Option(help="Draw the figure (PNG).")] = True,
) -> None:
    """Every law on every scenario of the library, on three plants, over seeds: a table, a scorecard and heat maps.

    Writes OUT/scorecard.csv (a row per run and segment), OUT/scorecard.md (the best four laws, a
    table per plant — ideal, field on flat ground, field on a cross slope — every lost or degraded
    cell) and OUT/scorecard.png (heat maps of the peak |e_I|)."""
    from .studies.scorecard import DEFAULT_SEEDS, scorecard

    _planned(out, ["scorecard.csv", "scorecard.md", *(["scorecard.png"] if figure else [])], [])
    if not no_cache:
        _out_folder(cache or out / "cache")
    try:
        with _stage_progress() as progress:
            stages = _Stages(progress)
            card = scorecard(laws=laws or ("quick" if quick else None),
                             scenarios=scenarios or ("quick" if quick else None), plants=plants,
                             seeds=seeds or (1 if quick else DEFAULT_SEEDS), first_seed=first_seed, workers=workers,
                             cache=None if no_cache else (cache or out / "cache"), scheduler=scheduler,
                             progress=lambda d, n: stages("scorecard", d, n))
    except SweepInterrupted as exc:
        _interrupted(exc)
    except (ScenarioError, ValueError, RuntimeError) as exc:
        _fail(exc)
    except OSError as exc:
        _cannot_write(exc.filename, exc) if exc.filename else _fail(exc)
    with _writing(out):
        written = card.write(out, figure=figure)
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
    seeds: Annotated[int | None, typer.Option(min=1, max=MAX_SEEDS, help="Seeds per field-plant point (default "
                                                                         "20; 2 with --quick).")] = None,
    tune_budget: Annotated[int | None, typer.Option(min=4, help="Simulations per law and implement in the "
                                                                "tuning (default 150).")] = None,
    workers: Annotated[int, typer.Option(min=1, max=MAX_WORKERS, help="Local processes.")] = 2,
    scheduler: Annotated[str | None, typer.Option(help="A Dask scheduler address: run the sweeps there.")] = None,
    cache: Annotated[FilePath | None, typer.Option(help="Folder of finished runs (default OUT/cache).")] = None,
) -> None:
    """Reproduce the paper's two experiments and compare with its statements.

    Experiment 1: path 1 validation, front and rear, Table 1 and tuned gains, ideal and field
    plant; Experiment 2: path 2 prediction horizon, Table 2. Writes OUT/report.md with its figures
    and tidy tables, comparing our numbers with the paper's statements."""
    from .studies.reproduce import ReproduceConfig, reproduce
    from .studies.tuning import MAX_BUDGET

    if tune_budget is not None and tune_budget > MAX_BUDGET:
        _fail(f"--tune-budget: at most {MAX_BUDGET} simulations (got {tune_budget})")
    overrides = {k: v for k, v in (("seeds", seeds), ("tune_budget", tune_budget)) if v is not None}
    config = (ReproduceConfig.quick_mode if quick else ReproduceConfig)(workers=workers, scheduler=scheduler,
                                                                        cache=cache, **overrides)
    _out_folder(out)
    if cache is not None:
        _out_folder(cache)
    try:
        with _stage_progress() as progress:
            report = reproduce(out, config, progress=_Stages(progress))
    except KeyboardInterrupt as exc:
        _interrupted(exc)
    except (ScenarioError, ValueError, RuntimeError) as exc:
        _fail(exc)
    except OSError as exc:
        _cannot_write(exc.filename, exc) if exc.filename else _fail(exc)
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
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise typer.BadParameter(f"expected {count} comma-separated finite numbers, got {text!r}", param_hint=option)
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
    implement: Annotated[str | None, typer.Option("--implement", help="I_s,I_y (m, robot frame: I_s > 0 in front, "
                                                                      "I_y > 0 to the left), e.g. "
                                                                      "--implement=-2.0,-0.5.")] = None,
    out: Annotated[FilePath, typer.Option(help="Folder for the evaluated log (CSV), the figure (PNG) and the "
                                               "metrics (JSON).")] = FilePath("out/evaluate"),
    scenario: Annotated[str | None, typer.Option(help="Take the implement from this scenario (file or built-in "
                                                      "name) instead of --implement: a towed implement or a "
                                                      "side-shift then reads the log's hitch angle and shift "
                                                      "(docs/implements.md).")] = None,
    topic: Annotated[list[str] | None, typer.Option(help="ROLE=TOPIC for a bag (roles: pose, heading, steering, "
                                                         "speed, command; an empty TOPIC means none); repeatable.")] = None,
    pose_offset: Annotated[str | None, typer.Option(help="a_x,a_y (m, robot frame) of the logged point when it "
                                                         "is not the rear axle (an antenna, base_link).")] = None,
    figure: Annotated[bool, typer.Option(help="Write the figure (PNG).")] = True,
) -> None:
    """Measure a logged run against a path, as a simulation is measured.

    The exact implement error e_I along the log and max / median / IQR / RMS per path segment;
    warns when the log is far from the path (the wrong path, or another frame). Writes
    OUT/NAME_evaluated.csv (the simulator's log columns), OUT/NAME_evaluation.json and
    OUT/NAME_evaluation.png."""
    from .field.evaluate import evaluate_files
    from .plant.vehicle import Implement

    if (implement is None) == (scenario is None):
        _fail("give exactly one of --implement and --scenario")
    offset = _numbers(pose_offset, "--pose-offset", 2) if pose_offset else None
    if scenario is not None:
        from .scenario import ScenarioError, load_scenario
        try:
            point = load_scenario(scenario).implement
        except ScenarioError as exc:
            _fail(exc)
    else:
        i_s, i_y = _numbers(implement, "--implement", 2)
        try:
            point = Implement(i_s, i_y)
        except ValidationError as exc:
            _fail(exc, "--implement: ")
    _planned(out, [f"{log.stem}_{x}" for x in ("evaluated.csv", "evaluation.json", "evaluation.png")], [log, path])
    try:
        evaluation = evaluate_files(log, path, point, topics=_topics(topic), pose_offset=offset)
    except (ValueError, OSError) as exc:
        _fail(exc)
    with _writing(out):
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
    out: Annotated[FilePath, typer.Option(help="Folder for the replay's CSV.")] = FilePath("out/replay"),
    topic: Annotated[list[str] | None, typer.Option(help="ROLE=TOPIC for a bag; repeatable.")] = None,
    bag: Annotated[FilePath | None, typer.Option(help="Also write the replay as a rosbag2 folder (commands as "
                                                      "AckermannDriveStamped, errors as TrackingError).")] = None,
    storage: Annotated[str, typer.Option(help="Storage of --bag: 'mcap' or 'sqlite3'.")] = "mcap",
    estimator: Annotated[str | None, typer.Option(help="The state estimator between the log and the law: 'auto' "
                                                       "(on for a non-ideal plant), 'ekf' or 'none'; default the "
                                                       "scenario's [estimator].")] = None,
) -> None:
    """Run a law open-loop on a logged run: what it would have commanded.

    Step by step, the law's command and its status; compares with the logged commands when the log
    has them. The scenario's state estimator (on for a non-ideal plant) stands between the logged
    poses and the law, as in the simulator. Writes OUT/NAME_replay.csv (and, with --bag, a ROS 2 bag
    to view in Foxglove or PlotJuggler)."""
    from .field.replay import replay
    from .io.logs import read_log

    _finite(period, "--period", 0.0, low_open=True)
    if storage not in ("mcap", "sqlite3"):
        _fail(f"--storage must be 'mcap' or 'sqlite3', got {storage!r}")
    if estimator not in (None, "auto", "ekf", "none"):
        _fail(f"--estimator must be 'auto', 'ekf' or 'none', got {estimator!r}")
    try:
        sc = load_scenario(scenario)
        if estimator is not None:
            sc = sc.with_changes(estimator={"kind": estimator})
        controller = sc.build_controller(sc.params_for(law) if law else None)
    except (ScenarioError, ValueError) as exc:
        _fail(exc)
    csv_file, = _planned(out, [f"{log.stem}_replay.csv"], [log, path, *_inputs(sc, scenario)])
    if bag is not None:
        _new_folder(bag, "--bag")
    try:
        frame = None
        if path is not None:
            from .io.paths import load_path

            loaded = load_path(path)
            reference, frame = loaded.path, loaded.frame
        else:
            reference = sc.build_path()
        run = read_log(log, frame=frame, topics=_topics(topic))
        result = replay(run, reference, sc.implement, controller, period=period,
                        lost_distance=sc.simulation.lost_distance, stale_after=sc.gnss.stale_after,
                        estimator=sc.build_estimator())
    except (ScenarioError, ValueError, OSError) as exc:
        _fail(exc)
    with _writing(out):
        file = result.write_csv(csv_file)
    if bag is not None:
        try:
            file = f"{file}, {result.write_bag(bag, storage=storage)} ({storage})"
        except ValueError as exc:
            _fail(exc)
        except OSError as exc:
            _cannot_write(bag, exc)
    console.print(f"replayed {result.law} on {escape(run.source)}{' through the estimator' if result.estimates else ''}: "
                  f"{len(result.log['t'])} steps; statuses {result.statuses}", highlight=False)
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
    """Simulate a scenario and write the run as a ROS 2 bag for Foxglove / PlotJuggler.

    Topics: /odom (nav_msgs/Odometry), /steering/measured and /cmd_ackermann
    (AckermannDriveStamped), /offset_tracking/tracking_error (TrackingError), /fix with --origin;
    definitions embedded. 'offset-tracking path export NAME FILE' writes the scenario's path, to
    evaluate the bag against."""
    from .geometry.geo import LocalFrame
    from .simulation import run_to_bag

    if storage not in ("mcap", "sqlite3"):
        _fail(f"--storage must be 'mcap' or 'sqlite3', got {storage!r}")
    try:
        frame = LocalFrame.around(*_numbers(origin, "--origin", 2)) if origin else None
    except ValueError as exc:
        _fail(exc, "--origin: ")
    sc, path = _scenario(scenario)
    _new_folder(bag, "the bag")
    try:
        result = _run_with_progress(sc.build(path=path))
        written = run_to_bag(result, bag, storage=storage, frame=frame)
    except (ScenarioError, ValueError) as exc:
        _fail(exc)
    except OSError as exc:
        _cannot_write(bag, exc)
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


path_app = typer.Typer(help="Read recorded or planned paths (CSV, NMEA, GeoJSON, Fields2Cover, ROS 2 bag); write a "
                       "scenario's path.",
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
    peak = float(np.abs(curvature).max())
    radius = "none: a straight line" if peak < 1e-9 else f"min radius {1.0 / peak:.2f} m"
    table.add_row("curvature", f"{curvature.min():+.4f} … {curvature.max():+.4f} 1/m ({radius})")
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
    _finite(noise, "--noise", 0.0, 1.0)
    if out is not None:
        _not_inputs([_out_file(out)], [file])
    loaded = _load_path_file(file, format, noise, frame)
    _print_loaded(loaded)
    if out is not None:
        from .io.paths import save_path_csv, save_path_geojson

        if out.suffix.lower() in (".geojson", ".json"):
            if loaded.frame is None:
                _fail(ValueError(f"{file}: local x/y input has no geographic frame; write a .csv instead"))
            with _writing(out):
                save_path_geojson(loaded, out)
        else:
            with _writing(out):
                save_path_csv(loaded, out)
        console.print(f"wrote {out}")


@path_app.command("info")
def path_info(
    file: Annotated[FilePath, typer.Argument(help="path file, or a ROS 2 bag folder")],
    format: Annotated[str | None, typer.Option(help="csv, nmea, geojson, fields2cover or rosbag (default: guessed)")] = None,
) -> None:
    """Length, number of points, curvature range, segments, frame and warnings of a path file."""
    _print_loaded(_load_path_file(file, format, None, "enu"))


@path_app.command("export")
def path_export(
    scenario: Annotated[str, typer.Argument(help="A scenario TOML file or a built-in scenario name.")],
    file: Annotated[FilePath, typer.Argument(help="The path file to write: .csv (s, x, y, heading, curvature, "
                                                  "segment; lat, lon with --origin) or .geojson (needs --origin).")],
    origin: Annotated[str | None, typer.Option(help="LAT,LON (degrees) of the local frame's origin, as given to "
                                                    "'export-bag --origin': adds latitude/longitude.")] = None,
) -> None:
    """Write a scenario's path to a path file (to evaluate a bag or a log against it).

    The path as the scenario builds it (its primitives, or its points file fitted), sampled every
    0.1 m and at the segment boundaries; 'offset-tracking evaluate LOG --path FILE' and every path
    reader read it back as it was."""
    from .geometry.geo import LocalFrame
    from .io.paths import save_path_csv, save_path_geojson

    try:
        frame = LocalFrame.around(*_numbers(origin, "--origin", 2)) if origin else None
    except ValueError as exc:
        _fail(exc, "--origin: ")
    geojson = file.suffix.lower() in (".geojson", ".json")
    if geojson and frame is None:
        _fail(f"{file}: GeoJSON is in latitude/longitude: give --origin LAT,LON (or write a .csv)")
    try:
        sc = load_scenario(scenario)
        path = sc.build_path()
    except (ScenarioError, ValueError) as exc:
        _fail(exc)
    _not_inputs([_out_file(file)], _inputs(sc, scenario))
    with _writing(file):
        (save_path_geojson if geojson else save_path_csv)(path, file, frame)
    console.print(f"wrote {file}: the path of {sc.name}, {path.length:.3f} m, segments "
                  f"{', '.join(g.name for g in path.segments) or 'none'}")


if __name__ == "__main__":  # pragma: no cover
    app()
