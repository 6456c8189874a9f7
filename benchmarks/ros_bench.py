"""ROS 2 benchmark: the tracking node and the simulated robot as two processes on loopback.

- the closed loop on path1_rear and path1_rear_field lock-stepped through DDS: the implement error's
  peak and median beside the in-process simulation's, and how much faster than real time it runs;
- the pose → command latency with the clock at real time (``ROS_BENCH_SECONDS``, default 30 s):
  odometry published → the command stamped with its time received, in the robot's process.

Prints a table and writes out/ros_bench.json. Needs the ``ros`` extra.
"""

from __future__ import annotations

import json
import os
import platform
import tempfile
import time
from pathlib import Path

from offset_tracking.field.ros_pair import free_domain, run_pair
from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate


def main() -> None:
    seconds = float(os.environ.get("ROS_BENCH_SECONDS", "30"))
    domain = free_domain()
    rows: list[tuple[str, str]] = []
    out: dict = {"machine": f"{platform.machine()}, {os.cpu_count()} cores, CPython {platform.python_version()}"}
    with tempfile.TemporaryDirectory() as tmp:
        for name, node in (("path1_rear", {}), ("path1_rear_field", {"pose_type": "navsatfix",
                                                                      "origin_latitude": 45.76,
                                                                      "origin_longitude": 3.11})):
            ref = simulate(load_scenario(name)).metrics["all"]
            tic = time.perf_counter()
            dds = run_pair(name, Path(tmp), domain=domain, node=node)
            out[name] = {"dds": dds, "in_process": {"max_abs": ref["max_abs"], "median_abs": ref["median_abs"]},
                         "wall_s": time.perf_counter() - tic}
            rows.append((f"{name}: peak / median \\|e_I\\| over DDS, m", f"{dds['max_abs']:.6f} / {dds['median_abs']:.6f}"))
            rows.append((f"{name}: peak / median \\|e_I\\| in process, m", f"{ref['max_abs']:.6f} / {ref['median_abs']:.6f}"))
            rows.append((f"{name}: lock-step speed-up (x real time)", f"{dds['speed_up']:.1f}"))
        real = run_pair("path1_rear", Path(tmp), domain=domain, node={"pose_reliability": "best_effort",
                                                                      "steering_reliability": "best_effort"},
                        robot={"mode": "realtime", "max_time": seconds})
    out["latency"] = real
    rows.append((f"pose -> command latency at 1x, median / p99, ms ({real['latency_samples']} samples)",
                 f"{real['latency_ms_median']:.2f} / {real['latency_ms_p99']:.2f}"))
    width = max(len(k) for k, _ in rows)
    print(f"| {'what':<{width}} | value |\n| {'-' * width} | ---: |")
    for k, v in rows:
        print(f"| {k:<{width}} | {v} |")
    Path("out").mkdir(exist_ok=True)
    Path("out/ros_bench.json").write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
