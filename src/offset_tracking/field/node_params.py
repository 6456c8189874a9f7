"""The parameters of the two ROS 2 nodes (the tracking node and the simulated robot), and what the
tracking node's parameters build: one table per node, read by the nodes to declare their ROS
parameters (with descriptors: description, unit, range, read-only) and by ``docs/ros2.md``'s test.
No ROS here.

Conventions: SI units (m, rad, s, m/s, Hz), angles left-positive; a numeric parameter whose
default is 0 and whose description says "0 = ..." takes its value from the scenario. Every
parameter is read once at start-up (read-only): change it in the YAML file or with ``-p`` and
restart the node.
"""

from __future__ import annotations

import difflib
import math
import warnings
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ..controllers import LAWS, Controller, default_params, make_controller
from ..estimation import Estimator, EstimatorParams
from ..geometry.geo import LocalFrame
from ..geometry.path import Path
from ..io.paths import FORMATS, clean_points, load_path
from ..plant.actuator import ActuatorParams
from ..plant.vehicle import Implement, VehicleGeometry
from ..scenario import Scenario, load_scenario
from .tracking_core import EstimatorInputs, LatestInputs, TrackingCore

__all__ = ["Param", "TRACKING_NODE_PARAMETERS", "SIM_ROBOT_PARAMETERS", "ParameterProblem", "check_values",
           "markdown_table",
           "unknown_parameters", "TrackingSetup", "tracking_setup", "path_from_points"]

_RELIABILITY = ("best_effort", "reliable")
_COMMAND_TYPES = ("auto", "ackermann", "twist")


@dataclass(frozen=True)
class Param:
    """One ROS parameter: its name, default (whose Python type is the ROS type: float → double,
    int → integer, str → string, bool → bool), description, unit, inclusive range for numbers
    and allowed values for strings."""

    name: str
    default: float | int | str | bool
    description: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()

    @property
    def text(self) -> str:
        """The descriptor's description: what it is, its unit and allowed values."""
        out = self.description + (f" [{self.unit}]" if self.unit else "")
        if self.choices:
            out += "; one of: " + ", ".join(repr(c) for c in self.choices)
        return out

    def problem(self, value: Any) -> str | None:
        """Why ``value`` is refused (the checks ROS cannot make: allowed strings, a NaN without a
        range), or None."""
        if self.choices and value not in self.choices:
            return f"parameter {self.name!r} is {value!r}; allowed: {', '.join(map(repr, self.choices))}"
        if isinstance(value, float) and self.low is not None and not (self.low <= value <= self.high):
            return f"parameter {self.name!r} is {value}; allowed: {self.low} to {self.high} {self.unit}".rstrip()
        return None


def _reliability(topic: str) -> Param:
    return Param(f"{topic}_reliability", "best_effort", f"QoS reliability of the {topic} subscription (keep last 5, "
                 "volatile); best_effort accepts every publisher, reliable is needed for lock-step "
                 "acknowledgements", choices=_RELIABILITY)


def _timeout(topic: str) -> Param:
    return Param(f"{topic}_timeout", 0.5, f"stop when no {topic} has come for longer than this", "s", 0.01, 60.0)


#: The tracking node's parameters (``offset-tracking-ros-node``, node name ``offset_tracking``).
TRACKING_NODE_PARAMETERS: tuple[Param, ...] = (
    Param("scenario", "", "scenario TOML file or built-in name: vehicle, implement, law and its gains, speed, "
          "control period ('' = the law and robot parameters below)"),
    Param("law", "", "a law by name with its default gains for this implement ('' = the scenario's, else "
          "optimal_predictive)", choices=("", *LAWS)),
    Param("wheelbase", 1.5, "wheelbase L, without a scenario", "m", 0.1, 20.0),
    Param("steering_limit", 0.6, "steering angle limit, without a scenario", "rad", 0.01, 1.5),
    Param("implement_longitudinal", -2.0, "implement I_s, forward of the rear axle, without a scenario", "m",
          -20.0, 20.0),
    Param("implement_lateral", 0.0, "implement I_y, left of the rear axle, without a scenario", "m", -20.0, 20.0),
    Param("rate", 0.0, "command rate (0 = 1 / the scenario's control period, 20 Hz without)", "Hz", 0.0, 200.0),
    Param("cruise_speed", 0.0, "speed commanded while driving (0 = the scenario's, 1 m/s without)", "m/s", 0.0, 20.0),
    Param("lost_distance", 0.0, "farther from the path is lost: stop (0 = the scenario's, 2 m without)", "m",
          0.0, 100.0),
    Param("stop_steering", "hold", "steering angle while stopped: hold the last one, or zero",
          choices=("hold", "zero")),
    Param("estimator", "auto", "the state estimator between the inputs and the law (docs/field.md): auto = the "
          "scenario's [estimator] (on for a non-ideal plant, off without a scenario), ekf = always (the scenario's "
          "plant models, else the law's), none = the latest inputs held", choices=("auto", "ekf", "none")),
    Param("exact_measurements", False, "the inputs are exact (a simulated robot on the ideal plant, as the "
          "simulator's ideal sensors): the laws that design for it use their exact-measurement design (the NMPC's "
          "and the towed preview law's rate weight; docs/implements.md); false on real sensors"),
    Param("path_source", "file", "where the path comes from: path_file, path_topic (nav_msgs/Path, reliable, "
          "transient local) or the scenario's own", choices=("file", "topic", "scenario")),
    Param("path_file", "", "the path file (CSV, NMEA, GeoJSON, Fields2Cover, rosbag2; docs/real-data.md)"),
    Param("path_format", "", "the path file's format ('' = from its name)", choices=("", *FORMATS)),
    Param("path_topic", "/path", "the nav_msgs/Path topic (path_source topic); a new message replaces the path"),
    Param("path_noise", 0.0, "position noise of a path topic's points: smoothing (0 = interpolate them)", "m",
          0.0, 1.0),
    Param("frame_id", "map", "the path's frame: poses, markers and errors are in it (REP 105 map)"),
    Param("origin_latitude", math.nan, "origin of the local frame for NavSatFix poses when the path has none "
          "(NaN = the path's frame)", "deg"),
    Param("origin_longitude", math.nan, "see origin_latitude", "deg"),
    Param("pose_type", "odometry", "the pose input: nav_msgs/Odometry of the rear-axle centre, or "
          "sensor_msgs/NavSatFix with a separate heading", choices=("odometry", "navsatfix")),
    Param("pose_topic", "", "the pose topic ('' = /odom, or /fix for navsatfix)"),
    _reliability("pose"),
    _timeout("pose"),
    Param("heading_type", "imu", "with navsatfix: the heading input (imu and float64 headings are from true "
          "east, odometry's in the path's frame)", choices=("imu", "odometry", "float64")),
    Param("heading_topic", "/imu", "with navsatfix: the heading topic (an Imu's roll and pitch go to the "
          "estimator)"),
    _reliability("heading"),
    _timeout("heading"),
    Param("attitude_topic", "", "a sensor_msgs/Imu whose roll and pitch go to the estimator (terrain "
          "compensation; QoS as heading_reliability), and its yaw rate where angular_velocity_covariance[8] > 0 "
          "(the gyro); '' = none: the heading topic's when it is an Imu"),
    Param("steering_type", "joint_state", "the measured steering angle: sensor_msgs/JointState (steering_joint), "
          "std_msgs/Float64, or ackermann_msgs/AckermannDriveStamped", choices=("joint_state", "float64", "ackermann")),
    Param("steering_topic", "", "the steering feedback topic ('' = /joint_states, or /steering/measured)"),
    Param("steering_joint", "steering_joint", "the steering joint's name in the JointState"),
    _reliability("steering"),
    _timeout("steering"),
    Param("stamp_source", "header", "input times: header.stamp when set, or the arrival time on the node's clock",
          choices=("header", "receive")),
    Param("command_type", "auto", "the drive command: AckermannDriveStamped, or TwistStamped for ros2_control's "
          "steering controllers (auto = Ackermann when ackermann_msgs is installed)", choices=_COMMAND_TYPES),
    Param("command_topic", "", "the drive command topic ('' = /cmd_ackermann or /cmd_vel)"),
    Param("steering_command_topic", "/steering/command", "the commanded steering angle as std_msgs/Float64 "
          "(held while stopped)"),
    Param("hitch_angle_topic", "/hitch_angle", "with a towed implement (the scenario's implement.towed): its hitch "
          "angle as std_msgs/Float64, rad, tractor heading minus implement heading (docs/implements.md)"),
    Param("shift_topic", "/shift/measured", "with a side-shift (implement.side_shift): its measured position as "
          "std_msgs/Float64, m, + left"),
    Param("shift_command_topic", "/shift/command", "with a side-shift: the shift command as std_msgs/Float64, m, + "
          "left (held while stopped)"),
    Param("diagnostics_period", 1.0, "period of /diagnostics (also published on every change)", "s", 0.05, 60.0),
    Param("markers_period", 1.0, "period of the implement track markers", "s", 0.05, 60.0),
    Param("print_events", False, "print one JSON line per event on stdout (ready, path, pick-up, stop, drive), "
          "for scripts and tests"),
)

#: The simulated robot's parameters (``offset-tracking-sim-robot``, node name ``sim_robot``).
SIM_ROBOT_PARAMETERS: tuple[Param, ...] = (
    Param("scenario", "path1_rear", "scenario TOML file or built-in name: the path, the start, the plant "
          "(actuator, GNSS, slip), speed and periods"),
    Param("seed", -1, "seed of every random effect (-1 = the scenario's)", "", -1, 2**31 - 1),
    Param("mode", "lockstep", "lockstep: /clock waits for each command (deterministic, faster than real time); "
          "realtime: /clock paced at real_time_factor", choices=("lockstep", "realtime")),
    Param("real_time_factor", 1.0, "realtime mode: sim seconds per wall second", "", 0.01, 100.0),
    Param("start_time", 0.0, "sim time of the start (0 = the wall clock's, rounded to a control period)", "s",
          0.0, 1e10),
    Param("max_time", 0.0, "end the run after this long (0 = the scenario's)", "s", 0.0, 1e6),
    Param("frame_id", "map", "frame of the odometry and the path (REP 105 map: the path's local ENU frame)"),
    Param("child_frame_id", "base_link", "the robot's frame, at the rear-axle centre (REP 103)"),
    Param("origin_latitude", 45.76, "latitude of the local frame's origin, for the NavSatFix", "deg", -89.0, 89.0),
    Param("origin_longitude", 3.11, "longitude of the local frame's origin", "deg", -180.0, 180.0),
    Param("odom_topic", "/odom", "nav_msgs/Odometry: the GNSS pose of the rear-axle centre ('' = none)"),
    Param("fix_topic", "/fix", "sensor_msgs/NavSatFix of the rear-axle centre ('' = none)"),
    Param("imu_topic", "/imu", "sensor_msgs/Imu: heading (true east), roll and pitch, yaw rate ('' = none)"),
    Param("attitude_topic", "/imu/attitude", "sensor_msgs/Imu: the scenario's IMU, its roll and pitch with their "
          "noise and bias and its gyro's mean yaw rate since the previous tick, at each control tick (only with "
          "an [imu]; '' = none)"),
    Param("joint_states_topic", "/joint_states", "sensor_msgs/JointState: the steering encoder ('' = none)"),
    Param("steering_joint", "steering_joint", "the steering joint's name"),
    Param("path_topic", "/path", "nav_msgs/Path of the scenario, reliable and transient local ('' = none)"),
    Param("hitch_angle_topic", "/hitch_angle", "std_msgs/Float64: a towed implement's hitch-angle sensor (rad), at "
          "each control tick (only with implement.towed; '' = none)"),
    Param("shift_topic", "/shift/measured", "std_msgs/Float64: a side-shift's position sensor (m, + left), at each "
          "control tick (only with implement.side_shift; '' = none)"),
    Param("shift_command_topic", "/shift/command", "std_msgs/Float64: the side-shift command taken (its latest "
          "value, held; the centre before the first)"),
    Param("command_type", "auto", "the drive command taken (auto = Ackermann when ackermann_msgs is installed)",
          choices=_COMMAND_TYPES),
    Param("command_topic", "", "the drive command topic ('' = /cmd_ackermann or /cmd_vel)"),
    Param("steering_command_topic", "/steering/command", "std_msgs/Float64 steering command, used when a "
          "TwistStamped says v = 0 (it cannot carry an angle then)"),
    Param("stopped_steering", "hold", "a TwistStamped with v = 0: hold the Float64 steering command, or centre "
          "the wheels as ros2_control does", choices=("hold", "centre")),
    Param("command_timeout", 0.5, "no command for this long (sim time): speed 0, steering held", "s", 0.01, 60.0),
    Param("lock_timeout", 2.0, "lockstep: the longest wall-clock wait for a tick's command before going on", "s",
          0.05, 60.0),
    Param("wait_for_tracker", 30.0, "lockstep: wall-clock wait at the start for the tracking node", "s", 0.0, 600.0),
    Param("pose_outage_start", -1.0, "withhold the pose (odometry, fix, imu) from this sim time since the start "
          "(negative = never): to test a watchdog", "s", -1.0, 1e6),
    Param("pose_outage_duration", 0.0, "for this long", "s", 0.0, 1e6),
    Param("nonfinite_pose_at", -1.0, "publish one pose with NaN coordinates at this time since the start "
          "(negative = never)", "s", -1.0, 1e6),
    Param("log_file", "", "write the run's log (the true errors, the commands) to this CSV at the end"),
    Param("print_events", False, "print one JSON line per event on stdout (ready, result), for scripts and tests"),
)


def markdown_table(table: Sequence[Param]) -> str:
    """The parameters as a Markdown table (name, type, default, unit and range, what it is): the
    tables of ``docs/ros2.md``."""
    kinds = {bool: "bool", int: "integer", float: "double", str: "string"}
    rows = ["| parameter | type | default | unit, range | what it is |", "| --- | --- | --- | --- | --- |"]
    for p in table:
        default = repr(p.default) if isinstance(p.default, str) else str(p.default).lower()
        bounds = f"{p.low:g} to {p.high:g}" if p.low is not None else ""
        unit = ", ".join(x for x in (p.unit, bounds) if x)
        what = p.description + ("; one of: " + ", ".join(f"`{c}`" if c else "`''`" for c in p.choices)
                                if p.choices else "")
        rows.append(f"| `{p.name}` | {kinds[type(p.default)]} | `{default}` | {unit} | {what.replace('|', '/')} |")
    return "\n".join(rows)


class ParameterProblem(ValueError):
    """Parameters that cannot be used; the message names every one."""


def check_values(values: Mapping[str, Any], table: Sequence[Param]) -> list[str]:
    """The problems of ``values`` against ``table`` that ROS does not check itself."""
    return [p for param in table if (p := param.problem(values[param.name])) is not None]


def unknown_parameters(given: Iterable[str], table: Sequence[Param], known: Iterable[str] = ()) -> list[str]:
    """A message per name of ``given`` that is neither in ``table`` nor in ``known`` (a typo, a
    parameter of another node), with the nearest declared names."""
    names = list(dict.fromkeys([p.name for p in table] + list(known)))
    out = []
    for name in sorted(set(given) - set(names)):
        near = difflib.get_close_matches(name, names, n=2)
        out.append(f"unknown parameter {name!r}" + (f" (did you mean {' or '.join(map(repr, near))}?)" if near else ""))
    return out


def path_from_points(points: np.ndarray, noise: float = 0.0) -> tuple[Path, list[str]]:
    """A path through the (x, y) points of a planned path (m, in order): cleaned as a path file's
    points are (duplicates, reversals, gaps; :func:`~offset_tracking.io.paths.clean_points`) and
    fitted (interpolated for ``noise`` 0, smoothed for σ ``noise`` m). Returns the path and what the
    cleaning repaired."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if not np.all(np.isfinite(pts)):
        raise ValueError("the path has non-finite points")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # returned instead, for the node's log
        cleaned, repairs = clean_points(pts)
        if len(cleaned) < 2:
            raise ValueError(f"the path needs 2 distinct points, it has {len(cleaned)}")
        return Path.from_points(cleaned, noise=noise), list(repairs)


@dataclass
class TrackingSetup:
    """What the tracking node's parameters build, before its path is known (a topic's comes later).

    Parameters
    ----------
    values : dict
        The parameters' values.
    scenario : Scenario or None
        The scenario given.
    controller : Controller
        The law.
    rate : float
        Command rate (Hz).
    cruise_speed, lost_distance : float
        m/s, m.
    path : Path or None
        The path from the file or the scenario (None: from the topic).
    frame : LocalFrame or None
        For NavSatFix poses and true headings: the path file's, or the origin given.
    """

    values: dict[str, Any]
    scenario: Scenario | None
    controller: Controller
    rate: float
    cruise_speed: float
    lost_distance: float
    path: Path | None
    frame: LocalFrame | None

    def core(self, path: Path) -> TrackingCore:
        """The :class:`TrackingCore` for ``path``.

        Parameters
        ----------
        path : Path
            The path to follow (local frame of the poses).

        Returns
        -------
        TrackingCore
            The core with this setup's law, speed, timeouts, frame and estimator.
        """
        v = self.values
        navsat = v["pose_type"] == "navsatfix"
        return TrackingCore(path, self.controller, cruise_speed=self.cruise_speed, pose_timeout=v["pose_timeout"],
                            steering_timeout=v["steering_timeout"],
                            heading_timeout=v["heading_timeout"] if navsat else None,
                            lost_distance=self.lost_distance, stop_steering=v["stop_steering"], frame=self.frame,
                            estimator=self.estimator(), exact_measurements=v["exact_measurements"])

    def estimator(self) -> EstimatorInputs | LatestInputs:
        """What the core puts between its inputs and the law (the ``estimator`` parameter).

        Returns
        -------
        EstimatorInputs or LatestInputs
            The scenario's state estimator (``auto``: when its plant is not ideal; ``ekf``: always,
            with the law's robot and :class:`EstimatorParams` defaults without a scenario), or the
            latest inputs held (``none``, or ``auto`` without a scenario or on an ideal plant).
        """
        kind, scenario, law = self.values["estimator"], self.scenario, self.controller
        if kind == "none" or (kind == "auto" and scenario is None):
            return LatestInputs()
        if scenario is not None:
            changes: dict[str, Any] = {"estimator": {"kind": kind}}
            if self.values.get("cruise_speed"):  # the speed driven: the position noise's default follows it
                changes["simulation"] = {**scenario.simulation.model_dump(), "speed": self.values["cruise_speed"]}
            estimator = scenario.with_changes(**changes).build_estimator()
            return LatestInputs() if estimator is None else EstimatorInputs(estimator)
        actuator = getattr(law, "actuator", None) or ActuatorParams()
        return EstimatorInputs(Estimator(EstimatorParams(), law.geometry.wheelbase, actuator,
                                         limit=law.geometry.steering_limit))


def _controller(values: Mapping[str, Any], scenario: Scenario | None, rate: float) -> Controller:
    if scenario is not None:
        if abs(scenario.simulation.control_period * rate - 1.0) > 1e-9:
            scenario = scenario.with_changes(simulation={"control_period": 1.0 / rate})
        law = values["law"]
        return scenario.build_controller(scenario.params_for(law) if law and law != scenario.controller.law else None)
    implement = Implement(values["implement_longitudinal"], values["implement_lateral"])
    geometry = VehicleGeometry(values["wheelbase"], values["steering_limit"])
    return make_controller(default_params(values["law"] or "optimal_predictive", implement), geometry, implement,
                           control_period=1.0 / rate)


def tracking_setup(values: Mapping[str, Any]) -> TrackingSetup:
    """Check the tracking node's parameters and build its law, and its path when it comes from a
    file or the scenario.

    Parameters
    ----------
    values : mapping
        A value for every name of :data:`TRACKING_NODE_PARAMETERS` (missing ones take the default).

    Returns
    -------
    TrackingSetup
        The law, rates, speeds, path and frame.

    Raises
    ------
    ParameterProblem
        Naming every parameter that cannot be used (and a path file or scenario that cannot be read).
    """
    v = {p.name: p.default for p in TRACKING_NODE_PARAMETERS} | dict(values)
    problems = check_values(v, TRACKING_NODE_PARAMETERS)
    source = v["path_source"]
    if source == "file" and not v["path_file"]:
        problems.append("path_source 'file' needs path_file")
    if source == "scenario" and not v["scenario"]:
        problems.append("path_source 'scenario' needs scenario")
    lat, lon = v["origin_latitude"], v["origin_longitude"]
    if math.isfinite(lat) != math.isfinite(lon) or (math.isfinite(lat) and not (abs(lat) <= 89 and abs(lon) <= 180)):
        problems.append(f"origin_latitude / origin_longitude must be both NaN, or a position (got {lat}, {lon})")
    if problems:
        raise ParameterProblem("; ".join(problems))
    try:
        scenario = load_scenario(v["scenario"]) if v["scenario"] else None
        sim = scenario.simulation if scenario is not None else None
        rate = v["rate"] or (1.0 / sim.control_period if sim is not None else 20.0)
        controller = _controller(v, scenario, rate)
        path, frame = None, None
        if source == "file":
            loaded = load_path(v["path_file"], v["path_format"] or None)
            path, frame = loaded.path, loaded.frame
        elif source == "scenario":
            path = scenario.build_path()
    except (OSError, ValueError) as exc:  # a scenario or path file that cannot be used says why
        raise ParameterProblem(str(exc)) from None
    if frame is None and math.isfinite(lat):
        frame = LocalFrame.around(lat, lon)
    if v["pose_type"] == "navsatfix" and frame is None:
        raise ParameterProblem("pose_type 'navsatfix' needs a geographic frame: the path has none (local x/y); "
                               "set origin_latitude and origin_longitude")
    return TrackingSetup(v, scenario, controller, rate, v["cruise_speed"] or (sim.speed if sim else 1.0),
                         v["lost_distance"] or (sim.lost_distance if sim else 2.0), path, frame)
