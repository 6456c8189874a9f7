"""The three plants are defined once: ideal is the scenario as written, field_flat and
field_slope are path1_rear_field's actuator, GNSS, ground and IMU, flat or on its cross slope; the
paper's reproduction uses field_flat."""

from __future__ import annotations

import math

import pytest

from offset_tracking.scenario import PLANTS, ScenarioError, load_scenario, plant_sections, with_plant
from offset_tracking.scenario.plants import is_deterministic
from offset_tracking.studies.reproduce import field_plant


def test_the_three_plants():
    assert list(PLANTS) == ["ideal", "field_flat", "field_slope"]
    field = load_scenario("path1_rear_field")
    sc = load_scenario("uturn_rear")  # the library: explicit time_constant 0.3, rate_limit 0.5
    assert with_plant(sc, "ideal") is sc
    for name, slope in (("field_flat", 0.0), ("field_slope", 0.1)):
        on = with_plant(sc, name)
        # the three tables whole: the library's explicit lag does not survive
        assert on.actuator == field.actuator and on.actuator.time_constant == 0.4 and on.actuator.dead_time == 0.25
        assert on.gnss == field.gnss and on.gnss.rate == 10.0 and on.gnss.antenna_height == 2.0
        assert on.imu == field.imu and on.imu.enabled  # the mast's lean taken out by the estimator
        assert on.slip.ground == "grass" and on.slip.slope == slope
        assert on.slip.downhill == pytest.approx(-math.pi / 2, abs=1e-4)  # to the south
        # nothing else changes
        plant = {"actuator", "gnss", "slip", "imu"}
        assert on.model_dump(exclude=plant) == sc.model_dump(exclude=plant)
    assert with_plant(sc, "field_slope").slip == field.slip
    assert plant_sections("ideal") == {}
    sections = plant_sections("field_flat")
    sections["slip"]["slope"] = 0.3  # a copy: the definition is not changed
    assert plant_sections("field_flat")["slip"]["slope"] == 0.0
    with pytest.raises(ScenarioError, match="no plant 'moon'"):
        with_plant(sc, "moon")


def test_the_reproduction_runs_on_field_flat():
    for name in ("path1_rear", "path1_front", "path2_rear"):
        base = load_scenario(name)
        assert field_plant(base) == with_plant(base, "field_flat").with_changes(name=f"{name}_field")
        assert field_plant(base, 0.1).slip == with_plant(base, "field_slope").slip


def test_which_plants_are_random():
    sc = load_scenario("s_bends_front")
    assert is_deterministic(sc) and is_deterministic(with_plant(sc, "ideal"))
    assert not is_deterministic(with_plant(sc, "field_flat"))
    assert not is_deterministic(load_scenario("path1_rear_field"))
    patches = sc.with_changes(slip={"ground": "grass", "patch_sigma": 0.1})
    assert not is_deterministic(patches) and is_deterministic(patches.with_changes(slip={"patch_sigma": 0.0}))
