"""The path's compiled pose and projection: each the same as its plain Python function to the bit
(no BLAS runs in them), and the projection's choice of foot point the rule it documents, checked
against an independent scan and a numerical minimiser."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from offset_tracking.geometry import Path, arc, clothoid, straight
from offset_tracking._jit import jit_enabled
from offset_tracking.geometry import kernels

pytest.importorskip("numba")
needs_jit = pytest.mark.skipif(not jit_enabled(), reason="OFFSET_TRACKING_NO_JIT is set: nothing compiled to compare")

# lines, arcs and clothoids (both kinds of piece), curvature jumps, and a tight U-turn (radius 0.6 m)
PATH = Path.from_primitives([straight(6, "L1"), clothoid(4, 0.0, 0.25, "in"), arc(4, 4, "left", "C"),
                             clothoid(4, 0.25, -0.3, "flip"), arc(0.6, math.pi * 0.6, "left", "U"), straight(10, "L2")],
                            start=(2.0, -1.0, 0.3))
TABLE = PATH._table
LENGTH = PATH.length
compiled_pose, compiled_project = kernels.kernel("pose"), kernels.kernel("project")


def _plain(name):
    return getattr(kernels, name)


@needs_jit
@settings(max_examples=300, deadline=None)
@given(s=st.floats(-3.0, LENGTH + 3.0))
def test_the_compiled_pose_is_the_plain_one_to_the_bit(s):
    assert compiled_pose is not kernels.pose  # compiled here
    assert compiled_pose(s, TABLE) == tuple(float(v) for v in _plain("pose")(s, TABLE))


@needs_jit
@settings(max_examples=300, deadline=None)
@given(s=st.floats(0.0, LENGTH), offset=st.floats(-2.0, 2.0), back=st.floats(0.05, 3.0), ahead=st.floats(0.05, 5.0),
       hint=st.floats(-1.0, 1.0), hinted=st.booleans())
def test_the_compiled_projection_is_the_plain_one_to_the_bit(s, offset, back, ahead, hint, hinted):
    x, y, th, _ = PATH.pose(s)
    px, py = x - offset * math.sin(th), y + offset * math.cos(th)
    s_hint = s + hint
    args = (px, py, s_hint - back, s_hint + ahead, hinted, s_hint, TABLE)
    assert compiled_project(*args) == tuple(float(v) for v in _plain("project")(*args))


@settings(max_examples=150, deadline=None)
@given(s=st.floats(0.0, LENGTH), offset=st.floats(-0.55, 0.55), back=st.floats(0.3, 3.0), ahead=st.floats(0.3, 5.0),
       hint=st.floats(-1.0, 1.0))
def test_the_projection_takes_the_sampled_minimum_nearest_the_hint(s, offset, back, ahead, hint):
    """An independent scan of the window (its ends and the knots inside it) finds the local minima
    of the distance; the projection's foot point is the minimiser of the distance around the one
    nearest the hint (a numerical minimiser between that sample's neighbours). Closer to the path
    than its smallest radius (0.6 m), where the distance has one minimum between two knots."""
    x, y, th, _ = PATH.pose(s)
    px, py = x - offset * math.sin(th), y + offset * math.cos(th)
    s_hint = s + hint
    lo, hi = s_hint - back, s_hint + ahead
    cand = [lo] + [k for k in PATH._s_list if lo < k < hi] + [hi]
    d = [math.hypot(PATH.pose(c)[0] - px, PATH.pose(c)[1] - py) for c in cand]
    n = len(cand)
    minima = [i for i in range(n) if (i == 0 or d[i] <= d[i - 1]) and (i == n - 1 or d[i] <= d[i + 1])]
    best = min(minima, key=lambda i: (abs(cand[i] - s_hint), d[i]))
    a, b = cand[max(best - 1, 0)], cand[min(best + 1, n - 1)]

    def dist2(v):  # squared: smooth where the point is on the path
        qx, qy, _, _ = PATH.pose(v)
        return (qx - px) ** 2 + (qy - py) ** 2

    ref = math.sqrt(minimize_scalar(dist2, bounds=(a, b), method="bounded", options={"xatol": 1e-10}).fun)
    foot, lateral, _, _, along = PATH._project(px, py, lo, hi, s_hint)
    distance = math.sqrt(dist2(foot))
    assert a - 1e-12 <= foot <= b + 1e-12
    assert distance <= ref + 1e-9  # at least as close as the minimiser, in the same bracket
    assert distance == pytest.approx(min(ref, math.sqrt(dist2(a)), math.sqrt(dist2(b))), abs=1e-7)
    assert math.hypot(lateral, along) == pytest.approx(distance, abs=1e-9)  # the offset split at the foot


def test_a_point_beyond_the_ends_projects_on_the_straight_extensions():
    x0, y0, th0, _ = PATH.pose(0.0)
    foot, lateral, heading, curvature, along = PATH._project(x0 - 2.0 * math.cos(th0) - 0.3 * math.sin(th0),
                                                             y0 - 2.0 * math.sin(th0) + 0.3 * math.cos(th0))
    assert foot == pytest.approx(-2.0, abs=1e-9) and lateral == pytest.approx(0.3, abs=1e-9)
    assert heading == pytest.approx(th0) and curvature == 0.0 and abs(along) < 1e-9


@needs_jit
@settings(max_examples=300, deadline=None)
@given(s=st.floats(0.0, LENGTH), offset=st.floats(-0.4, 0.4), start=st.floats(-0.3, 0.3))
def test_the_foot_near_a_known_one_is_the_projections_compiled_and_plain(s, offset, start):
    """Newton from a foot point a few decimetres off (the field-grade laws' use): the compiled and
    plain functions to the bit, and the foot the windowed projection finds, away from the U-turn
    whose centre is 0.6 m off (where four steps from 0.3 m away need not converge)."""
    x, y, th, _ = PATH.pose(s)
    px, py = x - offset * math.sin(th), y + offset * math.cos(th)
    args = (px, py, s + start, TABLE)
    got = kernels.kernel("foot_near")(*args)
    assert got == tuple(float(v) for v in kernels.foot_near(*args))
    curvature = max(abs(PATH.curvature(v)) for v in np.linspace(s - 0.8, s + 0.8, 33))
    if curvature < 0.5:
        ref = PATH._project(px, py, s - 1.0, s + 1.0, s)
        assert got[0] == pytest.approx(ref[0], abs=1e-7) and got[1] == pytest.approx(ref[1], abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(s=st.floats(0.0, LENGTH), offsets=st.tuples(*[st.floats(-0.4, 0.4)] * 2), lever=st.floats(-2.0, 2.0))
def test_two_feet_in_one_call_are_each_ones_foot(s, offsets, lever):
    """Path.feet_near (compiled, and its kernel plain): the two points' foot_near, to the bit."""
    x, y, th, _ = PATH.pose(s)
    a = (x - offsets[0] * math.sin(th), y + offsets[0] * math.cos(th), s)
    b = (a[0] + lever * math.cos(th), a[1] + lever * math.sin(th) + offsets[1], s + lever)
    want = PATH.foot_near(*a) + PATH.foot_near(*b)
    assert PATH.feet_near(*a, *b) == want
    assert tuple(float(v) for v in kernels.feet_near(*a, *b, TABLE)) == want


@pytest.mark.parametrize("point, window", [((math.nan, 1.0), {}), ((1.0, math.nan), {"s_min": 0.0, "s_max": 5.0,
                                                                                       "s_hint": 2.0}),
                                           ((1.0, 0.5), {"s_min": math.nan})])
def test_a_non_finite_point_or_window_is_refused_not_projected_to_nan(point, window):
    with pytest.raises(ValueError):
        PATH._project(*point, **window)
