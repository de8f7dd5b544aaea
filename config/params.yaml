# ROS 2 parameters of both nodes (planner and sensing), equal to config/paper.yaml
# (test/test_config.py keeps them equal). Users and sensing regions are topics.
/**:
  ros__parameters:
    altitude_m: 20.0
    period_s: 100.0
    num_slots: 25
    max_speed_mps: 10.0
    localization_slots: 5
    transmit_power_dbm: 20.0
    channel_gain_db: -60.0
    comm_noise_dbm: -100.0
    sensing_noise_dbm: -100.0
    rcs_gain_db: 53.0
    range_noise_scale: 100.0
    crb_max_m2: 10.0
    detection_radius_m: 250.0
    frame_id: map
    random_seed: 0
