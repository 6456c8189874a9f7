"""The tracking node and the simulated robot in a live ROS 2 graph: two processes on loopback, a
private ROS domain verified empty, logs in tmp; every wait bounded, every process stopped at the
end whatever happened (its process group, and it dies with this process: PR_SET_PDEATHSIG).

The robot lock-steps the clock (docs/ros2.md), so a run over DDS is the simulator's, step for
step: the numbers are compared with the in-process ``simulate`` of the same scenario.
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path as FilePath

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy", reason="the ROS 2 Python wheels (the 'ros' extra, Linux x86_64 only) "
                                            "are not installed")

from offset_tracking.field.ros_pair import (IN_PROCESS_ARGS, PARENT_PID_VARIABLE, NodeProcess,  # noqa: E402
                                            clean_shared_memory, free_domain, node_command, ros_environment)
from offset_tracking.field.node_params import path_from_points  # noqa: E402
from offset_tracking.io.paths import save_path_csv  # noqa: E402
from offset_tracking.scenario import load_scenario  # noqa: E402
from offset_tracking.simulation import simulate  # noqa: E402

START = 1000.0  # s: the robot's sim time at the start (a whole number of control periods)
ORIGIN = (45.76, 3.11)  # the robot's local frame, for NavSatFix
STARTUP = 20.0  # s: the longest a node may take to be ready (it takes about 1 s)

# `make test` runs the suite on two processes, file by file (pytest-xdist, --dist loadfile): this
# module's tests run in one process, one ROS graph at a time.


# ---- processes ------------------------------------------------------------------------------


@pytest.fixture(scope="module", autouse=True)
def compiled_kernels():
    """The path's, the estimator's and the preview laws' Numba kernels compiled (on a fresh clone,
    15–25 s) in this process, into their disk cache, before any node starts: a node then loads
    them in about a second, well within STARTUP."""
    from offset_tracking.controllers import kernels as controller_kernels
    from offset_tracking.estimation import kernels as estimation_kernels
    from offset_tracking.geometry import kernels as geometry_kernels

    geometry_kernels.warm_up()
    estimation_kernels.warm_up()
    controller_kernels.warm_up()


@pytest.fixture(scope="module")
def ros_domain():
    """A ROS domain id nobody on this machine uses (checked), for this module's tests; this
    process's own participants (the listener) on loopback only."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # read when a participant is created
        yield free_domain()


class Listener:
    """A node in this process (its own context, on the test's domain, spun by a thread) that keeps
    every message of some topics."""

    def __init__(self, domain: int, topics: dict) -> None:
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.signals import SignalHandlerOptions

        self.ctx = Context()
        rclpy.init(args=IN_PROCESS_ARGS, context=self.ctx, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node("listener", context=self.ctx)
        self.messages: dict[str, list] = {topic: [] for topic in topics}
        for topic, (kind, qos) in topics.items():
            self.node.create_subscription(kind, topic, self.messages[topic].append, qos)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self._running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while self._running and self.ctx.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def wait_matched(self, timeout: float) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if all(self.node.count_publishers(topic) > 0 for topic in self.messages):
                return
            time.sleep(0.05)
        missing = [t for t in self.messages if not self.node.count_publishers(t)]
        raise AssertionError(f"listener: no publisher on {missing}")

    def close(self) -> None:
        self._running = False
        self.thread.join(5)
        self.node.destroy_node()
        self.ctx.try_shutdown()


class Graph:
    """Starts the tracking node and the simulated robot on the test's domain; stops them all."""

    def __init__(self, domain: int, folder: FilePath) -> None:
        self.folder = folder
        self.env = ros_environment(domain, folder / "ros_log")
        self.procs: list[NodeProcess] = []
        self.started = time.time()

    def node(self, name: str = "node", ready: bool = True, **params) -> NodeProcess:
        params = {"use_sim_time": True, "print_events": True, "pose_reliability": "reliable",
                  "heading_reliability": "reliable", "steering_reliability": "reliable", "markers_period": 5.0,
                  **params}
        proc = NodeProcess(name, node_command("tracking", **params), self.env, self.folder)
        self.procs.append(proc)
        if ready:
            proc.wait_event("ready", STARTUP)
        return proc

    def robot(self, **params) -> NodeProcess:
        params = {"print_events": True, "start_time": START, "origin_latitude": ORIGIN[0],
                  "origin_longitude": ORIGIN[1], "log_file": str(self.folder / "robot.csv"), **params}
        proc = NodeProcess("robot", node_command("robot", **params), self.env, self.folder)
        self.procs.append(proc)
        return proc

    def result(self, robot: NodeProcess, timeout: float) -> dict:
        result = robot.wait_event("result", timeout)
        assert robot.wait_exit(10) == 0, robot.tail()
        return result

    def log(self) -> dict[str, np.ndarray]:
        with open(self.folder / "robot.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        return {k: np.array([r[k] for r in rows], dtype=object if k == "status" else float) for k in rows[0]}

    def close(self) -> None:
        killed = [p.stop() is None for p in reversed(self.procs)]
        if any(killed):
            clean_shared_memory(self.started)


@pytest.fixture
def graph(ros_domain, tmp_path):
    g = Graph(ros_domain, tmp_path)
    yield g
    g.close()


@pytest.fixture(scope="module")
def reference():
    """The in-process simulation of a scenario (cached)."""
    cache = {}

    def get(name: str):
        if name not in cache:
            cache[name] = simulate(load_scenario(name))
        return cache[name]
    return get


def _report(label: str, dds: dict, ref) -> tuple[float, float]:
    peak = abs(dds["max_abs"] - ref.metrics["all"]["max_abs"])
    median = abs(dds["median_abs"] - ref.metrics["all"]["median_abs"])
    print(f"\n{label}: peak / median |e_I| over DDS {dds['max_abs']:.6f} / {dds['median_abs']:.6f} m, in process "
          f"{ref.metrics['all']['max_abs']:.6f} / {ref.metrics['all']['median_abs']:.6f} m (differences "
          f"{peak:.2e} / {median:.2e} m); {dds['ticks']} ticks, {dds['sim_time']:.1f} s of sim time in "
          f"{dds['wall_time']:.1f} s ({dds['speed_up']:.1f}x), {dds['missing_commands']} command(s) missing")
    return peak, median


# ---- the tests ------------------------------------------------------------------------------


def test_closed_loop_over_dds_is_the_simulation_on_the_ideal_plant(graph, reference):
    """path1_rear, Odometry and JointState in, TwistStamped out, the path from the scenario: the
    implement error's peak and median equal the in-process simulation's (within 2 mm; in fact to
    float round-off), the node waits for the first /clock and its first tick is the robot's start."""
    node = graph.node(scenario="path1_rear", path_source="scenario")
    result = graph.result(graph.robot(scenario="path1_rear"), 120)
    ref = reference("path1_rear")
    peak, median = _report("path1_rear (ideal plant)", result, ref)
    assert result["termination"] == "end" and result["ticks"] == len(ref.log["t"])
    assert peak < 2e-3 and median < 2e-3
    assert result["missing_commands"] == 0
    first = node.wait_event("drive", 5)
    assert first["t"] == START  # no tick at now() = 0 before the first /clock, none with a 1000 s gap
    assert node.wait_event("pickup", 5)["s"] == pytest.approx(2.0, abs=1e-9)  # O 2 m ahead of the implement


def test_closed_loop_over_dds_on_the_field_plant_with_navsatfix_and_imu(graph, reference):
    """path1_rear_field (hydraulic steering with dead time, RTK GNSS 10 Hz on a 2 m mast with
    latency and dropouts, an IMU, grass with patches on a slope), NavSatFix + Imu (heading) + the
    IMU's attitude in, the scenario's estimator in the node, the path from the robot's
    nav_msgs/Path topic (transient local): peak and median within 1 cm of the in-process
    simulation, and within 1e-6 m of it on the path the node fitted from the topic."""
    graph.node(scenario="path1_rear_field", path_source="topic", pose_type="navsatfix",
               origin_latitude=ORIGIN[0], origin_longitude=ORIGIN[1], attitude_topic="/imu/attitude")
    result = graph.result(graph.robot(scenario="path1_rear_field"), 120)
    ref = reference("path1_rear_field")
    peak, median = _report("path1_rear_field (field plant, NavSatFix + Imu, path from the topic)", result, ref)
    assert result["termination"] == "end"
    assert peak < 0.01 and median < 0.01
    scenario = load_scenario("path1_rear_field")  # in process on the path the node had: the robot's poses, refitted
    path = scenario.build_path()
    samples = path.sample(np.append(np.arange(0.0, path.length, 0.1), path.length))
    refit, _ = path_from_points(np.column_stack([samples["x"], samples["y"]]))
    same_path = simulate(scenario.build(path=refit))
    peak, median = _report("  ... in process on the node's refitted path", result, same_path)
    assert peak < 1e-6 and median < 1e-6  # lock step: the simulator's run, estimator included


def test_the_tracking_nodes_outputs(graph, ros_domain):
    """What the node publishes, read by a listener: the steering angle (Float64) and the twist of
    every tick, the tracking error (Vector3Stamped: e_I, e_O, heading error; equal to the robot's
    true errors on the ideal plant), diagnostics, status and the RViz markers."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from geometry_msgs.msg import TwistStamped, Vector3Stamped
    from std_msgs.msg import Float64, String
    from visualization_msgs.msg import MarkerArray

    from offset_tracking.field.ros_support import LATCHED, RELIABLE

    topics = {"/offset_tracking/tracking_error": (Vector3Stamped, RELIABLE), "/steering/command": (Float64, RELIABLE),
              "/cmd_vel": (TwistStamped, RELIABLE), "/diagnostics": (DiagnosticArray, RELIABLE),
              "/offset_tracking/status": (String, RELIABLE), "/offset_tracking/markers": (MarkerArray, LATCHED)}
    listener = Listener(ros_domain, topics)
    try:
        graph.node(scenario="path1_rear", path_source="scenario", markers_period=1.0)
        listener.wait_matched(STARTUP)
        result = graph.result(graph.robot(scenario="path1_rear", max_time=6.0), 60)
        time.sleep(0.5)  # the last messages on their way
    finally:
        listener.close()
    got, log = listener.messages, graph.log()
    ticks = result["ticks"]
    # the listener may have missed the first messages (its publishers matched before the node's
    # writers matched it: up to 43 of 121 ticks on a loaded machine); reliable and in order from then on
    enough = ticks // 2
    tick_of = {round(t * 20): k for k, t in enumerate(log["t"])}
    errors = got["/offset_tracking/tracking_error"]
    assert len(errors) >= enough
    for err in errors:  # ideal sensors: what the node saw is the truth
        k = tick_of[round((err.header.stamp.sec - START + err.header.stamp.nanosec * 1e-9) * 20)]
        assert err.header.frame_id == "map"
        assert err.vector.x == pytest.approx(log["implement_error"][k], abs=1e-12)
        assert err.vector.y == pytest.approx(log["lateral_error"][k], abs=1e-12)
        assert err.vector.z == pytest.approx(log["heading_error"][k], abs=1e-12)
    steering = [m.data for m in got["/steering/command"]]
    assert enough <= len(steering) <= ticks
    assert steering == pytest.approx(list(log["steering_command"][ticks - len(steering):]), abs=1e-15)
    twists = got["/cmd_vel"]
    assert len(twists) >= enough
    for m in twists:  # ros2_control's body twist: ω = v tan δ / L
        k = tick_of[round((m.header.stamp.sec - START + m.header.stamp.nanosec * 1e-9) * 20)]
        assert m.twist.linear.x == 1.0 and m.header.frame_id == "base_link"
        assert m.twist.angular.z == pytest.approx(math.tan(log["steering_command"][k]) / 1.5, rel=1e-12)
    assert got["/offset_tracking/status"][0].data == "ok: driving"
    diagnostics = got["/diagnostics"]
    assert len(diagnostics) >= 4  # 1 Hz of sim time
    last = diagnostics[-1].status[0]
    values = {kv.key: kv.value for kv in last.values}
    assert last.level == DiagnosticStatus.OK and last.name == "offset_tracking: path following"
    assert values["status"] == "ok" and values["stopped"] == "False" and values["law"] == "optimal_predictive"
    assert float(values["pose_rate_hz"]) == pytest.approx(20.0, abs=1.5) and float(values["pose_age_s"]) < 0.051
    markers = {m.ns: m for m in got["/offset_tracking/markers"][-1].markers}
    assert set(markers) == {"path", "implement_track", "implement"}
    path, track = markers["path"], markers["implement_track"]
    assert len(path.points) == 582 and path.header.frame_id == "map"  # every 0.1 m of 58 m, and the end
    assert path.pose.orientation.w == 1.0 and path.color.a == 1.0 and path.scale.x > 0
    assert len(track.points) >= 90  # 5 m or more of the implement's track, every 5 cm


@pytest.mark.parametrize("name", ["path1_towed", "path1_sideshift"])
def test_a_moving_implements_topics_over_dds(graph, reference, ros_domain, name):
    """A towed implement (the hitch angle in on /hitch_angle) and a side-shift (its position in on
    /shift/measured, the command out on /shift/command, lock-stepped with the drive command): the
    run over DDS is the in-process simulation's, the implement's own column included (the hitch
    angle, the shift's position and command to 1e-9), and what the node published on
    /shift/command is the command the robot applied."""
    from std_msgs.msg import Float64

    from offset_tracking.field.ros_support import RELIABLE

    shift = name.endswith("sideshift")
    listener = Listener(ros_domain, {"/shift/command": (Float64, RELIABLE)}) if shift else None
    try:
        node = graph.node(scenario=name, path_source="scenario", exact_measurements=True)  # the ideal plant
        if listener is not None:
            listener.wait_matched(STARTUP)
        result = graph.result(graph.robot(scenario=name), 120)
        time.sleep(0.3 if shift else 0.0)  # the last messages on their way
    finally:
        if listener is not None:
            listener.close()
    ref = reference(name)
    peak, median = _report(f"{name} (ideal plant, moving implement)", result, ref)
    assert result["termination"] == "end" and result["ticks"] == len(ref.log["t"])
    assert result["missing_commands"] == 0
    assert peak < 1e-6 and median < 1e-6
    log = graph.log()
    n = len(ref.log["t"])
    column = "shift_position" if shift else "hitch_angle"
    assert np.abs(ref.log[column]).max() > (2e-3 if shift else 0.2)  # the implement really moves
    np.testing.assert_allclose(log[column][:n], ref.log[column], atol=1e-9)
    if shift:
        np.testing.assert_allclose(log["shift_command"][:n], ref.log["shift_command"], atol=1e-9)
        sent = [m.data for m in listener.messages["/shift/command"]]
        # the listener may miss some (its first ones, or a few under load: its queue is bounded), so
        # what it read must be the applied commands in their order, with gaps, not a shifted copy
        assert len(sent) >= n // 2
        applied, i = list(ref.log["shift_command"]), 0
        for value in sent:
            while i < n and abs(applied[i] - value) > 1e-12:
                i += 1
            assert i < n, f"a /shift/command value ({value}) the robot did not apply in that order"
            i += 1


def test_watchdog_stops_on_silence_holds_the_steering_and_resumes(graph, tmp_path):
    """The pose goes silent for 1.5 s: the robot is stopped within 0.5 s (zero speed, the steering
    angle held on the Float64 output) and drives again when the pose comes back; a NaN pose is
    refused (one tick stopped) and the node keeps running. The path comes from a file parameter."""
    scenario = load_scenario("path1_rear")
    save_path_csv(scenario.build_path(), tmp_path / "path1.csv")
    node = graph.node(scenario="path1_rear", path_file=str(tmp_path / "path1.csv"))
    outage, length, nan_at = 4.0, 1.5, 9.0
    graph.result(graph.robot(scenario="path1_rear", max_time=12.0, pose_outage_start=outage,
                             pose_outage_duration=length, nonfinite_pose_at=nan_at), 120)
    log = graph.log()
    t, speed, steer = log["t"], log["speed_command"], log["steering_command"]
    stopped = speed == 0.0
    first_stop = t[np.argmax(stopped)]
    assert not stopped[t < outage].any() and outage < first_stop <= outage + 0.5 + 1e-9
    in_stop = (t >= first_stop) & (t < outage + length)
    assert stopped[in_stop].all()
    last_driving = steer[t < first_stop][-1]
    assert np.all(steer[in_stop] == last_driving)  # held, not centred (the Float64 steering command)
    assert np.ptp(log["x"][in_stop]) == 0.0 and np.ptp(log["y"][in_stop]) == 0.0  # the robot stands
    resumed = t[(t >= outage + length) & ~stopped][0]
    assert resumed <= outage + length + 0.05 + 1e-9
    nan_stops = t[(t >= nan_at) & stopped]
    assert len(nan_stops) == 1 and nan_stops[0] == pytest.approx(nan_at)  # one tick, then it drives
    assert not stopped[(t > nan_at + 0.01)].any()
    stops = node.named("stop")
    assert [e["status"] for e in stops] == ["stale_input", "invalid_input"]
    assert "pose: stale" in stops[0]["reason"] and "non-finite pose" in stops[1]["reason"]
    assert stops[0]["steering"] == pytest.approx(last_driving, abs=1e-12)
    assert node.p.poll() is None  # still running
    assert node.stop(signal.SIGINT) == 0, node.tail()  # SIGINT ends it cleanly


def test_a_restarted_tracking_node_picks_the_path_up_where_the_robot_is(graph, reference):
    """uturn_rear: the node is stopped (SIGTERM) on the return row, 10 m from the outbound one, and
    a new one started; it gets the path from the latched topic, picks it up at the robot's own
    foot point (not on the parallel pass, not at the start), and the run ends as it should."""
    node = graph.node(scenario="uturn_rear", path_source="topic")
    robot = graph.robot(scenario="uturn_rear")
    robot.wait_event("progress", 120, where=lambda e: e["t"] >= 35.0)
    assert node.stop(signal.SIGTERM) == 0, node.tail()  # SIGTERM ends it cleanly too
    again = graph.node("node_again", scenario="uturn_rear", path_source="topic")
    pickup = again.wait_event("pickup", 30)
    result = graph.result(robot, 120)
    log = graph.log()
    k = int(np.argmin(np.abs(log["t"] - (pickup["t"] - START))))
    print(f"\nrestart: picked up at s = {pickup['s']:.3f} m (robot at {log['s'][k]:.3f} m), implement at "
          f"{pickup['implement_s']:.3f} m (robot's {log['implement_s'][k]:.3f} m); peak |e_I| "
          f"{result['max_abs']:.4f} m "
          f"(without a restart {reference('uturn_rear').metrics['all']['max_abs']:.4f} m)")
    assert pickup["s"] > 34.7  # the return row (the outbound one ends at 15 m)
    assert pickup["s"] == pytest.approx(log["s"][k], abs=0.05)
    assert pickup["implement_s"] == pytest.approx(log["implement_s"][k], abs=0.05)
    assert result["termination"] == "end"
    assert result["max_abs"] < reference("uturn_rear").metrics["all"]["max_abs"] + 0.02
    assert again.stop(signal.SIGINT) == 0, again.tail()


def test_pose_to_command_latency_at_real_time(graph):
    """A benchmark figure, printed, not asserted: odometry published → the command stamped with
    its time received, in the robot's process, with the clock at real time (10 s)."""
    graph.node(scenario="path1_rear", path_source="scenario", pose_reliability="best_effort",
               steering_reliability="best_effort")
    result = graph.result(graph.robot(scenario="path1_rear", mode="realtime", max_time=10.0), 60)
    print(f"\npose -> command latency at 1x: median {result['latency_ms_median']:.2f} ms, p99 "
          f"{result['latency_ms_p99']:.2f} ms ({result['latency_samples']} samples)")
    assert result["latency_samples"] > 100  # of 200 ticks: the first ones may come before discovery


def test_parameters_come_from_a_yaml_file_and_mistakes_are_refused(graph, tmp_path):
    """A YAML parameter file is loaded; a typo, a value out of range, an integer for a double and a
    file for another node name are refused with status 2, each named."""
    files = {
        "good": "offset_tracking:\n  ros__parameters:\n    scenario: path1_rear\n    path_source: scenario\n"
                "    cruise_speed: 0.8\n",
        "typo": "offset_tracking:\n  ros__parameters:\n    path_source: scenario\n    scenario: path1_rear\n"
                "    cruise_sped: 0.8\n",
        "range": "/**:\n  ros__parameters:\n    path_source: scenario\n    scenario: path1_rear\n    wheelbase: 25.0\n",
        "integer": "offset_tracking:\n  ros__parameters:\n    path_source: scenario\n    scenario: path1_rear\n"
                   "    wheelbase: 2\n",
        "other": "tracker:\n  ros__parameters:\n    path_source: scenario\n",
    }
    procs = {}
    for name, text in files.items():
        (tmp_path / f"{name}.yaml").write_text(text)
        command = node_command("tracking", print_events=True) + ["--params-file", str(tmp_path / f"{name}.yaml")]
        procs[name] = NodeProcess(name, command, graph.env, tmp_path)
        graph.procs.append(procs[name])
    # five nodes start at once: on two cores (and a fresh virtual environment, no byte-code cache)
    # each may take up to five times a lone node's start (a CI run once took over 20 s)
    startup = STARTUP * len(procs)
    assert procs["good"].wait_event("ready", startup)["path_source"] == "scenario"
    expected = {"typo": "unknown parameter 'cruise_sped' (did you mean 'cruise_speed'?)",
                "range": "wheelbase out of range", "integer": "a double needs a decimal point",
                "other": "no parameters for node /offset_tracking"}
    for name, text in expected.items():
        assert procs[name].wait_exit(startup) == 2, procs[name].tail()
        assert text in procs[name].log.read_text(), procs[name].tail()
    assert procs["good"].stop(signal.SIGTERM) == 0


def test_a_node_dies_with_the_process_that_started_it(graph, tmp_path):
    """A test runner killed hard (SIGKILL: no clean-up of its own) leaves no node behind: the node
    asked for SIGTERM at its parent's death (PR_SET_PDEATHSIG) and ends cleanly on it."""
    out = tmp_path / "orphan.out"
    command = node_command("tracking", scenario="path1_rear", path_source="scenario", print_events=True)
    launcher = textwrap.dedent(f"""
        import os, subprocess, sys, time
        env = dict(os.environ, {PARENT_PID_VARIABLE}=str(os.getpid()))
        child = subprocess.Popen({command!r}, env=env, stdout=open({str(out)!r}, "w"), stderr=subprocess.STDOUT)
        print(child.pid, flush=True)
        time.sleep(120)
    """)
    parent = subprocess.Popen([sys.executable, "-c", launcher], env=graph.env, stdout=subprocess.PIPE, text=True,
                              start_new_session=True)
    try:
        child = int(parent.stdout.readline())
        end = time.monotonic() + STARTUP
        while '"ready"' not in (out.read_text() if out.exists() else "") and time.monotonic() < end:
            time.sleep(0.1)
        assert '"ready"' in out.read_text(), out.read_text()[-2000:]
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(5)
        end = time.monotonic() + 10
        while FilePath(f"/proc/{child}").exists() and time.monotonic() < end:
            time.sleep(0.1)
        assert not FilePath(f"/proc/{child}").exists(), "the node outlived its parent"
    finally:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(parent.pid, signal.SIGKILL)  # the node too, if it outlived its parent
        clean_shared_memory(graph.started)
