# ROS 2 parameters of the trajectory server (uav_isac_ros/nodes/trajectory_server.py, CONTRACT section 6): every
# parameter it declares, with its default.
#   .venv/bin/trajectory_server --ros-args --params-file config/trajectory_server.yaml
# The scenario keys it shares with the other nodes equal config/params.yaml (and config/paper.yaml).
# test/ros/test_ros_params_files.py loads this file: the node takes every value, and no key is unknown.
# (Written before the server branch landed, from CONTRACT section 6: the integrator completes it with every
# parameter the node declares.)
/**:
  ros__parameters:
    # frame of every coordinate
    frame_id: map
    # tracking tolerance eps the trajectory was planned for: the tracking monitor's disc radius [m] (>= 0)
    tracking_tolerance_m: 0.0
    # rate of setpoint, setpoint_velocity and setpoint_trajectory [Hz] (> 0)
    setpoint_rate_hz: 10.0
    # configure and activate the node at start (lifecycle); read at start only; read-only
    autostart: true
