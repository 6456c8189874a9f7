"""A logged run measured against a path exactly as a simulation is measured: the exact implement
error e_I of every logged pose (I projected at its own foot point by a tracker that follows it),
and the simulator's metrics per segment and figure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Iterator, Mapping, Sequence

import numpy as np

from ..controllers import Observer
from ..geometry.path import Path
from ..geometry.tracker import Projection
from ..io.logs import read_log
from ..io.paths import load_path
from ..io.run import LoggedRun
from ..io.tables import LOG_COLUMNS, json_text, write_log_csv
from ..metrics import segment_statistics
from ..plant.vehicle import Implement, Pose, working_point
from ..plotting import plot_run

__all__ = ["Evaluation", "evaluate", "evaluate_files", "track", "FAR_FROM_PATH"]


def track(run: LoggedRun, path: Path, implement: Implement, lost_distance: float,
          indices: Sequence[int] | None = None, observer: Observer | None = None
          ) -> Iterator[tuple[int, int, Pose, Projection, Projection]]:
    """(step, sample, pose, rear-axle projection, implement projection) for each step (default: each
    sample) whose pose is finite, with one tracker per point following the robot as the
    simulator's do (those of ``observer``, default a new one)."""
    observer = observer or Observer(path, implement, lost_distance)
    moving = implement.towed is not None or implement.side_shift is not None
    for k, i in enumerate(range(len(run)) if indices is None else indices):
        pose = run.pose(int(i))
        if not (math.isfinite(pose.x) and math.isfinite(pose.y) and math.isfinite(pose.heading)):
            continue
        if moving:  # the working point from the logged hitch angle and shift (docs/implements.md)
            psi, shift = float(run.hitch_angle[i]), float(run.shift[i])
            if implement.towed is not None and not math.isfinite(psi):
                continue
            point = working_point(implement, pose, psi, shift if math.isfinite(shift) else 0.0)
            yield (k, int(i), pose, *observer.project(pose, point))
        else:
            yield (k, int(i), pose, *observer.project(pose))


@dataclass
class Evaluation:
    """A logged run measured against a path, as a simulation is.

    Attributes
    ----------
    run, path, implement: what was evaluated.
    log: the simulator's log columns (``LOG_COLUMNS``, plus ``speed``), one row per sample, NaN
        where the log does not say (actual steering, sideslip, measurement age, the e_I the robot's
        controller saw); ``implement_error`` is the exact e_I of the logged pose.
    metrics: :func:`~offset_tracking.metrics.segment_statistics` of e_I over the implement's foot
        point, over the samples whose foot point lies on the path (``in_metrics``).
    in_metrics: which samples the metrics use (finite pose, implement's foot point within
        [0, length] of the path: the approach and the turn past the end are left out).
    warnings: the reader's, and what the evaluation left out.
    name: a label for tables and figures.
    """

    run: LoggedRun
    path: Path
    implement: Implement
    log: dict[str, np.ndarray]
    metrics: dict[str, dict[str, float]]
    in_metrics: np.ndarray
    warnings: list[str]
    name: str = "log"

    def write_csv(self, file: str | FilePath) -> FilePath:
        """The evaluated log as CSV (the simulator's columns, plus ``speed``); readable by
        :func:`offset_tracking.io.logs.read_log` and :func:`offset_tracking.io.tables.read_log_columns`."""
        write_log_csv(self.log, file, [*LOG_COLUMNS, "speed", *(c for c in ("hitch_angle", "shift_position")
                                                                  if c in self.log)])
        return FilePath(file)

    def plot(self, file: str | FilePath, title: str | None = None) -> FilePath:
        """The simulator's run figure: e_I along s_I with the segments shaded, and the plan view."""
        m = self.metrics["all"]
        title = title or (f"{self.name}: max |e_I| = {m['max_abs']:.3f} m, median |e_I| = {m['median_abs']:.3f} m "
                          f"({m['n']} samples)")
        return plot_run(self, file, title=title, label=self.name)

    def summary(self) -> dict:
        """JSON-ready: name, source, counts, metrics (m) per segment, warnings."""
        return {"name": self.name, "source": self.run.source, "samples": len(self.run),
                "samples_in_metrics": int(self.in_metrics.sum()), "metrics_m": self.metrics,
                "warnings": self.warnings, "frame": None if self.run.frame is None else self.run.frame.to_dict()}

    def write(self, out: str | FilePath, figure: bool = True) -> list[FilePath]:
        """Write OUT/NAME_evaluated.csv, OUT/NAME_evaluation.json and (``figure``) OUT/NAME_evaluation.png."""
        out = FilePath(out)
        out.mkdir(parents=True, exist_ok=True)
        written = [self.write_csv(out / f"{self.name}_evaluated.csv")]
        summary = out / f"{self.name}_evaluation.json"
        summary.write_text(json_text(self.summary()), encoding="utf-8")  # empty metrics (NaN) as null
        written.append(summary)
        if figure:
            written.append(self.plot(out / f"{self.name}_evaluation.png"))
        return written


#: m: an evaluation warns when the implement is farther than this from the path (the simulator's
#: default ``lost_distance``): a wrong path, or a log in another frame.
FAR_FROM_PATH = 2.0


def evaluate(run: LoggedRun, path: Path, implement: Implement, *, name: str = "log",
             lost_distance: float = math.inf, tolerance: float = 1e-6, far: float = FAR_FROM_PATH) -> Evaluation:
    """Measure a logged run against ``path``: the exact implement error e_I (m, left-positive) of
    every logged pose (I projected at its own foot point by a :class:`PathTracker` that follows
    it, as in the simulator) and the simulator's metrics per segment over the implement's foot
    point arc length. Samples whose implement foot point is before the start or past the end of the
    path (by more than ``tolerance``, m) stay in the log but not in the metrics. ``lost_distance``
    (m): a pose farther from the path does not move the trackers' foot points (default: never).

    Parameters
    ----------
    run : LoggedRun
        The logged run, in ``path``'s frame (pose of the rear-axle centre O).
    path : Path
        The reference path.
    implement : Implement
        The implement point I = (I_s, I_y) (m, robot frame).
    name : str, default "log"
        A label for tables and figures.
    lost_distance : float, default inf
        m from the path beyond which a pose does not move the trackers' foot points.
    tolerance : float, default 1e-6
        m beyond the start and the end of the path that still count as on it.
    far : float, default 2.0
        m: a warning says how many samples of the metrics have the implement farther than this
        from the path (:data:`FAR_FROM_PATH`, the simulator's default ``lost_distance``): the log
        may be against the wrong path, or in another frame.

    Returns
    -------
    Evaluation
        The log in the simulator's columns (NaN where the log does not say), the metrics per
        segment, which samples they use, and the warnings.
    """
    n = len(run)
    log = {c: np.full(n, math.nan) for c in LOG_COLUMNS if c != "status"}
    log["status"] = run.status.copy()
    log.update(t=run.t.copy(), x=run.x.copy(), y=run.y.copy(), heading=run.heading.copy(),
               steering_command=run.steering_command.copy(), steering_measured=run.steering.copy(),
               speed=run.speed.copy())
    moving = implement.towed is not None or implement.side_shift is not None
    if moving:
        log.update(hitch_angle=run.hitch_angle.copy(), shift_position=run.shift.copy())
    for _, i, pose, rear, point in track(run, path, implement, lost_distance):
        log["s"][i], log["lateral_error"][i], log["heading_error"][i] = rear.s, rear.lateral_error, rear.heading_error
        log["implement_error"][i], log["implement_s"][i] = point.lateral_error, point.s
        if moving:
            shift = float(run.shift[i])
            log["implement_x"][i], log["implement_y"][i], _ = working_point(
                implement, pose, float(run.hitch_angle[i]), shift if math.isfinite(shift) else 0.0)
        else:
            log["implement_x"][i], log["implement_y"][i] = implement.position(pose)
    s_i, e_i = log["implement_s"], log["implement_error"]
    finite = np.isfinite(s_i) & np.isfinite(e_i)
    with np.errstate(invalid="ignore"):
        on_path = finite & (s_i >= -tolerance) & (s_i <= path.length + tolerance)
    warnings = list(run.warnings)
    if implement.towed is not None and (n_psi := int(np.sum(~np.isfinite(run.hitch_angle)))):
        warnings.append(f"{n_psi} sample(s) without a hitch angle: a towed implement's working point needs it "
                        "(no e_I)")
    if (n_bad := int(n - finite.sum())):
        warnings.append(f"{n_bad} sample(s) without a finite pose: no e_I")
    if (n_off := int(finite.sum() - on_path.sum())):
        warnings.append(f"{n_off} sample(s) with the implement's foot point before the start or past the end of the "
                        "path: in the log, not in the metrics")
    if not on_path.any():
        warnings.append("no sample has the implement on the path: the metrics are empty (NaN) — is the log in the "
                        "path's frame?")
    elif (n_far := int(np.sum(np.abs(e_i[on_path]) > far))):
        warnings.append(f"{n_far} of {int(on_path.sum())} sample(s) have the implement more than {far:g} m from the "
                        f"path (up to {np.max(np.abs(e_i[on_path])):.3g} m): is it the right path, and the log in the "
                        "path's frame?")
    metrics = segment_statistics(s_i[on_path], e_i[on_path], path.segments)
    return Evaluation(run, path, implement, log, metrics, on_path, warnings, name)


def evaluate_files(log_file: str | FilePath, path_file: str | FilePath, implement: Implement, *,
                   path_format: str | None = None, topics: Mapping[str, str] | None = None,
                   columns: Mapping[str, str] | None = None, pose_offset: tuple[float, float] | None = None,
                   name: str | None = None) -> Evaluation:
    """:func:`evaluate` from files: the path with :func:`offset_tracking.io.paths.load_path` and the
    log with :func:`read_log` in the path's frame. A log in latitude/longitude needs a path with a
    geographic frame (and the reverse is assumed: a log in x/y is taken to be in the path's frame)."""
    loaded = load_path(path_file, path_format, frame=None)
    run = read_log(log_file, frame=loaded.frame, topics=topics, columns=columns, pose_offset=pose_offset)
    notes = [f"path: {w}" for w in loaded.warnings]
    if run.frame is not None and loaded.frame is None:
        raise ValueError(f"{log_file} is in latitude/longitude but {path_file} is in local x/y metres with no "
                         "geographic frame: give the path in latitude/longitude, or the log in the path's x/y")
    if run.frame is None and loaded.frame is not None:
        notes.append(f"the log's x/y are taken to be in the path's local frame ({loaded.frame.crs})")
    run.warnings.extend(notes)
    return evaluate(run, loaded.path, implement, name=name or FilePath(log_file).stem)


