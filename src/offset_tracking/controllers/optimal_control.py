"""Optimal control of the implement point with CasADi: the models of the numerical MPC
(:class:`TrackingOCP`) and of the offline optimum (:class:`PlanProblem`, solved and verified by
:mod:`offset_tracking.studies.optimum`; ``control-laws.md`` §8).

The model is the simulator's, written symbolically: over each control interval T the steering
command u is held; in each of ``substeps`` integration steps h = T / substeps the actuator's
first-order lag moves the angle (δ ← u + (δ − u) e^(−h/τ), exact) and the bicycle moves along its
arc with the angle's mean over the substep, u + (δ − u)(τ/h)(1 − e^(−h/τ)), as the simulator
integrates it (exact chord formula, the sinc by its series, accurate to 1e-15 for the |Δθ| < 0.05
rad of one step). The actuator's rate limit is a hard constraint: the largest change
of δ in an interval is that of its first substep, |u − δ_k| (1 − e^(−h/τ)) ≤ δ̇_max h, so where it
holds the simulator's clip is inactive and the model *is* the plant. Steering angle and command
are bounded by ±δ_max.

The implement error is the exact one: each node k carries the implement's own foot point s_I,k as
a decision variable with the orthogonality condition (P_I − Γ(s_I))·t(s_I) = 0, and
e_I,k = (P_I − Γ(s_I))·n(s_I). Γ, its heading and so its tangent and normal are cubic B-splines
through the path sampled every 2 cm (error ~1e-8 m on arcs, ~1e-6 m next to a curvature jump).
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import tempfile
import threading
import time
from dataclasses import dataclass
from typing import Iterator

import casadi as ca
import numpy as np

from ..geometry.path import Path
from ..plant.actuator import ActuatorParams
from ..plant.robot import random_streams
from ..plant.slip import GroundPatches, SlipParams
from ..plant.vehicle import Implement, VehicleGeometry

__all__ = ["PathSplines", "interval_function", "DISTURBANCE_NAMES", "rate_bound", "TrackingOCP", "PlantModel",
           "plant_interval_function", "working_point_expression", "PlanProblem", "COMPILE_OPTIONS", "in_build_folder",
           "building"]

#: CasADi options that generate an NLP's functions as C and compile them when the solver is built
#: (gcc -O1: solves as fast as -O2, which compiles twice as long). Evaluating the derivatives is
#: most of a solve's time here: compiled, the NMPC's step and the offline plan's window solve 2–3
#: times faster. Building then raises RuntimeError when no C compiler works.
COMPILE_OPTIONS = {"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O1"], "verbose": False}}


_BUILD_LOCK = threading.Lock()


def _build_folder() -> str:
    uid = os.getuid() if hasattr(os, "getuid") else 0
    folder = os.path.join(tempfile.gettempdir(), f"offset-tracking-casadi-{uid}")
    os.makedirs(folder, mode=0o700, exist_ok=True)
    return folder


_BUILDING = threading.local()  # .folder: the private folder of the build under way in this thread (building())


def in_build_folder(options: dict) -> dict:
    """``options`` with the compiler's objects and libraries in a folder of the system's temporary
    directory (one per user, ``offset-tracking-casadi-UID``), not in the working directory; inside
    :func:`building` (in the thread that entered it), in that build's own subfolder.

    Parameters
    ----------
    options : dict
        CasADi function or solver options, with ``jit_options`` or not.

    Returns
    -------
    dict
        A copy of ``options`` with the build folder set.
    """
    folder = getattr(_BUILDING, "folder", None) or _build_folder()
    return {**options, "jit_cleanup": False,  # building() removes what the build wrote
            "jit_options": {**options.get("jit_options", {}), "directory": folder, "cleanup": False}}


@contextlib.contextmanager
def building() -> Iterator[None]:
    """Build a compiled problem inside this context: CasADi writes a solver's generated C to the
    working directory and removes it only when the problem is unloaded (which a cached problem
    never is before the process exits), so the build runs in a subfolder of its own of the folder
    of :func:`in_build_folder` as the working directory (under a lock; restored after), and that
    subfolder, with what the build wrote there (the C, the object, the library), is removed once
    the library is loaded. Its own subfolder, so that builds in other processes at the same time
    (a sweep's workers) neither see nor remove each other's files."""
    with _BUILD_LOCK:
        before, folder = os.getcwd(), tempfile.mkdtemp(prefix="build-", dir=_build_folder())
        try:
            _BUILDING.folder = folder
            os.chdir(folder)
            yield
        finally:
            os.chdir(before)
            _BUILDING.folder = None
            # compiled and loaded (a loaded library stays mapped once its file is gone), so
            # nothing piles up run after run
            shutil.rmtree(folder, ignore_errors=True)


class PathSplines:
    """Γ(s) as CasADi functions over ``[s_min, s_max]`` (the straight extensions included)."""

    def __init__(self, path: Path, s_min: float, s_max: float, spacing: float = 0.02) -> None:
        grid = np.arange(s_min, s_max + spacing, spacing)
        samples = path.sample(grid)
        self.path = path
        self.s_min, self.s_max = float(grid[0]), float(grid[-1])
        self.x = ca.interpolant("path_x", "bspline", [grid], samples["x"])
        self.y = ca.interpolant("path_y", "bspline", [grid], samples["y"])
        self.heading = ca.interpolant("path_heading", "bspline", [grid], samples["heading"])
        self.curvature = ca.interpolant("path_curvature", "linear", [grid], samples["curvature"])
        self._grid, self._curvature = grid, samples["curvature"]
        self._mean_curvature: dict[float, ca.Function] = {}

    def mean_curvature(self, half_width: float) -> ca.Function:
        """s ↦ the mean curvature over [s − ``half_width``, s + ``half_width``] (1/m): continuous where
        c(s) jumps (a linear interpolant of the moving average)."""
        key = round(float(half_width), 6)
        if key not in self._mean_curvature:
            k = max(int(round(half_width / (self._grid[1] - self._grid[0]))), 1)
            padded = np.pad(self._curvature, k, mode="edge")
            kernel = np.ones(2 * k + 1) / (2 * k + 1)
            mean = np.convolve(padded, kernel, mode="valid")
            self._mean_curvature[key] = ca.interpolant("path_mean_curvature", "linear", [self._grid], mean)
        return self._mean_curvature[key]


#: The disturbance model's parameters of :func:`interval_function` and :class:`TrackingOCP`, in order:
#: the estimator's slip model (rad, rad per m/s²) and the terrain normal's horizontal part.
DISTURBANCE_NAMES = ("rear_offset", "rear_gain", "front_offset", "front_gain", "terrain_x", "terrain_y")


def interval_function(geometry: VehicleGeometry, actuator: ActuatorParams, speed: float, period: float,
                      substeps: int, hitch: tuple[float, float, float] | None = None,
                      disturbance: bool = False) -> ca.Function:
    """One control interval of the simulator's plant: F(X, u) → X⁺ for X = (x, y, θ, δ), or with
    ``disturbance`` F(X, u, d) → X⁺ with the disturbance model d = (b_R, k_R, b_F, k_F, n_x, n_y)
    (:data:`DISTURBANCE_NAMES`), the estimator's slip model; with a towed implement's ``hitch``
    (h_x, h_y, d), X = (x, y, θ, δ, θ_2), the implement integrated as the simulator does (RK4
    along each substep's arc, the tractor's velocity turned by β_R).

    Per integration step h: the angle's mean over the step δ̄ = u + (δ − u)(τ/h)(1 − e^(−h/τ)) and
    its end value u + (δ − u) e^(−h/τ); with ``disturbance``, the sideslip β_R = b_R + k_R a,
    β_F = b_F + k_F a, a = g (n_y cos θ − n_x sin θ) − v² tan δ̄ / L (the plant's
    g sin(slope) sin(downhill − θ) for n = sin(slope) (cos, sin)(downhill)), then the bicycle along
    its arc as the plant's ``bicycle_step`` moves it: Δθ = v h cos β_R (tan(δ̄ + β_F) − tan β_R)/L,
    the chord v h sinc(Δθ/2) along θ + β_R + Δθ/2. With d = 0 every slip term is an exact 0 or 1
    in floating point (cos 0 = 1, tan(δ̄ + 0) = tan δ̄, θ + 0 = θ), so the model is that without
    ``disturbance``, bit for bit.

    Parameters
    ----------
    geometry : VehicleGeometry
        The wheelbase L.
    actuator : ActuatorParams
        The lag τ.
    speed : float
        v (m/s).
    period : float
        s, the control interval T.
    substeps : int
        Integration steps per interval (h = T / substeps).
    hitch : tuple of float, optional
        A towed implement's (h_x, h_y, d) (m): the state then has θ_2, the implement's heading.
    disturbance : bool, default False
        Whether the function takes the disturbance model d as a third input.

    Returns
    -------
    casadi.Function
        ``interval``: (X, u) or (X, u, d) → X⁺.
    """
    X = ca.SX.sym("X", 4 if hitch is None else 5)
    u = ca.SX.sym("u")
    dist = ca.SX.sym("d", len(DISTURBANCE_NAMES))
    h = period / substeps
    a = math.exp(-h / actuator.time_constant) if actuator.time_constant > 0 else 0.0
    # the angle averaged over a substep (what the simulator's kinematics integrate)
    m = actuator.time_constant / h * (1.0 - a) if actuator.time_constant > 0 else 0.0
    x, y, th, d = X[0], X[1], X[2], X[3]
    th2 = None if hitch is None else X[4]
    L = geometry.wheelbase
    for _ in range(substeps):
        d_mean = u + (d - u) * m
        d = u + (d - u) * a
        b_r = 0.0
        if disturbance:
            b_r0, k_r, b_f0, k_f, n_x, n_y = (dist[i] for i in range(len(DISTURBANCE_NAMES)))
            lateral = GRAVITY * (n_y * ca.cos(th) - n_x * ca.sin(th)) - speed * speed * ca.tan(d_mean) / L
            b_r = b_r0 + k_r * lateral
            b_f = b_f0 + k_f * lateral
            # the same operations as below with cos β_R = 1, tan(δ̄ + β_F) = tan δ̄, tan β_R = 0 at d = 0
            half = 0.5 * speed * h * ca.cos(b_r) * (ca.tan(d_mean + b_f) - ca.tan(b_r)) / L
            direction = th + b_r
        else:
            half = 0.5 * speed * h * ca.tan(d_mean) / L
            direction = th
        if th2 is not None:
            th2 = _towed_rk4(th, th2, 2.0 * half / h, b_r, speed, h, hitch)
        h2 = half * half
        chord = speed * h * (1 - h2 / 6 * (1 - h2 / 20 * (1 - h2 / 42)))
        x = x + chord * ca.cos(direction + half)
        y = y + chord * ca.sin(direction + half)
        th = th + 2 * half
    out = ca.vertcat(x, y, th, d) if th2 is None else ca.vertcat(x, y, th, d, th2)
    if disturbance:
        return ca.Function("interval", [X, u, dist], [out])
    return ca.Function("interval", [X, u], [out])


def _towed_rk4(th0, th2, omega, rear_slip, speed: float, h: float, hitch: tuple[float, float, float]):
    """θ_2 after one integration step h of the off-axle hitch (:meth:`TowedImplement.step`): the
    tractor's heading θ0 + ω t, its speed's direction + β_R."""
    hx, hy, dbar = hitch

    def rate(t, a2):
        psi = th0 + omega * t - a2
        return (speed * ca.sin(psi + rear_slip) - omega * hy * ca.sin(psi) + omega * hx * ca.cos(psi)) / dbar

    k1 = rate(0.0, th2)
    k2 = rate(0.5 * h, th2 + 0.5 * h * k1)
    k3 = rate(0.5 * h, th2 + 0.5 * h * k2)
    k4 = rate(h, th2 + h * k3)
    return th2 + h * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0


def rate_bound(actuator: ActuatorParams, period: float, substeps: int) -> tuple[float, float]:
    """(factor, bound): the rate constraint is |u − δ_k| · factor ≤ bound."""
    h = period / substeps
    factor = 1.0 - math.exp(-h / actuator.time_constant) if actuator.time_constant > 0 else 1.0
    bound = actuator.rate_limit * h if math.isfinite(actuator.rate_limit) else 1e3
    return factor, bound


# ================================================================================================
# The plan's model: the whole plant (field effects included) and one window of the offline plan.
# Model code only (no simulation): it belongs with the NMPC's model above.
# ================================================================================================

GRAVITY = 9.81
#: rad: the dead band's modes are kept this far inside (hold) or outside (move) the band, so that
#: the simulator's test |target − angle| ≤ dead band takes the branch the model assumed.
DEAD_BAND_MARGIN = 1e-6


@dataclass(frozen=True)
class PlantModel:
    """The simulator's plant as the offline plan models it, with every deterministic effect.

    The simulator's plant is deterministic given the commands: the steering actuator (dead time,
    dead band, first-order lag, rate limit, saturation, bias) and the wheel sideslip (a function of
    the heading, through the cross-slope, and of the steering angle, through the lateral
    acceleration; :class:`~offset_tracking.vehicle.SlipParams`) are all functions of the state and
    the command; only what the robot *measures* (GNSS, encoder, IMU) is random, and the ground
    patches, whose slip factor along the path (:class:`~offset_tracking.plant.slip.GroundPatches`)
    depends on the seed and the distance travelled, not on the commands: the plan takes that
    realisation as a parameter (a factor per integration step, :meth:`patch_factors`). So this
    model, with ``substeps`` integration steps per control period, reproduces the plant's true
    trajectory for any command sequence, except for the dead band, which the plan handles by fixing
    a mode per interval (:meth:`PlanProblem.solve`).

    ``dead_time_steps`` is the dead time in control periods (the dead time must be a whole number of
    them): the command issued at step k is the actuator's target during interval k + q. The state is
    X = (x, y, θ, δ): the rear axle's pose and the actuator's angle (what its encoder would read);
    the wheels are at δ + ``bias``.
    """

    wheelbase: float
    steering_limit: float
    speed: float
    period: float
    substeps: int
    time_constant: float
    rate_limit: float
    dead_time_steps: int = 0
    dead_band: float = 0.0
    bias: float = 0.0
    rear_slip_gain: float = 0.0
    front_slip_gain: float = 0.0
    rear_slip_offset: float = 0.0
    front_slip_offset: float = 0.0
    slope: float = 0.0
    downhill: float = 0.0
    patch_sigma: float = 0.0
    patch_length: float = 5.0
    seed: int = 0
    #: A towed implement's (h_x, h_y, d) (m; :mod:`offset_tracking.plant.towed`), None when mounted:
    #: the state is then X = (x, y, θ, δ, θ_2), θ_2 the implement's heading, integrated as the
    #: simulator does (RK4 along each integration step's arc).
    hitch: tuple[float, float, float] | None = None

    @property
    def state_size(self) -> int:
        """4, or 5 with a towed implement (its heading θ_2)."""
        return 4 if self.hitch is None else 5

    @classmethod
    def from_scenario(cls, scenario) -> "PlantModel":
        """The plant of ``scenario`` (its actuator and slip; its speed and time steps; a towed
        implement's hitch)."""
        sim = scenario.simulation
        act = scenario.actuator
        slip = scenario.slip
        substeps = int(round(sim.control_period / sim.integration_step))
        delay_steps = int(round(act.dead_time / sim.integration_step))
        if delay_steps % substeps:
            raise ValueError(f"the offline plan needs a dead time that is a whole number of control periods "
                             f"(got {act.dead_time} s for a period of {sim.control_period} s)")
        return cls(scenario.vehicle.wheelbase, scenario.vehicle.steering_limit, sim.speed, sim.control_period,
                   substeps, act.time_constant, act.rate_limit, delay_steps // substeps, act.dead_band, act.bias,
                   slip.rear_gain, slip.front_gain, slip.rear_offset, slip.front_offset, slip.slope, slip.downhill,
                   slip.patch_sigma, slip.patch_length, sim.seed, _hitch(scenario.implement))

    def patch_factors(self, intervals: int) -> np.ndarray:
        """The ground patches' slip factor of each integration step of the first ``intervals``
        control intervals, (intervals, substeps): the realisation of the simulator's run of this
        seed (the same random stream, advanced by v h per step as the plant advances it); ones
        without patches."""
        if self.patch_sigma <= 0 or not self.slip_active:
            return np.ones((intervals, self.substeps))
        patches = GroundPatches(SlipParams(patch_sigma=self.patch_sigma, patch_length=self.patch_length),
                                random_streams(self.seed)[2])
        ds = self.speed * self.period / self.substeps
        return np.array([patches.advance(ds) for _ in range(intervals * self.substeps)]).reshape(intervals,
                                                                                                 self.substeps)

    @property
    def slip_active(self) -> bool:
        return any((self.rear_slip_gain, self.front_slip_gain, self.rear_slip_offset, self.front_slip_offset,
                    self.slope))

    @property
    def lag_factor(self) -> float:
        """a = e^(−h/τ): the lag's contraction over one integration step h."""
        h = self.period / self.substeps
        return math.exp(-h / self.time_constant) if self.time_constant > 0 else 0.0

    def gap_limits(self) -> tuple[float, float]:
        """(move, rate): in an interval where the actuator moves, the gap |target − δ_k| must be at
        least ``move`` (so that the dead band never stops it within the interval) and at most
        ``rate`` (so that the rate limit, largest on the first substep, is never active)."""
        h = self.period / self.substeps
        a = self.lag_factor
        rate = self.rate_limit * h / (1.0 - a) if math.isfinite(self.rate_limit) else 1e3
        move = (self.dead_band + DEAD_BAND_MARGIN) / a ** (self.substeps - 1) if self.dead_band > 0 else 0.0
        return move, rate


def _hitch(implement: Implement) -> tuple[float, float, float] | None:
    towed = implement.towed
    return None if towed is None else (towed.hitch_longitudinal, towed.hitch_lateral, towed.drawbar)


def working_point_expression(implement: Implement, X):
    """(x, y) of the working point for the state X (4 or 5 entries; symbolic or numeric): the rigid
    point I, or a towed implement's working point from X[4] = θ_2."""
    c, s = ca.cos(X[2]), ca.sin(X[2])
    towed = implement.towed
    if towed is None:
        i_s, i_y = implement.longitudinal, implement.lateral
        return X[0] + i_s * c - i_y * s, X[1] + i_s * s + i_y * c
    hx, hy = towed.hitch_longitudinal, towed.hitch_lateral
    c2, s2 = ca.cos(X[4]), ca.sin(X[4])
    wx = X[0] + hx * c - hy * s - towed.drawbar * c2
    wy = X[1] + hx * s + hy * c - towed.drawbar * s2
    px, py = towed.working_longitudinal, towed.working_lateral
    return wx + px * c2 - py * s2, wy + px * s2 + py * c2


def plant_interval_function(model: PlantModel) -> ca.Function:
    """F(X, v, hold, factors) → X⁺: one control interval of the plant of ``model`` with the
    actuator's target ``v`` held; ``hold`` = 1 for an interval in the dead band (the angle does not
    move), else 0; ``factors`` the ground patches' slip factor of each integration step (ones
    without patches).

    Per integration step h, in the simulator's order: the lag δ ← v + (δ − v) a (a = e^(−h/τ), or 1
    when held), the wheels at the step's mean angle v + (δ − v)(τ/h)(1 − a) (δ when held) + bias, the sideslip (β_R, β_F) = offsets + gains × (g sin(slope)
    sin(downhill − θ) − v² tan(δ_w)/L), then the bicycle along its arc: Δθ = v h cos β_R
    (tan(δ_w + β_F) − tan β_R)/L, chord v h sinc(Δθ/2) along θ + β_R + Δθ/2."""
    X = ca.SX.sym("X", model.state_size)
    v = ca.SX.sym("v")
    hold = ca.SX.sym("hold")
    factors = ca.SX.sym("factors", model.substeps)
    h = model.period / model.substeps
    a = model.lag_factor
    a_eff = a + hold * (1.0 - a)
    # the angle averaged over a step (what the simulator's kinematics integrate): (τ/h)(1 − a)
    m = model.time_constant / h * (1.0 - a) if model.time_constant > 0 else 0.0
    m_eff = m + hold * (1.0 - m)
    ds = model.speed * h
    L = model.wheelbase
    x, y, th, d = X[0], X[1], X[2], X[3]
    th2 = X[4] if model.hitch is not None else None
    for j in range(model.substeps):
        wheel = v + (d - v) * m_eff + model.bias
        d = v + (d - v) * a_eff
        if model.slip_active:
            lateral = (GRAVITY * math.sin(model.slope) * ca.sin(model.downhill - th)
                       - model.speed ** 2 * ca.tan(wheel) / L)
            b_r = factors[j] * (model.rear_slip_offset + model.rear_slip_gain * lateral)
            b_f = factors[j] * (model.front_slip_offset + model.front_slip_gain * lateral)
            dth = ds * ca.cos(b_r) * (ca.tan(wheel + b_f) - ca.tan(b_r)) / L
            direction = th + b_r
        else:
            b_r = 0.0
            dth = ds * ca.tan(wheel) / L
            direction = th
        if th2 is not None:  # the towed implement, as TowedImplement.step: RK4 along the tractor's arc
            th2 = _towed_rk4(th, th2, dth / h, b_r, model.speed, h, model.hitch)
        half = 0.5 * dth
        h2 = half * half
        chord = ds * (1 - h2 / 6 * (1 - h2 / 20 * (1 - h2 / 42)))
        x = x + chord * ca.cos(direction + half)
        y = y + chord * ca.sin(direction + half)
        th = th + dth
    out = ca.vertcat(x, y, th, d) if th2 is None else ca.vertcat(x, y, th, d, th2)
    return ca.Function("plant_interval", [X, v, hold, factors], [out])


def implement_speed_bound(model: PlantModel, implement: Implement) -> float:
    """An upper bound (m/s) of the implement's speed: |v_I| = v |(1 − ω I_y, ω I_s)| with the yaw
    rate per metre ω at most tan(δ_max + |bias| + 0.2)/L (0.2 rad for any sideslip)."""
    omega = math.tan(min(model.steering_limit + abs(model.bias) + 0.2, 1.5)) / model.wheelbase
    return model.speed * math.hypot(1.0 + omega * abs(implement.lateral), omega * implement.longitudinal)


class PlanProblem:
    """One window of the offline plan: ``intervals`` control intervals from a given state.

    Decision variables: X_1..X_W (the state after each interval), v_0..v_(W−1) (the actuator's
    target in each interval: the command issued q = ``dead_time_steps`` periods earlier), the
    implement's foot points s_1..s_W, and the peak P. Parameters: X_0, v_(−1) (the target before
    the window, for the rate term), s_0 (the foot point at X_0), the weight w of the squared term,
    and per interval ``hold`` (1 where the dead band holds the angle) and ``mask`` (1 where e_I
    counts in the peak).

    Constraints:

    * the plant: X_(i+1) = F(X_i, v_i, hold_i) (:func:`plant_interval_function`), exact;
    * the gap v_i − δ_i in per-interval bounds (given at each solve): within the rate limit, and for
      a dead band within it (hold) or out of it with a fixed sign (move; see
      :meth:`PlantModel.gap_limits`); target and angle within ±δ_max;
    * the foot point s_i of I_i on Γ: orthogonality (P_I − Γ(s_i))·t(s_i) = 0, the increments
      0 ≤ s_(i+1) − s_i ≤ ``foot_step_max`` (forward, continuous: it cannot jump to another branch
      of the path), and s_i within per-node bounds given at each solve (around a guess);
    * the peak: P ≥ ±mask_i e_I,i, and P ≥ an optional floor given at each solve.

    Objective: P + w Σ Δs (e_I,i² + ``rate_weight`` ((v_i − v_(i−1))/T)²), the weight w a
    parameter of each solve (with a zero mask the squared term alone counts).
    """

    def __init__(self, splines: PathSplines, model: PlantModel, implement: Implement, intervals: int,
                 rate_weight: float = 1e-4, foot_step_max: float | None = None,
                 ipopt_options: dict | None = None) -> None:
        n = intervals
        self.n, self.model, self.implement, self.splines = n, model, implement, splines
        # One stage (interval i) as an SX function, mapped over the window: the NLP's size grows with
        # n but its construction and derivatives are those of one stage (cheap to build, linear to
        # evaluate).
        F = plant_interval_function(model)
        nx = self.nx = model.state_size
        xp, xk = ca.SX.sym("xp", nx), ca.SX.sym("x", nx)
        vp, vk, sp, sk, hk, mk, pk = (ca.SX.sym(name) for name in ("vp", "v", "sp", "s", "hold", "mask", "peak"))
        q = model.substeps
        fk = ca.SX.sym("factors", q)
        pix, piy = working_point_expression(implement, xk)
        th_p = splines.heading(sk)
        dx = pix - splines.x(sk)
        dy = piy - splines.y(sk)
        ortho = dx * ca.cos(th_p) + dy * ca.sin(th_p)
        err = -dx * ca.sin(th_p) + dy * ca.cos(th_p)
        ds = model.speed * model.period
        cost = ds * (err * err + rate_weight * ((vk - vp) / model.period) ** 2)
        g_stage = ca.vertcat(xk - F(xp, vk, hk, fk), vk - xp[3], ortho, sk - sp, pk - mk * err, pk + mk * err)
        stage = ca.Function("plan_stage", [xp, xk, vp, vk, sp, sk, hk, mk, pk, fk], [g_stage, cost, err, ortho])
        stages = stage.map(n)
        w = ca.MX.sym("w", (nx + 2) * n + 1)
        X = ca.reshape(w[: nx * n], nx, n)
        V = w[nx * n: (nx + 1) * n].T
        S = w[(nx + 1) * n: (nx + 2) * n].T
        peak = w[(nx + 2) * n]
        p = ca.MX.sym("p", nx + 3 + 2 * n + q * n)
        x0, v_prev, s0, weight = p[0:nx], p[nx], p[nx + 1], p[nx + 2]
        hold = p[nx + 3: nx + 3 + n].T
        mask = p[nx + 3 + n: nx + 3 + 2 * n].T
        factors = ca.reshape(p[nx + 3 + 2 * n:], q, n)
        g_all, costs, errs, orthos = stages(ca.horzcat(x0, X[:, : n - 1]), X, ca.horzcat(v_prev, V[:, : n - 1]), V,
                                             ca.horzcat(s0, S[:, : n - 1]), S, hold, mask, ca.repmat(peak, 1, n),
                                             factors)
        objective = peak + weight * ca.sum2(costs)
        g = ca.vec(g_all)  # per interval: dynamics (nx), gap, orthogonality, foot step, peak (2)
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 1000,
                "ipopt.tol": 1e-9, "ipopt.acceptable_iter": 0}
        opts.update(ipopt_options or {})
        self.solver = ca.nlpsol("plan", "ipopt", {"x": w, "p": p, "f": objective, "g": g}, opts)
        self.outputs = ca.Function("plan_outputs", [w, p], [errs.T, orthos.T])
        if foot_step_max is None:
            foot_step_max = 2.0 * implement_speed_bound(model, implement) * model.period
        self.foot_step_max = float(foot_step_max)

    def bounds(self, gap_lo: np.ndarray, gap_hi: np.ndarray, foot_lo: np.ndarray, foot_hi: np.ndarray,
               target_lo: np.ndarray, target_hi: np.ndarray, floor: float):
        """(lbx, ubx, lbg, ubg) of the NLP from the per-interval bounds."""
        n, lim, nx = self.n, self.model.steering_limit, self.nx
        lbx = np.full((nx + 2) * n + 1, -np.inf)
        ubx = np.full((nx + 2) * n + 1, np.inf)
        lbx[3:nx * n:nx], ubx[3:nx * n:nx] = -lim, lim
        lbx[nx * n:(nx + 1) * n], ubx[nx * n:(nx + 1) * n] = np.maximum(target_lo, -lim), np.minimum(target_hi, lim)
        lbx[(nx + 1) * n:(nx + 2) * n], ubx[(nx + 1) * n:(nx + 2) * n] = foot_lo, foot_hi
        lbx[-1] = floor
        lbg = np.zeros((nx + 5, n))
        ubg = np.zeros((nx + 5, n))
        lbg[nx], ubg[nx] = gap_lo, gap_hi
        ubg[nx + 2] = self.foot_step_max
        ubg[nx + 3:nx + 5] = np.inf
        lbg, ubg = lbg.T.ravel(), ubg.T.ravel()
        return lbx, ubx, lbg, ubg

    def solve(self, x0, v_prev: float, s0: float, guess: np.ndarray, hold: np.ndarray, mask: np.ndarray,
              gap_lo: np.ndarray, gap_hi: np.ndarray, foot_lo: np.ndarray, foot_hi: np.ndarray,
              target_lo: np.ndarray, target_hi: np.ndarray, weight: float, floor: float = 0.0,
              factors: np.ndarray | None = None) -> dict:
        """Solve the window from X_0 = ``x0``; ``guess`` packs (X, v, s, P) as :meth:`pack` does;
        ``weight`` is that of the squared term; ``factors`` the ground patches' (W, substeps)."""
        n = self.n
        p = self.parameters(x0, v_prev, s0, weight, hold, mask, factors)
        lbx, ubx, lbg, ubg = self.bounds(gap_lo, gap_hi, foot_lo, foot_hi, target_lo, target_hi, floor)
        guess = np.clip(guess, lbx, ubx)
        tic = time.perf_counter()
        sol = self.solver(x0=guess, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        elapsed = time.perf_counter() - tic
        w = np.asarray(sol["x"]).ravel()
        gval = np.asarray(sol["g"]).ravel()
        violation = float(max(np.max(lbg - gval, initial=0.0), np.max(gval - ubg, initial=0.0),
                              np.max(lbx - w, initial=0.0), np.max(w - ubx, initial=0.0)))
        stats = self.solver.stats()
        err, ortho = self.evaluate(w, p)
        nx = self.nx
        foot = w[(nx + 1) * n: (nx + 2) * n]
        return {
            "w": w, "states": w[: nx * n].reshape(n, nx), "targets": w[nx * n: (nx + 1) * n], "foot": foot,
            "peak": float(w[-1]), "errors": err, "orthogonality": float(np.max(np.abs(ortho))),
            "violation": violation, "success": bool(stats["success"]), "status": str(stats["return_status"]),
            "iterations": int(stats["iter_count"]), "seconds": elapsed,
            "foot_at_bound": int(np.sum((foot - foot_lo < 1e-6) | (foot_hi - foot < 1e-6))),
        }

    def parameters(self, x0, v_prev: float, s0: float, weight: float, hold: np.ndarray, mask: np.ndarray,
                   factors: np.ndarray | None = None) -> np.ndarray:
        """The NLP's parameter vector (``factors``: the ground patches' (W, substeps), default ones)."""
        if factors is None:
            factors = np.ones((self.n, self.model.substeps))
        return np.concatenate([np.asarray(x0, float), [v_prev, s0, weight], hold, mask,
                               np.asarray(factors, float).reshape(-1)])

    def evaluate(self, w: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(e_I, orthogonality residual) at each node of the decision vector ``w``."""
        return tuple(np.asarray(o).ravel() for o in self.outputs(w, p))

    @staticmethod
    def pack(states: np.ndarray, targets: np.ndarray, foot: np.ndarray, peak: float) -> np.ndarray:
        """A guess: ``states`` (W, 4 or 5) of X_1..X_W, ``targets`` (W,), ``foot`` (W,), the peak."""
        return np.concatenate([np.asarray(states, float).reshape(-1), np.asarray(targets, float),
                               np.asarray(foot, float), [float(peak)]])


# ================================================================================================
# The NMPC's problem in stage-wise form (what structure-exploiting solvers need).
# ================================================================================================


class TrackingOCP:
    """The NMPC's problem, "steer the implement along Γ over N intervals" (see the module
    docstring for the model), written stage by stage so that a structure-exploiting solver
    (fatrop) can use its banded structure, and built from one mapped stage (cheap to build, linear
    to evaluate).

    Stage k = 0..N−1 has the state x_k = (x, y, θ, δ, s_I, u_prev) (the pose of O, the steering
    angle, the implement's foot point, the previous command) and the control u_k = (u, Δs) (the
    command held over the interval, the foot point's advance); x_(k+1) = (F(X_k, u), s_I + Δs, u),
    F the :func:`interval_function` with the disturbance model d (``disturbance``, the default: the
    NLP's parameter vector p = d, :data:`DISTURBANCE_NAMES`, one for the whole horizon; the sideslip
    it gives varies along the plan with the heading and the steering, as the plant's does; with
    d = 0 the model and so the solution are those built without it, bit for bit). The foot point satisfies the orthogonality condition at every
    node after the first (whose state is measured), 0 ≤ Δs ≤ ``foot_step_max``; the rate limit is
    |u − δ_k|(1 − e^(−h/τ)) ≤ δ̇_max h; steering angle and command within ±δ_max. The cost is
    Σ_(k=1..N) e_I,k² Δs + w_rate Σ ((u_k − u_(k−1))/T)² Δs + ``terminal_weight`` [e_I,N² + (ℓ Δθ_N)²],
    Δθ_N the final heading's deviation from that of steady turning with I on Γ (−asin(c̄ I_s) off
    the path's heading at I's foot point, c̄ the curvature averaged over ±ℓ, ℓ = max(|I_s|, L)): it
    stabilises the implement's internal dynamics, unstable for a rear implement, beyond the horizon.

    The variables are ordered x_0, u_0, x_1, u_1, …, x_N and the constraints stage by stage
    (x_(k+1) − f(x_k, u_k), then the stage's own), the layout fatrop's structure detection expects.
    ``solver`` is any CasADi ``nlpsol`` plugin ("ipopt", "fatrop", "sqpmethod", …) with its
    ``solver_options``.
    """

    NX, NU = 6, 2  # (7 with a towed implement: its heading θ_2 appended to the state)

    def __init__(self, splines: PathSplines, geometry: VehicleGeometry, implement: Implement,
                 actuator: ActuatorParams, speed: float, period: float, substeps: int, intervals: int,
                 rate_weight: float = 0.01, terminal_weight: float = 1.0, solver: str = "ipopt",
                 solver_options: dict | None = None, foot_step_max: float | None = None,
                 smooth_terminal: bool = True, disturbance: bool = True) -> None:
        towed = implement.towed is not None
        n, nx, nu = intervals, self.NX + towed, self.NU
        self.nx, self.towed = nx, towed
        self.n, self.period, self.splines = n, period, splines
        self.geometry, self.implement = geometry, implement
        self.disturbance = disturbance
        F = interval_function(geometry, actuator, speed, period, substeps, _hitch(implement), disturbance)
        factor, bound = rate_bound(actuator, period, substeps)
        self._rate = bound / factor
        ds = speed * period
        if foot_step_max is None:
            omega = math.tan(geometry.steering_limit) / geometry.wheelbase
            v_i = speed * math.hypot(1.0 + omega * abs(implement.lateral), omega * implement.longitudinal)
            foot_step_max = 2.0 * v_i * period
        self.foot_step_max = foot_step_max
        i_s, i_y = implement.longitudinal, implement.lateral

        x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
        nd = len(DISTURBANCE_NAMES) if disturbance else 0
        dist = ca.SX.sym("d", nd)

        def plant_state(state):  # (x, y, θ, δ[, θ_2]) of the stage's state
            return ca.vertcat(state[:4], state[6]) if towed else state[:4]

        def error_terms(state):
            pix, piy = working_point_expression(implement, plant_state(state))
            th_p = splines.heading(state[4])
            dx, dy = pix - splines.x(state[4]), piy - splines.y(state[4])
            return -dx * ca.sin(th_p) + dy * ca.cos(th_p), dx * ca.cos(th_p) + dy * ca.sin(th_p)

        e, ortho = error_terms(x)
        moved = F(plant_state(x), u[0], dist) if disturbance else F(plant_state(x), u[0])
        nxt = ca.vertcat(moved[:4], x[4] + u[1], u[0], *([moved[4]] if towed else []))
        rate = u[0] - x[3]
        stage_cost = ds * rate_weight * ((u[0] - x[5]) / period) ** 2
        node_cost = ds * e * e
        f_dyn = ca.Function("dyn", [x, u, dist], [nxt])
        f_rate = ca.Function("rate", [x, u], [rate])
        f_node = ca.Function("node", [x], [ortho, node_cost, e])
        f_stage = ca.Function("stage_cost", [x, u], [stage_cost])
        # The terminal heading target, the heading of steady turning with I on Γ, uses the curvature
        # averaged over ±ℓ around I's foot point: with c(s_N) itself it jumps where c does, and a
        # horizon whose end crosses a curvature jump then re-plans abruptly (measured on the S-bends,
        # front implement: a 0.146 m swing in the middle of an arc).
        lever = max(abs(i_s), geometry.wheelbase)
        c_end = splines.mean_curvature(lever)(x[4]) if smooth_terminal else splines.curvature(x[4])
        th_steady = ca.asin(ca.fmin(ca.fmax(c_end * i_s, -0.9), 0.9))
        f_term = ca.Function("terminal", [x], [terminal_weight * (e * e + (lever * (x[2] - splines.heading(x[4])
                                                                                      + th_steady)) ** 2)])

        w = ca.MX.sym("w", (nx + nu) * n + nx)
        Z = ca.reshape(w[: (nx + nu) * n], nx + nu, n)
        Xs = ca.horzcat(Z[:nx, :], w[(nx + nu) * n:])  # x_0..x_N
        Us = Z[nx:, :]
        p = ca.MX.sym("p", nd)  # the disturbance model, one for the horizon (the slip varies with the state)
        nxt_all = f_dyn.map(n)(Xs[:, :n], Us, ca.repmat(p, 1, n))
        rate_all = f_rate.map(n)(Xs[:, :n], Us)
        ortho_all, node_all, err_all = f_node.map(n)(Xs[:, 1:])
        dyn = Xs[:, 1:] - nxt_all  # x_(k+1) − f(x_k, u_k)
        # constraints stage by stage: dyn_0, rate_0, dyn_1, rate_1, ortho_1, …, dyn_(N−1), rate_(N−1), ortho_(N−1), ortho_N
        middle = ca.vertcat(dyn[:, 1:], rate_all[:, 1:], ortho_all[:, : n - 1])
        g = ca.vertcat(dyn[:, 0], rate_all[:, 0], ca.vec(middle), ortho_all[:, n - 1])
        cost = ca.sum2(node_all) + ca.sum2(f_stage.map(n)(Xs[:, :n], Us)) + f_term(Xs[:, n])
        self._g_lo = np.concatenate([np.zeros(nx), [-self._rate], np.tile(np.r_[np.zeros(nx), -self._rate, 0.0], n - 1),
                                     [0.0]])
        self._g_hi = np.concatenate([np.zeros(nx), [self._rate], np.tile(np.r_[np.zeros(nx), self._rate, 0.0], n - 1),
                                     [0.0]])
        self.solver_name = solver
        opts = {"print_time": False}
        if solver == "ipopt":
            opts.update({"ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-6})
        elif solver == "fatrop":
            nxs = [nx] * (n + 1)
            nus = [nu] * n + [0]
            ngs = [1] + [2] * (n - 1) + [1]
            opts.update({"structure_detection": "manual", "N": n, "nx": nxs, "nu": nus, "ng": ngs,
                         "fatrop.print_level": 0, "fatrop.tol": 1e-6})
            if towed:
                # fatrop's tiny-step rule (a step below ~1e-15 relative is skipped and μ lowered)
                # never converges from a guess that is already the optimum, every residual an exact
                # 0 (a straight ahead, the plan a shift of the last one): its dual infeasibility
                # sticks at ~√μ and every solve runs to max_iter. Off, such a solve converges in 2
                # iterations (measured: 39 solver_failed on the towed U-turn's first straight
                # before). The mounted problem keeps the default, so its results are unchanged.
                opts["fatrop.tiny_step_tol"] = 0.0
        opts.update(solver_options or {})
        self.solver = ca.nlpsol("tracking_ocp", solver, {"x": w, "p": p, "f": cost, "g": g}, opts)
        self.errors = ca.Function("errors", [w], [err_all.T])
        lim = geometry.steering_limit
        lbz = np.full((nx + nu, n), -np.inf)
        ubz = np.full((nx + nu, n), np.inf)
        lbz[3], ubz[3] = -lim, lim
        lbz[nx], ubz[nx] = -lim, lim
        lbz[nx + 1], ubz[nx + 1] = 0.0, foot_step_max
        lbN, ubN = np.full(nx, -np.inf), np.full(nx, np.inf)
        lbN[3], ubN[3] = -lim, lim
        self._lbw = np.concatenate([lbz.T.ravel(), lbN])
        self._ubw = np.concatenate([ubz.T.ravel(), ubN])

    def initial_guess(self, states: np.ndarray, commands: np.ndarray, foot: np.ndarray) -> dict:
        """A guess from the states X_1..X_N (N, 4), the commands u_0..u_(N−1) and the foot points
        s_I,1..s_I,N."""
        return {"states": np.asarray(states, float), "commands": np.asarray(commands, float),
                "foot": np.asarray(foot, float)}

    def _pack(self, x0: np.ndarray, s0: float, previous: float, guess: dict) -> np.ndarray:
        n = self.n
        width = 5 if self.towed else 4
        states = np.vstack([x0[None, :width], guess["states"][:, :width]])
        foot = np.concatenate([[s0], guess["foot"]])
        cmd = guess["commands"]
        prev = np.concatenate([[previous], cmd])
        X = np.column_stack([states[:, :4], foot, prev, *([states[:, 4]] if self.towed else [])])  # (N+1, nx)
        U = np.column_stack([cmd, np.clip(np.diff(foot), 0.0, self.foot_step_max)])
        Z = np.hstack([X[:n], U])
        return np.concatenate([Z.ravel(), X[n]])

    def solve(self, x0: np.ndarray, previous_command: float, guess: dict, s0: float | None = None,
              disturbance=None) -> dict:
        """Solve from the measured state ``x0`` = (x, y, θ, δ), the implement's foot point ``s0`` and
        the previous command; ``disturbance`` is the disturbance model (:data:`DISTURBANCE_NAMES`;
        default zeros, no slip) of a problem built with one. Returns the raw solution ``w`` and its
        parts: ``states`` X_1..X_N, ``commands``, ``foot``, ``errors`` e_I,1..e_I,N, and
        ``success``, ``status``, ``iterations``, ``seconds`` (wall) and ``cpu_seconds`` (this
        thread's CPU) of the solve."""
        n, nx, nu = self.n, self.nx, self.NU
        nd = len(DISTURBANCE_NAMES) if self.disturbance else 0
        p = np.zeros(nd) if disturbance is None else np.asarray(disturbance, float).reshape(-1)
        if p.size != nd:
            raise ValueError(f"the disturbance model has {nd} parameters here, got {p.size}")
        s0 = float(guess["foot"][0] - (guess["foot"][1] - guess["foot"][0])) if s0 is None else float(s0)
        x0 = np.asarray(x0, float)
        w0 = self._pack(x0, s0, previous_command, guess)
        lbw, ubw = self._lbw.copy(), self._ubw.copy()
        fixed = np.r_[x0[:4], s0, previous_command, x0[4:5] if self.towed else []]
        lbw[:nx], ubw[:nx] = fixed, fixed
        w0 = np.clip(w0, lbw, ubw)
        tic, cpu = time.perf_counter(), time.thread_time()
        sol = self.solver(x0=w0, p=p, lbx=lbw, ubx=ubw, lbg=self._g_lo, ubg=self._g_hi)
        elapsed, cpu = time.perf_counter() - tic, time.thread_time() - cpu
        w = np.asarray(sol["x"]).ravel()
        stats = self.solver.stats()
        Z = w[: (nx + nu) * n].reshape(n, nx + nu)
        X = np.vstack([Z[:, :nx], w[(nx + nu) * n:][None, :]])
        return {
            "w": w,
            "states": X[1:, [0, 1, 2, 3, 6]] if self.towed else X[1:, :4],
            "commands": Z[:, nx],
            "foot": X[1:, 4],
            "errors": np.asarray(self.errors(w)).ravel(),
            "success": bool(stats["success"]),
            "status": str(stats["return_status"]),
            "iterations": int(stats.get("iter_count", 0)),
            "seconds": elapsed,
            "cpu_seconds": cpu,
        }
