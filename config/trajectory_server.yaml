# ROS 2 parameters of the trajectory server (uav_isac_ros/nodes/trajectory_server.py, CONTRACT section 6): every
# parameter it declares, with its default.
#   .venv/bin/trajectory_server --ros-args --params-file config/trajectory_server.yaml
# The keys it shares with the other nodes (frame_id) equal config/params.yaml.
# test/ros/test_ros_params_files.py loads this file: the node takes every value, and no key is unknown.
/**:
  ros__parameters:
    # frame of vehicle poses before the first trajectory (then the trajectory's frame)
    frame_id: map
    # rate of setpoint, setpoint_velocity and setpoint_trajectory [Hz] (> 0); taken at the next activation
    setpoint_rate_hz: 10.0
    # acceleration limit of transfers and holds when the plan has no max_acceleration_mps2 [m/s^2] (> 0); taken by the next transfer or hold
    transfer_acceleration_mps2: 2.0
    # disc radius of the tracking monitor [m] (>= 0); .nan: the plan's tracking_tolerance_m (plan_parameters); read-only
    tracking_tolerance_m: .nan
    # niceness of the setpoint stream's thread (-20..19); below the process's needs root or CAP_SYS_NICE; read-only
    stream_nice: -10
    # configure and activate the node at start (lifecycle); read at start only; read-only
    autostart: true
