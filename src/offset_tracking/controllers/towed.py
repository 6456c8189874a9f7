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

Without a towed implement (``implement.towed`` None) ``towed_path_shift`` is ``lateral_servoing``
and ``towed_preview`` is ``optimal_preview``: each falls back to the mounted implement's law.
"""

from __future__ import annotations

import functools
import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field
from scipy.linalg import expm

from ..plant.towed import TowedParams, steady_offset, steady_turning
from .base import Observation, Status
from .lateral_servoing import LateralServoingParams, RearAxle, steady_turning_offset
from .preview import OptimalPreview, PreviewParams, fold_curvature_gains, lq_preview

__all__ = ["TowedPathShiftParams", "TowedPathShift", "TowedPreviewParams", "TowedPreview", "towed_preview_gains",
           "steady_state_shift"]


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
    steady_map: bool = Field(True, description="shift the state by the exact minus the linear steady state of "
                                               "the mean curvature under the train (no steady error on a tight arc)")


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


@functools.lru_cache(maxsize=64)
def towed_preview_gains(wheelbase: float, towed: TowedParams, speed: float, tau: float, step: float, preview: float,
                        rate_weight: float, heading_weight: float, use_curvature: bool):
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

    Returns
    -------
    tuple
        (K, n0, g, const, Σ f_r).
    """
    A, B, E, C = _towed_model(wheelbase, towed, speed, tau, step)
    Q = np.outer(C, C) + heading_weight * np.diag([0.0, 1.0, 0.0, 0.0, 0.0]) + 1e-9 * np.eye(5)
    K, f_w, f_r, _ = lq_preview(A, B, E, C, Q, rate_weight, int(round(preview / step)))
    i_s, i_y = towed.straight_equivalent
    n0, g, const, f_r_sum = fold_curvature_gains(f_w, f_r, i_s, i_y, step, use_curvature)
    return K, n0, g, const, f_r_sum


class TowedPreview(OptimalPreview):
    """Optimal preview control of a towed implement's working point (see the module docstring)."""

    name = "towed_preview"
    params_type = TowedPreviewParams

    def _steer(self, obs: Observation) -> tuple[float, Status, str]:
        towed = self.implement.towed
        if towed is None:
            return super()._steer(obs)
        if not math.isfinite(obs.hitch_angle):
            return self._last, Status.INVALID_INPUT, f"hitch angle {obs.hitch_angle}: not measured, holding"
        p = self.params
        speed = round(min(max(abs(obs.speed), 0.05), 25.0), 3)
        (_, _, _, _, _, _), step = self.gains(obs.speed)  # the bend weights of the in-line lever, cached
        try:
            K, n0, g, const, f_r_sum = towed_preview_gains(self.geometry.wheelbase, towed, speed,
                                                           self.actuator.time_constant, step, p.preview,
                                                           p.rate_weight, p.heading_weight, p.use_curvature)
        except np.linalg.LinAlgError as exc:
            return self._last, Status.INVALID_INPUT, f"no LQ solution at {obs.speed} m/s ({exc}): holding"
        y, th, d, u = obs.lateral_error, obs.heading_error, obs.steering_measured, self._last
        th2 = (th - obs.hitch_angle + math.pi) % (2.0 * math.pi) - math.pi
        if p.steady_map:  # the exact steady state of this curvature onto the linear model's
            lever = towed.straight_equivalent[0]  # the mean curvature under the train, O to the working point
            c_train = sum(obs.curvature_ahead(k * lever / 8.0) for k in range(9)) / 9.0
            dy, dth2, dd = steady_state_shift(c_train, self.geometry.wheelbase, towed)
            y, th2, d, u = y - dy, th2 - dth2, d - dd, u - dd
        du = -(K[0] * y + K[1] * th + K[2] * th2 + K[3] * d + K[4] * u) - const
        if p.use_curvature:
            du -= self._weighted_curvature(obs, step, n0, g)
        if p.output_correction:
            j0, omega = self._bend_weights
            bend = self._weighted_curvature(obs, step, j0, omega) if omega.any() else 0.0
            model = (y + towed.hitch_longitudinal * th + (towed.working_longitudinal - towed.drawbar) * th2
                     + towed.hitch_lateral + towed.working_lateral - bend)
            du -= f_r_sum * (model - obs.implement_error)
        max_du = self.actuator.rate_limit * self.control_period
        detail = ""
        if abs(du) > max_du:
            du = math.copysign(max_du, du)
            detail = "command change limited to the steering rate"
        return self._last + du, Status.OK, detail
