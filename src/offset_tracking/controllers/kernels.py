"""The preview laws' per-step reads of the nominal motion as plain functions of numbers and
arrays, compiled by Numba.

A field step of :class:`~.preview.OptimalPreview` (and of the towed law) regulating about the
nominal reads the nominal state at O's foot point, the slip response's first-order change
(:class:`~.inversion.SlipResponse`) and, per design, the nominal's previewed command changes from
a table along the path. Written as methods on plain floats those reads were about 15 µs of the
step (a dozen Python calls); compiled, one call each. The mounted law's field step about the
nominal makes a single call (:func:`nominal_step`: the nominal state, its heading error and both
designs' Δu blended, :func:`blended_du`); the towed law and the other paths call the reads
(:func:`nominal_state`, :func:`feedforward_at`) one by one.

Each function does the same floating-point operations in the same order as the Python methods
it replaced (the nominal's and the slip response's interpolation, the slip response's sums per
basis, the table read of ``OptimalPreview._nominal_feedforward``, ``_nominal_du`` and the blend
of ``_field_du``'s two designs; the same bits on whole runs), and the compiled and the plain
versions give the same bits (tested over random inputs). A NaN arc length raises ValueError, as
the plain code's ``int(nan)`` did, so that the law's step reports invalid input instead of
carrying a NaN on.
:func:`kernel` returns the compiled one (cached on disk next to this file), or the plain function
with ``OFFSET_TRACKING_NO_JIT=1`` set or without Numba (:mod:`offset_tracking._jit`).

:func:`nominal_state` returns the nominal's headings along the path unwrapped; :func:`remainder`
is ``math.remainder`` (which Numba does not have) computed as CPython does, exactly.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .._jit import Kernels

__all__ = ["kernel", "NO_RESPONSE", "grid_index", "nominal_state", "feedforward_at", "nominal_du", "blended_du", "remainder",
           "nominal_step", "warm_up"]


#: the slip response's rows where there is none (``nominal_state`` without slip reads no entry of it)
NO_RESPONSE = np.zeros((24, 2))


def grid_index(s, start, step, n):
    """(i, w): ``s`` between the points i and i + 1 of the grid ``start + step k`` (n points), at
    weight w of i + 1; the end points beyond it."""
    pos = (s - start) / step
    if math.isnan(pos):  # (as int(nan) in the plain code: the law's step reports invalid input)
        raise ValueError("the nominal read at a NaN arc length")
    if pos <= 0.0:
        return 0, 0.0
    if pos >= n - 1:
        return n - 2, 1.0
    i = int(pos)
    return i, pos - i


def _combined(flat, i, q, a, b, c, d, e, f, g, h):
    """Quantity ``q`` (0 Δy*, 1 Δθ*, 2 Δδ*, 3 Δ(dδ*/dℓ)) of the slip response at grid point ``i``
    for the coefficients (c_R,0..3, c_F,0..3): ``SlipResponse.combined``'s sums, left to right."""
    if q == 0:
        return a * flat[0, i] + b * flat[1, i] + c * flat[2, i] + d * flat[3, i]
    if q == 1:
        return a * flat[4, i] + b * flat[5, i] + c * flat[6, i] + d * flat[7, i]
    if q == 2:
        return (a * flat[8, i] + b * flat[9, i] + c * flat[10, i] + d * flat[11, i] + e * flat[12, i]
                + f * flat[13, i] + g * flat[14, i] + h * flat[15, i])
    return (a * flat[16, i] + b * flat[17, i] + c * flat[18, i] + d * flat[19, i] + e * flat[20, i]
            + f * flat[21, i] + g * flat[22, i] + h * flat[23, i])


def nominal_state(table, start, step, s, half_step, lag, flat, r_start, r_step, use_slip,
                  a, b, c, d, e, f, g, h):
    """The nominal state at O's arc length ``s``.

    Parameters
    ----------
    table : ndarray (6, n)
        The nominal's rows on its grid ``start + step k``: y*, θ*, θ_2*, δ*, dδ*/dℓ, ds/dℓ.
    start, step : float
        m, the grid.
    s : float
        m, O's arc length.
    half_step : float
        m, half the distance O travels in a control step (the foot point moves ``half_step`` ds/dℓ).
    lag : float
        m, v τ: u* = δ* + ``lag`` dδ*/dℓ.
    flat : ndarray (24, m)
        The slip response's rows (``SlipResponse``'s layout) on its grid ``r_start + r_step k``.
    use_slip : bool
        Whether to add the slip response for the coefficients ``a`` … ``h`` (c_R,0..3, c_F,0..3).

    Returns
    -------
    tuple of float
        (y*, θ*, θ_2*, δ*, u*_(k−1), Δθ*): θ* and θ_2* unwrapped along the path (the caller takes
        the path's heading off and wraps), Δθ* the slip response's change of both (0 without
        slip), the others with it.
    """
    n = table.shape[1]
    i, w = grid_index(s, start, step, n)
    v = 1.0 - w
    theta = v * table[1, i] + w * table[1, i + 1]
    theta_2 = v * table[2, i] + w * table[2, i + 1]
    y_n = v * table[0, i] + w * table[0, i + 1]
    d_n = v * table[3, i] + w * table[3, i + 1]
    half = half_step * ((1.0 - w) * table[5, i] + w * table[5, i + 1])
    j, x = grid_index(s - half, start, step, n)
    u = 1.0 - x
    u_n = u * table[3, j] + x * table[3, j + 1] + lag * (u * table[4, j] + x * table[4, j + 1])
    dth = 0.0
    if use_slip:
        m = flat.shape[1]
        i, w = grid_index(s, r_start, r_step, m)
        v = 1.0 - w
        dth = v * _combined(flat, i, 1, a, b, c, d, e, f, g, h) + w * _combined(flat, i + 1, 1, a, b, c, d, e, f, g, h)
        y_n += (v * _combined(flat, i, 0, a, b, c, d, e, f, g, h)
                + w * _combined(flat, i + 1, 0, a, b, c, d, e, f, g, h))
        d_n += (v * _combined(flat, i, 2, a, b, c, d, e, f, g, h)
                + w * _combined(flat, i + 1, 2, a, b, c, d, e, f, g, h))
        j, x = grid_index(s - half, r_start, r_step, m)
        u_n += ((1.0 - x) * (_combined(flat, j, 2, a, b, c, d, e, f, g, h)
                             + lag * _combined(flat, j, 3, a, b, c, d, e, f, g, h))
                + x * (_combined(flat, j + 1, 2, a, b, c, d, e, f, g, h)
                       + lag * _combined(flat, j + 1, 3, a, b, c, d, e, f, g, h)))
    return y_n, theta, theta_2, d_n, u_n, dth


def feedforward_at(at, table, s, use_slip, c1, c2, c3, c4, c5, c6, c7, c8):
    """Σ f_i Δu*_(k+i) at O's arc length ``s`` from the table ``table`` (rows at the arc lengths
    ``at``, increasing): column 0 the nominal's, columns 1–8 the slip response's per basis,
    weighted by ``c1`` … ``c8`` with ``use_slip``; linear interpolation, 0 outside the table.
    Raises ValueError at a NaN ``s``."""
    if math.isnan(s):
        raise ValueError("the feed-forward read at a NaN arc length")
    if s <= at[0] or s >= at[-1]:
        return 0.0
    j = np.searchsorted(at, s, side="right") - 1  # (bisect.bisect_right)
    if not use_slip:
        return (table[j + 1, 0] - table[j, 0]) / (at[j + 1] - at[j]) * (s - at[j]) + table[j, 0]
    w = (s - at[j]) / (at[j + 1] - at[j])
    r0, r1 = table[j], table[j + 1]
    total = r0[0] + w * (r1[0] - r0[0])
    total += c1 * (r0[1] + w * (r1[1] - r0[1]))
    total += c2 * (r0[2] + w * (r1[2] - r0[2]))
    total += c3 * (r0[3] + w * (r1[3] - r0[3]))
    total += c4 * (r0[4] + w * (r1[4] - r0[4]))
    total += c5 * (r0[5] + w * (r1[5] - r0[5]))
    total += c6 * (r0[6] + w * (r1[6] - r0[6]))
    total += c7 * (r0[7] + w * (r1[7] - r0[7]))
    total += c8 * (r0[8] + w * (r1[8] - r0[8]))
    return total


def nominal_du(gains, first, y, th, d, u, y_n, th_n, d_n, u_n, e_i, i_s, correct, ff):
    """Δu of one design regulating about the nominal (``OptimalPreview._nominal_du``): −``ff`` −
    K (x − x*), and with ``correct`` − Σ f_r ((y − y*) + I_s (θ̃ − θ̃*) − e_I); K and Σ f_r are
    ``gains[first:first + 5]``."""
    dy, dth = y - y_n, th - th_n
    du = -ff - (gains[first] * dy + gains[first + 1] * dth + gains[first + 2] * (d - d_n)
                + gains[first + 3] * (u - u_n))
    if correct:
        du -= gains[first + 4] * (dy + i_s * dth - e_i)
    return du


def blended_du(gains, at_m, margin, at_p, precise, share, y, th, d, u, y_n, th_n, d_n, u_n, e_i, i_s, correct, s,
               use_slip, c1, c2, c3, c4, c5, c6, c7, c8):
    """A field step's Δu about the nominal, the two designs blended: (1 − λ) Δu_margin + λ
    Δu_precise with λ = ``share`` (only the margin design's below λ = 1 … only the precise one's
    above λ = 0, as ``OptimalPreview._steer_field``), each :func:`nominal_du` with its
    feed-forward read from its table (:func:`feedforward_at`: ``margin`` on the arc lengths
    ``at_m``, ``precise`` on ``at_p``). ``gains``: K and Σ f_r of the margin design, then of the
    precise one."""
    du = 0.0
    if share < 1.0:
        ff = feedforward_at(at_m, margin, s, use_slip, c1, c2, c3, c4, c5, c6, c7, c8)
        du = nominal_du(gains, 0, y, th, d, u, y_n, th_n, d_n, u_n, e_i, i_s, correct, ff)
    if share > 0.0:
        ff = feedforward_at(at_p, precise, s, use_slip, c1, c2, c3, c4, c5, c6, c7, c8)
        du = (1.0 - share) * du + share * nominal_du(gains, 5, y, th, d, u, y_n, th_n, d_n, u_n, e_i, i_s, correct,
                                                     ff)
    return du


def remainder(x, y):
    """``math.remainder(x, y)`` (which Numba does not have), step for step as CPython computes it
    (exact: fmod is, and so is the complement it compares with); ValueError for an infinite
    ``x``, as ``math.remainder`` raises; NaN for a NaN."""
    if math.isnan(x) or math.isnan(y):
        return x + y
    if math.isinf(x) or y == 0.0:
        raise ValueError("math domain error")
    if math.isinf(y):
        return x
    absx, absy = abs(x), abs(y)
    m = np.fmod(absx, absy)
    c = absy - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:  # halfway: the even multiple
        r = m - 2.0 * np.fmod(0.5 * (absx - m), absy)
    return math.copysign(1.0, x) * r


def nominal_step(table, start, step, s, half_step, lag, flat, r_start, r_step, use_slip, c1, c2, c3, c4, c5, c6,
                 c7, c8, path_heading, gains, at_m, margin, at_p, precise, share, y, th, d, u, e_i, i_s, correct):
    """A field step's Δu about the nominal in one call: the nominal state at ``s``
    (:func:`nominal_state`), its heading error off the path's heading ``path_heading`` (wrapped
    by :func:`remainder`, plus the slip response's change with ``use_slip``), then both designs'
    Δu blended (:func:`blended_du`); the same operations as ``OptimalPreview._general_du``."""
    y_n, theta, _, d_n, u_n, dth = nominal_state(table, start, step, s, half_step, lag, flat, r_start, r_step,
                                                 use_slip, c1, c2, c3, c4, c5, c6, c7, c8)
    th_n = remainder(theta - path_heading, 2.0 * math.pi)
    if use_slip:
        th_n += dth
    return blended_du(gains, at_m, margin, at_p, precise, share, y, th, d, u, y_n, th_n, d_n, u_n, e_i, i_s, correct,
                      s, use_slip, c1, c2, c3, c4, c5, c6, c7, c8)


_KERNELS = Kernels(globals(), ("grid_index", "_combined", "nominal_state", "feedforward_at", "nominal_du",
                               "blended_du", "remainder", "nominal_step"),
                   calls={"nominal_state": ("grid_index", "_combined"), "blended_du": ("feedforward_at", "nominal_du"),
                          "nominal_step": ("nominal_state", "remainder", "blended_du")})


#: ``kernel(name)``: the function ``name`` of this module ("nominal_state", "feedforward_at",
#: "grid_index", "nominal_du", "blended_du", "remainder", "nominal_step") compiled by Numba at its first call and cached on disk, or the plain function
#: with ``OFFSET_TRACKING_NO_JIT`` set or without Numba (:class:`~offset_tracking._jit.Kernels`).
kernel = _KERNELS


@functools.cache
def warm_up() -> None:
    """Call each compiled kernel once (compiling it, a few seconds, or loading it from the disk
    cache), so that the first control step does not wait for it; once per process (a preview law
    calls it when it is built). For float arguments, what the laws pass."""
    table, flat = np.zeros((6, 3)), np.zeros((24, 3))
    for slip in (False, True):
        kernel("nominal_state")(table, 0.0, 1.0, 0.5, 0.05, 0.1, flat, 0.0, 1.0, slip, *(0.0,) * 8)
        kernel("feedforward_at")(np.array([0.0, 1.0, 2.0]), np.zeros((3, 9)), 0.5, slip, *(0.0,) * 8)
        at = np.array([0.0, 1.0, 2.0])
        kernel("blended_du")(np.zeros(10), at, np.zeros((3, 9)), at, np.zeros((3, 9)), 0.5,
                             *(0.0,) * 10, True, 0.5, slip, *(0.0,) * 8)
        kernel("nominal_step")(table, 0.0, 1.0, 0.5, 0.05, 0.1, flat, 0.0, 1.0, slip, *(0.0,) * 8, 0.0, np.zeros(10),
                               at, np.zeros((3, 9)), at, np.zeros((3, 9)), 0.5, *(0.0,) * 6, True)
