"""The sweeps' engine against a plain loop (docs/sweeps.md): the same runs planned one after the other in
this process, then by ``uav-isac-sweep``'s code (``run_sweep``) on a local Dask cluster of 1 and of 2
workers; prints runs per minute of each, the cluster's start-up, the workers' warm-up (imports and a first
plan, which the loop also had before its clock started; the command pays it in its first runs), and the
scaling from 1 to 2 workers.

    .venv/bin/python bench/bench_sweep.py [--xis 5,7.5,10,15] [--drops 3] [--users 2] [--num-slots 10] [--repeat 3]

The sweep: config/paper.yaml at ``--num-slots`` slots, crb_max_m2 in ``--xis``, ``--drops`` random drops (seed 0) of
``--users`` users in the paper's 400 m x 400 m area, method default. Every figure is wall-clock time on
this machine as it is (say how loaded it was when you quote one).
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # as on the workers, before numpy loads
    os.environ.setdefault(_var, "1")

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--xis", default="5,7.5,10,15", help="crb_max_m2 values [m^2], comma-separated")
    p.add_argument("--drops", type=int, default=3)
    p.add_argument("--users", type=int, default=2)
    p.add_argument("--num-slots", type=int, default=10)
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args()

    from uav_isac_ros.sweep import parse_sweep
    from uav_isac_ros.cli.sweep import _task, run_sweep
    from uav_isac_ros.jobs.cluster import connect
    from uav_isac_ros.sweep.results import read_csv
    from uav_isac_ros.sweep.runs import plan_run

    sweep = parse_sweep({"base": str(REPO / "config" / "paper.yaml"),
                         "grid": {"crb_max_m2": [float(x) for x in args.xis.split(",")], "num_slots": [args.num_slots]},
                         "user_drops": {"count": args.drops, "seed": 0, "box": [-200, -200, 200, 200], "users": args.users}})
    runs = sweep.runs()
    print(f"{len(runs)} runs (paper.yaml, {args.num_slots} slots, {args.users} users per drop, xi_l {args.xis} m^2); "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at the start")
    plan_run(_task(runs[0]))  # imports and first-call caches, so that the loop is not charged for them
    for rep in range(args.repeat):
        t0 = time.perf_counter()
        for r in runs:
            plan_run(_task(r))
        loop_s = time.perf_counter() - t0
        print(f"[{rep + 1}] plain loop: {loop_s:7.1f} s  {60 * len(runs) / loop_s:6.1f} runs/min")
        per = {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            client, cluster = connect(None, workers)
            started = time.perf_counter() - t0
            t0 = time.perf_counter()
            client.run(plan_run, _task(runs[0]))  # each worker imports the planner and plans once, as the loop did
            warm = time.perf_counter() - t0
            with tempfile.TemporaryDirectory() as out:
                t1 = time.perf_counter()
                run_sweep(sweep, out, client, progress=False)
                sweep_s = time.perf_counter() - t1
                inside_s = sum(float(r["seconds"]) for r in read_csv(Path(out) / "results.csv"))
            client.close()
            cluster.close()
            per[workers] = (sweep_s, inside_s)
            print(f"[{rep + 1}] local cluster, {workers} worker{'s' if workers > 1 else ' '}: start {started:4.1f} s, "
                  f"warm-up {warm:4.1f} s, sweep {sweep_s:6.1f} s {60 * len(runs) / sweep_s:6.1f} runs/min "
                  f"({60 * len(runs) / (sweep_s + started + warm):6.1f} with start and warm-up); "
                  f"the runs' own time {inside_s:6.1f} s")
        print(f"[{rep + 1}] 1 -> 2 workers: x{per[1][0] / per[2][0]:.2f}; at 1 worker the sweep took "
              f"{100 * (per[1][0] / loop_s - 1):+.0f} % of the loop's time, of which the engine itself (sweep minus the runs' "
              f"own time) {1000 * (per[1][0] - per[1][1]) / len(runs):.0f} ms per run; load average now {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
