"""The simulated robot: the plant's parts composed and advanced together.

Each integration step of ``dt`` seconds, with the steering command held::

    command ─► SteeringActuator (dead time, lag, rate limit, bias) ─► wheel angle δ, averaged over the step
    δ, speed, heading ─► SlipParams.sideslip ─► (β_R, β_F)
    pose, δ, β ─► bicycle_step (exact arc) ─► new true pose ─► GNSSReceiver (fixes of it)

Every random effect draws from its own stream of one seed (the actuator's encoder noise from the
first child of ``numpy.random.SeedSequence(seed)``, the GNSS receiver from the second), so
switching one effect on does not change the noise of another. The same robot serves the
closed-loop simulator and the simulated robot of the ROS 2 graph.
"""

from __future__ import annotations

import numpy as np

from .actuator import ActuatorParams, SteeringActuator
from .sensors import Fix, GNSSParams, GNSSReceiver
from .slip import SlipParams
from .vehicle import Pose, VehicleGeometry, bicycle_step

__all__ = ["Robot"]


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
    """

    def __init__(self, geometry: VehicleGeometry, actuator: ActuatorParams, gnss: GNSSParams, slip: SlipParams,
                 pose: Pose, speed: float, dt: float, seed: int = 0) -> None:
        streams = np.random.SeedSequence(seed).spawn(2)
        self.geometry = geometry
        self.slip = slip
        self.speed = float(speed)
        self.dt = float(dt)
        self.actuator = SteeringActuator(actuator, 0.0, dt, np.random.default_rng(streams[0]),
                                         limit=geometry.steering_limit)
        self.gnss = GNSSReceiver(gnss, np.random.default_rng(streams[1]))
        self.pose = pose
        self.rear_slip = 0.0
        self.front_slip = 0.0
        self.gnss.update(0.0, pose)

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
        actuator, slip, gnss = self.actuator, self.slip, self.gnss
        v, dt, wheelbase = self.speed, self.dt, self.geometry.wheelbase
        pose, beta_r, beta_f = self.pose, self.rear_slip, self.front_slip
        active = slip.active
        for j in range(steps):
            actuator.step(command)
            delta = actuator.mean_wheel_angle  # the angle averaged over the step, not its end value
            if active:
                beta_r, beta_f = slip.sideslip(v, delta, pose.heading, wheelbase)
            pose = bicycle_step(pose, v, delta, wheelbase, dt, beta_r, beta_f)
            gnss.update(start_time + (j + 1) * dt, pose)
        self.pose, self.rear_slip, self.front_slip = pose, beta_r, beta_f
