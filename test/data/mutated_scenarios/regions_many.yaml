# mutated scenario (make_mutated_scenarios.py): regions_many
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
- [-100.0, 60.0]
- [90.0, 70.0]
- [10.0, -110.0]
sensing_regions:
- circle:
    center: [0.0, 0.0]
    radius: 1.0
- circle:
    center: [1.0, 0.0]
    radius: 1.0
- circle:
    center: [2.0, 0.0]
    radius: 1.0
- circle:
    center: [3.0, 0.0]
    radius: 1.0
- circle:
    center: [4.0, 0.0]
    radius: 1.0
- circle:
    center: [5.0, 0.0]
    radius: 1.0
- circle:
    center: [6.0, 0.0]
    radius: 1.0
- circle:
    center: [7.0, 0.0]
    radius: 1.0
- circle:
    center: [8.0, 0.0]
    radius: 1.0
- circle:
    center: [9.0, 0.0]
    radius: 1.0
- circle:
    center: [10.0, 0.0]
    radius: 1.0
- circle:
    center: [11.0, 0.0]
    radius: 1.0
- circle:
    center: [12.0, 0.0]
    radius: 1.0
- circle:
    center: [13.0, 0.0]
    radius: 1.0
- circle:
    center: [14.0, 0.0]
    radius: 1.0
- circle:
    center: [15.0, 0.0]
    radius: 1.0
- circle:
    center: [16.0, 0.0]
    radius: 1.0
- circle:
    center: [17.0, 0.0]
    radius: 1.0
- circle:
    center: [18.0, 0.0]
    radius: 1.0
- circle:
    center: [19.0, 0.0]
    radius: 1.0
- circle:
    center: [20.0, 0.0]
    radius: 1.0
- circle:
    center: [21.0, 0.0]
    radius: 1.0
- circle:
    center: [22.0, 0.0]
    radius: 1.0
- circle:
    center: [23.0, 0.0]
    radius: 1.0
- circle:
    center: [24.0, 0.0]
    radius: 1.0
- circle:
    center: [25.0, 0.0]
    radius: 1.0
- circle:
    center: [26.0, 0.0]
    radius: 1.0
- circle:
    center: [27.0, 0.0]
    radius: 1.0
- circle:
    center: [28.0, 0.0]
    radius: 1.0
- circle:
    center: [29.0, 0.0]
    radius: 1.0
- circle:
    center: [30.0, 0.0]
    radius: 1.0
- circle:
    center: [31.0, 0.0]
    radius: 1.0
- circle:
    center: [32.0, 0.0]
    radius: 1.0
- circle:
    center: [33.0, 0.0]
    radius: 1.0
- circle:
    center: [34.0, 0.0]
    radius: 1.0
- circle:
    center: [35.0, 0.0]
    radius: 1.0
- circle:
    center: [36.0, 0.0]
    radius: 1.0
- circle:
    center: [37.0, 0.0]
    radius: 1.0
- circle:
    center: [38.0, 0.0]
    radius: 1.0
- circle:
    center: [39.0, 0.0]
    radius: 1.0
- circle:
    center: [40.0, 0.0]
    radius: 1.0
- circle:
    center: [41.0, 0.0]
    radius: 1.0
- circle:
    center: [42.0, 0.0]
    radius: 1.0
- circle:
    center: [43.0, 0.0]
    radius: 1.0
- circle:
    center: [44.0, 0.0]
    radius: 1.0
- circle:
    center: [45.0, 0.0]
    radius: 1.0
- circle:
    center: [46.0, 0.0]
    radius: 1.0
- circle:
    center: [47.0, 0.0]
    radius: 1.0
- circle:
    center: [48.0, 0.0]
    radius: 1.0
- circle:
    center: [49.0, 0.0]
    radius: 1.0
- circle:
    center: [50.0, 0.0]
    radius: 1.0
- circle:
    center: [51.0, 0.0]
    radius: 1.0
- circle:
    center: [52.0, 0.0]
    radius: 1.0
- circle:
    center: [53.0, 0.0]
    radius: 1.0
- circle:
    center: [54.0, 0.0]
    radius: 1.0
- circle:
    center: [55.0, 0.0]
    radius: 1.0
- circle:
    center: [56.0, 0.0]
    radius: 1.0
- circle:
    center: [57.0, 0.0]
    radius: 1.0
- circle:
    center: [58.0, 0.0]
    radius: 1.0
- circle:
    center: [59.0, 0.0]
    radius: 1.0
- circle:
    center: [60.0, 0.0]
    radius: 1.0
- circle:
    center: [61.0, 0.0]
    radius: 1.0
- circle:
    center: [62.0, 0.0]
    radius: 1.0
- circle:
    center: [63.0, 0.0]
    radius: 1.0
- circle:
    center: [64.0, 0.0]
    radius: 1.0
- circle:
    center: [65.0, 0.0]
    radius: 1.0
- circle:
    center: [66.0, 0.0]
    radius: 1.0
- circle:
    center: [67.0, 0.0]
    radius: 1.0
- circle:
    center: [68.0, 0.0]
    radius: 1.0
- circle:
    center: [69.0, 0.0]
    radius: 1.0
- circle:
    center: [70.0, 0.0]
    radius: 1.0
- circle:
    center: [71.0, 0.0]
    radius: 1.0
- circle:
    center: [72.0, 0.0]
    radius: 1.0
- circle:
    center: [73.0, 0.0]
    radius: 1.0
- circle:
    center: [74.0, 0.0]
    radius: 1.0
- circle:
    center: [75.0, 0.0]
    radius: 1.0
- circle:
    center: [76.0, 0.0]
    radius: 1.0
- circle:
    center: [77.0, 0.0]
    radius: 1.0
- circle:
    center: [78.0, 0.0]
    radius: 1.0
- circle:
    center: [79.0, 0.0]
    radius: 1.0
- circle:
    center: [80.0, 0.0]
    radius: 1.0
- circle:
    center: [81.0, 0.0]
    radius: 1.0
- circle:
    center: [82.0, 0.0]
    radius: 1.0
- circle:
    center: [83.0, 0.0]
    radius: 1.0
- circle:
    center: [84.0, 0.0]
    radius: 1.0
- circle:
    center: [85.0, 0.0]
    radius: 1.0
- circle:
    center: [86.0, 0.0]
    radius: 1.0
- circle:
    center: [87.0, 0.0]
    radius: 1.0
- circle:
    center: [88.0, 0.0]
    radius: 1.0
- circle:
    center: [89.0, 0.0]
    radius: 1.0
- circle:
    center: [90.0, 0.0]
    radius: 1.0
- circle:
    center: [91.0, 0.0]
    radius: 1.0
- circle:
    center: [92.0, 0.0]
    radius: 1.0
- circle:
    center: [93.0, 0.0]
    radius: 1.0
- circle:
    center: [94.0, 0.0]
    radius: 1.0
- circle:
    center: [95.0, 0.0]
    radius: 1.0
- circle:
    center: [96.0, 0.0]
    radius: 1.0
- circle:
    center: [97.0, 0.0]
    radius: 1.0
- circle:
    center: [98.0, 0.0]
    radius: 1.0
- circle:
    center: [99.0, 0.0]
    radius: 1.0
- circle:
    center: [100.0, 0.0]
    radius: 1.0
max_iterations: 4
time_limit_s: 1.0
