"""Optimal control of the implement point with CasADi: the model shared by the numerical MPC and
the offline optimum (``control-laws.md`` §8; the experiment that solves a whole run is
:mod:`offset_tracking.studies.optimum`).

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

import math
import time
from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np

from ..geometry.path import Path
from ..plant.actuator import ActuatorParams
from ..plant.vehicle import Implement, VehicleGeometry

__all__ = ["PathSplines", "interval_function", "rate_bound", "TrackingProblem"]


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


def interval_function(geometry: VehicleGeometry, actuator: ActuatorParams, speed: float, period: float,
                      substeps: int) -> ca.Function:
    """F(X, u) → X⁺ for X = (x, y, θ, δ): one control interval of the simulator's plant."""
    X = ca.SX.sym("X", 4)
    u = ca.SX.sym("u")
    h = period / substeps
    a = math.exp(-h / actuator.time_constant) if actuator.time_constant > 0 else 0.0
    # the angle averaged over a substep (what the simulator's kinematics integrate)
    m = actuator.time_constant / h * (1.0 - a) if actuator.time_constant > 0 else 0.0
    x, y, th, d = X[0], X[1], X[2], X[3]
    for _ in range(substeps):
        d_mean = u + (d - u) * m
        d = u + (d - u) * a
        half = 0.5 * speed * h * ca.tan(d_mean) / geometry.wheelbase
        h2 = half * half
        chord = speed * h * (1 - h2 / 6 * (1 - h2 / 20 * (1 - h2 / 42)))
        x = x + chord * ca.cos(th + half)
        y = y + chord * ca.sin(th + half)
        th = th + 2 * half
    return ca.Function("interval", [X, u], [ca.vertcat(x, y, th, d)])


def rate_bound(actuator: ActuatorParams, period: float, substeps: int) -> tuple[float, float]:
    """(factor, bound): the rate constraint is |u − δ_k| · factor ≤ bound."""
    h = period / substeps
    factor = 1.0 - math.exp(-h / actuator.time_constant) if actuator.time_constant > 0 else 1.0
    bound = actuator.rate_limit * h if math.isfinite(actuator.rate_limit) else 1e3
    return factor, bound


@dataclass
class _Layout:
    n: int
    peak: bool

    @property
    def size(self) -> int:
        return 6 * self.n + (1 if self.peak else 0)

    def split(self, w):
        n = self.n
        X = ca.reshape(w[: 4 * n], 4, n)
        U = w[4 * n: 5 * n]
        S = w[5 * n: 6 * n]
        return X, U, S, (w[6 * n] if self.peak else None)


class TrackingProblem:
    """The NLP "steer the implement along Γ over N intervals" (see the module docstring).

    Parameters (the NLP's ``p``): X_0 (4: pose of O and steering angle), the previous command
    (for the cost on its change). Decision variables: X_1..X_N, u_0..u_(N−1), s_I,1..s_I,N, and the
    peak bound with ``objective="peak"``.

    Objectives: ``"squared"`` Σ e_I,k² Δs + w_rate Σ (Δu/T)² Δs (+ ``terminal_weight`` ×
    [e_I,N² + (ℓ Δθ_N)²], Δθ_N the final heading's deviation from steady turning, ℓ = max(|I_s|, L)); ``"peak"`` minimises
    max |e_I,k| (epigraph variable), plus the squared objective scaled by ``secondary`` as a
    tie-breaker.
    """

    def __init__(self, splines: PathSplines, geometry: VehicleGeometry, implement: Implement,
                 actuator: ActuatorParams, speed: float, period: float, substeps: int, intervals: int,
                 objective: Literal["squared", "peak"] = "squared", rate_weight: float = 0.01,
                 secondary: float = 1e-3, terminal_weight: float = 0.0, ipopt_options: dict | None = None) -> None:
        self.n = intervals
        self.layout = _Layout(intervals, objective == "peak")
        self.geometry, self.implement, self.actuator = geometry, implement, actuator
        self.period = period
        self.splines = splines
        F = interval_function(geometry, actuator, speed, period, substeps)
        factor, bound = rate_bound(actuator, period, substeps)
        w = ca.MX.sym("w", self.layout.size)
        p = ca.MX.sym("p", 5)
        X, U, S, peak = self.layout.split(w)
        ds = speed * period
        g, self._g_lo, self._g_hi = [], [], []
        errs = []
        prev_x = p[0:4]
        prev_u = p[4]
        cost_sq = 0
        i_s, i_y = implement.longitudinal, implement.lateral
        for k in range(intervals):
            xk = X[:, k]
            g.append(xk - F(prev_x, U[k]))
            self._g_lo += [0.0] * 4
            self._g_hi += [0.0] * 4
            g.append((U[k] - prev_x[3]) * factor)
            self._g_lo.append(-bound)
            self._g_hi.append(bound)
            c, s = ca.cos(xk[2]), ca.sin(xk[2])
            pix = xk[0] + i_s * c - i_y * s
            piy = xk[1] + i_s * s + i_y * c
            th_p = splines.heading(S[k])
            dx = pix - splines.x(S[k])
            dy = piy - splines.y(S[k])
            g.append(dx * ca.cos(th_p) + dy * ca.sin(th_p))  # foot point: orthogonality
            self._g_lo.append(0.0)
            self._g_hi.append(0.0)
            e = -dx * ca.sin(th_p) + dy * ca.cos(th_p)
            errs.append(e)
            cost_sq = cost_sq + ds * (e * e + rate_weight * ((U[k] - prev_u) / period) ** 2)
            if peak is not None:
                g.append(ca.vertcat(e - peak, -e - peak))
                self._g_lo += [-ca.inf, -ca.inf]
                self._g_hi += [0.0, 0.0]
            prev_x = xk
            prev_u = U[k]
        if terminal_weight > 0:
            # Heading at the end of the horizon against that of steady turning with I on Γ: the
            # robot's heading off the path's at I's foot by −asin(c(s_I) I_s). It stabilises the
            # implement's internal dynamics, unstable for a rear implement, beyond a finite horizon.
            c_end = splines.curvature(S[-1])
            dev = X[2, -1] - splines.heading(S[-1]) + ca.asin(ca.fmin(ca.fmax(c_end * i_s, -0.9), 0.9))
            lever = max(abs(i_s), geometry.wheelbase)
            cost_sq = cost_sq + terminal_weight * (errs[-1] * errs[-1] + (lever * dev) ** 2)
        objective_expr = cost_sq if peak is None else peak + secondary * cost_sq
        options = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 500,
                   "ipopt.tol": 1e-8, "expand": True}
        options.update(ipopt_options or {})
        self.solver = ca.nlpsol("tracking", "ipopt", {"x": w, "p": p, "f": objective_expr, "g": ca.vertcat(*g)},
                                options)
        self.errors = ca.Function("errors", [w], [ca.vertcat(*errs)])
        lim = geometry.steering_limit
        lbw = np.full(self.layout.size, -np.inf)
        ubw = np.full(self.layout.size, np.inf)
        n = intervals
        lbw[3:4 * n:4], ubw[3:4 * n:4] = -lim, lim  # steering angle
        lbw[4 * n:5 * n], ubw[4 * n:5 * n] = -lim, lim  # command
        lbw[5 * n:6 * n], ubw[5 * n:6 * n] = splines.s_min, splines.s_max
        if self.layout.peak:
            lbw[-1] = 0.0
        self.lbw, self.ubw = lbw, ubw

    def initial_guess(self, states: np.ndarray, commands: np.ndarray, foot: np.ndarray) -> np.ndarray:
        """Pack a guess: ``states`` (N, 4) of X_1..X_N, ``commands`` (N,), ``foot`` (N,) of s_I."""
        w = np.concatenate([np.asarray(states, float).reshape(-1), np.asarray(commands, float),
                            np.asarray(foot, float)])
        if self.layout.peak:
            w = np.append(w, 0.0)
        return w

    def solve(self, x0: np.ndarray, previous_command: float, guess: np.ndarray) -> dict:
        """Solve from the state ``x0`` = (x, y, θ, δ); returns the raw solution and its parts."""
        tic = time.perf_counter()
        sol = self.solver(x0=guess, p=np.append(np.asarray(x0, float), previous_command), lbx=self.lbw,
                          ubx=self.ubw, lbg=self._g_lo, ubg=self._g_hi)
        elapsed = time.perf_counter() - tic
        w = np.asarray(sol["x"]).ravel()
        n = self.n
        stats = self.solver.stats()
        return {
            "w": w,
            "states": w[: 4 * n].reshape(n, 4),
            "commands": w[4 * n: 5 * n],
            "foot": w[5 * n: 6 * n],
            "errors": np.asarray(self.errors(w)).ravel(),
            "success": bool(stats["success"]),
            "status": str(stats["return_status"]),
            "iterations": int(stats["iter_count"]),
            "seconds": elapsed,
        }
