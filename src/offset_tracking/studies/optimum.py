"""The offline optimum of a scenario: the best steering plan found with the whole path known, solved
in overlapping windows, replayed in the simulator and verified against its prediction.

What it is, precisely. The plan minimises the peak |e_I| over the run (plus a small squared term)
for the scenario's plant as :class:`~offset_tracking.controllers.optimal_control.PlantModel` models it, with
the actuator's rate limit as a hard constraint (the model never relies on the simulator clipping a
command). It is a **best found feasible plan**, not a proven lower bound: IPOPT finds a local
optimum, the windows see a finite stretch of the path ahead, and the model's feasible set is a
subset of what a law can make the plant do (a law may saturate the rate limit, or stop in the dead
band mid-interval). What is guaranteed is that the reported peak is *achieved*: it is the peak of
the plan replayed open loop in the simulator (:class:`~offset_tracking.controllers.CommandReplay`),
and the plan is only marked ``verified`` when that replay reaches the end of the path and equals
the prediction to ``tolerance`` (1e-4 m) at every step. A failed or unverified solve is reported as
such (``verified`` False, ``message`` says why) and has no bound (:attr:`OfflineOptimum.bound` is
NaN): it must never be used as the yardstick. In practice, on every path tried it is no worse than
every causal law (tested on the built-in scenarios and the U-turn, S-bend and long-pass paths).

Windows (linear cost in the path length). The run of N control steps is cut into windows of
``window`` intervals whose starts are ``commit`` intervals apart. Each window's NLP
(:class:`~offset_tracking.controllers.optimal_control.PlanProblem`, the same NLP for every window, built once)
starts from the state the committed plan reaches, with the peak bounded below by the peak already
committed (so it minimises the peak of the whole plan so far, given its past); its first ``commit``
intervals are committed and the rest (``window − commit`` intervals, 10 s by default) is the
look-ahead that lets the plan prepare for what follows. The stitched plan is continuous by
construction (each window starts exactly where the last committed one ended). Cost: N / commit
solves of a fixed size, so time and memory grow linearly with N (measured: ``benchmarks/optimum_bench.py``).
``window ≥ N`` solves one NLP over the whole run.

Foot points. The implement's own foot point s_I at each node is a variable of the NLP; it is kept
forward and continuous (0 ≤ s_(I,k+1) − s_(I,k) ≤ twice the implement's largest displacement in
one step) and within ``foot_margin`` of the guess's foot point, so it cannot jump to another branch
of the path (the failure of the former single-NLP solve on a 5 m-radius U-turn). The guess comes
from the best causal law on the scenario (``warm_laws``; by default the optimal preview law and the
scenario's own law), extended past the end of the path with the model, and then from the previous
window's solution.

Field reference. On a scenario with a realistic plant (dead time, dead band, lag, rate limit,
bias, sideslip, cross-slope), the same plan, with the model of that plant and exact measurements,
is the field reference. In this simulator the plant's effects are deterministic functions of the
state and the commands, except the ground patches (the random seed drives the GNSS, the encoder,
the IMU and the patches): the plan takes the patches' realisation of the scenario's seed
(:meth:`PlantModel.patch_factors`), so on a plant with patches the field reference is that of its
seed (solve one per seed), and without patches it bounds every seed at once; the replay
uses the scenario with exact measurements (:func:`exact_measurements`). The dead band is not
smooth: the plan first solves without it, then fixes for each interval a mode read from that
solution (hold: the target within the band, the angle does not move; move up or down: the target
out of the band for the whole interval) and solves again with the modes, which the plant then
follows exactly.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Literal, Sequence

import numpy as np

from ..controllers import CommandReplay
from ..controllers.optimal_control import (COMPILE_OPTIONS, DEAD_BAND_MARGIN, PathSplines, PlanProblem, PlantModel,
                                           working_point_expression,
                                           building, in_build_folder, plant_interval_function)
from ..geometry.tracker import PathTracker
from ..scenario import Scenario
from ..simulation import RunResult, simulate

__all__ = ["OfflineOptimum", "solve_offline_optimum", "exact_measurements", "best_causal_run",
           "DEFAULT_WARM_LAWS", "REPLAY_TOLERANCE"]

#: Laws tried for the warm start (None: the scenario's own law); the best that reaches the end wins.
DEFAULT_WARM_LAWS: tuple[str | None, ...] = ("optimal_preview", None)
#: m: the replay must equal the prediction to this at every step for the plan to be verified.
REPLAY_TOLERANCE = 1e-4
#: m: the smallest peak scale the squared term is normalised by (see ``_windowed_solve``).
PEAK_SCALE_FLOOR = 1e-3
#: Kind of reference this is (see the module docstring): a plan found and replayed, not a proof.
NATURE = "best found feasible plan (replayed), not a proven lower bound"


@dataclass
class OfflineOptimum:
    """The offline plan of a scenario: the command for each control step, what it predicts, and
    whether its replay in the simulator verified it (see the module docstring for what it is).

    ``peak`` is the replayed max |e_I| (the achieved value); :attr:`bound` is that peak when the
    plan is verified and NaN otherwise: only a verified plan may serve as the reference."""

    commands: np.ndarray
    predicted_errors: np.ndarray
    objective: str
    success: bool
    status: str
    seconds: float
    iterations: int
    verified: bool = False
    message: str = ""
    peak: float = math.nan
    predicted_peak: float = math.nan
    replay_difference: float = math.nan
    replay: RunResult | None = None
    warm_start: str = ""
    warm_peak: float = math.nan
    windows: int = 0
    predicted_foot: np.ndarray = field(default_factory=lambda: np.empty(0))
    nature: str = NATURE

    @property
    def bound(self) -> float:
        """The reference peak (m): the replayed peak of a verified plan, NaN for a failed one."""
        return self.peak if self.verified else math.nan


def exact_measurements(scenario: Scenario) -> Scenario:
    """The scenario with an ideal GNSS and a noise-free encoder: the plant unchanged."""
    return scenario.with_changes(gnss={"preset": "ideal"}, actuator={"encoder_noise": 0.0})


def best_causal_run(scenario: Scenario, laws: Sequence[str | None] = DEFAULT_WARM_LAWS) -> tuple[str, RunResult]:
    """Run each law (None: the scenario's own) and return the one with the smallest peak among
    those that reach the end (else the one that got farthest)."""
    runs = []
    for law in laws:
        params = scenario.controller if law is None else scenario.params_for(law)
        run = simulate(scenario, scenario.build_controller(params))
        runs.append((params.law, run))
    done = [r for r in runs if r[1].termination == "end"]
    if done:
        return min(done, key=lambda r: r[1].metrics["all"]["max_abs"])
    return max(runs, key=lambda r: r[1].log["implement_s"][-1])


class _Guess:
    """States X_1..X_N, targets v_0..v_(N−1) and foot points s_1..s_N of a plan (guess or result)."""

    def __init__(self, states: np.ndarray, targets: np.ndarray, foot: np.ndarray) -> None:
        self.states, self.targets, self.foot = states, targets, foot

    @classmethod
    def from_run(cls, run: RunResult, model: PlantModel, implement, n: int, factors: np.ndarray) -> "_Guess":
        """From a closed-loop run: its states, its commands shifted by the dead time, its foot
        points; past the end of the run, continued with the model (last target held) and the foot
        points projected onto the path's straight extension."""
        log = run.log
        q = model.dead_time_steps
        columns = [log["x"], log["y"], log["heading"], log["steering_actual"] - model.bias]
        if model.hitch is not None:  # a towed implement: its heading is the fifth state
            columns.append(log["implement_heading"])
        states = np.column_stack(columns)[1:]
        start = float(log["steering_actual"][0]) - model.bias  # the dead-time FIFO starts full of it
        targets = np.concatenate([np.full(q, start), log["steering_command"]])[: len(states)]
        foot = log["implement_s"][1:]
        states, targets, foot = states[:n], targets[:n], foot[:n]
        if len(states) < n:
            F = plant_interval_function(model)
            tracker = PathTracker(run.path, math.inf, initial_s=float(foot[-1]))
            x, v = states[-1], float(targets[-1]) if len(targets) else 0.0
            more_x, more_s = [], []
            for k in range(len(states), n):
                x = np.asarray(F(x, v, 0.0, factors[k])).ravel()
                more_x.append(x)
                px, py = working_point_expression(implement, x)
                more_s.append(tracker.project(float(px), float(py)).s)
            states = np.vstack([states, more_x])
            foot = np.concatenate([foot, more_s])
            targets = np.concatenate([targets, np.full(n - len(targets), v)])
        return cls(states, targets, foot)

    def window(self, a: int, b: int) -> "_Guess":
        return _Guess(self.states[a:b].copy(), self.targets[a:b].copy(), self.foot[a:b].copy())


def _modes(model: PlantModel, x0: np.ndarray, plan: _Guess, use_dead_band: bool):
    """Per interval: hold flag and (gap_lo, gap_hi) of v_i − δ_i.

    Without a dead band (or when it is ignored) every interval may move within the rate limit. With
    it, the modes follow the angle profile δ_1..δ_N of ``plan`` (a plan solved without the dead
    band) as a sigma-delta quantiser would: the angle is held until the profile has moved away from
    it by at least the smallest move the dead band allows in one interval, then moved towards it
    (up or down) in that interval. The plan solved with these modes can then follow the profile to
    within one smallest move (a mode read from the profile's own gap would hold it wherever the
    profile drifts slowly, freezing the angle there)."""
    move, rate = model.gap_limits()
    n = len(plan.targets)
    hold = np.zeros(n)
    lo, hi = np.full(n, -rate), np.full(n, rate)
    if use_dead_band and model.dead_band > 0:
        smallest = move * (1.0 - model.lag_factor ** model.substeps)  # change of δ in one interval
        band = model.dead_band - DEAD_BAND_MARGIN
        held = float(x0[3])
        limit = model.steering_limit
        for i, target in enumerate(plan.states[:, 3]):
            change = target - held
            # (a move needs its target a whole gap beyond the angle: not possible next to the limit)
            if abs(change) >= smallest and abs(held + math.copysign(move, change)) <= limit:
                if change > 0:
                    lo[i] = move
                else:
                    hi[i] = -move
                held = float(target)
            else:
                hold[i] = 1.0
                lo[i], hi[i] = -band, band
    return hold, lo, hi


def _windowed_solve(problem: PlanProblem, model: PlantModel, x0: np.ndarray, s0: float, guess: _Guess,
                    hold: np.ndarray, gap_lo: np.ndarray, gap_hi: np.ndarray, mask: np.ndarray, commit: int,
                    foot_margin: float, secondary: float, log: list,
                    remarks: list[str], factors: np.ndarray) -> tuple[_Guess, np.ndarray, list[str]]:
    """Solve the plan window by window (see the module docstring); returns the stitched plan, its
    predicted errors and the problems met (empty when every window solved); ``remarks`` collects
    what does not invalidate the plan (a foot point at its bound restricts the plan, the replay
    still checks it)."""
    n_total, w = len(guess.targets), problem.n
    q = model.dead_time_steps
    plan = _Guess(np.zeros((n_total, model.state_size)), np.zeros(n_total), np.zeros(n_total))
    errors = np.zeros(n_total)
    problems: list[str] = []
    x_a, v_prev, s_a = np.asarray(x0, float), 0.0, float(s0)
    a = 0
    prev = None  # (start, solution) of the previous window, for the overlap of the guess
    while a < n_total:
        b = a + w
        last = b >= n_total
        g = guess.window(a, b)
        if prev is not None:  # the previous window's solution where it overlaps, the guess after it
            pa, sol = prev
            k = pa + w - a  # nodes of overlap
            g.states[:k], g.targets[:k], g.foot[:k] = sol["states"][a - pa:], sol["targets"][a - pa:], sol["foot"][a - pa:]
            g.foot[k:] += sol["foot"][-1] - guess.foot[a + k - 1]  # keep the guess's tail continuous
        t_lo, t_hi = np.full(w, -np.inf), np.full(w, np.inf)
        fixed = np.arange(a, b) < q  # targets of the first q intervals: the dead-time FIFO's initial angle
        t_lo[fixed], t_hi[fixed] = float(x0[3]), float(x0[3])
        m = mask[a:b]
        guess_errors = problem.evaluate(PlanProblem.pack(g.states, g.targets, g.foot, 0.0),
                                        problem.parameters(x_a, v_prev, s_a, 0.0, hold[a:b], m, factors[a:b]))[0]
        peak0 = float(np.max(np.abs(guess_errors) * m, initial=0.0))
        # The squared term, normalised so that it is at most ``secondary`` × the peak (its mean e_I² over
        # the window divided by a peak scale): it settles the errors the peak leaves free without
        # moving the peak by more than that fraction; without a peak it is the objective.
        ds = model.speed * model.period
        weight = secondary / (w * ds * max(peak0, PEAK_SCALE_FLOOR)) if np.any(m) else 1.0
        sol = problem.solve(x_a, v_prev, s_a, PlanProblem.pack(g.states, g.targets, g.foot, peak0), hold[a:b], m,
                            gap_lo[a:b], gap_hi[a:b], g.foot - foot_margin, g.foot + foot_margin, t_lo, t_hi,
                            weight, factors=factors[a:b])
        log.append(sol)
        tag = f"window {len(log)} (steps {a}–{b})"
        if not sol["success"]:
            problems.append(f"{tag}: IPOPT {sol['status']} after {sol['iterations']} iterations")
        elif sol["violation"] > 1e-6:
            problems.append(f"{tag}: constraints violated by {sol['violation']:.2g}")
        if sol["foot_at_bound"]:
            remarks.append(f"{tag}: {sol['foot_at_bound']} foot point(s) at the ±{foot_margin} m bound")
        keep = w if last else commit
        plan.states[a:a + keep] = sol["states"][:keep]
        plan.targets[a:a + keep] = sol["targets"][:keep]
        plan.foot[a:a + keep] = sol["foot"][:keep]
        errors[a:a + keep] = sol["errors"][:keep]
        x_a, v_prev, s_a = sol["states"][keep - 1], float(sol["targets"][keep - 1]), float(sol["foot"][keep - 1])
        prev = (a, sol)
        a += keep
        if not sol["success"]:  # the rest would start from a state no solve vouches for
            problems.append(f"stopped after {tag}: the plan beyond is not solved")
            break
    return plan, errors, problems


def default_windows(model: PlantModel, implement) -> tuple[int, int]:
    """(window, commit) in control steps: a look-ahead of max(20 s, 10 |I_s| / v) past the
    committed part, and a commit as long as the look-ahead. The look-ahead matters for a rear
    implement, whose internal dynamics are unstable with a time constant |I_s| / v: the optimal
    plan starts preparing a curve about 7 |I_s| ahead (the preparation grows as e^(d / |I_s|)), and
    the end of a window, which sees nothing beyond, spoils the last few |I_s| of its plan. Measured
    on the semicircle U-turn, rear: look-ahead 10 s → peak 0.043 m, 20 s → 0.00047 m (the single
    NLP's). A run of at most twice the window is solved as one NLP."""
    lookahead = max(20.0, 10.0 * abs(implement.longitudinal) / model.speed)
    steps = int(math.ceil(lookahead / model.period))
    return 2 * steps, steps


def solve_offline_optimum(scenario: Scenario, objective: Literal["peak", "squared"] = "peak",
                          rate_weight: float = 1e-4, window: int | None = None, commit: int | None = None,
                          warm_laws: Sequence[str | None] = DEFAULT_WARM_LAWS, foot_margin: float = 1.0,
                          tolerance: float = REPLAY_TOLERANCE, max_iterations: int = 1000,
                          ipopt_options: dict | None = None, extra_steps: int = 20,
                          secondary: float = 1e-2, compile: bool | None = None) -> OfflineOptimum:
    """The offline plan of ``scenario`` (see the module docstring): warm start from the best of
    ``warm_laws``, windows of ``window`` control intervals committed ``commit`` at a time, replay in
    the simulator with exact measurements. Always returns; check :attr:`OfflineOptimum.verified`
    (and read ``message``) before using it as a reference.

    ``window`` and ``commit`` default to :func:`default_windows`. ``extra_steps`` control steps
    are planned past the warm run's end (the plan may need a few more steps than the warm run to
    reach the end; the replay must end within the plan). With ``objective="squared"`` the plan
    minimises Σ e_I² Δs + ``rate_weight`` Σ (Δu/T)² Δs instead. ``secondary`` bounds the squared
    term's share of the objective (see ``_windowed_solve``). With ``compile`` the NLP's functions
    are generated as C and compiled (a few seconds, then about twice as fast; without a working C
    compiler it warns and falls back); by default only when the run needs windows (measured on the
    459 m pass: 59 s interpreted, 24–32 s compiled; on path 1: 2–3 s interpreted, 4–7 compiled)."""
    tic = time.perf_counter()
    exact = exact_measurements(scenario)
    model = PlantModel.from_scenario(exact)
    implement = exact.implement
    warm_law, warm = best_causal_run(exact, warm_laws)
    n = len(warm.log["t"]) - 1 + extra_steps
    if window is None:
        window, commit = default_windows(model, implement)
        if n <= 2 * window:  # short enough for one NLP (the windows would cost more)
            window = n
    commit = commit or window // 2
    if n <= window:
        window, commit = n, n
    else:
        commit = min(commit, window)
        n = window + commit * math.ceil((n - window) / commit)
    path = warm.path
    reach = abs(implement.longitudinal) + abs(implement.lateral) + 10.0
    splines = PathSplines(path, -reach, path.length + model.speed * model.period * (n + 10) + reach)
    options = {"ipopt.max_iter": max_iterations, **(ipopt_options or {})}
    problem = None
    if compile or (compile is None and window < n):
        try:
            with building():
                problem = PlanProblem(splines, model, implement, window, rate_weight=rate_weight,
                                      ipopt_options=in_build_folder({**options, **COMPILE_OPTIONS}))
        except RuntimeError as exc:  # no C compiler, or it failed: the interpreted functions
            warnings.warn(f"offline optimum: compiling the problem failed, using interpreted functions ({exc})",
                          RuntimeWarning, stacklevel=2)
    if problem is None:
        problem = PlanProblem(splines, model, implement, window, rate_weight=rate_weight, ipopt_options=options)
    factors = model.patch_factors(n)  # the ground patches of this seed (ones without them)
    guess = _Guess.from_run(warm, model, implement, n, factors)
    x0 = np.array([warm.log["x"][0], warm.log["y"][0], warm.log["heading"][0],
                   warm.log["steering_actual"][0] - model.bias])  # the start's angle (a crab start's too)
    if model.hitch is not None:  # a towed implement's heading at the start
        x0 = np.append(x0, warm.log["implement_heading"][0])
    s0 = float(warm.log["implement_s"][0])
    # e_I counts in the peak where the implement is on the path (the replay ends at its end)
    mask = (guess.foot < path.length + 1.0).astype(float) if objective == "peak" else np.zeros(n)
    solves: list[dict] = []
    remarks: list[str] = []
    hold, lo, hi = _modes(model, x0, guess, use_dead_band=False)
    plan, errors, problems = _windowed_solve(problem, model, x0, s0, guess, hold, lo, hi, mask, commit,
                                             foot_margin, secondary, solves, remarks, factors)
    if model.dead_band > 0 and not any("IPOPT" in p for p in problems):
        # second pass: the dead band's modes from the first plan's angle profile (which the plant then
        # follows exactly)
        hold, lo, hi = _modes(model, x0, plan, use_dead_band=True)
        plan, errors, problems = _windowed_solve(problem, model, x0, s0, plan, hold, lo, hi, mask, commit,
                                                 foot_margin, secondary, solves, remarks, factors)
    q = model.dead_time_steps
    commands = np.concatenate([plan.targets[q:], np.full(q, plan.targets[-1])])
    status = "; ".join(sorted({s["status"] for s in solves}))
    result = OfflineOptimum(commands, errors, objective, not any("IPOPT" in p for p in problems), status,
                            time.perf_counter() - tic, sum(s["iterations"] for s in solves),
                            warm_start=warm_law, warm_peak=warm.metrics["all"]["max_abs"], windows=len(solves),
                            predicted_foot=plan.foot,
                            predicted_peak=float(np.max(np.abs(errors) * np.maximum(mask, objective != "peak"))))
    _verify(result, exact, problems, tolerance)
    if remarks:
        result.message += " (" + "; ".join(remarks) + ")"
    result.seconds = time.perf_counter() - tic
    return result


def _verify(result: OfflineOptimum, scenario: Scenario, problems: list[str], tolerance: float) -> None:
    """Replay the plan in the simulator and compare; set ``verified``, ``peak``, ``message``."""
    replay = simulate(scenario, CommandReplay(result.commands, scenario.simulation.control_period,
                                              scenario.vehicle, scenario.implement, name="offline_optimum"))
    result.replay = replay
    result.peak = float(replay.metrics["all"]["max_abs"])
    steps = len(replay.log["t"]) - 1
    issues = list(problems)
    if replay.termination != "end":
        issues.append(f"replay ended by {replay.termination} at s_I = {replay.log['implement_s'][-1]:.2f} m")
    if steps > len(result.predicted_errors):
        issues.append(f"replay needs {steps} steps, the plan has {len(result.predicted_errors)}")
    else:
        diff = np.abs(replay.log["implement_error"][1:] - result.predicted_errors[:steps])
        result.replay_difference = float(np.max(diff, initial=0.0))
        if not result.replay_difference <= tolerance:
            k = int(np.argmax(diff))
            issues.append(f"replay differs from the prediction by {result.replay_difference:.3g} m "
                          f"(> {tolerance:g} m) at step {k + 1}, s_I = {replay.log['implement_s'][k + 1]:.2f} m")
    if result.peak > result.warm_peak:  # a causal run is a feasible plan: never report worse than it
        issues.append(f"the plan's peak {result.peak:.3g} m is worse than its warm start's "
                      f"({result.warm_start}: {result.warm_peak:.3g} m); windows too short?")
    result.verified = not issues and result.success
    result.message = ("verified: replay equals prediction to "
                      f"{result.replay_difference:.1e} m" if result.verified else "; ".join(issues))
