"""Backstepping on the implement, the predecessor paper's second law (*reconstructed*).

The predecessor (arXiv 2503.05835) could not be read in full; this law is reconstructed from the
seed paper's notation (``control-laws.md`` §5). Stage 1 imposes a first-order convergence of the
implement error in distance, e'_I = −k_y e_I, through ξ = α (1 − γ I_y) tan θ̃::

    ξ_d = −k_y e_I − α γ I_s,   θ̃_d = arctan(ξ_d / (α (1 − γ I_y)))

and stage 2 is the shared backstepping steering law (:mod:`.two_stage`). It is the optimal
predictive law with a first-order target and no horizon. Paper gains: rear k_y 0.2, k_θ 0.6;
front k_y 0.1, k_θ 0.5.
"""

from __future__ import annotations

from typing import Callable, ClassVar, Literal

from pydantic import Field

from .two_stage import StageOneTerms, TwoStageLaw, TwoStageParams

__all__ = ["BacksteppingParams", "Backstepping"]


class BacksteppingParams(TwoStageParams):
    """Parameters of the implement backstepping law (rates per metre)."""

    tuning_ranges: ClassVar[dict[str, tuple[float, float]]] = {"lateral_gain": (0.02, 1.5), "heading_gain": (0.1, 2.0)}

    #: The predecessor paper's gains.
    paper_gains: ClassVar[dict[str, dict[str, float]]] = {"rear": {"lateral_gain": 0.2, "heading_gain": 0.6},
                                                          "front": {"lateral_gain": 0.1, "heading_gain": 0.5}}

    law: Literal["backstepping"] = "backstepping"
    lateral_gain: float = Field(0.2, gt=0.0, le=20.0, description="k_y (1/m): convergence rate of e_I")


class Backstepping(TwoStageLaw):
    """Backstepping on the implement point (reconstructed; see the module docstring)."""

    name = "backstepping"
    params_type = BacksteppingParams
    params: BacksteppingParams

    def _desired_xi(self, implement_error: float, terms: StageOneTerms,
                    curvature_ahead: Callable[[float], float]) -> float:
        return -self.params.lateral_gain * implement_error - terms.alpha * terms.gamma * self.implement.longitudinal
