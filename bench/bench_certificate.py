"""Benchmark of the whole-region CRB certificate against the worst-point search (``make bench``).

For the reference plans of ``config/paper.yaml`` (``default`` at xi_l = 2.5 and 10 m^2) and a
100-slot plan (``default`` on ``--scale-scenario``, stopped at ``--scale-time-limit`` seconds), it
times, on the same trajectories in one process (best of ``--repeat`` runs: the machine is shared):

* the present search, ``RegionAudit.worst`` (grid, ridge lines, pattern search: the old judge);
* the certificate in decide mode (``certify(limit_m2=xi_l)``: the new judge), and the cells it used;
* the exact check as the planner runs it (``verify.exact_check``: decide mode plus the pattern search
  from the certificate's best points, which feeds F);
* the certificate in gap mode at 1e-3 with the limit (what PLAN.json carries), and its cells.

With ``--eps 0,1,2,5`` it times only the robust certificate (``certify(limit_m2=xi_l, tracking_tolerance_m=eps)``,
decide mode) on one fixed trajectory: ``config/paper.yaml`` at xi_l 2.5 planned at eps 0 below xi_l (1 - c) with
Omega shrunk by the largest eps (``planner/naive_robust.py``'s scenario; c ``--robust-margin``, default 0.28: the
margin whose plan holds at 5 m), with the slots' statuses and the cells used.

With ``--baseline DIR`` (a checkout of the code before the certificate, e.g.
``git archive 95c01d3 | tar -x -C DIR``) it also plans ``config/paper.yaml`` with ``default`` at
xi_l in {2.5, 5, 10}, alternating this code and the baseline in fresh processes, and prints the
median wall times and their ratio. Compare ratios of one run; the machine is noisy.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: the shared 100-slot scenario: $UAV_ISAC_SCENARIOS, else the checkout's sibling ``shared/``
SCALE = str(Path(os.environ.get("UAV_ISAC_SCENARIOS", ROOT.parent / "shared" / "scenarios")) / "scale_n100_k10_xi10.yaml")
PLAN_SNIPPET = """
import json, sys, time
from uav_isac_ros.scenario import load_scenario
from uav_isac_ros.planner import plan
base = load_scenario(sys.argv[1])
out = {}
for xi in map(float, sys.argv[2:]):
    t = time.perf_counter()
    res = plan(base.with_updates(crb_max_m2=xi), method="default")
    out[str(xi)] = [time.perf_counter() - t, res.min_throughput_bits_per_hz, res.max_crb_m2, res.status]
print(json.dumps(out))
"""


def _best_time(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def bench_trajectories(cases, repeat: int) -> list[dict]:
    from uav_isac_ros.certificate import RegionCells, certify
    from uav_isac_ros.check.audit import RegionAudit
    from uav_isac_ros.check.exact import exact_check
    from uav_isac_ros.scenario import model_of

    rows = []
    print("| trajectory | N | max CRB found [m^2] | proven UB (gap) [m^2] | search [ms] | decide [ms] | decide cells | "
          "decide / search | exact check [ms] | check / search | gap 1e-3 [ms] | gap cells |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, sc, xy in cases:
        model = model_of(sc)
        audit = RegionAudit(sc.region)
        cells = RegionCells(sc.region)
        xi = model.crb_max_m2
        t_search, worst = _best_time(lambda: audit.worst(model, xy), repeat)
        t_dec, dec = _best_time(lambda: certify(model, cells, xy, limit_m2=xi), repeat)
        t_chk, chk = _best_time(lambda: exact_check(model, audit, xy), repeat)
        t_gap, gap = _best_time(lambda: certify(model, cells, xy, limit_m2=xi, tolerance=1e-3), repeat)
        row = {"trajectory": name, "num_slots": model.num_slots, "crb_max_m2": xi, "search_max_crb_m2": worst.max_crb_m2,
               "certificate_lower_m2": gap.max_lower_bound_m2, "certificate_upper_m2": gap.max_upper_bound_m2,
               "proven": bool(dec.proven and gap.proven), "search_s": t_search, "decide_s": t_dec, "decide_cells": dec.cells,
               "check_s": t_chk, "gap_s": t_gap, "gap_cells": gap.cells}
        rows.append(row)
        print(f"| {name} | {model.num_slots} | {max(worst.max_crb_m2, gap.max_lower_bound_m2):.6f} | "
              f"{gap.max_upper_bound_m2:.6f}{'' if row['proven'] else ' (NOT proven)'} | {1e3 * t_search:.1f} | {1e3 * t_dec:.1f} | "
              f"{dec.cells} | {t_dec / t_search:.2f} | {1e3 * t_chk:.1f} | {t_chk / t_search:.2f} | {1e3 * t_gap:.1f} | {gap.cells} |",
              flush=True)
    return rows


def reference_cases(scale_scenario: str, scale_time_limit_s: float):
    from uav_isac_ros.paths import default_scenario_path
    from uav_isac_ros.scenario import load_scenario
    from uav_isac_ros.planner import plan

    base = load_scenario(default_scenario_path())
    cases = []
    for xi in (2.5, 10.0):
        sc = base.with_updates(crb_max_m2=xi)
        res = plan(sc, method="default")
        cases.append((f"paper.yaml, xi_l = {xi:g}", sc, res.xy_m))
    if scale_scenario and Path(scale_scenario).exists():
        sc = load_scenario(scale_scenario).with_updates(time_limit_s=scale_time_limit_s)
        t = time.perf_counter()
        res = plan(sc, method="default")
        print(f"# {Path(scale_scenario).name}: default stopped after {time.perf_counter() - t:.0f} s ({res.status}), "
              f"max CRB {res.max_crb_m2:.4f} of {sc.crb_max_m2:g} m^2", flush=True)
        if res.feasible:
            cases.append((f"{Path(scale_scenario).stem}, {scale_time_limit_s:g} s plan", sc, res.xy_m))
    elif scale_scenario:
        print(f"# skipped the 100-slot case: no file {scale_scenario} (set --scale-scenario or UAV_ISAC_SCENARIOS)",
              flush=True)
    return cases


def robust_rows(eps_list: list[float], margin: float, repeat: int) -> list[dict]:
    """The robust certificate's time on one fixed trajectory at each eps (module docstring)."""
    import numpy as np

    from uav_isac_ros.certificate import RegionCells, certify
    from uav_isac_ros.paths import default_scenario_path
    from uav_isac_ros.planner import plan
    from uav_isac_ros.planner.naive_robust import naive_scenario
    from uav_isac_ros.planner.problem import PlanProblem
    from uav_isac_ros.scenario import load_scenario

    base = load_scenario(default_scenario_path()).with_updates(crb_max_m2=2.5, tracking_tolerance_m=max(eps_list))
    problem = PlanProblem.from_scenario(base)
    res = plan(naive_scenario(problem, margin))
    if res.xy_m is None:
        raise SystemExit(f"the eps-0 plan at margin {margin:g} failed: {res.reason}")
    xy, model, cells = res.xy_m, problem.model, RegionCells(problem.region)
    print(f"# trajectory: paper.yaml at xi_l 2.5 (1 - {margin:g}), eps 0, Omega shrunk by {max(eps_list):g} m: "
          f"{res.status.value}, min throughput {res.min_throughput_bits_per_hz:.4f} bits/Hz", flush=True)
    print("| eps [m] | certificate (decide, xi_l 2.5) [s] | cells | slots proven / violated / undecided | "
          "largest attained CRB [m^2] | proven bound [m^2] |")
    print("|---|---|---|---|---|---|")
    rows = []
    for eps in eps_list:
        t, cert = _best_time(lambda: certify(model, cells, xy, limit_m2=2.5, tracking_tolerance_m=eps), repeat)
        st = {k: int(np.sum(cert.per_slot_status == k)) for k in ("proven", "violated", "undecided")}
        rows.append({"eps_m": eps, "time_s": t, "cells": cert.cells, **st, "lower_m2": cert.max_lower_bound_m2,
                     "upper_m2": cert.max_upper_bound_m2})
        print(f"| {eps:g} | {t:.3f} | {cert.cells} | {st['proven']} / {st['violated']} / {st['undecided']} | "
              f"{cert.max_lower_bound_m2:.4f} | {cert.max_upper_bound_m2:.4f} |", flush=True)
    return rows


def planning_ratios(baseline: str, repeat: int) -> list[dict]:
    """Plan paper.yaml at xi_l in {2.5, 5, 10} with this code and the baseline, alternating fresh processes."""
    xis = ["2.5", "5", "10"]
    scenario = str(ROOT / "config" / "paper.yaml")
    times = {"new": {x: [] for x in xis}, "old": {x: [] for x in xis}}
    for _ in range(repeat):
        for which, path in (("old", baseline), ("new", str(ROOT))):
            env = dict(os.environ, PYTHONPATH=path)
            out = subprocess.run([sys.executable, "-c", PLAN_SNIPPET, scenario, *xis], env=env, cwd="/",
                                 capture_output=True, text=True, check=True).stdout
            for x, (wall, *_rest) in json.loads(out).items():
                times[which][str(float(x)).rstrip("0").rstrip(".")].append(wall)
    rows = []
    print("\n| xi_l [m^2] | before [s] (median, best) | after [s] (median, best) | after / before (medians, bests) |")
    print("|---|---|---|---|")
    for x in xis:
        old, new = statistics.median(times["old"][x]), statistics.median(times["new"][x])
        old_b, new_b = min(times["old"][x]), min(times["new"][x])
        rows.append({"xi_l_m2": float(x), "before_s": times["old"][x], "after_s": times["new"][x], "ratio": new / old,
                     "ratio_best": new_b / old_b})
        print(f"| {x} | {old:.2f}, {old_b:.2f} | {new:.2f}, {new_b:.2f} | {new / old:.2f}, {new_b / old_b:.2f} |")
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="timed runs per measurement (the best is printed)")
    ap.add_argument("--scale-scenario", default=SCALE, help="the 100-slot scenario ('' to skip)")
    ap.add_argument("--scale-time-limit", type=float, default=30.0, help="time limit of the 100-slot plan [s]")
    ap.add_argument("--baseline", metavar="DIR", help="code before the certificate: also compare planning times")
    ap.add_argument("--baseline-repeat", type=int, default=3)
    ap.add_argument("--eps", default=None, help="tracking tolerances [m], comma separated: time only the robust "
                                                "certificate on one fixed trajectory (module docstring)")
    ap.add_argument("--robust-margin", type=float, default=0.28, help="with --eps: the trajectory's margin c")
    ap.add_argument("--output", default=str(Path(__file__).with_name("certificate_results.json")))
    args = ap.parse_args(argv)
    print(f"# bench_certificate, {date.today().isoformat()}, {platform.processor() or platform.machine()}, "
          f"python {platform.python_version()}", flush=True)
    if args.eps is not None:
        out = robust_rows([float(e) for e in args.eps.split(",")], args.robust_margin, args.repeat)
        Path(args.output).with_name("certificate_robust_results.json").write_text(
            json.dumps({"date": date.today().isoformat(), "cpus": os.cpu_count(), "robust_margin": args.robust_margin,
                        "rows": out}, indent=1) + "\n")
        return 0 if all(r["undecided"] == 0 for r in out) else 1
    rows = bench_trajectories(reference_cases(args.scale_scenario, args.scale_time_limit), args.repeat)
    result = {"trajectories": rows}
    if args.baseline:
        result["planning"] = planning_ratios(args.baseline, args.baseline_repeat)
    Path(args.output).write_text(json.dumps(result, indent=1) + "\n")
    return 0 if all(r["proven"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
