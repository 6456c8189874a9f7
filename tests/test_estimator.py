"""The state estimator: its models against the plant's, the slip it identifies, the consistency of
its covariance, the delay compensation it gives the preview law, and its use on plain inputs."""

import math

import numpy as np
import pytest

from offset_tracking.estimation import Estimator, EstimatorParams, Predictor, carry_over
from offset_tracking.plant.actuator import ActuatorParams, SteeringActuator
from offset_tracking.plant.slip import SlipParams
from offset_tracking.plant.vehicle import Pose, bicycle_step
from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate

HYDRAULIC = ActuatorParams(time_constant=0.4, rate_limit=0.25, dead_time=0.25, dead_band=0.005)
FIELD = load_scenario("path1_rear_field")


def test_predictor_is_the_plant():
    # the models' propagation against SteeringActuator + bicycle_step with the same commands and slip
    rng = np.random.default_rng(4)
    slip = SlipParams(rear_gain=0.03, front_gain=0.04, rear_offset=0.002, front_offset=-0.003, slope=0.1,
                      downhill=-1.0)
    pred = Predictor(1.5, HYDRAULIC)
    act = SteeringActuator(HYDRAULIC, 0.0, 0.01)
    pose = Pose(0.0, 0.0, 0.2)
    commands = rng.uniform(-0.3, 0.3, 60)
    for k, u in enumerate(commands):
        pred.command(0.05 * k, u)
        for _ in range(5):
            act.step(u)
            b_r, b_f = slip.sideslip(1.0, act.mean_angle, pose.heading, 1.5)
            pose = bicycle_step(pose, 1.0, act.mean_angle, 1.5, 0.01, b_r, b_f)
    nx, ny = math.sin(0.1) * math.cos(-1.0), math.sin(0.1) * math.sin(-1.0)
    x, y, th, d = pred.run(0.0, 0.0, 0.2, 0.0, 0.0, 3.0, 1.0, (0.002, 0.03, -0.003, 0.04), (nx, ny))
    assert (x, y, th, d) == pytest.approx((pose.x, pose.y, pose.heading, act.angle), abs=1e-9)


def test_the_estimator_runs_where_the_plant_is_not_ideal():
    assert load_scenario("path1_rear").estimator_params() is None  # ideal: the raw (true) pose
    assert load_scenario("path1_rear").with_changes(estimator={"kind": "ekf"}).estimator_params() is not None
    params = FIELD.estimator_params()  # the plant's sections fill what [estimator] does not give
    assert params.position_noise == pytest.approx(math.hypot(0.015, 0.01))
    assert params.encoder_noise == pytest.approx(math.radians(1.0)) and params.step == 0.01
    assert FIELD.with_changes(estimator={"kind": "none"}).build().estimator is None
    run = simulate(FIELD.with_changes(simulation={"max_time": 2.0}))
    assert set(run.estimates) >= {"t", "x", "rear_gain", "covariance", "actuator_angle", "seconds"}
    assert run.estimates["covariance"].shape == (len(run.estimates["t"]), 8, 8)


def test_an_outlier_fix_is_refused_and_a_late_one_too():
    est = Estimator(EstimatorParams(), 1.5, HYDRAULIC)
    for k in range(40):
        t = 0.05 * k
        est.speed(t, 1.0)
        est.encoder(t, 0.0)
        if k % 2 == 0:
            assert est.fix(t, t, 0.0, 0.0)
        est.estimate(t)
        est.command(t, 0.0)
    assert not est.fix(2.0, 2.0, 5.0, 0.0)  # 5 m off: gated
    assert not est.fix(1.0, 1.0, 0.0, 0.0)  # older than the last one used
    assert not est.fix(2.0, math.nan, 0.0, 0.0)
    assert est.fixes_refused == 3
    e = est.estimate(2.0)
    assert abs(e.y) < 0.01 and e.x == pytest.approx(2.0, abs=0.01)


def test_plain_inputs_a_logged_run_offline():
    # the estimator fed from a run's own inputs (as the replay of a log or the ROS node would):
    # noisy fixes with their latency, the encoder, the commands; it tracks the truth to cm
    sc = FIELD.with_changes(imu={"preset": "mems"}, simulation={"max_time": 25.0})
    run = simulate(sc, sc.build_controller(sc.params_for("optimal_preview")))
    log = run.log
    rng = np.random.default_rng(0)
    est = sc.build_estimator()
    errors = []
    for i, t in enumerate(log["t"]):
        est.speed(t, 1.0)
        est.encoder(t, log["steering_measured"][i])
        if i % 2 == 1 and i >= 3:  # a fix taken 0.05 s ago, delivered now
            j = i - 1
            est.fix(log["t"][j], log["x"][j] + rng.normal(0, 0.015), log["y"][j] + rng.normal(0, 0.015),
                    log["heading"][j] + rng.normal(0, 0.005))
        e = est.estimate(t)
        est.command(t, log["steering_command"][i])
        if t > 5.0:
            errors.append(math.hypot(e.x - log["x"][i], e.y - log["y"][i]))
    assert np.median(errors) < 0.01


def test_carry_over_gives_the_estimator_fields_of_a_pass():
    run = simulate(FIELD.with_changes(simulation={"max_time": 20.0}))
    fields = carry_over(run.estimates)
    assert set(fields) == {"prior_rear_offset", "prior_rear_gain", "prior_front_offset", "prior_front_gain",
                           "prior_offset_sigma", "prior_gain_sigma"}
    assert fields["prior_rear_gain"] == run.estimates["rear_gain"][-1]
    second = FIELD.with_changes(estimator=fields)  # a valid [estimator] table
    assert second.estimator.prior_rear_gain == fields["prior_rear_gain"]
