"""ROS 2 adapter: follow a path file on a robot, publishing ``ackermann_msgs/AckermannDriveStamped``.

Everything that decides lives here in plain Python and is tested without ROS:

- message conversions (:mod:`offset_tracking.io.ros_messages`) work on any object with the right
  attributes: rclpy messages, rosbags' message dataclasses, ``SimpleNamespace``;
- :class:`Watchdog`: when each input was last received, its timeout, and why the robot must stop;
- :class:`TrackingCore`: inputs as plain values → projections → :class:`Observation` (built exactly
  as the simulator builds it) → controller → :class:`DriveCommand`.

Only :func:`main` (the ``offset_tracking_node`` executable) imports ``rclpy``; ``import
offset_tracking.ros_node`` works without ROS. rclpy is not on PyPI: the ``ros`` extra of the
package only documents the requirement — source a ROS 2 installation (Humble or later, with
``nav_msgs``, ``sensor_msgs``, ``std_msgs`` and ``ackermann_msgs``) before running the node.

Frames and units (``docs/conventions.md``): the pose is that of the rear-axle centre O in the
path's local frame (x east, y north, m; heading rad counter-clockwise from +x, i.e. REP 103 ENU;
with a NavSatFix pose, an Imu's or a Float64's heading is taken to be from *true* east and is
converted to the frame's grid at the latest fix, see :meth:`TrackingCore.on_heading`);
steering angle rad, left-positive; speed m/s at O, forward-positive. Times are seconds on the
node's clock: a message's ``header.stamp`` when it has a non-zero one, else its arrival time
(parameter ``stamp_source="receive"`` uses arrival times only, for publishers whose stamps are on
another clock; with ``use_sim_time`` all clocks must agree).

**Stopping.** The core commands a stop (speed 0) when the pose, the steering angle or (with a
separate heading input) the heading has not been received for longer than its timeout, when an
input is not finite, or when the controller reports ``lost_path``, ``invalid_input``,
``stale_input`` or ``end_of_path``. While stopped, the steering angle is *held* at the last
command that was sent while driving (``stop_steering="hold"``, the default: a stopped robot has
no reason to swing its wheels, and a hydraulic axle returning to centre under load moves the
implement) or set to 0 (``stop_steering="zero"``). The robot drives again as soon as every input
is fresh and the controller is back to a driving status; every command says why it is what it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from ..controllers import Controller, Observer, Status, default_params, make_controller
from ..geometry.geo import LocalFrame, true_to_grid_heading
from ..geometry.path import Path
from ..io.paths import load_path
from ..io.ros_messages import (ackermann_fields, heading_from_message, message_stamp, pose_from_message,
                               speed_from_message, steering_from_message)
from ..plant.vehicle import Implement, Pose, VehicleGeometry
from ..scenario import load_scenario

__all__ = ["Watchdog", "DriveCommand", "TrackingCore", "STOP_STATUSES", "NODE_PARAMETERS", "core_from_parameters",
           "main"]

#: Controller statuses on which the core stops the robot.
STOP_STATUSES = frozenset({Status.LOST_PATH, Status.INVALID_INPUT, Status.STALE_INPUT, Status.END_OF_PATH})


# --------------------------------------------------------------------------------------------
# Watchdog and the tracking core
# --------------------------------------------------------------------------------------------


class Watchdog:
    """When each input was last received, against its timeout.

    Parameters
    ----------
    timeouts: input name → the longest time (s) it may go without a value before the robot must
        stop (e.g. ``{"pose": 0.5, "steering": 0.3}``).
    """

    def __init__(self, timeouts: Mapping[str, float]) -> None:
        for name, timeout in timeouts.items():
            if not (math.isfinite(timeout) and timeout > 0):
                raise ValueError(f"watchdog timeout of {name!r} must be > 0 s, got {timeout}")
        self.timeouts = dict(timeouts)
        self._last: dict[str, float] = {}

    def feed(self, name: str, t: float) -> None:
        """Input ``name`` had a value at time ``t`` (s)."""
        if name not in self.timeouts:
            raise KeyError(f"unknown watchdog input {name!r}; known: {', '.join(self.timeouts)}")
        self._last[name] = float(t)

    def clear(self) -> None:
        """Forget every input (as if none had been received)."""
        self._last.clear()

    def last(self, name: str) -> float | None:
        """Time (s) of the last value of ``name``, or None."""
        return self._last.get(name)

    def reasons(self, now: float) -> list[str]:
        """Why the inputs are not fit to drive at time ``now`` (s): one string per stale or missing
        input; empty when all are fresh."""
        out = []
        for name, timeout in self.timeouts.items():
            last = self._last.get(name)
            if last is None:
                out.append(f"{name}: no message received yet")
            elif now - last > timeout:
                out.append(f"{name}: stale, last value {now - last:.3f} s ago (timeout {timeout:g} s)")
        return out


@dataclass(frozen=True)
class DriveCommand:
    """What to publish: steering angle (rad, left-positive), speed (m/s; 0 when stopped), the
    controller's status (or ``stale_input`` / ``invalid_input`` from the watchdog), why, and
    whether this is a stop."""

    steering_angle: float
    speed: float
    status: str
    reason: str
    stopped: bool


class TrackingCore:
    """The ROS-free heart of the node: keeps the latest inputs, projects the pose, runs the
    controller, and stops the robot when it must (see the module docstring).

    Parameters
    ----------
    path: the reference path, in the local frame of the poses.
    controller: any law (its ``geometry`` and ``implement`` describe the robot).
    cruise_speed: speed commanded while driving (m/s, > 0).
    pose_timeout, steering_timeout: s without a pose / steering value before stopping.
    heading_timeout: with a separate heading input (a NavSatFix pose, heading from an IMU or a
        dual-antenna receiver), s without a heading before stopping; None when the pose carries
        its heading.
    lost_distance: m from the path beyond which the robot is lost (the controller then reports
        ``lost_path`` and the core stops).
    stop_steering: ``"hold"`` (default) or ``"zero"``, the steering angle sent while stopped.
    frame: a :class:`~offset_tracking.geometry.geo.LocalFrame` for :meth:`on_fix` (latitude/longitude).

    The measured speed (:meth:`on_speed`) feeds the controller when it is fresher than
    ``pose_timeout``; otherwise the law is told the cruise speed.
    """

    def __init__(self, path: Path, controller: Controller, *, cruise_speed: float = 1.0,
                 pose_timeout: float = 0.5, steering_timeout: float = 0.5, heading_timeout: float | None = None,
                 lost_distance: float = 2.0, stop_steering: str = "hold", frame: Any = None) -> None:
        if not (math.isfinite(cruise_speed) and cruise_speed > 0):
            raise ValueError(f"cruise_speed must be > 0 m/s, got {cruise_speed}")
        if stop_steering not in ("hold", "zero"):
            raise ValueError(f"stop_steering must be 'hold' or 'zero', got {stop_steering!r}")
        self.path = path
        self.controller = controller
        self.implement = controller.implement
        self.cruise_speed = float(cruise_speed)
        self.stop_steering = stop_steering
        self.frame = frame
        self.lost_distance = float(lost_distance)
        timeouts = {"pose": pose_timeout, "steering": steering_timeout}
        self.separate_heading = heading_timeout is not None
        if self.separate_heading:
            timeouts["heading"] = heading_timeout
        self.watchdog = Watchdog(timeouts)
        self.reset()

    def reset(self) -> None:
        """Forget every input and the controller's state (e.g. when a new path is loaded)."""
        self.controller.reset()
        self._observer = Observer(self.path, self.implement, self.lost_distance)
        self._x = self._y = self._heading = self._steering = math.nan
        self._fix: tuple[float, float] | None = None  # the latest valid (latitude, longitude)
        self._pose_time = math.nan
        self._speed: tuple[float, float] | None = None
        self._invalid: dict[str, str] = {}
        self._held = 0.0
        self._start: float | None = None
        self.watchdog.clear()

    # ---- inputs ---------------------------------------------------------------------------

    def _accept(self, name: str, t: float, values: tuple[float, ...], what: str) -> bool:
        if all(math.isfinite(v) for v in values) and math.isfinite(t):
            self._invalid.pop(name, None)
            self.watchdog.feed(name, t)
            return True
        self._invalid[name] = f"{name}: non-finite {what} {tuple(values)} at t = {t}"
        return False

    def on_pose(self, t: float, x: float, y: float, heading: float | None = None) -> None:
        """A pose of O at time ``t`` (s): x, y (m, local frame) and heading (rad; None with a
        separate heading input)."""
        if heading is None and not self.separate_heading:
            self._invalid["pose"] = "pose: no heading, and the core has no separate heading input"
            return
        values = (x, y) if heading is None else (x, y, heading)
        if self._accept("pose", t, values, "pose"):
            self._x, self._y, self._pose_time = float(x), float(y), float(t)
            if heading is not None:
                self._heading = float(heading)

    def on_fix(self, t: float, latitude: float, longitude: float) -> None:
        """A GNSS fix (degrees, WGS84) of O at time ``t``: converted with ``frame`` to the local frame.
        A fix without a position (NaN, ``status < 0``) must be passed as NaN to stop the robot."""
        if self.frame is None:
            raise ValueError("on_fix needs the core's frame (a LocalFrame) to convert latitude/longitude")
        if math.isfinite(latitude) and math.isfinite(longitude):
            x, y = self.frame.to_local(latitude, longitude)
            self._fix = (float(latitude), float(longitude))
        else:
            x = y = math.nan
        self.on_pose(t, float(x), float(y), None)

    def on_heading(self, t: float, heading: float, true_heading: bool = False) -> None:
        """A heading (rad, counter-clockwise from +x east) at time ``t`` from a separate source
        (only with ``heading_timeout`` set). ``true_heading``: counter-clockwise from *true* east
        (an IMU's REP 103 ENU yaw, a dual-antenna receiver's), converted to the frame's grid at the
        latest fix (:func:`offset_tracking.geometry.geo.true_to_grid_heading`; at the frame's origin
        before the first fix); else already in the path's local frame (odometry)."""
        if not self.separate_heading:
            raise ValueError("on_heading needs a core built with heading_timeout (a separate heading input)")
        if true_heading and math.isfinite(heading):
            if self.frame is None:
                raise ValueError("on_heading(true_heading=True) needs the core's frame (a LocalFrame)")
            lat, lon = self._fix if self._fix is not None else self.frame.to_geographic(0.0, 0.0)
            heading = float(true_to_grid_heading(self.frame, heading, lat, lon))
        if self._accept("heading", t, (heading,), "heading"):
            self._heading = float(heading)

    def on_steering(self, t: float, angle: float) -> None:
        """The measured steering angle δ_m (rad) at time ``t``."""
        if self._accept("steering", t, (angle,), "steering angle"):
            self._steering = float(angle)

    def on_speed(self, t: float, speed: float) -> None:
        """The measured forward speed (m/s) at time ``t``; non-finite values are ignored."""
        if math.isfinite(speed) and math.isfinite(t):
            self._speed = (float(t), float(speed))

    # ---- one control step -----------------------------------------------------------------

    def _stop(self, status: str, reason: str) -> DriveCommand:
        angle = self._held if self.stop_steering == "hold" else 0.0
        return DriveCommand(angle, 0.0, status, reason, True)

    def step(self, now: float) -> DriveCommand:
        """The command at time ``now`` (s, the node's clock)."""
        if self._start is None:
            self._start = now
        problems = list(self._invalid.values())
        if problems:
            return self._stop(Status.INVALID_INPUT.value, "; ".join(problems))
        stale = self.watchdog.reasons(now)
        if stale:
            return self._stop(Status.STALE_INPUT.value, "; ".join(stale))
        pose = Pose(self._x, self._y, self._heading)
        if not math.isfinite(pose.heading):
            return self._stop(Status.INVALID_INPUT.value, "heading: no value yet")
        speed = self.cruise_speed
        if self._speed is not None and now - self._speed[0] <= self.watchdog.timeouts["pose"]:
            speed = self._speed[1]
        obs = self._observer.observe(pose, self._steering, speed, now - self._start, now - self._pose_time)
        cmd = self.controller.compute(obs)
        if cmd.status in STOP_STATUSES:
            return self._stop(cmd.status.value, cmd.detail or cmd.status.value)
        self._held = cmd.steering_angle
        return DriveCommand(cmd.steering_angle, self.cruise_speed, cmd.status.value, cmd.detail, False)


# --------------------------------------------------------------------------------------------
# The rclpy node
# --------------------------------------------------------------------------------------------

_NEEDS_ROS = ("offset_tracking.ros_node needs ROS 2 Python packages (rclpy, nav_msgs, sensor_msgs, std_msgs, "
              "ackermann_msgs), which are not on PyPI: source a ROS 2 installation (e.g. "
              "'source /opt/ros/humble/setup.bash', and 'apt install ros-humble-ackermann-msgs') and run again")

#: The node's parameters and their defaults (ROS parameters, ``--ros-args -p name:=value``).
NODE_PARAMETERS: dict[str, Any] = {
    "path_file": "",  # the path (any format io.paths.load_path reads)
    "path_format": "",  # '' = from the file name
    "scenario": "",  # optional scenario TOML/name: vehicle, implement and controller from it
    "law": "optimal_predictive",  # without a scenario: this law with its default parameters
    "wheelbase": 1.5,  # m
    "steering_limit": 0.6,  # rad
    "implement_longitudinal": -2.0,  # I_s (m)
    "implement_lateral": 0.0,  # I_y (m)
    "rate": 20.0,  # Hz, command rate
    "cruise_speed": 1.0,  # m/s
    "pose_timeout": 0.5,  # s
    "steering_timeout": 0.5,  # s
    "heading_timeout": 0.5,  # s, with a NavSatFix pose
    "lost_distance": 2.0,  # m
    "stop_steering": "hold",  # 'hold' or 'zero'
    "pose_topic": "/odom",
    "pose_type": "odometry",  # 'odometry' (nav_msgs/Odometry) or 'navsatfix' (sensor_msgs/NavSatFix)
    "heading_topic": "/imu",  # with 'navsatfix': heading source
    "heading_type": "imu",  # 'imu', 'odometry' or 'float64' (rad, CCW from east; imu/float64: true east)
    "steering_topic": "/steering/measured",
    "steering_type": "ackermann",  # 'ackermann' (AckermannDriveStamped) or 'float64' (rad)
    "command_topic": "/cmd_ackermann",
    "stamp_source": "header",  # 'header' (header.stamp when set) or 'receive' (arrival time on the node's clock)
    "origin_latitude": math.nan,  # with 'navsatfix' and a path without a geographic frame
    "origin_longitude": math.nan,
}


def _controller_from(params: Mapping[str, Any]) -> Controller:
    if params["scenario"]:
        return load_scenario(params["scenario"]).build_controller()
    implement = Implement(float(params["implement_longitudinal"]), float(params["implement_lateral"]))
    geometry = VehicleGeometry(float(params["wheelbase"]), float(params["steering_limit"]))
    return make_controller(default_params(params["law"], implement), geometry, implement,
                           control_period=1.0 / float(params["rate"]))


def core_from_parameters(params: Mapping[str, Any]) -> TrackingCore:
    """The :class:`TrackingCore` the node runs for these parameters (:data:`NODE_PARAMETERS`): loads
    the path file with :func:`offset_tracking.io.paths.load_path`."""
    params = {**NODE_PARAMETERS, **params}
    if not params["path_file"]:
        raise ValueError("parameter 'path_file' is required (the path to follow)")
    loaded = load_path(params["path_file"], params["path_format"] or None)
    frame = loaded.frame
    navsat = params["pose_type"] == "navsatfix"
    if navsat and frame is None:
        lat, lon = float(params["origin_latitude"]), float(params["origin_longitude"])
        if not (math.isfinite(lat) and math.isfinite(lon)):
            raise ValueError(f"pose_type 'navsatfix' needs a geographic frame: {params['path_file']} has none "
                             "(x/y file); set origin_latitude and origin_longitude")
        frame = LocalFrame.around(lat, lon)
    return TrackingCore(loaded.path, _controller_from(params), cruise_speed=float(params["cruise_speed"]),
                        pose_timeout=float(params["pose_timeout"]),
                        steering_timeout=float(params["steering_timeout"]),
                        heading_timeout=float(params["heading_timeout"]) if navsat else None,
                        lost_distance=float(params["lost_distance"]), stop_steering=params["stop_steering"],
                        frame=frame)


def main(args: list[str] | None = None) -> None:
    """Run the node (``ros2 run``-style entry point): subscribe to the pose, heading and steering
    topics, publish ``AckermannDriveStamped`` on ``command_topic`` at ``rate`` Hz and the reason of
    every stop on ``~/status`` (``std_msgs/String``)."""
    try:
        import rclpy
        from ackermann_msgs.msg import AckermannDriveStamped
        from nav_msgs.msg import Odometry
        from rclpy.node import Node
        from sensor_msgs.msg import Imu, NavSatFix
        from std_msgs.msg import Float64, String
    except ImportError as exc:
        raise SystemExit(f"{_NEEDS_ROS} ({exc})") from None

    class PathFollowerNode(Node):
        def __init__(self) -> None:
            super().__init__("offset_tracking")
            params = {name: self.declare_parameter(name, default).value for name, default in NODE_PARAMETERS.items()}
            self.core = core_from_parameters(params)
            if params["stamp_source"] not in ("header", "receive"):
                raise ValueError(f"stamp_source must be 'header' or 'receive', got {params['stamp_source']!r}")
            self.use_header_stamps = params["stamp_source"] == "header"
            self.publisher = self.create_publisher(AckermannDriveStamped, params["command_topic"], 10)
            self.status = self.create_publisher(String, "~/status", 10)
            self._last_state: str | None = None
            # an Imu's or a Float64's heading is from true east, an Odometry's in the path's frame
            self.true_heading = params["heading_type"] != "odometry"
            if params["pose_type"] == "navsatfix":
                self.create_subscription(NavSatFix, params["pose_topic"], self._on_fix, 10)
                kinds = {"imu": Imu, "odometry": Odometry, "float64": Float64}
                self.create_subscription(kinds[params["heading_type"]], params["heading_topic"], self._on_heading, 10)
            elif params["pose_type"] == "odometry":
                self.create_subscription(Odometry, params["pose_topic"], self._on_odometry, 10)
            else:
                raise ValueError(f"pose_type must be 'odometry' or 'navsatfix', got {params['pose_type']!r}")
            steering_type = {"ackermann": AckermannDriveStamped, "float64": Float64}[params["steering_type"]]
            self.create_subscription(steering_type, params["steering_topic"], self._on_steering, 10)
            self.create_timer(1.0 / float(params["rate"]), self._on_timer)

        def _now(self) -> float:
            return self.get_clock().now().nanoseconds * 1e-9

        def _stamp(self, msg: Any) -> float:
            t = message_stamp(msg) if self.use_header_stamps else None
            return self._now() if t is None else t

        def _on_odometry(self, msg: Any) -> None:
            pose = pose_from_message(msg)
            t = self._stamp(msg)
            self.core.on_pose(t, pose.x, pose.y, pose.heading)
            self.core.on_speed(t, speed_from_message(msg))

        def _on_fix(self, msg: Any) -> None:
            valid = msg.status.status >= 0
            self.core.on_fix(self._stamp(msg), msg.latitude if valid else math.nan,
                             msg.longitude if valid else math.nan)

        def _on_heading(self, msg: Any) -> None:
            self.core.on_heading(self._stamp(msg), heading_from_message(msg), self.true_heading)

        def _on_steering(self, msg: Any) -> None:
            self.core.on_steering(self._stamp(msg), steering_from_message(msg))

        def _on_timer(self) -> None:
            cmd = self.core.step(self._now())
            out = AckermannDriveStamped()
            out.header.stamp = self.get_clock().now().to_msg()
            out.header.frame_id = "base_link"
            for name, value in ackermann_fields(cmd.steering_angle, cmd.speed).items():
                setattr(out.drive, name, value)
            self.publisher.publish(out)
            state = f"{cmd.status}: {cmd.reason}" if cmd.stopped else "driving"
            if state != self._last_state:  # on every change between driving and (a reason for) stopping
                self.status.publish(String(data=state if cmd.stopped else f"{cmd.status}: driving"))
                if cmd.stopped:
                    self.get_logger().warning(f"stopped: {state}")
                self._last_state = state

    rclpy.init(args=args)
    node = PathFollowerNode()
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == "__main__":  # pragma: no cover
    main()
