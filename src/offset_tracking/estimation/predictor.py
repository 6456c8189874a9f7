"""The plant's models run forward, from plain numbers: the steering actuator driven by the
commands sent (dead time, dead band, lag, rate limit, saturation) and the kinematic bicycle with a
slip model per axle, at the plant's integration step, the steering angle averaged over each step
as the plant integrates it (:class:`~offset_tracking.plant.robot.Robot`). It is the shared core of
the estimator's propagation and of the delay compensation: on a noise-free plant whose model is
known, :meth:`Predictor.run` is the plant (tested to 1e-9).
"""

from __future__ import annotations

import bisect
import math

from ..plant.actuator import ActuatorParams
from ..plant.slip import GRAVITY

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
        span = t1 - t0
        if span <= 1e-12:
            return x, y, th, d
        h = self.step
        n = int(span / h + 1e-6)
        rest = span - n * h
        if rest > 1e-9:
            n += 1
        else:
            rest = h
        p = self.actuator
        limit, band, max_rate, dead = self.limit, p.dead_band, p.rate_limit, p.dead_time
        decay, mean_factor = self._decay, self._mean_factor
        L = self.wheelbase
        tan, cos, sin = math.tan, math.cos, math.sin
        times, values = self._times, self._values
        k = bisect.bisect_right(times, t0 - dead + 1e-9) - 1
        nk = len(times)
        u = values[k] if k >= 0 else self.initial_command
        # the next command's time (inf: none), the command clipped to the limit
        next_t = times[k + 1] if k + 1 < nk else math.inf
        target_u = -limit if u < -limit else (limit if u > limit else u)
        gnx, gny = GRAVITY * terrain[0], GRAVITY * terrain[1]
        if slip is not None:
            b_r, k_r, b_f, k_f = slip
            use_slip = True
        else:
            use_slip = False
        v2 = speed * speed
        ds_h = speed * h  # a full step's travel and largest angle change
        max_change_h = max_rate * h
        si = 0
        if samples is not None:
            while si < len(samples) and samples[si] < t0 - 1e-9:
                si += 1
            n_samples = len(samples)
        last = n - 1
        for i in range(n):
            tau = t0 + i * h
            while next_t <= tau - dead + 1e-9:
                k += 1
                u = values[k]
                target_u = -limit if u < -limit else (limit if u > limit else u)
                next_t = times[k + 1] if k + 1 < nk else math.inf
            if samples is not None:
                while si < n_samples and samples[si] < tau + 0.5 * h:
                    sampled.append(d)
                    si += 1
            # the actuator (SteeringActuator.step, with its mean over the step)
            target = target_u
            if abs(target - d) <= band:
                target = d
            if i < last or rest == h:
                if decay > 0.0:
                    new = target + (d - target) * decay
                    mean = target + (d - target) * mean_factor
                else:
                    new = mean = target
                max_change = max_change_h
                ds = ds_h
            else:
                dt = rest
                tc = p.time_constant
                if tc > 0:
                    dec = math.exp(-dt / tc)
                    new = target + (d - target) * dec
                    mean = target + (d - target) * (tc / dt) * (1.0 - dec)
                else:
                    new = mean = target
                max_change = max_rate * dt
                ds = speed * dt
            change = new - d
            if change > max_change or change < -max_change:
                change = max_change if change > 0 else -max_change
                mean = d + 0.5 * change
            d = d + change
            d = -limit if d < -limit else (limit if d > limit else d)
            mean = -limit if mean < -limit else (limit if mean > limit else mean)
            if use_slip:
                tm = tan(mean)
                a = gny * cos(th) - gnx * sin(th) - v2 * tm / L
                br = b_r + k_r * a
                bf = b_f + k_f * a
                b2 = br * br
                if b2 < 0.01:  # |β_R| < 0.1 rad: cos β_R and tan β_R by their series (to 6e-9)
                    dth = ds * (1.0 - 0.5 * b2 + b2 * b2 / 24.0) * (
                        tan(mean + bf) - br * (1.0 + b2 / 3.0 + 0.13333333333333333 * b2 * b2)) / L
                else:
                    dth = ds * cos(br) * (tan(mean + bf) - tan(br)) / L
            else:
                br = 0.0
                dth = ds * tan(mean) / L
            half = 0.5 * dth
            h2 = half * half
            # the chord 2 sin(Δθ/2)/κ = ds sinc(Δθ/2): its series to 1e-16 for |Δθ/2| < 0.01
            chord = ds * (1.0 - h2 / 6.0 * (1.0 - h2 / 20.0)) if h2 < 1e-4 else ds * sin(half) / half
            mid = th + br + half
            x += chord * cos(mid)
            y += chord * sin(mid)
            th += dth
        return x, y, th, d
