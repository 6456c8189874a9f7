"""rclpy glue shared by the tracking node and the simulated robot: parameters declared from the
tables of :mod:`.node_params`, the QoS profiles, stamps, and a process's lifetime (signals, dying
with its parent, a clean exit). Imports rclpy: use it only from the nodes.
"""

from __future__ import annotations

import ctypes
import json
import math
import os
import signal
import sys
import time
from typing import Any, Callable, Sequence

import rclpy
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import parameter_dict_from_yaml_file
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .node_params import Param, ParameterProblem, check_values, unknown_parameters
from .ros_pair import PARENT_PID_VARIABLE

try:  # not among the PyPI wheels: with a ROS installation that has it
    from ackermann_msgs.msg import AckermannDriveStamped
except ImportError:  # pragma: no cover - depends on the installation
    AckermannDriveStamped = None

__all__ = ["AckermannDriveStamped", "drive_command_type", "declare_parameters", "sensor_qos", "RELIABLE", "LATCHED",
           "CLOCK_QOS", "stamp_msg", "stamp_ns", "event_callbacks", "Events", "run_node"]

#: Commands, errors, diagnostics: reliable, keep last 10, volatile (a best-effort reader matches too).
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
#: The path and the markers: reliable, transient local, keep last 1 (a late joiner gets the last one).
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: /clock: reliable, keep last 1 (rclpy's time source reads it best effort, depth 1).
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE)


def sensor_qos(reliability: str) -> QoSProfile:
    """The sensor-data profile (keep last 5, volatile) with ``"best_effort"`` (ROS's
    ``qos_profile_sensor_data``: matches every publisher) or ``"reliable"`` reliability."""
    kind = ReliabilityPolicy.RELIABLE if reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=kind,
                      durability=DurabilityPolicy.VOLATILE)


def stamp_msg(ns: int) -> Time:
    """A ``builtin_interfaces/Time`` of ``ns`` nanoseconds."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def stamp_ns(stamp: Any) -> int:
    """A ``builtin_interfaces/Time`` in integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def drive_command_type(choice: str) -> str:
    """``"ackermann"`` or ``"twist"`` for a ``command_type`` parameter (``"auto"``: Ackermann when
    ackermann_msgs is installed); Ackermann without the package is refused."""
    if choice == "auto":
        return "ackermann" if AckermannDriveStamped is not None else "twist"
    if choice == "ackermann" and AckermannDriveStamped is None:
        raise ParameterProblem("command_type 'ackermann' needs ackermann_msgs, which is not installed (not among "
                               "the PyPI wheels): use 'twist', or install it with ROS")
    return choice


def _descriptor(param: Param) -> ParameterDescriptor:
    kinds = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
             float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}
    out = ParameterDescriptor(description=param.text, type=kinds[type(param.default)], read_only=True)
    if param.choices:
        out.additional_constraints = "one of: " + ", ".join(repr(c) for c in param.choices)
    if param.low is not None and isinstance(param.default, float):
        out.floating_point_range = [FloatingPointRange(from_value=float(param.low), to_value=float(param.high))]
    elif param.low is not None and isinstance(param.default, int) and not isinstance(param.default, bool):
        out.integer_range = [IntegerRange(from_value=int(param.low), to_value=int(param.high), step=1)]
    return out


def _params_files(args: Sequence[str]) -> list[str]:
    files = []
    for k, arg in enumerate(args[:-1]):
        if arg == "--params-file":
            files.append(args[k + 1])
    return files


def declare_parameters(node: Node, table: Sequence[Param], args: Sequence[str]) -> dict[str, Any]:
    """Declare every parameter of ``table`` on ``node`` (descriptors: description with its unit,
    range, read-only) and return their values.

    Refused, with every problem named (:class:`ParameterProblem`): a value out of range or of the
    wrong type, a string not among its choices, an override that names no parameter of the node (a
    typo), and a ``--params-file`` in ``args`` with no section for this node (ROS would ignore it).
    """
    problems = []
    values: dict[str, Any] = {}
    for param in table:
        try:
            values[param.name] = node.declare_parameter(param.name, param.default, _descriptor(param)).value
        except ParameterException as exc:
            double = "expecting type 'DOUBLE'" in str(exc)
            problems.append(f"{exc}" + (" (a double needs a decimal point in YAML: 2.0, not 2)" if double else ""))
    overrides = getattr(node, "_parameter_overrides", {})  # given but not declared: rclpy ignores them
    problems += unknown_parameters(overrides, table, known=node._parameters)
    problems += check_values(values, [param for param in table if param.name in values])
    fqn = node.get_fully_qualified_name()
    for file in _params_files(args):
        try:
            parameter_dict_from_yaml_file(file, use_wildcard=True, target_nodes=[fqn])
        except RuntimeError:
            problems.append(f"{file}: no parameters for node {fqn} (its section must be named "
                            f"'{node.get_name()}', '{fqn}' or '/**')")
    if problems:
        raise ParameterProblem(f"{fqn}: {len(problems)} parameter problem(s):\n  - " + "\n  - ".join(problems))
    return values


def event_callbacks(node: Node, what: str, publisher: bool = False) -> Any:
    """Event callbacks that log an incompatible QoS (which otherwise silently never connects)."""
    def incompatible(event: Any) -> None:
        node.get_logger().error(f"{what}: incompatible QoS with another endpoint (policy {event.last_policy_kind}); "
                                "no message will pass: check its reliability and durability")
    return (PublisherEventCallbacks if publisher else SubscriptionEventCallbacks)(incompatible_qos=incompatible)


class Events:
    """One JSON line per event on stdout when enabled (``print_events``), for scripts and tests."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = bool(enabled)

    def __call__(self, event: str, **fields: Any) -> None:
        """Print ``{"event": event, "wall": unix time, **fields}`` (NaN as null)."""
        if self.enabled:
            clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in fields.items()}
            print(json.dumps({"event": event, "wall": time.time(), **clean}), flush=True)


def _die_with_parent() -> None:
    parent = os.environ.get(PARENT_PID_VARIABLE)
    if not parent:
        return
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: rely on the parent's clean-up
        pass
    if os.getppid() != int(parent):  # the parent died before prctl took effect
        sys.exit(1)


def run_node(make: Callable[[list[str]], Node], args: Sequence[str] | None = None,
             spin: Callable[[Node], None] | None = None) -> int:
    """Run a node until SIGINT or SIGTERM (both end it cleanly: exit status 0) or the end of
    ``spin``; parameter problems end it with their message and status 2.

    Parameters
    ----------
    make : callable
        Builds the node from the command line's arguments (ROS arguments included).
    args : sequence of str, optional
        The command line (default ``sys.argv``).
    spin : callable, optional
        Runs the node (default ``rclpy.spin``).

    Returns
    -------
    int
        The exit status.
    """
    _die_with_parent()
    argv = list(sys.argv if args is None else args)
    rclpy.init(args=argv)
    node = None
    status = 0
    try:
        node = make(argv)
        (spin or rclpy.spin)(node)
    except ParameterProblem as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        status = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # SIGINT / SIGTERM shut the context down at once, even inside a callback, whose next
        # publication then fails: that is the end asked for, not an error
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status
