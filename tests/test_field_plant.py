"""The plant's field effects: the steering angle's mean over a step, the body's attitude on a
slope and the antenna it moves, the IMU, the ground patches and the crab start."""

import math

import numpy as np
import pytest

from offset_tracking.plant.actuator import ActuatorParams, SteeringActuator


@pytest.mark.parametrize("params", [ActuatorParams(time_constant=0.3, rate_limit=5.0),
                                    ActuatorParams(time_constant=0.3, rate_limit=0.25),
                                    ActuatorParams(time_constant=0.0, rate_limit=0.5)])
def test_mean_angle_is_the_average_over_the_step(params):
    # the mean over one 10 ms step against the average of the same move cut into 1000 sub-steps
    for command in (0.02, 0.3, -0.5):
        act = SteeringActuator(params, 0.1, 0.01)
        act.step(command)
        fine = SteeringActuator(params, 0.1, 1e-5)
        angles = np.array([0.1] + [fine.step(command) for _ in range(1000)])
        trapezoid = np.mean(0.5 * (angles[1:] + angles[:-1]))
        lagged_only = abs(command - 0.1) * (1 - math.exp(-0.01 / 0.3)) < params.rate_limit * 0.01
        if params.time_constant > 0 and lagged_only:
            assert act.mean_angle == pytest.approx(trapezoid, abs=1e-8)
        assert min(0.1, act.angle) - 1e-12 <= act.mean_angle <= max(0.1, act.angle) + 1e-12
