"""Steering laws behind one interface (:class:`Controller`), and the registry that builds them.

| law (``law = ...``) | controls | source |
| --- | --- | --- |
| ``optimal_predictive`` | implement | the paper (faithful) |
| ``backstepping`` | implement | predecessor paper (reconstructed) |
| ``lateral_servoing`` | rear axle, shifted for the implement | predecessor paper (reconstructed) |
| ``rear_axle`` | rear axle | chained form (Thuilot / Lenain) |
| ``pure_pursuit`` | rear axle | Coulter |
| ``pure_pursuit_offset`` | point (I_s, 0), path shifted by −I_y | our construction |
| ``stanley`` | front axle | Thrun / Hoffmann |
| ``nmpc`` | implement | numerical MPC (CasADi + IPOPT) |
"""

from __future__ import annotations

from typing import Annotated, Union

from pydantic import Field

from ..actuator import ActuatorParams
from ..vehicle import Implement, VehicleGeometry
from .backstepping import Backstepping, BacksteppingParams
from .base import Controller, Observation, Status, SteeringCommand
from .geometric import (OffsetPurePursuit, OffsetPurePursuitParams, PurePursuit, PurePursuitParams, Stanley,
                        StanleyParams)
from .lateral_servoing import LateralServoing, LateralServoingParams, RearAxle, RearAxleParams
from .nmpc import NMPC, NMPCParams
from .optimal_predictive import OptimalPredictive, OptimalPredictiveParams, horizon_sums
from .replay import CommandReplay
from .two_stage import LawParams

__all__ = [
    "Controller", "Observation", "Status", "SteeringCommand", "LawParams",
    "OptimalPredictive", "OptimalPredictiveParams", "horizon_sums",
    "Backstepping", "BacksteppingParams", "LateralServoing", "LateralServoingParams", "RearAxle", "RearAxleParams",
    "PurePursuit", "PurePursuitParams", "OffsetPurePursuit", "OffsetPurePursuitParams", "Stanley", "StanleyParams",
    "NMPC", "NMPCParams", "CommandReplay", "LAWS", "ControllerParams", "make_controller", "default_params",
]

#: law name → (parameter model, controller class)
LAWS: dict[str, tuple[type[LawParams], type[Controller]]] = {
    "optimal_predictive": (OptimalPredictiveParams, OptimalPredictive),
    "backstepping": (BacksteppingParams, Backstepping),
    "lateral_servoing": (LateralServoingParams, LateralServoing),
    "rear_axle": (RearAxleParams, RearAxle),
    "pure_pursuit": (PurePursuitParams, PurePursuit),
    "pure_pursuit_offset": (OffsetPurePursuitParams, OffsetPurePursuit),
    "stanley": (StanleyParams, Stanley),
    "nmpc": (NMPCParams, NMPC),
}

#: The parameters of any law, told apart by their ``law`` field (for scenario files).
ControllerParams = Annotated[
    Union[OptimalPredictiveParams, BacksteppingParams, LateralServoingParams, RearAxleParams, PurePursuitParams,
          OffsetPurePursuitParams, StanleyParams, NMPCParams],
    Field(discriminator="law"),
]

# The paper's gains where it gives them (Table 1, and the predecessor's for backstepping), by
# implement position; every other field keeps its model default.
_PAPER_GAINS = {
    ("optimal_predictive", "rear"): {"convergence_rate": 0.1, "heading_gain": 0.6, "horizon": 2.0, "horizon_step": 0.15},
    ("optimal_predictive", "front"): {"convergence_rate": 0.25, "heading_gain": 0.3, "horizon": 1.5,
                                      "horizon_step": 0.15},
    ("backstepping", "rear"): {"lateral_gain": 0.2, "heading_gain": 0.6},
    ("backstepping", "front"): {"lateral_gain": 0.1, "heading_gain": 0.5},
}


def default_params(law: str, implement: Implement) -> LawParams:
    """Default parameters of ``law`` for this implement (the paper's gains where it gives them)."""
    if law not in LAWS:
        raise ValueError(f"unknown law {law!r}; known: {', '.join(LAWS)}")
    side = "rear" if implement.longitudinal < 0 else "front"
    return LAWS[law][0](**_PAPER_GAINS.get((law, side), {}))


def make_controller(params: LawParams, geometry: VehicleGeometry, implement: Implement,
                    actuator: ActuatorParams | None = None) -> Controller:
    """Build the controller of ``params.law``; ``actuator`` is the plant model a model-based law
    (the NMPC) believes."""
    _, cls = LAWS[params.law]
    if cls is NMPC:
        return NMPC(params, geometry, implement, actuator)
    return cls(params, geometry, implement)
