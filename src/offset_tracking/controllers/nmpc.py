"""A numerical nonlinear MPC on the implement point, the model-based alternative the paper could
not compare with.

At each control step it solves, with CasADi, the :class:`~offset_tracking.controllers.optimal_control.
TrackingOCP` over ``horizon_time`` seconds in intervals of ``step`` seconds: the plant model of
the simulator (kinematic bicycle, first-order steering lag, hard limits on steering angle and
rate), the *exact* implement error (its own foot point on Γ as a decision variable), the known path
ahead as preview, and a cost Σ e_I² Δs + ``rate_weight`` Σ (Δu/T)² Δs + ``terminal_weight`` ×
[e_I,N² + (ℓ (θ_N − θ_steady))²], ℓ = max(|I_s|, L), θ_steady the heading of steady turning with the
implement on the path for the curvature averaged over ±ℓ (with the curvature at the end of the
horizon itself, the target jumps where the curvature does and the plan swings: 0.146 m on an
S-bend, front implement, before the averaging; 0.010 m after). The terminal term matters: a rear
implement's internal dynamics are unstable (time constant |I_s| / v) and any correction first
moves it the wrong way, so a finite horizon that only sees e_I either lets the robot's heading
drift away (measured on path 1, rear: lost after 18 m) or never corrects an offset (a 0.19 m
offset held on a straight). The defaults
(8 s horizon in 0.2 s steps, terminal weight 1 m) were chosen on path 1 (a 4 or 6 s horizon with
the same terminal term peaks 8 or 3 times higher there, rear). It applies the first command and
warm-starts the next solve from the shifted plan.

Real time. The solver was chosen by measurement (``benchmarks/nmpc_bench.py``; path 1, rear, 2
cores shared with other work, CPU time of the solve per step, median / p99 / max): IPOPT on this
stage-wise problem 18 / 26 / 28 ms (the former IPOPT NMPC: 10 ms median, 60–235 ms wall-time
maximum, and a ``solver_failed`` on an S-bend); fatrop, the structure-exploiting interior point
solver shipped with CasADi, 8.0 / 15 / 17 ms with CasADi's interpreted functions and
2.7 / 4.8 / 6.7 ms with the problem's functions generated as C and compiled when the problem is
built (``compile``: 2.6–5 s with gcc -O1, which solves as fast as -O2 and compiles twice as fast;
without a working C compiler it warns and falls back to the interpreted functions; call
:meth:`NMPC.prepare` before the run so that the first step does not build). A solve that
takes longer than ``time_budget`` is *late*: the controller applies the previous plan, shifted,
with the status ``solver_late`` (a real-time implementation would stop waiting at the deadline;
the late solution still warm-starts the next solve). The budget is on the solve's own CPU time,
which on a robot's dedicated computer is its wall time; on a shared machine the wall time also
counts the time other processes took the CPU away, which would make a simulation's result depend
on the machine's load (both are recorded: ``solve_cpu_seconds``, ``solve_seconds``). A solve that fails applies the
shifted previous plan with ``solver_failed``.

**The rate weight follows what the NMPC measures.** ``rate_weight`` (0.01 s²) is the weight of the
command's change on real (noisy) measurements: on the field the plan starts from an estimate that
moves with every fix, and a smaller weight puts that noise into the steering. With *exact*
measurements (the simulator's ideal GNSS and encoder, no raised antenna, a noise-free hitch
sensor: :meth:`Scenario.measurements_exact`, which the simulator passes to :meth:`NMPC.prepare`)
there is no noise to filter and the hard rate limit bounds the command: the weight is then
``rate_weight`` × ``exact_rate_scale`` (0.01: 1e-4 s², the offline reference's own weight; 1: the
same weight). An NMPC that was not prepared, a replay of logged data, and the ROS node (real
sensors) plan with ``rate_weight``. Measured (one run each on the ideal plant; 5 seeds on the field
plants, towed implement):

- ideal plant, mounted implement, the 28 library scenarios: the peak is lower with 1e-4 in 23 of
  them (path 1 rear 0.0104 → 0.0092 m, front 0.0059 → 0.0017 m; U-turn at 2 m/s, rear, 0.0170 →
  0.0031 m; S-bends at 2 m/s, front, 0.0248 → 0.0073 m), equal in one and higher in four
  (``coverage_front`` 0.0134 → 0.0143 m, ``s_bends_front_v0p5`` 0.0214 → 0.0221 m,
  ``uturn_semicircle_front`` 0.0135 → 0.0148 m, ``row_offset_rear``, a 0.8 m initial offset,
  0.7989 → 0.8052 m); the median is not higher in any beyond 0.01 mm;
- ideal plant, towed implement: S-bends 0.034 → 0.0107 m, U-turn 0.011 → 0.0016 m, path 1 0.018
  → 0.0053 m, sinuous row 0.0054 → 0.0010 m, long pass 0.0109 → 0.0016 m;
- field plants, towed implement, 1e-4 against 0.01 with the estimator: the medians worse on the
  S-bends (0.0164 → 0.0248 m flat, 0.0165 → 0.0215 m slope) and on path 1 flat (0.0126 → 0.0150 m),
  the U-turn's peaks worse (0.058 → 0.070 m): on real measurements the weight stays 0.01.

The problem is built for one weight (it is part of the build's cache key): :meth:`NMPC.prepare`
takes ``exact`` and the NMPC keeps it for the run.

The model's actuator (τ, δ̇_max) is the one given at construction (by default the scenario's own:
the NMPC knows its plant). The speed of the model is the speed of the first observation; the
problem is rebuilt when the speed changes by more than 5 %.

**Field grade** (``docs/field.md``). When the observation carries a state estimate
(:class:`~offset_tracking.estimation.Estimate`, ``Observation.estimate``), the NMPC gets what the
field-grade ``optimal_preview`` gets from it, so that the two are compared on equal terms:

- delay compensation: it plans from the state predicted over the dead time (and the fix's age)
  with the commands still in the pipeline (:meth:`Estimate.ahead`), the state when the command
  computed now reaches the wheels; the foot points of O and I are projected near the current ones
  (a local Newton step, as the preview law does);
- the slip as a known disturbance: the estimate's slip model (b_R, k_R, b_F, k_F) and terrain
  normal (n_x, n_y) are the parameters of the problem's disturbance model
  (:class:`~offset_tracking.controllers.optimal_control.TrackingOCP`), entering the plan's bicycle
  as the plant's sideslip does (β = b + k a per axle, a evaluated along the plan at its own heading
  and steering: the preview law's "slip previewed along the path", without its linearisation);
- the previous command is the estimator's latest command at the first step (a moving start).

``slip_model = false`` keeps the delay compensation and drops the slip (for comparisons). Measured
(``benchmarks/nmpc_field.py``, ``docs/field.md``): on a noise-free straight across a 0.1 rad slope
the slip model takes the steady |e_I| from 0.150 m to 0.006 m; on ``path1_rear_field``, 20 seeds,
rear, the median |e_I| from 0.122 m (the NMPC before this grade) to 0.0154 m (the preview law's
field grade: 0.0166 m), at 3.4 / 6.5 / 30.7 ms of CPU per solve (median / p99 / max).

The problem is the same for every estimate (the slip model is a parameter of each solve, not of the
build), so the problem cache and the CPU budget work as without it. Without an estimate the NMPC
is unchanged: it plans from the observation with the disturbance model at zero, which gives the
model without slip bit for bit. The slip parameters are clipped to the estimator's plausible ranges
(|b| ≤ 0.3 rad, |k| ≤ 1 rad per m/s², |n| ≤ 0.5); a non-finite estimate holds the last command.
"""

from __future__ import annotations

import functools
import math
import time
import warnings
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from ..parameters import step_count_validator
from ..plant.vehicle import Pose, working_point
from .base import Law, LawParams, Observation, Status
from .observation import local_projection

__all__ = ["NMPCParams", "NMPC", "MAX_INTERVALS"]

#: Bounds of the disturbance model passed to the problem: offsets (rad), gains (rad per m/s²), terrain.
_DISTURBANCE_LIMITS = np.array([0.3, 1.0, 0.3, 1.0, 0.5, 0.5])

#: The most intervals of the prediction, round(horizon_time / step) (the optimiser's size).
MAX_INTERVALS = 300

#: Problems built in this process, by (path, speed, robot, parameters); at most this many kept.
_CACHED_PROBLEMS = 8
_PROBLEMS: dict[tuple, tuple] = {}


class NMPCParams(LawParams):
    """Parameters of the numerical MPC."""

    tuning_ranges: ClassVar[dict[str, tuple[float, float]]] = {"horizon_time": (1.0, 8.0), "rate_weight": (1e-4, 1.0)}
    law: Literal["nmpc"] = "nmpc"
    horizon_time: float = Field(8.0, gt=0.0, le=30.0, description="s, prediction horizon")
    step: float = Field(0.2, gt=0.0, le=1.0, description="s, interval of the prediction")
    substeps: int = Field(4, ge=1, le=20, description="integration steps per interval")
    rate_weight: float = Field(0.01, ge=0.0, le=1e3, description="weight of (Δu/T)² against e_I² (s²) on real "
                                                                "(noisy) measurements")
    exact_rate_scale: float = Field(0.01, ge=0.0, le=1.0, description="rate_weight's factor with exact measurements "
                                                                     "(the simulator's ideal sensors: no noise to "
                                                                     "filter); 1: the same weight")
    terminal_weight: float = Field(1.0, ge=0.0, le=1e4, description="m: weight of the final e_I² and heading term")
    max_iterations: int = Field(30, ge=1, le=1000, description="solver iterations per solve")
    solver: Literal["fatrop", "ipopt"] = Field("fatrop", description="NLP solver (both on the stage-wise problem)")
    compile: bool = Field(True, description="generate and compile the problem's functions as C (needs a C compiler)")
    slip_model: bool = Field(True, description="with an estimator: its slip model as the plan's known disturbance "
                                               "(false: the plan's bicycle does not slip)")
    time_budget: float = Field(0.04, gt=0.0, le=10.0, description="s of CPU time per solve; a later one is "
                                                                  "'solver_late'")

    _intervals = step_count_validator("step", "horizon_time", "s", "intervals", 2, MAX_INTERVALS)

    @property
    def intervals(self) -> int:
        return int(round(self.horizon_time / self.step))

    def plan_rate_weight(self, exact: bool) -> float:
        """The rate weight of the plan: ``rate_weight``, times ``exact_rate_scale`` with exact
        measurements."""
        return self.rate_weight * self.exact_rate_scale if exact else self.rate_weight


class NMPC(Law):
    """Numerical MPC (see the module docstring). Needs the pose and the path in the observation."""

    name = "nmpc"
    params_type = NMPCParams
    params: NMPCParams

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._problem = None
        self._key = None
        self._plan: dict | None = None  # the plan being applied
        self._plan_time = 0.0
        self._warm: dict | None = None  # the latest solution (late or not), to warm-start the next solve
        self._warm_time = 0.0
        self.solve_seconds: list[float] = []
        self.solve_cpu_seconds: list[float] = []
        self.build_seconds = math.nan
        self.compiled = False
        self._primed = False
        self._exact = False  # exact measurements (set by prepare): the plan's rate weight

    def reset(self) -> None:
        super().reset()
        self._plan = self._warm = None
        self._primed = False
        self.solve_seconds = []
        self.solve_cpu_seconds = []

    def prepare(self, path, speed: float, exact: bool = False) -> None:
        """Build (and compile) the problem for ``path`` at ``speed`` now, before the first control
        step, so that this step solves in real time (building takes seconds).

        Parameters
        ----------
        path : Path
            The reference path the NMPC will follow.
        speed : float
            The speed (m/s) of the model.
        exact : bool, default False
            Whether the measurements are exact (the problem's rate weight,
            :meth:`NMPCParams.plan_rate_weight`); kept for the run.
        """
        self._exact = exact
        self._build(Observation(0.0, 0.0, 0.0, 0.0, 0.0, speed=speed, path=path))

    def _build(self, obs: Observation):
        from .optimal_control import COMPILE_OPTIONS, PathSplines, TrackingOCP, building, in_build_folder  # casadi loads only when an NMPC is used

        p = self.params
        speed = max(abs(obs.speed), 0.05)
        rate_weight = p.plan_rate_weight(self._exact)
        key = (id(obs.path), speed, rate_weight)
        if (self._problem is not None and self._key[0] == key[0] and abs(self._key[1] - speed) <= 0.05 * self._key[1]
                and self._key[2] == rate_weight):
            return self._problem
        tic = time.perf_counter()
        # A problem built (and compiled) for the same path, robot and parameters serves again: runs
        # of one path in a process (seeds, sweeps, tests) compile once.
        cache_key = (obs.path.fingerprint(), round(speed, 9), self.geometry, self.implement, self.actuator,
                     rate_weight, p.model_dump_json(exclude={"time_budget", "slip_model", "rate_weight",
                                                             "exact_rate_scale"} if p.solver == "fatrop"
                                                    else {"slip_model", "rate_weight", "exact_rate_scale"}),
                     # (neither the budget nor the slip model changes a fatrop problem; the weight is its own)
                     repr(COMPILE_OPTIONS) if p.compile else "")
        if cache_key in _PROBLEMS:
            self._problem, self.compiled = _PROBLEMS[cache_key]
            self.build_seconds = time.perf_counter() - tic
            self._key = key
            self._plan = self._warm = None
            return self._problem
        reach = speed * p.horizon_time + abs(self.implement.longitudinal) + 10.0
        splines = PathSplines(obs.path, -reach, obs.path.length + reach)
        if p.solver == "fatrop":
            options = {"fatrop.max_iter": p.max_iterations, "fatrop.tol": 1e-6, "fatrop.mu_init": 1e-5}
        else:
            options = {"ipopt.max_iter": p.max_iterations, "ipopt.tol": 1e-6, "ipopt.max_wall_time": p.time_budget}
        build = functools.partial(TrackingOCP, splines, self.geometry, self.implement, self.actuator, speed, p.step,
                                  p.substeps, p.intervals, rate_weight=rate_weight,
                                  terminal_weight=p.terminal_weight, solver=p.solver)
        self.compiled = False
        if p.compile:
            try:
                with building():
                    self._problem = build(solver_options=in_build_folder({**options, **COMPILE_OPTIONS}))
                self.compiled = True
            except RuntimeError as exc:  # no C compiler, or it failed: the interpreted functions
                warnings.warn(f"nmpc: compiling the problem failed, using interpreted functions ({exc})",
                              RuntimeWarning, stacklevel=2)
        if not self.compiled:
            self._problem = build(solver_options=options)
        _PROBLEMS[cache_key] = (self._problem, self.compiled)
        while len(_PROBLEMS) > _CACHED_PROBLEMS:  # the oldest goes
            _PROBLEMS.pop(next(iter(_PROBLEMS)))
        self.build_seconds = time.perf_counter() - tic
        self._key = key
        self._plan = self._warm = None
        return self._problem

    def _guess(self, obs: Observation, problem, s_o: float, s_i: float) -> np.ndarray:
        n, step = self.params.intervals, self.params.step
        v = self._key[1]
        if self._warm is not None:
            shift = int(round((obs.time - self._warm_time) / step))
            if 0 <= shift < n:  # (time running backwards, e.g. a replay: start afresh)
                idx = np.minimum(np.arange(n) + shift, n - 1)
                return problem.initial_guess(self._warm["states"][idx], self._warm["commands"][idx],
                                             self._warm["foot"][idx])
        path = obs.path
        ahead = s_o + v * step * np.arange(1, n + 1)
        poses = np.array([path.pose(s) for s in ahead])
        columns = [poses[:, 0], poses[:, 1], poses[:, 2],
                   np.clip(np.arctan(self.geometry.wheelbase * poses[:, 3]),
                           -self.geometry.steering_limit, self.geometry.steering_limit)]
        if self.implement.towed is not None:  # a towed implement: in line with the tractor
            columns.append(poses[:, 2])
        states = np.column_stack(columns)
        return problem.initial_guess(states, states[:, 3], s_i + v * step * np.arange(1, n + 1))

    def _field_state(self, obs: Observation, est) -> tuple[np.ndarray, float, float, np.ndarray]:
        """(X_0, s_O, s_I, d): the state predicted over the dead time, the foot points of O and I
        there, and the disturbance model of the estimate (clipped)."""
        limit = self.geometry.steering_limit
        x, y, heading, d = est.ahead()
        x0 = np.array([x, y, heading, min(max(d, -limit), limit)])
        path, i_s, i_y = obs.path, self.implement.longitudinal, self.implement.lateral
        # the foot points moved by the displacement along the path's tangent at the current one
        th_now = obs.heading - obs.heading_error
        ahead = (x - obs.position_x) * math.cos(th_now) + (y - obs.position_y) * math.sin(th_now)
        s_o = local_projection(path, x, y, obs.s + ahead)[0]
        if self.implement.towed is not None:  # the working point with θ_2 as measured now
            th2 = obs.heading - obs.hitch_angle
            ix, iy, _ = working_point(self.implement, Pose(x, y, heading), heading - th2)
        else:
            c, s = math.cos(heading), math.sin(heading)
            ix, iy = x + i_s * c - i_y * s, y + i_s * s + i_y * c
        s_i = local_projection(path, ix, iy, obs.implement_s + ahead)[0]
        disturbance = np.clip([est.rear_offset, est.rear_gain, est.front_offset, est.front_gain, *est.terrain],
                              -_DISTURBANCE_LIMITS, _DISTURBANCE_LIMITS)
        if not self.params.slip_model:
            disturbance = np.zeros_like(disturbance)
        return x0, s_o, s_i, disturbance

    def _steer(self, obs: Observation) -> tuple[float, Status, str]:
        if obs.path is None or not all(map(math.isfinite, (obs.position_x, obs.position_y, obs.heading,
                                                            obs.implement_s))):
            return self._last, Status.INVALID_INPUT, "nmpc needs the measured pose, the implement's foot and the path"
        towed = self.implement.towed is not None
        if towed and not math.isfinite(obs.hitch_angle):
            return self._last, Status.INVALID_INPUT, f"hitch angle {obs.hitch_angle}: not measured, holding"
        problem = self._build(obs)
        limit = self.geometry.steering_limit
        est = obs.estimate
        # a towed implement: its heading θ_2 = θ − ψ from the measured hitch angle (with an estimate,
        # the tractor's pose is predicted over the dead time and θ_2 is taken as measured now: it
        # changes with the implement's own time constant, d / v, slower than the dead time)
        hitch = [obs.heading - obs.hitch_angle] if towed else []
        if est is None:
            x0 = np.array([obs.position_x, obs.position_y, obs.heading, min(max(obs.steering_measured, -limit), limit),
                           *hitch])
            s_o, s_i, disturbance = obs.s, obs.implement_s, None
        else:
            if not self._primed:  # the command in force when the law takes over (a moving start)
                self._primed = True
                if math.isfinite(est.last_command):
                    self._last = min(max(est.last_command, -limit), limit)
            x0, s_o, s_i, disturbance = self._field_state(obs, est)
            x0 = np.concatenate([x0, hitch])
            if not (np.all(np.isfinite(x0)) and np.all(np.isfinite(disturbance)) and math.isfinite(s_i)):
                return self._last, Status.INVALID_INPUT, "nmpc: non-finite state estimate; holding last command"
        out = problem.solve(x0, self._last, self._guess(obs, problem, s_o, s_i), s0=s_i, disturbance=disturbance)
        self.solve_seconds.append(out["seconds"])
        self.solve_cpu_seconds.append(out["cpu_seconds"])
        usable = out["success"] and np.all(np.isfinite(out["w"]))
        if usable:
            self._warm, self._warm_time = out, obs.time
        late = out["cpu_seconds"] > self.params.time_budget or "WallTime" in out["status"]
        if usable and not late:
            self._plan, self._plan_time = out, obs.time
            return float(out["commands"][0]), Status.OK, ""
        status = Status.SOLVER_LATE if late else Status.SOLVER_FAILED
        why = (f"solve took {out['cpu_seconds'] * 1e3:.1f} ms of CPU > budget {self.params.time_budget * 1e3:.1f} ms"
               if late
               else f"{self.params.solver}: {out['status']}")
        if self._plan is not None:  # fall back on the previous plan, shifted
            k = int(round((obs.time - self._plan_time) / self.params.step))
            if 0 <= k < self.params.intervals:
                return float(self._plan["commands"][k]), status, f"{why}; previous plan used"
        return self._last, status, f"{why}; holding last command"
