"""The towed preview law's quadrature of the path (cell means, the bend over cells) and its design
of ρ for exact measurements (controllers/towed.py)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy import integrate, signal

from offset_tracking.controllers.preview import _bend_cell_weights, _bend_weights
from offset_tracking.controllers.towed import PLAN_SHARE, _towed_model, plan_rate_demand, towed_preview_gains
from offset_tracking.geometry import Path, arc, clothoid, straight
from offset_tracking.scenario import load_scenario
from offset_tracking.scenario.plants import with_plant
from offset_tracking.simulation import simulate


def _oriented_bend(lever: float, curvature, breaks=()) -> float:
    """∫_0^{lever} (lever − σ) c(σ) dσ (oriented: negative limits integrate backwards), by quad
    between the curvature's ``breaks`` (where it may jump)."""
    lo, hi = sorted((0.0, lever))
    edges = np.unique(np.clip(np.concatenate([[lo, hi], np.asarray(breaks, float)]), lo, hi))
    value = sum(integrate.quad(lambda s: (lever - s) * curvature(s), a, b)[0] for a, b in zip(edges[:-1], edges[1:]))
    return value if lever > 0 else -value


@settings(max_examples=60, deadline=None)
@given(lever=st.floats(-5.0, 5.0).filter(lambda v: abs(v) > 0.02), step=st.sampled_from([0.01, 0.025, 0.05, 0.1]),
       values=st.lists(st.floats(-0.5, 0.5), min_size=7, max_size=40))
def test_the_cell_bend_is_exact_for_a_curvature_constant_on_each_cell(lever, step, values):
    j0, omega = _bend_cell_weights(lever, step)
    cells = np.resize(np.array(values), 1200)  # the pattern repeated: one value per cell
    offset = 600  # cell j of the weights is cells[offset + j0 + j], over [(j0 + j) h, (j0 + j + 1) h]

    def curvature(s):
        return cells[offset + int(math.floor(s / step))]

    quadrature = float(omega @ cells[offset + j0:offset + j0 + len(omega)])
    breaks = step * np.arange(-600, 601)
    assert quadrature == pytest.approx(_oriented_bend(lever, curvature, breaks), abs=1e-9)


@pytest.mark.parametrize("lever", [-3.5, -1.2, 2.0])
def test_the_node_samples_put_a_curvature_step_half_a_cell_early(lever):
    # the path's curvature steps by dc at σ = w inside the lever (c = dc from w on: a new arc
    # entered ahead of O, or behind it and reaching O), the step on a node: the node samples (right-
    # continuous, as Path.curvature) with the hat weights make the bend dc (|lever| − |w|) h / 2 too
    # large to first order (the step taken half a cell early), the cell weights are exact
    step, dc, w = 0.05, 0.1, math.copysign(1.0, lever)
    exact = _oriented_bend(lever, lambda s: dc if s >= w else 0.0, [w])
    j0, omega = _bend_cell_weights(lever, step)
    cells = np.array([dc if (j0 + j) * step >= w - 1e-9 else 0.0 for j in range(len(omega))])
    assert float(omega @ cells) == pytest.approx(exact, abs=1e-12)
    j0, omega = _bend_weights(lever, step)
    nodes = np.array([dc if (j0 + j) * step >= w - 1e-9 else 0.0 for j in range(len(omega))])
    node_error = abs(float(omega @ nodes)) - abs(exact)
    assert node_error == pytest.approx(dc * (abs(lever) - abs(w)) * step / 2, rel=0.1)  # to first order in h


def _law(name, exact, speed=None, **params):
    sc = load_scenario(name)
    if speed is not None:
        sc = sc.with_changes(simulation={"speed": speed})
    ctrl = sc.build_controller(sc.params_for("towed_preview").model_copy(update=params))
    path = sc.build_path()
    ctrl.prepare(path, sc.simulation.speed, exact)
    return sc, ctrl, path


def test_with_exact_measurements_the_towed_law_previews_each_cells_mean_curvature():
    # the exact zero-order hold of the path: each cell's mean curvature (off the nodes too); on real
    # measurements the towed law, and the mounted law always, sample the nodes
    path = Path.from_primitives([straight(2.013), clothoid(3.07, 0.0, 0.2), arc(5.0, 4.9), straight(3.0)])
    sc = load_scenario("path1_towed")
    towed = sc.build_controller(sc.params_for("towed_preview"))
    towed.prepare(path, 1.0, True)
    step = 0.05
    start, cells = towed._curvature_grid(path, step)
    for i in range(0, len(cells), 7):
        a, b = start + i * step, start + (i + 1) * step
        lo, hi = min(max(a, 0.0), path.length), min(max(b, 0.0), path.length)
        mean = integrate.quad(path.curvature, lo, hi, points=[2.013, 5.083, 9.983])[0] / step if hi > lo else 0.0
        assert cells[i] == pytest.approx(mean, abs=1e-9)
    mounted = load_scenario("s_bends_rear").build_controller(load_scenario("s_bends_rear").params_for("optimal_preview"))
    for law in (sc.build_controller(sc.params_for("towed_preview")), mounted):
        law.prepare(path, 1.0, law is mounted)
        start, nodes = law._curvature_grid(path, step)
        assert np.array_equal(nodes, path.curvature_array(start + step * np.arange(len(nodes))))


def test_the_plans_demand_is_the_closed_loops_largest_command_change_and_command():
    # an independent run of the same closed loop (scipy's state-space simulation) asks the same Δu,
    # and its command (the Δu summed from rest) plus the offset peaks where the plan says
    sc = load_scenario("s_bends_towed")
    towed, v, tau, step = sc.implement.towed, 1.0, sc.actuator.time_constant, 0.05
    K, n0, g, const, _ = towed_preview_gains(sc.vehicle.wheelbase, towed, v, tau, step, 10.0, 1.0, 1e-4, True)
    A, B, E, _ = _towed_model(sc.vehicle.wheelbase, towed, v, tau, step)
    c = np.zeros(900)
    c[200:500], c[500:800] = 0.1, -0.125
    offset = 0.02 * np.sin(np.arange(900) / 40.0)
    window = np.correlate(c, g, "valid")
    first, last = -n0, len(c) - len(g) - n0
    w = -window[first + n0:last + n0 + 1] - const  # the feed-forward part of Δu
    loop = signal.StateSpace(A - np.outer(B, K), np.column_stack([B, E]), -K[None, :], [[1.0, 0.0]], dt=1.0)
    _, du, _ = signal.dlsim(loop, np.column_stack([w, c[first:last + 1]]))
    peak_du, peak_u = plan_rate_demand(K, n0, g, const, A, B, E, c, offset)
    assert peak_du == pytest.approx(np.max(np.abs(du)), rel=1e-12)
    assert peak_u == pytest.approx(np.max(np.abs(np.cumsum(du[:, 0]) + offset[first:last + 1])), rel=1e-9)


def _plan(ctrl, sc, path, speed, rho):
    """(largest Δu, largest command) of the law's plan at ρ, as :meth:`rate_weight_for` takes it."""
    v, step = ctrl.model_speed(speed)
    K, n0, g, _, _ = towed_preview_gains(sc.vehicle.wheelbase, sc.implement.towed, v, sc.actuator.time_constant, step,
                                         ctrl.params.preview, rho, ctrl.params.heading_weight, True, True)
    return plan_rate_demand(K, n0, g, 0.0, *ctrl.plan_inputs(path, speed))


def test_exact_measurements_design_the_least_rho_whose_plan_keeps_within_the_limits():
    sc, ctrl, path = _law("s_bends_towed", True, speed=2.0)
    p = ctrl.params
    rho = ctrl.rate_weight_for(2.0, path)
    assert p.exact_rate_floor() < rho < p.rate_weight  # 2 m/s on the S-bends: the floor asks too much
    max_du = PLAN_SHARE * sc.actuator.rate_limit * sc.simulation.control_period
    max_u = PLAN_SHARE * sc.vehicle.steering_limit

    def fits(r):
        du, u = _plan(ctrl, sc, path, 2.0, r)
        return du <= max_du and u <= max_u

    assert fits(rho) and not fits(0.97 * rho) and not fits(p.exact_rate_floor())  # the least, to 1.8 %
    # path 1 at 1 m/s keeps within both at the floor; a path about the nominal takes the floor;
    # real measurements (or a law not told) keep rate_weight
    _, path1, p1 = _law("path1_towed", True)
    assert path1.rate_weight_for(1.0, p1) == p.exact_rate_floor()
    _, uturn, upath = _law("uturn_towed", True)
    assert uturn._inversion_on(upath) and uturn.rate_weight_for(1.0, upath) == p.exact_rate_floor()
    assert _law("s_bends_towed", False)[1].rate_weight_for(1.0, path) == p.rate_weight
    assert _law("s_bends_towed", True, exact_rate_scale=1.0)[1].rate_weight_for(1.0, path) == p.rate_weight


def test_the_exact_design_keeps_a_hitch_beside_the_axis_on_the_s_bends():
    # the plan's margin (PLAN_SHARE): with the whole steering limit the hitch 0.3 m to the side
    # lost the S-bends (the linear plan used 0.591 of the 0.6 rad); with it the run ends, below the
    # peak of the same law at ρ = rate_weight (exact_rate_scale 1: measured 0.0267 against 0.0419 m)
    from offset_tracking.scenario import Scenario

    base = load_scenario("s_bends_towed")
    data = base.model_dump()
    data["implement"] = {"towed": {**base.implement.towed.model_dump(), "hitch_lateral": 0.3}}
    sc = Scenario.from_dict(data)
    exact = simulate(sc)
    real = simulate(sc, sc.params_for("towed_preview").model_copy(update={"exact_rate_scale": 1.0}))
    assert exact.termination == real.termination == "end"
    peak = {k: np.max(np.abs(r.log["implement_error"])) for k, r in (("exact", exact), ("real", real))}
    assert peak["exact"] < peak["real"]


def test_the_simulator_gives_the_towed_law_the_exact_design_on_the_ideal_plant_only():
    sc = load_scenario("s_bends_towed").with_changes(path={"segments": [
        {"type": "straight", "length": 6.0}, {"type": "arc", "radius": 8.0, "length": 8.0, "direction": "left"},
        {"type": "straight", "length": 4.0}]})
    for scenario, exact in ((sc, True), (with_plant(sc, "field_flat"), False)):
        ctrl = scenario.build_controller(scenario.params_for("towed_preview"))
        run = simulate(scenario, ctrl)
        assert run.termination == "end"
        assert ctrl._exact is exact


def test_the_towed_preview_is_within_three_times_the_offline_reference_on_the_s_bends():
    from offset_tracking.studies.optimum import solve_offline_optimum

    sc = load_scenario("s_bends_towed")
    ref = solve_offline_optimum(sc)
    assert ref.verified, ref.message
    run = simulate(sc)
    assert run.termination == "end" and set(run.statuses) <= {"ok", "end_of_path"}
    assert np.max(np.abs(run.log["implement_error"])) <= 3.0 * ref.peak


def _forced_real(scenario):
    """The scenario's towed preview law, told its measurements are real whatever simulate says."""
    from offset_tracking.controllers.towed import TowedPreview

    ctrl = scenario.build_controller(scenario.params_for("towed_preview"))
    ctrl.prepare = lambda path, speed, exact=False: TowedPreview.prepare(ctrl, path, speed, False)
    return ctrl


@pytest.mark.parametrize("changes", [{"estimator": {"kind": "ekf"}},  # exact sensors, the field grade
                                     {"actuator": {"dead_time": 0.25}, "estimator": {"kind": "none"}}])
def test_the_exact_design_is_off_with_an_estimate_or_a_dead_time(changes):
    # with exact sensors but an estimator between them and the law (the field grade), or a dead time
    # the plan does not model, the law is the one on real measurements, bit for bit
    sc = load_scenario("s_bends_towed").with_changes(**changes)
    assert sc.measurements_exact()
    told = sc.build_controller(sc.params_for("towed_preview"))
    run = simulate(sc, told)
    real = simulate(sc, _forced_real(sc))
    assert run.termination == real.termination == "end" and not told._exact
    assert np.array_equal(run.log["steering_command"], real.log["steering_command"])


def test_a_controller_reused_from_exact_to_real_measurements_is_a_fresh_one():
    exact = load_scenario("s_bends_towed").with_changes(estimator={"kind": "ekf"})
    imp = exact.implement.model_dump()
    imp["towed"]["hitch_angle_noise"] = 1e-4
    real = exact.with_changes(implement=imp)
    assert exact.measurements_exact() and not real.measurements_exact()
    ctrl = real.build_controller(real.params_for("towed_preview"))
    simulate(exact, ctrl)
    again = simulate(real, ctrl)
    fresh = simulate(real)
    assert np.array_equal(again.log["steering_command"], fresh.log["steering_command"])
