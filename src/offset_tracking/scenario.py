"""Scenario files: one TOML file describes a whole closed-loop run, validated with clear messages.

Every field has SI units and a documented range; unknown fields are refused (a typo is named, not
ignored). See ``docs/scenario.md`` for the full schema and ``offset-tracking scenario show NAME``
for the built-in examples.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path as FilePath
from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .actuator import ACTUATOR_PRESETS, ActuatorParams
from .controllers import LAWS, ControllerParams, LawParams, make_controller
from .controllers.base import Controller
from .path import Path, Primitive, Segment, arc, clothoid, straight
from .sensors import GNSS_PRESETS, GNSSParams
from .vehicle import GROUND_PRESETS, Implement, SlipParams, VehicleGeometry

__all__ = ["Scenario", "ScenarioError", "load_scenario", "builtin_scenarios", "builtin_scenario_text"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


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


class PathSpec(_Strict):
    """Either ``segments`` (primitives chained from ``start``) or ``points_file``: a path file
    relative to the scenario file, read by :func:`offset_tracking.path_io.load_path` — a plain CSV
    of x,y in metres (one point per row), or any format it supports (CSV of lat/lon, NMEA,
    GeoJSON, Fields2Cover, ROS 2 bag), guessed unless ``format`` is given. Geographic points are
    projected into an ENU frame centred on the first point; the points are cleaned (stops,
    reversals, gaps) with warnings."""

    start: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="x (m), y (m), heading (rad)")
    segments: list[PrimitiveSpec] | None = None
    points_file: str | None = None
    format: Literal["csv", "nmea", "geojson", "fields2cover", "rosbag"] | None = Field(
        None, description="format of points_file; guessed from its name and content when not given")
    noise: float = Field(0.0, ge=0, le=1.0, description="m, position noise of the recorded points")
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
        return self


class VehicleSpec(_Strict):
    wheelbase: float = Field(1.5, gt=0, le=20, description="L (m)")
    steering_limit: float = Field(0.6, gt=0, lt=1.5, description="δ_max (rad)")


def _with_preset(spec: BaseModel, presets: dict[str, dict[str, float]], defaults: dict[str, float]) -> dict:
    """Defaults, then the spec's preset, then the fields the spec gives (None = not given)."""
    values = {**defaults, **presets.get(spec.preset or "", {})}
    values.update({k: v for k, v in spec.model_dump(exclude={"preset"}).items() if v is not None})
    return values


class ActuatorSpec(_Strict):
    """Steering actuator; a ``preset`` fills the fields not given (given fields win)."""

    preset: Literal["ideal", "electric_robot", "hydraulic_tractor"] | None = None
    time_constant: float | None = Field(None, ge=0, le=5, description="τ (s), first-order lag (default 0.3)")
    rate_limit: float | None = Field(None, gt=0, le=20, description="δ̇_max (rad/s) (default 0.5)")
    dead_time: float | None = Field(None, ge=0, le=2, description="τ_d (s), command delay (default 0)")
    dead_band: float | None = Field(None, ge=0, le=0.1, description="rad (default 0)")
    bias: float | None = Field(None, ge=-0.1, le=0.1, description="rad, wheels off the believed angle (default 0)")
    encoder_noise: float | None = Field(None, ge=0, le=0.1, description="rad, σ of the measured angle (default 0)")

    def values(self) -> dict[str, float]:
        return _with_preset(self, ACTUATOR_PRESETS, {"time_constant": 0.3, "rate_limit": 0.5, "dead_time": 0.0,
                                                     "dead_band": 0.0, "bias": 0.0, "encoder_noise": 0.0})


class GNSSSpec(_Strict):
    """GNSS receiver (see :mod:`offset_tracking.sensors`); a ``preset`` fills the fields not given."""

    preset: Literal["ideal", "rtk_10hz", "rtk_20hz"] | None = None
    rate: float | None = Field(None, ge=0, le=100, description="Hz; 0 = ideal (true pose every step)")
    position_noise: float | None = Field(None, ge=0, le=1, description="m, σ per axis")
    bias_sigma: float | None = Field(None, ge=0, le=1, description="m, σ of the Gauss–Markov bias per axis")
    bias_time: float | None = Field(None, gt=0, le=1e4, description="s, correlation time of the bias")
    heading_noise: float | None = Field(None, ge=0, le=0.2, description="rad, σ of the heading")
    latency: float | None = Field(None, ge=0, le=1, description="s")
    dropout: float | None = Field(None, ge=0, lt=1, description="probability that a fix is lost")
    stale_after: float | None = Field(None, gt=0, le=10, description="s: an older fix is 'stale_input'")

    def values(self) -> dict[str, float]:
        return _with_preset(self, GNSS_PRESETS, {})


class SlipSpec(_Strict):
    """Wheel sideslip (see :class:`offset_tracking.vehicle.SlipParams`); ``ground`` fills the gains."""

    ground: Literal["none", "dry", "grass", "wet"] = "none"
    rear_gain: float | None = Field(None, ge=0, le=1, description="rad per m/s² of lateral acceleration")
    front_gain: float | None = Field(None, ge=0, le=1, description="rad per m/s² of lateral acceleration")
    rear_offset: float = Field(0.0, ge=-0.25, le=0.25, description="rad, constant rear sideslip")
    front_offset: float = Field(0.0, ge=-0.25, le=0.25, description="rad, constant front sideslip")
    slope: float = Field(0.0, ge=0, lt=0.5, description="rad, cross-slope of the field")
    downhill: float = Field(0.0, ge=-2 * math.pi, le=2 * math.pi, description="rad, downhill direction (world)")

    def params(self) -> SlipParams:
        gains = dict(GROUND_PRESETS[self.ground])
        for key in ("rear_gain", "front_gain"):
            if getattr(self, key) is not None:
                gains[key] = getattr(self, key)
        return SlipParams(gains["rear_gain"], gains["front_gain"], self.rear_offset, self.front_offset,
                          self.slope, self.downhill)


class ImplementSpec(_Strict):
    longitudinal: float = Field(ge=-10, le=10, description="I_s (m), + in front of the rear axle")
    lateral: float = Field(ge=-5, le=5, description="I_y (m), + to the left")


class InitialSpec(_Strict):
    """The start: the implement at arc length ``implement_s``, moved ``lateral_offset`` to the left
    of the path, with the robot's heading ``heading_error`` off the path's heading there."""

    implement_s: float = Field(0.0, description="m")
    lateral_offset: float = Field(0.0, ge=-5, le=5, description="m, left-positive")
    heading_error: float = Field(0.0, ge=-math.pi, le=math.pi, description="rad")


class SimulationSpec(_Strict):
    speed: float = Field(1.0, gt=0, le=20, description="v (m/s) at the rear axle")
    control_period: float = Field(0.05, gt=0, le=1.0, description="s")
    integration_step: float = Field(0.01, gt=0, le=0.1, description="s")
    lost_distance: float = Field(2.0, gt=0, le=100, description="m: farther from the path is 'lost'")
    lost_timeout: float = Field(1.0, ge=0, le=60, description="s: lost for longer than this stops the run")
    seed: int = Field(0, ge=0, description="seed of every random effect (noise, bias, dropouts)")
    max_time: float | None = Field(None, gt=0, description="s; default 3 × path length / speed + 30 s")

    @model_validator(mode="after")
    def _multiple(self) -> "SimulationSpec":
        ratio = self.control_period / self.integration_step
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(
                f"control_period ({self.control_period} s) must be a whole multiple of "
                f"integration_step ({self.integration_step} s)")
        return self


class Scenario(_Strict):
    """A complete closed-loop run."""

    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$", description="used in output file names")
    description: str = ""
    path: PathSpec
    vehicle: VehicleSpec = VehicleSpec()
    actuator: ActuatorSpec = ActuatorSpec()
    implement: ImplementSpec
    controller: ControllerParams
    alternatives: list[ControllerParams] = Field(
        default_factory=list, description="parameters of other laws, for 'compare' (one per law)")
    initial: InitialSpec = InitialSpec()
    simulation: SimulationSpec = SimulationSpec()
    gnss: GNSSSpec = GNSSSpec()
    slip: SlipSpec = SlipSpec()
    delay_compensation: bool = Field(False, description="feed the law the state predicted over the dead time "
                                                        "and the measurement's age")
    base_dir: str = Field(".", exclude=True, description="folder that relative file names refer to")

    # ---- builders ---------------------------------------------------------------------------

    def build_path(self) -> Path:
        spec = self.path
        if spec.segments is not None:
            return Path.from_primitives([p.primitive() for p in spec.segments], spec.start, spec.spacing)
        from .path_io import load_path  # local import: pyproj and the readers only for recorded paths

        file = FilePath(self.base_dir) / spec.points_file
        segs = [Segment(s.name, s.start, s.end) for s in spec.named_segments]
        try:
            return load_path(file, spec.format, noise=spec.noise, spacing=spec.spacing, segments=segs).path
        except ValueError as exc:  # PathFormatError, PathDataError
            raise ScenarioError(f"path.points_file: {exc}") from None

    def geometry(self) -> VehicleGeometry:
        return VehicleGeometry(self.vehicle.wheelbase, self.vehicle.steering_limit)

    def implement_point(self) -> Implement:
        return Implement(self.implement.longitudinal, self.implement.lateral)

    def actuator_params(self) -> ActuatorParams:
        return ActuatorParams(self.vehicle.steering_limit, **self.actuator.values())

    def gnss_params(self) -> GNSSParams:
        return GNSSParams(**self.gnss.values())

    def slip_params(self) -> SlipParams:
        return self.slip.params()

    def build_controller(self, params: LawParams | None = None) -> Controller:
        """The scenario's controller, or one of ``params`` for this robot; wrapped in the delay
        compensation when the scenario asks for it."""
        actuator = self.actuator_params()
        law = make_controller(params or self.controller, self.geometry(), self.implement_point(),
                              actuator.ideal_timing(), self.simulation.control_period)
        if self.delay_compensation:
            from .controllers.delay import DelayCompensated

            return DelayCompensated(law, actuator)
        return law

    def params_for(self, law: str) -> LawParams:
        """Parameters of ``law`` here: the scenario's controller or alternatives if they name it,
        else the law's defaults for this implement (the paper's gains where it gives them)."""
        from .controllers import default_params

        for params in (self.controller, *self.alternatives):
            if params.law == law:
                return params
        return default_params(law, self.implement_point())

    def with_changes(self, **sections: dict) -> "Scenario":
        """A copy with some fields of some sections replaced, e.g.
        ``with_changes(implement={"longitudinal": 2.0}, name="x")``; the result is validated again."""
        data = self.model_dump()
        for key, value in sections.items():
            if isinstance(value, dict):
                data[key] = {**data[key], **value}
            else:
                data[key] = value
        return Scenario.from_dict(data, base_dir=self.base_dir)

    @classmethod
    def from_dict(cls, data: dict, base_dir: str = ".", source: str = "scenario") -> "Scenario":
        try:
            return cls.model_validate({**data, "base_dir": str(base_dir)})
        except ValidationError as exc:
            raise ScenarioError(_format_errors(exc, source)) from None


_UNION_TAGS = {"straight", "arc", "clothoid", *LAWS}


class ScenarioError(ValueError):
    """A scenario that cannot be used; the message names every offending field."""


def _format_errors(exc: ValidationError, source: str) -> str:
    lines = [f"{source}: {exc.error_count()} problem(s)"]
    for err in exc.errors():
        # pydantic names the member of a tagged union (controller.optimal_predictive.horizon): drop the tag
        parts = [part for part in err["loc"] if part not in _UNION_TAGS]
        loc = "".join(f"[{part}]" if isinstance(part, int) else f".{part}" for part in parts).lstrip(".")
        if err["type"] in ("union_tag_invalid", "union_tag_not_found"):
            loc += "." + str(err.get("ctx", {}).get("discriminator", "")).strip("'")
        loc = loc or "(top level)"
        msg = err["msg"]
        if err["type"] == "missing":
            msg = "missing required field"
        elif err["type"] == "extra_forbidden":
            msg = "unknown field (check its spelling)"
        got = err.get("input")
        shown = "" if err["type"] in ("missing", "extra_forbidden") or isinstance(got, dict) else f" (got {got!r})"
        lines.append(f"  - {loc}: {msg}{shown}")
    return "\n".join(lines)


def load_scenario(file: str | FilePath) -> Scenario:
    """Read and validate a scenario TOML file (or the name of a built-in scenario)."""
    file = FilePath(file)
    if not file.exists() and file.suffix == "" and str(file) in builtin_scenarios():
        return Scenario.from_dict(tomllib.loads(builtin_scenario_text(str(file))), source=str(file))
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario {file}: {exc.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{file}: not valid TOML: {exc}") from None
    return Scenario.from_dict(data, base_dir=str(file.parent), source=str(file))


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package."""
    folder = resources.files("offset_tracking") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def builtin_scenario_text(name: str) -> str:
    """The TOML text of a built-in scenario."""
    if name not in builtin_scenarios():
        raise ScenarioError(f"no built-in scenario {name!r}; there are: {', '.join(builtin_scenarios())}")
    return (resources.files("offset_tracking") / "scenarios" / f"{name}.toml").read_text(encoding="utf-8")
