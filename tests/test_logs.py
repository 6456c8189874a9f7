"""Logged runs: reading CSV logs, evaluating them against a path, replaying a law on them."""

import math

import numpy as np
import pytest

from offset_tracking.geo import LocalFrame
from offset_tracking.logs import (LoggedRun, evaluate, evaluate_files, heading_from_track, read_log, replay, resample,
                                  speed_from_track)
from offset_tracking.path import Path, arc, straight
from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import LOG_COLUMNS, simulate
from offset_tracking.simulation import read_log as read_simulation_log
from offset_tracking.vehicle import Implement


@pytest.fixture(scope="module")
def rear_run():
    scenario = load_scenario("path1_rear")
    return scenario, simulate(scenario)


def assert_same_metrics(got, expected, tol):
    assert got.keys() == expected.keys()
    for segment, stats in expected.items():
        assert got[segment]["n"] == stats["n"], segment
        for key, value in stats.items():
            assert got[segment][key] == pytest.approx(value, abs=tol), (segment, key)


# ---- evaluation -----------------------------------------------------------------------------


def test_csv_end_to_end_gives_the_simulation_metrics(rear_run, tmp_path):
    scenario, result = rear_run
    result.write_csv(tmp_path / "run.csv")
    run = read_log(tmp_path / "run.csv")
    assert np.array_equal(run.steering, result.log["steering_measured"])  # what the controller saw
    assert any("speed" in w for w in run.warnings)  # the simulator's log has no speed column
    ev = evaluate(run, result.path, scenario.implement_point())
    assert_same_metrics(ev.metrics, result.metrics, 1e-12)
    assert ev.in_metrics.all() and not [w for w in ev.warnings if "speed" not in w]
    np.testing.assert_allclose(ev.log["implement_error"], result.log["implement_error"], atol=1e-12)
    for key in ("s", "lateral_error", "heading_error", "implement_s", "implement_x", "implement_y"):
        np.testing.assert_allclose(ev.log[key], result.log[key], atol=1e-12, err_msg=key)


def test_evaluation_writes_a_log_both_readers_read_and_the_simulation_figure(rear_run, tmp_path):
    scenario, result = rear_run
    ev = evaluate(LoggedRun.from_result(result), result.path, scenario.implement_point(), name="field")
    written = ev.write(tmp_path)
    assert [p.name for p in written] == ["field_evaluated.csv", "field_evaluation.json", "field_evaluation.png"]
    assert all(p.stat().st_size > 0 for p in written)
    again = read_simulation_log(written[0])
    assert set(again) == set(LOG_COLUMNS)
    np.testing.assert_array_equal(again["implement_error"], ev.log["implement_error"])
    assert np.isnan(again["rear_slip"]).all()  # unknown in a log: NaN, not a made-up 0
    rerun = read_log(written[0])
    np.testing.assert_array_equal(rerun.speed, ev.log["speed"])


def test_exact_implement_error_on_a_concentric_circle_closed_form():
    radius, lateral = 12.0, 0.3
    path = Path.from_primitives([arc(radius, 30.0, "left", "C")])
    implement = Implement(-1.5, 0.4)
    r = radius - lateral  # O runs 0.3 m left of the path, heading along it
    phi = np.linspace(0.2, 2.2, 60)
    x, y = r * np.sin(phi), radius - r * np.cos(phi)  # the arc starts at (0, 0) heading +x, centre (0, R)
    run = LoggedRun(phi, x, y, phi)
    ev = evaluate(run, path, implement)
    expected = radius - math.hypot(r - implement.lateral, implement.longitudinal)
    np.testing.assert_allclose(ev.log["implement_error"], expected, atol=1e-9)
    np.testing.assert_allclose(ev.log["lateral_error"], lateral, atol=1e-9)
    assert ev.metrics["C"]["max_abs"] == pytest.approx(abs(expected), abs=1e-9)


def test_samples_off_the_ends_of_the_path_stay_in_the_log_not_in_the_metrics():
    path = Path.from_primitives([straight(10.0, "L")])
    x = np.linspace(-3.0, 13.0, 161)
    run = LoggedRun(np.arange(161) * 0.1, x, np.full(161, 0.2), np.zeros(161))
    implement = Implement(1.0, 0.0)
    ev = evaluate(run, path, implement)
    s_i = x + 1.0
    np.testing.assert_array_equal(ev.in_metrics, (s_i >= -1e-6) & (s_i <= 10.0 + 1e-6))
    assert np.isfinite(ev.log["implement_error"]).all()
    assert ev.metrics["all"]["n"] == ev.in_metrics.sum()
    assert any("past the end" in w for w in ev.warnings)


def test_a_log_far_from_the_path_says_so():
    path = Path.from_primitives([straight(10.0, "L")])
    run = LoggedRun([0.0, 1.0], [100.0, 101.0], [0.0, 0.0], [0.0, 0.0])
    ev = evaluate(run, path, Implement(1.0))
    assert math.isnan(ev.metrics["all"]["max_abs"])
    assert any("frame" in w for w in ev.warnings)


def test_pose_offset_moves_an_antenna_log_to_the_rear_axle(rear_run, tmp_path):
    scenario, result = rear_run
    antenna = Implement(0.7, 0.25)  # the GNSS antenna, in the robot frame
    log = result.log
    ax, ay = zip(*(antenna.position(LoggedRun.from_result(result).pose(i)) for i in range(len(log["t"]))))
    np.savetxt(tmp_path / "antenna.csv", np.column_stack([log["t"], ax, ay, log["heading"]]), delimiter=",",
               header="time,east,north,yaw", comments="")
    run = read_log(tmp_path / "antenna.csv", pose_offset=(0.7, 0.25))
    np.testing.assert_allclose(run.x, log["x"], atol=1e-9)
    ev = evaluate(run, result.path, scenario.implement_point())
    assert_same_metrics(ev.metrics, result.metrics, 1e-9)


# ---- CSV reading ------------------------------------------------------------------------------


def test_generic_csv_names_degrees_and_column_overrides(tmp_path):
    (tmp_path / "a.csv").write_text("# exported by a logger\nTime,X,Y,Yaw_deg,steering,v,mode\n"
                                    "10.0,0,0,90,0.1,1.2,auto\n10.5,0,0.6,90,0.2,1.2,auto\n", encoding="utf-8")
    run = read_log(tmp_path / "a.csv")
    np.testing.assert_allclose(run.t, [0.0, 0.5])
    assert run.start_time == 10.0
    np.testing.assert_allclose(run.heading, math.pi / 2)
    np.testing.assert_allclose(run.steering, [0.1, 0.2])
    np.testing.assert_allclose(run.speed, 1.2)
    assert run.warnings == []
    run = read_log(tmp_path / "a.csv", columns={"speed": "steering"})
    np.testing.assert_allclose(run.speed, [0.1, 0.2])


def test_latitude_longitude_csv_in_a_given_frame(rear_run, tmp_path):
    _, result = rear_run
    frame = LocalFrame.around(45.77, 3.08)
    lat, lon = frame.to_geographic(result.log["x"], result.log["y"])
    rows = np.column_stack([result.log["t"], lat, lon, result.log["heading"]])
    np.savetxt(tmp_path / "geo.csv", rows, delimiter=",", header="t,latitude,longitude,heading", comments="",
               fmt="%.12f")
    run = read_log(tmp_path / "geo.csv", frame=frame)
    assert run.frame == frame
    np.testing.assert_allclose(run.x, result.log["x"], atol=1e-6)
    np.testing.assert_allclose(run.y, result.log["y"], atol=1e-6)


@pytest.mark.parametrize("text, match", [
    ("x,y\n0,0\n", r"no time column.*t, time, timestamp.*header has: x, y"),
    ("t,heading\n0,0\n", r"no position"),
    ("t,x,y,heading\n0,0,0,0\n1,zero,0,0\n", r"row 3, column 'x': not a number: 'zero'"),
    ("t,x,y,heading\n1,0,0,0\n0,1,0,0\n", r"time goes backwards at sample 1"),
    ("t,x,y\n", r"no data rows"),
])
def test_unusable_csv_is_refused_naming_file_row_and_column(tmp_path, text, match):
    (tmp_path / "bad.csv").write_text(text, encoding="utf-8")
    with pytest.raises(ValueError, match=match) as info:
        read_log(tmp_path / "bad.csv")
    assert "bad.csv" in str(info.value)


def test_unknown_column_override_and_missing_file(tmp_path):
    (tmp_path / "a.csv").write_text("t,x,y,heading\n0,0,0,0\n", encoding="utf-8")
    with pytest.raises(ValueError, match="column 'psi' \\(given for heading\\)"):
        read_log(tmp_path / "a.csv", columns={"heading": "psi"})
    with pytest.raises(ValueError, match="unknown role"):
        read_log(tmp_path / "a.csv", columns={"yawrate": "x"})
    with pytest.raises(FileNotFoundError, match="nope.csv"):
        read_log(tmp_path / "nope.csv")


# ---- track signals and resampling -------------------------------------------------------------


def test_heading_and_speed_from_a_circular_track_closed_form():
    radius, omega, dt = 7.0, 0.2, 0.1
    t = np.arange(200) * dt
    phi = omega * t
    x, y = radius * np.sin(phi), radius * (1 - np.cos(phi))
    heading = heading_from_track(x, y)
    # the chord between the neighbours of a sample is parallel to the tangent at it
    np.testing.assert_allclose(heading[1:-1], phi[1:-1], atol=1e-12)
    speed = speed_from_track(t, x, y)
    np.testing.assert_allclose(speed[1:-1], radius * math.sin(omega * dt) / dt, rtol=1e-12)


def test_heading_from_track_holds_through_a_stop():
    x = np.array([0.0, 1.0, 2.0, 2.0, 2.0, 2.0, 3.0, 4.0])
    heading = heading_from_track(x, np.zeros_like(x))
    np.testing.assert_allclose(heading, 0.0)
    with pytest.raises(ValueError, match="never moves"):
        heading_from_track(np.zeros(5), np.zeros(5))


def test_resample_interpolates_unwraps_and_never_extrapolates_nor_bridges_gaps():
    ts = np.array([0.0, 1.0, 2.0, 5.0, 6.0])
    v = np.array([3.0, -3.0, -2.9, 0.0, 1.0])
    got = resample(ts, v, np.array([-0.5, 0.5, 1.5, 3.0, 5.5, 6.5]), angle=True, max_gap=1.5)
    two_pi = 2 * math.pi
    assert math.isnan(got[0]) and math.isnan(got[3]) and math.isnan(got[5])
    assert got[1] == pytest.approx(0.5 * (3.0 + (-3.0 + two_pi)))  # across ±π, not through 0
    assert got[2] == pytest.approx(-2.95 + two_pi)
    assert got[4] == pytest.approx(0.5 + two_pi)  # continuous with the unwrapped samples before


# ---- replay -----------------------------------------------------------------------------------


@pytest.mark.parametrize("name, law", [
    ("path1_rear", None), ("path1_front", None), ("path1_rear", "optimal_preview"),
    ("path1_rear", "optimal_predictive_slip"), ("path1_front", "pure_pursuit_offset"),
])
def test_replaying_a_simulated_log_reproduces_the_simulation_commands(name, law):
    scenario = load_scenario(name)
    controller = scenario.build_controller(scenario.params_for(law) if law else None)
    result = simulate(scenario, controller)
    rep = replay(LoggedRun.from_result(result), result.path, scenario.implement_point(), controller)
    assert len(rep.log["t"]) == len(result.log["t"])
    np.testing.assert_allclose(rep.log["steering_command"], result.log["steering_command"], rtol=0, atol=1e-9)
    assert rep.command_difference() <= 1e-9
    assert list(rep.log["status"]) == list(result.log["status"])
    np.testing.assert_allclose(rep.log["implement_error"], result.log["implement_error"], atol=1e-12)


def test_replay_by_law_name_needs_the_geometry_and_matches_the_scenario_controller(rear_run):
    scenario, result = rear_run
    run, implement = LoggedRun.from_result(result), scenario.implement_point()
    with pytest.raises(ValueError, match="needs geometry"):
        replay(run, result.path, implement, "optimal_predictive")
    with pytest.raises(ValueError, match="unknown law 'nope'"):
        replay(run, result.path, implement, "nope", geometry=scenario.geometry())
    rep = replay(run, result.path, implement, "optimal_predictive", geometry=scenario.geometry())
    assert rep.command_difference() <= 1e-12  # the paper's gains are the scenario's
    slower = replay(run, result.path, implement, "optimal_predictive", geometry=scenario.geometry(),
                    params={"convergence_rate": 0.05})
    assert slower.command_difference() > 1e-3
    with pytest.raises(ValueError, match="built for"):
        replay(run, result.path, Implement(1.0), scenario.build_controller())


def test_replay_at_a_faster_rate_holds_the_latest_pose_and_ages_it(rear_run):
    scenario, result = rear_run
    run = LoggedRun.from_result(result)
    rep = replay(run, result.path, scenario.implement_point(), scenario.build_controller(), period=0.025,
                 stale_after=0.01)
    n = len(run)
    assert len(rep.log["t"]) == 2 * n - 1
    np.testing.assert_array_equal(rep.log["sample"], np.arange(2 * n - 1) // 2)
    np.testing.assert_allclose(rep.log["measurement_age"][1::2], 0.025, atol=1e-12)
    np.testing.assert_allclose(rep.log["measurement_age"][0::2], 0.0, atol=1e-12)
    assert set(rep.log["status"][1::2]) == {"stale_input"}  # 25 ms old > 10 ms allowed: held
    np.testing.assert_array_equal(rep.log["steering_command"][1::2], rep.log["steering_command"][0:-1:2])


def test_replay_log_is_written_as_csv(rear_run, tmp_path):
    scenario, result = rear_run
    rep = replay(LoggedRun.from_result(result), result.path, scenario.implement_point(), scenario.build_controller())
    rep.write_csv(tmp_path / "replay.csv")
    back = read_log(tmp_path / "replay.csv")  # t, steering_measured, speed, steering_command, status
    np.testing.assert_array_equal(back.steering_command, rep.log["steering_command"])
    assert list(back.status) == list(rep.log["status"])


# ---- from files -------------------------------------------------------------------------------


def test_evaluate_files_puts_the_log_in_the_frame_of_the_path(rear_run, tmp_path):
    scenario, result = rear_run
    frame = LocalFrame.around(45.77, 3.08)
    s = np.arange(0.0, result.path.length + 0.05, 0.1)
    pts = result.path.sample(s)
    lat, lon = frame.to_geographic(pts["x"], pts["y"])
    np.savetxt(tmp_path / "path_geo.csv", np.column_stack([lat, lon]), delimiter=",", header="lat,lon",
               comments="", fmt="%.12f")
    np.savetxt(tmp_path / "path_xy.csv", np.column_stack([pts["x"], pts["y"]]), delimiter=",", header="x,y",
               comments="")
    log_lat, log_lon = frame.to_geographic(result.log["x"], result.log["y"])
    np.savetxt(tmp_path / "log_geo.csv", np.column_stack([result.log["t"], log_lat, log_lon, result.log["heading"]]),
               delimiter=",", header="t,latitude,longitude,heading", comments="", fmt="%.12f")
    result.write_csv(tmp_path / "log_xy.csv")
    implement = scenario.implement_point()
    # the path's own frame is around its first point, not `frame`: the log must follow it
    geo = evaluate_files(tmp_path / "log_geo.csv", tmp_path / "path_geo.csv", implement)
    xy = evaluate_files(tmp_path / "log_xy.csv", tmp_path / "path_xy.csv", implement)
    for ev in (geo, xy):
        # the path is refitted from points 0.1 m apart: millimetres, not more
        assert ev.metrics["all"]["max_abs"] == pytest.approx(result.metrics["all"]["max_abs"], abs=2e-3)
        assert ev.metrics["all"]["median_abs"] == pytest.approx(result.metrics["all"]["median_abs"], abs=2e-3)
    assert geo.run.frame is not None and geo.name == "log_geo"
    with pytest.raises(ValueError, match="latitude/longitude but .*path_xy.csv is in local x/y"):
        evaluate_files(tmp_path / "log_geo.csv", tmp_path / "path_xy.csv", implement)
    mixed = evaluate_files(tmp_path / "log_xy.csv", tmp_path / "path_geo.csv", implement)
    assert any("taken to be in the path's local frame" in w for w in mixed.warnings)
