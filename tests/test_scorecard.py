"""The scorecard: 'scorecard --quick' works from the command line, its rows are single runs of the
same scenarios, plants and seeds, lost and degraded runs are reported and marked, and several
sweeps run as one pool give each sweep's own results."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from offset_tracking.cli import app
from offset_tracking.io.tables import read_table
from offset_tracking.scenario import load_scenario, with_plant
from offset_tracking.simulation import simulate
from offset_tracking.studies.scorecard import (COLUMNS, DEFAULT_LAWS, QUICK_LAWS, QUICK_SCENARIOS, library_scenarios,
                                               resolve_laws, resolve_plants, resolve_scenarios, scorecard)
from offset_tracking.studies.sweep import STAT_COLUMNS, Sweep, grid_of, run_sweep, run_sweeps


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """``offset-tracking scorecard --quick`` once, in two processes."""
    out = tmp_path_factory.mktemp("scorecard")
    res = CliRunner().invoke(app, ["scorecard", "--quick", "--workers", "2", "--out", str(out)])
    assert res.exit_code == 0, res.output
    return out, res.output


def _same(a, b) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and np.isnan(a) and np.isnan(b))


def test_quick_scorecard_from_the_command_line(quick):
    out, output = quick
    assert (out / "scorecard.png").stat().st_size > 20_000
    rows = read_table(out / "scorecard.csv")
    assert list(rows[0]) == list(COLUMNS)
    runs = [r for r in rows if r["segment"] == "all"]
    # one seed everywhere; the ideal plant is deterministic, so one run there too
    assert len(runs) == len(QUICK_LAWS) * len(QUICK_SCENARIOS) * 3
    assert {r["seed"] for r in runs} == {0}
    assert {(r["scenario"], r["law"], r["plant"]) for r in runs} == {
        (s, law, p) for s in QUICK_SCENARIOS for law in QUICK_LAWS for p in ("ideal", "field_flat", "field_slope")}
    for r in runs:  # every cell finite; the statuses add up to the steps
        assert np.isfinite(r["max_abs"]) and np.isfinite(r["median_abs"]) and np.isfinite(r["p95_abs"])
        assert r["median_abs"] <= r["p95_abs"] <= r["max_abs"]
        assert sum(r[c] for c in COLUMNS if c.startswith("status_")) == r["steps"]
        assert r["saturated_share"] == pytest.approx(r["status_saturated"] / r["steps"])
        assert r["us_per_step"] > 0
    md = (out / "scorecard.md").read_text()
    for heading in ("## The best four laws", "## Plant `ideal`", "## Plant `field_flat`", "## Plant `field_slope`",
                    "## Lost and degraded cells"):
        assert heading in md
    assert "96 runs (96 computed, 0 from the cache)" in output
    # a second run reads every run from the cache
    res = CliRunner().invoke(app, ["scorecard", "--quick", "--workers", "1", "--no-figure", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "(0 computed, 96 from the cache)" in res.output


@pytest.mark.parametrize("scenario", ["row_offset_rear", "s_bends_rear_v2"])
def test_rows_equal_single_runs_of_the_same_scenarios_and_seeds(quick, scenario):
    rows = [r for r in read_table(quick[0] / "scorecard.csv") if r["scenario"] == scenario]
    checked = set()
    for plant in ("ideal", "field_flat", "field_slope"):
        base = with_plant(load_scenario(scenario), plant)
        for law in QUICK_LAWS:
            mine = [r for r in rows if (r["plant"], r["law"]) == (plant, law)]
            sc = base.with_changes(simulation={"seed": mine[0]["seed"]})
            run = simulate(sc, sc.params_for(law))
            verdict = run.assess()
            assert [r["segment"] for r in mine] == list(run.metrics)
            for r in mine:
                m = run.metrics[r["segment"]]
                for key in STAT_COLUMNS:
                    assert _same(r[key], m[key]), (plant, law, r["segment"], key)
                assert r["termination"] == run.termination and r["verdict"] == verdict.label
                assert r["steps"] == len(run.log["t"])
                assert r["saturated_distance"] == verdict.saturated_distance
                assert r["over_threshold_distance"] == verdict.over_threshold_distance
                for status, count in run.statuses.items():
                    assert r[f"status_{status}"] == count
            checked.add((plant, law))
    assert len(checked) == 3 * len(QUICK_LAWS)


def test_lost_and_degraded_runs_are_reported_and_marked(quick):
    out, _ = quick
    runs = {(r["plant"], r["law"], r["scenario"]): r for r in read_table(out / "scorecard.csv") if r["segment"] == "all"}
    # backstepping with the paper's rear gains (+ sideslip observer): lost on the 2 m/s S-bends, and
    # oscillating at the steering limit for the whole 459 m long pass, yet reaching its end
    lost = runs[("ideal", "backstepping_slip", "s_bends_rear_v2")]
    assert lost["termination"] == "lost_path" and lost["verdict"] == "lost_path"
    degraded = runs[("ideal", "backstepping_slip", "long_pass_rear")]
    assert degraded["termination"] == "end" and degraded["verdict"] == "degraded"
    assert degraded["degraded_by"] == "saturation+error" and degraded["saturated_share"] > 0.2
    clean = runs[("ideal", "optimal_predictive", "long_pass_rear")]
    assert clean["termination"] == clean["verdict"] == "end" and clean["degraded_by"] == ""
    md = (out / "scorecard.md").read_text()
    ideal = md.split("## Plant `ideal`")[1].split("## Plant")[0]
    row = next(line for line in ideal.splitlines() if line.startswith("| backstepping_slip |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    header = next(line for line in ideal.splitlines() if line.startswith("| law |"))
    columns = [c.strip() for c in header.strip("|").split("|")]
    assert cells[columns.index("s_bends_rear_v2")].startswith("**lost 1/1**")
    assert cells[columns.index("long_pass_rear")].startswith("*degraded 1/1*")
    good = next(line for line in ideal.splitlines() if line.startswith("| optimal_predictive |"))
    assert "lost" not in good and "degraded" not in good
    failures = md.split("## Lost and degraded cells")[1]
    assert "| ideal | backstepping_slip | s_bends_rear_v2 | 1/1 | 0/1 |" in failures
    assert "| ideal | backstepping_slip | long_pass_rear | 0/1 | 1/1 | — | saturation+error:" in failures


def test_several_sweeps_as_one_pool_give_each_its_own_results(tmp_path):
    a = load_scenario("path1_rear").with_changes(simulation={"max_time": 15.0})
    b = with_plant(load_scenario("uturn_front"), "field_flat").with_changes(simulation={"max_time": 15.0})
    sweeps = [Sweep(a, grid_of({"controller.law": ["optimal_predictive", "backstepping"]})),
              Sweep(b, grid_of({"controller.horizon": [1.0, 2.0]}), seeds=[3, 4])]
    together = run_sweeps(sweeps, workers=2, cache=tmp_path, detail=True)
    alone = [run_sweep(s, detail=True) for s in sweeps]
    assert [r.computed for r in together] == [2, 4] and [r.cached for r in together] == [0, 0]
    for x, y in zip(together, alone):
        assert x.columns == y.columns and len(x.rows) == len(y.rows)
        for rx, ry in zip(x.rows, y.rows):
            assert all(_same(rx[k], ry[k]) for k in x.columns if k != "us_per_step"), (rx, ry)  # a wall-clock time
    again = run_sweeps(sweeps, cache=tmp_path)
    assert [r.cached for r in again] == [2, 4]
    assert "us_per_step" not in again[0].columns and "verdict" in again[0].columns


def test_choices():
    assert resolve_laws(None) == list(DEFAULT_LAWS) and "nmpc" not in DEFAULT_LAWS
    assert "nmpc" in resolve_laws("all") and resolve_laws("quick") == list(QUICK_LAWS)
    assert resolve_laws("stanley, optimal_preview") == ["stanley", "optimal_preview"]
    with pytest.raises(ValueError, match="unknown law"):
        resolve_laws("nope")
    assert resolve_scenarios(None) == library_scenarios()
    assert len(library_scenarios()) == 24 and not any(n.startswith(("path1", "path2")) for n in library_scenarios())
    assert resolve_plants("field_slope,ideal") == ["ideal", "field_slope"]
    with pytest.raises(ValueError, match="unknown plant"):
        resolve_plants("moon")
    res = CliRunner().invoke(app, ["scorecard", "--laws", "nope", "--out", "/nonexistent/x"])
    assert res.exit_code == 2 and "unknown law" in res.output


def test_seeds_on_the_field_plants_only():
    card = scorecard(laws="optimal_predictive", scenarios="uturn_rear", plants="ideal,field_flat", seeds=2,
                     first_seed=5)
    seeds = {(r["plant"], r["seed"]) for r in card.runs()}
    assert seeds == {("ideal", 5), ("field_flat", 5), ("field_flat", 6)}
    assert card.single_seed == ["ideal"]
    cell = card.cell("field_flat", "optimal_predictive", "uturn_rear")
    peaks = [r["max_abs"] for r in card.runs() if r["plant"] == "field_flat"]
    assert cell.runs == 2 and cell.peak == pytest.approx(np.median(peaks)) and cell.peak_worst == max(peaks)
    assert "median over 2 seeds (5–6)" in card.best_table(plants=("field_flat",))
