"""``destroy_node`` ends a node for good: a later node of the same name keeps logging to /rosout.

rcl keeps one /rosout publisher per logger name for the whole process and removes it when a node
of that name is finalized. rclpy's lifecycle node is finalized only when its state machine goes,
which (without ``ManagedNode.destroy_node``) waits for the garbage collector: an old world's
planner collected while a new one runs silenced the new one's /rosout (a CI failure: the
operations tests' "DISCONTINUOUS switch" warning never reached /rosout).
"""
from __future__ import annotations

import gc
import os

import pytest
from rcl_interfaces.msg import Log

from uav_isac_ros.nodes.planner import PlannerNode
from uav_isac_ros.nodes.sensing import SensingNode

from .rostest_utils import Collector, Spinner, child_pids, repeat_until, wait_until

WORKER = b"uav_isac_ros.planner.worker"  # the planning worker's command line (python -m ...)


@pytest.mark.parametrize("node_class, name", [(PlannerNode, "planner"), (SensingNode, "sensing")])
def test_a_destroyed_node_does_not_silence_the_rosout_of_its_successor(node_class, name):
    first = Spinner()
    try:
        old = first.add(node_class(context=first.context))
    finally:
        first.close()  # destroy_node and context shutdown; the old world stays referenced for now, as a fixture's does
    second = Spinner()
    try:
        new = second.add(node_class(context=second.context))
        rosout = Collector(second.node("rosout_reader"), Log, "/rosout", 100)
        wait_until(lambda: rosout.sub.get_publisher_count() >= 2, 10.0, "the /rosout publishers of both nodes")

        def logged(text: str) -> None:
            repeat_until(lambda: new.get_logger().warning(text),
                         lambda: any(m.name == name and m.msg == text for m in rosout.messages),
                         10.0, f"'{text}' on /rosout")

        logged("before the old node is collected")
        del old, first
        gc.collect()  # before the fix: finalizes the old rcl node, which unregisters the publisher of ``name``
        logged("after the old node is collected")
    finally:
        second.close()


def test_a_planner_stopped_at_its_activation_leaves_no_worker_process_behind():
    """A stop signal at activation shuts the context down: rclpy then raises from ``trigger_activate`` after
    ``on_activate`` ran, so the constructor raises and ``run_node`` has no node to destroy. Before the fix the worker
    that configure started outlived the node (a CI failure: its "ready" hit a closed pipe, and its traceback reached
    the node's log)."""
    import threading

    from rclpy.parameter import Parameter

    class StoppedAtActivation(PlannerNode):
        def on_activate(self, state):
            result = super().on_activate(state)
            self.context.try_shutdown()  # what the node's SIGINT handler does
            return result

    before = set(child_pids(os.getpid(), WORKER))
    spinner = Spinner()
    try:
        with pytest.raises(Exception, match="context is invalid"):
            StoppedAtActivation(context=spinner.context, parameter_overrides=[Parameter("restore_plan", value=False)])
        for th in threading.enumerate():  # the worker's start, if it has begun, gives up once the worker is closed
            if th.name == "planner-worker-start":
                th.join(30.0)
                assert not th.is_alive()
        assert set(child_pids(os.getpid(), WORKER)) - before == set()
    finally:
        spinner.close()
