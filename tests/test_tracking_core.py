"""The ROS 2 nodes' logic without ROS: message conversions, the watchdog, the tracking core and its
estimator seam, picking a path up mid-run, the simulated robot's plant against the simulator, and
the nodes' parameters. The nodes themselves run in a live ROS 2 graph in test_ros_live.py."""

import math
import sys
from pathlib import Path as FilePath
from types import SimpleNamespace as NS

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from offset_tracking.controllers import Observer, Status, default_params, make_controller
from offset_tracking.controllers.base import Observation
from offset_tracking.field import commands
from offset_tracking.field.node_params import (SIM_ROBOT_PARAMETERS, TRACKING_NODE_PARAMETERS, ParameterProblem,
                                               markdown_table, path_from_points, tracking_setup, unknown_parameters)
from offset_tracking.field.sim_plant import PlantRunner
from offset_tracking.field.tracking_core import Estimate, EstimatorInputs, LatestInputs, TrackingCore, Watchdog
from offset_tracking.geometry import Path, arc, straight, wrap_angle
from offset_tracking.geometry.geo import LocalFrame
from offset_tracking.geometry.tracker import PathTracker
from offset_tracking.io import ros_messages
from offset_tracking.io.ros_messages import (ackermann_fields, euler_from_quaternion, heading_from_message,
                                             joint_position, path_points_from_message, pose_from_message,
                                             quaternion_from_euler, quaternion_from_yaw, seconds_to_stamp,
                                             speed_from_message, stamp_seconds, steering_from_message,
                                             steering_from_twist, twist_fields, yaw_from_quaternion)
from offset_tracking.plant.vehicle import Pose, terrain_attitude
from offset_tracking.io.rosbag import typestore
from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate
from offset_tracking.plant.vehicle import Implement, VehicleGeometry

GEOMETRY = VehicleGeometry(1.5, 0.6)
IMPLEMENT = Implement(-2.0, -0.5)


def law():
    return make_controller(default_params("optimal_predictive", IMPLEMENT), GEOMETRY, IMPLEMENT)


def odometry(x, y, yaw, speed=1.0, stamp=(0, 0)):
    qx, qy, qz, qw = quaternion_from_yaw(yaw)
    return NS(header=NS(stamp=NS(sec=stamp[0], nanosec=stamp[1]), frame_id="map"),
              pose=NS(pose=NS(position=NS(x=x, y=y, z=0.0), orientation=NS(x=qx, y=qy, z=qz, w=qw))),
              twist=NS(twist=NS(linear=NS(x=speed, y=0.0, z=0.0), angular=NS(x=0.0, y=0.0, z=0.0))))


@pytest.fixture(scope="module")
def rear_run():
    scenario = load_scenario("path1_rear")
    return scenario, simulate(scenario)


# ---- conversions ----------------------------------------------------------------------------


@given(st.floats(-math.pi, math.pi), st.floats(0.1, 10.0))
def test_quaternion_round_trip_over_yaw_and_scale(yaw, scale):
    q = [scale * c for c in quaternion_from_yaw(yaw)]
    assert abs(wrap_angle(yaw_from_quaternion(NS(x=q[0], y=q[1], z=q[2], w=q[3])) - yaw)) < 1e-12


@given(st.floats(-math.pi, math.pi), st.floats(-1.2, 1.2), st.floats(-1.2, 1.2))
def test_yaw_of_a_tilted_robot_is_the_zyx_yaw(yaw, pitch, roll):
    x, y, z, w = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()  # scalar last, as ROS
    assert abs(wrap_angle(yaw_from_quaternion(NS(x=x, y=y, z=z, w=w)) - yaw)) < 1e-9


def test_an_unset_orientation_has_no_yaw():
    assert math.isnan(yaw_from_quaternion(NS(x=0.0, y=0.0, z=0.0, w=0.0)))


@given(st.integers(0, 4_000_000_000), st.integers(0, 999_999_999))
def test_stamps_round_trip(sec, nanosec):
    ns = sec * 10**9 + nanosec
    assert ros_messages.message_stamp_ns(NS(header=NS(stamp=NS(sec=sec, nanosec=nanosec)))) == (ns or None)  # exact
    back_sec, back_nanosec = seconds_to_stamp(stamp_seconds(NS(sec=sec, nanosec=nanosec)))
    assert 0 <= back_nanosec < 10**9
    assert abs(back_sec * 10**9 + back_nanosec - ns) <= 1000  # float seconds: 0.5 µs at 4e9 s


def test_conversions_work_on_rosbags_messages_and_plain_objects():
    T = typestore().types
    msg = odometry(1.0, 2.0, 0.3, speed=0.7)
    assert pose_from_message(msg).x == 1.0 and pose_from_message(msg).heading == pytest.approx(0.3)
    assert speed_from_message(msg) == 0.7
    assert heading_from_message(NS(orientation=msg.pose.pose.orientation)) == pytest.approx(0.3)  # an Imu
    stamped = T["geometry_msgs/msg/PoseStamped"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=5), frame_id="map"),
        pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=3.0, y=4.0, z=0.0),
                                         orientation=T["geometry_msgs/msg/Quaternion"](
                                             *quaternion_from_yaw(-2.0))))
    p = pose_from_message(stamped)
    assert (p.x, p.y) == (3.0, 4.0) and p.heading == pytest.approx(-2.0)
    assert ros_messages.message_stamp(stamped) == pytest.approx(1 + 5e-9)
    assert ros_messages.message_stamp(T["std_msgs/msg/Float64"](data=1.0)) is None
    drive = T["ackermann_msgs/msg/AckermannDrive"](**ackermann_fields(0.25, 1.5))
    cmd = T["ackermann_msgs/msg/AckermannDriveStamped"](header=stamped.header, drive=drive)
    assert steering_from_message(cmd) == 0.25 and speed_from_message(cmd) == 1.5
    assert steering_from_message(NS(data=-0.1)) == -0.1 and heading_from_message(NS(data=1.0)) == 1.0
    assert ackermann_fields(0.1, 2.0) == {"steering_angle": 0.1, "steering_angle_velocity": 0.0, "speed": 2.0,
                                          "acceleration": 0.0, "jerk": 0.0}
    with pytest.raises(ValueError, match="no pose"):
        pose_from_message(NS(data=1.0))
    with pytest.raises(ValueError, match="no steering angle"):
        steering_from_message(NS(header=None))


# ---- watchdog ---------------------------------------------------------------------------------


def test_watchdog_names_every_missing_and_stale_input():
    dog = Watchdog({"pose": 0.5, "steering": 0.2})
    assert dog.reasons(0.0) == ["pose: no message received yet", "steering: no message received yet"]
    dog.feed("pose", 1.0)
    dog.feed("steering", 1.0)
    assert dog.reasons(1.2) == []
    assert dog.reasons(1.3) == ["steering: stale, last value 0.300 s ago (timeout 0.2 s)"]
    with pytest.raises(KeyError, match="unknown watchdog input 'imu'"):
        dog.feed("imu", 0.0)
    with pytest.raises(ValueError, match="timeout of 'pose' must be > 0"):
        Watchdog({"pose": 0.0})


# ---- the tracking core ------------------------------------------------------------------------


def test_core_command_is_the_controllers_own_on_the_closed_form_observation():
    path = Path.from_primitives([straight(30.0, "L")])
    core = TrackingCore(path, law(), cruise_speed=0.8)
    x, y, th, delta = 5.0, 0.3, 0.1, 0.05
    core.on_pose(0.0, x, y, th)
    core.on_steering(0.0, delta)
    cmd = core.step(0.0)
    i_s, i_y = IMPLEMENT.longitudinal, IMPLEMENT.lateral
    obs = Observation(lateral_error=y, heading_error=th, curvature=0.0,
                      implement_error=y + i_s * math.sin(th) + i_y * math.cos(th), steering_measured=delta,
                      speed=0.8, s=x, implement_s=x + i_s * math.cos(th) - i_y * math.sin(th), path=path,
                      position_x=x, position_y=y, heading=th)
    direct = law().compute(obs)
    assert not cmd.stopped and cmd.speed == 0.8
    assert cmd.steering_angle == pytest.approx(direct.steering_angle, abs=1e-12)
    assert cmd.status == direct.status.value


def test_core_on_a_simulated_log_commands_what_the_simulation_did(rear_run):
    scenario, result = rear_run
    core = TrackingCore(result.path, scenario.build_controller(), pose_timeout=0.2, steering_timeout=0.2)
    log = result.log
    commands = []
    for k, t in enumerate(log["t"]):
        core.on_pose(t, log["x"][k], log["y"][k], log["heading"][k])
        core.on_steering(t, log["steering_measured"][k])
        core.on_speed(t, scenario.simulation.speed)
        cmd = core.step(t)
        assert not cmd.stopped, (t, cmd)
        commands.append(cmd.steering_angle)
    np.testing.assert_allclose(commands, log["steering_command"], rtol=0, atol=1e-12)
    x, y, th, _ = result.path.pose(result.path.length + 3.0)  # past the end: stop
    core.on_pose(60.0, x, y, th)
    core.on_steering(60.0, 0.0)
    end = core.step(60.0)
    assert end.stopped and end.status == "end_of_path" and end.speed == 0.0


def test_core_stops_on_stale_inputs_and_drives_again_when_they_are_fresh():
    path = Path.from_primitives([straight(50.0, "L")])
    core = TrackingCore(path, law(), pose_timeout=0.5, steering_timeout=0.3)
    first = core.step(0.0)
    assert first.stopped and first.speed == 0.0 and "pose: no message received yet" in first.reason
    core.on_pose(0.0, 2.0, 0.1, 0.05)
    core.on_steering(0.0, 0.0)
    driving = core.step(0.1)
    assert not driving.stopped and driving.speed == 1.0 and driving.steering_angle != 0.0
    stale = core.step(0.7)
    assert stale.stopped and stale.status == "stale_input" and stale.speed == 0.0
    assert "pose: stale, last value 0.700 s ago (timeout 0.5 s)" in stale.reason and "steering: stale" in stale.reason
    assert stale.steering_angle == driving.steering_angle  # held
    core.on_pose(0.7, 2.7, 0.1, 0.05)
    core.on_steering(0.7, 0.01)
    again = core.step(0.75)
    assert not again.stopped and again.speed == 1.0
    core.on_pose(1.0, 3.0, 0.1, 0.05)  # the pose keeps coming, the steering does not
    only_steering = core.step(1.05)
    assert only_steering.stopped and only_steering.reason.startswith("steering: stale") and "pose" not in \
        only_steering.reason


def test_core_stops_at_once_on_non_finite_inputs():
    path = Path.from_primitives([straight(50.0, "L")])
    core = TrackingCore(path, law(), stop_steering="zero")
    core.on_pose(0.0, 2.0, 0.1, 0.05)
    core.on_steering(0.0, 0.02)
    assert not core.step(0.0).stopped
    core.on_pose(0.05, math.nan, 0.1, 0.05)  # the last good pose is still fresh, but this one is broken
    bad = core.step(0.05)
    assert bad.stopped and bad.status == "invalid_input" and "non-finite pose" in bad.reason
    assert bad.steering_angle == 0.0  # stop_steering="zero"
    core.on_pose(0.1, 2.1, 0.1, 0.05)
    assert not core.step(0.1).stopped
    core.on_steering(0.12, math.inf)
    bad = core.step(0.15)
    assert bad.stopped and "non-finite steering angle" in bad.reason


def test_core_stops_when_the_controller_loses_the_path():
    path = Path.from_primitives([straight(50.0, "L")])
    core = TrackingCore(path, law(), lost_distance=2.0)
    core.on_pose(0.0, 5.0, 0.0, 0.0)
    core.on_steering(0.0, 0.0)
    assert not core.step(0.0).stopped
    core.on_pose(0.05, 5.05, 4.0, 0.0)  # 4 m off
    lost = core.step(0.05)
    assert lost.stopped and lost.status == Status.LOST_PATH.value and "path lost" in lost.reason
    core.on_pose(0.1, 5.1, 0.05, 0.0)  # back on it
    assert not core.step(0.1).stopped


def test_core_with_a_gnss_fix_and_a_separate_heading(rear_run):
    scenario, result = rear_run
    frame = LocalFrame.around(52.0, 5.0)
    core = TrackingCore(result.path, scenario.build_controller(), heading_timeout=0.2, frame=frame)
    log = result.log
    lat, lon = frame.to_geographic(log["x"], log["y"])
    commands = []
    for k, t in enumerate(log["t"][:400]):
        core.on_fix(t, lat[k], lon[k])
        core.on_heading(t, log["heading"][k])
        core.on_steering(t, log["steering_measured"][k])
        commands.append(core.step(t).steering_angle)
    np.testing.assert_allclose(commands, log["steering_command"][:400], atol=1e-7)
    stale = core.step(log["t"][399] + 0.3)
    assert stale.stopped and "heading: stale" in stale.reason
    core.on_fix(30.0, math.nan, math.nan)  # a fix without a position
    assert "non-finite pose" in core.step(30.0).reason
    with pytest.raises(ValueError, match="needs a core built with heading_timeout"):
        TrackingCore(result.path, scenario.build_controller()).on_heading(0.0, 0.0)
    no_heading = TrackingCore(result.path, scenario.build_controller())
    no_heading.on_pose(0.0, 0.0, 0.0)
    assert "no heading" in no_heading.step(0.0).reason


def test_core_converts_a_true_heading_to_the_utm_grid_at_the_latest_fix():
    frame = LocalFrame.around(60.0, 29.9, "utm")  # UTM zone 35, 0.1° from its eastern edge
    lat, lon = frame.to_geographic(5.0, 0.1)
    gamma = math.radians(frame.convergence(lat, lon))
    assert math.degrees(gamma) > 1.0  # 2.51°
    path = Path.from_primitives([straight(50.0, "L")])  # along grid east

    def command(heading, true_heading):
        core = TrackingCore(path, law(), heading_timeout=0.5, frame=frame)
        core.on_fix(0.0, lat, lon)
        core.on_heading(0.0, heading, true_heading)
        core.on_steering(0.0, 0.0)
        return core.step(0.0).steering_angle

    along_grid = command(0.0, False)
    # an IMU's yaw −γ from true east is grid east here
    assert command(-gamma, True) == pytest.approx(along_grid, abs=1e-9)
    assert abs(command(-gamma, False) - along_grid) > 1e-3  # uncorrected: 2.5° of heading error
    with pytest.raises(ValueError, match="needs the core's frame"):
        TrackingCore(path, law(), heading_timeout=0.5).on_heading(0.0, 0.0, True)


def test_core_refuses_bad_settings():
    path = Path.from_primitives([straight(5.0)])
    with pytest.raises(ValueError, match="stop_steering"):
        TrackingCore(path, law(), stop_steering="brake")
    with pytest.raises(ValueError, match="cruise_speed"):
        TrackingCore(path, law(), cruise_speed=0.0)
    with pytest.raises(ValueError, match="frame"):
        TrackingCore(path, law()).on_fix(0.0, 45.0, 3.0)




# ---- more conversions --------------------------------------------------------------------------


@given(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-math.pi, math.pi), st.floats(0.1, 10.0))
def test_euler_angles_round_trip_and_are_scipys_zyx(roll, pitch, yaw, scale):
    q = quaternion_from_euler(roll, pitch, yaw)
    ref = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()  # x, y, z, w
    assert np.allclose(q, ref, atol=1e-12) or np.allclose(q, -ref, atol=1e-12)
    r, p, y = euler_from_quaternion(NS(**dict(zip("xyzw", (scale * c for c in q)))))
    assert (abs(r - roll), abs(p - pitch), abs(wrap_angle(y - yaw))) < (1e-9, 1e-9, 1e-9)
    assert all(math.isnan(a) for a in euler_from_quaternion(NS(x=0.0, y=0.0, z=0.0, w=0.0)))


@given(st.floats(0.05, 10.0), st.floats(-0.7, 0.7), st.floats(0.5, 5.0))
def test_a_twist_for_ros2_control_gives_the_steering_angle_back(speed, steering, wheelbase):
    linear, angular = twist_fields(speed, steering, wheelbase)
    assert linear == speed and angular == pytest.approx(speed * math.tan(steering) / wheelbase)
    assert steering_from_twist(linear, angular, wheelbase) == pytest.approx(steering, abs=1e-12)


def test_a_stopped_twist_carries_no_steering_angle():
    assert twist_fields(0.0, 0.3, 1.5) == (0.0, 0.0)
    assert steering_from_twist(0.0, 0.0, 1.5) is None and steering_from_twist(math.nan, 0.1, 1.5) is None


def test_joint_state_and_path_messages():
    joints = NS(name=["wheel", "steering_joint"], position=[3.0, 0.12])
    assert joint_position(joints, "steering_joint") == 0.12
    assert math.isnan(joint_position(joints, "other")) and math.isnan(joint_position(NS(name=["a"], position=[]), "a"))
    poses = [NS(pose=NS(position=NS(x=float(k), y=2.0 * k))) for k in range(3)]
    assert path_points_from_message(NS(poses=poses)).tolist() == [[0.0, 0.0], [1.0, 2.0], [2.0, 4.0]]
    assert path_points_from_message(NS(poses=[])).shape == (0, 2)


def test_terrain_attitude_on_a_slope_falling_to_the_right():
    assert terrain_attitude(0.0, 1.0, 2.0) == (0.0, 0.0)
    roll, pitch = terrain_attitude(0.1, -math.pi / 2, 0.0)  # heading east, downhill south: right side down
    assert roll == pytest.approx(0.1) and pitch == pytest.approx(0.0, abs=1e-12)
    roll, pitch = terrain_attitude(0.1, 0.0, 0.0)  # downhill ahead: nose down
    assert roll == pytest.approx(0.0, abs=1e-12) and pitch == pytest.approx(0.1)


# ---- picking the path up ----------------------------------------------------------------------


def _hairpin():
    """20 m east, a half turn of radius 0.5 m, 20 m back west 1 m to the north."""
    return Path.from_primitives([straight(20.0, "out"), arc(0.5, 0.5 * math.pi, "left", "turn"),
                                 straight(20.0, "back")])


def test_locate_takes_the_pass_the_robot_drives_along_not_the_nearest():
    path = _hairpin()
    tracker = PathTracker(path)
    # 0.6 m north of the outbound pass, 0.4 m from the return one, heading east: the outbound pass
    assert tracker.locate(10.0, 0.6, 0.0) == pytest.approx(10.0, abs=1e-9)
    assert PathTracker(path).project(10.0, 0.6, 0.0).s == pytest.approx(31.57, abs=0.01)  # the nearest: wrong
    assert tracker.locate(10.0, 0.6, math.pi) == pytest.approx(path.length - 10.0, abs=1e-9)
    assert tracker.project(10.05, 0.6, math.pi).s == pytest.approx(path.length - 10.05, abs=1e-9)  # follows it
    assert tracker.locate(-3.0, 0.0, 0.0) == pytest.approx(-3.0, abs=1e-9)  # before the start
    with pytest.raises(ValueError, match="non-finite"):
        tracker.locate(math.nan, 0.0, 0.0)


def test_observer_picks_the_implement_up_behind_the_rear_axle():
    path = _hairpin()
    observer = Observer(path, IMPLEMENT)
    pose = Pose(12.0, 1.1, math.pi)  # on the return pass, heading west, 0.1 m to its right
    rear_s, implement_s = observer.pick_up(pose)
    assert rear_s == pytest.approx(20.0 + 0.5 * math.pi + 8.0, abs=1e-9)
    assert implement_s == pytest.approx(rear_s - 2.0)
    rear, implement = observer.project(pose)
    assert rear.s == pytest.approx(rear_s, abs=1e-9) and rear.lateral_error == pytest.approx(-0.1, abs=1e-9)
    assert implement.s == pytest.approx(rear_s - 2.0, abs=1e-9) and implement.lateral_error == pytest.approx(-0.6)


def test_core_picks_the_path_up_where_the_robot_is_after_a_restart():
    path = _hairpin()
    core = TrackingCore(path, law())
    core.on_pose(0.0, 12.0, 1.05, math.pi)  # on the return pass, heading west
    core.on_steering(0.0, 0.1)
    cmd = core.step(0.0)
    assert core.picked_up[0] == pytest.approx(path.length - 12.0, abs=1e-6)
    assert cmd.s == pytest.approx(path.length - 12.0, abs=1e-6) and abs(cmd.lateral_error) < 0.1


# ---- the core's seams -------------------------------------------------------------------------


def test_core_holds_the_measured_angle_before_it_has_sent_a_command():
    path = Path.from_primitives([straight(50.0, "L")])
    core = TrackingCore(path, law(), steering_timeout=0.3)
    core.on_steering(0.0, 0.07)  # the wheels are turned; no pose yet
    cmd = core.step(0.0)
    assert cmd.stopped and cmd.steering_angle == 0.07 and cmd.speed == 0.0


def test_the_law_is_told_the_cruise_speed_and_the_estimator_the_measured_one():
    path = Path.from_primitives([straight(50.0, "L")])
    seen = []

    class Spy(type(law())):
        def _steer(self, obs):
            seen.append(obs.speed)
            return super()._steer(obs)

    controller = Spy(law().params, law().geometry, IMPLEMENT)
    core = TrackingCore(path, controller, cruise_speed=0.8)
    core.on_pose(0.0, 5.0, 0.1, 0.0)
    core.on_steering(0.0, 0.0)
    core.on_speed(0.0, 0.0)  # standing: a law told 0 m/s could not start it again
    core.on_attitude(0.0, 0.05, -0.01)
    cmd = core.step(0.0)
    assert not cmd.stopped and cmd.speed == 0.8 and seen == [0.8]
    est = core.estimator
    assert est.last_speed == (0.0, 0.0) and est.last_attitude == (0.0, 0.05, -0.01)
    assert est.last_command == (0.0, cmd.steering_angle)


def test_an_estimator_plugged_into_the_core_decides_what_the_law_sees():
    path = Path.from_primitives([straight(50.0, "L")])

    class Shifted(LatestInputs):
        """A stand-in estimator: the pose measured, moved 0.2 m to the left."""

        def estimate(self, now):
            est = super().estimate(now)
            return None if est is None else Estimate(Pose(est.pose.x, est.pose.y + 0.2, est.pose.heading),
                                                     est.pose_time, est.steering)

    plain, shifted = TrackingCore(path, law()), TrackingCore(path, law(), estimator=Shifted())
    for core in (plain, shifted):
        core.on_pose(0.0, 5.0, 0.0, 0.0)
        core.on_steering(0.0, 0.0)
    a, b = plain.step(0.0), shifted.step(0.0)
    assert b.lateral_error == pytest.approx(a.lateral_error + 0.2) and b.steering_angle < a.steering_angle


# ---- the simulated robot's plant ---------------------------------------------------------------


@pytest.mark.parametrize("name", ["path1_rear", "path1_rear_field"])
def test_the_simulated_robots_plant_driven_by_the_core_is_the_simulator(name, run_with_core):
    """Same random draws in the same order, fixes delivered late and stamped when taken, the
    estimator fed as the simulator feeds it: the plant of the simulated robot and the core
    reproduce ``simulate`` to float round-off."""
    runner, ref, core = run_with_core(name)
    assert isinstance(core.estimator, EstimatorInputs if name == "path1_rear_field" else LatestInputs)
    log = runner.arrays()
    assert runner.termination == ref.termination == "end" and len(log["t"]) == len(ref.log["t"])
    for column in ("x", "y", "implement_error", "steering_command", "steering_measured", "measurement_age"):
        np.testing.assert_allclose(log[column], ref.log[column], rtol=0, atol=1e-12, err_msg=column)
    assert runner.metrics()["all"]["max_abs"] == pytest.approx(ref.metrics["all"]["max_abs"], abs=1e-12)


def test_the_core_with_the_estimator_on_a_nodes_clock_is_the_simulator(run_with_core):
    """The same run with every time 1.7e9 s later (a node's clock since the epoch, where a float
    carries 0.2 µs): the estimator's inputs, counted from their first whole second and rounded to
    the microsecond, give the simulator's run to 1e-9 m."""
    runner, ref, core = run_with_core("path1_rear_field", start_time=1_765_432_100.0)
    log = runner.arrays()
    assert runner.termination == ref.termination == "end" and len(log["t"]) == len(ref.log["t"])
    for column in ("x", "y", "implement_error", "steering_command"):
        np.testing.assert_allclose(log[column], ref.log[column], rtol=0, atol=1e-9, err_msg=column)
    est = core.estimator.estimate(1_765_432_100.0 + runner.time - runner.period)  # asked again: the same
    assert est is core.estimator.estimate(1_765_432_100.0 + runner.time - runner.period)


def test_the_tracking_setup_chooses_the_estimator():
    path = Path.from_primitives([straight(20.0, "L")])
    for values, kind in (({"scenario": "path1_rear_field"}, EstimatorInputs), ({"scenario": "path1_rear"}, LatestInputs),
                         ({"scenario": "path1_rear", "estimator": "ekf"}, EstimatorInputs),
                         ({"scenario": "path1_rear_field", "estimator": "none"}, LatestInputs),
                         ({}, LatestInputs), ({"estimator": "ekf"}, EstimatorInputs)):
        assert isinstance(tracking_setup({"path_source": "topic", **values}).core(path).estimator, kind), values


def test_the_estimator_behind_the_core_pairs_a_fix_with_the_latest_heading():
    path = Path.from_primitives([straight(50.0, "L")])
    scenario = load_scenario("path1_rear_field")
    core = TrackingCore(path, law(), heading_timeout=0.5, estimator=EstimatorInputs(scenario.build_estimator()))
    core.on_steering(0.0, 0.0)
    core.on_pose(0.0, 5.0, 0.1, None)  # a NavSatFix: the heading comes apart
    assert core.estimator.estimate(0.0) is None  # no heading yet: the fix waits for one
    core.on_heading(0.0, 0.02)
    cmd = core.step(0.0)
    est = core.estimator.estimate(0.0)
    assert not cmd.stopped and (est.pose.x, est.pose.y, est.pose.heading) == pytest.approx((5.0, 0.1, 0.02))
    assert est.state is not None and est.pose_time == 0.0  # brought to now
    assert core.estimator.last_command == (0.0, cmd.steering_angle)


def test_the_plant_publishes_fixes_when_delivered_stamped_when_taken():
    scenario = load_scenario("path1_rear_field")  # RTK 10 Hz, 50 ms latency
    runner = PlantRunner(scenario.build())
    first = runner.begin_tick()
    assert [type(s).__name__ for s in first] == ["PoseSample", "SteeringSample", "AttitudeSample"]
    assert first[0].stamp == first[2].stamp == 0.0
    assert first[0].roll == pytest.approx(0.1, abs=1e-3)  # the 0.1 rad cross-slope, downhill to the right
    assert first[2].roll == pytest.approx(0.1, abs=0.01) and first[2].roll != first[0].roll  # the IMU's reading
    fixes = []
    for _ in range(40):  # 2 s: 20 fixes, of which about 1 % lost
        for t, delivered in runner.end_tick(0.0, 1.0, "driving"):
            fixes += [(t, s.stamp) for s in delivered]
        runner.begin_tick()
    assert len(fixes) >= 17
    assert all(t - stamp == pytest.approx(0.05) for t, stamp in fixes)


# ---- the nodes' parameters --------------------------------------------------------------------


def test_parameter_tables_are_consistent():
    for table in (TRACKING_NODE_PARAMETERS, SIM_ROBOT_PARAMETERS):
        names = [p.name for p in table]
        assert len(names) == len(set(names))
        for p in table:
            assert p.problem(p.default) is None, p.name
            if p.low is not None:
                assert isinstance(p.default, (int, float)) and p.low <= p.default <= p.high, p.name
    assert unknown_parameters(["wheelbsae", "use_sim_time", "zzz"], TRACKING_NODE_PARAMETERS, ["use_sim_time"]) == [
        "unknown parameter 'wheelbsae' (did you mean 'wheelbase'?)", "unknown parameter 'zzz'"]


def test_docs_ros2_lists_every_parameter_as_the_nodes_declare_it():
    doc = (FilePath(__file__).parents[1] / "docs" / "ros2.md").read_text(encoding="utf-8")
    for table in (TRACKING_NODE_PARAMETERS, SIM_ROBOT_PARAMETERS):
        assert markdown_table(table) in doc  # regenerate with node_params.markdown_table


def test_the_tracking_setup_takes_the_scenarios_values_and_refuses_what_cannot_work(tmp_path):
    setup = tracking_setup({"scenario": "path1_rear", "path_source": "scenario"})
    assert (setup.rate, setup.cruise_speed, setup.lost_distance) == (20.0, 1.0, 2.0)
    assert setup.controller.name == "optimal_predictive" and setup.path.length == pytest.approx(58.0)
    other = tracking_setup({"scenario": "path1_rear", "path_source": "scenario", "law": "optimal_preview",
                            "rate": 10.0, "cruise_speed": 0.5})
    assert other.controller.name == "optimal_preview" and other.controller.control_period == pytest.approx(0.1)
    bare = tracking_setup({"path_source": "topic", "implement_longitudinal": 1.5})
    assert bare.path is None and bare.rate == 20.0 and bare.controller.implement.longitudinal == 1.5
    assert bare.core(Path.from_primitives([straight(5.0)])).cruise_speed == 1.0
    for values, message in [
        ({"path_source": "file"}, "path_source 'file' needs path_file"),
        ({"path_source": "scenario"}, "needs scenario"),
        ({"path_source": "topic", "stop_steering": "brake"}, "'stop_steering' is 'brake'"),
        ({"path_source": "topic", "pose_type": "navsatfix"}, "needs a geographic frame"),
        ({"path_source": "topic", "origin_latitude": 45.0}, "must be both NaN"),
        ({"path_source": "file", "path_file": str(tmp_path / "none.csv")}, "no such file"),
        ({"path_source": "topic", "scenario": "no_such_scenario"}, "no_such_scenario"),
    ]:
        with pytest.raises(ParameterProblem, match=message):
            tracking_setup(values)
    with_origin = tracking_setup({"path_source": "topic", "pose_type": "navsatfix", "origin_latitude": 45.0,
                                  "origin_longitude": 3.0})
    assert with_origin.frame is not None


def test_a_topic_path_is_cleaned_and_fitted():
    s = np.arange(0.0, 20.0, 0.1)
    points = np.column_stack([s, np.zeros_like(s)])
    path, repairs = path_from_points(np.vstack([points, points[-1:]]))  # a repeated last point
    assert path.length == pytest.approx(19.9, abs=1e-6) and "repeat" in repairs[0]
    with pytest.raises(ValueError, match="2 distinct points"):
        path_from_points(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="non-finite"):
        path_from_points(np.array([[0.0, 0.0], [math.nan, 1.0]]))


def test_the_console_scripts_say_what_to_install_without_ros(monkeypatch):
    monkeypatch.setitem(sys.modules, "rclpy", None)  # as on a machine without the wheels
    for name in ("offset_tracking.field.ros_node", "offset_tracking.field.sim_robot",
                 "offset_tracking.field.ros_support"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    for script in (commands.tracking_node, commands.sim_robot):
        with pytest.raises(SystemExit, match=r"offset-tracking\[ros\]"):
            script()
