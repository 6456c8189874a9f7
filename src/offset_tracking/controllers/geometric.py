"""The geometric robot-centre classics: pure pursuit (and its offset-point variant) and Stanley
(``control-laws.md`` §6). They work in the world and robot frames, so they read the measured pose
and the known path from the observation, and keep their own tracker of their reference point.

Pure pursuit (Coulter 1992): the goal point G is the point of the path at Euclidean distance
l = l_0 + k_v v from the reference point, ahead of that point's foot; with G = (g_x, g_y) in the
robot frame, κ = 2 g_y / l² and δ = arctan(L κ). If the reference point is already farther than l
from the path, G is taken l metres ahead of the foot point along the path.

Offset-point pure pursuit (our construction from the formula of the notes): the reference point
is P = (I_s, 0) on the robot's axis, the goal is on the path shifted by −I_y (so that P on the
shifted path puts I on the path), at distance l from P, and the robot's circle is the one that
carries P through G: κ = 2 g_y / (g_x² + g_y² − I_s²). That needs g_x² + g_y² > I_s², i.e.
l > 2|I_s| behind the rear axle; below ``singularity_margin``·l² the denominator is clipped and the
step reported ``singular``.

Stanley (Thrun et al. 2006, Hoffmann et al. 2007): at the front-axle centre F, with its own
left-positive lateral error y_F and heading error θ̃_F, δ = −θ̃_F − arctan(k y_F / (k_s + v)).
"""

from __future__ import annotations

import math
from abc import abstractmethod
from typing import ClassVar, Literal

from pydantic import Field

from ..geometry.path import Path
from ..geometry.tracker import PathTracker, Projection
from .base import Law, LawParams, Observation, Status

__all__ = ["PurePursuitParams", "PurePursuit", "OffsetPurePursuitParams", "OffsetPurePursuit",
           "StanleyParams", "Stanley", "goal_point"]


def goal_point(path: Path, s_from: float, px: float, py: float, lookahead: float, shift: float = 0.0,
               step: float = 0.25) -> tuple[float, float, float, bool]:
    """The first point G ahead of ``s_from`` on the path (shifted ``shift`` m to the left) at
    distance ``lookahead`` from (px, py): returns (s_g, g_x, g_y, found). When the point is already
    farther than ``lookahead`` at ``s_from``, G is ``lookahead`` metres ahead along the path and
    ``found`` is False."""

    def at(s: float) -> tuple[float, float]:
        x, y, th, _ = path.pose(s)
        return x - shift * math.sin(th), y + shift * math.cos(th)

    def gap(s: float) -> float:
        gx, gy = at(s)
        return math.hypot(gx - px, gy - py) - lookahead

    if not gap(s_from) < 0.0:  # already farther than the look-ahead (or a non-finite input)
        s_g = s_from + lookahead
        return (s_g, *at(s_g), False)
    lo = s_from
    hi = s_from + step
    # bounded by a count, not by s (s + step == s for huge s), and never more than 4000 steps
    for _ in range(min(int((4.0 * lookahead + 10.0) / step), 4000)):
        if not gap(hi) < 0.0:
            break
        lo, hi = hi, hi + step
    for _ in range(32):  # bisection to ~6e-11 m
        mid = 0.5 * (lo + hi)
        if gap(mid) < 0.0:
            lo = mid
        else:
            hi = mid
    return (hi, *at(hi), True)


def _to_robot_frame(gx: float, gy: float, obs: Observation) -> tuple[float, float]:
    c, s = math.cos(obs.heading), math.sin(obs.heading)
    dx, dy = gx - obs.position_x, gy - obs.position_y
    return c * dx + s * dy, -s * dx + c * dy


class _NeedsPose(Law):
    """A law that reads the measured pose and the path, and may follow a point of its own on it."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._tracker: PathTracker | None = None

    def reset(self) -> None:
        super().reset()
        self._tracker = None

    def _steer(self, obs: Observation) -> tuple[float, Status, str]:
        if obs.path is None or not all(map(math.isfinite, (obs.position_x, obs.position_y, obs.heading))):
            return self._last, Status.INVALID_INPUT, f"{self.name} needs the measured pose and the path in the observation"
        return self._steer_with_pose(obs)

    @abstractmethod
    def _steer_with_pose(self, obs: Observation) -> tuple[float, Status, str]:
        """The law, with a finite measured pose and the path."""

    def _project_own_point(self, obs: Observation, x: float, y: float, ahead: float,
                           heading: float | None = None) -> Projection:
        """Projection of the law's own reference point (x, y), about ``ahead`` m from O along the
        robot, with a tracker of its own (started near the rear axle's foot + ``ahead``)."""
        if self._tracker is None or self._tracker.path is not obs.path:
            self._tracker = PathTracker(obs.path, lost_distance=math.inf, initial_s=obs.s + ahead)
        return self._tracker.project(x, y, heading)


_MAX_SPEED = 50.0  # m/s: beyond it the speed is a measurement error, not a reason for a longer look-ahead


def _lookahead(params: "PurePursuitParams", speed: float) -> float:
    return params.lookahead + params.lookahead_gain * min(abs(speed), _MAX_SPEED)


class PurePursuitParams(LawParams):
    """Pure pursuit on the rear axle: look-ahead l = ``lookahead`` + ``lookahead_gain`` · v."""

    tuning_ranges: ClassVar[dict[str, tuple[float, float]]] = {"lookahead": (0.5, 8.0), "lookahead_gain": (0.0, 3.0)}
    law: Literal["pure_pursuit"] = "pure_pursuit"
    lookahead: float = Field(2.0, gt=0.0, le=50.0, description="l_0 (m)")
    lookahead_gain: float = Field(0.5, ge=0.0, le=20.0, description="k_v (s): look-ahead per m/s of speed")


class PurePursuit(_NeedsPose):
    """Pure pursuit of the rear axle (the implement is ignored)."""

    name = "pure_pursuit"
    params_type = PurePursuitParams
    params: PurePursuitParams

    def _pursue(self, obs: Observation, px: float, py: float, s_p: float, shift: float
                ) -> tuple[float, float, float, str]:
        """The goal at the look-ahead from (px, py), in the robot frame: (g_x, g_y, l, detail)."""
        l = _lookahead(self.params, obs.speed)
        _, gx, gy, found = goal_point(obs.path, s_p, px, py, l, shift=shift)
        x_r, y_r = _to_robot_frame(gx, gy, obs)
        return x_r, y_r, l, "" if found else "farther than the look-ahead from the path: goal taken along the path"

    def _steer_with_pose(self, obs: Observation) -> tuple[float, Status, str]:
        x_r, y_r, _, detail = self._pursue(obs, obs.position_x, obs.position_y, obs.s, 0.0)
        kappa = 2.0 * y_r / (x_r * x_r + y_r * y_r)
        return math.atan(self.geometry.wheelbase * kappa), Status.OK, detail


class OffsetPurePursuitParams(PurePursuitParams):
    """Offset-point pure pursuit (see the module docstring); l must exceed 2|I_s| behind the axle."""

    law: Literal["pure_pursuit_offset"] = "pure_pursuit_offset"  # type: ignore[assignment]
    lookahead: float = Field(5.0, gt=0.0, le=50.0, description="l_0 (m), measured from (I_s, 0)")
    singularity_margin: float = Field(0.1, gt=0.0, lt=1.0, description="clip of the denominator, × l²")


class OffsetPurePursuit(PurePursuit):
    """Pure pursuit of the point (I_s, 0) on the path shifted by −I_y."""

    name = "pure_pursuit_offset"
    params_type = OffsetPurePursuitParams
    params: OffsetPurePursuitParams

    def _steer_with_pose(self, obs: Observation) -> tuple[float, Status, str]:
        i_s = self.implement.longitudinal
        c, s = math.cos(obs.heading), math.sin(obs.heading)
        px, py = obs.position_x + i_s * c, obs.position_y + i_s * s
        s_p = self._project_own_point(obs, px, py, i_s).s
        x_r, y_r, l, detail = self._pursue(obs, px, py, s_p, -self.implement.lateral)
        denom = x_r * x_r + y_r * y_r - i_s * i_s
        floor = self.params.singularity_margin * l * l
        status = Status.OK
        if denom < floor:
            status, detail = Status.SINGULAR, f"g² − I_s² = {denom:.2f} m² < {floor:.2f}: look-ahead too short"
            denom = floor
        return math.atan(self.geometry.wheelbase * 2.0 * y_r / denom), status, detail


class StanleyParams(LawParams):
    """Stanley on the front axle."""

    tuning_ranges: ClassVar[dict[str, tuple[float, float]]] = {"gain": (0.1, 10.0), "softening_speed": (0.05, 5.0)}
    law: Literal["stanley"] = "stanley"
    gain: float = Field(1.0, gt=0.0, le=100.0, description="k (1/s)")
    softening_speed: float = Field(1.0, gt=0.0, le=50.0, description="k_s (m/s)")


class Stanley(_NeedsPose):
    """Stanley's law at the front-axle centre (the implement is ignored)."""

    name = "stanley"
    params_type = StanleyParams
    params: StanleyParams

    def _steer_with_pose(self, obs: Observation) -> tuple[float, Status, str]:
        L = self.geometry.wheelbase
        fx = obs.position_x + L * math.cos(obs.heading)
        fy = obs.position_y + L * math.sin(obs.heading)
        front = self._project_own_point(obs, fx, fy, L, obs.heading)
        delta = -front.heading_error - math.atan(
            self.params.gain * front.lateral_error / (self.params.softening_speed + abs(obs.speed)))
        return delta, Status.OK, ""
