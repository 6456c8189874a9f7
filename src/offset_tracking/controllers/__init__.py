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
| ``optimal_predictive_slip`` | implement | the paper's law with sideslip observer (named variant) |
| ``backstepping_slip`` | implement | backstepping with sideslip observer (named variant) |
| ``optimal_preview`` | implement | LQ optimal preview control (beyond the paper, this project's law) |
| ``towed_path_shift`` | towed implement | rear axle offset by the implement's steady-turning offset (practitioner's baseline) |
| ``towed_preview`` | towed implement | the preview law on the tractor–implement model (this project's) |
| ``sideshift_coordinated`` | implement + side-shift | steering on the centred point, the shift on the rest (this project's) |
| ``sideshift_only`` | implement + side-shift | path-shift steering, the shift alone corrects (comparison) |

Adding a law is one entry in :data:`_LAW_CLASSES`: a :class:`~.base.Law` subclass with a ``name``
and a ``params_type`` (a :class:`~.base.LawParams` with a ``law`` literal field). The registry
:data:`LAWS`, the scenario files' parameter union :data:`ControllerParams` and the generated
parameter reference (``docs/laws.md``) follow from it.

:class:`~offset_tracking.controllers.delay.DelayCompensated` wraps any of them to feed it the
state predicted over the known dead time; :class:`~.observation.Observer` builds the observation
every law sees.
"""

from __future__ import annotations

from typing import Annotated, Union

from pydantic import Field

from ..parameters import parameter_table
from ..plant.actuator import ActuatorParams
from ..plant.vehicle import Implement, VehicleGeometry
from .backstepping import Backstepping, BacksteppingParams
from .base import Controller, Law, LawParams, Observation, Status, SteeringCommand
from .geometric import (OffsetPurePursuit, OffsetPurePursuitParams, PurePursuit, PurePursuitParams, Stanley,
                        StanleyParams)
from .lateral_servoing import LateralServoing, LateralServoingParams, RearAxle, RearAxleParams
from .nmpc import NMPC, NMPCParams
from .observation import Observer, make_observation
from .optimal_predictive import OptimalPredictive, OptimalPredictiveParams, horizon_sums
from .preview import OptimalPreview, PreviewParams
from .replay import CommandReplay
from .sideshift import SideShiftCoordinated, SideShiftCoordinatedParams, SideShiftOnly, SideShiftOnlyParams
from .slip import (BacksteppingSlip, BacksteppingSlipParams, OptimalPredictiveSlip, OptimalPredictiveSlipParams,
                   SlipObserver)
from .towed import TowedPathShift, TowedPathShiftParams, TowedPreview, TowedPreviewParams

__all__ = [
    "Controller", "Law", "Observation", "Observer", "make_observation", "Status", "SteeringCommand", "LawParams",
    "OptimalPredictive", "OptimalPredictiveParams", "horizon_sums",
    "Backstepping", "BacksteppingParams", "LateralServoing", "LateralServoingParams", "RearAxle", "RearAxleParams",
    "PurePursuit", "PurePursuitParams", "OffsetPurePursuit", "OffsetPurePursuitParams", "Stanley", "StanleyParams",
    "NMPC", "NMPCParams", "CommandReplay", "SlipObserver", "OptimalPredictiveSlip", "OptimalPredictiveSlipParams",
    "BacksteppingSlip", "BacksteppingSlipParams", "OptimalPreview", "PreviewParams", "TowedPathShift",
    "TowedPathShiftParams", "TowedPreview", "TowedPreviewParams", "SideShiftCoordinated", "SideShiftCoordinatedParams",
    "SideShiftOnly", "SideShiftOnlyParams", "LAWS", "ControllerParams",
    "make_controller", "default_params", "parameter_reference",
]

#: Every law of the registry, in the order tables list them.
_LAW_CLASSES: tuple[type[Law], ...] = (
    OptimalPredictive, Backstepping, LateralServoing, RearAxle, PurePursuit, OffsetPurePursuit, Stanley, NMPC,
    OptimalPredictiveSlip, BacksteppingSlip, OptimalPreview, TowedPathShift, TowedPreview, SideShiftCoordinated,
    SideShiftOnly,
)

#: law name → (parameter model, controller class)
LAWS: dict[str, tuple[type[LawParams], type[Law]]] = {cls.name: (cls.params_type, cls) for cls in _LAW_CLASSES}

#: The parameters of any law, told apart by their ``law`` field (for scenario files).
ControllerParams = Annotated[Union[tuple(model for model, _ in LAWS.values())], Field(discriminator="law")]


def parameter_reference() -> str:
    """Markdown reference of every law's parameters: name, default, meaning and range (generated
    from the parameter models, so it cannot go stale; ``docs/laws.md`` is this text).

    Returns
    -------
    str
        The Markdown text: one section per law of :data:`LAWS`, in their order, each with a table
        of its parameters (name, default, meaning, range, range a tuner searches).
    """
    lines = ["# Parameters of the laws", "",
             "Generated by `offset-tracking laws` from the parameter models. Give them in a scenario's",
             "`[controller]` table (or an `[[alternatives]]` table) with `law = \"NAME\"`.", ""]
    for law, (model, cls) in LAWS.items():
        summary = (cls.__doc__ or "").strip().splitlines()[0]
        lines += [f"## `{law}`", "", summary, "", "| parameter | default | meaning | range | tuned over |",
                  "|---|---:|---|---|---|"]
        for name, default, description, rng in parameter_table(model, skip=("law",)):
            tuned = model.tuning_ranges.get(name)
            meaning = description.replace("|", "\\|")
            lines.append(f"| `{name}` | {default!r} | {meaning} | {rng} | "
                         f"{'' if tuned is None else f'{tuned[0]:g} … {tuned[1]:g}'} |")
        lines.append("")
    return "\n".join(lines)


def default_params(law: str, implement: Implement) -> LawParams:
    """Default parameters of ``law`` for this implement: the paper's gains for its side (front or
    rear) where it gives them, every other field the model's default.

    Parameters
    ----------
    law : str
        A law name of :data:`LAWS`.
    implement : Implement
        The controlled point; its side is rear when ``longitudinal`` (I_s) < 0, front otherwise.

    Returns
    -------
    LawParams
        The law's parameter model (``LAWS[law][0]``) with those values.

    Raises
    ------
    ValueError
        When ``law`` is not a known law.
    """
    if law not in LAWS:
        raise ValueError(f"unknown law {law!r}; known: {', '.join(LAWS)}")
    model = LAWS[law][0]
    side = "rear" if implement.longitudinal < 0 else "front"
    return model(**model.paper_gains.get(side, {}))


def make_controller(params: LawParams, geometry: VehicleGeometry, implement: Implement,
                    actuator: ActuatorParams | None = None, control_period: float = 0.05) -> Law:
    """Build the law of ``params.law`` for this robot; ``actuator`` (and ``control_period``) is the
    plant model a model-based law (the NMPC, the preview law) believes.

    Parameters
    ----------
    params : LawParams
        The law's parameters; their ``law`` field picks the law of :data:`LAWS`.
    geometry : VehicleGeometry
        Wheelbase L (m) and steering limit δ_max (rad).
    implement : Implement
        The controlled point I = (I_s, I_y) (m, robot frame).
    actuator : ActuatorParams, optional
        The steering actuator a model-based law believes; default ``ActuatorParams()``. The other
        laws ignore it.
    control_period : float, default 0.05
        Period (s) of the calls to :meth:`Controller.compute`, for the laws that discretise in time.

    Returns
    -------
    Law
        The controller: an instance of the class registered for ``params.law``.
    """
    return LAWS[params.law][1](params, geometry, implement, actuator, control_period)
