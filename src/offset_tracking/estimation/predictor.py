"""The plant's models run forward, from plain numbers: the steering actuator driven by the
commands sent (dead time, dead band, lag, rate limit, saturation) and the kinematic bicycle with a
slip model per axle, at the plant's integration step, the steering angle averaged over each step
as the plant integrates it (:class:`~offset_tracking.plant.robot.Robot`). It is the shared core of
the estimator's propagation and of the delay compensation: on a noise-free plant whose model is
known, :meth:`Predictor.run` is the plant (tested to 1e-9). Its loop is
:func:`.kernels.propagate`, compiled by Numba.
"""

from __future__ import annotations

import bisect
import math

import numpy as np

from ..plant.actuator import ActuatorParams
from .kernels import kernel, propagate

__all__ = ["Predictor"]


class Predictor:
    """The models (actuator driven by the commands, kinematics with the slip model) run forward.

    ``command(t, u)`` records a command; the actuator takes at time τ the latest command issued at
    or before τ − τ_d (the dead time's FIFO), the initial angle before the first one.

    Parameters
    ----------
    wheelbase : float
        L (m).
    actuator : ActuatorParams
        The actuator's model, with its dead time.
    step : float, default 0.01
        s, the integration step (the plant's, for an exact prediction).
    initial_command : float, default 0.0
        The command in force before the first one recorded (the actuator's angle at the start).
    limit : float, default 0.6
        δ_max (rad), the saturation of the command and of the angle (the vehicle's steering limit).
    """

    def __init__(self, wheelbase: float, actuator: ActuatorParams, step: float = 0.01,
                 initial_command: float = 0.0, *, limit: float = 0.6) -> None:
        self.wheelbase = float(wheelbase)
        self.actuator = actuator
        self.limit = float(limit)
        self.step = float(step)
        tc = actuator.time_constant
        self._decay = math.exp(-self.step / tc) if tc > 0 else 0.0
        self._mean_factor = (tc / self.step) * (1.0 - self._decay) if tc > 0 else 0.0
        self._constants = (self.step, self.limit, actuator.dead_band, actuator.rate_limit, actuator.dead_time,
                           self._decay, self._mean_factor, float(tc), self.wheelbase)
        self._kernel = kernel("propagate")
        self._pair = kernel("propagate_pair")
        self._compiled = self._kernel is not propagate  # (then it reads the commands from arrays)
        if self._compiled:  # (an array's type is read faster than a tuple's at each call)
            self._constants = np.array(self._constants)
        self.reset(initial_command)

    def reset(self, initial_command: float = 0.0) -> None:
        """Forget the commands.

        Parameters
        ----------
        initial_command : float, default 0.0
            rad, the command in force before the next one recorded.
        """
        self.initial_command = float(initial_command)
        self._times: list[float] = []
        self._values: list[float] = []
        if self._compiled:  # the same, as arrays for the compiled loop (rows: times, values)
            self._buffer = np.empty((2, 64))
            self._rows = (self._buffer[0], self._buffer[1])  # (the whole rows: a slice per call costs more)

    @property
    def last_command(self) -> float:
        """The latest command recorded (rad), or the initial one."""
        return self._values[-1] if self._values else self.initial_command

    def command(self, t: float, u: float) -> None:
        """Record a command.

        Parameters
        ----------
        t : float
            s, when it was issued (commands come in time order).
        u : float
            rad, the command.

        Raises
        ------
        ValueError
            For a command older than the last one.
        """
        if self._times and t < self._times[-1]:
            raise ValueError(f"commands must come in time order ({t} after {self._times[-1]})")
        self._times.append(float(t))
        self._values.append(float(u))
        if self._compiled:
            n = len(self._times)
            if n > self._buffer.shape[1]:
                self._buffer = np.concatenate([self._buffer, np.empty_like(self._buffer)], axis=1)
                self._rows = (self._buffer[0], self._buffer[1])
            self._buffer[0, n - 1] = t
            self._buffer[1, n - 1] = u

    def command_at(self, t: float) -> float:
        """The command in force at ``t``.

        Parameters
        ----------
        t : float
            s.

        Returns
        -------
        float
            rad, the command issued last at or before ``t`` (the initial one before the first).
        """
        k = bisect.bisect_right(self._times, t + 1e-9) - 1
        return self._values[k] if k >= 0 else self.initial_command

    def forget_before(self, t: float) -> None:
        """Drop the commands no propagation from ``t`` on can need (one is kept as the one in force).

        Parameters
        ----------
        t : float
            s, the earliest start of a propagation to come.
        """
        k = bisect.bisect_right(self._times, t - self.actuator.dead_time) - 1
        if k > 0:
            del self._times[:k]
            del self._values[:k]
            if self._compiled:
                n = len(self._times)
                self._buffer[:, :n] = self._buffer[:, k:k + n].copy()

    def run(self, x: float, y: float, th: float, d: float, t0: float, t1: float, speed: float,
            slip: tuple[float, float, float, float] | None, terrain: tuple[float, float],
            samples: list[float] | None = None, sampled: list[float] | None = None) -> tuple[float, float, float, float]:
        """Propagate the state through the models with the commands recorded.

        Parameters
        ----------
        x, y, th, d : float
            The state at ``t0``: the pose of O (m, m, rad) and the actuator's angle (rad).
        t0, t1 : float
            s, from and to.
        speed : float
            m/s at O, held.
        slip : tuple of float or None
            (b_R, k_R, b_F, k_F) of the slip model, or None (no slip).
        terrain : tuple of float
            (n_x, n_y), the terrain normal's horizontal part in the world.
        samples : list of float, optional
            Increasing times; the actuator's angle at each of them in [t0, t1) is appended to
            ``sampled``.
        sampled : list of float, optional
            Where those angles go.

        Returns
        -------
        tuple of float
            (X, Y, θ, δ) at ``t1``.
        """
        b_r, k_r, b_f, k_f = slip if slip is not None else _NO_SLIP
        if self._compiled and not samples:  # (every call but the filter's own propagation)
            buffer_t, buffer_u = self._rows
            x, y, th, d, _ = self._kernel(x, y, th, d, t0, t1, speed, slip is not None, b_r, k_r, b_f, k_f, terrain[0],
                                          terrain[1], buffer_t, buffer_u, len(self._times), self.initial_command,
                                          self._constants, _NO_SAMPLES, 0, _NO_SAMPLES)
            return x, y, th, d
        si = 0
        if samples:
            while si < len(samples) and samples[si] < t0 - 1e-9:
                si += 1
        left = len(samples) - si if samples else 0
        if self._compiled:  # the compiled loop reads arrays
            commands = self._rows
            samples, out = (np.array(samples, dtype=float), np.empty(left)) if left else (_NO_SAMPLES, _NO_SAMPLES)
        else:
            commands, samples, out = (self._times, self._values), samples or (), [0.0] * left
        x, y, th, d, m = self._kernel(x, y, th, d, t0, t1, speed, slip is not None, b_r, k_r, b_f, k_f, terrain[0],
                                      terrain[1], *commands, len(self._times), self.initial_command, self._constants,
                                      samples, si, out)
        if m:
            sampled.extend(out[:m].tolist() if self._compiled else out[:m])
        return x, y, th, d


    def run_pair(self, state: tuple, t0: float, t1: float, slip: tuple[float, float, float, float] | None,
                 ahead: tuple | None, ta0: float, ta1: float, ahead_slip: tuple[float, float, float, float] | None,
                 speed: float, terrain: tuple[float, float]) -> tuple[tuple, tuple]:
        """Two runs in one call (:func:`.kernels.propagate_pair`): the same numbers as two calls of
        :meth:`run`.

        Parameters
        ----------
        state : tuple of float
            (X, Y, θ, δ) at ``t0``: m, m, rad, rad.
        t0, t1 : float
            s, the first run's span.
        slip : tuple of float or None
            Its slip model (b_R, k_R, b_F, k_F), or None.
        ahead : tuple of float or None
            The second run's state at ``ta0``; None: the first run's end.
        ta0, ta1 : float
            s, the second run's span.
        ahead_slip : tuple of float or None
            Its slip model (None exactly when ``slip`` is None).
        speed : float
            m/s at O, held.
        terrain : tuple of float
            (n_x, n_y), the terrain normal's horizontal part.

        Returns
        -------
        tuple of tuple
            The two ends, (X, Y, θ, δ) each.
        """
        if not self._compiled:
            now = self.run(*state, t0, t1, speed, slip, terrain)
            return now, self.run(*(now if ahead is None else ahead), ta0, ta1, speed, ahead_slip, terrain)
        buffer_t, buffer_u = self._rows
        out = self._pair(*state, t0, t1, *(slip if slip is not None else _NO_SLIP), *(ahead or state), ta0, ta1,
                         ahead is None, *(ahead_slip if ahead_slip is not None else _NO_SLIP), slip is not None, speed,
                         terrain[0], terrain[1], buffer_t, buffer_u, len(self._times), self.initial_command,
                         self._constants)
        return out[:4], out[4:]


_NO_SAMPLES = np.empty(0)
_NO_SLIP = (0.0, 0.0, 0.0, 0.0)
