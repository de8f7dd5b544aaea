"""Benchmark at scale (``make bench``): ``default`` (the NLP) beside ``scp`` on the shared scale scenarios.

Every (scenario, method) is planned in a fresh child process, one after the other, which reports
its wall time, peak resident memory (``ru_maxrss``), status, min throughput and the proven
whole-region max CRB (the certificate's upper bound) as one JSON line. The scenarios are
``../shared/scenarios/scale_*.yaml`` (the paper's parameters, 4 s slots, 50 or 100 slots, 8 or
10 users) and, with ``--stretch``, a generated 200-slot, 20-user scenario. Results go to
``bench/scale_results.json``. Compare methods as ratios of one run; the machine is noisy.

``--workers 1,2`` plans each (scenario, method) once per value of the scenario key ``workers`` (CONTRACT
section 6) and prints, per scenario, the ratios against the first value: wall time, CPU time over wall time
(the CPU time of the child and of the pool processes it waited for: ``RUSAGE_SELF`` + ``RUSAGE_CHILDREN``),
min throughput, and whether the trajectory is bit for bit the same (a digest of its poses and shares). The
load average before and after is printed: on a shared machine run it under ``nice`` and read the ratios.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
from datetime import date
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
#: where the shared scale scenarios live: $UAV_ISAC_SCENARIOS, else the checkout's sibling ``shared/``
SHARED = Path(os.environ.get("UAV_ISAC_SCENARIOS", ROOT.parent / "shared" / "scenarios"))
SCALE_NAMES = ("scale_n50_k8_xi10", "scale_n50_k8_xi2.5", "scale_n100_k10_xi10", "scale_n100_k10_xi2.5")
METHODS = ("default", "scp")

CHILD = r"""
import hashlib, json, resource, sys, time
from uav_isac_ros.scenario import load_scenario
from uav_isac_ros.planner import plan
sc = load_scenario(sys.argv[1])
if sys.argv[3] != "-":
    sc = sc.with_updates(workers=int(sys.argv[3]))
if sys.argv[4] != "-":
    sc = sc.with_updates(time_limit_s=float(sys.argv[4]))
def cpu_s():
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime
t0, c0 = time.perf_counter(), cpu_s()
res = plan(sc, method=sys.argv[2])
wall, cpu = time.perf_counter() - t0, cpu_s() - c0
cert = res.certificate
digest = hashlib.sha256(res.xy_m.tobytes() + res.schedule.tobytes()).hexdigest()[:16] if res.feasible else None
print(json.dumps({"status": res.status, "min_throughput_bits_per_hz": res.min_throughput_bits_per_hz if res.feasible else None,
                  "max_crb_m2": res.max_crb_m2 if res.feasible else None,
                  "proven_max_crb_m2": cert.max_upper_bound_m2 if cert is not None else None,
                  "proven": bool(cert is not None and cert.proven), "iterations": res.accepted_iterations, "wall_s": wall,
                  "cpu_s": cpu, "workers": sc.plan_workers, "digest": digest,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, "reason": res.reason}))
"""


def stretch_scenario(path: Path, scenario_dir: Path, num_slots: int = 200, num_users: int = 20,
                     xi_m2: float = 10.0) -> Path:
    """The paper's parameters with ``num_slots`` slots of 4 s and ``num_users`` users drawn (seed 0)
    in the paper's 400 m x 400 m area (the rest from ``scenario_dir/scale_n100_k10_xi10.yaml``)."""
    base = yaml.safe_load((scenario_dir / "scale_n100_k10_xi10.yaml").read_text())
    rng = np.random.default_rng(0)
    base.update(num_slots=num_slots, period_s=4.0 * num_slots, crb_max_m2=xi_m2,
                users=np.round(rng.uniform(-200.0, 200.0, (num_users, 2)), 1).tolist())
    path.write_text(yaml.safe_dump(base))
    return path


def run(scenario: Path, method: str, timeout_s: float, workers: int | None = None, time_limit_s: float | None = None) -> dict:
    extra = ["-" if workers is None else str(workers), "-" if time_limit_s is None else repr(time_limit_s)]
    try:
        out = subprocess.run([sys.executable, "-c", CHILD, str(scenario), method] + extra,
                             capture_output=True, text=True, timeout=timeout_s, cwd=ROOT)
    except subprocess.TimeoutExpired:
        return {"status": f"killed after {timeout_s:g} s"}
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
    if out.returncode != 0 or not lines:
        return {"status": f"crashed (exit {out.returncode}): {out.stderr.strip().splitlines()[-1:]}"}
    return json.loads(lines[-1])


def _workers_list(text: str) -> list[int]:
    values = [int(v) for v in text.split(",") if v.strip()]
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError("a comma-separated list of integers >= 1, e.g. 1,2")
    return values


def _load() -> str:
    return ", ".join(f"{v:.2f}" for v in os.getloadavg())


def _workers_ratios(rows: list[dict], workers: list[int]) -> None:
    """Per (scenario, method): each workers value against the first (wall, CPU / wall, min throughput, same plan)."""
    print()
    print(f"| scenario | method | workers | wall / wall at {workers[0]} | CPU / wall | CPU / wall at {workers[0]} | "
          f"min throughput / at {workers[0]} | same trajectory |")
    print("|---|---|---|---|---|---|---|---|")
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["method"]), []).append(r)
    for (name, m), runs in groups.items():
        base = runs[0]
        for r in runs[1:]:
            ok = all(x.get("wall_s") and x.get("cpu_s") and x.get("min_throughput_bits_per_hz") for x in (base, r))
            if not ok:
                print(f"| {name} | {m} | {fmt(r.get('workers'), 'd')} | - | - | - | - | - |")
                continue
            print(f"| {name} | {m} | {r['workers']} | {r['wall_s'] / base['wall_s']:.2f} | {r['cpu_s'] / r['wall_s']:.2f} | "
                  f"{base['cpu_s'] / base['wall_s']:.2f} | "
                  f"{r['min_throughput_bits_per_hz'] / base['min_throughput_bits_per_hz']:.6f} | "
                  f"{'yes' if r['digest'] == base['digest'] else 'NO'} |", flush=True)


def fmt(v, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="*", default=list(SCALE_NAMES))
    ap.add_argument("--methods", nargs="*", default=list(METHODS))
    ap.add_argument("--scenario-dir", default=str(SHARED), help="folder of the scale_*.yaml scenarios")
    ap.add_argument("--stretch", action="store_true", help="also the generated 200-slot, 20-user scenario")
    ap.add_argument("--timeout", type=float, default=900.0, help="kill a child after this many seconds")
    ap.add_argument("--output", default=str(Path(__file__).with_name("scale_results.json")))
    ap.add_argument("--workers", type=_workers_list, default=None, metavar="1,2",
                    help="plan each run once per value of the scenario key workers; the ratios against the first value")
    ap.add_argument("--time-limit", type=float, default=None, metavar="S",
                    help="the scenarios' time_limit_s (e.g. 1e4: full runs, whatever the load)")
    args = ap.parse_args(argv)
    paths = [(n, Path(args.scenario_dir) / f"{n}.yaml") for n in args.scenarios]
    missing = [str(p) for _, p in paths if not p.is_file()]
    if missing:
        ap.error(f"--scenario-dir: no scenario file {', '.join(missing)} (set --scenario-dir or UAV_ISAC_SCENARIOS)")
    if args.stretch:
        paths.append(("stretch_n200_k20_xi10", stretch_scenario(Path(__file__).with_name("stretch_n200_k20_xi10.yaml"),
                                                                    Path(args.scenario_dir))))
    print(f"# scale benchmark, {date.today().isoformat()}, {platform.machine()}, python {platform.python_version()}, "
          f"{len(os.sched_getaffinity(0))} cores, load average {_load()} (1, 5, 15 min) at the start")
    print("| scenario | method | workers | status | min throughput [bits/Hz] | proven max CRB [m^2] | iterations | wall [s] | "
          "CPU / wall | peak RSS [MB] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for name, path in paths:
        for m in args.methods:
            for w in args.workers or [None]:
                r = run(path, m, args.timeout, w, args.time_limit)
                r.update(scenario=name, method=m)
                rows.append(r)
                cpu_wall = r["cpu_s"] / r["wall_s"] if r.get("cpu_s") and r.get("wall_s") else None
                print(f"| {name} | {m} | {fmt(r.get('workers'), 'd')} | {r['status']} | "
                      f"{fmt(r.get('min_throughput_bits_per_hz'), '.2f')} | {fmt(r.get('proven_max_crb_m2'), '.4f')} | "
                      f"{fmt(r.get('iterations'), 'd')} | {fmt(r.get('wall_s'), '.1f')} | {fmt(cpu_wall, '.2f')} | "
                      f"{fmt(r.get('peak_rss_mb'), '.0f')} |", flush=True)
    print(f"# load average {_load()} at the end")
    if args.workers and len(args.workers) > 1:
        _workers_ratios(rows, args.workers)
    by = {(r["scenario"], r["method"]): r for r in rows}
    if set(args.methods) >= {"default", "scp"} and not args.workers:
        print()
        print("| scenario | default / scp throughput | scp wall / default wall |")
        print("|---|---|---|")
        for name, _ in paths:
            d, s = by[(name, "default")], by[(name, "scp")]
            if d.get("min_throughput_bits_per_hz") and s.get("min_throughput_bits_per_hz"):
                print(f"| {name} | {d['min_throughput_bits_per_hz'] / s['min_throughput_bits_per_hz']:.3f} | "
                      f"{s['wall_s'] / d['wall_s']:.1f}x |")
    Path(args.output).write_text(json.dumps({"date": date.today().isoformat(), "runs": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
