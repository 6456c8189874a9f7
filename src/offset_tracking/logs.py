"""Logged runs (a real robot's or the simulator's): read them, evaluate them against a path with
the simulator's metrics, and replay any law on them open-loop.

Frames and units (``docs/conventions.md``): a :class:`LoggedRun` holds the pose of the rear-axle
centre O in the path's local frame (x east, y north, m; heading rad counter-clockwise from +x),
the measured steering angle (rad, left-positive) and the speed (m/s at O), one row per pose
sample, times in seconds from the first sample.

Reading (:func:`read_log`)
--------------------------
*CSV* (``.csv``, ``.txt``): one header row (``#`` comment lines and blank lines are skipped),
separated by tabs, ``;`` or ``,`` (the first of them found in the header row; none: white space),
as :func:`offset_tracking.path_io.load_path` reads a path; with ``;`` a decimal comma is read too.
Columns are found by name, case-insensitive; the first name present in each list is used (the
position names include the path reader's, ``path_io._COLUMNS``):

==================  ====================================================================  ======
role                column names                                                           unit
==================  ====================================================================  ======
time (required)     ``t``, ``time``, ``timestamp``, ``stamp``, ``time_s``, ``__time``       s
x, y                ``x`` / ``east`` / ``position_x`` / ``pos_x`` / ``easting``,             m
                    same with y / north / northing (not the path reader's one-letter e / n)
latitude/longitude  ``latitude`` / ``lat`` / ``lat_deg``, ``longitude`` / ``lon`` / ``lng``  deg
                    / ``long`` / ``lon_deg`` (WGS84)
heading             ``heading``, ``yaw``, ``theta``, ``psi`` — or ``heading_deg``,          rad
                    ``yaw_deg`` in degrees (same convention: CCW from east, *not* a
                    compass bearing); beside latitude/longitude: from *true* east,
                    converted to the frame's grid (below)
steering            ``steering_measured``, ``steering``, ``steering_angle``, ``delta``,     rad
                    ``steering_actual``
speed               ``speed``, ``v``, ``velocity``                                          m/s
steering command    ``steering_command``, ``command``, ``steering_cmd`` (kept for replay)  rad
status              ``status`` (kept as text)                                               –
==================  ====================================================================  ======

The simulator's own log (``offset-tracking simulate``) is read as is: its ``steering_measured``
(what the controller saw) is the steering, its ``x, y, heading`` the pose. ``columns={"x":
"my_x", ...}`` overrides any role. When both x/y and latitude/longitude are present, x/y are used
unless a ``frame`` is given. Latitude/longitude are converted with ``frame`` (a
:class:`~offset_tracking.geo.LocalFrame`; default: an ``"enu"`` frame around the first fix —
give the path's frame to evaluate against a path). A heading logged beside latitude/longitude is
taken to be counter-clockwise from *true* east (REP 103 ENU, as an IMU or a dual-antenna receiver
gives it) and converted to the frame's grid at each fix (:func:`true_to_grid_heading`: ψ + γ, the
grid convergence γ reaching ~2.5° at 60° N at a UTM zone's edge); a heading beside x/y is taken
to be in their frame already. Without a heading column the heading is the direction of the track
(:func:`heading_from_track`: forward driving assumed), without a speed the speed along the track;
both add a warning. Empty heading cells are NaN for their row (warned, naming the lines): those
samples are left out of an evaluation, the others keep their heading. Error messages name the
file and its line (1-based, counting comment lines and the header).

*rosbag2* (a bag folder with ``metadata.yaml``, or a ``.db3`` / ``.mcap`` file in one): read with
the ``rosbags`` library, see :func:`offset_tracking.rosbag_io.read_bag` for the topics and types.

``pose_offset=(a_x, a_y)`` says the logged position is that of a point other than O, at
(a_x, a_y) in the robot frame (m) — a GNSS antenna, a ``base_link`` at the robot's centre — and
moves it to O.
"""

from __future__ import annotations

import collections
import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import TYPE_CHECKING, Any, Iterator, Mapping, Sequence

import numpy as np

from .controllers import LAWS, Controller, LawParams, default_params, make_controller
from .metrics import segment_statistics
from .path import Path, PathTracker, Projection
from .path_io import _COLUMNS as _PATH_COLUMNS
from .simulation import LOG_COLUMNS, make_observation, write_log_csv
from .vehicle import Implement, Pose, VehicleGeometry, implement_error

if TYPE_CHECKING:  # pragma: no cover
    from .actuator import ActuatorParams
    from .geo import LocalFrame
    from .simulation import RunResult

__all__ = ["LoggedRun", "read_log", "heading_from_track", "speed_from_track", "resample", "unwrap_finite",
           "true_to_grid_heading", "Evaluation", "evaluate", "evaluate_files", "ReplayResult", "replay",
           "CSV_COLUMNS", "BAG_SUFFIXES"]


def _and_path_names(own: tuple[str, ...], path_role: str) -> tuple[str, ...]:
    """``own`` names, then the path reader's names for the same column that are not among them,
    except one-letter names (``e``, ``n``: in a log they are too often something else, an error or
    a count, and would be taken for a position)."""
    return own + tuple(name for name in _PATH_COLUMNS[path_role] if name not in own and len(name) > 1)


#: CSV column names per role, in order of preference (lower case); the position names include
#: the path reader's (:func:`offset_tracking.path_io.load_path`).
CSV_COLUMNS: dict[str, tuple[str, ...]] = {
    "time": _and_path_names(("t", "time", "timestamp", "stamp", "time_s", "__time"), "time"),
    "x": _and_path_names(("x", "east", "position_x", "pos_x"), "x"),
    "y": _and_path_names(("y", "north", "position_y", "pos_y"), "y"),
    "latitude": _and_path_names(("latitude", "lat"), "lat"),
    "longitude": _and_path_names(("longitude", "lon", "lng"), "lon"),
    "heading": ("heading", "yaw", "theta", "psi"),
    "heading_deg": ("heading_deg", "yaw_deg"),
    "steering": ("steering_measured", "steering", "steering_angle", "delta", "steering_actual"),
    "speed": ("speed", "v", "velocity"),
    "steering_command": ("steering_command", "command", "steering_cmd"),
    "status": ("status",),
}

#: File suffixes read as rosbag2.
BAG_SUFFIXES = (".db3", ".mcap")


# --------------------------------------------------------------------------------------------
# The logged run
# --------------------------------------------------------------------------------------------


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
    frame: the :class:`~offset_tracking.geo.LocalFrame` that latitude/longitude were converted
        with, or None when the log was in local metres.
    source: where the run was read from (for messages).
    warnings: what the reader had to guess or drop.
    start_time: the absolute time (s, e.g. since the Unix epoch for a bag) of ``t = 0``.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    steering: np.ndarray | None = None
    speed: np.ndarray | None = None
    steering_command: np.ndarray | None = None
    status: np.ndarray | None = None
    frame: "LocalFrame | None" = None
    source: str = "log"
    warnings: list[str] = field(default_factory=list)
    start_time: float = 0.0

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        n = self.t.size
        for name in ("x", "y", "heading", "steering", "speed", "steering_command"):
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
                        heading: Sequence[float] | None = None, *, frame: "LocalFrame | None" = None,
                        true_heading: bool = True, **fields: Any) -> "LoggedRun":
        """A run from WGS84 latitude/longitude (degrees) of O, converted with ``frame`` (default: an
        ``"enu"`` frame around the first fix). ``heading`` (rad): counter-clockwise from *true*
        east (REP 103 ENU: an IMU's or a dual-antenna receiver's yaw), converted to the frame's
        grid at each fix with :func:`true_to_grid_heading`; ``true_heading=False``: already in the
        frame's grid (CCW from its +x). Without ``heading``, the direction of the track is used
        (forward driving). Other fields as the constructor's."""
        from .geo import LocalFrame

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
            heading = _track_heading(x, y, source)
            warnings.append("heading: none logged; taken from the direction of the track (forward driving assumed)")
        elif true_heading:
            heading = true_to_grid_heading(frame, heading, lat, lon)
        return cls(t, x, y, heading, frame=frame, warnings=warnings, **fields)

    @classmethod
    def from_result(cls, result: "RunResult") -> "LoggedRun":
        """The run a simulation would have logged on a robot: its true pose, the encoder's steering
        angle, the scenario's (constant) speed, and the commands and statuses."""
        log = result.log
        n = len(log["t"])
        return cls(log["t"], log["x"], log["y"], log["heading"], steering=log["steering_measured"],
                   speed=np.full(n, result.scenario.simulation.speed), steering_command=log["steering_command"],
                   status=log["status"], source=f"simulation {result.scenario.name}")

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


def _track_heading(x: np.ndarray, y: np.ndarray, source: str) -> np.ndarray:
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


def true_to_grid_heading(frame: "LocalFrame", heading: np.ndarray, latitude: np.ndarray,
                         longitude: np.ndarray) -> np.ndarray:
    """Headings ψ (rad, counter-clockwise from *true* east: REP 103 ENU, as an IMU or a dual-antenna
    receiver gives them) at (latitude, longitude) (degrees) → headings in ``frame`` (rad, CCW from
    its grid +x): ψ + γ, γ the grid convergence at each point, with the sign of
    :meth:`~offset_tracking.geo.LocalFrame.heading_to_local` (a true azimuth A, clockwise from
    north, is the grid azimuth A − γ; ψ is the azimuth 90° − deg(ψ)). γ is 0 at an ``"enu"``
    frame's origin and ~2.5° at 60° N at a UTM zone's edge. NaN headings stay NaN; the result is
    not wrapped (an unwrapped input stays unwrapped)."""
    psi = np.asarray(heading, dtype=float)
    lat, lon = np.broadcast_arrays(np.asarray(latitude, dtype=float), np.asarray(longitude, dtype=float))
    gamma = frame.heading_to_local(np.full(lat.shape, 90.0), lat, lon)  # true east → its grid heading γ
    return psi + np.asarray(gamma, dtype=float)


def _sample_list(what: str, indices: np.ndarray, t: np.ndarray, most: int = 5) -> str:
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


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------


def read_log(file: str | FilePath, *, frame: "LocalFrame | None" = None, topics: Mapping[str, str] | None = None,
             columns: Mapping[str, str] | None = None, pose_offset: tuple[float, float] | None = None,
             max_gap: float = 1.0) -> LoggedRun:
    """Read a logged run from a CSV file or a rosbag2 (see the module docstring).

    Parameters
    ----------
    file: a ``.csv`` file, a rosbag2 folder, or a ``.db3`` / ``.mcap`` file of one.
    frame: the local frame latitude/longitude are converted with (give the path's).
    topics: for a bag, role → topic (roles ``pose``, ``heading``, ``steering``, ``speed``,
        ``command``) instead of the automatic choice.
    columns: for a CSV, role → column name (roles of :data:`CSV_COLUMNS`).
    pose_offset: (a_x, a_y) (m, robot frame) of the logged point, moved to the rear axle.
    max_gap: s; a signal merged onto the pose times is not interpolated over longer gaps.
    """
    file = FilePath(file)
    if not file.exists():
        raise FileNotFoundError(f"log {file} does not exist")
    if file.is_dir() or file.suffix.lower() in BAG_SUFFIXES:
        from .rosbag_io import read_bag

        run = read_bag(file, frame=frame, topics=topics, max_gap=max_gap)
    else:
        run = _read_csv(file, frame, columns or {})
    if pose_offset is not None and tuple(pose_offset) != (0.0, 0.0):
        run = run.moved_to_rear_axle(pose_offset)
    return run


def _read_csv(file: FilePath, frame: "LocalFrame | None", overrides: Mapping[str, str]) -> LoggedRun:
    unknown = set(overrides) - set(CSV_COLUMNS)
    if unknown:
        raise ValueError(f"columns: unknown role(s) {sorted(unknown)}; roles are {', '.join(CSV_COLUMNS)}")
    rows, decimal_comma = _csv_rows(file)
    if not rows:
        raise ValueError(f"{file}: empty CSV (no header row)")
    header_line, header = rows[0][0], [h.strip() for h in rows[0][1]]
    index = {h.lower(): i for i, h in enumerate(header)}
    lines = np.array([no for no, _ in rows[1:]], dtype=int)  # the file's line of each sample
    body = [row for _, row in rows[1:]]
    if not body:
        raise ValueError(f"{file}: no data rows after the header (line {header_line})")

    def find(role: str) -> int | None:
        if role in overrides:
            name = overrides[role]
            if name.lower() not in index:
                raise ValueError(f"{file}: column {name!r} (given for {role}) is not in the header: {', '.join(header)}")
            return index[name.lower()]
        return next((index[name] for name in CSV_COLUMNS[role] if name in index), None)

    def numbers(role: str) -> np.ndarray | None:
        col = find(role)
        if col is None:
            return None
        out = np.empty(len(body))
        for k, row in enumerate(body):
            text = row[col].strip() if col < len(row) else ""
            try:
                out[k] = float(text.replace(",", ".") if decimal_comma else text) if text else math.nan
            except ValueError:
                raise ValueError(f"{file}: line {lines[k]}, column {header[col]!r}: not a number: {text!r}") from None
        return out

    def missing(role: str) -> str:
        return f"{role} (one of: {', '.join(CSV_COLUMNS[role])})"

    t = numbers("time")
    if t is None:
        raise ValueError(f"{file}: no time column: expected {missing('time')}; the header has: {', '.join(header)}")
    if not np.isfinite(t).all():
        raise ValueError(f"{file}: line {lines[np.argmin(np.isfinite(t))]}: no time (column {header[find('time')]!r})")
    if (back := np.flatnonzero(np.diff(t) < 0)).size:
        k = int(back[0])
        raise ValueError(f"{file}: line {lines[k + 1]}: time goes backwards at sample {k + 1} ({t[k]} s → "
                         f"{t[k + 1]} s, line {lines[k]})")
    warnings: list[str] = []
    x, y = numbers("x"), numbers("y")
    lat, lon = numbers("latitude"), numbers("longitude")
    use_geo = lat is not None and lon is not None and (x is None or y is None or frame is not None)
    if not use_geo and (x is None or y is None):
        raise ValueError(f"{file}: no position: expected {missing('x')} and {missing('y')}, or "
                         f"{missing('latitude')} and {missing('longitude')}; the header has: {', '.join(header)}")
    if use_geo and (bad := np.flatnonzero(~((np.abs(lat) <= 90.0) & (np.abs(lon) <= 180.0)))).size:
        k = int(bad[0])
        raise ValueError(f"{file}: line {lines[k]}: latitude, longitude ({lat[k]}, {lon[k]}) is not a position "
                         f"(finite, within ±90°, ±180°; {bad.size} such row(s))")
    heading = numbers("heading")
    if heading is None and (deg := numbers("heading_deg")) is not None:
        heading = np.radians(deg)
    if heading is not None and (gaps := np.flatnonzero(~np.isfinite(heading))).size:
        warnings.append(f"heading: no value at {_sample_list('line', lines[gaps], t[gaps] - t[0])}: those samples "
                        "have no pose (left out of an evaluation)")
    status_col = find("status")
    fields = dict(steering=numbers("steering"), speed=numbers("speed"),
                  steering_command=numbers("steering_command"),
                  status=None if status_col is None else [r[status_col] if status_col < len(r) else "" for r in body],
                  source=str(file), warnings=warnings, start_time=float(t[0]))
    t = t - t[0]
    if use_geo:
        run = LoggedRun.from_geographic(t, lat, lon, heading, frame=frame, **fields)
    else:
        if heading is None:
            heading = _track_heading(x, y, str(file))
            warnings.append(f"heading: no column {missing('heading')}; taken from the direction of the track "
                            "(forward driving assumed)")
        run = LoggedRun(t, x, y, heading, **fields)
    if fields["steering"] is None:
        run.warnings.append(f"steering: no column {missing('steering')} (NaN; replay needs it)")
    if fields["speed"] is None:
        run.speed = speed_from_track(run.t, run.x, run.y)
        run.warnings.append(f"speed: no column {missing('speed')}; taken along the track")
    return run


def _csv_rows(file: FilePath) -> tuple[list[tuple[int, list[str]]], bool]:
    """(line number, fields) of each row of a CSV log but comment and blank lines (line numbers
    1-based in the file), and whether numbers have a decimal comma. The delimiter is the path
    reader's choice: the first of tab, ``;``, ``,`` in the header row, else white space."""
    with file.open(newline="", encoding="utf-8-sig") as fh:
        kept = [(no, line) for no, line in enumerate(fh, 1) if line.strip() and not line.lstrip().startswith("#")]
    if not kept:
        return [], False
    delimiter = next((d for d in ("\t", ";", ",") if d in kept[0][1]), None)
    if delimiter is None:
        return [(no, line.split()) for no, line in kept], False
    rows, start = [], 0
    reader = csv.reader((line for _, line in kept), delimiter=delimiter)
    for fields in reader:  # a quoted field may span lines: a row is numbered by its first line
        rows.append((kept[start][0], fields))
        start = reader.line_num
    decimal_comma = delimiter == ";" and any("," in f for _, fields in rows[1:6] for f in fields)
    return rows, decimal_comma


# --------------------------------------------------------------------------------------------
# Evaluation
# --------------------------------------------------------------------------------------------


def _track(run: LoggedRun, path: Path, implement: Implement, lost_distance: float,
           indices: Sequence[int] | None = None) -> Iterator[tuple[int, int, Pose, Projection, Projection]]:
    """(step, sample, pose, rear-axle projection, implement projection) for each step (default: each
    sample) whose pose is finite, with one tracker per point following the robot as the
    simulator's do."""
    tracker_o = PathTracker(path, lost_distance)
    tracker_i = PathTracker(path, lost_distance)
    for k, i in enumerate(range(len(run)) if indices is None else indices):
        pose = run.pose(int(i))
        if not (math.isfinite(pose.x) and math.isfinite(pose.y) and math.isfinite(pose.heading)):
            continue
        yield k, int(i), pose, tracker_o.project(pose.x, pose.y, pose.heading), implement_error(tracker_i, pose,
                                                                                               implement)


@dataclass
class Evaluation:
    """A logged run measured against a path, as a simulation is.

    Attributes
    ----------
    run, path, implement: what was evaluated.
    log: the simulator's log columns (``LOG_COLUMNS``, plus ``speed``), one row per sample, NaN
        where the log does not say (actual steering, sideslip, measurement age, the e_I the robot's
        controller saw); ``implement_error`` is the exact e_I of the logged pose.
    metrics: :func:`~offset_tracking.metrics.segment_statistics` of e_I over the implement's foot
        point, over the samples whose foot point lies on the path (``in_metrics``).
    in_metrics: which samples the metrics use (finite pose, implement's foot point within
        [0, length] of the path: the approach and the turn past the end are left out).
    warnings: the reader's, and what the evaluation left out.
    name: a label for tables and figures.
    """

    run: LoggedRun
    path: Path
    implement: Implement
    log: dict[str, np.ndarray]
    metrics: dict[str, dict[str, float]]
    in_metrics: np.ndarray
    warnings: list[str]
    name: str = "log"

    def write_csv(self, file: str | FilePath) -> FilePath:
        """The evaluated log as CSV (the simulator's columns, plus ``speed``); readable by
        :func:`read_log` and :func:`offset_tracking.simulation.read_log`."""
        write_log_csv(self.log, file, [*LOG_COLUMNS, "speed"])
        return FilePath(file)

    def plot(self, file: str | FilePath, title: str | None = None) -> FilePath:
        """The simulator's run figure: e_I along s_I with the segments shaded, and the plan view."""
        from .plotting import plot_run

        m = self.metrics["all"]
        title = title or (f"{self.name}: max |e_I| = {m['max_abs']:.3f} m, median |e_I| = {m['median_abs']:.3f} m "
                          f"({m['n']} samples)")
        return plot_run(self, file, title=title, label=self.name)

    def summary(self) -> dict:
        """JSON-ready: name, source, counts, metrics (m) per segment, warnings."""
        return {"name": self.name, "source": self.run.source, "samples": len(self.run),
                "samples_in_metrics": int(self.in_metrics.sum()), "metrics_m": self.metrics,
                "warnings": self.warnings, "frame": None if self.run.frame is None else self.run.frame.to_dict()}

    def write(self, out: str | FilePath, figure: bool = True) -> list[FilePath]:
        """Write OUT/NAME_evaluated.csv, OUT/NAME_evaluation.json and (``figure``) OUT/NAME_evaluation.png."""
        out = FilePath(out)
        out.mkdir(parents=True, exist_ok=True)
        written = [self.write_csv(out / f"{self.name}_evaluated.csv")]
        summary = out / f"{self.name}_evaluation.json"
        summary.write_text(json.dumps(self.summary(), indent=2), encoding="utf-8")
        written.append(summary)
        if figure:
            written.append(self.plot(out / f"{self.name}_evaluation.png"))
        return written


def evaluate(run: LoggedRun, path: Path, implement: Implement, *, name: str = "log",
             lost_distance: float = math.inf, tolerance: float = 1e-6) -> Evaluation:
    """Measure a logged run against ``path``: the exact implement error e_I (m, left-positive) of
    every logged pose (I projected at its own foot point by a :class:`PathTracker` that follows
    it, as in the simulator) and the simulator's metrics per segment over the implement's foot
    point arc length. Samples whose implement foot point is before the start or past the end of the
    path (by more than ``tolerance``, m) stay in the log but not in the metrics. ``lost_distance``
    (m): a pose farther from the path does not move the trackers' foot points (default: never)."""
    n = len(run)
    log = {c: np.full(n, math.nan) for c in LOG_COLUMNS if c != "status"}
    log["status"] = run.status.copy()
    log.update(t=run.t.copy(), x=run.x.copy(), y=run.y.copy(), heading=run.heading.copy(),
               steering_command=run.steering_command.copy(), steering_measured=run.steering.copy(),
               speed=run.speed.copy())
    for _, i, pose, rear, point in _track(run, path, implement, lost_distance):
        log["s"][i], log["lateral_error"][i], log["heading_error"][i] = rear.s, rear.lateral_error, rear.heading_error
        log["implement_error"][i], log["implement_s"][i] = point.lateral_error, point.s
        log["implement_x"][i], log["implement_y"][i] = implement.position(pose)
    s_i, e_i = log["implement_s"], log["implement_error"]
    finite = np.isfinite(s_i) & np.isfinite(e_i)
    with np.errstate(invalid="ignore"):
        on_path = finite & (s_i >= -tolerance) & (s_i <= path.length + tolerance)
    warnings = list(run.warnings)
    if (n_bad := int(n - finite.sum())):
        warnings.append(f"{n_bad} sample(s) without a finite pose: no e_I")
    if (n_off := int(finite.sum() - on_path.sum())):
        warnings.append(f"{n_off} sample(s) with the implement's foot point before the start or past the end of the "
                        "path: in the log, not in the metrics")
    if not on_path.any():
        warnings.append("no sample has the implement on the path: the metrics are empty (NaN) — is the log in the "
                        "path's frame?")
    metrics = segment_statistics(s_i[on_path], e_i[on_path], path.segments)
    return Evaluation(run, path, implement, log, metrics, on_path, warnings, name)


def evaluate_files(log_file: str | FilePath, path_file: str | FilePath, implement: Implement, *,
                   path_format: str | None = None, topics: Mapping[str, str] | None = None,
                   columns: Mapping[str, str] | None = None, pose_offset: tuple[float, float] | None = None,
                   name: str | None = None) -> Evaluation:
    """:func:`evaluate` from files: the path with :func:`offset_tracking.path_io.load_path` and the
    log with :func:`read_log` in the path's frame. A log in latitude/longitude needs a path with a
    geographic frame (and the reverse is assumed: a log in x/y is taken to be in the path's frame)."""
    from .path_io import load_path

    loaded = load_path(path_file, path_format, frame=None)
    run = read_log(log_file, frame=loaded.frame, topics=topics, columns=columns, pose_offset=pose_offset)
    notes = [f"path: {w}" for w in loaded.warnings]
    if run.frame is not None and loaded.frame is None:
        raise ValueError(f"{log_file} is in latitude/longitude but {path_file} is in local x/y metres with no "
                         "geographic frame: give the path in latitude/longitude, or the log in the path's x/y")
    if run.frame is None and loaded.frame is not None:
        notes.append(f"the log's x/y are taken to be in the path's local frame ({loaded.frame.crs})")
    run.warnings.extend(notes)
    return evaluate(run, loaded.path, implement, name=name or FilePath(log_file).stem)


# --------------------------------------------------------------------------------------------
# Replay
# --------------------------------------------------------------------------------------------


@dataclass
class ReplayResult:
    """What a law would have commanded on a logged run (open loop: the robot did what it did).

    ``log`` has one row per control step (steps without a finite pose are left out): ``t`` (s),
    ``sample`` (index of the logged pose used), ``x``, ``y``, ``heading`` (that pose),
    ``steering_command`` (rad, the law's), ``status``, ``detail``, the errors the law saw
    (``lateral_error``, ``heading_error``, ``implement_error``, ``s``, ``implement_s``), its inputs
    (``steering_measured``, ``speed``, ``measurement_age``), and ``logged_command`` (the run's own
    command at that sample, NaN if none).
    """

    log: dict[str, np.ndarray]
    statuses: dict[str, int]
    law: str
    run: LoggedRun | None = None
    """The logged run replayed (its frame and start time go into a bag)."""

    def write_csv(self, file: str | FilePath) -> FilePath:
        """The replay's log as CSV, one row per control step (columns as in ``log``)."""
        write_log_csv(self.log, file, list(self.log))
        return FilePath(file)

    def write_bag(self, file: str | FilePath, storage: str = "mcap") -> FilePath:
        """The replay as a rosbag2 (:func:`~offset_tracking.rosbag_io.write_bag`), one message per
        control step: the pose used (``/odom``, and ``/fix`` when the log was geographic), the
        logged steering and speed (``/steering/measured``), the law's commands as
        ``AckermannDriveStamped`` (``/cmd_ackermann``) and the errors it saw as ``TrackingError``."""
        from .rosbag_io import write_bag

        run = self.run
        steps = LoggedRun(self.log["t"], self.log["x"], self.log["y"], self.log["heading"],
                          steering=self.log["steering_measured"], speed=self.log["speed"],
                          steering_command=self.log["steering_command"], status=self.log["status"],
                          frame=run.frame if run is not None else None,
                          source=f"replay of {self.law}", start_time=run.start_time if run is not None else 0.0)
        return write_bag(file, steps, errors=self.log, storage=storage)

    def command_difference(self) -> float:
        """max |replayed − logged command| (rad) over the steps where both exist (NaN if none)."""
        d = np.abs(self.log["steering_command"] - self.log["logged_command"])
        d = d[np.isfinite(d)]
        return float(d.max()) if d.size else math.nan


def _controller_for(controller: "Controller | str | LawParams", implement: Implement,
                    geometry: VehicleGeometry | None, params: Mapping[str, Any] | None,
                    actuator: "ActuatorParams | None", control_period: float) -> Controller:
    if isinstance(controller, Controller):
        if controller.implement != implement:
            raise ValueError(f"the controller was built for {controller.implement}, the replay is for {implement}")
        return controller
    if isinstance(controller, str):
        if controller not in LAWS:
            raise ValueError(f"unknown law {controller!r}; known: {', '.join(LAWS)}")
        law_params = default_params(controller, implement)
    else:
        law_params = controller
    if params:
        law_params = type(law_params).model_validate({**law_params.model_dump(), **params})
    if geometry is None:
        raise ValueError("replaying a law by name or parameters needs geometry=VehicleGeometry(wheelbase, "
                         "steering_limit)")
    return make_controller(law_params, geometry, implement, actuator, control_period)


def replay(run: LoggedRun, path: Path, implement: Implement, controller: "Controller | str | LawParams", *,
           geometry: VehicleGeometry | None = None, params: Mapping[str, Any] | None = None,
           actuator: "ActuatorParams | None" = None, period: float | None = None, lost_distance: float = 2.0,
           stale_after: float = math.inf) -> ReplayResult:
    """Run a law open-loop on a logged run: at each control step build the :class:`Observation`
    exactly as :func:`~offset_tracking.simulation.simulate` does (the logged pose projected by
    trackers that follow it, the logged steering angle as δ_m, the logged speed) and record what
    the law commands and its status.

    Parameters
    ----------
    controller: a :class:`Controller` (reset first; built for ``implement``), a law name (with its
        default parameters for this implement, updated by ``params``), or a law's parameters.
    geometry, actuator: the robot a law built here is for (``geometry`` required then; ``actuator``
        is the plant a model-based law believes).
    period: control period (s). None: one step per logged sample, the pose fresh (age 0); a
        number: steps at t_0 + k·period on the latest logged sample at or before each step
        (zero-order hold, as the simulator's latest fix), ``measurement_age`` = step time − sample time.
    lost_distance: m from the path beyond which the law is told it is lost.
    stale_after: s; an older pose is flagged stale to the law.

    A simulated run logged without sensor effects, replayed with the same controller, reproduces the
    simulation's commands: the simulator's controller sees the pose and the encoder at the start of
    each control period, which is what its log records.
    """
    steps = np.median(np.diff(run.t)) if len(run) > 1 else 0.05
    ctrl = _controller_for(controller, implement, geometry, params, actuator, float(period or steps or 0.05))
    ctrl.reset()
    if period is None:
        times = run.t
        indices = np.arange(len(run))
    else:
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period must be > 0 s, got {period}")
        times = run.t[0] + period * np.arange(int(math.floor((run.t[-1] - run.t[0]) / period + 1e-9)) + 1)
        indices = np.searchsorted(run.t, times + 1e-12, side="right") - 1
    keys = ("t", "sample", "x", "y", "heading", "steering_command", "lateral_error", "heading_error",
            "implement_error", "s", "implement_s", "steering_measured", "speed", "measurement_age", "logged_command")
    log: dict[str, list] = {k: [] for k in (*keys, "status", "detail")}
    statuses: collections.Counter[str] = collections.Counter()
    for step, i, pose, rear, point in _track(run, path, implement, lost_distance, indices):
        t = float(times[step])
        age = t - float(run.t[i])
        obs = make_observation(path, rear, point, pose, float(run.steering[i]), float(run.speed[i]), t, age,
                               age > stale_after)
        cmd = ctrl.compute(obs)
        statuses[cmd.status.value] += 1
        for key, value in zip(keys, (t, i, pose.x, pose.y, pose.heading, cmd.steering_angle, rear.lateral_error, rear.heading_error,
                                     point.lateral_error, rear.s, point.s, run.steering[i], run.speed[i], age,
                                     run.steering_command[i])):
            log[key].append(value)
        log["status"].append(cmd.status.value)
        log["detail"].append(cmd.detail)
    out = {k: np.array(v, dtype=object if k in ("status", "detail") else float) for k, v in log.items()}
    out["sample"] = out["sample"].astype(int)
    return ReplayResult(out, dict(statuses), getattr(ctrl, "name", type(ctrl).__name__), run)
