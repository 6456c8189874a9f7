import os

import pytest
from hypothesis import HealthCheck, settings

os.environ.setdefault("MPLBACKEND", "Agg")

# Bounded example counts keep the suite fast; CI uses the same profile.
settings.register_profile("project", max_examples=200, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
# CI replays the same examples every time (a failure there is reproducible); local runs explore.
settings.register_profile("ci", parent=settings.get_profile("project"), derandomize=True)
settings.load_profile("ci" if os.environ.get("CI") else "project")


@pytest.fixture
def path1():
    from offset_tracking.geometry import Path, arc, straight

    return Path.from_primitives([straight(10, "L1"), arc(20, 20, "left", "C1"), arc(15, 20, "right", "C2"),
                                 straight(8, "L2")])
