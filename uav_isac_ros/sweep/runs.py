"""One run of a sweep: exactly ``uav-isac-plan SCENARIO --method M --output PLAN.json --quiet`` (CONTRACT
section 5, "Sweeps"), in whichever process runs it (a Dask worker, or this one).

The run writes its scenario mapping to a temporary file and calls ``uav_isac_ros.cli.plan.main`` on it, so a
sweep's plan is the CLI's plan by construction (same loading, same exit codes, same PLAN.json). The
returned dict is that PLAN.json with ``scenario`` always present (the CLI leaves it out of an infeasible
or failed plan) and a ``sweep`` entry: run id, grid values, drop, exit code, seconds, worker.

A run plans on one process (``workers: 1``, CONTRACT section 6: one Dask task per plan keeps one process; the
sweep's parallelism is its runs): the plan is the same for every ``workers``, only its time is not, and a
Dask worker's cores are the cluster's. The run's id (the hash of its scenario) leaves ``workers`` out, so the
plans kept before are still found.
"""
from __future__ import annotations

import contextlib
import io
import json
import os
import socket
import tempfile
import time
from pathlib import Path

import yaml

ONE_PROCESS = 1  # ``workers`` of a run's plan


def worker_name() -> str:
    """The Dask worker's address when running on one, else ``host:pid``."""
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"


def plan_run(task: dict) -> dict:
    """Plan one run (``task``: ``run_id``, ``scenario``, ``method``, ``grid``, ``drop``) through the CLI;
    return its PLAN.json dict with ``scenario`` and ``sweep`` added."""
    from uav_isac_ros.cli import plan as cli

    t0 = time.perf_counter()
    out, err = io.StringIO(), io.StringIO()
    with tempfile.TemporaryDirectory(prefix="uav-isac-sweep-") as tmp:
        scenario_path, plan_path = Path(tmp) / "scenario.yaml", Path(tmp) / "PLAN.json"
        scenario = {**task["scenario"], "workers": ONE_PROCESS}
        scenario_path.write_text(yaml.safe_dump(scenario, sort_keys=False))  # floats round-trip exactly
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = cli.main([str(scenario_path), "--method", task["method"], "--output", str(plan_path), "--quiet"])
        if plan_path.is_file():
            plan = json.loads(plan_path.read_text())
        else:  # exit 2 (bad input) writes no PLAN.json; cannot happen for a validated sweep, but is a row all the same
            plan = {"status": "failed", "reason": (err.getvalue().strip().splitlines() or [f"exit {code}"])[-1]}
    plan.setdefault("scenario", task["scenario"])
    plan["sweep"] = {"run_id": task["run_id"], "grid": task["grid"], "drop": task["drop"], "method": task["method"],
                     "exit_code": code, "seconds": time.perf_counter() - t0, "worker": worker_name()}
    return plan
