# mutated scenario (make_mutated_scenarios.py): yaml_empty
