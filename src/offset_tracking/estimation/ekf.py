"""State estimation for the field: GNSS fixes with their latency, the dual-antenna heading, the
steering encoder, the speed, an IMU's roll, pitch and yaw rate and the steering commands, fused
through the actuator and vehicle models by an extended Kalman filter; and the prediction of the state over
the dead time (delay compensation) from the same models (:class:`~.predictor.Predictor`). The
filter's inner loops (the transition, the covariance's propagation, the update) are the compiled
functions of :mod:`.kernels`.

The module depends on the plant's models only; its inputs are plain numbers, so the simulator,
the replay of a log and the ROS node feed it alike::

    est = Estimator(EstimatorParams(...), wheelbase, actuator_model, limit=steering_limit)
    est.fix(t_taken, x, y, heading)    # a GNSS fix of the antenna, stamped when it was *taken*
    est.encoder(t, angle)               # the steering encoder δ_m
    est.command(t, u)                   # every steering command sent (drives the actuator model)
    est.speed(t, v)                     # m/s at O
    est.imu(t, roll, pitch)             # rad (REP 103), optional
    est.gyro(t, yaw_rate)               # rad/s, the mean since the previous reading, optional
    e = est.estimate(t)                 # an Estimate at time t (now)
    e.ahead()                           # the state when the next command reaches the wheels

Model (continuous, world frame; state x = (X, Y, θ, δ, b_R, k_R, b_F, k_F))::

    a     = g (n_y cos θ − n_x sin θ) − v² tan δ / L      lateral acceleration (left-positive)
    β_R   = b_R + k_R a,  β_F = b_F + k_F a                 sideslip of each axle
    Ẋ, Ẏ  = v (cos, sin)(θ + β_R)
    θ̇     = v cos β_R (tan(δ + β_F) − tan β_R) / L
    δ     = actuator model (dead time, dead band, lag, rate limit, saturation) driven by the
            commands; its angle averaged over each step drives the kinematics, as in the plant
    b, k  random walks
    b_g   the gyro's bias, a random walk: with the gyro, a ninth state kept apart from the eight
          above (``Estimator.gyro_bias``; the covariances handed out are the eight's)

(n_x, n_y) is the horizontal part of the terrain's normal in the world, from the IMU's roll and
pitch rotated by the estimated heading and low-pass filtered (a plane's normal is fixed in the
world). It takes the raised antenna's offset h·n out of each fix (terrain compensation) and gives
the slope's part of the lateral acceleration, so that the slip model holds whatever the heading:
the slope term of each axle is its gain times g sin σ sin(ψ_downhill − θ). Without an IMU, n = 0
and the offsets b absorb the slope. The steering bias shows up in b_F, where it acts.

Filter: the *core* runs at the time of the latest fix. When a fix arrives (it was taken
``latency`` earlier), the core's mean is propagated from the previous fix to this one through the
models and the buffered commands (10 ms steps), the encoder readings of that interval are
compared with the model's angle at their own times, and one update takes the fix (position,
heading), the encoders' mean residual and the gyro's mean yaw rate over the interval against the
model's heading change (the heading at the previous fix is cloned: its error, correlated with
the new heading's through the propagation, is part of that residual's; the gyro's scalar row
goes first, then the fix's rows, those with one Cholesky factorisation, :meth:`Estimator._update`).
The covariance is propagated once per fix interval with the Jacobian at its start (second-order
Φ = I + AΔ + (AΔ)²/2). The estimate at *now* is the core's mean propagated over the fix's age
with the commands sent since (the age is compensated, not ignored), and :meth:`Estimate.ahead`
propagates it further over the actuator's dead time with the commands already in the pipeline:
that is the delay compensation, exact on a noise-free plant whose model is known.

With ``defer`` (the default) the estimate uses a fix one control step after it arrives, so that
no step pays for both the filter and the re-propagation to now; through :meth:`Estimator.step`
(the simulator, the ROS node's core) the filter's own work is split between those two steps as
well: the propagation to the fix in the step it arrives, its update in the next (the same
numbers: nothing in between uses the update). The prediction over the dead time, once a law
asks for it, is made with each estimate, in the same compiled call.

The filter is written by hand rather than with filterpy: a filterpy ``ExtendedKalmanFilter``
predict/update pair costs more than the whole budget of a control step (estimator and law
≤ 100 µs in CPython; see ``benchmarks/estimator_bench.py``), and the delayed fixes need the
buffered re-propagation anyway. What filterpy would give (the update equations) is eight lines here.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal, Mapping, NamedTuple

import numpy as np
from pydantic import Field, field_validator

from ..parameters import Parameters
from ..plant.actuator import ActuatorParams
from ..plant.sensors import MEMS_RATE_BIAS, MEMS_RATE_NOISE, GNSSParams, IMUParams
from ..plant.slip import GRAVITY, GROUND_PRESETS, SlipParams
from .kernels import kernel, warm_up
from .predictor import Predictor

__all__ = ["EstimatorParams", "Estimator", "Estimate", "STATE_NAMES", "SLIP_NAMES", "carry_over", "patch_drift"]

#: The filter's state, in order.
STATE_NAMES = ("x", "y", "heading", "steering", "rear_offset", "rear_gain", "front_offset", "front_gain")
#: The slip model's parameters (rad, rad per m/s²).
SLIP_NAMES = STATE_NAMES[4:]

_X, _Y, _TH, _D, _BR, _KR, _BF, _KF, _BG = range(9)  # _BG: the gyro's bias, an internal ninth state
_MAX_CHUNK = 0.1  # s: the covariance is propagated with one Jacobian over at most this long
_MAX_GAP = 5.0  # s: a longer gap between fixes re-initialises the pose
_RATE_FLOOR = 3e-4  # rad/s: the least σ of a gyro residual (the models' own error over an interval)
_NO_CLONE = np.empty(0)  # (the kernels' "none")

#: What the fields the plant's sections give default to without a plant (a standalone estimator).
_STANDALONE = {"step": 0.01, "position_noise": 0.018, "heading_noise": math.radians(0.3),
               "encoder_noise": math.radians(1.0), "antenna_height": 0.0, "rate_noise": MEMS_RATE_NOISE,
               "rate_bias": MEMS_RATE_BIAS, "process_position": 0.003}


class EstimatorParams(Parameters):
    """The state estimator between the sensors and the laws (the scenario's ``[estimator]``
    table; SI units, σ of white noises, random-walk intensities per √s).

    ``kind = "auto"`` (the default) runs it whenever the plant is not ideal (GNSS, encoder noise,
    dead time, dead band, steering bias, slip or a raised antenna), so field scenarios get it
    without edits; ``"ekf"`` always, ``"none"`` never (the laws then see the raw fix and encoder).
    The measurement noises, the antenna's height and the step default to the plant's own sections
    (:meth:`for_plant`: the sensors' datasheets); a fix's σ is then √(noise² + bias²).

    Parameters
    ----------
    kind : {"auto", "ekf", "none"}, default "auto"
        When the estimator runs (see above).
    step : float, optional
        s, integration step of the models; default the simulation's (the plant's: the prediction
        is then exact), 0.01 s standalone; in (0, 0.1].
    position_noise : float, optional
        m, σ of a fix per axis (its white noise and its slow bias: the bias cannot be observed,
        only allowed for); default √(gnss.position_noise² + gnss.bias_sigma²), at least 1 mm;
        0.018 m standalone; in (0, 1].
    heading_noise : float, optional
        rad, σ of the dual-antenna heading; default gnss.heading_noise (at least 1e-4), 0.3°
        standalone; in (0, 0.2].
    encoder_noise : float, optional
        rad, σ of the steering encoder; default actuator.encoder_noise (at least 1e-4), 1°
        standalone; in (0, 0.1].
    antenna_height : float, optional
        m, the antenna up the body's vertical axis above O (terrain compensation); default
        gnss.antenna_height, 0 standalone; in [0, 10].
    process_position : float, optional
        m/√s, the position's random-walk intensity for what the models miss: default the drift the
        slip's variation along the path leaves ([slip], :func:`patch_drift`): a slip that varies
        by σ_β over a correlation length ℓ_c moves O sideways at σ_v = v σ_β, a random walk of
        intensity σ_v √(2 ℓ_c / v) over longer times (the library's slope, ±10 % grass patches
        over 5 m across 0.1 rad at 1 m/s: 0.0093 m/√s); at least 0.003, which is also the
        default without a slope and a slip offset (the steady slip is what the patches scale)
        and standalone; in [0, 1].
    process_heading, process_steering : float
        Random-walk intensities (rad/√s 0.002, rad/√s 0.005) for what the models miss; in
        [0, 1].
    process_slip_offset, process_slip_gain : float
        How fast the ground may change (ground patches): 0.0005 rad/√s and 0.002 rad/(m/s²)/√s;
        in [0, 1].
    slip : bool, default True
        Estimate the slip model; false: no slip states (the kinematic bicycle).
    prior_rear_offset, prior_front_offset : float, default 0.0
        rad, b_R and b_F to start from (e.g. carried over from a previous pass, :func:`carry_over`);
        in [−0.3, 0.3].
    prior_rear_gain, prior_front_gain : float, optional
        rad per m/s², k_R and k_F to start from; in [−1, 1]; default ``prior_ground``'s.
    prior_ground : {"grass", "dry", "wet", "none"}, default "grass"
        The ground the prior gains not given are taken from
        (:data:`~offset_tracking.plant.slip.GROUND_PRESETS`): the operator's declaration where
        there is one (a belief, not the plant's ground). The default is the middle of the table:
        every tyre slips when it turns or stands across a slope, so zero gains are not a neutral
        prior but the table's edge, and with them a first pass on a slope learns the slope's pull
        from the drift instead of predicting it from the IMU (measured on dry, grass and wet
        ground: docs/field.md). ``"none"``: zero gains, nothing known (``None``, the default
        before, is taken as ``"none"``).
    prior_offset_sigma : float, default 0.01
        rad, σ of the prior offsets; in [0, 1].
    prior_gain_sigma : float, default 0.04
        rad per m/s², σ of the prior gains; in [0, 1].
    prior_terrain : tuple of float, optional
        The terrain normal's horizontal part (n_x, n_y) to start from (a previous pass).
    terrain_time : float, default 2.0
        s, low-pass time constant of the terrain normal from the IMU; in (0, 600].
    min_speed : float, default 0.2
        m/s: slower, the slip parameters are not updated (unobservable when stopped); in [0, 20].
    gate : float, default 30.0
        A fix whose normalised innovation squared (position, heading and the encoders' mean
        residual: χ² with 3 or 4 degrees of freedom) exceeds this is refused as an outlier (about
        a 1-in-10⁵ event for a true fix); the gyro's row over a fix interval (χ², 1 degree of
        freedom) likewise, the fix then filtered without it (``Estimator.gyro_refused`` counts
        them); 0: no gate; in [0, 1e6].
    defer : bool, default True
        A fix is filtered in the step it arrives and its correction brought to *now* at the next
        step (the estimate uses it one control period later; the age compensation makes that
        exact in the models): no step pays for both the filter and a full re-propagation. False:
        both in the step it arrives. With it, :meth:`Estimator.step` also splits the filter's
        work between the two steps (``Estimator.fix(..., defer_update=True)``), the same numbers.
    gyro : bool, default True
        Use the gyro's yaw rate where readings come (:meth:`Estimator.gyro`).
    rate_noise : float, optional
        rad/s/√Hz, the gyro's noise density; default imu.rate_noise, the MEMS value
        (0.01 °/s/√Hz) standalone; in [0, 0.1).
    rate_bias : float, optional
        rad/s, σ of the gyro's bias at the start: the filter estimates it (a ninth state, kept
        apart from :data:`STATE_NAMES`: :attr:`Estimator.gyro_bias`); default imu.rate_bias,
        0.01 °/s standalone; in [0, 0.1).
    process_rate_bias : float, default 1e-5
        rad/s/√s, how fast the gyro's bias drifts (its bias instability); in [0, 0.1].
    """

    kind: Literal["auto", "ekf", "none"] = Field("auto", description="auto: on for a non-ideal plant; ekf: always; "
                                                                      "none: the laws see the raw sensors")
    step: float | None = Field(None, gt=0, le=0.1, description="s, integration step of the models (default the "
                                                               "simulation's)")
    position_noise: float | None = Field(None, gt=0, le=1, description="m, σ of a fix per axis (default from [gnss])")
    heading_noise: float | None = Field(None, gt=0, le=0.2, description="rad, σ of the fix's heading (default "
                                                                        "from [gnss])")
    encoder_noise: float | None = Field(None, gt=0, le=0.1, description="rad, σ of the steering encoder (default "
                                                                        "from [actuator])")
    antenna_height: float | None = Field(None, ge=0, le=10, description="m, the antenna above O (default from "
                                                                        "[gnss])")
    process_position: float | None = Field(None, ge=0, le=1, description="m/√s, model error of the position "
                                                                       "(default from [slip]: the patches' drift)")
    process_heading: float = Field(0.002, ge=0, le=1, description="rad/√s, model error of the heading")
    process_steering: float = Field(0.005, ge=0, le=1, description="rad/√s, model error of the actuator")
    process_slip_offset: float = Field(0.0005, ge=0, le=1, description="rad/√s, how fast the slip offsets drift")
    process_slip_gain: float = Field(0.002, ge=0, le=1, description="rad/(m/s²)/√s, how fast the slip gains drift")
    slip: bool = Field(True, description="estimate the slip model (false: kinematic bicycle only)")
    prior_rear_offset: float = Field(0.0, ge=-0.3, le=0.3, description="rad, b_R to start from")
    prior_rear_gain: float | None = Field(None, ge=-1, le=1, description="rad per m/s², k_R to start from "
                                                                       "(default: prior_ground's)")
    prior_front_offset: float = Field(0.0, ge=-0.3, le=0.3, description="rad, b_F to start from")
    prior_front_gain: float | None = Field(None, ge=-1, le=1, description="rad per m/s², k_F to start from "
                                                                        "(default: prior_ground's)")
    prior_ground: Literal["grass", "dry", "wet", "none"] = Field(
        "grass", description="the ground the prior gains not given are taken from (default the table's middle; "
                             "none: zero gains)")
    prior_offset_sigma: float = Field(0.01, ge=0, le=1, description="rad, σ of the prior offsets")
    prior_gain_sigma: float = Field(0.04, ge=0, le=1, description="rad per m/s², σ of the prior gains")
    prior_terrain: tuple[float, float] | None = Field(None, strict=False,  # a TOML list
                                                      description="terrain normal's (n_x, n_y) to start from")
    terrain_time: float = Field(2.0, gt=0, le=600, description="s, low-pass of the IMU's terrain normal")
    min_speed: float = Field(0.2, ge=0, le=20, description="m/s: slower, the slip is not updated")
    gate: float = Field(30.0, ge=0, le=1e6, description="outlier gate on a fix's normalised innovation, and on "
                                                          "the gyro's row (0: none)")
    defer: bool = Field(True, description="bring a fix's correction to now one step after it is filtered")
    gyro: bool = Field(True, description="use the gyro's yaw rate where readings come")
    rate_noise: float | None = Field(None, ge=0, lt=0.1, description="rad/s/√Hz, the gyro's noise density "
                                                                     "(default from [imu])")
    rate_bias: float | None = Field(None, ge=0, lt=0.1, description="rad/s, σ of the gyro's bias at the start "
                                                                    "(default from [imu])")
    process_rate_bias: float = Field(1e-5, ge=0, le=0.1, description="rad/s/√s, how fast the gyro's bias drifts")

    @field_validator("prior_ground", mode="before")
    @classmethod
    def _no_ground_is_none(cls, value: Any) -> Any:
        """``None`` (the default before the prior became a typical ground's) means ``"none"``."""
        return "none" if value is None else value

    #: the fields :meth:`for_plant` fills
    plant_fields: ClassVar[tuple[str, ...]] = tuple(_STANDALONE)

    @property
    def prior(self) -> tuple[float, float, float, float]:
        """(b_R, k_R, b_F, k_F) to start from."""
        ground = GROUND_PRESETS[self.prior_ground]
        rear = ground["rear_gain"] if self.prior_rear_gain is None else self.prior_rear_gain
        front = ground["front_gain"] if self.prior_front_gain is None else self.prior_front_gain
        return (self.prior_rear_offset, rear, self.prior_front_offset, front)

    def for_plant(self, gnss: GNSSParams | None = None, actuator: ActuatorParams | None = None,
                  step: float | None = None, imu: IMUParams | None = None, slip: SlipParams | None = None,
                  speed: float | None = None) -> "EstimatorParams":
        """These parameters with the fields not given taken from the plant's sections.

        Parameters
        ----------
        gnss : GNSSParams, optional
            The receiver: σ of a fix √(position_noise² + bias_sigma²) (at least 1 mm), of the
            heading (at least 1e-4 rad), the antenna's height.
        actuator : ActuatorParams, optional
            The encoder's σ (at least 1e-4 rad).
        step : float, optional
            The plant's integration step (s).
        imu : IMUParams, optional
            The gyro's noise density and bias; without its yaw rate (no IMU, or ``yaw_rate``
            false) ``gyro`` is turned off (no readings will come: no bias state).
        slip : SlipParams, optional
            The ground: ``process_position`` from its patches (:func:`patch_drift`) at ``speed``.
        speed : float, optional
            m/s, the planned speed (default 1).

        Returns
        -------
        EstimatorParams
            A copy with every field of :attr:`plant_fields` set (the standalone defaults where
            neither this model nor the plant gives one).
        """
        plant: dict[str, float] = {}
        if gnss is not None:
            plant.update(position_noise=max(math.hypot(gnss.position_noise, gnss.bias_sigma), 1e-3),
                         heading_noise=max(gnss.heading_noise, 1e-4), antenna_height=gnss.antenna_height)
        if actuator is not None:
            plant["encoder_noise"] = max(actuator.encoder_noise, 1e-4)
        if step is not None:
            plant["step"] = float(step)
        if imu is not None:
            plant.update(rate_noise=imu.rate_noise, rate_bias=imu.rate_bias)
        if slip is not None:
            plant["process_position"] = max(patch_drift(slip, 1.0 if speed is None else speed),
                                            _STANDALONE["process_position"])
        extra = {} if imu is None or imu.has_gyro else {"gyro": False}  # no readings will come
        values = {name: getattr(self, name) if getattr(self, name) is not None else plant.get(name, default)
                  for name, default in _STANDALONE.items()}
        return self.replace(**values, **extra)  # type: ignore[return-value]


def patch_drift(slip: SlipParams, speed: float) -> float:
    """The random-walk intensity (m/√s) of O's sideways drift that the ground's patches leave:
    they scale the rear axle's sideslip β_R by 1 + ε, ε of σ ``patch_sigma`` over
    ``patch_length`` (m of travel), so O moves sideways at v ε β_R, a velocity of σ_v = v σ_ε |β_R|
    with a correlation time ℓ_c / v, whose integral is a random walk of intensity σ_v √(2 ℓ_c / v)
    over longer times. β_R is the slope's steady one across it, |b_R| + |k_R| g sin(slope) (the
    turns' share, k_R v² c, comes and goes with the path's curvature and is left out).

    Parameters
    ----------
    slip : SlipParams
        The ground.
    speed : float
        m/s.

    Returns
    -------
    float
        m/√s (0 without patches, or without a slope and a slip offset).
    """
    v = max(abs(float(speed)), 0.05)
    beta = abs(slip.rear_offset) + abs(slip.rear_gain) * GRAVITY * math.sin(slip.slope)
    return v * slip.patch_sigma * beta * math.sqrt(2.0 * slip.patch_length / v)


@dataclass(slots=True)
class Estimate:
    """The estimator's state at ``time``, what the laws act on (``Observation.estimate``).

    Parameters
    ----------
    time : float
        s, the time the estimate is brought to (now).
    x, y, heading : float
        The pose of O (m, m, rad; world frame).
    steering : float
        rad, the actuator's angle (as its encoder would read it).
    rear_offset, rear_gain, front_offset, front_gain : float
        The slip model: β = offset + gain × a per axle (rad, rad per m/s²).
    terrain : tuple of float
        The terrain normal's horizontal part (n_x, n_y) in the world (see the module docstring).
    speed : float
        m/s at O.
    fix_age : float
        s, the age of the latest fix used.
    last_command : float
        rad, the latest steering command sent.
    dead_time : float
        s, the actuator's dead time (the default horizon of :meth:`ahead`).
    source : Estimator, optional
        The estimator (for :meth:`ahead` and :meth:`covariance`).
    version : int, default 0
        The filter's core version the estimate comes from.
    """

    time: float
    x: float
    y: float
    heading: float
    steering: float
    rear_offset: float
    rear_gain: float
    front_offset: float
    front_gain: float
    terrain: tuple[float, float]
    speed: float
    fix_age: float
    last_command: float
    dead_time: float
    source: "Estimator | None" = field(default=None, repr=False)
    version: int = 0

    def lateral_acceleration(self, heading: float, curvature: float) -> float:
        """a = g (n_y cos θ − n_x sin θ) − v² c at heading θ on curvature c.

        Parameters
        ----------
        heading : float
            θ (rad).
        curvature : float
            c (1/m, left-positive) of the motion.

        Returns
        -------
        float
            m/s², left-positive.
        """
        nx, ny = self.terrain
        return GRAVITY * (ny * math.cos(heading) - nx * math.sin(heading)) - self.speed * self.speed * curvature

    def sideslip(self, heading: float, curvature: float) -> tuple[float, float]:
        """The sideslip angles of the slip model, β = b + k a per axle, a the
        :meth:`lateral_acceleration` there.

        Parameters
        ----------
        heading, curvature : float
            Where (rad; 1/m, left-positive).

        Returns
        -------
        rear, front : float
            β_R, β_F (rad, left-positive).
        """
        a = self.lateral_acceleration(heading, curvature)
        return self.rear_offset + self.rear_gain * a, self.front_offset + self.front_gain * a

    def ahead(self, horizon: float | None = None) -> tuple[float, float, float, float]:
        """The state predicted ``horizon`` s ahead with the commands already sent.

        Parameters
        ----------
        horizon : float, optional
            s; default the dead time (when the next command reaches the wheels).

        Returns
        -------
        tuple of float
            (X, Y, θ, δ): m, m, rad, rad.
        """
        if self.source is None:
            raise RuntimeError("this estimate has no estimator to predict with")
        return self.source.predict(self, self.dead_time if horizon is None else horizon)

    def covariance(self) -> np.ndarray:
        """The error covariance at ``time``.

        Returns
        -------
        numpy.ndarray
            8 × 8, state order :data:`STATE_NAMES`.
        """
        if self.source is None:
            raise RuntimeError("this estimate has no estimator")
        return self.source.covariance(self.time, self.version)

    def row(self) -> dict[str, Any]:
        """The estimate as one row of a log of estimates (``RunResult.estimates``).

        Returns
        -------
        dict
            ``t``, the state (:data:`STATE_NAMES`) and, with its estimator, ``covariance`` (8 × 8).
        """
        out: dict[str, Any] = {"t": self.time}
        out.update(zip(STATE_NAMES, (self.x, self.y, self.heading, self.steering, self.rear_offset,
                                     self.rear_gain, self.front_offset, self.front_gain)))
        if self.source is not None:
            out["covariance"] = self.covariance()
        return out


class _Waiting(NamedTuple):
    """A fix whose update waits (``Estimator.fix(..., defer_update=True)``): ``Estimator._filter``'s
    arguments."""

    x: float
    y: float
    heading: float
    gyro: tuple | None  # the gyro's residual over the fix interval, taken when it arrived
    saved: tuple  # (core, core time, P, encoders) before it
    previous: tuple  # (version, core, core time, P) before it
    speed: float  # when it arrived
    calls: int  # the estimate() count then


class Estimator:
    """The extended Kalman filter of the module docstring.

    Parameters
    ----------
    params : EstimatorParams
        Its noises, process noises and priors; the fields the plant would give and ``params``
        does not are the standalone defaults (:meth:`EstimatorParams.for_plant`).
    wheelbase : float
        L (m).
    actuator : ActuatorParams
        The actuator model (with its dead time), what the commands go through.
    initial_steering : float, default 0.0
        The actuator's angle at the start (rad); also the command in force before the first one
        is sent.
    limit : float, default 0.6
        δ_max (rad), the steering limit (the actuator model's saturation).
    """

    def __init__(self, params: EstimatorParams, wheelbase: float, actuator: ActuatorParams,
                 initial_steering: float = 0.0, *, limit: float = 0.6) -> None:
        params = params.for_plant()
        self.params = params
        self.wheelbase = float(wheelbase)
        self.actuator = actuator
        self.limit = float(limit)
        self.predictor = Predictor(wheelbase, actuator, params.step, initial_steering, limit=limit)
        warm_up()  # (compiled or loaded now, not in the first control step)
        self._k_transition = kernel("transition")
        self._k_covariance = kernel("propagate_covariance")
        self._k_update = kernel("update")
        self._k_filter = kernel("filter_fix")
        self._initial_steering = float(initial_steering)
        p = params
        self._R_fix = np.diag([p.position_noise ** 2, p.position_noise ** 2, p.heading_noise ** 2])
        q = [p.process_position ** 2, p.process_position ** 2, p.process_heading ** 2, p.process_steering ** 2]
        q += [p.process_slip_offset ** 2, p.process_slip_gain ** 2] * 2 if p.slip else [0.0] * 4
        # with the gyro, a ninth state: its bias (the covariance's last row; the mean self._bias)
        self._n = 9 if p.gyro else 8
        if p.gyro:
            q.append(p.process_rate_bias ** 2)
        self._q = np.array(q)
        self._Q = np.diag(self._q)
        # slow: the slip frozen (too slow to observe it); the gyro's bias not (standing still shows it best)
        self._Q_pose = np.diag(self._q[:4].tolist() + [0.0] * 4 + self._q[8:].tolist())
        self._eye = np.eye(self._n)
        self._R_fix_enc = {}
        for n in range(1, 9):
            R = np.zeros((4, 4))
            R[:3, :3] = self._R_fix
            R[3, 3] = p.encoder_noise ** 2 / n
            self._R_fix_enc[n] = R
        self.reset()

    # ---- state -------------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget every input and the state (the priors are taken again at the next fix)."""
        p = self.params
        self.predictor.reset(self._initial_steering)
        self._core: list[float] | None = None  # mean at the core time (None before the first fix)
        self._core_t = 0.0
        self._P = np.zeros((self._n, self._n))
        self._bias = 0.0  # rad/s, the gyro's bias (with the gyro)
        self._now: tuple[float, float, float, float] | None = None  # (X, Y, θ, δ) at _now_t
        self._now_t = 0.0
        self._now_slip: list[float] | None = None
        self._previous: tuple | None = None  # (version, core, core time, P) before the last fix
        self._phi_cache: tuple | None = None
        self._pending: tuple | None = None  # (Φ, Q, span) of the covariance's last chunk to a fix
        self._waiting: _Waiting | None = None  # a fix whose update waits for the next step
        self._arrived: list | None = None  # the encoder readings that came while it waits
        self._tentative: tuple | None = None  # (time, the prediction over the dead time made with the estimate)
        self._history: dict[int, tuple] = {}  # µs → (t, X, Y, θ, δ, core version) of the last now-states
        self._encoders: list[tuple[float, float]] = []
        self._rates: list[tuple[float, float, float]] = []  # the gyro's (time, mean rate, interval)
        self._rate_t: float | None = None  # the time of its latest reading
        self._clone: tuple | None = None  # (time, heading, Cov(state, heading), its variance) of the previous fix
        self._speed = 0.0
        self._terrain = tuple(p.prior_terrain) if p.prior_terrain is not None else (0.0, 0.0)
        self._has_terrain = p.prior_terrain is not None
        self._imu_t: float | None = None
        self._pending_attitude: tuple[float, float, float] | None = None
        self._imu_dt, self._imu_k = -1.0, 0.0
        self._ahead: tuple[float, tuple[float, float, float, float]] | None = None  # (time of the estimate, state)
        self._eager = False  # whether estimate() makes the prediction over the dead time (predict() asked for it)
        self._core_version = 0  # fixes filtered
        self._now_version = -1  # the core version the now-state was propagated from
        self._calls = 0  # estimate() calls
        self._core_calls = -1  # the estimate() count when the core was last updated
        self.fixes_used = 0
        self.fixes_refused = 0
        self.gyro_refused = 0  # the gyro's rows left out as outliers

    def _initialise(self, t: float, x: float, y: float, heading: float) -> None:
        p = self.params
        delta = self._encoders[-1][1] if self._encoders else self._initial_steering
        self._core = [x, y, heading, delta, *p.prior] if p.slip else [x, y, heading, delta, 0.0, 0.0, 0.0, 0.0]
        self._core_t = t
        s_o, s_g = (p.prior_offset_sigma, p.prior_gain_sigma) if p.slip else (0.0, 0.0)
        # the gyro's bias belongs to the sensor, not the pose: a re-initialisation after a gap keeps it
        bias_var = self._P[_BG, _BG] if p.gyro and self._P[_BG, _BG] > 0 else max(p.rate_bias, 1e-6) ** 2
        self._P = np.diag([p.position_noise ** 2, p.position_noise ** 2, p.heading_noise ** 2,
                           (p.encoder_noise if self._encoders else 1e-3) ** 2, s_o ** 2, s_g ** 2, s_o ** 2, s_g ** 2]
                          + ([bias_var] if p.gyro else []))
        self._encoders = [e for e in self._encoders if e[0] > t]
        self._core_version += 1
        self._core_calls = -1  # a first fix is used at once

    # ---- inputs ------------------------------------------------------------------------------

    def command(self, t: float, u: float) -> None:
        """A steering command sent (in time order; rad at ``t`` s): the actuator model's input
        (:meth:`Predictor.command`).

        Parameters
        ----------
        t, u : float
            The time it was sent and the command.
        """
        self.predictor.command(t, u)

    def speed(self, t: float, v: float) -> None:
        """The forward speed measured (a non-finite one is ignored).

        Parameters
        ----------
        t : float
            s.
        v : float
            m/s at O.
        """
        if math.isfinite(v):
            self._speed = float(v)

    def encoder(self, t: float, angle: float) -> None:
        """The steering encoder's reading (a non-finite one, or one not after the core, is ignored).

        Parameters
        ----------
        t : float
            s.
        angle : float
            δ_m (rad).
        """
        if self._arrived is not None and math.isfinite(angle):  # (a fix waits: kept for its refusal)
            self._arrived.append((float(t), float(angle)))
        if math.isfinite(angle) and (self._core is None or t > self._core_t):
            if self._core is None and not self.predictor._times:  # before anything: the angle held
                self.predictor.initial_command = float(angle)
            self._encoders.append((float(t), float(angle)))

    def imu(self, t: float, roll: float, pitch: float) -> None:
        """The IMU's roll and pitch: the terrain normal, low-pass filtered (before the first fix the
        reading waits for its heading).

        Parameters
        ----------
        t : float
            s.
        roll, pitch : float
            rad, REP 103: roll > 0 the right side down, pitch > 0 the nose down.
        """
        if not (math.isfinite(roll) and math.isfinite(pitch)):
            return
        heading = self._now[2] if self._now is not None else (self._core[_TH] if self._core is not None else None)
        if heading is None:  # no heading yet: the first fix's will turn it into the world
            self._pending_attitude = (float(t), float(roll), float(pitch))
            return
        self._terrain_from(t, roll, pitch, heading)

    def gyro(self, t: float, yaw_rate: float) -> None:
        """The gyro's yaw rate: the mean rate since its previous reading (a reading is dropped with
        the interval it covers if it is non-finite; the first one only starts the count).

        Parameters
        ----------
        t : float
            s, the end of the interval the reading covers.
        yaw_rate : float
            rad/s, left-positive.
        """
        previous, self._rate_t = self._rate_t, float(t)
        if previous is None or not math.isfinite(yaw_rate) or t <= previous or not self.params.gyro:
            return
        rates = self._rates
        rates.append((float(t), float(yaw_rate), float(t) - previous))
        if len(rates) > 1100:  # (those before the last fix go at each fix; this is _MAX_GAP at 200 Hz)
            del rates[:100]

    def _gyro_residual(self, t0: float, t1: float, heading0: float) -> tuple[float, float] | None:
        """The gyro's mean rate over the readings in (t0, t1] less its estimated bias and the
        model's heading change over it, per second, and its white part's variance; None without
        readings covering at least half of it."""
        rates = self._rates
        n, count, first, last = 0, len(rates), t0 + 1e-9, t1 + 1e-9
        while n < count and rates[n][0] <= first:
            n += 1
        if n:
            del rates[:n]
        covered = total = 0.0
        for t, rate, span in rates:
            if t > last:
                break
            covered += span
            total += rate * span
        span = t1 - t0
        if covered < 0.5 * span:
            return None
        p = self.params
        model = math.remainder(self._core[_TH] - heading0, math.tau) / span
        return total / covered - self._bias - model, p.rate_noise ** 2 / covered + _RATE_FLOOR ** 2

    def _terrain_from(self, t: float, roll: float, pitch: float, heading: float) -> None:
        fwd, left = math.cos(roll) * math.sin(pitch), -math.sin(roll)
        c, s = math.cos(heading), math.sin(heading)
        nx, ny = fwd * c - left * s, fwd * s + left * c
        if not self._has_terrain:
            self._terrain = (nx, ny)
            self._has_terrain = True
        else:
            dt = max(t - (self._imu_t if self._imu_t is not None else t), 0.0)
            if dt != self._imu_dt:  # the filter's factor, for the (usually constant) reading interval
                self._imu_dt, self._imu_k = dt, 1.0 - math.exp(-dt / self.params.terrain_time)
            k = self._imu_k
            ox, oy = self._terrain
            self._terrain = (ox + k * (nx - ox), oy + k * (ny - oy))
        self._imu_t = float(t)

    def fix(self, t_taken: float, x: float, y: float, heading: float, *, defer_update: bool = False) -> bool:
        """A GNSS fix of the antenna: filtered at the time it was taken (see the module docstring).

        Parameters
        ----------
        t_taken : float
            s, when the fix was taken (not when it arrived).
        x, y : float
            m, the antenna's position (world frame).
        heading : float
            rad, the dual-antenna heading.

        defer_update : bool, default False
            With ``defer`` (:class:`EstimatorParams`), leave the fix's update to the next
            :meth:`estimate` after this step's where that estimate would not use the fix anyway
            (it defers a fix one version ahead of its now-state; otherwise, e.g. a second fix in
            the step, the fix is filtered at once): the filter's work is then split between the
            two steps, the propagation to the fix (and the gyro's residual over the interval) in
            this one and the update in the next, with the same results (what :meth:`step` does).
            Such a fix is counted used or refused (``fixes_used``, ``fixes_refused``) when its
            update runs, and this returns True for it. Anything that needs the update before
            (another fix, :meth:`covariance` of a version after the fix's, :meth:`slip_state`,
            :attr:`gyro_bias`) runs it first. Two things can differ from filtering at once, both
            for a fix its update then refuses: in the step it arrives in, the estimate's
            ``fix_age`` counts from it, and the covariance of the version before it is
            propagated with the actuator's lag judged by the command at the fix's time (as for
            an accepted fix) rather than the core's.

        Returns
        -------
        bool
            False if it is refused: non-finite, not after the last one used, or an outlier (gate).
        """
        self._complete()  # (a fix whose update waits: before this one)
        if not (math.isfinite(t_taken) and math.isfinite(x) and math.isfinite(y) and math.isfinite(heading)):
            self.fixes_refused += 1
            return False
        if self._pending_attitude is not None:
            self._terrain_from(*self._pending_attitude, heading)
            self._pending_attitude = None
        h = self.params.antenna_height
        if h > 0:
            x -= h * self._terrain[0]
            y -= h * self._terrain[1]
        if self._core is None or t_taken - self._core_t > _MAX_GAP:
            self._initialise(t_taken, x, y, heading)
            self.fixes_used += 1
            return True
        if t_taken <= self._core_t:
            self.fixes_refused += 1
            return False
        saved = (self._core, self._core_t, self._P, self._encoders)
        previous = (self._core_version, self._core, self._core_t, self._P)
        # the heading at the previous fix, cloned (propagated with the state: its covariance with it)
        self._clone = ((self._core_t, self._core[_TH], self._P[:, _TH].copy(), self._P[_TH, _TH])
                       if self._rates else None)
        self._propagate_core(t_taken)
        clone = self._clone
        gyro = self._gyro_residual(clone[0], self._core_t, clone[1]) if clone is not None else None
        waiting = _Waiting(x, y, heading, gyro, saved, previous, self._speed, self._calls)
        # deferred only where this step's estimate would not use the fix anyway (its now-state
        # from the core as it was: the estimate defers a fix one version ahead of it)
        if defer_update and self.params.defer and self._now is not None and self._now_version == self._core_version:
            self._waiting = waiting
            self._arrived = []
            return True
        return self._filter(*waiting)

    def _filter(self, x: float, y: float, heading: float, gyro: tuple | None, saved: tuple, previous: tuple,
                speed: float, calls: int, arrived: list | None = None) -> bool:
        """The update of a fix the core was propagated to (:meth:`_update`, with the gyro's
        residual over the interval ``gyro``) and what follows it; ``speed`` and ``calls`` those
        when it arrived, ``arrived`` the encoder readings that came while it waited (those after
        the core before it go back with a refused fix's state, as they would have been taken)."""
        if not self._update(x, y, heading, speed, gyro):
            self._core, self._core_t, self._P, self._encoders = saved
            if arrived:
                self._encoders = self._encoders + [e for e in arrived if e[0] > self._core_t]
            self.fixes_refused += 1
            return False
        self._previous = previous
        self.fixes_used += 1
        self._core_version += 1
        self._core_calls = calls
        if self.fixes_used % 8 == 0:  # (the commands' list grows by two per fix: pruned now and then)
            self.predictor.forget_before(self._core_t - 1.0)
        return True

    def _complete(self) -> None:
        """Run the update of a fix that waits for it (``fix(..., defer_update=True)``), if any."""
        waiting = self._waiting
        if waiting is not None:
            arrived, self._waiting, self._arrived = self._arrived, None, None
            self._filter(*waiting, arrived)

    # ---- the filter --------------------------------------------------------------------------

    def _transition(self, state: list[float], span: float) -> np.ndarray:
        """Φ over ``span`` at ``state`` (:func:`.kernels.transition`), the actuator as its linear
        lag: its sensitivity −1/τ, none while the rate limit binds (the angle moves at the limit),
        judged by the command in force at the core's time less the dead time."""
        act = self.actuator
        tc = act.time_constant
        u = self.predictor.command_at(self._core_t - act.dead_time)
        lag = -1.0 / tc if tc > 0 else -1.0 / self.params.step
        if abs(u - state[_D]) * -lag > act.rate_limit:
            lag = 0.0
        return self._k_transition(state[_TH], state[_D], state[4], state[5], state[6], state[7], self._speed,
                                  self.wheelbase, self._terrain[0], self._terrain[1], lag, self.params.slip, self._n,
                                  span)

    def _core_transition(self, state: list[float], span: float) -> np.ndarray:
        """Φ over ``span`` at ``state``, reused while the state has barely moved (heading within
        0.02 rad, angle within 0.005 rad, slip parameters and terrain within 1e-3, the same speed
        and span): the Jacobian changes by under 2 % then, below what the covariance's own
        approximations carry."""
        c = self._phi_cache
        if (c is not None and c[0] == span and c[1] == self._speed and abs(c[2] - state[_TH]) < 0.02
                and abs(c[3] - state[_D]) < 0.005
                and abs(c[4][0] - state[4]) < 1e-3 and abs(c[4][1] - state[5]) < 1e-3
                and abs(c[4][2] - state[6]) < 1e-3 and abs(c[4][3] - state[7]) < 1e-3
                and abs(c[5][0] - self._terrain[0]) + abs(c[5][1] - self._terrain[1]) < 1e-3):
            return c[6]
        Phi = self._transition(state, span)
        self._phi_cache = (span, self._speed, state[_TH], state[_D], list(state[4:]), self._terrain, Phi)
        return Phi

    def _propagate_core(self, t1: float) -> None:
        """Mean and covariance of the core from its time to ``t1``; the encoder residuals of the
        interval are gathered on the way. The covariance's last chunk is left to :meth:`_update`
        (``_pending``; with the clone's covariance, ``_clone``, before it), which applies it in
        the same compiled call as the update."""
        core = self._core
        start, end = self._core_t - 1e-9, t1 - 1e-9
        self._encoders = [e for e in self._encoders if e[0] >= start]
        # readings strictly before t1 are sampled on the way; one at t1 waits for the next interval
        times = [e[0] for e in self._encoders if e[0] < end]
        sampled: list[float] = []
        t = self._core_t
        P = self._P
        Q = self._Q_pose if self._speed < self.params.min_speed else self._Q
        state = list(core)
        clone = self._clone[2] if self._clone is not None else _NO_CLONE
        known = self._from_history(t1, times)
        pending = None  # the last chunk's (Φ, Q, span): applied with the update (kernels.filter_fix)
        if known is not None:
            # the now-state went through t1 from this very core: its mean there is the prior
            prior, sampled = known
            while t < t1 - 1e-12:
                t_next = min(t + _MAX_CHUNK, t1)
                Phi = self._core_transition(state, round(t_next - t, 9))
                if pending is not None:
                    P, clone = self._k_covariance(P, *pending, clone)
                pending = (Phi, Q, t_next - t)
                t = t_next
            state[:4] = prior
        slip = tuple(core[4:]) if self.params.slip else None  # (for the models' branch below)
        while t < t1 - 1e-12:
            t_next = min(t + _MAX_CHUNK, t1)
            span = t_next - t
            Phi = self._transition(state, span)
            x, y, th, d = self.predictor.run(state[0], state[1], state[2], state[3], t, t_next, self._speed, slip,
                                             self._terrain, times, sampled)
            state[:4] = [x, y, th, d]
            if pending is not None:
                P, clone = self._k_covariance(P, *pending, clone)
            pending = (Phi, Q, span)
            t = t_next
        self._core = state
        self._core_t = t1
        self._P = P  # (before the pending chunk)
        self._pending = pending
        if self._clone is not None:
            self._clone = (*self._clone[:2], clone, self._clone[3])
        n = len(sampled)
        self._residual = None
        if n:
            used = self._encoders[:n]
            self._encoders = self._encoders[n:]
            self._residual = (sum(map(operator.itemgetter(1), used)) / n - sum(sampled) / n, n)

    def _from_history(self, t1: float, encoder_times: list[float]):
        """(prior mean (X, Y, θ, δ) at ``t1``, the model's angle at each encoder time) from the
        now-states of the last steps, if they were propagated from the current core and hit those
        times; else None."""
        hist = self._history
        entry = hist.get(round(t1 * 1e6))
        if entry is None or entry[5] != self._core_version or abs(entry[0] - t1) > 1e-9:
            return None
        angles = []
        for te in encoder_times:
            e = hist.get(round(te * 1e6))
            if e is None:
                return None
            angles.append(e[4])
        return list(entry[1:5]), angles

    def _update(self, x: float, y: float, heading: float, speed: float, gyro: tuple | None) -> bool:
        """The measurement update at the core time (:func:`.kernels.update`); False (nothing
        changed) for an outlier.

        With the gyro, its row goes first, then the fix's rows on the state it corrected: the two
        in sequence are the update of the state augmented with the previous fix's heading (its
        order does not matter: a linear update), and the fix is gated on its innovation given the
        gyro's. The gyro's row is the residual over the fix interval (:meth:`_gyro_residual`) as a
        scalar measurement of that augmented state; scaled by Δt its error is w = e_θ(t1) −
        e_θ(t0) + Δt e_b plus the gyro's white noise, with e_θ(t0) the cloned heading's and e_b
        the bias state's: Cov(state, w) = P[:, θ] + Δt P[:, b] − C (C the clone's covariance with
        the state, propagated to now), and θ(t0) itself is not kept (the fix's rows after this one
        do not measure it). A gyro row that is an outlier (its normalised innovation squared over
        ``gate``, e.g. a spike in one reading) is left out and the fix filtered without it, so
        that a bad reading cannot hold every later fix back (a refused fix leaves the interval's
        start, and the reading in it, where they were).

        The fix's rows measure the state's first ``m`` components (H = [I_m 0]), so P Hᵀ is
        P[:, :m] and, P being symmetric, its transpose P[:m]: one Cholesky solve of S =
        P[:m, :m] + R gives S⁻¹ P[:m] (= Kᵀ) and S⁻¹ ν at once."""
        core, P = self._core, self._P
        clone, self._clone = self._clone, None
        dth = math.remainder(heading - core[_TH], math.tau)
        n = self._n
        if self._residual is not None:
            r_enc, k = self._residual
            innov = [x - core[_X], y - core[_Y], dth, r_enc]
            R = self._R_fix_enc.get(k)
            if R is None:
                R = self._R_fix_enc[8].copy()
                R[3, 3] = self.params.encoder_noise ** 2 / k
            m = 4
        else:
            innov = [x - core[_X], y - core[_Y], dth]
            R = self._R_fix
            m = 3
        if gyro is not None:
            t0, _, C, var0 = clone
            dt, (residual, var) = self._core_t - t0, gyro
        else:
            dt, C, var0, residual, var = 0.0, _NO_CLONE, 0.0, 0.0, 0.0
        pending, self._pending = self._pending, None
        if pending is None:  # (no time to propagate over)
            code, P, dx = self._k_update(P, np.array(innov), R, gyro is not None, dt, C, var0, residual, var,
                                         float(self.params.gate))
        else:  # the last chunk then the update, C propagated over it
            code, P, dx = self._k_filter(P, *pending, clone[2] if clone is not None else _NO_CLONE, np.array(innov), R,
                                         gyro is not None, dt, var0, residual, var, float(self.params.gate))
        if gyro is not None and code & 1:
            self.gyro_refused += 1
        if code & 2:
            return False
        if speed < self.params.min_speed:  # (the speed when the fix arrived)
            dx[4:8] = 0.0
        self._core = list(map(operator.add, core, dx.tolist()))  # (the first eight)
        if n == 9:
            self._bias += dx.item(_BG)
        self._P = 0.5 * (P + P.T) if self.fixes_used % 8 == 0 else P  # keep it symmetric (rounding)
        return True

    # ---- outputs -----------------------------------------------------------------------------

    def estimate(self, t: float) -> Estimate | None:
        """The estimate at time ``t``: the core propagated over the fix's age with the commands sent.

        Parameters
        ----------
        t : float
            s, now (not before the last fix); call it once per control step, in time order.

        Returns
        -------
        Estimate or None
            None before the first fix.
        """
        waiting = self._waiting
        if waiting is not None and waiting.calls != self._calls:  # (not in the step the fix arrived in)
            self._complete()
        core = self._core
        if core is None:
            return None
        self._calls += 1
        # deferred: the step a fix is filtered in carries the previous trajectory on (one fix behind)
        sync = self._now_version != self._core_version and not (
            self.params.defer and self._core_calls == self._calls - 1 and self._now is not None
            and self._now_version == self._core_version - 1)
        if sync or self._now is None or t < self._now_t:
            slip = tuple(core[4:]) if self.params.slip else None
            start, t0 = (core[0], core[1], core[2], core[3]), self._core_t
            self._now_version = self._core_version
            self._ahead = None
        else:
            # between fixes (or the step a fix is filtered in, deferred): carry the now-state on
            slip = tuple(self._now_slip) if self.params.slip else None
            start, t0 = self._now, self._now_t
        if self._now_version == self._core_version or self._now_slip is None:
            self._now_slip = core[4:]
        s = self._now_slip if self.params.slip else (0.0, 0.0, 0.0, 0.0)
        if self._eager:  # the prediction over the dead time too, as predict() would make it (one call)
            cached, dead = self._ahead, self.actuator.dead_time
            carried = cached is not None and cached[0] < t
            (x, y, th, d), ahead = self.predictor.run_pair(
                start, t0, t, slip, cached[1] if carried else None, cached[0] + dead if carried else t, t + dead,
                (s[0], s[1], s[2], s[3]) if self.params.slip else None, self._speed, self._terrain)
            self._tentative = (t, ahead)  # (predict() takes it; a step that does not ask leaves it)
        else:
            x, y, th, d = self.predictor.run(*start, t0, t, self._speed, slip, self._terrain)
        self._now = (x, y, th, d)
        self._now_t = t
        hist = self._history
        hist[round(t * 1e6)] = (t, x, y, th, d, self._now_version)
        if len(hist) > 40:
            del hist[next(iter(hist))]
        return Estimate(t, x, y, th, d, s[0], s[1], s[2], s[3], self._terrain, self._speed, t - self._core_t,
                        self.predictor.last_command, self.actuator.dead_time, self, self._now_version)

    def predict(self, est: Estimate, horizon: float) -> tuple[float, float, float, float]:
        """The state of ``est`` propagated ``horizon`` s ahead with the commands sent so far.

        Over the dead time, for the latest estimate, the previous step's prediction is carried on
        by one period (the models are deterministic between fixes: the same result, five times
        cheaper); after a fix, or for any other horizon, it is propagated from the estimate. Once
        asked for the latest estimate over the dead time, the estimator makes that prediction with
        each estimate, in the same compiled call as the estimate (:meth:`Predictor.run_pair`: the
        same numbers; it needs no command sent after the estimate's time), and returns it here;
        only this call takes it (a step that does not ask leaves the last prediction asked for as
        the one to carry on, and a second ask propagates from the estimate, as without it).

        Parameters
        ----------
        est : Estimate
            An estimate of this estimator.
        horizon : float
            s ahead.

        Returns
        -------
        tuple of float
            (X, Y, θ, δ): m, m, rad, rad.
        """
        latest = est.time == self._now_t and horizon == self.actuator.dead_time
        cached = self._ahead
        if latest:
            made = self._tentative
            if made is not None and made[0] == est.time:  # made with the estimate, as below
                self._tentative = None
                self._ahead = made
                return made[1]
            self._eager = True  # asked for: estimate() makes it from now on
        slip = (est.rear_offset, est.rear_gain, est.front_offset, est.front_gain) if self.params.slip else None
        t1 = est.time + horizon
        if latest and cached is not None and cached[0] < est.time:
            state = self.predictor.run(*cached[1], cached[0] + horizon, t1, est.speed, slip, est.terrain)
        else:
            state = self.predictor.run(est.x, est.y, est.heading, est.steering, est.time, t1, est.speed, slip,
                                       est.terrain)
        if latest:
            self._ahead = (est.time, state)
        return state

    def covariance(self, t: float | None = None, version: int | None = None) -> np.ndarray:
        """The error covariance at the core time, or propagated to ``t``.

        Parameters
        ----------
        t : float, optional
            s.
        version : int, optional
            The core version an estimate came from (the previous one while a fix is deferred).

        Returns
        -------
        numpy.ndarray
            8 × 8, state order :data:`STATE_NAMES`.

        Raises
        ------
        RuntimeError
            Before the first fix.
        """
        if self._core is None:
            raise RuntimeError("no fix yet")
        waiting = self._waiting
        if waiting is not None and version is not None and version == waiting.previous[0]:
            _, core, core_t, P = waiting.previous  # (the version before a fix whose update waits: not run for it)
        else:
            self._complete()
            core, core_t, P = self._core, self._core_t, self._P
            if version is not None and version != self._core_version and self._previous is not None \
                    and self._previous[0] == version:
                _, core, core_t, P = self._previous
        if t is not None and t > core_t:
            P, _ = self._k_covariance(P, self._transition(core, t - core_t), self._Q, t - core_t, _NO_CLONE)
        return P[:8, :8].copy()

    @property
    def gyro_bias(self) -> float:
        """rad/s, the gyro's bias as estimated (0 without the gyro or before its readings)."""
        self._complete()
        return self._bias

    def slip_state(self) -> dict[str, float]:
        """The slip parameters and the terrain normal, to carry over to a next pass.

        Returns
        -------
        dict
            :data:`SLIP_NAMES` and ``terrain_x``, ``terrain_y`` (the ``prior_*`` and
            ``prior_terrain`` of :class:`EstimatorParams`).
        """
        self._complete()
        core = self._core or [0.0] * 8
        return {**dict(zip(SLIP_NAMES, core[4:])), "terrain_x": self._terrain[0], "terrain_y": self._terrain[1]}

    def step(self, t: float, speed: float, encoder: float | None = None,
             fix: tuple[float, float, float, float] | None = None,
             attitude: tuple[float, float] | None = None, yaw_rate: float | None = None) -> Estimate | None:
        """One control step's inputs in one call (in this order: speed, IMU, gyro, encoder, fix),
        then the estimate.

        Parameters
        ----------
        t : float
            s, now.
        speed : float
            m/s at O.
        encoder : float, optional
            δ_m (rad).
        fix : tuple of float, optional
            A new fix (t_taken, x, y, heading), if one arrived.
        attitude : tuple of float, optional
            The IMU's (roll, pitch) (rad).
        yaw_rate : float, optional
            The gyro's reading (rad/s, :meth:`gyro`).

        Returns
        -------
        Estimate or None
            :meth:`estimate` at ``t``.
        """
        self.speed(t, speed)
        if attitude is not None:
            self.imu(t, *attitude)
        if yaw_rate is not None:
            self.gyro(t, yaw_rate)
        if encoder is not None:
            self.encoder(t, encoder)
        if fix is not None:
            self.fix(*fix, defer_update=True)
        return self.estimate(t)


def carry_over(estimates: Mapping[str, Any], sigma_floor: tuple[float, float] = (0.002, 0.004)) -> dict[str, float]:
    """The slip knowledge of a finished pass, as the ``[estimator]`` fields that start the next one
    with it: the last step's values and standard deviations.

    Parameters
    ----------
    estimates : mapping
        The state's names (and ``covariance``, n × 8 × 8) → their values per step (a simulation's
        ``RunResult.estimates``, or a replay's).
    sigma_floor : tuple of float, default (0.002, 0.004)
        The least σ of the offsets (rad) and of the gains (rad per m/s²): the ground changes from
        one pass to the next.

    Returns
    -------
    dict
        ``prior_rear_offset``, ``prior_rear_gain``, ``prior_front_offset``, ``prior_front_gain``
        and, with a covariance, ``prior_offset_sigma``, ``prior_gain_sigma``.
    """
    last = {name: float(estimates[name][-1]) for name in SLIP_NAMES}
    out = {f"prior_{name}": value for name, value in last.items()}
    if "covariance" in estimates:
        P = np.asarray(estimates["covariance"][-1])
        out["prior_offset_sigma"] = max(float(np.sqrt(max(P[_BR, _BR], P[_BF, _BF]))), sigma_floor[0])
        out["prior_gain_sigma"] = max(float(np.sqrt(max(P[_KR, _KR], P[_KF, _KF]))), sigma_floor[1])
    return out
