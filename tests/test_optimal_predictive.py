"""The paper's law against its own definition: the closed form is the minimiser of J, the σ sums,
the guards, and finite bounded output on any input."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, strategies as st
from pydantic import ValidationError
from scipy.optimize import minimize_scalar

from offset_tracking.controllers import (Observation, OptimalPredictive, OptimalPredictiveParams, Status,
                                         horizon_sums)
from offset_tracking.plant.vehicle import Implement, VehicleGeometry

GEOM = VehicleGeometry(1.5, 0.6)


def law(i_s=-2.0, i_y=-0.5, **params):
    return OptimalPredictive(OptimalPredictiveParams(**params), GEOM, Implement(i_s, i_y))


def test_horizon_sums_closed_forms():
    n, s1, s2, s3, se = horizon_sums(0.1, 2.0, 0.15)
    assert n == 13  # round(2.0 / 0.15)
    h = 0.15
    assert s1 == pytest.approx(h * n * (n + 1) / 2)
    assert s2 == pytest.approx(h**2 * n * (n + 1) * (2 * n + 1) / 6)
    assert s3 == pytest.approx(h**3 * (n * (n + 1) / 2) ** 2)
    assert se == pytest.approx(sum(k * h * math.exp(-0.1 * k * h) for k in range(n + 1)))


def _cost(theta, e, y, th, c, ch, dm, lam, s_h, s_t, i_s, i_y, L):
    """J(θ̃) of the paper written out from its definition, independently of the library: the
    prediction e_I + e'_I(θ̃) d + e''_I d² against the reference e_I e^(−λ d), with γ and e''_I taken
    from the measurements (current θ̃, measured δ_m, curvature ahead)."""
    alpha = 1 - c * y
    gamma = math.tan(dm) / L - c * math.cos(th) / alpha
    e2 = alpha**2 / math.cos(th) * (math.tan(dm) / L - ch * math.cos(th) / alpha)
    e1 = alpha * (math.tan(theta) + gamma * (i_s - i_y * math.tan(theta)))
    n = round(s_h / s_t)
    d = np.arange(1, n + 1) * s_t
    return float(np.sum((e + e1 * d + e2 * d**2 - e * np.exp(-lam * d)) ** 2))


@given(
    e=st.floats(-1, 1), y=st.floats(-1, 1), th=st.floats(-0.7, 0.7), c=st.floats(-0.2, 0.2),
    ch=st.floats(-0.2, 0.2), dm=st.floats(-0.6, 0.6), lam=st.floats(0.0, 1.0), s_h=st.floats(0.3, 4.0),
    s_t=st.floats(0.05, 0.3), i_s=st.floats(-3, 3), i_y=st.floats(-1, 1),
)
def test_closed_form_is_the_numerical_minimiser_of_J(e, y, th, c, ch, dm, lam, s_h, s_t, i_s, i_y):
    assume(round(s_h / s_t) >= 1)
    ctrl = law(i_s, i_y, convergence_rate=lam, horizon=s_h, horizon_step=s_t)
    alpha = 1 - c * y
    gamma = math.tan(dm) / 1.5 - c * math.cos(th) / alpha
    assume(1 - gamma * i_y > 0.2)  # the regular region (the guards do not act)
    theta_d, xi_d, reason = ctrl.desired_heading_error(e, y, th, c, ch, dm)
    assert reason == ""
    args = (e, y, th, c, ch, dm, lam, s_h, s_t, i_s, i_y, 1.5)
    num = minimize_scalar(lambda t: _cost(t, *args), bounds=(-1.5707, 1.5707), method="bounded",
                          options={"xatol": 1e-12})
    j_closed = _cost(theta_d, *args)
    assert j_closed <= num.fun + 1e-9 * (1 + num.fun)
    if abs(theta_d) < 1.5:  # away from the bound of the numerical search
        assert theta_d == pytest.approx(num.x, abs=1e-5)
    # and ξ_d is the change of variable of θ̃_d
    assert xi_d == pytest.approx(alpha * (1 - gamma * i_y) * math.tan(theta_d), rel=1e-9, abs=1e-12)


def test_on_the_path_in_steady_turning_the_law_holds_the_turn():
    c = 0.05
    ctrl = law()
    obs = Observation(0.0, 0.0, c, 0.0, math.atan(1.5 * c), curvature_ahead=lambda d: c)
    cmd = ctrl.compute(obs)
    assert cmd.status is Status.OK
    assert cmd.steering_angle == pytest.approx(math.atan(1.5 * c), abs=1e-12)


def test_implement_left_of_the_path_steers_it_back_right():
    # Front implement 0.2 m left of a straight path, robot aligned: steer right (negative).
    ctrl = law(2.0, 0.0, convergence_rate=0.25, heading_gain=0.3, horizon=1.5)
    assert ctrl.compute(Observation(0.2, 0.0, 0.0, 0.2, 0.0)).steering_angle < 0


def test_curvature_ahead_is_anticipated():
    ctrl = law()
    straight_ahead = ctrl.compute(Observation(0.0, 0.0, 0.0, 0.0, 0.0, curvature_ahead=lambda d: 0.0))
    ctrl.reset()
    left_ahead = ctrl.compute(Observation(0.0, 0.0, 0.0, 0.0, 0.0, curvature_ahead=lambda d: 0.05))
    assert straight_ahead.steering_angle == 0.0
    assert left_ahead.steering_angle != 0.0


finite = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e6, max_value=1e6)
anything = st.one_of(finite, st.just(math.nan), st.just(math.inf), st.just(-math.inf),
                     st.floats(-2, 2), st.floats(-1e-9, 1e-9))


@given(e=anything, y=anything, th=anything, c=anything, ch=anything, dm=anything, i_s=st.floats(-5, 5),
       i_y=st.floats(-3, 3), lost=st.booleans(), past_end=st.booleans())
def test_output_is_finite_and_within_limits_for_any_input(e, y, th, c, ch, dm, i_s, i_y, lost, past_end):
    ctrl = law(i_s, i_y)
    for _ in range(2):  # a second call exercises the held command
        cmd = ctrl.compute(Observation(y, th, c, e, dm, curvature_ahead=lambda d: ch, lost=lost, past_end=past_end))
        assert math.isfinite(cmd.steering_angle)
        assert abs(cmd.steering_angle) <= GEOM.steering_limit
        assert isinstance(cmd.status, Status)


def test_non_finite_input_holds_the_last_command_and_says_so():
    ctrl = law()
    first = ctrl.compute(Observation(0.3, 0.0, 0.0, 0.1, 0.0))
    cmd = ctrl.compute(Observation(math.nan, 0.0, 0.0, 0.1, 0.0))
    assert cmd.status is Status.INVALID_INPUT and cmd.steering_angle == first.steering_angle
    assert "non-finite" in cmd.detail


@pytest.mark.parametrize("obs, reason", [
    (Observation(lateral_error=19.0, heading_error=0.0, curvature=0.05, implement_error=0.0,
                 steering_measured=0.0), "α"),
    (Observation(lateral_error=0.0, heading_error=0.0, curvature=0.0, implement_error=0.0,
                 steering_measured=0.6), "1 − γ I_y"),
    (Observation(lateral_error=0.0, heading_error=1.56, curvature=0.0, implement_error=0.0,
                 steering_measured=0.0), "θ̃"),
])
def test_singularities_are_clipped_and_reported(obs, reason):
    ctrl = law(-2.0, 5.0)  # a wide implement makes 1 − γ I_y reachable (γ = tan 0.6 / 1.5 ≈ 0.46)
    cmd = ctrl.compute(obs)
    assert cmd.status is Status.SINGULAR and reason in cmd.detail
    assert math.isfinite(cmd.steering_angle) and abs(cmd.steering_angle) <= 0.6


def test_facing_backwards_steers_towards_the_path_direction():
    ctrl = law()
    cmd = ctrl.compute(Observation(0.0, 3.0, 0.0, 0.0, 0.0))  # θ̃ = 3 rad: turn right (clockwise)
    assert cmd.steering_angle < -0.3 and cmd.status is Status.SINGULAR
    cmd = ctrl.compute(Observation(0.0, -3.0, 0.0, 0.0, 0.0))
    assert cmd.steering_angle > 0.3


def test_lost_and_end_of_path_statuses():
    ctrl = law()
    assert ctrl.compute(Observation(2.5, 0.0, 0.0, 2.5, 0.0, lost=True)).status is Status.LOST_PATH
    cmd = ctrl.compute(Observation(0.0, 0.0, 0.0, 0.0, 0.0, past_end=True))
    assert cmd.status is Status.END_OF_PATH and cmd.steering_angle == 0.0


def test_saturation_is_reported():
    cmd = law(heading_gain=5.0).compute(Observation(1.0, 0.0, 0.0, 1.0, 0.0))
    assert cmd.status is Status.SATURATED and abs(cmd.steering_angle) == pytest.approx(0.6)


@pytest.mark.parametrize("field, value", [("convergence_rate", -0.1), ("heading_gain", 0.0), ("horizon", -1.0),
                                          ("horizon_step", 0.0), ("max_heading_error", 2.0)])
def test_parameters_are_range_checked(field, value):
    with pytest.raises(ValidationError, match=field):
        OptimalPredictiveParams(**{field: value})


def test_horizon_step_larger_than_horizon_is_refused():
    with pytest.raises(ValidationError, match="horizon_step"):
        OptimalPredictiveParams(horizon=0.5, horizon_step=1.2)
