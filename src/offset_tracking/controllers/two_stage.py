"""The two-stage structure shared by the offset-point laws of the paper and its predecessor.

Stage 1 chooses a desired heading error θ̃_d through the change of variable
ξ = α (1 − γ I_y) tan θ̃ (so that e'_I = ξ + α γ I_s); stage 2 steers θ̃ to θ̃_d by backstepping::

    δ = arctan(L (−k_θ (θ̃ − θ̃_d) + c) cos θ̃ / α),  saturated to ±δ_max

A law of this family only says how it picks ξ_d (:meth:`TwoStageLaw._desired_xi`). The guards of
the singular geometry are here, once: α ≥ ``singularity_margin``, 1 − γ I_y ≥
``singularity_margin``, |θ̃| ≤ ``max_heading_error`` inside cos and tan; each clip is reported as
``Status.SINGULAR`` with the reason.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from typing import Callable

from pydantic import Field

from .base import Law, LawParams, Observation, Status

__all__ = ["TwoStageParams", "TwoStageLaw", "StageOneTerms"]


class TwoStageParams(LawParams):
    heading_gain: float = Field(0.6, gt=0.0, le=20.0, description="k_θ (1/m): convergence rate of θ̃ to θ̃_d")
    singularity_margin: float = Field(0.1, gt=0.0, lt=1.0, description="lower clip of α and of 1 − γ I_y")
    max_heading_error: float = Field(1.4, gt=0.0, lt=math.pi / 2, description="|θ̃| clip (rad) inside cos/tan")


class StageOneTerms:
    """The measured quantities of stage 1, guarded (a plain record, built once per step)."""

    __slots__ = ("alpha", "cos_t", "gamma", "denom", "curv_steer", "reason")

    def __init__(self, alpha, cos_t, gamma, denom, curv_steer, reason):
        self.alpha = alpha
        self.cos_t = cos_t
        self.gamma = gamma
        self.denom = denom
        self.curv_steer = curv_steer
        self.reason = reason


class TwoStageLaw(Law):
    """Base of the two-stage offset-point laws (see the module docstring)."""

    params: TwoStageParams

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._cos_min = math.cos(self.params.max_heading_error)

    def stage_one_terms(self, lateral_error: float, heading_error: float, curvature: float,
                        steering_measured: float, rear_slip: float = 0.0, front_slip: float = 0.0) -> StageOneTerms:
        """α = 1 − c y, cos θ̃, γ = tan δ_m / L − c cos θ̃ / α and 1 − γ I_y, each guarded.

        With sideslip angles (the slip-aware variants) θ̃ is the velocity's heading error θ̃ + β_R
        (given so by the caller) and the steering's curvature is that of the extended model,
        cos β_R (tan(δ_m + β_F) − tan β_R) / L; with zero sideslip both are the faithful ones."""
        margin = self.params.singularity_margin
        reason = ""
        alpha = 1.0 - curvature * lateral_error
        if alpha < margin:
            reason = f"α = {alpha:.3f} < {margin} (robot near the centre of curvature)"
            alpha = margin
        cos_t = math.cos(heading_error)
        if cos_t < self._cos_min:
            reason = reason or f"|θ̃| = {abs(heading_error):.2f} rad beyond {self.params.max_heading_error} rad"
            cos_t = self._cos_min
        if rear_slip == 0.0 and front_slip == 0.0:
            curv_steer = math.tan(steering_measured) / self.geometry.wheelbase
        else:
            curv_steer = math.cos(rear_slip) * (math.tan(steering_measured + front_slip)
                                                - math.tan(rear_slip)) / self.geometry.wheelbase
        gamma = curv_steer - curvature * cos_t / alpha
        denom = 1.0 - gamma * self.implement.lateral
        if denom < margin:
            reason = reason or f"1 − γ I_y = {denom:.3f} < {margin}"
            denom = margin
        return StageOneTerms(alpha, cos_t, gamma, denom, curv_steer, reason)

    @abstractmethod
    def _desired_xi(self, implement_error: float, terms: StageOneTerms,
                    curvature_ahead: Callable[[float], float]) -> float:
        """ξ_d of the law, from the guarded stage-1 terms."""

    def desired_heading_error(self, implement_error: float, lateral_error: float, heading_error: float,
                              curvature: float, curvature_ahead, steering_measured: float
                              ) -> tuple[float, float, str]:
        """Stage 1: (θ̃_d, ξ_d, reason for a singular clip or ''). ``curvature_ahead`` is a function
        of the distance ahead, or a number (the curvature at the end of the horizon)."""
        if not callable(curvature_ahead):
            value = float(curvature_ahead)
            curvature_ahead = lambda d: value  # noqa: E731
        theta_d, xi_d, terms = self._stage_one(implement_error, lateral_error, heading_error, curvature,
                                               steering_measured, curvature_ahead)
        return theta_d, xi_d, terms.reason

    def _stage_one(self, implement_error: float, lateral_error: float, heading_error: float, curvature: float,
                   steering_measured: float, curvature_ahead: Callable[[float], float], rear_slip: float = 0.0,
                   front_slip: float = 0.0) -> tuple[float, float, StageOneTerms]:
        """(θ̃_d, ξ_d, the guarded terms) — shared by :meth:`desired_heading_error` and the law."""
        terms = self.stage_one_terms(lateral_error, heading_error, curvature, steering_measured, rear_slip,
                                     front_slip)
        xi_d = self._desired_xi(implement_error, terms, curvature_ahead)
        return math.atan(xi_d / (terms.alpha * terms.denom)), xi_d, terms

    def _sideslip(self, obs: Observation) -> tuple[float, float]:
        """(β_R, β_F) the law compensates: none for the faithful laws."""
        return 0.0, 0.0

    def _steer(self, obs: Observation) -> tuple[float, Status, str]:
        c = obs.curvature
        beta_r, beta_f = self._sideslip(obs)
        heading = obs.heading_error + beta_r
        theta_d, _, terms = self._stage_one(obs.implement_error, obs.lateral_error, heading, c, obs.steering_measured,
                                            obs.curvature_ahead, beta_r, beta_f)
        e_theta = heading - theta_d
        L = self.geometry.wheelbase
        wanted = (-self.params.heading_gain * e_theta + c) * terms.cos_t / terms.alpha  # wanted θ̇ / v
        if beta_r == 0.0 and beta_f == 0.0:
            delta = math.atan(L * wanted)
        else:  # invert the extended model: cos β_R (tan(δ + β_F) − tan β_R) / L = wanted
            delta = math.atan(math.tan(beta_r) + L * wanted / math.cos(beta_r)) - beta_f
        return delta, (Status.SINGULAR if terms.reason else Status.OK), terms.reason
