#!/usr/bin/env python3
"""What planning in a worker process costs (issue 16): the extra latency of a plan and the memory of each process.

Paper scenario (config/paper.yaml, default method): the same plan in this process and through
``PlanWorker`` (started once, as the planner node starts it at configure), ``--runs`` times each,
alternating; the worker's start-up (spawn + imports) once; peak RSS of this process (which never runs
a solver in the worker mode) and of the worker.
"""
from __future__ import annotations

import argparse
import json
import resource
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from uav_isac_ros.planner import plan  # noqa: E402
from uav_isac_ros.planner.worker import PlanWorker  # noqa: E402
from uav_isac_ros.scenario import load_scenario  # noqa: E402


def rss_mb(pid: int) -> float:
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--output", type=Path, default=ROOT / "bench" / "worker_results.json")
    args = ap.parse_args()
    sc = load_scenario(ROOT / "config" / "paper.yaml")
    worker = PlanWorker()
    t0 = time.perf_counter()
    worker.start()
    start_s = time.perf_counter() - t0
    rss_parent_before = rss_mb(__import__("os").getpid())
    inproc, inworker = [], []
    try:
        for _ in range(args.runs):
            t = time.perf_counter()
            a = worker.plan(sc)
            inworker.append(time.perf_counter() - t)
            t = time.perf_counter()
            b = plan(sc)
            inproc.append(time.perf_counter() - t)
            assert (a.xy_m == b.xy_m).all(), "the worker's plan differs from the in-process plan"
        worker_rss = rss_mb(worker.pid)
    finally:
        worker.close()
    out = {
        "worker_start_s": start_s,
        "in_process_s": {"min": min(inproc), "median": statistics.median(inproc)},
        "in_worker_s": {"min": min(inworker), "median": statistics.median(inworker)},
        "extra_latency_s_median": statistics.median(w - p for w, p in zip(inworker, inproc)),
        "rss_mb": {"this_process_before_in_process_plans": rss_parent_before, "worker_after_plans": worker_rss,
                   "this_process_peak": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0},
        "runs": args.runs,
    }
    args.output.write_text(json.dumps(out, indent=2))
    print("| figure | value |\n|---|---|")
    print(f"| worker start (spawn + imports) | {start_s:.2f} s |")
    print(f"| paper plan in process, min / median | {out['in_process_s']['min']:.3f} / {out['in_process_s']['median']:.3f} s |")
    print(f"| paper plan in the worker, min / median | {out['in_worker_s']['min']:.3f} / {out['in_worker_s']['median']:.3f} s |")
    print(f"| extra latency of the worker (median of paired runs) | {out['extra_latency_s_median'] * 1000:.1f} ms |")
    print(f"| RSS: caller before any in-process plan / worker after {args.runs} plans | "
          f"{rss_parent_before:.0f} MB / {worker_rss:.0f} MB |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
