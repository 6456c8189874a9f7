"""The NMPC and the offline optimum against the simulator's own model, and the lower bound."""

import numpy as np
import pytest

from offset_tracking.studies.compare import OPTIMUM, compare
from offset_tracking.controllers import LAWS, NMPC, CommandReplay, NMPCParams, Status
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
    # (a generous time budget: on a loaded machine a solve may be late, which is tested below)
    run = simulate(SHORT, SHORT.build_controller(NMPCParams(time_budget=10.0)))
    assert run.termination == "end" and run.statuses.get("ok", 0) == len(run.log["t"])
    assert run.metrics["all"]["max_abs"] < 0.05
    # the solve, after the first call (which builds the problem), fits the 50 ms control period
    assert np.median(run.controller_seconds[1:]) < 0.05


_PATHS = {}


def _one_step(nmpc, sc, time=0.0):
    """One NMPC step from the scenario's initial state (the same path object each time: the NMPC
    rebuilds its problem for a new path)."""
    from offset_tracking.controllers import Observer

    path = _PATHS.setdefault(sc.path.model_dump_json(), sc.build_path())
    pose = sc.start_pose(path)
    observer = Observer(path, sc.implement, rear_s=-sc.implement.longitudinal, implement_s=0.0)
    return nmpc.compute(observer.observe(pose, 0.0, 1.0, time))


def test_a_late_nmpc_solve_applies_the_shifted_previous_plan_and_says_so():
    params = NMPCParams(time_budget=10.0)
    nmpc = NMPC(params, SHORT.vehicle, SHORT.implement, SHORT.actuator)
    first = _one_step(nmpc, SHORT)
    assert first.status is Status.OK
    plan = nmpc._plan
    nmpc.params = params.model_copy(update={"time_budget": 1e-9})  # every solve is now late
    late = _one_step(nmpc, SHORT, time=0.4)  # two intervals of 0.2 s later
    assert late.status is Status.SOLVER_LATE and "budget" in late.detail
    assert late.steering_angle == pytest.approx(plan["commands"][2])
    nmpc.reset()
    assert _one_step(nmpc, SHORT).status is Status.SOLVER_LATE  # no plan yet: holds the last command


def test_the_compiled_nmpc_solves_the_same_problem():
    cmds = []
    for compiled in (True, False):
        nmpc = NMPC(NMPCParams(compile=compiled, time_budget=10.0), SHORT.vehicle, SHORT.implement,
                    SHORT.actuator)
        cmd = _one_step(nmpc, SHORT.with_changes(initial={"lateral_offset": 0.05}))
        assert cmd.status is Status.OK and nmpc.compiled == compiled
        cmds.append(cmd.steering_angle)
    assert cmds[0] == pytest.approx(cmds[1], abs=1e-8)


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
    assert rows[OPTIMUM]["peak_ratio_to_reference"] == pytest.approx(1.0)
    assert rows["optimal_predictive"]["peak_ratio_to_reference"] > 1.0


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


def test_without_a_working_c_compiler_the_nmpc_warns_and_runs_interpreted(monkeypatch):
    import offset_tracking.controllers.optimal_control as oc

    broken = {"jit": True, "compiler": "shell", "jit_options": {"compiler": "/nonexistent/cc", "verbose": False}}
    monkeypatch.setattr(oc, "COMPILE_OPTIONS", broken)
    nmpc = NMPC(NMPCParams(time_budget=10.0), SHORT.vehicle, SHORT.implement, SHORT.actuator)
    with pytest.warns(RuntimeWarning, match="compiling the problem failed"):
        cmd = _one_step(nmpc, SHORT)
    assert cmd.status is Status.OK and not nmpc.compiled


def test_a_compiled_build_leaves_nothing_in_the_working_directory(tmp_path, monkeypatch):
    """CasADi writes a solver's generated C to the working directory and removes it only when the
    problem is unloaded: the build runs in the build folder, and what it wrote is removed once
    loaded (they piled up there: 58 MB after a few demos)."""
    import os

    from offset_tracking.controllers import optimal_control

    build = tmp_path / "build"
    build.mkdir()
    monkeypatch.setattr(optimal_control, "_build_folder", lambda: str(build))  # not another process's builds
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    nmpc = NMPC(NMPCParams(rate_weight=0.0123), SHORT.vehicle, SHORT.implement, SHORT.actuator)  # not cached yet
    cmd = _one_step(nmpc, SHORT)
    assert nmpc.compiled and cmd.status in (Status.OK, Status.SATURATED)
    assert os.listdir(work) == [] and os.getcwd() == str(work)
    assert os.listdir(build) == []  # the C, object and library gone once loaded
    assert _one_step(nmpc, SHORT).status in (Status.OK, Status.SATURATED)  # and the loaded problem still solves


def test_a_build_does_not_touch_what_another_process_writes_in_the_build_folder(tmp_path, monkeypatch):
    """Builds in other processes at the same time (a sweep's workers, the test processes) share
    the user's build folder: each build runs in its own subfolder, removed after, and leaves what
    another one wrote meanwhile alone (a build used to remove every new .c/.o/.so in the folder)."""
    import os

    from offset_tracking.controllers import optimal_control

    monkeypatch.setattr(optimal_control, "_build_folder", lambda: str(tmp_path))
    with optimal_control.building():
        mine = os.getcwd()
        assert os.path.dirname(mine) == str(tmp_path)
        assert optimal_control.in_build_folder({})["jit_options"]["directory"] == mine
        (tmp_path / "jit_other_process.c").write_text("/* another build under way */")
        open("jit_mine.c", "w").close()
    assert os.listdir(tmp_path) == ["jit_other_process.c"]
    assert optimal_control.in_build_folder({})["jit_options"]["directory"] == str(tmp_path)


def test_another_thread_outside_a_build_gets_the_shared_build_folder(tmp_path, monkeypatch):
    """The build under way is this thread's: another thread asking for the build folder meanwhile
    gets the shared one, not the private subfolder that the build removes when it ends."""
    import threading

    from offset_tracking.controllers import optimal_control

    monkeypatch.setattr(optimal_control, "_build_folder", lambda: str(tmp_path))
    seen = []
    with optimal_control.building():
        thread = threading.Thread(target=lambda: seen.append(optimal_control.in_build_folder({})))
        thread.start()
        thread.join(10)
    assert seen[0]["jit_options"]["directory"] == str(tmp_path)


def test_an_nmpc_problem_is_built_once_per_path_and_robot_in_a_process():
    a, b = SHORT.build_path(), SHORT.build_path()
    assert a is not b and a.fingerprint() == b.fingerprint()
    assert BASE.build_path().fingerprint() != a.fingerprint()
    first = NMPC(NMPCParams(time_budget=10.0), SHORT.vehicle, SHORT.implement, SHORT.actuator)
    _PATHS[SHORT.path.model_dump_json()] = a
    assert _one_step(first, SHORT).status is Status.OK
    second = NMPC(NMPCParams(time_budget=10.0), SHORT.vehicle, SHORT.implement, SHORT.actuator)
    _PATHS[SHORT.path.model_dump_json()] = b  # another path object, the same geometry
    assert _one_step(second, SHORT).status is Status.OK
    assert second._problem is first._problem and second.compiled == first.compiled


def test_an_nmpc_prepared_in_advance_does_not_build_at_its_first_step():
    path = _PATHS.setdefault(SHORT.path.model_dump_json(), SHORT.build_path())
    nmpc = NMPC(NMPCParams(time_budget=10.0), SHORT.vehicle, SHORT.implement, SHORT.actuator)
    nmpc.prepare(path, 1.0)
    problem = nmpc._problem
    assert problem is not None
    assert _one_step(nmpc, SHORT).status is Status.OK and nmpc._problem is problem
