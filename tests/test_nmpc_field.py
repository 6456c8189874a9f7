"""The NMPC's field grade: its disturbance model against the plant's sideslip, the model without
slip at zero disturbance, and the slope's steady error removed on a noise-free field plant."""

import math

import numpy as np
import pytest

from offset_tracking.controllers import NMPCParams, Status
from offset_tracking.controllers.optimal_control import PathSplines, TrackingOCP, interval_function
from offset_tracking.plant.actuator import ActuatorParams, SteeringActuator
from offset_tracking.plant.slip import SlipParams
from offset_tracking.plant.vehicle import Pose, VehicleGeometry, bicycle_step
from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate

FIELD = load_scenario("path1_rear_field")


@pytest.mark.parametrize("command", [0.3, -0.05])
def test_the_disturbance_model_is_the_plants_sideslip(command):
    # one interval (0.2 s in 4 steps of 0.05 s) of the parameterised model against the simulator's
    # actuator, the plant's sideslip (factor 1) and bicycle_step, on a sloped field with offsets
    geometry = VehicleGeometry(wheelbase=1.5, steering_limit=0.6)
    actuator = ActuatorParams(time_constant=0.4, rate_limit=10.0)  # no dead time, no bias; the rate limit not active
    slip = SlipParams(rear_gain=0.03, front_gain=0.04, rear_offset=0.004, front_offset=-0.006, slope=0.1,
                      downhill=-1.2)
    speed, period, substeps, h = 1.3, 0.2, 4, 0.05
    terrain = (math.sin(slip.slope) * math.cos(slip.downhill), math.sin(slip.slope) * math.sin(slip.downhill))
    d = [slip.rear_offset, slip.rear_gain, slip.front_offset, slip.front_gain, *terrain]
    F = interval_function(geometry, actuator, speed, period, substeps, disturbance=True)
    start = Pose(1.0, -2.0, 0.7)
    plant = SteeringActuator(actuator, initial_angle=0.1, dt=h)
    pose = start
    for _ in range(substeps):
        plant.step(command)
        delta = plant.mean_wheel_angle
        b_r, b_f = slip.sideslip(speed, delta, pose.heading, geometry.wheelbase, 1.0)
        pose = bicycle_step(pose, speed, delta, geometry.wheelbase, h, b_r, b_f)
    model = np.asarray(F([start.x, start.y, start.heading, 0.1], command, d)).ravel()
    np.testing.assert_allclose(model, [pose.x, pose.y, pose.heading, plant.angle], rtol=0, atol=1e-9)
    # and the slip matters here: the model without it is centimetres away
    plain = np.asarray(interval_function(geometry, actuator, speed, period, substeps)(
        [start.x, start.y, start.heading, 0.1], command)).ravel()
    assert np.max(np.abs(plain[:3] - model[:3])) > 1e-3


def test_zero_disturbance_is_the_model_without_slip():
    # the same short problem built with and without the disturbance model: at d = 0 the same solution
    sc = load_scenario("path1_rear")
    path = sc.build_path()
    splines = PathSplines(path, -20.0, 40.0)
    n = 10
    ahead = 0.2 * np.arange(1, n + 1)
    poses = np.array([path.pose(s) for s in ahead])
    guess_states = np.column_stack([poses[:, :3], np.zeros(n)])
    solutions = []
    for disturbance in (False, True):
        ocp = TrackingOCP(splines, sc.vehicle, sc.implement, sc.actuator, 1.0, 0.2, 4, n, solver="fatrop",
                          solver_options={"fatrop.max_iter": 100, "fatrop.tol": 1e-9, "fatrop.mu_init": 1e-5},
                          disturbance=disturbance)
        guess = ocp.initial_guess(guess_states, np.zeros(n), sc.implement.longitudinal + ahead)
        out = ocp.solve(np.array([0.0, 0.05, 0.02, 0.0]), 0.0, guess, s0=sc.implement.longitudinal)
        assert out["success"]
        solutions.append(out["w"])
    np.testing.assert_allclose(solutions[1], solutions[0], rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="6 parameters"):
        ocp.solve(np.zeros(4), 0.0, guess, s0=-2.0, disturbance=[0.0])


# a straight across the slope, every measurement exact: what is left is the slip's steady error
NOISE_FREE_SLOPE = FIELD.with_changes(
    path={"segments": [{"type": "straight", "length": 35.0, "name": "L"}]},
    gnss={"preset": None, "rate": 10.0, "latency": 0.05, "antenna_height": 0.0},
    imu={"preset": "none"},
    slip={"ground": "grass", "slope": 0.1, "downhill": -1.5708, "patch_sigma": 0.0},
    actuator={"preset": "hydraulic_tractor", "bias": 0.0, "encoder_noise": 0.0},
    estimator={"kind": "ekf"})


def _steady_error(slip_model: bool):
    sc = NOISE_FREE_SLOPE
    ctrl = sc.build_controller(NMPCParams(slip_model=slip_model, time_budget=10.0))
    run = simulate(sc, ctrl)
    assert run.termination == "end"
    cmd = run.log["steering_command"]
    assert np.all(np.isfinite(cmd)) and np.max(np.abs(cmd)) <= sc.vehicle.steering_limit
    assert set(run.statuses) <= {Status.OK.value, Status.SATURATED.value}
    last = run.log["implement_s"] > 25.0  # the last 10 m
    steady = float(np.median(np.abs(run.log["implement_error"][last])))
    print(f"slip_model={slip_model}: steady median |e_I| {steady:.4f} m")
    return steady, ctrl._problem


def test_the_slip_model_removes_the_slopes_steady_error():
    # median |e_I| over the last 10 m of a 35 m straight across the 0.1 rad grass slope, noise-free
    # estimator (delay compensation in both), measured: 0.150 m without the slip model (the plan's
    # bicycle does not slip: the robot crabs downhill), 0.0060 m with it (still converging: 0.004 m
    # 15 m further on, as the preview law on the same plant)
    (without, plain), (with_model, problem) = _steady_error(False), _steady_error(True)
    assert problem is plain  # one problem serves both: the slip model is a parameter of each solve
    assert without > 0.1
    assert with_model < 0.012
    assert with_model < 0.1 * without


class _FakeEstimate:
    """What the NMPC reads of an estimate, with chosen values."""

    def __init__(self, pose, **slip):
        self._pose = pose
        self.rear_offset = self.front_offset = 0.0
        self.rear_gain = self.front_gain = 0.0
        self.terrain = (0.0, 0.0)
        self.last_command = 0.0
        self.__dict__.update(slip)

    def ahead(self):
        return (*self._pose, 0.0)


@pytest.mark.parametrize("slip, status", [
    ({"rear_gain": math.nan}, Status.INVALID_INPUT),
    ({"rear_offset": 5.0, "front_offset": -5.0, "rear_gain": 50.0, "terrain": (3.0, -3.0)}, None),  # clipped
])
def test_an_absurd_estimate_never_reaches_the_wheels(slip, status):
    from offset_tracking.controllers import NMPC, Observer

    sc = NOISE_FREE_SLOPE
    path = sc.build_path()
    nmpc = NMPC(NMPCParams(time_budget=10.0), sc.vehicle, sc.implement, sc.actuator)
    nmpc.prepare(path, 1.0)
    pose = sc.start_pose(path)
    observer = Observer(path, sc.implement, rear_s=-sc.implement.longitudinal, implement_s=0.0)
    estimate = _FakeEstimate((pose.x, pose.y + 0.1, pose.heading), **slip)
    cmd = nmpc.compute(observer.observe(pose, 0.0, 1.0, 0.0, estimate=estimate))
    assert math.isfinite(cmd.steering_angle) and abs(cmd.steering_angle) <= sc.vehicle.steering_limit
    if status is not None:
        assert cmd.status is status and cmd.steering_angle == 0.0
    else:  # solved with the clipped model, or held
        assert cmd.status in (Status.OK, Status.SATURATED, Status.SOLVER_FAILED)


def test_the_plan_weights_the_commands_change_by_what_it_measures():
    # rate_weight on real (noisy) measurements, times exact_rate_scale on the simulator's exact ones
    from offset_tracking.controllers import NMPC, Observer
    from offset_tracking.studies.optimum import exact_measurements

    p = NMPCParams()
    assert p.plan_rate_weight(False) == p.rate_weight
    assert p.plan_rate_weight(True) == pytest.approx(p.rate_weight * p.exact_rate_scale)
    assert p.plan_rate_weight(True) < p.rate_weight
    assert NMPCParams(exact_rate_scale=1.0).plan_rate_weight(True) == p.rate_weight
    swept = NMPCParams(**{**p.model_dump(), "rate_weight": 0.05})  # a weight set, swept or tuned acts in both
    assert swept.plan_rate_weight(False) == 0.05 and swept.plan_rate_weight(True) == pytest.approx(0.05 * 0.01)
    ideal, towed = load_scenario("path1_rear"), load_scenario("path1_towed")
    assert ideal.measurements_exact() and towed.measurements_exact() and exact_measurements(FIELD).measurements_exact()
    assert not FIELD.measurements_exact() and not NOISE_FREE_SLOPE.measurements_exact()
    noisy_hitch = towed.implement.towed.model_copy(update={"hitch_angle_noise": 0.005})
    assert not towed.with_changes(implement={"towed": noisy_hitch.model_dump()}).measurements_exact()

    sc = NOISE_FREE_SLOPE
    path = sc.build_path()
    pose = sc.start_pose(path)
    observer = Observer(path, sc.implement, rear_s=-sc.implement.longitudinal, implement_s=0.0)
    plans, problems = [], []
    for exact in (False, True):
        nmpc = NMPC(NMPCParams(time_budget=10.0), sc.vehicle, sc.implement, sc.actuator)
        nmpc.prepare(path, 1.0, exact=exact)
        problems.append(nmpc._problem)
        cmd = nmpc.compute(observer.observe(Pose(pose.x, pose.y + 0.1, pose.heading), 0.0, 1.0, 0.0))
        assert cmd.status is Status.OK and nmpc._problem is problems[-1]  # built in advance, kept for the run
        plans.append(nmpc._plan)
    assert problems[0] is not problems[1]
    # the same 0.1 m offset, the same start: the plan with no noise to filter moves the command more
    # and corrects the implement faster
    (move_noisy, error_noisy), (move_exact, error_exact) = (
        (np.sum(np.diff(plan["commands"]) ** 2), np.sum(plan["errors"] ** 2)) for plan in plans)
    assert move_exact > move_noisy and error_exact < error_noisy


def test_the_simulator_tells_the_nmpc_whether_its_measurements_are_exact():
    # the ideal plant plans with the exact weight; a field plant with the weight for noisy fixes,
    # also behind the dead-time wrapper, whose predicted observation carries no estimate
    short = {"segments": [{"type": "straight", "length": 5.0}]}
    for sc, exact in ((load_scenario("path1_rear").with_changes(path=short), True),
                      (NOISE_FREE_SLOPE.with_changes(path=short, delay_compensation=True), False)):
        ctrl = sc.build_controller(NMPCParams(time_budget=10.0))
        run = simulate(sc, ctrl)
        assert run.termination == "end"
        law = getattr(ctrl, "law", ctrl)
        assert law._key[2] == pytest.approx(law.params.plan_rate_weight(exact))
