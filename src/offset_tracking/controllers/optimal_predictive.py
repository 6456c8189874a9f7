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
from typing import Callable, ClassVar, Literal

from pydantic import Field

from ..parameters import step_count_validator
from .two_stage import StageOneTerms, TwoStageLaw, TwoStageParams

__all__ = ["OptimalPredictiveParams", "OptimalPredictive", "horizon_sums", "MAX_HORIZON_POINTS"]

#: The most horizon points n_h = round(s_h / s_t) (s_t = 5 cm over the longest horizon, 50 m).
MAX_HORIZON_POINTS = 1000


class OptimalPredictiveParams(TwoStageParams):
    """Parameters of the optimal predictive law (paper symbols first; distances in metres).

    The defaults are the paper's rear-implement gains (Table 1); :attr:`paper_gains` has both sides.

    Parameters
    ----------
    heading_gain : float, default 0.6
        k_θ (1/m): convergence rate of θ̃ to θ̃_d; in (0, 20].
    singularity_margin : float, default 0.1
        Lower clip of α = 1 − c y and of 1 − γ I_y; in (0, 1).
    max_heading_error : float, default 1.4
        |θ̃| clip (rad) inside cos/tan; in (0, π/2).
    law : {"optimal_predictive"}
        The law's name (the tag of a scenario's ``[controller]`` table).
    convergence_rate : float, default 0.1
        λ (1/m): rate of the desired exponential decay of e_I; in [0, 10].
    horizon : float, default 2.0
        s_h (m): prediction horizon in distance; in (0, 50].
    horizon_step : float, default 0.15
        s_t (m): spacing of the horizon points; in (0, 50], with 1 ≤ round(s_h / s_t) ≤ 1000.
    """

    tuning_ranges: ClassVar[dict[str, tuple[float, float]]] = {
        "convergence_rate": (0.02, 1.0), "heading_gain": (0.1, 2.0), "horizon": (0.5, 5.0)}
    #: Table 1 of the paper.
    paper_gains: ClassVar[dict[str, dict[str, float]]] = {
        "rear": {"convergence_rate": 0.1, "heading_gain": 0.6, "horizon": 2.0, "horizon_step": 0.15},
        "front": {"convergence_rate": 0.25, "heading_gain": 0.3, "horizon": 1.5, "horizon_step": 0.15}}

    law: Literal["optimal_predictive"] = "optimal_predictive"
    convergence_rate: float = Field(0.1, ge=0.0, le=10.0, description="λ (1/m): rate of the desired exponential decay of e_I")
    horizon: float = Field(2.0, gt=0.0, le=50.0, description="s_h (m): prediction horizon in distance")
    horizon_step: float = Field(0.15, gt=0.0, le=50.0, description="s_t (m): spacing of the horizon points")

    _horizon_points = step_count_validator("horizon_step", "horizon", "m", "horizon points", 1, MAX_HORIZON_POINTS)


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


class OptimalPredictive(TwoStageLaw):
    """The paper's optimal predictive law (faithful; see the module docstring for our reading).

    Parameters
    ----------
    params : OptimalPredictiveParams
        λ, k_θ, s_h, s_t and the singularity guards.
    geometry : VehicleGeometry
        Wheelbase L and steering limit δ_max.
    implement : Implement
        The controlled point I = (I_s, I_y).
    actuator : ActuatorParams, optional
        Unused (the law is kinematic), accepted as by every law.
    control_period : float, default 0.05
        Unused (the law is kinematic), accepted as by every law.
    """

    name = "optimal_predictive"
    params_type = OptimalPredictiveParams
    params: OptimalPredictiveParams

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.n_h, self.sigma1, self.sigma2, self.sigma3, self.sigma_e = horizon_sums(
            self.params.convergence_rate, self.params.horizon, self.params.horizon_step)

    def _desired_xi(self, implement_error: float, terms: StageOneTerms,
                    curvature_ahead: Callable[[float], float]) -> float:
        # e''_I at the end of the horizon, from the curvature there: (α²/cos θ̃)[tan δ_m/L − c_h cos θ̃/α]
        alpha, cos_t = terms.alpha, terms.cos_t
        e2 = alpha * alpha / cos_t * (terms.curv_steer - curvature_ahead(self.params.horizon) * cos_t / alpha)
        return -(implement_error * self.sigma1 + alpha * terms.gamma * self.implement.longitudinal * self.sigma2
                 + e2 * self.sigma3 - implement_error * self.sigma_e) / self.sigma2
