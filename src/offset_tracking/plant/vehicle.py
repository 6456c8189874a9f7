"""Vehicle geometry, the implement point, kinematics, and the implement error.

Frames: the robot frame has its origin O at the rear-axle centre, x forward, y left; the world
frame is local ENU metres, heading θ counter-clockwise from +x. Steering angle δ is that of the
virtual centre front wheel of the bicycle model, positive to the left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from typing import Any

from pydantic import Field, model_validator

from ..geometry.tracker import PathTracker, Projection
from ..parameters import Parameters
from .sideshift import SideShiftParams
from .towed import TowedParams, towed_points

__all__ = [
    "Pose",
    "VehicleGeometry",
    "Implement",
    "bicycle_step",
    "implement_error",
    "working_point",
    "terrain_attitude",
    "antenna_offset",
    "implement_error_straight",
    "steady_turning_offset",
    "implement_error_osculating",
    "implement_error_rate",
    "curvilinear_rates",
]


@dataclass(frozen=True, slots=True)
class Pose:
    """Pose of the rear-axle centre O: position (m, world) and heading θ (rad).

    Parameters
    ----------
    x, y : float
        Position of O (m, world frame: x east, y north).
    heading : float
        θ (rad, counter-clockwise from +x), the robot's forward direction.
    """

    x: float
    y: float
    heading: float


class VehicleGeometry(Parameters):
    """Bicycle-model geometry (``VehicleGeometry(wheelbase, steering_limit)``: the two fields may
    be given by position).

    Parameters
    ----------
    wheelbase : float, default 1.5
        L (m), rear axle to front axle; in (0, 20].
    steering_limit : float, default 0.6
        δ_max (rad), the largest steering angle either way; in (0, 1.5).
    """

    positional = ("wheelbase", "steering_limit")
    wheelbase: float = Field(1.5, gt=0, le=20, description="L (m), rear axle to front axle")
    steering_limit: float = Field(0.6, gt=0, lt=1.5, description="δ_max (rad), the largest steering angle either way")

    @property
    def min_turning_radius(self) -> float:
        """Radius (m) of the rear-axle centre's circle at full lock."""
        return self.wheelbase / math.tan(self.steering_limit)

    def front_axle(self, pose: Pose) -> tuple[float, float]:
        """World position of the front-axle centre.

        Parameters
        ----------
        pose : Pose
            The pose of the rear-axle centre O.

        Returns
        -------
        x : float
            x (m, world frame, east) of the front-axle centre, ``wheelbase`` ahead of O along the heading.
        y : float
            y (m, world frame, north) of the front-axle centre.
        """
        return (pose.x + self.wheelbase * math.cos(pose.heading),
                pose.y + self.wheelbase * math.sin(pose.heading))


class Implement(Parameters):
    """A point rigidly attached to the robot: I = (I_s, I_y) in the robot frame (m),
    ``Implement(longitudinal, lateral)``.

    ``longitudinal`` (I_s) is positive in front of the rear axle, negative behind it; ``lateral``
    (I_y) is positive to the left. The two fields may be given by position.

    Parameters
    ----------
    longitudinal : float
        I_s (m), + in front of the rear axle; in [−10, 10]. Required.
    lateral : float, default 0.0
        I_y (m), + to the left; in [−5, 5].
    towed : TowedParams, optional
        The implement is towed on a drawbar (:mod:`offset_tracking.plant.towed`): (I_s, I_y) is
        then where its working point is with the implement in line with the tractor,
        (h_x − d + w_x, h_y + w_y), and may be left out (it is filled in; a different value is
        refused).
    side_shift : SideShiftParams, optional
        A side-shift frame moves the working point sideways (:mod:`offset_tracking.plant.sideshift`):
        (I_s, I_y) is the working point with the shift at the centre of its stroke.
    """

    positional = ("longitudinal", "lateral")
    longitudinal: float = Field(ge=-10, le=10, description="I_s (m), + in front of the rear axle")
    lateral: float = Field(0.0, ge=-5, le=5, description="I_y (m), + to the left")
    towed: TowedParams | None = Field(None, description="a towed implement (hitch, drawbar, working point, sensors)")
    side_shift: SideShiftParams | None = Field(None, description="a side-shift frame moving the working point "
                                                                 "sideways")

    @model_validator(mode="before")
    @classmethod
    def _in_line_with_the_tractor(cls, data: Any) -> Any:
        """A towed implement's (I_s, I_y): filled in when not given, refused when different."""
        if not isinstance(data, dict) or not isinstance(data.get("towed"), (dict, TowedParams)):
            return data
        try:
            towed = data["towed"] if isinstance(data["towed"], TowedParams) else TowedParams(**data["towed"])
        except (ValueError, TypeError):
            return data  # refused by the field itself, with its own message
        i_s, i_y = towed.straight_equivalent
        data = dict(data)
        for name, value in (("longitudinal", i_s), ("lateral", i_y)):
            given = data.get(name)
            if given is None:
                data[name] = value
            elif isinstance(given, (int, float)) and not isinstance(given, bool) and abs(given - value) > 1e-9:
                raise ValueError(f"{name} {given:g} m: with a towed implement the working point in line with the "
                                 f"tractor is at ({i_s:g}, {i_y:g}) m (hitch − drawbar + working point); leave "
                                 "longitudinal and lateral out")
        return data

    def position(self, pose: Pose) -> tuple[float, float]:
        """World position of I: P_O + I_s (cos θ, sin θ) + I_y (−sin θ, cos θ).

        Parameters
        ----------
        pose : Pose
            The pose of the rear-axle centre O.

        Returns
        -------
        x : float
            x (m, world frame, east) of I.
        y : float
            y (m, world frame, north) of I.
        """
        c, s = math.cos(pose.heading), math.sin(pose.heading)
        return (pose.x + self.longitudinal * c - self.lateral * s,
                pose.y + self.longitudinal * s + self.lateral * c)

    def rear_axle_from(self, x: float, y: float, heading: float) -> Pose:
        """The pose of O that puts I at (x, y) with the robot heading ``heading``.

        Parameters
        ----------
        x, y : float
            Where I is (m, world frame).
        heading : float
            The robot's heading θ (rad, counter-clockwise from +x).

        Returns
        -------
        Pose
            The pose of the rear-axle centre O (the inverse of :meth:`position`).
        """
        c, s = math.cos(heading), math.sin(heading)
        return Pose(x - self.longitudinal * c + self.lateral * s,
                    y - self.longitudinal * s - self.lateral * c, heading)


def bicycle_step(pose: Pose, speed: float, steering: float, wheelbase: float, dt: float,
                 rear_slip: float = 0.0, front_slip: float = 0.0) -> Pose:
    """Advance the kinematic bicycle model by ``dt`` seconds at constant speed (m/s, at O) and
    steering angle (rad), with sideslip angles β_R, β_F (rad) held over the step.

    Extended model (``control-laws.md`` §7): O moves at speed v in the direction θ + β_R and the
    heading turns at θ̇ = v cos β_R (tan(δ + β_F) − tan β_R) / L. With β constant over the step the
    path of O is an arc; it is integrated exactly (chord along the mean direction).
    """
    ds = speed * dt
    if rear_slip == 0.0 and front_slip == 0.0:
        dth = ds * math.tan(steering) / wheelbase
    else:
        dth = ds * math.cos(rear_slip) * (math.tan(steering + front_slip) - math.tan(rear_slip)) / wheelbase
    # The chord of the arc, 2 sin(Δθ/2)/κ = ds·sinc(Δθ/2), along the mean heading: exact, and free of
    # the cancellation of (sin(θ+Δθ) − sin θ)/κ when Δθ is small.
    half = 0.5 * dth
    chord = ds * (1.0 - half * half / 6.0 if abs(half) < 1e-4 else math.sin(half) / half)
    mid = pose.heading + rear_slip + half
    return Pose(pose.x + chord * math.cos(mid), pose.y + chord * math.sin(mid), pose.heading + dth)


def terrain_attitude(slope: float, downhill: float, heading: float) -> tuple[float, float]:
    """(roll, pitch) (rad) of a robot standing on a plane of slope ``slope`` (rad) falling towards
    ``downhill`` (rad, world, counter-clockwise from +x), heading ``heading`` (rad): the ZYX
    (yaw–pitch–roll) angles with REP 103 signs, roll > 0 the right side down, pitch > 0 the nose
    down. The body's vertical axis is the plane's normal: in the yaw frame,
    (cos φ sin p, −sin φ, cos φ cos p) = (sin σ cos(ψ_d − θ), sin σ sin(ψ_d − θ), cos σ)."""
    if slope == 0.0:
        return 0.0, 0.0
    s = math.sin(slope)
    rel = downhill - heading
    roll = math.asin(-s * math.sin(rel))
    pitch = math.asin(min(max(s * math.cos(rel) / math.cos(roll), -1.0), 1.0))
    return roll, pitch


def working_point(implement: Implement, pose: Pose, hitch_angle: float = math.nan,
                  shift: float = 0.0) -> tuple[float, float, float]:
    """Where the implement's working point is (m, world) and the heading of what carries it (rad),
    for the tractor's ``pose``: the rigid point I shifted sideways by ``shift``, or, for a towed
    implement, the working point of :func:`~offset_tracking.plant.towed.towed_points` with the
    implement's heading θ − ``hitch_angle``.

    Parameters
    ----------
    implement : Implement
        The implement (mounted or towed).
    pose : Pose
        The tractor's rear-axle pose (m, m, rad).
    hitch_angle : float, default NaN
        ψ (rad) of a towed implement; NaN (or any value) for a mounted one.
    shift : float, default 0.0
        σ (m, + left), the side-shift's position.

    Returns
    -------
    tuple of float
        (x, y, heading): the working point and the heading of the implement (the tractor's when
        mounted).

    Raises
    ------
    ValueError
        For a towed implement without a finite hitch angle.
    """
    if implement.towed is not None:
        if not math.isfinite(hitch_angle):
            raise ValueError(f"a towed implement's working point needs the hitch angle, got {hitch_angle}")
        heading = pose.heading - hitch_angle
        x, y = towed_points(pose, heading, implement.towed, shift)["working"]
        return x, y, heading
    c, s = math.cos(pose.heading), math.sin(pose.heading)
    lat = implement.lateral + shift
    return (pose.x + implement.longitudinal * c - lat * s, pose.y + implement.longitudinal * s + lat * c,
            pose.heading)


def antenna_offset(roll: float, pitch: float, height: float) -> tuple[float, float]:
    """Horizontal offset (forward, left) (m, in the yaw frame) of an antenna ``height`` m up the
    body's vertical axis above O, with the body at (roll, pitch) (rad, REP 103):
    (h cos φ sin p, −h sin φ). On a plane it is h sin σ towards downhill, whatever the heading (a
    3 m mast at 0.5° of roll: 2.6 cm)."""
    if height == 0.0:
        return 0.0, 0.0
    return height * math.cos(roll) * math.sin(pitch), -height * math.sin(roll)


def implement_error(tracker: PathTracker, pose: Pose, implement: Implement) -> Projection:
    """The exact implement error: project I onto the path at its own foot point.

    ``tracker`` is the implement's own :class:`PathTracker` (it follows I's foot point, which
    runs about I_s ahead of or behind the rear axle's). The returned projection's
    ``lateral_error`` is e_I (m, left-positive) and its ``s`` is I's foot point s_I.
    """
    x, y = implement.position(pose)
    return tracker.project(x, y, pose.heading)


def steady_turning_offset(curvature: float, implement: Implement, margin: float = 0.1) -> tuple[float, bool]:
    """y_d: the rear axle's lateral offset (m, left-positive) that puts the implement on a circle of
    curvature ``curvature`` with θ̃ = 0; and whether |c I_s| had to be clipped to 1 − margin."""
    c, i_s = curvature, implement.longitudinal
    ci = c * i_s
    clipped = abs(ci) > 1.0 - margin
    if clipped:
        ci = math.copysign(1.0 - margin, ci)
    if abs(c) < 1e-12:
        return -implement.lateral, clipped
    # [1 − sqrt(1 − (c I_s)²)]/c written as c I_s² / (1 + sqrt(1 − (c I_s)²)): no cancellation.
    return ci * ci / (c * (1.0 + math.sqrt(1.0 - ci * ci))) - implement.lateral, clipped


def implement_error_straight(lateral_error: float, heading_error: float, implement: Implement) -> float:
    """Straight-path approximation e_I ≈ y + I_s sin θ̃ + I_y cos θ̃ (exact when c = 0; on an arc
    it leaves a bias of about c I_s² / 2)."""
    return (lateral_error + implement.longitudinal * math.sin(heading_error)
            + implement.lateral * math.cos(heading_error))


def implement_error_osculating(lateral_error: float, heading_error: float, curvature: float,
                               implement: Implement) -> float:
    """Osculating-circle approximation of e_I around the rear axle's foot point (exact on a circle):
    e_I ≈ [1 − sqrt((c x_I)² + (1 − c y_I)²)] / c with x_I = I_s cos θ̃ − I_y sin θ̃ and
    y_I = y + I_s sin θ̃ + I_y cos θ̃. Falls back to the straight form when c → 0."""
    xi = implement.longitudinal * math.cos(heading_error) - implement.lateral * math.sin(heading_error)
    yi = (lateral_error + implement.longitudinal * math.sin(heading_error)
          + implement.lateral * math.cos(heading_error))
    c = curvature
    if abs(c) < 1e-9:
        return yi
    # (1 − √r²)/c rewritten as (1 − r²)/(c (1 + √r²)): no cancellation for small c.
    r2 = (c * xi) ** 2 + (1.0 - c * yi) ** 2
    return (1.0 - r2) / (c * (1.0 + math.sqrt(r2)))


def implement_error_rate(heading_error: float, heading_error_rate: float, speed: float,
                         implement: Implement) -> float:
    """The paper's time derivative ė_I = v sin θ̃ + θ̃̇ (I_s cos θ̃ − I_y sin θ̃) (m/s)."""
    return speed * math.sin(heading_error) + heading_error_rate * (
        implement.longitudinal * math.cos(heading_error) - implement.lateral * math.sin(heading_error))


def curvilinear_rates(lateral_error: float, heading_error: float, curvature: float, steering: float,
                      speed: float, wheelbase: float) -> tuple[float, float, float]:
    """The kinematic model in path coordinates: (ṡ, ẏ, θ̃̇) (control-laws §2)."""
    alpha = 1.0 - curvature * lateral_error
    s_dot = speed * math.cos(heading_error) / alpha
    y_dot = speed * math.sin(heading_error)
    th_dot = speed * (math.tan(steering) / wheelbase - curvature * math.cos(heading_error) / alpha)
    return s_dot, y_dot, th_dot
