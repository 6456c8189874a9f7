"""The state estimator: its models against the plant's, the slip it identifies, the consistency of
its covariance, the delay compensation it gives the preview law, and its use on plain inputs."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from offset_tracking.estimation import Estimator, EstimatorParams, Predictor, carry_over
from offset_tracking.plant.actuator import ActuatorParams, SteeringActuator
from offset_tracking.plant.sensors import MEMS_RATE_NOISE
from offset_tracking.plant.slip import SlipParams
from offset_tracking.plant.vehicle import Pose, bicycle_step
from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate

HYDRAULIC = ActuatorParams(time_constant=0.4, rate_limit=0.25, dead_time=0.25, dead_band=0.005)
FIELD = load_scenario("path1_rear_field")
BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def test_predictor_is_the_plant():
    # the models' propagation against SteeringActuator + bicycle_step with the same commands and slip
    rng = np.random.default_rng(4)
    slip = SlipParams(rear_gain=0.03, front_gain=0.04, rear_offset=0.002, front_offset=-0.003, slope=0.1,
                      downhill=-1.0)
    pred = Predictor(1.5, HYDRAULIC)
    act = SteeringActuator(HYDRAULIC, 0.0, 0.01)
    pose = Pose(0.0, 0.0, 0.2)
    commands = rng.uniform(-0.3, 0.3, 60)
    for k, u in enumerate(commands):
        pred.command(0.05 * k, u)
        for _ in range(5):
            act.step(u)
            b_r, b_f = slip.sideslip(1.0, act.mean_angle, pose.heading, 1.5)
            pose = bicycle_step(pose, 1.0, act.mean_angle, 1.5, 0.01, b_r, b_f)
    nx, ny = math.sin(0.1) * math.cos(-1.0), math.sin(0.1) * math.sin(-1.0)
    x, y, th, d = pred.run(0.0, 0.0, 0.2, 0.0, 0.0, 3.0, 1.0, (0.002, 0.03, -0.003, 0.04), (nx, ny))
    assert (x, y, th, d) == pytest.approx((pose.x, pose.y, pose.heading, act.angle), abs=1e-9)


def test_the_estimator_runs_where_the_plant_is_not_ideal():
    assert load_scenario("path1_rear").estimator_params() is None  # ideal: the raw (true) pose
    assert load_scenario("path1_rear").with_changes(estimator={"kind": "ekf"}).estimator_params() is not None
    params = FIELD.estimator_params()  # the plant's sections fill what [estimator] does not give
    assert params.position_noise == pytest.approx(math.hypot(0.015, 0.01))
    assert params.encoder_noise == pytest.approx(math.radians(1.0)) and params.step == 0.01
    assert FIELD.with_changes(estimator={"kind": "none"}).build().estimator is None
    run = simulate(FIELD.with_changes(simulation={"max_time": 2.0}))
    assert set(run.estimates) >= {"t", "x", "rear_gain", "covariance", "actuator_angle", "seconds"}
    assert run.estimates["covariance"].shape == (len(run.estimates["t"]), 8, 8)


def test_an_outlier_fix_is_refused_and_a_late_one_too():
    est = Estimator(EstimatorParams(), 1.5, HYDRAULIC)
    for k in range(40):
        t = 0.05 * k
        est.speed(t, 1.0)
        est.encoder(t, 0.0)
        if k % 2 == 0:
            assert est.fix(t, t, 0.0, 0.0)
        est.estimate(t)
        est.command(t, 0.0)
    assert not est.fix(2.0, 2.0, 5.0, 0.0)  # 5 m off: gated
    assert not est.fix(1.0, 1.0, 0.0, 0.0)  # older than the last one used
    assert not est.fix(2.0, math.nan, 0.0, 0.0)
    assert est.fixes_refused == 3
    e = est.estimate(2.0)
    assert abs(e.y) < 0.01 and e.x == pytest.approx(2.0, abs=0.01)


def test_an_outlier_fix_with_the_gyro_changes_nothing():
    # the gyro's row goes first and the fix is gated after it: a refused fix must leave the state,
    # the covariance and the gyro's bias as they were, and the next good fix is used with its row
    est = Estimator(EstimatorParams(rate_bias=0.001), 1.5, HYDRAULIC)

    def drive(k0, k1):
        for k in range(k0, k1):
            t = 0.05 * k
            est.speed(t, 1.0)
            est.gyro(t, 0.001)  # a constant rate error: the bias to learn
            est.encoder(t, 0.0)
            if k % 2 == 0:
                assert est.fix(t, t, 0.0, 0.0)
            est.estimate(t)
            est.command(t, 0.0)

    drive(0, 40)
    before = (list(est._core), est._P.copy(), est.gyro_bias, est.fixes_used)
    est.speed(2.0, 1.0)
    est.gyro(2.0, 0.001)
    assert not est.fix(2.0, 2.0, 5.0, 0.0)  # 5 m off: gated, after the gyro's row
    assert list(est._core) == before[0] and est.gyro_bias == before[2] and est.fixes_used == before[3]
    np.testing.assert_array_equal(est._P, before[1])
    drive(41, 80)
    assert est.fixes_used > before[3] and 0.0 < est.gyro_bias <= 0.0011


def test_a_spike_in_the_gyro_is_left_out_and_does_not_hold_the_fixes_back():
    # one reading of 2 rad/s over 0.05 s, driving straight: its row over that fix interval is an
    # outlier; it is left out and the fix filtered without it (before the gyro had a gate, the
    # refused fix kept the interval's start, and the spike in every later interval: every fix of
    # the next 5 s was refused)
    est = Estimator(EstimatorParams(), 1.5, HYDRAULIC)
    for k in range(200):
        t = 0.05 * k
        est.speed(t, 1.0)
        est.gyro(t, 2.0 if k == 101 else 0.0)
        est.encoder(t, 0.0)
        if k % 2 == 0:
            est.fix(t, t, 0.0, 0.0)
        e = est.estimate(t)
        est.command(t, 0.0)
    assert est.gyro_refused == 1 and est.fixes_refused == 0
    assert abs(e.y) < 0.01 and abs(e.heading) < 0.005 and abs(est.gyro_bias) < 1e-3


def test_plain_inputs_a_logged_run_offline():
    # the estimator fed from a run's own inputs (as the replay of a log or the ROS node would):
    # noisy fixes with their latency, the encoder, the commands; it tracks the truth to cm
    sc = FIELD.with_changes(imu={"preset": "mems"}, simulation={"max_time": 25.0})
    run = simulate(sc, sc.build_controller(sc.params_for("optimal_preview")))
    log = run.log
    rng = np.random.default_rng(0)
    est = sc.build_estimator()
    errors = []
    for i, t in enumerate(log["t"]):
        est.speed(t, 1.0)
        est.encoder(t, log["steering_measured"][i])
        if i % 2 == 1 and i >= 3:  # a fix taken 0.05 s ago, delivered now
            j = i - 1
            est.fix(log["t"][j], log["x"][j] + rng.normal(0, 0.015), log["y"][j] + rng.normal(0, 0.015),
                    log["heading"][j] + rng.normal(0, 0.005))
        e = est.estimate(t)
        est.command(t, log["steering_command"][i])
        if t > 5.0:
            errors.append(math.hypot(e.x - log["x"][i], e.y - log["y"][i]))
    assert np.median(errors) < 0.01


def test_carry_over_gives_the_estimator_fields_of_a_pass():
    run = simulate(FIELD.with_changes(simulation={"max_time": 20.0}))
    fields = carry_over(run.estimates)
    assert set(fields) == {"prior_rear_offset", "prior_rear_gain", "prior_front_offset", "prior_front_gain",
                           "prior_offset_sigma", "prior_gain_sigma"}
    assert fields["prior_rear_gain"] == run.estimates["rear_gain"][-1]
    second = FIELD.with_changes(estimator=fields)  # a valid [estimator] table
    assert second.estimator.prior_rear_gain == fields["prior_rear_gain"]


NOISELESS = {"gnss": {"preset": None, "rate": 10.0, "latency": 0.05, "antenna_height": 0.0},
             "slip": {"ground": "none", "slope": 0.0, "patch_sigma": 0.0}, "imu": {"preset": "none"},
             "actuator": {"preset": "hydraulic_tractor", "bias": 0.0, "encoder_noise": 0.0},
             "estimator": {"kind": "ekf", "prior_ground": "none"}}  # the models exact: no slip, none expected


def test_delay_compensation_is_an_exact_prediction_on_a_noise_free_plant():
    # the state the preview law acts on (the estimate propagated over the dead time) is the plant's
    # state when the command reaches the wheels, 0.25 s later
    sc = FIELD.with_changes(**NOISELESS)
    ctrl = sc.build_controller(sc.params_for("optimal_preview"))
    seen = []
    original = ctrl._predicted_state
    ctrl._predicted_state = lambda obs: seen.append((obs.time, original(obs))) or seen[-1][1]
    run = simulate(sc, ctrl)
    assert run.termination == "end"
    log = run.log
    steps = int(round(0.25 / 0.05))
    checked = 0
    for t, (x, y, th, d) in seen[20:-steps]:
        i = int(round(t / 0.05)) + steps
        assert (x, y, th) == pytest.approx((log["x"][i], log["y"][i], log["heading"][i]), abs=1e-8)
        assert d == pytest.approx(run.estimates["actuator_angle"][i], abs=1e-9)
        checked += 1
    assert checked > 1000


def test_slip_converges_on_a_steady_circle_on_a_slope():
    # a 20 m circle on the 0.1 rad grass slope, RTK 10 Hz, IMU: the heading sweeps the slope, so the
    # gains and the offsets are told apart; the slip model then predicts each axle's sideslip
    sc = FIELD.with_changes(path={"segments": [{"type": "straight", "length": 10.0, "name": "L"},
                                               {"type": "arc", "radius": 20.0, "length": 130.0,
                                                "direction": "left", "name": "C"}]},
                            imu={"preset": "mems"}, gnss={"bias_sigma": 0.0})
    run = simulate(sc, sc.build_controller(sc.params_for("optimal_preview")))
    assert run.termination == "end"
    e, log = run.estimates, run.log
    last = e["t"] > 0.5 * e["t"][-1]  # the second half of the circle
    slip = sc.slip
    # true gains: the ground's; the steering bias (0.005 rad) is a front offset
    assert np.median(e["rear_gain"][last]) == pytest.approx(slip.rear_gain, abs=0.006)
    assert np.median(e["front_gain"][last]) == pytest.approx(slip.front_gain, abs=0.008)
    assert np.median(e["front_offset"][last]) == pytest.approx(0.005, abs=0.003)
    # the sideslip angles the model gives, against the plant's, over the second half
    a = 9.81 * math.sin(0.1) * np.sin(-math.pi / 2 - e["heading"]) - np.tan(e["steering"]) / 1.5
    beta_r = e["rear_offset"] + e["rear_gain"] * a
    beta_f = e["front_offset"] + e["front_gain"] * a
    assert np.sqrt(np.mean((beta_r - log["rear_slip"])[last] ** 2)) < 0.002
    assert np.sqrt(np.mean((beta_f - (log["front_slip"] + 0.005))[last] ** 2)) < 0.003


def test_covariance_is_consistent():
    # NEES of (x, y, θ) over 20 seeds at 10 times: the filter's noise model is the plant's (white
    # GNSS noise, a constant slip on the slope (no patches), no process noise), so the average NEES
    # over the seeds must lie in its two-sided 95 % χ² band (3 × 20 degrees of freedom) at (nearly)
    # every time
    from scipy.stats import chi2

    base = FIELD.with_changes(gnss={"bias_sigma": 0.0, "dropout": 0.0},
                              imu={"preset": "ideal", "rate_noise": MEMS_RATE_NOISE, "rate_bias": 0.0},
                              slip={**FIELD.slip.model_dump(), "patch_sigma": 0.0},
                              actuator={"bias": 0.0, "dead_band": 0.0}, simulation={"max_time": 30.0},
                              estimator={"process_position": 0.0, "process_heading": 0.0, "process_steering": 1e-4,
                                         "process_slip_offset": 0.0, "process_slip_gain": 0.0})
    seeds, times = 20, np.arange(5.0, 30.0, 2.5)
    nees = np.zeros((seeds, len(times)))
    for seed in range(seeds):
        sc = base.with_changes(simulation={**base.simulation.model_dump(), "seed": seed})
        run = simulate(sc, sc.build_controller(sc.params_for("optimal_preview")))
        e, log = run.estimates, run.log
        for j, t in enumerate(times):
            i = int(np.argmin(np.abs(e["t"] - t)))
            err = np.array([e["x"][i] - log["x"][i], e["y"][i] - log["y"][i], e["heading"][i] - log["heading"][i]])
            nees[seed, j] = err @ np.linalg.solve(e["covariance"][i][:3, :3], err)
            # the actuator model is exact here: its angle is within the (conservative) 3 σ
            assert abs(e["steering"][i] - e["actuator_angle"][i]) < 3 * math.sqrt(e["covariance"][i][3, 3])
    lo, hi = chi2.ppf([0.025, 0.975], 3 * seeds) / seeds
    inside = (nees.mean(axis=0) > lo) & (nees.mean(axis=0) < hi)
    assert inside.mean() >= 0.8, nees.mean(axis=0)
    assert lo < nees.mean() < hi


def test_the_field_grade_is_off_on_the_ideal_plant_and_warns_without_a_margin():
    ideal = load_scenario("path1_rear")
    law = ideal.build_controller(ideal.params_for("optimal_preview"))
    law._steer_field = None  # never called: no estimate, no dead time
    assert simulate(ideal, law).termination == "end"
    field = FIELD.build_controller(FIELD.params_for("optimal_preview"))
    margins = field.margins(1.0)
    assert margins["uncompensated_delay"] == 0.0 and margins["delay_margin"] > 0.05
    assert margins["rate_weight"] == pytest.approx(10.0 * (0.5 / 0.25) ** 2)  # the hydraulic 0.25 rad/s
    tight = FIELD.with_changes(controller={"law": "optimal_preview", "margin_error": 5.0})
    with pytest.warns(RuntimeWarning, match="no stability margin guaranteed"):
        run = simulate(tight.with_changes(simulation={"max_time": 0.2}))
    assert run.termination == "timeout"


def test_a_replay_through_the_estimator_retraces_the_closed_loop_on_a_noise_free_plant():
    # the simulator's law saw the estimator's state; replayed on the run's log (the true poses, the
    # encoder, the commands) through the same estimator, it commands what it did
    from offset_tracking.field.replay import replay

    sc = FIELD.with_changes(**NOISELESS)
    run = simulate(sc, sc.params_for("optimal_preview"))
    law = sc.build_controller(sc.params_for("optimal_preview"))
    result = replay(run.logged_run(), run.path, sc.implement, law, period=sc.simulation.control_period,
                    estimator=sc.build_estimator())
    assert len(result.log["t"]) == len(run.log["t"])
    np.testing.assert_allclose(result.log["steering_command"], run.log["steering_command"], rtol=0, atol=1e-12)
    assert len(result.estimates["t"]) == len(run.log["t"]) and set(carry_over(result.estimates)) >= {"prior_rear_gain"}
    raw = replay(run.logged_run(), run.path, sc.implement, law, period=sc.simulation.control_period)
    assert raw.estimates == {}  # (on this noise-free log the law's own prediction from the raw poses is as exact)


def test_a_declared_ground_predicts_the_slopes_pull_from_the_first_metre():
    """``prior_ground`` starts the slip gains at the declared ground's: on a first pass started
    aligned on the slope (optimal_preview, rear implement), the estimated rear sideslip over the
    first 2 m is the plant's −32 mrad within 12 mrad (with ``"none"``, 0 at the start: learnt
    from the drift, off by 23 mrad on average over those 2 m), and the rear implement's start
    peak drops by more than 1 cm. A wrong declaration (wet: twice the gains) is corrected as the
    nothing-known start is: after 20 m the three estimates agree within 3 mrad. The default is
    grass (the table's middle)."""
    sc = FIELD.with_changes(path={"segments": [{"type": "straight", "length": 30.0, "name": "L"}]})
    runs = {g: simulate(sc.with_changes(estimator={"prior_ground": g}), sc.params_for("optimal_preview"))
            for g in ("none", "grass", "wet")}
    assert EstimatorParams(prior_ground="wet").prior == (0.0, 0.06, 0.0, 0.08)
    assert EstimatorParams(prior_ground="grass", prior_rear_gain=0.1).prior[1] == 0.1  # given wins
    assert EstimatorParams().prior == EstimatorParams(prior_ground="grass").prior
    assert EstimatorParams(prior_ground="none").prior == (0.0, 0.0, 0.0, 0.0)

    def slip_error(run):  # (t, estimated minus true rear sideslip)
        e = run.estimates
        a = 9.81 * math.sin(0.1) * np.sin(-math.pi / 2 - e["heading"]) - np.tan(e["steering"]) / 1.5
        return e["t"], e["rear_offset"] + e["rear_gain"] * a - np.interp(e["t"], run.log["t"], run.log["rear_slip"])

    err = {g: slip_error(r) for g, r in runs.items()}
    t, d = err["grass"]
    early = (t > 0.05) & (t < 2.0)
    assert np.abs(d[early]).max() < 0.012
    t0, d0 = err["none"]
    early0 = (t0 > 0.05) & (t0 < 2.0)
    assert np.abs(d0[early0]).mean() > 2 * np.abs(d[early]).mean()
    peak = {g: float(np.abs(r.log["implement_error"]).max()) for g, r in runs.items()}
    assert peak["grass"] < peak["none"] - 0.01
    late = {g: float(np.median(e[1][e[0] > 20.0])) for g, e in err.items()}
    assert max(late.values()) - min(late.values()) < 0.003


def test_the_precise_design_is_blended_in_near_the_path_only_and_never_at_the_start():
    """λ, the precise design's share: one ramp's step (T / ``precise_ramp``) at the first step; at
    most that much rise per step; at once down to the band's value when the error grows (1 below
    its lower edge, 0 above its upper one, linear between); back to 0, the ramp restarting, after
    a non-finite error; never anything with ``precise_rate_scale = 1``."""
    law = FIELD.build_controller(FIELD.params_for("optimal_preview"))
    period, ramp = law.control_period, law.params.precise_ramp
    shares = [law.precise_share(0.0) for _ in range(int(ramp / period) + 5)]
    assert shares[0] == pytest.approx(period / ramp)
    assert np.all(np.diff(shares) <= period / ramp + 1e-12) and shares[-1] == 1.0
    lower, upper = law.params.precise_band
    assert law.precise_share(upper + 0.01) == 0.0  # falls at once
    law._precise = 1.0
    assert law.precise_share(-(lower + upper) / 2) == pytest.approx(0.5)  # the band, either side
    assert law.precise_share(math.nan) == 0.0 and law.precise_share(0.0) == pytest.approx(period / ramp)
    law.reset()
    assert law.precise_share(0.0) == pytest.approx(period / ramp)
    one = FIELD.build_controller(FIELD.params_for("optimal_preview").model_copy(update={"precise_rate_scale": 1.0}))
    assert all(one.precise_share(0.0) == 0.0 for _ in range(200))


def test_the_crab_weight_lowers_the_start_swing_behind_the_axle_and_still_settles():
    """A first pass started aligned on the slope (rear implement, exact sensors, no patches, a 25 m
    straight): the robot must turn into the slope's crab, and a rear working point swings the other
    way as it turns, the more the further the heading overshoots the crab to win back the drift.
    ``crab_weight`` (default 3) weights the heading off the crab: the overshoot and the start peak
    are lower than without it (measured 0.032 against 0.037 rad, 0.133 against 0.139 m), and the
    run still settles (last 5 m within 6 mm; the price is a slower recovery after the peak). Both
    peaks lie above the start's lower bound (``benchmarks/start_bound.py``: 0.090 m, 0.112 m for a
    plan back within 5 mm of the path after 5 s)."""
    exact = {**FIELD.gnss.model_dump(), "position_noise": 0.0, "bias_sigma": 0.0, "heading_noise": 0.0,
             "dropout": 0.0}
    sc = FIELD.with_changes(path={"segments": [{"type": "straight", "length": 25.0, "name": "L"}]}, gnss=exact,
                            slip={**FIELD.slip.model_dump(), "patch_sigma": 0.0})
    assert sc.params_for("optimal_preview").crab_weight == 3.0
    out = {}
    for weight in (0.0, 3.0):
        run = simulate(sc, sc.params_for("optimal_preview").model_copy(update={"crab_weight": weight}))
        log = run.log
        assert run.termination == "end"
        e, s = np.abs(log["implement_error"]), log["implement_s"]
        overshoot = float(np.max((log["heading_error"] + log["rear_slip"])[log["t"] > 0.1]))  # θ̃ − (−β_R)
        out[weight] = (float(e.max()), overshoot)
        assert e[s > s[-1] - 5.0].max() < 0.006
    assert out[3.0][0] < out[0.0][0] - 0.004
    assert out[3.0][1] < out[0.0][1] - 0.003
    # benchmarks/start_bound.py's lower bound of that start (the law's linear model, the commands
    # free within the limits): below both runs, and a plan that must settle needs more
    spec = importlib.util.spec_from_file_location("start_bound", BENCHMARKS / "start_bound.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    bound = module.start_bound("path1_rear_field", 20.0)
    settled = module.start_bound("path1_rear_field", 20.0, settle=5.0)
    assert 0.05 < bound["peak"] < settled["peak"] < out[3.0][0] < out[0.0][0]
    assert np.abs(settled["e"][int(5.0 / settled["period"]):]).max() <= 0.005 + 1e-9


def test_the_blend_at_full_share_is_the_precise_design_alone():
    """With the band out of reach (λ = 1 from the first step) the law commands what the margin
    design alone commands with ρ times the precise design's factor at the run's speed
    (``precise_scale``), step for step (one design's Δu is the other's with the other gains: no
    mixing of their caches)."""
    sc = FIELD.with_changes(**NOISELESS, path={"segments": [{"type": "straight", "length": 6.0},
                                                            {"type": "arc", "radius": 8.0, "length": 8.0,
                                                             "direction": "left"}]})
    base = sc.params_for("optimal_preview")
    blended = base.model_copy(update={"precise_band": (9.0, 10.0), "precise_ramp": 0.0})
    factor = sc.build_controller(base).precise_scale(sc.simulation.speed)
    alone = base.model_copy(update={"rate_weight": base.rate_weight * factor, "precise_rate_scale": 1.0})
    a = simulate(sc, blended)
    with pytest.warns(RuntimeWarning, match="the rate limit binds"):  # the one design alone is not rate-safe
        b = simulate(sc, alone)
    np.testing.assert_allclose(a.log["steering_command"], b.log["steering_command"], rtol=0, atol=1e-12)
    margin = simulate(sc, base.model_copy(update={"precise_rate_scale": 1.0}))
    assert np.abs(margin.log["steering_command"] - a.log["steering_command"]).max() > 1e-3  # two designs


def test_a_precise_design_too_fast_for_its_band_is_said_at_start_up():
    """The default precise design (ρ/20 where its delay margin allows) is faster than the static
    rate bound of its band, but the rate-limited blend settles from every error up to
    ``margin_error``: no warning. A ρ/2000 design without the margin rule does not settle (nor keep
    a delay margin at 2 m/s), and the start-up check says so."""
    law = FIELD.build_controller(FIELD.params_for("optimal_preview"))
    m = law.margins(1.0)
    assert m["precise_delay_margin"] < m["delay_margin"] and m["precise_rate_safe_error"] < m["rate_safe_error"]
    assert m["blend_rate_safe_error"] < law.params.margin_error  # the static bound binds ...
    assert m["blend_settle_error"] == math.inf and law._start_up_check(1.0) == ""  # ... the loop settles
    fast = FIELD.build_controller(FIELD.params_for("optimal_preview").model_copy(
        update={"precise_rate_scale": 0.0005, "precise_delay_margin": 0.0}))
    assert fast.margins(1.0)["blend_settle_error"] <= fast.params.margin_error
    with pytest.warns(RuntimeWarning, match="precise design blended in, the rate-limited loop does not settle"):
        assert "precise_band" in fast._start_up_check(1.0)
    with pytest.warns(RuntimeWarning, match="precise design's delay margin"):
        fast._start_up_check(2.0)
    with pytest.raises(ValueError, match="precise_band"):
        FIELD.params_for("optimal_preview").model_validate({"law": "optimal_preview", "precise_band": [0.1, 0.05]})


def test_the_precise_factor_is_the_least_that_keeps_the_delay_margin():
    """``precise_scale``: ``precise_rate_scale`` where its loop keeps ``precise_delay_margin``, else
    the least factor that does, per speed: against the delay margin computed afresh, the factor
    keeps it and 0.9 of it would not (the bisection's resolution is below 1 %); the factor grows with
    the speed; where no factor keeps it, 1: the precise design is the margin design (at 3 m/s, with
    the crab weight's heading term, the margin design itself keeps 0.158 s); without the rule
    (margin 0) the factor is ``precise_rate_scale`` at every speed."""
    law = FIELD.build_controller(FIELD.params_for("optimal_preview"))
    target = law.params.precise_delay_margin
    factors = []
    for v in (0.5, 1.0, 1.5, 2.0, 2.5, 3.0):
        f = law.precise_scale(v)
        factors.append(f)
        assert law.params.precise_rate_scale <= f <= 1.0
        m = law.margins(v)
        if f < 1.0:
            assert m["precise_delay_margin"] >= target - 1e-12
        else:
            assert m["precise_delay_margin"] == m["delay_margin"] < target
        if f > law.params.precise_rate_scale:
            lower = FIELD.build_controller(law.params.model_copy(
                update={"precise_rate_scale": 0.9 * f, "precise_delay_margin": 0.0}))
            assert lower.margins(v)["precise_delay_margin"] < target
    assert factors[0] == law.params.precise_rate_scale and factors[-1] > factors[1]
    assert np.all(np.diff(factors) >= 0.0)
    plain = FIELD.build_controller(FIELD.params_for("optimal_preview").model_copy(update={"precise_delay_margin": 0.0}))
    assert all(plain.precise_scale(v) == plain.params.precise_rate_scale for v in (0.5, 2.0, 3.0))


def test_the_rate_limited_blend_settles_check_finds_a_limit_cycle():
    """``blend_settles`` against a direct run of the loop it describes, one initial error at a
    time: for a precise design that fails it, the rate-limited loop from the error it names ends
    (last 10 m of 60) more than 5 % of that error above the linear loop, or overshoots it by more
    than 10 % of it, and from every smaller error checked it does neither; the default design
    settles from every error at 1 m/s and at 0.1 m/s (where 60 s would not be long enough for the
    linear loop itself: the check runs in distance)."""
    from offset_tracking.controllers.preview import _model

    def fails(law, speed: float, e0: float) -> bool:
        (K_m, *_), _, step = law.field_gains(speed)
        (K_p, *_), _, _ = law.field_gains(speed, True)
        v, _ = law.model_speed(speed)
        A, B, _, C = _model(law.geometry.wheelbase, law.implement, v, law.actuator.time_constant, step)
        lower, upper = law.params.precise_band
        max_du = law.actuator.rate_limit * law.control_period
        runs = []
        for clip in (False, True):
            x, errors = np.array([e0, 0.0, 0.0, 0.0]), []
            for _ in range(int(60.0 / step)):
                e = float(C @ x)
                errors.append(abs(e))
                share = min(max((upper - abs(e)) / (upper - lower), 0.0), 1.0)
                du = -float(((1.0 - share) * K_m + share * K_p) @ x)
                du = min(max(du, -max_du), max_du) if clip else du
                x = A @ x + B * du
            errors = np.array(errors)
            runs.append((errors.max(), errors[-int(10.0 / step):].max()))
        (linear, linear_end), (clipped, clipped_end) = runs
        return clipped_end > linear_end + 0.05 * e0 or clipped > linear + 0.1 * e0

    law = FIELD.build_controller(FIELD.params_for("optimal_preview").model_copy(
        update={"precise_rate_scale": 0.0005, "precise_delay_margin": 0.0}))
    e0 = law.blend_settles(1.0)
    assert math.isfinite(e0) and fails(law, 1.0, e0)
    checked = np.linspace(0.0, max(law.params.margin_error, law.params.precise_band[1]), 11)[1:]
    assert not any(fails(law, 1.0, e) for e in checked[checked < e0 - 1e-12])
    default = FIELD.build_controller(FIELD.params_for("optimal_preview"))
    for speed in (1.0, 0.1):
        assert default.blend_settles(speed) == math.inf
        assert not fails(default, speed, checked[-1])


def test_a_margins_query_at_another_speed_in_mid_run_does_not_change_the_run():
    """``margins(2.0)`` at the 200th step (another speed's gains and lever weights) leaves the
    run's commands as they were: every cached design brings its own speed's bend weights back."""
    sc = FIELD.with_changes(simulation={"seed": 1})
    plain = simulate(sc, sc.build_controller(sc.params_for("optimal_preview")))
    law = sc.build_controller(sc.params_for("optimal_preview"))
    original, calls = law._steer_field, []

    def steer(obs):
        calls.append(None)
        if len(calls) == 200:
            law.margins(2.0)
        return original(obs)

    law._steer_field = steer
    queried = simulate(sc, law)
    assert len(calls) > 200
    np.testing.assert_array_equal(queried.log["steering_command"], plain.log["steering_command"])


def test_the_prior_ground_none_of_old_files_means_zero_gains():
    assert EstimatorParams(prior_ground=None).prior == (0.0, 0.0, 0.0, 0.0)
    assert EstimatorParams(prior_ground=None).prior_ground == "none"


def test_the_gyro_update_is_the_kalman_update_with_the_previous_heading_cloned(monkeypatch):
    # each fix's update with the gyro's row against the textbook one of the state (with the
    # gyro's bias b, the ninth) augmented with the heading at the previous fix: x = (x(t1), b,
    # θ(t0)), the gyro's mean rate measuring (θ(t1) − θ(t0)) / Δt + b,
    # P = [[P1, Cov(x1, θ0)], [·, P0_θθ]]
    import offset_tracking.estimation.ekf as ekf

    sc = FIELD.with_changes(simulation={"max_time": 6.0, "seed": 3})
    seen = []
    original = ekf.Estimator._update

    def update(self, x, y, heading, speed, gyro):
        # the prior at t1: the covariance's last chunk is still pending (applied with the update)
        P1, clone = self._P.copy(), self._clone
        if self._pending is not None:
            Phi, Q, span = self._pending
            P1 = Phi @ P1 @ Phi.T + Q * span
            if clone is not None:
                clone = (*clone[:2], Phi @ clone[2], clone[3])
        before = (list(self._core), self._bias, P1, clone, self._residual, self._core_t)
        residual = gyro  # (the gyro's residual over the interval, computed when the fix arrived)
        ok = original(self, x, y, heading, speed, gyro)
        if ok and residual is not None:
            seen.append((before, residual, (x, y, heading), list(self._core) + [self._bias], self._P.copy()))
        return ok

    monkeypatch.setattr(ekf.Estimator, "_update", update)
    simulate(sc, sc.build_controller(sc.params_for("optimal_preview")))
    assert len(seen) > 40
    p = sc.build_estimator().params
    for (core, bias, P1, clone, enc, t1), (r_gyro, var), (x, y, heading), after, P_after in seen[::7]:
        t0, heading0, C, var0 = clone
        dt = t1 - t0
        eye = np.eye(10)
        Pa = np.zeros((10, 10))
        Pa[:9, :9], Pa[:9, 9], Pa[9, :9], Pa[9, 9] = P1, C, C, var0
        rows = [eye[0], eye[1], eye[2]]
        z = [x - core[0], y - core[1], math.remainder(heading - core[2], math.tau)]
        noise = [p.position_noise ** 2, p.position_noise ** 2, p.heading_noise ** 2]
        if enc is not None:
            rows.append(eye[3]); z.append(enc[0]); noise.append(p.encoder_noise ** 2 / enc[1])
        rows.append(eye[2] / dt - eye[9] / dt + eye[8]); z.append(r_gyro); noise.append(var)
        H, z = np.array(rows), np.array(z)
        K = Pa @ H.T @ np.linalg.inv(H @ Pa @ H.T + np.diag(noise))
        assert np.array(after) == pytest.approx(np.array(core + [bias]) + (K @ z)[:9], abs=1e-12)
        post = (Pa - K @ H @ Pa)[:9, :9]
        np.testing.assert_allclose(0.5 * (P_after + P_after.T), 0.5 * (post + post.T), rtol=1e-8, atol=1e-18)


def test_the_gyro_sharpens_the_heading_and_an_exact_one_does_not_run_the_slip_away():
    # the same run with and without the gyro's yaw rate: the heading's σ and its error fall; an
    # exact gyro (no noise, no bias) leaves the filter consistent at its floor (the models' own
    # error over an interval), where a lower floor ran the slip away in the first second
    base = FIELD.with_changes(simulation={"max_time": 25.0, "seed": 1}, gnss={"bias_sigma": 0.0})

    def heading_stats(sc):
        run = simulate(sc, sc.build_controller(sc.params_for("optimal_preview")))
        e, log = run.estimates, run.log
        late = e["t"] > 5.0
        err = (e["heading"] - log["heading"])[late]
        sigma = np.sqrt(e["covariance"][late][:, 2, 2])
        return float(np.sqrt(np.mean(err ** 2))), float(np.median(sigma)), run

    rms_off, sigma_off, _ = heading_stats(base.with_changes(imu={"yaw_rate": False}))
    rms_on, sigma_on, _ = heading_stats(base)
    assert sigma_on < 0.8 * sigma_off and rms_on < 0.8 * rms_off
    rms_exact, sigma_exact, run = heading_stats(base.with_changes(imu={"rate_noise": 0.0, "rate_bias": 0.0}))
    assert run.termination == "timeout" and rms_exact < 3.0 * sigma_exact  # (25 s: not lost)
    assert np.max(np.abs(run.estimates["rear_gain"])) < 0.1


def test_the_gyros_bias_is_learnt():
    # an uncalibrated gyro (bias σ 0.17 °/s, 17 times the MEMS preset's): over path 1 the
    # filter's ninth state finds the bias the plant drew (the gyro's stream, SeedSequence(seed)'s
    # eighth child), while the fixes keep the heading
    for seed in (0, 3):
        sc = FIELD.with_changes(imu={"preset": "mems", "rate_bias": 0.003}, simulation={"seed": seed})
        parts = sc.build(sc.params_for("optimal_preview"))
        run = simulate(parts)
        assert run.termination == "end"
        true = np.random.default_rng(np.random.SeedSequence(seed).spawn(8)[7]).normal(0.0, 0.003)
        assert parts.estimator.gyro_bias == pytest.approx(true, rel=0.1, abs=5e-5)
        assert np.median(np.abs(run.log["implement_error"])) < 0.03


@pytest.mark.parametrize("period", [0.05, 0.03])
def test_the_gyro_residual_is_zero_on_a_noise_free_plant_and_its_clone_follows_the_propagation(period, monkeypatch):
    # an exact gyro on a plant whose models the filter has exactly: the mean rate over each fix
    # interval (t0, t1] is the model's heading change over it to rounding (a window off by one
    # reading would leave the rate's change over 0.05 s, ~1e-3 rad/s in the curves); and the
    # cloned heading's covariance at t1 is the transition over the interval applied to P(t0)[:, θ].
    # At a 0.03 s control period the fixes (every 0.1 s) fall between control steps: the core is
    # propagated by the models rather than read from the estimate's trajectory, the other branch
    # (and the readings straddle the interval's ends, so the residual is not checked there)
    import offset_tracking.estimation.ekf as ekf

    sc = FIELD.with_changes(**{**NOISELESS, "imu": {"preset": "ideal"}},
                            simulation={**FIELD.simulation.model_dump(), "control_period": period})
    residuals, clones = [], []
    original_residual, original_propagate = ekf.Estimator._gyro_residual, ekf.Estimator._propagate_core

    def residual(self, t0, t1, heading0):
        out = original_residual(self, t0, t1, heading0)
        if out is not None and t1 > 3.0:
            residuals.append(out[0] + self._bias)
        return out

    def propagate(self, t1):
        if self._clone is None:
            return original_propagate(self, t1)
        before, phis, inner = self._clone[2].copy(), [], []
        transition, core_transition = self._transition, self._core_transition

        def tr(state, span):
            phi = transition(state, span)
            if not inner:
                phis.append(phi)
            return phi

        def core_tr(state, span):
            inner.append(1)
            phi = core_transition(state, span)
            inner.pop()
            phis.append(phi)
            return phi

        self._transition, self._core_transition = tr, core_tr
        try:
            original_propagate(self, t1)
        finally:
            del self._transition, self._core_transition
        expected = before
        for phi in phis:
            expected = phi @ expected
        got = self._clone[2].copy()
        if self._pending is not None:  # the last chunk's, applied with the update (kernels.filter_fix)
            got = self._pending[0] @ got
        clones.append((got, expected, len(phis)))

    monkeypatch.setattr(ekf.Estimator, "_gyro_residual", residual)
    monkeypatch.setattr(ekf.Estimator, "_propagate_core", propagate)
    run = simulate(sc, sc.build_controller(sc.params_for("optimal_preview")))
    assert run.termination == "end" and len(residuals) > 400 and len(clones) > 400
    if period == 0.05:
        assert max(abs(r) for r in residuals) < 1e-6
    for got, expected, n in clones:
        assert n >= 1
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-18)


def test_the_gyros_bias_outlives_a_gap_in_the_fixes_and_a_gyro_only_reading_reaches_it():
    # a straight run at 1 m/s with exact fixes at 10 Hz and a gyro reading its bias alone: the
    # bias is learnt, kept through a 6 s gap that re-initialises the pose (it belongs to the
    # sensor), and learnt standing still too (the slip is frozen below min_speed, the bias not; more
    # slowly: the heading's process noise lets the filter believe in a turn, which the fixes deny)
    from offset_tracking.field.tracking_core import EstimatorInputs

    est = Estimator(EstimatorParams(), 1.5, HYDRAULIC)
    bias = 0.002
    for k in range(1, 1001):  # 50 s of 0.05 s steps
        t = 0.05 * k
        est.speed(t, 1.0)
        est.command(t, 0.0)
        est.gyro(t, bias)
        est.encoder(t, 0.0)
        if k % 2 == 0 and not 30.0 < t < 36.0:
            est.fix(t - 0.05, t - 0.05, 0.0, 0.0)
        est.estimate(t)
        if abs(t - 30.0) < 1e-9:
            learnt = est.gyro_bias
    assert learnt == pytest.approx(bias, rel=0.1)
    assert est.gyro_bias == pytest.approx(bias, rel=0.1)  # after the gap and the re-initialisation
    still = Estimator(EstimatorParams(), 1.5, HYDRAULIC)
    for k in range(1, 1201):  # 60 s
        t = 0.05 * k
        still.speed(t, 0.0)
        still.gyro(t, bias)
        if k % 2 == 0:
            still.fix(t - 0.05, 0.0, 0.0, 0.0)
        still.estimate(t)
    assert still.gyro_bias == pytest.approx(bias, rel=0.1)
    # through the core: an Imu without orientation (NaN roll and pitch) still gives its yaw rate
    inputs = EstimatorInputs(Estimator(EstimatorParams(), 1.5, HYDRAULIC))
    seen = []
    inputs.estimator.gyro = lambda t, rate: seen.append(rate)
    inputs.attitude(1.0, math.nan, math.nan, 0.01)
    inputs.position(1.0, 0.0, 0.0)
    inputs.heading(1.0, 0.0)
    inputs.estimate(1.0)
    assert seen == [0.01]


def test_the_position_noise_default_is_the_drift_the_ground_patches_leave():
    # patch_drift against the plant's own patches: O's sideways drift v ε β_R integrated over a
    # run, its variance across realisations that of a random walk of patch_drift's intensity
    # (the exact integrated Gauss–Markov variance, 2 σ² ℓ_c β² (D − ℓ_c (1 − e^(−D/ℓ_c))))
    from offset_tracking.estimation import patch_drift
    from offset_tracking.plant.slip import GRAVITY, GroundPatches

    slip = SlipParams(ground="grass", slope=0.1, downhill=-1.5708, patch_sigma=0.1, patch_length=5.0)
    beta = slip.rear_gain * GRAVITY * math.sin(0.1)
    speed, step, distance = 2.0, 0.1, 150.0
    rng = np.random.default_rng(7)
    drifts = []
    for _ in range(300):
        patches, y = GroundPatches(slip, rng), 0.0
        for _ in range(int(distance / step)):
            eps = patches.advance(step) - 1.0
            y += step * eps * beta  # v ε β_R over step / v seconds
        drifts.append(y)
    exact = 2.0 * 0.1 ** 2 * 5.0 * beta ** 2 * (distance - 5.0 * (1.0 - math.exp(-distance / 5.0)))
    assert np.var(drifts) == pytest.approx(exact, rel=0.25)
    q = patch_drift(slip, speed)
    assert q ** 2 * distance / speed == pytest.approx(2.0 * 0.1 ** 2 * 5.0 * beta ** 2 * distance, rel=1e-12)
    # the scenario's estimator takes it from [slip] at the planned speed; no slope or no patches: the floor
    field = FIELD.estimator_params()
    assert field.process_position == pytest.approx(patch_drift(FIELD.slip, FIELD.simulation.speed)) and \
        field.process_position > 0.009
    flat = FIELD.with_changes(slip={**FIELD.slip.model_dump(), "slope": 0.0}).estimator_params()
    assert flat.process_position == 0.003 and EstimatorParams().for_plant().process_position == 0.003
    given = FIELD.with_changes(estimator={"process_position": 0.001}).estimator_params()
    assert given.process_position == 0.001


def test_the_prediction_made_with_the_estimate_is_the_one_predict_made(monkeypatch):
    """Once a law asks for the latest estimate's prediction over the dead time, the estimator
    makes it with each estimate (one compiled call for both, Predictor.run_pair); kept from
    doing so, every step's predict() propagates it as before: the same commands, poses and
    estimates to the bit, on the field plant with its fixes, their deferral and a crab start."""
    import offset_tracking.estimation.ekf as ekf

    sc = load_scenario("path1_rear_field_crab").with_changes(simulation={"max_time": 20.0, "seed": 2})
    runs, paired = [], []
    original, pair = ekf.Estimator.predict, Predictor.run_pair

    def predict(self, est, horizon):  # asked for, but never made with the estimate
        state = original(self, est, horizon)
        self._eager = False
        return state

    for eager in (True, False):
        if not eager:
            monkeypatch.setattr(ekf.Estimator, "predict", predict)
        monkeypatch.setattr(Predictor, "run_pair", lambda self, *a: paired.append(eager) or pair(self, *a))
        run = simulate(sc, sc.build_controller(sc.params_for("optimal_preview")))
        runs.append([np.asarray(run.log[k]) for k in ("steering_command", "x", "y")]
                    + [np.asarray(run.estimates[k]) for k in ("x", "heading", "covariance")])
        monkeypatch.undo()
    assert paired.count(True) > 0.9 * len(runs[0][0]) and False not in paired
    for a, b in zip(*runs):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("compiled", [True, False])
def test_a_pair_of_runs_is_the_two_runs(compiled, monkeypatch):
    """Predictor.run_pair: the now-state's run then the prediction's (from the first's end, or
    from a state of its own, each with its slip), the same bits as two calls of run()."""
    if not compiled:
        monkeypatch.setenv("OFFSET_TRACKING_NO_JIT", "1")
        from offset_tracking.estimation import kernels
        monkeypatch.setattr(kernels._KERNELS, "compiled", {})
    act = ActuatorParams(time_constant=0.12, dead_time=0.25, rate_limit=0.5, dead_band=0.002)
    p = Predictor(1.2, act)
    rng = np.random.default_rng(4)
    for i in range(30):
        p.command(0.05 * i, float(rng.uniform(-0.3, 0.3)))
    state, slip, slip2, terrain = (0.5, -0.2, 0.3, 0.01), (0.01, 0.1, -0.02, 0.05), (0.0, 0.1, 0.0, 0.05), (0.03, -0.05)
    for ahead in (None, (0.6, -0.1, 0.31, 0.02)):
        for s1, s2 in ((slip, slip2), (None, None)):
            now, pred = p.run_pair(state, 1.0, 1.05, s1, ahead, 1.2, 1.3, s2, 1.1, terrain)
            want_now = p.run(*state, 1.0, 1.05, 1.1, s1, terrain)
            want = p.run(*(want_now if ahead is None else ahead), 1.2, 1.3, 1.1, s2, terrain)
            assert tuple(now) == want_now and tuple(pred) == want


STEER = math.atan(1.5 / 10.0)  # the angle of the 10 m circle with L = 1.5 m


def _drive_split(split, schedule, outliers=(), late=None, steps=120, ask=lambda k: True, gyro_rate=20):
    """An estimator on a 10 m circle at about 0.5 m/s (the speed varies by 2 %) with noisy fixes
    (``schedule``: step → the times its fixes were taken), a gyro, an encoder and commands that
    vary; the fixes ``outliers`` ((step, taken)) 5 m off; ``late``: step → the time of an encoder
    reading that arrives in that step after its fix; the prediction over the dead time asked for
    in the steps ``ask`` says (twice every 9th). The fixes' updates split over two steps
    (``split``, what step() does) or the whole filter in the step a fix arrives. Returns each
    step's estimate, predictions and logged covariance (not in the step a refused fix arrives in:
    there the version before it is propagated with the lag judged at the fix's time, as for an
    accepted one), the final slip state, counters and covariance."""
    rng = np.random.default_rng(11)
    est = Estimator(EstimatorParams(), 1.5, HYDRAULIC)
    out = []
    for k in range(steps):
        t = round(0.05 * k, 9)
        est.speed(t, 0.5 + 0.01 * (k % 3))
        per_step = gyro_rate // 20
        for i in range(per_step):  # the gyro's readings over the last period
            est.gyro(round(t - 0.05 * (per_step - 1 - i) / per_step, 9), 0.05 + rng.normal(0.0, 0.002))
        est.encoder(t, STEER + rng.normal(0.0, 0.002))
        for taken in schedule.get(k, ()):
            heading = 0.05 * taken
            off = 5.0 if (k, taken) in outliers else 0.0
            est.fix(taken, 10.0 * math.sin(heading) + rng.normal(0.0, 0.01),
                    10.0 * (1.0 - math.cos(heading)) + rng.normal(0.0, 0.01) + off,
                    heading + rng.normal(0.0, 0.004), defer_update=split)
        if late and k in late:
            est.encoder(late[k], STEER + 0.01)
        e = est.estimate(t)
        if e is not None:
            row = [e.x, e.y, e.heading, e.steering, e.rear_offset, e.front_gain, e.version]
            if not any(step == k for step, _ in outliers):
                row.append(e.covariance().tolist())
            if ask(k):
                row.append(e.ahead())
            if k % 9 == 0:
                row.append(e.ahead())
            out.append(row)
        est.command(t, STEER + 0.02 * math.sin(k))
    slip = est.slip_state()
    return out, slip, (est.fixes_used, est.fixes_refused, est.gyro_refused), est.covariance().tolist()


_EVERY_OTHER = {k: [round(0.05 * (k - 2), 9)] for k in range(2, 120, 2)}


@pytest.mark.parametrize("case", ["every other step", "outliers", "a late encoder reading", "consecutive steps",
                                  "two in one step", "two before the first estimate", "every step",
                                  "not asked for every step", "a 200 Hz gyro over a long gap"])
def test_the_update_split_over_two_steps_gives_the_same_estimates(case):
    """step() leaves a fix's update to the next estimate where the estimate of the step it arrives
    in would not use it (``defer``), and filters it at once otherwise: every estimate, its
    predictions over the dead time, every logged covariance (of the estimate's version), the final
    state and the counters are those of the whole filter run in the step the fix arrives, to the
    bit: with outliers refused (and an encoder reading stamped before the fix arriving after
    it), fixes in consecutive steps, two in one step, two before the first estimate, one every
    step, and the prediction not asked for in some steps (or twice)."""
    schedule, outliers, late, ask = dict(_EVERY_OTHER), (), None, (lambda k: True)
    if case in ("outliers", "a late encoder reading"):
        outliers = ((40, 1.9), (80, 3.9))
        late = {40: 1.875} if case == "a late encoder reading" else None
    elif case == "consecutive steps":
        schedule[21] = [0.95]
    elif case == "two in one step":
        schedule[20] = [0.85, 0.9]
    elif case == "two before the first estimate":
        schedule[2] = [0.0, 0.025]
    elif case == "every step":
        schedule = {k: [round(0.05 * (k - 2), 9)] for k in range(2, 120)}
    elif case == "not asked for every step":
        ask = lambda k: k % 4 != 1  # noqa: E731 (skipped in steps that bring a fix to now)
    steps, rate = 120, 20
    if case == "a 200 Hz gyro over a long gap":  # 5.5 s of readings (1100) waiting for the fix after the gap
        schedule = {k: v for k, v in _EVERY_OTHER.items() if k <= 20 or k >= 118}
        schedule.update({k: [round(0.05 * (k - 10), 9)] for k in range(118, 150, 2)})
        steps, rate = 150, 200
    split = _drive_split(True, schedule, outliers, late, steps=steps, ask=ask, gyro_rate=rate)
    whole = _drive_split(False, schedule, outliers, late, steps=steps, ask=ask, gyro_rate=rate)
    assert len(split[0]) > 100
    assert split[2][1] == len(outliers)
    assert split == whole


def test_a_waiting_update_runs_before_what_needs_it():
    """A fix taken with its update left waiting: another fix, the covariance of the newest
    version, the slip state and the gyro's bias each run it first; an estimate in the step it
    arrived in does not (it is deferred) and the next one does."""
    est = Estimator(EstimatorParams(), 1.5, HYDRAULIC)
    for k in range(10):
        t = 0.05 * k
        est.speed(t, 1.0)
        if k % 2 == 0:
            assert est.fix(t, t, 0.0, 0.0, defer_update=True)
        est.estimate(t)
        est.command(t, 0.0)
    used = est.fixes_used
    assert est.fix(0.5, 0.5, 0.0, 0.0, defer_update=True) and est.fixes_used == used  # waits
    est.estimate(0.5)
    assert est.fixes_used == used and est._waiting is not None  # the deferred step: not yet
    est.estimate(0.55)
    assert est.fixes_used == used + 1 and est._waiting is None
    def next_fix(**kw):
        t = round(est._core_t + 0.1, 9)
        return est.fix(t, t, 0.0, 0.0, **kw)

    now = 0.6
    for ask in (lambda: est.covariance(), lambda: est.slip_state(), lambda: est.gyro_bias, next_fix):
        now = round(now + 0.2, 9)
        est.estimate(now)  # (deferred: the first estimate after the last fix's update)
        est.estimate(now + 0.05)  # the now-state on the core: a fix now waits
        assert next_fix(defer_update=True) and est._waiting is not None
        before = est.fixes_used
        ask()
        assert est._waiting is None and est.fixes_used == before + (2 if ask is next_fix else 1)
    # a fix whose step's estimate would use it at once (the now-state behind the core) does not wait
    assert next_fix(defer_update=True) and est._waiting is None


@pytest.mark.parametrize("arrives", [1100, 1101])
def test_a_waiting_update_has_the_gyro_readings_it_needs(arrives):
    """At a 200 Hz control rate, with the gyro read every step and a 4.95 s gap in the fixes, the
    gyro's list reaches its cap (1100 readings) about when the fix after the gap arrives: the
    readings its update needs are taken when it arrives, so a reading in the step its update waits
    for cannot push them out. The split and the whole filter in one step agree to the bit."""
    fixes = {0: 0.0, 20: 0.05, arrives: 5.0}

    def run(split):
        rng = np.random.default_rng(1)
        est = Estimator(EstimatorParams(gate=0.0), 1.5, HYDRAULIC)
        out = []
        for k in range(arrives + 10):
            t = round(0.005 * k, 9)
            fix = None
            if k in fixes:
                taken = fixes[k]
                fix = (taken, 10.0 * math.sin(0.05 * taken), 10.0 * (1.0 - math.cos(0.05 * taken)), 0.05 * taken)
            rate = 0.025 + rng.normal(0.0, 0.01)
            if split or fix is None:
                e = est.step(t, 0.5, STEER, fix, None, rate)
            else:
                est.speed(t, 0.5)
                est.gyro(t, rate)
                est.encoder(t, STEER)
                est.fix(*fix)
                e = est.estimate(t)
            if e is not None:
                out.append((e.x, e.y, e.heading, e.version))
            est.command(t, STEER)
        return out, est.gyro_bias, est.fixes_used, est.gyro_refused, est.covariance().tolist()

    split, whole = run(True), run(False)
    assert split[2] == 3
    assert split == whole


def test_the_prediction_made_with_the_estimate_when_not_asked_for_every_step(monkeypatch):
    """Made with each estimate, the prediction over the dead time is taken only by a predict()
    of that step: in a step that does not ask, the next one carries on from the last one asked
    for, and a second ask in a step propagates from the estimate, as predict() did (the speed
    varies from step to step, so a carry from a prediction not asked for would differ)."""
    import offset_tracking.estimation.ekf as ekf

    ask = lambda k: k % 4 != 1  # noqa: E731 (not in some of the steps that bring a fix to now)
    made = _drive_split(True, _EVERY_OTHER, ask=ask)
    original = ekf.Estimator.predict

    def predict(self, est, horizon):  # asked for, but never made with the estimate
        state = original(self, est, horizon)
        self._eager = False
        return state

    monkeypatch.setattr(ekf.Estimator, "predict", predict)
    assert made == _drive_split(True, _EVERY_OTHER, ask=ask)
