"""Logged runs (a real robot's or the simulator's): the :class:`LoggedRun` type and its readers
(CSV here, rosbag2 in :mod:`.rosbag`); evaluating a run against a path and replaying a law on it
are :mod:`offset_tracking.field.evaluate` and :mod:`offset_tracking.field.replay`.

Frames and units (``docs/conventions.md``): a :class:`LoggedRun` holds the pose of the rear-axle
centre O in the path's local frame (x east, y north, m; heading rad counter-clockwise from +x),
the measured steering angle (rad, left-positive) and the speed (m/s at O), one row per pose
sample, times in seconds from the first sample.

Reading (:func:`read_log`)
--------------------------
*CSV* (``.csv``, ``.txt``): one header row (``#`` comment lines and blank lines are skipped),
separated by tabs, ``;`` or ``,`` (the first of them found in the header row; none: white space),
as :func:`offset_tracking.io.paths.load_path` reads a path; with ``;`` a decimal comma is read too.
Columns are found by name, case-insensitive; the first name present in each list is used (the
position names include the path reader's, ``io.paths.CSV_POSITION_COLUMNS``):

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
hitch angle         ``hitch_angle``, ``hitch_angle_measured`` (a towed implement's ψ)       rad
shift               ``shift_position``, ``shift_measured``, ``shift`` (a side-shift's σ)    m
==================  ====================================================================  ======

The simulator's own log (``offset-tracking simulate``) is read as is: its ``steering_measured``
(what the controller saw) is the steering, its ``x, y, heading`` the pose. ``columns={"x":
"my_x", ...}`` overrides any role. When both x/y and latitude/longitude are present, x/y are used
unless a ``frame`` is given. Latitude/longitude are converted with ``frame`` (a
:class:`~offset_tracking.geometry.geo.LocalFrame`; default: an ``"enu"`` frame around the first fix —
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
the ``rosbags`` library, see :func:`offset_tracking.io.rosbag.read_bag` for the topics and types.

``pose_offset=(a_x, a_y)`` says the logged position is that of a point other than O, at
(a_x, a_y) in the robot frame (m) — a GNSS antenna, a ``base_link`` at the robot's centre — and
moves it to O.
"""

from __future__ import annotations

import math
from pathlib import Path as FilePath
from typing import Mapping

import numpy as np

from ..geometry.geo import LocalFrame
from .paths import CSV_POSITION_COLUMNS
from .rosbag import read_bag
from .run import LoggedRun, sample_list, speed_from_track, track_heading
from .tables import read_text, split_delimited

__all__ = ["read_log", "CSV_COLUMNS", "BAG_SUFFIXES"]


def _and_path_names(own: tuple[str, ...], path_role: str) -> tuple[str, ...]:
    """``own`` names, then the path reader's names for the same column that are not among them,
    except one-letter names (``e``, ``n``: in a log they are too often something else, an error or
    a count, and would be taken for a position)."""
    return own + tuple(name for name in CSV_POSITION_COLUMNS[path_role] if name not in own and len(name) > 1)


#: CSV column names per role, in order of preference (lower case); the position names include
#: the path reader's (:func:`offset_tracking.io.paths.load_path`).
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
    "hitch_angle": ("hitch_angle", "hitch_angle_measured"),
    "shift": ("shift_position", "shift_measured", "shift"),
}

#: File suffixes read as rosbag2.
BAG_SUFFIXES = (".db3", ".mcap")


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------


def read_log(file: str | FilePath, *, frame: LocalFrame | None = None, topics: Mapping[str, str] | None = None,
             columns: Mapping[str, str] | None = None, pose_offset: tuple[float, float] | None = None,
             max_gap: float = 1.0) -> LoggedRun:
    """Read a logged run from a CSV file or a rosbag2 (see the module docstring).

    Parameters
    ----------
    file : str or pathlib.Path
        A ``.csv`` file, a rosbag2 folder, or a ``.db3`` / ``.mcap`` file of one.
    frame : LocalFrame, optional
        The local frame latitude/longitude are converted with (give the path's).
    topics : mapping of str to str, optional
        For a bag, role → topic (roles ``pose``, ``heading``, ``steering``, ``speed``,
        ``command``) instead of the automatic choice.
    columns : mapping of str to str, optional
        For a CSV, role → column name (roles of :data:`CSV_COLUMNS`).
    pose_offset : tuple of float, optional
        (a_x, a_y) (m, robot frame: a_x forward, a_y left) of the logged point, moved to the rear
        axle.
    max_gap : float, default 1.0
        s; a signal merged onto the pose times is not interpolated over longer gaps (for a bag).

    Returns
    -------
    LoggedRun
        The pose of O (local frame: x east, y north, m; heading rad counter-clockwise from +x), the
        steering angle (rad), the speed (m/s), and the logged commands and statuses when present.

    Raises
    ------
    FileNotFoundError
        When ``file`` does not exist.
    ValueError
        When the log cannot be used (an unknown role, column or topic, no time or position, a value
        that is not a number, time going backwards, ...; the message says where).
    """
    file = FilePath(file)
    if not file.exists():
        raise FileNotFoundError(f"log {file} does not exist")
    if file.is_dir() or file.suffix.lower() in BAG_SUFFIXES:
        run = read_bag(file, frame=frame, topics=topics, max_gap=max_gap)
    else:
        run = _read_csv(file, frame, columns or {})
    if pose_offset is not None and tuple(pose_offset) != (0.0, 0.0):
        run = run.moved_to_rear_axle(pose_offset)
    return run


def _read_csv(file: FilePath, frame: LocalFrame | None, overrides: Mapping[str, str]) -> LoggedRun:
    unknown = set(overrides) - set(CSV_COLUMNS)
    if unknown:
        raise ValueError(f"columns: unknown role(s) {sorted(unknown)}; roles are {', '.join(CSV_COLUMNS)}")
    table = split_delimited(read_text(file))
    rows, decimal_comma = table.rows, table.decimal_comma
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
        warnings.append(f"heading: no value at {sample_list('line', lines[gaps], t[gaps] - t[0])}: those samples "
                        "have no pose (left out of an evaluation)")
    status_col = find("status")
    fields = dict(steering=numbers("steering"), speed=numbers("speed"),
                  steering_command=numbers("steering_command"),
                  status=None if status_col is None else [r[status_col] if status_col < len(r) else "" for r in body],
                  source=str(file), warnings=warnings, start_time=float(t[0]),
                  hitch_angle=numbers("hitch_angle"), shift=numbers("shift"))
    t = t - t[0]
    if use_geo:
        run = LoggedRun.from_geographic(t, lat, lon, heading, frame=frame, **fields)
    else:
        if heading is None:
            heading = track_heading(x, y, str(file))
            warnings.append(f"heading: no column {missing('heading')}; taken from the direction of the track "
                            "(forward driving assumed)")
        run = LoggedRun(t, x, y, heading, **fields)
    if fields["steering"] is None:
        run.warnings.append(f"steering: no column {missing('steering')} (NaN; replay needs it)")
    if fields["speed"] is None:
        run.speed = speed_from_track(run.t, run.x, run.y)
        run.warnings.append(f"speed: no column {missing('speed')}; taken along the track")
    return run
