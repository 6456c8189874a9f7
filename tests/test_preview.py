"""The optimal preview law against an independent LQ solution and analytic cases."""

import math

import numpy as np
import pytest

from offset_tracking.controllers import Observation, OptimalPreview, PreviewParams
from offset_tracking.controllers.preview import _model, preview_gains
from offset_tracking.geometry import Path, straight
from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate
from offset_tracking.plant.vehicle import Implement, VehicleGeometry

GEOM = VehicleGeometry(1.5, 0.6)
ARGS = dict(wheelbase=1.5, i_s=-2.0, i_y=-0.5, speed=1.0, tau=0.3, step=0.05)


def _value_iteration(A, B, Q, rho, iterations=20000):
    """The stationary LQ gain by iterating the Riccati difference equation (no scipy)."""
    P = Q.copy()
    for _ in range(iterations):
        G = 1.0 / (rho + B @ P @ B)
        P_next = Q + A.T @ P @ A - G * np.outer(A.T @ P @ B, B @ P @ A)
        if np.max(np.abs(P_next - P)) < 1e-13 * np.max(np.abs(P)):
            P = P_next
            break
        P = P_next
    return (B @ P @ A) / (rho + B @ P @ B), P


def test_feedback_gain_is_the_stationary_lq_solution():
    K, *_, P = preview_gains(**ARGS, preview=4.0, rate_weight=10.0, heading_weight=1e-4, use_curvature=True)
    A, B, E, C = _model(1.5, Implement(-2.0, -0.5), 1.0, 0.3, 0.05)
    Q = np.outer(C, C) + 1e-4 * np.diag([0.0, 1.0, 0.0, 0.0]) + 1e-9 * np.eye(4)
    K_vi, P_vi = _value_iteration(A, B, Q, 10.0)
    np.testing.assert_allclose(K, K_vi, rtol=1e-6)
    np.testing.assert_allclose(P, P_vi, rtol=1e-6)


def test_preview_feedforward_is_the_finite_horizon_optimum():
    # A long finite horizon with the stationary P as terminal cost and a curvature bump inside the
    # preview window: the optimal first input, solved as a least-squares problem, is the law's.
    rho, preview, step = 10.0, 3.0, 0.05
    # I_y = 0: the reference is the path's bend alone and vanishes beyond the bump, so the terminal
    # cost x_Mᵀ P x_M (steady state x = 0) is exact for the tail
    K, n0, g, const, f_r_sum, P = preview_gains(**{**ARGS, "i_y": 0.0}, preview=preview, rate_weight=rho,
                                                heading_weight=0.0, use_curvature=True)
    A, B, E, C = _model(1.5, Implement(-2.0, -0.5), 1.0, 0.3, step)
    n = int(round(preview / step))
    M = n + 400
    rng = np.random.default_rng(0)
    x0 = rng.normal(0, 0.05, 4)
    curv = np.zeros(M + 200)
    curv[3:15] = 0.05  # a bump well inside the window: it and the bend it causes end before the window does
    # r_k = Δ(s_k) − I_y with Δ from the law's own quadrature of the bend (checked separately)
    from offset_tracking.controllers.preview import _bend_weights
    j0, omega = _bend_weights(-2.0, step)
    offset = 100
    c_ext = np.concatenate([np.zeros(offset), curv])
    delta = np.array([omega @ c_ext[offset + k + j0: offset + k + j0 + len(omega)] for k in range(M + 1)])
    r = delta
    # stack x_k = Φ_k x0 + Σ Γ_kj Δu_j + known terms; minimise Σ_{k=1..M} (C x_k − r_k)² + ρ Δu² + x_Mᵀ P x_M
    Phi = [np.eye(4)]
    for _ in range(M):
        Phi.append(A @ Phi[-1])
    rows, rhs = [], []
    free = [x0]
    for k in range(M):
        free.append(A @ free[-1] + E * curv[k])
    for k in range(1, M + 1):
        row = np.zeros(M)
        for j in range(k):
            row[j] = C @ Phi[k - 1 - j] @ B
        rows.append(row)
        rhs.append(r[k] - C @ free[k])
    W = np.vstack(rows + [math.sqrt(rho) * np.eye(M)[j] for j in range(M)])
    b = np.concatenate([rhs, np.zeros(M)])
    # terminal cost x_Mᵀ P x_M via its Cholesky factor
    Lc = np.linalg.cholesky(P + 1e-12 * np.eye(4)).T
    Gam = np.zeros((4, M))
    for j in range(M):
        Gam[:, j] = Phi[M - 1 - j] @ B
    W = np.vstack([W, Lc @ Gam])
    b = np.concatenate([b, -Lc @ free[M]])
    du = np.linalg.lstsq(W, b, rcond=None)[0]
    law = -(K @ x0) - const - g @ np.concatenate([np.zeros(-n0), curv])[: len(g)]
    # g over c(s + (n0 + i) h): the samples behind s (n0 < 0, rear implement) are zero here
    assert law == pytest.approx(du[0], abs=2e-5)
    assert abs(du[0]) > 1e-3


def test_without_curvature_it_is_a_plain_lq_regulator():
    line = Path.from_primitives([straight(30.0)])
    on = OptimalPreview(PreviewParams(output_correction=False, feedforward="preview"), GEOM, Implement(-2.0, -0.5))
    off = OptimalPreview(PreviewParams(use_curvature=False, output_correction=False), GEOM, Implement(-2.0, -0.5))
    nominal = OptimalPreview(PreviewParams(output_correction=False), GEOM, Implement(-2.0, -0.5))
    obs = Observation(0.51, 0.002, 0.0, 0.0, 0.001, s=5.0, path=line)  # near steady state: no rate clip
    K, _, _, const, f_r_sum, _ = preview_gains(**ARGS, preview=8.0, rate_weight=10.0, heading_weight=1e-4,
                                               use_curvature=False)
    expected = -(K @ np.array([0.51, 0.002, 0.001, 0.0])) - const
    assert abs(expected) < 0.025
    assert off.compute(obs).steering_angle == pytest.approx(expected, abs=1e-12)
    assert on.compute(obs).steering_angle == pytest.approx(expected, abs=1e-9)  # straight: nothing to preview
    # about the nominal (the default feed-forward): on a straight it is at rest at y* = −I_y
    assert nominal.compute(obs).steering_angle == pytest.approx(-(K @ np.array([0.01, 0.002, 0.001, 0.0])), abs=1e-9)
    assert const == pytest.approx(0.5 * f_r_sum)  # the constant reference −I_y with its infinite-horizon gain


@pytest.mark.parametrize("i_s, bound", [(-2.0, 0.005), (2.0, 0.02)])
def test_straight_with_an_initial_offset_converges_without_overshoot(i_s, bound):
    sc = load_scenario("path1_rear").with_changes(path={"segments": [{"type": "straight", "length": 60.0}]},
                                                  implement={"longitudinal": i_s}, initial={"lateral_offset": 0.3})
    run = simulate(sc, sc.build_controller(PreviewParams()))
    s, e = run.log["implement_s"], run.log["implement_error"]
    assert np.max(np.abs(e[s > 20])) < 0.005
    assert np.min(e) > -bound  # overshoot below the stated bound: 5 mm (rear), 2 cm (front) for 0.3 m


@pytest.mark.parametrize("name", ["path1_rear", "path1_front"])
def test_path1_peak_within_two_centimetres(name):
    sc = load_scenario(name)
    run = simulate(sc, sc.build_controller(PreviewParams()))
    assert run.termination == "end"
    assert run.metrics["all"]["max_abs"] < 0.02
    assert np.max(np.abs(np.diff(run.log["steering_actual"]))) <= 0.5 * 0.05 + 1e-12


def test_speed_change_recomputes_the_gains():
    law = OptimalPreview(PreviewParams(), GEOM, Implement(-2.0, -0.5))
    (k1, *_), h1 = law.gains(1.0)
    (k2, *_), h2 = law.gains(2.0)
    assert h2 == pytest.approx(2 * h1) and not np.allclose(k1, k2)


# ---- field grade: the exact steady state of a tight arc -------------------------------------

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from offset_tracking.controllers.preview import steady_state_shift  # noqa: E402


@settings(max_examples=200, deadline=None)
@given(c=st.floats(-0.5, 0.5).filter(lambda c: abs(c) > 1e-3), i_s=st.floats(-3.0, 3.0), i_y=st.floats(-1.0, 1.0))
def test_steady_state_shift_puts_the_working_point_on_the_circle(c, i_s, i_y):
    """The shift's exact steady state, rebuilt: the rear axle at y = y_lin + Δy from the path (a
    circle of radius 1/|c|), heading along its own concentric circle (θ̃ = 0), puts the working
    point (I_s, I_y) on the path, and δ = L c + Δδ turns the bicycle on that circle."""
    wheelbase, imp = 1.5, Implement(longitudinal=i_s, lateral=i_y)
    dy, dd = steady_state_shift(c, wheelbase, imp)
    radius = 1.0 / abs(c)
    if dy == 0.0 and dd == 0.0:  # no steady state: too tight for the lever, or the axle past the centre
        assert radius <= abs(i_s) + 1e-9 or abs(i_y) + 1e-9 >= math.sqrt(max(radius ** 2 - i_s ** 2, 0.0))
        return
    y = c * i_s * i_s / 2.0 - i_y + dy  # the linear steady state plus the shift
    sign = math.copysign(1.0, c)
    r0 = radius - sign * y  # the axle's radius about the path's centre (left of the path when c > 0)
    # the working point in the frame of the centre: the axle at (0, −sign r0), heading +x
    wx, wy = i_s, -sign * r0 + i_y
    assert math.hypot(wx, wy) == pytest.approx(radius, abs=1e-9)
    # (as an angle: with the axle near the circle's centre, r0 → 0, tan δ / L is ~1e7 and its
    # rounding ~1e-9 relative; the angle itself is well conditioned)
    assert wheelbase * c + dd == pytest.approx(math.atan(wheelbase * sign / r0), abs=1e-12)


def test_steady_state_shift_vanishes_on_a_straight_and_to_first_order():
    imp = Implement(longitudinal=-2.0, lateral=-0.5)
    assert steady_state_shift(0.0, 1.5, imp) == (0.0, 0.0)
    dy, dd = steady_state_shift(1e-3, 1.5, imp)
    assert abs(dy) < 1e-6 and abs(dd) < 1e-6  # second order in c


@pytest.mark.parametrize("i_s", [-2.0, 2.0])
@pytest.mark.parametrize("direction", ["left", "right"])
def test_field_grade_holds_a_tight_arc_without_steady_error(i_s, direction):
    """A long R 5 m arc (δ 0.35 rad against the linear model's L c = 0.30), the field grade on
    (an estimator on ideal sensors). With the curvature preview and the map on whichever side
    (``steady_map = "on"``), or with the stable inversion's nominal, the working point's mean
    error from 50 to 70 m is below 1 mm; with the curvature preview and no map, 1.3–5.3 cm."""
    sc = load_scenario("path1_rear").with_changes(
        path={"start": [0.0, 0.0, 0.0], "segments": [{"type": "straight", "length": 10.0},
                                                     {"type": "arc", "radius": 5.0, "length": 70.0,
                                                      "direction": direction}]},
        estimator={"kind": "ekf"}, implement={"longitudinal": i_s, "lateral": -0.5})
    steady = {}
    for mode in ("on", "off", "auto", "inversion"):
        change = {"feedforward": "inversion"} if mode == "inversion" else {"steady_map": mode, "feedforward": "preview"}
        run = simulate(sc, sc.params_for("optimal_preview").model_copy(update=change))
        s, e = run.log["implement_s"], run.log["implement_error"]
        steady[mode] = abs(float(np.mean(e[(s > 50.0) & (s < 70.0)])))
    assert steady["on"] < 1e-3 < 0.01 < steady["off"], steady
    assert steady["auto"] == steady["on" if i_s > 0 else "off"]  # auto: on ahead of the axle only
    assert steady["inversion"] < 1e-3, steady  # the nominal is the exact steady turn: no map needed


@pytest.mark.parametrize("name, plant, law", [("path1_rear_field", None, "optimal_preview"),
                                              ("uturn_rear", "field_slope", "optimal_preview"),
                                              ("path1_sideshift", "field_slope", "sideshift_coordinated"),
                                              ("path1_towed", "field_slope", "towed_preview")])
def test_prepare_builds_what_the_field_grades_first_step_needs(name, plant, law):
    """The field grade's first step used to build its margins, tables and slip response (0.1–0.5 s,
    where a control period is 0.05 s): prepare() builds them, and the first second of steps adds
    nothing to what it built."""
    from offset_tracking.scenario.plants import with_plant

    sc = load_scenario(name)
    sc = (with_plant(sc, plant) if plant else sc).with_changes(simulation={"max_time": 1.0})
    law_ = sc.build_controller(sc.params_for(law))

    def built():
        return (dict(law_._margins), dict(law_._tables), dict(law_._nominal_tables), law_._slip_response_held,
                getattr(law_, "_towed_field_gains", None))

    prepared, prepare = [], law_.prepare

    def prepare_and_look(*args, **kwargs):  # what the simulator's call to prepare() built
        prepare(*args, **kwargs)
        prepared.append(built())

    law_.prepare = prepare_and_look
    run = simulate(sc, law_)
    assert len(prepared) == 1 and prepared[0][1]  # the preview's sums at least
    assert len(run.log["t"]) >= 15 and run.statuses.get("ok", 0) > 0
    for a, b in zip(prepared[0], built(), strict=True):  # the same entries, not rebuilt
        if isinstance(a, dict):
            assert a.keys() == b.keys() and all(a[k] is b[k] for k in a)
        else:
            assert a is b


@pytest.mark.parametrize("name, plant, estimator", [("path1_rear_field", None, None),
                                                    ("sinuous_row_front", "field_flat", None),
                                                    ("path1_rear", "field_slope", {"kind": "none"})])
def test_the_planned_field_step_is_the_general_one_to_the_bit(name, plant, estimator):
    """A field step about the nominal takes its compiled plan (:meth:`OptimalPreview._nominal_plan`);
    with the plan withheld, every step takes the general code (both designs through ``_field_du``):
    the same commands to the bit, with the estimator's slip in the nominal and, with the estimator
    off (the dead time compensated from the raw fixes), without it."""
    from offset_tracking.scenario.plants import with_plant

    sc = load_scenario(name)
    sc = with_plant(sc, plant) if plant else sc
    sc = (sc.with_changes(estimator=estimator) if estimator else sc).with_changes(simulation={"max_time": 25.0})
    runs, planned = [], []
    for withhold in (False, True):
        law = sc.build_controller(sc.params_for("optimal_preview"))
        general = law._planned_du
        if withhold:
            law._nominal_plan = lambda *args: None
        else:  # count the steps that took the plan
            law._planned_du = lambda *args: planned.append(1) or general(*args)
        runs.append(np.asarray(simulate(sc, law).log["steering_command"]))
    assert len(planned) > 0.9 * len(runs[0])
    assert np.array_equal(runs[0], runs[1])
