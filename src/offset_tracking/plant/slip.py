"""Wheel sideslip on the ground: how far each axle slides sideways (``control-laws.md`` §7).

β = β_0 + k (a_gravity,left − v² κ) per axle: the centripetal term makes the axles slide out of a
turn (β < 0 in a left turn), the cross-slope term makes them slide downhill. The ground
(``ground = "grass"``, ...) fills the gains k it does not give. Ground patches scale both β by a
random factor along the path (:class:`GroundPatches`, from their own random stream), and
:func:`steady_crab` is the heading and steering with which a robot runs straight along a line on
the slope while it slides.
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from ..parameters import Parameters

__all__ = ["GRAVITY", "GROUND_PRESETS", "SlipParams", "GroundPatches", "steady_crab"]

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
    patch_sigma : float, default 0.0
        Ground patches: both β are scaled by 1 + ε(d), ε a first-order Gauss–Markov process in the
        distance travelled d with this stationary σ (relative); 0 = none; in [0, 1].
    patch_length : float, default 5.0
        m, the patches' correlation length; in (0, 1000].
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
    patch_sigma: float = Field(0.0, ge=0, le=1, description="relative σ of the slip's variation along the path "
                                                           "(ground patches)")
    patch_length: float = Field(5.0, gt=0, le=1e3, description="m, correlation length of the ground patches")

    @property
    def active(self) -> bool:
        """Whether any sideslip acts."""
        return any((self.rear_gain, self.front_gain, self.rear_offset, self.front_offset, self.slope))

    def sideslip(self, speed: float, steering: float, heading: float, wheelbase: float,
                 factor: float = 1.0) -> tuple[float, float]:
        """(β_R, β_F) (rad) for the current motion: speed (m/s), steering angle (rad), heading (rad),
        wheelbase (m), and the ground patches' factor.

        The lateral acceleration is a = g sin(slope) sin(downhill − θ) − v² tan δ / L (m/s², to the
        robot's left), and β = factor × (β_0 + k a) per axle.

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
        factor : float, default 1.0
            Scales both angles (:class:`GroundPatches`).

        Returns
        -------
        rear : float
            β_R (rad, left-positive), the sideslip angle of the rear axle.
        front : float
            β_F (rad, left-positive), the sideslip angle of the front axle.
        """
        lateral = GRAVITY * math.sin(self.slope) * math.sin(self.downhill - heading) - speed * speed * math.tan(
            steering) / wheelbase
        if factor == 1.0:
            return (self.rear_offset + self.rear_gain * lateral, self.front_offset + self.front_gain * lateral)
        return (factor * (self.rear_offset + self.rear_gain * lateral),
                factor * (self.front_offset + self.front_gain * lateral))


class GroundPatches:
    """The slip factor 1 + ε(d) of ground patches along the distance travelled (see
    :class:`SlipParams`): ε is first-order Gauss–Markov in the distance (stationary σ
    ``patch_sigma``, correlation length ``patch_length``), drawn from ``rng``; the factor is
    clipped at 0. Without patches (σ = 0) the factor is 1 and nothing is drawn."""

    def __init__(self, params: SlipParams, rng: np.random.Generator) -> None:
        self.sigma = params.patch_sigma
        self.length = params.patch_length
        self.rng = rng
        self._eps = float(rng.normal(0.0, self.sigma)) if self.sigma > 0 else 0.0
        self.factor = max(1.0 + self._eps, 0.0)

    def advance(self, distance: float) -> float:
        """Move ``distance`` m on and return the factor there (≥ 0)."""
        if self.sigma > 0:
            a = math.exp(-abs(distance) / self.length)
            self._eps = a * self._eps + self.sigma * math.sqrt(1.0 - a * a) * float(self.rng.normal())
            self.factor = max(1.0 + self._eps, 0.0)
        return self.factor


def steady_crab(slip: SlipParams, speed: float, wheelbase: float, heading: float, bias: float = 0.0,
                factor: float = 1.0) -> tuple[float, float]:
    """The steady crab on a straight of heading ``heading`` (rad): (θ̃, actuator angle), the heading
    error and the actuator's angle with which the robot runs straight along the line while it
    slides: its velocity along the line (θ̃ = −β_R) and no yaw (tan(δ_w + β_F) = tan β_R, δ_w the
    wheels' angle = actuator angle + ``bias``); ``factor`` is the ground patches' factor. A fixed
    point (β depends on the heading and the steering)."""
    th_err, wheel = 0.0, 0.0
    for _ in range(20):
        b_r, b_f = slip.sideslip(speed, wheel, heading + th_err, wheelbase, factor)
        th_err, new = -b_r, b_r - b_f
        if abs(new - wheel) < 1e-15:
            break
        wheel = new
    return th_err, wheel - bias
