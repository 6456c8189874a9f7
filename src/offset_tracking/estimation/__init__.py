"""State estimation between the sensors and the laws: an extended Kalman filter on the pose, the
steering actuator's angle and a slip model per axle (:mod:`.ekf`), built on the plant's own models
run forward (:mod:`.predictor`, also the delay compensation's prediction). Its inputs are plain
numbers (fixes with the time they were taken, encoder, commands, speed, IMU), so the simulator,
the replay of a log and the ROS node feed it alike.
"""

from .ekf import SLIP_NAMES, STATE_NAMES, Estimate, Estimator, EstimatorParams, carry_over, patch_drift
from .predictor import Predictor

__all__ = ["Estimator", "EstimatorParams", "Estimate", "Predictor", "STATE_NAMES", "SLIP_NAMES", "carry_over",
           "patch_drift"]
