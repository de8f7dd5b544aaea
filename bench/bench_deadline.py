"""Benchmark of ``time_limit_s`` as a deadline (issue 24, CONTRACT section 6): limit against wall time and value.

Every plan is a whole process: ``python -m uav_isac_ros.cli.plan SCENARIO --output PLAN.json --quiet`` on a copy
of the scenario with ``time_limit_s`` written into it, timed from the parent (interpreter start-up included).
The cases: limits 5, 10 and 20 s on the 100-slot scale scenarios of ``../shared/scenarios`` and 20, 40 and 60 s
on the 200-slot, 20-user one (``bench_scale.stretch_scenario``: xi 10). Each scenario also runs once without a
binding limit (``time_limit_s`` 1e4): its value is the full-run value the ratio compares with.

The bound is max(1.1 L, L + 1 s) plus start-up: start-up is measured as a process that does what the CLI does
before the plan clock starts (the imports, loading the scenario, loading the method), the median of three. A
plan passes when it ends within the bound with a proven plan (``certificate.proven``). The table: limit, wall
time, bound, status, min throughput, full-run value, ratio. Results go to ``bench/deadline_results.json``
(``--out``); a scenario's full run is kept there and reused unless ``--rerun-full``. The machine is shared:
label figures taken under load as such.

    python bench/bench_deadline.py [--only NAME ...] [--limits L ...] [--no-full] [--rerun-full]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
from bench_scale import SHARED, stretch_scenario  # noqa: E402

CASES = {  # scenario name -> limits (s)
    "scale_n100_k10_xi10": (5.0, 10.0, 20.0),
    "scale_n100_k10_xi2.5": (5.0, 10.0, 20.0),
    "stretch_n200_k20_xi10": (20.0, 40.0, 60.0),
}
FULL_LIMIT_S = 1e4
STARTUP = r"""
import sys
from uav_isac_ros.scenario import load_scenario
from uav_isac_ros.planner import plan
from uav_isac_ros.planner.registry import method_for
method_for(load_scenario(sys.argv[1]).method)
"""


def hard_limit_s(limit_s: float) -> float:
    return max(1.1 * limit_s, limit_s + 1.0)


def scenario_file(name: str, scenario_dir: Path, work: Path) -> Path:
    if name.startswith("stretch_"):
        return stretch_scenario(work / f"{name}.yaml", scenario_dir)
    return scenario_dir / f"{name}.yaml"


def with_limit(path: Path, limit_s: float, work: Path) -> Path:
    doc = yaml.safe_load(path.read_text())
    doc["time_limit_s"] = float(limit_s)
    out = work / f"{path.stem}_L{limit_s:g}.yaml"
    out.write_text(yaml.safe_dump(doc))
    return out


def startup_s(path: Path) -> float:
    runs = []
    for _ in range(3):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", STARTUP, str(path)], check=True, cwd=ROOT, capture_output=True)
        runs.append(time.perf_counter() - t0)
    return statistics.median(runs)


def run_plan(path: Path, work: Path, timeout_s: float) -> dict:
    out = work / f"{path.stem}.json"
    out.unlink(missing_ok=True)
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, "-m", "uav_isac_ros.cli.plan", str(path), "--output", str(out), "--quiet"],
                              cwd=ROOT, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return {"wall_s": time.perf_counter() - t0, "status": f"killed after {timeout_s:g} s", "proven": False}
    wall = time.perf_counter() - t0
    doc = json.loads(out.read_text()) if out.exists() else {}
    cert = doc.get("certificate") or {}
    return {"wall_s": wall, "exit_code": proc.returncode, "status": doc.get("status", f"exit {proc.returncode}"),
            "reason": doc.get("reason", ""), "min_throughput_bits_per_hz": doc.get("min_throughput_bits_per_hz"),
            "proven": bool(cert.get("proven", False)), "plan_elapsed_s": doc.get("elapsed_s"),
            "certificate_tolerance": cert.get("tolerance")}


def fmt(v, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", default=None, help="scenario names (or parts of them) to run")
    ap.add_argument("--limits", nargs="*", type=float, default=None, help="these limits instead of each scenario's")
    ap.add_argument("--scenario-dir", default=str(SHARED), help="folder of the scale_*.yaml scenarios")
    ap.add_argument("--no-full", action="store_true", help="no full runs (ratios only from kept full runs)")
    ap.add_argument("--rerun-full", action="store_true", help="run the full runs again even when kept")
    ap.add_argument("--out", default=str(ROOT / "bench" / "deadline_results.json"))
    args = ap.parse_args(argv)
    names = [n for n in CASES if args.only is None or any(o in n for o in args.only)]
    out_path = Path(args.out)
    kept = json.loads(out_path.read_text()) if out_path.exists() else {}
    full_runs = dict(kept.get("full_runs", {}))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for name in names:
            base = scenario_file(name, Path(args.scenario_dir), work)
            up = startup_s(base)
            print(f"[{name}] start-up {up:.2f} s", file=sys.stderr, flush=True)
            if not args.no_full and (args.rerun_full or name not in full_runs):
                print(f"[{name}] full run (time_limit_s {FULL_LIMIT_S:g}) ...", file=sys.stderr, flush=True)
                full_runs[name] = run_plan(with_limit(base, FULL_LIMIT_S, work), work, 3600.0)
                f = full_runs[name]
                print(f"[{name}] full run: {f['status']} {fmt(f['min_throughput_bits_per_hz'], '.2f')} in "
                      f"{f['wall_s']:.1f} s", file=sys.stderr, flush=True)
            full = (full_runs.get(name) or {}).get("min_throughput_bits_per_hz")
            for limit in (args.limits if args.limits is not None else CASES[name]):
                print(f"[{name}] time_limit_s {limit:g} ...", file=sys.stderr, flush=True)
                r = run_plan(with_limit(base, limit, work), work, 10.0 * limit + 120.0)
                bound = hard_limit_s(limit) + up
                value = r.get("min_throughput_bits_per_hz")
                row = {"scenario": name, "limit_s": limit, "startup_s": up, "bound_s": bound, **r,
                       "within_bound": r["wall_s"] <= bound, "full_run_bits_per_hz": full,
                       "ratio": (value / full) if value is not None and full else None}
                row["passed"] = bool(row["within_bound"] and r["proven"])
                rows.append(row)
                print(f"[{name}] L {limit:g} s: {r['wall_s']:.2f} s (bound {bound:.2f} s), {r['status']}, "
                      f"{fmt(value, '.2f')} bits/Hz", file=sys.stderr, flush=True)
    print(f"{'scenario':24s} {'limit':>6s} {'wall':>7s} {'bound':>7s} {'status':>11s} {'min thr':>9s} {'full':>9s} "
          f"{'ratio':>6s}  pass")
    for r in rows:
        print(f"{r['scenario']:24s} {r['limit_s']:6.0f} {r['wall_s']:7.2f} {r['bound_s']:7.2f} {r['status']:>11s} "
              f"{fmt(r['min_throughput_bits_per_hz'], '9.2f')} {fmt(r['full_run_bits_per_hz'], '9.2f')} "
              f"{fmt(r['ratio'], '6.3f')}  {'yes' if r['passed'] else 'NO'}")
    old_rows = [r for r in kept.get("rows", []) if (r["scenario"], r["limit_s"]) not in {(x["scenario"], x["limit_s"]) for x in rows}]
    out_path.write_text(json.dumps({
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "machine": platform.platform(),
        "cpus": os.cpu_count(), "load_average_at_end": os.getloadavg(), "full_runs": full_runs,
        "rows": old_rows + rows}, indent=1) + "\n")
    print(f"wrote {out_path}", file=sys.stderr)
    return 0 if all(r["passed"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
