"""Replay a law open-loop on a logged run: what it would have commanded, observation by
observation, built exactly as the simulator builds it (:class:`~offset_tracking.controllers.Observer`),
on the logged poses or, with a state estimator (:class:`~offset_tracking.estimation.Estimator`, the
simulator's), on its estimates from them.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Any, Mapping

import numpy as np

from ..controllers import LAWS, Controller, LawParams, Observer, default_params, make_controller
from ..estimation import Estimator
from ..geometry.path import Path
from ..io.rosbag import write_bag
from ..io.run import LoggedRun
from ..io.tables import write_log_csv
from ..plant.actuator import ActuatorParams
from ..plant.vehicle import Implement, Pose, VehicleGeometry
from ..scenario.schema import MAX_CONTROL_STEPS
from .evaluate import track

__all__ = ["ReplayResult", "replay"]


@dataclass
class ReplayResult:
    """What a law would have commanded on a logged run (open loop: the robot did what it did).

    ``log`` has one row per control step (steps without a finite pose are left out): ``t`` (s),
    ``sample`` (index of the logged pose used), ``x``, ``y``, ``heading`` (that pose),
    ``steering_command`` (rad, the law's), ``status``, ``detail``, the errors the law saw
    (``lateral_error``, ``heading_error``, ``implement_error``, ``s``, ``implement_s``), its inputs
    (``steering_measured``, ``speed``, ``measurement_age``), and ``logged_command`` (the run's own
    command at that sample, NaN if none). With an estimator, ``x``, ``y``, ``heading`` and
    ``steering_measured`` are its estimate at the step, and ``estimates`` holds its output per step
    (``t``, the state, ``covariance``; as ``RunResult.estimates``, e.g. for
    :func:`~offset_tracking.estimation.carry_over`).
    """

    log: dict[str, np.ndarray]
    statuses: dict[str, int]
    law: str
    run: LoggedRun | None = None
    """The logged run replayed (its frame and start time go into a bag)."""
    estimates: dict[str, np.ndarray] = field(default_factory=dict)
    """The estimator's output per step (empty without one)."""

    def write_csv(self, file: str | FilePath) -> FilePath:
        """The replay's log as CSV, one row per control step (columns as in ``log``)."""
        write_log_csv(self.log, file, list(self.log))
        return FilePath(file)

    def write_bag(self, file: str | FilePath, storage: str = "mcap") -> FilePath:
        """The replay as a rosbag2 (:func:`~offset_tracking.io.rosbag.write_bag`), one message per
        control step: the pose used (``/odom``, and ``/fix`` when the log was geographic), the
        logged steering and speed (``/steering/measured``), the law's commands as
        ``AckermannDriveStamped`` (``/cmd_ackermann``) and the errors it saw as ``TrackingError``."""
        run = self.run
        steps = LoggedRun(self.log["t"], self.log["x"], self.log["y"], self.log["heading"],
                          steering=self.log["steering_measured"], speed=self.log["speed"],
                          steering_command=self.log["steering_command"], status=self.log["status"],
                          frame=run.frame if run is not None else None,
                          source=f"replay of {self.law}", start_time=run.start_time if run is not None else 0.0)
        return write_bag(file, steps, errors=self.log, storage=storage)

    def command_difference(self) -> float:
        """max |replayed − logged command| (rad) over the steps where both exist (NaN if none)."""
        d = np.abs(self.log["steering_command"] - self.log["logged_command"])
        d = d[np.isfinite(d)]
        return float(d.max()) if d.size else math.nan


def _controller_for(controller: Controller | str | LawParams, implement: Implement,
                    geometry: VehicleGeometry | None, params: Mapping[str, Any] | None,
                    actuator: ActuatorParams | None, control_period: float) -> Controller:
    if isinstance(controller, Controller):
        if controller.implement != implement:
            raise ValueError(f"the controller was built for {controller.implement}, the replay is for {implement}")
        return controller
    if isinstance(controller, str):
        if controller not in LAWS:
            raise ValueError(f"unknown law {controller!r}; known: {', '.join(LAWS)}")
        law_params = default_params(controller, implement)
    else:
        law_params = controller
    if params:
        law_params = type(law_params).model_validate({**law_params.model_dump(), **params})
    if geometry is None:
        raise ValueError("replaying a law by name or parameters needs geometry=VehicleGeometry(wheelbase, "
                         "steering_limit)")
    return make_controller(law_params, geometry, implement, actuator, control_period)


def replay(run: LoggedRun, path: Path, implement: Implement, controller: Controller | str | LawParams, *,
           geometry: VehicleGeometry | None = None, params: Mapping[str, Any] | None = None,
           actuator: ActuatorParams | None = None, period: float | None = None, lost_distance: float = 2.0,
           stale_after: float = math.inf, estimator: Estimator | None = None) -> ReplayResult:
    """Run a law open-loop on a logged run: at each control step build the :class:`Observation`
    exactly as :func:`~offset_tracking.simulation.simulate` does (the logged pose projected by
    trackers that follow it, the logged steering angle as δ_m, the logged speed; or, with an
    ``estimator``, its estimate) and record what the law commands and its status.

    Parameters
    ----------
    run : LoggedRun
        The logged run, in ``path``'s frame (pose of the rear-axle centre O, steering, speed).
    path : Path
        The reference path.
    implement : Implement
        The implement point I = (I_s, I_y) (m, robot frame).
    controller : Controller or str or LawParams
        A :class:`Controller` (reset first; built for ``implement``), a law name (with its default
        parameters for this implement, updated by ``params``), or a law's parameters (updated by
        ``params`` too).
    geometry : VehicleGeometry, optional
        The robot a law built here is for; required then (unused with a :class:`Controller`).
    params : mapping, optional
        Parameter name → value, changing the parameters of a law built here.
    actuator : ActuatorParams, optional
        The plant a model-based law built here believes.
    period : float, optional
        Control period (s). None: one step per logged sample, the pose fresh (age 0); a number:
        steps at t_0 + k·period on the latest logged sample at or before each step (zero-order
        hold, as the simulator's latest fix), ``measurement_age`` = step time − sample time. A law
        built here gets it as its control period (None: the median interval of the samples).
    lost_distance : float, default 2.0
        m from the path beyond which the law is told it is lost.
    stale_after : float, default inf
        s; an older pose is flagged stale to the law.
    estimator : Estimator, optional
        The state estimator between the log and the law (reset first), fed as the simulator feeds
        it: at each step the logged speed, steering angle and, once per sample, its pose as a fix
        taken at the sample's time; the law then sees the estimate brought to the step (age 0), and
        the estimator's actuator model is driven by the logged commands (the law's where the log has
        none), since the robot did what those commands made it do. A log has no roll and pitch:
        no terrain compensation.

    Returns
    -------
    ReplayResult
        One row per control step (the pose used, the law's command and status, the errors and
        inputs it saw, the logged command), the statuses, the law's name and the run.

    Raises
    ------
    ValueError
        A controller built for another implement, an unknown law, a law to build without
        ``geometry``, or a period not > 0 or making more than
        :data:`~offset_tracking.scenario.schema.MAX_CONTROL_STEPS` steps.

    Notes
    -----
    A simulated run logged without sensor effects, replayed with the same controller, reproduces the
    simulation's commands: the simulator's controller sees the pose and the encoder at the start of
    each control period, which is what its log records.
    """
    steps = np.median(np.diff(run.t)) if len(run) > 1 else 0.05
    ctrl = _controller_for(controller, implement, geometry, params, actuator, float(period or steps or 0.05))
    ctrl.reset()
    if period is None:
        times = run.t
        indices = np.arange(len(run))
    else:
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period must be > 0 s and finite, got {period}")
        count = math.floor((run.t[-1] - run.t[0]) / period + 1e-9) + 1
        if count > MAX_CONTROL_STEPS:
            raise ValueError(f"period: {period:g} s over the log's {run.t[-1] - run.t[0]:.6g} s makes {count} steps, "
                             f"more than {MAX_CONTROL_STEPS}: give a longer period")
        times = run.t[0] + period * np.arange(count)
        indices = np.searchsorted(run.t, times + 1e-12, side="right") - 1
    keys = ("t", "sample", "x", "y", "heading", "steering_command", "lateral_error", "heading_error",
            "implement_error", "s", "implement_s", "steering_measured", "speed", "measurement_age", "logged_command")
    log: dict[str, list] = {k: [] for k in (*keys, "status", "detail")}
    statuses: collections.Counter[str] = collections.Counter()
    observer = Observer(path, implement, lost_distance)
    if estimator is not None:
        estimates = _replay_estimated(run, ctrl, estimator, observer, times, indices, stale_after, keys, log, statuses)
        out = {k: np.array(v, dtype=object if k in ("status", "detail") else float) for k, v in log.items()}
        out["sample"] = out["sample"].astype(int)
        return ReplayResult(out, dict(statuses), getattr(ctrl, "name", type(ctrl).__name__), run, estimates)
    for step, i, pose, rear, point in track(run, path, implement, lost_distance, indices, observer):
        t = float(times[step])
        age = t - float(run.t[i])
        obs = observer.observation(rear, point, pose, float(run.steering[i]), float(run.speed[i]), t, age,
                                   age > stale_after)
        cmd = ctrl.compute(obs)
        statuses[cmd.status.value] += 1
        for key, value in zip(keys, (t, i, pose.x, pose.y, pose.heading, cmd.steering_angle, rear.lateral_error, rear.heading_error,
                                     point.lateral_error, rear.s, point.s, run.steering[i], run.speed[i], age,
                                     run.steering_command[i])):
            log[key].append(value)
        log["status"].append(cmd.status.value)
        log["detail"].append(cmd.detail)
    out = {k: np.array(v, dtype=object if k in ("status", "detail") else float) for k, v in log.items()}
    out["sample"] = out["sample"].astype(int)
    return ReplayResult(out, dict(statuses), getattr(ctrl, "name", type(ctrl).__name__), run)


def _replay_estimated(run: LoggedRun, ctrl: Controller, estimator: Estimator, observer: Observer, times: np.ndarray,
                      indices: np.ndarray, stale_after: float, keys: tuple[str, ...], log: dict[str, list],
                      statuses: collections.Counter) -> dict[str, np.ndarray]:
    """The replay's steps with ``estimator`` between the log and the law (see :func:`replay`)."""
    estimator.reset()
    rows: dict[str, list] = {}
    fed = -1
    for step, i in enumerate(indices):
        t, i = float(times[step]), int(i)
        speed, angle = float(run.speed[i]), float(run.steering[i])
        estimator.speed(t, speed)  # non-finite values are ignored
        estimator.encoder(t, angle)
        if i != fed:  # a sample is one fix, taken at its time
            fed = i
            logged = run.pose(i)
            estimator.fix(float(run.t[i]), logged.x, logged.y, logged.heading)
        est = estimator.estimate(t)
        if est is None:  # no finite pose yet
            continue
        pose = Pose(est.x, est.y, est.heading)
        rear, point = observer.project(pose)
        age = t - float(run.t[i])
        obs = observer.observation(rear, point, pose, est.steering, speed, t, 0.0, age > stale_after, est)
        cmd = ctrl.compute(obs)
        logged_command = float(run.steering_command[i])
        estimator.command(t, logged_command if math.isfinite(logged_command) else cmd.steering_angle)
        statuses[cmd.status.value] += 1
        for key, value in zip(keys, (t, i, pose.x, pose.y, pose.heading, cmd.steering_angle, rear.lateral_error,
                                     rear.heading_error, point.lateral_error, rear.s, point.s, est.steering,
                                     speed, age, logged_command)):
            log[key].append(value)
        log["status"].append(cmd.status.value)
        log["detail"].append(cmd.detail)
        for key, value in est.row().items():
            rows.setdefault(key, []).append(value)
    return {k: np.array(v) for k, v in rows.items()}
