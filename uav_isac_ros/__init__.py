"""uav_isac_ros: UAV ISAC trajectory planning with on-demand sensing guarantees.

Entry point: ``uav_isac_ros.planner.plan(scenario)``. The layout (docs/architecture.md):
``scenario`` (the input schema), ``model/`` (what every method and the judge share: the system
model, regions, CRB, Omega, shares, loops), ``check/`` and ``certificate/`` (the judge and its
proof), ``planner/`` (the pipeline, the method registry, records, statuses, results),
``methods/`` (the plug-ins: ``nlp/`` is ``default``, ``scp/`` the SCP family), ``operations/``
(what the nodes decide, without ROS), ``cli/`` (the command-line tools), ``nodes/`` (the ROS 2
glue: the only part that imports rclpy), ``reproduce/`` (the paper's Section V).
"""
__version__ = "0.1.0"
