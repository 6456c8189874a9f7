"""Error statistics of a run, over the whole run and per path segment, and the run's verdict
(:func:`assess_run`: did it reach the end cleanly, or oscillating / saturated / off the row)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np
from pydantic import Field

from .geometry.path import Segment
from .parameters import Parameters

__all__ = ["error_statistics", "segment_statistics", "STATISTICS", "VerdictParams", "Verdict", "assess_run",
           "VERDICTS"]

#: The statistics computed, with their meaning (all in metres).
STATISTICS = {
    "max_abs": "max |e_I|",
    "median_abs": "median |e_I|",
    "q25_abs": "25th percentile of |e_I|",
    "q75_abs": "75th percentile of |e_I|",
    "p95_abs": "95th percentile of |e_I|",
    "iqr_abs": "interquartile range of |e_I|",
    "median": "median e_I (signed)",
    "q25": "25th percentile of e_I (signed)",
    "q75": "75th percentile of e_I (signed)",
    "rms": "root mean square of e_I",
}


def error_statistics(errors: np.ndarray) -> dict[str, float]:
    """Statistics of a sample of signed errors (m); NaN everywhere for an empty sample. The samples
    are taken as equally weighted (a run logged at a fixed period at constant speed is uniform in
    distance)."""
    e = np.asarray(errors, dtype=float)
    e = e[np.isfinite(e)]
    if e.size == 0:
        return {key: float("nan") for key in STATISTICS} | {"n": 0}
    a = np.abs(e)
    q25a, q50a, q75a = np.percentile(a, [25, 50, 75])
    q25, q50, q75 = np.percentile(e, [25, 50, 75])
    return {
        "max_abs": float(a.max()),
        "median_abs": float(q50a),
        "q25_abs": float(q25a),
        "q75_abs": float(q75a),
        "p95_abs": float(np.percentile(a, 95)),
        "iqr_abs": float(q75a - q25a),
        "median": float(q50),
        "q25": float(q25),
        "q75": float(q75),
        "rms": float(np.sqrt(np.mean(e * e))),
        "n": int(e.size),
    }


def segment_statistics(s: np.ndarray, errors: np.ndarray, segments: Iterable[Segment]) -> dict[str, dict[str, float]]:
    """Statistics of ``errors`` over the whole sample (key ``"all"``) and over each segment, a
    sample belonging to the segment that contains its arc length ``s`` (for the implement error,
    the implement's own foot point)."""
    s = np.asarray(s, dtype=float)
    e = np.asarray(errors, dtype=float)
    out = {"all": error_statistics(e)}
    for seg in segments:
        out[seg.name] = error_statistics(e[seg.contains(s)])
    return out


# ---- the verdict of a run ------------------------------------------------------------------------

#: The verdicts of a run: its termination, except that a run which reached the end while
#: saturating or far off the path for long (:class:`VerdictParams`) is ``"degraded"``.
VERDICTS = ("end", "degraded", "lost_path", "timeout")


class VerdictParams(Parameters):
    """When a run that reached the end is called ``degraded`` rather than a clean ``end``
    (a scenario's ``[verdict]`` table; docs/scorecard.md says why these defaults).

    Distances are of travel (m): a control step counts ``speed × control_period``. Either criterion
    makes the run degraded:

    * **sustained saturation**: the law's command was clipped at the steering limit (status
      ``saturated``) for more than ``saturation_distance`` *and* for more than ``saturation_share``
      of the run's control steps (both, so that a few short saturations at each headland of a long
      field do not add up to a verdict, and a short path's one turn does not either);
    * **off the path for long**: |e_I| was above ``error_threshold`` for more than
      ``error_distance`` in all (not necessarily in one piece: an oscillation crosses the threshold
      twice per period).

    Parameters
    ----------
    saturation_distance : float, default 5.0
        m of travel saturated, in all, beyond which saturation is sustained; in [0, 10000].
    saturation_share : float, default 0.05
        Share of the control steps saturated beyond which saturation is sustained; in [0, 1].
    error_threshold : float, default 0.3
        m: |e_I| above this is off the path (half a 0.5–0.75 m row spacing: a hoe in the
        neighbouring row); in (0, 100].
    error_distance : float, default 20.0
        m of travel with |e_I| above ``error_threshold``, in all, beyond which the run is degraded
        (longer than one headland U-turn of the library); in [0, 10000].
    """

    saturation_distance: float = Field(5.0, ge=0, le=1e4, description="m of travel saturated, in all, beyond "
                                                                       "which saturation is sustained")
    saturation_share: float = Field(0.05, ge=0, le=1, description="share of the control steps saturated beyond "
                                                                  "which saturation is sustained")
    error_threshold: float = Field(0.3, gt=0, le=100, description="m: |e_I| above this is off the path")
    error_distance: float = Field(20.0, ge=0, le=1e4, description="m of travel with |e_I| above error_threshold, "
                                                                  "in all, beyond which the run is degraded")


@dataclass(frozen=True)
class Verdict:
    """The verdict of one run and the evidence for it.

    Parameters
    ----------
    label : str
        One of :data:`VERDICTS`: the termination, or ``"degraded"`` for a run that reached the end
        with sustained saturation or off the path for long.
    reasons : tuple of str
        Why it is degraded, in words (empty for any other verdict, even when a criterion fired on a
        run that did not reach the end).
    saturated_distance : float
        m of travel with the command saturated.
    saturated_share : float
        Share of the control steps saturated (NaN for a run of no step).
    over_threshold_distance : float
        m of travel with |e_I| above the threshold.
    """

    label: str
    reasons: tuple[str, ...]
    saturated_distance: float
    saturated_share: float
    over_threshold_distance: float

    @property
    def degraded_by(self) -> str:
        """The criteria that fired on a degraded run, ``+``-joined (``"saturation"``, ``"error"``,
        ``"saturation+error"``), else ``""``."""
        return "+".join(r.split(":")[0] for r in self.reasons)


def assess_run(termination: str, status: Sequence[str], errors: np.ndarray, step_distance: float,
               params: VerdictParams | None = None) -> Verdict:
    """The verdict of a run from its log.

    Parameters
    ----------
    termination : str
        How the run ended (``"end"``, ``"lost_path"``, ``"timeout"``).
    status : sequence of str
        The controller's status at each control step.
    errors : numpy.ndarray
        The implement error e_I (m) at each control step.
    step_distance : float
        m travelled per control step (speed × control period).
    params : VerdictParams, optional
        The criteria; default :class:`VerdictParams`'s defaults.

    Returns
    -------
    Verdict
        ``termination`` unchanged, except ``"degraded"`` for a run that reached the end with
        sustained saturation or off the path for long; the evidence either way.
    """
    p = params or VerdictParams()
    status = np.asarray(status, dtype=object)
    e = np.abs(np.asarray(errors, dtype=float))
    saturated = int(np.count_nonzero(status == "saturated"))
    share = saturated / status.size if status.size else float("nan")
    sat_distance = saturated * step_distance
    over = int(np.count_nonzero(e > p.error_threshold))  # a NaN error is not counted
    over_distance = over * step_distance
    reasons = []
    if termination == "end":
        if sat_distance > p.saturation_distance and share > p.saturation_share:
            reasons.append(f"saturation: {sat_distance:.1f} m saturated ({100 * share:.0f} % of the steps)")
        if over_distance > p.error_distance:
            reasons.append(f"error: |e_I| > {p.error_threshold:g} m for {over_distance:.1f} m")
    label = "degraded" if reasons else termination
    return Verdict(label, tuple(reasons), sat_distance, share, over_distance)
