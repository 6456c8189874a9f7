"""Geometry, the lowest layer: the reference path Γ (:mod:`.path`: lines, arcs, clothoids,
recorded points), the projection that follows the robot along it (:mod:`.tracker`), and
geographic frames (:mod:`.geo`, imported on demand since it loads pyproj).

Conventions (``docs/conventions.md``): local ENU metres (x east, y north), heading rad
counter-clockwise from +x, arc length s in metres, curvature positive for a left turn.
"""

from .path import Path, Primitive, Segment, arc, clothoid, straight, wrap_angle
from .tracker import PathTracker, Projection

__all__ = ["Path", "Primitive", "Segment", "arc", "clothoid", "straight", "wrap_angle", "PathTracker", "Projection"]
