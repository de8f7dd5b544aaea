"""The trajectory server's parameters: a rate or an acceleration that is not a finite number > 0 is refused with a
reason naming it, and a new ``transfer_acceleration_mps2`` is taken by the stream (not written and ignored)."""
from __future__ import annotations

import math
import os
import threading
import time

import pytest
from rclpy.parameter import Parameter

from uav_isac_ros.nodes.trajectory_server import TrajectoryServerNode

from .rostest_utils import Spinner


@pytest.fixture
def server():
    spinner = Spinner(num_threads=2)
    try:
        yield spinner.add(TrajectoryServerNode(context=spinner.context, parameter_overrides=[
            Parameter("autostart", value=False)]))
    finally:
        spinner.close()


@pytest.mark.parametrize("name", ["setpoint_rate_hz", "transfer_acceleration_mps2"])
@pytest.mark.parametrize("value", [0.0, -1.0, math.inf, math.nan])
def test_a_rate_or_acceleration_that_is_not_positive_is_refused(server, name, value):
    before = server.get_parameter(name).value
    result = server.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful and name in result.reason
    assert server.get_parameter(name).value == before


def test_a_new_transfer_acceleration_is_the_streams(server):
    assert server._stream.default_acceleration_mps2 == 2.0
    result = server.set_parameters([Parameter("transfer_acceleration_mps2", value=3.5)])[0]
    assert result.successful and server._stream.default_acceleration_mps2 == 3.5


@pytest.mark.skipif(os.geteuid() != 0, reason="raising a thread's priority needs root or CAP_SYS_NICE")
def test_the_setpoint_thread_runs_at_the_stream_niceness():
    spinner = Spinner(num_threads=2)
    try:
        node = spinner.add(TrajectoryServerNode(context=spinner.context, parameter_overrides=[
            Parameter("stream_nice", value=-3)]))
        thread = node._stream_thread
        assert thread is not None and thread.is_alive()
        deadline = time.monotonic() + 10.0
        while os.getpriority(os.PRIO_PROCESS, thread.native_id) != -3 and time.monotonic() < deadline:
            time.sleep(0.01)  # the thread sets its own niceness as it starts
        assert os.getpriority(os.PRIO_PROCESS, thread.native_id) == -3
        assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) == os.getpriority(os.PRIO_PROCESS, 0)
    finally:
        spinner.close()
