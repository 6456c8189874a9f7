"""Speed of the inner loop: every steering law, the projection, and a whole closed-loop run.

Prints a table and writes it as JSON to out/bench.json. Each timing is the median over repeats of
a batch of calls on the observations of a real demo run (path 1, rear implement), so branches and
inputs are those of practice. Run with ``make bench``.
"""

from __future__ import annotations

import json
import platform
import statistics
import time
from pathlib import Path

from offset_tracking.controllers import LAWS, Observation
from offset_tracking.path import PathTracker
from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate


def _per_call(fn, items, repeats=7):
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for it in items:
            fn(it)
        samples.append((time.perf_counter() - t0) / len(items))
    return statistics.median(samples) * 1e6


def main() -> None:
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
    rows = {}
    for law in LAWS:
        ctrl = scenario.build_controller(scenario.params_for(law))
        # the NMPC costs milliseconds: time it on the first 200 steps, once
        items = observations[:200] if law == "nmpc" else observations
        ctrl.compute(items[0])  # builds what a law builds on its first call
        rows[f"{law}, compute() (µs/call)"] = _per_call(ctrl.compute, items, repeats=1 if law == "nmpc" else 7)
    reference = rows["optimal_predictive, compute() (µs/call)"]
    points = list(zip(log["x"], log["y"], log["heading"], strict=True))

    def project_all(_):
        tracker = PathTracker(path, initial_s=log["s"][0])
        for x, y, th in points:
            tracker.project(x, y, th)

    rows["projection, PathTracker.project() (µs/call)"] = _per_call(project_all, [None], repeats=5) / len(points)
    rows["curvature lookup, Path.curvature() (µs/call)"] = _per_call(path.curvature, list(log["s"]))
    t0 = time.perf_counter()
    for _ in range(3):
        simulate(scenario)
    wall = (time.perf_counter() - t0) / 3
    rows["closed-loop run of path 1, rear (s wall)"] = wall
    rows["simulated metres per wall second"] = path.length / wall
    for key in [k for k in rows if k.endswith("compute() (µs/call)")]:
        rows[key.replace("compute() (µs/call)", "cost / optimal_predictive")] = rows[key] / reference
    rows["projection cost / optimal_predictive"] = rows["projection, PathTracker.project() (µs/call)"] / reference
    width = max(map(len, rows))
    print(f"machine: {platform.machine()}, {platform.python_implementation()} {platform.python_version()}")
    for key, value in rows.items():
        print(f"{key:<{width}}  {value:10.2f}")
    out = Path("out")
    out.mkdir(exist_ok=True)
    (out / "bench.json").write_text(json.dumps({"machine": platform.platform(), "python": platform.python_version(),
                                                "results": rows}, indent=2), encoding="utf-8")
    print("wrote out/bench.json")


if __name__ == "__main__":
    main()
