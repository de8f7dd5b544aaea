"""The ROS 2 glue: the only part of the package that imports rclpy.

``launch`` (the console scripts' entry: quiet signals from the first instruction on), ``base``
(what both nodes share: the managed-node base, QoS, parameters, ``run_node``), ``planner`` and
``sensing`` (the two nodes), ``domain`` (a free ROS domain id for tests and the demo, no ROS import).
"""
