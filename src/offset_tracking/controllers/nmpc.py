"""A numerical nonlinear MPC on the implement point, the model-based alternative the paper could
not compare with.

At each control step it solves, with CasADi and IPOPT, the :class:`~offset_tracking.optimal_control.
TrackingProblem` over ``horizon_time`` seconds in intervals of ``step`` seconds: the plant model of
the simulator (kinematic bicycle, first-order steering lag, hard limits on steering angle and
rate), the *exact* implement error (its own foot point on Γ as a decision variable), the known path
ahead as preview, and a cost Σ e_I² Δs + ``rate_weight`` Σ (Δu/T)² Δs + ``terminal_weight`` ×
[e_I,N² + (ℓ (θ_N − θ_steady))²], ℓ = max(|I_s|, L), θ_steady the heading of steady turning with the
implement on the path. The terminal term matters: a rear implement's internal dynamics are
unstable (time constant |I_s| / v) and any correction first moves it the wrong way, so a finite
horizon that only sees e_I either lets the robot's heading drift away (measured on path 1, rear:
lost after 18 m) or never corrects an offset (a 0.19 m offset held on a straight). The defaults
(8 s horizon in 0.2 s steps, terminal weight 1 m) were chosen on path 1. It applies the first command and warm-starts the next solve from the
shifted plan.

The model's actuator (τ, δ̇_max) is the one given at construction (by default the scenario's own:
the NMPC knows its plant). The speed of the model is the speed of the first observation; the
problem is rebuilt when the speed changes by more than 5 %.
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from ..parameters import step_count_validator
from .base import Law, LawParams, Observation, Status

__all__ = ["NMPCParams", "NMPC", "MAX_INTERVALS"]

#: The most intervals of the prediction, round(horizon_time / step) (the optimiser's size).
MAX_INTERVALS = 300


class NMPCParams(LawParams):
    """Parameters of the numerical MPC."""

    tuning_ranges: ClassVar[dict[str, tuple[float, float]]] = {"horizon_time": (1.0, 8.0), "rate_weight": (1e-4, 1.0)}
    law: Literal["nmpc"] = "nmpc"
    horizon_time: float = Field(8.0, gt=0.0, le=30.0, description="s, prediction horizon")
    step: float = Field(0.2, gt=0.0, le=1.0, description="s, interval of the prediction")
    substeps: int = Field(4, ge=1, le=20, description="integration steps per interval")
    rate_weight: float = Field(0.01, ge=0.0, le=1e3, description="weight of (Δu/T)² against e_I² (s²)")
    terminal_weight: float = Field(1.0, ge=0.0, le=1e4, description="m: weight of the final e_I² and heading term")
    max_iterations: int = Field(60, ge=1, le=1000, description="IPOPT iterations per solve")

    _intervals = step_count_validator("step", "horizon_time", "s", "intervals", 2, MAX_INTERVALS)

    @property
    def intervals(self) -> int:
        return int(round(self.horizon_time / self.step))


class NMPC(Law):
    """Numerical MPC (see the module docstring). Needs the pose and the path in the observation."""

    name = "nmpc"
    params_type = NMPCParams
    params: NMPCParams

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._problem = None
        self._key = None
        self._plan: dict | None = None
        self._plan_time = 0.0
        self.solve_seconds: list[float] = []

    def reset(self) -> None:
        super().reset()
        self._plan = None
        self.solve_seconds = []

    def _build(self, obs: Observation):
        from .optimal_control import PathSplines, TrackingProblem  # casadi loads only when an NMPC is used

        p = self.params
        speed = max(abs(obs.speed), 0.05)
        key = (id(obs.path), speed)
        if self._problem is not None and self._key[0] == key[0] and abs(self._key[1] - speed) <= 0.05 * self._key[1]:
            return self._problem
        reach = speed * p.horizon_time + abs(self.implement.longitudinal) + 10.0
        splines = PathSplines(obs.path, -reach, obs.path.length + reach)
        self._problem = TrackingProblem(splines, self.geometry, self.implement, self.actuator, speed, p.step,
                                        p.substeps, p.intervals, objective="squared", rate_weight=p.rate_weight,
                                        terminal_weight=p.terminal_weight,
                                        ipopt_options={"ipopt.max_iter": p.max_iterations, "ipopt.tol": 1e-6})
        self._key = key
        self._plan = None
        return self._problem

    def _guess(self, obs: Observation, problem) -> np.ndarray:
        n, step = self.params.intervals, self.params.step
        v = self._key[1]
        if self._plan is not None:
            shift = int(round((obs.time - self._plan_time) / step))
            if 0 <= shift < n:  # (time running backwards, e.g. a replay: start afresh)
                idx = np.minimum(np.arange(n) + shift, n - 1)
                return problem.initial_guess(self._plan["states"][idx], self._plan["commands"][idx],
                                             self._plan["foot"][idx])
        path = obs.path
        ahead = obs.s + v * step * np.arange(1, n + 1)
        poses = np.array([path.pose(s) for s in ahead])
        states = np.column_stack([poses[:, 0], poses[:, 1], poses[:, 2],
                                  np.clip(np.arctan(self.geometry.wheelbase * poses[:, 3]),
                                          -self.geometry.steering_limit, self.geometry.steering_limit)])
        return problem.initial_guess(states, states[:, 3], obs.implement_s + v * step * np.arange(1, n + 1))

    def _steer(self, obs: Observation) -> tuple[float, Status, str]:
        if obs.path is None or not all(map(math.isfinite, (obs.position_x, obs.position_y, obs.heading,
                                                            obs.implement_s))):
            return self._last, Status.INVALID_INPUT, "nmpc needs the measured pose, the implement's foot and the path"
        problem = self._build(obs)
        x0 = np.array([obs.position_x, obs.position_y, obs.heading,
                       min(max(obs.steering_measured, -self.geometry.steering_limit), self.geometry.steering_limit)])
        out = problem.solve(x0, self._last, self._guess(obs, problem))
        self.solve_seconds.append(out["seconds"])
        if out["success"] and np.all(np.isfinite(out["w"])):
            self._plan, self._plan_time = out, obs.time
            return float(out["commands"][0]), Status.OK, ""
        if self._plan is not None:  # fall back on the previous plan, shifted
            k = min(int(round((obs.time - self._plan_time) / self.params.step)), self.params.intervals - 1)
            return float(self._plan["commands"][k]), Status.SOLVER_FAILED, f"IPOPT: {out['status']}; previous plan used"
        return self._last, Status.SOLVER_FAILED, f"IPOPT: {out['status']}; holding last command"
