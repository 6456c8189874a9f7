"""Implements that move: the laws for a towed implement and a side-shift, their scenarios and runs."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from offset_tracking.controllers import LAWS, Observation, Status, default_params, make_controller
from offset_tracking.controllers.towed import steady_state_shift, towed_preview_gains
from offset_tracking.geometry import Path, arc, straight
from offset_tracking.io.tables import IMPLEMENT_LOG_COLUMNS, read_log_columns
from offset_tracking.plant.towed import TowedParams
from offset_tracking.plant.vehicle import Implement, VehicleGeometry
from offset_tracking.scenario import Scenario, ScenarioError, load_scenario
from offset_tracking.simulation import simulate

GEOM = VehicleGeometry(1.5, 0.6)
PATH = Path.from_primitives([straight(10), arc(15, 20, "left"), straight(10)])
MOVING_LAWS = ("towed_path_shift", "towed_preview", "sideshift_coordinated", "sideshift_only")
TOWED = Implement(towed={"hitch_longitudinal": -0.5, "drawbar": 3.0})
SHIFTED = Implement(-2.0, -0.5, side_shift={"stroke": 0.15})
BOTH = Implement(towed={"hitch_longitudinal": -0.5, "drawbar": 3.0, "working_lateral": 0.3},
                 side_shift={"stroke": 0.2})
nasty = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-1e6, 1e6), st.floats(-3, 3),
                  st.just(0.0))


@settings(max_examples=150, deadline=None)
@given(law=st.sampled_from(MOVING_LAWS), implement=st.sampled_from([TOWED, SHIFTED, BOTH, Implement(-2.0, -0.5)]),
       y=nasty, th=nasty, c=nasty, e=nasty, dm=nasty, psi=nasty, sigma=nasty, v=st.floats(0.0, 5.0),
       ch=st.floats(-0.5, 0.5), lost=st.booleans())
def test_no_input_makes_a_moving_implement_law_return_nan_or_leave_its_limits(law, implement, y, th, c, e, dm, psi,
                                                                             sigma, v, ch, lost):
    ctrl = make_controller(default_params(law, implement), GEOM, implement)
    obs = Observation(y, th, c, e, dm, speed=v, s=5.0, curvature_ahead=lambda d: ch, lost=lost, path=PATH,
                      position_x=5.0, position_y=0.0, heading=0.0, implement_s=2.0, hitch_angle=psi,
                      shift_position=sigma)
    for _ in range(3):
        cmd = ctrl.compute(obs)
        assert math.isfinite(cmd.steering_angle) and abs(cmd.steering_angle) <= GEOM.steering_limit
        if implement.side_shift is not None and law.startswith("sideshift"):
            assert cmd.shift is not None and math.isfinite(cmd.shift)
            assert abs(cmd.shift) <= implement.side_shift.stroke
        else:
            assert cmd.shift is None
        if lost:
            assert cmd.status is Status.LOST_PATH


def test_the_towed_preview_needs_the_hitch_angle_and_holds_without_it():
    ctrl = make_controller(default_params("towed_preview", TOWED), GEOM, TOWED)
    good = Observation(0.1, 0.0, 0.0, 0.1, 0.0, s=2.0, path=PATH, hitch_angle=0.0)
    first = ctrl.compute(good)
    assert first.status is Status.OK and first.steering_angle < 0  # e_I > 0 (left): steer right
    cmd = ctrl.compute(Observation(0.1, 0.0, 0.0, 0.1, 0.0, s=2.0, path=PATH))
    assert cmd.status is Status.INVALID_INPUT and "hitch angle" in cmd.detail
    assert cmd.steering_angle == first.steering_angle


@pytest.mark.parametrize("law", ["sideshift_coordinated", "sideshift_only"])
def test_the_shift_corrects_at_once_and_is_held_with_the_steering(law):
    ctrl = make_controller(LAWS[law][0](filter_time=0.0), GEOM, SHIFTED)
    obs = dict(lateral_error=0.0, heading_error=0.0, curvature=0.0, implement_error=0.05, steering_measured=0.0,
               s=2.0, path=PATH, shift_position=0.02)
    cmd = ctrl.compute(Observation(**obs))
    # the working point is 5 cm left with the shift at 2 cm: centred it would be 3 cm left
    assert cmd.shift == pytest.approx(-0.03)
    held = ctrl.compute(Observation(**{**obs, "lateral_error": math.nan}))
    assert held.status is Status.INVALID_INPUT and held.shift == cmd.shift
    far = ctrl.compute(Observation(**{**obs, "implement_error": 0.5}))
    assert far.shift == pytest.approx(-SHIFTED.side_shift.stroke)  # clipped to the stroke
    end = ctrl.compute(Observation(**{**obs, "past_end": True}))
    assert end.status is Status.END_OF_PATH and end.shift == 0.0


def test_the_towed_laws_fall_back_to_the_mounted_ones_without_a_towed_implement():
    imp = Implement(-2.0, -0.5)
    obs = Observation(0.1, 0.05, 0.02, 0.08, 0.01, s=5.0, path=PATH, curvature_ahead=lambda d: 0.05)
    pairs = (("towed_path_shift", "lateral_servoing"),
             ("towed_preview", "optimal_preview"))
    for towed_law, mounted_law in pairs:
        params = LAWS[towed_law][0](**{k: v for k, v in LAWS[mounted_law][0]().model_dump().items() if k != "law"})
        a = make_controller(params, GEOM, imp).compute(obs)
        b = make_controller(LAWS[mounted_law][0](), GEOM, imp).compute(obs)
        assert a.steering_angle == pytest.approx(b.steering_angle, abs=1e-12)


@given(hx=st.floats(-1.5, 0.0), d=st.floats(1.0, 5.0), wx=st.floats(-1.0, 0.5), wy=st.floats(-0.5, 0.5))
@settings(max_examples=40, deadline=None)
def test_the_linear_model_agrees_with_the_exact_steady_state_to_first_order(hx, d, wx, wy):
    towed = TowedParams(hitch_longitudinal=hx, drawbar=d, working_longitudinal=wx, working_lateral=wy)
    assert steady_state_shift(0.0, 1.5, towed) == (0.0, 0.0, 0.0)
    small = [np.abs(steady_state_shift(c, 1.5, towed)) for c in (1e-4, 2e-4)]
    # the shifts are of second order in c or higher: doubling c multiplies them by 4 or more (a first
    # order disagreement would double them), and they are tiny
    for a in small[0]:
        assert a < 1e-6
    for a, b in zip(*small):
        # (the steady state is solved to ~1e-10: below that the ratio is rounding; a first-order
        # disagreement would be ~c = 1e-4, caught above)
        assert b >= 3.5 * a - 1e-9


def test_the_towed_gains_are_cached_and_stable():
    towed = TOWED.towed
    K, n0, g, const, f_r_sum = towed_preview_gains(1.5, towed, 1.0, 0.3, 0.05, 10.0, 30.0, 1e-4, True)
    assert K.shape == (5,) and np.all(np.isfinite(g)) and n0 < 0  # the lever behind the rear axle
    assert towed_preview_gains(1.5, towed, 1.0, 0.3, 0.05, 10.0, 30.0, 1e-4, True)[0] is K


def test_a_towed_implement_scenario_fills_in_its_working_point_and_refuses_another():
    sc = load_scenario("uturn_towed")
    assert (sc.implement.longitudinal, sc.implement.lateral) == (-3.5, 0.0)
    data = sc.model_dump()
    data["implement"] = {"longitudinal": -2.0, "towed": {"drawbar": 3.0}}
    with pytest.raises(ScenarioError, match=r"working point in line with the tractor is at \(-3.5, 0\) m"):
        Scenario.from_dict(data)
    data["implement"] = {"towed": {"drawbar": 0.0}}
    with pytest.raises(ScenarioError, match="drawbar: must be > 0"):
        Scenario.from_dict(data)


@pytest.mark.parametrize("name", ["uturn_towed", "s_bends_towed"])
def test_the_towed_preview_beats_the_path_shift_five_times_on_the_ideal_plant(name):
    sc = load_scenario(name)
    peaks = {law: np.max(np.abs(simulate(sc, sc.params_for(law)).log["implement_error"]))
             for law in ("towed_preview", "towed_path_shift")}
    assert peaks["towed_path_shift"] > 0.2  # the corner cut is real
    assert peaks["towed_preview"] * 5 <= peaks["towed_path_shift"]


def test_a_towed_run_logs_the_implement_and_its_working_point(tmp_path):
    sc = load_scenario("path1_towed").with_changes(implement={"towed": {**load_scenario("path1_towed").implement.towed
                                                                          .model_dump(), "hitch_angle_noise": 0.003}})
    run = simulate(sc)
    log = run.log
    assert run.termination == "end" and set(IMPLEMENT_LOG_COLUMNS) <= set(log)
    towed = sc.implement.towed
    c2, s2 = np.cos(log["implement_heading"]), np.sin(log["implement_heading"])
    ch, sh = np.cos(log["heading"]), np.sin(log["heading"])
    hitch = (log["x"] + towed.hitch_longitudinal * ch, log["y"] + towed.hitch_longitudinal * sh)
    assert np.allclose(log["implement_x"], hitch[0] - towed.drawbar * c2, atol=1e-12)
    assert np.allclose(log["implement_y"], hitch[1] - towed.drawbar * s2, atol=1e-12)
    psi = log["hitch_angle"]
    assert psi.max() > 0.1 and psi.min() < -0.1  # C1 left, C2 right
    assert np.std(log["hitch_angle_measured"] - psi) == pytest.approx(0.003, rel=0.15)
    # the measured error is not the true one (the sensor's noise goes through the lever)
    assert not np.allclose(log["implement_error"], log["implement_error_measured"])
    run.write_csv(tmp_path / "run.csv")
    back = read_log_columns(tmp_path / "run.csv")
    assert np.allclose(back["hitch_angle"], psi)


def test_a_side_shift_run_corrects_the_steering_law_and_stays_in_its_stroke():
    """The same steering law with and without the shift: the curvature preview's feed-forward,
    whose S-bend peak (17 mm on the ideal plant) leaves the shift something to correct (with the
    stable inversion's nominal the steering alone is within 6 mm there)."""
    sc = load_scenario("s_bends_sideshift")
    runs = {law: simulate(sc, sc.params_for(law).model_copy(update={"feedforward": "preview"}))
            for law in ("sideshift_coordinated", "optimal_preview")}
    coordinated, steering = runs["sideshift_coordinated"], runs["optimal_preview"]
    peak = {law: np.max(np.abs(r.log["implement_error"])) for law, r in runs.items()}
    assert peak["sideshift_coordinated"] < 0.5 * peak["optimal_preview"]
    shift = coordinated.log["shift_position"]
    assert np.max(np.abs(shift)) <= 0.15 + 1e-12 and np.max(np.abs(shift)) > 0.005  # it did work
    assert np.all(steering.log["shift_position"] == 0.0)  # a steering-only law: the shift stays centred
    # the centring: the shift ends back near the centre of its stroke
    assert abs(shift[-1]) < 0.01


def test_a_towed_implement_on_a_side_shift_is_a_library_scenario_and_the_shift_corrects_the_towed_law():
    """``<path>_towed_sideshift``: path1_towed's train carrying path1_sideshift's frame. On the
    S-bends (ideal plant) the coordinated law keeps the working point below 0.7 of the towed
    preview law's peak (which steers only: the shift stays centred), within the stroke and back
    near its centre at the end."""
    sc = load_scenario("s_bends_towed_sideshift")
    assert sc.implement.towed == load_scenario("s_bends_towed").implement.towed
    assert sc.implement.side_shift == load_scenario("s_bends_sideshift").implement.side_shift
    runs = {law: simulate(sc, sc.params_for(law)) for law in ("sideshift_coordinated", "towed_preview")}
    peak = {law: np.max(np.abs(r.log["implement_error"])) for law, r in runs.items()}
    assert all(r.termination == "end" for r in runs.values())
    assert peak["sideshift_coordinated"] < 0.7 * peak["towed_preview"]  # measured 0.0069 against 0.0131 m
    shift = runs["sideshift_coordinated"].log["shift_position"]
    assert 0.005 < np.max(np.abs(shift)) <= 0.15 + 1e-12 and abs(shift[-1]) < 0.01
    assert np.all(runs["towed_preview"].log["shift_position"] == 0.0)


def test_the_offline_reference_plans_a_towed_implement_and_the_simulator_replays_it():
    from offset_tracking.studies.optimum import solve_offline_optimum

    sc = load_scenario("uturn_towed").with_changes(path={"segments": [
        {"type": "straight", "length": 6.0}, {"type": "arc", "radius": 8.0, "length": 8.0, "direction": "left"},
        {"type": "straight", "length": 6.0}]})
    ref = solve_offline_optimum(sc)
    assert ref.verified, ref.message  # the towed model (5 states) is the simulator's: replay = prediction
    assert ref.replay_difference < 1e-5  # (the path's splines: ~1e-6 m next to a curvature jump)
    preview = np.max(np.abs(simulate(sc).log["implement_error"]))
    path_shift = np.max(np.abs(simulate(sc, sc.params_for("towed_path_shift")).log["implement_error"]))
    assert ref.peak <= preview < path_shift


def test_the_nmpc_steers_a_towed_implement_with_its_model():
    sc = load_scenario("uturn_towed").with_changes(path={"segments": [
        {"type": "straight", "length": 6.0}, {"type": "arc", "radius": 8.0, "length": 8.0, "direction": "left"},
        {"type": "straight", "length": 6.0}]})
    nmpc = simulate(sc, sc.params_for("nmpc"))
    path_shift = simulate(sc, sc.params_for("towed_path_shift"))
    assert nmpc.termination == "end"
    peak = {name: np.max(np.abs(run.log["implement_error"])) for name, run in (("nmpc", nmpc), ("shift", path_shift))}
    assert peak["nmpc"] * 5 <= peak["shift"]
    ctrl = sc.build_controller(sc.params_for("nmpc"))
    cmd = ctrl.compute(Observation(0.0, 0.0, 0.0, 0.0, 0.0, s=1.0, path=sc.build_path(), position_x=1.0,
                                   position_y=0.0, heading=0.0, implement_s=-2.5))
    assert cmd.status is Status.INVALID_INPUT and "hitch angle" in cmd.detail


def test_the_towed_nmpc_solves_from_a_guess_that_is_already_the_optimum():
    # On a straight, from an exact start, the path guess is the optimum itself (every residual an
    # exact 0): fatrop's tiny-step rule then stalled until max_iter (the towed U-turn's first straight:
    # 39 solver_failed); now it converges at once.
    from offset_tracking.controllers.optimal_control import PathSplines, TrackingOCP
    from offset_tracking.plant.actuator import ActuatorParams

    path = Path.from_primitives([straight(20.0)])
    problem = TrackingOCP(PathSplines(path, -10.0, 30.0), GEOM, TOWED, ActuatorParams(time_constant=0.3, rate_limit=0.5), 1.0, 0.2, 4, 10,
                          solver="fatrop", solver_options={"fatrop.max_iter": 30})
    n = 10
    x = 3.5 + 0.2 * np.arange(1, n + 1)
    states = np.column_stack([x, np.zeros((n, 4))])  # (x, y, θ, δ, θ_2): on the line, in line
    out = problem.solve(np.array([3.5, 0.0, 0.0, 0.0, 0.0]), 0.0,
                        problem.initial_guess(states, np.zeros(n), x - 3.5), s0=0.0)
    assert out["success"] and out["iterations"] <= 5, (out["status"], out["iterations"])
    assert np.max(np.abs(out["errors"])) < 1e-12 and np.max(np.abs(out["commands"])) < 1e-12


def test_the_towed_nmpc_has_no_failed_solve_on_the_towed_u_turn():
    sc = load_scenario("uturn_towed")
    run = simulate(sc, sc.params_for("nmpc"))
    assert run.termination == "end"
    # before: 39 solver_failed on the first straight; a 'solver_late' (over the 40 ms CPU budget) is
    # the machine's load, not the solver's: timing is measured by benchmarks/nmpc_bench.py
    assert set(run.statuses) <= {"ok", "solver_late"} and run.statuses.get("solver_late", 0) <= 5, run.statuses
    assert np.max(np.abs(run.log["implement_error"])) < 0.0115  # 0.0109 m (docs/implements.md)


def test_the_tracking_core_feeds_a_towed_side_shifted_implement_and_sends_the_shift():
    from offset_tracking.field.tracking_core import TrackingCore

    implement = Implement(towed={"hitch_longitudinal": -0.5, "drawbar": 3.0}, side_shift={"stroke": 0.15})
    path = Path.from_primitives([straight(30.0)])
    core = TrackingCore(path, make_controller(LAWS["sideshift_coordinated"][0](filter_time=0.0), GEOM, implement))
    core.on_pose(0.0, 10.0, 0.0, 0.0)
    core.on_steering(0.0, 0.0)
    first = core.step(0.0)
    assert first.stopped and "hitch_angle: no message received yet" in first.reason and "shift" in first.reason
    assert first.shift == 0.0  # held at the centre
    core.on_hitch_angle(0.0, 0.0)
    core.on_shift(0.0, 0.0)
    core.on_pose(0.05, 10.05, 0.04, 0.0)  # 4 cm to the left; the implement in line behind
    cmd = core.step(0.05)
    assert not cmd.stopped and cmd.implement_error == pytest.approx(0.04, abs=1e-9)
    assert cmd.shift == pytest.approx(-0.04, abs=1e-9)  # the shift cancels it at once
    # a hitch angle moves the working point: ψ = 0.1 rad, the implement pointing to the right of the
    # tractor, so its axle 3 m behind the hitch swings to the left
    core.on_hitch_angle(0.1, 0.1)
    core.on_shift(0.1, cmd.shift)
    core.on_pose(0.1, 10.1, 0.04, 0.0)
    again = core.step(0.1)
    assert again.implement_error == pytest.approx(0.04 + 3.0 * math.sin(0.1) + cmd.shift * math.cos(0.1), abs=2e-3)
    # no hitch angle for longer than the timeout: a stop, the shift held
    core.on_pose(1.0, 11.0, 0.04, 0.0)
    core.on_steering(1.0, 0.0)
    core.on_shift(1.0, cmd.shift)
    late = core.step(1.0)
    assert late.stopped and late.status == "stale_input" and "hitch_angle" in late.reason
    assert late.shift == again.shift


@pytest.mark.parametrize("name", ["path1_towed", "path1_sideshift"])
def test_a_logged_run_of_a_moving_implement_is_evaluated_as_it_was_simulated(name, tmp_path):
    from offset_tracking.field.evaluate import evaluate
    from offset_tracking.io.logs import read_log

    sc = load_scenario(name)
    run = simulate(sc)
    run.write_csv(tmp_path / "run.csv")
    logged = read_log(tmp_path / "run.csv")  # the hitch angle and the shift columns are read back
    for evaluated in (evaluate(run.logged_run(), run.path, sc.implement),
                      evaluate(logged, run.path, sc.implement)):
        assert np.allclose(evaluated.log["implement_error"], run.log["implement_error"], atol=1e-9)
        assert np.allclose(evaluated.log["implement_x"], run.log["implement_x"], atol=1e-9)
    # without the hitch angle a towed implement's error is not made up
    if sc.implement.towed is not None:
        blind = evaluate(dataclasses_replace(logged, hitch_angle=None), run.path, sc.implement)
        assert np.all(np.isnan(blind.log["implement_error"]))
        assert any("without a hitch angle" in w for w in blind.warnings)


def dataclasses_replace(run, **changes):
    import dataclasses

    return dataclasses.replace(run, **changes)


@pytest.mark.parametrize("name", ["path1_towed", "path1_sideshift"])
def test_the_simulated_robots_plant_with_a_moving_implement_driven_by_the_core_is_the_simulator(name, run_with_core):
    runner, ref, _ = run_with_core(name)
    log = runner.arrays()
    assert runner.termination == ref.termination == "end" and len(log["t"]) == len(ref.log["t"])
    for column in ("x", "y", "implement_error", "implement_x", "steering_command", "hitch_angle",
                   "shift_position", "shift_command"):
        np.testing.assert_allclose(log[column], ref.log[column], rtol=0, atol=1e-12, err_msg=column)


def _sloped_towed_straight(length: float = 80.0):
    """path1_towed's implement on a straight on the field plant's 0.1 rad cross slope, its
    estimator fed noise-free sensors (RTK without noise at 10 Hz, ideal IMU, encoder without noise,
    no steering bias, no slip patches): the slip model is then learnt exactly."""
    from offset_tracking.scenario.plants import with_plant

    sc = with_plant(load_scenario("path1_towed"), "field_slope")
    return sc.with_changes(path={"segments": [{"type": "straight", "length": length, "name": "L"}]},
                           gnss={"preset": None, "rate": 10.0, "latency": 0.05, "antenna_height": 0.0},
                           slip={**sc.slip.model_dump(), "patch_sigma": 0.0}, imu={"preset": "ideal"},
                           actuator={"preset": "hydraulic_tractor", "bias": 0.0, "encoder_noise": 0.0},
                           estimator={"kind": "ekf"})


def test_the_towed_field_grade_rejects_the_cross_slope():
    """On an 80 m straight across the 0.1 rad slope (noise-free estimator), after 40 m: without the
    field grade the working point sits 5.5 cm downhill (mean e_I −0.055 m); with the state predicted
    over the dead time but no slip preview it still does (−0.055 m); with the slip previewed as a
    known disturbance the mean is −0.4 mm and the largest |e_I| 3.4 mm (measured)."""
    sc = _sloped_towed_straight()
    base = sc.params_for("towed_preview")
    steady = {}
    for name, change in (("off", {"field_grade": False}), ("no slip", {"slip_preview": False}), ("on", {})):
        run = simulate(sc, base.model_copy(update=change))
        assert run.termination == "end" and run.verdict == "end"
        e, s = run.log["implement_error"], run.log["implement_s"]
        assert np.all(np.isfinite(e)) and np.all(np.abs(run.log["steering_command"]) <= sc.vehicle.steering_limit)
        steady[name] = (float(np.mean(e[s > 40.0])), float(np.max(np.abs(e[s > 40.0]))))
    assert steady["off"][0] < -0.04 and steady["no slip"][0] < -0.04  # downhill (the slope falls to the right)
    assert abs(steady["on"][0]) < 0.003 and steady["on"][1] < 0.01
    assert steady["on"][1] * 5 < abs(steady["off"][0])


def test_the_towed_field_grade_predicts_the_hitch_angle_over_the_dead_time():
    # on the noise-free sloped plant (with a turn), the hitch angle the law acts on is the plant's
    # when the command reaches the wheels, 0.25 s later (the towed kinematics at the prediction's
    # mean yaw rate), within 0.2 mrad (measured: 0.05 mrad at most); the measured one, 0.25 s old,
    # is up to 29 mrad off on the arc's entry and exit
    sc = _sloped_towed_straight().with_changes(path={"segments": [
        {"type": "straight", "length": 10.0, "name": "L1"},
        {"type": "arc", "radius": 10.0, "length": 15.0, "direction": "left", "name": "C"},
        {"type": "straight", "length": 15.0, "name": "L2"}]})
    ctrl = sc.build_controller(sc.params_for("towed_preview"))
    seen = []
    original = ctrl._predicted_train
    ctrl._predicted_train = lambda obs: seen.append((obs.time, obs.hitch_angle, original(obs))) or seen[-1][2]
    run = simulate(sc, ctrl)
    assert run.termination == "end"
    psi_log = run.log["hitch_angle"]
    steps = int(round(0.25 / sc.simulation.control_period))
    predicted, measured = [], []
    for t, psi_now, (*_, psi) in seen[20:-steps]:
        i = int(round(t / 0.05)) + steps
        predicted.append(abs(psi - psi_log[i]))
        measured.append(abs(psi_now - psi_log[i]))
    assert len(predicted) > 500
    assert max(predicted) < 2e-4
    assert max(measured) > 0.01


def test_the_towed_field_grade_is_off_without_an_estimate():
    # on the ideal plant (no estimator) the law is the one without the field grade, bit for bit
    sc = load_scenario("s_bends_towed")
    ctrl = sc.build_controller(sc.params_for("towed_preview"))

    def never(obs):
        raise AssertionError("the field grade ran without an estimate")

    ctrl._steer_towed_field = never
    on = simulate(sc, ctrl)
    off = simulate(sc, sc.params_for("towed_preview").model_copy(update={"field_grade": False}))
    assert on.termination == "end"
    assert np.array_equal(on.log["steering_command"], off.log["steering_command"])
    assert np.array_equal(on.log["implement_error"], off.log["implement_error"])


@settings(max_examples=100, deadline=None)
@given(y=nasty, psi=nasty, x=nasty, heading=nasty, steering=nasty, slip=st.lists(nasty, min_size=4, max_size=4),
       terrain=st.tuples(nasty, nasty), v=nasty, last=st.one_of(st.sampled_from([math.nan, math.inf, 1e6]), nasty),
       ch=st.floats(-0.5, 0.5))
def test_no_estimate_makes_the_towed_field_grade_return_nan_or_leave_its_limits(y, psi, x, heading, steering, slip,
                                                                               terrain, v, last, ch):
    from offset_tracking.estimation import Estimate

    params = default_params("towed_preview", TOWED).model_copy(update={"delay_compensation": "off"})
    ctrl = make_controller(params, GEOM, TOWED)
    est = Estimate(time=1.0, x=x, y=y, heading=heading, steering=steering, rear_offset=slip[0], rear_gain=slip[1],
                   front_offset=slip[2], front_gain=slip[3], terrain=terrain, speed=v, fix_age=0.05,
                   last_command=last, dead_time=0.25)
    obs = Observation(0.1, 0.0, ch, 0.1, 0.0, speed=1.0, s=5.0, curvature_ahead=lambda d: ch, path=PATH,
                      position_x=5.0, position_y=0.1, heading=0.0, implement_s=2.0, hitch_angle=psi, estimate=est)
    for _ in range(3):
        cmd = ctrl.compute(obs)
        assert math.isfinite(cmd.steering_angle) and abs(cmd.steering_angle) <= GEOM.steering_limit


@settings(max_examples=60, deadline=None)
@given(x=nasty, y=nasty, heading=nasty, steering=nasty, slip=st.lists(nasty, min_size=4, max_size=4),
       terrain=st.tuples(nasty, nasty), last=st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, 1e6]), nasty),
       ch=st.floats(-0.5, 0.5))
def test_no_estimate_makes_the_mounted_field_grade_return_nan_or_leave_its_limits(x, y, heading, steering, slip,
                                                                                 terrain, last, ch):
    """The mounted optimal_preview's field grade, as the towed one above: a non-finite last command
    in the estimate (it used to be taken over as the held command) or any other absurd value."""
    from offset_tracking.estimation import Estimate
    from offset_tracking.plant.vehicle import Implement

    mounted = Implement(longitudinal=-2.0, lateral=-0.5)
    params = default_params("optimal_preview", mounted).model_copy(update={"delay_compensation": "off"})
    ctrl = make_controller(params, GEOM, mounted)
    est = Estimate(time=1.0, x=x, y=y, heading=heading, steering=steering, rear_offset=slip[0], rear_gain=slip[1],
                   front_offset=slip[2], front_gain=slip[3], terrain=terrain, speed=1.0, fix_age=0.05,
                   last_command=last, dead_time=0.25)
    obs = Observation(0.1, 0.0, ch, 0.1, 0.0, speed=1.0, s=5.0, curvature_ahead=lambda d: ch, path=PATH,
                      position_x=5.0, position_y=0.1, heading=0.0, implement_s=3.0, estimate=est)
    for _ in range(3):
        cmd = ctrl.compute(obs)
        assert math.isfinite(cmd.steering_angle) and abs(cmd.steering_angle) <= GEOM.steering_limit
