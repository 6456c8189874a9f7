"""Parameter sweeps that scale: any scenario field over a grid, an explicit list or random samples,
times many seeds, run in parallel on the local cores or on a Dask cluster, with finished runs
cached on disk, into one tidy table.

A *point* is a mapping of dotted scenario fields to values, e.g. ``{"controller.horizon": 2.0,
"controller.convergence_rate": 0.175}``; ``"controller.law"`` switches the law (its other
parameters then start from the scenario's own for that law, see :meth:`Scenario.params_for`). A
*job* is one point with one seed (``simulation.seed``). Each job is one closed-loop run; its
result is one row per path segment (``segment = "all"`` for the whole run) with the point's
fields as columns, the seed, the law, the termination, the verdict (``degraded`` for a run that
reached the end saturating or far off the path for long, see
:class:`~offset_tracking.metrics.VerdictParams`) and the statistics of the implement error
of :mod:`~offset_tracking.metrics` (m). That table is *tidy*: one observation per row, one
variable per column, so a plot or a groupby reads it directly. With ``detail`` the rows also carry
the evidence of the verdict, the count of each controller status and the controller's time per step.

:func:`run_sweeps` runs several sweeps (of different base scenarios) as one pool of jobs: one
process pool or one Dask cluster for all of them, so that a slow sweep does not leave cores idle.

Cache: a finished job is stored as a small JSON file named by the SHA-256 of the fully resolved
scenario (with the seed), the package version and a fingerprint of the package's source code, so
a job is recomputed exactly when something that could change its result has changed. A job is
stored as soon as it finishes, through a temporary file of its own process (two sweeps may share a
cache), so Ctrl-C loses nothing finished: it cancels the pending jobs, stops the workers and raises
:class:`SweepInterrupted`; a rerun continues from the cache.

Bounds, checked before any point is made or run started: :data:`MAX_AXIS_VALUES` values per axis,
:data:`MAX_RUNS` runs (points × seeds), :data:`MAX_SEEDS` seeds, :data:`MAX_WORKERS` processes;
every point is validated, and checked on its path (:meth:`Scenario.check`), first.

Where the jobs run:

* ``workers = 1``: in this process, in order (the reference).
* ``workers > 1``: a local process pool (``multiprocessing``); results are identical to the
  serial run (each run is deterministic given its seed).
* ``scheduler = "tcp://host:8786"``: a running ``dask.distributed`` scheduler (optional extra
  ``dask``); its workers must have the same version of ``offset-tracking`` installed.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import math
import os
import signal
import threading
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path as FilePath
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np

from .._version import __version__
from ..controllers import Status
from ..io.tables import json_text, parse_number, read_table, write_table
from ..scenario import Scenario, ScenarioError
from ..simulation import simulate

__all__ = ["Sweep", "SweepResult", "grid", "grid_of", "zipped", "random_points", "parse_axis", "apply_changes",
           "run_job", "run_sweep", "run_sweeps", "read_table", "write_table", "summarise", "job_key", "store", "SweepInterrupted",
           "parallel_map", "MAX_AXIS_VALUES", "MAX_RUNS", "MAX_SEEDS", "MAX_WORKERS"]

# Practical bounds, checked before any point is made or any run started. The rows of a sweep stay in
# memory (about 1.5 kB per run and segment), so 20 000 runs of a six-segment path are ~0.2 GB, and
# a day of computing for runs of a minute on a few cores; split a bigger study into sweeps.
#: The most values of one axis (``lo:hi:n``, a list).
MAX_AXIS_VALUES = 10_000
#: The most runs of one sweep (points × seeds).
MAX_RUNS = 20_000
#: The most seeds per point.
MAX_SEEDS = 10_000
#: The most local processes.
MAX_WORKERS = 64

Point = dict[str, Any]

#: Statistics columns of a row (m), in order.
STAT_COLUMNS = ("max_abs", "median_abs", "q25_abs", "q75_abs", "p95_abs", "iqr_abs", "median", "rms", "n")
RUN_COLUMNS = ("seed", "law", "termination", "verdict", "segment", "steps", "saturated")
#: Run-level columns of ``detail`` rows: the criteria that made it degraded, the distance travelled
#: (m), the verdict's evidence (m of travel, share of the steps), the median time of a controller
#: call (µs) and the number of steps of each controller status.
DETAIL_COLUMNS = ("degraded_by", "travelled", "saturated_share", "saturated_distance", "over_threshold_distance",
                  "us_per_step", *(f"status_{s.value}" for s in Status))


# ---- points ---------------------------------------------------------------------------------------

def grid(**axes: Sequence[Any]) -> list[Point]:
    """Every combination of the axes' values (keyword names use ``__`` for the dot:
    ``grid(controller__horizon=[1, 2])``), or pass a dict through :func:`grid_of`."""
    return grid_of({k.replace("__", "."): v for k, v in axes.items()})


def grid_of(axes: Mapping[str, Sequence[Any]]) -> list[Point]:
    """Every combination of ``axes`` (dotted field → values), the last axis varying fastest; at most
    :data:`MAX_RUNS` of them (checked before they are made)."""
    names = list(axes)
    for name in names:
        if len(axes[name]) == 0:
            raise ValueError(f"sweep axis {name!r} has no values")
    size = math.prod(len(axes[n]) for n in names)
    if size > MAX_RUNS:
        shape = " × ".join(f"{len(axes[n])} ({n})" for n in names)
        raise ValueError(f"the grid has {shape} = {size} points, more than {MAX_RUNS}: sweep fewer values, or split it")
    return [dict(zip(names, combo)) for combo in itertools.product(*(axes[n] for n in names))]


def zipped(axes: Mapping[str, Sequence[Any]]) -> list[Point]:
    """Points taken side by side (the i-th value of every axis), e.g. a horizon with the gains tuned
    for it; all axes must have the same length."""
    lengths = {n: len(v) for n, v in axes.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"zipped axes must have equal lengths, got {lengths}")
    names = list(axes)
    return [dict(zip(names, values)) for values in zip(*(axes[n] for n in names))]


def random_points(n: int, ranges: Mapping[str, tuple[float, float]], seed: int = 0) -> list[Point]:
    """``n`` points drawn uniformly (Latin hypercube, scipy's ``qmc``) in the box ``ranges``."""
    from scipy.stats import qmc

    if not 1 <= n <= MAX_RUNS:
        raise ValueError(f"the number of random samples must be 1 … {MAX_RUNS}, got {n}")
    names = list(ranges)
    lo = np.array([ranges[k][0] for k in names], float)
    hi = np.array([ranges[k][1] for k in names], float)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError(f"every random range must be finite, got {dict(ranges)}")
    if np.any(~(hi > lo)):
        raise ValueError(f"every random range needs low < high, got {dict(ranges)}")
    unit = qmc.LatinHypercube(d=len(names), seed=seed).random(n)
    values = qmc.scale(unit, lo, hi)
    return [{k: float(v) for k, v in zip(names, row)} for row in values]


def parse_axis(spec: str) -> tuple[str, list[Any] | tuple[float, float]]:
    """Parse a command-line axis: ``field=v1,v2,...`` (a list), ``field=lo:hi:n`` (``n`` values
    evenly spaced, ends included) or ``field=lo:hi`` (a range, for random samples)."""
    if "=" not in spec:
        raise ValueError(f"a sweep parameter is 'field=values', got {spec!r} (e.g. controller.horizon=0.5:3.5:7)")
    name, _, values = spec.partition("=")
    name = name.strip()
    if not name or "." not in name:
        raise ValueError(f"a sweep field is 'section.field' (e.g. controller.horizon), got {name!r}")
    if ":" in values:
        parts = values.split(":")
        try:
            nums = [float(p) for p in parts]
        except ValueError:
            raise ValueError(f"{spec!r}: a range is lo:hi or lo:hi:n with numbers") from None
        if not all(math.isfinite(v) for v in nums):
            raise ValueError(f"{spec!r}: the ends and the count of a range must be finite")
        if len(parts) == 2:
            return name, (nums[0], nums[1])
        if len(parts) == 3 and nums[2] >= 1 and nums[2] == int(nums[2]):
            if nums[2] > MAX_AXIS_VALUES:
                raise ValueError(f"{spec!r}: {nums[2]:.0f} values, more than {MAX_AXIS_VALUES}")
            return name, [float(v) for v in np.linspace(nums[0], nums[1], int(nums[2]))]
        raise ValueError(f"{spec!r}: a range is lo:hi (random) or lo:hi:n (grid of n values)")
    items = [parse_number(v.strip()) for v in values.split(",") if v.strip()]
    if not items:
        raise ValueError(f"{spec!r}: no values")
    if len(items) > MAX_AXIS_VALUES:
        raise ValueError(f"{spec!r}: {len(items)} values, more than {MAX_AXIS_VALUES}")
    return name, items


def apply_changes(scenario: Scenario, changes: Mapping[str, Any]) -> Scenario:
    """``scenario`` with fields replaced, validated again (a bad field or value raises
    :class:`ScenarioError` naming it). A dotted key (``"controller.horizon"``) replaces one field of
    a section; a plain key replaces a whole section or top-level field (``"slip": {...}``); the key
    ``"tag"`` is a label carried to the table and applied to nothing."""
    data = scenario.model_dump()
    merged: dict[str, dict[str, Any]] = {}
    for key, value in changes.items():
        if key == "tag":
            continue
        section, dot, name = key.partition(".")
        if section not in data:
            raise ScenarioError(f"sweep: unknown scenario section {section!r} in {key!r}")
        if dot:
            if not isinstance(data[section], dict):
                raise ScenarioError(f"sweep: {section!r} is not a table, so {key!r} means nothing")
            merged.setdefault(section, {})[name] = value
        else:
            data[section] = value
    for section, fields in merged.items():
        # merged as Scenario.with_changes merges: another law starts from that law's parameters
        # here, a preset from the preset
        data[section] = scenario.merged_section(section, data[section], fields)
    return Scenario.from_dict(data, base_dir=scenario.base_dir, source="sweep point " + json.dumps(dict(changes)))


# ---- running one job ---------------------------------------------------------------------------------

def run_job(scenario_data: dict, base_dir: str, changes: Point, seed: int) -> list[dict]:
    """One run: its part of the tidy table's rows (one per segment, ``"all"`` first), without the
    point's and the seed's columns (added by :func:`run_sweep`, so that a cached run shared by two
    points that resolve to the same scenario carries each point's own labels). Top-level and
    picklable, so that process pools and Dask workers can call it."""
    base = Scenario.from_dict(scenario_data, base_dir=base_dir)
    scenario = apply_changes(base, {**changes, "simulation.seed": seed})
    run = simulate(scenario)
    law = scenario.controller.law
    verdict = run.assess()
    times = run.controller_seconds
    sim = scenario.simulation
    detail = {"degraded_by": verdict.degraded_by, "travelled": len(run.log["t"]) * sim.speed * sim.control_period,
              "saturated_share": verdict.saturated_share,
              "saturated_distance": verdict.saturated_distance,
              "over_threshold_distance": verdict.over_threshold_distance,
              "us_per_step": float(np.median(times) * 1e6) if times.size else float("nan"),
              **{f"status_{s.value}": int(run.statuses.get(s.value, 0)) for s in Status}}
    rows = []
    for segment, stats in run.metrics.items():
        rows.append({"law": law, "termination": run.termination, "verdict": verdict.label, "segment": segment,
                     "steps": int(len(run.log["t"])), "saturated": int(run.statuses.get("saturated", 0)),
                     **{k: stats[k] for k in STAT_COLUMNS}, **detail})
    return rows


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 of the package's Python sources and built-in scenarios (a cache salt)."""
    digest = hashlib.sha256(__version__.encode())
    root = resources.files("offset_tracking")
    files = sorted(str(p) for p in FilePath(str(root)).rglob("*") if p.suffix in (".py", ".toml"))
    for name in files:
        digest.update(name.rsplit("offset_tracking", 1)[-1].encode())
        digest.update(FilePath(name).read_bytes())
    return digest.hexdigest()


def _file_digest(file: FilePath) -> str:
    """SHA-256 of a file's bytes, or of every file under a folder (a bag); "missing" if absent."""
    digest = hashlib.sha256()
    if file.is_dir():
        for f in sorted(p for p in file.rglob("*") if p.is_file()):
            digest.update(f.relative_to(file).as_posix().encode())
            digest.update(f.read_bytes())
    elif file.is_file():
        digest.update(file.read_bytes())
    else:
        return "missing"
    return digest.hexdigest()


def job_key(scenario: Scenario, changes: Point, seed: int) -> str:
    """The cache key of a job: the resolved scenario (every field, with the seed), the contents of
    the files it reads (``path.points_file``) and the code."""
    resolved = apply_changes(scenario, {**changes, "simulation.seed": seed})
    files = {}
    if resolved.path.points_file is not None:
        files["path.points_file"] = _file_digest(FilePath(resolved.base_dir) / resolved.path.points_file)
    text = json.dumps({"scenario": resolved.model_dump(mode="json"), "base_dir": str(scenario.base_dir),
                       "files": files, "code": code_fingerprint()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


# ---- a sweep --------------------------------------------------------------------------------------

@dataclass
class Sweep:
    """A base scenario, the points and the seeds; ``jobs()`` is their product, point-major."""

    scenario: Scenario
    points: list[Point] = field(default_factory=lambda: [{}])
    seeds: Sequence[int] = (0,)

    def __post_init__(self) -> None:
        if len(self.seeds) == 0:
            raise ValueError("a sweep needs at least one seed")
        if len(self.seeds) > MAX_SEEDS:
            raise ValueError(f"a sweep has at most {MAX_SEEDS} seeds per point, got {len(self.seeds)}")
        if max(len(self.points), 1) * len(self.seeds) > MAX_RUNS:
            raise ValueError(f"{len(self.points)} point(s) × {len(self.seeds)} seed(s) = "
                             f"{len(self.points) * len(self.seeds)} runs, more than {MAX_RUNS}: split the sweep")
        self.points = [dict(p) for p in self.points] or [{}]
        paths: dict[str, Any] = {}  # each distinct path built once
        for point in self.points:  # validate every point now, before any work is done
            if "simulation.seed" in point:
                raise ValueError("'simulation.seed' cannot be a sweep field: every point runs with each of the "
                                 "sweep's seeds (give them as seeds, or --seeds / --first-seed)")
            scenario = apply_changes(self.scenario, point)
            key = json.dumps([scenario.path.model_dump(mode="json"), scenario.base_dir], sort_keys=True)
            if key not in paths:
                paths[key] = scenario.build_path()
            scenario.check(paths[key], source="sweep point " + json.dumps(point))  # consistent on its path

    def jobs(self) -> list[tuple[Point, int]]:
        return [(p, int(s)) for p in self.points for s in self.seeds]


@dataclass
class SweepResult:
    """The tidy table (``rows``) and how many jobs were computed and how many came from the cache."""

    rows: list[dict]
    computed: int
    cached: int
    columns: list[str]

    def where(self, **equal: Any) -> list[dict]:
        """The rows whose columns equal the given values (dotted names with ``__``)."""
        want = {k.replace("__", "."): v for k, v in equal.items()}
        return [r for r in self.rows if all(r.get(k) == v for k, v in want.items())]

    def write_csv(self, file: str | FilePath) -> FilePath:
        return write_table(file, self.rows, self.columns)


def _cache_file(cache: FilePath, key: str) -> FilePath:
    return cache / key[:2] / f"{key}.json"


def store(cache: str | FilePath, key: str, rows: list[dict]) -> FilePath:
    """Write a finished job's rows into the cache folder, atomically: into a temporary file whose
    name is this process's and this thread's own (two sweeps sharing a cache never write the same
    temporary file), then renamed over the entry. NaN statistics are stored as ``null``.

    Parameters
    ----------
    cache : str or pathlib.Path
        The cache folder.
    key : str
        The job's key (:func:`job_key`).
    rows : list of dict
        Its rows (:func:`run_job`).

    Returns
    -------
    pathlib.Path
        The cache entry written.
    """
    file = _cache_file(FilePath(cache), key)
    file.parent.mkdir(parents=True, exist_ok=True)
    tmp = file.with_name(f"{file.name}.{os.getpid()}-{threading.get_ident()}.tmp")
    try:
        tmp.write_text(json_text(rows, indent=None), encoding="utf-8")
        os.replace(tmp, file)
    finally:
        tmp.unlink(missing_ok=True)  # only left when the write failed or was interrupted
    return file


def _load(file: FilePath) -> list[dict] | None:
    """A cache entry's rows (``null`` statistics back to NaN), or None when absent or torn."""
    try:
        rows = json.loads(file.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError):  # a torn or foreign file is recomputed
        return None
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        return None
    return [{k: math.nan if v is None and k in STAT_COLUMNS else v for k, v in r.items()} for r in rows]


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) during :func:`run_sweep`: the pending runs were cancelled, the ones that had
    finished are stored in the cache (when there is one).

    Parameters
    ----------
    done : int
        Runs finished (from the cache or computed) when it stopped.
    total : int
        Runs of the sweep.
    cached : bool
        Whether the finished runs are in a cache (a rerun continues from them).
    """

    def __init__(self, done: int, total: int, cached: bool) -> None:
        super().__init__(f"interrupted: {done} of {total} runs " + ("cached; rerun to continue" if cached
                                                                     else "finished, none kept (no cache)"))
        self.done, self.total, self.cached = done, total, cached


def _ignore_interrupt() -> None:
    """A worker's initializer: Ctrl-C is the main process's to handle (it cancels and stops the workers)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_sweep(sweep: Sweep, workers: int = 1, cache: str | FilePath | None = None,
              scheduler: str | None = None, progress: Callable[[int, int], None] | None = None,
              detail: bool = False) -> SweepResult:
    """Run every job of ``sweep`` not already in ``cache`` (a folder; ``None`` caches nothing).

    ``workers`` > 1 runs them in a local process pool; ``scheduler`` (a Dask scheduler address)
    runs them on that cluster instead. ``progress(done, total)`` is called after each job. The rows
    come back in the order of ``sweep.jobs()`` whatever the order of completion; with ``detail``
    they also have the :data:`DETAIL_COLUMNS`. Each finished job is stored in the cache as soon as
    it finishes (:func:`store`).

    Ctrl-C (``KeyboardInterrupt``) cancels the pending jobs, stores those that finished and stops the
    workers at once, then raises :class:`SweepInterrupted` (a ``KeyboardInterrupt``) saying how
    many are done; an error in a job stops the sweep the same way and is raised."""
    return run_sweeps([sweep], workers, cache, scheduler, progress, detail)[0]


def run_sweeps(sweeps: Sequence[Sweep], workers: int = 1, cache: str | FilePath | None = None,
               scheduler: str | None = None, progress: Callable[[int, int], None] | None = None,
               detail: bool = False) -> list[SweepResult]:
    """Run the jobs of several sweeps (each its own base scenario) as one pool of jobs, in the
    order given (put the slow ones first), as :func:`run_sweep` runs one; ``progress(done,
    total)`` counts the jobs of all of them. Returns one :class:`SweepResult` per sweep."""
    if not 1 <= workers <= MAX_WORKERS:
        raise ValueError(f"workers must be 1 … {MAX_WORKERS}, got {workers}")
    owned = [(k, p, s) for k, sw in enumerate(sweeps) for p, s in sw.jobs()]
    jobs = [(p, s) for _, p, s in owned]
    cache_dir = FilePath(cache) if cache is not None else None
    keys = ([job_key(sweeps[k].scenario, p, s) for k, p, s in owned] if cache_dir is not None
            else [None] * len(jobs))
    results: list[list[dict] | None] = [None] * len(jobs)
    if cache_dir is not None:
        for i, key in enumerate(keys):
            results[i] = _load(_cache_file(cache_dir, key))
    todo = [i for i, r in enumerate(results) if r is None]
    done = len(jobs) - len(todo)
    if progress:
        progress(done, len(jobs))
    data = [sw.scenario.model_dump(mode="json") for sw in sweeps]
    args = [(data[k], str(sweeps[k].scenario.base_dir), p, s) for k, p, s in owned]

    def finish(i: int, rows: list[dict]) -> None:
        nonlocal done
        if results[i] is not None:
            return
        if cache_dir is not None:
            store(cache_dir, keys[i], rows)
        results[i] = rows
        done += 1
        if progress:
            progress(done, len(jobs))

    try:
        if todo and scheduler is not None:
            _run_dask(scheduler, [(i, *args[i]) for i in todo], finish)
        elif todo and workers > 1:
            _run_pool(min(workers, len(todo)), [(i, *args[i]) for i in todo], finish)
        else:
            for i in todo:
                finish(i, run_job(*args[i]))
    except KeyboardInterrupt:
        raise SweepInterrupted(done, len(jobs), cache_dir is not None) from None
    out, todo_set = [], set(todo)
    for k, sweep in enumerate(sweeps):
        mine = [i for i, (owner, _, _) in enumerate(owned) if owner == k]
        rows = [{**jobs[i][0], "seed": jobs[i][1], **row} for i in mine for row in results[i]]  # type: ignore[union-attr]
        point_cols = list(dict.fromkeys(c for p in sweep.points for c in p))
        columns = [*point_cols, *RUN_COLUMNS, *STAT_COLUMNS, *(DETAIL_COLUMNS if detail else ())]
        rows = [{c: r.get(c, "") for c in columns} for r in rows]
        computed = sum(i in todo_set for i in mine)
        out.append(SweepResult(rows, computed=computed, cached=len(mine) - computed, columns=columns))
    return out


def _run_indexed(job: tuple[int, dict, str, Point, int]) -> tuple[int, list[dict]]:
    """:func:`run_job` of a pool's task, with the task's index."""
    i, data, base_dir, point, seed = job
    return i, run_job(data, base_dir, point, seed)


def parallel_map(func: Callable[[Any], Any], tasks: Sequence[Any], workers: int, ordered: bool = True) -> Iterator[Any]:
    """``func`` of each task in a pool of ``workers`` local processes, yielded as they come (in
    order, or as they finish with ``ordered=False``). The workers ignore Ctrl-C: on Ctrl-C in this
    process, or an error in a task, the pool is stopped at once (``Pool.terminate``), pending tasks
    abandoned, and the exception raised here.

    Parameters
    ----------
    func : callable
        A picklable function of one task.
    tasks : sequence
        Its arguments, one per call.
    workers : int
        Processes.
    ordered : bool, default True
        Yield in the order of ``tasks`` (else as they finish).

    Yields
    ------
    Any
        ``func(task)`` for each task.
    """
    import multiprocessing

    pool = multiprocessing.get_context().Pool(workers, initializer=_ignore_interrupt)
    try:
        yield from (pool.imap if ordered else pool.imap_unordered)(func, tasks)
    except BaseException:
        pool.terminate()
        raise
    else:
        pool.close()
    finally:
        pool.join()


def _run_pool(workers: int, jobs: Sequence[tuple[int, dict, str, Point, int]],
              finish: Callable[[int, list[dict]], None]) -> None:
    """The jobs (index, scenario data, base folder, point, seed) in a local process pool, each
    stored as it finishes (:func:`parallel_map`)."""
    for i, rows in parallel_map(_run_indexed, list(jobs), workers, ordered=False):
        finish(i, rows)


def _run_dask(address: str, jobs: Iterable[tuple[int, dict, str, Point, int]],
              finish: Callable[[int, list[dict]], None]) -> None:
    try:
        from distributed import Client, as_completed as dask_completed
    except ImportError:  # pragma: no cover - depends on the installation
        raise RuntimeError("running on a Dask cluster needs 'distributed': pip install 'offset-tracking[dask]'") from None
    with Client(address, timeout="20s") as client:
        futures = {}
        for i, data, base_dir, point, seed in jobs:
            futures[client.submit(run_job, data, base_dir, point, seed, pure=False)] = i
        try:
            for fut in dask_completed(list(futures)):
                finish(futures[fut], fut.result())
        except BaseException:
            for fut, i in futures.items():  # finished meanwhile: kept; the rest cancelled
                if fut.status == "finished":
                    finish(i, fut.result())
            client.cancel([fut for fut in futures if fut.status == "pending"])
            raise


# ---- summaries the plots read ------------------------------------------------------------------------

def summarise(rows: Iterable[Mapping[str, Any]], by: Sequence[str], segment: str = "all") -> list[dict]:
    """Across seeds, per group of ``by`` columns (rows of ``segment``): the median over runs of
    each run's median, 25 % and 75 % quantiles and peak of |e_I| (m), the quartiles of the peaks
    and of the medians across runs, how many runs reached the end and how many of those were
    ``degraded`` (:class:`~offset_tracking.metrics.VerdictParams`)."""
    groups: dict[tuple, list[Mapping[str, Any]]] = {}
    for r in rows:
        if r["segment"] == segment:
            groups.setdefault(tuple(r[c] for c in by), []).append(r)
    out = []
    for key, rs in groups.items():
        col = {k: np.array([float(r[k]) for r in rs]) for k in ("max_abs", "median_abs", "q25_abs", "q75_abs")}
        out.append({**dict(zip(by, key)), "runs": len(rs), "reached_end": sum(r["termination"] == "end" for r in rs),
                    "degraded": sum(r.get("verdict") == "degraded" for r in rs),
                    "median_abs": float(np.median(col["median_abs"])),
                    "q25_abs": float(np.median(col["q25_abs"])), "q75_abs": float(np.median(col["q75_abs"])),
                    "max_abs": float(np.median(col["max_abs"])),
                    "max_abs_q25": float(np.percentile(col["max_abs"], 25)),
                    "max_abs_q75": float(np.percentile(col["max_abs"], 75)),
                    "median_abs_q25": float(np.percentile(col["median_abs"], 25)),
                    "median_abs_q75": float(np.percentile(col["median_abs"], 75))})
    return out
