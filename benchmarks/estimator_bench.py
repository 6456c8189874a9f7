"""Cost of a control step on the field plant: the estimator and the law, per step (median), beside
the paper's law measured in the same runs; and, for the record, what a filterpy EKF predict/update
of the same size costs (why the filter is written by hand).

Each configuration runs path1_rear_field (1160 steps) ``REPEATS`` times, the configurations in
turn (a change of the machine's speed reaches them all); the table keeps each one's run with the
lowest median (the least disturbed by other work on the machine). Prints a Markdown table.
Run: python benchmarks/estimator_bench.py (``make bench`` runs it; BENCH_REPEATS sets the runs per
configuration, default 5)
"""

from __future__ import annotations

import math
import os
import platform
import timeit
import warnings

import numpy as np

from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate

REPEATS = int(os.environ.get("BENCH_REPEATS", "5"))


def step_costs(sc, law: str) -> dict[str, float]:
    """The per-step figures (µs) of one run of ``law`` on ``sc``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        run = simulate(sc, sc.build_controller(sc.params_for(law)))
    est = run.estimates["seconds"] if run.estimates else np.zeros_like(run.controller_seconds)
    total = est + run.controller_seconds
    # the steps a fix arrived in (its age back to the latency): with an estimator, those that filter it
    age = np.asarray(run.log["measurement_age"])
    arrived = np.r_[False, np.diff(age) < 0]
    return {"estimator": float(np.median(est) * 1e6), "law": float(np.median(run.controller_seconds) * 1e6),
            "total": float(np.median(total) * 1e6), "p99": float(np.percentile(total, 99) * 1e6),
            "fix_steps": float(np.median(total[arrived]) * 1e6) if arrived.any() else math.nan,
            "other_steps": float(np.median(total[~arrived]) * 1e6), "first": float(total[0] * 1e6),
            "worst": float(np.max(total) * 1e6)}


def least_disturbed(configs: dict[str, tuple]) -> dict[str, dict[str, float]]:
    """Each configuration (name → (scenario, law)) run ``REPEATS`` times, the configurations in
    turn (so that a change of the machine's speed during the benchmark reaches them all alike);
    for each, the run with the lowest median step."""
    best: dict[str, dict[str, float]] = {}
    for _ in range(REPEATS):
        for name, (sc, law) in configs.items():
            row = step_costs(sc, law)
            if name not in best or row["total"] < best[name]["total"]:
                best[name] = row
    return best


def filterpy_cost() -> float | None:
    try:
        from filterpy.kalman import ExtendedKalmanFilter
    except ImportError:
        return None
    ekf = ExtendedKalmanFilter(dim_x=8, dim_z=4)
    ekf.P *= 0.01
    ekf.R = np.eye(4) * 1e-4
    ekf.Q = np.eye(8) * 1e-6
    ekf.F = np.eye(8) + 0.01
    H = np.zeros((4, 8))
    H[:4, :4] = np.eye(4)
    z = np.zeros(4)

    def one():
        ekf.predict()
        ekf.update(z, lambda x: H, lambda x: H @ x)

    n = 2000
    return timeit.timeit(one, number=n) / n * 1e6


def main() -> None:
    field = load_scenario("path1_rear_field")
    rows = least_disturbed({
        "optimal_predictive, raw sensors (no estimator)": (field.with_changes(estimator={"kind": "none"}),
                                                           "optimal_predictive"),
        "optimal_predictive + estimator": (field, "optimal_predictive"),
        "optimal_preview (field grade) + estimator": (field, "optimal_preview"),
        "optimal_preview (field grade) + estimator, front": (
            field.with_changes(implement={"longitudinal": 2.0, "lateral": -0.5}), "optimal_preview"),
    })
    ref = rows["optimal_predictive, raw sensors (no estimator)"]["total"]
    print(f"Per control step on path1_rear_field ({platform.machine()}, CPython {platform.python_version()}; "
          f"median of the least disturbed of {REPEATS} runs, µs):\n")
    print("| what | estimator | law | estimator + law (p99) | × paper's law alone | steps a fix arrived in "
          "/ the others | the first step / the slowest |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, r in rows.items():
        print(f"| {name} | {r['estimator']:.0f} | {r['law']:.0f} | {r['total']:.0f} ({r['p99']:.0f}) | "
              f"{r['total'] / ref:.1f} | {r['fix_steps']:.0f} / {r['other_steps']:.0f} | "
              f"{r['first']:.0f} / {r['worst']:.0f} |")
    print("\n(The median of the whole run sits where the two kinds of step meet: at 20 Hz with 10 Hz fixes, "
          "about half the steps filter a fix.)")
    cost = filterpy_cost()
    if cost is not None:
        print(f"\nfilterpy ExtendedKalmanFilter, 8 states, 4 measurements: {cost:.0f} µs per predict + update "
              "(one of the estimator's steps does a propagation over up to 10 model steps, an update and the "
              "prediction over the dead time)")


if __name__ == "__main__":
    main()
