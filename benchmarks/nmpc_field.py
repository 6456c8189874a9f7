"""The NMPC with the estimator's disturbance model beside the field-grade ``optimal_preview``, on
the field plant: ``path1_rear_field`` and its crab start ``path1_rear_field_crab`` (the library's
scenarios), rear implement and the front variant of ``benchmarks/field_study.py`` (I_s = +2 m,
I_y = −0.5 m), SEEDS seeds each. Prints a Markdown table (medians over seeds, worst seed in
brackets) and the NMPC's solve time per step over all its runs (CPU and wall, median / p99 / max),
and writes out/nmpc_field.json.

Run: python benchmarks/nmpc_field.py [SEEDS] [--scenarios=a,b] [--laws=nmpc]   (one process; the NMPC
takes 10–15 s per run: about 15 minutes for 20 seeds)
"""

from __future__ import annotations

import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from field_study import DEGRADED_METRES, SIDES, longest

from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate

SCENARIOS = ("path1_rear_field", "path1_rear_field_crab")
LAWS = ("nmpc", "optimal_preview")


def measure(name: str, side: str, law: str, seed: int) -> tuple[dict, dict]:
    """One run: its row of metrics and (for the NMPC) its solve times."""
    sc = load_scenario(name)
    sc = sc.with_changes(implement=SIDES[side], simulation={**sc.simulation.model_dump(), "seed": seed})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        controller = sc.build_controller(sc.params_for(law))
        run = simulate(sc, controller)
    m, log = run.metrics, run.log
    e, s = np.abs(log["implement_error"]), log["implement_s"]
    degraded = max(longest(e > 0.1, s), longest(log["status"] == "saturated", s)) > DEGRADED_METRES
    row = {"termination": run.termination, "peak": m["all"]["max_abs"],
           "peak_after_first": max(m[k]["max_abs"] for k in ("C1", "C2", "L2")),
           "median": m["all"]["median_abs"], "degraded": bool(degraded),
           "not_ok": {k: int(v) for k, v in run.statuses.items() if k != "ok"}}
    times = {}
    if law == "nmpc":
        times = {"cpu": list(controller.solve_cpu_seconds), "wall": list(controller.solve_seconds)}
    return row, times


def summary(rows: list[dict]) -> dict:
    out = {"runs": len(rows), "lost": sum(r["termination"] == "lost_path" for r in rows),
           "degraded": sum(r["degraded"] for r in rows), "not_ok": {}}
    for r in rows:
        for k, v in r["not_ok"].items():
            out["not_ok"][k] = out["not_ok"].get(k, 0) + v
    for key in ("peak", "peak_after_first", "median"):
        values = np.array([r[key] for r in rows])
        out[key], out[key + "_worst"] = float(np.median(values)), float(values.max())
    return out


def table(results: dict, seeds: int) -> str:
    lines = [f"Field plant, {seeds} seeds (medians over seeds; worst seed in brackets):", "",
             "| scenario | side | law | lost / degraded | peak \\|e_I\\| (m) | peak C1, C2, L2 (m) "
             "| median \\|e_I\\| (m) | steps not ok (all seeds) |",
             "|---|---|---|---:|---:|---:|---:|---:|"]
    for key, r in results.items():
        if key == "solve_ms":
            continue
        name, side, law = key.split("/")
        lines.append(f"| {name} | {side} | {law} | {r['lost']} / {r['degraded']} "
                     f"| {r['peak']:.3f} ({r['peak_worst']:.3f}) | {r['peak_after_first']:.3f} "
                     f"({r['peak_after_first_worst']:.3f}) | {r['median']:.4f} ({r['median_worst']:.4f}) "
                     f"| {', '.join(f'{k} {v}' for k, v in sorted(r['not_ok'].items())) or '—'} |")
    t = results.get("solve_ms")
    if t:
        lines += ["", f"NMPC solve per step over {t['steps']} steps (ms, median / p99 / max): "
                      f"CPU {t['cpu'][0]:.1f} / {t['cpu'][1]:.1f} / {t['cpu'][2]:.1f}, "
                      f"wall {t['wall'][0]:.1f} / {t['wall'][1]:.1f} / {t['wall'][2]:.1f}"]
    return "\n".join(lines)


def main(seeds: int = 10, scenarios: tuple[str, ...] = SCENARIOS, laws: tuple[str, ...] = LAWS) -> None:
    store = Path("out/nmpc_field.json")
    store.parent.mkdir(exist_ok=True)
    results: dict = {}
    cpu: list[float] = []
    wall: list[float] = []
    t0 = time.perf_counter()
    for name in scenarios:
        for side in SIDES:
            for law in laws:
                rows = []
                for seed in range(seeds):
                    row, times = measure(name, side, law, seed)
                    rows.append(row)
                    cpu += times.get("cpu", [])
                    wall += times.get("wall", [])
                key = f"{name}/{side}/{law}"
                results[key] = summary(rows)
                if cpu:
                    results["solve_ms"] = {"steps": len(cpu),
                                           **{k: [float(np.median(v)) * 1e3, float(np.percentile(v, 99)) * 1e3,
                                                  float(np.max(v)) * 1e3] for k, v in (("cpu", cpu), ("wall", wall))}}
                print(f"{key}: {results[key]}  ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
                store.write_text(json.dumps(results, indent=1), encoding="utf-8")
    print(table(results, seeds))


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    options = dict(a[2:].split("=", 1) for a in sys.argv[1:] if a.startswith("--") and "=" in a)
    main(int(args[0]) if args else 10, tuple(options["scenarios"].split(",")) if "scenarios" in options else SCENARIOS,
         tuple(options["laws"].split(",")) if "laws" in options else LAWS)
