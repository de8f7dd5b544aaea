"""The trajectory server's parameters: a rate or an acceleration that is not a finite number > 0 is refused with a
reason naming it, and a new ``transfer_acceleration_mps2`` is taken by the stream (not written and ignored)."""
from __future__ import annotations

import math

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
