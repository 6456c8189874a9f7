"""Optimal preview control of the offset point: beyond the paper (a new, named law).

The offline optimum shows that the implement's overshoot at curvature changes is not inherent: a
steering profile that starts several |I_s| before the change keeps it within millimetres. This law
captures most of that with a closed form: Tomizuka-style discrete LQ optimal preview control, in
distance, of the implement error linearised along the path, with the path's curvature over a
preview window as the known disturbance.

Model (step h = v T in metres, T the control period; small angles about the path)::

    y' = θ̃,   θ̃' = δ / L − c(s),   δ' = (u − δ) / (v τ)          (rear axle, lagged steering)
    e_I ≈ y + I_s θ̃ + I_y − Δ(s),   Δ(s) = ∫_0^{I_s} (I_s − σ) c(s + σ) dσ

Δ is how far the path bends away from its tangent at s over the implement's lever arm. The state
is x = (y, θ̃, δ, u_prev) and the input the command's change Δu (so its weight penalises the steering
rate); the exact zero-order-hold discretisation over h gives x⁺ = A x + B Δu + E c. The cost is
Σ (e_I,k² + ρ Δu_k²) with ρ = ``rate_weight`` (m² per rad²).

With P the stationary solution of the Riccati equation (scipy), K = (ρ + BᵀPB)⁻¹BᵀPA and
A_c = A − BK, the optimal input given the future disturbances is::

    Δu_k = −K x_k − Σ_i (f_w,i c_(k+i) + f_r,i r_(k+i)),   r = Δ − I_y
    f_w,0 = G BᵀPE,  f_w,i+1 = G Bᵀ (A_cᵀ)^(i+1) P E,  f_r,i+1 = −G Bᵀ (A_cᵀ)^i Cᵀ,  G = (ρ + BᵀPB)⁻¹

truncated after ``preview`` metres. Since Δ is itself linear in the curvature, the whole
feed-forward is one dot product of precomputed gains with the curvature sampled every h from
s + min(I_s, 0) to s + preview + max(I_s, 0). Gains are computed once per (vehicle, implement,
speed, step) and cached; a speed change recomputes them (a gain schedule in speed).

The command is u_prev + Δu, saturated at ±δ_max (u_prev is the command actually sent, so the
integrator in the model cannot wind up), with Δu limited to the rate limit over one period.
With ``preview = 0`` only the current curvature is used (the law degrades to an LQ regulator with
curvature feed-forward at s); with ``use_curvature = false`` there is no curvature at all (a plain
LQ regulator of the linear model).
"""

from __future__ import annotations

import functools
import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field
from scipy.linalg import expm, solve_discrete_are

from ..plant.vehicle import Implement
from .base import Law, LawParams, Observation, Status

__all__ = ["PreviewParams", "OptimalPreview", "preview_gains", "lq_preview", "fold_curvature_gains"]


class PreviewParams(LawParams):
    """Parameters of the optimal preview law."""

    tuning_ranges: ClassVar[dict[str, tuple[float, float]]] = {"rate_weight": (1e-3, 10.0), "preview": (1.0, 15.0)}
    law: Literal["optimal_preview"] = "optimal_preview"
    preview: float = Field(10.0, ge=0.0, le=50.0, description="m of curvature preview ahead")
    rate_weight: float = Field(10.0, gt=0.0, le=1e4, description="ρ (m²/rad²): weight of Δu² against e_I²")
    heading_weight: float = Field(1e-4, ge=0.0, le=1e3, description="weight of θ̃² (rad⁻²·m²), regularisation")
    use_curvature: bool = Field(True, description="false: a plain LQ regulator, no curvature at all")
    output_correction: bool = Field(True, description="correct the model's e_I by the measured one (offset-free)")


def _model(wheelbase: float, implement: Implement, speed: float, tau: float, step: float):
    """(A, B, E, C) of the discrete model in distance (see the module docstring)."""
    tau_s = max(speed * tau, 1e-3)  # the lag, in metres
    Ac = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0 / wheelbase], [0.0, 0.0, -1.0 / tau_s]])
    Bc = np.array([0.0, 0.0, 1.0 / tau_s])
    Ec = np.array([0.0, -1.0, 0.0])
    M = np.zeros((5, 5))
    M[:3, :3] = Ac
    M[:3, 3] = Bc
    M[:3, 4] = Ec
    Phi = expm(M * step)
    A3, B3, E3 = Phi[:3, :3], Phi[:3, 3], Phi[:3, 4]
    A = np.zeros((4, 4))
    A[:3, :3] = A3
    A[:3, 3] = B3
    A[3, 3] = 1.0
    B = np.append(B3, 1.0)
    E = np.append(E3, 0.0)
    C = np.array([1.0, implement.longitudinal, 0.0, 0.0])
    return A, B, E, C


def _bend_weights(i_s: float, step: float) -> tuple[int, np.ndarray]:
    """Δ(s) = ∫_0^{I_s} (I_s − σ) c(s + σ) dσ ≈ Σ_j ω_j c(s + (j0 + j) h): returns (j0, ω)."""
    if i_s == 0.0:
        return 0, np.zeros(1)
    sigma = np.linspace(0.0, i_s, 401)
    quad = np.full(sigma.size, abs(i_s) / (sigma.size - 1))
    quad[[0, -1]] *= 0.5
    weight = quad * (i_s - sigma) * math.copysign(1.0, i_s)  # signed integral: ∫_0^{I_s}
    pos = sigma / step
    j0 = int(math.floor(pos.min()))
    omega = np.zeros(int(math.ceil(pos.max())) - j0 + 2)
    lo = np.floor(pos).astype(int)
    frac = pos - lo
    np.add.at(omega, lo - j0, weight * (1 - frac))
    np.add.at(omega, lo - j0 + 1, weight * frac)
    return j0, omega


def lq_preview(A: np.ndarray, B: np.ndarray, E: np.ndarray, C: np.ndarray, Q: np.ndarray, rate_weight: float,
               n_prev: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The LQ preview gains of a discrete model x⁺ = A x + B Δu + E c, output e = C x − r (any
    state size): (K, f_w, f_r, P), truncated after ``n_prev`` steps, the tails of the sums on the
    last gains (the disturbance and the reference held at their last previewed values)."""
    n = A.shape[0]
    R = np.array([[rate_weight]])
    P = solve_discrete_are(A, B[:, None], Q, R)
    G = 1.0 / (rate_weight + B @ P @ B)
    K = G * (B @ P @ A)
    Acl_T = (A - np.outer(B, K)).T
    f_w = np.zeros(n_prev + 1)
    f_r = np.zeros(n_prev + 1)
    f_w[0] = G * (B @ P @ E)
    power = np.eye(n)  # (A_cᵀ)^i
    for i in range(n_prev):
        f_r[i + 1] = -G * (B @ power @ C)
        power = Acl_T @ power
        f_w[i + 1] = G * (B @ power @ P @ E)
    # Beyond the window the disturbance and the reference are taken to stay at their last previewed
    # values: the tails of the (convergent) sums go onto the last gains. A constant reference (the
    # −I_y part, an output offset) thus gets the exact infinite-horizon gain Σ f_r.
    inv = np.linalg.inv(np.eye(n) - Acl_T)
    f_w[-1] += G * (B @ power @ Acl_T @ inv @ P @ E)
    f_r[-1] += -G * (B @ power @ inv @ C)
    return K, f_w, f_r, P


def fold_curvature_gains(f_w: np.ndarray, f_r: np.ndarray, lever: float, lateral: float, step: float,
                         use_curvature: bool) -> tuple[int, np.ndarray, float, float]:
    """The feed-forward as gains on the curvature: with r_i = Δ(s_i) − I_y and Δ the bend over the
    lever ``lever`` (:func:`_bend_weights`), returns (n0, g over c(s + (n0 + n) h), constant term,
    Σ f_r)."""
    n_prev = len(f_w) - 1
    if not use_curvature:
        f_w = np.zeros_like(f_w)
    j0, omega = _bend_weights(lever, step) if use_curvature else (0, np.zeros(1))
    n0 = min(0, j0)
    n1 = n_prev + max(0, j0 + len(omega) - 1)
    g = np.zeros(n1 - n0 + 1)
    g[-n0:-n0 + n_prev + 1] += f_w
    for i in range(n_prev + 1):
        start = i + j0 - n0
        g[start:start + len(omega)] += f_r[i] * omega
    return n0, g, -lateral * float(np.sum(f_r)), float(np.sum(f_r))


@functools.lru_cache(maxsize=64)
def preview_gains(wheelbase: float, i_s: float, i_y: float, speed: float, tau: float, step: float,
                  preview: float, rate_weight: float, heading_weight: float, use_curvature: bool):
    """Cached gains: (K, offset n0, curvature gains g over c(s + (n0 + n) h), constant term,
    Σ f_r (the gain of a constant reference offset), P)."""
    imp = Implement(i_s, i_y)
    A, B, E, C = _model(wheelbase, imp, speed, tau, step)
    Q = np.outer(C, C) + heading_weight * np.diag([0.0, 1.0, 0.0, 0.0]) + 1e-9 * np.eye(4)
    K, f_w, f_r, P = lq_preview(A, B, E, C, Q, rate_weight, int(round(preview / step)))
    # r_i = Δ(s_i) − I_y, Δ(s_i) = Σ_j ω_j c(s + (i + j0 + j) h): fold into gains on c
    n0, g, const, f_r_sum = fold_curvature_gains(f_w, f_r, i_s, i_y, step, use_curvature)
    return K, n0, g, const, f_r_sum, P


class OptimalPreview(Law):
    """Optimal preview control of the implement point (see the module docstring)."""

    name = "optimal_preview"
    params_type = PreviewParams
    params: PreviewParams

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._grid_key = None
        self._grid: tuple[float, np.ndarray] = (0.0, np.zeros(0))
        self._bend_step = None
        self._bend_weights = (0, np.zeros(1))

    def reset(self) -> None:
        super().reset()
        self._grid_key = None

    def gains(self, speed: float):
        p = self.params
        speed = round(min(max(abs(speed), 0.05), 25.0), 3)  # the model's range of speeds
        step = round(speed * self.control_period, 6)
        if self._bend_step != step:
            self._bend_weights = _bend_weights(self.implement.longitudinal, step)
            self._bend_step = step
        return preview_gains(self.geometry.wheelbase, self.implement.longitudinal, self.implement.lateral, speed,
                             self.actuator.time_constant, step, p.preview, p.rate_weight,
                             p.heading_weight, p.use_curvature), step

    def _curvature_grid(self, path, step: float) -> tuple[float, np.ndarray]:
        """The path's curvature sampled every ``step`` m once per path (cached): (start, values).

        It spans every sample any caller asks for: from the implement's lever behind the start to
        the preview and the lever past the end."""
        key = (id(path), step)
        if self._grid_key != key:
            lever = abs(self.implement.longitudinal) + 1.0
            start = -lever - 2.0 * step
            count = int(math.ceil((path.length + self.params.preview + lever + 4.0 * step - start) / step))
            self._grid = (start, path.curvature_array(start + step * np.arange(count)))
            self._grid_key = key
        return self._grid

    def _weighted_curvature(self, obs: Observation, step: float, first: int, weights: np.ndarray) -> float:
        """Σ_k w_k c(s + (first + k) h): linear interpolation in the cached grid (two dot products),
        sampled directly far outside the path, or through ``curvature_ahead`` without a path."""
        n = len(weights)
        if obs.path is None:
            return float(weights @ np.array([obs.curvature_ahead(step * k) for k in range(first, first + n)]))
        start, grid = self._curvature_grid(obs.path, step)
        pos = (obs.s + first * step - start) / step
        i = int(pos)
        if i < 0 or i + n + 1 >= len(grid):
            return float(weights @ obs.path.curvature_array(obs.s + step * np.arange(first, first + n)))
        f = pos - i
        return (1.0 - f) * float(weights @ grid[i:i + n]) + f * float(weights @ grid[i + 1:i + n + 1])

    def _steer(self, obs: Observation) -> tuple[float, Status, str]:
        try:
            (K, n0, g, const, f_r_sum, _), step = self.gains(obs.speed)
        except np.linalg.LinAlgError as exc:
            return self._last, Status.INVALID_INPUT, f"no LQ solution at {obs.speed} m/s ({exc}): holding"
        y, th, d, u = obs.lateral_error, obs.heading_error, obs.steering_measured, self._last
        du = -(K[0] * y + K[1] * th + K[2] * d + K[3] * u) - const
        if self.params.use_curvature:
            du -= self._weighted_curvature(obs, step, n0, g)
        if self.params.output_correction:
            # the model's e_I at s minus the measured one: a constant output offset over the preview
            j0, omega = self._bend_weights
            bend = self._weighted_curvature(obs, step, j0, omega) if omega.any() else 0.0
            model = y + self.implement.longitudinal * th + self.implement.lateral - bend
            du -= f_r_sum * (model - obs.implement_error)
        max_du = self.actuator.rate_limit * self.control_period
        detail = ""
        if abs(du) > max_du:
            du = math.copysign(max_du, du)
            detail = "command change limited to the steering rate"
        return self._last + du, Status.OK, detail
