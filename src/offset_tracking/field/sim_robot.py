"""The simulated robot (``offset-tracking-sim-robot``, node name ``sim_robot``): the plant of a
scenario (:class:`~.sim_plant.PlantRunner`) as a ROS 2 node, owning ``/clock``, so that a ROS 2
stack can be tried without a machine. Topics, QoS and parameters are in ``docs/ros2.md``.

It publishes the GNSS pose of the rear-axle centre (``nav_msgs/Odometry``, ``sensor_msgs/NavSatFix``
and ``sensor_msgs/Imu``: heading from true east, roll and pitch of the slope) when each fix is
delivered, stamped when it was taken; the steering encoder (``sensor_msgs/JointState``) and, with
an IMU in the scenario, its roll and pitch (``sensor_msgs/Imu`` on ``attitude_topic``, with the
IMU's noise and bias) and its gyro's yaw rate (the mean since the previous tick, with its
variance) at each control tick; the scenario's path (``nav_msgs/Path``, transient local); and ``/clock``. It applies
the drive command it receives (``TwistStamped`` as ros2_control's steering controllers read it,
or ``AckermannDriveStamped``).

Two ways to run the clock:

- ``lockstep`` (default): at each control tick it publishes the sensors due, waits until the
  tracking node's reliable readers have acknowledged them (``Publisher.wait_for_all_acked``; fast
  with the Fast DDS profile ``lockstep_fastdds.xml`` of this package, which both nodes load
  unless ``FASTDDS_DEFAULT_PROFILES_FILE`` is set), publishes ``/clock`` = the tick, and waits for
  the command stamped with it. The run is then the simulator's, step for step, as fast as the two
  processes go. While no tracking node answers (it is restarting), the clock runs at real time and
  the robot stops after ``command_timeout``, as a real base would.
- ``realtime``: ``/clock`` paced at ``real_time_factor``; the robot applies the latest command.
"""

from __future__ import annotations

import math
import os
import time
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, NavSatFix, NavSatStatus
from std_msgs.msg import Float64

from ..geometry.geo import LocalFrame, true_to_grid_heading
from ..io.ros_messages import quaternion_from_euler, quaternion_from_yaw, steering_from_twist
from ..io.tables import IMPLEMENT_LOG_COLUMNS, write_log_csv
from ..plant.slip import GRAVITY
from ..scenario import load_scenario
from .node_params import SIM_ROBOT_PARAMETERS, ParameterProblem
from .commands import LOCKSTEP_PROFILE
from .ros_support import (CLOCK_QOS, LATCHED, RELIABLE, AckermannDriveStamped, Events, declare_parameters,
                          drive_command_type, run_node, stamp_msg, stamp_ns)
from .sim_plant import RUN_LOG_COLUMNS, AttitudeSample, ImplementSample, PlantRunner, PoseSample, SteeringSample

__all__ = ["SimRobotNode", "main"]

_ACK_TIMEOUT = Duration(seconds=0.5)
_CLOCK_RESEND = 0.05  # s (wall) between re-sends of a tick's /clock while waiting (rclpy reads it best effort)
_PROGRESS_EVERY = 5.0  # s of sim time between two progress events


class SimRobotNode(Node):
    """The simulated robot (see the module docstring).

    Parameters
    ----------
    args : list of str
        The command line (for the ``--params-file`` check).
    """

    def __init__(self, args: list[str]) -> None:
        super().__init__("sim_robot")
        v = declare_parameters(self, SIM_ROBOT_PARAMETERS, args)
        if self.get_parameter("use_sim_time").value:
            raise ParameterProblem("the simulated robot owns /clock: it cannot run with use_sim_time")
        self.values = v
        self.events = Events(v["print_events"])
        try:
            scenario = load_scenario(v["scenario"])
            if v["seed"] >= 0:
                scenario = scenario.with_changes(simulation={"seed": v["seed"]})
        except (OSError, ValueError) as exc:
            raise ParameterProblem(str(exc)) from None
        self.scenario = scenario
        self.runner = PlantRunner(scenario.build(), v["max_time"] or None)
        self.frame = LocalFrame.around(v["origin_latitude"], v["origin_longitude"])
        self.wheelbase = scenario.vehicle.wheelbase
        gnss = scenario.gnss
        self.position_variance = 0.0 if gnss.ideal else gnss.position_noise ** 2 + gnss.bias_sigma ** 2
        self.heading_variance = 0.0 if gnss.ideal else gnss.heading_noise ** 2
        period_ns = int(round(self.runner.period * 1e9))
        start = v["start_time"] or time.time()
        self.t0_ns = int(start * 1e9) // period_ns * period_ns  # a whole number of control periods
        command_type = drive_command_type(v["command_type"])
        self.command_type = command_type
        self.command_topic = v["command_topic"] or ("/cmd_ackermann" if command_type == "ackermann" else "/cmd_vel")

        def publisher(msg_type: Any, topic: str) -> Any:
            return self.create_publisher(msg_type, topic, RELIABLE) if topic else None

        self.odom_pub = publisher(Odometry, v["odom_topic"])
        self.fix_pub = publisher(NavSatFix, v["fix_topic"])
        self.imu_pub = publisher(Imu, v["imu_topic"])
        self.attitude_pub = publisher(Imu, v["attitude_topic"])
        self.joint_pub = publisher(JointState, v["joint_states_topic"])
        self.clock_pub = self.create_publisher(Clock, "/clock", CLOCK_QOS)
        self.path_pub = self.create_publisher(PathMsg, v["path_topic"], LATCHED) if v["path_topic"] else None
        implement = self.runner.implement  # an implement that moves: its sensors and the shift command
        self.hitch_pub = publisher(Float64, v["hitch_angle_topic"]) if implement.towed is not None else None
        self.shift_pub = publisher(Float64, v["shift_topic"]) if implement.side_shift is not None else None
        self._shift_command: float | None = None
        if implement.side_shift is not None:
            self.create_subscription(Float64, v["shift_command_topic"], self._on_shift_command, RELIABLE)
        self._commands: dict[int, tuple[float, float | None]] = {}  # stamp (ns) → (speed, steering or None)
        self._arrivals: dict[int, float] = {}  # stamp (ns) → wall time of arrival (perf_counter)
        self._float_steering: float | None = None
        # The node publishes one Float64 angle and one command per tick, in that order, on two topics
        # whose deliveries may cross: a stop's held angle is taken once the Float64 count has caught up
        # with the command count as it usually stands (the largest lead seen).
        self._float_count = 0
        self._command_count = 0
        self._float_lead: int | None = None
        self._shift_count = 0
        self._shift_lead: int | None = None
        self.create_subscription(AckermannDriveStamped if command_type == "ackermann" else TwistStamped,
                                 self.command_topic, self._on_command, RELIABLE)
        self.create_subscription(Float64, v["steering_command_topic"], self._on_float_steering, RELIABLE)
        self.executor_ = SingleThreadedExecutor(context=self.context)
        self.executor_.add_node(self)
        self._pose_pubs = [p for p in (self.odom_pub, self.fix_pub) if p is not None]
        self._nan_sent = False
        self._pose_walls: dict[int, float] = {}  # stamp (ns) of a pose published at a tick → wall time

    # ---- commands ---------------------------------------------------------------------------

    def _on_command(self, msg: Any) -> None:
        ns = stamp_ns(msg.header.stamp)
        if self.command_type == "ackermann":
            self._commands[ns] = (float(msg.drive.speed), float(msg.drive.steering_angle))
        else:
            v = float(msg.twist.linear.x)
            self._commands[ns] = (v, steering_from_twist(v, msg.twist.angular.z, self.wheelbase))
        self._arrivals[ns] = time.perf_counter()
        self._command_count += 1

    def _on_shift_command(self, msg: Float64) -> None:
        self._shift_command = float(msg.data)
        self._shift_count += 1

    def _on_float_steering(self, msg: Float64) -> None:
        self._float_steering = float(msg.data)
        self._float_count += 1

    def _tracker_present(self) -> bool:
        return (self.count_publishers(self.command_topic) > 0 and self.clock_pub.get_subscription_count() > 0
                and any(p.get_subscription_count() > 0 for p in self._pose_pubs)
                and (self.joint_pub is None or self.joint_pub.get_subscription_count() > 0))

    def _implement_matched(self) -> bool:
        """A moving implement's topics matched too (the hitch angle, the shift's position read and
        its command published), so that the first tick's readings reach the tracking node."""
        return (all(pub is None or pub.get_subscription_count() > 0 for pub in (self.hitch_pub, self.shift_pub))
                and (self.shift_pub is None or self.count_publishers(self.values["shift_command_topic"]) > 0))

    def _spin(self, timeout: float) -> None:
        self.executor_.spin_once(timeout_sec=timeout)

    # ---- sensors ----------------------------------------------------------------------------

    def _stamp(self, t: float) -> Time:
        return stamp_msg(self.t0_ns + int(round(t * 1e9)))

    def _publish(self, samples: list, acks: bool) -> float | None:
        """Publish the samples (the outage and the non-finite pose applied) on the topics somebody
        reads; with ``acks``, then wait until every reliable reader holds them. Returns the wall
        time a pose was published, or None."""
        v = self.values
        published_pose = None
        used = []
        for smp in samples:
            if isinstance(smp, SteeringSample):
                if self.joint_pub is not None and self.joint_pub.get_subscription_count() > 0:
                    msg = JointState(name=[v["steering_joint"]], position=[smp.angle])
                    msg.header.stamp = self._stamp(smp.stamp)
                    self.joint_pub.publish(msg)
                    used.append(self.joint_pub)
                continue
            if isinstance(smp, AttitudeSample):
                if self.attitude_pub is not None and self.attitude_pub.get_subscription_count() > 0:
                    self.attitude_pub.publish(self._attitude_message(smp))
                    used.append(self.attitude_pub)
                continue
            if isinstance(smp, ImplementSample):
                for pub, value in ((self.hitch_pub, smp.hitch_angle), (self.shift_pub, smp.shift)):
                    if pub is not None and pub.get_subscription_count() > 0:
                        pub.publish(Float64(data=float(value)))
                        used.append(pub)
                continue
            start = v["pose_outage_start"]
            if 0 <= start <= smp.stamp < start + v["pose_outage_duration"]:
                continue
            at = v["nonfinite_pose_at"]
            if at >= 0 and smp.stamp >= at and not self._nan_sent:
                self._nan_sent = True
                smp = PoseSample(smp.stamp, math.nan, math.nan, smp.heading, smp.speed, smp.yaw_rate, smp.roll,
                                 smp.pitch)
            for pub, msg in self._pose_messages(smp):
                pub.publish(msg)
                used.append(pub)
            published_pose = time.perf_counter()
        if acks:  # all in flight at once; each wait covers every sample of its publisher
            for pub in used:
                pub.wait_for_all_acked(_ACK_TIMEOUT)
        return published_pose

    def _attitude_message(self, smp: AttitudeSample) -> Imu:
        """The IMU's roll and pitch (its yaw is left unknown) and, with its gyro, the yaw rate
        (the mean since the previous reading) with its variance over one tick."""
        imu = Imu()
        imu.header.stamp, imu.header.frame_id = self._stamp(smp.stamp), self.values["child_frame_id"]
        q = quaternion_from_euler(smp.roll, smp.pitch, 0.0)
        imu.orientation.x, imu.orientation.y, imu.orientation.z, imu.orientation.w = q
        sigma = self.scenario.imu.attitude_noise ** 2 + self.scenario.imu.attitude_bias ** 2
        imu.orientation_covariance = np.diag([sigma, sigma, -1.0]).ravel()  # REP 145: yaw not given
        if math.isfinite(smp.yaw_rate):
            p = self.scenario.imu
            var = p.rate_noise ** 2 / self.scenario.simulation.control_period + p.rate_bias ** 2
            imu.angular_velocity.z = smp.yaw_rate
            imu.angular_velocity_covariance = np.diag([0.0, 0.0, max(var, 1e-12)]).ravel()  # x, y: not modelled
        else:
            imu.angular_velocity_covariance[0] = -1.0
        imu.linear_acceleration_covariance[0] = -1.0
        return imu

    def _pose_messages(self, smp: PoseSample) -> list[tuple[Any, Any]]:
        stamp = self._stamp(smp.stamp)
        frame, child = self.values["frame_id"], self.values["child_frame_id"]
        out = []
        pv, hv = self.position_variance, self.heading_variance
        read = {pub: pub is not None and pub.get_subscription_count() > 0
                for pub in (self.odom_pub, self.fix_pub, self.imu_pub)}
        if read[self.odom_pub]:
            odom = Odometry(child_frame_id=child)
            odom.header.stamp, odom.header.frame_id = stamp, frame
            pose = odom.pose.pose
            pose.position.x, pose.position.y = smp.x, smp.y
            q = quaternion_from_euler(smp.roll, smp.pitch, smp.heading)
            pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = q
            odom.pose.covariance = np.diag([pv, pv, pv, 0.0, 0.0, hv]).ravel()
            odom.twist.twist.linear.x, odom.twist.twist.angular.z = smp.speed, smp.yaw_rate
            out.append((self.odom_pub, odom))
        finite = math.isfinite(smp.x) and math.isfinite(smp.y)
        lat = lon = math.nan
        if finite and (read[self.fix_pub] or read[self.imu_pub]):
            lat, lon = self.frame.to_geographic(smp.x, smp.y)
        if read[self.fix_pub]:
            fix = NavSatFix(latitude=float(lat), longitude=float(lon), altitude=0.0,
                            position_covariance_type=NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN)
            fix.header.stamp, fix.header.frame_id = stamp, child
            fix.status.status, fix.status.service = NavSatStatus.STATUS_GBAS_FIX, NavSatStatus.SERVICE_GPS
            fix.position_covariance = np.diag([pv, pv, 4.0 * pv]).ravel()
            out.append((self.fix_pub, fix))
        if read[self.imu_pub]:
            # the IMU's yaw is from true east (REP 103): the grid heading less the convergence here
            gamma = float(true_to_grid_heading(self.frame, 0.0, lat, lon)) if finite else 0.0
            imu = Imu()
            imu.header.stamp, imu.header.frame_id = stamp, child
            q = quaternion_from_euler(smp.roll, smp.pitch, smp.heading - gamma)
            imu.orientation.x, imu.orientation.y, imu.orientation.z, imu.orientation.w = q
            imu.orientation_covariance = np.diag([1e-6, 1e-6, hv]).ravel()
            imu.angular_velocity.z = smp.yaw_rate
            g = GRAVITY
            acc = imu.linear_acceleration  # specific force: gravity's reaction, and the turn's centripetal
            acc.x = -g * math.sin(smp.pitch)
            acc.y = g * math.cos(smp.pitch) * math.sin(smp.roll) + smp.speed * smp.yaw_rate
            acc.z = g * math.cos(smp.pitch) * math.cos(smp.roll)
            out.append((self.imu_pub, imu))
        return out

    def _publish_path(self) -> None:
        if self.path_pub is None:
            return
        path = self.runner.path
        s = np.append(np.arange(0.0, path.length, 0.1), path.length)
        samples = path.sample(s)
        msg = PathMsg()
        msg.header.stamp, msg.header.frame_id = self._stamp(0.0), self.values["frame_id"]
        for x, y, th in zip(samples["x"], samples["y"], samples["heading"]):
            p = PoseStamped()
            p.header = msg.header
            p.pose.position.x, p.pose.position.y = float(x), float(y)
            p.pose.orientation.z, p.pose.orientation.w = quaternion_from_yaw(th)[2:]
            msg.poses.append(p)
        self.path_pub.publish(msg)

    def _publish_clock(self, t: float) -> Clock:
        msg = Clock(clock=self._stamp(t))
        self.clock_pub.publish(msg)
        return msg

    # ---- the run ----------------------------------------------------------------------------

    def _wait_command(self, t_ns: int, clock: Clock) -> bool:
        """Lock-step: wait (bounded) for the command stamped ``t_ns``, re-sending /clock."""
        deadline = time.monotonic() + self.values["lock_timeout"]
        resend = time.monotonic() + _CLOCK_RESEND
        while t_ns not in self._commands:
            now = time.monotonic()
            if now > deadline or self.count_publishers(self.command_topic) == 0:
                return False
            if now > resend:
                self.clock_pub.publish(clock)
                resend = now + _CLOCK_RESEND
            self._spin(max(0.0, min(resend, deadline) - now))  # returns as soon as a callback is ready
        if self._commands[t_ns][1] is None and self.count_publishers(self.values["steering_command_topic"]) > 0:
            # a stop: its angle is the Float64 published just before it, which may still be on its way
            self._wait_lead(lambda: self._float_count, self._float_lead, deadline)
        self._float_lead = self._lead(self._float_count, self._float_lead)
        if self.shift_pub is not None:
            # the shift command of this tick, published just before the drive command (a law that
            # commands no shift publishes none: the lead then stays where it was)
            self._wait_lead(lambda: self._shift_count, self._shift_lead, deadline)
            self._shift_lead = self._lead(self._shift_count, self._shift_lead)
        return True

    def _wait_lead(self, count, lead: int | None, deadline: float) -> None:
        """Spin until a topic published beside the drive command is ``lead`` messages ahead of it
        again (``count()`` its messages so far), or the deadline."""
        while lead is not None and count() - self._command_count < lead and time.monotonic() <= deadline:
            self._spin(0.005)

    def _lead(self, count: int, lead: int | None) -> int:
        """The largest lead over the drive commands seen so far."""
        now = count - self._command_count
        return now if lead is None else max(lead, now)

    def _command_at(self, t_ns: int, last_steering: float) -> tuple[float, float, str]:
        """(steering, speed, status) to apply from the tick ``t_ns``: the command stamped then, or
        the latest within ``command_timeout``; none: stopped, steering held."""
        timeout_ns = int(self.values["command_timeout"] * 1e9)
        stamp = t_ns if t_ns in self._commands else max((k for k in self._commands if k <= t_ns), default=None)
        if stamp is None or t_ns - stamp > timeout_ns:
            return last_steering, 0.0, "no_command"
        speed, steering = self._commands[stamp]
        if steering is None:  # a twist at v = 0 carries no angle
            hold = self.values["stopped_steering"] == "hold" and self._float_steering is not None
            steering = self._float_steering if hold else 0.0
        return steering, speed, "driving" if speed > 0 else "stopped"

    def run(self) -> None:
        """Run the scenario to its end (see the module docstring), then report and return."""
        v = self.values
        lockstep = v["mode"] == "lockstep"
        self._publish_path()
        if lockstep:
            end = time.monotonic() + v["wait_for_tracker"]
            while not (self._tracker_present() and self._implement_matched()) and time.monotonic() < end:
                self._spin(0.01)
            if not self._tracker_present():
                self.get_logger().warning("no tracking node answered: the clock runs at real time until one does")
            elif self.path_pub is not None and self.path_pub.get_subscription_count() > 0:
                # the path in the tracking node's reader before the first /clock (a late-joining
                # reader gets it after discovery: the node would stop the first ticks without it)
                self.path_pub.wait_for_all_acked(Duration(seconds=2.0))
        self.events("ready", start_time=self.t0_ns / 1e9, lockstep=lockstep)
        runner = self.runner
        factor = v["real_time_factor"] if not lockstep else 1.0
        pace_origin: tuple[float, float] | None = None  # (wall, sim) where real-time pacing started
        locked = lockstep and self._tracker_present()
        missing = 0
        steering = 0.0
        previous_ns: int | None = None
        wall_start = time.monotonic()
        next_progress = _PROGRESS_EVERY

        def pace(t: float) -> None:
            nonlocal pace_origin
            if pace_origin is None:
                pace_origin = (time.monotonic(), t)
            target = pace_origin[0] + (t - pace_origin[1]) / factor
            while (left := target - time.monotonic()) > 0:
                self._spin(min(left, 0.005))
            self._spin(0.0)

        while True:
            samples = runner.begin_tick()
            if runner.termination is not None:
                break
            t = runner.time
            t_ns = self.t0_ns + int(round(t * 1e9))
            if not locked and lockstep and previous_ns in self._commands and self._tracker_present():
                locked = True  # the tracking node answered the last tick: it follows the clock again
                self.get_logger().info(f"lock-step again from t = {t:.2f} s")
            if not locked:
                pace(t)
            pose_wall = self._publish(samples, locked)
            if pose_wall is not None:
                self._pose_walls[t_ns] = pose_wall
            clock = self._publish_clock(t)
            if locked and not self._wait_command(t_ns, clock):
                missing += 1
                locked = False
                pace_origin = None
                self.get_logger().warning(f"no command for t = {t:.2f} s: the clock runs at real time until the "
                                          "tracking node answers")
            elif not locked:
                self._spin(0.0)
            steering, speed, status = self._command_at(t_ns, steering)
            previous_ns = t_ns
            for t_end, delivered in runner.end_tick(steering, speed, status, self._shift_command):
                if not locked:
                    pace(t_end)
                    self._publish_clock(t_end)
                if delivered:
                    self._publish(delivered, locked)
            for old in [k for k in self._commands if k < t_ns][:-1]:  # keep the latest one up to now
                del self._commands[old]
            if t >= next_progress:
                self.events("progress", t=t, locked=locked)
                next_progress += _PROGRESS_EVERY
        latencies = [self._arrivals[k] - w for k, w in self._pose_walls.items() if k in self._arrivals]
        self._report(time.monotonic() - wall_start, missing, latencies)

    def _report(self, wall: float, missing: int, latencies: list[float]) -> None:
        runner = self.runner
        metrics = runner.metrics()
        sim_time = runner.time
        lat = np.array(latencies) * 1e3
        result = {"scenario": self.scenario.name, "termination": runner.termination, "ticks": runner.tick,
                  "sim_time": sim_time, "wall_time": wall, "speed_up": sim_time / wall if wall > 0 else None,
                  "missing_commands": missing, "max_abs": metrics["all"]["max_abs"],
                  "median_abs": metrics["all"]["median_abs"],
                  "latency_ms_median": float(np.median(lat)) if len(lat) else None,
                  "latency_ms_p99": float(np.percentile(lat, 99)) if len(lat) else None,
                  "latency_samples": int(len(lat))}
        if self.values["log_file"]:
            arrays = runner.arrays()
            write_log_csv(arrays, self.values["log_file"],
                          [*RUN_LOG_COLUMNS, *(c for c in IMPLEMENT_LOG_COLUMNS if c in arrays)])
        self.get_logger().info(
            f"{self.scenario.name}: {runner.termination} after {sim_time:.2f} s of sim time in {wall:.2f} s; "
            f"peak |e_I| {result['max_abs']:.4f} m, median {result['median_abs']:.4f} m")
        self.events("result", **result)


def main(args: list[str] | None = None) -> None:
    """Run the simulated robot until its scenario ends, or SIGINT / SIGTERM (``--ros-args`` for
    parameters; ``docs/ros2.md``)."""
    os.environ.setdefault("FASTDDS_DEFAULT_PROFILES_FILE", str(LOCKSTEP_PROFILE))  # before the participant
    raise SystemExit(run_node(SimRobotNode, args, spin=SimRobotNode.run))


if __name__ == "__main__":  # pragma: no cover
    main()
