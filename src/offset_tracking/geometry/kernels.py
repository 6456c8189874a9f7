"""The path's pose and projection as plain functions of numbers and one array, compiled by Numba.

A control step projects the robot and the implement on the path, and the simulator projects the
true implement for its metrics: in plain Python each projection costs ~17 µs (a scan of the ~25
samples of the tracking window, then Newton's iterations on the foot point, each a pose on a
clothoid piece); compiled, about 2 µs (most of it the call). The plain functions, which index
NumPy arrays, are slower than the list-based code they replaced (about 5 times): they are the
fallback, not the fast path. :class:`~.path.Path` calls these through :func:`kernel`.

The path is the array ``table`` of shape (6, n + 1) for n pieces: the knots' arc length, x, y and
heading, then each piece's start curvature and curvature slope (the last column's two are 0).
Each function is written once; :func:`kernel` returns its compiled version, or the plain one
(``OFFSET_TRACKING_NO_JIT=1``, or without Numba; see :mod:`offset_tracking._jit`). Both do the
same floating-point operations in the same order as the list-based code they replaced (the same
bits on whole field runs).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .._jit import Kernels

__all__ = ["kernel", "integrate_piece", "pose", "project", "foot_near", "warm_up"]

_nodes, _weights = np.polynomial.legendre.leggauss(5)
#: The 5-node Gauss–Legendre rule on [0, 1] (weights summing to 1).
GL_NODES = tuple((0.5 * (_nodes + 1.0)).tolist())
GL_WEIGHTS = tuple((0.5 * _weights).tolist())
_S, _X, _Y, _TH, _C0, _DC = range(6)


def integrate_piece(x: float, y: float, th0: float, c0: float, dc: float, u: float) -> tuple[float, float, float]:
    """Pose after ``u`` metres on a clothoid piece starting at (x, y, th0) with curvature c0 + dc·σ.

    Lines and arcs (dc = 0) are integrated in closed form (the chord along the mean heading);
    clothoids by the 5-node Gauss–Legendre rule."""
    if dc == 0.0:
        half = 0.5 * c0 * u
        chord = u * (1.0 - half * half / 6.0 if abs(half) < 1e-4 else math.sin(half) / half)
        mid = th0 + half
        return x + chord * math.cos(mid), y + chord * math.sin(mid), th0 + 2.0 * half
    sx = 0.0
    sy = 0.0
    for i in range(5):
        sig = GL_NODES[i] * u
        th = th0 + sig * (c0 + 0.5 * dc * sig)
        sx += GL_WEIGHTS[i] * math.cos(th)
        sy += GL_WEIGHTS[i] * math.sin(th)
    return x + u * sx, y + u * sy, th0 + u * (c0 + 0.5 * dc * u)


def pose(s: float, table: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, heading, curvature) at arc length ``s``; straight along the end tangents outside
    [0, length] (see :meth:`~.path.Path.pose`)."""
    n = table.shape[1] - 1
    if s < 0.0:
        th = table[_TH, 0]
        return table[_X, 0] + s * math.cos(th), table[_Y, 0] + s * math.sin(th), th, 0.0
    if s > table[_S, n]:
        th = table[_TH, n]
        u = s - table[_S, n]
        return table[_X, n] + u * math.cos(th), table[_Y, n] + u * math.sin(th), th, 0.0
    k = np.searchsorted(table[_S], s, side="right") - 1
    k = 0 if k < 0 else (n - 1 if k >= n else k)
    u = s - table[_S, k]
    c0 = table[_C0, k]
    dc = table[_DC, k]
    x, y, th = integrate_piece(table[_X, k], table[_Y, k], table[_TH, k], c0, dc, u)
    return x, y, th, c0 + dc * u


def _refine(x: float, y: float, s0: float, a: float, b: float, table: np.ndarray
            ) -> tuple[float, float, float, float, float]:
    """Newton iterations on f(s) = (P − p(s))·t(s) = 0, kept inside the bracket [a, b]:
    (s, signed lateral distance, heading and curvature at s, f(s))."""
    s = s0
    for _ in range(12):
        px, py, th, c = pose(s, table)
        ct, st = math.cos(th), math.sin(th)
        dx, dy = x - px, y - py
        f = dx * ct + dy * st
        lateral = -dx * st + dy * ct
        fp = -1.0 + c * lateral
        if fp < -1e-6:
            step = -f / fp
        else:  # beyond the centre of curvature: the distance is not convex here; walk to the bracket
            step = f
        s_new = min(max(s + step, a), b)
        if abs(s_new - s) < 1e-11:
            if s_new == s:
                return s, lateral, th, c, f
            s = s_new  # (evaluated once more: at a curvature jump the last step may cross it)
            break
        s = s_new
    px, py, th, c = pose(s, table)
    ct, st = math.cos(th), math.sin(th)
    return s, -(x - px) * st + (y - py) * ct, th, c, (x - px) * ct + (y - py) * st


def project(x: float, y: float, lo: float, hi: float, hinted: bool, s_hint: float, table: np.ndarray
            ) -> tuple[float, float, float, float, float]:
    """The foot point of (x, y) in the window ``[lo, hi]`` (lo < hi): among the local minima of the
    distance sampled at the window's ends and the knots inside it, the one closest in arc length
    to ``s_hint`` (``hinted``; the smaller distance of two as close, then the first) or the
    nearest (not ``hinted``), refined by Newton's iterations within its neighbours. Returns
    ``(s, signed lateral distance, heading and curvature at s, along)`` (see
    :meth:`~.path.Path._project`)."""
    knots = table[_S]
    i0 = np.searchsorted(knots, lo, side="right")
    i1 = np.searchsorted(knots, hi, side="left")
    n = i1 - i0 + 2
    cand = np.empty(n)
    d2 = np.empty(n)
    px, py, _, _ = pose(lo, table)
    cand[0] = lo
    d2[0] = (px - x) * (px - x) + (py - y) * (py - y)
    for j in range(i0, i1):
        px, py = table[_X, j], table[_Y, j]
        cand[j - i0 + 1] = knots[j]
        d2[j - i0 + 1] = (px - x) * (px - x) + (py - y) * (py - y)
    px, py, _, _ = pose(hi, table)
    cand[n - 1] = hi
    d2[n - 1] = (px - x) * (px - x) + (py - y) * (py - y)
    # the local minima in the order of the scan this replaced (the interior ones, then the window's
    # start, then its end), the first of equally good ones kept
    best = -1
    best_gap = math.inf
    best_d2 = math.inf
    for m in range(n + 1):
        if m < n - 2:
            i = m + 1
            is_min = d2[i] <= d2[i - 1] and d2[i] <= d2[i + 1]
        elif m == n - 2:
            i = 0
            is_min = d2[0] <= d2[1]
        elif m == n - 1:
            i = n - 1
            is_min = d2[n - 1] <= d2[n - 2]
        else:
            break
        if not is_min:
            continue
        gap = abs(cand[i] - s_hint) if hinted else 0.0
        if best < 0 or gap < best_gap or (gap == best_gap and d2[i] < best_d2):
            best, best_gap, best_d2 = i, gap, d2[i]
    if best < 0:  # every comparison false: a NaN point or window (the scan it replaced raised too)
        raise ValueError("no local minimum of the distance in the window: a non-finite point or window")
    a = cand[max(best - 1, 0)]
    b = cand[min(best + 1, n - 1)]
    return _refine(x, y, cand[best], a, b, table)


def foot_near(x: float, y: float, s: float, table: np.ndarray) -> tuple[float, float, float, float]:
    """The foot point of (x, y) near ``s`` by Newton's method on (P − Γ(s))·t(s) = 0 (four steps at
    most, then the last one's foot): (s, lateral error, path heading, curvature) (see
    :meth:`~.path.Path.foot_near`)."""
    for _ in range(4):
        px, py, th, c = pose(s, table)
        dx, dy = x - px, y - py
        cos_t, sin_t = math.cos(th), math.sin(th)
        along = dx * cos_t + dy * sin_t
        lat = dy * cos_t - dx * sin_t
        if abs(along) < 1e-9:
            return s, lat, th, c
        s += along / max(1.0 - c * lat, 0.1)
    px, py, th, c = pose(s, table)
    return s, (y - py) * math.cos(th) - (x - px) * math.sin(th), th, c


def feet_near(x1: float, y1: float, s1: float, x2: float, y2: float, s2: float,
              table: np.ndarray) -> tuple[float, float, float, float, float, float, float, float]:
    """:func:`foot_near` of two points in one call (a field-grade law's O and working point):
    the first's four numbers, then the second's."""
    a, b, c, d = foot_near(x1, y1, s1, table)
    e, f, g, h = foot_near(x2, y2, s2, table)
    return a, b, c, d, e, f, g, h


_KERNELS = Kernels(globals(), ("integrate_piece", "pose", "_refine", "project", "foot_near", "feet_near"),
                   calls={"pose": ("integrate_piece",), "_refine": ("pose",), "project": ("pose", "_refine"),
                          "foot_near": ("pose",), "feet_near": ("foot_near",)})


#: ``kernel(name)``: the function ``name`` of this module ("integrate_piece", "pose", "_refine",
#: "project", "foot_near", "feet_near") compiled by Numba at its first call and cached on disk, or the plain
#: function with ``OFFSET_TRACKING_NO_JIT`` set or without Numba (:class:`~offset_tracking._jit.Kernels`).
kernel = _KERNELS


@functools.cache
def warm_up() -> None:
    """Call each compiled kernel once (compiling it, about 3 s, or loading it from the disk cache,
    about 0.5 s), so that the first projection of a control loop does not wait for it; once per
    process (:class:`~.path.Path` calls it when a path is built). For float arguments, what the
    package passes: other types (an int, a float32, a 0-d array) compile again at their first
    call."""
    table = np.array([[0.0, 1.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    kernel("pose")(0.5, table)
    kernel("project")(0.5, 0.1, 0.0, 1.0, True, 0.5, table)
    kernel("foot_near")(0.5, 0.1, 0.4, table)
    kernel("feet_near")(0.5, 0.1, 0.4, 0.3, 0.1, 0.2, table)
