# mutated scenario (make_mutated_scenarios.py): yaml_scalar_root
42
