"""Sweeps: many plans over a grid of scenario keys and random user drops, on Dask distributed
(CONTRACT section 5, "Sweeps"; the command is ``uav-isac-sweep``).

Modules: ``spec`` (the sweep file: parse, validate, expand into runs), ``runs`` (one run = one
``uav-isac-plan`` to a PLAN.json dict), ``results`` (plans/, results.csv, summary.png); the runs go
through the job engine (``uav_isac_ros.jobs``: Dask, tasks biggest first, retries, the progress bar) and
the command is ``cli/sweep.py``.
"""
from uav_isac_ros.sweep.spec import Run, Sweep, SweepError, UserDrops, load_sweep, parse_sweep

__all__ = ["Run", "Sweep", "SweepError", "UserDrops", "load_sweep", "parse_sweep"]
