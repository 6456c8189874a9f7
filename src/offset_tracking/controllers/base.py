"""The interface every steering law shares: observation in, steering command out, ``reset()``.

A controller sees only what a real robot measures (the errors from the projection, the curvature
of the known path ahead, the measured steering angle, the speed); it never sees the true state.
The shared :meth:`Controller.compute` does the checks every law needs (non-finite input, lost
path, end of path, final saturation, never NaN) and calls the law's own :meth:`Controller._steer`.

A law of the registry (:data:`offset_tracking.controllers.LAWS`) is a :class:`Law`: it names its
parameter model (:class:`LawParams`) and is built uniformly as ``Law(params, geometry,
implement, actuator, control_period)``, the last two being the plant model that a model-based law
believes (the NMPC, the preview law) and the others ignore.
"""

from __future__ import annotations

import enum
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Callable, ClassVar, Mapping

from ..estimation import Estimate
from ..geometry.path import Path
from ..parameters import Parameters
from ..plant.actuator import ActuatorParams
from ..plant.vehicle import Implement, VehicleGeometry

__all__ = ["Status", "Observation", "SteeringCommand", "Controller", "LawParams", "Law"]


class Status(str, enum.Enum):
    """Health of one control step: the ``status`` of a :class:`SteeringCommand` (its value is the
    text the logs record).

    Attributes
    ----------
    OK
        ``"ok"``: nothing to report.
    SATURATED
        ``"saturated"``: the law asked for more than the steering limit; clipped.
    SINGULAR
        ``"singular"``: singular geometry (α → 0, 1 − γ I_y → 0, |θ̃| → π/2); inputs clipped.
    INVALID_INPUT
        ``"invalid_input"``: a NaN or infinite measurement; last command held.
    LOST_PATH
        ``"lost_path"``: the robot is farther from the path than the tracker allows; held.
    STALE_INPUT
        ``"stale_input"``: the pose measurement is too old; last command held.
    SOLVER_FAILED
        ``"solver_failed"``: a numerical optimiser did not converge; the previous plan is used.
    SOLVER_LATE
        ``"solver_late"``: a numerical optimiser overran its time budget; the previous plan is used.
    END_OF_PATH
        ``"end_of_path"``: the controlled point is past the end of the path; steering straight.
    """

    OK = "ok"
    SATURATED = "saturated"  # the law asked for more than the steering limit; clipped
    SINGULAR = "singular"  # singular geometry (α → 0, 1 − γ I_y → 0, |θ̃| → π/2); inputs clipped
    INVALID_INPUT = "invalid_input"  # a NaN or infinite measurement; last command held
    LOST_PATH = "lost_path"  # the robot is farther from the path than the tracker allows; held
    STALE_INPUT = "stale_input"  # the pose measurement is too old; last command held
    SOLVER_FAILED = "solver_failed"  # a numerical optimiser did not converge; the previous plan is used
    SOLVER_LATE = "solver_late"  # a numerical optimiser overran its time budget; the previous plan is used
    END_OF_PATH = "end_of_path"  # the controlled point is past the end of the path; steering straight


def _zero_curvature(distance: float) -> float:
    return 0.0


@dataclass(slots=True)
class Observation:
    """What the robot measures at one control step (SI units, conventions of ``docs/conventions.md``).

    Parameters
    ----------
    lateral_error : float
        y (m), signed distance of the rear-axle centre O to the path, left-positive.
    heading_error : float
        θ̃ (rad), wrap(θ − θ_Γ(s)).
    curvature : float
        c(s) (1/m, left-positive) at O's foot point s.
    implement_error : float
        e_I (m), signed distance of the implement to the path at its own foot point, left-positive.
    steering_measured : float
        δ_m (rad, left-positive), the measured steering angle.
    speed : float, default 1.0
        v (m/s) at O.
    s : float, default 0.0
        Arc length (m) of O's foot point.
    curvature_ahead : callable, optional
        Function of a distance Δ (m) giving c(s + Δ) (1/m), the known path ahead; default 0 for
        every Δ.
    lost : bool, default False
        The projection says the robot is lost.
    past_end : bool, default False
        The controlled point (the implement) is past the end of the path. The rear axle may be
        past it earlier (rear implement): the law then acts on the straight extension.
    time : float, default 0.0
        s since the start.
    position_x, position_y, heading : float, default NaN
        Measured pose of O in the world frame (m east, m north, rad counter-clockwise from +x),
        for the laws that work in the world or the robot frame (pure pursuit, Stanley, NMPC).
    implement_s : float, default NaN
        Arc length (m) of the implement's foot point.
    path : Path, optional
        The known reference path (the robot carries it), for laws that need more of it than the
        curvature ahead.
    measurement_age : float, default 0.0
        s since the pose measurement was taken (GNSS latency and rate).
    stale : bool, default False
        The pose measurement is older than the sensor allows.
    hitch_angle : float, default NaN
        ψ (rad), the measured hitch angle of a towed implement (tractor heading minus implement
        heading, + the tractor to the left of the implement); NaN for a mounted implement.
    shift_position : float, default NaN
        σ_m (m, + left), the measured side-shift position; NaN without a side-shift.
    estimate : Estimate, optional
        The state estimator's :class:`~offset_tracking.estimation.Estimate` the pose and steering
        angle above come from (then filtered and brought to ``time``), or None (raw measurements):
        the slip model and the prediction over the dead time, for the laws that use them.
    """

    lateral_error: float
    heading_error: float
    curvature: float
    implement_error: float
    steering_measured: float
    speed: float = 1.0
    s: float = 0.0
    curvature_ahead: Callable[[float], float] = field(default=_zero_curvature)
    lost: bool = False
    past_end: bool = False
    time: float = 0.0
    position_x: float = math.nan
    position_y: float = math.nan
    heading: float = math.nan
    implement_s: float = math.nan
    path: Path | None = None
    measurement_age: float = 0.0
    stale: bool = False
    hitch_angle: float = math.nan
    shift_position: float = math.nan
    estimate: Estimate | None = None


@dataclass(frozen=True, slots=True)
class SteeringCommand:
    """A steering angle (rad, left-positive, within the steering limit) and why it is what it is.

    Parameters
    ----------
    steering_angle : float
        δ (rad, left-positive), within ±``geometry.steering_limit`` when :meth:`Controller.compute`
        returns it.
    status : Status, default Status.OK
        The health of the step.
    detail : str, default ""
        Why, in words (e.g. the angle asked and the limit); empty when there is nothing to say.
    shift : float or None, default None
        The side-shift command (m, + left) of a law that commands one; None: the shift is held
        at the centre of its stroke.
    """

    steering_angle: float
    status: Status = Status.OK
    detail: str = ""
    shift: float | None = None


class Controller(ABC):
    """Base class of every steering law.

    Subclasses implement :meth:`_steer` (the law itself, on finite inputs) and may extend
    :meth:`reset`. ``geometry`` and ``implement`` describe the robot the law is tuned for.

    Parameters
    ----------
    geometry : VehicleGeometry
        Wheelbase L (m) and steering limit δ_max (rad).
    implement : Implement
        The controlled point I = (I_s, I_y) (m, robot frame; I_s > 0 in front of the rear axle,
        I_y > 0 to the left).
    """

    name: str = "controller"

    def __init__(self, geometry: VehicleGeometry, implement: Implement) -> None:
        self.geometry = geometry
        self.implement = implement
        self._last = 0.0

    def reset(self) -> None:
        """Forget any internal state (the held command)."""
        self._last = 0.0

    def prepare(self, path: Path, speed: float, exact: bool = False) -> None:
        """Get ready to follow ``path`` at ``speed`` (m/s) before the first control step (a law that
        builds a model of the path, the NMPC, builds it here, so that its first step is in real
        time); by default nothing to do.

        Parameters
        ----------
        path : Path
            The reference path.
        speed : float
            The planned speed (m/s).
        exact : bool, default False
            Whether the measurements are exact (the simulator's ideal sensors,
            :meth:`~offset_tracking.scenario.Scenario.measurements_exact`); real sensors are not.
        """

    def compute(self, obs: Observation) -> SteeringCommand:
        """One control step: the steering command for this observation. Never NaN, always within
        ±``geometry.steering_limit``.

        In this order: a lost path holds the last command (``LOST_PATH``); a non-finite measurement,
        a negative or non-finite speed holds it (``INVALID_INPUT``); a stale pose holds it
        (``STALE_INPUT``); past the end of the path the command is 0 (``END_OF_PATH``). Otherwise
        the law's angle, clipped to the limit (``SATURATED`` unless the law reported another
        status); a law that fails on the inputs or returns a non-finite angle holds the last command
        (``INVALID_INPUT``).

        Parameters
        ----------
        obs : Observation
            What the robot measures at this step.

        Returns
        -------
        SteeringCommand
            The steering angle (rad, left-positive), its status and the detail.
        """
        limit = self.geometry.steering_limit
        if obs.lost:
            return SteeringCommand(self._last, Status.LOST_PATH,
                                   f"lateral error {obs.lateral_error:.2f} m: path lost, holding last command")
        finite = math.isfinite  # (one call each: a generator over them cost more than the checks)
        if not (finite(obs.lateral_error) and finite(obs.heading_error) and finite(obs.curvature)
                and finite(obs.implement_error) and finite(obs.steering_measured) and finite(obs.s)):
            values = (obs.lateral_error, obs.heading_error, obs.curvature, obs.implement_error,
                      obs.steering_measured, obs.s)
            return SteeringCommand(self._last, Status.INVALID_INPUT,
                                   "non-finite measurement (y, θ̃, c, e_I, δ_m, s) = "
                                   f"{tuple(round(v, 4) for v in values)}: holding last command")
        if obs.speed < 0 or not math.isfinite(obs.speed):
            return SteeringCommand(self._last, Status.INVALID_INPUT,
                                   f"speed {obs.speed} m/s: reversing is not supported, holding last command")
        if obs.stale:
            return SteeringCommand(self._last, Status.STALE_INPUT,
                                   f"pose measurement {obs.measurement_age:.2f} s old: holding last command")
        if obs.past_end:
            self._last = 0.0
            return SteeringCommand(0.0, Status.END_OF_PATH, "past the end of the path: steering straight")
        try:
            delta, status, detail = self._steer(obs)
        except (ArithmeticError, ValueError) as exc:  # finite but absurd inputs (c = 1e154): overflow, domain
            return SteeringCommand(self._last, Status.INVALID_INPUT,
                                   f"law failed on this measurement ({type(exc).__name__}: {exc}): holding last command")
        if not math.isfinite(delta):  # a law bug must not reach the wheels
            return SteeringCommand(self._last, Status.INVALID_INPUT, f"law returned {delta}: holding last command")
        if abs(delta) > limit:
            detail = detail or f"asked {delta:+.3f} rad, limit ±{limit:.3f} rad"
            delta = math.copysign(limit, delta)
            if status is Status.OK:
                status = Status.SATURATED
        self._last = delta
        return SteeringCommand(delta, status, detail)

    @abstractmethod
    def _steer(self, obs: Observation) -> tuple[float, Status, str]:
        """The law on finite inputs: (steering angle before saturation, status, detail)."""


class LawParams(Parameters):
    """Base of every law's parameter model: strict (unknown fields refused) and immutable.

    Class attributes: ``tuning_ranges`` gives, for the fields a tuner may search, the documented
    (low, high) range; ``paper_gains`` the paper's values by implement side (``"front"``,
    ``"rear"``) where it gives them."""

    tuning_ranges: ClassVar[dict[str, tuple[float, float]]] = {}
    paper_gains: ClassVar[Mapping[str, Mapping[str, float]]] = {}


class Law(Controller):
    """A steering law of the registry, built from its parameters and the robot it steers.

    Parameters
    ----------
    params : LawParams
        The law's parameters (its ``params_type``).
    geometry : VehicleGeometry
        Wheelbase and steering limit.
    implement : Implement
        The controlled point I.
    actuator : ActuatorParams, optional
        The steering actuator the law believes (model-based laws); default: ``ActuatorParams()``.
    control_period : float
        Period (s) of the calls to :meth:`compute`, for the laws that discretise in time.
    """

    params_type: ClassVar[type[LawParams]] = LawParams

    def __init__(self, params: LawParams, geometry: VehicleGeometry, implement: Implement,
                 actuator: ActuatorParams | None = None, control_period: float = 0.05) -> None:
        super().__init__(geometry, implement)
        if not isinstance(params, self.params_type):
            raise TypeError(f"{type(self).__name__} takes {self.params_type.__name__}, got {type(params).__name__}")
        self.params = params
        self.actuator = actuator if actuator is not None else ActuatorParams()
        self.control_period = float(control_period)
