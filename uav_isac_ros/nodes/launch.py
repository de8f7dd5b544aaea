"""The console scripts ``planner``, ``sensing``, ``trajectory_server`` and ``follower``: a stop signal at any moment
ends the process quietly.

This module imports nothing heavy, so its handlers are in place before rclpy, numpy or the planner
load: a SIGINT or SIGTERM during those imports ends the process at once with code 0 and no traceback
(CONTRACT section 5, "Faults"; ``os._exit``: nothing has started yet that needs a cleanup, and an
exception raised inside an extension module's initialisation would come out as an ImportError
with a traceback). ``nodes.base.run_node`` then replaces them with handlers that shut the ROS
context down. SIGQUIT prints the stack of every thread to stderr (the node's log) and the node goes on: what a
node that does not stop is doing (``faulthandler``, which needs neither the GIL nor a running interpreter loop).
"""
from __future__ import annotations

import faulthandler
import os
import signal
from typing import Optional


def _quiet_exit(signum, frame) -> None:  # noqa: ARG001 - the signal handler's signature
    os._exit(0)


def _quiet_signals() -> None:
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _quiet_exit)
    faulthandler.register(signal.SIGQUIT, all_threads=True)


def planner(args: Optional[list[str]] = None) -> int:
    """``ros2 run uav_isac_ros planner``."""
    _quiet_signals()
    from uav_isac_ros.nodes.planner import main

    return main(args)


def sensing(args: Optional[list[str]] = None) -> int:
    """``ros2 run uav_isac_ros sensing``."""
    _quiet_signals()
    from uav_isac_ros.nodes.sensing import main

    return main(args)


def trajectory_server(args: Optional[list[str]] = None) -> int:
    """``ros2 run uav_isac_ros trajectory_server`` (the onboard source of setpoints)."""
    _quiet_signals()
    from uav_isac_ros.nodes.trajectory_server import main

    return main(args)


def follower(args: Optional[list[str]] = None) -> int:
    """``ros2 run uav_isac_ros follower`` (the simulated vehicle)."""
    _quiet_signals()
    from uav_isac_ros.nodes.follower import main

    return main(args)
