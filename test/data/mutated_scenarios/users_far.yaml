# mutated scenario (make_mutated_scenarios.py): users_far
altitude_m: 20.0
period_s: 40.0
num_slots: 10
max_speed_mps: 10.0
localization_slots: 3
transmit_power_dbm: 20.0
channel_gain_db: -60.0
comm_noise_dbm: -100.0
sensing_noise_dbm: -100.0
rcs_gain_db: 53.0
range_noise_scale: 100.0
crb_max_m2: 0.05
detection_radius_m: 120.0
frame_id: map
random_seed: 0
users:
- [20000000.0, 0.0]
sensing_regions:
- circle:
    center: [0.0, 0.0]
    radius: 20.0
max_iterations: 4
time_limit_s: 1.0
