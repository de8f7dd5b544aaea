# mutated scenario (make_mutated_scenarios.py): yaml_number_keys
1: 2
null: 3
