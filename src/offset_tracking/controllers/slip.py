"""Sideslip: an observer of the rear and front sideslip angles, and the slip-aware variants of the
optimal predictive law and of backstepping (``control-laws.md`` §7; the journal extension of the
paper, arXiv 2603.28439, could not be read in full: this is our reconstruction).

Observer (linear-tangent, after Lenain et al.): a copy (ŷ, θ̂) of the extended path-frame model
runs beside the measured (y, θ̃); the sideslip angles are chosen at each step so that the copy's
velocities equal a gain times its errors ε_y = ŷ − y, ε_θ = θ̂ − θ̃::

    v sin(θ̂ + β_R) = G_y ε_y
    v [cos β_R (tan(δ_m + β_F) − tan β_R) / L − c cos(θ̂ + β_R) / α] = G_θ ε_θ

solved for β_R then β_F, and the copy integrated with those velocities. With G < 0 the copy
follows the measurements, and in steady motion its velocities are the measured ones, so β are the
true sideslip angles (a steering-angle bias shows up in β_F, where it belongs). The estimates are
low-pass filtered (time constant ``observer_filter``), clipped to ±0.3 rad, and reset to zero
below ``observer_min_speed``.

Slip-aware laws: the same two stages with the velocity's heading error θ̃ + β_R in place of θ̃,
γ from the extended model, and stage 2 inverted through the extended model,
δ = arctan(tan β_R + L (−k_θ e_θ + c) cos(θ̃ + β_R) / (α cos β_R)) − β_F; this is the notes'
"use θ̃ + β_R and subtract β_F", made exact for the extended model (the plain subtraction leaves
a residual of order β_R). The faithful laws are unchanged.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field

from .backstepping import Backstepping, BacksteppingParams
from .base import LawParams, Observation
from .optimal_predictive import OptimalPredictive, OptimalPredictiveParams

__all__ = ["SlipObserver", "OptimalPredictiveSlip", "OptimalPredictiveSlipParams", "BacksteppingSlip",
           "BacksteppingSlipParams"]

_BETA_MAX = 0.3


class _ObserverFields(LawParams):
    observer_lateral_gain: float = Field(-4.0, lt=0.0, ge=-50.0, description="G_y (1/s) of the sideslip observer")
    observer_heading_gain: float = Field(-2.0, lt=0.0, ge=-50.0, description="G_θ (1/s) of the sideslip observer")
    observer_filter: float = Field(0.5, ge=0.0, le=10.0, description="s, low-pass time constant of the estimates")
    observer_min_speed: float = Field(0.2, gt=0.0, le=5.0, description="m/s: below it the estimates reset")


class SlipObserver:
    """The sideslip observer (see the module docstring). ``update(obs)`` → (β_R, β_F) in rad."""

    def __init__(self, params: _ObserverFields, wheelbase: float) -> None:
        self.params = params
        self.wheelbase = wheelbase
        self.reset()

    def reset(self) -> None:
        self._time: float | None = None
        self._y = self._th = 0.0
        self.rear = self.front = 0.0

    def update(self, obs: Observation) -> tuple[float, float]:
        p = self.params
        if self._time is None or abs(obs.speed) < p.observer_min_speed or obs.time <= self._time:
            if self._time is None or abs(obs.speed) < p.observer_min_speed:
                self._y, self._th = obs.lateral_error, obs.heading_error
                self.rear = self.front = 0.0
            self._time = obs.time
            return self.rear, self.front
        dt = obs.time - self._time
        self._time = obs.time
        v, L, c = obs.speed, self.wheelbase, obs.curvature
        e_y = self._y - obs.lateral_error
        e_th = self._th - obs.heading_error
        y_rate = p.observer_lateral_gain * e_y
        th_rate = p.observer_heading_gain * e_th
        beta_r = math.asin(min(max(y_rate / v, -0.99), 0.99)) - self._th
        beta_r = min(max(beta_r, -_BETA_MAX), _BETA_MAX)
        alpha = max(1.0 - c * obs.lateral_error, 0.1)
        tan_sum = math.tan(beta_r) + L * (th_rate / v + c * math.cos(self._th + beta_r) / alpha) / math.cos(beta_r)
        beta_f = min(max(math.atan(tan_sum) - obs.steering_measured, -_BETA_MAX), _BETA_MAX)
        self._y += y_rate * dt
        self._th += th_rate * dt
        k = 1.0 - math.exp(-dt / p.observer_filter) if p.observer_filter > 0 else 1.0
        self.rear += k * (beta_r - self.rear)
        self.front += k * (beta_f - self.front)
        return self.rear, self.front


class OptimalPredictiveSlipParams(OptimalPredictiveParams, _ObserverFields):
    """The optimal predictive law's parameters plus the sideslip observer's."""

    law: Literal["optimal_predictive_slip"] = "optimal_predictive_slip"  # type: ignore[assignment]


class BacksteppingSlipParams(BacksteppingParams, _ObserverFields):
    """Backstepping's parameters plus the sideslip observer's."""

    law: Literal["backstepping_slip"] = "backstepping_slip"  # type: ignore[assignment]


class _SlipAware:
    """Mixin: a sideslip observer feeding the two-stage law's sideslip hook."""

    def _init_observer(self) -> None:
        self.observer = SlipObserver(self.params, self.geometry.wheelbase)

    def reset(self) -> None:
        super().reset()
        self.observer.reset()

    def _sideslip(self, obs: Observation) -> tuple[float, float]:
        return self.observer.update(obs)


class OptimalPredictiveSlip(_SlipAware, OptimalPredictive):
    """Slip-aware optimal predictive law (a named variant; the faithful law is unchanged)."""

    name = "optimal_predictive_slip"
    params_type = OptimalPredictiveSlipParams

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._init_observer()


class BacksteppingSlip(_SlipAware, Backstepping):
    """Slip-aware backstepping on the implement (a named variant)."""

    name = "backstepping_slip"
    params_type = BacksteppingSlipParams

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._init_observer()
