"""What the robot measures: an RTK GNSS receiver giving the pose of the rear-axle centre.

A fix is taken every 1/``rate`` seconds of the true pose, with white noise on each axis, a slowly
drifting bias (first-order Gauss–Markov per axis: stationary σ ``bias_sigma``, correlation time
``bias_time``), white noise on the heading (a dual-antenna heading), and it is delivered
``latency`` seconds later, unless it is dropped (probability ``dropout`` per fix). The controller
runs on the latest delivered fix; its age (latency plus the time since it was taken) is reported
in the observation, and a fix older than ``stale_after`` makes the step ``stale_input``.

Rate 0 means an ideal sensor: the true pose at every control step, no delay.
(The steering encoder is part of the actuator: :meth:`SteeringActuator.measure`.)
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from ..parameters import Parameters
from .vehicle import Pose

__all__ = ["GNSSParams", "GNSSReceiver", "Fix", "GNSS_PRESETS"]


#: RTK GNSS as in ``control-laws.md`` §7.
GNSS_PRESETS: dict[str, dict[str, float]] = {
    "ideal": {"rate": 0.0},
    "rtk_10hz": {"rate": 10.0, "position_noise": 0.015, "bias_sigma": 0.01, "bias_time": 60.0,
                 "heading_noise": math.radians(0.3), "latency": 0.05, "dropout": 0.01},
    "rtk_20hz": {"rate": 20.0, "position_noise": 0.015, "bias_sigma": 0.01, "bias_time": 60.0,
                 "heading_noise": math.radians(0.3), "latency": 0.03, "dropout": 0.01},
}


class GNSSParams(Parameters):
    """GNSS receiver parameters (SI units); a ``preset`` (:data:`GNSS_PRESETS`) fills the fields
    not given. ``rate = 0`` is an ideal sensor (the true pose at every control step).

    Parameters
    ----------
    preset : {"ideal", "rtk_10hz", "rtk_20hz"}, optional
        Typical values for the fields not given.
    rate : float, default 0.0
        Hz, fixes per second; 0 = ideal (true pose every step); in [0, 100].
    position_noise : float, default 0.0
        m, σ of the white noise per axis; in [0, 1].
    bias_sigma : float, default 0.0
        m, σ of the Gauss–Markov bias per axis; in [0, 1].
    bias_time : float, default 60.0
        s, correlation time of the bias; in (0, 1e4].
    heading_noise : float, default 0.0
        rad, σ of the heading; in [0, 0.2].
    latency : float, default 0.0
        s, from taking a fix to delivering it; in [0, 1].
    dropout : float, default 0.0
        Probability that a fix is lost; in [0, 1).
    stale_after : float, default 0.5
        s: an older fix makes the step ``stale_input``; in (0, 10].
    """

    presets: ClassVar = GNSS_PRESETS

    preset: Literal["ideal", "rtk_10hz", "rtk_20hz"] | None = Field(None, description="typical values for the "
                                                                                       "fields not given")
    rate: float = Field(0.0, ge=0, le=100, description="Hz; 0 = ideal (true pose every step)")
    position_noise: float = Field(0.0, ge=0, le=1, description="m, σ per axis")
    bias_sigma: float = Field(0.0, ge=0, le=1, description="m, σ of the Gauss–Markov bias per axis")
    bias_time: float = Field(60.0, gt=0, le=1e4, description="s, correlation time of the bias")
    heading_noise: float = Field(0.0, ge=0, le=0.2, description="rad, σ of the heading")
    latency: float = Field(0.0, ge=0, le=1, description="s, from taking a fix to delivering it")
    dropout: float = Field(0.0, ge=0, lt=1, description="probability that a fix is lost")
    stale_after: float = Field(0.5, gt=0, le=10, description="s: an older fix makes the step 'stale_input'")

    @property
    def ideal(self) -> bool:
        """Whether this is the ideal sensor (rate 0)."""
        return self.rate == 0


@dataclass(frozen=True, slots=True)
class Fix:
    """A GNSS fix: the time it was taken (s) and the measured pose of O."""

    time: float
    pose: Pose


class GNSSReceiver:
    """Stateful GNSS model; call :meth:`update` at every integration step with the true pose."""

    def __init__(self, params: GNSSParams, rng: np.random.Generator | None = None) -> None:
        self.params = params
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self._bias = (self.rng.normal(0.0, params.bias_sigma, 2) if params.bias_sigma > 0 else np.zeros(2))
        self._in_flight: collections.deque[tuple[float, Fix]] = collections.deque()
        self._latest: Fix | None = None
        self._next_fix = 0.0
        self._last_bias_time = 0.0
        self.fixes_taken = 0
        self.fixes_dropped = 0

    def _take(self, t: float, pose: Pose) -> Fix:
        p = self.params
        if p.bias_sigma > 0:
            a = math.exp(-(t - self._last_bias_time) / p.bias_time)
            self._bias = self._bias * a + p.bias_sigma * math.sqrt(1 - a * a) * self.rng.normal(size=2)
            self._last_bias_time = t
        noise = self.rng.normal(0.0, p.position_noise, 2) if p.position_noise > 0 else np.zeros(2)
        dh = float(self.rng.normal(0.0, p.heading_noise)) if p.heading_noise > 0 else 0.0
        self.fixes_taken += 1
        return Fix(t, Pose(pose.x + float(noise[0] + self._bias[0]), pose.y + float(noise[1] + self._bias[1]),
                           pose.heading + dh))

    def update(self, t: float, pose: Pose) -> None:
        """Take the fixes due by time ``t`` (s) and deliver those whose latency has passed."""
        p = self.params
        if p.ideal:
            self._latest = Fix(t, pose)
            return
        if t + 1e-9 >= self._next_fix:
            fix = self._take(t, pose)
            if self._latest is None:  # the first fix is known at the start
                self._latest = fix
            elif self.rng.random() < p.dropout:
                self.fixes_dropped += 1
            else:
                self._in_flight.append((t + p.latency, fix))
            self._next_fix += 1.0 / p.rate
        while self._in_flight and self._in_flight[0][0] <= t + 1e-9:
            self._latest = self._in_flight.popleft()[1]

    def latest(self) -> Fix:
        """The latest delivered fix."""
        if self._latest is None:
            raise RuntimeError("no GNSS fix yet: call update() first")
        return self._latest
