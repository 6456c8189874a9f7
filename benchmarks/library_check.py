"""Check the built-in scenario library (docs/scenarios.md): geometry, and which laws drive it.

For every library scenario (benchmarks/make_library_data.py):

1. geometry: length, smallest radius, and the steady steering angle that keeps the implement on
   the path on its tightest curve, against the steering limit;
2. ideal plant: optimal_predictive, optimal_preview, lateral_servoing, pure_pursuit_offset (their
   parameters for this implement: the scenario's, else the law's defaults): termination, peak and
   median |e_I|;
3. field plant: the [actuator], [gnss] and [slip] sections of path1_rear_field (hydraulic steering,
   RTK GNSS 10 Hz, grass on a 0.1 rad cross-slope falling south), seeds 0-2, optimal_predictive,
   optimal_preview and, for reference, the paper's law with the sideslip observer
   (optimal_predictive_slip, Table 1 gains).

Runs one simulation at a time (no process pool). Prints Markdown tables and writes
out/library_check.json. Run from the repository root:

    python benchmarks/library_check.py            # everything (about 2.5 minutes, one process)
    python benchmarks/library_check.py --only uturn_rear,s_bends_front --no-field
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from make_library_data import SCENARIOS, library_names  # noqa: E402

from offset_tracking.scenario import Scenario, load_scenario, plant_sections  # noqa: E402
from offset_tracking.simulation import simulate  # noqa: E402

IDEAL_LAWS = ["optimal_predictive", "optimal_preview", "lateral_servoing", "pure_pursuit_offset"]
FIELD_LAWS = ["optimal_predictive", "optimal_preview", "optimal_predictive_slip"]
SEEDS = [0, 1, 2]


def load(name: str) -> Scenario:
    """A library scenario, read from its file (so that a points_file resolves beside it)."""
    return load_scenario(SCENARIOS / f"{name}.toml")


def field_sections() -> dict:
    """The realistic plant of path1_rear_field: every field of its three sections, so that they
    replace the ideal scenario's (its explicit time_constant / rate_limit included): the
    scorecard's ``field_slope`` plant."""
    return plant_sections("field_slope")


def steady_steering(sc: Scenario, curvature: float) -> float:
    """Steering angle (rad) of steady turning with the implement on a circle of this curvature
    (left-positive): the rear axle turns about a centre at distance ρ (left-positive) with
    I_s² + (ρ − I_y)² = R², taking the centre on the same side of the implement as of the path;
    NaN when |c I_s| ≥ 1 (the implement cannot be on the circle)."""
    i_s, i_y = sc.implement.longitudinal, sc.implement.lateral
    if abs(curvature) < 1e-12:
        return 0.0
    radius = 1.0 / abs(curvature)
    if radius <= abs(i_s):
        return math.nan
    side = 1.0 if curvature > 0 else -1.0
    rho = i_y + side * math.sqrt(radius * radius - i_s * i_s)
    return math.atan(sc.vehicle.wheelbase / rho) if abs(rho) > 1e-12 else math.copysign(math.pi / 2, side)


def geometry(name: str) -> dict:
    sc = load(name)
    path = sc.build_path()
    s = np.linspace(0.0, path.length, int(path.length / 0.02) + 1)
    c = path.curvature_array(s)
    deltas = np.array([steady_steering(sc, k) for k in (c.max(), c.min())])
    return {"length": path.length, "min_radius": 1.0 / max(np.abs(c).max(), 1e-12),
            "max_c_is": float(np.abs(c).max() * abs(sc.implement.longitudinal)),
            "steady_delta": float(np.nanmax(np.abs(deltas))) if np.all(np.isfinite(deltas)) else math.nan,
            "limit": sc.vehicle.steering_limit, "segments": [g.name for g in path.segments]}


def run(sc: Scenario, law: str) -> dict:
    tic = time.perf_counter()
    r = simulate(sc, sc.build_controller(sc.params_for(law)))
    m = r.metrics["all"]
    steer = np.abs(r.log["steering_actual"])
    return {"termination": r.termination, "max_abs": m["max_abs"], "median_abs": m["median_abs"],
            "rms": m["rms"], "max_steering": float(steer.max()) if steer.size else math.nan,
            "saturated": float(np.mean(steer >= sc.vehicle.steering_limit - 1e-6)) if steer.size else math.nan,
            "segments": {k: v["max_abs"] for k, v in r.metrics.items() if k != "all"},
            "seconds": time.perf_counter() - tic}


def _cell(res: dict) -> str:
    text = f"{res['max_abs']:.3f} / {res['median_abs']:.3f}"
    return text if res["termination"] == "end" else f"**{res['termination']}** ({text})"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", help="comma-separated scenario names (default: the whole library)")
    ap.add_argument("--no-field", action="store_true", help="skip the field-plant runs")
    ap.add_argument("--out", default="out/library_check.json")
    args = ap.parse_args(argv)
    names = args.only.split(",") if args.only else library_names()
    out: dict = {"geometry": {}, "ideal": {}, "field": {}}

    print("## Geometry\n")
    print("| scenario | length (m) | min radius (m) | max \\|c I_s\\| | steady δ on the tightest curve (rad) | margin to δ_max (rad) |")
    print("|---|---:|---:|---:|---:|---:|")
    for name in names:
        g = out["geometry"][name] = geometry(name)
        print(f"| {name} | {g['length']:.2f} | {g['min_radius']:.2f} | {g['max_c_is']:.2f} | "
              f"{g['steady_delta']:.3f} | {g['limit'] - g['steady_delta']:.3f} |")

    print("\n## Ideal plant: peak / median |e_I| (m)\n")
    print("| scenario | " + " | ".join(IDEAL_LAWS) + " |")
    print("|---|" + "---:|" * len(IDEAL_LAWS))
    for name in names:
        sc = load(name)
        row = out["ideal"][name] = {law: run(sc, law) for law in IDEAL_LAWS}
        print(f"| {name} | " + " | ".join(_cell(row[law]) for law in IDEAL_LAWS) + " |", flush=True)

    print("\n## Ideal plant: largest steering angle used, max |δ| (rad; limit 0.6)\n")
    print("| scenario | " + " | ".join(IDEAL_LAWS) + " |")
    print("|---|" + "---:|" * len(IDEAL_LAWS))
    for name in names:
        row = out["ideal"][name]
        print(f"| {name} | " + " | ".join(f"{row[law]['max_steering']:.3f}" for law in IDEAL_LAWS) + " |")

    if not args.no_field:
        sections = field_sections()
        print("\n## Field plant with slope (path1_rear_field's actuator, GNSS, slip), seeds 0-2: "
              "peak / median |e_I| (m) per seed\n")
        print("| scenario | " + " | ".join(FIELD_LAWS) + " |")
        print("|---|" + "---|" * len(FIELD_LAWS))
        for name in names:
            base = load(name)
            row = out["field"][name] = {}
            for law in FIELD_LAWS:
                row[law] = [run(base.with_changes(simulation={"seed": seed}, **sections), law) for seed in SEEDS]
            print(f"| {name} | " + " | ".join("; ".join(_cell(r) for r in row[law]) for law in FIELD_LAWS) + " |",
                  flush=True)

    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1, default=float), encoding="utf-8")
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
