"""`offset-tracking reproduce --quick`: the report is written, and its numbers are the ones of
independent single runs (not just of its own tables)."""

from __future__ import annotations

import csv
import json
import re

import numpy as np
import pytest
from typer.testing import CliRunner

from offset_tracking.cli import app
from offset_tracking.controllers import LAWS
from offset_tracking.studies.reproduce import PAPER_CLAIMS, TABLE2, TABLE2_STEP, field_plant
from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate

SEEDS = 2  # --quick


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    res = CliRunner().invoke(app, ["reproduce", "--quick", "--out", str(out), "--workers", "2"])
    assert res.exit_code == 0, res.output
    text = (out / "report.md").read_text(encoding="utf-8")
    results = json.loads((out / "results.json").read_text(encoding="utf-8"))
    return out, text, results, res.output


def _table_after(text: str, heading: str) -> list[list[str]]:
    """The cells of the first Markdown table after the line ``heading``."""
    lines = text.splitlines()
    i = lines.index(heading)
    while not lines[i].startswith("|"):
        i += 1
    rows = []
    for line in lines[i + 2:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]])
    return rows


def _peak_and_median(scenario, seeds):
    runs = [simulate(scenario.with_changes(simulation={"seed": s})) for s in seeds]
    return (float(np.median([r.metrics["all"]["max_abs"] for r in runs])),
            float(np.median([r.metrics["all"]["median_abs"] for r in runs])))


def _with_params(scenario, params: dict):
    return scenario.with_changes(controller=params) if params["law"] == scenario.controller.law else \
        scenario.model_copy(update={"controller": LAWS[params["law"]][0](**params)})


def test_report_and_figures_are_written(report):
    out, text, _, output = report
    for name in ("exp1_paper_ideal.png", "exp1_paper_field.png", "exp1_tuned_ideal.png", "exp2_horizon.png",
                 "exp2_path.png"):
        assert f"]({name})" in text
        assert (out / name).stat().st_size > 20_000
    for name in ("exp1.csv", "exp2.csv", "exp2_fixed_gains.csv"):
        assert (out / name).exists()
    assert "Comparison with the paper's statements" in text and "report written" in output


def test_experiment1_numbers_are_those_of_independent_runs(report):
    _, text, results, _ = report
    tuned = results["tuned"]
    for plant, heading in (("ideal", "### Ideal plant"), ("field", f"### Field plant (median over {SEEDS} seeds)")):
        rows = _table_after(text, heading)
        assert len(rows) == 12  # 2 sides × 2 gain sets × 3 methods
        for side, gains, method, peak, *rest in rows:
            base = load_scenario(f"path1_{side}")
            params = base.params_for(method).model_dump() if gains == "paper" else tuned[side][method]["params"]
            sc = _with_params(base if plant == "ideal" else field_plant(base), params)
            p, m = _peak_and_median(sc, [0] if plant == "ideal" else range(SEEDS))
            median_cell = rest[1] if plant == "field" else rest[0]
            assert peak == f"{p:.4f}", (plant, side, gains, method)
            assert median_cell == f"{m:.4f}", (plant, side, gains, method)


def test_experiment2_numbers_and_best_horizon_are_those_of_independent_runs(report):
    _, text, results, _ = report
    rows = _table_after(text, "## Experiment 2: the prediction horizon on path 2")
    assert [float(r[0]) for r in rows] == list(TABLE2)
    base = load_scenario("path2_rear")
    ideal = {}
    for r in rows:
        h = float(r[0])
        lam, k = TABLE2[h]
        assert (float(r[1]), float(r[2])) == (lam, k)
        sc = base.with_changes(controller={"horizon": h, "convergence_rate": lam, "heading_gain": k,
                                           "horizon_step": TABLE2_STEP})
        _, ideal[h] = _peak_and_median(sc, [0])
        assert r[3].split()[0] == f"{ideal[h]:.4f}"
        if h in (1.0, 2.0):  # the field column for two horizons (each costs SEEDS runs)
            _, field_med = _peak_and_median(field_plant(sc), range(SEEDS))
            assert r[6].split()[0] == f"{field_med:.4f}"
    best = min(ideal, key=ideal.get)
    assert results["best_horizon"]["ideal"] == best
    assert f"ideal plant {best:.1f} m" in text
    assert "**(best)**" in next(r[3] for r in rows if float(r[0]) == best)


def test_claims_quote_the_tables_and_apply_their_criteria(report):
    out, text, results, _ = report
    exp1 = {(r["side"], r["plant"], r["gains"], r["method"]): r for r in results["exp1"]}
    claims = results["claims"]
    assert {c["claim"] for c in claims} == set(PAPER_CLAIMS)
    for c in claims:
        side, plant, *method = [w.strip() for w in c["where"].split(",")]
        if c["claim"] == "peak_optimal":
            assert c["ours_text"] == f"{exp1[(side, plant, 'paper', 'optimal_predictive')]['max_abs']:.3f} m"
        elif c["claim"] == "peak_others":
            assert c["ours_text"] == f"{exp1[(side, plant, 'paper', method[0])]['max_abs']:.3f} m"
        elif c["claim"] == "best_horizon":
            assert c["ours"] == results["best_horizon"][plant]
        if c["claim"] != "median_zero":
            lo, hi = PAPER_CLAIMS[c["claim"]][1]
            assert c["verdict"] == ("agrees" if lo <= c["ours"] <= hi else "disagrees")
        # every claim is in the report's comparison table, verdict included
        assert re.search(re.escape(c["where"]) + r" \| " + re.escape(c["ours_text"].replace("|", "\\|")) +
                         r" \| .* \| " + c["verdict"], text), c
    # disagreements are spelled out
    for c in claims:
        if c["verdict"] == "disagrees":
            assert f"{c['where']}: we get {c['ours_text'].replace('|', chr(92) + '|')}" in text
    # the CSV tables are the JSON's
    with (out / "exp2.csv").open(newline="") as fh:
        table = list(csv.DictReader(fh))
    assert [float(r["median_abs"]) for r in table] == [r["median_abs"] for r in results["exp2"]]
