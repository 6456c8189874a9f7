"""The estimator's compiled kernels: each the same as its plain Python function (to the bit for the
scalar loop; to rounding where matrix products run, which compiled go to SciPy's BLAS and plain to
NumPy's: the same bits with the wheels this project installs, not necessarily with other builds),
the filter's update the textbook Kalman update, the Jacobian the model's derivative, and a whole
field run the same with the plain functions as with the compiled ones (the path's kernels too,
:mod:`offset_tracking.geometry.kernels`, tested in test_geometry_kernels.py, and the preview law's,
:mod:`offset_tracking.controllers.kernels`, in test_controller_kernels.py)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from offset_tracking.controllers import inversion
from offset_tracking.controllers import kernels as controller_kernels
from offset_tracking.estimation import kernels
from offset_tracking.geometry import kernels as geometry_kernels
from offset_tracking.plant.slip import GRAVITY
from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate

pytest.importorskip("numba")

SAME = {"rtol": 1e-12, "atol": 1e-18}  # compiled against plain, where BLAS runs
small = st.floats(-0.3, 0.3)
CONSTANTS = (0.01, 0.6, 0.005, 0.25, 0.25, math.exp(-0.01 / 0.4), (0.4 / 0.01) * (1 - math.exp(-0.01 / 0.4)), 0.4,
             1.5)


def _random_covariance(rng, n):
    A = rng.normal(size=(n, n)) * 0.05
    return A @ A.T + np.diag(rng.uniform(1e-6, 1e-3, n))


@settings(max_examples=60, deadline=None)
@given(th=st.floats(-3.0, 3.0), d=small, slip=st.tuples(small, small, small, small), speed=st.floats(0.0, 3.0),
       n=st.integers(0, 40), rest=st.floats(0.0, 0.01), start=st.floats(-0.1, 3.5), seed=st.integers(0, 2 ** 16))
def test_the_compiled_propagation_is_the_plain_one_to_the_bit(th, d, slip, speed, n, rest, start, seed):
    rng = np.random.default_rng(seed)
    times = np.cumsum(rng.uniform(0.01, 0.1, 30))
    values = rng.uniform(-0.7, 0.7, 30)  # (beyond the limit too: clipped)
    samples = np.sort(rng.uniform(0.0, 0.5, 4))
    # from a start before, among or after the commands (the one in force found by bisection), over
    # n steps and a rest (none: a span of at most 1e-12 s runs nothing)
    args = (0.1, -0.2, th, d, start, start + n * 0.01 + rest, speed, bool(seed % 2), *[s * 0.1 for s in slip], 0.03,
            -0.05)
    out_c, out_p = np.zeros(4), [0.0] * 4
    # the compiled loop reads the first 30 of longer buffers (a NaN beyond them would show), the
    # constants as an array, as the predictor passes them
    padded_t, padded_v = np.r_[times, np.full(10, np.nan)], np.r_[values, np.full(10, np.nan)]
    got = kernels.kernel("propagate")(*args, padded_t, padded_v, 30, 0.05, np.array(CONSTANTS), samples, 0, out_c)
    want = kernels.propagate(*args, times.tolist(), values.tolist(), 30, 0.05, CONSTANTS, samples.tolist(), 0, out_p)
    assert got == want
    assert out_c.tolist()[:got[4]] == out_p[:got[4]]


def _model(x, v, L, nx, ny, lag, u):
    """ẋ of the filter's continuous model (ekf's module docstring), the actuator a linear lag."""
    X, Y, th, d, b_r, k_r, b_f, k_f = x[:8]
    a = GRAVITY * (ny * math.cos(th) - nx * math.sin(th)) - v * v * math.tan(d) / L
    br, bf = b_r + k_r * a, b_f + k_f * a
    out = np.zeros(len(x))
    out[:4] = (v * math.cos(th + br), v * math.sin(th + br), v * math.cos(br) * (math.tan(d + bf) - math.tan(br)) / L,
               lag * (d - u))
    return out


@settings(max_examples=40, deadline=None)
@given(th=st.floats(-3.0, 3.0), d=small, slip=st.tuples(small, small, small, small), v=st.floats(0.2, 3.0),
       n=st.sampled_from([8, 9]))
def test_the_transition_is_the_models_derivative_and_compiles_to_the_plain_one(th, d, slip, v, n):
    b_r, k_r, b_f, k_f = (s * 0.1 for s in slip)
    args = (th, d, b_r, k_r, b_f, k_f, v, 1.5, 0.05, -0.08, -2.5, True, n)
    span = 1e-6
    Phi = kernels.kernel("transition")(*args, span)
    np.testing.assert_allclose(Phi, kernels.transition(*args, span), **SAME)
    A = (Phi - np.eye(n)) / span  # Φ = I + A Δt + O(Δt²)
    x = np.array([0.0, 0.0, th, d, b_r, k_r, b_f, k_f] + [0.0] * (n - 8))
    numeric = np.zeros((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = 1e-6
        numeric[:, j] = (_model(x + e, v, 1.5, 0.05, -0.08, -2.5, 0.0) - _model(x - e, v, 1.5, 0.05, -0.08, -2.5, 0.0)
                         ) / 2e-6
    numeric[3, 3] = -2.5  # (the lag's sensitivity, as given)
    scale = 1e-5 * max(1.0, np.abs(numeric).max())
    rows = [0, 1, 3] + list(range(4, n))
    np.testing.assert_allclose(A[rows], numeric[rows], atol=scale)
    # the heading's row takes cos β_R ≈ 1 and drops its derivative (β_R is a few hundredths of a
    # rad on a field): the difference is of the order of β_R times the row
    a = GRAVITY * (-0.08 * math.cos(th) - 0.05 * math.sin(th)) - v * v * math.tan(d) / 1.5
    beta = abs(b_r + k_r * a)
    np.testing.assert_allclose(A[2], numeric[2], atol=scale + 2.0 * beta * (np.abs(numeric[2]).max() + v / 1.5))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 16), clone=st.booleans())
def test_the_covariance_propagation_is_phi_p_phi_t_plus_q_dt(seed, clone):
    rng = np.random.default_rng(seed)
    P, Phi, Q = _random_covariance(rng, 9), np.eye(9) + 0.05 * rng.normal(size=(9, 9)), np.diag(rng.uniform(0, 1e-4, 9))
    c = rng.normal(size=9) if clone else np.empty(0)
    got = kernels.kernel("propagate_covariance")(P, Phi, Q, 0.1, c)
    want = kernels.propagate_covariance(P, Phi, Q, 0.1, c)
    # loops on both sides (no BLAS): the same bits; the result symmetric to the bit
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    np.testing.assert_array_equal(got[0], got[0].T)
    # NumPy's products sum in another order: rounding of the terms' size (cancellation)
    scale = 1e-15 * np.abs(Phi).max() ** 2 * np.abs(P).max()
    np.testing.assert_allclose(got[0], Phi @ P @ Phi.T + 0.1 * Q, rtol=1e-12, atol=scale)
    if clone:
        np.testing.assert_allclose(got[1], Phi @ c, rtol=1e-12, atol=1e-15 * np.abs(Phi).max() * np.abs(c).max())


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2 ** 16), m=st.sampled_from([3, 4]), gyro=st.booleans(), gate=st.sampled_from([0.0, 25.0]))
def test_the_update_is_the_textbook_kalman_update_and_compiles_to_the_plain_one(seed, m, gyro, gate):
    rng = np.random.default_rng(seed)
    n = 9
    P = _random_covariance(rng, n)
    innov = rng.normal(size=m) * 0.01
    R = np.diag(rng.uniform(1e-5, 1e-3, m))
    C = P[:, 2] * 0.5  # the cloned heading's covariance with the state
    var0, dt, residual, var = P[2, 2], 0.1, rng.normal() * 0.01, 1e-6
    args = (P, innov, R, gyro, dt, C, var0, residual, var, gate)
    code, P_c, dx_c = kernels.kernel("update")(*args)
    code_p, P_p, dx_p = kernels.update(*args)
    assert code == code_p
    np.testing.assert_allclose(P_c, P_p, **SAME)
    np.testing.assert_allclose(dx_c, dx_p, **SAME)
    # the textbook: the gyro's row (on the state augmented with θ(t0)), then the fix's H = [I_m 0]
    Pk, xk = P.copy(), np.zeros(n)
    if gyro:
        v = P[:, 2] + dt * P[:, 8] - C
        s = v[2] + dt * v[8] - (C[2] + dt * C[8] - var0) + var * dt * dt
        if not (gate > 0 and (residual * dt) ** 2 > gate * s):
            Pk, xk = P - np.outer(v, v) / s, v / s * residual * dt
    H = np.eye(n)[:m]
    nu = innov - xk[:m]
    S = H @ Pk @ H.T + R
    refused = gate > 0 and nu @ np.linalg.solve(S, nu) > gate
    assert bool(code & 2) == refused
    if not refused:
        K = Pk @ H.T @ np.linalg.inv(S)
        np.testing.assert_allclose(P_c, (np.eye(n) - K @ H) @ Pk, atol=1e-12)
        np.testing.assert_allclose(dx_c, xk + K @ nu, atol=1e-12)
    else:
        assert np.array_equal(P_c, P) and not dx_c.any()


def test_a_field_run_is_the_same_with_the_plain_functions(monkeypatch):
    sc = load_scenario("path1_rear_field").with_changes(simulation={"max_time": 8.0, "seed": 5})
    compiled = simulate(sc, sc.build_controller(sc.params_for("optimal_preview")))
    monkeypatch.setenv("OFFSET_TRACKING_NO_JIT", "1")  # the plain functions, for the estimators built from now on
    monkeypatch.setattr(kernels._KERNELS, "compiled", {})
    monkeypatch.setattr(geometry_kernels._KERNELS, "compiled", {})  # the path's pose and projection too
    monkeypatch.setattr(controller_kernels._KERNELS, "compiled", {})  # and the preview law's reads of the nominal
    monkeypatch.setattr(inversion, "_CACHE", {})  # (a nominal holds the kernel it was built with)
    monkeypatch.setattr(inversion, "_SLIP_CACHE", {})
    plain = simulate(sc, sc.build_controller(sc.params_for("optimal_preview")))
    assert len(compiled.log["t"]) > 100
    for key in ("steering_command", "implement_error", "x", "y"):  # (the same bits with this project's wheels)
        np.testing.assert_allclose(compiled.log[key], plain.log[key], rtol=0, atol=1e-9, err_msg=key)
    np.testing.assert_allclose(np.asarray(compiled.estimates["covariance"]), np.asarray(plain.estimates["covariance"]),
                               rtol=1e-9, atol=1e-15)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 16), m=st.sampled_from([3, 4]), gyro=st.booleans(), gate=st.sampled_from([0.0, 25.0]))
def test_the_fused_filter_step_is_the_covariance_step_then_the_update(seed, m, gyro, gate):
    """filter_fix (the last chunk's covariance step and the update at the fix in one call) is
    propagate_covariance then update, the clone propagated as the update's C, to the bit,
    compiled and plain."""
    rng = np.random.default_rng(seed)
    P, Phi, Q = _random_covariance(rng, 9), np.eye(9) + 0.05 * rng.normal(size=(9, 9)), np.diag(rng.uniform(0, 1e-4, 9))
    clone = P[:, 2] * 0.5 if gyro else np.empty(0)
    innov, R = rng.normal(size=m) * 0.01, np.diag(rng.uniform(1e-5, 1e-3, m))
    rest = (gyro, 0.1, P[2, 2], rng.normal() * 0.01, 1e-6, gate)
    for compiled in (True, False):
        get = kernels.kernel if compiled else (lambda name: getattr(kernels, name))
        P1, C = get("propagate_covariance")(P, Phi, Q, 0.1, clone)
        want = get("update")(P1, innov, R, rest[0], rest[1], C if gyro else np.empty(0), *rest[2:])
        got = get("filter_fix")(P, Phi, Q, 0.1, clone, innov, R, *rest)
        assert got[0] == want[0] and np.array_equal(got[1], want[1]) and np.array_equal(got[2], want[2])
