"""The ROS 2 adapter without ROS: conversions, the watchdog, the tracking core, and the node's
wiring on a stand-in for rclpy."""

import math
import sys
import types
from types import SimpleNamespace as NS

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from offset_tracking.field import ros_node
from offset_tracking.io import ros_messages
from offset_tracking.controllers import default_params, make_controller
from offset_tracking.controllers.base import Observation
from offset_tracking.geometry.geo import LocalFrame
from offset_tracking.geometry import Path, straight, wrap_angle
from offset_tracking.controllers import Status
from offset_tracking.field.ros_node import TrackingCore, Watchdog
from offset_tracking.io.ros_messages import (ackermann_fields, heading_from_message, pose_from_message,
                                             quaternion_from_yaw, seconds_to_stamp, speed_from_message, stamp_seconds,
                                             steering_from_message, yaw_from_quaternion)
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


@pytest.mark.parametrize("heading_type, true_heading", [("imu", True), ("float64", True), ("odometry", False)])
def test_node_says_which_headings_are_from_true_east(monkeypatch, tmp_path, heading_type, true_heading):
    np.savetxt(tmp_path / "path.csv", np.column_stack([np.arange(20.0), np.zeros(20)]), delimiter=",",
               header="x,y", comments="")
    params = {"path_file": str(tmp_path / "path.csv"), "scenario": "path1_rear", "pose_type": "navsatfix",
              "pose_topic": "/fix", "heading_topic": "/heading", "heading_type": heading_type,
              "origin_latitude": 60.0, "origin_longitude": 29.9}
    calls = []
    monkeypatch.setattr(TrackingCore, "on_heading", lambda self, t, heading, true=False: calls.append(true))
    qx, qy, qz, qw = quaternion_from_yaw(0.2)
    message = {"imu": NS(header=NS(stamp=NS(sec=1, nanosec=0)), orientation=NS(x=qx, y=qy, z=qz, w=qw)),
               "float64": NS(data=0.2), "odometry": odometry(0.0, 0.0, 0.2, stamp=(1, 0))}[heading_type]
    _fake_ros(monkeypatch, params, lambda node: node.subscriptions["/heading"](message))
    ros_node.main([])
    assert calls == [true_heading]


def test_core_refuses_bad_settings():
    path = Path.from_primitives([straight(5.0)])
    with pytest.raises(ValueError, match="stop_steering"):
        TrackingCore(path, law(), stop_steering="brake")
    with pytest.raises(ValueError, match="cruise_speed"):
        TrackingCore(path, law(), cruise_speed=0.0)
    with pytest.raises(ValueError, match="frame"):
        TrackingCore(path, law()).on_fix(0.0, 45.0, 3.0)


# ---- the node, on a stand-in for rclpy --------------------------------------------------------


def test_importing_needs_no_ros_and_main_says_what_is_missing(monkeypatch):
    assert "rclpy" not in sys.modules
    monkeypatch.setitem(sys.modules, "rclpy", None)  # as on a machine without ROS
    with pytest.raises(SystemExit, match="rclpy.*not on PyPI"):
        ros_node.main([])


class _Message:
    def __init__(self, **fields):
        self.header = NS(stamp=NS(sec=0, nanosec=0), frame_id="")
        self.drive = NS(steering_angle=0.0, steering_angle_velocity=0.0, speed=0.0, acceleration=0.0, jerk=0.0)
        self.__dict__.update(fields)


def _fake_ros(monkeypatch, params, script):
    """Install stand-ins for rclpy and the message packages; ``script(node)`` plays the role of
    ``rclpy.spin``."""

    class Node:
        def __init__(self, name):
            self.name, self.subscriptions, self.publishers, self.timers, self.warnings = name, {}, {}, [], []
            self.now_ns = 0

        def declare_parameter(self, name, default):
            return NS(value=params.get(name, default))

        def create_publisher(self, kind, topic, qos):
            self.publishers[topic] = NS(sent=[], publish=None)
            self.publishers[topic].publish = self.publishers[topic].sent.append
            return self.publishers[topic]

        def create_subscription(self, kind, topic, callback, qos):
            self.subscriptions[topic] = callback

        def create_timer(self, period, callback):
            self.timers.append((period, callback))

        def get_clock(self):
            ns = self.now_ns
            return NS(now=lambda: NS(nanoseconds=ns, to_msg=lambda: NS(sec=ns // 10**9, nanosec=ns % 10**9)))

        def get_logger(self):
            return NS(warning=self.warnings.append)

        def destroy_node(self):
            self.destroyed = True

    rclpy = types.ModuleType("rclpy")
    rclpy.init = lambda args=None: None
    rclpy.spin = script
    rclpy.ok = lambda: True
    rclpy.shutdown = lambda: None
    node_module = types.ModuleType("rclpy.node")
    node_module.Node = Node
    modules = {"rclpy": rclpy, "rclpy.node": node_module}
    for package, names in {"ackermann_msgs.msg": ["AckermannDriveStamped"], "nav_msgs.msg": ["Odometry"],
                           "sensor_msgs.msg": ["Imu", "NavSatFix"], "std_msgs.msg": ["Float64", "String"]}.items():
        module = types.ModuleType(package)
        for name in names:
            setattr(module, name, type(name, (_Message,), {}))
        modules[package] = module
    for name, module in modules.items():
        monkeypatch.setitem(sys.modules, name, module)


def test_node_wiring_publishes_the_cores_commands_and_stops_on_silence(monkeypatch, tmp_path, rear_run):
    scenario, result = rear_run
    s = np.arange(0.0, result.path.length, 0.1)
    pts = result.path.sample(s)
    np.savetxt(tmp_path / "path.csv", np.column_stack([pts["x"], pts["y"]]), delimiter=",", header="x,y",
               comments="")
    params = {"path_file": str(tmp_path / "path.csv"), "scenario": "path1_rear", "rate": 20.0,
              "steering_timeout": 0.2, "pose_timeout": 0.2}
    reference = ros_node.core_from_parameters(params)
    log, played = result.log, {}

    def script(node):
        assert node.timers[0][0] == pytest.approx(0.05)
        odom, steering, timer = node.subscriptions["/odom"], node.subscriptions["/steering/measured"], node.timers[0][1]
        expected = []
        for k in range(200):
            t = float(log["t"][k])
            sec, nsec = seconds_to_stamp(t + 100.0)
            node.now_ns = sec * 10**9 + nsec
            pose = odometry(log["x"][k], log["y"][k], log["heading"][k], stamp=(sec, nsec))
            steer = NS(header=NS(stamp=NS(sec=sec, nanosec=nsec)), drive=NS(steering_angle=log["steering_measured"][k],
                                                                           speed=1.0))
            odom(pose)
            steering(steer)
            timer()
            p = pose_from_message(pose)
            reference.on_pose(t + 100.0, p.x, p.y, p.heading)
            reference.on_speed(t + 100.0, 1.0)
            reference.on_steering(t + 100.0, log["steering_measured"][k])
            expected.append(reference.step(node.now_ns * 1e-9).steering_angle)
        node.now_ns += 500_000_000  # half a second of silence
        timer()
        played["node"], played["expected"] = node, expected

    _fake_ros(monkeypatch, params, script)
    ros_node.main([])
    node = played["node"]
    sent = node.publishers["/cmd_ackermann"].sent
    assert len(sent) == 201
    np.testing.assert_allclose([m.drive.steering_angle for m in sent[:200]], played["expected"], atol=1e-12)
    assert all(m.drive.speed == 1.0 for m in sent[:200])
    assert sent[-1].drive.speed == 0.0 and sent[-1].drive.steering_angle == sent[-2].drive.steering_angle
    statuses = [m.data for m in node.publishers["~/status"].sent]
    assert statuses[0] == "ok: driving" and statuses[-1].startswith("stale_input: pose: stale")
    assert node.warnings and "stopped" in node.warnings[-1] and node.destroyed
