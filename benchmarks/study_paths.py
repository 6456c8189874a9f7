"""The paths the offline optimum and the NMPC are measured on (issue 15), as scenarios.

Vehicle, plant and parameters of ``path1_rear`` (wheelbase 1.5 m, steering limit 0.6 rad, 1 m/s,
steering lag 0.3 s, rate limit 0.5 rad/s, ideal sensors); the implement at the rear (−2.0, −0.5)
or the front (2.0, −0.5) with the paper's Table 1 gains for the optimal predictive law:

* ``uturn``: straight 15 m, clothoid 0 → 0.2 1/m over 4 m, arc of radius 5 m, clothoid back to 0
  over 4 m (heading change π), straight 15 m;
* ``semicircle``: straight 15 m, arc of radius 5 m for 5π m, straight 15 m;
* ``sbends``: straight 10 m, left arc R 10 m for 15 m, right arc R 8 m for 15 m, left arc R 12 m for
  12 m, straight 10 m;
* ``longpass``: straight 10 m, the U-turn, straight 400 m, the U-turn the other way, straight 10 m
  (459 m);
* ``path1``, ``path2``: the built-in scenarios.

(Definitions shared with the scenario library being written in parallel; once it lands, these
should come from it.)
"""

from __future__ import annotations

import math

from offset_tracking.scenario import Scenario, load_scenario

SIDES = {"rear": {"longitudinal": -2.0, "lateral": -0.5}, "front": {"longitudinal": 2.0, "lateral": -0.5}}
_PAPER = {"rear": {"law": "optimal_predictive", "convergence_rate": 0.1, "heading_gain": 0.6, "horizon": 2.0,
                   "horizon_step": 0.15},
          "front": {"law": "optimal_predictive", "convergence_rate": 0.25, "heading_gain": 0.3, "horizon": 1.5,
                    "horizon_step": 0.15}}


def _straight(length: float, name: str) -> dict:
    return {"type": "straight", "length": length, "name": name}


def _arc(radius: float, length: float, direction: str, name: str) -> dict:
    return {"type": "arc", "radius": radius, "length": length, "direction": direction, "name": name}


def _uturn(sign: int, tag: str) -> list[dict]:
    """Clothoid 0 → 0.2 1/m over 4 m, arc of radius 5 m, clothoid back: heading change π."""
    c = 0.2 * sign
    return [{"type": "clothoid", "length": 4.0, "curvature_start": 0.0, "curvature_end": c, "name": f"T{tag}a"},
            _arc(5.0, (math.pi - 0.8) * 5.0, "left" if sign > 0 else "right", f"T{tag}b"),
            {"type": "clothoid", "length": 4.0, "curvature_start": c, "curvature_end": 0.0, "name": f"T{tag}c"}]


PATHS: dict[str, list[dict]] = {
    "uturn": [_straight(15.0, "L1"), *_uturn(1, ""), _straight(15.0, "L2")],
    "semicircle": [_straight(15.0, "L1"), _arc(5.0, 5.0 * math.pi, "left", "C1"), _straight(15.0, "L2")],
    "sbends": [_straight(10.0, "L1"), _arc(10.0, 15.0, "left", "C1"), _arc(8.0, 15.0, "right", "C2"),
               _arc(12.0, 12.0, "left", "C3"), _straight(10.0, "L2")],
    "longpass": [_straight(10.0, "L1"), *_uturn(1, "1"), _straight(400.0, "L2"), *_uturn(-1, "2"),
                 _straight(10.0, "L3")],
}
#: The test paths, in the order of the tables.
NAMES = ["path1", "path2", "uturn", "semicircle", "sbends", "longpass"]


def study_scenario(name: str, side: str) -> Scenario:
    """The scenario of path ``name`` with the implement at ``side`` ("rear" or "front")."""
    if name in ("path1", "path2"):
        return load_scenario(f"{name}_{side}")
    base = load_scenario("path1_rear")
    return base.with_changes(name=f"{name}_{side}", path={"segments": PATHS[name]}, implement=SIDES[side],
                             controller=_PAPER[side])
