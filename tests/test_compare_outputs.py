"""compare says what happened (termination, verdict, statuses, logs), measures against the
reference in millimetres (a ratio only above 1 mm), and draws a figure a dozen methods can share."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from offset_tracking.cli import app
from offset_tracking.plotting import METHOD_STYLES, method_styles, plot_validation
from offset_tracking.scenario import load_scenario
from offset_tracking.studies.compare import OPTIMUM, RATIO_FLOOR, compare

runner = CliRunner()
SHORT = load_scenario("path1_rear").with_changes(path={"segments": [
    {"type": "straight", "length": 6.0, "name": "L1"}, {"type": "arc", "radius": 20.0, "length": 6.0,
                                                           "direction": "left", "name": "C1"}]})


def test_rows_carry_termination_verdict_statuses_and_the_distance_to_the_reference():
    front = SHORT.with_changes(implement={"longitudinal": 2.0}, controller={"law": "optimal_predictive"})
    comparison = compare(front, ["optimal_predictive", "optimal_preview"])
    assert comparison.reference is not None and comparison.optimum.verified
    rows = {(r["method"], r["segment"]): r for r in comparison.rows()}
    ref_peak = comparison.results[OPTIMUM].metrics["all"]["max_abs"]
    assert ref_peak < RATIO_FLOOR  # a front implement: the reference is ~1e-6 m
    r = rows[("optimal_predictive", "all")]
    assert r["termination"] == "end" and r["verdict"] == "end" and r["statuses"].startswith("ok ")
    assert r["excess_mm"] == pytest.approx((r["max_abs"] - ref_peak) * 1e3)
    assert math.isnan(r["peak_ratio_to_reference"])  # no ratio to a reference below 1 mm
    md = comparison.markdown()
    assert "excess over reference (mm)" in md and "ratios only above 1 mm" in md and "| termination (verdict) |" in md


def test_a_lost_run_reads_as_lost_everywhere(tmp_path):
    lost = SHORT.with_changes(simulation={"lost_distance": 0.6})  # the paper's rear backstepping gains diverge
    comparison = compare(lost.with_changes(path={"segments": [{"type": "straight", "length": 40.0}]},
                                           initial={"lateral_offset": 0.4}), ["backstepping"], optimum=False)
    row = next(r for r in comparison.rows() if r["segment"] == "all")
    assert row["termination"] == "lost_path" and row["verdict"] == "lost_path"
    assert "**lost_path**" in comparison.markdown() and "lost_path" in row["statuses"]


def test_the_figure_gives_a_dozen_methods_each_its_own_look_and_keeps_the_legend_outside(tmp_path):
    base = compare(SHORT, ["optimal_predictive"], optimum=False).results["optimal_predictive"]
    methods = list(METHOD_STYLES)
    assert len(methods) == 12 and len(set(METHOD_STYLES.values())) == 12
    styles = method_styles([*methods, "a_new_law", "another"])
    assert len(set(styles.values())) == 14  # unknown methods get looks no other method has
    runs = {m: base for m in methods}
    fig_file = plot_validation({"rear": runs}, tmp_path / "v.png")
    assert fig_file.stat().st_size > 10_000
    import matplotlib.pyplot as plt

    from offset_tracking import plotting

    saved = plotting._save
    captured = {}
    plotting._save = lambda f, file: captured.setdefault("fig", f) or tmp_path / "x.png"
    try:
        plot_validation({"rear": runs}, tmp_path / "w.png")
    finally:
        plotting._save = saved
    fig = captured["fig"]
    ax = fig.axes[0]
    looks = [(line.get_color(), line.get_linestyle()) for line in ax.get_lines()[1:]]  # [0] is the zero line
    assert len(looks) == 12 and len(set(looks)) == 12
    legend = ax.get_legend()
    assert legend is not None and legend.get_bbox_to_anchor().x0 >= ax.get_window_extent().x1 - 1
    plt.close(fig)


def test_the_scale_is_set_by_the_methods_that_stay_on_the_path(tmp_path):
    import matplotlib.pyplot as plt

    from offset_tracking import plotting

    row = SHORT.with_changes(path={"segments": [{"type": "straight", "length": 40.0, "name": "row"},
                                                {"type": "arc", "radius": 20.0, "length": 6.0, "direction": "left",
                                                 "name": "bend"}]})
    runs = compare(row, ["optimal_preview", "rear_axle"], optimum=False).results  # rear_axle: the implement 0.5 m off
    good, bad = runs["optimal_preview"], runs["rear_axle"]
    assert good.verdict == "end" and bad.verdict != "end"
    captured = {}
    saved = plotting._save
    plotting._save = lambda f, file: captured.setdefault("fig", f) or tmp_path / "x.png"
    try:
        plot_validation({"rear": {"optimal_preview": good, "rear_axle": bad}}, tmp_path / "s.png")
    finally:
        plotting._save = saved
    ax = captured["fig"].axes[0]
    top = ax.get_ylim()[1]
    assert top == pytest.approx(1.15 * np.max(np.abs(good.log["implement_error"])))
    assert any("off scale:" in t.get_text() and "rear_axle" in t.get_text() for t in ax.texts)
    plt.close(captured["fig"])


def _write_scenario(tmp_path, name: str):
    text = runner.invoke(app, ["scenario", "show", "path1_rear"]).output
    text = text.replace('name = "path1_rear"', f'name = "{name}"')
    file = tmp_path / f"{name}.toml"
    file.write_text(text, encoding="utf-8")
    return file


def test_dotted_names_do_not_overwrite_each_other(tmp_path):
    out = tmp_path / "out"
    for name in ("h3_rear_v0.5", "h3_rear_v0.6"):
        file = _write_scenario(tmp_path, name)
        res = runner.invoke(app, ["compare", str(file), "--controllers", "optimal_predictive,optimal_preview",
                                  "--no-optimum", "--logs", "--out", str(out)])
        assert res.exit_code == 0, res.output
    names = sorted(p.name for p in out.iterdir())
    for name in ("h3_rear_v0.5", "h3_rear_v0.6"):
        for suffix in ("compare.csv", "compare.md", "compare.png", "optimal_predictive_log.csv",
                       "optimal_preview_log.csv"):
            assert f"{name}_{suffix}" in names, names
    with (out / "h3_rear_v0.5_compare.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert {"termination", "verdict", "statuses", "excess_mm", "peak_ratio_to_reference"} <= set(rows[0])
    with (out / "h3_rear_v0.5_optimal_preview_log.csv").open() as fh:
        assert sum(1 for _ in fh) > 1000  # one row per control step
