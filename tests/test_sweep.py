"""Sweeps: rows equal single runs with the same seeds, the cache is used, Dask gives the local
results, points are validated and the command line works."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

import offset_tracking.studies.sweep as sweep_mod
from offset_tracking.cli import app
from offset_tracking.scenario import ScenarioError, load_scenario
from offset_tracking.simulation import simulate
from offset_tracking.studies.sweep import (Sweep, apply_changes, grid_of, parse_axis, random_points, read_table, run_sweep,
                                   summarise, zipped)


@pytest.fixture(scope="module")
def field():
    # a short field-plant scenario (noise, bias, dropouts: seeds matter); stops after 20 s
    return load_scenario("path1_rear_field").with_changes(simulation={"max_time": 20.0})


def _same(rows_a, rows_b) -> bool:
    """Equal tables, NaN (a segment the run never reached) equal to NaN."""
    def key(v):
        return "nan" if isinstance(v, float) and np.isnan(v) else v
    return [{k: key(v) for k, v in r.items()} for r in rows_a] == [{k: key(v) for k, v in r.items()} for r in rows_b]


def _single(scenario, horizon, seed):
    sc = scenario.with_changes(controller={"horizon": horizon}, simulation={"seed": seed})
    return simulate(sc)


def test_sweep_rows_equal_single_runs_with_the_same_seeds(field):
    sweep = Sweep(field, grid_of({"controller.horizon": [1.5, 2.5]}), seeds=[3, 4])
    result = run_sweep(sweep, workers=2)
    assert result.computed == 4 and result.cached == 0
    assert [(r["controller.horizon"], r["seed"]) for r in result.where(segment="all")] == [
        (1.5, 3), (1.5, 4), (2.5, 3), (2.5, 4)]
    seen = set()
    for row in result.rows:
        run = _single(field, row["controller.horizon"], row["seed"])
        m = run.metrics[row["segment"]]
        for key in ("max_abs", "median_abs", "q25_abs", "q75_abs", "rms", "n"):
            assert row[key] == m[key] or (np.isnan(row[key]) and np.isnan(m[key])), (row, key)
        assert row["termination"] == run.termination
        seen.add(row["seed"])
    assert seen == {3, 4}
    # the seeds do change the noise: different seeds, different numbers
    a, b = result.where(segment="all")[:2]
    assert a["max_abs"] != b["max_abs"]


def test_cached_sweep_is_not_recomputed(field, tmp_path, monkeypatch):
    sweep = Sweep(field, grid_of({"controller.horizon": [1.5, 2.5]}), seeds=[0, 1])
    first = run_sweep(sweep, cache=tmp_path)
    assert (first.computed, first.cached) == (4, 0)

    def forbidden(*args, **kwargs):
        raise AssertionError("a cached job was recomputed")

    monkeypatch.setattr(sweep_mod, "run_job", forbidden)
    second = run_sweep(sweep, cache=tmp_path)
    assert (second.computed, second.cached) == (0, 4)
    assert _same(second.rows, first.rows)
    monkeypatch.undo()
    # one new point: only its jobs run
    more = Sweep(field, grid_of({"controller.horizon": [1.5, 2.5, 3.0]}), seeds=[0, 1])
    third = run_sweep(more, cache=tmp_path)
    assert (third.computed, third.cached) == (2, 4)
    # a change anywhere in the scenario is a different job
    other = Sweep(field.with_changes(simulation={"speed": 1.2}), grid_of({"controller.horizon": [1.5]}), seeds=[0])
    assert run_sweep(other, cache=tmp_path).computed == 1


def test_points_sharing_a_cached_run_keep_their_own_labels(field, tmp_path):
    # two points that resolve to the same scenario (a tag, a field set to its own value) share one
    # cached run; each row must still carry its own point's columns
    h = field.controller.horizon
    points = [{"tag": "paper", "controller.horizon": h}, {"tag": "tuned", "controller.horizon": h},
              {"tag": "plain", "controller.horizon": h, "controller.heading_gain": field.controller.heading_gain}]
    for attempt in range(2):
        result = run_sweep(Sweep(field, points, seeds=[0]), cache=tmp_path)
        assert result.cached == (0 if attempt == 0 else 3)
        rows = result.where(segment="all")
        assert [r["tag"] for r in rows] == ["paper", "tuned", "plain"]
        assert [r["controller.heading_gain"] for r in rows] == ["", "", field.controller.heading_gain]
        assert len({r["max_abs"] for r in rows}) == 1


def test_cache_sees_a_changed_points_file(tmp_path):
    from offset_tracking.geometry import Path, arc, straight

    def write_path(radius):
        path = Path.from_primitives([straight(5.0), arc(radius, 10.0, "left"), straight(5.0)])
        pts = np.array([path.position(s) for s in np.arange(0.0, path.length, 0.1)])
        np.savetxt(tmp_path / "row.csv", pts, delimiter=",")

    sc = load_scenario("path1_rear")
    data = sc.model_dump()
    data["path"] = {"points_file": "row.csv"}
    sc = type(sc).from_dict(data, base_dir=str(tmp_path))
    write_path(20.0)
    first = run_sweep(Sweep(sc), cache=tmp_path / "c")
    write_path(8.0)
    second = run_sweep(Sweep(sc), cache=tmp_path / "c")
    assert (first.computed, second.computed) == (1, 1)
    assert second.rows[0]["max_abs"] > 1.5 * first.rows[0]["max_abs"]
    assert run_sweep(Sweep(sc), cache=tmp_path / "c").computed == 0


def test_the_seed_is_not_a_sweep_field(field):
    with pytest.raises(ValueError, match="--seeds"):
        Sweep(field, grid_of({"simulation.seed": [1, 2]}))


def test_table_round_trip_and_summary(field, tmp_path):
    sweep = Sweep(field, zipped({"controller.horizon": [1.5, 2.5], "controller.heading_gain": [0.5, 0.7]}),
                  seeds=[0, 1, 2])
    result = run_sweep(sweep)
    file = result.write_csv(tmp_path / "t.csv")
    back = read_table(file)
    assert len(back) == len(result.rows)
    for a, b in zip(back, result.rows):
        assert a.keys() == b.keys()
        for k in a:
            assert _same([{k: a[k]}], [{k: b[k]}]), k
    summary = summarise(back, by=["controller.horizon"])
    assert [s["controller.horizon"] for s in summary] == [1.5, 2.5]
    for s in summary:
        peaks = [r["max_abs"] for r in back if r["segment"] == "all" and r["controller.horizon"] == s["controller.horizon"]]
        assert s["runs"] == 3 and s["max_abs"] == pytest.approx(float(np.median(peaks)))


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture
def dask_cluster():
    """A real dask.distributed scheduler and one worker process with 2 threads, on loopback."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    cmd = [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port),
           "--dashboard-address", ":0", "--no-show"]
    scheduler = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers", "1",
                               "--nthreads", "2", "--host", "127.0.0.1", "--dashboard-address", ":0"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        from distributed import Client

        deadline = time.monotonic() + 60
        while True:
            try:
                with Client(address, timeout="5s") as client:
                    client.wait_for_workers(1, timeout=30)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        yield address
    finally:
        for proc in (worker, scheduler):
            proc.terminate()
        for proc in (worker, scheduler):
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()


def test_dask_cluster_gives_the_local_results(field, dask_cluster, tmp_path):
    sweep = Sweep(field, grid_of({"controller.horizon": [1.5, 2.5]}), seeds=[0, 7])
    remote = run_sweep(sweep, scheduler=dask_cluster, cache=tmp_path)
    local = run_sweep(sweep, workers=1)
    assert remote.computed == 4
    assert _same(remote.rows, local.rows)
    # and what it cached is what a local run reads back
    assert _same(run_sweep(sweep, cache=tmp_path).rows, local.rows)


def test_law_switch_and_validation(field):
    sc = apply_changes(field, {"controller.law": "backstepping", "controller.lateral_gain": 0.3})
    assert sc.controller.law == "backstepping" and sc.controller.lateral_gain == 0.3
    # the other fields come from the law's defaults for this implement (paper's gains)
    assert sc.controller.heading_gain == field.params_for("backstepping").heading_gain
    with pytest.raises(ScenarioError, match="horizon_typo"):
        apply_changes(field, {"controller.horizon_typo": 1.0})
    with pytest.raises(ScenarioError, match="horizon"):
        Sweep(field, [{"controller.horizon": -1.0}])
    with pytest.raises(ScenarioError, match="unknown scenario section 'nope'"):
        apply_changes(field, {"nope.x": 1})
    assert apply_changes(field, {"tag": "anything"}) == field


def test_parse_axis():
    assert parse_axis("controller.horizon=0.5:3.5:7") == ("controller.horizon", [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5])
    assert parse_axis("controller.law=backstepping,optimal_predictive") == (
        "controller.law", ["backstepping", "optimal_predictive"])
    assert parse_axis("simulation.speed=1,2") == ("simulation.speed", [1, 2])
    assert parse_axis("controller.horizon=1:3") == ("controller.horizon", (1.0, 3.0))
    for bad, message in (("controller.horizon", "a sweep parameter is 'field=values'"),
                         ("horizon=1,2", "a sweep field is 'section.field'"),
                         ("controller.horizon=a:b", "a range is lo:hi or lo:hi:n with numbers"),
                         ("controller.horizon=1:2:0", "a range is lo:hi \\(random\\) or lo:hi:n"),
                         ("controller.horizon=", "no values")):
        with pytest.raises(ValueError, match=message):
            parse_axis(bad)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 40), lo=st.floats(-10, 10), width=st.floats(0.01, 10), seed=st.integers(0, 2**16))
def test_random_points_cover_their_box(n, lo, width, seed):
    pts = random_points(n, {"controller.horizon": (lo, lo + width), "controller.heading_gain": (1.0, 2.0)}, seed)
    assert len(pts) == n
    h = np.array([p["controller.horizon"] for p in pts])
    assert np.all((h >= lo) & (h <= lo + width))
    # Latin hypercube: exactly one sample in each of the n strata of every axis
    strata = np.floor((h - lo) / width * n).clip(0, n - 1)
    assert len(set(strata.tolist())) == n
    assert random_points(n, {"controller.horizon": (lo, lo + width), "controller.heading_gain": (1.0, 2.0)},
                         seed) == pts


def test_sweep_command(tmp_path):
    out = tmp_path / "s.csv"
    res = CliRunner().invoke(app, ["sweep", "path1_rear", "-p", "controller.horizon=1.0:2.0:3", "--seeds", "1",
                                   "--workers", "1", "--cache", str(tmp_path / "c"), "--out", str(out),
                                   "--plot", "controller.horizon"])
    assert res.exit_code == 0, res.output
    rows = [r for r in read_table(out) if r["segment"] == "all"]
    assert [r["controller.horizon"] for r in rows] == [1.0, 1.5, 2.0]
    assert out.with_suffix(".png").stat().st_size > 10_000
    assert "3 runs computed, 0 from the cache" in res.output
    res = CliRunner().invoke(app, ["sweep", "path1_rear", "-p", "controller.horizon=1.0:2.0:3", "--cache",
                                   str(tmp_path / "c"), "--out", str(out)])
    assert "0 runs computed, 3 from the cache" in res.output
    res = CliRunner().invoke(app, ["sweep", "path1_rear", "-p", "controller.horizon=1:2"])
    assert res.exit_code == 2 and "--random" in res.output
    res = CliRunner().invoke(app, ["sweep", "path1_rear", "-p", "controller.law=backstepping,lateral_servoing",
                                   "--no-cache", "--out", str(out), "--plot", "controller.law"])
    assert res.exit_code == 2 and "not numbers" in res.output
    res = CliRunner().invoke(app, ["sweep", "path1_rear", "-p", "controller.bogus=1,2", "--no-cache"])
    assert res.exit_code == 2 and "bogus" in res.output


# ---- bounds, interruption, the cache shared by processes ----------------------------------------------

def test_sizes_are_bounded_before_anything_is_made(field):
    """A sweep's size is checked before its points are made or a run starts (a 1e9-value axis once
    filled 24 GB): values per axis, points × seeds, seeds, random samples, workers."""
    with pytest.raises(ValueError, match=r"'controller.horizon=1:2:1e9': 1000000000 values, more than 10000"):
        parse_axis("controller.horizon=1:2:1e9")
    with pytest.raises(ValueError, match=r"must be finite"):
        parse_axis("controller.horizon=1:nan:3")
    with pytest.raises(ValueError, match=r"the grid has 1000 \(controller.horizon\) × 100 \(controller.heading_gain\) "
                                         r"= 100000 points, more than 20000"):
        grid_of({"controller.horizon": [1.0] * 1000, "controller.heading_gain": [0.5] * 100})
    with pytest.raises(ValueError, match=r"200 point\(s\) × 1000 seed\(s\) = 200000 runs, more than 20000"):
        Sweep(field, [{"controller.horizon": 1.0}] * 200, seeds=range(1000))
    with pytest.raises(ValueError, match=r"at most 10000 seeds per point, got 20000"):
        Sweep(field, seeds=range(20000))
    with pytest.raises(ValueError, match=r"random samples must be 1 … 20000, got 100000"):
        random_points(100_000, {"controller.horizon": (1.0, 2.0)})
    with pytest.raises(ValueError, match=r"workers must be 1 … 64, got 1000"):
        run_sweep(Sweep(field), workers=1000)
    from offset_tracking.studies.tuning import tune

    with pytest.raises(ValueError, match=r"budget must be 1 … 10000 simulations, got 1000000"):
        tune(field, "backstepping", budget=1_000_000)


def test_every_point_is_checked_on_its_path_before_the_sweep_starts(field, monkeypatch):
    """A point that makes the scenario inconsistent is refused before any run, naming the point."""
    monkeypatch.setattr(sweep_mod, "run_job", lambda *a: pytest.fail("a run started"))
    with pytest.raises(ScenarioError, match=r'sweep point \{"initial.implement_s": 90.0\}: 1 problem\(s\)\n  - '
                                            r"initial.implement_s: 90 m is not on the path"):
        Sweep(field, grid_of({"initial.implement_s": [0.0, 90.0]}))


def test_the_cache_holds_no_nan_and_reads_back_what_was_computed(field, tmp_path):
    """A segment a run never reaches has NaN statistics: stored as null (valid JSON), read back NaN."""
    sweep = Sweep(field.with_changes(simulation={"max_time": 5.0}), seeds=[0])
    first = run_sweep(sweep, cache=tmp_path)
    assert any(isinstance(v, float) and np.isnan(v) for r in first.rows for v in r.values())
    files = list(tmp_path.rglob("*.json"))
    assert len(files) == 1 and "NaN" not in files[0].read_text()
    json.loads(files[0].read_text(), parse_constant=lambda c: pytest.fail(f"{c} in the cache"))
    assert _same(run_sweep(sweep, cache=tmp_path).rows, first.rows)


def _write_the_same_entry(cache, key, times):
    for k in range(times):
        sweep_mod.store(cache, key, [{"segment": "all", "max_abs": float(k), "n": k}])


def test_two_processes_writing_the_same_cache_entry_never_fail(tmp_path):
    """Two sweeps on one cache may finish the same job at once: each writes its own temporary file (a
    shared 'key.tmp' failed 55 times in 3000), and the entry is always whole."""
    import multiprocessing

    key = "ab" * 32
    procs = [multiprocessing.get_context("fork").Process(target=_write_the_same_entry, args=(tmp_path, key, 1500))
             for _ in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=120)
    assert [p.exitcode for p in procs] == [0, 0]
    entry = tmp_path / key[:2] / f"{key}.json"
    assert json.loads(entry.read_text())[0]["segment"] == "all"
    assert not list(tmp_path.rglob("*.tmp"))


def test_ctrl_c_keeps_the_finished_runs_and_exits_130_at_once(tmp_path):
    """A real SIGINT to the process group of a running sweep (as Ctrl-C sends it): the pending runs are
    cancelled, the finished ones cached, the command says so and exits 130 within about a second; a
    rerun continues from the cache."""
    import os
    import re
    import signal

    cache, total = tmp_path / "cache", 200  # far more than finish before the signal lands, even on a loaded machine
    cmd = [sys.executable, "-m", "offset_tracking.cli", "sweep", "path1_rear", "-p",
           f"controller.horizon=1:3:{total}", "--workers", "2", "--cache", str(cache), "--out", str(tmp_path / "out")]
    # SIGINT back to its default in the child: a runner started in the background (`make test &`)
    # has it ignored, and an ignored signal is inherited (Python then installs no handler)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env={**os.environ, "MPLBACKEND": "Agg"},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 120
        while len(list(cache.rglob("*.json"))) < 3:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the sweep did not start"
            time.sleep(0.02)
        sent = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=30)
        seconds = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, (out, err)
    assert seconds < 2.0, f"took {seconds:.2f} s to stop"  # 0.2–0.5 s measured
    found = re.search(rf"interrupted: (\d+) of {total} runs cached; rerun to continue", out)
    assert found, (out, err)
    kept = int(found.group(1))
    assert 3 <= kept < total and len(list(cache.rglob("*.json"))) == kept
    assert not list(cache.rglob("*.tmp")) and "Traceback" not in err
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())  # no partial table
    res = CliRunner().invoke(app, cmd[3:])
    assert res.exit_code == 0, res.output
    assert f"{total - kept} runs computed, {kept} from the cache" in res.output
