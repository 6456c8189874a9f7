"""The command line: ``offset-tracking simulate | demo | scenario``."""

from __future__ import annotations

import json
from pathlib import Path as FilePath
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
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
console = Console()

DEMO_SCENARIOS = {"front": "path1_front", "rear": "path1_rear"}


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
    console.print(f"termination: {result.termination}; statuses: {result.statuses}; controller "
                  f"{timing['median_us']:.1f} µs per call (median, p99 {timing['p99_us']:.1f} µs)")
    console.print("wrote " + ", ".join(str(p) for p in written))


@app.command("demo")
def demo_cmd(
    out: Annotated[FilePath, typer.Option(help="Folder for the figures, logs and summary.")] = FilePath("out"),
) -> None:
    """The built-in paper-like scenario: path 1 (L1, C1, C2, L2) with the implement at the front and
    at the rear, the optimal predictive law with the paper's Table 1 parameters. Writes per-run logs
    and figures, the validation figure, the trajectories and a summary (Markdown and JSON)."""
    from .plotting import plot_run, plot_trajectories, plot_validation

    results = _run_with_progress(DEMO_SCENARIOS)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for label, result in results.items():
        result.write_csv(out / f"{result.scenario.name}.csv")
        written.append(plot_run(result, out / f"{result.scenario.name}.png"))
    written.append(plot_validation({f"{k} implement": {"optimal predictive": r} for k, r in results.items()},
                                   out / "validation.png"))
    written.append(plot_trajectories(results["rear"].path, results, out / "trajectories.png"))
    summary = {label: _summary(r) for label, r in results.items()}
    (out / "summary.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
    (out / "summary.md").write_text(_markdown_summary(results), encoding="utf-8")
    written += [out / "summary.json", out / "summary.md"]
    console.print(_metrics_table("Path 1, optimal predictive law (paper's Table 1 parameters)", results))
    for label, result in results.items():
        t = _timing(result)
        console.print(f"{label}: termination {result.termination}, statuses {result.statuses}, controller "
                      f"{t['median_us']:.1f} µs per call (median; p99 {t['p99_us']:.1f} µs)")
    console.print("wrote " + ", ".join(str(p) for p in written))


def _markdown_summary(results: dict[str, RunResult]) -> str:
    lines = ["# Demo: path 1, optimal predictive law", "",
             "Implement lateral error e_I (m) per segment (exact error, at the implement's own foot point).", "",
             "| implement | segment | max abs | median abs | IQR abs | median | RMS |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for label, result in results.items():
        for seg, m in result.metrics.items():
            if m["n"]:
                lines.append(f"| {label} | {seg} | {m['max_abs']:.4f} | {m['median_abs']:.4f} | "
                             f"{m['iqr_abs']:.4f} | {m['median']:+.4f} | {m['rms']:.4f} |")
    lines += ["", "Controller time per call (µs, this machine):", ""]
    for label, result in results.items():
        t = _timing(result)
        lines.append(f"- {label}: median {t['median_us']:.1f}, p99 {t['p99_us']:.1f} ({t['calls']} calls)")
    lines += ["", "![validation](validation.png)", "", "![trajectories](trajectories.png)", ""]
    return "\n".join(lines)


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


if __name__ == "__main__":  # pragma: no cover
    app()
