"""The three plants every scenario of a scorecard runs on, defined once.

A *plant* is what the robot is beyond its geometry: the steering actuator, the GNSS receiver and
the ground, and the IMU that goes with a GNSS antenna on a mast (the scenario's ``[actuator]``,
``[gnss]``, ``[slip]`` and ``[imu]`` tables). :data:`PLANTS`:

* ``ideal``: the scenario as written. The library's scenarios are on the ideal plant (the default
  actuator: lag 0.3 s, rate limit 0.5 rad/s, no dead time; ideal GNSS; no slip), so on them a run
  is deterministic and one seed is enough.
* ``field_flat``: the built-in ``path1_rear_field``'s four tables (hydraulic steering: lag 0.4 s,
  rate limit 0.25 rad/s, dead time 0.25 s, dead band, bias, encoder noise; RTK GNSS at 10 Hz with
  noise, bias, latency and dropouts on a 2 m mast; grass sideslip with ground patches; a MEMS IMU)
  on flat ground (slope 0). This is the field
  plant of the paper's reproduction (:func:`offset_tracking.studies.reproduce.field_plant`).
* ``field_slope``: the same on ``path1_rear_field``'s 0.1 rad cross slope, downhill to the south
  (−π/2 in the world frame).

Each replaces the scenario's four tables whole (a library scenario's explicit ``time_constant``
does not survive into the field plant).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any, Mapping

from .library import load_scenario
from .schema import Scenario, ScenarioError

__all__ = ["Plant", "PLANTS", "plant_sections", "with_plant", "is_deterministic"]

#: The plant sections of a scenario.
SECTIONS = ("actuator", "gnss", "slip", "imu")


@dataclass(frozen=True)
class Plant:
    """A plant: the scenario as written, or the plant tables of a built-in scenario with some
    ``[slip]`` fields changed.

    Parameters
    ----------
    name : str
        Its name in tables (``ideal``, ``field_flat``, ``field_slope``).
    description : str
        In words.
    source : str or None, default None
        The built-in scenario whose ``[actuator]``, ``[gnss]``, ``[slip]`` and ``[imu]`` tables it takes;
        None: the scenario's own (as written).
    slip : mapping, default {}
        Fields of ``[slip]`` changed from the source's.
    """

    name: str
    description: str
    source: str | None = None
    slip: Mapping[str, Any] = field(default_factory=dict)

    def sections(self) -> dict[str, dict[str, Any]]:
        """The tables this plant puts in a scenario.

        Returns
        -------
        dict
            ``{}`` for the scenario as written; else every field of the source's ``actuator``,
            ``gnss``, ``slip`` (with :attr:`slip`'s changes) and ``imu``, to replace the scenario's whole.
        """
        if self.source is None:
            return {}
        tables = _source_tables(self.source)
        return {**tables, "slip": {**tables["slip"], **self.slip}}


@functools.lru_cache(maxsize=4)
def _source_tables(name: str) -> dict[str, dict[str, Any]]:
    data = load_scenario(name).model_dump()
    return {key: data[key] for key in SECTIONS}


#: The plants of a scorecard, by name.
PLANTS: dict[str, Plant] = {
    "ideal": Plant("ideal", "the scenario as written (the library's: default actuator, ideal GNSS, no slip)"),
    "field_flat": Plant("field_flat", "path1_rear_field's hydraulic steering, RTK GNSS 10 Hz and grass sideslip, "
                                      "on flat ground", "path1_rear_field", {"slope": 0.0}),
    "field_slope": Plant("field_slope", "the same on path1_rear_field's 0.1 rad cross slope, downhill to the south",
                         "path1_rear_field"),
}


def plant_sections(name: str) -> dict[str, dict[str, Any]]:
    """The tables plant ``name`` puts in a scenario (a fresh copy).

    Parameters
    ----------
    name : str
        A name of :data:`PLANTS`.

    Returns
    -------
    dict
        Section name → its fields (``{}`` for ``ideal``).

    Raises
    ------
    ScenarioError
        When ``name`` is not a plant.
    """
    if name not in PLANTS:
        raise ScenarioError(f"no plant {name!r}; there are: {', '.join(PLANTS)}")
    return {key: dict(value) for key, value in PLANTS[name].sections().items()}


def with_plant(scenario: Scenario, name: str) -> Scenario:
    """``scenario`` on plant ``name`` (same name, path, robot, law and settings).

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    name : str
        A name of :data:`PLANTS`.

    Returns
    -------
    Scenario
        ``scenario`` itself for ``ideal``; else a copy with its ``[actuator]``, ``[gnss]``,
        ``[slip]`` and ``[imu]`` tables replaced by the plant's.

    Raises
    ------
    ScenarioError
        When ``name`` is not a plant.
    """
    sections = plant_sections(name)
    return scenario.with_changes(**sections) if sections else scenario


def is_deterministic(scenario: Scenario) -> bool:
    """Whether a run of ``scenario`` is the same for every seed (ideal GNSS, a noise-free encoder,
    no ground patches, an IMU and its gyro without noise or bias: nothing random is drawn).

    Parameters
    ----------
    scenario : Scenario
        The scenario.

    Returns
    -------
    bool
        True when the seed changes nothing.
    """
    slip, imu = scenario.slip, scenario.imu
    return (scenario.gnss.ideal and scenario.actuator.encoder_noise == 0 and not (slip.active and slip.patch_sigma > 0)
            and not (imu.enabled and (imu.attitude_noise > 0 or imu.attitude_bias > 0))
            and not (imu.has_gyro and (imu.rate_noise > 0 or imu.rate_bias > 0)))
