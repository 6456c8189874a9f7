import math
import tomllib

import numpy as np
import pytest

from offset_tracking.scenario import (Scenario, ScenarioError, builtin_scenario_text, builtin_scenarios,
                                      load_scenario)


def _write(tmp_path, text, name="s.toml"):
    f = tmp_path / name
    f.write_text(text, encoding="utf-8")
    return f


def _rear_without(line_start):
    return "\n".join(l for l in builtin_scenario_text("path1_rear").splitlines() if not l.startswith(line_start))


def test_builtin_scenarios_load():
    assert {"path1_rear", "path1_front", "path1_rear_field", "path2_rear", "path2_front"} <= set(builtin_scenarios())
    for name in builtin_scenarios():
        sc = load_scenario(name)
        assert sc.name == name
        if name.startswith(("path1", "path2")):  # the library's scenarios: tests/test_library.py
            assert sc.build_path().length == pytest.approx(58.0 if name.startswith("path1") else 72.0)


def test_table1_parameters_are_the_papers():
    rear, front = load_scenario("path1_rear"), load_scenario("path1_front")
    assert (rear.implement.longitudinal, rear.implement.lateral) == (-2.0, -0.5)
    c = rear.controller
    assert (c.convergence_rate, c.heading_gain, c.horizon, c.horizon_step) == (0.1, 0.6, 2.0, 0.15)
    assert (front.implement.longitudinal, front.implement.lateral) == (2.0, -0.5)
    c = front.controller
    assert (c.convergence_rate, c.heading_gain, c.horizon, c.horizon_step) == (0.25, 0.3, 1.5, 0.15)


def test_missing_field_is_named(tmp_path):
    f = _write(tmp_path, _rear_without("longitudinal"))
    with pytest.raises(ScenarioError, match=r"implement\.longitudinal: missing required field"):
        load_scenario(f)


def test_missing_section_is_named(tmp_path):
    text = builtin_scenario_text("path1_rear").split("[implement]")[0]
    with pytest.raises(ScenarioError) as info:
        load_scenario(_write(tmp_path, text))
    assert "implement: missing required field" in str(info.value)
    assert "controller: missing required field" in str(info.value)


@pytest.mark.parametrize("old, new, line", [
    ("horizon = 2.0", "horizon = nan", "controller.horizon: must be finite (got nan)"),
    ("speed = 1.0", "speed = inf", "simulation.speed: must be finite (got inf)"),
    ("wheelbase = 1.5", "wheelbase = true", "vehicle.wheelbase: must be a number, not a boolean (got true)"),
    ("speed = 1.0", 'speed = "1.0"', "simulation.speed: must be a number, not text (got '1.0')"),
    ("lost_distance = 2.0", "lost_distance = 2.0\nseed = 1.5", "simulation.seed: must be a whole number (got 1.5)"),
    ("lost_distance = 2.0", "lost_distance = 2.0\nseed = false",
     "simulation.seed: must be a whole number, not a boolean (got false)"),
    ('name = "path1_rear"', 'name = "path1_rear"\ndelay_compensation = "yes"',
     "delay_compensation: must be true or false, not text (got 'yes')"),
    ('name = "path1_rear"', 'name = "path1_rear"\ndelay_compensation = 1',
     "delay_compensation: must be true or false (got 1)"),
    ("start = [0.0, 0.0, 0.0]", "start = [0.0, true, 0.0]",
     "path.start[1]: must be a number, not a boolean (got true)"),
    ("start = [0.0, 0.0, 0.0]", "start = [0.0, nan, 0.0]", "path.start[1]: must be finite (got nan)"),
    ("wheelbase = 1.5", "wheelbase = -1.5", "vehicle.wheelbase: must be > 0 (got -1.5)"),
    ("convergence_rate = 0.1", "convergence_rate = -2", "controller.convergence_rate: must be ≥ 0 (got -2)"),
    ("horizon = 2.0", "horizon = 0", "controller.horizon: must be > 0 (got 0)"),
    ("speed = 1.0", "speed = 0.0", "simulation.speed: must be > 0 (got 0.0)"),
    ("radius = 20.0", "radius = -20.0", "path.segments[1].radius: must be > 0 (got -20.0)"),
    ('direction = "left"', 'direction = "up"', "path.segments[1].direction: must be 'left' or 'right' (got 'up')"),
    ("lateral = -0.5", "lateral = -50", "implement.lateral: must be ≥ -5 (got -50)"),
    ("integration_step = 0.01", "integration_step = 0.03",
     "simulation: control_period (0.05 s) must be a whole multiple of integration_step (0.03 s)"),
    ("steering_limit = 0.6", "steering_limit = 3.0", "vehicle.steering_limit: must be < 1.5 (got 3.0)"),
    ("[actuator]", '[actuator]\npreset = "diesel"',
     "actuator.preset: must be 'ideal', 'electric_robot' or 'hydraulic_tractor' (got 'diesel')"),
    ('law = "optimal_predictive"', 'law = "magic"', "controller.law: unknown law 'magic'; one of 'optimal_predictive'"),
    ('name = "path1_rear"', 'name = "path1_rear"\nslip = 3', "slip: must be a table (got 3)"),
])
def test_each_class_of_bad_value_has_its_message(tmp_path, old, new, line):
    """Out-of-range, non-finite, wrongly typed (a boolean or text for a number, text or a number for a
    boolean) and inconsistent values are refused with the field, the reason and the value."""
    text = builtin_scenario_text("path1_rear")
    assert old in text
    with pytest.raises(ScenarioError) as info:
        load_scenario(_write(tmp_path, text.replace(old, new, 1)))
    assert "s.toml: " in str(info.value) and f"  - {line}" in str(info.value), str(info.value)


def test_parameter_models_phrase_their_problems_too():
    """Built in code, a parameter model refuses the same values with the same words."""
    from pydantic import ValidationError

    from offset_tracking.plant.vehicle import Implement, VehicleGeometry

    with pytest.raises(ValidationError, match="must be finite"):
        Implement(math.nan, 0.0)
    with pytest.raises(ValidationError, match="must be a number, not a boolean"):
        VehicleGeometry(True)
    with pytest.raises(ValidationError, match="must be > 0"):
        VehicleGeometry(-1.0)


def test_unknown_field_is_named(tmp_path):
    text = builtin_scenario_text("path1_rear").replace("wheelbase = 1.5", "wheelbase = 1.5\nwheel_base = 1.5")
    with pytest.raises(ScenarioError, match=r"vehicle\.wheel_base: unknown field"):
        load_scenario(_write(tmp_path, text))


def test_bad_toml_and_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(_write(tmp_path, "name = [unclosed"))
    with pytest.raises(ScenarioError, match="cannot read scenario .*nope.toml: no such file, and no built-in scenario"):
        load_scenario(tmp_path / "nope.toml")
    with pytest.raises(ScenarioError, match="cannot read scenario .*: a folder, not a TOML file"):
        load_scenario(tmp_path)


@pytest.mark.parametrize("data, message", [
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", r"s.toml: a binary file, not text"),
    ('name = "caf\u00e9"\n'.encode("utf-16"), r"s.toml: UTF-16 text; save it as UTF-8"),
    ('# essai n\u00b0 3\nname = "x"\n'.encode("latin-1"), r"s.toml: line 1: not UTF-8 text \(byte 0xb0\)"),
])
def test_an_unreadable_scenario_file_is_refused_naming_it(tmp_path, data, message):
    (tmp_path / "s.toml").write_bytes(data)
    with pytest.raises(ScenarioError, match=message):
        load_scenario(tmp_path / "s.toml")


def test_path_from_points_file(tmp_path):
    t = np.linspace(0, math.pi, 200)
    np.savetxt(tmp_path / "pts.csv", np.column_stack([10 * np.sin(t), 10 * (1 - np.cos(t))]), delimiter=",",
               header="x,y")
    data = tomllib.loads(builtin_scenario_text("path1_rear"))
    # exact points of a semicircle: noise 0 interpolates them (the default would smooth a recording's noise)
    data["path"] = {"points_file": "pts.csv", "noise": 0.0,
                    "named_segments": [{"name": "arc", "start": 0.0, "end": 31.4}]}
    (tmp_path / "p.toml").write_text("", encoding="utf-8")
    sc = Scenario.from_dict(data, base_dir=str(tmp_path))
    path = sc.build_path()
    assert path.length == pytest.approx(10 * math.pi, rel=1e-5)
    assert path.curvature(15.0) == pytest.approx(0.1, abs=1e-4)
    data["path"] = {"points_file": "pts.csv", "segments": [{"type": "straight", "length": 1.0}]}
    with pytest.raises(ScenarioError, match="exactly one of 'segments' or 'points_file'"):
        Scenario.from_dict(data)


@pytest.mark.parametrize("changes, line", [
    ({"implement": {"lateral": -2.5}}, "implement.lateral: the implement is 2.5 m to the side of the rear axle, at "
                                       "least simulation.lost_distance (2 m)"),
    ({"initial": {"lateral_offset": 3.0}}, "initial.lateral_offset: the run starts 3 m off the path, at least "
                                           "simulation.lost_distance (2 m)"),
    ({"initial": {"implement_s": 80.0}}, "initial.implement_s: 80 m is not on the path (0 … 58 m)"),
    ({"initial": {"implement_s": -1.0}}, "initial.implement_s: -1 m is not on the path (0 … 58 m)"),
    ({"path": {"segments": [{"type": "straight", "length": 5.0},
                            {"type": "arc", "radius": 2.5, "length": 3.0, "direction": "right", "name": "hairpin"}]}},
     "path: curvature -0.4 1/m (radius 2.5 m) at s = 5.00 m (segment hairpin): with the implement on it at (-2, -0.5) m "
     "the rear axle would turn on a radius of 2 m, tighter than the vehicle can steer (2.193 m"),
    ({"path": {"segments": [{"type": "straight", "length": 5.0},
                            {"type": "arc", "radius": 1.5, "length": 3.0, "direction": "left"}]}},
     "path: curvature +0.6667 1/m (radius 1.5 m) at s = 5.00 m: the implement, 2 m along the robot from the rear axle, "
     "cannot stay on so tight a circle (|c I_s| ≥ 1)"),
    ({"simulation": {"speed": 1e-4}}, "simulation.speed: at 0.0001 m/s the time limit (3 × 58 m / speed + 30 s) is "
                                      "1.74003e+06 s, which makes 3.48e+07 control steps of 0.05 s, more than 500000"),
    ({"simulation": {"max_time": 1e6}}, "simulation.max_time: 1e+06 s makes 2e+07 control steps of 0.05 s, more than "
                                        "500000"),
    ({"simulation": {"integration_step": 0.0001, "control_period": 0.01, "max_time": 2000.0}},
     "simulation.integration_step: 0.0001 s makes 2e+07 integration steps over the run's 2000 s, more than 10000000"),
    ({"path": {"spacing": 1e-5}}, "path.spacing: 1e-05 m cuts the 58 m path into 5800000 pieces, more than 1000000"),
    ({"controller": {"horizon_step": 1e-9}}, "controller.horizon_step: 1e-09 m gives round(horizon / horizon_step) = "
                                             "2000000000 horizon points, more than 1000: give a larger horizon_step"),
    ({"controller": {"horizon_step": 5.0}}, "controller.horizon_step: 5 m gives round(horizon / horizon_step) = 0 "
                                            "horizon points, fewer than 1: horizon_step must be at most about horizon"),
    ({"controller": {"law": "nmpc", "step": 1e-6}}, "controller.step: 1e-06 s gives round(horizon_time / step) = "
                                                    "8000000 intervals, more than 300"),
    ({"simulation": {"integration_step": 1e-9}}, "simulation.integration_step: must be ≥ 0.0001 (got 1e-09)"),
    ({"path": {"start": [0.0, 0.0, 0.0, 1.0]}}, "path.start: must have at most 3 item(s) (got [0.0, 0.0, 0.0, 1.0])"),
    ({"path": {"named_segments": [{"name": "row", "start": 0.0, "end": 5.0}]}},
     "path: 'named_segments' is only for 'points_file'"),
])
def test_an_inconsistent_or_unbounded_scenario_is_refused_before_it_runs(changes, line):
    """An implement or a start beyond lost_distance, a start beyond the path, a curve tighter than the
    vehicle can steer with the implement on it, a run of too many steps, too many path pieces or
    horizon points: refused, naming the field, before a step is simulated."""
    from offset_tracking.simulation import simulate

    base = load_scenario("path1_rear")
    with pytest.raises(ScenarioError) as info:
        simulate(base.with_changes(**changes))
    assert f"  - {line}" in str(info.value), str(info.value)


def test_named_segments_of_a_points_file_must_lie_on_the_path(tmp_path):
    np.savetxt(tmp_path / "row.csv", np.column_stack([np.arange(0, 30, 0.2), np.zeros(150)]), delimiter=",")
    data = tomllib.loads(builtin_scenario_text("path1_rear"))
    data["path"] = {"points_file": "row.csv", "named_segments": [{"name": "a", "start": 5.0, "end": 2.0}]}
    with pytest.raises(ScenarioError, match=r"path.named_segments\[0\].end: 2 m must be after start \(5 m\)"):
        Scenario.from_dict(data, base_dir=str(tmp_path))
    data["path"]["named_segments"] = [{"name": "far", "start": 40.0, "end": 50.0}]
    with pytest.raises(ScenarioError, match=r"path.named_segments\[0\]: 'far' starts at 40 m, beyond the path's 29.8"):
        Scenario.from_dict(data, base_dir=str(tmp_path)).check()


def test_the_library_and_a_path_at_the_vehicles_limit_are_consistent():
    """Every built-in scenario passes the checks; a curve exactly as tight as the vehicle steers with the
    implement on it is accepted, a hair tighter refused."""
    for name in builtin_scenarios():
        load_scenario(name).check()
    base = load_scenario("path1_rear")
    r_min = base.vehicle.min_turning_radius
    limit = math.sqrt((r_min - 0.5) ** 2 + 2.0 ** 2)  # a right turn: the implement 0.5 m to the right, 2 m behind
    for radius, ok in ((limit * 1.0001, True), (limit * 0.999, False)):
        sc = base.with_changes(path={"segments": [{"type": "straight", "length": 5.0},
                                                  {"type": "arc", "radius": radius, "length": 3.0, "direction": "right"}]})
        assert (sc.problems(sc.build_path()) == []) is ok


def test_docs_scenario_md_shows_every_field_of_every_table():
    """docs/scenario.md's example names every field of the scenario's tables (lost_timeout was
    missing), each in its own table."""
    from pathlib import Path

    from offset_tracking.estimation import EstimatorParams
    from offset_tracking.plant.actuator import ActuatorParams
    from offset_tracking.plant.sensors import GNSSParams, IMUParams
    from offset_tracking.plant.slip import SlipParams
    from offset_tracking.plant.vehicle import Implement, VehicleGeometry
    from offset_tracking.scenario.schema import InitialSpec, PathSpec, SimulationSettings

    text = (Path(__file__).resolve().parents[1] / "docs" / "scenario.md").read_text(encoding="utf-8")
    example = text.split("```toml", 1)[1].split("```", 1)[0]
    tables = {"path": PathSpec, "vehicle": VehicleGeometry, "actuator": ActuatorParams, "gnss": GNSSParams,
              "slip": SlipParams, "imu": IMUParams, "estimator": EstimatorParams, "implement": Implement, "initial": InitialSpec, "simulation": SimulationSettings}
    sections = {}
    current = ""
    for line in example.splitlines():
        stripped = line.lstrip("# ").strip()
        if stripped.startswith("[") and not stripped.startswith("[["):
            current = stripped.strip("[]").split("]")[0]
        elif "=" in stripped:
            sections.setdefault(current, set()).add(stripped.split("=")[0].strip())
    for table, model in tables.items():
        missing = set(model.model_fields) - sections.get(table, set()) - {"name"}
        assert not missing, f"docs/scenario.md [{table}] lacks {sorted(missing)}"
    for key in ("name", "description"):
        assert key in sections[""]
