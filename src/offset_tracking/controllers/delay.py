"""Delay awareness: feed a law the state predicted over the known delays (as Autoware's MPC does).

A command issued now acts on the wheels only after the actuator's dead time τ_d, and the pose the
robot measured is already ``measurement_age`` seconds old (GNSS latency and rate). The wrapper
predicts the robot's pose at (now + τ_d) from the measured pose: over the measurement's age with
the measured steering angle held, then over τ_d with the actuator model (lag, rate limit) driven
by the commands already issued and still in the dead-time pipeline. It projects the predicted rear
axle and implement on the path with trackers of its own and gives the wrapped law that
observation. No slip is predicted (the law's slip observer, if any, sees the predicted state).
"""

from __future__ import annotations

import collections
import math

from ..plant.actuator import ActuatorParams, SteeringActuator
from ..plant.vehicle import Pose, bicycle_step
from .base import Controller, Observation, Status
from .observation import Observer

__all__ = ["DelayCompensated"]

_STEP = 0.01  # s, integration step of the prediction
_MAX_AGE = 2.0  # s: an older measurement is predicted over this much at most (it is stale anyway)


class DelayCompensated(Controller):
    """Wraps ``law``; ``actuator`` is the model of the actuator, with its dead time."""

    def __init__(self, law: Controller, actuator: ActuatorParams) -> None:
        super().__init__(law.geometry, law.implement)
        self.law = law
        self.actuator = actuator
        self.name = f"{law.name}+delay"
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.law.reset()
        self._issued: collections.deque[tuple[float, float]] = collections.deque()
        self._observer: Observer | None = None

    def prepare(self, path, speed: float, exact: bool = False) -> None:
        """The wrapped law's :meth:`~offset_tracking.controllers.base.Controller.prepare`.

        Parameters
        ----------
        path : Path
            The reference path.
        speed : float
            The planned speed (m/s).
        exact : bool, default False
            Whether the measurements are exact.
        """
        self.law.prepare(path, speed, exact)

    def predict(self, obs: Observation) -> Observation:
        """The observation predicted at now + τ_d (see the module docstring)."""
        dead = self.actuator.dead_time
        L = self.geometry.wheelbase
        pose = Pose(obs.position_x, obs.position_y, obs.heading)
        v = obs.speed
        n_age = int(round(min(max(obs.measurement_age, 0.0), _MAX_AGE) / _STEP))
        for _ in range(n_age):
            pose = bicycle_step(pose, v, obs.steering_measured, L, _STEP)
        act = SteeringActuator(self.actuator.ideal_timing(), obs.steering_measured, _STEP,
                               limit=self.geometry.steering_limit)
        n_dead = int(round(dead / _STEP))
        # the commands still in the pipeline: issued in (now − τ_d, now], reaching the wheels in order
        for k in range(n_dead):
            t_issue = obs.time - dead + (k + 1) * _STEP
            command = self._command_at(t_issue)
            act.step(command)
            pose = bicycle_step(pose, v, act.mean_angle, L, _STEP)
        if self._observer is None or self._observer.path is not obs.path:
            self._observer = Observer(obs.path, self.implement, rear_s=obs.s, implement_s=obs.implement_s)
        predicted = self._observer.observe(pose, act.angle, v, obs.time + dead, 0.0, obs.stale)
        # lost and past the end are the measurement's verdicts (the predicted pose is not measured)
        predicted.lost, predicted.past_end = obs.lost, obs.past_end
        return predicted

    def _command_at(self, t: float) -> float:
        """The command in force at time ``t`` (the last issued at or before it)."""
        command = self._issued[0][1] if self._issued else 0.0
        for when, value in self._issued:
            if when <= t + 1e-9:
                command = value
            else:
                break
        return command

    def _steer(self, obs: Observation) -> tuple[float, Status, str]:
        if obs.path is None or not all(map(math.isfinite, (obs.position_x, obs.position_y, obs.heading))):
            cmd = self.law.compute(obs)
        else:
            cmd = self.law.compute(self.predict(obs))
        self._issued.append((obs.time, cmd.steering_angle))
        while len(self._issued) > 1 and self._issued[1][0] <= obs.time - self.actuator.dead_time - 1.0:
            self._issued.popleft()
        return cmd.steering_angle, cmd.status, cmd.detail
