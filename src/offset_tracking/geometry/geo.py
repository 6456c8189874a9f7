"""Geographic coordinates ↔ the project's local metric frame (x east, y north, metres).

Everything inside the library works in a flat local frame (``docs/conventions.md``): x east,
y north in metres, heading counter-clockwise from +x. Recorded paths and logs come in WGS84
latitude/longitude (degrees); a :class:`LocalFrame` converts both ways with pyproj and keeps the
projected CRS and the origin, so a result can be written back as latitude/longitude and several
files can share one origin (give the same frame to each loader).

Two kinds of frame (:meth:`LocalFrame.around`):

``"enu"`` (default)
    A transverse Mercator projection (``+proj=tmerc``, WGS84 ellipsoid, scale 1) whose central
    meridian and latitude of origin pass through the origin, so the origin is (0, 0). It is
    conformal (angles, hence headings and curvatures, are kept locally) and exact along the
    central meridian; the scale error grows with the east–west distance d from the origin as
    about d² / (2 R²): 0.012 ppm at 1 km (0.012 mm on a 1 km line there), 0.31 ppm at 5 km,
    1.2 ppm at 10 km (pyproj ``get_factors``) — negligible for a field. Grid north differs from true north by the meridian convergence
    γ ≈ (d / R)·tan(latitude): 0 at the origin, 0.016° at 1 km east at 60° N. (A true
    topocentric ENU tangent plane would not be conformal and drops altitude differently; at
    field scale the two differ by far less than RTK noise.)
``"utm"``
    The UTM zone of the origin (EPSG:326zz north of the equator, EPSG:327zz south, with the
    Norway 32V and Svalbard exceptions), with the origin's UTM coordinates subtracted so that
    local values stay small. A path that crosses a zone border **stays in the origin's zone**
    (never switches zone mid-path): its geometry stays continuous and correct, with the zone's
    scale error slightly beyond the border (≤ 1 ppm more within a few km). UTM's scale factor is
    0.9996 on the central meridian, i.e. lengths in UTM metres differ from ground metres by up
    to −400 ppm (0.4 m per km) near the central meridian and about +1000 ppm at the zone edge at
    the equator: use ``"enu"`` when lengths must be true, ``"utm"`` when the coordinates must
    match other UTM data. The grid convergence reaches a few degrees at the zone edges, so
    true-north headings (NMEA HDT, VTG) must be converted with :meth:`LocalFrame.heading_to_local`.

Altitudes are not projected (the local frame is 2-D); loaders keep them aside when present.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import lru_cache
from typing import Literal, NamedTuple

import numpy as np
from pyproj import CRS, Proj, Transformer

__all__ = ["LocalFrame", "utm_epsg", "first_bad_geographic", "true_to_grid_heading"]

_WGS84 = "EPSG:4326"


@lru_cache(maxsize=64)
def _transformer(crs: str) -> Transformer:
    """WGS84 (lon, lat) → ``crs`` (x, y), always_xy; cached per CRS string."""
    return Transformer.from_crs(_WGS84, CRS.from_user_input(crs), always_xy=True)


@lru_cache(maxsize=64)
def _proj(crs: str) -> Proj:
    return Proj(CRS.from_user_input(crs))


class GeographicProblem(NamedTuple):
    """The first bad position found by :func:`first_bad_geographic`."""

    label: str  # "latitude" or "longitude" (latitude when both are bad)
    index: int  # flat index of the first position with a bad latitude or longitude
    value: float
    limit: float  # 90 or 180 (degrees)
    count: int  # positions with a bad latitude or longitude

    @property
    def reason(self) -> str:
        """E.g. ``"latitude nan is not finite"``, ``"longitude 200.0 outside ±180°"``."""
        what = "is not finite" if not math.isfinite(self.value) else f"outside ±{self.limit:g}°"
        return f"{self.label} {self.value!r} {what}"


def first_bad_geographic(latitude, longitude) -> GeographicProblem | None:
    """The first position whose latitude (or longitude) is not finite or beyond ±90° (±180°), or
    None when all are valid. The arrays must have the same shape; the index is into the flattened
    arrays. Shared by :class:`LocalFrame` and the file readers of :mod:`offset_tracking.io.paths`."""
    lat, lon = np.ravel(latitude).astype(float), np.ravel(longitude).astype(float)
    with np.errstate(invalid="ignore"):
        bad_lat = ~np.isfinite(lat) | (np.abs(lat) > 90.0)
        bad_lon = ~np.isfinite(lon) | (np.abs(lon) > 180.0)
    bad = bad_lat | bad_lon
    if not np.any(bad):
        return None
    i = int(np.flatnonzero(bad)[0])
    label, values, limit = ("latitude", lat, 90.0) if bad_lat[i] else ("longitude", lon, 180.0)
    return GeographicProblem(label, i, float(values[i]), limit, int(bad.sum()))


def _check_geographic(latitude, longitude) -> tuple[np.ndarray, np.ndarray]:
    lat = np.asarray(latitude, dtype=float)
    lon = np.asarray(longitude, dtype=float)
    if lat.shape != lon.shape:
        raise ValueError(f"latitude and longitude must have the same shape, got {lat.shape} and {lon.shape}")
    bad = first_bad_geographic(lat, lon)
    if bad is not None:
        raise ValueError(
            f"{bad.label} must be finite and within [-{bad.limit:g}, {bad.limit:g}] degrees; "
            f"got {bad.value!r} at index {bad.index} ({bad.count} bad value(s))")
    return lat, lon


def _check_local(x, y) -> tuple[np.ndarray, np.ndarray]:
    xa = np.asarray(x, dtype=float)
    ya = np.asarray(y, dtype=float)
    if xa.shape != ya.shape:
        raise ValueError(f"x and y must have the same shape, got {xa.shape} and {ya.shape}")
    bad = ~(np.isfinite(xa) & np.isfinite(ya))
    if np.any(bad):
        i = int(np.flatnonzero(bad.ravel())[0])
        raise ValueError(f"x, y must be finite; got ({xa.ravel()[i]!r}, {ya.ravel()[i]!r}) at index {i}")
    return xa, ya


def _out(values: np.ndarray, scalar: bool):
    return float(values) if scalar else values


def utm_epsg(latitude: float, longitude: float) -> int:
    """EPSG code of the WGS84 UTM zone containing (latitude, longitude) in degrees (326zz north of
    the equator, 327zz south), with the Norway (32V) and Svalbard (31X–37X) exceptions."""
    lat, lon = (float(v) for v in _check_geographic(latitude, longitude))
    if not -80.0 <= lat <= 84.0:
        raise ValueError(f"UTM covers latitudes -80..84 degrees; got {lat} (use kind='enu')")
    zone = min(int((lon + 180.0) // 6.0) + 1, 60)
    if 56.0 <= lat < 64.0 and 3.0 <= lon < 12.0:
        zone = 32
    elif 72.0 <= lat <= 84.0 and 0.0 <= lon < 42.0:
        zone = 31 if lon < 9.0 else 33 if lon < 21.0 else 35 if lon < 33.0 else 37
    return (32600 if lat >= 0.0 else 32700) + zone


@dataclass(frozen=True)
class LocalFrame:
    """A local metric frame: x east, y north (m) from an origin; keeps the CRS so results go back
    to lat/lon.

    Parameters
    ----------
    crs : str
        Projected CRS as a PROJ/EPSG string, e.g. ``"EPSG:32631"`` (UTM) or a ``"+proj=tmerc ..."``
        definition centred on the origin (see the module docstring).
    origin_x, origin_y : float, default 0.0
        The CRS coordinates (m) of the local origin, subtracted from projected values (0, 0 for an
        ``"enu"`` frame, whose projection is centred on the origin).

    Raises
    ------
    ValueError
        When ``crs`` is empty, not a valid CRS or not projected (metres), or the origin is not
        finite.
    """

    crs: str
    origin_x: float = 0.0
    origin_y: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.crs, str) or not self.crs.strip():
            raise ValueError(f"crs must be a non-empty PROJ/EPSG string, got {self.crs!r}")
        if not (math.isfinite(self.origin_x) and math.isfinite(self.origin_y)):
            raise ValueError(f"origin must be finite, got ({self.origin_x}, {self.origin_y})")
        try:
            crs = CRS.from_user_input(self.crs)
        except Exception as exc:  # pyproj.exceptions.CRSError
            raise ValueError(f"not a valid CRS: {self.crs!r} ({exc})") from None
        if not crs.is_projected:
            raise ValueError(f"the CRS must be projected (metres), got {self.crs!r} ({crs.name})")

    @classmethod
    def around(cls, latitude: float, longitude: float, kind: Literal["enu", "utm"] = "enu") -> "LocalFrame":
        """A frame whose origin (0, 0) is at (latitude, longitude) (degrees, WGS84).

        ``kind="enu"``: transverse Mercator centred on the origin; ``kind="utm"``: the origin's UTM
        zone, its UTM coordinates subtracted (see the module docstring for both).

        Parameters
        ----------
        latitude, longitude : float
            The origin (degrees, WGS84), finite and within ±90° / ±180°.
        kind : {"enu", "utm"}, default "enu"
            The projection.

        Returns
        -------
        LocalFrame
            The frame, x east and y north (m) from that origin.

        Raises
        ------
        ValueError
            An invalid position, a latitude outside UTM's −80..84° with ``kind="utm"``, or another
            ``kind``.
        """
        lat, lon = (float(v) for v in _check_geographic(latitude, longitude))
        if kind == "enu":
            crs = (f"+proj=tmerc +lat_0={lat!r} +lon_0={lon!r} +k=1 +x_0=0 +y_0=0 "
                   "+datum=WGS84 +units=m +no_defs +type=crs")
            return cls(crs, 0.0, 0.0)
        if kind == "utm":
            crs = f"EPSG:{utm_epsg(lat, lon)}"
            x0, y0 = _transformer(crs).transform(lon, lat)
            return cls(crs, float(x0), float(y0))
        raise ValueError(f"kind must be 'enu' or 'utm', got {kind!r}")

    def to_local(self, latitude, longitude) -> tuple[np.ndarray, np.ndarray]:
        """Latitude, longitude (degrees, WGS84; scalars or arrays) → x east, y north (m) in this
        frame. Floats in, floats out.

        Parameters
        ----------
        latitude, longitude : float or array_like
            Positions (degrees, WGS84), of the same shape, finite and within ±90° / ±180°.

        Returns
        -------
        x : float or numpy.ndarray
            x east (m) in this frame: a float for scalar input, else an array of its shape.
        y : float or numpy.ndarray
            y north (m) in this frame, likewise.

        Raises
        ------
        ValueError
            Shapes that differ, or a position not finite or out of range (the first one named).
        """
        scalar = np.ndim(latitude) == 0 and np.ndim(longitude) == 0
        lat, lon = _check_geographic(latitude, longitude)
        x, y = _transformer(self.crs).transform(lon, lat)
        return _out(np.asarray(x) - self.origin_x, scalar), _out(np.asarray(y) - self.origin_y, scalar)

    def to_geographic(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """x east, y north (m) in this frame → latitude, longitude (degrees, WGS84).

        Parameters
        ----------
        x, y : float or array_like
            x east, y north (m) in this frame, of the same shape, finite.

        Returns
        -------
        latitude : float or numpy.ndarray
            Degrees, WGS84: a float for scalar input, else an array of its shape.
        longitude : float or numpy.ndarray
            Degrees, WGS84, likewise.

        Raises
        ------
        ValueError
            Shapes that differ, or a value not finite (the first one named).
        """
        scalar = np.ndim(x) == 0 and np.ndim(y) == 0
        xa, ya = _check_local(x, y)
        lon, lat = _transformer(self.crs).transform(xa + self.origin_x, ya + self.origin_y,
                                                    direction="INVERSE")
        return _out(np.asarray(lat), scalar), _out(np.asarray(lon), scalar)

    def convergence(self, latitude, longitude):
        """Meridian (grid) convergence γ (degrees) at (latitude, longitude): the angle from true
        north to grid north, positive when grid north lies east of true north (east of the central
        meridian in the northern hemisphere), as reported by pyproj's ``get_factors``; a true
        azimuth A maps to the grid azimuth A − γ.

        Parameters
        ----------
        latitude, longitude : float or array_like
            Positions (degrees, WGS84), of the same shape, finite and within ±90° / ±180°.

        Returns
        -------
        float or numpy.ndarray
            γ (degrees): a float for scalar input, else an array of its shape.
        """
        scalar = np.ndim(latitude) == 0 and np.ndim(longitude) == 0
        lat, lon = _check_geographic(latitude, longitude)
        factors = _proj(self.crs).get_factors(lon, lat)
        return _out(np.asarray(factors.meridian_convergence, dtype=float), scalar)

    def heading_to_local(self, true_heading_deg, latitude=None, longitude=None):
        """A true heading (degrees clockwise from true north, as NMEA HDT / VTG / RMC give it) →
        the project's heading (rad, counter-clockwise from +x east) in this frame, corrected for
        the grid convergence at (latitude, longitude) (default: the frame's origin, where an
        ``"enu"`` frame has none). The result is wrapped to (−π, π].

        Parameters
        ----------
        true_heading_deg : float or array_like
            Heading (degrees clockwise from true north), finite.
        latitude, longitude : float or array_like, optional
            Where (degrees, WGS84) the convergence is taken; default the frame's origin.

        Returns
        -------
        float or numpy.ndarray
            Heading (rad, counter-clockwise from the +x axis, east, of this frame's grid) in
            (−π, π]: a float for scalar input, else an array.

        Raises
        ------
        ValueError
            When a heading is not finite, or a position is invalid.
        """
        heading = np.asarray(true_heading_deg, dtype=float)
        scalar = heading.ndim == 0 and np.ndim(latitude) == 0 and np.ndim(longitude) == 0
        if not np.all(np.isfinite(heading)):
            raise ValueError("true_heading_deg must be finite")
        if latitude is None or longitude is None:
            latitude, longitude = self.to_geographic(0.0, 0.0)
        gamma = np.asarray(self.convergence(latitude, longitude))
        local = np.radians(90.0 - (heading - gamma))
        wrapped = np.pi - np.mod(np.pi - local, 2.0 * np.pi)
        return _out(wrapped, scalar)

    def to_dict(self) -> dict:
        """``{"crs", "origin_x", "origin_y"}`` (JSON/TOML-ready).

        Returns
        -------
        dict
            ``crs`` (str), ``origin_x`` and ``origin_y`` (float, m).
        """
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "LocalFrame":
        """The inverse of :meth:`to_dict`; missing or unknown keys are refused by name.

        Parameters
        ----------
        d : dict
            Exactly the keys ``crs``, ``origin_x`` and ``origin_y``.

        Returns
        -------
        LocalFrame
            The frame those values describe.

        Raises
        ------
        ValueError
            When ``d`` is not a mapping, lacks a key or has another (each named), or its values do
            not make a valid frame.
        """
        if not isinstance(d, dict):
            raise ValueError(f"a LocalFrame dict must be a mapping, got {type(d).__name__}")
        needed = {"crs", "origin_x", "origin_y"}
        missing = needed - d.keys()
        extra = d.keys() - needed
        if missing or extra:
            raise ValueError(f"LocalFrame dict: missing {sorted(missing)}, unknown {sorted(extra)}")
        return cls(str(d["crs"]), float(d["origin_x"]), float(d["origin_y"]))


def true_to_grid_heading(frame: LocalFrame, heading: np.ndarray, latitude: np.ndarray,
                         longitude: np.ndarray) -> np.ndarray:
    """Headings ψ (rad, counter-clockwise from *true* east: REP 103 ENU, as an IMU or a dual-antenna
    receiver gives them) at (latitude, longitude) (degrees) → headings in ``frame`` (rad, CCW from
    its grid +x): ψ + γ, γ the grid convergence at each point, with the sign of
    :meth:`LocalFrame.heading_to_local` (a true azimuth A, clockwise from
    north, is the grid azimuth A − γ; ψ is the azimuth 90° − deg(ψ)). γ is 0 at an ``"enu"``
    frame's origin and ~2.5° at 60° N at a UTM zone's edge. NaN headings stay NaN; the result is
    not wrapped (an unwrapped input stays unwrapped)."""
    psi = np.asarray(heading, dtype=float)
    lat, lon = np.broadcast_arrays(np.asarray(latitude, dtype=float), np.asarray(longitude, dtype=float))
    gamma = frame.heading_to_local(np.full(lat.shape, 90.0), lat, lon)  # true east → its grid heading γ
    return psi + np.asarray(gamma, dtype=float)
