import csv
import os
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
    from offset_tracking.scenario import load_scenario

    bag = tmp_path / "bag"
    res = runner.invoke(app, ["export-bag", "path1_rear", str(bag), "--storage", "mcap", "--origin", "45.77,3.08"])
    assert res.exit_code == 0, res.output
    assert (bag / "metadata.yaml").exists()
    res = runner.invoke(app, ["path", "export", "path1_rear", str(tmp_path / "path.csv")])  # the scenario's path
    assert res.exit_code == 0 and "58.000 m, segments L1, C1, C2, L2" in res.output, res.output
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
    assert res.exit_code == 2 and "2 comma-separated finite numbers" in res.output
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


def test_replay_runs_the_scenarios_estimator(tmp_path):
    """A field scenario's logged run is replayed through its estimator unless --estimator none."""
    from offset_tracking.scenario import load_scenario
    from offset_tracking.simulation import simulate

    simulate(load_scenario("path1_rear_field").with_changes(simulation={"max_time": 3.0})).write_csv(tmp_path / "log.csv")
    args = ["replay", str(tmp_path / "log.csv"), "--scenario", "path1_rear_field", "--out", str(tmp_path / "out")]
    res = runner.invoke(app, args)
    assert res.exit_code == 0 and "through the estimator" in res.output, res.output
    res = runner.invoke(app, [*args, "--estimator", "none"])
    assert res.exit_code == 0 and "through the estimator" not in res.output, res.output
    res = runner.invoke(app, [*args, "--estimator", "kalman"])
    assert res.exit_code == 2 and "--estimator must be" in res.output, res.output


# ---- bad input at the command line: refused before any work, with a message, exit 2 ---------------------

@pytest.fixture
def no_simulation(monkeypatch):
    """Any closed-loop run started from now on fails the test (its robot cannot be built)."""
    import offset_tracking.simulation as simulation_module

    def refuse(*args, **kwargs):
        raise AssertionError("a simulation started")

    monkeypatch.setattr(simulation_module, "Robot", refuse)


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    """A simulated log (CSV) and the path it follows (CSV), for evaluate and replay."""
    from offset_tracking.io.paths import save_path_csv
    from offset_tracking.scenario import load_scenario
    from offset_tracking.simulation import simulate

    folder = tmp_path_factory.mktemp("logged")
    run = simulate(load_scenario("path1_rear"))
    run.write_csv(folder / "run.csv")
    save_path_csv(run.path, folder / "path.csv")
    return folder


def _refused(args, message, code=2):
    result = runner.invoke(app, [str(a) for a in args])
    assert result.exit_code == code, (args, result.output, result.exception)
    assert isinstance(result.exception, SystemExit), result.exception  # a message, never a traceback
    assert message in result.output, (args, result.output)
    return result


@pytest.mark.parametrize("command", [
    ["simulate", "path1_rear"], ["compare", "path1_rear", "--no-optimum"],
    ["tune", "path1_rear", "--law", "backstepping", "--budget", "10"],
    ["monte-carlo", "path1_rear", "--runs", "2", "--workers", "1"], ["demo", "--no-optimum"],
    ["sweep", "path1_rear", "-p", "controller.horizon=1,2", "--workers", "1", "--no-cache"],
    ["reproduce", "--quick"], ["evaluate", "{log}/run.csv", "--path", "{log}/path.csv", "--implement=-2,-0.5"],
    ["replay", "{log}/run.csv", "--scenario", "path1_rear"],
], ids=lambda c: c[0])
def test_an_output_that_cannot_be_written_is_refused_before_the_work(command, tmp_path, logged, no_simulation):
    """--out naming a file, or a folder inside a file: 'cannot write OUT: reason', before a single run
    (a traceback after a whole tuning, Monte Carlo or sweep before)."""
    command = [c.replace("{log}", str(logged)) for c in command]
    (tmp_path / "taken").write_text("a file")
    _refused([*command, "--out", tmp_path / "taken"], f"cannot write {tmp_path / 'taken'}: a file of that name exists")
    _refused([*command, "--out", tmp_path / "taken" / "sub"], f"cannot write {tmp_path / 'taken' / 'sub'}: ")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder")
def test_a_read_only_output_folder_is_refused_before_the_work(tmp_path, no_simulation):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        _refused(["tune", "path1_rear", "--law", "backstepping", "--out", folder], f"cannot write {folder}: Permission")
    finally:
        folder.chmod(0o700)


def test_an_error_while_writing_the_results_is_cannot_write_not_a_traceback(tmp_path, monkeypatch):
    from offset_tracking.simulation import RunResult

    def full(self, file):
        raise OSError(28, "No space left on device", str(file))

    monkeypatch.setattr(RunResult, "write_csv", full)
    _refused(["simulate", "path1_rear", "--out", tmp_path],
             f"error: cannot write {tmp_path / 'path1_rear.csv'}: No space left on device")


def test_a_command_never_overwrites_its_own_input(tmp_path, no_simulation):
    row = tmp_path / "row.csv"
    row.write_text("x,y\n" + "".join(f"{0.2 * k:.1f},0\n" for k in range(100)))
    before = row.read_bytes()
    _refused(["path", "import", row, "--out", row], f"cannot write {row}: it is an input of this command")
    _refused(["path", "import", row, "--out", tmp_path / "." / "row.csv"], "it is an input of this command")
    # a scenario named 'row' reading row.csv, simulated into its own folder, would write row.csv
    (tmp_path / "row.toml").write_text('name = "row"\n[path]\npoints_file = "row.csv"\n[implement]\n'
                                       'longitude = 0\nlongitudinal = -2.0\n[controller]\nlaw = "optimal_predictive"\n'
                                       .replace("longitude = 0\n", ""))
    _refused(["simulate", tmp_path / "row.toml", "--out", tmp_path], "it is an input of this command")
    assert row.read_bytes() == before


def test_options_are_checked_before_the_work_they_would_spoil(tmp_path, logged, no_simulation):
    (tmp_path / "bag").mkdir()
    _refused(["export-bag", "path1_rear", tmp_path / "bag"], f"the bag {tmp_path / 'bag'} exists already")
    _refused(["replay", logged / "run.csv", "--scenario", "path1_rear", "--out", tmp_path, "--bag", tmp_path / "bag"],
             f"--bag {tmp_path / 'bag'} exists already")
    assert not (tmp_path / "run_replay.csv").exists()
    _refused(["export-bag", "path1_rear", tmp_path / "new", "--storage", "zip"], "--storage must be 'mcap' or 'sqlite3'")
    _refused(["sweep", "path1_rear", "-p", "controller.horizon=1,2", "--no-cache", "--out", tmp_path,
              "--plot", "controller.heading_gain"], "--plot 'controller.heading_gain' is not a swept field")
    _refused(["sweep", "path1_rear", "-p", "controller.law=backstepping,stanley", "--no-cache", "--out", tmp_path,
              "--plot", "controller.law"], "its values are not numbers")
    assert not list(tmp_path.glob("*sweep*"))


@pytest.mark.parametrize("args, message", [
    (["simulate", "nope"], "cannot read scenario nope: no such file, and no built-in scenario of that name"),
    (["sweep", "path1_rear", "-p", "controller.horizon=1:2:1e9"], "1000000000 values, more than 10000"),
    (["sweep", "path1_rear", "-p", "controller.horizon=nan", "--no-cache"], "controller.horizon: must be finite (got nan)"),
    (["sweep", "path1_rear", "-p", "vehicle.wheelbase=true", "--no-cache"],
     "vehicle.wheelbase: must be a number, not a boolean (got true)"),
    (["sweep", "path1_rear", "-p", "controller.horizon=1:2:200", "--seeds", "200", "--no-cache"],
     "200 point(s) × 200 seed(s) = 40000 runs, more than 20000"),
    (["sweep", "path1_rear", "--seeds", "100000"], "less than or equal to 10000"),
    (["sweep", "path1_rear", "-p", "initial.implement_s=10,99", "--no-cache"], "initial.implement_s: 99 m is not on"),
    (["monte-carlo", "path1_rear", "--controllers", "magic"], "unknown law 'magic'"),
    (["tune", "path1_rear", "--law", "magic"], "unknown law 'magic'"),
    (["tune", "path1_rear", "--law", "backstepping", "--budget", "100000"], "budget must be 1 … 10000 simulations"),
    (["compare", "path1_rear", "--controllers", "magic"], "--controllers: unknown law(s) magic"),
    (["path", "import", "{log}/path.csv", "--noise", "nan"], "--noise: must be finite (got nan)"),
    (["path", "import", "{log}/path.csv", "--noise", "5"], "--noise: must be ≥ 0 and ≤ 1 (got 5)"),
    (["replay", "{log}/run.csv", "--scenario", "path1_rear", "--period", "nan"], "--period: must be finite (got nan)"),
    (["replay", "{log}/run.csv", "--scenario", "path1_rear", "--period", "0"], "--period: must be > 0 (got 0)"),
    (["replay", "{log}/run.csv", "--scenario", "path1_rear", "--period", "1e-9"],
     "period: 1e-09 s over the log's 57.8 s makes 57800000001 steps, more than 500000"),
    (["evaluate", "{log}/run.csv", "--path", "{log}/path.csv", "--implement=nan,0"], "2 comma-separated finite numbers"),
    (["evaluate", "{log}/run.csv", "--path", "{log}/path.csv", "--implement=-20,0"],
     "--implement: longitudinal: must be ≥ -10 (got -20.0)"),
    (["export-bag", "path1_rear", "{log}/new_bag", "--origin", "95,3"], "--origin: latitude must be finite and within"),
    (["path", "export", "path1_rear", "{log}/p.geojson"], "GeoJSON is in latitude/longitude: give --origin"),
])
def test_hostile_command_lines_exit_2_with_a_message(args, message, logged, no_simulation):
    _refused([a.replace("{log}", str(logged)) for a in args], message)


def test_a_latin1_path_file_and_a_binary_scenario_are_refused_naming_them(tmp_path):
    (tmp_path / "row.csv").write_bytes("x,y\n0,0\n# é\n1,0\n".encode("latin-1"))
    _refused(["path", "info", tmp_path / "row.csv"], f"{tmp_path / 'row.csv'}: line 3: not UTF-8 text (byte 0xe9)")
    (tmp_path / "s.toml").write_bytes(b"\x00\x01binary")
    _refused(["simulate", tmp_path / "s.toml"], f"{tmp_path / 's.toml'}: a binary file, not text")


def test_sweep_out_is_a_folder_and_no_two_commands_share_a_default_out(tmp_path):
    res = runner.invoke(app, ["sweep", "path1_rear", "-p", "controller.horizon=1.5,2.5", "--workers", "1",
                              "--no-cache", "--out", str(tmp_path), "--plot", "controller.horizon"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "path1_rear_sweep.csv").exists() and (tmp_path / "path1_rear_sweep.png").exists()
    import typer.main

    group = typer.main.get_command(app)
    defaults = {name: next(p.default for p in cmd.params if p.name == "out")
                for name, cmd in group.commands.items() if any(p.name == "out" for p in cmd.params)}
    assert len(set(map(str, defaults.values()))) == len(defaults), defaults  # each command its own results
    assert str(defaults["demo"]) == "out" and str(defaults["compare"]) == "out/compare"


def test_a_json_file_never_holds_nan(tmp_path):
    """A run stopped before some segments: their statistics are null in the JSON."""
    text = _scenario_text_with("[simulation]", "[simulation]\nmax_time = 5.0")
    (tmp_path / "short.toml").write_text(text)
    res = runner.invoke(app, ["simulate", str(tmp_path / "short.toml"), "--out", str(tmp_path), "--no-figure"])
    assert res.exit_code == 0, res.output
    summary = json.loads((tmp_path / "path1_rear.json").read_text(),
                         parse_constant=lambda c: pytest.fail(f"{c} in a JSON file"))
    assert summary["metrics_m"]["C2"]["max_abs"] is None and summary["termination"] == "timeout"


def _scenario_text_with(old, new):
    from offset_tracking.scenario import builtin_scenario_text

    text = builtin_scenario_text("path1_rear")
    assert old in text
    return text.replace(old, new, 1)


def test_help_says_what_the_commands_do():
    """Each command's summary is one line (the list of commands shows no broken sentences); tune's
    help keeps its [controller] and points to the list of laws; compare promises logs only with --logs; the demo's
    optimum time is today's."""
    import typer.main

    group = typer.main.get_command(app)

    def commands(g, prefix=""):
        for name, cmd in g.commands.items():
            yield prefix + name, cmd
            if hasattr(cmd, "commands"):
                yield from commands(cmd, prefix + name + " ")

    for name, cmd in commands(group):
        summary = (cmd.help or "").strip().split("\n\n")[0]
        assert summary and "\n" not in summary and len(summary) < 110, (name, summary)
    tune = runner.invoke(app, ["tune", "--help"], env={"COLUMNS": "200"}).output
    assert "[controller] table" in tune and "offset-tracking laws" in tune
    out_help = next(p.help for p in group.commands["compare"].params if p.name == "out")
    assert "log" not in out_help.replace("with --logs, the logs", "")  # logs only when --logs asks for them
    assert "7–20 s" in next(p.help for p in group.commands["demo"].params if p.name == "optimum")


def test_path_info_of_a_straight_has_no_radius(tmp_path):
    (tmp_path / "line.csv").write_text("x,y\n" + "".join(f"{0.2 * k:.1f},0\n" for k in range(100)))
    res = runner.invoke(app, ["path", "info", str(tmp_path / "line.csv")])
    assert res.exit_code == 0 and "none: a straight line" in res.output and "1000000000000" not in res.output
