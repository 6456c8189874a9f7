"""The plant: what the robot physically is and does, each part its own small model with its own
parameters (:mod:`.vehicle`: geometry, implement point, kinematics, implement error;
:mod:`.actuator`: steering dead time, lag, rate limit, bias, encoder; :mod:`.slip`: sideslip on
the ground, its patches and the slope's steady crab; :mod:`.sensors`: the GNSS receiver and the
IMU), composed by :class:`~.robot.Robot`.
"""

from .actuator import ACTUATOR_PRESETS, ActuatorParams, SteeringActuator
from .robot import Robot
from .sensors import GNSS_PRESETS, IMU, IMU_PRESETS, Fix, GNSSParams, GNSSReceiver, IMUParams
from .slip import GROUND_PRESETS, GroundPatches, SlipParams, steady_crab
from .vehicle import Implement, Pose, VehicleGeometry, antenna_offset, bicycle_step, implement_error, terrain_attitude

__all__ = ["ACTUATOR_PRESETS", "ActuatorParams", "SteeringActuator", "Robot", "GNSS_PRESETS", "Fix", "GNSSParams",
           "GNSSReceiver", "IMU_PRESETS", "IMUParams", "IMU", "GROUND_PRESETS", "SlipParams", "GroundPatches",
           "steady_crab", "Implement", "Pose", "VehicleGeometry", "antenna_offset", "bicycle_step", "implement_error",
           "terrain_attitude"]
