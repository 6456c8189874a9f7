"""Laws for a side-shift frame (:mod:`offset_tracking.plant.sideshift`): the steering and a fast
lateral actuator share the correction of the working point ("active implement guidance").

Let σ_m be the measured shift and e_I the measured error of the working point. The error the
working point would have with the shift at the centre is e_c = e_I − σ_m cos θ̃_σ (θ̃_σ the heading
error of the frame that carries the shift: the tractor's θ̃, or the towed implement's θ̃ − ψ). The
shift that cancels it is σ* = −e_c / cos θ̃_σ, low-pass filtered over ``filter_time`` (GNSS noise is
not worth chasing) and clipped to the stroke.

``sideshift_coordinated`` (builds on :mod:`.towed`'s preview law, which is ``optimal_preview`` on a
mounted implement)
    The steering law is fed e_c in place of e_I: it steers the *centred* working point to the
    path with its own, slow bandwidth (steering lag, rate limit, the preview's rate weight) and
    so brings the shift back to the centre of its stroke; the shift cancels what the steering has
    not yet corrected, the fast part. The allocation is a frequency split by construction: the
    steering gets everything below its bandwidth, the shift the rest. What the steering law leaves
    as a steady error (a cross slope's sideslip) would keep the shift off centre: an integral of the
    shift's position, z ← z − σ_m T / T_c (``centring_time`` T_c, bounded by ``centring_limit``),
    is added to the error the steering sees, so that in steady state the steering carries the whole
    correction and the shift is back at the centre.

``sideshift_only`` (builds on :mod:`.towed`'s path-shift law, ``lateral_servoing`` when mounted)
    The steering ignores the implement's error (the rear axle follows the path offset by the
    working point's steady-turning offset); the shift alone corrects e_c. The comparison for the
    coordinated law: the shift then carries the whole steering error, and meets its stroke.

The steering-only law is any steering law of the registry (``optimal_preview``): without a shift
command the simulator holds the shift at the centre.

Without a side-shift (``implement.side_shift`` None) both laws command no shift and steer as their
parent law.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

from pydantic import Field

from .base import Observation, Status, SteeringCommand
from .towed import TowedPathShift, TowedPathShiftParams, TowedPreview, TowedPreviewParams

__all__ = ["SideShiftCoordinatedParams", "SideShiftCoordinated", "SideShiftOnlyParams", "SideShiftOnly"]

#: Statuses that hold the last command: the shift is held too.
_HOLD = (Status.LOST_PATH, Status.INVALID_INPUT, Status.STALE_INPUT)


class _ShiftLaw:
    """The shift command beside a steering law (mixin over a :class:`~.base.Law`)."""

    params: TowedPreviewParams | TowedPathShiftParams
    implement: object
    control_period: float

    def _reset_shift(self) -> None:
        self._shift = 0.0
        self._shift_filtered: float | None = None

    def _frame_heading_error(self, obs: Observation) -> float:
        if self.implement.towed is not None and math.isfinite(obs.hitch_angle):
            return obs.heading_error - obs.hitch_angle
        return obs.heading_error

    def _centred_error(self, obs: Observation) -> float:
        """e_c (m): the working point's error with the shift at the centre."""
        sigma = obs.shift_position
        if not math.isfinite(sigma):
            raise ValueError(f"shift position {sigma}: not measured")
        return obs.implement_error - sigma * math.cos(self._frame_heading_error(obs))

    def _with_shift(self, obs: Observation, cmd: SteeringCommand) -> SteeringCommand:
        side_shift = self.implement.side_shift
        if side_shift is None:
            return cmd
        if cmd.status in _HOLD:
            return dataclasses.replace(cmd, shift=self._shift)
        if cmd.status is Status.END_OF_PATH:
            self._shift, self._shift_filtered = 0.0, None
            return dataclasses.replace(cmd, shift=0.0)
        cos_f = max(math.cos(self._frame_heading_error(obs)), 0.2)
        target = -self._centred_error(obs) / cos_f  # finite: compute() let the step through
        tau = self.params.filter_time
        if self._shift_filtered is None or tau <= 0.0:
            self._shift_filtered = target
        else:
            self._shift_filtered += (target - self._shift_filtered) * (1.0 - math.exp(-self.control_period / tau))
        stroke = side_shift.stroke
        self._shift = min(max(self._shift_filtered, -stroke), stroke)
        return dataclasses.replace(cmd, shift=self._shift)


class SideShiftCoordinatedParams(TowedPreviewParams):
    """Parameters of the coordinated steering + side-shift law."""

    law: Literal["sideshift_coordinated"] = "sideshift_coordinated"
    filter_time: float = Field(0.1, ge=0.0, le=5.0, description="s, low-pass of the shift's target; 0 for none")
    centring_time: float = Field(5.0, ge=0.0, le=600.0, description="s, T_c: the steering's target moves by "
                                                                    "−σ_m T / T_c a step (the shift back to the "
                                                                    "centre); 0 for none")
    centring_limit: float = Field(0.5, ge=0.0, le=5.0, description="m, bound of the centring's correction")


class SideShiftCoordinated(_ShiftLaw, TowedPreview):
    """Steering on the centred working point, the shift on the rest (see the module docstring)."""

    name = "sideshift_coordinated"
    params_type = SideShiftCoordinatedParams
    params: SideShiftCoordinatedParams

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._reset_shift()
        self._centring = 0.0

    def reset(self) -> None:
        """Forget the held command, the shift's filter and the centring."""
        super().reset()
        self._reset_shift()
        self._centring = 0.0

    def compute(self, obs: Observation) -> SteeringCommand:
        """The steering command and the shift command (``SteeringCommand.shift``).

        Parameters
        ----------
        obs : Observation
            What the robot measures, with ``shift_position``.

        Returns
        -------
        SteeringCommand
            As every law's, with ``shift`` (m) when the implement has a side-shift.
        """
        return self._with_shift(obs, super().compute(obs))

    def _steer(self, obs: Observation) -> tuple[float, Status, str]:
        if self.implement.side_shift is not None:
            e_c = self._centred_error(obs)
            p = self.params
            if p.centring_time > 0:  # integral of the shift's offset: the steady part goes to the steering
                step = -obs.shift_position * self.control_period / p.centring_time
                self._centring = min(max(self._centring + step, -p.centring_limit), p.centring_limit)
            obs = dataclasses.replace(obs, implement_error=e_c + self._centring)
        return super()._steer(obs)


class SideShiftOnlyParams(TowedPathShiftParams):
    """Parameters of the shift-only law (steering by the path shift, the shift corrects)."""

    law: Literal["sideshift_only"] = "sideshift_only"
    filter_time: float = Field(0.1, ge=0.0, le=5.0, description="s, low-pass of the shift's target; 0 for none")


class SideShiftOnly(_ShiftLaw, TowedPathShift):
    """The steering ignores the implement, the shift corrects it (see the module docstring)."""

    name = "sideshift_only"
    params_type = SideShiftOnlyParams
    params: SideShiftOnlyParams

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._reset_shift()

    def reset(self) -> None:
        """Forget the held command, the last offset and the shift's filter."""
        super().reset()
        self._reset_shift()

    def compute(self, obs: Observation) -> SteeringCommand:
        """The steering command and the shift command (``SteeringCommand.shift``).

        Parameters
        ----------
        obs : Observation
            What the robot measures, with ``shift_position``.

        Returns
        -------
        SteeringCommand
            As every law's, with ``shift`` (m) when the implement has a side-shift.
        """
        cmd = super().compute(obs)
        if self.implement.side_shift is not None and cmd.status not in _HOLD and cmd.status is not Status.END_OF_PATH \
                and not math.isfinite(obs.shift_position):
            return SteeringCommand(self._last, Status.INVALID_INPUT, "shift position not measured: holding",
                                   self._shift)
        return self._with_shift(obs, cmd)
