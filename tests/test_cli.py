import csv
import json
import re

import numpy as np

import pytest
from typer.testing import CliRunner

from offset_tracking.cli import app

runner = CliRunner()


@pytest.mark.parametrize("args", [[], ["simulate"], ["demo"], ["compare"], ["tune"], ["laws"], ["scenario"],
                                  ["scenario", "list"], ["scenario", "show"], ["monte-carlo"], ["sweep"],
                                  ["scorecard"], ["reproduce"], ["evaluate"], ["replay"], ["export-bag"], ["path"],
                                  ["path", "import"], ["path", "info"]])
def test_every_command_has_help(args):
    result = runner.invoke(app, args + ["--help"])
    assert result.exit_code == 0, result.output
    assert "Usage" in result.output


def test_simulate_a_builtin_scenario_writes_log_figure_and_metrics(tmp_path):
    result = runner.invoke(app, ["simulate", "path1_front", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    for suffix in ("csv", "png", "json"):
        assert (tmp_path / f"path1_front.{suffix}").stat().st_size > 0
    summary = json.loads((tmp_path / "path1_front.json").read_text())
    assert summary["termination"] == "end"
    assert set(summary["metrics_m"]) == {"all", "L1", "C1", "C2", "L2"}
    assert "C2" in result.output


def test_simulate_a_bad_scenario_fails_with_the_field_named(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('name = "bad"\n[path]\nsegments = [{ type = "straight", length = -1 }]\n', encoding="utf-8")
    result = runner.invoke(app, ["simulate", str(f), "--out", str(tmp_path)])
    assert result.exit_code == 2
    assert "path.segments[0].length" in result.output
    assert "implement: missing required field" in result.output


def test_scenario_show_prints_valid_toml(tmp_path):
    result = runner.invoke(app, ["scenario", "show", "path1_rear"])
    assert result.exit_code == 0
    f = tmp_path / "copy.toml"
    f.write_text(result.output, encoding="utf-8")
    assert runner.invoke(app, ["simulate", str(f), "--out", str(tmp_path), "--no-figure"]).exit_code == 0
    assert runner.invoke(app, ["scenario", "show", "nope"]).exit_code == 2


def test_demo_writes_figures_and_summary(tmp_path):
    result = runner.invoke(app, ["demo", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    for name in ("validation.png", "classics.png", "trajectories.png", "summary.md", "summary.json",
                 "path1_rear.csv", "path1_front.png", "path1_rear_compare.csv"):
        assert (tmp_path / name).stat().st_size > 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert {"front", "rear"} == set(summary)
    assert summary["rear"]["metrics_m"]["all"]["max_abs"] < 0.3
    methods = {r["method"] for r in summary["rear"]["comparison"]}
    assert {"optimal_predictive", "backstepping", "lateral_servoing", "nmpc", "offline_optimum"} <= methods
    assert "offline_optimum" in (tmp_path / "summary.md").read_text()


def test_compare_writes_figure_and_tables(tmp_path):
    result = runner.invoke(app, ["compare", "path1_front", "--controllers", "optimal_predictive,backstepping",
                                 "--no-optimum", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    for suffix in ("png", "csv", "md"):
        assert (tmp_path / f"path1_front_compare.{suffix}").stat().st_size > 0
    assert "backstepping" in (tmp_path / "path1_front_compare.md").read_text()
    bad = runner.invoke(app, ["compare", "path1_front", "--controllers", "magic", "--out", str(tmp_path)])
    assert bad.exit_code == 2 and "unknown law" in bad.output


def test_tune_prints_a_controller_table(tmp_path):
    result = runner.invoke(app, ["tune", "path1_front", "--law", "backstepping", "--budget", "12",
                                 "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert '[controller]' in result.output and 'law = "backstepping"' in result.output
    assert (tmp_path / "path1_front_tuned_backstepping.toml").exists()


def test_laws_reference_is_current():
    from pathlib import Path

    result = runner.invoke(app, ["laws"])
    assert result.exit_code == 0
    assert "## `nmpc`" in result.output and "`lateral_gain`" in result.output
    docs = Path(__file__).resolve().parents[1] / "docs" / "laws.md"
    assert docs.read_text(encoding="utf-8") == result.output, "regenerate: offset-tracking laws > docs/laws.md"


def test_evaluate_replay_and_export_bag_commands(tmp_path):
    from offset_tracking.io.paths import save_path_csv
    from offset_tracking.scenario import load_scenario

    bag = tmp_path / "bag"
    res = runner.invoke(app, ["export-bag", "path1_rear", str(bag), "--storage", "mcap", "--origin", "45.77,3.08"])
    assert res.exit_code == 0, res.output
    assert (bag / "metadata.yaml").exists()
    save_path_csv(load_scenario("path1_rear").build_path(), tmp_path / "path.csv")
    res = runner.invoke(app, ["evaluate", str(bag), "--path", str(tmp_path / "path.csv"), "--implement=-2.0,-0.5",
                              "--out", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    assert "max |e_I|" in res.output and "pose /odom" in res.output
    for name in ("bag_evaluated.csv", "bag_evaluation.json", "bag_evaluation.png"):
        assert (tmp_path / "out" / name).stat().st_size > 0
    # the evaluation's numbers are the simulation's (the path went through a CSV file and back)
    from offset_tracking.simulation import simulate

    truth = simulate(load_scenario("path1_rear")).metrics
    evaluated = json.loads((tmp_path / "out" / "bag_evaluation.json").read_text())
    metrics = evaluated.get("metrics_m", evaluated.get("metrics"))
    for segment in ("all", "C1", "C2"):
        for key in ("max_abs", "median_abs", "rms"):
            assert abs(metrics[segment][key] - truth[segment][key]) < 1e-6, (segment, key)
    res = runner.invoke(app, ["evaluate", str(bag), "--path", str(tmp_path / "path.csv"), "--implement", "-2.0"])
    assert res.exit_code == 2 and "2 comma-separated numbers" in res.output
    res = runner.invoke(app, ["evaluate", str(bag), "--path", str(tmp_path / "path.csv"), "--implement=-2,-0.5",
                              "--topic", "pose=/nope"])
    assert res.exit_code == 2 and "no topic '/nope'" in res.output
    res = runner.invoke(app, ["replay", str(bag), "--scenario", "path1_rear", "--out", str(tmp_path / "out"),
                              "--law", "optimal_preview", "--bag", str(tmp_path / "replay_bag")])
    assert res.exit_code == 0, res.output
    assert "max |replayed − logged command|" in res.output and (tmp_path / "out" / "bag_replay.csv").exists()
    # the replay's bag carries the law's commands and the errors it saw, as its CSV does
    from offset_tracking.io.logs import read_log

    with (tmp_path / "out" / "bag_replay.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    back = read_log(tmp_path / "replay_bag")
    assert len(back) == len(rows)
    commands = np.array([float(r["steering_command"]) for r in rows])
    assert np.allclose(back.steering_command, commands, atol=1e-6)  # float32 in AckermannDrive
    assert not np.allclose(commands, np.array([float(r["logged_command"]) for r in rows]), atol=1e-3)


def test_path_import_and_info_commands(tmp_path):
    from offset_tracking.geometry.geo import LocalFrame
    from offset_tracking.scenario import load_scenario

    # path 1 written as latitude/longitude near Clermont-Ferrand, read back through the CLI
    path = load_scenario("path1_rear").build_path()
    s = np.arange(0.0, path.length, 0.2)
    xy = np.array([path.position(v) for v in s])
    frame = LocalFrame.around(45.77, 3.08)
    lat, lon = frame.to_geographic(xy[:, 0], xy[:, 1])
    src = tmp_path / "pass.csv"
    src.write_text("latitude,longitude\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(lat, lon)))
    res = runner.invoke(app, ["path", "info", str(src)])
    assert res.exit_code == 0, res.output
    length = float(re.search(r"length\D*([0-9.]+) m", res.output).group(1))
    assert abs(length - s[-1]) < 0.03, res.output  # the recording ends at s[-1]
    out = tmp_path / "fitted.geojson"
    res = runner.invoke(app, ["path", "import", str(src), "--out", str(out), "--frame", "utm"])
    assert res.exit_code == 0 and out.exists(), res.output
    res = runner.invoke(app, ["path", "import", str(src), "--frame", "lambert"])
    assert res.exit_code == 2 and "--frame" in res.output
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    res = runner.invoke(app, ["path", "info", str(empty)])
    assert res.exit_code == 2 and "empty.csv" in res.output


def test_replay_against_a_path_file(tmp_path):
    """replay --path reads the path from a file (any format) instead of the scenario's; the paper's law
    replayed on its own simulated log commands what it commanded."""
    from offset_tracking.io.paths import save_path_csv
    from offset_tracking.scenario import load_scenario
    from offset_tracking.simulation import simulate

    sc = load_scenario("path1_rear")
    run = simulate(sc)
    run.write_csv(tmp_path / "log.csv")
    save_path_csv(run.path, tmp_path / "path.csv")
    res = runner.invoke(app, ["replay", str(tmp_path / "log.csv"), "--scenario", "path1_rear", "--path",
                              str(tmp_path / "path.csv"), "--out", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    with (tmp_path / "out" / "log_replay.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    diff = np.array([abs(float(r["steering_command"]) - float(r["logged_command"])) for r in rows])
    # the path went through a CSV file and was fitted again: equal but at the curvature jumps, which the
    # law reads s_h ahead (0.08 rad for a step or two there)
    assert len(rows) == len(run.log["t"]) and np.percentile(diff, 95) < 1e-3, np.percentile(diff, [50, 95, 100])
