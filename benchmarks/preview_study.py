"""The optimal preview law, honestly: against the paper's law, the NMPC and the offline optimum on
paths 1 and 2 (front and rear), on the ideal and on the field plant; and the sweeps behind the
tuning guidance of docs/preview.md (preview length, rate weight, implement offset and lag).

Writes docs/img/preview_sweep.png and out/preview_study.json and prints Markdown tables.
Run: .venv/bin/python benchmarks/preview_study.py  (about 5 minutes on 2 cores)
"""

from __future__ import annotations

import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from offset_tracking.studies.compare import OPTIMUM, compare  # noqa: E402
from offset_tracking.controllers import PreviewParams  # noqa: E402
from offset_tracking.studies.monte_carlo import monte_carlo  # noqa: E402
from offset_tracking.scenario import load_scenario  # noqa: E402
from offset_tracking.simulation import simulate  # noqa: E402

CASES = ["path1_rear", "path1_front", "path2_rear", "path2_front"]
FIELD = {"actuator": {"preset": "hydraulic_tractor", "time_constant": None, "rate_limit": None},
         "gnss": {"preset": "rtk_10hz"}, "slip": {"ground": "grass", "slope": 0.1, "downhill": -1.5708}}
LAWS = ["optimal_predictive", "optimal_preview", "nmpc"]
PREVIEWS = [0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 15.0]
RATE_WEIGHTS = [0.3, 1.0, 3.0, 10.0, 30.0, 100.0]


def _peak(case: str, changes: dict, params: dict) -> float:
    sc = load_scenario(case).with_changes(**changes)
    run = simulate(sc, sc.build_controller(PreviewParams(**params)))
    return run.metrics["all"]["max_abs"] if run.termination == "end" else float("nan")


def _rate(case: str, params: dict) -> tuple[float, float]:
    sc = load_scenario(case)
    run = simulate(sc, sc.build_controller(PreviewParams(**params)))
    return run.metrics["all"]["max_abs"], float(np.max(np.abs(np.diff(run.log["steering_actual"]))) / 0.05)


def main(runs: int = 10) -> None:
    out: dict = {"comparison": {}, "preview_sweep": {}, "rate_sweep": {}, "lever_lag": {}}
    print("## Comparison (max |e_I| / median |e_I|, m)\n")
    print("| case | plant | " + " | ".join(LAWS) + " | offline optimum |")
    print("|---|---|" + "---:|" * (len(LAWS) + 1))
    for case in CASES:
        sc = load_scenario(case)
        c = compare(sc, LAWS)
        row = {law: (c.results[law].metrics["all"]["max_abs"], c.results[law].metrics["all"]["median_abs"])
               for law in [*LAWS, OPTIMUM]}
        out["comparison"][f"{case}/ideal"] = row
        print(f"| {case} | ideal | " + " | ".join(f"{row[m][0]:.4f} / {row[m][1]:.4f}" for m in [*LAWS, OPTIMUM]) + " |")
        field = sc.with_changes(name=f"{case}_field", **FIELD)
        mc = monte_carlo(field, LAWS, runs=runs, workers=2).summary()
        out["comparison"][f"{case}/field"] = mc
        print(f"| {case} | field ({runs} seeds, median) | "
              + " | ".join(f"{mc[m]['peak_median']:.4f} / {mc[m]['median_median']:.4f}" for m in LAWS) + " | — |",
              flush=True)
    with ProcessPoolExecutor(2) as pool:
        for case in CASES:
            peaks = list(pool.map(_peak, [case] * len(PREVIEWS), [{}] * len(PREVIEWS),
                                  [{"preview": p} for p in PREVIEWS]))
            out["preview_sweep"][case] = peaks
        for case in ("path1_rear", "path1_front"):
            out["rate_sweep"][case] = list(pool.map(_rate, [case] * len(RATE_WEIGHTS),
                                                    [{"rate_weight": w} for w in RATE_WEIGHTS]))
        # the preview a rear implement needs, against its lever |I_s| and the steering lag τ
        for i_s in (-1.0, -2.0, -3.0):
            for tau in (0.1, 0.3, 0.6):
                changes = {"implement": {"longitudinal": i_s}, "actuator": {"time_constant": tau}}
                peaks = list(pool.map(_peak, ["path1_rear"] * len(PREVIEWS), [changes] * len(PREVIEWS),
                                      [{"preview": p} for p in PREVIEWS]))
                out["lever_lag"][f"{i_s},{tau}"] = peaks
    print("\n## Preview sweep (max |e_I|, m, ideal plant)\n")
    print("| preview (m) | " + " | ".join(CASES) + " |")
    print("|---:|" + "---:|" * len(CASES))
    for k, p in enumerate(PREVIEWS):
        print(f"| {p:g} | " + " | ".join(f"{out['preview_sweep'][c][k]:.4f}" for c in CASES) + " |")
    print("\n## Rate weight ρ (path 1: max |e_I| m, max steering rate rad/s)\n")
    print("| ρ | rear | front |")
    print("|---:|---:|---:|")
    for k, w in enumerate(RATE_WEIGHTS):
        r, f = out["rate_sweep"]["path1_rear"][k], out["rate_sweep"]["path1_front"][k]
        print(f"| {w:g} | {r[0]:.4f} / {r[1]:.2f} | {f[0]:.4f} / {f[1]:.2f} |")
    print("\n## Preview needed by a rear implement (path 1): shortest preview within 10 % of the best peak\n")
    print("| I_s (m) | τ = 0.1 s | τ = 0.3 s | τ = 0.6 s |")
    print("|---:|---:|---:|---:|")
    for i_s in (-1.0, -2.0, -3.0):
        cells = []
        for tau in (0.1, 0.3, 0.6):
            peaks = np.array(out["lever_lag"][f"{i_s},{tau}"])
            best = np.nanmin(peaks)
            ok = np.flatnonzero(peaks <= 1.1 * best + 1e-4)
            cells.append(f"{PREVIEWS[ok[0]]:g} m (peak {best * 1000:.1f} mm)")
        print(f"| {i_s:g} | " + " | ".join(cells) + " |")
    _figure(out)
    Path("out").mkdir(exist_ok=True)
    Path("out/preview_study.json").write_text(json.dumps(out, indent=1), encoding="utf-8")
    print("\nwrote docs/img/preview_sweep.png, out/preview_study.json")


def _figure(out: dict) -> None:
    fig, (ax_p, ax_l) = plt.subplots(1, 2, figsize=(11, 4))
    for case in CASES:
        ax_p.semilogy(PREVIEWS, np.maximum(out["preview_sweep"][case], 1e-4), "o-", label=case.replace("_", " "))
    ax_p.set_xlabel("preview (m)")
    ax_p.set_ylabel("max |e_I| (m)")
    ax_p.set_title("peak implement error against the preview length", fontsize=10)
    ax_p.grid(alpha=0.3, which="both")
    ax_p.legend(fontsize=8)
    for i_s in (-1.0, -2.0, -3.0):
        for tau, ls in zip((0.1, 0.3, 0.6), (":", "-", "--"), strict=True):
            ax_l.semilogy(PREVIEWS, np.maximum(out["lever_lag"][f"{i_s},{tau}"], 1e-4), ls,
                          color={-1.0: "C0", -2.0: "C1", -3.0: "C2"}[i_s], label=f"I_s {i_s:g} m, τ {tau:g} s")
    ax_l.set_xlabel("preview (m)")
    ax_l.set_title("rear implement, path 1: lever and steering lag", fontsize=10)
    ax_l.grid(alpha=0.3, which="both")
    ax_l.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    Path("docs/img").mkdir(parents=True, exist_ok=True)
    fig.savefig("docs/img/preview_sweep.png", dpi=130)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 10)
