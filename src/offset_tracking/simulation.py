"""Closed-loop simulation: scenario → run → log and metrics.

One control step, every ``control_period`` seconds::

    latest GNSS fix, encoder reading ──► projections of the *measured* O and I ──► Observation
              ──► controller ──► steering command, held for the control period, during which
    the actuator (dead time, lag, rate limit, bias), the sideslip and the kinematic bicycle model
    advance by ``integration_step``, and the GNSS receiver takes its fixes of the true pose.

The log records the *true* errors (the exact implement error of the true pose, for the metrics)
beside what the controller saw. Every random effect draws from its own stream of one seed
(``simulation.seed``), so switching one effect on does not change the noise of another.

The run ends when the implement's foot point reaches the end of the path ("end"), when the robot
has been lost for ``lost_timeout`` seconds ("lost_path"; a single outlier fix does not end it), or
after ``max_time`` ("timeout").
"""

from __future__ import annotations

import collections
import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Callable

import numpy as np

from .actuator import SteeringActuator
from .controllers.base import Controller, Observation, Status
from .metrics import segment_statistics
from .path import Path, PathTracker, Projection
from .scenario import Scenario
from .sensors import GNSSReceiver
from .vehicle import Pose, bicycle_step, implement_error

__all__ = ["RunResult", "LOG_COLUMNS", "simulate", "initial_pose", "make_observation", "read_log", "write_log_csv"]

#: Columns of the run log, with units.
LOG_COLUMNS = {
    "t": "s, time",
    "s": "m, arc length of the rear axle's foot point",
    "x": "m, rear-axle centre, world x (east)",
    "y": "m, rear-axle centre, world y (north)",
    "heading": "rad, robot heading, CCW from +x",
    "steering_command": "rad, commanded steering angle",
    "steering_actual": "rad, actual steering angle",
    "lateral_error": "m, y: signed distance of the rear axle to the path, left-positive",
    "heading_error": "rad, θ̃ = wrap(θ − θ_Γ(s))",
    "implement_error": "m, e_I: exact signed distance of the implement to the path",
    "implement_s": "m, arc length of the implement's foot point",
    "implement_x": "m, implement, world x",
    "implement_y": "m, implement, world y",
    "implement_error_measured": "m, e_I as the controller computed it from the measured pose",
    "steering_measured": "rad, δ_m: the encoder's reading",
    "rear_slip": "rad, β_R of the plant",
    "front_slip": "rad, β_F of the plant",
    "measurement_age": "s, age of the GNSS fix the controller used",
    "status": "controller status of the step",
}


@dataclass
class RunResult:
    """The outcome of one run."""

    scenario: Scenario
    path: Path
    log: dict[str, np.ndarray]
    termination: str
    statuses: dict[str, int]
    metrics: dict[str, dict[str, float]] = field(default_factory=dict)
    controller_seconds: np.ndarray = field(default_factory=lambda: np.empty(0))
    """Wall time (s) of each ``controller.compute`` call."""

    def write_csv(self, file: str | FilePath) -> None:
        """Write the log as CSV (one row per control step; columns and units in ``LOG_COLUMNS``)."""
        write_log_csv(self.log, file)


def write_log_csv(log: dict[str, np.ndarray], file: str | FilePath, columns: list[str] | None = None) -> None:
    """Write a run log (one row per step; ``columns`` default: ``LOG_COLUMNS``) as CSV, floats in
    full precision, text (``status``) as is."""
    file = FilePath(file)
    file.parent.mkdir(parents=True, exist_ok=True)
    cols = list(LOG_COLUMNS) if columns is None else list(columns)
    with file.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(cols)
        for i in range(len(log["t"])):
            writer.writerow([v if isinstance(v := log[c][i], str) else repr(float(v)) for c in cols])


def read_log(file: str | FilePath) -> dict[str, np.ndarray]:
    """Read a log written by :meth:`RunResult.write_csv`."""
    with FilePath(file).open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    return {c: np.array([r[c] for r in rows], dtype=object if c == "status" else float) for c in LOG_COLUMNS}


def make_observation(path: Path, rear: Projection, implement: Projection, pose: Pose, steering_measured: float,
                     speed: float, time: float, measurement_age: float = 0.0, stale: bool = False) -> Observation:
    """What a controller sees at one step: the projections of the measured rear axle O (``rear``)
    and implement (``implement``, whose ``lateral_error`` is e_I) onto ``path``, the measured pose of
    O (m, m, rad, world frame), the measured steering angle δ_m (rad), the speed (m/s at O), the
    time (s), and the age (s) of the pose measurement. Shared by the simulator, the replay of a
    log and the ROS adapter, so all three feed a law the same way."""
    s_o = rear.s
    return Observation(
        lateral_error=rear.lateral_error,
        heading_error=rear.heading_error,
        curvature=rear.curvature,
        implement_error=implement.lateral_error,
        steering_measured=steering_measured,
        speed=speed,
        s=s_o,
        curvature_ahead=lambda d: path.curvature(s_o + d),
        lost=rear.lost or implement.lost,
        past_end=implement.past_end,
        time=time,
        position_x=pose.x,
        position_y=pose.y,
        heading=pose.heading,
        implement_s=implement.s,
        path=path,
        measurement_age=measurement_age,
        stale=stale,
    )


def initial_pose(scenario: Scenario, path: Path) -> Pose:
    """The start of the run: the implement at ``initial.implement_s`` moved ``lateral_offset`` to the
    left of the path, the robot heading ``heading_error`` off the path's heading there. With zero
    offsets this puts the implement on the path with zero heading error (exactly so on a straight
    start, which is the usual case)."""
    ini = scenario.initial
    px, py, th, _ = path.pose(ini.implement_s)
    ix = px - ini.lateral_offset * math.sin(th)
    iy = py + ini.lateral_offset * math.cos(th)
    return scenario.implement_point().rear_axle_from(ix, iy, th + ini.heading_error)


def simulate(scenario: Scenario, controller: Controller | None = None,
             progress: Callable[[float], None] | None = None) -> RunResult:
    """Run ``scenario`` in closed loop.

    Parameters
    ----------
    scenario: the validated scenario.
    controller: a controller to use instead of the scenario's own (same interface).
    progress: called now and then with the fraction of the path done (0..1).
    """
    path = scenario.build_path()
    geometry = scenario.geometry()
    implement = scenario.implement_point()
    if controller is None:
        controller = scenario.build_controller()
    controller.reset()
    sim = scenario.simulation
    streams = np.random.SeedSequence(sim.seed).spawn(2)
    actuator = SteeringActuator(scenario.actuator_params(), 0.0, sim.integration_step,
                                np.random.default_rng(streams[0]))
    gnss = GNSSReceiver(scenario.gnss_params(), np.random.default_rng(streams[1]))
    slip = scenario.slip_params()
    pose = initial_pose(scenario, path)
    s_i0 = scenario.initial.implement_s
    s_o0 = s_i0 - implement.longitudinal
    # trackers of what the controller sees (measured pose) and of the truth (for the log)
    tracker_o = PathTracker(path, sim.lost_distance, initial_s=s_o0)
    tracker_i = PathTracker(path, sim.lost_distance, initial_s=s_i0)
    ideal_sensors = gnss.params.ideal
    true_o = tracker_o if ideal_sensors else PathTracker(path, math.inf, initial_s=s_o0)
    true_i = tracker_i if ideal_sensors else PathTracker(path, math.inf, initial_s=s_i0)
    dt = sim.integration_step
    substeps = int(round(sim.control_period / dt))
    v = sim.speed
    t_max = sim.max_time if sim.max_time is not None else 3.0 * path.length / v + 30.0
    cols = {c: [] for c in LOG_COLUMNS}
    statuses: collections.Counter[str] = collections.Counter()
    call_times: list[float] = []
    t = 0.0
    step = 0
    beta_r = beta_f = 0.0
    lost_since: float | None = None
    termination = "timeout"
    gnss.update(0.0, pose)
    while t <= t_max + 1e-9:
        fix = gnss.latest()
        measured = fix.pose
        age = t - fix.time
        steering_measured = actuator.measure()
        p_o = tracker_o.project(measured.x, measured.y, measured.heading)
        p_i = implement_error(tracker_i, measured, implement)
        if ideal_sensors:
            t_o, t_i = p_o, p_i
        else:
            t_o = true_o.project(pose.x, pose.y, pose.heading)
            t_i = implement_error(true_i, pose, implement)
        if t_i.s >= path.length:
            termination = "end"
            break
        obs = make_observation(path, p_o, p_i, measured, steering_measured, v, t, age,
                               age > gnss.params.stale_after)
        tic = time.perf_counter()
        cmd = controller.compute(obs)
        call_times.append(time.perf_counter() - tic)
        statuses[cmd.status.value] += 1
        ix, iy = implement.position(pose)
        for key, value in (
            ("t", t), ("s", t_o.s), ("x", pose.x), ("y", pose.y), ("heading", pose.heading),
            ("steering_command", cmd.steering_angle), ("steering_actual", actuator.wheel_angle),
            ("lateral_error", t_o.lateral_error), ("heading_error", t_o.heading_error),
            ("implement_error", t_i.lateral_error), ("implement_s", t_i.s),
            ("implement_x", ix), ("implement_y", iy), ("implement_error_measured", p_i.lateral_error),
            ("steering_measured", steering_measured), ("rear_slip", beta_r), ("front_slip", beta_f),
            ("measurement_age", age), ("status", cmd.status.value),
        ):
            cols[key].append(value)
        if cmd.status is Status.LOST_PATH:
            lost_since = t if lost_since is None else lost_since
            if t - lost_since >= sim.lost_timeout - 1e-9:
                termination = "lost_path"
                break
        else:
            lost_since = None
        for j in range(substeps):
            delta = actuator.step(cmd.steering_angle)
            if slip.active:
                beta_r, beta_f = slip.sideslip(v, delta, pose.heading, geometry.wheelbase)
            pose = bicycle_step(pose, v, delta, geometry.wheelbase, dt, beta_r, beta_f)
            gnss.update(step * sim.control_period + (j + 1) * dt, pose)
        step += 1
        t = step * sim.control_period
        if progress is not None and step % 100 == 0:
            progress(min(max(t_i.s / path.length, 0.0), 1.0))
    log = {c: np.array(vals, dtype=object if c == "status" else float) for c, vals in cols.items()}
    result = RunResult(scenario, path, log, termination, dict(statuses),
                       controller_seconds=np.array(call_times))
    result.metrics = segment_statistics(log["implement_s"], log["implement_error"], path.segments)
    return result
