"""offset-tracking: path following for the implement (offset point) of agricultural robots.

The package is layered; each layer imports only from the layers below it (``docs/architecture.md``):

=================  ==========================================================================
``cli``            the command line
``studies``        compare, tuning, sweeps, Monte Carlo, the paper's experiments, the offline optimum
``simulation``     the closed loop  |  ``field``: logged runs evaluated and replayed, the ROS 2 node
``scenario``       scenario files, built from the components' parameter models; ``Scenario.build``
``controllers``    the steering laws and the observation they see  |  ``io``: files in and out
``plant``          vehicle, actuator, sideslip, GNSS  |  ``metrics``  |  ``plotting``
``geometry``       the path, the tracking projection, geographic frames
``parameters``     the one parameter model every component uses
=================  ==========================================================================

The names below are the public API; the heavier parts (CasADi, pyproj, Matplotlib) load when
first used.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from ._version import __version__
from .controllers import (LAWS, Controller, Observation, OptimalPredictive, OptimalPredictiveParams, Status,
                          SteeringCommand, default_params, make_controller)
from .geometry import Path, PathTracker, Projection, Segment, arc, clothoid, straight
from .plant import ActuatorParams, GNSSParams, Implement, Pose, SlipParams, SteeringActuator, VehicleGeometry
from .scenario import RunParts, Scenario, ScenarioError, builtin_scenarios, load_scenario
from .simulation import RunResult, simulate

#: name → module of the exports loaded on first use
_LAZY = {
    "compare": "offset_tracking.studies.compare",
    "tune": "offset_tracking.studies.tuning",
    "monte_carlo": "offset_tracking.studies.monte_carlo",
    "load_path": "offset_tracking.io.paths",
    "read_log": "offset_tracking.io.logs",
    "evaluate": "offset_tracking.field.evaluate",
    "replay": "offset_tracking.field.replay",
    "plot_run": "offset_tracking.plotting",
    "LocalFrame": "offset_tracking.geometry.geo",
}

__all__ = [
    "__version__", "LAWS", "Controller", "Observation", "OptimalPredictive", "OptimalPredictiveParams", "Status",
    "SteeringCommand", "default_params", "make_controller", "Path", "PathTracker", "Projection", "Segment", "arc",
    "clothoid", "straight", "ActuatorParams", "GNSSParams", "Implement", "Pose", "SlipParams", "SteeringActuator",
    "VehicleGeometry", "RunParts", "Scenario", "ScenarioError", "builtin_scenarios", "load_scenario", "RunResult",
    "simulate", *_LAZY,
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'offset_tracking' has no attribute {name!r}")
