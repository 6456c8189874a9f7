"""A lower bound on the aligned start's peak |e_I| on a slope (docs/field.md, "The heading off the
crab"): the least peak any command sequence reaches on the linear model of the deviation from the
slope's steady crab, the slip known from the first step.

The robot starts on a straight across the slope, aligned with it and with the working point on the
path, steering straight; the steady crab it must reach has θ̃* = −β_R, δ* = β_R − β_F and the rear
axle shifted so that the working point stays on the path (y* = −I_s θ̃*). The deviation's model is
the preview law's own (``controllers.preview._model``: the lateral offset, the heading, the lag's
angle and the last command, in steps of v T along the path), with the dead time as a pipeline of
commands already sent (straight ahead); the commands are bounded by the rate limit and the
steering limit. A linear program (SciPy's HiGHS) minimises the largest |e_I| over the steps; the
least peak alone lets the plan hold the error near it for the whole horizon, so the bound is also
given for a plan that must be back within 5 mm of the path after a given time. A short horizon
lets the plan put the turn off past its end (12 s: 0.081 m against 20 s's 0.090 m); 20 s is the
long-horizon value (30 s: 0.0905 m). It bounds the
linear model: replayed open loop on the noise-free plant, the plans' commands peak within a few
millimetres of it over the first seconds (docs/field.md).

Run: python benchmarks/start_bound.py [SCENARIO] [SECONDS]   (default path1_rear_field, 20 s; ~1 s)
"""

from __future__ import annotations

import math
import sys

import numpy as np
from scipy.linalg import toeplitz
from scipy.optimize import linprog

from offset_tracking.controllers.preview import _model
from offset_tracking.plant.slip import GRAVITY
from offset_tracking.scenario import load_scenario


def start_bound(name: str = "path1_rear_field", seconds: float = 20.0, scale: float = 1.0,
                settle: float | None = None, tolerance: float = 0.005) -> dict:
    """The least peak |e_I| (m) of the aligned start of ``name`` on its slope, with the slip's gains
    times ``scale`` (the ground patches move them by about ±10 %), and the plan's e_I over time;
    with ``settle`` (s), the plan must also be within ``tolerance`` (m) of the path from then on."""
    sc = load_scenario(name)
    act, veh, imp, slip = sc.actuator, sc.vehicle, sc.implement, sc.slip
    v, period = sc.simulation.speed, sc.simulation.control_period
    step = v * period
    pull = GRAVITY * math.sin(slip.slope) * math.sin(slip.downhill - sc.path.start[2])  # lateral acceleration
    beta_r, beta_f = scale * slip.rear_gain * pull, scale * slip.front_gain * pull
    A, B, _, C = _model(veh.wheelbase, imp, v, act.time_constant, step)
    theta_star, delta_star = -beta_r, beta_r - beta_f
    # the deviation from the crab at the start: x − x*, with x = (y, θ̃, δ, u) = (0, 0, 0, 0)
    x0 = np.array([imp.longitudinal * theta_star, -theta_star, -delta_star, -delta_star])
    dead = int(round(act.dead_time / period))
    n = int(round(seconds / period))
    # e_k = C A^k x0 + Σ_j C A^(k−1−j) B Δu_j, with Δu_j = 0 while the pipeline empties (j < dead)
    powers = [np.eye(4)]
    for _ in range(n + 1):
        powers.append(A @ powers[-1])
    free = np.array([C @ powers[k] @ x0 for k in range(1, n + 1)])
    response = np.array([C @ powers[i] @ B for i in range(n - dead)])  # a unit Δu, i steps later
    # e_k against the planned Δu_i (applied at step dead + i): lower triangular Toeplitz, zero on
    # the first ``dead`` diagonals
    rows = toeplitz(np.r_[np.zeros(dead), response], np.zeros(n))
    # variables: Δu_0..Δu_(n−1), the peak t; |e_k| ≤ t, |Δu| ≤ rate T, |u| ≤ limit
    cum = np.tril(np.ones((n, n)))
    u0 = 0.0  # the command sent at the start: straight ahead
    a_ub = np.block([[rows, -np.ones((n, 1))], [-rows, -np.ones((n, 1))],
                     [cum, np.zeros((n, 1))], [-cum, np.zeros((n, 1))]])
    b_ub = np.concatenate([-free, free, np.full(n, veh.steering_limit - u0), np.full(n, veh.steering_limit + u0)])
    if settle is not None:  # |e_k| ≤ tolerance for k T ≥ settle
        late = np.flatnonzero(np.arange(1, n + 1) * period >= settle)
        a_ub = np.vstack([a_ub, np.c_[rows[late], np.zeros(len(late))], np.c_[-rows[late], np.zeros(len(late))]])
        b_ub = np.concatenate([b_ub, tolerance - free[late], tolerance + free[late]])
    du = act.rate_limit * period
    res = linprog(np.r_[np.zeros(n), 1.0], A_ub=a_ub, b_ub=b_ub, bounds=[(-du, du)] * n + [(0.0, None)],
                  method="highs")
    if res.status != 0:
        raise RuntimeError(f"the linear program did not solve: {res.message}")
    e = rows @ res.x[:n] + free
    commands = u0 + np.cumsum(res.x[:n])  # rad, the command sent at each control step
    return {"peak": float(res.x[-1]), "beta_r": beta_r, "beta_f": beta_f, "e": e, "period": period,
            "commands": commands}


def main(argv: list[str]) -> None:
    name = argv[0] if argv else "path1_rear_field"
    seconds = float(argv[1]) if len(argv) > 1 else 20.0
    for scale in (0.9, 1.0, 1.1):
        out = start_bound(name, seconds, scale)
        print(f"{name}, slip gains × {scale:.1f} (β_R {out['beta_r']:+.4f}, β_F {out['beta_f']:+.4f} rad): "
              f"least start peak {out['peak']:.4f} m")
    for settle in (10.0, 7.0, 5.0, 4.0):
        out = start_bound(name, seconds, 1.0, settle)
        print(f"  within 5 mm of the path from {settle:.0f} s on: least start peak {out['peak']:.4f} m")


if __name__ == "__main__":
    main(sys.argv[1:])
