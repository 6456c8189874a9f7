"""The simulated robot's plant and its sensor schedule, in plain Python (the ROS node around it is
:mod:`.sim_robot`).

A :class:`PlantRunner` is the plant of one scenario (:class:`~offset_tracking.plant.robot.Robot`:
actuator, sideslip, kinematic bicycle, GNSS receiver, each from its own random stream of the
scenario's seed) stepped one control period at a time, with what a robot would publish and when:

- at each control tick (t = k · control_period): the steering encoder's reading δ_m, read once per
  tick as the simulator reads it, stamped t; with an IMU (``[imu]``), its reading of roll and pitch,
  read once per tick as the simulator reads it for its estimator, stamped t; with an ideal GNSS
  (rate 0) the true pose, stamped t;
- with an implement that moves (docs/implements.md), a towed implement's hitch-angle sensor and a
  side-shift's position sensor, read once per tick, stamped t (:class:`ImplementSample`); the
  side-shift command is held over the period as the steering command is;
- with a real receiver, each fix when it is *delivered* (``latency`` after it was taken, at the
  end of an integration step), stamped with the time it was *taken*, so its age on arrival is the
  receiver's latency; the heading is the receiver's (dual antenna), the roll and pitch those of
  the ground's slope, the speed and yaw rate the true ones.

Fed the same commands, it is the simulator's loop (:func:`offset_tracking.simulation.simulate`)
step for step: same random draws in the same order, same log (the true errors), same end (the
implement's foot point past the end of the path, ``"end"``, or stopped by the commands for 1 s
within 0.25 m of it; farther than ``lost_distance`` from
the path for ``lost_timeout``, ``"lost_path"``; or ``max_time``, ``"timeout"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from ..controllers import Observer
from ..io.tables import IMPLEMENT_LOG_COLUMNS, LOG_COLUMNS
from ..metrics import segment_statistics
from ..plant.robot import Robot
from ..plant.vehicle import terrain_attitude
from ..scenario import RunParts

__all__ = ["PoseSample", "SteeringSample", "AttitudeSample", "ImplementSample", "PlantRunner", "RUN_LOG_COLUMNS",
           "END_STOP_TIME", "END_DISTANCE"]

#: The simulated robot's log: the simulator's columns (the truth, and the command applied) and
#: the commanded speed. ``status`` is the robot's view: ``driving``, ``stopped`` or ``no_command``.
RUN_LOG_COLUMNS = {**LOG_COLUMNS, "speed_command": "m/s, commanded speed (0: stopped)"}
#: The run also ends when the robot has been stopped by its commands for this long (s) ...
END_STOP_TIME = 1.0
#: ... with the implement's foot point this close (m) to the end of the path.
END_DISTANCE = 0.25


@dataclass(frozen=True)
class PoseSample:
    """A GNSS fix as delivered: ``stamp`` (s since the start) is when it was taken; x, y (m) and
    heading (rad) the measured pose of O in the path's frame; speed (m/s) and yaw rate (rad/s)
    the true ones; roll and pitch (rad, REP 103) the body's on the slope."""

    stamp: float
    x: float
    y: float
    heading: float
    speed: float
    yaw_rate: float
    roll: float
    pitch: float


@dataclass(frozen=True)
class SteeringSample:
    """The steering encoder's reading δ_m (rad) at ``stamp`` (s since the start)."""

    stamp: float
    angle: float


@dataclass(frozen=True)
class AttitudeSample:
    """The IMU's reading of roll and pitch (rad, REP 103; with its noise and bias) at ``stamp`` (s
    since the start), and its gyro's yaw rate (rad/s, the mean since the previous reading; NaN
    without it)."""

    stamp: float
    roll: float
    pitch: float
    yaw_rate: float = math.nan


@dataclass(frozen=True)
class ImplementSample:
    """An implement that moves (docs/implements.md), read once per tick at ``stamp`` (s since the
    start): a towed implement's hitch-angle sensor (rad) and a side-shift's position sensor (m), NaN
    for the part it does not have."""

    stamp: float
    hitch_angle: float
    shift: float


Sample = PoseSample | SteeringSample | AttitudeSample | ImplementSample


class PlantRunner:
    """The plant of one run, advanced one control period at a time (see the module docstring).

    Parameters
    ----------
    parts : RunParts
        The scenario's parts (:meth:`~offset_tracking.scenario.Scenario.build`): path, start pose,
        plant parameters and settings (the controller is not used).
    max_time : float, optional
        s; default the scenario's (``simulation.max_time``, else 3 × length / speed + 30 s).
    """

    def __init__(self, parts: RunParts, max_time: float | None = None) -> None:
        scenario, sim = parts.scenario, parts.settings
        self.path = parts.path
        self.implement = parts.implement
        self.geometry = parts.geometry
        self.slip = scenario.slip
        self.speed = sim.speed
        self.period = sim.control_period
        self.dt = sim.integration_step
        self.substeps = int(round(self.period / self.dt))
        self.lost_distance = sim.lost_distance
        self.lost_timeout = sim.lost_timeout
        default_max = sim.max_time if sim.max_time is not None else 3.0 * self.path.length / self.speed + 30.0
        self.max_time = default_max if max_time is None else float(max_time)
        self.ideal_gnss = scenario.gnss.ideal
        self.moving = self.implement.towed is not None or self.implement.side_shift is not None
        self.robot = Robot(parts.geometry, scenario.actuator, scenario.gnss, scenario.slip, parts.start, sim.speed,
                           sim.integration_step, sim.seed, imu=scenario.imu, steering=parts.start_steering,
                           implement=self.implement if self.moving else None)
        s_i0 = scenario.initial.implement_s
        self._truth = Observer(self.path, self.implement, math.inf, rear_s=s_i0 - self.implement.longitudinal,
                               implement_s=s_i0)
        self.tick = 0
        self.termination: str | None = None
        self._published_fix = None
        self._lost_since: float | None = None
        self._row: dict[str, float | str] = {}
        self.log: dict[str, list] = {c: [] for c in (*RUN_LOG_COLUMNS, *(IMPLEMENT_LOG_COLUMNS if self.moving else ()))}

    @property
    def time(self) -> float:
        """s since the start, of the current tick."""
        return self.tick * self.period

    def _pose_sample(self, fix) -> PoseSample:
        pose = self.robot.pose
        delta = self.robot.actuator.wheel_angle
        roll, pitch = terrain_attitude(self.slip.slope, self.slip.downhill, pose.heading)
        yaw_rate = self.robot.speed * math.tan(delta) / self.geometry.wheelbase
        return PoseSample(fix.time, fix.pose.x, fix.pose.y, fix.pose.heading, self.robot.speed, yaw_rate, roll, pitch)

    def begin_tick(self) -> list[Sample]:
        """Start the current tick: record the truth, decide whether the run is over
        (:attr:`termination`), and return what is published at the tick (the encoder's reading, the
        IMU's; the pose too with an ideal GNSS or for the first fix). Returns [] when the run is over."""
        t = self.time
        robot = self.robot
        fix = robot.fix()
        steering = robot.encoder()
        if self.moving:
            rear, implement = self._truth.project(robot.pose, robot.working_point())
        else:
            rear, implement = self._truth.project(robot.pose)
        if implement.s >= self.path.length or self._stopped_at_end(t, implement.s):
            self.termination = "end"
            return []
        if abs(implement.lateral_error) > self.lost_distance:
            self._lost_since = t if self._lost_since is None else self._lost_since
            if t - self._lost_since >= self.lost_timeout - 1e-9:
                self.termination = "lost_path"
                return []
        else:
            self._lost_since = None
        if t > self.max_time + 1e-9:
            self.termination = "timeout"
            return []
        pose = robot.pose
        ix, iy = robot.working_point()[:2] if self.moving else self.implement.position(pose)
        self._row = {"t": t, "s": rear.s, "x": pose.x, "y": pose.y, "heading": pose.heading,
                     "steering_actual": robot.actuator.wheel_angle, "lateral_error": rear.lateral_error,
                     "heading_error": rear.heading_error, "implement_error": implement.lateral_error,
                     "implement_s": implement.s, "implement_x": ix, "implement_y": iy,
                     "implement_error_measured": math.nan, "steering_measured": steering,
                     "rear_slip": robot.rear_slip, "front_slip": robot.front_slip, "measurement_age": t - fix.time}
        out: list[Sample] = [SteeringSample(t, steering)]
        if self.moving:  # each sensor its own random stream: the order of the readings does not matter
            hitch, shift = robot.hitch_sensor(), robot.shift_sensor()
            out.append(ImplementSample(t, hitch, shift))
            self._row.update(hitch_angle=robot.towed.hitch_angle(pose) if robot.towed else math.nan,
                             hitch_angle_measured=hitch,
                             implement_heading=robot.implement_heading if robot.towed else math.nan,
                             shift_position=robot.shift if robot.side_shift else math.nan, shift_measured=shift)
        attitude, yaw_rate = robot.imu_reading(), robot.gyro_reading()
        if attitude is not None:
            out.append(AttitudeSample(t, *attitude, math.nan if yaw_rate is None else yaw_rate))
        if self.ideal_gnss or fix is not self._published_fix:
            self._published_fix = fix
            out.insert(0, self._pose_sample(fix))
        return out

    def _stopped_at_end(self, t: float, implement_s: float) -> bool:
        """Stopped (by command, not for want of one) for :data:`END_STOP_TIME` with the implement within
        :data:`END_DISTANCE` of the end: the controller ended the run at the end of its own copy of
        the path (a path received as points ends within millimetres of this one)."""
        log = self.log
        n = int(round(END_STOP_TIME / self.period))
        if implement_s < self.path.length - END_DISTANCE or len(log["status"]) < n:
            return False
        return all(status == "stopped" for status in log["status"][-n:])

    def end_tick(self, steering_command: float, speed: float, status: str,
                 shift_command: float | None = None) -> Iterator[tuple[float, list[Sample]]]:
        """Log the tick with the command applied, then hold it over the control period: yields, for
        each integration step, its end time (s) and the fixes delivered then (with a real GNSS).
        ``shift_command`` (m) is a side-shift's (None or NaN: the centre)."""
        robot = self.robot
        if shift_command is not None and not math.isfinite(shift_command):
            shift_command = None
        self._row.update(steering_command=steering_command, speed_command=speed, status=status)
        if self.moving:
            self._row["shift_command"] = ((shift_command or 0.0) if robot.side_shift is not None else math.nan)
        for name, value in self._row.items():
            self.log[name].append(value)
        robot.speed = float(speed)
        start = self.time
        for j in range(self.substeps):
            robot.advance(steering_command, start + j * self.dt, 1, shift_command)
            delivered: list[Sample] = []
            if not self.ideal_gnss and (fix := robot.fix()) is not self._published_fix:
                self._published_fix = fix
                delivered.append(self._pose_sample(fix))
            yield start + (j + 1) * self.dt, delivered
        self.tick += 1

    def arrays(self) -> dict[str, np.ndarray]:
        """The log as arrays (one entry per tick; columns :data:`RUN_LOG_COLUMNS`, and
        :data:`~offset_tracking.io.tables.IMPLEMENT_LOG_COLUMNS` with an implement that moves)."""
        return {c: np.array(v, dtype=object if c == "status" else float) for c, v in self.log.items()}

    def metrics(self) -> dict[str, dict[str, float]]:
        """Statistics of the true e_I (m) per path segment and ``"all"``, as the simulator's."""
        log = self.arrays()
        return segment_statistics(log["implement_s"], log["implement_error"], self.path.segments)
