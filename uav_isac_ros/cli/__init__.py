"""The command-line front ends (console scripts of setup.py), thin layers over the core.

``plan`` (``uav-isac-plan``: a scenario YAML to PLAN.json and a figure, the exit code from the plan's
status), ``verify`` (``uav-isac-verify``: any trajectory JSON judged against a scenario, REPORT.json
and an exit code), ``export`` (``uav-isac-export``: a PLAN.json as a QGroundControl plan, a MAVLink mission or GeoJSON,
the work done in ``export/``), ``sweep`` (``uav-isac-sweep``: a grid of plans on Dask, the work done
in ``sweep/``) and ``plotting`` (the figure of a plan, also drawn by the reproduction).
"""
