import math
import warnings

import numpy as np
import pytest
from hypothesis import given, strategies as st
from scipy.optimize import minimize_scalar
from scipy.special import fresnel

from offset_tracking.geometry import Path, PathTracker, arc, clothoid, straight, wrap_angle


def test_arc_points_lie_on_their_circle(path1):
    # C1: left arc of radius 20 from (10, 0) heading east: centre (10, 20).
    for s in np.linspace(10, 29.999, 41):  # c is right-continuous: s = 30 belongs to C2
        x, y, th, c = path1.pose(s)
        assert math.hypot(x - 10, y - 20) == pytest.approx(20, abs=1e-9)
        assert c == pytest.approx(0.05)
        assert th == pytest.approx((s - 10) / 20, abs=1e-12)


def test_clothoid_matches_fresnel_integrals():
    length, c_end = 12.0, 0.3
    path = Path.from_primitives([clothoid(length, 0.0, c_end)], spacing=0.7)
    a = c_end / length  # c(s) = a s, θ(s) = a s² / 2
    scale = math.sqrt(math.pi / a)
    for s in (0.5, 3.3, 7.0, 12.0):
        fs, fc = fresnel(s / scale)
        x, y, th, c = path.pose(s)
        assert (x, y) == pytest.approx((scale * fc, scale * fs), abs=1e-9)
        assert th == pytest.approx(a * s * s / 2, abs=1e-12)
        assert c == pytest.approx(a * s, abs=1e-12)


def test_heading_and_curvature_are_derivatives(path1):
    h = 1e-5
    for s in (3.0, 12.5, 29.0, 31.0, 45.0, 55.0):
        (x0, y0, th0, _), (x1, y1, th1, _) = path1.pose(s - h), path1.pose(s + h)
        _, _, th, c = path1.pose(s)
        assert math.atan2(y1 - y0, x1 - x0) == pytest.approx(th, abs=1e-8)
        assert (th1 - th0) / (2 * h) == pytest.approx(c, abs=1e-6)


def test_curvature_derivative_matches_finite_difference():
    path = Path.from_primitives([straight(2), clothoid(5, 0.1, -0.2), arc(8, 3)])
    h = 1e-4
    s = 4.2
    fd = (path.curvature(s + h) - path.curvature(s - h)) / (2 * h)
    assert path.curvature_derivative(s) == pytest.approx(fd, rel=1e-9)
    assert path.curvature_derivative(s) == pytest.approx(-0.06)
    assert path.curvature_ahead(1.0, 3.0) == pytest.approx(0.1 - 0.06 * 2.0)


def test_extensions_before_start_and_past_end(path1):
    x, y, th, c = path1.pose(-3.0)
    assert (x, y, th, c) == pytest.approx((-3.0, 0.0, 0.0, 0.0))
    xe, ye, the, _ = path1.pose(path1.length)
    x, y, th, c = path1.pose(path1.length + 2.0)
    assert (x, y) == pytest.approx((xe + 2 * math.cos(the), ye + 2 * math.sin(the)))
    assert c == 0.0 and path1.curvature(-1) == 0.0 and path1.curvature(1e3) == 0.0
    tracker = PathTracker(path1, initial_s=path1.length - 0.5)
    p = tracker.project(xe + 1.0 * math.cos(the), ye + 1.0 * math.sin(the))
    assert p.past_end and p.s == pytest.approx(path1.length + 1.0, abs=1e-9)
    p = PathTracker(path1, initial_s=0.0).project(-1.5, 0.2)
    assert p.before_start and p.s == pytest.approx(-1.5) and p.lateral_error == pytest.approx(0.2)


def test_segments(path1):
    assert [s.name for s in path1.segments] == ["L1", "C1", "C2", "L2"]
    assert path1.segment_at(9.99) == "L1" and path1.segment_at(10.0) == "C1" and path1.segment_at(58.5) is None
    assert path1.length == pytest.approx(58.0)


PATH1 = Path.from_primitives([straight(10, "L1"), arc(20, 20, "left", "C1"), arc(15, 20, "right", "C2"),
                              straight(8, "L2")])


@given(s=st.floats(0, 58), offset=st.floats(-1.5, 1.5))
def test_projection_matches_brute_force(s, offset):
    path1 = PATH1
    x, y, th, _ = path1.pose(s)
    px, py = x - offset * math.sin(th), y + offset * math.cos(th)
    grid = np.linspace(max(-2, s - 4), min(60, s + 4), 4001)
    dense = np.array([path1.pose(v)[:2] for v in grid])
    k = int(np.argmin(np.hypot(dense[:, 0] - px, dense[:, 1] - py)))

    def dist(v):
        qx, qy, _, _ = path1.pose(v)
        return math.hypot(qx - px, qy - py)

    best = minimize_scalar(dist, bounds=(grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]), method="bounded",
                           options={"xatol": 1e-10})
    proj = PathTracker(path1).project(px, py)
    # the projection is at least as close as the numerical minimiser, and agrees with it
    assert abs(proj.lateral_error) <= best.fun + 1e-9
    assert abs(proj.lateral_error) == pytest.approx(best.fun, abs=1e-6)
    assert abs(proj.lateral_error) <= abs(offset) + 1e-9
    assert math.copysign(1, proj.lateral_error) == math.copysign(1, offset) or abs(offset) < 1e-9


def _hairpin():
    # Out along +x for 20 m, a left U-turn of radius 0.5 m, back along y = 1 m.
    return Path.from_primitives([straight(20, "out"), arc(0.5, math.pi * 0.5, "left", "turn"), straight(20, "back")],
                                spacing=0.05)


def test_tracker_stays_on_its_branch_beside_a_parallel_return():
    path = _hairpin()
    # 0.6 m left of the outgoing branch is only 0.4 m from the return branch.
    assert path.project(10.0, 0.6)[0] > 20  # a global nearest point jumps to the return branch ...
    tracker = PathTracker(path, initial_s=0.0)
    for x in np.arange(0.0, 19.6, 0.05):
        p = tracker.project(x, 0.6, 0.0)
        assert p.s == pytest.approx(x, abs=1e-9)  # ... the tracker does not
        assert p.lateral_error == pytest.approx(0.6, abs=1e-9)
    # and on the way back (heading −x, so left is −y): 0.6 m left of the return branch, 0.4 m from the outgoing one
    s_back0 = 20 + math.pi * 0.5
    tracker = PathTracker(path, initial_s=s_back0 + 0.5)
    for x in np.arange(19.5, 0.0, -0.05):
        p = tracker.project(x, 0.4, math.pi)
        assert p.s == pytest.approx(s_back0 + (20 - x), abs=1e-9)
        assert p.lateral_error == pytest.approx(0.6, abs=1e-9)
        assert p.heading_error == pytest.approx(0.0, abs=1e-9)


def _figure_eight():
    t = np.linspace(0.4, 0.4 + 2 * math.pi - 0.8, 600)
    return Path.from_points(np.column_stack([10 * np.sin(t), 10 * np.sin(t) * np.cos(t)]))


def test_tracker_goes_straight_through_a_figure_eight_crossing():
    path = _figure_eight()
    tracker = PathTracker(path, initial_s=0.0)
    s_prev = None
    crossings = 0
    for s in np.arange(0.0, path.length, 0.1):
        x, y, th, _ = path.pose(s)
        p = tracker.project(x - 0.2 * math.sin(th), y + 0.2 * math.cos(th), th)
        assert p.s == pytest.approx(s, abs=1e-6)
        assert p.lateral_error == pytest.approx(0.2, abs=1e-6)
        if s_prev is not None:
            assert 0.0 < p.s - s_prev < 0.11
        s_prev = p.s
        crossings += math.hypot(x, y) < 0.3
    assert crossings > 0  # the walk did pass through the crossing


def test_lost_is_reported_beyond_the_lost_distance(path1):
    tracker = PathTracker(path1, lost_distance=1.0, initial_s=5.0)
    assert not tracker.project(5.0, 0.9).lost
    p = tracker.project(5.0, -1.2)
    assert p.lost and p.lateral_error == pytest.approx(-1.2)


def test_tracker_catches_up_with_a_point_that_jumped_ahead(path1):
    tracker = PathTracker(path1, window_ahead=1.0, initial_s=0.0)
    x, y, _, _ = path1.pose(6.5)
    assert tracker.project(x, y).s == pytest.approx(6.5, abs=1e-9)


def test_from_points_reproduces_a_circle():
    r = 15.0
    t = np.linspace(0, 1.5 * math.pi, 300)
    path = Path.from_points(np.column_stack([r * np.sin(t), r * (1 - np.cos(t))]))
    assert path.length == pytest.approx(r * 1.5 * math.pi, rel=1e-6)
    s = np.linspace(2, path.length - 2, 200)
    samples = path.sample(s)
    assert np.max(np.abs(samples["curvature"] - 1 / r)) < 1e-4
    assert np.max(np.abs(np.hypot(samples["x"], samples["y"] - r) - r)) < 1e-6


def test_from_points_smooths_rtk_noise():
    rng = np.random.default_rng(3)
    r = 15.0
    t = np.arange(0, 40.0, 0.1) / r
    truth = np.column_stack([r * np.sin(t), r * (1 - np.cos(t))])
    path = Path.from_points(truth + rng.normal(0, 0.015, truth.shape), noise=0.015)
    samples = path.sample(np.linspace(3, path.length - 3, 300))
    assert np.median(np.abs(samples["curvature"] - 1 / r)) < 0.01
    assert np.max(np.abs(np.hypot(samples["x"], samples["y"] - r) - r)) < 0.015


def test_from_points_drops_duplicates_with_a_warning():
    pts = [(0, 0), (1, 0), (1, 0), (2, 0.1), (3, 0.3), (4, 0.6), (5, 1.0), (6, 1.5)]
    with pytest.warns(UserWarning, match="dropped 1 duplicated"):
        Path.from_points(pts)


def test_from_points_with_two_or_three_points():
    line = Path.from_points([(1.0, 1.0), (4.0, 5.0)])
    assert line.length == pytest.approx(5.0) and line.curvature(2.0) == 0.0
    assert line.heading(1.0) == pytest.approx(math.atan2(4, 3))
    with pytest.warns(UserWarning, match="straight pieces"):
        three = Path.from_points([(0, 0), (1, 0), (2, 0)])
    assert three.length == pytest.approx(2.0)


@pytest.mark.parametrize("bad, message", [
    ([(0, 0)] * 10, r"need at least 2 distinct points, got 1"),
    ([(0, 0), (1, math.nan)] * 4, r"points contain NaN or infinite values at rows \[1, 3, 5, 7\]"),
    ([(0, 0, 0)], r"points must have shape \(n, 2\), got \(1, 3\)"),
])
def test_from_points_refuses_unusable_input(bad, message):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ValueError, match=message):
            Path.from_points(bad)


@given(st.floats(-1e6, 1e6))
def test_wrap_angle(a):
    w = wrap_angle(a)
    assert -math.pi < w <= math.pi
    assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-6)
