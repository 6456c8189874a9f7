"""The field-grade preview law on the field plant: every path, both sides, on the slope and flat,
and the crab start of a second pass; 20 seeds each. Prints Markdown tables and writes
out/field_study.json.

Paths: path 1 (the library's ``path1_rear_field``), path 2, a U-turn (straight 15 m, clothoid
0 → 0.2 1/m over 4 m, arc R 5 m, clothoid back, straight 15 m), S-bends (straight 10, left R 10 for
15 m, right R 8 for 15 m, left R 12 for 12 m, straight 10) and a sinuous row y = 1.5 sin(2πx/25)
over 90 m after a 10 m straight lead-in (started right in the bend, a rear implement meets 0.3 m of
transient even on the ideal plant). The plant is ``path1_rear_field``'s (hydraulic steering, RTK 10 Hz on a 2 m mast, IMU,
grass with patches, 0.1 rad cross slope to the south), flat = the same with no slope. The crab
start begins path 1 in the slope's steady crab with the slip estimate carried over from a previous
pass of the same run's noise (the first pass's last estimate, ``estimation.carry_over``).

Run: python benchmarks/field_study.py [SEEDS] [--paths=path1,u_turn]   (one process; about 10 minutes
for 20 seeds; --paths reruns those and keeps the others' results from out/field_study.json)
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from offset_tracking.estimation import carry_over
from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate

sys.path.insert(0, str(Path(__file__).parent))
from study_paths import SIDES  # noqa: E402  (the study paths' implement sides: rear and front)

PATHS = {
    "path1": None,  # the scenario's own
    "path2": [{"type": "straight", "length": 10.0, "name": "L1"},
              {"type": "arc", "radius": 15.0, "length": 15.0, "direction": "left", "name": "C1"},
              {"type": "arc", "radius": 10.0, "length": 12.0, "direction": "right", "name": "C2"},
              {"type": "straight", "length": 10.0, "name": "L2"},
              {"type": "arc", "radius": 12.0, "length": 15.0, "direction": "left", "name": "C3"},
              {"type": "straight", "length": 10.0, "name": "L3"}],
    "u_turn": [{"type": "straight", "length": 15.0, "name": "L1"},
               {"type": "clothoid", "length": 4.0, "curvature_start": 0.0, "curvature_end": 0.2, "name": "T1"},
               {"type": "arc", "radius": 5.0, "length": 5.0 * (math.pi - 0.8), "direction": "left", "name": "C"},
               {"type": "clothoid", "length": 4.0, "curvature_start": 0.2, "curvature_end": 0.0, "name": "T2"},
               {"type": "straight", "length": 15.0, "name": "L2"}],
    "s_bends": [{"type": "straight", "length": 10.0, "name": "L1"},
                {"type": "arc", "radius": 10.0, "length": 15.0, "direction": "left", "name": "C1"},
                {"type": "arc", "radius": 8.0, "length": 15.0, "direction": "right", "name": "C2"},
                {"type": "arc", "radius": 12.0, "length": 12.0, "direction": "left", "name": "C3"},
                {"type": "straight", "length": 10.0, "name": "L2"}],
    "sinuous": "points",
}
DEGRADED_METRES = 3.0  # |e_I| > 0.1 m, or a saturated command, for longer than this (contiguous) is degraded


def sinuous_file(folder: Path) -> str:
    """The row y = 1.5 sin(2πx/25), 0 ≤ x ≤ 90 m, after a 10 m straight lead-in along its tangent at
    x = 0 (so that a rear implement starts, as on the other paths, before the first bend)."""
    x = np.arange(0.0, 90.0 + 1e-9, 0.25)
    y = 1.5 * np.sin(2 * math.pi * x / 25.0)
    slope = 1.5 * 2 * math.pi / 25.0
    lead = np.arange(-10.0, 0.0, 0.25)[:, None] * np.array([1.0, slope]) / math.hypot(1.0, slope)
    x, y = np.r_[lead[:, 0], x], np.r_[lead[:, 1], y]
    file = folder / "sinuous.csv"
    file.write_text("x,y\n" + "\n".join(f"{float(a)!r},{float(b)!r}" for a, b in zip(x, y)), encoding="utf-8")
    return str(file)


def scenario_for(path: str, side: str, plant: str, folder: Path):
    sc = load_scenario("path1_rear_field")
    changes: dict = {"implement": SIDES[side]}
    if PATHS[path] == "points":
        # noise 0: the points interpolated as they are (a computed row, not a recording)
        changes["path"] = {"start": [0.0, 0.0, 0.0], "segments": None, "points_file": sinuous_file(folder),
                           "noise": 0.0, "named_segments": [{"name": "L1", "start": 0.0, "end": 10.0},
                                                            {"name": "S", "start": 10.0, "end": 1e4}]}
    elif PATHS[path] is not None:
        changes["path"] = {"start": [0.0, 0.0, 0.0], "segments": PATHS[path]}
    if plant == "flat":
        changes["slip"] = {**sc.slip.model_dump(), "slope": 0.0}
    name = f"{path}_{side}_{plant}"
    return sc.with_changes(name=name, **changes)


def longest(mask: np.ndarray, s: np.ndarray) -> float:
    """The longest contiguous stretch (m of the implement's travel) where ``mask`` holds."""
    best, start = 0.0, None
    for i, m in enumerate(mask):
        if m and start is None:
            start = s[i]
        if start is not None and (not m or i == len(mask) - 1):
            best = max(best, s[i] - start)
            start = None
    return best


def measure(sc, seed: int, extra: dict | None = None) -> tuple[dict, dict]:
    sc = sc.with_changes(simulation={**sc.simulation.model_dump(), "seed": seed}, **(extra or {}))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        run = simulate(sc, sc.build_controller(sc.params_for("optimal_preview")))
    m, log = run.metrics, run.log
    segs = [k for k in m if k != "all"]
    after = [k for k in segs if k != segs[0]] or segs
    e, s = np.abs(log["implement_error"]), log["implement_s"]
    degraded = max(longest(e > 0.1, s), longest(log["status"] == "saturated", s)) > DEGRADED_METRES
    per_step = (run.estimates["seconds"] if run.estimates else 0.0) + run.controller_seconds
    row = {"termination": run.termination, "peak": m["all"]["max_abs"],
           "peak_after_first": max(m[k]["max_abs"] for k in after), "median": m["all"]["median_abs"],
           "degraded": bool(degraded), "us_per_step": float(np.median(per_step) * 1e6)}
    return row, run.estimates


def summary(rows: list[dict]) -> dict:
    out = {"runs": len(rows), "reached_end": sum(r["termination"] == "end" for r in rows),
           "lost": sum(r["termination"] == "lost_path" for r in rows), "degraded": sum(r["degraded"] for r in rows)}
    for key in ("peak", "peak_after_first", "median", "us_per_step"):
        values = np.array([r[key] for r in rows])
        out[key] = float(np.median(values))
        out[key + "_worst"] = float(values.max())
    return out


def main(seeds: int = 20, paths: list[str] | None = None) -> None:
    """``paths``: only these (the others' results are kept from out/field_study.json)."""
    store = Path("out/field_study.json")
    results: dict = json.loads(store.read_text(encoding="utf-8")) if paths and store.exists() else {}
    store.parent.mkdir(exist_ok=True)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for path in paths or PATHS:
            for plant in ("slope", "flat"):
                for side in SIDES:
                    sc = scenario_for(path, side, plant, folder)
                    rows, crab = [], []
                    for seed in range(seeds):
                        row, estimates = measure(sc, seed)
                        rows.append(row)
                        if path == "path1":  # the second pass: crab start, the first pass's slip carried over
                            crab.append(measure(sc, seed, {"initial": {"crab": True},
                                                           "estimator": carry_over(estimates)})[0])
                    results[f"{path}/{side}/{plant}"] = summary(rows)
                    if crab:
                        results[f"path1_crab/{side}/{plant}"] = summary(crab)
                    print(f"{path}/{side}/{plant}: {results[f'{path}/{side}/{plant}']}  ({time.perf_counter() - t0:.0f} s)",
                          file=sys.stderr, flush=True)
                    store.write_text(json.dumps(results, indent=1), encoding="utf-8")
    order = [f"{p}/{side}/{plant}" for p in (*PATHS, "path1_crab") for plant in ("slope", "flat") for side in SIDES]
    print(table({k: results[k] for k in order if k in results}, seeds))


def table(results: dict, seeds: int) -> str:
    lines = [f"`optimal_preview` on the field plant, {seeds} seeds (medians over seeds; worst seed in brackets):", "",
             "| path | side | plant | reached end | lost / degraded | peak \\|e_I\\| (m) | peak after the first segment (m) "
             "| median \\|e_I\\| (m) | µs per step |",
             "|---|---|---|---:|---:|---:|---:|---:|---:|"]
    for key, r in results.items():
        path, side, plant = key.split("/")
        lines.append(f"| {path} | {side} | {plant} | {r['reached_end']}/{r['runs']} | {r['lost']} / {r['degraded']} "
                     f"| {r['peak']:.3f} ({r['peak_worst']:.3f}) | {r['peak_after_first']:.3f} "
                     f"({r['peak_after_first_worst']:.3f}) | {r['median']:.4f} ({r['median_worst']:.4f}) "
                     f"| {r['us_per_step']:.0f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    only = [a.split("=", 1)[1].split(",") for a in sys.argv[1:] if a.startswith("--paths=")]
    main(int(args[0]) if args else 20, only[0] if only else None)
