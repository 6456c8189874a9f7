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

import numpy as np

from .vehicle import Pose

__all__ = ["GNSSParams", "GNSSReceiver", "Fix", "GNSS_PRESETS"]


@dataclass(frozen=True)
class GNSSParams:
    """GNSS receiver parameters (SI units)."""

    rate: float = 0.0
    position_noise: float = 0.0
    bias_sigma: float = 0.0
    bias_time: float = 60.0
    heading_noise: float = 0.0
    latency: float = 0.0
    dropout: float = 0.0
    stale_after: float = 0.5

    def __post_init__(self) -> None:
        if not (self.rate >= 0 and math.isfinite(self.rate)):
            raise ValueError(f"rate must be >= 0 Hz, got {self.rate}")
        for name in ("position_noise", "bias_sigma", "heading_noise", "latency"):
            if not (getattr(self, name) >= 0):
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not (self.bias_time > 0):
            raise ValueError(f"bias_time must be > 0 s, got {self.bias_time}")
        if not (0 <= self.dropout < 1):
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")
        if not (self.stale_after > 0):
            raise ValueError(f"stale_after must be > 0 s, got {self.stale_after}")

    @property
    def ideal(self) -> bool:
        return self.rate == 0


#: RTK GNSS as in ``control-laws.md`` §7.
GNSS_PRESETS: dict[str, dict[str, float]] = {
    "ideal": {"rate": 0.0},
    "rtk_10hz": {"rate": 10.0, "position_noise": 0.015, "bias_sigma": 0.01, "bias_time": 60.0,
                 "heading_noise": math.radians(0.3), "latency": 0.05, "dropout": 0.01},
    "rtk_20hz": {"rate": 20.0, "position_noise": 0.015, "bias_sigma": 0.01, "bias_time": 60.0,
                 "heading_noise": math.radians(0.3), "latency": 0.03, "dropout": 0.01},
}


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
