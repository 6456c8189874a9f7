"""Closed-loop simulation against analytic cases."""

import math

import numpy as np
import pytest

from offset_tracking.controllers.base import Controller, Observation, Status
from offset_tracking.scenario import load_scenario
from offset_tracking.io.tables import LOG_COLUMNS
from offset_tracking.io.tables import read_log_columns as read_log
from offset_tracking.simulation import simulate

BASE = load_scenario("path1_rear")
FRONT = {"convergence_rate": 0.25, "heading_gain": 0.3, "horizon": 1.5}


class SineSteering(Controller):
    """Open-loop steering δ = a cos(ω t): a test double behind the controller interface."""

    name = "sine"
    amplitude = 0.2  # rad
    frequency = 1.0  # rad/s

    def _steer(self, obs: Observation):
        return self.amplitude * math.cos(self.frequency * obs.time), Status.OK, ""


@pytest.mark.parametrize("i_s, i_y", [(-2.0, -0.5), (2.0, -0.5), (1.0, 0.7)])
def test_model_derivative_of_implement_error_matches_the_simulated_exact_error(i_s, i_y):
    sc = BASE.with_changes(path={"segments": [{"type": "straight", "length": 60.0}]},
                           implement={"longitudinal": i_s, "lateral": i_y},
                           actuator={"time_constant": 0.0, "rate_limit": 20.0},
                           simulation={"control_period": 0.01, "integration_step": 0.01})
    run = simulate(sc, SineSteering(sc.vehicle, sc.implement))
    log = run.log
    assert run.termination == "end" and np.ptp(log["heading_error"]) > 0.2  # the robot really weaves
    s, e, th, delta = log["s"], log["implement_error"], log["heading_error"], log["steering_actual"]
    fd = (e[2:] - e[:-2]) / (s[2:] - s[:-2])
    i = np.arange(1, len(s) - 1)
    # δ changes once per step; the central difference straddles δ_i and δ_(i+1): take their mean.
    gamma = 0.5 * (np.tan(delta[i]) + np.tan(delta[i + 1])) / sc.vehicle.wheelbase  # c = 0, α = 1
    model = np.tan(th[i]) + gamma * (i_s - i_y * np.tan(th[i]))  # e'_I = α [tan θ̃ + γ (I_s − I_y tan θ̃)]
    assert np.max(np.abs(fd - model)) < 2e-5
    assert np.max(np.abs(model)) > 0.1  # and e_I really changes


@pytest.mark.parametrize("implement, controller", [({"longitudinal": -2.0}, {}), ({"longitudinal": 2.0}, FRONT)])
def test_steady_state_on_a_long_circle_puts_the_implement_on_the_path(implement, controller):
    sc = BASE.with_changes(path={"segments": [{"type": "straight", "length": 5.0},
                                              {"type": "arc", "radius": 20.0, "length": 150.0, "direction": "left"}]},
                           implement=implement, controller=controller)
    run = simulate(sc)
    s, e = run.log["implement_s"], run.log["implement_error"]
    steady = (s > 100) & (s < 140)
    assert run.termination == "end" and steady.sum() > 500
    assert np.max(np.abs(e[steady])) < 0.01
    # and the robot turns on its steady circle: δ = arctan(L c cos θ̃ / α) with θ̃ → 0
    delta = run.log["steering_actual"][steady]
    assert np.allclose(delta, delta.mean(), atol=1e-3)


@pytest.mark.parametrize("implement, controller, overshoot", [({"longitudinal": -2.0}, {}, 0.0),
                                                               ({"longitudinal": 2.0}, FRONT, 0.04)])
def test_straight_line_with_an_initial_offset_converges(implement, controller, overshoot):
    sc = BASE.with_changes(path={"segments": [{"type": "straight", "length": 80.0}]}, implement=implement,
                           controller=controller, initial={"lateral_offset": 0.3})
    run = simulate(sc)
    s, e = run.log["implement_s"], run.log["implement_error"]
    assert e[0] == pytest.approx(0.3, abs=1e-9)
    assert np.max(np.abs(e[s > 40])) < 0.01  # converged within 40 m
    assert np.min(e) >= -overshoot  # the rear implement does not overshoot; the front by < 4 cm
    assert run.statuses == {"ok": len(s)}


def test_demo_scenarios_run_to_the_end_within_limits():
    for name in ("path1_rear", "path1_front"):
        run = simulate(load_scenario(name))
        assert run.termination == "end"
        assert np.all(np.isfinite(run.log["steering_command"]))
        assert np.max(np.abs(run.log["steering_command"])) <= 0.6
        assert np.max(np.abs(np.diff(run.log["steering_actual"]))) <= 0.5 * 0.05 + 1e-12  # rate limit
        assert run.log["implement_s"][-1] == pytest.approx(58.0, abs=0.06)
        assert 0.05 < run.metrics["all"]["max_abs"] < 0.3
        assert set(run.metrics) == {"all", "L1", "C1", "C2", "L2"}


def test_initial_pose_puts_the_implement_on_the_path():
    sc = BASE.with_changes(initial={"implement_s": 3.0})
    pose = sc.start_pose(sc.build_path())
    assert sc.implement.position(pose) == pytest.approx((3.0, 0.0))
    assert (pose.x, pose.y) == pytest.approx((5.0, 0.5))


def test_a_robot_that_leaves_the_path_stops_with_lost_path():
    # a centred implement: with the rear one's 0.5 m to the side, a lost distance of 0.5 m is refused
    sc = BASE.with_changes(implement={"lateral": 0.0}, simulation={"lost_distance": 0.5})
    weave = SineSteering(sc.vehicle, sc.implement)
    weave.frequency = 0.3  # slow enough to drift more than 0.5 m away
    run = simulate(sc, weave)
    assert run.termination == "lost_path" and run.log["status"][-1] == "lost_path"


def test_log_round_trips_through_csv(tmp_path):
    run = simulate(BASE.with_changes(path={"segments": [{"type": "straight", "length": 5.0}]}))
    run.write_csv(tmp_path / "log.csv")
    back = read_log(tmp_path / "log.csv")
    assert set(back) == set(LOG_COLUMNS)
    for col in LOG_COLUMNS:
        if col == "status":
            assert list(back[col]) == list(run.log[col])
        else:
            np.testing.assert_array_equal(back[col], run.log[col])
