"""The reference path Γ: geometry and builders (the projection that follows the robot is
:mod:`.tracker`).

Conventions (``docs/conventions.md``): world frame local ENU metres (x east, y north), heading in
rad counter-clockwise from +x, arc length ``s`` in metres from the path's start, curvature
``c(s) > 0`` for a left turn, lateral errors signed left-positive.

Representation
--------------
Every path is stored as a chain of *clothoid pieces*: between two knots the curvature is linear in
``s`` (a line and an arc are clothoids with zero slope). Lines, arcs and clothoids built from
primitives are therefore represented exactly; a path built from recorded points is fitted by a
smoothing spline and resampled into pieces of at most ``spacing`` metres. Positions inside a piece
come from integrating ``(cos θ, sin θ)`` with a 5-node Gauss–Legendre rule on the piece's quadratic
heading, accurate to ~1e-12 m on 0.1 m pieces.

Curvature may jump at a knot (a straight meeting an arc); ``curvature(s)`` is right-continuous
there. Before the start and past the end the path continues as a straight line along its end
tangents (curvature 0); those arc lengths are ``s < 0`` and ``s > length``, and a projection there
is flagged ``before_start`` or ``past_end``.
"""

from __future__ import annotations

import bisect
import hashlib
import math
import warnings
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from .kernels import integrate_piece as _integrate_piece
from .kernels import kernel, warm_up

__all__ = [
    "Primitive",
    "straight",
    "arc",
    "clothoid",
    "Segment",
    "Path",
    "wrap_angle",
    "MAX_PIECES",
]

_GLOBAL_MARGIN = 5.0  # m of straight extension searched by a projection without a hint
SMOOTHING_PER_NOISE2 = 1.0e4  # m: λ of the smoothing spline per noise² (Path.from_points, docs/real-data.md)
#: The most pieces a path may have (100 km at the default 0.1 m spacing; ~0.2 GB): a builder asked
#: for more refuses before building.
MAX_PIECES = 1_000_000


def wrap_angle(angle: float) -> float:
    """Wrap an angle (rad) to ``(-π, π]``."""
    return math.pi - (math.pi - angle) % (2.0 * math.pi)


# --------------------------------------------------------------------------------------------
# Primitives
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Primitive:
    """A piece of path with curvature varying linearly from ``curvature_start`` to
    ``curvature_end`` (1/m, left-positive) over ``length`` metres."""

    length: float
    curvature_start: float
    curvature_end: float
    name: str | None = None
    kind: str = "clothoid"

    def __post_init__(self) -> None:
        what = f"{self.kind} {self.name!r}" if self.name else self.kind
        if not (math.isfinite(self.length) and self.length > 0.0):
            raise ValueError(f"{what}: length must be > 0 m and finite, got {self.length}")
        for label, value in (("curvature_start", self.curvature_start), ("curvature_end", self.curvature_end)):
            if not math.isfinite(value):
                raise ValueError(f"{what}: {label} must be finite, got {value}")


def straight(length: float, name: str | None = None) -> Primitive:
    """A straight line of ``length`` metres.

    Parameters
    ----------
    length : float
        Length (m), > 0.
    name : str, optional
        Name of the stretch; a named primitive becomes a :class:`Segment` of the path.

    Returns
    -------
    Primitive
        Zero curvature over ``length``.
    """
    return Primitive(length, 0.0, 0.0, name, "straight")


def arc(radius: float, length: float, direction: str = "left", name: str | None = None) -> Primitive:
    """A circular arc of ``radius`` metres followed for ``length`` metres, turning ``left`` or ``right``.

    Parameters
    ----------
    radius : float
        Radius (m), > 0.
    length : float
        Arc length followed (m), > 0.
    direction : {"left", "right"}, default "left"
        The turn's direction: curvature +1/radius to the left, −1/radius to the right.
    name : str, optional
        Name of the stretch; a named primitive becomes a :class:`Segment` of the path.

    Returns
    -------
    Primitive
        Constant curvature ±1/``radius`` (1/m) over ``length``.

    Raises
    ------
    ValueError
        When ``radius`` is not a finite positive number or ``direction`` is neither of the two.
    """
    what = f"arc {name!r}" if name else "arc"
    if not (math.isfinite(radius) and radius > 0.0):
        raise ValueError(f"{what}: radius must be > 0 m and finite, got {radius}")
    if direction not in ("left", "right"):
        raise ValueError(f"{what}: direction must be 'left' or 'right', got {direction!r}")
    c = 1.0 / radius if direction == "left" else -1.0 / radius
    return Primitive(length, c, c, name, "arc")


def clothoid(length: float, curvature_start: float, curvature_end: float, name: str | None = None) -> Primitive:
    """A clothoid (Euler spiral): curvature linear from ``curvature_start`` to ``curvature_end`` (1/m).

    Parameters
    ----------
    length : float
        Length (m), > 0.
    curvature_start, curvature_end : float
        Curvature (1/m, left-positive) at the start and at the end, finite.
    name : str, optional
        Name of the stretch; a named primitive becomes a :class:`Segment` of the path.

    Returns
    -------
    Primitive
        Curvature linear in arc length over ``length``.
    """
    return Primitive(length, curvature_start, curvature_end, name, "clothoid")


@dataclass(frozen=True)
class Segment:
    """A named stretch ``[start, end)`` of arc length, for statistics per segment (L1, C1, ...).

    Parameters
    ----------
    name : str
        The segment's name (``"L1"``, ``"C1"``, ...).
    start, end : float
        Arc lengths (m) where it starts (included) and ends (excluded).
    """

    name: str
    start: float
    end: float

    def contains(self, s: float | np.ndarray) -> bool | np.ndarray:
        """Whether arc length ``s`` lies in ``[start, end)``.

        Parameters
        ----------
        s : float or numpy.ndarray
            Arc length(s) (m).

        Returns
        -------
        bool or numpy.ndarray
            One answer per arc length (an array of bool for an array).
        """
        return (s >= self.start) & (s < self.end)


# --------------------------------------------------------------------------------------------
# Path
# --------------------------------------------------------------------------------------------


class Path:
    """An immutable reference path made of clothoid pieces (see the module docstring).

    Use the builders :meth:`from_primitives` and :meth:`from_points` rather than this constructor.

    Parameters
    ----------
    knots_s, knots_x, knots_y, knots_heading : sequence of float
        Arc length (m; strictly increasing, from 0), position (m, world frame: x east, y north) and
        heading (rad, counter-clockwise from +x, unwrapped) at the ``N + 1`` knots.
    curvature_start, curvature_slope : sequence of float
        For each of the ``N`` pieces, its curvature at the start knot (1/m, left-positive) and
        dc/ds (1/m²).
    segments : iterable of Segment, optional
        Named stretches of arc length, in order; they need not cover the whole path.

    Raises
    ------
    ValueError
        Fewer than two knots, arc lengths not strictly increasing from 0, arrays of the wrong size,
        or NaN / infinite values.
    """

    def __init__(
        self,
        knots_s: Sequence[float],
        knots_x: Sequence[float],
        knots_y: Sequence[float],
        knots_heading: Sequence[float],
        curvature_start: Sequence[float],
        curvature_slope: Sequence[float],
        segments: Iterable[Segment] = (),
    ) -> None:
        s = np.asarray(knots_s, dtype=float)
        if s.ndim != 1 or len(s) < 2:
            raise ValueError("a path needs at least two knots")
        if not np.all(np.diff(s) > 0):
            raise ValueError("knot arc lengths must be strictly increasing")
        if abs(s[0]) > 1e-12:
            raise ValueError("the first knot must be at s = 0")
        n = len(s) - 1
        self._s = s
        self._x = np.asarray(knots_x, dtype=float)
        self._y = np.asarray(knots_y, dtype=float)
        self._th = np.asarray(knots_heading, dtype=float)
        self._c0 = np.asarray(curvature_start, dtype=float)
        self._dc = np.asarray(curvature_slope, dtype=float)
        for label, arr, size in (
            ("knots_x", self._x, n + 1),
            ("knots_y", self._y, n + 1),
            ("knots_heading", self._th, n + 1),
            ("curvature_start", self._c0, n),
            ("curvature_slope", self._dc, n),
        ):
            if arr.shape != (size,):
                raise ValueError(f"{label} must have {size} values, got shape {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{label} contains NaN or infinite values")
        self.segments: tuple[Segment, ...] = tuple(segments)
        # Python lists for the scalar fast path (indexing a list is much cheaper than numpy).
        self._s_list = s.tolist()
        self._x_list = self._x.tolist()
        self._y_list = self._y.tolist()
        self._th_list = self._th.tolist()
        self._c0_list = self._c0.tolist()
        self._dc_list = self._dc.tolist()
        self._n = n
        # the same, one array for the compiled pose and projection (geometry/kernels.py)
        self._table = np.ascontiguousarray(np.vstack([s, self._x, self._y, self._th, np.r_[self._c0, 0.0],
                                                      np.r_[self._dc, 0.0]]))
        warm_up()  # the kernels compiled (or loaded) now, not in the first control step
        self._extremes: tuple[tuple[float, float], tuple[float, float]] | None = None
        self.max_piece_length = float(np.max(np.diff(s)))

    # ---- builders ---------------------------------------------------------------------------

    @classmethod
    def from_primitives(
        cls,
        primitives: Sequence[Primitive],
        start: tuple[float, float, float] = (0.0, 0.0, 0.0),
        spacing: float = 0.1,
    ) -> "Path":
        """Chain primitives (:func:`straight`, :func:`arc`, :func:`clothoid`) from ``start`` =
        (x, y, heading). Each primitive with a ``name`` becomes a :class:`Segment`. Pieces are at
        most ``spacing`` metres long (the geometry is exact whatever the spacing; a finer spacing
        only makes the projection's coarse search finer).

        Parameters
        ----------
        primitives : sequence of Primitive
            The pieces of path, in order of travel; at least one.
        start : tuple of float, default (0, 0, 0)
            x (m, east), y (m, north) and heading (rad, counter-clockwise from +x) at s = 0.
        spacing : float, default 0.1
            Largest length (m) of a clothoid piece, > 0.

        Returns
        -------
        Path
            The chained path, exact, with a segment per named primitive.
        """
        if not primitives:
            raise ValueError("a path needs at least one primitive")
        if not (math.isfinite(spacing) and spacing > 0.0):
            raise ValueError(f"spacing must be > 0 m and finite, got {spacing}")
        pieces = sum(max(1, math.ceil(p.length / spacing - 1e-9)) for p in primitives)
        if pieces > MAX_PIECES:
            raise ValueError(f"{pieces} pieces of at most {spacing:g} m, more than {MAX_PIECES}: give a larger "
                             "spacing")
        x, y, th = (float(v) for v in start)
        ks, kx, ky, kth, c0s, dcs = [0.0], [x], [y], [th], [], []
        segments = []
        s = 0.0
        for prim in primitives:
            m = max(1, math.ceil(prim.length / spacing - 1e-9))
            h = prim.length / m
            slope = (prim.curvature_end - prim.curvature_start) / prim.length
            for j in range(m):
                c0 = prim.curvature_start + slope * j * h
                x, y, th = _integrate_piece(x, y, th, c0, slope, h)
                s_end = s + (j + 1) * h if j < m - 1 else s + prim.length
                ks.append(s_end)
                kx.append(x)
                ky.append(y)
                kth.append(th)
                c0s.append(c0)
                dcs.append(slope)
            if prim.name:
                segments.append(Segment(prim.name, s, s + prim.length))
            s += prim.length
        return cls(ks, kx, ky, kth, c0s, dcs, segments)

    @classmethod
    def from_points(
        cls,
        points: np.ndarray | Sequence[Sequence[float]],
        noise: float = 0.0,
        spacing: float = 0.1,
        segments: Iterable[Segment] = (),
        degree: int = 5,
    ) -> "Path":
        """Fit a path to recorded (x, y) points (m, in order of travel) and resample it by arc length.

        Parameters
        ----------
        points : array_like, shape (n, 2)
            The points (m, world frame), at least ``degree + 1`` distinct points.
        noise : float, default 0.0
            Standard deviation (m) of the position noise per axis; 0.015 suits RTK GNSS. 0
            interpolates the points exactly (scipy ``splprep``, ``s = 0``, of ``degree``). A noise
            > 0 fits x(u) and y(u) (u: chord length, m) with a cubic smoothing spline (scipy
            ``make_smoothing_spline``) minimising Σ residual² + λ ∫ r''(u)² du with
            ``λ = SMOOTHING_PER_NOISE2 · noise²`` (1e4 m · noise²). That constant was chosen by the
            study in ``docs/real-data.md`` (paths sampled every 0.1–0.2 m, noise 0.5–3 cm): it keeps
            the curvature error of the fit near its smallest (0.003–0.0045 1/m RMS, < 0.01 1/m
            inside arcs, at 1.5 cm noise) with projection errors of 2.5–5 mm RMS, and it degrades
            gracefully when the true noise is 2× the stated one. (FITPACK's ``splprep`` with
            ``s = 2 n noise²``, used before, picks its knots to just meet that residual: it cut
            corners by ~1 cm, and with a noise stated 2× too small it fitted the noise, curvature
            errors of ~1 1/m.) Curvature comes from the spline's derivatives, so noisy points with
            ``noise = 0`` give a wildly oscillating curvature.
        spacing : float, default 0.1
            Length (m) of the clothoid pieces after resampling.
        segments : iterable of Segment, optional
            Named stretches of the fitted arc length.
        degree : {5, 3, 1}, default 5
            Spline degree; 5 gives a curvature with a continuous derivative.

        Returns
        -------
        Path
            The fitted path, resampled into pieces of at most ``spacing`` metres.

        Raises
        ------
        ValueError
            Points not of shape (n, 2) or not finite, a degree other than 5, 3 or 1, a negative
            noise, fewer than 2 distinct points, a fitted spline more than 3 times longer than the
            points' polyline (points that reverse, or noisier than ``noise``), or more than
            :data:`MAX_PIECES` pieces.

        Notes
        -----
        Consecutive duplicate points are dropped with a warning naming how many. Two points give a
        straight line; fewer points than ``degree + 1`` lower the degree (3, or straight pieces for
        three points, with a warning). ``degree = 1``, or fewer than 5 points, keep ``splprep`` with
        ``s = 2 n noise²`` even when ``noise > 0``. For recordings with stops, reversals and gaps,
        clean the points first (:func:`offset_tracking.io.paths.clean_points`).
        """
        from scipy import interpolate  # local import: scipy is only needed here

        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"points must have shape (n, 2), got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            bad = np.flatnonzero(~np.all(np.isfinite(pts), axis=1))
            raise ValueError(f"points contain NaN or infinite values at rows {bad[:10].tolist()}")
        if degree not in (1, 3, 5):
            raise ValueError(f"degree must be 1, 3 or 5, got {degree}")
        if not (noise >= 0.0):
            raise ValueError(f"noise must be >= 0 m, got {noise}")
        step = np.hypot(*np.diff(pts, axis=0).T)
        keep = np.concatenate([[True], step > 1e-9])
        if not np.all(keep):
            warnings.warn(
                f"from_points: dropped {int(np.sum(~keep))} duplicated consecutive point(s) "
                f"(first at row {int(np.flatnonzero(~keep)[0])})",
                stacklevel=2,
            )
            pts = pts[keep]
        if len(pts) < 2:
            raise ValueError(f"need at least 2 distinct points, got {len(pts)}")
        if len(pts) == 2:  # a straight line, exactly
            (x0, y0), (x1, y1) = pts
            length = math.hypot(x1 - x0, y1 - y0)
            return cls.from_primitives([straight(length)], (x0, y0, math.atan2(y1 - y0, x1 - x0)), spacing)
        if len(pts) < degree + 1:  # too few points for the degree asked: the highest odd degree they allow
            degree = 3 if len(pts) >= 4 else 1
            if degree == 1:
                warnings.warn(f"from_points: {len(pts)} points: fitted by straight pieces (no curvature)",
                              stacklevel=2)
        chord = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        if noise > 0.0 and degree > 1 and len(pts) >= 5:  # penalised smoothing spline (see noise)
            lam = SMOOTHING_PER_NOISE2 * noise**2
            splines = [interpolate.make_smoothing_spline(chord, pts[:, j], lam=lam) for j in (0, 1)]
            derivatives = {der: [b.derivative(der) if der else b for b in splines] for der in (0, 1, 2)}

            def curve(u: np.ndarray, der: int = 0) -> list[np.ndarray]:
                return [b(u) for b in derivatives[der]]
        else:
            tck, _ = interpolate.splprep([pts[:, 0], pts[:, 1]], u=chord, k=degree, s=2.0 * len(pts) * noise**2)

            def curve(u: np.ndarray, der: int = 0) -> list[np.ndarray]:
                return interpolate.splev(u, tck, der=der)
        # True arc length of the spline by dense quadrature of |r'(u)|.
        u_dense = np.linspace(chord[0], chord[-1], max(2000, 20 * len(pts)))
        dx, dy = curve(u_dense, 1)
        speed = np.hypot(dx, dy)
        s_dense = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(u_dense))])
        length = s_dense[-1]
        if not (math.isfinite(length) and length <= 3.0 * chord[-1]):
            raise ValueError(
                f"from_points: the fitted spline is {length / chord[-1]:.3g} times longer than the points' polyline "
                f"({chord[-1]:.3g} m): the points reverse or are too noisy for noise = {noise} m; clean them or "
                "give a larger noise")
        if not (math.isfinite(spacing) and spacing > 0.0):
            raise ValueError(f"spacing must be > 0 m and finite, got {spacing}")
        m = max(1, math.ceil(length / spacing))
        if m > MAX_PIECES:
            raise ValueError(f"from_points: {m} pieces of {spacing:g} m, more than {MAX_PIECES}: give a larger "
                             "spacing")
        s_knots = np.linspace(0.0, length, m + 1)
        u_knots = np.interp(s_knots, s_dense, u_dense)
        x, y = curve(u_knots)
        d1x, d1y = curve(u_knots, 1)
        if degree > 1:
            d2x, d2y = curve(u_knots, 2)
        else:  # straight pieces: no curvature inside them
            d2x = d2y = np.zeros_like(u_knots)
        heading = np.unwrap(np.arctan2(d1y, d1x))
        curv = (d1x * d2y - d1y * d2x) / np.hypot(d1x, d1y) ** 3
        slope = np.diff(curv) / np.diff(s_knots)
        return cls(s_knots, x, y, heading, curv[:-1], slope, segments)

    def with_segments(self, segments: Iterable[Segment]) -> "Path":
        """The same geometry with other named segments.

        Parameters
        ----------
        segments : iterable of Segment
            The new named stretches (they replace the current ones).

        Returns
        -------
        Path
            A new path; this one is unchanged.
        """
        return Path(self._s, self._x, self._y, self._th, self._c0, self._dc, segments)

    def fingerprint(self) -> str:
        """A digest of the geometry (not of the segment names): equal for two paths built alike, so
        that a model compiled for one (the NMPC's) can serve the other.

        Returns
        -------
        str
            The SHA-256 of the knots, headings and curvatures, in hex.
        """
        digest = hashlib.sha256()
        for arr in (self._s, self._x, self._y, self._th, self._c0, self._dc):
            digest.update(np.ascontiguousarray(arr, dtype=float).tobytes())
        return digest.hexdigest()

    # ---- geometry ---------------------------------------------------------------------------

    @property
    def length(self) -> float:
        """Total arc length (m)."""
        return self._s_list[-1]

    def _piece(self, s: float) -> int:
        k = bisect.bisect_right(self._s_list, s) - 1
        return 0 if k < 0 else (self._n - 1 if k >= self._n else k)

    def pose(self, s: float) -> tuple[float, float, float, float]:
        """(x, y, heading, curvature) at arc length ``s`` (scalar fast path).

        Before the start (s < 0) and past the end (s > length) the path continues straight along
        its end tangent, with curvature 0.

        Parameters
        ----------
        s : float
            Arc length (m).

        Returns
        -------
        x : float
            Position east (m, world frame).
        y : float
            Position north (m, world frame).
        heading : float
            θ_Γ(s) (rad, counter-clockwise from +x, unwrapped along the path).
        curvature : float
            c(s) (1/m, left-positive).
        """
        return kernel("pose")(s, self._table)

    def curvature(self, s: float) -> float:
        """Curvature c(s) (1/m, left-positive); 0 on the straight extensions.

        Parameters
        ----------
        s : float
            Arc length (m).

        Returns
        -------
        float
            c(s) (1/m), right-continuous at a knot where it jumps.
        """
        if s < 0.0 or s > self._s_list[-1]:
            return 0.0
        k = self._piece(s)
        return self._c0_list[k] + self._dc_list[k] * (s - self._s_list[k])

    def curvature_array(self, s: np.ndarray) -> np.ndarray:
        """c at many arc lengths at once (vectorised :meth:`curvature`; 0 on the extensions).

        Parameters
        ----------
        s : array_like
            Arc lengths (m).

        Returns
        -------
        numpy.ndarray
            c (1/m) at each, of the shape of ``s``.
        """
        s = np.asarray(s, dtype=float)
        k = np.clip(np.searchsorted(self._s, s, side="right") - 1, 0, self._n - 1)
        c = self._c0[k] + self._dc[k] * (s - self._s[k])
        return np.where((s < 0.0) | (s > self._s_list[-1]), 0.0, c)

    def extreme_curvatures(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Where the path turns tightest each way: ``((s, c_min), (s, c_max))``, arc lengths (m) and
        curvatures (1/m, left-positive) of the most negative and the most positive curvature (the
        curvature is linear on each piece: its extremes are at the pieces' ends).

        Returns
        -------
        tuple of tuple of float
            ``((s_right, c_min), (s_left, c_max))``: the tightest right turn (the most negative
            curvature) and the tightest left turn (the most positive), with their arc lengths.
        """
        if self._extremes is None:
            ends = np.concatenate([self._c0, self._c0 + self._dc * np.diff(self._s)])
            where = np.concatenate([self._s[:-1], self._s[1:]])
            lo, hi = int(np.argmin(ends)), int(np.argmax(ends))
            self._extremes = ((float(where[lo]), float(ends[lo])), (float(where[hi]), float(ends[hi])))
        return self._extremes

    def curvature_ahead(self, s: float, distance: float) -> float:
        """Curvature ``distance`` metres ahead of ``s``: c(s + distance).

        Parameters
        ----------
        s : float
            Arc length (m).
        distance : float
            How far ahead (m); negative is behind.

        Returns
        -------
        float
            c(s + distance) (1/m, left-positive).
        """
        return self.curvature(s + distance)

    def curvature_derivative(self, s: float) -> float:
        """dc/ds (1/m²) inside a piece; jumps of curvature at knots are not included (they are
        steps, not slopes). 0 on the straight extensions.

        Parameters
        ----------
        s : float
            Arc length (m).

        Returns
        -------
        float
            dc/ds (1/m²).
        """
        if s < 0.0 or s > self._s_list[-1]:
            return 0.0
        return self._dc_list[self._piece(s)]

    def heading(self, s: float) -> float:
        """Heading θ_Γ(s) (rad, unwrapped along the path).

        Parameters
        ----------
        s : float
            Arc length (m).

        Returns
        -------
        float
            θ_Γ(s) (rad, counter-clockwise from +x).
        """
        return self.pose(s)[2]

    def position(self, s: float) -> tuple[float, float]:
        """Position at arc length ``s`` (the first two values of :meth:`pose`).

        Parameters
        ----------
        s : float
            Arc length (m).

        Returns
        -------
        x : float
            Position east (m, world frame).
        y : float
            Position north (m, world frame).
        """
        x, y, _, _ = self.pose(s)
        return x, y

    def sample(self, s: np.ndarray | Sequence[float]) -> dict[str, np.ndarray]:
        """Vectorised evaluation at many arc lengths: dict with ``s, x, y, heading, curvature``.

        Parameters
        ----------
        s : array_like
            Arc lengths (m); a scalar is one.

        Returns
        -------
        dict of numpy.ndarray
            ``s`` (m), ``x``, ``y`` (m), ``heading`` (rad) and ``curvature`` (1/m), one value per
            arc length (as :meth:`pose`).
        """
        s = np.atleast_1d(np.asarray(s, dtype=float))
        out = np.array([self.pose(v) for v in s.tolist()]).reshape(-1, 4)
        return {"s": s, "x": out[:, 0], "y": out[:, 1], "heading": out[:, 2], "curvature": out[:, 3]}

    def segment_at(self, s: float) -> str | None:
        """Name of the segment containing ``s``, or None.

        Parameters
        ----------
        s : float
            Arc length (m).

        Returns
        -------
        str or None
            The name of the first segment with ``start <= s < end``; None when none has.
        """
        for seg in self.segments:
            if seg.start <= s < seg.end:
                return seg.name
        return None

    # ---- projection -------------------------------------------------------------------------

    def project(self, x: float, y: float, s_min: float = -math.inf, s_max: float = math.inf,
                s_hint: float | None = None) -> tuple[float, float]:
        """Foot point of (x, y) on the path restricted to ``[s_min, s_max]``: returns
        ``(s, signed lateral distance)``. See :meth:`_project` for how the foot is chosen.

        Among the local minima of the distance in that window, the one closest in arc length to
        ``s_hint`` is taken (the globally closest when no hint is given, searched within 5 m of
        straight extension at each end). To follow a robot, use a :class:`PathTracker`, which keeps
        the hint and the window.

        Parameters
        ----------
        x, y : float
            The point (m, world frame).
        s_min, s_max : float, default −inf, +inf
            The window of arc length (m) searched; finite when ``s_hint`` is given.
        s_hint : float, optional
            Arc length (m) the foot point should be closest to.

        Returns
        -------
        s : float
            Arc length (m) of the foot point.
        lateral : float
            Signed distance (m) of the point to the path, left-positive.

        Raises
        ------
        ValueError
            When ``s_hint`` is given with an infinite window.
        """
        s, lateral, _, _, _ = self._project(x, y, s_min, s_max, s_hint)
        return s, lateral

    def foot_near(self, x: float, y: float, s: float) -> tuple[float, float, float, float]:
        """Foot point of (x, y) near ``s`` by Newton's method on (P − Γ(s))·t(s) = 0 (at most four
        steps), for a point a few decimetres from a known foot point (what the field-grade laws
        use for the state predicted over the dead time); no window, no branch choice: use
        :class:`~.tracker.PathTracker` for a point whose foot is not known.

        Parameters
        ----------
        x, y : float
            The point (m, world frame).
        s : float
            m, arc length to start from (a foot point near it).

        Returns
        -------
        tuple of float
            (s, lateral error, path heading, curvature) at the foot point: m, m (left-positive),
            rad, 1/m.
        """
        return kernel("foot_near")(x, y, s, self._table)

    def feet_near(self, x1: float, y1: float, s1: float, x2: float, y2: float,
                  s2: float) -> tuple[float, float, float, float, float, float, float, float]:
        """:meth:`foot_near` of two points in one compiled call (the field-grade laws' O and
        working point): the same numbers.

        Parameters
        ----------
        x1, y1, s1 : float
            The first point (m, world frame) and the arc length to start from (m).
        x2, y2, s2 : float
            The second's.

        Returns
        -------
        tuple of float
            The first's (s, lateral error, path heading, curvature), then the second's.
        """
        return kernel("feet_near")(x1, y1, s1, x2, y2, s2, self._table)

    def _project(self, x: float, y: float, s_min: float = -math.inf, s_max: float = math.inf,
                 s_hint: float | None = None) -> tuple[float, float, float, float, float]:
        """Foot point of (x, y) on the path restricted to ``[s_min, s_max]``: returns
        ``(s, signed lateral distance, heading and curvature at s, along)``, ``along`` being the
        point's offset along the tangent at s (m): 0 at a true foot point, not where the nearest
        point is a cusp or the end of the window.

        Among the local minima of the distance in that window, the one closest in arc length to
        ``s_hint`` is taken (the globally closest when no hint is given). This is what keeps a
        tracker on its own branch near a parallel pass or a crossing; use :class:`PathTracker`,
        which keeps the hint and the window, rather than calling this directly.
        """
        if s_hint is None:  # global search, with a margin on the straight extensions
            lo = max(s_min, -_GLOBAL_MARGIN)
            hi = min(s_max, self.length + _GLOBAL_MARGIN)
        else:
            if not (math.isfinite(s_min) and math.isfinite(s_max)):
                raise ValueError("a hinted projection needs a finite window [s_min, s_max]")
            lo, hi = s_min, s_max
        if not hi > lo:
            hi = lo + 1e-9
        return kernel("project")(x, y, lo, hi, s_hint is not None, 0.0 if s_hint is None else s_hint, self._table)
