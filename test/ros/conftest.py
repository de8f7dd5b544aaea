"""ROS isolation for every test in test/ros: set before any rclpy context is initialized.

Each pytest session gets its own ROS_DOMAIN_ID (one in 1..101 that no DDS participant of this
machine uses, searched from a position given by the process id: ``uav_isac_ros.nodes.domain``) and
discovery limited to this machine, so concurrent sessions, demos or other ROS 2 processes never
see each other's topics. Subprocess nodes inherit the variables (the network-namespace test
sets its own discovery range).
"""
import os

from uav_isac_ros.nodes.domain import free_domain_id

os.environ["ROS_DOMAIN_ID"] = str(free_domain_id())
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.setdefault("PYTHONUNBUFFERED", "1")
