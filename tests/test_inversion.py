"""The stable inversion's nominal (controllers/inversion.py) against its defining equations, the
closed-form steady turns, an open-loop integration, and the law that regulates about it."""

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from offset_tracking.controllers import Observation, OptimalPreview, PreviewParams, Status
from offset_tracking.controllers.inversion import stable_inversion
from offset_tracking.geometry import Path, arc, clothoid, straight
from offset_tracking.plant.towed import TowedParams, steady_offset, steady_turning, towed_points
from offset_tracking.plant.vehicle import Implement, VehicleGeometry, steady_turning_offset
from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate

L, LIMIT = 1.5, 0.6


class _Pose:
    def __init__(self, x, y, heading):
        self.x, self.y, self.heading = x, y, heading


def _bend(radius: float, direction: str, transition: float) -> Path:
    c = 1.0 / radius if direction == "left" else -1.0 / radius
    return Path.from_primitives([straight(8.0), clothoid(transition, 0.0, c), arc(radius, 12.0, direction),
                                 clothoid(transition, c, 0.0), straight(8.0)])


def _train(path: Path, nominal, s: np.ndarray):
    """(O, θ, θ_2) along the nominal at O's arc lengths ``s``: O = Γ(s) + y* n(s)."""
    sample = path.sample(s)
    grid = nominal.grid
    y_n = np.interp(s, grid, nominal.lateral)
    psi = sample["heading"]
    ox, oy = sample["x"] - y_n * np.sin(psi), sample["y"] + y_n * np.cos(psi)
    return ox, oy, np.interp(s, grid, nominal.heading), np.interp(s, grid, nominal.implement_heading)


@settings(max_examples=25, deadline=None)
@given(radius=st.floats(6.0, 40.0), lever=st.floats(0.5, 3.0), behind=st.booleans(), lateral=st.floats(-1.0, 1.0),
       direction=st.sampled_from(["left", "right"]), transition=st.one_of(st.just(0.0), st.floats(0.5, 6.0)))
def test_the_nominal_keeps_a_mounted_working_point_on_the_path_and_its_axle_does_not_slide(
        radius, lever, behind, lateral, direction, transition):
    """Rebuilt from the tables alone, O = Γ(s) + y* n(s) moves along θ* (it does not slide) and
    tan δ* / L is its curvature (within the 1 cm tables' interpolation and the finite differences):
    the zero dynamics were solved right. (P = O + R(θ*) (I_s, I_y) on the path checks only that the
    tables and their projection are consistent: the inversion builds O from P.)"""
    path = _bend(radius, direction, transition) if transition > 0.0 else Path.from_primitives(
        [straight(8.0), arc(radius, 12.0, direction), straight(8.0)])
    imp = Implement(-lever if behind else lever, lateral)
    nominal = stable_inversion(path, imp, L, LIMIT, step=0.01)  # fine tables: their interpolation is not tested
    s = np.arange(0.0, path.length, 0.01)
    ox, oy, theta, _ = _train(path, nominal, s)
    px = ox + imp.longitudinal * np.cos(theta) - imp.lateral * np.sin(theta)
    py = oy + imp.longitudinal * np.sin(theta) + imp.lateral * np.cos(theta)
    errors = [abs(path.project(x, y, s_hint=s_k + imp.longitudinal, s_min=s_k - 10.0, s_max=s_k + 10.0)[1])
              for x, y, s_k in zip(px[::20], py[::20], s[::20])]
    assert max(errors) < 5e-4  # consistency of the tables, not the dynamics (docstring)
    # O's direction and curvature by finite differences, away from a curvature step (within 3 cm of
    # one the tables' linear interpolation smears the kink that y*(s) has there)
    mid_s = 0.5 * (s[1:] + s[:-1])
    away = np.ones(mid_s.size, bool) if transition > 0.0 else (np.abs(mid_s - 8.0) > 0.03) & (np.abs(mid_s - 20.0) > 0.03)
    direction_o = np.unwrap(np.arctan2(np.diff(oy), np.diff(ox)))
    mid = 0.5 * (theta[1:] + theta[:-1])
    assert np.max(np.abs(np.remainder(direction_o - mid + np.pi, 2 * np.pi) - np.pi)[away]) < 5e-4  # no sliding
    kappa = np.diff(np.unwrap(theta)) / np.hypot(np.diff(ox), np.diff(oy))
    grid = nominal.grid
    delta = np.interp(mid_s, grid, nominal.steering)
    assert np.max(np.abs(np.tan(delta) / L - kappa)[away]) < 2e-3


@pytest.mark.parametrize("i_s", [-2.0, 2.0])
@pytest.mark.parametrize("direction", ["left", "right"])
def test_on_a_long_arc_the_nominal_is_the_closed_form_steady_turn(i_s, direction):
    radius = 5.0
    path = Path.from_primitives([straight(10.0), arc(radius, 60.0, direction), straight(10.0)])
    imp = Implement(i_s, -0.5)
    nominal = stable_inversion(path, imp, L, LIMIT)
    c = 1.0 / radius if direction == "left" else -1.0 / radius
    y_ss, _ = steady_turning_offset(c, imp, 0.0)
    r0 = 1.0 / abs(c) - math.copysign(1.0, c) * y_ss
    y_n, th_n, _, d_n = nominal.at(40.0, path.pose(40.0)[2])  # 30 m from either end of the arc: settled to ~1e-6
    assert y_n == pytest.approx(y_ss, abs=1e-6)
    assert th_n == pytest.approx(0.0, abs=1e-6)
    assert d_n == pytest.approx(math.copysign(math.atan(L / r0), c), abs=1e-6)
    # O's foot point runs 1 / (1 − c y*) times as fast as O: the lag and the step are O's
    assert nominal.advance_at(40.0) == pytest.approx(1.0 / (1.0 - c * y_ss), rel=1e-6)
    if i_s > 0.0:  # ahead of the axle: at rest until the arc (y* = −I_y, no heading error, no steering)
        assert nominal.at(5.0, 0.0) == pytest.approx((-imp.lateral, 0.0, 0.0, 0.0), abs=1e-9)
    else:  # behind it: the nominal turns away before the arc (the bounded solution of unstable zero dynamics)
        assert abs(nominal.at(5.0, 0.0)[1]) > 1e-3


def test_a_towed_nominal_is_the_closed_form_steady_turn_and_keeps_the_working_point_on_the_path():
    towed = TowedParams(hitch_longitudinal=-0.5, drawbar=3.0, working_longitudinal=-0.4, working_lateral=0.2)
    imp = Implement(-3.9, 0.2, towed=towed)
    path = _bend(8.0, "left", 4.0)
    path_long = Path.from_primitives([straight(10.0), arc(8.0, 45.0, "left"), straight(10.0)])
    nominal = stable_inversion(path_long, imp, L, LIMIT)
    y_ss = steady_offset(1.0 / 8.0, towed)
    r0 = 8.0 - y_ss
    psi = steady_turning(r0, towed, "left")["hitch_angle"]
    y_n, th_n, th2_n, d_n = nominal.at(35.0, path_long.pose(35.0)[2])
    assert y_n == pytest.approx(y_ss, abs=1e-5)
    assert th_n == pytest.approx(0.0, abs=1e-5)
    assert th_n - th2_n == pytest.approx(psi, abs=1e-5)  # the steady hitch angle
    assert d_n == pytest.approx(math.atan(L / r0), abs=1e-5)
    # along a bend with its transitions: the working point on the path, the implement's axle not sliding
    nominal = stable_inversion(path, imp, L, LIMIT)
    assert not nominal.clipped
    s = np.arange(0.0, path.length, 0.05)
    ox, oy, theta, theta2 = _train(path, nominal, s)
    points = [towed_points(_Pose(x, y, th), th2, towed) for x, y, th, th2 in zip(ox, oy, theta, theta2)]
    errors = [abs(path.project(*p["working"], s_hint=s_k - 4.0, s_min=s_k - 15.0, s_max=s_k + 5.0)[1])
              for p, s_k in zip(points, s)]
    assert max(errors) < 2e-3
    wx, wy = np.array([p["axle"] for p in points]).T
    direction_w = np.arctan2(np.diff(wy), np.diff(wx))
    mid = 0.5 * (theta2[1:] + theta2[:-1])
    assert np.max(np.abs(np.remainder(direction_w - mid + np.pi, 2 * np.pi) - np.pi)) < 3e-3
    # the tractor's stage: O moves along θ (no sliding) and tan δ* / L is its curvature
    direction_o = np.arctan2(np.diff(oy), np.diff(ox))
    mid_o = 0.5 * (theta[1:] + theta[:-1])
    assert np.max(np.abs(np.remainder(direction_o - mid_o + np.pi, 2 * np.pi) - np.pi)) < 3e-3
    kappa = np.diff(np.unwrap(theta)) / np.hypot(np.diff(ox), np.diff(oy))
    grid = nominal.grid
    delta = np.interp(0.5 * (s[1:] + s[:-1]), grid, nominal.steering)
    assert np.max(np.abs(np.tan(delta) / L - kappa)) < 5e-3


def test_a_curve_too_tight_for_the_working_point_is_refused_and_the_law_says_so_and_steers_on():
    """R 1.5 m against a lever of 2 m (c |I_s| = 1.3): no steady turn keeps the working point on
    it. The inversion says where; the law asked for it warns once and steers by the curvature
    preview, the same command as the law set to ``"preview"``."""
    path = Path.from_primitives([straight(6.0), arc(1.5, 10.0, "left"), straight(6.0)])
    with pytest.raises(ValueError, match=r"too tight for the working point at \(I_s, I_y\) = \(-2, 0\) m"):
        stable_inversion(path, Implement(-2.0, 0.0), L, LIMIT)
    obs = Observation(0.02, 0.01, 0.0, 0.0, 0.0, s=1.0, path=path)
    laws = {ff: OptimalPreview(PreviewParams(feedforward=ff), VehicleGeometry(L, LIMIT), Implement(-2.0, 0.0))
            for ff in ("inversion", "preview")}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        commands = {ff: law.compute(obs) for ff, law in laws.items()}
    assert sum("curvature preview steers instead" in str(w.message) for w in caught) == 1
    assert commands["inversion"].steering_angle == commands["preview"].steering_angle
    assert commands["inversion"].status is Status.OK


def test_the_law_about_the_nominal_cuts_the_tight_turns_peak_on_the_ideal_plant():
    """The rear U-turn (R 5 m, c |I_s| = 0.4): the curvature preview's linear model peaks at 5.6 cm
    in the arc; regulating about the nominal, the peak is under 2 mm (1.3 mm), and the median
    under 0.1 mm."""
    sc = load_scenario("uturn_rear")
    runs = {ff: simulate(sc, sc.params_for("optimal_preview").model_copy(update={"feedforward": ff}))
            for ff in ("preview", "auto")}
    peak = {ff: float(np.max(np.abs(r.log["implement_error"]))) for ff, r in runs.items()}
    assert peak["preview"] > 0.05 and peak["auto"] < 0.002
    assert float(np.median(np.abs(runs["auto"].log["implement_error"]))) < 1e-4
    assert all(r.termination == "end" for r in runs.values())


def test_auto_takes_the_nominal_only_where_it_stays_within_the_steering_limit():
    """A towed implement on S-bends whose curvature reverses in a step: the nominal would need a
    steering step beyond the limit (clipped), so ``auto`` steers by the curvature preview, bit for
    bit; on the clothoid U-turn it regulates about the nominal."""
    for name, clipped in (("s_bends_towed", True), ("uturn_towed", False)):
        sc = load_scenario(name)
        nominal = stable_inversion(sc.build_path(), sc.implement, sc.vehicle.wheelbase, sc.vehicle.steering_limit)
        assert nominal.clipped is clipped
        runs = {ff: simulate(sc, sc.params_for("towed_preview").model_copy(update={"feedforward": ff})).log
                for ff in ("auto", "preview")}
        same = np.array_equal(runs["auto"]["steering_command"], runs["preview"]["steering_command"])
        assert same is clipped


@pytest.mark.parametrize("i_s", [0.01, -0.01, 0.02, -0.03, 1e-4, -1e-9])
def test_a_short_lever_is_integrated_stably_and_is_the_closed_form_steady_turn(i_s):
    """A lever of 1–3 cm makes the zero dynamics fast (rate |Q'| / |l_x| per metre): the step is cut
    into sub-steps, so the nominal is neither refused nor off (the samples alone: 1 rad off at
    1.5 cm, a false refusal at 1 cm); below about 2 mm the body heads along the point's velocity at
    once (the lever's limit), in a bounded time."""
    path = Path.from_primitives([straight(10.0), arc(10.0, 30.0, "left"), straight(10.0)])
    imp = Implement(i_s, -0.5)
    nominal = stable_inversion(path, imp, L, LIMIT)
    y_ss, _ = steady_turning_offset(0.1, imp, 0.0)
    y_n, th_n, _, d_n = nominal.at(25.0, path.pose(25.0)[2])
    limit = abs(i_s) < 0.002  # the lever's limit: θ off by about c |I_s| (here ≤ 1e-5 rad)
    tol = 1e-6 + (0.2 * abs(i_s) if limit else 0.0)
    assert y_n == pytest.approx(y_ss, abs=tol) and th_n == pytest.approx(0.0, abs=tol)
    assert d_n == pytest.approx(math.atan(L / (10.0 - y_ss)), abs=tol)


def test_auto_does_not_follow_a_steering_step_within_the_limit():
    """A towed implement (working point on its axle) on a straight into an R 25 m arc: its nominal
    stays within the steering limit but steps by 0.17 rad at the arc's start, which no actuator
    follows; ``auto`` previews the curvature there, bit for bit, and ``inversion`` follows the step."""
    sc = load_scenario("path1_towed").with_changes(
        path={"start": [0.0, 0.0, 0.0], "segments": [{"type": "straight", "length": 15.0},
                                                     {"type": "arc", "radius": 25.0, "length": 20.0,
                                                      "direction": "left"},
                                                     {"type": "straight", "length": 15.0}]})
    nominal = stable_inversion(sc.build_path(), sc.implement, sc.vehicle.wheelbase, sc.vehicle.steering_limit)
    assert not nominal.clipped and nominal.steps
    runs = {ff: simulate(sc, sc.params_for("towed_preview").model_copy(update={"feedforward": ff})).log
            for ff in ("auto", "preview", "inversion")}
    np.testing.assert_array_equal(runs["auto"]["steering_command"], runs["preview"]["steering_command"])
    assert not np.array_equal(runs["inversion"]["steering_command"], runs["preview"]["steering_command"])


def test_a_refused_nominal_is_cached_and_a_nominal_cannot_be_changed_in_place():
    from offset_tracking.controllers import inversion

    path = Path.from_primitives([straight(6.0), arc(1.5, 10.0, "left"), straight(6.0)])
    calls = []
    real = inversion.stable_inversion
    try:
        inversion.stable_inversion = lambda *a, **k: calls.append(1) or real(*a, **k)
        for _ in range(3):
            with pytest.raises(ValueError, match="too tight"):
                inversion.nominal_for(path, Implement(-2.0, 0.0), L, LIMIT)
    finally:
        inversion.stable_inversion = real
    assert len(calls) <= 1  # integrated once at most (a cached refusal is raised again)
    nominal = inversion.nominal_for(_bend(8.0, "left", 2.0), Implement(-2.0, 0.0), L, LIMIT)
    with pytest.raises(ValueError):
        nominal.steering[0] = 1.0  # read-only: one nominal serves every law on its path


# ---- the nominal with the axles' sideslip, and its first-order response ----------------------


def _crab_turn(radius: float, direction: str, imp: Implement, beta_r: float, beta_f: float):
    """The closed-form steady turn with constant sideslip: seen from O's velocity (θ + β_R, tangent
    to O's circle about the path's centre) the lever is R(−β_R) (I_s, I_y); the working point on
    the path's circle gives O's radius; θ̃* = −β_R; tan(δ* + β_F) = ±L / (R_O cos β_R) + tan β_R.
    Returns (y*, θ̃*, δ*)."""
    lx = imp.longitudinal * math.cos(beta_r) + imp.lateral * math.sin(beta_r)
    ly = -imp.longitudinal * math.sin(beta_r) + imp.lateral * math.cos(beta_r)
    root = math.sqrt(radius ** 2 - lx ** 2)
    if direction == "left":
        r_o = ly + root
        y, rate = radius - r_o, 1.0 / r_o
    else:
        r_o = -ly + root
        y, rate = r_o - radius, -1.0 / r_o
    delta = math.atan(L * rate / math.cos(beta_r) + math.tan(beta_r)) - beta_f
    return y, -beta_r, delta


@pytest.mark.parametrize("i_s", [-2.0, 2.0])
@pytest.mark.parametrize("direction", ["left", "right"])
def test_with_a_constant_sideslip_the_nominal_is_the_closed_form_crab_turn(i_s, direction):
    from offset_tracking.controllers.inversion import _invert, _sigma
    path = Path.from_primitives([straight(10.0), arc(5.0, 60.0, direction), straight(10.0)])
    imp = Implement(i_s, -0.5)
    n = len(_sigma(path, imp, 0.05))
    for beta_r, beta_f in [(0.04, 0.05), (-0.03, 0.02)]:
        nominal = _invert(path, imp, L, LIMIT, 0.05, np.full(n, beta_r), np.full(n, beta_f))[0]
        y, th, d = _crab_turn(5.0, direction, imp, beta_r, beta_f)
        y_n, th_n, _, d_n = nominal.at(40.0, path.pose(40.0)[2])
        assert (y_n, th_n, d_n) == pytest.approx((y, th, d), abs=1e-6)
        # on the straight before the arc, far from it, at rest in the crab: θ̃* = −β_R, δ* = β_R − β_F
        rest = nominal.at(1.0, 0.0) if i_s > 0.0 else None
        if rest is not None:
            assert rest[1:] == pytest.approx((-beta_r, -beta_r, beta_r - beta_f), abs=1e-9)


def _exact_with_slip(path, imp, coeffs_r, coeffs_f, speed):
    """The nominal whose slip is β = Σ c_j q_j along itself (q = 1, cos θ*, sin θ*, tan δ*): the
    fixed point of the inversion with slip, by iteration."""
    from offset_tracking.controllers.inversion import _invert
    nominal, theta, tan_d = _invert(path, imp, L, LIMIT, 0.05)
    for _ in range(6):
        q = (np.ones_like(theta), np.cos(theta), np.sin(theta), tan_d)
        beta_r = sum(c * b for c, b in zip(coeffs_r, q))
        beta_f = sum(c * b for c, b in zip(coeffs_f, q))
        nominal, theta, tan_d = _invert(path, imp, L, LIMIT, 0.05, beta_r, beta_f)
    return nominal


@pytest.mark.parametrize("i_s", [-2.0, 2.0])
def test_the_slip_response_is_the_first_order_of_the_exact_nominal_with_slip(i_s):
    """Along a U-turn with transitions (heading through π, so the slope's terms change sign), the
    slip-free nominal plus the response's first order is the exact nominal with slip (the
    inversion's fixed point) to second order: the error falls about fourfold when the slip is
    halved, and for the field's slips at 2 m/s (~0.03–0.06 rad) it is within 6 mm / mrad, where the
    slip-free nominal is 2–7 cm / cmrad off. (The second order is mostly the slip's dependence on its own
    steering, k v² / L = 0.08 per rad of δ*.)"""
    from offset_tracking.controllers.inversion import nominal_for, slip_response
    path = Path.from_primitives([straight(12.0), clothoid(4.0, 0.0, 0.2), arc(5.0, 5.0 * (math.pi - 0.8), "left"),
                                 clothoid(4.0, 0.2, 0.0), straight(12.0)])
    imp = Implement(i_s, -0.5)
    base = stable_inversion(path, imp, L, LIMIT)
    response = slip_response(path, imp, L, LIMIT)
    grid = base.grid
    inside = (grid > 2.0) & (grid < path.length - 2.0)
    errors = []
    for scale in (1.0, 0.5):
        n_x, n_y = 0.0998 * math.cos(-0.8), 0.0998 * math.sin(-0.8)  # 0.1 rad, downhill south-east: both terms
        c_r = [scale * c for c in (0.004, 0.03 * 9.81 * n_y, -0.03 * 9.81 * n_x, -0.03 * 4.0 / L)]  # b, kgn_y, −kgn_x, −kv²/L
        c_f = [scale * c for c in (0.003, 0.04 * 9.81 * n_y, -0.04 * 9.81 * n_x, -0.04 * 4.0 / L)]
        exact = _exact_with_slip(path, imp, c_r, c_f, 2.0)
        first = {"lateral": base.lateral.copy(), "heading": base.heading.copy(), "steering": base.steering.copy()}
        for j in range(4):
            for k, name in enumerate(("lateral", "heading", "steering")):
                first[name] += c_r[j] * response.rear[j, k]
            first["steering"] += c_f[j] * response.front[j, 0]
        row = []
        for name in ("lateral", "heading", "steering"):
            truth = np.interp(grid, exact.grid, getattr(exact, name))[inside]
            row.append(np.max(np.abs(first[name][inside] - truth)))
            if scale == 1.0:
                assert np.max(np.abs(getattr(base, name)[inside] - truth)) > 0.02  # what the response closes
        errors.append(row)
    for full, half in zip(*errors):
        assert full < 7e-3
        assert full / half > 3.0  # second order: the response is the exact first order
    # the front axle's response is −q_j exactly (δ* − β_F); on a long arc the rear offset's is the
    # crab turn's derivative (closed form, central differences)
    i = int(round((25.0 - response.start) / response.step))
    assert response.front[0, 0, i] == -1.0
    long_arc = Path.from_primitives([straight(10.0), arc(5.0, 60.0, "left"), straight(10.0)])
    steady = slip_response(long_arc, imp, L, LIMIT)
    h = 1e-4
    y_p, th_p, d_p = _crab_turn(5.0, "left", imp, h, 0.0)
    y_m, th_m, d_m = _crab_turn(5.0, "left", imp, -h, 0.0)
    derivative = ((y_p - y_m) / (2 * h), (th_p - th_m) / (2 * h), (d_p - d_m) / (2 * h))
    nominal = nominal_for(long_arc, imp, L, LIMIT)
    s = steady.start + steady.step * round((40.0 - steady.start) / steady.step)  # a grid point

    def change(coeffs):  # (Δy*, Δθ*, Δδ*) that Nominal.state adds for the coefficients
        y, _, _, d, _, dth = nominal.state(s, 0.0, 0.0, steady, coeffs)
        y_0, _, _, d_0, _, _ = nominal.state(s, 0.0, 0.0)
        return y - y_0, dth, d - d_0

    assert change((1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)) == pytest.approx(derivative, abs=1e-5)  # per unit b_R
    assert change((0.0,) * 4 + (1.0, 0.0, 0.0, 0.0)) == (0.0, 0.0, -1.0)  # per unit b_F


@settings(max_examples=10, deadline=None)
@given(radius=st.floats(6.0, 30.0), lever=st.floats(0.5, 3.0), behind=st.booleans(), lateral=st.floats(-1.0, 1.0),
       beta_r=st.floats(-0.08, 0.08), beta_f=st.floats(-0.08, 0.08))
def test_with_sideslip_the_axle_moves_along_its_crab_and_steers_by_the_slip_kinematics(
        radius, lever, behind, lateral, beta_r, beta_f):
    """Rebuilt from the tables, O moves along θ* + β_R (not θ*), and its turn rate is the slip
    kinematics' dθ/dℓ = cos β_R (tan(δ* + β_F) − tan β_R) / L."""
    from offset_tracking.controllers.inversion import _invert, _sigma
    path = _bend(radius, "left", 3.0)
    imp = Implement(-lever if behind else lever, lateral)
    n = len(_sigma(path, imp, 0.01))
    nominal = _invert(path, imp, L, LIMIT, 0.01, np.full(n, beta_r), np.full(n, beta_f))[0]
    s = np.arange(0.0, path.length, 0.01)
    ox, oy, theta, _ = _train(path, nominal, s)
    direction_o = np.unwrap(np.arctan2(np.diff(oy), np.diff(ox)))
    mid = 0.5 * (theta[1:] + theta[:-1])
    assert np.max(np.abs(np.remainder(direction_o - mid - beta_r + np.pi, 2 * np.pi) - np.pi)) < 5e-4
    rate = np.diff(np.unwrap(theta)) / np.hypot(np.diff(ox), np.diff(oy))
    delta = np.interp(0.5 * (s[1:] + s[:-1]), nominal.grid, nominal.steering)
    model = math.cos(beta_r) * (np.tan(delta + beta_f) - math.tan(beta_r)) / L
    assert np.max(np.abs(model - rate)) < 2e-3


def test_with_the_slip_in_the_nominal_the_rear_working_point_holds_a_tight_arc_at_speed():
    """The field plant on flat grass with perfect GNSS and no patches (the estimator still runs and
    estimates the slip), the U-turn at 2 m/s (R 5 m: the rear axle's sideslip ~0.05 rad): previewed
    through the straight's linear model the slip leaves the rear working point ~3 cm off the arc;
    in the nominal it is held within 5 mm (median over the arc)."""
    from offset_tracking.scenario.plants import with_plant
    sc = with_plant(load_scenario("uturn_rear_v2"), "field_flat")
    data = sc.model_dump()
    data["gnss"].update(position_noise=0.0, bias_sigma=0.0, heading_noise=0.0)
    data["slip"]["patch_sigma"] = 0.0
    sc = type(sc).from_dict(data)
    arc_median = {}
    for on in (False, True):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            run = simulate(sc, sc.params_for("optimal_preview").model_copy(update={"slip_nominal": on}))
        assert run.termination == "end"
        arc_median[on] = run.metrics["turn_arc"]["median_abs"]
    assert arc_median[False] > 0.02
    assert arc_median[True] < 0.005



def test_the_law_s_slip_coefficients_are_the_estimator_s_slip_model():
    """Σ_j c_j q_j(θ, δ) is the estimate's own β = b + k a (Estimate.sideslip) at any heading and
    steering, on a slope falling in any direction (the signs of n_x, n_y and of the v² term)."""
    from offset_tracking.estimation.ekf import Estimate
    sc = load_scenario("path1_rear_field")
    law = sc.build_controller(sc.params_for("optimal_preview"))
    rng = np.random.default_rng(3)
    for _ in range(20):
        fall, slope = rng.uniform(-math.pi, math.pi), rng.uniform(0.0, 0.2)
        est = Estimate(0.0, 0.0, 0.0, 0.0, 0.0, *rng.normal(0.0, 0.02, 4), (math.sin(slope) * math.cos(fall),
                       math.sin(slope) * math.sin(fall)), rng.uniform(0.3, 3.0), 0.0, 0.0, 0.25, None, 0)
        c = law._slip_coefficients(est)
        heading, delta = rng.uniform(-math.pi, math.pi), rng.uniform(-0.5, 0.5)
        q = (1.0, math.cos(heading), math.sin(heading), math.tan(delta))
        rear, front = est.sideslip(heading, math.tan(delta) / law.geometry.wheelbase)
        assert sum(a * b for a, b in zip(c[:4], q)) == pytest.approx(rear, abs=1e-12)
        assert sum(a * b for a, b in zip(c[4:], q)) == pytest.approx(front, abs=1e-12)


def test_the_law_adds_the_slip_response_to_the_nominal_it_regulates_about():
    """The nominal state with the slip's coefficients is the nominal plus Σ c_j times the
    response's rows, interpolated at O's foot point (and, for the command, half a step back, its
    slope times the lag): against the arrays."""
    from offset_tracking.controllers.inversion import slip_response
    sc = load_scenario("uturn_rear_v2")
    law = sc.build_controller(sc.params_for("optimal_preview"))
    path = sc.build_path()
    response = slip_response(path, law.implement, law.geometry.wheelbase, law.geometry.steering_limit)
    nominal = law._nominal(path)
    c = (0.003, -0.02, 0.01, -0.05, 0.002, -0.03, 0.015, -0.07)
    grid, speed, step = nominal.grid, 2.0, 0.1
    for s in (5.0, 18.3, 24.7, 40.0):
        heading = path.pose(s)[2]
        base = law._nominal_state(path, s, heading, speed, step)
        y, th, th2, d, u = law._nominal_state(path, s, heading, speed, step, c)
        change = [sum(c[j] * np.interp(s, grid, response.rear[j, k]) for j in range(4)) for k in range(3)]
        change[2] += sum(c[4 + j] * np.interp(s, grid, response.front[j, 0]) for j in range(4))
        assert (y - base[0], th - base[1], d - base[3]) == pytest.approx(tuple(change), abs=1e-12)
        assert th2 - base[2] == pytest.approx(change[1], abs=1e-12)
        back = s - 0.5 * step * nominal.advance_at(s)
        lag = speed * law.actuator.time_constant
        command = sum(c[j] * np.interp(back, grid, response.rear[j, 2] + lag * response.rear[j, 3]) for j in range(4))
        command += sum(c[4 + j] * np.interp(back, grid, response.front[j, 0] + lag * response.front[j, 1])
                       for j in range(4))
        assert u - base[4] == pytest.approx(command, abs=1e-12)


def test_a_short_lever_s_slip_response_does_not_depend_on_the_difference_step():
    """Both differences run on the same sub-steps: a 10 cm lever's response to an offset (two
    sub-steps per sample, the ± runs' own counts would differ) is the same for eps 1e-3 and 3e-4
    within 1e-4 (with each run's own count the steering's differed by 5e-3), and the other bases'
    within 0.3 % of their size."""
    from offset_tracking.controllers.inversion import slip_response
    path = _bend(8.0, "left", 3.0)
    imp = Implement(0.1, 0.5)
    a = slip_response(path, imp, L, LIMIT, eps=1e-3)
    b = slip_response(path, imp, L, LIMIT, eps=3e-4)
    assert np.max(np.abs(a.rear[0, :3] - b.rear[0, :3])) < 1e-4
    assert np.max(np.abs(a.rear[:, :3] - b.rear[:, :3])) < 3e-3 * np.max(np.abs(a.rear[:, :3]))


def test_a_slip_that_turns_the_lever_past_the_axle_is_refused():
    """Seen from the axle's velocity the lever (0.1, 1.0) m lies behind the axle for β_R below
    −0.1 rad: the zero dynamics' stable direction flips, and the inversion says so instead of
    integrating the wrong way."""
    from offset_tracking.controllers.inversion import _invert, _sigma
    path = _bend(10.0, "left", 3.0)
    imp = Implement(0.1, 1.0)
    n = len(_sigma(path, imp, 0.05))
    with pytest.raises(ValueError, match="onto or past the axle"):
        _invert(path, imp, L, LIMIT, 0.05, np.full(n, -0.15))
    _invert(path, imp, L, LIMIT, 0.05, np.full(n, -0.05))  # within it: integrates
