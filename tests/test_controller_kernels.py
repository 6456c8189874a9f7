"""The preview laws' compiled reads of the nominal: the same as the plain functions to the bit, and
the interpolation they document, checked against NumPy's ``np.interp`` of the nominal's and the
slip response's own arrays."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from offset_tracking._jit import jit_enabled
from offset_tracking.controllers import kernels
from offset_tracking.controllers.inversion import nominal_for, slip_response_for
from offset_tracking.geometry import Path, arc, clothoid, straight
from offset_tracking.plant.vehicle import Implement

pytest.importorskip("numba")
needs_jit = pytest.mark.skipif(not jit_enabled(), reason="OFFSET_TRACKING_NO_JIT is set: nothing compiled to compare")

L, LIMIT = 1.2, 0.6
PATH = Path.from_primitives([straight(6.0), clothoid(3.0, 0.0, 0.2), arc(5.0, 6.0, "left"), clothoid(3.0, 0.2, 0.0),
                             straight(6.0)])
IMPLEMENT = Implement(-1.5, 0.3)
NOMINAL = nominal_for(PATH, IMPLEMENT, L, LIMIT)
RESPONSE = slip_response_for(PATH, IMPLEMENT, L, LIMIT)
COEFFS = st.tuples(*[st.floats(-0.05, 0.05)] * 8)


def _state(function, s, half_step, lag, slip, coeffs):
    flat, start, step = (RESPONSE._flat, RESPONSE.start, RESPONSE.step) if slip else (np.zeros((24, 2)), 0.0, 1.0)
    return function(NOMINAL._table, NOMINAL.start, NOMINAL.step, s, half_step, lag, flat, start, step, slip, *coeffs)


@needs_jit
@settings(max_examples=300, deadline=None)
@given(s=st.floats(-2.0, PATH.length + 2.0), half_step=st.floats(0.0, 0.1), lag=st.floats(0.0, 0.5),
       slip=st.booleans(), coeffs=COEFFS)
def test_the_compiled_nominal_state_is_the_plain_one_to_the_bit(s, half_step, lag, slip, coeffs):
    compiled = kernels.kernel("nominal_state")
    assert compiled is not kernels.nominal_state
    got = _state(compiled, s, half_step, lag, slip, coeffs)
    assert got == tuple(float(v) for v in _state(kernels.nominal_state, s, half_step, lag, slip, coeffs))


@settings(max_examples=200, deadline=None)
@given(s=st.floats(0.5, PATH.length - 0.5), half_step=st.floats(0.0, 0.1), lag=st.floats(0.0, 0.5), coeffs=COEFFS)
def test_the_nominal_state_interpolates_the_nominal_and_its_slip_response(s, half_step, lag, coeffs):
    """y*, θ*, θ_2*, δ* at s, u* = δ* + lag dδ*/dℓ at s − half_step ds/dℓ, each plus Σ c_j times the
    slip response's row (the front axle's for δ* and its slope too), by ``np.interp``."""
    grid = NOMINAL.grid
    at = lambda values, where: float(np.interp(where, grid, values))  # noqa: E731
    y, th, th2, d, u, dth = NOMINAL.state(s, half_step, lag, RESPONSE, coeffs)
    back = s - half_step * at(NOMINAL.advance, s)
    r_grid = RESPONSE.start + RESPONSE.step * np.arange(RESPONSE.rear.shape[2])
    c_r, c_f = coeffs[:4], coeffs[4:]

    def slip(q_rear, q_front, where):
        total = sum(c * np.interp(where, r_grid, RESPONSE.rear[j, q_rear]) for j, c in enumerate(c_r))
        if q_front is not None:
            total += sum(c * np.interp(where, r_grid, RESPONSE.front[j, q_front]) for j, c in enumerate(c_f))
        return float(total)

    want = (at(NOMINAL.lateral, s) + slip(0, None, s), at(NOMINAL.heading, s), at(NOMINAL.implement_heading, s),
            at(NOMINAL.steering, s) + slip(2, 0, s),
            at(NOMINAL.steering, back) + lag * at(NOMINAL.steering_slope, back)
            + slip(2, 0, back) + lag * slip(3, 1, back),
            slip(1, None, s))
    assert (y, th, th2, d, u, dth) == pytest.approx(want, abs=1e-12)
    # without the response: the nominal alone, and Nominal.at the heading errors off the path's
    y_0, th_0, th2_0, d_0, u_0, dth_0 = NOMINAL.state(s, half_step, lag)
    assert (y_0, d_0, dth_0) == pytest.approx((at(NOMINAL.lateral, s), at(NOMINAL.steering, s), 0.0), abs=1e-12)
    heading = PATH.pose(s)[2]
    assert NOMINAL.at(s, heading)[1] == pytest.approx(math.remainder(th_0 - heading, math.tau), abs=1e-15)


def _table(rng, n, columns):
    at = np.cumsum(rng.uniform(0.01, 0.2, n))
    return at, rng.normal(size=(n, columns))


@needs_jit
@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2 ** 16), where=st.floats(-0.5, 1.5), slip=st.booleans(), coeffs=COEFFS)
def test_the_compiled_feedforward_read_is_the_plain_one_to_the_bit(seed, where, slip, coeffs):
    at, table = _table(np.random.default_rng(seed), 40, 9)
    s = at[0] + where * (at[-1] - at[0])
    compiled = kernels.kernel("feedforward_at")
    assert compiled(at, table, s, slip, *coeffs) == float(kernels.feedforward_at(at, table, s, slip, *coeffs))


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2 ** 16), where=st.floats(-0.5, 1.5), coeffs=COEFFS)
def test_the_feedforward_read_interpolates_its_table(seed, where, coeffs):
    """Column 0 plus Σ c_k column k, each by ``np.interp`` over ``at``; 0 outside the table; one
    column only without the slip."""
    at, table = _table(np.random.default_rng(seed), 40, 9)
    s = at[0] + where * (at[-1] - at[0])
    inside = at[0] < s < at[-1]
    want = np.interp(s, at, table[:, 0]) + sum(c * np.interp(s, at, table[:, k + 1]) for k, c in enumerate(coeffs))
    fn = kernels.kernel("feedforward_at")
    assert fn(at, table, s, True, *coeffs) == pytest.approx(want if inside else 0.0, abs=1e-12)
    assert fn(at, table[:, :1].copy(), s, False, *coeffs) == pytest.approx(
        np.interp(s, at, table[:, 0]) if inside else 0.0, abs=1e-12)


@pytest.mark.parametrize("compiled", [True, False])
def test_a_nan_arc_length_raises_instead_of_reading_anywhere(compiled):
    """As the plain code's int(nan) did: the law's step then reports invalid input (unchecked, the
    compiled read would index the tables at an undefined place)."""
    state = kernels.kernel("nominal_state") if compiled else kernels.nominal_state
    read = kernels.kernel("feedforward_at") if compiled else kernels.feedforward_at
    with pytest.raises(ValueError, match="NaN arc length"):
        _state(state, math.nan, 0.05, 0.1, True, (0.0,) * 8)
    at, table = _table(np.random.default_rng(0), 10, 9)
    with pytest.raises(ValueError, match="NaN arc length"):
        read(at, table, math.nan, True, *(0.0,) * 8)
    # an infinite one reads the ends, as before
    assert _state(state, math.inf, 0.0, 0.0, False, (0.0,) * 8)[0] == NOMINAL.lateral[-1]
    assert read(at, table, math.inf, False, *(0.0,) * 8) == 0.0


@needs_jit
def test_integer_arguments_reuse_the_compiled_float_version():
    """``Nominal.at``/``command_at``/``state`` pass floats: an int from a caller does not compile
    another version of the kernel (about a second at its first call)."""
    compiled = kernels.kernel("nominal_state")
    NOMINAL.at(3.0, 0.0)
    before = list(compiled.signatures)
    assert NOMINAL.at(3, 0) == NOMINAL.at(3.0, 0.0)
    assert NOMINAL.command_at(2, 1) == NOMINAL.command_at(2.0, 1.0)
    assert list(compiled.signatures) == before


def _blend_inputs(seed):
    rng = np.random.default_rng(seed)
    at_m, margin = _table(rng, 30, 9)
    at_p, precise = _table(rng, 30, 9)
    return rng.normal(size=10), at_m, margin, at_p, precise, tuple(rng.normal(scale=0.1, size=10))


@needs_jit
@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2 ** 16), share=st.sampled_from([0.0, 1.0, 0.3, 0.999]) | st.floats(0.0, 1.0),
       where=st.floats(-0.2, 1.2), correct=st.booleans(), slip=st.booleans(), coeffs=COEFFS)
def test_the_compiled_blended_step_is_the_plain_one_to_the_bit(seed, share, where, correct, slip, coeffs):
    gains, at_m, margin, at_p, precise, x = _blend_inputs(seed)
    s = at_m[0] + where * (at_m[-1] - at_m[0])
    args = (gains, at_m, margin, at_p, precise, share, *x, correct, s, slip, *coeffs)
    compiled = kernels.kernel("blended_du")
    assert compiled is not kernels.blended_du
    assert compiled(*args) == float(kernels.blended_du(*args))


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2 ** 16), share=st.floats(0.0, 1.0), where=st.floats(0.05, 0.95), correct=st.booleans(),
       coeffs=COEFFS)
def test_the_blended_step_is_the_two_designs_mixed_by_their_share(seed, share, where, correct, coeffs):
    """(1 − λ) Δu_margin + λ Δu_precise, each −ff − K (x − x*) − Σ f_r (Δy + I_s Δθ̃ − e_I) with
    its own gains and its own feed-forward table (read by ``np.interp``)."""
    gains, at_m, margin, at_p, precise, x = _blend_inputs(seed)
    y, th, d, u, y_n, th_n, d_n, u_n, e_i, i_s = x
    s = max(at_m[0], at_p[0]) + where * (min(at_m[-1], at_p[-1]) - max(at_m[0], at_p[0]))

    def design(g, at, table):
        ff = np.interp(s, at, table[:, 0]) + sum(c * np.interp(s, at, table[:, k + 1]) for k, c in enumerate(coeffs))
        du = -ff - float(np.dot(g[:4], [y - y_n, th - th_n, d - d_n, u - u_n]))
        return du - (g[4] * (y - y_n + i_s * (th - th_n) - e_i) if correct else 0.0)

    want = (1.0 - share) * design(gains[:5], at_m, margin) + share * design(gains[5:], at_p, precise)
    got = kernels.kernel("blended_du")(gains, at_m, margin, at_p, precise, share, *x, correct, s, True, *coeffs)
    assert got == pytest.approx(want, abs=1e-9)


@pytest.mark.parametrize("compiled", [True, False])
@settings(max_examples=400, deadline=None)
@given(x=st.floats(-1e6, 1e6) | st.integers(-40, 40).map(lambda k: k * math.pi),
       y=st.sampled_from([math.tau, 1.0, 0.5, 3.0]) | st.floats(1e-3, 1e3))
def test_the_kernels_remainder_is_maths_to_the_bit(compiled, x, y):
    """Exact multiples, halfway cases (k π of τ: to the even multiple) and arbitrary values."""
    fn = kernels.kernel("remainder") if compiled else kernels.remainder
    got, want = fn(x, y), math.remainder(x, y)
    assert got == want and math.copysign(1.0, got) == math.copysign(1.0, want)


@pytest.mark.parametrize("compiled", [True, False])
def test_the_kernels_remainder_at_special_values(compiled):
    fn = kernels.kernel("remainder") if compiled else kernels.remainder
    for halfway in (0.5, 1.5, 2.5, -2.5):  # even multiples: 0, 2, 2, −2
        assert fn(halfway, 1.0) == math.remainder(halfway, 1.0)
    assert math.isnan(fn(math.nan, math.tau)) and fn(1.0, math.inf) == 1.0
    for x, y in ((math.inf, math.tau), (1.0, 0.0)):
        with pytest.raises(ValueError):
            math.remainder(x, y)
        with pytest.raises(ValueError):
            fn(x, y)


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2 ** 16), s=st.floats(-2.0, PATH.length + 2.0), heading=st.floats(-10.0, 10.0),
       share=st.floats(0.0, 1.0), slip=st.booleans(), correct=st.booleans(), coeffs=COEFFS)
def test_the_nominal_step_is_the_state_the_heading_error_and_the_blend_to_the_bit(seed, s, heading, share, slip,
                                                                                   correct, coeffs):
    """:func:`nominal_step` (compiled and plain) = :func:`nominal_state`, math.remainder of its
    heading off the path's, and :func:`blended_du`, called one after the other."""
    gains, _, margin, _, precise, x = _blend_inputs(seed)
    at = np.linspace(-1.0, PATH.length + 1.0, 30)
    y, th, d, u, e_i = x[:5]
    coeffs = coeffs if slip else (0.0,) * 8
    flat, r_start, r_step = (RESPONSE._flat, RESPONSE.start, RESPONSE.step) if slip else (np.zeros((24, 2)), 0.0, 1.0)
    head = (NOMINAL._table, NOMINAL.start, NOMINAL.step, s, 0.05, 0.1, flat, r_start, r_step, slip, *coeffs)
    y_n, theta, _, d_n, u_n, dth = kernels.nominal_state(*head)
    th_n = math.remainder(theta - heading, math.tau) + (dth if slip else 0.0)
    want = kernels.blended_du(gains, at, margin, at, precise, share, y, th, d, u, y_n, th_n, d_n, u_n, e_i, -1.5,
                              correct, s, slip, *coeffs)
    args = (*head, heading, gains, at, margin, at, precise, share, y, th, d, u, e_i, -1.5, correct)
    assert kernels.nominal_step(*args) == want
    if jit_enabled():
        assert kernels.kernel("nominal_step")(*args) == float(want)
