"""The alternatives against analytic cases and their textbook formulas."""

import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from offset_tracking.controllers import (LAWS, BacksteppingParams, Observation, OffsetPurePursuit,
                                         OffsetPurePursuitParams, PurePursuit, PurePursuitParams, Stanley,
                                         StanleyParams, default_params, make_controller)
from offset_tracking.controllers.lateral_servoing import steady_turning_offset
from offset_tracking.geometry import Path, straight
from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate
from offset_tracking.plant.vehicle import Implement, VehicleGeometry

BASE = load_scenario("path1_rear")
GEOM = VehicleGeometry(1.5, 0.6)
IDEAL = {"actuator": {"time_constant": 0.0, "rate_limit": 20.0},
         "simulation": {"control_period": 0.01, "integration_step": 0.01}}


def _straight(length=60.0, **changes):
    return BASE.with_changes(path={"segments": [{"type": "straight", "length": length}]}, **IDEAL, **changes)


def _decay_rate(s, e, lo, hi):
    m = (s > lo) & (s < hi)
    return -np.polyfit(s[m], np.log(np.abs(e[m])), 1)[0]


def test_backstepping_converges_at_the_rate_of_its_linearised_closed_loop():
    # On a straight, small angles, ideal actuator: e' = θ̃ + γ I_s, θ̃' = γ, and the law gives
    # γ = −a (θ̃ + k_y e) with a = k_θ / (1 + k_θ I_s): λ² + a (1 + I_s k_y) λ + a k_y = 0.
    i_s, k_y, k_t = 0.3, 0.2, 2.0
    sc = _straight(implement={"longitudinal": i_s, "lateral": 0.0}, initial={"lateral_offset": 0.05})
    run = simulate(sc, sc.build_controller(BacksteppingParams(lateral_gain=k_y, heading_gain=k_t)))
    a = k_t / (1 + k_t * i_s)
    slow = min(-np.roots([1, a * (1 + i_s * k_y), a * k_y]).real)
    measured = _decay_rate(run.log["s"], run.log["implement_error"], 15, 45)
    assert measured == pytest.approx(slow, rel=0.03)
    assert slow == pytest.approx(0.2283, abs=1e-3)  # and that is not k_y: stage 2 neglects θ̃_d's variation


def test_rear_backstepping_with_the_papers_gains_is_unstable_in_this_reconstruction():
    # With a rear implement the loop through γ (from δ_m) has gain k_θ |I_s|: 0.6 × 2 > 1.
    sc = _straight(length=40.0, initial={"lateral_offset": 0.05})
    sc = sc.with_changes(actuator={"time_constant": 0.3, "rate_limit": 0.5},
                         simulation={"control_period": 0.05, "integration_step": 0.01})
    unstable = simulate(sc, sc.build_controller(BacksteppingParams(lateral_gain=0.2, heading_gain=0.6)))
    stable = simulate(sc, sc.build_controller(BacksteppingParams(lateral_gain=0.2, heading_gain=0.3)))
    assert np.max(np.abs(unstable.log["implement_error"][-100:])) > 0.3
    assert np.max(np.abs(stable.log["implement_error"][-100:])) < 0.01


@pytest.mark.parametrize("law, i_y", [("rear_axle", 0.0), ("lateral_servoing", -0.5)])
def test_chained_form_is_critically_damped_in_distance(law, i_y):
    # y − y_d obeys (y − y_d)'' + K_d (y − y_d)' + K_d²/4 (y − y_d) = 0 exactly on a straight.
    k_d = 0.7
    sc = _straight(implement={"longitudinal": -2.0, "lateral": i_y}, initial={"lateral_offset": 0.3})
    params = LAWS[law][0](lateral_gain=k_d)
    run = simulate(sc, sc.build_controller(params))
    s = run.log["s"] - run.log["s"][0]
    y_d = -i_y if law == "lateral_servoing" else 0.0
    y0 = run.log["lateral_error"][0] - y_d
    analytic = y0 * (1 + 0.5 * k_d * s) * np.exp(-0.5 * k_d * s)
    assert np.max(np.abs(run.log["lateral_error"] - y_d - analytic)) < 2e-3
    assert abs(y0) > 0.25


def test_lateral_servoing_puts_the_implement_on_a_long_circle():
    sc = BASE.with_changes(path={"segments": [{"type": "straight", "length": 5.0},
                                              {"type": "arc", "radius": 20.0, "length": 100.0, "direction": "left"}]})
    run = simulate(sc, sc.build_controller(LAWS["lateral_servoing"][0]()))
    s, e = run.log["implement_s"], run.log["implement_error"]
    steady = (s > 60) & (s < 95)
    assert np.max(np.abs(e[steady])) < 0.01
    y_d, _ = steady_turning_offset(0.05, sc.implement)
    assert np.allclose(run.log["lateral_error"][steady], y_d, atol=0.01)


def test_steady_turning_offset_puts_the_implement_on_the_circle():
    for c, imp in [(0.05, Implement(-2.0, -0.5)), (-1 / 15, Implement(2.0, 0.3)), (0.0, Implement(1.0, 0.4))]:
        y_d, clipped = steady_turning_offset(c, imp)
        assert not clipped
        if c == 0:
            assert y_d == pytest.approx(-0.4)
            continue
        r = 1 / c
        # O at lateral y_d, θ̃ = 0: I = (I_s, y_d + I_y) relative to the foot, centre at (0, r)
        assert math.hypot(imp.longitudinal, r - y_d - imp.lateral) == pytest.approx(abs(r), rel=1e-12)
    assert steady_turning_offset(0.6, Implement(-2.0, 0.0))[1]  # |c I_s| ≥ 1: clipped and said


LINE = Path.from_primitives([straight(60)], start=(-10.0, 1.0, 0.0))  # the line y = 1, s = x + 10


def _obs(x, y, heading, path=LINE, speed=1.0):
    s = x + 10.0  # foot of O on LINE
    return Observation(lateral_error=y - 1.0, heading_error=heading, curvature=0.0, implement_error=0.0,
                       steering_measured=0.0, speed=speed, s=s, position_x=x, position_y=y, heading=heading,
                       implement_s=s, path=path)


def test_pure_pursuit_matches_the_textbook_formula():
    pp = PurePursuit(PurePursuitParams(lookahead=2.0, lookahead_gain=0.5), GEOM, Implement(-2.0, 0.0))
    l = 2.0 + 0.5 * 1.0
    cmd = pp.compute(_obs(0.0, 0.0, 0.0))  # goal (√(l² − 1), 1) in the robot frame: κ = 2·1/l²
    assert cmd.steering_angle == pytest.approx(math.atan(1.5 * 2 / l**2), abs=1e-9)
    pp.reset()
    th = 0.3
    gx, gy = math.sqrt(l**2 - 1.0), 1.0  # same goal in the world, robot turned by 0.3 rad
    xr, yr = math.cos(th) * gx + math.sin(th) * gy, -math.sin(th) * gx + math.cos(th) * gy
    assert pp.compute(_obs(0.0, 0.0, th)).steering_angle == pytest.approx(math.atan(1.5 * 2 * yr / l**2), abs=1e-9)
    assert xr**2 + yr**2 == pytest.approx(l**2)


def test_offset_pure_pursuit_matches_its_formula():
    imp = Implement(-2.0, -0.5)
    pp = OffsetPurePursuit(OffsetPurePursuitParams(lookahead=5.0, lookahead_gain=0.5), GEOM, imp)
    # P = (I_s, 0) at world (−2, 0.3); the goal is on the line shifted by −I_y = +0.5 (y = 1.5)
    cmd = pp.compute(_obs(0.0, 0.3, 0.0))
    l = 5.5
    dx = math.sqrt(l**2 - 1.2**2)
    gx, gy = -2.0 + dx, 1.5 - 0.3
    assert cmd.steering_angle == pytest.approx(math.atan(1.5 * 2 * gy / (gx**2 + gy**2 - 4.0)), abs=1e-9)


def test_stanley_matches_the_textbook_formula():
    st_law = Stanley(StanleyParams(gain=1.5, softening_speed=0.8), GEOM, Implement(2.0, 0.0))
    th, y = 0.1, 1.2
    cmd = st_law.compute(_obs(0.0, y, th))
    y_front = y - 1.0 + 1.5 * math.sin(th)
    assert cmd.steering_angle == pytest.approx(-th - math.atan(1.5 * y_front / (0.8 + 1.0)), abs=1e-9)


@pytest.mark.parametrize("law", ["pure_pursuit", "stanley", "rear_axle"])
def test_robot_centre_laws_bring_the_rear_axle_onto_a_straight(law):
    sc = BASE.with_changes(path={"segments": [{"type": "straight", "length": 60.0}]},
                           implement={"longitudinal": -2.0, "lateral": 0.0}, initial={"lateral_offset": 0.3})
    run = simulate(sc, sc.build_controller(default_params(law, sc.implement)))
    s, y = run.log["s"], run.log["lateral_error"]
    assert run.termination == "end" and abs(y[0]) > 0.25
    assert np.max(np.abs(y[s > 40])) < 0.01


laws_without_nmpc = sorted(set(LAWS) - {"nmpc"})
finite = st.floats(-50, 50)


@given(law=st.sampled_from(laws_without_nmpc), x=finite, y=finite, th=st.floats(-4, 4), dm=st.floats(-0.6, 0.6),
       e=finite, i_s=st.floats(-4, 4), i_y=st.floats(-2, 2))
def test_every_law_is_finite_and_within_limits(law, x, y, th, dm, e, i_s, i_y):
    imp = Implement(i_s, i_y)
    ctrl = make_controller(default_params(law, imp), GEOM, imp)
    obs = _obs(x, y, th)
    obs.steering_measured = dm
    obs.implement_error = e
    for _ in range(2):
        cmd = ctrl.compute(obs)
        assert math.isfinite(cmd.steering_angle) and abs(cmd.steering_angle) <= GEOM.steering_limit


@pytest.mark.parametrize("law", laws_without_nmpc)
def test_laws_needing_the_pose_say_so_without_it(law):
    ctrl = make_controller(default_params(law, Implement(-2.0, 0.0)), GEOM, Implement(-2.0, 0.0))
    cmd = ctrl.compute(Observation(0.1, 0.0, 0.0, 0.1, 0.0))
    assert math.isfinite(cmd.steering_angle)
    if law in ("pure_pursuit", "pure_pursuit_offset", "stanley"):
        assert cmd.status.value == "invalid_input" and "pose" in cmd.detail


def test_default_params_are_the_papers():
    assert default_params("backstepping", Implement(-2.0, -0.5)).model_dump()["lateral_gain"] == 0.2
    assert default_params("backstepping", Implement(2.0, -0.5)).heading_gain == 0.5
    assert default_params("optimal_predictive", Implement(2.0, -0.5)).horizon == 1.5
    with pytest.raises(ValueError, match="unknown law"):
        default_params("magic", Implement(1.0))
    sc = BASE.with_changes(alternatives=[{"law": "backstepping", "lateral_gain": 0.33}])
    assert sc.params_for("backstepping").lateral_gain == 0.33
    assert sc.params_for("optimal_predictive") is sc.controller
