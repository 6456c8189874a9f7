"""The estimator's inner loops as plain functions of numbers and arrays, compiled by Numba.

A control step on the field plant runs the models forward over the fix's age and the dead time
(:func:`propagate`, about 20 integration steps) and, when a fix arrives, the filter's covariance
propagation (:func:`transition`, :func:`propagate_covariance`) and update (:func:`update`). In
plain Python with NumPy that is ~100 µs, most of it the interpreter's and NumPy's per-call
overhead on 9 × 9 matrices; compiled, a few µs.

Each function is written once. :func:`kernel` returns its compiled version (Numba's
``njit(cache=True)``; compiled at the first call and cached on disk next to this file: 15–25 s
the first time, about 0.5 s to load after; :class:`~.ekf.Estimator` calls them once when it is
built, so that a control loop never waits for them), or the plain function itself with
``OFFSET_TRACKING_NO_JIT=1`` set, or if Numba is missing. The two do the same floating-point
operations in the same order; the Cholesky solve is the same LAPACK routine in both (SciPy's
``cython_lapack.dposv``, what ``scipy.linalg.lapack.dposv`` calls). The matrix products are
written as loops (each sum left to right): on 9 × 9 matrices a product's call to BLAS and the
arrays it hands back cost more than its arithmetic, and loops give the same bits compiled and
plain on any build of NumPy and SciPy (they differ from BLAS's products in the last bits, 3e-14
relative where terms cancel). :func:`filter_fix` applies the covariance's last step to a fix and
the update there in one call (one call's overhead and no intermediate arrays handed back).
"""

from __future__ import annotations

import ctypes
import functools
import math

import numpy as np
from scipy.linalg import cython_lapack as _cython_lapack

from .._jit import Kernels, with_globals
from ..plant.slip import GRAVITY

__all__ = ["kernel", "propagate", "propagate_pair", "transition", "propagate_covariance", "update", "filter_fix",
           "warm_up"]

_TH, _D, _BG = 2, 3, 8  # the state's heading, actuator angle and (ninth) gyro-bias indices


def _lapack_dposv():
    """SciPy's LAPACK ``dposv`` (what ``scipy.linalg.lapack.dposv`` wraps) as a ctypes function of
    eight pointers (uplo, n, nrhs, a, lda, b, ldb, info), callable from Python and from Numba."""
    capsule = _cython_lapack.__pyx_capi__["dposv"]
    api = ctypes.pythonapi
    api.PyCapsule_GetName.restype = ctypes.c_char_p
    api.PyCapsule_GetName.argtypes = [ctypes.py_object]
    api.PyCapsule_GetPointer.restype = ctypes.c_void_p
    api.PyCapsule_GetPointer.argtypes = [ctypes.py_object, ctypes.c_char_p]
    signature = api.PyCapsule_GetName(capsule)
    address = api.PyCapsule_GetPointer(capsule, signature)
    # its integers: C int (LP64, SciPy's wheels) or 64-bit (an ILP64 build)
    wide = b"int64" in signature or b"long" in signature
    return ctypes.CFUNCTYPE(None, *[ctypes.c_void_p] * 8)(address), np.int64 if wide else np.int32


_DPOSV, _LAPACK_INT = _lapack_dposv()


def propagate(x, y, th, d, t0, t1, speed, use_slip, b_r, k_r, b_f, k_f, nx, ny, times, values, nk, initial,
              constants, samples, si, out):
    """The models run forward (:meth:`~offset_tracking.estimation.Predictor.run`) from ``t0`` to
    ``t1`` in steps of h (the last one the rest; none for a span of at most 1e-12 s), with the
    first ``nk`` commands (``times``, ``values``: longer buffers are read only that far; before
    the first, the ``initial`` command), the actuator's angle at each of ``samples[si:]`` that
    falls in the run written to ``out``. ``constants``: (h, δ_max, dead band, rate limit, dead
    time, e^(−h/τ), the mean's factor (τ/h)(1 − e^(−h/τ)), τ, L); (n_x, n_y) the terrain normal's
    horizontal part. Returns (X, Y, θ, δ, the number of angles written)."""
    h, limit, band, max_rate, dead = constants[0], constants[1], constants[2], constants[3], constants[4]
    decay, mean_factor, tc, L = constants[5], constants[6], constants[7], constants[8]
    span = t1 - t0
    if span <= 1e-12:
        return x, y, th, d, 0
    n = int(span / h + 1e-6)
    rest = span - n * h
    if rest > 1e-9:
        n += 1
    else:
        rest = h
    # the command in force at t0 − dead time: the last one at or before it (bisect.bisect_right)
    key = t0 - dead + 1e-9
    lo, hi = 0, nk
    while lo < hi:
        mid = (lo + hi) // 2
        if key < times[mid]:
            hi = mid
        else:
            lo = mid + 1
    k = lo - 1
    gnx, gny = GRAVITY * nx, GRAVITY * ny
    tan, cos, sin = math.tan, math.cos, math.sin
    u = values[k] if k >= 0 else initial
    # the next command's time (inf: none), the command clipped to the limit
    next_t = times[k + 1] if k + 1 < nk else math.inf
    target_u = -limit if u < -limit else (limit if u > limit else u)
    v2 = speed * speed
    ds_h = speed * h  # a full step's travel and largest angle change
    max_change_h = max_rate * h
    n_samples = len(samples)
    m = 0
    last = n - 1
    for i in range(n):
        tau = t0 + i * h
        while next_t <= tau - dead + 1e-9:
            k += 1
            u = values[k]
            target_u = -limit if u < -limit else (limit if u > limit else u)
            next_t = times[k + 1] if k + 1 < nk else math.inf
        while si < n_samples and samples[si] < tau + 0.5 * h:
            out[m] = d
            m += 1
            si += 1
        # the actuator (SteeringActuator.step, with its mean over the step)
        target = target_u
        if abs(target - d) <= band:
            target = d
        if i < last or rest == h:
            if decay > 0.0:
                new = target + (d - target) * decay
                mean = target + (d - target) * mean_factor
            else:
                new = mean = target
            max_change = max_change_h
            ds = ds_h
        else:
            dt = rest
            if tc > 0:
                dec = math.exp(-dt / tc)
                new = target + (d - target) * dec
                mean = target + (d - target) * (tc / dt) * (1.0 - dec)
            else:
                new = mean = target
            max_change = max_rate * dt
            ds = speed * dt
        change = new - d
        if change > max_change or change < -max_change:
            change = max_change if change > 0 else -max_change
            mean = d + 0.5 * change
        d = d + change
        d = -limit if d < -limit else (limit if d > limit else d)
        mean = -limit if mean < -limit else (limit if mean > limit else mean)
        if use_slip:
            tm = tan(mean)
            a = gny * cos(th) - gnx * sin(th) - v2 * tm / L
            br = b_r + k_r * a
            bf = b_f + k_f * a
            b2 = br * br
            if b2 < 0.01:  # |β_R| < 0.1 rad: cos β_R and tan β_R by their series (to 6e-9)
                dth = ds * (1.0 - 0.5 * b2 + b2 * b2 / 24.0) * (
                    tan(mean + bf) - br * (1.0 + b2 / 3.0 + 0.13333333333333333 * b2 * b2)) / L
            else:
                dth = ds * cos(br) * (tan(mean + bf) - tan(br)) / L
        else:
            br = 0.0
            dth = ds * tan(mean) / L
        half = 0.5 * dth
        h2 = half * half
        # the chord 2 sin(Δθ/2)/κ = ds sinc(Δθ/2): its series to 1e-16 for |Δθ/2| < 0.01
        chord = ds * (1.0 - h2 / 6.0 * (1.0 - h2 / 20.0)) if h2 < 1e-4 else ds * sin(half) / half
        mid = th + br + half
        x += chord * cos(mid)
        y += chord * sin(mid)
        th += dth
    return x, y, th, d, m


def propagate_pair(x, y, th, d, t0, t1, b_r, k_r, b_f, k_f, xa, ya, tha, da, ta0, ta1, from_now, c_r, g_r, c_f, g_f,
                   use_slip, speed, nx, ny, times, values, nk, initial, constants):
    """Two runs of :func:`propagate` in one call (the estimate's now-state and its prediction
    over the dead time, :meth:`~offset_tracking.estimation.Estimator.estimate`): (X, Y, θ, δ)
    from ``t0`` to ``t1`` with the slip (b_R, k_R, b_F, k_F), then from ``ta0`` to ``ta1`` with
    the slip (``c_r``, ``g_r``, ``c_f``, ``g_f``), started at (``xa``, ``ya``, ``tha``, ``da``) or,
    with ``from_now``, at the first run's end. Returns both ends, eight floats."""
    none = np.empty(0)
    x, y, th, d, _ = propagate(x, y, th, d, t0, t1, speed, use_slip, b_r, k_r, b_f, k_f, nx, ny, times, values, nk,
                               initial, constants, none, 0, none)
    if from_now:
        xa, ya, tha, da = x, y, th, d
    xa, ya, tha, da, _ = propagate(xa, ya, tha, da, ta0, ta1, speed, use_slip, c_r, g_r, c_f, g_f, nx, ny, times,
                                   values, nk, initial, constants, none, 0, none)
    return x, y, th, d, xa, ya, tha, da


def _product(A, B):
    """A B of two square matrices as loops, each entry's sum over k left to right (on 9 × 9
    matrices a call to BLAS and the array it hands back cost more than the arithmetic)."""
    n = A.shape[0]
    out = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            total = 0.0
            for k in range(n):
                total += A[i, k] * B[k, j]
            out[i, j] = total
    return out


def transition(th, d, b_r, k_r, b_f, k_f, v, L, nx, ny, lag, slip, n, span):
    """Φ = I + A Δt + (A Δt)²/2 over ``span`` s, A = ∂ẋ/∂x of the continuous model (module
    docstring of :mod:`.ekf`) at heading θ, angle δ and the slip parameters; speed v, wheelbase
    L, (n_x, n_y) the terrain normal's horizontal part; ``lag`` the actuator's sensitivity (−1/τ, 0 while the rate
    limit binds); ``slip`` false: the slip's columns zero; n the state's size (8, 9 with the
    gyro's bias)."""
    cos_d = math.cos(d)
    sec2 = 1.0 / (cos_d * cos_d)
    a = GRAVITY * (ny * math.cos(th) - nx * math.sin(th)) - v * v * math.tan(d) / L
    a_th = -GRAVITY * (ny * math.sin(th) + nx * math.cos(th))
    a_d = -v * v * sec2 / L
    br, bf = b_r + k_r * a, b_f + k_f * a
    fx, fy = -v * math.sin(th + br), v * math.cos(th + br)
    c1, c2 = math.cos(d + bf), math.cos(br)
    t1, t2 = 1.0 / (c1 * c1), 1.0 / (c2 * c2)
    g = v / L
    A = np.zeros((n, n))
    A[0, 2], A[0, 3], A[0, 4], A[0, 5] = fx * (1.0 + k_r * a_th), fx * k_r * a_d, fx, fx * a  # X along θ + β_R
    A[1, 2], A[1, 3], A[1, 4], A[1, 5] = fy * (1.0 + k_r * a_th), fy * k_r * a_d, fy, fy * a  # Y
    A[2, 2], A[2, 3] = g * (t1 * k_f - t2 * k_r) * a_th, g * (t1 * (1.0 + k_f * a_d) - t2 * k_r * a_d)  # θ
    A[2, 6], A[2, 7], A[2, 4], A[2, 5] = g * t1, g * t1 * a, -g * t2, -g * t2 * a
    A[3, 3] = lag  # δ: the lag
    if not slip:
        A[:, 4:8] = 0.0
    A = A * span
    A2 = _product(A, A)
    Phi = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            Phi[i, j] = ((1.0 if i == j else 0.0) + A[i, j]) + 0.5 * A2[i, j]
    return Phi


def propagate_covariance(P, Phi, Q, span, clone):
    """(Φ P Φᵀ + Q Δt, Φ c): the covariance over ``span`` s and the cloned heading's covariance
    with the state ``clone`` (an empty array: none). Written as loops (on 9 × 9 matrices a
    product's call to BLAS costs more than its arithmetic); the upper triangle computed, the
    lower one its mirror (the result exactly symmetric)."""
    n = P.shape[0]
    PhiP = _product(Phi, P)
    out = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            total = 0.0
            for k in range(n):
                total += PhiP[i, k] * Phi[j, k]
            out[i, j] = total + Q[i, j] * span
            out[j, i] = out[i, j]
    if clone.shape[0]:
        moved = np.empty(n)
        for i in range(n):
            total = 0.0
            for k in range(n):
                total += Phi[i, k] * clone[k]
            moved[i] = total
        clone = moved
    return out, clone


def update(P, innov, R, gyro, dt, C, var0, residual, var, gate):
    """The measurement update of :meth:`~offset_tracking.estimation.Estimator._update` (its
    docstring): with ``gyro``, first the gyro's scalar row (the residual over the fix interval
    ``dt`` as a measurement of the state augmented with the previous fix's heading, ``C`` its
    covariance with the state, ``var0`` its variance, ``var`` the residual's white part), then
    the fix's rows H = [I_m 0] (``innov`` the m innovations, ``R`` their covariance) on the
    state it corrected, both gated (normalised innovation squared over ``gate``; 0: no gate).

    Returns
    -------
    code : int
        Two flags: 1 the gyro's row left out (refused, or none), 2 the fix refused (then P and dx
        are the input P and zeros).
    P : numpy.ndarray
        The covariance after the update.
    dx : numpy.ndarray
        The state's correction.
    """
    n = P.shape[0]
    m = innov.shape[0]
    code = 1
    dx_gyro = np.zeros(n)
    nu_in = innov.copy()
    P0 = P
    if gyro:
        v = P[:, _TH] + dt * P[:, _BG] - C  # Cov(state, w)
        s = v[_TH] + dt * v[_BG] - (C[_TH] + dt * C[_BG] - var0) + var * dt * dt
        r = residual * dt
        if not (gate > 0 and r * r > gate * s):
            gain = v / s
            P = P - v.reshape((n, 1)) * gain
            dx_gyro = gain * r
            for i in range(m):
                nu_in[i] = innov[i] - dx_gyro[i]  # the fix's rows about the corrected state
            code = 0
    rhs = np.empty((m, n + 1))
    rhs[:, :n] = P[:m]
    rhs[:, n] = nu_in
    S = P[:m, :m] + R
    # S⁻¹ rhs by LAPACK's dposv on S's upper triangle (as scipy.linalg.lapack.dposv(S, rhs)),
    # on column-major copies (the transposes' rows)
    k = n + 1
    a = np.empty((m, m))
    b = np.empty((k, m))
    for i in range(m):
        for j in range(m):
            a[j, i] = S[i, j]
        for j in range(k):
            b[j, i] = rhs[i, j]
    ints = np.array([m, k, m, m, 0], dtype=_LAPACK_INT)  # n, nrhs, lda, ldb, info
    uplo = np.array([85], dtype=np.uint8)  # "U"
    _DPOSV(uplo.ctypes, ints[0:].ctypes, ints[1:].ctypes, a.ctypes, ints[2:].ctypes, b.ctypes, ints[3:].ctypes,
           ints[4:].ctypes)
    if ints[4] != 0:  # (S is P's block plus a positive diagonal: not expected) the general solve
        b = np.ascontiguousarray(np.linalg.solve(S, rhs).T)
    # b[j, i] = (S⁻¹ rhs)[i, j]: its last row S⁻¹ ν, its first n rows Kᵀ's columns
    q = 0.0
    for i in range(m):
        q += rhs[i, n] * b[n, i]
    if gate > 0 and q > gate:
        return code | 2, P0, np.zeros(n)
    # dx = P Hᵀ S⁻¹ ν and P − P Hᵀ S⁻¹ H P, P Hᵀ = P[:, :m] (loops: see propagate_covariance)
    dx = np.empty(n)
    out = np.empty((n, n))
    for r in range(n):
        total = 0.0
        for i in range(m):
            total += P[r, i] * b[n, i]
        dx[r] = total + dx_gyro[r] if code == 0 else total
        for c in range(n):
            total = 0.0
            for i in range(m):
                total += P[r, i] * b[c, i]
            out[r, c] = P[r, c] - total
    return code, out, dx


def filter_fix(P, Phi, Q, span, clone, innov, R, gyro, dt, var0, residual, var, gate):
    """The covariance's last step to the fix (:func:`propagate_covariance` over ``span`` s, with
    the cloned heading's covariance ``clone``) and the update there (:func:`update`, the clone's
    covariance propagated as its ``C``) in one call (one call's overhead instead of two, and no
    intermediate arrays handed back): what :func:`update` returns."""
    P, C = propagate_covariance(P, Phi, Q, span, clone)
    return update(P, innov, R, gyro, dt, C, var0, residual, var, gate)


def _with_dposv_symbol(function):
    """``function`` with its global ``_DPOSV`` the external symbol ``offset_tracking_dposv``,
    registered with LLVM as SciPy's dposv: compiled code that calls it can be cached on disk (a
    ctypes function's address is not the same from one process to the next)."""
    from llvmlite import binding
    from numba.core import types as nb_types

    binding.add_symbol("offset_tracking_dposv", ctypes.cast(_DPOSV, ctypes.c_void_p).value)
    external = nb_types.ExternalFunction("offset_tracking_dposv", nb_types.void(*[nb_types.voidptr] * 8))
    return with_globals(function, {"_DPOSV": external})


# dposv bound by its symbol's name where compiled (an address would not cache)
_KERNELS = Kernels(globals(), ("propagate", "propagate_pair", "_product", "transition", "propagate_covariance",
                               "update", "filter_fix"),
                   calls={"filter_fix": ("propagate_covariance", "update"), "propagate_pair": ("propagate",),
                          "transition": ("_product",), "propagate_covariance": ("_product",)},
                   prepare={"update": _with_dposv_symbol})

#: ``kernel(name)``: the function ``name`` of this module ("propagate", "propagate_pair", "transition",
#: "propagate_covariance", "update", "filter_fix") compiled by Numba at its first call and cached on disk, or the
#: plain function with ``OFFSET_TRACKING_NO_JIT`` set or without Numba (:class:`~offset_tracking._jit.Kernels`).
kernel = _KERNELS


@functools.cache
def warm_up() -> None:
    """Call each compiled kernel once on small inputs (compiling it, or loading it from the disk
    cache), so that the first control step does not wait for it; once per process."""
    P, v = np.eye(9) * 1e-4, np.zeros(9)
    kernel("propagate")(0.0, 0.0, 0.0, 0.0, 0.0, 0.02, 1.0, True, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, np.zeros(1),
                        np.zeros(1), 1, 0.0, np.array([0.01, 0.6, 0.0, 0.5, 0.0, 0.9, 0.95, 0.3, 1.5]), np.empty(0),
                        0, np.empty(0))
    for slip in (True, False):
        kernel("propagate_pair")(*(0.0,) * 4, 0.0, 0.02, *(0.0,) * 8, 0.0, 0.02, True, *(0.0,) * 4, slip, 1.0, 0.0, 0.0,
                                 np.zeros(1), np.zeros(1), 1, 0.0,
                                 np.array([0.01, 0.6, 0.0, 0.5, 0.0, 0.9, 0.95, 0.3, 1.5]))
    Phi = kernel("transition")(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.5, 0.0, 0.0, -1.0, True, 9, 0.1)
    kernel("propagate_covariance")(P, Phi, P, 0.1, v)
    kernel("propagate_covariance")(P, Phi, P, 0.1, np.empty(0))
    for m in (3, 4):
        kernel("update")(P, np.zeros(m), np.eye(m) * 1e-4, True, 0.1, v, 1e-4, 0.0, 1e-6, 30.0)
        for clone, gyro in ((v, True), (np.empty(0), False)):
            kernel("filter_fix")(P, Phi, P, 0.1, clone, np.zeros(m), np.eye(m) * 1e-4, gyro, 0.1, 1e-4, 0.0, 1e-6,
                                 30.0)
