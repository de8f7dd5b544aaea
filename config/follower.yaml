# ROS 2 parameters of the simulated vehicle (uav_isac_ros/nodes/follower.py): every parameter it declares, with its
# default.
#   .venv/bin/follower --ros-args --params-file config/follower.yaml
# test/ros/test_ros_params_files.py loads this file: the node takes every value, and no key is unknown.
/**:
  ros__parameters:
    # natural frequency / 2 pi of the critically damped position response [Hz] (> 0)
    bandwidth_hz: 1.0
    # limit of the norm of the horizontal acceleration [m/s^2] (> 0)
    max_acceleration_mps2: 5.0
    # standard deviation of the Gaussian position noise per axis [m] (>= 0)
    noise_std_m: 0.0
    # seed of the position noise; read at start only; read-only
    random_seed: 0
    # integration and vehicle_pose publication rate [Hz] (> 0)
    rate_hz: 20.0
    # --- CONTRACT section 6, declared by the follower once the vehicle branch (RotorPy) lands ---
    # vehicle model: second_order (the critically damped response above) or rotorpy (RotorPy's multirotor with
    # its SE(3) controller fed by setpoint_trajectory)
    vehicle_model: second_order
    # RotorPy airframe preset (vehicle_model rotorpy)
    airframe: hummingbird
    # constant wind [x, y] in the plan frame [m/s] (vehicle_model rotorpy)
    wind_mps: [0.0, 0.0]
    # tilt limit of the attitude command [deg] (as PX4's MPC_TILTMAX_AIR)
    tilt_max_deg: 45.0
