"""A side-shift frame: an actuator that moves the implement's working point sideways.

The shift σ (m, + to the left) is added to the working point's lateral offset in the frame of what
carries it: the robot's frame for a mounted implement (I = (I_s, I_y + σ)), the implement's own
frame for a towed one (w_y + σ). The actuator is the steering actuator's chain with metres in
place of radians (:class:`~offset_tracking.plant.actuator.SteeringActuator` does the work)::

    command ─► dead time ─► saturation ±stroke ─► dead band ─► first-order lag ─► rate limit
            ─► saturation ±stroke ─► shift σ ─► + sensor noise ─► σ_m (measured)
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from ..parameters import Parameters
from .actuator import ActuatorParams, SteeringActuator

__all__ = ["SideShiftParams", "SideShift", "at_stroke_end"]


def at_stroke_end(position, stroke: float):
    """Whether a shift ``position`` (m; a float or an array) is at either end of a ±``stroke`` (m):
    within 1 % of the stroke of it.

    Parameters
    ----------
    position : float or numpy.ndarray
        σ (m).
    stroke : float
        The stroke (m, > 0).

    Returns
    -------
    bool or numpy.ndarray
        True where |σ| ≥ 0.99 stroke.
    """
    return np.abs(position) >= 0.99 * stroke


class SideShiftParams(Parameters):
    """A side-shift frame's actuator and position sensor (m, s).

    Parameters
    ----------
    stroke : float, default 0.15
        m: the shift moves within ±stroke of the centre; in (0, 1].
    time_constant : float, default 0.1
        τ_σ (s), first-order lag; 0 for none; in [0, 5].
    rate_limit : float, default 0.3
        m/s, the fastest the shift moves; in (0, 5].
    dead_time : float, default 0.0
        s, delay between a command and its effect; in [0, 1].
    dead_band : float, default 0.0
        m: a target this close to the current position does not move it; in [0, 0.05].
    sensor_noise : float, default 0.0
        m, σ of the white noise of the position sensor; in [0, 0.05].
    """

    stroke: float = Field(0.15, gt=0, le=1.0, description="m: the shift moves within ±stroke")
    time_constant: float = Field(0.1, ge=0, le=5, description="τ_σ (s), first-order lag; 0 for none")
    rate_limit: float = Field(0.3, gt=0, le=5, description="m/s, the fastest the shift moves")
    dead_time: float = Field(0.0, ge=0, le=1, description="s, delay between a command and its effect")
    dead_band: float = Field(0.0, ge=0, le=0.05, description="m: a target this close to the position does not "
                                                             "move it")
    sensor_noise: float = Field(0.0, ge=0, le=0.05, description="m, σ of the position sensor's white noise")

    def actuator(self) -> ActuatorParams:
        """The same chain as steering-actuator parameters (metres for radians).

        Returns
        -------
        ActuatorParams
            Lag, rate limit, dead time, dead band and noise of this side-shift.
        """
        return ActuatorParams(time_constant=self.time_constant, rate_limit=self.rate_limit,
                              dead_time=self.dead_time, dead_band=self.dead_band, encoder_noise=self.sensor_noise)


class SideShift:
    """The side-shift's state: its position σ (m, + left) and its sensor.

    Parameters
    ----------
    params : SideShiftParams
        The actuator.
    dt : float
        Integration step (s).
    rng : numpy.random.Generator, optional
        Source of the sensor's noise.
    """

    def __init__(self, params: SideShiftParams, dt: float, rng: np.random.Generator | None = None) -> None:
        self.params = params
        self._actuator = SteeringActuator(params.actuator(), 0.0, dt, rng, limit=params.stroke)

    @property
    def position(self) -> float:
        """σ (m, + left), the shift's true position."""
        return self._actuator.angle

    @property
    def at_limit(self) -> bool:
        """Whether the shift is at either end of its stroke: within 1 % of the stroke of it (a dead
        band stops the lagged approach short of the end)."""
        return at_stroke_end(self._actuator.angle, self.params.stroke)

    def measure(self) -> float:
        """The position sensor's reading σ_m (m).

        Returns
        -------
        float
            σ plus the sensor's white noise.
        """
        return self._actuator.measure()

    def step(self, command: float) -> float:
        """Advance one integration step holding ``command`` (m).

        Parameters
        ----------
        command : float
            The shift asked (m, + left); clipped to the stroke.

        Returns
        -------
        float
            The new position σ (m).
        """
        self._actuator.step(command)
        return self._actuator.angle
