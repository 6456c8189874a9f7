"""A logged run (a real robot's or the simulator's), whatever file it came from.

Frames and units (``docs/conventions.md``): a :class:`LoggedRun` holds the pose of the rear-axle
centre O in the path's local frame (x east, y north, m; heading rad counter-clockwise from +x),
the measured steering angle (rad, left-positive) and the speed (m/s at O), one row per pose
sample, times in seconds from the first sample. The readers are :func:`offset_tracking.io.logs.read_log`
(CSV and rosbag2) and :func:`offset_tracking.io.rosbag.read_bag`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ..geometry.geo import LocalFrame, true_to_grid_heading
from ..plant.vehicle import Implement, Pose

__all__ = ["LoggedRun", "heading_from_track", "speed_from_track", "resample", "unwrap_finite", "sample_list",
           "track_heading"]


@dataclass
class LoggedRun:
    """A logged run, one row per pose sample (arrays of equal length; NaN where a value is
    unknown).

    Attributes
    ----------
    t: time (s) from the first sample, non-decreasing.
    x, y: rear-axle centre O (m, local frame: x east, y north).
    heading: heading (rad, counter-clockwise from +x), unwrapped or not.
    steering: measured steering angle δ_m (rad, left-positive).
    speed: forward speed at O (m/s).
    steering_command: the steering command logged beside (rad), for comparing with a replay.
    status: the logged controller status per sample (text), when the log has one.
    frame: the :class:`~offset_tracking.geometry.geo.LocalFrame` that latitude/longitude were converted
        with, or None when the log was in local metres.
    source: where the run was read from (for messages).
    warnings: what the reader had to guess or drop.
    start_time: the absolute time (s, e.g. since the Unix epoch for a bag) of ``t = 0``.
    hitch_angle: a towed implement's hitch angle ψ (rad, tractor heading minus implement heading),
        when the log has it (docs/implements.md).
    shift: a side-shift's position σ (m, + left), when the log has it.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    steering: np.ndarray | None = None
    speed: np.ndarray | None = None
    steering_command: np.ndarray | None = None
    status: np.ndarray | None = None
    frame: LocalFrame | None = None
    source: str = "log"
    warnings: list[str] = field(default_factory=list)
    start_time: float = 0.0
    hitch_angle: np.ndarray | None = None
    shift: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        n = self.t.size
        for name in ("x", "y", "heading", "steering", "speed", "steering_command", "hitch_angle", "shift"):
            value = getattr(self, name)
            arr = np.full(n, math.nan) if value is None else np.asarray(value, dtype=float)
            if arr.shape != (n,):
                raise ValueError(f"{self.source}: {name} has {arr.size} samples, t has {n}")
            setattr(self, name, arr)
        self.status = (np.full(n, "", dtype=object) if self.status is None
                       else np.asarray(self.status, dtype=object))
        if self.status.shape != (n,):
            raise ValueError(f"{self.source}: status has {self.status.size} samples, t has {n}")
        if n == 0:
            raise ValueError(f"{self.source}: the log has no samples")
        if not np.all(np.isfinite(self.t)):
            raise ValueError(f"{self.source}: time has non-finite values (first at sample "
                             f"{int(np.argmin(np.isfinite(self.t)))})")
        back = np.flatnonzero(np.diff(self.t) < 0)
        if back.size:
            raise ValueError(f"{self.source}: time goes backwards at sample {back[0] + 1} "
                             f"({self.t[back[0]]} s → {self.t[back[0] + 1]} s)")

    def __len__(self) -> int:
        return int(self.t.size)

    @classmethod
    def from_geographic(cls, t: Sequence[float], latitude: Sequence[float], longitude: Sequence[float],
                        heading: Sequence[float] | None = None, *, frame: LocalFrame | None = None,
                        true_heading: bool = True, **fields: Any) -> "LoggedRun":
        """A run from WGS84 latitude/longitude (degrees) of O, converted with ``frame`` (default: an
        ``"enu"`` frame around the first fix). ``heading`` (rad): counter-clockwise from *true*
        east (REP 103 ENU: an IMU's or a dual-antenna receiver's yaw), converted to the frame's
        grid at each fix with :func:`true_to_grid_heading`; ``true_heading=False``: already in the
        frame's grid (CCW from its +x). Without ``heading``, the direction of the track is used
        (forward driving). Other fields as the constructor's."""
        lat, lon = np.asarray(latitude, dtype=float), np.asarray(longitude, dtype=float)
        source = fields.get("source", "log")
        if frame is None:
            frame = LocalFrame.around(float(lat[0]), float(lon[0]))
        try:
            x, y = frame.to_local(lat, lon)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        warnings = list(fields.pop("warnings", []))
        if heading is None:
            heading = track_heading(x, y, source)
            warnings.append("heading: none logged; taken from the direction of the track (forward driving assumed)")
        elif true_heading:
            heading = true_to_grid_heading(frame, heading, lat, lon)
        return cls(t, x, y, heading, frame=frame, warnings=warnings, **fields)

    def pose(self, i: int) -> Pose:
        """The pose of sample ``i``."""
        return Pose(float(self.x[i]), float(self.y[i]), float(self.heading[i]))

    def moved_to_rear_axle(self, offset: tuple[float, float]) -> "LoggedRun":
        """The same run with the logged point, at ``offset`` = (a_x, a_y) (m) in the robot frame,
        moved to the rear-axle centre O."""
        point = Implement(*offset)
        x, y = np.empty(len(self)), np.empty(len(self))
        for i in range(len(self)):
            pose = point.rear_axle_from(self.x[i], self.y[i], self.heading[i])
            x[i], y[i] = pose.x, pose.y
        return LoggedRun(self.t, x, y, self.heading, self.steering, self.speed, self.steering_command, self.status,
                         self.frame, self.source, self.warnings, self.start_time)


def heading_from_track(x: np.ndarray, y: np.ndarray, min_step: float = 0.01) -> np.ndarray:
    """Heading (rad, CCW from +x, unwrapped) as the direction of motion: the direction of the
    central difference of the positions (m), which on a circle driven at a steady pace is exactly
    the tangent at the middle sample. Where the robot moves less than ``min_step`` (m) over the
    difference (standing), the heading is interpolated between, or held from, the moving samples.
    Forward driving is assumed: reversing gives the heading turned by π."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.size < 2:
        raise ValueError("a heading from the track needs at least two positions")
    dx, dy = np.gradient(x), np.gradient(y)
    moving = np.isfinite(dx) & np.isfinite(dy) & (np.hypot(dx, dy) >= min_step)
    if not moving.any():
        raise ValueError(f"cannot take the heading from the track: the robot never moves {min_step} m")
    idx = np.flatnonzero(moving)
    return np.interp(np.arange(x.size), idx, np.unwrap(np.arctan2(dy[idx], dx[idx])))


def track_heading(x: np.ndarray, y: np.ndarray, source: str) -> np.ndarray:
    """:func:`heading_from_track`, its refusal naming ``source`` (a file, a bag)."""
    try:
        return heading_from_track(x, y)
    except ValueError as exc:
        raise ValueError(f"{source}: no heading logged, and {exc} ({np.size(x)} position(s) in the log)") from None


def unwrap_finite(angles: np.ndarray) -> np.ndarray:
    """``np.unwrap`` of the finite angles (rad) only, NaN left where they are: ``np.unwrap`` itself
    turns every angle after a NaN into NaN."""
    out = np.array(angles, dtype=float)
    ok = np.isfinite(out)
    out[ok] = np.unwrap(out[ok])
    return out


def sample_list(what: str, indices: np.ndarray, t: np.ndarray, most: int = 5) -> str:
    """'sample(s) 3 (t = 0.3 s), 7 (t = 0.7 s) and 4 more' for a warning; ``what`` names the
    numbering ("sample", "line")."""
    indices = np.asarray(indices, dtype=int)
    shown = ", ".join(f"{int(i)} (t = {float(t[k]):.6g} s)" for k, i in enumerate(indices[:most]))
    more = f" and {indices.size - most} more" if indices.size > most else ""
    return f"{what}{'s' if indices.size > 1 else ''} {shown}{more}"


def speed_from_track(t: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Speed (m/s) along the track: the norm of the central difference of the positions (m) over
    the times (s); repeated time stamps are skipped."""
    t, x, y = (np.asarray(v, dtype=float) for v in (t, x, y))
    keep = np.concatenate(([True], np.diff(t) > 0))
    if keep.sum() < 2:
        return np.full(t.size, math.nan)
    tk = t[keep]
    v = np.hypot(np.gradient(x[keep], tk), np.gradient(y[keep], tk))
    return np.interp(t, tk, v)


def resample(t_source: np.ndarray, values: np.ndarray, t: np.ndarray, *, angle: bool = False,
             max_gap: float = 1.0) -> np.ndarray:
    """``values`` sampled at ``t_source`` (s), linearly interpolated at ``t`` (s); angles (rad) are
    unwrapped first. NaN outside the source's time span and inside gaps longer than ``max_gap``
    (s): a signal is never extrapolated nor bridged over a dropout."""
    ts, v = np.asarray(t_source, dtype=float), np.asarray(values, dtype=float)
    good = np.isfinite(ts) & np.isfinite(v)
    ts, v = ts[good], v[good]
    t = np.asarray(t, dtype=float)
    out = np.full(t.shape, math.nan)
    if ts.size == 0:
        return out
    order = np.argsort(ts, kind="stable")
    ts, v = ts[order], v[order]
    if angle:
        v = np.unwrap(v)
    hi = np.searchsorted(ts, t, side="left")
    lo = np.searchsorted(ts, t, side="right") - 1
    inside = (lo >= 0) & (hi < ts.size)
    gap = np.where(inside, ts[np.clip(hi, 0, ts.size - 1)] - ts[np.clip(lo, 0, ts.size - 1)], math.inf)
    ok = inside & (gap <= max_gap)
    out[ok] = np.interp(t[ok], ts, v)
    return out


