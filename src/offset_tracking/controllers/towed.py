"""Laws for a towed implement (:mod:`offset_tracking.plant.towed`): steer the tractor so that the
implement's working point P, pulled on a drawbar, follows the path ("passive implement guidance").

``towed_path_shift`` (the practitioner's baseline; builds on the chained-form rear-axle law of
:mod:`.lateral_servoing`)
    The tractor's rear axle follows the path offset by the implement's steady-turning offset at
    the curvature under it, y_d = :func:`~offset_tracking.plant.towed.steady_offset` (c(s)): on a
    circle long enough for the implement to settle P is on the path; at every change of curvature
    the implement, which lags the tractor by about d + |h_x| metres, cuts the corner or swings out.

``towed_preview`` (this project's; builds on :mod:`.preview`)
    The LQ optimal preview law of :mod:`.preview` on the tractor–implement model linearised along
    the path, in distance (step h = v T; θ̃_2 the implement's heading error, ψ = θ̃ − θ̃_2 the hitch
    angle)::

        y' = θ̃,   θ̃' = δ/L − c,   θ̃_2' = (θ̃ − θ̃_2)/d + h_x δ/(L d) − c,   δ' = (u − δ)/(v τ)
        e_I ≈ y + h_x θ̃ + (w_x − d) θ̃_2 + (h_y + w_y) − Δ(s),

    Δ the bend of the path over the in-line lever ℓ = h_x − d + w_x (the implement's I_s); the
    hitch equation is the off-axle one, θ̇_2 = [v sin ψ + ω h_x cos ψ]/d, to first order. The state
    is (y, θ̃, θ̃_2, δ, u_prev), the input the command's change; the preview over the path's
    curvature and the offset-free output correction are those of :mod:`.preview`.

    On a tight arc the tractor runs far outside the path (0.8 m on the U-turn's R 5 m with a 3 m
    drawbar) and the hitch angle is large (0.6 rad): the linear model's steady state is then wrong
    by centimetres (α = 1 − c y, sin ψ ≠ ψ), which the output correction alone does not remove.
    With ``steady_map`` the measured state is shifted by the exact steady state of the mean
    curvature under the train (from O back to the working point, nine samples) minus the linear
    model's (:func:`steady_state_shift`), so that the exact steady turn is the linear model's
    equilibrium; the feedback and the preview act on the deviations. It needs the
    hitch angle (``Observation.hitch_angle``): without a measurement the step holds the last
    command (``invalid_input``).

    **The feed-forward** (``feedforward``, as the mounted law's, :mod:`.preview`): by default
    (``"auto"``) the law regulates about the train's nominal motion, the stable inversion of the
    working point's zero dynamics through both bodies (:mod:`.inversion`: the implement's heading
    from the working point's path, the hitch's curve from it, the tractor from the hitch's curve),
    x̃ = (y − y*, θ̃ − θ̃*, θ̃_2 − θ̃_2*, δ − δ*, u_prev − u*), with the nominal's command changes
    previewed (:func:`towed_nominal_gains`) instead of the curvature and the steady-state map. On a
    path where that nominal leaves the steering limit or has a steering step (at a curvature step
    the implement's yaw rate follows the curvature at once, and the hitch, d from its axle, would
    need a steering step) it previews the curvature as above.

    **Field grade** (as the mounted law's, :mod:`.preview`; ``docs/field.md``), on whenever the
    observation carries a state estimate (:class:`~offset_tracking.estimation.Estimate`), the
    implement has no side-shift and ``field_grade`` is true (the default); without an estimate
    the law above is unchanged, bit for bit:

    - it acts on the state predicted over the dead time: the tractor's pose and steering from
      :meth:`Estimate.ahead` (``delay_compensation = "off"``: the estimate as it is), the hitch
      angle as measured, carried over the dead time by the off-axle hitch kinematics
      (:func:`~offset_tracking.plant.towed.hitch_rate`, the tractor's yaw rate of the prediction,
      its estimated rear sideslip), and the tractor's and the working point's foot points found
      near the current ones (:func:`~offset_tracking.controllers.observation.local_projection`);
    - it previews the estimated slip along the path as a known disturbance (``slip_preview``):
      β_R, β_F = b + k a at each preview sample (a the lateral acceleration of the slip model at
      the path's heading and curvature there), entering the towed model as::

          y' = θ̃ + β_R,   θ̃' = δ/L − c + (β_F − β_R)/L,
          θ̃_2' = (θ̃ − θ̃_2 + β_R)/d + h_x (δ + β_F − β_R)/(L d) − c

      (the hitch moves with O's velocity direction θ + β_R, the implement's wheels do not slip),
      with gains from the same LQ problem (:func:`towed_slip_gains`); the window sums are
      precomputed along the path as the mounted law's. On a cross slope the steady crab is then
      the model's equilibrium and the working point is not left downhill.

    **With exact measurements** (the simulator's ideal sensors: :meth:`TowedPreview.prepare` is told
    so, :meth:`~offset_tracking.scenario.Scenario.measurements_exact`, as the NMPC is) and an
    actuator without dead time, the law without an estimate is designed for them, in two ways (both
    measured in docs/implements.md). The design is off on real measurements, with a dead time (which
    its plan does not model), from the first observation that carries an estimate (the field grade
    keeps its own), and where its ρ would be ``rate_weight`` anyway:

    - ρ is ``rate_weight`` × ``exact_rate_scale`` (0.3), raised per path and speed until the
      linear loop's plan along the path (:func:`plan_rate_demand`: the model driven by the path's
      curvature through the law's own preview) asks no more than 95 % (:data:`PLAN_SHARE`) of the
      rate limit and of the steering limit (the plan's command plus the steady-state map's
      steering); an LQ design is optimal only where those limits do not bind, and past them the
      clipped loop loses the path (the S-bends at 2 m/s with ρ = 0.3: lost; the design takes
      ρ = 2.5 there, and 0.41 at 1 m/s). On a path about the nominal the floor, whose nominal
      changes do not depend on ρ. On real measurements ρ = 30 keeps the fixes' noise and the dead
      time out of the steering.
    - the path enters the model as the exact zero-order hold of its curvature: each cell's mean
      (:meth:`~.preview.OptimalPreview._curvature_grid`) and the bend over the lever summed over
      the cells (:func:`~.preview._bend_cell_weights`). The node samples with hat weights put a
      curvature step on a node half a cell early, an error of Δc (|ℓ| − w) h / 2 in the model's
      e_I while the step lies on the train (w its distance behind O), which the low ρ turns into
      centimetres. On real measurements the law keeps the node samples: the field design
      (ρ = 30 with the dead time) was measured with that half cell of lead, and with the cell
      means its S-bends peaks rose 0.041 → 0.046 m (flat) and 0.044 → 0.050 m (slope), 20 seeds.

    On real measurements the rate weight is the towed law's ``rate_weight`` as it is (tuned with
    the field plant's dead time; the mounted law's scaling to the actuator's rate limit is not applied);
    ``crab_weight`` and the mounted law's precise design (``precise_rate_scale``,
    ``precise_band``, ``precise_ramp``) are not used: the towed field grade is one design.

Without a towed implement (``implement.towed`` None) ``towed_path_shift`` is ``lateral_servoing``
and ``towed_preview`` is ``optimal_preview``: each falls back to the mounted implement's law.
"""

from __future__ import annotations

import contextlib
import functools
import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field
from scipy.linalg import expm

from ..plant.slip import GRAVITY
from ..plant.towed import TowedParams, hitch_rate, steady_offset, steady_turning, towed_points
from ..plant.vehicle import steady_turning_offset
from .base import Observation, Status
from .lateral_servoing import LateralServoingParams, RearAxle
from .observation import local_projection
from .preview import (OptimalPreview, PreviewParams, disturbance_preview_gains, fold_curvature_gains, least_passing,
                      lever_curvature, lever_mean,
                      lq_preview, steady_map_enabled)

__all__ = ["TowedPathShiftParams", "TowedPathShift", "TowedPreviewParams", "TowedPreview", "towed_preview_gains",
           "towed_slip_gains", "steady_state_shift"]


class TowedPathShiftParams(LateralServoingParams):
    """Parameters of the path-shift baseline for a towed implement."""

    tuning_ranges: ClassVar[dict[str, tuple[float, float]]] = {"lateral_gain": (0.1, 3.0)}
    law: Literal["towed_path_shift"] = "towed_path_shift"


class TowedPathShift(RearAxle):
    """The tractor follows the path offset by the towed implement's steady-turning offset
    (see the module docstring)."""

    name = "towed_path_shift"
    params_type = TowedPathShiftParams

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._last_offset: float | None = None

    def reset(self) -> None:
        """Forget the held command and the last steady offset."""
        super().reset()
        self._last_offset = None

    def _desired_offset(self, curvature: float) -> tuple[float, str]:
        towed = self.implement.towed
        if towed is None:
            y_d, clipped = steady_turning_offset(curvature, self.implement, self.params.singularity_margin)
            return y_d, ("|c I_s| ≥ 1 − margin: no steady-turning offset, clipped" if clipped else "")
        try:
            y_d = steady_offset(curvature, towed)
        except ValueError as exc:
            held = self._last_offset if self._last_offset is not None else steady_offset(0.0, towed)
            return held, f"no steady turn for the implement ({exc}): last offset held"
        self._last_offset = y_d
        return y_d, ""


class TowedPreviewParams(PreviewParams):
    """Parameters of the optimal preview law on the tractor–implement model."""

    tuning_ranges: ClassVar[dict[str, tuple[float, float]]] = {"rate_weight": (1.0, 300.0), "preview": (1.0, 15.0)}
    law: Literal["towed_preview"] = "towed_preview"
    rate_weight: float = Field(30.0, gt=0.0, le=1e4, description="ρ (m²/rad²): weight of Δu² against e_I² (more than "
                                                                "the mounted law's: the train amplifies a late steering)")
    crab_weight: float = Field(0.0, ge=0.0, le=1e3, description="the mounted law's (θ̃ + β_R)² weight, for the "
                                                            "mounted fallback only (the towed field grade does not "
                                                            "use it)")
    steady_map: Literal["auto", "on", "off"] | bool = Field(
        "auto", description="shift the state by the exact minus the linear steady state of the mean curvature under "
                          "the train (no steady error on a tight arc); auto: on with a towed implement, the mounted "
                          "law's rule without one")
    field_grade: bool = Field(True, description="with an estimator: act on the state predicted over the dead time "
                                                "and preview the estimated slip (false: the law on the observation "
                                                "as it is)")
    exact_rate_scale: float = Field(0.01, gt=0.0, le=1.0, description="with exact measurements (the simulator's "
                                                                     "ideal sensors): rate_weight's factor, raised "
                                                                     "per path and speed until the linear loop's "
                                                                     "plan keeps within the rate limit (1: "
                                                                     "rate_weight as on the field)")

    def exact_rate_floor(self) -> float:
        """ρ's floor with exact measurements: ``rate_weight`` × ``exact_rate_scale``."""
        return self.rate_weight * self.exact_rate_scale


def steady_state_shift(curvature: float, wheelbase: float, towed: TowedParams) -> tuple[float, float, float]:
    """(Δy, Δθ̃_2, Δδ): the exact steady state of a circle of curvature ``curvature`` with the
    working point on it (:func:`~offset_tracking.plant.towed.steady_offset`, the tractor's steering
    arctan(L / R_0), the implement's heading error −ψ) minus the linear model's (y = −(h_y + w_y)
    + c ℓ²/2 − (w_x − d) c (h_x − d), θ̃_2 = c (h_x − d), δ = L c); zero where the circle is too
    tight for a steady state.

    Parameters
    ----------
    curvature : float
        c (1/m, left-positive).
    wheelbase : float
        L (m).
    towed : TowedParams
        The implement.

    Returns
    -------
    tuple of float
        Δy (m), Δθ̃_2 (rad), Δδ (rad).
    """
    c = curvature
    if abs(c) < 1e-9:
        return 0.0, 0.0, 0.0
    hx, d, wx = towed.hitch_longitudinal, towed.drawbar, towed.working_longitudinal
    lever = hx - d + wx
    y_lin = -(towed.hitch_lateral + towed.working_lateral) + c * lever * lever / 2.0 - (wx - d) * c * (hx - d)
    try:
        y_ss = steady_offset(c, towed)
        r0 = 1.0 / abs(c) - math.copysign(1.0, c) * y_ss
        psi = steady_turning(r0, towed, "left" if c > 0 else "right")["hitch_angle"]
    except ValueError:
        return 0.0, 0.0, 0.0
    delta = math.copysign(math.atan(wheelbase / r0), c)
    return y_ss - y_lin, -psi - c * (hx - d), delta - wheelbase * c


def _towed_model(wheelbase: float, towed: TowedParams, speed: float, tau: float, step: float):
    """(A, B, E, C) of the discrete tractor–implement model in distance (module docstring)."""
    tau_s = max(speed * tau, 1e-3)
    d, hx = towed.drawbar, towed.hitch_longitudinal
    Ac = np.array([[0.0, 1.0, 0.0, 0.0],
                   [0.0, 0.0, 0.0, 1.0 / wheelbase],
                   [0.0, 1.0 / d, -1.0 / d, hx / (wheelbase * d)],
                   [0.0, 0.0, 0.0, -1.0 / tau_s]])
    Bc = np.array([0.0, 0.0, 0.0, 1.0 / tau_s])
    Ec = np.array([0.0, -1.0, -1.0, 0.0])
    M = np.zeros((6, 6))
    M[:4, :4] = Ac
    M[:4, 4] = Bc
    M[:4, 5] = Ec
    Phi = expm(M * step)
    A = np.zeros((5, 5))
    A[:4, :4] = Phi[:4, :4]
    A[:4, 4] = Phi[:4, 4]
    A[4, 4] = 1.0
    B = np.append(Phi[:4, 4], 1.0)
    E = np.append(Phi[:4, 5], 0.0)
    C = np.array([1.0, hx, towed.working_longitudinal - d, 0.0, 0.0])
    return A, B, E, C


def _towed_lq_problem(wheelbase: float, towed: TowedParams, speed: float, tau: float, step: float,
                      heading_weight: float):
    """(A, B, E, C, Q): the towed model over one step and the LQ state weight (e_I² and θ̃²)."""
    A, B, E, C = _towed_model(wheelbase, towed, speed, tau, step)
    Q = np.outer(C, C) + heading_weight * np.diag([0.0, 1.0, 0.0, 0.0, 0.0]) + 1e-9 * np.eye(5)
    return A, B, E, C, Q


@functools.lru_cache(maxsize=64)
def towed_preview_gains(wheelbase: float, towed: TowedParams, speed: float, tau: float, step: float, preview: float,
                        rate_weight: float, heading_weight: float, use_curvature: bool, cells: bool = False):
    """Cached gains of :class:`TowedPreview`: (K over (y, θ̃, θ̃_2, δ, u_prev), n0, curvature gains
    g over c(s + (n0 + n) h), constant term, Σ f_r).

    Parameters
    ----------
    wheelbase : float
        L (m).
    towed : TowedParams
        The implement.
    speed : float
        v (m/s).
    tau : float
        The steering lag τ (s).
    step : float
        h = v T (m).
    preview : float
        m of preview.
    rate_weight, heading_weight : float
        ρ and the weight of θ̃².
    use_curvature : bool
        False: no curvature feed-forward.
    cells : bool, default False
        The bend over the cells' mean curvatures (:func:`~.preview._bend_cell_weights`) instead of
        the node samples' (:func:`~.preview._bend_weights`).

    Returns
    -------
    tuple
        (K, n0, g, const, Σ f_r).
    """
    A, B, E, C, Q = _towed_lq_problem(wheelbase, towed, speed, tau, step, heading_weight)
    K, f_w, f_r, _ = lq_preview(A, B, E, C, Q, rate_weight, int(round(preview / step)))
    i_s, i_y = towed.straight_equivalent
    n0, g, const, f_r_sum = fold_curvature_gains(f_w, f_r, i_s, i_y, step, use_curvature, cells)
    return K, n0, g, const, f_r_sum


def _towed_disturbance(wheelbase: float, towed: TowedParams, speed: float, tau: float, step: float,
                       vector: np.ndarray) -> np.ndarray:
    """The zero-order-hold discretisation over ``step`` of a constant disturbance entering the
    continuous towed model (y, θ̃, θ̃_2, δ) as x' = … + ``vector`` w: E_w over (y, θ̃, θ̃_2, δ, u_prev)."""
    tau_s = max(speed * tau, 1e-3)
    d, hx = towed.drawbar, towed.hitch_longitudinal
    M = np.zeros((5, 5))
    M[:4, :4] = [[0.0, 1.0, 0.0, 0.0],
                 [0.0, 0.0, 0.0, 1.0 / wheelbase],
                 [0.0, 1.0 / d, -1.0 / d, hx / (wheelbase * d)],
                 [0.0, 0.0, 0.0, -1.0 / tau_s]]
    M[:4, 4] = vector
    return np.append(expm(M * step)[:4, 4], 0.0)


@functools.lru_cache(maxsize=64)
def towed_slip_gains(wheelbase: float, towed: TowedParams, speed: float, tau: float, step: float, preview: float,
                     rate_weight: float, heading_weight: float) -> tuple[np.ndarray, np.ndarray]:
    """Preview gains of the tractor's sideslip in the towed model (the LQ problem of
    :func:`towed_preview_gains`): (f_R, f_F) over the samples s + i h, i = 0..n, of β_R and β_F,
    which enter the continuous model (y, θ̃, θ̃_2, δ) as (1, −1/L, 1/d − h_x/(L d), 0) β_R and
    (0, 1/L, h_x/(L d), 0) β_F (module docstring). Beyond the window they are held at their last
    value (the tails of the sums on the last gains). The feed-forward is
    Δu = … − Σ_i (f_R,i β_R,i + f_F,i β_F,i).

    Parameters
    ----------
    wheelbase : float
        L (m).
    towed : TowedParams
        The implement.
    speed : float
        v (m/s).
    tau : float
        The steering lag τ (s).
    step : float
        h = v T (m).
    preview : float
        m of preview.
    rate_weight, heading_weight : float
        ρ and the weight of θ̃² (as :func:`towed_preview_gains`).

    Returns
    -------
    tuple of numpy.ndarray
        f_R, f_F (n + 1 gains each, rad per rad).
    """
    A, B, E, C, Q = _towed_lq_problem(wheelbase, towed, speed, tau, step, heading_weight)
    n_prev = int(round(preview / step))
    K, _, _, P = lq_preview(A, B, E, C, Q, rate_weight, n_prev)
    d, hx, L = towed.drawbar, towed.hitch_longitudinal, wheelbase
    f_r, f_f = (disturbance_preview_gains(A, B, K, P, rate_weight,
                                          _towed_disturbance(wheelbase, towed, speed, tau, step, vector), n_prev)
                for vector in (np.array([1.0, -1.0 / L, 1.0 / d - hx / (L * d), 0.0]),
                               np.array([0.0, 1.0 / L, hx / (L * d), 0.0])))
    return f_r, f_f


@functools.lru_cache(maxsize=64)
def towed_nominal_gains(wheelbase: float, towed: TowedParams, speed: float, tau: float, step: float, preview: float,
                        rate_weight: float, heading_weight: float) -> np.ndarray:
    """Preview gains of the nominal command's changes in the towed model (where the law regulates
    about the train's nominal; as the mounted law's
    :func:`~offset_tracking.controllers.preview.nominal_gains`)."""
    A, B, E, C, Q = _towed_lq_problem(wheelbase, towed, speed, tau, step, heading_weight)
    n_prev = int(round(preview / step))
    K, _, _, P = lq_preview(A, B, E, C, Q, rate_weight, n_prev)
    return disturbance_preview_gains(A, B, K, P, rate_weight, -B, n_prev, tail=False)


#: The share of the rate limit and of the steering limit that the linear plan of the
#: exact-measurement design may use (:meth:`TowedPreview.rate_weight_for`): the plan is linear,
#: the run is not. Measured: with the whole limits (1) the S-bends with the hitch 0.3 m to either
#: side lose the path (the plan used 0.591 of the 0.6 rad, the run reached it); with 0.95 every
#: variant tried ends (docs/implements.md).
PLAN_SHARE = 0.95


def plan_rate_demand(K: np.ndarray, n0: int, g: np.ndarray, const: float, A: np.ndarray, B: np.ndarray,
                     E: np.ndarray, curvature: np.ndarray, steering_offset: np.ndarray | None = None
                     ) -> tuple[float, float]:
    """What the linear towed loop asks along a path: the model (:func:`_towed_model`) from rest,
    driven by ``curvature`` (the path's samples every h, as the law's curvature grid),
    Δu = −K x − Σ_k g_k c(s + (n0 + k) h) − const (the law's curvature preview); the steps with
    a full preview window. Returns (the largest |Δu| in rad per step, the largest |u| in rad),
    u the command plus ``steering_offset`` at its sample (the exact minus the linear steady
    steering that the steady-state map adds; none: 0)."""
    m = len(g)
    if len(curvature) < m + abs(n0) + 1:
        return 0.0, 0.0
    window = np.correlate(curvature, g, "valid")  # window[j] = Σ_k g_k c[j + k]
    first, last = max(0, -n0), len(curvature) - m - n0
    x = np.zeros(len(B))
    peak = steer = 0.0
    for k in range(first, last + 1):
        du = -float(K @ x) - window[k + n0] - const
        peak = max(peak, abs(du))
        x = A @ x + B * du + E * curvature[k]
        steer = max(steer, abs(x[4] + (steering_offset[k] if steering_offset is not None else 0.0)))
    return peak, steer


class TowedPreview(OptimalPreview):
    """Optimal preview control of a towed implement's working point (see the module docstring)."""

    name = "towed_preview"
    params_type = TowedPreviewParams

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._towed_field_gains = None  # (speed, the field grade's gains at it)
        self._exact = False  # whether the measurements are exact (prepare)
        self._exact_weights: dict = {}  # (id(path), model speed) → (path, ρ of the exact-measurement design)

    def _cell_means(self) -> bool:
        """The exact-measurement design is on (:meth:`_design_exact`): the exact zero-order hold of
        the path (module docstring)."""
        return self._exact

    def _design_exact(self, on: bool) -> None:
        """Turn the exact-measurement design on or off, and forget what was built for the other
        (the curvature grid, the bend weights, the tables, the gains and the designs of ρ)."""
        if on != self._exact:
            self._exact = on
            self._bend_step = self._grid_key = None  # the quadrature follows (_cell_means)
            self._model_speed_last = (None, None)
            self._tables.clear()
            self._towed_field_gains = None
            self._exact_weights.clear()

    def prepare(self, path, speed: float, exact: bool = False) -> None:
        """As the mounted law's, and the exact-measurement design (module docstring): on with a
        towed implement, ``exact`` measurements and no dead time in the actuator's model, kept for
        the run, with ρ designed for ``path`` at ``speed`` (:meth:`rate_weight_for`); off again if
        that ρ is ``rate_weight`` (the design would keep nothing but the cell means, which the slow
        design does not gain from), and at the first observation that carries a state estimate
        (the field grade keeps its own design)."""
        on = exact and self.implement.towed is not None and self.actuator.dead_time == 0.0
        self._design_exact(on)
        super().prepare(path, speed, exact)
        if on and path is not None and self.rate_weight_for(speed, path) >= self.params.rate_weight:
            self._design_exact(False)
        if self.implement.towed is not None and self._towed_field_grade(not exact, path):  # its first step, built now
            with contextlib.suppress(np.linalg.LinAlgError):  # (the step says so)
                _, _, g, _, _, slip, step = self._towed_field_design(speed)
                self._field_tables(path, step, g, slip)
                if self._inversion_on(path):
                    self._nominal_feedforward(path, 0.0, speed, self.params.rate_weight, self.params.heading_weight)

    def rate_weight_for(self, speed: float, path) -> float:
        """ρ of the law without an estimate (module docstring): ``rate_weight`` on real
        measurements (and when :meth:`prepare` was not told they are exact); with exact ones the
        least ρ in [``rate_weight`` × ``exact_rate_scale``, ``rate_weight``] whose linear loop asks
        no more than :data:`PLAN_SHARE` of the rate limit and of the steering limit (with the
        steady-state map's steering) along ``path`` at ``speed`` (:func:`plan_rate_demand` on
        :meth:`plan_inputs`; :func:`~.preview.least_passing`), ``rate_weight`` if none does. On a
        path that regulates about the nominal (``feedforward``) the floor: the nominal's own
        command changes do not depend on ρ, and the deviations from it are nil."""
        p = self.params
        if not self._exact or path is None or p.exact_rate_scale >= 1.0:
            return p.rate_weight
        # (a speed not prepared for is designed here, in the step: a bisection of some 40 ms)
        v, step = self.model_speed(speed)
        key = (id(path), v)
        held = self._exact_weights.get(key)
        if held is not None and held[0] is path:
            return held[1]
        if self._inversion_on(path):
            rho = p.exact_rate_floor()
        else:
            towed, L, tau = self.implement.towed, self.geometry.wheelbase, self.actuator.time_constant
            model = self.plan_inputs(path, speed)
            max_du = PLAN_SHARE * (self.actuator.rate_limit * self.control_period)
            max_u = PLAN_SHARE * self.geometry.steering_limit

            def fits(rho: float) -> bool:
                K, n0, g, _, _ = towed_preview_gains(L, towed, v, tau, step, p.preview, rho, p.heading_weight,
                                                     p.use_curvature, True)
                # from the loop's equilibrium with the constant term (the working point's lateral
                # offset, at which a run starts): the linear loop's response to the curvature alone
                du, steer = plan_rate_demand(K, n0, g, 0.0, *model)
                return du <= max_du and steer <= max_u

            rho = least_passing(p.exact_rate_floor(), p.rate_weight, fits)
        if len(self._exact_weights) >= 8:
            self._exact_weights.clear()
        self._exact_weights[key] = (path, rho)
        return rho

    def plan_inputs(self, path, speed: float) -> tuple:
        """What :func:`plan_rate_demand` takes besides the gains, for ``path`` at ``speed``: the
        model's A, B, E (:func:`_towed_model`), the curvature grid (:meth:`_curvature_grid`) and the
        steering the steady-state map adds at each of its samples (the exact minus the linear steady
        steering of the mean curvature under the train, :func:`~.preview.lever_mean`; None with the
        map off)."""
        towed, L = self.implement.towed, self.geometry.wheelbase
        v, step = self.model_speed(speed)
        A, B, E, _ = _towed_model(L, towed, v, self.actuator.time_constant, step)
        start, curvature = self._curvature_grid(path, step)
        offset = None
        if steady_map_enabled(self.params.steady_map, True):
            s = start + step * np.arange(len(curvature))
            mean = lever_mean(lambda d: np.interp(s + d, s, curvature), towed.straight_equivalent[0])
            offset = np.array([steady_state_shift(float(c), L, towed)[2] for c in mean])
        return A, B, E, curvature, offset

    def _steer(self, obs: Observation) -> tuple[float, Status, str]:
        towed = self.implement.towed
        if towed is None:
            return super()._steer(obs)
        if not math.isfinite(obs.hitch_angle):
            return self._last, Status.INVALID_INPUT, f"hitch angle {obs.hitch_angle}: not measured, holding"
        if obs.estimate is not None and self._exact:  # the field grade keeps its own design
            self._design_exact(False)
        if self._towed_field_grade(obs.estimate is not None, obs.path):
            return self._steer_towed_field(obs)
        p = self.params
        try:
            rho = self.rate_weight_for(obs.speed, obs.path)
            speed, step = self.model_speed(obs.speed)  # and the bend weights of the in-line lever
            K, n0, g, const, f_r_sum = towed_preview_gains(self.geometry.wheelbase, towed, speed,
                                                           self.actuator.time_constant, step, p.preview,
                                                           rho, p.heading_weight, p.use_curvature,
                                                           self._cell_means())
        except np.linalg.LinAlgError as exc:
            return self._last, Status.INVALID_INPUT, f"no LQ solution at {obs.speed} m/s ({exc}): holding"
        y, th, d, u = obs.lateral_error, obs.heading_error, obs.steering_measured, self._last
        th2 = (th - obs.hitch_angle + math.pi) % (2.0 * math.pi) - math.pi
        if obs.path is not None and self._inversion_on(obs.path):
            ff = self._nominal_feedforward(obs.path, obs.s, obs.speed, rho, p.heading_weight)
            return self._rate_limited(self._towed_nominal_du(K, f_r_sum, (y, th, th2, d, u), obs.path, obs.s,
                                                             obs.path.pose(obs.s)[2], obs.speed, step, ff,
                                                             obs.implement_error))
        if steady_map_enabled(p.steady_map, True):  # the exact steady state onto the linear model's
            c_train = lever_curvature(obs, 0.0, towed.straight_equivalent[0])  # O to the working point
            dy, dth2, dd = steady_state_shift(c_train, self.geometry.wheelbase, towed)
            y, th2, d, u = y - dy, th2 - dth2, d - dd, u - dd
        du = -_towed_feedback(K, y, th, th2, d, u) - const
        if p.use_curvature:
            du -= self._weighted_curvature(obs, step, n0, g)
        if p.output_correction:
            bend = self._bend(obs, step)
            model = (y + towed.hitch_longitudinal * th + (towed.working_longitudinal - towed.drawbar) * th2
                     + towed.hitch_lateral + towed.working_lateral - bend)
            du -= f_r_sum * (model - obs.implement_error)
        return self._rate_limited(du)

    def _predicted_train(self, obs: Observation) -> tuple[float, float, float, float, float]:
        """(X, Y, θ, δ, ψ) when the command computed now reaches the wheels: the tractor from the
        estimator (:meth:`_predicted_state`), the measured hitch angle carried over the dead time
        by the hitch kinematics (midpoint steps of at most 0.05 s, the tractor turning at the
        prediction's mean yaw rate with its estimated rear sideslip)."""
        est, towed = obs.estimate, self.implement.towed
        x, y_w, heading, d = self._predicted_state(obs)
        horizon = est.dead_time if self.params.delay_compensation == "auto" else 0.0
        psi = obs.hitch_angle
        if horizon > 0.0:
            turn = math.remainder(heading - est.heading, math.tau)
            omega = turn / horizon
            v = est.speed
            beta_r = est.sideslip(est.heading, omega / v if abs(v) > 1e-6 else 0.0)[0]
            n = max(1, int(math.ceil(horizon / 0.05)))
            h = horizon / n
            th, th2 = est.heading, est.heading - psi
            for _ in range(n):
                mid = th2 + 0.5 * h * hitch_rate(th, th2, v, omega, towed, beta_r)
                th2 += h * hitch_rate(th + 0.5 * h * omega, mid, v, omega, towed, beta_r)
                th += h * omega
            psi = math.remainder(heading - th2, math.tau)
        return x, y_w, heading, d, psi

    def _towed_field_grade(self, estimated: bool, path) -> bool:
        """Whether a towed implement's step takes the field grade: ``field_grade``, a state
        estimate (``estimated``), a path and no side-shift."""
        return self.params.field_grade and estimated and path is not None and self.implement.side_shift is None

    def _towed_field_design(self, speed: float) -> tuple:
        """The field grade's gains at ``speed`` (the last speed's kept): (K, n0, g, const,
        f_r_sum, the slip gains, step); raises numpy.linalg.LinAlgError without an LQ solution."""
        cached = self._towed_field_gains
        if cached is not None and cached[0] == speed:
            return cached[1]
        towed, p = self.implement.towed, self.params
        v, step = self.model_speed(speed)  # and the bend weights of the in-line lever
        K, n0, g, const, f_r_sum = towed_preview_gains(self.geometry.wheelbase, towed, v, self.actuator.time_constant,
                                                       step, p.preview, p.rate_weight, p.heading_weight,
                                                       p.use_curvature, self._cell_means())
        slip = towed_slip_gains(self.geometry.wheelbase, towed, v, self.actuator.time_constant, step, p.preview,
                                p.rate_weight, p.heading_weight)
        design = (K, n0, g, const, f_r_sum, slip, step)
        self._towed_field_gains = (speed, design)
        return design

    def _steer_towed_field(self, obs: Observation) -> tuple[float, Status, str]:
        """The field grade (module docstring): the towed law on the state predicted over the dead
        time, the estimated slip previewed along the path."""
        towed, p, est, path = self.implement.towed, self.params, obs.estimate, obs.path
        try:
            K, n0, g, const, f_r_sum, slip, step = self._towed_field_design(obs.speed)
        except np.linalg.LinAlgError as exc:
            return self._last, Status.INVALID_INPUT, f"no LQ solution at {obs.speed} m/s ({exc}): holding"
        if not self._primed:  # the command in force when the law takes over (a moving start)
            self._primed = True
            if math.isfinite(est.last_command):
                self._last = min(max(est.last_command, -self.geometry.steering_limit), self.geometry.steering_limit)
        x, y_w, heading, d, psi = self._predicted_train(obs)
        th_now = obs.heading - obs.heading_error
        ahead = (x - obs.position_x) * math.cos(th_now) + (y_w - obs.position_y) * math.sin(th_now)
        s_o, y, th_path, _ = local_projection(path, x, y_w, obs.s + ahead)
        th = math.remainder(heading - th_path, math.tau)
        th2 = math.remainder(th - psi, math.tau)
        pose = _Pose(x, y_w, heading)
        px, py = towed_points(pose, heading - psi, towed)["working"]
        _, e_i, _, _ = local_projection(path, px, py, obs.implement_s + ahead)
        u = self._last
        tables = self._field_tables(path, step, g, slip)
        if self._inversion_on(path):
            ff = self._nominal_feedforward(path, s_o, obs.speed, p.rate_weight, p.heading_weight)
            du = self._towed_nominal_du(K, f_r_sum, (y, th, th2, d, u), path, s_o, th_path, obs.speed, step, ff, e_i)
            if p.slip_preview:
                du -= self._towed_slip_term(est, tables, s_o, step)
            return self._rate_limited(du)
        if steady_map_enabled(p.steady_map, True):  # the exact steady state onto the linear model's
            c_train = lever_curvature(obs, ahead, towed.straight_equivalent[0])  # O to the working point
            dy, dth2, dd = steady_state_shift(c_train, self.geometry.wheelbase, towed)
            y, th2, d, u = y - dy, th2 - dth2, d - dd, u - dd
        du = -_towed_feedback(K, y, th, th2, d, u) - const
        if p.use_curvature:
            du -= self._table_at(tables, "curvature", path, s_o, step, n0, g)
        if p.slip_preview:
            du -= self._towed_slip_term(est, tables, s_o, step)
        if p.output_correction:
            j0, omega = self._bend_weights
            bend = self._table_at(tables, "bend", path, s_o, step, j0, omega) if omega.any() else 0.0
            # the linear model's e_I (on the mapped state, as without an estimate) minus the predicted one
            model = (y + towed.hitch_longitudinal * th + (towed.working_longitudinal - towed.drawbar) * th2
                     + towed.hitch_lateral + towed.working_lateral - bend)
            du -= f_r_sum * (model - e_i)
        return self._rate_limited(du)

    def _nominal_gains(self, speed: float, step: float, rate_weight: float, heading_weight: float) -> np.ndarray:
        towed = self.implement.towed
        if towed is None:
            return super()._nominal_gains(speed, step, rate_weight, heading_weight)
        return towed_nominal_gains(self.geometry.wheelbase, towed, speed, self.actuator.time_constant, step,
                                   self.params.preview, rate_weight, heading_weight)

    def _towed_nominal_du(self, K: np.ndarray, f_r_sum: float, x: tuple, path, s: float, path_heading: float,
                          speed: float, step: float, ff: float, e_i: float) -> float:
        """Δu about the train's nominal (:mod:`.inversion`): −K (x − x*) − ``ff``, x = (y, θ̃, θ̃_2, δ,
        u_prev), and with ``output_correction`` the linear model's e_I of the deviation corrected by
        the measured ``e_i`` (the mounted law's :meth:`~.preview.OptimalPreview._nominal_du`)."""
        towed = self.implement.towed
        x_n = self._nominal_state(path, s, path_heading, speed, step)
        dev = [a - b for a, b in zip(x, x_n)]
        du = -ff - _towed_feedback(K, *dev)
        if self.params.output_correction:
            model = dev[0] + towed.hitch_longitudinal * dev[1] + (towed.working_longitudinal - towed.drawbar) * dev[2]
            du -= f_r_sum * (model - e_i)
        return du

    def _towed_slip_term(self, est, tables: dict, s: float, step: float) -> float:
        """Σ f_R,i β_R,i + Σ f_F,i β_F,i over the preview, β_i = b + k a(s_i) from the estimator's
        slip model, a = g (n_y cos θ_Γ − n_x sin θ_Γ) − v² c along the path."""
        rows = tables["slip"]
        i = int(round((s - tables["start"]) / step))
        if i < 0 or i >= len(rows):
            return 0.0
        rc, rcos, rsin, fc, fcos, fsin = rows[i]
        sum_r, sum_f = tables["slip_sums"]
        nx, ny = est.terrain
        g_ny, g_nx, v2 = GRAVITY * ny, GRAVITY * nx, est.speed * est.speed
        a_r = g_ny * rcos - g_nx * rsin - v2 * rc  # Σ f_R,i a_i
        a_f = g_ny * fcos - g_nx * fsin - v2 * fc
        return (est.rear_offset * sum_r + est.rear_gain * a_r) + (est.front_offset * sum_f + est.front_gain * a_f)


def _towed_feedback(K: np.ndarray, y: float, th: float, th2: float, d: float, u: float) -> float:
    """K x of the train's five-state model, x = (y, θ̃, θ̃_2, δ, u_prev), on plain floats (as the
    mounted law's :func:`~.preview._feedback`: NumPy's scalars are slower, the sum the same)."""
    k_y, k_th, k_th2, k_d, k_u = K.tolist()
    return k_y * y + k_th * th + k_th2 * th2 + k_d * d + k_u * u


class _Pose:
    """A pose for :func:`~offset_tracking.plant.towed.towed_points` (x, y, heading)."""

    __slots__ = ("x", "y", "heading")

    def __init__(self, x: float, y: float, heading: float) -> None:
        self.x, self.y, self.heading = x, y, heading
