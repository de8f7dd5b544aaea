"""Benchmark of every method on the reference scenario (``make bench``).

For xi_l in {2.5, 5, 10} m^2 it plans ``config/paper.yaml`` with every method (``default``:
the NLP; ``scp``: the lazy-window SCP; ``paper``; the two Taylor benchmarks), one after the
other in this process, and prints each method's final min throughput, whole-region max CRB,
accepted iterations and wall time; then, per xi_l, how long ``default`` took to first reach
``paper``'s final value (from its iteration records) and the ratio to ``paper``'s wall time,
and ``default``'s gap to the best value any method reached. Results also go to
``bench/results.json``. The scale suite is ``bench_scale.py``.
Ratios are measured in one run on one machine; absolute seconds depend on the machine.
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from datetime import date
from pathlib import Path

from uav_isac_ros.paths import default_scenario_path
from uav_isac_ros.scenario import METHODS, load_scenario
from uav_isac_ros.planner import plan

XI_VALUES = (2.5, 5.0, 10.0)


def time_to_reach(result, value: float) -> float | None:
    for rec in result.iterations:
        if rec.phase in ("scp", "nlp") and rec.accepted and rec.best_min_throughput_bits_per_hz >= value:
            return rec.elapsed_s
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--xi", type=float, nargs="*", default=list(XI_VALUES))
    ap.add_argument("--methods", nargs="*", default=list(METHODS), choices=METHODS)
    ap.add_argument("--output", default=str(Path(__file__).with_name("results.json")))
    args = ap.parse_args(argv)
    base = load_scenario(default_scenario_path())
    rows, summary = [], []
    print(f"# make bench, {date.today().isoformat()}, {platform.processor() or platform.machine()}, python {platform.python_version()}")
    print("| xi_l [m^2] | method | status | min throughput [bits/Hz] | whole-region max CRB [m^2] | iterations | wall time [s] |")
    print("|---|---|---|---|---|---|---|")
    for xi in args.xi:
        sc = base.with_updates(crb_max_m2=xi)
        results = {}
        for m in args.methods:
            t0 = time.perf_counter()
            res = plan(sc, method=m)
            wall = time.perf_counter() - t0
            results[m] = (res, wall)
            row = {"xi_l_m2": xi, "method": m, "status": res.status, "min_throughput_bits_per_hz": res.min_throughput_bits_per_hz,
                   "max_crb_m2": res.max_crb_m2, "iterations": res.accepted_iterations, "wall_s": wall,
                   "rejected_max_crb_m2": res.rejected_max_crb_m2}
            rows.append(row)
            print(f"| {xi:g} | {m} | {res.status} | {res.min_throughput_bits_per_hz:.4f} | {res.max_crb_m2:.4f} | "
                  f"{res.accepted_iterations} | {wall:.2f} |", flush=True)
        if "default" in results and "paper" in results:
            d, dwall = results["default"]
            p, pwall = results["paper"]
            best = max(r.min_throughput_bits_per_hz for r, _ in results.values() if r.feasible)
            reach = time_to_reach(d, p.min_throughput_bits_per_hz) if p.feasible else None
            summary.append({"xi_l_m2": xi, "best_any_method": best,
                            "default_gap_to_best_percent": 100.0 * (best - d.min_throughput_bits_per_hz) / best,
                            "default_time_to_paper_final_s": reach, "paper_wall_s": pwall, "default_wall_s": dwall,
                            "speedup_to_paper_final": (pwall / reach) if reach else None})
    if summary:
        print()
        print("| xi_l [m^2] | best of any method | default gap to best | default time to paper's final value [s] "
              "| paper wall [s] | speed-up |")
        print("|---|---|---|---|---|---|")
        for s in summary:
            reach = "not reached" if s["default_time_to_paper_final_s"] is None else f"{s['default_time_to_paper_final_s']:.2f}"
            sp = "-" if s["speedup_to_paper_final"] is None else f"{s['speedup_to_paper_final']:.1f}x"
            print(f"| {s['xi_l_m2']:g} | {s['best_any_method']:.4f} | {s['default_gap_to_best_percent']:.3f} % | {reach} | "
                  f"{s['paper_wall_s']:.2f} | {sp} |")
    Path(args.output).write_text(json.dumps({"date": date.today().isoformat(), "runs": rows, "summary": summary}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
