# ROS 2 parameters of the planner node (uav_isac_ros/nodes/planner.py): every parameter it declares, with its default.
#   .venv/bin/planner --ros-args --params-file config/planner.yaml
# The scenario keys it shares with the other nodes equal config/params.yaml (and config/paper.yaml).
# test/ros/test_ros_params_files.py loads this file: the node takes every value, and no key is unknown.
/**:
  ros__parameters:
    # UAV altitude H [m] (> 0)
    altitude_m: 20.0
    # trajectory period T [s] (> 0)
    period_s: 100.0
    # number of slots N per period (>= 3)
    num_slots: 25
    # maximum UAV speed V [m/s] (> 0)
    max_speed_mps: 10.0
    # acceleration limit A of the commanded periodic cubic spline [m/s^2] (NaN (default): no limit, the commanded
    # position is linear between poses; > 0: the spline, |p'| <= max_speed_mps and |p''| <= A proven at every t)
    max_acceleration_mps2: .nan
    # echo slots L per localization (>= 3)
    localization_slots: 5
    # transmit power P [dBm]
    transmit_power_dbm: 20.0
    # reference channel gain beta at 1 m [dB]
    channel_gain_db: -60.0
    # communication noise power sigma^2 [dBm]
    comm_noise_dbm: -100.0
    # sensing noise power sigma_0^2 [dBm]
    sensing_noise_dbm: -100.0
    # radar cross section times receive gain sigma_r*G_r [dB]
    rcs_gain_db: 53.0
    # range-noise scale alpha_t (variance = alpha_t / SNR) (> 0)
    range_noise_scale: 100.0
    # localization CRB limit xi_l [m^2] (> 0)
    crb_max_m2: 10.0
    # horizontal detection radius d0_bar [m] (> 0)
    detection_radius_m: 250.0
    # frame of every coordinate
    frame_id: map
    # seed of every random draw (>= 0)
    random_seed: 0
    # echo-SNR detection threshold xi_d [dB] (NaN (default): use detection_radius_m; a finite value overrides
    # detection_radius_m)
    detection_snr_db: .nan
    # planning method: default, scp, paper, taylor-adaptive, taylor-fixed
    method: default
    # SCP iteration cap (>= 1)
    max_iterations: 100
    # relative objective improvement that stops SCP (> 0)
    tolerance: 0.0001
    # wall-clock limit of one plan [s] (> 0)
    time_limit_s: 120.0
    # processes a plan may use; the plan does not depend on it beyond its time (0 (default): the machine's
    # cores; else >= 1)
    workers: 0
    # tracking tolerance eps: the vehicle is anywhere within eps of pose n in slot n, and the plan is proven
    # for all such positions [m] (>= 0)
    tracking_tolerance_m: 0.0
    # replan when users, sensing regions or scenario parameters change (after auto_replan_delay_s)
    auto_replan: false
    # debounce of auto_replan: quiet time after the last change [s] (> 0)
    auto_replan_delay_s: 1.0
    # a re-plan's trajectory takes over this long after the request; the plan's time limit ends before [s] (>=
    # 1)
    switch_lead_s: 5.0
    # folder of the kept plan (empty: $ROS_HOME/uav_isac_ros/<node's fully qualified name>/); read-only
    state_dir: ""
    # on activation, publish the kept plan again (same stamps and poses); read-only
    restore_plan: true
    # address-space cap of the planning worker [MB]; 0: none (>= 0 (0: no cap))
    worker_memory_limit_mb: 0.0
    # WGS84 latitude of the plan frame's origin [deg] (NaN (default): no origin; all three of origin_lat_deg,
    # origin_lon_deg, origin_alt_m or none)
    origin_lat_deg: .nan
    # WGS84 longitude of the plan frame's origin [deg] (NaN (default): no origin; all three of origin_lat_deg,
    # origin_lon_deg, origin_alt_m or none)
    origin_lon_deg: .nan
    # altitude of the plan frame's origin above mean sea level [m] (NaN (default): no origin; all three of
    # origin_lat_deg, origin_lon_deg, origin_alt_m or none)
    origin_alt_m: .nan
    # configure and activate the node at start (lifecycle); read at start only; read-only
    autostart: true
