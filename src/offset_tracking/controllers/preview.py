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

**The feed-forward: the stable inversion's nominal** (``feedforward``, default ``"auto"``;
:mod:`.inversion`, ``docs/preview.md``). The curvature preview above is a linear model's, and on a
tight arc it is wrong by centimetres: with the working point on the arc the axle runs at
y ≈ 0.9 m off it (the U-turn's R 5 m with I = (−2, −0.5) m), its steady steering is 0.35 rad
against L c = 0.30, and behind the axle the robot must turn out before the curve begins.
:func:`~.inversion.stable_inversion` integrates the working point's zero dynamics along the path
in their stable direction and gives the nominal motion x*(s) = (y*, θ̃*, δ*, u*) that keeps it
exactly on the path, u* = δ* + v τ dδ*/dℓ (ℓ the distance O travels) leading the lagged actuator. The law then regulates the
deviation about it with the same LQ gains, x̃ = x − x*, and previews the nominal's own command
changes, which enter the deviation's model as a known disturbance through −B (the rate weight is
on the actual change)::

    Δu_k = −K x̃_k − Σ_i f_i Δu*_(k+i) − [slip preview] − Σ f_r (C x̃_k − e_I,measured)

(:func:`nominal_gains`; no curvature preview, constant term or bend: the nominal holds them, and
no steady-state map). ``"auto"`` takes the nominal on a path where it stays within the steering
limit and has no steering step (:data:`~.inversion.STEP_SLOPE`, 1 rad per metre of travel), and
the curvature preview on the whole path otherwise (a towed implement's train cannot follow a
curvature step: its nominal would need a steering step); ``"inversion"`` takes it wherever it
exists (a curve too tight for the working point has none: the law warns once per path and
previews the curvature); with ``use_curvature = false`` neither. The nominal is computed once per path and vehicle (tens of ms)
and read from tables, so a step costs what the curvature preview did.

**Field grade** (``docs/field.md``), on whenever the observation carries a state estimate
(:class:`~offset_tracking.estimation.Estimate`) or the actuator the law believes has dead time
(``delay_compensation = "auto"``); with neither, the law above is unchanged, bit for bit:

- it acts on the state predicted over the dead time (and the fix's age) through the estimator's
  models with the commands still in the pipeline (:meth:`Estimate.ahead`; without an estimator,
  from the raw fix by a :class:`~offset_tracking.estimation.Predictor` of its own), projected on
  the path by a local Newton step;
- it previews the estimated slip along the path as a known disturbance (``slip_preview``):
  β_R, β_F = b + k a at each preview sample, entering the model as y' = θ̃ + β_R and
  θ̃' = δ/L − c + (β_F − β_R)/L, with gains from the same LQ problem (:func:`slip_gains`); every
  window sum is precomputed along the path;
- about the nominal (a mounted implement, ``slip_nominal``, default on), the estimated slip enters
  the nominal motion instead: with slip the zero dynamics are those of the lever seen from the
  axle's velocity, R(−β_R) (I_s, I_y), and δ* = arctan(L κ / cos β_R + tan β_R) − β_F
  (:func:`~.inversion.slip_response`). The nominal's first-order change with each term of the
  slip model (β = Σ_j c_j q_j, q = 1, cos θ*, sin θ*, tan δ* along the nominal, c from the
  estimate's b, k, the terrain and the speed) is tabulated once per path; a step adds Σ c_j times
  those rows to x* and to the nominal's previewed command changes, and drops the slip preview.
  The linear model's slip channel is the straight's: on the U-turn's R 5 m arc at 2 m/s, where
  the rear axle's sideslip is 0.05 rad, it asks for 25 % less steering per radian of β_R than the
  arc does and left the rear working point 3.4 cm off the arc with perfect sensors (0.3 cm with
  the slip in the nominal);
- its rate weight is scaled to the actuator's rate limit, ρ (0.5 / δ̇_max)²;
- it blends two designs of the same LQ problem (``precise_rate_scale``, ``precise_delay_margin``,
  ``precise_band``, ``precise_ramp``): the *margin* design above (ρ) and a *precise* one (ρ times
  a factor f: a faster loop that rejects what the estimator cannot see, the ground patches and
  the GNSS bias, sooner). f is ``precise_rate_scale`` (0.05) where the precise loop keeps a delay
  margin of ``precise_delay_margin`` (0.16 s), else the least factor that does
  (:func:`precise_factor`, per speed): the margin shrinks as ρ falls and as the speed rises, and
  on the field plant f is 0.05 up to about 0.8 m/s, 0.069 at 1 m/s, 0.18 at 1.5 m/s, 0.36 at
  2 m/s with the default crab weight (at 2 m/s 0.05 raised the peaks after the first straight on
  the S-bends by 19 mm, docs/field.md). Δu = (1 − λ) Δu_margin + λ Δu_precise, λ = 1 while
  the estimated |e_I| is below the band's lower edge (0.03 m), 0 above its upper one (0.08 m),
  linear between; λ falls at once and rises by at most one per ``precise_ramp`` seconds (5 s, from
  0 at the start, and restarts from 0 after a step without a finite error), so that a large
  error (a start, a row offset) is corrected by the margin design, within the rate limit, and the
  precise one only acts near the path. Both designs
  act on the same predicted state and previews; the switching is slow against the loop (a
  quasi-static gain schedule). Measured on the scorecard's field cells: docs/field.md;
- both designs weight the heading off the steady crab (``crab_weight``, 3 rad⁻²·m²; about the
  nominal, which holds the crab, the heading's deviation from the nominal's): a first pass
  started aligned on a slope must turn into the crab, and to win back the drift of that turn the
  quadratic cost on e_I alone overshoots the crab's heading (by 0.037 rad on a noise-free
  straight on the field plant), which swings a working point behind the axle out by its lever
  times that overshoot; the weight holds it to 0.032 rad (start peak 0.139 → 0.133 m there) at
  the price of a slower recovery after the peak (measured across the library, docs/field.md);
- at its first field step it checks its margins (:meth:`OptimalPreview.margins`: the delay
  margins, the largest error the margin design corrects within the rate limit, and that the blend
  with the rate limit in the loop settles from every error up to ``margin_error``,
  :meth:`OptimalPreview.blend_settles`) and warns when they do not hold.
"""

from __future__ import annotations

import contextlib
import functools
import math
import warnings
from typing import ClassVar, Literal, NamedTuple

import numpy as np
from pydantic import Field, field_validator
from scipy.linalg import expm, solve_discrete_are

from ..estimation import Predictor
from ..plant.slip import GRAVITY
from ..plant.vehicle import Implement, steady_turning_offset
from .base import Law, LawParams, Observation, Status
from .inversion import nominal_for, slip_response_for
from .kernels import NO_RESPONSE, kernel, warm_up

__all__ = ["PreviewParams", "OptimalPreview", "preview_gains", "lq_preview", "fold_curvature_gains",
           "steady_state_shift", "steady_map_enabled", "lever_curvature", "lever_mean", "least_passing"]


class PreviewParams(LawParams):
    """Parameters of the optimal preview law."""

    tuning_ranges: ClassVar[dict[str, tuple[float, float]]] = {"rate_weight": (1e-3, 10.0), "preview": (1.0, 15.0)}
    law: Literal["optimal_preview"] = "optimal_preview"
    preview: float = Field(10.0, ge=0.0, le=50.0, description="m of curvature preview ahead")
    rate_weight: float = Field(10.0, gt=0.0, le=1e4, description="ρ (m²/rad²): weight of Δu² against e_I²")
    heading_weight: float = Field(1e-4, ge=0.0, le=1e3, description="weight of θ̃² (rad⁻²·m²), regularisation")
    use_curvature: bool = Field(True, description="false: a plain LQ regulator, no curvature at all")
    output_correction: bool = Field(True, description="correct the model's e_I by the measured one (offset-free)")
    slip_preview: bool = Field(True, description="with an estimator: its slip model as a known disturbance, "
                                                 "previewed along the path")
    slip_nominal: bool = Field(True, description="with an estimator, about the nominal (feedforward inversion), "
                                                 "mounted implement: the slip model's first-order response in the "
                                                 "nominal motion instead of its preview through the straight's "
                                                 "linear model")
    crab_weight: float = Field(3.0, ge=0.0, le=1e3, description="field grade: weight of (θ̃ + β_R)², the heading "
                                                            "off the steady crab (rad⁻²·m²; about the nominal, "
                                                            "off the nominal's heading): less heading overshoot "
                                                            "into the crab, a lower start swing behind the axle")
    margin_error: float = Field(0.05, ge=0.0, le=10.0, description="field grade: m of implement error the loop must "
                                                                 "correct within the rate limit, else it warns at start")
    steady_map: Literal["auto", "on", "off"] | bool = Field(
        "auto", description="field grade: shift the state by the exact minus the linear steady state of the "
                            "curvature under the lever (no steady error on a tight arc); auto: on for a working "
                            "point ahead of the rear axle (measured: docs/field.md)")
    precise_rate_scale: float = Field(0.05, gt=0.0, le=1.0, description="field grade, mounted implement: ρ's factor "
                                                                       "of the precise design, blended in near the "
                                                                       "path (1: one design), raised per speed to "
                                                                       "keep precise_delay_margin")
    precise_delay_margin: float = Field(0.16, ge=0.0, le=5.0, description="field grade, mounted implement: s, the "
                                                                        "least delay margin of the precise design: "
                                                                        "where precise_rate_scale leaves less, its "
                                                                        "factor is raised until it has this (0: "
                                                                        "the factor as given)")
    precise_band: tuple[float, float] = Field((0.03, 0.08), strict=False,
                                              description="field grade, mounted implement: m of estimated |e_I|: below "
                                                          "the first the precise design alone, above the second the "
                                                          "margin design")
    precise_ramp: float = Field(5.0, ge=0.0, le=600.0, description="field grade, mounted implement: s over which the "
                                                                 "precise design's share may rise from 0 to 1 (it "
                                                                 "falls at once)")
    feedforward: Literal["auto", "preview", "inversion"] = Field(
        "auto", description="preview: the path's curvature previewed through the linear model; inversion: regulate "
                            "about the nominal motion that keeps the working point on the path (the stable inversion "
                            "of its zero dynamics, controllers/inversion.py); auto: inversion on a path whose "
                            "nominal stays within the steering limit and has no steering step, else preview")
    delay_compensation: Literal["auto", "off"] = Field(
        "auto", description="auto: act on the state predicted over the actuator's dead time (and the fix's age), "
                            "wherever the plant has dead time or an estimator runs")


    @field_validator("precise_band")
    @classmethod
    def _ordered_band(cls, band: tuple[float, float]) -> tuple[float, float]:
        lower, upper = band
        if not 0.0 <= lower < upper <= 10.0:
            raise ValueError(f"precise_band must be two m with 0 ≤ lower < upper ≤ 10, got {band}")
        return band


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


def steady_state_shift(curvature: float, wheelbase: float, implement: Implement) -> tuple[float, float]:
    """(Δy, Δδ): the exact steady state of a circle of curvature ``curvature`` with the working
    point on it minus the linear model's (the rear axle at the offset y that puts the working point
    on the circle with θ̃ = 0, :func:`~offset_tracking.plant.vehicle.steady_turning_offset`, i.e. on
    the concentric circle of radius R_0 = 1/|c| − sign(c) y, δ = arctan(L / R_0) sign(c); linear: y = c I_s² / 2 − I_y, θ̃ = 0, δ = L c); zero where the circle is too tight
    for the working point (R ≤ |I_s|) or puts the axle on the far side of the centre.

    Parameters
    ----------
    curvature : float
        c (1/m, left-positive).
    wheelbase : float
        L (m).
    implement : Implement
        The working point (I_s, I_y).

    Returns
    -------
    tuple of float
        Δy (m), Δδ (rad).
    """
    c = curvature
    i_s, i_y = implement.longitudinal, implement.lateral
    if abs(c) < 1e-9 or abs(c * i_s) >= 1.0:
        return 0.0, 0.0
    y_exact, _ = steady_turning_offset(c, implement, 0.0)  # the axle's offset: θ̃ = 0 on the circle
    sign = math.copysign(1.0, c)
    r0 = 1.0 / abs(c) - sign * y_exact
    if r0 <= 0.0:
        return 0.0, 0.0
    return y_exact - (c * i_s * i_s / 2.0 - i_y), sign * math.atan(wheelbase / r0) - wheelbase * c


_NO_COEFFS = (0.0,) * 8  # (the slip's coefficients when none enter the nominal)


class _Plan(NamedTuple):
    """What a field step about the nominal reads that depends on the path and the speed alone
    (``OptimalPreview._nominal_plan``)."""

    table: np.ndarray  # the nominal's rows
    start: float  # m, its grid
    step: float
    half: float  # m, half a control step's travel
    lag: float  # m, v τ
    response: tuple | None  # the slip response's (rows, start, step); None without the slip nominal
    gains: np.ndarray  # K and Σ f_r of the margin design, then the precise one's
    tables: dict  # slip columns or not → both designs' (arc lengths, feed-forward table)
    correct: bool  # output_correction


def _feedback(K: np.ndarray, y: float, th: float, d: float, u: float) -> float:
    """K x of the four-state model, x = (y, θ̃, δ, u_prev), on plain floats (indexing K gives NumPy
    scalars, which made every product of a step slower; the sum is the same, left to right)."""
    k_y, k_th, k_d, k_u = K.tolist()
    return k_y * y + k_th * th + k_d * d + k_u * u


def lever_mean(curvature_at, lever: float):
    """The mean of nine curvatures ``curvature_at(d)`` at d equally spaced from 0 to ``lever``
    metres (the lever's or the train's length, negative behind): the curvature whose exact steady
    state the steady-state map puts onto the linear model's. ``curvature_at`` may take and return
    arrays (every sample's mean at once)."""
    return sum(curvature_at(k * lever / 8.0) for k in range(9)) / 9.0


def lever_curvature(obs: Observation, ahead: float, lever: float) -> float:
    """:func:`lever_mean` from ``ahead`` metres past O's foot point to ``lever`` metres beyond it."""
    return lever_mean(lambda d: obs.curvature_ahead(ahead + d), lever)


def steady_map_enabled(value: str | bool, auto: bool) -> bool:
    """Whether a ``steady_map`` setting maps the steady state: ``True``/``"on"`` yes,
    ``False``/``"off"`` no, ``"auto"`` as ``auto`` says (the law's own rule)."""
    return auto if value == "auto" else value is True or value == "on"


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


def _bend_cell_weights(i_s: float, step: float) -> tuple[int, np.ndarray]:
    """Δ(s) = ∫_0^{I_s} (I_s − σ) c(s + σ) dσ = Σ_j ω_j c̄_j, c̄_j the mean curvature over the cell
    [s + (j0 + j) h, s + (j0 + j + 1) h]: returns (j0, ω), ω_j the exact integral of (I_s − σ) over
    the part of the cell within the lever (signed as :func:`_bend_weights`). Exact for a curvature
    constant on each cell, as an arc whose ends fall on the grid's nodes is; the node samples of
    :func:`_bend_weights` put such a curvature step half a cell early."""
    if i_s == 0.0:
        return 0, np.zeros(1)
    lo, hi = min(0.0, i_s), max(0.0, i_s)
    j0, j1 = int(math.floor(lo / step)), int(math.ceil(hi / step))
    a = np.maximum(step * np.arange(j0, j1), lo)
    b = np.minimum(step * np.arange(j0 + 1, j1 + 1), hi)
    omega = np.zeros(j1 - j0 + 2)
    omega[:j1 - j0] = (i_s * (b - a) - 0.5 * (b * b - a * a)) * math.copysign(1.0, i_s)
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
                         use_curvature: bool, cells: bool = False) -> tuple[int, np.ndarray, float, float]:
    """The feed-forward as gains on the curvature: with r_i = Δ(s_i) − I_y and Δ the bend over the
    lever ``lever`` (:func:`_bend_weights`, or with ``cells`` :func:`_bend_cell_weights` on the
    cells' mean curvatures), returns (n0, g over c(s + (n0 + n) h), constant term, Σ f_r)."""
    n_prev = len(f_w) - 1
    if not use_curvature:
        f_w = np.zeros_like(f_w)
    quadrature = _bend_cell_weights if cells else _bend_weights
    j0, omega = quadrature(lever, step) if use_curvature else (0, np.zeros(1))
    n0 = min(0, j0)
    n1 = n_prev + max(0, j0 + len(omega) - 1)
    g = np.zeros(n1 - n0 + 1)
    g[-n0:-n0 + n_prev + 1] += f_w
    for i in range(n_prev + 1):
        start = i + j0 - n0
        g[start:start + len(omega)] += f_r[i] * omega
    return n0, g, -lateral * float(np.sum(f_r)), float(np.sum(f_r))


@functools.lru_cache(maxsize=128)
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


def _closed_loop(A: np.ndarray, B: np.ndarray, K: np.ndarray, P: np.ndarray, rate_weight: float):
    """(G, (A − B K)ᵀ, (I − (A − B K)ᵀ)⁻¹) of the LQ problem: what every preview gain is made of."""
    G = 1.0 / (rate_weight + B @ P @ B)
    Acl_T = (A - np.outer(B, K)).T
    return G, Acl_T, np.linalg.inv(np.eye(len(A)) - Acl_T)


def disturbance_preview_gains(A: np.ndarray, B: np.ndarray, K: np.ndarray, P: np.ndarray, rate_weight: float,
                              Ed: np.ndarray, n_prev: int, tail: bool = True) -> np.ndarray:
    """Preview gains f_0..f_n of a known disturbance w entering x⁺ = A x + B u + ``Ed`` w, sampled
    over the n = ``n_prev`` steps of the window and held at its last value beyond it (the tail of
    the sum on the last gain), for the LQ problem of gain ``K`` and Riccati solution ``P``; the
    feed-forward is Δu = … − Σ_i f_i w_i.

    Parameters
    ----------
    A, B : numpy.ndarray
        The discrete model (n_x × n_x, n_x).
    K, P : numpy.ndarray
        The LQ gain (n_x) and the Riccati solution (n_x × n_x) of :func:`lq_preview`.
    rate_weight : float
        ρ, the weight of the command's change.
    Ed : numpy.ndarray
        How the disturbance enters one step (n_x).
    n_prev : int
        Steps of preview.
    tail : bool, default True
        False: w is 0 beyond the window (no tail on the last gain).

    Returns
    -------
    numpy.ndarray
        n_prev + 1 gains.
    """
    G, Acl_T, inv = _closed_loop(A, B, K, P, rate_weight)
    f = np.zeros(n_prev + 1)
    power = np.eye(len(A))
    f[0] = G * (B @ P @ Ed)
    for i in range(n_prev):
        power = Acl_T @ power
        f[i + 1] = G * (B @ power @ P @ Ed)
    if tail:
        f[-1] += G * (B @ power @ Acl_T @ inv @ P @ Ed)
    return f


def _delay_margin(K: np.ndarray, A: np.ndarray, B: np.ndarray, period: float) -> float:
    """s: the extra delay the LQ loop stands before it goes unstable, phase margin / crossover of
    its loop gain L(e^{jω}) = K (e^{jω} I − A)⁻¹ B (the loop broken at the command; ``period`` s
    per step); inf without a crossover."""
    w = np.linspace(1e-4, math.pi, 4000)
    n = len(A)
    rhs = np.broadcast_to(B.astype(complex)[:, None], (len(w), n, 1))
    loop = np.linalg.solve(np.exp(1j * w)[:, None, None] * np.eye(n) - A, rhs)[:, :, 0] @ K
    mag = np.abs(loop)
    cross = np.flatnonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0))
    if not cross.size:
        return math.inf
    k = cross[0]
    phase_margin = math.pi + float(np.angle(loop[k]))
    phase_margin = (phase_margin + math.pi) % (2 * math.pi) - math.pi
    return max(phase_margin, 0.0) / w[k] * period


_SETTLE_CACHE: dict = {}


def _settle_error(K_m: np.ndarray, K_p: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray, max_du: float,
                  lower: float, upper: float, margin_error: float, n: int, tail: int) -> float:
    """:meth:`OptimalPreview.blend_settles` on the model's matrices: the ten initial errors at
    once, each run linear and rate-limited (columns of one state array), ``n`` steps, the last
    ``tail`` of them the settled part."""
    e0 = np.linspace(0.0, max(margin_error, upper), 11)[1:]
    e0 = np.concatenate([e0, e0])  # linear, then clipped
    clip = np.arange(len(e0)) >= len(e0) // 2
    x = np.zeros((4, len(e0)))
    x[0] = e0
    errors = np.empty((n, len(e0)))
    for k in range(n):
        e = C @ x
        errors[k] = e
        share = np.clip((upper - np.abs(e)) / (upper - lower), 0.0, 1.0)
        du = -((1.0 - share) * (K_m @ x) + share * (K_p @ x))
        du = np.where(clip, np.clip(du, -max_du, max_du), du)
        x = A @ x + np.outer(B, du)
    peak = np.max(np.abs(errors), axis=0)
    last = np.max(np.abs(errors[-tail:]), axis=0)
    half = len(e0) // 2
    bad = (last[half:] > last[:half] + 0.05 * e0[half:]) | (peak[half:] > peak[:half] + 0.1 * e0[half:])
    return float(e0[half:][np.argmax(bad)]) if bad.any() else math.inf


@functools.lru_cache(maxsize=64)
def precise_factor(wheelbase: float, i_s: float, i_y: float, speed: float, tau: float, step: float, preview: float,
                   rate_weight: float, heading_weight: float, use_curvature: bool, floor: float,
                   target: float) -> float:
    """The precise design's factor of ρ at this speed: ``floor`` if its loop keeps a delay margin
    of at least ``target`` s, else the least factor in (floor, 1] that does (bisection in log f,
    eight halvings, the upper end kept: the margin holds), 1 if none does; ``floor`` for a
    ``target`` of 0. The margin falls as ρ does and as the speed rises (fewer metres per second of
    delay): on the field plant without the crab weight, 0.05 keeps 0.165 s at 1 m/s, and 2 m/s
    needs about 0.25; with its default (the heading's weight costs margin), 0.069 at 1 m/s, 0.36
    at 2 m/s, and at 3 m/s none (1: the margin design itself keeps 0.158 s)."""
    if target <= 0.0 or floor >= 1.0:
        return floor
    A, B, _, _ = _model(wheelbase, Implement(i_s, i_y), speed, tau, step)
    period = step / speed

    def margin(factor: float) -> float:
        K = preview_gains(wheelbase, i_s, i_y, speed, tau, step, preview, rate_weight * factor, heading_weight,
                          use_curvature)[0]
        return _delay_margin(K, A, B, period)

    return least_passing(floor, 1.0, lambda factor: margin(factor) >= target)


def least_passing(lower: float, upper: float, passes) -> float:
    """The least value in [``lower``, ``upper``] (both > 0) for which ``passes`` holds, for a test
    that holds above some threshold: ``lower`` if it passes, ``upper`` if it does not, else a
    bisection in log between them (eight halvings, the upper end kept: the value returned passes)."""
    if passes(lower):
        return lower
    if not passes(upper):
        return upper
    lo, hi = math.log(lower), math.log(upper)
    for _ in range(8):
        mid = 0.5 * (lo + hi)
        if passes(math.exp(mid)):
            hi = mid
        else:
            lo = mid
    return math.exp(hi)


@functools.lru_cache(maxsize=64)
def nominal_gains(wheelbase: float, i_s: float, i_y: float, speed: float, tau: float, step: float,
                  preview: float, rate_weight: float, heading_weight: float) -> np.ndarray:
    """Preview gains of the nominal command's changes Δu*_(k+i), i = 0..n (``feedforward =
    "inversion"``): the deviation x̃ = x − x* from the nominal moves as x̃⁺ = A x̃ + B (Δu − Δu*),
    and the rate weight is on the actual Δu, so Δu* enters as a known disturbance through −B:
    Δu = −K x̃ − Σ f_i Δu*_(k+i). With ρ → 0, f_0 → −1 (the nominal's change at once); a larger ρ
    spreads it over the steps before (the nominal's steering rate need not be the actuator's).
    Zero beyond the window (the nominal is at rest on a straight)."""
    K, _, _, _, _, P = preview_gains(wheelbase, i_s, i_y, speed, tau, step, preview, rate_weight,
                                     heading_weight, True)
    A, B, _, _ = _model(wheelbase, Implement(i_s, i_y), speed, tau, step)
    return disturbance_preview_gains(A, B, K, P, rate_weight, -B, int(round(preview / step)), tail=False)


@functools.lru_cache(maxsize=64)
def slip_gains(wheelbase: float, i_s: float, i_y: float, speed: float, tau: float, step: float,
               preview: float, rate_weight: float, heading_weight: float, crab_weight: float = 0.0):
    """Preview gains of the slip (same LQ problem as :func:`preview_gains` with the heading weight
    ``heading_weight + crab_weight``): (f_w, f_y, f_θ) over the samples s + i h, i = 0..n, of a
    disturbance w on θ̃' (entering as the curvature does, x⁺ = … + E w: w = (β_R − β_F)/L), of β_R
    on y' (x⁺ = … + E_y β_R), and of the heading reference r_θ = −β_R (the steady crab) weighted by
    ``crab_weight``. Beyond the window they are held at their last value (tails on the last gains)."""
    K, _, _, _, _, P = preview_gains(wheelbase, i_s, i_y, speed, tau, step, preview, rate_weight,
                                     heading_weight + crab_weight, True)
    A, B, E, _ = _model(wheelbase, Implement(i_s, i_y), speed, tau, step)
    tau_s = max(speed * tau, 1e-3)
    M = np.zeros((4, 4))
    M[:3, :3] = [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0 / wheelbase], [0.0, 0.0, -1.0 / tau_s]]
    M[0, 3] = 1.0  # a unit input on y'
    E_y = np.append(expm(M * step)[:3, 3], 0.0)
    G, Acl_T, inv = _closed_loop(A, B, K, P, rate_weight)
    n_prev = int(round(preview / step))
    out = [disturbance_preview_gains(A, B, K, P, rate_weight, Ed, n_prev) for Ed in (E, E_y)]
    e_th = np.array([0.0, crab_weight, 0.0, 0.0])
    f_th = np.zeros(n_prev + 1)
    power = np.eye(4)
    for i in range(n_prev):
        f_th[i + 1] = -G * (B @ power @ e_th)
        power = Acl_T @ power
    f_th[-1] += -G * (B @ power @ inv @ e_th)
    return out[0], out[1], f_th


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
        self._model_speed_last: tuple = (None, None)  # (speed, model_speed's answer)
        self._precise_factors: dict[float, float] = {}  # speed rounded up to 0.1 m/s → the precise design's ρ factor
        self._precise_last: tuple = (None, 1.0)  # (speed, its factor)
        self._bend_weights = (0, np.zeros(1))
        self._predictor = None
        self._heading_key = None
        self._heading_grid: tuple[np.ndarray, np.ndarray] = (np.zeros(0), np.zeros(0))
        self._tables: dict = {}  # (path, step, gains) → the field path's precomputed sums
        self._field_gains: dict = {}
        self._margins: dict[float, dict] = {}  # margins() per model speed
        self._nominal_tables: dict = {}  # (path, speed, design) → the nominal's previewed changes
        self._inversion_choice: dict = {}  # id(path) → (path, whether its steps regulate about the nominal)
        self._nominal_held = None  # (path, its nominal)
        self._slip_response_held = None  # (path, its slip response)
        self._slip_choice = None  # (path, whether the slip enters the nominal)
        self._precise = 0.0  # λ, the precise design's share
        self._primed = False
        self._plan = None  # (path, speed, designs, what a step about the nominal reads: _nominal_plan)
        warm_up()  # the compiled reads of the nominal (:mod:`.kernels`), before the first step
        self._feedforward_at = kernel("feedforward_at")
        self._step = kernel("nominal_step")

    def reset(self) -> None:
        super().reset()
        self._grid_key = None
        self._primed = False
        self._precise = 0.0
        self._plan = None
        if self._predictor is not None:
            self._predictor.reset()

    def model_speed(self, speed: float) -> tuple[float, float]:
        """(v, h): the speed the models take (|speed| within 0.05–25 m/s, to the mm/s) and its step
        h = v T (m); the lever's bend weights are brought to h (every gain lookup calls this first,
        so that another speed's query cannot leave them stale)."""
        last = self._model_speed_last
        if speed == last[0]:  # the last call's speed (the bend weights are its step's)
            return last[1]
        v = round(min(max(abs(speed), 0.05), 25.0), 3)
        step = self.model_step(v)
        if self._bend_step != step:
            quadrature = _bend_cell_weights if self._cell_means() else _bend_weights
            self._bend_weights = quadrature(self.implement.longitudinal, step)
            self._bend_step = step
        self._model_speed_last = (speed, (v, step))
        return v, step

    def model_step(self, v: float) -> float:
        """h = v T (m) of the models at the model speed ``v`` (to the µm, so that the gains' caches
        see one step per speed)."""
        return round(v * self.control_period, 6)

    def gains(self, speed: float):
        p = self.params
        speed, step = self.model_speed(speed)
        return preview_gains(self.geometry.wheelbase, self.implement.longitudinal, self.implement.lateral, speed,
                             self.actuator.time_constant, step, p.preview, p.rate_weight,
                             p.heading_weight, p.use_curvature), step

    def _curvature_grid(self, path, step: float) -> tuple[float, np.ndarray]:
        """The path's curvature every ``step`` m once per path (cached): (start, values), the value
        at a node s_i sampled there, or with :meth:`_cell_means` the mean over its cell
        [s_i, s_i + h] (the change of the path's heading over it / h; 0 off the path), which is
        what the discrete models' zero-order hold takes as constant over the step.

        It spans every sample any caller asks for: from the implement's lever behind the start to
        the preview and the lever past the end."""
        key = (id(path), step, self._cell_means())
        if self._grid_key != key:
            lever = abs(self.implement.longitudinal) + 1.0
            start = -lever - 2.0 * step
            if self._cell_means():  # nodes on multiples of h: a segment end there bounds a cell
                start = step * math.floor(start / step)
            count = int(math.ceil((path.length + self.params.preview + lever + 4.0 * step - start) / step))
            if self._cell_means():
                edges = np.clip(start + step * np.arange(count + 1), 0.0, path.length)
                values = np.diff(np.unwrap(path.sample(edges)["heading"])) / step
            else:
                values = path.curvature_array(start + step * np.arange(count))
            self._grid = (start, values)
            self._grid_key = key
        return self._grid

    def _cell_means(self) -> bool:
        """Whether the curvature grid holds each cell's mean curvature (:meth:`_curvature_grid`)
        and the lever's bend is summed over cells (:func:`_bend_cell_weights`) instead of the node
        samples and :func:`_bend_weights`: the towed law's choice with exact measurements; the
        mounted law keeps the node samples (its designs were measured with them)."""
        return False

    def _bend(self, obs: Observation, step: float) -> float:
        """Δ(s), the path's bend over the lever (0 without a lever)."""
        j0, omega = self._bend_weights
        return self._weighted_curvature(obs, step, j0, omega) if omega.any() else 0.0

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
        if self._field_grade(obs.estimate is not None) and obs.path is not None:
            return self._steer_field(obs)
        return self._steer_plain(obs)

    def _field_grade(self, estimated: bool) -> bool:
        """Whether a step takes the field path: with a state estimate (``estimated``), or with dead
        time in the law's model to compensate (``delay_compensation = "auto"``)."""
        return estimated or (self.actuator.dead_time > 0.0 and self.params.delay_compensation == "auto")

    def _steer_plain(self, obs: Observation) -> tuple[float, Status, str]:
        """The law on the observation as it is (no estimator, no dead time to compensate)."""
        try:
            (K, n0, g, const, f_r_sum, _), step = self.gains(obs.speed)
        except np.linalg.LinAlgError as exc:
            return self._last, Status.INVALID_INPUT, f"no LQ solution at {obs.speed} m/s ({exc}): holding"
        y, th, d, u = obs.lateral_error, obs.heading_error, obs.steering_measured, self._last
        if obs.path is not None and self._inversion_on(obs.path):
            nominal = self._nominal_state(obs.path, obs.s, obs.path.pose(obs.s)[2], obs.speed, step)
            ff = self._nominal_feedforward(obs.path, obs.s, obs.speed, self.params.rate_weight,
                                           self.params.heading_weight)
            du = self._nominal_du(K, f_r_sum, (y, th, d, u), nominal, ff, obs.implement_error)
            return self._rate_limited(du)
        du = -_feedback(K, y, th, d, u) - const
        if self.params.use_curvature:
            du -= self._weighted_curvature(obs, step, n0, g)
        if self.params.output_correction:
            # the model's e_I at s minus the measured one: a constant output offset over the preview
            model = y + self.implement.longitudinal * th + self.implement.lateral - self._bend(obs, step)
            du -= f_r_sum * (model - obs.implement_error)
        return self._rate_limited(du)

    def _nominal(self, path):
        """The path's nominal (:func:`~.inversion.nominal_for`), held for the path in use."""
        held = self._nominal_held
        if held is None or held[0] is not path:
            held = self._nominal_held = (path, nominal_for(path, self.implement, self.geometry.wheelbase,
                                                           self.geometry.steering_limit))
        return held[1]

    def _inversion_on(self, path) -> bool:
        """Whether this path's steps regulate about the nominal motion (``feedforward``): "inversion"
        wherever the nominal exists, "auto" where it also stays within the steering limit and has
        no steering step (:data:`~.inversion.STEP_SLOPE`; a curvature step that a towed
        implement's train cannot follow asks for both), "preview" never. Decided once per path
        for the whole path; a nominal that does not exist is said once per path (a warning) and
        the curvature preview steers instead."""
        mode = self.params.feedforward
        if mode == "preview" or not self.params.use_curvature:  # no curvature at all: no nominal either
            return False
        cached = self._inversion_choice.get(id(path))
        if cached is not None and cached[0] is path:
            return cached[1]
        try:
            nominal = self._nominal(path)
            on = mode == "inversion" or not (nominal.clipped or nominal.steps)
        except ValueError as exc:
            warnings.warn(f"{self.name}: {exc}; the curvature preview steers instead", RuntimeWarning, stacklevel=2)
            on = False
        if len(self._inversion_choice) >= 16:
            self._inversion_choice.clear()
        self._inversion_choice[id(path)] = (path, on)
        return on

    def _nominal_state(self, path, s: float, path_heading: float, speed: float, step: float,
                       coeffs: tuple | None = None) -> tuple:
        """x* at O's arc length ``s`` (:mod:`.inversion`; ``path_heading`` the path's heading there):
        (y*, θ̃*, θ̃_2*, δ*, u*_(k−1)), θ̃_2* a towed implement's (θ̃* when mounted); the commands
        are those of a zero-order hold over the step (O travels h = v T, its foot point h ds/dℓ),
        u*_k = u* half a step ahead, with u* = δ* + v τ dδ*/dℓ (the command that leads the lagged
        actuator onto δ*). With the slip's ``coeffs`` (:meth:`_slip_coefficients`), plus the slip
        response's first-order change (:meth:`~.inversion.Nominal.state`)."""
        nominal = self._nominal(path)
        v, _ = self.model_speed(speed)  # the speed the changes' table takes (above 0.05 m/s)
        response = None if coeffs is None else self._slip_response(path)
        y_n, theta, theta_2, d_n, u_n, dth = nominal.state(s, 0.5 * step, v * self.actuator.time_constant, response,
                                                           coeffs)
        th_n, th2_n = math.remainder(theta - path_heading, math.tau), math.remainder(theta_2 - path_heading, math.tau)
        if response is not None:
            th_n += dth
            th2_n += dth
        return y_n, th_n, th2_n, d_n, u_n

    def _nominal_feedforward(self, path, s: float, speed: float, rate_weight: float, heading_weight: float,
                             coeffs: tuple | None = None) -> float:
        """Σ f_i Δu*_(k+i) over the preview (:func:`nominal_gains`), read from a table along the
        path (cached per path, speed and design): the nominal's steps are marched along it, its
        foot point advancing h ds/dℓ per step, so that the i-th gain meets the i-th step's change.
        With the slip's ``coeffs`` (:meth:`_slip_coefficients`), the same sums of the slip
        response's command changes, weighted by them, are added (one table per basis)."""
        at, table = self._feedforward_table(path, speed, rate_weight, heading_weight, coeffs is not None)
        if coeffs is None:
            return self._feedforward_at(at, table, s, False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        return self._feedforward_at(at, table, s, True, *coeffs)  # Σ c_k (r0_k + w (r1_k − r0_k)), in order

    def _feedforward_table(self, path, speed: float, rate_weight: float, heading_weight: float,
                           slip: bool) -> tuple[np.ndarray, np.ndarray]:
        """(arc lengths, table) of :meth:`_nominal_feedforward`: column 0 the nominal's sums, with
        ``slip`` columns 1–8 the slip response's per basis (built once per path, speed and design)."""
        v, step = self.model_speed(speed)
        key = (id(path), v, rate_weight, heading_weight, slip)
        cached = self._nominal_tables.get(key)
        if cached is None or cached[0] is not path:
            f = self._nominal_gains(v, step, rate_weight, heading_weight)
            nominal = self._nominal(path)
            end = nominal.start + nominal.step * (len(nominal.steering) - 1)
            at = [nominal.start]
            while at[-1] < end:
                at.append(at[-1] + step * max(nominal.advance_at(at[-1]), 0.05))
            at = np.array(at)
            half = 0.5 * step * np.interp(at, nominal.grid, nominal.advance)
            lag = v * self.actuator.time_constant
            zeros = np.zeros(len(f) - 1)

            def sums(changes: np.ndarray) -> np.ndarray:
                return np.correlate(np.concatenate([changes, zeros]), f, "valid")

            columns = [sums(nominal.command(at + half, lag) - nominal.command(at - half, lag))]
            if slip:  # the slip response's commands δ_j + lag slope_j, per basis
                response, grid = self._slip_response(path), nominal.grid
                columns += [sums(np.interp(at + half, grid, d + lag * k) - np.interp(at - half, grid, d + lag * k))
                            for d, k in [(response.rear[j, 2], response.rear[j, 3]) for j in range(4)]
                            + [(response.front[j, 0], response.front[j, 1]) for j in range(4)]]
            cached = (path, at, np.column_stack(columns))
            if len(self._nominal_tables) >= 8:
                self._nominal_tables.clear()
            self._nominal_tables[key] = cached
        return cached[1], cached[2]

    def prepare(self, path, speed: float, exact: bool = False) -> None:
        """Build the path's nominal (and decide ``feedforward``'s choice) and, where the field path
        is expected (real sensors, ``exact`` false: an estimator unless it is turned off; or dead
        time in the law's model with ``delay_compensation = "auto"``), what its first step reads:
        the slip response, the precise design's factor, the stability margins it checks, the
        preview's sums and the nominal's feed-forward tables at ``speed``, before the first step:
        on a long path they take up to a few tenths of a second (cached per path and vehicle in
        the process; the margins per law and speed). The step decides by what it is given (an
        estimate): one that takes the field path unprepared (exact sensors with an estimator)
        builds them then, as before."""
        # real sensors: an estimate expected (an estimator, unless turned off); what the field
        # path's first step would compute otherwise, built now
        field = self._field_grade(not exact)
        if field and self.params.precise_rate_scale != 1.0:
            self.precise_scale(speed)  # the precise design's factor (a bisection when it is raised)
        if field and self.implement.towed is None:  # (a towed law's field grade prepares its own)
            with contextlib.suppress(np.linalg.LinAlgError):  # (no LQ solution: the step says so)
                self._prepare_field(path, speed)
        elif path is not None:
            self._inversion_on(path)

    def _prepare_field(self, path, speed: float) -> None:
        """The mounted field path's first step, computed before it: the margins it checks (tens of
        ms), the preview's sums along ``path`` and, about a nominal, the slip response and the
        nominal's feed-forward tables of both designs, with and without the slip's columns
        (about 15 ms each)."""
        self.margins(speed)
        if path is None:
            return
        designs = [self.field_gains(speed)]
        if self.params.precise_rate_scale != 1.0:
            designs.append(self.field_gains(speed, True))
        for (_, _, g, *_), slip, step in designs:
            self._field_tables(path, step, g, slip)
        if not self._inversion_on(path):
            return
        slip = self._slip_nominal_on(path)
        rho, heading_weight = self.field_rate_weight(), self.params.heading_weight + self.params.crab_weight
        for rate_weight in dict.fromkeys((rho, rho * self.precise_scale(speed))):
            for coeffs in ((None, (0.0,) * 8) if slip else (None,)):
                self._nominal_feedforward(path, 0.0, speed, rate_weight, heading_weight, coeffs)

    def _slip_response(self, path):
        """The nominal's slip response (:func:`~.inversion.slip_response_for`), held for the path."""
        held = self._slip_response_held
        if held is None or held[0] is not path:
            held = self._slip_response_held = (path, slip_response_for(
                path, self.implement, self.geometry.wheelbase, self.geometry.steering_limit))
        return held[1]

    def _slip_nominal_on(self, path) -> bool:
        """Whether the estimated slip enters the nominal (``slip_nominal`` with ``slip_preview``, a
        mounted implement, a slip response that exists; decided once per path)."""
        if not (self.params.slip_nominal and self.params.slip_preview) or self.implement.towed is not None:
            return False
        cached = self._slip_choice
        if cached is not None and cached[0] is path:
            return cached[1]
        try:
            self._slip_response(path)
            on = True
        except ValueError:  # the nominal exists (the caller checked) but a perturbed one does not
            on = False
        self._slip_choice = (path, on)
        return on

    def _slip_coefficients(self, est) -> tuple:
        """c_R (4) then c_F (4) of :data:`~.inversion.SLIP_BASIS` from the estimator's slip model
        β = b + k a, a = g (n_y cos θ − n_x sin θ) − v² tan δ / L."""
        nx, ny = est.terrain
        v2_l = est.speed * est.speed / self.geometry.wheelbase
        k_r, k_f = est.rear_gain, est.front_gain
        return (est.rear_offset, k_r * GRAVITY * ny, -k_r * GRAVITY * nx, -k_r * v2_l,
                est.front_offset, k_f * GRAVITY * ny, -k_f * GRAVITY * nx, -k_f * v2_l)

    def _nominal_gains(self, speed: float, step: float, rate_weight: float, heading_weight: float) -> np.ndarray:
        """The preview gains of the nominal's command changes (:func:`nominal_gains`) of this law's
        model."""
        return nominal_gains(self.geometry.wheelbase, self.implement.longitudinal, self.implement.lateral, speed,
                             self.actuator.time_constant, step, self.params.preview, rate_weight, heading_weight)

    def _nominal_du(self, K: np.ndarray, f_r_sum: float, x: tuple, nominal: tuple, ff: float, e_i: float) -> float:
        """Δu regulating about ``nominal`` (:meth:`_nominal_state`), x = (y, θ̃, δ, u_prev): −K (x − x*)
        − ``ff`` (the nominal's previewed changes), and with ``output_correction`` the linear model's
        e_I of the deviation, (y − y*) + I_s (θ̃ − θ̃*), corrected by the measured ``e_i`` (the
        nominal's e_I is 0). Written out for the four states: it runs twice per field step (the
        towed law's five-state twin, :meth:`TowedPreview._towed_nominal_du`, sums over its state)."""
        y, th, d, u = x
        y_n, th_n, _, d_n, u_n = nominal
        dy, dth = y - y_n, th - th_n
        du = -ff - _feedback(K, dy, dth, d - d_n, u - u_n)
        if self.params.output_correction:
            du -= f_r_sum * (dy + self.implement.longitudinal * dth - e_i)
        return du

    def _rate_limited(self, du: float) -> tuple[float, Status, str]:
        """The held command moved by ``du``, the change bounded by the steering's rate limit over
        one control period."""
        max_du = self.actuator.rate_limit * self.control_period
        detail = ""
        if abs(du) > max_du:
            du = math.copysign(max_du, du)
            detail = "command change limited to the steering rate"
        return self._last + du, Status.OK, detail

    # ---- field grade: an estimator's slip model previewed, the dead time compensated ------------

    def _heading_samples(self, path, step: float) -> tuple[np.ndarray, np.ndarray]:
        """cos and sin of the path's heading on the curvature grid (cached per path)."""
        start, grid = self._curvature_grid(path, step)
        key = (id(path), step)
        if self._heading_key != key:
            heading = path.sample(start + step * np.arange(len(grid)))["heading"]
            self._heading_grid = (np.cos(heading), np.sin(heading))
            self._heading_key = key
        return self._heading_grid

    def _predicted_state(self, obs: Observation) -> tuple[float, float, float, float]:
        """(X, Y, θ, δ) of O when the command computed now reaches the wheels."""
        est = obs.estimate
        compensate = self.params.delay_compensation == "auto"
        if est is not None:
            return est.ahead() if compensate else (est.x, est.y, est.heading, est.steering)
        # no estimator: from the raw fix over its age and the dead time, with the commands sent
        if self._predictor is None:
            self._predictor = Predictor(self.geometry.wheelbase, self.actuator, limit=self.geometry.steering_limit)
        t_fix = obs.time - min(max(obs.measurement_age, 0.0), 2.0)
        return self._predictor.run(obs.position_x, obs.position_y, obs.heading, obs.steering_measured, t_fix,
                                   obs.time + self.actuator.dead_time, obs.speed, None, (0.0, 0.0))

    def field_rate_weight(self) -> float:
        """ρ of the field path: ``rate_weight`` is for a 0.5 rad/s actuator; a slower one gets
        ρ (0.5 / δ̇_max)², the same command rates relative to its limit (0.25 rad/s: 4 ρ)."""
        return self.params.rate_weight * max(1.0, (0.5 / self.actuator.rate_limit) ** 2)

    def margins(self, speed: float = 1.0) -> dict[str, float]:
        """Stability margins of the field path's loop (the LQ loop broken at the command, on the
        state predicted over the dead time), computed from its model:

        - ``delay_margin`` (s): the extra delay the loop stands before it goes unstable (phase
          margin / crossover); the dead time itself is compensated, so this is what a wrong dead
          time, a late fix or a prediction error may add;
        - ``uncompensated_delay`` (s): what the law does not compensate (all of the dead time when
          ``delay_compensation = "off"``);
        - ``rate_safe_error`` (m): the largest initial implement error the linear loop corrects
          without asking more than the rate limit (beyond it the loop is not linear any more);
        - ``precise_delay_margin``, ``precise_rate_safe_error``: the same of the precise design
          alone (equal to the above when ``precise_rate_scale`` is 1);
        - ``blend_rate_safe_error`` (m): the largest error e for which the blend asks no more than
          the rate limit, taken statically: e ((1 − λ(e)) / r_margin + λ(e) / r_precise) ≤ 1 for
          every error up to e (λ(e) the band's share, r the two rate-safe errors). The precise
          design acts alone only below the band's lower edge, so the blend's is the margin
          design's unless the precise design is too fast for the band. A bound for the linear
          loop: past it the rate limit clips some steps' changes, which :meth:`blend_settles` checks;
        - ``blend_settle_error`` (m): the smallest of ten initial errors up to ``margin_error``
          (or the band's upper edge if larger) from which the blend with the rate limit in the
          loop does not correct as the linear blend does (:meth:`blend_settles`); inf when it does
          from all of them (computed only when ``blend_rate_safe_error`` is below the band);
        - ``precise_rate_scale``: ρ's factor of the precise design at this speed
          (:meth:`precise_scale`).

        Computed once per model speed (:meth:`prepare` does it before the first step: it takes
        tens of ms, which a control step cannot spare)."""
        v, _ = self.model_speed(speed)
        cached = self._margins.get(v)
        if cached is None:
            cached = self._margins[v] = self._compute_margins(speed, v)
        return dict(cached)

    def _compute_margins(self, speed: float, v: float) -> dict[str, float]:
        delay, rate_safe = self._loop_margins(self.field_gains(speed), v)
        precise_delay, precise_safe, blend_safe = delay, rate_safe, rate_safe  # one design
        settle = math.inf
        if self.params.precise_rate_scale != 1.0:
            precise_delay, precise_safe = self._loop_margins(self.field_gains(speed, True), v)
            lower, upper = self.params.precise_band
            errors = np.linspace(0.0, upper, 1001)[1:]
            share = np.clip((upper - errors) / (upper - lower), 0.0, 1.0)
            over = np.flatnonzero(errors * ((1.0 - share) / rate_safe + share / precise_safe) > 1.0)
            if over.size:
                blend_safe = float(errors[over[0]])
                settle = self.blend_settles(speed)
        compensate = self.params.delay_compensation == "auto"
        return {"delay_margin": delay, "uncompensated_delay": 0.0 if compensate else self.actuator.dead_time,
                "rate_safe_error": rate_safe, "rate_weight": self.field_rate_weight(),
                "precise_delay_margin": precise_delay, "precise_rate_safe_error": precise_safe,
                "blend_rate_safe_error": blend_safe, "blend_settle_error": settle,
                "precise_rate_scale": self.precise_scale(speed)}

    def blend_settles(self, speed: float = 1.0, distance: float = 60.0) -> float:
        """The smallest of the initial implement errors checked (m) from which the blend, with the
        rate limit in the loop, does not correct as the linear blend does; inf if it does from all.

        The law's linear model (``_model``, the state predicted over the dead time) is run from
        y = e₀ (θ̃, δ, u at rest) with Δu = −((1 − λ(e)) K_margin + λ(e) K_precise) x, λ(e) the
        band's share (the ramp left out: the precise design at once), once as it is and once with
        Δu clipped to the rate limit, over ``distance`` m (the model is in distance), from ten
        errors evenly spaced up to ``margin_error`` or the band's upper edge, whichever is larger
        (0.008 m apart by default). The clipped run corrects as the linear one does when its
        largest |e| over the last 10 m exceeds the linear run's by at most 5 % of e₀ and its
        largest |e| overall the linear run's by at most 10 % of e₀ (no overshoot, no limit cycle
        from the clipped steps; where nothing is clipped the two runs are the same).
        """
        (K_m, *_), _, step = self.field_gains(speed)
        (K_p, *_), _, _ = self.field_gains(speed, True)
        v, _ = self.model_speed(speed)
        A, B, _, C = _model(self.geometry.wheelbase, self.implement, v, self.actuator.time_constant, step)
        max_du = self.actuator.rate_limit * self.control_period
        lower, upper = self.params.precise_band
        key = (K_m.tobytes(), K_p.tobytes(), A.tobytes(), B.tobytes(), C.tobytes(), max_du, lower, upper,
               self.params.margin_error, int(distance / step), int(10.0 / step))
        cached = _SETTLE_CACHE.get(key)
        if cached is None:
            if len(_SETTLE_CACHE) >= 64:
                _SETTLE_CACHE.clear()
            cached = _SETTLE_CACHE[key] = _settle_error(K_m, K_p, A, B, C, max_du, lower, upper,
                                                        self.params.margin_error, key[-2], key[-1])
        return cached

    def _loop_margins(self, gains, speed: float) -> tuple[float, float]:
        """(delay margin (s), rate-safe error (m)) of one design's loop (:meth:`margins`)."""
        (K, *_), _, step = gains
        A, B, _, C = _model(self.geometry.wheelbase, self.implement, speed, self.actuator.time_constant, step)
        delay_margin = _delay_margin(K, A, B, step / speed)
        Acl = A - np.outer(B, K)
        x = np.array([1.0, 0.0, 0.0, 0.0])  # 1 m of implement error (y = 1)
        peak_du = 0.0
        for _ in range(int(60.0 / step)):
            du = -float(K @ x)
            peak_du = max(peak_du, abs(du))
            x = Acl @ x
        rate_safe = self.actuator.rate_limit * self.control_period / peak_du if peak_du > 0 else math.inf
        return delay_margin, rate_safe

    def _start_up_check(self, speed: float) -> str:
        """'' if the margins hold, else what does not (said once, at the first field step)."""
        m = self.margins(speed)
        problems = []
        if m["delay_margin"] <= m["uncompensated_delay"] + 0.05:
            problems.append(f"delay margin {m['delay_margin']:.2f} s does not cover the uncompensated "
                            f"{m['uncompensated_delay']:.2f} s plus a 0.05 s fix age")
        if m["rate_safe_error"] < self.params.margin_error:
            problems.append(f"the rate limit binds for implement errors over {m['rate_safe_error']:.3f} m")
        if self.params.precise_rate_scale != 1.0:
            if m["precise_delay_margin"] <= m["uncompensated_delay"] + 0.05:
                problems.append(f"the precise design's delay margin {m['precise_delay_margin']:.2f} s does not "
                                f"cover the uncompensated {m['uncompensated_delay']:.2f} s plus a 0.05 s fix age")
            if m["blend_settle_error"] <= self.params.margin_error:
                problems.append(f"with the precise design blended in, the rate-limited loop does not settle from "
                                f"implement errors of {m['blend_settle_error']:.3f} m (precise_band "
                                f"{self.params.precise_band}, precise_rate_scale {m['precise_rate_scale']:.3f})")
        if not problems:
            return ""
        text = "optimal_preview: no stability margin guaranteed: " + "; ".join(problems)
        warnings.warn(text, RuntimeWarning, stacklevel=4)
        return text

    def precise_scale(self, speed: float) -> float:
        """ρ's factor of the precise design at ``speed`` (m/s): ``precise_rate_scale``, raised where
        its loop would keep less than ``precise_delay_margin`` of delay margin (:func:`precise_factor`
        at the speed rounded up to 0.1 m/s: the margin falls with the speed, so it holds at
        ``speed`` too; 1 with ``precise_rate_scale = 1``, one design)."""
        p = self.params
        if p.precise_rate_scale == 1.0:
            return 1.0
        last = self._precise_last
        if speed == last[0]:  # (every step asks for the same speed's)
            return last[1]
        v, _ = self.model_speed(speed)
        # the factor of the next 0.1 m/s up (the margin falls with the speed: it holds at v too),
        # so that a measured speed (replay) does not ask for a new bisection every mm/s
        grid = round(math.ceil(v * 10.0 - 1e-9) / 10.0, 1)
        factor = self._precise_factors.get(grid)
        if factor is None:
            if len(self._precise_factors) >= 16:
                self._precise_factors.clear()
            factor = self._precise_factors[grid] = precise_factor(
                self.geometry.wheelbase, self.implement.longitudinal, self.implement.lateral, grid,
                self.actuator.time_constant, self.model_step(grid), p.preview,
                self.field_rate_weight(), p.heading_weight + p.crab_weight, p.use_curvature, p.precise_rate_scale,
                p.precise_delay_margin)
        self._precise_last = (speed, factor)
        return factor

    def field_gains(self, speed: float, precise: bool = False):
        """The field path's gains (heading weight + crab weight) and the slip gains, per speed:
        the margin design's (ρ), or with ``precise`` the precise design's (ρ f, f :meth:`precise_scale`).
        The bend weights of the lever are brought to this speed's step on every call, a cached
        entry's included (another speed's query, e.g. :meth:`margins`, may have moved them)."""
        v, step = self.model_speed(speed)
        key = (v, precise)
        cached = self._field_gains.get(key)
        if cached is not None:
            return cached
        p = self.params
        rate_weight = self.field_rate_weight() * (self.precise_scale(speed) if precise else 1.0)
        args = (self.geometry.wheelbase, self.implement.longitudinal, self.implement.lateral, v,
                self.actuator.time_constant, step, p.preview, rate_weight)
        gains = preview_gains(*args, p.heading_weight + p.crab_weight, p.use_curvature)
        out = (gains, slip_gains(*args, p.heading_weight, p.crab_weight), step)
        if len(self._field_gains) >= 8:  # a few speeds: the schedule of a run
            self._field_gains.clear()
        self._field_gains[key] = out
        return out

    def precise_share(self, e_i: float) -> float:
        """λ of the step (module docstring): the precise design's share for an estimated implement
        error ``e_i``, bounded by the last step's λ plus one control period's rise."""
        p = self.params
        if p.precise_rate_scale == 1.0:
            return 0.0
        if not math.isfinite(e_i):  # no error to judge by: the margin design, and the ramp from 0
            self._precise = 0.0
            return 0.0
        lower, upper = p.precise_band
        target = min(max((upper - abs(e_i)) / (upper - lower), 0.0), 1.0)
        rise = self.control_period / p.precise_ramp if p.precise_ramp > 0.0 else 1.0
        self._precise = min(target, self._precise + rise)
        return self._precise

    def _steer_field(self, obs: Observation) -> tuple[float, Status, str]:
        path, held = obs.path, self._plan
        if held is not None and held[0] is path and held[1] == obs.speed and self._model_speed_last[0] == obs.speed:
            margin, precise, plan = held[2], held[3], held[4]  # (the last step's speed, nothing asked since)
        else:
            try:
                margin = self.field_gains(obs.speed)
                precise = self.field_gains(obs.speed, True) if self.params.precise_rate_scale != 1.0 else margin
            except np.linalg.LinAlgError as exc:
                return self._last, Status.INVALID_INPUT, f"no LQ solution at {obs.speed} m/s ({exc}): holding"
            plan = self._nominal_plan(path, obs.speed, margin, precise)
        est = obs.estimate
        start_up = ""
        if not self._primed:  # the command in force when the law takes over (a moving start)
            self._primed = True
            if est is not None and math.isfinite(est.last_command):
                self._last = min(max(est.last_command, -self.geometry.steering_limit), self.geometry.steering_limit)
            start_up = self._start_up_check(obs.speed)
        i_s, i_y = self.implement.longitudinal, self.implement.lateral
        x, y_w, heading, d = self._predicted_state(obs)
        # the foot points moved by the displacement along the path's tangent at the current one
        # (both in one call: path.feet_near, observation.local_projection's foot_near twice)
        th_now = obs.heading - obs.heading_error
        ahead = (x - obs.position_x) * math.cos(th_now) + (y_w - obs.position_y) * math.sin(th_now)
        cos_h, sin_h = math.cos(heading), math.sin(heading)
        s_o, y, th_path, _, s_i, e_i, _, _ = path.feet_near(x, y_w, obs.s + ahead, x + i_s * cos_h - i_y * sin_h,
                                                            y_w + i_s * sin_h + i_y * cos_h, obs.implement_s + ahead)
        th = math.remainder(heading - th_path, math.tau)
        u = self._last
        coeffs = None
        if plan is not None and est is not None:
            coeffs = self._slip_coefficients(est)
            if not (any(coeffs) and plan.response is not None):  # no slip estimated, or no slip nominal
                coeffs = None
        if plan is not None and (coeffs is not None or est is None or not self.params.slip_preview):
            du = self._planned_du(plan, (y, th, d, u), s_o, th_path, e_i, coeffs)
        else:
            du = self._general_du(obs, margin, precise, ahead, (y, th, d, u, s_o, th_path, e_i))
        command, status, detail = self._rate_limited(du)
        detail = start_up or detail
        if self._predictor is not None and est is None:
            limit = self.geometry.steering_limit
            self._predictor.command(obs.time, min(max(command, -limit), limit))
            self._predictor.forget_before(obs.time - 3.0)
        return command, status, detail

    def _nominal_plan(self, path, speed: float, margin, precise) -> _Plan | None:
        """What a field step about the nominal reads that depends on the path and the speed alone,
        gathered once per path, speed and pair of designs (:meth:`field_gains`' entries): the
        nominal's rows and grid, the model's half step and lag, the slip response's rows (None
        without the slip nominal), both designs' K and Σ f_r in one array, and their feed-forward
        tables without and with the slip's columns (:meth:`_feedforward_table`); None where the
        steps do not regulate about the nominal (:meth:`_inversion_on`)."""
        held = self._plan
        if held is not None and held[0] is path and held[1] == speed and held[2] is margin and held[3] is precise:
            return held[4]
        plan = None
        if self._inversion_on(path):
            nominal = self._nominal(path)
            v, step = self.model_speed(speed)
            slip = self._slip_nominal_on(path)
            response = self._slip_response(path) if slip else None
            rho, heading_weight = self.field_rate_weight(), self.params.heading_weight + self.params.crab_weight
            rates = (rho, rho * self.precise_scale(speed))
            tables = {flag: [self._feedforward_table(path, speed, r, heading_weight, flag) for r in rates]
                      for flag in ((False, True) if slip else (False,))}
            gains = np.array([*margin[0][0].tolist(), margin[0][4], *precise[0][0].tolist(), precise[0][4]])
            plan = _Plan(nominal._table, *nominal._grid, float(0.5 * margin[2]), float(v * self.actuator.time_constant),
                         None if response is None else (response._flat, float(response.start), float(response.step)),
                         gains, tables, bool(self.params.output_correction))
        self._plan = (path, speed, margin, precise, plan)
        return plan

    def _planned_du(self, plan: _Plan, x: tuple, s_o: float, th_path: float, e_i: float, coeffs: tuple | None) -> float:
        """Δu of a field step about the nominal from its :meth:`_nominal_plan` (the same numbers as
        :meth:`_general_du`, in one compiled call: the nominal state, its heading error, both
        designs' Δu blended, :func:`.kernels.nominal_step`); x = (y, θ̃, δ, u_prev) predicted,
        ``coeffs`` the slip's (or None)."""
        table, start, step, half, lag, response, gains, tables, correct = plan
        share = self.precise_share(e_i)
        y, th, d, u = x
        if coeffs is None:
            (at_m, margin), (at_p, precise) = tables[False]
            return self._step(table, start, step, s_o, half, lag, NO_RESPONSE, 0.0, 1.0, False, *_NO_COEFFS, th_path,
                              gains, at_m, margin, at_p, precise, share, y, th, d, u, e_i, self.implement.longitudinal,
                              correct)
        (at_m, margin), (at_p, precise) = tables[True]
        return self._step(table, start, step, s_o, half, lag, *response, True, *coeffs, th_path, gains, at_m, margin,
                          at_p, precise, share, y, th, d, u, e_i, self.implement.longitudinal, correct)

    def _general_du(self, obs: Observation, margin, precise, ahead: float, x: tuple) -> float:
        """Δu of a field step (both designs blended, :meth:`_field_du`) where :meth:`_planned_du`
        does not apply: the curvature preview (no nominal), or about the nominal with the slip
        preview's sums instead of the slip nominal; x = (y, θ̃, δ, u_prev, s of O's foot point,
        the path's heading there, e_I), predicted; ``ahead`` the foot point's move along the path
        over the prediction."""
        path, est, i_s = obs.path, obs.estimate, self.implement.longitudinal
        y, th, d, u, s_o, th_path, e_i = x
        nominal = None
        coeffs = None
        if self._inversion_on(path):
            if est is not None:
                coeffs = self._slip_coefficients(est)
                if not (any(coeffs) and self._slip_nominal_on(path)):  # no slip estimated, or no slip nominal
                    coeffs = None
            nominal = self._nominal_state(path, s_o, th_path, obs.speed, margin[2], coeffs)
        elif self._steady_map_on():  # the exact steady state of this curvature onto the linear model's
            dy, dd = steady_state_shift(lever_curvature(obs, ahead, i_s), self.geometry.wheelbase, self.implement)
            y, d, u = y - dy, d - dd, u - dd
        state = (y, th, d, u, s_o, e_i, nominal, coeffs)
        share = self.precise_share(e_i)
        rho = self.field_rate_weight()
        du = 0.0 if share >= 1.0 else self._field_du(obs, margin, state, rho)
        if share > 0.0:
            du = (1.0 - share) * du + share * self._field_du(obs, precise, state, rho * self.precise_scale(obs.speed))
        return du

    def _field_du(self, obs: Observation, gains, state: tuple, rate_weight: float) -> float:
        """Δu of one design (its gains as :meth:`field_gains` gives them, its ρ ``rate_weight``) on
        the predicted, mapped state (y, θ̃, δ, u_prev, s of O's foot point, e_I, the nominal's
        x* or None): feedback, curvature preview (or the nominal's), slip preview, output
        correction."""
        (K, n0, g, const, f_r_sum, _), slip, step = gains
        y, th, d, u, s_o, e_i, nominal, coeffs = state
        path, est = obs.path, obs.estimate
        if nominal is not None:  # about the nominal motion: its feed-forward instead of the curvature's
            ff = self._nominal_feedforward(path, s_o, obs.speed, rate_weight,
                                           self.params.heading_weight + self.params.crab_weight, coeffs)
            du = self._nominal_du(K, f_r_sum, (y, th, d, u), nominal, ff, e_i)
            if est is not None and self.params.slip_preview and coeffs is None:  # (with coeffs: in the nominal)
                du -= self._slip_term(est, self._field_tables(path, step, g, slip), s_o, step)
            return du
        tables = self._field_tables(path, step, g, slip)
        du = -_feedback(K, y, th, d, u) - const
        if self.params.use_curvature:
            du -= self._table_at(tables, "curvature", path, s_o, step, n0, g)
        if est is not None and self.params.slip_preview:
            du -= self._slip_term(est, tables, s_o, step)
        if self.params.output_correction:
            j0, omega = self._bend_weights
            bend = self._table_at(tables, "bend", path, s_o, step, j0, omega) if omega.any() else 0.0
            du -= f_r_sum * (y + self.implement.longitudinal * th + self.implement.lateral - bend - e_i)
        return du

    def _steady_map_on(self) -> bool:
        """Whether the field path maps the exact steady state (``steady_map``; "auto": for a working
        point ahead of the rear axle, where it was measured to help: behind it, the mean curvature
        under the lever ramps in before the working point reaches the arc)."""
        return steady_map_enabled(self.params.steady_map, self.implement.longitudinal > 0.0)

    def _field_tables(self, path, step: float, g: np.ndarray, slip) -> dict:
        """Every sum the field path needs, precomputed along the path's grid (cached per path and
        gains): T[i] = Σ_k w_k q[i + k] for the curvature preview (w = g), the bend (w = ω) and the
        slip channels (w = f_w, f_y, f_θ; q = c, cos θ_Γ, sin θ_Γ). A step then reads two entries
        per sum instead of a dot product over the window; the interpolated read is the same sum."""
        key = (id(path), step, id(g))
        cached = self._tables.get(key)
        if cached is not None and cached[0] is g and cached[1] is path:  # the entry holds both: no id reuse
            return cached[2]
        start, grid = self._curvature_grid(path, step)
        cos_g, sin_g = self._heading_samples(path, step)

        def corr(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
            return np.correlate(values, weights, "valid") if len(weights) <= len(values) else np.zeros(0)

        tables = {"start": start, "curvature": corr(grid, g).tolist(),
                  "bend": corr(grid, self._bend_weights[1]).tolist()}
        # per grid point, the nine slip sums (c, cos, sin for each channel) as plain floats
        columns = [corr(q, f) for f in slip for q in (grid, cos_g, sin_g)]
        n = min(len(c) for c in columns)
        tables["slip"] = list(zip(*(c[:n].tolist() for c in columns)))
        tables["slip_sums"] = tuple(float(np.sum(f)) for f in slip)
        if len(self._tables) >= 4:  # the two designs' of one path (and step)
            self._tables.clear()
        self._tables[key] = (g, path, tables)
        return tables

    def _table_at(self, tables: dict, name: str, path, s: float, step: float, first: int,
                  weights: np.ndarray) -> float:
        """Σ_k w_k c(s + (first + k) h), read from a table (linear interpolation in s, as
        ``_weighted_curvature``); summed directly off the grid."""
        table = tables[name]
        pos = (s + first * step - tables["start"]) / step
        i = int(pos)
        if i < 0 or i + 1 >= len(table):
            return float(weights @ path.curvature_array(s + step * np.arange(first, first + len(weights))))
        f = pos - i
        return (1.0 - f) * table[i] + f * table[i + 1]

    def _slip_term(self, est, tables: dict, s: float, step: float) -> float:
        """Σ f_w,i (β_R − β_F)_i / L + Σ f_y,i β_R,i − Σ f_θ,i β_R,i over the preview, β_i from the
        estimator's slip model b + k a(s_i), a = g (n_y cos θ_Γ − n_x sin θ_Γ) − v² c along the path."""
        rows = tables["slip"]
        i = int(round((s - tables["start"]) / step))
        if i < 0 or i >= len(rows):
            return 0.0
        wc, wcos, wsin, yc, ycos, ysin, tc, tcos, tsin = rows[i]
        sum_w, sum_y, sum_t = tables["slip_sums"]
        nx, ny = est.terrain
        g_ny, g_nx, v2 = GRAVITY * ny, GRAVITY * nx, est.speed * est.speed
        a_w = g_ny * wcos - g_nx * wsin - v2 * wc  # Σ f_w,i a_i
        a_y = g_ny * ycos - g_nx * ysin - v2 * yc
        a_t = g_ny * tcos - g_nx * tsin - v2 * tc
        b_r, k_r, b_f, k_f = est.rear_offset, est.rear_gain, est.front_offset, est.front_gain
        w_term = ((b_r - b_f) * sum_w + (k_r - k_f) * a_w) / self.geometry.wheelbase
        return w_term + (b_r * sum_y + k_r * a_y) - (b_r * sum_t + k_r * a_t)
