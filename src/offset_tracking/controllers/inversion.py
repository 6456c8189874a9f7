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
from .observation import local_projection

__all__ = ["Nominal", "stable_inversion", "nominal_for"]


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
        # the rows as plain floats, for the per-step reads (a law reads a few per control step)
        rows = list(zip(self.lateral.tolist(), self.heading.tolist(), self.implement_heading.tolist(),
                        self.steering.tolist(), self.steering_slope.tolist(), self.advance.tolist()))
        object.__setattr__(self, "_rows", rows)

    def at(self, s: float, path_heading: float) -> tuple[float, float, float, float]:
        """(y*, θ̃*, θ̃_2*, δ*) at O's arc length ``s``, the heading errors off ``path_heading``
        (the path's heading at s, rad) (linear interpolation; the end values beyond the grid, where
        the path runs straight and the nominal is at rest)."""
        i, f = self._index(s)
        g = 1.0 - f
        y0, th0, th20, d0, _, _ = self._rows[i]
        y1, th1, th21, d1, _, _ = self._rows[i + 1]
        theta = g * th0 + f * th1
        theta_2 = g * th20 + f * th21
        return (g * y0 + f * y1, math.remainder(theta - path_heading, math.tau),
                math.remainder(theta_2 - path_heading, math.tau), g * d0 + f * d1)

    def _index(self, s: float) -> tuple[int, float]:
        pos = (s - self.start) / self.step
        n = len(self.lateral)
        if pos <= 0.0:
            return 0, 0.0
        if pos >= n - 1:
            return n - 2, 1.0
        i = int(pos)
        return i, pos - i

    @property
    def steps(self) -> bool:
        """Whether δ* has a steering step somewhere (|dδ*/dℓ| above :data:`STEP_SLOPE`)."""
        return bool(np.max(np.abs(self.steering_slope), initial=0.0) > STEP_SLOPE)

    def advance_at(self, s: float) -> float:
        """ds/dℓ at O's arc length ``s`` (linear interpolation)."""
        i, f = self._index(s)
        return (1.0 - f) * self._rows[i][5] + f * self._rows[i + 1][5]

    def command_at(self, s: float, lag: float) -> float:
        """u*(s) = δ*(s) + ``lag`` dδ*/dℓ at one arc length (:meth:`command`)."""
        i, f = self._index(s)
        g = 1.0 - f
        _, _, _, d0, k0, _ = self._rows[i]
        _, _, _, d1, k1, _ = self._rows[i + 1]
        return g * d0 + f * d1 + lag * (g * k0 + f * k1)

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


def _body_on_curve(sigma: np.ndarray, qx: np.ndarray, qy: np.ndarray, vx: np.ndarray, vy: np.ndarray,
                   lever: tuple[float, float]):
    """One stage (module docstring): the body whose point at ``lever`` = (l_x, l_y) is at (qx, qy)
    with velocity (vx, vy) per unit σ, on the samples ``sigma`` (uniform, straight at both ends).
    Returns θ, dθ/dσ, the axle's (x, y) and its speed along θ per unit σ."""
    l_x, l_y = lever
    step = float(sigma[1] - sigma[0])
    size = np.hypot(vx, vy)
    # sub-steps where the lever is short: h |Q'| / |l_x| at most 0.5 (RK4's stability needs < 2.8);
    # below a lever of 2 mm (more than 50 sub-steps) the body is taken to head along Q's velocity at
    # once, the lever's limit (an error of the order of the lever)
    parts = math.ceil(2.0 * step * float(np.max(size)) / abs(l_x)) if l_x != 0.0 else 0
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
    towed = implement.towed
    if towed is None:
        levers = [(implement.longitudinal, implement.lateral)]
    else:
        levers = [(towed.working_longitudinal, towed.working_lateral),
                  (towed.hitch_longitudinal, towed.hitch_lateral)]
    lead = sum(abs(a) + abs(b) for a, b in levers) + (towed.drawbar if towed is not None else 0.0) + 5.0
    sigma = np.arange(-lead, path.length + lead + step, step)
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
    theta, dtheta, ox, oy, speed = _body_on_curve(sigma, qx, qy, vx, vy, levers[0])
    _moving_forward(speed, sigma, "the rear axle", implement)
    steering = np.arctan(wheelbase * dtheta / speed)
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
    return Nominal(start=float(grid[0]), step=step, lateral=np.interp(grid, s_o, lat),
                   heading=np.interp(grid, s_o, theta), steering=np.interp(grid, s_o, steering),
                   steering_slope=np.interp(grid, s_o, travel), advance=np.interp(grid, s_o, advance),
                   implement_heading=np.interp(grid, s_o, theta_2), clipped=clipped)


_CACHE: dict[tuple, Nominal | ValueError] = {}


def nominal_for(path: Path, implement: Implement, wheelbase: float, steering_limit: float,
                step: float = 0.05) -> Nominal:
    """:func:`stable_inversion`, cached on the path's geometry (its fingerprint) and the vehicle's:
    the runs of a study share one path and one vehicle, so the integration runs once per process
    (a refusal too: the same ``ValueError`` is raised again without integrating)."""
    key = (path.fingerprint(), repr(implement), wheelbase, steering_limit, step)
    nominal = _CACHE.get(key)
    if nominal is None:
        if len(_CACHE) >= 64:
            _CACHE.pop(next(iter(_CACHE)))  # the oldest entry
        try:
            nominal = stable_inversion(path, implement, wheelbase, steering_limit, step)
        except ValueError as exc:
            nominal = exc
        _CACHE[key] = nominal
    if isinstance(nominal, ValueError):
        raise ValueError(str(nominal))
    return nominal
