"""The plant's field effects: the steering angle's mean over a step, the body's attitude on a
slope and the antenna it moves, the IMU, the ground patches and the crab start."""

import math

import numpy as np
import pytest

from offset_tracking.plant.actuator import ActuatorParams, SteeringActuator
from offset_tracking.plant.robot import Robot
from offset_tracking.plant.sensors import IMU, GNSSParams, GNSSReceiver, IMUParams
from offset_tracking.plant.slip import GroundPatches, SlipParams
from offset_tracking.plant.vehicle import Pose, antenna_offset, terrain_attitude
from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate


@pytest.mark.parametrize("params", [ActuatorParams(time_constant=0.3, rate_limit=5.0),
                                    ActuatorParams(time_constant=0.3, rate_limit=0.25),
                                    ActuatorParams(time_constant=0.0, rate_limit=0.5)])
def test_mean_angle_is_the_average_over_the_step(params):
    # the mean over one 10 ms step against the average of the same move cut into 1000 sub-steps
    for command in (0.02, 0.3, -0.5):
        act = SteeringActuator(params, 0.1, 0.01)
        act.step(command)
        fine = SteeringActuator(params, 0.1, 1e-5)
        angles = np.array([0.1] + [fine.step(command) for _ in range(1000)])
        trapezoid = np.mean(0.5 * (angles[1:] + angles[:-1]))
        lagged_only = abs(command - 0.1) * (1 - math.exp(-0.01 / 0.3)) < params.rate_limit * 0.01
        if params.time_constant > 0 and lagged_only:
            assert act.mean_angle == pytest.approx(trapezoid, abs=1e-8)
        assert min(0.1, act.angle) - 1e-12 <= act.mean_angle <= max(0.1, act.angle) + 1e-12


def test_attitude_on_a_plane_and_the_antenna_offset():
    slope, downhill = 0.1, -1.5708
    for heading in np.linspace(-math.pi, math.pi, 13):
        roll, pitch = terrain_attitude(slope, downhill, heading)
        fwd, left = antenna_offset(roll, pitch, 3.0)
        c, s = math.cos(heading), math.sin(heading)
        world = (fwd * c - left * s, fwd * s + left * c)
        # on a plane the antenna leans h sin σ towards downhill, whatever the heading
        assert world == pytest.approx((3.0 * math.sin(slope) * math.cos(downhill),
                                       3.0 * math.sin(slope) * math.sin(downhill)), abs=1e-12)
    roll, pitch = terrain_attitude(0.1, -math.pi / 2, 0.0)  # heading east, downhill south: right side down
    assert roll == pytest.approx(0.1) and pitch == pytest.approx(0.0, abs=1e-12)
    roll, pitch = terrain_attitude(0.1, 0.0, 0.0)  # facing downhill: nose down
    assert roll == pytest.approx(0.0, abs=1e-12) and pitch == pytest.approx(0.1)
    # the example: a 3 m mast with 0.5° of roll puts the fix 2.6 cm off
    assert abs(antenna_offset(math.radians(0.5), 0.0, 3.0)[1]) == pytest.approx(0.026, abs=5e-4)


def test_the_fix_of_a_raised_antenna_moves_downhill():
    rx = GNSSReceiver(GNSSParams(rate=10.0, antenna_height=2.0))
    rx.update(0.0, Pose(1.0, 2.0, 0.3), terrain_attitude(0.1, -math.pi / 2, 0.3))
    fix = rx.latest().pose
    assert (fix.x, fix.y) == pytest.approx((1.0, 2.0 - 2.0 * math.sin(0.1)), abs=1e-12)


def test_imu_noise_and_bias():
    imu = IMU(IMUParams(attitude_noise=0.002, attitude_bias=0.001), np.random.default_rng(3))
    assert imu.params.enabled  # a noise given: there is an IMU
    reads = np.array([imu.read(0.05, -0.02) for _ in range(4000)])
    assert np.std(reads[:, 0]) == pytest.approx(0.002, rel=0.05)
    assert np.mean(reads, axis=0) == pytest.approx([0.05 + imu.bias[0], -0.02 + imu.bias[1]], abs=1e-4)
    assert not IMUParams().enabled and IMUParams(preset="mems").enabled and not IMUParams(preset="none").enabled


def test_the_gyro_reads_the_mean_yaw_rate_with_its_noise_density_and_bias():
    # on a steady circle the heading changes at v cos β_R (tan(δ + β_F) − tan β_R) / L: an ideal
    # gyro reads exactly that mean over each interval, whatever the interval
    sc = load_scenario("path1_rear_field").with_changes(imu={"preset": "ideal"}, actuator={"preset": "ideal"},
                                                         slip={"slope": 0.0, "patch_sigma": 0.0})
    parts = sc.build()
    robot = Robot(parts.geometry, sc.actuator, sc.gnss, sc.slip, parts.start, 1.0, 0.01, imu=sc.imu, steering=0.2)
    assert robot.gyro_reading() is None  # no time has passed yet
    t = 0.0
    for steps in (5, 3, 10):
        heading = robot.pose.heading
        robot.advance(0.2, t, steps)
        t += steps * 0.01
        rate = robot.gyro_reading()
        assert rate == pytest.approx(math.remainder(robot.pose.heading - heading, math.tau) / (steps * 0.01), abs=1e-12)
    b_r, b_f = robot.rear_slip, robot.front_slip
    assert rate == pytest.approx(math.cos(b_r) * (math.tan(0.2 + b_f) - math.tan(b_r)) / 1.5, rel=1e-9)
    # the MEMS part: σ = density / √T per reading, one bias per run, its own random stream
    params = IMUParams(preset="mems")
    imu = IMU(params, np.random.default_rng(0), np.random.default_rng(5))
    reads = np.array([imu.read_rate(0.1, 0.05) for _ in range(20000)])
    assert np.std(reads) == pytest.approx(params.rate_noise / math.sqrt(0.05), rel=0.03)
    assert np.mean(reads) == pytest.approx(0.1 + imu.rate_bias, abs=3e-5) and imu.rate_bias != 0.0
    assert IMU(params, np.random.default_rng(0)).bias.tolist() == imu.bias.tolist()
    # an IMU given only its attitude noise gets a MEMS gyro, not an ideal one
    assert IMUParams(attitude_noise=0.002).rate_noise == params.rate_noise > 0
    assert IMUParams(rate_noise=0.001).enabled and IMUParams(rate_bias=0.001).enabled  # a gyro's noise: an IMU
    off = Robot(parts.geometry, sc.actuator, sc.gnss, sc.slip, parts.start, 1.0, 0.01,
                imu=sc.imu.replace(yaw_rate=False))
    off.advance(0.0, 0.0, 5)
    assert off.gyro_reading() is None


def test_ground_patches_statistics():
    patches = GroundPatches(SlipParams(patch_sigma=0.2, patch_length=5.0), np.random.default_rng(1))
    f = np.array([patches.advance(0.01) for _ in range(400_000)])  # 4 km
    assert np.mean(f) == pytest.approx(1.0, abs=0.03)
    assert np.std(f) == pytest.approx(0.2, rel=0.1)
    e = f - f.mean()
    lag = 500  # 5 m
    assert np.mean(e[:-lag] * e[lag:]) / np.var(e) == pytest.approx(math.exp(-1), abs=0.08)
    off = GroundPatches(SlipParams(), np.random.default_rng(1))
    assert off.advance(0.01) == 1.0


def test_patches_and_the_imu_do_not_change_the_other_effects_noise():
    base = load_scenario("path1_rear_field").with_changes(simulation={"max_time": 3.0})
    a = simulate(base)
    b = simulate(base.with_changes(slip={"patch_sigma": 0.2}, imu={"preset": "mems"}))
    # the encoder's and the GNSS's draws are the same; only the slip differs
    np.testing.assert_allclose(a.log["steering_measured"] - a.log["steering_actual"],
                               b.log["steering_measured"] - b.log["steering_actual"], rtol=0, atol=1e-14)
    assert not np.array_equal(a.log["rear_slip"], b.log["rear_slip"])


def test_the_robots_imu_reads_the_slope():
    sc = load_scenario("path1_rear_field").with_changes(imu={"preset": "ideal"})
    parts = sc.build()
    robot = Robot(parts.geometry, sc.actuator, sc.gnss, sc.slip, parts.start, 1.0, 0.01, imu=sc.imu)
    assert robot.imu_reading() == pytest.approx(robot.attitude()) and robot.attitude()[0] == pytest.approx(0.1)
    none = Robot(parts.geometry, sc.actuator, sc.gnss, sc.slip, parts.start, 1.0, 0.01)
    assert none.imu_reading() is None


def test_the_crab_start_is_the_slopes_equilibrium():
    # started in the steady crab and held at its steering, the robot runs along the straight
    from offset_tracking.controllers import CommandReplay

    sc = load_scenario("path1_rear_field").with_changes(
        path={"segments": [{"type": "straight", "length": 12.0, "name": "L1"}]}, initial={"crab": True},
        slip={"ground": "grass", "slope": 0.1, "downhill": -1.5708, "patch_sigma": 0.0},
        gnss={"preset": "ideal", "antenna_height": 0.0}, imu={"preset": "none"},
        actuator={"preset": "hydraulic_tractor", "encoder_noise": 0.0}, estimator={"kind": "none"})
    heading_error, angle = sc.steady_crab(0.0)
    assert heading_error == pytest.approx(-sc.slip.sideslip(1.0, angle + 0.005, heading_error, 1.5)[0])
    parts = sc.build(CommandReplay(np.full(400, angle), 0.05, sc.vehicle, sc.implement))
    assert parts.start_steering == angle and parts.start.heading == pytest.approx(heading_error)
    run = simulate(parts)
    assert run.termination == "end"
    assert np.max(np.abs(run.log["implement_error"])) < 1e-3
    assert run.log["heading_error"][0] == pytest.approx(heading_error, abs=1e-9)
    assert run.log["steering_measured"][0] == angle
