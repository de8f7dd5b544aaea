"""``uav-isac-sweep``: plan every run of a sweep on Dask distributed (CONTRACT section 5, "Sweeps").

    uav-isac-sweep SWEEP.yaml --output DIR [--scheduler ADDRESS] [--workers N] [--no-progress]

Without ``--scheduler`` a local cluster of N worker processes (default: one per core); with it, the
``dask scheduler`` at ADDRESS and its ``dask worker``s (which need this package installed). Runs whose
plan DIR/plans/<run id>.json exists are skipped; the others are planned, each written as it completes.

Exit codes: 0 every run has its plan (whatever the plan's status: a failed plan is a row); 2 bad sweep
file (the message names the key) or unreachable scheduler, nothing run; 4 some runs were lost by the
engine (their rows say why; a second call runs them again).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Optional, Sequence

from uav_isac_ros.jobs import EngineError, Item, Progress, run_items
from uav_isac_ros.jobs.cluster import connect, dashboard_link
from uav_isac_ros.sweep.results import failed_row, plot_summary, read_plan, row_from_plan, write_csv, write_plan
from uav_isac_ros.sweep.runs import plan_run
from uav_isac_ros.sweep.spec import Run, Sweep, SweepError, load_sweep

CSV_EVERY_S = 2.0  # results.csv is rewritten at most this often while runs complete (and at the end)
RETRIES = 1  # a run whose task raised (not a plan that failed: that is a row) is tried once more


def run_sweep(sweep: Sweep, out_dir: str | Path, client, progress: bool = True, stream=None) -> dict:
    """Plan the runs of ``sweep`` that DIR lacks on ``client`` (None when none is missing); write each plan as
    it completes, then results.csv and summary.png. Returns counts: ``runs``, ``skipped``, ``planned``, ``lost``."""
    stream = stream or sys.stderr
    out = Path(out_dir)
    (out / "plans").mkdir(parents=True, exist_ok=True)
    runs = sweep.runs()
    rows: dict[str, dict] = {}
    todo: list[Run] = []
    for run in runs:
        kept = read_plan(out, run)
        if kept is None:
            todo.append(run)
        else:
            rows[run.run_id] = row_from_plan(run, kept)
    if progress:
        stream.write(f"uav-isac-sweep: {len(runs)} runs, {len(rows)} already planned in {out}, {len(todo)} to run\n")
    by_key = {f"plan-{r.run_id}": r for r in todo}
    items = [Item(key=k, payload=_task(r), cost=r.cost, label=r.run_id) for k, r in by_key.items()]
    bar = Progress(len(items), sum(it.cost for it in items), enabled=progress and bool(items),
                   dashboard=dashboard_link(client) if items else "", stream=stream)
    if progress and items and not client.scheduler_info().get("workers"):
        stream.write("uav-isac-sweep: the scheduler has no worker yet; the runs start when one connects\n")
    lost = 0
    last_csv = time.monotonic()

    def ordered() -> list[dict]:
        return [rows[r.run_id] for r in runs if r.run_id in rows]

    def on_result(item: Item, plan: Optional[dict], error: Optional[BaseException]) -> list:
        nonlocal lost, last_csv
        run = by_key[item.key]
        if error is None:
            write_plan(out, run, plan)
            rows[run.run_id] = row_from_plan(run, plan)
        else:
            lost += 1
            rows[run.run_id] = failed_row(run, f"engine: {type(error).__name__}: {error}".splitlines()[0])
        if time.monotonic() - last_csv >= CSV_EVERY_S:
            write_csv(out, sweep, ordered())
            last_csv = time.monotonic()
        return []

    try:
        if items:
            run_items(plan_run, items, on_result, client=client, progress=bar, retries=RETRIES)
    finally:
        bar.close()
        write_csv(out, sweep, ordered())
    plot_summary(out, sweep, ordered())
    return {"runs": len(runs), "skipped": len(runs) - len(todo), "planned": len(todo) - lost, "lost": lost}


def _task(run: Run) -> dict:
    return {"run_id": run.run_id, "scenario": run.scenario, "method": run.method, "grid": run.grid, "drop": run.drop}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="uav-isac-sweep", description="Plan a grid of scenarios (and random user drops) "
                                "on Dask distributed; each run is the plan uav-isac-plan makes.")
    p.add_argument("sweep", help="sweep YAML file (see examples/sweep.yaml)")
    p.add_argument("--output", "-o", required=True, metavar="DIR", help="output folder: plans/, results.csv, summary.png")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running dask scheduler, e.g. tcp://10.0.0.5:8786 "
                   "(default: a local cluster on this machine)")
    p.add_argument("--workers", type=int, metavar="N", help="local cluster size (default: one worker per core)")
    p.add_argument("--no-progress", action="store_true", help="no progress on stderr")
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    if args.workers is not None and args.workers < 1:
        print("uav-isac-sweep: bad input: --workers must be >= 1", file=sys.stderr)
        return 2
    try:
        sweep = load_sweep(args.sweep)
    except SweepError as exc:
        print(f"uav-isac-sweep: bad input: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    client = cluster = None
    if any(read_plan(Path(args.output), r) is None for r in sweep.runs()):  # no cluster when every plan is kept
        try:
            client, cluster = connect(args.scheduler, args.workers)
        except EngineError as exc:
            print(f"uav-isac-sweep: {exc}", file=sys.stderr)
            return 2
    try:
        counts = run_sweep(sweep, args.output, client, progress=not args.no_progress)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    print(f"{counts['runs']} runs: {counts['planned']} planned, {counts['skipped']} kept from before, {counts['lost']} lost "
          f"by the engine, in {time.perf_counter() - t0:.1f} s; {args.output}/results.csv", file=sys.stderr)
    return 4 if counts["lost"] else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
