"""Run the tracking node and the simulated robot together as two processes (ROS 2's ``launch`` is
not among the PyPI wheels): a private ROS domain on loopback, logs in a folder, every wait bounded,
every process stopped at the end (its process group; and it dies with this process).

``python -m offset_tracking.field.ros_pair path1_rear`` runs a scenario through DDS and prints the
simulated robot's result (JSON); ``--mode realtime`` paces the clock at real time (the pose-to-
command latency is then the one a robot would see). The tests and ``benchmarks/ros_bench.py`` use
the same pieces.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path as FilePath
from typing import Any, Callable, Mapping

from .commands import LOCKSTEP_PROFILE

__all__ = ["PARENT_PID_VARIABLE", "IN_PROCESS_ARGS", "ros_environment", "free_domain", "NodeProcess", "node_command", "ros_args",
           "clean_shared_memory", "run_pair", "main"]

#: With this variable set to a process id, a node dies when that process does (SIGTERM through
#: PR_SET_PDEATHSIG) and exits at once if it is not its parent.
PARENT_PID_VARIABLE = "OFFSET_TRACKING_PARENT_PID"

#: ``rclpy.init`` arguments for a participant inside a process that is not a node (a probe, a test's
#: listener): no log file in ``~/.ros/log`` for it.
IN_PROCESS_ARGS = ["offset_tracking", "--ros-args", "--disable-external-lib-logs"]

#: Variables that would break the wheels' rclpy (another RMW makes ``rclpy.init`` exit with 102) or
#: leave loopback.
_UNSET = ("RMW_IMPLEMENTATION", "ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS")


def ros_environment(domain: int, log_dir: str | FilePath, **extra: str) -> dict[str, str]:
    """This process's environment (it carries the wheels' library path) for a node on ``domain``,
    loopback only, its ROS log files in ``log_dir``, the lock-step Fast DDS profile, and dying with
    this process."""
    env = {k: v for k, v in os.environ.items() if k not in _UNSET}
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_LOG_DIR=str(log_dir),
               PYTHONUNBUFFERED="1", RCUTILS_COLORIZED_OUTPUT="0",
               FASTDDS_DEFAULT_PROFILES_FILE=str(LOCKSTEP_PROFILE), **{PARENT_PID_VARIABLE: str(os.getpid())})
    env.update(extra)
    return env


def _domain_is_empty(domain: int, listen: float) -> bool:
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    ctx = Context()
    rclpy.init(args=IN_PROCESS_ARGS, context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = Node("domain_probe", context=ctx)
        end = time.monotonic() + listen
        others: list[str] = []
        while time.monotonic() < end and not others:
            time.sleep(0.05)
            others = [n for n, _ in node.get_node_names_and_namespaces() if n != "domain_probe"]
        node.destroy_node()
        return not others
    finally:
        ctx.try_shutdown()


def free_domain(tries: int = 8, listen: float = 0.5) -> int:
    """A ROS domain id in 1..100 that nobody on this machine uses: each candidate is joined for
    ``listen`` s from this process (on loopback) to see whether another node is there."""
    saved = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # read when the probe's participant is created
    try:
        rng = random.Random()
        for _ in range(tries):
            domain = rng.randint(1, 100)
            if _domain_is_empty(domain, listen):
                return domain
    finally:
        if saved is None:
            os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
        else:
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = saved
    raise RuntimeError(f"no empty ROS domain in {tries} tries")


def ros_args(**values: Any) -> list[str]:
    """``-p name:=value`` for each parameter (booleans as ``true`` / ``false``)."""
    out: list[str] = []
    for name, value in values.items():
        out += ["-p", f"{name}:={str(value).lower() if isinstance(value, bool) else value}"]
    return out


def node_command(which: str, **params: Any) -> list[str]:
    """The command line of ``"tracking"`` (``offset-tracking-ros-node``) or ``"robot"``
    (``offset-tracking-sim-robot``) with these parameters: the console script beside this Python,
    else ``python -m``."""
    script, module = {"tracking": ("offset-tracking-ros-node", "ros_node"),
                      "robot": ("offset-tracking-sim-robot", "sim_robot")}[which]
    path = FilePath(sys.executable).with_name(script)
    start = [str(path)] if path.exists() else [sys.executable, "-m", f"{__package__}.{module}"]
    return start + ["--ros-args", *ros_args(**params)]


class NodeProcess:
    """A node in its own process group: its JSON event lines (``print_events``) collected by a
    thread, its standard error in ``folder/name.log``.

    Parameters
    ----------
    name : str
        Names its log file.
    command : list of str
        The command line.
    env : mapping
        Its environment (:func:`ros_environment`).
    folder : str or pathlib.Path
        Where its log goes.
    """

    def __init__(self, name: str, command: list[str], env: Mapping[str, str], folder: str | FilePath) -> None:
        self.name = name
        self.log = FilePath(folder) / f"{name}.log"
        self._err = open(self.log, "w")
        self.p = subprocess.Popen(command, env=dict(env), stdout=subprocess.PIPE, stderr=self._err, text=True,
                                  start_new_session=True)
        self.events: list[dict] = []
        self._cond = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.p.stdout:
            with contextlib.suppress(json.JSONDecodeError):
                event = json.loads(line)
                with self._cond:
                    self.events.append(event)
                    self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def tail(self) -> str:
        """Its exit status and the end of its log."""
        return f"{self.name} (exit {self.p.poll()}), log:\n" + self.log.read_text()[-3000:]

    def wait_event(self, name: str, timeout: float, where: Callable[[dict], bool] = lambda e: True) -> dict:
        """The first event ``name`` for which ``where`` holds, waiting at most ``timeout`` s;
        :class:`AssertionError` with the end of the log otherwise."""
        end = time.monotonic() + timeout
        with self._cond:
            while True:
                found = next((e for e in self.events if e.get("event") == name and where(e)), None)
                if found is not None:
                    return found
                left = end - time.monotonic()
                if left <= 0 or (self.p.poll() is not None and not self._cond.wait(0.2)):
                    raise AssertionError(f"no {name!r} event from {self.tail()}")
                self._cond.wait(min(left, 0.5))

    def named(self, name: str) -> list[dict]:
        """Every event ``name`` so far."""
        with self._cond:
            return [e for e in self.events if e.get("event") == name]

    def wait_exit(self, timeout: float) -> int:
        """Its exit status, waiting at most ``timeout`` s."""
        try:
            return self.p.wait(timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{self.name} did not exit within {timeout} s; {self.tail()}") from None

    def stop(self, sig: int = signal.SIGINT, grace: float = 5.0) -> int | None:
        """``sig`` to the group, SIGKILL after ``grace`` s; the exit status (None: it had to be killed)."""
        killed = False
        if self.p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.p.pid, sig)
            try:
                self.p.wait(grace)
            except subprocess.TimeoutExpired:
                killed = True
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.p.pid, signal.SIGKILL)
                self.p.wait(grace)
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.p.pid, signal.SIGKILL)  # anything its group still holds
        self._err.close()
        return None if killed else self.p.returncode


def clean_shared_memory(since: float) -> None:
    """Remove the Fast DDS shared-memory files (``/dev/shm/fastdds_*``) made since ``since`` (Unix
    time) that no live process maps: what a participant killed with SIGKILL leaves behind."""
    shm = FilePath("/dev/shm")
    candidates = [f for f in shm.glob("fastdds_*") if f.stat().st_mtime >= since]
    if not candidates:
        return
    mapped: set[str] = set()
    for maps in FilePath("/proc").glob("[0-9]*/maps"):
        with contextlib.suppress(OSError):
            lines = maps.read_text().splitlines()
            mapped.update(line.rsplit(" ", 1)[-1].strip() for line in lines if "/dev/shm/" in line)
    for f in candidates:
        if str(f) not in mapped:
            with contextlib.suppress(OSError):
                f.unlink()


def run_pair(scenario: str, folder: str | FilePath, *, domain: int | None = None, timeout: float = 300.0,
             node: Mapping[str, Any] | None = None, robot: Mapping[str, Any] | None = None) -> dict:
    """Run ``scenario`` through DDS: the tracking node (sim time, reliable sensor subscriptions,
    the scenario's law and path) and the simulated robot; return the robot's result (its
    ``result`` event: termination, peak and median |e_I|, ticks, speed-up, latency).

    Parameters
    ----------
    scenario : str
        A scenario file or built-in name.
    folder : str or pathlib.Path
        For the logs.
    domain : int, optional
        The ROS domain; default :func:`free_domain`.
    timeout : float, default 300
        s (wall) for the run.
    node, robot : mapping, optional
        More parameters of each node (they override the defaults).

    Returns
    -------
    dict
        The robot's result.
    """
    folder = FilePath(folder)
    env = ros_environment(free_domain() if domain is None else domain, folder / "ros_log")
    started = time.time()
    tracking_params = {"use_sim_time": True, "print_events": True, "scenario": scenario, "path_source": "scenario",
                       "pose_reliability": "reliable", "heading_reliability": "reliable",
                       "steering_reliability": "reliable", **(node or {})}
    procs = [NodeProcess("tracking", node_command("tracking", **tracking_params), env, folder)]
    try:
        procs[0].wait_event("ready", 30)
        procs.append(NodeProcess("robot", node_command("robot", scenario=scenario, print_events=True, **(robot or {})),
                                 env, folder))
        return procs[1].wait_event("result", timeout)
    finally:
        if any(p.stop() is None for p in reversed(procs)):
            clean_shared_memory(started)


def main(argv: list[str] | None = None) -> None:
    """``python -m offset_tracking.field.ros_pair SCENARIO [--mode lockstep|realtime] [--max-time S]``."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario")
    parser.add_argument("--mode", default="lockstep", choices=("lockstep", "realtime"))
    parser.add_argument("--max-time", type=float, default=0.0, help="s of sim time (0: the scenario's)")
    parser.add_argument("--logs", default=None, help="folder for the logs (default: a temporary one)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        result = run_pair(args.scenario, args.logs or tmp, robot={"mode": args.mode, "max_time": args.max_time})
    print(json.dumps(result, indent=1))


if __name__ == "__main__":  # pragma: no cover
    main()
