"""The built-in scenario library (docs/scenarios.md): its files are what the generator writes,
they load, their paths have the documented dimensions, and the paper's law drives every one."""

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from offset_tracking.scenario import builtin_scenarios, load_scenario
from offset_tracking.simulation import simulate

_SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "make_library_data.py"
_spec = importlib.util.spec_from_file_location("make_library_data", _SCRIPT)
gen = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("make_library_data", gen)
_spec.loader.exec_module(gen)

NAMES = gen.library_names()
MOVING = gen.moving_names()  # a towed implement or a side-shift (tests/test_implements.py)
RIGID = [n for n in NAMES if n not in MOVING]
BASE = [f"{kind.name}_{side}" for kind in gen.KINDS for side in ("rear", "front")]
POINTS_FILE = [n for n in BASE if n.startswith(("sinuous_row", "coverage"))]

# Path lengths (m) of the exact geometry; paths fitted to points are checked to a tolerance.
LENGTHS = {
    "row_offset": 60.0,
    "sinuous_row": 2 * gen.SINE_STRAIGHT + 4 * gen.sine_arc_length(gen.SINE_WAVELENGTH),
    "s_bends": 62.0,
    "uturn": 30.0 + 8.0 + 5.0 * (math.pi - 0.8),
    "uturn_semicircle": 30.0 + 5.0 * math.pi,
    "long_pass": 420.0 + 2 * (8.0 + 5.0 * (math.pi - 0.8)),
    "coverage": 120.0 + 10.0 * math.pi,
    "side_tool": 60.0,
}


def _load(name):
    return load_scenario(gen.SCENARIOS / f"{name}.toml")


def test_files_are_what_the_generator_writes():
    files = gen.all_files()
    assert {p.stem for p in files if p.suffix == ".toml"} == set(NAMES)
    for file, text in files.items():
        assert file.read_text(encoding="utf-8") == text, f"{file.name}: run benchmarks/make_library_data.py"


def test_library_is_built_in():
    assert set(NAMES) <= set(builtin_scenarios())
    assert len(RIGID) == 2 * len(gen.KINDS) + 2 * 2 * len(gen.SPEED_KINDS)
    assert len(MOVING) == len(gen.MOVING_PATHS) * len(gen.ARRANGEMENTS) and set(MOVING) <= set(NAMES)
    for kind in gen.SPEED_KINDS:
        for side in ("rear", "front"):
            assert [_load(f"{kind}_{side}{tag}").simulation.speed for tag in ("_v0p5", "", "_v2")] == [0.5, 1.0, 2.0]


@pytest.mark.parametrize("name", RIGID)
def test_scenario_loads_with_the_documented_robot_and_gains(name):
    sc = _load(name)
    assert sc.name == name
    side = "rear" if "_rear" in name else "front"
    assert (sc.vehicle.wheelbase, sc.vehicle.steering_limit) == (1.5, 0.6)
    assert sc.actuator == load_scenario("path1_rear").actuator
    assert sc.gnss.ideal and sc.slip.ground == "none" and not sc.slip.active
    tool = gen.SIDE_TOOL if name.startswith("side_tool") else gen.IMPLEMENT
    assert (sc.implement.longitudinal, sc.implement.lateral) == tool[side]
    c = sc.controller
    table1 = load_scenario(f"path1_{side}").controller
    assert c.law == "optimal_predictive"
    assert (c.convergence_rate, c.heading_gain, c.horizon, c.horizon_step) == (
        table1.convergence_rate, table1.heading_gain, table1.horizon, table1.horizon_step)
    kind = max((k for k in gen.KINDS if name.startswith(k.name + "_")), key=lambda k: len(k.name))
    path = sc.build_path()
    assert path.length == pytest.approx(LENGTHS[kind.name], abs=0.05)
    assert len(path.segments) >= 2 and all(g.name for g in path.segments)
    assert len({g.name for g in path.segments}) == len(path.segments)


def test_uturn_turns_by_pi_and_the_long_pass_comes_back():
    path = _load("uturn_rear").build_path()
    x, y, th, c = path.pose(path.length)
    assert th == pytest.approx(math.pi, abs=1e-9) and x == pytest.approx(0.0, abs=1e-9) and c == 0.0
    assert y == pytest.approx(10.265, abs=1e-3)  # the return row
    s = np.linspace(0.0, path.length, 5001)
    assert path.curvature_array(s).max() == pytest.approx(0.2, abs=1e-9)
    lp = _load("long_pass_rear").build_path()
    x, y, th, _ = lp.pose(lp.length)
    assert math.cos(th) == pytest.approx(1.0) and y == pytest.approx(2 * 10.265, abs=2e-3)


def test_coverage_file_reads_as_the_plan():
    path = _load("coverage_rear").build_path()
    r = 5.0
    bounds = np.cumsum([0.0, 40.0, math.pi * r, 40.0, math.pi * r, 40.0])
    assert [g.name for g in path.segments] == ["swath1", "turn1", "swath2", "turn2", "swath3"]
    for g, a, b in zip(path.segments, bounds[:-1], bounds[1:]):
        assert (g.start, g.end) == (pytest.approx(a, abs=0.01), pytest.approx(b, abs=0.01))
    # the turns' centres are (40, 5) and (0, 15): every point of a turn is R from its centre
    s = np.linspace(0.0, path.length, 3001)
    p = path.sample(s)
    for seg, (cx, cy) in zip(path.segments[1::2], [(40.0, 5.0), (0.0, 15.0)]):
        m = seg.contains(s)
        assert np.max(np.abs(np.hypot(p["x"][m] - cx, p["y"][m] - cy) - r)) < 1e-3


def test_sinuous_row_fit_is_close_to_the_exact_row():
    path = _load("sinuous_row_rear").build_path()
    exact = gen.sinuous_exact()
    d = np.array([abs(path.project(x, y)[1]) for x, y in exact])
    assert np.sqrt(np.mean(d * d)) < 0.008 and d.max() < 0.03  # RTK noise σ 1.5 cm, smoothed


@pytest.mark.parametrize("name", BASE)
def test_papers_law_drives_every_kind_on_the_ideal_plant(name):
    sc = _load(name)
    run = simulate(sc)
    assert run.termination == "end"
    assert run.metrics["all"]["max_abs"] < 0.7


@pytest.mark.parametrize("name", POINTS_FILE)
def test_built_in_points_file_scenario_loads_by_name(name, tmp_path, monkeypatch):
    """A built-in scenario's points_file is relative to the library folder, wherever the user is."""
    monkeypatch.chdir(tmp_path)
    assert load_scenario(name).build_path().length > 0


def test_a_built_in_name_with_a_dot_loads_by_name(tmp_path, monkeypatch):
    """'uturn_rear_v0.5' is a scenario name, not a file with the suffix '.5'."""
    monkeypatch.chdir(tmp_path)
    from offset_tracking.scenario import library

    monkeypatch.setattr(library, "builtin_scenarios", lambda: ["path1_rear", "a_name.with.dots"])
    monkeypatch.setattr(library, "builtin_scenario_text", lambda name: library._library().joinpath(
        "path1_rear.toml").read_text(encoding="utf-8"))
    assert library.load_scenario("a_name.with.dots").name == "path1_rear"
