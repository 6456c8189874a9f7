"""The plant: what the robot physically is and does, each part its own small model with its own
parameters (:mod:`.vehicle`: geometry, implement point, kinematics, implement error;
:mod:`.actuator`: steering dead time, lag, rate limit, bias, encoder; :mod:`.slip`: sideslip on
the ground; :mod:`.sensors`: the GNSS receiver), composed by :class:`~.robot.Robot`.
"""

from .actuator import ACTUATOR_PRESETS, ActuatorParams, SteeringActuator
from .robot import Robot
from .sensors import GNSS_PRESETS, Fix, GNSSParams, GNSSReceiver
from .slip import GROUND_PRESETS, SlipParams
from .vehicle import Implement, Pose, VehicleGeometry, bicycle_step, implement_error

__all__ = ["ACTUATOR_PRESETS", "ActuatorParams", "SteeringActuator", "Robot", "GNSS_PRESETS", "Fix", "GNSSParams",
           "GNSSReceiver", "GROUND_PRESETS", "SlipParams", "Implement", "Pose", "VehicleGeometry", "bicycle_step",
           "implement_error"]
