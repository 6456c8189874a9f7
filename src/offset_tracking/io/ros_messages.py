"""ROS 2 message conversions, duck-typed: they work on any object with the right attributes
(rclpy messages, rosbags' message dataclasses, ``SimpleNamespace``), so the bag reader and writer
and the ROS node share them without importing ROS.

Frames and units (REP 103): yaw counter-clockwise about z from +x (east in ENU), steering angle
rad left-positive, speed m/s forward; times ``builtin_interfaces/Time`` (sec, nanosec).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..plant.vehicle import Pose

__all__ = ["yaw_from_quaternion", "quaternion_from_yaw", "euler_from_quaternion", "quaternion_from_euler",
           "stamp_seconds", "seconds_to_stamp", "message_stamp", "message_stamp_ns", "pose_from_message",
           "heading_from_message", "steering_from_message", "joint_position", "speed_from_message",
           "ackermann_fields", "twist_fields", "steering_from_twist", "path_points_from_message"]


def yaw_from_quaternion(q: Any) -> float:
    """Yaw (rad, counter-clockwise about z, in (−π, π]) of a quaternion with attributes x, y, z, w
    (``geometry_msgs/Quaternion``); the rotation about z of a ZYX (yaw-pitch-roll) decomposition,
    so a robot on a slope keeps its heading. A non-normalised quaternion gives the same yaw."""
    x, y, z, w = (float(q.x), float(q.y), float(q.z), float(q.w))
    if x == y == z == w == 0.0:
        return math.nan  # an unset orientation
    # w² + x² − y² − z² is 1 − 2(y² + z²) for a unit quaternion, and scales as the first argument
    return math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)


def quaternion_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """The quaternion (x, y, z, w) of a pure rotation by ``yaw`` (rad) about z."""
    half = 0.5 * float(yaw)
    return (0.0, 0.0, math.sin(half), math.cos(half))


def euler_from_quaternion(q: Any) -> tuple[float, float, float]:
    """(roll, pitch, yaw) (rad) of a quaternion with attributes x, y, z, w: the ZYX (yaw, then
    pitch, then roll) decomposition of REP 103 (roll > 0: right side down; pitch > 0: nose down).
    The yaw is :func:`yaw_from_quaternion`'s; an unset (all-zero) orientation gives NaN for all three."""
    x, y, z, w = (float(q.x), float(q.y), float(q.z), float(q.w))
    n2 = x * x + y * y + z * z + w * w
    if n2 == 0.0:
        return math.nan, math.nan, math.nan
    roll = math.atan2(2.0 * (w * x + y * z), w * w - x * x - y * y + z * z)
    pitch = math.asin(min(max(2.0 * (w * y - z * x) / n2, -1.0), 1.0))
    return roll, pitch, yaw_from_quaternion(q)


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """The unit quaternion (x, y, z, w) of the ZYX rotation yaw, pitch, roll (rad; REP 103)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def stamp_seconds(stamp: Any) -> float:
    """A ``builtin_interfaces/Time`` (attributes ``sec``, ``nanosec``) in seconds."""
    return int(stamp.sec) + int(stamp.nanosec) * 1e-9


def seconds_to_stamp(t: float) -> tuple[int, int]:
    """Seconds → (sec, nanosec) with 0 ≤ nanosec < 10⁹ (rounded to the nanosecond)."""
    ns = int(round(float(t) * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


def message_stamp_ns(msg: Any) -> int | None:
    """``msg.header.stamp`` in integer nanoseconds (exact), or None when the message has no header
    or a zero stamp (unset)."""
    stamp = getattr(getattr(msg, "header", None), "stamp", None)
    if stamp is None:
        return None
    ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    return ns if ns != 0 else None


def message_stamp(msg: Any) -> float | None:
    """``msg.header.stamp`` in seconds, or None when the message has no header or a zero stamp
    (unset)."""
    ns = message_stamp_ns(msg)
    return None if ns is None else ns * 1e-9


def _pose_part(msg: Any) -> Any:
    """The object with ``position`` and ``orientation`` inside a pose-carrying message:
    ``Odometry.pose.pose``, ``PoseWithCovarianceStamped.pose.pose``, ``PoseStamped.pose``, ``Pose``."""
    obj = msg
    for _ in range(3):
        if hasattr(obj, "position") and hasattr(obj, "orientation"):
            return obj
        obj = getattr(obj, "pose", None)
        if obj is None:
            break
    raise ValueError(f"{type(msg).__name__} carries no pose (position and orientation)")


def pose_from_message(msg: Any) -> Pose:
    """(x, y, heading) of a ``nav_msgs/Odometry``, ``geometry_msgs/PoseStamped``,
    ``PoseWithCovarianceStamped`` or ``Pose`` (m, m, rad; in the message's frame, assumed to be the
    path's local frame)."""
    part = _pose_part(msg)
    return Pose(float(part.position.x), float(part.position.y), yaw_from_quaternion(part.orientation))


def heading_from_message(msg: Any) -> float:
    """Heading (rad, counter-clockwise from +x east) from a ``sensor_msgs/Imu`` (its orientation; the
    IMU must report yaw in ENU, REP 103, i.e. from true east: :func:`offset_tracking.geometry.geo.true_to_grid_heading`
    converts it to a projected frame's grid), any pose-carrying message, or a ``std_msgs/Float64`` /
    ``Float32`` holding the heading in rad in the same convention (e.g. a dual-antenna receiver's
    heading already converted)."""
    if hasattr(msg, "data"):
        return float(msg.data)
    if hasattr(msg, "orientation"):
        return yaw_from_quaternion(msg.orientation)
    return pose_from_message(msg).heading


def steering_from_message(msg: Any) -> float:
    """Steering angle (rad, left-positive) from an ``ackermann_msgs/AckermannDriveStamped``
    (``drive.steering_angle``), an ``AckermannDrive`` or a ``std_msgs/Float64`` / ``Float32``."""
    drive = getattr(msg, "drive", msg)
    if hasattr(drive, "steering_angle"):
        return float(drive.steering_angle)
    if hasattr(msg, "data"):
        return float(msg.data)
    raise ValueError(f"{type(msg).__name__} carries no steering angle (drive.steering_angle or data)")


def joint_position(msg: Any, name: str) -> float:
    """The position of joint ``name`` in a ``sensor_msgs/JointState`` (rad for a revolute steering
    joint, as ros2_control's joint state broadcaster publishes it); NaN when the message does not
    name it or has no position for it."""
    names = list(msg.name)
    if name not in names:
        return math.nan
    k = names.index(name)
    positions = msg.position
    return float(positions[k]) if k < len(positions) else math.nan


def speed_from_message(msg: Any) -> float:
    """Forward speed (m/s) from an ``AckermannDriveStamped`` / ``AckermannDrive`` (``speed``), a
    ``nav_msgs/Odometry`` (``twist.twist.linear.x``, body frame), a ``geometry_msgs/TwistStamped``
    (``twist.linear.x``) or a ``std_msgs/Float64`` / ``Float32``."""
    drive = getattr(msg, "drive", msg)
    if hasattr(drive, "speed"):
        return float(drive.speed)
    twist = getattr(msg, "twist", None)
    if twist is not None:
        twist = getattr(twist, "twist", twist)
        return float(twist.linear.x)
    if hasattr(msg, "data"):
        return float(msg.data)
    raise ValueError(f"{type(msg).__name__} carries no speed (drive.speed, twist or data)")


def ackermann_fields(steering_angle: float, speed: float) -> dict[str, float]:
    """The fields of ``ackermann_msgs/AckermannDrive`` for a command: steering angle (rad) and speed
    (m/s); the rates and higher derivatives are 0 ("as fast as you can", per the message's
    definition)."""
    return {"steering_angle": float(steering_angle), "steering_angle_velocity": 0.0, "speed": float(speed),
            "acceleration": 0.0, "jerk": 0.0}


def twist_fields(speed: float, steering_angle: float, wheelbase: float) -> tuple[float, float]:
    """(``twist.linear.x``, ``twist.angular.z``) of a ``geometry_msgs/TwistStamped`` for a bicycle
    at ``speed`` (m/s) with the steering angle ``steering_angle`` (rad): the body twist that
    ros2_control's steering controllers take, ω = v tan δ / L (rad/s; L the wheelbase, m). At v = 0
    it is (0, 0): a twist cannot carry a steering angle at rest (those controllers centre the
    wheels); see :func:`steering_from_twist`."""
    v = float(speed)
    return v, v * math.tan(float(steering_angle)) / float(wheelbase)


def steering_from_twist(linear_x: float, angular_z: float, wheelbase: float) -> float | None:
    """The steering angle (rad) a bicycle needs for the body twist (v, ω): atan(ω L / v), as
    ros2_control's steering controllers compute it; None at v = 0, where it is undefined (those
    controllers give 0 for ω = 0 and ±π/2 otherwise)."""
    v, w = float(linear_x), float(angular_z)
    if v == 0.0 or not (math.isfinite(v) and math.isfinite(w)):
        return None
    return math.atan(w * float(wheelbase) / v)


def path_points_from_message(msg: Any) -> np.ndarray:
    """The (x, y) positions (m) of a ``nav_msgs/Path``'s poses, in order, as an (n, 2) array (in
    the message's ``header.frame_id``)."""
    return np.array([(float(p.pose.position.x), float(p.pose.position.y)) for p in msg.poses],
                    dtype=float).reshape(-1, 2)
