"""Why each lost or degraded cell of a scorecard failed: re-runs one failing seed per cell and
reads its log (docs/scorecard.md, "What the failures are").

For a **lost** run: where the implement was when the run stopped, whether the implement error
swung from side to side with a growing amplitude over the last 20 m of travel (a growing
oscillation: three swings or more above 0.1 m) or not (it ran off), whether it was the rear axle
that left the 2 m corridor, and the share of those 20 m with the wheel moving at its rate limit.

For a **degraded** run, in this order: a robot-centre law (rear_axle, pure_pursuit, stanley) with a
median |e_I| above 0.4 m carries the implement's own lateral offset (|I_y| = 0.5 m); more than
5 m saturated is an oscillation at the steering limit; six swings or more across the path beyond
the threshold, a sustained oscillation; on the slope plant, errors beyond the threshold on the
downhill side at least 80 % of the time, a steady downhill offset; errors beyond the threshold on
one side 80 % of the time, a steady one-sided offset; else overshoots at curvature changes.

    python benchmarks/scorecard_reasons.py out/scorecard/scorecard.csv --workers 2 > out/scorecard/reasons.md
"""

from __future__ import annotations

import argparse
import collections
import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from offset_tracking.io.tables import read_table
from offset_tracking.scenario import load_scenario, with_plant
from offset_tracking.simulation import simulate

CENTRE_LAWS = ("rear_axle", "pure_pursuit", "stanley")


def _swings(e: np.ndarray) -> list[float]:
    """The largest |e| between consecutive sign changes of e."""
    cuts = np.where(np.diff(np.sign(e)) != 0)[0]
    return [float(np.max(np.abs(e[a:b + 1]))) for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(e) - 1]) if b > a]


def diagnose(job: tuple[str, str, str, int]) -> dict:
    scenario, law, plant, seed = job
    sc = with_plant(load_scenario(scenario), plant).with_changes(simulation={"seed": seed})
    run = simulate(sc, sc.params_for(law))
    log, path = run.log, run.path
    e, s = log["implement_error"], log["implement_s"]
    step = sc.simulation.speed * sc.simulation.control_period
    at_rate = np.abs(np.diff(log["steering_actual"], prepend=log["steering_actual"][0])) \
        > 0.95 * sc.actuator.rate_limit * sc.simulation.control_period

    def segment(x: float) -> str:
        return next((g.name for g in path.segments if g.start <= x < g.end), path.segments[-1].name)

    out = {"scenario": scenario, "law": law, "plant": plant, "seed": seed, "termination": run.termination}
    if run.termination != "end":
        tail = slice(max(0, len(e) - int(round(20.0 / step))), len(e))
        big = [a for a in _swings(e[tail]) if a > 0.1]
        rear_out = abs(log["lateral_error"][-1]) > sc.simulation.lost_distance > abs(e[-1])
        out["reason"] = ("lost (" + ("growing oscillation" if len(big) >= 3 else "ran off")
                         + (", rear axle > 2 m" if rear_out else "") + ")")
        out.update(where=segment(s[-1]), rate=float(at_rate[tail].mean()))
        return out
    threshold = sc.verdict.error_threshold
    over = np.abs(e) > threshold
    swings = sum(1 for a in _swings(e) if a > threshold)
    left = float(np.mean(e[over] > 0)) if over.any() else math.nan
    downhill = math.nan
    if sc.slip.slope > 0 and over.any():
        heading = np.array([path.pose(min(max(x, 0.0), path.length))[2] for x in s[over]])
        downhill = float(np.mean(np.sign(e[over]) == np.sign(np.sin(sc.slip.downhill - heading))))
    saturated = float(np.count_nonzero(log["status"] == "saturated") * step)
    if law in CENTRE_LAWS and np.median(np.abs(e)) > 0.4:
        reason = "degraded: constant offset ≈ |I_y| (implement ignored)"
    elif saturated > 5.0:
        reason = "degraded: oscillation at the steering limit"
    elif swings >= 6:
        reason = "degraded: sustained oscillation"
    elif downhill > 0.8:
        reason = "degraded: steady downhill offset"
    elif left < 0.2 or left > 0.8:
        reason = "degraded: steady one-sided offset"
    else:
        reason = "degraded: overshoots at curvature changes and turns"
    out["reason"] = reason
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("table", help="a scorecard.csv")
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args(argv)
    runs = [r for r in read_table(args.table) if r["segment"] == "all"]
    counts: dict[tuple, list[int]] = collections.defaultdict(lambda: [0, 0, 0])
    first: dict[tuple, tuple] = {}
    for r in runs:
        key = (r["plant"], r["law"], r["scenario"])
        c = counts[key]
        c[0] += 1
        c[1] += r["verdict"] in ("lost_path", "timeout")
        c[2] += r["verdict"] == "degraded"
        if r["verdict"] != "end":
            first.setdefault(key, (r["scenario"], r["law"], r["plant"], int(r["seed"])))
    with ProcessPoolExecutor(args.workers) as pool:
        found = list(pool.map(diagnose, first.values(), chunksize=2))
    groups: dict[tuple, list[dict]] = collections.defaultdict(list)
    for d in found:
        groups[(d["plant"], d["law"], d["reason"])].append(d)
    for plant in dict.fromkeys(r["plant"] for r in runs):
        print(f"\n**{plant}**\n")
        for (p, law, reason), items in sorted(groups.items()):
            if p != plant:
                continue
            cells = []
            for d in sorted(items, key=lambda d: d["scenario"]):
                n, lost, degraded = counts[(p, law, d["scenario"])]
                k = lost if reason.startswith("lost") else degraded
                detail = [f"{k}/{n}"] if n > 1 else []
                if reason.startswith("lost"):
                    detail.append(f"in {d['where']}")
                cells.append(d["scenario"] + (f" ({', '.join(detail)})" if detail else ""))
            rate = [d["rate"] for d in items if "rate" in d]
            extra = f"; wheel at its rate limit {100 * np.median(rate):.0f} % of the last 20 m" if rate else ""
            print(f"- {law}, {reason}{extra}: " + ", ".join(cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
