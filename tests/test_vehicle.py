import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from offset_tracking.plant.actuator import ActuatorParams, SteeringActuator
from offset_tracking.geometry import Path, PathTracker, arc, straight
from offset_tracking.plant.vehicle import (Implement, Pose, VehicleGeometry, bicycle_step, curvilinear_rates,
                                     implement_error, implement_error_osculating, implement_error_straight)


@given(delta=st.floats(-0.6, 0.6), dt=st.floats(0.001, 0.5))
def test_bicycle_step_moves_on_the_circle_of_the_steering_angle(delta, dt):
    L, v = 1.5, 2.0
    pose = Pose(1.0, -2.0, 0.3)
    end = bicycle_step(pose, v, delta, L, dt)
    many = pose
    for _ in range(50):
        many = bicycle_step(many, v, delta, L, dt / 50)
    assert (end.x, end.y, end.heading) == pytest.approx((many.x, many.y, many.heading), abs=1e-9)
    assert end.heading - pose.heading == pytest.approx(v * dt * math.tan(delta) / L, abs=1e-12)
    if abs(delta) > 1e-3:
        r = L / math.tan(delta)
        cx, cy = pose.x - r * math.sin(pose.heading), pose.y + r * math.cos(pose.heading)
        assert math.hypot(end.x - cx, end.y - cy) == pytest.approx(abs(r), rel=1e-9)


def test_implement_position_and_inverse():
    imp = Implement(-2.0, -0.5)
    pose = Pose(3.0, 4.0, math.pi / 2)
    assert imp.position(pose) == pytest.approx((3.5, 2.0))
    back = imp.rear_axle_from(*imp.position(pose), pose.heading)
    assert (back.x, back.y) == pytest.approx((pose.x, pose.y))


def test_geometry_validation():
    with pytest.raises(ValueError, match="wheelbase"):
        VehicleGeometry(wheelbase=0)
    with pytest.raises(ValueError, match="steering_limit"):
        VehicleGeometry(steering_limit=2.0)
    assert VehicleGeometry(1.5, 0.6).min_turning_radius == pytest.approx(1.5 / math.tan(0.6))


@given(y=st.floats(-0.8, 0.8), th=st.floats(-0.8, 0.8), i_s=st.floats(-3, 3), i_y=st.floats(-1, 1))
def test_implement_error_approximations_are_exact_in_their_cases(y, th, i_s, i_y):
    imp = Implement(i_s, i_y)
    # straight path along +x: robot at s = 10, lateral y, heading θ̃
    line = Path.from_primitives([straight(30)])
    pose = Pose(10.0, y, th)
    exact = implement_error(PathTracker(line, initial_s=10 + i_s), pose, imp).lateral_error
    assert implement_error_straight(y, th, imp) == pytest.approx(exact, abs=1e-9)
    # a circle of radius 12 (left): the osculating-circle form is exact there
    circle = Path.from_primitives([arc(12, 70)])
    s0 = 30.0
    px, py, th0, _ = circle.pose(s0)
    pose = Pose(px - y * math.sin(th0), py + y * math.cos(th0), th0 + th)
    exact = implement_error(PathTracker(circle, initial_s=s0 + i_s), pose, imp).lateral_error
    assert implement_error_osculating(y, th, 1 / 12, imp) == pytest.approx(exact, abs=1e-9)
    assert implement_error_osculating(y, th, 0.0, imp) == pytest.approx(implement_error_straight(y, th, imp))


def test_straight_approximation_bias_on_an_arc_is_c_is_squared_over_two():
    imp = Implement(-2.0, 0.0)
    assert (implement_error_straight(0, 0, imp) - implement_error_osculating(0, 0, 0.05, imp)
            ) == pytest.approx(0.05 * 4 / 2, rel=0.02)


def test_curvilinear_rates_match_the_kinematics():
    s_dot, y_dot, th_dot = curvilinear_rates(0.0, 0.0, 0.1, math.atan(0.1 * 1.5), 2.0, 1.5)
    assert (s_dot, y_dot, th_dot) == pytest.approx((2.0, 0.0, 0.0))


def test_actuator_first_order_lag_step_response():
    act = SteeringActuator(ActuatorParams(time_constant=0.3, rate_limit=20.0), limit=0.6)
    t = np.arange(1, 101) * 0.01
    angles = [act.step(0.1, 0.01) for _ in t]
    assert np.allclose(angles, 0.1 * (1 - np.exp(-t / 0.3)), atol=1e-12)


def test_actuator_rate_limit_and_saturation():
    act = SteeringActuator(ActuatorParams(time_constant=0.0, rate_limit=0.5), limit=0.6)
    angles = np.array([act.step(1.0, 0.01) for _ in range(200)])
    assert np.allclose(np.diff(angles[:100]), 0.005)  # 0.5 rad/s
    assert angles.max() == pytest.approx(0.6)  # saturated at the limit, commanded 1.0
    act = SteeringActuator(ActuatorParams(time_constant=0.3, rate_limit=0.5), limit=0.6)
    angles = np.array([0.0] + [act.step(-0.6, 0.01) for _ in range(300)])
    assert np.all(np.abs(np.diff(angles)) <= 0.005 + 1e-12) and angles.min() >= -0.6


def test_actuator_validation():
    with pytest.raises(ValueError, match="time_constant"):
        ActuatorParams(time_constant=-1)
    with pytest.raises(ValueError, match="rate_limit"):
        ActuatorParams(rate_limit=0)
