"""Closed-loop simulation: the parts of a run (:meth:`Scenario.build`) → run → log and metrics.

One control step, every ``control_period`` seconds::

    latest GNSS fix, encoder reading, IMU ──► estimator (if any: the state at now) ──►
              Observer (projections of the *measured* or estimated O and I) ──► Observation
              ──► controller ──► steering command (told to the estimator), held for the control period, during which
    the robot (:class:`~offset_tracking.plant.robot.Robot`: actuator, sideslip, kinematic bicycle)
    advances by ``integration_step``, and its GNSS receiver takes its fixes of the true pose.

The estimator (``[estimator]``, :mod:`offset_tracking.estimation`; on by default whenever the
plant is not ideal) sits between the sensors and the observation: the law then sees the filtered
pose and steering angle brought to now (age 0) and the estimate itself (``Observation.estimate``).
The log records the *true* errors (the exact implement error of the true pose, for the metrics)
beside what the controller saw. Every random effect draws from its own stream of one seed
(``simulation.seed``), so switching one effect on does not change the noise of another.

The run ends when the implement's foot point reaches the end of the path ("end"), when the robot
has been lost for ``lost_timeout`` seconds ("lost_path"; a single outlier fix does not end it), or
after ``max_time`` ("timeout").
"""

from __future__ import annotations

import collections
import math
import time
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Any, Callable

import numpy as np

from .controllers import Controller, LawParams, Observer, Status
from .estimation import Estimate
from .geometry.geo import LocalFrame
from .geometry.path import Path
from .io.rosbag import write_bag
from .io.run import LoggedRun
from .io.tables import IMPLEMENT_LOG_COLUMNS, LOG_COLUMNS, write_log_csv
from .metrics import Verdict, VerdictParams, assess_run, segment_statistics
from .plant.robot import Robot
from .plant.vehicle import Pose
from .scenario import RunParts, Scenario

__all__ = ["RunResult", "simulate", "run_to_bag"]


@dataclass
class RunResult:
    """The outcome of one run.

    Parameters
    ----------
    scenario : Scenario
        The scenario run.
    path : Path
        Its reference path.
    log : dict of numpy.ndarray
        One entry per control step for each of :data:`~offset_tracking.io.tables.LOG_COLUMNS`.
    termination : str
        ``"end"``, ``"lost_path"`` or ``"timeout"``.
    statuses : dict
        Controller status → number of steps.
    metrics : dict, default {}
        Statistics of e_I (m) per path segment and ``"all"``
        (:func:`~offset_tracking.metrics.segment_statistics`).
    controller_seconds : numpy.ndarray, default empty
        Wall time (s) of each ``controller.compute`` call.
    estimates : dict of numpy.ndarray, default {}
        The estimator's output per control step (empty without one): ``t``, the state
        (:data:`~offset_tracking.estimation.STATE_NAMES`), ``covariance`` (n × 8 × 8)
        (:meth:`~offset_tracking.estimation.Estimate.row`), the true
        ``actuator_angle`` and ``seconds``, the wall time of each step of the estimator.
    """

    scenario: Scenario
    path: Path
    log: dict[str, np.ndarray]
    termination: str
    statuses: dict[str, int]
    metrics: dict[str, dict[str, float]] = field(default_factory=dict)
    controller_seconds: np.ndarray = field(default_factory=lambda: np.empty(0))
    estimates: dict[str, np.ndarray] = field(default_factory=dict)

    def assess(self, params: VerdictParams | None = None) -> Verdict:
        """The run's verdict (:func:`~offset_tracking.metrics.assess_run`): its termination, or
        ``"degraded"`` when it reached the end with sustained saturation or off the path for long.

        Parameters
        ----------
        params : VerdictParams, optional
            The criteria; default the scenario's ``[verdict]`` table.

        Returns
        -------
        Verdict
            The verdict, its reasons and the evidence (saturated distance and share, distance with
            |e_I| above the threshold).
        """
        sim = self.scenario.simulation
        return assess_run(self.termination, self.log["status"], self.log["implement_error"],
                          sim.speed * sim.control_period, params or self.scenario.verdict)

    @property
    def verdict(self) -> str:
        """``"end"``, ``"degraded"``, ``"lost_path"`` or ``"timeout"`` (:meth:`assess` with the
        scenario's criteria)."""
        return self.assess().label

    def write_csv(self, file: str | FilePath) -> None:
        """Write the log as CSV (one row per control step; columns and units in ``LOG_COLUMNS``).

        Parameters
        ----------
        file : str or pathlib.Path
            The CSV file written.
        """
        columns = [*LOG_COLUMNS, *(c for c in IMPLEMENT_LOG_COLUMNS if c in self.log)]
        write_log_csv(self.log, file, columns)

    def logged_run(self) -> LoggedRun:
        """The run a simulation would have logged on a robot: its true pose, the encoder's steering
        angle, the scenario's (constant) speed, and the commands and statuses.

        Returns
        -------
        LoggedRun
            One row per control step, in the path's frame, its source naming the scenario.
        """
        log = self.log
        n = len(log["t"])
        return LoggedRun(log["t"], log["x"], log["y"], log["heading"], steering=log["steering_measured"],
                         speed=np.full(n, self.scenario.simulation.speed), steering_command=log["steering_command"],
                         status=log["status"], source=f"simulation {self.scenario.name}",
                         hitch_angle=log.get("hitch_angle"), shift=log.get("shift_position"))


def run_to_bag(result: RunResult, file: str | FilePath, *, storage: str = "sqlite3",
               frame: LocalFrame | None = None, start_time: float = 0.0, **kwargs: Any) -> FilePath:
    """A simulation as a rosbag2 (:func:`~offset_tracking.io.rosbag.write_bag`): the true pose of O
    (Odometry, and NavSatFix with a ``frame``), the encoder's steering angle and the speed
    (measured AckermannDriveStamped), the commands (command AckermannDriveStamped) and the true
    errors (TrackingError); times from ``start_time`` (s)."""
    run = result.logged_run()
    run.start_time = float(start_time)
    return write_bag(file, run, errors=result.log, frame=frame, storage=storage, **kwargs)


def _log_estimate(log: dict[str, list], estimate: Estimate, actuator_angle: float, seconds: float) -> None:
    for key, value in (*estimate.row().items(), ("actuator_angle", actuator_angle), ("seconds", seconds)):
        log.setdefault(key, []).append(value)


def simulate(run: Scenario | RunParts, controller: Controller | LawParams | None = None,
             progress: Callable[[float], None] | None = None) -> RunResult:
    """Run a scenario in closed loop.

    Parameters
    ----------
    run : Scenario or RunParts
        The scenario, or the parts already built from it (:meth:`Scenario.build`).
    controller : Controller or LawParams, optional
        A controller (or a law's parameters) to use instead of the scenario's own.
    progress : callable, optional
        Called now and then with the fraction of the path done (0..1).

    Returns
    -------
    RunResult
        The log (the true errors beside what the controller saw), how the run ended (``"end"``,
        ``"lost_path"``, ``"timeout"``), the statuses and the metrics of e_I per segment.

    Raises
    ------
    TypeError
        When ``run`` is neither a Scenario nor RunParts.
    """
    if isinstance(run, Scenario):
        parts = run.build(controller)
    elif isinstance(run, RunParts):
        parts = run if controller is None else run.scenario.build(controller, path=run.path)
    else:
        raise TypeError(f"simulate takes a Scenario or the RunParts of Scenario.build(), got {type(run).__name__}")
    scenario, path, controller, estimator = parts.scenario, parts.path, parts.controller, parts.estimator
    implement, sim = parts.implement, parts.settings
    controller.reset()
    # (the NMPC builds its problem here, not in its first step)
    controller.prepare(path, sim.speed, scenario.measurements_exact())
    if estimator is not None:
        estimator.reset()
    moving = implement.towed is not None or implement.side_shift is not None  # towed or side-shifted
    robot = Robot(parts.geometry, scenario.actuator, scenario.gnss, scenario.slip, parts.start, sim.speed,
                  sim.integration_step, sim.seed, imu=scenario.imu, steering=parts.start_steering,
                  implement=implement if moving else None)
    s_i0 = scenario.initial.implement_s
    s_o0 = s_i0 - implement.longitudinal
    # what the controller sees (the measured pose) and the truth (for the log)
    observer = Observer(path, implement, sim.lost_distance, rear_s=s_o0, implement_s=s_i0)
    # the law sees the true pose (and the implement's true state)
    ideal_sensors = scenario.gnss.ideal and estimator is None and (not moving or robot.ideal_implement_sensors)
    truth = observer if ideal_sensors else Observer(path, implement, math.inf, rear_s=s_o0, implement_s=s_i0)
    substeps = int(round(sim.control_period / sim.integration_step))
    v = sim.speed
    t_max = sim.max_time if sim.max_time is not None else 3.0 * path.length / v + 30.0
    cols = {c: [] for c in (*LOG_COLUMNS, *(IMPLEMENT_LOG_COLUMNS if moving else ()))}
    hitch_m = shift_m = math.nan
    statuses: collections.Counter[str] = collections.Counter()
    call_times: list[float] = []
    t = 0.0
    step = 0
    lost_since: float | None = None
    termination = "timeout"
    stale_after = scenario.gnss.stale_after
    est_log: dict[str, list] = {}
    last_fix = None
    while t <= t_max + 1e-9:
        fix = robot.fix()
        measured = fix.pose
        age = t - fix.time
        steering_measured = robot.encoder()
        estimate, seen_steering, seen_age = None, steering_measured, age
        if estimator is not None:  # between the sensors and the observation
            attitude, yaw_rate = robot.imu_reading(), robot.gyro_reading()
            tic = time.perf_counter()
            estimate = estimator.step(t, v, steering_measured, None if fix is last_fix else (
                fix.time, fix.pose.x, fix.pose.y, fix.pose.heading), attitude, yaw_rate)
            est_seconds = time.perf_counter() - tic
            last_fix = fix
            if estimate is not None:
                measured, seen_steering, seen_age = Pose(estimate.x, estimate.y, estimate.heading), estimate.steering, 0.0
        if moving:
            hitch_m, shift_m = robot.hitch_sensor(), robot.shift_sensor()
            p_o, p_i = observer.project(measured, robot.measured_working_point(measured, hitch_m, shift_m))
            t_o, t_i = (p_o, p_i) if ideal_sensors else truth.project(robot.pose, robot.working_point())
        else:
            p_o, p_i = observer.project(measured)
            t_o, t_i = (p_o, p_i) if ideal_sensors else truth.project(robot.pose)
        if t_i.s >= path.length:
            termination = "end"
            break
        obs = observer.observation(p_o, p_i, measured, seen_steering, v, t, seen_age, age > stale_after, estimate)
        obs.hitch_angle, obs.shift_position = hitch_m, shift_m
        if estimate is not None:
            _log_estimate(est_log, estimate, robot.actuator.angle, est_seconds)
        tic = time.perf_counter()
        cmd = controller.compute(obs)
        call_times.append(time.perf_counter() - tic)
        if estimator is not None:
            estimator.command(t, cmd.steering_angle)
        statuses[cmd.status.value] += 1
        pose = robot.pose
        ix, iy = robot.working_point()[:2] if moving else implement.position(pose)
        for key, value in (
            ("t", t), ("s", t_o.s), ("x", pose.x), ("y", pose.y), ("heading", pose.heading),
            ("steering_command", cmd.steering_angle), ("steering_actual", robot.actuator.wheel_angle),
            ("lateral_error", t_o.lateral_error), ("heading_error", t_o.heading_error),
            ("implement_error", t_i.lateral_error), ("implement_s", t_i.s),
            ("implement_x", ix), ("implement_y", iy), ("implement_error_measured", p_i.lateral_error),
            ("steering_measured", steering_measured), ("rear_slip", robot.rear_slip),
            ("front_slip", robot.front_slip), ("measurement_age", age), ("status", cmd.status.value),
        ):
            cols[key].append(value)
        if moving:
            towed = robot.towed
            for key, value in (
                ("hitch_angle", towed.hitch_angle(pose) if towed else math.nan), ("hitch_angle_measured", hitch_m),
                ("implement_heading", robot.implement_heading if towed else math.nan),
                ("shift_position", robot.shift if robot.side_shift else math.nan), ("shift_measured", shift_m),
                ("shift_command", (cmd.shift or 0.0) if robot.side_shift else math.nan),
            ):
                cols[key].append(value)
        if cmd.status is Status.LOST_PATH:
            lost_since = t if lost_since is None else lost_since
            if t - lost_since >= sim.lost_timeout - 1e-9:
                termination = "lost_path"
                break
        else:
            lost_since = None
        robot.advance(cmd.steering_angle, step * sim.control_period, substeps, cmd.shift)
        step += 1
        t = step * sim.control_period
        if progress is not None and step % 100 == 0:
            progress(min(max(t_i.s / path.length, 0.0), 1.0))
    log = {c: np.array(vals, dtype=object if c == "status" else float) for c, vals in cols.items()}
    result = RunResult(scenario, path, log, termination, dict(statuses), controller_seconds=np.array(call_times),
                       estimates={k: np.array(v) for k, v in est_log.items()})
    result.metrics = segment_statistics(log["implement_s"], log["implement_error"], path.segments)
    return result
