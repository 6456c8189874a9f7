"""What the robot measures: an RTK GNSS receiver giving the pose of the rear-axle centre.

A fix is taken every 1/``rate`` seconds of the true pose, with white noise on each axis, a slowly
drifting bias (first-order Gauss–Markov per axis: stationary σ ``bias_sigma``, correlation time
``bias_time``), white noise on the heading (a dual-antenna heading), and it is delivered
``latency`` seconds later, unless it is dropped (probability ``dropout`` per fix). The controller
runs on the latest delivered fix; its age (latency plus the time since it was taken) is reported
in the observation, and a fix older than ``stale_after`` makes the step ``stale_input``.

Rate 0 means an ideal sensor: the true pose at every control step, no delay.
(The steering encoder is part of the actuator: :meth:`SteeringActuator.measure`.)

Antenna height: the antenna sits ``antenna_height`` m up the body's vertical axis above O; on a
slope the body rolls and pitches and the fix moves by the antenna's horizontal offset
(:func:`~offset_tracking.plant.vehicle.antenna_offset`), which an IMU's roll and pitch let an
estimator take out. :class:`IMU` reads roll and pitch with white noise and a constant bias, and
its gyro the yaw rate: each reading the mean rate since the previous one (what a gyro's samples
integrate to), with white noise of a given density and a constant bias.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field

from pydantic import model_validator

from ..parameters import Parameters
from .vehicle import Pose, antenna_offset

__all__ = ["GNSSParams", "GNSSReceiver", "Fix", "GNSS_PRESETS", "IMUParams", "IMU", "IMU_PRESETS"]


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
    antenna_height : float, default 0.0
        m, the antenna up the body's vertical axis above O: on a slope the fix leans with the
        body's roll and pitch; in [0, 10].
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
    antenna_height: float = Field(0.0, ge=0, le=10, description="m, antenna up the body's vertical axis above O: "
                                                                "moves the fix on a slope")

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

    def _take(self, t: float, pose: Pose, attitude: tuple[float, float] = (0.0, 0.0)) -> Fix:
        p = self.params
        if p.antenna_height > 0:
            fwd, left = antenna_offset(attitude[0], attitude[1], p.antenna_height)
            c, s = math.cos(pose.heading), math.sin(pose.heading)
            pose = Pose(pose.x + fwd * c - left * s, pose.y + fwd * s + left * c, pose.heading)
        if p.bias_sigma > 0:
            a = math.exp(-(t - self._last_bias_time) / p.bias_time)
            self._bias = self._bias * a + p.bias_sigma * math.sqrt(1 - a * a) * self.rng.normal(size=2)
            self._last_bias_time = t
        noise = self.rng.normal(0.0, p.position_noise, 2) if p.position_noise > 0 else np.zeros(2)
        dh = float(self.rng.normal(0.0, p.heading_noise)) if p.heading_noise > 0 else 0.0
        self.fixes_taken += 1
        return Fix(t, Pose(pose.x + float(noise[0] + self._bias[0]), pose.y + float(noise[1] + self._bias[1]),
                           pose.heading + dh))

    def update(self, t: float, pose: Pose, attitude: tuple[float, float] = (0.0, 0.0)) -> None:
        """Take the fixes due by time ``t`` (s) and deliver those whose latency has passed;
        ``attitude`` is the body's (roll, pitch) (rad), which moves a raised antenna."""
        p = self.params
        if p.ideal:
            self._latest = Fix(t, pose)
            return
        if t + 1e-9 >= self._next_fix:
            fix = self._take(t, pose, attitude)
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


#: A MEMS gyro's yaw rate: white noise of 0.01 °/s/√Hz (a mid-grade part: 0.007–0.014 °/s/√Hz)
#: and a bias left at 0.01 °/s (36 °/h) after the usual calibration at standstill.
MEMS_RATE_NOISE = math.radians(0.01)
MEMS_RATE_BIAS = math.radians(0.01)

#: Attitude sensors: none, an ideal one, and a MEMS IMU, mounting calibrated (0.1° of noise, 0.05°
#: of bias per axis; its gyro :data:`MEMS_RATE_NOISE`, :data:`MEMS_RATE_BIAS`).
IMU_PRESETS: dict[str, dict[str, float | bool]] = {
    "none": {"enabled": False},
    "ideal": {"enabled": True, "rate_noise": 0.0, "rate_bias": 0.0},
    "mems": {"enabled": True, "attitude_noise": math.radians(0.1), "attitude_bias": math.radians(0.05),
             "rate_noise": MEMS_RATE_NOISE, "rate_bias": MEMS_RATE_BIAS},
}


class IMUParams(Parameters):
    """An IMU's roll and pitch (rad) and its gyro's yaw rate (rad/s); a ``preset``
    (:data:`IMU_PRESETS`) fills the fields not given. Without a preset, giving a noise or a bias
    means there is an IMU (``enabled`` then defaults to true); with neither, the robot has none.
    The gyro's fields default to a MEMS part's, not to an ideal one: an IMU given only its attitude
    noise gets a typical gyro.

    Parameters
    ----------
    preset : {"none", "ideal", "mems"}, optional
        Typical values for the fields not given.
    enabled : bool, default False
        Whether the robot has an IMU (its readings go to the estimator).
    attitude_noise : float, default 0.0
        rad, σ of the white noise on roll and pitch per reading; in [0, 0.1).
    attitude_bias : float, default 0.0
        rad, σ of the constant bias per axis, drawn once per run; in [0, 0.1).
    yaw_rate : bool, default True
        Whether the estimator gets the gyro's yaw rate (false: roll and pitch only, as before).
    rate_noise : float, default 0.01 °/s/√Hz
        rad/s/√Hz, the gyro's white-noise density (a datasheet's "rate noise density"): a reading
        averaged over T s has σ ``rate_noise``/√T; in [0, 0.1).
    rate_bias : float, default 0.01 °/s
        rad/s, σ of the gyro's constant bias left after calibration, drawn once per run; in [0, 0.1).
    """

    presets: ClassVar = IMU_PRESETS

    preset: Literal["none", "ideal", "mems"] | None = Field(None, description="typical values for the fields "
                                                                              "not given")
    enabled: bool = Field(False, description="the robot has an IMU (roll and pitch for the estimator)")
    attitude_noise: float = Field(0.0, ge=0, lt=0.1, description="rad, σ of roll and pitch per reading")
    attitude_bias: float = Field(0.0, ge=0, lt=0.1, description="rad, σ of their constant bias (drawn per run)")
    yaw_rate: bool = Field(True, description="the gyro's yaw rate goes to the estimator")
    rate_noise: float = Field(MEMS_RATE_NOISE, ge=0, lt=0.1, description="rad/s/√Hz, the gyro's noise density")
    rate_bias: float = Field(MEMS_RATE_BIAS, ge=0, lt=0.1, description="rad/s, σ of the gyro's constant bias "
                                                                       "(drawn per run)")

    @property
    def has_gyro(self) -> bool:
        """Whether the robot has an IMU whose yaw rate goes to the estimator."""
        return self.enabled and self.yaw_rate

    @model_validator(mode="before")
    @classmethod
    def _noise_means_an_imu(cls, data: Any) -> Any:
        if (isinstance(data, dict) and data.get("preset") is None and "enabled" not in data
                and any(data.get(k) is not None for k in ("attitude_noise", "attitude_bias", "rate_noise",
                                                          "rate_bias"))):
            return {**data, "enabled": True}
        return data


class IMU:
    """Stateful IMU model: :meth:`read` turns the true (roll, pitch) into the measured one,
    :meth:`read_rate` the true mean yaw rate into the gyro's reading (each from its own stream:
    ``rng`` and ``rate_rng``)."""

    def __init__(self, params: IMUParams, rng: np.random.Generator | None = None,
                 rate_rng: np.random.Generator | None = None) -> None:
        self.params = params
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.bias = (self.rng.normal(0.0, params.attitude_bias, 2) if params.attitude_bias > 0 else np.zeros(2))
        self.rate_rng = rate_rng if rate_rng is not None else np.random.default_rng(1)
        self.rate_bias = float(self.rate_rng.normal(0.0, params.rate_bias)) if params.rate_bias > 0 else 0.0

    def read_rate(self, rate: float, interval: float) -> float:
        """The gyro's reading (rad/s) of the true mean yaw rate ``rate`` over the last ``interval``
        s: plus the bias and white noise of σ ``rate_noise``/√interval."""
        sigma = self.params.rate_noise / math.sqrt(interval)
        noise = float(self.rate_rng.normal(0.0, sigma)) if sigma > 0 else 0.0
        return rate + self.rate_bias + noise

    def read(self, roll: float, pitch: float) -> tuple[float, float]:
        """The measured (roll, pitch) (rad) of the true ones: plus the bias and the white noise."""
        sigma = self.params.attitude_noise
        noise = self.rng.normal(0.0, sigma, 2) if sigma > 0 else (0.0, 0.0)
        return roll + float(self.bias[0] + noise[0]), pitch + float(self.bias[1] + noise[1])
