"""The tracking node's decisions, in plain Python: no ROS here, so all of it is tested without ROS.

Inputs (times in s on the node's clock, SI units, the path's local frame: x east, y north, heading
rad counter-clockwise from +x, REP 103) go through three stages::

    on_pose / on_fix / on_heading / on_steering / on_speed / on_attitude
        │  checked: a non-finite value is refused (and stops the robot until a good one comes);
        │  the Watchdog records when each watched input last had a value
        ▼
    estimator (LatestInputs by default: the latest value of each input, held)
        │  estimate(now) → the pose of O, the time it was measured, the steering angle
        ▼
    controllers.Observer (the simulator's own observation builder) → the law → DriveCommand

The estimator is the seam for a state estimator (GNSS latency, slip, terrain compensation): any
object with the methods of :class:`LatestInputs` can be given to :class:`TrackingCore`; it is told
every measurement and every command sent, and returns the state the law acts on.
:class:`EstimatorInputs` puts the simulator's own state estimator
(:class:`~offset_tracking.estimation.Estimator`) there: fed the same inputs in the same order, the
core then decides exactly as :func:`~offset_tracking.simulation.simulate` does.

**Stopping.** The core commands a stop (speed 0) when the pose, the steering angle or (with a
separate heading input) the heading has not been received for longer than its timeout, when an
input is not finite, or when the controller reports ``lost_path``, ``invalid_input``,
``stale_input`` or ``end_of_path``. While stopped the steering angle is *held* at the last command
sent while driving (``stop_steering="hold"``, the default: a stopped robot has no reason to swing
its wheels, and a hydraulic axle returning to centre under load moves the implement; before any
command was sent, e.g. by a node restarted mid-run, the measured angle) or set to 0 (``"zero"``).
It drives again as soon as every input is fresh and the law is back to a driving status; every
command says why it is what it is.

**Implements that move** (docs/implements.md). With a towed implement the core also needs the
hitch angle (:meth:`on_hitch_angle`), with a side-shift its position (:meth:`on_shift`), each
watched with ``implement_timeout``; the working point is then computed from the estimated pose,
the hitch angle and the shift (:func:`~offset_tracking.plant.vehicle.working_point`), and the
command carries the side-shift law's shift (:attr:`DriveCommand.shift`, held while stopped).

**Picking the path up.** The first pose after a (re)start or a new path is placed on the path by
:meth:`Observer.pick_up`: the nearest foot point in the robot's own direction, so a node restarted
mid-run resumes where the robot is, never on a parallel pass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Protocol

from ..controllers import Controller, Observer, Status
from ..estimation import Estimate as StateEstimate
from ..estimation import Estimator as StateEstimator
from ..geometry.geo import LocalFrame, true_to_grid_heading
from ..geometry.path import Path
from ..plant.vehicle import Pose, working_point

__all__ = ["Watchdog", "DriveCommand", "Estimate", "Estimator", "LatestInputs", "EstimatorInputs", "TrackingCore",
           "STOP_STATUSES"]

#: Controller statuses on which the core stops the robot.
STOP_STATUSES = frozenset({Status.LOST_PATH, Status.INVALID_INPUT, Status.STALE_INPUT, Status.END_OF_PATH})


class Watchdog:
    """When each input was last received, against its timeout.

    Parameters
    ----------
    timeouts : mapping of str to float
        Input name → the longest time (s) it may go without a value before the robot must stop
        (e.g. ``{"pose": 0.5, "steering": 0.3}``).
    """

    def __init__(self, timeouts: Mapping[str, float]) -> None:
        for name, timeout in timeouts.items():
            if not (math.isfinite(timeout) and timeout > 0):
                raise ValueError(f"watchdog timeout of {name!r} must be > 0 s, got {timeout}")
        self.timeouts = dict(timeouts)
        self._last: dict[str, float] = {}

    def feed(self, name: str, t: float) -> None:
        """Input ``name`` had a value at time ``t`` (s)."""
        if name not in self.timeouts:
            raise KeyError(f"unknown watchdog input {name!r}; known: {', '.join(self.timeouts)}")
        self._last[name] = float(t)

    def clear(self) -> None:
        """Forget every input (as if none had been received)."""
        self._last.clear()

    def last(self, name: str) -> float | None:
        """Time (s) of the last value of ``name``, or None."""
        return self._last.get(name)

    def reasons(self, now: float) -> list[str]:
        """Why the inputs are not fit to drive at time ``now`` (s): one string per stale or missing
        input; empty when all are fresh."""
        out = []
        for name, timeout in self.timeouts.items():
            last = self._last.get(name)
            if last is None:
                out.append(f"{name}: no message received yet")
            elif now - last > timeout:
                out.append(f"{name}: stale, last value {now - last:.3f} s ago (timeout {timeout:g} s)")
        return out


@dataclass(frozen=True)
class DriveCommand:
    """What to publish, and what the law saw.

    Parameters
    ----------
    steering_angle : float
        rad, left-positive.
    speed : float
        m/s; 0 when stopped.
    status : str
        The controller's status, or ``stale_input`` / ``invalid_input`` from the input checks.
    reason : str
        Why (empty when driving normally).
    stopped : bool
        Whether this is a stop.
    implement_error, lateral_error, heading_error : float
        e_I (m), the rear axle's lateral error (m) and its heading error (rad) the law saw; NaN when
        no observation was made (a stop on the inputs).
    s, implement_s : float
        Arc lengths (m) of the rear axle's and the implement's foot points; NaN likewise.
    shift : float
        The side-shift command (m, + left; docs/implements.md); NaN without a side-shift, held
        while stopped.
    """

    steering_angle: float
    speed: float
    status: str
    reason: str
    stopped: bool
    implement_error: float = math.nan
    lateral_error: float = math.nan
    heading_error: float = math.nan
    s: float = math.nan
    implement_s: float = math.nan
    shift: float = math.nan


@dataclass(frozen=True)
class Estimate:
    """The state the law acts on: the pose of O (m, m, rad; local frame), the time (s) that pose
    was measured (its age is reported to the law), the steering angle δ_m (rad), and the state
    estimator's own estimate (``Observation.estimate``: its slip model and prediction over the
    dead time), if any."""

    pose: Pose
    pose_time: float
    steering: float
    state: StateEstimate | None = None


class Estimator(Protocol):
    """What :class:`TrackingCore` needs of an estimator (see :class:`LatestInputs`)."""

    def reset(self) -> None: ...  # noqa: D102

    def position(self, t: float, x: float, y: float) -> None: ...  # noqa: D102

    def heading(self, t: float, heading: float) -> None: ...  # noqa: D102

    def encoder(self, t: float, angle: float) -> None: ...  # noqa: D102

    def speed(self, t: float, speed: float) -> None: ...  # noqa: D102

    def attitude(self, t: float, roll: float, pitch: float, yaw_rate: float = math.nan) -> None: ...  # noqa: D102

    def command(self, t: float, angle: float, speed: float | None = None) -> None: ...  # noqa: D102

    def estimate(self, now: float) -> Estimate | None: ...  # noqa: D102


class LatestInputs:
    """The default estimator: the latest value of each input, held until the next one (what the
    simulator's controller sees: the latest GNSS fix and the encoder's reading). Every method
    takes finite values only (the core checks them first).

    The measured speed, the roll and pitch and the commands are kept (``last_speed``,
    ``last_attitude``, ``last_command``: (t, value...) or None) for diagnostics and for an
    estimator built on this one; they do not change the estimate.
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget every input."""
        self._position: tuple[float, float, float] | None = None
        self._heading = math.nan
        self._steering = math.nan
        self.last_speed: tuple[float, float] | None = None
        self.last_attitude: tuple[float, float, float] | None = None
        self.last_command: tuple[float, float] | None = None

    def position(self, t: float, x: float, y: float) -> None:
        """A position of O (m, local frame) measured at time ``t`` (s)."""
        self._position = (float(t), float(x), float(y))

    def heading(self, t: float, heading: float) -> None:
        """A heading (rad, local frame) measured at time ``t`` (s)."""
        self._heading = float(heading)

    def encoder(self, t: float, angle: float) -> None:
        """The steering encoder's reading δ_m (rad) at time ``t`` (s)."""
        self._steering = float(angle)

    def speed(self, t: float, speed: float) -> None:
        """The measured forward speed (m/s) at time ``t`` (s)."""
        self.last_speed = (float(t), float(speed))

    def attitude(self, t: float, roll: float, pitch: float, yaw_rate: float = math.nan) -> None:
        """The body's roll and pitch (rad, REP 103) at time ``t`` (s), e.g. from an IMU on a slope
        (the yaw rate is not used without an estimator)."""
        self.last_attitude = (float(t), float(roll), float(pitch))

    def command(self, t: float, angle: float, speed: float | None = None) -> None:
        """The steering command (rad) sent at time ``t`` (s), with the speed commanded (m/s)."""
        self.last_command = (float(t), float(angle))

    def estimate(self, now: float) -> Estimate | None:
        """The latest position, heading and steering angle, or None before a position has come."""
        if self._position is None:
            return None
        t, x, y = self._position
        return Estimate(Pose(x, y, self._heading), t, self._steering)


class EstimatorInputs:
    """The state estimator of the simulator (:class:`~offset_tracking.estimation.Estimator`) behind
    the methods of :class:`LatestInputs`, so that the core feeds it as the simulator does.

    The inputs are kept as they come and handed to the estimator at the next :meth:`estimate`, in
    the simulator's order: the latest speed (the speed commanded while none is measured: a
    NavSatFix carries none), the roll, pitch and yaw-rate readings, the encoder readings, then each new
    position with the latest heading as a fix taken at its time (a position before any heading
    waits for one); the commands go to it at once. Times are counted from the first
    whole second an input came at and rounded to the microsecond (a node's clock, 1.7e9 s since the
    epoch, carries only 0.2 µs as a float; the estimator matches times to better than that). The
    estimate at ``now`` is kept: asking again at the same time returns it.

    Parameters
    ----------
    estimator : Estimator
        The state estimator (e.g. :meth:`Scenario.build_estimator`).
    """

    def __init__(self, estimator: StateEstimator) -> None:
        self.estimator = estimator
        self.reset()

    def reset(self) -> None:
        """Forget every input and the estimator's state."""
        self.estimator.reset()
        self._origin: float | None = None
        self._positions: list[tuple[float, float, float]] = []
        self._heading: tuple[float, float] | None = None
        self._encoders: list[tuple[float, float]] = []
        self._attitudes: list[tuple[float, float, float, float]] = []
        self._speed: tuple[float, float] | None = None
        self._measured = False
        self._commanded_speed: float | None = None
        self._last: tuple[float, Estimate] | None = None
        self.last_speed: tuple[float, float] | None = None
        self.last_attitude: tuple[float, float, float] | None = None
        self.last_command: tuple[float, float] | None = None

    def _time(self, t: float) -> float:
        if self._origin is None:
            self._origin = float(math.floor(t))
        return round((t - self._origin) * 1e6) / 1e6

    def position(self, t: float, x: float, y: float) -> None:
        """A position of O (m, local frame) measured at time ``t`` (s): a fix taken then."""
        self._positions.append((self._time(t), float(x), float(y)))

    def heading(self, t: float, heading: float) -> None:
        """A heading (rad, local frame) measured at time ``t`` (s)."""
        self._heading = (self._time(t), float(heading))

    def encoder(self, t: float, angle: float) -> None:
        """The steering encoder's reading δ_m (rad) at time ``t`` (s)."""
        self._encoders.append((self._time(t), float(angle)))

    def speed(self, t: float, speed: float) -> None:
        """The measured forward speed (m/s) at time ``t`` (s)."""
        self._speed = (self._time(t), float(speed))
        self._measured = True
        self.last_speed = (float(t), float(speed))

    def attitude(self, t: float, roll: float, pitch: float, yaw_rate: float = math.nan) -> None:
        """The body's roll and pitch (rad, REP 103) at time ``t`` (s): the terrain compensation;
        and the gyro's yaw rate (rad/s, the mean since its previous reading; NaN: none)."""
        self._attitudes.append((self._time(t), float(roll), float(pitch), float(yaw_rate)))
        self.last_attitude = (float(t), float(roll), float(pitch))

    def command(self, t: float, angle: float, speed: float | None = None) -> None:
        """The steering command (rad) sent at time ``t`` (s): it drives the estimator's actuator
        model; the speed commanded (m/s) is the estimator's speed while none is measured."""
        self.estimator.command(self._time(t), angle)
        self.last_command = (float(t), float(angle))
        if speed is not None and math.isfinite(speed):
            self._commanded_speed = float(speed)

    def estimate(self, now: float) -> Estimate | None:
        """The estimator's state at ``now`` (the pose brought to now: its age is 0), or None before
        the first fix."""
        pending = self._positions or self._encoders or self._attitudes or self._speed is not None
        if self._last is not None and self._last[0] == now and not pending:
            return self._last[1]
        est = self.estimator
        if self._speed is not None:
            est.speed(*self._speed)
            self._speed = None
        elif not self._measured and self._commanded_speed is not None:  # no speed input: the one commanded
            est.speed(self._time(now), self._commanded_speed)
        for t, roll, pitch, yaw_rate in self._attitudes:
            est.imu(t, roll, pitch)
            if math.isfinite(yaw_rate):
                est.gyro(t, yaw_rate)
        for reading in self._encoders:
            est.encoder(*reading)
        self._attitudes, self._encoders = [], []
        if self._heading is not None:
            heading = self._heading[1]
            for t, x, y in self._positions:
                est.fix(t, x, y, heading, defer_update=True)  # (its update at the next step: split)
            self._positions = []
        state = est.estimate(self._time(now))
        if state is None:
            return None
        out = Estimate(Pose(state.x, state.y, state.heading), float(now), state.steering, state)
        self._last = (now, out)
        return out


class TrackingCore:
    """Keeps the inputs, projects the pose, runs the controller, and stops the robot when it must
    (see the module docstring).

    Parameters
    ----------
    path : Path
        The reference path, in the local frame of the poses.
    controller : Controller
        Any law (its ``geometry`` and ``implement`` describe the robot).
    cruise_speed : float
        Speed commanded while driving (m/s, > 0); it is also the speed the law is told, as in the
        simulator (the measured speed goes to the estimator).
    pose_timeout, steering_timeout : float
        s without a pose / steering value before stopping.
    heading_timeout : float, optional
        With a separate heading input (a NavSatFix pose, heading from an IMU or a dual-antenna
        receiver), s without a heading before stopping; None when the pose carries its heading.
    lost_distance : float
        m from the path beyond which the robot is lost (the controller then reports ``lost_path``
        and the core stops).
    stop_steering : {"hold", "zero"}
        The steering angle sent while stopped.
    frame : LocalFrame, optional
        For :meth:`on_fix` (latitude/longitude) and true headings.
    estimator : Estimator, optional
        What turns the measurements into the state the law acts on; default :class:`LatestInputs`.
    implement_timeout : float, default 0.5
        With an implement that moves (the controller's ``implement.towed`` or ``.side_shift``), s
        without a hitch angle (:meth:`on_hitch_angle`) or a shift position (:meth:`on_shift`)
        before stopping.
    exact_measurements : bool, default False
        Whether the inputs are exact (a simulated robot on the ideal plant): the law is prepared
        for them as the simulator prepares it (:meth:`~offset_tracking.controllers.base.Controller.prepare`,
        :meth:`~offset_tracking.scenario.Scenario.measurements_exact`); False for real sensors.
    """

    def __init__(self, path: Path, controller: Controller, *, cruise_speed: float = 1.0,
                 pose_timeout: float = 0.5, steering_timeout: float = 0.5, heading_timeout: float | None = None,
                 lost_distance: float = 2.0, stop_steering: str = "hold", frame: LocalFrame | None = None,
                 estimator: Estimator | None = None, implement_timeout: float = 0.5,
                 exact_measurements: bool = False) -> None:
        if not (math.isfinite(cruise_speed) and cruise_speed > 0):
            raise ValueError(f"cruise_speed must be > 0 m/s, got {cruise_speed}")
        if stop_steering not in ("hold", "zero"):
            raise ValueError(f"stop_steering must be 'hold' or 'zero', got {stop_steering!r}")
        if not (math.isfinite(lost_distance) and lost_distance > 0):
            raise ValueError(f"lost_distance must be > 0 m, got {lost_distance}")
        self.controller = controller
        self.implement = controller.implement
        self.exact_measurements = bool(exact_measurements)
        self.cruise_speed = float(cruise_speed)
        self.stop_steering = stop_steering
        self.frame = frame
        self.lost_distance = float(lost_distance)
        self.estimator: Estimator = estimator if estimator is not None else LatestInputs()
        timeouts = {"pose": pose_timeout, "steering": steering_timeout}
        self.separate_heading = heading_timeout is not None
        if self.separate_heading:
            timeouts["heading"] = heading_timeout
        if self.implement.towed is not None:
            timeouts["hitch_angle"] = implement_timeout
        if self.implement.side_shift is not None:
            timeouts["shift"] = implement_timeout
        self.watchdog = Watchdog(timeouts)
        self.set_path(path)

    def reset(self) -> None:
        """Forget every input, the controller's state and where the robot was on the path."""
        self.controller.reset()
        self.estimator.reset()
        self.watchdog.clear()
        self._observer = Observer(self.path, self.implement, self.lost_distance)
        self._fix: tuple[float, float] | None = None  # the latest valid (latitude, longitude)
        self._invalid: dict[str, str] = {}
        self._held: float | None = None
        self._measured_steering = 0.0
        self._hitch_angle = math.nan
        self._shift = math.nan
        self._held_shift = math.nan if self.implement.side_shift is None else 0.0
        self._start: float | None = None
        #: (rear_s, implement_s) where the path was picked up (m), None until the first pose.
        self.picked_up: tuple[float, float] | None = None

    def set_path(self, path: Path) -> None:
        """Follow a new path from now on (everything else is :meth:`reset` too); the law gets ready
        for it at the cruise speed (:meth:`~offset_tracking.controllers.base.Controller.prepare`:
        the NMPC builds its problem, the preview law its nominal), so that the first command is on
        time."""
        self.path = path
        self.reset()
        self.controller.prepare(path, self.cruise_speed, self.exact_measurements)

    # ---- inputs ---------------------------------------------------------------------------

    def _accept(self, name: str, t: float, values: tuple[float, ...], what: str) -> bool:
        if all(math.isfinite(v) for v in values) and math.isfinite(t):
            self._invalid.pop(name, None)
            self.watchdog.feed(name, t)
            return True
        self._invalid[name] = f"{name}: non-finite {what} {tuple(values)} at t = {t}"
        return False

    def on_pose(self, t: float, x: float, y: float, heading: float | None = None) -> bool:
        """A pose of O measured at time ``t`` (s): x, y (m, local frame) and heading (rad; None with
        a separate heading input). Returns whether it was accepted (finite)."""
        if heading is None and not self.separate_heading:
            self._invalid["pose"] = "pose: no heading, and the core has no separate heading input"
            return False
        values = (x, y) if heading is None else (x, y, heading)
        if not self._accept("pose", t, values, "pose"):
            return False
        self.estimator.position(t, x, y)
        if heading is not None:
            self.estimator.heading(t, heading)
        return True

    def on_fix(self, t: float, latitude: float, longitude: float) -> bool:
        """A GNSS fix (degrees, WGS84) of O taken at time ``t``: converted with ``frame`` to the local
        frame. A fix without a position (NaN, ``status < 0``) must be passed as NaN to stop the
        robot. Returns whether it was accepted."""
        if self.frame is None:
            raise ValueError("on_fix needs the core's frame (a LocalFrame) to convert latitude/longitude")
        if math.isfinite(latitude) and math.isfinite(longitude) and abs(latitude) <= 90 and abs(longitude) <= 180:
            x, y = self.frame.to_local(latitude, longitude)
            self._fix = (float(latitude), float(longitude))
        else:
            x = y = math.nan
        return self.on_pose(t, float(x), float(y), None)

    def on_heading(self, t: float, heading: float, true_heading: bool = False) -> bool:
        """A heading (rad, counter-clockwise from +x east) at time ``t`` from a separate source
        (only with ``heading_timeout`` set). ``true_heading``: counter-clockwise from *true* east
        (an IMU's REP 103 ENU yaw, a dual-antenna receiver's), converted to the frame's grid at the
        latest fix (:func:`~offset_tracking.geometry.geo.true_to_grid_heading`; at the frame's
        origin before the first fix); else already in the path's local frame (odometry). Returns
        whether it was accepted."""
        if not self.separate_heading:
            raise ValueError("on_heading needs a core built with heading_timeout (a separate heading input)")
        if true_heading and math.isfinite(heading):
            if self.frame is None:
                raise ValueError("on_heading(true_heading=True) needs the core's frame (a LocalFrame)")
            lat, lon = self._fix if self._fix is not None else self.frame.to_geographic(0.0, 0.0)
            heading = float(true_to_grid_heading(self.frame, heading, lat, lon))
        if not self._accept("heading", t, (heading,), "heading"):
            return False
        self.estimator.heading(t, heading)
        return True

    def on_steering(self, t: float, angle: float) -> bool:
        """The measured steering angle δ_m (rad) at time ``t``. Returns whether it was accepted."""
        if not self._accept("steering", t, (angle,), "steering angle"):
            return False
        self._measured_steering = float(angle)
        self.estimator.encoder(t, angle)
        return True

    def on_speed(self, t: float, speed: float) -> None:
        """The measured forward speed (m/s) at time ``t``, for the estimator; non-finite values are
        ignored."""
        if math.isfinite(speed) and math.isfinite(t):
            self.estimator.speed(t, speed)

    def on_attitude(self, t: float, roll: float, pitch: float, yaw_rate: float = math.nan) -> None:
        """The body's roll and pitch (rad, REP 103; an IMU's) at time ``t``, for the estimator
        (terrain compensation), and its gyro's yaw rate (rad/s, the mean since the previous
        reading; NaN: none); a reading with neither finite roll and pitch nor a finite yaw rate is
        ignored (a gyro-only Imu gives its yaw rate alone)."""
        if not math.isfinite(t):
            return
        if not (math.isfinite(roll) and math.isfinite(pitch)):
            roll = pitch = math.nan
            if not math.isfinite(yaw_rate):
                return
        if math.isfinite(yaw_rate):
            self.estimator.attitude(t, roll, pitch, yaw_rate)
        else:  # (an estimator written for roll and pitch only keeps working)
            self.estimator.attitude(t, roll, pitch)

    def on_hitch_angle(self, t: float, angle: float) -> bool:
        """A towed implement's measured hitch angle ψ (rad, tractor heading minus implement heading)
        at time ``t``. Returns whether it was accepted (finite)."""
        if not self._accept("hitch_angle", t, (angle,), "hitch angle"):
            return False
        self._hitch_angle = float(angle)
        return True

    def on_shift(self, t: float, position: float) -> bool:
        """The side-shift's measured position σ (m, + left) at time ``t``. Returns whether it was
        accepted (finite)."""
        if not self._accept("shift", t, (position,), "shift position"):
            return False
        self._shift = float(position)
        return True

    # ---- one control step -----------------------------------------------------------------

    def _stop(self, status: str, reason: str, **errors: float) -> DriveCommand:
        angle = 0.0
        if self.stop_steering == "hold":
            angle = self._held
            if angle is None:  # nothing sent while driving yet (a node restarted mid-run): the wheels' angle
                angle = self._measured_steering
        return DriveCommand(angle, 0.0, status, reason, True, **errors, shift=self._held_shift)

    def _decide(self, now: float) -> DriveCommand:
        if self._start is None:
            self._start = now
        problems = list(self._invalid.values())
        if problems:
            return self._stop(Status.INVALID_INPUT.value, "; ".join(problems))
        stale = self.watchdog.reasons(now)
        if stale:
            return self._stop(Status.STALE_INPUT.value, "; ".join(stale))
        est = self.estimator.estimate(now)
        if est is None or not math.isfinite(est.pose.heading):
            return self._stop(Status.INVALID_INPUT.value, "heading: no value yet")
        implement = self.implement
        moving = implement.towed is not None or implement.side_shift is not None
        if moving:
            missing = [name for name, value, needed in (("hitch angle", self._hitch_angle, implement.towed),
                                                        ("shift position", self._shift, implement.side_shift))
                       if needed is not None and not math.isfinite(value)]
            if missing:
                return self._stop(Status.INVALID_INPUT.value, " and ".join(missing) + ": no value yet")
        if self.picked_up is None:
            self.picked_up = self._observer.pick_up(est.pose)
        if moving:  # the working point from the pose, the hitch angle and the shift
            point = working_point(implement, est.pose, self._hitch_angle,
                                  self._shift if implement.side_shift is not None else 0.0)
            rear, imp = self._observer.project(est.pose, point)
            obs = self._observer.observation(rear, imp, est.pose, est.steering, self.cruise_speed, now - self._start,
                                             now - est.pose_time, estimate=est.state)
            obs.hitch_angle, obs.shift_position = self._hitch_angle, self._shift
        else:
            obs = self._observer.observe(est.pose, est.steering, self.cruise_speed, now - self._start,
                                         now - est.pose_time, estimate=est.state)
        errors = {"implement_error": obs.implement_error, "lateral_error": obs.lateral_error,
                  "heading_error": obs.heading_error, "s": obs.s, "implement_s": obs.implement_s}
        cmd = self.controller.compute(obs)
        if cmd.shift is not None and implement.side_shift is not None:
            self._held_shift = cmd.shift
        if cmd.status in STOP_STATUSES:
            return self._stop(cmd.status.value, cmd.detail or cmd.status.value, **errors)
        self._held = cmd.steering_angle
        return DriveCommand(cmd.steering_angle, self.cruise_speed, cmd.status.value, cmd.detail, False, **errors,
                            shift=self._held_shift)

    def step(self, now: float) -> DriveCommand:
        """The command at time ``now`` (s, the node's clock); the estimator is told it."""
        out = self._decide(now)
        self.estimator.command(now, out.steering_angle, speed=out.speed)
        return out

