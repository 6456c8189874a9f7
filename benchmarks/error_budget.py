"""The error budget of the field plant: path 1 with ``optimal_preview`` (field grade, the estimator
on wherever the plant is not ideal), each effect switched on alone on the ideal plant, and each
switched off alone from the full field plant (``path1_rear_field``); rear and front implement.

Writes docs/error_budget.md (the table) and out/error_budget.json.
Run: python benchmarks/error_budget.py [SEEDS] [--nmpc]   (one process; ~8 min for 20 seeds;
--nmpc adds the NMPC with 3 seeds, ~30 s per run)
"""

from __future__ import annotations

import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate

sys.path.insert(0, str(Path(__file__).parent))
from study_paths import SIDES  # noqa: E402  (the study paths' implement sides: rear and front)

FIELD = load_scenario("path1_rear_field")
IDEAL = load_scenario("path1_rear")


def _grass(d: dict) -> None:
    """The grass's gains (the ground preset fills them: the ideal plant's 0 gains are left out)."""
    d["slip"] = {**{k: v for k, v in d["slip"].items() if k not in ("rear_gain", "front_gain")}, "ground": "grass"}


#: the field plant's effects, as the sections they set (applied in this order)
EFFECTS = {
    "hydraulic actuator (dead time 0.25 s, lag 0.4 s, 0.25 rad/s, dead band, bias, encoder σ 1°)":
        lambda d: d.update(actuator={"preset": "hydraulic_tractor"}),
    "GNSS noise (RTK 10 Hz: σ 1.5 cm, heading 0.3°, latency 50 ms, 1 % dropouts)":
        lambda d: d["gnss"].update(rate=10.0, position_noise=0.015, heading_noise=0.00524, latency=0.05,
                                   dropout=0.01),
    "GNSS bias (1 cm, 60 s)": lambda d: d["gnss"].update(rate=d["gnss"]["rate"] or 10.0, bias_sigma=0.01,
                                                         bias_time=60.0),
    "sideslip, grass": _grass,
    "cross slope 0.1 rad": lambda d: d["slip"].update(slope=0.1, downhill=-1.5708),
    "2 m antenna mast (IMU-compensated)": lambda d: d["gnss"].update(rate=d["gnss"]["rate"] or 10.0,
                                                                    antenna_height=2.0),
    "ground patches (10 %, 5 m)": lambda d: d["slip"].update(patch_sigma=0.1, patch_length=5.0),
}
#: what an effect needs to act at all when it is switched on alone
NEEDS = {"cross slope 0.1 rad": ["sideslip, grass"], "ground patches (10 %, 5 m)": ["sideslip, grass"],
         "2 m antenna mast (IMU-compensated)": ["cross slope 0.1 rad"]}


def plant(effects: list[str], side: str):
    data = IDEAL.model_dump()
    data["gnss"] = {"rate": 0.0}  # ideal, every other field its default
    data["implement"] = dict(SIDES[side])
    for name in EFFECTS:
        if name in effects:
            EFFECTS[name](data)
    if "2 m antenna mast (IMU-compensated)" in effects and "sideslip, grass" not in effects:
        data["slip"]["ground"] = "none"  # the slope's tilt without its slip
    data["imu"] = {"preset": "mems"}  # part of the sensors, like the encoder: used by the estimator when it runs
    data["name"] = "budget"
    return type(IDEAL).from_dict(data)


def run_set(sc, law: str, seeds: int) -> dict:
    rows = []
    for seed in range(seeds):
        s = sc.with_changes(simulation={**sc.simulation.model_dump(), "seed": seed})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            params = s.params_for(law)
            if law == "nmpc":  # one rate weight in every row (not the exact-measurement one on ideal sensors),
                params = params.model_copy(update={"exact_rate_scale": 1.0})  # so each row's change is its effect's
            run = simulate(s, s.build_controller(params))
        m = run.metrics
        rows.append((run.termination == "end", m["all"]["max_abs"], max(m[k]["max_abs"] for k in ("C1", "C2", "L2")),
                     m["all"]["median_abs"]))
    r = np.array(rows, dtype=float)
    return {"reached_end": int(r[:, 0].sum()), "runs": seeds, "peak": float(np.median(r[:, 1])),
            "peak_after_L1": float(np.median(r[:, 2])), "median": float(np.median(r[:, 3]))}


def main(seeds: int = 20, nmpc: bool = False) -> None:
    laws = {"optimal_preview": seeds, **({"nmpc": 3} if nmpc else {})}
    configs = {"ideal": []}
    for name in EFFECTS:
        configs[f"+ {name}"] = sorted({name, *NEEDS.get(name, [])}, key=list(EFFECTS).index)
    configs["everything (path1_rear_field)"] = list(EFFECTS)
    for name in EFFECTS:
        configs[f"everything but {name}"] = [e for e in EFFECTS if e != name]
    out: dict = {}
    t0 = time.perf_counter()
    for label, effects in configs.items():
        for side in SIDES:
            sc = plant(effects, side)
            for law, n in laws.items():
                out[f"{label}/{side}/{law}"] = run_set(sc, law, n)
            print(f"{label}/{side}: {out[f'{label}/{side}/optimal_preview']} ({time.perf_counter() - t0:.0f} s)",
                  file=sys.stderr, flush=True)
    text = table(out, configs, laws)
    print(text)
    Path("docs").mkdir(exist_ok=True)
    Path("docs/error_budget.md").write_text(text + "\n", encoding="utf-8")
    Path("out").mkdir(exist_ok=True)
    Path("out/error_budget.json").write_text(json.dumps(out, indent=1), encoding="utf-8")


def table(out: dict, configs: dict, laws: dict) -> str:
    lines = ["# Error budget of the field plant", "",
             "Generated by `benchmarks/error_budget.py`: path 1, `optimal_preview` (field grade; the estimator "
             "runs wherever the plant is not ideal), each effect of the field plant switched on alone on the "
             "ideal plant (with what it needs to act: the slope and the patches need the grass's slip, the mast "
             "needs the slope's tilt), then each switched off alone from the full field plant "
             f"(`path1_rear_field`). Medians over {laws['optimal_preview']} seeds of each run's peak |e_I|, "
             "peak over C1, C2, L2 (after the first straight) and median |e_I|, in metres; runs that reached "
             "the end. The IMU (`mems`, with its gyro's yaw rate) is part of the sensors in every configuration: "
             "the estimator uses it whenever it runs (without it the slope's slip is not predicted through the "
             "curves).", ""]
    head = "| configuration | " + " | ".join(f"{side}: peak / after L1 / median (end)" for side in SIDES)
    lines += [head + " |", "|---|" + "---:|" * len(SIDES)]
    for law in laws:
        if law != "optimal_preview":
            lines += ["", f"{law} ({laws[law]} seeds):", "", head + " |", "|---|" + "---:|" * len(SIDES)]
        for label in configs:
            cells = []
            for side in SIDES:
                r = out[f"{label}/{side}/{law}"]
                cells.append(f"{r['peak']:.3f} / {r['peak_after_L1']:.3f} / {r['median']:.4f} "
                             f"({r['reached_end']}/{r['runs']})")
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(int(args[0]) if args else 20, "--nmpc" in sys.argv)
