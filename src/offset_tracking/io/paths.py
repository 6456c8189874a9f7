"""Reference paths from files: CSV, NMEA 0183 logs, GeoJSON, Fields2Cover paths, ROS 2 bags.

:func:`load_path` reads a file, projects geographic coordinates into a :class:`~.geo.LocalFrame`
(x east, y north, metres; ``docs/conventions.md``), repairs the points (:func:`clean_points`) and
fits a :class:`~.path.Path` with :meth:`~.path.Path.from_points`. Every problem found in the data
is reported with where it is (line or index and local x, y) both as a :class:`PathDataWarning`
and in :attr:`LoadedPath.warnings`; a file that cannot be used raises :class:`PathFormatError`
naming the file, the line and the problem.

Formats (``format=`` or guessed from the extension, then the content):

``csv``
    Delimiter ``,``, ``;`` or tab; ``#`` comment lines. With a header naming ``lat``/``latitude``
    and ``lon``/``lng``/``long``/``longitude`` (degrees WGS84; optional ``alt``/``altitude``/
    ``height``/``ele`` in m, ``t``/``time``/``timestamp`` in s) the points are geographic; with a
    header naming ``x`` and ``y`` (or ``east``/``north``, ``easting``/``northing``) or no header at
    all (the first two columns) they are local metres. ``;``-separated files may use a decimal comma.
``nmea``
    NMEA 0183 logs (any talker: GP, GN, GL, ...), parsed with pynmea2. Positions come from GGA
    (fix quality 0 ignored), or from RMC (status ``A``) when the log has no GGA; headings from HDT
    (true, converted to the local frame with the grid convergence), speeds from VTG or RMC
    (knots → m/s). The HDT/VTG/RMC sentences between two positions belong to the first of them.
    Lines may carry a prefix before ``$`` (a logger's timestamp). Checksum errors and unparsable
    lines are skipped and counted (the first few named by line).
``geojson``
    RFC 7946: a LineString, a MultiLineString of one line, or a Feature / FeatureCollection holding
    exactly one such line (``feature=`` picks one when there are several); coordinates are
    ``[lon, lat(, alt)]``.
``fields2cover``
    Fields2Cover's ``Path::saveToFile`` text: one state per line ``x y z angle velocity len dir
    type`` (x, y, z in m, local; angle rad; velocity m/s; len m travelled from this state's point
    along ``angle``; dir 1 forward / −1 backward, which is refused: a reference path is followed
    forward only; type 1 swath, 2 turn, 3 headland swath), or the
    older 7-column ``x y angle velocity duration dir type``. Each state is densified along its
    straight ``len``; runs of one type become named segments ``swath1``, ``turn1``, ``headland1``...
``rosbag``
    A ROS 2 bag (sqlite3 ``.db3`` or MCAP folder, or the storage file itself) read with rosbags:
    the last ``nav_msgs/msg/Path`` on ``topic`` (or on the only Path topic); pose x, y are local
    metres, the header's ``frame_id`` is kept in :attr:`LoadedPath.metadata`.

Defaults of ``noise`` (m, σ per axis, see :meth:`~.path.Path.from_points`): 0.015 (RTK GNSS) for
recordings (csv, nmea, rosbag), 0.005 for planned paths (geojson, fields2cover), which keeps the
fitted path within millimetres of the vertices while still smoothing their discretisation.

A fitted path written by :func:`save_path_csv` or :func:`save_path_geojson` reads back as it was:
its stored frame (unless ``frame=`` is given), its named segments, and by default no second
smoothing or cleaning (``noise`` 0: the samples are interpolated).
"""

from __future__ import annotations

import csv
import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Iterable, Literal, Sequence

import numpy as np

from ..geometry.geo import LocalFrame, first_bad_geographic
from ..geometry.path import Path, Segment
from .ros_messages import yaw_from_quaternion
from .rosbag import open_bag
from .tables import read_text, split_delimited

__all__ = [
    "FORMATS",
    "PathFormatError",
    "PathDataError",
    "PathDataWarning",
    "LoadedPath",
    "load_path",
    "clean_points",
    "guess_format",
    "save_path_geojson",
    "save_path_csv",
    "CSV_POSITION_COLUMNS",
    "DEFAULT_NOISE",
]

FORMATS = ("csv", "nmea", "geojson", "fields2cover", "rosbag")
DEFAULT_NOISE = {"csv": 0.015, "nmea": 0.015, "rosbag": 0.015, "geojson": 0.005, "fields2cover": 0.005}
_MAX_WARNINGS_PER_KIND = 10
_REVERSAL_WINDOW = 5000  # points searched for the end of a reversal
_MIN_STOP_POINTS = 3  # fewer points within min_step are slow motion or noise: dropped without a warning
_KNOT_TO_MS = 1852.0 / 3600.0
_F2C_TYPES = {1: "swath", 2: "turn", 3: "headland"}


class PathFormatError(ValueError):
    """A path file that cannot be used; the message names the file, the line and the problem."""


class PathDataError(ValueError):
    """Points that cannot make a path (a gap beyond ``max_gap``, too few points left)."""


class PathDataWarning(UserWarning):
    """A repaired problem in recorded points (stop, duplicate, reversal, gap); says where."""


@dataclass
class LoadedPath:
    """The result of :func:`load_path`.

    Attributes
    ----------
    path: the fitted path (local frame, m).
    frame: the local frame geographic input was projected into; None for local x/y input.
    points: the cleaned local points (m), shape (n, 2), that the path was fitted to.
    warnings: every repair and skipped input, each saying where.
    source: the file read.
    format: one of :data:`FORMATS`.
    altitude, heading, speed, time: per cleaned point when the file has them, else None —
        altitude m (ellipsoidal or above MSL as the file gives it), heading rad CCW from +x in the
        local frame, speed m/s, time s (as in the file: seconds of the day for NMEA).
    metadata: format-specific details (ROS frame_id and topic, NMEA sentence counts, ...).
    """

    path: Path
    frame: LocalFrame | None
    points: np.ndarray
    warnings: list[str]
    source: str
    format: str
    altitude: np.ndarray | None = None
    heading: np.ndarray | None = None
    speed: np.ndarray | None = None
    time: np.ndarray | None = None
    metadata: dict = field(default_factory=dict)


@dataclass
class _Raw:
    """What a reader returns: points (local m, or lat/lon degrees if ``geographic``) and extras."""

    coords: np.ndarray  # (n, 2): x, y (m) or lat, lon (deg)
    where: list[str]  # per point, e.g. "line 12"
    geographic: bool
    extras: dict[str, np.ndarray] = field(default_factory=dict)  # altitude, true_heading_deg, speed, time
    warnings: list[str] = field(default_factory=list)
    metadata: dict = field(default_factory=dict)
    types: list[str] | None = None  # per point: segment type (fields2cover)
    labels: list[str] | None = None  # per point: the name of its segment, "" for none (our CSV)
    segments: list[Segment] = field(default_factory=list)  # stored segments, arc length of the file's path
    length: float | None = None  # the arc length (m) of the path the file holds, when it says
    frame: LocalFrame | None = None  # the frame the file says its coordinates came from
    fitted: bool = False  # a fitted path written by save_path_csv / save_path_geojson


# --------------------------------------------------------------------------------------------
# Cleaning
# --------------------------------------------------------------------------------------------


def clean_points(
    points: np.ndarray | Sequence[Sequence[float]],
    times: np.ndarray | Sequence[float] | None = None,
    *,
    where: Sequence[str] | None = None,
    min_step: float = 0.05,
    reversal_angle: float = 120.0,
    max_reversal: float = 10.0,
    max_turn: float = 150.0,
    gap_factor: float = 10.0,
    min_gap: float = 2.0,
    max_gap: float = 500.0,
    return_index: bool = False,
):
    """Repair recorded points (local x, y in m, in order of travel) before fitting a path.

    - **Duplicates and stops**: a point closer than ``min_step`` (m) to the last kept point is
      dropped (the robot standing still, or a repeated fix). Runs of 3 or more such points are
      reported as stops, exact repeats as duplicates; one or two (slow motion, or noise on a short
      step) are dropped without a warning.
    - **Reversals**: a step more than ``reversal_angle`` (degrees) away from the previous travel
      direction starts a backed-up stretch. *Choice*: the points are dropped until the robot has
      come forward past the point where it started backing up (by ``min_step`` along the old
      direction): the path keeps the forward pass over that ground. When it does not come forward
      again within ``max_reversal`` m of backing up, the points are kept (a sharp corner of a
      drawn polyline) and a warning says so — unless the turn exceeds ``max_turn`` (degrees):
      then the path doubles back on itself (a fitted path would have a cusp there, which no
      forward path follower can follow) and :class:`PathDataError` is raised, naming the point.
      *Choice*: such a path is refused rather than split into its forward passes, because a
      run follows one forward path (reversing is ``invalid_input`` for every law); split the
      file into its passes (the message says where) and run each.
    - **Gaps**: a step longer than ``gap_factor`` × the median step and than ``min_gap`` (m) is
      reported (the spline bridges it); one longer than ``max_gap`` raises :class:`PathDataError`.
    - With ``times`` (s), a pause between fixes longer than ``gap_factor`` × the median interval
      (and > 1 s) is reported as lost fixes.

    ``where`` names each input point in the messages (e.g. ``"line 12"``; default ``"index i"``).
    Returns ``(points, warnings)`` — the kept points (array (m, 2)) and the messages, each also
    emitted as a :class:`PathDataWarning` — and, with ``return_index=True``, the indices kept.
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points must have shape (n, 2), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(pts), axis=1))[0])
        raise ValueError(f"points must be finite; {_where(where, bad)} is {pts[bad].tolist()}")
    n = len(pts)
    t = None if times is None else np.asarray(times, dtype=float)
    if t is not None and t.shape != (n,):
        raise ValueError(f"times must have one value per point ({n}), got shape {t.shape}")

    def at(i: int) -> str:
        return f"{_where(where, i)} ({pts[i, 0]:.3f}, {pts[i, 1]:.3f})"

    messages: dict[str, list[str]] = {"duplicate": [], "stop": [], "reversal": [], "corner": [],
                                      "gap": [], "time": []}
    if n == 0:
        return (pts, [], np.zeros(0, int)) if return_index else (pts, [])
    steps = np.hypot(*np.diff(pts, axis=0).T)
    moving = steps[steps >= min_step]
    median = float(np.median(moving)) if len(moving) else 0.0
    cos_rev = math.cos(math.radians(reversal_angle))
    med_dt = 0.0
    if t is not None and n > 2:
        dts = np.diff(t)
        med_dt = float(np.median(dts[dts > 0])) if np.any(dts > 0) else 0.0
    jitter: list[int] = []

    keep = [0]
    direction: np.ndarray | None = None
    duplicates: list[int] = []
    i = 1
    while i < n:
        last = pts[keep[-1]]
        v = pts[i] - last
        dist = math.hypot(v[0], v[1])
        if dist < min_step:  # a stop (a run of points within min_step of the last kept one)
            j = i
            while j < n and math.hypot(*(pts[j] - last)) < min_step:
                if math.hypot(*(pts[j] - pts[j - 1])) <= 1e-9:
                    duplicates.append(j)
                j += 1
            run = j - i
            exact = sum(1 for k in duplicates if i <= k < j)
            if run - exact >= _MIN_STOP_POINTS:  # not only exact repeats: the robot stood (or crept)
                dur = f", {t[j - 1] - t[keep[-1]]:.1f} s" if t is not None else ""
                messages["stop"].append(f"stop at {at(keep[-1])}: {run} point(s) within {min_step} m "
                                        f"dropped ({_where(where, i)}–{_where(where, j - 1)}{dur})")
            i = j
            continue
        if direction is not None and float(v @ direction) / dist < cos_rev:
            # Backing up: look for the first point ahead of `last` along the old direction.
            ahead = (pts[i:i + _REVERSAL_WINDOW] - last) @ direction
            forward = np.flatnonzero(ahead >= min_step)
            j = i + int(forward[0]) if len(forward) else n
            depth = float(np.max(-ahead[:j - i]))
            if j < n and depth < 2.0 * min_step:  # position noise of a (nearly) stopped robot
                jitter.append(i)
                i = j
                continue
            if j < n and depth <= max_reversal:
                messages["reversal"].append(
                    f"reversal at {at(keep[-1])}: the robot backed up {depth:.2f} m; {j - i} point(s) "
                    f"dropped ({_where(where, i)}–{_where(where, j - 1)}) until it came forward again")
                i = j
                continue
            turn = math.degrees(math.acos(max(-1.0, min(1.0, float(v @ direction) / dist))))
            if turn > max_turn:
                raise PathDataError(
                    f"the path doubles back at {at(keep[-1])}: a turn of {turn:.0f}° (more than {max_turn:g}°) that "
                    f"does not come forward again within {max_reversal:g} m; a path is followed forward only: split "
                    f"the points into their forward passes there ({_where(where, i)} starts the next one)")
            messages["corner"].append(
                f"sharp turn of {turn:.0f}° at {at(keep[-1])}: kept (the points do not come back forward "
                f"within {max_reversal} m, so this is not a reversal); the fitted path rounds it")
        if median > 0 and dist > gap_factor * median and dist > min_gap:
            if dist > max_gap:
                raise PathDataError(f"gap of {dist:.1f} m between {at(keep[-1])} and {at(i)}, more than "
                                    f"max_gap = {max_gap} m: these are not one path")
            messages["gap"].append(f"gap of {dist:.2f} m (median step {median:.3f} m) from {at(keep[-1])} "
                                   f"to {at(i)}: bridged by the spline")
        if med_dt > 0:
            dt = t[i] - t[i - 1]
            if dt > gap_factor * med_dt and dt > 1.0:
                messages["time"].append(f"{dt:.1f} s without a fix before {at(i)} (median interval "
                                        f"{med_dt:.2f} s)")
        direction = v / dist
        keep.append(i)
        i += 1
    if jitter:
        messages["stop"].append(f"{len(jitter)} small backward step(s) (< {2 * min_step:g} m: position noise "
                                f"at a stop or at low speed) dropped (first at {at(jitter[0])})")
    if duplicates:
        messages["duplicate"].append(f"{len(duplicates)} exact repeat(s) of the previous point dropped "
                                     f"(first at {at(duplicates[0])})")
    out: list[str] = []
    for kind, items in messages.items():
        out.extend(items[:_MAX_WARNINGS_PER_KIND])
        if len(items) > _MAX_WARNINGS_PER_KIND:
            out.append(f"... and {len(items) - _MAX_WARNINGS_PER_KIND} more {kind} warning(s)")
    for message in out:
        warnings.warn(message, PathDataWarning, stacklevel=2)
    index = np.asarray(keep, dtype=int)
    return (pts[index], out, index) if return_index else (pts[index], out)


def _where(where: Sequence[str] | None, i: int) -> str:
    return where[i] if where is not None else f"index {i}"


# --------------------------------------------------------------------------------------------
# Format detection
# --------------------------------------------------------------------------------------------

_EXTENSIONS = {".csv": "csv", ".tsv": "csv", ".nmea": "nmea", ".nma": "nmea", ".gps": "nmea",
               ".geojson": "geojson", ".json": "geojson", ".db3": "rosbag", ".mcap": "rosbag"}


def guess_format(file: str | FilePath) -> str:
    """The format of ``file`` from its extension, else from its first lines (see :data:`FORMATS`)."""
    file = FilePath(file)
    if file.is_dir():
        if (file / "metadata.yaml").exists() or any(file.glob("*.db3")) or any(file.glob("*.mcap")):
            return "rosbag"
        raise PathFormatError(f"{file}: a folder, but not a ROS 2 bag (no metadata.yaml, .db3 or .mcap)")
    if file.suffix.lower() in _EXTENSIONS:
        return _EXTENSIONS[file.suffix.lower()]
    head = _read_text(file, strict=False)[:20000]  # the reader of the format decides on the encoding
    lines = [ln.strip() for ln in head.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise PathFormatError(f"{file}: empty (no data lines)")
    if head.lstrip().startswith("{"):
        return "geojson"
    if sum("$" in ln and ("GGA" in ln or "RMC" in ln) for ln in lines[:200]):
        return "nmea"
    if all(len(ln.split()) in (7, 8) and _all_numbers(ln.split()) for ln in lines[:20]):
        return "fields2cover"
    if any(d in lines[0] for d in ",;\t") or len(lines[0].split()) <= 4:
        return "csv"
    raise PathFormatError(f"{file}: cannot tell the format from the name or the content; give format= "
                          f"one of {', '.join(FORMATS)}")


def _all_numbers(tokens: Iterable[str]) -> bool:
    try:
        for tok in tokens:
            float(tok)
    except ValueError:
        return False
    return True


def _read_text(file: FilePath, strict: bool = True) -> str:
    return read_text(file, PathFormatError, strict)


# --------------------------------------------------------------------------------------------
# Readers
# --------------------------------------------------------------------------------------------

#: Column names of a path CSV per role, in order of preference (lower case).
CSV_POSITION_COLUMNS = {
    "lat": ("lat", "latitude", "lat_deg"),
    "lon": ("lon", "lng", "long", "longitude", "lon_deg"),
    "alt": ("alt", "altitude", "height", "h", "ele", "elevation", "z"),
    "x": ("x", "east", "easting", "e"),
    "y": ("y", "north", "northing", "n"),
    "time": ("t", "time", "timestamp", "stamp", "time_s"),
}


def _read_csv(file: FilePath, **_: object) -> _Raw:
    text = _read_text(file)
    table = split_delimited(text)
    split, decimal_comma = table.rows, table.decimal_comma
    if not split:
        raise PathFormatError(f"{file}: empty (no data lines)")
    header = [tok.strip().lower() for tok in split[0][1]]
    has_header = not _all_numbers(tok.replace(",", ".") if decimal_comma else tok for tok in header)
    if has_header:
        found = {key: next((header.index(name) for name in names if name in header), None)
                 for key, names in CSV_POSITION_COLUMNS.items()}
        body = split[1:]
        if found["lat"] is not None and found["lon"] is not None:
            cols, geographic = {"lat": found["lat"], "lon": found["lon"]}, True
        elif found["x"] is not None and found["y"] is not None:
            cols, geographic = {"x": found["x"], "y": found["y"]}, False
        else:
            raise PathFormatError(f"{file}: line {split[0][0]}: the header {split[0][1]} names neither lat/lon "
                                  "(lat, latitude / lon, lng, longitude) nor x/y columns")
        for extra in ("alt", "time"):
            if found[extra] is not None and (extra != "alt" or geographic):
                cols[extra] = found[extra]
    else:
        body = split
        cols, geographic = {"x": 0, "y": 1}, False
    if not body:
        raise PathFormatError(f"{file}: a header but no data lines")
    # A path written by save_path_csv: its frame comment, its segment column, s and curvature columns.
    fitted = has_header and "s" in header and "curvature" in header
    labels = None
    if has_header and "segment" in header:
        c = header.index("segment")
        labels = [toks[c].strip() if c < len(toks) else "" for _, toks in body]
    stored_frame = _csv_frame(file, text) if geographic else None
    values = {key: np.empty(len(body)) for key in cols}
    for r, (no, toks) in enumerate(body):
        for key, c in cols.items():
            if c >= len(toks):
                raise PathFormatError(f"{file}: line {no}: {len(toks)} column(s), column {c + 1} ({key}) missing")
            tok = toks[c].strip()
            try:
                values[key][r] = float(tok.replace(",", ".") if decimal_comma else tok)
            except ValueError:
                raise PathFormatError(f"{file}: line {no}: column {c + 1} ({key}): not a number: {tok!r}") from None
            if not math.isfinite(values[key][r]):
                raise PathFormatError(f"{file}: line {no}: column {c + 1} ({key}): not finite: {tok!r}")
    where = [f"line {no}" for no, _ in body]
    if geographic:
        _check_lat_lon(file, values["lat"], values["lon"], where)
        coords = np.column_stack([values["lat"], values["lon"]])
    else:
        coords = np.column_stack([values["x"], values["y"]])
    extras = {("altitude" if k == "alt" else k): v for k, v in values.items() if k in ("alt", "time")}
    return _Raw(coords, where, geographic, extras, labels=labels, frame=stored_frame, fitted=fitted)


def _csv_frame(file: FilePath, text: str) -> LocalFrame | None:
    """The frame of a ``# frame: {...}`` comment line (written by :func:`save_path_csv`), if any."""
    for no, line in enumerate(text.splitlines(), start=1):
        comment = line.strip()
        if not comment.startswith("#"):
            continue
        comment = comment[1:].strip()
        if comment.startswith("frame:"):
            return _frame_from(file, f"line {no}", comment[len("frame:"):].strip())
    return None


def _frame_from(file: FilePath, where: str, value: object) -> LocalFrame:
    """A stored LocalFrame (a dict, or its JSON text), else a PathFormatError saying where."""
    try:
        return LocalFrame.from_dict(json.loads(value) if isinstance(value, str) else value)
    except (ValueError, TypeError) as exc:  # json.JSONDecodeError is a ValueError too
        raise PathFormatError(f"{file}: {where}: the stored frame is not a LocalFrame "
                              f"{{crs, origin_x, origin_y}}: {exc}") from None


def _check_lat_lon(file: FilePath, lat: np.ndarray, lon: np.ndarray, where: Sequence[str]) -> None:
    bad = first_bad_geographic(lat, lon)
    if bad is not None:
        more = f" ({bad.count} bad positions)" if bad.count > 1 else ""
        raise PathFormatError(f"{file}: {where[bad.index]}: {bad.reason}{more}")


def _read_nmea(file: FilePath, **_: object) -> _Raw:
    import pynmea2

    text = _read_text(file, strict=False)  # a garbled line is skipped and counted, as any unparsable one
    gga: list[tuple] = []  # (line, lat, lon, alt, time)
    rmc: list[tuple] = []
    # Heading / speed sentences, attached to the position that precedes them (index into gga or rmc).
    heading_gga: dict[int, float] = {}
    heading_rmc: dict[int, float] = {}
    speed_gga: dict[int, float] = {}
    speed_rmc: dict[int, float] = {}
    bad_checksum: list[int] = []
    unparsable: list[int] = []
    no_fix = 0
    counts: dict[str, int] = {}
    for no, line in enumerate(text.splitlines(), start=1):
        start = line.find("$")
        if start < 0:
            if line.strip() and not line.lstrip().startswith("#"):
                unparsable.append(no)
            continue
        try:
            msg = pynmea2.parse(line[start:].strip())
        except pynmea2.ChecksumError:
            bad_checksum.append(no)
            continue
        except pynmea2.SentenceTypeError:  # a sentence type pynmea2 does not know: not an error
            counts["unknown"] = counts.get("unknown", 0) + 1
            continue
        except (pynmea2.ParseError, ValueError):
            unparsable.append(no)
            continue
        kind = type(msg).__name__
        counts[kind] = counts.get(kind, 0) + 1
        try:
            if kind == "GGA":
                if not msg.gps_qual:
                    no_fix += 1
                    continue
                alt = float(msg.altitude) if msg.altitude not in (None, "") else math.nan
                gga.append((no, msg.latitude, msg.longitude, alt, _seconds(msg.timestamp)))
            elif kind == "RMC":
                if msg.status != "A":
                    no_fix += 1
                    continue
                rmc.append((no, msg.latitude, msg.longitude, math.nan, _seconds(msg.timestamp)))
                if msg.spd_over_grnd not in (None, ""):
                    if gga:
                        speed_gga.setdefault(len(gga) - 1, float(msg.spd_over_grnd) * _KNOT_TO_MS)
                    speed_rmc[len(rmc) - 1] = float(msg.spd_over_grnd) * _KNOT_TO_MS
            elif kind == "HDT" and msg.heading not in (None, ""):
                heading = float(msg.heading)
                if gga:
                    heading_gga[len(gga) - 1] = heading
                if rmc:
                    heading_rmc[len(rmc) - 1] = heading
            elif kind == "VTG" and msg.spd_over_grnd_kmph not in (None, ""):
                speed = float(msg.spd_over_grnd_kmph) / 3.6
                if gga:
                    speed_gga[len(gga) - 1] = speed
                if rmc:
                    speed_rmc[len(rmc) - 1] = speed
        except (ValueError, TypeError, AttributeError):  # a field that is not a number
            unparsable.append(no)
            counts[kind] -= 1
    notes = []
    for label, lines in (("checksum error(s)", bad_checksum), ("unparsable line(s)", unparsable)):
        if lines:
            shown = ", ".join(map(str, lines[:5])) + (", ..." if len(lines) > 5 else "")
            notes.append(f"{file}: {len(lines)} {label} skipped (line {shown})")
    if no_fix:
        notes.append(f"{file}: {no_fix} position sentence(s) without a fix (GGA quality 0 / RMC status V) ignored")
    positions, headings, speeds, source = (gga, heading_gga, speed_gga, "GGA") if gga else \
        (rmc, heading_rmc, speed_rmc, "RMC")
    if not positions:
        problem = "no GGA or RMC sentence with a fix"
        if bad_checksum or unparsable:
            problem += f" ({len(bad_checksum)} checksum error(s), {len(unparsable)} unparsable line(s))"
        raise PathFormatError(f"{file}: {problem}")
    arr = np.array([p[1:] for p in positions], dtype=float)
    where = [f"line {p[0]}" for p in positions]
    _check_lat_lon(file, arr[:, 0], arr[:, 1], where)
    extras: dict[str, np.ndarray] = {}
    if not np.all(np.isnan(arr[:, 2])):
        extras["altitude"] = arr[:, 2]
    if not np.all(np.isnan(arr[:, 3])):
        extras["time"] = _unwrap_day(arr[:, 3])
    if headings:
        extras["true_heading_deg"] = np.array([headings.get(i, math.nan) for i in range(len(positions))])
    if speeds:
        extras["speed"] = np.array([speeds.get(i, math.nan) for i in range(len(positions))])
    meta = {"positions_from": source, "sentences": counts, "checksum_errors": len(bad_checksum),
            "unparsable_lines": len(unparsable), "no_fix": no_fix}
    return _Raw(arr[:, :2], where, True, extras, notes, meta)


def _seconds(stamp) -> float:
    if stamp is None:
        return math.nan
    return stamp.hour * 3600.0 + stamp.minute * 60.0 + stamp.second + stamp.microsecond * 1e-6


def _unwrap_day(t: np.ndarray) -> np.ndarray:
    """Seconds of the day made increasing across midnight. Missing times (NaN) stay NaN and are
    skipped: a midnight crossing is a backward jump of more than 12 h between finite times."""
    out = t.copy()
    ok = np.flatnonzero(np.isfinite(t))
    if len(ok) > 1:
        jumps = np.diff(t[ok]) < -43200.0
        out[ok[1:]] += 86400.0 * np.cumsum(jumps)
    return out


def _read_geojson(file: FilePath, feature: int | None = None, **_: object) -> _Raw:
    try:
        doc = json.loads(_read_text(file))
    except json.JSONDecodeError as exc:
        raise PathFormatError(f"{file}: line {exc.lineno}: not valid JSON: {exc.msg}") from None
    crs = doc.get("crs") if isinstance(doc, dict) else None
    if crs and "CRS84" not in json.dumps(crs) and "4326" not in json.dumps(crs):
        raise PathFormatError(f"{file}: crs {json.dumps(crs)} is not WGS84 lon/lat (RFC 7946 requires it)")
    lines: list[tuple[str, list, dict]] = []  # (label, coordinates, the feature's properties)

    def collect(geom: dict, label: str, props: object = None) -> None:
        if not isinstance(geom, dict):
            return
        props = props if isinstance(props, dict) else {}
        kind = geom.get("type")
        if kind == "LineString":
            lines.append((label, geom.get("coordinates"), props))
        elif kind == "MultiLineString":
            for k, part in enumerate(geom.get("coordinates") or []):
                lines.append((f"{label} part {k}", part, props))
        elif kind == "GeometryCollection":
            for k, sub in enumerate(geom.get("geometries") or []):
                collect(sub, f"{label} geometry {k}", props)

    if not isinstance(doc, dict) or "type" not in doc:
        raise PathFormatError(f"{file}: not a GeoJSON object (no 'type')")
    if doc["type"] == "FeatureCollection":
        for k, feat in enumerate(doc.get("features") or []):
            collect((feat or {}).get("geometry"), f"feature {k}", (feat or {}).get("properties"))
    elif doc["type"] == "Feature":
        collect(doc.get("geometry"), "the feature", doc.get("properties"))
    else:
        collect(doc, "the geometry")
    if not lines:
        raise PathFormatError(f"{file}: no LineString or MultiLineString in this GeoJSON ({doc['type']})")
    if feature is None and len(lines) > 1:
        raise PathFormatError(f"{file}: {len(lines)} line strings ({', '.join(ln[0] for ln in lines[:6])}); "
                              "give feature= the index of the one to use")
    if feature is not None and not 0 <= feature < len(lines):
        raise PathFormatError(f"{file}: feature={feature}, but there are {len(lines)} line string(s)")
    label, coords, props = lines[feature or 0]
    if not isinstance(coords, list):
        raise PathFormatError(f"{file}: {label}: 'coordinates' is not a list")
    lon, lat, alt = [], [], []
    for k, c in enumerate(coords):
        if not (isinstance(c, list) and 2 <= len(c) <= 4
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in c)):
            raise PathFormatError(f"{file}: {label}, position {k}: expected [lon, lat(, alt)], got {c!r}")
        lon.append(float(c[0]))
        lat.append(float(c[1]))
        alt.append(float(c[2]) if len(c) > 2 else math.nan)
    where = [f"{label} position {k}" for k in range(len(coords))]
    lat_a, lon_a, alt_a = np.array(lat), np.array(lon), np.array(alt)
    _check_lat_lon(file, lat_a, lon_a, where)
    extras = {} if np.all(np.isnan(alt_a)) else {"altitude": alt_a}
    raw = _Raw(np.column_stack([lat_a, lon_a]).reshape(-1, 2), where, True, extras, metadata={"line": label})
    _read_geojson_properties(file, label, props, raw)
    return raw


def _read_geojson_properties(file: FilePath, label: str, props: dict, raw: _Raw) -> None:
    """The frame, length and segments that :func:`save_path_geojson` stores in the properties."""
    raw.fitted = props.get("written_by") in _GEOJSON_WRITERS or {"length_m", "frame", "segments"} <= props.keys()
    if not raw.fitted:  # another writer's properties mean what it says: not read
        return
    if "frame" in props:
        raw.frame = _frame_from(file, f"{label}: properties.frame", props["frame"])
    where = f"{file}: {label}: properties"
    length = props.get("length_m")
    if not (isinstance(length, (int, float)) and not isinstance(length, bool) and length > 0):
        raise PathFormatError(f"{where}.length_m: expected the path length in m (> 0), got {length!r}")
    raw.length = float(length)
    stored = props.get("segments", [])
    if not isinstance(stored, list):
        raise PathFormatError(f"{where}.segments: expected a list, got {stored!r}")
    for k, seg in enumerate(stored):
        try:
            raw.segments.append(Segment(str(seg["name"]), float(seg["start_m"]), float(seg["end_m"])))
        except (TypeError, KeyError, ValueError):
            raise PathFormatError(f"{where}.segments[{k}]: expected {{name, start_m, end_m}}, got {seg!r}") from None


def _read_fields2cover(file: FilePath, densify: float = 0.25, **_: object) -> _Raw:
    text = _read_text(file)
    states = []
    for no, line in enumerate(text.splitlines(), start=1):
        toks = line.split()
        if not toks or toks[0].startswith("#"):
            continue
        if len(toks) not in (7, 8):
            raise PathFormatError(f"{file}: line {no}: {len(toks)} fields; a Fields2Cover state has 8 "
                                  "(x y z angle velocity len dir type) or 7 (x y angle velocity duration dir type)")
        try:
            vals = [float(tok) for tok in toks]
        except ValueError:
            bad = next(tok for tok in toks if not _all_numbers([tok]))
            raise PathFormatError(f"{file}: line {no}: not a number: {bad!r}") from None
        if not all(math.isfinite(v) for v in vals):
            raise PathFormatError(f"{file}: line {no}: a field is not finite")
        if len(vals) == 8:
            x, y, _z, ang, vel, length, direction, kind = vals
        else:  # older Fields2Cover: a duration (s) in place of the length
            x, y, ang, vel, duration, direction, kind = vals
            length = abs(vel * duration)
        states.append((no, x, y, ang, length, int(direction), int(kind)))
    if not states:
        raise PathFormatError(f"{file}: empty (no states)")
    backward = [s[0] for s in states if s[5] < 0]
    if backward:  # a reversing manoeuvre: the positions double back (see clean_points' max_turn)
        raise PathFormatError(f"{file}: line {backward[0]}: a state driven backward (dir -1; {len(backward)} such "
                              "state(s)): a reference path is followed forward only; split the plan into its forward "
                              "passes")
    pts, where, types = [], [], []
    for no, x, y, ang, length, direction, kind in states:
        name = _F2C_TYPES.get(kind, f"type{kind}")
        m = max(1, math.ceil(length / densify)) if length > 0 else 1
        sign = -1.0 if direction < 0 else 1.0
        for j in range(m):
            d = sign * length * j / m
            pts.append((x + d * math.cos(ang), y + d * math.sin(ang)))
            where.append(f"line {no}" + (f" (+{abs(d):.2f} m)" if j else ""))
            types.append(name)
    no, x, y, ang, length, direction, kind = states[-1]
    if length > 0:  # the end of the last state
        d = (-1.0 if direction < 0 else 1.0) * length
        pts.append((x + d * math.cos(ang), y + d * math.sin(ang)))
        where.append(f"line {no} (end)")
        types.append(_F2C_TYPES.get(kind, f"type{kind}"))
    return _Raw(np.array(pts, dtype=float), where, False, types=types,
                metadata={"states": len(states)})


def _read_rosbag(file: FilePath, topic: str | None = None, **_: object) -> _Raw:
    with open_bag(file, PathFormatError) as reader:
        paths = [c for c in reader.connections if c.msgtype == "nav_msgs/msg/Path"]
        topics = sorted({c.topic for c in paths})
        if topic is not None:
            paths = [c for c in paths if c.topic == topic]
            if not paths:
                raise PathFormatError(f"{file}: no nav_msgs/msg/Path on topic {topic!r}; Path topics: {topics or 'none'}")
        elif len(topics) > 1:
            raise PathFormatError(f"{file}: several nav_msgs/msg/Path topics {topics}: give topic=")
        if not paths:
            all_topics = sorted(f"{c.topic} ({c.msgtype})" for c in reader.connections)
            raise PathFormatError(f"{file}: no nav_msgs/msg/Path message; topics: {all_topics or 'none'}")
        last = None
        count = 0
        for conn, stamp, raw in reader.messages(connections=paths):
            count += 1
            if last is None or stamp >= last[1]:
                last = (conn, stamp, raw)
        if last is None:
            raise PathFormatError(f"{file}: topic {paths[0].topic} holds no message")
        msg = reader.deserialize(last[2], last[0].msgtype)
    poses = msg.poses
    if not poses:
        raise PathFormatError(f"{file}: the last Path message on {last[0].topic} has no poses")
    xy = np.array([(p.pose.position.x, p.pose.position.y) for p in poses], dtype=float)
    z = np.array([p.pose.position.z for p in poses], dtype=float)
    yaw = np.array([yaw_from_quaternion(p.pose.orientation) for p in poses], dtype=float)
    meta = {"topic": last[0].topic, "frame_id": msg.header.frame_id, "stamp_ns": int(last[1]), "messages": count}
    return _Raw(xy, [f"pose {k}" for k in range(len(poses))], False,
                {"altitude": z, "heading": yaw}, metadata=meta)


_READERS = {"csv": _read_csv, "nmea": _read_nmea, "geojson": _read_geojson,
            "fields2cover": _read_fields2cover, "rosbag": _read_rosbag}


# --------------------------------------------------------------------------------------------
# load_path
# --------------------------------------------------------------------------------------------


def load_path(
    file: str | FilePath,
    format: str | None = None,
    *,
    frame: LocalFrame | None = None,
    frame_kind: Literal["enu", "utm"] = "enu",
    noise: float | None = None,
    spacing: float = 0.1,
    segments: Iterable[Segment] = (),
    topic: str | None = None,
    feature: int | None = None,
    clean: bool | None = None,
    **clean_options: float,
) -> LoadedPath:
    """Read a path file, project and clean its points, and fit a :class:`~.path.Path`.

    Parameters
    ----------
    file : str or pathlib.Path
        The file (a folder for a ROS 2 bag).
    format : str, optional
        One of :data:`FORMATS`; guessed when None (:func:`guess_format`).
    frame : LocalFrame, optional
        The local frame for geographic input (give the same one to several files so they share an
        origin); default: the frame the file stores (written by :func:`save_path_csv` /
        :func:`save_path_geojson`), else ``LocalFrame.around(first point, frame_kind)``. Ignored (a
        warning) for local x/y input.
    frame_kind : {"enu", "utm"}, default "enu"
        For the default frame (see :mod:`offset_tracking.geometry.geo`).
    noise : float, optional
        Position σ per axis (m) for :meth:`Path.from_points`; default :data:`DEFAULT_NOISE`, or 0
        (interpolate the samples: no second smoothing) for a fitted path written by this package.
    spacing : float, default 0.1
        Length (m) of the path's pieces.
    segments : iterable of Segment, optional
        Named stretches of the fitted arc length (added to those the file defines).
    topic : str, optional
        ROS bag: the nav_msgs/Path topic.
    feature : int, optional
        GeoJSON: which line string.
    clean : bool, optional
        Repair the points with :func:`clean_points` (``clean_options`` passed to it); default True,
        except for a fitted path written by this package when no ``clean_options`` are given
        (already clean: its samples at the segment boundaries and at the end may be closer than
        ``min_step`` and must stay).
    **clean_options : float
        Keyword arguments of :func:`clean_points` (``min_step``, ``reversal_angle``,
        ``max_reversal``, ``max_turn``, ``gap_factor``, ``min_gap``, ``max_gap``).

    Returns
    -------
    LoadedPath
        The fitted path, its frame, the cleaned points, every warning, and the per-point altitude,
        heading (rad in the local frame), speed and time when the file has them.

    Raises
    ------
    PathFormatError
        A file that is missing, of an unknown format, unreadable as that format, with fewer than 2
        points (before or after cleaning), or whose points cannot be fitted.
    PathDataError
        Points that :func:`clean_points` cannot repair (a gap longer than its ``max_gap``, a path
        that doubles back by more than its ``max_turn``), naming the file.

    Notes
    -----
    A file written by :func:`save_path_csv` (a header with ``s`` and ``curvature``) or
    :func:`save_path_geojson` (the ``written_by`` property) gives back the path it holds: the
    stored frame, the named segments (CSV: runs of one ``segment`` label; GeoJSON: the
    ``segments`` property) and, by default, no second smoothing.
    """
    file = FilePath(file)
    if not file.exists():
        raise PathFormatError(f"{file}: no such file or folder")
    if format is None:
        format = guess_format(file)
    elif format not in FORMATS:
        raise PathFormatError(f"{file}: unknown format {format!r}; supported: {', '.join(FORMATS)}")
    raw = _READERS[format](file, topic=topic, feature=feature)
    if len(raw.coords) < 2:
        raise PathFormatError(f"{file}: {len(raw.coords)} point(s); a path needs at least 2")
    messages = list(raw.warnings)
    for message in raw.warnings:
        warnings.warn(message, PathDataWarning, stacklevel=2)
    if raw.geographic:
        if frame is None:
            frame = raw.frame or LocalFrame.around(raw.coords[0, 0], raw.coords[0, 1], frame_kind)
        x, y = frame.to_local(raw.coords[:, 0], raw.coords[:, 1])
        local = np.column_stack([x, y])
    else:
        if frame is not None:
            message = f"{file}: local x/y input ({format}): the frame given is not used"
            warnings.warn(message, PathDataWarning, stacklevel=2)
            messages.append(message)
        frame = None
        local = raw.coords
    if clean is None:  # options given for the cleaning ask for it
        clean = not raw.fitted or bool(clean_options)
    if clean:
        try:
            pts, found, index = clean_points(local, raw.extras.get("time"), where=raw.where, return_index=True,
                                             **clean_options)
        except PathDataError as exc:
            raise PathDataError(f"{file}: {exc}") from None
        messages.extend(found)
    else:
        pts, index = local, np.arange(len(local))
    if len(pts) < 2:
        raise PathFormatError(f"{file}: fewer than 2 distinct points after cleaning ({len(local)} read): "
                              "the recording does not move")
    if raw.types is not None:
        file_segments = _type_segments(raw.types, index)
    elif raw.labels is not None:
        file_segments = _type_segments(raw.labels, index, numbered=False)
    else:
        file_segments = []
    if noise is None:
        noise = 0.0 if raw.fitted else DEFAULT_NOISE[format]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # duplicates are already handled and reported
        try:
            path = Path.from_points(pts, noise=noise, spacing=spacing)
        except ValueError as exc:
            raise PathFormatError(f"{file}: cannot fit a path to its {len(pts)} points: {exc}") from None
    if file_segments:
        file_segments = _locate_segments(path, pts, file_segments)
    if raw.segments:  # stored on the arc length of the path written: scaled to the fitted length
        scale = path.length / (raw.length or path.length)
        file_segments += [Segment(g.name, min(g.start * scale, path.length), min(g.end * scale, path.length))
                          for g in raw.segments]
    path = path.with_segments([*file_segments, *segments])
    extras = {k: v[index] for k, v in raw.extras.items()}
    heading = extras.pop("heading", None)
    true_heading = extras.pop("true_heading_deg", None)
    if true_heading is not None and frame is not None:
        ok = np.isfinite(true_heading)
        heading = np.full(len(true_heading), math.nan)
        if np.any(ok):
            lat, lon = raw.coords[index][ok].T
            heading[ok] = frame.heading_to_local(true_heading[ok], lat, lon)
    return LoadedPath(path=path, frame=frame, points=pts, warnings=messages, source=str(file), format=format,
                      altitude=extras.get("altitude"), heading=heading, speed=extras.get("speed"),
                      time=extras.get("time"), metadata=raw.metadata)


def _type_segments(types: list[str], index: np.ndarray, numbered: bool = True) -> list[tuple[str, int, int]]:
    """Runs of one type among the kept points: (name, first kept index, last kept index + 1); the
    name is the type numbered per type (``swath1``, ``turn1``, ``swath2``) or, with
    ``numbered=False``, the type itself (a segment name; "" for points in no segment)."""
    kept = [types[i] for i in index]
    runs: list[tuple[str, int, int]] = []
    counter: dict[str, int] = {}
    start = 0
    for k in range(1, len(kept) + 1):
        if k == len(kept) or kept[k] != kept[start]:
            counter[kept[start]] = counter.get(kept[start], 0) + 1
            name = f"{kept[start]}{counter[kept[start]]}" if numbered else kept[start]
            runs.append((name, start, k))
            start = k
    return runs


def _locate_segments(path: Path, pts: np.ndarray, runs: list[tuple[str, int, int]]) -> list[Segment]:
    """Segments of the fitted path from runs of points: each boundary point projected on the path
    near its chord length scaled to the fitted length. Runs named "" bound their neighbours only."""
    chord = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    scale = path.length / chord[-1]

    def s_at(k: int) -> float:
        if k <= 0:
            return 0.0
        if k >= len(pts):
            return path.length
        hint = chord[k] * scale
        s, _ = path.project(pts[k, 0], pts[k, 1], max(hint - 2.0, 0.0), min(hint + 2.0, path.length), hint)
        return s

    bounds = [s_at(start) for _, start, _ in runs] + [path.length]
    return [Segment(name, bounds[k], bounds[k + 1]) for k, (name, _, _) in enumerate(runs)
            if name and bounds[k + 1] > bounds[k]]


# --------------------------------------------------------------------------------------------
# Writers
# --------------------------------------------------------------------------------------------


_GEOJSON_WRITER = "offset_tracking.io.paths.save_path_geojson"  # marks a fitted path written by us
_GEOJSON_WRITERS = (_GEOJSON_WRITER, "offset_tracking.path_io.save_path_geojson")  # and by version 0.1.0


def _sample_s(path: Path, step: float) -> np.ndarray:
    """Arc lengths every ``step`` m, the end and every segment boundary (samples within 1 nm of a
    boundary replaced by it), so that a re-import finds the segments and the curvature jumps at
    their ends where they are."""
    marks = np.unique(np.clip([v for g in path.segments for v in (g.start, g.end)] + [0.0, path.length],
                              0.0, path.length))
    s = np.arange(0.0, path.length, step)
    k = np.searchsorted(marks, s)
    gap = np.minimum(np.abs(s - marks[np.maximum(k - 1, 0)]), np.abs(s - marks[np.minimum(k, len(marks) - 1)]))
    return np.union1d(s[gap > 1e-9], marks)


def _path_and_frame(path: Path | LoadedPath, frame: LocalFrame | None) -> tuple[Path, LocalFrame | None]:
    if isinstance(path, LoadedPath):
        return path.path, frame or path.frame
    return path, frame


def save_path_geojson(path: Path | LoadedPath, file: str | FilePath, frame: LocalFrame | None = None,
                      step: float = 0.1) -> None:
    """Write a path as a GeoJSON FeatureCollection (RFC 7946, [lon, lat]) sampled every ``step`` m
    of arc length (and at the end and the segment boundaries): one LineString feature with the
    length, the frame and the segments in its properties, and ``written_by`` marking it as a fitted
    path, which :func:`load_path` reads back (same frame and segments, no second smoothing).
    ``frame`` (default: the LoadedPath's) is required."""
    path, frame = _path_and_frame(path, frame)
    if frame is None:
        raise ValueError("save_path_geojson needs a LocalFrame to go back to latitude/longitude")
    s = _sample_s(path, step)
    samples = path.sample(s)
    lat, lon = frame.to_geographic(samples["x"], samples["y"])
    feature = {
        "type": "Feature",
        "geometry": {"type": "LineString", "coordinates": [[round(a, 12), round(b, 12)] for a, b in zip(lon, lat)]},
        "properties": {"written_by": _GEOJSON_WRITER, "length_m": path.length, "frame": frame.to_dict(),
                       "segments": [{"name": g.name, "start_m": g.start, "end_m": g.end} for g in path.segments]},
    }
    FilePath(file).write_text(json.dumps({"type": "FeatureCollection", "features": [feature]}, indent=1),
                              encoding="utf-8")


def save_path_csv(path: Path | LoadedPath, file: str | FilePath, frame: LocalFrame | None = None,
                  step: float = 0.1) -> None:
    """Write the fitted path sampled every ``step`` m (and at the end and the segment boundaries):
    ``s, x, y, heading, curvature, segment`` (m, m, m, rad CCW from +x, 1/m, the segment's name),
    plus ``lat, lon`` (degrees) and a ``# frame: {...}`` first line when a frame is known.
    :func:`load_path` reads the frame and the segments back and does not smooth it again."""
    path, frame = _path_and_frame(path, frame)
    s = _sample_s(path, step)
    samples = path.sample(s)
    columns = ["s", "x", "y", "heading", "curvature"]
    data = [samples[c] for c in columns]
    if frame is not None:
        lat, lon = frame.to_geographic(samples["x"], samples["y"])
        columns += ["lat", "lon"]
        data += [lat, lon]
    with open(file, "w", encoding="utf-8", newline="") as out:
        if frame is not None:
            out.write(f"# frame: {json.dumps(frame.to_dict())}\n")
        writer = csv.writer(out)
        writer.writerow([*columns, "segment"])
        for k in range(len(s)):
            writer.writerow([f"{d[k]:.12g}" if c not in ("lat", "lon") else f"{d[k]:.12f}"
                             for c, d in zip(columns, data)] + [path.segment_at(float(s[k])) or ""])
