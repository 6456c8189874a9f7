"""Stable inversion: the nominal motion that keeps the working point exactly on the path.

A rigid body whose axle A cannot slide carries a point Q at (l_x, l_y) in its frame (l_x ahead
of the axle, l_y to the left). Q moves sideways only through the body's rotation: the component
of Q's velocity normal to the heading θ is θ̇ l_x, whatever l_y. With Q on a given curve, its
velocity dQ/dσ known along a parameter σ::

    dθ/dσ = n(θ) · dQ/dσ / l_x,     n(θ) = (−sin θ, cos θ)
    A = Q − R(θ) (l_x, l_y),        dA/dσ · t(θ) = t(θ) · dQ/dσ + l_y dθ/dσ

(for Q on the path, n(θ) · dQ/dσ = −sin(θ − ψ), ψ the path's heading). These are the body's zero
dynamics. With Q ahead of the axle (l_x > 0) they are stable forwards; behind it (l_x < 0)
unstable forwards and stable backwards, as a trailer pushed in reverse: no causal law keeps a rear
working point on a curving path exactly, and the bounded solution starts turning before the curve.
Integrated in its stable direction from the straight beyond the path's far end (behind) or before
its start (ahead), where the body is at rest on the line, the solution is the unique bounded one
(Devasia, Chen & Paden 1996, "Nonlinear inversion-based output tracking", IEEE TAC 41(7)): the
nominal that the offline optimum approaches on a noise-free plant.

- **Mounted implement**: one stage, the robot with Q = P at (I_s, I_y) and A = O, the rear axle.
- **Towed implement** (:mod:`offset_tracking.plant.towed`): two. The implement, with Q = P at
  (w_x, w_y) from its wheel axle W, gives θ_2 and the hitch's curve H = W + d t(θ_2); then the
  tractor, with Q = H at (h_x, h_y) from O, gives θ and O.

O's curvature κ_O = (dθ/dσ) / (dO/dσ · t(θ)) gives the steering δ* = arctan(L κ_O), and O's foot
point on the path its lateral offset y* and, with the path's heading there, the heading error θ̃*
(and the implement's θ̃_2*).
:func:`stable_inversion` returns them as tables over O's arc length, which a law reads as the
nominal state to regulate about and δ* as its steering feed-forward. Units: m, rad, 1/m; the path's
frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


from ..geometry.path import Path
from ..plant.vehicle import Implement
from .kernels import NO_RESPONSE, grid_index, kernel
from .observation import local_projection

__all__ = ["Nominal", "SlipResponse", "SLIP_BASIS", "stable_inversion", "nominal_for", "slip_response",
           "slip_response_for"]


#: rad per metre of the axle's travel: a nominal steering steeper than this is a steering step
#: (0.05 rad within one 5 cm sample; 1 rad/s at 1 m/s, twice a fast actuator's rate limit), which
#: ``feedforward = "auto"`` does not follow. The library's smooth nominals stay below 0.41 rad/m; a
#: towed implement behind a curvature step asks for 3–6 rad/m.
STEP_SLOPE = 1.0




@dataclass(frozen=True, eq=False)
class Nominal:
    """The nominal motion on a uniform grid of O's arc length s (``start + step k``).

    Attributes
    ----------
    start, step : float
        m: the grid's first arc length and its spacing.
    lateral : numpy.ndarray
        y*(s), m: O's signed offset from the path at its foot point (left-positive).
    heading : numpy.ndarray
        θ*(s), rad: the tractor's (robot's) heading, in the path's frame (unwrapped along it): its
        heading error θ̃* is θ* minus the path's heading at s (:meth:`at`; a table of θ̃* would
        smear the kink the path's heading has at a curvature step).
    steering : numpy.ndarray
        δ*(s), rad: the steering angle of O's nominal curvature (within the steering limit).
    steering_slope : numpy.ndarray
        dδ*/dℓ, rad/m, ℓ the distance O travels (not its foot point's arc length s): for the
        command that leads a lagged actuator, u* = δ* + v τ dδ*/dℓ.
    advance : numpy.ndarray
        ds/dℓ: how far O's foot point moves along the path per metre O travels (1/(1 − c y*) on
        an arc with the heading along it: 1.22 for O 0.92 m inside an R 5 m arc).
    implement_heading : numpy.ndarray
        θ_2*(s), rad: a towed implement's heading, as ``heading`` (θ* when mounted).
    clipped : bool
        Whether δ* had to be clipped at the steering limit somewhere.

    The arrays are read-only: one nominal is shared by every law on its path (:func:`nominal_for`).
    """

    start: float
    step: float
    lateral: np.ndarray
    heading: np.ndarray
    steering: np.ndarray
    steering_slope: np.ndarray
    advance: np.ndarray
    implement_heading: np.ndarray
    clipped: bool

    def __post_init__(self) -> None:
        for name in ("lateral", "heading", "steering", "steering_slope", "advance", "implement_heading"):
            getattr(self, name).setflags(write=False)
        # the rows as one array, for the compiled per-step reads (:func:`.kernels.nominal_state`)
        object.__setattr__(self, "_table", np.ascontiguousarray(np.vstack(
            [self.lateral, self.heading, self.implement_heading, self.steering, self.steering_slope, self.advance]),
            dtype=float))
        object.__setattr__(self, "_state", kernel("nominal_state"))
        object.__setattr__(self, "_grid", (float(self.start), float(self.step)))  # (floats: one compiled version)

    def at(self, s: float, path_heading: float) -> tuple[float, float, float, float]:
        """(y*, θ̃*, θ̃_2*, δ*) at O's arc length ``s``, the heading errors off ``path_heading``
        (the path's heading at s, rad) (linear interpolation; the end values beyond the grid, where
        the path runs straight and the nominal is at rest)."""
        y, theta, theta_2, d, _, _ = self.state(s, 0.0, 0.0)
        return y, math.remainder(theta - path_heading, math.tau), math.remainder(theta_2 - path_heading, math.tau), d

    def state(self, s: float, half_step: float, lag: float, response: SlipResponse | None = None,
              coeffs: tuple | None = None) -> tuple[float, float, float, float, float, float]:
        """(y*, θ*, θ_2*, δ*, u*, Δθ*) at O's arc length ``s`` (:func:`.kernels.nominal_state`):
        the headings unwrapped, u* = δ* + ``lag`` dδ*/dℓ at s − ``half_step`` ds/dℓ; with the slip
        ``response`` and its ``coeffs`` (c_R,0..3, c_F,0..3), its first-order change added (Δθ*
        that of both headings, not added)."""
        start, step = self._grid
        s, half_step, lag = float(s), float(half_step), float(lag)  # (an int would compile another version)
        if response is None or coeffs is None:
            return self._state(self._table, start, step, s, half_step, lag, NO_RESPONSE, 0.0, 1.0, False,
                               0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        return self._state(self._table, start, step, s, half_step, lag, response._flat, float(response.start),
                           float(response.step), True, *coeffs)

    def _index(self, s: float) -> tuple[int, float]:
        return grid_index(s, self.start, self.step, len(self.lateral))

    @property
    def steps(self) -> bool:
        """Whether δ* has a steering step somewhere (|dδ*/dℓ| above :data:`STEP_SLOPE`)."""
        return bool(np.max(np.abs(self.steering_slope), initial=0.0) > STEP_SLOPE)

    def advance_at(self, s: float) -> float:
        """ds/dℓ at O's arc length ``s`` (linear interpolation)."""
        i, f = self._index(s)
        return (1.0 - f) * self.advance[i] + f * self.advance[i + 1]

    def command_at(self, s: float, lag: float) -> float:
        """u*(s) = δ*(s) + ``lag`` dδ*/dℓ at one arc length (:meth:`command`)."""
        return self.state(s, 0.0, lag)[4]

    @property
    def grid(self) -> np.ndarray:
        """The tables' arc lengths s (m), ``start + step k``."""
        return self.start + self.step * np.arange(len(self.steering))

    def command(self, s: np.ndarray, lag: float) -> np.ndarray:
        """u*(s) = δ*(s) + ``lag`` dδ*/dℓ at many arc lengths (``lag`` = v τ, m, v O's speed: the
        command that leads a first-order actuator onto δ*); the end values beyond the grid."""
        grid = self.grid
        return np.interp(s, grid, self.steering) + lag * np.interp(s, grid, self.steering_slope)


_MAX_PARTS = 50


def _sub_steps(step: float, speed: float, lever: float) -> int:
    """RK4 sub-steps per sample of ``step`` for Q moving ``speed`` per σ on a lever of x-part
    ``lever`` (m): h |Q'| / |l_x| at most 0.5; more than :data:`_MAX_PARTS` means the lever's limit."""
    return math.ceil(2.0 * step * speed / abs(lever)) if lever != 0.0 else _MAX_PARTS + 1


def _body_on_curve(sigma: np.ndarray, qx: np.ndarray, qy: np.ndarray, vx: np.ndarray, vy: np.ndarray,
                   lever: tuple[float, float], slip: np.ndarray | None = None, parts: int | None = None):
    """One stage (module docstring): the body whose point at ``lever`` = (l_x, l_y) is at (qx, qy)
    with velocity (vx, vy) per unit σ, on the samples ``sigma`` (uniform, straight at both ends).
    ``slip``: the axle's sideslip β on the samples (rad; its velocity along θ + β): the zero dynamics
    are then those of the lever seen from the velocity's direction, R(−β) l (its x-part
    l_x cos β + l_y sin β; ``parts``, its RK4 sub-steps per sample, else from the lever). Returns θ,
    dθ/dσ, the axle's (x, y) and its speed along θ + β per unit σ."""
    if slip is not None and np.any(slip):
        return _body_with_slip(sigma, qx, qy, vx, vy, lever, slip, parts)
    l_x, l_y = lever
    step = float(sigma[1] - sigma[0])
    size = np.hypot(vx, vy)
    # sub-steps where the lever is short: h |Q'| / |l_x| at most 0.5 (RK4's stability needs < 2.8);
    # below a lever of 2 mm (more than 50 sub-steps) the body is taken to head along Q's velocity at
    # once, the lever's limit (an error of the order of the lever)
    parts = _sub_steps(step, float(np.max(size)), l_x)
    if l_x == 0.0 or parts > _MAX_PARTS:  # Q on the axle: the body heads along Q's velocity
        theta = np.unwrap(np.arctan2(vy, vx))
        dtheta = np.gradient(theta, sigma)
    else:  # classical Runge-Kutta over the samples, in the stable direction
        order = slice(None, None, -1) if l_x < 0.0 else slice(None)
        # Q's velocity in polar form, linear between samples (exact on an arc at constant speed)
        angle = np.unwrap(np.arctan2(vy, vx))[order].tolist()
        size = size[order].tolist()
        parts = max(1, parts)
        h = step / (abs(l_x) * parts)  # the stable direction: dθ = h m sin(a − θ) per sub-step
        th = angle[0]  # at rest on the straight
        out = [th]
        for k in range(len(angle) - 1):
            a0, a1, m0, m1 = angle[k], angle[k + 1], size[k], size[k + 1]
            for j in range(parts):
                if parts == 1:
                    ab, ae, am, mb, me, mm = a0, a1, 0.5 * (a0 + a1), m0, m1, 0.5 * (m0 + m1)
                else:
                    f0, f1 = j / parts, (j + 1) / parts
                    fm = 0.5 * (f0 + f1)
                    ab, ae, am = a0 + f0 * (a1 - a0), a0 + f1 * (a1 - a0), a0 + fm * (a1 - a0)
                    mb, me, mm = m0 + f0 * (m1 - m0), m0 + f1 * (m1 - m0), m0 + fm * (m1 - m0)
                k1 = mb * math.sin(ab - th)
                k2 = mm * math.sin(am - th - 0.5 * h * k1)
                k3 = mm * math.sin(am - th - 0.5 * h * k2)
                k4 = me * math.sin(ae - th - h * k3)
                th += h * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
            out.append(th)
        theta = np.array(out)[order]
        dtheta = (-np.sin(theta) * vx + np.cos(theta) * vy) / l_x
    cos_t, sin_t = np.cos(theta), np.sin(theta)
    ax = qx - (l_x * cos_t - l_y * sin_t)
    ay = qy - (l_x * sin_t + l_y * cos_t)
    speed = cos_t * vx + sin_t * vy + l_y * dtheta
    return theta, dtheta, ax, ay, speed


def _body_with_slip(sigma: np.ndarray, qx: np.ndarray, qy: np.ndarray, vx: np.ndarray, vy: np.ndarray,
                    lever: tuple[float, float], slip: np.ndarray, parts: int | None = None):
    """:func:`_body_on_curve` with the axle's sideslip β(σ): dθ/dσ = n(θ + β) · dQ/dσ / l'_x with
    l' = R(−β) l (the axle's velocity normal to θ + β is zero, so Q's normal to it is θ̇ l'_x), by
    classical Runge–Kutta in the stable direction (β linear between samples) with ``parts``
    sub-steps per sample (default: from the shortest l'_x; the lever's limit beyond
    :data:`_MAX_PARTS`); the speed of the axle along θ + β per σ is t(θ + β) · dQ/dσ + l'_y dθ/dσ.
    A slip that turns l'_x to the other side of the axle (or onto it) is refused: the stable
    direction would change."""
    l_x, l_y = lever
    step = float(sigma[1] - sigma[0])
    size = np.hypot(vx, vy)
    lx = l_x * np.cos(slip) + l_y * np.sin(slip)
    if l_x != 0.0 and np.any(lx * l_x <= 0.0):
        raise ValueError(f"stable inversion: a sideslip of {float(np.max(np.abs(slip))):.3f} rad turns the lever "
                         f"({l_x:g}, {l_y:g}) m onto or past the axle, seen from its velocity")
    if parts is None:
        parts = _sub_steps(step, float(np.max(size)), float(np.min(np.abs(lx))))
    if l_x == 0.0 or parts > _MAX_PARTS:  # the lever's limit: along Q's velocity, turned by −β from it
        theta = np.unwrap(np.arctan2(vy, vx)) - slip
        dtheta = np.gradient(theta, sigma)
    else:
        order = slice(None, None, -1) if l_x < 0.0 else slice(None)
        angle = np.unwrap(np.arctan2(vy, vx))[order].tolist()
        mags = size[order].tolist()
        beta = slip[order].tolist()
        h = step / parts

        def rate(a: float, m: float, b: float, th: float) -> float:  # |dθ/dσ| in the stable direction
            return m * math.sin(a - th - b) / abs(l_x * math.cos(b) + l_y * math.sin(b))

        th = angle[0] - beta[0]  # at rest on the straight, crabbing at β
        out = [th]
        for k in range(len(angle) - 1):
            a0, a1, m0, m1, b0, b1 = angle[k], angle[k + 1], mags[k], mags[k + 1], beta[k], beta[k + 1]
            for j in range(parts):
                f0, f1 = j / parts, (j + 1) / parts
                fm = 0.5 * (f0 + f1)
                ab, ae, am = a0 + f0 * (a1 - a0), a0 + f1 * (a1 - a0), a0 + fm * (a1 - a0)
                mb, me, mm = m0 + f0 * (m1 - m0), m0 + f1 * (m1 - m0), m0 + fm * (m1 - m0)
                bb, be, bm = b0 + f0 * (b1 - b0), b0 + f1 * (b1 - b0), b0 + fm * (b1 - b0)
                k1 = rate(ab, mb, bb, th)
                k2 = rate(am, mm, bm, th + 0.5 * h * k1)
                k3 = rate(am, mm, bm, th + 0.5 * h * k2)
                k4 = rate(ae, me, be, th + h * k3)
                th += h * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
            out.append(th)
        theta = np.array(out)[order]
        dtheta = (-np.sin(theta + slip) * vx + np.cos(theta + slip) * vy) / lx
    cos_t, sin_t = np.cos(theta), np.sin(theta)
    ax = qx - (l_x * cos_t - l_y * sin_t)
    ay = qy - (l_x * sin_t + l_y * cos_t)
    ly = -l_x * np.sin(slip) + l_y * np.cos(slip)
    speed = np.cos(theta + slip) * vx + np.sin(theta + slip) * vy + ly * dtheta
    return theta, dtheta, ax, ay, speed


def _where(implement: Implement) -> str:
    towed = implement.towed
    if towed is None:
        return f"the working point at (I_s, I_y) = ({implement.longitudinal:g}, {implement.lateral:g}) m"
    return (f"the towed working point (hitch {towed.hitch_longitudinal:g} m, drawbar {towed.drawbar:g} m, "
            f"working point {towed.working_longitudinal:g} m)")


def _moving_forward(speed: np.ndarray, sigma: np.ndarray, what: str, implement: Implement) -> None:
    bad = np.flatnonzero(speed <= 0.05)
    if bad.size:
        raise ValueError(f"stable inversion: {what} would stop or reverse near s = {sigma[bad[0]]:.2f} m (the "
                         f"curve is too tight for {_where(implement)})")


def stable_inversion(path: Path, implement: Implement, wheelbase: float, steering_limit: float,
                     step: float = 0.05) -> Nominal:
    """The nominal motion keeping the working point on ``path`` (module docstring).

    Parameters
    ----------
    path : Path
        The reference path (it continues straight beyond both ends).
    implement : Implement
        The working point (I_s, I_y), m, or a towed implement (``implement.towed``).
    wheelbase : float
        L, m.
    steering_limit : float
        rad: δ* is clipped to ±this (``clipped`` says so).
    step : float, default 0.05
        m, the grid spacing of the tables.

    Returns
    -------
    Nominal

    Raises
    ------
    ValueError
        Where the nominal needs an axle to move backwards or O's foot point to run back (a curve
        too tight for the working point), with the arc length.
    """
    return _invert(path, implement, wheelbase, steering_limit, step)[0]


def _levers(implement: Implement) -> list[tuple[float, float]]:
    """The stages' levers (l_x, l_y): the working point's on the robot; or on the towed implement
    from its axle, then the hitch's on the tractor."""
    towed = implement.towed
    if towed is None:
        return [(implement.longitudinal, implement.lateral)]
    return [(towed.working_longitudinal, towed.working_lateral), (towed.hitch_longitudinal, towed.hitch_lateral)]


def _sigma(path: Path, implement: Implement, step: float) -> np.ndarray:
    """The samples of the working point's arc length σ the inversion runs on: the path and a lead
    beyond both ends (the levers' lengths and 5 m), where it runs straight."""
    towed = implement.towed
    lead = sum(abs(a) + abs(b) for a, b in _levers(implement)) + (towed.drawbar if towed is not None else 0.0) + 5.0
    return np.arange(-lead, path.length + lead + step, step)


def _invert(path: Path, implement: Implement, wheelbase: float, steering_limit: float, step: float,
            rear_slip: np.ndarray | None = None, front_slip: np.ndarray | None = None, parts: int | None = None):
    """:func:`stable_inversion` with the rear and front axles' sideslip on the samples
    :func:`_sigma` (rad; the tractor's, for a towed implement; ``parts``: the tractor stage's RK4
    sub-steps with slip): (the nominal, θ on the samples, tan δ* on the samples)."""
    towed = implement.towed
    levers = _levers(implement)
    sigma = _sigma(path, implement, step)
    samples = path.sample(sigma)
    psi = samples["heading"]
    qx, qy, vx, vy = samples["x"], samples["y"], np.cos(psi), np.sin(psi)
    implement_theta = None
    if towed is not None:  # the implement's body: θ_2, then the hitch's curve H = W + d t(θ_2)
        implement_theta, dth2, wx, wy, w_speed = _body_on_curve(sigma, qx, qy, vx, vy, levers[0])
        _moving_forward(w_speed, sigma, "the implement's axle", implement)
        cos2, sin2 = np.cos(implement_theta), np.sin(implement_theta)
        d = towed.drawbar
        qx, qy = wx + d * cos2, wy + d * sin2
        vx, vy = w_speed * cos2 - d * dth2 * sin2, w_speed * sin2 + d * dth2 * cos2
        levers = levers[1:]
    theta, dtheta, ox, oy, speed = _body_on_curve(sigma, qx, qy, vx, vy, levers[0], rear_slip, parts)
    _moving_forward(speed, sigma, "the rear axle", implement)
    if rear_slip is None and front_slip is None:
        steering = np.arctan(wheelbase * dtheta / speed)
    else:  # θ̇ = v cos β_R (tan(δ + β_F) − tan β_R) / L
        b_r = np.zeros_like(sigma) if rear_slip is None else rear_slip
        b_f = np.zeros_like(sigma) if front_slip is None else front_slip
        steering = np.arctan(wheelbase * dtheta / (speed * np.cos(b_r)) + np.tan(b_r)) - b_f
    tan_steering = np.tan(steering)
    clipped = bool(np.any(np.abs(steering) > steering_limit))
    steering = np.clip(steering, -steering_limit, steering_limit)
    s_o, lat = np.empty_like(sigma), np.empty_like(sigma)
    guess = sigma[0] - levers[0][0]
    for k in range(len(sigma)):
        guess, lat[k], _, _ = local_projection(path, float(ox[k]), float(oy[k]), guess)
        s_o[k] = guess
        guess += step * speed[k]
    back = np.flatnonzero(np.diff(s_o) <= 0.0)
    if back.size:
        raise ValueError(f"stable inversion: the rear axle's foot point runs back near s = {s_o[back[0]]:.2f} m "
                         f"(the curve is too tight for {_where(implement)})")
    grid = np.arange(s_o[0], s_o[-1], step)
    travel = np.gradient(steering, sigma) / speed  # dδ*/dℓ: per metre O travels
    advance = np.gradient(s_o, sigma) / speed  # ds/dℓ
    theta_2 = implement_theta if implement_theta is not None else theta
    nominal = Nominal(start=float(grid[0]), step=step, lateral=np.interp(grid, s_o, lat),
                      heading=np.interp(grid, s_o, theta), steering=np.interp(grid, s_o, steering),
                      steering_slope=np.interp(grid, s_o, travel), advance=np.interp(grid, s_o, advance),
                      implement_heading=np.interp(grid, s_o, theta_2), clipped=clipped)
    return nominal, theta, tan_steering


#: The slip model's basis along the nominal: an axle's sideslip is β = Σ_j c_j q_j with
#: q = (1, cos θ*, sin θ*, tan δ*) and, for the estimator's model β = b + k a,
#: a = g (n_y cos θ − n_x sin θ) − v² tan δ / L, c = (b, k g n_y, −k g n_x, −k v² / L).
SLIP_BASIS = ("offset", "cos_heading", "sin_heading", "tan_steering")


@dataclass(frozen=True, eq=False)
class SlipResponse:
    """The nominal's first-order change with the axles' sideslip (:func:`slip_response`), on the
    nominal's own grid: for each basis q_j of :data:`SLIP_BASIS`, the change of (y*, θ*, δ*,
    dδ*/dℓ) per unit coefficient c_j of the rear axle's β_R (through the zero dynamics: the working
    point stays on the path), and of (δ*, dδ*/dℓ) per unit c_j of the front axle's β_F (δ* − β_F:
    the front slip only asks for more steering). :meth:`Nominal.state` adds the change for given
    coefficients (:func:`.kernels.nominal_state`, reading the 24 rows as one array).

    A law adds Σ_j c_R,j (rear row)_j + Σ_j c_F,j (front row)_j to the nominal it regulates about,
    c from the estimator's slip model at the time: the slip's effect linearised about the nominal
    motion (on a tight arc the lever's geometry is far from the straight's), not about the straight.
    """

    start: float
    step: float
    rear: np.ndarray  # (4 bases, 4 quantities, n)
    front: np.ndarray  # (4 bases, 2 quantities, n)

    def __post_init__(self) -> None:
        self.rear.setflags(write=False)
        self.front.setflags(write=False)
        # per grid point: y (rear, 4 bases), θ (rear, 4), δ (rear 4, front 4), dδ/dℓ (rear 4, front 4)
        r, f = self.rear, self.front
        flat = np.concatenate([r[:, 0], r[:, 1], r[:, 2], f[:, 0], r[:, 3], f[:, 1]])
        object.__setattr__(self, "_flat", np.ascontiguousarray(flat))


def slip_response(path: Path, implement: Implement, wheelbase: float, steering_limit: float,
                  step: float = 0.05, eps: float = 1e-3) -> SlipResponse:
    """The nominal's sensitivity to the axles' sideslip (:class:`SlipResponse`), a mounted
    implement's.

    The rear axle's: central differences of :func:`stable_inversion` with β_R = ±``eps`` q_j(σ)
    along the slip-free nominal (8 inversions); the front axle's in closed form (δ* − β_F).

    Raises
    ------
    ValueError
        As :func:`stable_inversion`, or for a towed implement (its train's slip is not modelled).
    """
    if implement.towed is not None:
        raise ValueError("slip_response: a mounted implement only")
    base, theta, tan_steering = _invert(path, implement, wheelbase, steering_limit, step)
    basis = (np.ones_like(theta), np.cos(theta), np.sin(theta), tan_steering)
    grid = base.grid
    rear = np.empty((4, 4, len(grid)))
    l_x, l_y = implement.longitudinal, implement.lateral
    for j, q in enumerate(basis):
        tables = []
        # both differences on the same sub-steps (the shorter lever's of the two), so that their
        # difference is the slip's, not the discretisation's
        shortest = min(float(np.min(np.abs(l_x * np.cos(b) + l_y * np.sin(b)))) for b in (eps * q, -eps * q))
        parts = _sub_steps(step, 1.0, shortest)  # the working point moves along the path at unit speed per σ
        for sign in (1.0, -1.0):
            nom = _invert(path, implement, wheelbase, steering_limit, step, sign * eps * q, parts=parts)[0]
            tables.append([np.interp(grid, nom.grid, getattr(nom, name))
                           for name in ("lateral", "heading", "steering", "steering_slope")])
        for k in range(4):
            rear[j, k] = (tables[0][k] - tables[1][k]) / (2.0 * eps)
    on_grid = (np.ones_like(grid), np.cos(base.heading), np.sin(base.heading), np.tan(base.steering))
    front = np.empty((4, 2, len(grid)))
    clipped = np.abs(base.steering) >= steering_limit  # at the limit more steering is not there
    for j, q in enumerate(on_grid):
        held = np.where(clipped, 0.0, q)
        front[j, 0] = -held
        front[j, 1] = -np.gradient(held, grid) * base.advance  # per metre O travels
    return SlipResponse(start=base.start, step=step, rear=rear, front=front)


_CACHE: dict[tuple, Nominal | ValueError] = {}


def _cached(cache: dict, build, path: Path, implement: Implement, wheelbase: float, steering_limit: float,
            step: float):
    """``build(path, implement, wheelbase, steering_limit, step)``, cached in ``cache`` on the path's
    geometry (its fingerprint) and the vehicle's, a refusal (``ValueError``) too; the oldest entry
    goes beyond 64."""
    key = (path.fingerprint(), repr(implement), wheelbase, steering_limit, step)
    value = cache.get(key)
    if value is None:
        if len(cache) >= 64:
            cache.pop(next(iter(cache)))
        try:
            value = build(path, implement, wheelbase, steering_limit, step)
        except ValueError as exc:
            value = exc
        cache[key] = value
    if isinstance(value, ValueError):
        raise ValueError(str(value))
    return value


def nominal_for(path: Path, implement: Implement, wheelbase: float, steering_limit: float,
                step: float = 0.05) -> Nominal:
    """:func:`stable_inversion`, cached on the path's geometry (its fingerprint) and the vehicle's:
    the runs of a study share one path and one vehicle, so the integration runs once per process
    (a refusal too: the same ``ValueError`` is raised again without integrating)."""
    return _cached(_CACHE, stable_inversion, path, implement, wheelbase, steering_limit, step)


_SLIP_CACHE: dict[tuple, SlipResponse | ValueError] = {}


def slip_response_for(path: Path, implement: Implement, wheelbase: float, steering_limit: float,
                      step: float = 0.05) -> SlipResponse:
    """:func:`slip_response`, cached as :func:`nominal_for` (a refusal too)."""
    return _cached(_SLIP_CACHE, slip_response, path, implement, wheelbase, steering_limit, step)
