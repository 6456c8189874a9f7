"""The tracking projection: a point of the robot projected onto the path, followed continuously.

A :class:`PathTracker` remembers the last foot point and searches only a window around it, so the
foot point never jumps to a parallel pass or to the other branch of a crossing; a
:class:`Projection` is what it returns (arc length, signed lateral error, heading error, curvature,
and whether the point is lost, before the start or past the end).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .path import Path, wrap_angle

__all__ = ["Projection", "PathTracker", "FOOT_TOLERANCE"]

#: m: a foot point whose tangent is off the point by more than this along the path is not a foot
#: point (the point is past a cusp, or beyond the reach of the search window): reported lost.
FOOT_TOLERANCE = 1e-3

_END_MARGIN = 5.0  # m of straight extension searched beyond each end when locating a point


@dataclass(frozen=True, slots=True)
class Projection:
    """Where a point stands relative to the path.

    Parameters
    ----------
    s : float
        Arc length of the foot point (m); < 0 before the start, > length past the end.
    lateral_error : float
        Signed distance to the path (m), left-positive.
    heading_error : float
        wrap(heading − θ_Γ(s)) (rad), or NaN when no heading was given.
    curvature : float
        c(s) at the foot point (1/m, left-positive).
    lost : bool
        True when |lateral_error| exceeds the tracker's ``lost_distance``, or when the foot point
        is not perpendicular (``perpendicular`` False).
    before_start, past_end : bool
        The foot point is on the straight extension of the path before its start (s < 0) or past
        its end (s > length).
    perpendicular : bool, default True
        The point is square to the path at the foot point (within :data:`FOOT_TOLERANCE`). False
        when the nearest point the tracker can reach is not a foot point: a cusp of a path that
        doubles back (the point went on past it), or the edge of the search window (the point
        jumped farther than the window slides); then ``lateral_error`` is not the distance to the
        path, and the point is ``lost``.
    """

    s: float
    lateral_error: float
    heading_error: float
    curvature: float
    lost: bool
    before_start: bool
    past_end: bool
    perpendicular: bool = True


class PathTracker:
    """Projects one point of the robot (rear axle, implement, front axle) onto a path, following
    it continuously from the last foot point.

    The search is restricted to ``[s_last − window_back, s_last + window_ahead]`` and takes the
    local minimum of the distance nearest to ``s_last``, so the foot point never jumps to a parallel
    pass or to the other branch of a crossing. A point farther than ``lost_distance`` is reported
    ``lost`` and does not move the remembered foot point (one outlier fix does not derail it). A
    point whose nearest reachable point on the path is not a foot point (past a cusp, or beyond the
    window's reach) is reported ``lost`` too, never as a small error. The
    first call (or after :meth:`reset` with no ``s``) searches the whole path for the closest point;
    give ``initial_s`` when the start is ambiguous (a robot placed on a crossing).

    Parameters
    ----------
    path : Path
        The reference path.
    lost_distance : float, default 2.0
        A point farther than this from the path (m) is reported ``lost``; > 0.
    window_back, window_ahead : float, default 0.5, 2.0
        The search window (m) around the last foot point, behind and ahead; > 0. ``window_ahead``
        must exceed the distance travelled between two calls.
    initial_s : float, optional
        Arc length (m) to start from.

    Raises
    ------
    ValueError
        When ``lost_distance``, ``window_back`` or ``window_ahead`` is not > 0.
    """

    def __init__(self, path: Path, lost_distance: float = 2.0, window_back: float = 0.5,
                 window_ahead: float = 2.0, initial_s: float | None = None) -> None:
        if not lost_distance > 0:
            raise ValueError(f"lost_distance must be > 0 m, got {lost_distance}")
        if not (window_back > 0 and window_ahead > 0):
            raise ValueError("window_back and window_ahead must be > 0 m")
        self.path = path
        self.lost_distance = float(lost_distance)
        self.window_back = float(window_back)
        self.window_ahead = float(window_ahead)
        self._s: float | None = initial_s

    @property
    def last_s(self) -> float | None:
        """The remembered foot point's arc length (m) (``initial_s`` before the first projection), or
        None when the next call searches the whole path."""
        return self._s

    def reset(self, s: float | None = None) -> None:
        """Forget the last foot point (or restart from ``s``).

        Parameters
        ----------
        s : float, optional
            Arc length (m) to restart from; None: the next call searches the whole path.
        """
        self._s = s

    def locate(self, x: float, y: float, heading: float) -> float:
        """Find the foot point again from nothing (a restarted node, a robot put down mid-run): the
        nearest local minimum of the distance over the whole path whose direction agrees with
        ``heading`` (within ±90°), so that a robot between two passes, or at a crossing, picks up
        its own pass in its own direction; the nearest of all when none agrees. The tracker then
        follows from there.

        Parameters
        ----------
        x, y : float
            The point (m, world frame), finite.
        heading : float
            The robot's heading (rad, counter-clockwise from +x), finite.

        Returns
        -------
        float
            The foot point's arc length (m), now remembered.

        Raises
        ------
        ValueError
            When the point or the heading is not finite.
        """
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(heading)):
            raise ValueError(f"cannot locate a non-finite pose ({x}, {y}, {heading})")
        path = self.path
        s = path._s_list
        d2 = [(px - x) ** 2 + (py - y) ** 2 for px, py in zip(path._x_list, path._y_list, strict=True)]
        n = len(d2)
        minima = [i for i in range(n) if (i == 0 or d2[i] <= d2[i - 1]) and (i == n - 1 or d2[i] <= d2[i + 1])]
        agree = [i for i in minima if abs(wrap_angle(heading - path._th_list[i])) < 0.5 * math.pi]
        best = min(agree or minima, key=lambda i: d2[i])
        lo, hi = s[max(best - 1, 0)], s[min(best + 1, n - 1)]
        if best == 0:  # on the straight extensions, as far as the global search goes
            lo = -_END_MARGIN
        if best == n - 1:
            hi = path.length + _END_MARGIN
        self._s = path._project(x, y, lo, hi, s[best])[0]
        return self._s

    def project(self, x: float, y: float, heading: float | None = None) -> Projection:
        """Project the point (x, y) (m, world frame); ``heading`` (rad) gives the heading error.

        Parameters
        ----------
        x, y : float
            The point (m, world frame), finite.
        heading : float, optional
            The robot's heading (rad, counter-clockwise from +x); None: the heading error is NaN.

        Returns
        -------
        Projection
            The foot point's arc length, the signed lateral error, heading error and curvature there,
            and the ``lost``, ``before_start`` and ``past_end`` flags.

        Raises
        ------
        ValueError
            When the point is not finite.
        """
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"cannot project a non-finite point ({x}, {y})")
        path = self.path
        if self._s is None:
            s, lat, th, c, along = path._project(x, y)
        else:
            s_hint = self._s
            lo, hi = s_hint - self.window_back, s_hint + self.window_ahead
            s, lat, th, c, along = path._project(x, y, lo, hi, s_hint)
            # A foot point on the edge of the window means the point moved farther than the
            # window between two calls: slide the window that way (a few times at most).
            for _ in range(8):
                if hi - s <= 1e-9:
                    lo, hi = s - self.window_back, s + self.window_ahead
                elif s - lo <= 1e-9:
                    lo, hi = s - self.window_ahead, s + self.window_back
                else:
                    break
                s, lat, th, c, along = path._project(x, y, lo, hi, s)
        far = abs(lat) > self.lost_distance
        if not far or self._s is None:  # a point far off the path (an outlier fix) does not move the foot
            self._s = s
        perpendicular = abs(along) <= FOOT_TOLERANCE
        he = wrap_angle(heading - th) if heading is not None else math.nan
        return Projection(
            s=s,
            lateral_error=lat,
            heading_error=he,
            curvature=c,
            lost=far or not perpendicular,
            before_start=s < 0.0,
            past_end=s > path.length,
            perpendicular=perpendicular,
        )
