"""The console scripts of the two ROS 2 nodes, importable without ROS: without the ``ros`` extra
they say what to install instead of failing on an import."""

from __future__ import annotations

import importlib
import os
from pathlib import Path as FilePath

__all__ = ["tracking_node", "sim_robot", "NEEDS_ROS", "LOCKSTEP_PROFILE"]

#: Fast DDS profile for a lock-stepped pair (fast acknowledgements; ``docs/ros2.md``).
LOCKSTEP_PROFILE = FilePath(__file__).with_name("lockstep_fastdds.xml")

NEEDS_ROS = ("the ROS 2 nodes need the ROS 2 Python wheels: pip install 'offset-tracking[ros]' (Linux x86_64; "
             "elsewhere, a ROS 2 installation with rclpy and its message packages, sourced)")


def _run(module: str) -> None:
    os.environ.setdefault("FASTDDS_DEFAULT_PROFILES_FILE", str(LOCKSTEP_PROFILE))
    try:
        node = importlib.import_module(f"{__package__}.{module}")
    except ImportError as exc:
        missing = exc.name or ""
        if missing.split(".")[0] in ("rclpy", "rcl_interfaces", "builtin_interfaces") or missing.endswith("_msgs"):
            raise SystemExit(f"error: {NEEDS_ROS} ({exc})") from None
        raise
    node.main()


def tracking_node() -> None:
    """``offset-tracking-ros-node``: the tracking node (:mod:`.ros_node`)."""
    _run("ros_node")


def sim_robot() -> None:
    """``offset-tracking-sim-robot``: the simulated robot (:mod:`.sim_robot`)."""
    _run("sim_robot")
