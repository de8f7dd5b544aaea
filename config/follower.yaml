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
    # vehicle model, read at start (read-only): second_order (the critically damped response above, fed by setpoint
    # and setpoint_velocity) or rotorpy (RotorPy's multirotor with its SE(3) controller fed by setpoint_trajectory;
    # bandwidth_hz, max_acceleration_mps2, noise_std_m and random_seed are second_order's)
    vehicle_model: second_order
    # RotorPy airframe preset (vehicle_model rotorpy): hummingbird, crazyflie, crazyflie_brushless or px4_sih_quadx; read-only
    airframe: hummingbird
    # constant wind [x, y] in the plan frame [m/s] (vehicle_model rotorpy); read-only
    wind_mps: [0.0, 0.0]
    # tilt limit of the commanded thrust direction [deg] (as PX4's MPC_TILTMAX_AIR), in (0, 90); read-only
    tilt_max_deg: 45.0
    # publish vehicle_pose from the start, the vehicle at rest at initial_position_m, and fly the first setpoint from
    # there (false: the vehicle appears at the first setpoint); read-only
    initial_pose: false
    # [x, y, z] where the vehicle waits with initial_pose true [m]; read-only
    initial_position_m: [0.0, 0.0, 20.0]
    # frame of the initial pose (with initial_pose true; later poses are in the setpoint's frame); read-only
    frame_id: map
