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


import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def _own_ros_home(tmp_path_factory):
    """Each test module's nodes keep their plans (``state_dir``'s default under ``ROS_HOME``) in a folder of
    their own: a planner of one module never restores the plan of another's."""
    old = os.environ.get("ROS_HOME")
    os.environ["ROS_HOME"] = str(tmp_path_factory.mktemp("ros_home"))
    yield
    if old is None:
        os.environ.pop("ROS_HOME", None)
    else:
        os.environ["ROS_HOME"] = old
