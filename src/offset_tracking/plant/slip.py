"""Wheel sideslip on the ground: how far each axle slides sideways (``control-laws.md`` §7).

β = β_0 + k (a_gravity,left − v² κ) per axle: the centripetal term makes the axles slide out of a
turn (β < 0 in a left turn), the cross-slope term makes them slide downhill. The ground
(``ground = "grass"``, ...) fills the gains k it does not give.
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

from pydantic import Field

from ..parameters import Parameters

__all__ = ["GRAVITY", "GROUND_PRESETS", "SlipParams"]

GRAVITY = 9.81

#: Sideslip per lateral acceleration (rad per m/s²) of the rear and front axles, by ground.
GROUND_PRESETS: dict[str, dict[str, float]] = {
    "none": {"rear_gain": 0.0, "front_gain": 0.0},
    "dry": {"rear_gain": 0.01, "front_gain": 0.01},
    "grass": {"rear_gain": 0.03, "front_gain": 0.04},
    "wet": {"rear_gain": 0.06, "front_gain": 0.08},
}


class SlipParams(Parameters):
    """Wheel sideslip: β = β_0 + k (a_gravity,left − v² κ), per axle.

    ``ground`` fills ``rear_gain`` and ``front_gain`` (:data:`GROUND_PRESETS`) when they are not
    given. Gravity pulls the robot with g sin(slope) sin(downhill − θ) to its left.

    Parameters
    ----------
    ground : {"none", "dry", "grass", "wet"}, default "none"
        Fills the gains not given.
    rear_gain, front_gain : float, default 0.0
        k_R, k_F (rad per m/s² of lateral acceleration); in [0, 1].
    rear_offset : float, default 0.0
        β_R0 (rad), constant rear sideslip (a side draft); in [−0.25, 0.25].
    front_offset : float, default 0.0
        β_F0 (rad), constant front sideslip; in [−0.25, 0.25].
    slope : float, default 0.0
        rad, cross-slope of the field; in [0, 0.5).
    downhill : float, default 0.0
        rad, downhill direction (world, counter-clockwise from +x); in [−2π, 2π].
    """

    presets: ClassVar = GROUND_PRESETS
    preset_field: ClassVar[str] = "ground"

    ground: Literal["none", "dry", "grass", "wet"] = Field("none", description="fills the gains not given")
    rear_gain: float = Field(0.0, ge=0, le=1, description="k_R (rad per m/s² of lateral acceleration)")
    front_gain: float = Field(0.0, ge=0, le=1, description="k_F (rad per m/s² of lateral acceleration)")
    rear_offset: float = Field(0.0, ge=-0.25, le=0.25, description="β_R0 (rad), constant rear sideslip (a side draft)")
    front_offset: float = Field(0.0, ge=-0.25, le=0.25, description="β_F0 (rad), constant front sideslip")
    slope: float = Field(0.0, ge=0, lt=0.5, description="rad, cross-slope of the field")
    downhill: float = Field(0.0, ge=-2 * math.pi, le=2 * math.pi, description="rad, downhill direction (world, CCW from +x)")

    @property
    def active(self) -> bool:
        """Whether any sideslip acts."""
        return any((self.rear_gain, self.front_gain, self.rear_offset, self.front_offset, self.slope))

    def sideslip(self, speed: float, steering: float, heading: float, wheelbase: float) -> tuple[float, float]:
        """(β_R, β_F) (rad) for the current motion: speed (m/s), steering angle (rad), heading (rad),
        wheelbase (m).

        The lateral acceleration is a = g sin(slope) sin(downhill − θ) − v² tan δ / L (m/s², to the
        robot's left), and β = β_0 + k a per axle.

        Parameters
        ----------
        speed : float
            v (m/s) at the rear axle.
        steering : float
            δ (rad, left-positive), the wheels' angle.
        heading : float
            θ (rad, counter-clockwise from +x).
        wheelbase : float
            L (m).

        Returns
        -------
        rear : float
            β_R (rad, left-positive), the sideslip angle of the rear axle.
        front : float
            β_F (rad, left-positive), the sideslip angle of the front axle.
        """
        lateral = GRAVITY * math.sin(self.slope) * math.sin(self.downhill - heading) - speed * speed * math.tan(
            steering) / wheelbase
        return (self.rear_offset + self.rear_gain * lateral, self.front_offset + self.front_gain * lateral)
