"""Error statistics of a run, over the whole run and per path segment."""

from __future__ import annotations

from typing import Iterable

import numpy as np

from .geometry.path import Segment

__all__ = ["error_statistics", "segment_statistics", "STATISTICS"]

#: The statistics computed, with their meaning (all in metres).
STATISTICS = {
    "max_abs": "max |e_I|",
    "median_abs": "median |e_I|",
    "q25_abs": "25th percentile of |e_I|",
    "q75_abs": "75th percentile of |e_I|",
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
