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


@pytest.fixture
def run_with_core():
    """``run(name, start_time=0.0) -> (runner, reference, core)``: the simulated robot's plant and
    the tracking core in one process, the DDS loop of test_ros_live.py without the transport, and
    the in-process ``simulate`` of the same scenario. The core is the node's (its setup: the
    scenario's law and estimator, told whether the plant's measurements are exact, as the simulator
    tells the law); a moving implement's readings go to it and its shift command to
    the plant; ``start_time`` (s) is added to every time it is told, as a node's clock does."""
    from offset_tracking.field.node_params import tracking_setup
    from offset_tracking.field.sim_plant import AttitudeSample, ImplementSample, PlantRunner, PoseSample
    from offset_tracking.scenario import load_scenario
    from offset_tracking.simulation import simulate

    def run(name: str, start_time: float = 0.0):
        scenario = load_scenario(name)
        parts = scenario.build()
        runner = PlantRunner(parts)
        core = tracking_setup({"scenario": name, "path_source": "scenario",
                               "exact_measurements": scenario.measurements_exact()}).core(parts.path)
        towed, shift = scenario.implement.towed is not None, scenario.implement.side_shift is not None

        def feed(samples):
            for smp in samples:
                t = start_time + smp.stamp
                if isinstance(smp, PoseSample):
                    core.on_pose(t, smp.x, smp.y, smp.heading)
                    core.on_speed(t, smp.speed)
                elif isinstance(smp, AttitudeSample):
                    core.on_attitude(t, smp.roll, smp.pitch, smp.yaw_rate)
                elif isinstance(smp, ImplementSample):
                    if towed:
                        core.on_hitch_angle(t, smp.hitch_angle)
                    if shift:
                        core.on_shift(t, smp.shift)
                else:
                    core.on_steering(t, smp.angle)

        while True:
            samples = runner.begin_tick()
            if runner.termination is not None:
                return runner, simulate(scenario), core
            feed(samples)
            cmd = core.step(start_time + runner.time)
            for _, delivered in runner.end_tick(cmd.steering_angle, cmd.speed,
                                                "stopped" if cmd.stopped else "driving", cmd.shift):
                feed(delivered)

    return run
