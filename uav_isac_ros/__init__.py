"""uav_isac_ros: UAV ISAC trajectory planning with on-demand sensing guarantees.

The planning core (everything but ``planner_node`` and ``sensing_node``) imports
nothing from ROS. Entry point: ``uav_isac_ros.scp.plan(scenario)``.
"""
__version__ = "0.1.0"
