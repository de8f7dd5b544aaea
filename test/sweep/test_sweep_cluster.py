"""``uav-isac-sweep`` on a real Dask cluster (CONTRACT section 5, "Sweeps"): both workers take runs and every run
equals a single ``uav-isac-plan`` of its scenario; a worker killed mid-sweep loses nothing; a half-done DIR
resumes with only the missing runs; an unreachable scheduler is one line and exit 2; the reproduction's jobs
give the same results on the cluster as on this process.

The sweeps are small (the paper scenario at 10 slots, 2 random users per drop: well under 2 s a plan).
"""
from __future__ import annotations

import contextlib
import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from uav_isac_ros.cli import sweep as sweep_cli
from uav_isac_ros.jobs import cluster
from uav_isac_ros.sweep import load_sweep
from uav_isac_ros.sweep.results import plan_path, read_csv

from .conftest import BIN, THREADS_ENV, stop

REPO = Path(__file__).resolve().parents[2]
STATUSES = {"converged", "iteration_limit", "time_limit", "infeasible", "failed", "cancelled"}
SWEEP_TIMEOUT_S = 150.0


def write_sweep(tmp_path: Path, xis=(5, 10), drops=2) -> Path:
    spec = {"base": str(REPO / "config" / "paper.yaml"), "grid": {"crb_max_m2": list(xis), "num_slots": [10]},
            "user_drops": {"count": drops, "seed": 0, "box": [-200, -200, 200, 200], "users": 2}, "methods": ["default"]}
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def run_cli(argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = sweep_cli.main(argv)
    return code, err.getvalue()


def single_plan(scenario: dict, method: str, tmp_path: Path) -> dict:
    """The plan of one ``uav-isac-plan`` process (one native thread, as on the workers)."""
    sc, out = tmp_path / "single.yaml", tmp_path / "single.json"
    sc.write_text(yaml.safe_dump(scenario, sort_keys=False))
    proc = subprocess.run([str(BIN / "uav-isac-plan"), str(sc), "--method", method, "--output", str(out), "--quiet"],
                          env={**os.environ, **THREADS_ENV}, capture_output=True, text=True, timeout=120)
    assert proc.returncode in (0, 3, 4), proc.stderr
    return json.loads(out.read_text())


def test_both_workers_take_runs_and_each_equals_a_single_cli_plan(dask_cluster, tmp_path):
    path, out = write_sweep(tmp_path), tmp_path / "out"
    code, err = run_cli([str(path), "--output", str(out), "--scheduler", dask_cluster.address, "--no-progress"])
    assert code == 0, err
    sweep = load_sweep(path)
    runs = sweep.runs()
    rows = read_csv(out / "results.csv")
    assert [r["run_id"] for r in rows] == [r.run_id for r in runs]  # one row per run, in the sweep's order
    assert {r["worker"] for r in rows} == set(dask_cluster.worker_names())  # both workers took runs
    for run, row in zip(runs, rows):
        plan = json.loads(plan_path(out, run).read_text())
        assert plan["scenario"]["workers"] == 1  # one Dask task per plan keeps one process (CONTRACT section 6)
        assert {k: v for k, v in plan["scenario"].items() if k != "workers"} == run.scenario
        single = single_plan(run.scenario, run.method, tmp_path)  # the machine's workers: the same plan
        assert row["status"] == plan["status"] == single["status"]
        if single["status"] in ("infeasible", "failed"):
            assert plan["reason"] == single["reason"]
            continue
        for k in ("x_m", "y_m"):
            np.testing.assert_allclose(plan["trajectory"][k], single["trajectory"][k], rtol=0, atol=1e-9)
        np.testing.assert_allclose(plan["schedule"], single["schedule"], rtol=0, atol=1e-9)
        assert float(row["min_throughput_bits_per_hz"]) == plan["min_throughput_bits_per_hz"]
        assert float(row["proven_bound_m2"]) == max(plan["certificate"]["per_slot_upper_bound_m2"])
        assert float(row["proven_bound_m2"]) <= run.scenario["crb_max_m2"]
    assert (out / "summary.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_worker_killed_mid_sweep_loses_no_run(dask_cluster, tmp_path):
    path, out = write_sweep(tmp_path, xis=(5, 10), drops=3), tmp_path / "out"
    argv = [str(BIN / "uav-isac-sweep"), str(path), "--output", str(out), "--scheduler", dask_cluster.address, "--no-progress"]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
                            env={**os.environ, **THREADS_ENV})
    try:
        names = dask_cluster.worker_names()
        victim = None
        deadline = time.monotonic() + SWEEP_TIMEOUT_S
        while victim is None and time.monotonic() < deadline and proc.poll() is None:
            for addr, keys in dask_cluster.client.processing().items():
                running = [k for k in keys if str(k).startswith("plan-")]
                if running:
                    victim = (addr, names[addr], running)
                    break
            else:
                time.sleep(0.02)  # polling the scheduler, not waiting for a start
        assert victim is not None, "no run ever started on a worker"
        dask_cluster.kill_worker(victim[1])
        log, _ = proc.communicate(timeout=SWEEP_TIMEOUT_S)
    finally:
        stop(proc)
    assert proc.returncode == 0, log
    sweep = load_sweep(path)
    rows = {r["run_id"]: r for r in read_csv(out / "results.csv")}
    assert set(rows) == {r.run_id for r in sweep.runs()}
    for run in sweep.runs():  # every run has its plan: none lost with the worker
        assert plan_path(out, run).is_file(), run.run_id
        assert rows[run.run_id]["status"] in STATUSES and not rows[run.run_id]["reason"].startswith("engine:")
    survivor = next(a for a in names if a != victim[0])
    killed_runs = [k[len("plan-"):] for k in victim[2]]
    # what the dead worker held was planned again on the survivor (its PLAN.json says who planned it)
    assert all(rows[r]["worker"] == survivor for r in killed_runs), (victim, {r: rows[r]["worker"] for r in killed_runs})
    assert "0 lost" in log


def test_a_half_done_dir_resumes_with_only_the_missing_runs(tmp_path):
    """On the local cluster (no --scheduler): delete two plans, call again, only those two run."""
    path, out = write_sweep(tmp_path), tmp_path / "out"
    code, err = run_cli([str(path), "--output", str(out), "--workers", "2"])
    assert code == 0, err
    runs = load_sweep(path).runs()
    before = {r.run_id: (plan_path(out, r).stat().st_mtime_ns, plan_path(out, r).read_text()) for r in runs}
    gone = [runs[0], runs[-1]]
    for r in gone:
        plan_path(out, r).unlink()
    (out / "results.csv").unlink()
    code, err = run_cli([str(path), "--output", str(out), "--workers", "2"])
    assert code == 0, err
    assert f"{len(runs)} runs, {len(runs) - 2} already planned" in err and "2 to run" in err
    assert "2/2 runs done" in err and f"{len(runs) - 2} kept from before" in err
    for r in runs:
        mtime, text = plan_path(out, r).stat().st_mtime_ns, plan_path(out, r).read_text()
        if r in gone:
            assert mtime > before[r.run_id][0]  # planned again
            assert json.loads(text)["trajectory"] == json.loads(before[r.run_id][1])["trajectory"]
        else:
            assert (mtime, text) == before[r.run_id]  # kept, untouched
    rows = read_csv(out / "results.csv")
    assert [row["run_id"] for row in rows] == [r.run_id for r in runs]
    assert all(row["status"] in STATUSES for row in rows)
    kept = {r.run_id: plan_path(out, r).stat().st_mtime_ns for r in runs}
    code, err = run_cli([str(path), "--output", str(out), "--workers", "2"])  # all kept: nothing runs, no cluster
    assert code == 0 and "0 to run" in err, err
    assert {r.run_id: plan_path(out, r).stat().st_mtime_ns for r in runs} == kept
    assert read_csv(out / "results.csv") == rows


def test_an_unreachable_scheduler_is_one_line_and_exit_2(tmp_path, monkeypatch):
    from .conftest import free_port

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 2.0)
    path, out = write_sweep(tmp_path), tmp_path / "out"
    code, err = run_cli([str(path), "--output", str(out), "--scheduler", f"tcp://127.0.0.1:{free_port()}"])
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "cannot reach the Dask scheduler" in err
    assert not out.exists()  # nothing run, nothing written


def test_reproduction_jobs_give_the_same_results_on_the_cluster(dask_cluster):
    """``reproduce.run_jobs`` with a scheduler: the same outputs as in this process, follow-ups included."""
    from uav_isac_ros.reproduce.jobs import plan_job
    from uav_isac_ros.reproduce.runner import run_jobs
    from uav_isac_ros.scenario import load_scenario

    base = load_scenario(REPO / "config" / "paper.yaml")
    jobs = [plan_job(f"xi={xi:g}", base.with_updates(num_slots=10, crb_max_m2=xi).to_dict(), "default", 400)
            for xi in (5.0, 10.0)]

    def follow(job, out):  # one follow-up per first-round job: the same plan at twice the limit
        sc = job["scenario"]
        return [] if job["name"].startswith("again") else [{**job, "name": "again " + job["name"],
                                                            "scenario": {**sc, "crb_max_m2": 2 * sc["crb_max_m2"]}}]

    local = run_jobs(jobs, workers=1, follow_up=follow, progress=False)
    remote = run_jobs(jobs, workers=1, follow_up=follow, progress=False, scheduler=dask_cluster.address)
    key = lambda pair: pair[0]["name"]  # noqa: E731
    assert [j["name"] for j, _ in sorted(remote, key=key)] == ["again xi=10", "again xi=5", "xi=10", "xi=5"]
    for (_, a), (_, b) in zip(sorted(local, key=key), sorted(remote, key=key)):
        assert a["status"] == b["status"] and a["feasible"]
        np.testing.assert_allclose(a["xy_m"], b["xy_m"], rtol=0, atol=1e-9)
        assert a["dense_max_crb_m2"] == b["dense_max_crb_m2"]


def test_sweep_cli_is_installed():
    from importlib.metadata import entry_points

    names = {ep.name: ep.value for ep in entry_points(group="console_scripts")}
    assert names.get("uav-isac-sweep") == "uav_isac_ros.cli.sweep:main"
    assert Path(sys.executable).parent.joinpath("uav-isac-sweep").is_file()
