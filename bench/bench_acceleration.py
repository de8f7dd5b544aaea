"""Benchmark of ``max_acceleration_mps2`` (issue 23): the throughput a flyable commanded path costs.

For each scenario, tracking tolerance eps (``--eps``, default 0) and acceleration limit A (``--accelerations``,
default ``none,2,3,5``; ``none``: the scenario without the key, the seed's linear path) one plan with each method of
``--methods`` (default ``default``): its status, min throughput, the ratio to the plan without the key (same
scenario, eps and method), the wall time of ``planner.plan``, whether the returned plan is proven (the certificate
at eps, and, with the key, the spline's per-segment speed and acceleration bounds, re-judged here by
``check.motion.check_motion`` at the plan's poses), and the proven bounds: the largest CRB upper bound, the
spline's largest speed and acceleration bounds. For the plan without the key the spline through its poses is
judged too (``A needed``: the acceleration the periodic cubic spline through today's poses would command, and
its speed bound): what flying today's poses smoothly would ask of the vehicle.

Scenarios: ``config/paper.yaml`` at xi_l 2.5 and the shared 50-slot scale scenario ``scale_n50_k8_xi2.5``
(``$UAV_ISAC_SCENARIOS``, default ``../shared/scenarios`` or ``../../shared/scenarios``); ``--quick``: the paper
scenario only. Every plan runs in this process one after the other; progress lines on stderr, a Markdown table on stdout, results in
``bench/acceleration_results.json`` (rewritten after every plan). The machine is noisy: compare times within a run.

    PYTHONPATH=$PWD python bench/bench_acceleration.py [--quick] [--eps 0,1.5] [--methods default,scp]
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
from typing import Optional

ROOT = Path(__file__).resolve().parents[1]
# the shared scenarios beside the checkout (or beside the worktrees' folder); $UAV_ISAC_SCENARIOS wins
SHARED = Path(os.environ.get("UAV_ISAC_SCENARIOS") or next(
    (d for d in (ROOT.parent / "shared" / "scenarios", ROOT.parent.parent / "shared" / "scenarios") if d.is_dir()),
    ROOT.parent / "shared" / "scenarios"))
SCALE_NAME = "scale_n50_k8_xi2.5"


def _scenarios(quick: bool):
    from uav_isac_ros.scenario import load_scenario

    out = [("paper xi 2.5", load_scenario(ROOT / "config" / "paper.yaml").with_updates(crb_max_m2=2.5))]
    path = SHARED / f"{SCALE_NAME}.yaml"
    if not quick:
        if not path.exists():
            raise SystemExit(f"{path} not found (set UAV_ISAC_SCENARIOS, or run with --quick)")
        out.append((SCALE_NAME, load_scenario(path)))
    return out


def _parse_accelerations(text: str) -> list[Optional[float]]:
    out: list[Optional[float]] = []
    for item in text.split(","):
        item = item.strip().lower()
        if item:
            out.append(None if item in ("none", "-", "off") else float(item))
    if None in out:  # the ratio's reference first
        out.remove(None)
        out.insert(0, None)
    return out


def _one(scenario, method: str) -> dict:
    import numpy as np

    from uav_isac_ros.check.motion import check_motion
    from uav_isac_ros.model.commanded import CommandedTrajectory
    from uav_isac_ros.scenario import model_of
    from uav_isac_ros.planner import plan

    t0 = time.perf_counter()
    res = plan(scenario, method=method)
    wall = time.perf_counter() - t0
    out = {"status": res.status.value, "time_s": wall, "reason": res.reason[:200],
           "min_throughput_bits_per_hz": None, "proven": False, "proven_crb_bound_m2": None,
           "speed_bound_mps": None, "acceleration_bound_mps2": None, "spline_through_poses": None}
    if not res.feasible:
        return out
    cert = res.certificate
    xy = np.asarray(res.xy_m, float)
    model = model_of(scenario)
    motion = check_motion(model, xy)
    out.update(min_throughput_bits_per_hz=res.min_throughput_bits_per_hz,
               proven_crb_bound_m2=cert.max_upper_bound_m2 if cert is not None else None,
               proven=bool(cert is not None and cert.proven and motion.ok))
    if scenario.max_acceleration_mps2 is not None:
        out.update(speed_bound_mps=motion.max_speed_bound_mps, acceleration_bound_mps2=motion.max_acceleration_bound_mps2)
    else:  # what the spline through today's poses would command
        spline = CommandedTrajectory.spline(xy, model.slot_s)
        out["spline_through_poses"] = {"speed_bound_mps": spline.max_speed_bound_mps,
                                       "acceleration_bound_mps2": spline.max_acceleration_bound_mps2}
    return out


def _fmt(v, f: str) -> str:
    return "-" if v is None else format(v, f)


def table(rows: list[dict]) -> list[str]:
    """The Markdown table of the rows (one per scenario, eps, method and A)."""
    lines = ["| scenario | eps [m] | method | A [m/s^2] | status | min throughput [bits/Hz] | x no-key plan | "
             "plan time [s] | proven | CRB bound [m^2] | speed bound [m/s] | accel. bound [m/s^2] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        spline = r.get("spline_through_poses")
        speed = r["speed_bound_mps"] if spline is None else spline["speed_bound_mps"]
        acc = r["acceleration_bound_mps2"] if spline is None else spline["acceleration_bound_mps2"]
        note = "" if spline is None else " (spline through these poses)"
        lines.append("| " + " | ".join([
            r["scenario"], f"{r['eps_m']:g}", r["method"], "none" if r["acceleration_mps2"] is None else f"{r['acceleration_mps2']:g}",
            r["status"], _fmt(r["min_throughput_bits_per_hz"], ".4f"), _fmt(r["ratio_to_no_key"], ".4f"),
            f"{r['time_s']:.2f}", "yes" if r["proven"] else "**no**", _fmt(r["proven_crb_bound_m2"], ".4f"),
            _fmt(speed, ".3f") + note, _fmt(acc, ".3f") + note]) + " |")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--accelerations", default="none,2,3,5",
                    help="limits A [m/s^2], comma separated; none: without the key (default none,2,3,5)")
    ap.add_argument("--eps", default="0", help="tracking tolerances [m], comma separated (default 0)")
    ap.add_argument("--methods", default="default", help="methods, comma separated (default, scp)")
    ap.add_argument("--quick", action="store_true", help="the paper scenario only (no 50-slot scale scenario)")
    ap.add_argument("--output", default=str(ROOT / "bench" / "acceleration_results.json"))
    args = ap.parse_args(argv)
    accelerations = _parse_accelerations(args.accelerations)
    eps_list = [float(e) for e in args.eps.split(",") if e.strip()]
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    command = "python bench/bench_acceleration.py " + " ".join(argv if argv is not None else sys.argv[1:])
    rows: list[dict] = []
    for label, base in _scenarios(args.quick):
        for eps in eps_list:
            for method in methods:
                reference = None
                for accel in accelerations:
                    keys = {"tracking_tolerance_m": eps} if accel is None else {"tracking_tolerance_m": eps,
                                                                                  "max_acceleration_mps2": accel}
                    sc = base.with_updates(**keys)
                    print(f"[{label}] eps {eps:g} m, {method}, A {accel if accel is not None else 'none'}: planning ...",
                          file=sys.stderr, flush=True)
                    r = _one(sc, method)
                    if accel is None:
                        reference = r["min_throughput_bits_per_hz"]
                    got = r["min_throughput_bits_per_hz"]
                    r.update(scenario=label, eps_m=eps, method=method, acceleration_mps2=accel,
                             ratio_to_no_key=got / reference if got is not None and reference else None)
                    rows.append(r)
                    print(f"[{label}] eps {eps:g} m, {method}, A {accel if accel is not None else 'none'}: {r['status']}, "
                          f"{_fmt(got, '.4f')} bits/Hz (x{_fmt(r['ratio_to_no_key'], '.4f')}), {r['time_s']:.2f} s, "
                          f"proven {r['proven']}", file=sys.stderr, flush=True)
                    Path(args.output).write_text(json.dumps(
                        {"date": str(date.today()), "command": command, "machine": platform.processor() or platform.machine(),
                         "cpus": os.cpu_count(), "rows": rows}, indent=1) + "\n")
    print("\n".join(table(rows)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
