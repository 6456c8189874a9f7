"""Measure the laws for implements that move (docs/implements.md): the tables and the figures.

* Towed implement (``*_towed``): every law of the scenario on the ideal plant, five paths (peak and
  median |e_I|, the path shift's peak over the preview law's); on the field plants (flat, slope)
  over seeds, with a hitch-angle sensor of σ 0.005 rad, the U-turn, the S-bends and path 1 (peak
  and median over the seeds, the worst run, the verdicts).
* Side-shift (``*_sideshift``): path 1 on the field plants over seeds (median |e_I|, the peak after
  the first straight, the share of steps with the shift at its stroke's end), the same with an
  ideal GNSS (what the measurement costs), with zero prior slip gains (nothing known of the ground), and the five
  paths on the ideal plant.
* A towed implement on a side-shift (path 1): the side-shift laws against the towed preview law.
* The NMPC on the towed model on the field plants (U-turn, S-bends, path 1; over seeds), beside the
  towed preview law.
* The controller's median time per step of each law (µs, this machine).

* The towed implement against the offline reference (its towed model) and the NMPC on the towed
  model (U-turn, S-bends, path 1; ideal plant).

Run from the repository root (about 10 minutes with 20 seeds on one core)::

    python benchmarks/implements.py --seeds 20 --out out/implements   # tables.md and the figures
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from offset_tracking.plant.sideshift import at_stroke_end
from offset_tracking.plotting import plot_implement
from offset_tracking.scenario import load_scenario
from offset_tracking.scenario.plants import with_plant
from offset_tracking.simulation import simulate

PATHS = ("path1", "uturn", "s_bends", "sinuous_row", "long_pass")
TOWED_LAWS = ("towed_path_shift", "towed_preview", "optimal_preview")
SHIFT_LAWS = ("sideshift_coordinated", "sideshift_only", "optimal_preview")
HITCH_NOISE = 0.005  # rad, σ of the hitch-angle sensor on the field plants


def _runs(scenario, law, seeds):
    out = []
    for seed in seeds:
        sc = scenario.with_changes(simulation={"seed": seed})
        out.append(simulate(sc, sc.params_for(law)))
    return out


def _with_hitch_sensor(scenario):
    """A towed scenario with the field runs' hitch-angle sensor (σ :data:`HITCH_NOISE`)."""
    return scenario.with_changes(implement={"towed": {**scenario.implement.towed.model_dump(),
                                                      "hitch_angle_noise": HITCH_NOISE}})


def _stats(run, after=0.0):
    e = np.abs(run.log["implement_error"])
    s = run.log["implement_s"]
    shift = run.log.get("shift_position")
    ends = (at_stroke_end(shift, run.scenario.implement.side_shift.stroke)
            if shift is not None and run.scenario.implement.side_shift is not None else None)
    at_limit = float(np.mean(ends)) if ends is not None else float("nan")
    limit_after = float(np.mean(ends[s > after])) if ends is not None else float("nan")
    return {"peak": float(e.max()), "peak_after": float(e[s > after].max()), "median": float(np.median(e)),
            "limit": at_limit, "limit_after": limit_after, "us": 1e6 * float(np.median(run.controller_seconds)),
            "verdict": run.verdict}


def _verdicts(st: list[dict]) -> str:
    """The runs' verdicts counted: "end 20", "end 18, degraded 2"."""
    counts = {v: sum(x["verdict"] == v for x in st) for v in sorted({x["verdict"] for x in st})}
    return ", ".join(f"{k} {v}" for k, v in counts.items())


def _towed_row(path: str, plant: str, law: str, st: list[dict]) -> str:
    """A towed field table's row: peak (median over the seeds), worst peak, median, verdicts."""
    return (f"| {path} | {plant} | {law} | {np.median([x['peak'] for x in st]):.3f} | "
            f"{max(x['peak'] for x in st):.3f} | {np.median([x['median'] for x in st]):.4f} | {_verdicts(st)} |")


def towed_tables(seeds: list[int]) -> tuple[list[str], dict]:
    lines = ["## Towed implement, ideal plant", "",
             "| path | " + " | ".join(f"{law} peak / median (m)" for law in TOWED_LAWS) + " | path shift ÷ preview |",
             "|---|" + "---:|" * (len(TOWED_LAWS) + 1)]
    timing: dict[str, list[float]] = {}
    for path in PATHS:
        sc = load_scenario(f"{path}_towed")
        st = {law: _stats(_runs(sc, law, [0])[0]) for law in TOWED_LAWS}
        for law in TOWED_LAWS:
            timing.setdefault(law, []).append(st[law]["us"])
        ratio = st["towed_path_shift"]["peak"] / st["towed_preview"]["peak"]
        lines.append(f"| {path} | " + " | ".join(f"{st[law]['peak']:.3f} / {st[law]['median']:.2g}"
                                                  for law in TOWED_LAWS) + f" | {ratio:.1f}× |")
    lines += ["", f"## Towed implement, field plants ({len(seeds)} seeds, hitch-angle sensor σ {HITCH_NOISE} rad)", "",
              "| path | plant | law | peak (median over seeds) | worst peak | median | verdicts |",
              "|---|---|---|---:|---:|---:|---|"]
    for path in ("uturn", "s_bends", "path1"):
        base = _with_hitch_sensor(load_scenario(f"{path}_towed"))
        for plant in ("field_flat", "field_slope"):
            sc = with_plant(base, plant)
            for law in ("towed_path_shift", "towed_preview"):
                lines.append(_towed_row(path, plant, law, [_stats(r) for r in _runs(sc, law, seeds)]))
    return lines, timing


def towed_nmpc_table(seeds: list[int]) -> tuple[list[str], dict]:
    """The NMPC on the towed model on the field plants (the estimator's predicted state and slip
    model), beside the towed preview law: U-turn, S-bends, path 1, over seeds."""
    lines = [f"## Towed implement, field plants: the NMPC on the towed model ({len(seeds)} seeds, hitch-angle "
             f"sensor σ {HITCH_NOISE} rad)", "",
             "| path | plant | law | peak (median over seeds) | worst peak | median | verdicts | steps not ok |",
             "|---|---|---|---:|---:|---:|---|---|"]
    timing: dict[str, list[float]] = {}
    for path in ("uturn", "s_bends", "path1"):
        base = _with_hitch_sensor(load_scenario(f"{path}_towed"))
        for plant in ("field_flat", "field_slope"):
            sc = with_plant(base, plant)
            for law in ("towed_preview", "nmpc"):
                runs = _runs(sc, law, seeds)
                st = [_stats(r) for r in runs]
                timing.setdefault(law, []).extend(x["us"] for x in st)
                bad: dict[str, int] = {}
                for r in runs:
                    for k, v in r.statuses.items():
                        if k not in ("ok", "end_of_path"):
                            bad[k] = bad.get(k, 0) + v
                lines.append(_towed_row(path, plant, law, st)
                             + " " + (", ".join(f"{k} {v}" for k, v in bad.items()) or "none") + " |")
                print(lines[-1], flush=True)
    return lines, timing


def shift_tables(seeds: list[int]) -> tuple[list[str], dict]:
    lines = [f"## Side-shift, path 1 on the field plants ({len(seeds)} seeds)", "",
             "Median over the seeds of each run's median |e_I| and of its peak after the first straight (L1, "
             "10 m); the share of all the steps with the shift at either end of its stroke (within 1 % of it), "
             "and the largest share in one run; the same after L1.", "",
             "| plant | law | median (m) | peak after L1 (m) | worst peak after L1 (m) | at stroke's end: all / worst run "
             "| after L1: all / worst run | verdicts |",
             "|---|---|---:|---:|---:|---:|---:|---|"]
    timing: dict[str, list[float]] = {}
    base = load_scenario("path1_sideshift")
    for plant, label in (("field_slope", "field_slope"), ("field_flat", "field_flat"),
                         ("field_slope", "field_slope, ideal GNSS"), ("field_slope", "field_slope, zero prior gains")):
        sc = with_plant(base, plant)
        if "ideal GNSS" in label:
            sc = sc.with_changes(gnss={"preset": "ideal"})
        if "zero prior" in label:  # nothing known of the ground: the estimator learns the slope's pull
            sc = sc.with_changes(estimator={"prior_ground": "none", "prior_rear_gain": None, "prior_front_gain": None})
        for law in SHIFT_LAWS:
            st = [_stats(r, after=10.0) for r in _runs(sc, law, seeds)]
            timing.setdefault(law, []).extend(x["us"] for x in st)
            lines.append(f"| {label} | {law} | {np.median([x['median'] for x in st]):.4f} | "
                         f"{np.median([x['peak_after'] for x in st]):.3f} | {max(x['peak_after'] for x in st):.3f} | "
                         f"{100 * np.mean([x['limit'] for x in st]):.2f} % / {100 * max(x['limit'] for x in st):.2f} % | "
                         f"{100 * np.mean([x['limit_after'] for x in st]):.2f} % / "
                         f"{100 * max(x['limit_after'] for x in st):.2f} % | {_verdicts(st)} |")
    lines += ["", "## Side-shift, ideal plant", "",
              "| path | " + " | ".join(f"{law} peak / median (m)" for law in SHIFT_LAWS) + " |",
              "|---|" + "---:|" * len(SHIFT_LAWS)]
    for path in PATHS:
        sc = load_scenario(f"{path}_sideshift")
        st = {law: _stats(_runs(sc, law, [0])[0]) for law in SHIFT_LAWS}
        lines.append(f"| {path} | " + " | ".join(f"{st[law]['peak']:.3f} / {st[law]['median']:.2g}"
                                                  for law in SHIFT_LAWS) + " |")
    return lines, timing


def towed_shift_table(seeds: list[int]) -> tuple[list[str], dict]:
    """A towed implement on a side-shift frame (path1_towed's train, path1_sideshift's ±0.15 m
    shift on the implement): the side-shift laws (built on the towed preview law) against the
    towed preview law steering alone, on the three plants (the field plants over seeds)."""
    base = _with_hitch_sensor(load_scenario("path1_towed"))
    shift = load_scenario("path1_sideshift").implement.side_shift
    base = base.with_changes(implement={"towed": base.implement.towed.model_dump(),
                                        "side_shift": shift.model_dump()})
    laws = ("sideshift_coordinated", "sideshift_only", "towed_preview")
    lines = [f"## Towed implement on a side-shift, path 1 ({len(seeds)} seeds on the field plants)", "",
             "| plant | law | median (m) | peak after L1 (m) | worst peak after L1 (m) | at stroke's end: all / worst "
             "run | verdicts |", "|---|---|---:|---:|---:|---:|---|"]
    timing: dict[str, list[float]] = {}
    for plant in ("ideal", "field_flat", "field_slope"):
        sc = base if plant == "ideal" else with_plant(base, plant)
        for law in laws:
            st = [_stats(r, after=10.0) for r in _runs(sc, law, [0] if plant == "ideal" else seeds)]
            timing.setdefault(f"{law} (towed)", []).extend(x["us"] for x in st)
            limit = (f"{100 * np.mean([x['limit'] for x in st]):.2f} % / {100 * max(x['limit'] for x in st):.2f} %"
                     if law != "towed_preview" else "—")
            lines.append(f"| {plant} | {law} | {np.median([x['median'] for x in st]):.4f} | "
                         f"{np.median([x['peak_after'] for x in st]):.3f} | {max(x['peak_after'] for x in st):.3f} | "
                         f"{limit} | {_verdicts(st)} |")
            print(lines[-1], flush=True)
    return lines, timing


def reference_table() -> tuple[list[str], dict]:
    """The towed implement on the ideal plant against the offline reference (its towed model), with
    the NMPC on the towed model: the U-turn, the S-bends and path 1."""
    from offset_tracking.studies.optimum import solve_offline_optimum

    lines = ["## Towed implement, ideal plant: the NMPC and the offline reference", "",
             "| path | offline reference peak (m) | towed_preview peak (m) (× ref.) | nmpc peak (m) (× ref.) | "
             "towed_path_shift peak (m) | nmpc steps not ok |", "|---|---:|---:|---:|---:|---|"]
    timing: dict[str, list[float]] = {}
    for path in ("uturn", "s_bends", "path1"):
        sc = load_scenario(f"{path}_towed")
        ref = solve_offline_optimum(sc)
        runs = {law: simulate(sc, sc.params_for(law)) for law in ("towed_preview", "nmpc", "towed_path_shift")}
        peak = {law: float(np.max(np.abs(r.log["implement_error"]))) for law, r in runs.items()}
        timing.setdefault("nmpc", []).append(1e6 * float(np.median(runs["nmpc"].controller_seconds)))
        bad = {k: v for k, v in runs["nmpc"].statuses.items() if k != "ok"}
        bound = ref.bound if ref.verified else float("nan")
        lines.append(f"| {path} | {bound:.2g}{'' if ref.verified else ' (not verified)'} | "
                     f"{peak['towed_preview']:.3f} ({peak['towed_preview'] / bound:.3g}×) | "
                     f"{peak['nmpc']:.3f} ({peak['nmpc'] / bound:.3g}×) | {peak['towed_path_shift']:.3f} | "
                     + (", ".join(f"{k} {v}" for k, v in bad.items()) or "none") + " |")
    return lines, timing


def figures(out: Path) -> list[Path]:
    sc = load_scenario("uturn_towed")
    towed = plot_implement({law: simulate(sc, sc.params_for(law)) for law in TOWED_LAWS[:2]},
                           out / "implements_towed.png", "uturn_towed, ideal plant: the tractor's rear axle (dashed) "
                           "and the towed implement's working point (solid)")
    sc = with_plant(load_scenario("path1_sideshift"), "field_slope")
    shift = plot_implement({law: simulate(sc, sc.params_for(law)) for law in SHIFT_LAWS},
                           out / "implements_sideshift.png", "path1_sideshift on the field plant with the slope "
                           "(seed 0): the shift over its stroke")
    return [towed, shift]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="seeds on the field plants (default 20)")
    ap.add_argument("--out", type=Path, default=Path("out/implements"), help="folder written")
    ap.add_argument("--only", choices=("towed", "towed_nmpc", "towed_shift", "reference", "shift", "figures"),
                    default=None,
                    help="one part only")
    args = ap.parse_args(argv)
    if args.seeds < 1:
        ap.error("--seeds must be at least 1")
    args.out.mkdir(parents=True, exist_ok=True)
    seeds = list(range(args.seeds))
    lines: list[str] = ["# Implements that move: measured by benchmarks/implements.py", ""]
    timing: dict[str, list[float]] = {}
    for part, fn in (("towed", towed_tables), ("towed_nmpc", towed_nmpc_table),
                     ("towed_shift", towed_shift_table), ("reference", lambda _: reference_table()), ("shift", shift_tables)):
        if args.only in (None, part):
            more, t = fn(seeds)
            lines += more + [""]
            for law, us in t.items():
                timing.setdefault(law, []).extend(us)
    if timing:
        lines += ["## Time per control step (median µs, this machine)", "", "| law | µs |", "|---|---:|"]
        lines += [f"| {law} | {np.median(us):.0f} |" for law, us in timing.items()]
    if args.only in (None, "figures"):
        for file in figures(args.out):
            print(f"wrote {file}")
    table = args.out / "tables.md"
    table.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    print(f"wrote {table}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
