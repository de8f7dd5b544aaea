# The project's reference scenario: the paper's Section V parameters.
# The paper does not give the user positions; these five users, spread over the
# 400 m x 400 m area centred on the sensing disc, are the project's choice
# (all outside the deployment region Omega, so detection binds).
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
crb_max_m2: 2.5
detection_radius_m: 250.0
frame_id: map
random_seed: 0
users:
  - [-150.0, 140.0]
  - [160.0, 150.0]
  - [175.0, -60.0]
  - [60.0, -170.0]
  - [-170.0, -110.0]
sensing_regions:
  - circle: {center: [0.0, 0.0], radius: 50.0}
max_acceleration_mps2: 3.0
tracking_tolerance_m: 1.5
