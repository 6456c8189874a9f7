"""Scenario files: one TOML file describes a whole closed-loop run, validated with clear messages.

The schema is built from the components' own parameter models (the vehicle's
:class:`~offset_tracking.plant.vehicle.VehicleGeometry`, the :class:`~offset_tracking.plant.vehicle.Implement`,
the :class:`~offset_tracking.plant.actuator.ActuatorParams`, the :class:`~offset_tracking.plant.sensors.GNSSParams`,
the :class:`~offset_tracking.plant.slip.SlipParams` and every law's parameters): a range is written once.
Every field has SI units and a documented range; unknown fields are refused (a typo is named, not
ignored). See ``docs/scenario.md`` for the full schema and ``offset-tracking scenario show NAME``
for the built-in examples.

:meth:`Scenario.build` turns a scenario into the parts of one run (:class:`RunParts`), once: the
simulator, the studies and the ROS node take those parts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Annotated, Any, Literal, Union

from pydantic import Field, ValidationError, ValidationInfo, field_validator, model_validator

from ..controllers import LAWS, ControllerParams, Controller, LawParams, default_params, make_controller
from ..controllers.delay import DelayCompensated
from ..estimation import Estimator, EstimatorParams
from ..geometry.path import MAX_PIECES, Path, Primitive, Segment, arc, clothoid, straight
from ..io.paths import load_path
from ..metrics import VerdictParams
from ..parameters import Parameters, problem_lines
from ..plant.actuator import ActuatorParams
from ..plant.sensors import GNSSParams, IMUParams
from ..plant.slip import SlipParams, steady_crab
from ..plant.vehicle import Implement, Pose, VehicleGeometry

__all__ = ["Scenario", "ScenarioError", "RunParts", "PathSpec", "InitialSpec", "SimulationSettings",
           "MAX_CONTROL_STEPS", "MAX_INTEGRATION_STEPS"]

#: The most control steps one run may take (its time limit over the control period): the log of
#: 500 000 steps is ~0.3 GB in memory; a longer run is refused before it starts.
MAX_CONTROL_STEPS = 500_000
#: The most integration steps of the plant one run may take (time limit / integration step), about
#: a minute of computing.
MAX_INTEGRATION_STEPS = 10_000_000


class _Strict(Parameters):
    pass


class StraightSpec(_Strict):
    type: Literal["straight"]
    length: float = Field(gt=0, le=1e5, description="m")
    name: str | None = None

    def primitive(self) -> Primitive:
        return straight(self.length, self.name)


class ArcSpec(_Strict):
    type: Literal["arc"]
    radius: float = Field(gt=0, le=1e6, description="m")
    length: float = Field(gt=0, le=1e5, description="m, arc length followed")
    direction: Literal["left", "right"]
    name: str | None = None

    def primitive(self) -> Primitive:
        return arc(self.radius, self.length, self.direction, self.name)


class ClothoidSpec(_Strict):
    type: Literal["clothoid"]
    length: float = Field(gt=0, le=1e5, description="m")
    curvature_start: float = Field(ge=-100, le=100, description="1/m, left-positive")
    curvature_end: float = Field(ge=-100, le=100, description="1/m, left-positive")
    name: str | None = None

    def primitive(self) -> Primitive:
        return clothoid(self.length, self.curvature_start, self.curvature_end, self.name)


PrimitiveSpec = Annotated[Union[StraightSpec, ArcSpec, ClothoidSpec], Field(discriminator="type")]


class SegmentSpec(_Strict):
    name: str
    start: float = Field(ge=0, description="m of arc length")
    end: float = Field(gt=0, description="m of arc length")

    @field_validator("end")
    @classmethod
    def _after_start(cls, end: float, info: ValidationInfo) -> float:
        start = info.data.get("start")
        if start is not None and not end > start:
            raise ValueError(f"{end:g} m must be after start ({start:g} m)")
        return end


class PathSpec(_Strict):
    """Either ``segments`` (primitives chained from ``start``) or ``points_file``: a path file
    relative to the scenario file, read by :func:`offset_tracking.io.paths.load_path` — a plain CSV
    of x,y in metres (one point per row), or any format it supports (CSV of lat/lon, NMEA,
    GeoJSON, Fields2Cover, ROS 2 bag), guessed unless ``format`` is given. Geographic points are
    projected into an ENU frame centred on the first point; the points are cleaned (stops,
    reversals, gaps) with warnings, and fitted with the smoothing of ``noise`` (default: the
    format's, exactly as ``offset-tracking path info`` reads the file)."""

    start: tuple[float, float, float] = Field((0.0, 0.0, 0.0), strict=False,  # a TOML list
                                              description="x (m), y (m), heading (rad)")
    segments: list[PrimitiveSpec] | None = None
    points_file: str | None = None
    format: Literal["csv", "nmea", "geojson", "fields2cover", "rosbag"] | None = Field(
        None, description="format of points_file; guessed from its name and content when not given")
    noise: float | None = Field(
        None, ge=0, le=1.0, description="m, position noise (σ per axis) of the points, which sets the smoothing; "
        "default the format's, as offset_tracking.io.paths.load_path (and 'offset-tracking path info') uses: 0.015 "
        "for recordings (csv, nmea, rosbag), 0.005 for planned paths (geojson, fields2cover), 0 (interpolated) for "
        "a path written by this package; 0 interpolates the points as they are")
    spacing: float = Field(0.1, gt=0, le=5.0, description="m, length of the path's pieces")
    named_segments: list[SegmentSpec] = Field(default_factory=list, description="for points_file paths")

    @model_validator(mode="after")
    def _one_source(self) -> "PathSpec":
        if (self.segments is None) == (self.points_file is None):
            raise ValueError("give exactly one of 'segments' or 'points_file'")
        if self.segments is not None and not self.segments:
            raise ValueError("'segments' is empty")
        if self.format is not None and self.points_file is None:
            raise ValueError("'format' is only for 'points_file'")
        if self.named_segments and self.points_file is None:
            raise ValueError("'named_segments' is only for 'points_file' (name the primitives of 'segments' instead)")
        return self

    @field_validator("spacing")
    @classmethod
    def _not_too_many_pieces(cls, spacing: float, info: ValidationInfo) -> float:
        segments = info.data.get("segments")
        if segments:
            pieces = sum(max(1, math.ceil(p.length / spacing - 1e-9)) for p in segments)
            if pieces > MAX_PIECES:
                length = sum(p.length for p in segments)
                raise ValueError(f"{spacing:g} m cuts the {length:g} m path into {pieces} pieces, more than "
                                 f"{MAX_PIECES}: give a larger spacing")
        return spacing


class InitialSpec(_Strict):
    """The start: the implement at arc length ``implement_s``, moved ``lateral_offset`` to the left
    of the path, with the robot's heading ``heading_error`` off the path's heading there and the
    actuator at ``steering``; with ``crab``, both counted from the slope's steady crab (a second
    pass of a sloped field, :meth:`Scenario.steady_crab`)."""

    implement_s: float = Field(0.0, description="m")
    lateral_offset: float = Field(0.0, ge=-5, le=5, description="m, left-positive")
    heading_error: float = Field(0.0, ge=-math.pi, le=math.pi, description="rad")
    steering: float = Field(0.0, ge=-1.5, le=1.5, description="rad, the actuator's angle at the start")
    crab: bool = Field(False, description="start in the slope's steady crab (heading and steering of a robot that "
                                          "runs along the path while it slides; heading_error and steering add to it)")


class SimulationSettings(_Strict):
    """How the simulator runs a scenario (the ``[simulation]`` table)."""

    speed: float = Field(1.0, gt=0, le=20, description="v (m/s) at the rear axle")
    control_period: float = Field(0.05, ge=0.001, le=1.0, description="s")
    integration_step: float = Field(0.01, ge=0.0001, le=0.1, description="s")
    lost_distance: float = Field(2.0, gt=0, le=100, description="m: farther from the path is 'lost'")
    lost_timeout: float = Field(1.0, ge=0, le=60, description="s: lost for longer than this stops the run")
    seed: int = Field(0, ge=0, description="seed of every random effect (noise, bias, dropouts)")
    max_time: float | None = Field(None, gt=0, description="s; default 3 × path length / speed + 30 s")

    @model_validator(mode="after")
    def _multiple(self) -> "SimulationSettings":
        ratio = self.control_period / self.integration_step
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(
                f"control_period ({self.control_period} s) must be a whole multiple of "
                f"integration_step ({self.integration_step} s)")
        return self


class Scenario(_Strict):
    """A complete closed-loop run: the path, the robot (vehicle, implement, actuator, GNSS, ground),
    the controller and how the simulator runs it.

    Each field is a table (or a key) of the scenario file; :meth:`from_dict` and
    :func:`~offset_tracking.scenario.load_scenario` validate one.

    Parameters
    ----------
    name : str
        Used in output file names (letters, digits, ``_``, ``.``, ``-``). Required.
    description : str, default ""
        Free text.
    path : PathSpec
        The reference path (``[path]``): primitives or a points file. Required.
    vehicle : VehicleGeometry, default VehicleGeometry()
        Wheelbase (m) and steering limit (rad).
    actuator : ActuatorParams, default ActuatorParams()
        The steering actuator (s, rad).
    implement : Implement
        The controlled point I = (I_s, I_y) (m, robot frame). Required.
    controller : LawParams
        The law and its parameters (``[controller]``, its ``law`` naming the law of
        :data:`~offset_tracking.controllers.LAWS`). Required.
    alternatives : list of LawParams, default []
        Parameters of other laws, for ``compare`` (one per law).
    initial : InitialSpec, default InitialSpec()
        The start: the implement's arc length (m), lateral offset (m, left-positive) and heading
        error (rad).
    simulation : SimulationSettings, default SimulationSettings()
        How the simulator runs it (speed, periods, lost distance and timeout, seed, max time).
    gnss : GNSSParams, default GNSSParams()
        The GNSS receiver (default ideal: the true pose at every step).
    slip : SlipParams, default SlipParams()
        The ground's sideslip (default none).
    imu : IMUParams, default IMUParams()
        The IMU's roll and pitch (default none).
    estimator : EstimatorParams, default EstimatorParams()
        The state estimator between the sensors and the law (default ``kind = "auto"``: on
        whenever the plant is not ideal, :meth:`plant_is_ideal`).
    delay_compensation : bool, default False
        Feed the law the state predicted over the dead time and the measurement's age.
    verdict : VerdictParams, default VerdictParams()
        When a run that reached the end is reported ``degraded`` (sustained saturation, or |e_I|
        above a threshold for long).
    base_dir : str, default "."
        Folder that relative file names refer to (not written out with the scenario).
    """

    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$", description="used in output file names")
    description: str = ""
    path: PathSpec
    vehicle: VehicleGeometry = VehicleGeometry()
    actuator: ActuatorParams = ActuatorParams()
    implement: Implement
    controller: ControllerParams
    alternatives: list[ControllerParams] = Field(
        default_factory=list, description="parameters of other laws, for 'compare' (one per law)")
    initial: InitialSpec = InitialSpec()
    simulation: SimulationSettings = SimulationSettings()
    gnss: GNSSParams = GNSSParams()
    slip: SlipParams = SlipParams()
    imu: IMUParams = IMUParams()
    estimator: EstimatorParams = EstimatorParams()
    delay_compensation: bool = Field(False, description="feed the law the state predicted over the dead time "
                                                        "and the measurement's age")
    verdict: VerdictParams = VerdictParams()
    base_dir: str = Field(".", exclude=True, description="folder that relative file names refer to")

    # ---- builders ---------------------------------------------------------------------------

    def problems(self, path: Path | None = None) -> list[str]:
        """What makes this scenario inconsistent, one ``"field: reason"`` line each: an implement or
        a start farther to the side than ``lost_distance`` (the run would be lost at once); and,
        with its ``path``: a start beyond the path, a curve tighter than the vehicle can steer with
        the implement on it, a run longer than :data:`MAX_CONTROL_STEPS` or
        :data:`MAX_INTEGRATION_STEPS` steps.

        Parameters
        ----------
        path : Path, optional
            The path the scenario runs on (:meth:`build_path`); without it, only the checks that
            need no path.

        Returns
        -------
        list of str
            Empty when the scenario can run.
        """
        sim, imp, ini = self.simulation, self.implement, self.initial
        out = []
        if abs(imp.lateral) >= sim.lost_distance:
            out.append(f"implement.lateral: the implement is {abs(imp.lateral):g} m to the side of the rear axle, at "
                       f"least simulation.lost_distance ({sim.lost_distance:g} m): with the implement on the path "
                       "the robot would be lost at once; raise lost_distance")
        if abs(ini.lateral_offset) >= sim.lost_distance:
            out.append(f"initial.lateral_offset: the run starts {abs(ini.lateral_offset):g} m off the path, at "
                       f"least simulation.lost_distance ({sim.lost_distance:g} m): it would be lost at once")
        if path is None:
            return out
        if not 0.0 <= ini.implement_s < path.length:
            out.append(f"initial.implement_s: {ini.implement_s:g} m is not on the path (0 … {path.length:.6g} m): "
                       "the implement must start on it")
        for k, seg in enumerate(self.path.named_segments):
            if seg.start >= path.length:
                out.append(f"path.named_segments[{k}]: {seg.name!r} starts at {seg.start:g} m, beyond the path's "
                           f"{path.length:.6g} m")
        out.extend(self._turning_problems(path))
        t_max = sim.max_time if sim.max_time is not None else 3.0 * path.length / sim.speed + 30.0
        limit = (f"simulation.max_time: {t_max:g} s" if sim.max_time is not None else
                 f"simulation.speed: at {sim.speed:g} m/s the time limit (3 × {path.length:.6g} m / speed + 30 s) "
                 f"is {t_max:.6g} s, which")
        if t_max / sim.control_period > MAX_CONTROL_STEPS:
            out.append(f"{limit} makes {t_max / sim.control_period:.3g} control steps of {sim.control_period:g} s, "
                       f"more than {MAX_CONTROL_STEPS}: shorten the run (max_time) or the path")
        elif t_max / sim.integration_step > MAX_INTEGRATION_STEPS:
            out.append(f"simulation.integration_step: {sim.integration_step:g} s makes {t_max / sim.integration_step:.3g} "
                       f"integration steps over the run's {t_max:.6g} s, more than {MAX_INTEGRATION_STEPS}: give a "
                       "larger step or a shorter run")
        return out

    def _turning_problems(self, path: Path) -> list[str]:
        """A curve tighter than the vehicle can steer with the implement on it (steady turning)."""
        imp, r_min = self.implement, self.vehicle.min_turning_radius
        out = []
        for (s, c), side in zip(path.extreme_curvatures(), (-1.0, 1.0)):
            if c * side <= 0.0:
                continue
            radius = 1.0 / abs(c)
            where = f"curvature {c:+.4g} 1/m (radius {radius:.4g} m) at s = {s:.2f} m"
            segment = path.segment_at(s)
            where += f" (segment {segment})" if segment else ""
            if radius <= abs(imp.longitudinal):
                out.append(f"path: {where}: the implement, {abs(imp.longitudinal):g} m along the robot from the rear "
                           "axle, cannot stay on so tight a circle (|c I_s| ≥ 1)")
                continue
            rear = math.sqrt(radius * radius - imp.longitudinal ** 2) + side * imp.lateral  # rear axle's radius
            if rear < r_min:
                out.append(f"path: {where}: with the implement on it at ({imp.longitudinal:g}, {imp.lateral:g}) m the "
                           f"rear axle would turn on a radius of {rear:.4g} m, tighter than the vehicle can steer "
                           f"({r_min:.4g} m = vehicle.wheelbase / tan(vehicle.steering_limit))")
        return out

    def check(self, path: Path | None = None, source: str | None = None) -> Path:
        """Refuse a scenario that cannot run (:meth:`problems`), before any work.

        Parameters
        ----------
        path : Path, optional
            The path it runs on; default its own (:meth:`build_path`).
        source : str, optional
            Names the scenario in the message (its file); default its ``name``.

        Returns
        -------
        Path
            The path checked.

        Raises
        ------
        ScenarioError
            Naming the scenario and every problem.
        """
        path = self.build_path() if path is None else path
        found = self.problems(path)
        if found:
            raise ScenarioError("\n".join([f"{source or self.name}: {len(found)} problem(s)",
                                           *(f"  - {p}" for p in found)]))
        return path

    def build_path(self) -> Path:
        """The reference path: the primitives chained from ``path.start``, or the points file read
        and fitted (:func:`offset_tracking.io.paths.load_path`).

        Returns
        -------
        Path
            The path, with the named segments (the named primitives, or ``path.named_segments``).

        Raises
        ------
        ScenarioError
            When the points file cannot be read or fitted.
        """
        spec = self.path
        if spec.segments is not None:
            return Path.from_primitives([p.primitive() for p in spec.segments], spec.start, spec.spacing)
        file = FilePath(self.base_dir) / spec.points_file
        segs = [Segment(s.name, s.start, s.end) for s in spec.named_segments]
        try:
            return load_path(file, spec.format, noise=spec.noise, spacing=spec.spacing, segments=segs).path
        except ValueError as exc:  # PathFormatError, PathDataError
            raise ScenarioError(f"path.points_file: {exc}") from None

    def plant_is_ideal(self) -> bool:
        """Whether the plant has no sensor, actuator or ground effect beyond the steering lag and
        rate limit: an ideal GNSS (and no raised antenna), no dead time, dead band, steering bias or
        encoder noise, no sideslip.

        Returns
        -------
        bool
            True for the ideal plant (``estimator.kind = "auto"`` runs no estimator on it).
        """
        act, gnss = self.actuator, self.gnss
        return (gnss.ideal and gnss.antenna_height == 0 and act.dead_time == 0 and act.dead_band == 0
                and act.bias == 0 and act.encoder_noise == 0 and not self.slip.active)

    def measurements_exact(self) -> bool:
        """Whether the law's measurements are exact: an ideal GNSS (the true pose every control
        step) on no raised antenna, a noise-free steering encoder and, with a towed implement, a
        hitch-angle sensor without noise or bias (the NMPC's rate weight and the towed preview
        law's design, ``exact_rate_scale``; the ROS node's ``exact_measurements`` parameter).

        Returns
        -------
        bool
            True for the ideal plant's sensors.
        """
        towed = self.implement.towed
        return (self.gnss.ideal and self.gnss.antenna_height == 0 and self.actuator.encoder_noise == 0
                and (towed is None or (towed.hitch_angle_noise == 0 and towed.hitch_angle_bias == 0)))

    def estimator_params(self) -> EstimatorParams | None:
        """The estimator's parameters, completed from the plant's sections
        (:meth:`EstimatorParams.for_plant`), or None when it is off (``estimator.kind``).

        Returns
        -------
        EstimatorParams or None
            None for ``kind = "none"``, and for ``"auto"`` on the ideal plant.
        """
        est = self.estimator
        if est.kind == "none" or (est.kind == "auto" and self.plant_is_ideal()):
            return None
        return est.for_plant(self.gnss, self.actuator, self.simulation.integration_step, self.imu, self.slip,
                             self.simulation.speed)

    def build_estimator(self, initial_steering: float = 0.0) -> Estimator | None:
        """The scenario's estimator, with the scenario's actuator and vehicle as its models.

        Parameters
        ----------
        initial_steering : float, default 0.0
            The actuator's angle at the start (rad).

        Returns
        -------
        Estimator or None
            None when it is off (:meth:`estimator_params`).
        """
        params = self.estimator_params()
        if params is None:
            return None
        return Estimator(params, self.vehicle.wheelbase, self.actuator, initial_steering,
                         limit=self.vehicle.steering_limit)

    def build_controller(self, params: LawParams | None = None) -> Controller:
        """The scenario's controller, or one of ``params`` for this robot; wrapped in the delay
        compensation when the scenario asks for it. A model-based law believes the scenario's
        actuator, without its dead time (which the delay compensation handles), except the preview
        law, which compensates it itself unless the wrapper does, and the towed preview law on a
        towed implement.

        Parameters
        ----------
        params : LawParams, optional
            A law's parameters; default the scenario's ``controller``.

        Returns
        -------
        Controller
            The law, or a :class:`~offset_tracking.controllers.delay.DelayCompensated` around it when
            ``delay_compensation`` is set.
        """
        params = params or self.controller
        # the preview law compensates the dead time itself (through the estimator's models) unless the
        # wrapper does, and the towed preview law on a towed implement knows it (its exact-measurement
        # design is for an actuator without one); the other laws see an actuator without it
        own = (params.law == "optimal_preview" or (params.law == "towed_preview" and self.implement.towed is not None)
               ) and not self.delay_compensation
        law = make_controller(params, self.vehicle, self.implement,
                              self.actuator if own else self.actuator.ideal_timing(), self.simulation.control_period)
        if self.delay_compensation:
            return DelayCompensated(law, self.actuator)
        return law

    def build(self, controller: Controller | LawParams | None = None, path: Path | None = None) -> "RunParts":
        """The parts of one run, built once: the path, the plant's parameters, the controller (the
        scenario's own, one of ``controller``'s parameters, or a given :class:`Controller`), the
        simulator's settings and the start pose.

        Parameters
        ----------
        controller : Controller or LawParams, optional
            The controller to run instead of the scenario's own.
        path : Path, optional
            The path to follow instead of the scenario's own ``[path]`` (or the scenario's path
            already built, to save building it again).

        Returns
        -------
        RunParts
            The scenario, the path, the controller, the start pose of O and the actuator's angle,
            and the estimator (None when it is off).

        Raises
        ------
        ScenarioError
            When the scenario cannot run on the path (:meth:`check`).
        """
        path = self.check(path)
        if not isinstance(controller, Controller):
            controller = self.build_controller(controller)
        steering = self.start_steering(path)
        return RunParts(self, path, controller, self.start_pose(path), self.build_estimator(steering), steering)

    def start_pose(self, path: Path) -> Pose:
        """The pose of O at the start: the implement at ``initial.implement_s`` moved
        ``lateral_offset`` to the left of ``path``, the robot heading ``heading_error`` off the path's
        heading there (off the slope's steady crab with ``initial.crab``). With zero offsets this
        puts the implement on the path with zero heading error (exactly so on a straight start,
        which is the usual case).

        Parameters
        ----------
        path : Path
            The scenario's reference path (:meth:`build_path`).

        Returns
        -------
        Pose
            The pose of the rear-axle centre O at time 0.
        """
        ini = self.initial
        px, py, th, _ = path.pose(ini.implement_s)
        ix = px - ini.lateral_offset * math.sin(th)
        iy = py + ini.lateral_offset * math.cos(th)
        crab = self.steady_crab(th)[0] if ini.crab else 0.0
        return self.implement.rear_axle_from(ix, iy, th + crab + ini.heading_error)

    def start_steering(self, path: Path) -> float:
        """The actuator's angle at the start (rad, left-positive: what the encoder reads; the wheels
        point ``actuator.bias`` further): ``initial.steering``, plus the steady crab's on ``path``
        (at the implement's start) with ``initial.crab``.

        Parameters
        ----------
        path : Path
            Where the run starts (:meth:`build_path`).

        Returns
        -------
        float
            The angle (rad).
        """
        ini = self.initial
        crab = self.steady_crab(path.pose(ini.implement_s)[2])[1] if ini.crab else 0.0
        return ini.steering + crab

    def steady_crab(self, path_heading: float) -> tuple[float, float]:
        """The slope's steady crab on a straight of heading ``path_heading``: the heading error and
        the actuator's angle with which the robot runs along it while it slides, at the scenario's
        speed, with its actuator's bias (:func:`~offset_tracking.plant.slip.steady_crab`).

        Parameters
        ----------
        path_heading : float
            rad, the straight's heading (world).

        Returns
        -------
        heading_error, steering : float
            θ̃ = −β_R (rad) and the actuator's angle (rad).
        """
        return steady_crab(self.slip, self.simulation.speed, self.vehicle.wheelbase, path_heading, self.actuator.bias)

    def params_for(self, law: str) -> LawParams:
        """Parameters of ``law`` here: the scenario's controller or alternatives if they name it,
        else the law's defaults for this implement (the paper's gains where it gives them).

        Parameters
        ----------
        law : str
            A law name of :data:`~offset_tracking.controllers.LAWS`.

        Returns
        -------
        LawParams
            The law's parameters (:func:`~offset_tracking.controllers.default_params` when the
            scenario does not name the law).
        """
        for params in (self.controller, *self.alternatives):
            if params.law == law:
                return params
        return default_params(law, self.implement)

    def with_changes(self, **sections: Any) -> "Scenario":
        """A copy with some fields of some sections replaced, validated again, e.g.
        ``with_changes(implement={"longitudinal": 2.0}, name="x")``.

        A table's given fields are merged into the current ones, except that a change naming a
        preset (``actuator={"preset": ...}``, ``gnss={"preset": ...}``, ``slip={"ground": ...}``)
        starts that table from the preset, and a change of ``controller={"law": ...}`` to another
        law starts from that law's parameters here (:meth:`params_for`).

        Parameters
        ----------
        **sections : dict or value
            Top-level field name → the fields to change (a table) or the new value (a key).

        Returns
        -------
        Scenario
            The changed copy; this scenario is unchanged.

        Raises
        ------
        ScenarioError
            When the changed scenario is not valid (every offending field named).
        """
        data = self.model_dump()
        for key, value in sections.items():
            data[key] = self.merged_section(key, data.get(key), value)
        return Scenario.from_dict(data, base_dir=self.base_dir, source=self.name)

    def merged_section(self, key: str, current: Any, change: Any) -> Any:
        """The new value of top-level field ``key`` when ``change`` is given for it (see
        :meth:`with_changes`).

        Parameters
        ----------
        key : str
            The top-level field.
        current : Any
            Its current value, as dumped (a dict for a table).
        change : Any
            The change given for it.

        Returns
        -------
        Any
            ``change`` itself unless both are tables; else ``current`` updated by ``change``, or
            ``change`` alone when it names a preset, or the new law's parameters (:meth:`params_for`)
            updated by ``change`` when it names another law.
        """
        if not isinstance(change, dict) or not isinstance(current, dict):
            return change
        if key == "controller" and change.get("law", current["law"]) != current["law"]:
            return {**self.params_for(change["law"]).model_dump(), **change}
        model = type(getattr(self, key, None))
        preset_field = getattr(model, "preset_field", None) if getattr(model, "presets", None) else None
        if preset_field is not None and preset_field in change:
            return dict(change)
        return {**current, **change}

    @classmethod
    def from_dict(cls, data: dict, base_dir: str | FilePath = ".", source: str = "scenario") -> "Scenario":
        """Validate a scenario from a mapping (a parsed TOML file); ``base_dir`` is the folder
        relative file names refer to, ``source`` names it in error messages.

        Parameters
        ----------
        data : dict
            The scenario's tables and keys.
        base_dir : str or pathlib.Path, default "."
            The folder relative file names refer to.
        source : str, default "scenario"
            Names the scenario in error messages (e.g. its file).

        Returns
        -------
        Scenario
            The validated scenario.

        Raises
        ------
        ScenarioError
            Naming every offending field, or the inconsistencies that need no path
            (:meth:`problems`).
        """
        try:
            scenario = cls.model_validate({**data, "base_dir": str(base_dir)})
        except ValidationError as exc:
            raise ScenarioError(_format_errors(exc, source)) from None
        found = scenario.problems()
        if found:
            raise ScenarioError("\n".join([f"{source}: {len(found)} problem(s)", *(f"  - {p}" for p in found)]))
        return scenario


@dataclass(frozen=True)
class RunParts:
    """Everything one closed-loop run needs, built once (:meth:`Scenario.build`).

    Parameters
    ----------
    scenario : Scenario
        Where the parts come from (its plant parameters, settings and names).
    path : Path
        The reference path.
    controller : Controller
        The controller that steers.
    start : Pose
        The pose of the rear-axle centre O at time 0.
    estimator : Estimator, optional
        The state estimator between the sensors and the controller (None: the controller sees the
        raw sensors).
    start_steering : float, default 0.0
        The actuator's angle (rad) at time 0.
    """

    scenario: Scenario
    path: Path
    controller: Controller
    start: Pose
    estimator: Estimator | None = None
    start_steering: float = 0.0

    @property
    def geometry(self) -> VehicleGeometry:
        """The vehicle's geometry (the scenario's ``vehicle``)."""
        return self.scenario.vehicle

    @property
    def implement(self) -> Implement:
        """The implement point I (the scenario's ``implement``)."""
        return self.scenario.implement

    @property
    def settings(self) -> SimulationSettings:
        """The simulator's settings (the scenario's ``simulation``)."""
        return self.scenario.simulation


_UNION_TAGS = {"straight", "arc", "clothoid", *LAWS}


class ScenarioError(ValueError):
    """A scenario that cannot be used; the message names every offending field."""


def _format_errors(exc: ValidationError, source: str) -> str:
    lines = problem_lines(exc, skip=tuple(_UNION_TAGS))
    return "\n".join([f"{source}: {len(lines)} problem(s)", *(f"  - {line}" for line in lines)])
