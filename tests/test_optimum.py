"""The offline optimum: failures reported as failures, foot points that stay on their branch, the
replay equal to the prediction, windows that stitch into one verified plan."""

import math

import numpy as np
import pytest

import offset_tracking.studies.optimum as optimum
from offset_tracking.studies.compare import OPTIMUM, compare
from offset_tracking.studies.optimum import solve_offline_optimum
from offset_tracking.scenario import load_scenario

BASE = load_scenario("path1_rear")
SHORT = BASE.with_changes(path={"segments": [{"type": "straight", "length": 5.0, "name": "L1"},
                                             {"type": "arc", "radius": 15.0, "length": 10.0, "direction": "left",
                                              "name": "C1"},
                                             {"type": "straight", "length": 6.0, "name": "L2"}]})
# The 5 m-radius U-turn on which the former single NLP let its foot points jump to the other branch
# of the path (predicted 4.96 m, lost when replayed) and still said Solve_Succeeded.
SEMICIRCLE = BASE.with_changes(path={"segments": [
    {"type": "straight", "length": 15.0, "name": "L1"},
    {"type": "arc", "radius": 5.0, "length": 5.0 * math.pi, "direction": "left", "name": "C1"},
    {"type": "straight", "length": 15.0, "name": "L2"}]})


def test_a_failing_solve_is_reported_as_failed_and_gets_no_bound():
    opt = solve_offline_optimum(SHORT, max_iterations=1)
    assert not opt.success and not opt.verified
    assert math.isnan(opt.bound)
    assert "IPOPT" in opt.message and "Maximum_Iterations_Exceeded" in opt.message


def test_a_failing_solve_gets_no_ratio_in_a_comparison(monkeypatch):
    import offset_tracking.studies.compare as compare_module

    failing = solve_offline_optimum
    monkeypatch.setattr(compare_module, "solve_offline_optimum",
                        lambda sc, objective: failing(sc, objective, max_iterations=1))
    comparison = compare(SHORT, ["optimal_predictive"])
    assert comparison.optimum is not None and not comparison.optimum.verified
    assert all(np.isnan(r["peak_ratio_to_reference"]) and np.isnan(r["excess_mm"]) for r in comparison.rows())
    assert "FAILED" in comparison.markdown() and comparison.reference is None
    assert OPTIMUM in comparison.results  # its replay is still shown, as a run, not as the bound


@pytest.mark.parametrize("side", [-2.0, 2.0])
def test_foot_points_move_forward_on_their_own_branch_and_the_replay_equals_the_prediction(side):
    sc = SEMICIRCLE.with_changes(implement={"longitudinal": side})
    opt = solve_offline_optimum(sc)
    assert opt.verified, opt.message
    steps = np.diff(np.concatenate([[0.0], opt.predicted_foot]))
    assert np.all(steps >= -1e-9)  # monotone
    assert np.max(steps) < 0.2  # continuous: at most a few times the 5 cm travelled per step
    run = opt.replay
    n = len(run.log["t"]) - 1
    # the plan's foot points are the simulator's own (same branch), and its errors too
    np.testing.assert_allclose(opt.predicted_foot[:n], run.log["implement_s"][1:], atol=1e-3)
    assert opt.replay_difference <= 1e-4
    np.testing.assert_allclose(opt.predicted_errors[:n], run.log["implement_error"][1:], atol=1e-4)
    assert run.termination == "end"
    assert opt.bound == pytest.approx(run.metrics["all"]["max_abs"])
    assert opt.bound <= opt.warm_peak  # no worse than the causal law it started from


def test_windows_stitch_into_one_verified_plan():
    front = SHORT.with_changes(implement={"longitudinal": 2.0})
    single = solve_offline_optimum(front)
    windowed = solve_offline_optimum(front, window=160, commit=80, compile=False)
    assert single.windows == 1 and windowed.windows == 5
    assert single.verified and windowed.verified, windowed.message
    # continuity at the seams: the replay of the stitched plan equals its prediction everywhere
    assert windowed.replay_difference <= 1e-4
    # both at the level of the path's spline approximation (~1e-6 m): the windows lose nothing above it
    assert single.bound < 1e-5 and windowed.bound <= single.bound + 1e-6


def test_windows_need_a_long_look_ahead_for_a_rear_implement_and_say_so():
    # A rear implement's internal dynamics are unstable (time constant |I_s|/v = 2 s): with 4 s of
    # look-ahead the windows hand over states that ruin the next window; the plan is verified as
    # replayed but worse than its warm start, and so refused as a reference.
    short = solve_offline_optimum(SHORT, window=160, commit=80, compile=False)
    assert not short.verified and math.isnan(short.bound)
    assert "worse than its warm start" in short.message
    long = solve_offline_optimum(SHORT, window=400, commit=40, compile=False)  # 20 s of look-ahead
    assert long.verified and long.windows == 2
    assert long.bound < 0.025  # the single NLP's: 0.0240 m


FIELD = load_scenario("path1_rear_field")


def test_the_plan_model_is_the_field_plant_dead_band_bias_sideslip_and_patches_included():
    from offset_tracking.plant.actuator import SteeringActuator
    from offset_tracking.controllers.optimal_control import PlantModel, plant_interval_function
    from offset_tracking.plant.robot import random_streams
    from offset_tracking.plant.slip import GroundPatches
    from offset_tracking.plant.vehicle import Pose, bicycle_step

    exact = optimum.exact_measurements(FIELD)
    model = PlantModel.from_scenario(exact)
    assert (model.dead_time_steps, model.dead_band, model.bias) == (5, 0.005, 0.005) and model.slip_active
    assert model.patch_sigma > 0
    F = plant_interval_function(model)
    factors = model.patch_factors(300)
    assert np.ptp(factors) > 0.1  # the patches vary the slip (σ 0.1)
    move, rate = model.gap_limits()
    q = model.dead_time_steps
    rng = np.random.default_rng(1)
    x = np.array([0.0, 0.0, 0.3, 0.0])
    targets = []
    for k in range(300):
        if k < q:  # the dead time's FIFO starts full of the initial angle: held
            target, hold = 0.0, True
        else:  # a target that respects the interval's mode: in the dead band (hold) or out of it (move)
            hold = k % 3 == 0
            sign = -np.sign(x[3]) if abs(x[3]) > 0.3 else rng.choice([-1.0, 1.0])
            gap = rng.uniform(-0.8, 0.8) * model.dead_band if hold else sign * rng.uniform(move, rate)
            target = float(x[3] + gap)
        targets.append(target)
        x = np.asarray(F(x, target, float(hold), factors[k])).ravel()
    # the simulator's actuator and sideslip, fed the commands q periods before they act
    act = SteeringActuator(exact.actuator, 0.0, 0.01)
    slip = exact.slip
    patches = GroundPatches(slip, random_streams(exact.simulation.seed)[2])  # the plant's stream of the seed
    pose = Pose(0.0, 0.0, 0.3)
    for u in targets[q:] + [targets[-1]] * q:
        for _ in range(5):
            act.step(u)
            delta = act.mean_wheel_angle  # the plant integrates the step's mean angle
            beta_r, beta_f = slip.sideslip(1.0, delta, pose.heading, 1.5, patches.advance(0.01))
            pose = bicycle_step(pose, 1.0, delta, 1.5, 0.01, beta_r, beta_f)
    np.testing.assert_allclose([pose.x, pose.y, pose.heading], x[:3], atol=1e-9)
    assert act.angle == pytest.approx(x[3], abs=1e-12)


def test_the_field_plant_is_deterministic_given_the_commands():
    # Only the measurements and the ground patches are random: a law's commands on a noisy seed,
    # replayed with exact measurements on the same seed (its patches), give the same true
    # trajectory. So the field reference of a seed bounds that seed.
    from offset_tracking.controllers import CommandReplay
    from offset_tracking.simulation import simulate

    noisy = FIELD.with_changes(simulation={"seed": 7, "max_time": 12.0})
    run = simulate(noisy)
    exact = optimum.exact_measurements(noisy)
    replay = simulate(exact, CommandReplay(run.log["steering_command"], 0.05, exact.vehicle,
                                           exact.implement))
    n = len(run.log["t"])
    np.testing.assert_allclose(replay.log["implement_error"][:n], run.log["implement_error"], atol=1e-12)


def test_the_field_reference_is_verified_and_no_worse_than_a_law_on_any_seed():
    from offset_tracking.simulation import simulate

    # path 1's first two segments and a short straight, on the field plant (the whole of
    # path1_rear_field is in benchmarks/optimum_bench.py --field)
    field = FIELD.with_changes(path={"segments": [{"type": "straight", "length": 6.0, "name": "L1"},
                                                  {"type": "arc", "radius": 20.0, "length": 12.0,
                                                   "direction": "left", "name": "C1"},
                                                  {"type": "straight", "length": 4.0, "name": "L2"}]})
    for seed in (0, 1):  # the reference of each seed: its ground patches
        sc = field.with_changes(simulation={"seed": seed})
        ref = solve_offline_optimum(sc)
        assert ref.verified, ref.message
        assert ref.replay_difference <= 1e-4  # the dead band's modes and the patches hold in the plant
        for law in ("optimal_predictive_slip", "optimal_preview"):
            run = simulate(sc, sc.build_controller(sc.params_for(law)))
            assert run.metrics["all"]["max_abs"] >= ref.bound, (law, seed)


def test_without_a_working_c_compiler_the_plan_warns_and_is_solved_interpreted(monkeypatch):
    broken = {"jit": True, "compiler": "shell", "jit_options": {"compiler": "/nonexistent/cc", "verbose": False}}
    monkeypatch.setattr(optimum, "COMPILE_OPTIONS", broken)
    front = SHORT.with_changes(implement={"longitudinal": 2.0})
    with pytest.warns(RuntimeWarning, match="compiling the problem failed"):
        opt = solve_offline_optimum(front, window=160, commit=80, compile=True)
    assert opt.verified, opt.message
