"""A towed (hitched) implement: a trailer pulled on a drawbar from a hitch behind the rear axle.

Frames and symbols (SI units; the conventions of ``docs/conventions.md``):

* the tractor's frame has its origin O at the rear-axle centre, x forward, y left; the tractor's
  pose is (x, y, θ) in the world frame (local ENU metres, θ counter-clockwise from +x);
* the hitch H is at (h_x, h_y) in the tractor's frame (h_x < 0 behind the rear axle);
* the implement is a rigid body that turns about H; its own wheel axle's centre W lies
  ``drawbar`` = d metres behind H along the implement's heading θ_2: W = H − d (cos θ_2, sin θ_2);
* the implement's frame has its origin at W, x towards the hitch, y left; its working point P is
  at (w_x, w_y) there (and the side-shift, when there is one, adds to w_y);
* the hitch angle ψ = wrap(θ − θ_2) (rad): positive when the tractor points to the left of the
  implement (a steady left turn has ψ > 0).

Off-axle hitch kinematics (no slip at the implement's wheels: W moves along the implement's
heading). With the tractor's speed v at O (in the direction θ + β_R, β_R the tractor's rear
sideslip) and yaw rate ω, the hitch moves at v_H = v (cos(θ + β_R), sin(θ + β_R)) + ω R(θ) (−h_y, h_x),
and::

    θ̇_2 = v_H · (−sin θ_2, cos θ_2) / d
        = [v sin(ψ + β_R) − ω h_y sin ψ + ω h_x cos ψ] / d       (in the tractor's frame)

(with β_R = 0 and h_y = 0 the classic off-axle hitch θ̇_2 = (v/d) sin ψ + (h_x/d) ω cos ψ).

Steady turning (closed form): with the rear axle on a circle of radius R_0 about C (C at (0, R_0)
in the tractor's frame for a left turn), every point rotates about C, W's velocity is along the
implement, so CW ⟂ HW and::

    R_H = sqrt(h_x² + (R_0 − h_y)²),   R_W = sqrt(R_H² − d²),   R_P = sqrt(w_x² + (R_W − w_y)²)
    ψ = arcsin(d / R_H) − atan2(h_x, R_0 − h_y)

(a right turn mirrors the lateral offsets). :func:`steady_offset` inverts the chain: the rear
axle's lateral offset from a circle of curvature c that puts P on it.

The implement is integrated by :class:`TowedImplement`: classical RK4 on θ_2 along the tractor's
exact arc of each integration step (the tractor's yaw rate and sideslip held over the step, as
:func:`~offset_tracking.plant.vehicle.bicycle_step` holds them). A hitch-angle sensor (white noise
and a bias) and a GNSS antenna on the implement (the robot's receiver model, its own stream of
noise) are optional. The implement itself does not slip (a simplification on a slope).
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from pydantic import Field, model_validator

from ..parameters import Parameters

__all__ = ["TowedParams", "TowedImplement", "steady_turning", "steady_offset", "hitch_rate",
           "towed_points",
           "working_point_from_antenna"]


class _PoseLike(Protocol):
    x: float
    y: float
    heading: float


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class TowedParams(Parameters):
    """A towed implement: hitch, drawbar, working point, and its sensors (m, rad).

    Parameters
    ----------
    hitch_longitudinal : float, default -0.5
        h_x (m): the hitch point in the tractor's frame, + in front of the rear axle (a drawbar
        hitch is behind it, < 0); in [−5, 5].
    hitch_lateral : float, default 0.0
        h_y (m), + to the left; in [−3, 3].
    drawbar : float, default 3.0
        d (m): hitch to the centre of the implement's wheel axle; in (0, 20].
    working_longitudinal : float, default 0.0
        w_x (m): the working point in the implement's frame (origin at its wheel axle's centre,
        + towards the hitch); in [−10, 10].
    working_lateral : float, default 0.0
        w_y (m), + to the left; in [−5, 5].
    hitch_angle_noise : float, default 0.0
        rad, σ of the white noise of the hitch-angle sensor; in [0, 0.1].
    hitch_angle_bias : float, default 0.0
        rad, constant error of the hitch-angle sensor (it reads ψ + bias); in [−0.1, 0.1].
    antenna : bool, default False
        A GNSS antenna on the implement (the same receiver model as the robot's ``[gnss]``): the
        implement's working point is then measured from it rather than from the tractor's pose
        and the hitch angle.
    antenna_longitudinal, antenna_lateral : float, default 0.0
        Where the antenna is, in the implement's frame (m); in [−10, 10] and [−5, 5].
    """

    hitch_longitudinal: float = Field(-0.5, ge=-5, le=5, description="h_x (m), hitch in the tractor's frame, "
                                                                       "+ in front of the rear axle")
    hitch_lateral: float = Field(0.0, ge=-3, le=3, description="h_y (m), hitch in the tractor's frame, + left")
    drawbar: float = Field(3.0, gt=0, le=20, description="d (m), hitch to the implement's wheel-axle centre")
    working_longitudinal: float = Field(0.0, ge=-10, le=10, description="w_x (m), working point in the implement's "
                                                                          "frame, + towards the hitch")
    working_lateral: float = Field(0.0, ge=-5, le=5, description="w_y (m), working point in the implement's frame, "
                                                                   "+ left")
    hitch_angle_noise: float = Field(0.0, ge=0, le=0.1, description="rad, σ of the hitch-angle sensor's white noise")
    hitch_angle_bias: float = Field(0.0, ge=-0.1, le=0.1, description="rad, the hitch-angle sensor's constant error")
    antenna: bool = Field(False, description="a GNSS antenna on the implement (the robot's receiver model)")
    antenna_longitudinal: float = Field(0.0, ge=-10, le=10, description="m, antenna in the implement's frame")
    antenna_lateral: float = Field(0.0, ge=-5, le=5, description="m, antenna in the implement's frame, + left")

    @model_validator(mode="after")
    def _working_point_not_on_the_hitch(self) -> "TowedParams":
        if abs(self.working_longitudinal - self.drawbar) < 1e-6 and abs(self.working_lateral) < 1e-6:
            raise ValueError(f"working point ({self.working_longitudinal:g}, {self.working_lateral:g}) m is the hitch "
                             "itself: that is a rigidly mounted implement, give [implement] without [implement.towed]")
        return self

    @property
    def straight_equivalent(self) -> tuple[float, float]:
        """(I_s, I_y) (m, tractor frame): where the working point is when the implement is in
        line with the tractor (ψ = 0), (h_x − d + w_x, h_y + w_y)."""
        return (self.hitch_longitudinal - self.drawbar + self.working_longitudinal,
                self.hitch_lateral + self.working_lateral)


def hitch_rate(heading: float, implement_heading: float, speed: float, yaw_rate: float, params: TowedParams,
               rear_slip: float = 0.0) -> float:
    """θ̇_2 (rad/s), the implement's yaw rate (see the module docstring).

    Parameters
    ----------
    heading, implement_heading : float
        θ and θ_2 (rad, world).
    speed : float
        v (m/s) at the tractor's rear axle O.
    yaw_rate : float
        ω (rad/s), the tractor's.
    params : TowedParams
        The hitch and the drawbar.
    rear_slip : float, default 0.0
        β_R (rad): O moves in the direction θ + β_R.

    Returns
    -------
    float
        θ̇_2 (rad/s).
    """
    psi = heading - implement_heading
    hx, hy, d = params.hitch_longitudinal, params.hitch_lateral, params.drawbar
    return (speed * math.sin(psi + rear_slip) - yaw_rate * hy * math.sin(psi) + yaw_rate * hx * math.cos(psi)) / d


def towed_points(pose: _PoseLike, implement_heading: float, params: TowedParams,
                 shift: float = 0.0) -> dict[str, tuple[float, float]]:
    """World positions of the hitch H, the implement's axle centre W and its working point P.

    Parameters
    ----------
    pose : Pose
        The tractor's rear-axle pose (m, m, rad).
    implement_heading : float
        θ_2 (rad, world).
    params : TowedParams
        The implement.
    shift : float, default 0.0
        A side-shift (m, + left) added to the working point's w_y.

    Returns
    -------
    dict
        ``"hitch"``, ``"axle"``, ``"working"`` and ``"antenna"`` → (x, y) (m, world).
    """
    c, s = math.cos(pose.heading), math.sin(pose.heading)
    hx, hy = params.hitch_longitudinal, params.hitch_lateral
    h = (pose.x + hx * c - hy * s, pose.y + hx * s + hy * c)
    c2, s2 = math.cos(implement_heading), math.sin(implement_heading)
    w = (h[0] - params.drawbar * c2, h[1] - params.drawbar * s2)
    wx, wy = params.working_longitudinal, params.working_lateral + shift
    ax, ay = params.antenna_longitudinal, params.antenna_lateral
    return {"hitch": h, "axle": w, "working": (w[0] + wx * c2 - wy * s2, w[1] + wx * s2 + wy * c2),
            "antenna": (w[0] + ax * c2 - ay * s2, w[1] + ax * s2 + ay * c2)}


def steady_turning(rear_radius: float, params: TowedParams, direction: str = "left") -> dict[str, float]:
    """The implement's steady state with the tractor's rear axle on a circle (closed form).

    Parameters
    ----------
    rear_radius : float
        R_0 (m, > 0), the radius of the rear axle's circle.
    params : TowedParams
        The implement.
    direction : {"left", "right"}, default "left"
        The turn's direction.

    Returns
    -------
    dict
        ``hitch_radius`` R_H, ``axle_radius`` R_W, ``working_radius`` R_P (m) and ``hitch_angle`` ψ
        (rad, the module's sign convention).

    Raises
    ------
    ValueError
        When R_0 ≤ 0 or the drawbar is longer than the hitch's radius (R_H ≤ d: no steady state).
    """
    if not rear_radius > 0 or not math.isfinite(rear_radius):
        raise ValueError(f"rear_radius must be > 0 and finite, got {rear_radius}")
    if direction not in ("left", "right"):
        raise ValueError(f"direction must be 'left' or 'right', got {direction!r}")
    side = 1.0 if direction == "left" else -1.0
    hx, hy, d = params.hitch_longitudinal, side * params.hitch_lateral, params.drawbar
    wx, wy = params.working_longitudinal, side * params.working_lateral
    r_h = math.hypot(hx, rear_radius - hy)
    if r_h <= d:
        raise ValueError(f"hitch radius {r_h:.4g} m ≤ drawbar {d:g} m: no steady turn on a rear-axle radius of "
                         f"{rear_radius:g} m")
    r_w = math.sqrt(r_h * r_h - d * d)
    psi = math.asin(d / r_h) - math.atan2(hx, rear_radius - hy)
    return {"hitch_radius": r_h, "axle_radius": r_w, "working_radius": math.hypot(wx, r_w - wy),
            "hitch_angle": side * psi}


def _r_minus_sqrt(r: float, a: float) -> float:
    """r − sqrt(r² − a²) without cancellation (r ≥ |a|)."""
    return a * a / (r + math.sqrt(max(r * r - a * a, 0.0)))


def steady_offset(curvature: float, params: TowedParams) -> float:
    """y_d (m, left-positive): the tractor's rear-axle lateral offset from a circle of curvature
    ``curvature`` (1/m, left-positive) that puts the working point on the circle in steady
    turning, with the tractor tangent to it; −(h_y + w_y) on a straight line.

    Parameters
    ----------
    curvature : float
        c (1/m, left-positive).
    params : TowedParams
        The implement.

    Returns
    -------
    float
        y_d (m).

    Raises
    ------
    ValueError
        When no steady state puts the working point on so tight a circle.
    """
    hx, d, wx = params.hitch_longitudinal, params.drawbar, params.working_longitudinal
    if abs(curvature) < 1e-12:
        return -(params.hitch_lateral + params.working_lateral)
    side = math.copysign(1.0, curvature)
    hy, wy = side * params.hitch_lateral, side * params.working_lateral
    r = 1.0 / abs(curvature)
    if r <= abs(wx):
        raise ValueError(f"radius {r:.4g} m ≤ |w_x| = {abs(wx):g} m: the working point cannot be on the circle")
    r_w = wy + r - _r_minus_sqrt(r, wx)
    if r_w <= 0:
        raise ValueError(f"radius {r:.4g} m: the implement's axle would be at or past the centre")
    r_h = math.hypot(r_w, d)
    if r_h <= abs(hx):
        raise ValueError(f"radius {r:.4g} m: the hitch cannot be on a circle of radius {r_h:.4g} m")
    # R − R_0 with R_0 = h_y + R_H − (R_H − sqrt(R_H² − h_x²)), R_H − R_W = d² / (R_W + R_H)
    left = -hy - wy + _r_minus_sqrt(r, wx) - d * d / (r_w + r_h) + _r_minus_sqrt(r_h, hx)
    return side * left


class TowedImplement:
    """The towed implement's state (its heading θ_2) and its sensors.

    Parameters
    ----------
    params : TowedParams
        The implement.
    implement_heading : float
        θ_2 (rad, world) at the start.
    rng : numpy.random.Generator, optional
        Source of the hitch-angle sensor's noise.
    """

    def __init__(self, params: TowedParams, implement_heading: float, rng: np.random.Generator | None = None) -> None:
        self.params = params
        self.heading = float(implement_heading)
        self.rng = rng if rng is not None else np.random.default_rng(0)

    def hitch_angle(self, pose: _PoseLike) -> float:
        """ψ = wrap(θ − θ_2) (rad), the true hitch angle.

        Parameters
        ----------
        pose : Pose
            The tractor's pose.

        Returns
        -------
        float
            ψ (rad, + the tractor to the left of the implement).
        """
        return _wrap(pose.heading - self.heading)

    def measure_hitch_angle(self, pose: _PoseLike) -> float:
        """The hitch-angle sensor's reading (rad): ψ + bias + white noise.

        Parameters
        ----------
        pose : Pose
            The tractor's true pose.

        Returns
        -------
        float
            The measured ψ (rad).
        """
        p = self.params
        noise = float(self.rng.normal(0.0, p.hitch_angle_noise)) if p.hitch_angle_noise > 0 else 0.0
        return self.hitch_angle(pose) + p.hitch_angle_bias + noise

    def points(self, pose: _PoseLike, shift: float = 0.0) -> dict[str, tuple[float, float]]:
        """:func:`towed_points` of the current state.

        Parameters
        ----------
        pose : Pose
            The tractor's pose.
        shift : float, default 0.0
            Side-shift (m, + left) of the working point.

        Returns
        -------
        dict
            ``"hitch"``, ``"axle"``, ``"working"``, ``"antenna"`` → (x, y) (m, world).
        """
        return towed_points(pose, self.heading, self.params, shift)

    def step(self, pose: _PoseLike, speed: float, yaw_rate: float, dt: float, rear_slip: float = 0.0) -> float:
        """Advance θ_2 by ``dt`` while the tractor, starting at ``pose``, turns at ``yaw_rate``
        (its heading θ + ω t over the step, its speed direction θ + ω t + β_R): classical RK4.

        Parameters
        ----------
        pose : Pose
            The tractor's pose at the start of the step.
        speed : float
            v (m/s) at O.
        yaw_rate : float
            ω (rad/s), held over the step.
        dt : float
            The step (s).
        rear_slip : float, default 0.0
            β_R (rad), held over the step.

        Returns
        -------
        float
            The new θ_2 (rad).
        """
        p, th0 = self.params, pose.heading

        def f(t: float, th2: float) -> float:
            return hitch_rate(th0 + yaw_rate * t, th2, speed, yaw_rate, p, rear_slip)

        th2 = self.heading
        k1 = f(0.0, th2)
        k2 = f(0.5 * dt, th2 + 0.5 * dt * k1)
        k3 = f(0.5 * dt, th2 + 0.5 * dt * k2)
        k4 = f(dt, th2 + dt * k3)
        self.heading = th2 + dt * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
        return self.heading

    def antenna_pose(self, pose: _PoseLike) -> tuple[float, float, float]:
        """(x, y, θ_2) of the implement's GNSS antenna (m, m, rad, world).

        Parameters
        ----------
        pose : Pose
            The tractor's pose.

        Returns
        -------
        tuple of float
            The antenna's position and the implement's heading.
        """
        x, y = self.points(pose)["antenna"]
        return x, y, self.heading


def working_point_from_antenna(x: float, y: float, implement_heading: float, params: TowedParams,
                               shift: float = 0.0) -> tuple[float, float]:
    """The working point (m, world) from the antenna's position and the implement's heading.

    Parameters
    ----------
    x, y : float
        The antenna (m, world).
    implement_heading : float
        θ_2 (rad).
    params : TowedParams
        The implement.
    shift : float, default 0.0
        Side-shift (m).

    Returns
    -------
    tuple of float
        (x, y) of P (m, world).
    """
    c2, s2 = math.cos(implement_heading), math.sin(implement_heading)
    dx = params.working_longitudinal - params.antenna_longitudinal
    dy = params.working_lateral + shift - params.antenna_lateral
    return x + dx * c2 - dy * s2, y + dx * s2 + dy * c2
