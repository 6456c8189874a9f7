"""The hostile-input campaign (docs/robustness.md lists every case and its expected behaviour)."""

import math
import re
import tomllib
import warnings

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from offset_tracking.controllers import LAWS, Observation, Status, default_params, make_controller
from offset_tracking.geometry import Path, PathTracker, arc, straight
from offset_tracking.scenario import Scenario, ScenarioError, builtin_scenario_text, load_scenario
from offset_tracking.plant.sensors import Fix, GNSSReceiver
from offset_tracking.simulation import simulate
from offset_tracking.plant.vehicle import Implement, Pose, VehicleGeometry

GEOM = VehicleGeometry(1.5, 0.6)
PATH = Path.from_primitives([straight(10), arc(15, 20, "left"), straight(10)])
FAST_LAWS = sorted(set(LAWS) - {"nmpc"})
nasty = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-1e9, 1e9), st.floats(-3, 3),
                  st.just(0.0), st.just(1e-300))


@settings(max_examples=150)
@given(law=st.sampled_from(FAST_LAWS), y=nasty, th=nasty, c=nasty, e=nasty, dm=nasty, v=nasty, x=nasty,
       wy=nasty, heading=nasty, s=nasty, ch=nasty, lost=st.booleans(), stale=st.booleans(),
       past_end=st.booleans(), i_s=st.floats(-4, 4), i_y=st.floats(-2, 2))
def test_no_input_makes_a_law_return_nan_or_exceed_its_limits(law, y, th, c, e, dm, v, x, wy, heading, s, ch, lost,
                                                               stale, past_end, i_s, i_y):
    imp = Implement(i_s, i_y)
    ctrl = make_controller(default_params(law, imp), GEOM, imp)
    obs = Observation(y, th, c, e, dm, speed=v, s=s, curvature_ahead=lambda d: ch, lost=lost, past_end=past_end,
                      position_x=x, position_y=wy, heading=heading, implement_s=s, path=PATH, stale=stale,
                      measurement_age=1.0 if stale else 0.0)
    for _ in range(2):
        cmd = ctrl.compute(obs)  # never raises
        assert math.isfinite(cmd.steering_angle) and abs(cmd.steering_angle) <= GEOM.steering_limit
        assert isinstance(cmd.status, Status)
        if lost:
            assert cmd.status is Status.LOST_PATH
        elif not all(map(math.isfinite, (y, th, c, e, dm))):
            assert cmd.status is Status.INVALID_INPUT


@pytest.mark.parametrize("law", sorted(LAWS))
@pytest.mark.parametrize("case, expected", [
    (dict(lateral_error=math.nan), Status.INVALID_INPUT),
    (dict(speed=-1.0), Status.INVALID_INPUT),
    (dict(lost=True), Status.LOST_PATH),
    (dict(stale=True, measurement_age=0.9), Status.STALE_INPUT),
    (dict(past_end=True), Status.END_OF_PATH),
])
def test_each_refusal_has_its_status_and_holds_or_straightens(law, case, expected):
    imp = Implement(-2.0, -0.5)
    ctrl = make_controller(default_params(law, imp), GEOM, imp)
    base = dict(lateral_error=0.5, heading_error=0.0, curvature=0.0, implement_error=0.0, steering_measured=0.0,
                s=2.0, position_x=2.0, position_y=0.5, heading=0.0, implement_s=0.0, path=PATH)
    first = ctrl.compute(Observation(**base))
    cmd = ctrl.compute(Observation(**{**base, **case}))
    assert cmd.status is expected and cmd.detail
    assert cmd.steering_angle == (0.0 if expected is Status.END_OF_PATH else first.steering_angle)


@pytest.mark.parametrize("law", ["pure_pursuit", "pure_pursuit_offset", "stanley"])
@pytest.mark.parametrize("s", [1e300, -1e300, 1e17])
def test_an_absurd_arc_length_does_not_hang_the_goal_search(law, s):
    # regression: the goal search once looped forever where s + step == s
    imp = Implement(-2.0, -0.5)
    ctrl = make_controller(default_params(law, imp), GEOM, imp)
    cmd = ctrl.compute(Observation(0.1, 0.0, 0.0, 0.0, 0.0, s=s, position_x=1.0, position_y=0.0, heading=0.0,
                                   implement_s=s, path=PATH))
    assert math.isfinite(cmd.steering_angle)


def test_the_nmpc_far_off_and_facing_backwards_stays_finite():
    imp = Implement(-2.0, -0.5)
    ctrl = make_controller(default_params("nmpc", imp), GEOM, imp)
    for y, heading in ((1.5, 0.0), (0.5, math.pi), (-1.0, 1.2)):
        cmd = ctrl.compute(Observation(y, heading, 0.0, y, 0.0, s=2.0, position_x=2.0, position_y=y,
                                       heading=heading, implement_s=0.0, path=PATH))
        assert math.isfinite(cmd.steering_angle) and abs(cmd.steering_angle) <= 0.6


def test_singular_geometry_is_flagged():
    imp = Implement(-2.0, 5.0)  # a 5 m wide implement: 1 − γ I_y reaches 0 at full lock
    for law in ("optimal_predictive", "backstepping"):
        ctrl = make_controller(default_params(law, imp), GEOM, imp)
        cmd = ctrl.compute(Observation(0.0, 0.0, 0.0, 0.0, 0.6))
        assert cmd.status is Status.SINGULAR
    # curvature beyond what the implement allows: |c I_s| ≥ 1 has no steady offset
    ctrl = make_controller(default_params("lateral_servoing", Implement(-2.0)), GEOM, Implement(-2.0))
    cmd = ctrl.compute(Observation(0.0, 0.0, 0.7, 0.0, 0.0))
    assert cmd.status is Status.SINGULAR and "c I_s" in cmd.detail


def test_projection_refuses_a_non_finite_point_and_survives_an_outlier():
    tracker = PathTracker(PATH, lost_distance=2.0, initial_s=3.0)
    with pytest.raises(ValueError, match="non-finite"):
        tracker.project(math.nan, 0.0)
    assert tracker.project(3.0, 0.1).s == pytest.approx(3.0)
    outlier = tracker.project(3.2, 5.1)  # a GNSS fix 5 m off
    assert outlier.lost and tracker.last_s == pytest.approx(3.0)  # the foot point does not follow it
    assert tracker.project(3.3, 0.1).s == pytest.approx(3.3)  # and the next good fix is found
    ahead = tracker.project(8.3, 0.0)  # a 5 m jump along the path is followed
    assert ahead.s == pytest.approx(8.3) and not ahead.lost


def _doubling_back_path():
    """30 m east, then back west at 179° (a recording that turns back on itself), fitted as is."""
    s = np.linspace(0.0, 30.0, 151)
    pts = np.vstack([np.column_stack([s, 0 * s]),
                     np.column_stack([30.0 - s[1:] * math.cos(math.radians(1)), s[1:] * math.sin(math.radians(1))])])
    pts += np.random.default_rng(0).normal(0.0, 0.015, pts.shape)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return Path.from_points(pts, noise=0.015)


def test_a_point_past_a_cusp_or_beyond_the_window_is_lost_not_on_the_path():
    """The nearest point the tracker can reach is not always a foot point: past the cusp of a path
    that doubles back, or after a jump beyond what the window slides, the point is reported lost
    (not perpendicular), never as a small lateral error."""
    path = _doubling_back_path()
    cusp = 29.5
    tracker = PathTracker(path, lost_distance=2.0, initial_s=cusp - 1.0)
    for x in (31.0, 60.0, 160.0):  # driving on east, past the cusp
        p = tracker.project(x, 0.3, 0.0)
        assert p.lost and not p.perpendicular, (x, p)
    tracker = PathTracker(PATH, lost_distance=2.0, initial_s=1.0)
    p = tracker.project(*PATH.position(35.0))  # a 34 m jump along the path: farther than the window slides
    assert p.lost and not p.perpendicular
    assert not tracker.project(*PATH.position(3.0)).lost  # a true foot point is not lost


def test_a_run_past_a_cusp_stops_lost_instead_of_reporting_a_tiny_error():
    """Before: every step 'ok', 0.16 m peak error and the robot 180 m past the cusp at the timeout."""
    run = simulate(load_scenario("path1_rear").build(path=_doubling_back_path()))
    assert run.termination == "lost_path" and run.statuses.get("lost_path", 0) > 0
    assert run.log["x"][-1] < 35.0  # stopped at the cusp, not driving away


@given(st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=0, max_size=12))
def test_any_point_list_gives_a_path_or_a_clear_error(points):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            path = Path.from_points(points)
        except ValueError as exc:  # a clear error: says what is wrong with the points
            assert re.search(r"points|fitted spline|pieces", str(exc)), exc
            return
    assert path.length > 0 and math.isfinite(path.curvature(path.length / 2))


def test_collinear_and_duplicated_points():
    pts = [(0, 0), (1, 1), (1, 1), (2, 2), (3, 3), (4, 4), (5, 5), (6, 6)]
    with pytest.warns(UserWarning, match="duplicated"):
        path = Path.from_points(pts)
    assert path.length == pytest.approx(6 * math.sqrt(2), rel=1e-6)
    assert abs(path.curvature(4.0)) < 1e-6


@pytest.mark.parametrize("make, message", [
    (lambda: straight(0.0), "straight: length must be > 0 m and finite, got 0.0"),
    (lambda: arc(0.0, 3.0, name="C1"), "arc 'C1': radius must be > 0 m and finite, got 0.0"),
    (lambda: arc(5.0, -1.0), "arc: length must be > 0 m and finite, got -1.0"),
    (lambda: straight(math.inf), "straight: length must be > 0 m and finite, got inf"),
    (lambda: arc(5.0, 1.0, "up"), "arc: direction must be 'left' or 'right', got 'up'"),
])
def test_degenerate_primitives_are_refused(make, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        make()


def _mutations():
    leaf_values = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True),
                            st.sampled_from([math.nan, math.inf, -math.inf, "1.5", "true", 1e-12, 1e12]),
                            st.text(max_size=5), st.lists(st.integers(), max_size=3))
    return st.lists(st.tuples(st.sampled_from(["path", "vehicle", "actuator", "implement", "controller",
                                               "initial", "simulation", "gnss", "slip", "name", "bogus"]),
                              st.sampled_from(["wheelbase", "longitudinal", "law", "horizon", "speed", "segments",
                                               "preset", "slope", "seed", "radius", "x"]), leaf_values,
                              st.booleans()), max_size=4)


@settings(max_examples=150)
@given(_mutations())
def test_any_scenario_mutation_is_accepted_or_refused_clearly(mutations):
    data = tomllib.loads(builtin_scenario_text("path1_rear"))
    for section, key, value, drop in mutations:
        if section == "name":
            data["name"] = value
        elif isinstance(data.get(section), dict):
            if drop:
                data[section].pop(key, None)
            else:
                data[section][key] = value
        elif drop:
            data.pop(section, None)
        else:
            data[section] = {key: value}
    try:
        sc = Scenario.from_dict(data)
    except ScenarioError as exc:
        _assert_plainly_refused(str(exc))
        return
    try:
        sc.check()
        sc.build_controller()
    except ScenarioError as exc:
        _assert_plainly_refused(str(exc))
    except ValueError:
        return


def _assert_plainly_refused(message: str) -> None:
    """'SOURCE: N problem(s)' then one '  - field: reason' line per problem, in our words."""
    head, *lines = message.splitlines()
    assert head.endswith("problem(s)") and int(head.rsplit(" ", 2)[-2]) == len(lines) >= 1, message
    for line in lines:
        assert line.startswith("  - ") and ": " in line[4:], message
        assert "Input should" not in line and "validation error" not in line, message


@pytest.mark.parametrize("estimator", ["none", "ekf"])
def test_a_single_outlier_fix_does_not_end_a_run(monkeypatch, estimator):
    sc = load_scenario("path1_rear").with_changes(gnss={"rate": 20.0}, estimator={"kind": estimator})
    original = GNSSReceiver.latest
    calls = {"n": 0}

    def latest(self):
        calls["n"] += 1
        fix = original(self)
        if calls["n"] == 200:  # one fix, 5 m to the side
            return Fix(fix.time, Pose(fix.pose.x, fix.pose.y + 5.0, fix.pose.heading))
        return fix

    monkeypatch.setattr(GNSSReceiver, "latest", latest)
    run = simulate(sc)
    assert run.termination == "end"
    # raw: the law is told it is lost for that one step; the estimator refuses the outlier (gate)
    assert run.statuses.get("lost_path") == (1 if estimator == "none" else None)
    assert run.metrics["all"]["max_abs"] < 0.3


def test_a_nan_pose_in_one_step_does_not_stick_in_the_preview_laws_prediction():
    """The field grade without an estimator predicts over the dead time from the raw pose and the
    commands it sent. One observation whose pose is NaN (a hand-built or replayed one: its errors
    finite) is refused that step; no NaN enters the commands it predicts with, and the run goes
    on (the compiled reads of the nominal raise on a NaN arc length, as the plain code did)."""
    from offset_tracking.scenario.plants import with_plant

    sc = with_plant(load_scenario("path1_rear"), "field_slope").with_changes(estimator={"kind": "none"})
    law = sc.build_controller(sc.params_for("optimal_preview"))
    original, calls = law.compute, {"n": 0}

    def compute(obs):
        calls["n"] += 1
        if calls["n"] == 300:
            obs.position_x = math.nan
        return original(obs)

    law.compute = compute
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        run = simulate(sc, law)
    status = list(run.log["status"])
    assert status[299] == "invalid_input" and status[300:310] == ["ok"] * 10
    assert run.termination == "end" and run.statuses["invalid_input"] == 1
    assert law._predictor is not None and all(math.isfinite(u) for u in law._predictor._values)
    assert run.metrics["all"]["max_abs"] < 0.3


def test_the_log_counts_every_status():
    run = simulate(load_scenario("path1_rear_field"))
    assert sum(run.statuses.values()) == len(run.log["t"])
    assert set(run.log["status"]) <= {s.value for s in Status}
    assert np.isfinite(run.log["implement_error"]).all()


@pytest.mark.parametrize("law", ["pure_pursuit", "pure_pursuit_offset"])
def test_an_absurd_speed_does_not_make_an_endless_look_ahead(law):
    # regression: a speed of 1e9 m/s once made the goal search run for billions of steps
    imp = Implement(-2.0, -0.5)
    ctrl = make_controller(default_params(law, imp), GEOM, imp)
    cmd = ctrl.compute(Observation(0.1, 0.0, 0.0, 0.0, 0.0, speed=1e9, s=2.0, position_x=2.0, position_y=0.1,
                                   heading=0.0, implement_s=0.0, path=PATH))
    assert math.isfinite(cmd.steering_angle)


def test_every_test_docs_robustness_md_names_exists():
    """docs/robustness.md lists each case with its test: every test it names is there (a name ending
    in … is a prefix)."""
    from pathlib import Path as FilePath

    root = FilePath(__file__).resolve().parents[1]
    doc = (root / "docs" / "robustness.md").read_text(encoding="utf-8")
    sources = {f.name: f.read_text(encoding="utf-8") for f in (root / "tests").glob("test_*.py")}
    named = re.findall(r"`(?:(test_\w+\.py)::)?(test_\w+)(…)?`", doc)
    assert len(named) > 40
    for file, name, prefix in named:
        texts = [sources[file]] if file else list(sources.values())
        pattern = rf"def {name}" + ("" if prefix else r"\(")
        assert any(re.search(pattern, text) for text in texts), f"docs/robustness.md names {file}::{name}"
