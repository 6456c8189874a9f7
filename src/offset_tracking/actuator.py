"""The steering actuator: what turns a steering command into the wheels' actual angle.

The chain, in order: saturation of the command to ±δ_max, a first-order lag of time constant τ
on the angle, a rate limit |δ̇| ≤ δ̇_max, and saturation of the angle. Dead time, dead band, bias
and encoder noise have their place in :meth:`SteeringActuator.step` (a later extension; see
``docs/conventions.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["ActuatorParams", "SteeringActuator"]


@dataclass(frozen=True)
class ActuatorParams:
    """Steering actuator parameters.

    Attributes
    ----------
    limit: δ_max (rad), saturation of the command and of the angle.
    time_constant: τ (s) of the first-order lag; 0 for an ideal actuator.
    rate_limit: δ̇_max (rad/s); ``math.inf`` for none.
    """

    limit: float = 0.6
    time_constant: float = 0.3
    rate_limit: float = 0.5

    def __post_init__(self) -> None:
        if not (0 < self.limit < math.pi / 2):
            raise ValueError(f"actuator limit must be in (0, π/2) rad, got {self.limit}")
        if not (self.time_constant >= 0 and math.isfinite(self.time_constant)):
            raise ValueError(f"time_constant must be >= 0 s, got {self.time_constant}")
        if not (self.rate_limit > 0):
            raise ValueError(f"rate_limit must be > 0 rad/s, got {self.rate_limit}")


class SteeringActuator:
    """Stateful steering actuator; ``angle`` is the actual steering angle δ (rad)."""

    def __init__(self, params: ActuatorParams, initial_angle: float = 0.0) -> None:
        self.params = params
        self.angle = float(initial_angle)

    def reset(self, angle: float = 0.0) -> None:
        self.angle = float(angle)

    def step(self, command: float, dt: float) -> float:
        """Advance by ``dt`` seconds holding ``command`` (rad); returns the new actual angle.

        The lag is integrated exactly (δ → δ_c + (δ − δ_c) e^(−dt/τ)); the rate limit then bounds
        the change to δ̇_max dt. Both are exact for a step held over ``dt``; where the limit binds
        only part of the step, the error is below δ̇_max dt.
        """
        p = self.params
        target = min(max(command, -p.limit), p.limit)
        if p.time_constant > 0:
            new = target + (self.angle - target) * math.exp(-dt / p.time_constant)
        else:
            new = target
        max_change = p.rate_limit * dt
        change = min(max(new - self.angle, -max_change), max_change)
        self.angle = min(max(self.angle + change, -p.limit), p.limit)
        return self.angle
