"""The benchmark suite: cost per control step of every law and of the projection, closed-loop
throughput for one run and for a batch, memory per run, and the accuracy of the paper's law beside
the preview law, all measured in one run so the ratios hold on a noisy machine.

Prints one table and writes it as JSON (out/bench.json). ``make bench``; BENCH_BATCH sets the
batch size (default 1000 runs of path 1), BENCH_WORKERS the processes (default 2).
"""

from __future__ import annotations

import json
import os
import platform
import time
import tracemalloc
from pathlib import Path

import numpy as np

from offset_tracking.controllers import LAWS, Observation, PreviewParams
from offset_tracking.studies.monte_carlo import monte_carlo
from offset_tracking.geometry import PathTracker
from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate


def _calls(fn, items, repeats: int) -> np.ndarray:
    """Wall time (µs) of each call, over ``repeats`` passes (the first pass warms up and is dropped)."""
    out = []
    for r in range(repeats + 1):
        for it in items:
            t0 = time.perf_counter_ns()
            fn(it)
            if r:
                out.append(time.perf_counter_ns() - t0)
    return np.array(out) / 1e3


def main() -> None:
    batch = int(os.environ.get("BENCH_BATCH", "1000"))
    workers = int(os.environ.get("BENCH_WORKERS", "2"))
    scenario = load_scenario("path1_rear")
    run = simulate(scenario)
    path, log = run.path, run.log
    observations = [
        Observation(log["lateral_error"][i], log["heading_error"][i], path.curvature(log["s"][i]),
                    log["implement_error"][i], log["steering_actual"][i], 1.0, log["s"][i],
                    curvature_ahead=lambda d, s=log["s"][i]: path.curvature(s + d), time=log["t"][i],
                    position_x=log["x"][i], position_y=log["y"][i], heading=log["heading"][i],
                    implement_s=log["implement_s"][i], path=path)
        for i in range(len(log["t"]))
    ]
    rows: list[tuple[str, float, float, str]] = []  # (what, value, ratio to its reference, unit)
    step_cost = {}
    for law in LAWS:
        ctrl = scenario.build_controller(scenario.params_for(law))
        items = observations[:200] if law == "nmpc" else observations
        ctrl.compute(items[0])
        t = _calls(ctrl.compute, items, repeats=1 if law == "nmpc" else 5)
        step_cost[law] = (float(np.median(t)), float(np.percentile(t, 99)))
    ref = step_cost["optimal_predictive"][0]
    for law, (med, p99) in step_cost.items():
        rows.append((f"{law}: µs per step, median (p99 {p99:.1f})", med, med / ref, "× optimal_predictive"))
    points = list(zip(log["x"], log["y"], log["heading"], strict=True))
    tracker = PathTracker(path, initial_s=log["s"][0])
    t = []
    for _ in range(5):
        tracker.reset(log["s"][0])
        for x, y, th in points:
            t0 = time.perf_counter_ns()
            tracker.project(x, y, th)
            t.append(time.perf_counter_ns() - t0)
    t = np.array(t) / 1e3
    rows.append((f"projection: µs per call, median (p99 {np.percentile(t, 99):.1f})", float(np.median(t)),
                 float(np.median(t)) / ref, "× optimal_predictive"))
    t0 = time.perf_counter()
    for _ in range(3):
        simulate(scenario)
    single = (time.perf_counter() - t0) / 3
    rows.append(("one closed-loop run of path 1 (s)", single, 1.0, "reference"))
    rows.append(("simulated m per wall s, one run", path.length / single, 1.0, "reference"))
    t0 = time.perf_counter()
    mc = monte_carlo(scenario, ["optimal_predictive"], runs=batch, workers=workers)
    wall = time.perf_counter() - t0
    assert all(r["termination"] == "end" for r in mc.runs)
    rows.append((f"batch of {batch} runs of path 1, {workers} processes (s)", wall, wall / (batch * single),
                 "× (batch × one run)"))
    rows.append(("simulated m per wall s, batch", batch * path.length / wall, (batch * path.length / wall) / (
        path.length / single), "× one run"))
    tracemalloc.start()
    simulate(scenario)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rows.append(("memory per run, peak (MiB)", peak / 2**20, 1.0, "tracemalloc"))
    for name in ("path1_rear", "path1_front"):
        sc = load_scenario(name)
        paper = simulate(sc).metrics["all"]["max_abs"]
        preview = simulate(sc, sc.build_controller(PreviewParams())).metrics["all"]["max_abs"]
        rows.append((f"{name}: max |e_I| optimal_preview (m)", preview, preview / paper, "× optimal_predictive"))
        rows.append((f"{name}: max |e_I| optimal_predictive (m)", paper, 1.0, "reference"))
    width = max(len(r[0]) for r in rows)
    machine = f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_implementation()} {platform.python_version()}"
    print(f"machine: {machine}")
    print(f"{'what':<{width}}  {'value':>10}  {'ratio':>8}  to")
    for what, value, ratio, unit in rows:
        print(f"{what:<{width}}  {value:10.3f}  {ratio:8.3f}  {unit}")
    Path("out").mkdir(exist_ok=True)
    Path("out/bench.json").write_text(json.dumps({
        "machine": machine, "platform": platform.platform(),
        "rows": [{"what": w, "value": v, "ratio": r, "to": u} for w, v, r, u in rows]}, indent=2), encoding="utf-8")
    print("wrote out/bench.json")


if __name__ == "__main__":
    main()
