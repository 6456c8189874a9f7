"""The simulated robot: the plant's parts composed and advanced together.

Each integration step of ``dt`` seconds, with the steering command held::

    command ─► SteeringActuator (dead time, lag, rate limit, bias) ─► wheel angle δ, averaged over the step
    δ, speed, heading, ground patches ─► SlipParams.sideslip ─► (β_R, β_F)
    pose, δ, β ─► bicycle_step (exact arc) ─► new true pose ─► GNSSReceiver (fixes of it, the
                                                              antenna leaning with the slope)

The IMU reads the body's roll and pitch on the slope (:meth:`Robot.imu_reading`). Every random
effect draws from its own stream of one seed (the children of ``numpy.random.SeedSequence(seed)``:
the actuator's encoder noise the first, the GNSS receiver the second, the ground patches the
third, the IMU the fourth), so switching one effect on does not change the noise of another. The
same robot serves the closed-loop simulator and the simulated robot of the ROS 2 graph.
"""

from __future__ import annotations

import numpy as np

from .actuator import ActuatorParams, SteeringActuator
from .sensors import IMU, Fix, GNSSParams, GNSSReceiver, IMUParams
from .slip import GroundPatches, SlipParams
from .vehicle import Pose, VehicleGeometry, bicycle_step, terrain_attitude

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
    """

    def __init__(self, geometry: VehicleGeometry, actuator: ActuatorParams, gnss: GNSSParams, slip: SlipParams,
                 pose: Pose, speed: float, dt: float, seed: int = 0, *, imu: IMUParams | None = None,
                 steering: float = 0.0) -> None:
        streams = random_streams(seed)
        self.geometry = geometry
        self.slip = slip
        self.speed = float(speed)
        self.dt = float(dt)
        self.actuator = SteeringActuator(actuator, steering, dt, streams[0],
                                         limit=geometry.steering_limit)
        self.gnss = GNSSReceiver(gnss, streams[1])
        self.patches = GroundPatches(slip, streams[2])
        self.imu = IMU(imu if imu is not None else IMUParams(), streams[3])
        # the antenna leans with the body's attitude on a slope
        self._tilted = gnss.antenna_height > 0 and slip.slope > 0
        self.pose = pose
        self.rear_slip = 0.0
        self.front_slip = 0.0
        self.gnss.update(0.0, pose, self.attitude())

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

    def advance(self, command: float, start_time: float, steps: int) -> None:
        """Hold ``command`` (rad) for ``steps`` integration steps from ``start_time`` (s).

        Each step moves the actuator, the sideslip and the true pose, and gives the GNSS receiver
        the new pose at its time.

        Parameters
        ----------
        command : float
            The steering command (rad, left-positive).
        start_time : float
            Time (s) at the start of the first step; step ``j`` ends at ``start_time + (j + 1) dt``.
        steps : int
            Number of integration steps of ``dt``.
        """
        actuator, slip, gnss, patches = self.actuator, self.slip, self.gnss, self.patches
        v, dt, wheelbase = self.speed, self.dt, self.geometry.wheelbase
        pose, beta_r, beta_f = self.pose, self.rear_slip, self.front_slip
        active, tilted = slip.active, self._tilted
        flat = (0.0, 0.0)
        for j in range(steps):
            actuator.step(command)
            delta = actuator.mean_wheel_angle  # the angle averaged over the step, not its end value
            if active:
                beta_r, beta_f = slip.sideslip(v, delta, pose.heading, wheelbase, patches.advance(v * dt))
            pose = bicycle_step(pose, v, delta, wheelbase, dt, beta_r, beta_f)
            gnss.update(start_time + (j + 1) * dt, pose,
                        terrain_attitude(slip.slope, slip.downhill, pose.heading) if tilted else flat)
        self.pose, self.rear_slip, self.front_slip = pose, beta_r, beta_f
