"""The simulated robot: the plant's parts composed and advanced together.

Each integration step of ``dt`` seconds, with the steering command held::

    command ─► SteeringActuator (dead time, lag, rate limit, bias) ─► wheel angle δ, averaged over the step
    δ, speed, heading, ground patches ─► SlipParams.sideslip ─► (β_R, β_F)
    pose, δ, β ─► bicycle_step (exact arc) ─► new true pose ─► GNSSReceiver (fixes of it, the
                                                              antenna leaning with the slope)

With an implement that moves (``implement.towed``, ``implement.side_shift``), each step also
advances the towed implement along the tractor's arc (:class:`~.towed.TowedImplement`) and the
side-shift actuator (:class:`~.sideshift.SideShift`) holding its command.

The IMU reads the body's roll and pitch on the slope (:meth:`Robot.imu_reading`) and its gyro
the mean yaw rate since its previous reading (:meth:`Robot.gyro_reading`). Every random
effect draws from its own stream of one seed (the children of ``numpy.random.SeedSequence(seed)``:
the actuator's encoder noise the first, the GNSS receiver the second, the ground patches the
third, the IMU the fourth; a side-shift's sensor the fifth, a hitch-angle sensor the sixth, an
implement's GNSS antenna the seventh, the gyro the eighth), so switching one effect on does not
change the noise of another. The
same robot serves the closed-loop simulator and the simulated robot of the ROS 2 graph.
"""

from __future__ import annotations

import math

import numpy as np

from .actuator import ActuatorParams, SteeringActuator
from .sensors import IMU, Fix, GNSSParams, GNSSReceiver, IMUParams
from .sideshift import SideShift
from .slip import GroundPatches, SlipParams
from .towed import TowedImplement, working_point_from_antenna
from .vehicle import Implement, Pose, VehicleGeometry, bicycle_step, terrain_attitude, working_point

__all__ = ["Robot", "random_streams"]


def random_streams(seed: int) -> list[np.random.Generator]:
    """The run's four random streams of ``seed``: the actuator's encoder, the GNSS receiver, the
    ground patches and the IMU, in that order (each effect its own stream, so switching one on does
    not change the noise of another; the offline plan draws the patches' realisation from the
    third)."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4)]


class Robot:
    """The plant's state (true pose, actuator, sideslip, GNSS receiver) and its motion.

    Parameters
    ----------
    geometry : VehicleGeometry
        Wheelbase and steering limit (the actuator's saturation).
    actuator : ActuatorParams
        The steering actuator.
    gnss : GNSSParams
        The GNSS receiver (``rate = 0``: the true pose at every step).
    slip : SlipParams
        The ground's sideslip.
    pose : Pose
        True pose of the rear-axle centre O at time 0.
    speed : float
        Forward speed of O (m/s), constant.
    dt : float
        Integration step (s).
    seed : int
        Seed of every random effect.
    imu : IMUParams, optional
        The IMU (default none).
    steering : float, default 0.0
        The actuator's angle (rad) at time 0 (its dead-time pipeline is filled with it).
    implement : Implement, optional
        The implement, when it moves (towed, or on a side-shift); a towed one starts in line with
        the tractor.
    """

    def __init__(self, geometry: VehicleGeometry, actuator: ActuatorParams, gnss: GNSSParams, slip: SlipParams,
                 pose: Pose, speed: float, dt: float, seed: int = 0, *, imu: IMUParams | None = None,
                 steering: float = 0.0, implement: Implement | None = None) -> None:
        streams = random_streams(seed)
        # the moving implement's streams come after the four of random_streams (which they leave as they are)
        more = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(8)[4:]]
        self.geometry = geometry
        self.slip = slip
        self.speed = float(speed)
        self.dt = float(dt)
        self.actuator = SteeringActuator(actuator, steering, dt, streams[0],
                                         limit=geometry.steering_limit)
        self.gnss = GNSSReceiver(gnss, streams[1])
        self.patches = GroundPatches(slip, streams[2])
        self.imu = IMU(imu if imu is not None else IMUParams(), streams[3], more[3])
        # the antenna leans with the body's attitude on a slope
        self._tilted = gnss.antenna_height > 0 and slip.slope > 0
        self.pose = pose
        self.time = 0.0  # s, the end of the last step advanced
        self._gyro_from = (0.0, pose.heading)  # (time, heading) of the gyro's previous reading
        self.rear_slip = 0.0
        self.front_slip = 0.0
        self.gnss.update(0.0, pose, self.attitude())
        self.implement = implement
        self.side_shift = (SideShift(implement.side_shift, dt, more[0])
                           if implement is not None and implement.side_shift is not None else None)
        towed = implement.towed if implement is not None else None
        self.towed = TowedImplement(towed, pose.heading, more[1]) if towed else None
        self.implement_gnss = GNSSReceiver(gnss, more[2]) if towed is not None and towed.antenna else None
        if self.implement_gnss is not None:
            self.implement_gnss.update(0.0, Pose(*self.towed.antenna_pose(pose)), self._implement_attitude())

    def _implement_attitude(self) -> tuple[float, float]:
        """The towed implement's roll and pitch on the slope (its heading's)."""
        if not self._tilted:
            return 0.0, 0.0
        return terrain_attitude(self.slip.slope, self.slip.downhill, self.towed.heading)

    def attitude(self) -> tuple[float, float]:
        """The body's true roll and pitch on the slope, at the current pose.

        Returns
        -------
        roll, pitch : float
            rad, REP 103 (roll > 0 the right side down, pitch > 0 the nose down); (0, 0) on flat
            ground.
        """
        slip = self.slip
        return terrain_attitude(slip.slope, slip.downhill, self.pose.heading)

    def imu_reading(self) -> tuple[float, float] | None:
        """The IMU's reading of the body's roll and pitch now, or None without an IMU.

        Returns
        -------
        tuple of float or None
            (roll, pitch) (rad, REP 103) with the IMU's noise and bias.
        """
        if not self.imu.params.enabled:
            return None
        return self.imu.read(*self.attitude())

    def gyro_reading(self) -> float | None:
        """The gyro's yaw rate now: the mean rate since its previous reading (the heading's change
        over the time between them, what a gyro's samples integrate to), with its noise and bias;
        None without an IMU, without its yaw rate (``imu.yaw_rate`` false) or before any time has
        passed since the previous reading.

        Returns
        -------
        float or None
            rad/s, left-positive.
        """
        if not self.imu.params.has_gyro:
            return None
        t0, heading0 = self._gyro_from
        span = self.time - t0
        if span <= 1e-12:
            return None
        heading = self.pose.heading
        self._gyro_from = (self.time, heading)
        return self.imu.read_rate(math.remainder(heading - heading0, math.tau) / span, span)

    @property
    def shift(self) -> float:
        """σ (m, + left), the side-shift's true position (0 without one)."""
        return self.side_shift.position if self.side_shift is not None else 0.0

    def shift_sensor(self) -> float:
        """The side-shift's position sensor σ_m (m); NaN without a side-shift.

        Returns
        -------
        float
            The measured shift (m, + left).
        """
        return self.side_shift.measure() if self.side_shift is not None else math.nan

    def hitch_sensor(self) -> float:
        """The hitch-angle sensor's reading ψ_m (rad); NaN for a mounted implement.

        Returns
        -------
        float
            The measured hitch angle (rad).
        """
        return self.towed.measure_hitch_angle(self.pose) if self.towed is not None else math.nan

    @property
    def implement_heading(self) -> float:
        """θ_2 (rad): the towed implement's heading; the tractor's for a mounted implement."""
        return self.towed.heading if self.towed is not None else self.pose.heading

    def working_point(self, pose: Pose | None = None, hitch_angle: float | None = None,
                      shift: float | None = None) -> tuple[float, float, float]:
        """The implement's working point (m, world) and the heading of what carries it (rad).

        Parameters
        ----------
        pose : Pose, optional
            The tractor's pose; default the true one.
        hitch_angle : float, optional
            ψ (rad) of a towed implement; default the true one.
        shift : float, optional
            σ (m); default the true one.

        Returns
        -------
        tuple of float
            (x, y, heading): the working point and the implement's heading (the tractor's when
            mounted).
        """
        pose = self.pose if pose is None else pose
        shift = self.shift if shift is None else shift
        if self.implement is None:
            return pose.x, pose.y, pose.heading
        if self.towed is not None and hitch_angle is None:
            hitch_angle = pose.heading - self.towed.heading
        return working_point(self.implement, pose, math.nan if hitch_angle is None else hitch_angle, shift)

    def measured_working_point(self, pose: Pose, hitch_angle: float, shift: float) -> tuple[float, float, float]:
        """The working point as the robot measures it: from the implement's own GNSS antenna if it
        has one, else from the tractor's measured pose and the hitch-angle sensor.

        Parameters
        ----------
        pose : Pose
            The tractor's measured pose (its latest fix, or the estimator's).
        hitch_angle : float
            The measured hitch angle ψ_m (rad; NaN for a mounted implement).
        shift : float
            The measured shift σ_m (m; 0 or NaN without a side-shift).

        Returns
        -------
        tuple of float
            (x, y, heading) as :meth:`working_point`.
        """
        shift = 0.0 if not math.isfinite(shift) else shift
        if self.implement_gnss is not None:
            p = self.implement_gnss.latest().pose
            x, y = working_point_from_antenna(p.x, p.y, p.heading, self.towed.params, shift)
            return x, y, p.heading
        return self.working_point(pose, hitch_angle if self.towed is not None else None, shift)

    @property
    def ideal_implement_sensors(self) -> bool:
        """Whether the implement's own sensors (hitch angle, shift position) are noise-free."""
        towed_ok = self.towed is None or (self.towed.params.hitch_angle_noise == 0
                                          and self.towed.params.hitch_angle_bias == 0
                                          and self.implement_gnss is None)
        return towed_ok and (self.side_shift is None or self.side_shift.params.sensor_noise == 0)

    def fix(self) -> Fix:
        """The latest GNSS fix delivered.

        Returns
        -------
        Fix
            The time (s) it was taken and the measured pose of O (with ``rate = 0``: the true pose,
            now).
        """
        return self.gnss.latest()

    def encoder(self) -> float:
        """The steering encoder's reading δ_m (rad).

        Returns
        -------
        float
            δ_m (rad, left-positive): the actuator's angle plus the encoder noise (not the bias).
        """
        return self.actuator.measure()

    def advance(self, command: float, start_time: float, steps: int, shift_command: float | None = None) -> None:
        """Hold ``command`` (rad) for ``steps`` integration steps from ``start_time`` (s).

        Each step moves the actuator, the sideslip and the true pose, the towed implement and the
        side-shift, and gives the GNSS receivers the new poses at their time.

        Parameters
        ----------
        command : float
            The steering command (rad, left-positive).
        start_time : float
            Time (s) at the start of the first step; step ``j`` ends at ``start_time + (j + 1) dt``.
        steps : int
            Number of integration steps of ``dt``.
        shift_command : float, optional
            The side-shift command (m, + left); None: the centre.
        """
        actuator, slip, gnss, patches = self.actuator, self.slip, self.gnss, self.patches
        v, dt, wheelbase = self.speed, self.dt, self.geometry.wheelbase
        pose, beta_r, beta_f = self.pose, self.rear_slip, self.front_slip
        active, tilted = slip.active, self._tilted
        flat = (0.0, 0.0)
        towed, side_shift, implement_gnss = self.towed, self.side_shift, self.implement_gnss
        shift_target = 0.0 if shift_command is None else float(shift_command)
        for j in range(steps):
            actuator.step(command)
            delta = actuator.mean_wheel_angle  # the angle averaged over the step, not its end value
            if active:
                beta_r, beta_f = slip.sideslip(v, delta, pose.heading, wheelbase, patches.advance(v * dt))
            if towed is not None:  # along the arc bicycle_step takes: its yaw rate and sideslip
                omega = v * math.cos(beta_r) * (math.tan(delta + beta_f) - math.tan(beta_r)) / wheelbase
                towed.step(pose, v, omega, dt, beta_r)
            if side_shift is not None:
                side_shift.step(shift_target)
            pose = bicycle_step(pose, v, delta, wheelbase, dt, beta_r, beta_f)
            gnss.update(start_time + (j + 1) * dt, pose,
                        terrain_attitude(slip.slope, slip.downhill, pose.heading) if tilted else flat)
            if implement_gnss is not None:
                implement_gnss.update(start_time + (j + 1) * dt, Pose(*towed.antenna_pose(pose)),
                                      self._implement_attitude() if tilted else flat)
        self.pose, self.rear_slip, self.front_slip = pose, beta_r, beta_f
        self.time = start_time + steps * dt
