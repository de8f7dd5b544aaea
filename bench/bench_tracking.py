"""Benchmark of the tracking tolerance (``make bench``): plans proven at eps, beside the naive robust baseline.

For each scenario and eps in ``--eps`` (default 0, 0.5, 1, 2, 3, 5 m):

* ``default`` (and ``scp`` with ``--methods default,scp``) plans with ``tracking_tolerance_m = eps``: min
  throughput, wall time, and the proven whole-region bound at eps (the certificate's largest upper bound);
* the naive baseline (``planner/naive_robust.py``): plans at eps 0 with the limit xi_l (1 - c), Omega shrunk by eps,
  and the smallest c (doubling, then bisection to 0.002) whose plan passes the exact check at eps: c, min
  throughput, the plans it took and their total time.

Every plan runs in this process one after the other (the same machine state for the methods of one row); the
time ratio ``default at eps / default at 0`` is the issue's target (<= 2). Before a scenario's rows each method plans
it once at eps 0 untimed (``--no-warm-up`` skips it), so the eps-0 row is a warm plan like the others, not the one
that pays the process's one-off costs (lazy imports, the compiled kernels' loading: 0.5 s against 0.4 s for the paper's
scenario at xi 2.5); ``--repeat N`` times every plan N times and keeps the median. Scenarios: ``config/paper.yaml`` at
xi_l 2.5 and 10, and the shared scale scenarios (``--scale``) from ``--scenarios DIR``: by default
``$UAV_ISAC_SCENARIOS``, else the first of ``shared/scenarios`` beside the checkout or beside its parent (a
worktree) that exists, else the repository's own copies in ``test/data/stored_plans``. Results:
``bench/tracking_results.json`` and a Markdown table on stdout. The machine is noisy: compare within one run.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from datetime import date
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCALE_NAMES = ("scale_n50_k8_xi2.5", "scale_n50_k8_xi10", "scale_n100_k10_xi2.5", "scale_n100_k10_xi10")


def default_scenarios_dir() -> Path:
    """Where the scale scenarios are looked for (module docstring): the first folder that exists."""
    if os.environ.get("UAV_ISAC_SCENARIOS"):
        return Path(os.environ["UAV_ISAC_SCENARIOS"])
    for d in (ROOT.parent / "shared" / "scenarios", ROOT.parent.parent / "shared" / "scenarios",
              ROOT / "test" / "data" / "stored_plans"):
        if d.is_dir() and any((d / f"{name}.yaml").exists() for name in SCALE_NAMES):
            return d
    return ROOT / "test" / "data" / "stored_plans"


def _scenarios(scale: bool, folder: Path):
    from uav_isac_ros.scenario import load_scenario

    paper = load_scenario(ROOT / "config" / "paper.yaml")
    out = [("paper xi 2.5", paper.with_updates(crb_max_m2=2.5)), ("paper xi 10", paper.with_updates(crb_max_m2=10.0))]
    if scale:
        found = [name for name in SCALE_NAMES if (folder / f"{name}.yaml").exists()]
        if not found:
            raise SystemExit(f"--scale: no scale scenario ({', '.join(SCALE_NAMES)}) in {folder} (see --scenarios)")
        out += [(name, load_scenario(folder / f"{name}.yaml")) for name in found]
    return out


def _one(scenario, method: str, repeat: int = 1) -> dict:
    from uav_isac_ros.planner import plan

    walls = []
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        res = plan(scenario, method=method)
        walls.append(time.perf_counter() - t0)
    wall = float(np.median(walls))
    cert = res.certificate
    return {"status": res.status.value, "time_s": wall,
            "min_throughput_bits_per_hz": res.min_throughput_bits_per_hz if res.feasible else None,
            "proven_bound_m2": cert.max_upper_bound_m2 if cert is not None and res.feasible else None,
            "reason": res.reason[:160]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--eps", default="0,0.5,1,2,3,5", help="tracking tolerances [m], comma separated")
    ap.add_argument("--methods", default="default", help="robust planners, comma separated (default, scp)")
    ap.add_argument("--scale", action="store_true", help="also the shared scale scenarios")
    ap.add_argument("--scenarios", type=Path, default=None,
                    help="folder of the scale scenarios (default: $UAV_ISAC_SCENARIOS, shared/scenarios beside the "
                         "checkout or its parent, else test/data/stored_plans)")
    ap.add_argument("--no-naive", action="store_true", help="skip the naive baseline")
    ap.add_argument("--only", default=None, help="run only the scenarios whose label contains this text")
    ap.add_argument("--no-warm-up", action="store_true", help="no untimed eps-0 plan before a scenario's rows")
    ap.add_argument("--repeat", type=int, default=1, help="time every plan this many times, keep the median")
    ap.add_argument("--output", default=str(ROOT / "bench" / "tracking_results.json"))
    args = ap.parse_args(argv)
    from uav_isac_ros.planner.naive_robust import naive_robust_plan
    from uav_isac_ros.planner.problem import PlanProblem

    eps_list = [float(e) for e in args.eps.split(",")]
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    rows = []
    for label, base in _scenarios(args.scale, args.scenarios or default_scenarios_dir()):
        if args.only and args.only not in label:
            continue
        t0_by_method: dict[str, float] = {}
        for method in methods if not args.no_warm_up else ():
            warm = _one(base.with_updates(tracking_tolerance_m=0.0), method)
            print(f"[{label}] warm-up (eps 0, untimed) {method}: {warm['time_s']:.2f} s", flush=True)
        for eps in eps_list:
            sc = base.with_updates(tracking_tolerance_m=eps)
            row = {"scenario": label, "eps_m": eps}
            for method in methods:
                r = _one(sc, method, args.repeat)
                if eps == 0.0:
                    t0_by_method[method] = r["time_s"]
                r["time_ratio_to_eps0"] = r["time_s"] / t0_by_method[method] if method in t0_by_method else None
                row[method] = r
                print(f"[{label}] eps {eps:g} m {method}: {r['status']} {r['min_throughput_bits_per_hz']} bits/Hz, "
                      f"{r['time_s']:.2f} s, proven {r['proven_bound_m2']}", flush=True)
            if eps > 0.0 and not args.no_naive:
                nv = naive_robust_plan(PlanProblem.from_scenario(sc),
                                       progress=lambda line, label=label, eps=eps: print(f"[{label}] eps {eps:g} m {line}",
                                                                                         flush=True))
                row["naive"] = {"margin_c": nv.margin, "min_throughput_bits_per_hz": nv.min_throughput_bits_per_hz
                                if nv.result is not None else None,
                                "proven_bound_m2": nv.proven_max_crb_m2 if nv.result is not None else None,
                                "plans": nv.plans, "time_s": nv.elapsed_s}
            rows.append(row)
            Path(args.output).write_text(json.dumps({"date": str(date.today()), "machine": platform.processor() or platform.machine(),
                                                     "cpus": os.cpu_count(), "warm_up": not args.no_warm_up,
                                                     "repeat": args.repeat, "rows": rows}, indent=1) + "\n")
    print()
    head = "| scenario | eps [m] | " + " | ".join(f"{m}: min throughput [bits/Hz] | time [s] (x eps 0) | proven bound [m^2]"
                                                  for m in methods) + " | naive c | naive min throughput | naive plans, time [s] |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    fmt = lambda v, f: "-" if v is None else format(v, f)  # noqa: E731
    for row in rows:
        cells = [row["scenario"], f"{row['eps_m']:g}"]
        for m in methods:
            r = row[m]
            ratio = "" if r["time_ratio_to_eps0"] is None else f" (x{r['time_ratio_to_eps0']:.2f})"
            cells += [fmt(r["min_throughput_bits_per_hz"], ".4f") if r["status"] in ("converged", "iteration_limit", "time_limit")
                      else r["status"], f"{r['time_s']:.2f}{ratio}", fmt(r["proven_bound_m2"], ".4f")]
        nv = row.get("naive")
        if nv is None:
            cells += ["-", "-", "-"]
        else:
            cells += [fmt(nv["margin_c"], ".4f"), fmt(nv["min_throughput_bits_per_hz"], ".4f"), f"{nv['plans']}, {nv['time_s']:.1f}"]
        print("| " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
