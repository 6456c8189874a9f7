"""Building what a law sees: one builder for the simulator, the log replay, the delay wrapper and
the ROS node, so that all four feed a law the same way.

An :class:`Observer` follows two points of the robot along the path with a
:class:`~offset_tracking.geometry.tracker.PathTracker` each, the rear-axle centre O and the
implement I (its exact error: I projected at its own foot point), and turns a measured pose, the
measured steering angle, the speed and the time into an :class:`~.base.Observation`.
"""

from __future__ import annotations

import math

from ..estimation import Estimate
from ..geometry.path import Path
from ..geometry.tracker import PathTracker, Projection
from ..plant.vehicle import Implement, Pose, implement_error
from .base import Observation

__all__ = ["Observer", "make_observation", "local_projection"]


def make_observation(path: Path, rear: Projection, implement: Projection, pose: Pose, steering_measured: float,
                     speed: float, time: float, measurement_age: float = 0.0, stale: bool = False,
                     estimate: Estimate | None = None) -> Observation:
    """What a controller sees at one step.

    Parameters
    ----------
    path : Path
        The known reference path.
    rear, implement : Projection
        The projections of the measured rear axle O and implement I (whose ``lateral_error`` is
        e_I) onto ``path``.
    pose : Pose
        The measured pose of O (m, m, rad; world frame).
    steering_measured : float
        δ_m (rad).
    speed : float
        m/s at O.
    time : float
        s since the start.
    measurement_age : float
        s since the pose measurement was taken.
    stale : bool
        The pose measurement is too old to act on.
    estimate : Estimate, optional
        The state estimator's estimate that ``pose`` and ``steering_measured`` come from, if any.

    Returns
    -------
    Observation
        The errors of O (y, θ̃, c at its foot point s), e_I, δ_m, v, the curvature ahead of s on
        ``path``, ``lost`` (either projection lost), ``past_end`` (the implement's), the time, the
        measured pose and the implement's foot point.
    """
    s_o = rear.s
    return Observation(
        lateral_error=rear.lateral_error,
        heading_error=rear.heading_error,
        curvature=rear.curvature,
        implement_error=implement.lateral_error,
        steering_measured=steering_measured,
        speed=speed,
        s=s_o,
        curvature_ahead=lambda d: path.curvature(s_o + d),
        lost=rear.lost or implement.lost,
        past_end=implement.past_end,
        time=time,
        position_x=pose.x,
        position_y=pose.y,
        heading=pose.heading,
        implement_s=implement.s,
        path=path,
        measurement_age=measurement_age,
        stale=stale,
        estimate=estimate,
    )


class Observer:
    """Follows the rear axle O and the implement I along ``path`` and builds observations.

    Parameters
    ----------
    path : Path
        The reference path.
    implement : Implement
        The implement point I.
    lost_distance : float
        m from the path beyond which a point is reported lost (and does not move its foot point).
    rear_s, implement_s : float, optional
        Arc lengths (m) to start the two trackers' searches from (default: a search of the whole
        path at the first call).
    """

    def __init__(self, path: Path, implement: Implement, lost_distance: float = math.inf,
                 rear_s: float | None = None, implement_s: float | None = None) -> None:
        self.path = path
        self.implement = implement
        self.rear_tracker = PathTracker(path, lost_distance, initial_s=rear_s)
        self.implement_tracker = PathTracker(path, lost_distance, initial_s=implement_s)

    def pick_up(self, pose: Pose) -> tuple[float, float]:
        """Forget where the robot was and find it on the path again from ``pose`` alone (a node
        restarted mid-run): O by :meth:`PathTracker.locate` (the nearest foot point in the robot's
        direction, never a parallel pass running the other way), I from there (its tracker starts
        at s_O + I_s and follows).

        Parameters
        ----------
        pose : Pose
            The measured pose of O (m, m, rad; world frame), finite.

        Returns
        -------
        rear_s, implement_s : float
            The arc lengths (m) the two trackers now start from.
        """
        rear_s = self.rear_tracker.locate(pose.x, pose.y, pose.heading)
        implement_s = rear_s + self.implement.longitudinal
        self.implement_tracker.reset(implement_s)
        return rear_s, implement_s

    def project(self, pose: Pose, working_point: tuple[float, float, float] | None = None
                ) -> tuple[Projection, Projection]:
        """(projection of O, projection of I) for the pose of O; the latter's ``lateral_error`` is
        the exact e_I and its ``s`` the implement's foot point.

        Parameters
        ----------
        pose : Pose
            The (measured) pose of the rear-axle centre O: x, y (m, world frame), heading (rad).
        working_point : tuple of float, optional
            (x, y, heading) (m, m, rad, world) of an implement that moves (towed, side-shifted),
            projected instead of the rigid point I of ``pose``.

        Returns
        -------
        rear : Projection
            O projected by its tracker (``heading_error`` from ``pose.heading``).
        implement : Projection
            I projected at its own foot point by the implement's tracker.
        """
        rear = self.rear_tracker.project(pose.x, pose.y, pose.heading)
        if working_point is not None:
            return rear, self.implement_tracker.project(*working_point)
        return rear, implement_error(self.implement_tracker, pose, self.implement)

    def observation(self, rear: Projection, implement: Projection, pose: Pose, steering_measured: float,
                    speed: float, time: float, measurement_age: float = 0.0, stale: bool = False,
                    estimate: Estimate | None = None) -> Observation:
        """:func:`make_observation` on this observer's path.

        Parameters
        ----------
        rear, implement : Projection
            The projections of O and I (from :meth:`project`).
        pose : Pose
            The measured pose of O (m, m, rad; world frame).
        steering_measured : float
            δ_m (rad).
        speed : float
            m/s at O.
        time : float
            s since the start.
        measurement_age : float
            s since the pose measurement was taken.
        stale : bool
            The pose measurement is too old to act on.
        estimate : Estimate, optional
            The state estimator's estimate that ``pose`` and ``steering_measured`` come from.

        Returns
        -------
        Observation
            What the controller sees at this step.
        """
        return make_observation(self.path, rear, implement, pose, steering_measured, speed, time,
                                measurement_age, stale, estimate)

    def observe(self, pose: Pose, steering_measured: float, speed: float, time: float,
                measurement_age: float = 0.0, stale: bool = False, estimate: Estimate | None = None) -> Observation:
        """Project ``pose`` and build the observation in one call (:meth:`project`, then
        :meth:`observation`).

        Parameters
        ----------
        pose : Pose
            The measured pose of O (m, m, rad; world frame).
        steering_measured : float
            δ_m (rad).
        speed : float
            m/s at O.
        time : float
            s since the start.
        measurement_age : float
            s since the pose measurement was taken.
        stale : bool
            The pose measurement is too old to act on.
        estimate : Estimate, optional
            The state estimator's estimate that ``pose`` and ``steering_measured`` come from.

        Returns
        -------
        Observation
            What the controller sees at this step.
        """
        rear, implement = self.project(pose)
        return self.observation(rear, implement, pose, steering_measured, speed, time, measurement_age, stale,
                                estimate)


def local_projection(path: Path, x: float, y: float, s: float) -> tuple[float, float, float, float]:
    """``path.foot_near(x, y, s)`` (:meth:`~offset_tracking.geometry.Path.foot_near`): the foot
    point near a known one, by Newton's method, for the state the field-grade laws predict over
    the dead time.

    Parameters
    ----------
    path : Path
        The reference path.
    x, y, s : float
        The point (m, world frame) and the arc length (m) to start from.

    Returns
    -------
    tuple of float
        (s, lateral error, path heading, curvature): m, m, rad, 1/m.
    """
    return path.foot_near(x, y, s)
