"""The NMPC's solve time per control step, and its accuracy, on the study paths (ideal plant).

For each path and implement side: peak and median |e_I|, statuses, and the solve time of each step
(wall clock and the solving thread's CPU time) as median / p99 / max, the first step (which builds
the problem, and compiles it) apart. Prints a Markdown table and writes out/nmpc_bench.json.

    python benchmarks/nmpc_bench.py                        # the default NMPC (fatrop, compiled)
    python benchmarks/nmpc_bench.py --solver ipopt --no-compile --paths path1,sbends

Run it alone on the machine: the wall-clock figures include whatever else the cores are doing (the
load average is printed beside them); the CPU figures do not.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from study_paths import NAMES, study_scenario  # noqa: E402

from offset_tracking.controllers import NMPC, NMPCParams  # noqa: E402
from offset_tracking.simulation import simulate  # noqa: E402


def _stats(values_s) -> tuple[float, float, float]:
    ms = np.asarray(values_s, float) * 1e3
    return float(np.median(ms)), float(np.percentile(ms, 99)), float(np.max(ms))


def run_case(name: str, side: str, params: NMPCParams) -> dict:
    sc = study_scenario(name, side)
    nmpc = NMPC(params, sc.vehicle, sc.implement, sc.actuator.ideal_timing())
    load = os.getloadavg()[0]
    tic = time.perf_counter()
    run = simulate(sc, nmpc)
    wall = time.perf_counter() - tic
    m = run.metrics["all"]
    return {
        "path": name, "side": side, "termination": run.termination, "statuses": run.statuses,
        "peak": m["max_abs"], "median": m["median_abs"], "steps": len(run.log["t"]),
        "first_call_s": float(run.controller_seconds[0]), "build_s": nmpc.build_seconds, "compiled": nmpc.compiled,
        "solve_wall_ms": _stats(nmpc.solve_seconds[1:]), "solve_cpu_ms": _stats(nmpc.solve_cpu_seconds[1:]),
        "step_wall_ms": _stats(run.controller_seconds[1:]), "run_s": wall, "load": load,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", default=",".join(n for n in NAMES if n != "longpass"))
    ap.add_argument("--sides", default="rear,front")
    ap.add_argument("--solver", default="fatrop", choices=["fatrop", "ipopt"])
    ap.add_argument("--no-compile", action="store_true")
    ap.add_argument("--budget", type=float, default=0.04, help="s of wall time per solve")
    ap.add_argument("--out", default="out/nmpc_bench.json")
    args = ap.parse_args()
    params = NMPCParams(solver=args.solver, compile=not args.no_compile, time_budget=args.budget)
    rows = []
    print(f"NMPC: solver {params.solver}, compiled {params.compile}, horizon {params.horizon_time} s in "
          f"{params.step} s steps, budget {params.time_budget * 1e3:.0f} ms; {os.cpu_count()} cores\n")
    print("| path | side | peak \\|e_I\\| (m) | median \\|e_I\\| (m) | statuses | solve wall ms med / p99 / max | "
          "solve CPU ms med / p99 / max | build s | load |")
    print("|---|---|---:|---:|---|---:|---:|---:|---:|")
    for name in args.paths.split(","):
        for side in args.sides.split(","):
            r = run_case(name, side, params)
            rows.append(r)
            st = ", ".join(f"{k} {v}" for k, v in sorted(r["statuses"].items()))
            w, c = r["solve_wall_ms"], r["solve_cpu_ms"]
            print(f"| {name} | {side} | {r['peak']:.4f} | {r['median']:.5f} | {st} | "
                  f"{w[0]:.1f} / {w[1]:.1f} / {w[2]:.1f} | {c[0]:.1f} / {c[1]:.1f} / {c[2]:.1f} | "
                  f"{r['build_s']:.1f} | {r['load']:.1f} |", flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"params": params.model_dump(), "rows": rows}, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()
