# mutated scenario (make_mutated_scenarios.py): yaml_list_root
- 1
- 2
