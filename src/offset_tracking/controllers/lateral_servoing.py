"""Rear-axle laws in chained form (Thuilot / Lenain): the classic robot-centre law, and the
predecessor paper's lateral servoing that shifts the rear axle so the implement is on the path in
steady turning (*reconstructed*, ``control-laws.md`` §5).

Both steer the rear axle's lateral error y to a desired offset y_d::

    δ = arctan(L [c cos θ̃/α + (cos³θ̃/α²)(−K_d α tan θ̃ − K_p (y − y_d) + c α tan²θ̃)])

with K_p = K_d²/4 (critically damped in distance). The classic law has y_d = 0; lateral servoing
uses the steady-turning offset at the rear axle's curvature c = c(s)::

    y_d = [1 − sqrt(1 − c² I_s²)] / c − I_y      (→ −I_y as c → 0; needs |c I_s| < 1)

The optional dc/ds·y·tan θ̃ term of the chained form is left out (as the notes allow). Where
|c I_s| ≥ 1 the implement cannot sit on the path in steady turning; c I_s is then clipped to
±(1 − singularity_margin) and the step is reported ``singular``.
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

from pydantic import Field

from ..plant.vehicle import steady_turning_offset
from .base import Law, LawParams, Observation, Status

__all__ = ["LateralServoingParams", "LateralServoing", "RearAxleParams", "RearAxle", "steady_turning_offset"]


class _ChainedParams(LawParams):
    lateral_gain: float = Field(0.7, gt=0.0, le=20.0, description="K_d (1/m); K_p = K_d²/4")
    singularity_margin: float = Field(0.1, gt=0.0, lt=1.0, description="lower clip of α; clip of |c I_s|")
    max_heading_error: float = Field(1.4, gt=0.0, lt=math.pi / 2, description="|θ̃| clip (rad) inside cos/tan")


class RearAxleParams(_ChainedParams):
    """The classic chained-form law on the rear axle (the implement is ignored)."""

    tuning_ranges: ClassVar[dict[str, tuple[float, float]]] = {"lateral_gain": (0.1, 3.0)}
    law: Literal["rear_axle"] = "rear_axle"


class LateralServoingParams(_ChainedParams):
    """Lateral servoing of the rear axle to the implement's steady-turning offset."""

    tuning_ranges: ClassVar[dict[str, tuple[float, float]]] = {"lateral_gain": (0.1, 3.0)}
    law: Literal["lateral_servoing"] = "lateral_servoing"


class RearAxle(Law):
    """Chained-form rear-axle law with y_d = 0 (see the module docstring)."""

    name = "rear_axle"
    params_type = RearAxleParams
    params: _ChainedParams

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._cos_min = math.cos(self.params.max_heading_error)

    def _desired_offset(self, curvature: float) -> tuple[float, str]:
        return 0.0, ""

    def _steer(self, obs: Observation) -> tuple[float, Status, str]:
        p = self.params
        c = obs.curvature
        y_d, reason = self._desired_offset(c)
        alpha = 1.0 - c * obs.lateral_error
        if alpha < p.singularity_margin:
            reason = reason or f"α = {alpha:.3f} < {p.singularity_margin} (robot near the centre of curvature)"
            alpha = p.singularity_margin
        cos_t = math.cos(obs.heading_error)
        if cos_t < self._cos_min:
            reason = reason or f"|θ̃| = {abs(obs.heading_error):.2f} rad beyond {p.max_heading_error} rad"
            cos_t = self._cos_min
        tan_t = math.sin(obs.heading_error) / cos_t
        k_d = p.lateral_gain
        k_p = 0.25 * k_d * k_d
        inner = -k_d * alpha * tan_t - k_p * (obs.lateral_error - y_d) + c * alpha * tan_t * tan_t
        delta = math.atan(self.geometry.wheelbase * (c * cos_t / alpha + cos_t**3 / alpha**2 * inner))
        return delta, (Status.SINGULAR if reason else Status.OK), reason


class LateralServoing(RearAxle):
    """The predecessor's lateral servoing (reconstructed; see the module docstring)."""

    name = "lateral_servoing"
    params_type = LateralServoingParams

    def _desired_offset(self, curvature: float) -> tuple[float, str]:
        y_d, clipped = steady_turning_offset(curvature, self.implement, self.params.singularity_margin)
        reason = (f"|c I_s| = {abs(curvature * self.implement.longitudinal):.2f} ≥ 1 − margin: "
                  "no steady-turning offset, clipped") if clipped else ""
        return y_d, reason
