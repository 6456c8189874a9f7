"""Logged runs: reading CSV logs, evaluating them against a path, replaying a law on them."""

import math

import numpy as np
import pytest
from pyproj import Geod

from offset_tracking.geometry.geo import LocalFrame
from offset_tracking.field.evaluate import evaluate, evaluate_files
from offset_tracking.field.replay import replay
from offset_tracking.geometry.geo import true_to_grid_heading
from offset_tracking.io.logs import read_log
from offset_tracking.io.run import LoggedRun, heading_from_track, resample, speed_from_track, unwrap_finite
from offset_tracking.geometry import Path, arc, straight
from offset_tracking.scenario import load_scenario
from offset_tracking.io.tables import LOG_COLUMNS
from offset_tracking.io.tables import read_log_columns as read_simulation_log
from offset_tracking.simulation import simulate
from offset_tracking.plant.vehicle import Implement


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
    ev = evaluate(run, result.path, scenario.implement)
    assert_same_metrics(ev.metrics, result.metrics, 1e-12)
    assert ev.in_metrics.all() and not [w for w in ev.warnings if "speed" not in w]
    np.testing.assert_allclose(ev.log["implement_error"], result.log["implement_error"], atol=1e-12)
    for key in ("s", "lateral_error", "heading_error", "implement_s", "implement_x", "implement_y"):
        np.testing.assert_allclose(ev.log[key], result.log[key], atol=1e-12, err_msg=key)


def test_evaluation_writes_a_log_both_readers_read_and_the_simulation_figure(rear_run, tmp_path):
    scenario, result = rear_run
    ev = evaluate(result.logged_run(), result.path, scenario.implement, name="field")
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


def test_a_log_far_from_the_path_says_so(tmp_path):
    path = Path.from_primitives([straight(10.0, "L")])
    run = LoggedRun([0.0, 1.0], [100.0, 101.0], [0.0, 0.0], [0.0, 0.0])
    ev = evaluate(run, path, Implement(1.0))
    assert math.isnan(ev.metrics["all"]["max_abs"])
    assert any("frame" in w for w in ev.warnings)
    # and its metrics file is JSON: the empty statistics are null, never NaN
    import json

    ev.write(tmp_path, figure=False)
    text = (tmp_path / "log_evaluation.json").read_text()
    summary = json.loads(text, parse_constant=lambda c: pytest.fail(f"{c} in a JSON file"))
    assert summary["metrics_m"]["all"]["max_abs"] is None


def test_a_log_beside_the_path_against_the_wrong_path_or_frame_warns():
    """The implement 13 m from the path over the whole run (the wrong path, or another frame): the
    metrics are computed, and a warning says how far and asks."""
    path = Path.from_primitives([straight(50.0, "L")])
    x = np.linspace(2.0, 40.0, 40)
    far = evaluate(LoggedRun(np.arange(40.0), x, np.full(40, 13.0), np.zeros(40)), path, Implement(-1.0))
    assert far.metrics["all"]["max_abs"] == pytest.approx(13.0)
    assert ("40 of 40 sample(s) have the implement more than 2 m from the path (up to 13 m): is it the right path, "
            "and the log in the path's frame?") in far.warnings
    near = evaluate(LoggedRun(np.arange(40.0), x, np.full(40, 0.3), np.zeros(40)), path, Implement(-1.0))
    assert not any("from the path" in w for w in near.warnings)


def test_pose_offset_moves_an_antenna_log_to_the_rear_axle(rear_run, tmp_path):
    scenario, result = rear_run
    antenna = Implement(0.7, 0.25)  # the GNSS antenna, in the robot frame
    log = result.log
    ax, ay = zip(*(antenna.position(result.logged_run().pose(i)) for i in range(len(log["t"]))))
    np.savetxt(tmp_path / "antenna.csv", np.column_stack([log["t"], ax, ay, log["heading"]]), delimiter=",",
               header="time,east,north,yaw", comments="")
    run = read_log(tmp_path / "antenna.csv", pose_offset=(0.7, 0.25))
    np.testing.assert_allclose(run.x, log["x"], atol=1e-9)
    ev = evaluate(run, result.path, scenario.implement)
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
    ("t,x,y,heading\n0,0,0,0\n1,zero,0,0\n", r"line 3, column 'x': not a number: 'zero'"),
    # the file's own line numbers: comment lines, a blank line and the header count
    ("# logger v2\n# robot 7\nt,x,y,heading\n\n0,0,0,0\n1,zero,0,0\n", r"line 6, column 'x': not a number: 'zero'"),
    ("# a comment\nt,x,y,heading\n1,0,0,0\n0,1,0,0\n", r"line 4: time goes backwards at sample 1 .*line 3"),
    ("# a comment\nt,x,y,heading\n0,0,0,0\n,1,0,0\n", r"line 4: no time \(column 't'\)"),
    ("t,x,y\n0,0,0\n", r"no heading logged, and a heading from the track needs at least two positions \(1 position"),
    ("t,x,y\n0,1,1\n1,1,1\n2,1,1\n", r"no heading logged, and cannot take the heading from the track: .*never moves"),
    ("t,lat,lon\n0,45.7,3.1\n", r"no heading logged, and a heading from the track needs at least two positions"),
    ("t,lat,lon\n0,45.7,3.1\n1,45.7,3.1\n", r"no heading logged, and cannot take the heading from the track"),
    ("t,lat,lon,heading\n0,45.7,3.1,0\n1,95,3.1,0\n", r"line 3: latitude, longitude \(95.0, 3.1\) is not a position"),
    ("t,lat,lon,heading\n0,45.7,3.1,0\n1,,3.1,0\n", r"line 3: latitude, longitude \(nan, 3.1\) is not a position"),
    ("t,x,y\n", r"no data rows"),
])
def test_unusable_csv_is_refused_naming_file_row_and_column(tmp_path, text, match):
    (tmp_path / "bad.csv").write_text(text, encoding="utf-8")
    with pytest.raises(ValueError, match=match) as info:
        read_log(tmp_path / "bad.csv")
    assert "bad.csv" in str(info.value)


def test_semicolon_and_tab_separated_logs_with_the_path_readers_column_names(tmp_path):
    # a spreadsheet export: ';' between columns, decimal commas, easting/northing
    (tmp_path / "semi.csv").write_text("# field 3\ntime;easting;northing;heading;steering\n"
                                       "0,0;10,5;20,0;1,5;0,01\n0,5;10,5;20,5;1,5;0,02\n", encoding="utf-8")
    run = read_log(tmp_path / "semi.csv")
    np.testing.assert_allclose(run.x, [10.5, 10.5])
    np.testing.assert_allclose(run.y, [20.0, 20.5])
    np.testing.assert_allclose(run.t, [0.0, 0.5])
    np.testing.assert_allclose(run.steering, [0.01, 0.02])
    frame = LocalFrame.around(45.77, 3.08)
    lat, lon = frame.to_geographic(np.array([0.0, 1.0]), np.array([0.0, 0.0]))
    (tmp_path / "tab.csv").write_text(f"t\tlat\tlong\n0\t{lat[0]:.12f}\t{lon[0]:.12f}\n1\t{lat[1]:.12f}\t{lon[1]:.12f}\n",
                                      encoding="utf-8")
    run = read_log(tmp_path / "tab.csv", frame=frame)
    np.testing.assert_allclose(run.x, [0.0, 1.0], atol=1e-6)  # 12 decimals of a degree: 0.1 µm
    np.testing.assert_allclose(run.heading, 0.0, atol=1e-6)  # from the track: due east
    # one-letter e / n columns (an error, a count) are not taken for a position
    (tmp_path / "en.csv").write_text(f"t,lat,lon,e,n\n0,{lat[0]:.12f},{lon[0]:.12f},0.3,7\n"
                                     f"1,{lat[1]:.12f},{lon[1]:.12f},0.2,8\n", encoding="utf-8")
    run = read_log(tmp_path / "en.csv")  # no frame: x/y columns would win over lat/lon
    np.testing.assert_allclose(run.x, [0.0, 1.0], atol=1e-6)
    (tmp_path / "bad.csv").write_text("# c\nt;x;y;heading\n0;0;0;0\n1;0;x;0\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"bad.csv: line 4, column 'y': not a number: 'x'"):
        read_log(tmp_path / "bad.csv")


def test_a_heading_beside_latitude_longitude_is_true_and_converted_to_the_utm_grid(tmp_path):
    lat0, lon0 = 60.0, 29.9  # UTM zone 35 (central meridian 27° E), 0.1° from its eastern edge
    frame = LocalFrame.around(lat0, lon0, "utm")
    gamma = math.radians(frame.convergence(lat0, lon0))
    assert math.degrees(gamma) > 1.0  # 2.51°
    lat = lat0 + 1e-5 * np.arange(30)  # due north
    rows = "".join(f"{0.1 * k:.1f},{lat[k]:.12f},{lon0},90\n" for k in range(30))
    (tmp_path / "geo.csv").write_text("t,latitude,longitude,heading_deg\n" + rows, encoding="utf-8")
    run = read_log(tmp_path / "geo.csv", frame=frame)
    grid = heading_from_track(run.x, run.y)
    np.testing.assert_allclose(run.heading[1:-1], grid[1:-1], atol=1e-6)
    assert abs(run.heading[15] - math.pi / 2) > 1.0 * math.pi / 180  # uncorrected: off by γ
    # x/y beside: taken in their own frame, not converted
    (tmp_path / "xy.csv").write_text("t,x,y,heading_deg\n0,0,0,90\n1,0,1,90\n", encoding="utf-8")
    np.testing.assert_allclose(read_log(tmp_path / "xy.csv").heading, math.pi / 2)
    # LoggedRun.from_geographic(true_heading=False): already in the grid
    same = LoggedRun.from_geographic(run.t, lat, np.full(30, lon0), np.full(30, 0.3), frame=frame, true_heading=False)
    np.testing.assert_allclose(same.heading, 0.3)


def test_true_to_grid_heading_matches_projected_points_and_keeps_nan():
    frame = LocalFrame.around(60.0, 29.9, "utm")
    lat, lon = np.array([60.0, 59.5, 61.0]), np.array([29.9, 24.2, 27.0])
    psi = np.array([0.4, -2.0, math.nan])
    got = true_to_grid_heading(frame, psi, lat, lon)
    geod = Geod(ellps="WGS84")
    for k in range(2):  # a 1 m step on the ellipsoid along the true heading (azimuth 90° − ψ), projected
        lon1, lat1, _ = geod.fwd(lon[k], lat[k], 90.0 - math.degrees(psi[k]), 1.0)
        x, y = frame.to_local(np.array([lat[k], lat1]), np.array([lon[k], lon1]))
        assert got[k] == pytest.approx(math.atan2(y[1] - y[0], x[1] - x[0]), abs=1e-6)
    assert math.isnan(got[2])


def test_an_empty_heading_cell_only_loses_its_own_row(tmp_path):
    (tmp_path / "a.csv").write_text("# c\nt,x,y,heading\n0,0,0,3.1\n1,1,0,\n2,2,0,-3.1\n3,3,0,-3.0\n",
                                    encoding="utf-8")
    run = read_log(tmp_path / "a.csv")
    assert math.isnan(run.heading[1]) and np.isfinite(run.heading[[0, 2, 3]]).all()
    assert any("heading: no value at line 4 (t = 1 s)" in w for w in run.warnings)
    np.testing.assert_allclose(unwrap_finite(run.heading)[[0, 2, 3]], [3.1, 2 * math.pi - 3.1, 2 * math.pi - 3.0])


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
    rep = replay(result.logged_run(), result.path, scenario.implement, controller)
    assert len(rep.log["t"]) == len(result.log["t"])
    np.testing.assert_allclose(rep.log["steering_command"], result.log["steering_command"], rtol=0, atol=1e-9)
    assert rep.command_difference() <= 1e-9
    assert list(rep.log["status"]) == list(result.log["status"])
    np.testing.assert_allclose(rep.log["implement_error"], result.log["implement_error"], atol=1e-12)


def test_replay_by_law_name_needs_the_geometry_and_matches_the_scenario_controller(rear_run):
    scenario, result = rear_run
    run, implement = result.logged_run(), scenario.implement
    with pytest.raises(ValueError, match="needs geometry"):
        replay(run, result.path, implement, "optimal_predictive")
    with pytest.raises(ValueError, match="unknown law 'nope'"):
        replay(run, result.path, implement, "nope", geometry=scenario.vehicle)
    rep = replay(run, result.path, implement, "optimal_predictive", geometry=scenario.vehicle)
    assert rep.command_difference() <= 1e-12  # the paper's gains are the scenario's
    slower = replay(run, result.path, implement, "optimal_predictive", geometry=scenario.vehicle,
                    params={"convergence_rate": 0.05})
    assert slower.command_difference() > 1e-3
    with pytest.raises(ValueError, match="built for"):
        replay(run, result.path, Implement(1.0), scenario.build_controller())


def test_replay_at_a_faster_rate_holds_the_latest_pose_and_ages_it(rear_run):
    scenario, result = rear_run
    run = result.logged_run()
    rep = replay(run, result.path, scenario.implement, scenario.build_controller(), period=0.025,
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
    rep = replay(result.logged_run(), result.path, scenario.implement, scenario.build_controller())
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
    implement = scenario.implement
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
