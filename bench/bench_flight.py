"""Flight bench (issue 23): RotorPy flies the plans, and the tracking tolerance is sized from the flight.

For the paper scenario at xi_l 2.5 m^2 and the 50-slot scale scenario (``scale_n50_k8_xi2.5``), RotorPy's
Hummingbird (drag on, SE(3) controller, tilt limit ``--tilt-max-deg`` 45) flies three periods of each
commanded trajectory, fed directly (no ROS) with ``CommandedTrajectory.state_at`` at 100 Hz, judged from the
second period (``uav_isac_ros/operations/flight_trial.py``):

* ``linear, position``: today's path (linear between poses), position-only setpoints;
* ``linear, position+velocity``: the same with the leg velocity as feed-forward;
* ``spline A=2/3/5``: the periodic cubic spline planned with ``max_acceleration_mps2`` A, position + velocity
  + acceleration feed-forward. Until the planner has the key (branch ``spline``), the spline through the
  unconstrained plan's poses is flown instead and the row says so (``plan: unconstrained poses``).

each with wind 0 and 5 m/s (along +x; ``--winds``). Per row: the error at the slot times (max, median), the max
tilt and horizontal speed, the flown CRB of every judged window (proven over D from the positions flown at its
slot times: windows over xi_l, the worst), and the plan's min throughput (what each A costs). The tolerance a
flight supports is the max slot-time error over the judged periods rounded up to ``--round-m`` (0.25 m), per
wind; a row *meets* issue 23's done-when (``done_when``) when every slot-time error is within the tolerance the
plan was made at, the tilt at most the limit, the speed at most 1.02 V and the flown CRB proven <= xi_l in every
judged window. With wind, a spline row that does not meet it is planned again at the picked tolerance and flown
again (``--replan-rounds``, 3): where that stops is the tolerance the flight supports. Plans: planned here
(``planner.plan``, method default, at ``--tracking-tolerance-m``), or read from PLAN.json files with
``--plan LABEL=PATH`` (labels ``paper-linear``, ``paper-A3``, ``scale-A2``, ...). Writes
``bench/flight_results.json`` and prints a Markdown table; ``--quick`` flies the paper scenario only, A = 3, one
period after the first. The real-time factor of each flight is reported (simulated s per wall s).
``--tilt-budget``: each wind row's spline is planned at ``max_speed_mps`` V_w = min(V, the largest ground speed
the airframe holds in that wind with acceleration A within the tilt limit, ``flight/airframe_limits.py``) instead
of V; ``--replan-at-picked``: a wind row that met the done-when is planned again at the tolerance it picked and
flown again (docs/flight.md, "Choosing V and A for wind").

    .venv/bin/python bench/bench_flight.py [--quick] [--plan paper-A3=PLAN.json ...]
    .venv/bin/python bench/bench_flight.py --table-from bench/flight_results*.json
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import sys
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("UAV_ISAC_SCENARIOS", ROOT.parent / "shared" / "scenarios"))
SCALE_NAME = "scale_n50_k8_xi2.5"


def _scenarios(quick: bool):
    from uav_isac_ros.scenario import load_scenario

    out = [("paper", load_scenario(ROOT / "config" / "paper.yaml").with_updates(crb_max_m2=2.5))]
    if not quick and (SHARED / f"{SCALE_NAME}.yaml").exists():
        out.append(("scale", load_scenario(SHARED / f"{SCALE_NAME}.yaml")))
    elif not quick:
        print(f"no {SHARED / SCALE_NAME}.yaml (set UAV_ISAC_SCENARIOS): the scale scenario is not flown", file=sys.stderr)
    return out


def _supports_acceleration_limit(scenario) -> bool:
    return any(f.name == "max_acceleration_mps2" for f in dataclasses.fields(scenario))


def _plan(label: str, scenario, plans: dict, tolerance_m: float, accel):
    """(PlanResult, how it was obtained) for a scenario label and an acceleration limit (None: unconstrained)."""
    from uav_isac_ros.planner import plan
    from uav_isac_ros.planner.restore import result_from_plan_json

    key = f"{label}-{'linear' if accel is None else f'A{accel:g}'}"
    if key in plans:
        return result_from_plan_json(json.loads(Path(plans[key]).read_text())), f"PLAN.json {plans[key]}"
    sc = scenario.with_updates(tracking_tolerance_m=tolerance_m)
    if accel is not None:
        sc = sc.with_updates(max_acceleration_mps2=accel)
    t0 = time.perf_counter()
    res = plan(sc, method="default")
    return res, f"planned here ({time.perf_counter() - t0:.1f} s)"


SPEED_SLACK = 1.02  # issue 23's done-when: the flown speed at most 1.02 V


def done_when(row: dict, tolerance_m: float, tilt_max_deg: float) -> dict:
    """Issue 23's done-when on a judged flight row: every slot-time error within ``tolerance_m``, tilt at most
    ``tilt_max_deg``, speed at most 1.02 V, the flown CRB proven at most xi_l in every window (each a flag,
    and ``meets`` all of them)."""
    flags = {"error_within_tolerance": row["max_error_m"] <= tolerance_m,
             "tilt_within_limit": row["max_tilt_deg"] <= tilt_max_deg,
             "speed_within_1.02V": row["max_speed_mps"] <= SPEED_SLACK * row["max_speed_limit_mps"],
             "crb_proven_in_every_window": row["windows_not_proven"] == 0}
    return {"judged_at_tolerance_m": tolerance_m, **flags, "meets": all(flags.values())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="paper scenario, A = 3, two periods")
    ap.add_argument("--accelerations", default="2,3,5", help="spline acceleration limits A [m/s^2], comma separated")
    ap.add_argument("--winds", default="0,5", help="wind speeds along +x [m/s], comma separated")
    ap.add_argument("--periods", type=int, default=3, help="periods flown (judged from the second)")
    ap.add_argument("--tilt-max-deg", type=float, default=45.0)
    ap.add_argument("--airframe", default="hummingbird")
    ap.add_argument("--tracking-tolerance-m", type=float, default=1.5,
                    help="tracking tolerance the plans are made at (issue 23's done-when: 1.5 m)")
    ap.add_argument("--paths", default="spline,linear-velocity,linear-position",
                    help="which commanded paths to fly, in this order: spline, linear-velocity, linear-position")
    ap.add_argument("--plan", action="append", default=[], help="LABEL=PATH: fly this PLAN.json (paper-linear, paper-A3, ...)")
    ap.add_argument("--only", default=None, help="only the scenarios whose label contains this text")
    ap.add_argument("--round-m", type=float, default=0.25, help="the picked tolerance is the max error rounded up to this")
    ap.add_argument("--replan-rounds", type=int, default=3,
                    help="with wind, a spline whose error exceeds the tolerance it was planned at is planned again at "
                         "the picked tolerance and flown again, up to this many times (0: never)")
    ap.add_argument("--tilt-budget", action="store_true",
                    help="with wind, plan each spline at V_w = min(V, the largest ground speed the airframe holds in "
                         "that wind with acceleration A within the tilt limit: flight/airframe_limits.py) instead of V")
    ap.add_argument("--replan-at-picked", action="store_true",
                    help="with wind, plan a spline that met the done-when again at the picked tolerance and fly it "
                         "again (once), so the tolerance the flight picked is the one judged")
    ap.add_argument("--output", default=str(ROOT / "bench" / "flight_results.json"))
    ap.add_argument("--table-from", nargs="+", metavar="RESULTS.json",
                    help="print the table of these result files (rows in order) and fly nothing")
    args = ap.parse_args(argv)
    if args.table_from:
        files = [json.loads(Path(f).read_text()) for f in args.table_from]
        print(table([{"tilt_max_deg": d["tilt_max_deg"], **r} for d in files for r in d["rows"]]))
        return 0
    from uav_isac_ros.operations.flight_trial import FeedForward, fly, judge
    from uav_isac_ros.planner import plan
    from uav_isac_ros.model.commanded import CommandedTrajectory

    accels = [3.0] if args.quick else [float(a) for a in args.accelerations.split(",")]
    winds = [float(w) for w in args.winds.split(",")]
    periods = 2 if args.quick else args.periods
    plans = dict(p.split("=", 1) for p in args.plan)
    paths = [p.strip() for p in args.paths.split(",") if p.strip()]
    unknown = set(paths) - {"spline", "linear-velocity", "linear-position"}
    if unknown:
        ap.error(f"--paths: unknown {sorted(unknown)}")
    rows = []
    header = {"date": str(date.today()), "machine": platform.platform(), "python": sys.version.split()[0],
              "command": " ".join(["bench/bench_flight.py", *(argv if argv is not None else sys.argv[1:])]),
              "airframe": args.airframe, "tilt_max_deg": args.tilt_max_deg, "periods": periods, "judged_from_period": 2,
              "setpoint_rate_hz": 100.0, "tracking_tolerance_m": args.tracking_tolerance_m,
              "tilt_budget": bool(args.tilt_budget), "rows": rows}
    budget_cache: dict = {}

    def budget_speed_mps(scenario, wind: float, a: float) -> tuple[float, float]:
        """(V planned with, V_w): the scenario's V, or with --tilt-budget and wind min(V, V_w)."""
        v = float(scenario.max_speed_mps)
        if not args.tilt_budget or wind == 0.0:
            return v, float("nan")
        key = (wind, a)
        if key not in budget_cache:
            import importlib

            from uav_isac_ros.flight import airframe_limits
            from uav_isac_ros.flight.rotorpy_vehicle import AIRFRAMES

            airframe = airframe_limits.Airframe.from_rotorpy(importlib.import_module(AIRFRAMES[args.airframe]).quad_params)
            t0 = time.perf_counter()
            budget_cache[key] = airframe_limits.max_ground_speed(airframe, abs(wind), args.tilt_max_deg, a)
            print(f"tilt budget: {args.airframe} in {wind:g} m/s of wind, A = {a:g} m/s^2, tilt <= {args.tilt_max_deg:g} "
                  f"deg: V_w = {budget_cache[key]:.3f} m/s ({time.perf_counter() - t0:.1f} s)", file=sys.stderr, flush=True)
        return min(v, budget_cache[key]), budget_cache[key]

    def write() -> None:  # after every row: a long run leaves its finished rows
        Path(args.output).write_text(json.dumps(header, indent=1) + "\n")

    for label, scenario in _scenarios(args.quick):
        if args.only and args.only not in label:
            continue
        by_path = {"linear-position": [], "linear-velocity": [], "spline": []}
        base = None
        if {"linear-position", "linear-velocity"} & set(paths) or not _supports_acceleration_limit(scenario):
            base, base_how = _plan(label, scenario, plans, args.tracking_tolerance_m, None)
            if not base.feasible:
                print(f"{label}: the unconstrained plan failed: {base.summary()}", file=sys.stderr)
                continue
            linear = CommandedTrajectory.linear(base.xy_m, base.slot_s)
            by_path["linear-position"].append(("linear", "position", FeedForward.POSITION, base, base_how, linear))
            by_path["linear-velocity"].append(("linear", "position+velocity", FeedForward.VELOCITY, base, base_how,
                                               linear))
        for a in (accels if "spline" in paths else []):
            if args.tilt_budget and 0.0 not in winds and f"{label}-A{a:g}" not in plans:  # every row plans at V_w
                by_path["spline"].append((f"spline A={a:g}", "full", FeedForward.FULL, None, "", None))
                continue
            if _supports_acceleration_limit(scenario) or f"{label}-A{a:g}" in plans:
                res, how = _plan(label, scenario, plans, args.tracking_tolerance_m, a)
            else:
                res, how = base, "unconstrained poses (the planner has no max_acceleration_mps2 yet)"
            if not res.feasible:
                rows.append({"scenario": label, "path": f"spline A={a:g}", "plan": how, "plan_status": str(res.status),
                             "reason": res.reason[:160]})
                continue
            by_path["spline"].append((f"spline A={a:g}", "full", FeedForward.FULL, res, how,
                                      CommandedTrajectory.spline(res.xy_m, res.slot_s)))
        def fly_row(path, feed_label, feed, res, how, traj, wind, tolerance_m, v_w=float("nan")):
            flight = fly(traj, feed, res.scenario.altitude_m, periods, (wind, 0.0), args.airframe, args.tilt_max_deg)
            verdict = judge(res.scenario, traj, flight)
            row = {"scenario": label, "path": path, "feed_forward": feed.value, "wind_mps": wind, "plan": how,
                   "airframe": args.airframe, "tilt_max_deg": args.tilt_max_deg,
                   "planned_tolerance_m": tolerance_m, "min_throughput_bits_per_hz": res.min_throughput_bits_per_hz,
                   "max_speed_limit_mps": res.scenario.max_speed_mps,
                   "commanded_max_speed_bound_mps": traj.max_speed_bound_mps,
                   "commanded_max_acceleration_bound_mps2": traj.max_acceleration_bound_mps2,
                   "real_time_factor": flight.real_time_factor, "flight_wall_s": flight.wall_s,
                   "tilt_budget_speed_mps": v_w,
                   **verdict.to_dict()}
            row["picked_tolerance_m"] = math.ceil(verdict.max_error_m / args.round_m) * args.round_m
            row["done_when"] = done_when(row, tolerance_m, args.tilt_max_deg)
            rows.append(row)
            write()
            print(f"{label:6s} {path:13s} {feed_label:18s} wind {wind:g} tol {tolerance_m:g}: max err "
                  f"{row['max_error_m']:.2f} m, tilt {row['max_tilt_deg']:.1f} deg, speed {row['max_speed_mps']:.2f} "
                  f"m/s, windows over xi {row['windows_over_xi']} not proven {row['windows_not_proven']} (worst "
                  f"{row['worst_flown_crb_m2']:.3f}), meets {row['done_when']['meets']}, RTF "
                  f"{flight.real_time_factor:.1f}", file=sys.stderr, flush=True)
            return row

        cases = [c for p in paths for c in by_path[p]]
        for path, feed_label, feed, res, how, traj in cases:
            for wind in winds:
                speed, v_w = (budget_speed_mps(scenario, wind, float(path.split("=")[1])) if feed is FeedForward.FULL
                              else (float(scenario.max_speed_mps), float("nan")))
                res_w, how_w, traj_w = res, how, traj
                if res is None or speed < float(scenario.max_speed_mps):  # the tilt budget: planned again at V_w
                    a = float(path.split("=")[1])
                    sc = scenario.with_updates(tracking_tolerance_m=args.tracking_tolerance_m, max_acceleration_mps2=a,
                                               max_speed_mps=speed)
                    t0 = time.perf_counter()
                    res_w = plan(sc, method="default")
                    how_w = f"planned here at V {speed:.3f} m/s ({time.perf_counter() - t0:.1f} s)"
                    if not res_w.feasible:
                        rows.append({"scenario": label, "path": path, "wind_mps": wind, "plan": how_w,
                                     "planned_tolerance_m": args.tracking_tolerance_m, "plan_status": str(res_w.status),
                                     "reason": res_w.reason[:160], "tilt_budget_speed_mps": v_w})
                        write()
                        print(f"{label} {path} wind {wind:g}: no plan at V_w {speed:.3f} m/s: {res_w.summary()}",
                              file=sys.stderr, flush=True)
                        continue
                    traj_w = CommandedTrajectory.spline(res_w.xy_m, res_w.slot_s)
                row = fly_row(path, feed_label, feed, res_w, how_w, traj_w, wind, args.tracking_tolerance_m, v_w)
                # the tolerance the flight supports: plan the spline again at the picked tolerance and fly it again
                # until its error stays within the tolerance it was planned at (or the rounds run out)
                # (--replan-at-picked: also when it met it, once, at the picked tolerance if that is another one)
                tolerance, rounds = args.tracking_tolerance_m, 0
                while feed is FeedForward.FULL and wind != 0.0 and rounds < args.replan_rounds:
                    meets = row["done_when"]["meets"]
                    if meets and not (args.replan_at_picked and rounds == 0
                                      and row["picked_tolerance_m"] != tolerance):
                        break
                    rounds += 1
                    tolerance = (row["picked_tolerance_m"] if meets
                                 else max(row["picked_tolerance_m"], tolerance + args.round_m))
                    a = float(path.split("=")[1])
                    sc = scenario.with_updates(tracking_tolerance_m=tolerance, max_acceleration_mps2=a, max_speed_mps=speed)
                    t0 = time.perf_counter()
                    res2 = plan(sc, method="default")
                    how2 = (f"planned here at {tolerance:g} m{f', V_w {speed:.3f} m/s' if math.isfinite(v_w) else ''} "
                            f"({time.perf_counter() - t0:.1f} s)")
                    if not res2.feasible:
                        rows.append({"scenario": label, "path": path, "wind_mps": wind, "plan": how2,
                                     "planned_tolerance_m": tolerance, "plan_status": str(res2.status),
                                     "reason": res2.reason[:160], "tilt_budget_speed_mps": v_w})
                        write()
                        print(f"{label} {path} wind {wind:g}: no plan at {tolerance:g} m: {res2.summary()}",
                              file=sys.stderr, flush=True)
                        break
                    row = fly_row(path, feed_label, feed, res2, how2, CommandedTrajectory.spline(res2.xy_m, res2.slot_s),
                                  wind, tolerance, v_w)
    write()
    print(table(rows))
    return 0


def table(rows: list[dict]) -> str:
    """The Markdown table of the rows (docs/flight.md)."""
    out = ["| scenario | path | feed-forward | wind m/s | planned at m | error max / median m | tilt deg (limit) | "
           "speed m/s (V) | windows over xi / not proven / judged (worst m^2) | min throughput bits/Hz | "
           "picked tolerance m | done-when | RTF |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "max_error_m" not in r:
            out.append(f"| {r['scenario']} | {r['path']} | - | {r.get('wind_mps', float('nan')):g} | "
                       f"{r.get('planned_tolerance_m', float('nan')):g} | plan {r['plan_status']} | | | | | | | |")
            continue
        out.append(f"| {r['scenario']} | {r['path']} | {r['feed_forward']} | {r['wind_mps']:g} | "
                   f"{r['planned_tolerance_m']:g} | {r['max_error_m']:.2f} / {r['median_error_m']:.2f} | "
                   f"{r['max_tilt_deg']:.1f} ({r['tilt_max_deg']:g}) | {r['max_speed_mps']:.2f} ({r['max_speed_limit_mps']:g}) | "
                   f"{r['windows_over_xi']} / {r['windows_not_proven']} / {r['windows_judged']} "
                   f"({r['worst_flown_crb_m2']:.3f}) | {r['min_throughput_bits_per_hz']:.2f} | "
                   f"{r['picked_tolerance_m']:g} | {'yes' if r['done_when']['meets'] else 'no'} | "
                   f"{r['real_time_factor']:.1f} |")
    return "\n".join(out)


if __name__ == "__main__":
    sys.exit(main())
