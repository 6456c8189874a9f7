"""The towed implement's kinematics and the side-shift actuator (plant/towed.py, plant/sideshift.py)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.integrate import solve_ivp

from offset_tracking.plant.sideshift import SideShift, SideShiftParams
from offset_tracking.plant.towed import (TowedImplement, TowedParams, steady_offset, steady_turning, towed_points,
                                         working_point_from_antenna)
from offset_tracking.plant.vehicle import Pose, bicycle_step

L = 1.5


def _drive(params, steering, seconds, v=1.0, dt=0.01, pose=Pose(0.0, 0.0, 0.0), rear_slip=0.0):
    """Tractor (exact arcs) and implement (TowedImplement) under steering(t) held over each dt."""
    towed = TowedImplement(params, pose.heading)
    out = []
    for k in range(int(round(seconds / dt))):
        delta = steering(k * dt)
        omega = v * math.cos(rear_slip) * (math.tan(delta) - math.tan(rear_slip)) / L
        towed.step(pose, v, omega, dt, rear_slip)
        pose = bicycle_step(pose, v, delta, L, dt, rear_slip, 0.0)
        out.append((pose, towed.heading))
    return out


@pytest.mark.parametrize("hitch, lateral, drawbar, work", [(-0.5, 0.0, 3.0, (0.0, 0.0)),
                                                            (-1.0, 0.3, 2.0, (0.8, -0.4)),
                                                            (0.2, -0.2, 2.5, (-1.0, 0.5))])
@pytest.mark.parametrize("delta", [0.3, -0.45])
def test_steady_turning_matches_the_closed_form(hitch, lateral, drawbar, work, delta):
    params = TowedParams(hitch_longitudinal=hitch, hitch_lateral=lateral, drawbar=drawbar,
                         working_longitudinal=work[0], working_lateral=work[1])
    run = _drive(params, lambda t: delta, 400.0)
    pose, th2 = run[-1]
    r0 = L / math.tan(abs(delta))
    side = math.copysign(1.0, delta)
    cx, cy = pose.x - side * r0 * math.sin(pose.heading), pose.y + side * r0 * math.cos(pose.heading)
    expected = steady_turning(r0, params, "left" if delta > 0 else "right")
    pts = towed_points(pose, th2, params)
    assert math.hypot(pts["hitch"][0] - cx, pts["hitch"][1] - cy) == pytest.approx(expected["hitch_radius"], abs=1e-9)
    assert math.hypot(pts["axle"][0] - cx, pts["axle"][1] - cy) == pytest.approx(expected["axle_radius"], abs=1e-6)
    assert math.hypot(pts["working"][0] - cx, pts["working"][1] - cy) == pytest.approx(expected["working_radius"],
                                                                                       abs=1e-6)
    psi = (pose.heading - th2 + math.pi) % (2 * math.pi) - math.pi
    assert psi == pytest.approx(expected["hitch_angle"], abs=1e-6)
    assert psi * delta > 0  # the tractor points into the turn, ahead of the implement


def _independent(params, steering, seconds, v=1.0, dt=0.01, rear_slip=0.0):
    """Another formulation, integrated by scipy: the implement's axle W as a point dragged by the
    hitch (Ẇ = (Ḣ·e) e, e the unit vector W → H), no angles; the tractor in (x, y, θ)."""
    hx, hy, d = params.hitch_longitudinal, params.hitch_lateral, params.drawbar

    def rhs(t, z, delta):
        x, y, th, wx, wy = z
        omega = v * math.cos(rear_slip) * (math.tan(delta) - math.tan(rear_slip)) / L
        c, s = math.cos(th), math.sin(th)
        hxw, hyw = x + hx * c - hy * s, y + hx * s + hy * c
        vhx = v * math.cos(th + rear_slip) + omega * (-hx * s - hy * c)
        vhy = v * math.sin(th + rear_slip) + omega * (hx * c - hy * s)
        ex, ey = hxw - wx, hyw - wy
        n = math.hypot(ex, ey)
        ex, ey = ex / n, ey / n
        dot = vhx * ex + vhy * ey
        return [v * math.cos(th + rear_slip), v * math.sin(th + rear_slip), omega, dot * ex, dot * ey]

    z = [0.0, 0.0, 0.0, hx - d, hy]
    out = []
    for k in range(int(round(seconds / dt))):
        sol = solve_ivp(rhs, (0.0, dt), z, args=(steering(k * dt),), rtol=1e-12, atol=1e-13, method="DOP853")
        z = sol.y[:, -1]
        out.append(z.copy())
    return np.array(out)


@pytest.mark.parametrize("rear_slip", [0.0, 0.05])
def test_off_axle_hitch_matches_an_independent_integration(rear_slip):
    params = TowedParams(hitch_longitudinal=-0.5, hitch_lateral=0.2, drawbar=3.0, working_longitudinal=-0.4,
                         working_lateral=0.6)
    steering = lambda t: 0.5 * math.sin(0.4 * t) + (0.2 if t > 12 else 0.0)  # noqa: E731
    ours = _drive(params, steering, 25.0, rear_slip=rear_slip)
    ref = _independent(params, steering, 25.0, rear_slip=rear_slip)
    worst = 0.0
    for (pose, th2), z in zip(ours, ref):
        pts = towed_points(pose, th2, params)
        assert pose.x == pytest.approx(z[0], abs=1e-8) and pose.y == pytest.approx(z[1], abs=1e-8)
        worst = max(worst, math.hypot(pts["axle"][0] - z[3], pts["axle"][1] - z[4]))
        # the working point from the independent W and heading of W → H
        hxw, hyw = pts["hitch"]
        th2_ref = math.atan2(hyw - z[4], hxw - z[3])
        wp = (z[3] + params.working_longitudinal * math.cos(th2_ref) - params.working_lateral * math.sin(th2_ref),
              z[4] + params.working_longitudinal * math.sin(th2_ref) + params.working_lateral * math.cos(th2_ref))
        worst = max(worst, math.hypot(pts["working"][0] - wp[0], pts["working"][1] - wp[1]))
    assert worst < 1e-6
    # and the motion was not trivial: the implement turned well away from the tractor at times
    psi = [abs(pose.heading - th2) for pose, th2 in ours]
    assert max(psi) > 0.3


@settings(max_examples=60, deadline=None)
@given(c=st.floats(-0.3, 0.3), hx=st.floats(-1.5, 0.5), hy=st.floats(-0.5, 0.5), d=st.floats(0.5, 5.0),
       wx=st.floats(-1.0, 0.4), wy=st.floats(-0.8, 0.8))
def test_the_steady_offset_puts_the_working_point_on_the_circle(c, hx, hy, d, wx, wy):
    params = TowedParams(hitch_longitudinal=hx, hitch_lateral=hy, drawbar=d, working_longitudinal=wx,
                         working_lateral=wy)
    try:
        y_d = steady_offset(c, params)
    except ValueError:
        return  # too tight a circle for this implement: refused, not a number
    if abs(c) < 1e-9:  # the straight's offset, to first order in c over the train's length
        assert y_d == pytest.approx(-(hy + wy), abs=1e-12 + abs(c) * (abs(hx) + abs(hy) + d + abs(wx) + abs(wy)) ** 2)
        return
    radius = 1.0 / abs(c)
    r0 = radius - math.copysign(1.0, c) * y_d  # the rear axle's radius
    if r0 <= math.hypot(hx, 0) + d:  # the closed form needs R_H > d
        return
    got = steady_turning(r0, params, "left" if c > 0 else "right")["working_radius"]
    assert got == pytest.approx(radius, rel=1e-9, abs=1e-9)


def test_the_steady_offset_is_continuous_at_zero_curvature():
    params = TowedParams(hitch_longitudinal=-0.5, hitch_lateral=0.1, drawbar=3.0, working_lateral=-0.5)
    zero = steady_offset(0.0, params)
    for c in (1e-11, -1e-11, 1e-7, -1e-7):
        assert steady_offset(c, params) == pytest.approx(zero, abs=1e-5)
    # small curvature: −c (d² − h_x² + ...) / 2 at first order (the implement cuts inside)
    assert steady_offset(1e-3, params) > zero - 1e-3 * 10


@settings(max_examples=40, deadline=None)
@given(psi0=st.floats(-1.2, 1.2), hx=st.floats(-1.5, 0.0), d=st.floats(0.5, 5.0), v=st.floats(0.2, 3.0))
def test_on_a_straight_line_the_hitch_angle_decays(psi0, hx, d, v):
    params = TowedParams(hitch_longitudinal=hx, drawbar=d)
    towed = TowedImplement(params, -psi0)
    pose = Pose(0.0, 0.0, 0.0)
    last = abs(towed.hitch_angle(pose))
    for _ in range(200):
        towed.step(pose, v, 0.0, 0.02)
        pose = bicycle_step(pose, v, 0.0, L, 0.02)
        now = abs(towed.hitch_angle(pose))
        assert now <= last + 1e-12
        last = now
    # ψ̇ = −(v/d) sin ψ on a straight line: tan(ψ/2) decays exactly as e^(−v t / d)
    expected = 2.0 * math.atan(math.tan(abs(psi0) / 2.0) * math.exp(-v * 4.0 / d))
    assert last == pytest.approx(expected, abs=1e-8)


def test_the_hitch_angle_sensor_and_the_antenna():
    params = TowedParams(hitch_angle_noise=0.01, hitch_angle_bias=0.02, antenna=True, antenna_longitudinal=0.5,
                         antenna_lateral=0.3, working_lateral=-0.2)
    towed = TowedImplement(params, 0.1, np.random.default_rng(3))
    pose = Pose(1.0, 2.0, 0.4)
    readings = np.array([towed.measure_hitch_angle(pose) for _ in range(4000)])
    assert readings.mean() == pytest.approx(0.3 + 0.02, abs=1e-3)
    assert readings.std() == pytest.approx(0.01, rel=0.05)
    ax, ay, th2 = towed.antenna_pose(pose)
    assert working_point_from_antenna(ax, ay, th2, params) == pytest.approx(towed.points(pose)["working"], abs=1e-12)
    shifted = towed.points(pose, shift=0.1)["working"]
    assert working_point_from_antenna(ax, ay, th2, params, shift=0.1) == pytest.approx(shifted, abs=1e-12)


def test_towed_parameters_are_refused_with_clear_messages():
    with pytest.raises(ValueError, match="drawbar"):
        TowedParams(drawbar=0.0)
    with pytest.raises(ValueError, match="hitch itself"):
        TowedParams(drawbar=2.0, working_longitudinal=2.0)
    with pytest.raises(ValueError, match="no steady turn"):
        steady_turning(1.0, TowedParams(drawbar=3.0))
    with pytest.raises(ValueError, match="cannot be on the circle"):
        steady_offset(2.0, TowedParams(working_longitudinal=-1.0))
    assert TowedParams().straight_equivalent == (-3.5, 0.0)


def test_side_shift_lag_rate_limit_and_stroke():
    dt = 0.001
    shift = SideShift(SideShiftParams(stroke=0.15, time_constant=0.1, rate_limit=5.0), dt)
    for _ in range(100):  # one time constant
        shift.step(0.1)
    assert shift.position == pytest.approx(0.1 * (1 - math.exp(-1)), rel=1e-3)
    assert not shift.at_limit
    for _ in range(2000):
        shift.step(1.0)  # asks beyond the stroke
    assert shift.position == pytest.approx(0.15) and shift.at_limit
    assert not SideShift(SideShiftParams(stroke=0.15), dt).at_limit
    slow = SideShift(SideShiftParams(time_constant=0.0, rate_limit=0.05), dt)
    for _ in range(1000):
        slow.step(0.15)
    assert slow.position == pytest.approx(0.05, abs=1e-9)  # 0.05 m/s for 1 s


def test_side_shift_dead_band_and_sensor():
    shift = SideShift(SideShiftParams(dead_band=0.01, time_constant=0.0, rate_limit=5.0, sensor_noise=0.002), 0.01,
                      np.random.default_rng(1))
    shift.step(0.005)
    assert shift.position == 0.0  # within the dead band
    shift.step(0.05)
    assert shift.position == pytest.approx(0.05)
    readings = np.array([shift.measure() for _ in range(3000)])
    assert readings.std() == pytest.approx(0.002, rel=0.06) and readings.mean() == pytest.approx(0.05, abs=2e-4)
    with pytest.raises(ValueError, match="stroke"):
        SideShiftParams(stroke=0.0)
