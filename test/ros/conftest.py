"""ROS isolation for every test in test/ros: set before any rclpy context is initialized.

Each pytest session gets its own ROS_DOMAIN_ID (1..101, from the process id) and
discovery limited to this machine, so concurrent sessions, demos or other ROS 2
processes never see each other's topics. Subprocess nodes inherit the variables.
"""
import os

os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 101)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.setdefault("PYTHONUNBUFFERED", "1")
