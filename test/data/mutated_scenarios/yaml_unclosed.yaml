# mutated scenario (make_mutated_scenarios.py): yaml_unclosed
altitude_m: [1, 2
