"""rosbag2 in and out (sqlite3 and MCAP) with the ``rosbags`` library; no ROS installation needed.

Message types (:func:`typestore`: ROS 2 Humble's, plus two registered from their ``.msg`` text):

- ``ackermann_msgs/msg/AckermannDriveStamped`` (``std_msgs/Header header``,
  ``AckermannDrive drive``: ``float32 steering_angle, steering_angle_velocity, speed,
  acceleration, jerk``) — not in rosbags' built-in stores;
- ``offset_tracking_msgs/msg/TrackingError`` (ours): ``std_msgs/Header header``, ``float64
  implement_error`` (e_I, m), ``lateral_error`` (y, m), ``heading_error`` (θ̃, rad), ``arc_length``
  (s of the rear axle, m), ``implement_arc_length`` (s_I, m), ``string status``.

Bags written here carry every message definition (rosbags stores the typestore's definition with
each connection), so a reader of the embedded definitions (Foxglove, PlotJuggler, rosbags)
decodes them without our packages.

Reading (:func:`read_bag`) picks one topic per role by message type; ``topics={"pose": "/gps/fix",
...}`` overrides any of them:

- **pose**: ``nav_msgs/Odometry`` > ``geometry_msgs/PoseStamped`` > ``PoseWithCovarianceStamped``
  > ``sensor_msgs/NavSatFix`` (lat/lon → ``frame``): the first type present.
- **heading**, only with a NavSatFix pose: ``sensor_msgs/Imu`` (ENU yaw, REP 103), or a
  ``std_msgs/Float64`` / ``Float32`` named "heading" or "yaw" (rad, CCW from east); a pose type
  only when given (wheel odometry's yaw is in its own odom frame); else the direction of the
  track (forward driving), warned. An Imu or Float heading is taken to be from *true* east and is
  converted to the frame's grid at each fix (:func:`offset_tracking.geometry.geo.true_to_grid_heading`:
  + the grid convergence, ~2.5° at 60° N at a UTM zone's edge); a pose type's heading is in its
  local frame already and is not changed, nor is an Odometry / PoseStamped pose's own heading.
  Messages without a usable heading (an unset, all-zero orientation quaternion) are left out of
  the heading, warned with their times: a heading topic is interpolated across them, a pose
  topic's sample has no heading (and no e_I) but the others keep theirs.
- **steering**: ``ackermann_msgs/AckermannDriveStamped`` / ``AckermannDrive``
  (``drive.steering_angle``), or a ``Float64`` / ``Float32`` named "steer"; never a topic with a
  command-like name ("cmd", "command", "setpoint", "target") unless given.
- **speed**: the Ackermann steering topic's ``speed``, else the Odometry's
  ``twist.twist.linear.x``, a ``geometry_msgs/TwistStamped``, a ``Float64`` named "speed" or
  "velocity"; else along the track.
- **command**: an Ackermann topic with a command-like name, kept as ``steering_command``.

An empty topic (``topics={"heading": ""}``) means "none": the role is not read (the heading and
the speed then come from the track, the steering is NaN). When several topics fit a role, one
whose name says it is measured ("measured", "feedback", "state", "actual", "current", "sensor")
is taken; a still ambiguous choice is an error naming the candidates. Poses are the time base; the other signals are interpolated onto the pose times
(:func:`offset_tracking.io.run.resample`: angles unwrapped, never extrapolated, not across gaps
longer than ``max_gap``). Times are each topic's ``header.stamp`` when all its messages have a
non-zero one, else the bag's receive times; if the chosen topics do not all have header stamps,
all use the receive times (one clock), with a warning. NavSatFix messages with ``status < 0`` (no
fix) or non-finite coordinates are dropped (warned). The Odometry pose is taken to be that of the
rear-axle centre in the path's local frame (``read_log(pose_offset=...)`` moves another point).
"""

from __future__ import annotations

import contextlib
import functools
import math
from pathlib import Path as FilePath
from typing import TYPE_CHECKING, Any, Iterator, Mapping

import numpy as np

from ..geometry.geo import LocalFrame, true_to_grid_heading
from .ros_messages import (ackermann_fields, heading_from_message, message_stamp_ns, pose_from_message,
                           quaternion_from_yaw, speed_from_message, steering_from_message)
from .run import LoggedRun, resample, sample_list, speed_from_track, track_heading, unwrap_finite

if TYPE_CHECKING:  # pragma: no cover
    from rosbags.typesys.store import Typestore

__all__ = ["typestore", "open_bag", "write_bag", "read_bag", "ACKERMANN_DRIVE", "ACKERMANN_DRIVE_STAMPED",
           "TRACKING_ERROR", "MESSAGE_DEFINITIONS", "DEFAULT_TOPICS"]

ACKERMANN_DRIVE = "ackermann_msgs/msg/AckermannDrive"
ACKERMANN_DRIVE_STAMPED = "ackermann_msgs/msg/AckermannDriveStamped"
TRACKING_ERROR = "offset_tracking_msgs/msg/TrackingError"
ODOMETRY = "nav_msgs/msg/Odometry"
NAVSATFIX = "sensor_msgs/msg/NavSatFix"

#: ``.msg`` text of the types registered on top of ROS 2 Humble's.
MESSAGE_DEFINITIONS = {
    ACKERMANN_DRIVE: ("float32 steering_angle\nfloat32 steering_angle_velocity\nfloat32 speed\n"
                      "float32 acceleration\nfloat32 jerk\n"),
    ACKERMANN_DRIVE_STAMPED: "std_msgs/Header header\nackermann_msgs/AckermannDrive drive\n",
    TRACKING_ERROR: ("std_msgs/Header header\nfloat64 implement_error\nfloat64 lateral_error\n"
                     "float64 heading_error\nfloat64 arc_length\nfloat64 implement_arc_length\nstring status\n"),
}

#: Topics :func:`write_bag` writes (and the ROS node's defaults for the steering and the command).
DEFAULT_TOPICS = {
    "odometry": "/odom",
    "fix": "/fix",
    "measured": "/steering/measured",
    "command": "/cmd_ackermann",
    "errors": "/offset_tracking/tracking_error",
}

_NEEDS_ROSBAGS = "reading or writing rosbag2 needs the 'rosbags' package (pip install rosbags)"


def _rosbags():
    try:
        import rosbags.highlevel
        import rosbags.rosbag2
        import rosbags.typesys
    except ImportError as exc:  # pragma: no cover - rosbags is a dependency
        raise ImportError(f"{_NEEDS_ROSBAGS}: {exc}") from None
    return rosbags


@functools.lru_cache(maxsize=1)
def typestore() -> "Typestore":
    """ROS 2 Humble's message types plus AckermannDrive(Stamped) and our TrackingError."""
    typesys = _rosbags().typesys
    store = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)
    types: dict = {}
    for name, text in MESSAGE_DEFINITIONS.items():
        types.update(typesys.get_types_from_msg(text, name))
    store.register(types)
    return store


def bag_folder(file: str | FilePath, error: type[Exception] = ValueError) -> FilePath:
    """The rosbag2 folder of ``file``: the folder itself, or the folder of a ``.db3`` / ``.mcap``
    storage file, which must hold the bag's ``metadata.yaml``."""
    file = FilePath(file)
    if file.is_dir():
        if not (file / "metadata.yaml").exists():
            raise error(f"{file}: not a rosbag2 folder (no metadata.yaml)")
        return file
    if (file.parent / "metadata.yaml").exists():
        return file.parent
    raise error(f"{file}: a rosbag2 storage file needs its folder's metadata.yaml, and {file.parent} has none "
                "(recreate it with 'ros2 bag reindex')")


@contextlib.contextmanager
def open_bag(file: str | FilePath, error: type[Exception] = ValueError) -> Iterator[Any]:
    """A ``rosbags`` reader of the bag at ``file`` (folder or storage file), with the project's
    :func:`typestore` (Humble's types, Ackermann and TrackingError), closed on exit; a bag that
    cannot be opened raises ``error`` naming it."""
    rb = _rosbags()
    folder = bag_folder(file, error)
    try:
        reader = rb.highlevel.AnyReader([folder], default_typestore=typestore())
        reader.open()
    except Exception as exc:  # rosbags raises its own error types per storage
        raise error(f"{file}: cannot read the bag: {exc}") from None
    try:
        yield reader
    finally:
        reader.close()


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


def _header(store: "Typestore", ns: int, frame_id: str) -> Any:
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return store.types["std_msgs/msg/Header"](stamp=store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
                                              frame_id=frame_id)


def _yaw_rate(t: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """rad/s: the gradient of the unwrapped finite headings over their times (0 where fewer than two
    samples or repeated times make it undefined); a sample without a heading (NaN) is skipped, not
    taken as 0 rad."""
    ok = np.flatnonzero(np.isfinite(heading))
    rate = np.zeros(t.size)
    if ok.size > 1 and np.all(np.diff(t[ok]) > 0):
        rate[ok] = np.gradient(unwrap_finite(heading[ok]), t[ok])
    return rate


def write_bag(file: str | FilePath, run: LoggedRun, *, commands: np.ndarray | None = None,
              errors: Mapping[str, np.ndarray] | None = None, frame: LocalFrame | None = None,
              storage: str = "sqlite3", topics: Mapping[str, str] | None = None, frame_id: str = "map",
              child_frame_id: str = "base_link") -> FilePath:
    """Write a run as a rosbag2 folder ``file`` (which must not exist), one message per sample and
    topic, stamped (header and bag time) at ``run.start_time + t``:

    - the pose of O as ``nav_msgs/Odometry`` (in ``frame_id``; twist: the run's speed forward and
      the yaw rate of the logged heading), and as ``sensor_msgs/NavSatFix`` (altitude NaN:
      unknown) when a ``frame`` is given or the run has one;
    - the measured steering angle and speed as ``AckermannDriveStamped`` ("measured" topic), when
      the run has them; ``commands`` (rad, per sample, default the run's ``steering_command``) as
      ``AckermannDriveStamped`` ("command" topic, speed: the run's);
    - ``errors`` (a mapping with the simulator's log columns ``implement_error``,
      ``lateral_error``, ``heading_error``, ``s``, ``implement_s``, ``status``, e.g. an
      evaluation's or a simulation's log) as ``offset_tracking_msgs/TrackingError``.

    Values NaN for a sample are not written for it. ``storage``: ``"sqlite3"`` or ``"mcap"``.
    ``topics`` overrides names of :data:`DEFAULT_TOPICS`. Returns the bag folder.
    """
    rb = _rosbags()
    plugins = {"sqlite3": rb.rosbag2.StoragePlugin.SQLITE3, "mcap": rb.rosbag2.StoragePlugin.MCAP}
    if storage not in plugins:
        raise ValueError(f"storage must be 'sqlite3' or 'mcap', got {storage!r}")
    names = {**DEFAULT_TOPICS, **(topics or {})}
    unknown = set(names) - set(DEFAULT_TOPICS)
    if unknown:
        raise ValueError(f"topics: unknown key(s) {sorted(unknown)}; keys are {', '.join(DEFAULT_TOPICS)}")
    store = typestore()
    T = store.types
    frame = frame if frame is not None else run.frame
    commands = run.steering_command if commands is None else np.asarray(commands, dtype=float)
    if commands.shape != run.t.shape:
        raise ValueError(f"commands has {commands.size} samples, the run {run.t.size}")
    # integer nanoseconds: an epoch time in float seconds would round to 0.24 µs
    stamps = int(round(run.start_time * 1e9)) + np.round(run.t * 1e9).astype(np.int64)
    yaw_rate = _yaw_rate(run.t, run.heading)
    if frame is not None:
        lat, lon = frame.to_geographic(np.nan_to_num(run.x), np.nan_to_num(run.y))
        lat, lon = np.atleast_1d(lat), np.atleast_1d(lon)
    file = FilePath(file)
    if file.exists():
        raise FileExistsError(f"{file} exists already: a bag is written to a new folder")
    with rb.rosbag2.Writer(file, version=9, storage_plugin=plugins[storage]) as writer:
        def connect(key: str, msgtype: str):
            return writer.add_connection(names[key], msgtype, typestore=store)

        def put(connection, ns: int, msg: Any, msgtype: str) -> None:
            writer.write(connection, ns, store.serialize_cdr(msg, msgtype))

        odom = connect("odometry", ODOMETRY)
        fix = connect("fix", NAVSATFIX) if frame is not None else None
        measured = (connect("measured", ACKERMANN_DRIVE_STAMPED)
                    if np.isfinite(run.steering).any() or np.isfinite(run.speed).any() else None)
        command = connect("command", ACKERMANN_DRIVE_STAMPED) if np.isfinite(commands).any() else None
        error_conn = connect("errors", TRACKING_ERROR) if errors is not None else None
        zeros36 = np.zeros(36)
        for i in range(len(run)):
            t = int(stamps[i])
            if np.isfinite(run.x[i]) and np.isfinite(run.y[i]) and np.isfinite(run.heading[i]):
                qx, qy, qz, qw = quaternion_from_yaw(run.heading[i])
                pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=float(run.x[i]),
                                                                                         y=float(run.y[i]), z=0.0),
                                                   orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz,
                                                                                                 w=qw))
                vector = T["geometry_msgs/msg/Vector3"]
                twist = T["geometry_msgs/msg/Twist"](
                    linear=vector(x=float(np.nan_to_num(run.speed[i])), y=0.0, z=0.0),
                    angular=vector(x=0.0, y=0.0, z=float(yaw_rate[i])))
                msg = T[ODOMETRY](header=_header(store, t, frame_id), child_frame_id=child_frame_id,
                                  pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=zeros36),
                                  twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=zeros36))
                put(odom, t, msg, ODOMETRY)
                if fix is not None:
                    status = T["sensor_msgs/msg/NavSatStatus"](status=0, service=1)
                    msg = T[NAVSATFIX](header=_header(store, t, "gnss"), status=status, latitude=float(lat[i]),
                                       longitude=float(lon[i]), altitude=math.nan, position_covariance=np.zeros(9),
                                       position_covariance_type=0)
                    put(fix, t, msg, NAVSATFIX)
            for conn, angle, speed in ((measured, run.steering[i], run.speed[i]), (command, commands[i], run.speed[i])):
                if conn is not None and (np.isfinite(angle) or (conn is measured and np.isfinite(speed))):
                    drive = T[ACKERMANN_DRIVE](**ackermann_fields(angle, speed))
                    put(conn, t, T[ACKERMANN_DRIVE_STAMPED](header=_header(store, t, child_frame_id), drive=drive),
                        ACKERMANN_DRIVE_STAMPED)
            if error_conn is not None and np.isfinite(errors["implement_error"][i]):
                msg = T[TRACKING_ERROR](header=_header(store, t, frame_id),
                                        implement_error=float(errors["implement_error"][i]),
                                        lateral_error=float(errors["lateral_error"][i]),
                                        heading_error=float(errors["heading_error"][i]),
                                        arc_length=float(errors["s"][i]),
                                        implement_arc_length=float(errors["implement_s"][i]),
                                        status=str(errors["status"][i]) if "status" in errors else "")
                put(error_conn, t, msg, TRACKING_ERROR)
    return file


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------

POSE_TYPES = (ODOMETRY, "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseWithCovarianceStamped", NAVSATFIX)
ACKERMANN_TYPES = (ACKERMANN_DRIVE_STAMPED, ACKERMANN_DRIVE)
FLOAT_TYPES = ("std_msgs/msg/Float64", "std_msgs/msg/Float32")
HEADING_TYPES = ("sensor_msgs/msg/Imu", *POSE_TYPES[:3])
TWIST_TYPES = ("geometry_msgs/msg/TwistStamped",)
_COMMAND_WORDS = ("cmd", "command", "setpoint", "target")
_MEASURED_WORDS = ("measured", "feedback", "state", "actual", "current", "sensor")
#: The message types each role can be read from.
ROLE_TYPES = {
    "pose": POSE_TYPES,
    "heading": (*HEADING_TYPES, *FLOAT_TYPES),
    "steering": (*ACKERMANN_TYPES, *FLOAT_TYPES),
    "speed": (*ACKERMANN_TYPES, ODOMETRY, *TWIST_TYPES, *FLOAT_TYPES),
    "command": (*ACKERMANN_TYPES, *FLOAT_TYPES),
}
ROLES = tuple(ROLE_TYPES)


def _listing(types: Mapping[str, str]) -> str:
    """'topic (type), ...' of a bag, for messages (no square brackets: rich would take them for markup)."""
    return ", ".join(f"{t} ({ty})" for t, ty in sorted(types.items())) or "no topics"


def _is_command(topic: str) -> bool:
    return any(word in topic.lower() for word in _COMMAND_WORDS)


def _named(types: Mapping[str, str], allowed: tuple[str, ...], words: tuple[str, ...]) -> list[str]:
    return [t for t, ty in types.items() if ty in allowed and any(w in t.lower() for w in words)]


def _pick(source: str, role: str, candidates: list[str]) -> str | None:
    """One topic of ``candidates`` for ``role``: the only one, or the only measured-sounding one."""
    if len(candidates) <= 1:
        return candidates[0] if candidates else None
    measured = [t for t in candidates if any(w in t.lower() for w in _MEASURED_WORDS)]
    if len(measured) == 1:
        return measured[0]
    raise ValueError(f"{source}: several topics could be the {role} ({', '.join(sorted(candidates))}); choose one "
                     f"with topics={{'{role}': TOPIC}}")


def _choose(source: str, types: Mapping[str, str], given: Mapping[str, str]) -> tuple[dict[str, str | None], list[str]]:
    unknown = set(given) - set(ROLES)
    if unknown:
        raise ValueError(f"topics: unknown role(s) {sorted(unknown)}; roles are {', '.join(ROLES)}")
    for role, topic in given.items():
        if topic and topic not in types:
            raise ValueError(f"{source}: no topic {topic!r} (given for {role}); the bag has: "
                             + _listing(types))
        if topic and types[topic] not in ROLE_TYPES[role]:
            raise ValueError(f"{source}: topic {topic} is a {types[topic]}, which cannot give the {role} "
                             f"(types: {', '.join(ROLE_TYPES[role])})")
    notes: list[str] = []
    chosen: dict[str, str | None] = {}
    pose = given.get("pose") or None
    if pose is None:
        for ty in POSE_TYPES:
            pose = _pick(source, "pose", [t for t, tt in types.items() if tt == ty])
            if pose is not None:
                break
    if pose is None:
        raise ValueError(f"{source}: no pose topic (one of {', '.join(POSE_TYPES)}); the bag has: "
                         + _listing(types))
    chosen["pose"] = pose
    ackermann = [t for t, ty in types.items() if ty in ACKERMANN_TYPES]
    chosen["steering"] = (given["steering"] or None) if "steering" in given else _pick(
        source, "steering", [t for t in ackermann if not _is_command(t)]
        or [t for t in _named(types, FLOAT_TYPES, ("steer",)) if not _is_command(t)])
    if chosen["steering"] is None and ackermann and "steering" not in given:
        notes.append(f"steering: only command topics ({', '.join(ackermann)}), not taken as the measured angle; "
                     "give topics={'steering': TOPIC} to use one")
    chosen["command"] = (given["command"] or None) if "command" in given else _pick(
        source, "command", [t for t in ackermann if _is_command(t) and t != chosen["steering"]])
    heading = given.get("heading") or None
    if "heading" not in given and types[pose] == NAVSATFIX:
        # not a pose topic unless asked: wheel odometry's yaw is in its own odom frame, not ENU
        heading = _pick(source, "heading", [t for t, ty in types.items() if ty == "sensor_msgs/msg/Imu"]
                        or _named(types, FLOAT_TYPES, ("heading", "yaw")))
    chosen["heading"] = heading
    speed = given.get("speed") or None
    if "speed" not in given:
        steering = chosen["steering"]
        if steering and types[steering] in ACKERMANN_TYPES:
            speed = steering
        elif types[pose] == ODOMETRY:
            speed = pose
        else:
            speed = _pick(source, "speed", [t for t, ty in types.items() if ty in TWIST_TYPES]
                          or _named(types, FLOAT_TYPES, ("speed", "velocity")))
    chosen["speed"] = speed
    return chosen, notes


def read_bag(file: str | FilePath, *, frame: LocalFrame | None = None, topics: Mapping[str, str] | None = None,
             max_gap: float = 1.0) -> LoggedRun:
    """Read a logged run from a rosbag2 (folder, or a ``.db3`` / ``.mcap`` file in one); see the
    module docstring for the topics, the times and the frames. ``frame`` converts NavSatFix
    latitude/longitude (default: an ``"enu"`` frame around the first fix)."""
    file = FilePath(file)
    source = str(file)
    with open_bag(file) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        chosen, notes = _choose(source, types, topics or {})
        wanted = {t for t in chosen.values() if t}
        raw: dict[str, list[tuple[int, int | None, Any]]] = {t: [] for t in wanted}
        connections = [c for c in reader.connections if c.topic in wanted]
        for conn, bag_ns, data in reader.messages(connections=connections):
            msg = reader.deserialize(data, conn.msgtype)
            raw[conn.topic].append((bag_ns, message_stamp_ns(msg), msg))
    for role, topic in chosen.items():
        if topic and not raw[topic]:
            raise ValueError(f"{source}: topic {topic} (the {role}) has no messages")
    header_stamped = {t: all(stamp is not None for _, stamp, _ in msgs) for t, msgs in raw.items()}
    use_header = all(header_stamped.values())
    if not use_header and any(header_stamped.values()):
        notes.append("times: not every chosen topic has header stamps; all use the bag's receive times")

    def times_ns(topic: str) -> np.ndarray:
        return np.array([stamp if use_header else bag for bag, stamp, _ in raw[topic]], dtype=np.int64)

    pose_topic = chosen["pose"]
    ns0 = int(times_ns(pose_topic).min())

    def times(topic: str) -> np.ndarray:  # s from the first pose, exact to the nanosecond
        return (times_ns(topic) - ns0) * 1e-9

    def values(topic: str, role: str, fn) -> np.ndarray:
        try:
            return np.array([fn(msg) for _, _, msg in raw[topic]], dtype=float)
        except (AttributeError, ValueError) as exc:
            raise ValueError(f"{source}: topic {topic} ({types[topic]}) cannot give the {role}: {exc}") from None

    t_pose = times(pose_topic)
    run_frame = None
    if types[pose_topic] == NAVSATFIX:
        msgs = [m for _, _, m in raw[pose_topic]]
        lat = np.array([m.latitude for m in msgs], dtype=float)
        lon = np.array([m.longitude for m in msgs], dtype=float)
        good = np.array([m.status.status >= 0 for m in msgs]) & np.isfinite(lat) & np.isfinite(lon)
        if not good.any():
            raise ValueError(f"{source}: topic {pose_topic} has no valid fix (status ≥ 0 with finite coordinates)")
        if (dropped := int((~good).sum())):
            notes.append(f"pose: {dropped} NavSatFix message(s) without a fix dropped")
        t_pose, lat, lon = t_pose[good], lat[good], lon[good]
        if frame is None:
            frame = LocalFrame.around(float(lat[0]), float(lon[0]))
        x, y = (np.atleast_1d(np.asarray(v, dtype=float)) for v in frame.to_local(lat, lon))
        heading = None
        run_frame = frame
    else:
        poses = [pose_from_message(m) for _, _, m in raw[pose_topic]]
        x = np.array([p.x for p in poses])
        y = np.array([p.y for p in poses])
        heading = np.array([p.heading for p in poses])
        lat = lon = None
    order = np.argsort(t_pose, kind="stable")
    t_pose, x, y = t_pose[order], x[order], y[order]
    heading = None if heading is None else heading[order]
    if chosen["heading"]:
        topic = chosen["heading"]
        yaw, t_yaw = values(topic, "heading", heading_from_message), times(topic)
        if (unusable := np.flatnonzero(~np.isfinite(yaw))).size:
            notes.append(f"heading: {unusable.size} message(s) of {topic} without a heading (an unset, all-zero "
                         f"orientation or NaN), {sample_list('message', unusable, t_yaw[unusable])} from the first "
                         "pose: left out, the heading interpolated across")
        heading = resample(t_yaw, yaw, t_pose, angle=True, max_gap=max_gap)
        if lat is not None and types[topic] not in POSE_TYPES:  # an Imu's or a Float's yaw: from true east
            heading = true_to_grid_heading(frame, heading, lat[order], lon[order])
    elif heading is None:
        heading = track_heading(x, y, source)
        notes.append("heading: no heading topic; taken from the direction of the track (forward driving assumed)")
    else:
        if (unusable := np.flatnonzero(~np.isfinite(heading))).size:
            notes.append(f"heading: {unusable.size} message(s) of {pose_topic} with an unset (all-zero) orientation, "
                         f"{sample_list('sample', unusable, t_pose[unusable] - t_pose[0])}: no heading there "
                         "(left out of an evaluation); the other samples keep theirs")
        heading = unwrap_finite(heading)

    def signal(role: str, fn, angle: bool = False) -> np.ndarray | None:
        topic = chosen[role]
        if not topic:
            return None
        if topic == pose_topic:
            return values(topic, role, fn)[order]
        out = resample(times(topic), values(topic, role, fn), t_pose, angle=angle, max_gap=max_gap)
        if (n_nan := int(np.isnan(out).sum())):
            notes.append(f"{role}: {n_nan} pose sample(s) outside the span of {topic} or in a gap > {max_gap:g} s: NaN")
        return out

    steering = signal("steering", steering_from_message)
    if steering is None:
        notes.append("steering: no steering topic (NaN; replay needs it)")
    speed = signal("speed", speed_from_message)
    if speed is None:
        speed = speed_from_track(t_pose, x, y)
        notes.append("speed: no speed topic; taken along the track")
    command = signal("command", steering_from_message)
    used = ", ".join(f"{role} {topic}" for role, topic in chosen.items() if topic)
    t0 = float(t_pose[0])  # 0 unless the first fixes were dropped
    return LoggedRun(t_pose - t0, x, y, heading, steering, speed, command, frame=run_frame,
                     source=f"{source} ({used})", warnings=notes, start_time=ns0 * 1e-9 + t0)
