"""The tracking node (``offset-tracking-ros-node``, node name ``offset_tracking``): follow a path
with any law of the package on a ROS 2 robot. Topics, QoS, parameters and frames are in
``docs/ros2.md``; every decision is made by :class:`~.tracking_core.TrackingCore` (no ROS there).

Each tick of a timer at ``rate`` Hz on the node's clock (sim time with ``use_sim_time``: no tick
before the first ``/clock``) steps the core and publishes, in this order, the steering angle
(``std_msgs/Float64``), the drive command (``ackermann_msgs/AckermannDriveStamped`` when that
package is installed, else ``geometry_msgs/TwistStamped`` as ros2_control's steering controllers
take it: linear.x = v, angular.z = v tan δ / L), the tracking error
(``geometry_msgs/Vector3Stamped``), and now and then the diagnostics and markers.
"""

from __future__ import annotations

import math
import os
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState, NavSatFix, NavSatStatus
from std_msgs.msg import ColorRGBA, Float64, String
from visualization_msgs.msg import Marker, MarkerArray

from ..controllers import Status
from ..geometry.path import Path
from ..io.ros_messages import (ackermann_fields, euler_from_quaternion, heading_from_message, joint_position,
                               message_stamp_ns, path_points_from_message, pose_from_message, speed_from_message,
                               steering_from_message, twist_fields)
from .commands import LOCKSTEP_PROFILE
from .node_params import TRACKING_NODE_PARAMETERS, ParameterProblem, path_from_points, tracking_setup
from .ros_support import (LATCHED, RELIABLE, AckermannDriveStamped, Events, declare_parameters, drive_command_type,
                          event_callbacks, run_node, sensor_qos, stamp_msg)
from .tracking_core import DriveCommand

__all__ = ["TrackingNode", "main"]

_DEFAULT_TOPICS = {"odometry": "/odom", "navsatfix": "/fix", "joint_state": "/joint_states",
                   "float64": "/steering/measured", "ackermann": "/steering/measured",
                   "twist": "/cmd_vel", "ackermann_command": "/cmd_ackermann"}
_TRACK_STEP = 0.05  # m between two points of the implement's track marker
_LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN, "error": DiagnosticStatus.ERROR}


def _level(cmd: DriveCommand) -> bytes:
    if cmd.stopped:
        if cmd.status == Status.END_OF_PATH.value:
            return _LEVELS["ok"]
        serious = cmd.status in (Status.INVALID_INPUT.value, Status.LOST_PATH.value)
        return _LEVELS["error"] if serious else _LEVELS["warn"]
    return _LEVELS["ok"] if cmd.status == Status.OK.value else _LEVELS["warn"]


def _line_strip(ns: str, frame: str, rgba: tuple[float, float, float, float], width: float) -> Marker:
    m = Marker(ns=ns, id=0, type=Marker.LINE_STRIP, action=Marker.ADD)
    m.header.frame_id = frame
    m.pose.orientation.w = 1.0  # an all-zero quaternion is not a rotation
    m.scale.x = width  # a LINE_STRIP's width; the only scale it uses
    m.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])  # alpha 0 would draw nothing
    return m


class TrackingNode(Node):
    """The node: parameters, subscriptions, the timer and the publications (see the module
    docstring and ``docs/ros2.md``).

    Parameters
    ----------
    args : list of str
        The command line (for the ``--params-file`` check).
    """

    def __init__(self, args: list[str]) -> None:
        super().__init__("offset_tracking")
        v = declare_parameters(self, TRACKING_NODE_PARAMETERS, args)
        self.setup = tracking_setup(v)
        self.events = Events(v["print_events"])
        self.frame_id = v["frame_id"]
        self.header_stamps = v["stamp_source"] == "header"
        self.wheelbase = self.setup.controller.geometry.wheelbase
        command_type = drive_command_type(v["command_type"])
        if v["steering_type"] == "ackermann" and AckermannDriveStamped is None:
            raise ParameterProblem("steering_type 'ackermann' needs ackermann_msgs, which is not installed")
        self.command_type = command_type
        self.core = self.setup.core(self.setup.path) if self.setup.path is not None else None
        self._path_points: Any = None
        self._counts = {"pose": 0, "heading": 0, "steering": 0, "command": 0}
        self._count_start: float | None = None
        self._held: dict[str, Callable[[float], bool]] = {}  # readings without a stamp before the first /clock
        self._last_state: tuple[bool, str] | None = None
        self._last_diagnostics = -math.inf
        self._last_markers = -math.inf
        self._last_cmd: DriveCommand | None = None
        self._warned: set[str] = set()
        self._picked_up = False
        self._measured_steering = 0.0  # held while there is no path yet

        # ---- outputs
        command_topic = v["command_topic"] or _DEFAULT_TOPICS["ackermann_command" if command_type == "ackermann"
                                                              else "twist"]
        command_msg = AckermannDriveStamped if command_type == "ackermann" else TwistStamped
        self.command_pub = self.create_publisher(command_msg, command_topic, RELIABLE,
                                                 event_callbacks=event_callbacks(self, command_topic, True))
        self.steering_pub = self.create_publisher(Float64, v["steering_command_topic"], RELIABLE)
        implement = self.setup.controller.implement
        self.shift_pub = (self.create_publisher(Float64, v["shift_command_topic"], RELIABLE)
                          if implement.side_shift is not None else None)
        self.error_pub = self.create_publisher(Vector3Stamped, "~/tracking_error", RELIABLE)
        self.status_pub = self.create_publisher(String, "~/status", RELIABLE)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE)
        self.markers_pub = self.create_publisher(MarkerArray, "~/markers", LATCHED)
        self._path_marker = _line_strip("path", self.frame_id, (0.2, 0.6, 1.0, 1.0), 0.05)
        self._track_marker = _line_strip("implement_track", self.frame_id, (1.0, 0.5, 0.0, 1.0), 0.03)
        self._implement_marker = Marker(ns="implement", id=0, type=Marker.SPHERE, action=Marker.ADD)
        self._implement_marker.header.frame_id = self.frame_id
        self._implement_marker.pose.orientation.w = 1.0
        self._implement_marker.scale.x = self._implement_marker.scale.y = self._implement_marker.scale.z = 0.2

        # ---- inputs
        def subscribe(msg_type: Any, topic: str, callback: Any, reliability: str) -> None:
            self.create_subscription(msg_type, topic, callback, sensor_qos(reliability),
                                     event_callbacks=event_callbacks(self, topic))

        pose_topic = v["pose_topic"] or _DEFAULT_TOPICS[v["pose_type"]]
        if v["pose_type"] == "navsatfix":
            subscribe(NavSatFix, pose_topic, self._on_fix, v["pose_reliability"])
            heading_types = {"imu": Imu, "odometry": Odometry, "float64": Float64}
            self.true_heading = v["heading_type"] != "odometry"
            subscribe(heading_types[v["heading_type"]], v["heading_topic"], self._on_heading, v["heading_reliability"])
        else:
            subscribe(Odometry, pose_topic, self._on_odometry, v["pose_reliability"])
        if v["attitude_topic"]:
            subscribe(Imu, v["attitude_topic"], self._on_attitude, v["heading_reliability"])
        steering_types = {"joint_state": JointState, "float64": Float64, "ackermann": AckermannDriveStamped}
        self.steering_joint = v["steering_joint"]
        self.joint_state = v["steering_type"] == "joint_state"
        steering_topic = v["steering_topic"] or _DEFAULT_TOPICS[v["steering_type"]]
        subscribe(steering_types[v["steering_type"]], steering_topic, self._on_steering, v["steering_reliability"])
        if implement.towed is not None:  # an implement that moves: its own inputs (docs/implements.md)
            subscribe(Float64, v["hitch_angle_topic"], self._on_hitch_angle, v["steering_reliability"])
        if implement.side_shift is not None:
            subscribe(Float64, v["shift_topic"], self._on_shift, v["steering_reliability"])
        if v["path_source"] == "topic":
            self.create_subscription(PathMsg, v["path_topic"], self._on_path, LATCHED,
                                     event_callbacks=event_callbacks(self, v["path_topic"]))
        self.create_timer(1.0 / self.setup.rate, self._on_tick)  # created at now() = 0 with sim time: ticks
        # fall on whole periods of the clock
        if self.core is not None:
            self._path_loaded(v["path_source"])
        self.get_logger().info(
            f"following with {self.setup.controller.name} at {self.setup.cruise_speed:g} m/s, {self.setup.rate:g} Hz; "
            f"pose {pose_topic} ({v['pose_type']}), steering {steering_topic}; command {command_topic} "
            f"({command_type}) and {v['steering_command_topic']}")
        self.events("ready", command_topic=command_topic, command_type=command_type, pose_topic=pose_topic,
                    steering_topic=steering_topic, path_source=v["path_source"])

    # ---- helpers ------------------------------------------------------------------------------

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds / 1e9

    def _take(self, what: str, msg: Any, feed: Callable[[float], bool]) -> None:
        """``feed(t)`` a reading at its time: its header's stamp, or (``stamp_source`` arrival, or a
        message without a header: std_msgs/Float64) the node's clock when it arrives. One that
        arrives so before the first ``/clock`` (sim time still 0) is held, the latest of each
        kind, and fed at the first tick with that tick's time, so that it is not taken as
        (start time) seconds old."""
        ns = message_stamp_ns(msg) if self.header_stamps else None
        if ns is None:
            now = self._now()
            if now == 0.0:
                self._held[what] = feed
                return
            self._refused(feed(now), what)
        else:
            self._refused(feed(ns / 1e9), what)

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text)

    def _check_frame(self, msg: Any, topic: str) -> None:
        frame = msg.header.frame_id
        if frame and frame != self.frame_id:
            self._warn_once(f"frame {topic}", f"{topic} is in frame {frame!r}, taken to be the path's "
                            f"{self.frame_id!r} (there is no TF lookup)")

    def _refused(self, accepted: bool, what: str) -> None:
        if not accepted:
            self._warn_once(f"refused {what}", f"refused a non-finite {what}: stopping until a valid one comes")

    # ---- inputs -------------------------------------------------------------------------------

    def _on_odometry(self, msg: Odometry) -> None:
        self._counts["pose"] += 1
        if self.core is None:
            return
        self._check_frame(msg, "pose")
        pose, speed, core = pose_from_message(msg), speed_from_message(msg), self.core

        def feed(t: float) -> bool:
            accepted = core.on_pose(t, pose.x, pose.y, pose.heading)
            core.on_speed(t, speed)
            return accepted
        self._take("pose", msg, feed)

    def _on_fix(self, msg: NavSatFix) -> None:
        self._counts["pose"] += 1
        if self.core is None:
            return
        valid = msg.status.status >= NavSatStatus.STATUS_FIX
        lat, lon = (msg.latitude, msg.longitude) if valid else (math.nan, math.nan)
        core = self.core
        self._take("fix", msg, lambda t: core.on_fix(t, lat, lon))

    def _on_heading(self, msg: Any) -> None:
        self._counts["heading"] += 1
        if self.core is None:
            return
        core, heading, true_heading = self.core, heading_from_message(msg), self.true_heading
        self._take("heading", msg, lambda t: core.on_heading(t, heading, true_heading))
        if isinstance(msg, Imu) and not self.setup.values["attitude_topic"]:
            self._on_attitude(msg)

    def _on_attitude(self, msg: Imu) -> None:
        if self.core is not None:
            roll, pitch, _ = euler_from_quaternion(msg.orientation)
            if msg.orientation_covariance[0] == -1.0:  # REP 145: no orientation (a gyro-only Imu)
                roll = pitch = math.nan
            # the gyro's yaw rate where the message gives its variance (REP 145: -1 not given, 0 unknown)
            rate = float(msg.angular_velocity.z) if msg.angular_velocity_covariance[8] > 0 else math.nan
            core = self.core
            self._take("attitude", msg, lambda t: core.on_attitude(t, roll, pitch, rate) or True)

    def _on_steering(self, msg: Any) -> None:
        if self.joint_state:
            angle = joint_position(msg, self.steering_joint)
            if self.steering_joint not in msg.name:
                self._warn_once("joint", f"a JointState without joint {self.steering_joint!r} (ignored)")
                return
        else:
            angle = steering_from_message(msg)
        self._counts["steering"] += 1
        self._measured_steering = angle if math.isfinite(angle) else self._measured_steering
        if self.core is not None:
            core = self.core
            self._take("steering angle", msg, lambda t: core.on_steering(t, angle))

    def _on_hitch_angle(self, msg: Float64) -> None:
        if self.core is not None:
            core, angle = self.core, float(msg.data)
            self._take("hitch angle", msg, lambda t: core.on_hitch_angle(t, angle))

    def _on_shift(self, msg: Float64) -> None:
        if self.core is not None:
            core, shift = self.core, float(msg.data)
            self._take("shift position", msg, lambda t: core.on_shift(t, shift))

    def _on_path(self, msg: PathMsg) -> None:
        points = path_points_from_message(msg)
        if self._path_points is not None and points.shape == self._path_points.shape \
                and (points == self._path_points).all():
            return  # the same path again
        topic = self.setup.values["path_topic"]
        try:
            path, repairs = path_from_points(points, self.setup.values["path_noise"])
        except ValueError as exc:
            self.get_logger().error(f"refused the path on {topic}: {exc}")
            return
        for repair in repairs:
            self.get_logger().warning(f"path on {topic}: {repair}")
        self._check_frame(msg, "path")
        self._path_points = points
        if self.core is None:
            self.core = self.setup.core(path)
        else:
            self.core.set_path(path)
        self._picked_up = False
        self._track_marker.points = []
        self._path_loaded("topic")

    def _path_loaded(self, source: str) -> None:
        path: Path = self.core.path
        step = max(0.1, path.length / 5000.0)
        n = int(path.length / step) + 1
        samples = path.sample([min(k * step, path.length) for k in range(n)] + [path.length])
        self._path_marker.points = [Point(x=float(x), y=float(y)) for x, y in zip(samples["x"], samples["y"])]
        self._publish_markers()
        self.get_logger().info(f"path from the {source}: {path.length:.2f} m")
        self.events("path", source=source, length=path.length)

    # ---- the tick -----------------------------------------------------------------------------

    def _on_tick(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        if now_ns == 0:  # use_sim_time and no /clock yet
            return
        now = now_ns / 1e9
        for what, feed in self._held.items():  # readings without a stamp from before the first /clock
            self._refused(feed(now), what)
        self._held.clear()
        if self._count_start is None:
            self._count_start = now  # the first tick (with sim time, at the first /clock) starts the rates
        if self.core is None:
            cmd = DriveCommand(self._measured_steering, 0.0, Status.STALE_INPUT.value,
                               f"path: none received yet on {self.setup.values['path_topic']}", True)
        else:
            cmd = self.core.step(now)
        stamp = stamp_msg(now_ns)
        self.steering_pub.publish(Float64(data=float(cmd.steering_angle)))
        if self.shift_pub is not None and math.isfinite(cmd.shift):
            self.shift_pub.publish(Float64(data=float(cmd.shift)))
        if self.command_type == "ackermann":
            out = AckermannDriveStamped()
            for name, value in ackermann_fields(cmd.steering_angle, cmd.speed).items():
                setattr(out.drive, name, value)
        else:  # ros2_control's reference: the body twist (v = 0 cannot carry the held angle: docs/ros2.md)
            out = TwistStamped()
            out.twist.linear.x, out.twist.angular.z = twist_fields(cmd.speed, cmd.steering_angle, self.wheelbase)
        out.header.stamp, out.header.frame_id = stamp, "base_link"
        self.command_pub.publish(out)
        self._counts["command"] += 1
        if math.isfinite(cmd.implement_error):
            err = Vector3Stamped()
            err.header.stamp, err.header.frame_id = stamp, self.frame_id
            err.vector.x, err.vector.y, err.vector.z = cmd.implement_error, cmd.lateral_error, cmd.heading_error
            self.error_pub.publish(err)
        if not self._picked_up and self.core is not None and self.core.picked_up is not None:
            self._picked_up = True
            rear_s, implement_s = self.core.picked_up
            self.get_logger().info(f"picked the path up at s = {rear_s:.2f} m (implement at {implement_s:.2f} m)")
            self.events("pickup", t=now, s=rear_s, implement_s=implement_s)
        self._track(cmd, now)
        state = (cmd.stopped, cmd.status)
        changed = state != self._last_state
        if changed:
            self.status_pub.publish(String(data=f"{cmd.status}: {cmd.reason if cmd.stopped else 'driving'}"))
            if cmd.stopped:
                self.get_logger().warning(f"stopped: {cmd.status}: {cmd.reason}")
                self.events("stop", t=now, status=cmd.status, reason=cmd.reason, steering=cmd.steering_angle)
            else:
                self.get_logger().info(f"driving ({cmd.status})")
                self.events("drive", t=now, status=cmd.status)
            self._last_state = state
        self._last_cmd = cmd
        values = self.setup.values
        if changed or now - self._last_diagnostics >= values["diagnostics_period"] - 1e-9:
            self._publish_diagnostics(cmd, now, stamp)
        if now - self._last_markers >= values["markers_period"] - 1e-9:
            self._publish_markers()
            self._last_markers = now

    def _track(self, cmd: DriveCommand, now: float) -> None:
        """Extend the implement's track (from the pose the law used) and colour its marker."""
        if self.core is None or not math.isfinite(cmd.implement_error):
            return
        est = self.core.estimator.estimate(now)
        x, y = self.core.implement.position(est.pose)
        points = self._track_marker.points
        if not points or math.hypot(x - points[-1].x, y - points[-1].y) >= 0.999 * _TRACK_STEP:
            points.append(Point(x=float(x), y=float(y)))
        marker = self._implement_marker
        marker.pose.position.x, marker.pose.position.y = float(x), float(y)
        marker.color = ColorRGBA(r=1.0, g=0.1, b=0.1, a=1.0) if cmd.stopped else ColorRGBA(r=0.1, g=0.8, b=0.1, a=1.0)

    def _publish_markers(self) -> None:
        stamp = self.get_clock().now().to_msg()
        markers = [self._path_marker, self._track_marker] + ([self._implement_marker]
                                                             if self._track_marker.points else [])
        for m in markers:
            m.header.stamp = stamp
        self.markers_pub.publish(MarkerArray(markers=markers))

    def _publish_diagnostics(self, cmd: DriveCommand, now: float, stamp: Any) -> None:
        elapsed = now - self._count_start if self._count_start is not None else 0.0
        rates = {k: (n / elapsed if elapsed > 0 else 0.0) for k, n in self._counts.items()}
        self._counts = dict.fromkeys(self._counts, 0)
        self._count_start = now
        self._last_diagnostics = now
        core = self.core
        ages = {} if core is None else {name: (now - last if (last := core.watchdog.last(name)) is not None else None)
                                        for name in core.watchdog.timeouts}
        values: dict[str, Any] = {
            "status": cmd.status, "stopped": cmd.stopped, "reason": cmd.reason,
            "law": self.setup.controller.name, "steering_command_rad": cmd.steering_angle,
            "speed_command_mps": cmd.speed, "implement_error_m": cmd.implement_error,
            "lateral_error_m": cmd.lateral_error, "heading_error_rad": cmd.heading_error, "s_m": cmd.s,
            "implement_s_m": cmd.implement_s, "path_length_m": core.path.length if core is not None else None,
            **{f"{k}_rate_hz": rate for k, rate in rates.items()},
            **{f"{k}_age_s": age for k, age in ages.items()},
        }
        status = DiagnosticStatus(level=_level(cmd), name="offset_tracking: path following",
                                  hardware_id=self.get_fully_qualified_name(),
                                  message=f"{cmd.status}: {cmd.reason}" if cmd.reason else cmd.status)
        status.values = [KeyValue(key=k, value=(f"{val:.6g}" if isinstance(val, float) else str(val)))
                         for k, val in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = stamp
        self.diagnostics_pub.publish(msg)


def main(args: list[str] | None = None) -> None:
    """Run the tracking node until SIGINT or SIGTERM (``--ros-args`` for parameters:
    ``-p name:=value``, ``--params-file file.yaml``; ``docs/ros2.md``)."""
    os.environ.setdefault("FASTDDS_DEFAULT_PROFILES_FILE", str(LOCKSTEP_PROFILE))  # before the participant
    raise SystemExit(run_node(TrackingNode, args))


if __name__ == "__main__":  # pragma: no cover
    main()
