"""The verdict beyond 'end': a run that reaches the end oscillating or far off the path is
'degraded', in the run, compare, monte-carlo and sweep; the criteria are the scenario's [verdict]."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from offset_tracking.cli import app
from offset_tracking.metrics import VerdictParams, assess_run
from offset_tracking.scenario import ScenarioError, load_scenario
from offset_tracking.simulation import simulate
from offset_tracking.studies.compare import compare
from offset_tracking.studies.monte_carlo import monte_carlo
from offset_tracking.studies.sweep import Sweep, grid_of, run_sweep


@pytest.fixture(scope="module")
def path1_rear():
    return load_scenario("path1_rear")


def test_assess_run_criteria_and_their_boundaries():
    n = 1000  # 50 m at 0.05 m per step
    ok = np.array(["ok"] * n, dtype=object)
    quiet = np.zeros(n)
    clean = assess_run("end", ok, quiet, 0.05)
    assert clean.label == "end" and clean.reasons == () and clean.degraded_by == ""
    # saturated 6 m (120 steps, 12 %): sustained
    sat = ok.copy()
    sat[:120] = "saturated"
    v = assess_run("end", sat, quiet, 0.05)
    assert v.label == "degraded" and v.degraded_by == "saturation"
    assert v.saturated_distance == pytest.approx(6.0) and v.saturated_share == pytest.approx(0.12)
    # 6 m but only 3 % of a long run: not sustained (both are needed)
    long_ok = np.array(["ok"] * 4000, dtype=object)
    long_ok[:120] = "saturated"
    assert assess_run("end", long_ok, np.zeros(4000), 0.05).label == "end"
    # exactly at the distance: not beyond it
    sat = ok.copy()
    sat[:100] = "saturated"
    assert assess_run("end", sat, quiet, 0.05).label == "end"
    # |e_I| above 0.3 m for 25 m in pieces (an oscillation crossing the threshold): degraded
    e = 0.5 * np.sin(np.linspace(0, 40 * np.pi, n))
    v = assess_run("end", ok, e, 0.05)
    assert v.label == "degraded" and v.degraded_by == "error" and 20 < v.over_threshold_distance < 40
    # the same below the threshold, or shorter than the distance: clean
    assert assess_run("end", ok, 0.29 * np.ones(n), 0.05).label == "end"
    short = quiet.copy()
    short[:400] = 1.0  # 20.0 m: not beyond 20 m
    assert assess_run("end", ok, short, 0.05).label == "end"
    # both criteria fire; NaN errors count as nothing
    both = assess_run("end", np.array(["saturated"] * n, dtype=object), np.full(n, 1.0), 0.05)
    assert both.degraded_by == "saturation+error" and len(both.reasons) == 2
    assert assess_run("end", ok, np.full(n, np.nan), 0.05).label == "end"
    # a run that did not reach the end keeps its termination, with its evidence
    lost = assess_run("lost_path", np.array(["saturated"] * n, dtype=object), np.full(n, 3.0), 0.05)
    assert lost.label == "lost_path" and lost.reasons == () and lost.saturated_share == 1.0
    assert assess_run("timeout", ok, quiet, 0.05).label == "timeout"
    # the criteria are parameters
    strict = VerdictParams(error_threshold=0.1, error_distance=1.0)
    assert assess_run("end", ok, 0.2 * np.ones(n), 0.05, strict).label == "degraded"


def test_verdict_parameters_are_validated_in_a_scenario(path1_rear):
    assert path1_rear.verdict == VerdictParams()
    sc = path1_rear.with_changes(verdict={"error_threshold": 0.1})
    assert sc.verdict.error_threshold == 0.1 and sc.verdict.error_distance == 20.0
    with pytest.raises(ScenarioError, match="verdict.error_threshold"):
        path1_rear.with_changes(verdict={"error_threshold": -1.0})
    with pytest.raises(ScenarioError, match="verdict.saturation_share"):
        path1_rear.with_changes(verdict={"saturation_share": 2.0})
    with pytest.raises(ScenarioError, match="verdict.typo"):
        path1_rear.with_changes(verdict={"typo": 1.0})


def test_a_law_of_bad_gains_oscillates_to_the_end_and_is_degraded(path1_rear):
    # the paper's rear backstepping gains make the reconstructed law unstable (README): it
    # reaches the end oscillating at the steering limit
    run = simulate(path1_rear, path1_rear.params_for("backstepping"))
    assert run.termination == "end"
    verdict = run.assess()
    assert run.verdict == verdict.label == "degraded"
    assert verdict.degraded_by == "saturation+error"
    assert verdict.saturated_distance > 10 and verdict.over_threshold_distance > 30
    # the paper's law on the same path: a clean end
    good = simulate(path1_rear)
    assert good.termination == good.verdict == "end"
    # a scenario's own criteria: a looser threshold lets the oscillation pass on the error
    loose = path1_rear.with_changes(verdict={"error_threshold": 5.0, "saturation_distance": 100.0})
    assert simulate(loose, loose.params_for("backstepping")).verdict == "end"


def test_a_long_pass_oscillating_to_the_end_is_degraded():
    # the predecessor's backstepping with the sideslip observer, paper's rear gains, on the 459 m
    # pass: saturates for 138 m and is 0.3 m off for 337 m, and still reaches the end
    sc = load_scenario("long_pass_rear")
    run = simulate(sc, sc.params_for("backstepping_slip"))
    assert run.termination == "end" and run.verdict == "degraded"
    v = run.assess()
    assert v.saturated_distance > 100 and v.over_threshold_distance > 300 and v.saturated_share > 0.2


def test_compare_monte_carlo_and_sweep_carry_the_verdict(path1_rear, tmp_path):
    laws = ["optimal_predictive", "backstepping"]
    comparison = compare(path1_rear, laws, optimum=False)
    verdicts = {r["method"]: r["verdict"] for r in comparison.rows() if r["segment"] == "all"}
    assert verdicts == {"optimal_predictive": "end", "backstepping": "degraded"}
    assert all(r["termination"] == "end" for r in comparison.rows())
    md = comparison.markdown()
    assert "| termination (verdict) |" in md and "| backstepping | all | end, **degraded** |" in md
    assert "| optimal_predictive | all | end |" in md

    mc = monte_carlo(path1_rear, laws, runs=1)
    assert [(r["law"], r["termination"], r["verdict"]) for r in mc.runs] == [
        ("optimal_predictive", "end", "end"), ("backstepping", "end", "degraded")]
    assert mc.summary()["backstepping"]["degraded"] == 1 and mc.summary()["optimal_predictive"]["degraded"] == 0

    result = run_sweep(Sweep(path1_rear, grid_of({"controller.law": laws})))
    assert {r["law"]: r["verdict"] for r in result.where(segment="all")} == verdicts
    assert result.columns.index("verdict") == result.columns.index("termination") + 1


def test_the_commands_show_the_verdict(tmp_path):
    res = CliRunner().invoke(app, ["monte-carlo", "path1_rear", "--controllers", "optimal_predictive,backstepping",
                                   "--runs", "1", "--workers", "1", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "degraded" in res.output
    csv = (tmp_path / "path1_rear_monte_carlo.csv").read_text().splitlines()
    assert csv[0].split(",")[:4] == ["law", "seed", "termination", "verdict"] and csv[2].split(",")[3] == "degraded"
    res = CliRunner().invoke(app, ["sweep", "path1_rear", "-p", "controller.law=optimal_predictive,backstepping",
                                   "--no-cache", "--workers", "1", "--out", str(tmp_path / "s.csv")])
    assert res.exit_code == 0, res.output
    assert "degraded" in res.output
    res = CliRunner().invoke(app, ["compare", "path1_rear", "--controllers", "backstepping", "--no-optimum",
                                   "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "degraded" in res.output and "degraded" in (tmp_path / "path1_rear_compare.md").read_text()
