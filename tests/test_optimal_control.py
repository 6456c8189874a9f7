"""The NMPC and the offline optimum against the simulator's own model, and the lower bound."""

import numpy as np
import pytest

from offset_tracking.studies.compare import OPTIMUM, compare
from offset_tracking.controllers import LAWS, NMPC, CommandReplay, NMPCParams
from offset_tracking.studies.optimum import solve_offline_optimum
from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate
from offset_tracking.studies.tuning import evaluate, tune

BASE = load_scenario("path1_rear")
SHORT = BASE.with_changes(path={"segments": [{"type": "straight", "length": 5.0, "name": "L1"},
                                             {"type": "arc", "radius": 15.0, "length": 10.0, "direction": "left",
                                              "name": "C1"},
                                             {"type": "straight", "length": 6.0, "name": "L2"}]})


def test_nmpc_prediction_matches_the_simulator():
    # An NMPC whose intervals are the simulator's control steps (same substeps): its plan, replayed
    # open loop in the simulator, must give the errors it predicted.
    sc = SHORT.with_changes(initial={"lateral_offset": 0.1, "heading_error": 0.05}, simulation={"max_time": 0.01})
    params = NMPCParams(horizon_time=2.0, step=0.05, substeps=5, max_iterations=200)
    nmpc = NMPC(params, sc.vehicle, sc.implement, sc.actuator)
    simulate(sc, nmpc)  # one control step: the plan from the initial state
    plan = nmpc._plan
    assert plan is not None and plan["success"]
    replay_sc = sc.with_changes(simulation={"max_time": 2.0 + 1e-6})
    run = simulate(replay_sc, CommandReplay(plan["commands"], 0.05, sc.vehicle, sc.implement))
    n = params.intervals
    simulated = run.log["implement_error"][1:n + 1]
    assert len(simulated) == n
    np.testing.assert_allclose(simulated, plan["errors"], atol=1e-6)
    np.testing.assert_allclose(run.log["steering_actual"][1:n + 1], plan["states"][:, 3], atol=1e-9)
    # its constraints hold in the simulator: steering within ±0.6 rad, rate within 0.5 rad/s
    assert np.max(np.abs(plan["commands"])) <= 0.6 + 1e-9
    assert np.max(np.abs(np.diff(run.log["steering_actual"]))) <= 0.5 * 0.05 + 1e-9
    assert abs(plan["errors"][0] - 0.1) < 0.02  # starts where the robot is


def test_nmpc_runs_in_real_time_and_tracks():
    run = simulate(SHORT, SHORT.build_controller(NMPCParams()))
    assert run.termination == "end" and run.statuses.get("ok", 0) == len(run.log["t"])
    assert run.metrics["all"]["max_abs"] < 0.05
    # the solve, after the first call (which builds the problem), fits the 50 ms control period
    assert np.median(run.controller_seconds[1:]) < 0.05


def test_offline_optimum_replays_exactly_and_is_a_lower_bound():
    comparison = compare(SHORT, list(LAWS))
    best = comparison.results[OPTIMUM]
    assert best.termination == "end"
    peak = best.metrics["all"]["max_abs"]
    # 5 m of straight before the curve is too short for a rear implement to anticipate fully
    assert peak < comparison.results["optimal_predictive"].metrics["all"]["max_abs"] / 3
    for law, run in comparison.results.items():
        assert run.metrics["all"]["max_abs"] >= peak - 1e-9, law
    rows = {r["method"]: r for r in comparison.rows() if r["segment"] == "all"}
    assert rows[OPTIMUM]["peak_ratio_to_optimum"] == pytest.approx(1.0)
    assert rows["optimal_predictive"]["peak_ratio_to_optimum"] > 1.0


def test_offline_optimum_prediction_equals_its_replay():
    opt = solve_offline_optimum(SHORT, "squared")
    assert opt.success
    run = simulate(SHORT, CommandReplay(opt.commands, 0.05, SHORT.vehicle, SHORT.implement))
    n = len(run.log["t"]) - 1
    np.testing.assert_allclose(run.log["implement_error"][1:], opt.predicted_errors[:n], atol=1e-6)
    peak = solve_offline_optimum(SHORT, "peak")
    assert np.max(np.abs(peak.predicted_errors)) <= np.max(np.abs(opt.predicted_errors)) + 1e-9


def test_tuning_never_returns_worse_and_stays_in_range():
    sc = SHORT.with_changes(alternatives=[{"law": "backstepping", "lateral_gain": 0.2, "heading_gain": 0.6}])
    result = tune(sc, "backstepping", "max_abs", budget=30, seed=1)
    assert result.best_value <= result.start_value
    assert result.best_value < 0.5 * result.start_value  # the paper's rear gains are unstable here
    lo, hi = LAWS["backstepping"][0].tuning_ranges["heading_gain"]
    assert lo <= result.best.heading_gain <= hi
    assert evaluate(sc, result.best, "max_abs") == pytest.approx(result.best_value)
    assert "[controller]" in result.toml() and 'law = "backstepping"' in result.toml()
    with pytest.raises(ValueError, match="unknown segment"):
        tune(sc, "backstepping", segment="Z9", budget=10)
