"""Open-loop replay of a command sequence (the offline optimum, or a logged run), behind the same
interface as the laws."""

from __future__ import annotations

from typing import Sequence

from ..plant.vehicle import Implement, VehicleGeometry
from .base import Controller, Observation, Status

__all__ = ["CommandReplay"]


class CommandReplay(Controller):
    """Returns ``commands[k]`` at control step k = round(time / period); the last one past the end."""

    name = "replay"

    def __init__(self, commands: Sequence[float], period: float, geometry: VehicleGeometry,
                 implement: Implement, name: str = "replay") -> None:
        super().__init__(geometry, implement)
        if len(commands) == 0:
            raise ValueError("CommandReplay needs at least one command")
        self.commands = [float(c) for c in commands]
        self.period = float(period)
        self.name = name

    def _steer(self, obs: Observation) -> tuple[float, Status, str]:
        k = int(round(obs.time / self.period))
        if k >= len(self.commands):
            return self.commands[-1], Status.OK, "past the recorded commands: holding the last one"
        return self.commands[k], Status.OK, ""
