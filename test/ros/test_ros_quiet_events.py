"""Every node's publishers and subscriptions carry no QoS event handler (``nodes.base.QuietEvents``): with one,
Fast DDS' wait can return at once for seconds while another process joins or leaves the domain, and the
executor's loop then starves the node's other threads of the GIL (the trajectory server's setpoint thread woke
up 2.4 s late around a planner's ``kill -9``)."""
from __future__ import annotations

import pytest
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.event_handler import EventHandler, SubscriptionEventCallbacks
from rclpy.parameter import Parameter

from uav_isac_ros.nodes.follower import FollowerNode
from uav_isac_ros.nodes.planner import PlannerNode
from uav_isac_ros.nodes.sensing import SensingNode
from uav_isac_ros.nodes.trajectory_server import TrajectoryServerNode

from .rostest_utils import Spinner

NODES = {"planner": PlannerNode, "sensing": SensingNode, "trajectory_server": TrajectoryServerNode,
         "follower": FollowerNode}


@pytest.fixture
def spinner():
    s = Spinner(num_threads=2)
    try:
        yield s
    finally:
        s.close()


@pytest.mark.parametrize("name", sorted(NODES))
def test_no_publisher_or_subscription_of_a_node_has_an_event_handler(spinner, name):
    overrides = [] if name == "follower" else [Parameter("autostart", value=False)]
    node = spinner.add(NODES[name](context=spinner.context, parameter_overrides=overrides))
    endpoints = list(node.publishers) + list(node.subscriptions)
    assert len(endpoints) >= 3  # /parameter_events and the node's own topics
    assert [e.topic_name for e in endpoints if e.event_handlers] == []
    assert not [w for w in node.waitables if isinstance(w, EventHandler)]  # (waitables of the executor's wait set)


def test_a_node_may_still_ask_for_an_event_handler(spinner):
    seen = []
    node = spinner.node("asks_for_one")
    sub = node.create_subscription(PoseStamped, "pose", lambda m: None, 10,
                                   event_callbacks=SubscriptionEventCallbacks(matched=seen.append,
                                                                                 use_default_callbacks=False))
    assert len(sub.event_handlers) == 1
    assert [e.topic_name for e in node.subscriptions if e is not sub and e.event_handlers] == []


def test_a_publisher_whose_qos_cannot_match_is_reported_from_the_graph(spinner):
    """Without event handlers the nodes read the graph (``QuietEvents.report_unmatched_publishers``, every
    ``QOS_WATCH_S`` by the nodes' timers): a volatile ``users`` publisher cannot reach the planner's latched
    subscription, and the planner names it (topic, node, policy) once; a latched one is not named."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from uav_isac_ros.nodes.base import latched_qos

    from .rostest_utils import wait_until

    planner = spinner.add(PlannerNode(context=spinner.context, parameter_overrides=[Parameter("autostart", value=False)]))
    volatile = spinner.node("volatile_station")
    volatile.create_publisher(PoseArray, "users", QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                                              durability=DurabilityPolicy.VOLATILE))
    latched = spinner.node("latched_station")
    latched.create_publisher(PoseArray, "users", latched_qos(1))
    wait_until(lambda: planner.count_publishers("/users") >= 2, 20.0, "the two users publishers in the graph")
    lines = wait_until(planner.report_unmatched_publishers, 20.0, "the unmatched publisher reported")
    assert len(lines) == 1, lines
    assert lines[0].startswith("/users: the publisher of /volatile_station offers durability volatile")
    assert "latched_station" not in lines[0] and "/planner receives nothing" in lines[0]
