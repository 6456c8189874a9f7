"""The steering actuator: what turns a steering command into the wheels' actual angle.

The chain, in order (Autoware's simple simulator is the checklist)::

    command ─► dead time τ_d (FIFO) ─► saturation ±δ_max ─► dead band ─► first-order lag τ
            ─► rate limit |δ̇| ≤ δ̇_max ─► saturation ─► + bias ─► wheels
                                                      └─► + encoder noise ─► δ_m (measured)

* dead time: a command reaches the actuator ``dead_time`` seconds after it was issued (a FIFO of
  integration steps; before the first one arrives the actuator holds its initial angle);
* dead band: a target within ``dead_band`` rad of the current angle does not move it;
* bias: the wheels point ``bias`` rad to the left of what the actuator (and its encoder) believe,
  a misalignment the encoder cannot see;
* encoder noise: white, σ = ``encoder_noise`` rad, on the measured angle δ_m only.
"""

from __future__ import annotations

import collections
import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from ..parameters import Parameters

__all__ = ["ActuatorParams", "SteeringActuator", "ACTUATOR_PRESETS"]


#: Typical actuators (``control-laws.md`` §7): a small electric robot and a hydraulic tractor.
ACTUATOR_PRESETS: dict[str, dict[str, float]] = {
    "ideal": {"time_constant": 0.0, "rate_limit": 20.0},
    "electric_robot": {"time_constant": 0.2, "rate_limit": 0.5, "dead_time": 0.1, "dead_band": 0.002,
                       "bias": 0.0, "encoder_noise": math.radians(0.5)},
    "hydraulic_tractor": {"time_constant": 0.4, "rate_limit": 0.25, "dead_time": 0.25, "dead_band": 0.005,
                          "bias": 0.005, "encoder_noise": math.radians(1.0)},
}


class ActuatorParams(Parameters):
    """Steering actuator parameters (rad, s); a ``preset`` (:data:`ACTUATOR_PRESETS`) fills the
    fields not given. The saturation ±δ_max is the vehicle's steering limit
    (:class:`~offset_tracking.plant.vehicle.VehicleGeometry`), given to :class:`SteeringActuator`.

    Parameters
    ----------
    preset : {"ideal", "electric_robot", "hydraulic_tractor"}, optional
        Typical values for the fields not given.
    time_constant : float, default 0.3
        τ (s), first-order lag; 0 for none; in [0, 5].
    rate_limit : float, default 0.5
        δ̇_max (rad/s); in (0, 20].
    dead_time : float, default 0.0
        τ_d (s), delay between a command and its effect; in [0, 2].
    dead_band : float, default 0.0
        rad: a target this close to the current angle does not move it; in [0, 0.1].
    bias : float, default 0.0
        rad, the wheels off the believed angle (left-positive); in [−0.1, 0.1].
    encoder_noise : float, default 0.0
        rad, σ of the white noise on the measured angle; in [0, 0.1].
    """

    presets: ClassVar = ACTUATOR_PRESETS

    preset: Literal["ideal", "electric_robot", "hydraulic_tractor"] | None = Field(
        None, description="typical values for the fields not given")
    time_constant: float = Field(0.3, ge=0, le=5, description="τ (s), first-order lag; 0 for none")
    rate_limit: float = Field(0.5, gt=0, le=20, description="δ̇_max (rad/s)")
    dead_time: float = Field(0.0, ge=0, le=2, description="τ_d (s), delay between a command and its effect")
    dead_band: float = Field(0.0, ge=0, le=0.1, description="rad: a target this close to the current angle does "
                                                            "not move it")
    bias: float = Field(0.0, ge=-0.1, le=0.1, description="rad, the wheels off the believed angle (left-positive)")
    encoder_noise: float = Field(0.0, ge=0, le=0.1, description="rad, σ of the white noise on the measured angle")

    def ideal_timing(self) -> "ActuatorParams":
        """The same actuator without dead time (for a model that compensates it separately).

        Returns
        -------
        ActuatorParams
            A copy with ``dead_time = 0``.
        """
        return self.replace(dead_time=0.0)


class SteeringActuator:
    """Stateful steering actuator.

    ``angle`` is the actuator's angle (what a perfect encoder reads); the wheels point at
    ``angle + bias`` (:attr:`wheel_angle`). :meth:`measure` returns the noisy encoder reading.

    Parameters
    ----------
    params : ActuatorParams
        The actuator's parameters.
    initial_angle : float
        Angle (rad) at the start; the dead-time pipeline is filled with it.
    dt : float
        Integration step (s) the dead-time FIFO counts in.
    rng : numpy.random.Generator, optional
        Source of the encoder noise.
    limit : float
        δ_max (rad), the saturation of the command and of the angle (the vehicle's steering limit).
    """

    def __init__(self, params: ActuatorParams, initial_angle: float = 0.0, dt: float = 0.01,
                 rng: np.random.Generator | None = None, *, limit: float = 0.6) -> None:
        if not 0 < limit < math.pi / 2:
            raise ValueError(f"steering limit must be in (0, π/2) rad, got {limit}")
        self.params = params
        self.limit = float(limit)
        self.dt = float(dt)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self._delay_steps = int(round(params.dead_time / self.dt))
        self.reset(initial_angle)

    def reset(self, angle: float = 0.0) -> None:
        """Put the actuator at ``angle`` and fill the dead-time pipeline with it.

        Parameters
        ----------
        angle : float, default 0.0
            The actuator's angle (rad, left-positive); the wheels point at ``angle + bias``.
        """
        self.angle = float(angle)
        self.mean_angle = self.angle
        self._fifo: collections.deque[float] = collections.deque([self.angle] * self._delay_steps)

    @property
    def wheel_angle(self) -> float:
        """The angle the wheels actually have (rad): the actuator's angle plus the bias."""
        return self.angle + self.params.bias

    @property
    def mean_wheel_angle(self) -> float:
        """The wheels' angle (rad) averaged over the last :meth:`step`: what the kinematics integrate
        over that step (the end-of-step angle :attr:`wheel_angle` leads by half a step)."""
        return self.mean_angle + self.params.bias

    def measure(self) -> float:
        """The encoder's reading δ_m (rad).

        Returns
        -------
        float
            The actuator's angle plus the encoder's white noise (σ ``encoder_noise``); the bias is
            not seen.
        """
        sigma = self.params.encoder_noise
        return self.angle + (float(self.rng.normal(0.0, sigma)) if sigma > 0 else 0.0)

    def step(self, command: float, dt: float | None = None) -> float:
        """Advance by one integration step holding ``command`` (rad); returns the new wheel angle.

        ``dt`` defaults to the step the actuator was built for (the dead-time FIFO counts in those
        steps). The lag is integrated exactly (δ → δ_c + (δ − δ_c) e^(−dt/τ)); the rate limit then
        bounds the change to δ̇_max dt. :attr:`mean_angle` is the angle averaged over the step: the
        exact mean of the exponential, δ_c + (δ − δ_c)(τ/dt)(1 − e^(−dt/τ)), or the midpoint of a
        rate-limited (linear) move; without lag the angle jumps at the start of the step.

        Parameters
        ----------
        command : float
            The steering command (rad, left-positive), held over the step.
        dt : float, optional
            The step (s); default the actuator's ``dt``.

        Returns
        -------
        float
            The new wheel angle (rad): the actuator's angle plus the bias.
        """
        p = self.params
        limit = self.limit
        dt = self.dt if dt is None else dt
        if self._delay_steps:
            self._fifo.append(command)
            command = self._fifo.popleft()
        target = min(max(command, -limit), limit)
        if abs(target - self.angle) <= p.dead_band:
            target = self.angle
        old = self.angle
        if p.time_constant > 0:
            decay = math.exp(-dt / p.time_constant)
            new = target + (old - target) * decay
            mean = target + (old - target) * (p.time_constant / dt) * (1.0 - decay)
        else:
            new = mean = target
        max_change = p.rate_limit * dt
        change = new - old
        if abs(change) > max_change:
            change = math.copysign(max_change, change)
            mean = old + 0.5 * change
        self.angle = min(max(old + change, -limit), limit)
        self.mean_angle = min(max(mean, -limit), limit)
        return self.wheel_angle
