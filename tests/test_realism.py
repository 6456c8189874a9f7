"""Each effect of the realistic plant, switched on alone, against its analysis."""

import math

import numpy as np
import pytest

from offset_tracking.plant.actuator import ActuatorParams, SteeringActuator
from offset_tracking.controllers import LAWS, horizon_sums
from offset_tracking.studies.monte_carlo import monte_carlo
from offset_tracking.scenario import ScenarioError, load_scenario
from offset_tracking.plant.sensors import GNSSParams, GNSSReceiver
from offset_tracking.simulation import simulate
from offset_tracking.plant.slip import SlipParams
from offset_tracking.plant.vehicle import Pose, bicycle_step

BASE = load_scenario("path1_rear")
STRAIGHT = BASE.with_changes(path={"segments": [{"type": "straight", "length": 80.0}]})


def test_dead_time_shifts_the_steering_response_by_exactly_the_dead_time():
    dt, dead = 0.01, 0.2
    plain = SteeringActuator(ActuatorParams(time_constant=0.3, rate_limit=0.5), dt=dt)
    late = SteeringActuator(ActuatorParams(time_constant=0.3, rate_limit=0.5, dead_time=dead), dt=dt)
    a = np.array([plain.step(0.3) for _ in range(300)])
    b = np.array([late.step(0.3) for _ in range(300)])
    shift = int(round(dead / dt))
    assert np.all(b[:shift] == 0.0)
    np.testing.assert_array_equal(b[shift:], a[:-shift])


def test_dead_band_bias_and_encoder_noise():
    act = SteeringActuator(ActuatorParams(time_constant=0.0, rate_limit=20, dead_band=0.01, bias=0.02,
                                          encoder_noise=0.01), rng=np.random.default_rng(1))
    assert act.step(0.005) == pytest.approx(0.02)  # within the dead band: no motion; wheels at the bias
    assert act.step(0.1) == pytest.approx(0.12)
    readings = np.array([act.measure() for _ in range(4000)])
    assert readings.mean() == pytest.approx(0.1, abs=1e-3)  # the encoder does not see the bias
    assert readings.std() == pytest.approx(0.01, rel=0.05)


def test_gnss_fixes_have_the_configured_statistics():
    params = GNSSParams(rate=10, position_noise=0.015, heading_noise=0.005, latency=0.05, dropout=0.1)
    rx = GNSSReceiver(params, np.random.default_rng(2))
    errors, headings, ages = [], [], []
    last = None
    for k in range(60001):  # 600 s at 100 Hz, the robot standing still at (3, 4, 0.5)
        t = k * 0.01
        rx.update(t, Pose(3.0, 4.0, 0.5))
        fix = rx.latest()
        if fix is not last and k > 0:
            errors.append((fix.pose.x - 3.0, fix.pose.y - 4.0))
            headings.append(fix.pose.heading - 0.5)
            ages.append(t - fix.time)
            last = fix
    errors = np.array(errors)
    assert errors.std(axis=0) == pytest.approx([0.015, 0.015], rel=0.05)
    assert np.abs(errors.mean(axis=0)).max() < 0.001
    assert np.std(headings) == pytest.approx(0.005, rel=0.05)
    assert np.allclose(ages[1:], 0.05, atol=1e-9)  # delivered exactly one latency after it was taken
    assert rx.fixes_dropped / rx.fixes_taken == pytest.approx(0.1, abs=0.015)


def test_gnss_bias_is_a_gauss_markov_process():
    params = GNSSParams(rate=10, bias_sigma=0.01, bias_time=2.0)
    rx = GNSSReceiver(params, np.random.default_rng(3))
    xs = []
    for k in range(200000):
        rx.update(k * 0.1, Pose(0.0, 0.0, 0.0))
        xs.append(rx.latest().pose.x)
    xs = np.array(xs)
    assert xs.std() == pytest.approx(0.01, rel=0.1)
    lag = 20  # 2 s: the correlation falls to e^-1
    corr = np.corrcoef(xs[:-lag], xs[lag:])[0, 1]
    assert corr == pytest.approx(math.exp(-1), abs=0.05)


def test_gnss_noise_reaches_the_controller_with_its_statistics():
    # the raw fixes (no estimator between the sensors and the law)
    sc = STRAIGHT.with_changes(implement={"lateral": 0.0}, gnss={"rate": 20, "position_noise": 0.015,
                                                                 "heading_noise": 0.005}, estimator={"kind": "none"})
    log = simulate(sc).log
    seen = log["implement_error_measured"] - log["implement_error"]
    expected = math.hypot(0.015, 2.0 * 0.005)  # lateral noise, plus I_s times the heading noise
    assert np.std(seen) == pytest.approx(expected, rel=0.1)
    assert np.all(np.abs(log["implement_error"]) < 0.05)


def test_a_constant_sideslip_gives_the_predicted_offset_to_the_plain_law_and_none_to_the_slip_aware_one():
    b_r, b_f = 0.03, -0.02
    sc = STRAIGHT.with_changes(slip={"rear_offset": b_r, "front_offset": b_f})
    plain = simulate(sc)
    aware = simulate(sc, sc.build_controller(sc.params_for("optimal_predictive_slip")))
    # the plain law's equilibrium on a straight: θ̃ = −β_R, δ = β_R − β_F, and the stages give e_I
    p = sc.controller
    _, s1, s2, s3, se = horizon_sums(p.convergence_rate, p.horizon, p.horizon_step)
    th = -b_r
    g = math.tan(b_r - b_f) / 1.5
    theta_d = th + g / (p.heading_gain * math.cos(th))
    xi = math.tan(theta_d) * (1 - g * -0.5)
    predicted = (-xi * s2 - g * -2.0 * s2 - g / math.cos(th) * s3) / (s1 - se)
    assert plain.log["implement_error"][-1] == pytest.approx(predicted, abs=1e-3)
    assert abs(predicted) > 0.05
    assert np.max(np.abs(aware.log["implement_error"][-200:])) < 2e-3


def test_the_observer_converges_on_a_steady_circle_with_known_slip():
    b_r, b_f = 0.02, -0.01
    sc = BASE.with_changes(path={"segments": [{"type": "straight", "length": 5.0},
                                              {"type": "arc", "radius": 20.0, "length": 80.0, "direction": "left"}]},
                           slip={"rear_offset": b_r, "front_offset": b_f},
                           simulation={"max_time": 70.0})  # stop on the arc, before the straight extension
    ctrl = sc.build_controller(sc.params_for("optimal_predictive_slip"))
    run = simulate(sc, ctrl)
    assert (ctrl.observer.rear, ctrl.observer.front) == pytest.approx((b_r, b_f), abs=1e-3)
    assert abs(run.log["implement_error"][-1]) < 0.01


def test_slip_model_signs():
    slip = SlipParams(rear_gain=0.03, front_gain=0.04)
    b_r, b_f = slip.sideslip(1.0, 0.2, 0.0, 1.5)  # a left turn: the axles slide out (to the right)
    assert b_r < 0 and b_f < 0
    downhill_left = SlipParams(rear_gain=0.03, slope=0.1, downhill=math.pi / 2)  # downhill to the north
    assert downhill_left.sideslip(1.0, 0.0, 0.0, 1.5)[0] == pytest.approx(0.03 * 9.81 * math.sin(0.1))
    # crabbing: δ + β_F = β_R keeps the heading while O moves along θ + β_R
    pose = bicycle_step(Pose(0, 0, 0), 1.0, 0.1, 1.5, 1.0, rear_slip=0.1)
    assert math.atan2(pose.y, pose.x) == pytest.approx(0.1) and pose.heading == pytest.approx(0.0)


def test_delay_compensation_recovers_the_delay_free_performance():
    sc = load_scenario("path1_front")
    free = simulate(sc).metrics["all"]["max_abs"]
    late = sc.with_changes(actuator={"dead_time": 0.25})
    plain = simulate(late).metrics["all"]["max_abs"]
    compensated = simulate(late.with_changes(delay_compensation=True)).metrics["all"]["max_abs"]
    assert plain > free + 0.03  # 0.25 s of dead time costs several centimetres ...
    assert compensated == pytest.approx(free, abs=2e-3)  # ... which the prediction gives back


def test_a_stale_measurement_holds_the_command():
    sc = STRAIGHT.with_changes(gnss={"rate": 10, "latency": 0.6})
    run = simulate(sc)
    assert run.statuses.get("stale_input", 0) > 0.9 * len(run.log["t"])
    # fixes that come and go (dropouts): a stale step sends again the command of the step before,
    # a fresh one steers anew
    sc = STRAIGHT.with_changes(initial={"lateral_offset": 0.5}, gnss={"rate": 10, "dropout": 0.6, "stale_after": 0.25})
    log = simulate(sc).log
    status, command = log["status"], log["steering_command"]
    stale = np.flatnonzero(status[1:] == "stale_input") + 1
    assert len(stale) > 20 and (status == "ok").sum() > 20
    np.testing.assert_array_equal(command[stale], command[stale - 1])
    fresh = np.flatnonzero(status[1:] == "ok") + 1
    assert np.mean(command[fresh] != command[fresh - 1]) > 0.5


@pytest.mark.parametrize("law", sorted(LAWS))
def test_every_law_survives_the_field_plant(law):
    sc = load_scenario("path1_rear_field")
    run = simulate(sc, sc.build_controller(sc.params_for(law)))
    assert run.termination == "end", law
    assert np.all(np.isfinite(run.log["steering_command"]))
    assert np.max(np.abs(run.log["steering_command"])) <= 0.6
    assert np.max(np.abs(run.log["implement_error"])) < 2.0


def test_monte_carlo_is_reproducible_and_parallel_equals_serial():
    sc = load_scenario("path1_rear_field").with_changes(path={"segments": [{"type": "straight", "length": 15.0},
                                                                           {"type": "arc", "radius": 15.0,
                                                                            "length": 8.0, "direction": "left"}]})
    a = monte_carlo(sc, ["optimal_predictive"], runs=3, seed=5)
    b = monte_carlo(sc, ["optimal_predictive"], runs=3, seed=5, workers=2)
    assert a.runs == b.runs
    peaks = [r["max_abs"] for r in a.runs]
    assert len(set(peaks)) == 3  # different seeds, different noise
    s = a.summary()["optimal_predictive"]
    assert s["runs"] == 3 and s["peak_q25"] <= s["peak_median"] <= s["peak_q75"]


def test_presets_fill_only_what_is_not_given():
    sc = BASE.with_changes(actuator={"preset": "hydraulic_tractor", "time_constant": None, "rate_limit": None,
                                     "dead_time": 0.1})
    p = sc.actuator
    assert p.dead_time == 0.1 and p.time_constant == 0.4 and p.rate_limit == 0.25
    assert BASE.actuator.time_constant == 0.3
    with pytest.raises(ScenarioError, match="gnss.preset"):
        BASE.with_changes(gnss={"preset": "gps_from_space"})
