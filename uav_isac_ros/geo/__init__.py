"""Geo-referencing (CONTRACT section 5): the plan's origin and the ENU tangent plane at it
(``origin``), and the scenario's geographic inputs converted to metres at load time (``inputs``).

Pure Python (pymap3d for the geodesy); nothing here imports ROS.
"""
from uav_isac_ros.geo.origin import MAX_DISTANCE_M, ORIGIN_KEYS, Origin

__all__ = ["MAX_DISTANCE_M", "ORIGIN_KEYS", "Origin"]
