"""offset-tracking: path following for the implement (offset point) of agricultural robots.

The pieces, each its own module: :mod:`~offset_tracking.path` (reference path Γ and the tracking
projection), :mod:`~offset_tracking.vehicle` (geometry, kinematics, implement error),
:mod:`~offset_tracking.actuator` (steering actuator), :mod:`~offset_tracking.controllers` (the
steering laws), :mod:`~offset_tracking.scenario` (scenario files), :mod:`~offset_tracking.simulation`
(closed loop), :mod:`~offset_tracking.metrics`, :mod:`~offset_tracking.plotting`, and the command
line :mod:`~offset_tracking.cli`.
"""

from .actuator import ActuatorParams, SteeringActuator
from .controllers import Controller, Observation, OptimalPredictive, OptimalPredictiveParams, Status, SteeringCommand
from .path import Path, PathTracker, Projection, Segment, arc, clothoid, straight
from .scenario import Scenario, ScenarioError, load_scenario
from .simulation import RunResult, simulate
from .vehicle import Implement, Pose, VehicleGeometry

__version__ = "0.1.0"

__all__ = [
    "ActuatorParams", "SteeringActuator", "Controller", "Observation", "OptimalPredictive",
    "OptimalPredictiveParams", "Status", "SteeringCommand", "Path", "PathTracker", "Projection", "Segment",
    "arc", "clothoid", "straight", "Scenario", "ScenarioError", "load_scenario", "RunResult", "simulate",
    "Implement", "Pose", "VehicleGeometry",
]
