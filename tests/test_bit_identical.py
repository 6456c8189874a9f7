"""The faithful paper law, and the preview law with its curvature preview as its feed-forward
(``feedforward = "preview"``, its default parameters otherwise), reproduce the code before the
field-grade work (the paper law bit for bit, the preview law to 1e-12: below) (estimator, plant corrections, slip preview). The preview law's
default feed-forward is now the stable inversion's nominal (``"auto"``, docs/preview.md), which
moves its commands on purpose.

``data/path1_reference_logs.npz`` holds the logs (time, pose, encoder reading, command) of path 1
(rear and front implement, ideal plant) simulated by the code before that work: commit cf7a2f7 of
the flat layout wrote them, and the layered layout before the field grade (main at 047b04c)
simulates exactly the same logs. Replaying each law on those logs (the same observations the
simulator built) must give the logged commands bit for bit.

The faithful paper law is compared bit for bit on any machine (scalar arithmetic only). The
preview law's gains come from LAPACK (the Riccati equation's solution, the matrix exponential of
its model), whose last bits depend on the machine's BLAS and LAPACK kernels (the vector
instructions they pick at run time): on the machine that wrote the logs it retraced them bit for
bit; on an AVX2 machine without AVX-512 its commands differ from them by up to 4e-14 rad (the
poses by 3e-14 m) whatever the NumPy and SciPy versions tried (2.3.5 / 2.4.6 and 1.16.3 / 1.17.1).
So the preview law is held to 1e-12 (rad, m) and the paper law to the bit.

The plant has changed once since: the kinematics integrate the steering angle's mean over each
integration step, not its end value (``SteeringActuator.mean_wheel_angle``), so a new simulation
no longer retraces those logs. With the end-of-step angle put back, it must retrace them bit for
bit: nothing else moved the ideal plant's numbers.
"""

from pathlib import Path as FilePath

import numpy as np
import pytest

from offset_tracking.field.replay import replay
from offset_tracking.io.run import LoggedRun
from offset_tracking.plant.actuator import SteeringActuator
from offset_tracking.scenario import load_scenario
from offset_tracking.simulation import simulate

DATA = FilePath(__file__).parent / "data" / "path1_reference_logs.npz"
CASES = pytest.mark.parametrize("case", ["path1_rear", "path1_front"])
LAWS = pytest.mark.parametrize("law", ["optimal_predictive", "optimal_preview"])


def _params(sc, law: str):
    """The law's parameters as the reference logs had them (the preview law's feed-forward the
    curvature preview)."""
    params = sc.params_for(law)
    return params.model_copy(update={"feedforward": "preview"}) if law == "optimal_preview" else params


def _same(actual: np.ndarray, reference: np.ndarray, law: str, what: str = "") -> None:
    """Bit for bit for the paper law; within 1e-12 for the preview law (its LAPACK-computed gains'
    last bits are the machine's, module docstring)."""
    if law == "optimal_predictive":
        np.testing.assert_array_equal(actual, reference, err_msg=what)
    else:
        np.testing.assert_allclose(actual, reference, rtol=0.0, atol=1e-12, err_msg=what)


def _reference(case: str, law: str) -> dict[str, np.ndarray]:
    ref = np.load(DATA)
    key = f"{case}/{law}/"
    return {name[len(key):]: ref[name] for name in ref.files if name.startswith(key)}


@CASES
@LAWS
def test_law_reproduces_the_reference_commands_bit_for_bit(case, law):
    ref = _reference(case, law)
    run = LoggedRun(ref["t"], ref["x"], ref["y"], ref["heading"], steering=ref["steering_measured"],
                    speed=np.ones_like(ref["t"]), steering_command=ref["steering_command"])
    sc = load_scenario(case)
    result = replay(run, sc.build_path(), sc.implement, sc.build_controller(_params(sc, law)))
    _same(result.log["steering_command"], ref["steering_command"], law)


@CASES
@LAWS
def test_with_the_end_of_step_angle_the_simulation_retraces_the_reference_logs_bit_for_bit(case, law, monkeypatch):
    ref = _reference(case, law)
    sc = load_scenario(case)
    moved = simulate(sc, _params(sc, law)).log
    assert not np.array_equal(moved["x"], ref["x"])  # the mean over the step moves the run (once)
    monkeypatch.setattr(SteeringActuator, "mean_wheel_angle", SteeringActuator.wheel_angle)
    log = simulate(sc, _params(sc, law)).log
    for column in ("t", "x", "y", "heading", "steering_measured", "steering_command"):
        _same(log[column], ref[column], law, column)
