# mutated scenario (make_mutated_scenarios.py): yaml_unhashable_key
? [1, 2]
: 3
