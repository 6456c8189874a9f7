"""rosbag2 (sqlite3 and MCAP) out and back in: a simulated run survives the trip with its metrics."""

import math
import shutil

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer

from offset_tracking.geometry.geo import LocalFrame
from offset_tracking.field.evaluate import evaluate
from offset_tracking.field.replay import replay
from offset_tracking.io.logs import read_log
from offset_tracking.io.run import LoggedRun, heading_from_track
from offset_tracking.geometry import Path, straight
from offset_tracking.io.rosbag import ACKERMANN_DRIVE_STAMPED, TRACKING_ERROR, read_bag, typestore, write_bag
from offset_tracking.simulation import run_to_bag
from offset_tracking.io.ros_messages import quaternion_from_yaw
from offset_tracking.plant.vehicle import Implement
from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate

FRAME = LocalFrame.around(45.7597, 3.1106)


@pytest.fixture(scope="module")
def rear_run():
    scenario = load_scenario("path1_rear")
    return scenario, simulate(scenario)


@pytest.fixture(scope="module", params=["sqlite3", "mcap"])
def bag(request, rear_run, tmp_path_factory):
    _, result = rear_run
    folder = tmp_path_factory.mktemp(request.param) / "run"
    run_to_bag(result, folder, storage=request.param, frame=FRAME, start_time=1.7e9)
    return request.param, folder


def max_metric_difference(got, expected, boundary_samples=0):
    """Largest difference of any statistic (m) over the run and the segments. A sample whose
    implement foot point lies exactly on a segment boundary (s_I = 10 m at t = 10 s on the first
    straight) may change sides under a 1e-10 m perturbation: ``boundary_samples`` allows that many
    per segment, whose other statistics are then not compared."""
    assert got["all"]["n"] == expected["all"]["n"]
    same = []
    for seg, stats in expected.items():
        assert abs(got[seg]["n"] - stats["n"]) <= boundary_samples, seg
        if got[seg]["n"] == stats["n"] and stats["n"]:
            same.append(seg)
    return max(abs(got[seg][key] - value) for seg in same for key, value in expected[seg].items())


def test_bag_end_to_end_gives_the_simulation_metrics(rear_run, bag):
    scenario, result = rear_run
    storage, folder = bag
    assert next(folder.glob("*.db3" if storage == "sqlite3" else "*.mcap"))
    run = read_log(folder)
    assert "pose /odom" in run.source and "steering /steering/measured" in run.source
    assert run.warnings == []
    assert run.start_time == pytest.approx(1.7e9)
    np.testing.assert_allclose(run.t, result.log["t"], atol=1e-9)
    ev = evaluate(run, result.path, scenario.implement)
    assert max_metric_difference(ev.metrics, result.metrics) < 1e-9  # poses are float64 in Odometry
    # the steering and the speed went through float32 (AckermannDrive)
    np.testing.assert_allclose(run.steering, result.log["steering_measured"], rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(run.steering_command, result.log["steering_command"], rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(run.speed, scenario.simulation.speed, rtol=1e-7)


def test_replaying_the_bag_reproduces_the_simulation_commands_up_to_float32(rear_run, bag):
    scenario, result = rear_run
    run = read_log(bag[1])
    rep = replay(run, result.path, scenario.implement, scenario.build_controller())
    # δ_m and the logged commands in float32 (relative 6e-8): measured 1.5e-9 rad from the
    # simulation's commands, 4.7e-9 rad from the float32 logged ones; a float32 rounding of δ_m itself
    # (~2e-8 rad at 0.3 rad) bounds both
    assert rep.command_difference() < 2e-8
    np.testing.assert_allclose(rep.log["steering_command"], result.log["steering_command"], rtol=0, atol=2e-8)


def test_the_bag_from_the_simulation_is_read_through_the_navsatfix_too(rear_run, bag):
    scenario, result = rear_run
    auto = read_log(bag[1], topics={"pose": "/fix"}, frame=FRAME)
    assert "heading" not in auto.source  # an Odometry's yaw is not taken unless asked for
    run = read_log(bag[1], topics={"pose": "/fix", "heading": "/odom"}, frame=FRAME)
    assert run.frame == FRAME and "heading /odom" in run.source
    ev = evaluate(run, result.path, scenario.implement)
    assert max_metric_difference(ev.metrics, result.metrics, 1) < 1e-6  # pyproj's round trip: ~1e-9 m
    assert any("direction of the track" in w for w in auto.warnings)
    ev = evaluate(auto, result.path, scenario.implement)
    # the track's direction is the heading's but where the steering moves: 0.1 mm on the peak
    assert max_metric_difference(ev.metrics, result.metrics, 1) < 5e-4


def test_the_bag_carries_every_message_definition(rear_run, bag):
    _, result = rear_run
    with AnyReader([bag[1]]) as reader:  # no typestore given: the bag's own definitions only
        kinds = {c.topic: c.msgtype for c in reader.connections}
        assert kinds == {"/odom": "nav_msgs/msg/Odometry", "/fix": "sensor_msgs/msg/NavSatFix",
                         "/steering/measured": ACKERMANN_DRIVE_STAMPED, "/cmd_ackermann": ACKERMANN_DRIVE_STAMPED,
                         "/offset_tracking/tracking_error": TRACKING_ERROR}
        errors = [c for c in reader.connections if c.msgtype == TRACKING_ERROR]
        assert "float64 implement_error" in errors[0].msgdef.data
        ackermann = next(c for c in reader.connections if c.msgtype == ACKERMANN_DRIVE_STAMPED)
        assert "float32 steering_angle" in ackermann.msgdef.data
        got = [reader.deserialize(raw, conn.msgtype) for conn, _, raw in reader.messages(connections=errors)]
    np.testing.assert_array_equal([m.implement_error for m in got], result.log["implement_error"])
    np.testing.assert_array_equal([m.implement_arc_length for m in got], result.log["implement_s"])
    assert [m.status for m in got] == list(result.log["status"])


def test_a_storage_file_is_read_through_its_folder_and_a_lone_one_is_refused(bag, tmp_path):
    storage, folder = bag
    file = next(folder.glob("*.db3" if storage == "sqlite3" else "*.mcap"))
    assert len(read_log(file)) == len(read_log(folder))
    lone = tmp_path / file.name
    shutil.copy(file, lone)
    with pytest.raises(ValueError, match="metadata.yaml.*reindex"):
        read_log(lone)


def test_write_bag_of_a_logged_run_round_trips(tmp_path):
    t = np.arange(50) * 0.1
    run = LoggedRun(t, np.cos(t), np.sin(t), t + math.pi / 2, steering=0.01 * t, speed=np.full(50, 0.5),
                    start_time=100.0)
    run.steering[10] = math.nan  # a missing sample is not written, and comes back interpolated
    write_bag(tmp_path / "b", run, storage="mcap")
    back = read_log(tmp_path / "b")
    np.testing.assert_allclose(back.x, run.x, atol=1e-15)
    np.testing.assert_allclose(np.cos(back.heading - run.heading), 1.0, atol=1e-15)
    np.testing.assert_allclose(back.steering, 0.01 * t, rtol=1e-6)
    assert np.isnan(back.steering_command).all()
    with pytest.raises(ValueError, match="storage must be"):
        write_bag(tmp_path / "c", run, storage="rosbag1")
    with pytest.raises(FileExistsError, match="exists already"):
        write_bag(tmp_path / "b", run)


# ---- bags from elsewhere: topic choice, merging, errors -----------------------------------------


def write_custom_bag(folder, messages):
    """messages: list of (topic, msgtype, time s, message)."""
    store = typestore()
    with Writer(folder, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        connections = {}
        for topic, msgtype, t, msg in messages:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(connections[topic], int(round(t * 1e9)), store.serialize_cdr(msg, msgtype))
    return folder


def pose_stamped(t, x, y, yaw, stamped=True):
    T = typestore().types
    sec, nsec = (int(t), int(round((t % 1) * 1e9))) if stamped else (0, 0)
    qx, qy, qz, qw = quaternion_from_yaw(yaw)
    return T["geometry_msgs/msg/PoseStamped"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id="map"),
        pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                                         orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw)))


def float64(value):
    return typestore().types["std_msgs/msg/Float64"](data=value)


def test_signals_on_other_topics_are_interpolated_onto_the_pose_times(tmp_path):
    poses = [("/pose", "geometry_msgs/msg/PoseStamped", 10 + 0.1 * k, pose_stamped(10 + 0.1 * k, 0.1 * k, 0.0, 0.0))
             for k in range(30)]
    # a linear steering signal published between the poses, without a header (bag times)
    steer = [("/steering_angle", "std_msgs/msg/Float64", 10.05 + 0.1 * k, float64(0.2 + 0.01 * (0.05 + 0.1 * k)))
             for k in range(25)]
    run = read_bag(write_custom_bag(tmp_path / "b", sorted(poses + steer, key=lambda m: m[2])))
    assert "pose /pose" in run.source and "steering /steering_angle" in run.source
    inside = (run.t >= 0.05) & (run.t <= 0.05 + 0.1 * 24)
    np.testing.assert_allclose(run.steering[inside], 0.2 + 0.01 * run.t[inside], atol=1e-12)
    assert np.isnan(run.steering[~inside]).all() and (~inside).sum() == 6  # t = 0 and 2.5 … 2.9 s
    assert any("outside the span of /steering_angle" in w for w in run.warnings)
    assert any("receive times" in w for w in run.warnings)  # the Float64 has no header: one clock for all
    np.testing.assert_allclose(run.speed, 1.0, rtol=1e-9)  # no speed topic: along the track
    assert any("speed" in w for w in run.warnings)


def test_ambiguous_or_wrong_topics_are_refused_naming_them(tmp_path):
    msgs = [(topic, "geometry_msgs/msg/PoseStamped", 0.1 * k, pose_stamped(0.1 * k, 0.1 * k, 0.0, 0.0))
            for k in range(5) for topic in ("/a/pose", "/b/pose")]
    folder = write_custom_bag(tmp_path / "b", msgs)
    with pytest.raises(ValueError, match=r"several topics could be the pose \(/a/pose, /b/pose\).*topics="):
        read_log(folder)
    assert "pose /b/pose" in read_log(folder, topics={"pose": "/b/pose"}).source
    with pytest.raises(ValueError, match=r"no topic '/c' \(given for pose\); the bag has: /a/pose"):
        read_log(folder, topics={"pose": "/c"})
    with pytest.raises(ValueError, match="unknown role"):
        read_log(folder, topics={"yaw": "/a/pose"})
    empty = write_custom_bag(tmp_path / "e", [("/x", "std_msgs/msg/Float64", 0.0, float64(1.0))])
    with pytest.raises(ValueError, match=r"no pose topic.*the bag has: /x \(std_msgs/msg/Float64\)"):
        read_log(empty)
    with pytest.raises(ValueError, match="is a std_msgs/msg/Float64, which cannot give the pose"):
        read_log(empty, topics={"pose": "/x"})


def test_a_command_topic_is_not_taken_for_the_measured_steering(rear_run, tmp_path):
    _, result = rear_run
    run = result.logged_run()
    run.steering = np.full(len(run), math.nan)
    run.speed = np.full(len(run), math.nan)
    write_bag(tmp_path / "b", run)  # only /odom and /cmd_ackermann
    back = read_log(tmp_path / "b")
    assert np.isnan(back.steering).all()
    assert any("only command topics (/cmd_ackermann)" in w for w in back.warnings)
    np.testing.assert_allclose(back.steering_command, result.log["steering_command"], rtol=1e-7, atol=1e-9)
    forced = read_log(tmp_path / "b", topics={"steering": "/cmd_ackermann"})
    np.testing.assert_allclose(forced.steering, result.log["steering_command"], rtol=1e-7, atol=1e-9)


def header(t, frame_id="map"):
    T = typestore().types
    sec, nsec = int(t), int(round((t % 1) * 1e9))
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame_id)


def navsatfix(t, lat, lon, status=0):
    T = typestore().types
    msg = T["sensor_msgs/msg/NavSatFix"](
        header=header(t, "gps"), status=T["sensor_msgs/msg/NavSatStatus"](status=status, service=1),
        latitude=float(lat), longitude=float(lon), altitude=0.0, position_covariance=np.zeros(9),
        position_covariance_type=0)
    return ("/gps/fix", "sensor_msgs/msg/NavSatFix", t, msg)


def imu(t, yaw):
    """An Imu message of ENU yaw ``yaw`` (rad); NaN: an unset orientation (all-zero quaternion)."""
    T = typestore().types
    qx, qy, qz, qw = (0.0, 0.0, 0.0, 0.0) if math.isnan(yaw) else quaternion_from_yaw(yaw)
    vector = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    msg = T["sensor_msgs/msg/Imu"](header=header(t, "imu"),
                                   orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
                                   orientation_covariance=np.zeros(9), angular_velocity=vector,
                                   angular_velocity_covariance=np.zeros(9), linear_acceleration=vector,
                                   linear_acceleration_covariance=np.zeros(9))
    return ("/imu/data", "sensor_msgs/msg/Imu", t, msg)


def test_navsatfix_without_fix_is_dropped(tmp_path):
    msgs = [navsatfix(float(k), *FRAME.to_geographic(0.5 * k, 0.0), status=-1 if k == 7 else 0) for k in range(20)]
    run = read_log(write_custom_bag(tmp_path / "b", msgs), frame=FRAME)
    assert len(run) == 19 and 7.0 not in run.t
    np.testing.assert_allclose(run.x, [0.5 * k for k in range(20) if k != 7], atol=1e-9)
    np.testing.assert_allclose(run.heading, 0.0, atol=1e-8)  # from the track: due east
    assert any("without a fix dropped" in w for w in run.warnings)


# ---- headings: unset orientations, grid convergence, track headings ----------------------------


def test_one_unset_orientation_leaves_only_its_own_sample_without_a_heading(tmp_path):
    # a circle of radius 5 m at 1 rad/s: the heading crosses ±π twice, so it must be unwrapped
    t = 0.1 * np.arange(80)
    yaw = t + math.pi / 2
    msgs = [("/pose", "geometry_msgs/msg/PoseStamped", 10 + tk,
             pose_stamped(10 + tk, 5 * math.cos(tk), 5 * math.sin(tk), yk)) for tk, yk in zip(t, yaw)]
    T = typestore().types
    msgs[12][3].pose.orientation = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=0.0)  # unset
    run = read_log(write_custom_bag(tmp_path / "b", msgs))
    assert np.isnan(run.heading[12]) and np.isfinite(np.delete(run.heading, 12)).all()
    np.testing.assert_allclose(np.delete(run.heading, 12), np.delete(yaw, 12), atol=1e-12)  # unwrapped
    assert any("unset (all-zero) orientation" in w and "sample 12 (t = 1.2 s)" in w for w in run.warnings)
    path = Path.from_primitives([straight(1.0, "L")])
    ev = evaluate(run, path, Implement(-1.0))
    assert int(np.isfinite(ev.log["implement_error"]).sum()) == 79
    assert any("1 sample(s) without a finite pose" in w for w in ev.warnings)


def test_an_imu_message_with_an_unset_orientation_is_interpolated_across_and_named(tmp_path):
    fixes = [navsatfix(0.1 * k, *FRAME.to_geographic(0.1 * k, 0.0)) for k in range(20)]
    yaws = [imu(0.1 * k + 0.05, math.nan if k == 5 else 0.01 * k) for k in range(19)]
    run = read_log(write_custom_bag(tmp_path / "b", sorted(fixes + yaws, key=lambda m: m[2])), frame=FRAME)
    inside = (run.t > 0.05) & (run.t < 1.85)
    assert np.isfinite(run.heading[inside]).all()
    gamma = math.radians(FRAME.convergence(*FRAME.to_geographic(2.0, 0.0)))  # 3e-7 rad, 2 m east of the origin
    np.testing.assert_allclose(run.heading[inside], 0.1 * (run.t[inside] - 0.05), atol=1e-9 + abs(gamma))
    assert any("1 message(s) of /imu/data without a heading" in w and "message 5 (t = 0.55 s)" in w
               for w in run.warnings)


def test_an_imu_heading_beside_navsatfix_is_converted_to_the_utm_grid(tmp_path):
    lat0, lon0 = 60.0, 29.9  # UTM zone 35 (central meridian 27° E), 0.1° from its eastern edge
    frame = LocalFrame.around(lat0, lon0, "utm")
    gamma = math.radians(frame.convergence(lat0, lon0))
    assert frame.crs == "EPSG:32635" and math.degrees(gamma) > 1.0  # 2.512°: the uncorrected heading is off
    n = 30
    lat = lat0 + 1e-5 * np.arange(n)  # due north, 1.1 m apart
    fixes = [navsatfix(0.1 * k, lat[k], lon0) for k in range(n)]
    yaws = [imu(0.1 * k, math.pi / 2) for k in range(n)]  # true north in ENU
    poses = [("/pose", "geometry_msgs/msg/PoseStamped", 0.1 * k, pose_stamped(0.1 * k, 0.0, 0.0, math.pi / 2))
             for k in range(n)]
    folder = write_custom_bag(tmp_path / "b", sorted(fixes + yaws + poses, key=lambda m: m[2]))
    run = read_log(folder, topics={"pose": "/gps/fix", "heading": "/imu/data"}, frame=frame)
    grid = heading_from_track(run.x, run.y)  # the track's direction in the grid, from the projected fixes
    assert abs(grid[n // 2] - (math.pi / 2 + gamma)) < 1e-6  # grid north is west of the meridian here
    np.testing.assert_allclose(run.heading[1:-1], grid[1:-1], atol=1e-6)
    # a heading from a pose topic is in its local frame already: not changed
    local = read_log(folder, topics={"pose": "/gps/fix", "heading": "/pose"}, frame=frame)
    np.testing.assert_allclose(local.heading, math.pi / 2, atol=1e-12)


def test_a_heading_from_too_short_or_a_stationary_navsatfix_track_names_the_bag(tmp_path):
    one = write_custom_bag(tmp_path / "one", [navsatfix(0.0, 45.7597, 3.1106)])
    with pytest.raises(ValueError, match=r"one.*no heading logged, and .*at least two positions \(1 position"):
        read_log(one)
    still = write_custom_bag(tmp_path / "still", [navsatfix(0.1 * k, 45.7597, 3.1106) for k in range(5)])
    with pytest.raises(ValueError, match=r"still.*no heading logged, and .*never moves"):
        read_log(still)


def test_write_bag_yaw_rate_skips_a_sample_without_heading(tmp_path):
    t = 0.1 * np.arange(20)
    run = LoggedRun(t, t, np.zeros(20), 3.0 + 0.2 * t)  # 0.2 rad/s, crossing π
    run.heading[8] = math.nan
    write_bag(tmp_path / "b", run)
    with AnyReader([tmp_path / "b"], default_typestore=typestore()) as reader:
        odom = [reader.deserialize(raw, conn.msgtype) for conn, _, raw in reader.messages()
                if conn.msgtype == "nav_msgs/msg/Odometry"]
    assert len(odom) == 19  # the sample without a heading has no pose
    np.testing.assert_allclose([m.twist.twist.angular.z for m in odom], 0.2, rtol=1e-9)
