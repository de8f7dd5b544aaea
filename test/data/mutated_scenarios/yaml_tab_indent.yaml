# mutated scenario (make_mutated_scenarios.py): yaml_tab_indent
users:
	- [1, 2]
