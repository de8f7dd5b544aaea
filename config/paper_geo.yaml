# The paper scenario (config/paper.yaml) geo-referenced (CONTRACT section 5): the same parameters,
# the origin at PX4 SITL's default home (47.3977 N, 8.5456 E, 488 m AMSL), and the users and the
# sensing disc in latitude and longitude. Loaded, it is config/paper.yaml's scenario to within 1e-8 m
# (test/test_geo.py), in the ENU tangent plane at the origin (x east, y north).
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
origin_lat_deg: 47.3977
origin_lon_deg: 8.5456
origin_alt_m: 488.0
users_geo:  # [lat, lon] in degrees (WGS84)
  - [47.39895912137372, 8.543613081074318]
  - [47.39904905746155, 8.547719383793854]
  - [47.39716034565504, 8.547917993188628]
  - [47.396171042867174, 8.546394725646394]
  - [47.396710654511196, 8.543348254346553]
sensing_regions:
  - circle_geo: {center: [47.3977, 8.5456], radius: 50.0}
