"""The offline optimum on the study paths: is it verified, how good, how fast, how big.

For each path and implement side (ideal plant): the reference peak (the replayed plan's max |e_I|),
the largest difference between the replay and the prediction, the solve's wall time and the
process's peak memory (each solve runs in its own process, so its memory is its own), the number
of windows, the warm start; then the peak of each causal law on the same scenario, and whether the
reference is no worse than all of them. With ``--field``: the field reference of
``path1_rear_field`` of each seed (its ground patches) and every law on that seed.

    python benchmarks/optimum_bench.py                       # every study path, both sides, + laws
    python benchmarks/optimum_bench.py --paths longpass --sides rear --no-laws
    python benchmarks/optimum_bench.py --field --seeds 5
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from study_paths import NAMES, study_scenario  # noqa: E402

#: The causal laws the reference is checked against.
LAWS = ["optimal_predictive", "optimal_preview", "nmpc", "lateral_servoing", "pure_pursuit_offset"]


def _solve_case(name: str, side: str, seed: str = "0") -> dict:
    """In this process: solve one case; the JSON line carries this process's peak memory."""
    from offset_tracking.studies.optimum import solve_offline_optimum
    from offset_tracking.scenario import load_scenario

    sc = load_scenario(name) if side == "field" else study_scenario(name, side)
    sc = sc.with_changes(simulation={"seed": int(seed)})
    tic = time.perf_counter()
    opt = solve_offline_optimum(sc)
    wall = time.perf_counter() - tic
    return {"path": name, "side": side, "verified": opt.verified, "message": opt.message, "peak": opt.peak,
            "predicted_peak": opt.predicted_peak, "replay_difference": opt.replay_difference, "wall_s": wall,
            "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "windows": opt.windows,
            "iterations": opt.iterations, "warm_start": opt.warm_start, "warm_peak": opt.warm_peak,
            "steps": len(opt.replay.log["t"]) if opt.replay is not None else 0}


def solve_in_subprocess(name: str, side: str, seed: int = 0) -> dict:
    out = subprocess.run([sys.executable, __file__, "--case", f"{name}:{side}:{seed}"], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def law_peaks(sc, laws=LAWS) -> dict[str, tuple[float, str]]:
    from offset_tracking.simulation import simulate

    out = {}
    for law in laws:
        run = simulate(sc, sc.build_controller(sc.params_for(law)))
        out[law] = (run.metrics["all"]["max_abs"], run.termination)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", default=",".join(NAMES))
    ap.add_argument("--sides", default="rear,front")
    ap.add_argument("--no-laws", action="store_true")
    ap.add_argument("--field", action="store_true", help="the field reference of path1_rear_field instead")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--out", default="out/optimum_bench.json")
    ap.add_argument("--case", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.case:
        print(json.dumps(_solve_case(*args.case.split(":"))))
        return
    print(f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}\n")
    rows = []
    if args.field:
        rows.append(_field(args.seeds))
    else:
        print("| path | side | verified | reference peak (m) | replay − prediction (m) | wall (s) | max RSS (MB) | "
              "windows | warm start (peak) | worst margin to a law |")
        print("|---|---|---|---:|---:|---:|---:|---:|---|---|")
        for name in args.paths.split(","):
            for side in args.sides.split(","):
                r = solve_in_subprocess(name, side)
                if not args.no_laws:
                    r["laws"] = law_peaks(study_scenario(name, side))
                    closest = min(r["laws"].items(), key=lambda kv: kv[1][0])
                    r["no_worse_than_every_law"] = all(p >= r["peak"] for p, _ in r["laws"].values())
                    margin = f"{closest[0]} {closest[1][0]:.4g} ({'ok' if r['no_worse_than_every_law'] else 'WORSE'})"
                else:
                    margin = "—"
                rows.append(r)
                print(f"| {name} | {side} | {r['verified']} | {r['peak']:.3g} | {r['replay_difference']:.1e} | "
                      f"{r['wall_s']:.1f} | {r['max_rss_mb']:.0f} | {r['windows']} | "
                      f"{r['warm_start']} ({r['warm_peak']:.3g}) | {margin} |", flush=True)
                if not r["verified"]:
                    print(f"    not verified: {r['message']}")
        if not args.no_laws:
            print("\nPeaks of the laws (m):\n")
            print("| path | side | reference | " + " | ".join(LAWS) + " |")
            print("|---|---|---:|" + "---:|" * len(LAWS))
            for r in rows:
                cells = " | ".join(f"{r['laws'][law][0]:.4g}" + ("" if r["laws"][law][1] == "end" else
                                                                 f" ({r['laws'][law][1]})") for law in LAWS)
                print(f"| {r['path']} | {r['side']} | {r['peak']:.3g} | {cells} |")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=1, default=str), encoding="utf-8")


def _field(seeds: int) -> dict:
    from offset_tracking.controllers import LAWS as ALL_LAWS
    from offset_tracking.scenario import load_scenario

    # the ground patches are the seed's: one reference per seed
    refs = [solve_in_subprocess("path1_rear_field", "field", seed) for seed in range(seeds)]
    for seed, r in enumerate(refs):
        print(f"seed {seed}: field reference of path1_rear_field: verified {r['verified']}, peak {r['peak']:.4g} m, "
              f"replay − prediction {r['replay_difference']:.1e} m, {r['wall_s']:.1f} s, {r['max_rss_mb']:.0f} MB "
              f"(warm start {r['warm_start']}, {r['warm_peak']:.3g} m)", flush=True)
    base = load_scenario("path1_rear_field")
    print("\n| law | " + " | ".join(f"seed {s}" for s in range(seeds)) + " | all ≥ their seed's reference |")
    print("|---|" + "---:|" * seeds + "---|")
    print("| **field reference** | " + " | ".join(f"{r['peak']:.4g}" for r in refs) + " | |")
    laws = {}
    for law in ALL_LAWS:
        peaks = []
        for seed in range(seeds):
            sc = base.with_changes(simulation={"seed": seed})
            peaks.append(law_peaks(sc, [law])[law][0])
        laws[law] = peaks
        print(f"| {law} | " + " | ".join(f"{p:.4g}" for p in peaks)
              + f" | {all(p >= r['peak'] for p, r in zip(peaks, refs))} |", flush=True)
    return {"references": refs, "laws": laws}


if __name__ == "__main__":
    main()
