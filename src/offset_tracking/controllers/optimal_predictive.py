"""The paper's optimal predictive law for an offset point (``control-laws.md`` §4), as written.

Ngnepiepaye Wembe, Rousseau, Laconte, Lenain, "From Theory to Practice: Identifying the Optimal
Approach for Offset Point Tracking in the Context of Agricultural Robotics", ICRA 2025 Workshop
on Field Robotics (``shared/papers/offset-point-predictive-control.tex``).

Stage 1 picks the desired heading error θ̃_d that minimises the predicted implement error over a
horizon of ``horizon`` metres; stage 2 steers the heading error to it by backstepping::

    γ     = tan δ_m / L − c cos θ̃ / α,            α = 1 − c y
    e''_I = (α² / cos θ̃) [tan δ_m / L − c_h cos θ̃ / α],   c_h = c(s + s_h)
    ξ_d   = −(e_I σ1 + α γ I_s σ2 + e''_I σ3 − e_I σe) / σ2
    θ̃_d  = arctan(ξ_d / (α (1 − γ I_y)))
    δ     = arctan(L (−k_θ (θ̃ − θ̃_d) + c) cos θ̃ / α),  saturated to ±δ_max

Our reading of what the paper leaves open (each is a choice, stated here once):

* ``e_I`` fed to the law is the *exact* implement error (projection of I at its own foot point),
  which is what a robot with RTK GNSS and a known implement geometry computes.
* The horizon points are d_k = k s_t for k = 0..n_h with n_h = round(s_h / s_t) (Table 1 pairs
  s_h = 2.0 m with s_t = 0.15 m, which does not divide it); c_h is read at s + s_h itself.
* The prediction is e_I + e'_I d + e''_I d², without the ½ of a Taylor expansion, exactly as the
  paper writes it (its eq. for e_I(s + Δs)). ``α`` in e''_I is the current one (c at s, not c_h).
* γ uses the *measured* steering angle δ_m, as on the paper's robot (encoder).
* Singularities are guarded by clipping the offending quantity into its valid range and reporting
  ``Status.SINGULAR`` with the reason: α ≥ ``singularity_margin`` (the robot nearer the centre of
  curvature than that fraction of the radius), 1 − γ I_y ≥ ``singularity_margin``, and
  |θ̃| ≤ ``max_heading_error`` inside cos and tan (beyond it, e.g. facing backwards, the law still
  steers towards the path direction through e_θ, saturated).
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from ..vehicle import Implement, VehicleGeometry
from .base import Controller, Observation, Status

__all__ = ["OptimalPredictiveParams", "OptimalPredictive", "horizon_sums"]


class OptimalPredictiveParams(BaseModel):
    """Parameters of the optimal predictive law (paper symbols in brackets; distances in metres)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    law: Literal["optimal_predictive"] = "optimal_predictive"
    convergence_rate: float = Field(0.1, ge=0.0, le=10.0, description="λ (1/m): rate of the desired exponential decay of e_I")
    heading_gain: float = Field(0.6, gt=0.0, le=20.0, description="k_θ (1/m): convergence rate of θ̃ to θ̃_d")
    horizon: float = Field(2.0, gt=0.0, le=50.0, description="s_h (m): prediction horizon in distance")
    horizon_step: float = Field(0.15, gt=0.0, le=50.0, description="s_t (m): spacing of the horizon points")
    singularity_margin: float = Field(0.1, gt=0.0, lt=1.0, description="lower clip of α and of 1 − γ I_y")
    max_heading_error: float = Field(1.4, gt=0.0, lt=math.pi / 2, description="|θ̃| clip (rad) inside cos/tan")

    @model_validator(mode="after")
    def _at_least_one_point(self) -> "OptimalPredictiveParams":
        if round(self.horizon / self.horizon_step) < 1:
            raise ValueError(
                f"horizon_step ({self.horizon_step} m) must be at most about the horizon ({self.horizon} m): "
                "round(horizon / horizon_step) must be >= 1")
        return self


def horizon_sums(convergence_rate: float, horizon: float, horizon_step: float) -> tuple[int, float, float, float, float]:
    """(n_h, σ1, σ2, σ3, σe) over d_k = k s_t, k = 0..n_h, n_h = round(s_h / s_t).

    σ1 = Σ d_k, σ2 = Σ d_k², σ3 = Σ d_k³, σe = Σ d_k e^(−λ d_k).
    """
    n_h = int(round(horizon / horizon_step))
    if n_h < 1:
        raise ValueError(f"round(horizon / horizon_step) = {n_h}: need at least one horizon point")
    d = [k * horizon_step for k in range(n_h + 1)]
    return (n_h, sum(d), sum(v * v for v in d), sum(v**3 for v in d),
            sum(v * math.exp(-convergence_rate * v) for v in d))


class OptimalPredictive(Controller):
    """The paper's optimal predictive law (faithful; see the module docstring for our reading).

    Parameters
    ----------
    params: :class:`OptimalPredictiveParams`.
    geometry: wheelbase L and steering limit δ_max.
    implement: the controlled point I = (I_s, I_y).
    """

    name = "optimal_predictive"

    def __init__(self, params: OptimalPredictiveParams, geometry: VehicleGeometry, implement: Implement) -> None:
        super().__init__(geometry, implement)
        self.params = params
        self.n_h, self.sigma1, self.sigma2, self.sigma3, self.sigma_e = horizon_sums(
            params.convergence_rate, params.horizon, params.horizon_step)
        self._cos_min = math.cos(params.max_heading_error)

    def desired_heading_error(self, implement_error: float, lateral_error: float, heading_error: float,
                              curvature: float, curvature_ahead: float, steering_measured: float
                              ) -> tuple[float, float, str]:
        """Stage 1: (θ̃_d, ξ_d, reason for a singular clip or '')."""
        p = self.params
        L = self.geometry.wheelbase
        i_s = self.implement.longitudinal
        i_y = self.implement.lateral
        margin = p.singularity_margin
        reason = ""
        alpha = 1.0 - curvature * lateral_error
        if alpha < margin:
            reason = f"α = {alpha:.3f} < {margin} (robot near the centre of curvature)"
            alpha = margin
        cos_t = math.cos(heading_error)
        if cos_t < self._cos_min:
            reason = reason or f"|θ̃| = {abs(heading_error):.2f} rad beyond {p.max_heading_error} rad"
            cos_t = self._cos_min
        curv_steer = math.tan(steering_measured) / L
        gamma = curv_steer - curvature * cos_t / alpha
        e2 = alpha * alpha / cos_t * (curv_steer - curvature_ahead * cos_t / alpha)
        xi_d = -(implement_error * self.sigma1 + alpha * gamma * i_s * self.sigma2
                 + e2 * self.sigma3 - implement_error * self.sigma_e) / self.sigma2
        denom = 1.0 - gamma * i_y
        if denom < margin:
            reason = reason or f"1 − γ I_y = {denom:.3f} < {margin}"
            denom = margin
        return math.atan(xi_d / (alpha * denom)), xi_d, reason

    def _steer(self, obs: Observation) -> tuple[float, Status, str]:
        p = self.params
        c = obs.curvature
        theta_d, _, reason = self.desired_heading_error(
            obs.implement_error, obs.lateral_error, obs.heading_error, c,
            obs.curvature_ahead(p.horizon), obs.steering_measured)
        alpha = max(1.0 - c * obs.lateral_error, p.singularity_margin)
        cos_t = max(math.cos(obs.heading_error), self._cos_min)
        e_theta = obs.heading_error - theta_d
        delta = math.atan(self.geometry.wheelbase * (-p.heading_gain * e_theta + c) * cos_t / alpha)
        return delta, (Status.SINGULAR if reason else Status.OK), reason
